"""``cj_envs/HybridArmReach-v0`` and its goal variants: bring the jaw tip of the shaft-driven
rigid-flexible hybrid arm to a target.

## Description

The hybrid arm of MODELS.md §S (paper ``001``): two flexible segments of spacer disks on a NiTi
backbone, bent by six pulled flexible shafts (paths 1-3 through both segments, 4-6 ending at
the proximal one), a rigid wrist (pitch, roll, grip) on the distal disk, and a linear
insertion joint. The arm is quasi-static: every control step sets the shaft tensions, the wrist
angles and the insertion, and the statics model (:mod:`cj_envs.models.hybrid_arm`) gives the
equilibrium shape, gravity (along −y) included.

The task: bring the point between the jaw tips within ``success_threshold_mm`` (2 mm) of a
target, optionally also aligning the approach direction (the jaw axis) with a target direction.
Targets are sampled *by sampling an actuation* (uniform tensions, pitch, roll, insertion) and
taking its tip pose under this episode's params, so every target is reachable.

Three IDs share this module:

* ``cj_envs/HybridArmReach-v0``: a flat observation, dense reward −distance (mm);
* ``cj_envs/HybridArmReachGoal-v0``: a goal env (``Dict`` observation with ``observation``,
  ``achieved_goal``, ``desired_goal`` and a vectorized ``compute_reward``) with the sparse
  reward ``−(d >= threshold)``, for SB3's ``HerReplayBuffer``, like gymnasium-robotics' Fetch;
* ``cj_envs/HybridArmReachGoalDense-v0``: the same goal env with the dense reward −d.

## Action Space

``Box(-1, 1, (m + 3,), float32)``; m = 6 shafts for the default arm (9 actions). With
``action_mode="delta"`` (default) an action is an increment of the current set point:
``a·tension_step_n`` per shaft, ``a·pitch_step_deg``, ``a·roll_step_deg``,
``a·insertion_step_mm``, each clipped to its range. With ``action_mode="absolute"`` it is the
set point itself, mapped linearly onto the range. Entries outside [-1, 1] are clipped into it
(so 3.0 acts as 1.0); an action of another shape, a non-numeric or a non-finite one is refused
with a ``ValueError`` that names the action and the expected shape.

| Num   | Action                                   | Min | Max | Unit                                |
|-------|------------------------------------------|-----|-----|-------------------------------------|
| 0-5   | shaft tension at the motor, shafts 1-6   | -1  | 1   | N (range [pretension, max_tension]) |
| 6     | wrist pitch                              | -1  | 1   | rad (range ±pitch_range_deg)        |
| 7     | wrist roll                               | -1  | 1   | rad (range ±180°)                   |
| 8     | insertion                                | -1  | 1   | mm (range [0, 60])                  |

Shafts only pull: tensions stay within [pretension = 2 N, max_tension = 50 N] at the motors; the
shaped guide tubes pass 1.64-15.22 N of them to the arm's base (a capstan whose friction grows
with the tension, fitted to the paper's 10 → 6.96 N and 50 → 15.22 N:
:func:`~cj_envs.models.hybrid_arm.transmitted_tension`). Roll turns the jaws about their own axis: it
moves neither the tip point nor the approach direction (it is there for the jaw orientation).

## Observation Space

``HybridArmReach-v0``: ``Box(low, high, (27 + 3k,), float32)`` (k marker disks, default the
last disk of each segment: 33 entries), clipped to finite bounds derived from the nominal arm.

| Num       | Observation                                              | Unit |
|-----------|----------------------------------------------------------|------|
| 0-2       | tip position (between the jaw tips)                      | mm   |
| 3-5       | target position                                          | mm   |
| 6-8       | e = target − tip                                         | mm   |
| 9-11      | e / (abs(e) + success_threshold_mm): soft-saturated error | –    |
| 12-14     | approach direction of the jaws (unit vector)             | –    |
| 15-17     | target approach direction (unit vector)                  | –    |
| 18-23     | shaft tension set points (motor side)                    | N    |
| 24-25     | wrist pitch, roll                                        | rad  |
| 26        | insertion                                                | mm   |
| 27-...    | marker disk centres (the paper's optical markers)        | mm   |

Rows 9-11 are linear (slope 1/threshold) within a few millimetres and the error's direction far
away: a normalized millimetre error alone is ~0.05 near the target, too small for a policy to
be precise on.

Goal variants: ``observation`` holds rows 0-2, 12-14 and 18-… (the robot's own state; nothing
that depends on the goal, which HER relabels), ``achieved_goal`` the tip position (plus its
approach direction when ``approach_direction``), ``desired_goal`` the target (plus the target
direction).

## Rewards

``reward_type="dense"`` (Reach-v0, GoalDense-v0): ``reward = reward_distance +
reward_orientation`` with ``reward_distance = −distance_weight · d`` (d = tip error in mm) and
``reward_orientation = −orientation_weight · angle`` (degrees; 0 unless ``approach_direction``).
``reward_type="sparse"`` (Goal-v0): ``reward_success = −1`` until the step is a success, then 0.
``info`` holds every term, ``tip_error_mm``, ``approach_error_deg``, ``is_success``,
``solver_failed``, ``solver_residual`` (N·mm), with ``backend="mujoco"`` ``settle_steps`` and
``settled`` (its settle loop), and ``obs_clipped``: some observation entry lay
outside the observation bounds and was clipped into them (e.g. a target given through
``reset(options=...)`` beyond the arm's reach, or a shape the nominal bounds do not hold), so the
observation does not show the state exactly.

## Starting State

Every shaft at the pretension, wrist straight, insertion 0 (the arm droops under its weight);
with ``random_start=True`` a random actuation like the targets'.

## Episode End

No termination; truncation after 100 steps through ``max_episode_steps``. If the statics
solver fails on a step, the arm keeps its previous state and set point and
``info["solver_failed"]`` is True (it never returns NaN).

## Arguments

* ``action_mode``: ``"delta"`` (default) or ``"absolute"``.
* ``reward_type``: ``"dense"`` (default) or ``"sparse"``.
* ``success_threshold_mm`` (2.0); ``approach_direction`` (False) and ``approach_tolerance_deg``
  (10.0): with it, success also needs the jaw axis within the tolerance of the target direction.
* ``distance_weight`` (1.0 per mm), ``orientation_weight`` (0.1 per degree).
* ``max_tension`` (50.0 N at the motor: the paper's largest, 15.22 N at the base),
  ``tension_step_n`` (1.0), ``pitch_step_deg`` (3.0), ``roll_step_deg`` (12.0),
  ``insertion_step_mm`` (1.5), ``pitch_range_deg`` (90.0): a full action moves the tip by a few
  mm, so a policy's imprecision costs little near the target, and the whole range is still
  crossed within 50 steps.
* ``marker_disks`` (None: the last disk of each segment), ``random_start`` (False).
* ``params`` (:class:`~cj_envs.models.hybrid_arm.HybridArmParams`, e.g. its
  ``single_segment()`` preset), ``backend`` ("analytic"), ``backend_kwargs`` (``gravity``,
  ``tip_load``, ``tol``, ``max_iter``, ``kinematics`` ("pcc" or "cosserat") and ``engine``:
  ``"auto"`` (default; the compiled PCC solve when numba, the ``fast`` extra, is installed),
  ``"numpy"`` or ``"numba"``, equal to rounding; ``threads``, numba only, default 1: the native
  vector env's batch of ≥ 256 arms over that many threads), ``randomization`` (preset name or
  spec), ``render_mode`` ("rgb_array": 640 × 480 frames of the arm (backbone, disks, rigid
  base, wrist and jaws, tip trail) and the target with both approach directions, in a box
  around the start shape and the target that grows only when the arm leaves it, equal scales; a
  close-up of the jaws; the shaft tensions at the motors and at the arm's base; about 13 ms a
  frame; with ``backend="mujoco"``, MuJoCo's own
  640 × 480 frame from its ``side`` camera, the target a green marker).
* ``backend="mujoco"`` (the ``mujoco`` extra; :mod:`cj_envs.backends.mujoco_hybrid_arm`): the
  backbone as ball-jointed links per 12.5 mm unit (with a twist hinge for the rod's GJ), the
  disks with their masses, the six shafts as spatial tendons through the disk holes, the wrist
  and insertion on position drives, run to rest every step (``info`` adds ``settle_steps`` and
  ``settled``); tip within 0.45 % / 0.57 % (median / p95) of the 143 mm arm of the Cosserat
  statics. ``backend_kwargs``: ``gravity`` (True), ``tip_load`` (None: (3,) N or (6,) N and
  N·mm, world frame, at the jaw tip), ``links_per_unit`` (1), ``torsion`` (``"elastic"``, the
  Cosserat rod's; ``"rigid"``, the PCC model's), ``chord_correction`` (True), ``settle_tol``
  (1e-7 rad, m for the slide), ``max_settle_steps`` (3000), the generator's ``timestep`` (s),
  ``omega`` (rad/s), ``damping_ratio``, ``mass_scale``, ``wrist_kp``, ``insertion_kp``, and
  ``dynamic`` (False; True: real masses and gravity, each step ``control_dt``, 0.02 s, of real
  time, so the arm sways). Accuracy, speed and how to choose: docs/MUJOCO.md;
  ``cj_envs/HybridArmReachPort-v0`` is the MuJoCo-only port and tissue scene.
* ``reset(options=...)``: ``{"target": (3,) mm, "target_approach": (3,)}`` to give the target.

Every argument is checked when the env is made, each error naming it: numbers must be real
(a string, None, a bool or an array is a ``TypeError``), finite and within their ranges
(``ValueError``; lengths, angles, steps and ``max_tension`` above the pretension, weights >= 0,
``approach_tolerance_deg`` <= 180, ``pitch_range_deg`` within the wrist's limit); ``marker_disks``
integers (not floats) in 0..n_units; ``approach_direction`` and ``random_start`` bools;
``backend_kwargs`` a mapping whose ``tol`` (> 0), ``max_iter`` (an integer >= 1), ``gravity``
(a bool), ``tip_load`` (3 or 6 finite values) and ``engine`` (one of ``ENGINES``) are checked alike.

## Version History

* v0: initial version.
* v0, revised with issue 13 (paper fidelity; the ID was kept, so results from before it are not
  comparable): the guide tube's tension-dependent loss (was ``exp(−0.1·π/2)`` = 0.855), motor
  tensions up to 50 N in steps of 1 N (were 20 N and 0.5 N), shafts 5 and 6 at 300° and 180°
  (were 180° and 300°), the arm 15.75 mm further along z (the rigid base stretch that makes the
  paper's 140.75 mm overall length).
* v0, later, with the same physics and task: actions of another shape are refused (a (9,)-sized
  action of shape (3, 3) was reshaped), out-of-range ones clipped as documented;
  ``info["obs_clipped"]``; every argument checked when the env is made; 640 × 480 frames drawn as
  an updated scene.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from cj_envs.backends.hybrid_arm import Actuation, AnalyticHybridArmBackend
from cj_envs.envs.base import CJEnv
from cj_envs.envs.vector import CJVectorEnv
from cj_envs.evaluation import EvalProtocol
from cj_envs.models._params import stack_params
from cj_envs.models.hybrid_arm import ENGINES, HybridArmParams, _cross, solve_statics_batch, transmitted_tension

__all__ = ["HybridArmReachEnv", "HybridArmReachGoalEnv", "HybridArmReachVectorEnv", "HybridArmReachGoalVectorEnv"]

_DEG = math.pi / 180.0
_MAX_TARGET_TRIES = 20


def _norm(x: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` of a float array, by its own formula (the same bits)
    without its argument handling, which costs more than the sum on a few rows."""
    return np.sqrt(np.add.reduce(x * x, axis=-1, keepdims=keepdims))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors (..., 3), degrees (atan2 form: accurate near 0 and 180°)."""
    cross = _norm(_cross(a, b))  # (np.cross costs ~10 µs a call on small arrays)
    return np.degrees(np.arctan2(cross, np.add.reduce(a * b, axis=-1)))  # np.sum's reduction, no wrapper


def _number(name: str, value: Any, *, low: float, high: float = math.inf, low_open: bool = True) -> float:
    """Kwarg ``name`` as a float: a real number (not a bool, a string, None or an array), finite
    and in its range; else a TypeError or ValueError naming it."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not (math.isfinite(v) and (v > low if low_open else v >= low) and v <= high):
        bound = f"{'>' if low_open else '>='} {low:g}" + (f" and <= {high:g}" if high < math.inf else "")
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def _integer(name: str, value: Any, *, low: int, high: int | None = None) -> int:
    """Kwarg ``name`` as an int in [low, high]: an integer type (a float, even 3.0, is refused: a
    count or an index given as a float is a slip); else an error naming it."""
    span = f"in {low}..{high}" if high is not None else f">= {low}"
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer {span}, got {value!r} ({type(value).__name__})")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{name} must be an integer {span}, got {value!r}")
    return int(value)


