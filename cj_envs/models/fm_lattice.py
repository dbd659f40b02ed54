"""Field's-metal lattice in silicone with selectable compliance axes (MODELS.md §L).

Paper: Allen, Swensen — *Directional Stiffness Control Through Geometric Patterning and
Localized Heating of Field's Metal Lattice Embedded in Silicone*, Actuators 7(4) 80, 2018
(``shared/papers/004_a5e5cff83e5fcfb1.txt``).

A flat lattice of Field's metal in a silicone sheet, three segments along y, two heaters per
segment. Heating one heater melts one diagonal of the segment (axis ω_i,1 or ω_i,2); heating both
makes the transverse axis ω_i,3 compliant — nine axes in all. A tendon anchored at the tip bends
the melted axes; when the metal solidifies the bent shape is kept and becomes the new reference
configuration g_S(0) (the paper's "successive melting", §3.2).

Kinematics (§2.2–2.3): product of exponentials,
``g_ST(q) = e^{ξ̂_1 q_1} e^{ξ̂_2 q_2} e^{ξ̂_3 q_3} g_ST(0)`` with the revolute twist
``ξ_i = (−ω_i × q_i, ω_i)`` of the selected axis ω_i through the segment centre q_i. The
intermediate frames g_SU, g_SV, g_SW (at the segment centres) and every lattice vertex use only
the exponentials of the joints before them: a vertex moves with joint i when it lies strictly on
the distal (+y) side of the line of the selected axis of segment i; on the line it is not moved
(it is fixed by that rotation anyway). For the default grid these sets are nested (a vertex
distal to joint j is distal to every joint i < j), which is what makes the chain serial.

Geometry and everything below are not given by the paper; MODELS.md §L defaults (assumptions):

* vertices on a 3 × 7 grid, x = 0, a, 2a and y = 0, a, …, 6a with pitch a = 10 mm; vertex
  index ``v = 3·row + col`` (row along y, col along x); segment i (0-based here, 1-based in the
  paper) spans y ∈ [2a·i, 2a·(i+1)], centre (a, 2a·i + a, 0);
* ω_i,1 = (1, 1, 0)/√2, ω_i,2 = (−1, 1, 0)/√2, ω_i,3 = (1, 0, 0) — the two diagonals of the
  square segment and its transverse midline;
* a melted axis is a torsional spring of stiffness ``joint_stiffness`` = 5 N·mm/rad (silicone),
  a solid axis is locked;
* the tendon is anchored at the tip centre 3 mm above the sheet (+z) and routed through eyelets
  3 mm above the centre vertex of each row (rows 0–5); an eyelet is rigid with the piece that
  carries its row's centre vertex; eyelets are frictionless and the tendon inextensible.
  Pulling shortens the path, which bends a transverse axis to positive angles (tip up, +z),
  ω_i,1 to positive and ω_i,2 to negative angles (the sign follows the axis direction);
* the heater zones follow a first-order thermal model (:func:`heater_step`) with
  τ_heat = 8 s, τ_cool = 20 s, ambient 25 °C; melting at 62 °C, solidified below 55 °C (the
  7 K hysteresis band keeps the previous phase); latent heat and conduction between zones are
  neglected. The full-power steady temperature is chosen so that a zone at 25 °C melts after
  exactly τ_heat at full power: T_full = 25 + 37/(1 − e^{−1}) ≈ 83.5 °C;
* successive melting (§3.2): a joint that solidifies keeps its angle in the new g_S(0)
  (:class:`LatticeReference` records, per segment, the committed axis and its total bend). All
  axes of a segment cross at its centre, so once a segment is solid with a nonzero bend about
  one axis, melting a *different* axis of it is kinematically locked (the two halves of the new
  crease are no longer collinear): that segment stays rigid until it is re-melted about its
  committed axis. :func:`vertices` raises for such a selection; :func:`effective_axes` and
  :func:`step` treat the segment as solid;
* the silicone was cast flat, so its spring rest is the flat sheet: when a bent segment is
  re-melted about its committed axis it springs back towards flat unless the tendon holds it
  (``silicone_memory`` = 1; 0 would make the solidified shape the new rest);
* the tendon actuator has a stall force ``tendon_force_max`` = 20 N: a displacement that would
  need more tension is not reached (the result says ``saturated``);
* ``tendon_routing`` = ``"eyelets"`` (default, the MODELS.md routing above: straight spans
  between eyelets standing off the sheet) or ``"channel"`` (the tendon lies in a channel at
  the same height and follows each rounded crease: a constant moment arm, the routing under
  which the paper's constant-displacement statement holds; see the next section).

## What the model reproduces from the paper

| Quantity                                   | Paper                   | Model                              |
|--------------------------------------------|-------------------------|------------------------------------|
| compliant axes from six heaters            | nine (§2.2, §4)         | nine (all 64 selections reachable) |
| lattice vertices given by the PoE          | 21 (§2.3)               | 21                                 |
| g_ST = Π e^{ξ̂_i q_i} g_ST(0); intermediate | §2.2–2.3                | exact (tests)                      |
| frames from the joints before them         |                         |                                    |
| successive melting changes only g_S(0)     | §3.2                    | exact: a bend from a solidified    |
|                                            |                         | reference = one bend from flat     |
| constant displacement, tip bend of the     | "not affected by the    | eyelets: 42.85° one at a time vs   |
| transverse axes, one at a time vs all at   | heating sequence"       | 38.54° at 2 mm, 98.30° vs 79.53°   |
| once                                       | (§3.2)                  | at 4 mm; channel: 38.20° both at   |
|                                            |                         | 2 mm, 76.39° both at 4 mm (= d/h)  |
| constant force, the same                   | "greater bending …      | not reproduced: equal in every     |
|                                            | one-at-a-time" (§3.2)   | order, 49.26° both at 0.5 N        |
|                                            |                         | (eyelets), 51.57° both (channel)   |

(The experiment: melt ω_1,3, ω_2,3, ω_3,3 together, pull, solidify; or melt and pull segment 1,
solidify, then segment 2, then 3, the tendon held at the same force or displacement
throughout. ``tests/test_fm_lattice_model.py`` runs it through :func:`step`.)

Which assumption decides it. The reference update is exact (the shape depends on the total
angles only, not on their history) and the silicone's memory acts only when a segment is
re-melted (memory 0 and 1 give the numbers above to 0.01°). What differs between the two
heating orders is the tendon: at constant displacement the segment melted first takes the
whole displacement, and the later ones find the tendon slack (it is already short enough) and
stay flat. So the total bend is sequence-free exactly when a crease's shortening is linear in
its angle, s(θ) = r θ. Eyelets standing h off the sheet have the arm r = h cos θ (s ≈ h sin θ):
one crease must bend further than three to shorten the tendon by the same 2 mm (42.85° vs
3 × 12.85°). In a channel the arm is constant, s = h θ, and every order gives d/h.

Why the constant-force statement cannot hold here. A frictionless tendon carries one tension
along its length, and each crease is crossed by one span (both routings), so the potential
``½ k Σ (θ_i − rest_i)² + f L(θ)`` is a sum of one term per joint: each melted joint's
equilibrium ``k θ_i = −f ℓ'(θ_i)`` does not depend on the others, and heating them one at a
time or together gives the same angles (16.42° each at 0.5 N with eyelets). More bending one
at a time needs a coupling in which bending the other joints shortens a joint's moment arm.
A tendon on the concave side couples the other way: a straight tendon from the base eyelet to
the tip (no intermediate eyelets) bends more when all joints are molten (tip bend 16.4° all at once
vs 14.5° one at a time at 0.1 N, computed with this module's kinematics), and the two statements
together would need a tendon length that depends on the total bend only, with an arm that
shrinks as the lattice bends — no routing over these creases gives that. Friction in the
routing (tension falling from the actuator towards the tip) would make a joint heated before
the joints proximal to it bend more, but leaves the base-to-tip order unchanged; it is not
modelled. The paper states the effect without numbers or a model (its experiment holds the
displacement), so the model keeps its frictionless statics and says so here.

Tendon statics, two modes (MODELS.md: "both offered"):

* tension given — :func:`solve_tension`: equilibrium ``k (q − q_rest) = Jᵀ f`` on the melted
  axes with the tendon Jacobian ``J = −∂L/∂q`` (shortening per joint angle), i.e. the minimum
  of ``½ k |q − q_rest|² + f·L(q)``, by damped Newton on the analytic Hessian;
* displacement given (the paper's case) — :func:`solve_displacement`: the minimum of the
  spring energy subject to ``L(q) ≤ L_flat − d`` (the tendon can only pull); the multiplier is
  the tendon tension, found by a safeguarded Newton/bisection on f around the tension solver.

Both warm-start from ``q0``, report ``converged`` and residuals, and never return NaN.

The tendon crosses each crease with exactly one span (a segment's centre-row eyelet lies on
all three of its axis lines), so ``L(q) = 3a + Σ_i ℓ(θ_i)`` with a closed-form span length per
crease in the crease's total angle (:func:`_crease`; the tests check it against the eyelets of
the PoE). In tension mode each melted joint is then its own 1-D problem, and the KKT system
of displacement mode has a diagonal Hessian (a Schur complement in f).

Batched first: every function takes a leading batch axis (``axes`` (..., 3), per-element
references as a :class:`ReferenceBatch`, params stacked by ``models._params.stack_params``);
a shape from a reference is the flat sheet's product of exponentials of the committed bends
plus the angles (the same product, since ξ' = Ad ξ), so no per-reference geometry is needed.
The solvers run per element with convergence masks and warm starts (a failing element does
not disturb the others), and the single-lattice calls are the batch of one. The full
quasi-static transition (heaters → phase → axes → successive-melting update → tendon statics)
is the pure function :func:`step_batch` on a frozen :class:`LatticeBatchState`; :func:`step`
on a :class:`LatticeState` is its batch of one.

:func:`distal_mask` and :func:`reference_geometry` are memoized with ``functools.lru_cache``:
pure functions of frozen, hashable values, returned read only.

What a step costs, and what it skips: a lattice whose statics inputs did not change (no bend
committed, the same compliant axes, the same command, a converged last solve) keeps its
solution (:func:`_step_core`); a displacement beyond the tendon's geometric reach (every
melted crease at its shortest eyelet span, a closed form) goes straight to the stall
equilibrium; the solvers compact their working arrays only when a row leaves, and sums and
maxima over the three joints are taken by columns (numpy's reductions over a short last axis
cost ~30x on large batches).

*Engines.* The numpy code here is the reference implementation. ``step_batch(engine="numba")``
(and the lattice backends' ``engine``, "auto" by default) runs the statics — and, in the
backends, the whole transition with the shapes — as compiled scalar loops over rows
(``_fm_lattice_kernels``, the ``fast`` extra), which mirror the functions below formula by
formula and agree with them to 1e-9 (``tests/test_lattice_numba.py``). What that buys
(``scripts/bench_fm_lattice.py --numba``, a busy 2-core machine): one lattice's
``AnalyticLatticeBatch.step`` ~10 µs instead of ~400 µs (numpy's ~1 µs per call on arrays of 3
numbers, a few hundred calls a step); at N = 4096 ~2 µs per lattice instead of ~10 µs (numpy's
masks and gathers per branch and Newton iteration against one pass per row).

Units: mm, N, N·mm, rad, s; temperatures in °C.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from cj_envs.models._engines import ENGINES, load_kernels, resolve_engine
from cj_envs.models._params import param, validate_params

__all__ = [
    "LatticeParams",
    "LatticeReference",
    "ReferenceBatch",
    "ReferenceGeometry",
    "TendonStatics",
    "LatticeState",
    "LatticeBatchState",
    "N_SEGMENTS",
    "N_VERTICES",
    "N_HEATERS",
    "N_EYELETS",
    "AXIS_SOLID",
    "TENDON_ROUTINGS",
    "axis_directions",
    "grid_vertices",
    "segment_centres",
    "eyelet_material_points",
    "flat_twists",
    "distal_mask",
    "twist_exp",
    "adjoint",
    "reference_geometry",
    "solidify",
    "vertices",
    "segment_frames",
    "tip_pose",
    "eyelet_positions",
    "LatticeShape",
    "lattice_shape",
    "tendon_length",
    "tendon_length_flat",
    "tendon_jacobian",
    "tendon_hessian",
    "rest_angles",
    "spring_energy",
    "solve_tension",
    "solve_displacement",
    "heater_step",
    "heater_axes",
    "effective_axes",
    "initial_state",
    "initial_batch_state",
    "step",
    "step_batch",
    "ENGINES",
    "resolve_engine",
    "kernel_constants",
]

N_SEGMENTS = 3
N_AXES = 3  # selectable axes per segment (ω_i,1, ω_i,2, ω_i,3)
N_ROWS = 7
N_COLS = 3
N_VERTICES = N_ROWS * N_COLS  # 21
N_HEATERS = 2 * N_SEGMENTS  # 6; heater h = 2·i + (a − 1) melts diagonal a ∈ {1, 2} of segment i
N_EYELETS = N_ROWS  # eyelets of rows 0..5 plus the anchor at the tip (row 6)
AXIS_SOLID = 0
TENDON_ROUTINGS = ("eyelets", "channel")
_BEND_TOL = 1e-9  # rad; a committed bend below this is "flat" (the segment is free again)
_LINE_TOL = 1e-9  # relative to the pitch: a vertex this close to an axis line lies on it


@dataclass(frozen=True)
class LatticeParams:
    """Parameters of the lattice. The paper gives no dimensions or thermal data: all defaults
    are MODELS.md §L assumptions (see the module docstring)."""

    # --- geometry ---
    grid_pitch: float = param(10.0, "mm", "vertex spacing of the 3 × 7 grid (segment = 2 × 2 cells)",
                              positive=True)
    tendon_height: float = param(3.0, "mm", "height of the eyelets and the tip anchor above the sheet",
                                 positive=True)
    # --- mechanics ---
    joint_stiffness: float = param(5.0, "N·mm/rad", "torsional stiffness of a melted axis (silicone)",
                                   positive=True)
    silicone_memory: float = param(
        1.0, "-", "fraction of a committed bend the silicone pulls back when re-melted (1: cast flat)",
        low=0.0, high=1.0,
    )
    tendon_force_max: float = param(20.0, "N", "stall force of the tendon actuator (displacement mode)",
                                    positive=True)
    tendon_routing: str = param(
        "eyelets", "-",
        "'eyelets': straight spans between eyelets standing tendon_height off the sheet (moment arm "
        "h·ω_x·cos θ per crease); 'channel': the tendon lies in a channel at tendon_height over each "
        "rounded crease (constant moment arm h·ω_x) — see 'What the model reproduces from the paper'",
    )
    # --- thermal (first-order zones, °C and s) ---
    T_ambient: float = param(25.0, "°C", "ambient temperature (zones start and cool towards it)")
    T_melt: float = param(62.0, "°C", "melting point of Field's metal")
    T_solidify: float = param(55.0, "°C", "a melted zone solidifies below this (hysteresis band)")
    T_full: float = param(
        25.0 + 37.0 / (1.0 - math.exp(-1.0)), "°C",
        "steady zone temperature at full heater power (melts from 25 °C after exactly tau_heat)",
    )
    tau_heat: float = param(8.0, "s", "thermal time constant while heating", positive=True)
    tau_cool: float = param(20.0, "s", "thermal time constant while cooling", positive=True)

    RANDOMIZATION_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "modulus": ("joint_stiffness",),
        "thermal": ("tau_heat", "tau_cool"),
    }

    def __post_init__(self) -> None:
        validate_params(self)
        if self.tendon_routing not in TENDON_ROUTINGS:
            raise ValueError(f"LatticeParams.tendon_routing = {self.tendon_routing!r} must be one of {TENDON_ROUTINGS}")
        if not (self.T_ambient < self.T_solidify < self.T_melt < self.T_full):
            raise ValueError(
                "LatticeParams temperatures must satisfy T_ambient < T_solidify < T_melt < T_full; got "
                f"{self.T_ambient}, {self.T_solidify}, {self.T_melt}, {self.T_full} (°C)"
            )


# ----------------------------------------------------------------------------------------------
# geometry of the flat lattice


def axis_directions() -> np.ndarray:
    """(3, 3) unit vectors ω_·,1, ω_·,2, ω_·,3 (the same in every segment of the flat sheet)."""
    s = 1.0 / math.sqrt(2.0)
    return np.array([[s, s, 0.0], [-s, s, 0.0], [1.0, 0.0, 0.0]])


def grid_vertices(params: LatticeParams) -> np.ndarray:
    """(21, 3) vertices of the flat lattice in mm, index ``3·row + col``."""
    a = params.grid_pitch
    row, col = np.divmod(np.arange(N_VERTICES), N_COLS)
    return np.stack([col * a, row * a, np.zeros(N_VERTICES)], axis=-1).astype(float)


def segment_centres(params: LatticeParams) -> np.ndarray:
    """(3, 3) points q_i on the axes: the centres (a, 2a·i + a, 0) of the segments, mm."""
    a = params.grid_pitch
    i = np.arange(N_SEGMENTS)
    return np.stack([np.full(N_SEGMENTS, a), 2 * a * i + a, np.zeros(N_SEGMENTS)], axis=-1)


def eyelet_material_points(params: LatticeParams) -> np.ndarray:
    """(7, 3) eyelets of rows 0–5 and the tip anchor (row 6) in the flat sheet, mm."""
    a = params.grid_pitch
    rows = np.arange(N_EYELETS)
    return np.stack([np.full(N_EYELETS, a), rows * a, np.full(N_EYELETS, params.tendon_height)], axis=-1)


def flat_twists(params: LatticeParams) -> np.ndarray:
    """(3 segments, 3 axes, 6) revolute twists ξ = (v, ω) = (−ω × q, ω) of the flat sheet."""
    w = np.broadcast_to(axis_directions(), (N_SEGMENTS, N_AXES, 3))
    q = np.broadcast_to(segment_centres(params)[:, None, :], (N_SEGMENTS, N_AXES, 3))
    return np.concatenate([-np.cross(w, q), w], axis=-1)


def _distal(points: np.ndarray, params: LatticeParams) -> np.ndarray:
    """(3, 3, n) True where a flat-sheet point lies strictly on the +y side of an axis line."""
    w = axis_directions()
    # in-plane normal of each axis line, oriented towards the tip (+y)
    n = np.stack([-w[:, 1], w[:, 0], np.zeros(N_AXES)], axis=-1)
    n = n * np.sign(n[:, 1:2])
    rel = points[None, :, :2] - segment_centres(params)[:, None, :2]  # (3 segments, n, 2)
    s = np.einsum("ind,ad->ian", rel, n[:, :2])
    return s > _LINE_TOL * params.grid_pitch


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


@functools.lru_cache(maxsize=64)
def distal_mask(params: LatticeParams) -> np.ndarray:
    """(3 segments, 3 axes, 21) True where a vertex moves with that axis of that segment.

    Read only (memoized: a pure function of the params, as :func:`reference_geometry`)."""
    m = _distal(grid_vertices(params), params)
    _readonly(m)
    return m


def _eyelet_mask(params: LatticeParams) -> np.ndarray:
    # an eyelet is rigid with the piece carrying its row's centre vertex (col 1)
    return distal_mask(params)[:, :, np.arange(N_EYELETS) * N_COLS + 1]


# ----------------------------------------------------------------------------------------------
# rigid-body algebra


def twist_exp(xi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Exponential ``e^{ξ̂ θ}`` (..., 4, 4) of unit-rotation twists ξ = (v, ω) (..., 6).

    Murray–Li–Sastry eq. (2.36): ``[[e^{ω̂θ}, (I − e^{ω̂θ})(ω × v) + ω ωᵀ v θ], [0, 1]]`` with
    Rodrigues' formula for e^{ω̂θ}; |ω| must be 1 (every twist of the lattice is revolute).
    ``theta`` in rad broadcasts against ``xi[..., 0]``.
    """
    xi = np.asarray(xi, dtype=float)
    theta = np.asarray(theta, dtype=float)
    v, w = xi[..., :3], xi[..., 3:]
    shape = np.broadcast_shapes(v.shape[:-1], theta.shape)
    v = np.broadcast_to(v, (*shape, 3))
    w = np.broadcast_to(w, (*shape, 3))
    th = np.broadcast_to(theta, shape)[..., None, None]
    wx = np.zeros((*shape, 3, 3))
    wx[..., 0, 1], wx[..., 0, 2], wx[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    wx[..., 1, 0], wx[..., 2, 0], wx[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    eye = np.eye(3)
    R = eye + np.sin(th) * wx + (1.0 - np.cos(th)) * (wx @ wx)
    wv = np.cross(w, v)
    p = np.einsum("...ij,...j->...i", eye - R, wv) + w * np.sum(w * v, axis=-1, keepdims=True) * th[..., 0]
    g = np.zeros((*shape, 4, 4))
    g[..., :3, :3] = R
    g[..., :3, 3] = p
    g[..., 3, 3] = 1.0
    return g


def adjoint(g: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """``Ad_g ξ`` (..., 6) for g (..., 4, 4) and ξ = (v, ω) (..., 6): (R v + p × R ω, R ω)."""
    R, p = g[..., :3, :3], g[..., :3, 3]
    Rw = np.einsum("...ij,...j->...i", R, xi[..., 3:])
    Rv = np.einsum("...ij,...j->...i", R, xi[..., :3])
    return np.concatenate([Rv + np.cross(p, Rw), Rw], axis=-1)


# ----------------------------------------------------------------------------------------------
# reference configuration (successive melting)


@dataclass(frozen=True)
class LatticeReference:
    """The reference configuration g_S(0) left by earlier melt/solidify cycles (§3.2).

    ``axes[i]`` is the axis (1, 2, 3) about which segment i was solidified bent, 0 for a flat
    segment; ``bends[i]`` its total committed angle about that axis (rad, relative to the flat
    sheet). The default is the flat lattice. Geometry (vertices, frames, transformed twists):
    :func:`reference_geometry`; a batch of references as arrays: :class:`ReferenceBatch`.
    """

    axes: tuple[int, int, int] = (0, 0, 0)
    bends: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if len(self.axes) != N_SEGMENTS or len(self.bends) != N_SEGMENTS:
            raise ValueError(f"LatticeReference needs 3 axes and 3 bends; got {self.axes}, {self.bends}")
        axes = tuple(_check_axis_value(a, f"LatticeReference.axes[{i}]") for i, a in enumerate(self.axes))
        bends = []
        for i, (a, b) in enumerate(zip(axes, self.bends, strict=True)):
            b = float(b)
            if not math.isfinite(b):
                raise ValueError(f"LatticeReference.bends[{i}] = {b} is not finite (rad)")
            if a == AXIS_SOLID and b != 0.0:
                raise ValueError(f"LatticeReference.bends[{i}] = {b} rad needs an axis (axes[{i}] is 0)")
            bends.append(b)
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "bends", tuple(bends))

    @property
    def is_flat(self) -> bool:
        return all(a == AXIS_SOLID for a in self.axes)


@dataclass(frozen=True)
class ReferenceBatch:
    """A batch of references as arrays (one :class:`LatticeReference` per element): ``axes``
    (..., 3) int (0 for a flat segment) and ``bends`` (..., 3) rad. Every function that takes a
    ``reference`` takes one of these too (successive melting changes each env's reference at its
    own time, so a vector env carries one per env)."""

    axes: np.ndarray
    bends: np.ndarray

    def __post_init__(self) -> None:
        ax = _check_axes(self.axes, "ReferenceBatch.axes")
        b = np.asarray(self.bends, dtype=float)
        if b.shape != ax.shape:
            raise ValueError(f"ReferenceBatch.bends must have the shape of its axes {ax.shape}; got {b.shape}")
        if not np.all(np.isfinite(b)):
            raise ValueError("ReferenceBatch.bends must be finite (rad)")
        if np.any((ax == AXIS_SOLID) & (b != 0.0)):
            raise ValueError("ReferenceBatch.bends must be 0 where its axes are 0 (a flat segment)")
        object.__setattr__(self, "axes", ax)
        object.__setattr__(self, "bends", b)

    @classmethod
    def of(cls, references) -> ReferenceBatch:
        """The batch of a sequence of :class:`LatticeReference` (None: flat)."""
        refs = [r or LatticeReference() for r in references]
        return cls(np.array([r.axes for r in refs], dtype=np.int64).reshape(-1, N_SEGMENTS),
                   np.array([r.bends for r in refs], dtype=float).reshape(-1, N_SEGMENTS))

    def __getitem__(self, i) -> LatticeReference:
        return LatticeReference(tuple(int(a) for a in self.axes[i]), tuple(float(b) for b in self.bends[i]))

    def __len__(self) -> int:
        return len(self.axes)


def _check_axis_value(a, name: str) -> int:
    if isinstance(a, bool) or int(a) != a or not 0 <= int(a) <= N_AXES:
        raise ValueError(f"{name} = {a!r} must be 0 (solid), 1 (ω_i,1), 2 (ω_i,2) or 3 (ω_i,3)")
    return int(a)


@dataclass(frozen=True)
class ReferenceGeometry:
    """What a :class:`LatticeReference` is in space (all in the stationary frame S, mm).

    ``vertices`` (21, 3) and ``eyelets`` (7, 3) in g_S(0); ``frames`` (4, 4, 4): g_SU(0),
    g_SV(0), g_SW(0) at the segment centres and g_ST(0) at the tip centre; ``twists``
    (3, 3, 6): ξ'_i,a = Ad_{g_i} ξ_i,a, every axis of segment i carried by the committed bends
    of the segments before it (its own bend leaves its own axes in place).
    """

    vertices: np.ndarray
    eyelets: np.ndarray
    frames: np.ndarray
    twists: np.ndarray


def _check_axes(axes, name: str = "axes") -> np.ndarray:
    arr = np.asarray(axes)
    if arr.shape[-1:] != (N_SEGMENTS,):
        raise ValueError(f"{name} must have a last axis of length 3 (one selection per segment); "
                         f"got shape {arr.shape}")
    if arr.dtype == bool or not np.all(np.isfinite(arr.astype(float))) or np.any(arr != np.round(arr)):
        raise ValueError(f"{name} must hold integers 0 (solid), 1, 2 or 3; got {axes!r}")
    arr = arr.astype(np.int64)
    if np.any((arr < 0) | (arr > N_AXES)):
        raise ValueError(f"{name} must hold 0 (solid), 1 (ω_i,1), 2 (ω_i,2) or 3 (ω_i,3); got {axes!r}")
    return arr


def _check_angles(angles, name: str = "angles") -> np.ndarray:
    arr = np.asarray(angles, dtype=float)
    if arr.shape[-1:] != (N_SEGMENTS,):
        raise ValueError(f"{name} must have a last axis of length 3 (rad, one per segment); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (rad); got {angles!r}")
    return arr


def _ref_arrays(reference, lead: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(axes, bends) of a reference (None, a LatticeReference or a ReferenceBatch), (*lead, 3)."""
    if reference is None:
        return np.zeros((*lead, N_SEGMENTS), dtype=np.int64), np.zeros((*lead, N_SEGMENTS))
    if isinstance(reference, LatticeReference):
        ax, b = np.array(reference.axes, dtype=np.int64), np.array(reference.bends)
    elif isinstance(reference, ReferenceBatch):
        ax, b = reference.axes, reference.bends
    else:
        raise TypeError("reference must be None, a LatticeReference or a ReferenceBatch; "
                        f"got {type(reference).__name__}")
    try:
        return np.broadcast_to(ax, (*lead, N_SEGMENTS)), np.broadcast_to(b, (*lead, N_SEGMENTS))
    except ValueError:
        raise ValueError(f"reference batch of shape {ax.shape} does not match the axes' batch {lead}") from None


def _check_locks(ax: np.ndarray, ref_axes: np.ndarray, ref_bends: np.ndarray) -> None:
    bad = (ref_axes != AXIS_SOLID) & (ax != AXIS_SOLID) & (ax != ref_axes)
    if np.any(bad):
        where = tuple(int(i[0]) for i in np.nonzero(bad))
        i = where[-1]
        raise ValueError(
            f"segment {i} was solidified bent {float(ref_bends[where]):.4g} rad about axis {int(ref_axes[where])}; "
            f"bending it about axis {int(ax[where])} is kinematically locked"
        )


def _combine(ax: np.ndarray, th: np.ndarray, ref_axes: np.ndarray, ref_bends: np.ndarray):
    """The flat-sheet axes and total angles of ``(axes, angles)`` measured from a reference.

    A bend from a solidified reference about a segment's committed axis adds to its committed
    bend; a solid segment keeps its committed bend (locks checked by the caller): every shape
    is the flat product of exponentials of these.
    """
    on = ax > 0
    return np.where(on, ax, ref_axes), ref_bends + np.where(on, th, 0.0)


# ----------------------------------------------------------------------------------------------
# batched core: constant tables (unit pitch; lengths scale with grid_pitch)


def _skew(w: np.ndarray) -> np.ndarray:
    W = np.zeros((*w.shape[:-1], 3, 3))
    W[..., 0, 1], W[..., 0, 2], W[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    W[..., 1, 0], W[..., 2, 0], W[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return W


_OMEGA = np.vstack([np.zeros(3), axis_directions()])  # (4, 3): row 0, a solid segment, turns nothing
#: x component of each axis: the tendon span over a crease has the moment arm h·ω_x at the flat sheet
_OMEGA_X = _OMEGA[:, 0].copy()
_W = _skew(_OMEGA)
_W2 = _W @ _W
_SEG = np.arange(N_SEGMENTS)
_UNIT_CENTRES = np.stack([np.ones(N_SEGMENTS), 2.0 * _SEG + 1.0, np.zeros(N_SEGMENTS)], axis=-1)
_U1 = np.einsum("aij,sj->asi", _W, _UNIT_CENTRES)  # (4 axes, 3 segments, 3): ω × ĉ_s
_U2 = np.einsum("aij,sj->asi", _W2, _UNIT_CENTRES)  # ω × (ω × ĉ_s)
_UNIT_FRAMES = np.vstack([_UNIT_CENTRES, [[1.0, N_ROWS - 1.0, 0.0]]])  # origins of g_SU, g_SV, g_SW, g_ST
_EYE3 = np.eye(3)
_RIGID_SPANS = N_EYELETS - 1 - N_SEGMENTS  # tendon spans inside one rigid piece (length = pitch)


def _level_table() -> np.ndarray:
    """(64, 21): vertex v of axis selection ``16 a_1 + 4 a_2 + a_3`` moves with the first
    ``level`` joints (the distal sets are nested along the chain; checked here)."""
    m = distal_mask(LatticeParams())  # scale free: the line tolerance is relative to the pitch
    table = np.zeros((4**N_SEGMENTS, N_VERTICES), dtype=np.int64)
    for code, sel in enumerate(itertools.product(range(N_AXES + 1), repeat=N_SEGMENTS)):
        for i, a in enumerate(sel):
            if a:
                table[code] = np.where(m[i, a - 1], i + 1, table[code])
        for i, a in enumerate(sel):
            if a and np.any(m[i, a - 1] != (table[code] > i)):
                raise AssertionError(f"distal sets of selection {sel} are not nested along the chain")
    table.setflags(write=False)
    return table


_LEVELS = _level_table()
_EYELET_LEVELS = np.ascontiguousarray(_LEVELS[:, np.arange(N_EYELETS) * N_COLS + 1])  # row centres


def _col(x):
    """A params field against per-env arrays (B, k): a scalar as is, a stacked field (B,) as (B, 1)."""
    return x[:, None] if isinstance(x, np.ndarray) and x.ndim == 1 else x


def _rows(x, idx):
    """Rows ``idx`` of a per-env array or column; a scalar as is."""
    return x[idx] if isinstance(x, np.ndarray) and x.ndim else x


def _flat(x):
    """A column (B, 1) as a row (B,); a scalar as is."""
    return x[:, 0] if isinstance(x, np.ndarray) and x.ndim == 2 else x


class _Consts:
    """The params fields the core uses, as scalars or (B, 1) columns (stacked params), and the
    tendon routing (one per batch: ``channel`` True for ``tendon_routing="channel"``)."""

    __slots__ = ("a", "h", "k", "fmax", "memory", "channel")

    def __init__(self, a, h, k, fmax, memory, channel: bool = False) -> None:
        self.a, self.h, self.k, self.fmax, self.memory = a, h, k, fmax, memory
        self.channel = channel

    @classmethod
    def of(cls, params: LatticeParams) -> _Consts:
        routing = params.tendon_routing
        if not isinstance(routing, str):  # stacked params whose elements differ
            raise ValueError(f"a batch of lattices needs one tendon_routing; got {sorted(set(np.ravel(routing)))}")
        return cls(_col(params.grid_pitch), _col(params.tendon_height), _col(params.joint_stiffness),
                   _col(params.tendon_force_max), _col(params.silicone_memory), routing == "channel")

    def take(self, idx) -> _Consts:
        return _Consts(_rows(self.a, idx), _rows(self.h, idx), _rows(self.k, idx), _rows(self.fmax, idx),
                       _rows(self.memory, idx), self.channel)


# ----------------------------------------------------------------------------------------------
# batched core: kinematics


def _poses(A: np.ndarray, th: np.ndarray, a) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (B, 4, 3, 3) and translations (B, 4, 3) of I, E_1, E_1E_2, E_1E_2E_3 for
    flat-sheet axes ``A`` (B, 3) at total angles ``th`` (B, 3) (Rodrigues, rotation about the
    axis through the segment centre: p = (I − R) q_i)."""
    B = A.shape[0]
    s = np.sin(th)
    c1 = 1.0 - np.cos(th)
    R = _EYE3 + s[:, :, None, None] * _W[A] + c1[:, :, None, None] * _W2[A]
    p = (s[:, :, None] * _U1[A, _SEG] + c1[:, :, None] * _U2[A, _SEG]) * -(a[..., None] if np.ndim(a) else a)
    Rl = np.empty((B, N_SEGMENTS + 1, 3, 3))
    pl = np.empty((B, N_SEGMENTS + 1, 3))
    Rl[:, 0] = _EYE3
    pl[:, 0] = 0.0
    Rl[:, 1] = R[:, 0]
    pl[:, 1] = p[:, 0]
    for i in (1, 2):
        np.matmul(Rl[:, i], R[:, i], out=Rl[:, i + 1])
        pl[:, i + 1] = np.einsum("bij,bj->bi", Rl[:, i], p[:, i]) + pl[:, i]
    return Rl, pl


def _place(Rl: np.ndarray, pl: np.ndarray, levels: np.ndarray, pts: np.ndarray, *, in_plane: bool = False
           ) -> np.ndarray:
    """Points ``pts`` ((n, 3) or (B, n, 3)) moved by the prefix of their level (B, n);
    ``in_plane``: the points lie in the sheet (z = 0), so the third rotation column is not needed."""
    B = Rl.shape[0]
    # one gather of (R columns, p) rows by level (np.take on a flat table is the cheap gather)
    cols = (Rl[..., 0], Rl[..., 1], pl) if in_plane else (Rl[..., 0], Rl[..., 1], Rl[..., 2], pl)
    w = 3 * len(cols)
    Q = np.concatenate(cols, axis=-1).reshape(B * (N_SEGMENTS + 1), w)
    g = np.take(Q, (np.arange(B)[:, None] * (N_SEGMENTS + 1) + levels).reshape(-1), axis=0)
    g = g.reshape(*levels.shape, w)
    out = g[..., 0:3] * pts[..., 0:1]
    out += g[..., 3:6] * pts[..., 1:2]
    if in_plane:
        out += g[..., 6:9]
    else:
        out += g[..., 6:9] * pts[..., 2:3]
        out += g[..., 9:12]
    return out


def _shape_core(A: np.ndarray, th: np.ndarray, c: _Consts, *, eyelets: bool = True) -> LatticeShape:
    """Vertices (B, 21, 3), frames (B, 4, 4, 4) and eyelets (B, 7, 3) of flat-sheet axes and
    total angles (B, 3) (see :func:`_combine`)."""
    Rl, pl = _poses(A, th, c.a)
    code = A[:, 0] * 16 + A[:, 1] * 4 + A[:, 2]
    a = c.a[:, :, None] if np.ndim(c.a) else c.a
    verts = _place(Rl, pl, _LEVELS[code], _UNIT_GRID * a, in_plane=True)
    frames = np.zeros((A.shape[0], N_SEGMENTS + 1, 4, 4))
    frames[..., :3, :3] = Rl
    o = _UNIT_FRAMES * a  # the frame origins lie in the sheet (z = 0)
    frames[..., :3, 3] = Rl[..., 0] * o[..., 0:1] + Rl[..., 1] * o[..., 1:2] + pl
    frames[..., 3, 3] = 1.0
    eyes = None
    if eyelets:
        pts = np.zeros((A.shape[0], N_EYELETS, 3))
        pts[...] = _UNIT_EYELETS * a
        pts[..., 2] = c.h
        eyes = _place(Rl, pl, _EYELET_LEVELS[code], pts)
    return LatticeShape(verts, frames, eyes)


_UNIT_GRID = grid_vertices(LatticeParams(grid_pitch=1.0))
_UNIT_EYELETS = np.stack([np.ones(N_EYELETS), np.arange(N_EYELETS, dtype=float), np.zeros(N_EYELETS)], axis=-1)


# ----------------------------------------------------------------------------------------------
# batched core: tendon


def _crease(th: np.ndarray, omx: np.ndarray, a, h, order: int, channel: bool = False):
    """Length ℓ (mm) of the tendon span over each crease and its derivatives in the crease's
    total angle θ: ℓ'(θ) mm/rad and ℓ''(θ) mm/rad².

    Eyelets (default): the eyelet of a segment's centre row lies 3 mm (h) above the centre, on
    every axis line, and the next row's eyelet rides on the distal half; rotating it by θ about
    ω (in the sheet) gives ``ℓ² = a² + 2h²(1 − cos θ) − 2 h a ω_x sin θ`` (a: grid pitch), a
    moment arm −ℓ' ≈ h ω_x cos θ that shrinks as the crease closes. ℓ > 0 for every θ.

    Channel (``channel=True``): the tendon lies in a channel at height h above the neutral
    plane and follows the rounded crease, so the span shortens by the offset arc:
    ``ℓ = a − h ω_x θ`` (a constant moment arm; no geometric limit of its own).
    """
    if channel:
        ln = a - (h * omx) * th
        if order == 0:
            return ln, None, None
        d1 = np.zeros_like(ln) - h * omx
        return ln, d1, (None if order == 1 else np.zeros_like(ln))
    s = np.sin(th)
    c = np.cos(th)
    hh = h * h
    ha = (h * a) * omx
    ln = np.sqrt(a * a + 2.0 * hh * (1.0 - c) - 2.0 * ha * s)
    if order == 0:
        return ln, None, None
    d1 = (hh * s - ha * c) / ln
    if order == 1:
        return ln, d1, None
    return ln, d1, (hh * c + ha * s - d1 * d1) / ln


def _shortest_span(omx: np.ndarray, a, h) -> np.ndarray:
    """The shortest span over a crease with eyelets (at tan θ = a ω_x / h), mm:
    ``ℓ_min² = a² + 2h² − 2h √(h² + a² ω_x²)`` (the minimum of :func:`_crease`'s ℓ² over θ)."""
    return np.sqrt(a * a + 2.0 * h * h - 2.0 * h * np.sqrt(h * h + (a * omx) ** 2))


def _length(th: np.ndarray, omx: np.ndarray, c: _Consts) -> np.ndarray:
    """(B,) tendon length from the total crease angles (B, 3)."""
    return _sum3(_crease(th, omx, c.a, c.h, 0, c.channel)[0]) + _RIGID_SPANS * _flat(c.a)


# ----------------------------------------------------------------------------------------------
# forward kinematics (public, validated)


def _kinematics(axes, angles, params: LatticeParams, reference):
    ax = _check_axes(axes)
    th = _check_angles(angles)
    ax, th = np.broadcast_arrays(ax, th)
    lead = ax.shape[:-1]
    ra, rb = _ref_arrays(reference, lead)
    _check_locks(ax, ra, rb)
    A, T = _combine(ax, th, ra, rb)
    return lead, ax, A.reshape(-1, N_SEGMENTS), T.reshape(-1, N_SEGMENTS)


def _shape(axes, angles, params: LatticeParams, reference, eyelets: bool = True) -> LatticeShape:
    lead, _, A, T = _kinematics(axes, angles, params, reference)
    s = _shape_core(A, T, _Consts.of(params), eyelets=eyelets)
    return LatticeShape(
        s.vertices.reshape(*lead, N_VERTICES, 3),
        s.frames.reshape(*lead, N_SEGMENTS + 1, 4, 4),
        None if s.eyelets is None else s.eyelets.reshape(*lead, N_EYELETS, 3),
    )


def reference_geometry(reference: LatticeReference | None, params: LatticeParams) -> ReferenceGeometry:
    """Vertices, frames and twists of the reference configuration g_S(0) (§3.2).

    The flat sheet's exponentials of the committed bends, applied as in the forward kinematics:
    g_Si(0) = Π_{j<i} e^{ξ̂_j b_j} g_Si(0)_flat; twists of segment i: Ad_{Π_{j<i} e^{ξ̂_j b_j}} ξ_i.
    Memoized (a pure function of two frozen values); the arrays are read only.
    """
    return _reference_geometry(reference or LatticeReference(), params)


@functools.lru_cache(maxsize=256)
def _reference_geometry(ref: LatticeReference, params: LatticeParams) -> ReferenceGeometry:
    A, th = np.array([ref.axes], dtype=np.int64), np.array([ref.bends])
    s = _shape_core(A, th, _Consts.of(params))
    Rl, pl = _poses(A, th, params.grid_pitch)
    G = np.zeros((N_SEGMENTS, 4, 4))
    G[:, :3, :3], G[:, :3, 3], G[:, 3, 3] = Rl[0, :N_SEGMENTS], pl[0, :N_SEGMENTS], 1.0
    geo = ReferenceGeometry(s.vertices[0], s.eyelets[0], s.frames[0], adjoint(G[:, None], flat_twists(params)))
    _readonly(geo.vertices, geo.eyelets, geo.frames, geo.twists)
    return geo


def solidify(reference: LatticeReference | None, axes, angles) -> LatticeReference:
    """The new g_S(0) after the melted segments (``axes[i] != 0``) solidify at ``angles`` (rad).

    Successive melting (§3.2): each solidified bend is added to its segment's committed bend;
    a bend returning to flat (|b| < 1e-9 rad) frees the segment again. Raises ``ValueError`` for
    a bend about an axis other than the segment's committed one (kinematically locked).
    (:func:`step_batch` applies the same rule to a batch, :func:`_solidify_core`.)
    """
    ref = reference or LatticeReference()
    ax = _check_axes(axes)
    th = _check_angles(angles)
    if ax.ndim != 1:
        raise ValueError("solidify takes one selection (3,), not a batch")
    ra, rb = np.array(ref.axes, dtype=np.int64), np.array(ref.bends)
    _check_locks(ax, ra, rb)
    new_axes, new_bends = _solidify_core(ra, rb, ax, th)
    return LatticeReference(tuple(int(a) for a in new_axes), tuple(float(b) for b in new_bends))


def _solidify_core(ref_axes, ref_bends, axes, angles):
    """Committed axes and bends after the segments with ``axes > 0`` solidify at ``angles``."""
    commit = axes > 0
    total = ref_bends + np.where(commit, angles, 0.0)
    keep = np.abs(total) >= _BEND_TOL
    new_axes = np.where(commit, np.where(keep, axes, AXIS_SOLID), ref_axes)
    new_bends = np.where(commit, np.where(keep, total, 0.0), ref_bends)
    return new_axes, new_bends


def vertices(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(..., 21, 3) lattice vertices in mm (§2.3, Fig. 1).

    ``axes`` (..., 3): per segment 0 = solid (its angle is ignored), 1 = ω_i,1, 2 = ω_i,2,
    3 = ω_i,3; ``angles`` (..., 3) rad about the selected axes, measured from ``reference``
    (default: the flat lattice). A vertex moves with the exponentials of the joints whose axis
    line it lies distal to: ``p = e^{ξ̂'_1 q_1 d_1} e^{ξ̂'_2 q_2 d_2} e^{ξ̂'_3 q_3 d_3} p(0)``.
    Computed as the flat sheet's product of exponentials of the committed bends plus the
    angles (the same product, since ξ' = Ad ξ). Stacked params (fields of shape (B,)) need a
    batch of B.
    """
    return _shape(axes, angles, params, reference, eyelets=False).vertices


def segment_frames(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(..., 4, 4, 4): g_SU, g_SV, g_SW (segment centres) and g_ST (tip), each 4×4 in mm.

    Intermediate frame i uses only the exponentials of the joints before it (§2.3):
    g_Si(q) = e^{ξ̂'_1 q_1} ⋯ e^{ξ̂'_{i−1} q_{i−1}} g_Si(0); the tool frame uses all three.
    """
    return _shape(axes, angles, params, reference, eyelets=False).frames


def tip_pose(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(..., 4, 4) g_ST(q) = e^{ξ̂'_1 q_1} e^{ξ̂'_2 q_2} e^{ξ̂'_3 q_3} g_ST(0) (§2.2), mm.

    Its third rotation column is the sheet normal at the tip.
    """
    return segment_frames(axes, angles, params, reference)[..., N_SEGMENTS, :, :]


def eyelet_positions(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(..., 7, 3) tendon eyelets (rows 0–5) and tip anchor (row 6), mm."""
    return _shape(axes, angles, params, reference).eyelets


@dataclass(frozen=True)
class LatticeShape:
    """One forward-kinematics pass: ``vertices`` (..., 21, 3), ``frames`` (..., 4, 4, 4) (g_SU,
    g_SV, g_SW, g_ST) and ``eyelets`` (..., 7, 3), all mm, in the stationary frame."""

    vertices: np.ndarray
    frames: np.ndarray
    eyelets: np.ndarray | None

    @property
    def tip(self) -> np.ndarray:
        """(..., 4, 4) g_ST."""
        return self.frames[..., N_SEGMENTS, :, :]


def lattice_shape(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> LatticeShape:
    """:func:`vertices`, :func:`segment_frames` and :func:`eyelet_positions` from one pass."""
    return _shape(axes, angles, params, reference)


# ----------------------------------------------------------------------------------------------
# tendon (public, validated)


def _tendon_derivatives(axes, angles, params, reference, order: int):
    lead, ax, A, T = _kinematics(axes, angles, params, reference)
    c = _Consts.of(params)
    ln, d1, d2 = _crease(T, _OMEGA_X[A], c.a, c.h, order, c.channel)
    total = (ln.sum(axis=-1) + _RIGID_SPANS * _flat(c.a)).reshape(lead)
    on = ax > 0
    grad = None if d1 is None else np.where(on, d1.reshape(ax.shape), 0.0)
    hess = None
    if d2 is not None:
        hess = np.zeros((*lead, N_SEGMENTS, N_SEGMENTS))
        hess[..., _SEG, _SEG] = np.where(on, d2.reshape(ax.shape), 0.0)
    return total, grad, hess


def tendon_length(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(...) tendon path length from the base eyelet to the tip anchor, mm.

    The routing puts one eyelet on each side of every crease (the centre row's eyelet lies on
    all three axis lines of its segment), so L = 3a + Σ_i ℓ(θ_i): three rigid spans of one
    pitch and one span per crease, a closed form in the crease's total angle (:func:`_crease`;
    the tests check it against the distances of :func:`eyelet_positions`).
    """
    return _tendon_derivatives(axes, angles, params, reference, 0)[0]


def tendon_length_flat(params: LatticeParams) -> float:
    """Tendon path length of the flat lattice (a straight line of 6 pitches = 60 mm), mm.

    The origin of the tendon displacement (0 = flat, taut but unloaded).
    """
    return (N_EYELETS - 1) * params.grid_pitch


def tendon_jacobian(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(..., 3) ∂L/∂q in mm/rad (0 for solid segments); the tendon Jacobian of k q = Jᵀ f is −∂L/∂q."""
    return _tendon_derivatives(axes, angles, params, reference, 1)[1]


def tendon_hessian(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(..., 3, 3) ∂²L/∂q² in mm/rad² (diagonal: each crease is crossed by its own span)."""
    return _tendon_derivatives(axes, angles, params, reference, 2)[2]


def _rest_core(ax, ref_axes, ref_bends, memory):
    return np.where((ax > 0) & (ax == ref_axes), -memory * ref_bends, 0.0)


def rest_angles(
    axes, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(..., 3) spring rest angles relative to the reference, rad: −memory·bend where re-melted."""
    ax = _check_axes(axes)
    ra, rb = _ref_arrays(reference, ax.shape[:-1])
    return _rest_core(ax, ra, rb, _col(params.silicone_memory))


def spring_energy(
    axes, angles, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None
) -> np.ndarray:
    """(...) elastic energy ½ k Σ (q_i − q_rest,i)² of the melted axes, N·mm."""
    ax = _check_axes(axes)
    th = _check_angles(angles)
    dq = np.where(ax > 0, th - rest_angles(ax, params, reference), 0.0)
    return 0.5 * _flat(_col(params.joint_stiffness)) * np.sum(dq * dq, axis=-1)


# ----------------------------------------------------------------------------------------------
# tendon statics


@dataclass(frozen=True)
class TendonStatics:
    """Result of a tendon statics solve, one lattice or a batch.

    ``angles`` (..., 3) rad relative to the reference (0 for solid segments); ``tension`` N;
    ``tendon_length`` mm; ``tendon_displacement`` = L_flat − L, mm (what the tendon really
    travelled); ``slack``: the tendon carries no load; ``saturated``: the commanded displacement
    would need more than ``tendon_force_max``; ``converged`` with ``residual`` (max |∂U/∂q|,
    N·mm) and ``length_residual`` (mm, displacement mode); ``iterations`` (inner Newton steps).
    For one lattice the scalar fields are Python floats, bools and ints; for a batch, arrays
    of the batch's shape.
    """

    angles: np.ndarray
    tension: float
    tendon_length: float
    tendon_displacement: float
    slack: bool
    saturated: bool
    converged: bool
    residual: float
    length_residual: float
    iterations: int


class _Problem:
    """One statics problem per row (B rows, all (B, 3) or (B,)): flat-sheet axes' ω_x, melted
    mask, committed bends, rest angles, warm start, and the params columns."""

    __slots__ = ("omx", "on", "bends", "rest", "q", "c")

    def __init__(self, omx, on, bends, rest, q, c: _Consts) -> None:
        self.omx, self.on, self.bends, self.rest, self.q, self.c = omx, on, bends, rest, q, c

    def take(self, idx, q=None) -> _Problem:
        return _Problem(self.omx[idx], self.on[idx], self.bends[idx], self.rest[idx],
                        self.q[idx] if q is None else q, self.c.take(idx))


def _problem(ax, ref_axes, ref_bends, q0, c: _Consts) -> _Problem:
    """Rows (B, 3) of already checked axes (locked segments solid), references and warm starts."""
    on = ax > 0
    rest = _rest_core(ax, ref_axes, ref_bends, c.memory)
    q = rest.copy() if q0 is None else np.where(on, q0, 0.0)
    return _Problem(_OMEGA_X[np.where(on, ax, ref_axes)], on, ref_bends, rest, q, c)


class _Results:
    """Per-row results of the statics, filled as rows finish."""

    def __init__(self, pb: _Problem, L0: np.ndarray) -> None:
        B = len(L0)
        self.angles = pb.rest.copy()
        self.tension = np.zeros(B)
        self.length = L0.copy()
        self.slack = np.zeros(B, dtype=bool)
        self.saturated = np.zeros(B, dtype=bool)
        self.converged = np.ones(B, dtype=bool)
        self.residual = np.zeros(B)
        self.length_residual = np.zeros(B)
        self.iterations = np.zeros(B, dtype=np.int64)

    def put(self, rows, *, angles, tension, length, residual, length_residual, iterations, converged,
            saturated=False) -> None:
        self.angles[rows] = angles
        self.tension[rows] = tension
        self.length[rows] = length
        self.residual[rows] = residual
        self.length_residual[rows] = length_residual
        self.iterations[rows] = iterations
        self.converged[rows] = converged
        self.saturated[rows] = saturated

    def statics(self, L_flat, lead: tuple[int, ...]) -> TendonStatics:
        disp = L_flat - self.length
        if lead == ():
            return TendonStatics(
                angles=self.angles[0], tension=float(self.tension[0]), tendon_length=float(self.length[0]),
                tendon_displacement=float(np.broadcast_to(disp, (1,))[0]), slack=bool(self.slack[0]),
                saturated=bool(self.saturated[0]), converged=bool(self.converged[0]),
                residual=float(self.residual[0]), length_residual=float(self.length_residual[0]),
                iterations=int(self.iterations[0]),
            )
        return TendonStatics(
            angles=self.angles.reshape(*lead, N_SEGMENTS), tension=self.tension.reshape(lead),
            tendon_length=self.length.reshape(lead),
            tendon_displacement=np.broadcast_to(disp, self.length.shape).reshape(lead),
            slack=self.slack.reshape(lead), saturated=self.saturated.reshape(lead),
            converged=self.converged.reshape(lead), residual=self.residual.reshape(lead),
            length_residual=self.length_residual.reshape(lead), iterations=self.iterations.reshape(lead),
        )


def _sum3(x: np.ndarray) -> np.ndarray:
    """Sum over a last axis of 3, by columns (numpy's reduction over a short last axis costs
    ~30x the three additions on large batches)."""
    return x[..., 0] + x[..., 1] + x[..., 2]


def _max3(x: np.ndarray) -> np.ndarray:
    """Maximum over a last axis of 3, by columns (see :func:`_sum3`)."""
    return np.maximum(np.maximum(x[..., 0], x[..., 1]), x[..., 2])


def _per_joint(x, rows: np.ndarray):
    """A row quantity (scalar, (B,) or (B, 1)) at the joints of ``rows`` (their row indices)."""
    if not (isinstance(x, np.ndarray) and x.ndim):
        return x
    return x.reshape(-1)[rows]


def _newton_joints(f, k, rest, b, omx, a, h, q, tol: float, max_iter: int, channel: bool = False):
    """Per joint (1-D arrays over the melted joints, or scalars): minimise
    φ(q) = ½ k (q − rest)² + f ℓ(b + q), damped Newton with an Armijo line search.

    The tendon's length is a sum of one term per crease, so in tension mode every joint is its
    own 1-D problem: each one iterates until |φ'| ≤ ``tol`` (N·mm) with its own mask and warm
    start. The curvature is floored at 0.1 k (a descent step where φ is concave), steps are
    capped at 0.5 rad (the tendon geometry is strongly nonlinear). Returns q, |φ'|, iterations,
    ℓ' and ℓ'' at q; a joint whose line search stalls keeps its last finite iterate. The
    working set is compacted only when a joint drops out (the batch of one never indexes).
    """
    q = q.copy()
    ln, d1, d2 = _crease(b + q, omx, a, h, 2, channel)
    g = k * (q - rest) + f * d1
    n = q.shape[0]
    iters = np.zeros(n, dtype=np.int64)
    act = np.flatnonzero(np.abs(g) > tol)
    for _ in range(max_iter):
        if act.size == 0:
            break
        full = act.size == n
        if full:
            fa, ka, ra, ba, oa, aa, ha = f, k, rest, b, omx, a, h
            qa, ga, la, d2a = q, g, ln, d2
        else:
            fa, ka, ra, ba, oa, aa, ha = (_rows(x, act) for x in (f, k, rest, b, omx, a, h))
            qa, ga, la, d2a = q[act], g[act], ln[act], d2[act]
        Hs = np.maximum(ka + fa * d2a, 0.1 * ka)
        dq = np.clip(-ga / Hs, -0.5, 0.5)
        u0 = 0.5 * ka * (qa - ra) ** 2 + fa * la
        slope = 1e-4 * ga * dq
        # the full step for every joint first; the line search backtracks only where it fails
        qn = qa + dq
        lnn, d1n, d2n = _crease(ba + qn, oa, aa, ha, 2, channel)
        un = 0.5 * ka * (qn - ra) ** 2 + fa * lnn
        gn = ka * (qn - ra) + fa * d1n
        ok = _armijo(un, u0, slope, gn, ga)
        if full and ok.all():
            q, ln, d1, d2, g = qn, lnn, d1n, d2n, gn
            iters += 1
            act = np.flatnonzero(np.abs(g) > tol)
            continue
        rows = act[ok]
        q[rows], ln[rows], d1[rows], d2[rows], g[rows] = qn[ok], lnn[ok], d1n[ok], d2n[ok], gn[ok]
        moved = ok.copy()
        t = np.full(act.size, 0.5)
        pend = np.flatnonzero(~ok)
        while pend.size:
            fp, kp, rp = _rows(fa, pend), _rows(ka, pend), _rows(ra, pend)
            qn = qa[pend] + t[pend] * dq[pend]
            lnn, d1n, d2n = _crease(_rows(ba, pend) + qn, _rows(oa, pend), _rows(aa, pend), _rows(ha, pend), 2,
                                     channel)
            un = 0.5 * kp * (qn - rp) ** 2 + fp * lnn
            gn = kp * (qn - rp) + fp * d1n
            ok = _armijo(un, u0[pend], t[pend] * slope[pend], gn, ga[pend])
            if ok.any():
                rows = act[pend[ok]]
                q[rows], ln[rows], d1[rows], d2[rows], g[rows] = qn[ok], lnn[ok], d1n[ok], d2n[ok], gn[ok]
                moved[pend[ok]] = True
            pend = pend[~ok]
            t[pend] *= 0.5
            pend = pend[t[pend] >= 1e-10]  # stalled: reported through |φ'| > tol
        iters[act[moved]] += 1
        act = act[moved]
        act = act[np.abs(g[act]) > tol]
    return q, np.abs(g), iters, d1, d2


def _armijo(un, u0, slope, gn, g0):
    """Sufficient decrease; next to the minimum the energy decrease drowns in round-off, so a
    step that shrinks the gradient is then accepted instead."""
    return (un <= u0 + slope) | ((np.abs(un - u0) <= 1e-12 * np.maximum(1.0, np.abs(u0))) & (np.abs(gn) < np.abs(g0)))


def _tension_rows(pb: _Problem, f, tol: float, max_iter: int):
    """Equilibrium ``k (q − q_rest) = −f ∂L/∂q`` of every row at tension f ((B,) or scalar).

    Returns angles (B, 3), |∇U|∞ (B,), iterations (B,), ℓ' and ℓ'' (B, 3) at the solution
    (0 on solid joints) and the tendon length (B,).
    """
    B = pb.on.shape[0]
    c = pb.c
    q = pb.q.copy()
    gabs = np.zeros(B * N_SEGMENTS)
    it = np.zeros(B * N_SEGMENTS, dtype=np.int64)
    d1 = np.zeros(B * N_SEGMENTS)
    d2 = np.zeros(B * N_SEGMENTS)
    J = np.flatnonzero(pb.on.reshape(-1))
    if J.size:
        rows = J // N_SEGMENTS
        qf = q.reshape(-1)
        qj, gabs[J], it[J], d1[J], d2[J] = _newton_joints(
            _per_joint(f, rows), _per_joint(c.k, rows), pb.rest.reshape(-1)[J], pb.bends.reshape(-1)[J],
            pb.omx.reshape(-1)[J], _per_joint(c.a, rows), _per_joint(c.h, rows), qf[J], tol, max_iter, c.channel,
        )
        qf[J] = qj
    gabs, it = gabs.reshape(B, N_SEGMENTS), it.reshape(B, N_SEGMENTS)
    return (q, _max3(gabs), _max3(it), d1.reshape(B, N_SEGMENTS), d2.reshape(B, N_SEGMENTS),
            _length(pb.bends + q, pb.omx, c))


def _newton_kkt(pb: _Problem, f, L_free, tol: float, length_tol: float, max_iter: int, f_stop):
    """Newton on the KKT system of min ½k|q − rest|² s.t. L(q) = L_free, per row (the fast path).

    Unknowns: the melted angles and the multiplier f (the tension). The Hessian of the
    Lagrangian is diagonal (one span per crease), so the step is the Schur complement in f:
    ``df = (r₂ − Σ g r₁/H) / Σ g²/H``, ``dq = −(r₁ + g df)/H``. Returns None when no row
    succeeds, else (status, q, f, |∂U/∂q|∞, |L − L_free|, iterations, L) per row with status
    1 (a tendon-loaded minimum, f > 0), 2 (f ran above ``f_stop``: the caller checks the
    stall) or 0 (no convergence: the caller falls back on the safeguarded search over f).
    The working arrays are compacted only when a row leaves (converged, above ``f_stop`` or
    not finite), so the batch of one runs on its own arrays without indexing.
    """
    B = pb.on.shape[0]
    c = pb.c
    status = np.zeros(B, dtype=np.int8)
    q_out, f_out = pb.q.copy(), np.array(f, dtype=float, copy=True).reshape(B)
    res_out, lres_out, L_out = np.zeros(B), np.zeros(B), np.zeros(B)
    it_out = np.zeros(B, dtype=np.int64)
    act = np.arange(B)
    on, bends, omx, rest = pb.on, pb.bends, pb.omx, pb.rest
    onf = on.astype(float)
    q, fv = q_out.copy(), f_out.copy()
    k, a, h = c.k, c.a, c.h
    Lc = _RIGID_SPANS * _flat(c.a)
    Lf = np.asarray(L_free, dtype=float)
    fs = np.broadcast_to(np.asarray(f_stop, dtype=float), (B,))
    for it in range(max_iter + 1):
        ln, d1, d2 = _crease(bends + q, omx, a, h, 2, c.channel)
        L = _sum3(ln) + Lc
        g = d1 * onf
        r1 = (k * (q - rest) + fv[:, None] * d1) * onf
        r2 = L - Lf
        res = _max3(np.abs(r1))
        H = k + fv[:, None] * d2
        conv = (res <= tol) & (np.abs(r2) <= length_tol)
        n_conv = np.count_nonzero(conv)
        if n_conv:
            good = conv & (fv > 0.0) & (_min_on(H, on) > 0.0)
            rows = act[good]
            status[rows] = 1
            q_out[rows], f_out[rows], res_out[rows] = q[good], fv[good], res[good]
            lres_out[rows], it_out[rows], L_out[rows] = np.abs(r2[good]), it, L[good]
        if it == max_iter or n_conv == act.size:
            break
        if n_conv:
            keep = ~conv
            act, on, onf, bends, omx, rest = act[keep], on[keep], onf[keep], bends[keep], omx[keep], rest[keep]
            q, fv, g, r1, r2, H, Lf, fs = q[keep], fv[keep], g[keep], r1[keep], r2[keep], H[keep], Lf[keep], fs[keep]
            k, a, h, Lc = _rows(k, keep), _rows(a, keep), _rows(h, keep), _rows(Lc, keep)
        Hs = np.where(on, H, 1.0)
        gh = g / Hs
        df = (r2 - _sum3(r1 * gh)) / _sum3(g * gh)
        dq = -(r1 + g * df[:, None]) / Hs
        step = _max3(np.abs(dq))
        scale = np.minimum(1.0, 0.3 / np.where(step > 0.0, step, 1.0))  # rad; keep the steps local
        qn = q + scale[:, None] * dq
        fn = fv + scale * df
        # (a negative f on the way is fine: only the end point must have f > 0)
        finite = np.isfinite(fn) & np.isfinite(_sum3(qn))
        above = finite & (fn > fs)
        if above.any():
            rows = act[above]
            sub = pb.take(rows, q=qn[above])
            L = _length(sub.bends + sub.q, sub.omx, sub.c)
            status[rows] = 2
            q_out[rows], f_out[rows], res_out[rows] = qn[above], fn[above], np.inf
            lres_out[rows], it_out[rows], L_out[rows] = np.abs(L - L_free[rows]), it + 1, L
        cont = finite & ~above
        if cont.all():
            q, fv = qn, fn
            continue
        act, on, onf, bends, omx, rest = act[cont], on[cont], onf[cont], bends[cont], omx[cont], rest[cont]
        q, fv, Lf, fs = qn[cont], fn[cont], Lf[cont], fs[cont]
        k, a, h, Lc = _rows(k, cont), _rows(a, cont), _rows(h, cont), _rows(Lc, cont)
        if act.size == 0:
            break
    if not status.any():
        return None
    return status, q_out, f_out, res_out, lres_out, it_out, L_out


def _min_on(H: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Smallest entry of H over the melted joints of each row (+inf for none)."""
    Hm = np.where(on, H, np.inf)
    return np.minimum(np.minimum(Hm[:, 0], Hm[:, 1]), Hm[:, 2])


def _tension_core(pb: _Problem, f, tol: float, max_iter: int) -> _Results:
    q, res, it, _, _, L = _tension_rows(pb, f, tol, max_iter)
    out = _Results(pb, L)
    out.put(slice(None), angles=q, tension=f, length=L, residual=res, length_residual=0.0, iterations=it,
            converged=res <= tol)
    out.slack[:] = np.broadcast_to(f, out.slack.shape) == 0.0
    return out


def _displacement_core(pb: _Problem, d: np.ndarray, tension0: np.ndarray, tol: float, length_tol: float,
                       max_iter: int) -> _Results:
    """:func:`solve_displacement` on rows (B,): commands d (B,) mm, warm-start tensions (B,)
    (NaN: none). Every branch of the single solve runs on the rows that take it (a branch
    that all rows take runs on the arrays themselves, without gathering)."""
    c = pb.c
    B = d.shape[0]
    L_free = (N_EYELETS - 1) * _flat(c.a) - d
    fmax = _flat(c.fmax)
    fmax = fmax if isinstance(fmax, np.ndarray) else np.full(B, float(fmax))
    L_rest = _length(pb.bends + pb.rest, pb.omx, c)
    out = _Results(pb, L_rest)
    out.slack = slack = L_rest <= L_free + length_tol
    any_on = pb.on[:, 0] | pb.on[:, 1] | pb.on[:, 2]
    stall0 = ~slack & ~any_on  # all solid and the tendon is taut: the actuator stalls at once
    if stall0.any():
        out.tension[stall0] = fmax[stall0]
        out.saturated[stall0] = True
        out.length_residual[stall0] = (L_rest - L_free)[stall0]
    taut_mask = ~slack & any_on
    n_taut = np.count_nonzero(taut_mask)
    if n_taut == 0:
        return out
    if n_taut == B:
        taut, sub = np.arange(B), pb
        Lf, fm, t0 = L_free, fmax, tension0
    else:
        taut = np.flatnonzero(taut_mask)
        sub = pb.take(taut)
        Lf, fm, t0 = L_free[taut], fmax[taut], tension0[taut]
    n = taut.size
    done = np.zeros(n, dtype=bool)

    def stall_check(local, q, prev_iters):
        """Rows ``local`` at the stall force from ``q``: finish those still short of the command."""
        qs, res, it, _, _, L = _tension_rows(sub.take(local, q=q), fm[local], tol, 100)
        short = L > Lf[local] + length_tol
        rows = local[short]
        out.put(taut[rows], angles=qs[short], tension=fm[rows], length=L[short], residual=res[short],
                length_residual=L[short] - Lf[rows], iterations=np.asarray(prev_iters)[short] + it[short]
                if np.ndim(prev_iters) else it[short], converged=res[short] <= tol, saturated=True)
        done[rows] = True
        return local[~short]

    known = np.isfinite(t0)
    before = known & (t0 >= fm)  # stalled before: still short?
    if not c.channel:
        # beyond the tendon's geometric reach (every melted crease at its shortest span) no
        # force gets there: the actuator stalls, without a Newton run up to the stall force
        ln, _, _ = _crease(sub.bends + sub.q, sub.omx, sub.c.a, sub.c.h, 0)
        L_reach = _sum3(np.where(sub.on, _shortest_span(sub.omx, sub.c.a, sub.c.h), ln)) + _RIGID_SPANS * _flat(sub.c.a)
        before |= Lf < L_reach - length_tol
    before = np.flatnonzero(before)
    if before.size:
        stall_check(before, sub.q[before], 0)
    warm = known & (t0 > 0.0) & (t0 < fm)
    f = t0.copy()
    cold = ~warm & ~done
    if cold.any():
        # linearisation at the warm start: q = rest − f K⁻¹g, L(q) ≈ L0 + gᵀ(q − q0) = L_free
        l0, g0, _ = _crease(sub.bends + sub.q, sub.omx, sub.c.a, sub.c.h, 1, c.channel)
        g0 = g0 * sub.on
        L0 = _sum3(l0) + _RIGID_SPANS * _flat(sub.c.a)
        gk = _sum3(g0 * g0) / _flat(sub.c.k)
        pos = gk > 0.0
        f_lin = np.where(pos, (L0 + _sum3(g0 * (sub.rest - sub.q)) - Lf) / np.where(pos, gk, 1.0), fm)
        f = np.where(warm, t0, np.minimum(np.maximum(f_lin, 1e-3), fm))
    fallback = np.zeros(n, dtype=bool)
    n_pend = n - np.count_nonzero(done)
    if n_pend:
        pend = np.arange(n) if n_pend == n else np.flatnonzero(~done)
        kkt = (_newton_kkt(sub, f, Lf, tol, length_tol, min(max_iter, 15), 1.5 * fm) if n_pend == n else
               _newton_kkt(sub.take(pend), f[pend], Lf[pend], tol, length_tol, min(max_iter, 15), 1.5 * fm[pend]))
        if kkt is None:
            fallback[pend] = True
        else:
            status, qk, fk, rk, lk, itk, Lk = kkt
            good = (status > 0) & (fk <= fm[pend])
            rows = pend[good]
            out.put(taut[rows], angles=qk[good], tension=fk[good], length=Lk[good], residual=rk[good],
                    length_residual=lk[good], iterations=itk[good], converged=True)
            done[rows] = True
            high = (status > 0) & ~good  # more than the stall force is needed (or Newton ran off above it)
            if high.any():
                local = pend[high]
                left = stall_check(local, qk[high], itk[high])
                f[left] = fk[high][np.isin(local, left)]
                fallback[left] = True
            fallback[pend[status == 0]] = True
    fb = np.flatnonzero(fallback)
    if fb.size:
        _search_tension(sub.take(fb), f[fb], Lf[fb], fm[fb], tol, length_tol, max_iter, out, taut[fb])
    return out


def _search_tension(pb: _Problem, f, L_free, fmax, tol, length_tol, max_iter, out: _Results, out_rows) -> None:
    """The fallback of the displacement solve, per row: a bracket on f with L(q*(lo)) > L_free >
    L(q*(hi)), Newton steps on f (dL/df = −gᵀH⁻¹g from the inner solve) safeguarded by
    bisection, each inner solve warm-started from the taut side (which keeps the branch)."""
    n = f.shape[0]
    f = f.copy()
    lo, hi = np.zeros(n), np.full(n, np.inf)
    q = pb.q.copy()
    iters = np.zeros(n, dtype=np.int64)
    act = np.arange(n)
    for _ in range(max_iter):
        if act.size == 0:
            break
        sub = pb.take(act, q=q[act])
        qf, res, it, d1, d2, L = _tension_rows(sub, f[act], tol, 100)
        iters[act] += it
        err = L - L_free[act]
        hit = np.abs(err) <= length_tol
        if hit.any():
            r = act[hit]
            out.put(out_rows[r], angles=qf[hit], tension=f[r], length=L[hit], residual=res[hit],
                    length_residual=np.abs(err[hit]), iterations=iters[r], converged=res[hit] <= tol)
        taut = ~hit & (err > 0)
        lo[act[taut]] = f[act[taut]]
        q[act[taut]] = qf[taut]  # the next solve starts from the taut side
        sat = taut & (f[act] >= fmax[act])
        if sat.any():
            r = act[sat]
            out.put(out_rows[r], angles=qf[sat], tension=fmax[r], length=L[sat], residual=res[sat],
                    length_residual=err[sat], iterations=iters[r], converged=res[sat] <= tol, saturated=True)
        short = ~hit & (err <= 0)
        hi[act[short]] = f[act[short]]
        cont = ~hit & ~sat
        a = act[cont]
        on = sub.on[cont]
        k = _rows(sub.c.k, cont)
        fa = f[a]
        Hd = np.where(on, k + fa[:, None] * d2[cont], 1.0)
        slope = -_sum3(np.where(on, d1[cont] ** 2 / Hd, 0.0))  # dL/df, mm/N
        fn = np.where(slope < 0, fa - err[cont] / np.where(slope < 0, slope, -1.0), np.nan)
        upper = np.minimum(hi[a], fmax[a])
        bad = ~(np.isfinite(fn) & (lo[a] < fn) & (fn < upper))
        fn = np.where(bad, np.where(np.isfinite(hi[a]), 0.5 * (lo[a] + upper),
                                    np.minimum(np.maximum(2.0 * fa, 1e-3), fmax[a])), fn)
        fn = np.where(np.isinf(hi[a]) & (fn >= fmax[a]), fmax[a], fn)
        moving = fn != fa
        f[a[moving]] = fn[moving]
        stuck = a[~moving]
        act = a[moving]
        if stuck.size:
            _finish_search(pb, stuck, f, q, L_free, tol, iters, out, out_rows)
    if act.size:
        _finish_search(pb, act, f, q, L_free, tol, iters, out, out_rows)


def _finish_search(pb, rows, f, q, L_free, tol, iters, out: _Results, out_rows) -> None:
    qf, res, it, _, _, L = _tension_rows(pb.take(rows, q=q[rows]), f[rows], tol, 100)
    out.put(out_rows[rows], angles=qf, tension=f[rows], length=L, residual=res,
            length_residual=np.abs(L - L_free[rows]), iterations=iters[rows] + it, converged=False)


def _prepare(axes, params, reference, q0, *values):
    """Checked rows for the public solvers: (lead, problem, values as (B,) rows)."""
    ax = _check_axes(axes)
    vals = [np.asarray(v, dtype=float) for v in values]
    lead = np.broadcast_shapes(ax.shape[:-1], *(v.shape for v in vals))
    ax = np.broadcast_to(ax, (*lead, N_SEGMENTS))
    ra, rb = _ref_arrays(reference, lead)
    _check_locks(ax, ra, rb)
    q = None if q0 is None else np.broadcast_to(_check_angles(q0, "q0"), (*lead, N_SEGMENTS)).reshape(-1, N_SEGMENTS)
    pb = _problem(ax.reshape(-1, N_SEGMENTS), ra.reshape(-1, N_SEGMENTS), rb.reshape(-1, N_SEGMENTS), q,
                  _Consts.of(params))
    return lead, pb, [np.broadcast_to(v, lead).reshape(-1) for v in vals]


def solve_tension(
    axes, tension, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None,
    q0=None, *, tol: float = 1e-9, max_iter: int = 100,
) -> TendonStatics:
    """Joint angles under a given tendon tension (N): ``k (q − q_rest) = Jᵀ f``, J = −∂L/∂q.

    Solved on the melted axes only (a solid segment never moves) as the minimum of the total
    potential ``½ k |q − q_rest|² + f·L(q)``: L is a sum of one term per crease, so each melted
    joint is a 1-D damped Newton of its own (:func:`_newton_joints`), warm-started at ``q0``
    (default: the rest angles). ``converged`` is False, with the last finite iterate, when the
    gradient norm stays above ``tol`` (N·mm) after ``max_iter`` steps.

    Batched: ``axes`` (..., 3), ``tension`` (...), ``q0`` (..., 3) and ``reference`` (a
    :class:`ReferenceBatch`) broadcast; each element converges on its own.
    """
    f = np.asarray(tension, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise ValueError(f"tension = {tension!r} must be finite and >= 0 (N); a tendon cannot push")
    lead, pb, (fr,) = _prepare(axes, params, reference, q0, f)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = _tension_core(pb, fr, tol, max_iter)
    return out.statics((N_EYELETS - 1) * _flat(pb.c.a), lead)


def solve_displacement(
    axes, displacement, params: LatticeParams, reference: LatticeReference | ReferenceBatch | None = None,
    q0=None, tension0=None, *, tol: float = 1e-9, length_tol: float = 1e-8,
    max_iter: int = 60,
) -> TendonStatics:
    """Joint angles for a commanded tendon displacement d (mm pulled from the flat length).

    The paper's case: minimise the spring energy ½ k |q − q_rest|² of the melted axes subject to
    ``L(q) ≤ L_flat − d`` (an inequality: the tendon can only pull). If the rest shape already
    satisfies it the tendon is slack (tension 0). Otherwise the constraint is active and its
    multiplier is the tension f. The fast path is Newton on the KKT system in (q, f)
    (:func:`_newton_kkt`); its fallback solves L(q*(f)) = L_flat − d for f by Newton steps
    (dL/df = −gᵀ H⁻¹ g from the inner solve) safeguarded by bisection, each inner solve
    warm-started from the last. Above ``tendon_force_max`` the actuator stalls: the result is
    the equilibrium at the stall force, ``saturated`` True. ``tension0`` warm-starts f.
    ``converged`` needs both |∂U/∂q| ≤ ``tol`` (N·mm) and |L − L_free| ≤ ``length_tol`` (mm)
    (or a stall / slack tendon).

    Batched: ``axes`` (..., 3), ``displacement`` (...), ``q0`` (..., 3), ``tension0`` (...,
    NaN for no warm start) and ``reference`` (a :class:`ReferenceBatch`) broadcast; every row
    takes its own branch (slack, stall, fast path, fallback) with its own convergence mask,
    and a row that fails does not disturb the others.
    """
    d = np.asarray(displacement, dtype=float)
    if not np.all(np.isfinite(d)):
        raise ValueError(f"displacement = {displacement!r} must be finite (mm)")
    t0 = np.nan if tension0 is None else tension0
    lead, pb, (dr, t0r) = _prepare(axes, params, reference, q0, d, t0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = _displacement_core(pb, dr, t0r, tol, length_tol, max_iter)
    return out.statics((N_EYELETS - 1) * _flat(pb.c.a), lead)


# ----------------------------------------------------------------------------------------------
# heater zones


def _heater_core(T, melted, u, dt: float, params: LatticeParams):
    Ta, Tf = _col(params.T_ambient), _col(params.T_full)
    target = Ta + u * (Tf - Ta)
    tau = np.where(target > T, _col(params.tau_heat), _col(params.tau_cool))
    T_new = target + (T - target) * np.exp(-dt / tau)
    return T_new, (T_new >= _col(params.T_melt)) | (melted & (T_new > _col(params.T_solidify)))


def heater_step(temperature, melted, power, dt: float, params: LatticeParams):
    """One step of the zone thermal model; returns (temperature °C, melted bool), batched.

    First order towards T_target = T_ambient + power·(T_full − T_ambient) with τ_heat while the
    zone is below its target and τ_cool above it, integrated exactly for a power held over the
    step: ``T' = T_target + (T − T_target) e^{−dt/τ}`` (T never crosses T_target within a step,
    so one τ applies to the whole step and the result does not depend on dt's subdivision).
    Phase with hysteresis: melted once T ≥ T_melt, solid once T ≤ T_solidify, unchanged between.
    ``power`` ∈ [0, 1] (fraction of full heater power); ``dt`` s. Stacked params (fields of
    shape (B,)) go with temperatures of shape (B, 6).
    """
    T = np.asarray(temperature, dtype=float)
    u = np.asarray(power, dtype=float)
    if not np.all(np.isfinite(T)):
        raise ValueError(f"temperature must be finite (°C); got {temperature!r}")
    if not np.all((u >= 0.0) & (u <= 1.0)):
        raise ValueError(f"power must lie in [0, 1] (fraction of full heater power); got {power!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt!r} must be > 0 (s)")
    return _heater_core(T, np.asarray(melted, dtype=bool), u, dt, params)


def heater_axes(melted) -> np.ndarray:
    """(..., 3) compliant axis per segment from the melted state of the six zones (..., 6).

    Zone 2i melted alone → ω_i,1; zone 2i+1 alone → ω_i,2; both → ω_i,3; neither → solid.
    """
    m = np.asarray(melted, dtype=bool)
    if m.shape[-1:] != (N_HEATERS,):
        raise ValueError(f"melted must have a last axis of length 6 (one per heater zone); got {m.shape}")
    return _heater_axes_core(m)


def _heater_axes_core(m: np.ndarray) -> np.ndarray:
    return m[..., 0::2] + 2 * m[..., 1::2].astype(np.int64)


def effective_axes(melted, reference: LatticeReference | ReferenceBatch | None = None) -> np.ndarray:
    """:func:`heater_axes` with kinematically locked segments (see :func:`solidify`) made solid."""
    ax = heater_axes(melted)
    locked, _ = _ref_arrays(reference, ax.shape[:-1])
    return np.where((locked > 0) & (ax != locked), AXIS_SOLID, ax)


# ----------------------------------------------------------------------------------------------
# the quasi-static transition


@dataclass(frozen=True)
class LatticeState:
    """Everything the quasi-static lattice carries from one step to the next.

    ``temperature`` (6,) °C and ``melted`` (6,) of the heater zones; ``axes`` (3,) compliant axis
    per segment (after locks); ``angles`` (3,) rad relative to ``reference`` about those axes;
    ``tension`` N; ``statics`` the last :class:`TendonStatics` (None before the first step).
    """

    temperature: np.ndarray
    melted: np.ndarray
    axes: np.ndarray
    angles: np.ndarray
    reference: LatticeReference = field(default_factory=LatticeReference)
    tension: float = 0.0
    statics: TendonStatics | None = None
    time: float = 0.0


@dataclass(frozen=True)
class LatticeBatchState:
    """:class:`LatticeState` of B lattices as arrays with a leading axis B.

    ``temperature``, ``melted`` (B, 6); ``axes``, ``angles`` (B, 3); the references as
    ``ref_axes`` (B, 3) int and ``ref_bends`` (B, 3) rad (each lattice's successive melting
    commits at its own time); ``tension`` (B,) N; ``statics`` the last batched
    :class:`TendonStatics` (None before the first step); ``time`` (B,) s; ``command`` (B,) the
    last tendon command and ``mode`` its control mode (None before the first step; a NaN
    command marks a lattice whose statics must be solved afresh, e.g. after a reset).
    """

    temperature: np.ndarray
    melted: np.ndarray
    axes: np.ndarray
    angles: np.ndarray
    ref_axes: np.ndarray
    ref_bends: np.ndarray
    tension: np.ndarray
    statics: TendonStatics | None = None
    time: np.ndarray | None = None
    command: np.ndarray | None = None
    mode: str | None = None

    @property
    def reference(self) -> ReferenceBatch:
        return ReferenceBatch(self.ref_axes, self.ref_bends)

    @classmethod
    def of(cls, state: LatticeState) -> LatticeBatchState:
        """The batch of one state."""
        ref = state.reference
        st = state.statics
        if st is not None:
            st = TendonStatics(**{k: np.asarray(v)[None] for k, v in st.__dict__.items()})
        return cls(np.asarray(state.temperature, dtype=float)[None], np.asarray(state.melted, dtype=bool)[None],
                   np.asarray(state.axes, dtype=np.int64)[None], np.asarray(state.angles, dtype=float)[None],
                   np.array([ref.axes], dtype=np.int64), np.array([ref.bends]), np.array([float(state.tension)]),
                   st, np.array([float(state.time)]))

    def row(self, i: int) -> LatticeState:
        """Lattice i as a :class:`LatticeState`."""
        st = self.statics
        if st is not None:
            v = {k: np.asarray(x)[i] for k, x in st.__dict__.items()}
            st = TendonStatics(
                angles=v["angles"].copy(), tension=float(v["tension"]), tendon_length=float(v["tendon_length"]),
                tendon_displacement=float(v["tendon_displacement"]), slack=bool(v["slack"]),
                saturated=bool(v["saturated"]), converged=bool(v["converged"]), residual=float(v["residual"]),
                length_residual=float(v["length_residual"]), iterations=int(v["iterations"]),
            )
        return LatticeState(
            temperature=self.temperature[i].copy(), melted=self.melted[i].copy(), axes=self.axes[i].copy(),
            angles=self.angles[i].copy(),
            reference=LatticeReference(tuple(int(a) for a in self.ref_axes[i]),
                                       tuple(float(b) for b in self.ref_bends[i])),
            tension=float(self.tension[i]), statics=st, time=float(self.time[i]),
        )


def initial_state(params: LatticeParams, reference: LatticeReference | None = None) -> LatticeState:
    """All zones solid at ambient, no tendon load, the given (default flat) reference."""
    return LatticeState(
        temperature=np.full(N_HEATERS, params.T_ambient),
        melted=np.zeros(N_HEATERS, dtype=bool),
        axes=np.zeros(N_SEGMENTS, dtype=np.int64),
        angles=np.zeros(N_SEGMENTS),
        reference=reference or LatticeReference(),
    )


def initial_batch_state(params: LatticeParams, n: int,
                        reference: LatticeReference | ReferenceBatch | None = None) -> LatticeBatchState:
    """:func:`initial_state` of n lattices (stacked params: fields of shape (n,))."""
    ra, rb = _ref_arrays(reference, (n,))
    return LatticeBatchState(
        temperature=np.broadcast_to(_col(np.asarray(params.T_ambient, dtype=float)), (n, N_HEATERS)).copy(),
        melted=np.zeros((n, N_HEATERS), dtype=bool), axes=np.zeros((n, N_SEGMENTS), dtype=np.int64),
        angles=np.zeros((n, N_SEGMENTS)), ref_axes=np.array(ra, dtype=np.int64), ref_bends=np.array(rb, dtype=float),
        tension=np.zeros(n), statics=None, time=np.zeros(n),
    )


def step(
    state: LatticeState, heater_power, tendon: float, dt: float, params: LatticeParams,
    mode: str = "displacement",
) -> LatticeState:
    """Advance the lattice by ``dt`` s: a pure function, the state is not modified.

    1. zone temperatures and phases (:func:`heater_step`) under ``heater_power`` (6,) ∈ [0, 1];
    2. a segment whose compliant axis changes (it solidified, or a second heater melted) first
       commits its bend into the reference (:func:`solidify`: the shape is kept exactly);
    3. new compliant axes (:func:`effective_axes`: locked segments stay solid);
    4. tendon statics on them, warm-started from the previous angles and tension:
       ``mode="displacement"``: ``tendon`` is the commanded displacement (mm, ≥ 0 pulls);
       ``mode="tension"``: ``tendon`` is the tension (N, ≥ 0).

    The batch of one of :func:`step_batch`.
    """
    u = np.asarray(heater_power, dtype=float)
    if u.shape != (N_HEATERS,):
        raise ValueError(f"heater_power must have shape (6,); got {u.shape}")
    new = step_batch(LatticeBatchState.of(state), u[None], np.array([float(tendon)]), dt, params, mode)
    return new.row(0)


def step_batch(
    state: LatticeBatchState, heater_power, tendon, dt: float, params: LatticeParams,
    mode: str = "displacement", *, engine: str = "numpy",
) -> LatticeBatchState:
    """:func:`step` of B lattices at once: ``heater_power`` (B, 6), ``tendon`` (B,); params
    plain or stacked (fields of shape (B,)). Each lattice commits its own bends, warm-starts
    its own statics and converges (or not, ``statics.converged``) on its own.

    ``engine``: ``"numpy"`` (default) is the reference implementation below; ``"numba"`` solves
    the statics with the compiled mirror in ``_fm_lattice_kernels`` (the ``fast`` extra; the
    two agree to 1e-9, ``tests/test_lattice_numba.py``); ``"auto"``: numba when installed."""
    engine = resolve_engine(engine)
    u, cmd = _checked_step_inputs(state.axes.shape[0], heater_power, tendon, dt, mode)
    return _step_core(state, u, cmd, dt, params, mode, engine)


def _checked_step_inputs(B: int, heater_power, tendon, dt: float, mode: str, *, values: bool = True
                         ) -> tuple[np.ndarray, np.ndarray]:
    """The heater powers (B, 6) and tendon commands (B,) of :func:`step_batch`, checked
    (``values=False``: the types and shapes only; the caller checks the values, as the numba
    kernel does, with :func:`_bad_step_inputs` for the message)."""
    if mode not in ("displacement", "tension"):
        raise ValueError(f"mode = {mode!r} must be 'displacement' or 'tension'")
    u = np.asarray(heater_power, dtype=float)
    cmd = np.asarray(tendon, dtype=float).reshape(-1)
    if u.shape != (B, N_HEATERS) or cmd.shape != (B,):
        raise ValueError(f"heater_power must have shape ({B}, 6) and tendon ({B},); got {u.shape}, {cmd.shape}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt!r} must be > 0 (s)")
    if values:
        if not ((u >= 0.0) & (u <= 1.0)).all():
            _bad_step_inputs(1, heater_power, tendon)
        if not np.isfinite(cmd).all() or (mode == "tension" and (cmd < 0.0).any()):
            _bad_step_inputs(2, heater_power, tendon)
    return u, cmd


def _bad_step_inputs(code: int, heater_power, tendon) -> None:
    """The ``ValueError`` of a failed value check of :func:`_checked_step_inputs` (1: power, 2: tendon)."""
    if code == 1:
        raise ValueError(f"power must lie in [0, 1] (fraction of full heater power); got {heater_power!r}")
    raise ValueError(f"tendon = {tendon!r} must be finite (and >= 0 N in tension mode)")


def _step_core(state: LatticeBatchState, u: np.ndarray, cmd: np.ndarray, dt: float, params: LatticeParams,
               mode: str, engine: str = "numpy") -> LatticeBatchState:
    """:func:`step_batch` on checked inputs.

    A lattice whose statics inputs did not change — no bend committed, the same compliant axes,
    the same command in the same mode, and a converged last solve — keeps its last solution
    (it is the equilibrium; a re-solve would stop at its warm start with 0 iterations): when
    every lattice is such, no solve runs at all, and when a quarter or more are, only the
    others are solved."""
    B = cmd.shape[0]
    T, melted = _heater_core(state.temperature, state.melted, u, dt, params)
    raw = _heater_axes_core(melted)
    ra, rb, angles = state.ref_axes, state.ref_bends, state.angles
    commit = (state.axes > 0) & (raw != state.axes)
    committed = bool(commit.any())
    if committed:
        ra, rb = _solidify_core(ra, rb, np.where(commit, state.axes, AXIS_SOLID), angles)
        angles = np.where(commit, 0.0, angles)
    axes = np.where((ra > 0) & (raw != ra), AXIS_SOLID, raw)
    c = _Consts.of(params)
    prev = state.statics
    n_same = 0
    if prev is not None and state.command is not None and state.mode == mode:
        eq = axes == state.axes
        same = eq[:, 0] & eq[:, 1] & eq[:, 2] & (cmd == state.command) & prev.converged
        if committed:
            same &= ~(commit[:, 0] | commit[:, 1] | commit[:, 2])
        n_same = int(np.count_nonzero(same))
    if n_same == B:
        st = TendonStatics(prev.angles, prev.tension, prev.tendon_length, prev.tendon_displacement, prev.slack,
                           prev.saturated, prev.converged, prev.residual, prev.length_residual,
                           np.zeros(B, dtype=np.int64))
    elif 4 * n_same >= B:
        rows = np.flatnonzero(~same)
        if engine == "numba":
            sub = _solve_rows_numba(axes[rows], ra[rows], rb[rows], angles[rows], state.tension[rows], cmd[rows],
                                    _const_rows(kernel_constants(params, B), rows), c.channel, mode)
        else:
            sub = _solve_rows(axes[rows], ra[rows], rb[rows], angles[rows], state.tension[rows], cmd[rows],
                              c.take(rows), mode)
        fields = {}
        for name in ("angles", "tension", "tendon_length", "tendon_displacement", "slack", "saturated",
                     "converged", "residual", "length_residual"):
            arr = getattr(prev, name).copy()
            arr[rows] = getattr(sub, name)
            fields[name] = arr
        it = np.zeros(B, dtype=np.int64)
        it[rows] = sub.iterations
        st = TendonStatics(**fields, iterations=it)
    elif engine == "numba":
        st = _solve_rows_numba(axes, ra, rb, angles, state.tension, cmd, kernel_constants(params, B), c.channel,
                               mode)
    else:
        st = _solve_rows(axes, ra, rb, angles, state.tension, cmd, c, mode)
    return LatticeBatchState(T, melted, axes, st.angles, ra, rb, st.tension, st, state.time + dt, cmd, mode)


def _solve_rows(axes, ref_axes, ref_bends, angles, tension, cmd, c: _Consts, mode: str) -> TendonStatics:
    """The statics of rows (B,) warm-started from their angles and tensions."""
    pb = _problem(axes, ref_axes, ref_bends, angles, c)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if mode == "displacement":
            t0 = np.where(tension > 0.0, tension, np.nan)
            out = _displacement_core(pb, cmd, t0, 1e-9, 1e-8, 60)
        else:
            out = _tension_core(pb, cmd, 1e-9, 100)
    return out.statics((N_EYELETS - 1) * _flat(c.a), (cmd.shape[0],))


# ----------------------------------------------------------------------------------------------
# the numba engine (``engine="numba"``; the kernels mirror the numpy code above)


def _numba_kernels():
    """The compiled kernels module (imports numba; ImportError naming the ``fast`` extra)."""
    return load_kernels("cj_envs.models._fm_lattice_kernels", "the lattice model")


_CONST_FIELDS = ("grid_pitch", "tendon_height", "joint_stiffness", "tendon_force_max", "silicone_memory",
                 "T_ambient", "T_full", "T_melt", "T_solidify", "tau_heat", "tau_cool")


def kernel_constants(params: LatticeParams, n: int) -> np.ndarray:
    """The params of n lattices as rows for the numba kernels, in the columns of
    ``_fm_lattice_kernels.CONST_NAMES``: ``(n, 11)`` for stacked params (fields of shape
    (n,)), ``(1, 11)`` (shared by every row) for plain ones. Pure numpy (no numba import)."""
    values = [getattr(params, name) for name in _CONST_FIELDS]
    if not any(isinstance(v, np.ndarray) for v in values):
        return np.array([values], dtype=float)
    cols = [np.broadcast_to(np.asarray(v, dtype=float).reshape(-1), (n,)) for v in values]
    return np.ascontiguousarray(np.column_stack(cols))


def _const_rows(consts: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Rows of per-lattice constants; shared constants (one row) as they are."""
    return consts[rows] if consts.shape[0] > 1 else consts


def _solve_rows_numba(axes, ref_axes, ref_bends, angles, tension, cmd, consts: np.ndarray, channel: bool,
                      mode: str) -> TendonStatics:
    """:func:`_solve_rows` on the numba engine (``consts`` from :func:`kernel_constants`)."""
    k = _numba_kernels()
    B = cmd.shape[0]
    if k.CONST_NAMES != _CONST_FIELDS:
        raise RuntimeError("the lattice kernels' constant layout does not match the model")
    out = (np.empty((B, N_SEGMENTS)), np.empty(B), np.empty(B), np.empty(B, dtype=bool), np.empty(B, dtype=bool),
           np.empty(B, dtype=bool), np.empty(B), np.empty(B), np.empty(B, dtype=np.int64))
    tension_mode = mode == "tension"
    k.solve_rows(tension_mode, bool(channel), consts, np.ascontiguousarray(axes, dtype=np.int64),
                 np.ascontiguousarray(ref_axes, dtype=np.int64), np.ascontiguousarray(ref_bends, dtype=float),
                 np.ascontiguousarray(angles, dtype=float), np.ascontiguousarray(tension, dtype=float),
                 np.ascontiguousarray(cmd, dtype=float), 1e-9, 1e-8, 100 if tension_mode else 60, *out)
    angles_o, tension_o, length, slack, saturated, converged, residual, lres, iters = out
    a = consts[:, 0] if consts.shape[0] == B else consts[0, 0]
    return TendonStatics(angles_o, tension_o, length, (N_EYELETS - 1) * a - length, slack, saturated, converged,
                         residual, lres, iters)
