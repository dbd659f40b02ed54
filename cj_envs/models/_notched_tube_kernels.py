"""The notched tube's statics solve compiled with numba (``solve_statics(..., engine="numba")``).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the numba engine is asked for (or ``engine="auto"`` finds numba installed).

:func:`solve_batch` solves every element of a batch, one element at a time in scalar loops;
:func:`solve_batch_parallel` splits the elements over numba's threads (the same bits). It
is a *mirror* of the numpy reference in :mod:`cj_envs.models.notched_tube`, not a second model:
each function below carries the name of the numpy function whose formulas it evaluates, in the
same order and with the same special cases (``_ceis_tip`` and its two orbit families, the short-
and long-arc amplitude advance, ``_segments``, ``_ring_ratios``, ``_tension_profile``,
``_end_loads``, ``_external_end_loads``, ``_chain_arrays``, the finite-difference Newton of the
fallback, and the sweep loop of ``solve_statics`` with its Anderson step, fallback, convergence
test and failure handling). Only what numba cannot call is written out here from its textbook
definition: Carlson's symmetric integrals R_F and R_D by the duplication theorem (B. C. Carlson,
*Numerical computation of real or complex elliptic integrals*, Numer. Algorithms 10, 1995) in
place of ``scipy.special.elliprf``/``elliprd``, and the Jacobi amplitude by the arithmetic-
geometric mean (Abramowitz & Stegun 16.4) in place of ``scipy.special.ellipj``.
``tests/test_notched_tube_numba.py`` checks those three against scipy to ~1e-13 and the whole
solve against the numpy engine (a loading/unloading loop, random pulls over stacked randomized
params, a failing element): that test is what keeps the two the same, so a change to the
physics is made in both places and the test shows that it was.

Compiled kernels are cached on disk (numba's ``cache=True``): the first process compiles, later
ones load the machine code.

Arguments of :func:`solve_batch` (float64 C-contiguous unless said; B elements, W wires, n beams):
``pull`` (B, W) N; ``memory``, ``tension0`` (B, W, n) N (the friction memory and the starting
tensions); ``defl0`` (B, n, 3), ``kappa0`` (B, n) (the starting shape); per element ``L``,
``EI``, ``mu``, ``wire_radius``, ``ring_length``, ``base_length`` (B,); the layout ``unit_t``
(W, n), ``crosses`` (W, n) bool, ``odd`` (n,) bool; the external loads ``tip_force`` (B, 3) and
``weights`` (B, n, 3) N, or arrays with 0 rows when there are none; ``branch`` (the ``BRANCH_*``
codes); ``tol``, ``max_iter``, ``accelerate``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

BRANCH_CODES = {"hysteretic": 0, "deforming": 1, "returning": 2}
AA_DEPTH = 3  # = notched_tube._AA_DEPTH
_LOCK = 1e300  # a self-locking edge's ratio (finite, as in notched_tube._edge_ratio)

# Carlson's stopping rule: iterate while 4^-m·Q ≥ |A_m| with Q = c·max|A_0 − x_j|; the
# truncation error of the series below is then ≈ r (relative), r = 1e-17 here
_RF_C = (3.0 * 1e-17) ** (-1.0 / 6.0)
_RD_C = (0.25 * 1e-17) ** (-1.0 / 6.0)

_jit = numba.njit(cache=True, error_model="numpy")


# ------------------------------------------------------------------------------------------
# elementwise helpers with numpy's NaN semantics (np.minimum, np.maximum, np.clip)
# ------------------------------------------------------------------------------------------


@_jit
def _minimum(a, b):  # pragma: no cover (compiled)
    if a != a or b != b:
        return a + b
    return a if a < b else b


@_jit
def _maximum(a, b):  # pragma: no cover (compiled)
    if a != a or b != b:
        return a + b
    return a if a > b else b


@_jit
def _clip(x, lo, hi):  # pragma: no cover (compiled)
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


# ------------------------------------------------------------------------------------------
# Carlson's R_F and R_D, the Jacobi amplitude (textbook definitions)
# ------------------------------------------------------------------------------------------


@_jit
def carlson_rf(x, y, z):  # pragma: no cover (compiled)
    """R_F(x, y, z) = ½∫₀^∞ dt/√((t+x)(t+y)(t+z)), x, y, z ≥ 0 with at most one zero.

    Duplication: x_{m+1} = (x_m + λ_m)/4 (and y, z), λ = √x√y + √x√z + √y√z, which leaves R_F
    unchanged and draws the three arguments together; then the fifth-order Taylor series of
    R_F about their mean A: (1 − E2/10 + E3/14 + E2²/24 − 3E2E3/44)/√A.
    """
    if not (x >= 0.0 and y >= 0.0 and z >= 0.0):
        return math.nan
    if (x == 0.0) + (y == 0.0) + (z == 0.0) >= 2:
        return math.inf
    if math.isinf(x) or math.isinf(y) or math.isinf(z):
        return 0.0
    a0 = (x + y + z) / 3.0
    q = _RF_C * max(abs(a0 - x), abs(a0 - y), abs(a0 - z))
    xm, ym, zm, am, f = x, y, z, a0, 1.0  # f = 4^-m
    for _ in range(100):
        if q * f < abs(am):
            break
        sx, sy, sz = math.sqrt(xm), math.sqrt(ym), math.sqrt(zm)
        lam = sx * sy + sx * sz + sy * sz
        xm, ym, zm, am = 0.25 * (xm + lam), 0.25 * (ym + lam), 0.25 * (zm + lam), 0.25 * (am + lam)
        f *= 0.25
    X = (a0 - x) * f / am
    Y = (a0 - y) * f / am
    Z = -(X + Y)
    e2 = X * Y - Z * Z
    e3 = X * Y * Z
    return (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0) / math.sqrt(am)


@_jit
def carlson_rd(x, y, z):  # pragma: no cover (compiled)
    """R_D(x, y, z) = (3/2)∫₀^∞ dt/((t+z)√((t+x)(t+y)(t+z))), x, y ≥ 0 (not both 0), z > 0.

    Duplication as for R_F, plus the sum 3Σ 4^-m/(√z_m (z_m + λ_m)) that it sheds; then the
    series about A = (x + y + 3z)/5 with E2 … E5 (Carlson 1995, eq. 2.29).
    """
    if not (x >= 0.0 and y >= 0.0 and z >= 0.0):
        return math.nan
    if (x == 0.0 and y == 0.0) or z == 0.0:
        return math.inf
    a0 = (x + y + 3.0 * z) / 5.0
    q = _RD_C * max(abs(a0 - x), abs(a0 - y), abs(a0 - z))
    xm, ym, zm, am, f, tail = x, y, z, a0, 1.0, 0.0
    for _ in range(100):
        if q * f < abs(am):
            break
        sx, sy, sz = math.sqrt(xm), math.sqrt(ym), math.sqrt(zm)
        lam = sx * sy + sx * sz + sy * sz
        tail += f / (sz * (zm + lam))
        xm, ym, zm, am = 0.25 * (xm + lam), 0.25 * (ym + lam), 0.25 * (zm + lam), 0.25 * (am + lam)
        f *= 0.25
    X = (a0 - x) * f / am
    Y = (a0 - y) * f / am
    Z = -(X + Y) / 3.0
    xy, z2 = X * Y, Z * Z
    e2 = xy - 6.0 * z2
    e3 = (3.0 * xy - 8.0 * z2) * Z
    e4 = 3.0 * (xy - z2) * z2
    e5 = xy * Z * z2
    series = (1.0 - 3.0 * e2 / 14.0 + e3 / 6.0 + 9.0 * e2 * e2 / 88.0 - 3.0 * e4 / 22.0
              - 9.0 * e2 * e3 / 52.0 + 3.0 * e5 / 26.0)
    return f * series / (am * math.sqrt(am)) + 3.0 * tail


@_jit
def _am_agm(u, a, b, c, two_n):  # pragma: no cover (compiled)
    """φ_n of the AGM scheme from level n = log2(two_n): (a_n, b_n, c_n) → φ_n (A&S 16.4.3).

    φ_N = 2^N a_N u where c_N is negligible, and φ_{n−1} = (φ_n + arcsin(c_n sin φ_n / a_n))/2
    on the way back: written as a recursion so that the ratios c_n/a_n need no storage.
    """
    if abs(c) <= 2.2e-16 * a or two_n > 1e12:
        return two_n * a * u
    a1, b1, c1 = 0.5 * (a + b), math.sqrt(a * b), 0.5 * (a - b)
    phi1 = _am_agm(u, a1, b1, c1, 2.0 * two_n)
    return 0.5 * (phi1 + math.asin(c1 * math.sin(phi1) / a1))


@_jit
def jacobi_amplitude(u, m1):  # pragma: no cover (compiled)
    """Jacobi amplitude φ with F(φ|m) = u, m = 1 − m1 ∈ [0, 1], by the AGM from (1, √m1, √m);
    m = 1: the Gudermannian 2 atan(eᵘ) − π/2 (what scipy's ellipj returns there)."""
    if m1 == 0.0:
        return 2.0 * math.atan(math.exp(u)) - 0.5 * math.pi
    return _am_agm(u, 1.0, math.sqrt(m1), math.sqrt(1.0 - m1), 1.0)


# ------------------------------------------------------------------------------------------
# the CEIS of one beam (notched_tube._ell_f … _ceis_tip)
# ------------------------------------------------------------------------------------------


@_jit
def ell_f(phi, m1):  # pragma: no cover (compiled)
    """``notched_tube._ell_f``: F(φ|m), any real φ."""
    j = np.rint(phi / math.pi)
    pr = phi - j * math.pi
    s, c = math.sin(pr), math.cos(pr)
    c2 = c * c
    out = s * carlson_rf(c2, c2 + m1 * s * s, 1.0)
    if j != 0.0:
        out = out + 2.0 * j * carlson_rf(0.0, m1, 1.0)
    return out


@_jit
def ell_d(phi, m1):  # pragma: no cover (compiled)
    """``notched_tube._ell_d``: D(φ|m) = (F − E)/m, any real φ."""
    j = np.rint(phi / math.pi)
    pr = phi - j * math.pi
    s, c = math.sin(pr), math.cos(pr)
    c2 = c * c
    out = s * s * s / 3.0 * carlson_rd(c2, c2 + m1 * s * s, 1.0)
    if j != 0.0:
        out = out + 2.0 * j * (carlson_rd(0.0, m1, 1.0) / 3.0)
    return out


@_jit
def ell_am(u, m1):  # pragma: no cover (compiled)
    """``notched_tube._ell_am``: the amplitude, with the same Newton step on F near m = 1."""
    phi = jacobi_amplitude(u, m1)
    if m1 < 1e-3:
        delta = math.sqrt(math.cos(phi) ** 2 + m1 * math.sin(phi) ** 2)
        phi = phi + (u - ell_f(phi, m1)) * delta
    return phi


@_jit
def _advance_short(sa, ca, da, u, m1):  # pragma: no cover (compiled)
    """``notched_tube._advance_short``: addition theorems of sn, cn, dn and D."""
    mm = 1.0 - m1
    sg = ell_am(u, m1)
    ss, cs = math.sin(sg), math.cos(sg)
    ds = math.sqrt(cs * cs + m1 * ss * ss)
    den = 1.0 - mm * sa * sa * ss * ss
    s1 = (sa * cs * ds + ca * ss * da) / den
    c1 = (ca * cs - sa * ss * da * ds) / den
    d1 = (da * ds - mm * sa * ss * ca * cs) / den
    one_minus_ds = mm * ss * ss / (1.0 + ds)
    sin_dv = (-sa * ca * cs * one_minus_ds + ss * da * (ca * ca + sa * sa * ds)) / den
    cos_dv = (cs * (ca * ca + sa * sa * ds) + sa * ca * ss * da * one_minus_ds) / den
    dv = math.atan2(sin_dv, cos_dv)
    dD = ell_d(sg, m1) + sa * ss * s1
    return dv, s1, c1, d1, dD


@_jit
def _advance_long(v0, u, m1):  # pragma: no cover (compiled)
    """``notched_tube._advance_long``: the amplitude of F(v0) + u directly."""
    v1 = ell_am(ell_f(v0, m1) + u, m1)
    s1, c1 = math.sin(v1), math.cos(v1)
    d1 = math.sqrt(c1 * c1 + m1 * s1 * s1)
    return v1 - v0, s1, c1, d1, ell_d(v1, m1) - ell_d(v0, m1)


@_jit
def ell_advance(v0, s0, c0, d0, u, m1):  # pragma: no cover (compiled)
    """``notched_tube._ell_advance``: short arcs (|u| ≤ 1) by addition theorems, long directly."""
    if abs(u) <= 1.0:
        return _advance_short(s0, c0, d0, u, m1)
    return _advance_long(v0, u, m1)


@_jit
def force_frame(fx, fy):  # pragma: no cover (compiled)
    """``notched_tube._force_frame``: |f|, cos φ, sin φ, sin(u_0/2), cos(u_0/2)."""
    f = math.hypot(fx, fy)
    if f > 0.0:
        cphi, sphi = fx / f, fy / f
    else:
        cphi, sphi = 1.0, 0.0
    phi = math.atan2(sphi, cphi)
    s0 = (1.0 if phi >= 0.0 else -1.0) * math.cos(0.5 * phi)
    c0 = abs(math.sin(0.5 * phi))
    return f, cphi, sphi, s0, c0


@_jit
def _sinhc(k, L, c):  # pragma: no cover (compiled)
    """``notched_tube._sinhc``."""
    a = k * math.sqrt(abs(c))
    aL = a * L
    if aL < 1e-4:
        return L * (1.0 + np.sign(c) * aL * aL / 6.0)
    return math.sinh(aL) / a if c > 0.0 else math.sin(aL) / a


@_jit
def _coshc(k, L, c):  # pragma: no cover (compiled)
    """``notched_tube._coshc``."""
    a = k * math.sqrt(abs(c))
    aL = a * L
    if aL < 1e-4:
        return 0.5 * L * L * (1.0 + np.sign(c) * aL * aL / 12.0)
    return (math.cosh(aL) - 1.0) / (a * a) if c > 0.0 else (1.0 - math.cos(aL)) / (a * a)


@_jit
def _tip_inflectional(ks, L, kk, s0, c0):  # pragma: no cover (compiled)
    """``notched_tube._tip_inflectional``: the oscillating orbit (p < 1)."""
    ka2, k2x4 = ks * ks, 4.0 * kk * kk
    two_kp = math.sqrt(ka2 + k2x4 * s0 * s0)
    p = two_kp / (2.0 * kk)
    m1 = (k2x4 * c0 * c0 - ka2) / k2x4
    g0 = math.atan2(2.0 * kk * s0, ks)
    sg0, cg0 = s0 / p, ks / two_kp
    dg, sg1, cg1, d1, dD = ell_advance(g0, sg0, cg0, c0, kk * L, m1)
    g1 = g0 + dg
    xi = -L + 2.0 * p * p * dD / kk
    zeta = -(4.0 * p / kk) * math.sin(g0 + 0.5 * dg) * math.sin(0.5 * dg)
    theta = 2.0 * (math.atan2(p * sg1, d1) - math.atan2(s0, c0))
    kap_l = two_kp * cg1
    eps = 1e-9
    count = math.floor((g1 - eps - 0.5 * math.pi) / math.pi) - math.floor((g0 + eps - 0.5 * math.pi) / math.pi)
    n_infl = int(count) if count > 0.0 else 0
    dp = ks / (k2x4 * p)
    dg0 = -s0 / (2.0 * kk * p * p)
    dm = 2.0 * ks / k2x4
    m1c = _maximum(m1, 1e-300)
    dFm = (kk * L - dD - (sg1 * cg1 / d1 - sg0 * cg0 / c0)) / (2.0 * m1c)
    dg1 = d1 * (dg0 / c0 - dFm * dm)
    slope = 2.0 * kk * (cg1 * dp - p * sg1 * dg1)
    m_dDm = (kk * L - (1.0 + m1) * dD - (sg1 * cg1 / d1 - sg0 * cg0 / c0)) / (2.0 * m1c)
    d_xi = (2.0 / kk) * (dm * dD + p * p * (sg1 * sg1 / d1 * dg1 - sg0 * sg0 / c0 * dg0) + dm * m_dDm)
    d_zeta = -(2.0 / kk) * ((cg0 - cg1) * dp - p * sg0 * dg0 + p * sg1 * dg1)
    d_theta = 2.0 * (sg1 * dp + p * cg1 * dg1) / d1
    return xi, zeta, theta, kap_l, n_infl, slope, d_xi, d_zeta, d_theta


@_jit
def _tip_rotating(ks, L, kk, s0, c0):  # pragma: no cover (compiled)
    """``notched_tube._tip_rotating``: the rotating orbit (p ≥ 1), no inflection point."""
    ka2, k2x4 = ks * ks, 4.0 * kk * kk
    sg = np.sign(ks)
    kp = 0.5 * math.sqrt(ka2 + k2x4 * s0 * s0)
    cos_u0 = c0 * c0 - s0 * s0
    sin_u0 = 2.0 * s0 * c0
    if not (sg != 0.0 and kp > 0.0):  # the straight beam of the separatrix
        slope = math.cosh(kk * L * math.sqrt(_maximum(-cos_u0, 0.0)))
        d_zeta = _coshc(kk, L, -cos_u0) * -cos_u0
        return -L * cos_u0, -L * sin_u0, 0.0, 0.0, 0, slope, 0.0, d_zeta, _sinhc(kk, L, -cos_u0)
    den = ka2 + k2x4 * s0 * s0
    q1 = _maximum((ka2 - k2x4 * c0 * c0) / den, 0.0)
    v0 = math.atan2(s0, c0)
    dl0 = math.sqrt(c0 * c0 + q1 * s0 * s0)
    dv, sv1, cv1, dl1, dD = ell_advance(v0, s0, c0, dl0, sg * kp * L, q1)
    sin_sum = sv1 * c0 + cv1 * s0
    xr = -L + 2.0 * sg * dD / kp
    zr = -(2.0 * sg / kp) * math.sin(dv) * sin_sum / (dl1 + dl0)
    tr = 2.0 * dv
    klr = 2.0 * sg * kp * dl1
    dkp = ks / (4.0 * kp)
    dq = -2.0 * k2x4 * ks / (den * den)
    q1c = _maximum(q1, 1e-300)
    dFm = (sg * kp * L - dD - (sv1 * cv1 / dl1 - s0 * c0 / dl0)) / (2.0 * q1c)
    dv1 = dl1 * (sg * L * dkp - dFm * dq)
    q = 1.0 - q1
    ddl1 = (-dq * sv1 * sv1 - 2.0 * q * sv1 * cv1 * dv1) / (2.0 * dl1)
    slope = 2.0 * sg * (dl1 * dkp + kp * ddl1)
    dsc = sv1 * cv1 / dl1 - s0 * c0 / dl0
    ddD = sv1 * sv1 / dl1 * dv1 + dq * (sg * kp * L - (1.0 + q1) * dD - dsc) / (2.0 * _maximum(q, 1e-300) * q1c)
    d_xi = 2.0 * sg * (ddD / kp - dD * dkp / (kp * kp))
    ddl0 = -dq * s0 * s0 / (2.0 * dl0)
    dsum = dl1 + dl0
    Z = (sv1 * sv1 - s0 * s0) / dsum
    dZ = (2.0 * sv1 * cv1 * dv1 - Z * (ddl1 + ddl0)) / dsum
    d_zeta = -(2.0 * sg) * (dZ / kp - Z * dkp / (kp * kp))
    return xr, zr, tr, klr, 0, slope, d_xi, d_zeta, 2.0 * dv1


@_jit
def ceis_tip(ks, L, k, s0, c0):  # pragma: no cover (compiled)
    """``notched_tube._ceis_tip`` for one beam: (ξ, ζ, θ_L, κ_L, inflections, dκ_L/dκ_s,
    dξ/dκ_s, dζ/dκ_s, dθ_L/dκ_s), with the straight beam's limits where the closed forms fail."""
    if 4.0 * k * k * c0 * c0 - ks * ks > 0.0:
        xi, zeta, th, kap_l, n_infl, slope, d_xi, d_zeta, d_th = _tip_inflectional(ks, L, k, s0, c0)
    else:
        xi, zeta, th, kap_l, n_infl, slope, d_xi, d_zeta, d_th = _tip_rotating(ks, L, k, s0, c0)
    bad = not (math.isfinite(slope) and math.isfinite(d_xi) and math.isfinite(d_zeta) and math.isfinite(d_th))
    bad = bad or (abs(th) < 1e-7 and abs(ks) * L < 1e-7 and abs(kap_l) * L < 1e-7)
    if bad:
        cos_phi = s0 * s0 - c0 * c0
        a = k * math.sqrt(abs(cos_phi))
        slope = math.cos(a * L) if cos_phi < 0.0 else math.cosh(a * L)
        d_xi = 0.0
        d_zeta = _coshc(k, L, cos_phi) * np.sign(cos_phi + (1.0 if cos_phi == 0.0 else 0.0))
        d_th = _sinhc(k, L, cos_phi)
    return xi, zeta, th, kap_l, n_infl, slope, d_xi, d_zeta, d_th


@_jit
def _tip_curvature(kap, L, k, s0, c0):  # pragma: no cover (compiled)
    return ceis_tip(kap, L, k, s0, c0)[3]


@_jit
def ceis_base_curvature(L, EI, fx, fy, target, start, tol, max_iter):  # pragma: no cover (compiled)
    """``notched_tube._ceis_base_curvature`` / ``_newton_base_curvature`` for one beam: Newton
    with a finite-difference slope and backtracking on θ'(L)(κ_s) = target → (κ_s, |g|·L)."""
    f, _c, _s, s0, c0 = force_frame(fx, fy)
    k = math.sqrt(f / EI)
    kap = start
    g = _tip_curvature(kap, L, k, s0, c0) - target
    done = abs(g) * L <= tol
    cap = 2.0 / L
    for _ in range(max_iter):
        if done:
            break
        h = 1e-7 * (abs(kap) + 1.0 / L)
        slope = (_tip_curvature(kap + h, L, k, s0, c0) - target - g) / h
        slope = slope if abs(slope) > 1e-12 else 1e-12
        step = _clip(-g / slope, -cap, cap)
        t = 1.0
        best_k, best_g = kap, g
        pending = True
        for _ in range(12):  # backtracking: the first step that lowers |g|
            trial = kap + t * step
            gt = _tip_curvature(trial, L, k, s0, c0) - target
            if abs(gt) < abs(g):
                best_k, best_g = trial, gt
                pending = False
                break
            t *= 0.5
        kap, g = best_k, best_g
        done = abs(best_g) * L <= tol or pending
    return kap, abs(g) * L


# ------------------------------------------------------------------------------------------
# the tube (notched_tube._segments … _external_end_loads, _chain_arrays)
# ------------------------------------------------------------------------------------------


@_jit
def _segments(defl, wire_radius, unit_t, c, s, d_z, d_t, length):  # pragma: no cover (compiled)
    """``notched_tube._segments`` for one element: fills cos θ, sin θ (n,) and the segments'
    unit directions and lengths (W, n)."""
    W, n = unit_t.shape
    for g in range(n):
        c[g] = math.cos(defl[g, 2])
        s[g] = math.sin(defl[g, 2])
    for w in range(W):
        for g in range(n):
            h = wire_radius * unit_t[w, g]
            seg_z = h * s[g] - defl[g, 0]
            seg_t = h * (1.0 - c[g]) - defl[g, 1]
            ln = math.sqrt(seg_z * seg_z + seg_t * seg_t)
            length[w, g] = ln
            d_z[w, g] = seg_z / ln
            d_t[w, g] = seg_t / ln


@_jit
def _edge_ratio(mu_tau):  # pragma: no cover (compiled)
    den = 1.0 - mu_tau
    return (1.0 + mu_tau) / den if den > 0.0 else _LOCK


@_jit
def _ring_ratios(d_z, d_t, c, s, mu, ratio):  # pragma: no cover (compiled)
    """``notched_tube._ring_ratios`` for one element (W, n)."""
    W, n = d_z.shape
    for w in range(W):
        for g in range(n):
            r = _edge_ratio(mu * (abs(d_t[w, g]) / (1.0 - d_z[w, g])))
            if g < n - 1:
                zo, to = d_z[w, g + 1], d_t[w, g + 1]
                tau_out = abs(zo * s[g + 1] - to * c[g + 1]) / (1.0 - zo * c[g + 1] - to * s[g + 1])
                r = r * _edge_ratio(mu * tau_out)
            ratio[w, g] = _minimum(r, _LOCK)


@_jit
def _tension_profile(pull, memory, ratio, crosses, branch, T):  # pragma: no cover (compiled)
    """``notched_tube._tension_profile`` for one element: T (W, n) from the base pull."""
    W, n = ratio.shape
    for w in range(W):
        proximal = pull[w]
        cum = 1.0
        for g in range(n - 1, -1, -1):
            r = ratio[w, g]
            if branch == 0:  # hysteretic: the memory where the cone allows it
                t = _minimum(_maximum(memory[w, g], proximal / r), proximal * r)
                proximal = t
            else:  # a full branch: the cumulative ratio from the base
                cum = cum * r
                t = pull[w] / cum if branch == 1 else pull[w] * cum
            T[w, g] = t if crosses[w, g] else 0.0


@_jit
def _end_loads(T, wire_radius, unit_t, d_z, d_t, c, s, fa, ft, mz):  # pragma: no cover (compiled)
    """``notched_tube._end_loads`` for one element: (f_axial, f_transverse, M) per beam."""
    W, n = T.shape
    for g in range(n):
        sa = st = qt = qz = 0.0
        for w in range(W):
            t = T[w, g]
            sa += t * d_z[w, g]
            st += t * d_t[w, g]
            q = t * (wire_radius * unit_t[w, g])
            qt += q * d_t[w, g]
            qz += q * d_z[w, g]
        fa[g] = sa
        ft[g] = st
        mz[g] = -(qt * s[g] + qz * c[g])


@_jit
def _chain(defl, ring_length, base_length, odd, rot, pos, after, tip):  # pragma: no cover (compiled)
    """``notched_tube._chain_arrays`` for one element: the pose of the proximal face of each
    ring, rotation ``rot`` (n, 3, 3) and position ``pos`` (n, 3), the position of its distal
    face ``after`` (n, 3) and the tip pose ``tip`` (4, 4) (distal face of ring 1), composed from
    the base: each beam (eq. 5 in its plane) then its ring."""
    n = defl.shape[0]
    # the pose so far (rotation r_ij, position p), from the base tube's end
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, base_length
    for g in range(n - 1, -1, -1):
        a, b, th = defl[g, 0], defl[g, 1], defl[g, 2]
        c, s = math.cos(th), math.sin(th)
        # the beam's step (notched_tube.beam_transform: eq. 5 in its plane), then along the
        # ring: translation t = (b e_t + a z) + ring_length · (the step's z axis)
        if odd[g]:  # rotation about +y: columns (c, 0, −s), (0, 1, 0), (s, 0, c)
            t0, t1, t2 = b + ring_length * s, 0.0, a + ring_length * c
        else:  # about −x: columns (1, 0, 0), (0, c, −s), (0, s, c)
            t0, t1, t2 = 0.0, b + ring_length * s, a + ring_length * c
        px, py, pz = (r00 * t0 + r01 * t1 + r02 * t2 + px, r10 * t0 + r11 * t1 + r12 * t2 + py,
                      r20 * t0 + r21 * t1 + r22 * t2 + pz)
        if odd[g]:
            r00, r02 = c * r00 - s * r02, s * r00 + c * r02
            r10, r12 = c * r10 - s * r12, s * r10 + c * r12
            r20, r22 = c * r20 - s * r22, s * r20 + c * r22
        else:
            r01, r02 = c * r01 - s * r02, s * r01 + c * r02
            r11, r12 = c * r11 - s * r12, s * r11 + c * r12
            r21, r22 = c * r21 - s * r22, s * r21 + c * r22
        rot[g, 0, 0], rot[g, 0, 1], rot[g, 0, 2] = r00, r01, r02
        rot[g, 1, 0], rot[g, 1, 1], rot[g, 1, 2] = r10, r11, r12
        rot[g, 2, 0], rot[g, 2, 1], rot[g, 2, 2] = r20, r21, r22
        after[g, 0], after[g, 1], after[g, 2] = px, py, pz
        pos[g, 0] = px - ring_length * r02
        pos[g, 1] = py - ring_length * r12
        pos[g, 2] = pz - ring_length * r22
    tip[:, :] = 0.0
    tip[:3, :3] = rot[0]
    tip[0, 3], tip[1, 3], tip[2, 3] = px, py, pz
    tip[3, 3] = 1.0


@_jit
def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover (compiled)
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def _external_end_loads(defl, tip_force, weights, ring_length, base_length, odd, rot, pos, after, tip,
                        fa, ft, mz):  # pragma: no cover (compiled)
    """``notched_tube._external_end_loads`` for one element, added to (fa, ft, mz): the tip force
    and the ring weights distal to each beam, moved to its tip, in its base frame."""
    n = defl.shape[0]
    _chain(defl, ring_length, base_length, odd, rot, pos, after, tip)
    cx, cy, cz = _cross(tip[0, 3], tip[1, 3], tip[2, 3], tip_force[0], tip_force[1], tip_force[2])
    wx = wy = wz = 0.0  # Σ weights distal to the beam
    mx = my = mzc = 0.0  # Σ centre × weight
    for g in range(n):
        wgx, wgy, wgz = weights[g, 0], weights[g, 1], weights[g, 2]
        wx, wy, wz = wx + wgx, wy + wgy, wz + wgz
        half = 0.5 * ring_length
        ox = pos[g, 0] + half * rot[g, 0, 2]
        oy = pos[g, 1] + half * rot[g, 1, 2]
        oz = pos[g, 2] + half * rot[g, 2, 2]
        qx, qy, qz = _cross(ox, oy, oz, wgx, wgy, wgz)
        mx, my, mzc = mx + qx, my + qy, mzc + qz
        Fx, Fy, Fz = tip_force[0] + wx, tip_force[1] + wy, tip_force[2] + wz
        bx, by, bz = _cross(pos[g, 0], pos[g, 1], pos[g, 2], Fx, Fy, Fz)
        Mx, My, Mz = cx + mx - bx, cy + my - by, cz + mzc - bz
        # in the base frame of beam g: ring g+2 (index g+1), or the base tube for the proximal beam
        if g < n - 1:
            Rb = rot[g + 1]
            f0 = Rb[0, 0] * Fx + Rb[1, 0] * Fy + Rb[2, 0] * Fz
            f1 = Rb[0, 1] * Fx + Rb[1, 1] * Fy + Rb[2, 1] * Fz
            f2 = Rb[0, 2] * Fx + Rb[1, 2] * Fy + Rb[2, 2] * Fz
            m0 = Rb[0, 0] * Mx + Rb[1, 0] * My + Rb[2, 0] * Mz
            m1 = Rb[0, 1] * Mx + Rb[1, 1] * My + Rb[2, 1] * Mz
        else:
            f0, f1, f2, m0, m1 = Fx, Fy, Fz, Mx, My
        fa[g] += f2
        if odd[g]:
            ft[g] += f0
            mz[g] += m1
        else:
            ft[g] += f1
            mz[g] += -m0


@_jit
def _solve_small(A, rhs, m, gamma):  # pragma: no cover (compiled)
    """γ = A⁻¹ rhs for the m × m (m ≤ 3) system of the Anderson step (Gaussian elimination with
    partial pivoting, in place of np.linalg.solve)."""
    for i in range(m):
        gamma[i] = rhs[i]
    for col in range(m):
        piv = col
        for r in range(col + 1, m):
            if abs(A[r, col]) > abs(A[piv, col]):
                piv = r
        if piv != col:
            for j in range(m):
                A[col, j], A[piv, j] = A[piv, j], A[col, j]
            gamma[col], gamma[piv] = gamma[piv], gamma[col]
        for r in range(col + 1, m):
            fct = A[r, col] / A[col, col]
            for j in range(col, m):
                A[r, j] -= fct * A[col, j]
            gamma[r] -= fct * gamma[col]
    for i in range(m - 1, -1, -1):
        acc = gamma[i]
        for j in range(i + 1, m):
            acc -= A[i, j] * gamma[j]
        gamma[i] = acc / A[i, i]


# ------------------------------------------------------------------------------------------
# the sweep loop of notched_tube.solve_statics, one element at a time
# ------------------------------------------------------------------------------------------


@_jit
def _outputs(B, W, n):  # pragma: no cover (compiled)
    """The result arrays of :func:`solve_batch` for B elements (residual ∞ until solved)."""
    # results
    T_out = np.zeros((B, W, n))
    slip = np.zeros((B, W, n), dtype=np.int8)
    defl_out = np.zeros((B, n, 3))
    kap_out = np.zeros((B, n))
    infl_out = np.zeros((B, n), dtype=np.int64)
    loads = np.zeros((B, n, 3))
    frames = np.zeros((B, n, 4, 4))
    tips = np.zeros((B, 4, 4))
    backbone = np.zeros((B, 2 * n + 2, 3))
    shortening = np.zeros((B, W))
    residual_out = np.full(B, np.inf)
    locked = np.zeros(B, dtype=np.bool_)
    iterations = np.zeros(B, dtype=np.int64)
    return (T_out, slip, defl_out, kap_out, infl_out, loads, frames, tips, backbone, shortening, residual_out,
            locked, iterations)


@_jit
def _solve_range(lo, hi, out, pull, memory, tension0, defl0, kappa0, L_all, EI_all, mu_all, wire_radius_all,
                 ring_length_all, base_length_all, unit_t, crosses, odd, tip_force_all, weights_all, branch, tol,
                 max_iter, accelerate):  # pragma: no cover (compiled)
    """The equilibria of the elements ``lo … hi − 1`` into the arrays ``out`` of :func:`_outputs`.
    Each element is solved on its own (its own work arrays' contents, no state shared between
    elements), so any split of the batch gives the same bits."""
    (T_out, slip, defl_out, kap_out, infl_out, loads, frames, tips, backbone, shortening, residual_out, locked,
     iterations) = out
    W = pull.shape[1]
    n = unit_t.shape[1]
    has_ext = tip_force_all.shape[0] > 0
    nu = 4 * n
    # work arrays of one element
    u = np.empty((n, 4))
    Gu = np.empty((n, 4))
    nxt = np.empty((n, 4))
    fres = np.empty(nu)
    F_hist = np.zeros((AA_DEPTH, nu))
    G_hist = np.zeros((AA_DEPTH, nu))
    dF = np.empty((AA_DEPTH, nu))
    dG = np.empty((AA_DEPTH, nu))
    A = np.empty((AA_DEPTH, AA_DEPTH))
    rhs = np.empty(AA_DEPTH)
    gamma = np.empty(AA_DEPTH)
    step = np.empty(nu)
    defl_it = np.empty((n, 3))
    new_defl = np.empty((n, 3))
    k_new = np.empty(n)
    n_infl = np.empty(n, dtype=np.int64)
    T = np.empty((W, n))
    T_prev = np.empty((W, n))
    ratio = np.empty((W, n))
    length = np.empty((W, n))
    d_z = np.empty((W, n))
    d_t = np.empty((W, n))
    c = np.empty(n)
    s = np.empty(n)
    fa = np.empty(n)
    ft = np.empty(n)
    mz = np.empty(n)
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    after = np.empty((n, 3))
    tip = np.empty((4, 4))

    for b in range(lo, hi):
        Lb, EI, mu, wr = L_all[b], EI_all[b], mu_all[b], wire_radius_all[b]
        rl, bl = ring_length_all[b], base_length_all[b]
        P = pull[b]
        tscale = 1e-3
        for w in range(W):
            tscale = _maximum(tscale, P[w])
        # the iterate u = (κ_s·L, a/L, b/L, θ) per beam
        for g in range(n):
            u[g, 0] = kappa0[b, g] * Lb
            u[g, 1] = defl0[b, g, 0] / Lb
            u[g, 2] = defl0[b, g, 1] / Lb
            u[g, 3] = defl0[b, g, 2]
        T_prev[:, :] = tension0[b]
        use_aa = accelerate
        m_hist = 0
        res_prev = np.inf
        for it in range(1, max_iter + 1):
            for g in range(n):
                defl_it[g, 0] = u[g, 1] * Lb
                defl_it[g, 1] = u[g, 2] * Lb
                defl_it[g, 2] = u[g, 3]
            # the tensions of the current shape, then the end loads they and the weights make
            _segments(defl_it, wr, unit_t, c, s, d_z, d_t, length)
            _ring_ratios(d_z, d_t, c, s, mu, ratio)
            _tension_profile(P, memory[b], ratio, crosses, branch, T)
            _end_loads(T, wr, unit_t, d_z, d_t, c, s, fa, ft, mz)
            if has_ext:
                _external_end_loads(defl_it, tip_force_all[b], weights_all[b], rl, bl, odd, rot, pos, after, tip,
                                    fa, ft, mz)
            fallback = it > max_iter // 2
            beam_res = 0.0
            beam_bad = False
            for g in range(n):
                f, cphi, sphi, s0, c0 = force_frame(fa[g], ft[g])
                kk = math.sqrt(f / EI)
                k0 = u[g, 0] / Lb
                if not fallback:
                    # the beam's CEIS once at its current base curvature, one Newton step on
                    # θ'(L) = M/EI with the closed-form slope, the shape moved along its tangent
                    xi, zeta, th, kap_l, ni, slope, d_xi, d_zeta, d_th = ceis_tip(k0, Lb, kk, s0, c0)
                    gres = kap_l - mz[g] / EI
                    slope = slope if abs(slope) > 1e-12 else 1e-12
                    dk = _clip(-gres / slope, -2.0 / Lb, 2.0 / Lb)
                    kn = k0 + dk
                    r_g = abs(gres) * Lb
                    xi = xi + d_xi * dk
                    zeta = zeta + d_zeta * dk
                    th = th + d_th * dk
                else:  # fallback for hard cases: every beam solved to convergence at each sweep
                    kn, r_g = ceis_base_curvature(Lb, EI, fa[g], ft[g], mz[g] / EI, k0, 1e-12, 30)
                    xi, zeta, th, kap_l, ni = ceis_tip(kn, Lb, kk, s0, c0)[:5]
                if r_g != r_g:
                    beam_bad = True
                elif r_g > beam_res:
                    beam_res = r_g
                k_new[g] = kn
                n_infl[g] = ni
                new_defl[g, 0] = xi * cphi - zeta * sphi
                new_defl[g, 1] = xi * sphi + zeta * cphi
                new_defl[g, 2] = th
            if fallback:
                use_aa, m_hist = False, 0
            # G(u): the sweep's image of the iterate, and the residual
            change_d = 0.0
            bad = beam_bad
            for g in range(n):
                Gu[g, 0] = k_new[g] * Lb
                Gu[g, 1] = new_defl[g, 0] / Lb
                Gu[g, 2] = new_defl[g, 1] / Lb
                Gu[g, 3] = new_defl[g, 2]
                for j in range(4):
                    fres[4 * g + j] = Gu[g, j] - u[g, j]
                    if j > 0:
                        v = abs(fres[4 * g + j])
                        if v != v:
                            bad = True
                        elif v > change_d:
                            change_d = v
            change_T = 0.0
            for w in range(W):
                for g in range(n):
                    v = abs(T[w, g] - T_prev[w, g])
                    if v != v:
                        bad = True
                    elif v > change_T:
                        change_T = v
            change_T = change_T / tscale
            residual = max(max(change_T, change_d), beam_res)
            if bad or not math.isfinite(residual):
                residual = np.inf
            if residual <= tol or it == max_iter:
                T_out[b] = T
                for g in range(n):
                    defl_out[b, g] = new_defl[g]
                    kap_out[b, g] = k_new[g]
                    infl_out[b, g] = n_infl[g]
                    loads[b, g, 0], loads[b, g, 1], loads[b, g, 2] = fa[g], ft[g], mz[g]
                residual_out[b] = residual
                iterations[b] = it
                break
            # the next iterate: the plain sweep G(u), or the quasi-Newton step from the last
            # secant pairs (ΔF, ΔG) that best cancels the sweep's change f = G(u) − u
            for g in range(n):
                for j in range(4):
                    nxt[g, j] = Gu[g, j]
            if use_aa and m_hist > 0:
                for i in range(m_hist):
                    for q in range(nu):
                        dF[i, q] = fres[q] - F_hist[i, q]
                        dG[i, q] = Gu[q // 4, q % 4] - G_hist[i, q]
                trace = 0.0
                for i in range(m_hist):
                    for j in range(m_hist):
                        acc = 0.0
                        for q in range(nu):
                            acc += dF[i, q] * dF[j, q]
                        A[i, j] = acc
                    trace += A[i, i]
                    acc = 0.0
                    for q in range(nu):
                        acc += dF[i, q] * fres[q]
                    rhs[i] = acc
                for i in range(m_hist):
                    A[i, i] += 1e-12 * trace + 1e-300
                _solve_small(A, rhs, m_hist, gamma)
                finite = True
                for q in range(nu):
                    acc = Gu[q // 4, q % 4]
                    for i in range(m_hist):
                        acc -= gamma[i] * dG[i, q]
                    step[q] = acc
                    if not math.isfinite(acc):
                        finite = False
                # a step that is not finite, or an iterate worse than the last: plain sweep
                if finite and residual < 2.0 * res_prev:
                    for q in range(nu):
                        nxt[q // 4, q % 4] = step[q]
            if use_aa:
                for i in range(AA_DEPTH - 1, 0, -1):
                    F_hist[i] = F_hist[i - 1]
                    G_hist[i] = G_hist[i - 1]
                for q in range(nu):
                    F_hist[0, q] = fres[q]
                    G_hist[0, q] = Gu[q // 4, q % 4]
                m_hist = min(m_hist + 1, AA_DEPTH)
            res_prev = residual
            u[:, :] = nxt
            T_prev[:, :] = T

        # after the solve (ratio and length still hold the last sweep's): slip states, wire
        # shortening, locked edges, frames and centre line
        Tb = T_out[b]
        for w in range(W):
            short = 0.0
            for g in range(n):
                r = ratio[w, g]
                if r >= _LOCK:
                    locked[b] = True
                if crosses[w, g]:
                    short += Lb - length[w, g]
                    if branch == 0:
                        proximal = Tb[w, g + 1] if g < n - 1 else P[w]
                        mem = memory[b, w, g]
                        slip[b, w, g] = 1 if mem < proximal / r else (-1 if mem > proximal * r else 0)
                    else:
                        slip[b, w, g] = 1 if branch == 1 else -1
            shortening[b, w] = short
        _chain(defl_out[b], rl, bl, odd, rot, pos, after, tip)
        tips[b] = tip
        backbone[b, 1, 2] = bl
        for g in range(n):
            frames[b, g, :3, :3] = rot[g]
            frames[b, g, :3, 3] = pos[g]
            frames[b, g, 3, 3] = 1.0
            j = n - 1 - g  # points run from the proximal beam n to beam 1
            for i in range(3):
                backbone[b, 2 + 2 * j, i] = pos[g, i]
                backbone[b, 3 + 2 * j, i] = after[g, i]


@_jit
def solve_batch(pull, memory, tension0, defl0, kappa0, L_all, EI_all, mu_all, wire_radius_all, ring_length_all,
                base_length_all, unit_t, crosses, odd, tip_force_all, weights_all, branch, tol, max_iter,
                accelerate):  # pragma: no cover (compiled)
    """Every element's equilibrium (module docstring for the arguments), on the calling thread.
    Returns the arrays of ``NotchedTubeState`` with a flat leading axis B: segment_tension, slip,
    beam_deflection, base_curvature, inflection_points, beam_loads, ring_frames, tip_pose,
    backbone, wire_shortening, residual, locked, and the sweeps each element took."""
    B, W = pull.shape
    out = _outputs(B, W, unit_t.shape[1])
    _solve_range(0, B, out, pull, memory, tension0, defl0, kappa0, L_all, EI_all, mu_all, wire_radius_all,
                 ring_length_all, base_length_all, unit_t, crosses, odd, tip_force_all, weights_all, branch, tol,
                 max_iter, accelerate)
    return out


@numba.njit(cache=True, error_model="numpy", parallel=True)
def solve_batch_parallel(pull, memory, tension0, defl0, kappa0, L_all, EI_all, mu_all, wire_radius_all,
                         ring_length_all, base_length_all, unit_t, crosses, odd, tip_force_all, weights_all, branch,
                         tol, max_iter, accelerate, n_chunks):  # pragma: no cover (compiled)
    """:func:`solve_batch` with the elements split into ``n_chunks`` contiguous chunks solved on
    numba's threads: the same bits (each element is solved on its own)."""
    B, W = pull.shape
    out = _outputs(B, W, unit_t.shape[1])
    for c in numba.prange(n_chunks):
        _solve_range(c * B // n_chunks, (c + 1) * B // n_chunks, out, pull, memory, tension0, defl0, kappa0, L_all,
                     EI_all, mu_all, wire_radius_all, ring_length_all, base_length_all, unit_t, crosses, odd,
                     tip_force_all, weights_all, branch, tol, max_iter, accelerate)
    return out


@_jit
def elliptic_arrays(x, y, z, u, m1):  # pragma: no cover (compiled)
    """R_F(x, y, z), R_D(x, y, z), the AGM amplitude am(u | 1 − m1) and ``ell_am`` (with its
    Newton step near m = 1) elementwise over 1-D arrays: the tests compare them with scipy."""
    rf, rd = np.empty(x.size), np.empty(x.size)
    for i in range(x.size):
        rf[i] = carlson_rf(x[i], y[i], z[i])
        rd[i] = carlson_rd(x[i], y[i], z[i])
    am, am_newton = np.empty(u.size), np.empty(u.size)
    for i in range(u.size):
        am[i] = jacobi_amplitude(u[i], m1[i])
        am_newton[i] = ell_am(u[i], m1[i])
    return rf, rd, am, am_newton
