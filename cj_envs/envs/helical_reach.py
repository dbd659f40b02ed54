"""``cj_envs/HelicalReach-v0`` and ``cj_envs/HelicalReach2-v0``: bring the tip of the
3D-printed helical joint (one joint, or the two-joint series of Fig. 16) to a target.

## Description

The presetable-stiffness helical joint of MODELS.md §H (paper ``000``): a spring-like helix of
rectangular section, printed in one of eight metals (Table 2), bent in two directions by four
cables on its mean diameter. Its stiffness is preset by the material (``material=``, default
TC4). The statics model (:mod:`cj_envs.models.helical_joint`, eqs. 16-20) is quasi-static: at
every control step the joint is in equilibrium under the cable tensions of that step; the cable
drive moves the tensions (or the cable pulls) towards the command at a bounded rate
(``force_rate`` = 200 N/s, 10 N per 50 ms step).

The task: bring the tip within ``success_threshold_mm`` (1 mm) of a target position
(``target="position"``), or point the tip's axis within ``success_threshold_deg`` (2°) of a target
direction (``target="direction"``). ``HelicalReach2-v0`` is the 4-DOF series of Fig. 16 (18Ni300
heat-treated proximal, TC4 distal): the distal cables run through the proximal joint and bend it
too; its ``target="pose"`` asks for position and direction together.

Targets are drawn *by drawing cable forces* (uniform over the disc of radius
``target_force_fraction`` × the smaller of ``max_force`` and the joint's elastic limit, per
joint) and taking the tip pose under this episode's params, so every target is reachable
without yielding. If a cable tension drives a joint's peak stress beyond its yield strength (the
paper's FEA criterion, :func:`~cj_envs.models.helical_joint.max_stress`), the joint is
plastically deformed: the episode ends with ``yield_penalty``.

## Action Space

``Box(-1, 1, (n,), float32)``; n = 2 (one joint) or 4 (series: proximal F_x, F_y, then distal).
Per pair of opposite cables one value: its sign picks the cable (+x or −x, +y or −y), its
magnitude is the commanded tension ``|a|·max_force`` (``action_mode="force"``, default; N) or
the commanded pull ``|a|·max_pull`` (``action_mode="displacement"``; mm, the cable wound in by
the motor, eq. 1). ``max_pull`` defaults to 1.5 × the pull that ``max_force`` gives on one
cable of the nominal joint (TC4: 4.4 mm). The other cable of each pair is slack.

Values outside [-1, 1] are clipped into it (the native vector envs clip alike); the clipped action
is what the drive receives, the observation's previous action shows and ``reward_ctrl`` weighs.
An action of another shape, or one that is not finite, raises ``ValueError``.

| Num | Action                                    | Min | Max | Unit                        |
|-----|-------------------------------------------|-----|-----|-----------------------------|
| 0   | x cable pair of the (proximal) joint      | -1  | 1   | fraction of max_force/_pull |
| 1   | y cable pair of the (proximal) joint      | -1  | 1   | fraction of max_force/_pull |
| 2   | x cable pair of the distal joint (series) | -1  | 1   | fraction of max_force/_pull |
| 3   | y cable pair of the distal joint (series) | -1  | 1   | fraction of max_force/_pull |

## Observation Space

``Box(low, high, (18 + 3n (+3 for the series),), float32)`` — 24 entries for one joint, 33
for the series — with finite bounds from the nominal geometry; values are clipped into them.

| Num            | Observation                                                | Unit |
|----------------|------------------------------------------------------------|------|
| 0-2            | tip position (base frame, z along the unbent joint)        | mm   |
| 3-5            | tip axis (unit vector)                                     | –    |
| 6-8            | target position                                            | mm   |
| 9-11           | target axis (unit vector)                                  | –    |
| 12-14          | target − tip position                                      | mm   |
| 15-17          | target − tip axis                                          | –    |
| 18 … 17+n      | previous action                                            | –    |
| 18+n … 17+2n   | tensions of the pulled cables / max_force (signed)         | –    |
| 18+2n … 17+3n  | pulls (path shortening) of the pulled cables / max_pull    | –    |
| 30-32          | (series only) end of the proximal joint                    | mm   |

The target axis (the direction of the drawn pose) is given for ``target="position"`` too; only
the chosen target is judged.

## Rewards

``reward = reward_distance + reward_ctrl + reward_yield`` with

* ``reward_distance = −distance_weight · e``, e = the tip error in mm (``position``), in degrees
  (``direction``), or their sum (``pose``);
* ``reward_ctrl = −ctrl_weight · mean(a²)``;
* ``reward_yield = −yield_penalty`` on the step a joint yields (the episode then ends), else 0.

``info`` holds every term, ``tip_error_mm``, ``axis_error_deg``, ``task_error`` (the judged
error: mm, degrees, or their sum; the env's ``shaping_distance_key``), ``is_success``,
``yield_ratio`` (max over joints), ``yielded``, ``cable_forces_n``, ``bending_angles_deg``,
``solver_failed`` (series in displacement mode: the tension solve failed, the state was kept) and
``obs_clipped`` (some observation entry lay outside the observation bounds and was clipped into
them, e.g. a tension past 3 × max_force under an external load: physics the observation hides).

## Starting State

Tensions (force mode) or pulls (displacement mode) uniform within ±``init_noise`` of full scale
(default 0.05: ±1.5 N), so the joint starts near straight; the target is drawn as above.

## Episode End

Termination when a joint yields (peak stress > yield strength). Truncation after 50 steps
(2.5 s) through ``max_episode_steps``, as Fetch's reach tasks.

## Arguments

* ``material`` (HelicalReach: one of ``MATERIALS``, default ``"TC4"``), ``proximal_material``
  and ``distal_material`` (HelicalReach2: ``"18Ni300-HT"``, ``"TC4"``); or ``params``.
* ``action_mode``: ``"force"`` (default) or ``"displacement"``.
* ``target``: ``"position"`` (default), ``"direction"`` (one joint) or ``"pose"`` (series).
* ``max_force`` (30 N, Fig. 8's range), ``max_pull`` (None: derived), ``force_rate`` (200 N/s),
  ``control_frequency`` (20 Hz), ``target_force_fraction`` (0.9), ``init_noise`` (0.05).
* ``success_threshold_mm`` (1.0), ``success_threshold_deg`` (2.0), ``distance_weight`` (0.1 per
  mm or degree), ``ctrl_weight`` (0.01), ``yield_penalty`` (100).
* ``tip_load`` (None): an external load on the tip for every episode, 6 values in the base frame,
  F_x, F_y, F_z (N) and M_x, M_y, M_z (N·mm) — e.g. ``[-0.196, 0, 0, 0, 0, 0]`` for a 20 g weight
  on the horizontal joint as in the paper's stiffness test (Fig. 13/14); ``reset(options=
  {"tip_load": …})`` sets it for one episode. The targets are drawn under it. Force mode only.
  Loaded steps solve the model's loaded chain (Newton, ~10 ms per step) instead of the closed form.
* ``params``, ``backend`` (``"analytic"``), ``backend_kwargs`` (``{"engine": "auto" | "numpy" |
  "numba"}``: the frictionless statics of the joint or the series as one compiled numba call,
  default ``"auto"``, numba when installed; agrees with numpy to 1e-12), ``randomization`` (preset name or
  spec: ``modulus``, ``lambda``, ``friction`` (a factor on ``cable_mu``), ``cable_mu``,
  ``material`` …; see ``configs/randomization/HelicalReach*.yml``), ``render_mode`` (``"rgb_array"``:
  480×480 frames, ~7 ms each, of the joint(s) coloured by peak stress σ/σ_y, the tip axis, the
  target and the tip's trail, with a legend and the errors, tensions and σ/σ_y as a caption;
  with ``backend="mujoco"``, MuJoCo's own 640×480 frame of the rest state with the target as a
  green marker, ~0.2 s each through EGL on a CPU).
  The params' ``cable_mu`` (default 0, the paper's frictionless cables) adds capstan friction.
* ``backend="mujoco"`` (the ``mujoco`` extra) for both IDs: the joint(s) as chains of ball-jointed
  links with axial slides, the cables as spatial tendons (or their forces), run to rest every
  step (quasi-static; :mod:`cj_envs.backends.mujoco_helical`; a step that does not settle sets
  ``solver_failed``); the series' distal cables run through the proximal chain. ``backend_kwargs``:
  ``n_links`` (20 per joint; 10 is the fewest within 1 % / 3 % of the length for one joint, 20
  for the series), ``gravity`` (False), ``settle_tol`` (1e-6: rad for the balls, m for the
  slides), ``max_settle_steps`` (500), ``pull_tol`` (1e-4 mm, displacement mode), ``tendons``
  (None: MuJoCo's tendons only where numba is missing), the generator's ``timestep`` (s),
  ``omega`` (rad/s), ``damping_ratio``, ``density``. Cable friction (``cable_mu`` > 0) is
  refused. Accuracy, speed and how to choose: docs/MUJOCO.md.
* Every numeric kwarg is checked when the env is made: a value of another type (a string, None,
  a bool) raises ``TypeError`` and one out of its range (or NaN, ±inf) ``ValueError``, each naming
  the kwarg.

## Version History

* v0: initial version. Later, without a change at the defaults: cable friction (``cable_mu``,
  default 0) and ``tip_load`` (default none); the ``moderate`` and ``wide`` presets now also draw
  ``cable_mu`` (so their draws differ from before). Later still, the same dynamics:
  ``info["obs_clipped"]``; an action of another shape is refused (it was reshaped when its size
  fitted); kwargs of a wrong type or value are refused by name; frames drawn once and updated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from cj_envs.envs.base import CJEnv
from cj_envs.envs.base import checked_number as _checked_number
from cj_envs.envs.vector import CJVectorEnv
from cj_envs.evaluation import EvalProtocol
from cj_envs.models import helical_joint as hj
from cj_envs.models.helical_joint import MATERIALS, HelicalJointParams, HelicalSeriesParams

__all__ = ["HelicalReachEnv", "HelicalReach2Env", "HelicalReachVectorEnv", "HelicalReach2VectorEnv"]

_ACTION_MODES = ("force", "displacement")
_ROW0 = np.array([0])  # the single env: row 0 of its backend's batch of one


_DEG_PER_RAD = 180.0 / math.pi
_ONES3 = np.ones(3)
_DEG_PER_HALF_RAD = 360.0 / math.pi
_INFO_FLAGS = frozenset({"is_success", "yielded", "solver_failed", "obs_clipped"})
_RESET_OPTIONS = ("target_forces", "tip_load")


def _stack_columns(*columns: np.ndarray) -> np.ndarray:
    out = np.empty(np.shape(columns[0]) + (len(columns),))
    for k, column in enumerate(columns):
        out[..., k] = column
    return out




#: batches of at least this many envs build their observations feature-major (see :func:`_observation`)
_FEATURE_MAJOR_ROWS = 64


def _observation(parts: Sequence[np.ndarray], low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Observations (B, dim) float32: the columns ``parts`` (each (B, k), float64) side by side,
    clipped into [low, high], and (B,) bools saying which rows had an entry outside.

    A large batch is built feature-major, (dim, B), and returned as its transpose (a view, not
    C-contiguous): numpy's loops over a short last axis (3 columns, 24 features) cost per row,
    ~3x the whole work at thousands of envs, and along B they run once per feature. The same
    float32 casts and comparisons either way, so the same bits as the row-major build."""
    B = parts[0].shape[0]
    if B < _FEATURE_MAJOR_ROWS:
        obs = np.concatenate(parts, axis=-1, dtype=np.float32)
        out = obs < low
        out |= obs > high
        # np.logical_or.reduce: ``out.any(axis=-1)`` without the method's Python wrapper
        return np.minimum(np.maximum(obs, low, out=obs), high, out=obs), np.logical_or.reduce(out, axis=-1)
    obs_t = np.empty((low.size, B), dtype=np.float32)
    k = 0
    for part in parts:
        w = part.shape[-1]
        obs_t[k:k + w] = part.T
        k += w
    lo, hi = low[:, None], high[:, None]
    out = obs_t < lo
    out |= obs_t > hi
    clipped = out.any(axis=0) if out.any() else np.zeros(B, dtype=bool)
    np.minimum(np.maximum(obs_t, lo, out=obs_t), hi, out=obs_t)
    return obs_t.T, clipped


