"""MJCF of the helical 3D-printed joint (MODELS.md §H) from :class:`HelicalJointParams`.

A discretised rod: the flexure's length ``l_0`` is cut into ``n_links`` segments of length
h = l_0/n. A fixed ``base`` (the first half segment) and ``n_links`` rigid links are joined by
``n_links`` **ball joints** at the segment midpoints s_i = (i − ½) h, so the last link is a half
segment ending at the tip (the midpoint rule: a constant-curvature arc's chord polygon then puts
the tip within L θ²/(24 n²) of the arc, 0.01 mm at n = 20 and 97°). Balls rather than hinge
pairs: the coil is round, a pure moment in any plane then turns each joint about that moment's
axis, and no Cardan twist builds up along the chain (two hinges in series twist by ≈ φ_x φ_y/2
per joint). Each link carries a short child body ``link{i}_distal`` on an **axial slide**
``axial{i}`` at its middle (the base and the last half link too), so the compression is spread
uniformly along the length, as eq. (19)'s y is, and does not shorten the cables' free span
across a ball joint.

Stiffness mapping (so the chain's stiffness is the analytic joint's, eqs. 18-19):

* bending: eq. (18) is linear, θ = c_θ F_xy, under the moment M = F_xy D/2 (16), constant along
  the joint (the cables run parallel to the axis). The whole joint is therefore a rotational
  spring of stiffness k = M/θ = D/(2 c_θ) (N·mm/rad), i.e. EI_eff = k·l_0. n equal springs in
  series, each carrying the same moment, give θ = n M/k_j, so each ball joint gets
  **k_j = n·k = n·EI_eff/l_0** (the usual discretised-rod rule). Ball stiffness in MuJoCo is
  isotropic: the torsion stiffness about the axis is the bending one (the cables apply no
  torsion; the analytic model has none either);
* axial: y = c_y F (19) with F = |F_x| + |F_y| (17): the slides are springs in series whose
  compliances are c_y times their share of the length: ``n − 1`` full-segment slides with
  k = n/c_y and the two half segments (base, last link) with 2n/c_y.

Cables: four spatial tendons ``cable_px``, ``cable_py``, ``cable_nx``, ``cable_ny`` (the holes at
+x, +y, −x, −y, angles of :data:`~cj_envs.models.helical_joint.CABLE_ANGLES`, radius D/2) from
the base plate (z = 0) through two sites on every body, ending at the tip, each pulled by a
tendon force actuator ``motor_*`` (ctrl = tension in N, ≥ 0; gear −1 because a positive tendon
force would lengthen it). Across a ball joint the cable spans 2δ between a site δ before it and
one δ after; its moment arm there is (D/2) cos(φ/2) + δ sin(φ/2) for a joint turned by φ, the
continuum's D/2 to within δφ/D. δ = (D/2) tan(π/n): a span stays positive (the cable never
kinks through the joint) up to a bend of 2π, and the arm's excess is ≈ πθ/(2n²) of D/2
(0.7 % at n = 20 and θ = 97°; see the cross-validation table in
``scripts/bench_mujoco_helical.py``).

Units: SI — metres, kilograms, newtons, seconds (MuJoCo's own), converted from the params' mm,
N, MPa: lengths × 1e-3, stiffnesses N·mm/rad × 1e-3 → N·m/rad and N/mm × 1e3 → N/m.

Dynamics for a quasi-static model (the backend runs each control step to rest): the coil's real
link inertias (a 2 g coil cut into links of ~0.1 g, ~1e-10 kg·m²) against ball stiffnesses of
~1 N·m/rad give natural periods of ~0.1 ms, the known instability of small links. Since only the
equilibrium matters, the dynamics are rescaled: every DOF gets an **armature** a = k/ω² that
dominates its inertia, so each one is an oscillator of the chosen angular frequency ω
(``omega``, default 1500 rad/s), and a **damping** c = 2ζ√(k a) = 2ζ k/ω (``damping_ratio`` ζ,
default 1.5, overdamped). The ``timestep`` is 1 ms, so ω·dt = 1.5: with the damping integrated
implicitly (``integrator="implicitfast"``, the step solves with M + dt·D) this is stable well
past the explicit limit ω·dt < 2 of an undamped oscillator and each step is close to a damped
Jacobi step towards the rest state. Measured on TC4, n = 20, from straight to 30/30 N: 58 steps
to rest at ω = 400, ζ = 1 with the metal's masses, 29 with armature-dominated inertia, 15 at
ω = 1500, ζ = 1.5 (ζ = 2: 19, ω·dt = 1: 17-21). The MuJoCo backend settles at ω·dt = 15,
ζ = 8.5 unless told otherwise (7 steps; :mod:`cj_envs.backends.mujoco_helical`, "Settle
speed", has the step's eigenvalues). Neither armature nor damping changes the rest state.
Contacts are disabled (``<flag contact="disable"/>``: no geometry touches) and
there are no constraints, so the solver has nothing to do; gravity is off by default (the
analytic model has none; ``gravity=True`` adds the coil's 2 g, with the metal's density).

Elements (every one named): bodies ``base``, ``link{i}``, ``link{i}_distal`` (i = 1…n),
``base_distal``, ``target`` (a mocap marker for pictures); joints ``axial0`` (base slide),
``bend{i}``, ``axial{i}``; sites ``{cable}_{body}_{proximal|distal}``, ``{cable}_anchor`` (base
plate), ``tip``; tendons and actuators as above; cameras ``side`` and ``top``; geoms
``{body}_coil`` (visual only).
"""

