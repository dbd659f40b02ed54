"""MuJoCo backend of the notched NiTi tube (system ``"notched_tube"``, ``backend="mujoco"``).

The physics is the hinge chain of :mod:`cj_envs.models.mjcf.notched_tube` (each flexible beam
``links_per_beam`` hinges of m·EI/L in its plane, rings as bodies with their masses, gravity on,
a tendon motor across every gap of every wire), generated from the same
:class:`~cj_envs.models.notched_tube.NotchedTubeParams`. It answers
:class:`~cj_envs.backends.notched_tube.NotchedTubeBackend` in the same units (mm, N, rad), so the
envs do not change.

Ring friction (eq. 8) is an explicit model run inside MuJoCo's step: before the forces of every
MuJoCo step (between ``mj_step1`` and ``mj_step2``) each wire's gap tensions are set from its pull
at the base, scanning toward the anchor through one Coulomb cone per ring,
proximal/r ≤ T_i ≤ proximal·r with r the product of eq. (8)'s corner ratios at the ring's two hole
edges (the turn angles from the current site positions and ring axes), each T_i kept at its value
in the last rest state where the cone allows it — the analytic model's stiff-wire rule. Pulling
from rest this is eq. (8)'s deforming branch; releasing, the rings first hold the tensions (the
tip stays), then the wire slides back on the returning branch: the hysteresis loop. MuJoCo's own
tendon ``frictionloss`` cannot do this (one force over the whole tendon, no memory at rest).

Wires without tendons (``tendons=False``, the default on the numba engine): the 46 gap tendons
cost half of a MuJoCo step (46 vs 20 µs per ``mj_step`` at 2 links per beam, measured), so the
model is compiled without them (``wire_tendons=False``) and the rule's gap tensions are applied
as the hinge torques they exert (:meth:`MujocoNotchedTubeBackend.gap_forces`, in the same numba
call as the rule): MuJoCo's tendon motors' generalized forces to 1e-16 N·m and the same rest
states to 3e-11 mm (tested). Pictures are drawn through a copy of the model with the tendons.

Quasi-static: every ``step`` runs MuJoCo to rest. The settle loop stops when every hinge's
unbalanced torque (the smooth force without the damping term) is below what its own spring
exerts at ``settle_tol`` rad (default 1e-7; a rest state settled again moves the tip by < 1e-3
mm, measured), or after ``max_settle_steps`` (default 2000).
:meth:`MujocoNotchedTubeBackend.settle_info` reports the last step's MuJoCo steps and whether it
settled; a step that does not settle keeps the previous rest state (and its
friction memory) and :meth:`converged` is False (the env's ``info["solver_failed"]``);
:meth:`solver_residual` is the settle's last residual (rad). Resets start from the straight,
unloaded tube and apply ``pull_history`` in order; :meth:`tip_from_rest` settles a copy of the
state from rest and restores it.

Settle speed: every hinge is an oscillator of the same ω_a (the armature rules its inertia) with
implicit damping and an explicit spring, so one MuJoCo step maps (e, w), the offset from rest and
the step's displacement, by w' = (w − h² e)/s, e' = e + w' (h = ω_a·dt, s = 1 + 2ζh): the
eigenvalues multiply to 1/s and at h = √s − 1 are a double one of modulus 1/(1 + h), the
fastest for that h; stable while h < 2ζ + 2√(ζ² + 1). The generator's ω_a·dt = 3, ζ = 2 took 14.1
MuJoCo steps per equilibrium (40 random pulls from rest, 2 links per beam, measured); the
quasi-static default (:data:`SETTLE_OMEGA_DT` = 15, :data:`SETTLE_DAMPING_RATIO` = 8.5, 2.3×
inside the bound) takes 8.8, the rest states within 6e-6 mm of each other (the friction rule and
the coupling through the wires keep it from the linear 1/16 per step).

``dynamic=True`` (``backend_kwargs``): a step advances ``control_dt`` (default 0.05 s) of
simulated time instead of settling, so the tip lags and approaches the commanded shape over a
few steps. The dynamics are the rescaled ones of the MJCF (every hinge an oscillator of
ω_a = √(k/a), ≈ 85 rad/s, overdamped with ζ = 2; :mod:`cj_envs.models.mjcf.notched_tube`): the
time scale is the generator's choice, not the NiTi tube's, whose real first mode (~100 Hz) and
ring modes (~4 kHz) would need a ~20 µs timestep, not real time with the friction rule in
Python. The friction memory is the last rest state's and is renewed when the chain has come to
rest (the settle's criterion at the end of a step), so a motion ends where one quasi-static
step from the last rest state ends. (Renewing it mid-motion makes the end state depend on the
transient: +0.9 mm at the full +x pull from rest, measured; a velocity-directed Coulomb rule at
this ~37 ms model timestep chattered between the two edges of the cones, a limit cycle of
±1.5 mm, measured — both rejected.) ``converged`` is always True, ``settled`` says whether the
step ended at rest and ``solver_residual`` is the unbalanced torque then (rad of spring).

One env at a time: the native vector env of the tube batches the analytic backend only (use
``gym.make_vec(..., vectorization_mode="sync")``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from cj_envs.backends import BackendError
from cj_envs.backends._mujoco_viewer import MujocoFrames
from cj_envs.models._engines import load_kernels, resolve_engine
from cj_envs.models.mjcf.notched_tube import notched_tube_mjcf, tube_constants, wire_names
from cj_envs.models.notched_tube import NotchedTubeParams

__all__ = ["MujocoNotchedTubeBackend", "NO_REBUILD_FIELDS", "SETTLE_OMEGA_DT", "SETTLE_DAMPING_RATIO"]

_MM = 1e-3  # m per mm
#: the quasi-static settle's default ω_a·dt and damping ratio (when none of ``omega_dt``,
#: ``timestep``, ``damping_ratio`` is given; ``dynamic=True`` keeps the generator's 3 and 2, its
#: time scale): module docstring, "Settle speed"
SETTLE_OMEGA_DT = 15.0
SETTLE_DAMPING_RATIO = 8.5
#: params fields that change without a rebuild: the modulus (model fields) and μ (the friction rule's)
NO_REBUILD_FIELDS = frozenset({"E", "mu"})


def _edge(mu_tau: np.ndarray) -> np.ndarray:
    """Eq. (8)'s corner ratio (1 + μτ)/(1 − μτ), τ = tan(α/2); 1e300 where the edge self-locks."""
    den = 1.0 - mu_tau
    return np.where(den > 0.0, (1.0 + mu_tau) / np.where(den > 0.0, den, 1.0), 1e300)


