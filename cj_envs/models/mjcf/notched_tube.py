"""MJCF of the two-DOF notched NiTi tube (MODELS.md §N) from :class:`NotchedTubeParams`.

The layout is the analytic model's (:mod:`cj_envs.models.notched_tube`, module docstring): the
base frame at the proximal end with z along the unloaded tube, the rigid base tube (fixed, part
of the world body) from z = 0 to ``base_length``, then beam n, ring n, …, beam 1, ring 1 (beam
and ring numbers count from the tip). Beam i bends in the x–z plane when i is odd and in the
y–z plane when i is even; across its plane it is rigid (the analytic model carries those loads
rigidly; the strip is ≈ 700× stiffer that way).

Beams: each of the ``n_beams`` flexible beams of length L is cut into ``links_per_beam`` = m
rigid links joined by m **hinges** at s_j = (j − ½) L/m (the midpoint rule), about +y for the
odd beams (z turns toward +x, the analytic rotation) and about −x for the even beams (z turns
toward +y). A beam of stiffness EI (eq. 1: ``params.EI`` = E·I_z) is m rotational springs in
series, each carrying the local moment, so each hinge gets **k = m·EI/L** (N·m/rad in SI). The
chain is inextensible like the CEIS elastica it approximates; at m = 1 a tip force F bends the
beam by F L²/(2EI) (exact) but deflects it by F L³/(4EI) instead of F L³/(3EI); the
cross-validation table (``scripts/bench_mujoco_notched_tube.py``) gives the tip error against m.
The last link of beam i carries ring i (a rigid body, so bodies ``ring{i}``; the others
``beam{i}_link{j}``).

Masses (gravity on, as the analytic model): each ring with the beam it holds,
``ring_mass + beam_mass`` (NiTi, ``tube_density``), at the ring's centre; the intermediate beam
links get a token 1 µg (a moving body needs a mass; 0.01 % of a ring's); ``payload_mass`` at the
tip in the body ``tip_mass`` (welded to ring 1 at its distal face, so a force applied to it,
``xfrc_applied``, acts at the tip). Gravity is ``gravity_accel`` along ``gravity_direction`` in
the base (= world) frame: −y by default, the tube held horizontally.

Wires: the four wires (angles ``wire_angles`` at radius ``wire_radius``, anchored in
``wire_anchor_rings``) run through holes in both faces of every ring and in the base tube's
distal face. Each wire is a spatial tendon per gap, ``wire_{name}_gap{i}``: the straight
piece across the gap of beam i, from the hole in the distal face of ring i+1 (the base tube for
i = n) to the hole in the proximal face of ring i, driven by a tendon motor
``tension_{name}_gap{i}`` (ctrl = the segment's tension in N, gear −1: a positive force would
lengthen it). Inside a ring the wire runs straight along it, of constant length and hidden in its
wall, so the gaps are all that is drawn and all that changes length (their sum gives the wire
drawn in). A whole-wire tendon through every hole, for the pictures, cost two thirds of
``mj_tendon``'s 42 µs per step (measured) and was dropped. Even the gap tendons cost half of
a MuJoCo step (46 one-segment tendons: 46 vs 20 µs per ``mj_step`` with and without them at 2
links per beam, measured): ``wire_tendons=False`` leaves them and their motors out, and the
backend applies each gap's tension T as the generalized forces it exerts, −T e·(r × u) on every
hinge of the gap's beam (e the hinge axis, r from its anchor to the distal hole, u the unit
vector across the gap), the moments of the pull on the distal hole about the hinges between
the two holes (the pull on the proximal hole is equal and opposite on the same line, so the
hinges before the gap feel nothing) — what MuJoCo's tendon motor applies, to round-off.

Why one motor per gap and not a tendon ``frictionloss``: with Coulomb friction at the holes the
tension differs from gap to gap (eq. 8 multiplies it by a ratio at every hole edge) and depends
on the history (the rings hold it while the pull falls); MuJoCo's tendon friction is one force
on the whole tendon's length velocity, the same all along, and forgets nothing once at rest.
The backend (:mod:`cj_envs.backends.mujoco_notched_tube`) sets each gap's tension from the pull
at every MuJoCo step: eq. (8)'s cones at the current hole angles (from the sites), clamped
about the tensions of the last rest state — the analytic model's stiff-wire Coulomb rule, so the
loading and unloading paths differ as in the paper. The friction and normal forces at the holes
are then internal to each ring, as in eqs. (9)–(10): a ring feels the two gap tensions on its
two faces.

Units: SI — metres, kilograms, newtons, seconds — converted from the params' mm, g, MPa: lengths
× 1e-3, masses g × 1e-3, EI N·mm² → k N·mm/rad × 1e-3 → N·m/rad.

Dynamics for a quasi-static model (the backend runs each control step to rest): a ring of
0.35 g, 1.5 mm from its last hinge, has a rotational inertia of ~1e-9 kg·m² against hinge
stiffnesses of ~0.5 N·m/rad (2 links per beam), natural frequencies of ~2e4 rad/s, the known
instability of millimetre links; while the whole distal chain about the proximal hinge has
~7e-6 kg·m² (~20 times more with a 30 g payload), so the modes spread over two decades and a
settle at any one timestep crawls (measured: ~500 steps at dt = 1 ms with an armature of k/ω²,
ω = 1000 rad/s, which the chain's own inertia then dwarfed). Since only the rest state
matters, every hinge gets the same **armature** a = max(k/ω², 10·I_chain)
(:func:`hinge_armature`; I_chain = :func:`chain_inertia`, payload included), which then rules
every DOF's inertia, so each hinge is an oscillator of ω_a = √(k/a) (~85 rad/s at the
defaults), with a **damping** c = 2ζ√(k a) (``damping_ratio`` ζ, default 2, overdamped)
integrated implicitly (``integrator="implicitfast"``: the step solves with M + dt·D), and the
**timestep** is ``omega_dt``/ω_a (default 3, ≈ 35 ms of model time: a number, not the tube's
time scale). With the implicit damping a step is then close to a damped Jacobi step toward the
rest state. Measured over 30 random pulls (2 links per beam), mean MuJoCo steps to rest:
32 at ω_a·dt = 1, ζ = 1; 26 at 1.5, 1; 16 at 3, 1.5; 14.5 at 3, 2.5; 13 at 4, 2.5; 47 at 2, 4;
the quasi-static backend's default 15, 8.5 takes 9 (:mod:`cj_envs.backends.mujoco_notched_tube`,
"Settle speed": larger steps pay once the damping ratio grows with them).
Neither armature nor damping changes the rest state; gravity acts on the real masses.
Contacts are off (``<flag contact="disable"/>``: nothing touches) and there are no constraints.

Elements (every one named): bodies ``beam{i}_link{j}`` (j < m), ``ring{i}``, ``tip_mass``,
``target`` (a mocap marker for pictures); joints ``beam{i}_hinge{j}``; sites
``ring{i}_proximal`` / ``ring{i}_distal`` (centre line at the faces; ``ring{i}_proximal`` is
beam i's tip), ``base_distal``, ``{wire}_base``, ``{wire}_ring{i}_proximal`` /
``{wire}_ring{i}_distal`` (holes), ``tip``; tendons and actuators as above; geoms
``base_tube``, ``ring{i}_geom``, ``beam{i}_link{j}_geom``, ``floor``; cameras ``side``, ``front``
and ``top``; light ``key``.
"""

