"""Timings of the Field's-metal lattice model (cj_envs.models.fm_lattice), one table, one run.

    python scripts/bench_fm_lattice.py [--repeats 200]
    python scripts/bench_fm_lattice.py --numba [--seconds 1.0]    # needs numba importable

Prints the median wall time per call (and per lattice for batched calls) of the forward
kinematics, the tendon statics (cold start and warm start, as the env calls them) and one
quasi-static ``step``. Ratios are measured side by side in this run.

``--numba`` is an experiment (numba is not a dependency of cj_envs): the displacement statics
(the hot loop of a step) as one compiled loop over rows, checked against the numpy model on
the statics calls of random-action rollouts (N = 1 and 4096), timed against it on the same
calls, then the env step rates with it patched in (``bench_vector_lattice.measure``).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from cj_envs.models import fm_lattice as fl


def _median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--numba", action="store_true", help="the numba experiment instead of the table")
    ap.add_argument("--seconds", type=float, default=1.0, help="(--numba) measuring window of the env rates")
    args = ap.parse_args()
    if args.numba:
        numba_experiment(args.seconds)
        return
    p = fl.LatticeParams()
    rng = np.random.default_rng(0)
    axes1, ang1 = np.array([1, 2, 3]), np.array([0.3, -0.2, 0.4])
    axesN = rng.integers(0, 4, (1024, 3))
    angN = rng.uniform(-1, 1, (1024, 3))
    ref = fl.LatticeReference((3, 0, 0), (0.5, 0.0, 0.0))
    warm = fl.solve_displacement((3, 3, 3), 3.0, p)
    state = fl.initial_state(p)
    for _ in range(9):
        state = fl.step(state, np.array([1.0, 1, 0, 0, 1, 1]), 0.0, 1.0, p)
    state = fl.step(state, np.array([1.0, 1, 0, 0, 1, 1]), 2.0, 1.0, p)
    rows = [
        ("vertices, 1 lattice", 1, lambda: fl.vertices(axes1, ang1, p)),
        ("vertices, batch of 1024", 1024, lambda: fl.vertices(axesN, angN, p)),
        ("vertices, 1 lattice, bent reference", 1, lambda: fl.vertices((3, 1, 2), ang1, p, ref)),
        ("tip_pose, batch of 1024", 1024, lambda: fl.tip_pose(axesN, angN, p)),
        ("solve_tension (3,3,3) 2 N, cold", 1, lambda: fl.solve_tension((3, 3, 3), 2.0, p)),
        ("solve_displacement (3,3,3) 3 mm, cold", 1, lambda: fl.solve_displacement((3, 3, 3), 3.0, p)),
        ("solve_displacement (3,3,3) 3 mm, warm", 1,
         lambda: fl.solve_displacement((3, 3, 3), 3.0, p, q0=warm.angles, tension0=warm.tension)),
        ("solve_displacement (3,3,3) 3.1 mm, warm from 3 mm", 1,
         lambda: fl.solve_displacement((3, 3, 3), 3.1, p, q0=warm.angles, tension0=warm.tension)),
        ("step, all solid", 1, lambda: fl.step(fl.initial_state(p), np.zeros(6), 1.0, 1.0, p)),
        ("step, two segments melted, tendon held", 1,
         lambda: fl.step(state, np.array([1.0, 1, 0, 0, 1, 1]), 2.0, 1.0, p)),
        ("step, two segments melted, tendon +0.2 mm", 1,
         lambda: fl.step(state, np.array([1.0, 1, 0, 0, 1, 1]), 2.2, 1.0, p)),
    ]
    base = None
    print(f"{'call':52s} {'median/call':>12s} {'per lattice':>12s} {'ratio':>8s}")
    for name, n, fn in rows:
        t = _median_time(fn, args.repeats)
        base = base or t
        print(f"{name:52s} {t * 1e6:10.1f}us {t / n * 1e6:10.2f}us {t / base:8.1f}")


# ----------------------------------------------------------------------------------------------
# numba experiment (--numba): the displacement statics compiled, row by row

_NUMBA_KERNEL = None


def _numba_kernel():
    """The displacement statics of :func:`fl._displacement_core` for eyelet routing and plain
    (unstacked) params as one numba-compiled loop over rows: slack, stall (geometric reach or
    stalled before), the KKT Newton, the stall check after it; rows that would need the
    safeguarded search are flagged and left to the numpy model. An experiment: numba is not a
    dependency of cj_envs."""
    global _NUMBA_KERNEL
    if _NUMBA_KERNEL is not None:
        return _NUMBA_KERNEL
    import math as m

    import numba

    @numba.njit(cache=False)
    def crease(th, omx, a, h):
        s, c = m.sin(th), m.cos(th)
        ha = h * a * omx
        ln = m.sqrt(a * a + 2.0 * h * h * (1.0 - c) - 2.0 * ha * s)
        d1 = (h * h * s - ha * c) / ln
        return ln, d1, (h * h * c + ha * s - d1 * d1) / ln

    @numba.njit(cache=False)
    def joint_newton(f, k, rest, b, omx, a, h, q, tol):
        """One joint of fl._newton_joints; returns q, |φ'|, iterations."""
        ln, d1, d2 = crease(b + q, omx, a, h)
        g = k * (q - rest) + f * d1
        it = 0
        while abs(g) > tol and it < 100:
            Hs = max(k + f * d2, 0.1 * k)
            dq = min(max(-g / Hs, -0.5), 0.5)
            u0 = 0.5 * k * (q - rest) ** 2 + f * ln
            slope = 1e-4 * g * dq
            t = 1.0
            moved = False
            while t >= 1e-10:
                qn = q + t * dq
                lnn, d1n, d2n = crease(b + qn, omx, a, h)
                un = 0.5 * k * (qn - rest) ** 2 + f * lnn
                gn = k * (qn - rest) + f * d1n
                if un <= u0 + t * slope or (abs(un - u0) <= 1e-12 * max(1.0, abs(u0)) and abs(gn) < abs(g)):
                    q, ln, d1, d2, g = qn, lnn, d1n, d2n, gn
                    moved = True
                    break
                t *= 0.5
            if not moved:
                break
            it += 1
        return q, abs(g), it

    @numba.njit(cache=False)
    def kernel(on, omx, bends, rest, q0, t0, d, a, h, k, fmax, tol, ltol, angles, tension, length, slack,
               saturated, fallback):
        B = d.shape[0]
        Lc = 3.0 * a
        q, qs, g, r1, H, dq = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
        for r in range(B):
            L_free = 6.0 * a - d[r]
            L_rest = Lc
            n_on = 0
            for i in range(3):
                L_rest += crease(bends[r, i] + rest[r, i], omx[r, i], a, h)[0]
                angles[r, i] = rest[r, i]
                n_on += on[r, i]
            tension[r], length[r], slack[r], saturated[r], fallback[r] = 0.0, L_rest, False, False, False
            if L_rest <= L_free + ltol:
                slack[r] = True
                continue
            if n_on == 0:
                tension[r], saturated[r] = fmax, True
                continue
            reach = Lc
            for i in range(3):
                if on[r, i]:
                    reach += m.sqrt(a * a + 2.0 * h * h - 2.0 * h * m.sqrt(h * h + (a * omx[r, i]) ** 2))
                else:
                    reach += crease(bends[r, i] + q0[r, i], omx[r, i], a, h)[0]
            stalled = (not m.isnan(t0[r]) and t0[r] >= fmax) or L_free < reach - ltol
            for i in range(3):
                q[i] = q0[r, i] if on[r, i] else 0.0
            if stalled:
                L = Lc
                for i in range(3):
                    qs[i] = joint_newton(fmax, k, rest[r, i], bends[r, i], omx[r, i], a, h, q[i], tol)[0] \
                        if on[r, i] else 0.0
                    L += crease(bends[r, i] + qs[i], omx[r, i], a, h)[0]
                if L > L_free + ltol:
                    for i in range(3):
                        angles[r, i] = qs[i]
                    tension[r], length[r], saturated[r] = fmax, L, True
                    continue
            warm = not m.isnan(t0[r]) and 0.0 < t0[r] < fmax
            if warm:
                f = t0[r]
            else:
                L0, gk, gr = Lc, 0.0, 0.0
                for i in range(3):
                    l0, g0, _ = crease(bends[r, i] + q[i], omx[r, i], a, h)
                    L0 += l0
                    if on[r, i]:
                        gk += g0 * g0
                        gr += g0 * (rest[r, i] - q[i])
                gk /= k
                f = (L0 + gr - L_free) / gk if gk > 0.0 else fmax
                f = min(max(f, 1e-3), fmax)
            ok = False
            for it in range(16):
                L, res, sgg, sgr = Lc, 0.0, 0.0, 0.0
                hmin = np.inf
                for i in range(3):
                    ln, d1, d2 = crease(bends[r, i] + q[i], omx[r, i], a, h)
                    L += ln
                    g[i], r1[i], H[i] = 0.0, 0.0, 1.0
                    if on[r, i]:
                        g[i] = d1
                        r1[i] = k * (q[i] - rest[r, i]) + f * d1
                        H[i] = k + f * d2
                        res = max(res, abs(r1[i]))
                        hmin = min(hmin, H[i])
                r2 = L - L_free
                if res <= tol and abs(r2) <= ltol:
                    ok = f > 0.0 and hmin > 0.0
                    break
                if it == 15:
                    break
                for i in range(3):
                    sgg += g[i] * g[i] / H[i]
                    sgr += r1[i] * g[i] / H[i]
                df = (r2 - sgr) / sgg
                step = 0.0
                for i in range(3):
                    dq[i] = -(r1[i] + g[i] * df) / H[i]
                    step = max(step, abs(dq[i]))
                scale = min(1.0, 0.3 / step) if step > 0.0 else 1.0
                for i in range(3):
                    q[i] += scale * dq[i]
                f += scale * df
                if not m.isfinite(f) or f > 1.5 * fmax:
                    break
            if ok and f <= fmax:
                for i in range(3):
                    angles[r, i] = q[i]
                tension[r], length[r] = f, L
                continue
            if ok or (m.isfinite(f) and f > 1.5 * fmax):  # more than the stall force: still short there?
                L = Lc
                for i in range(3):
                    qs[i] = joint_newton(fmax, k, rest[r, i], bends[r, i], omx[r, i], a, h, q[i], tol)[0] \
                        if on[r, i] else 0.0
                    L += crease(bends[r, i] + qs[i], omx[r, i], a, h)[0]
                if L > L_free + ltol:
                    for i in range(3):
                        angles[r, i] = qs[i]
                    tension[r], length[r], saturated[r] = fmax, L, True
                    continue
            fallback[r] = True  # no convergence, or reachable after all: the numpy model's search

    _NUMBA_KERNEL = kernel
    return kernel


