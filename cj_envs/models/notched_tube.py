"""Two-DOF notched NiTi continuum with large-deflection beams and wire friction (MODELS.md §N).

Paper: *Kinematics modeling of a two DOFs continuum manipulator with uniform notches*
(``shared/papers/002_84df5a1a9984430d.txt``).

A NiTi tube with elliptical notches that leave thin flexible beams; adjacent beams bend in
perpendicular planes (Fig. 1c). Driven wires run through holes in the rigid rings between the
beams and are pulled at the base (by a weight in the paper's experiment). Each beam is a
cantilever with an end force and moment; its large deflection is solved by the comprehensive
elliptic integral solution (CEIS, eqs. 2–3, the inflection-point cases of Fig. 4) and, as its
independent check, by shooting on the elastica ODE. Coulomb friction at the ring holes makes the
wire tension fall from the base to the tip while the wire is pulled (the beams *deform*) and rise
while it is released (the beams *return*), eq. (8): the tip position is hysteretic in the pull.

Public API
----------
* :func:`section_inertia` — eq. (1), I_z of a flexible beam (mm⁴), closed form, batched.
* :func:`section_area` — area of that section (mm²), for the beams' weight.
* :func:`large_deflection_cantilever` — tip ``(x, y, angle)`` of a cantilever under an end force
  and moment, ``method="ceis"`` (elliptic integrals), ``"elastica"`` (ODE shooting) or
  ``"linear"`` (Euler–Bernoulli, small deflection, for comparison); batched.
* :func:`corner_ratio`, :func:`tension_transfer` — eq. (8) for one corner and for the paper's
  pair of corners, both branches.
* :func:`beam_transform` — eq. (5) embedded in 3D in the beam's bending plane (eq. 4).
* :func:`solve_statics` — the whole tube: wire pulls (N), a tip force and gravity → segment
  tensions, beam deflections,
  ring frames and the tip pose of eq. (11); hysteretic through the state it returns.
* :func:`friction_coefficient` — eq. (12), μ from the paper's friction experiment.
* :func:`hysteresis_loop` — the paper's loading protocol (0 → m_max → 0 by steps of mass).

Geometry and conventions (the paper's figures are lost; MODELS.md defaults and our choices)
----------------------------------------------------------------------------------------
* Base frame at the proximal end of the tube, z along the unloaded tube axis. From the base: a
  rigid tube of length ``base_length`` (derived: ``tube_length − n_beams·(beam_length +
  ring_length)`` = 70 mm), then beam n, ring n, beam n−1, …, beam 1, ring 1. Numbering runs from
  the tip as in the paper (ring 1 = "rigid body 1", the distal end); the tip frame is the distal
  face of ring 1, at z = ``tube_length`` when straight.
* Beam i bends in the x–z plane when i is odd and in the y–z plane when i is even (alternating,
  Fig. 1c; eq. 4 with δ_i = 0). In a beam's own 2D frame (the paper's Fig. 3) x runs along the
  unloaded beam (3D: +z) and y is the in-plane transverse axis (3D: +x or +y); the rotation of
  its tip about the plane normal is θ_o. Out-of-plane loads are carried rigidly (the beam is
  ≈ 700× stiffer across its plane: the strip of eq. (1) is 0.6 mm thin but ≈ 10 mm wide).
* Wires (assumption): four, at radius ``wire_radius`` = 4.0 mm and angles 0, 90°, 180°, 270°
  about z. Following §3.2 (the first driven wire is fixed to rigid body 1, the second to rigid
  body 2), the x-wires (0°, 180°) are anchored in ring 1 and bend the odd beams, the y-wires
  (90°, 270°) are anchored in ring 2 and bend the even beams. The wire runs straight inside a
  ring (along its axis) and straight across a gap, from the hole in the proximal face of ring i
  to the hole in the distal face of ring i+1 (the base tube for i = n).
* End loads (eqs. 9–10): the net load on everything distal to beam i is the tension of every
  wire segment that crosses gap i, applied at its hole in ring i along the segment; the
  friction and normal forces at the holes are internal to that body. So given the segment
  tensions the beams are independent, each with its own small fixed point (the segment
  direction moves with the beam's tip).
* Friction (eq. 8): at each hole edge where the wire turns by α the tension changes by the
  factor ``corner_ratio(α) = (cos α/2 + μ sin α/2)/(cos α/2 − μ sin α/2)`` (> 1 toward the base
  while the wire slides toward the base). We combine the entry and exit edges of each ring (the
  paper pairs the two edges of a free segment; under full slip the two give the same segment
  tensions). No friction where a wire is anchored (§3.2).
* Hysteresis (our model for what the two branches of eq. 8 leave open): a stiff-wire Coulomb
  model. Each segment keeps its previous tension unless that would violate the friction cone of
  its ring relative to the proximal segment, in which case it slides at the cone's edge. Pulling
  up from rest gives exactly the paper's *deforming* branch; releasing first sticks (the tip
  does not move), then slides on the *returning* branch. ``branch="deforming"`` or
  ``"returning"`` in :func:`solve_statics` gives the paper's two branches directly.
* Notch layout (assumption; the paper gives neither the depth nor the spacing, its figures are
  lost): 12 beams of length 3.0 mm and thickness h = 0.5 mm (each notch 4.75 mm deep from
  either side of the Ø 10 tube), rigid rings of 3.0 mm between them. MODELS.md's first guess,
  h = 0.6 mm, kept every beam below 6.7 % of its length at the paper's largest load (1.5 kg), so
  the model never reached the regime the paper builds its method on (§3: "the deflection of
  some flexible beams exceeds 10 % of the beam length"); at h = 0.5 mm two beams pass 10 %
  (next section). The beam length and the rings are MODELS.md's; ``beam_thickness`` stays a
  randomized param.
* Loads besides the wires: a tip force (``tip_force`` of :func:`solve_statics`, N, base frame,
  at the distal face of ring 1) and gravity (``gravity_accel`` along ``gravity_direction``,
  default 9.81 m/s² along −y: the tube held horizontally, an assumption) acting on each ring
  (NiTi 6.45 g/cm³; the 0.34 g ring with the 0.012 g beam it holds, at the ring's centre) and on
  ``payload_mass`` at the tip. Each beam carries everything distal to it, moved to its tip and
  expressed in its base frame (so the weight turns with the proximal beams); what acts across
  its plane is carried rigidly, as for the wires. The weight matters: the 4.3 g distal part
  droops the horizontal tube by 0.86 mm at rest, more than the paper's mean model error
  (0.597 mm; the paper names "the gravity of the manipulator" as an error source and neglects
  it). ``gravity_accel = 0`` is the paper's model.

What the model reproduces from the paper
----------------------------------------
Checked by ``tests/test_notched_tube_model.py`` (``test_paper_*`` and the eq. tests); "paper's
model" = ``gravity_accel = 0``, the +x wire loaded from rest as in §4.2.

==============================================  ==========================  ==============================
quantity                                        paper                       model
==============================================  ==========================  ==============================
tube length; outer / inner Ø                    142 mm; 10 / 8.8 mm         same (params)
friction coefficient μ (eq. 12, Fig. 10)        0.3117 (mean of 18 tests)   0.3117; eq. (12) inverts eq. (8)
load protocol (§4.2)                            0 → 1.5 kg by 0.1 kg        ``hysteresis_loop``: 31 loads
largest beam deflection b/L at 1.5 kg (§3)      "some beams" > 10 %         11.4 % (beam 11), 10.6 % (beam 9);
                                                                            MODELS.md's h = 0.6 mm: 6.7 %
linear theory vs CEIS on that beam              "large deflection"          linear misses b by 6.7 % (4.0 % at
                                                                            h = 0.6 mm)
bending of the x–z beams at 1.5 kg              (Fig. 8, lost)              1.18 rad (1.42 rad with μ = 0),
                                                                            surface strain 1.9 % (elastic)
Fig. 1(c) arrangement (alternating planes)      adopted                     the only arrangement modelled
tube's own weight                               neglected (an error source) 0.86 mm droop at rest when on
==============================================  ==========================  ==============================

Nothing the paper states contradicts its equations here; the layout is what it leaves open.
The paper's tip errors (mean 0.597 ± 0.556 mm, max 1.153 mm) compare its model with its
prototype (Fig. 12, lost) and cannot be reproduced without the measurements.

Units: mm, N, N·mm, rad; moduli MPa (= N/mm²); stiffness EI in N·mm²; masses in kg only in
:func:`hysteresis_loop` and :func:`friction_coefficient` (ratios).

Solver and cost
---------------
:func:`solve_statics` solves every beam of every element of a batch at once (per-element params
from :func:`~cj_envs.models._params.stack_params`, each element leaving the batch when it
converges); the single env is the batch of one. A sweep evaluates each beam's CEIS once at its
current base curvature, together with the Newton slope dκ_L/dκ_s and the tip's tangent
d(a, b, θ)/dκ_s in closed form from the same elliptic quantities (implicit differentiation of
the amplitude equation F(γ1|m) = F(γ0|m) + kL; the 1/m terms cancel, the separatrix and the
straight beam have their own limits), takes one Newton step per beam and moves the shape along
the tangent; then the tensions follow from the new shape. The sweep map over the dimensionless
iterate (κ_s·L, a/L, b/L, θ) is accelerated by a quasi-Newton step across the coupled
tension/friction chain (Anderson's multisecant update from the last 3 sweeps, per element,
falling back to the plain sweep where a step is not finite or the residual grew). Before:
two CEIS evaluations per beam and sweep (a finite-difference slope) and plain sweeps.

A warm solve (an env step) at ``tol`` 1e-9 takes 8.2 sweeps on average over 60 random pulls
(the plain sweeps: 10.5; the finite-difference solver it replaced: 10.1, each sweep with twice
the elliptic work; max 9 vs 14 over a batch of 256), and agrees with that solver to 1e-8 mm on
the paper's hysteresis loop and on random pulls. Per solve that is ≈ 1.4× faster for a batch;
for one tube, where numpy's call overhead rules, the extra arithmetic of the secant step eats
the saved sweeps (equal times). The error falls only
≈ 10× per plain sweep because a beam's bending changes the cones of eq. (8) and with them the
tension of every segment distal to it, and the weight couples all beams through their frames;
the secant step removes part of that coupling but the iteration stays one where the hysteretic
clamps of eq. (8) switch.

Two engines run this solve (``solve_statics(engine=...)``, the envs' ``backend_kwargs={"engine":
...}``, default ``"auto"``): ``"numpy"``, the reference, batched over the elements as above; and
``"numba"`` (the ``fast`` extra), a compiled kernel (:mod:`cj_envs.models._notched_tube_kernels`)
that mirrors it function by function but solves one element at a time in scalar loops, with
its own Carlson R_F, R_D (duplication) and Jacobi amplitude (AGM) in place of scipy's; the two
agree to within the solver tolerance (``tests/test_notched_tube_numba.py``). Measured with
``scripts/bench_vector_notched_tube.py --scaling --compile`` (one warm solve from an equilibrium
under random pulls to new ones, default params, weight on; shared, loaded 2-core machine, both
engines in one run, so read the ratios and trends; "one tube" includes the per-call setup,
which the backend prepares once):

===========  ========================  ===============================  ======================
beams        one tube (ms)             1024 tubes (ms, µs/tube)         sweeps (one / batch
             numpy / numba             numpy / numba                    max)
===========  ========================  ===============================  ======================
2            2.96 / 0.14               41 (40) / 13 (13)                7 / 8
4            7.57 / 0.15               73 (71) / 27 (26)                8 / 10
8            8.21 / 0.18               138 (135) / 82 (81)              9 / 11
12           3.74 / 0.18               208 (203) / 83 (82)              7 / 11
16           8.69 / 0.19               297 (290) / 116 (114)            9 / 11
22           8.22 / 0.23               487 (475) / 224 (219)            9 / 12
===========  ========================  ===============================  ======================

On numpy one tube costs about the same whatever its beams, ≈ 1 ms a sweep: numpy's per-call
overhead (≈ 600 Python-level calls per sweep in the profile; the tension scan along the tube
and the chain of ring frames for the weight are loops over the beams) dominates. A numpy batch
costs ≈ 17 µs per tube and beam (≈ 2 µs per tube, beam and sweep): elementwise arithmetic on
(tubes, wires, beams) arrays and scipy's ``ellipj`` and ``elliprd``, one evaluation per beam and
sweep. The numba kernel has no per-call overhead to speak of (one tube: 0.14–0.23 ms, most of
it the Python around the call) and costs ≈ 0.8 µs per beam and sweep in a batch, 2.5–3× less
than numpy's batch: the CEIS of each beam (the AGM amplitude, R_D, three atan2) is most of it,
then the segments, cones and ring frames. Growth is slightly faster than linear in the beam
count on both engines because the sweeps grow (a longer chain of friction cones; numpy's batch
also runs as many sweeps as its slowest element, the kernel stops each tube at its own).

What that gives the envs (same run; Pendulum-v1 and CartPole-v1's vector env as yardsticks):

=================================  ======================  ===================
env, steps/s                       numpy                   numba
=================================  ======================  ===================
single env through ``gym.make``    99 (0.0020× Pendulum)   4,333 (0.087×)
vector env, N = 1 (env-steps/s)    169 (0.0067× CartPole)  3,651 (0.14×)
N = 64                             2,203 (0.0021×)         8,758 (0.0085×)
N = 1024                           3,547 (0.00045×)        11,050 (0.0014×)
N = 4096                           4,291 (0.00038×)        12,165 (0.0011×)
=================================  ======================  ===================

The first numba solve in a fresh process compiles the kernel (17 s here, once; numba caches it
on disk) or loads it from that cache (1.15 s, import included; numpy's first solve: 0.76 s).
With numba the single env spends a third to a half of its ≈ 0.23 ms step in the kernel (cProfile:
0.32 of 0.87 s over 2,000 steps, which inflates the Python part) and the rest in Python (the
solve's wrapper and state, the env's observation, reward and info); the vector env spends
nearly all of it in the kernel (≈ 80 µs per tube and step at N = 1024): the env layer is not
what limits it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy import integrate, special

from cj_envs.models._engines import ENGINES, check_threads, load_kernels, parallel_chunks, resolve_engine
from cj_envs.models._params import param, validate_params

__all__ = [
    "NotchedTubeParams",
    "CantileverSolution",
    "NotchedTubeState",
    "section_inertia",
    "section_area",
    "large_deflection_cantilever",
    "corner_ratio",
    "tension_transfer",
    "beam_transform",
    "solve_statics",
    "friction_coefficient",
    "hysteresis_loop",
    "HysteresisLoop",
    "STANDARD_GRAVITY",
    "ENGINES",
    "resolve_engine",
    "StaticsSetup",
    "prepare_statics",
]

STANDARD_GRAVITY = 9.81  # m/s², the weight of the paper's loads: T = m·g (N, with m in kg)


# ------------------------------------------------------------------------------------------
# Parameters
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NotchedTubeParams:
    """Geometry, material and friction of the notched tube. Defaults: paper, then MODELS.md.

    Given by the paper: tube length 142 mm, outer Ø 10 and inner Ø 8.8 mm (radii of eq. 1),
    μ = 0.3117 (mean of 18 tests, Fig. 10). The notch layout, NiTi modulus and density, wire
    placement and the tube's orientation are not given: 12 beams of 3.0 × 0.5 mm (MODELS.md
    said 0.6 mm, too stiff for the paper's stated regime: module docstring), rings of 3.0 mm,
    E = 60 GPa, wires at r = 4.0 mm, gravity along −y, and the wire layout of the module
    docstring are assumptions.
    """

    tube_length: float = param(142.0, "mm", "length of the NiTi tube (paper)", positive=True)
    outer_radius: float = param(5.0, "mm", "r_2 of eq. (1): outer radius of the tube (paper: Ø 10)",
                                positive=True)
    inner_radius: float = param(4.4, "mm", "r_1 of eq. (1): inner radius of the tube (paper: Ø 8.8)",
                                positive=True)
    n_beams: int = param(12, "-", "number of flexible beams, alternating planes (assumption)", positive=True)
    beam_length: float = param(3.0, "mm", "length L_i of each flexible beam (assumption)", positive=True)
    beam_thickness: float = param(0.5, "mm", "thickness h_i of each flexible beam (assumption, chosen so "
                                  "that the paper's 1.5 kg bends some beams by > 10 % of their length)",
                                  positive=True)
    ring_length: float = param(3.0, "mm", "length of each rigid ring (assumption)", positive=True)
    E: float = param(60e3, "MPa", "NiTi elastic modulus (assumption, MODELS.md)", positive=True)
    mu: float = param(0.3117, "-", "wire/ring Coulomb friction coefficient (paper, Fig. 10)", low=0.0)
    wire_radius: float = param(4.0, "mm", "radius of the wire holes (assumption, MODELS.md)", positive=True)
    wire_angles: tuple[float, ...] = param(
        (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi), "rad",
        "angular position of each wire about z (assumption: +x, +y, −x, −y)",
    )
    wire_anchor_rings: tuple[int, ...] = param(
        (1, 2, 1, 2), "-", "ring (1 = distal end) each wire is fixed to (paper §3.2: wire 1 in rigid "
        "body 1, wire 2 in rigid body 2)", positive=True,
    )
    tube_density: float = param(6.45e-3, "g/mm^3", "NiTi density (assumption: 6.45 g/cm³, handbook)", low=0.0)
    payload_mass: float = param(0.0, "g", "mass held at the tip: its weight is a tip load along gravity", low=0.0)
    gravity_accel: float = param(
        9.81, "m/s^2", "gravitational acceleration; 0 = the paper's model, which neglects the tube's weight",
        low=0.0,
    )
    gravity_direction: tuple[float, ...] = param(
        (0.0, -1.0, 0.0), "-", "direction of gravity in the base frame (assumption: tube horizontal, "
        "gravity along −y as the hybrid arm's test setup)",
    )

    RANDOMIZATION_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "friction": ("mu",),
        "modulus": ("E",),
        "masses": ("tube_density",),
    }

    def __post_init__(self) -> None:
        validate_params(self)
        name = type(self).__name__
        if isinstance(self.n_beams, bool) or int(self.n_beams) != self.n_beams:
            raise ValueError(f"{name}.n_beams = {self.n_beams!r} must be a whole number")
        if self.inner_radius >= self.outer_radius:
            raise ValueError(f"{name}.inner_radius = {self.inner_radius} mm must be smaller than "
                             f"outer_radius = {self.outer_radius} mm")
        if self.beam_thickness >= 2.0 * self.inner_radius:
            raise ValueError(f"{name}.beam_thickness = {self.beam_thickness} mm must be smaller than the "
                             f"inner diameter {2 * self.inner_radius} mm (eq. 1)")
        if self.base_length < 0.0:
            raise ValueError(f"{name}: n_beams·(beam_length + ring_length) = "
                             f"{self.n_beams * (self.beam_length + self.ring_length)} mm exceeds "
                             f"tube_length = {self.tube_length} mm")
        if len(self.wire_angles) != len(self.wire_anchor_rings) or len(self.wire_angles) == 0:
            raise ValueError(f"{name}.wire_angles ({len(self.wire_angles)}) and wire_anchor_rings "
                             f"({len(self.wire_anchor_rings)}) must have the same, non-zero length")
        g_dir = np.asarray(self.gravity_direction, dtype=float)
        if g_dir.shape != (3,) or not np.all(np.isfinite(g_dir)) or not np.linalg.norm(g_dir) > 0:
            raise ValueError(f"{name}.gravity_direction = {self.gravity_direction!r} must be a non-zero "
                             f"(x, y, z) vector")
        for ring in self.wire_anchor_rings:
            if int(ring) != ring or not 1 <= ring <= self.n_beams:
                raise ValueError(f"{name}.wire_anchor_rings = {self.wire_anchor_rings!r}: each must be a "
                                 f"ring number in 1..{self.n_beams}")

    @property
    def n_wires(self) -> int:
        return len(self.wire_angles)

    @property
    def base_length(self) -> float:
        """Rigid tube between the base and the first (proximal) beam, mm."""
        return self.tube_length - self.n_beams * (self.beam_length + self.ring_length)

    @property
    def notched_length(self) -> float:
        """Beams and the rigid rings between them (MODELS.md: 69 mm), mm."""
        return self.n_beams * self.beam_length + (self.n_beams - 1) * self.ring_length

    @property
    def section_inertia(self) -> float:
        """I_z of eq. (1) for the beam thickness, mm⁴ (an array for a stacked batch of params)."""
        return section_inertia(self.beam_thickness, self.inner_radius, self.outer_radius)

    @property
    def EI(self) -> float:
        """Bending stiffness of one flexible beam in its plane, N·mm²."""
        return self.E * self.section_inertia

    @property
    def ring_mass(self) -> float:
        """Mass of one rigid ring (a full section of the tube), g."""
        return self.tube_density * math.pi * (self.outer_radius**2 - self.inner_radius**2) * self.ring_length

    @property
    def beam_mass(self) -> float:
        """Mass of one flexible beam (the section of eq. 1 over the beam length), g."""
        return self.tube_density * section_area(self.beam_thickness, self.inner_radius,
                                                self.outer_radius) * self.beam_length


# ------------------------------------------------------------------------------------------
# Eq. (1): section inertia
# ------------------------------------------------------------------------------------------


def section_inertia(h, r1, r2):
    """Second moment I_z (mm⁴) of a beam's section, eq. (1).

    The section is the annulus r1 ≤ ρ ≤ r2 cut to the strip |y| ≤ h/2 (two small pieces at the
    ends of the strip); I_z = ∫ y² dA about its neutral axis. ``h`` (beam thickness), ``r1``
    (inner radius) and ``r2`` (outer radius) in mm, broadcast; h < 2 r1 is required.
    """
    h, r1, r2 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (h, r1, r2)))
    if np.any(h <= 0) or np.any(r1 <= 0) or np.any(r2 <= r1):
        raise ValueError("section_inertia needs h > 0 and 0 < r1 < r2 (mm)")
    if np.any(h >= 2 * r1):
        raise ValueError("section_inertia needs h < 2·r1: the strip must cut the bore (eq. 1)")

    def disk_strip(r):
        s = h / (2 * r)
        return r**4 / 2 * np.arcsin(s) - r**3 * h / 4 * (1 - h**2 / (2 * r**2)) * np.sqrt(1 - s**2)

    out = disk_strip(r2) - disk_strip(r1)
    return out if out.ndim else float(out)


def section_area(h, r1, r2):
    """Area (mm²) of a beam's section, the annulus r1 ≤ ρ ≤ r2 cut to the strip |y| ≤ h/2."""
    h, r1, r2 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (h, r1, r2)))

    def disk_strip(r):
        return h * np.sqrt(r * r - h * h / 4) + 2 * r * r * np.arcsin(h / (2 * r))

    out = disk_strip(r2) - disk_strip(r1)
    return out if out.ndim else float(out)


