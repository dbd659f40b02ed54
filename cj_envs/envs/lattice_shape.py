"""``cj_envs/LatticeShape-v0``: shape a Field's-metal lattice by melting axes and pulling a tendon.

## Description

The Field's-metal lattice of Allen & Swensen (MODELS.md §L): a flat 3 × 7 lattice of
low-melting metal in silicone, three segments of two heaters each. Heating one heater melts a
diagonal of its segment (axis ω_i,1 or ω_i,2), heating both the transverse axis ω_i,3. A tendon
anchored at the tip bends the melted axes; when the metal solidifies the bent shape is kept and
becomes the new reference configuration (successive melting). The physics is quasi-static:
first-order heater zones, the product-of-exponentials kinematics of the 21 vertices and the
tendon statics in displacement control (:mod:`cj_envs.models.fm_lattice`).

The task: bring the lattice to a target shape and freeze it there — a target tip pose
(position and sheet normal, default), a tip position, or all 21 vertex positions (``goal``).
Targets are the shapes left by random feasible sequences of 1–3 melt/bend/solidify cycles
(``n_cycles``); a target of two or more cycles is resampled until no single cycle (any of the
63 axis selections with one pull from the flat sheet) comes within ``single_cycle_margin``
(1.5) times the success tolerance of it, so it needs several cycles (judged with the nominal
params; for ``goal="tip_position"`` few targets pass, so its resets are slower). A segment
solidified with a bend can only be re-bent about the same axis (melting another of its axes
leaves it rigid), and a re-melted segment springs back towards flat unless the tendon holds it.

``gym.make_vec(ID, num_envs=N)`` gives :class:`LatticeShapeVectorEnv`: N lattices stepped in
batched numpy with this env's dynamics, draws, rewards and info (its tests check it against
``SyncVectorEnv``).

## Action Space

``action_mode="continuous"`` (default): ``Box(-1, 1, (7,), float32)``.

| Num | Action                                              | Min | Max | Unit                         |
|-----|-----------------------------------------------------|-----|-----|------------------------------|
| 0-5 | heater h = 2·segment + diagonal: on when > 0        | -1  | 1   | – (full power / off)         |
| 6   | tendon displacement command (a+1)/2 · max_tendon_mm | -1  | 1   | fraction of max_tendon_mm    |

Values outside [-1, 1] are clipped into it (the native vector env clips alike): a heater is on
for any value > 0, and the tendon command stays within [0, max_tendon_mm]. An action of another
shape, or one that is not finite, raises ``ValueError``.

``action_mode="multidiscrete"``: ``MultiDiscrete([2, 2, 2, 2, 2, 2, tendon_levels])``: heaters
off/on and the tendon at level ``k / (tendon_levels − 1) · max_tendon_mm`` (for PPO-style
agents; ID ``cj_envs/LatticeShapeDiscrete-v0``). Entries must be integers in range, as
``MultiDiscrete`` defines them: integer-valued floats (``3.0``) are taken as those integers, a
non-integer (``160.5``), an entry out of range or one of another shape raises ``ValueError``
(nothing is rounded or clipped; the native vector env checks alike).

``action_mode="cycle"`` (ID ``cj_envs/LatticeShapeCycles-v0``, 4 steps) and ``"cycle_box"``: one
env step is one whole melt/bend/solidify cycle of ``cycle_steps`` control periods (24 s), run
inside the env with the same physics and ``dt`` (:func:`run_cycles`): heat the chosen axes' zones
with the tendon held until they are molten and compliant (at most ``cycle_steps`` − 10 periods),
pull the tendon by the chosen amount for one period (a bang-bang heater keeps the zones molten
below the midpoint of T_solidify and T_melt), cool with the tendon held at its actual
displacement until no zone is molten, then hold to the end of the cycle. The step returns the
frozen shape (``shape_frozen``; a zone that has not solidified within the cycle keeps it False).

| Num | ``"cycle"``: ``MultiDiscrete([4, 4, 4, tendon_levels])``           | Unit                     |
|-----|---------------------------------------------------------------------|--------------------------|
| 0-2 | axis melted in segment i: 0 none, 1 ω_i,1, 2 ω_i,2, 3 ω_i,3 (both)  | –                        |
| 3   | tendon pull of the cycle k / (tendon_levels − 1) · max_tendon_mm    | mm, added to the held    |

| Num | ``"cycle_box"``: ``Box(-1, 1, (4,), float32)``                      | Unit                     |
|-----|---------------------------------------------------------------------|--------------------------|
| 0-2 | axis of segment i: [-1, -0.5) none, [-0.5, 0) ω_i,1, [0, 0.5) ω_i,2, [0.5, 1] ω_i,3 | – |
| 3   | tendon pull of the cycle (a+1)/2 · max_tendon_mm                    | mm, added to the held    |

The pull is relative (from where the last cycle left the tendon; the command stays within
[0, ``max_tendon_mm``]): the tendon crosses each crease with one span, so the bend one segment
takes in its cycle depends on its axis and its own pull only, not on the cycles before. All
three axes 0 is "stop/freeze": heaters off, tendon held, the clock runs one cycle. The reward
is the flat modes' per step, with the energy term of the cycle's mean heater power. Needs
``backend_kwargs`` mode "displacement".

Which learns better (measured for issue 14, the protocol's 100 two-cycle targets): the
planner's plan as cycles (:class:`~cj_envs.agents.lattice_planner.LatticeCyclePlanner`) reaches
87 % with ``"cycle"`` (its 0.05 mm levels bound the pull) and 100 % with ``"cycle_box"``
(``cj_envs/LatticeShapeCyclesBox-v0``). PPO on the native vector env (16 envs, 150k cycle steps,
seed 0): 0 % for both, final error 11.3 mm (``"cycle"``, its training return flat after ~60k)
and 10.5 mm (``"cycle_box"``, still rising; at 300k, 3 seeds: IQM 0 % [0, 0], final error
10.96 [9.82, 12.9] mm, 95 % bootstrap CI, 3-6 min each): the Box's Gaussian keeps the pull's order, which a
161-way categorical loses; neither policy picks the planned axes (≤ 5 % of episodes), the
combinatorial choice of 63 selections from a tip pose is what RL does not learn at these
budgets. SAC on ``"cycle_box"`` ran below 20 steps/s on the shared 2-core machine (not trained
to a result).

## Observation Space

``Box(low, high, (n,), float32)``, n = 27 + shape (63 or 6) + goal (6, 3 or 63), 96 by default;
the slices are in ``env.obs_slices``.

| Slice       | Observation                                                       | Unit / scale                 |
|-------------|-------------------------------------------------------------------|------------------------------|
| temperature | 6 zone temperatures, T / 100 °C (absolute: T_melt is always 0.62)  | – in [0, 1]                  |
| melted      | 6 molten flags                                                    | 0 / 1                        |
| axes        | compliant axis of each segment, one-hot over ω_i,1..3 (3 × 3)     | 0 / 1                        |
| tendon      | command, actual displacement (/ max_tendon_mm), tension (/ stall) | –                            |
| bends       | total bend of each segment from the flat sheet (what the vertices show) | rad / π              |
| shape       | 21 vertices (``observe="vertices"``) or tip position + normal     | mm / 60, normal unit vector  |
| goal        | target: tip position + normal, tip position, or 21 vertices       | mm / 60, normal unit vector  |

## Rewards

``reward = reward_error + reward_energy + reward_time + reward_success``:

* ``reward_error = −error_weight · e``, e in mm: tip position error (+ ``normal_weight_mm`` per
  rad of normal error for ``goal="tip_pose"``) or the RMS vertex error (``goal="vertices"``);
* ``reward_energy = −energy_weight · (heaters on)/6``;
* ``reward_time = −time_weight`` per step;
* ``reward_success = success_bonus`` on the step that succeeds.

``info`` also has ``error_mm`` (e above), ``tip_error_mm``, ``normal_error_deg``,
``vertex_rms_error_mm``, ``vertex_max_error_mm``, ``within_tolerance``,
``shape_frozen`` (no zone molten), ``is_success``, ``tendon_displacement_mm``,
``tendon_command_mm``, ``tension_N``, ``tendon_saturated``, ``solver_failed``, ``n_melted``,
``compliant_axes``, ``segment_bends_rad``, ``t_s``, and (reset and step) ``obs_clipped``:
some observation entry lay outside the bounds of its slice and was clipped into them — e.g. a
zone temperature below 0 °C or above 100 °C (params beyond the randomization presets, whose rooms
of 19–31 °C and full-power temperature of 83.5 °C stay inside), a tension above 1.5 × the nominal
stall force, or a shape or target beyond 1.5 lattice lengths.

## Starting State

The flat lattice at ambient temperature (25 °C), all zones solid, tendon unloaded. The
target is drawn at reset from ``self.np_random`` (or given by ``reset(options={"target": ...})``).

## Episode End

Terminated on success: every zone solid (the shape is frozen) and the error within tolerance:
tip within ``position_tolerance_mm`` = 1 mm and (``goal="tip_pose"``) the normal within
``normal_tolerance_deg`` = 3°, or (``goal="vertices"``) every vertex within
``vertex_tolerance_mm`` = 1.5 mm. Truncated after 90 steps (90 s) by ``max_episode_steps`` (the
cycle ID: after 4 cycles, 96 s).

## Arguments

* ``goal``: ``"tip_pose"`` (default), ``"tip_position"`` or ``"vertices"``.
* ``observe``: ``"vertices"`` (default) or ``"tip"``: what of the current shape is observed.
* ``n_cycles``: 1, 2, 3 or ``"random"`` (default, uniform over 1–3).
* ``action_mode``: ``"continuous"``, ``"multidiscrete"``, ``"cycle"`` or ``"cycle_box"``;
  ``tendon_levels`` (161: 0.05 mm steps); ``cycle_steps`` (24, at least 12: control periods of
  one cycle in the cycle modes).
* ``max_tendon_mm`` (8.0), ``dt`` (1.0 s), ``min_bend_rad`` (0.15, smallest bend of a target).
* ``position_tolerance_mm`` (1.0), ``normal_tolerance_deg`` (3.0), ``vertex_tolerance_mm`` (1.5,
  the largest vertex error), ``single_cycle_margin`` (1.5).
* ``error_weight`` (0.05 per mm), ``normal_weight_mm`` (10 mm per rad), ``energy_weight`` (0.1),
  ``time_weight`` (0.02), ``success_bonus`` (10.0).
* ``params``, ``backend`` ("analytic"), ``backend_kwargs`` (``mode``: "displacement" or
  "tension"; ``engine``: "auto" (default: numba when installed, the ``fast`` extra), "numpy" or
  "numba" — the physics and the task code compiled, agreeing with numpy to 1e-9; ``threads``:
  numba threads of the native vector env, default 1; the control period is ``dt``, not a
  backend kwarg), ``randomization`` (preset name or spec), ``render_mode``.
* ``backend="mujoco"`` (the ``mujoco`` extra): a hinge per candidate axis, locks as equality
  constraints re-armed when a zone solidifies, the tendon as a spatial tendon, run to rest every
  step (:mod:`cj_envs.backends.mujoco_lattice`; ``backend_kwargs``: ``mode``, ``settle_tol``,
  ``max_settle_steps``); the same spaces and thermal model; ``tendon_routing="channel"`` as a
  fixed tendon (the channel's constant moment arm); ``render_mode="rgb_array"`` then gives
  MuJoCo's 640×480 frame with the target shape's vertices as orange markers,
  ``render_mode="human"`` MuJoCo's viewer where a display exists.

All are checked when the env is made, each error naming its argument: a wrong type is a
``TypeError`` (a string, ``None``, a bool or an array for a number; a float for the integers
``tendon_levels`` and ``n_cycles``, even ``161.0``), a wrong value a ``ValueError`` (NaN or ±inf,
a scale or tolerance ≤ 0, a weight < 0, ``tendon_levels`` < 2, ``min_bend_rad`` > π,
``normal_tolerance_deg`` > 180). Arguments that leave no target to draw — e.g.
``min_bend_rad=1.0``, which no pull within 8 mm of tendon gives, or a ``single_cycle_margin`` no
multi-cycle shape passes — are refused too: the env draws one target per number of cycles it
uses with the nominal params and fixed generators (a few ms). That probe catches arguments that
leave no target, not ones that leave few: a reset that still finds none raises ``RuntimeError``
naming the bounding arguments.

Reset options: ``{"target": LatticeReference | {"axes": (a0, a1, a2), "bends": (b0, b1, b2)}}``
fixes the target shape; ``{"n_cycles": k}`` the number of cycles of the drawn target.

## Version History

* v0: initial version. Later, with the same dynamics: faster steps and resets; drawn targets
  never need more than ``max_tendon_mm`` of tendon (a cap that binds only for params whose
  creases shorten the tendon by more, e.g. ``tendon_routing="channel"`` or extreme
  randomization draws: such targets were unreachable); ``params.tendon_routing`` selectable;
  ``info["obs_clipped"]``; a ``multidiscrete`` action is used as the integers it was checked as
  (a non-integer such as 160.99 was checked as 160 and then commanded 8.05 mm; now it is
  refused), continuous actions beyond [-1, 1] are clipped (as before, now documented); the
  arguments are checked when the env is made (their types, NaN/inf, arguments that leave no
  target; ``backend_kwargs["dt"]`` refused); the frames are a scene made once (legend, units,
  a zone-temperature panel; 600 × 480); the zone temperatures are observed as T / 100 °C (they
  were scaled by the nominal ambient and full-power temperatures, so a randomized room colder
  than 25 °C read below 0 and was clipped); ``backend_kwargs`` ``engine`` ("auto": numba when
  installed, the same dynamics to 1e-9) and ``threads`` (the native vector env's numba threads);
  the cycle action modes ``"cycle"`` / ``"cycle_box"`` (``cj_envs/LatticeShapeCycles-v0``) and
  ``cycle_steps``.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from scipy.spatial import cKDTree

from cj_envs.backends.lattice import AnalyticLatticeBatch
from cj_envs.envs.base import CJEnv
from cj_envs.envs.vector import CJVectorEnv
from cj_envs.evaluation import EvalProtocol
from cj_envs.models import fm_lattice as fl
from cj_envs.models._engines import load_kernels
from cj_envs.models._params import stack_params
from cj_envs.models.fm_lattice import LatticeParams, LatticeReference

__all__ = [
    "LatticeShapeEnv",
    "LatticeShapeVectorEnv",
    "GOALS",
    "goal_features",
    "sample_target",
    "sample_targets",
    "SingleCycleFamily",
    "single_cycle_family",
    "crease_vertices",
    "CYCLE_MODES",
    "cycle_zones",
    "run_cycles",
]

GOALS = ("tip_pose", "tip_position", "vertices")
_SCALE_MM = 60.0  # positions in the observation are divided by the lattice length
#: zone temperatures are observed as T / 100 °C: an absolute scale (the melting point is always
#: 0.62), within [0, 1] for every ambient and full-power temperature the presets draw
_TEMPERATURE_SCALE_C = 100.0
_SELECTIONS = np.array([c for c in itertools.product(range(4), repeat=3) if any(c)])  # 63 selections
#: grid lines of the lattice (row neighbours, then column neighbours), vertex index pairs
_ONE_HOT = np.vstack([np.zeros(3), np.eye(3)])  # compliant axis 0..3 → one-hot over ω_i,1..3
_VERTEX_MEAN = np.full(fl.N_VERTICES, 1.0 / fl.N_VERTICES)
_HEATER_MEAN = np.full(fl.N_HEATERS, 1.0 / fl.N_HEATERS)
_ONES_HEATERS = np.ones(fl.N_HEATERS, dtype=np.int64)
#: the info's error and reward terms, in the order of the compiled task code's columns
_ERROR_NAMES = ("tip_error_mm", "normal_error_deg", "vertex_rms_error_mm", "vertex_max_error_mm", "error_mm",
                "within_tolerance", "shape_frozen", "is_success")
_TERM_NAMES = ("reward_error", "reward_energy", "reward_time", "reward_success")
GRID_BARS = [(v, v + 1) for v in range(fl.N_VERTICES) if v % 3 != 2] + [(v, v + 3) for v in range(18)]


def crease_vertices(segment: int, axis: int) -> tuple[int, int]:
    """The two vertices at the ends of the crease line of ``axis`` (1, 2, 3) in ``segment``."""
    base = 6 * segment
    return {1: (base, base + 8), 2: (base + 2, base + 6), 3: (base + 3, base + 5)}[axis]


def goal_features(shape: fl.LatticeShape, goal: str) -> np.ndarray:
    """The goal quantities of a shape (batched): tip position + normal (6), tip position (3)
    or the 21 vertices (63), in mm and unit vectors."""
    lead = shape.vertices.shape[:-2]
    if goal == "vertices":
        return shape.vertices.reshape(*lead, 3 * fl.N_VERTICES)
    tip = shape.tip
    if goal == "tip_position":
        return tip[..., :3, 3]
    return np.concatenate([tip[..., :3, 3], tip[..., :3, 2]], axis=-1)


class SingleCycleFamily:
    """Every shape one cycle from the flat sheet can give: 63 axis selections × one tension.

    The tendon crosses each crease with one span, so in one cycle each melted joint obeys
    ``k θ = f m_a(θ)`` with its own moment arm m_a: all joints of one axis type share the angle
    θ_a(s) of the tension/stiffness ratio s = f/k. The table comes from a fine grid of θ per
    type (s = θ/m_a(θ) in closed form, up to 1.2 × the stall force); the exponentials of every
    segment × axis × s are kept, so the shapes of the whole family are products of
    precomputed 4×4 matrices.
    """

    def __init__(self, params: LatticeParams, n: int = 200) -> None:
        self.params = params
        s_tabs, th_tabs = [], []
        for a in (1, 2, 3):
            end = fl.solve_tension((a, 0, 0), 1.2 * params.tendon_force_max, params).angles[0]
            end = math.copysign(min(abs(end), math.pi), end)  # a channel-routed crease has no limit of its own
            th = np.linspace(0.0, end, n)
            sel = np.zeros((n, 3), dtype=np.int64)
            sel[:, 0] = a
            q = np.zeros((n, 3))
            q[:, 0] = th
            arm = -fl.tendon_jacobian(sel, q, params)[:, 0]
            s_tabs.append(th / arm)  # arm has the sign of θ: s >= 0, increasing along the grid
            th_tabs.append(th)
        self.s = np.unique(np.concatenate(s_tabs))
        #: (3 axis types, M) the joint angle of each type at every s of the common grid, rad
        self.theta = np.stack([np.interp(self.s, st, tt) for st, tt in zip(s_tabs, th_tabs, strict=True)])
        tw = fl.flat_twists(params)  # (3 segments, 3 axes, 6)
        E = np.empty((3, 4, len(self.s), 4, 4))
        E[:, 0] = np.eye(4)
        E[:, 1:] = fl.twist_exp(tw[:, :, None, :], self.theta[None, :, :])
        sel = _SELECTIONS
        P1 = E[0, sel[:, 0]]
        P2 = P1 @ E[1, sel[:, 1]]
        P3 = P2 @ E[2, sel[:, 2]]
        self._prefix = np.stack([np.broadcast_to(np.eye(4), P1.shape), P1, P2, P3], axis=2)  # (63, M, 4, 4, 4)
        g0 = np.eye(4)
        g0[:3, 3] = (params.grid_pitch, (fl.N_ROWS - 1) * params.grid_pitch, 0.0)
        self.tips = P3 @ g0  # (63, M, 4, 4)
        mask = fl.distal_mask(params)  # (3, 3, 21)
        level = np.zeros((len(sel), fl.N_VERTICES), dtype=np.int64)
        for i in range(3):
            m = mask[i, np.clip(sel[:, i] - 1, 0, 2)] & (sel[:, i] > 0)[:, None]
            level = np.where(m, i + 1, level)
        self._level = level  # a vertex moves with the first `level` joints (the sets are nested)
        self._v0 = fl.grid_vertices(params)
        self._tree = None
        self._pose_trees: dict[tuple[float, float], cKDTree] = {}

    def vertices(self, index: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Vertices of the family, mm: (63, M, 21, 3), or (n, 21, 3) at ``index`` = (selection
        indices, s indices)."""
        if index is None:
            G = self._prefix[np.arange(len(_SELECTIONS))[:, None], :, self._level].transpose(0, 2, 1, 3, 4)
        else:
            c, j = index
            G = self._prefix[c[:, None], j[:, None], self._level[c]]  # (n, 21, 4, 4)
        return np.einsum("...vij,vj->...vi", G[..., :3, :3], self._v0) + G[..., :3, 3]

    def margin(self, target: fl.LatticeShape, goal: str, tolerances: tuple[float, float, float]) -> float:
        """The smallest goal error of the family in units of its tolerance; <= 1 means one cycle
        can succeed. ``tolerances`` = (tip position mm, normal deg, largest vertex error mm);
        for a pose goal the larger of the position and normal ratios counts. The batch of one
        of :meth:`margins`."""
        return float(self.margins(target.tip[None], target.vertices[None], goal, tolerances)[0])

    def margins(self, tips: np.ndarray, vertices: np.ndarray, goal: str,
                tolerances: tuple[float, float, float]) -> np.ndarray:
        """:meth:`margin` of n targets: tip frames (n, 4, 4) and vertices (n, 21, 3) mm.

        Exact, but only the members near a target are scored: for a pose goal a k-d tree of the
        family's tip poses scaled by the tolerances gives a near member, whose score U bounds the
        answer, and then every member within √2·U there (no member farther away can score below
        U); for the vertex goal the members whose tip is within 3 tolerances. The queries and
        scores run for all targets at once (the candidates of all targets in one array)."""
        pos_tol, normal_tol_deg, vertex_tol = tolerances
        p0 = np.ascontiguousarray(tips[:, :3, 3])
        n = p0.shape[0]
        tree, positions, normals = self._tip_index()
        M = self.tips.shape[1]
        if goal == "tip_position":
            return tree.query(p0)[0] / pos_tol
        if goal == "vertices":
            # the tip centre is vertex 19, so the largest vertex error is at least its error:
            # only the members within 3 tolerances there need all their vertices
            idx, owner = _flatten(tree.query_ball_point(p0, 3.0 * vertex_tol))
            out = np.full(n, 3.0)
            if idx.size:
                err = np.linalg.norm(self.vertices((idx // M, idx % M)) - vertices[owner], axis=-1).max(axis=-1)
                np.minimum.at(out, owner, err / vertex_tol)
            return out
        tn = tips[:, :3, 2]

        def score(idx: np.ndarray, owner: np.ndarray) -> np.ndarray:
            pos = np.linalg.norm(positions[idx] - p0[owner], axis=-1)
            c = np.clip(np.einsum("ij,ij->i", normals[idx], tn[owner]), -1.0, 1.0)
            return np.maximum(pos / pos_tol, np.degrees(np.arccos(c)) / normal_tol_deg)

        # in (position / pos_tol, normal / normal_tol) a member scoring below U lies within
        # √2·U (the chord between normals is shorter than their angle): the nearest member
        # there bounds the answer, and the ball of √2 times its score holds every better one
        pose_tree = self._pose_index(pos_tol, normal_tol_deg)
        key = np.concatenate([p0 / pos_tol, tn / math.radians(normal_tol_deg)], axis=1)
        bound = score(pose_tree.query(key)[1], np.arange(n))
        idx, owner = _flatten(pose_tree.query_ball_point(key, bound * math.sqrt(2.0) * (1.0 + 1e-9)))
        out = bound.copy()
        if idx.size:
            np.minimum.at(out, owner, score(idx, owner))
        return out

    def _pose_index(self, pos_tol: float, normal_tol_deg: float) -> cKDTree:
        key = (float(pos_tol), float(normal_tol_deg))
        if key not in self._pose_trees:
            _, positions, normals = self._tip_index()
            self._pose_trees[key] = cKDTree(np.concatenate(
                [positions / pos_tol, normals / math.radians(normal_tol_deg)], axis=1))
        return self._pose_trees[key]

    def _tip_index(self):
        if self._tree is None:
            positions = np.ascontiguousarray(self.tips[..., :3, 3].reshape(-1, 3))
            self._tree = (cKDTree(positions), positions, np.ascontiguousarray(self.tips[..., :3, 2].reshape(-1, 3)))
        return self._tree


def _stacked(params: Sequence[LatticeParams]) -> LatticeParams:
    """:func:`stack_params` of a batch's params; the one object itself when every env has it
    (the nominal batch: no field-by-field comparison of thousands of copies)."""
    first = params[0]
    return first if all(p is first for p in params) else stack_params(list(params))


def _flatten(lists) -> tuple[np.ndarray, np.ndarray]:
    """The indices of a k-d tree's ball queries (an object array of lists) as one array, and
    the query each came from."""
    sizes = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
    if sizes.sum() == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    idx = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if len(x)])
    return idx, np.repeat(np.arange(len(lists)), sizes)


@functools.cache
def _task_kernels():
    """The compiled task code (imports numba; only for envs whose backend runs numba)."""
    return load_kernels("cj_envs.envs._lattice_shape_kernels", "LatticeShape's task code")


@functools.lru_cache(maxsize=2)
def single_cycle_family(params: LatticeParams) -> SingleCycleFamily:
    """The :class:`SingleCycleFamily` of ``params`` (a pure function of them, cached: it holds
    some 25 MB of matrices, and the env asks for the nominal params' only)."""
    return SingleCycleFamily(params)


def sample_target(
    rng: np.random.Generator, params: LatticeParams, n_cycles: int, *, min_bend_rad: float = 0.15,
    max_tries: int = 200, max_displacement: float = math.inf,
) -> tuple[LatticeReference, list[dict[str, Any]]]:
    """A reference shape left by ``n_cycles`` random feasible melt/bend/solidify cycles.

    Each cycle melts a random non-empty set of still-flat segments about random axes, pulls the
    tendon a random further 20–100 % of what 90 % of the stall force could give, and solidifies
    with the tendon held. A cycle in which a melted segment bends less than ``min_bend_rad`` or
    the tendon stalls is redrawn; no pull goes beyond ``max_displacement`` mm in all (the env's
    tendon range: with ``tendon_routing="channel"`` the stall force alone bends a crease by
    several radians). Returns the reference and the cycles (``{"axes", "angles",
    "displacement_mm"}``). The batch of one of :func:`sample_targets`.
    """
    return sample_targets([rng], [params], [n_cycles], min_bend_rad=min_bend_rad, max_tries=max_tries,
                          max_displacement=max_displacement)[0]


def sample_targets(
    rngs: Sequence[np.random.Generator], params: Sequence[LatticeParams], n_cycles: Sequence[int], *,
    min_bend_rad: float = 0.15, max_tries: int = 200,
    accept: Callable[[list[int], np.ndarray, np.ndarray], np.ndarray] | None = None, max_redraws: int = 50,
    max_displacement: float = math.inf, engine: str = "numpy",
) -> list[tuple[LatticeReference, list[dict[str, Any]]]]:
    """:func:`sample_target` for several envs at once, each from its own generator and params.

    The envs run in lockstep: every round draws each active env's next cycle from its
    generator (in the order :func:`sample_target` draws), then solves all their statics in one
    batch. ``accept(js, ref_axes, ref_bends)``, if given, judges the targets the envs ``js``
    finished in a round (arrays (len(js), 3)) and returns which it keeps; a rejected one is
    drawn again from scratch (at most ``max_redraws`` times, then ``RuntimeError``).
    ``engine`` solves the statics (``fl.ENGINES``; the engines agree to 1e-9, so the draws are
    the same).
    """
    for n in n_cycles:
        if n not in (1, 2, 3):
            raise ValueError(f"n_cycles must be 1, 2 or 3, got {n!r}")
    B = len(rngs)
    stacked = _stacked(params)
    c = fl._Consts.of(stacked)
    numba = fl.resolve_engine(engine) == "numba"
    consts = fl.kernel_constants(stacked, B) if numba else None

    def solve(act, axes, mode: str, cmd) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(angles, tendon length, converged, saturated, slack) of the envs ``act`` from rest."""
        if numba:
            ct = c.take(act)
            rest = fl._rest_core(axes, ra[act], rb[act], ct.memory)
            st = fl._solve_rows_numba(axes, ra[act], rb[act], rest, np.zeros(act.size), cmd,
                                      fl._const_rows(consts, act), c.channel, mode)
            return st.angles, st.tendon_length, st.converged, st.saturated, st.slack
        pb = fl._problem(axes, ra[act], rb[act], None, c.take(act))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if mode == "tension":
                out = fl._tension_core(pb, cmd, 1e-9, 100)
            else:
                out = fl._displacement_core(pb, cmd, np.full(act.size, np.nan), 1e-9, 1e-8, 60)
        return out.angles, out.length, out.converged, out.saturated, out.slack

    L_flat = np.broadcast_to((fl.N_EYELETS - 1) * fl._flat(c.a), (B,))
    f_pull = np.broadcast_to(0.9 * fl._flat(c.fmax), (B,))
    ra = np.zeros((B, 3), dtype=np.int64)
    rb = np.zeros((B, 3))
    d = np.zeros(B)
    tries, redraws, cycle = [0] * B, [0] * B, [0] * B
    free: list[list[int]] = [[0, 1, 2] for _ in range(B)]
    cycles: list[list[dict[str, Any]]] = [[] for _ in range(B)]
    results: list[Any] = [None] * B

    def restart(j: int) -> None:
        ra[j], rb[j], d[j], free[j], cycles[j], cycle[j] = 0, 0.0, 0.0, [0, 1, 2], [], 0

    active = list(range(B))
    while active:
        act = np.array(active)
        axes = np.zeros((act.size, 3), dtype=np.int64)
        segs_of = []
        for r, j in enumerate(active):
            rng, n, fr = rngs[j], n_cycles[j], free[j]
            k = int(rng.integers(1, len(fr) - (n - cycle[j] - 1) + 1))
            # choice over the count draws what choice over the list does (and skips its conversion)
            segs = sorted(fr[i] for i in rng.choice(len(fr), size=k, replace=False).tolist())
            axes[r, segs] = rng.integers(1, 4, size=k)
            segs_of.append(segs)
        length_max = solve(act, axes, "tension", np.ascontiguousarray(f_pull[act]))[1]
        room = np.minimum((L_flat[act] - d[act]) - length_max, max_displacement - d[act])
        pull = np.array([float(rngs[j].uniform(0.2, 1.0)) for j in active]) * room
        angles, length, converged, saturated, slack = solve(act, axes, "displacement", d[act] + pull)
        nxt, finished = [], []
        melted = axes > 0
        bent = np.all((np.abs(angles) >= min_bend_rad) | ~melted, axis=1)
        good = converged & ~saturated & ~slack & bent
        g = np.flatnonzero(good)
        if g.size:  # the cycles that worked solidify, all at once
            rows = act[g]
            ra[rows], rb[rows] = fl._solidify_core(ra[rows], rb[rows], axes[g], angles[g])
            d[rows] = L_flat[rows] - length[g]
        good_rows, axes_rows, angle_rows = good.tolist(), axes.tolist(), angles.tolist()
        for r, j in enumerate(active):
            if not good_rows[r]:
                tries[j] += 1
                if tries[j] >= max_tries:
                    raise RuntimeError(f"no feasible {n_cycles[j]}-cycle target in {max_tries} tries "
                                       "(check the params)")
                restart(j)
                nxt.append(j)
                continue
            segs = segs_of[r]
            cycles[j].append({"axes": tuple(axes_rows[r]), "angles": tuple(angle_rows[r]),
                              "displacement_mm": float(d[j])})
            free[j] = [s for s in free[j] if s not in segs]
            cycle[j] += 1
            if cycle[j] < n_cycles[j]:
                nxt.append(j)
                continue
            finished.append(j)
        keep = np.ones(len(finished), dtype=bool) if accept is None or not finished else \
            accept(finished, ra[finished], rb[finished])
        for j, ok in zip(finished, keep, strict=True):
            if ok:
                results[j] = (LatticeReference(tuple(ra[j].tolist()), tuple(rb[j].tolist())), cycles[j])
                continue
            redraws[j] += 1
            if redraws[j] >= max_redraws:
                raise RuntimeError("could not draw a multi-cycle target that no single cycle reaches")
            tries[j] = 0
            restart(j)
            nxt.append(j)
        active = nxt
    return results


#: the action modes with one env step per melt/bend/solidify cycle
CYCLE_MODES = ("cycle", "cycle_box")
#: the fewest control periods of a cycle (``cycle_steps``): ~8 s to melt from cold, 1 to pull, ~6 to solidify
_MIN_CYCLE_STEPS = 12
#: a cycle's cooling is left at least this many periods (its heating stops this many before the end)
_COOL_STEPS = 10


class _BackendRows:
    """A single lattice backend seen as a batch of one (what :func:`run_cycles` steps): the
    analytic backend's own batch is used directly; this is for the others (MuJoCo)."""

    def __init__(self, backend: Any) -> None:
        self.backend = backend

    def step(self, heaters: np.ndarray, tendon: np.ndarray) -> None:
        self.backend.step(np.concatenate([heaters[0], tendon[:1]]))

    def temperatures(self) -> np.ndarray:
        return np.asarray(self.backend.temperatures())[None]

    def melted(self) -> np.ndarray:
        return np.asarray(self.backend.melted())[None]

    def compliant_axes(self) -> np.ndarray:
        return np.asarray(self.backend.compliant_axes())[None]

    def tendon_displacement(self) -> np.ndarray:
        return np.array([self.backend.tendon_displacement()])


def cycle_zones(selection: np.ndarray) -> np.ndarray:
    """(B, 6) bools: the heater zones that melt the axes ``selection`` (B, 3) (0: segment left
    alone, 1 / 2: one diagonal's heater, 3: both, the transverse axis)."""
    sel = np.asarray(selection)
    zones = np.zeros((sel.shape[0], fl.N_HEATERS), dtype=bool)
    zones[:, 0::2] = (sel == 1) | (sel == 3)
    zones[:, 1::2] = (sel == 2) | (sel == 3)
    return zones


def run_cycles(batch: Any, selection: np.ndarray, pull_mm: np.ndarray, *, steps: int, max_tendon_mm: float,
               hold_temperature: float, max_heat_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One melt/bend/solidify cycle of every lattice of ``batch``, ``steps`` control periods long.

    Per lattice: **heat** the zones of its ``selection`` (B, 3) with the tendon held where it
    is, until those zones are molten and the segments compliant about the chosen axes (at most
    ``max_heat_steps`` periods; then the cycle cools without a pull); **pull** the tendon
    ``pull_mm`` (B,) further (mm; the command stays within [0, ``max_tendon_mm``]) for one
    period, the zones kept molten by a bang-bang heater below ``hold_temperature`` (°C);
    **cool** with the heaters off and the tendon held at its actual displacement until no zone
    is molten; then **hold** (heaters off) until the cycle's ``steps`` are over, so every
    lattice of the batch runs the same number of periods (a lattice's cycle does not depend on
    the batch it is in). A selection of all zeros holds for the whole cycle ("stop/freeze").

    Returns (heater-seconds in units of ``dt`` (B,), the final tendon command mm (B,), the mean
    heater power of each zone over the cycle (B, 6)).
    """
    sel = np.asarray(selection, dtype=np.int64)
    B = sel.shape[0]
    zones = cycle_zones(sel)
    chosen = sel > 0
    phase = np.where(chosen.any(axis=1), 0, 3)  # 0 heat, 1 pull, 2 cool, 3 hold
    hold = np.array(batch.tendon_displacement(), dtype=float)
    heat_steps = np.zeros(B, dtype=np.int64)
    power = np.zeros((B, fl.N_HEATERS))
    command = hold.copy()
    for _ in range(steps):
        temps = batch.temperatures()
        heaters = np.zeros((B, fl.N_HEATERS))
        heat, pull = phase == 0, phase == 1
        heaters[heat] = zones[heat]
        heaters[pull] = zones[pull] & (temps[pull] < hold_temperature)
        command = np.where(pull, np.minimum(np.maximum(hold + pull_mm, 0.0), max_tendon_mm), hold)
        batch.step(heaters, command)
        power += heaters
        melted, axes = batch.melted(), batch.compliant_axes()
        heat_steps += heat
        ready = np.all(melted | ~zones, axis=1) & np.all((axes == sel) | ~chosen, axis=1)
        displacement = np.asarray(batch.tendon_displacement(), dtype=float)
        hold = np.where(pull, displacement, hold)
        solid = ~melted.any(axis=1)
        phase = np.select([heat & ready, heat & (heat_steps >= max_heat_steps), pull, (phase == 2) & solid],
                          [1, 2, 2, 3], phase)
    return power.sum(axis=1), command, power / steps


def _choice(name: str, value: Any, options: Sequence[str]) -> str:
    """Kwarg ``name``, one of the strings ``options``; else an error naming it."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be one of {tuple(options)}, got {value!r} ({type(value).__name__})")
    if value not in options:
        raise ValueError(f"{name} must be one of {tuple(options)}, got {value!r}")
    return value


def _real(name: str, value: Any, *, low: float, low_open: bool = False, high: float = math.inf) -> float:
    """Kwarg ``name`` as a float: a real number (no bool, no string, no array), finite and in
    its range; a ``TypeError`` or ``ValueError`` naming it otherwise."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not (math.isfinite(v) and (v > low if low_open else v >= low) and v <= high):
        lo = f"{'>' if low_open else '>='} {low:g}"
        raise ValueError(f"{name} must be finite and {lo}" + (f" and <= {high:g}" if high < math.inf else "")
                         + f", got {value!r}")
    return v


def _integer(name: str, value: Any, *, low: int) -> int:
    """Kwarg ``name`` as an int >= ``low``: an integer type (no bool, no float, not even 3.0:
    a count given as a float is a slip worth hearing about); else an error naming it."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an integer >= {low}, got {value!r} ({type(value).__name__})")
    if value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _n_cycles(name: str, value: Any) -> int | str:
    """``n_cycles``: 1, 2, 3 (integers) or ``"random"``."""
    if isinstance(value, str) and value == "random":
        return value
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer | str):
        raise TypeError(f"{name} must be 1, 2, 3 or 'random', got {value!r} ({type(value).__name__})")
    if value not in (1, 2, 3):
        raise ValueError(f"{name} must be 1, 2, 3 or 'random', got {value!r}")
    return int(value)


