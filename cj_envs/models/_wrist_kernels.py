"""The wrist simulator's control step compiled with numba (``WristSimulator(engine="numba")``).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the numba engine is asked for (or ``engine="auto"`` finds numba installed).

:func:`advance_rows` runs the ``n_substeps`` internal steps of one control step for every env of
a batch, in place, in scalar loops; :func:`advance_rows_parallel` does the same with the envs
split over numba's threads (the simulator uses it for large batches, see
``WristSimulator.PARALLEL_MIN_ROWS``). It is a *mirror* of the numpy reference implementation, not
a second model: :func:`_substep` evaluates, line group by line group, the formulas of
``WristSimulator._step`` (the comments name the same groups), :func:`_force_command` those of
``WristSimulator._force_command``, and :func:`advance_rows` the command handling of
``WristSimulator.advance``; the constants are the simulator's own, folded per env into one row
by ``WristSimulator._kernel_constants``. ``tests/test_wrist_numba.py`` runs both engines over
random command sequences with stacked randomized params, valve and force modes and hard stops,
and requires them to agree to 1e-9: that test is what keeps the two the same, so a change to
the physics is made in both places and the test shows that it was.

Compiled kernels are cached on disk (numba's ``cache=True``, in ``__pycache__`` beside this file
or numba's user cache dir when that is read-only): the first process compiles (a few seconds),
later ones load the machine code (well under a second).

Layout of the arguments (every array C-contiguous float64, one row per env):

* ``consts`` ``(n, N_CONSTS)``: the columns ``K_*`` below;
* ``b``, ``b_dot`` ``(n, 2)``; ``pressure`` ``(n, 8)`` (absolute, upper 1–4 then lower 1–4);
  ``spool``, ``integral``, ``ref_prev`` ``(n, 4)`` — the fields of ``WristState``, updated in place;
* ``command`` ``(n, 4)``: spool commands (valve mode) or force references in N (force mode), as
  given (non-finite entries count as 0, valve commands are clipped to [-1, 1] here).
"""

from __future__ import annotations

import math

import numba
import numpy as np

# one row of per-env constants: the WristSimulator attribute each column holds
CONST_NAMES = (
    "r", "L", "EwIw", "E_base", "v_keep", "v_gain", "coulomb", "two_mu", "theta_max", "theta_max2",
    "spool_alpha", "p_feed", "A_u", "A_l", "flow_k", "vb", "lam", "inv_1mvb", "lam_slope", "n_dt",
    "kp", "ki", "kff_dt", "integral_cap", "force_offset",
)
(K_R, K_L, K_EWIW, K_E_BASE, K_V_KEEP, K_V_GAIN, K_COULOMB, K_TWO_MU, K_THETA_MAX, K_THETA_MAX2,
 K_SPOOL_ALPHA, K_P_FEED, K_A_U, K_A_L, K_FLOW_K, K_VB, K_LAM, K_INV_1MVB, K_LAM_SLOPE, K_N_DT,
 K_KP, K_KI, K_KFF_DT, K_INTEGRAL_CAP, K_FORCE_OFFSET) = range(len(CONST_NAMES))
K_V0 = len(CONST_NAMES)  # then the 8 chamber volumes at X = 0 (dead volume + A·stroke)
N_CONSTS = K_V0 + 8


@numba.njit(cache=True, error_model="numpy")
def _force_command(k, e, pressure, integral, ref_prev, ref, u, dt):  # pragma: no cover (compiled)
    """``WristSimulator._force_command`` for env (row) ``e``: PI on F_ref − F with feed-forward;
    writes the valve commands into ``u`` and updates ``integral``. (Rows are indexed, not sliced:
    a view per call costs more than the arithmetic.)"""
    cap = k[K_INTEGRAL_CAP]
    for j in range(4):
        # err = F_ref − F, F of eq. (1) from the gauge pressures
        err = ref[j] - (k[K_A_U] * pressure[e, j] - k[K_A_L] * pressure[e, 4 + j] - k[K_FORCE_OFFSET])
        # integral ← clip(integral + dt err, ±cap)
        integral[e, j] = min(max(integral[e, j] + err * dt, -cap), cap)
        # u = clip(kp err + ki integral + (kff / dt)(F_ref − F_ref_prev), ±1)
        raw = integral[e, j] * k[K_KI] + (err * k[K_KP] + (ref[j] - ref_prev[e, j]) * k[K_KFF_DT])
        u[j] = min(max(raw, -1.0), 1.0)