# ------------------------------------------------------------------------------------------
# Large-deflection cantilever: CEIS (eqs. 2–3, Fig. 4) and the elastica check
# ------------------------------------------------------------------------------------------
#
# A cantilever of length L and stiffness EI, clamped at the origin along +x, carries at its
# free end a force (fx, fy) of fixed direction φ and a moment M (about +z). With θ(s) the
# tangent angle, EI θ' is the bending moment, and differentiating it along the arc gives the
# elastica
#
#     θ'' = (fx sin θ − fy cos θ)/EI = k² sin(θ − φ),   k² = |f|/EI,
#     θ(0) = 0,   θ'(L) = M/EI.
#
# With u = θ − φ − π this is the pendulum u'' = −k² sin u ("time" s), whose first integral
# u'² = 4k²(p² − sin²(u/2)) fixes the elliptic modulus p from the base state (u_0, θ'(0)):
# p² = (θ'(0)/2k)² + sin²(u_0/2). An oscillating orbit (p < 1) has zero-curvature points
# (the inflection points of Fig. 4): sin(u/2) = p sin γ, k ds = dγ/√(1 − p² sin²γ), so the arc
# length is an incomplete integral of the first kind F(γ|p²) and the tip follows from the Jacobi
# amplitude. A rotating orbit (p ≥ 1) has none: v = u/2, kp ds = dv/√(1 − sin²v/p²). Position
# follows in closed form with the integral D = (F − E)/m (Carlson's R_D), which stays accurate
# where F − E would cancel. The only unknown is θ'(0), found by Newton's method on the tip
# boundary condition θ'(L) = M/EI: the CEIS in a single scalar equation per beam, whatever the
# number of inflection points. The elastica method integrates the same ODE numerically
# (DOP853) and shoots on the same unknown: an independent check of every closed-form step.


