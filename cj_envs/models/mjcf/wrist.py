"""MJCF of the pneumatic forceps wrist (MODELS.md §W) from :class:`WristParams`.

A discretised spring: the joint's length L is cut into ``n_links`` segments of length h = L/n. A
fixed ``base`` (the first half segment, on the end of the 10 mm shaft) and ``n_links`` rigid
links are joined by ``n_links`` **ball joints** ``bend{i}`` at the segment midpoints
s_i = (i − ½) h (the midpoint rule: the last link is a half segment ending at the tip), so a
uniform bend puts the tip on the arc of constant curvature that eq. (2) assumes. Balls, not
hinge pairs: the spring is round and bends in any direction δ; a ball turns about the moment's
axis and builds no Cardan twist. The spring keeps its length (the paper's joint does): no
axial DOF.

Stiffness (so that the chain's elastic wire forces are K(q) of eq. (5)):

* the energy ½ θ² (E_sI_s/L + Σ_i E_wI_w/(L + X_i)) is, at small θ (Σ_i X_i = 0), that of a
  rod of bending stiffness E_sI_s + 4 E_wI_w; n equal springs in series carrying the same
  moment give each ball joint **k_j = n (E_sI_s + 4 E_wI_w)/L** (the discretised-rod rule);
* the rest of eq. (5) — the wires' bending energy grows as their free length L + X_i shortens,
  ½ θ² Σ_i E_wI_w (1/(L + X_i) − 1/L), a θ⁴ term (1.8 % of the wire part at 60°, 5 % at 100°) —
  has no MuJoCo element (joint stiffness is linear); the backend adds its force on the wires to
  the cylinder actuators' (:func:`wire_stiffness_correction`), so the chain's static wire forces
  are the full K(q).

Wires: four spatial tendons ``wire1`` … ``wire4`` at radius r and angles 0, 90, 180, 270°
(wire i at π/2·(i − 1), the order of eq. (2)), from an anchor on the base plate (z = 0) through a
site δ before and one δ after every ball joint to the tip, each driven by a tendon force
actuator ``cylinder{i}`` (ctrl = the cylinder force of eq. (1), N; positive pushes the wire, i.e.
lengthens it, the sign of X and F in eq. (4)). The wire displacement X_i of eq. (2) is the
tendon's length change. Across a ball turned by φ a wire at lever arm ρ spans
2δ cos(φ/2) − 2ρ sin(φ/2): the differential length of an opposite pair is 4nρ sin(φ/2), eq. (2)'s
2rθ to within φ²/24 (0.13 % at n = 10 and 100°); both wires of a pair also shorten by
n δ φ²/2 (common mode: 1.9 % of rθ at 60° with the default 6 links, 1.1 % at 100° with 10;
δ = 1.5 r tan(θ_max/2n), the smallest site spacing whose spans stay positive to θ_max with
margin). Eq. (3) (differences of opposite wires) removes the common mode.

Drive dynamics of eq. (4). The sliding friction D e^{2μθ} is each wire tendon's
**frictionloss** (N; the backend sets it from θ every internal step). The cylinders' moving mass
m (rod, piston, wire) and viscous coefficient C enter in one of two ways (``rod_dynamics``):

* ``"joints"`` (default): reflected onto the ball joints as **armature** a_j = 2 n r² m and
  **damping** c_j = 2 n r² C. A uniform bend θ·(cos δ, sin δ) moves the rods by X = B b, whose
  kinetic energy ½ m |Ẋ|² = ½ (2 r² m) |ḃ|² is what n joints turning by b/n each carry with
  armature a_j (Σ ½ a_j |ḃ/n|² = ½ (a_j/n) |ḃ|²), and the same for the damping: the bend the
  wires impose (the same moment at every joint) has exactly the analytic model's inertia and
  damping. The mass matrix stays diagonal in the joints, which makes a step ~2.3× cheaper than
  the coupled form below (measured at 10 links on 2 shared cores: 42 vs 97 µs per MuJoCo step);
* ``"tendons"``: the mass as each tendon's **armature** (kg: the kinetic energy ½ m Ẋ²), C as
  its **damping** (N·s/m = 1e3 N·s/mm) — the physical coupling, for any bend. The chain's own
  DOFs then get a little armature and damping so that its internal modes (bends that change no
  wire length) are stable at 1 ms: c_j = dt·k_j and a_j = c_j dt/2 (each internal mode of the
  semi-implicit step contracts by |λ| = 1/√3 per step); for a uniform bend those add a_j/n and
  c_j/n per bending axis, taken off the tendons' (per axis the tendons give 2r² m and 2r² C).

With ``"joints"`` the slow mode (ω = √(k/(2r²m)) ≈ 343 rad/s, damping ratio ≈ 7) is
heavily overdamped and its fast time constant m/C = 0.2 ms is far below the step; implicit
damping keeps it stable (ω·dt = 0.34).

Stop: each ball has a cone limit θ_max/n (``range``), so a uniform bend stops at θ_max in every
direction (the analytic model's hard stop |b| ≤ θ_max).

Friction and stop are MuJoCo constraints, soft by design: a constraint of impedance d and time
constant τ lets a held DOF slip at v = (1 − d)/d · a/b (a: the acceleration the load would give
it, b = 2/(d τ)). With MuJoCo's defaults (d = 0.9, τ = 0.02 s) the wires crept at ~0.5 m/s
under the cylinders' 26-30 N, i.e. friction did not hold at all. Both use ``solimp`` d = 0.9999
(MuJoCo's largest) and the ``solref`` of :func:`constraint_solref`: MuJoCo's stiffest standard
reference (τ = 2 dt, ζ = 1) divided by the share s = a/(a + dt·c) of a constraint's acceleration
that survives the implicit damping (1/6 at 1 ms, 1/26 at 5 ms). Without that division the stop
gave way (six balls at the stop under 30 N: 103.8° at 1 ms, 116° at 5 ms instead of 100°, never
at rest); with it the chain settles on the stop (99.65°, 63-89 steps, measured) and the friction
creep is ~1e-4 of the load's speed scale where the analytic model sticks exactly.

Units: SI — metres, kilograms, newtons, seconds (MuJoCo's own), converted from the params' mm,
N, N·mm²: lengths × 1e-3, E·I N·mm² × 1e-6 → N·m², stiffness N·mm/rad × 1e-3 → N·m/rad,
C N·s/mm × 1e3 → N·s/m.

Integration: ``timestep`` h up to :data:`MAX_TIMESTEP` (10 ms; the backend's default 5 ms, the
analytic simulator's 1 ms for the one-rate scheme), ``implicitfast`` (joint and tendon damping
implicit: the rods' viscous time constant m/C = 0.2 ms is far below the step, which an explicit
damping term would not survive). Stability at large h with ``"joints"``: the joint spring is
explicit, the damping implicit, so a joint of armature a, damping c and stiffness k is stable for
h² k < 4a + 2hc, i.e. h < 2c/k ≈ 85 ms (c/k = 42 ms, the slow bending mode); the pneumatics'
gas spring (n p A²/V ≈ 2 N/mm per rod against C = 0.1 N·s/mm) is coupled explicitly once per
MuJoCo step, stable for h < 2C/k_gas ≈ 0.1 s. Accuracy is what limits h: the slow mode's phase
error grows like h/τ (the dynamic tables of results/MUJOCO_WRIST.md). Contacts off (no geometry
touches); ``solver="Newton"`` (with the stiff constraint references above PGS needed ~30
iterations per step; Newton converges in ~2); gravity off by default (the analytic model has
none; ``gravity=True`` adds the spring's weight, ``spring_mass``).

Elements (every one named): bodies ``shaft`` (static, visual), ``base``, ``link{i}``
(i = 1…n), ``reference`` (a mocap marker for the reference tip); joints ``bend{i}``; sites
``wire{j}_anchor``, ``wire{j}_{body}_proximal|distal``, ``tip``; tendons ``wire{j}``;
actuators ``cylinder{j}``; geoms ``{body}_coil``, ``jaw_upper``, ``jaw_lower``, ``jaw_housing``
(visual only); cameras ``side`` and ``top``.
"""