@numba.njit(cache=True, error_model="numpy")
def _substep(k, e, b, b_dot, pressure, spool, u, dt, p_atm, p_floor):  # pragma: no cover (compiled)
    """``WristSimulator._step`` for env (row) ``e``: one internal step with spool commands ``u``."""
    r = k[K_R]
    # spool lag: s ← s + α (u − s)
    for j in range(4):
        spool[e, j] += (u[j] - spool[e, j]) * k[K_SPOOL_ALPHA]

    # --- mechanics on the bending vector; len_i = L + X_i, X = r·(−bx, −by, bx, by); inv_i = E_wI_w / len_i
    bx, by = b[e, 0], b[e, 1]
    theta2 = bx * bx + by * by
    len0, len1, len2, len3 = k[K_L] + -r * bx, k[K_L] + -r * by, k[K_L] + r * bx, k[K_L] + r * by
    inv0, inv1, inv2, inv3 = k[K_EWIW] / len0, k[K_EWIW] / len1, k[K_EWIW] / len2, k[K_EWIW] / len3
    # ∂E/∂b = (E_s I_s / L + Σ inv) b − ½ θ² r B_UNITᵀ (inv / len)
    stiff = (inv0 + inv1 + inv2 + inv3) + k[K_E_BASE]
    half_r = 0.5 * r
    grad_x = stiff * bx - (inv2 / len2 - inv0 / len0) * half_r * theta2
    grad_y = stiff * by - (inv3 / len3 - inv1 / len1) * half_r * theta2
    # free rate v = v_keep ḃ + v_gain (Bᵀ F_pneu − ∂E/∂b) (viscous term implicit);
    # Bᵀ F_pneu = r (F3 − F1, F4 − F2) with F = A_u p_u − A_l p_l (the gauge offset cancels)
    a_u, a_l = k[K_A_U], k[K_A_L]
    gen_x = r * ((a_u * pressure[e, 2] - a_l * pressure[e, 6]) - (a_u * pressure[e, 0] - a_l * pressure[e, 4]))
    gen_y = r * ((a_u * pressure[e, 3] - a_l * pressure[e, 7]) - (a_u * pressure[e, 1] - a_l * pressure[e, 5]))
    vx = b_dot[e, 0] * k[K_V_KEEP] + (gen_x - grad_x) * k[K_V_GAIN]
    vy = b_dot[e, 1] * k[K_V_KEEP] + (gen_y - grad_y) * k[K_V_GAIN]
    # implicit Coulomb friction per axis, v_stop = coulomb · e^{2 μ θ}: ḃ = v − clip(v, −v_stop, v_stop)
    v_stop = math.exp(math.sqrt(theta2) * k[K_TWO_MU]) * k[K_COULOMB]
    vx -= min(max(vx, -v_stop), v_stop)
    vy -= min(max(vy, -v_stop), v_stop)
    # b ← b + dt ḃ, then the bending-angle hard stop (``WristSimulator._limit``): the outward rate is removed
    bx += vx * dt
    by += vy * dt
    if bx * bx + by * by > k[K_THETA_MAX2]:
        theta = math.hypot(bx, by)
        if theta > k[K_THETA_MAX]:
            nx, ny = bx / theta, by / theta
            bx, by = nx * k[K_THETA_MAX], ny * k[K_THETA_MAX]
            radial = vx * nx + vy * ny
            if radial > 0.0:
                vx -= radial * nx
                vy -= radial * ny
    b[e, 0], b[e, 1], b_dot[e, 0], b_dot[e, 1] = bx, by, vx, vy

    # --- pneumatics, the 8 chambers: upper c = j (volume grows with X_j), lower c = 4 + j (shrinks)
    for c in range(8):
        j = c % 4
        if c < 4:
            area = a_u
            spool_side = spool[e, j]
        else:
            area = -a_l
            spool_side = -spool[e, j]
        unit = 1.0 if j >= 2 else -1.0  # X_j = unit · r · b_axis
        axis = j % 2
        x_j = unit * r * (bx if axis == 0 else by)
        x_dot_j = unit * r * (vx if axis == 0 else vy)
        inv_v = 1.0 / (area * x_j + k[K_V0 + c])
        # the port a chamber is open to: supply where its spool side feeds it, else atmosphere
        port = k[K_P_FEED] + p_atm if spool_side > 0.0 else p_atm
        # ISO 6358 with the laminar end: pr = p_low / p_high, x = (clip(pr, b, lam) − b)/(1 − b),
        # ψ = min(√(1 − x²), slope · (1 − pr))
        pc = pressure[e, c]
        hi = max(pc, port)
        pr = min(pc, port) / hi
        x = (min(max(pr, k[K_VB]), k[K_LAM]) - k[K_VB]) * k[K_INV_1MVB]
        psi = min(math.sqrt(1.0 - x * x), (1.0 - pr) * k[K_LAM_SLOPE])
        # the step of pressure the flow can make, flow_k |s| p_high ψ / V; a step never carries
        # a chamber past the pressure of the port it is open to: dp = clip(port − p, ±reach)
        reach = abs(spool_side) * k[K_FLOW_K] * hi * psi * inv_v
        dp = min(max(port - pc, -reach), reach)
        # polytropic compression −n p (dV/dt) dt / V, then p ← max(p + dp − that, floor)
        compression = area * x_dot_j * k[K_N_DT] * pc * inv_v
        pressure[e, c] = max(pc + dp - compression, p_floor)


