"""``cj_envs/NotchedTubeReach-v0``: tip positioning of the notched NiTi tube through wire friction.

``cj_envs/NotchedTubeReachDelta-v0`` is the same task with ``action_mode="delta"`` (the action
moves the pulls instead of setting them).

## Description

The two-DOF notched NiTi continuum of MODELS.md §N: a 142 mm tube (Ø 10 mm) whose distal
72 mm carry 12 notched flexible beams (0.5 mm thick) bending in alternating planes, driven by
four wires at ±x and ±y that are pulled at the base. Each step the commanded pulls are applied
and the tube settles in its quasi-static equilibrium: large-deflection beams (the CEIS of the
paper; at the full pull two beams deflect by more than 10 % of their length, as the paper
says) and Coulomb friction between the wires and the rings (eq. 8), with memory, under the
tube's own weight (horizontal, gravity along −y: 0.86 mm of droop at rest) and an optional
payload or tip force. Pulling, the wire's tension falls from the base to the tip; releasing,
the rings first hold it (the tip does not move), then it slides back and the tension rises
toward the tip — so **the same pull gives a different tip position on the way back** (up to
≈ 4.6 mm apart in the paper's 0 → 1.5 kg loop with its μ = 0.3117), and the internal friction
state is not observed. See :mod:`cj_envs.models.notched_tube`.

The task is a sequence of set-points: every ``steps_per_target`` steps a new target is drawn on
the tube's reachable surface and must be reached from wherever the tube is, in either
direction of the pull. The classical baseline (``agents/notched_tube_inverse.py``) inverts the
loading-branch model by root finding, open loop and blind to the hysteresis.

## Action Space

``Box(-1, 1, (2,), float32)``, one signed pull per bending axis. With
``action_mode="absolute"`` (default) ``u = a``; with ``"delta"`` the command moves by
``a · max_delta`` per step (``max_delta`` = 0.1) and stays in [−1, 1]. ``u_x ≥ 0`` pulls the +x
wire with ``pretension + u_x · max_pull`` N (``max_pull`` = 1.5 kg · g = 14.7 N, the paper's
largest load) and leaves the −x wire at the pretension; ``u_x < 0`` pulls the −x wire. The
same for y.

| Num | Action                                 | Min | Max | Unit                 |
|-----|----------------------------------------|-----|-----|----------------------|
| 0   | signed pull of the x wires (+x / −x)   | -1  | 1   | fraction of max_pull |
| 1   | signed pull of the y wires (+y / −y)   | -1  | 1   | fraction of max_pull |

Values outside [-1, 1] are clipped into it before they are used (the native vector env clips
alike): an absolute command is the clipped action, a delta moves the command by at most
``max_delta``. An action of another shape, or one that is not finite, raises ``ValueError``.

## Observation Space

``Box(low, high, (12,), float32)``. R = 72 mm is the length of the notched part.

| Num  | Observation                                         | Min     | Max    | Unit |
|------|-----------------------------------------------------|---------|--------|------|
| 0-2  | tip position (x, y, z), base frame (+ sensor noise) | −R, −R, 70 − R | R, R, 142 | mm |
| 3-5  | target position (x, y, z)                           | as tip  | as tip | mm   |
| 6-8  | target − tip                                        | −2R     | 2R     | mm   |
| 9-10 | current command u (signed pulls)                    | -1      | 1      | –    |
| 11   | fraction of the current target's hold elapsed       | 0       | 1      | –    |

## Rewards

``reward = reward_dist + reward_ctrl + reward_success`` with ``reward_dist = −dist_weight · e``
(e: tip error in mm after the step, ``dist_weight`` = 0.1 per mm), ``reward_ctrl = −ctrl_weight ·
mean((u − u_prev)²)`` (``ctrl_weight`` = 0.05; smooth pulls) and ``reward_success =
success_bonus · is_success`` (``success_bonus`` = 0 in the registered IDs: an opt-in shaping
that rewards settling, which the per-step distance alone barely does). ``info`` has every term,
``tip_error_mm``, ``is_success`` (e < ``success_threshold_mm`` = 1.0 mm, the paper's largest
model error was 1.153 mm), ``hold_end`` (the last step of a target's hold, where the settled
error is read), ``target_index``, ``tip_position_mm``, ``target_mm``, ``wire_pull_N``,
``solver_failed``, ``solver_residual`` and ``obs_clipped`` (some observation entry lay outside
the observation table's bounds and was clipped into them: a tip, e.g. under heavy randomized
payloads or with ``tip_noise_mm``, or a queued target beyond them).

## Starting State

The tube is pulled from rest to a random peak command (each axis uniform in [−0.9, 0.9])
and released part way (to a uniform fraction of it), so each episode starts with a hidden
friction state; ``reset(options={"history": "rest"})`` starts unloaded instead. The first
target is drawn at reset: the tip of the tube pulled from rest with a command uniform in
[−``target_range``, ``target_range``]² (default 0.85), under this episode's params.

## Episode End

No termination; truncation after 100 steps (four targets of 25 steps) through
``max_episode_steps``. A solve that does not converge keeps the previous equilibrium and sets
``info["solver_failed"]``.

## Arguments

* ``action_mode``: ``"absolute"`` (default) or ``"delta"``; ``max_delta`` (0.1).
* ``max_pull`` (14.715 N), ``pretension`` (0 N).
* ``steps_per_target`` (25), ``target_range`` (0.85), ``success_threshold_mm`` (1.0).
* ``dist_weight`` (0.1 per mm), ``ctrl_weight`` (0.05), ``success_bonus`` (0 per step),
  ``tip_noise_mm`` (0: std of Gaussian
  noise on the observed tip position).
* ``params``, ``backend`` ("analytic"), ``backend_kwargs`` (``tol``, ``max_iter``,
  ``tip_force``: a constant (3,) N force at the tip in the base frame; ``engine``: ``"auto"``
  (default: numba when installed), ``"numpy"`` or ``"numba"``, how the statics solve runs —
  the same equilibria to within the solver tolerance; ``threads``: k of numba's threads for the
  native vector env's batch of ≥ 256 tubes, default 1, the same trajectories, paying on idle
  cores only),
  ``randomization`` (preset name or spec), ``render_mode`` ("rgb_array": 720×480 frames, ~8 ms
  each: the tube, its rings, the target, the episode's earlier set-points and the tip trail in
  3D, and the hysteresis — tip x, y against the command u_x, u_y — with legends and a caption;
  with ``backend="mujoco"``, MuJoCo's own 720×480 frame with the target as a green marker).
* ``backend="mujoco"`` (the ``mujoco`` extra; :mod:`cj_envs.backends.mujoco_notched_tube`): the
  tube as a MuJoCo hinge chain with eq. (8)'s ring friction, run to rest every step (the same
  spaces and task; ``info`` adds ``settle_steps`` and ``settled``); ``backend_kwargs``:
  ``links_per_beam`` (2: tip within 0.31 % / 0.60 % of the 72 mm notched length of the CEIS
  chain, median / p95; 1 is faster but misses the 1 % median), ``settle_tol`` (1e-7 rad),
  ``max_settle_steps`` (2000), ``tip_force`` ((3,) N at the tip, base frame), ``engine`` (the
  friction rule at every MuJoCo step: ``"auto"``, numba when installed, or ``"numpy"``),
  ``tendons`` (None: the gap tensions as hinge torques on the numba engine, MuJoCo's gap tendons
  on numpy's), the generator's ``timestep`` (s), ``omega`` (rad/s), ``damping_ratio``,
  ``omega_dt``, and ``dynamic`` (False; True: each step advances ``control_dt``, 0.05 s, of the
  chain's rescaled, overdamped dynamics instead of settling, so the tip sways). Accuracy, speed
  and how to choose: docs/MUJOCO.md.
* Every numeric kwarg is checked when the env is made: a value of another type (a string, None,
  a bool; a float for ``steps_per_target``) raises ``TypeError`` and one out of its range (or
  NaN, ±inf) ``ValueError``, each naming the kwarg.

Reset options: ``history`` (``"random"`` or ``"rest"``), ``targets`` (a sequence of (x, y, z)
mm used in order before random ones are drawn).

## Version History

* v0: initial version (``NotchedTubeReach-v0``: absolute pulls; ``NotchedTubeReachDelta-v0``:
  pull increments). Changed before release (v0 is unreleased, so no bump; issue 13): beams
  0.5 mm thick instead of 0.6 mm (the full pull bends the tube by 1.18 rad instead of 0.73 rad,
  into the paper's large-deflection regime), the tube's weight acts (gravity along −y), a
  ``tip_force`` backend kwarg, and the randomization presets draw the NiTi density and a payload
  mass (``moderate``: 0–10 g, ``wide``: 0–30 g). Same spaces. Later, with the same dynamics:
  ``info["obs_clipped"]``; an action of another shape is refused (it was reshaped when its size
  fitted); kwargs of a wrong type or value (a float ``steps_per_target``) are refused by name;
  frames drawn once and updated, with a hysteresis panel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from cj_envs.backends.notched_tube import AnalyticNotchedTubeBatch
from cj_envs.envs.base import CJEnv
from cj_envs.envs.base import checked_number as _checked_number
from cj_envs.envs.vector import CJVectorEnv
from cj_envs.evaluation import EvalProtocol
from cj_envs.models._params import stack_params, update_stacked
from cj_envs.models.notched_tube import STANDARD_GRAVITY, NotchedTubeParams

__all__ = ["NotchedTubeReachEnv", "NotchedTubeReachVectorEnv", "axis_wires"]

_RESET_OPTIONS = ("history", "targets")


def axis_wires(params: NotchedTubeParams) -> np.ndarray:
    """Indices of the (+x, −x, +y, −y) wires in ``params.wire_angles``; ValueError if absent."""
    ang = np.mod(np.asarray(params.wire_angles, dtype=float), 2 * math.pi)
    out = []
    for want in (0.0, math.pi, 0.5 * math.pi, 1.5 * math.pi):
        d = np.abs(np.angle(np.exp(1j * (ang - want))))
        i = int(np.argmin(d))
        if d[i] > 1e-6:
            raise ValueError(f"the tube env needs wires at 0, 90, 180 and 270 degrees; params have "
                             f"wire_angles = {params.wire_angles}")
        out.append(i)
    return np.array(out)




#: a command's two signs (:meth:`NotchedTubeReachEnv.wire_pulls`)
_SIGNS = np.array([1.0, -1.0])


def _tip_error(tip, target):
    """Distance (mm) between tip and target positions (..., 3): one expression for the single
    env and the vector env, so both round alike."""
    d = tip - target
    return np.sqrt(np.add.reduce(d * d, axis=-1))  # np.sum's own reduction, without its wrapper


def _reset_options(options: Mapping[str, Any] | None) -> tuple[str, list[np.ndarray]]:
    """(history, queued targets) of the reset options, checked (module docstring)."""
    options = dict(options or {})
    unknown = set(options) - set(_RESET_OPTIONS)
    if unknown:
        raise ValueError(f"unknown reset options {sorted(unknown)}; known: {list(_RESET_OPTIONS)}")
    history = options.get("history", "random")
    if history not in ("random", "rest"):
        raise ValueError(f"reset option history must be 'random' or 'rest', got {history!r}")
    queued = [np.asarray(t, dtype=float).reshape(3) for t in options.get("targets", ())]
    if any(not np.all(np.isfinite(t)) for t in queued):
        raise ValueError("reset option targets must be finite (x, y, z) positions in mm")
    return history, queued


class NotchedTubeReachEnv(CJEnv):
    """Reach a sequence of tip targets with the hysteretic notched tube (module docstring).

    The task's arithmetic (pulls of a command, observation, reward terms, step info) is in
    methods that take a leading batch axis, shared with :class:`NotchedTubeReachVectorEnv`.
    """

    system = "notched_tube"
    params_class = NotchedTubeParams
    config_name = "NotchedTubeReach"
    reports_success = True
    shaping_distance_key = "tip_error_mm"
    safety_flags = ("solver_failed",)
    eval_protocol = EvalProtocol(
        n_episodes=10,
        seed=3_000,
        primary_metric="settled_error_mm",
        higher_is_better=False,
        report_metrics=("settled_error_mm", "success", "mean_error_mm", "final_error_mm"),
        description="4 set-points × 25 steps from a random friction state; tip error (mm) at the end of "
        "each hold, success = fraction of holds ending within 1 mm",
    )

    def __init__(
        self,
        *,
        action_mode: str = "absolute",
        max_delta: float = 0.1,
        max_pull: float = 1.5 * STANDARD_GRAVITY,
        pretension: float = 0.0,
        steps_per_target: int = 25,
        target_range: float = 0.85,
        success_threshold_mm: float = 1.0,
        dist_weight: float = 0.1,
        ctrl_weight: float = 0.05,
        success_bonus: float = 0.0,
        tip_noise_mm: float = 0.0,
        params: NotchedTubeParams | None = None,
        backend: str = "analytic",
        backend_kwargs: Mapping[str, Any] | None = None,
        randomization: str | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if action_mode not in ("absolute", "delta"):
            raise ValueError(f"action_mode must be 'absolute' or 'delta', got {action_mode!r}")
        for name, v, hi in (("max_delta", max_delta, 1.0), ("max_pull", max_pull, math.inf),
                            ("target_range", target_range, 1.0),
                            ("success_threshold_mm", success_threshold_mm, math.inf)):
            _checked_number(name, v, low=0.0, high=hi, low_open=True)
        for name, v in (("pretension", pretension), ("dist_weight", dist_weight), ("ctrl_weight", ctrl_weight),
                        ("success_bonus", success_bonus), ("tip_noise_mm", tip_noise_mm)):
            _checked_number(name, v, low=0.0)
        _checked_number("steps_per_target", steps_per_target, low=1, integer=True)
        super().__init__(params=params, backend=backend, backend_kwargs=backend_kwargs,
                         randomization=randomization, render_mode=render_mode)
        self.backend_kwargs = dict(backend_kwargs or {})
        self._wires = axis_wires(self.nominal_params)
        self.action_mode = action_mode
        self.max_delta = float(max_delta)
        self.max_pull = float(max_pull)
        self.pretension = float(pretension)
        self.steps_per_target = int(steps_per_target)
        self.target_range = float(target_range)
        self.success_threshold_mm = float(success_threshold_mm)
        self.dist_weight = float(dist_weight)
        self.ctrl_weight = float(ctrl_weight)
        self.success_bonus = float(success_bonus)
        self.tip_noise_mm = float(tip_noise_mm)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        p = self.nominal_params
        reach = p.tube_length - p.base_length
        tip_lo = np.array([-reach, -reach, p.base_length - reach])
        tip_hi = np.array([reach, reach, p.tube_length])
        low = np.concatenate([tip_lo, tip_lo, np.full(3, -2 * reach), -np.ones(2), [0.0]])
        high = np.concatenate([tip_hi, tip_hi, np.full(3, 2 * reach), np.ones(2), [1.0]])
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._obs_low, self._obs_high = low, high
        # (+x, −x, +y, −y) wire of each axis and sign: pulls = pretension + max_pull · relu(±u)
        self._pull_map = np.zeros((4, p.n_wires))
        self._pull_map[np.arange(4), self._wires] = self.max_pull

        self._command = np.zeros(2)
        self._target = np.array([0.0, 0.0, p.tube_length])
        self._queued: list[np.ndarray] = []
        self._step = 0
        self._target_index = 0
        self._tip_seen = self._target.copy()
        # for the frames: tips (mm) and commands of the steps, the episode's set-points (mm)
        self._trail: list[np.ndarray] = []
        self._command_trail: list[np.ndarray] = []
        self._set_points: list[np.ndarray] = []

    # --- the task's arithmetic, batched over a leading axis ---------------------------------
    def wire_pulls(self, command: np.ndarray) -> np.ndarray:
        """Wire tensions (N) for signed commands u ∈ [−1, 1]² (see the action space): (..., 2)
        → (..., W)."""
        u = np.asarray(command, dtype=float)
        if u.shape[-1:] != (2,):
            u = u.reshape(2)
        # (u_x⁺, u_x⁻, u_y⁺, u_y⁻), the pull map's row order: max(±u, 0) side by side per axis
        split = np.maximum(u[..., None] * _SIGNS, 0.0).reshape(*u.shape[:-1], 4)
        return self.pretension + split @ self._pull_map

    def _next_command(self, action: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """The command of a checked action (..., 2): the action itself, or the moved command."""
        # np.minimum(np.maximum(·)): np.clip's bits at a fraction of its per-call cost on tiny arrays
        a = np.minimum(np.maximum(action, -1.0), 1.0)
        if self.action_mode == "absolute":
            return a
        u = previous + self.max_delta * a
        return np.minimum(np.maximum(u, -1.0, out=u), 1.0, out=u)

    def _observation(self, tip_seen, target, command, step) -> tuple[np.ndarray, np.ndarray]:
        """Observation rows (..., 12) float32 from the observed tip, target, command and the
        step count of the episode (the table of the module docstring), and which rows had an
        entry outside the bounds, clipped into them (``info["obs_clipped"]``)."""
        if isinstance(step, int):  # one env: its hold fraction as a float (the same quotient)
            hold = np.array([(step % self.steps_per_target) / self.steps_per_target])
        else:
            hold = ((np.asarray(step) % self.steps_per_target) / self.steps_per_target)[..., None]
        obs = np.concatenate([tip_seen, target, target - tip_seen, command, hold], axis=-1)
        out = obs < self._obs_low
        out |= obs > self._obs_high
        clipped = out.any(axis=-1) if out.any() else np.zeros(out.shape[:-1], dtype=bool)
        np.minimum(np.maximum(obs, self._obs_low, out=obs), self._obs_high, out=obs)  # np.clip's bits
        return obs.astype(np.float32), clipped

    def _reward_terms(self, error, command, previous) -> dict[str, np.ndarray]:
        """The reward terms of a step (each (...,)); the reward is their sum."""
        success = error < self.success_threshold_mm
        return {
            "reward_dist": -self.dist_weight * error,
            "reward_ctrl": -self.ctrl_weight * np.mean((command - previous) ** 2, axis=-1),
            "reward_success": self.success_bonus * success.astype(float),
        }

    def _step_info(self, error, target_index, tip, target, pulls, command, failed, residual) -> dict[str, Any]:
        """The step info (module docstring) of arrays with the leading axes of ``error``."""
        return {
            "tip_error_mm": error,
            "is_success": error < self.success_threshold_mm,
            "hold_end": np.zeros(np.shape(error), dtype=bool),
            "target_index": target_index,
            "tip_position_mm": tip,
            "target_mm": target,
            "wire_pull_N": pulls,
            "command": command,
            "solver_failed": failed,
            "solver_residual": residual,
        }

    # --- helpers --------------------------------------------------------------------------
    def _draw_target(self) -> np.ndarray:
        if self._queued:
            return self._queued.pop(0)
        u = self.np_random.uniform(-self.target_range, self.target_range, 2)
        return self.backend.tip_from_rest(self.wire_pulls(u))

    def _observe_tip(self, tip: np.ndarray | None = None) -> np.ndarray:
        """The observed tip (mm): the backend's (or ``tip``, read from it since it last moved), noisy
        by ``tip_noise_mm``."""
        tip = self.backend.tip_position() if tip is None else tip.copy()
        if self.tip_noise_mm > 0:
            tip = tip + self.np_random.normal(0.0, self.tip_noise_mm, 3)
        return tip

    def _obs(self) -> np.ndarray:
        return self._observation(self._tip_seen, self._target, self._command, self._step)[0]

    # --- gym API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        randomized = self._begin_episode()
        history, self._queued = _reset_options(options)
        if history == "random":
            peak = self.np_random.uniform(-0.9, 0.9, 2)
            start = peak * self.np_random.uniform(0.0, 1.0, 2)
            self.backend.reset(pull_history=[self.wire_pulls(peak), self.wire_pulls(start)])
        else:
            start = np.zeros(2)
            self.backend.reset()
        self._command = start.copy()
        self._step = 0
        self._target_index = 0
        self._target = self._draw_target()
        self._tip_seen = self._observe_tip()
        self._trail, self._command_trail, self._set_points = [], [], [self._target.copy()]
        if self.render_mode is not None:
            self._record_frame_data()
        info = self._info(0.0, False)
        obs, clipped = self._observation(self._tip_seen, self._target, self._command, self._step)
        info["obs_clipped"] = bool(clipped)
        info["randomized"] = randomized
        return obs, info

    def _info(self, error: float, solver_failed: bool) -> dict[str, Any]:
        """The reset info (and that of the step that reads it back): scalars of one env."""
        return {
            "tip_error_mm": error,
            "is_success": bool(error < self.success_threshold_mm) if self._step else False,
            "hold_end": False,
            "target_index": self._target_index,
            "tip_position_mm": self.backend.tip_position(),
            "target_mm": self._target.copy(),
            "wire_pull_N": self.backend.wire_pulls(),
            "command": self._command.copy(),
            "solver_failed": solver_failed,
            "solver_residual": self.backend.solver_residual(),
            **({"learned_out_of_range": self.backend.out_of_range()} if hasattr(self.backend, "out_of_range") else {}),
        }

    def step(self, action: np.ndarray):
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be 2 numbers, shape (2,), got {action!r}") from None
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) (a signed pull per bending axis), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        previous = self._command
        u = self._next_command(a, previous)
        self.backend.step(self.wire_pulls(u))
        failed = not self.backend.converged()
        if not failed:
            self._command = u
        self._step += 1
        tip = self.backend.tip_position()
        error = float(_tip_error(tip, self._target))
        success = error < self.success_threshold_mm
        # :meth:`_step_info` and :meth:`_reward_terms` of one env, on Python floats (the same
        # operations in the same order, so the same bits: the mean of two squares is their sum / 2)
        info = {"tip_error_mm": error, "is_success": success, "hold_end": False,
                "target_index": self._target_index, "tip_position_mm": tip, "target_mm": self._target.copy(),
                "wire_pull_N": self.backend.wire_pulls(), "command": self._command.copy(),
                "solver_failed": failed, "solver_residual": self.backend.solver_residual()}
        if hasattr(self.backend, "out_of_range"):  # a learned backend: outside its training ranges
            info["learned_out_of_range"] = self.backend.out_of_range()
        d0, d1 = (self._command - previous).tolist()
        info["reward_dist"] = -self.dist_weight * error
        info["reward_ctrl"] = -self.ctrl_weight * ((d0 * d0 + d1 * d1) / 2)
        info["reward_success"] = self.success_bonus * (1.0 if success else 0.0)
        hold_end = self._step % self.steps_per_target == 0
        if hold_end:  # the hold ends: judge it, draw the next target
            info["hold_end"] = True
            self._target_index += 1
            self._target = self._draw_target()
            self._set_points.append(self._target.copy())
        # the tip read above, unless drawing a target used the backend since
        self._tip_seen = self._observe_tip(None if hold_end else tip)
        if self.render_mode is not None:
            self._record_frame_data()
        obs, clipped = self._observation(self._tip_seen, self._target, self._command, self._step)
        info["obs_clipped"] = bool(clipped)
        settle_info = getattr(self.backend, "settle_info", None)  # backend="mujoco": its settle loop
        if callable(settle_info):
            info.update(settle_info())
        return obs, info["reward_dist"] + info["reward_ctrl"] + info["reward_success"], False, False, info

    # --- evaluation ---------------------------------------------------------------------
    def episode_metrics(self, infos: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        """settled_error_mm: mean tip error at the end of each hold (mm); success: fraction of
        holds that end within the threshold; mean_error_mm over all steps; final_error_mm."""
        if not infos:
            return {}
        errors = np.array([i["tip_error_mm"] for i in infos])
        settled = np.array([i["tip_error_mm"] for i in infos if i.get("hold_end")])
        if settled.size == 0:
            settled = errors[-1:]
        return {
            "settled_error_mm": float(settled.mean()),
            "success": float(np.mean(settled < self.success_threshold_mm)),
            "mean_error_mm": float(errors.mean()),
            "final_error_mm": float(errors[-1]),
            "solver_failures": float(sum(bool(i.get("solver_failed")) for i in infos)),
        }

    # --- rendering ----------------------------------------------------------------------
    _FRAME_SIZE = (720, 480)  # px: the 3D view (left) and the hysteresis panel (right)

    def _record_frame_data(self) -> None:
        """What the frames draw of the episode so far: the tip (mm) and the command of each step."""
        self._trail.append(self.backend.tip_position())
        self._command_trail.append(self._command.copy())

    def _make_scene(self, canvas: Any) -> None:
        """The figure's artists, made on the first frame; later frames update their data."""
        from matplotlib.lines import Line2D

        from cj_envs.rendering import TextFields

        ax = canvas.ax
        ax.set_position([-0.03, 0.08, 0.68, 0.82])
        p = self.nominal_params
        reach = p.tube_length - p.base_length
        side = 0.6 * reach
        ax.set_xlim(-side, side)
        ax.set_ylim(-side, side)
        ax.set_zlim(p.base_length - 5, p.tube_length + 5)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        empty = np.zeros((0, 3))
        canvas.animate("trail", ax.plot(*empty.T, color="tab:blue", lw=1, alpha=0.5)[0])
        canvas.animate("shaft", ax.plot(*empty.T, color="dimgray", lw=7, solid_capstyle="butt")[0])
        canvas.animate("tube", ax.plot(*empty.T, color="tab:blue", lw=5)[0])
        canvas.animate("rings", ax.plot(*empty.T, "o", color="navy", ms=3.5)[0])
        canvas.animate("set_points", ax.plot(*empty.T, "*", color="tab:orange", mfc="none", ms=11)[0])
        canvas.animate("target", ax.plot(*empty.T, "*", color="tab:orange", ms=15)[0])
        ax.legend(handles=[
            Line2D([], [], color="tab:blue", lw=5, marker="o", mfc="navy", mec="navy", ms=3.5,
                   label=f"notched part ({reach:.0f} mm), rings"),
            Line2D([], [], color="tab:orange", marker="*", ls="none", ms=12, label="target (this set-point)"),
            Line2D([], [], color="tab:orange", marker="*", mfc="none", ls="none", ms=10, label="earlier set-points"),
            Line2D([], [], color="tab:blue", lw=1, alpha=0.6, label="tip trail"),
        ], loc="upper left", fontsize=7.5, frameon=False)
        # hysteresis: the tip against the command of its axis; the same pull gives another tip on the way back
        panel = canvas.add_axes("hysteresis", [0.71, 0.12, 0.27, 0.7])
        panel.set_xlim(-1.05, 1.05)
        panel.set_ylim(-side, side)
        panel.set_xlabel("command u (fraction of max_pull)", fontsize=9)
        panel.set_ylabel("tip x, y (mm)")
        panel.grid(alpha=0.3)
        panel.tick_params(labelsize=8)
        for axis, colour in (("x", "tab:blue"), ("y", "tab:red")):
            canvas.animate(f"loop_{axis}", panel.plot([], [], color=colour, lw=1.5, label=f"tip {axis} vs u_{axis}")[0])
            canvas.animate(f"now_{axis}", panel.plot([], [], "o", color=colour, ms=5)[0])
            canvas.animate(f"target_{axis}", panel.axhline(0.0, color=colour, ls="--", lw=1, label=f"target {axis}"))
        panel.legend(handles=[canvas.artists[k] for k in ("loop_x", "target_x", "loop_y", "target_y")],
                     loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, fontsize=7.5, frameon=False,
                     handlelength=1.5, columnspacing=0.8)
        TextFields(canvas, "title", "step {step:3d}, set-point {set_point:1d}: tip error {error:6.2f} mm\n"
                   "wire pulls (N): +x {px:4.1f}  −x {mx:4.1f}  +y {py:4.1f}  −y {my:4.1f}   "
                   "command u = ({ux:+5.2f}, {uy:+5.2f})", fontsize=9.5)

    def _render_frame(self) -> np.ndarray:
        from cj_envs.rendering import set_line_3d

        mujoco_render = getattr(self.backend, "render", None)
        if self.backend_name == "mujoco" and callable(mujoco_render):
            # MuJoCo's own 3D frame of the rest state, with the target as its green marker
            return mujoco_render(*self._FRAME_SIZE, target=self._target)
        canvas = self._get_canvas(projection="3d", size=self._FRAME_SIZE)
        if not canvas.has_scene:
            self._make_scene(canvas)
        art = canvas.artists
        bb = self.backend.backbone()
        set_line_3d(art["shaft"], np.array([[0.0, 0.0, self.params.base_length - 5.0], bb[1]]))  # the rigid tube
        set_line_3d(art["tube"], bb[1:])
        set_line_3d(art["rings"], bb[3::2])
        set_line_3d(art["target"], self._target)
        set_line_3d(art["set_points"], np.array(self._set_points[:-1]).reshape(-1, 3))
        trail = np.array(self._trail).reshape(-1, 3)
        set_line_3d(art["trail"], trail if len(trail) > 1 else np.zeros((0, 3)))
        commands = np.array(self._command_trail).reshape(-1, 2)
        for k, axis in enumerate("xy"):
            art[f"loop_{axis}"].set_data(commands[:, k], trail[:, k])
            art[f"now_{axis}"].set_data(commands[-1:, k], trail[-1:, k])
            art[f"target_{axis}"].set_ydata([self._target[k]] * 2)
        px, mx, py, my = self.backend.wire_pulls()[self._wires]
        canvas.texts["title"].set(step=self._step, set_point=self._target_index + 1,
                                  error=float(_tip_error(self.backend.tip_position(), self._target)),
                                  px=px, mx=mx, py=py, my=my, ux=self._command[0], uy=self._command[1])
        return canvas.frame()


