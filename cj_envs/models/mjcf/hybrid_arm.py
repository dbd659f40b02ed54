"""MJCF of the shaft-driven rigid-flexible hybrid arm (MODELS.md §S) from :class:`HybridArmParams`.

A discretised rod on an insertion slide, in the analytic model's world frame (the arm along +z,
gravity along −y, disk 0 at z = insertion + ``base_length``):

* ``carriage``: the insertion carriage on the slide ``insertion`` (along z), held by the position
  actuator ``insertion_drive`` (ctrl = insertion in m); it carries the rigid base stretch and
  the base plate (disk 0), where the shafts enter.
* the backbone: each 12.5 mm inter-disk unit cut into ``links_per_unit`` = k links of length
  h = ℓ/k, joined by N = n·k joints at the midpoints s_i = (i − ½) h (the midpoint rule of
  :mod:`cj_envs.models.mjcf.helical`: a constant-curvature unit's chord polygon then puts its end
  within ℓθ²/(24k²) of the arc). Body ``link{i}`` turns on joint ``bend{i}``; disk j (j = 1…n)
  is the body ``disk{j}`` welded half a link after joint j·k, so it sits exactly at arc length
  jℓ, and the last link is a half link ending at the distal disk.
* bending: a **ball joint** per link, stiffness EI_u/h = k·EI_u/ℓ (N·m/rad; EI_u the analytic
  unit's, backbone plus the flexible shafts passing it, :attr:`HybridArmParams.unit_EI`, so the
  shafts' own bending stiffness is in the joints). MuJoCo's ball spring is isotropic and acts
  on the rotation vector, as the PCC model's EI·φ does.
* torsion (``torsion="elastic"``, default): the ball also resists twist with EI_u/h, so a
  **twist hinge** ``twist{i}`` about the link's axis in series with it makes the joint's
  torsional compliance h/GJ: 1/k_t = h/GJ − h/EI_u (GJ of the backbone alone, G = E/(2(1+ν)),
  as :func:`~cj_envs.models.hybrid_arm_cosserat.torsional_stiffness`; GJ < EI_u always for the
  paper's arm, else the params are refused). This is the Cosserat model's rod.
  ``torsion="rigid"``: two hinges ``bend{i}_x``/``bend{i}_y`` with EI_u/h each and no twist (the
  PCC model's torsion-free arcs); the hinge order alternates from joint to joint so that the
  Cardan twist of a hinge pair (≈ φ_x φ_y/2 per joint) cancels between neighbours.
* the six shafts: spatial tendons ``shaft{label}`` through one site per disk at the shaft's
  hole (wiring radius and angle, in the disk frame), from disk 0 to the shaft's termination
  disk: straight chords between consecutive holes, frictionless where they pass a disk (a
  spatial tendon's force is the tension along each straight span) -- exactly the analytic
  model's shafts. (A link chain shortens the chords more than the arc does, ℓθ²/(12k²) per
  unit: the backend corrects the joint stiffnesses for it from the tensions it applies, see
  :mod:`cj_envs.backends.mujoco_hybrid_arm`.) Each is pulled by the tendon motor ``motor{label}`` (ctrl = tension at the
  arm's base in N; gear −1 because a positive tendon force would push). The guide-tube friction
  (motor → base, :func:`~cj_envs.models.hybrid_arm.transmitted_tension`) is applied by the backend
  before ctrl, as the analytic backend applies it before the statics.
* masses lumped as the analytic model lumps them: each disk body carries
  :attr:`HybridArmParams.disk_point_masses` (disk + half of each adjacent backbone unit); the
  wrist's mass sits at its centroid on the pitch link (on the pitch axis line, so roll does
  not move it).
* the rigid wrist (when ``params.has_wrist``): body ``wrist_pitch`` on hinge ``pitch`` (the
  distal disk's x axis; positive turns the jaws from +z towards −y), ``wrist_roll`` on hinge
  ``roll`` about the pitch link (``pitch_link_length`` from the disk), jaws ``jaw_left`` /
  ``jaw_right`` on hinges ``grip_left`` / ``grip_right`` (± grip/2) with sites ``jaw_left_tip``,
  ``jaw_right_tip`` at ``jaw_length``: the D-H chain of
  :func:`~cj_envs.models.hybrid_arm.wrist_kinematics`, held by position actuators ``pitch_drive``,
  ``roll_drive``, ``grip_left_drive``, ``grip_right_drive`` (ctrl in rad). The site ``tip`` (on
  ``wrist_roll``) is the tip frame of the closed jaws (z = approach direction).
* optional surgical scene (:class:`PortScene`): a trocar cannula (a ring of boxes) around the
  insertion axis and a soft tissue block (a rigid box on three spring slides), both with Coulomb
  friction on elliptic cones and MuJoCo's noslip post-solve; only then are contacts on (the
  arm's disks, link envelopes and jaws against the scene, never against each other).

Units: SI -- metres, kilograms, newtons, seconds (MuJoCo's), converted from the params' mm, g,
N·mm²: lengths × 1e-3, masses g × 1e-3, EI N·mm² × 1e-9 → N·m², so EI/h is N·m/rad.

Dynamics. Two uses, chosen by ``quasi_static``:

* quasi-static (default; the backend runs every control step to rest): the arm's real
  inertias (2.4 g disks at up to 0.16 m from the base: ~1e-4 kg·m² on the first joint) against
  joint stiffnesses of ~0.4 N·m/rad give slow, lightly damped modes that take thousands of
  steps to settle, and its small links fast ones that need tiny steps. Only the rest state
  matters, so the dynamics are rescaled without changing it: every mass is multiplied by
  ``mass_scale`` (1e-4) and gravity divided by it (the weights m·g stay the paper's), and every
  DOF gets an **armature** a = k/ω² that then dominates its inertia (ω = ``omega``, 1500 rad/s)
  and a **damping** c = 2ζk/ω (ζ = ``damping_ratio``, 1.5, overdamped), k the DOF's spring (the
  joint stiffness, or the position actuator's kp). The ``timestep`` 1 ms gives ω·dt = 1.5;
  damping is integrated implicitly (``integrator="implicitfast"``), so each step is close to a
  damped Jacobi step towards rest. Neither armature, damping nor the mass scale changes the rest
  state: the dynamic model below, with real masses and gravity, sways and comes to rest within
  0.05 mm of the quasi-static model's rest (``tests/test_mujoco_hybrid_arm.py``). The links,
  jaws and carriage carry 1e-8 kg of *weightless* mass (``gravcomp`` cancels their weight) since
  MuJoCo needs positive inertias; with a scene, 1e-5 kg, which contacts need (see ``_CONTACT``).
  The dynamic model without a scene leaves the 1e-8 kg carriers their weight (no gravcomp,
  :func:`carriers_weightless`).
* dynamic (``quasi_static=False``, the envs' ``dynamic=True``): real masses and gravity; an
  armature a = k/ω² with ω = ``omega`` (default there 400 rad/s) caps the frequency of the
  stiff small-link modes (the arm's first modes, a few Hz, keep their real inertia: the
  armature adds < 1 % to it), and a stiffness-proportional damping c = 2ζk/ω_s (ζ =
  ``damping_ratio`` 0.05 at ω_s = ``sway_omega`` 27 rad/s, the arm's first sway mode, 4.3 Hz
  measured from the tip's spectrum; material and bearing damping are not in the paper) gives a
  visible sway that decays in about a second; the faster modes are damped more (ζ grows with
  their frequency). The ``timestep`` is 20/3 ms (3 steps per 20 ms control step).

Stability (both uses). Springs are explicit in MuJoCo's ``implicitfast`` and damping implicit.
Every DOF's damping is its spring times β = 2ζ/ω_d (ω_d = ``omega`` quasi-static, ``sway_omega``
dynamic), Rayleigh stiffness-proportional damping, so the undamped modes of (M, K) are the
damped ones; a mode of frequency ω then steps as v' = (v − hω²x)/(1 + βω²h), x' = x + hv',
which is stable when ω²(h² − 2βh) < 4. Below h = 2β (7.4 ms for the dynamic defaults, 4 ms for
the quasi-static ones) that holds at every frequency; above it only up to ω = 2/√(h² − 2βh),
and the armature's cap ω is what keeps the fastest modes there. :func:`stability_margin`
gives ω²(h² − 2βh)/4 (< 1: stable) and the generator refuses a model at ≥ 1. Gravity's and
the shafts' geometric stiffness are outside this argument, so keep h below 2β: over 300 random
control steps the dynamic model stays finite at 4, 5 and 6.67 ms (margin < 0) and diverges at
10 ms even with ω = 300 rad/s (margin 0.58). Accuracy against a 0.5 ms step (same ω), tip over 300 random control steps
(``HybridArmReach-v0``, sway std 21 mm): median / p95 difference 1.07 / 2.05 mm at 4 ms, 1.35 /
2.61 mm at 5 ms, 1.72 / 3.38 mm at 6.67 ms.

Elements (every one named): bodies ``carriage``, ``link{i}``, ``disk{j}``, ``wrist_pitch``,
``wrist_roll``, ``jaw_left``, ``jaw_right``, ``target`` (a mocap marker), ``tissue`` (scene);
joints ``insertion``, ``bend{i}`` (``bend{i}_x``, ``bend{i}_y`` when rigid), ``twist{i}``,
``pitch``, ``roll``, ``grip_left``, ``grip_right``, ``tissue_x|y|z``; sites
``shaft{label}_disk{j}``, ``tip``, ``jaw_left_tip``, ``jaw_right_tip``; tendons ``shaft{label}``;
actuators ``motor{label}``, ``insertion_drive``, ``pitch_drive``, ``roll_drive``,
``grip_left_drive``, ``grip_right_drive``; cameras ``side``, ``top``, ``front``; geoms
``disk{j}_geom``, ``link{i}_envelope``, ``link{i}_backbone``, ``tissue_block``,
``cannula{k}``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import NamedTuple
from xml.sax.saxutils import quoteattr

import numpy as np

from cj_envs.models.hybrid_arm import HybridArmParams, wrist_kinematics
from cj_envs.models.hybrid_arm_cosserat import torsional_stiffness

__all__ = ["DYNAMIC_TIMESTEP", "stability_margin", "carrier_mass", "carriers_weightless", "TORSION_MODES",
           "ArmChainConstants", "PortScene", "arm_chain_constants", "hybrid_arm_mjcf", "shaft_name", "motor_name"]

#: ``torsion=`` choices: the Cosserat rod's finite GJ, or the PCC model's torsion-free arcs
TORSION_MODES = ("elastic", "rigid")

_MM = 1e-3  # m per mm
_G = 1e-3  # kg per g
# Contacts with the tissue (the block's geom has priority, so its parameters decide): a 2 ms
# time constant (2 timesteps, MuJoCo's stability floor) and impedance 0.9999. MuJoCo's soft
# contacts are springs relative to the contact's effective mass, which the settle's rescaled
# dynamics make tiny: with 1e-8 kg carriers a jaw sank 4 mm into the tissue at 0.016 N, and a
# shorter time constant chattered and never settled; a longer one (4-10 ms) let capsules sink
# through the block's edge and jam there (contact forces of ~10^3 N). The contact bodies
# therefore carry 10 mg of weightless mass (gravcomp cancels exactly its weight, so no rest state
# changes); the contact still gives ~1 mm at 0.15 N on a link envelope, in series with the
# mount's 2 mm/N. Friction (tissue and cannula) uses elliptic cones and MuJoCo's noslip
# post-solve (``_FRICTION_OPTIONS``): with pyramidal cones and no noslip the soft friction let
# the pressed arm creep along the block without end (settle at its cap, force drifting), and a
# frictional cannula never settled; with them both settle (scripts/bench_mujoco_hybrid_arm.py
# --contact). The cannula's contacts have the tissue's 2 ms time constant too: with MuJoCo's
# default 20 ms the disks resting on its wall took the settle 290 steps (median over 240 random
# port-env steps, p95 472), with 2 ms 168 (p95 427), no more steps unsettled (7 vs 6 of 240).
_CONTACT = 'solref="0.002 1" solimp="0.99 0.9999 0.0005"'
_CANNULA_TIMECONST = 0.002  # s
#: the <option> attributes of a model with a scene: elliptic friction cones, noslip iterations
_FRICTION_OPTIONS = 'cone="elliptic" noslip_iterations="10"'
_EPS_KG = 1e-8  # kg, weightless (gravcomp): carriers of the links, jaws, carriage and disks
_SCENE_EPS_KG = 1e-5  # kg, the same with a scene (contact needs the mass; it slows the settle ~5x)


#: s, the dynamic model's default step: 3 per 20 ms control step (stable below 2β = 7.4 ms)
DYNAMIC_TIMESTEP = 0.02 / 3


def stability_margin(timestep: float, omega: float, damping_ratio: float, damping_omega: float) -> float:
    """ω²(h² − 2βh)/4 with β = 2ζ/ω_d: below 1 every mode up to ``omega`` (rad/s) is stable
    with explicit springs and implicit stiffness-proportional damping at step h =
    ``timestep`` (s); ζ = ``damping_ratio`` at ``damping_omega`` (rad/s). See the module docstring."""
    beta = 2.0 * damping_ratio / damping_omega
    return omega**2 * (timestep**2 - 2.0 * beta * timestep) / 4.0


def carriers_weightless(quasi_static: bool, scene: PortScene | None) -> bool:
    """Whether gravcomp cancels the carriers' weight: in the quasi-static model (whose rescaled
    masses make 1e-8 kg matter) and with a scene (1e-5 kg carriers); not in the dynamic model
    without one, where their weight is ~1e-5 of the arm's."""
    return quasi_static or scene is not None


