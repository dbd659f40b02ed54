"""The hybrid arm's PCC statics solve compiled with numba (``solve_statics(..., engine="numba")``).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the numba engine is asked for (or ``engine="auto"`` finds numba installed).

:func:`solve_rows` solves rows of a batch, one problem at a time in scalar loops, without
the GIL (the caller spreads a large batch over threads). It is a *mirror* of the numpy
reference in :mod:`cj_envs.models.hybrid_arm`, not a second model: each function below carries
the name of the numpy code whose formulas it evaluates, in the same order and with the same
special cases -- ``_arc_coefficients`` (its Taylor series below θ = 0.25 rad),
``_PCCStatics.residual`` and ``_external`` (shafts through the chord lengths; weights and tip
load through the kinematic chain), ``_fd_jacobian``, ``_inverse`` (LU with partial pivoting,
written out; a problem whose fresh Jacobian is singular goes back to the numpy engine, whose
pseudo-inverse step it then takes), ``_newton_step``, ``_broyden_update``, the iteration of ``_newton_batch``
(estimated-inverse trial step kept when it halves |r|, else a fresh Jacobian and a backtracking
line search), and the frames of ``_PCCStatics.frames`` with the wrist's D-H chain of
``wrist_kinematics``. MINPACK's fallback for the problems left unconverged is not here: the
caller runs the numpy one on those.
``tests/test_hybrid_arm_numba.py`` checks residuals, whole solves (cold, warm-started walks,
batched randomized params, loads) and the envs against the numpy engine: that test is what
keeps the two the same, so a change to the physics is made in both places and the test shows
that it was.

Compiled kernels are cached on disk (numba's ``cache=True``): the first process compiles, later
ones load the machine code.

Arguments of :func:`solve_rows` (float64 C-contiguous; B problems, n units, m shafts,
k = 2n): the rows ``lo``..``hi`` to solve; ``phi`` (B, k) rad, the starting rotation vectors,
and ``H`` (B, k, k), the inverse-Jacobian estimates (a non-finite entry: none), both iterated in
place; ``per_unit`` (B, 3, n) or (1, 3, n) for all alike: stiffness EI/ℓ (N·mm/rad), disk
weights (N) and the y force distal to each unit (N); ``unit_tensions`` (B, n, m) N; ``scal``
(B, 16): ℓ, wiring radius (mm), wrist weight (N), tip force (N) and couple (N·mm) in the base
frame, wrist pitch, roll, grip (rad), pitch link, jaw and wrist lengths, base z (insertion +
base length) (mm); the layout ``sum_coef`` (m, 6), ``w_coef`` (2, m) of
``hybrid_arm._shaft_coefficients``; the fixed wrist rotations ``wrist_base`` (4, 4),
``tip_rot`` (3, 3); ``tol``, ``max_iter``; the outputs ``res`` (B,), ``iters`` (B,) int64
(−1: handed back, singular Jacobian), ``frames`` (B, n+1, 4, 4), ``tip``, ``pitch_f``,
``roll_f`` (B, 4, 4), ``jaws`` (B, 2, 3).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_FD_STEP = 1e-7  # = hybrid_arm._FD_STEP
_MAX_STEP = 0.5  # = hybrid_arm._MAX_STEP
_HALF_PI = math.pi / 2.0

_jit = numba.njit(cache=True, error_model="numpy")


# ------------------------------------------------------------------------------------------
# the arc (hybrid_arm._arc_coefficients)
# ------------------------------------------------------------------------------------------


@_jit
def arc_coefficients(t):  # pragma: no cover (compiled)
    """(S, A, B, A1, B1) of t = θ²: the series below t = 0.0625, else the closed forms."""
    if t < 0.0625:
        return (1.0 + (-1 / 6 + (1 / 120 + (-1 / 5040 + (1 / 362880) * t) * t) * t) * t,
                0.5 + (-1 / 24 + (1 / 720 + (-1 / 40320 + (1 / 3628800) * t) * t) * t) * t,
                1 / 6 + (-1 / 120 + (1 / 5040 + (-1 / 362880 + (1 / 39916800) * t) * t) * t) * t,
                -1 / 12 + (1 / 180 + (-1 / 6720 + (1 / 453600 + (-1 / 47900160) * t) * t) * t) * t,
                -1 / 60 + (1 / 1260 + (-1 / 60480 + (1 / 4989600 + (-1 / 622702080) * t) * t) * t) * t)
    th = math.sqrt(t)
    s, c = math.sin(th), math.cos(th)
    th2 = th * th
    th4 = th2 * th2
    return (s / th, (1 - c) / th2, (th - s) / (th2 * th), (th * s - 2 + 2 * c) / th4,
            ((1 - c) * th - 3 * th + 3 * s) / (th4 * th))


@_jit
def _matmul4(a, b, out):  # pragma: no cover (compiled)
    for i in range(4):
        for j in range(4):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j] + a[i, 3] * b[3, j]


@_jit
def _chain_3x4(phi, ell, cf, T):  # pragma: no cover (compiled)
    """The rotations and centres T[:, :3, :4] of hybrid_arm._chain4 (of _unit_transforms) for φ
    (k,) with each unit's arc coefficients ``cf`` (n, 5): the 4 × 4 products without their last
    row, which is (0, 0, 0, 1)."""
    n = cf.shape[0]
    for i in range(3):
        for c in range(4):
            T[0, i, c] = 1.0 if i == c else 0.0
    for j in range(n):
        px, py = phi[2 * j], phi[2 * j + 1]
        t = px * px + py * py
        S, A, Bc = cf[j, 0], cf[j, 1], cf[j, 2]
        Apx, Apy = A * px, A * py
        u00, u01, u02 = 1.0 - Apy * py, Apx * py, S * py
        u10, u11, u12 = Apx * py, 1.0 - Apx * px, -S * px
        u20, u21, u22 = -S * py, S * px, 1.0 - A * t
        u03, u13, u23 = ell * A * py, -ell * A * px, ell * (1.0 - Bc * t)
        a, o = T[j], T[j + 1]
        for i in range(3):
            a0, a1, a2 = a[i, 0], a[i, 1], a[i, 2]
            o[i, 0] = a0 * u00 + a1 * u10 + a2 * u20
            o[i, 1] = a0 * u01 + a1 * u11 + a2 * u21
            o[i, 2] = a0 * u02 + a1 * u12 + a2 * u22
            o[i, 3] = a0 * u03 + a1 * u13 + a2 * u23 + a[i, 3]


@_jit
def chain(phi, ell, T, cf):  # pragma: no cover (compiled)
    """hybrid_arm._chain_from_units of one problem: disk frames T (n+1, 4, 4) of φ (k,) in the base
    frame (``cf`` (n, 5) scratch)."""
    n = T.shape[0] - 1
    for j in range(n):
        px, py = phi[2 * j], phi[2 * j + 1]
        cf[j, 0], cf[j, 1], cf[j, 2], cf[j, 3], cf[j, 4] = arc_coefficients(px * px + py * py)
    _chain_3x4(phi, ell, cf, T)
    for j in range(n + 1):
        T[j, 3, 0] = 0.0
        T[j, 3, 1] = 0.0
        T[j, 3, 2] = 0.0
        T[j, 3, 3] = 1.0


# ------------------------------------------------------------------------------------------
# the residual (hybrid_arm._PCCStatics.residual and _external)
# ------------------------------------------------------------------------------------------


@_jit
def residual(phi, stiffness, unit_tensions, ell, r, sum_coef, w_coef, disk_weight, wrist_weight, tip_force,
             tip_couple, distal_fy, tip_local, centroid_local, loaded, lateral, T, cf, ext, out):  # pragma: no cover
    """(*) of one problem at φ (k,) into ``out`` (k,), N·mm; ``T`` (n+1, 4, 4), ``cf`` (n, 5) and
    ``ext`` (n, 6) are scratch (the chain, each unit's arc coefficients, the external loads)."""
    n, m = unit_tensions.shape
    for j in range(n):  # each unit's S, A, B, A1, B1 once, for the chain and the equations
        px, py = phi[2 * j], phi[2 * j + 1]
        cf[j, 0], cf[j, 1], cf[j, 2], cf[j, 3], cf[j, 4] = arc_coefficients(px * px + py * py)
    if loaded:
        _chain_3x4(phi, ell, cf, T)  # (T's last rows are not used here)
        # moments of the distal weights about the base frame's origin, then about disk j−1
        mx_acc = 0.0
        mz_acc = 0.0
        Rn = T[n]
        cx = Rn[0, 3] + Rn[0, 0] * centroid_local[0] + Rn[0, 1] * centroid_local[1] + Rn[0, 2] * centroid_local[2]
        cz = Rn[2, 3] + Rn[2, 0] * centroid_local[0] + Rn[2, 1] * centroid_local[1] + Rn[2, 2] * centroid_local[2]
        tx = Rn[0, 3] + Rn[0, 0] * tip_local[0] + Rn[0, 1] * tip_local[1] + Rn[0, 2] * tip_local[2]
        ty = Rn[1, 3] + Rn[1, 0] * tip_local[0] + Rn[1, 1] * tip_local[1] + Rn[1, 2] * tip_local[2]
        tz = Rn[2, 3] + Rn[2, 0] * tip_local[0] + Rn[2, 1] * tip_local[1] + Rn[2, 2] * tip_local[2]
        c0 = ty * tip_force[2] - tz * tip_force[1] + tip_couple[0]
        c1 = tz * tip_force[0] - tx * tip_force[2] + tip_couple[1]
        c2 = tx * tip_force[1] - ty * tip_force[0] + tip_couple[2]
        c0 += wrist_weight * cz
        c2 -= wrist_weight * cx
        Fx, Fz = tip_force[0], tip_force[2]
        for j in range(n - 1, -1, -1):
            mx_acc += disk_weight[j] * T[j + 1, 2, 3]
            mz_acc += disk_weight[j] * T[j + 1, 0, 3]
            Fy = distal_fy[j]
            q0, q1, q2 = T[j, 0, 3], T[j, 1, 3], T[j, 2, 3]
            Mx = mx_acc + c0 - (q1 * Fz - q2 * Fy)
            My = c1 - (q2 * Fx - q0 * Fz)
            Mz = -mz_acc + c2 - (q0 * Fy - q1 * Fx)
            Rb = T[j]
            for a in range(3):
                ext[j, 3 + a] = Mx * Rb[0, a] + My * Rb[1, a] + Mz * Rb[2, a]
                if lateral:
                    ext[j, a] = Fx * Rb[0, a] + Fy * Rb[1, a] + Fz * Rb[2, a]
                else:
                    ext[j, a] = Fy * Rb[1, a]
    for j in range(n):
        px, py = phi[2 * j], phi[2 * j + 1]
        t = px * px + py * py
        S, A, Bc, A1, B1 = cf[j, 0], cf[j, 1], cf[j, 2], cf[j, 3], cf[j, 4]
        Apx, Apy = A * px, A * py
        one_Bt = 1.0 - Bc * t
        pux, puy, puz = ell * Apy, -ell * Apx, ell * one_Bt
        E = Apx * Apx + Apy * Apy + S * one_Bt
        pp = pux * pux + puy * puy + puz * puz
        a2 = 2.0 * r * r * A
        b2 = 2.0 * r * ell * E
        k0 = k1 = k2 = k3 = k4 = k5 = 0.0
        for s in range(m):
            if unit_tensions[j, s] == 0.0:  # a shaft that ends before this unit (or is slack) adds exactly 0
                continue
            w = py * w_coef[0, s] + px * w_coef[1, s]
            g = unit_tensions[j, s] / math.sqrt(pp + w * (a2 * w - b2))
            k0 += g * sum_coef[s, 0]
            k1 += g * sum_coef[s, 1]
            k2 += g * sum_coef[s, 2]
            k3 += g * sum_coef[s, 3]
            k4 += g * sum_coef[s, 4]
            k5 += g * sum_coef[s, 5]
        q = r * (k2 * px - k1 * py)
        fx, fy, fz = k0 * pux + Apy * q, k0 * puy - Apx * q, k0 * puz + S * q
        rS = r * S
        az = k1 * puz + rS * (k4 * px - k3 * py)
        bz = k2 * puz + rS * (k5 * px - k4 * py)
        ay = k1 * puy + r * Apx * (k3 * py - k4 * px)
        bx = k2 * pux + r * Apy * (k5 * px - k4 * py)
        mx, my, mz = -r * bz, r * az, -r * (ay - bx)
        fx, fy, fz = -fx, -fy, -fz
        if loaded:
            fx, fy, fz = fx + ext[j, 0], fy + ext[j, 1], fz + ext[j, 2]
            mx, my, mz = mx + ext[j, 3], my + ext[j, 4], mz + ext[j, 5]
        nx = mx - (puy * fz - puz * fy)
        ny = my - (puz * fx - pux * fz)
        nz = mz - (pux * fy - puy * fx)
        Bxy = Bc * px * py
        A1xy = A1 * px * py
        dz = -(B1 * t + 2.0 * Bc)
        Qx = ((1.0 - Bc * py * py) * nx + Bxy * ny - Apy * nz
              + ell * (A1xy * fx - (A + A1 * px * px) * fy + dz * px * fz))
        Qy = (Bxy * nx + (1.0 - Bc * px * px) * ny + Apx * nz
              + ell * ((A + A1 * py * py) * fx - A1xy * fy + dz * py * fz))
        out[2 * j] = stiffness[j] * px - Qx
        out[2 * j + 1] = stiffness[j] * py - Qy


# ------------------------------------------------------------------------------------------
# linear algebra of the quasi-Newton iteration (_inverse, _newton_step, _broyden_update)
# ------------------------------------------------------------------------------------------


@_jit
def _inverse(J, H, LU, perm):  # pragma: no cover (compiled)
    """H = J⁻¹ by LU with partial pivoting (LAPACK's pivots, as np.linalg.inv; equal to rounding);
    returns False, H untouched, when J is singular (an exact zero pivot: np.linalg.inv's
    LinAlgError, where hybrid_arm._inverse takes the pseudo-inverse). A J that is not finite
    gives H = NaN, as np.linalg.inv does. ``LU`` (k, k), ``perm`` (k,) int64 are scratch."""
    k = J.shape[0]
    for i in range(k):
        for j in range(k):
            if not math.isfinite(J[i, j]):
                H[:, :] = np.nan
                return True
    LU[:, :] = J
    for i in range(k):
        perm[i] = i
    for c in range(k):
        p = c
        best = abs(LU[c, c])
        for i in range(c + 1, k):
            if abs(LU[i, c]) > best:
                best = abs(LU[i, c])
                p = i
        if not best > 0.0:
            return False
        if p != c:
            for j in range(k):
                LU[c, j], LU[p, j] = LU[p, j], LU[c, j]
            perm[c], perm[p] = perm[p], perm[c]
        inv_pivot = 1.0 / LU[c, c]
        for i in range(c + 1, k):
            f = LU[i, c] * inv_pivot
            LU[i, c] = f
            for j in range(c + 1, k):
                LU[i, j] -= f * LU[c, j]
    for col in range(k):  # solve L U x = P e_col for each column of the inverse
        for i in range(k):
            acc = 1.0 if perm[i] == col else 0.0
            for j in range(i):
                acc -= LU[i, j] * H[j, col]
            H[i, col] = acc
        for i in range(k - 1, -1, -1):
            acc = H[i, col]
            for j in range(i + 1, k):
                acc -= LU[i, j] * H[j, col]
            H[i, col] = acc / LU[i, i]
    return True


@_jit
def _row_dot(H, i, v):  # pragma: no cover (compiled)
    """H[i] · v with four partial sums (the products' latency, not their count, bounds one sum)."""
    k = v.shape[0]
    a0 = a1 = a2 = a3 = 0.0
    j = 0
    while j + 4 <= k:
        a0 += H[i, j] * v[j]
        a1 += H[i, j + 1] * v[j + 1]
        a2 += H[i, j + 2] * v[j + 2]
        a3 += H[i, j + 3] * v[j + 3]
        j += 4
    while j < k:
        a0 += H[i, j] * v[j]
        j += 1
    return (a0 + a1) + (a2 + a3)


@_jit
def _newton_step(H, r, dx):  # pragma: no cover (compiled)
    """dx = −H r scaled so that no unit's rotation vector moves by more than _MAX_STEP (0 if not finite)."""
    k = r.shape[0]
    big = 0.0
    finite = True
    for i in range(k):
        dx[i] = -_row_dot(H, i, r)
        if math.isfinite(dx[i]):
            big = max(big, abs(dx[i]))
        else:
            finite = False
    if not finite:
        dx[:] = 0.0
        return
    scale = _MAX_STEP / max(big, _MAX_STEP)
    for i in range(k):
        dx[i] *= scale


@_jit
def _broyden_update(H, s, y, Hy, sH):  # pragma: no cover (compiled)
    """Broyden's good update of the inverse estimate H in place (Sherman-Morrison); skipped when
    near-singular. ``Hy``, ``sH`` (k,) are scratch."""
    k = s.shape[0]
    sH[:] = 0.0
    for i in range(k):
        Hy[i] = _row_dot(H, i, y)
        si = s[i]
        for j in range(k):
            sH[j] += si * H[i, j]
    denom = 0.0
    ns = 0.0
    nh = 0.0
    for i in range(k):
        denom += s[i] * Hy[i]
        ns += s[i] * s[i]
        nh += Hy[i] * Hy[i]
    if not abs(denom) > 1e-12 * math.sqrt(ns) * math.sqrt(nh):
        return
    coef = 1.0 / denom
    for i in range(k):
        a = (s[i] - Hy[i]) * coef
        for j in range(k):
            H[i, j] += a * sH[j]


@_jit
def _norm(v):  # pragma: no cover (compiled)
    acc = 0.0
    for x in v:
        acc += x * x
    return math.sqrt(acc)


@_jit
def _max_abs(v):  # pragma: no cover (compiled)
    out = 0.0
    for x in v:
        out = max(out, abs(x))
    return out


@_jit
def _all_finite(v):  # pragma: no cover (compiled)
    for x in v:
        if not math.isfinite(x):
            return False
    return True


# ------------------------------------------------------------------------------------------
# the wrist (hybrid_arm.wrist_kinematics on the distal disk's own frame)
# ------------------------------------------------------------------------------------------


@_jit
def _dh(theta, d, a, alpha, out):  # pragma: no cover (compiled)
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = ct, -st * ca, st * sa, a * ct
    out[1, 0], out[1, 1], out[1, 2], out[1, 3] = st, ct * ca, -ct * sa, a * st
    out[2, 0], out[2, 1], out[2, 2], out[2, 3] = 0.0, sa, ca, d
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = 0.0, 0.0, 0.0, 1.0


@_jit
def wrist_local(pitch, roll, grip, link, jaw, wrist_length, wrist_base, tip_rot, T1, T2, tip, jaws,
                centroid):  # pragma: no cover (compiled)
    """The wrist's pitch and roll frames T1, T2, tip frame (4, 4), jaw points (2, 3) and centroid (3,)
    on the distal disk's frame (wrist_kinematics(I, ...))."""
    dh = np.empty((4, 4))
    _dh(pitch + _HALF_PI, 0.0, 0.0, _HALF_PI, dh)
    _matmul4(wrist_base, dh, T1)
    _dh(roll, link, 0.0, _HALF_PI, dh)
    _matmul4(T1, dh, T2)
    half = grip / 2.0
    ca, sa = jaw * math.cos(half), jaw * math.sin(half)
    for i in range(3):
        for j in range(3):
            tip[i, j] = T2[i, 0] * tip_rot[0, j] + T2[i, 1] * tip_rot[1, j] + T2[i, 2] * tip_rot[2, j]
        along = ca * T2[i, 1]
        across = sa * T2[i, 0]
        tip[i, 3] = T2[i, 3] + along
        jaws[0, i] = T2[i, 3] + along - across
        jaws[1, i] = T2[i, 3] + along + across
        centroid[i] = T1[i, 3] + 0.5 * wrist_length * T1[i, 2]
        tip[3, i] = 0.0
    tip[3, 3] = 1.0


# ------------------------------------------------------------------------------------------
# the solve of one problem (hybrid_arm._newton_batch) and the batch
# ------------------------------------------------------------------------------------------


@_jit
def solve_one(phi, H, stiffness, unit_tensions, ell, r, sum_coef, w_coef, disk_weight, wrist_weight, tip_force,
              tip_couple, distal_fy, tip_local, centroid_local, tol, max_iter, T, cf, ext, vec, J, LU,
              perm):  # pragma: no cover (compiled)
    """_newton_batch for one problem: iterates φ (k,) and H (k, k) in place; returns (max |r|,
    iterations), or (NaN, −1) when a fresh Jacobian is singular (the caller then solves that
    problem again from its start on the numpy engine). Scratch: ``T`` (n+1, 4, 4), ``cf``
    (n, 5), ``ext`` (n, 6), ``vec`` (8, k), ``J``, ``LU`` (k, k), ``perm`` (k,) int64.

    An estimate H counts as given when H[0, 0] is finite (a problem without one has a row of
    NaN); one with a non-finite entry elsewhere takes a zero trial step (_newton_step), which
    cannot halve |r|, so it is refreshed in the same iteration: the numpy engine's path."""
    n = unit_tensions.shape[0]
    k = 2 * n
    loaded = wrist_weight != 0.0
    for j in range(n):
        loaded = loaded or disk_weight[j] != 0.0
    for a in range(3):
        loaded = loaded or tip_force[a] != 0.0 or tip_couple[a] != 0.0
    lateral = tip_force[0] != 0.0 or tip_force[2] != 0.0
    has_h = math.isfinite(H[0, 0])
    r_, rn, dx, xt, Fc, y, Hy, sH = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5], vec[6], vec[7]
    residual(phi, stiffness, unit_tensions, ell, r, sum_coef, w_coef, disk_weight, wrist_weight, tip_force,
             tip_couple, distal_fy, tip_local, centroid_local, loaded, lateral, T, cf, ext, r_)
    if not _all_finite(r_):
        return math.inf, 0
    res = _max_abs(r_)
    iters = 0
    for _ in range(max_iter):
        if not res > tol:
            break
        iters += 1
        norm0 = _norm(r_)
        refresh = not has_h
        if has_h:  # a step with the estimated inverse Jacobian
            _newton_step(H, r_, dx)
            for i in range(k):
                xt[i] = phi[i] + dx[i]
            residual(xt, stiffness, unit_tensions, ell, r, sum_coef, w_coef, disk_weight, wrist_weight, tip_force,
                     tip_couple, distal_fy, tip_local, centroid_local, loaded, lateral, T, cf, ext, rn)
            if _all_finite(rn) and _norm(rn) < 0.5 * norm0:
                for i in range(k):
                    y[i] = rn[i] - r_[i]
                _broyden_update(H, dx, y, Hy, sH)
                phi[:] += dx
                r_[:] = rn
                res = _max_abs(rn)
            else:
                refresh = True
        if refresh:  # a fresh Jacobian and a line search
            for c in range(k):  # _fd_jacobian
                xt[:] = phi
                xt[c] = phi[c] + _FD_STEP
                residual(xt, stiffness, unit_tensions, ell, r, sum_coef, w_coef, disk_weight, wrist_weight,
                         tip_force, tip_couple, distal_fy, tip_local, centroid_local, loaded, lateral, T, cf, ext, Fc)
                for i in range(k):
                    J[i, c] = (Fc[i] - r_[i]) / _FD_STEP
            if not _inverse(J, H, LU, perm):  # singular: the numpy engine solves this one (its pinv)
                return math.nan, -1
            has_h = True
            _newton_step(H, r_, dx)
            step = 1.0
            found = False
            while step >= 1.0 / 1024:
                for i in range(k):
                    xt[i] = phi[i] + step * dx[i]
                residual(xt, stiffness, unit_tensions, ell, r, sum_coef, w_coef, disk_weight, wrist_weight,
                         tip_force, tip_couple, distal_fy, tip_local, centroid_local, loaded, lateral, T, cf, ext, rn)
                if _all_finite(rn) and _norm(rn) < (1.0 - 1e-4 * step) * norm0:
                    found = True
                    break
                step /= 2.0
            if not found:
                break  # no descent along the Newton direction: give up here
            for i in range(k):
                dx[i] *= step
                y[i] = rn[i] - r_[i]
            _broyden_update(H, dx, y, Hy, sH)
            phi[:] += dx
            r_[:] = rn
            res = _max_abs(rn)
    return res, iters


