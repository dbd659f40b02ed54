"""MJCF of the Field's-metal lattice (MODELS.md §L) from :class:`LatticeParams`.

Every candidate compliant axis is a **hinge**: segment i (0-based) has three, ``seg{i}_axis1``,
``seg{i}_axis2``, ``seg{i}_axis3``, about ω_i,1 = (1, 1, 0)/√2, ω_i,2 = (−1, 1, 0)/√2 and
ω_i,3 = (1, 0, 0) through the segment centre (a, 2a·i + a, 0), in series in bodies
``seg{i}_axis1_body`` → ``seg{i}_axis2_body`` → ``piece{i+1}``. All three cross at the centre,
so when at most one turns (the model's rule: a segment bends about one axis at a time) the
distal piece turns about that axis, and the chain of pieces ``piece0`` (the fixed base) …
``piece3`` (the tip) is the product of exponentials of §2.2 in the flat sheet's twists (a body
chain composes each joint in its parent's moved frame, which is the spatial product
e^{ξ̂_1 q_1} e^{ξ̂_2 q_2} e^{ξ̂_3 q_3} with flat ξ_i).

Which vertex moves with which joint (MODELS.md: a vertex moves with joint i when it lies
strictly distal to that axis' line): the rows 2i+2 … 6 are distal to every axis of segment i and
ride on ``piece{i+1}``; a row's centre vertex lies on all three lines and stays on the proximal
piece; the two side vertices of the centre row 2i+1 are distal to one diagonal only — (0, 2a·i + a)
to ω_i,1 and (2a, 2a·i + a) to ω_i,2. They ride on **flaps** ``seg{i}_flap1`` / ``seg{i}_flap2``,
children of the proximal piece on their own hinge about that diagonal, tied to the main hinge by
an always-active joint equality ``seg{i}_flap{k}_coupling`` (flap angle = axis angle).

Locks (successive melting): every main hinge has a joint equality ``seg{i}_axis{k}_lock``
(``polycoef[0]`` = the angle it is held at, rad) that the backend switches on while the axis
is solid (``data.eq_active``) and, when a zone solidifies, re-arms at the hinge's current angle
(``model.eq_data``), so the bent shape is kept as the new g_S(0). A melted axis is free with the
silicone's **stiffness** ``joint_stiffness`` (N·mm/rad → N·m/rad) about its spring reference
(``model.qpos_spring``: the flat sheet, or (1 − memory) of its committed bend when re-melted).

Tendon, ``tendon_routing="eyelets"`` (the MODELS.md routing): one spatial tendon ``tendon``
through the eyelet sites ``eyelet0`` … ``eyelet5`` (3 mm above each row's centre vertex, on the
piece that carries it) to the anchor ``anchor`` above the tip centre: straight spans.
``"channel"``: the tendon lies in a channel at the same height and follows each rounded crease,
so a crease of angle θ about ω shortens it by the offset arc h ω_x θ — a constant moment arm,
linear in the hinge angles, which is what a MuJoCo **fixed tendon** is: ``tendon`` = Σ over the
nine main hinges of (−h ω_x,k) q_i,k (m/rad; its length is measured from the flat sheet, so
:func:`tendon_length_offset` = L_flat is added to it), the analytic model's ℓ = a − h ω_x θ per
crease exactly; a spatial ``tendon_path`` through the eyelet sites draws it (pictures only, no
force). Displacement control is a **tendon limit** (``range`` = [0, L_flat − d] in path length,
switched by the backend; the tendon can only pull: its limit force is the tension); tension
control the tendon motor ``pull`` (ctrl = tension, N; gear −1 so a positive control shortens
the tendon).

Quasi-static by construction: the backend runs every step to rest. The pieces' masses do not
enter the rest state (gravity is off: the analytic model has none), so the dynamics are
rescaled as in :mod:`cj_envs.models.mjcf.helical`: each hinge gets an armature a = k/ω²
(``omega``, default 200 rad/s) that dominates the pieces' tiny inertias (1e-7 kg) and a damping
c = 2ζ k/ω (``damping_ratio`` ζ = 1, critical), with ``timestep`` 1 ms (ω·dt = 0.2) and
``integrator="implicitfast"``. Why so slow an ω (the helical chain runs at ω·dt = 1.5): with the
tendon limit active the constraint solver and the explicit joint springs couple, and at
ω·dt ≥ 0.3-0.4 the settle can lock into a limit cycle that never comes to rest (measured on four
Fig. 1 equilibria, (a) at 1 and 4 mm, (b) and (c) at 2 mm: ω = 200, ζ = 1 settles them in 55-90
steps, ω = 300, ζ = 1 in 38-67; ω = 300, ζ = 1.5 and ω = 400 and 600 at ζ = 1 or 1.5 left some
oscillating after 3000 steps). Constraints (locks, flap
couplings, the tendon limit) use ``solref`` = (2 dt, 1) and ``solimp`` = (0.9999, 0.9999,
0.001): a soft constraint held still deflects by (1 − d)·d·τ²·(its load's acceleration), so
an impedance at MuJoCo's maximum keeps a lock's deflection small; the backend also gives a
locked hinge 1e4 × the armature (it does not move, so nothing slows), which divides that
deflection by 1e4.

Units: SI — metres, kilograms, newtons, seconds, converted from the params' mm and N·mm/rad
(× 1e-3).

Elements (every one named): bodies ``piece{j}`` (j = 0…3), ``seg{i}_axis{k}_body``,
``seg{i}_flap{k}``, ``target_v{v}`` (mocap markers of a target shape's vertices); joints
``seg{i}_axis{k}``, ``seg{i}_flap{k}_hinge``; sites ``v{v}`` (the 21 vertices, index 3·row +
col), ``eyelet{r}``, ``anchor``, ``frame{i}`` (g_SU, g_SV, g_SW at the segment centres),
``tip`` (g_ST); equalities ``seg{i}_axis{k}_lock``, ``seg{i}_flap{k}_coupling``; tendon
``tendon`` (and ``bar_{u}_{w}``: two-site tendons drawing the lattice bars between bodies,
pictures only); actuator ``pull``; cameras ``oblique``, ``side`` and ``top``.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from cj_envs.models import fm_lattice as fl
from cj_envs.models.fm_lattice import LatticeParams

__all__ = ["lattice_mjcf", "tendon_length_offset", "vertex_bodies", "eyelet_bodies", "AXIS_JOINTS", "LOCK_NAMES",
           "COUPLINGS", "SOLIMP", "LOCKED_ARMATURE_FACTOR"]

_MM = 1e-3  # m per mm

#: the main hinge of axis k (1-3) of segment i: AXIS_JOINTS[i][k - 1]
AXIS_JOINTS = tuple(tuple(f"seg{i}_axis{k}" for k in (1, 2, 3)) for i in range(fl.N_SEGMENTS))
#: their lock equalities, in the same layout
LOCK_NAMES = tuple(tuple(f"{j}_lock" for j in row) for row in AXIS_JOINTS)
#: (flap hinge, main hinge it follows) per flap
COUPLINGS = tuple((f"seg{i}_flap{k}_hinge", f"seg{i}_axis{k}") for i in range(fl.N_SEGMENTS) for k in (1, 2))
#: solimp of every constraint (MuJoCo's largest impedance; see the module docstring)
SOLIMP = (0.9999, 0.9999, 0.001)
#: a locked hinge's armature, in units of a free one's
LOCKED_ARMATURE_FACTOR = 1e4


def tendon_length_offset(params: LatticeParams) -> float:
    """m to add to MuJoCo's ``ten_length`` of ``tendon`` for the tendon's path length: 0 over
    eyelets (a spatial tendon has its length), L_flat in a channel (a fixed tendon's length is
    Σ coef·q, 0 on the flat sheet)."""
    return fl.tendon_length_flat(params) * _MM if params.tendon_routing == "channel" else 0.0


def _piece(j: int) -> str:
    return "piece0" if j == 0 else f"piece{j}"


def vertex_bodies() -> tuple[str, ...]:
    """The body each of the 21 vertices rides on (see the module docstring)."""
    out = []
    for v in range(fl.N_VERTICES):
        row, col = divmod(v, 3)
        if row % 2 == 1 and col != 1:  # a side vertex of a centre row: a flap of that segment
            out.append(f"seg{row // 2}_flap{1 if col == 0 else 2}")
        else:
            out.append(_piece((row + 1) // 2 if row % 2 == 0 else row // 2))
    return tuple(out)


def eyelet_bodies() -> tuple[str, ...]:
    """The body of each eyelet (rows 0-5) and of the anchor (row 6): the piece of the row's centre vertex."""
    vb = vertex_bodies()
    return tuple(vb[3 * r + 1] for r in range(fl.N_EYELETS))


