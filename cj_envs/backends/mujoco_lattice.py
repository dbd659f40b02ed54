"""MuJoCo backend of the Field's-metal lattice (system ``"lattice"``, ``backend="mujoco"``).

The mechanics are the MJCF of :mod:`cj_envs.models.mjcf.lattice` (a hinge per candidate axis,
solid axes held by joint equalities, silicone stiffness on the melted ones, the tendon as a
spatial tendon over the eyelets), generated from the same
:class:`~cj_envs.models.fm_lattice.LatticeParams`. The heater zones, their phases and the axis
selection are the analytic model's (:func:`~cj_envs.models.fm_lattice.heater_step`, the
heater-to-axis rule and the kinematic locks of :func:`~cj_envs.models.fm_lattice.effective_axes`),
so the env sees the same thermal behaviour on both backends; what MuJoCo replaces is the tendon
statics and the shape.

Each ``step`` (``dt`` s of the thermal model):

1. zone temperatures and phases under the heater powers;
2. successive melting: a segment whose compliant axis changes first **re-locks** its hinge at
   MuJoCo's current angle (the lock equality's ``eq_data`` set to ``qpos``, switched on), which
   becomes its committed bend in the reference g_S(0) (below :data:`FLAT_TOL` it commits flat);
3. the new compliant axes unlock their hinges (equality off) with the silicone's spring about
   the flat sheet, or (1 − ``silicone_memory``) of the committed bend when re-melted; the others
   stay locked (a locked hinge also gets 1e4 × the armature: it does not move, and its soft
   lock then deflects 1e4 × less under the tendon's moment);
4. the tendon: ``mode="displacement"`` (the paper's case) sets the tendon's length limit to
   L_flat − d (the tendon can only pull; the limit's constraint force is the tension). A soft
   limit rests a little beyond its bound (µm: (1 − d)·d·τ² times its load's acceleration),
   which near the tendon's reach, where a crease's span barely shortens any more, is worth a
   newton of tension: the bound is moved by the miss and the lattice settled again until the
   length is within ``length_tol`` (default 1e-4 mm; at most 4 more settles, each a few steps). A pull
   that needs more than ``tendon_force_max`` stalls: as soon as the limit's force passes it the
   settle stops, the limit is dropped and the motor pulls with the stall force
   (``tendon_saturated()``; if that pulls past the command, the transient overshot and the limit
   is put back). Stopping at once matters: a limit the lattice cannot meet (a pull beyond the
   tendon's reach, every crease at its shortest span) would otherwise grow its force without
   bound and turn a crease on past the reach, round through 180°; ``mode="tension"`` pulls
   with the motor;
5. MuJoCo is stepped **to rest**: until every hinge's speed times the slow time constant of the
   rescaled dynamics (1/(ω(ζ − √(ζ² − 1))), or 1/ω = 5 ms at the default ζ = 1) is below ``settle_tol``
   (rad, default 1e-7), or ``max_settle_steps`` (default 2000). :meth:`settle_info` reports the
   steps and whether it settled; an unsettled step reports ``converged() == False`` (the env's
   ``solver_failed``) and keeps MuJoCo's state.

Both tendon routings: ``"eyelets"`` as a spatial tendon over the eyelet sites, ``"channel"`` as
a fixed tendon over the nine hinges (a constant moment arm h ω_x per crease, the analytic
model's ℓ = a − h ω_x θ exactly; :mod:`cj_envs.models.mjcf.lattice`). What is not modelled:
gravity (the analytic model has none either: its statics are the silicone, the locks and the
tendon only, so a gravity load would have no analytic counterpart to cross-validate against).
One lattice at a time (the native vector env batches the analytic backend; use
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
from cj_envs.models import fm_lattice as fl
from cj_envs.models.fm_lattice import LatticeParams, LatticeReference
from cj_envs.models.mjcf.lattice import (
    AXIS_JOINTS,
    COUPLINGS,
    LOCK_NAMES,
    LOCKED_ARMATURE_FACTOR,
    lattice_mjcf,
    tendon_length_offset,
)

__all__ = ["MujocoLatticeBackend", "FLAT_TOL"]

_MM = 1e-3  # m per mm
#: rad: a crease that solidifies bent less than this commits as flat (the segment stays free
#: for any axis). The analytic model uses 1e-9; MuJoCo's rest angles carry the settle's residual
#: (a crease the slack tendon leaves at its flat rest settles to ~1e-7-1e-6 rad, not 0), which
#: would otherwise commit a phantom bend and lock the segment's other axes (4e-4 mm at the tip)
FLAT_TOL = 1e-5
#: fields whose change needs a new MJCF (the others are set as model fields or are thermal)
_GEOMETRY_FIELDS = frozenset({"grid_pitch", "tendon_height", "tendon_routing", "tendon_force_max"})


class _Sim:
    """The compiled model, its data and the ids the backend uses."""

    def __init__(self, params: LatticeParams, mjcf: dict[str, Any]) -> None:
        self.params = params
        self.mjcf = dict(mjcf)
        self.xml = lattice_mjcf(params, **self.mjcf)
        self.model = m = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(m)
        self.omega = float(self.mjcf.get("omega", 200.0))
        zeta = float(self.mjcf.get("damping_ratio", 1.0))
        # the slow root of a s² + c s + k with c = 2ζk/ω, a = k/ω²: s = −ω(ζ − √(ζ² − 1))
        self.slow_time = 1.0 / (self.omega * (zeta - math.sqrt(max(zeta * zeta - 1.0, 0.0)))) if zeta > 1 else (
            1.0 / (self.omega * zeta))
        self.joints = np.array([[m.joint(j).id for j in row] for row in AXIS_JOINTS])  # (3 segments, 3 axes)
        self.qadr = m.jnt_qposadr[self.joints]
        self.dadr = m.jnt_dofadr[self.joints]
        self.locks = np.array([[m.equality(e).id for e in row] for row in LOCK_NAMES])
        self.flaps = {(int(f[3]), int(f[-7])): m.jnt_qposadr[m.joint(f).id] for f, _ in COUPLINGS}
        self.tendon = m.tendon("tendon").id
        self.actuator = m.actuator("pull").id
        self.vertex_sites = np.array([m.site(f"v{v}").id for v in range(fl.N_VERTICES)])
        self.eyelet_sites = np.array([m.site(f"eyelet{r}").id for r in range(fl.N_EYELETS - 1)] + [m.site("anchor").id])
        self.tip_site = m.site("tip").id
        self.frame_sites = np.array([m.site(f"frame{i}").id for i in range(fl.N_SEGMENTS)] + [self.tip_site])
        self.target_mocap = np.array([m.body_mocapid[m.body(f"target_v{v}").id] for v in range(fl.N_VERTICES)])
        self.free_armature = float(m.dof_armature[self.dadr[0, 0]])
        self.L_flat = fl.tendon_length_flat(params) * _MM
        #: m, added to ``ten_length`` for the path length (L_flat for the channel's fixed tendon)
        self.length_offset = tendon_length_offset(params)

    def set_stiffness(self, params: LatticeParams) -> None:
        """The silicone's stiffness (and the armature and damping that scale with it) as fields."""
        m = self.model
        k = params.joint_stiffness * _MM
        zeta = float(self.mjcf.get("damping_ratio", 1.0))
        m.jnt_stiffness[self.joints.reshape(-1)] = k
        all_dofs = np.concatenate([self.dadr.reshape(-1), [m.jnt_dofadr[m.joint(f).id] for f, _ in COUPLINGS]])
        m.dof_armature[all_dofs] = k / self.omega**2
        m.dof_damping[all_dofs] = 2.0 * zeta * k / self.omega
        self.free_armature = k / self.omega**2
        self.params = params


