"""Speed of the hybrid-arm reach envs: the single env, the native vector env and the statics solver.

Prints three tables, each measured side by side in one process (the machine may be shared and
noisy, so the ratios to the yardsticks measured in the same run are what to compare):

1. the single env through ``gym.make`` with random actions vs ``gym.make("Pendulum-v1")``;
2. the native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``) at
   each N vs CartPole-v1's own vector env at the same N, in env-steps/s (N × steps/s);
3. the statics solve time against the number of disks (units per segment varied in the
   params), one problem and a batch of 1024 (warm-started steps of an env-like walk whose
   tensions scale with 10 / disks, without gravity: ``bench_hybrid_arm.py scaling``).

Tables 1 and 2 have a row per statics engine (``--engines``, the envs' ``backend_kwargs``
engine; default numpy and numba when installed), table 3 columns per engine.

Every figure is the median of ``--repeats`` timed runs of ``--seconds`` each.

    python scripts/bench_vector_hybrid_arm.py [--env-id cj_envs/HybridArmReach-v0] [--n-envs 1 64 1024 4096]
                                              [--seconds 2] [--repeats 3] [--no-scaling]
                                              [--engines numpy numba]

``measure(env_id, n_envs_list, seconds)`` returns the numbers of tables 1 and 2 as a dict.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
from bench_hybrid_arm import ENGINES, scaling_table  # (scripts/ is the script's own directory)

import cj_envs
from cj_envs.bench import measure_single, measure_vector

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


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env-id", default="cj_envs/HybridArmReach-v0")
    ap.add_argument("--n-envs", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--disks", type=int, nargs="+", default=[5, 10, 20, 30, 40])
    ap.add_argument("--no-scaling", action="store_true", help="skip table 3")
    ap.add_argument("--engines", nargs="+", default=list(ENGINES), choices=["numpy", "numba"],
                    help="the statics engines (backend_kwargs engine) to measure, alternately")
    ap.add_argument("--only-scaling", action="store_true", help="table 3 only")
    args = ap.parse_args(argv)
    if not args.only_scaling:
        env_tables(args)
    if not args.no_scaling:
        print()
        scaling_table(args.disks, 1024, min(args.seconds, 1.0), args.repeats, args.engines)


def env_tables(args: argparse.Namespace) -> None:
    """Tables 1 and 2, one row per engine (each engine's rates with yardsticks of its own turn)."""
    results = {e: measure(args.env_id, args.n_envs, args.seconds, args.repeats, backend_kwargs={"engine": e})
               for e in args.engines}
    name = args.env_id.split("/")[-1]
    print(f"single env ({args.env_id} through gym.make, random actions), medians of {args.repeats} x "
          f"{args.seconds:g} s\n")
    print("| engine | env steps/s | Pendulum-v1 steps/s | ratio to Pendulum-v1 |")
    print("|---|---:|---:|---:|")
    for e, res in results.items():
        print(f"| {e} | {res['single']:.0f} | {res['pendulum']:.0f} | {res['single'] / res['pendulum']:.4f} |")
    print(f"\nnative vector env of {name} vs CartPole-v1's vector env, env-steps/s = N x steps/s\n")
    print("| engine | N | env-steps/s | CartPole env-steps/s | ratio |")
    print("|---|---:|---:|---:|---:|")
    for e, res in results.items():
        for n in args.n_envs:
            ours, cart = res["vector"][n], res["cartpole"][n]
            print(f"| {e} | {n} | {ours:.0f} | {cart:.0f} | {ours / cart:.4f} |")


if __name__ == "__main__":
    main()