def numba_displacement_core(pb, d, tension0, tol, length_tol, max_iter):
    """Drop-in for ``fl._displacement_core`` (eyelets, plain params): the compiled kernel, and
    the numpy model for the rows it flags."""
    c = pb.c
    if c.channel or any(isinstance(x, np.ndarray) and x.ndim for x in (c.a, c.h, c.k, c.fmax, c.memory)):
        return _NUMPY_CORE(pb, d, tension0, tol, length_tol, max_iter)
    B = d.shape[0]
    angles, tension, length = np.empty((B, 3)), np.empty(B), np.empty(B)
    slack, saturated, fallback = np.empty(B, bool), np.empty(B, bool), np.empty(B, bool)
    _numba_kernel()(pb.on, pb.omx, pb.bends, pb.rest, pb.q, np.ascontiguousarray(tension0, dtype=float),
                    np.ascontiguousarray(d, dtype=float), float(c.a), float(c.h), float(c.k), float(c.fmax), tol,
                    length_tol, angles, tension, length, slack, saturated, fallback)
    out = fl._Results(pb, length)
    out.angles, out.tension, out.slack, out.saturated = angles, tension, slack, saturated
    out.length = length
    if fallback.any():
        rows = np.flatnonzero(fallback)
        sub = _NUMPY_CORE(pb.take(rows), d[rows], tension0[rows], tol, length_tol, max_iter)
        for name in ("angles", "tension", "length", "slack", "saturated", "converged", "residual",
                     "length_residual", "iterations"):
            getattr(out, name)[rows] = getattr(sub, name)
    return out


