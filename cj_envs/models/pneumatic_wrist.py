"""Pneumatically driven forceps with a flexible wrist joint (MODELS.md §W).

Paper: Haraguchi, Tadano, Kawashima — *Development of a Pneumatically-Driven Robotic Forceps
with a Flexible Wrist Joint* (``shared/papers/003_9ed93660c732d334.txt``).

A machined spring joint (length L) is bent in two DOF by four NiTi wires at radius r, pushed
and pulled by four pneumatic cylinders through 5-port servo valves. Joint position
``q = (delta, theta)``: bending direction and bending angle (rad). Cylinder rod displacements
``X`` (mm) equal the wire length changes of eq. (2).

Closed-form parts (all batched over leading axes):

* :func:`wire_displacements` — eq. (2), q → X;
* :func:`joint_position` — eq. (3) in the atan2 form, X → q (the printed
  ``atan((X1-X3)/(X2-X4))`` is ``pi/2 - delta``; ``atan2(X4-X2, X3-X1)`` inverts (2) exactly);
* :func:`strain_energy` — E of eq. (5) in N·mm; :func:`elastic_force` — K(q) of eq. (5) in N;
* :func:`drive_force` — the right-hand side of eq. (4) in N;
* :func:`cylinder_force` — eq. (1).

The dynamic simulator (:class:`WristSimulator`, pure functions on a :class:`WristState`).

*Mechanics.* Eq. (2) is linear in the *bending vector* ``b = theta·(cos delta, sin delta)``
(rad): ``X = B b`` with the constant ``B = r·[[-1,0],[0,-1],[1,0],[0,1]]``. The wires are
push-pull and the joint keeps its length, so the four rods move on that 2-D subspace (X1 = -X3,
X2 = -X4) and the simulator integrates ``b`` (2 DOF, no singularity at theta = 0, where
``(delta, theta)`` are singular). Projecting the paper's actuator-level balance (4) onto it with
Bᵀ and adding the moving mass of the rods gives

    m·BᵀB·b̈ = Bᵀ F_pneu − Bᵀ C Ẋ − Bᵀ D sgn(Ẋ) e^{2 mu theta} − ∂E/∂b,

which, because BᵀB = 2r²·I, splits into one equation per axis; the pair (1, 3) drives b_x and
(2, 4) drives b_y. The null-space part of the four forces (co-contraction) loads the joint
axially and does not move it. Per internal step the update is semi-implicit: viscous damping
implicit, elastic and pneumatic forces explicit, and the Coulomb term of (4) as a set-valued
(stick-slip) law solved implicitly per axis: the velocity becomes exactly zero when the
friction impulse can stop the axis in one step (stiction), otherwise friction opposes the
motion with its full magnitude. That is the "stick-slip form" of sgn(·): it integrates at any
step without chattering. :func:`drive_force` keeps the paper's plain sgn for analysis.

*Pneumatics (not given in the paper; MODELS.md defaults, assumptions).* Each cylinder has an
upper chamber (area A_u, pushes X up) and a lower chamber (A_l, rod side). A 5-port servo valve
with spool position s ∈ [-1, 1] (first-order lag ``valve_tau`` behind the command) connects the
upper chamber to supply and the lower to exhaust for s > 0, the reverse for s < 0, each with a
sonic conductance ``|s|·valve_C`` and ISO 6358 flow (critical pressure ratio ``valve_b``); very
near equal pressures the flow is made laminar (linear in the pressure difference below a ratio
``laminar_ratio`` of 0.995), which removes the infinite slope of the ISO curve at ratio 1 so the
step stays stable. Chambers are polytropic (``polytropic_n``; 1 = isothermal) with dead volume
``dead_volume``; the pressure update is linearised implicit (backward Euler on the flow term).
The forces of eq. (1) use gauge pressures, as the paper's sensors measure them.

*Inner force loop* (the paper's Fig. 6, :meth:`WristSimulator.force_loop`): PI on F_ref − F
with feed-forward of dF_ref/dt, run at the internal rate, giving valve commands.

*Engines.* The numpy code below is the reference implementation. With ``engine="numba"`` the
simulator runs a control step (its internal steps and inner loop) as one compiled kernel over
the batch, :mod:`cj_envs.models._wrist_kernels`, which mirrors ``WristSimulator._step`` and
``_force_command`` line group by line group; ``tests/test_wrist_numba.py`` is what keeps the two
the same (they agree to 1e-9). numba is optional (the ``fast`` extra).

Units: mm, N, N·mm, rad, s, MPa (pressures gauge unless named ``_abs``), kg for masses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from cj_envs.models._engines import ENGINES, check_threads, load_kernels, parallel_chunks, resolve_engine
from cj_envs.models._params import param, validate_params

__all__ = [
    "WristParams",
    "WristState",
    "WristSimulator",
    "wire_displacements",
    "joint_position",
    "bending_vector",
    "joint_from_bending_vector",
    "strain_energy",
    "strain_energy_gradient",
    "elastic_force",
    "drive_force",
    "cylinder_force",
    "wire_jacobian",
    "equilibrium_pressures",
    "iso_flow_factor",
    "param_rows",
    "pair",
    "P_ATM",
]

P_ATM = 0.101325  # MPa, absolute pressure of the atmosphere
R_AIR = 287.0  # J/(kg K)
RHO_ANR = 1.185  # kg/m^3, density of air at the ISO 8778 reference atmosphere
_P_FLOOR = 1e-3  # MPa absolute: a chamber never empties below it


@dataclass(frozen=True)
class WristParams:
    """Parameters of the pneumatic wrist. Defaults: the paper (Table 1, §3) and MODELS.md §W."""

    # --- joint geometry (paper §3.1) ---
    L: float = param(20.0, "mm", "axial length of the flexible joint (constant)", positive=True)
    r: float = param(3.6, "mm", "pitch-circle radius of the four wires", positive=True)
    theta_max: float = param(
        math.radians(100.0), "rad", "bending-angle hard stop (assumption; the paper bends to 60 deg)",
        positive=True,
    )
    # --- dynamic model, Table 1 ---
    C: float = param(0.1, "N·s/mm", "viscous coefficient of each cylinder (eq. 4)", low=0.0)
    D: float = param(0.8, "N", "sliding friction force of the actuation mechanism (eq. 4)", low=0.0)
    mu: float = param(0.9, "-", "friction coefficient of the belt-formula term e^{2 mu theta} (eq. 4)", low=0.0)
    EsIs: float = param(420.0, "N·mm²", "bending stiffness of the machined spring (4.2e-4 N·m²)", positive=True)
    EwIw: float = param(200.0, "N·mm²", "bending stiffness of one NiTi wire (2.0e-4 N·m²)", positive=True)
    # --- cylinders (not given: MODELS.md defaults) ---
    A_u: float = param(math.pi * 4.0**2, "mm²", "piston area, upper chamber (bore 8 mm)", positive=True)
    A_l: float = param(math.pi * (4.0**2 - 1.5**2), "mm²", "annulus area, lower chamber (rod 3 mm)",
                       positive=True)
    stroke: float = param(10.0, "mm", "rod travel each way from centre (X in [-stroke, stroke])", positive=True)
    moving_mass: float = param(0.020, "kg", "moving mass per cylinder (rod, piston, wire)", positive=True)
    dead_volume: float = param(1000.0, "mm³", "dead volume of each chamber (1 cm³)", positive=True)
    # --- supply and valves (not given: MODELS.md defaults) ---
    supply_pressure: float = param(0.6, "MPa", "supply pressure, gauge", positive=True)
    valve_C: float = param(0.3, "L/(s·bar)", "sonic conductance of a fully open valve path (ISO 6358)",
                           positive=True)
    valve_b: float = param(0.3, "-", "critical pressure ratio of the valve (ISO 6358)", low=0.0, high=0.99)
    valve_tau: float = param(0.005, "s", "first-order lag of the spool behind its command", positive=True)
    laminar_ratio: float = param(0.995, "-", "pressure ratio above which flow is taken laminar (linear)",
                                 low=0.5, high=0.9999)
    polytropic_n: float = param(1.2, "-", "polytropic exponent of the chambers (1 = isothermal)",
                                low=1.0, high=1.4)
    air_temperature: float = param(293.15, "K", "supply and chamber air temperature", positive=True)
    # --- inner PI force loop (the paper's Fig. 6; gains tuned on this model) ---
    force_kp: float = param(0.02, "1/N", "proportional gain, force error → spool command", low=0.0)
    force_ki: float = param(1.0, "1/(N·s)", "integral gain of the force loop", low=0.0)
    force_kff: float = param(5e-5, "s/N", "feed-forward gain on dF_ref/dt", low=0.0)

    RANDOMIZATION_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "friction": ("mu", "D", "C"),
        "modulus": ("EsIs", "EwIw"),
        "mass": ("moving_mass",),
        "actuator_lag": ("valve_tau",),
    }

    def __post_init__(self) -> None:
        validate_params(self)
        if self.A_l >= self.A_u:
            raise ValueError(f"WristParams.A_l = {self.A_l} mm² must be smaller than A_u = {self.A_u} mm²")
        if self.r * self.theta_max >= self.L:
            raise ValueError(
                f"WristParams.theta_max = {self.theta_max} rad: r·theta_max must stay below L = {self.L} mm"
            )
        if self.r * self.theta_max > self.stroke:
            raise ValueError(
                f"WristParams.stroke = {self.stroke} mm is shorter than r·theta_max = "
                f"{self.r * self.theta_max:.3f} mm"
            )

    @property
    def max_force(self) -> float:
        """Largest push force of one cylinder, A_u·P_supply (N)."""
        return self.A_u * self.supply_pressure


# ------------------------------------------------------------------------------------------
# per-env params (stack_params): a field is a scalar or an array over the batch axes
# ------------------------------------------------------------------------------------------


def _col(v: float | np.ndarray) -> float | np.ndarray:
    """A params field against arrays with one trailing per-element axis ([..., k]): a scalar stays
    a float, a per-env array of the batch shape gets a trailing axis of 1."""
    if np.ndim(v) == 0:
        return float(v)
    return np.asarray(v, dtype=float)[..., None]


def _mat(v: float | np.ndarray) -> float | np.ndarray:
    """A params field that scales a constant matrix: a scalar stays a float, a per-env array
    gets two trailing axes (a stack of matrices, one per env)."""
    if np.ndim(v) == 0:
        return float(v)
    return np.asarray(v, dtype=float)[..., None, None]


def _rowdot(x: np.ndarray, m: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``x @ m`` over the last axis of x, for one matrix m (2-D) or a stack of them (one per env)."""
    if m.ndim == 2:
        return np.matmul(x, m, out=out)
    if out is None:
        return (x[..., None, :] @ m)[..., 0, :]
    np.matmul(x[..., None, :], m, out=out[..., None, :])
    return out


