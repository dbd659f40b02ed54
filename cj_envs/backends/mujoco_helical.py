"""MuJoCo backends of one helical joint (system ``"helical"``) and of the two-joint series of
Fig. 16 (system ``"helical_series"``), ``backend="mujoco"``.

The physics is the discretised rod of :mod:`cj_envs.models.mjcf.helical` (ball joints with
n·EI/L, axial slides, four spatial tendons pulled by tendon motors), generated from the same
:class:`~cj_envs.models.helical_joint.HelicalJointParams`. It answers the protocol of
:class:`~cj_envs.backends.helical.HelicalBackend` in the same units (mm, N), so the envs do not
change: the cable drive (slew-rate-limited tensions or pulls, the sign convention, the tip load)
is the analytic backend's, inherited; only the equilibrium under the drive's tensions comes from
MuJoCo instead of eqs. (16)-(20). The series (:class:`MujocoHelicalSeriesBackend`,
``cj_envs/HelicalReach2-v0``) is the same drive over
:func:`~cj_envs.models.mjcf.helical.helical_series_mjcf`: two such chains, the distal one on a
mount turned by ``cable_offset``, its cables run through every link of the proximal one, so they
load it as the analytic series has them; each joint's bending angle is read between its end
frames, its yield ratio from its most bent ball joint. Both share :class:`_MujocoDrive` (the
settle, the pull fixed point, the state kept around target poses) and :class:`_MujocoViews`
(named queries, pictures).

Quasi-static, like the analytic model: every equilibrium is MuJoCo run to rest. The settle loop
steps until every DOF's unbalanced generalized force (the smooth force without the damping term)
is below what its own spring exerts at ``settle_tol`` of displacement (rad for the balls, m for
the slides; default 1e-6, i.e. at most ~1e-3 mm at the tip), or ``max_settle_steps`` (default 500)
have run. :meth:`MujocoHelicalBackend.settle_info` reports the last control step's steps and
whether it settled; an unsettled step also sets ``solver_failed`` (the env's ``info`` flag).
Each step starts from the previous rest state (warm); resets and target poses
(``pose_of_forces``) start from the straight joint, so they do not depend on the history.

In displacement mode the pulls are met by a fixed point on the tensions: the analytic model's
inverse (closed form for one joint, the series' LCP) applied to the commanded pulls corrected by
the MuJoCo-minus-analytic pull of the last iterate, for the taut cables only (correcting a slack
cable's target flipped the series' taut set from iterate to iterate, measured); each iterate one
settle; converged when the taut cables' pulls are within ``pull_tol`` mm (default 1e-4),
``solver_failed`` otherwise.

Cables without tendons (``tendons=False``, the default where numba is installed): MuJoCo's
spatial tendons cost most of a step (at 20 links, 260 of 450 µs per ``mj_step``: 4 cables through
168 sites, a Jacobian per straight piece; measured with MuJoCo's timers), so the model is compiled
without its tendons and motors and the backend applies the cables' forces between ``mj_step1``
and ``mj_step2`` (:func:`cable_forces`, compiled in
:mod:`cj_envs.backends._mujoco_helical_kernels`): each piece pulls its two sites together with
the cable's tension, the site forces are summed as wrenches over each body's subtree and
projected on MuJoCo's dof axes, the tendon motors' generalized forces to round-off (tested), so
the rest states are the same (tip within 1e-9 mm, the same settle steps). The cables' lengths
come from the same sites. Pictures are drawn through a copy of the model with its tendons.

Settle speed: every DOF of the chain is an oscillator of the same ω (the armature rules its
inertia) with implicit damping and an explicit spring, so one MuJoCo step maps (e, w), the offset
from rest and the step's displacement, by w' = (w − h² e)/s, e' = e + w' (h = ω·dt,
s = 1 + 2ζh): its eigenvalues multiply to 1/s, and at h = √s − 1 they are a double one of
modulus 1/√s = 1/(1 + h), the fastest the iteration gets for that h; it is stable while
h < 2ζ + 2√(ζ² + 1). The generator's ω·dt = 1.5, ζ = 1.5 (modulus 0.43) took 14.7 steps to rest
(40 random forces from straight, 20 links, measured); the backend's default
(:data:`SETTLE_OMEGA_DT` = 15, :data:`SETTLE_DAMPING_RATIO` = 8.5: timestep = 15/ω = 10 ms,
modulus 1/16, 2.3× inside the stability bound) takes 7.0 (the series at 10 links: 16.0 → 7.8),
the rest states within the settle tolerance of each other (1e-3 mm at the tip). Giving
``timestep`` or ``damping_ratio`` uses the generator's defaults for the other.

What it does not model: cable friction (``cable_mu`` > 0 raises; the analytic backend has it).
Gravity is off by default (``gravity=True`` adds the coil's weight; the analytic model has none).

One env at a time: ``batched`` raises (the native vector env batches the
analytic backend only; use ``gym.make_vec(..., vectorization_mode="sync")``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import xml.etree.ElementTree as ET
from typing import Any

import mujoco
import numpy as np

from cj_envs.backends import BackendError
from cj_envs.backends._mujoco_viewer import MujocoFrames
from cj_envs.backends.helical import (
    AnalyticHelicalBackend,
    AnalyticHelicalBatch,
    AnalyticHelicalSeriesBackend,
    AnalyticHelicalSeriesBatch,
)
from cj_envs.models import helical_joint as hj
from cj_envs.models._engines import load_kernels, resolve_engine
from cj_envs.models.helical_joint import HelicalJointParams, HelicalSeriesParams
from cj_envs.models.mjcf.helical import (
    CABLE_NAMES,
    chain_constants,
    helical_joint_mjcf,
    helical_series_mjcf,
    series_chain_constants,
)

__all__ = ["MujocoHelicalBackend", "MujocoHelicalBatch", "MujocoHelicalSeriesBackend", "MujocoHelicalSeriesBatch",
           "MATERIAL_FIELDS", "SERIES_FACTOR_FIELDS", "cable_forces", "SETTLE_OMEGA_DT", "SETTLE_DAMPING_RATIO"]

_MM = 1e-3  # m per mm
#: params fields that change only stiffnesses (set as model fields, no rebuild); any other rebuilds
MATERIAL_FIELDS = frozenset({"E", "G", "lambda_theta", "lambda_y", "yield_strength", "stress_concentration",
                             "material"})
#: the settle's default ω·dt and damping ratio (when neither ``timestep`` nor ``damping_ratio`` is
#: given): the fastest-converging pair of the linear iteration (module docstring, "Settle speed")
SETTLE_OMEGA_DT = 15.0
SETTLE_DAMPING_RATIO = 8.5
#: the series' own fields that change only stiffnesses (its joints' MATERIAL_FIELDS too)
SERIES_FACTOR_FIELDS = frozenset({"modulus_factor", "lambda_theta_factor", "lambda_y_factor"})


class _Sim:
    """The compiled model and its data, with the named indices the backend reads."""

    def __init__(self, params: HelicalJointParams, mjcf: dict[str, Any], tendons: bool = True) -> None:
        self.params = params
        self.mjcf = dict(mjcf)
        self.xml = helical_joint_mjcf(params, **self.mjcf)
        self._compile(tendons)
        m = self.model
        self.n_links = int(self.mjcf.get("n_links", 20))
        self.omega = float(self.mjcf.get("omega", 1500.0))
        self.damping_ratio = float(self.mjcf.get("damping_ratio", 1.5))
        self.balls = np.array([m.joint(f"bend{i}").id for i in range(1, self.n_links + 1)])
        self.slides = np.array([m.joint(f"axial{i}").id for i in range(self.n_links + 1)])
        self.ball_qpos = np.array([m.jnt_qposadr[j] for j in self.balls])
        self.slide_qpos = m.jnt_qposadr[self.slides]
        self.tendons = self._cables([CABLE_NAMES])  # (joints, 4): +x, +y, −x, −y
        self.actuators = self._motors([[c.replace("cable_", "motor_") for c in CABLE_NAMES]])
        self.tip_site = m.site("tip").id
        self.tip_body = m.body(f"link{self.n_links}_distal").id
        self.target_mocap = m.body_mocapid[m.body("target").id]
        self.link_bodies = np.array([m.body(n).id for n in ["base"] + [f"link{i}" for i in range(1, self.n_links + 1)]])
        mujoco.mj_forward(m, self.data)
        self.rest_lengths = self.cable_lengths()
        self._dof_stiffness()

    def _compile(self, tendons: bool) -> None:
        """The model of ``self.xml``: as written (``tendons``), or without its tendons and motors,
        the cables' paths (site ids) kept for :func:`cable_forces`."""
        self.has_tendons = bool(tendons)
        root = ET.fromstring(self.xml)
        spatial = root.find("tendon")
        self.cable_names = [t.get("name") for t in spatial]
        paths = [[site.get("site") for site in t] for t in spatial]
        self.max_tension = float(self.mjcf.get("max_tension", 100.0))
        if not tendons:
            root.remove(spatial)
            root.remove(root.find("actuator"))
        self.model = m = mujoco.MjModel.from_xml_string(self.xml if tendons else ET.tostring(root, encoding="unicode"))
        self.data = mujoco.MjData(m)
        ids = [np.array([m.site(name).id for name in path]) for path in paths]
        self.path_sites = np.concatenate(ids)
        self.path_num = np.array([len(i) for i in ids])
        self.path_adr = np.concatenate([[0], np.cumsum(self.path_num)[:-1]])
        last = np.cumsum(self.path_num) - 1
        pieces = np.setdiff1d(np.arange(len(self.path_sites) - 1), last)  # consecutive sites of one cable
        self.piece_a, self.piece_b = self.path_sites[pieces], self.path_sites[pieces + 1]
        self.piece_cable = np.searchsorted(last, pieces)
        #: each cable's tension (N), the motors' controls when there are no motors
        self.tension = np.zeros(len(paths))
        self._bind()

    def _bind(self) -> None:
        """The numba kernel's arguments (model and data array views, the paths, the tensions),
        gathered once (again after unpickling: a pickled view would no longer be the data's)."""
        m, d = self.model, self.data
        self._kernel_args: tuple[Any, ...] | None = None
        if not self.has_tendons:
            self._kernel_args = (d.site_xpos, m.site_bodyid, d.subtree_com, m.body_rootid, m.body_parentid, d.cdof,
                                 m.dof_bodyid, self.path_sites, self.path_adr, self.path_num, self.tension,
                                 d.qfrc_applied)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_kernel_args"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def _cables(self, names: list[list[str]]) -> np.ndarray:
        """Indices (tendon ids, or the cables' order without tendons) of the cables named ``names``."""
        return np.array([[self.cable_names.index(c) for c in row] for row in names])

    def _motors(self, names: list[list[str]]) -> np.ndarray | None:
        return np.array([[self.model.actuator(a).id for a in row] for row in names]) if self.has_tendons else None

    def cable_lengths(self) -> np.ndarray:
        """Each cable's length (J, 4) m along its sites (the tendon's), at the current kinematics."""
        pos = self.data.site_xpos
        pieces = np.sqrt(np.sum((pos[self.piece_b] - pos[self.piece_a]) ** 2, axis=1))
        return np.bincount(self.piece_cable, weights=pieces, minlength=len(self.cable_names))[self.tendons]

    def set_tensions(self, tensions: np.ndarray) -> None:
        """The cables' tensions (J, 4) N, clamped to [0, ``max_tension``] as the motors' control range."""
        if self.has_tendons:
            self.data.ctrl[self.actuators] = tensions
        else:
            self.tension[self.tendons] = np.clip(tensions, 0.0, self.max_tension)

    def step(self, kernels: Any) -> None:
        """One MuJoCo step; without tendons the cables' forces between its two halves (``kernels``:
        the numba module, or None for the numpy :func:`cable_forces`)."""
        m, d = self.model, self.data
        if self.has_tendons:
            mujoco.mj_step(m, d)
            return
        mujoco.mj_step1(m, d)
        if kernels is not None:
            kernels.cable_forces(*self._kernel_args)
        else:
            d.qfrc_applied[:] = cable_forces(m, d, self.path_sites, self.path_adr, self.path_num, self.tension)
        mujoco.mj_step2(m, d)

    def _dof_stiffness(self) -> None:
        m = self.model
        k = np.zeros(m.nv)
        for j in range(m.njnt):
            a = m.jnt_dofadr[j]
            k[a:a + (3 if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL else 1)] = m.jnt_stiffness[j]
        self.dof_stiffness = k
        self.inv_stiffness = 1.0 / k

    def check(self, params: HelicalJointParams) -> None:
        """Raise ``ValueError`` for params the chain cannot model (cable friction)."""
        chain_constants(params, self.n_links)

    def material_only(self, params: HelicalJointParams) -> bool:
        """Whether ``params`` differ from the compiled ones in stiffness only (set as fields)."""
        old = self.params
        return {f.name for f in dataclasses.fields(params)
                if getattr(params, f.name) != getattr(old, f.name)} <= MATERIAL_FIELDS

    def set_material(self, params: HelicalJointParams) -> None:
        """New stiffnesses (and the armature and damping that scale with them) as model fields."""
        c = chain_constants(params, self.n_links)
        m = self.model
        m.jnt_stiffness[self.balls] = c.bend_stiffness
        m.jnt_stiffness[self.slides] = c.axial_stiffness
        m.jnt_stiffness[self.slides[[0, -1]]] = 2.0 * c.axial_stiffness
        self._dof_stiffness()
        m.dof_armature[:] = self.dof_stiffness / self.omega**2
        m.dof_damping[:] = 2.0 * self.damping_ratio * self.dof_stiffness / self.omega
        self.params = params


