"""The helical joint's frictionless statics compiled with numba (``joint_statics(..., engine="numba")``).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the numba engine is asked for (or ``engine="auto"`` finds numba installed).

:func:`joint_statics_rows` is a *mirror* of the frictionless path of
:func:`cj_envs.models.helical_joint.joint_statics` (eqs. 16-20 with the half-angle arc of
``_Arc.of``), one joint (row) at a time in scalar loops, with the same operations in the same
order; it is not a second model. ``tests/test_helical_numba.py`` runs both on random forces
(zero forces, both signs, per-row and shared coefficients) and requires them to agree to 1e-12:
that test is what keeps the two the same, so a change to the statics is made in both places.
The friction path (``cable_mu`` > 0) and the series have no kernel: they run the numpy code.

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
        s = math.sin(half) / half
        m = s * math.cos(half)
        k2 = 0.5 * s * s
        g = length * k2
        tip[e, 0], tip[e, 1], tip[e, 2] = g * kx, g * ky, length * m
        axis[e, 0], axis[e, 1], axis[e, 2] = m * kx, m * ky, math.cos(th)
        # the pulled cable of each pair: copysign(y, f_k) + (D/2) dθ/dF · f_k
        lv = lever[e if rv else 0]
        pulled[e, 0] = math.copysign(y, fx) + lv * fx
        pulled[e, 1] = math.copysign(y, fy) + lv * fy
        theta[e], compression[e], yield_ratio[e] = th, y, yield_per_newton[e if ry else 0] * f_xy
    return theta, compression, yield_ratio, tip, axis, pulled