# ------------------------------------------------------------------------------------------
# kinematics, eqs. (2), (3) and (5)
# ------------------------------------------------------------------------------------------

_B_UNIT = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]])  # X = r·B_UNIT·b
_BT_UNIT = _B_UNIT.T.copy()


def _b_matrix(r: float) -> np.ndarray:
    return r * _B_UNIT


def pair(x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """``np.stack([x, y], axis=-1)`` of two broadcastable arrays, in a few times less time
    (the envs call it on every step)."""
    sx, sy = np.shape(x), np.shape(y)
    out = np.empty((sx if sx == sy else np.broadcast_shapes(sx, sy)) + (2,))
    out[..., 0] = x
    out[..., 1] = y
    return out


def bending_vector(q: np.ndarray) -> np.ndarray:
    """``b = theta·(cos delta, sin delta)`` (rad) from q[..., 2] = (delta, theta)."""
    q = np.asarray(q, dtype=float)
    delta, theta = q[..., 0], q[..., 1]
    return pair(theta * np.cos(delta), theta * np.sin(delta))


def joint_from_bending_vector(b: np.ndarray) -> np.ndarray:
    """q[..., 2] = (delta, theta) from the bending vector; delta in (-pi, pi], theta >= 0."""
    b = np.asarray(b, dtype=float)
    return pair(np.arctan2(b[..., 1], b[..., 0]), np.hypot(b[..., 0], b[..., 1]))


def wire_displacements(q: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """Eq. (2): X[..., 4] (mm) = [-r θ cos δ, -r θ sin δ, r θ cos δ, r θ sin δ]."""
    return (bending_vector(q) @ _BT_UNIT) * _col(params.r)


def joint_position(X: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """Eq. (3), atan2 form: q[..., 2] = (δ, θ) from X[..., 4] (mm).

    θ = √((X1−X3)² + (X2−X4)²)/(2r), δ = atan2(X4 − X2, X3 − X1) ∈ (−π, π]. At θ = 0 the
    direction is undefined and δ = 0 is returned.
    """
    X = np.asarray(X, dtype=float)
    if X.shape[-1] != 4:
        raise ValueError(f"X must have 4 entries on its last axis (one per wire), got shape {X.shape}")
    dx = X[..., 2] - X[..., 0]
    dy = X[..., 3] - X[..., 1]
    return np.stack([np.arctan2(dy, dx), np.hypot(dx, dy) / (2.0 * np.asarray(params.r))], axis=-1)


def wire_jacobian(q: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """J_xq = ∂X/∂q of eq. (5), shape [..., 4, 2] (columns: ∂/∂δ in mm/rad, ∂/∂θ in mm/rad)."""
    q = np.asarray(q, dtype=float)
    delta, theta = q[..., 0], q[..., 1]
    r = np.asarray(params.r)
    s, c = np.sin(delta), np.cos(delta)
    col_d = np.stack([r * theta * s, -r * theta * c, -r * theta * s, r * theta * c], axis=-1)
    col_t = np.stack([-r * c, -r * s, r * c, r * s], axis=-1)
    return np.stack([col_d, col_t], axis=-1)


def _wire_lengths_terms(b: np.ndarray, params: WristParams) -> np.ndarray:
    """L − r θ cos(π/2·(i−1) − δ) for i = 1..4, written in the bending vector: L + X_i."""
    return _col(params.L) + (b @ _BT_UNIT) * _col(params.r)


def _energy_b(b: np.ndarray, params: WristParams) -> np.ndarray:
    lens = _wire_lengths_terms(b, params)
    theta2 = np.sum(b * b, axis=-1)
    return 0.5 * theta2 * (np.asarray(params.EsIs) / params.L + np.sum(_col(params.EwIw) / lens, axis=-1))


def strain_energy(q: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """E of eq. (5) in N·mm: ½ θ² (E_sI_s/L + Σ_i E_wI_w / (L − r θ cos(π/2 (i−1) − δ)))."""
    return _energy_b(bending_vector(q), params)


def strain_energy_gradient(b: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """∂E/∂b[..., 2] (N·mm/rad) with respect to the bending vector b (analytic, smooth at θ = 0).

    With len_i = L + X_i and X = r·B_UNIT·b: ∂E/∂b = stiff·b − ½ θ² r B_UNITᵀ (E_wI_w/len²).
    """
    b = np.asarray(b, dtype=float)
    lens = _wire_lengths_terms(b, params)
    theta2 = np.sum(b * b, axis=-1, keepdims=True)
    inv = _col(params.EwIw) / lens
    stiff = _col(params.EsIs) / _col(params.L) + np.sum(inv, axis=-1, keepdims=True)
    return stiff * b - (0.5 * theta2 * _col(params.r)) * ((inv / lens) @ _B_UNIT)


def elastic_force(q: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """K(q) = J (JᵀJ)⁻¹ ∂E/∂q of eq. (5): the elastic force on each wire (N), shape [..., 4].

    Computed through the bending vector (X = B b, K = B (BᵀB)⁻¹ ∂E/∂b), the same minimum-norm
    distribution where J has full rank, and finite at θ = 0 where J_xq loses rank (K(0) = 0).
    With B = r·B_UNIT, B (BᵀB)⁻¹ = B_UNIT / (2r).
    """
    b = bending_vector(q)
    grad = strain_energy_gradient(b, params)
    return (grad @ _BT_UNIT) / (2.0 * _col(params.r))


def drive_force(q: np.ndarray, X_dot: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """Eq. (4): F = C Ẋ + D sgn(Ẋ) e^{2μθ} + K(q), N[..., 4]; Ẋ in mm/s (sgn(0) = 0)."""
    q = np.asarray(q, dtype=float)
    X_dot = np.asarray(X_dot, dtype=float)
    theta = q[..., 1:2]
    friction = _col(params.D) * np.exp(2.0 * _col(params.mu) * theta)
    return _col(params.C) * X_dot + friction * np.sign(X_dot) + elastic_force(q, params)


def cylinder_force(p_upper: np.ndarray, p_lower: np.ndarray, params: WristParams = WristParams()) -> np.ndarray:
    """Eq. (1): F_i = A_iu P_iu − A_il P_il (N) with gauge pressures in MPa."""
    return _col(params.A_u) * np.asarray(p_upper, dtype=float) - _col(params.A_l) * np.asarray(p_lower, dtype=float)


def equilibrium_pressures(
    force: np.ndarray, params: WristParams = WristParams(), mean: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Gauge chamber pressures (MPa) giving cylinder force ``force`` (N) around a mean pressure.

    Used to start a rollout at rest at a bent pose (valves closed, pressures holding the joint).
    The pair is clipped to [0, supply]; forces beyond what the supply can give are saturated.
    ``force`` is [..., 4]; per-env params broadcast against its batch axes.
    """
    force = np.asarray(force, dtype=float)
    supply, A_u, A_l = _col(params.supply_pressure), _col(params.A_u), _col(params.A_l)
    pm = 0.5 * supply if mean is None else mean
    # A_u p_u - A_l p_l = F with p_u + p_l = 2 pm
    p_u = np.clip((force + 2.0 * pm * A_l) / (A_u + A_l), 0.0, supply)
    p_l = np.clip((A_u * p_u - force) / A_l, 0.0, supply)
    return p_u, p_l


# ------------------------------------------------------------------------------------------
# dynamic simulator
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WristState:
    """State of the simulator, every field batched over the same leading axes.

    ``b``/``b_dot``: bending vector (rad) and its rate (rad/s), [..., 2]; ``pressure``:
    absolute chamber pressures (MPa), [..., 8] — the upper chambers of cylinders 1–4, then the
    lower ones; ``spool``: valve spool positions in [-1, 1], [..., 4]; ``force_integral``:
    integral of the inner force-loop error (N·s), [..., 4]; ``force_ref_prev``: the force
    reference the inner loop last tracked (N), [..., 4], for its feed-forward.
    """

    b: np.ndarray
    b_dot: np.ndarray
    pressure: np.ndarray
    spool: np.ndarray
    force_integral: np.ndarray
    force_ref_prev: np.ndarray

    def replace(self, **kw: np.ndarray) -> WristState:
        return dataclasses.replace(self, **kw)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.b.shape[:-1]

    @property
    def p_upper(self) -> np.ndarray:
        """Absolute upper-chamber pressures (MPa), [..., 4]."""
        return self.pressure[..., :4]

    @property
    def p_lower(self) -> np.ndarray:
        """Absolute lower-chamber pressures (MPa), [..., 4]."""
        return self.pressure[..., 4:]

    def where(self, mask: np.ndarray, other: WristState) -> WristState:
        """This state where ``mask`` (batch shape) is True, ``other`` elsewhere."""
        m = np.asarray(mask, dtype=bool)[..., None]
        return WristState(*(np.where(m, a, o) for a, o in zip(dataclasses.astuple(self), dataclasses.astuple(other),
                                                              strict=True)))


def iso_flow_factor(pr: np.ndarray, b: float, laminar: float) -> np.ndarray:
    """ψ(pr) of ISO 6358 for pr = p_down/p_up in [0, 1]: 1 when choked (pr ≤ b),
    √(1 − ((pr − b)/(1 − b))²) above, and linear to 0 at pr = 1 above ``laminar`` (a laminar
    end that keeps the slope finite, where the ISO curve's slope is infinite).

    The laminar line is steeper than the ISO curve where they meet, so below ``laminar`` it
    lies above the curve and ψ is simply the smaller of the two. ``b`` and ``laminar`` may be
    arrays broadcasting against ``pr``.
    """
    x = (np.minimum(np.maximum(pr, b), laminar) - b) / (1.0 - b)
    psi_lam = np.sqrt(np.maximum(1.0 - ((laminar - b) / (1.0 - b)) ** 2, 0.0))
    return np.maximum(np.minimum(np.sqrt(1.0 - x * x), psi_lam * (1.0 - pr) / (1.0 - laminar)), 0.0)


class WristSimulator:
    """Fixed-step simulator of the four cylinders, valves and joint (see the module docstring).

    Pure functions on :class:`WristState`; batched over the state's leading axes. ``dt`` is the
    internal step (s), default 1 ms; :meth:`advance` runs ``n_substeps`` of them under one
    control step with the command held (zero-order hold).

    ``params`` may be one :class:`WristParams` (every state element shares it) or the per-env
    params of :func:`cj_envs.models._params.stack_params`, whose differing fields are arrays of
    the state's batch shape ``(n,)``: each env then integrates with its own params, in the same
    batched arithmetic (the constants below become per-env columns).

    The chamber update is explicit in the flow and never lets a chamber cross the pressure of
    the port it is connected to within one step (a step that would overshoot lands on the port
    pressure): near equal pressures the valve flow is stiff (time constants of a few ms), and
    this keeps the pressure monotone and bounded at any step.

    *Engines.* ``engine="numpy"`` (default) is the reference implementation: :meth:`_step` and
    :meth:`_force_command` below, batched numpy on preallocated arrays. ``engine="numba"`` runs
    the same control step as one compiled kernel over the batch
    (:mod:`cj_envs.models._wrist_kernels`, needs ``pip install 'cj_envs[fast]'``), a scalar-loop
    mirror of those two methods that is several times faster on one env and on large batches;
    ``"auto"`` picks numba when it is importable, else numpy. The kernel is kept equal to the
    numpy code by ``tests/test_wrist_numba.py`` (the two agree to 1e-9 over random command
    sequences, stacked randomized params, both modes and the hard stop): a change to the
    physics here must be made there too, and that test is what shows it was. ``threads`` > 1
    (numba only) splits a batch of at least 256 envs over that many of numba's threads
    (:func:`~cj_envs.models._engines.parallel_chunks`); each env is computed alone, so the bits
    are those of ``threads=1``. It pays on idle cores only: on cores other processes keep busy,
    a chunk whose thread is descheduled holds up the whole step.
    """

    ENGINES: ClassVar[tuple[str, ...]] = ENGINES

    def __init__(self, params: WristParams = WristParams(), dt: float = 1e-3, *, engine: str = "numpy",
                 threads: int = 1) -> None:
        if not (0.0 < dt <= 2e-3):
            raise ValueError(f"internal step dt = {dt} s must be in (0, 2e-3]")
        self.engine = resolve_engine(engine)
        #: numba threads a batch's step may use (``engine="numba"``; 1: the calling thread only)
        self.threads = check_threads(threads, self.engine, "WristSimulator")
        self._kernels = None if self.engine == "numpy" else _numba_kernels()
        self._kernel_consts: dict[int, np.ndarray] = {}
        self._kernel_rows: tuple | None = None  # (state, n, constants, 2-D views) of the last state stepped
        self.params = p = params
        self.dt = dt = float(dt)
        # Everything constant is folded into small matrices here: a numpy call on arrays of
        # 2-8 numbers costs about a microsecond whatever it computes, so the step is written
        # to make as few of them as it can. A per-env field makes its constants per-env
        # columns (n, 1) (or stacks of matrices (n, k, m)); scalars stay floats.
        # A scalar constant is kept as a 0-d array: numpy multiplies an array by a 0-d array
        # faster than by a Python float (no scalar conversion per call).
        def c(v: float | np.ndarray) -> np.ndarray:
            return np.asarray(_col(v))

        m = _mat
        r = m(p.r)
        self._B = B = _B_UNIT * r
        self._Bt = np.swapaxes(B, -1, -2).copy()
        eye = np.eye(4)
        # the two piston areas, floats or per-env arrays of one shape
        A_u, A_l = np.broadcast_arrays(np.asarray(p.A_u, dtype=float), np.asarray(p.A_l, dtype=float))
        # chambers stacked [upper 1-4, lower 1-4]; upper volume grows with X, lower shrinks
        area8 = np.concatenate([np.repeat(A_u[..., None], 4, -1), np.repeat(A_l[..., None], 4, -1)], axis=-1)
        split = np.concatenate([eye, -eye], axis=1)  # X (4) → (X, −X) (8)
        self._vol_from_b = self._Bt @ split * area8[..., None, :]  # b (2) → A·(±X) (8)
        self._v0 = c(p.dead_volume) + area8 * c(p.stroke)
        self._spool_to8 = split  # s (4) → (s, −s): > 0 where the chamber is fed from supply
        # pressure (8) → force (4)
        w = np.concatenate([A_u[..., None, None] * eye, -A_l[..., None, None] * eye], axis=-2)
        self._force_w = w
        self._force_offset = c(P_ATM * (A_u - A_l))  # eq. (1) uses gauge pressures
        self._gen_from_p = w @ B  # pressure (8) → Bᵀ F (2); the offset drops: B's columns sum to 0
        self._B_half = 0.5 * B  # ∂E/∂b carries ½ θ² · B_UNITᵀ r (E_wI_w / len²)
        # one matrix for every env (plain matmul) or a stack of per-env matrices (geometry randomized)
        self._dot = np.matmul if B.ndim == 2 and w.ndim == 2 and self._vol_from_b.ndim == 2 else _rowdot
        self._L = c(p.L)
        self._EwIw = c(p.EwIw)
        # mechanics per axis of the bending vector
        r2 = 2.0 * np.asarray(p.r) ** 2
        mass = r2 * np.asarray(p.moving_mass) * 1e-3  # N·mm·s² (kg → N·s²/mm is 1e-3)
        denom = mass + dt * r2 * np.asarray(p.C)  # viscous damping implicit
        self._v_keep = c(mass / denom)
        self._v_gain = c(dt / denom)
        self._coulomb = c(dt * 2.0 * np.asarray(p.r) * np.asarray(p.D) / denom)  # rate one step of friction removes
        self._two_mu = c(2.0 * np.asarray(p.mu))
        self._E_base = c(np.asarray(p.EsIs) / np.asarray(p.L))
        self._ones4 = np.ones((4, 1))
        self._ones2 = np.ones((2, 1))
        self._theta_max = c(p.theta_max)
        self._theta_max2 = c(np.asarray(p.theta_max) ** 2)
        # valves and chambers
        self._spool_alpha = c(1.0 - np.exp(-dt / np.asarray(p.valve_tau)))  # exact first-order lag
        self._p_supply = c(np.asarray(p.supply_pressure) + P_ATM)
        self._p_atm = c(P_ATM)
        self._p_feed = c(p.supply_pressure)  # supply − atmosphere
        self._p_floor = c(_P_FLOOR)
        self._one = c(1.0)
        self._dt = c(dt)
        # ṁ = cond·|s|·p_up·ψ (kg/s, p in MPa); one step of dP = n R T ṁ dt / V (R T: J/kg → ×1e3 N·mm)
        temp = np.asarray(p.air_temperature)
        cond = np.asarray(p.valve_C) * 1e-3 / 1e5 * 1e6 * RHO_ANR * np.sqrt(293.15 / temp)
        self._flow_k = c(dt * np.asarray(p.polytropic_n) * R_AIR * temp * 1e3 * cond)
        # compression term of the polytropic chambers: dP = −n P dV / V
        self._vol_rate = self._vol_from_b * (np.asarray(p.polytropic_n) * dt)[..., None, None]
        vb, lam = np.asarray(p.valve_b), np.asarray(p.laminar_ratio)
        self._vb = c(vb)
        self._lam = c(lam)
        self._inv_1mvb = c(1.0 / (1.0 - vb))
        psi_lam = np.sqrt(np.maximum(1.0 - ((lam - vb) / (1.0 - vb)) ** 2, 0.0))
        self._lam_slope = c(psi_lam / (1.0 - lam))  # the laminar line ψ = slope·(1 − pr)
        ki = np.asarray(p.force_ki, dtype=float)
        self._integral_cap = c(np.where(ki > 0, 1.0 / np.where(ki > 0, ki, 1.0), 0.0))
        self._kp, self._ki = c(p.force_kp), c(p.force_ki)
        self._kff_dt = c(np.asarray(p.force_kff) / dt)

    # --- state construction -------------------------------------------------------------
    def rest_state(self, q: np.ndarray | None = None, batch_shape: tuple[int, ...] = ()) -> WristState:
        """At rest at joint position q (default straight), valves closed, pressures holding q."""
        p = self.params
        q = np.zeros(2) if q is None else np.asarray(q, dtype=float)
        if q.shape[-1:] != (2,):
            raise ValueError(f"q must have shape [..., 2] = (delta, theta), got {q.shape}")
        q = np.broadcast_to(q, np.broadcast_shapes(q.shape, batch_shape + (2,)))
        b = bending_vector(q)
        theta = np.hypot(b[..., 0], b[..., 1])
        over = theta > np.asarray(p.theta_max) + 1e-12
        if np.any(over):
            raise ValueError(f"initial bending angle {np.max(theta):.4f} rad exceeds theta_max = {p.theta_max}")
        force = elastic_force(q, p)
        pu, pl = equilibrium_pressures(force, p)
        zeros4 = np.zeros(b.shape[:-1] + (4,))
        return WristState(
            b=b,
            b_dot=np.zeros_like(b),
            pressure=np.concatenate([pu, pl], axis=-1) + P_ATM,
            spool=zeros4.copy(),
            force_integral=zeros4.copy(),
            force_ref_prev=force,
        )

    # --- named quantities ---------------------------------------------------------------
    def wire_positions(self, state: WristState, out: np.ndarray | None = None) -> np.ndarray:
        """X (mm), [..., 4] (into ``out`` when given)."""
        return _rowdot(state.b, self._Bt, out=out)

    def wire_velocities(self, state: WristState, out: np.ndarray | None = None) -> np.ndarray:
        """Ẋ (mm/s), [..., 4] (into ``out`` when given)."""
        return _rowdot(state.b_dot, self._Bt, out=out)

    def joint_position(self, state: WristState) -> np.ndarray:
        """q = (δ, θ) (rad), [..., 2]."""
        return joint_from_bending_vector(state.b)

    def gauge_pressures(self, state: WristState, out: np.ndarray | None = None) -> np.ndarray:
        """Chamber pressures (MPa gauge), [..., 8]: upper 1–4 then lower 1–4 (into ``out`` when given)."""
        return np.subtract(state.pressure, P_ATM, out=out)

    def cylinder_forces(self, state: WristState) -> np.ndarray:
        """Pneumatic forces of eq. (1) (N), [..., 4], from the gauge pressures."""
        return _rowdot(state.pressure, self._force_w) - self._force_offset

    # --- dynamics -------------------------------------------------------------------------
    def substep(self, state: WristState, valve_command: np.ndarray) -> WristState:
        """One internal step with spool commands ``valve_command`` ∈ [-1, 1], [..., 4].

        The command must be finite and in range (:meth:`advance` sanitises it once per
        control step; :meth:`force_loop` clips its own output).
        """
        w = _Work(state)
        self._step(w, np.broadcast_to(np.asarray(valve_command, dtype=float), w.spool.shape))
        return w.state(state.force_integral, state.force_ref_prev)

    def _step(self, w: _Work, valve_command: np.ndarray) -> None:
        """:meth:`substep` on the work arrays ``w``, in place.

        Every line updates preallocated arrays (``out=``, ``+=``): over a large batch a fresh
        temporary per operation costs more than the arithmetic (new memory pages each time),
        and the hot loop of :meth:`advance` runs this 20 times per control step. The comment
        above each group is the formula it evaluates.
        """
        dot = self._dot
        b, b_dot, pc, spool, theta2 = w.b, w.b_dot, w.pressure, w.spool, w.theta2
        t2, t4, lens, col, col2 = w.t2, w.t4, w.t4b, w.col, w.col2
        # spool lag: s ← s + α (u − s)
        np.subtract(valve_command, spool, out=t4)
        t4 *= self._spool_alpha
        spool += t4

        # --- mechanics on the bending vector. The wire terms of E are 1/len_i with
        # len_i = L − r θ cos(π/2 (i−1) − δ) = L + X_i; inv_i = E_wI_w / len_i.
        dot(b, self._Bt, out=lens)
        lens += self._L
        inv = np.divide(self._EwIw, lens, out=t4)
        # ∂E/∂b = (E_s I_s / L + Σ inv) b − ½ θ² r B_UNITᵀ (inv / len)
        grad_E = w.t2b
        np.matmul(inv, self._ones4, out=col)
        col += self._E_base
        np.multiply(col, b, out=grad_E)
        inv /= lens
        dot(inv, self._B_half, out=t2)
        t2 *= theta2
        grad_E -= t2
        # free rate v = v_keep ḃ + v_gain (Bᵀ F_pneu − ∂E/∂b) (viscous term implicit), into ḃ
        dot(pc, self._gen_from_p, out=t2)
        t2 -= grad_E
        t2 *= self._v_gain
        b_dot *= self._v_keep
        b_dot += t2
        # implicit Coulomb friction per axis, v_stop = coulomb · e^{2 μ θ}: the axis sticks when
        # one step of friction stops it (v within ±v_stop), else friction takes v_stop off it:
        # ḃ = v − clip(v, −v_stop, v_stop)
        np.sqrt(theta2, out=col)
        col *= self._two_mu
        np.exp(col, out=col)
        col *= self._coulomb
        np.negative(col, out=col2)
        np.maximum(b_dot, col2, out=t2)
        np.minimum(t2, col, out=t2)
        b_dot -= t2
        # b ← b + dt ḃ; θ² of the new b, for the stop and the next step
        np.multiply(b_dot, self._dt, out=t2)
        b += t2
        np.multiply(b, b, out=t2)
        np.matmul(t2, self._ones2, out=theta2)
        if (theta2 > self._theta_max2).any():
            b[...], b_dot[...] = self._limit(b, b_dot)
            np.multiply(b, b, out=t2)
            np.matmul(t2, self._ones2, out=theta2)

        # --- pneumatics, the 8 chambers at once
        inv_V, s8, port, hi, pr, psi = w.c8
        dot(b, self._vol_from_b, out=inv_V)
        inv_V += self._v0
        np.divide(self._one, inv_V, out=inv_V)
        # the port a chamber is open to: supply where its spool side feeds it, else atmosphere
        np.matmul(spool, self._spool_to8, out=s8)
        np.greater(s8, 0.0, out=port)
        port *= self._p_feed
        port += self._p_atm
        # ISO 6358 with the laminar end: pr = p_low / p_high, x = (clip(pr, b, lam) − b)/(1 − b),
        # ψ = min(√(1 − x²), slope · (1 − pr))
        np.maximum(pc, port, out=hi)
        np.minimum(pc, port, out=pr)
        pr /= hi
        np.maximum(pr, self._vb, out=psi)
        np.minimum(psi, self._lam, out=psi)
        psi -= self._vb
        psi *= self._inv_1mvb
        np.multiply(psi, psi, out=psi)
        np.subtract(self._one, psi, out=psi)
        np.sqrt(psi, out=psi)
        np.subtract(self._one, pr, out=pr)
        pr *= self._lam_slope
        np.minimum(psi, pr, out=psi)
        # the step of pressure the flow can make, flow_k |s| p_high ψ / V; a step never carries
        # a chamber past the pressure of the port it is open to: dp = clip(port − p, ±reach)
        reach = np.abs(s8, out=s8)
        reach *= self._flow_k
        reach *= hi
        reach *= psi
        reach *= inv_V
        dp = np.subtract(port, pc, out=port)
        np.negative(reach, out=hi)
        np.maximum(dp, hi, out=dp)
        np.minimum(dp, reach, out=dp)
        # polytropic compression −n p (dV/dt) dt / V, then p ← max(p + dp − that, floor)
        compression = dot(b_dot, self._vol_rate, out=hi)
        compression *= pc
        compression *= inv_V
        pc += dp
        pc -= compression
        np.maximum(pc, self._p_floor, out=pc)

    def _theta2(self, b: np.ndarray) -> np.ndarray:
        return (b * b) @ self._ones2

    def _limit(self, b: np.ndarray, b_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bending-angle hard stop; the outward rate is removed (inelastic stop).

        The stroke is not checked separately: ``WristParams`` guarantees r·theta_max ≤ stroke.
        """
        theta = np.hypot(b[..., 0], b[..., 1])[..., None]
        over = theta > self._theta_max
        n = b / np.maximum(theta, 1e-300)
        b = np.where(over, n * self._theta_max, b)
        radial = np.sum(b_dot * n, axis=-1, keepdims=True)
        b_dot = np.where(over & (radial > 0), b_dot - radial * n, b_dot)
        return b, b_dot

    def force_loop(self, state: WristState, force_ref: np.ndarray) -> tuple[np.ndarray, WristState]:
        """Inner PI force loop with derivative feed-forward (Fig. 6), at the internal rate.

        Returns the valve commands in [-1, 1] and the state with the updated integrator; the
        integral is clamped so that its share of the command stays within ±1 (anti-windup).
        """
        w = _Work(state)
        force_ref = np.broadcast_to(np.asarray(force_ref, dtype=float), w.spool.shape)
        u = self._force_command(w, state.force_ref_prev, force_ref)
        return u.copy(), w.state(w.integral, force_ref)

    def _force_command(self, w: _Work, ref_prev: np.ndarray, force_ref: np.ndarray) -> np.ndarray:
        """:meth:`force_loop` on the work arrays: updates ``w.integral`` and returns the valve
        command (``w.u``, overwritten by the next call)."""
        err, u = w.err, w.u
        # err = F_ref − F, F of eq. (1) from the gauge pressures
        self._dot(w.pressure, self._force_w, out=err)
        err -= self._force_offset
        np.subtract(force_ref, err, out=err)
        # integral ← clip(integral + dt err, ±cap)
        np.multiply(err, self._dt, out=u)
        w.integral += u
        np.maximum(w.integral, -self._integral_cap, out=w.integral)
        np.minimum(w.integral, self._integral_cap, out=w.integral)
        # u = clip(kp err + ki integral + (kff / dt)(F_ref − F_ref_prev), ±1)
        err *= self._kp
        np.subtract(force_ref, ref_prev, out=u)
        u *= self._kff_dt
        err += u
        np.multiply(w.integral, self._ki, out=u)
        u += err
        np.maximum(u, -1.0, out=u)
        np.minimum(u, 1.0, out=u)
        return u

    def advance(
        self, state: WristState, command: np.ndarray, n_substeps: int, *, mode: str = "valve"
    ) -> WristState:
        """Run ``n_substeps`` internal steps with ``command`` held.

        ``mode="valve"``: command = spool commands in [-1, 1]. ``mode="force"``: command = force
        references (N) tracked by :meth:`force_loop`; the reference ramps linearly from the
        previous one over the control step, so its feed-forward sees a finite dF/dt.
        Non-finite command entries count as 0. The given state is not modified (see
        :meth:`advance_in_place` for the form that updates it).
        """
        work = _Work(state)  # copies of the state's arrays, updated in place below
        new = work.state(work.integral, np.array(np.broadcast_to(state.force_ref_prev, work.spool.shape), dtype=float))
        self.advance_in_place(new, command, n_substeps, mode=mode, work=work)
        if mode == "valve":  # the force loop's state stays the one given (not copies of it)
            return new.replace(force_integral=state.force_integral, force_ref_prev=state.force_ref_prev)
        return new

    def advance_in_place(
        self, state: WristState, command: np.ndarray, n_substeps: int, *, mode: str = "valve",
        work: _Work | None = None,
    ) -> None:
        """:meth:`advance` writing the new state into ``state``'s own arrays (the backends' hot
        path: no copies). Every field must be a writable, C-contiguous float64 array of the full
        shape (as :meth:`rest_state` makes them). ``work`` (internal) reuses a numpy work set."""
        if mode not in ("valve", "force"):
            raise ValueError(f"unknown mode {mode!r}; expected 'valve' or 'force'")
        force = mode == "force"
        if self._kernels is not None:
            self._advance_numba(state, command, int(n_substeps), force)
            return
        command = np.nan_to_num(np.asarray(command, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
        w = _Work(state, copy=False) if work is None else work
        command = np.broadcast_to(command, w.spool.shape)
        step = self._step
        if not force:
            command = np.minimum(np.maximum(command, -1.0), 1.0)
            for _ in range(n_substeps):
                step(w, command)
        else:
            start = np.array(state.force_ref_prev)
            ramp = (command - start) / n_substeps
            ref, new_ref = start, np.empty_like(w.spool)
            for k in range(1, n_substeps + 1):
                # the reference ramps from the last one: F_ref,k = start + k · ramp
                np.multiply(ramp, k, out=new_ref)
                new_ref += start
                step(w, self._force_command(w, ref, new_ref))
                ref, new_ref = new_ref, (np.empty_like(new_ref) if ref is start else ref)
            state.force_ref_prev[...] = ref

    # --- the numba engine ---------------------------------------------------------------
    def __getstate__(self) -> dict:
        # the kernels module does not pickle; it is imported again (from numba's cache) on load
        state = self.__dict__.copy()
        state.update(_kernels=None, _kernel_consts={}, _kernel_rows=None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.engine == "numba":
            self._kernels = _numba_kernels()

    def _kernel_constants(self, n: int) -> np.ndarray:
        """The per-env scalar constants of this simulator as rows for the kernel, in the
        columns of ``_wrist_kernels.CONST_NAMES`` then the 8 chamber volumes at X = 0: shape
        ``(n, k)`` with per-env params, ``(1, k)`` (shared by every row) without."""
        consts = self._kernel_consts.get(n)
        if consts is not None:
            return consts
        rows = n if _is_per_env(self.params) else 1
        p = self.params
        attrs = {"r": p.r, "L": p.L, "A_u": p.A_u, "A_l": p.A_l, "n_dt": np.asarray(p.polytropic_n) * self.dt}
        cols = [attrs[name] if name in attrs else getattr(self, "_" + name) for name in self._kernels.CONST_NAMES]
        cols = [np.broadcast_to(np.asarray(c, dtype=float).reshape(-1), (rows,)) for c in cols]
        v0 = np.broadcast_to(np.asarray(self._v0, dtype=float).reshape(-1, 8), (rows, 8))
        consts = np.ascontiguousarray(np.column_stack(cols + [v0]))
        if consts.shape[1] != self._kernels.N_CONSTS:
            raise RuntimeError("the wrist kernel's constant layout does not match the simulator")
        self._kernel_consts[n] = consts
        return consts

    def _advance_numba(self, state: WristState, command: np.ndarray, n_substeps: int, force: bool) -> None:
        cached = self._kernel_rows
        if cached is not None and cached[0] is state:  # the backends step the same state object
            _, n, consts, rows = cached
        else:
            n = state.b.size // 2
            rows = (state.b, state.b_dot, state.pressure, state.spool, state.force_integral, state.force_ref_prev)
            if state.b.ndim != 2:  # one env (or several batch axes): 2-D views of the same memory
                rows = tuple(a.reshape(n, -1) for a in rows)
            consts = self._kernel_constants(n)
            self._kernel_rows = (state, n, consts, rows)
        cmd = command if type(command) is np.ndarray else np.asarray(command, dtype=float)
        if cmd.shape != state.spool.shape or cmd.dtype != np.float64 or not cmd.flags.c_contiguous:
            cmd = np.array(np.broadcast_to(np.asarray(cmd, dtype=float), state.spool.shape))
        chunks = 1 if self.threads == 1 else parallel_chunks(n, self.threads)
        if chunks > 1:
            self._kernels.advance_rows_parallel(consts, *rows, cmd.reshape(n, 4), n_substeps, force, self.dt, P_ATM,
                                                _P_FLOOR, chunks)
        else:
            self._kernels.advance_rows(consts, *rows, cmd.reshape(n, 4), n_substeps, force, self.dt, P_ATM,
                                       _P_FLOOR)


def _numba_kernels():
    return load_kernels("cj_envs.models._wrist_kernels", "the wrist simulator")


class _Work:
    """The state arrays of one :meth:`WristSimulator.advance` call (copies, updated in place)
    and the scratch arrays of its internal steps, allocated once per call."""

    __slots__ = ("b", "b_dot", "pressure", "spool", "integral", "theta2", "t2", "t2b", "t4", "t4b", "col",
                 "col2", "c8", "err", "u")

    def __init__(self, state: WristState, *, copy: bool = True) -> None:
        shape = state.b.shape[:-1]
        if copy:
            self.b = np.array(state.b, dtype=float)
            self.b_dot = np.array(np.broadcast_to(state.b_dot, self.b.shape), dtype=float)
            self.pressure = np.array(np.broadcast_to(state.pressure, shape + (8,)), dtype=float)
            self.spool = np.array(np.broadcast_to(state.spool, shape + (4,)), dtype=float)
            self.integral = np.array(np.broadcast_to(state.force_integral, shape + (4,)), dtype=float)
        else:  # advance_in_place: the state's own arrays are the work arrays
            self.b, self.b_dot, self.pressure = state.b, state.b_dot, state.pressure
            self.spool, self.integral = state.spool, state.force_integral
        self.theta2 = (self.b * self.b) @ np.ones((2, 1))
        self.t2, self.t2b = np.empty(shape + (2,)), np.empty(shape + (2,))
        self.t4, self.t4b, self.err, self.u = (np.empty(shape + (4,)) for _ in range(4))
        self.col, self.col2 = np.empty(shape + (1,)), np.empty(shape + (1,))
        self.c8 = tuple(np.empty(shape + (8,)) for _ in range(6))

    def state(self, force_integral: np.ndarray, force_ref_prev: np.ndarray) -> WristState:
        return WristState(self.b, self.b_dot, self.pressure, self.spool, force_integral, force_ref_prev)


def _is_per_env(params: WristParams) -> bool:
    return any(np.ndim(getattr(params, f.name)) for f in dataclasses.fields(params))


def param_rows(params: WristParams, rows: np.ndarray | slice) -> WristParams:
    """The params of the envs ``rows`` out of per-env (stacked) params: fields of shape (n,)
    are indexed, scalars shared by every env stay scalars. Plain params are returned as they are."""
    if not _is_per_env(params):
        return params
    obj = object.__new__(type(params))
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        object.__setattr__(obj, f.name, v[rows] if np.ndim(v) else v)
    return obj