from __future__ import annotations

import math
from typing import NamedTuple
from xml.sax.saxutils import quoteattr

import numpy as np

from cj_envs.models.notched_tube import NotchedTubeParams

__all__ = ["WIRE_NAMES", "TubeConstants", "tube_constants", "notched_tube_mjcf", "wire_names", "chain_inertia",
           "hinge_armature", "INERTIA_RATIO", "LINK_MASS"]

_MM = 1e-3  # m per mm
_G = 1e-3  # kg per g
#: the token mass (kg) of a beam link between two hinges: 1 µg
LINK_MASS = 1e-9

#: names of the wires at 0, 90°, 180°, 270° (the default ``wire_angles``)
WIRE_NAMES = ("px", "py", "nx", "ny")


def wire_names(params: NotchedTubeParams) -> tuple[str, ...]:
    """A name per wire of ``params`` (:data:`WIRE_NAMES` at the four axis angles, else ``w{k}``)."""
    out = []
    for k, angle in enumerate(params.wire_angles):
        q = (float(angle) % (2 * math.pi)) / (0.5 * math.pi)
        j = int(round(q)) % 4
        out.append(WIRE_NAMES[j] if abs(q - round(q)) < 1e-9 and WIRE_NAMES[j] not in out else f"w{k}")
    return tuple(out)