class NotchedTubeReachVectorEnv(CJVectorEnv):
    """``num_envs`` copies of :class:`NotchedTubeReachEnv` in one batched solve per step.

    ``gym.make_vec("cj_envs/NotchedTubeReach-v0", num_envs=N)`` (or ``…Delta-v0``). The tubes
    are an :class:`~cj_envs.backends.notched_tube.AnalyticNotchedTubeBatch`: every beam of every
    env in one :func:`~cj_envs.models.notched_tube.solve_statics`, each env with its own
    randomized params (stacked), convergence and failure. Observation, reward terms and step
    info come from the template env's batched methods, so they are the single env's. Resets
    draw from each env's generator in the single env's order (params, history, target, tip
    noise), then solve the resetting envs' histories and first targets as one batch; in a step
    only the envs whose hold ends (new target) or that observe tip noise draw, and only active
    ones. The analytic backend only (``vectorization_mode="sync"`` for others).
    """

    single_env_class = NotchedTubeReachEnv

    def _setup(self) -> None:
        env: NotchedTubeReachEnv = self.template  # type: ignore[assignment]
        if env.backend_name not in ("analytic", "learned"):
            raise ValueError(f"the native vector env of the tube steps the analytic and learned backends only, not "
                             f"{env.backend_name!r}; use vectorization_mode='sync'")
        n = self.num_envs
        p = env.nominal_params
        self._params: list[NotchedTubeParams] = [p] * n
        self._stacked: NotchedTubeParams = p  # the params of every env, as one stacked object
        if env.backend_name == "learned":  # one GRU step for all tubes
            from cj_envs.backends.learned import LearnedNotchedTubeBatch

            self.backend = LearnedNotchedTubeBatch(p, n, **env.backend_kwargs)
        else:
            self.backend = AnalyticNotchedTubeBatch(p, n, **env.backend_kwargs)
        self._command = np.zeros((n, 2))
        self._target = np.tile([0.0, 0.0, p.tube_length], (n, 1))
        self._tip_seen = self._target.copy()
        self._step = np.zeros(n, dtype=np.int64)
        self._target_index = np.zeros(n, dtype=np.int64)
        self._queued: list[list[np.ndarray]] = [[] for _ in range(n)]

    def _params_of(self, rows) -> NotchedTubeParams:
        """One params object for the envs ``rows`` (stacked where randomization makes them differ)."""
        if not self.randomizer.active:
            return self.template.nominal_params
        return stack_params([self._params[i] for i in rows])

    def _draw_targets(self, rows: np.ndarray) -> None:
        """The next target of each env in ``rows``: its queue first, else a reachable one drawn
        from its generator (the tip of a random command from rest, solved as one batch)."""
        env: NotchedTubeReachEnv = self.template  # type: ignore[assignment]
        drawn, commands = [], []
        for i in rows:
            if self._queued[i]:
                self._target[i] = self._queued[i].pop(0)
            else:
                drawn.append(i)
                commands.append(self.rngs[i].uniform(-env.target_range, env.target_range, 2))
        if drawn:
            self._target[drawn] = self.backend.tip_from_rest(env.wire_pulls(np.array(commands)),
                                                             self._params_of(drawn))

    def _observe_tips(self, rows: np.ndarray, tip: np.ndarray) -> None:
        env: NotchedTubeReachEnv = self.template  # type: ignore[assignment]
        self._tip_seen[rows] = tip[rows]
        if env.tip_noise_mm > 0:
            for i in rows:
                self._tip_seen[i] += self.rngs[i].normal(0.0, env.tip_noise_mm, 3)

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any]):
        env: NotchedTubeReachEnv = self.template  # type: ignore[assignment]
        history, queued = _reset_options(options)
        k = idx.size
        draws, peaks, starts = [], np.zeros((k, 2)), np.zeros((k, 2))
        for j, i in enumerate(idx):
            self._params[i], draw = self.draw_params(int(i))
            draws.append(draw)
            if history == "random":
                rng = self.rngs[i]
                peaks[j] = rng.uniform(-0.9, 0.9, 2)
                starts[j] = peaks[j] * rng.uniform(0.0, 1.0, 2)
            self._queued[i] = [t.copy() for t in queued]
        sub = self._params_of(idx)
        pulls = [env.wire_pulls(peaks), env.wire_pulls(starts)] if history == "random" else []
        self.backend.reset(idx, sub, pulls)
        if self.randomizer.active:  # only the rows of the envs being reset are restacked
            self._stacked = update_stacked(self._stacked, idx, [self._params[i] for i in idx], self.num_envs)
            self.backend.params = self._stacked
        self._command[idx] = starts
        self._step[idx] = 0
        self._target_index[idx] = 0
        self._draw_targets(idx)
        state = self.backend.state
        self._observe_tips(idx, state.tip_position)
        rows, clipped = env._observation(self._tip_seen[idx], self._target[idx], self._command[idx], self._step[idx])
        infos = []
        for j, i in enumerate(idx):
            infos.append({
                "tip_error_mm": 0.0,
                "is_success": False,
                "hold_end": False,
                "target_index": 0,
                "tip_position_mm": state.tip_position[i].copy(),
                "target_mm": self._target[i].copy(),
                "wire_pull_N": state.wire_pull[i].copy(),
                "command": self._command[i].copy(),
                "solver_failed": False,
                "solver_residual": float(self.backend.residual[i]) if history == "random" else 0.0,
                "obs_clipped": bool(clipped[j]),
                "randomized": draws[j],
            })
            if hasattr(state, "out_of_range"):
                infos[-1]["learned_out_of_range"] = bool(state.out_of_range[i])
        return rows, infos

    def _step_envs(self, actions: np.ndarray, active: np.ndarray):
        env: NotchedTubeReachEnv = self.template  # type: ignore[assignment]
        previous = self._command
        u = env._next_command(actions, previous)
        self.backend.step(env.wire_pulls(u))
        failed = ~self.backend.converged
        command = np.where(failed[:, None], previous, u)
        self._step += 1
        state = self.backend.state
        tip = state.tip_position.copy()
        error = _tip_error(tip, self._target)
        terms = env._reward_terms(error, command, previous)
        info = env._step_info(error, self._target_index.copy(), tip, self._target.copy(), state.wire_pull.copy(),
                              command.copy(), failed, self.backend.residual.copy())
        hold_end = active & (self._step % env.steps_per_target == 0)
        info["hold_end"] = hold_end
        info.update(terms)
        reward = terms["reward_dist"] + terms["reward_ctrl"] + terms["reward_success"]
        self._command = command
        ends = np.flatnonzero(hold_end)
        if ends.size:
            self._target_index[ends] += 1
            self._draw_targets(ends)
        self._observe_tips(np.flatnonzero(active), tip)
        obs, info["obs_clipped"] = env._observation(self._tip_seen, self._target, self._command, self._step)
        if hasattr(state, "out_of_range"):  # the learned backend: outside its training ranges
            info["learned_out_of_range"] = state.out_of_range.copy()
        return obs, reward, np.zeros(self.num_envs, dtype=bool), info
