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


# per-row workspace (no allocation per row: a small array costs ~0.1 µs, the row's work ~1 µs):
# rows of ``w`` (float, 6 columns; 3-vectors use the first 3) and of ``wi`` (int64, 3 columns)
(W_ON, W_OMX, W_BENDS, W_REST, W_Q, W_D1, W_D2, W_QS, W_QK, W_KQ, W_LN, W_R1, W_H, W_DQ, W_SQ, W_SQF, W_T, W_M,
 W_RB, W_ANG) = range(20)
N_W = 20
I_AX, I_RA = 0, 1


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
def _length(w, iq, a, h, channel):  # pragma: no cover (compiled)
    """``fm_lattice._length`` of one row: the tendon length at the total angles bends + w[iq]."""
    l0 = _crease(w[W_BENDS, 0] + w[iq, 0], w[W_OMX, 0], a, h, channel)[0]
    l1 = _crease(w[W_BENDS, 1] + w[iq, 1], w[W_OMX, 1], a, h, channel)[0]
    l2 = _crease(w[W_BENDS, 2] + w[iq, 2], w[W_OMX, 2], a, h, channel)[0]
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
def _tension_row(w, iq, f, k, a, h, tol, max_iter, channel):  # pragma: no cover (compiled)
    """``_tension_rows`` of one row at tension f from the angles ``w[iq]`` (updated in place);
    ℓ' and ℓ'' into ``w[W_D1]``, ``w[W_D2]``; returns (|∇U|∞, iterations, tendon length)."""
    res = 0.0
    it = 0
    for j in range(3):
        if w[W_ON, j] != 0.0:
            qj, gj, ij, d1j, d2j = _newton_joint(f, k, w[W_REST, j], w[W_BENDS, j], w[W_OMX, j], a, h, w[iq, j], tol,
                                                 max_iter, channel)
            w[iq, j] = qj
            res = max(res, gj)
            it = max(it, ij)
            w[W_D1, j], w[W_D2, j] = d1j, d2j
        else:
            w[W_D1, j], w[W_D2, j] = 0.0, 0.0
    return res, it, _length(w, iq, a, h, channel)


@numba.njit(cache=True, error_model="numpy")
def _kkt_row(w, f0, Lf, k, a, h, tol, length_tol, max_iter, f_stop, channel):  # pragma: no cover (compiled)
    """``_newton_kkt`` of one row from the warm start ``w[W_Q]``: returns (status, f,
    |∂U/∂q|∞, |L − L_free|, iterations, L); the angles into ``w[W_QK]`` (the warm start where
    status is 0)."""
    for j in range(3):
        w[W_KQ, j] = w[W_Q, j]
        w[W_QK, j] = w[W_Q, j]
    fv = f0
    Lc = _RIGID_SPANS * a
    for it in range(max_iter + 1):
        for j in range(3):
            w[W_LN, j], w[W_D1, j], w[W_D2, j] = _crease(w[W_BENDS, j] + w[W_KQ, j], w[W_OMX, j], a, h, channel)
        L = w[W_LN, 0] + w[W_LN, 1] + w[W_LN, 2] + Lc
        res = 0.0
        for j in range(3):
            w[W_R1, j] = (k * (w[W_KQ, j] - w[W_REST, j]) + fv * w[W_D1, j]) * w[W_ON, j]
            w[W_H, j] = k + fv * w[W_D2, j]
            res = max(res, abs(w[W_R1, j]))
        r2 = L - Lf
        if res <= tol and abs(r2) <= length_tol:
            h_min = np.inf
            for j in range(3):
                if w[W_ON, j] != 0.0:
                    h_min = min(h_min, w[W_H, j])
            if fv > 0.0 and h_min > 0.0:
                for j in range(3):
                    w[W_QK, j] = w[W_KQ, j]
                return 1, fv, res, abs(r2), it, L
            return 0, f0, 0.0, 0.0, 0, 0.0
        if it == max_iter:
            break
        s_rg = 0.0
        s_gg = 0.0
        for j in range(3):
            on = w[W_ON, j] != 0.0
            g = w[W_D1, j] if on else 0.0
            gh = g / (w[W_H, j] if on else 1.0)
            s_rg += w[W_R1, j] * gh
            s_gg += g * gh
        df = (r2 - s_rg) / s_gg
        step = 0.0
        for j in range(3):
            on = w[W_ON, j] != 0.0
            g = w[W_D1, j] if on else 0.0
            w[W_DQ, j] = -(w[W_R1, j] + g * df) / (w[W_H, j] if on else 1.0)
            step = max(step, abs(w[W_DQ, j]))
        scale = min(1.0, 0.3 / (step if step > 0.0 else 1.0))  # rad; keep the steps local
        fn = fv + scale * df
        for j in range(3):
            w[W_KQ, j] = w[W_KQ, j] + scale * w[W_DQ, j]
        if not (math.isfinite(fn) and math.isfinite(w[W_KQ, 0] + w[W_KQ, 1] + w[W_KQ, 2])):
            break
        if fn > f_stop:
            for j in range(3):
                w[W_QK, j] = w[W_KQ, j]
            L = _length(w, W_KQ, a, h, channel)
            return 2, fn, np.inf, abs(L - Lf), it + 1, L
        fv = fn
    return 0, f0, 0.0, 0.0, 0, 0.0