from __future__ import annotations

import math
from typing import NamedTuple
from xml.sax.saxutils import quoteattr

import numpy as np

from cj_envs.models.pneumatic_wrist import WristParams

__all__ = ["WIRE_NAMES", "ACTUATOR_NAMES", "WIRE_ANGLES", "WristChainConstants", "wrist_chain_constants",
           "wrist_mjcf", "wire_stiffness_correction", "constraint_solref", "DEFAULT_SPRING_MASS", "ROD_DYNAMICS",
           "SOLIMP", "MAX_TIMESTEP"]

#: tendon names of the four wires, in the order of eq. (2)
WIRE_NAMES = ("wire1", "wire2", "wire3", "wire4")
#: their cylinder actuators
ACTUATOR_NAMES = ("cylinder1", "cylinder2", "cylinder3", "cylinder4")
#: rad, the wires' angles around the spring (wire i at π/2·(i − 1))
WIRE_ANGLES = tuple(0.5 * math.pi * i for i in range(4))
#: kg, mass of the machined spring (assumption: the paper gives none; a steel tube of ~4 mm
#: diameter machined into a spring); it matters only under gravity
DEFAULT_SPRING_MASS = 0.5e-3

_MM = 1e-3  # m per mm
#: solimp of the friction and stop constraints: MuJoCo's largest impedance (see the module docstring)
SOLIMP = (0.9999, 0.9999, 0.001)