_NUMPY_CORE = fl._displacement_core


def _captured_calls(n_envs: int, steps: int) -> list[tuple]:
    """The ``_displacement_core`` calls of a random-action rollout of the env (copies)."""
    from unittest import mock

    import gymnasium as gym

    import cj_envs  # noqa: F401

    calls = []

    def spy(pb, d, tension0, tol, length_tol, max_iter):
        calls.append((pb.take(np.arange(len(d))), d.copy(), np.array(tension0, dtype=float), tol, length_tol,
                      max_iter))
        return _NUMPY_CORE(pb, d, tension0, tol, length_tol, max_iter)

    with mock.patch.object(fl, "_displacement_core", spy):
        if n_envs == 1:
            env = gym.make("cj_envs/LatticeShape-v0")
            env.action_space.seed(0)
            env.reset(seed=0)
            for _ in range(steps):
                *_, term, trunc, _ = env.step(env.action_space.sample())
                if term or trunc:
                    env.reset()
        else:
            venv = gym.make_vec("cj_envs/LatticeShape-v0", num_envs=n_envs, vectorization_mode="vector_entry_point")
            venv.action_space.seed(0)
            venv.reset(seed=0)
            for _ in range(steps):
                venv.step(venv.action_space.sample())
    return [c for c in calls if len(c[1]) == n_envs]


