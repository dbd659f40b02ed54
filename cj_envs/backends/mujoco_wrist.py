"""MuJoCo backend of the pneumatic wrist (system ``"wrist"``, ``backend="mujoco"``).

The spring, the wires and the drive's mechanics are the MJCF of :mod:`cj_envs.models.mjcf.wrist`
(ball joints with n (E_sI_s + 4 E_wI_w)/L, four spatial tendons, the cylinders' mass, viscous
term and e^{2μθ} friction of eq. (4)), generated from the same
:class:`~cj_envs.models.pneumatic_wrist.WristParams`. The pneumatics stay the analytic model's,
at its internal step ``sim_dt`` (1 ms): the valve spools lag their commands, the cylinder forces
of eq. (1) from the chamber pressures drive the tendon actuators, and the eight chambers follow
the rods' positions and speeds (the wire tendons' length changes) with the same ISO 6358 flow,
laminar end, port clamp and polytropic compression as
:class:`~cj_envs.models.pneumatic_wrist.WristSimulator` (its constants are used, read through
:func:`simulator_constant`, so a change of the valve or chamber model there shows here). MuJoCo
steps the chain by ``mj_timestep`` (default 5 ms, five pneumatic steps): a predictor-corrector
around each MuJoCo step (:mod:`cj_envs.backends._mujoco_wrist_kernels`, compiled by numba when
it is installed) gives the actuators the mean force of those steps and then re-runs them along
the rods' actual path; with ``mj_timestep = sim_dt`` it is the one-rate scheme exactly. In ``mode="force"`` the
inner PI force loop with derivative feed-forward (Fig. 6) runs at the same rate, its reference
ramped over the control step as in the analytic model.

A dynamic env: the spring moves in real time (``control_dt`` per ``step``, ``sim_dt`` per
MuJoCo step); nothing is settled between control steps. :meth:`MujocoWristBackend.equilibrium`
runs the chain to rest under given wire forces (the cross-validation against K(q),
``scripts/bench_mujoco_wrist.py``).

What differs from the analytic model, by design: MuJoCo's wires follow the links, so an opposite
pair's lengths change by ±rθ to within the chain's chord error plus a small common shortening
(:mod:`cj_envs.models.mjcf.wrist`); the joint position is read with eq. (3), which cancels it.
The Coulomb friction is MuJoCo's frictionloss (a soft constraint: the rods creep at ~1e-4 of
the friction force's speed scale where the analytic model sticks exactly). Gravity is off by
default, as in the analytic model.

One wrist at a time (the native vector env batches the analytic backend; use
``gym.make_vec(..., vectorization_mode="sync")``).
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from cj_envs.backends import BackendError
from cj_envs.backends import _mujoco_wrist_kernels as mk
from cj_envs.backends._mujoco_viewer import MujocoFrames
from cj_envs.models import pneumatic_wrist as pw
from cj_envs.models._engines import resolve_engine
from cj_envs.models.mjcf.wrist import (
    ACTUATOR_NAMES,
    MAX_TIMESTEP,
    WIRE_NAMES,
    wire_stiffness_correction,
    wrist_chain_constants,
    wrist_mjcf,
)
from cj_envs.models.pneumatic_wrist import P_ATM, WristParams

__all__ = ["MujocoWristBackend", "DEFAULT_MJ_TIMESTEP", "SIMULATOR_CONSTANTS", "simulator_constant"]

_MM = 1e-3  # m per mm
#: s, MuJoCo's default timestep for the wrist (5 internal pneumatic steps of 1 ms per MuJoCo step)
DEFAULT_MJ_TIMESTEP = 5e-3


def _mj_timestep(value: float | None, sim_dt: float, control_dt: float, n_substeps: int,
                 rod_dynamics: str) -> float:
    """MuJoCo's timestep (s): ``value``, checked to be a whole multiple of ``sim_dt`` that divides
    ``control_dt``, at most :data:`~cj_envs.models.mjcf.wrist.MAX_TIMESTEP`; ``None``:
    :data:`DEFAULT_MJ_TIMESTEP` with ``rod_dynamics="joints"`` where that fits ``sim_dt`` and
    ``control_dt``, else ``sim_dt`` (the ``"tendons"`` chain's own armature c_j h/2 grows as h²
    and exceeds the rods' mass at 5 ms)."""
    if value is None:
        k = round(DEFAULT_MJ_TIMESTEP / sim_dt)
        fits = k >= 1 and abs(k * sim_dt - DEFAULT_MJ_TIMESTEP) < 1e-12 and n_substeps % k == 0
        return DEFAULT_MJ_TIMESTEP if rod_dynamics == "joints" and fits else sim_dt
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"mj_timestep must be a number of seconds > 0 (or None), got {value!r}")
    k = round(value / sim_dt)
    if k < 1 or abs(k * sim_dt - value) > 1e-9 * max(1.0, value / sim_dt) or n_substeps % k:
        raise ValueError(f"mj_timestep = {value} s must be a whole multiple of sim_dt = {sim_dt} s that divides "
                         f"control_dt = {control_dt} s")
    if k * sim_dt > MAX_TIMESTEP + 1e-12:
        raise ValueError(f"mj_timestep = {value} s exceeds {MAX_TIMESTEP} s (see cj_envs.models.mjcf.wrist)")
    return k * sim_dt


