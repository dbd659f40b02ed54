"""The wrist and tube vector envs on one thread against several (``backend_kwargs={"threads": k}``).

The numba kernels of the wrist simulator and the tube's statics split a batch of at least 256
envs over k of numba's threads (``threads`` of :class:`cj_envs.backends.wrist.AnalyticWristBackend`
and :class:`cj_envs.backends.notched_tube.AnalyticNotchedTubeBatch`); the trajectories are the
same bits. Whether it pays depends on the cores being free: a chunk whose thread another process
holds up delays the whole step. So the envs are stepped in alternating windows (threads=1, then
threads=k, …) and the wall-clock rates are reported as medians with the load average before and
after, and the first step's observations are compared (they must be equal).

Usage::

    python scripts/bench_numba_threads.py                      # both systems, N = 1024 and 4096, k = 2
    python scripts/bench_numba_threads.py --ids cj_envs/WristSuture-v0 --ns 4096 --threads 2 4
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

import cj_envs

IDS = ("cj_envs/WristSuture-v0", "cj_envs/NotchedTubeReach-v0")


def measure(env_id: str, num_envs: int, threads: int, *, windows: int = 6, seconds: float = 1.0) -> dict[str, Any]:
    """Median env-steps/s (wall clock) of the native vector env with threads=1 and ``threads``,
    in alternating windows of about ``seconds`` each."""
    gym.register_envs(cj_envs)
    envs = {k: gym.make_vec(env_id, num_envs=num_envs, backend_kwargs={"engine": "numba", "threads": k})
            for k in (1, threads)}
    first = {}
    for k, env in envs.items():
        env.action_space.seed(0)
        first[k], _ = env.reset(seed=0)
    pool = [envs[1].action_space.sample() for _ in range(8)]
    for env in envs.values():
        env.step(pool[0])  # the kernel loads (or compiles) here
    rates: dict[int, list[float]] = {k: [] for k in envs}
    for _ in range(windows):
        for k, env in envs.items():
            steps, t0 = 0, time.perf_counter()
            while steps < 2 or time.perf_counter() - t0 < seconds:
                env.step(pool[steps % len(pool)])
                steps += 1
            rates[k].append(num_envs * steps / (time.perf_counter() - t0))
    for env in envs.values():
        env.close()
    one, many = statistics.median(rates[1]), statistics.median(rates[threads])
    return {"env_id": env_id, "num_envs": num_envs, "threads": threads, "rate_1": one, "rate_k": many,
            "speedup": many / one, "same_reset_obs": bool(np.array_equal(first[1], first[threads]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ids", nargs="+", default=list(IDS))
    parser.add_argument("--ns", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--threads", type=int, nargs="+", default=[2])
    parser.add_argument("--windows", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    rows = []
    for env_id in args.ids:
        for n in args.ns:
            for k in args.threads:
                before = os.getloadavg()[0]
                r = measure(env_id, n, k, windows=args.windows, seconds=args.seconds)
                r["load_before"], r["load_after"] = before, os.getloadavg()[0]
                rows.append(r)
                print(f"{env_id} N={n}: threads=1 {r['rate_1'] / 1e3:.1f}k, threads={k} {r['rate_k'] / 1e3:.1f}k "
                      f"env-steps/s (x{r['speedup']:.2f}; load {r['load_before']:.1f} -> {r['load_after']:.1f}, "
                      f"{os.cpu_count()} CPUs; same reset obs: {r['same_reset_obs']})", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
