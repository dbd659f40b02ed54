"""Timings of the Field's-metal lattice model (cj_envs.models.fm_lattice), one table, one run.

    python scripts/bench_fm_lattice.py [--repeats 200]
    python scripts/bench_fm_lattice.py --numba [--seconds 1.0]    # needs numba importable

Prints the median wall time per call (and per lattice for batched calls) of the forward
kinematics, the tendon statics (cold start and warm start, as the env calls them) and one
quasi-static ``step``. Ratios are measured side by side in this run.

``--numba`` times the model's two engines side by side (``engine="numpy"``, the reference, and
``engine="numba"``, ``cj_envs/models/_fm_lattice_kernels.py``; the ``fast`` extra): the
displacement statics and ``AnalyticLatticeBatch.step`` at N = 1, 64 and 4096, the numba step at
N = 4096 on 1 and on all of numba's threads (set ``NUMBA_NUM_THREADS``), then the env rates of
both engines against the yardsticks (``bench_vector_lattice.measure``).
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
# --numba: the two engines side by side


def _rows(rng, B: int):
    """Statics inputs of B lattices: selections under random references (locks applied), warm
    starts, tensions and displacement commands, as the env's steps meet them."""
    ra = rng.integers(0, 4, (B, 3))
    rb = np.where(ra > 0, rng.uniform(-1.0, 1.0, (B, 3)), 0.0)
    ax = rng.integers(0, 4, (B, 3))
    ax = np.where((ra > 0) & (ax != ra), 0, ax)
    return ax, ra, rb, rng.uniform(-0.5, 0.5, (B, 3)), rng.uniform(0, 20, B) * (rng.random(B) < 0.5), \
        rng.uniform(0, 8, B)


def numba_experiment(seconds: float) -> None:
    """The statics and the backend step on both engines (per call and per lattice), the batch
    step against numba's threads, then the env rates of both engines against the yardsticks."""
    import os
    import sys
    from pathlib import Path

    from cj_envs.backends.lattice import AnalyticLatticeBatch

    t0 = time.perf_counter()
    kernels = fl._numba_kernels()
    t_import = time.perf_counter() - t0
    import numba

    p = fl.LatticeParams()
    c = fl._Consts.of(p)
    K = fl.kernel_constants(p, 1)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    fl._solve_rows_numba(*_rows(rng, 4), K, False, "displacement")
    t_first = time.perf_counter() - t0
    print(f"numba {numba.__version__} ({numba.get_num_threads()} threads, NUMBA_NUM_THREADS="
          f"{os.environ.get('NUMBA_NUM_THREADS', 'unset')}): import {t_import:.2f} s, first call {t_first:.2f} s "
          f"(compiles, or loads numba's cache: {kernels.__name__})")
    print(f"{'call':44s} {'numpy/call':>11s} {'numba/call':>11s} {'speedup':>8s} {'numba/lattice':>14s}")
    for B in (1, 64, 4096):
        args = _rows(rng, B)
        reps = 200 if B == 1 else (30 if B == 64 else 5)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            a = _median_time(lambda args=args: fl._solve_rows(*args, c, "displacement"), reps)
            b = _median_time(lambda args=args: fl._solve_rows_numba(*args, K, False, "displacement"), reps)
        print(f"{'displacement statics, N = ' + str(B):44s} {a * 1e6:9.1f}us {b * 1e6:9.1f}us {a / b:8.1f} "
              f"{b / B * 1e6:12.2f}us")
    for B in (1, 64, 4096):
        heat = [(rng.random((B, 6)) < 0.5).astype(float) for _ in range(8)]
        cmds = [rng.uniform(0, 8, B) for _ in range(8)]
        times = {}
        for engine in ("numpy", "numba"):
            b = AnalyticLatticeBatch(p, B, engine=engine)
            for k in range(20):  # heat up: zones melt, commits happen
                b.step(heat[k % 8], cmds[k % 8])
            state = {"k": 0}

            def one(b=b, state=state, heat=heat, cmds=cmds):
                k = state["k"] = state["k"] + 1
                b.step(heat[k % 8], cmds[k % 8])

            times[engine] = _median_time(one, 200 if B == 1 else (30 if B == 64 else 5))
        a, b_ = times["numpy"], times["numba"]
        print(f"{'AnalyticLatticeBatch.step, N = ' + str(B):44s} {a * 1e6:9.1f}us {b_ * 1e6:9.1f}us {a / b_:8.1f} "
              f"{b_ / B * 1e6:12.2f}us")
    B = 4096
    heat = [(rng.random((B, 6)) < 0.5).astype(float) for _ in range(8)]
    cmds = [rng.uniform(0, 8, B) for _ in range(8)]
    for threads in sorted({1, numba.get_num_threads()}):
        b = AnalyticLatticeBatch(p, B, engine="numba", threads=threads)
        for k in range(20):
            b.step(heat[k % 8], cmds[k % 8])
        state = {"k": 0}

        def one(b=b, state=state):
            k = state["k"] = state["k"] + 1
            b.step(heat[k % 8], cmds[k % 8])

        t = _median_time(one, 9)
        print(f"{'numba step, N = 4096, threads = ' + str(threads):44s} {'':11s} {t * 1e6:9.1f}us {'':8s} "
              f"{t / B * 1e6:12.2f}us")
    sys.path.insert(0, str(Path(__file__).parent))
    import bench_vector_lattice as bv

    for engine in ("numpy", "numba"):
        res = bv.measure(seconds=seconds, repeats=3, engine=engine)
        s = res["single"]
        print(f"{engine:6s} single {s['steps_per_s']:9,.0f} steps/s ({s['ratio']:.3f} x Pendulum-v1)   " + "   ".join(
            f"N={n}: {v['env_steps_per_s']:,.0f} ({v['ratio']:.4f} x CartPole)" for n, v in res["vector"].items()))


if __name__ == "__main__":
    main()