class WristChainConstants(NamedTuple):
    """The discretised spring's constants (SI), shared by the XML and the backend."""

    n_links: int
    segment: float  # m, h = L/n
    bend_stiffness: float  # N·m/rad per ball joint, n (E_sI_s + 4 E_wI_w)/L
    joint_damping: float  # N·m·s/rad per ball joint, dt·k_j
    joint_armature: float  # kg·m² per ball joint, c_j dt/2
    tendon_armature: float  # kg per wire, m − a_j/(2 n r²)
    tendon_damping: float  # N·s/m per wire, C − c_j/(2 n r²)
    span: float  # m, δ: a wire site's distance from the ball joint next to it
    radius: float  # m, r
    cone: float  # rad, each ball's limit θ_max/n


ROD_DYNAMICS = ("joints", "tendons")
#: s, the largest MuJoCo timestep the generator accepts (see "Integration" in the module docstring)
MAX_TIMESTEP = 10e-3


def wrist_chain_constants(params: WristParams, n_links: int, timestep: float = 1e-3,
                          rod_dynamics: str = "joints") -> WristChainConstants:
    """The chain's stiffness, dynamics and geometry for ``params`` cut into ``n_links`` links (see
    the module docstring)."""
    if rod_dynamics not in ROD_DYNAMICS:
        raise ValueError(f"rod_dynamics must be one of {ROD_DYNAMICS}, got {rod_dynamics!r}")
    if isinstance(n_links, bool) or not isinstance(n_links, (int, np.integer)) or n_links < 2:
        raise ValueError(f"n_links must be an integer >= 2, got {n_links!r}")
    if not (isinstance(timestep, (int, float)) and math.isfinite(timestep) and 0.0 < timestep <= MAX_TIMESTEP):
        raise ValueError(f"timestep must be in (0, {MAX_TIMESTEP:g}] s, got {timestep!r}")
    n = int(n_links)
    r = params.r * _MM
    k_j = n * (params.EsIs + 4.0 * params.EwIw) / params.L * _MM  # N·mm/rad → N·m/rad
    per_axis = 2.0 * n * r * r  # a joint quantity q_j adds q_j/n per axis; the wires give 2 r² per unit
    if rod_dynamics == "joints":
        a_j, c_j = per_axis * params.moving_mass, per_axis * params.C / _MM
        m_t = c_t = 0.0
    else:
        c_j = timestep * k_j
        a_j = 0.5 * c_j * timestep
        m_t = params.moving_mass - a_j / per_axis
        c_t = params.C / _MM - c_j / per_axis
    if rod_dynamics == "tendons" and (m_t <= 0.0 or c_t < 0.0):
        raise ValueError(f"n_links = {n}, timestep = {timestep} s: the chain's own armature or damping exceeds the "
                         f"rods' (moving_mass = {params.moving_mass} kg, C = {params.C} N·s/mm); use fewer links "
                         "or a smaller timestep")
    return WristChainConstants(
        n_links=n, segment=params.L / n * _MM, bend_stiffness=k_j, joint_damping=c_j, joint_armature=a_j,
        tendon_armature=m_t, tendon_damping=c_t, span=1.5 * r * math.tan(0.5 * params.theta_max / n), radius=r,
        cone=params.theta_max / n,
    )