from __future__ import annotations

import math
from typing import NamedTuple
from xml.sax.saxutils import quoteattr

import numpy as np

from cj_envs.models.helical_joint import CABLE_ANGLES, HelicalJointParams, HelicalSeriesParams

__all__ = ["CABLE_NAMES", "SERIES_CABLE_NAMES", "ChainConstants", "chain_constants", "helical_joint_mjcf",
           "helical_series_mjcf", "series_chain_constants", "DEFAULT_DENSITY", "MASSLESS_DENSITY"]

#: tendon (and, with ``motor_`` for ``cable_``, actuator) names of the holes at +x, +y, −x, −y
CABLE_NAMES = ("cable_px", "cable_py", "cable_nx", "cable_ny")
#: the series' tendons: the proximal joint's own cables, then the distal joint's (``motor1_*``, ``motor2_*``)
SERIES_CABLE_NAMES = tuple(f"cable{j}_{c[6:]}" for j in (1, 2) for c in CABLE_NAMES)
#: kg/m³, TC4 (Ti-6Al-4V); only the masses under gravity depend on it (assumption: the paper
#: gives no densities)
DEFAULT_DENSITY = 4430.0

#: kg/m³ without gravity: the masses then do not enter the rest state, and 1/4430 of the metal's
#: lets the armature dominate every DOF's inertia (the settle takes 15 steps instead of 58, measured)
MASSLESS_DENSITY = 1.0

_MM = 1e-3  # m per mm


class ChainConstants(NamedTuple):
    """The discretised chain's constants from the params (SI), shared by the XML and the backend
    (which sets them as model fields when only the material changes)."""

    n_links: int
    segment: float  # m, h = l_0/n
    bend_stiffness: float  # N·m/rad per ball joint, n·D/(2 c_θ)
    axial_stiffness: float  # N/m per full-segment slide, n/c_y (half segments: twice)
    span: float  # m, δ: a cable site's distance from the ball joint it sits next to
    cable_radius: float  # m, D/2
    coil_mass: float  # kg, N π D a b ρ


def chain_constants(params: HelicalJointParams, n_links: int, density: float = DEFAULT_DENSITY) -> ChainConstants:
    """The chain's stiffnesses and geometry for ``params`` cut into ``n_links`` links (see the module docstring)."""
    if isinstance(n_links, bool) or not isinstance(n_links, (int, np.integer)) or n_links < 2:
        raise ValueError(f"n_links must be an integer >= 2, got {n_links!r}")
    if params.cable_mu != 0.0:
        raise ValueError(f"cable_mu = {params.cable_mu}: cable friction is not modelled in the MJCF chain yet "
                         "(the analytic backend has it); use cable_mu = 0")
    n = int(n_links)
    k_joint = 0.5 * params.D / params.bending_compliance  # N·mm/rad, the whole joint
    radius = 0.5 * params.D * _MM
    return ChainConstants(
        n_links=n,
        segment=params.l_0 / n * _MM,
        bend_stiffness=n * k_joint * _MM,  # N·mm → N·m
        axial_stiffness=n / params.axial_compliance / _MM,  # N/mm → N/m
        span=radius * math.tan(math.pi / n),
        cable_radius=radius,
        coil_mass=params.N * math.pi * params.D * params.a * params.b * 1e-9 * density,
    )