@numba.njit(cache=True, error_model="numpy", nogil=True)
def solve_rows(lo, hi, phi, H, per_unit, unit_tensions, scal, sum_coef, w_coef, wrist_base, tip_rot, tol, max_iter,
               res, iters, frames, tip, pitch_f, roll_f, jaws):  # pragma: no cover (compiled)
    """Problems lo..hi−1 of the batch (module docstring): for each its wrist, its solve (φ and H
    in place) and its frames (_PCCStatics.frames). Releases the GIL, so threads can share a batch."""
    n = per_unit.shape[2]
    T1 = np.empty((4, 4))
    T2 = np.empty((4, 4))
    tip_l = np.empty((4, 4))
    jaws_l = np.empty((2, 3))
    centroid = np.empty(3)
    k = phi.shape[1]
    T = np.empty((n + 1, 4, 4))
    cf = np.empty((n, 5))
    ext = np.empty((n, 6))
    vec = np.empty((8, k))
    J = np.empty((k, k))
    LU = np.empty((k, k))
    perm = np.empty(k, dtype=np.int64)
    shared = per_unit.shape[0] == 1  # one row for every problem
    for b in range(lo, hi):
        sc = scal[b]
        pu = per_unit[0] if shared else per_unit[b]
        wrist_local(sc[9], sc[10], sc[11], sc[12], sc[13], sc[14], wrist_base, tip_rot, T1, T2, tip_l, jaws_l,
                    centroid)
        res[b], iters[b] = solve_one(phi[b], H[b], pu[0], unit_tensions[b], sc[0], sc[1], sum_coef, w_coef, pu[1],
                                     sc[2], sc[3:6], sc[6:9], pu[2], tip_l[:3, 3].copy(), centroid, tol, max_iter, T,
                                     cf, ext, vec, J, LU, perm)
        F = frames[b]
        chain(phi[b], sc[0], F, cf)
        for j in range(n + 1):
            F[j, 2, 3] += sc[15]
        D = F[n]
        _matmul4(D, tip_l, tip[b])
        _matmul4(D, T1, pitch_f[b])
        _matmul4(D, T2, roll_f[b])
        for q in range(2):
            for i in range(3):
                jaws[b, q, i] = D[i, 0] * jaws_l[q, 0] + D[i, 1] * jaws_l[q, 1] + D[i, 2] * jaws_l[q, 2] + D[i, 3]