def wire_stiffness_correction(bx: float, by: float, params: WristParams) -> tuple[float, float, float, float]:
    """The wire forces (N) of eq. (5)'s nonlinear part: K(q) minus the linear K of the chain's
    joints, at the bending vector b = (bx, by) rad (what the backend adds to each wire's actuator,
    with a minus sign: the chain then resists with the full K(q)).

    With len_i = L + X_i, X = r·B_UNIT·b: ∂E/∂b = (E_sI_s/L + Σ E_wI_w/len_i) b − ½ θ² r
    B_UNITᵀ (E_wI_w/len_i²); the chain gives (E_sI_s + 4 E_wI_w)/L · b; K = B_UNIT (∂E/∂b)/(2r).
    Plain floats (the backend calls it every internal step).
    """
    L, r, w = params.L, params.r, params.EwIw
    x1, x2 = -r * bx, -r * by  # eq. (2): X = (−r bx, −r by, r bx, r by)
    lens = (L + x1, L + x2, L - x1, L - x2)
    inv = [w / ln for ln in lens]
    extra = sum(inv) - 4.0 * w / L  # the wires' stiffness beyond the linear (N·mm/rad)
    half_t2_r = 0.5 * (bx * bx + by * by) * r
    q = [v / ln for v, ln in zip(inv, lens, strict=True)]
    # B_UNITᵀ (E_wI_w/len²) = (−q1 + q3, −q2 + q4)
    gx = extra * bx - half_t2_r * (q[2] - q[0])
    gy = extra * by - half_t2_r * (q[3] - q[1])
    s = 0.5 / r
    return (-gx * s, -gy * s, gx * s, gy * s)


def constraint_solref(c: WristChainConstants, timestep: float) -> tuple[float, float]:
    """``solref`` (−stiffness, −damping), MuJoCo's direct form, of the stops and the wires' friction:
    the stiffest reference dynamics that stays stable once the implicit damping has scaled it.

    ``implicitfast`` solves the constraints with the mass matrix M but advances the speeds with
    M + h·D, so a constraint's reference acceleration a_ref = −b v − k r is realised as s·a_ref,
    s = a/(a + h c) on DOFs of armature a and damping c (the ball joints: s = 1/6 at 1 ms, 1/26 at
    5 ms with ``"joints"``). With MuJoCo's stiffest standard setting (τ = 2h, ζ = 1: b = 1/h,
    k = 1/(4h²)) the stops then gave way by degrees under the cylinders' 30 N and the friction
    crept; dividing both by s restores the critically damped τ = 2h response it means
    (s·b·h = 1). In ``"tendons"`` mode s is taken on the wires' direction (m/(m + h C)).
    """
    if c.tendon_armature > 0.0:
        s = c.tendon_armature / (c.tendon_armature + timestep * c.tendon_damping)
    else:
        s = c.joint_armature / (c.joint_armature + timestep * c.joint_damping)
    b = 1.0 / (timestep * s)
    return (-0.25 * b * b * s, -b)


def _v(*xs: float) -> str:
    return " ".join(f"{x:.9g}" for x in xs)


def _camera(name: str, eye: np.ndarray, target: np.ndarray, fovy: float) -> str:
    z = eye - target
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return f'<camera name="{name}" pos="{_v(*eye)}" xyaxes="{_v(*x, *y)}" fovy="{fovy:g}"/>'