class MujocoLatticeBackend:
    """One lattice simulated by MuJoCo to rest every step (see the module docstring); the
    :class:`~cj_envs.backends.lattice.LatticeBackend` protocol.

    ``backend_kwargs``: ``mode`` (``"displacement"`` or ``"tension"``), ``settle_tol`` (1e-7
    rad), ``max_settle_steps`` (2000), ``length_tol`` (1e-4 mm, the tendon length the
    displacement mode meets) and the generator's ``timestep``, ``omega``,
    ``damping_ratio`` (:func:`~cj_envs.models.mjcf.lattice.lattice_mjcf`); ``dt`` (s) comes from
    the env.
    """

    system = "lattice"
    name = "mujoco"

    def __init__(self, params: LatticeParams, *, dt: float = 1.0, mode: str = "displacement",
                 settle_tol: float = 1e-7, max_settle_steps: int = 2000, length_tol: float = 1e-4,
                 **mjcf: Any) -> None:
        if not isinstance(params, LatticeParams):
            raise TypeError(f"expected LatticeParams, got {type(params).__name__}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt!r} must be > 0 (s)")
        if mode not in ("displacement", "tension"):
            raise ValueError(f"mode must be 'displacement' or 'tension', got {mode!r}")
        if not (isinstance(settle_tol, (int, float)) and math.isfinite(settle_tol) and settle_tol > 0):
            raise ValueError(f"settle_tol must be a number > 0 (rad), got {settle_tol!r}")
        if not (isinstance(length_tol, (int, float)) and math.isfinite(length_tol) and length_tol > 0):
            raise ValueError(f"length_tol must be a number > 0 (mm), got {length_tol!r}")
        if isinstance(max_settle_steps, bool) or not isinstance(max_settle_steps, (int, np.integer)) \
                or max_settle_steps < 1:
            raise ValueError(f"max_settle_steps must be an integer >= 1, got {max_settle_steps!r}")
        unknown = set(mjcf) - {"timestep", "omega", "damping_ratio"}
        if unknown:
            raise ValueError(f"unknown backend_kwargs {sorted(unknown)} for the lattice's mujoco backend; known: "
                             "['damping_ratio', 'length_tol', 'max_settle_steps', 'mode', 'omega', 'settle_tol', "
                             "'timestep']")
        self.check_params(params)
        self.dt = float(dt)
        self.mode = mode
        self.settle_tol = float(settle_tol)
        self.length_tol = float(length_tol)
        self.max_settle_steps = int(max_settle_steps)
        self.sim = _Sim(params, mjcf)
        self.total_settle_steps = 0
        self._frames = MujocoFrames()
        self.reset()

    # --- Backend --------------------------------------------------------------------------------
    @property
    def params(self) -> LatticeParams:
        return self.sim.params

    def check_params(self, params: LatticeParams) -> None:
        """Raise ``ValueError`` for what the MJCF lattice cannot simulate (an unknown tendon routing:
        both of :data:`~cj_envs.models.fm_lattice.TENDON_ROUTINGS` are built)."""
        if params.tendon_routing not in fl.TENDON_ROUTINGS:
            raise ValueError(f"tendon_routing must be one of {fl.TENDON_ROUTINGS}, got {params.tendon_routing!r}")

    def set_params(self, params: LatticeParams) -> None:
        """New params: the silicone's stiffness as model fields, a geometry change by a new model
        (the hinge angles and locks are carried over); thermal fields need nothing of MuJoCo."""
        if not isinstance(params, LatticeParams):
            raise TypeError(f"expected LatticeParams, got {type(params).__name__}")
        self.check_params(params)
        old = self.sim.params
        changed = {f.name for f in dataclasses.fields(params) if getattr(params, f.name) != getattr(old, f.name)}
        if changed & _GEOMETRY_FIELDS:
            d = self.sim.data
            qpos, eq_active, eq_data = d.qpos.copy(), d.eq_active.copy(), self.sim.model.eq_data.copy()
            self.sim = _Sim(params, self.sim.mjcf)
            self.sim.data.qpos[:], self.sim.data.eq_active[:] = qpos, eq_active
            self.sim.model.eq_data[:] = eq_data
            self._frames.close()
        self.sim.set_stiffness(params)
        self._configure()
        mujoco.mj_forward(self.sim.model, self.sim.data)

    def reset(self, *, reference: LatticeReference | None = None) -> None:
        """All zones solid at ambient, the tendon unloaded, the hinges locked at ``reference``'s
        committed bends (default: the flat sheet)."""
        ref = reference or LatticeReference()
        if not isinstance(ref, LatticeReference):
            raise TypeError(f"reference must be a LatticeReference or None, got {type(ref).__name__}")
        p = self.params
        self.temperature = np.full(fl.N_HEATERS, float(p.T_ambient))
        self._melted = np.zeros(fl.N_HEATERS, dtype=bool)
        self._axes = np.zeros(fl.N_SEGMENTS, dtype=np.int64)
        self.ref_axes = np.array(ref.axes, dtype=np.int64)
        self.ref_bends = np.array(ref.bends, dtype=float)
        self._tension = 0.0
        self._saturated = False
        self.settle_steps, self.settled = 0, True
        self._command: tuple[str, float] | None = None
        sim = self.sim
        m, d = sim.model, sim.data
        mujoco.mj_resetData(m, d)
        for i in range(fl.N_SEGMENTS):
            if self.ref_axes[i]:
                self._set_angle(i, int(self.ref_axes[i]), float(self.ref_bends[i]))
        self._configure()
        m.tendon_limited[sim.tendon] = 0  # unloaded
        d.ctrl[sim.actuator] = 0.0
        mujoco.mj_forward(m, d)

    def _set_angle(self, i: int, k: int, angle: float) -> None:
        d = self.sim.data
        d.qpos[self.sim.qadr[i, k - 1]] = angle
        if k in (1, 2):
            d.qpos[self.sim.flaps[(i, k)]] = angle

    def _angle(self, i: int, k: int) -> float:
        return float(self.sim.data.qpos[self.sim.qadr[i, k - 1]])

    def _configure(self) -> None:
        """Locks, armatures and spring references of the nine hinges for the current axes and reference."""
        sim = self.sim
        m, d = sim.model, sim.data
        memory = float(self.params.silicone_memory)
        for i in range(fl.N_SEGMENTS):
            for k in (1, 2, 3):
                committed = self.ref_axes[i] == k
                held = float(self.ref_bends[i]) if committed else 0.0
                lock, dof, qadr = sim.locks[i, k - 1], sim.dadr[i, k - 1], sim.qadr[i, k - 1]
                if self._axes[i] == k:
                    d.eq_active[lock] = 0
                    m.dof_armature[dof] = sim.free_armature
                    m.qpos_spring[qadr] = (1.0 - memory) * held
                else:
                    d.eq_active[lock] = 1
                    m.eq_data[lock, 0] = held
                    m.dof_armature[dof] = sim.free_armature * LOCKED_ARMATURE_FACTOR
                    m.qpos_spring[qadr] = held

    def step(self, command: np.ndarray) -> None:
        """Advance ``dt``: command (7,) = six heater power fractions in [0, 1] and the tendon command
        (mm pulled from the flat length, or N in tension mode); then MuJoCo to rest."""
        c = np.asarray(command, dtype=float).reshape(-1)
        if c.shape != (fl.N_HEATERS + 1,):
            raise ValueError(f"command must have 7 entries (6 heater powers, the tendon), got shape {c.shape}")
        u, tendon = c[:fl.N_HEATERS], float(c[fl.N_HEATERS])
        if not np.all((u >= 0.0) & (u <= 1.0)):
            raise ValueError(f"heater powers must lie in [0, 1] (fraction of full power); got {u.tolist()}")
        if not math.isfinite(tendon) or (self.mode == "tension" and tendon < 0.0):
            raise ValueError(f"tendon command {tendon!r} must be finite (and >= 0 N in tension mode)")
        p = self.params
        T, melted = fl._heater_core(self.temperature[None], self._melted[None], u[None], self.dt, p)
        self.temperature, self._melted = T[0], melted[0]
        raw = fl._heater_axes_core(self._melted)
        changed = False
        for i in range(fl.N_SEGMENTS):
            if self._axes[i] > 0 and raw[i] != self._axes[i]:  # solidifies (or changes axis): commit its bend
                k = int(self._axes[i])
                total = self._angle(i, k)
                if abs(total) >= FLAT_TOL:
                    self.ref_axes[i], self.ref_bends[i] = k, total
                else:
                    self.ref_axes[i], self.ref_bends[i] = fl.AXIS_SOLID, 0.0
                changed = True
        axes = np.where((self.ref_axes > 0) & (raw != self.ref_axes), fl.AXIS_SOLID, raw)
        if changed or np.any(axes != self._axes):
            self._axes = axes.astype(np.int64)
            self._configure()
        elif self._command == (self.mode, tendon) and self.settled:
            self.settle_steps = 0  # same axes, same command, at rest: the equilibrium stands
            return
        self._statics(tendon)
        self._command = (self.mode, tendon)

    def _statics(self, tendon: float) -> None:
        """The tendon command applied and MuJoCo run to rest (the stall handled)."""
        sim = self.sim
        m, d = sim.model, sim.data
        fmax = float(self.params.tendon_force_max)
        self._saturated = False
        if self.mode == "tension":
            m.tendon_limited[sim.tendon] = 0
            d.ctrl[sim.actuator] = min(tendon, fmax)
            self._settle()
            self._tension = float(d.ctrl[sim.actuator])
            return
        L_cmd = sim.L_flat - tendon * _MM
        m.tendon_limited[sim.tendon] = 1
        m.tendon_range[sim.tendon] = (-sim.length_offset, L_cmd - sim.length_offset)
        d.ctrl[sim.actuator] = 0.0
        over = self._settle(fmax)
        steps = self.settle_steps
        if not over:
            over, more = self._meet_limit(L_cmd, fmax)
            steps += more
        if over:  # the limit needs more than the stall force: the motor pulls with it instead
            m.tendon_limited[sim.tendon] = 0
            d.ctrl[sim.actuator] = fmax
            self._settle()
            steps += self.settle_steps
            if d.ten_length[sim.tendon] + sim.length_offset < L_cmd:  # it pulled past the command (overshot)
                m.tendon_range[sim.tendon] = (-sim.length_offset, L_cmd - sim.length_offset)
                m.tendon_limited[sim.tendon] = 1
                d.ctrl[sim.actuator] = 0.0
                self._settle()
                steps += self.settle_steps + self._meet_limit(L_cmd, None)[1]
            else:
                self._saturated = True
        self.settle_steps = steps
        self._tension = fmax if self._saturated else self._limit_force()

    def _meet_limit(self, L_cmd: float, force_cap: float | None) -> tuple[bool, int]:
        """Move the soft limit's bound by what the rest length missed until the tendon is within
        ``length_tol`` of ``L_cmd`` (m), at most 4 settles; returns (the force passed the cap, steps)."""
        sim = self.sim
        m, d = sim.model, sim.data
        limit_at, steps = L_cmd, 0
        for _ in range(4):
            miss = float(d.ten_length[sim.tendon]) + sim.length_offset - L_cmd
            if self._limit_force() <= 0.0 or abs(miss) < self.length_tol * _MM:
                break
            limit_at -= miss
            m.tendon_range[sim.tendon] = (-sim.length_offset, limit_at - sim.length_offset)
            over = self._settle(force_cap)
            steps += self.settle_steps
            if over:
                return True, steps
        return False, steps

    def _limit_force(self) -> float:
        d = self.sim.data
        rows = (d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_TENDON) & (d.efc_id == self.sim.tendon)
        return float(np.sum(d.efc_force[rows])) if np.any(rows) else 0.0

    def _settle(self, force_cap: float | None = None) -> bool:
        """Step MuJoCo to rest (see the module docstring). With ``force_cap`` (N), stop as soon as
        the tendon limit's force exceeds it and return True (the stall is handled by the caller
        before the limit can drive a crease on past the tendon's reach)."""
        sim = self.sim
        m, d = sim.model, sim.data
        limit = self.settle_tol / sim.slow_time  # rad/s
        steps, settled, over = 0, False, False
        while steps < self.max_settle_steps:
            mujoco.mj_step(m, d)
            steps += 1
            if force_cap is not None and d.nefc and self._limit_force() > force_cap:
                over = True
                break
            if steps > 1 and np.max(np.abs(d.qvel)) < limit:
                settled = True
                break
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        self.settle_steps, self.settled = steps, settled
        self.total_settle_steps += steps
        return over

    # --- named quantities -------------------------------------------------------------------------
    def vertex_positions(self) -> np.ndarray:
        return self.sim.data.site_xpos[self.sim.vertex_sites] / _MM

    def tip_frame(self) -> np.ndarray:
        return self._frame(self.sim.tip_site)

    def _frame(self, site: int) -> np.ndarray:
        d = self.sim.data
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[site] / _MM
        return T

    def segment_frames(self) -> np.ndarray:
        """(4, 4, 4) g_SU, g_SV, g_SW (segment centres) and g_ST (tip), mm."""
        return np.stack([self._frame(s) for s in self.sim.frame_sites])

    def eyelet_positions(self) -> np.ndarray:
        return self.sim.data.site_xpos[self.sim.eyelet_sites] / _MM

    def temperatures(self) -> np.ndarray:
        return self.temperature.copy()

    def melted(self) -> np.ndarray:
        return self._melted.copy()

    def compliant_axes(self) -> np.ndarray:
        return self._axes.copy()

    def bend_axes(self) -> np.ndarray:
        return np.where(self._axes > 0, self._axes, self.ref_axes).astype(np.int64)

    def segment_bends(self) -> np.ndarray:
        A = self.bend_axes()
        return np.array([self._angle(i, int(A[i])) if A[i] else 0.0 for i in range(fl.N_SEGMENTS)])

    def joint_angles(self) -> np.ndarray:
        """(3, 3) MuJoCo's nine hinge angles (segment, axis 1-3), rad from the flat sheet."""
        return self.sim.data.qpos[self.sim.qadr].copy()

    def reference(self) -> LatticeReference:
        return LatticeReference(tuple(int(a) for a in self.ref_axes), tuple(float(b) for b in self.ref_bends))

    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel`` (rebuilt by ``set_params`` when the geometry changes)."""
        return self.sim.model

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData``."""
        return self.sim.data

    def tendon_tension(self) -> float:
        return float(self._tension)

    def tendon_length(self) -> float:
        """mm."""
        return (float(self.sim.data.ten_length[self.sim.tendon]) + self.sim.length_offset) / _MM

    def tendon_displacement(self) -> float:
        return (self.sim.L_flat - (float(self.sim.data.ten_length[self.sim.tendon]) + self.sim.length_offset)) / _MM

    def tendon_saturated(self) -> bool:
        return bool(self._saturated)

    def converged(self) -> bool:
        return bool(self.settled)

    def settle_info(self) -> dict[str, Any]:
        """The last step's settle: ``settle_steps`` (MuJoCo steps) and ``settled`` (bool)."""
        return {"settle_steps": int(self.settle_steps), "settled": bool(self.settled)}

    def lock_state(self) -> dict[str, np.ndarray]:
        """The locks as MuJoCo holds them: ``active`` (3, 3) bool and ``angle`` (3, 3) rad."""
        sim = self.sim
        return {"active": sim.data.eq_active[sim.locks].astype(bool), "angle": sim.model.eq_data[sim.locks, 0].copy()}

    def equilibrium(self, axes, tendon: float, *, reference: LatticeReference | None = None) -> None:
        """The statics of a given axis selection (3,) melted at once from ``reference`` under the
        tendon command (the backend's mode), without the thermal model: what the analytic
        :func:`~cj_envs.models.fm_lattice.solve_displacement` / ``solve_tension`` answer (the
        cross-validation). The backend is left in that state (reset it to go on)."""
        ax = np.asarray(axes, dtype=np.int64).reshape(-1)
        if ax.shape != (fl.N_SEGMENTS,) or np.any((ax < 0) | (ax > 3)):
            raise ValueError(f"axes must be 3 integers in 0..3, got {axes!r}")
        self.reset(reference=reference)
        self._axes = np.where((self.ref_axes > 0) & (ax != self.ref_axes), fl.AXIS_SOLID, ax)
        self._configure()
        self._statics(float(tendon))

    # --- pictures -----------------------------------------------------------------------------------
    def render(self, width: int = 640, height: int = 480, *, camera: str = "oblique",
               target: np.ndarray | None = None) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 through ``mujoco.Renderer`` (``MUJOCO_GL=egl``
        offscreen); ``target`` (21, 3) mm places the orange markers of a target shape's vertices
        (default: hidden below the floor)."""
        sim = self.sim
        d = sim.data
        if target is None:
            d.mocap_pos[sim.target_mocap] = fl.grid_vertices(self.params) * _MM + np.array([0.0, 0.0, -1.0])
        else:
            t = np.asarray(target, dtype=float)
            if t.shape != (fl.N_VERTICES, 3):
                raise ValueError(f"target must be the (21, 3) vertices of a shape (mm), got shape {t.shape}")
            d.mocap_pos[sim.target_mocap] = t * _MM
        mujoco.mj_kinematics(sim.model, d)
        return self._frames.draw(sim.model, d, camera, width, height)


    def close(self) -> None:
        self._frames.close()

    def batched(self, num_envs: int) -> Any:
        raise BackendError("backend 'mujoco' of 'lattice' has no batched form (one MuJoCo model per env): use "
                           "gym.make_vec(..., vectorization_mode='sync') or 'async'")

    def __getstate__(self) -> dict[str, Any]:
        return self.__dict__.copy()  # MjModel and MjData pickle; the renderer pickles empty
