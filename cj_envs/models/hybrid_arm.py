"""Statics of the shaft-driven rigid-flexible hybrid arm (system S).

Paper: ``papers/001_ff26a8cba1eccb38.txt`` (a rigid-flexible hybrid arm whose flexible segments
are bent by pulled flexible shafts and whose 3-DOF rigid wrist is driven by twisting shafts 1-3).
The paper's equations and its parameter table were lost in extraction; what follows implements
the model that ``shared/MODELS.md`` §S describes, with the paper's structure and numbers where
they survive and a documented default everywhere else.

Structure (default = the paper's dual-segment robot)
----------------------------------------------------
* A NiTi central backbone carries spacer disks every ``disk_spacing`` = 12.5 mm (the paper's
  0.4 spacing-to-radius rule with the 5 mm wiring radius). Disk 0 is the fixed base plate (the
  manipulator's mounting plate); disks 1..n move. Two segments of 5 disks each (n = 10, the
  paper's 11 optical markers = base + 10 disks); the backbone is 125 mm long.
* Overall length. The paper's dual arm is 140.75 mm long overall, its single-segment arm
  67.5 mm (from "0.9 mm = 1.33 %" and "0.6 mm = 0.89 %"); 10 and 5 units of 12.5 mm make 125 and
  62.5 mm. The paper's statements -- 12.5 mm between disks, 11 markers on the disks, 140.75 mm --
  cannot all hold for a backbone of equal arcs between the markers, and the surviving text does
  not say where the other 15.75 mm (5 mm) lie (disk thickness, a clamp below the first disk, an
  end cap). The model puts them in ``base_length``, a straight rigid stretch from the insertion
  carriage to the base plate (disk 0 at z = insertion + base_length): it makes the paper's
  lengths (``overall_length``) and changes no load and no shape, only where the arm sits.
  A param: 0 gives the previous model.
* Six shafts at the wiring radius. Paths 1, 2, 3 (distal segment, 0°, 120°, 240°) run through
  both segments and terminate at disk 10, where they also drive the wrist; paths 4, 5, 6
  (proximal segment, 60°, 300°, 180°) terminate at disk 5. Angles are measured in the disk
  frame from +x towards +y (the paper's Fig. 2 was lost). The paper's in-plane tests pull
  shafts 2 & 5 and 3 & 4: with this layout each pair lies opposite (120°/300°, 240°/60°) and
  the idle shafts mirror about the pair's plane, so both pairs bend the arm in one plane
  (MODELS.md's first layout, 5 and 6 at 180° and 300°, left the 2 & 5 test's disks up to
  3.1 mm off their best plane through the axis, gravity off).
* A rigid wrist on disk n: pitch joint at the distal disk's centre (axis = the disk frame's x),
  an 8 mm pitch link, a roll joint about the link, and two 10 mm jaws opening symmetrically.
* The whole arm rides on a linear insertion joint along the base z axis (0-60 mm).

World frame: the arm lies along +z, gravity acts along −y (the paper's test setup).

Model (piecewise constant curvature + statics, MODELS.md §S)
------------------------------------------------------------
Unit j (between disks j−1 and j) is a torsion-free circular arc of fixed length ℓ (inextensible
backbone) whose curvature vector ``u_j = (u_x, u_y)`` (rad/mm) is the backbone's rate of rotation
about the x and y axes of disk j−1's frame; its rotation vector is ``φ_j = ℓ u_j`` and the unit's
transform is ``R = exp(φ^)``, ``p = ℓ J_l(φ) e_z`` (``J_l`` the SO(3) left Jacobian) -- the
constant-curvature arc ``Rz(β) Ry(θ) Rz(−β)``, bending towards ``β = atan2(−u_x, u_y)`` by
``θ = ℓ|u|``. A bend towards +x has ``u_y > 0``.

Loads (all on the part distal to disk j−1 enter unit j's equation):

* shaft tensions: a shaft is straight between the holes of consecutive disks (the paper's
  Fig. 6); frictionless bearings (the paper's oil-impregnated bushings) pass only the force of
  its direction change ``T (d_{i+1} − d_i)`` at an intermediate disk i, and ``−T d_k`` at its
  termination disk k (``d_i`` the unit vector of the chord from disk i−1's hole to disk i's);
* gravity of the disks (at their centres) and of the backbone (each unit's mass lumped half on
  each of its end disks; the shafts' own weight is neglected, as in the paper);
* the wrist's weight at the midpoint of the (straight, rigid) wrist;
* a tip load (force, optionally with a couple) at the jaw tip, plus the weight of a payload
  held by the jaws (``payload_mass``).

Elastic moment of unit j: ``EI_j u_j`` with ``EI_j = E_b I_b + Σ E_s I_s`` over the shafts that
pass unit j -- each flexible shaft adds its own bending stiffness (the paper's "combined elastic
forces of shafts and spinal rods"). A flexible shaft is a wound wire, so its effective
``E_s I_s = f · E π d⁴/64`` with ``f = shaft_stiffness_factor`` = 0.3 (MODELS.md; 368 N·mm² per
shaft, against 2945 N·mm² of the Ø1.0 mm backbone).

The parallel-axis theorem. The paper computes the shafts' and backbone's equivalent stiffness
"using parallel axis theorem" (its equation was lost). Taken literally, each shaft at
distance d_s from the neutral axis adds its Steiner term ``E_s A_s d_s²``; for m ≥ 3 shafts evenly
spaced on the 5 mm circle Σ d_s² = m r²/2 whatever the bending direction, so the six shafts add
``6 · 193e3 · 0.283 · 12.5`` = 4.09e6 N·mm², 1390× the backbone's EI: the paper's 2 & 5
(6.96, 15.22 N) test would tilt no disk by more than 0.04° (31° with sliding shafts), where its
Figures 17-18 show the arm bent. The Steiner term needs the shaft to stretch on the outside of
the bend and shorten on the inside; a shaft that slides in its bearing (the paper's oil-
impregnated bushings, no friction) carries no such strain, so it bends about its own axis,
parallel to the backbone's -- the parallel-axis theorem with zero transfer term. The model uses
that (``shaft_steiner_fraction`` = 0); the fraction, a param and randomized in the ``wide``
preset, adds ``fraction · E_s A_s r²/2`` per shaft for shafts partly held by their bearings.

Equilibrium: the 2n equations are those of virtual work in the coordinates φ (equivalently,
the gradient of the total potential energy -- elastic + ``Σ T_s L_s`` + gravity − tip work, see
:func:`potential_energy`)::

    EI_j u_j = ω_a(φ_j) · M_{j−1} + v_a(φ_j) · F_{j−1},   a ∈ {x, y},           (*)

where ``F_{j−1}`` and ``M_{j−1}`` are the resultant force and moment (about disk j−1's centre,
in its frame) of every load distal to disk j−1, and ``(v_a, ω_a)`` is the twist of disk j's
frame per unit change of ``φ_{j,a}``. For a short unit (*) is the moment balance at the unit's
midpoint; it is the consistent (Ritz) form of the paper's per-unit moment balance.

A frictionless shaft crosses the cut between disks j−1 and j as one force ``−T d_j`` along its
chord there (its kink forces at the distal disks telescope), so the shafts' part of (*) for unit
j is ``T ∂L_j/∂φ_j`` and depends on φ_j alone; only the weights and the tip load need the
kinematic chain (see :class:`_PCCStatics`).

Solver
------
:func:`solve_statics_batch` solves N problems at once (per-problem params via
:func:`cj_envs.models._params.stack_params`); :func:`solve_statics` is its batch of one, so a
single env and a vector env compute the same shapes. Per problem, with its own convergence
mask: a quasi-Newton step with the estimated inverse Jacobian (the previous solve's when warm
started) is kept when it halves |r|, and the estimate gets Broyden's update (Sherman-Morrison,
on the inverse, so a step costs a matrix-vector product and no factorization); otherwise a
finite-difference Jacobian (all columns in one batched residual call) is inverted and its step
damped by a backtracking line search. A problem left unconverged gets MINPACK's hybrid method
on its own; non-convergence is reported (``converged``, ``residual``), never hidden, never NaN.

Two engines run this solve (``engine=`` of :func:`solve_statics` and :func:`solve_statics_batch`,
the envs' ``backend_kwargs={"engine": ...}``, whose default ``"auto"`` takes numba when it is
installed): ``"numpy"``, the reference written here, and ``"numba"``
(:mod:`cj_envs.models._hybrid_arm_kernels`, the ``fast`` extra), the same residual and the same
iteration compiled, one problem at a time (``threads=k``, numba only, default 1: a batch of at
least 256 problems is split over k threads, the same bits); MINPACK's fallback stays numpy. They agree to rounding
(1e-12 mm here, the same iteration counts: ``tests/test_hybrid_arm_numba.py``). Compiling the
kernel takes 25-45 s once (on these shared cores), then loads from numba's cache in ~1-3 s.

Cost (``python scripts/bench_hybrid_arm.py scaling``: warm-started steps of an env-like walk, two
equal segments, no gravity, tensions scaled by 10 / disks so that every arm bends about as far;
medians of 3 × 1 s; "1 problem" through :func:`solve_statics_batch`; numba on one thread; one
shared 2-core machine under heavy load (Pendulum-v1 stepped at a third of its quiet rate), so
read the ratios):

======  ==========  ===================  ==================  ==========  ==================  ==================
disks   numpy: 1    numpy: batch of      numpy: per problem  numba: 1    numba: batch of     numba: per problem
        (ms)        1024 (ms)            in batch (µs)       (ms)        1024 (ms)           in batch (µs)
======  ==========  ===================  ==================  ==========  ==================  ==================
5       1.40        34.0                 33.2                0.085       17.3                16.9
10      0.95        76.5                 74.7                0.075       27.7                27.1
20      0.98        177                  173                 0.081       58.4                57.0
30      1.01        354                  346                 0.089       92.7                90.5
40      1.08        804                  785                 0.102       160                 156
======  ==========  ===================  ==================  ==========  ==================  ==================

One numpy problem costs about the same at any size: numpy's per-call overhead (~150 small array
operations per residual, 4-5 residuals per solve), which the compiled kernel removes (13× at 10
disks; the envs' single step takes :func:`solve_statics`' own lean path, ~35 µs of CPU of which
~9 µs in the kernel). Measured in CPU time (``time.thread_time``, which the load does not enter)
a warm-started 10-disk solve in the kernel costs 8.5 µs: 2.2 µs fixed (the wrist, the first
residual, the frames) and 1.55 µs per iteration (one residual ~1 µs, the 20 × 20 quasi-Newton
algebra ~0.5 µs), ~4 iterations (3.6 in the envs, random actions; a fresh Jacobian in 3 % of
the steps). Per problem in a batch the cost grows faster than the iterations say: they fall
from 3.0 to 1.9 per solve from 5 to 40 disks, so per iteration numba's cost grows like n^1.3
and numpy's like n^1.7 (×24 per problem, n^1.5, over the table): every iteration's step and
rank-one Broyden update work on the dense 2n × 2n inverse-Jacobian estimate, O(n²) against O(n)
for the residual (one chain), and numpy's whole-batch arrays of those estimates (52 MB at 40
disks for 1024 problems, 3.3 MB at 10) outgrow the caches, where the kernel keeps one problem's
in L1. With gravity, a 40-disk arm (500 mm, ~1 N of disks) sags into a coiled shape where
warm-started steps stop converging and fall back, which costs ~25× more.

Bending and torsion: ``kinematics="cosserat"``
------------------------------------------------
:func:`solve_statics` and :func:`solve_statics_batch` take ``kinematics="pcc"`` (default, the
paper's model above) or ``"cosserat"``: the same arm as a Kirchhoff rod that also twists
(:mod:`cj_envs.models.hybrid_arm_cosserat`; GJ from ``backbone_E`` and ``backbone_poisson``, or
``backbone_GJ``), selected in the envs with ``backend_kwargs={"kinematics": "cosserat"}``.
PCC arcs cannot twist, so they behave as if torsion were infinitely stiff. Tip of the dual arm
with its wrist (backbone + wrist, 143 mm), Cosserat − PCC over 200 env-like actuations (motor
tensions uniform in 2-50 N, the reach envs' range, through the guide tubes below; wrist pitch
±90°, roll ±180°; ``scripts/bench_hybrid_arm_cosserat.py``, seed 0)::

    loads                 median / p95 / max (% of 143 mm)      twist median / max
    gravity off           0.47 / 0.83 / 1.02 mm (0.33/0.58/0.71)   0° / 0°
    gravity on            1.73 / 6.66 / 9.12 mm (1.2/4.7/6.4)      2.2° / 7.1°
    gravity + 20 g tip    4.04 / 18.5 / 35.0 mm (2.8/13.0/24)      6.3° / 24.5°

With torsion made rigid (GJ × 1e6) the Cosserat tip stays within 0.49 / 0.82 / 1.28 mm
(median / p95 / max) of PCC in all three cases: that remainder is the curvature varying within
a 12.5 mm unit. PCC is good enough (< 1 % of the length) when nothing twists the backbone:
gravity along the arm's axis, bends in the vertical plane, tip loads in the bending plane.
Lying horizontally and bent sideways, gravity twists the backbone and the arm sags up to 6 %
(24 % with 20 g) more than PCC says: use the Cosserat model there. Cost in the same run: a cold
solve 4.0× the PCC one, a warm-started walk 3.6×, a batched solve (N = 200) 6.5× per problem.

The guide tubes (motor to base)
-------------------------------
Tensions are set and measured at the motors; each shaft reaches the arm's base through a shaped
guide tube. The paper converts 10 → 6.96 N and 50 → 15.22 N (ratios 0.70 and 0.30): friction
that grows with the tension. :func:`transmitted_tension` integrates a capstan with
``μ(T) = μ (1 + (T/T_ref)^p)`` along the wrap; with the wrap π/2 (assumed) and p = 1.5, μ = 0.1135
and T_ref = 8.16 N reproduce both points. A linear growth (p = 1) cannot (its fit needs a gain
above 1 at low tension); p = 2 fits too but caps the base tension at 16.6 N, below the 17 N the
paper pulls in a test; p = 1.5 caps it at 17.95 N. μ stays the ``friction`` randomization
group; ``guide_tube_tension_ref`` and ``guide_tube_growth_exponent`` are params (presets vary them).

Rest shape and the backbone's size
----------------------------------
The paper's parameter table was lost and its text gives no backbone diameter. With Ø1.0 mm
(the default, an assumption) the dual arm at the 2 N pretension droops 17.6 mm at the distal
disk (14 % of the backbone) under gravity along −y; with Ø1.25 mm, 2.4× stiffer, 9.6 mm.
The load tests bound the size from above: the single-segment arm's 6.81 % error at 200 g
(4.6 mm of 67.5 mm) needs a deflection at least about that large; Ø1.0 mm gives 29 mm, Ø2.0 mm
only 3.3 mm (less than the error). ``backbone_diameter`` is drawn by both presets (×0.95-1.1,
×0.9-1.25).

What the model reproduces from the paper
----------------------------------------
(``tests/test_hybrid_arm_paper.py`` checks each row.)

=============================================  =========================  ==========================
quantity                                       paper                      model (before → now)
=============================================  =========================  ==========================
dual arm: disks, markers, spacing              10 disks, 11 markers,      same
                                               12.5 mm
dual arm: overall length                       140.75 mm                  125 → 140.75 mm
single-segment arm: length                     ≈ 67.5 mm (0.9 mm =        62.5 (1.44 %, 0.96 %) →
                                               1.33 %, 0.6 mm = 0.89 %)   67.5 mm (1.33 %, 0.89 %)
guide tube: motor 10 N → base                  6.96 N                     8.55 → 6.96 N
guide tube: motor 50 N → base                  15.22 N                    42.73 → 15.22 N
largest base traction in the tests             17 N                       reachable (cap 17.95 N)
in-plane pairs 2 & 5, 3 & 4 (gravity off)      in one plane               2 & 5: 3.1 mm off → 0 mm
shafts' parallel-axis term (sliding shafts)    "parallel axis theorem"    own axes only (fraction 0);
                                                                          full term: unbendable
200 g on the single arm: error 6.81 % of L     deflection ≳ 4.6 mm        29 mm (Ø1.0 mm backbone)
=============================================  =========================  ==========================

Units: mm, N, N·mm, rad, MPa (= N/mm²); masses in g (weight = m · 1e-3 · g_accel N).
Pure numpy/scipy, deterministic, no RNG and no gymnasium import.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from scipy import optimize

from cj_envs.models._engines import ENGINES, check_threads, load_kernels, parallel_chunks, resolve_engine
from cj_envs.models._params import param, param_info, validate_params

__all__ = [
    "HybridArmParams",
    "HybridArmState",
    "HybridArmStateBatch",
    "solve_statics",
    "KINEMATICS",
    "solve_statics_batch",
    "equilibrium_residual",
    "potential_energy",
    "forward_kinematics",
    "wrist_kinematics",
    "dh_transform",
    "arc_transform",
    "backbone_points",
    "transmitted_tension",
    "DEFAULT_TOL",
    "ENGINES",
    "resolve_engine",
]

DEFAULT_TOL = 1e-6
"""Default solver tolerance: max |residual of (*)| in N·mm (moments are O(10-300) N·mm)."""

_FD_STEP = 1e-7  # rad: finite-difference step of the Newton Jacobian (φ are O(0.01-0.5) rad)
_MAX_STEP = 0.5  # rad: a Newton step changes no unit's rotation vector by more than this


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only array: the derived arrays of the immutable params are shared, not copied."""
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True)
class HybridArmParams:
    """Geometry, materials and masses of the hybrid arm. Defaults: MODELS.md §S (paper values
    where the paper gives them; every other default is an assumption stated in its doc).

    ``HybridArmParams()`` is the dual-segment robot with its wrist;
    :meth:`single_segment` is the paper's first prototype (5 disks, shafts 4-6, no wrist).
    """

    RANDOMIZATION_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "friction": ("guide_tube_mu",),
        "modulus": ("backbone_E", "shaft_E"),
        "mass": ("disk_mass", "wrist_mass", "backbone_density"),
        # the backbone's torsional stiffness GJ = E/(2(1+ν))·J moves with ν apart from the modulus
        # (the "modulus" factor moves GJ through backbone_E); Cosserat kinematics only
        "torsion": ("backbone_poisson",),
    }

    # --- geometry -------------------------------------------------------------------------
    disks_per_segment: tuple[int, ...] = param(
        (5, 5),
        "-",
        "moving spacer disks per flexible segment, base to tip (paper: 10 disks, 2 segments)",
        low=1,
    )
    disk_spacing: float = param(12.5, "mm", "backbone arc length between disks (paper: 12.5)", positive=True)
    wiring_radius: float = param(5.0, "mm", "radius of the shaft holes (paper: 5)", positive=True)
    shaft_labels: tuple[int, ...] = param(
        (1, 2, 3, 4, 5, 6), "-", "the paper's shaft/motor numbers, in the order of `tensions`", low=1
    )
    shaft_angles: tuple[float, ...] = param(
        (0.0, 120.0, 240.0, 60.0, 300.0, 180.0),
        "deg",
        "angular position of each shaft's hole, from the disk x axis towards y (assumption; puts the "
        "paper's in-plane pairs 2 & 5 and 3 & 4 opposite each other)",
    )
    shaft_end_segments: tuple[int, ...] = param(
        (2, 2, 2, 1, 1, 1), "-", "segment (1 = proximal) at whose last disk each shaft terminates", low=1
    )
    disk_diameter: float = param(14.0, "mm", "spacer disk diameter (assumption; drawing only)", positive=True)
    disk_thickness: float = param(2.0, "mm", "spacer disk thickness (assumption; drawing only)", positive=True)
    base_length: float = param(
        15.75, "mm", "straight, rigid stretch from the insertion carriage to the base plate (disk 0): the "
        "paper's overall length minus n x disk_spacing (dual arm: 140.75 - 125; single: 67.5 - 62.5)", low=0.0,
    )

    # --- materials --------------------------------------------------------------------------
    backbone_E: float = param(60e3, "MPa", "NiTi backbone Young's modulus (assumption)", positive=True)
    backbone_diameter: float = param(1.0, "mm", "NiTi backbone diameter (assumption)", positive=True)
    backbone_density: float = param(6.45e-3, "g/mm^3", "NiTi density (handbook value)", positive=True)
    backbone_poisson: float = param(
        0.33, "-", "NiTi backbone Poisson's ratio, G = E / (2 (1 + ν)) (assumption; Cosserat kinematics only)",
        low=0.0, high=0.5,
    )
    backbone_GJ: float | None = param(
        None, "N·mm^2", "backbone torsional stiffness; None: G π d⁴/32 from backbone_E and backbone_poisson "
        "(Cosserat kinematics only; the paper gives none)", positive=True,
    )
    shaft_E: float = param(193e3, "MPa", "304 steel modulus of the shaft wire (assumption)", positive=True)
    shaft_diameter: float = param(0.6, "mm", "effective flexible-shaft diameter (assumption)", positive=True)
    shaft_stiffness_factor: float = param(
        0.3, "-", "effective EI of a wound flexible shaft / EI of a solid rod, about its own axis (assumption)",
        low=0.0,
    )
    shaft_steiner_fraction: float = param(
        0.0, "-", "fraction of the parallel-axis (Steiner) term E_s A_s d^2 the shafts add: 0 = shafts slide "
        "freely in their bearings (default), 1 = bonded to the disks (an unbendable arm)", low=0.0, high=1.0,
    )

    # --- masses -----------------------------------------------------------------------------
    disk_mass: float = param(2.4, "g", "mass of one 304 steel spacer disk with bearings (assumption)", low=0.0)
    wrist_mass: float = param(3.0, "g", "mass of the rigid wrist and jaws (assumption)", low=0.0)
    payload_mass: float = param(
        0.0, "g", "mass held at the jaw tip: its weight is a tip load along -y (paper: 1-200 g)", low=0.0
    )
    gravity_accel: float = param(9.81, "m/s^2", "gravitational acceleration (along -y)", low=0.0)

    # --- rigid wrist --------------------------------------------------------------------------
    pitch_link_length: float = param(8.0, "mm", "pitch joint to roll/jaw joint (MODELS.md)", low=0.0)
    jaw_length: float = param(10.0, "mm", "jaw joint to jaw tip (MODELS.md)", low=0.0)
    pitch_limit: float = param(math.pi / 2, "rad", "|pitch| limit (MODELS.md: ±90°)", low=0.0, high=math.pi)
    roll_limit: float = param(math.pi, "rad", "|roll| limit (MODELS.md: ±180°)", low=0.0, high=math.pi)
    grip_max: float = param(math.pi / 3, "rad", "largest jaw opening (MODELS.md: 60°)", low=0.0, high=math.pi)

    # --- insertion and actuation ----------------------------------------------------------------
    insertion_max: float = param(60.0, "mm", "stroke of the linear insertion joint (MODELS.md)", low=0.0)
    pretension: float = param(2.0, "N", "tension kept on idle shafts (paper: 2 N)", low=0.0)
    guide_tube_mu: float = param(
        0.11347, "-", "friction coefficient of a shaft in its shaped guide tube at low tension (fitted with "
        "the two below to the paper's 10 -> 6.96 N and 50 -> 15.22 N)", low=0.0
    )
    guide_tube_wrap: float = param(
        math.pi / 2, "rad", "total bend of a shaped guide tube, motor to base (assumption)", low=0.0
    )
    guide_tube_tension_ref: float = param(
        8.161, "N", "tension at which the guide tube's friction coefficient has doubled (fitted)", positive=True
    )
    guide_tube_growth_exponent: float = param(
        1.5, "-", "friction growth mu(T) = mu (1 + (T / T_ref)^p): the exponent p (assumption; p = 2 would cap "
        "the base tension at 16.6 N, below the paper's 17 N test)", positive=True
    )

    def __post_init__(self) -> None:
        validate_params(self)
        name = type(self).__name__
        m = len(self.shaft_angles)
        for field in ("shaft_labels", "shaft_end_segments"):
            if len(getattr(self, field)) != m:
                raise ValueError(f"{name}.{field} has {len(getattr(self, field))} entries but shaft_angles has {m}")
        if m == 0:
            raise ValueError(f"{name}.shaft_angles is empty: the arm needs at least one shaft")
        if any(not isinstance(k, int) for k in self.disks_per_segment):
            raise ValueError(f"{name}.disks_per_segment = {self.disks_per_segment!r} must hold integers")
        n_seg = len(self.disks_per_segment)
        if n_seg == 0:
            raise ValueError(f"{name}.disks_per_segment is empty")
        bad = [k for k in self.shaft_end_segments if not isinstance(k, int) or not 1 <= k <= n_seg]
        if bad:
            raise ValueError(f"{name}.shaft_end_segments = {self.shaft_end_segments!r}: segments are 1..{n_seg}")

    @classmethod
    def single_segment(cls, **overrides: Any) -> HybridArmParams:
        """The paper's first prototype: one segment of 5 disks, 3 shafts (its paths 4, 5, 6, at
        60°, 300°, 180° as on the dual arm's proximal disks), no rigid wrist (the tip frame is the
        distal disk's frame), 67.5 mm long (the length the paper's "0.9 mm = 1.33 %" and
        "0.6 mm = 0.89 %" imply): ``base_length`` 5 mm + 5 × 12.5 mm."""
        values: dict[str, Any] = {
            "disks_per_segment": (5,),
            "shaft_labels": (4, 5, 6),
            "shaft_angles": (60.0, 300.0, 180.0),
            "shaft_end_segments": (1, 1, 1),
            "base_length": 5.0,
            "pitch_link_length": 0.0,
            "jaw_length": 0.0,
            "wrist_mass": 0.0,
        }
        values.update(overrides)
        return cls(**values)

    def with_batched_fields(self, **fields: Any) -> HybridArmParams:
        """These params with the given scalar fields replaced by arrays of shape (N,): the batched
        params of N problems that differ in those fields only (the form of
        :func:`cj_envs.models._params.stack_params`, built from arrays the caller keeps up to
        date, e.g. a vector env writing the rows of the envs it resets). Values are checked
        against the fields' declared ranges."""
        infos = param_info(self)
        obj = object.__new__(type(self))
        for f in dataclasses.fields(self):
            object.__setattr__(obj, f.name, getattr(self, f.name))
        for name, value in fields.items():
            if name not in infos or not isinstance(getattr(self, name), (int, float)):
                raise ValueError(f"{type(self).__name__}.{name} is not a scalar field")
            v = np.asarray(value, dtype=float)
            info = infos[name]
            bad = ~np.isfinite(v) | (v < info.low) | (v > info.high) | ((v <= 0) if info.positive else False)
            if v.ndim != 1 or np.any(bad):
                raise ValueError(f"{type(self).__name__}.{name}: need a 1-D array of admissible values "
                                 f"({info.unit}, [{info.low}, {info.high}]), got {value!r}")
            object.__setattr__(obj, name, v)
        return obj

    # --- derived quantities (cached per instance; the dataclass is immutable) -------------------
    @property
    def n_units(self) -> int:
        """Number of moving disks = number of constant-curvature units."""
        return int(sum(self.disks_per_segment))

    @property
    def n_shafts(self) -> int:
        return len(self.shaft_angles)

    @property
    def backbone_length(self) -> float:
        """mm."""
        return self.n_units * self.disk_spacing

    @property
    def overall_length(self) -> float:
        """Insertion carriage to the distal disk, mm: ``base_length`` + the backbone (the paper's
        "overall length", 140.75 mm for the dual arm)."""
        return self.base_length + self.backbone_length

    @property
    def wrist_length(self) -> float:
        """Pitch joint to closed jaw tip, mm."""
        return self.pitch_link_length + self.jaw_length

    @property
    def has_wrist(self) -> bool:
        return self.wrist_length > 0.0

    @functools.cached_property
    def segment_end_disks(self) -> np.ndarray:
        """Index of the last disk of each segment (disk 0 is the base)."""
        return _frozen(np.cumsum(self.disks_per_segment).astype(int))

    @functools.cached_property
    def shaft_end_disks(self) -> np.ndarray:
        """Disk index at which each shaft terminates, shape (m,)."""
        return _frozen(self.segment_end_disks[np.asarray(self.shaft_end_segments) - 1])

    @functools.cached_property
    def shaft_in_unit(self) -> np.ndarray:
        """Bool (m, n): shaft s runs through unit j (units numbered 1..n → column j−1)."""
        units = np.arange(1, self.n_units + 1)
        return _frozen(units[None, :] <= self.shaft_end_disks[:, None])

    # The derived quantities below also evaluate on the batched params of
    # ``cj_envs.models._params.stack_params`` (scalar fields → arrays of shape (N,)): they are
    # numpy expressions that put the batch axis first, ``(N, n)`` for ``unit_EI`` and so on.
    @functools.cached_property
    def backbone_EI(self) -> float:
        """E_b I_b, N·mm² (an (N,) array for batched params)."""
        return self.backbone_E * math.pi * self.backbone_diameter**4 / 64.0

    @functools.cached_property
    def shaft_EI(self) -> float:
        """Effective E_s I_s of one flexible shaft, N·mm² (an (N,) array for batched params)."""
        return self.shaft_stiffness_factor * self.shaft_E * math.pi * self.shaft_diameter**4 / 64.0

    @functools.cached_property
    def shaft_steiner_EI(self) -> float:
        """The parallel-axis term of one shaft, ``E_s A_s r²/2`` N·mm² (its mean over bending
        directions: Σ_s d_s² = m r²/2 for m ≥ 3 shafts evenly spaced round the wiring circle, the
        paper's layouts), before ``shaft_steiner_fraction``; an (N,) array for batched params."""
        return self.shaft_E * math.pi * self.shaft_diameter**2 / 4.0 * self.wiring_radius**2 / 2.0

    @functools.cached_property
    def unit_EI(self) -> np.ndarray:
        """Bending stiffness of each unit, backbone + the shafts that pass it, N·mm², shape (n,)
        ((N, n) for batched params): ``E_b I_b + Σ_s (E_s I_s + f_St · E_s A_s r²/2)``."""
        shafts = self.shaft_in_unit.sum(axis=0)
        per_shaft = np.asarray(self.shaft_EI) + np.asarray(self.shaft_steiner_fraction * self.shaft_steiner_EI)
        return _frozen(np.asarray(self.backbone_EI)[..., None] + per_shaft[..., None] * shafts)

    @functools.cached_property
    def shaft_directions(self) -> np.ndarray:
        """(cos, sin) of each shaft's angular position, shape (m, 2)."""
        a = np.deg2rad(np.asarray(self.shaft_angles, dtype=float))
        return _frozen(np.stack([np.cos(a), np.sin(a)], axis=-1))

    @functools.cached_property
    def hole_offsets(self) -> np.ndarray:
        """Shaft hole positions in a disk's own frame, mm, shape (m, 3) ((N, m, 3) batched)."""
        cs = self.shaft_directions
        unit = np.concatenate([cs, np.zeros((len(cs), 1))], axis=-1)
        return _frozen(np.asarray(self.wiring_radius, dtype=float)[..., None, None] * unit)

    @functools.cached_property
    def disk_point_masses(self) -> np.ndarray:
        """Lumped mass at each disk centre (disk + half of each adjacent backbone unit), g, (n+1,)
        ((N, n+1) batched). The base plate's (index 0) is fixed, so it never matters."""
        unit_mass = self.backbone_density * math.pi * self.backbone_diameter**2 / 4.0 * self.disk_spacing
        share = np.ones(self.n_units + 1)
        share[0] = share[-1] = 0.5  # the end disks carry half a unit each
        disk = np.asarray(self.disk_mass, dtype=float)[..., None]
        return _frozen(disk + np.asarray(unit_mass, dtype=float)[..., None] * share)

    def check_wrist(self, pitch: float, roll: float, grip: float) -> None:
        """Raise ValueError when a wrist coordinate is outside its limit."""
        for name, value, low, high in (
            ("pitch", pitch, -self.pitch_limit, self.pitch_limit),
            ("roll", roll, -self.roll_limit, self.roll_limit),
            ("grip", grip, 0.0, self.grip_max),
        ):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"wrist {name} = {value!r} is not finite (rad)")
            if np.any(np.asarray(value) < low - 1e-12) or np.any(np.asarray(value) > high + 1e-12):
                raise ValueError(f"wrist {name} = {value!r} rad is outside its limits [{low:.4g}, {high:.4g}]")