def numba_experiment(seconds: float) -> None:
    import sys
    from pathlib import Path
    from unittest import mock

    t0 = time.perf_counter()
    import numba

    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    kernel = _numba_kernel()
    p = fl.LatticeParams()
    pb = fl._problem(np.array([[3, 3, 3]]), np.zeros((1, 3), np.int64), np.zeros((1, 3)), None, fl._Consts.of(p))
    numba_displacement_core(pb, np.array([2.0]), np.array([np.nan]), 1e-9, 1e-8, 60)
    t_compile = time.perf_counter() - t0
    print(f"numba {numba.__version__}: import {t_import:.2f} s, compile {t_compile:.2f} s (first call)")
    print(f"{'statics of a rollout':28s} {'calls':>6s} {'numpy/call':>11s} {'numba/call':>11s} {'speedup':>8s} "
          f"{'max |Δangle|':>13s} {'max |Δf|':>10s} {'fallback rows':>13s}")
    for n_envs, steps in ((1, 600), (4096, 40)):
        calls = _captured_calls(n_envs, steps)
        t_np, t_nb, da, df, fb = [], [], 0.0, 0.0, 0
        for pb, d, t0_, tol, ltol, mi in calls:
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                s0 = time.perf_counter()
                ref = _NUMPY_CORE(pb, d, t0_, tol, ltol, mi)
                s1 = time.perf_counter()
                got = numba_displacement_core(pb, d, t0_, tol, ltol, mi)
                s2 = time.perf_counter()
            t_np.append(s1 - s0)
            t_nb.append(s2 - s1)
            da = max(da, float(np.abs(ref.angles - got.angles).max()))
            df = max(df, float(np.abs(ref.tension - got.tension).max()))
            flags = np.empty(len(d), bool)
            kernel(pb.on, pb.omx, pb.bends, pb.rest, pb.q, t0_, d, 10.0, 3.0, 5.0, 20.0, tol, ltol,
                   np.empty((len(d), 3)), np.empty(len(d)), np.empty(len(d)), np.empty(len(d), bool),
                   np.empty(len(d), bool), flags)
            fb += int(flags.sum())
        a, b = statistics.median(t_np), statistics.median(t_nb)
        print(f"{'N = ' + str(n_envs):28s} {len(calls):6d} {a * 1e6:9.1f}us {b * 1e6:9.1f}us {a / b:8.1f} "
              f"{da:13.1e} {df:10.1e} {fb:13d}")
    sys.path.insert(0, str(Path(__file__).parent))
    import bench_vector_lattice as bv

    for label, patch in (("numpy", None), ("numba statics", numba_displacement_core)):
        ctx = mock.patch.object(fl, "_displacement_core", patch) if patch else mock.patch.object(fl, "N_SEGMENTS", 3)
        with ctx:
            res = bv.measure(seconds=seconds, repeats=3)
        s = res["single"]
        print(f"{label:14s} single {s['steps_per_s']:9,.0f} steps/s  ({s['ratio']:.3f} x Pendulum-v1)   " + "   ".join(
            f"N={n}: {v['env_steps_per_s']:,.0f} ({v['ratio']:.3f} x CartPole)" for n, v in res["vector"].items()))


if __name__ == "__main__":
    main()