@numba.njit(cache=True, error_model="numpy")
def _put(e, w, iq, tension, length, residual, length_residual, iterations, converged, saturated,
         o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat):  # pragma: no cover
    """``_Results.put`` of row e, the angles from ``w[iq]``."""
    for j in range(3):
        o_angles[e, j] = w[iq, j]
    o_tension[e] = tension
    o_length[e] = length
    o_residual[e] = residual
    o_lres[e] = length_residual
    o_iters[e] = iterations
    o_conv[e] = converged
    o_sat[e] = saturated


@numba.njit(cache=True, error_model="numpy")
def _search_row(e, w, f0, Lf, fmax, k, a, h, tol, length_tol, max_iter, channel,
                o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat):  # pragma: no cover
    """``_search_tension`` of one row from the warm start ``w[W_Q]`` (the displacement solve's
    fallback)."""
    f = f0
    lo, hi = 0.0, np.inf
    for j in range(3):
        w[W_SQ, j] = w[W_Q, j]
    iters = 0
    for _ in range(max_iter):
        for j in range(3):
            w[W_SQF, j] = w[W_SQ, j]
        res, it, L = _tension_row(w, W_SQF, f, k, a, h, tol, 100, channel)
        iters += it
        err = L - Lf
        if abs(err) <= length_tol:
            _put(e, w, W_SQF, f, L, res, abs(err), iters, res <= tol, False,
                 o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
            return
        if err > 0:
            lo = f
            for j in range(3):
                w[W_SQ, j] = w[W_SQF, j]  # the next solve starts from the taut side
            if f >= fmax:
                _put(e, w, W_SQF, fmax, L, res, err, iters, res <= tol, True,
                     o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
                return
        else:
            hi = f
        slope = 0.0  # dL/df, mm/N
        for j in range(3):
            if w[W_ON, j] != 0.0:
                slope -= w[W_D1, j] ** 2 / (k + f * w[W_D2, j])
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
    for j in range(3):
        w[W_SQF, j] = w[W_SQ, j]
    res, it, L = _tension_row(w, W_SQF, f, k, a, h, tol, 100, channel)
    _put(e, w, W_SQF, f, L, res, abs(L - Lf), iters + it, False, False,
         o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)


_SQRT_HALF = 1.0 / math.sqrt(2.0)


@numba.njit(cache=True, error_model="numpy")
def _solve_row(e, w, wi, mode_tension, channel, tension0, cmd, ck, tol, length_tol, max_iter,
               o_angles, o_tension, o_length, o_slack, o_sat, o_conv, o_residual, o_lres,
               o_iters):  # pragma: no cover (compiled)
    """The statics of row e (``fm_lattice._solve_rows`` → ``_problem`` and ``_displacement_core``
    or ``_tension_core``) for the axes ``wi[I_AX]``, reference ``wi[I_RA]``, ``w[W_RB]``,
    warm-started from the angles ``w[W_ANG]`` and ``tension0``; results into the ``o_*``."""
    a, h, k = ck[C_A], ck[C_H], ck[C_K]
    for j in range(3):
        ax, ra = wi[I_AX, j], wi[I_RA, j]
        on = ax > 0
        w[W_ON, j] = 1.0 if on else 0.0
        w[W_REST, j] = -ck[C_MEMORY] * w[W_RB, j] if (on and ax == ra) else 0.0
        w[W_Q, j] = w[W_ANG, j] if on else 0.0
        # the x component of the flat-sheet axis: (1, 1, 0)/√2, (−1, 1, 0)/√2, (1, 0, 0)
        a_flat = ax if on else ra
        w[W_OMX, j] = 0.0 if a_flat == 0 else (_SQRT_HALF if a_flat == 1 else (-_SQRT_HALF if a_flat == 2 else 1.0))
        w[W_BENDS, j] = w[W_RB, j]
    outs = (o_angles, o_tension, o_length, o_residual, o_lres, o_iters, o_conv, o_sat)
    if mode_tension:
        f = cmd
        res, it, L = _tension_row(w, W_Q, f, k, a, h, tol, max_iter, channel)
        _put(e, w, W_Q, f, L, res, 0.0, it, res <= tol, False, *outs)
        o_slack[e] = f == 0.0
        return
    fm = ck[C_FMAX]
    Lf = _FLAT_SPANS * a - cmd
    L_rest = _length(w, W_REST, a, h, channel)
    _put(e, w, W_REST, 0.0, L_rest, 0.0, 0.0, 0, True, False, *outs)
    slack = L_rest <= Lf + length_tol
    o_slack[e] = slack
    if slack:
        return
    if w[W_ON, 0] + w[W_ON, 1] + w[W_ON, 2] == 0.0:  # all solid and the tendon is taut: the actuator stalls
        o_tension[e] = fm
        o_sat[e] = True
        o_lres[e] = L_rest - Lf
        return
    t0 = tension0 if tension0 > 0.0 else np.nan
    known = math.isfinite(t0)
    before = known and t0 >= fm  # stalled before: still short?
    if not channel:
        # beyond the tendon's geometric reach (every melted crease at its shortest span)
        L_reach = _RIGID_SPANS * a
        for j in range(3):
            if w[W_ON, j] != 0.0:
                L_reach += math.sqrt(a * a + 2.0 * h * h - 2.0 * h * math.sqrt(h * h + (a * w[W_OMX, j]) ** 2))
            else:
                L_reach += _crease(w[W_BENDS, j] + w[W_Q, j], w[W_OMX, j], a, h, channel)[0]
        before = before or Lf < L_reach - length_tol
    if before:
        for j in range(3):
            w[W_QS, j] = w[W_Q, j]
        res, it, L = _tension_row(w, W_QS, fm, k, a, h, tol, 100, channel)
        if L > Lf + length_tol:
            _put(e, w, W_QS, fm, L, res, L - Lf, it, res <= tol, True, *outs)
            return
    if known and t0 > 0.0 and t0 < fm:  # warm
        f = t0
    else:
        # linearisation at the warm start: q = rest − f K⁻¹g, L(q) ≈ L0 + gᵀ(q − q0) = L_free
        L0 = _RIGID_SPANS * a
        gk = 0.0
        gdq = 0.0
        for j in range(3):
            l0, g0, _ = _crease(w[W_BENDS, j] + w[W_Q, j], w[W_OMX, j], a, h, channel)
            g0 = g0 if w[W_ON, j] != 0.0 else 0.0
            L0 += l0
            gk += g0 * g0
            gdq += g0 * (w[W_REST, j] - w[W_Q, j])
        gk = gk / k
        f_lin = (L0 + gdq - Lf) / gk if gk > 0.0 else fm
        f = min(max(f_lin, 1e-3), fm)
    status, fk, rk, lk, itk, Lk = _kkt_row(w, f, Lf, k, a, h, tol, length_tol, min(max_iter, 15), 1.5 * fm, channel)
    if status > 0:
        if fk <= fm:
            _put(e, w, W_QK, fk, Lk, rk, lk, itk, True, False, *outs)
            return
        # more than the stall force is needed (or Newton ran off above it)
        for j in range(3):
            w[W_QS, j] = w[W_QK, j]
        res, it, L = _tension_row(w, W_QS, fm, k, a, h, tol, 100, channel)
        if L > Lf + length_tol:
            _put(e, w, W_QS, fm, L, res, L - Lf, itk + it, res <= tol, True, *outs)
            return
        f = fk
    _search_row(e, w, f, Lf, fm, k, a, h, tol, length_tol, max_iter, channel, *outs)


@numba.njit(cache=True, error_model="numpy")
def _solve_range(lo, hi, mode_tension, channel, consts, axes, ref_axes, ref_bends, angles, tension, cmd, tol,
                 length_tol, max_iter, o_angles, o_tension, o_length, o_slack, o_sat, o_conv, o_residual, o_lres,
                 o_iters):  # pragma: no cover (compiled)
    per_row = consts.shape[0] == axes.shape[0]
    w = np.zeros((N_W, 6))
    wi = np.zeros((2, 3), dtype=np.int64)
    for e in range(lo, hi):
        for j in range(3):
            wi[I_AX, j], wi[I_RA, j] = axes[e, j], ref_axes[e, j]
            w[W_RB, j], w[W_ANG, j] = ref_bends[e, j], angles[e, j]
        _solve_row(e, w, wi, mode_tension, channel, tension[e], cmd[e], consts[e] if per_row else consts[0], tol,
                   length_tol, max_iter, o_angles, o_tension, o_length, o_slack, o_sat, o_conv, o_residual, o_lres,
                   o_iters)


@numba.njit(cache=True, error_model="numpy")
def solve_rows(mode_tension, channel, consts, axes, ref_axes, ref_bends, angles, tension, cmd, tol, length_tol,
               max_iter, o_angles, o_tension, o_length, o_slack, o_sat, o_conv, o_residual, o_lres,
               o_iters):  # pragma: no cover (compiled)
    """``fm_lattice._solve_rows`` for every row (warm starts ``angles``, ``tension``), into the ``o_*``."""
    _solve_range(0, axes.shape[0], mode_tension, channel, consts, axes, ref_axes, ref_bends, angles, tension, cmd,
                 tol, length_tol, max_iter, o_angles, o_tension, o_length, o_slack, o_sat, o_conv, o_residual,
                 o_lres, o_iters)


# ----------------------------------------------------------------------------------------------
# kinematics

@numba.njit(cache=True, error_model="numpy")
def _shape_row(e, A, th, a, W, W2, U1, U2, levels, unit_grid, unit_frames, sR, sp, verts,
               frames):  # pragma: no cover (compiled)
    """``_shape_core`` of row e without eyelets: vertices (21, 3) and frames (4, 4, 4) of the
    flat-sheet axes ``A[e]`` at total angles ``th[e]``; ``sR`` (5, 3, 3) and ``sp`` (5, 3) the
    workspace (rows 0-3: the prefix products, row 4: the joint's own rotation)."""
    for r in range(3):
        for c in range(3):
            sR[0, r, c] = 1.0 if r == c else 0.0
        sp[0, r] = 0.0
    for i in range(3):
        ai = A[e, i]
        s = math.sin(th[e, i])
        c1 = 1.0 - math.cos(th[e, i])
        for r in range(3):
            for c in range(3):
                sR[4, r, c] = (1.0 if r == c else 0.0) + s * W[ai, r, c] + c1 * W2[ai, r, c]
            sp[4, r] = (s * U1[ai, i, r] + c1 * U2[ai, i, r]) * -a
        for r in range(3):
            acc = 0.0
            for c in range(3):
                # R_{i+1} = R_i R (matmul), p_{i+1} = R_i p + p_i
                sR[i + 1, r, c] = sR[i, r, 0] * sR[4, 0, c] + sR[i, r, 1] * sR[4, 1, c] + sR[i, r, 2] * sR[4, 2, c]
                acc += sR[i, r, c] * sp[4, c]
            sp[i + 1, r] = acc + sp[i, r]
    code = A[e, 0] * 16 + A[e, 1] * 4 + A[e, 2]
    for v in range(levels.shape[1]):
        lev = levels[code, v]
        x = unit_grid[v, 0] * a
        y = unit_grid[v, 1] * a
        for r in range(3):
            verts[e, v, r] = sR[lev, r, 0] * x + sR[lev, r, 1] * y + sp[lev, r]
    for j in range(4):
        ox = unit_frames[j, 0] * a
        oy = unit_frames[j, 1] * a
        for r in range(3):
            for c in range(3):
                frames[e, j, r, c] = sR[j, r, c]
            frames[e, j, r, 3] = sR[j, r, 0] * ox + sR[j, r, 1] * oy + sp[j, r]
            frames[e, j, 3, r] = 0.0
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


@numba.njit(cache=True, error_model="numpy")
def update_shapes(consts, axes, angles, ref_axes, ref_bends, A, theta, verts, frames, W, W2, U1, U2, levels,
                  unit_grid, unit_frames):  # pragma: no cover (compiled)
    """``AnalyticLatticeBatch._update_shape``: the shapes of the rows whose flat-sheet axes or
    total angles changed (NaN in ``theta`` forces a row)."""
    n = axes.shape[0]
    per_row = consts.shape[0] == n
    sR = np.empty((5, 3, 3))
    sp = np.empty((5, 3))
    for e in range(n):
        if _combine_row(e, axes, angles, ref_axes, ref_bends, A, theta):
            a = consts[e, C_A] if per_row else consts[0, C_A]
            _shape_row(e, A, theta, a, W, W2, U1, U2, levels, unit_grid, unit_frames, sR, sp, verts, frames)


# ----------------------------------------------------------------------------------------------
# the transition


@numba.njit(cache=True, error_model="numpy")
def _step_range(lo, hi, heaters, cmd, dt, mode_tension, channel, consts, tol, length_tol, max_iter,
                temperature, melted, axes, angles, ref_axes, ref_bends, tension, command,
                st_angles, st_tension, st_length, st_slack, st_sat, st_conv, st_residual, st_lres, st_iters,
                displacement, saturated, converged,
                A, theta, verts, frames, W, W2, U1, U2, levels, unit_grid, unit_frames):  # pragma: no cover
    """:func:`step_rows` for the rows lo..hi−1 (one workspace for them all)."""
    per_row = consts.shape[0] == axes.shape[0]
    w = np.zeros((N_W, 6))
    wi = np.zeros((2, 3), dtype=np.int64)
    sR = np.empty((5, 3, 3))
    sp = np.empty((5, 3))
    for e in range(lo, hi):
        ck = consts[e] if per_row else consts[0]
        # heater zones (``_heater_core``)
        Ta, Tf = ck[C_T_AMBIENT], ck[C_T_FULL]
        for z in range(6):
            target = Ta + heaters[e, z] * (Tf - Ta)
            tau = ck[C_TAU_HEAT] if target > temperature[e, z] else ck[C_TAU_COOL]
            T_new = target + (temperature[e, z] - target) * math.exp(-dt / tau)
            w[W_T, z] = T_new
            w[W_M, z] = 1.0 if (T_new >= ck[C_T_MELT] or (melted[e, z] and T_new > ck[C_T_SOLIDIFY])) else 0.0
        # commits (``_solidify_core``) and the new axes (locked segments solid)
        any_commit = False
        same_axes = True
        for j in range(3):
            raw = (1 if w[W_M, 2 * j] != 0.0 else 0) + (2 if w[W_M, 2 * j + 1] != 0.0 else 0)
            wi[I_RA, j], w[W_RB, j], w[W_ANG, j] = ref_axes[e, j], ref_bends[e, j], angles[e, j]
            if axes[e, j] > 0 and raw != axes[e, j]:
                any_commit = True
                total = w[W_RB, j] + w[W_ANG, j]
                if abs(total) >= _BEND_TOL:
                    wi[I_RA, j], w[W_RB, j] = axes[e, j], total
                else:
                    wi[I_RA, j], w[W_RB, j] = 0, 0.0
                w[W_ANG, j] = 0.0
            wi[I_AX, j] = 0 if (wi[I_RA, j] > 0 and raw != wi[I_RA, j]) else raw
            same_axes = same_axes and wi[I_AX, j] == axes[e, j]
        if same_axes and cmd[e] == command[e] and st_conv[e] and not any_commit:
            st_iters[e] = 0  # the last solution is the equilibrium
        else:
            _solve_row(e, w, wi, mode_tension, channel, tension[e], cmd[e], ck, tol, length_tol, max_iter,
                       st_angles, st_tension, st_length, st_slack, st_sat, st_conv, st_residual, st_lres, st_iters)
        command[e] = cmd[e]
        converged[e] = st_conv[e]
        if st_conv[e]:
            for z in range(6):
                temperature[e, z] = w[W_T, z]
                melted[e, z] = w[W_M, z] != 0.0
            for j in range(3):
                axes[e, j], angles[e, j] = wi[I_AX, j], st_angles[e, j]
                ref_axes[e, j], ref_bends[e, j] = wi[I_RA, j], w[W_RB, j]
            tension[e] = st_tension[e]
            displacement[e] = _FLAT_SPANS * ck[C_A] - st_length[e]
            saturated[e] = st_sat[e]
        if _combine_row(e, axes, angles, ref_axes, ref_bends, A, theta):
            _shape_row(e, A, theta, ck[C_A], W, W2, U1, U2, levels, unit_grid, unit_frames, sR, sp, verts, frames)


@numba.njit(cache=True, error_model="numpy")
def _bad_inputs(heaters, cmd, mode_tension):  # pragma: no cover (compiled)
    """``fm_lattice._checked_step_inputs``' value checks: 1 for a heater power outside [0, 1]
    (or NaN), 2 for a tendon command that is not finite (or < 0 in tension mode), else 0."""
    for e in range(heaters.shape[0]):
        for z in range(heaters.shape[1]):
            if not (heaters[e, z] >= 0.0 and heaters[e, z] <= 1.0):
                return 1
        if not math.isfinite(cmd[e]) or (mode_tension and cmd[e] < 0.0):
            return 2
    return 0


@numba.njit(cache=True, error_model="numpy")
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
    in displacement mode and 100 in tension mode there). The inputs are checked first, and
    nothing changes where they are bad: returns :func:`_bad_inputs`' code (0: stepped)."""
    bad = _bad_inputs(heaters, cmd, mode_tension)
    if bad:
        return bad
    _step_range(0, axes.shape[0], heaters, cmd, dt, mode_tension, channel, consts, tol, length_tol, max_iter,
                temperature, melted, axes, angles, ref_axes, ref_bends, tension, command,
                st_angles, st_tension, st_length, st_slack, st_sat, st_conv, st_residual, st_lres, st_iters,
                displacement, saturated, converged, A, theta, verts, frames, W, W2, U1, U2, levels, unit_grid,
                unit_frames)
    return 0


@numba.njit(cache=True, error_model="numpy", parallel=True)
def step_rows_threaded(n_chunks, heaters, cmd, dt, mode_tension, channel, consts, tol, length_tol, max_iter,
                       temperature, melted, axes, angles, ref_axes, ref_bends, tension, command,
                       st_angles, st_tension, st_length, st_slack, st_sat, st_conv, st_residual, st_lres, st_iters,
                       displacement, saturated, converged,
                       A, theta, verts, frames, W, W2, U1, U2, levels, unit_grid, unit_frames):  # pragma: no cover
    """:func:`step_rows` in ``n_chunks`` chunks of rows run on numba's threads (``prange``: the
    rows are independent). A parallel launch costs some µs and, on a busy machine, much more:
    the serial :func:`step_rows` is the default."""
    bad = _bad_inputs(heaters, cmd, mode_tension)
    if bad:
        return bad
    n = axes.shape[0]
    size = (n + n_chunks - 1) // n_chunks
    for c in numba.prange(n_chunks):
        _step_range(c * size, min(n, (c + 1) * size), heaters, cmd, dt, mode_tension, channel, consts, tol,
                    length_tol, max_iter, temperature, melted, axes, angles, ref_axes, ref_bends, tension, command,
                    st_angles, st_tension, st_length, st_slack, st_sat, st_conv, st_residual, st_lres, st_iters,
                    displacement, saturated, converged, A, theta, verts, frames, W, W2, U1, U2, levels, unit_grid,
                    unit_frames)
    return 0
