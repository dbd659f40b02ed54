"""The MuJoCo notched tube's friction rule compiled with numba (``backend_kwargs={"engine": "numba"}``).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the numba engine is asked for (or ``engine="auto"`` finds numba installed).
:func:`gap_tensions` is a mirror of the numpy reference
:meth:`cj_envs.backends.mujoco_notched_tube.MujocoNotchedTubeBackend.gap_tensions` (the same
formulas in the same order, scalar loops instead of arrays): eq. (8)'s corner ratios at each
ring's two hole edges from the site positions and ring axes, then the Coulomb scan from the base
with the friction memory. ``tests/test_mujoco_notched_tube.py`` keeps the two the same. It runs
at every MuJoCo step of a settle, where the numpy version's ~25 small-array calls cost more than
the MuJoCo step itself. :func:`gap_forces` mirrors
:meth:`~cj_envs.backends.mujoco_notched_tube.MujocoNotchedTubeBackend.gap_forces` (the wires'
generalized forces on the hinges when the model has no tendons). Cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["gap_tensions", "gap_forces", "wire_forces", "residual"]


@numba.njit(cache=True, nogil=True)
def _edge(mu_tau: float) -> float:
    den = 1.0 - mu_tau
    return (1.0 + mu_tau) / den if den > 0.0 else 1e300


@numba.njit(cache=True, nogil=True)
def _tau(cos_alpha: float) -> float:
    c = min(max(cos_alpha, -1.0), 1.0)
    return math.sqrt((1.0 - c) / (1.0 + c))


@numba.njit(cache=True, nogil=True)
def gap_tensions(site_xpos, xmat, site_a, site_b, axis_body, crosses, pulls, memory, mu):  # pragma: no cover - compiled
    """Tensions (W, n) N: see the numpy reference. ``site_xpos`` (nsite, 3), ``xmat`` (nbody, 9)
    of MuJoCo's data; ``site_a``, ``site_b`` (W, n) the sites at each gap's proximal and distal
    holes, ``axis_body`` (n,) the body whose z axis the wire leaves at a gap's proximal end,
    ``crosses`` (W, n) bool, ``pulls`` (W,), ``memory`` (W, n), ``mu`` the friction coefficient."""
    W, n = site_a.shape
    T = np.zeros((W, n))
    s = np.empty((n, 3))
    for w in range(W):
        for g in range(n):
            a, b = site_a[w, g], site_b[w, g]
            dx = site_xpos[b, 0] - site_xpos[a, 0]
            dy = site_xpos[b, 1] - site_xpos[a, 1]
            dz = site_xpos[b, 2] - site_xpos[a, 2]
            inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
            s[g, 0], s[g, 1], s[g, 2] = dx * inv, dy * inv, dz * inv
        proximal = pulls[w]
        for g in range(n - 1, -1, -1):
            if not crosses[w, g]:
                break
            k = axis_body[g]
            ax, ay, az = xmat[k, 2], xmat[k, 5], xmat[k, 8]
            r = _edge(mu * _tau(s[g, 0] * ax + s[g, 1] * ay + s[g, 2] * az))
            if g < n - 1:
                r *= _edge(mu * _tau(s[g + 1, 0] * ax + s[g + 1, 1] * ay + s[g + 1, 2] * az))
            r = min(r, 1e300)
            t = min(max(memory[w, g], proximal / r), proximal * r)
            T[w, g] = t
            proximal = t
    return T


@numba.njit(cache=True, nogil=True)
def gap_forces(site_xpos, xanchor, xaxis, site_a, site_b, hinges, dofs, crosses, tensions, qfrc):  # pragma: no cover
    """Write into ``qfrc`` (nv,) the generalized forces (N·m) of the gap tensions ``tensions``
    (W, n) N on the hinges (zero first on every hinge dof): −T e·(r × u) per hinge of the gap's
    beam. ``xanchor``, ``xaxis`` (njnt, 3) of MuJoCo's data; ``hinges``, ``dofs`` (n, m) the
    joint and dof ids of each beam's hinges; the rest as :func:`gap_tensions`."""
    W, n = site_a.shape
    m = hinges.shape[1]
    for g in range(n):
        for j in range(m):
            qfrc[dofs[g, j]] = 0.0
    for w in range(W):
        for g in range(n):
            if not crosses[w, g]:
                continue
            t = tensions[w, g]
            a, b = site_a[w, g], site_b[w, g]
            bx, by, bz = site_xpos[b, 0], site_xpos[b, 1], site_xpos[b, 2]
            ux, uy, uz = bx - site_xpos[a, 0], by - site_xpos[a, 1], bz - site_xpos[a, 2]
            inv = 1.0 / math.sqrt(ux * ux + uy * uy + uz * uz)
            ux, uy, uz = ux * inv, uy * inv, uz * inv
            for j in range(m):
                k = hinges[g, j]
                rx, ry, rz = bx - xanchor[k, 0], by - xanchor[k, 1], bz - xanchor[k, 2]
                cx, cy, cz = ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux
                qfrc[dofs[g, j]] -= t * (xaxis[k, 0] * cx + xaxis[k, 1] * cy + xaxis[k, 2] * cz)


@numba.njit(cache=True, nogil=True)
def wire_forces(site_xpos, xmat, xanchor, xaxis, site_a, site_b, axis_body, crosses, hinges, dofs, pulls, memory, mu,
                qfrc):  # pragma: no cover - compiled
    """:func:`gap_tensions` then :func:`gap_forces` into ``qfrc`` in one call (the backend's step
    without tendons: one dispatch instead of two)."""
    gap_forces(site_xpos, xanchor, xaxis, site_a, site_b, hinges, dofs, crosses,
               gap_tensions(site_xpos, xmat, site_a, site_b, axis_body, crosses, pulls, memory, mu), qfrc)


@numba.njit(cache=True, nogil=True)
def residual(qfrc_smooth, damping, qvel, dofs, stiffness):  # pragma: no cover - compiled
    """The settle's residual (rad): max over ``dofs`` of |qfrc_smooth + damping·qvel| / ``stiffness``."""
    worst = 0.0
    for i in dofs:
        r = abs(qfrc_smooth[i] + damping[i] * qvel[i])
        if not r <= worst:  # a NaN wins, so a blown-up state never counts as settled
            worst = r
    return worst / stiffness