def _reduce(phi):
    j = np.round(phi / np.pi)
    return j, phi - j * np.pi


def _ell_f(phi, m1):
    """Incomplete elliptic integral of the first kind F(φ|m), any real φ, m1 = 1 − m ∈ [0, 1]."""
    j, pr = _reduce(phi)
    s, c = np.sin(pr), np.cos(pr)
    c2 = c * c
    out = s * special.elliprf(c2, c2 + m1 * s * s, 1.0)
    nz = j != 0
    if nz.any():
        K = special.elliprf(0.0, m1, 1.0)
        out = out + np.where(nz, 2.0 * j * np.where(nz, K, 0.0), 0.0)
    return out


def _ell_d(phi, m1):
    """D(φ|m) = ∫₀^φ sin²t/√(1 − m sin²t) dt = (F − E)/m, any real φ, m1 = 1 − m ∈ [0, 1]."""
    j, pr = _reduce(phi)
    s, c = np.sin(pr), np.cos(pr)
    c2 = c * c
    out = s**3 / 3.0 * special.elliprd(c2, c2 + m1 * s * s, 1.0)
    nz = j != 0
    if nz.any():
        Dc = special.elliprd(0.0, m1, 1.0) / 3.0
        out = out + np.where(nz, 2.0 * j * np.where(nz, Dc, 0.0), 0.0)
    return out


def _ell_am(u, m1):
    """Jacobi amplitude φ with F(φ|m) = u.

    scipy's amplitude is good to ~1e-14 rad, but it takes m, not 1 − m: near m = 1 (orbits close
    to the separatrix) one Newton step on our F, which uses m1 exactly, restores full accuracy.
    """
    phi = special.ellipj(u, 1.0 - m1)[3]
    near = m1 < 1e-3
    if near.any():
        ph, mm = phi[near], m1[near]
        delta = np.sqrt(np.cos(ph) ** 2 + mm * np.sin(ph) ** 2)
        phi[near] = ph + (u[near] - _ell_f(ph, mm)) * delta
    return phi


def _by_case(case, when_true, when_false, *args):
    """``when_true(*args)`` where ``case`` holds and ``when_false(*args)`` elsewhere, element-wise
    over flat arrays; without gathering when one case covers every element (the usual case
    in the tube: every beam on the same family of Fig. 4, every arc short)."""
    if case.all():
        return when_true(*args)
    if not case.any():
        return when_false(*args)
    a = when_true(*(x[case] for x in args))
    b = when_false(*(x[~case] for x in args))
    out = []
    for ua, ub in zip(a, b, strict=True):
        o = np.empty(case.shape, dtype=np.result_type(ua, ub))
        o[case], o[~case] = ua, ub
        out.append(o)
    return tuple(out)


def _ell_advance(v0, s0, c0, d0, u, m1):
    """Advance the amplitude by an arc of F: v1 with F(v1|m) = F(v0|m) + u.

    Returns (v1 − v0, sin v1, cos v1, Δ(v1), D(v1) − D(v0)) with Δ(v) = √(1 − m sin²v).
    ``s0, c0, d0`` are sin v0, cos v0, Δ(v0). Short arcs (|u| ≤ 1) use the addition theorems
    of sn, cn, dn and of D, so that the differences keep full relative precision when the beam
    barely bends (a difference of two complete integrals would lose it all); long arcs take the
    amplitude of F(v0) + u directly.
    """
    return _by_case(np.abs(u) <= 1.0, _advance_short, _advance_long, v0, s0, c0, d0, u, m1)


def _advance_short(v0, sa, ca, da, u, m1):
    mm = 1.0 - m1
    sg = _ell_am(u, m1)
    ss, cs = np.sin(sg), np.cos(sg)
    ds = np.sqrt(cs * cs + m1 * ss * ss)
    den = 1.0 - mm * sa * sa * ss * ss
    s1 = (sa * cs * ds + ca * ss * da) / den
    c1 = (ca * cs - sa * ss * da * ds) / den
    d1 = (da * ds - mm * sa * ss * ca * cs) / den
    one_minus_ds = mm * ss * ss / (1.0 + ds)  # 1 − Δ(σ) without cancellation
    sin_dv = (-sa * ca * cs * one_minus_ds + ss * da * (ca * ca + sa * sa * ds)) / den
    cos_dv = (cs * (ca * ca + sa * sa * ds) + sa * ca * ss * da * one_minus_ds) / den
    dv = np.arctan2(sin_dv, cos_dv)  # |v1 − v0| ≤ |u| ≤ 1 since F(φ) ≥ φ
    dD = _ell_d(sg, m1) + sa * ss * s1
    return dv, s1, c1, d1, dD


def _advance_long(v0, _s0, _c0, _d0, u, m1):
    v1 = _ell_am(_ell_f(v0, m1) + u, m1)
    s1, c1 = np.sin(v1), np.cos(v1)
    d1 = np.sqrt(c1**2 + m1 * s1**2)
    return v1 - v0, s1, c1, d1, _ell_d(v1, m1) - _ell_d(v0, m1)


def _force_frame(fx, fy):
    """|f|, cos φ, sin φ and the base state of the pendulum u_0 = −φ − π ∈ (−π, π]."""
    f = np.hypot(fx, fy)
    safe = np.where(f > 0, f, 1.0)
    cphi = np.where(f > 0, fx / safe, 1.0)
    sphi = np.where(f > 0, fy / safe, 0.0)
    phi = np.arctan2(sphi, cphi)
    s0 = np.where(phi >= 0, 1.0, -1.0) * np.cos(0.5 * phi)  # sin(u_0/2)
    c0 = np.abs(np.sin(0.5 * phi))  # cos(u_0/2) ≥ 0
    return f, cphi, sphi, s0, c0


def _ceis_tip(kappa_s, L, k, s0, c0):
    """Closed-form tip of the elastica started with curvature ``kappa_s`` (1/mm) at the base.

    Returns (ξ, ζ, θ_L, κ_L, inflections, dκ_L/dκ_s, dξ/dκ_s, dζ/dκ_s, dθ_L/dκ_s): tip position
    in the force frame (ξ along the force), tip angle (rad), tip curvature (1/mm), the number of
    interior inflection points, the slope of the tip curvature in the base curvature (the
    Newton slope) and the tip's tangent, all in closed form from the same elliptic quantities
    (no second evaluation). All inputs are flat arrays of one shape; ``k`` = √(|f|/EI) ≥ 0.
    """
    inflectional = 4.0 * k * k * c0 * c0 - kappa_s * kappa_s > 0.0  # p² < 1
    out = _by_case(inflectional, _tip_inflectional, _tip_rotating, kappa_s, L, k, s0, c0)
    bad = ~np.isfinite(out[5])
    for v in out[6:]:
        bad |= ~np.isfinite(v)
    # a (nearly) straight beam: 0/0 under pure compression (p = 0), and the tangent's closed forms
    # cancel where the orbit hugs a separatrix; there the variation obeys δθ'' = k² cos φ δθ
    bad |= (np.abs(out[2]) < 1e-7) & (np.abs(kappa_s) * L < 1e-7) & (np.abs(out[3]) * L < 1e-7)
    if bad.any():
        cos_phi = s0[bad] ** 2 - c0[bad] ** 2
        kb, Lb = k[bad], L[bad]
        a = kb * np.sqrt(np.abs(cos_phi))
        out[5][bad] = np.where(cos_phi < 0, np.cos(a * Lb), np.cosh(a * Lb))
        out[6][bad] = 0.0
        out[7][bad] = _coshc(kb, Lb, cos_phi) * np.sign(cos_phi + (cos_phi == 0))
        out[8][bad] = _sinhc(kb, Lb, cos_phi)
    return out


def _tip_inflectional(ks, L, kk, s0, c0):
    """The oscillating orbit (p < 1): zero-curvature points may lie on the beam (Fig. 4)."""
    ka2, k2x4 = ks * ks, 4.0 * kk * kk
    two_kp = np.sqrt(ka2 + k2x4 * s0 * s0)  # 2kp
    p = two_kp / (2.0 * kk)
    m1 = (k2x4 * c0 * c0 - ka2) / k2x4
    g0 = np.arctan2(2.0 * kk * s0, ks)
    sg0, cg0 = s0 / p, ks / two_kp
    dg, sg1, cg1, d1, dD = _ell_advance(g0, sg0, cg0, c0, kk * L, m1)
    g1 = g0 + dg
    xi = -L + 2.0 * p * p * dD / kk
    zeta = -(4.0 * p / kk) * np.sin(g0 + 0.5 * dg) * np.sin(0.5 * dg)
    theta = 2.0 * (np.arctan2(p * sg1, d1) - np.arctan2(s0, c0))
    kap_l = two_kp * cg1
    # zeros of cos γ strictly inside (γ0, γ1): curvature 2kp cos γ changes sign there
    eps = 1e-9
    n_infl = np.maximum(
        0, np.floor((g1 - eps - 0.5 * np.pi) / np.pi) - np.floor((g0 + eps - 0.5 * np.pi) / np.pi)
    ).astype(np.int64)
    # dκ_L/dκ_s in closed form: κ_L = 2kp cos γ1 with F(γ1|m) = F(γ0|m) + kL, m = p²; p, γ0 and
    # m move with κ_s, and ∂F/∂m(γ1) − ∂F/∂m(γ0) = (kL − ΔD − Δ[sin γ cos γ/Δ])/(2(1 − m))
    # (ΔE = kL − m·ΔD: the 1/m terms cancel, only the separatrix m → 1 is singular)
    dp = ks / (k2x4 * p)
    dg0 = -s0 / (2.0 * kk * p * p)
    dm = 2.0 * ks / k2x4
    dFm = (kk * L - dD - (sg1 * cg1 / d1 - sg0 * cg0 / c0)) / (2.0 * np.maximum(m1, 1e-300))
    dg1 = d1 * (dg0 / c0 - dFm * dm)
    slope = 2.0 * kk * (cg1 * dp - p * sg1 * dg1)
    # the tip's tangent (dξ, dζ, dθ)/dκ_s, to move the shape with the Newton step:
    # m·∂D/∂m(γ1) − m·∂D/∂m(γ0) = (kL − (1 + m1)ΔD − Δ[sin γ cos γ/Δ])/(2 m1)
    m_dDm = (kk * L - (1.0 + m1) * dD - (sg1 * cg1 / d1 - sg0 * cg0 / c0)) / (2.0 * np.maximum(m1, 1e-300))
    d_xi = (2.0 / kk) * (dm * dD + p * p * (sg1 * sg1 / d1 * dg1 - sg0 * sg0 / c0 * dg0) + dm * m_dDm)
    d_zeta = -(2.0 / kk) * ((cg0 - cg1) * dp - p * sg0 * dg0 + p * sg1 * dg1)
    d_theta = 2.0 * (sg1 * dp + p * cg1 * dg1) / d1
    return xi, zeta, theta, kap_l, n_infl, slope, d_xi, d_zeta, d_theta


