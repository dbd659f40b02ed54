"""MuJoCo backend of the pneumatic wrist (system ``"wrist"``, ``backend="mujoco"``).

The spring, the wires and the drive's mechanics are the MJCF of :mod:`cj_envs.models.mjcf.wrist`
(ball joints with n (E_sI_s + 4 E_wI_w)/L, four spatial tendons, the cylinders' mass, viscous
term and e^{2μθ} friction of eq. (4)), generated from the same
:class:`~cj_envs.models.pneumatic_wrist.WristParams`. The pneumatics stay the analytic model's:
per internal step (``sim_dt``, MuJoCo's timestep) the valve spools lag their commands, the
cylinder forces of eq. (1) from the chamber pressures drive the tendon actuators, MuJoCo takes
one step, and the eight chambers are updated from the rods' new positions and speeds (the wire
tendons' length changes) with the same ISO 6358 flow, laminar end, port clamp and polytropic
compression as :class:`~cj_envs.models.pneumatic_wrist.WristSimulator` (its constants are
used, so a change of the valve or chamber model there shows here). In ``mode="force"`` the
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
from cj_envs.models import pneumatic_wrist as pw
from cj_envs.models.mjcf.wrist import (
    ACTUATOR_NAMES,
    WIRE_NAMES,
    wire_stiffness_correction,
    wrist_chain_constants,
    wrist_mjcf,
)
from cj_envs.models.pneumatic_wrist import P_ATM, WristParams

__all__ = ["MujocoWristBackend"]

_MM = 1e-3  # m per mm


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
    ``jaw_length`` (mm) of :func:`~cj_envs.models.mjcf.wrist.wrist_mjcf`; ``control_dt`` and
    ``sim_dt`` (s) come from the env (MuJoCo's timestep is ``sim_dt``, at most 2 ms).
    """

    system = "wrist"
    name = "mujoco"

    def __init__(self, params: WristParams, *, control_dt: float = 0.02, sim_dt: float = 1e-3,
                 n_links: int = 6, rod_dynamics: str = "joints", gravity: bool = False,
                 spring_mass: float | None = None, jaw_length: float | None = None) -> None:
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
        mjcf: dict[str, Any] = {"n_links": n_links, "timestep": self.sim_dt, "rod_dynamics": rod_dynamics,
                                "gravity": gravity}
        if spring_mass is not None:
            mjcf["spring_mass"] = spring_mass
        if jaw_length is not None:
            mjcf["jaw_length"] = jaw_length
        wrist_chain_constants(params, n_links, self.sim_dt, rod_dynamics)  # a clear error before compiling
        self._renderer: Any = None
        self._renderer_model: Any = None
        self._renderer_size: tuple[int, int] | None = None
        self._build(params, mjcf)
        self.reset(q=np.zeros(2))

    # --- construction -------------------------------------------------------------------------
    def _build(self, params: WristParams, mjcf: dict[str, Any]) -> None:
        self.sim = _Sim(params, mjcf)
        # the analytic simulator's pneumatic constants (one wrist, the numpy reference engine)
        s = pw.WristSimulator(params, dt=self.sim_dt, engine="numpy")
        self._pn = s
        self._area8 = np.array([params.A_u] * 4 + [params.A_l] * 4)
        self._v0 = np.asarray(s._v0, dtype=float).reshape(8)
        self._comp_k = params.polytropic_n * self.sim_dt * self._area8  # dP = −n p A dX / V
        self._force_w = np.asarray(s._force_w, dtype=float).reshape(8, 4)
        self._force_offset = np.asarray(s._force_offset, dtype=float).reshape(-1)
        self._consts = {k: float(np.asarray(getattr(s, "_" + k))) for k in (
            "spool_alpha", "p_feed", "p_atm", "vb", "lam", "inv_1mvb", "lam_slope", "flow_k", "p_floor",
            "kp", "ki", "kff_dt", "integral_cap")}
        self._r = float(params.r)
        self._friction = (float(params.D), 2.0 * float(params.mu))
        self._v0_list, self._area_list = self._v0.tolist(), self._area8.tolist()
        self._comp_list = self._comp_k.tolist()
        self._rest_list = self.sim.rest_lengths.tolist()
        sim = self.sim
        if list(sim.tendons) != [0, 1, 2, 3] or list(sim.actuators) != [0, 1, 2, 3]:
            raise RuntimeError("the wrist MJCF's tendons and actuators must be the first four, in wire order")

    # --- Backend ------------------------------------------------------------------------------
    @property
    def params(self) -> WristParams:
        return self.sim.params

    def check_params(self, params: WristParams) -> None:
        """Raise ``ValueError`` for params this chain cannot simulate (the env calls it on its
        randomization's corners when it is made): with ``rod_dynamics="tendons"`` a moving mass or
        viscous coefficient smaller than the chain's own armature or damping."""
        wrist_chain_constants(params, self.sim.n_links, self.sim_dt, self.sim.mjcf["rod_dynamics"])

    def set_params(self, params: WristParams) -> None:
        """New physics (domain randomization at reset): the model is generated and compiled again
        (~1 ms); the joint configuration and the chambers' state are kept."""
        if not isinstance(params, WristParams):
            raise TypeError(f"expected WristParams, got {type(params).__name__}")
        if params == self.sim.params:
            return
        wrist_chain_constants(params, self.sim.n_links, self.sim_dt, self.sim.mjcf["rod_dynamics"])
        d = self.sim.data
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        self._build(params, self.sim.mjcf)
        self.sim.data.qpos[:], self.sim.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.sim.model, self.sim.data)
        self._read()
        if self._renderer is not None:
            self._close_renderer()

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
        """One control step of ``n_substeps`` MuJoCo steps with the command held (``"valve"``:
        spool commands in [-1, 1]; ``"force"``: force references in N, ramped from the last one
        and tracked by the inner PI loop). Non-finite command entries count as 0.

        Per internal step: the spools lag their commands, the cylinder forces of eq. (1) (minus
        eq. (5)'s nonlinear wire term) go to the actuators, MuJoCo steps once, the friction
        D e^{2μθ} follows θ, and the eight chambers are updated at the rods' new positions and
        speeds (the same formulas as ``WristSimulator._step``'s pneumatic half). Written in
        Python floats: on 4-8 numbers a float operation costs a tenth of a numpy call, and this
        loop runs 20 times per control step.
        """
        if mode not in ("valve", "force"):
            raise ValueError(f"unknown mode {mode!r}; expected 'valve' or 'force'")
        cmd = np.nan_to_num(np.asarray(command, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
        cmd = np.broadcast_to(cmd, (4,)).tolist()
        force_mode = mode == "force"
        n = self.n_substeps
        c, p, sim = self._consts, self.sim.params, self.sim
        m, d = sim.model, sim.data
        alpha, p_feed, p_atm, vb, lam = c["spool_alpha"], c["p_feed"], c["p_atm"], c["vb"], c["lam"]
        inv_1mvb, lam_slope, flow_k, p_floor = c["inv_1mvb"], c["lam_slope"], c["flow_k"], c["p_floor"]
        kp, ki, kff_dt, cap, dt = c["kp"], c["ki"], c["kff_dt"], c["integral_cap"], self.sim_dt
        A_u, A_l = float(p.A_u), float(p.A_l)
        offset = P_ATM * (A_u - A_l)
        v0, area, comp = self._v0_list, self._area_list, self._comp_list
        rest = self._rest_list
        D, two_mu = self._friction
        two_r = 2.0 * self._r
        ctrl, ten_length, ten_velocity, frictionloss = d.ctrl, d.ten_length, d.ten_velocity, m.tendon_frictionloss
        P = self.pressure.tolist()
        S = self.spool.tolist()
        integral = self.force_integral.tolist()
        X, Xd = self._X.tolist(), self._Xd.tolist()
        bx, by = self._b
        if force_mode:
            start = self.force_ref_prev.tolist()
            ramp = [(cmd[i] - start[i]) / n for i in range(4)]
            ref_prev = start
        else:
            u = [min(max(v, -1.0), 1.0) for v in cmd]
        step = mujoco.mj_step
        for k in range(1, n + 1):
            if force_mode:  # the inner PI loop with feed-forward of the ramped reference
                ref = [start[i] + k * ramp[i] for i in range(4)]
                u = []
                for i in range(4):
                    err = ref[i] - (A_u * P[i] - A_l * P[i + 4] - offset)
                    integral[i] = min(max(integral[i] + dt * err, -cap), cap)
                    u.append(min(max(kp * err + ki * integral[i] + kff_dt * (ref[i] - ref_prev[i]), -1.0), 1.0))
                ref_prev = ref
            for i in range(4):
                S[i] += alpha * (u[i] - S[i])
            corr = wire_stiffness_correction(bx, by, p)
            ctrl[:] = [A_u * P[i] - A_l * P[i + 4] - offset - corr[i] for i in range(4)]
            step(m, d)
            L, V = ten_length.tolist(), ten_velocity.tolist()
            X = [(L[i] - rest[i]) * 1e3 for i in range(4)]
            Xd = [V[i] * 1e3 for i in range(4)]
            bx, by = (X[2] - X[0]) / two_r, (X[3] - X[1]) / two_r
            frictionloss[:] = D * math.exp(two_mu * math.hypot(bx, by))
            for j in range(8):
                i, sign = (j, 1.0) if j < 4 else (j - 4, -1.0)
                x, xd, sp, pc = sign * X[i], sign * Xd[i], sign * S[i], P[j]
                inv_v = 1.0 / (v0[j] + area[j] * x)
                port = (p_feed if sp > 0.0 else 0.0) + p_atm
                hi, lo = (pc, port) if pc > port else (port, pc)
                pr = lo / hi
                z = ((vb if pr < vb else (lam if pr > lam else pr)) - vb) * inv_1mvb
                psi = math.sqrt(1.0 - z * z)
                laminar = lam_slope * (1.0 - pr)
                if laminar < psi:
                    psi = laminar
                reach = flow_k * (sp if sp > 0.0 else -sp) * hi * psi * inv_v
                dp = port - pc
                if dp > reach:
                    dp = reach
                elif dp < -reach:
                    dp = -reach
                pj = pc + dp - comp[j] * xd * pc * inv_v
                P[j] = pj if pj > p_floor else p_floor
        self.pressure = np.array(P)
        self.spool = np.array(S)
        if force_mode:
            self.force_integral = np.array(integral)
            self.force_ref_prev = np.array(ref_prev)
        self._read()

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
        return {"q": self.joint_position(), "X": self._X.copy(), "steps": steps, "settled": settled}

    # --- pictures --------------------------------------------------------------------------------
    def render(self, width: int = 640, height: int = 480, *, camera: str = "side",
               target: np.ndarray | None = None) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 through ``mujoco.Renderer`` (offscreen: set
        ``MUJOCO_GL=egl`` before importing mujoco where there is no display); ``target`` (mm, base
        frame) places the orange reference-tip marker (default: hidden below the floor)."""
        sim = self.sim
        if self._renderer is None or self._renderer_model is not sim.model or self._renderer_size != (width, height):
            self._close_renderer()
            self._renderer = mujoco.Renderer(sim.model, height=height, width=width)
            self._renderer_model, self._renderer_size = sim.model, (width, height)
        d = sim.data
        d.mocap_pos[sim.reference_mocap] = (np.asarray(target, float) * _MM if target is not None
                                            else (0.0, 0.0, -10.0 * sim.params.L * _MM))
        mujoco.mj_kinematics(sim.model, d)
        self._renderer.update_scene(d, camera=camera)
        return self._renderer.render().copy()

    def _close_renderer(self) -> None:
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
        self._renderer = None
        self._renderer_model = None
        self._renderer_size = None

    def close(self) -> None:
        self._close_renderer()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()  # MjModel and MjData pickle; the renderer (a GL context) does not
        state.update(_renderer=None, _renderer_model=None, _renderer_size=None)
        return state
