"""The MuJoCo helical chains' cable forces compiled with numba (``backend_kwargs={"tendons": False}``).

numba is optional (``pip install 'cj_envs[fast]'``); this module imports it at the top and is
imported only when the cables run without MuJoCo tendons. :func:`cable_forces` mirrors the numpy
reference :func:`cj_envs.backends.mujoco_helical.cable_forces` (the same sums, scalar loops):
each cable's tension on every site of its path (the pulls of the straight pieces on either side),
gathered as a wrench per body about its tree's centre of mass, summed over each body's subtree
and projected on MuJoCo's com-based dof axes (``cdof``), the generalized forces MuJoCo's tendon
motors would apply. ``tests/test_mujoco_helical.py`` keeps the two and MuJoCo's own the same.
Cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["cable_forces"]


@numba.njit(cache=True, nogil=True)
def cable_forces(site_xpos, site_bodyid, subtree_com, body_rootid, body_parentid, cdof, dof_bodyid,
                 path_sites, path_adr, path_num, tensions, qfrc):  # pragma: no cover - compiled
    """Write into ``qfrc`` (nv,) the generalized forces (N, N·m) of the cables' ``tensions`` (C,)
    N along their site paths (``path_sites`` concatenated, cable c's at ``path_adr[c]``, ``path_num[c]``
    sites, base to end); the rest are MuJoCo's model and data arrays of the same names."""
    nbody = body_parentid.shape[0]
    wrench = np.zeros((nbody, 6))
    for c in range(path_adr.shape[0]):
        t = tensions[c]
        if t == 0.0:
            continue
        adr = path_adr[c]
        for k in range(path_num[c] - 1):
            a, b = path_sites[adr + k], path_sites[adr + k + 1]
            ux = site_xpos[b, 0] - site_xpos[a, 0]
            uy = site_xpos[b, 1] - site_xpos[a, 1]
            uz = site_xpos[b, 2] - site_xpos[a, 2]
            s = t / math.sqrt(ux * ux + uy * uy + uz * uz)
            fx, fy, fz = ux * s, uy * s, uz * s  # the piece pulls a toward b (+f) and b toward a (−f)
            for site, sign in ((a, 1.0), (b, -1.0)):
                body = site_bodyid[site]
                root = body_rootid[body]
                rx = site_xpos[site, 0] - subtree_com[root, 0]
                ry = site_xpos[site, 1] - subtree_com[root, 1]
                rz = site_xpos[site, 2] - subtree_com[root, 2]
                gx, gy, gz = sign * fx, sign * fy, sign * fz
                wrench[body, 0] += ry * gz - rz * gy
                wrench[body, 1] += rz * gx - rx * gz
                wrench[body, 2] += rx * gy - ry * gx
                wrench[body, 3] += gx
                wrench[body, 4] += gy
                wrench[body, 5] += gz
    for body in range(nbody - 1, 0, -1):  # a child's id is larger than its parent's
        p = body_parentid[body]
        for i in range(6):
            wrench[p, i] += wrench[body, i]
    for i in range(qfrc.shape[0]):
        body = dof_bodyid[i]
        acc = 0.0
        for j in range(6):
            acc += cdof[i, j] * wrench[body, j]
        qfrc[i] = acc