def _tip_rotating(ks, Lr, kk, s0r, c0r):
    """The rotating orbit (p ≥ 1): no inflection point."""
    ka2, k2x4 = ks * ks, 4.0 * kk * kk
    sigma = np.sign(ks)
    kp = 0.5 * np.sqrt(ka2 + k2x4 * s0r * s0r)
    moving = (sigma != 0) & (kp > 0)
    # θ'(0) = 0 on the separatrix (pure tension, or no load): the beam stays straight
    cos_u0 = c0r * c0r - s0r * s0r
    sin_u0 = 2.0 * s0r * c0r
    xr = -Lr * cos_u0
    zr = -Lr * sin_u0
    tr = np.zeros_like(ks)
    klr = np.zeros_like(ks)
    # straight beam: the variation obeys δθ'' = k² cos φ δθ (cos φ = −cos u_0), δθ'(L) = cosh(kL√cos φ)
    slope = np.cosh(kk * Lr * np.sqrt(np.maximum(-cos_u0, 0.0)))
    # a straight beam's tangent: transverse only (along ζ, ±(cosh − 1)/k² → L²/2 without force)
    d_xi, d_theta = np.zeros_like(ks), _sinhc(kk, Lr, -cos_u0)
    d_zeta = _coshc(kk, Lr, -cos_u0) * -cos_u0  # ζ = ±y: cos φ = −cos u_0 = ±1 on a straight beam
    if moving.any():
        mv = moving
        den = ka2[mv] + k2x4[mv] * s0r[mv] ** 2
        q1 = np.maximum((ka2[mv] - k2x4[mv] * c0r[mv] ** 2) / den, 0.0)
        sg, kpm, Lm = sigma[mv], kp[mv], Lr[mv]
        v0 = np.arctan2(s0r[mv], c0r[mv])
        dl0 = np.sqrt(c0r[mv] ** 2 + q1 * s0r[mv] ** 2)
        dv, sv1, cv1, dl1, dD = _ell_advance(v0, s0r[mv], c0r[mv], dl0, sg * kpm * Lm, q1)
        sin_sum = sv1 * c0r[mv] + cv1 * s0r[mv]  # sin(v1 + v0)
        xr[mv] = -Lm + 2.0 * sg * dD / kpm
        zr[mv] = -(2.0 * sg / kpm) * np.sin(dv) * sin_sum / (dl1 + dl0)
        tr[mv] = 2.0 * dv
        klr[mv] = 2.0 * sg * kpm * dl1
        # dκ_L/dκ_s: κ_L = 2σ kp Δ(v1), F(v1|q) = F(v0|q) + σ kp L, q = 1/p²; v0 is fixed by the
        # force direction, kp and q move with κ_s (as in the inflectional case)
        dkp = ks[mv] / (4.0 * kpm)
        dq = -2.0 * k2x4[mv] * ks[mv] / (den * den)
        dFm = (sg * kpm * Lm - dD - (sv1 * cv1 / dl1 - s0r[mv] * c0r[mv] / dl0)) / (2.0 * np.maximum(q1, 1e-300))
        dv1 = dl1 * (sg * Lm * dkp - dFm * dq)
        q = 1.0 - q1
        ddl1 = (-dq * sv1 * sv1 - 2.0 * q * sv1 * cv1 * dv1) / (2.0 * dl1)
        slope[mv] = 2.0 * sg * (dl1 * dkp + kpm * ddl1)
        # the tip's tangent: ξ = −L + 2σΔD/kp, ζ = −(2σ/kp)·Z, Z = (sin²v1 − sin²v0)/(Δ1 + Δ0)
        dsc = sv1 * cv1 / dl1 - s0r[mv] * c0r[mv] / dl0
        ddD = sv1 * sv1 / dl1 * dv1 + dq * (sg * kpm * Lm - (1.0 + q1) * dD - dsc) / (
            2.0 * np.maximum(q, 1e-300) * np.maximum(q1, 1e-300))
        d_xi[mv] = 2.0 * sg * (ddD / kpm - dD * dkp / (kpm * kpm))
        ddl0 = -dq * s0r[mv] ** 2 / (2.0 * dl0)
        dsum = dl1 + dl0
        Z = (sv1 * sv1 - s0r[mv] ** 2) / dsum
        dZ = (2.0 * sv1 * cv1 * dv1 - Z * (ddl1 + ddl0)) / dsum
        d_zeta[mv] = -(2.0 * sg) * (dZ / kpm - Z * dkp / (kpm * kpm))
        d_theta[mv] = 2.0 * dv1
    return xr, zr, tr, klr, np.zeros(ks.shape, dtype=np.int64), slope, d_xi, d_zeta, d_theta


def _sinhc(k, L, c):
    """δθ(L) of a straight beam whose variation obeys δθ'' = k² c δθ, δθ(0) = 0, δθ'(0) = 1."""
    a = k * np.sqrt(np.abs(c))
    aL = a * L
    small = aL < 1e-4
    safe = np.where(small, 1.0, a)
    out = np.where(c > 0, np.sinh(aL) / safe, np.sin(aL) / safe)
    return np.where(small, L * (1.0 + np.sign(c) * aL * aL / 6.0), out)


def _coshc(k, L, c):
    """∫₀ᴸ δθ ds of the straight beam of :func:`_sinhc` (its transverse tip motion)."""
    a = k * np.sqrt(np.abs(c))
    aL = a * L
    small = aL < 1e-4
    safe = np.where(small, 1.0, a * a)
    out = np.where(c > 0, (np.cosh(aL) - 1.0) / safe, (1.0 - np.cos(aL)) / safe)
    return np.where(small, 0.5 * L * L * (1.0 + np.sign(c) * aL * aL / 12.0), out)


def _elastica_tip(kappa_s, L, EI, fx, fy, *, rtol=1e-12, samples=0):
    """Integrate the elastica from the base (DOP853) for one beam: (x, y, θ_L, κ_L, inflections)."""

    def rhs(_s, z):
        st, ct = math.sin(z[0]), math.cos(z[0])
        return [z[1], (fx * st - fy * ct) / EI, ct, st]

    sol = integrate.solve_ivp(rhs, (0.0, L), [0.0, kappa_s, 0.0, 0.0], method="DOP853", rtol=rtol,
                              atol=rtol * 1e-3 * max(L, 1.0), dense_output=samples > 0)
    if not sol.success:
        raise RuntimeError(f"elastica integration failed: {sol.message}")
    th, kap, x, y = sol.y[:, -1]
    n_infl = 0
    if samples:
        curv = sol.sol(np.linspace(0.0, L, samples + 1)[1:-1])[1]
        scale = max(abs(kappa_s), abs(kap), 1.0 / L) * 1e-9
        sgn = np.sign(np.where(np.abs(curv) > scale, curv, 0.0))
        sgn = sgn[sgn != 0]
        n_infl = int(np.count_nonzero(np.diff(sgn) != 0))
    return x, y, th, kap, n_infl


@dataclass(frozen=True)
class CantileverSolution:
    """Tip of a large-deflection cantilever; unpacks as ``x_tip, y_tip, tip_angle = sol``.

    Arrays of the broadcast shape of the loads. ``x_tip``, ``y_tip`` (mm) in the beam frame
    (x along the unloaded beam, clamped at the origin) are a_i, b_i of Fig. 3; ``tip_angle``
    (rad) is θ_oi; ``base_curvature`` (1/mm) is the unknown the shooting solved for (pass it back
    as ``base_curvature_guess`` to warm-start); ``inflection_points`` counts the interior points
    of zero curvature (the case m of Fig. 4); ``residual`` is |θ'(L) − M/EI|·L (dimensionless);
    ``converged`` is False where it stayed above the tolerance (values are then the last
    iterate, finite, not NaN).
    """

    x_tip: np.ndarray
    y_tip: np.ndarray
    tip_angle: np.ndarray
    base_curvature: np.ndarray
    inflection_points: np.ndarray
    residual: np.ndarray
    converged: np.ndarray
    method: str

    def __iter__(self):
        return iter((self.x_tip, self.y_tip, self.tip_angle))


_METHODS = ("ceis", "elastica", "linear")


def _newton_base_curvature(tip_curvature, kappa0, target, L, tol, max_iter):
    """Newton (finite-difference slope, backtracking) on θ'(L)(κ_s) = target, element-wise.

    ``tip_curvature(kappa_s, idx)`` evaluates θ'(L) for the elements ``idx``. Returns
    (κ_s, |residual|·L, converged).
    """
    kap = kappa0.copy()
    g = tip_curvature(kap, np.arange(kap.size)) - target
    done = np.abs(g) * L <= tol
    step_cap = 2.0 / L  # at most two radians of base curvature·length per step
    for _ in range(max_iter):
        idx = np.flatnonzero(~done)
        if idx.size == 0:
            break
        kk, gg, Li = kap[idx], g[idx], L[idx]
        h = 1e-7 * (np.abs(kk) + 1.0 / Li)
        slope = (tip_curvature(kk + h, idx) - target[idx] - gg) / h
        slope = np.where(np.abs(slope) > 1e-12, slope, 1e-12)
        step = np.clip(-gg / slope, -step_cap[idx], step_cap[idx])
        t = np.ones_like(kk)
        best_k, best_g = kk.copy(), gg.copy()
        pending = np.ones(idx.size, dtype=bool)
        for _ in range(12):  # backtracking: accept the first step that lowers |g|
            trial = kk + t * step
            sub = np.flatnonzero(pending)
            gt = tip_curvature(trial[sub], idx[sub]) - target[idx[sub]]
            better = np.abs(gt) < np.abs(gg[sub])
            best_k[sub[better]] = trial[sub[better]]
            best_g[sub[better]] = gt[better]
            pending[sub[better]] = False
            if not pending.any():
                break
            t[pending] *= 0.5
        kap[idx], g[idx] = best_k, best_g
        stalled = pending  # no step lowered |g|: at the floor of rounding or lost
        done[idx] = (np.abs(best_g) * Li <= tol) | stalled
    res = np.abs(g) * L
    return kap, res, res <= tol



def _ceis_base_curvature(L, EI, fx, fy, target, start, tol, max_iter):
    """Newton on the CEIS tip curvature for flat arrays: (κ_s, residual, converged)."""
    f, _c, _s, s0, c0 = _force_frame(fx, fy)
    k = np.sqrt(f / EI)

    def tip_curvature(kap, idx):
        return _ceis_tip(kap, L[idx], k[idx], s0[idx], c0[idx])[3]

    return _newton_base_curvature(tip_curvature, start, target, L, tol, max_iter)


def _ceis_shape(kap, L, EI, fx, fy):
    """Tip (x, y, θ, inflections, κ_L) in the beam frame from the base curvature, flat arrays."""
    f, cphi, sphi, s0, c0 = _force_frame(fx, fy)
    xi, zeta, th, kap_l, n_infl = _ceis_tip(kap, L, np.sqrt(f / EI), s0, c0)[:5]
    return xi * cphi - zeta * sphi, xi * sphi + zeta * cphi, th, n_infl, kap_l