def _flag(name: str, value: Any) -> bool:
    """Kwarg ``name`` as a bool (``"False"`` would be true: only bools are taken)."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")
    return bool(value)


def _choice(name: str, value: Any, options: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in options:
        error = ValueError if isinstance(value, str) else TypeError
        raise error(f"{name} must be one of {tuple(options)}, got {value!r}")
    return value


def _checked_backend_kwargs(backend: Any, backend_kwargs: Any) -> dict[str, Any]:
    """``backend`` a name, ``backend_kwargs`` a mapping whose numbers (the analytic backend's
    ``tol``, ``max_iter``, ``gravity``, ``tip_load``) are checked here, naming the key."""
    if not isinstance(backend, str):
        raise TypeError(f"backend must be a backend name (str), got {backend!r} ({type(backend).__name__})")
    if backend_kwargs is None:
        return {}
    if not isinstance(backend_kwargs, Mapping):
        raise TypeError(f"backend_kwargs must be a mapping, got {type(backend_kwargs).__name__}")
    bk = dict(backend_kwargs)
    if "tol" in bk:
        bk["tol"] = _number("backend_kwargs['tol']", bk["tol"], low=0.0)
    if "max_iter" in bk:
        bk["max_iter"] = _integer("backend_kwargs['max_iter']", bk["max_iter"], low=1)
    if "gravity" in bk:
        bk["gravity"] = _flag("backend_kwargs['gravity']", bk["gravity"])
    if "engine" in bk:
        bk["engine"] = _choice("backend_kwargs['engine']", bk["engine"], ENGINES)
    if bk.get("tip_load") is not None:
        given = bk["tip_load"]
        try:
            load = np.asarray(given, dtype=float)
        except (TypeError, ValueError):
            load = np.full(1, np.nan)
        if load.shape not in ((3,), (6,)) or not np.all(np.isfinite(load)):
            raise ValueError(f"backend_kwargs['tip_load'] must be 3 finite forces (N) or 6 (and couples, N·mm), "
                             f"got {given!r}")
        bk["tip_load"] = load
    return bk


def _outside_rows(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """(N,) bools: which rows of ``values`` (N, D) have an entry outside [low, high] (NaN counts
    as outside: clipping would not make it a value)."""
    inside = (values >= low) & (values <= high)
    return ~inside.all(axis=-1)


def _row(batch: Any, i: int) -> Any:
    """Entry ``i`` of a batch: an array's row, or a dict's rows (1-D entries as Python scalars)."""
    if isinstance(batch, Mapping):
        return {k: (v[i].item() if v.ndim == 1 else v[i].copy()) for k, v in batch.items()}
    return batch[i]


class HybridArmReachEnv(CJEnv):
    """Reach a target with the jaw tip of the hybrid arm (see the module docstring)."""

    system = "hybrid_arm"
    params_class = HybridArmParams
    config_name = "HybridArmReach"
    reports_success = True
    shaping_distance_key = "tip_error_mm"
    safety_flags = ("solver_failed",)
    eval_protocol = EvalProtocol(
        n_episodes=100,
        seed=3_000,
        primary_metric="success",
        higher_is_better=True,
        report_metrics=("success", "final_error_mm_median", "final_error_mm", "solver_failures"),
        description="100 fixed-seed reachable targets, 100 steps; success = final tip error < 2 mm",
    )
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        action_mode: str = "delta",
        reward_type: str = "dense",
        success_threshold_mm: float = 2.0,
        approach_direction: bool = False,
        approach_tolerance_deg: float = 10.0,
        distance_weight: float = 1.0,
        orientation_weight: float = 0.1,
        max_tension: float = 50.0,
        tension_step_n: float = 1.0,
        pitch_step_deg: float = 3.0,
        roll_step_deg: float = 12.0,
        insertion_step_mm: float = 1.5,
        pitch_range_deg: float = 90.0,
        marker_disks: Sequence[int] | None = None,
        random_start: bool = False,
        params: HybridArmParams | None = None,
        backend: str = "analytic",
        backend_kwargs: Mapping[str, Any] | None = None,
        randomization: str | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        _choice("action_mode", action_mode, ("delta", "absolute"))
        _choice("reward_type", reward_type, ("dense", "sparse"))
        # lengths, angles and steps > 0; weights >= 0 (a zero weight drops its term)
        checked = {name: _number(name, v, low=0.0) for name, v in (
            ("success_threshold_mm", success_threshold_mm), ("tension_step_n", tension_step_n),
            ("pitch_step_deg", pitch_step_deg), ("roll_step_deg", roll_step_deg),
            ("insertion_step_mm", insertion_step_mm))}
        checked["approach_tolerance_deg"] = _number("approach_tolerance_deg", approach_tolerance_deg, low=0.0,
                                                    high=180.0)
        for name, v in (("distance_weight", distance_weight), ("orientation_weight", orientation_weight)):
            checked[name] = _number(name, v, low=0.0, low_open=False)
        approach_direction = _flag("approach_direction", approach_direction)
        random_start = _flag("random_start", random_start)
        backend_kwargs = _checked_backend_kwargs(backend, backend_kwargs)
        super().__init__(params=params, backend=backend, backend_kwargs=backend_kwargs,
                         randomization=randomization, render_mode=render_mode)
        p = self.nominal_params
        max_tension = _number("max_tension", max_tension, low=p.pretension)  # above the pretension, N
        pitch_range_deg = _number("pitch_range_deg", pitch_range_deg, low=0.0,
                                  high=math.degrees(p.pitch_limit) + 1e-9)  # within the wrist's limit
        if marker_disks is None:
            marker_disks = tuple(int(k) for k in p.segment_end_disks)
        elif isinstance(marker_disks, str | bytes) or not isinstance(marker_disks, Sequence | np.ndarray):
            raise TypeError(f"marker_disks must be a sequence of disk indices in 0..{p.n_units}, got "
                            f"{marker_disks!r} ({type(marker_disks).__name__})")
        markers = tuple(_integer("marker_disks", k, low=0, high=p.n_units) for k in marker_disks)
        if not markers:
            raise ValueError(f"marker_disks must name at least one disk index in 0..{p.n_units}, got {marker_disks!r}")
        self.action_mode = action_mode
        self.reward_type = reward_type
        self.success_threshold_mm: float = checked["success_threshold_mm"]
        self.approach_direction = approach_direction
        self.approach_tolerance_deg: float = checked["approach_tolerance_deg"]
        self.distance_weight: float = checked["distance_weight"]
        self.orientation_weight: float = checked["orientation_weight"]
        self.random_start = random_start
        self.marker_disks = markers

        m = p.n_shafts
        pitch_range = pitch_range_deg * _DEG
        # set-point ranges and per-step increments of the action entries, in physical units
        self.command_low = np.concatenate([np.full(m, p.pretension), [-pitch_range, -p.roll_limit, 0.0]])
        self.command_high = np.concatenate([np.full(m, max_tension), [pitch_range, p.roll_limit, p.insertion_max]])
        self.command_step = np.concatenate([np.full(m, checked["tension_step_n"]),
                                            [checked["pitch_step_deg"] * _DEG, checked["roll_step_deg"] * _DEG,
                                             checked["insertion_step_mm"]]])
        self.action_space = spaces.Box(-1.0, 1.0, shape=(m + 3,), dtype=np.float32)
        self._build_observation_space()

        self._target = np.zeros(3)
        self._target_approach = np.array([0.0, 0.0, 1.0])
        #: the set point this episode's target was sampled from (None for a given target); for
        #: tests and analysis -- an agent must not read it
        self.target_command: np.ndarray | None = None
        self._command = self.command_low.copy()
        self._trace: list[np.ndarray] = []
        #: (2, 3) mm, the frames' box (render_mode only): set at reset, grown when the arm leaves it
        self._view_box: np.ndarray | None = None
        self._last_info: dict[str, Any] = {}

    # --- spaces ---------------------------------------------------------------------------
    def _bounds(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Finite bounds of every observation block, from the nominal arm (mm, N, rad)."""
        p = self.nominal_params
        reach = p.backbone_length + p.wrist_length
        pos_lo = np.array([-reach, -reach, -reach])
        pos_hi = np.array([reach, reach, reach + p.base_length + p.insertion_max])  # disk 0 sits at base_length
        k = len(self.marker_disks)
        return {
            "tip": (pos_lo, pos_hi),
            "target": (pos_lo, pos_hi),
            "error": (pos_lo - pos_hi, pos_hi - pos_lo),
            "error_scaled": (-np.ones(3), np.ones(3)),
            "approach": (-np.ones(3), np.ones(3)),
            "target_approach": (-np.ones(3), np.ones(3)),
            "command": (np.concatenate([np.zeros(p.n_shafts), self.command_low[-3:]]), self.command_high.copy()),
            "markers": (np.tile(pos_lo, k), np.tile(pos_hi, k)),
        }

    _FLAT = ("tip", "target", "error", "error_scaled", "approach", "target_approach", "command", "markers")

    def _build_observation_space(self) -> None:
        b = self._bounds()
        low = np.concatenate([b[k][0] for k in self._FLAT]).astype(np.float32)
        high = np.concatenate([b[k][1] for k in self._FLAT]).astype(np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    # --- observation, reward and info of a batch (leading axis N; the single env is N = 1) ----
    def _observe(self, arm: Mapping[str, np.ndarray], target: np.ndarray, target_approach: np.ndarray,
                 command: np.ndarray) -> tuple[Any, np.ndarray]:
        """Observations (N, D) float32 of N arms: ``arm`` holds ``tip`` (N, 3), ``approach`` (N, 3)
        and ``markers`` (N, k, 3), mm; targets (N, 3) and set points (N, m + 3). With them (N,)
        bools: which rows had an entry outside the bounds, clipped into them (``obs_clipped``)."""
        tip = arm["tip"]
        error = target - tip
        blocks = {
            "tip": tip,
            "target": target,
            "error": error,
            # soft-saturated error: linear (slope 1/threshold) where precision matters, the unit
            # direction far away -- a normalized mm error alone leaves millimetres at ~0.05
            "error_scaled": error / (_norm(error, keepdims=True) + self.success_threshold_mm),
            "approach": arm["approach"],
            "target_approach": target_approach,
            "command": command,
            "markers": arm["markers"].reshape(len(tip), -1),
        }
        flat = np.concatenate([blocks[k] for k in self._FLAT], axis=-1)
        space = self.observation_space
        outside = _outside_rows(flat, space.low, space.high)
        np.minimum(np.maximum(flat, space.low, out=flat), space.high, out=flat)  # np.clip's bits, cheaper
        return flat.astype(np.float32), outside

    def _goal_vectors(self, arm: Mapping[str, np.ndarray], target: np.ndarray,
                      target_approach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(achieved, desired) goal vectors (N, 3), or (N, 6) with ``approach_direction``."""
        if self.approach_direction:
            return (np.concatenate([arm["tip"], arm["approach"]], axis=-1),
                    np.concatenate([target, target_approach], axis=-1))
        return arm["tip"], target

    def _judge(self, obs: Any, arm: Mapping[str, np.ndarray], target: np.ndarray,
               target_approach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance mm, approach angle deg, 0 unless ``approach_direction``), (N,) each: what the
        reward and the success are judged on."""
        return self.goal_errors(*self._goal_vectors(arm, target, target_approach))

    def _task_info(self, obs: Any, arm: Mapping[str, np.ndarray], target: np.ndarray, target_approach: np.ndarray,
                   converged: np.ndarray, residual: np.ndarray, obs_clipped: np.ndarray) -> dict[str, np.ndarray]:
        """The info terms (arrays with a leading N) of N arms after a reset or a step."""
        d, angle = self._judge(obs, arm, target, target_approach)
        return {
            "tip_error_mm": d,
            "goal_angle_deg": angle,
            "approach_error_deg": _angle_deg(arm["approach"], target_approach),
            "is_success": self.is_success(d, angle),
            "solver_failed": ~np.asarray(converged, dtype=bool),
            "solver_residual": np.asarray(residual, dtype=float),
            "obs_clipped": np.asarray(obs_clipped, dtype=bool),
            "tip_mm": arm["tip"],
            "target_mm": target.copy(),
        }

    def _arm(self) -> dict[str, np.ndarray]:
        """The backend's arm as a batch of one."""
        be = self.backend
        return {"tip": be.tip_position()[None], "approach": be.approach_direction()[None],
                "markers": be.disk_positions()[None, list(self.marker_disks)]}

    def _observe_single(self) -> tuple[Any, dict[str, Any]]:
        """Observation and info of the single env (the batch code at N = 1)."""
        arm = self._arm()
        target, target_approach = self._target[None], self._target_approach[None]
        obs, clipped = self._observe(arm, target, target_approach, self._command[None])
        be = self.backend
        info = self._task_info(obs, arm, target, target_approach, np.array([be.converged()]),
                               np.array([be.residual()]), clipped)
        if hasattr(be, "out_of_range"):  # a learned backend: outside its training ranges
            info["learned_out_of_range"] = np.array([be.out_of_range()])
        row = _row(info, 0)
        if hasattr(be, "settle_info"):  # the MuJoCo backend: its settle loop's steps and whether it settled
            row.update(be.settle_info())
        return _row(obs, 0), row

    def _obs(self) -> Any:
        return self._observe_single()[0]

    def _split(self, flat: Any, keys: Sequence[str]) -> dict[str, np.ndarray]:
        """The named blocks ``keys`` of a concatenated observation vector."""
        sizes = {k: lo.size for k, (lo, _) in self._bounds().items()}
        ends = np.cumsum([sizes[k] for k in keys])
        parts = np.split(np.asarray(flat, dtype=float), ends[:-1])
        return dict(zip(keys, parts, strict=True))

    def observation_blocks(self, obs: Any) -> dict[str, np.ndarray]:
        """Split an observation of this env into its named blocks (``tip``, ``target``,
        ``approach``, ``target_approach``, ``command``, ``markers`` …), for agents."""
        return self._split(obs, self._FLAT)

    # --- commands ---------------------------------------------------------------------------
    def _actuation(self, command: np.ndarray) -> Actuation:
        m = self.nominal_params.n_shafts
        return Actuation(tensions=command[:m].copy(), pitch=float(command[m]), roll=float(command[m + 1]),
                         insertion=float(command[m + 2]))

    def _sample_command(self) -> np.ndarray:
        return self.np_random.uniform(self.command_low, self.command_high)

    def command_of_action(self, action: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        """The set point (physical units) an action gives from ``command`` (default: the current)."""
        # np.minimum(np.maximum(·)): np.clip's bits at a fraction of its per-call cost on tiny arrays
        a = np.minimum(np.maximum(np.asarray(action, dtype=float), -1.0), 1.0)
        if self.action_mode == "absolute":
            return self.command_low + 0.5 * (a + 1.0) * (self.command_high - self.command_low)
        base = self._command if command is None else command
        c = base + a * self.command_step
        return np.minimum(np.maximum(c, self.command_low, out=c), self.command_high, out=c)

    def action_of_command(self, command: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """The action that asks for set point ``command`` (inverse of :meth:`command_of_action`,
        clipped to [-1, 1]; in delta mode, relative to ``current``, default the current set point)."""
        command = np.asarray(command, dtype=float)
        if self.action_mode == "absolute":
            a = 2.0 * (command - self.command_low) / (self.command_high - self.command_low) - 1.0
        else:
            base = self._command if current is None else current
            a = (command - base) / self.command_step
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    # --- task quantities ------------------------------------------------------------------
    def goal_errors(self, achieved: np.ndarray, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance mm, approach angle deg) of goal vectors (..., 3 or 6), batched."""
        achieved, desired = np.asarray(achieved, dtype=float), np.asarray(desired, dtype=float)
        d = _norm(achieved[..., :3] - desired[..., :3])
        if self.approach_direction and achieved.shape[-1] >= 6:
            return d, _angle_deg(achieved[..., 3:6], desired[..., 3:6])
        return d, np.zeros_like(d)

    def is_success(self, distance: Any, angle: Any) -> np.ndarray:
        ok = np.asarray(distance) < self.success_threshold_mm
        if self.approach_direction:
            ok = ok & (np.asarray(angle) <= self.approach_tolerance_deg)
        return ok

    def reward_terms(self, distance: Any, angle: Any) -> dict[str, Any]:
        """The reward's terms for errors (scalars or batches)."""
        if self.reward_type == "sparse":
            return {"reward_success": -(~self.is_success(distance, angle)).astype(np.float32)}
        return {
            "reward_distance": -self.distance_weight * np.asarray(distance, dtype=float),
            "reward_orientation": -(self.orientation_weight if self.approach_direction else 0.0)
            * np.asarray(angle, dtype=float),
        }

    def _info(self) -> dict[str, Any]:
        return self._observe_single()[1]

    def _reset_options(self, options: Mapping[str, Any] | None) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(target (3,) mm or None, unit target approach (3,) or None) of ``reset(options=...)``."""
        options = dict(options or {})
        target = options.pop("target", None)
        target_approach = options.pop("target_approach", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: ['target', 'target_approach']")
        if target is not None:
            given = target
            target = np.asarray(target, dtype=float).reshape(3).copy()
            if not np.all(np.isfinite(target)):
                raise ValueError(f"options['target'] must be finite (mm), got {given!r}")
        if target_approach is not None:
            v = np.asarray(target_approach, dtype=float).reshape(3)
            if not (np.all(np.isfinite(v)) and np.linalg.norm(v) > 0):
                raise ValueError(
                    f"options['target_approach'] must be a finite non-zero vector, got {target_approach!r}"
                )
            target_approach = v / np.linalg.norm(v)
        return target, target_approach

    def _home_command(self) -> np.ndarray:
        p = self.nominal_params
        return np.concatenate([np.full(p.n_shafts, p.pretension), [0.0, 0.0, 0.0]])

    # --- gym API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        randomized = self._begin_episode()
        target, target_approach = self._reset_options(options)
        if target is None:
            for _ in range(_MAX_TARGET_TRIES):
                command = self._sample_command()
                goal = self.backend.equilibrium(self._actuation(command), warm_start=False)
                if goal.converged:
                    break
            else:
                raise RuntimeError(f"no target solve converged in {_MAX_TARGET_TRIES} tries")
            self._target = goal.tip_frame[:3, 3].copy()
            self._target_approach = goal.tip_frame[:3, 2].copy()
            self.target_command = command
        else:
            self.target_command = None
            self._target = target
        if target_approach is not None:
            self._target_approach = target_approach
        start = self._sample_command() if self.random_start else self._home_command()
        self._command = start
        self.backend.reset(actuation=self._actuation(start))
        self._trace = [self.backend.tip_position()]
        self._reset_view_box()
        obs, info = self._observe_single()
        info["randomized"] = randomized
        self._last_info = info
        return obs, info

    def _checked_action(self, action: Any) -> np.ndarray:
        """``action`` as a float array of the action space's shape, finite; else a ValueError
        saying what an action must be. Clipping into [-1, 1] is :meth:`command_of_action`'s."""
        shape = self.action_space.shape
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be {shape[0]} numbers, shape {shape}, got {action!r}") from None
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape} ({shape[0] - 3} shaft tensions, pitch, roll, "
                             f"insertion), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        return a

    def step(self, action: np.ndarray):
        command = self.command_of_action(self._checked_action(action))
        self.backend.step(self._actuation(command))
        if self.backend.converged():
            self._command = command  # on failure the arm keeps its previous set point and shape
        obs, info = self._observe_single()
        terms = {k: float(v) for k, v in self.reward_terms(info["tip_error_mm"], info["goal_angle_deg"]).items()}
        info.update(terms)
        self._last_info = info
        if self.render_mode is not None:
            self._trace.append(self.backend.tip_position())
            self._grow_view_box()
        return obs, float(sum(terms.values())), False, False, info

    # --- evaluation -----------------------------------------------------------------------
    def episode_metrics(self, infos: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        """``success`` (of the last step), ``final_error_mm``, ``min_error_mm``,
        ``solver_failures`` (steps), ``final_approach_error_deg``, and ``steps_to_success``
        (first successful step, only when there is one)."""
        if not infos:
            return {}
        errors = np.array([i["tip_error_mm"] for i in infos])
        out = {
            "success": float(bool(infos[-1]["is_success"])),
            "final_error_mm": float(errors[-1]),
            "min_error_mm": float(errors.min()),
            "final_approach_error_deg": float(infos[-1]["approach_error_deg"]),
            "solver_failures": float(sum(bool(i["solver_failed"]) for i in infos)),
        }
        hits = [k for k, i in enumerate(infos) if i["is_success"]]
        if hits:
            out["steps_to_success"] = float(hits[0] + 1)
        return out

    # --- rendering ----------------------------------------------------------------------
    # the frame: 640 x 480 px; a 3D view boxed tightly around the arm and the target (equal
    # scales), a bar panel of the shaft tensions, a caption and a legend
    _FRAME_SIZE = (640, 480)
    _ARROW_MM = 15.0  # drawn length of the approach directions

    def _view_points(self) -> np.ndarray:
        """(k, 3) mm: the points a frame must show now: the base, disk centres, wrist and jaw
        tips, the target and its approach arrow."""
        be = self.backend
        st = be.state
        parts = [np.array([[0.0, 0.0, st.insertion]]), st.disk_frames[:, :3, 3], st.jaw_points,
                 st.roll_frame[None, :3, 3], self._target[None],
                 (self._target - self._ARROW_MM * self._target_approach)[None]]
        return np.concatenate(parts, axis=0)

    def _box_around(self, points: np.ndarray) -> np.ndarray:
        """(2, 3) mm: a box around ``points`` with room for the disks and a margin."""
        pad = 0.5 * self.nominal_params.disk_diameter + 6.0
        lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
        # no side thinner than 40 mm: a straight arm otherwise fills a sliver edge-on
        centre, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 20.0)
        return np.stack([centre - half, centre + half])

    def _reset_view_box(self) -> None:
        """The episode's view box: the start shape and the target, with a margin."""
        self._view_box = self._box_around(self._view_points()) if self.render_mode is not None else None

    def _grow_view_box(self) -> None:
        """Grow the view box (by a margin, so that it seldom grows) when the arm leaves it: the
        box is a function of the episode, not of which steps were rendered."""
        box = self._view_box
        if box is None:
            return
        need = self._box_around(self._view_points())
        if np.all(need[0] >= box[0]) and np.all(need[1] <= box[1]):
            return
        margin = 0.15 * np.max(need[1] - need[0])
        self._view_box = np.stack([np.minimum(box[0], need[0] - margin), np.maximum(box[1], need[1] + margin)])

    def _make_scene(self, canvas: Any) -> None:
        """The figure's artists, made on the first frame; later frames update their data."""
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch
        from matplotlib.ticker import MaxNLocator

        from cj_envs.rendering import TextFields

        fig = canvas.figure
        p = self.nominal_params
        m = p.n_shafts
        empty = np.zeros((0, 3))
        close = canvas.add_axes("close_up", [0.43, 0.42, 0.36, 0.46], projection="3d")
        half = self._close_up_half_mm()
        for ax in (canvas.ax, close):
            ax.set_xlabel("x (mm)", labelpad=-4, fontsize=8)
            ax.set_ylabel("y (mm)", labelpad=-4, fontsize=8)
            ax.set_zlabel("z (mm)", labelpad=-4, fontsize=8)
            ax.tick_params(labelsize=6.5, pad=-2)
            ax.view_init(elev=20, azim=-60)
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_major_locator(MaxNLocator(4 if ax is close else 5))
        canvas.ax.set_position([-0.05, 0.05, 0.56, 0.86])
        # the close-up: the wrist's neighbourhood in coordinates relative to the jaw pivot (fixed
        # limits; what lies beyond them is clipped)
        for set_lim in (close.set_xlim, close.set_ylim, close.set_zlim):
            set_lim(-half, half)
        close.set_box_aspect((1, 1, 1), zoom=0.85)
        close.set_title(f"close-up at the {'jaws' if p.has_wrist else 'tip'} (±{half:g} mm about them)", fontsize=8,
                        pad=0)

        def line(name: str, ax: Any, *args: Any, **kw: Any) -> None:
            canvas.animate(name, ax.plot(*empty.T, *args, axlim_clip=ax is close, **kw)[0])

        for pre, ax in (("", canvas.ax), ("close_", close)):
            if not pre:
                line("shadow", ax, color="0.8", lw=2)  # the arm and the target on the floor of the box
                line("trail", ax, color="tab:blue", lw=1, alpha=0.5)
                line("rigid_base", ax, color="black", lw=4, solid_capstyle="butt")
            line(pre + "backbone", ax, color="tab:gray", lw=2.5)
            line(pre + "disks", ax, color="tab:blue", lw=1.2)
            if not pre:
                line("base_plate", ax, color="black", lw=1.8)
                line("markers", ax, "o", color="tab:green", ms=5)
            line(pre + "wrist", ax, color="darkorange", lw=4 if pre else 3.5, solid_capstyle="round")
            line(pre + "jaws", ax, color="saddlebrown", lw=3.5 if pre else 2.5, solid_capstyle="round")
            line(pre + "approach", ax, color="tab:purple", lw=1.5)
            line(pre + "tip", ax, "o", color="tab:blue", ms=5)
            line(pre + "target_approach", ax, "--", color="tab:red", lw=1.5)
            line(pre + "target", ax, "*", color="tab:red", ms=14 if pre else 12)

        panel = canvas.add_axes("tensions", [0.83, 0.58, 0.155, 0.3])
        x = np.arange(m)
        motor = panel.bar(x - 0.2, np.zeros(m), width=0.4, color="tab:blue")
        base = panel.bar(x + 0.2, np.zeros(m), width=0.4, color="tab:orange")
        for k in range(m):
            canvas.animate(f"tension_motor{k}", motor[k])
            canvas.animate(f"tension_base{k}", base[k])
        panel.set_xticks(x, [str(s) for s in p.shaft_labels], fontsize=7)
        panel.set_ylim(0.0, float(self.command_high[0]))
        panel.set_xlim(-0.6, m - 0.4)
        panel.axhline(p.pretension, color="k", lw=0.8, ls=":")
        panel.set_xlabel("shaft (-)", fontsize=8, labelpad=1)
        panel.set_ylabel("tension (N)", fontsize=8, labelpad=1)
        panel.tick_params(labelsize=6.5)
        panel.set_title("shaft tensions", fontsize=8)

        TextFields(canvas, "title", "step {step:4d}   tip error {err:7.2f} mm   approach error {ang:5.1f}°\n"
                   "pitch {pitch:6.1f}°   roll {roll:6.1f}°   insertion {ins:5.1f} mm   {solver:<26s}",
                   fontsize=9)
        judged = "judged" if self.approach_direction else "not judged"
        wrist = ([Line2D([], [], color="darkorange", lw=4, label=f"wrist pitch link ({p.pitch_link_length:g} mm)"),
                  Line2D([], [], color="saddlebrown", lw=3, label=f"jaws ({p.jaw_length:g} mm), tip between")]
                 if p.has_wrist else [])
        handles = [
            Line2D([], [], color="tab:gray", lw=2.5, label="NiTi backbone"),
            Line2D([], [], color="tab:blue", lw=1.2, label=f"spacer disks (⌀{p.disk_diameter:g} mm)"),
            Line2D([], [], color="tab:green", marker="o", ls="", label="marker disks (segment ends)"),
            Line2D([], [], color="black", lw=4, label=f"base plate, rigid base ({p.base_length:g} mm)"),
            *wrist,
            Line2D([], [], color="tab:blue", marker="o", ls="", label="tip"),
            Line2D([], [], color="tab:purple", lw=1.5, label=f"jaw approach ({self._ARROW_MM:g} mm)"),
            Line2D([], [], color="tab:red", marker="*", ms=10, ls="", label="target"),
            Line2D([], [], color="tab:red", ls="--", lw=1.5, label=f"target approach ({judged})"),
            Line2D([], [], color="tab:blue", lw=1, alpha=0.5, label="tip trail"),
            Line2D([], [], color="0.8", lw=2, label="shadow on the box floor"),
            Patch(color="tab:blue", label="tension: motor set point"),
            Patch(color="tab:orange", label="tension: at the arm base"),
            Line2D([], [], color="k", lw=0.8, ls=":", label="pretension"),
        ]
        fig.legend(handles=handles, loc="upper left", ncol=2, fontsize=7, frameon=False, bbox_to_anchor=(0.45, 0.42),
                   columnspacing=1.0, handlelength=1.8)
        fig.text(0.47, 0.1, "gravity along −y; equal scales on x, y, z", ha="left", fontsize=7.5)

    def _close_up_half_mm(self) -> float:
        """Half the side of the close-up's box: the wrist and the jaws with room around them."""
        p = self.nominal_params
        reach = max(p.pitch_link_length, p.jaw_length) + 0.5 * p.disk_diameter  # pivot to the disk or a jaw tip
        return float(math.ceil(reach / 5.0) * 5.0) if p.has_wrist else 20.0

    def _set_view_box(self, canvas: Any) -> None:
        """Limits and box aspect of the 3D axes from the view box (equal scales on every axis);
        the background is drawn again when they change (a reset, or the arm left the box)."""
        box = self._view_box if self._view_box is not None else self._box_around(self._view_points())
        if getattr(canvas, "view_box", None) is not None and np.array_equal(canvas.view_box, box):
            return
        ax = canvas.ax
        ax.set_xlim(box[0, 0], box[1, 0])
        ax.set_ylim(box[0, 1], box[1, 1])
        ax.set_zlim(box[0, 2], box[1, 2])
        ax.set_box_aspect(tuple(box[1] - box[0]), zoom=0.94)
        canvas.view_box = box.copy()
        canvas.invalidate()

    def _render_frame(self) -> np.ndarray:
        from cj_envs.rendering import set_line_3d

        if self.backend_name == "mujoco" and callable(getattr(self.backend, "render", None)):
            return self.backend.render(*self._FRAME_SIZE, target=self._target)  # MuJoCo's own picture
        canvas = self._get_canvas(projection="3d", size=self._FRAME_SIZE)
        if not canvas.has_scene:
            self._make_scene(canvas)
        self._set_view_box(canvas)
        art = canvas.artists
        p = self.params
        m = p.n_shafts
        st = self.backend.state
        frames = st.disk_frames
        centres = frames[:, :3, 3]
        tip, axis = st.tip_frame[:3, 3], st.tip_frame[:3, 2]
        none = np.zeros((0, 3))
        spine = self.backend.backbone_points()
        # the disks as one line of rings, broken by NaN rows; disk 0 (the base plate) apart
        rings = np.einsum("kc,nrc->nkr", self._ring, frames[:, :3, :3]) + centres[:, None, :]
        gaps = np.full((len(frames) - 1, 1, 3), np.nan)
        disks = np.concatenate([rings[1:], gaps], axis=1).reshape(-1, 3)
        if p.has_wrist:
            pivot = st.roll_frame[:3, 3]
            wrist, jaws = np.stack([centres[-1], pivot]), np.stack([st.jaw_points[0], pivot, st.jaw_points[1]])
            arm = np.concatenate([spine, [pivot, tip]])
        else:
            pivot, wrist, jaws, arm = tip, none, none, spine
        target_approach = np.stack([self._target - self._ARROW_MM * self._target_approach, self._target])
        shown = {"backbone": spine, "disks": disks, "wrist": wrist, "jaws": jaws, "tip": tip,
                 "approach": np.stack([tip, tip + self._ARROW_MM * axis]), "target": self._target,
                 "target_approach": target_approach}
        for name, pts in shown.items():
            set_line_3d(art[name], pts)
            set_line_3d(art["close_" + name], pts - pivot)  # NaN rows stay NaN
        # the close-up masks points beyond its limits (and a line with them): shorter arrows there
        short = 0.4 * self._close_up_half_mm()
        set_line_3d(art["close_approach"], np.stack([tip, tip + short * axis]) - pivot)
        set_line_3d(art["close_target_approach"],
                    np.stack([self._target - short * self._target_approach, self._target]) - pivot)
        set_line_3d(art["rigid_base"], np.array([[0.0, 0.0, st.insertion], centres[0]]))
        set_line_3d(art["base_plate"], rings[0])
        set_line_3d(art["markers"], centres[list(self.marker_disks)])
        set_line_3d(art["trail"], np.array(self._trace) if len(self._trace) > 1 else none)
        shadow = np.concatenate([arm, [[np.nan] * 3], self._target[None]])
        shadow[:, 2] = np.where(np.isnan(shadow[:, 2]), np.nan, canvas.view_box[0, 2])
        set_line_3d(art["shadow"], shadow)
        for k in range(m):
            art[f"tension_motor{k}"].set_height(self._command[k])
            art[f"tension_base{k}"].set_height(st.tensions[k])
        info = self._last_info
        canvas.texts["title"].set(
            step=max(len(self._trace) - 1, 0), err=info.get("tip_error_mm", float("nan")),
            ang=info.get("approach_error_deg", float("nan")), pitch=math.degrees(self._command[m]),
            roll=math.degrees(self._command[m + 1]), ins=self._command[m + 2],
            solver="solver failed: state kept" if info.get("solver_failed") else "",
        )
        return canvas.frame()

    @property
    def _ring(self) -> np.ndarray:
        """(24, 3) mm: a spacer disk's rim in its own frame (closed)."""
        a = np.linspace(0.0, 2 * np.pi, 24)
        r = 0.5 * self.params.disk_diameter
        return np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=-1)


class HybridArmReachGoalEnv(HybridArmReachEnv):
    """The reach task as a goal env for HER (``Dict`` observation, vectorized ``compute_reward``).

    SB3's ``check_env`` on the env ``gym.make`` returns fails with ``AttributeError: 'TimeLimit'
    object has no attribute 'compute_reward'`` (checked with stable-baselines3 2.9.2, gymnasium
    1.4): it sees a goal env and calls ``compute_reward`` on the outermost wrapper, and Gymnasium
    1.x wrappers no longer forward unknown attributes. Check the env itself::

        from stable_baselines3.common.env_checker import check_env
        check_env(gym.make("cj_envs/HybridArmReachGoal-v0").unwrapped)

    ``HerReplayBuffer`` is not affected: it reaches ``compute_reward`` through ``env_method``.
    """

    _OWN = ("tip", "approach", "command", "markers")

    def _build_observation_space(self) -> None:
        b = self._bounds()
        own_lo = np.concatenate([b[k][0] for k in self._OWN]).astype(np.float32)
        own_hi = np.concatenate([b[k][1] for k in self._OWN]).astype(np.float32)
        goal_keys = ("tip", "approach") if self.approach_direction else ("tip",)
        g_lo = np.concatenate([b[k][0] for k in goal_keys]).astype(np.float32)
        g_hi = np.concatenate([b[k][1] for k in goal_keys]).astype(np.float32)
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(own_lo, own_hi, dtype=np.float32),
            "achieved_goal": spaces.Box(g_lo, g_hi, dtype=np.float32),
            "desired_goal": spaces.Box(g_lo.copy(), g_hi.copy(), dtype=np.float32),
        })

    def _observe(self, arm: Mapping[str, np.ndarray], target: np.ndarray, target_approach: np.ndarray,
                 command: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        space = self.observation_space
        blocks = {"tip": arm["tip"], "approach": arm["approach"], "command": command,
                  "markers": arm["markers"].reshape(len(command), -1)}
        own = np.concatenate([blocks[k] for k in self._OWN], axis=-1)
        achieved, desired = self._goal_vectors(arm, target, target_approach)
        raw = {"observation": own, "achieved_goal": achieved, "desired_goal": desired}
        clipped = np.zeros(len(command), dtype=bool)
        for key, value in raw.items():
            clipped |= _outside_rows(value, space[key].low, space[key].high)
        obs = {key: np.clip(value, space[key].low, space[key].high).astype(np.float32) for key, value in raw.items()}
        return obs, clipped

    def _judge(self, obs: Any, arm: Mapping[str, np.ndarray], target: np.ndarray,
               target_approach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # judged on the goal vectors as observed (float32), so that compute_reward on the
        # observation gives exactly the step reward
        return self.goal_errors(obs["achieved_goal"], obs["desired_goal"])

    def observation_blocks(self, obs: Any) -> dict[str, np.ndarray]:
        out = self._split(obs["observation"], self._OWN)
        desired = np.asarray(obs["desired_goal"], dtype=float)
        out["target"] = desired[:3]
        if self.approach_direction:
            out["target_approach"] = desired[3:6]
        out["error"] = out["target"] - out["tip"]
        return out

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """The step reward for goal batches (..., 3 or 6); ``info`` is not needed."""
        d, angle = self.goal_errors(achieved_goal, desired_goal)
        total = sum(self.reward_terms(d, angle).values())
        return total.astype(np.float32) if isinstance(total, np.ndarray) and total.ndim else float(total)


# =============================================================================================
# native vector envs
# =============================================================================================


@dataclasses.dataclass(frozen=True)
class _Shapes:
    """Previous shapes as a warm start of the Cosserat solver: it balances their disk frames
    under the new actuation, as it does with the single env's previous state."""

    disk_frames: np.ndarray


class HybridArmReachVectorEnv(CJVectorEnv):
    """``num_envs`` copies of :class:`HybridArmReachEnv` stepped as one batch.

    Every step is one call of :func:`~cj_envs.models.hybrid_arm.solve_statics_batch` for all
    envs (each warm-started from its own previous shape and inverse Jacobian, as the single env's
    backend does), and the observation, reward and info come from the single env's batch code
    (:meth:`HybridArmReachEnv._observe`, ``_task_info``, ``reward_terms``), so the two cannot
    drift apart. A reset draws env i's params, target set point(s) and start from ``rngs[i]`` in
    the single env's order and solves the targets and the starts of all resetting envs as
    batches. Randomized params are kept as per-env arrays of the fields the spec can change
    (:meth:`HybridArmParams.with_batched_fields`). Envs whose step the base class discards
    (next-step autoreset) are solved with the others and overwritten by their reset.
    """

    single_env_class = HybridArmReachEnv

    def _setup(self) -> None:
        t = self.template
        be = t.backend
        #: the learned backend's batch (one forward pass for all envs a step), or None
        self._learned = be.batch if getattr(be, "name", None) == "learned" else None
        if self._learned is None and not isinstance(be, AnalyticHybridArmBackend):
            raise ValueError(f"{type(self).__name__} batches the analytic and learned backends only, got "
                             f"{type(be).__name__}")
        self._solver = {} if self._learned is not None else {
            "gravity": be.gravity, "tip_load": be.tip_load, "tol": be.tol, "max_iter": be.max_iter,
            "kinematics": be.kinematics, "engine": be.engine, "threads": be.threads}
        #: the Cosserat solver is warm-started from the previous shape (disk frames), as the backend does
        self._cosserat = self._learned is None and be.kinematics == "cosserat"
        p = t.nominal_params
        N, n, m = self.num_envs, p.n_units, p.n_shafts
        self._markers = list(t.marker_disks)
        groups = type(p).RANDOMIZATION_GROUPS
        fields: list[str] = []
        for name in self.randomizer.spec:
            fields += [f for f in groups.get(name, (name,)) if f not in fields]
        #: per-env values of the params fields the randomization draws (the rest stay nominal)
        self._fields = {f: np.full(N, float(getattr(p, f))) for f in fields}
        self._params: list[HybridArmParams] = [p] * N
        self._batched_params = p
        self._command = np.tile(t.command_low, (N, 1))
        self._target = np.zeros((N, 3))
        self._target_approach = np.tile([0.0, 0.0, 1.0], (N, 1))
        #: the set point each env's target was sampled from (NaN for a given target)
        self.target_commands = np.full((N, m + 3), np.nan)
        self._curvatures = np.zeros((N, n, 2))
        self._frames = np.tile(np.eye(4), (N, n + 1, 1, 1))
        k = 0 if self._learned is not None else (6 if self._cosserat else 2) * n
        self._inverse_jacobian = np.full((N, k, k), np.nan)
        self._out_of_range = np.zeros(N, dtype=bool)
        self._arm = {"tip": np.zeros((N, 3)), "approach": np.zeros((N, 3)),
                     "markers": np.zeros((N, len(self._markers), 3))}
        self._converged = np.ones(N, dtype=bool)
        self._residual = np.zeros(N)

    # --- physics ------------------------------------------------------------------------
    def _solve(self, commands: np.ndarray, params: HybridArmParams, guess: Any = None, inverse_jacobian: Any = None):
        """Equilibria of set points (B, m + 3) under (batched) params; cold when no guess."""
        if self._learned is not None:
            return self._learned.solve(commands, params)
        m = self.template.nominal_params.n_shafts
        wrist = np.zeros((len(commands), 3))
        wrist[:, :2] = commands[:, m:m + 2]
        return solve_statics_batch(
            transmitted_tension(commands[:, :m], params), params, tip_load=self._solver["tip_load"],
            gravity=self._solver["gravity"], insertion=commands[:, m + 2], wrist=wrist, guess=guess,
            inverse_jacobian=inverse_jacobian, tol=self._solver["tol"], max_iter=self._solver["max_iter"],
            kinematics=self._solver["kinematics"], engine=self._solver["engine"], threads=self._solver["threads"],
        )

    def _store(self, rows: np.ndarray, sol: Any, keep: np.ndarray) -> None:
        """Write the solved shapes ``sol`` of envs ``rows`` where ``keep``; the solver's verdict
        (converged, residual) of every row."""
        self._converged[rows] = sol.converged
        self._residual[rows] = sol.residual
        if self._learned is not None:
            self._out_of_range[rows] = sol.out_of_range
        if len(rows) == self.num_envs and keep.all():  # the usual step: adopt the new arrays, no copies
            self._curvatures, self._inverse_jacobian = sol.curvatures, sol.inverse_jacobian
            self._frames = sol.disk_frames
            self._arm = {"tip": sol.tip_position, "approach": sol.approach_direction,
                         "markers": sol.disk_positions[:, self._markers]}
            return
        r = rows[keep]
        self._curvatures[r] = sol.curvatures[keep]
        self._frames[r] = sol.disk_frames[keep]
        self._inverse_jacobian[r] = sol.inverse_jacobian[keep]
        self._arm["tip"][r] = sol.tip_position[keep]
        self._arm["approach"][r] = sol.approach_direction[keep]
        self._arm["markers"][r] = sol.disk_positions[keep][:, self._markers]

    def _subset_params(self, idx: np.ndarray) -> HybridArmParams:
        if not self._fields:
            return self.template.nominal_params
        return stack_params([self._params[i] for i in idx])

    # --- hooks --------------------------------------------------------------------------
    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any]) -> tuple[Any, list[dict[str, Any]]]:
        t = self.template
        target, target_approach = t._reset_options(options)
        draws = []
        for i in idx:
            self._params[i], draw = self.draw_params(int(i))
            draws.append(draw)
            for f, values in self._fields.items():
                values[i] = getattr(self._params[i], f)
        if self._fields:
            self._batched_params = t.nominal_params.with_batched_fields(**self._fields)
        params = self._subset_params(idx)
        if target is None:
            commands = np.stack([self.rngs[i].uniform(t.command_low, t.command_high) for i in idx])
            pending = np.arange(len(idx))
            for _ in range(_MAX_TARGET_TRIES):
                some = params if pending.size == len(idx) else self._subset_params(idx[pending])
                goal = self._solve(commands[pending], some)
                rows = idx[pending]
                ok = goal.converged
                self._target[rows[ok]] = goal.tip_position[ok]
                self._target_approach[rows[ok]] = goal.approach_direction[ok]
                self.target_commands[rows[ok]] = commands[pending[ok]]
                pending = pending[~ok]
                if not pending.size:
                    break
                for j in pending:  # a new draw, from that env's generator, as the single env does
                    commands[j] = self.rngs[idx[j]].uniform(t.command_low, t.command_high)
            else:
                raise RuntimeError(f"no target solve converged in {_MAX_TARGET_TRIES} tries")
        else:
            self._target[idx] = target
            self.target_commands[idx] = np.nan
        if target_approach is not None:
            self._target_approach[idx] = target_approach
        if t.random_start:
            start = np.stack([self.rngs[i].uniform(t.command_low, t.command_high) for i in idx])
        else:
            start = np.tile(t._home_command(), (len(idx), 1))
        self._command[idx] = start
        sol = self._solve(start, params)
        self._store(idx, sol, np.ones(len(idx), dtype=bool))
        obs, info = self._observe(idx)
        infos = []
        for j, draw in enumerate(draws):
            row = _row(info, j)
            row["randomized"] = draw
            infos.append(row)
        return obs, infos

    def _observe(self, rows: np.ndarray | slice) -> tuple[Any, dict[str, np.ndarray]]:
        t = self.template
        arm = {k: v[rows] for k, v in self._arm.items()}
        target, target_approach = self._target[rows], self._target_approach[rows]
        obs, clipped = t._observe(arm, target, target_approach, self._command[rows])
        info = t._task_info(obs, arm, target, target_approach, self._converged[rows], self._residual[rows], clipped)
        if self._learned is not None:
            info["learned_out_of_range"] = self._out_of_range[rows].copy()
        return obs, info

    def _step_envs(self, actions: np.ndarray, active: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, dict]:
        t = self.template
        command = t.command_of_action(actions, self._command)
        guess = _Shapes(self._frames) if self._cosserat else self._curvatures
        sol = self._solve(command, self._batched_params, guess=guess, inverse_jacobian=self._inverse_jacobian)
        ok = sol.converged
        self._store(np.arange(self.num_envs), sol, ok)
        self._command[ok] = command[ok]  # on failure an arm keeps its previous set point and shape
        obs, info = self._observe(slice(None))
        terms = t.reward_terms(info["tip_error_mm"], info["goal_angle_deg"])
        reward = np.zeros(self.num_envs)
        for k, v in terms.items():
            info[k] = np.asarray(v, dtype=float)
            reward = reward + info[k]
        return obs, reward, np.zeros(self.num_envs, dtype=bool), info


class HybridArmReachGoalVectorEnv(HybridArmReachVectorEnv):
    """``num_envs`` copies of :class:`HybridArmReachGoalEnv` (Dict observations) as one batch."""

    single_env_class = HybridArmReachGoalEnv

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """The goal env's vectorized reward (for HER on the vector env)."""
        return self.template.compute_reward(achieved_goal, desired_goal, info)