def _v(*xs: float) -> str:
    return " ".join(f"{x:.9g}" for x in xs)


def _camera(name: str, eye: np.ndarray, target: np.ndarray, fovy: float) -> str:
    z = eye - target
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return f'<camera name="{name}" pos="{_v(*eye)}" xyaxes="{_v(*x, *y)}" fovy="{fovy:g}"/>'


class _Writer:
    """Indented XML lines with a body stack."""

    def __init__(self, depth: int = 2) -> None:
        self.lines: list[str] = []
        self.depth = depth

    def add(self, text: str) -> None:
        self.lines.append("  " * self.depth + text)

    def open_body(self, text: str) -> None:
        self.add(text)
        self.depth += 1

    def close_body(self) -> None:
        self.depth -= 1
        self.add("</body>")


def _dof(k: float, omega: float, damping_ratio: float) -> str:
    return f'stiffness="{k:.9g}" armature="{k / omega**2:.9g}" damping="{2 * damping_ratio * k / omega:.9g}"'


def _write_chain(w: _Writer, params: HelicalJointParams, c: ChainConstants, *, prefix: str,
                 cables: list[tuple[str, float, float, bool]], site_names: dict[str, list[str]],
                 omega: float, damping_ratio: float, tip_site: str, mass_at_tip: bool,
                 colours: tuple[str, str] = ("0.55 0.6 0.7 1", "0.45 0.5 0.62 1")) -> int:
    """The bodies of one joint's chain (module docstring) into ``w``, left open (returns how many
    to close). ``cables``: (tendon name, x, y, ends here) of every cable through this joint, in its
    frame; each gets a site δ before and after every ball joint (appended to ``site_names``), those
    that end here a termination at the joint's end face, the others a site there to run on.
    Names: ``{prefix}base``, ``{prefix}link{i}``, ``{prefix}bend{i}``, ``{prefix}axial{i}``,
    ``{cable}_{prefix}{body}_{proximal|distal}`` and ``tip_site`` at the end face."""
    n, h, delta = c.n_links, c.segment, c.span
    L = params.l_0 * _MM
    lengths = [0.5 * h] + [h] * (n - 1) + [0.5 * h]  # m, base, link1..link(n-1), link n
    names = [f"{prefix}base"] + [f"{prefix}link{i}" for i in range(1, n + 1)]
    coil_r = 0.5 * params.D_o * _MM

    def half_inertial(length: float, pos_z: float, m: float) -> str:
        ixx = m * (coil_r**2 / 4 + length**2 / 12)
        izz = m * coil_r**2 / 2
        return f'<inertial pos="0 0 {pos_z:.9g}" mass="{m:.9g}" diaginertia="{_v(ixx, ixx, izz)}"/>'

    def site(name: str, x: float, y: float, z: float) -> None:
        w.add(f'<site name="{name}" pos="{_v(x, y, z)}" size="{0.1 * _MM:g}" rgba="0.9 0.6 0.1 1"/>')

    for k, (name, length) in enumerate(zip(names, lengths, strict=True)):
        last = k == n
        half = 0.5 * length
        slide_k = c.axial_stiffness * (2.0 if k in (0, n) else 1.0)
        pos = "0 0 0" if k == 0 else f"0 0 {lengths[k - 1] * 0.5:.9g}"  # from the parent's distal half
        w.open_body(f'<body name="{name}" pos="{pos}">')
        if k > 0:
            w.add(f'<joint name="{prefix}bend{k}" type="ball" {_dof(c.bend_stiffness, omega, damping_ratio)}/>')
        mass = c.coil_mass * half / L  # kg, the coil's mass spread by length over the 2n + 2 halves
        w.add(half_inertial(half, 0.5 * half, mass))
        w.add(f'<geom name="{name}_coil" type="cylinder" fromto="0 0 {0.02 * half:.9g} 0 0 {half:.9g}" '
              f'size="{coil_r:.9g}" contype="0" conaffinity="0" group="1" rgba="{colours[0]}" mass="0"/>')
        if k > 0:
            for cable, x, y, _ in cables:
                site(f"{cable}_{name}_proximal", x, y, delta)
                site_names[cable].append(f"{cable}_{name}_proximal")
        w.open_body(f'<body name="{name}_distal" pos="0 0 {half:.9g}">')
        w.add(f'<joint name="{prefix}axial{k}" type="slide" axis="0 0 1" {_dof(slide_k, omega, damping_ratio)}/>')
        # the last body's centre of mass at the tip: a tip load (xfrc_applied, at the com) acts there
        w.add(half_inertial(half, half if last and mass_at_tip else 0.5 * half, mass))
        w.add(f'<geom name="{name}_distal_coil" type="cylinder" fromto="0 0 0 0 0 {0.98 * half:.9g}" '
              f'size="{coil_r:.9g}" contype="0" conaffinity="0" group="1" rgba="{colours[1]}" mass="0"/>')
        for cable, x, y, _ in cables:
            z = half if last else half - delta  # the last link: the termination (or the way on) at the end face
            site(f"{cable}_{name}_distal", x, y, z)
            site_names[cable].append(f"{cable}_{name}_distal")
        if last:
            w.add(f'<site name="{tip_site}" pos="0 0 {half:.9g}" size="{0.3 * _MM:g}" rgba="0.8 0.1 0.1 1"/>')
    return 2 * (n + 1)


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def helical_joint_mjcf(
    params: HelicalJointParams,
    *,
    n_links: int = 20,
    gravity: bool = False,
    density: float | None = None,
    timestep: float = 1e-3,
    omega: float = 1500.0,
    damping_ratio: float = 1.5,
    max_tension: float = 100.0,
    model_name: str | None = None,
) -> str:
    """The MJCF (XML text) of one helical joint; see the module docstring for the design.

    ``n_links`` ball joints (≥ 2); ``gravity`` along −z of the base frame (the joint points up);
    ``density`` kg/m³ of the coil (default: :data:`DEFAULT_DENSITY` with gravity, else
    :data:`MASSLESS_DENSITY`); ``timestep`` s; ``omega`` rad/s and ``damping_ratio`` the
    rescaled dynamics of every DOF (armature and damping); ``max_tension`` N the actuators'
    control range.
    """
    if density is None:
        density = DEFAULT_DENSITY if gravity else MASSLESS_DENSITY
    _check_positive(density=density, timestep=timestep, omega=omega, damping_ratio=damping_ratio,
                    max_tension=max_tension)
    c = chain_constants(params, n_links, density)
    n, r = c.n_links, c.cable_radius
    L = params.l_0 * _MM
    cable_xy = [(r * math.cos(a), r * math.sin(a)) for a in CABLE_ANGLES]
    w = _Writer()
    site_names: dict[str, list[str]] = {cable: [f"{cable}_anchor"] for cable in CABLE_NAMES}
    for cable, (x, y) in zip(CABLE_NAMES, cable_xy, strict=True):
        w.add(f'<site name="{cable}_anchor" pos="{_v(x, y, 0.0)}" size="{0.15 * _MM:g}" rgba="0.2 0.2 0.2 1"/>')
    opened = _write_chain(w, params, c, prefix="", cables=[(cb, x, y, True) for cb, (x, y) in zip(CABLE_NAMES, cable_xy,
                                                                                                 strict=True)],
                          site_names=site_names, omega=omega, damping_ratio=damping_ratio, tip_site="tip",
                          mass_at_tip=True)
    for _ in range(opened):
        w.close_body()
    lines = w.lines

    coil_r = 0.5 * params.D_o * _MM
    target = np.array([0.0, 0.0, 0.55 * L])
    cameras = [
        _camera("side", target + np.array([1.3, -1.3, 0.6]) * L, target, 45),
        _camera("top", np.array([0.0, -0.05 * L, 3.2 * L]), np.array([0.0, 0.0, 0.5 * L]), 45),
    ]
    return _document(model_name or f"helical_joint_{params.material}_{n}links", "HelicalJointParams",
                     timestep=timestep, gravity=gravity, centre=target, length=L, mount_radius=0.7 * coil_r,
                     cameras=cameras, bodies=lines, site_names=site_names, max_tension=max_tension)