#: the :class:`~cj_envs.models.pneumatic_wrist.WristSimulator` constants (one wrist) the backend's
#: pneumatics use, read by :func:`simulator_constant` (besides ``v0``, ``force_w``, ``force_offset``)
SIMULATOR_CONSTANTS = ("spool_alpha", "p_feed", "p_atm", "vb", "lam", "inv_1mvb", "lam_slope", "flow_k", "p_floor",
                       "kp", "ki", "kff_dt", "integral_cap")


def simulator_constant(simulator: Any, name: str, size: int) -> np.ndarray:
    """The constant ``name`` of a one-wrist :class:`~cj_envs.models.pneumatic_wrist.WristSimulator`
    as a flat float array of ``size`` entries.

    The simulator keeps its folded pneumatic constants (valve lag, flow factor, force-loop gains,
    chamber volumes, the pressure-to-force matrix) as private attributes ``_<name>``; this
    backend uses them so that a change of the valve or chamber model there shows here. They are
    not public API of that class: this is the one place that reads them, and it raises a
    ``RuntimeError`` naming the attribute and what was expected when one is missing or has
    another size (a rename in :mod:`cj_envs.models.pneumatic_wrist` then fails here, loudly,
    instead of simulating something else). ``tests/test_mujoco_wrist.py`` reads every one.
    """
    attr = "_" + name
    try:
        value = getattr(simulator, attr)
    except AttributeError:
        raise RuntimeError(
            f"the MuJoCo wrist backend reads WristSimulator.{attr} (the pneumatic constant {name!r}), which "
            f"{type(simulator).__name__} no longer has: cj_envs.models.pneumatic_wrist changed; update "
            "cj_envs.backends.mujoco_wrist (SIMULATOR_CONSTANTS, simulator_constant) to match"
        ) from None
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise RuntimeError(f"WristSimulator.{attr} is not numeric ({type(value).__name__}); the MuJoCo wrist "
                           "backend expected an array of floats") from exc
    if arr.size != size:
        raise RuntimeError(f"WristSimulator.{attr} has {arr.size} entries; the MuJoCo wrist backend expected "
                           f"{size} (one wrist): cj_envs.models.pneumatic_wrist changed its layout")
    return arr


class _Sim:
    """The compiled model, its data and the element ids the backend reads."""

    def __init__(self, params: WristParams, mjcf: dict[str, Any]) -> None:
        self.params = params
        self.mjcf = dict(mjcf)
        self.xml = wrist_mjcf(params, **self.mjcf)
        self.model = m = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(m)
        self.n_links = int(self.mjcf.get("n_links", 6))
        self.tendons = np.array([m.tendon(w).id for w in WIRE_NAMES])
        self.actuators = np.array([m.actuator(a).id for a in ACTUATOR_NAMES])
        self.balls = np.array([m.joint(f"bend{i}").id for i in range(1, self.n_links + 1)])
        self.ball_qpos = m.jnt_qposadr[self.balls]
        self.tip_site = m.site("tip").id
        self.reference_mocap = m.body_mocapid[m.body("reference").id]
        self.link_bodies = np.array([m.body(n).id for n in ["base"] + [f"link{i}" for i in range(1, self.n_links + 1)]])
        mujoco.mj_forward(m, self.data)
        self.rest_lengths = self.data.ten_length[self.tendons].copy()