# =============================================================================================
# kinematics (closed form, batched over leading axes)
# =============================================================================================


# Taylor coefficients in t = θ² of S, A, B, A1, B1 (rows), lowest order first
_ARC_SERIES = np.array([
    [1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880],
    [0.5, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800],
    [1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800],
    [-1 / 12, 1 / 180, -1 / 6720, 1 / 453600, -1 / 47900160],
    [-1 / 60, 1 / 1260, -1 / 60480, 1 / 4989600, -1 / 622702080],
])


def _arc_coefficients(theta_sq: np.ndarray) -> tuple[np.ndarray, ...]:
    """S = sinθ/θ, A = (1−cosθ)/θ², B = (θ−sinθ)/θ³ and A1 = A'(θ)/θ, B1 = B'(θ)/θ as functions
    of t = θ², with Taylor series (Horner in t, the five evaluated as one stacked array) below
    θ = 0.25 rad, where the closed forms lose digits; the first neglected terms there are
    < 1e-14 relative."""
    t = np.asarray(theta_sq, dtype=float)
    small = t < 0.0625
    some_small = small.any()
    if some_small:
        coef = _ARC_SERIES.reshape((5, 5) + (1,) * t.ndim)
        series = coef[:, 4] * t
        for k in (3, 2, 1):
            series = (coef[:, k] + series) * t
        series = coef[:, 0] + series
        if small.all():
            return tuple(series)
    th = np.sqrt(np.where(small, 1.0, t)) if some_small else np.sqrt(t)  # dummy 1.0 where the series is used
    s, c = np.sin(th), np.cos(th)
    th2 = th * th
    th4 = th2 * th2
    closed = np.stack([s / th, (1 - c) / th2, (th - s) / (th2 * th), (th * s - 2 + 2 * c) / th4,
                       ((1 - c) * th - 3 * th + 3 * s) / (th4 * th)])
    return tuple(np.where(small, series, closed) if some_small else closed)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (np.cross is several times slower on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _arc(phi: np.ndarray, length: float, twists: bool = False) -> tuple[np.ndarray, ...]:
    """Rotation (..., 3, 3) and end point (..., 3) of an arc of ``length`` mm with rotation vector
    ``phi`` (..., 2) rad; with ``twists``, also the twists ω and v (..., 2, 3) of the end frame
    per unit change of φ_x and φ_y, in the start frame: a point rigidly attached to the end frame
    moves by ``δx = (ω_a × x + v_a) δφ_a``, with ``ω_a = J_l(φ) e_a`` and
    ``v_a = ∂p/∂φ_a − ω_a × p``."""
    px, py = phi[..., 0], phi[..., 1]
    t = px * px + py * py
    S, A, B, A1, B1 = _arc_coefficients(t)
    R = np.empty(phi.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - A * py * py
    R[..., 0, 1] = A * px * py
    R[..., 0, 2] = S * py
    R[..., 1, 0] = A * px * py
    R[..., 1, 1] = 1 - A * px * px
    R[..., 1, 2] = -S * px
    R[..., 2, 0] = -S * py
    R[..., 2, 1] = S * px
    R[..., 2, 2] = 1 - A * t
    p = np.empty(phi.shape[:-1] + (3,))
    p[..., 0] = length * A * py
    p[..., 1] = -length * A * px
    p[..., 2] = length * (1 - B * t)
    if not twists:
        return R, p
    # ω_a = J_l(φ) e_a with J_l = I + A φ^ + B φ^²
    omega = np.empty(phi.shape[:-1] + (2, 3))
    omega[..., 0, 0] = 1 - B * py * py
    omega[..., 0, 1] = B * px * py
    omega[..., 0, 2] = -A * py
    omega[..., 1, 0] = B * px * py
    omega[..., 1, 1] = 1 - B * px * px
    omega[..., 1, 2] = A * px
    dp = np.empty(phi.shape[:-1] + (2, 3))
    dz = -length * (B1 * t + 2 * B)
    dp[..., 0, 0] = length * A1 * px * py
    dp[..., 0, 1] = -length * (A + A1 * px * px)
    dp[..., 0, 2] = dz * px
    dp[..., 1, 0] = length * (A + A1 * py * py)
    dp[..., 1, 1] = -length * A1 * px * py
    dp[..., 1, 2] = dz * py
    v = dp - _cross(omega, p[..., None, :])
    return R, p, omega, v


def arc_transform(rotation_vector: Any, length: float) -> np.ndarray:
    """Homogeneous transform (..., 4, 4) of a torsion-free constant-curvature arc of ``length`` mm
    whose start frame has z along the backbone; ``rotation_vector`` (..., 2) = ℓ·(u_x, u_y), rad.

    ``R = exp(φ^)`` (Rodrigues), ``p = ℓ J_l(φ) e_z = ℓ (A φ_y, −A φ_x, 1 − B θ²)``: the classic
    ``p = r (1−cosθ) (cosβ, sinβ), r sinθ`` with ``R = Rz(β) Ry(θ) Rz(−β)``, without a 1/θ.
    """
    phi = np.asarray(rotation_vector, dtype=float)
    R, p = _arc(phi, length)
    T = np.zeros(phi.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def dh_transform(theta: Any, d: Any, a: Any, alpha: Any) -> np.ndarray:
    """Standard Denavit-Hartenberg link transform ``Rz(θ) Tz(d) Tx(a) Rx(α)``, batched, (..., 4, 4)."""
    theta, d, a, alpha = (np.asarray(x, dtype=float) for x in (theta, d, a, alpha))
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    T = np.zeros(np.broadcast_shapes(theta.shape, d.shape, a.shape, alpha.shape) + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
    T[..., 3, 3] = 1.0
    return T


# Fixed rotations of the wrist chain. _WRIST_BASE turns the distal disk frame D into D-H frame 0
# (z0 = pitch axis = x_D, x0 = z_D); _TIP_ALIGN turns the jaw-bisector D-H frame into the tip
# frame, whose z is the approach direction (so a straight wrist has the tip frame = D moved
# along z_D by the wrist length).
_WRIST_BASE = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
_TIP_ALIGN = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
_TIP_ROT = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) @ _TIP_ALIGN[:3, :3]  # Rz(π/2), aligned
_TIP_ROT_C = np.ascontiguousarray(_TIP_ROT)  # (the numba kernel's copy)


def wrist_kinematics(
    distal_frame: Any, params: HybridArmParams, pitch: Any = 0.0, roll: Any = 0.0, grip: Any = 0.0
) -> dict[str, np.ndarray]:
    """D-H chain of the rigid wrist on the distal disk frame (..., 4, 4); angles in rad.

    =====  ===============  ======  =======  =====
    link   θ                d (mm)  a (mm)   α
    =====  ===============  ======  =======  =====
    pitch  q_pitch + π/2    0       0        π/2
    roll   q_roll           L_p     0        π/2
    jaw k  π/2 ± grip/2     0       L_j      0
    =====  ===============  ======  =======  =====

    applied after the fixed rotation that puts z0 on the disk's x axis. Positive pitch turns the
    jaw from the disk's +z towards its −y; roll turns about the pitch link; at zero roll the jaw
    axis is parallel to the pitch axis. Returns ``pitch_frame``, ``roll_frame`` (D-H frames 1
    and 2), ``tip_frame`` (origin between the jaw tips, z = approach direction, x = −(jaw axis)),
    ``jaw_points`` (..., 2, 3) and ``wrist_centroid`` (..., 3), the wrist's centre of mass.
    """
    D = np.asarray(distal_frame, dtype=float)
    pitch, roll, grip = (np.asarray(x, dtype=float) for x in (pitch, roll, grip))
    T0 = D @ _WRIST_BASE
    T1 = T0 @ dh_transform(pitch + np.pi / 2, 0.0, 0.0, np.pi / 2)
    T2 = T1 @ dh_transform(roll, params.pitch_link_length, 0.0, np.pi / 2)
    half = grip / 2.0
    # the jaw links dh(π/2 ± grip/2, 0, L_j, 0) and the tip link dh(π/2, 0, L_j cos(grip/2), 0):
    # their origins are offsets along x2 and y2, so they need no 4×4 products
    R2, p2 = T2[..., :3, :3], T2[..., :3, 3]
    along = (np.asarray(params.jaw_length) * np.cos(half))[..., None] * R2[..., :, 1]
    across = (np.asarray(params.jaw_length) * np.sin(half))[..., None] * R2[..., :, 0]
    tip = np.zeros(np.broadcast_shapes(T2.shape, (4, 4)))
    tip[..., :3, :3] = R2 @ _TIP_ROT
    tip[..., :3, 3] = p2 + along
    tip[..., 3, 3] = 1.0
    jaws = np.stack([p2 + along - across, p2 + along + across], axis=-2)
    centroid = T1[..., :3, 3] + 0.5 * np.asarray(params.wrist_length)[..., None] * T1[..., :3, 2]
    return {
        "pitch_frame": T1,
        "roll_frame": T2,
        "tip_frame": tip,
        "jaw_points": jaws,
        "wrist_centroid": centroid,
    }


def _chain(
    phi: np.ndarray, params: HybridArmParams, insertion: Any = 0.0, twists: bool = False
) -> tuple[np.ndarray, ...]:
    """Disk rotations (..., n+1, 3, 3) and centres (..., n+1, 3) for unit rotation vectors
    φ (..., n, 2) rad; with ``twists`` also each unit's (ω, v) (..., n, 2, 3) in its own base frame."""
    arc = _arc(phi, params.disk_spacing, twists)
    R_unit, p_unit = arc[0], arc[1]
    lead = phi.shape[:-2]
    n = params.n_units
    R = np.empty(lead + (n + 1, 3, 3))
    p = np.empty(lead + (n + 1, 3))
    R[..., 0, :, :] = np.eye(3)
    p[..., 0, :] = 0.0
    p[..., 0, 2] = insertion + np.asarray(params.base_length)
    for j in range(n):
        p[..., j + 1, :] = p[..., j, :] + (R[..., j, :, :] @ p_unit[..., j, :, None])[..., 0]
        R[..., j + 1, :, :] = R[..., j, :, :] @ R_unit[..., j, :, :]
    return (R, p) + arc[2:]


def _to_frames(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def _check_curvatures(curvatures: Any, params: HybridArmParams) -> np.ndarray:
    u = np.asarray(curvatures, dtype=float)
    if u.shape[-2:] != (params.n_units, 2):
        raise ValueError(f"curvatures must have shape (..., {params.n_units}, 2) in rad/mm, got {u.shape}")
    return u


def forward_kinematics(
    curvatures: Any,
    params: HybridArmParams,
    *,
    insertion: Any = 0.0,
    wrist: Sequence[float] = (0.0, 0.0, 0.0),
) -> dict[str, np.ndarray]:
    """Disk frames (..., n+1, 4, 4) and wrist frames for unit curvatures (..., n, 2) in rad/mm.

    Disk 0 is the base plate, translated along the base z axis by ``insertion`` (mm);
    ``wrist = (pitch, roll, grip)`` in rad. See :func:`wrist_kinematics` for the other keys.
    """
    u = _check_curvatures(curvatures, params)
    frames = _to_frames(*_chain(u * params.disk_spacing, params, insertion))
    out = wrist_kinematics(frames[..., -1, :, :], params, *wrist)
    out["disk_frames"] = frames
    return out


def backbone_points(
    curvatures: Any, params: HybridArmParams, *, insertion: float = 0.0, samples_per_unit: int = 8
) -> np.ndarray:
    """Points on the backbone (n·samples + 1, 3), mm, sampling each arc at equal arc length."""
    u = _check_curvatures(curvatures, params)
    if u.ndim != 2:
        raise ValueError("backbone_points takes the curvatures of one shape, (n, 2)")
    R, p = _chain(u * params.disk_spacing, params, insertion)
    s = np.arange(samples_per_unit) / samples_per_unit * params.disk_spacing  # (k,)
    _, local = _arc(u[:, None, :] * s[None, :, None], 1.0)  # unit length, scaled by s below
    local = local * s[None, :, None]
    world = np.einsum("nij,nkj->nki", R[:-1], local) + p[:-1, None, :]
    return np.concatenate([world.reshape(-1, 3), p[-1:]], axis=0)


def transmitted_tension(motor_tension: Any, params: HybridArmParams) -> np.ndarray:
    """Tension at the arm's base (N) for a tension pulled at the motor (N), through the shaped
    guide tube: a capstan whose friction coefficient grows with the tension,

        dT/dθ = −μ (1 + (T/T_ref)^p) T   over the wrap θ = 0 … ``guide_tube_wrap``,

    which integrates to ``y_b / (1 + y_b) = e^{−p μ θ} · y_m / (1 + y_m)`` with ``y = (T/T_ref)^p``:

        T_base = T_ref · [Q y_m / (1 + (1 − Q) y_m)]^{1/p},   Q = e^{−p μ θ}.

    Monotone in the motor tension, never more than it, less for more friction, the identity at
    μ = 0, the plain capstan ``e^{−μθ}`` for T ≪ T_ref. The defaults reproduce the paper's two
    conversions, 10 → 6.96 N and 50 → 15.22 N (§ dual-segment experiments), which no constant
    factor gives (``exp(−0.1·π/2)`` gave 8.55 and 42.73 N): the base tension saturates (at
    ``T_ref (Q/(1−Q))^{1/p}`` = 17.95 N with the defaults)."""
    T = np.asarray(motor_tension, dtype=float)
    mu, wrap, ref, p = (np.asarray(getattr(params, k), dtype=float) for k in (
        "guide_tube_mu", "guide_tube_wrap", "guide_tube_tension_ref", "guide_tube_growth_exponent"))
    if mu.ndim or wrap.ndim or ref.ndim or p.ndim:  # batched params: one row of tensions per problem
        mu, wrap, ref, p = (np.asarray(x)[..., None] if np.ndim(x) else x for x in (mu, wrap, ref, p))
    Q = np.exp(-p * mu * wrap)
    y = (T / ref) ** p
    return ref * (Q * y / (1.0 + (1.0 - Q) * y)) ** (1.0 / p)


# =============================================================================================
# statics
# =============================================================================================


def _as_tip_load(tip_load: Any) -> np.ndarray | None:
    if tip_load is None:
        return None
    load = np.asarray(tip_load, dtype=float)
    if load.shape[-1:] not in ((3,), (6,)):
        raise ValueError(f"tip_load must be a force (3,) in N or force+couple (6,) in N and N·mm, got {load.shape}")
    if not np.all(np.isfinite(load)):
        raise ValueError(f"tip_load {tip_load!r} is not finite")
    if load.shape[-1] == 3:
        load = np.concatenate([load, np.zeros_like(load)], axis=-1)
    return load


def _as_tensions(tensions: Any, params: HybridArmParams) -> np.ndarray:
    t = np.asarray(tensions, dtype=float)
    if t.shape[-1:] != (params.n_shafts,):
        raise ValueError(
            f"tensions must have {params.n_shafts} entries (shafts {params.shaft_labels}), got shape {t.shape}"
        )
    if not np.all(np.isfinite(t)):
        raise ValueError(f"tensions {tensions!r} are not finite")
    if np.any(t < 0):
        raise ValueError(f"tensions {tensions!r} N: a shaft can only pull (every tension must be >= 0)")
    return t


def _per_problem(value: Any, size: int) -> np.ndarray:
    """A params field (a scalar, or an (N,) array of batched params) as an array of shape (size,)."""
    if isinstance(value, np.ndarray) and value.shape == (size,):
        return value
    return np.full(size, value, dtype=float)


def _check_structure(params: HybridArmParams) -> None:
    """Batched params may differ in their scalar fields only: the disk and shaft layout fixes
    the size of the problem."""
    for name in ("disks_per_segment", "shaft_labels", "shaft_angles", "shaft_end_segments"):
        if not isinstance(getattr(params, name), tuple):
            raise ValueError(f"batched HybridArmParams must share {name} (it fixes the size of the problem)")


@functools.lru_cache(maxsize=64)
def _shaft_coefficients(shaft_angles: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(m, 6) weights of Σ_s (1, c, s, c², cs, s²) and (2, m) of w_s = c_s φy − s_s φx, for shafts
    at angles σ_s (deg), c_s = cos σ_s, s_s = sin σ_s."""
    a = np.deg2rad(np.asarray(shaft_angles, dtype=float))
    c, s = np.cos(a), np.sin(a)
    return (_frozen(np.stack([np.ones_like(c), c, s, c * c, c * s, s * s], axis=-1)),
            _frozen(np.stack([c, -s])))


class _PCCStatics:
    """The equilibrium equations (*) of a batch of B problems under piecewise constant curvature.

    Everything that does not depend on the shape (params, tensions, the wrist pose and the
    constant world-frame loads) is evaluated once here; :meth:`residual` then costs one
    kinematic chain and a few (B, n, ·) array operations. Every per-problem array has the
    leading batch axis B, so :meth:`take` selects sub-batches (the envs still iterating).

    Two facts keep the residual cheap (module docstring for the equations):

    * a frictionless shaft passes through the cut between disks j−1 and j as one force ``−T d_j``
      on its chord (the kink forces at the disks distal to the cut telescope), so the shafts'
      generalized force on unit j depends on φ_j alone: ``−T ∂L_j/∂φ_j``, the gradient of the
      chord length -- no chain, and no loop over shafts (the chord lengths come from the Gram
      matrix of three vectors per unit, the sums over shafts from two small matrix products);
    * the weights and the tip load are constant in the world frame, so their resultant distal
      to each disk is a cumulative sum fixed at construction; only their moments need the chain.

    Another kinematics (a Cosserat rod) would be another class with the same ``residual``,
    ``take`` and ``frames`` methods.
    """

    def __init__(
        self,
        params: HybridArmParams,
        tensions: np.ndarray,
        tip_load: np.ndarray | None,
        gravity: bool,
        wrist: np.ndarray,
    ) -> None:
        B = tensions.shape[0]
        n = params.n_units
        self.size = B
        self.params = params
        self.ell = _per_problem(params.disk_spacing, B)[:, None]  # (B, 1) mm
        self.radius = _per_problem(params.wiring_radius, B)[:, None, None]  # (B, 1, 1) mm
        EI = params.unit_EI
        self.stiffness = (EI if EI.ndim == 2 else EI[None])[..., None] / self.ell[..., None]  # (B|1, n, 1) N·mm/rad
        if self.stiffness.shape[0] != B:
            self.stiffness = np.repeat(self.stiffness, B, axis=0)
        # tension of each shaft in each unit it passes, (B, n, m) N
        self.unit_tensions = tensions[:, None, :] * params.shaft_in_unit.T
        self._sum_coef, self._w_coef = _shaft_coefficients(tuple(params.shaft_angles))
        local = wrist_kinematics(np.eye(4), params, wrist[:, 0], wrist[:, 1], wrist[:, 2])
        self.wrist_local = local  # frames of the wrist on the distal disk's frame, (B, 4, 4)
        self.tip_local = local["tip_frame"][:, :3, 3]  # (B, 3)
        self.centroid_local = local["wrist_centroid"]  # (B, 3)
        g = 1e-3 * _per_problem(params.gravity_accel, B) * float(bool(gravity))  # N per g
        disk_weight = g[:, None] * params.disk_point_masses[..., 1:]  # (B, n) N
        wrist_weight = g * _per_problem(params.wrist_mass, B)
        load = np.zeros((B, 6)) if tip_load is None else np.array(np.broadcast_to(tip_load, (B, 6)))
        load[:, 1] -= g * _per_problem(params.payload_mass, B)  # the payload: one more tip force
        self.disk_weight, self.wrist_weight = disk_weight, wrist_weight
        self.tip_force, self.tip_couple = load[:, :3], load[:, 3:]
        self.loaded = bool(disk_weight.any() or wrist_weight.any() or load.any())
        self.lateral_tip_force = bool(load[:, [0, 2]].any())
        # resultant world force on the part distal to disk j−1 (unit j), constant: (B, n, 3)
        distal_weight = np.cumsum(disk_weight[:, ::-1], axis=1)[:, ::-1] + wrist_weight[:, None]
        self.distal_force = np.broadcast_to(self.tip_force[:, None, :], (B, n, 3)).copy()
        self.distal_force[..., 1] -= distal_weight

    def take(self, rows: np.ndarray) -> _PCCStatics:
        """The sub-batch ``rows`` (an int array into the batch)."""
        if rows.size == self.size and (rows.size == 1 or np.array_equal(rows, np.arange(self.size))):
            return self
        sub = object.__new__(_PCCStatics)
        for key, value in self.__dict__.items():
            if key == "wrist_local":
                value = {k: v[rows] for k, v in value.items()}
            elif isinstance(value, np.ndarray) and value.ndim and key[0] != "_":
                value = value[rows]
            sub.__dict__[key] = value
        sub.size = rows.size
        return sub

    def residual(self, phi: np.ndarray) -> np.ndarray:
        """(B, n, 2) N·mm for unit rotation vectors φ (B, n, 2) rad.

        Written on the components of the unit arcs, (B, n) arrays, with the arc's structure
        used to shorten it: with φ = (φx, φy), t = |φ|² and the coefficients S, A, B of
        :func:`_arc_coefficients`, the unit's end point is ``p = ℓ (A φy, −A φx, 1 − B t)`` and
        the chord of the shaft at (cos σ, sin σ) has ``L² = |p|² − 2 r ℓ E w + 2 A r² w²`` with
        ``w = cos σ φy − sin σ φx`` and ``E = A² t + S (1 − B t)``.
        """
        px, py = phi[..., 0], phi[..., 1]
        t = px * px + py * py
        S, A, Bc, A1, B1 = _arc_coefficients(t)
        ell, r = self.ell, self.radius[..., 0]  # (B, 1)
        Apx, Apy = A * px, A * py
        one_Bt = 1.0 - Bc * t
        pux, puy, puz = ell * Apy, -ell * Apx, ell * one_Bt
        # --- shafts: the chord lengths, then Σ T/L (1, c, s, c², cs, s²) per unit
        E = Apx * Apx + Apy * Apy + S * one_Bt
        pp = pux * pux + puy * puy + puz * puz
        w = np.stack([py, px], axis=-1) @ self._w_coef  # (B, n, m)
        chord_sq = pp[..., None] + w * ((2.0 * r * r)[..., None] * A[..., None] * w
                                        - (2.0 * r * ell)[..., None] * E[..., None])
        k = (self.unit_tensions / np.sqrt(chord_sq)) @ self._sum_coef  # (B, n, 6)
        k0, k1, k2, k3, k4, k5 = (k[..., i] for i in range(6))
        # Σ T d and Σ T o × d of the shafts crossing the unit (the distal part feels minus these)
        q = r * (k2 * px - k1 * py)
        fx, fy, fz = k0 * pux + Apy * q, k0 * puy - Apx * q, k0 * puz + S * q
        rS = r * S
        az = k1 * puz + rS * (k4 * px - k3 * py)
        bz = k2 * puz + rS * (k5 * px - k4 * py)
        ay = k1 * puy + r * Apx * (k3 * py - k4 * px)
        bx = k2 * pux + r * Apy * (k5 * px - k4 * py)
        mx, my, mz = -r * bz, r * az, -r * (ay - bx)
        fx, fy, fz = -fx, -fy, -fz
        if self.loaded:
            (gx, gy, gz), (hx, hy, hz) = self._external(S, A, Bc, px, py, t, pux, puy, puz)
            fx, fy, fz, mx, my, mz = fx + gx, fy + gy, fz + gz, mx + hx, my + hy, mz + hz
        # generalized forces Q_a = ω_a · (M − p × F) + ∂p/∂φ_a · F (twists of the unit's end frame)
        nx = mx - (puy * fz - puz * fy)
        ny = my - (puz * fx - pux * fz)
        nz = mz - (pux * fy - puy * fx)
        Bxy = Bc * px * py
        A1xy = A1 * px * py
        dz = -(B1 * t + 2.0 * Bc)
        Qx = ((1.0 - Bc * py * py) * nx + Bxy * ny - Apy * nz
              + ell * (A1xy * fx - (A + A1 * px * px) * fy + dz * px * fz))
        Qy = (Bxy * nx + (1.0 - Bc * px * px) * ny + Apx * nz
              + ell * ((A + A1 * py * py) * fx - A1xy * fy + dz * py * fz))
        out = self.stiffness * phi
        out[..., 0] -= Qx
        out[..., 1] -= Qy
        return out

    def _external(self, S, A, Bc, px, py, t, pux, puy, puz):
        """Resultant force and moment of the weights and the tip load distal to each unit, in the
        unit's base disk frame: two triples of (B, n) arrays."""
        T = _chain4(_unit_transforms(S, A, px, py, t, pux, puy, puz))
        R, p = T[..., :3, :3], T[..., :3, 3]
        w = self.disk_weight
        Mx = np.cumsum((w * p[:, 1:, 2])[:, ::-1], axis=1)[:, ::-1]  # Σ_{i≥j} p_i × (0, −w_i, 0)
        Mz = -np.cumsum((w * p[:, 1:, 0])[:, ::-1], axis=1)[:, ::-1]
        Rn, pn = R[:, -1], p[:, -1]
        c = pn + (Rn @ self.centroid_local[..., None])[..., 0]
        tip = pn + (Rn @ self.tip_local[..., None])[..., 0]
        const = _cross(tip, self.tip_force) + self.tip_couple
        const[:, 0] += self.wrist_weight * c[:, 2]
        const[:, 2] -= self.wrist_weight * c[:, 0]
        Fx, Fy, Fz = self.tip_force[:, 0:1], self.distal_force[..., 1], self.tip_force[:, 2:3]
        q0, q1, q2 = p[:, :-1, 0], p[:, :-1, 1], p[:, :-1, 2]  # about disk j−1's centre
        Mx = Mx + const[:, 0:1] - (q1 * Fz - q2 * Fy)
        My = const[:, 1:2] - (q2 * Fx - q0 * Fz)
        Mz = Mz + const[:, 2:3] - (q0 * Fy - q1 * Fx)
        # R^T v of the base disk of each unit, on contiguous (B, n) components of R
        Rb = np.moveaxis(R[:, :-1], 1, -1).copy()  # (B, 3, 3, n)
        M = tuple(Mx * Rb[:, 0, a] + My * Rb[:, 1, a] + Mz * Rb[:, 2, a] for a in range(3))
        if self.lateral_tip_force:
            F = tuple(Fx * Rb[:, 0, a] + Fy * Rb[:, 1, a] + Fz * Rb[:, 2, a] for a in range(3))
        else:  # weights and a vertical tip force: F = (0, Fy, 0)
            F = tuple(Fy * Rb[:, 1, a] for a in range(3))
        return F, M

    def frames(self, phi: np.ndarray, insertion: np.ndarray) -> dict[str, np.ndarray]:
        """Disk frames (B, n+1, 4, 4) and the wrist's world frames of shapes φ (B, n, 2)."""
        T = _chain_from_units(phi, self.ell)
        T[..., 2, 3] += (insertion + _per_problem(self.params.base_length, self.size))[:, None]
        R, p = T[..., :3, :3], T[..., :3, 3]
        D = T[:, -1]
        local = self.wrist_local
        jaws = (R[:, -1, None] @ local["jaw_points"][..., None])[..., 0] + p[:, -1, None]
        return {
            "disk_frames": T,
            "tip_frame": D @ local["tip_frame"],
            "pitch_frame": D @ local["pitch_frame"],
            "roll_frame": D @ local["roll_frame"],
            "jaw_points": jaws,
        }

    def energy(self, phi: np.ndarray) -> np.ndarray:
        """Total potential energy (B,) N·mm, from the shafts' hole-to-hole lengths (an independent
        computation: the check of :meth:`residual`)."""
        p_ = self.params
        T = _chain_from_units(phi, self.ell)
        R, p = T[..., :3, :3], T[..., :3, 3]
        holes_local = np.broadcast_to(p_.hole_offsets, (self.size, p_.n_shafts, 3))
        holes = p[:, :, None, :] + np.einsum("bnij,bmj->bnmi", R, holes_local)  # (B, n+1, m, 3)
        lengths = np.linalg.norm(holes[:, 1:] - holes[:, :-1], axis=-1)  # (B, n, m)
        elastic = 0.5 * np.sum(self.stiffness * phi * phi, axis=(-2, -1))
        shaft = np.sum(self.unit_tensions * lengths, axis=(-2, -1))
        grav = np.sum(self.disk_weight * p[:, 1:, 1], axis=-1)
        Rn, pn = R[:, -1], p[:, -1]
        grav = grav + self.wrist_weight * (pn + (Rn @ self.centroid_local[..., None])[..., 0])[:, 1]
        work = np.sum(self.tip_force * (pn + (Rn @ self.tip_local[..., None])[..., 0]), axis=-1)
        return elastic + shaft + grav - work


def _unit_transforms(S, A, px, py, t, pux, puy, puz) -> np.ndarray:
    """Homogeneous transforms (B, n, 4, 4) of the unit arcs from their components (B, n): the
    rotation ``exp(φ^) = I + S φ^ + A φ^²`` and the end point (pux, puy, puz)."""
    U = np.empty(px.shape + (4, 4))
    U[..., 3, :] = (0.0, 0.0, 0.0, 1.0)
    Apx, Apy = A * px, A * py
    U[..., 0, 0] = 1.0 - Apy * py
    U[..., 0, 1] = U[..., 1, 0] = Apx * py
    U[..., 0, 2] = S * py
    U[..., 1, 1] = 1.0 - Apx * px
    U[..., 1, 2] = -S * px
    U[..., 2, 0] = -S * py
    U[..., 2, 1] = S * px
    U[..., 2, 2] = 1.0 - A * t
    U[..., 0, 3], U[..., 1, 3], U[..., 2, 3] = pux, puy, puz
    return U


def _chain4(U: np.ndarray) -> np.ndarray:
    """Disk frames (B, n+1, 4, 4) in the base frame from the unit transforms (B, n, 4, 4)."""
    B, n = U.shape[:2]
    T = np.empty((B, n + 1, 4, 4))
    T[:, 0] = np.eye(4)
    for j in range(n):
        T[:, j + 1] = T[:, j] @ U[:, j]
    return T


def _chain_from_units(phi: np.ndarray, ell: np.ndarray) -> np.ndarray:
    """Disk frames (B, n+1, 4, 4) of unit rotation vectors φ (B, n, 2) rad, units of ``ell`` mm (B, 1)."""
    px, py = phi[..., 0], phi[..., 1]
    t = px * px + py * py
    S, A, Bc, _, _ = _arc_coefficients(t)
    return _chain4(_unit_transforms(S, A, px, py, t, ell * A * py, -ell * A * px, ell * (1.0 - Bc * t)))


def _flat_problem(
    curvatures: Any, tensions: Any, params: HybridArmParams, tip_load: Any, gravity: bool, wrist: Sequence[float]
) -> tuple[_PCCStatics, np.ndarray, tuple[int, ...]]:
    """The problem of :func:`equilibrium_residual` and :func:`potential_energy`, flattened to one
    batch axis: (problem, φ (B, n, 2), the leading shape to restore)."""
    _check_structure(params)
    u = _check_curvatures(curvatures, params)
    t = _as_tensions(tensions, params)
    load = _as_tip_load(tip_load)
    shapes = [u.shape[:-2], t.shape[:-1]] + ([] if load is None else [load.shape[:-1]])
    lead = np.broadcast_shapes(*shapes, np.shape(params.disk_spacing))
    B = int(np.prod(lead, dtype=int))
    t = np.broadcast_to(t, lead + t.shape[-1:]).reshape(B, -1)
    if load is not None:
        load = np.broadcast_to(load, lead + (6,)).reshape(B, 6)
    w = np.broadcast_to(np.asarray(wrist, dtype=float), (B, 3))
    ell = np.asarray(params.disk_spacing, dtype=float)[..., None, None]
    phi = np.broadcast_to(u * ell, lead + u.shape[-2:]).reshape(B, *u.shape[-2:])
    return _PCCStatics(params, t, load, bool(gravity), w), phi, lead


def equilibrium_residual(
    curvatures: Any,
    tensions: Any,
    params: HybridArmParams,
    *,
    tip_load: Any = None,
    gravity: bool = True,
    wrist: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Residual (..., n, 2) of the equilibrium equations (*) in N·mm; zero at equilibrium.

    ``r_j = EI_j u_j − [ω_a(φ_j)·M_{j−1} + v_a(φ_j)·F_{j−1}]_a`` (module docstring): the elastic
    moment of unit j minus the generalized force of every load distal to disk j−1. It equals the
    gradient of :func:`potential_energy` with respect to φ = ℓu. Batched over leading axes of
    ``curvatures`` (..., n, 2) in rad/mm, ``tensions`` (..., m) in N and ``tip_load``; a scalar
    ``wrist`` pose. Insertion does not enter (translating the base changes no load).
    """
    problem, phi, lead = _flat_problem(curvatures, tensions, params, tip_load, gravity, wrist)
    return problem.residual(phi).reshape(lead + phi.shape[-2:])


def potential_energy(
    curvatures: Any,
    tensions: Any,
    params: HybridArmParams,
    *,
    tip_load: Any = None,
    gravity: bool = True,
    wrist: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Total potential energy (...,) in N·mm: ``½ Σ EI_j ℓ |u_j|² + Σ_s T_s L_s + Σ m g y − F·x_tip``.

    ``L_s`` is the length of shaft s from the base plate to its termination disk (straight chords
    between holes). A constant-tension shaft in frictionless bearings is conservative, so the
    equilibria of (*) are the stationary points of this function; it serves as the check of
    :func:`equilibrium_residual` (a tip couple, if any, is left out: it has no potential).
    """
    problem, phi, lead = _flat_problem(curvatures, tensions, params, tip_load, gravity, wrist)
    return problem.energy(phi).reshape(lead)


@dataclasses.dataclass(frozen=True)
class HybridArmState:
    """Equilibrium shape returned by :func:`solve_statics` (arrays in mm / rad, world frame)."""

    curvatures: np.ndarray  # (n, 2) rad/mm: (u_x, u_y) of each unit in its base disk's frame
    disk_frames: np.ndarray  # (n+1, 4, 4): disk 0 = base plate (moved by the insertion)
    tip_frame: np.ndarray  # (4, 4) between the jaw tips, z = approach direction
    jaw_points: np.ndarray  # (2, 3) the two jaw tips
    pitch_frame: np.ndarray  # (4, 4) D-H frame after the pitch joint (at the distal disk)
    roll_frame: np.ndarray  # (4, 4) D-H frame after the roll joint (at the jaw pivot)
    converged: bool
    residual: float  # max |r| of (*), N·mm
    iterations: int  # Newton iterations (plus function calls of the fallback, if it ran)
    tensions: np.ndarray  # (m,) N, the base tensions the shape was solved for
    insertion: float  # mm
    wrist: tuple[float, float, float]  # (pitch, roll, grip) rad
    inverse_jacobian: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)
    # (∂r/∂φ)⁻¹ (2n, 2n) as the solver last estimated it: a warm start reuses it

    @property
    def disk_positions(self) -> np.ndarray:
        """(n+1, 3) disk centres, mm (the paper's optical markers)."""
        return self.disk_frames[:, :3, 3]

    @property
    def tip_position(self) -> np.ndarray:
        """(3,) mm."""
        return self.tip_frame[:3, 3]

    @property
    def curvature_magnitudes(self) -> np.ndarray:
        """|u_j| of each unit, rad/mm, (n,)."""
        return np.linalg.norm(self.curvatures, axis=-1)

    @property
    def bending_directions(self) -> np.ndarray:
        """Direction each unit bends towards, rad, in its base disk's frame (x → y), (n,)."""
        return np.arctan2(-self.curvatures[:, 0], self.curvatures[:, 1])


@dataclasses.dataclass(frozen=True)
class HybridArmStateBatch:
    """Equilibrium shapes of a batch of N problems, from :func:`solve_statics_batch`; the fields
    of :class:`HybridArmState` with a leading axis N (disk frames as rotations and centres)."""

    curvatures: np.ndarray  # (N, n, 2) rad/mm
    disk_frames: np.ndarray  # (N, n+1, 4, 4): disk 0 = base plate (moved by the insertion)
    tip_frame: np.ndarray  # (N, 4, 4)
    jaw_points: np.ndarray  # (N, 2, 3) mm
    pitch_frame: np.ndarray  # (N, 4, 4)
    roll_frame: np.ndarray  # (N, 4, 4)
    converged: np.ndarray  # (N,) bool
    residual: np.ndarray  # (N,) max |r| of (*), N·mm
    iterations: np.ndarray  # (N,) int
    tensions: np.ndarray  # (N, m) N at the base
    insertion: np.ndarray  # (N,) mm
    wrist: np.ndarray  # (N, 3) rad
    inverse_jacobian: np.ndarray = dataclasses.field(repr=False, compare=False)
    # (N, 2n, 2n); a problem whose solver never estimated one has a row of NaN

    def __len__(self) -> int:
        return len(self.converged)

    @property
    def disk_positions(self) -> np.ndarray:
        """(N, n+1, 3) disk centres, mm."""
        return self.disk_frames[..., :3, 3]

    @property
    def tip_position(self) -> np.ndarray:
        """(N, 3) mm."""
        return self.tip_frame[:, :3, 3]

    @property
    def approach_direction(self) -> np.ndarray:
        """(N, 3) unit vectors: the tip frame's z."""
        return self.tip_frame[:, :3, 2]

    def state(self, i: int) -> HybridArmState:
        """Problem ``i`` as a :class:`HybridArmState`."""
        H = self.inverse_jacobian[i]
        return HybridArmState(
            curvatures=self.curvatures[i],
            disk_frames=self.disk_frames[i],
            tip_frame=self.tip_frame[i],
            jaw_points=self.jaw_points[i],
            pitch_frame=self.pitch_frame[i],
            roll_frame=self.roll_frame[i],
            converged=bool(self.converged[i]),
            residual=float(self.residual[i]),
            iterations=int(self.iterations[i]),
            tensions=self.tensions[i],
            insertion=float(self.insertion[i]),
            wrist=tuple(float(x) for x in self.wrist[i]),
            inverse_jacobian=H if np.isfinite(H[0, 0]) else None,
        )


#: the statics models :func:`solve_statics` offers (``kinematics=``)
KINEMATICS = ("pcc", "cosserat")


def _check_kinematics(kinematics: str) -> str:
    if kinematics not in KINEMATICS:
        raise ValueError(f"kinematics must be one of {KINEMATICS}, got {kinematics!r}")
    return kinematics


def solve_statics(
    tensions: Any,
    params: HybridArmParams | None = None,
    *,
    tip_load: Any = None,
    gravity: bool = True,
    insertion: float = 0.0,
    wrist: Sequence[float] = (0.0, 0.0, 0.0),
    guess: HybridArmState | np.ndarray | None = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = 50,
    kinematics: str = "pcc",
    engine: str = "numpy",
) -> HybridArmState:
    """Equilibrium shape of the arm for shaft tensions at its base.

    Parameters
    ----------
    tensions: (m,) N, one per shaft in the order of ``params.shaft_labels`` (pull only, >= 0).
        These are tensions at the arm's base; see :func:`transmitted_tension` for motor-side ones.
    params: :class:`HybridArmParams` (default: the dual-segment arm).
    tip_load: force (3,) N, or force and couple (6,) N / N·mm, world frame, at the jaw tip.
    gravity: include the weight of disks, backbone and wrist (along −y).
    insertion: mm, translation of the base along z, in [0, insertion_max].
    wrist: (pitch, roll, grip) in rad, within the params' limits.
    guess: a previous :class:`HybridArmState` (its curvatures and inverse Jacobian are reused)
        or curvatures (n, 2) rad/mm to start from; default: straight.
    tol: convergence threshold on max |residual of (*)|, N·mm.
    max_iter: Newton iterations before the fallback (MINPACK hybrid method) is tried.
    kinematics: ``"pcc"`` (default, the paper's piecewise-constant-curvature model) or
        ``"cosserat"`` (a Kirchhoff rod that bends and twists:
        :func:`cj_envs.models.hybrid_arm_cosserat.solve_statics_cosserat`, which returns a
        :class:`~cj_envs.models.hybrid_arm_cosserat.CosseratArmState` with the same fields plus
        the twist; see "When the PCC model is good enough" in that module).
    engine: how the PCC solve runs: ``"numpy"`` (default, the reference implementation),
        ``"numba"`` (the same iteration compiled, :mod:`cj_envs.models._hybrid_arm_kernels`;
        needs the ``fast`` extra) or ``"auto"`` (numba when installed). The engines agree to
        rounding (``tests/test_hybrid_arm_numba.py``); the Cosserat solve is numpy either way.

    Returns a :class:`HybridArmState`. When the root finders fail (``converged`` False), the
    state holds the finite iterate with the smallest residual and that residual -- never NaN.
    This is :func:`solve_statics_batch` for a batch of one.
    """
    params = HybridArmParams() if params is None else params
    if _check_kinematics(kinematics) == "cosserat":
        from cj_envs.models.hybrid_arm_cosserat import solve_statics_cosserat

        t = _as_tensions(tensions, params)
        if t.ndim != 1:
            raise ValueError(f"solve_statics solves one shape: tensions must be 1-D, got shape {t.shape}")
        return solve_statics_cosserat(t, params, tip_load=tip_load, gravity=gravity, insertion=insertion,
                                      wrist=tuple(wrist), guess=guess, tol=tol, max_iter=max_iter)
    t = _as_tensions(tensions, params)
    if t.ndim != 1:
        raise ValueError(f"solve_statics solves one shape: tensions must be 1-D, got shape {t.shape}")
    load = _as_tip_load(tip_load)
    if load is not None and load.ndim != 1:
        raise ValueError(f"tip_load must be 1-D for solve_statics, got shape {load.shape}")
    if len(wrist) != 3:
        raise ValueError(f"wrist must be (pitch, roll, grip) in rad, got {wrist!r}")
    if resolve_engine(engine) == "numba":
        state = _solve_single_numba(t, params, load, gravity, insertion, wrist, guess, tol, max_iter)
        if state is not None:
            return state
    n = params.n_units
    u0 = H0 = None
    if guess is not None:
        u0 = np.asarray(guess.curvatures if isinstance(guess, HybridArmState) else guess, dtype=float)
        if u0.shape != (n, 2):
            raise ValueError(f"guess curvatures must have shape ({n}, 2), got {u0.shape}")
        u0 = u0[None]
        if isinstance(guess, HybridArmState) and guess.inverse_jacobian is not None:
            H0 = guess.inverse_jacobian[None]
    batch = solve_statics_batch(
        t[None], params, tip_load=load, gravity=gravity, insertion=np.asarray([insertion], dtype=float),
        wrist=np.asarray(wrist, dtype=float)[None], guess=u0, inverse_jacobian=H0, tol=tol, max_iter=max_iter,
        engine=engine,
    )
    return batch.state(0)


def solve_statics_batch(
    tensions: Any,
    params: HybridArmParams | None = None,
    *,
    tip_load: Any = None,
    gravity: bool = True,
    insertion: Any = 0.0,
    wrist: Any = (0.0, 0.0, 0.0),
    guess: HybridArmStateBatch | np.ndarray | None = None,
    inverse_jacobian: np.ndarray | None = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = 50,
    kinematics: str = "pcc",
    engine: str = "numpy",
    threads: int = 1,
) -> HybridArmStateBatch:
    """Equilibrium shapes of N problems at once (vectorized Newton, one convergence mask per
    problem); :func:`solve_statics` is this function for N = 1, so both give the same shapes.

    Parameters (as :func:`solve_statics`, with a leading axis N)
    ----------
    tensions: (N, m) N at the arm's base.
    params: :class:`HybridArmParams`, or the batched params of
        :func:`cj_envs.models._params.stack_params` (scalar fields of shape (N,)).
    tip_load: (3,) / (6,) for every problem, or (N, 3) / (N, 6).
    insertion: mm, scalar or (N,).  wrist: (3,) or (N, 3) rad.
    guess: curvatures (N, n, 2) rad/mm, or a previous :class:`HybridArmStateBatch` (its
        curvatures and inverse Jacobians); default: straight.
    inverse_jacobian: (N, 2n, 2n) estimates to start from (rows of NaN: none; default: none,
        or the guess's). Each problem iterates exactly as it would alone: the batch changes
        nothing but the speed.

    Each problem that the Newton iteration leaves unconverged gets the fallback (MINPACK's
    hybrid method) on its own; ``converged`` says which ones failed, and their state is the
    finite iterate with the smallest residual -- never NaN.

    ``kinematics="cosserat"`` solves the batch with the Cosserat rod model instead
    (:func:`cj_envs.models.hybrid_arm_cosserat.solve_statics_cosserat`, batched the same way);
    its ``guess`` may be a previous state of either model, PCC curvatures (N, n, 2) or internal
    loads (N, n, 6), and its ``inverse_jacobian`` is (N, 6n, 6n) (another shape is ignored).

    ``engine`` as in :func:`solve_statics`. ``threads`` (numba only, default 1): a batch of at
    least 256 problems is split into that many blocks solved at once
    (:func:`~cj_envs.models._engines.parallel_chunks`, blocks of ≥ 128); each problem is solved
    on its own, so the bits are those of ``threads=1``. It pays on idle cores only: a block whose
    thread another process holds up delays the whole batch.
    """
    params = HybridArmParams() if params is None else params
    if _check_kinematics(kinematics) == "cosserat":
        from cj_envs.models.hybrid_arm_cosserat import solve_statics_cosserat

        t = _as_tensions(tensions, params)
        if t.ndim != 2:
            raise ValueError(f"solve_statics_batch takes tensions of shape (N, {params.n_shafts}), got {t.shape}")
        k = 6 * params.n_units
        H = inverse_jacobian if inverse_jacobian is not None and np.shape(inverse_jacobian)[-2:] == (k, k) else None
        return solve_statics_cosserat(t, params, tip_load=tip_load, gravity=gravity,
                                      insertion=np.broadcast_to(np.asarray(insertion, dtype=float), t.shape[:1]),
                                      wrist=np.broadcast_to(np.asarray(wrist, dtype=float), (t.shape[0], 3)),
                                      guess=guess, tol=tol, max_iter=max_iter, inverse_jacobian=H)
    _check_structure(params)
    t = _as_tensions(tensions, params)
    if t.ndim != 2:
        raise ValueError(f"solve_statics_batch takes tensions of shape (N, {params.n_shafts}), got {t.shape}")
    N, n = t.shape[0], params.n_units
    load = _as_tip_load(tip_load)
    if load is not None and load.shape not in ((6,), (N, 6)):
        raise ValueError(f"tip_load must be (3,)/(6,) or ({N}, 3)/({N}, 6), got {np.shape(tip_load)}")
    ins = np.broadcast_to(np.asarray(insertion, dtype=float), (N,))
    ins_max = _per_problem(params.insertion_max, N)
    if not np.all(np.isfinite(ins)) or np.any(ins < 0.0) or np.any(ins > ins_max):
        bad = np.flatnonzero(~(np.isfinite(ins) & (ins >= 0.0) & (ins <= ins_max)))
        raise ValueError(f"insertion = {ins[bad].tolist()} mm is outside [0, insertion_max] (problems {bad.tolist()})")
    w = np.asarray(wrist, dtype=float)
    if w.shape not in ((3,), (N, 3)):
        raise ValueError(f"wrist must be (pitch, roll, grip) in rad, (3,) or ({N}, 3), got {w!r}")
    w = np.broadcast_to(w, (N, 3))
    params.check_wrist(w[:, 0], w[:, 1], w[:, 2])
    if not tol > 0:
        raise ValueError(f"tol = {tol!r} must be > 0 (N·mm)")
    k = 2 * n
    if isinstance(guess, HybridArmStateBatch):
        if inverse_jacobian is None:
            inverse_jacobian = guess.inverse_jacobian
        guess = guess.curvatures
    if guess is None:
        phi0 = np.zeros((N, k))
    else:
        u0 = np.asarray(guess, dtype=float)
        if u0.shape != (N, n, 2):
            raise ValueError(f"guess curvatures must have shape ({N}, {n}, 2), got {u0.shape}")
        if not np.all(np.isfinite(u0)):
            raise ValueError("guess curvatures are not finite")
        phi0 = (u0 * _per_problem(params.disk_spacing, N)[:, None, None]).reshape(N, k)
    if inverse_jacobian is None:
        H0 = np.full((N, k, k), np.nan)
    else:
        H0 = np.array(inverse_jacobian, dtype=float)
        if H0.shape != (N, k, k):
            raise ValueError(f"inverse_jacobian must have shape ({N}, {k}, {k}), got {H0.shape}")
    if resolve_engine(engine) == "numba":
        given_u, given_H = guess, inverse_jacobian

        def start(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # phi0 and H0 of those rows, again
            phi = (np.zeros((rows.size, k)) if given_u is None else
                   (np.asarray(given_u, dtype=float)[rows] * _per_problem(params.disk_spacing, N)[rows, None, None]
                    ).reshape(rows.size, k))
            H = np.full((rows.size, k, k), np.nan) if given_H is None else np.asarray(given_H, dtype=float)[rows]
            return phi, H

        return _solve_numba(params, t, load, bool(gravity), w, ins, phi0, H0, tol, max_iter, start,
                            check_threads(threads, "numba", "solve_statics_batch"))
    check_threads(threads, "numpy", "solve_statics_batch")
    problem = _PCCStatics(params, t, load, bool(gravity), w)
    phi, res, iters, H = _newton_batch(problem, phi0, tol, max_iter, H0)
    for i in np.flatnonzero(~(res <= tol)):  # a second, more robust method before giving up
        phi[i], res[i], nfev = _fallback(problem.take(np.array([i])), phi[i], res[i])
        iters[i] += nfev
    frames = problem.frames(phi.reshape(N, n, 2), ins)
    return HybridArmStateBatch(
        curvatures=phi.reshape(N, n, 2) / problem.ell[..., None],
        converged=res <= tol,
        residual=res,
        iterations=iters,
        tensions=t.copy(),
        insertion=ins.copy(),
        wrist=w.copy(),
        inverse_jacobian=H,
        **frames,
    )


def _flat_residual(problem: _PCCStatics, x: np.ndarray) -> np.ndarray:
    B = x.shape[0]
    return problem.residual(x.reshape(B, -1, 2)).reshape(B, -1)


def _fd_jacobian(problem: _PCCStatics, x: np.ndarray, fx: np.ndarray) -> np.ndarray:
    """Forward-difference Jacobians (B, k, k) of B problems, every column of every problem in one
    batched residual call."""
    B, k = x.shape
    X = (x[:, None, :] + _FD_STEP * np.eye(k)).reshape(B * k, k)  # row (b, c): problem b, column c moved
    rows = np.repeat(np.arange(problem.size), k)
    F = _flat_residual(problem.take(rows), X).reshape(B, k, k)
    return np.swapaxes(F - fx[:, None, :], -1, -2) / _FD_STEP


def _inverse(J: np.ndarray) -> np.ndarray:
    """Inverses of (B, k, k) Jacobians; a singular one gets its pseudo-inverse (the least-squares step)."""
    try:
        return np.linalg.inv(J)
    except np.linalg.LinAlgError:
        out = np.empty_like(J)
        for i, Ji in enumerate(J):
            try:
                out[i] = np.linalg.inv(Ji)
            except np.linalg.LinAlgError:
                out[i] = np.linalg.pinv(Ji)
        return out


def _newton_step(H: np.ndarray, r: np.ndarray) -> np.ndarray:
    """−H r, scaled per problem so that no unit's rotation vector changes by more than _MAX_STEP."""
    dx = -(H @ r[..., None])[..., 0]
    big = np.max(np.abs(dx), axis=-1)
    scale = np.where(np.isfinite(big), _MAX_STEP / np.maximum(big, _MAX_STEP), 0.0)
    return np.where(np.isfinite(big)[:, None], dx * scale[:, None], 0.0)


def _broyden_update(H: np.ndarray, rows: np.ndarray | slice, s: np.ndarray, y: np.ndarray) -> None:
    """Broyden's ("good") update of the Jacobian J ← J + (y − J s) sᵀ / sᵀs, applied to the
    inverse estimates ``H[rows]`` with the Sherman-Morrison formula, in place. A near-singular
    update (sᵀ H y ≈ 0) is skipped: that problem keeps its estimate."""
    Hr = H[rows]
    if not len(Hr):
        return
    Hy = (Hr @ y[..., None])[..., 0]
    sH = (s[:, None, :] @ Hr)[:, 0]
    denom = np.sum(s * Hy, axis=-1)
    ok = np.abs(denom) > 1e-12 * np.linalg.norm(s, axis=-1) * np.linalg.norm(Hy, axis=-1)
    coef = np.where(ok, 1.0 / np.where(ok, denom, 1.0), 0.0)
    Hr += ((s - Hy) * coef[:, None])[:, :, None] * sH[:, None, :]
    if not isinstance(rows, slice):
        H[rows] = Hr


def _rows(mask: np.ndarray) -> np.ndarray | slice:
    """The problems where ``mask`` holds: a slice when that is all of them (no copies)."""
    return slice(None) if mask.all() else np.flatnonzero(mask)


def _newton_batch(
    problem: _PCCStatics, x: np.ndarray, tol: float, max_iter: int, H: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Quasi-Newton iteration on r(x) = 0 for every problem of the batch, each with its own
    convergence mask: returns the best iterates (B, k), their max |r| (B,), the iterations
    (B,) and the inverse Jacobian estimates (B, k, k).

    Per problem: a step with the estimated inverse Jacobian (the previous solve's, when given)
    is kept only when it halves |r|, and the estimate then gets Broyden's update; otherwise a
    fresh finite-difference Jacobian is inverted and its Newton step is damped by a backtracking
    line search on |r| (a problem whose line search fails stops there).
    """
    B = x.shape[0]
    x, H = x.copy(), H.copy()
    has_h = np.isfinite(H).all(axis=(-2, -1))
    r = _flat_residual(problem, x)
    finite = np.isfinite(r).all(axis=-1)
    res = np.where(finite, np.max(np.abs(np.where(finite[:, None], r, 0.0)), axis=-1), np.inf)
    iters = np.zeros(B, dtype=int)
    alive = finite.copy()
    for _ in range(max_iter):
        alive &= res > tol
        if not alive.any():
            break
        iters[alive] += 1
        norm0 = np.linalg.norm(r, axis=-1)
        refresh = alive & ~has_h
        trial_rows = alive & has_h
        if trial_rows.any():  # a step with the estimated inverse Jacobian
            rows = _rows(trial_rows)
            ids = np.arange(B)[rows]
            dx = _newton_step(H[rows], r[rows])
            rn = _flat_residual(problem.take(ids), x[rows] + dx)
            ok = np.isfinite(rn).all(axis=-1)
            ok[ok] = np.linalg.norm(rn[ok], axis=-1) < 0.5 * norm0[rows][ok]
            if ok.all():
                _broyden_update(H, rows, dx, rn - r[rows])
                x[rows] += dx
                r[rows] = rn
                res[rows] = np.max(np.abs(rn), axis=-1)
            else:
                acc = ids[ok]
                _broyden_update(H, acc, dx[ok], rn[ok] - r[acc])
                x[acc] += dx[ok]
                r[acc] = rn[ok]
                res[acc] = np.max(np.abs(rn[ok]), axis=-1)
                refresh[ids[~ok]] = True
        rows = np.flatnonzero(refresh)
        if rows.size:  # a fresh Jacobian and a line search
            H[rows] = _inverse(_fd_jacobian(problem.take(rows), x[rows], r[rows]))
            has_h[rows] = True
            dx = _newton_step(H[rows], r[rows])
            step = np.ones(rows.size)
            found = np.zeros(rows.size, dtype=bool)
            rn = np.empty_like(dx)
            pending = np.arange(rows.size)
            while pending.size and step[pending[0]] >= 1.0 / 1024:
                sub = rows[pending]
                trial = _flat_residual(problem.take(sub), x[sub] + step[pending, None] * dx[pending])
                good = np.isfinite(trial).all(axis=-1)
                good[good] = np.linalg.norm(trial[good], axis=-1) < (1.0 - 1e-4 * step[pending[good]]) * norm0[
                    sub[good]]
                found[pending[good]] = True
                rn[pending[good]] = trial[good]
                pending = pending[~good]
                step[pending] /= 2.0
            alive[rows[~found]] = False  # no descent along the Newton direction: give up here
            acc = rows[found]
            s = step[found, None] * dx[found]
            _broyden_update(H, acc, s, rn[found] - r[acc])
            x[acc] += s
            r[acc] = rn[found]
            res[acc] = np.max(np.abs(rn[found]), axis=-1)
    return x, res, iters, H


def _fallback(problem: _PCCStatics, x: np.ndarray, res: float) -> tuple[np.ndarray, float, int]:
    """MINPACK's hybrid method on one problem (a batch of one) from ``x``; returns the better of
    its answer and ``x``, that one's max |r| and the residual calls it made."""

    def fun(z: np.ndarray) -> np.ndarray:
        return _flat_residual(problem, z[None])[0]

    def jac(z: np.ndarray) -> np.ndarray:
        return _fd_jacobian(problem, z[None], fun(z)[None])[0]

    sol = optimize.root(fun, x, method="hybr", jac=jac, options={"xtol": 1e-14, "maxfev": 200})
    r = fun(sol.x)
    if np.all(np.isfinite(r)) and np.max(np.abs(r)) < res:
        return sol.x, float(np.max(np.abs(r))), int(sol.nfev)
    return x, float(res), int(sol.nfev)


_POOL: dict[str, Any] = {}


def _kernels():
    return load_kernels("cj_envs.models._hybrid_arm_kernels", "the hybrid arm")


def _kernel_problem(params: HybridArmParams, t: np.ndarray, load: np.ndarray | None, gravity: bool,
                    w: np.ndarray, ins: np.ndarray) -> tuple[np.ndarray, ...]:
    """The kernel's inputs ``per_unit``, ``unit_tensions``, ``scal``, ``sum_coef``, ``w_coef``
    (:mod:`cj_envs.models._hybrid_arm_kernels`) for B problems, with the values and the
    arithmetic of :class:`_PCCStatics`."""
    B, n = t.shape[0], params.n_units
    ell = _per_problem(params.disk_spacing, B)
    per_unit = np.empty((B, 3, n))
    per_unit[:, 0] = params.unit_EI / ell[:, None]  # N·mm/rad
    g = 1e-3 * _per_problem(params.gravity_accel, B) * float(gravity)  # N per g
    per_unit[:, 1] = g[:, None] * params.disk_point_masses[..., 1:]
    scal = np.empty((B, 16))
    scal[:, 0] = ell
    scal[:, 1] = _per_problem(params.wiring_radius, B)
    scal[:, 2] = g * _per_problem(params.wrist_mass, B)
    scal[:, 3:9] = 0.0 if load is None else load
    scal[:, 4] -= g * _per_problem(params.payload_mass, B)
    per_unit[:, 2] = scal[:, 4:5] - (np.cumsum(per_unit[:, 1, ::-1], axis=1)[:, ::-1] + scal[:, 2:3])
    scal[:, 9:12] = w
    scal[:, 12] = _per_problem(params.pitch_link_length, B)
    scal[:, 13] = _per_problem(params.jaw_length, B)
    scal[:, 14] = scal[:, 12] + scal[:, 13]
    scal[:, 15] = ins + _per_problem(params.base_length, B)
    sum_coef, w_coef = _shaft_coefficients(tuple(params.shaft_angles))
    return per_unit, np.ascontiguousarray(t[:, None, :] * params.shaft_in_unit.T), scal, sum_coef, w_coef


def _run_rows(kern: Any, B: int, args: tuple, threads: int) -> None:
    """``kern.solve_rows`` over rows 0..B−1: on the calling thread, or in
    :func:`~cj_envs.models._engines.parallel_chunks` (B, ``threads``) equal blocks at once (the
    kernel releases the GIL: the first block runs here, the others on a thread pool made once
    per process and size; a forked child makes its own)."""
    threads = parallel_chunks(B, threads)
    if threads <= 1:
        kern.solve_rows(0, B, *args)
        return
    import concurrent.futures
    import os

    key = (os.getpid(), threads)  # a forked child (SubprocVecEnv) makes its own pool
    if _POOL.get("key") != key:
        _POOL.update(key=key, pool=concurrent.futures.ThreadPoolExecutor(threads - 1))
    edges = [B * i // threads for i in range(threads + 1)]
    jobs = [_POOL["pool"].submit(kern.solve_rows, edges[i], edges[i + 1], *args) for i in range(1, threads)]
    kern.solve_rows(edges[0], edges[1], *args)
    for job in jobs:
        job.result()


def _numba_outputs(B: int, n: int) -> tuple[np.ndarray, ...]:
    """res, iterations, disk frames, tip, pitch and roll frames, jaw points: the kernel's outputs."""
    return (np.empty(B), np.zeros(B, dtype=np.int64), np.empty((B, n + 1, 4, 4)), np.empty((B, 4, 4)),
            np.empty((B, 4, 4)), np.empty((B, 4, 4)), np.empty((B, 2, 3)))


def _fallback_rows(params: HybridArmParams, t: np.ndarray, load: np.ndarray | None, gravity: bool, w: np.ndarray,
                   ins: np.ndarray, phi: np.ndarray, H: np.ndarray, tol: float, max_iter: int,
                   out: tuple[np.ndarray, ...], start: Any) -> None:
    """In place: the numpy engine's iteration on the problems the kernel handed back (a singular
    fresh Jacobian, ``iterations`` −1), from their starts ``start(rows)`` (φ (r, k), H
    (r, k, k)), then its fallback on every problem left unconverged."""
    res, iters, disk_frames, tip, pitch, roll, jaws = out
    failed = np.flatnonzero(~(res <= tol))
    if not failed.size:
        return
    n = params.n_units
    problem = _PCCStatics(params, t, load, gravity, w).take(failed)
    back = np.flatnonzero(iters[failed] < 0)
    if back.size:
        rows = failed[back]
        phi[rows], H[rows] = start(rows)
        phi[rows], res[rows], iters[rows], H[rows] = _newton_batch(problem.take(back), phi[rows], tol, max_iter,
                                                                   H[rows])
    for j, i in enumerate(failed):
        if not res[i] <= tol:  # (a handed-back problem may have converged in the numpy iteration)
            phi[i], res[i], nfev = _fallback(problem.take(np.array([j])), phi[i], res[i])
            iters[i] += nfev
    again = problem.frames(phi[failed].reshape(-1, n, 2), ins[failed])
    disk_frames[failed], tip[failed] = again["disk_frames"], again["tip_frame"]
    pitch[failed], roll[failed], jaws[failed] = again["pitch_frame"], again["roll_frame"], again["jaw_points"]


def _solve_numba(params: HybridArmParams, t: np.ndarray, load: np.ndarray | None, gravity: bool, w: np.ndarray,
                 ins: np.ndarray, phi0: np.ndarray, H0: np.ndarray, tol: float, max_iter: int,
                 start: Any, threads: int = 1) -> HybridArmStateBatch:
    """:func:`solve_statics_batch` from its checked inputs on the numba engine: the problem's
    constant arrays as :class:`_PCCStatics` makes them, the kernel's Newton iteration and
    frames, then the numpy fallback on the problems it left unconverged. ``start(rows)``: the
    starts (φ, H) of those rows again (the kernel iterates ``phi0`` and ``H0`` in place)."""
    kern = _kernels()
    B, n = t.shape[0], params.n_units
    c = None if load is not None else _single_constants(params, gravity)
    if c is None:
        per_unit, unit_tensions, scal, sum_coef, w_coef = _kernel_problem(params, t, load, gravity, w, ins)
    else:  # one set of params for the whole batch: its per-unit constants once (rows of 1 broadcast)
        per_unit, scal0, mask, sum_coef, w_coef = c
        scal = np.empty((B, 16))
        scal[:] = scal0
        scal[:, 9:12] = w
        scal[:, 15] += ins
        unit_tensions = t[:, None, :] * mask
    # iterated in place: solve_statics_batch made both (a product, a copy or np.full), so no copies here
    phi, H = np.ascontiguousarray(phi0, dtype=float), np.ascontiguousarray(H0, dtype=float)
    out = _numba_outputs(B, n)
    _run_rows(kern, B, (phi, H, per_unit, unit_tensions, scal, sum_coef, w_coef, _WRIST_BASE, _TIP_ROT_C,
                        float(tol), int(max_iter)) + out, threads)
    _fallback_rows(params, t, load, gravity, w, ins, phi, H, tol, max_iter, out, start)
    res, iters, disk_frames, tip, pitch, roll, jaws = out
    return HybridArmStateBatch(
        curvatures=phi.reshape(B, n, 2) / scal[:, 0, None, None],
        converged=res <= tol,
        residual=res,
        iterations=iters,
        tensions=t.copy(),
        insertion=ins.copy(),
        wrist=w.copy(),
        inverse_jacobian=H,
        disk_frames=disk_frames,
        tip_frame=tip,
        pitch_frame=pitch,
        roll_frame=roll,
        jaw_points=jaws,
    )


def _single_constants(params: HybridArmParams, gravity: bool) -> tuple[np.ndarray, ...] | None:
    """The kernel inputs of one problem that depend on the params and ``gravity`` only (no tip
    load): ``per_unit`` (1, 3, n), a ``scal`` (16,) to complete, the shaft mask (n, m) and the
    layout; kept on the (immutable) params, so a single env's step does not rebuild them. None
    for batched params."""
    cache = params.__dict__.get("_numba_single")
    if cache is None:
        batched = any(isinstance(getattr(params, f.name), np.ndarray) for f in dataclasses.fields(params))
        cache = params.__dict__["_numba_single"] = {} if not batched else {"batched": True}
    if "batched" in cache:
        return None
    if gravity not in cache:
        m = params.n_shafts
        per_unit, _, scal, sum_coef, w_coef = _kernel_problem(params, np.zeros((1, m)), None, gravity,
                                                              np.zeros((1, 3)), np.zeros(1))
        mask = np.ascontiguousarray(params.shaft_in_unit.T, dtype=float)
        cache[gravity] = (per_unit, scal[0].copy(), mask, sum_coef, w_coef)
    return cache[gravity]


def _solve_single_numba(t: np.ndarray, params: HybridArmParams, load: np.ndarray | None, gravity: bool,
                        insertion: float, wrist: Sequence[float], guess: HybridArmState | np.ndarray | None,
                        tol: float, max_iter: int) -> HybridArmState | None:
    """:func:`solve_statics` on the numba engine without the batch's per-call setup: the
    params' constants from :func:`_single_constants`, plain-float checks of the wrist and
    insertion. None when anything is not the plain case (batched params, a tip load, a value
    to refuse): the caller then takes the batch path, which solves it or raises its error."""
    if load is not None or not tol > 0:
        return None
    c = _single_constants(params, bool(gravity))
    if c is None:
        return None
    per_unit, scal0, mask, sum_coef, w_coef = c
    try:
        pitch, roll, grip = (float(x) for x in wrist)
        ins = float(insertion)
    except (TypeError, ValueError):
        return None
    p = params
    if not (-p.pitch_limit - 1e-12 <= pitch <= p.pitch_limit + 1e-12 and -p.roll_limit - 1e-12 <= roll
            <= p.roll_limit + 1e-12 and -1e-12 <= grip <= p.grip_max + 1e-12 and 0.0 <= ins <= p.insertion_max):
        return None
    n, k = p.n_units, 2 * p.n_units
    ell = scal0[0]
    H = None
    if guess is None:
        phi = np.zeros((1, k))
    else:
        u = guess.curvatures if isinstance(guess, HybridArmState) else guess
        phi = np.asarray(u, dtype=float) * ell
        if phi.shape != (n, 2) or not np.all(np.isfinite(phi)):
            return None
        phi = phi.reshape(1, k)
        if isinstance(guess, HybridArmState) and guess.inverse_jacobian is not None:
            H = np.array(guess.inverse_jacobian, dtype=float, order="C").reshape(1, k, k)
    if H is None:
        H = np.full((1, k, k), np.nan)
    scal = scal0.copy()
    scal[9], scal[10], scal[11] = pitch, roll, grip
    scal[15] += ins
    scal = scal.reshape(1, 16)
    unit_tensions = (t * mask)[None]
    out = _numba_outputs(1, n)
    _kernels().solve_rows(0, 1, phi, H, per_unit, unit_tensions, scal, sum_coef, w_coef, _WRIST_BASE, _TIP_ROT_C,
                          float(tol), int(max_iter), *out)
    if not out[0][0] <= tol:
        given = guess.inverse_jacobian if isinstance(guess, HybridArmState) else None
        u = guess.curvatures if isinstance(guess, HybridArmState) else guess

        def start(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # the start again (φ and H were iterated)
            phi0 = np.zeros((1, k)) if u is None else (np.asarray(u, dtype=float) * ell).reshape(1, k)
            return phi0, (np.full((1, k, k), np.nan) if given is None else np.array(given, dtype=float)[None])

        _fallback_rows(params, t[None], None, bool(gravity), np.array([[pitch, roll, grip]]), np.array([ins]), phi,
                       H, tol, max_iter, out, start)
    res, iters, disk_frames, tip, pitch_f, roll_f, jaws = out
    return HybridArmState(
        curvatures=phi.reshape(n, 2) / ell,
        disk_frames=disk_frames[0],
        tip_frame=tip[0],
        jaw_points=jaws[0],
        pitch_frame=pitch_f[0],
        roll_frame=roll_f[0],
        converged=bool(res[0] <= tol),
        residual=float(res[0]),
        iterations=int(iters[0]),
        tensions=t.copy(),
        insertion=ins,
        wrist=(pitch, roll, grip),
        inverse_jacobian=H[0] if np.isfinite(H[0, 0, 0]) else None,
    )