def _document(label: str, source: str, *, timestep: float, gravity: bool, centre: np.ndarray, length: float,
              mount_radius: float, cameras: list[str], bodies: list[str], site_names: dict[str, list[str]],
              max_tension: float) -> str:
    """The whole MJCF around the chain's ``bodies``: options, scene, target marker, a spatial
    tendon per cable of ``site_names`` (its path) and a tendon motor ``motor_*`` for each."""
    L = length
    tendons = []
    for cable, path in site_names.items():
        sites = "".join(f'<site site="{s}"/>' for s in path)
        tendons.append(f'    <spatial name="{cable}" width="{0.08 * _MM:g}" rgba="0.1 0.3 0.9 1">{sites}</spatial>')
    actuators = [
        f'    <motor name="{cable.replace("cable", "motor", 1)}" tendon="{cable}" gear="-1" ctrllimited="true" '
        f'ctrlrange="0 {max_tension:g}"/>'
        for cable in site_names
    ]
    g = "0 0 -9.81" if gravity else "0 0 0"
    return "\n".join([
        f"<mujoco model={quoteattr(label)}>",
        f"  <!-- generated by cj_envs.models.mjcf.helical from {source}; SI units (m, kg, N, s) -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:g}" integrator="implicitfast" gravity="{g}">',
        '    <flag contact="disable"/>',
        "  </option>",
        f'  <statistic center="{_v(*centre)}" extent="{1.2 * L:.9g}"/>',
        '  <visual><global offwidth="1280" offheight="960"/><headlight ambient="0.4 0.4 0.4"/>'
        f'<map znear="0.01"/><scale framelength="{0.4:g}"/></visual>',
        "  <worldbody>",
        '    <light name="key" pos="0.1 -0.1 0.2" dir="-1 1 -2" directional="true"/>',
        f'    <geom name="floor" type="plane" size="{_v(2 * L, 2 * L, 0.01)}" pos="0 0 {-0.25 * L:.9g}" '
        'contype="0" conaffinity="0" rgba="0.9 0.9 0.88 1"/>',
        f'    <geom name="mount" type="cylinder" fromto="0 0 {-0.25 * L:.9g} 0 0 0" size="{mount_radius:.9g}" '
        'contype="0" conaffinity="0" rgba="0.25 0.25 0.25 1"/>',
        *["    " + cam for cam in cameras],
        '    <body name="target" mocap="true" pos="0 0 0">',
        f'      <geom name="target_marker" type="sphere" size="{0.04 * L:.9g}" contype="0" conaffinity="0" '
        'rgba="0.1 0.75 0.2 0.6"/>',
        "    </body>",
        *bodies,
        "  </worldbody>",
        "  <tendon>",
        *tendons,
        "  </tendon>",
        "  <actuator>",
        *actuators,
        "  </actuator>",
        "</mujoco>",
    ])


