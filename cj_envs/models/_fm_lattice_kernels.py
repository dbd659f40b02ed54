"""The lattice's quasi-static transition compiled with numba (``engine="numba"`` of
:func:`cj_envs.models.fm_lattice.step_batch` and of the lattice backends).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the numba engine is asked for (or ``engine="auto"`` finds numba installed).

It is a *mirror* of the numpy reference in :mod:`cj_envs.models.fm_lattice`, not a second
model: one lattice (row) at a time in scalar loops, every function named after the numpy
function whose formulas it evaluates in the same order —

* :func:`_crease` ← ``fm_lattice._crease`` (the span over one crease and its derivatives);
* :func:`_newton_joint` ← ``_newton_joints`` (the 1-D damped Newton of one melted joint);
* :func:`_tension_row` ← ``_tension_rows``; :func:`_kkt_row` ← ``_newton_kkt``;
  :func:`_search_row` ← ``_search_tension`` / ``_finish_search``;
* :func:`_displacement_row` ← ``_displacement_core`` (slack, stall, reach, warm and cold
  starts, the KKT fast path and the safeguarded fallback, branch by branch);
* :func:`_shape_row` ← ``_poses`` + ``_place`` + ``_shape_core`` (vertices and frames);
* :func:`step_rows` ← ``_step_core`` with the state handling of
  ``backends.lattice.AnalyticLatticeBatch.step`` (a lattice whose statics fails keeps its
  previous state) and ``_update_shape``.

``tests/test_lattice_numba.py`` runs both engines over random heater/tendon sequences with
randomized per-env params, both tendon modes and routings, successive melting, locks, stalls
and slack tendons, and requires them to agree to 1e-9: that test is what keeps the two the
same, so a change to the physics is made in both places and the test shows that it was.

Compiled kernels are cached on disk (numba's ``cache=True``): the first process compiles
(some seconds), later ones load the machine code.

Layout: ``consts`` ``(n, N_CONSTS)`` or ``(1, N_CONSTS)`` (shared by every row), the columns
``C_*`` below (:func:`cj_envs.models.fm_lattice.kernel_constants` builds it); every other array
has one row per lattice, C-contiguous, float64 unless it holds axes (int64) or flags (bool).
"""

from __future__ import annotations

import math

import numba
import numpy as np

# one row of per-lattice constants (LatticeParams fields)
CONST_NAMES = ("grid_pitch", "tendon_height", "joint_stiffness", "tendon_force_max", "silicone_memory",
               "T_ambient", "T_full", "T_melt", "T_solidify", "tau_heat", "tau_cool")
(C_A, C_H, C_K, C_FMAX, C_MEMORY, C_T_AMBIENT, C_T_FULL, C_T_MELT, C_T_SOLIDIFY, C_TAU_HEAT,
 C_TAU_COOL) = range(len(CONST_NAMES))
N_CONSTS = len(CONST_NAMES)

_RIGID_SPANS = 3.0  # fm_lattice._RIGID_SPANS: tendon spans inside one rigid piece
_FLAT_SPANS = 6.0  # N_EYELETS − 1: the flat tendon length in pitches
_BEND_TOL = 1e-9  # fm_lattice._BEND_TOL


@numba.njit(cache=True, error_model="numpy")
def _crease(th, omx, a, h, channel):  # pragma: no cover (compiled)
    """ℓ, ℓ', ℓ'' of the span over one crease at total angle ``th`` (``fm_lattice._crease``)."""
    if channel:
        return a - (h * omx) * th, 0.0 - h * omx, 0.0
    s = math.sin(th)
    c = math.cos(th)
    hh = h * h
    ha = (h * a) * omx
    ln = math.sqrt(a * a + 2.0 * hh * (1.0 - c) - 2.0 * ha * s)
    d1 = (hh * s - ha * c) / ln
    return ln, d1, (hh * c + ha * s - d1 * d1) / ln


@numba.njit(cache=True, error_model="numpy")
def _length(bends, q, omx, a, h, channel):  # pragma: no cover (compiled)
    """``fm_lattice._length`` of one row: the tendon length at the total angles bends + q."""
    l0 = _crease(bends[0] + q[0], omx[0], a, h, channel)[0]
    l1 = _crease(bends[1] + q[1], omx[1], a, h, channel)[0]
    l2 = _crease(bends[2] + q[2], omx[2], a, h, channel)[0]
    return l0 + l1 + l2 + _RIGID_SPANS * a


