"""An experiment, not part of cj_envs: the wrist simulator's internal steps compiled with numba,
to measure what compiled code would give against the numpy model (``bench_vector_wrist.py
--numba``). numba is not a dependency of cj_envs; install it beside it to run this.

:func:`numba_advance` has the signature of :meth:`WristSimulator.advance` and evaluates, per
env and internal step in scalar loops, the same formulas as ``WristSimulator._step`` and
``_force_command`` from the simulator's own constants; :func:`check` compares the two.
"""

from __future__ import annotations

import math

import numpy as np

from cj_envs.models.pneumatic_wrist import P_ATM, WristSimulator, WristState

_KERNEL = None


def _per_env(sim: WristSimulator, n: int) -> np.ndarray:
    """The per-env scalar constants of ``sim`` as one (n, k) array (a column per constant)."""
    p = sim.params
    cols = [p.r, p.L, sim._EwIw, sim._E_base, sim._v_keep, sim._v_gain, sim._coulomb, sim._two_mu,
            sim._theta_max, sim._spool_alpha, sim._p_feed, p.A_u, p.A_l, sim._flow_k, sim._vb, sim._lam,
            sim._inv_1mvb, sim._lam_slope, np.asarray(p.polytropic_n) * sim.dt, sim._kp, sim._ki, sim._kff_dt,
            sim._integral_cap, sim._force_offset]
    cols = [np.broadcast_to(np.asarray(c, dtype=float).reshape(-1), (n,)) for c in cols]
    v0 = np.broadcast_to(sim._v0, (n, 8))
    return np.ascontiguousarray(np.column_stack(cols + [v0]))


def _build():
    import numba

    @numba.njit(cache=False)
    def kernel(k, b, bd, p, s, integ, ref, cmd, nsub, force, dt):  # pragma: no cover (compiled)
        n = b.shape[0]
        X = np.empty(4)
        Xd = np.empty(4)
        q = np.empty(4)
        u = np.empty(4)
        start = np.empty(4)
        ramp = np.empty(4)
        for e in range(n):
            r, L, EwIw, E_base, v_keep, v_gain = k[e, 0], k[e, 1], k[e, 2], k[e, 3], k[e, 4], k[e, 5]
            coul, two_mu, th_max, alpha, p_feed, A_u = k[e, 6], k[e, 7], k[e, 8], k[e, 9], k[e, 10], k[e, 11]
            A_l, flow_k, vb, lam, inv1mvb, slope = k[e, 12], k[e, 13], k[e, 14], k[e, 15], k[e, 16], k[e, 17]
            ndt, kp, ki, kff, cap, offset = k[e, 18], k[e, 19], k[e, 20], k[e, 21], k[e, 22], k[e, 23]
            for j in range(4):
                u[j] = min(max(cmd[e, j], -1.0), 1.0)
                start[j] = ref[e, j]
                ramp[j] = (cmd[e, j] - ref[e, j]) / nsub
            for step in range(1, nsub + 1):
                if force:  # inner PI loop with feed-forward on the ramped reference
                    for j in range(4):
                        new_ref = start[j] + step * ramp[j]
                        err = new_ref - (A_u * p[e, j] - A_l * p[e, 4 + j] - offset)
                        integ[e, j] = min(max(integ[e, j] + dt * err, -cap), cap)
                        raw = kp * err + kff * (new_ref - ref[e, j]) + ki * integ[e, j]
                        u[j] = min(max(raw, -1.0), 1.0)
                        ref[e, j] = new_ref
                for j in range(4):
                    s[e, j] += alpha * (u[j] - s[e, j])
                bx, by = b[e, 0], b[e, 1]
                th2 = bx * bx + by * by
                X[0], X[1], X[2], X[3] = -r * bx, -r * by, r * bx, r * by
                sinv = 0.0
                for j in range(4):
                    ln = L + X[j]
                    inv = EwIw / ln
                    sinv += inv
                    q[j] = inv / ln
                gx = (E_base + sinv) * bx - th2 * (0.5 * r) * (q[2] - q[0])
                gy = (E_base + sinv) * by - th2 * (0.5 * r) * (q[3] - q[1])
                F0 = A_u * p[e, 0] - A_l * p[e, 4]
                F1 = A_u * p[e, 1] - A_l * p[e, 5]
                F2 = A_u * p[e, 2] - A_l * p[e, 6]
                F3 = A_u * p[e, 3] - A_l * p[e, 7]
                vx = v_keep * bd[e, 0] + v_gain * (r * (F2 - F0) - gx)
                vy = v_keep * bd[e, 1] + v_gain * (r * (F3 - F1) - gy)
                vs = coul * math.exp(two_mu * math.sqrt(th2))
                bdx = vx - min(max(vx, -vs), vs)
                bdy = vy - min(max(vy, -vs), vs)
                bx += dt * bdx
                by += dt * bdy
                if bx * bx + by * by > th_max * th_max:
                    th = math.hypot(bx, by)
                    nx, ny = bx / th, by / th
                    bx, by = nx * th_max, ny * th_max
                    rad = bdx * nx + bdy * ny
                    if rad > 0:
                        bdx -= rad * nx
                        bdy -= rad * ny
                b[e, 0], b[e, 1], bd[e, 0], bd[e, 1] = bx, by, bdx, bdy
                X[0], X[1], X[2], X[3] = -r * bx, -r * by, r * bx, r * by
                Xd[0], Xd[1], Xd[2], Xd[3] = -r * bdx, -r * bdy, r * bdx, r * bdy
                for c in range(8):
                    j = c % 4
                    sign = 1.0 if c < 4 else -1.0
                    area = A_u if c < 4 else A_l
                    inv_V = 1.0 / (k[e, 24 + c] + area * sign * X[j])
                    s8 = sign * s[e, j]
                    port = P_ATM + p_feed if s8 > 0.0 else P_ATM
                    pc = p[e, c]
                    hi = max(pc, port)
                    pr = min(pc, port) / hi
                    x = (min(max(pr, vb), lam) - vb) * inv1mvb
                    psi = min(math.sqrt(1.0 - x * x), slope * (1.0 - pr))
                    reach = flow_k * abs(s8) * hi * psi * inv_V
                    dp = min(max(port - pc, -reach), reach)
                    comp = area * sign * Xd[j] * ndt * pc * inv_V
                    p[e, c] = max(pc + dp - comp, 1e-3)
        return 0

    return kernel