def wrist_mjcf(
    params: WristParams,
    *,
    n_links: int = 6,
    timestep: float = 1e-3,
    rod_dynamics: str = "joints",
    gravity: bool = False,
    spring_mass: float = DEFAULT_SPRING_MASS,
    jaw_length: float = 6.0,
    model_name: str | None = None,
) -> str:
    """The MJCF (XML text) of the wrist; see the module docstring for the design.

    ``n_links`` ball joints (≥ 2); ``timestep`` s (the pneumatics' internal step); ``rod_dynamics``
    where the cylinders' mass and viscous term act (``"joints"`` or ``"tendons"``); ``gravity``
    along −z (the wrist points up); ``spring_mass`` kg spread over the links; ``jaw_length`` mm
    of the (visual) forceps jaws.
    """
    for name, value in (("spring_mass", spring_mass), ("jaw_length", jaw_length)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    c = wrist_chain_constants(params, n_links, timestep, rod_dynamics)
    n, h, delta, r = c.n_links, c.segment, c.span, c.radius
    L = params.L * _MM
    lengths = [0.5 * h] + [h] * (n - 1) + [0.5 * h]  # base, link1..link(n-1), link n
    names = ["base"] + [f"link{i}" for i in range(1, n + 1)]
    coil_r = 0.85 * r  # visual radius of the spring (thinner than the wires' circle: the wires stay visible)
    wire_xy = [(r * math.cos(a), r * math.sin(a)) for a in WIRE_ANGLES]
    link_mass = spring_mass / n
    sref = _v(*constraint_solref(c, timestep))
    dof = (f'stiffness="{c.bend_stiffness:.9g}" damping="{c.joint_damping:.9g}" '
           f'armature="{c.joint_armature:.9g}" range="0 {c.cone:.9g}" solreflimit="{sref}" '
           f'solimplimit="{_v(*SOLIMP)}"')

    lines: list[str] = []
    sites: dict[str, list[str]] = {w: [f"{w}_anchor"] for w in WIRE_NAMES}
    depth = 0

    def add(text: str) -> None:
        lines.append("  " * (depth + 2) + text)

    for w, (x, y) in zip(WIRE_NAMES, wire_xy, strict=True):
        add(f'<site name="{w}_anchor" pos="{_v(x, y, 0.0)}" size="{0.2 * _MM:g}" rgba="0.2 0.2 0.2 1"/>')
    for k, (name, length) in enumerate(zip(names, lengths, strict=True)):
        last = k == n
        pos = "0 0 0" if k == 0 else f"0 0 {lengths[k - 1]:.9g}"
        add(f'<body name="{name}" pos="{pos}">')
        depth += 1
        if k > 0:
            add(f'<joint name="bend{k}" type="ball" {dof}/>')
        m = link_mass * (0.5 if k in (0, n) else 1.0)
        ixx = m * (coil_r**2 / 4 + length**2 / 12)
        add(f'<inertial pos="0 0 {0.5 * length:.9g}" mass="{m:.9g}" diaginertia="{_v(ixx, ixx, m * coil_r**2 / 2)}"/>')
        add(f'<geom name="{name}_coil" type="cylinder" fromto="0 0 {0.06 * length:.9g} 0 0 {0.94 * length:.9g}" '
            f'size="{coil_r:.9g}" contype="0" conaffinity="0" group="1" rgba="0.62 0.64 0.7 1" mass="0"/>')
        for w, (x, y) in zip(WIRE_NAMES, wire_xy, strict=True):
            if k > 0:
                site = f"{w}_{name}_proximal"
                add(f'<site name="{site}" pos="{_v(x, y, delta)}" size="{0.12 * _MM:g}" rgba="0.9 0.6 0.1 1"/>')
                sites[w].append(site)
            site = f"{w}_{name}_distal"
            z = length if last else length - delta  # the last link: the wire's termination at the tip
            add(f'<site name="{site}" pos="{_v(x, y, z)}" size="{0.12 * _MM:g}" rgba="0.9 0.6 0.1 1"/>')
            sites[w].append(site)
        if last:
            add(f'<site name="tip" pos="0 0 {length:.9g}" size="{0.4 * _MM:g}" rgba="0.8 0.1 0.1 1"/>')
            # the forceps: a housing and two jaws opened ±12°, visual only
            jl, jw = jaw_length * _MM, 0.9 * coil_r
            add(f'<geom name="jaw_housing" type="cylinder" fromto="0 0 {length:.9g} 0 0 {length + 0.3 * jl:.9g}" '
                f'size="{coil_r:.9g}" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1" mass="0"/>')
            for jaw, sign in (("jaw_upper", 1.0), ("jaw_lower", -1.0)):
                ang = sign * math.radians(12.0)
                cz, cx = length + 0.3 * jl + 0.5 * jl * math.cos(ang), 0.5 * jl * math.sin(ang)
                quat = (math.cos(0.5 * ang), 0.0, math.sin(0.5 * ang), 0.0)
                add(f'<geom name="{jaw}" type="box" pos="{_v(cx, 0.0, cz)}" quat="{_v(*quat)}" '
                    f'size="{_v(0.18 * jw, 0.6 * jw, 0.5 * jl)}" contype="0" conaffinity="0" '
                    'rgba="0.75 0.75 0.78 1" mass="0"/>')
    for _ in range(n + 1):
        depth -= 1
        add("</body>")

    tendons = [
        f'    <spatial name="{w}" armature="{c.tendon_armature:.9g}" damping="{c.tendon_damping:.9g}" '
        f'frictionloss="{params.D:.9g}" solreffriction="{sref}" solimpfriction="{_v(*SOLIMP)}" '
        f'width="{0.35 * _MM:g}" rgba="0.15 0.35 0.9 1">'
        + "".join(f'<site site="{s}"/>' for s in sites[w]) + "</spatial>"
        for w in WIRE_NAMES
    ]
    actuators = [f'    <motor name="{a}" tendon="{w}" gear="1"/>' for a, w in zip(ACTUATOR_NAMES, WIRE_NAMES,
                                                                                    strict=True)]
    shaft_r = 5.0 * _MM  # the 10 mm shaft
    centre = np.array([0.0, 0.0, 0.55 * L])
    cameras = [
        _camera("side", centre + np.array([2.1, -2.3, 0.9]) * L, centre + np.array([0.0, 0.0, -0.05 * L]), 40),
        _camera("top", np.array([0.0, -0.05 * L, 4.5 * L]), np.array([0.0, 0.0, 0.5 * L]), 45),
    ]
    g = "0 0 -9.81" if gravity else "0 0 0"
    label = model_name or f"pneumatic_wrist_{n}links"
    return "\n".join([
        f"<mujoco model={quoteattr(label)}>",
        "  <!-- generated by cj_envs.models.mjcf.wrist from WristParams; SI units (m, kg, N, s) -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:g}" integrator="implicitfast" solver="Newton" gravity="{g}">',
        '    <flag contact="disable"/>',
        "  </option>",
        f'  <statistic center="{_v(*centre)}" extent="{1.6 * L:.9g}"/>',
        '  <visual><global offwidth="1280" offheight="960"/><headlight ambient="0.45 0.45 0.45"/>'
        '<map znear="0.01"/></visual>',
        '  <asset><texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.97 0.97 0.97" '
        'width="64" height="64"/></asset>',
        "  <worldbody>",
        '    <light name="key" pos="0.1 -0.1 0.2" dir="-1 1 -2" directional="true"/>',
        f'    <geom name="floor" type="plane" size="{_v(3 * L, 3 * L, 0.01)}" pos="0 0 {-1.2 * L:.9g}" '
        'contype="0" conaffinity="0" rgba="0.9 0.9 0.88 1"/>',
        '    <body name="shaft" pos="0 0 0">',
        f'      <geom name="shaft_tube" type="cylinder" fromto="0 0 {-1.2 * L:.9g} 0 0 0" size="{shaft_r:.9g}" '
        'contype="0" conaffinity="0" rgba="0.3 0.3 0.32 1"/>',
        "    </body>",
        *["    " + cam for cam in cameras],
        '    <body name="reference" mocap="true" pos="0 0 0">',
        f'      <geom name="reference_marker" type="sphere" size="{0.06 * L:.9g}" contype="0" conaffinity="0" '
        'rgba="1 0.55 0.1 0.6"/>',
        "    </body>",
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