@numba.njit(cache=True, error_model="numpy")
def _armijo(un, u0, slope, gn, g0):  # pragma: no cover (compiled)
    return (un <= u0 + slope) or ((abs(un - u0) <= 1e-12 * max(1.0, abs(u0))) and (abs(gn) < abs(g0)))


@numba.njit(cache=True, error_model="numpy")
def _newton_joint(f, k, rest, b, omx, a, h, q, tol, max_iter, channel):  # pragma: no cover (compiled)
    """``_newton_joints`` for one joint: returns q, |φ'|, iterations, ℓ', ℓ''."""
    ln, d1, d2 = _crease(b + q, omx, a, h, channel)
    g = k * (q - rest) + f * d1
    iters = 0
    if abs(g) <= tol:
        return q, abs(g), iters, d1, d2
    for _ in range(max_iter):
        Hs = max(k + f * d2, 0.1 * k)
        dq = min(max(-g / Hs, -0.5), 0.5)
        u0 = 0.5 * k * (q - rest) ** 2 + f * ln
        slope = 1e-4 * g * dq
        qn = q + dq
        lnn, d1n, d2n = _crease(b + qn, omx, a, h, channel)
        un = 0.5 * k * (qn - rest) ** 2 + f * lnn
        gn = k * (qn - rest) + f * d1n
        ok = _armijo(un, u0, slope, gn, g)
        t = 0.5
        while not ok:
            qn = q + t * dq
            lnn, d1n, d2n = _crease(b + qn, omx, a, h, channel)
            un = 0.5 * k * (qn - rest) ** 2 + f * lnn
            gn = k * (qn - rest) + f * d1n
            ok = _armijo(un, u0, t * slope, gn, g)
            if ok:
                break
            t *= 0.5
            if t < 1e-10:  # stalled: reported through |φ'| > tol
                break
        if not ok:
            break
        q, ln, d1, d2, g = qn, lnn, d1n, d2n, gn
        iters += 1
        if abs(g) <= tol:
            break
    return q, abs(g), iters, d1, d2


@numba.njit(cache=True, error_model="numpy")
def _tension_row(on, omx, bends, rest, q, f, k, a, h, tol, max_iter, channel, d1, d2):  # pragma: no cover
    """``_tension_rows`` of one row at tension f: ``q`` (3,) is updated in place, ℓ' and ℓ''
    written into ``d1``, ``d2``; returns (|∇U|∞, iterations, tendon length)."""
    res = 0.0
    it = 0
    for j in range(3):
        if on[j]:
            qj, gj, ij, d1j, d2j = _newton_joint(f, k, rest[j], bends[j], omx[j], a, h, q[j], tol, max_iter,
                                                 channel)
            q[j] = qj
            res = max(res, gj)
            it = max(it, ij)
            d1[j], d2[j] = d1j, d2j
        else:
            d1[j], d2[j] = 0.0, 0.0
    return res, it, _length(bends, q, omx, a, h, channel)


@numba.njit(cache=True, error_model="numpy")
def _kkt_row(on, omx, bends, rest, q0, f0, Lf, k, a, h, tol, length_tol, max_iter, f_stop, channel,
             q_out):  # pragma: no cover (compiled)
    """``_newton_kkt`` of one row: returns (status, f, |∂U/∂q|∞, |L − L_free|, iterations, L)
    and writes the angles into ``q_out`` (the warm start where status is 0)."""
    q = q0.copy()
    q_out[:] = q0
    fv = f0
    ln = np.empty(3)
    d1 = np.empty(3)
    d2 = np.empty(3)
    r1 = np.empty(3)
    H = np.empty(3)
    dq = np.empty(3)
    Lc = _RIGID_SPANS * a
    for it in range(max_iter + 1):
        for j in range(3):
            ln[j], d1[j], d2[j] = _crease(bends[j] + q[j], omx[j], a, h, channel)
        L = ln[0] + ln[1] + ln[2] + Lc
        res = 0.0
        for j in range(3):
            onf = 1.0 if on[j] else 0.0
            r1[j] = (k * (q[j] - rest[j]) + fv * d1[j]) * onf
            H[j] = k + fv * d2[j]
            res = max(res, abs(r1[j]))
        r2 = L - Lf
        if res <= tol and abs(r2) <= length_tol:
            h_min = np.inf
            for j in range(3):
                if on[j]:
                    h_min = min(h_min, H[j])
            if fv > 0.0 and h_min > 0.0:
                q_out[:] = q
                return 1, fv, res, abs(r2), it, L
            return 0, f0, 0.0, 0.0, 0, 0.0
        if it == max_iter:
            break
        s_rg = 0.0
        s_gg = 0.0
        for j in range(3):
            g = d1[j] if on[j] else 0.0
            hs = H[j] if on[j] else 1.0
            gh = g / hs
            s_rg += r1[j] * gh
            s_gg += g * gh
        df = (r2 - s_rg) / s_gg
        step = 0.0
        for j in range(3):
            g = d1[j] if on[j] else 0.0
            hs = H[j] if on[j] else 1.0
            dq[j] = -(r1[j] + g * df) / hs
            step = max(step, abs(dq[j]))
        scale = min(1.0, 0.3 / (step if step > 0.0 else 1.0))  # rad; keep the steps local
        fn = fv + scale * df
        for j in range(3):
            q[j] = q[j] + scale * dq[j]
        if not (math.isfinite(fn) and math.isfinite(q[0] + q[1] + q[2])):
            break
        if fn > f_stop:
            q_out[:] = q
            L = _length(bends, q, omx, a, h, channel)
            return 2, fn, np.inf, abs(L - Lf), it + 1, L
        fv = fn
    return 0, f0, 0.0, 0.0, 0, 0.0


