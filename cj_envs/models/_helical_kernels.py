"""The helical joint's frictionless statics compiled with numba (``joint_statics(..., engine="numba")``).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the numba engine is asked for (or ``engine="auto"`` finds numba installed).

:func:`joint_statics_rows` is a *mirror* of the frictionless path of
:func:`cj_envs.models.helical_joint.joint_statics` (eqs. 16-20 with the half-angle arc of
``_Arc.of``), one joint (row) at a time in scalar loops, with the same operations in the same
order; it is not a second model. ``tests/test_helical_numba.py`` runs both on random forces
(zero forces, both signs, per-row and shared coefficients) and requires them to agree to 1e-12:
that test is what keeps the two the same, so a change to the statics is made in both places.
:func:`series_statics_rows` mirrors the frictionless path of
:func:`~cj_envs.models.helical_joint.series_statics` (Fig. 16's two joints) the same way. The
friction path (``cable_mu`` > 0) has no kernel: it runs the numpy code.

Arguments (float64, C-contiguous): ``forces`` (n, 2) N; the coefficients ``bending_compliance``,
``axial_compliance``, ``l_0``, ``lever``, ``yield_per_newton`` as arrays of n rows (one per
joint) or of 1 row (shared). Returns theta (n,) rad, compression (n,) mm, yield_ratio (n,),
tip_position (n, 3) mm, tip_axis (n, 3), pulled (n, 2) mm — the fields of ``JointStatics``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy")
def joint_statics_rows(forces, bending_compliance, axial_compliance, l_0, lever,
                       yield_per_newton):  # pragma: no cover (compiled)
    """``joint_statics(forces, coefficients, friction=False)`` row by row (module docstring)."""
    n = forces.shape[0]
    # each coefficient has n rows (per joint) or 1 (shared): its own row index
    rb, ra, rl = bending_compliance.shape[0] == n, axial_compliance.shape[0] == n, l_0.shape[0] == n
    rv, ry = lever.shape[0] == n, yield_per_newton.shape[0] == n
    for rows in (bending_compliance.shape[0], axial_compliance.shape[0], l_0.shape[0], lever.shape[0],
                 yield_per_newton.shape[0]):
        if rows != n and rows != 1:
            raise ValueError("joint_statics: a coefficient has neither one row per joint nor one row")
    theta = np.empty(n)
    compression = np.empty(n)
    yield_ratio = np.empty(n)
    tip = np.empty((n, 3))
    axis = np.empty((n, 3))
    pulled = np.empty((n, 2))
    for e in range(n):
        bc = bending_compliance[e if rb else 0]
        fx, fy = forces[e, 0], forces[e, 1]
        f_xy = math.hypot(fx, fy)
        th = bc * f_xy
        y = axial_compliance[e if ra else 0] * (abs(fx) + abs(fy))
        # the arc (``_Arc.of``): bending vector κ = dθ/dF (fx, fy), length l_0 − y, half angle
        kx, ky = bc * fx, bc * fy
        length = l_0[e if rl else 0] - y
        half = 0.5 * th + 1e-300
        sin_h = math.sin(half)
        s = sin_h / half
        m = s * math.cos(half)
        k2 = 0.5 * s * s
        g = length * k2
        tip[e, 0], tip[e, 1], tip[e, 2] = g * kx, g * ky, length * m
        axis[e, 0], axis[e, 1], axis[e, 2] = m * kx, m * ky, 1.0 - 2.0 * sin_h * sin_h
        # the pulled cable of each pair: copysign(y, f_k) + (D/2) dθ/dF · f_k
        lv = lever[e if rv else 0]
        pulled[e, 0] = math.copysign(y, fx) + lv * fx
        pulled[e, 1] = math.copysign(y, fy) + lv * fy
        theta[e], compression[e], yield_ratio[e] = th, y, yield_per_newton[e if ry else 0] * f_xy
    return theta, compression, yield_ratio, tip, axis, pulled


@numba.njit(cache=True, error_model="numpy", inline="always")
def _at(a, e):  # pragma: no cover (compiled)
    """Row ``e`` of a coefficient of n rows, or its one shared row."""
    return a[e] if a.shape[0] > 1 else a[0]


@numba.njit(cache=True, error_model="numpy")
def series_statics_rows(forces, p_bc, p_ac, p_l0, p_lever, p_ypn, d_bc, d_ac, d_l0, d_lever, d_ypn, cos_offset,
                        sin_offset, spacer_length):  # pragma: no cover (compiled)
    """``series_statics(forces, coefficients, friction=False)`` row by row: ``forces`` (n, 4) N,
    the proximal (``p_``) and distal (``d_``) joints' coefficients and the mount's (n or 1 rows).
    Returns theta, compression, yield_ratio (n, 2), proximal_end, tip_position, tip_axis (n, 3)
    and pulled (n, 4), the fields of ``SeriesStatics``."""
    n = forces.shape[0]
    for a in (p_bc, p_ac, p_l0, p_lever, p_ypn, d_bc, d_ac, d_l0, d_lever, d_ypn, cos_offset, sin_offset,
              spacer_length):
        if a.shape[0] != n and a.shape[0] != 1:
            raise ValueError("series_statics: a coefficient has neither one row per series nor one row")
    theta = np.empty((n, 2))
    compression = np.empty((n, 2))
    yield_ratio = np.empty((n, 2))
    proximal_end = np.empty((n, 3))
    tip = np.empty((n, 3))
    axis = np.empty((n, 3))
    pulled = np.empty((n, 4))
    for e in range(n):
        co, so = _at(cos_offset, e), _at(sin_offset, e)
        f0, f1, fx2, fy2 = forces[e, 0], forces[e, 1], forces[e, 2], forces[e, 3]
        # the loads (``_series_loads``): the distal cables turned into the proximal frame add to its own
        bx = f0 + co * fx2 - so * fy2
        by = f1 + so * fx2 + co * fy2
        axial2 = abs(fx2) + abs(fy2)
        axial1 = abs(f0) + abs(f1) + axial2
        fxy1, fxy2 = math.hypot(bx, by), math.hypot(fx2, fy2)
        pbc, dbc = _at(p_bc, e), _at(d_bc, e)
        th1, th2 = pbc * fxy1, dbc * fxy2
        y1, y2 = _at(p_ac, e) * axial1, _at(d_ac, e) * axial2
        # the two arcs (``_Arc.of``): proximal bent by (bx, by), distal by its own cables
        kx1, ky1, len1 = pbc * bx, pbc * by, _at(p_l0, e) - y1
        kx2, ky2, len2 = dbc * fx2, dbc * fy2, _at(d_l0, e) - y2
        half1 = 0.5 * th1 + 1e-300
        sh1 = math.sin(half1)
        s1 = sh1 / half1
        m1 = s1 * math.cos(half1)
        k21 = 0.5 * s1 * s1
        g1, ax1, ct1 = len1 * k21, len1 * m1, 1.0 - 2.0 * sh1 * sh1
        half2 = 0.5 * th2 + 1e-300
        sh2 = math.sin(half2)
        s2 = sh2 / half2
        m2 = s2 * math.cos(half2)
        k22 = 0.5 * s2 * s2
        g2, ax2, ct2 = len2 * k22, len2 * m2, 1.0 - 2.0 * sh2 * sh2
        # the distal end and axis turned by the mount, above the spacer, then by the proximal arc
        p0, p1, p2 = g2 * kx2, g2 * ky2, ax2
        v0, v1, v2 = co * p0 - so * p1, so * p0 + co * p1, p2 + _at(spacer_length, e)
        sv = kx1 * v0 + ky1 * v1
        w = m1 * v2 - k21 * sv
        e0, e1, e2 = g1 * kx1, g1 * ky1, ax1
        proximal_end[e, 0], proximal_end[e, 1], proximal_end[e, 2] = e0, e1, e2
        tip[e, 0], tip[e, 1], tip[e, 2] = e0 + (v0 + kx1 * w), e1 + (v1 + ky1 * w), e2 + (ct1 * v2 - m1 * sv)
        a0, a1, a2 = m2 * kx2, m2 * ky2, ct2
        u0, u1, u2 = co * a0 - so * a1, so * a0 + co * a1, a2
        su = kx1 * u0 + ky1 * u1
        wu = m1 * u2 - k21 * su
        axis[e, 0], axis[e, 1], axis[e, 2] = u0 + kx1 * wu, u1 + ky1 * wu, ct1 * u2 - m1 * su
        # the pulled cable of each pair; the distal ones shorten over both joints
        l1, l2 = _at(p_lever, e), _at(d_lever, e)
        y_both = y1 + y2
        pulled[e, 0] = math.copysign(y1, f0) + l1 * bx
        pulled[e, 1] = math.copysign(y1, f1) + l1 * by
        pulled[e, 2] = math.copysign(y_both, fx2) + l1 * (bx * co + by * so) + l2 * fx2
        pulled[e, 3] = math.copysign(y_both, fy2) + l1 * (by * co - bx * so) + l2 * fy2
        theta[e, 0], theta[e, 1] = th1, th2
        compression[e, 0], compression[e, 1] = y1, y2
        yield_ratio[e, 0], yield_ratio[e, 1] = _at(p_ypn, e) * fxy1, _at(d_ypn, e) * fxy2
    return theta, compression, yield_ratio, proximal_end, tip, axis, pulled
