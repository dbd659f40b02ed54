"""MuJoCo backend of the hybrid arm (system ``"hybrid_arm"``, ``backend="mujoco"``).

The physics is the discretised rod of :mod:`cj_envs.models.mjcf.hybrid_arm` (a ball joint and a
twist hinge per link with the analytic unit's EI and the backbone's GJ, the disks with their
lumped masses, the six shafts as spatial tendons through the disk holes, the rigid wrist and
the insertion slide on position drives), generated from the same
:class:`~cj_envs.models.hybrid_arm.HybridArmParams`. It answers
:class:`~cj_envs.backends.hybrid_arm.HybridArmBackend` in the same units (mm, N, rad, world
frame: the arm along +z, gravity along −y), so the reach envs do not change:
``gym.make("cj_envs/HybridArmReach-v0", backend="mujoco")``.

Tensions: an :class:`~cj_envs.backends.hybrid_arm.Actuation` holds motor-side tensions; the
guide tubes' friction (:func:`~cj_envs.models.hybrid_arm.transmitted_tension`, the ``friction``
randomization group) turns them into the tensions at the arm's base that the tendon motors
apply, as the analytic backend does before its statics.

Quasi-static (default): every control step runs MuJoCo to rest. The settle loop steps until
every DOF's unbalanced generalized force (the smooth force without the damping term) is below
what its own spring exerts at ``settle_tol`` of displacement (rad, or m for the slide; default
1e-7, i.e. ~1e-5 mm at the tip), or ``max_settle_steps`` (default 3000) have run.
:meth:`MujocoHybridArmBackend.settle_info` reports the last solve's steps and whether it
settled; an unsettled step counts as a solver failure (``converged()`` False: the env keeps
the previous state and flags ``solver_failed``), and ``residual()`` is the largest unbalanced
generalized force of the arm's rotational DOFs in N·mm (the analytic backend's unit).
Steps start from the previous rest state; ``reset`` and ``equilibrium(warm_start=False)`` from
the straight arm.

In the port scene the friction uses elliptic cones and MuJoCo's noslip post-solve (see the
generator), so a pressed arm sticks and the loop reaches its tolerance (median ~100 MuJoCo
steps in contact, ``scripts/bench_mujoco_hybrid_arm.py --contact``). Where it still ends at the
cap while touching the tissue (the step of first impact, typically), or resting on the cannula
with the last step's unbalanced force below 1e-3 of the springs' (a disk on the seam of two of
the cannula's wall boxes keeps a limit cycle of micrometres), the state is accepted with
``settled`` False, not refused.

Dynamic (``backend_kwargs={"dynamic": True}``): the model's real masses and gravity, a
frequency cap and a light damping (see the generator's docstring); a control step advances
``control_dt`` (default 0.02 s, 3 steps of 20/3 ms) of simulated time at the new set point -- no settle, so the
arm sways after every change of tension and under gravity, and the contact forces of the port
scene are the instantaneous ones. ``reset`` and ``equilibrium`` still give rest states (a
quasi-static twin of the same params, whose rest ``qpos`` the dynamic model starts from).

``backend_kwargs``: ``gravity`` (True), ``tip_load`` (None: a force (3,) N, or force and couple
(6,) N / N·mm, world frame, at the jaw tip; ``params.payload_mass`` adds its weight there),
``links_per_unit`` (1), ``chord_correction`` (True), ``torsion`` (``"elastic"``, the Cosserat
rod's GJ; ``"rigid"``, the PCC model's), ``dynamic`` (False), ``control_dt`` (s, dynamic only), ``settle_tol``,
``max_settle_steps``, and the generator's ``timestep``, ``omega``, ``damping_ratio``,
``mass_scale``, ``wrist_kp``, ``insertion_kp``, ``scene``
(:func:`~cj_envs.models.mjcf.hybrid_arm.hybrid_arm_mjcf`).

Chord correction (``chord_correction``, default True). A rigid link chain bends like the rod but
shortens differently: between two disks a shaft's straight chord over k links at the joints'
angles θ/k is shorter than over the arc by ℓθ²/(12k²) (checked numerically to 1e-5), so every
tension passing a unit softens it by T·ℓ/(6k) per joint: with one link per unit and 6 × 15 N,
the uncorrected chain sagged up to 146 mm off the PCC tip (median 14 % of the length, table
below). The backend adds ΣT·ℓ/(6k) to each joint's bending stiffness from the tensions it
applies (the twist hinge keeping the joint's h/GJ, armature and damping following), which
cancels the error to second order in θ.

Cross-validation (``scripts/bench_mujoco_hybrid_arm.py``, seed 0): 200 rest states from the
straight arm, motor tensions 2-50 N, pitch ±90°, roll ±180°, insertion 0-60 mm, gravity on and a
payload of 0-200 g at the jaw tip; tip difference in % of the 143 mm arm (backbone + wrist),
median / p95 / max (PCC: the 197 of 200 its solver converged on)::

    chain (torsion, links/unit)   vs Cosserat           vs PCC               ms/solve
    elastic, 1 (default)          0.45 / 0.57 / 0.72    2.31 / 16.3 / 31.6   17.5
    elastic, 2                    0.27 / 0.44 / 0.78    2.32 / 16.5 / 31.9   25.0
    rigid, 1, no chord correction 13.1 / 29.3 / 97.4    13.9 / 29.7 / 102    14.0
    rigid, 1                      2.82 / 17.5 / 32.5    0.44 / 1.40 / 1.83    9.1
    rigid, 2                      2.43 / 16.7 / 32.0    0.08 / 0.18 / 0.22   11.2
    rigid, 4                      2.28 / 16.5 / 31.9    0.23 / 0.31 / 0.50   20.8

Each chain agrees with the analytic model of its own physics: elastic torsion with the
Cosserat rod (aims met: median ≤ 1 %, p95 ≤ 3 %), rigid torsion with PCC. Where MuJoCo and the
paper's PCC model disagree (up to 32 % of the length), the PCC model is the wrong one: the
payload hangs off a sideways bend, its moment twists the backbone and the arm sags further;
PCC arcs cannot twist (issue 17), the Cosserat rod and the MuJoCo chain, built independently,
agree on it to 1 mm. The rigid chain's error against PCC falls from 1 to 2 links per unit and
rises at 4: the finer chain approaches a rod whose curvature varies within a unit, which PCC's
one arc per unit cannot follow (the within-unit difference of issue 17, ~0.5 mm).

Speed (2 shared cores whose load varied ~2× between runs; each figure against Reacher-v5 in
the same run). ``scripts/bench_mujoco_hybrid_arm.py`` (steps/s, median of 3 × 300 random steps,
resets included), two runs each of the code before and after the speed work (5 × 4 ms dynamic
steps, gravcomp everywhere, per-step numpy in the settle): dynamic 0.088 / 0.066 × before, 0.079
/ 0.077 × after; quasi-static 0.037 / 0.028 × before, 0.032 / 0.025 × after. The median single
step, less sensitive to the load (two runs each): dynamic 401-571 µs (0.069-0.070 ×) before,
293-305 µs (0.091-0.131 ×) after; quasi-static ~1090 → ~1000 µs (0.025-0.037 × → 0.027-0.039 ×).
Where a dynamic step's ~300 µs go (quiet machine): 3 MuJoCo steps of ~29 µs (45 DOFs; a third
of each is ``mj_tendon``, the six spatial tendons' 51 path points, then ``mj_factorM`` of the
chain's dense mass matrix; gravcomp, now off without a scene, cost ~9 µs), the backend's Python
~135 µs (reading the state ~40, applying the set point and the chord correction ~30) and the
env's own ~75 µs; Reacher-v5's whole step is ~28 µs, so the aim of 0.5 × is out of reach of
this model: its MuJoCo steps alone cost 3 Reacher steps. A quasi-static step is ~17 settle steps.

set_params: the fields of :data:`FIELD_PARAMS` (moduli, masses, gravity, the guide tubes) are
written into the compiled model (joint stiffnesses with the armature and damping that scale
with them, body masses and inertias, gravity): ~0.1 ms instead of a ~5 ms rebuild; any other
change rebuilds the model.

One env at a time: :meth:`MujocoHybridArmBackend.batched` raises (use
``gym.make_vec(..., vectorization_mode="sync")``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import mujoco
import numpy as np

from cj_envs.backends import BackendError
from cj_envs.backends._mujoco_viewer import MujocoFrames
from cj_envs.backends.hybrid_arm import Actuation
from cj_envs.models.hybrid_arm import HybridArmParams, HybridArmState, transmitted_tension, wrist_kinematics
from cj_envs.models.mjcf.hybrid_arm import (
    TORSION_MODES,
    PortScene,
    arm_chain_constants,
    carrier_mass,
    carriers_weightless,
    hybrid_arm_mjcf,
    motor_name,
    shaft_name,
)

__all__ = ["MujocoHybridArmBackend", "FIELD_PARAMS"]

_MM = 1e-3  # m per mm
#: params fields written into the compiled model by set_params (no rebuild); any other rebuilds
FIELD_PARAMS = frozenset({
    "backbone_E", "backbone_diameter", "backbone_density", "backbone_poisson", "backbone_GJ", "shaft_E",
    "shaft_diameter", "shaft_stiffness_factor", "shaft_steiner_fraction", "disk_mass", "wrist_mass",
    "payload_mass", "gravity_accel", "pretension", "guide_tube_mu", "guide_tube_wrap", "guide_tube_tension_ref",
    "guide_tube_growth_exponent",
})
#: rad (or m): a settle that ends at its cap in contact with the scene is accepted when the last
#: step's unbalanced force is below this share of every DOF's spring (~0.1 mm at the tip)
_SCENE_CAP_TOL = 1e-3
_OWN_KEYS = ("gravity", "tip_load", "links_per_unit", "torsion", "dynamic", "control_dt", "settle_tol",
             "max_settle_steps", "chord_correction")
_MJCF_KEYS = ("timestep", "omega", "damping_ratio", "mass_scale", "sway_omega", "wrist_kp", "insertion_kp", "scene",
              "max_tension")


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3) (angles below π)."""
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s = 0.5 * np.linalg.norm(w, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    angle = np.arctan2(s, c)
    factor = np.where(s > 1e-12, angle / np.maximum(2.0 * s, 1e-300), 0.5)
    return w * factor[..., None]


class _Sim:
    """The compiled model and its data, with the named indices the backend reads."""

    def __init__(self, params: HybridArmParams, options: dict[str, Any]) -> None:
        self.params = params
        self.options = dict(options)
        self.xml = hybrid_arm_mjcf(params, **self.options)
        self.model = m = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(m)
        o = self.options
        self.quasi_static = bool(o.get("quasi_static", True))
        self.links_per_unit = int(o.get("links_per_unit", 1))
        self.torsion = o.get("torsion", "elastic")
        self.omega = float(o.get("omega") or (1500.0 if self.quasi_static else 400.0))
        self.damping_ratio = float(o.get("damping_ratio") or (1.5 if self.quasi_static else 0.05))
        self.mass_scale = float(o.get("mass_scale", 1e-4)) if self.quasi_static else 1.0
        self.damping_omega = self.omega if self.quasi_static else float(o.get("sway_omega", 27.0))
        self.gravity = bool(o.get("gravity", True))
        n = params.n_units
        c = arm_chain_constants(params, self.links_per_unit, self.torsion)
        self.n_links = c.n_links
        self.disk_bodies = np.array([m.body(f"disk{j}").id for j in range(n + 1)])
        self.link_bodies = np.array([m.body(f"link{i}").id for i in range(1, c.n_links + 1)])
        if self.torsion == "elastic":
            self.bend_joints = np.array([m.joint(f"bend{i}").id for i in range(1, c.n_links + 1)])
            self.twist_joints = np.array([m.joint(f"twist{i}").id for i in range(1, c.n_links + 1)])
        else:
            self.bend_joints = np.array([[m.joint(f"bend{i}_{a}").id for a in "xy"]
                                         for i in range(1, c.n_links + 1)])
            self.twist_joints = np.zeros(0, dtype=int)
        self.motors = np.array([m.actuator(motor_name(label)).id for label in params.shaft_labels])
        self.tendons = np.array([m.tendon(shaft_name(label)).id for label in params.shaft_labels])
        self.insertion_qpos = int(m.jnt_qposadr[m.joint("insertion").id])
        self.insertion_act = m.actuator("insertion_drive").id
        self.tip_site = m.site("tip").id
        self.target_mocap = int(m.body_mocapid[m.body("target").id])
        self.has_wrist = params.has_wrist
        if self.has_wrist:
            self.wrist_act = np.array([m.actuator(f"{j}_drive").id
                                       for j in ("pitch", "roll", "grip_left", "grip_right")])
            self.jaw_sites = np.array([m.site("jaw_left_tip").id, m.site("jaw_right_tip").id])
            self.pitch_body, self.roll_body = m.body("wrist_pitch").id, m.body("wrist_roll").id
            self.load_body = self.roll_body
            zero = wrist_kinematics(np.eye(4), params, 0.0, 0.0, 0.0)
            self.pitch_offset = zero["pitch_frame"]  # the D-H frame in the pitch body (at the disk centre)
            roll_body0 = np.eye(4)
            roll_body0[2, 3] = params.pitch_link_length
            self.roll_offset = np.linalg.inv(roll_body0) @ zero["roll_frame"]
        else:
            self.load_body = int(self.disk_bodies[-1])
        #: the bodies whose frames a state holds: the disks, then the pitch and roll bodies
        self.frame_bodies = np.concatenate([self.disk_bodies, [self.pitch_body, self.roll_body] if self.has_wrist
                                            else np.zeros(0, dtype=int)]).astype(int)
        self.tissue_geom = m.geom("tissue_block").id if o.get("scene") is not None else -1
        self.tissue_body = m.body("tissue").id if o.get("scene") is not None else -1
        self.contact_enabled = o.get("scene") is not None
        self.weightless_carriers = carriers_weightless(self.quasi_static, o.get("scene"))
        arm = [m.jnt_dofadr[j] for j in np.ravel(self.bend_joints)]
        arm_dofs = []
        for j in np.ravel(self.bend_joints):
            adr = m.jnt_dofadr[j]
            arm_dofs += list(range(adr, adr + (3 if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL else 1)))
        arm_dofs += [m.jnt_dofadr[j] for j in self.twist_joints]
        self.arm_dofs = np.array(sorted(arm_dofs or arm))
        self.joint_unit = c.joint_unit
        adr = m.jnt_dofadr
        if self.torsion == "elastic":
            self.bend_dofs = adr[self.bend_joints][:, None] + np.arange(3)  # (N, 3): the ball's
            self.twist_dofs = adr[self.twist_joints]
        else:
            self.bend_dofs = adr[self.bend_joints]  # (N, 2): the hinge pair's
            self.twist_dofs = np.zeros(0, dtype=int)
        self.shaft_in_unit = np.asarray(params.shaft_in_unit, dtype=float)  # (m, n)
        self._constants = c
        self._dof_springs()

    def set_tensions(self, base_tensions: np.ndarray, correct: bool) -> None:
        """The motors' ctrl, and with ``correct`` the chord correction of the bending springs
        (:class:`MujocoHybridArmBackend`): + ΣT·ℓ/(6k) per joint, ΣT the tensions passing its unit."""
        m, d = self.model, self.data
        d.ctrl[self.motors] = base_tensions
        if not correct:
            return
        c = self._constants
        passing = base_tensions @ self.shaft_in_unit  # (n,) N
        extra = passing[self.joint_unit] * self.params.disk_spacing / (6.0 * c.links_per_unit) * _MM  # N·m/rad
        bend = c.bend_stiffness + extra
        if self.torsion == "elastic":
            m.jnt_stiffness[self.bend_joints] = bend
            # the ball's torsion stiffens with it: the twist hinge keeps the joint's h/GJ
            twist = 1.0 / (1.0 / c.twist_stiffness + 1.0 / c.bend_stiffness - 1.0 / bend)
            m.jnt_stiffness[self.twist_joints] = twist
            self._rescale(self.twist_dofs, twist)
        else:
            m.jnt_stiffness[self.bend_joints] = bend[:, None]
        # armature and damping follow the springs, so every DOF keeps its frequency ω (up to +45 %
        # stiffer under 6 × 15 N, ω·dt rose past 2 and a 1 ms step spun the first twist hinge)
        self._rescale(self.bend_dofs, bend[:, None])

    def _rescale(self, dofs: np.ndarray, stiffness: np.ndarray) -> None:
        m = self.model
        m.dof_armature[dofs] = stiffness / self.omega**2
        m.dof_damping[dofs] = 2.0 * self.damping_ratio * stiffness / self.damping_omega

    def _dof_springs(self) -> None:
        """Each DOF's spring (joint stiffness or position-drive kp): the settle's yardstick."""
        m = self.model
        k = np.zeros(m.nv)
        for j in range(m.njnt):
            a = m.jnt_dofadr[j]
            k[a:a + (3 if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL else 1)] = m.jnt_stiffness[j]
        for u in range(m.nu):
            if m.actuator_trntype[u] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_gainprm[u, 0] > 0 and \
                    m.actuator_biasprm[u, 1] < 0:
                k[m.jnt_dofadr[m.actuator_trnid[u, 0]]] = m.actuator_gainprm[u, 0]
        self.dof_spring = k
        self.inv_spring = 1.0 / np.where(k > 0, k, np.inf)

    def set_fields(self, params: HybridArmParams) -> None:
        """The joint stiffnesses (with their armature and damping), masses and gravity of ``params``."""
        m = self.model
        c = arm_chain_constants(params, self.links_per_unit, self.torsion)
        self._constants = c
        if self.torsion == "elastic":
            m.jnt_stiffness[self.bend_joints] = c.bend_stiffness
            m.jnt_stiffness[self.twist_joints] = c.twist_stiffness
        else:
            m.jnt_stiffness[self.bend_joints] = c.bend_stiffness[:, None]
        old = arm_chain_constants(self.params, self.links_per_unit, self.torsion)
        bodies = list(zip(self.disk_bodies[1:], c.disk_masses[1:], old.disk_masses[1:], strict=True))
        if self.has_wrist:
            bodies.append((self.pitch_body, c.wrist_mass, old.wrist_mass))
        for body, new_kg, old_kg in bodies:  # each: its real mass (scaled) + the weightless carrier
            eps = carrier_mass(self.options.get("scene"))
            total, before = new_kg * self.mass_scale + eps, old_kg * self.mass_scale + eps
            m.body_mass[body] = total
            m.body_inertia[body] *= total / before
            m.body_gravcomp[body] = eps / total if self.weightless_carriers else 0.0
        g = float(params.gravity_accel) / self.mass_scale if self.gravity else 0.0
        m.opt.gravity[:] = (0.0, -g, 0.0)
        joints = [j for j in range(m.njnt)
                  if m.jnt_stiffness[j] > 0 and not (self.tissue_body >= 0 and m.jnt_bodyid[j] == self.tissue_body)]
        self._dof_springs()
        for j in joints:
            a = m.jnt_dofadr[j]
            sl = slice(a, a + (3 if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL else 1))
            m.dof_armature[sl] = self.dof_spring[sl] / self.omega**2
            m.dof_damping[sl] = 2.0 * self.damping_ratio * self.dof_spring[sl] / self.damping_omega
        self.params = params


class MujocoHybridArmBackend:
    """The hybrid arm simulated by MuJoCo (see the module docstring); the protocol of
    :class:`~cj_envs.backends.hybrid_arm.HybridArmBackend`."""

    system = "hybrid_arm"
    name = "mujoco"

    def __init__(self, params: HybridArmParams, *, gravity: bool = True, tip_load: Any = None,
                 links_per_unit: int = 1, torsion: str = "elastic", dynamic: bool = False,
                 control_dt: float = 0.02, settle_tol: float = 1e-7, max_settle_steps: int = 3000,
                 chord_correction: bool = True, **mjcf: Any) -> None:
        if not isinstance(params, HybridArmParams):
            raise TypeError(f"expected HybridArmParams, got {type(params).__name__}")
        unknown = sorted(set(mjcf) - set(_MJCF_KEYS))
        if unknown:
            raise ValueError(f"unknown backend_kwargs {unknown} for backend 'mujoco' of 'hybrid_arm'; known: "
                             f"{sorted(_OWN_KEYS + _MJCF_KEYS)}")
        if torsion not in TORSION_MODES:
            raise ValueError(f"backend_kwargs torsion must be one of {TORSION_MODES}, got {torsion!r}")
        for name, value in (("settle_tol", settle_tol), ("control_dt", control_dt)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0):
                raise ValueError(f"backend_kwargs {name} must be a finite number > 0, got {value!r}")
        if isinstance(max_settle_steps, bool) or not isinstance(max_settle_steps, (int, np.integer)) or \
                max_settle_steps < 1:
            raise ValueError(f"backend_kwargs max_settle_steps must be an integer >= 1, got {max_settle_steps!r}")
        if not isinstance(dynamic, bool):
            raise TypeError(f"backend_kwargs dynamic must be a bool, got {dynamic!r}")
        if mjcf.get("scene") is not None and not isinstance(mjcf["scene"], PortScene):
            raise TypeError(f"backend_kwargs scene must be a PortScene, got {type(mjcf['scene']).__name__}")
        self.check_params(params)
        self.tip_load = None
        if tip_load is not None:
            load = np.asarray(tip_load, dtype=float).ravel()
            if load.shape not in ((3,), (6,)) or not np.all(np.isfinite(load)):
                raise ValueError(f"backend_kwargs tip_load must be 3 finite forces (N) or 6 (and couples, N·mm), "
                                 f"got {tip_load!r}")
            self.tip_load = np.concatenate([load, np.zeros(6 - load.size)])
        if not isinstance(chord_correction, bool):
            raise TypeError(f"backend_kwargs chord_correction must be a bool, got {chord_correction!r}")
        self.chord_correction = chord_correction
        self.gravity = bool(gravity)
        self.dynamic = dynamic
        self.settle_tol = float(settle_tol)
        self.max_settle_steps = int(max_settle_steps)
        self.control_dt = float(control_dt)
        base = dict(mjcf, links_per_unit=links_per_unit, torsion=torsion, gravity=self.gravity)
        self._options = base
        self._params = params
        # with dynamic, the generator's dynamics keys are the live model's; the twin keeps the settle's defaults
        self._twin_options = {k: v for k, v in base.items()
                              if not (dynamic and k in ("timestep", "omega", "damping_ratio"))}
        self.sim = _Sim(params, dict(self._twin_options, quasi_static=True))
        #: the real-time model (dynamic only); ``sim`` is then its quasi-static twin for rest states
        self.live = _Sim(params, dict(base, quasi_static=False)) if dynamic else self.sim
        self.sim_steps = int(round(self.control_dt / self.live.model.opt.timestep)) if dynamic else 0
        self.settle_steps = 0
        self.settled = True
        self.total_steps = 0
        self._frames = MujocoFrames()
        self._load_cache: tuple[Any, ...] | None = None
        self._last_imbalance = math.inf
        self.reset(actuation=Actuation.home(params))

    # --- Backend ---------------------------------------------------------------------------
    @property
    def params(self) -> HybridArmParams:
        return self._params

    def check_params(self, params: HybridArmParams) -> None:
        """Raise ``ValueError`` when the MJCF chain cannot follow ``params`` (the env calls it on
        its params and the corners of its randomization when it is made): with elastic torsion
        the backbone's GJ must be below every unit's EI (the ball joint's own torsion is EI/h);
        the disks' lumped masses must be positive."""
        if not isinstance(params, HybridArmParams):
            raise TypeError(f"expected HybridArmParams, got {type(params).__name__}")
        arm_chain_constants(params, int(getattr(self, "_options", {}).get("links_per_unit", 1)),
                            getattr(self, "_options", {}).get("torsion", "elastic"))
        if np.any(np.asarray(params.disk_point_masses)[1:] <= 0):
            raise ValueError("disk_mass and backbone_density give a massless disk: the MJCF chain needs every "
                             "disk's lumped mass > 0 (g)")

    def set_params(self, params: HybridArmParams) -> None:
        if not isinstance(params, HybridArmParams):
            raise TypeError(f"expected HybridArmParams, got {type(params).__name__}")
        if params.n_units != self._params.n_units or params.n_shafts != self._params.n_shafts:
            raise ValueError("set_params must keep the number of disks and shafts (spaces depend on them)")
        self.check_params(params)
        old = self._params
        changed = {f.name for f in dataclasses.fields(params) if getattr(params, f.name) != getattr(old, f.name)}
        sims = [self.sim] + ([self.live] if self.dynamic else [])
        if changed <= FIELD_PARAMS:
            for s in sims:
                s.set_fields(params)
        else:
            self.sim = _Sim(params, dict(self._twin_options, quasi_static=True))
            self.live = _Sim(params, dict(self._options, quasi_static=False)) if self.dynamic else self.sim
        self._params = params
        self._frames.close()

    # --- driving MuJoCo ----------------------------------------------------------------------
    def _apply(self, sim: _Sim, actuation: Actuation) -> None:
        p = self._params
        tensions = np.asarray(actuation.tensions, dtype=float)
        if tensions.shape != (p.n_shafts,) or not (math.isfinite(float(tensions.sum())) and tensions.min() >= 0.0):
            raise ValueError(f"actuation tensions must be {p.n_shafts} finite values >= 0 (N), got {tensions!r}")
        pitch, roll, grip = float(actuation.pitch), float(actuation.roll), float(actuation.grip)
        if not (abs(pitch) <= p.pitch_limit + 1e-12 and abs(roll) <= p.roll_limit + 1e-12
                and -1e-12 <= grip <= p.grip_max + 1e-12):
            p.check_wrist(pitch, roll, grip)  # names the coordinate (and catches NaN)
        if not (0.0 <= actuation.insertion <= p.insertion_max + 1e-9):
            raise ValueError(f"insertion = {actuation.insertion!r} mm is outside [0, {p.insertion_max}]")
        d = sim.data
        sim.set_tensions(transmitted_tension(tensions, p), self.chord_correction)
        d.ctrl[sim.insertion_act] = actuation.insertion * _MM
        if sim.has_wrist:
            half = 0.5 * actuation.grip
            d.ctrl[sim.wrist_act] = (actuation.pitch, actuation.roll, half, half)

    def _straight(self, sim: _Sim, actuation: Actuation) -> None:
        m, d = sim.model, sim.data
        mujoco.mj_resetData(m, d)
        d.qpos[sim.insertion_qpos] = actuation.insertion * _MM
        if sim.has_wrist:
            for name, q in (("pitch", actuation.pitch), ("roll", actuation.roll),
                            ("grip_left", 0.5 * actuation.grip), ("grip_right", 0.5 * actuation.grip)):
                d.qpos[m.jnt_qposadr[m.joint(name).id]] = q

    def _load(self, sim: _Sim) -> np.ndarray | None:
        """Tip load (6,) N, N·m at the jaw tip (world frame), the payload's weight included; None if
        none (kept until the params, the tip load or gravity change)."""
        c = self._load_cache
        tip = None if self.tip_load is None else self.tip_load.tobytes()
        if c is None or c[0] is not self._params or c[1] != tip or c[2] != self.gravity:
            c = self._load_cache = (self._params, tip, self.gravity, self._load_uncached(self._params))
        return c[3]

    def _load_uncached(self, p: HybridArmParams) -> np.ndarray | None:
        load = np.zeros(6) if self.tip_load is None else self.tip_load.copy()
        load[3:] *= _MM
        if self.gravity and p.payload_mass > 0:
            load[1] -= 1e-3 * p.payload_mass * p.gravity_accel
        return load if np.any(load) else None

    def _push_load(self, sim: _Sim, load: np.ndarray | None) -> None:
        d = sim.data
        if load is None:
            d.xfrc_applied[sim.load_body] = 0.0
            return
        # xfrc_applied acts at the body's centre of mass: move the force from the tip there
        arm = self._tip_point(sim) - d.xipos[sim.load_body]
        d.xfrc_applied[sim.load_body, :3] = load[:3]
        d.xfrc_applied[sim.load_body, 3:] = load[3:] + np.cross(arm, load[:3])

    def _tip_point(self, sim: _Sim) -> np.ndarray:
        d = sim.data
        if sim.has_wrist:
            return 0.5 * (d.site_xpos[sim.jaw_sites[0]] + d.site_xpos[sim.jaw_sites[1]])
        return d.site_xpos[sim.tip_site].copy()

    def _settle(self, sim: _Sim, *, contact: bool = True) -> tuple[int, bool, float]:
        """Step ``sim`` to rest (module docstring); (steps, settled, residual N·mm)."""
        m, d = sim.model, sim.data
        flags = m.opt.disableflags
        if sim.contact_enabled and not contact:
            m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
        load = self._load(sim)
        inv_k, tol, cap = sim.inv_spring, self.settle_tol, self.max_settle_steps
        # the arrays are views of the model's and data's buffers (fetched once: each attribute
        # access makes a new view); the test runs in place in one scratch row
        damping, smooth, constraint, qvel, qpos = m.dof_damping, d.qfrc_smooth, d.qfrc_constraint, d.qvel, d.qpos
        scratch = np.empty(m.nv)
        step, multiply, add, absolute = mujoco.mj_step, np.multiply, np.add, np.abs
        steps, settled = 0, False
        try:
            while steps < cap:
                if load is not None:
                    mujoco.mj_kinematics(m, d)
                    self._push_load(sim, load)
                step(m, d)
                steps += 1
                multiply(damping, qvel, out=scratch)
                add(scratch, smooth, out=scratch)
                add(scratch, constraint, out=scratch)
                multiply(scratch, inv_k, out=scratch)
                if absolute(scratch, out=scratch).max() < tol:
                    settled = True
                    break
                if not math.isfinite(qpos[0]):
                    break
            # the last step's unbalanced force over each DOF's spring (rad, or m), for _record
            self._last_imbalance = float(scratch.max()) if steps else math.inf
            if not np.all(np.isfinite(d.qpos)):
                settled = False
                self._last_imbalance = math.inf
                mujoco.mj_resetData(m, d)
            d.qvel[:] = 0.0
            mujoco.mj_forward(m, d)
            residual = float(np.max(np.abs((d.qfrc_smooth + d.qfrc_constraint)[sim.arm_dofs]))) / _MM  # N·m → N·mm
        finally:
            m.opt.disableflags = flags
        return steps, settled, residual

    def _rest(self, actuation: Actuation, *, warm: bool, contact: bool = True) -> tuple[int, bool, float]:
        sim = self.sim
        if not warm:
            self._straight(sim, actuation)
        self._apply(sim, actuation)
        return self._settle(sim, contact=contact)

    def _touching_tissue(self, sim: _Sim) -> bool:
        d = sim.data
        return sim.tissue_geom >= 0 and any(sim.tissue_geom in (d.contact[i].geom1, d.contact[i].geom2)
                                            for i in range(d.ncon))

    def _record(self, report: tuple[int, bool, float], actuation: Actuation) -> None:
        self.settle_steps, self.settled, self._residual = report
        self.total_steps += report[0]
        # pressed on the tissue a settle that ends at its cap (first impact) keeps its state as the
        # step's answer (settled False in settle_info), not refused as a solver failure; so does
        # one resting on the cannula in a micro limit cycle (a disk on the seam of two wall boxes:
        # unbalanced ~2e-5 of the springs', micrometres) below _SCENE_CAP_TOL
        sim = self.sim
        resting = sim.contact_enabled and sim.data.ncon > 0 and self._last_imbalance < _SCENE_CAP_TOL
        self._converged = report[1] or resting or self._touching_tissue(sim)
        if self._converged:
            self._actuation = actuation
            self._state = self._read(self.live, actuation, report)

    def reset(self, *, actuation: Actuation) -> None:
        self._actuation = actuation
        report = self._rest(actuation, warm=False)
        self._state = None
        self._record(report, actuation)
        if self._state is None:  # unsettled: keep what MuJoCo reached, flagged
            self._state = self._read(self.sim, actuation, report)
        if self.dynamic:
            self._copy_rest_to_live()
            self._state = self._read(self.live, actuation, report)

    def _copy_rest_to_live(self) -> None:
        live, rest = self.live, self.sim
        mujoco.mj_resetData(live.model, live.data)
        live.data.qpos[:] = rest.data.qpos
        live.data.ctrl[:] = rest.data.ctrl
        live.data.xfrc_applied[:] = rest.data.xfrc_applied
        mujoco.mj_forward(live.model, live.data)

    def step(self, command: Actuation) -> None:
        if not self.dynamic:
            self._record(self._rest(command, warm=True), command)
            return
        sim = self.live
        m, d = sim.model, sim.data
        self._apply(sim, command)
        load = self._load(sim)
        saved = (d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.time)
        ok = True
        for _ in range(self.sim_steps):
            if load is not None:
                self._push_load(sim, load)
            mujoco.mj_step(m, d)
        if not math.isfinite(float(d.qpos.sum() + d.qvel.sum())):  # a NaN or inf anywhere spreads to the sum
            ok = False
            d.qpos[:], d.qvel[:], d.act[:], d.time = saved
            mujoco.mj_forward(m, d)
        self.total_steps += self.sim_steps
        residual = float(np.max(np.abs((d.qfrc_smooth + d.qfrc_constraint)[sim.arm_dofs]))) / _MM
        self.settle_steps, self.settled, self._residual, self._converged = self.sim_steps, ok, residual, ok
        if ok:
            self._actuation = command
            self._state = self._read(sim, command, (self.sim_steps, ok, residual))

    def equilibrium(self, actuation: Actuation, *, warm_start: bool = True, contact: bool = True) -> HybridArmState:
        """The rest state ``actuation`` would give (this backend's state does not change);
        ``warm_start=False`` from the straight arm; ``contact=False`` ignores the scene."""
        sim = self.sim
        d = sim.data
        saved = (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.xfrc_applied.copy(), d.time)
        if warm_start and self.dynamic:
            d.qpos[:] = self.live.data.qpos
        report = self._rest(actuation, warm=warm_start, contact=contact)
        state = self._read(sim, actuation, report)
        d.qpos[:], d.qvel[:], d.ctrl[:], d.xfrc_applied[:], d.time = saved
        mujoco.mj_forward(sim.model, d)
        return state

    # --- reading the state ---------------------------------------------------------------------
    def _read(self, sim: _Sim, actuation: Actuation, report: tuple[int, bool, float]) -> HybridArmState:
        d = sim.data
        p = self._params
        n = p.n_units + 1
        # the disks' frames and (with a wrist) the pitch and roll bodies' in one gather
        bodies = sim.frame_bodies
        F = np.zeros((len(bodies), 4, 4))
        F[:, :3, :3] = d.xmat[bodies].reshape(-1, 3, 3)
        F[:, :3, 3] = d.xpos[bodies] / _MM
        F[:, 3, 3] = 1.0
        frames = F[:n]
        R = frames[:, :3, :3]
        rel = np.einsum("nji,njk->nik", R[:-1], R[1:])
        curvatures = _rotvec(rel)[:, :2] / p.disk_spacing
        tip = np.eye(4)
        tip[:3, :3] = d.site_xmat[sim.tip_site].reshape(3, 3)
        if sim.has_wrist:
            jaws = d.site_xpos[sim.jaw_sites] / _MM
            tip[:3, 3] = 0.5 * (jaws[0] + jaws[1])
            pitch = F[n] @ sim.pitch_offset
            roll = F[n + 1] @ sim.roll_offset
        else:
            tip[:3, 3] = d.site_xpos[sim.tip_site] / _MM
            jaws = np.repeat(tip[None, :3, 3], 2, axis=0)
            pitch = roll = tip.copy()
        return HybridArmState(
            curvatures=curvatures, disk_frames=frames, tip_frame=tip, jaw_points=jaws, pitch_frame=pitch,
            roll_frame=roll, converged=bool(report[1]), residual=float(report[2]), iterations=int(report[0]),
            tensions=d.ctrl[sim.motors].astype(float),
            insertion=float(d.qpos[sim.insertion_qpos]) / _MM, wrist=actuation.wrist,
        )

    @staticmethod
    def _body_frame(sim: _Sim, body: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = sim.data.xmat[body].reshape(3, 3)
        T[:3, 3] = sim.data.xpos[body] / _MM
        return T

    @property
    def state(self) -> HybridArmState:
        """The current state (read only): the last rest state, or in dynamic mode the last step's."""
        return self._state

    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel`` the env steps (rebuilt by :meth:`set_params` when the geometry changes)."""
        return self.live.model

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData`` of the current state."""
        return self.live.data

    @property
    def mjcf(self) -> str:
        """The generated XML of the model the env steps."""
        return self.live.xml

    def settle_info(self) -> dict[str, Any]:
        """The last control step's ``settle_steps`` (MuJoCo steps; in dynamic mode the fixed
        steps per control step) and ``settled`` (bool; dynamic: the step stayed finite)."""
        return {"settle_steps": int(self.settle_steps), "settled": bool(self.settled)}

    def tissue_contact_force(self) -> float:
        """The force the tissue block carries, N: |stiffness × displacement| of its spring mount
        (0 without a scene). At rest it is the arm's total contact force on the block (friction
        included); :meth:`contact_normal_force` gives the instantaneous sum of the normal forces."""
        sim = self.live
        if sim.tissue_body < 0:
            return 0.0
        k = float(sim.options["scene"].tissue_stiffness)  # N/mm
        return float(np.linalg.norm(self.tissue_displacement()) * k)

    def contact_normal_force(self) -> float:
        """Sum of the normal forces of the arm's contacts with the tissue block now, N (0 without a scene)."""
        sim = self.live
        if sim.tissue_geom < 0:
            return 0.0
        m, d = sim.model, sim.data
        total = 0.0
        f = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            if con.geom1 == sim.tissue_geom or con.geom2 == sim.tissue_geom:
                mujoco.mj_contactForce(m, d, i, f)
                total += abs(f[0])
        return total

    def tissue_displacement(self) -> np.ndarray:
        """(3,) mm: how far the tissue block has been pushed from its rest place (zeros without a scene)."""
        sim = self.live
        if sim.tissue_body < 0:
            return np.zeros(3)
        m = sim.model
        adr = [m.jnt_qposadr[m.joint(f"tissue_{a}").id] for a in "xyz"]
        return sim.data.qpos[adr] / _MM

    def actuation(self) -> Actuation:
        return self._actuation

    def tip_frame(self) -> np.ndarray:
        return self._state.tip_frame.copy()

    def tip_position(self) -> np.ndarray:
        return self._state.tip_frame[:3, 3].copy()

    def approach_direction(self) -> np.ndarray:
        return self._state.tip_frame[:3, 2].copy()

    def disk_positions(self) -> np.ndarray:
        return self._state.disk_frames[:, :3, 3].copy()

    def disk_frames(self) -> np.ndarray:
        return self._state.disk_frames.copy()

    def jaw_points(self) -> np.ndarray:
        return self._state.jaw_points.copy()

    def backbone_points(self) -> np.ndarray:
        """(N + n + 1, 3) mm: disk 0, then every joint and disk centre along the backbone."""
        sim = self.live
        d = sim.data
        pts = [d.xpos[sim.disk_bodies[0]]]
        k = sim.links_per_unit
        for i, body in enumerate(sim.link_bodies, start=1):
            pts.append(d.xpos[body])
            if i % k == 0:
                pts.append(d.xpos[sim.disk_bodies[i // k]])
        return np.array(pts) / _MM

    def base_tensions(self) -> np.ndarray:
        return self._state.tensions.copy()

    def converged(self) -> bool:
        return bool(self._converged)

    def residual(self) -> float:
        return float(self._residual)

    def batched(self, num_envs: int) -> Any:
        raise BackendError("backend 'mujoco' of 'hybrid_arm' has no batched form (one MuJoCo model per env): use "
                           "gym.make_vec(..., vectorization_mode='sync') or 'async'")

    # --- pictures ---------------------------------------------------------------------------------
    def render(self, width: int = 640, height: int = 480, *, camera: str = "side",
               target: np.ndarray | None = None) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 of the current state through ``mujoco.Renderer``
        (offscreen: ``MUJOCO_GL=egl`` before mujoco is imported where there is no display);
        ``target`` (mm, world frame) places the green target marker (default: hidden)."""
        sim = self.live
        d = sim.data
        d.mocap_pos[sim.target_mocap] = (np.asarray(target, float) * _MM if target is not None else (0.0, 0.0, -1.0))
        mujoco.mj_kinematics(sim.model, d)
        return self._frames.draw(sim.model, d, camera, width, height)


    def __getstate__(self) -> dict[str, Any]:
        return self.__dict__.copy()  # MjModel and MjData pickle; the renderer pickles empty