def large_deflection_cantilever(
    length,
    EI,
    fx,
    fy,
    moment,
    *,
    method: str = "ceis",
    base_curvature_guess=None,
    tol: float | None = None,
    max_iter: int = 50,
) -> CantileverSolution:
    """Tip of a cantilever with a large deflection under an end force and moment (eqs. 2–3).

    The beam (length ``length`` mm, stiffness ``EI`` N·mm²) is clamped at the origin along +x;
    at its free end act the force (``fx``, ``fy``) N, fixed in direction (a dead load), and the
    moment ``moment`` N·mm about +z. All inputs broadcast. Returns a :class:`CantileverSolution`
    that unpacks as ``(x_tip, y_tip, tip_angle)`` (mm, mm, rad) in the beam frame — a_i, b_i and
    θ_oi of Fig. 3.

    ``method``:

    * ``"ceis"`` — the comprehensive elliptic integral solution: the inflectional (p < 1, any
      number of inflection points, Fig. 4) and non-inflectional (p ≥ 1) closed forms, the base
      curvature solved by Newton's method; default ``tol`` 1e-12.
    * ``"elastica"`` — shooting on θ'' = (fx sin θ − fy cos θ)/EI with DOP853 (rtol 1e-12), one
      beam at a time; the check of the CEIS (the two agree to ~1e-10); default ``tol`` 1e-11.
    * ``"linear"`` — Euler–Bernoulli small-deflection beam (axial force ignored, no
      shortening); exact only in the limit of small loads.

    The starting guess is the linear-theory base curvature (M + L·fy)/EI unless
    ``base_curvature_guess`` (1/mm) is given. Where several equilibria exist (compressive loads
    beyond buckling) Newton's method follows the one connected to that guess; where it fails,
    the load is applied in ten increments (continuation) from the unloaded beam.
    """
    if method not in _METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {_METHODS}")
    arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (length, EI, fx, fy, moment)))
    shape = arrays[0].shape
    L, EIa, fxa, fya, Ma = (a.ravel().copy() for a in arrays)
    for name, v in (("length", L), ("EI", EIa)):
        if np.any(~np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f"large_deflection_cantilever: {name} must be finite and > 0")
    for name, v in (("fx", fxa), ("fy", fya), ("moment", Ma)):
        if np.any(~np.isfinite(v)):
            raise ValueError(f"large_deflection_cantilever: {name} must be finite")

    def pack(x, y, th, kap, n_infl, res, conv):
        return CantileverSolution(
            *(np.reshape(v, shape) for v in (x, y, th, kap, n_infl, res, conv)), method=method
        )

    if method == "linear":
        th = (Ma * L + 0.5 * fya * L**2) / EIa
        y = (0.5 * Ma * L**2 + fya * L**3 / 3.0) / EIa
        kap = (Ma + L * fya) / EIa
        n_infl = ((np.sign(kap) * np.sign(Ma)) < 0).astype(np.int64)
        zero = np.zeros_like(L)
        return pack(L.copy(), y, th, kap, n_infl, zero, np.ones(L.shape, dtype=bool))

    target = Ma / EIa
    if base_curvature_guess is None:
        guess = (Ma + L * fya) / EIa
    else:
        guess = np.broadcast_to(np.asarray(base_curvature_guess, dtype=float), shape).ravel().copy()
        if np.any(~np.isfinite(guess)):
            raise ValueError("large_deflection_cantilever: base_curvature_guess must be finite")

    if method == "ceis":
        tol = 1e-12 if tol is None else tol

        def solve(scale, start, sel):
            return _ceis_base_curvature(L[sel], EIa[sel], scale * fxa[sel], scale * fya[sel],
                                        scale * target[sel], start, tol, max_iter)

        def shape_of(kap, sel):
            return _ceis_shape(kap, L[sel], EIa[sel], fxa[sel], fya[sel])[:4]
    else:
        tol = 1e-11 if tol is None else tol

        def solve(scale, start, sel):
            Ls, EIs, fxs, fys = L[sel], EIa[sel], scale * fxa[sel], scale * fya[sel]

            def tip_curvature(kap, idx):
                return np.array([_elastica_tip(kv, Ls[j], EIs[j], fxs[j], fys[j])[3]
                                 for kv, j in zip(kap, idx, strict=True)])

            return _newton_base_curvature(tip_curvature, start, scale * target[sel], Ls, tol, max_iter)

        def shape_of(kap, sel):
            out = np.array([_elastica_tip(kv, L[j], EIa[j], fxa[j], fya[j], samples=400)
                            for kv, j in zip(kap, sel, strict=True)]).reshape(-1, 5)
            return out[:, 0], out[:, 1], out[:, 2], out[:, 4].astype(np.int64)

    everything = np.arange(L.size)
    kap, res, conv = solve(1.0, guess, everything)
    if not conv.all():  # continuation in the load from the unloaded (straight) beam
        bad = np.flatnonzero(~conv)
        kb = np.zeros(bad.size)
        for scale in np.linspace(0.1, 1.0, 10):
            kb, rb, cb = solve(scale, kb + 0.0, bad)
        better = rb < res[bad]
        kap[bad[better]], res[bad[better]], conv[bad[better]] = kb[better], rb[better], cb[better]
    x, y, th, n_infl = shape_of(kap, everything)
    return pack(x, y, th, kap, n_infl, res, conv)


# ------------------------------------------------------------------------------------------
# Eq. (8): tension transfer with friction
# ------------------------------------------------------------------------------------------


def corner_ratio(alpha, mu, *, deforming=True):
    """Tension ratio proximal/distal across one hole edge where the wire turns by ``alpha`` (rad).

    Force balance of a wire bent over a point with Coulomb friction (eq. 8, one factor): the
    normal force lies on the bisector of the two wire pieces, friction μ·N along the wire. While
    the beams deform the wire slides toward the base and the ratio is
    (cos α/2 + μ sin α/2)/(cos α/2 − μ sin α/2) ≥ 1; while they return it is the inverse.
    ``inf`` (``deforming``) or 0 where cos α/2 ≤ μ sin α/2: the edge self-locks.
    """
    alpha = np.asarray(alpha, dtype=float)
    mu = np.asarray(mu, dtype=float)
    if np.any(mu < 0):
        raise ValueError("corner_ratio: mu must be >= 0")
    c, s = np.cos(0.5 * alpha), np.sin(0.5 * alpha)
    num, den = c + mu * s, c - mu * s
    with np.errstate(divide="ignore"):
        ratio = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.inf)
        out = ratio if deforming else 1.0 / ratio
    return out if np.ndim(out) else float(out)


def tension_transfer(tension, alpha1, alpha2, mu, *, deforming=True):
    """Eq. (8): |F_T(M_i N_i)| from |F_T(N_{i−2} M_i)| across the two edges α1, α2 (rad) of a gap.

    ``tension`` in N, broadcast with the angles. ``deforming=True`` is the first line of eq. (8)
    (the beam is deforming, tension grows toward the base), False the second (returning).
    """
    r = corner_ratio(alpha1, mu, deforming=deforming) * corner_ratio(alpha2, mu, deforming=deforming)
    return np.asarray(tension, dtype=float) * r


# ------------------------------------------------------------------------------------------
# Eqs. (4)–(5): beam transforms in their alternating planes
# ------------------------------------------------------------------------------------------


def _beam_axes(n_beams):
    """Per beam (index 0 = beam 1 at the tip): transverse in-plane axis e_t and plane normal n."""
    odd = (np.arange(n_beams) % 2) == 0  # beam numbers 1, 3, 5, …: x–z plane
    e_t = np.where(odd[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    normal = np.where(odd[:, None], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0])  # z × e_t
    return odd, e_t, normal


def _beam_rotation(theta, odd):
    """Rotation of a beam's tip by θ about its plane normal (ẑ turns toward e_t); (..., 3, 3)."""
    c, s = np.cos(theta), np.sin(theta)
    odd = np.broadcast_to(odd, theta.shape)
    R = np.zeros(theta.shape + (3, 3))
    # x–z beams: rotation about +y; y–z beams: rotation about −x
    R[..., 0, 0] = np.where(odd, c, 1.0)
    R[..., 0, 2] = np.where(odd, s, 0.0)
    R[..., 1, 1] = np.where(odd, 1.0, c)
    R[..., 1, 2] = np.where(odd, 0.0, s)
    R[..., 2, 0] = np.where(odd, -s, 0.0)
    R[..., 2, 1] = np.where(odd, 0.0, -s)
    R[..., 2, 2] = c
    return R


def beam_transform(a, b, theta, beam_number):
    """4×4 pose of beam ``beam_number``'s tip in its base frame: eq. (5) placed in 3D by eq. (4).

    (a, b, θ) = (x_tip, y_tip, tip_angle) of the beam's 2D cantilever (mm, mm, rad). The beam's
    axis is the tube's z; odd beams (counted from the tip) bend in the x–z plane, even beams in
    the y–z plane, so eq. (4)'s alternating quarter turns (δ_i = 0) are folded into which axis
    is "in-plane". Batched over the broadcast shape of a, b, θ, beam_number.
    """
    a, b, theta, num = np.broadcast_arrays(*(np.asarray(v) for v in (a, b, theta, beam_number)))
    odd = (num.astype(int) % 2) == 1
    T = np.zeros(a.shape + (4, 4))
    T[..., :3, :3] = _beam_rotation(theta.astype(float), odd)
    T[..., 0, 3] = np.where(odd, b, 0.0)
    T[..., 1, 3] = np.where(odd, 0.0, b)
    T[..., 2, 3] = a
    T[..., 3, 3] = 1.0
    return T


# ------------------------------------------------------------------------------------------
# The tube: end loads (eqs. 9–10), tension profile (eq. 8), tip pose (eq. 11)
# ------------------------------------------------------------------------------------------

_BRANCHES = ("hysteretic", "deforming", "returning")


@dataclass(frozen=True)
class NotchedTubeState:
    """Quasi-static equilibrium of the tube (leading axes ``...`` = those of the wire pulls).

    Indices: ``w`` wire (as in ``params.wire_angles``), ``g`` = beam number − 1 (0 = beam 1 at
    the tip); segment g of a wire is the straight piece across the gap of beam g+1.

    * ``wire_pull`` (..., W) N — tension applied at the base end of each wire;
    * ``segment_tension`` (..., W, n) N — tension of each wire across each gap (0 where the wire
      does not run: distal to its anchor ring); the memory of the hysteresis;
    * ``slip`` (..., W, n) int8 — state of the ring proximal to each segment (for g = n−1 the
      base tube's edge): +1 sliding toward the base (deforming), −1 toward the tip (returning),
      0 stuck or no wire;
    * ``beam_deflection`` (..., n, 3) — (a_i, b_i, θ_oi) of each beam (mm, mm, rad), eq. (5);
    * ``base_curvature`` (..., n) 1/mm and ``inflection_points`` (..., n) of each beam's CEIS;
    * ``beam_loads`` (..., n, 3) — the in-plane end load (f_axial N, f_transverse N, M N·mm) of
      each beam in its base frame, eqs. (9)–(10), plus the tip force and weights distal to it;
    * ``ring_frames`` (..., n, 4, 4) — pose of the proximal face of ring i (index i−1) in the
      base frame; ``tip_pose`` (..., 4, 4) — distal face of ring 1, eq. (11);
    * ``backbone`` (..., 2n+2, 3) mm — centre line points from the base to the tip (base,
      base-tube end, then each beam's tip and its ring's distal face);
    * ``wire_shortening`` (..., W) mm — how much shorter each wire's path from the base tube to
      its anchor is than in the straight tube (the wire drawn out at the base while taut);
    * ``converged`` (...,) bool, ``residual`` (...,) — the last fixed-point change (relative to
      the pull and the beam length), ``iterations``; ``locked`` (...,) — a hole edge self-locks
      (cos α/2 ≤ μ sin α/2); ``branch`` — how the friction was resolved.
    """

    wire_pull: np.ndarray
    segment_tension: np.ndarray
    slip: np.ndarray
    beam_deflection: np.ndarray
    base_curvature: np.ndarray
    inflection_points: np.ndarray
    beam_loads: np.ndarray
    ring_frames: np.ndarray
    tip_pose: np.ndarray
    backbone: np.ndarray
    wire_shortening: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    locked: np.ndarray
    iterations: int
    branch: str

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position in the base frame, (..., 3) mm."""
        return self.tip_pose[..., :3, 3]

    @property
    def bending_angles(self) -> np.ndarray:
        """Total bending (rad) of the odd (x–z) and even (y–z) beams, (..., 2)."""
        th = self.beam_deflection[..., 2]
        return np.stack([th[..., 0::2].sum(-1), th[..., 1::2].sum(-1)], axis=-1)


def _tube_geometry(params):
    """What every element of a batch shares: the beam planes, the holes' in-plane coordinates
    per unit wire radius and which wire crosses which gap.

    Returns ``odd`` (n,) (beam in the x–z plane), ``unit_t`` (W, n) — the coordinate of wire w's
    hole along beam g's in-plane transverse axis e_t, per mm of wire radius — and ``crosses``
    (W, n). The holes lie in the rings' faces, so a segment stays in its beam's plane: what lies
    across the plane (the other plane's wires) is carried rigidly (module docstring).
    """
    for name in ("n_beams", "wire_angles", "wire_anchor_rings"):
        value = np.asarray(getattr(params, name))
        if value.ndim > (0 if name == "n_beams" else 1):
            raise ValueError(f"NotchedTubeParams.{name} must be the same for every element of a batch "
                             f"(it sets the layout of the solve), got shape {value.shape}")
    n = int(params.n_beams)
    odd = (np.arange(n) % 2) == 0  # beam numbers 1, 3, 5, …: x–z plane, e_t = x; even: y–z, e_t = y
    ang = np.asarray(params.wire_angles, dtype=float)
    unit_t = np.where(odd[None, :], np.cos(ang)[:, None], np.sin(ang)[:, None])  # (W, n)
    anchors = np.asarray(params.wire_anchor_rings, dtype=int)
    crosses = np.arange(1, n + 1)[None, :] >= anchors[:, None]  # (W, n)
    return odd, unit_t, crosses


def _per_element(value, lead, B, name):
    """A params field as a flat (B,) array over the batch: scalars broadcast, and the (N,) fields
    of :func:`~cj_envs.models._params.stack_params` must broadcast to the leading shape."""
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        return np.full(B, float(v))
    try:
        return np.broadcast_to(v, lead).reshape(B)
    except ValueError:
        raise ValueError(f"NotchedTubeParams.{name} has shape {v.shape}, which does not broadcast to the "
                         f"leading shape {lead} of wire_pull (one value per element of the batch)") from None


def _segments(defl, h_t):
    """Wire segments across each gap in their beam's plane, from the beam tips (B, n, 3).

    With the beam tip at (a, b) and turned by θ, the hole h_t (B, W, n) of the proximal face of
    the ring is at (a − h_t sin θ, b + h_t cos θ) in (z, e_t) and the one it runs to (distal face
    of the next ring) at (0, h_t): the segment toward the base is (h_t sin θ − a,
    h_t (1 − cos θ) − b). Returns its unit direction (d_z, d_t), its length (B, W, n) and
    cos θ, sin θ (B, 1, n).
    """
    c = np.cos(defl[:, None, :, 2])
    s = np.sin(defl[:, None, :, 2])
    seg_z = h_t * s - defl[:, None, :, 0]
    seg_t = h_t * (1.0 - c) - defl[:, None, :, 1]
    length = np.sqrt(seg_z * seg_z + seg_t * seg_t)
    return seg_z / length, seg_t / length, length, c, s


def _end_loads(T, h_t, d_z, d_t, c, s):
    """In-plane end load (f_axial, f_transverse, M) of every beam, eqs. (9)–(10), (B, n) each:
    the segment tensions along their directions, applied at the holes (moment arm R·h about the
    beam tip: (−h_t sin θ, h_t cos θ))."""
    fa = np.einsum("bwn,bwn->bn", T, d_z)
    ft = np.einsum("bwn,bwn->bn", T, d_t)
    q = T * h_t
    mz = -(np.einsum("bwn,bwn->bn", q, d_t) * s[:, 0] + np.einsum("bwn,bwn->bn", q, d_z) * c[:, 0])
    return fa, ft, mz


def _ring_ratios(d_z, d_t, c, s, mu):
    """Tension ratio across each ring (eq. 8, deforming branch), (B, W, n).

    ``ratio[..., g]`` is the cone between segment g and its proximal neighbour: the entry edge of
    ring g+1's distal face (turn angle between d and the ring axis z) times the exit edge of ring
    g+2's proximal face (between d of segment g+1 and that ring's axis (cos θ, sin θ)); for
    g = n−1 the entry edge of the base tube alone. Each edge from the half-angle tangent
    τ = tan(α/2) = sin α/(1 + cos α) (cos α = −d·axis), so that the ratio (1 + μτ)/(1 − μτ) = corner_ratio(α)
    keeps full precision at the small angles of the tube; an edge that self-locks (μτ ≥ 1)
    gives 1e300 (∞ in :func:`corner_ratio`; finite so that 0 · ratio stays 0).
    """
    tau = np.abs(d_t) / (1.0 - d_z)
    tau_out = np.abs(d_z[..., 1:] * s[..., 1:] - d_t[..., 1:] * c[..., 1:]) / (
        1.0 - d_z[..., 1:] * c[..., 1:] - d_t[..., 1:] * s[..., 1:])
    ratio = _edge_ratio(mu * tau)
    ratio[..., :-1] *= _edge_ratio(mu * tau_out)
    return np.minimum(ratio, 1e300)


def _edge_ratio(mu_tau):
    den = 1.0 - mu_tau
    return np.where(den > 0.0, (1.0 + mu_tau) / np.where(den > 0.0, den, 1.0), 1e300)


def _tension_profile(pull, memory, ratio, crosses, branch):
    """Segment tensions from the base pull through the friction cones (eq. 8), (B, W, n).

    ``ratio[..., g]`` is the cone between segment g and its proximal neighbour (segment g+1,
    or the pull itself for g = n−1): proximal/ratio ≤ T_g ≤ proximal·ratio. The hysteretic
    branch keeps each segment's memory where the cone allows it (a scan from the base, one
    gap at a time, every element of the batch at once).
    """
    if branch == "hysteretic":
        T = np.empty_like(ratio)
        proximal = pull
        for g in range(ratio.shape[-1] - 1, -1, -1):
            r = ratio[..., g]
            proximal = T[..., g] = np.minimum(np.maximum(memory[..., g], proximal / r), proximal * r)
    else:
        # a full branch: the cumulative ratio from the base (reverse cumulative product)
        cum = np.cumprod(ratio[..., ::-1], axis=-1)[..., ::-1]
        T = pull[..., None] / cum if branch == "deforming" else pull[..., None] * cum
    return np.where(crosses, T, 0.0)


def _slip(pull, memory, T, ratio, crosses, branch):
    """Slip state of each segment's proximal ring (+1 deforming, −1 returning, 0 stuck), int8."""
    if branch != "hysteretic":
        return np.broadcast_to(np.where(crosses, 1 if branch == "deforming" else -1, 0), T.shape).astype(np.int8)
    proximal = np.concatenate([T[..., 1:], pull[..., None]], axis=-1)
    slip = np.where(memory < proximal / ratio, 1, np.where(memory > proximal * ratio, -1, 0))
    return np.where(crosses, slip, 0).astype(np.int8)