class _TubeSim:
    """The compiled model and its data, with the named indices the backend reads."""

    def __init__(self, params: NotchedTubeParams, mjcf: dict[str, Any]) -> None:
        self.params = params
        self.mjcf = dict(mjcf)
        self.xml = notched_tube_mjcf(params, **self.mjcf)
        self.model = m = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(m)
        self.links = int(self.mjcf.get("links_per_beam", 2))
        self.omega = float(self.mjcf.get("omega", 1000.0))
        self.damping_ratio = float(self.mjcf.get("damping_ratio", 2.0))
        #: whether the model has the gap tendons and motors (else the backend applies the wires' forces)
        self.tendons = bool(self.mjcf.get("wire_tendons", True))
        n, W = int(params.n_beams), params.n_wires
        self.n, self.W = n, W
        names = wire_names(params)
        anchors = np.asarray(params.wire_anchor_rings, dtype=int)
        #: (W, n) the wire crosses gap g (beam g + 1)
        self.crosses = np.arange(1, n + 1)[None, :] >= anchors[:, None]
        self.crosses_list = self.crosses.tolist()
        self.hinges = np.array([[m.joint(f"beam{i}_hinge{j}").id for j in range(1, self.links + 1)]
                                for i in range(1, n + 1)])  # (n, m), row g = beam g + 1
        self.hinge_qpos = m.jnt_qposadr[self.hinges]
        self.hinge_dof = m.jnt_dofadr[self.hinges]
        self.hinge_dof_flat = self.hinge_dof.ravel()
        # per (wire, gap): the sites at the gap's proximal and distal holes, its motor, and the
        # body whose axis the wire leaves at the proximal end (ring g + 2, the world for the base tube)
        # (no gap: a pair of distinct sites, so the padded directions stay finite; masked out)
        self.site_a = np.full((W, n), m.site("base_distal").id, dtype=int)
        self.site_b = np.full((W, n), m.site("tip").id, dtype=int)
        self.motor = np.full((W, n), -1, dtype=int)
        for w, name in enumerate(names):
            for g in range(n):
                if not self.crosses[w, g]:
                    continue
                i = g + 1
                self.site_a[w, g] = m.site(f"{name}_base" if i == n else f"{name}_ring{i + 1}_distal").id
                self.site_b[w, g] = m.site(f"{name}_ring{i}_proximal").id
                if self.tendons:
                    self.motor[w, g] = m.actuator(f"tension_{name}_gap{i}").id
        self.axis_body = np.array([m.body(f"ring{g + 2}").id if g + 1 < n else 0 for g in range(n)])
        self.motor_flat = self.motor[self.crosses]
        self.tip_site = m.site("tip").id
        self.tip_body = m.body("tip_mass").id
        self.target_mocap = m.body_mocapid[m.body("target").id]
        self.base_distal = m.site("base_distal").id
        self.ring_proximal = np.array([m.site(f"ring{i}_proximal").id for i in range(n, 0, -1)])
        self.ring_distal = np.array([m.site(f"ring{i}_distal").id for i in range(n, 0, -1)])
        self.stiffness = m.jnt_stiffness[self.hinges[0, 0]]
        self._bind()
        mujoco.mj_forward(m, self.data)
        self.rest_gap_lengths = self.gap_lengths()

    def _bind(self) -> None:
        """The numba step's arguments: MjData's array views (each attribute access builds a new
        view, ~0.3 µs) and the static index tables, gathered once (again after unpickling: a
        pickled view would no longer be the data's)."""
        m, d = self.model, self.data
        self.rule_args = (d.site_xpos, d.xmat, d.xanchor, d.xaxis, self.site_a, self.site_b, self.axis_body,
                          self.crosses, self.hinges, self.hinge_dof)
        self.residual_args = (d.qfrc_smooth, m.dof_damping, d.qvel, self.hinge_dof_flat)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["rule_args"], state["residual_args"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def gap_lengths(self) -> np.ndarray:
        """Each wire's straight length across each gap (W, n) m (the gap tendon's length), from the sites."""
        pos = self.data.site_xpos
        return np.sqrt(np.sum((pos[self.site_b] - pos[self.site_a]) ** 2, axis=-1))

    def set_modulus(self, params: NotchedTubeParams) -> None:
        """New hinge stiffnesses (and the armature and damping that scale with them) as model fields."""
        c = tube_constants(params, self.links)
        m = self.model
        k = c.hinge_stiffness
        m.jnt_stiffness[self.hinges.ravel()] = k
        a = m.dof_armature[self.hinge_dof.ravel()]  # set by the inertia (or by k/ω², which rises with k)
        a = np.maximum(a, k / self.omega**2)
        m.dof_armature[self.hinge_dof.ravel()] = a
        m.dof_damping[self.hinge_dof.ravel()] = 2.0 * self.damping_ratio * np.sqrt(k * a)
        self.stiffness = k
        self.params = params


class MujocoNotchedTubeBackend:
    """The notched tube simulated by MuJoCo (see the module docstring), one rest state per step.

    ``backend_kwargs``: ``links_per_beam`` (2), ``settle_tol`` (1e-7 rad), ``max_settle_steps``
    (2000), ``tip_force`` ((3,) N, base frame, at the tip, as the analytic backend's),
    ``dynamic`` (False), ``control_dt`` (0.05 s, dynamic only), ``engine`` (``"auto"``: the
    friction rule compiled by numba when it is installed, else ``"numpy"``), ``tendons``
    (False: the model has no wire tendons and the backend applies the gap tensions as hinge
    torques, :meth:`gap_forces`, half the cost of a MuJoCo step; True: MuJoCo's gap tendons and
    their motors ``tension_{wire}_gap{i}`` carry them, the same rest states to round-off;
    default None: False on the numba engine, True on numpy's, where the array mirror of the
    hinge torques costs more than the tendons) and the generator's
    ``timestep``, ``omega``, ``damping_ratio``, ``omega_dt``
    (:func:`~cj_envs.models.mjcf.notched_tube.notched_tube_mjcf`).
    """

    system = "notched_tube"
    name = "mujoco"

    def __init__(self, params: NotchedTubeParams, *, settle_tol: float = 1e-7, max_settle_steps: int = 2000,
                 tip_force=None, dynamic: bool = False, control_dt: float = 0.05, engine: str = "auto",
                 tendons: bool | None = None, **mjcf: Any) -> None:
        if not isinstance(params, NotchedTubeParams):
            raise TypeError(f"expected NotchedTubeParams, got {type(params).__name__}")
        for name, value in (("settle_tol", settle_tol), ("control_dt", control_dt)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"backend_kwargs {name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"backend_kwargs {name} must be finite and > 0, got {value!r}")
        if isinstance(max_settle_steps, bool) or not isinstance(max_settle_steps, (int, np.integer)):
            raise TypeError(f"backend_kwargs max_settle_steps must be an integer, got {max_settle_steps!r}")
        if max_settle_steps < 1:
            raise ValueError(f"backend_kwargs max_settle_steps must be >= 1, got {max_settle_steps!r}")
        if not isinstance(dynamic, bool):
            raise TypeError(f"backend_kwargs dynamic must be a bool, got {dynamic!r}")
        if tendons is not None and not isinstance(tendons, bool):
            raise TypeError(f"backend_kwargs tendons must be a bool or None, got {tendons!r}")
        unknown = set(mjcf) - {"links_per_beam", "timestep", "omega", "damping_ratio", "omega_dt"}
        if unknown:
            raise ValueError(f"unknown backend_kwargs {sorted(unknown)} for backend 'mujoco' of 'notched_tube'; "
                             "known: links_per_beam, timestep, omega, damping_ratio, omega_dt, settle_tol, "
                             "max_settle_steps, "
                             "tip_force, dynamic, control_dt, engine, tendons")
        if tip_force is not None:
            try:
                tip = np.asarray(tip_force, dtype=float)
            except (TypeError, ValueError):
                raise TypeError(f"backend_kwargs tip_force must be 3 numbers (N), got {tip_force!r}") from None
            if tip.shape != (3,) or not np.all(np.isfinite(tip)):
                raise ValueError(f"backend_kwargs tip_force must be 3 finite numbers (N, base frame), "
                                 f"got {tip_force!r}")
            tip_force = tip.copy()
        self.check_params(params)
        #: "numpy" or "numba": how the friction rule runs (``engine``: "auto" is numba when installed)
        self.engine = resolve_engine(engine)
        self._kernels: Any = None
        if self.engine == "numba":
            try:
                self._kernels = load_kernels("cj_envs.backends._mujoco_notched_tube_kernels", "the MuJoCo notched tube")
            except ImportError as exc:
                raise BackendError(f"backend 'mujoco' of 'notched_tube': {exc}") from exc
        self.tip_force = tip_force
        self.settle_tol = float(settle_tol)
        self.max_settle_steps = int(max_settle_steps)
        self.dynamic = dynamic
        self.control_dt = float(control_dt)
        self._params = params
        self._mu = float(params.mu)  # the friction rule's μ, as a float for the kernel
        if tendons is None:  # the numpy mirror of the tendon forces costs more than MuJoCo's tendons
            tendons = self.engine == "numpy"
        if not dynamic and not {"omega_dt", "timestep", "damping_ratio"} & set(mjcf):
            mjcf = {**mjcf, "omega_dt": SETTLE_OMEGA_DT, "damping_ratio": SETTLE_DAMPING_RATIO}
        self.sim = _TubeSim(params, {**mjcf, "wire_tendons": tendons})
        #: (sim, its copy with tendons) for the pictures of a model without tendons
        self._render_sim: tuple[_TubeSim, _TubeSim] | None = None
        self._frames = MujocoFrames()
        self.settle_steps = 0
        self.settled = True
        self._residual = 0.0
        self._converged = True
        self._rest_state: tuple[Any, ...] | None = None
        self._rest()

    # --- Backend ------------------------------------------------------------------------
    @property
    def params(self) -> NotchedTubeParams:
        return self._params

    def check_params(self, params: NotchedTubeParams) -> None:
        """Raise ``ValueError`` for params the MJCF cannot take (the env calls it on its
        randomization's corners when it is made)."""
        tube_constants(params, 1)

    def set_params(self, params: NotchedTubeParams) -> None:
        """New params; the modulus and μ without a rebuild (model fields; μ is the friction
        rule's), anything else rebuilds the model. The state is kept: the pulls, the friction
        memory and the hinge angles, re-settled under the new params."""
        if not isinstance(params, NotchedTubeParams):
            raise TypeError(f"expected NotchedTubeParams, got {type(params).__name__}")
        old = self._params
        if params.n_wires != old.n_wires or params.n_beams != old.n_beams:
            raise ValueError("set_params must keep n_wires and n_beams (the env's spaces depend on them)")
        self.check_params(params)
        changed = {f.name for f in dataclasses.fields(params) if getattr(params, f.name) != getattr(old, f.name)}
        self._params = params
        self._mu = float(params.mu)
        if not changed:
            return
        self._rest_state = None  # the droop depends on the params
        if changed <= NO_REBUILD_FIELDS:
            self.sim.set_modulus(params)
        else:
            d = self.sim.data
            qpos = d.qpos.copy()
            self._frames.close()
            self.sim = _TubeSim(params, self.sim.mjcf)
            self.sim.data.qpos[:] = qpos
        if self.dynamic:
            mujoco.mj_forward(self.sim.model, self.sim.data)
            return
        self._settle_checked()

    def reset(self, *, pull_history: Sequence[np.ndarray] = ()) -> None:
        self._rest()
        self._residual = 0.0
        for pulls in pull_history:
            self._apply(self._pulls(pulls), dynamic=False)

    def step(self, command: np.ndarray) -> None:
        self._apply(self._pulls(command), dynamic=self.dynamic)

    # --- named quantities ---------------------------------------------------------------
    def tip_position(self) -> np.ndarray:
        return self.sim.data.site_xpos[self.sim.tip_site] / _MM

    def tip_pose(self) -> np.ndarray:
        d = self.sim.data
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[self.sim.tip_site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[self.sim.tip_site] / _MM
        return T

    def tip_from_rest(self, command: np.ndarray) -> np.ndarray:
        pulls = self._pulls(command)
        saved = self._save()
        self._rest()
        self._settle(pulls)
        tip = self.tip_position()
        self._restore(saved)
        return tip

    def backbone(self) -> np.ndarray:
        sim, d = self.sim, self.sim.data
        pts = np.empty((2 * sim.n + 2, 3))
        pts[0] = 0.0
        pts[1] = d.site_xpos[sim.base_distal]
        pts[2::2] = d.site_xpos[sim.ring_proximal]
        pts[3::2] = d.site_xpos[sim.ring_distal]
        return pts / _MM

    def wire_pulls(self) -> np.ndarray:
        return self._pull.copy()

    def segment_tensions(self) -> np.ndarray:
        return self._memory.copy()

    def bending_angles(self) -> np.ndarray:
        th = self.sim.data.qpos[self.sim.hinge_qpos].sum(axis=1)  # (n,), row g = beam g + 1
        return np.array([th[0::2].sum(), th[1::2].sum()])

    def beam_angles(self) -> np.ndarray:
        """Each beam's rotation (n,) rad, index g = beam g + 1 (the analytic ``beam_deflection[..., 2]``)."""
        return self.sim.data.qpos[self.sim.hinge_qpos].sum(axis=1)

    def wire_shortening(self) -> np.ndarray:
        """How much shorter each wire's path is than in the straight tube (W,) mm."""
        sim = self.sim
        gaps = np.where(sim.crosses, sim.rest_gap_lengths - sim.gap_lengths(), 0.0)
        return gaps.sum(axis=1) / _MM

    def converged(self) -> bool:
        return self._converged

    def solver_residual(self) -> float:
        return self._residual

    def settle_info(self) -> dict[str, Any]:
        """The last equilibrium's settle: ``settle_steps`` (MuJoCo steps) and ``settled`` (bool)."""
        return {"settle_steps": int(self.settle_steps), "settled": bool(self.settled)}

    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel`` (rebuilt by :meth:`set_params` when the geometry changes)."""
        return self.sim.model

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData`` at the last rest state (after a ``dynamic`` step: its positions,
        ``mj_kinematics``, at the step's end; the other stages as of its last MuJoCo step)."""
        return self.sim.data

    @property
    def mjcf(self) -> str:
        """The generated XML."""
        return self.sim.xml

    def batched(self, num_envs: int) -> Any:
        raise BackendError("backend 'mujoco' of 'notched_tube' has no batched form (one MuJoCo model per env): "
                           "use gym.make_vec(..., vectorization_mode='sync') or 'async'")

    # --- the friction rule and the settle -------------------------------------------------
    def gap_tensions(self, pulls: np.ndarray, memory: np.ndarray, *, engine: str | None = None) -> np.ndarray:
        """Each wire's tension across each gap (W, n) N at the current geometry: the pulls (W,)
        through eq. (8)'s cones ring by ring, ``memory`` (W, n) kept where a cone allows it.
        ``engine`` (default: the backend's) ``"numpy"``, this reference, or ``"numba"``, its
        compiled mirror (:mod:`cj_envs.backends._mujoco_notched_tube_kernels`).

        A hole edge where the wire turns by α between the unit vectors u (wire) and a (ring axis)
        has τ = tan(α/2) = √((1 − cos α)/(1 + cos α)), cos α = u·a; its corner ratio is
        (1 + μτ)/(1 − μτ) (eq. 8, as the analytic ``_ring_ratios``)."""
        sim, d = self.sim, self.sim.data
        if (engine or self.engine) == "numba":
            if self._kernels is None:
                self._kernels = load_kernels("cj_envs.backends._mujoco_notched_tube_kernels", "the MuJoCo notched tube")
            return self._kernels.gap_tensions(d.site_xpos, d.xmat, sim.site_a, sim.site_b, sim.axis_body,
                                              sim.crosses, pulls, memory, float(self._params.mu))
        pos = d.site_xpos
        s = pos[sim.site_b] - pos[sim.site_a]  # (W, n, 3), toward the tip
        s /= np.sqrt(np.sum(s * s, axis=-1, keepdims=True))
        axis = d.xmat[sim.axis_body][:, 2::3]  # (n, 3): z of ring g + 2 (the world's for the base tube)
        mu = float(self._params.mu)
        c_in = np.clip(np.sum(s * axis, axis=-1), -1.0, 1.0)  # the wire leaves the ring's distal face
        c_out = np.clip(np.sum(s[:, 1:] * axis[:-1], axis=-1), -1.0, 1.0)  # ... and entered its proximal face
        mt_in = mu * np.sqrt((1.0 - c_in) / (1.0 + c_in))
        mt_out = mu * np.sqrt((1.0 - c_out) / (1.0 + c_out))
        ratio = _edge(mt_in)
        ratio[:, :-1] *= _edge(mt_out)
        ratio = np.minimum(ratio, 1e300).tolist()
        mem = memory.tolist()
        crosses = sim.crosses_list
        n = sim.n
        T = [[0.0] * n for _ in range(sim.W)]
        for w, proximal in enumerate(pulls.tolist()):
            row, r_w, m_w, x_w = T[w], ratio[w], mem[w], crosses[w]
            for g in range(n - 1, -1, -1):
                if not x_w[g]:
                    break
                r = r_w[g]
                proximal = row[g] = min(max(m_w[g], proximal / r), proximal * r)
        return np.array(T)

    def gap_forces(self, tensions: np.ndarray, *, engine: str | None = None) -> np.ndarray:
        """The generalized forces (n, m) N·m of gap tensions ``tensions`` (W, n) N on the hinges
        (row g = beam g + 1) at the current geometry, what the gap tendons' motors would apply:
        −T e·(r × u) on each hinge of the gap's beam (e its axis, r from its anchor to the gap's
        distal hole, u the unit vector across the gap; :mod:`cj_envs.models.mjcf.notched_tube`,
        "Wires"). ``engine`` as :meth:`gap_tensions`'s (``"numba"``: its compiled mirror)."""
        sim, d = self.sim, self.sim.data
        T = np.asarray(tensions, dtype=float)
        if T.shape != (sim.W, sim.n):
            raise ValueError(f"tensions must have shape ({sim.W}, {sim.n}) N, got {T.shape}")
        if (engine or self.engine) == "numba":
            if self._kernels is None:
                self._kernels = load_kernels("cj_envs.backends._mujoco_notched_tube_kernels", "the MuJoCo notched tube")
            q = np.zeros(sim.model.nv)
            self._kernels.gap_forces(d.site_xpos, d.xanchor, d.xaxis, sim.site_a, sim.site_b, sim.hinges,
                                     sim.hinge_dof, sim.crosses, T, q)
            return q[sim.hinge_dof]
        pos = d.site_xpos
        pb = pos[sim.site_b]  # (W, n, 3)
        u = pb - pos[sim.site_a]
        u /= np.sqrt(np.sum(u * u, axis=-1, keepdims=True))
        r = pb[:, :, None, :] - d.xanchor[sim.hinges][None]  # (W, n, m, 3)
        arm = np.sum(d.xaxis[sim.hinges][None] * np.cross(r, u[:, :, None, :]), axis=-1)  # e·(r × u)
        return -np.sum(np.where(sim.crosses, T, 0.0)[:, :, None] * arm, axis=0)

    def _apply(self, pulls: np.ndarray, *, dynamic: bool) -> None:
        if dynamic:
            self._run_for(pulls, self.control_dt)
            return
        saved = self._save()
        self._settle(pulls)
        if not self.settled:
            self._restore(saved)
            self._converged = False

    def _settle_checked(self) -> None:
        saved = self._save()
        self._settle(self._pull)
        if not self.settled:
            self._restore(saved)
            self._converged = False

    def _forces(self, pulls: np.ndarray) -> None:
        d = self.sim.data
        sim = self.sim
        if not sim.tendons and self.engine == "numba":  # the friction rule and the hinge torques in one call
            self._kernels.wire_forces(*sim.rule_args, pulls, self._memory, self._mu, d.qfrc_applied)
        else:
            T = self.gap_tensions(pulls, self._memory)
            if sim.tendons:
                d.ctrl[sim.motor_flat] = T[sim.crosses]
            else:
                d.qfrc_applied[sim.hinge_dof_flat] = self.gap_forces(T).ravel()
        if self.tip_force is not None:
            d.xfrc_applied[self.sim.tip_body, :3] = self.tip_force

    def _residual_of(self) -> float:
        sim, d = self.sim, self.sim.data
        if self.engine == "numba":
            return self._kernels.residual(*sim.residual_args, sim.stiffness)
        dofs = sim.hinge_dof_flat
        r = (d.qfrc_smooth[dofs] + sim.model.dof_damping[dofs] * d.qvel[dofs]) / sim.stiffness
        return float(np.max(np.abs(r)))

    def _settle(self, pulls: np.ndarray) -> None:
        """MuJoCo to rest under ``pulls`` (W,) N from the current state; then the tensions of
        the rest state become the friction memory."""
        m, d = self.sim.model, self.sim.data
        settled, steps, residual = False, 0, math.inf
        while steps < self.max_settle_steps:
            mujoco.mj_step1(m, d)
            self._forces(pulls)
            mujoco.mj_step2(m, d)
            steps += 1
            residual = self._residual_of()
            if residual < self.settle_tol:
                settled = True
                break
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        self._memory = self.gap_tensions(pulls, self._memory)
        self._pull = pulls.copy()
        self.settle_steps, self.settled = steps, settled
        self._residual = residual
        self._converged = settled

    def _run_for(self, pulls: np.ndarray, duration: float) -> None:
        """``duration`` s of the rescaled dynamics under the stiff-wire friction rule with the
        memory of the last rest state, which becomes the rest state's tensions once the chain has
        come to rest (the settle's criterion) — the quasi-static rule's memory, so a motion ends
        where one quasi-static step from the last rest state ends."""
        sim = self.sim
        m, d = sim.model, sim.data
        steps = max(1, int(round(duration / m.opt.timestep)))
        for _ in range(steps):
            mujoco.mj_step1(m, d)
            self._forces(pulls)
            mujoco.mj_step2(m, d)
        self._residual = self._residual_of()
        # the end state's positions only (bodies, sites: the tip, the holes for the memory); the
        # next step's mj_step1 computes the rest, so a full mj_forward here (10 µs) is saved
        mujoco.mj_kinematics(m, d)
        if self._residual < self.settle_tol:
            self._memory = self.gap_tensions(pulls, self._memory)
        self._pull = pulls.copy()
        self.settle_steps, self.settled = steps, self._residual < self.settle_tol
        self._converged = True

    def _rest(self) -> None:
        """The unloaded tube at rest: drooped under its weight (settled once per params and kept),
        no pull, no friction memory."""
        m, d = self.sim.model, self.sim.data
        mujoco.mj_resetData(m, d)
        self._memory = np.zeros((self.sim.W, self.sim.n))
        self._pull = np.zeros(self.sim.W)
        cached = self._rest_state
        if cached is not None and cached[0] is m:
            d.qpos[:] = cached[1]
            mujoco.mj_forward(m, d)
            self.settle_steps, self.settled, self._residual, self._converged = cached[2:]
            return
        self._settle(self._pull)
        self._rest_state = (m, d.qpos.copy(), self.settle_steps, self.settled, self._residual, self._converged)

    def _save(self) -> tuple[Any, ...]:
        d = self.sim.data
        return (d.qpos.copy(), d.qvel.copy(), d.time, self._memory.copy(), self._pull.copy(),
                self.settle_steps, self.settled, self._residual, self._converged)

    def _restore(self, saved: tuple[Any, ...]) -> None:
        m, d = self.sim.model, self.sim.data
        qpos, qvel, time, self._memory, self._pull, steps, settled, self._residual, self._converged = saved
        d.qpos[:], d.qvel[:], d.time = qpos, qvel, time
        mujoco.mj_forward(m, d)
        self.settle_steps, self.settled = steps, settled

    def _pulls(self, command: np.ndarray) -> np.ndarray:
        W = self._params.n_wires
        try:
            pulls = np.asarray(command, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"wire pulls must be {W} numbers (N), got {command!r}") from None
        if pulls.shape != (W,):
            raise ValueError(f"wire pulls must have shape ({W},) N, got {np.shape(command)}")
        if not all(0.0 <= v < math.inf for v in pulls.tolist()):  # NaN fails too
            raise ValueError(f"wire pulls must be finite and >= 0 N (a wire cannot push), got {pulls}")
        return pulls

    # --- pictures ---------------------------------------------------------------------------------
    def render(self, width: int = 640, height: int = 480, *, camera: str = "side",
               target: np.ndarray | None = None) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 of the current state through ``mujoco.Renderer``
        (offscreen: set ``MUJOCO_GL=egl`` before importing mujoco where there is no display);
        ``target`` (mm, base frame) places the green target marker (default: hidden far away).
        A model without tendons (``tendons=False``) is drawn through a copy with them (compiled
        at the first picture), so the wires show."""
        sim = self.sim
        if not sim.tendons:
            if self._render_sim is None or self._render_sim[0] is not sim:
                self._render_sim = (sim, _TubeSim(sim.params, {**sim.mjcf, "wire_tendons": True}))
            shown = self._render_sim[1]
            shown.data.qpos[:] = sim.data.qpos
            sim = shown
        d = sim.data
        d.mocap_pos[sim.target_mocap] = (np.asarray(target, float) * _MM if target is not None
                                         else (0.0, 0.0, -100.0 * sim.params.tube_length * _MM))
        mujoco.mj_kinematics(sim.model, d)
        mujoco.mj_comPos(sim.model, d)
        mujoco.mj_tendon(sim.model, d)
        return self._frames.draw(sim.model, d, camera, width, height)


    def close(self) -> None:
        self._frames.close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()  # MjModel and MjData pickle; the renderer (a GL context) does not
        state.update(_render_sim=None, _kernels=None)  # a module does not pickle
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self.engine == "numba":
            self._kernels = load_kernels("cj_envs.backends._mujoco_notched_tube_kernels", "the MuJoCo notched tube")