@numba.njit(cache=True, error_model="numpy")
def _put(e, angles, tension, length, residual, length_residual, iterations, converged, saturated,
         o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat):  # pragma: no cover
    """``_Results.put`` of row e."""
    for j in range(3):
        o_angles[e, j] = angles[j]
    o_tension[e] = tension
    o_length[e] = length
    o_residual[e] = residual
    o_lres[e] = length_residual
    o_iters[e] = iterations
    o_conv[e] = converged
    o_sat[e] = saturated


@numba.njit(cache=True, error_model="numpy")
def _search_row(e, on, omx, bends, rest, q0, f0, Lf, fmax, k, a, h, tol, length_tol, max_iter, channel,
                o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat):  # pragma: no cover
    """``_search_tension`` of one row (the fallback of the displacement solve)."""
    f = f0
    lo, hi = 0.0, np.inf
    q = q0.copy()
    qf = np.empty(3)
    d1 = np.empty(3)
    d2 = np.empty(3)
    iters = 0
    for _ in range(max_iter):
        qf[:] = q
        res, it, L = _tension_row(on, omx, bends, rest, qf, f, k, a, h, tol, 100, channel, d1, d2)
        iters += it
        err = L - Lf
        if abs(err) <= length_tol:
            _put(e, qf, f, L, res, abs(err), iters, res <= tol, False,
                 o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
            return
        if err > 0:
            lo = f
            q[:] = qf  # the next solve starts from the taut side
            if f >= fmax:
                _put(e, qf, fmax, L, res, err, iters, res <= tol, True,
                     o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
                return
        else:
            hi = f
        slope = 0.0  # dL/df, mm/N
        for j in range(3):
            if on[j]:
                slope -= d1[j] ** 2 / (k + f * d2[j])
        fn = f - err / slope if slope < 0 else np.nan
        upper = min(hi, fmax)
        if not (math.isfinite(fn) and lo < fn and fn < upper):
            fn = 0.5 * (lo + upper) if math.isfinite(hi) else min(max(2.0 * f, 1e-3), fmax)
        if math.isinf(hi) and fn >= fmax:
            fn = fmax
        if fn == f:
            break
        f = fn
    # stuck or out of iterations (``_finish_search``)
    qf[:] = q
    res, it, L = _tension_row(on, omx, bends, rest, qf, f, k, a, h, tol, 100, channel, d1, d2)
    _put(e, qf, f, L, res, abs(L - Lf), iters + it, False, False,
         o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)


@numba.njit(cache=True, error_model="numpy")
def _solve_row(e, mode_tension, channel, ax, ra, rb, angles0, tension0, cmd, ck, tol, length_tol, max_iter,
               o_angles, o_tension, o_length, o_slack, o_sat, o_conv, o_residual, o_lres,
               o_iters):  # pragma: no cover (compiled)
    """The statics of row e (``fm_lattice._solve_rows`` → ``_problem`` and ``_displacement_core``
    or ``_tension_core``), warm-started from its angles and tension; results into the ``o_*``."""
    a, h, k = ck[C_A], ck[C_H], ck[C_K]
    on = np.empty(3, dtype=np.bool_)
    omx = np.empty(3)
    rest = np.empty(3)
    q = np.empty(3)
    bends = np.empty(3)
    for j in range(3):
        on[j] = ax[j] > 0
        rest[j] = -ck[C_MEMORY] * rb[j] if (on[j] and ax[j] == ra[j]) else 0.0
        q[j] = angles0[j] if on[j] else 0.0
        # the x component of the flat-sheet axis: (1, 1, 0)/√2, (−1, 1, 0)/√2, (1, 0, 0)
        a_flat = ax[j] if on[j] else ra[j]
        omx[j] = 0.0 if a_flat == 0 else (1.0 / math.sqrt(2.0) if a_flat == 1 else
                                          (-1.0 / math.sqrt(2.0) if a_flat == 2 else 1.0))
        bends[j] = rb[j]
    d1 = np.empty(3)
    d2 = np.empty(3)
    if mode_tension:
        f = cmd
        res, it, L = _tension_row(on, omx, bends, rest, q, f, k, a, h, tol, max_iter, channel, d1, d2)
        _put(e, q, f, L, res, 0.0, it, res <= tol, False,
             o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
        o_slack[e] = f == 0.0
        return
    fm = ck[C_FMAX]
    Lf = _FLAT_SPANS * a - cmd
    L_rest = _length(bends, rest, omx, a, h, channel)
    _put(e, rest, 0.0, L_rest, 0.0, 0.0, 0, True, False,
         o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
    slack = L_rest <= Lf + length_tol
    o_slack[e] = slack
    if slack:
        return
    if not (on[0] or on[1] or on[2]):  # all solid and the tendon is taut: the actuator stalls at once
        o_tension[e] = fm
        o_sat[e] = True
        o_lres[e] = L_rest - Lf
        return
    t0 = tension0 if tension0 > 0.0 else np.nan
    known = math.isfinite(t0)
    qs = np.empty(3)
    before = known and t0 >= fm  # stalled before: still short?
    if not channel:
        # beyond the tendon's geometric reach (every melted crease at its shortest span)
        L_reach = _RIGID_SPANS * a
        for j in range(3):
            if on[j]:
                L_reach += math.sqrt(a * a + 2.0 * h * h - 2.0 * h * math.sqrt(h * h + (a * omx[j]) ** 2))
            else:
                L_reach += _crease(bends[j] + q[j], omx[j], a, h, channel)[0]
        before = before or Lf < L_reach - length_tol
    if before:
        qs[:] = q
        res, it, L = _tension_row(on, omx, bends, rest, qs, fm, k, a, h, tol, 100, channel, d1, d2)
        if L > Lf + length_tol:
            _put(e, qs, fm, L, res, L - Lf, it, res <= tol, True,
                 o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
            return
    warm = known and t0 > 0.0 and t0 < fm
    if warm:
        f = t0
    else:
        # linearisation at the warm start: q = rest − f K⁻¹g, L(q) ≈ L0 + gᵀ(q − q0) = L_free
        L0 = _RIGID_SPANS * a
        gk = 0.0
        gdq = 0.0
        for j in range(3):
            l0, g0, _ = _crease(bends[j] + q[j], omx[j], a, h, channel)
            g0 = g0 if on[j] else 0.0
            L0 += l0
            gk += g0 * g0
            gdq += g0 * (rest[j] - q[j])
        gk = gk / k
        f_lin = (L0 + gdq - Lf) / gk if gk > 0.0 else fm
        f = min(max(f_lin, 1e-3), fm)
    qk = np.empty(3)
    status, fk, rk, lk, itk, Lk = _kkt_row(on, omx, bends, rest, q, f, Lf, k, a, h, tol, length_tol,
                                           min(max_iter, 15), 1.5 * fm, channel, qk)
    if status > 0:
        if fk <= fm:
            _put(e, qk, fk, Lk, rk, lk, itk, True, False,
                 o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
            return
        # more than the stall force is needed (or Newton ran off above it)
        qs[:] = qk
        res, it, L = _tension_row(on, omx, bends, rest, qs, fm, k, a, h, tol, 100, channel, d1, d2)
        if L > Lf + length_tol:
            _put(e, qs, fm, L, res, L - Lf, itk + it, res <= tol, True,
                 o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
            return
        f = fk
    _search_row(e, on, omx, bends, rest, q, f, Lf, fm, k, a, h, tol, length_tol, max_iter, channel,
                o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def solve_rows(mode_tension, channel, consts, axes, ref_axes, ref_bends, angles, tension, cmd, tol, length_tol,
               max_iter, o_angles, o_tension, o_length, o_slack, o_sat, o_conv, o_residual, o_lres,
               o_iters):  # pragma: no cover (compiled)
    """``fm_lattice._solve_rows`` for every row (``prange``: rows are independent)."""
    n = axes.shape[0]
    per_row = consts.shape[0] == n
    for e in numba.prange(n):
        ck = consts[e] if per_row else consts[0]
        _solve_row(e, mode_tension, channel, axes[e], ref_axes[e], ref_bends[e], angles[e], tension[e], cmd[e],
                   ck, tol, length_tol, max_iter, o_angles, o_tension, o_length, o_slack, o_sat, o_conv,
                   o_residual, o_lres, o_iters)


# ----------------------------------------------------------------------------------------------
# kinematics

@numba.njit(cache=True, error_model="numpy")
def _shape_row(e, A, th, a, W, W2, U1, U2, levels, unit_grid, unit_frames, verts, frames):  # pragma: no cover
    """``_shape_core`` of row e without eyelets: vertices (21, 3) and frames (4, 4, 4) of the
    flat-sheet axes ``A`` (3,) at total angles ``th`` (3,)."""
    Rl = np.empty((4, 3, 3))
    pl = np.empty((4, 3))
    R = np.empty((3, 3))
    p = np.empty(3)
    for r in range(3):
        for c in range(3):
            Rl[0, r, c] = 1.0 if r == c else 0.0
        pl[0, r] = 0.0
    for i in range(3):
        ai = A[i]
        s = math.sin(th[i])
        c1 = 1.0 - math.cos(th[i])
        for r in range(3):
            for c in range(3):
                R[r, c] = (1.0 if r == c else 0.0) + s * W[ai, r, c] + c1 * W2[ai, r, c]
            p[r] = (s * U1[ai, i, r] + c1 * U2[ai, i, r]) * -a
        if i == 0:
            for r in range(3):
                for c in range(3):
                    Rl[1, r, c] = R[r, c]
                pl[1, r] = p[r]
        else:
            for r in range(3):
                acc = 0.0
                for c in range(3):
                    # Rl[i] @ R (matmul: sum over the inner index in order)
                    Rl[i + 1, r, c] = Rl[i, r, 0] * R[0, c] + Rl[i, r, 1] * R[1, c] + Rl[i, r, 2] * R[2, c]
                    acc += Rl[i, r, c] * p[c]
                pl[i + 1, r] = acc + pl[i, r]
    code = A[0] * 16 + A[1] * 4 + A[2]
    for v in range(levels.shape[1]):
        lev = levels[code, v]
        x = unit_grid[v, 0] * a
        y = unit_grid[v, 1] * a
        for r in range(3):
            verts[e, v, r] = Rl[lev, r, 0] * x + Rl[lev, r, 1] * y + pl[lev, r]
    for j in range(4):
        ox = unit_frames[j, 0] * a
        oy = unit_frames[j, 1] * a
        for r in range(4):
            for c in range(4):
                frames[e, j, r, c] = 0.0
        for r in range(3):
            for c in range(3):
                frames[e, j, r, c] = Rl[j, r, c]
            frames[e, j, r, 3] = Rl[j, r, 0] * ox + Rl[j, r, 1] * oy + pl[j, r]
        frames[e, j, 3, 3] = 1.0


@numba.njit(cache=True, error_model="numpy")
def _combine_row(e, axes, angles, ref_axes, ref_bends, A, theta):  # pragma: no cover (compiled)
    """``fm_lattice._combine`` of row e into ``A``, ``theta``; True where they changed."""
    changed = False
    for j in range(3):
        on = axes[e, j] > 0
        aj = axes[e, j] if on else ref_axes[e, j]
        tj = ref_bends[e, j] + (angles[e, j] if on else 0.0)
        if aj != A[e, j] or tj != theta[e, j]:
            changed = True
        A[e, j] = aj
        theta[e, j] = tj
    return changed


@numba.njit(cache=True, error_model="numpy", parallel=True)
def update_shapes(consts, axes, angles, ref_axes, ref_bends, A, theta, verts, frames, W, W2, U1, U2, levels,
                  unit_grid, unit_frames):  # pragma: no cover (compiled)
    """``AnalyticLatticeBatch._update_shape``: the shapes of the rows whose flat-sheet axes or
    total angles changed (NaN in ``theta`` forces a row)."""
    n = axes.shape[0]
    per_row = consts.shape[0] == n
    for e in numba.prange(n):
        if _combine_row(e, axes, angles, ref_axes, ref_bends, A, theta):
            a = consts[e, C_A] if per_row else consts[0, C_A]
            _shape_row(e, A[e], theta[e], a, W, W2, U1, U2, levels, unit_grid, unit_frames, verts, frames)


# ----------------------------------------------------------------------------------------------
# the transition


@numba.njit(cache=True, error_model="numpy", parallel=True)
def step_rows(heaters, cmd, dt, mode_tension, channel, consts, tol, length_tol, max_iter,
              temperature, melted, axes, angles, ref_axes, ref_bends, tension, command,
              st_angles, st_tension, st_length, st_slack, st_sat, st_conv, st_residual, st_lres, st_iters,
              displacement, saturated, converged,
              A, theta, verts, frames, W, W2, U1, U2, levels, unit_grid, unit_frames):  # pragma: no cover
    """One ``dt`` of every lattice, in place: ``_step_core`` (heaters → phase → commits →
    axes → statics, reused where its inputs did not change) and ``AnalyticLatticeBatch.step``
    (a lattice whose statics fails keeps its state; the statics fields ``st_*`` hold the
    last solve) then the shapes. ``command`` holds the last tendon commands (NaN: solve
    afresh); ``displacement``, ``saturated``, ``converged`` are the backend's queries;
    ``tol``, ``length_tol``, ``max_iter`` those of ``_solve_rows`` (1e-9 N·mm, 1e-8 mm, 60
    in displacement mode and 100 in tension mode there)."""
    n = axes.shape[0]
    per_row = consts.shape[0] == n
    for e in numba.prange(n):
        ck = consts[e] if per_row else consts[0]
        # heater zones (``_heater_core``)
        T_new = np.empty(6)
        m_new = np.empty(6, dtype=np.bool_)
        Ta, Tf = ck[C_T_AMBIENT], ck[C_T_FULL]
        for z in range(6):
            target = Ta + heaters[e, z] * (Tf - Ta)
            tau = ck[C_TAU_HEAT] if target > temperature[e, z] else ck[C_TAU_COOL]
            T_new[z] = target + (temperature[e, z] - target) * math.exp(-dt / tau)
            m_new[z] = T_new[z] >= ck[C_T_MELT] or (melted[e, z] and T_new[z] > ck[C_T_SOLIDIFY])
        # commits (``_solidify_core``) and the new axes (locked segments solid)
        ra = np.empty(3, dtype=np.int64)
        rb = np.empty(3)
        ang = np.empty(3)
        ax = np.empty(3, dtype=np.int64)
        any_commit = False
        same_axes = True
        for j in range(3):
            raw = (1 if m_new[2 * j] else 0) + 2 * (1 if m_new[2 * j + 1] else 0)
            ra[j], rb[j], ang[j] = ref_axes[e, j], ref_bends[e, j], angles[e, j]
            if axes[e, j] > 0 and raw != axes[e, j]:
                any_commit = True
                total = rb[j] + ang[j]
                if abs(total) >= _BEND_TOL:
                    ra[j], rb[j] = axes[e, j], total
                else:
                    ra[j], rb[j] = 0, 0.0
                ang[j] = 0.0
            ax[j] = 0 if (ra[j] > 0 and raw != ra[j]) else raw
            same_axes = same_axes and ax[j] == axes[e, j]
        if same_axes and cmd[e] == command[e] and st_conv[e] and not any_commit:
            st_iters[e] = 0  # the last solution is the equilibrium
        else:
            _solve_row(e, mode_tension, channel, ax, ra, rb, ang, tension[e], cmd[e], ck, tol, length_tol,
                       max_iter, st_angles, st_tension, st_length, st_slack, st_sat, st_conv,
                       st_residual, st_lres, st_iters)
        command[e] = cmd[e]
        converged[e] = st_conv[e]
        if st_conv[e]:
            for z in range(6):
                temperature[e, z] = T_new[z]
                melted[e, z] = m_new[z]
            for j in range(3):
                axes[e, j], angles[e, j] = ax[j], st_angles[e, j]
                ref_axes[e, j], ref_bends[e, j] = ra[j], rb[j]
            tension[e] = st_tension[e]
            displacement[e] = _FLAT_SPANS * ck[C_A] - st_length[e]
            saturated[e] = st_sat[e]
        if _combine_row(e, axes, angles, ref_axes, ref_bends, A, theta):
            _shape_row(e, A[e], theta[e], ck[C_A], W, W2, U1, U2, levels, unit_grid, unit_frames, verts, frames)