class LatticeShapeEnv(CJEnv):
    """Melt axes and pull the tendon to freeze the lattice in a target shape (module docstring)."""

    system = "lattice"
    params_class = LatticeParams
    config_name = "LatticeShape"
    reports_success = True
    shaping_distance_key = "error_mm"  # the task's error: tip, tip + normal, or vertex RMS (goal option)
    safety_flags = ("solver_failed", "tendon_saturated")
    eval_protocol = EvalProtocol(
        n_episodes=100,
        seed=40_000,
        env_kwargs={"n_cycles": 2},
        primary_metric="success",
        higher_is_better=True,
        report_metrics=("success", "final_error_mm", "final_tip_error_mm", "heater_seconds", "time_to_success_s"),
        description="two-cycle targets (no single cycle reaches them), 90 s; success = frozen within 1 mm and 3 deg",
    )
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        *,
        goal: str = "tip_pose",
        observe: str = "vertices",
        n_cycles: int | str = "random",
        action_mode: str = "continuous",
        tendon_levels: int = 161,
        cycle_steps: int = 24,
        max_tendon_mm: float = 8.0,
        dt: float = 1.0,
        min_bend_rad: float = 0.15,
        position_tolerance_mm: float = 1.0,
        normal_tolerance_deg: float = 3.0,
        vertex_tolerance_mm: float = 1.5,
        single_cycle_margin: float = 1.5,
        error_weight: float = 0.05,
        normal_weight_mm: float = 10.0,
        energy_weight: float = 0.1,
        time_weight: float = 0.02,
        success_bonus: float = 10.0,
        params: LatticeParams | None = None,
        backend: str = "analytic",
        backend_kwargs: Mapping[str, Any] | None = None,
        randomization: str | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        _choice("goal", goal, GOALS)
        _choice("observe", observe, ("vertices", "tip"))
        n_cycles = _n_cycles("n_cycles", n_cycles)
        _choice("action_mode", action_mode, ("continuous", "multidiscrete", *CYCLE_MODES))
        tendon_levels = _integer("tendon_levels", tendon_levels, low=2)
        cycle_steps = _integer("cycle_steps", cycle_steps, low=_MIN_CYCLE_STEPS)
        # the kwargs in their units; > 0 (open) for scales and tolerances, >= 0 for the weights
        positive = {"max_tendon_mm": (max_tendon_mm, math.inf), "dt": (dt, math.inf),
                    "min_bend_rad": (min_bend_rad, math.pi),  # a crease folds flat at π
                    "position_tolerance_mm": (position_tolerance_mm, math.inf),
                    "normal_tolerance_deg": (normal_tolerance_deg, 180.0),
                    "vertex_tolerance_mm": (vertex_tolerance_mm, math.inf),
                    "single_cycle_margin": (single_cycle_margin, math.inf)}
        checked = {name: _real(name, v, low=0.0, low_open=True, high=high) for name, (v, high) in positive.items()}
        for name, v in (("error_weight", error_weight), ("normal_weight_mm", normal_weight_mm),
                        ("energy_weight", energy_weight), ("time_weight", time_weight),
                        ("success_bonus", success_bonus)):
            checked[name] = _real(name, v, low=0.0)
        if not isinstance(backend, str):
            raise TypeError(f"backend must be a backend name (str), got {backend!r} ({type(backend).__name__})")
        if backend_kwargs is not None and not isinstance(backend_kwargs, Mapping):
            raise TypeError(f"backend_kwargs must be a mapping, got {type(backend_kwargs).__name__}")
        if backend_kwargs and "dt" in backend_kwargs:
            raise ValueError("give the control period as dt=, not backend_kwargs['dt'] (the env's clock and "
                             "the backend's must agree)")
        bk = {"dt": checked["dt"], **dict(backend_kwargs or {})}
        super().__init__(params=params, backend=backend, backend_kwargs=bk, randomization=randomization,
                         render_mode=render_mode)
        self.goal, self.observe, self.n_cycles = goal, observe, n_cycles
        self.action_mode, self.tendon_levels = action_mode, tendon_levels
        self.cycle_steps = cycle_steps
        if action_mode in CYCLE_MODES and getattr(self.backend, "mode", "displacement") != "displacement":
            raise ValueError(f"action_mode={action_mode!r} pulls the tendon by millimetres: it needs "
                             f"backend_kwargs mode='displacement', got {self.backend.mode!r}")
        #: a cycle's zones are kept molten below this while it pulls (°C): between solidifying and melting
        self.hold_temperature = 0.5 * (self.nominal_params.T_solidify + self.nominal_params.T_melt)
        self.max_tendon_mm: float = checked["max_tendon_mm"]
        self.dt: float = checked["dt"]
        self.min_bend_rad: float = checked["min_bend_rad"]
        self.position_tolerance_mm: float = checked["position_tolerance_mm"]
        self.normal_tolerance_deg: float = checked["normal_tolerance_deg"]
        self.vertex_tolerance_mm: float = checked["vertex_tolerance_mm"]
        self.single_cycle_margin: float = checked["single_cycle_margin"]
        self.error_weight: float = checked["error_weight"]
        self.normal_weight_mm: float = checked["normal_weight_mm"]
        self.energy_weight: float = checked["energy_weight"]
        self.time_weight: float = checked["time_weight"]
        self.success_bonus: float = checked["success_bonus"]

        if action_mode == "continuous":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(fl.N_HEATERS + 1,), dtype=np.float32)
        elif action_mode == "cycle":
            self.action_space = spaces.MultiDiscrete([4, 4, 4, self.tendon_levels])
        elif action_mode == "cycle_box":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        else:
            self.action_space = spaces.MultiDiscrete([2] * fl.N_HEATERS + [self.tendon_levels])
        n_shape = 3 * fl.N_VERTICES if observe == "vertices" else 6
        n_goal = {"tip_pose": 6, "tip_position": 3, "vertices": 3 * fl.N_VERTICES}[goal]
        sizes = [("temperature", 6), ("melted", 6), ("axes", 9), ("tendon", 3), ("bends", 3),
                 ("shape", n_shape), ("goal", n_goal)]
        self.obs_slices: dict[str, slice] = {}
        lo, hi, start = [], [], 0
        for name, n in sizes:
            self.obs_slices[name] = slice(start, start + n)
            start += n
            if name in ("temperature", "melted", "axes"):
                lo.append(np.zeros(n)), hi.append(np.ones(n))
            elif name == "tendon":
                lo.append(np.array([0.0, -0.5, 0.0])), hi.append(np.array([1.0, 1.5, 1.5]))
            elif name == "bends":
                lo.append(-np.ones(n)), hi.append(np.ones(n))
            else:  # positions / 60 mm and unit normals: the lattice stays within 1.2 lengths of the base
                lo.append(np.full(n, -1.5)), hi.append(np.full(n, 1.5))
        self.observation_space = spaces.Box(np.concatenate(lo).astype(np.float32),
                                            np.concatenate(hi).astype(np.float32), dtype=np.float32)
        self.target_reference = LatticeReference()
        self.target_cycles: list[dict[str, Any]] = []
        self._obs_low = self.observation_space.low.copy()
        self._obs_high = self.observation_space.high.copy()
        self._set_target(LatticeReference(), [])
        self._command_mm = 0.0
        self._t = 0.0
        self._heater_seconds = 0.0
        self._heaters = np.zeros(fl.N_HEATERS)  # the last step's heater powers (for the frames)
        self._trail: list[np.ndarray] = []  # tip positions of the episode, mm (kept when rendering)
        #: the task code runs compiled (``_lattice_shape_kernels``) when the physics does
        self.compiled_task = getattr(self.backend, "engine", "numpy") == "numba" and hasattr(self.backend, "batch")
        self._task = self._task_constants() if self.compiled_task else None
        self._score_out = (np.empty(1, dtype=bool), np.empty((1, 8)), np.empty((1, 4)), np.empty(1))
        self._check_targets_drawable()

    # --- task code on batches (the single env is the batch of one; the vector env calls it too)
    def _decode_batch(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Heater powers (B, 6) and tendon commands (B,) mm of checked actions (B, 7)."""
        if self.action_mode == "continuous":
            a = np.minimum(np.maximum(a, -1.0), 1.0)  # finite (checked): np.clip's wrapper costs more
            return (a[:, :6] > 0).astype(float), 0.5 * (a[:, 6] + 1.0) * self.max_tendon_mm
        if np.any((a < 0) | (a >= self.action_space.nvec)):
            bad = np.flatnonzero(np.any((a < 0) | (a >= self.action_space.nvec), axis=1))
            raise ValueError(f"actions of envs {bad.tolist()} are not in {self.action_space}")
        return a[:, :6].astype(float), a[:, 6] / (self.tendon_levels - 1) * self.max_tendon_mm

    def _goal_scaled(self, shape: fl.LatticeShape) -> np.ndarray:
        """(B, n_goal) the goal slice of the observation for target shapes (batched)."""
        x = goal_features(shape, self.goal)
        if self.goal == "tip_pose":
            return np.concatenate([x[:, :3] / _SCALE_MM, x[:, 3:]], axis=1)
        return x / _SCALE_MM

    def _observe(self, temperature, melted, axes, command_mm, displacement, tension, bends, vertices, tip,
                 goal_scaled) -> tuple[np.ndarray, np.ndarray]:
        """(B, n) float32 observations from batched quantities (see the Observation Space), and
        (B,) bools: which rows had an entry outside the bounds (``info["obs_clipped"]``).

        Each piece is written once into its slice of a float32 array and clipped there (the
        bounds are float32 numbers, so clipping after the cast gives the same values)."""
        p = self.nominal_params
        B = temperature.shape[0]
        sl = self.obs_slices
        obs = np.empty((B, self.observation_space.shape[0]), dtype=np.float32)
        obs[:, sl["temperature"]] = temperature * (1.0 / _TEMPERATURE_SCALE_C)
        obs[:, sl["melted"]] = melted
        obs[:, sl["axes"]] = _ONE_HOT[axes].reshape(B, 9)
        t0 = sl["tendon"].start
        obs[:, t0] = command_mm / self.max_tendon_mm
        obs[:, t0 + 1] = displacement / self.max_tendon_mm
        obs[:, t0 + 2] = tension / p.tendon_force_max
        obs[:, sl["bends"]] = bends / math.pi
        shape = obs[:, sl["shape"]]
        if self.observe == "vertices":
            shape[...] = vertices.reshape(B, -1)
            shape *= np.float32(1.0 / _SCALE_MM)
        else:
            shape[:, :3] = tip[:, :3, 3] / _SCALE_MM
            shape[:, 3:] = tip[:, :3, 2]
        obs[:, sl["goal"]] = goal_scaled
        out = obs < self._obs_low
        out |= obs > self._obs_high
        clipped = out.any(axis=1) if out.any() else np.zeros(B, dtype=bool)  # the row test only when one is
        np.maximum(obs, self._obs_low, out=obs)
        return np.minimum(obs, self._obs_high, out=obs), clipped

    def _errors_batch(self, vertices, tip, target_vertices, target_tip, melted) -> dict[str, np.ndarray]:
        """The error terms of the info, (B,) arrays, from batched shapes and targets (sums over
        the 3 coordinates by columns, over the 21 vertices as products with a weight vector:
        numpy's reductions over short rows are slow on large batches)."""
        n, nt = tip[:, :3, 2], target_tip[:, :3, 2]
        c = np.clip(n[:, 0] * nt[:, 0] + n[:, 1] * nt[:, 1] + n[:, 2] * nt[:, 2], -1.0, 1.0)
        d = vertices - target_vertices
        d *= d
        dv2 = d[..., 0] + d[..., 1] + d[..., 2]
        dt = tip[:, :3, 3] - target_tip[:, :3, 3]
        if dv2.shape[0] < 256:
            vmax = dv2.max(axis=1)
        else:  # by columns: a reduction over rows of 21 costs ~5x the 20 maxima on large batches
            vmax = dv2[:, 0].copy()
            for v in range(1, fl.N_VERTICES):
                np.maximum(vmax, dv2[:, v], out=vmax)
        out = {
            "tip_error_mm": np.sqrt(dt[:, 0] * dt[:, 0] + dt[:, 1] * dt[:, 1] + dt[:, 2] * dt[:, 2]),
            "normal_error_deg": np.degrees(np.arccos(c)),
            "vertex_rms_error_mm": np.sqrt(dv2 @ _VERTEX_MEAN),
            "vertex_max_error_mm": np.sqrt(vmax),
        }
        if self.goal == "vertices":
            err = out["vertex_rms_error_mm"]
            within = out["vertex_max_error_mm"] <= self.vertex_tolerance_mm
        elif self.goal == "tip_position":
            err = out["tip_error_mm"]
            within = err <= self.position_tolerance_mm
        else:
            err = out["tip_error_mm"] + self.normal_weight_mm * np.radians(out["normal_error_deg"])
            within = (out["tip_error_mm"] <= self.position_tolerance_mm) & \
                (out["normal_error_deg"] <= self.normal_tolerance_deg)
        frozen = (melted @ _ONES_HEATERS) == 0
        out.update(error_mm=err, within_tolerance=within, shape_frozen=frozen, is_success=within & frozen)
        return out

    def _reward_terms(self, errors: Mapping[str, np.ndarray], heaters: np.ndarray) -> dict[str, np.ndarray]:
        """The reward terms (B,) (see Rewards); the reward is their sum in this order."""
        B = heaters.shape[0]
        return {
            "reward_error": -self.error_weight * errors["error_mm"],
            "reward_energy": -self.energy_weight * (heaters @ _HEATER_MEAN),
            "reward_time": np.full(B, -self.time_weight),
            "reward_success": np.where(errors["is_success"], self.success_bonus, 0.0),
        }

    @staticmethod
    def _reward_sum(terms: Mapping[str, np.ndarray]) -> np.ndarray:
        return terms["reward_error"] + terms["reward_energy"] + terms["reward_time"] + terms["reward_success"]

    def _task_constants(self) -> np.ndarray:
        """The task's numbers for ``_lattice_shape_kernels.score_rows`` (its ``TASK_NAMES``)."""
        k = _task_kernels()
        goal = {"tip_pose": k.GOAL_TIP_POSE, "tip_position": k.GOAL_TIP_POSITION, "vertices": k.GOAL_VERTICES}
        values = {"goal": goal[self.goal], "observe_vertices": float(self.observe == "vertices"),
                  "max_tendon_mm": self.max_tendon_mm, "tendon_force_max": self.nominal_params.tendon_force_max,
                  "position_tolerance_mm": self.position_tolerance_mm,
                  "normal_tolerance_deg": self.normal_tolerance_deg, "vertex_tolerance_mm": self.vertex_tolerance_mm,
                  "normal_weight_mm": self.normal_weight_mm, "error_weight": self.error_weight,
                  "energy_weight": self.energy_weight, "time_weight": self.time_weight,
                  "success_bonus": self.success_bonus, "temperature_scale": _TEMPERATURE_SCALE_C}
        return np.array([values[name] for name in k.TASK_NAMES], dtype=float)

    def _score(self, batch: AnalyticLatticeBatch, command: np.ndarray, target_vertices: np.ndarray,
               target_tip: np.ndarray, goal_scaled: np.ndarray, heaters: np.ndarray, out=None):
        """The compiled :meth:`_observe`, :meth:`_errors_batch` and :meth:`_reward_terms` of every
        lattice of ``batch``: (obs (B, n) float32, clipped (B,), errors (B, 8) in the columns of
        ``ERROR_NAMES``, reward terms (B, 4), rewards (B,)); ``out``: arrays for all but obs
        (a new array every call)."""
        B = batch.num
        command = np.asarray(command, dtype=float)  # a float32 column would compile (and run) a slower variant
        obs = np.empty((B, self.observation_space.shape[0]), dtype=np.float32)
        clipped, errors, terms, reward = out or (np.empty(B, dtype=bool), np.empty((B, 8)), np.empty((B, 4)),
                                                 np.empty(B))
        k, chunks = _task_kernels(), batch.chunks
        score, lead = (k.score_rows, ()) if chunks == 1 else (k.score_rows_threaded, (chunks,))
        score(
            *lead, self._task, batch.temperatures(), batch.melted(), batch.compliant_axes(), command,
            batch.tendon_displacement(), batch.tendon_tension(), batch.segment_bends(), batch.vertex_positions(),
            batch.segment_frames(), target_vertices, target_tip, goal_scaled, heaters, self._obs_low,
            self._obs_high, obs, clipped, errors, terms, reward)
        return obs, clipped, errors, terms, reward

    # --- helpers --------------------------------------------------------------------------
    def _decode(self, action: Any) -> tuple[np.ndarray, float]:
        """Heater powers (6,) and the tendon command (mm) of one action, checked (see the Action
        Space): the array that is checked is the array that is used."""
        shape = (fl.N_HEATERS + 1,)
        what = "6 heaters and the tendon"
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be 7 numbers, shape {shape} ({what}), got {action!r}") from None
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape} ({what}), got shape {a.shape}")
        if self.action_mode == "continuous":
            if not np.isfinite(a).all():
                raise ValueError(f"action must be finite, got {a}")
        else:
            a = self._integer_actions(a)[None]
            nvec = self.action_space.nvec
            if np.any((a < 0) | (a >= nvec)):
                raise ValueError(f"action {a[0].tolist()} is not in {self.action_space}: entries must satisfy "
                                 f"0 <= a < {nvec.tolist()}")
        heaters, tendon = self._decode_batch(a.reshape(1, -1))
        return heaters[0], float(tendon[0])

    def _decode_cycle(self, action: Any) -> tuple[np.ndarray, float]:
        """(axis selection (3,), tendon pull mm) of one cycle action, checked (Action Space)."""
        shape = (4,)
        what = "3 axis choices and the tendon pull"
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be 4 numbers, shape {shape} ({what}), got {action!r}") from None
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape} ({what}), got shape {a.shape}")
        if self.action_mode == "cycle_box":
            if not np.isfinite(a).all():
                raise ValueError(f"action must be finite, got {a}")
        else:
            a = self._integer_actions(a)
        selection, pull = self._decode_cycle_batch(a.reshape(1, -1))
        return selection[0], float(pull[0])

    def _decode_cycle_batch(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axis selections (B, 3) and tendon pulls (B,) mm of checked cycle actions (B, 4)."""
        if self.action_mode == "cycle_box":
            a = np.minimum(np.maximum(a, -1.0), 1.0)
            selection = np.minimum(np.floor(2.0 * (a[:, :3] + 1.0)), 3).astype(np.int64)
            return selection, 0.5 * (a[:, 3] + 1.0) * self.max_tendon_mm
        nvec = self.action_space.nvec
        bad = np.any((a < 0) | (a >= nvec), axis=1)
        if bad.any():
            raise ValueError(f"actions {a[bad].tolist()} are not in {self.action_space}: entries must satisfy "
                             f"0 <= a < {nvec.tolist()}")
        return a[:, :3].astype(np.int64), a[:, 3] / (self.tendon_levels - 1) * self.max_tendon_mm

    def _run_cycle(self, rows: Any, selection: np.ndarray, pull_mm: np.ndarray):
        """:func:`run_cycles` with this env's cycle length, tendon range and hold temperature."""
        return run_cycles(rows, selection, pull_mm, steps=self.cycle_steps, max_tendon_mm=self.max_tendon_mm,
                          hold_temperature=self.hold_temperature, max_heat_steps=self.cycle_steps - _COOL_STEPS)

    def _integer_actions(self, a: np.ndarray) -> np.ndarray:
        """``a`` (any shape) as int64 when every entry is an integer (as Gymnasium's
        ``MultiDiscrete`` holds them); a non-finite or non-integer entry (160.5, not rounded) is a
        ``ValueError``."""
        if a.dtype.kind in "iub":
            return a.astype(np.int64)
        bad = ~np.isfinite(a)
        bad[~bad] = a[~bad] != np.floor(a[~bad])
        if bad.any():
            raise ValueError(f"action entries of {self.action_space} must be finite integers; got "
                             f"{a[bad].tolist()} (non-integer values are refused, not rounded)")
        return a.astype(np.int64)

    def _features(self) -> np.ndarray:
        be = self.backend
        if self.goal == "vertices":
            return be.vertex_positions().reshape(-1)
        tip = be.tip_frame()
        if self.goal == "tip_position":
            return tip[:3, 3].copy()
        return np.concatenate([tip[:3, 3], tip[:3, 2]])

    @staticmethod
    def _scaled(x: np.ndarray, goal_like: str) -> np.ndarray:
        x = np.array(x, dtype=float)
        if goal_like == "vertices" or goal_like == "tip_position":
            return x / _SCALE_MM
        x[:3] /= _SCALE_MM
        return x

    def _obs(self) -> tuple[np.ndarray, bool]:
        """The observation and whether it was clipped."""
        be = self.backend
        obs, clipped = self._observe(
            be.temperatures()[None], be.melted()[None], be.compliant_axes()[None], np.array([self._command_mm]),
            np.array([be.tendon_displacement()]), np.array([be.tendon_tension()]), be.segment_bends()[None],
            be.vertex_positions()[None], be.tip_frame()[None], self._goal_row,
        )
        return obs[0], bool(clipped[0])

    def _errors(self) -> dict[str, Any]:
        be = self.backend
        e = self._errors_batch(be.vertex_positions()[None], be.tip_frame()[None], self._target_shape.vertices[None],
                               self._target_shape.tip[None], be.melted()[None])
        return {k: (bool(v[0]) if v.dtype == bool else float(v[0])) for k, v in e.items()}

    def _set_target(self, ref: LatticeReference, cycles: list[dict[str, Any]]) -> None:
        self.target_reference = ref
        self.target_cycles = cycles
        self._target_shape = fl.lattice_shape((0, 0, 0), np.zeros(3), self.params, ref)
        self._target_rows = (self._target_shape.vertices[None], np.ascontiguousarray(self._target_shape.tip[None]))
        self._target = goal_features(self._target_shape, self.goal)
        self._goal_row = self._goal_scaled(fl.LatticeShape(self._target_shape.vertices[None],
                                                           self._target_shape.frames[None], None))

    def _draw_targets(self, rngs: Sequence[np.random.Generator], params: Sequence[LatticeParams],
                      n_cycles: Sequence[int]) -> list[tuple[LatticeReference, list[dict[str, Any]]]]:
        """Targets drawn from ``rngs`` with the episodes' params, in lockstep (multi-cycle targets
        that one cycle reaches are redrawn; judged with the nominal params)."""
        tols = (self.position_tolerance_mm, self.normal_tolerance_deg, self.vertex_tolerance_mm)
        family = single_cycle_family(self.nominal_params)

        consts = fl._Consts.of(_stacked(params))

        def accept(js: list[int], ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
            ok = np.array([n_cycles[j] == 1 for j in js])
            multi = np.flatnonzero(~ok)
            if multi.size:
                shapes = fl._shape_core(ra[multi], rb[multi], consts.take(np.asarray(js)[multi]), eyelets=False)
                ok[multi] = family.margins(shapes.tip, shapes.vertices, self.goal, tols) > self.single_cycle_margin
            return ok

        try:
            return sample_targets(rngs, params, n_cycles, min_bend_rad=self.min_bend_rad, accept=accept,
                                  max_displacement=self.max_tendon_mm,
                                  engine=getattr(self.backend, "engine", "numpy"))
        except RuntimeError as exc:
            raise RuntimeError(f"{exc}; the arguments that bound the targets: {self._target_arguments()}") from None

    def _target_arguments(self) -> str:
        names = ("min_bend_rad", "max_tendon_mm", "single_cycle_margin", "position_tolerance_mm",
                 "normal_tolerance_deg", "vertex_tolerance_mm")
        return ", ".join(f"{n}={getattr(self, n)!r}" for n in names)

    def _check_targets_drawable(self) -> None:
        """Draw one target of each number of cycles the env draws, with the nominal params and
        fixed generators (not the env's): arguments that leave no target (a ``min_bend_rad`` or
        tolerance no pull within ``max_tendon_mm`` can meet) are refused now, not at a reset.
        A few ms (the single-cycle family is cached)."""
        counts = (1, 2, 3) if self.n_cycles == "random" else (self.n_cycles,)
        try:
            self._draw_targets([np.random.default_rng(k) for k in counts], [self.nominal_params] * len(counts),
                               list(counts))
        except RuntimeError as exc:
            raise ValueError(f"these arguments leave no target to draw: {exc}") from None

    def _reset_options(self, options: Mapping[str, Any] | None) -> tuple[LatticeReference | None, Any]:
        """(fixed target or None, n_cycles) from the reset options, checked."""
        options = dict(options or {})
        target = options.pop("target", None)
        n_cycles = options.pop("n_cycles", self.n_cycles)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: ['n_cycles', 'target']")
        if target is not None:
            if isinstance(target, Mapping):
                unknown = set(target) - {"axes", "bends"}
                if unknown:
                    raise ValueError(f"unknown target keys {sorted(unknown)}; known: ['axes', 'bends']")
                target = LatticeReference(tuple(target["axes"]), tuple(target["bends"]))
            if not isinstance(target, LatticeReference):
                raise TypeError(f"target must be a LatticeReference or a dict, got {type(target).__name__}")
        else:
            n_cycles = _n_cycles("reset option n_cycles", n_cycles)
        return target, n_cycles

    def _new_targets(self, rngs: Sequence[np.random.Generator], params: Sequence[LatticeParams],
                     target: LatticeReference | None, n_cycles: Any) -> list[tuple[LatticeReference, list]]:
        """The episodes' targets: the fixed one, or drawn (each env's number of cycles first)."""
        if target is not None:
            return [(target, []) for _ in rngs]
        counts = [int(rng.integers(1, 4)) if n_cycles == "random" else int(n_cycles) for rng in rngs]
        return self._draw_targets(rngs, params, counts)

    # --- gym API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        randomized = self._begin_episode()
        target, n_cycles = self._reset_options(options)
        self.backend.reset()
        self._command_mm = 0.0
        self._t = 0.0
        self._heater_seconds = 0.0
        self._heaters = np.zeros(fl.N_HEATERS)
        self._trail = [self.backend.tip_frame()[:3, 3].copy()] if self.render_mode is not None else []
        self._set_target(*self._new_targets([self.np_random], [self.params], target, n_cycles)[0])
        info = self._errors()
        obs, info["obs_clipped"] = self._obs()
        info.update(randomized=randomized, n_target_cycles=len(self.target_cycles))
        return obs, info

    def step(self, action: Any):
        be = self.backend
        if self.action_mode in CYCLE_MODES:
            selection, pull_mm = self._decode_cycle(action)
            rows = be.batch if hasattr(be, "batch") else _BackendRows(be)
            on_steps, command_mm, power = self._run_cycle(rows, selection[None], np.array([pull_mm]))
            heaters, tendon_mm = power[0], float(command_mm[0])
            self._t += self.cycle_steps * self.dt
            self._heater_seconds += float(on_steps[0]) * self.dt
        else:
            heaters, tendon_mm = self._decode(action)
            command = np.empty(fl.N_HEATERS + 1)
            command[: fl.N_HEATERS] = heaters
            command[fl.N_HEATERS] = tendon_mm
            be.step(command)
            self._t += self.dt
            self._heater_seconds += float(heaters.sum()) * self.dt
        self._command_mm = tendon_mm
        self._heaters = heaters
        if self.render_mode is not None:
            self._trail.append(be.tip_frame()[:3, 3].copy())
        if self.compiled_task:
            return self._step_compiled(heaters, tendon_mm)
        info = self._errors()
        terms = self._reward_terms({"error_mm": np.array([info["error_mm"]]),
                                    "is_success": np.array([info["is_success"]])}, heaters[None])
        info.update({k: float(v[0]) for k, v in terms.items()})
        info.update(
            tendon_command_mm=self._command_mm, tendon_displacement_mm=be.tendon_displacement(),
            tension_N=be.tendon_tension(), tendon_saturated=be.tendon_saturated(),
            solver_failed=not be.converged(), n_melted=int(be.melted().sum()),
            compliant_axes=be.compliant_axes(), segment_bends_rad=be.segment_bends(), t_s=self._t,
            heater_seconds=self._heater_seconds,
        )
        obs, info["obs_clipped"] = self._obs()
        reward = float(self._reward_sum(terms)[0])
        return obs, reward, info["is_success"], False, info

    def _step_compiled(self, heaters: np.ndarray, tendon_mm: float):
        """The rest of :meth:`step` with the compiled task code, on the backend's batch of one
        (the same observation, reward and info as the numpy code: tests/test_lattice_numba.py)."""
        b = self.backend.batch
        obs, clipped, errors, terms, reward = self._score(b, np.array([tendon_mm]), *self._target_rows,
                                                          self._goal_row, heaters[None], self._score_out)
        e, t = errors[0].tolist(), terms[0].tolist()
        success = e[7] != 0.0
        info = {"tip_error_mm": e[0], "normal_error_deg": e[1], "vertex_rms_error_mm": e[2],
                "vertex_max_error_mm": e[3], "error_mm": e[4], "within_tolerance": e[5] != 0.0,
                "shape_frozen": e[6] != 0.0, "is_success": success,
                "reward_error": t[0], "reward_energy": t[1], "reward_time": t[2], "reward_success": t[3],
                "tendon_command_mm": tendon_mm, "tendon_displacement_mm": b.tendon_displacement()[0].item(),
                "tension_N": b.tendon_tension()[0].item(), "tendon_saturated": bool(b.tendon_saturated()[0]),
                "solver_failed": not b.converged()[0], "n_melted": int(np.count_nonzero(b.melted()[0])),
                "compliant_axes": b.compliant_axes()[0].copy(), "segment_bends_rad": b.segment_bends()[0].copy(),
                "t_s": self._t, "heater_seconds": self._heater_seconds, "obs_clipped": bool(clipped[0])}
        return obs[0], reward[0].item(), success, False, info

    # --- evaluation ---------------------------------------------------------------------
    def episode_metrics(self, infos: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        """success, the final errors (mm, deg), heater on-time (s) and the time to success (s,
        the episode length where it failed)."""
        if not infos:
            return {}
        last = infos[-1]
        success = bool(last["is_success"])
        return {
            "success": float(success),
            "final_error_mm": float(last["error_mm"]),
            "final_tip_error_mm": float(last["tip_error_mm"]),
            "final_normal_error_deg": float(last["normal_error_deg"]),
            "final_vertex_rms_mm": float(last["vertex_rms_error_mm"]),
            "heater_seconds": float(last["heater_seconds"]),
            "time_to_success_s": float(last["t_s"]),
        }

    # --- rendering ----------------------------------------------------------------------
    #: heater h = 2·segment + diagonal, labelled segment (1-3) and diagonal (a, b)
    _HEATER_LABELS = ("1a", "1b", "2a", "2b", "3a", "3b")

    def _make_scene(self, canvas: Any) -> None:
        """The figure's artists, made on the first frame; later frames update their data.

        The 3D view of the lattice fills the left, a panel of the six zone temperatures the
        right; the limits are fixed (the lattice stays within 1.2 lengths of its base)."""
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        from cj_envs.rendering import TextFields

        ax, fig = canvas.ax, canvas.figure
        ax.set_position([-0.02, 0.19, 0.7, 0.72])
        ax.set_xlim(-30, 50)
        ax.set_ylim(-10, 70)
        ax.set_zlim(-20, 60)
        ax.set_box_aspect((1, 1, 1), zoom=1.1)
        ax.view_init(elev=22, azim=-58)
        ax.set_xlabel("x (mm)", fontsize=8, labelpad=2)
        ax.set_ylabel("y (mm)", fontsize=8, labelpad=2)
        ax.set_zlabel("z (mm)", fontsize=8, labelpad=2)
        ax.tick_params(labelsize=7, pad=0)
        empty = np.zeros((0, 3))
        canvas.animate("target_lattice", ax.plot(*empty.T, color="tab:orange", lw=1.2, alpha=0.6)[0])
        canvas.animate("trail", ax.plot(*empty.T, color="tab:purple", lw=1, alpha=0.6)[0])
        canvas.animate("lattice", ax.plot(*empty.T, color="tab:blue", lw=2.5)[0])
        canvas.animate("vertices", ax.plot(*empty.T, "o", color="tab:blue", ms=3.5)[0])
        canvas.animate("frozen", ax.plot(*empty.T, color="saddlebrown", lw=3.5)[0])
        canvas.animate("molten", ax.plot(*empty.T, color="red", lw=5, solid_capstyle="round")[0])
        canvas.animate("tendon", ax.plot(*empty.T, color="dimgray", lw=1.2, ls="--")[0])
        canvas.animate("target_normal", ax.plot(*empty.T, color="darkorange", lw=2)[0])
        canvas.animate("target_tip", ax.plot(*empty.T, "o", color="darkorange", ms=6)[0])
        canvas.animate("tip_normal", ax.plot(*empty.T, color="navy", lw=2)[0])

        panel = canvas.add_axes("heaters", [0.775, 0.36, 0.2, 0.5])
        p = self.nominal_params
        panel.set_xlim(-0.6, fl.N_HEATERS - 0.4)
        panel.set_ylim(p.T_ambient - 10.0, p.T_full + 12.0)
        panel.set_xticks(range(fl.N_HEATERS), self._HEATER_LABELS, fontsize=7)
        panel.tick_params(axis="y", labelsize=7)
        panel.set_xlabel("heater (segment,\n diagonal)", fontsize=7)
        panel.set_ylabel("zone temperature (°C)", fontsize=7)
        bars = panel.bar(range(fl.N_HEATERS), np.zeros(fl.N_HEATERS), bottom=p.T_ambient - 10.0, width=0.7)
        for h, bar in enumerate(bars):
            canvas.animate(f"zone{h}", bar)
        canvas.animate("T_melt", panel.plot([], [], color="red", lw=1, ls="--")[0])
        canvas.animate("T_solidify", panel.plot([], [], color="tab:blue", lw=1, ls=":")[0])
        canvas.animate("zones_molten", panel.plot([], [], "v", color="red", ms=5)[0])

        TextFields(canvas, "title", "t {t:4.0f} s   tendon {d:5.2f} mm (command {c:5.2f} mm), {f:5.1f} N\n"
                   "tip error {tip:5.1f} mm   normal error {n:5.1f}°   {state:<15s}", fontsize=8.5)
        handles = [
            Line2D([], [], color="tab:blue", lw=2.5, marker="o", ms=3.5, label="lattice, vertices"),
            Line2D([], [], color="tab:orange", lw=1.2, alpha=0.7, label="target shape"),
            Line2D([], [], color="darkorange", lw=2, marker="o", ms=5, label="target tip, normal (10 mm)"),
            Line2D([], [], color="navy", lw=2, label="tip normal (10 mm)"),
            Line2D([], [], color="red", lw=5, label="molten axis (compliant)"),
            Line2D([], [], color="saddlebrown", lw=3.5, label="crease frozen bent"),
            Line2D([], [], color="dimgray", lw=1.2, ls="--", label="tendon"),
            Line2D([], [], color="tab:purple", lw=1, label="tip trail"),
            Patch(color="tab:red", label="heater on"),
            Patch(color="silver", label="heater off"),
            Line2D([], [], color="red", marker="v", ls="none", ms=5, label="zone molten"),
            Line2D([], [], color="red", lw=1, ls="--", label="T_melt"),
            Line2D([], [], color="tab:blue", lw=1, ls=":", label="T_solidify"),
        ]
        fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=7, frameon=False, columnspacing=1.2,
                   handlelength=1.8)

    def _render_frame(self) -> np.ndarray:
        from cj_envs.rendering import set_line_3d

        mujoco_render = getattr(self.backend, "render", None)
        if self.backend_name == "mujoco" and callable(mujoco_render):
            # MuJoCo's own 3D frame of the rest state, the target shape's vertices as markers
            return mujoco_render(640, 480, target=self._target_shape.vertices)
        canvas = self._get_canvas(projection="3d", size=(600, 480))
        if not canvas.has_scene:
            self._make_scene(canvas)
        art = canvas.artists
        be = self.backend
        v = be.vertex_positions()
        set_line_3d(art["target_lattice"], _polylines(self._target_shape.vertices, _BAR_INDEX))
        set_line_3d(art["lattice"], _polylines(v, _BAR_INDEX))
        set_line_3d(art["vertices"], v)
        ref, axes = be.reference(), be.compliant_axes()
        frozen = [crease_vertices(s, ref.axes[s]) for s in range(3) if ref.axes[s] and axes[s] == 0]
        molten = [crease_vertices(s, int(axes[s])) for s in range(3) if axes[s]]
        set_line_3d(art["frozen"], _polylines(v, np.array(frozen, dtype=np.int64).reshape(-1, 2)))
        set_line_3d(art["molten"], _polylines(v, np.array(molten, dtype=np.int64).reshape(-1, 2)))
        set_line_3d(art["tendon"], be.eyelet_positions())
        tip, tt = be.tip_frame(), self._target_shape.tip
        set_line_3d(art["tip_normal"], np.stack([tip[:3, 3], tip[:3, 3] + 10.0 * tip[:3, 2]]))
        set_line_3d(art["target_normal"], np.stack([tt[:3, 3], tt[:3, 3] + 10.0 * tt[:3, 2]]))
        set_line_3d(art["target_tip"], tt[:3, 3])
        set_line_3d(art["trail"], np.array(self._trail) if len(self._trail) > 1 else np.zeros((0, 3)))

        p, bottom = self.params, self.nominal_params.T_ambient - 10.0
        temps, melted = be.temperatures(), be.melted()
        for h in range(fl.N_HEATERS):
            bar = art[f"zone{h}"]
            bar.set_height(max(float(temps[h]) - bottom, 0.0))
            bar.set_color("tab:red" if self._heaters[h] > 0 else "silver")
        for name, T in (("T_melt", p.T_melt), ("T_solidify", p.T_solidify)):
            art[name].set_data([-0.6, fl.N_HEATERS - 0.4], [T, T])
        on = np.flatnonzero(melted)
        art["zones_molten"].set_data(on, temps[on] + 4.0)

        e = self._errors()
        n_molten = int(melted.sum())
        state = "success" if e["is_success"] else ("frozen" if n_molten == 0 else f"{n_molten} zone(s) molten")
        canvas.texts["title"].set(t=self._t, d=be.tendon_displacement(), c=self._command_mm, f=be.tendon_tension(),
                                  tip=e["tip_error_mm"], n=e["normal_error_deg"], state=state)
        return canvas.frame()


def _polylines(points: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """The segments ``points[i] - points[j]`` of index ``pairs`` (k, 2) as one polyline (3k, 3)
    broken by NaN rows (one line artist draws them all)."""
    out = np.full((len(pairs), 3, 3), np.nan)
    out[:, :2] = points[pairs]
    return out.reshape(-1, 3)


_BAR_INDEX = np.array(GRID_BARS, dtype=np.int64)


class LatticeShapeVectorEnv(CJVectorEnv):
    """``num_envs`` copies of :class:`LatticeShapeEnv` stepped in batched numpy.

    The physics is :class:`~cj_envs.backends.lattice.AnalyticLatticeBatch` (the single env's
    backend is its batch of one); decoding, observation, errors and rewards are the single
    env's batched methods, called on the template env. Each env draws its randomized params,
    its number of target cycles and its target from its own generator, in the single env's
    order; target sampling runs per resetting env. Only the analytic backend is batched (use
    ``vectorization_mode="sync"`` for another).

    What bounds its rate (numba engine, N = 4096, random actions, a busy 2-core machine): a step
    is ~10-16 ms (the compiled transition ~2 µs and the compiled task code ~0.5 µs per lattice,
    the rest the base's bookkeeping and copies), but the envs' 90-step episodes end together and
    their resets then cost ~1-1.3 s (~250-330 µs per env: drawing the targets, whose generator
    calls alone — ``choice``, ``integers``, ``uniform`` per cycle and per redraw, in the single
    env's order — are ~40 %), about as much again per step.
    """

    single_env_class = LatticeShapeEnv

    def _setup(self) -> None:
        t: LatticeShapeEnv = self.template
        if t.backend_name != "analytic":
            raise ValueError(f"the native vector env batches the analytic backend, not {t.backend_name!r}; "
                             "use gym.make_vec(..., vectorization_mode='sync')")
        n = self.num_envs
        self.batch = AnalyticLatticeBatch(t.nominal_params, n, dt=t.backend.dt, mode=t.backend.mode,
                                          engine=t.backend.engine, threads=t.backend.threads)
        flat = fl.lattice_shape((0, 0, 0), np.zeros(3), t.nominal_params)
        self._target_vertices = np.repeat(flat.vertices[None], n, axis=0)
        self._target_tip = np.repeat(flat.tip[None], n, axis=0)
        self._goal = np.repeat(t._goal_row, n, axis=0)
        self._command = np.zeros(n)
        self._time = np.zeros(n)
        self._heater_seconds = np.zeros(n)
        #: per env: the target reference shape and the cycles it was drawn from
        self.target_references: list[LatticeReference] = [LatticeReference()] * n
        self.target_cycles: list[list[dict[str, Any]]] = [[] for _ in range(n)]

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any]):
        t: LatticeShapeEnv = self.template
        target, n_cycles = t._reset_options(options)
        draws = [self.draw_params(int(i)) for i in idx]
        if self.randomizer.active:
            self.batch.set_env_params(idx, [p for p, _ in draws])
        self.batch.reset(idx)
        targets = t._new_targets([self.rngs[i] for i in idx], [p for p, _ in draws], target, n_cycles)
        refs = []
        for i, (ref, cycles) in zip(idx, targets, strict=True):
            self.target_references[i], self.target_cycles[i] = ref, cycles
            refs.append(ref)
        rb = fl.ReferenceBatch.of(refs)
        shape = fl._shape_core(rb.axes, rb.bends, fl._Consts.of(self.batch.params).take(idx), eyelets=False)
        self._target_vertices[idx] = shape.vertices
        self._target_tip[idx] = shape.tip
        self._goal[idx] = t._goal_scaled(shape)
        self._command[idx] = 0.0
        self._time[idx] = 0.0
        self._heater_seconds[idx] = 0.0
        infos = self._errors(idx)  # one dict of columns (the base merges them without a loop over envs)
        obs, infos["obs_clipped"] = self._observations(idx)
        infos["randomized"] = [draw for _, draw in draws]
        infos["n_target_cycles"] = np.array([len(self.target_cycles[i]) for i in idx], dtype=np.int64)
        return obs, infos

    def _check_actions(self, actions: Any) -> np.ndarray:
        """The base's checks; for ``multidiscrete`` first the single env's (integers: the base
        would cast 160.5 to 160 unasked)."""
        t: LatticeShapeEnv = self.template
        if t.action_mode in ("multidiscrete", "cycle"):
            try:
                raw = np.asarray(actions)
            except (TypeError, ValueError):
                raw = None  # the base says what is wrong
            if raw is not None and raw.dtype.kind == "f":
                actions = t._integer_actions(raw)
        return super()._check_actions(actions)

    def _step_envs(self, actions: np.ndarray, active: np.ndarray):
        t: LatticeShapeEnv = self.template
        b = self.batch
        if t.action_mode in CYCLE_MODES:
            selection, pull = t._decode_cycle_batch(actions)
            on_steps, tendon, heaters = t._run_cycle(b, selection, pull)
            self._time = self._time + t.cycle_steps * b.dt
            self._heater_seconds = self._heater_seconds + on_steps * b.dt
        else:
            heaters, tendon = t._decode_batch(actions)
            b.step(heaters, tendon)
            self._time = self._time + b.dt
            self._heater_seconds = self._heater_seconds + (heaters @ _ONES_HEATERS.astype(float)) * b.dt
        self._command = tendon
        if t.compiled_task:
            obs, clipped, errors, terms, reward = t._score(b, tendon, self._target_vertices, self._target_tip,
                                                           self._goal, heaters)
            info = {name: errors[:, j] for j, name in enumerate(_ERROR_NAMES)}
            for name in ("within_tolerance", "shape_frozen", "is_success"):
                info[name] = info[name] != 0.0
            info.update({name: terms[:, j] for j, name in enumerate(_TERM_NAMES)})
            self._info_tail(info, tendon)
            info["obs_clipped"] = clipped
            return obs, reward, info["is_success"], info
        info = self._errors(slice(None))
        terms = t._reward_terms(info, heaters)
        info.update(terms)
        self._info_tail(info, tendon)
        obs, info["obs_clipped"] = self._observations(slice(None))
        return obs, t._reward_sum(terms), info["is_success"], info

    def _info_tail(self, info: dict[str, np.ndarray], tendon: np.ndarray) -> None:
        b = self.batch
        info.update(
            tendon_command_mm=tendon, tendon_displacement_mm=b.tendon_displacement(),
            tension_N=b.tendon_tension(), tendon_saturated=b.tendon_saturated(),
            solver_failed=~b.converged(), n_melted=b.melted() @ _ONES_HEATERS,
            compliant_axes=b.compliant_axes(), segment_bends_rad=b.segment_bends(), t_s=self._time,
            heater_seconds=self._heater_seconds,
        )

    def _errors(self, idx) -> dict[str, np.ndarray]:
        b = self.batch
        return self.template._errors_batch(b.vertex_positions()[idx], b.tip_frame()[idx], self._target_vertices[idx],
                                           self._target_tip[idx], b.melted()[idx])

    def _observations(self, idx) -> tuple[np.ndarray, np.ndarray]:
        b = self.batch
        return self.template._observe(
            b.temperatures()[idx], b.melted()[idx], b.compliant_axes()[idx], self._command[idx],
            b.tendon_displacement()[idx], b.tendon_tension()[idx], b.segment_bends()[idx], b.vertex_positions()[idx],
            b.tip_frame()[idx], self._goal[idx],
        )