class TubeConstants(NamedTuple):
    """The chain's constants from the params (SI), shared by the XML and the backend (which sets
    the stiffness as model fields when only the modulus changes)."""

    links_per_beam: int
    hinge_stiffness: float  # N·m/rad per hinge, m·EI/L
    beam_length: float  # m
    ring_length: float  # m
    base_length: float  # m
    ring_mass: float  # kg, ring + the beam it holds
    payload_mass: float  # kg
    gravity: tuple[float, float, float]  # m/s², world frame


def tube_constants(params: NotchedTubeParams, links_per_beam: int) -> TubeConstants:
    """The chain's stiffness, geometry and masses for ``params`` with ``links_per_beam`` hinges per beam."""
    if isinstance(links_per_beam, bool) or not isinstance(links_per_beam, (int, np.integer)) or links_per_beam < 1:
        raise ValueError(f"links_per_beam must be an integer >= 1, got {links_per_beam!r}")
    for name in ("E", "beam_thickness", "tube_density", "payload_mass", "mu", "gravity_accel", "wire_radius"):
        if np.ndim(getattr(params, name)) != 0:
            raise ValueError(f"NotchedTubeParams.{name} must be a scalar for the MJCF (one tube), "
                             f"got shape {np.shape(getattr(params, name))}")
    m = int(links_per_beam)
    g_dir = np.asarray(params.gravity_direction, dtype=float)
    g = float(params.gravity_accel) * g_dir / np.linalg.norm(g_dir)
    return TubeConstants(
        links_per_beam=m,
        hinge_stiffness=m * float(params.EI) / float(params.beam_length) * _MM,  # N·mm/rad → N·m/rad
        beam_length=float(params.beam_length) * _MM,
        ring_length=float(params.ring_length) * _MM,
        base_length=float(params.base_length) * _MM,
        ring_mass=(float(params.ring_mass) + float(params.beam_mass)) * _G,
        payload_mass=float(params.payload_mass) * _G,
        gravity=(float(g[0]), float(g[1]), float(g[2])),
    )


#: the hinges' armature is at least this multiple of the chain's own rotational inertia about its
#: proximal hinge (payload included), so that the armature rules every DOF's inertia
INERTIA_RATIO = 10.0


def chain_inertia(params: NotchedTubeParams, c: TubeConstants) -> float:
    """Rotational inertia (kg·m²) of the straight tube's flexible part and payload about its
    proximal hinge (the largest any hinge sees)."""
    n, m = int(params.n_beams), c.links_per_beam
    h = c.beam_length / m
    pivot = c.base_length + 0.5 * h
    step = c.beam_length + c.ring_length
    centres = c.base_length + c.beam_length + 0.5 * c.ring_length + step * np.arange(n)
    ro, ri = float(params.outer_radius) * _MM, float(params.inner_radius) * _MM
    own = n * c.ring_mass * (0.25 * (ro**2 + ri**2) + c.ring_length**2 / 12)
    tip = c.base_length + n * step
    return float(c.ring_mass * np.sum((centres - pivot) ** 2) + own + c.payload_mass * (tip - pivot) ** 2)