def numba_advance(sim: WristSimulator, state: WristState, command: np.ndarray, n_substeps: int, *,
                  mode: str = "valve") -> WristState:
    """:meth:`WristSimulator.advance` with the internal steps compiled by numba."""
    global _KERNEL
    if _KERNEL is None:
        _KERNEL = _build()
    single = state.b.ndim == 1
    n = 1 if single else state.b.shape[0]
    cache = sim.__dict__.setdefault("_numba_consts", {})
    if n not in cache:
        cache[n] = _per_env(sim, n)
    command = np.nan_to_num(np.asarray(command, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    arrs = [np.array(np.broadcast_to(a, (n, a.shape[-1])), dtype=float) for a in
            (state.b, state.b_dot, state.pressure, state.spool, state.force_integral, state.force_ref_prev)]
    cmd = np.ascontiguousarray(np.broadcast_to(command, (n, 4)))
    _KERNEL(cache[n], *arrs, cmd, int(n_substeps), mode == "force", sim.dt)
    b, bd, p, s, integ, ref = (a[0] if single else a for a in arrs)
    if mode == "valve":
        return WristState(b, bd, p, s, state.force_integral, state.force_ref_prev)
    return WristState(b, bd, p, s, integ, ref)


def check() -> float:
    """Largest difference between numba_advance and the numpy simulator over a random run."""
    from cj_envs.models._params import stack_params
    from cj_envs.models.pneumatic_wrist import WristParams
    from cj_envs.randomization import Randomizer

    rng = np.random.default_rng(0)
    rand = Randomizer.from_arg("wide", WristParams(), "WristSuture")
    sim = WristSimulator(stack_params([rand.sample(rng)[0] for _ in range(8)]))
    q = np.stack([rng.uniform(-3, 3, 8), rng.uniform(0, 1.6, 8)], axis=-1)
    worst = 0.0
    for mode in ("valve", "force"):
        a = c = sim.rest_state(q)
        for _ in range(30):
            cmd = rng.uniform(-1, 1, (8, 4)) * (1.0 if mode == "valve" else 20.0)
            a = sim.advance(a, cmd, 20, mode=mode)
            c = numba_advance(sim, c, cmd, 20, mode=mode)
        for name in ("b", "b_dot", "pressure", "spool", "force_integral", "force_ref_prev"):
            x, y = getattr(a, name), getattr(c, name)
            worst = max(worst, float(np.max(np.abs(x - y) / (1.0 + np.abs(x)))))
    return worst