def series_chain_constants(params: HelicalSeriesParams, n_links: int,
                           density: float = DEFAULT_DENSITY) -> tuple[ChainConstants, ChainConstants]:
    """The proximal and distal chains' constants (:func:`chain_constants` of the effective joints:
    the series' modulus and λ factors applied)."""
    return (chain_constants(params.effective_proximal, n_links, density),
            chain_constants(params.effective_distal, n_links, density))


def helical_series_mjcf(
    params: HelicalSeriesParams,
    *,
    n_links: int = 20,
    gravity: bool = False,
    density: float | None = None,
    timestep: float = 1e-3,
    omega: float = 1500.0,
    damping_ratio: float = 1.5,
    max_tension: float = 100.0,
    model_name: str | None = None,
) -> str:
    """The MJCF (XML text) of the two-joint series of Fig. 16 (:class:`HelicalSeriesParams`).

    Each joint is the chain of :func:`helical_joint_mjcf` (``n_links`` ball joints and axial
    slides with its own stiffness, of the *effective* joint: the series' modulus and λ factors
    applied). The proximal chain's bodies are ``proximal_base``, ``proximal_link{i}`` (joints
    ``proximal_bend{i}``, ``proximal_axial{i}``), ending at the site ``proximal_end``; on its
    end face sits ``distal_mount``, the rigid spacer (``spacer_length``) turned about z by
    ``cable_offset``, which carries the distal chain ``distal_base``, ``distal_link{i}`` …
    ending at ``tip``. Cables: the proximal joint's own ``cable1_px``, ``cable1_py``,
    ``cable1_nx``, ``cable1_ny`` (holes at +x, +y, −x, −y of the base frame, radius D₁/2) end at
    the proximal end face; the distal joint's ``cable2_*`` (holes at the same angles in the
    distal joint's turned frame) start at the base plate at ``cable_offset`` + those angles,
    radius D₁/2, run through every link of the proximal joint (so they load it, as the analytic
    series has it) and of the distal joint at D₂/2, and end at the tip. Motors ``motor1_*``,
    ``motor2_*`` (ctrl = tension N). Gravity, density, timestep, omega, damping_ratio and
    max_tension as :func:`helical_joint_mjcf` (one density for both joints: an assumption).
    """
    if not isinstance(params, HelicalSeriesParams):
        raise TypeError(f"expected HelicalSeriesParams, got {type(params).__name__}")
    if density is None:
        density = DEFAULT_DENSITY if gravity else MASSLESS_DENSITY
    _check_positive(density=density, timestep=timestep, omega=omega, damping_ratio=damping_ratio,
                    max_tension=max_tension)
    prox, dist = params.effective_proximal, params.effective_distal
    for name, joint in (("proximal", prox), ("distal", dist)):
        if joint.cable_mu != 0.0:
            raise ValueError(f"cable_mu = {joint.cable_mu} ({name} joint, with the series' own): cable friction "
                             "is not modelled in the MJCF chain yet (the analytic backend has it); use cable_mu = 0")
    c1, c2 = series_chain_constants(params, n_links, density)
    offset, spacer = float(params.cable_offset), float(params.spacer_length) * _MM
    r1, r2 = c1.cable_radius, c2.cable_radius
    own = [(f"cable1_{cb[6:]}", r1 * math.cos(a), r1 * math.sin(a)) for cb, a in zip(CABLE_NAMES, CABLE_ANGLES,
                                                                                      strict=True)]
    through = [(f"cable2_{cb[6:]}", r1 * math.cos(a + offset), r1 * math.sin(a + offset))
               for cb, a in zip(CABLE_NAMES, CABLE_ANGLES, strict=True)]
    in_distal = [(f"cable2_{cb[6:]}", r2 * math.cos(a), r2 * math.sin(a)) for cb, a in zip(CABLE_NAMES, CABLE_ANGLES,
                                                                                           strict=True)]
    w = _Writer()
    site_names: dict[str, list[str]] = {name: [f"{name}_anchor"] for name, _, _ in own + through}
    for name, x, y in own + through:
        w.add(f'<site name="{name}_anchor" pos="{_v(x, y, 0.0)}" size="{0.15 * _MM:g}" rgba="0.2 0.2 0.2 1"/>')
    opened = _write_chain(w, prox, c1, prefix="proximal_",
                          cables=[(n, x, y, True) for n, x, y in own] + [(n, x, y, False) for n, x, y in through],
                          site_names=site_names, omega=omega, damping_ratio=damping_ratio, tip_site="proximal_end",
                          mass_at_tip=False)
    end = 0.25 * c1.segment  # the proximal joint's end face in its last body's frame
    w.open_body(f'<body name="distal_mount" pos="0 0 {end + spacer:.9g}" '
                f'quat="{_v(math.cos(0.5 * offset), 0.0, 0.0, math.sin(0.5 * offset))}">')
    if spacer > 0:
        w.add(f'<geom name="spacer" type="cylinder" fromto="0 0 {-spacer:.9g} 0 0 0" '
              f'size="{0.5 * prox.D_o * _MM:.9g}" contype="0" conaffinity="0" group="1" mass="0" '
              'rgba="0.3 0.3 0.3 1"/>')
    opened += 1 + _write_chain(w, dist, c2, prefix="distal_", cables=[(n, x, y, True) for n, x, y in in_distal],
                               site_names=site_names, omega=omega, damping_ratio=damping_ratio, tip_site="tip",
                               mass_at_tip=True, colours=("0.78 0.62 0.42 1", "0.7 0.54 0.36 1"))
    for _ in range(opened):
        w.close_body()
    L = (prox.l_0 + dist.l_0) * _MM + spacer
    target = np.array([0.0, 0.0, 0.55 * L])
    cameras = [
        _camera("side", target + np.array([1.3, -1.3, 0.6]) * L, target, 45),
        _camera("top", np.array([0.0, -0.05 * L, 3.2 * L]), np.array([0.0, 0.0, 0.5 * L]), 45),
    ]
    label = model_name or f"helical_series_{prox.material}_{dist.material}_{c1.n_links}links"
    return _document(label, "HelicalSeriesParams", timestep=timestep, gravity=gravity, centre=target, length=L,
                     mount_radius=0.35 * prox.D_o * _MM, cameras=cameras, bodies=w.lines, site_names=site_names,
                     max_tension=max_tension)