class MujocoWristBackend:
    """The wrist simulated by MuJoCo (spring, wires, drive mechanics) and the analytic pneumatics
    (see the module docstring); the :class:`~cj_envs.backends.wrist.WristBackend` protocol.

    ``backend_kwargs``: ``n_links`` (6), ``rod_dynamics`` (``"joints"``, or ``"tendons"``: where
    the cylinders' mass and viscous term act), ``gravity`` (False), ``spring_mass`` (kg) and
    ``jaw_length`` (mm) of :func:`~cj_envs.models.mjcf.wrist.wrist_mjcf`; ``mj_timestep`` (s,
    MuJoCo's step: a whole multiple of ``sim_dt`` dividing ``control_dt``, at most 10 ms; default
    5 ms with ``"joints"``, ``sim_dt`` with ``"tendons"``); ``engine`` (``"auto"``: the pneumatics
    between MuJoCo steps compiled by numba when it is installed, else ``"numpy"``, Python floats;
    the same numbers either way); ``control_dt`` and ``sim_dt`` (s, the pneumatics' internal
    step) come from the env.

    Speed against accuracy (``scripts/bench_mujoco_wrist.py``, results/MUJOCO_WRIST.md): a control
    step costs about ``control_dt / mj_timestep`` MuJoCo steps of ~7 µs per link on these cores;
    ``mj_timestep`` = 1 ms is the one-rate scheme (the analytic model's step), larger steps keep
    the pneumatics at ``sim_dt`` but integrate the chain more coarsely.
    """

    system = "wrist"
    name = "mujoco"

    def __init__(self, params: WristParams, *, control_dt: float = 0.02, sim_dt: float = 1e-3,
                 mj_timestep: float | None = None, n_links: int = 6, rod_dynamics: str = "joints",
                 gravity: bool = False, spring_mass: float | None = None, jaw_length: float | None = None,
                 engine: str = "auto") -> None:
        if not isinstance(params, WristParams):
            raise TypeError(f"expected WristParams, got {type(params).__name__}")
        n = round(control_dt / sim_dt)
        if n < 1 or abs(n * sim_dt - control_dt) > 1e-9:
            raise ValueError(
                f"control_dt = {control_dt} s must be a whole multiple of the internal step sim_dt = {sim_dt} s"
            )
        if not isinstance(gravity, bool):
            raise ValueError(f"gravity must be True or False, got {gravity!r}")
        self.control_dt = float(control_dt)
        self.sim_dt = float(sim_dt)
        self.n_substeps = int(n)
        h = _mj_timestep(mj_timestep, self.sim_dt, self.control_dt, int(n), rod_dynamics)
        #: s, MuJoCo's timestep (a whole multiple of sim_dt dividing control_dt)
        self.mj_timestep = h
        self._inner = round(h / self.sim_dt)  # pneumatic steps per MuJoCo step
        #: "numpy" (Python floats) or "numba": how the pneumatics between MuJoCo steps run
        self.engine = resolve_engine(engine)
        self._kernels = mk.advance
        if self.engine == "numba":
            try:
                self._kernels = mk.compiled()
            except ImportError as exc:
                raise ImportError("the MuJoCo wrist's engine='numba' needs numba, which is not installed: "
                                  "pip install 'cj_envs[fast]' (or use engine='numpy' / 'auto')") from exc
        mjcf: dict[str, Any] = {"n_links": n_links, "timestep": h, "rod_dynamics": rod_dynamics,
                                "gravity": gravity}
        if spring_mass is not None:
            mjcf["spring_mass"] = spring_mass
        if jaw_length is not None:
            mjcf["jaw_length"] = jaw_length
        wrist_chain_constants(params, n_links, h, rod_dynamics)  # a clear error before compiling
        self._frames = MujocoFrames()
        self._build(params, mjcf)
        self.reset(q=np.zeros(2))

    # --- construction -------------------------------------------------------------------------
    def _build(self, params: WristParams, mjcf: dict[str, Any]) -> None:
        self.sim = _Sim(params, mjcf)
        # the analytic simulator's pneumatic constants (one wrist, the numpy reference engine)
        s = pw.WristSimulator(params, dt=self.sim_dt, engine="numpy")
        self._pn = s
        self._area8 = np.array([params.A_u] * 4 + [params.A_l] * 4)
        self._v0 = simulator_constant(s, "v0", 8)
        self._comp_k = params.polytropic_n * self.sim_dt * self._area8  # dP = −n p A dX / V
        self._force_w = simulator_constant(s, "force_w", 32).reshape(8, 4)
        self._force_offset = simulator_constant(s, "force_offset", 1)
        self._consts = {k: float(simulator_constant(s, k, 1)[0]) for k in SIMULATOR_CONSTANTS}
        self._r = float(params.r)
        self._friction = (float(params.D), 2.0 * float(params.mu))
        self._v0_list, self._area_list = self._v0.tolist(), self._area8.tolist()
        self._comp_list = self._comp_k.tolist()
        self._rest_list = self.sim.rest_lengths.tolist()
        sim = self.sim
        if list(sim.tendons) != [0, 1, 2, 3] or list(sim.actuators) != [0, 1, 2, 3]:
            raise RuntimeError("the wrist MJCF's tendons and actuators must be the first four, in wire order")
        # the kernels' constant vector (mk's layout)
        c = dict(self._consts, dt=self.sim_dt, A_u=float(params.A_u), A_l=float(params.A_l),
                 offset=P_ATM * (float(params.A_u) - float(params.A_l)), two_mu=2.0 * float(params.mu))
        const = ([float(c[k]) for k in mk.CONSTANTS] + self._v0_list + self._area_list + self._comp_list
                 + self._rest_list + [0.0] * 4 + [float(params.L), float(params.r), float(params.EwIw)]
                 + list(self._friction) + [self.mj_timestep, float(self._inner), 0.0])
        assert len(const) == mk.CONST_SIZE
        self._k_const = const if self.engine == "numpy" else np.array(const)

    # --- Backend ------------------------------------------------------------------------------
    @property
    def params(self) -> WristParams:
        return self.sim.params

    def check_params(self, params: WristParams) -> None:
        """Raise ``ValueError`` for params this chain cannot simulate (the env calls it on its
        randomization's corners when it is made): with ``rod_dynamics="tendons"`` a moving mass or
        viscous coefficient smaller than the chain's own armature or damping."""
        wrist_chain_constants(params, self.sim.n_links, self.mj_timestep, self.sim.mjcf["rod_dynamics"])

    def set_params(self, params: WristParams) -> None:
        """New physics (domain randomization at reset): the model is generated and compiled again
        (~1 ms); the joint configuration and the chambers' state are kept."""
        if not isinstance(params, WristParams):
            raise TypeError(f"expected WristParams, got {type(params).__name__}")
        if params == self.sim.params:
            return
        wrist_chain_constants(params, self.sim.n_links, self.mj_timestep, self.sim.mjcf["rod_dynamics"])
        d = self.sim.data
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        self._build(params, self.sim.mjcf)
        self.sim.data.qpos[:], self.sim.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.sim.model, self.sim.data)
        self._read()
        self._set_friction()
        self._sync_to_kernel()
        self._frames.close()

    def reset(self, *, q: np.ndarray, rows: np.ndarray | None = None) -> None:
        """At rest at q = (δ, θ) (a uniform bend of the chain), valves closed, the chamber pressures
        giving the wire forces that hold MuJoCo's chain there (minimum norm, as eq. (5)'s K)."""
        if rows is not None:
            raise BackendError("the mujoco backend of 'wrist' simulates one wrist; reset(rows=...) is the "
                               "analytic batch's (use gym.make_vec(..., vectorization_mode='sync'))")
        q = np.asarray(q, dtype=float)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be 2 finite numbers (delta, theta) rad, got {q!r}")
        delta, theta = float(q[0]), float(q[1])
        if abs(theta) > self.params.theta_max + 1e-12:
            raise ValueError(f"initial bending angle {abs(theta):.4f} rad exceeds theta_max = {self.params.theta_max}")
        sim = self.sim
        m, d = sim.model, sim.data
        mujoco.mj_resetData(m, d)
        self._pose(delta, theta)
        hold = self._holding_forces()
        pu, pl = pw.equilibrium_pressures(hold, self.params)
        self.pressure = np.concatenate([pu, pl]) + P_ATM
        self.spool = np.zeros(4)
        self.force_integral = np.zeros(4)
        self.force_ref_prev = hold.copy()
        self._set_friction()
        self._sync_to_kernel()

    def _pose(self, delta: float, theta: float) -> None:
        """Every ball turned by θ/n about the axis that bends the spring towards δ."""
        sim = self.sim
        d = sim.data
        half = 0.5 * theta / sim.n_links
        quat = (math.cos(half), -math.sin(delta) * math.sin(half), math.cos(delta) * math.sin(half), 0.0)
        for a in sim.ball_qpos:
            d.qpos[a:a + 4] = quat
        d.qvel[:] = 0.0
        mujoco.mj_forward(sim.model, d)
        self._read()

    def _holding_forces(self) -> np.ndarray:
        """Wire forces (4,) N holding the chain at rest where it is: the least-squares balance of its
        spring torques through the tendons' moment arms, plus eq. (5)'s nonlinear wire term."""
        d = self.sim.data
        m = self.sim.model
        J = d.ten_J.reshape(m.ntendon, m.nv)[self.sim.tendons]  # (4, nv), m per rad
        # J^T f = −(spring torque) (the actuators' generalized force is J^T f)
        f = np.linalg.lstsq(J.T, -d.qfrc_spring, rcond=None)[0]
        return f + np.array(wire_stiffness_correction(self._b[0], self._b[1], self.params))

    def _read(self) -> None:
        """X, Ẋ (mm, mm/s) from the tendons, b from eq. (3)."""
        sim, d = self.sim, self.sim.data
        self._X = (d.ten_length[sim.tendons] - sim.rest_lengths) / _MM
        self._Xd = d.ten_velocity[sim.tendons] / _MM
        X, two_r = self._X, 2.0 * self._r
        self._b = ((X[2] - X[0]) / two_r, (X[3] - X[1]) / two_r)

    def _set_friction(self) -> None:
        D, two_mu = self._friction
        theta = math.hypot(*self._b)
        self.sim.model.tendon_frictionloss[self.sim.tendons] = D * math.exp(two_mu * theta)

    def step(self, command: np.ndarray, *, mode: str = "valve") -> None:
        """One control step (``control_dt``) with the command held (``"valve"``: spool commands in
        [-1, 1]; ``"force"``: force references in N, ramped from the last one and tracked by the
        inner PI loop). Non-finite command entries count as 0.

        ``control_dt / mj_timestep`` MuJoCo steps, each with ``mj_timestep / sim_dt`` internal
        steps of the pneumatics around it (the predictor-corrector of
        :mod:`cj_envs.backends._mujoco_wrist_kernels`): the spools lag their commands, the mean
        cylinder force of eq. (1) over the MuJoCo step (minus eq. (5)'s nonlinear wire term) goes
        to the actuators, MuJoCo steps, the eight chambers follow the rods' path and the friction
        D e^{2μθ} follows θ.
        """
        if mode not in ("valve", "force"):
            raise ValueError(f"unknown mode {mode!r}; expected 'valve' or 'force'")
        cmd = np.broadcast_to(np.asarray(command, dtype=float), (4,))
        if not np.isfinite(cmd).all():
            cmd = np.nan_to_num(cmd, nan=0.0, posinf=0.0, neginf=0.0)
        force_mode = mode == "force"
        n_total, n_in = self.n_substeps, self._inner
        m, d = self.sim.model, self.sim.data
        advance = self._kernels
        w, const = self._k_work, self._k_const
        const[mk.C_FORCE_MODE] = 1.0 if force_mode else 0.0
        if force_mode:
            for i in range(4):
                start = w[mk.W_STATE + 16 + i]  # the last reference
                w[mk.W_CMD + i] = start
                w[mk.W_RAMP + i] = (float(cmd[i]) - start) / n_total
        else:
            for i in range(4):
                w[mk.W_CMD + i] = min(max(float(cmd[i]), -1.0), 1.0)
                w[mk.W_RAMP + i] = 0.0
        ctrl, ten_length, ten_velocity = d.ctrl, d.ten_length, d.ten_velocity
        frictionloss, mj_step = m.tendon_frictionloss, mujoco.mj_step
        advance(w, const, 0, False, True, ctrl, ten_length, ten_velocity, frictionloss)
        for k in range(n_in, n_total + 1, n_in):
            mj_step(m, d)
            advance(w, const, k, True, k < n_total, ctrl, ten_length, ten_velocity, frictionloss)
        self._sync_from_kernel()

    def _sync_to_kernel(self) -> None:
        """The pneumatic state and the rods' X, Ẋ into the kernels' work vector."""
        work = np.zeros(mk.WORK_SIZE)
        work[mk.W_STATE:mk.W_STATE + 20] = np.concatenate([self.pressure, self.spool, self.force_integral,
                                                             self.force_ref_prev])
        work[mk.W_X:mk.W_X + 4], work[mk.W_XD:mk.W_XD + 4] = self._X, self._Xd
        self._k_work = work.tolist() if self.engine == "numpy" else work

    def _sync_from_kernel(self) -> None:
        st = np.array(self._k_work[0:20], dtype=float)
        self.pressure, self.spool = st[0:8], st[8:12]
        self.force_integral, self.force_ref_prev = st[12:16], st[16:20]
        self._read()
        self._k_work[mk.W_X:mk.W_X + 4] = self._X.tolist() if self.engine == "numpy" else self._X
        self._k_work[mk.W_XD:mk.W_XD + 4] = self._Xd.tolist() if self.engine == "numpy" else self._Xd

    # --- named quantities ---------------------------------------------------------------------
    def wire_positions(self, out: np.ndarray | None = None) -> np.ndarray:
        if out is None:
            return self._X.copy()
        out[...] = self._X
        return out

    def wire_velocities(self, out: np.ndarray | None = None) -> np.ndarray:
        if out is None:
            return self._Xd.copy()
        out[...] = self._Xd
        return out

    def joint_position(self) -> np.ndarray:
        return pw.joint_position(self._X, self.params)

    def bending_vector(self) -> np.ndarray:
        return np.array(self._b)

    def gauge_pressures(self, out: np.ndarray | None = None) -> np.ndarray:
        return np.subtract(self.pressure, P_ATM, out=out)

    def cylinder_forces(self) -> np.ndarray:
        return self.pressure @ self._force_w - self._force_offset

    def spool_positions(self) -> np.ndarray:
        return self.spool.copy()

    # --- MuJoCo's own queries -------------------------------------------------------------------
    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel`` (rebuilt by :meth:`set_params`)."""
        return self.sim.model

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData``."""
        return self.sim.data

    @property
    def mjcf(self) -> str:
        """The generated XML."""
        return self.sim.xml

    def tip_position(self) -> np.ndarray:
        """The tip of the spring (3,), mm, base frame."""
        return self.sim.data.site_xpos[self.sim.tip_site] / _MM

    def link_positions(self) -> np.ndarray:
        """The centre line at the base, every ball joint and the tip (n_links + 2, 3), mm."""
        sim = self.sim
        return np.vstack([sim.data.xpos[sim.link_bodies], sim.data.site_xpos[sim.tip_site]]) / _MM

    def equilibrium(self, forces: np.ndarray, *, tol: float = 1e-7, max_steps: int = 20000,
                    q0: np.ndarray | None = None) -> dict[str, Any]:
        """Run the chain to rest under wire forces ``forces`` (4,) N held on the actuators (eq. (5)'s
        nonlinear wire term added as in a step; no friction, no pneumatics), from the uniform
        bend ``q0`` (default: where it is). Returns ``q`` (δ, θ) rad by eq. (3), ``X`` mm,
        ``steps`` and ``settled`` (every joint speed below ``tol`` rad/s). The pneumatic state
        is kept; the chain is left at the rest state found (reset it afterwards)."""
        f = np.asarray(forces, dtype=float).reshape(4)
        sim = self.sim
        m, d = sim.model, sim.data
        if q0 is not None:
            self._pose(float(q0[0]), float(q0[1]))
        saved = m.tendon_frictionloss.copy()
        m.tendon_frictionloss[:] = 0.0
        steps, settled = 0, False
        try:
            while steps < max_steps:
                corr = wire_stiffness_correction(self._b[0], self._b[1], sim.params)
                d.ctrl[sim.actuators] = f - np.array(corr)
                mujoco.mj_step(m, d)
                steps += 1
                self._read()
                if steps > 2 and np.max(np.abs(d.qvel)) < tol:
                    settled = True
                    break
        finally:
            m.tendon_frictionloss[:] = saved
            self._sync_to_kernel()  # the rods' X, Ẋ where the chain now is
        return {"q": self.joint_position(), "X": self._X.copy(), "steps": steps, "settled": settled}

    # --- pictures --------------------------------------------------------------------------------
    def render(self, width: int = 640, height: int = 480, *, camera: str = "side",
               target: np.ndarray | None = None) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 through ``mujoco.Renderer`` (offscreen: set
        ``MUJOCO_GL=egl`` before importing mujoco where there is no display); ``target`` (mm, base
        frame) places the orange reference-tip marker (default: hidden below the floor)."""
        sim = self.sim
        d = sim.data
        d.mocap_pos[sim.reference_mocap] = (np.asarray(target, float) * _MM if target is not None
                                            else (0.0, 0.0, -10.0 * sim.params.L * _MM))
        mujoco.mj_kinematics(sim.model, d)
        return self._frames.draw(sim.model, d, camera, width, height)


    def close(self) -> None:
        self._frames.close()

    def __getstate__(self) -> dict[str, Any]:
        return self.__dict__.copy()  # MjModel and MjData pickle; the renderer pickles empty