@numba.njit(cache=True, error_model="numpy")
def _advance_range(lo, hi, consts, b, b_dot, pressure, spool, integral, ref_prev, command, n_substeps, force_mode,
                   dt, p_atm, p_floor):  # pragma: no cover (compiled)
    """``WristSimulator.advance`` in place for the rows ``lo … hi − 1``: ``n_substeps`` internal
    steps with the command held (valve mode) or the force reference ramped from ``ref_prev``
    (force mode). Each row is computed on its own, so any split of the rows gives the same bits."""
    per_env = consts.shape[0] == b.shape[0]
    u = np.empty(4)
    start = np.empty(4)
    ramp = np.empty(4)
    ref = np.empty(4)
    for e in range(lo, hi):
        k = consts[e] if per_env else consts[0]
        if not force_mode:
            for j in range(4):
                c = command[e, j]
                u[j] = min(max(c, -1.0), 1.0) if math.isfinite(c) else 0.0
            for _ in range(n_substeps):
                _substep(k, e, b, b_dot, pressure, spool, u, dt, p_atm, p_floor)
            continue
        # the reference ramps from the last one: F_ref,k = start + k · ramp
        for j in range(4):
            c = command[e, j]
            start[j] = ref_prev[e, j]
            ramp[j] = ((c if math.isfinite(c) else 0.0) - start[j]) / n_substeps
        for step in range(1, n_substeps + 1):
            for j in range(4):
                ref[j] = ramp[j] * step + start[j]
            _force_command(k, e, pressure, integral, ref_prev, ref, u, dt)
            for j in range(4):
                ref_prev[e, j] = ref[j]
            _substep(k, e, b, b_dot, pressure, spool, u, dt, p_atm, p_floor)


@numba.njit(cache=True, error_model="numpy")
def advance_rows(consts, b, b_dot, pressure, spool, integral, ref_prev, command, n_substeps, force_mode,
                 dt, p_atm, p_floor):  # pragma: no cover (compiled)
    """``WristSimulator.advance`` in place for every row, on the calling thread."""
    _advance_range(0, b.shape[0], consts, b, b_dot, pressure, spool, integral, ref_prev, command, n_substeps,
                   force_mode, dt, p_atm, p_floor)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def advance_rows_parallel(consts, b, b_dot, pressure, spool, integral, ref_prev, command, n_substeps, force_mode,
                          dt, p_atm, p_floor, n_chunks):  # pragma: no cover (compiled)
    """:func:`advance_rows` with the rows split into ``n_chunks`` contiguous chunks run on
    numba's threads (``numba.set_num_threads``; the rows are independent, so the result is that
    of :func:`advance_rows` bit for bit)."""
    n = b.shape[0]
    for c in numba.prange(n_chunks):
        _advance_range(c * n // n_chunks, (c + 1) * n // n_chunks, consts, b, b_dot, pressure, spool, integral,
                       ref_prev, command, n_substeps, force_mode, dt, p_atm, p_floor)