class _MujocoDrive:
    """The analytic backend's cable drive (a batch of one) over MuJoCo's equilibria: mixed in
    before the analytic batch class it replaces the statics of (``_analytic``), with the compiled
    model of ``_sim_class``. Subclasses read the rest state (``_read``)."""

    _analytic: Any = None  # the analytic batch class (its closed forms seed the pull → tension solve)
    _sim_class: Any = None

    def __init__(self, params: Any, num_envs: int = 1, *, control_dt: float, force_rate: float,
                 pull_rate: float, settle_tol: float = 1e-6, max_settle_steps: int = 500, pull_tol: float = 1e-4,
                 engine: str | None = None, tendons: bool | None = None, **mjcf: Any) -> None:
        if num_envs != 1:
            raise BackendError(f"the mujoco backend of {self._system!r} simulates one env; use "
                               "gym.make_vec(..., vectorization_mode='sync') for several")
        if not isinstance(params, self._params_class):
            raise TypeError(f"expected {self._params_class.__name__}, got {type(params).__name__}")
        if not (settle_tol > 0 and pull_tol > 0) or int(max_settle_steps) < 1:
            raise ValueError("settle_tol and pull_tol must be > 0 and max_settle_steps >= 1")
        self.settle_tol = float(settle_tol)
        self.max_settle_steps = int(max_settle_steps)
        self.pull_tol = float(pull_tol)
        if tendons is not None and not isinstance(tendons, bool):
            raise TypeError(f"backend_kwargs tendons must be a bool or None, got {tendons!r}")
        if tendons is None:  # without numba the numpy cable forces cost more than MuJoCo's tendons
            tendons = resolve_engine("auto") == "numpy"
        self._kernels = None if tendons else _cable_kernels()
        if "timestep" not in mjcf and "damping_ratio" not in mjcf:
            mjcf = {**mjcf, "timestep": SETTLE_OMEGA_DT / float(mjcf.get("omega", 1500.0)),
                    "damping_ratio": SETTLE_DAMPING_RATIO}
        self.sim = self._sim_class(params, mjcf, tendons)
        self.settle_steps = 0
        self.settled = True
        self.total_settle_steps = 0
        # the analytic batch's ``engine`` picks how its closed forms run; MuJoCo's equilibria replace
        # them here, and the closed forms that seed the pull solve are called on the class (numpy)
        extra = {} if engine is None else {"engine": "numpy"}
        super().__init__(params, 1, control_dt=control_dt, force_rate=force_rate, pull_rate=pull_rate, **extra)

    _system = "helical"

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_kernels"] = state["_kernels"] is not None  # a module does not pickle: whether it was loaded
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernels = _cable_kernels() if state["_kernels"] else None

    # --- MuJoCo to rest ---------------------------------------------------------------------
    def _apply(self, forces: np.ndarray) -> None:
        """Tensions of the signed forces (per pair of cables, its sign picks the cable) as the
        motors' controls; the tip load on the last body."""
        sim, d = self.sim, self.sim.data
        f = forces[0]
        joints = sim.tendons.shape[0]  # (J, 4) cables of +x, +y, −x, −y per joint
        f = f.reshape(joints, 2)
        sim.set_tensions(np.concatenate([np.maximum(f, 0.0), np.maximum(-f, 0.0)], axis=1))
        load = self.tip_load[0]
        d.xfrc_applied[sim.tip_body, :3] = load[:3]
        d.xfrc_applied[sim.tip_body, 3:] = load[3:] * _MM  # N·mm → N·m

    def _settle(self) -> None:
        """Step to rest (see the module docstring); then one forward pass for the rest state's quantities."""
        sim = self.sim
        m, d = sim.model, sim.data
        damping, inv_k, tol = m.dof_damping, sim.inv_stiffness, self.settle_tol
        settled = False
        steps = 0
        step, kernels = sim.step, self._kernels
        while steps < self.max_settle_steps:
            step(kernels)
            steps += 1
            residual = (d.qfrc_smooth + damping * d.qvel) * inv_k
            if np.max(np.abs(residual)) < tol:
                settled = True
                break
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        self.settle_steps, self.settled = steps, settled
        self.total_settle_steps += steps

    def _pulled_of(self, forces: np.ndarray) -> np.ndarray:
        """(1, n_cables) signed shortening (mm) of the cable each force's sign selects (negated for
        the −x, −y cables), as the analytic statics' ``pulled``."""
        sim = self.sim
        shortening = (sim.rest_lengths - sim.cable_lengths()) / _MM  # (J, 4): +x, +y, −x, −y
        f = forces[0].reshape(-1, 2)
        return np.where(f >= 0, shortening[:, :2], -shortening[:, 2:]).reshape(1, -1)

    def _read(self, forces: np.ndarray) -> Any:
        raise NotImplementedError

    def _statics(self, forces: np.ndarray, coefficients: Any, friction: bool) -> Any:  # type: ignore[override]
        self._apply(forces)
        self._settle()
        return self._read(forces)

    def _solve(self, forces: np.ndarray, idx: np.ndarray | None, *, warm: bool = False,
               strict: bool = True) -> Any:
        # the tip load is MuJoCo's (xfrc_applied at the tip), not the analytic loaded chain
        return self._statics(forces, None, False)

    def _straight(self) -> None:
        d = self.sim.data
        mujoco.mj_resetData(self.sim.model, d)

    def _forces_of(self, pulls: np.ndarray, coefficients: Any, taut: Any) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[override]
        """Tensions (1, n_cables) N whose MuJoCo rest state pulls the taut cables in by ``pulls``
        (1, n_cables) mm: the analytic inverse of the pulls corrected by the MuJoCo − analytic pull
        of the last iterate (module docstring)."""
        c = coefficients
        correction = np.zeros_like(pulls)
        forces = None
        ok = False
        for _ in range(8):
            forces, solved = self._analytic._forces_of(pulls - correction, c, taut)
            if not np.all(solved):
                break
            statics = self._statics(forces, c, False)
            taut = forces != 0.0
            miss = statics.pulled[0] - pulls[0]
            if self.settled and np.all(np.abs(miss[taut[0]]) < self.pull_tol):
                ok = True
                break
            analytic = self._analytic._statics(forces, c, False).pulled
            # only the taut cables' targets move: a slack cable's pull is not met (it is slack),
            # and moving its target flips the series' taut set between iterates
            correction = np.where(taut, statics.pulled - analytic, 0.0)
        return forces, np.array([ok and self.settled])

    # --- the drive, with MuJoCo's state handled ------------------------------------------------
    def reset(self, idx: np.ndarray, *, forces: np.ndarray | None = None, pulls: np.ndarray | None = None) -> None:
        self._straight()
        super().reset(idx, forces=forces, pulls=pulls)
        if not self.settled:
            self.failed = np.array([True])

    def step(self, command: np.ndarray, *, mode: str = "force") -> None:
        super().step(command, mode=mode)
        if not self.settled and not self.failed[0]:
            self.failed = np.array([True])

    def pose_of_forces(self, forces: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (1, 3) mm and axis under ``forces`` from the straight joint; the state is kept."""
        d = self.sim.data
        saved = (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), self.sim.tension.copy(), d.xfrc_applied.copy(), d.time)
        report = (self.settle_steps, self.settled)
        self._straight()
        statics = self._statics(self._rows("forces", forces, 1), None, False)
        d.qpos[:], d.qvel[:], d.ctrl[:], self.sim.tension[:], d.xfrc_applied[:], d.time = saved
        mujoco.mj_forward(self.sim.model, d)
        self.settle_steps, self.settled = report
        return statics.tip_position, statics.tip_axis

    def set_params(self, params: Any, idx: np.ndarray) -> None:
        params = list(params)
        if len(params) != 1:
            raise ValueError(f"set_params: {len(params)} params for a batch of one")
        p = params[0]
        if not isinstance(p, self._params_class):
            raise TypeError(f"expected {self._params_class.__name__}, got {type(p).__name__}")
        self.sim.check(p)  # rejects what the chain cannot model (cable friction)
        if self.sim.material_only(p):
            self.sim.set_material(p)
        else:
            d = self.sim.data
            qpos, ctrl, tension = d.qpos.copy(), d.ctrl.copy(), self.sim.tension.copy()
            self.sim = self._sim_class(p, self.sim.mjcf, self.sim.has_tendons)
            self.sim.data.qpos[:], self.sim.data.ctrl[:], self.sim.tension[:] = qpos, ctrl, tension
        super().set_params([p], idx)


def _cable_kernels() -> Any:
    """The numba cable forces (:mod:`cj_envs.backends._mujoco_helical_kernels`), or None without numba."""
    if resolve_engine("auto") == "numpy":
        return None
    return load_kernels("cj_envs.backends._mujoco_helical_kernels", "the MuJoCo helical chains")


def cable_forces(model: Any, data: Any, path_sites: np.ndarray, path_adr: np.ndarray, path_num: np.ndarray,
                 tensions: np.ndarray) -> np.ndarray:
    """The generalized forces (nv,) of cables pulled by ``tensions`` (C,) N along site paths
    (``path_sites`` concatenated; cable c's ``path_num[c]`` sites from ``path_adr[c]``), what
    MuJoCo's spatial tendons with those motor forces apply: each straight piece pulls its two
    sites toward each other with the tension; the sites' forces are summed per body as a wrench
    about its tree's centre of mass (``subtree_com`` of ``body_rootid``), over each body's
    subtree, and projected on the com-based dof axes ``cdof`` (rotation, then translation).
    The numpy reference of the numba kernel the backend runs (``tendons=False``)."""
    m, d = model, data
    pos = d.site_xpos
    wrench = np.zeros((m.nbody, 6))
    for c, t in enumerate(np.asarray(tensions, dtype=float)):
        if t == 0.0:
            continue
        sites = path_sites[path_adr[c]:path_adr[c] + path_num[c]]
        p = pos[sites]
        u = np.diff(p, axis=0)
        u *= t / np.sqrt(np.sum(u * u, axis=1, keepdims=True))
        f = np.zeros_like(p)
        f[:-1] += u
        f[1:] -= u
        bodies = m.site_bodyid[sites]
        r = p - d.subtree_com[m.body_rootid[bodies]]
        np.add.at(wrench, bodies, np.hstack([np.cross(r, f), f]))
    for body in range(m.nbody - 1, 0, -1):  # a child's id is larger than its parent's
        wrench[m.body_parentid[body]] += wrench[body]
    return np.sum(d.cdof * wrench[m.dof_bodyid], axis=1)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (rad) between unit vectors a and b, from their chord (accurate near 0)."""
    chord = math.sqrt(float(np.sum((a - b) ** 2)))
    return 2.0 * math.asin(min(0.5 * chord, 1.0))


def _ball_angles(q: np.ndarray) -> np.ndarray:
    """Rotation angles (rad) of ball joints from their quaternions (k, 4)."""
    return 2.0 * np.arctan2(np.linalg.norm(q[:, 1:], axis=1), np.abs(q[:, 0]))


class MujocoHelicalBatch(_MujocoDrive, AnalyticHelicalBatch):
    """The analytic backend's cable drive (a batch of one) over MuJoCo's equilibria."""

    _analytic = AnalyticHelicalBatch
    _sim_class = _Sim

    def _read(self, forces: np.ndarray) -> hj.JointStatics:
        sim, d = self.sim, self.sim.data
        tip = d.site_xpos[sim.tip_site] / _MM
        axis = d.site_xmat[sim.tip_site].reshape(3, 3)[:, 2].copy()
        theta = _angle(axis, np.array([0.0, 0.0, 1.0]))
        compression = -float(np.sum(d.qpos[sim.slide_qpos])) / _MM
        angles = _ball_angles(d.qpos[sim.ball_qpos[:, None] + np.arange(4)])
        # the peak bending moment of the chain (N·mm) as the F_xy that would give it, M = F_xy D/2
        moment = float(np.max(angles)) * sim.model.jnt_stiffness[sim.balls[0]] / _MM
        c = self.coefficients
        f_equiv = moment / (0.5 * float(c.D[0]))
        return hj.JointStatics(theta=np.array([theta]), compression=np.array([compression]),
                               yield_ratio=np.array([float(c.yield_per_newton[0]) * f_equiv]),
                               tip_position=tip[None].copy(), tip_axis=axis[None], pulled=self._pulled_of(forces))


class _SeriesSim(_Sim):
    """The two-joint series' compiled model and its data, with the named indices the backend reads."""

    def __init__(self, params: HelicalSeriesParams, mjcf: dict[str, Any], tendons: bool = True) -> None:  # noqa: D107
        self.params = params
        self.mjcf = dict(mjcf)
        self.xml = helical_series_mjcf(params, **self.mjcf)
        self._compile(tendons)
        m = self.model
        self.n_links = n = int(self.mjcf.get("n_links", 20))
        self.omega = float(self.mjcf.get("omega", 1500.0))
        self.damping_ratio = float(self.mjcf.get("damping_ratio", 1.5))
        prefixes = ("proximal_", "distal_")
        self.chain_balls = np.array([[m.joint(f"{p}bend{i}").id for i in range(1, n + 1)] for p in prefixes])
        self.chain_slides = np.array([[m.joint(f"{p}axial{i}").id for i in range(n + 1)] for p in prefixes])
        self.balls = self.chain_balls.ravel()
        self.slides = self.chain_slides.ravel()
        self.ball_qpos = m.jnt_qposadr[self.chain_balls]  # (2, n)
        self.chain_slide_qpos = m.jnt_qposadr[self.chain_slides]  # (2, n + 1)
        self.slide_qpos = self.chain_slide_qpos.ravel()
        self.tendons = self._cables([[f"cable{j}_{c[6:]}" for c in CABLE_NAMES] for j in (1, 2)])
        self.actuators = self._motors([[f"motor{j}_{c[6:]}" for c in CABLE_NAMES] for j in (1, 2)])
        self.tip_site = m.site("tip").id
        self.end_site = m.site("proximal_end").id
        self.mount_body = m.body("distal_mount").id
        self.tip_body = m.body(f"distal_link{n}_distal").id
        self.target_mocap = m.body_mocapid[m.body("target").id]
        self.link_bodies = np.array([m.body(f"{p}{b}").id for p in prefixes
                                     for b in ["base"] + [f"link{i}" for i in range(1, n + 1)]])
        mujoco.mj_forward(m, self.data)
        self.rest_lengths = self.cable_lengths()
        self._dof_stiffness()

    def check(self, params: HelicalSeriesParams) -> None:
        series_chain_constants(params, self.n_links)

    def material_only(self, params: HelicalSeriesParams) -> bool:
        old = self.params
        for f in dataclasses.fields(params):
            new_v, old_v = getattr(params, f.name), getattr(old, f.name)
            if f.name in ("proximal", "distal"):
                if {g.name for g in dataclasses.fields(new_v)
                        if getattr(new_v, g.name) != getattr(old_v, g.name)} - MATERIAL_FIELDS:
                    return False
            elif new_v != old_v and f.name not in SERIES_FACTOR_FIELDS:
                return False
        return True

    def set_material(self, params: HelicalSeriesParams) -> None:  # type: ignore[override]
        m = self.model
        for j, c in enumerate(series_chain_constants(params, self.n_links)):
            m.jnt_stiffness[self.chain_balls[j]] = c.bend_stiffness
            m.jnt_stiffness[self.chain_slides[j]] = c.axial_stiffness
            m.jnt_stiffness[self.chain_slides[j][[0, -1]]] = 2.0 * c.axial_stiffness
        self._dof_stiffness()
        m.dof_armature[:] = self.dof_stiffness / self.omega**2
        m.dof_damping[:] = 2.0 * self.damping_ratio * self.dof_stiffness / self.omega
        self.params = params


class MujocoHelicalSeriesBatch(_MujocoDrive, AnalyticHelicalSeriesBatch):
    """The analytic series backend's cable drive (a batch of one) over MuJoCo's equilibria."""

    _analytic = AnalyticHelicalSeriesBatch
    _sim_class = _SeriesSim
    _system = "helical_series"

    def _read(self, forces: np.ndarray) -> hj.SeriesStatics:
        sim, d = self.sim, self.sim.data
        tip = d.site_xpos[sim.tip_site] / _MM
        axis = d.site_xmat[sim.tip_site].reshape(3, 3)[:, 2].copy()
        end = d.site_xpos[sim.end_site] / _MM
        end_axis = d.site_xmat[sim.end_site].reshape(3, 3)[:, 2].copy()
        theta = np.array([_angle(end_axis, np.array([0.0, 0.0, 1.0])), _angle(axis, end_axis)])
        compression = -np.sum(d.qpos[sim.chain_slide_qpos], axis=1) / _MM
        c = self.coefficients
        ratios = []
        for j, joint in enumerate((c.proximal, c.distal)):
            angles = _ball_angles(d.qpos[sim.ball_qpos[j][:, None] + np.arange(4)])
            moment = float(np.max(angles)) * sim.model.jnt_stiffness[sim.chain_balls[j][0]] / _MM  # N·mm
            ratios.append(float(joint.yield_per_newton[0]) * moment / (0.5 * float(joint.D[0])))
        return hj.SeriesStatics(theta=theta[None], compression=compression[None], yield_ratio=np.array([ratios]),
                                proximal_end=end[None].copy(), tip_position=tip[None].copy(), tip_axis=axis[None],
                                pulled=self._pulled_of(forces))


class _MujocoViews:
    """MuJoCo's own queries and pictures of a backend whose ``batch.sim`` holds the model."""

    name = "mujoco"
    system = ""

    def _init_views(self) -> None:
        self._frames = MujocoFrames()

    def batched(self, num_envs: int) -> Any:
        raise BackendError(f"backend 'mujoco' of {self.system!r} has no batched form (one MuJoCo model per env): "
                           "use gym.make_vec(..., vectorization_mode='sync') or 'async'")

    def _after_set_params(self) -> None:
        if self._frames.model is not None and self._frames.model is not self.model:
            self._frames.close()  # a rebuilt model needs a new renderer

    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel`` (rebuilt by :meth:`set_params` when the geometry changes)."""
        return self.batch.sim.model

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData`` at the last rest state."""
        return self.batch.sim.data

    @property
    def mjcf(self) -> str:
        """The generated XML."""
        return self.batch.sim.xml

    def settle_info(self) -> dict[str, Any]:
        """The last equilibrium's settle: ``settle_steps`` (MuJoCo steps) and ``settled`` (bool)."""
        return {"settle_steps": int(self.batch.settle_steps), "settled": bool(self.batch.settled)}

    def link_positions(self) -> np.ndarray:
        """The centre line at the base of every link body (each chain's base, its ball joints) and
        the tip, (k, 3) mm."""
        sim = self.batch.sim
        pts = sim.data.xpos[sim.link_bodies]
        return np.vstack([pts, sim.data.site_xpos[sim.tip_site]]) / _MM

    def _site_frame(self, site: int) -> np.ndarray:
        d = self.batch.sim.data
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[site] / _MM
        return T

    def render(self, width: int = 640, height: int = 480, *, camera: str = "side",
               target: np.ndarray | None = None) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 of the rest state through ``mujoco.Renderer``
        (offscreen: set ``MUJOCO_GL=egl`` before importing mujoco where there is no display);
        ``target`` (mm, base frame) places the green target marker (default: hidden below the floor).
        A model without tendons (``tendons=False``) is drawn through a copy with them (compiled at
        the first picture), so the cables show."""
        sim = self.batch.sim
        if not sim.has_tendons:
            if getattr(self, "_render_sim", None) is None or self._render_sim[0] is not sim:
                self._render_sim = (sim, type(sim)(sim.params, sim.mjcf, True))
            shown = self._render_sim[1]
            shown.data.qpos[:] = sim.data.qpos
            sim = shown
        d = sim.data
        d.mocap_pos[sim.target_mocap] = (np.asarray(target, float) * _MM if target is not None
                                         else (0.0, 0.0, -10.0 * float(sim.model.stat.extent)))
        mujoco.mj_kinematics(sim.model, d)
        if sim is not self.batch.sim:
            mujoco.mj_comPos(sim.model, d)
            mujoco.mj_tendon(sim.model, d)
        return self._frames.draw(sim.model, d, camera, width, height)


    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()  # MjModel and MjData pickle; the renderer (a GL context) does not
        state.update(_render_sim=None)
        return state


class MujocoHelicalBackend(_MujocoViews, AnalyticHelicalBackend):
    """One helical joint simulated by MuJoCo (see the module docstring); the analytic backend's
    protocol and cable drive.

    ``backend_kwargs``: ``n_links`` (20), ``gravity`` (False), ``settle_tol`` (1e-6),
    ``max_settle_steps`` (500), ``pull_tol`` (1e-4 mm), ``tendons`` (None: False where numba is
    installed, else True; module docstring, "Cables without tendons") and the generator's ``timestep``,
    ``omega``, ``damping_ratio``, ``density`` (:func:`~cj_envs.models.mjcf.helical.helical_joint_mjcf`).
    """

    system = "helical"

    def __init__(self, params: HelicalJointParams, *, control_dt: float = 0.05, force_rate: float = 200.0,
                 pull_rate: float | None = None, **options: Any) -> None:
        chain_constants(params, int(options.get("n_links", 20)))  # a clear error before compiling
        self._options = dict(options)
        self._batch_class = functools.partial(MujocoHelicalBatch, **options)  # type: ignore[assignment]
        super().__init__(params, control_dt=control_dt, force_rate=force_rate, pull_rate=pull_rate)
        self._init_views()

    def check_params(self, params: HelicalJointParams) -> None:
        """Raise ``ValueError`` when this backend cannot simulate ``params`` (the env calls it on
        the corners of its randomization when it is made, so a preset the MJCF chain cannot follow
        fails there, not at a later reset)."""
        if params.cable_mu != 0.0:
            raise ValueError(f"cable_mu = {params.cable_mu}: cable friction is not modelled in the MJCF chain yet "
                             "(the analytic backend has it); randomize without 'friction'/'cable_mu'")

    def set_params(self, params: HelicalJointParams) -> None:
        super().set_params(params)
        self._after_set_params()

    def joint_frames(self) -> np.ndarray:
        return self._site_frame(self.batch.sim.tip_site)[None]

    def bending_planes(self) -> np.ndarray:
        axis = self.tip_axis()
        return np.array([math.atan2(axis[1], axis[0]) if math.hypot(axis[0], axis[1]) > 0 else 0.0])


class MujocoHelicalSeriesBackend(_MujocoViews, AnalyticHelicalSeriesBackend):
    """The two-joint series of Fig. 16 simulated by MuJoCo (:func:`~cj_envs.models.mjcf.helical.helical_series_mjcf`:
    two ball-jointed chains, the distal cables through both); the analytic series backend's
    protocol and cable drive, so ``cj_envs/HelicalReach2-v0`` takes ``backend="mujoco"``.

    ``backend_kwargs`` as :class:`MujocoHelicalBackend`'s. In displacement mode the pulls are met
    by the same fixed point, seeded by the analytic series' LCP inverse.
    """

    system = "helical_series"

    def __init__(self, params: HelicalSeriesParams, *, control_dt: float = 0.05, force_rate: float = 200.0,
                 pull_rate: float | None = None, **options: Any) -> None:
        if not isinstance(params, HelicalSeriesParams):
            raise TypeError(f"expected HelicalSeriesParams, got {type(params).__name__}")
        series_chain_constants(params, int(options.get("n_links", 20)))  # a clear error before compiling
        self._options = dict(options)
        self._batch_class = functools.partial(MujocoHelicalSeriesBatch, **options)  # type: ignore[assignment]
        super().__init__(params, control_dt=control_dt, force_rate=force_rate, pull_rate=pull_rate)
        self._init_views()

    def check_params(self, params: HelicalSeriesParams) -> None:
        """Raise ``ValueError`` when the chains cannot simulate ``params`` (cable friction), naming it."""
        for name, joint in (("proximal", params.effective_proximal), ("distal", params.effective_distal)):
            if joint.cable_mu != 0.0:
                raise ValueError(f"cable_mu = {joint.cable_mu} ({name} joint): cable friction is not modelled in the "
                                 "MJCF chain yet (the analytic backend has it); randomize without "
                                 "'friction'/'cable_mu'")

    def set_params(self, params: HelicalSeriesParams) -> None:
        super().set_params(params)
        self._after_set_params()

    def joint_frames(self) -> np.ndarray:
        sim = self.batch.sim
        return np.stack([self._site_frame(sim.end_site), self._site_frame(sim.tip_site)])

    def bending_planes(self) -> np.ndarray:
        """Each joint's bending plane (rad) in its own frame (the distal one's turned by the offset)."""
        d = self.batch.sim.data
        sim = self.batch.sim
        end_R = d.site_xmat[sim.end_site].reshape(3, 3)
        mount_R = d.xmat[sim.mount_body].reshape(3, 3)
        a1 = end_R[:, 2]
        a2 = mount_R.T @ d.site_xmat[sim.tip_site].reshape(3, 3)[:, 2]
        return np.array([math.atan2(a[1], a[0]) if math.hypot(a[0], a[1]) > 0 else 0.0 for a in (a1, a2)])