def carrier_mass(scene: PortScene | None) -> float:
    """kg of weightless mass every arm body carries (see the contact note above)."""
    return _EPS_KG if scene is None else _SCENE_EPS_KG



def shaft_name(label: int) -> str:
    """The tendon of the paper's shaft ``label`` (1-6)."""
    return f"shaft{label}"


def motor_name(label: int) -> str:
    """The tendon motor of the paper's shaft ``label``."""
    return f"motor{label}"


class ArmChainConstants(NamedTuple):
    """The discretised chain's constants from the params (SI), shared by the XML and the backend
    (which sets them as model fields when only materials or masses change)."""

    links_per_unit: int
    n_links: int
    link_length: float  # m, h = ℓ/k
    joint_unit: np.ndarray  # (N,) int: the unit (0-based) each joint lies in
    bend_stiffness: np.ndarray  # (N,) N·m/rad, EI_u/h
    twist_stiffness: np.ndarray  # (N,) N·m/rad of the series twist hinge (elastic torsion); inf if rigid
    disk_masses: np.ndarray  # (n+1,) kg (index 0, the base plate, is on the carriage)
    wrist_mass: float  # kg


def arm_chain_constants(params: HybridArmParams, links_per_unit: int = 1,
                        torsion: str = "elastic") -> ArmChainConstants:
    """The chain's stiffnesses and masses for ``params`` (see the module docstring); raises
    ``ValueError`` for what the chain cannot represent."""
    if isinstance(links_per_unit, bool) or not isinstance(links_per_unit, (int, np.integer)) or links_per_unit < 1:
        raise ValueError(f"links_per_unit must be an integer >= 1, got {links_per_unit!r}")
    if torsion not in TORSION_MODES:
        raise ValueError(f"torsion must be one of {TORSION_MODES}, got {torsion!r}")
    k = int(links_per_unit)
    n = params.n_units
    N = n * k
    h = params.disk_spacing / k  # mm
    joint_unit = ((np.arange(1, N + 1) - 0.5) // k).astype(int)  # joint i at s = (i − ½) h
    EI = np.asarray(params.unit_EI, dtype=float)  # N·mm²
    bend = EI[joint_unit] / h * _MM  # N·mm/rad → N·m/rad
    if torsion == "elastic":
        GJ = float(torsional_stiffness(params))
        if not GJ < EI.min():
            raise ValueError(f"backbone GJ = {GJ:.4g} N·mm² is not below every unit's EI (min {EI.min():.4g} N·mm²): "
                             "the ball joint's own torsion would be stiffer than GJ; use torsion='rigid' or a "
                             "smaller backbone_GJ")
        compliance = h / GJ - h / EI[joint_unit]  # mm/(N·mm) per joint
        twist = 1.0 / compliance * _MM
    else:
        twist = np.full(N, np.inf)
    return ArmChainConstants(
        links_per_unit=k, n_links=N, link_length=h * _MM, joint_unit=joint_unit, bend_stiffness=bend,
        twist_stiffness=twist, disk_masses=np.asarray(params.disk_point_masses, dtype=float) * _G,
        wrist_mass=float(params.wrist_mass) * _G,
    )


@dataclasses.dataclass(frozen=True)
class PortScene:
    """The surgical scene of ``cj_envs/HybridArmReachPort-v0`` (mm, N/mm, world frame).

    A trocar cannula: ``cannula_segments`` boxes on a circle of inner radius
    ``cannula_radius`` round the insertion (z) axis, from ``cannula_z`` over ``cannula_length``
    (the arm's disks, 14 mm across, pass with ``cannula_radius`` − 7 mm of clearance). A tissue
    block: a box of half sizes ``tissue_half_size`` centred at ``tissue_centre``, rigid itself
    but mounted on three spring slides of stiffness ``tissue_stiffness`` (the whole block's
    compliance, lumped), with contact friction ``tissue_friction``; the cannula's wall has Coulomb
    friction ``cannula_friction`` (0.1, a lubricated steel trocar's order; not measured for
    this robot).
    """

    cannula_z: float = 20.0
    cannula_length: float = 30.0
    cannula_radius: float = 7.8
    cannula_segments: int = 12
    tissue_centre: tuple[float, float, float] = (0.0, 0.0, 182.0)
    tissue_half_size: tuple[float, float, float] = (14.0, 30.0, 6.0)
    tissue_stiffness: float = 0.5  # N/mm per axis
    tissue_friction: float = 0.3
    cannula_friction: float = 0.1

    def __post_init__(self) -> None:
        for name in ("cannula_length", "cannula_radius", "tissue_stiffness"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PortScene.{name} must be finite and > 0, got {v!r}")
        for name in ("tissue_friction", "cannula_friction"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"PortScene.{name} must be finite and >= 0, got {v!r}")
        if not (isinstance(self.cannula_segments, int) and self.cannula_segments >= 6):
            raise ValueError(f"PortScene.cannula_segments must be an integer >= 6, got {self.cannula_segments!r}")
        for name in ("tissue_centre", "tissue_half_size"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"PortScene.{name} must be 3 finite numbers (mm), got {getattr(self, name)!r}")
        if np.any(np.asarray(self.tissue_half_size) <= 0):
            raise ValueError(f"PortScene.tissue_half_size must be > 0, got {self.tissue_half_size!r}")


def _v(*xs: float) -> str:
    return " ".join(f"{x:.9g}" for x in xs)


def _quat(R: np.ndarray) -> str:
    """MJCF quaternion (w x y z) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    if w > 1e-6:
        x, y, z = (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)
    else:  # a half turn: the axis from the diagonal
        i = int(np.argmax(np.diag(R)))
        q = np.zeros(3)
        q[i] = math.sqrt(max(0.0, 1.0 + 2 * R[i, i] - np.trace(R))) / 2.0
        for j in range(3):
            if j != i:
                q[j] = (R[i, j] + R[j, i]) / (4 * q[i])
        x, y, z = q
    return _v(w, x, y, z)


def _camera(name: str, eye: np.ndarray, target: np.ndarray, fovy: float, up: tuple[float, float, float]) -> str:
    z = eye - target
    z = z / np.linalg.norm(z)
    x = np.cross(np.asarray(up, dtype=float), z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return f'<camera name="{name}" pos="{_v(*eye)}" xyaxes="{_v(*x, *y)}" fovy="{fovy:g}"/>'


def hybrid_arm_mjcf(
    params: HybridArmParams,
    *,
    links_per_unit: int = 1,
    torsion: str = "elastic",
    gravity: bool = True,
    quasi_static: bool = True,
    timestep: float | None = None,
    omega: float | None = None,
    damping_ratio: float | None = None,
    mass_scale: float = 1e-4,
    sway_omega: float = 27.0,
    wrist_kp: float = 100.0,
    insertion_kp: float = 1e5,
    max_tension: float = 100.0,
    scene: PortScene | None = None,
    model_name: str | None = None,
) -> str:
    """The MJCF (XML text) of the hybrid arm; see the module docstring for the design.

    ``links_per_unit`` links per 12.5 mm unit (≥ 1); ``torsion`` ``"elastic"`` (GJ) or
    ``"rigid"``; ``gravity`` along −y; ``quasi_static`` the rescaled dynamics for settling
    (``mass_scale``, ``omega`` default 1500 rad/s, ``damping_ratio`` 1.5, ``timestep`` 1 ms) or,
    False, real-time dynamics (``omega`` 400 rad/s, ``damping_ratio`` 0.05 at ``sway_omega``,
    ``timestep`` 20/3 ms; :func:`stability_margin` must be < 1);
    ``wrist_kp`` N·m/rad and ``insertion_kp`` N/m the position drives' stiffnesses;
    ``max_tension`` N the shaft motors' control range; ``scene`` a :class:`PortScene`.
    """
    c = arm_chain_constants(params, links_per_unit, torsion)
    timestep = (1e-3 if quasi_static else DYNAMIC_TIMESTEP) if timestep is None else timestep
    omega = (1500.0 if quasi_static else 400.0) if omega is None else omega
    damping_ratio = (1.5 if quasi_static else 0.05) if damping_ratio is None else damping_ratio
    scale = mass_scale if quasi_static else 1.0
    for name, value in (("timestep", timestep), ("omega", omega), ("damping_ratio", damping_ratio),
                        ("mass_scale", scale), ("sway_omega", sway_omega), ("wrist_kp", wrist_kp),
                        ("insertion_kp", insertion_kp),
                        ("max_tension", max_tension)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    if scene is not None and not isinstance(scene, PortScene):
        raise TypeError(f"scene must be a PortScene or None, got {type(scene).__name__}")
    n, k, N, h = params.n_units, c.links_per_unit, c.n_links, c.link_length
    eps_kg = carrier_mass(scene)

    damping_omega = omega if quasi_static else sway_omega
    margin = stability_margin(timestep, omega, damping_ratio, damping_omega)
    if margin >= 1.0:
        raise ValueError(f"timestep = {timestep:g} s is unstable with omega = {omega:g} rad/s and damping_ratio = "
                         f"{damping_ratio:g} at {damping_omega:g} rad/s: omega^2 (h^2 - 2 beta h) / 4 = {margin:.3g} "
                         f">= 1 (beta = 2 damping_ratio / {damping_omega:g}); take a smaller timestep or omega")

    def dof(stiff: float, spring: bool = True) -> str:
        s = f'stiffness="{stiff:.9g}" ' if spring else ""
        return f'{s}armature="{stiff / omega**2:.9g}" damping="{2 * damping_ratio * stiff / damping_omega:.9g}"'

    def inertial(m: float | None, radius: float, length: float, pos_z: float = 0.0, extra: bool = False) -> str:
        # None: a carrier body of no mass in the analytic model (a link, a jaw): 1e-8 kg, its weight
        # cancelled (gravcomp on the body), so it adds inertia only -- far below the armatures
        if m is None:
            m, radius, length = eps_kg, max(radius, 5 * _MM), max(length, 5 * _MM)
        else:
            m = m * scale + (eps_kg if extra else 0.0)
        izz = m * radius**2 / 2
        ixx = max(m * (radius**2 / 4 + length**2 / 12), 0.51 * izz)  # A + B >= C with rounding
        return f'<inertial pos="0 0 {pos_z:.9g}" mass="{m:.9g}" diaginertia="{_v(ixx, ixx, izz)}"/>'

    r_w = params.wiring_radius * _MM
    r_d = 0.5 * params.disk_diameter * _MM
    t_d = params.disk_thickness * _MM
    r_env = r_w + 0.5 * params.shaft_diameter * _MM  # the shaft bundle's envelope
    holes = params.hole_offsets * _MM  # (m, 3)
    labels = params.shaft_labels
    ends = params.shaft_end_disks
    arm_contact = 'contype="1" conaffinity="0"' if scene is not None else 'contype="0" conaffinity="0"'
    vis = 'contype="0" conaffinity="0" group="1"'

    lines: list[str] = []
    depth = 0

    def add(text: str) -> None:
        lines.append("  " * (depth + 2) + text)

    def open_body(text: str) -> None:
        nonlocal depth
        add(text)
        depth += 1

    def close_body() -> None:
        nonlocal depth
        depth -= 1
        add("</body>")

    def hole_sites(j: int) -> None:
        for s, label in enumerate(labels):
            if j <= ends[s]:
                add(f'<site name="{shaft_name(label)}_disk{j}" pos="{_v(*holes[s])}" size="{0.25 * _MM:g}" '
                    'rgba="0.9 0.6 0.1 1"/>')

    base = params.base_length * _MM
    open_body('<body name="carriage" pos="0 0 0" gravcomp="1">')
    add(f'<joint name="insertion" type="slide" axis="0 0 1" {dof(insertion_kp, spring=False)}/>')
    add(inertial(None, r_d, base, 0.5 * base))
    add(f'<geom name="base_stretch" type="cylinder" fromto="0 0 {-0.03:g} 0 0 {base:.9g}" size="{0.6 * r_d:.9g}" '
        f'{vis} rgba="0.3 0.3 0.32 1" mass="0"/>')
    add(f'<geom name="disk0_geom" type="cylinder" pos="0 0 {base:.9g}" size="{r_d:.9g} {0.5 * t_d:.9g}" '
        f'{vis} rgba="0.35 0.35 0.4 1" mass="0"/>')
    open_body(f'<body name="disk0" pos="0 0 {base:.9g}">')
    hole_sites(0)
    close_body()
    for i in range(1, N + 1):
        pos = f"0 0 {base + 0.5 * h:.9g}" if i == 1 else f"0 0 {h:.9g}"
        open_body(f'<body name="link{i}" pos="{pos}" gravcomp="1">')
        kb, kt = float(c.bend_stiffness[i - 1]), float(c.twist_stiffness[i - 1])
        if torsion == "elastic":
            # MuJoCo allows a hinge before a ball in one body (not after): R = Rz(twist) · R_ball
            add(f'<joint name="twist{i}" type="hinge" axis="0 0 1" {dof(kt)}/>')
            add(f'<joint name="bend{i}" type="ball" {dof(kb)}/>')
        else:
            axes = [("x", "1 0 0"), ("y", "0 1 0")]
            for a, axis in (axes if i % 2 else axes[::-1]):
                add(f'<joint name="bend{i}_{a}" type="hinge" axis="{axis}" {dof(kb)}/>')
        last = i == N
        length = 0.5 * h if last else h
        add(inertial(None, r_w, length, 0.5 * length))
        add(f'<geom name="link{i}_backbone" type="capsule" fromto="0 0 0 0 0 {length:.9g}" '
            f'size="{0.5 * params.backbone_diameter * _MM:.9g}" {vis} rgba="0.75 0.75 0.8 1" mass="0"/>')
        if scene is not None:
            add(f'<geom name="link{i}_envelope" type="capsule" fromto="0 0 {0.1 * length:.9g} 0 0 {0.9 * length:.9g}" '
                f'size="{r_env:.9g}" {arm_contact} rgba="0 0 0 0" mass="0"/>')
        if i % k == 0:
            j = i // k
            gc = eps_kg / (eps_kg + float(c.disk_masses[j]) * scale)  # cancels the carrier's weight only
            open_body(f'<body name="disk{j}" pos="0 0 {0.5 * h:.9g}" gravcomp="{gc:.9g}">')
            add(inertial(float(c.disk_masses[j]), r_d, t_d, extra=True))
            add(f'<geom name="disk{j}_geom" type="cylinder" size="{r_d:.9g} {0.5 * t_d:.9g}" {arm_contact} '
                f'group="0" rgba="0.55 0.6 0.7 1" mass="0"/>')
            hole_sites(j)
            if last:
                _wrist(params, c, add, open_body, close_body, dof, inertial, wrist_kp, arm_contact, scale, eps_kg)
            close_body()
    for _ in range(N):
        close_body()
    close_body()  # carriage

    tendons = []
    for s, label in enumerate(labels):
        path = "".join(f'<site site="{shaft_name(label)}_disk{j}"/>' for j in range(int(ends[s]) + 1))
        tendons.append(f'    <spatial name="{shaft_name(label)}" width="{0.3 * _MM:g}" rgba="0.15 0.35 0.85 1">'
                       f'{path}</spatial>')
    actuators = [f'    <motor name="{motor_name(label)}" tendon="{shaft_name(label)}" gear="-1" ctrllimited="true" '
                 f'ctrlrange="0 {max_tension:g}"/>' for label in labels]
    actuators.append(f'    <position name="insertion_drive" joint="insertion" kp="{insertion_kp:.9g}"/>')
    if params.has_wrist:
        for joint in ("pitch", "roll", "grip_left", "grip_right"):
            actuators.append(f'    <position name="{joint}_drive" joint="{joint}" kp="{wrist_kp:.9g}"/>')

    L = (params.overall_length + params.wrist_length) * _MM
    # the arm reaches ~L sideways at full bend; its insertion adds up to 60 mm along z
    centre = np.array([0.0, -0.1 * L, 0.75 * L])
    cameras = [
        _camera("side", centre + np.array([1.8 * L, 0.4 * L, 0.15 * L]), centre, 45, (0.0, 1.0, 0.0)),
        _camera("top", centre + np.array([0.0, 2.4 * L, 0.05 * L]), centre, 45, (1.0, 0.0, 0.0)),
        _camera("front", centre + np.array([1.5 * L, 1.0 * L, 2.0 * L]), centre, 45, (0.0, 1.0, 0.0)),
    ]
    if not carriers_weightless(quasi_static, scene):
        # real masses and no scene: the carriers' weight (28 bodies × 1e-8 kg, ~1e-5 of the arm's)
        # is left on; gravcomp's per-body Jacobians cost ~9 µs of a ~100 µs step
        lines = [re.sub(r' gravcomp="[^"]*"', "", line) for line in lines]
    scene_lines = _scene(scene, omega) if scene is not None else []
    g = float(params.gravity_accel) / scale if gravity else 0.0  # the weights m·g stay the paper's
    label = model_name or f"hybrid_arm_{n}disks_{k}links_per_unit_{torsion}"
    floor_y = -1.1 * L
    return "\n".join([
        f"<mujoco model={quoteattr(label)}>",
        "  <!-- generated by cj_envs.models.mjcf.hybrid_arm from HybridArmParams; SI units (m, kg, N, s) -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:g}" integrator="implicitfast" gravity="0 {-g:.9g} 0"'
        f'{"" if scene is None else " " + _FRICTION_OPTIONS}>',
        *(['    <flag contact="disable"/>'] if scene is None else []),
        "  </option>",
        f'  <statistic center="{_v(*centre)}" extent="{1.2 * L:.9g}"/>',
        '  <visual><global offwidth="1280" offheight="960"/><headlight ambient="0.45 0.45 0.45"/>'
        '<map znear="0.005"/></visual>',
        '  <asset><texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.95 0.97" rgb2="0.62 0.68 0.75" '
        'width="64" height="64"/></asset>',
        "  <worldbody>",
        '    <light name="key" pos="0.2 0.4 0.2" dir="-0.5 -1 -0.3" directional="true"/>',
        f'    <geom name="floor" type="plane" size="{_v(2 * L, 2 * L, 0.01)}" pos="0 {floor_y:.9g} {0.5 * L:.9g}" '
        f'quat="0.7071068 -0.7071068 0 0" contype="0" conaffinity="0" rgba="0.72 0.72 0.7 1"/>',
        *["    " + cam for cam in cameras],
        '    <body name="target" mocap="true" pos="0 0 -1">',
        f'      <geom name="target_marker" type="sphere" size="{2.5 * _MM:.9g}" contype="0" conaffinity="0" '
        'rgba="0.1 0.75 0.2 0.7"/>',
        "    </body>",
        *scene_lines,
        *lines,
        "  </worldbody>",
        "  <tendon>",
        *tendons,
        "  </tendon>",
        "  <actuator>",
        *actuators,
        "  </actuator>",
        "</mujoco>",
    ])


def _wrist(params, c, add, open_body, close_body, dof, inertial, wrist_kp, arm_contact, scale, eps_kg) -> None:  # noqa: PLR0913
    """The rigid wrist on the distal disk (or the tip site alone when the arm has none)."""
    if not params.has_wrist:
        add(f'<site name="tip" pos="0 0 0" size="{0.6 * _MM:g}" rgba="0.85 0.1 0.1 1"/>')
        return
    zero = wrist_kinematics(np.eye(4), params, 0.0, 0.0, 0.0)
    # at zero angles every wrist body's frame is the distal disk's (moved along z): the D-H frames'
    # axes, in the disk frame, are then their axes in the bodies too
    R2 = zero["roll_frame"][:3, :3]
    tip_rot = zero["tip_frame"][:3, :3]
    Lp, Lj = params.pitch_link_length * _MM, params.jaw_length * _MM
    jaw_axis, jaw_dir = R2[:, 2], R2[:, 1]  # jaw hinges about z2; closed jaws along y2
    m_w = c.wrist_mass * scale + eps_kg  # at the centroid, on the pitch link's axis
    open_body(f'<body name="wrist_pitch" pos="0 0 0" gravcomp="{eps_kg / m_w:.9g}">')
    add(f'<joint name="pitch" type="hinge" axis="1 0 0" {dof(wrist_kp, spring=False)}/>')
    add(f'<inertial pos="0 0 {0.5 * params.wrist_length * _MM:.9g}" mass="{m_w:.9g}" '
        f'diaginertia="{_v(*([m_w * (1.5 * _MM) ** 2] * 3))}"/>')
    add(f'<geom name="pitch_link_geom" type="capsule" fromto="0 0 0 0 0 {Lp:.9g}" size="{1.6 * _MM:.9g}" '
        f'{arm_contact} rgba="0.3 0.32 0.36 1" mass="0"/>')
    open_body(f'<body name="wrist_roll" pos="0 0 {Lp:.9g}" gravcomp="1">')
    add(f'<joint name="roll" type="hinge" axis="0 0 1" {dof(wrist_kp, spring=False)}/>')
    add(inertial(None, 1.0 * _MM, 0.0))
    add(f'<site name="tip" pos="{_v(*(Lj * jaw_dir))}" quat="{_quat(tip_rot)}" size="{0.6 * _MM:g}" '
        'rgba="0.85 0.1 0.1 1"/>')
    for side, sign in (("left", 1.0), ("right", -1.0)):
        open_body(f'<body name="jaw_{side}" pos="0 0 0" gravcomp="1">')
        add(f'<joint name="grip_{side}" type="hinge" axis="{_v(*(sign * jaw_axis))}" {dof(wrist_kp, spring=False)}/>')
        add(inertial(None, 0.5 * _MM, 0.0))
        add(f'<geom name="jaw_{side}_geom" type="capsule" fromto="0 0 0 {_v(*(0.97 * Lj * jaw_dir))}" '
            f'size="{0.9 * _MM:.9g}" {arm_contact} rgba="0.7 0.55 0.2 1" mass="0"/>')
        add(f'<site name="jaw_{side}_tip" pos="{_v(*(Lj * jaw_dir))}" size="{0.4 * _MM:g}" rgba="0.9 0.2 0.2 1"/>')
        close_body()
    close_body()
    close_body()


def _scene(scene: PortScene, omega: float) -> list[str]:
    """The cannula (a ring of boxes) and the tissue block on spring slides, as worldbody lines;
    the block is an oscillator of the model's ``omega`` (rad/s), damped at ζ = 1.5, so it is stable
    at the model's step (its β = 3/ω: 2 ms quasi-static, 7.5 ms dynamic) and settles like the arm."""
    out = []
    segs = scene.cannula_segments
    r_in = scene.cannula_radius * _MM
    wall = 1.0 * _MM
    half_w = r_in * math.tan(math.pi / segs) * 1.05
    z0 = (scene.cannula_z + 0.5 * scene.cannula_length) * _MM
    for q in range(segs):
        a = 2 * math.pi * q / segs
        x, y = (r_in + wall) * math.cos(a), (r_in + wall) * math.sin(a)
        out.append(f'    <geom name="cannula{q}" type="box" pos="{_v(x, y, z0)}" euler="0 0 {a:.9g}" '
                   f'size="{_v(wall, half_w, 0.5 * scene.cannula_length * _MM)}" contype="0" conaffinity="1" '
                   f'priority="1" solref="{_CANNULA_TIMECONST:g} 1" '
                   f'condim="3" friction="{scene.cannula_friction:g} 0.005 0.0001" rgba="0.55 0.55 0.6 0.35"/>')
    cx, cy, cz = (v * _MM for v in scene.tissue_centre)
    hx, hy, hz = (v * _MM for v in scene.tissue_half_size)
    k = scene.tissue_stiffness / _MM  # N/m
    mass = k / omega**2  # the block's mass: 0.22 g quasi-static (omega 1500), 3.1 g dynamic (400)
    damping = 2 * 1.5 * k / omega
    mu = scene.tissue_friction
    out += [
        f'    <body name="tissue" pos="{_v(cx, cy, cz)}" gravcomp="1">',
        *[f'      <joint name="tissue_{a}" type="slide" axis="{axis}" stiffness="{k:.9g}" damping="{damping:.9g}"/>'
          for a, axis in (("x", "1 0 0"), ("y", "0 1 0"), ("z", "0 0 1"))],
        f'      <inertial pos="0 0 0" mass="{mass:.9g}" diaginertia="{_v(*([mass * hx * hx] * 3))}"/>',
        f'      <geom name="tissue_block" type="box" size="{_v(hx, hy, hz)}" contype="0" conaffinity="1" '
        f'condim="3" priority="1" friction="{mu:g} 0.005 0.0001" {_CONTACT} '
        'rgba="0.85 0.45 0.45 0.55" mass="0"/>',
        "    </body>",
    ]
    return out