def _info_row(info: Mapping[str, np.ndarray], j: int) -> dict[str, Any]:
    """Row ``j`` of a batched info dict as the single env reports it (Python floats and bools, arrays)."""
    # ``item`` gives the Python float (float64) or bool (bool array) at once, without a numpy scalar
    return {k: (v[j].copy() if v.ndim > 1 else bool(v.item(j)) if k in _INFO_FLAGS else float(v.item(j)))
            for k, v in info.items()}


class _HelicalReachBase(CJEnv):
    """Shared task logic of the one-joint and two-joint reach envs."""

    reports_success = True
    # the judged distance: mm (position), degrees (direction) or their sum (pose)
    shaping_distance_key = "task_error"
    safety_flags = ("yielded", "solver_failed")
    n_cables: int = 2
    targets: tuple[str, ...] = ("position",)
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        *,
        params: Any,
        action_mode: str,
        target: str,
        max_force: float,
        max_pull: float | None,
        force_rate: float,
        control_frequency: float,
        target_force_fraction: float,
        init_noise: float,
        success_threshold_mm: float,
        success_threshold_deg: float,
        distance_weight: float,
        ctrl_weight: float,
        yield_penalty: float,
        tip_load: Sequence[float] | None,
        backend: str,
        backend_kwargs: Mapping[str, Any] | None,
        randomization: str | Mapping[str, Any] | None,
        render_mode: str | None,
    ) -> None:
        if action_mode not in _ACTION_MODES:
            raise ValueError(f"action_mode must be one of {_ACTION_MODES}, got {action_mode!r}")
        if target not in self.targets:
            raise ValueError(f"target must be one of {self.targets}, got {target!r}")
        positive = {"max_force": max_force, "force_rate": force_rate, "control_frequency": control_frequency,
                    "success_threshold_mm": success_threshold_mm, "success_threshold_deg": success_threshold_deg}
        if max_pull is not None:
            positive["max_pull"] = max_pull
        for name, v in positive.items():
            _checked_number(name, v, low=0.0, low_open=True)
        control_frequency = float(control_frequency)  # a Python float time step, whatever number type came in
        for name, v in (("distance_weight", distance_weight), ("ctrl_weight", ctrl_weight),
                        ("yield_penalty", yield_penalty)):
            _checked_number(name, v, low=0.0)
        _checked_number("target_force_fraction", target_force_fraction, low=0.0, high=1.0, low_open=True)
        _checked_number("init_noise", init_noise, low=0.0, high=1.0)
        bk = {"control_dt": 1.0 / control_frequency, "force_rate": float(force_rate), **dict(backend_kwargs or {})}
        super().__init__(params=params, backend=backend, backend_kwargs=bk, randomization=randomization,
                         render_mode=render_mode)
        self.action_mode = action_mode
        self.target = target
        self.max_force = float(max_force)
        self.max_pull = float(max_pull) if max_pull is not None else 1.5 * self.max_force * self._pull_per_newton()
        self.dt = 1.0 / control_frequency
        self.metadata = {**self.metadata, "render_fps": int(round(control_frequency))}
        self.target_force_fraction = float(target_force_fraction)
        self.init_noise = float(init_noise)
        self.success_threshold_mm = float(success_threshold_mm)
        self.success_threshold_deg = float(success_threshold_deg)
        self.distance_weight = float(distance_weight)
        self.ctrl_weight = float(ctrl_weight)
        self.yield_penalty = float(yield_penalty)

        n = self.n_cables
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        reach = self._total_length() + 1.0
        low = [-reach, -reach, -reach, -1, -1, -1, -reach, -reach, -reach, -1, -1, -1,
               -2 * reach, -2 * reach, -2 * reach, -2, -2, -2]
        low += [-1.0] * n + [-3.0] * n + [-3.0] * n
        if n == 4:
            low += [-reach] * 3
        low_arr = np.asarray(low, dtype=np.float32)
        self.observation_space = spaces.Box(low_arr, -low_arr, dtype=np.float32)

        #: the tip load of every episode (6,): force (N) and moment (N·mm) in the base frame
        self.tip_load = self._checked_tip_load(np.zeros(6) if tip_load is None else tip_load, 1)[0]
        self._episode_tip_load = np.zeros(6)  # what the backend holds
        self._action_scale = self.max_force if action_mode == "force" else self.max_pull
        self._ones_per_cable = np.ones(n)
        # the episode's target and last action, as rows of a batch of one (the vector env's layout)
        self._target_position = np.array([[0.0, 0.0, self._total_length()]])
        self._target_axis = np.array([[0.0, 0.0, 1.0]])
        self._target_forces = np.zeros(n)
        self._prev_action = np.zeros((1, n))
        self._trace: list[np.ndarray] = []

    # --- hooks of the two envs ------------------------------------------------------------
    def _total_length(self) -> float:
        raise NotImplementedError

    def _pull_per_newton(self) -> float:
        raise NotImplementedError

    def _sample_target_forces(self, rngs: Sequence[np.random.Generator], coefficients: Any) -> np.ndarray:
        """Target cable forces (B, n_cables) N, one row drawn from each generator, for envs whose
        params have the (batched) model ``coefficients``."""
        raise NotImplementedError

    # --- task: batched over a leading env axis, shared with the vector envs ------------------
    @staticmethod
    def _unit_draws(rngs: Sequence[np.random.Generator], k: int) -> np.ndarray:
        """(B, k) doubles in [0, 1), ``rngs[j].random(k)`` in row j: one generator call per env.
        ``rng.uniform(low, high)`` is ``low + (high − low) · rng.random()`` in numpy, so
        :meth:`_uniform` of these rows gives the very doubles of k ``uniform`` calls."""
        out = np.empty((len(rngs), k))
        for j, rng in enumerate(rngs):
            rng.random(out=out[j])  # the k doubles of rng.random(k), written in place
        return out

    @staticmethod
    def _uniform(unit: np.ndarray, low: float, high: float) -> np.ndarray:
        return low + (high - low) * unit

    @classmethod
    def _disc(cls, unit_radius: np.ndarray, unit_angle: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """Points (B, 2) uniform over discs of ``radius`` (B,) from two unit draws per row."""
        r = radius * np.sqrt(unit_radius)
        a = cls._uniform(unit_angle, -math.pi, math.pi)
        return _stack_columns(r * np.cos(a), r * np.sin(a))

    @staticmethod
    def _elastic_force(coefficients: hj.JointCoefficients) -> np.ndarray:
        """:func:`~cj_envs.models.helical_joint.max_elastic_force` of batched coefficients (N)."""
        return coefficients.yield_strength / coefficients.stress_per_newton

    def _episode_start(self, rngs: Sequence[np.random.Generator], coefficients: Any,
                       given: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Target forces (B, n) N (drawn, or ``given``) and the initial command noise (B, n) in
        [−init_noise, init_noise), drawn from each env's generator in the single env's order."""
        n = self.n_cables
        if given is None and self._target_draws:  # a fixed number of draws: one generator call per env
            unit = self._unit_draws(rngs, self._target_draws + n)
            targets = self._targets_of_draws(unit[:, :self._target_draws], coefficients)
            return targets, self._uniform(unit[:, self._target_draws:], -self.init_noise, self.init_noise)
        targets = self._sample_target_forces(rngs, coefficients) if given is None else given
        noise = self._uniform(self._unit_draws(rngs, n), -self.init_noise, self.init_noise)
        return targets, noise

    #: doubles a target takes when that number is fixed (0: rejection sampling, :meth:`_sample_target_forces`)
    _target_draws = 0

    def _targets_of_draws(self, unit: np.ndarray, coefficients: Any) -> np.ndarray:
        raise NotImplementedError

    def _measure(self, state: Any, target_position: np.ndarray, target_axis: np.ndarray,
                 prev_action: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Observations (B, dim) float32 and the info measurements (arrays over B) of a batched
        backend state (``backend.batch``: all its envs, or those in ``rows``), with their targets
        (B, 3) and last actions (B, n_cables)."""
        tip, axis, forces = state.tip_position, state.tip_axis, state.forces
        ratio, theta, pulls, failed = state.yield_ratio, state.theta, state.pulls, state.failed
        end = state.proximal_end if self.n_cables == 4 else None
        if rows is not None:
            tip, axis, forces, ratio, theta, pulls, failed = (
                v[rows] for v in (tip, axis, forces, ratio, theta, pulls, failed))
            end = None if end is None else end[rows]
        d_pos, d_axis = target_position - tip, target_axis - axis
        # sums over the short last axis as products with ones: numpy's reductions along a short
        # inner axis are ~30x slower than a matrix-vector product at thousands of envs
        err_mm = np.sqrt((d_pos * d_pos) @ _ONES3)
        # the angle between unit vectors from their chord: 2 asin(|a − b|/2), accurate near 0
        err_deg = np.arcsin(np.minimum(0.5 * np.sqrt((d_axis * d_axis) @ _ONES3), 1.0)) * _DEG_PER_HALF_RAD
        max_ratio = ratio[..., 0]
        for k in range(1, ratio.shape[-1]):
            max_ratio = np.maximum(max_ratio, ratio[..., k])
        if self.target == "position":
            success, e = err_mm < self.success_threshold_mm, err_mm
        elif self.target == "direction":
            success, e = err_deg < self.success_threshold_deg, err_deg
        else:
            success = (err_mm < self.success_threshold_mm) & (err_deg < self.success_threshold_deg)
            e = err_mm + err_deg
        info = {
            "tip_error_mm": err_mm,
            "axis_error_deg": err_deg,
            "task_error": e,
            "is_success": success,
            "yield_ratio": max_ratio,
            "yielded": max_ratio > 1.0,
            "cable_forces_n": forces,
            "bending_angles_deg": theta * _DEG_PER_RAD,
            "solver_failed": failed,
        }
        if hasattr(state, "out_of_range"):  # a learned backend: outside its training ranges
            info["learned_out_of_range"] = state.out_of_range if rows is None else state.out_of_range[rows]
        parts = [tip, axis, target_position, target_axis, d_pos, d_axis, prev_action,
                 forces / self.max_force, pulls / self.max_pull]
        if end is not None:
            parts.append(end)
        space = self.observation_space
        obs, info["obs_clipped"] = _observation(parts, space.low, space.high)
        return obs, info

    def _reward_terms(self, task_error: np.ndarray, action: np.ndarray, yielded: np.ndarray) -> dict[str, np.ndarray]:
        """The reward's terms (arrays over B) for the judged errors, clipped actions (B, n) and yields."""
        return {
            "reward_distance": -self.distance_weight * task_error,
            "reward_ctrl": (-self.ctrl_weight / self.n_cables) * ((action * action) @ self._ones_per_cable),
            "reward_yield": np.where(yielded, -self.yield_penalty, 0.0),
        }

    def _errors(self) -> dict[str, Any]:
        _, info = self._measure(self.backend.batch, self._target_position, self._target_axis, self._prev_action)
        return _info_row(info, 0)

    def _obs(self) -> np.ndarray:
        obs, _ = self._measure(self.backend.batch, self._target_position, self._target_axis, self._prev_action)
        return obs[0]

    # --- gym API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        randomized = self._begin_episode()
        options = dict(options or {})
        target_forces = options.pop("target_forces", None)
        tip_load = options.pop("tip_load", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: {list(_RESET_OPTIONS)}")
        load = self.tip_load if tip_load is None else self._checked_tip_load(tip_load, 1)[0]
        if (load != self._episode_tip_load).any():
            self.backend.set_tip_load(load)
            self._episode_tip_load = load
        given = None if target_forces is None else self._checked_target_forces(target_forces, 1)
        batch = self.backend.batch
        targets, noise = self._episode_start([self.np_random], batch.coefficients, given)
        self._target_forces = targets[0]
        self._target_position, self._target_axis = batch.pose_of_forces(targets, _ROW0)
        if self.action_mode == "force":
            batch.reset(_ROW0, forces=noise * self.max_force)
        else:
            batch.reset(_ROW0, pulls=noise * self.max_pull)
        self._prev_action = np.zeros((1, self.n_cables))
        self._trace = [self.backend.tip_position()] if self.render_mode is not None else []
        obs, info = self._measure(batch, self._target_position, self._target_axis, self._prev_action)
        info = _info_row(info, 0)
        info["randomized"] = randomized
        info["target_forces_n"] = self._target_forces.copy()
        return obs[0], info

    def _checked_tip_load(self, value: Any, n: int) -> np.ndarray:
        """A tip load (kwarg or ``options["tip_load"]``) as (n, 6): one row for all, or one per env."""
        try:
            load = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"tip_load must be 6 finite values (F_x, F_y, F_z N, M_x, M_y, M_z N·mm), "
                             f"got {value!r}") from None
        if load.size == 6:
            load = np.broadcast_to(load.reshape(6), (n, 6))
        if load.shape != (n, 6) or not np.all(np.isfinite(load)):
            raise ValueError(f"tip_load must be 6 finite values (F_x, F_y, F_z N, M_x, M_y, M_z N·mm), got {value!r}")
        if self.action_mode != "force" and np.any(load != 0.0):
            raise ValueError("tip_load needs action_mode='force' (the displacement mode's tension solve is unloaded)")
        return load.copy()

    def _checked_target_forces(self, value: Any, n: int) -> np.ndarray:
        """``options["target_forces"]`` as (n, n_cables) N: one row for all, or one per env."""
        try:
            tf = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"target_forces must be {self.n_cables} finite values (N), got {value!r}") from None
        k = self.n_cables
        if tf.size == k:
            tf = np.broadcast_to(tf.reshape(k), (n, k))
        if tf.shape != (n, k) or not np.all(np.isfinite(tf)):
            raise ValueError(f"target_forces must be {k} finite values (N), got {value!r}")
        return tf.copy()

    def _checked_action(self, action: Any) -> np.ndarray:
        """``action`` as a new float array of the action space's shape, finite; else ValueError
        saying what an action must be. Clipping into [-1, 1] is the step's."""
        shape = self.action_space.shape
        try:
            a = np.array(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be {shape[0]} numbers, shape {shape}, got {action!r}") from None
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape} (one value per cable pair), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        return a

    def step(self, action: np.ndarray):
        a = self._checked_action(action).reshape(1, self.n_cables)
        np.minimum(np.maximum(a, -1.0, out=a), 1.0, out=a)  # as documented: clipped into the space
        batch = self.backend.batch  # the backend's own state (a batch of one): the command is checked
        batch.step(a * self._action_scale, mode=self.action_mode)
        self._prev_action = a
        obs, info = self._measure(batch, self._target_position, self._target_axis, a)
        info = _info_row(info, 0)
        # :meth:`_reward_terms` on the row's floats: the same products, so the same bits
        info["reward_distance"] = distance = -self.distance_weight * info["task_error"]
        info["reward_ctrl"] = ctrl = (-self.ctrl_weight / self.n_cables) * ((a * a) @ self._ones_per_cable).item(0)
        info["reward_yield"] = penalty = -self.yield_penalty if info["yielded"] else 0.0
        # the vector env's sum, in the same order, on the row's floats
        reward = distance + ctrl + penalty
        if self.render_mode is not None:
            self._trace.append(self.backend.tip_position())
        return obs[0], reward, info["yielded"], False, info

    # --- evaluation ---------------------------------------------------------------------
    def episode_metrics(self, infos: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        """success (last step), final and mean tip errors (mm, deg), yielded, steps_to_success."""
        if not infos:
            return {}
        err = np.array([i["tip_error_mm"] for i in infos])
        deg = np.array([i["axis_error_deg"] for i in infos])
        ok = np.array([i["is_success"] for i in infos])
        return {
            "success": float(ok[-1] and not infos[-1]["yielded"]),
            "final_error_mm": float(err[-1]),
            "final_error_deg": float(deg[-1]),
            "mean_error_mm": float(err.mean()),
            "yielded": float(any(i["yielded"] for i in infos)),
            "steps_to_success": float(np.argmax(ok) + 1 if ok.any() else len(infos)),
            "solver_failures": float(sum(bool(i["solver_failed"]) for i in infos)),
        }

    # --- rendering ----------------------------------------------------------------------
    #: colours of the joints by their peak stress (σ/σ_y): healthy (proximal, distal), near yield, yielded
    _HEALTHY = ("tab:blue", "tab:cyan")
    _NEAR_YIELD, _YIELDED = "tab:orange", "tab:red"

    def _joint_points(self) -> list[tuple[np.ndarray, float]]:
        """Centre-line points (k, 3) of each joint with its yield ratio."""
        raise NotImplementedError

    def _joint_colour(self, k: int, ratio: float) -> str:
        return self._YIELDED if ratio > 1.0 else self._NEAR_YIELD if ratio > 0.8 else self._HEALTHY[k % 2]

    def _make_scene(self, canvas: Any) -> None:
        """The figure's artists, made on the first frame; later frames update their data."""
        from matplotlib.lines import Line2D

        from cj_envs.rendering import TextFields

        ax, fig = canvas.ax, canvas.figure
        ax.set_position([0.0, 0.13, 1.0, 0.78])
        L = self._total_length()
        side = 0.75 * L  # the tip stays within ~0.7 L sideways at the largest bends
        ax.set_xlim(-side, side)
        ax.set_ylim(-side, side)
        ax.set_zlim(-10, L + 8)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.plot([0, 0], [0, 0], [-10, 0], color="k", lw=8)  # the assembly part
        empty = np.zeros((0, 3))
        canvas.animate("trail", ax.plot(*empty.T, color="tab:blue", lw=1, alpha=0.4)[0])
        for k in range(self.n_cables // 2):
            canvas.animate(f"joint{k}", ax.plot(*empty.T, lw=6, solid_capstyle="butt")[0])
        canvas.animate("tool", ax.plot(*empty.T, color="dimgray", lw=3)[0])
        canvas.animate("target_axis", ax.plot(*empty.T, "--", color="tab:green", lw=2)[0])
        canvas.animate("target", ax.plot(*empty.T, "o", color="tab:green", ms=8)[0])
        n = self.n_cables
        longest = max(len(m) for m in MATERIALS) * (n // 2) + 3 * (n // 2 - 1)  # "proximal + distal"
        TextFields(canvas, "title", "tip error {tip:6.2f} mm   axis error {axis:5.1f}°   peak σ/σ_y = {ratio:4.2f}\n"
                   f"cable tensions [{{forces:{6 * n - 1}s}}] N   {{material:<{longest}s}}", fontsize=9)
        names = ("joint",) if self.n_cables == 2 else ("proximal joint", "distal joint")
        handles = [Line2D([], [], color=self._HEALTHY[k], lw=5, label=f"{name}, σ/σ_y ≤ 0.8")
                   for k, name in enumerate(names)]
        handles += [
            Line2D([], [], color=self._NEAR_YIELD, lw=5, label="0.8 < σ/σ_y ≤ 1 (near yield)"),
            Line2D([], [], color=self._YIELDED, lw=5, label="σ/σ_y > 1 (yielded: episode ends)"),
            Line2D([], [], color="dimgray", lw=3, label="tip axis (8 mm)"),
            Line2D([], [], color="tab:green", marker="o", ls="--", lw=2, label="target position, axis"),
            Line2D([], [], color="tab:blue", lw=1, alpha=0.5, label="tip trail"),
        ]
        fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=7.5, frameon=False)

    def _render_frame(self) -> np.ndarray:
        from cj_envs.rendering import set_line_3d

        mujoco_render = getattr(self.backend, "render", None)
        if self.backend_name == "mujoco" and callable(mujoco_render):
            # MuJoCo's own 3D frame of the rest state, with the target as its green marker
            return mujoco_render(640, 480, target=self._target_position[0])
        canvas = self._get_canvas(projection="3d")
        if not canvas.has_scene:
            self._make_scene(canvas)
        art = canvas.artists
        for k, (pts, ratio) in enumerate(self._joint_points()):
            set_line_3d(art[f"joint{k}"], pts)
            art[f"joint{k}"].set_color(self._joint_colour(k, ratio))
        tip, axis = self.backend.tip_position(), self.backend.tip_axis()
        set_line_3d(art["tool"], np.stack([tip, tip + 8.0 * axis]))  # the distal functional part
        tgt, tgt_axis = self._target_position[0], self._target_axis[0]
        set_line_3d(art["target"], tgt)
        set_line_3d(art["target_axis"], np.stack([tgt, tgt + 8.0 * tgt_axis]))
        set_line_3d(art["trail"], np.array(self._trace) if len(self._trace) > 1 else np.zeros((0, 3)))
        e = self._errors()
        canvas.texts["title"].set(tip=e["tip_error_mm"], axis=e["axis_error_deg"], ratio=e["yield_ratio"],
                                  forces=" ".join(f"{f:5.1f}" for f in e["cable_forces_n"]), material=self._title())
        return canvas.frame()

    def _title(self) -> str:
        return ""


class HelicalReachEnv(_HelicalReachBase):
    """One cable-driven helical joint reaching a target (see the module docstring)."""

    system = "helical"
    params_class = HelicalJointParams
    config_name = "HelicalReach"
    n_cables = 2
    targets = ("position", "direction")
    eval_protocol = EvalProtocol(
        n_episodes=50,
        seed=50_000,
        env_kwargs={"target": "position"},
        primary_metric="final_error_mm",
        higher_is_better=False,
        report_metrics=("final_error_mm", "success", "mean_error_mm", "yielded"),
        description="50 reachable targets, 50 steps each; tip position error (mm) at the last step, "
        "success = within 1 mm without yielding",
    )

    def __init__(
        self,
        *,
        material: str | None = None,
        action_mode: str = "force",
        target: str = "position",
        max_force: float = 30.0,
        max_pull: float | None = None,
        force_rate: float = 200.0,
        control_frequency: float = 20.0,
        target_force_fraction: float = 0.9,
        init_noise: float = 0.05,
        success_threshold_mm: float = 1.0,
        success_threshold_deg: float = 2.0,
        distance_weight: float = 0.1,
        ctrl_weight: float = 0.01,
        yield_penalty: float = 100.0,
        tip_load: Sequence[float] | None = None,
        params: HelicalJointParams | None = None,
        backend: str = "analytic",
        backend_kwargs: Mapping[str, Any] | None = None,
        randomization: str | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if params is not None and material is not None:
            raise ValueError("give either material= or params=, not both")
        if material is not None and material not in MATERIALS:
            raise ValueError(f"unknown material {material!r}; known: {', '.join(MATERIALS)}")
        if params is None:
            params = HelicalJointParams.from_material(material or "TC4")
        super().__init__(
            params=params, action_mode=action_mode, target=target, max_force=max_force, max_pull=max_pull,
            force_rate=force_rate, control_frequency=control_frequency,
            target_force_fraction=target_force_fraction, init_noise=init_noise,
            success_threshold_mm=success_threshold_mm, success_threshold_deg=success_threshold_deg,
            distance_weight=distance_weight, ctrl_weight=ctrl_weight, yield_penalty=yield_penalty,
            tip_load=tip_load, backend=backend, backend_kwargs=backend_kwargs, randomization=randomization,
            render_mode=render_mode,
        )

    def _total_length(self) -> float:
        return self.nominal_params.l_0

    def _pull_per_newton(self) -> float:
        p = self.nominal_params
        return p.axial_compliance + 0.5 * p.D * p.bending_compliance

    _target_draws = 2  # a point of the disc

    def _sample_target_forces(self, rngs: Sequence[np.random.Generator], coefficients: hj.JointCoefficients
                              ) -> np.ndarray:
        return self._targets_of_draws(self._unit_draws(rngs, 2), coefficients)

    def _targets_of_draws(self, unit: np.ndarray, coefficients: hj.JointCoefficients) -> np.ndarray:
        radius = self.target_force_fraction * np.minimum(self.max_force, self._elastic_force(coefficients))
        return self._disc(unit[:, 0], unit[:, 1], radius)

    def _joint_points(self) -> list[tuple[np.ndarray, float]]:
        be = self.backend
        p = self.params
        f = be.cable_forces()
        length = p.l_0 - float(hj.axial_compression(f[0], f[1], p))
        u = np.linspace(0.0, 1.0, 40)
        frames = hj.arc_transform(be.bending_angles()[0] * u, be.bending_planes()[0], length * u)
        return [(frames[:, :3, 3], float(be.yield_ratios()[0]))]

    def _title(self) -> str:
        return f"{self.params.material}"


class HelicalReach2Env(_HelicalReachBase):
    """The two-joint series of Fig. 16 reaching a target (see the module docstring)."""

    system = "helical_series"
    params_class = HelicalSeriesParams
    config_name = "HelicalReach2"
    n_cables = 4
    targets = ("position", "pose")
    eval_protocol = EvalProtocol(
        n_episodes=50,
        seed=60_000,
        env_kwargs={"target": "position"},
        primary_metric="final_error_mm",
        higher_is_better=False,
        report_metrics=("final_error_mm", "success", "mean_error_mm", "yielded"),
        description="50 reachable targets of the two-joint series, 50 steps each; tip position error (mm) "
        "at the last step, success = within 1 mm without yielding",
    )

    def __init__(
        self,
        *,
        proximal_material: str | None = None,
        distal_material: str | None = None,
        action_mode: str = "force",
        target: str = "position",
        max_force: float = 30.0,
        max_pull: float | None = None,
        force_rate: float = 200.0,
        control_frequency: float = 20.0,
        target_force_fraction: float = 0.9,
        init_noise: float = 0.05,
        success_threshold_mm: float = 1.0,
        success_threshold_deg: float = 2.0,
        distance_weight: float = 0.1,
        ctrl_weight: float = 0.01,
        yield_penalty: float = 100.0,
        tip_load: Sequence[float] | None = None,
        params: HelicalSeriesParams | None = None,
        backend: str = "analytic",
        backend_kwargs: Mapping[str, Any] | None = None,
        randomization: str | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if params is not None and (proximal_material is not None or distal_material is not None):
            raise ValueError("give either proximal_material=/distal_material= or params=, not both")
        for name, m in (("proximal_material", proximal_material), ("distal_material", distal_material)):
            if m is not None and m not in MATERIALS:
                raise ValueError(f"unknown {name} {m!r}; known: {', '.join(MATERIALS)}")
        if params is None:
            params = HelicalSeriesParams()
            if proximal_material is not None:
                params = params.with_proximal_material(proximal_material)
            if distal_material is not None:
                params = params.with_distal_material(distal_material)
        super().__init__(
            params=params, action_mode=action_mode, target=target, max_force=max_force, max_pull=max_pull,
            force_rate=force_rate, control_frequency=control_frequency,
            target_force_fraction=target_force_fraction, init_noise=init_noise,
            success_threshold_mm=success_threshold_mm, success_threshold_deg=success_threshold_deg,
            distance_weight=distance_weight, ctrl_weight=ctrl_weight, yield_penalty=yield_penalty,
            tip_load=tip_load, backend=backend, backend_kwargs=backend_kwargs, randomization=randomization,
            render_mode=render_mode,
        )

    def _total_length(self) -> float:
        p = self.nominal_params
        return p.proximal.l_0 + p.spacer_length + p.distal.l_0

    def _pull_per_newton(self) -> float:
        return float(hj.series_cable_displacements(np.array([0.0, 0.0, 1.0, 0.0]), self.nominal_params)[4])

    def _sample_target_forces(self, rngs: Sequence[np.random.Generator], coefficients: hj.SeriesCoefficients
                              ) -> np.ndarray:
        """Distal forces in a disc; the proximal joint's bending force (its own cables plus the
        distal ones turned into its frame) in a disc, its own cable tensions within max_force:
        rejection sampling, each env drawing 4 doubles per try until one passes (at most 50, then
        the last try clipped), in rounds over the envs still drawing."""
        c = coefficients
        frac = self.target_force_fraction
        limit = frac * self.max_force
        B = len(rngs)
        rows = np.arange(B)
        full = np.ones(B)
        r2 = frac * np.minimum(self.max_force, self._elastic_force(c.distal)) * full
        r1 = frac * self._elastic_force(c.proximal) * full
        co, so = np.asarray(c.cos_offset) * full, np.asarray(c.sin_offset) * full
        out = np.empty((B, 4))
        todo = rows
        for _ in range(50):
            unit = self._unit_draws([rngs[j] for j in todo], 4)
            f2 = self._disc(unit[:, 0], unit[:, 1], r2[todo])
            b1 = self._disc(unit[:, 2], unit[:, 3], r1[todo])
            c_t, s_t = co[todo], so[todo]
            f1 = b1 - _stack_columns(c_t * f2[:, 0] - s_t * f2[:, 1], s_t * f2[:, 0] + c_t * f2[:, 1])
            inside = np.all(np.abs(f1) <= limit, axis=1)
            out[todo, :2], out[todo, 2:] = np.clip(f1, -limit, limit), f2  # the clipped try stands if none passes
            todo = todo[~inside]
            if todo.size == 0:
                break
        return out

    def _joint_points(self) -> list[tuple[np.ndarray, float]]:
        cfg = hj.series_configuration(self.backend.cable_forces(), self.params)
        p = self.params
        u = np.linspace(0.0, 1.0, 30)
        prox, dist = p.effective_proximal, p.effective_distal
        F1 = hj.arc_transform(cfg.theta[0] * u, cfg.beta[0], (prox.l_0 - cfg.compression[0]) * u)
        base2 = cfg.proximal_tip.copy()
        base2[:3, 3] += p.spacer_length * base2[:3, 2]
        c, s = math.cos(p.cable_offset), math.sin(p.cable_offset)
        mount = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        F2 = base2 @ mount @ hj.arc_transform(cfg.theta[1] * u, cfg.beta[1], (dist.l_0 - cfg.compression[1]) * u)
        return [(F1[:, :3, 3], float(cfg.yield_ratio[0])), (F2[:, :3, 3], float(cfg.yield_ratio[1]))]

    def _title(self) -> str:
        return f"{self.params.proximal.material} + {self.params.distal.material}"


# ------------------------------------------------------------------------------------------
# native vector envs: the same task code over the backend's batched physics
# ------------------------------------------------------------------------------------------


class _HelicalReachVectorBase(CJVectorEnv):
    """``num_envs`` copies of a helical reach env stepped as one batch (see
    :mod:`cj_envs.envs.vector`). Observation, reward and info come from the single env's own
    batched methods (``_measure``, ``_reward_terms``) called on the template env; the physics is
    its backend's :meth:`~cj_envs.backends.helical.HelicalBackend.batched` form with per-env
    params. A reset draws, per env and from its generator, the randomized params, then the target
    forces, then the initial tensions or pulls, as the single env's ``reset`` does; its target
    poses and equilibria are solved as one batch over the envs being reset.
    """

    template: _HelicalReachBase

    def _setup(self) -> None:
        t = self.template
        batched = getattr(t.backend, "batched", None)
        if batched is None:
            raise ValueError(f"backend {t.backend_name!r} has no batched form; use vectorization_mode='sync'")
        n, k = self.num_envs, t.n_cables
        self.batch = batched(n)
        self.target_position = np.zeros((n, 3))  # mm
        self.target_axis = np.zeros((n, 3))
        self.target_forces = np.zeros((n, k))  # N
        self.prev_action = np.zeros((n, k))

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        t = self.template
        options = dict(options)
        given = options.pop("target_forces", None)
        tip_load = options.pop("tip_load", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: {list(_RESET_OPTIONS)}")
        given = None if given is None else t._checked_target_forces(given, len(idx))
        loads = (np.broadcast_to(t.tip_load, (len(idx), 6)) if tip_load is None
                 else t._checked_tip_load(tip_load, len(idx)))
        if np.any(loads != self.batch.tip_load[idx]):
            self.batch.set_tip_load(loads, idx)
        rngs = [self.rngs[i] for i in idx]
        if self.randomizer.active:  # per env: the params are drawn first, from its generator
            params, draws = [], []
            for i in idx:
                p, draw = self.draw_params(int(i))
                params.append(p)
                draws.append(draw)
            self.batch.set_params(params, idx)
        else:
            draws = []
        targets, noise = t._episode_start(rngs, self.batch.coefficients_of(idx), given)
        self.target_forces[idx] = targets
        self.target_position[idx], self.target_axis[idx] = self.batch.pose_of_forces(targets, idx)
        if t.action_mode == "force":
            self.batch.reset(idx, forces=noise * t.max_force)
        else:
            self.batch.reset(idx, pulls=noise * t.max_pull)
        self.prev_action[idx] = 0.0
        obs, info = t._measure(self.batch, self.target_position[idx], self.target_axis[idx], self.prev_action[idx],
                               rows=idx)
        # one column per key (the base merges them without a per-env loop)
        columns: dict[str, Any] = dict(info)
        # without randomization every draw is {}: one empty mapping merges as the per-env ones would
        columns["randomized"] = draws if self.randomizer.active else {}
        columns["target_forces_n"] = targets.copy()
        return obs, columns

    def _step_envs(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        # every env steps (no generator is drawn from): the rows of the inactive ones are discarded
        t = self.template
        a = np.minimum(np.maximum(actions, -1.0), 1.0)
        self.batch.step(a * t._action_scale, mode=t.action_mode)
        self.prev_action = a
        obs, info = t._measure(self.batch, self.target_position, self.target_axis, a)
        terms = t._reward_terms(info["task_error"], a, info["yielded"])
        info.update(terms)
        reward = terms["reward_distance"] + terms["reward_ctrl"] + terms["reward_yield"]
        return obs, reward, info["yielded"], info


class HelicalReachVectorEnv(_HelicalReachVectorBase):
    """Native vector env of ``cj_envs/HelicalReach-v0`` (``gym.make_vec``'s default for it)."""

    single_env_class = HelicalReachEnv


class HelicalReach2VectorEnv(_HelicalReachVectorBase):
    """Native vector env of ``cj_envs/HelicalReach2-v0`` (``gym.make_vec``'s default for it)."""

    single_env_class = HelicalReach2Env