def _external_loads_setup(params, lead, B, n, tip_force):
    """Point loads that are not wires, per element: the tip force plus the payload's weight
    (B, 3) N at the tip, and the weight of each ring with the beam it holds (B, n, 3) N at the
    ring's centre; ``None`` when there are none (no gravity, no tip force)."""
    g = _per_element(params.gravity_accel, lead, B, "gravity_accel") * 1e-3  # N per gram
    direction = np.asarray(params.gravity_direction, dtype=float)
    if direction.shape != (3,):
        raise ValueError("NotchedTubeParams.gravity_direction must be one (3,) vector for the whole batch")
    direction = direction / np.linalg.norm(direction)
    tip = np.zeros((B, 3))
    if tip_force is not None:
        tf = np.asarray(tip_force, dtype=float)
        if tf.shape[-1:] != (3,) or not np.all(np.isfinite(tf)):
            raise ValueError(f"tip_force must be finite with a last axis of 3 (N, base frame), got shape {tf.shape}")
        try:
            tip = np.broadcast_to(tf, lead + (3,)).reshape(B, 3).copy()
        except ValueError:
            raise ValueError(f"tip_force has shape {tf.shape}, which does not broadcast to {lead + (3,)}") from None
    if not np.any(g) and not np.any(tip):
        return None
    ring = _per_element(params.ring_mass, lead, B, "ring_mass") + _per_element(params.beam_mass, lead, B, "beam_mass")
    tip = tip + (_per_element(params.payload_mass, lead, B, "payload_mass") * g)[:, None] * direction
    weights = np.broadcast_to((ring * g)[:, None, None] * direction, (B, n, 3)).copy()
    return tip, weights