def hinge_armature(params: NotchedTubeParams, c: TubeConstants, omega: float) -> float:
    """Armature (kg·m²) of every hinge: k/ω², raised to :data:`INERTIA_RATIO` times
    :func:`chain_inertia` where that is more (module docstring, "Dynamics")."""
    return max(c.hinge_stiffness / omega**2, INERTIA_RATIO * chain_inertia(params, c))


def _v(*xs: float) -> str:
    return " ".join(f"{x:.9g}" for x in xs)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _camera(name: str, eye: np.ndarray, target: np.ndarray, up: np.ndarray, fovy: float) -> str:
    z = eye - target
    z = z / np.linalg.norm(z)
    x = np.cross(up, z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return f'<camera name="{name}" pos="{_v(*eye)}" xyaxes="{_v(*x, *y)}" fovy="{fovy:g}"/>'


def notched_tube_mjcf(
    params: NotchedTubeParams,
    *,
    links_per_beam: int = 2,
    timestep: float | None = None,
    omega: float = 1000.0,
    damping_ratio: float = 2.0,
    omega_dt: float = 3.0,
    model_name: str | None = None,
    wire_tendons: bool = True,
) -> str:
    """The MJCF (XML text) of one notched tube; see the module docstring for the design.

    ``links_per_beam`` hinges per flexible beam (≥ 1); ``omega`` rad/s (the fastest a hinge may
    oscillate) and ``damping_ratio`` the rescaled dynamics of every hinge (armature
    :func:`hinge_armature` and damping); ``timestep`` s (default: ``omega_dt``/ω_a, ω_a = √(k/a) of that armature).
    ``wire_tendons`` False leaves out the gap tendons and their motors (the holes' sites stay):
    the backend then applies the wires' forces itself (module docstring, "Wires").
    """
    if not isinstance(wire_tendons, bool):
        raise TypeError(f"wire_tendons must be a bool, got {wire_tendons!r}")
    for name, value in (("timestep", 1.0 if timestep is None else timestep), ("omega", omega),
                        ("damping_ratio", damping_ratio), ("omega_dt", omega_dt)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not (
                math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    c = tube_constants(params, links_per_beam)
    n, m = int(params.n_beams), c.links_per_beam
    h, lr = c.beam_length / m, c.ring_length
    ro, ri = float(params.outer_radius) * _MM, float(params.inner_radius) * _MM
    r = float(params.wire_radius) * _MM
    names = wire_names(params)
    angles = [float(a) for a in params.wire_angles]
    anchors = [int(a) for a in params.wire_anchor_rings]
    holes = [(r * math.cos(a), r * math.sin(a)) for a in angles]
    k = c.hinge_stiffness
    a = hinge_armature(params, c, omega)
    if timestep is None:
        timestep = omega_dt * math.sqrt(a / k)
    dof = f'stiffness="{k:.9g}" armature="{a:.9g}" damping="{2 * damping_ratio * math.sqrt(k * a):.9g}"'
    thick = float(params.beam_thickness) * _MM

    lines: list[str] = []
    depth = 0

    def add(text: str) -> None:
        lines.append("  " * (depth + 2) + text)

    def open_body(text: str) -> None:
        nonlocal depth
        add(text)
        depth += 1

    # the path of each wire (site names, base to anchor) and its gap segments
    # (beam i, the hole in ring i+1's distal face, the hole in ring i's proximal face)
    gaps: dict[str, list[tuple[int, str, str]]] = {w: [] for w in names}
    previous_hole = {w: f"{w}_base" for w in names}

    def hole_site(w: str, x: float, y: float, z: float, face: str, ring: int) -> None:
        site = f"{w}_ring{ring}_{face}"
        add(f'<site name="{site}" pos="{_v(x, y, z)}" size="{0.25 * _MM:g}" rgba="0.9 0.6 0.1 1"/>')

    for i in range(n, 0, -1):  # beam i, proximal first
        odd = i % 2 == 1
        axis = "0 1 0" if odd else "-1 0 0"
        for j in range(1, m + 1):
            # the hinge's place in its parent's frame: the base tube's face + h/2 (the first hinge
            # of the tube), ring i+1's distal face + h/2 (lr + h from its last hinge), else h on
            z0 = c.base_length + 0.5 * h if (i == n and j == 1) else (h + lr if j == 1 else h)
            last = j == m
            body = f"ring{i}" if last else f"beam{i}_link{j}"
            open_body(f'<body name="{body}" pos="0 0 {z0:.9g}">')
            add(f'<joint name="beam{i}_hinge{j}" type="hinge" axis="{axis}" {dof}/>')
            # the strip of beam i from this hinge to the next (or to the ring), visual only
            seg_end = 0.5 * h if last else h
            half_w = 0.5 * thick
            half_len = 0.5 * (seg_end + 0.5 * h)
            size = (half_w, 0.9 * ro, half_len) if odd else (0.9 * ro, half_w, half_len)
            add(f'<geom name="beam{i}_link{j}_geom" type="box" size="{_v(*size)}" '
                f'pos="0 0 {0.5 * (seg_end - 0.5 * h):.9g}" contype="0" conaffinity="0" group="1" mass="0" '
                'rgba="0.75 0.75 0.8 1"/>')
            if not last:
                add(f'<inertial pos="0 0 {0.5 * h:.9g}" mass="{LINK_MASS:g}" diaginertia="1e-15 1e-15 1e-15"/>')
                continue
            # ring i: proximal face at 0.5 h (beam i's tip), distal face one ring length further
            zp, zd = 0.5 * h, 0.5 * h + lr
            izz = 0.5 * c.ring_mass * (ro**2 + ri**2)
            ixx = 0.25 * c.ring_mass * (ro**2 + ri**2) + c.ring_mass * lr**2 / 12
            add(f'<inertial pos="0 0 {0.5 * (zp + zd):.9g}" mass="{c.ring_mass:.9g}" '
                f'diaginertia="{_v(ixx, ixx, izz)}"/>')
            add(f'<geom name="ring{i}_geom" type="cylinder" fromto="0 0 {zp:.9g} 0 0 {zd:.9g}" size="{ro:.9g}" '
                'contype="0" conaffinity="0" group="1" mass="0" rgba="0.55 0.6 0.72 1"/>')
            add(f'<site name="ring{i}_proximal" pos="0 0 {zp:.9g}" size="{0.2 * _MM:g}" rgba="0.2 0.2 0.2 1"/>')
            add(f'<site name="ring{i}_distal" pos="0 0 {zd:.9g}" size="{0.2 * _MM:g}" rgba="0.2 0.2 0.2 1"/>')
            for w, (x, y), anchor in zip(names, holes, anchors, strict=True):
                if i < anchor:
                    continue
                hole_site(w, x, y, zp, "proximal", i)
                gaps[w].append((i, previous_hole[w], f"{w}_ring{i}_proximal"))
                if i > anchor:
                    hole_site(w, x, y, zd, "distal", i)
                    previous_hole[w] = f"{w}_ring{i}_distal"
            if i == 1:
                add(f'<site name="tip" pos="0 0 {zd:.9g}" size="{0.4 * _MM:g}" rgba="0.8 0.1 0.1 1"/>')
                add(f'<body name="tip_mass" pos="0 0 {zd:.9g}">')
                add(f'  <inertial pos="0 0 0" mass="{max(c.payload_mass, LINK_MASS):.9g}" '
                    'diaginertia="1e-15 1e-15 1e-15"/>')
                add("</body>")
    for _ in range(n * m):
        depth -= 1
        add("</body>")

    base_sites = [f'    <site name="{w}_base" pos="{_v(x, y, c.base_length)}" size="{0.25 * _MM:g}" '
                  'rgba="0.2 0.2 0.2 1"/>' for w, (x, y) in zip(names, holes, strict=True)]
    tendons, actuators = [], []
    for w in names:
        for i, a, b in gaps[w]:
            tendons.append(f'    <spatial name="wire_{w}_gap{i}" width="{0.15 * _MM:g}" rgba="0.1 0.3 0.9 1">'
                           f'<site site="{a}"/><site site="{b}"/></spatial>')
            actuators.append(f'    <motor name="tension_{w}_gap{i}" tendon="wire_{w}_gap{i}" gear="-1" '
                             'ctrllimited="false"/>')
    length = float(params.tube_length) * _MM
    reach = length - c.base_length
    centre = np.array([0.0, 0.0, c.base_length + 0.45 * reach])
    up = np.array([0.0, 1.0, 0.0]) if abs(c.gravity[1]) >= max(abs(c.gravity[0]), abs(c.gravity[2])) > 0 \
        else np.array([0.0, 0.0, 1.0]) if c.gravity[2] != 0 else np.array([0.0, 1.0, 0.0])
    if c.gravity[1] > 0:
        up = -up
    cameras = [
        _camera("side", centre + 1.9 * reach * _unit(np.array([1.0, 0.0, 0.12]) + 0.5 * up), centre, up, 45),
        _camera("front", np.array([0.0, 0.0, length + 1.6 * reach]) + 0.1 * reach * up,
                np.array([0.0, 0.0, length]), up, 50),
        _camera("top", centre + 2.2 * reach * up + np.array([0.0, 0.0, 1e-6]), centre,
                np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.5 else np.array([0.0, 1.0, 0.0]), 45),
    ]
    floor_z = -0.6 * reach  # below the tube along −up
    floor_pos = centre + floor_z * up
    label = model_name or f"notched_tube_{n}beams_{m}links"
    return "\n".join([
        f"<mujoco model={quoteattr(label)}>",
        "  <!-- generated by cj_envs.models.mjcf.notched_tube from NotchedTubeParams; SI units (m, kg, N, s) -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:g}" integrator="implicitfast" gravity="{_v(*c.gravity)}">',
        '    <flag contact="disable"/>',
        "  </option>",
        f'  <statistic center="{_v(*centre)}" extent="{1.2 * reach:.9g}"/>',
        '  <asset><texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.94 0.97" rgb2="0.62 0.67 0.74" '
        'width="64" height="64"/></asset>',
        '  <visual><global offwidth="1280" offheight="960"/><headlight ambient="0.4 0.4 0.4"/>'
        '<map znear="0.01"/></visual>',
        "  <worldbody>",
        f'    <light name="key" pos="{_v(*(centre + 3 * reach * up + np.array([0.5, 0.0, 0.0]) * reach))}" '
        f'dir="{_v(*(-up + np.array([-0.2, 0.0, 0.1])))}" directional="true"/>',
        f'    <geom name="floor" type="plane" size="{_v(2 * length, 2 * length, 0.01)}" pos="{_v(*floor_pos)}" '
        f'zaxis="{_v(*up)}" contype="0" conaffinity="0" rgba="0.9 0.9 0.88 1"/>',
        f'    <geom name="base_tube" type="cylinder" fromto="0 0 0 0 0 {c.base_length:.9g}" size="{ro:.9g}" '
        'contype="0" conaffinity="0" rgba="0.3 0.3 0.33 1"/>',
        f'    <site name="base_distal" pos="0 0 {c.base_length:.9g}" size="{0.2 * _MM:g}" rgba="0.2 0.2 0.2 1"/>',
        *base_sites,
        *["    " + cam for cam in cameras],
        '    <body name="target" mocap="true" pos="0 0 0">',
        f'      <geom name="target_marker" type="sphere" size="{0.03 * reach:.9g}" contype="0" conaffinity="0" '
        'rgba="0.1 0.75 0.2 0.6"/>',
        "    </body>",
        *lines,
        "  </worldbody>",
        *(["  <tendon>", *tendons, "  </tendon>", "  <actuator>", *actuators, "  </actuator>"] if wire_tendons
          else []),
        "</mujoco>",
    ])
