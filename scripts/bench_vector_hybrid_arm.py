"""Speed of the hybrid-arm reach envs: the single env, the native vector env and the statics solver.

Prints three tables, each measured side by side in one process (the machine may be shared and
noisy, so the ratios to the yardsticks measured in the same run are what to compare):

1. the single env through ``gym.make`` with random actions vs ``gym.make("Pendulum-v1")``;
2. the native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``) at
   each N vs CartPole-v1's own vector env at the same N, in env-steps/s (N × steps/s);
3. the statics solve time against the number of disks (units per segment varied in the
   params), one problem and a batch of 1024 (warm-started steps of an env-like walk whose
   tensions scale with 10 / disks, without gravity, see ``_time_walk``).

Every figure is the median of ``--repeats`` timed runs of ``--seconds`` each.

    python scripts/bench_vector_hybrid_arm.py [--env-id cj_envs/HybridArmReach-v0] [--n-envs 1 64 1024 4096]
                                              [--seconds 2] [--repeats 3] [--no-scaling]

``measure(env_id, n_envs_list, seconds)`` returns the numbers of tables 1 and 2 as a dict.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import cj_envs
from cj_envs.bench import measure_single, measure_vector
from cj_envs.models.hybrid_arm import HybridArmParams, solve_statics_batch

gym.register_envs(cj_envs)


def _single_rate(env_id: str, seconds: float, seed: int = 0, **kwargs: Any) -> float:
    """One window of :func:`cj_envs.bench.measure_single` (steps/s through ``gym.make``)."""
    return measure_single(env_id, seconds=seconds, repeats=1, seed=seed, **kwargs)


def _vector_rate(env_id: str, n: int, seconds: float, seed: int = 0, **kwargs: Any) -> float:
    """One window of :func:`cj_envs.bench.measure_vector` (env-steps/s of the native vector env)."""
    return measure_vector(env_id, n, seconds=seconds, repeats=1, seed=seed, **kwargs)


def _median(fn: Any, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


def measure(env_id: str, n_envs_list: Sequence[int], seconds: float, repeats: int = 3,
            **env_kwargs: Any) -> dict[str, Any]:
    """Steps/s of ``env_id`` and of the yardsticks, measured alternately in this process:
    ``{"single": s, "pendulum": s, "vector": {N: env-steps/s}, "cartpole": {N: env-steps/s}}``."""
    out: dict[str, Any] = {"env_id": env_id, "seconds": seconds, "repeats": repeats, "vector": {}, "cartpole": {}}
    single, pendulum = [], []
    for _ in range(repeats):  # interleaved, so a load change on the machine hits both alike
        pendulum.append(_single_rate("Pendulum-v1", seconds))
        single.append(_single_rate(env_id, seconds, **env_kwargs))
    out["single"], out["pendulum"] = statistics.median(single), statistics.median(pendulum)
    for n in n_envs_list:
        ours, cart = [], []
        for _ in range(repeats):
            cart.append(_vector_rate("CartPole-v1", n, seconds))
            ours.append(_vector_rate(env_id, n, seconds, **env_kwargs))
        out["vector"][n], out["cartpole"][n] = statistics.median(ours), statistics.median(cart)
    return out


def _time_walk(params: HybridArmParams, size: int, seconds: float, seed: int, gravity: bool = False) -> float:
    """Median seconds per warm-started solve of ``size`` problems along a random walk of the
    tensions and the pitch (±0.05 rad), like an env's delta actions. The tensions (6 N start,
    ±0.5 N steps, within [2, 20] N) are scaled by 10 / disks, so that every arm bends about as
    far as the 10-disk one (at full tension a 40-disk arm coils past 2π and finds no nearby
    equilibrium: that would time the fallback, not the solver). Without ``gravity`` by default:
    a 40-disk arm sags under its own weight (~1 N of disks on a 500 mm cantilever) into the same
    coiled regime, whatever the tensions."""
    rng = np.random.default_rng(seed)
    m = params.n_shafts
    scale = 10.0 / params.n_units
    t = np.full((size, m), 6.0 * scale)
    wrist = np.zeros((size, 3))
    one = solve_statics_batch(t[:1], params, wrist=wrist[:1], gravity=gravity)  # one cold solve, copied to the batch
    state = dataclasses.replace(one, curvatures=np.repeat(one.curvatures, size, axis=0),
                                inverse_jacobian=np.repeat(one.inverse_jacobian, size, axis=0))
    times: list[float] = []
    start = time.perf_counter()
    while time.perf_counter() - start < seconds or len(times) < 3:
        t = np.clip(t + rng.uniform(-0.5, 0.5, (size, m)) * scale, 2.0 * scale, 20.0 * scale)
        wrist[:, 0] = np.clip(wrist[:, 0] + rng.uniform(-0.05, 0.05, size), -1.5, 1.5)
        t0 = time.perf_counter()
        state = solve_statics_batch(t, params, wrist=wrist, guess=state, gravity=gravity)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def solve_scaling(disks: Sequence[int], batch: int, seconds: float, repeats: int,
                  seed: int = 0) -> dict[int, dict[str, float]]:
    """Median time of one warm-started statics solve for ``k`` disks in two segments (k // 2
    proximal), k in ``disks``: one problem (``"N=1"``) and a batch (``"N=<batch>"``), seconds."""
    out = {}
    for total in disks:
        per = total // 2
        params = dataclasses.replace(HybridArmParams(), disks_per_segment=(per, total - per))
        out[total] = {f"N={size}": _median(lambda p=params, s=size: _time_walk(p, s, seconds, seed), repeats)
                      for size in (1, batch)}
    return out


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env-id", default="cj_envs/HybridArmReach-v0")
    ap.add_argument("--n-envs", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--disks", type=int, nargs="+", default=[5, 10, 20, 30, 40])
    ap.add_argument("--no-scaling", action="store_true", help="skip table 3")
    ap.add_argument("--only-scaling", action="store_true", help="table 3 only")
    args = ap.parse_args(argv)
    if not args.only_scaling:
        env_tables(args)
    if not args.no_scaling:
        batch = 1024
        scaling = solve_scaling(args.disks, batch, min(args.seconds, 1.0), args.repeats)
        print("\nwarm-started statics solve vs disks (two equal segments, no gravity), median time per call\n")
        print(f"| disks | 1 problem (ms) | batch of {batch} (ms) | per problem in the batch (us) |")
        print("|------:|---------------:|-------------------:|------------------------------:|")
        for total, row in scaling.items():
            one, many = row["N=1"], row[f"N={batch}"]
            print(f"| {total:5d} | {one * 1e3:14.3f} | {many * 1e3:18.2f} | {many / batch * 1e6:29.2f} |")


def env_tables(args: argparse.Namespace) -> None:
    res = measure(args.env_id, args.n_envs, args.seconds, args.repeats)
    print(f"single env ({args.env_id} through gym.make, random actions), medians of {args.repeats} x "
          f"{args.seconds:g} s\n")
    print("| env                  | steps/s | ratio to Pendulum-v1 |")
    print("|----------------------|--------:|---------------------:|")
    print(f"| Pendulum-v1          | {res['pendulum']:7.0f} |                1.000 |")
    print(f"| {args.env_id.split('/')[-1]:20s} | {res['single']:7.0f} | {res['single'] / res['pendulum']:20.4f} |")
    print("\nnative vector env vs CartPole-v1's vector env, env-steps/s = N x steps/s\n")
    print("|    N | HybridArm env-steps/s | CartPole env-steps/s | ratio  |")
    print("|-----:|----------------------:|---------------------:|-------:|")
    for n in args.n_envs:
        ours, cart = res["vector"][n], res["cartpole"][n]
        print(f"| {n:4d} | {ours:21.0f} | {cart:20.0f} | {ours / cart:6.4f} |")


if __name__ == "__main__":
    main()