def _cross(a, b):
    """a × b over the last axis (np.cross's axis handling costs more than the arithmetic here)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _external_end_loads(defl, ext, ring_length, base_length, odd):
    """In-plane end loads (f_axial, f_transverse, M) of every beam (B, n) from the tip force and
    the ring weights ``ext`` (:func:`_external_loads_setup`) at the shape ``defl``: everything
    distal to a beam, moved to its tip and expressed in its base frame (dead loads in the base
    frame turn with the beams proximal to it; what acts across its plane is carried rigidly)."""
    tip_force, weights = ext
    frames, pose, _ = _chain_arrays(defl, ring_length, base_length)
    axis = frames[..., :3, 2]
    centres = frames[..., :3, 3] + (0.5 * ring_length)[:, None, None] * axis  # (B, n, 3)
    beam_tips = frames[..., :3, 3]
    F = tip_force[:, None, :] + np.cumsum(weights, axis=1)  # (B, n, 3): load on the body distal to beam g
    C = _cross(pose[:, None, :3, 3], tip_force[:, None, :]) + np.cumsum(_cross(centres, weights), axis=1)
    M = C - _cross(beam_tips, F)  # about each beam's tip
    R = np.empty(frames.shape[:2] + (3, 3))
    R[:, :-1] = frames[:, 1:, :3, :3]  # beam g's base: ring g+2 (index g+1) ...
    R[:, -1] = np.eye(3)  # ... and for the proximal beam the rigid base tube
    f_loc = np.einsum("bnji,bnj->bni", R, F)
    m_loc = np.einsum("bnji,bnj->bni", R, M)
    ft = np.where(odd, f_loc[..., 0], f_loc[..., 1])
    mz = np.where(odd, m_loc[..., 1], -m_loc[..., 0])  # about z × e_t
    return f_loc[..., 2], ft, mz


_AA_DEPTH = 3  # secant pairs kept by the quasi-Newton (Anderson) step across the chain


@dataclass(frozen=True)
class StaticsSetup:
    """What :func:`solve_statics` derives from the params and the tip force for a batch of
    leading shape ``lead`` before it iterates (:func:`prepare_statics`): the layout shared by
    the batch and the per-element constants as flat (B,) arrays."""

    lead: tuple[int, ...]
    odd: np.ndarray  # (n,) beam in the x–z plane
    unit_t: np.ndarray  # (W, n) hole coordinate along e_t per mm of wire radius
    crosses: np.ndarray  # (W, n) the wire crosses the gap
    L: np.ndarray  # beam length, mm
    EI: np.ndarray  # N·mm²
    mu: np.ndarray
    wire_radius: np.ndarray  # mm
    h_t: np.ndarray  # (B, W, n) hole coordinates, mm
    ring_length: np.ndarray  # mm
    base_length: np.ndarray  # mm
    ext: tuple[np.ndarray, np.ndarray] | None  # tip force (B, 3) and ring weights (B, n, 3) N, or None


def prepare_statics(params: NotchedTubeParams | None, lead: tuple[int, ...] = (), tip_force=None) -> StaticsSetup:
    """The :class:`StaticsSetup` of ``params`` (scalars or a stacked batch) for wire pulls of
    leading shape ``lead`` and the tip force ``tip_force`` ((..., 3) N or None), checked."""
    params = NotchedTubeParams() if params is None else params
    lead = tuple(int(v) for v in lead)
    odd, unit_t, crosses = _tube_geometry(params)
    n = unit_t.shape[1]
    B = int(np.prod(lead, dtype=int))
    wire_radius = _per_element(params.wire_radius, lead, B, "wire_radius")
    return StaticsSetup(
        lead=lead, odd=odd, unit_t=unit_t, crosses=crosses,
        L=_per_element(params.beam_length, lead, B, "beam_length"),
        EI=_per_element(params.EI, lead, B, "EI"),
        mu=_per_element(params.mu, lead, B, "mu"),
        wire_radius=wire_radius,
        h_t=wire_radius[:, None, None] * unit_t,
        ring_length=_per_element(params.ring_length, lead, B, "ring_length"),
        base_length=_per_element(params.base_length, lead, B, "base_length"),
        ext=_external_loads_setup(params, lead, B, n, tip_force),
    )


def solve_statics(
    wire_pull,
    params: NotchedTubeParams | None = None,
    previous: NotchedTubeState | None = None,
    *,
    tip_force=None,
    branch: str = "hysteretic",
    tol: float = 1e-10,
    max_iter: int = 100,
    accelerate: bool = True,
    engine: str = "numpy",
    setup: StaticsSetup | None = None,
    threads: int = 1,
) -> NotchedTubeState:
    """Equilibrium of the tube under the base tensions ``wire_pull`` (..., n_wires) N.

    Fixed point between the beams and the wires: given the segment tensions, each beam's end
    load is the sum over the wires crossing its gap of tension × segment direction, applied at
    the hole in the ring distal to it (eqs. 9–10), plus the tip force and the weights distal to
    it (gravity, payload); its deflection is the CEIS cantilever under that load, the direction
    depending on the deflection itself; the deflections set the angles at the hole edges and so
    the tension ratios of eq. (8); the tensions follow from the pull by propagating those ratios
    from the base toward the tip. Iterated to ``tol`` (relative change of tensions and
    deflections, and the beams' tip-moment residual), warm-started from ``previous`` when given.

    ``tip_force`` (..., 3) N, base frame, at the tip (the distal face of ring 1), broadcast to
    the leading shape; ``None`` for none. The tube's own weight and ``payload_mass`` act when
    ``params.gravity_accel`` > 0 (along ``params.gravity_direction``).

    The iteration (module docstring, "Solver"): each sweep evaluates every beam's CEIS once at
    its current base curvature, with the Newton slope dκ_L/dκ_s in closed form, and takes one
    Newton step on it; the sweep map over (base curvatures, beam tips) is accelerated by a
    quasi-Newton step across the coupled chain (Anderson's multisecant update, depth 3,
    per element, safeguarded: an element whose step is not finite or does not lower its
    residual falls back to the plain sweep for that iteration). ``accelerate=False`` runs the
    plain sweeps (the reference the tests compare against). After ``max_iter // 2`` sweeps an
    element still iterating solves every beam to convergence at each sweep (the slow, robust
    fallback).

    Batched: every beam of every element of ``wire_pull``'s leading axes is solved at once, and
    each element stops at its own convergence (it leaves the batch when its residual reaches
    ``tol``), so an element's result does not depend on what else is in the batch — the batch
    of one is the single solve. ``params`` may be a :func:`~cj_envs.models._params.stack_params`
    batch: its per-element fields (``E``, ``mu``, ``beam_thickness``, ``wire_radius``, …, shape
    ``(N,)``) broadcast to the leading shape; the layout (``n_beams``, ``wire_angles``,
    ``wire_anchor_rings``, ``gravity_direction``) is shared.

    ``branch``: ``"hysteretic"`` (default) keeps each segment's previous tension where friction
    can hold it (stiff-wire Coulomb model, the module docstring) — pass the last state as
    ``previous`` at every step, ``None`` meaning the tube at rest, unloaded; ``"deforming"`` /
    ``"returning"`` give eq. (8)'s two branches everywhere (no memory used). Non-convergence is
    reported per element in ``converged`` / ``residual`` (the last iterate is returned, finite),
    never as NaN; ``iterations`` is the most any element took.

    ``engine``: ``"numpy"`` (default) is the reference implementation below; ``"numba"`` runs
    the same solve compiled, one element at a time in scalar loops
    (:mod:`cj_envs.models._notched_tube_kernels`, ``pip install 'cj_envs[fast]'``), a mirror of
    this code with its own R_F, R_D and Jacobi amplitude in place of scipy's; ``"auto"`` picks
    numba when it is importable. ``tests/test_notched_tube_numba.py`` keeps the two the same
    (they agree to within the solver tolerance on a hysteresis loop, random pulls with stacked
    randomized params and a failing element).

    ``threads`` (numba only, default 1): a batch of at least 256 elements is split over that
    many of numba's threads (:func:`~cj_envs.models._engines.parallel_chunks`); each element is
    solved on its own, so the bits are those of ``threads=1``.

    ``setup``: what the solve derives from ``params`` and ``tip_force`` before it iterates
    (:func:`prepare_statics`); a caller that solves the same params every step (a backend)
    prepares it once and passes it, and ``tip_force`` is then that setup's.
    """
    params = NotchedTubeParams() if params is None else params
    if branch not in _BRANCHES:
        raise ValueError(f"unknown branch {branch!r}; choose one of {_BRANCHES}")
    if not (tol > 0 and int(max_iter) >= 1):
        raise ValueError(f"solve_statics needs tol > 0 and max_iter >= 1, got tol={tol}, max_iter={max_iter}")
    max_iter = int(max_iter)
    pull = np.asarray(wire_pull, dtype=float)
    W = params.n_wires
    if pull.ndim == 0 or pull.shape[-1] != W:
        raise ValueError(f"wire_pull must have a last axis of {W} wires (N), got shape {pull.shape}")
    if not np.isfinite(pull).all() or (pull < 0).any():
        raise ValueError("wire_pull must be finite and >= 0 N (a wire cannot push)")
    lead = pull.shape[:-1]
    if setup is None:
        setup = prepare_statics(params, lead, tip_force)
    elif setup.lead != lead:
        raise ValueError(f"setup was prepared for the leading shape {setup.lead}, wire_pull has {lead}")
    odd, crosses = setup.odd, setup.crosses
    n = odd.size
    B = setup.L.size
    P = pull.reshape(B, W)
    L, EI, mu, h_t, ext = setup.L, setup.EI, setup.mu, setup.h_t, setup.ext

    if previous is not None:
        if previous.segment_tension.shape != lead + (W, n):
            raise ValueError(f"previous state has shape {previous.segment_tension.shape[:-2]} but "
                             f"wire_pull has leading shape {lead}")
        memory = previous.segment_tension.reshape(B, W, n)
        defl = previous.beam_deflection.reshape(B, n, 3)
        kap = previous.base_curvature.reshape(B, n)
        T0 = memory
    else:
        memory = np.zeros((B, W, n))
        defl = np.zeros((B, n, 3))
        defl[..., 0] = L[:, None]
        kap = np.zeros((B, n))
        T0 = np.where(crosses, P[:, :, None], 0.0)
    engine = resolve_engine(engine)
    threads = check_threads(threads, engine, "solve_statics")
    if engine == "numba":
        return _solve_numba(pull, setup, P, memory, defl, kap, T0, branch, tol, max_iter, accelerate, threads)

    # the results, filled as elements converge (or at the end)
    out = {
        "T": np.zeros((B, W, n)), "ratio": np.ones((B, W, n)), "length": np.zeros((B, W, n)),
        "defl": defl.copy(), "kap": kap.copy(), "n_infl": np.zeros((B, n), dtype=np.int64),
        "loads": np.zeros((B, n, 3)), "residual": np.full(B, np.inf), "iterations": np.zeros(B, dtype=np.int64),
    }
    # the iterate u = (κ_s·L, a/L, b/L, θ) per beam, (B, n, 4): dimensionless, so that one
    # tolerance and one secant fit weigh curvatures, positions and angles alike
    u = np.empty((B, n, 4))
    u[..., 0] = kap * L[:, None]
    u[..., 1:3] = defl[..., :2] / L[:, None, None]
    u[..., 3] = defl[..., 2]
    work = {"idx": np.arange(B), "P": P, "memory": memory, "T": T0, "u": u, "L": L, "EI": EI,
            "mu": mu, "h_t": h_t, "tscale": np.maximum(P.max(axis=-1), 1e-3)}
    if ext is not None:
        work["tip_force"], work["weights"] = ext
        work["ring_length"], work["base_length"] = setup.ring_length, setup.base_length
    use_aa = bool(accelerate)
    m_hist = 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for it in range(1, max_iter + 1):
            w = work
            Ba = w["idx"].size
            Lb = w["L"][:, None]
            u = w["u"]
            kap_it = u[..., 0] / Lb
            defl_it = u[..., 1:].copy()
            defl_it[..., :2] *= Lb[..., None]
            # the tensions of the current shape, then the end loads they and the weights make
            d_z, d_t, length, c, s = _segments(defl_it, w["h_t"])
            ratio = _ring_ratios(d_z, d_t, c, s, w["mu"][:, None, None])
            T = _tension_profile(w["P"], w["memory"], ratio, crosses, branch)
            fa, ft, mz = _end_loads(T, w["h_t"], d_z, d_t, c, s)
            if ext is not None:
                ea, et, em = _external_end_loads(defl_it, (w["tip_force"], w["weights"]), w["ring_length"],
                                                 w["base_length"], odd)
                fa, ft, mz = fa + ea, ft + et, mz + em
            EIf = np.broadcast_to(w["EI"][:, None], (Ba, n)).ravel()
            Lf = np.broadcast_to(Lb, (Ba, n)).ravel()
            f, cphi, sphi, s0, c0 = _force_frame(fa.ravel(), ft.ravel())
            fallback = it > max_iter // 2
            if not fallback:
                # every beam's CEIS once at its current base curvature, one Newton step on
                # θ'(L) = M/EI with the closed-form slope
                k0 = kap_it.ravel()
                xi, zeta, th, kap_l, n_infl, slope, d_xi, d_zeta, d_th = _ceis_tip(k0, Lf, np.sqrt(f / EIf), s0, c0)
                g = kap_l - mz.ravel() / EIf
                slope = np.where(np.abs(slope) > 1e-12, slope, 1e-12)
                dk = np.clip(-g / slope, -2.0 / Lf, 2.0 / Lf)
                k_new = k0 + dk
                beam_res = (np.abs(g) * Lf).reshape(Ba, n).max(axis=1)
                # the shape moved along its closed-form tangent with the step: beams and wires
                # converge together
                xi = xi + d_xi * dk
                zeta = zeta + d_zeta * dk
                th = th + d_th * dk
            else:  # fallback for hard cases: every beam solved to convergence at each sweep
                k_new, res_b, _ok = _ceis_base_curvature(Lf, EIf, fa.ravel(), ft.ravel(), mz.ravel() / EIf,
                                                        kap_it.ravel(), 1e-12, 30)
                xi, zeta, th, kap_l, n_infl = _ceis_tip(k_new, Lf, np.sqrt(f / EIf), s0, c0)[:5]
                beam_res = res_b.reshape(Ba, n).max(axis=1)
                use_aa, m_hist = False, 0
            x = xi * cphi - zeta * sphi
            y = xi * sphi + zeta * cphi
            new_defl = np.stack([x, y, th], axis=-1).reshape(Ba, n, 3)
            n_infl = n_infl.reshape(Ba, n)
            # G(u): the sweep's image of the iterate
            Gu = np.empty_like(u)
            Gu[..., 0] = k_new.reshape(Ba, n) * Lb
            Gu[..., 1:3] = new_defl[..., :2] / Lb[..., None]
            Gu[..., 3] = new_defl[..., 2]
            fres = Gu - u
            change_T = np.abs(T - w["T"]).max(axis=(1, 2)) / w["tscale"]
            change_d = np.abs(fres[..., 1:]).max(axis=(1, 2))
            residual = np.maximum(np.maximum(change_T, change_d), beam_res)
            residual = np.where(np.isfinite(residual), residual, np.inf)
            done = residual <= tol
            if it == max_iter:
                done[:] = True
            if done.any():
                sel = np.flatnonzero(done)
                rows = w["idx"][sel]
                out["T"][rows] = T[sel]
                out["ratio"][rows] = ratio[sel]
                out["length"][rows] = length[sel]
                out["defl"][rows] = new_defl[sel]
                out["kap"][rows] = k_new.reshape(Ba, n)[sel]
                out["n_infl"][rows] = n_infl[sel]
                out["loads"][rows] = np.stack([fa[sel], ft[sel], mz[sel]], -1)
                out["residual"][rows] = residual[sel]
                out["iterations"][rows] = it
                if done.all():
                    break
            # the next iterate: the plain sweep G(u), or the quasi-Newton step from the last
            # secant pairs (ΔF, ΔG) that best cancels the sweep's change f = G(u) − u
            nxt = Gu
            fl = fres.reshape(Ba, -1)
            if use_aa and m_hist > 0:
                dF = fl[:, None, :] - w["F_hist"][:, :m_hist]  # (Ba, m, 4n)
                dG = Gu.reshape(Ba, 1, -1) - w["G_hist"][:, :m_hist]
                A = np.einsum("bik,bjk->bij", dF, dF)
                A += (1e-12 * np.trace(A, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(m_hist)
                rhs = np.einsum("bik,bk->bi", dF, fl)
                gamma = np.linalg.solve(A, rhs[..., None])[..., 0]
                step = Gu.reshape(Ba, -1) - np.einsum("bi,bik->bk", gamma, dG)
                # a step that is not finite, or an iterate worse than the last: plain sweep
                ok = np.all(np.isfinite(step), axis=1) & (residual < 2.0 * w["res_prev"])
                nxt = np.where(ok[:, None], step, Gu.reshape(Ba, -1)).reshape(Ba, n, 4)
            if use_aa:
                if "F_hist" not in w:
                    w["F_hist"] = np.zeros((Ba, _AA_DEPTH, fl.shape[1]))
                    w["G_hist"] = np.zeros((Ba, _AA_DEPTH, fl.shape[1]))
                w["F_hist"] = np.concatenate([fl[:, None], w["F_hist"][:, :-1]], axis=1)
                w["G_hist"] = np.concatenate([Gu.reshape(Ba, 1, -1), w["G_hist"][:, :-1]], axis=1)
                m_hist = min(m_hist + 1, _AA_DEPTH)
            w["res_prev"] = residual
            w["u"], w["T"] = nxt, T
            if done.any():
                keep = np.flatnonzero(~done)
                work = {key: v[keep] for key, v in w.items()}

    T = out["T"]
    slip = _slip(P, memory, T, out["ratio"], crosses, branch)
    shortening = np.where(crosses, L[:, None, None] - out["length"], 0.0).sum(axis=-1)
    locked = (out["ratio"] >= 1e300).any(axis=(1, 2))
    residual = out["residual"]
    converged = residual <= tol
    defl = out["defl"]
    frames, tip, backbone = _chain_arrays(defl, setup.ring_length, setup.base_length)
    return NotchedTubeState(
        wire_pull=pull.copy(),
        segment_tension=T.reshape(lead + (W, n)),
        slip=slip.reshape(lead + (W, n)),
        beam_deflection=defl.reshape(lead + (n, 3)),
        base_curvature=out["kap"].reshape(lead + (n,)),
        inflection_points=out["n_infl"].reshape(lead + (n,)),
        beam_loads=out["loads"].reshape(lead + (n, 3)),
        ring_frames=frames.reshape(lead + (n, 4, 4)),
        tip_pose=tip.reshape(lead + (4, 4)),
        backbone=backbone.reshape(lead + (2 * n + 2, 3)),
        wire_shortening=shortening.reshape(lead + (W,)),
        converged=converged.reshape(lead),
        residual=residual.reshape(lead),
        locked=locked.reshape(lead),
        iterations=int(out["iterations"].max()),
        branch=branch,
    )


def _numba_kernels():
    return load_kernels("cj_envs.models._notched_tube_kernels", "the notched tube")


def _kernel_array(a, dtype=None):
    """``a`` as the kernel takes every array: C-contiguous and writable (numba compiles another
    specialization for read-only or strided arrays)."""
    if a.flags.c_contiguous and a.flags.writeable and (dtype is None or a.dtype == dtype):
        return a
    return np.array(a, dtype=dtype, order="C")


def _solve_numba(pull, setup, P, memory, defl, kap, T0, branch, tol, max_iter, accelerate,
                 threads=1) -> NotchedTubeState:
    """:func:`solve_statics` from its checked inputs on the numba engine: the kernel solves
    every element (the sweep loop above, mirrored) and returns the state's arrays."""
    kern = _numba_kernels()
    B, W = P.shape
    n = setup.odd.size
    lead = setup.lead
    f64 = _kernel_array
    ext = setup.ext
    if ext is None:
        tip_force, weights = np.zeros((0, 3)), np.zeros((0, n, 3))
    else:
        tip_force, weights = f64(ext[0]), f64(ext[1])
    args = (f64(P), f64(memory), f64(T0), f64(defl), f64(kap), f64(setup.L), f64(setup.EI), f64(setup.mu),
            f64(setup.wire_radius), f64(setup.ring_length), f64(setup.base_length), f64(setup.unit_t),
            f64(setup.crosses), f64(setup.odd), tip_force, weights, kern.BRANCH_CODES[branch], float(tol), max_iter,
            bool(accelerate))
    chunks = parallel_chunks(B, threads)
    (T, slip, beam_defl, kap_out, n_infl, loads, frames, tip, backbone, shortening, residual, locked,
     iters) = kern.solve_batch_parallel(*args, chunks) if chunks > 1 else kern.solve_batch(*args)
    return NotchedTubeState(
        wire_pull=pull.copy(),
        segment_tension=T.reshape(lead + (W, n)),
        slip=slip.reshape(lead + (W, n)),
        beam_deflection=beam_defl.reshape(lead + (n, 3)),
        base_curvature=kap_out.reshape(lead + (n,)),
        inflection_points=n_infl.reshape(lead + (n,)),
        beam_loads=loads.reshape(lead + (n, 3)),
        ring_frames=frames.reshape(lead + (n, 4, 4)),
        tip_pose=tip.reshape(lead + (4, 4)),
        backbone=backbone.reshape(lead + (2 * n + 2, 3)),
        wire_shortening=shortening.reshape(lead + (W,)),
        converged=(residual <= tol).reshape(lead),
        residual=residual.reshape(lead),
        locked=locked.reshape(lead),
        iterations=int(iters.max()) if B else 0,
        branch=branch,
    )


def _chain_arrays(defl, ring_length, base_length):
    """:func:`_chain` with the ring and base lengths as (B,) arrays.

    Each beam and the ring distal to it make one 4×4 step (all built at once); the chain of the
    steps from the base is one matrix product per beam.
    """
    B, n = defl.shape[:2]
    step = beam_transform(defl[..., 0], defl[..., 1], defl[..., 2], np.arange(1, n + 1))  # (B, n, 4, 4)
    step[..., :3, 3] += ring_length[:, None, None] * step[..., :3, 2]  # then along the ring's axis
    pose = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
    pose[:, 2, 3] = base_length
    base_end = pose[:, :3, 3].copy()
    after = np.empty((B, n, 4, 4))  # distal face of each ring
    for g in range(n - 1, -1, -1):  # from the proximal beam n to beam 1
        pose = after[:, g] = pose @ step[:, g]
    frames = after.copy()
    frames[..., :3, 3] -= ring_length[:, None, None] * after[..., :3, 2]
    points = np.empty((B, 2 * n + 2, 3))
    points[:, 0] = 0.0
    points[:, 1] = base_end
    points[:, 2::2] = frames[:, ::-1, :3, 3]  # beam tips, from the proximal beam n to beam 1
    points[:, 3::2] = after[:, ::-1, :3, 3]
    return frames, pose, points


# ------------------------------------------------------------------------------------------
# Eq. (12): the friction experiment; the loading protocol of §4.2
# ------------------------------------------------------------------------------------------


def friction_coefficient(m1, m2, alpha1, alpha2):
    """Friction coefficient μ from the critical state of the paper's friction bench, eq. (12).

    A wire passes two hole edges where it turns by ``alpha1`` and ``alpha2`` (rad) and carries
    the weights of ``m1`` and ``m2`` (kg, or any common unit) at its ends; ``alpha2`` is raised
    until the wire is about to slip toward the heavier side, where m_heavy/m_light =
    r(α1)·r(α2) with r the corner ratio of eq. (8). Eq. (12) solves that quadratic in μ; as
    printed it has m2 the heavier mass. We evaluate the same root in the algebraically equal
    form 2|m1 − m2| cos(α1/2) cos(α2/2) / (B + √(B² − (m1 − m2)² sin α1 sin α2)),
    B = (m1 + m2) sin((α1 + α2)/2), which is symmetric in the masses and has no 0/0 at m1 = m2
    (μ = 0). Batched; raises ValueError for non-positive masses or angles outside (0, π).
    """
    m1, m2, a1, a2 = (np.asarray(v, dtype=float) for v in (m1, m2, alpha1, alpha2))
    if np.any(m1 <= 0) or np.any(m2 <= 0):
        raise ValueError("friction_coefficient: masses m1, m2 must be > 0")
    for name, a in (("alpha1", a1), ("alpha2", a2)):
        if np.any(a <= 0) or np.any(a >= np.pi):
            raise ValueError(f"friction_coefficient: {name} must be in (0, π) rad")
    B = (m1 + m2) * np.sin(0.5 * (a1 + a2))
    disc = B**2 - (m1 - m2) ** 2 * np.sin(a1) * np.sin(a2)
    if np.any(disc < 0):
        raise ValueError("friction_coefficient: no real μ for these masses and angles (eq. 12)")
    mu = 2.0 * np.abs(m1 - m2) * np.cos(0.5 * a1) * np.cos(0.5 * a2) / (B + np.sqrt(disc))
    return mu if mu.ndim else float(mu)


@dataclass(frozen=True)
class HysteresisLoop:
    """Tip positions along a load-unload sequence (``hysteresis_loop``)."""

    masses: np.ndarray  # (K,) kg hung on the wire, in the order applied
    pulls: np.ndarray  # (K,) N
    tip_positions: np.ndarray  # (K, 3) mm, base frame
    loading: np.ndarray  # (K,) bool: True on the way up (including the peak)
    converged: np.ndarray  # (K,) bool

    def branches(self):
        """(masses, loading tips, unloading tips) on the loading branch's mass grid (ascending);
        the unloading tips are None when the two branches do not share that grid."""
        up = self.loading
        m_up, t_up = self.masses[up], self.tip_positions[up]
        m_dn = self.masses[~up][::-1]
        t_dn = self.tip_positions[~up][::-1]
        # the peak belongs to both branches
        m_dn = np.append(m_dn, m_up[-1])
        t_dn = np.concatenate([t_dn, t_up[-1:]])
        return m_up, t_up, t_dn if np.allclose(m_dn, m_up) else None

    def area(self, axis: int = 0) -> float:
        """Area enclosed in the (pull N, tip coordinate mm) plane, N·mm (≥ 0 when hysteretic)."""
        up = self.loading
        x_up, p_up = self.tip_positions[up, axis], self.pulls[up]
        x_dn = np.concatenate([self.tip_positions[up, axis][-1:], self.tip_positions[~up, axis]])
        p_dn = np.concatenate([self.pulls[up][-1:], self.pulls[~up]])
        return float(abs(np.trapezoid(x_up, p_up) + np.trapezoid(x_dn, p_dn)))


def hysteresis_loop(
    params: NotchedTubeParams | None = None,
    *,
    max_mass: float = 1.5,
    step: float = 0.1,
    wire: int = 0,
    gravity: float = STANDARD_GRAVITY,
) -> HysteresisLoop:
    """The paper's protocol (§4.2): hang 0 → ``max_mass`` kg by ``step`` on one wire, then unload.

    ``wire`` indexes ``params.wire_angles`` (0: the +x wire). Quasi-static, hysteretic branch,
    each load warm-started (and remembered) from the previous one.
    """
    params = NotchedTubeParams() if params is None else params
    if not 0 <= wire < params.n_wires:
        raise ValueError(f"wire = {wire} must index one of the {params.n_wires} wires")
    if step <= 0 or max_mass <= 0:
        raise ValueError("max_mass and step must be > 0 kg")
    n_up = int(round(max_mass / step))
    up = np.arange(n_up + 1) * step
    masses = np.concatenate([up, up[-2::-1]])
    pulls = masses * gravity
    tips = np.empty((masses.size, 3))
    conv = np.empty(masses.size, dtype=bool)
    state = None
    for i, tension in enumerate(pulls):
        command = np.zeros(params.n_wires)
        command[wire] = tension
        state = solve_statics(command, params, state)
        tips[i], conv[i] = state.tip_position, bool(state.converged)
    loading = np.arange(masses.size) <= n_up
    return HysteresisLoop(masses, pulls, tips, loading, conv)