def _v(*xs: float) -> str:
    return " ".join(f"{x:.9g}" for x in xs)


def _camera(name: str, eye: np.ndarray, target: np.ndarray, fovy: float) -> str:
    z = eye - target
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return f'<camera name="{name}" pos="{_v(*eye)}" xyaxes="{_v(*x, *y)}" fovy="{fovy:g}"/>'


def lattice_mjcf(
    params: LatticeParams,
    *,
    timestep: float = 1e-3,
    omega: float = 200.0,
    damping_ratio: float = 1.0,
    max_tension: float | None = None,
    model_name: str | None = None,
) -> str:
    """The MJCF (XML text) of one lattice; see the module docstring for the design.

    ``timestep`` s; ``omega`` rad/s and ``damping_ratio`` the rescaled dynamics of every hinge;
    ``max_tension`` N the tendon motor's control range (default: the params' stall force).
    The tendon follows ``params.tendon_routing``: a spatial tendon over the eyelets or, for
    ``"channel"``, a fixed tendon over the nine hinges (see the module docstring).
    """
    if params.tendon_routing not in fl.TENDON_ROUTINGS:
        raise ValueError(f"tendon_routing must be one of {fl.TENDON_ROUTINGS}, got {params.tendon_routing!r}")
    fmax = params.tendon_force_max if max_tension is None else max_tension
    for name, value in (("timestep", timestep), ("omega", omega), ("damping_ratio", damping_ratio),
                        ("max_tension", fmax)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    a = params.grid_pitch * _MM  # the eyelets' height comes in with fl.eyelet_material_points
    k = params.joint_stiffness * _MM  # N·mm/rad → N·m/rad
    dof = f'stiffness="{k:.9g}" armature="{k / omega**2:.9g}" damping="{2 * damping_ratio * k / omega:.9g}"'
    ref = f'solreflimit="{2 * timestep:g} 1" solimplimit="{_v(*SOLIMP)}"'
    axes = fl.axis_directions()
    flat = fl.grid_vertices(params) * _MM
    centres = fl.segment_centres(params) * _MM
    eyes = fl.eyelet_material_points(params) * _MM
    vb, eb = vertex_bodies(), eyelet_bodies()
    origin = {"piece0": np.zeros(3)}
    for i in range(fl.N_SEGMENTS):
        for name in (f"seg{i}_axis1_body", f"seg{i}_axis2_body", f"piece{i + 1}", f"seg{i}_flap1", f"seg{i}_flap2"):
            origin[name] = centres[i]
    bar_pairs = [(u, u + 1) for u in range(fl.N_VERTICES) if u % 3 != 2] + [(u, u + 3) for u in range(18)]
    vr = 0.1 * a  # vertex sphere radius (visual)

    def content(body: str, pad: str) -> list[str]:
        """Sites and visual geoms of the points that ride on ``body``."""
        o = origin[body]
        out = []
        for v in range(fl.N_VERTICES):
            if vb[v] == body:
                p = flat[v] - o
                out.append(f'{pad}<site name="v{v}" pos="{_v(*p)}" size="{0.3 * vr:.9g}" rgba="0.15 0.3 0.75 1"/>')
                out.append(f'{pad}<geom name="vertex{v}" type="sphere" pos="{_v(*p)}" size="{vr:.9g}" contype="0" '
                           'conaffinity="0" rgba="0.15 0.3 0.75 1" mass="0"/>')
        for u, w in bar_pairs:
            if vb[u] == body and vb[w] == body:
                ends = _v(*(flat[u] - o), *(flat[w] - o))
                out.append(f'{pad}<geom name="bar_{u}_{w}" type="capsule" fromto="{ends}" '
                           f'size="{0.045 * a:.9g}" contype="0" conaffinity="0" rgba="0.55 0.57 0.62 1" mass="0"/>')
        for r in range(fl.N_EYELETS):
            if eb[r] == body:
                name = "anchor" if r == fl.N_EYELETS - 1 else f"eyelet{r}"
                out.append(f'{pad}<site name="{name}" pos="{_v(*(eyes[r] - o))}" size="{0.04 * a:.9g}" '
                           'rgba="0.2 0.2 0.2 1"/>')
        for i in range(fl.N_SEGMENTS):
            if _piece(i) == body:
                out.append(f'{pad}<site name="frame{i}" pos="{_v(*(centres[i] - o))}" size="{0.03 * a:.9g}" '
                           'rgba="0.9 0.5 0.1 0.5"/>')
        if body == _piece(fl.N_SEGMENTS):
            tip = np.array([a, 6 * a, 0.0]) - o
            out.append(f'{pad}<site name="tip" pos="{_v(*tip)}" size="{0.08 * a:.9g}" rgba="0.8 0.1 0.1 1"/>')
        # a tiny inertia so the body is a body (the armature dominates; no gravity)
        out.append(f'{pad}<inertial pos="0 0 0" mass="1e-7" diaginertia="1e-12 1e-12 1e-12"/>')
        return out

    lines: list[str] = []

    def chain(i: int, pad: str) -> None:
        if i == fl.N_SEGMENTS:
            return
        parent = _piece(i)
        rel = centres[i] - origin[parent]
        for kflap in (1, 2):
            lines.append(f'{pad}<body name="seg{i}_flap{kflap}" pos="{_v(*rel)}">')
            lines.append(f'{pad}  <joint name="seg{i}_flap{kflap}_hinge" type="hinge" axis="{_v(*axes[kflap - 1])}" '
                         f'armature="{k / omega**2:.9g}" damping="{2 * damping_ratio * k / omega:.9g}"/>')
            lines.extend(content(f"seg{i}_flap{kflap}", pad + "  "))
            lines.append(f"{pad}</body>")
        lines.append(f'{pad}<body name="seg{i}_axis1_body" pos="{_v(*rel)}">')
        lines.append(f'{pad}  <joint name="seg{i}_axis1" type="hinge" axis="{_v(*axes[0])}" {dof}/>')
        lines.append(f'{pad}  <inertial pos="0 0 0" mass="1e-7" diaginertia="1e-12 1e-12 1e-12"/>')
        lines.append(f'{pad}  <body name="seg{i}_axis2_body" pos="0 0 0">')
        lines.append(f'{pad}    <joint name="seg{i}_axis2" type="hinge" axis="{_v(*axes[1])}" {dof}/>')
        lines.append(f'{pad}    <inertial pos="0 0 0" mass="1e-7" diaginertia="1e-12 1e-12 1e-12"/>')
        lines.append(f'{pad}    <body name="piece{i + 1}" pos="0 0 0">')
        lines.append(f'{pad}      <joint name="seg{i}_axis3" type="hinge" axis="{_v(*axes[2])}" {dof}/>')
        lines.extend(content(f"piece{i + 1}", pad + "      "))
        chain(i + 1, pad + "      ")
        lines.append(f"{pad}    </body>")
        lines.append(f"{pad}  </body>")
        lines.append(f"{pad}</body>")

    lines.append('    <body name="piece0" pos="0 0 0">')
    lines.extend(content("piece0", "      "))
    chain(0, "      ")
    lines.append("    </body>")

    eq = [f'    <joint name="{lock}" joint1="{joint}" polycoef="0 0 0 0 0" active="true" '
          f'solref="{2 * timestep:g} 1" solimp="{_v(*SOLIMP)}"/>'
          for row_j, row_l in zip(AXIS_JOINTS, LOCK_NAMES, strict=True)
          for joint, lock in zip(row_j, row_l, strict=True)]
    eq += [f'    <joint name="{flap[:-6]}_coupling" joint1="{flap}" joint2="{main}" polycoef="0 1 0 0 0" '
           f'solref="{2 * timestep:g} 1" solimp="{_v(*SOLIMP)}"/>' for flap, main in COUPLINGS]
    path = "".join(f'<site site="eyelet{r}"/>' for r in range(fl.N_EYELETS - 1)) + '<site site="anchor"/>'
    # the bars between two bodies (across a crease, to a flap) as two-site tendons: pictures only
    cross_bars = [
        f'    <spatial name="bar_{u}_{w}" width="{0.045 * a:.9g}" rgba="0.55 0.57 0.62 1">'
        f'<site site="v{u}"/><site site="v{w}"/></spatial>' for u, w in bar_pairs if vb[u] != vb[w]
    ]
    L_flat = fl.tendon_length_flat(params) * _MM
    if params.tendon_routing == "channel":
        # length − L_flat = Σ −h ω_x q over the nine hinges (only one per segment ever turns)
        h = params.tendon_height * _MM
        coefs = "".join(f'<joint joint="{joint}" coef="{-h * axes[k][0]:.9g}"/>'
                        for row in AXIS_JOINTS for k, joint in enumerate(row))
        tendon = [f'    <fixed name="tendon" limited="true" range="{-L_flat:.9g} 0" {ref}>{coefs}</fixed>',
                  f'    <spatial name="tendon_path" width="{0.035 * a:.9g}" rgba="0.85 0.15 0.1 1">{path}</spatial>']
    else:
        tendon = [f'    <spatial name="tendon" limited="true" range="0 {L_flat:.9g}" {ref} width="{0.035 * a:.9g}" '
                  f'rgba="0.85 0.15 0.1 1">{path}</spatial>']
    target_markers = [
        f'    <body name="target_v{v}" mocap="true" pos="{_v(*(flat[v] + np.array([0.0, 0.0, -10 * a])))}">'
        f'<geom name="target_v{v}_marker" type="sphere" size="{1.7 * vr:.9g}" contype="0" conaffinity="0" '
        'rgba="1 0.55 0.1 0.3"/></body>' for v in range(fl.N_VERTICES)
    ]
    span = 6 * a
    centre = np.array([a, 0.5 * span, 0.25 * span])
    cameras = [
        _camera("oblique", centre + np.array([1.35, -0.95, 0.85]) * span, centre, 45),
        _camera("side", centre + np.array([1.9, 0.0, 0.25]) * span, centre, 45),
        _camera("top", centre + np.array([0.0, -0.02, 2.0]) * span, centre, 45),
    ]
    label = model_name or "fm_lattice"
    return "\n".join([
        f"<mujoco model={quoteattr(label)}>",
        "  <!-- generated by cj_envs.models.mjcf.lattice from LatticeParams; SI units (m, kg, N, s) -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:g}" integrator="implicitfast" gravity="0 0 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        f'  <statistic center="{_v(*centre)}" extent="{1.5 * span:.9g}"/>',
        '  <visual><global offwidth="1280" offheight="960"/><headlight ambient="0.45 0.45 0.45"/>'
        '<map znear="0.01"/></visual>',
        '  <asset><texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.97 0.97 0.97" '
        'width="64" height="64"/></asset>',
        "  <worldbody>",
        '    <light name="key" pos="0.1 -0.1 0.3" dir="-1 1 -2" directional="true" castshadow="false"/>',
        f'    <geom name="floor" type="plane" size="{_v(2 * span, 2 * span, 0.01)}" '
        f'pos="{_v(a, 0.5 * span, -0.6 * span)}" '
        'contype="0" conaffinity="0" rgba="0.92 0.92 0.9 1"/>',
        f'    <geom name="clamp" type="box" pos="{_v(a, -0.06 * a, 0.0)}" size="{_v(1.3 * a, 0.08 * a, 0.15 * a)}" '
        'contype="0" conaffinity="0" rgba="0.25 0.25 0.27 1"/>',
        *["    " + cam for cam in cameras],
        *target_markers,
        *lines,
        "  </worldbody>",
        "  <equality>",
        *eq,
        "  </equality>",
        "  <tendon>",
        *tendon,
        *cross_bars,
        "  </tendon>",
        "  <actuator>",
        f'    <motor name="pull" tendon="tendon" gear="-1" ctrllimited="true" ctrlrange="0 {fmax:g}"/>',
        "  </actuator>",
        "</mujoco>",
    ])
