"""Many MuJoCo envs stepped in threads vs a Python loop (issue 11, "batched rollouts").

K copies of the same backend (the helical joint at 20 links, the helical series at 10, the
notched tube quasi-static and dynamic), each stepped under its own random commands: once in a
plain loop, once with a thread per core (``concurrent.futures.ThreadPoolExecutor``: MuJoCo's
``mj_step1``/``mj_step2`` and the numba kernels, compiled ``nogil``, release the GIL; the settle
loop's Python does not). The rest states of both ways are compared bit for bit, then the rates
(control steps per second over all K envs, median of ``--rounds`` interleaved rounds) and their
ratio. ``mujoco.rollout`` is not used: it steps with fixed controls and no callback, while these
models set the cable or wire forces between ``mj_step1`` and ``mj_step2`` at every step.

    OMP_NUM_THREADS=1 .venv/bin/python scripts/bench_mujoco_threads.py [--envs 8] [--threads 2] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from cj_envs.backends import make_backend
from cj_envs.models.helical_joint import HelicalJointParams, HelicalSeriesParams
from cj_envs.models.notched_tube import NotchedTubeParams


def _cases():
    return [
        ("helical, 20 links", lambda: make_backend("helical", "mujoco", HelicalJointParams(), n_links=20),
         lambda rng: rng.uniform(-25.0, 25.0, 2)),
        ("helical_series, 10 links per joint",
         lambda: make_backend("helical_series", "mujoco", HelicalSeriesParams(), n_links=10),
         lambda rng: rng.uniform(-20.0, 20.0, 4)),
        ("notched_tube, 2 links per beam", lambda: make_backend("notched_tube", "mujoco", NotchedTubeParams()),
         lambda rng: rng.uniform(0.0, 14.7, 4)),
        ("notched_tube, dynamic", lambda: make_backend("notched_tube", "mujoco", NotchedTubeParams(), dynamic=True),
         lambda rng: rng.uniform(0.0, 14.7, 4)),
    ]


def _run(backends, commands, pool):
    def one(k):
        be = backends[k]
        for c in commands[k]:
            be.step(c)
        return be.tip_position().copy()

    t0 = time.perf_counter()
    if pool is None:
        tips = [one(k) for k in range(len(backends))]
    else:
        tips = list(pool.map(one, range(len(backends))))
    return time.perf_counter() - t0, np.array(tips)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--steps", type=int, default=20, help="control steps per env per round")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    print(f"K = {args.envs} envs, {args.threads} threads, {args.steps} control steps per env per round, "
          f"median of {args.rounds} interleaved rounds, {os.cpu_count()} CPUs\n")
    print("| backend | loop steps/s | threads steps/s | threads / loop | same rest states |")
    print("|---|---|---|---|---|")
    with ThreadPoolExecutor(args.threads) as pool:
        for label, make, draw in _cases():
            rng = np.random.default_rng(0)
            cmds = [[draw(rng) for _ in range(args.steps)] for _ in range(args.envs)]
            loop_envs = [make() for _ in range(args.envs)]
            thread_envs = [make() for _ in range(args.envs)]
            _run(loop_envs, [c[:1] for c in cmds], None)  # compile / warm both sets alike
            _run(thread_envs, [c[:1] for c in cmds], pool)
            t_loop, t_threads, same = [], [], True
            for _ in range(args.rounds):
                t, tips_loop = _run(loop_envs, cmds, None)
                t_loop.append(t)
                t, tips_threads = _run(thread_envs, cmds, pool)
                t_threads.append(t)
                same &= bool(np.array_equal(tips_loop, tips_threads))
            n = args.envs * args.steps
            r_loop, r_threads = n / np.median(t_loop), n / np.median(t_threads)
            print(f"| {label} | {r_loop:.0f} | {r_threads:.0f} | {r_threads / r_loop:.2f} | {same} |", flush=True)


if __name__ == "__main__":
    main()