@_jit
def residual_batch(phi, per_unit, unit_tensions, scal, sum_coef, w_coef, wrist_base,
                   tip_rot):  # pragma: no cover (compiled)
    """(*) of B problems at φ (B, k) (for the tests: the residual alone, against the numpy one)."""
    B, k = phi.shape
    n = k // 2
    out = np.empty((B, k))
    T = np.empty((n + 1, 4, 4))
    cf = np.empty((n, 5))
    ext = np.empty((n, 6))
    T1 = np.empty((4, 4))
    T2 = np.empty((4, 4))
    tip_l = np.empty((4, 4))
    jaws_l = np.empty((2, 3))
    centroid = np.empty(3)
    for b in range(B):
        sc = scal[b]
        wrist_local(sc[9], sc[10], sc[11], sc[12], sc[13], sc[14], wrist_base, tip_rot, T1, T2, tip_l, jaws_l,
                    centroid)
        loaded = sc[2] != 0.0 or np.any(per_unit[b, 1] != 0.0) or np.any(sc[3:9] != 0.0)
        lateral = sc[3] != 0.0 or sc[5] != 0.0
        residual(phi[b], per_unit[b, 0], unit_tensions[b], sc[0], sc[1], sum_coef, w_coef, per_unit[b, 1], sc[2],
                 sc[3:6], sc[6:9], per_unit[b, 2], tip_l[:3, 3].copy(), centroid, loaded, lateral, T, cf, ext, out[b])
    return out


#: the scal columns: ell, radius, wrist weight, tip force (3), tip couple (3), pitch, roll, grip,
#: pitch link, jaw, wrist length, base z
SCALARS = 16
