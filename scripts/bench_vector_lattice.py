"""Step rates of the lattice envs against Gymnasium's yardsticks, side by side in one run.

    python scripts/bench_vector_lattice.py [--seconds 1.0] [--repeats 3] [--ns 1 64 1024 4096]
        [--engine auto|numpy|numba] [--threads 1]

* the single env through ``gym.make`` (its wrappers, random actions from a fixed pool, resets
  included) against ``gym.make("Pendulum-v1")``;
* the native vector env (``gym.make_vec``, next-step autoreset, random actions) at each N, in
  env-steps per second (N × vector steps/s), against ``gym.make_vec("CartPole-v1", num_envs=N,
  vectorization_mode="vector_entry_point")`` at the same N.

Rates are medians of ``repeats`` windows of ``seconds`` each; the machine is shared and noisy,
so read the ratios (measured in the same run). :func:`measure` is importable.
"""

from __future__ import annotations

import argparse
from typing import Any

import cj_envs  # noqa: F401  (registers the IDs)
from cj_envs.bench import measure_single, measure_vector

DEFAULT_NS = (1, 64, 1024, 4096)


def single_rate(env_id: str, seconds: float = 1.0, repeats: int = 3, seed: int = 0, **kwargs: Any) -> float:
    """Steps/s of ``gym.make(env_id)`` with random actions (resets included):
    :func:`cj_envs.bench.measure_single`, the median of ``repeats`` windows."""
    return measure_single(env_id, seconds=seconds, repeats=repeats, seed=seed, **kwargs)


def vector_rate(env_id: str, n: int, seconds: float = 1.0, repeats: int = 3, seed: int = 0,
                **kwargs: Any) -> float:
    """Env-steps/s (N × steps/s) of ``gym.make_vec(env_id, num_envs=n)``'s native vector env:
    :func:`cj_envs.bench.measure_vector`, the median of ``repeats`` windows."""
    return measure_vector(env_id, n, seconds=seconds, repeats=repeats, seed=seed, **kwargs)


def measure(env_id: str = "cj_envs/LatticeShape-v0", n_envs_list=DEFAULT_NS, seconds: float = 1.0,
            repeats: int = 3, engine: str = "auto", threads: int = 1) -> dict[str, Any]:
    """Rates of ``env_id`` (``backend_kwargs`` engine and threads, the vector env's) and the
    yardsticks, measured side by side; ratios to the yardsticks."""
    single = single_rate(env_id, seconds, repeats, backend_kwargs={"engine": engine})
    pendulum = single_rate("Pendulum-v1", seconds, repeats)
    out: dict[str, Any] = {
        "env_id": env_id,
        "engine": engine,
        "threads": threads,
        "single": {"steps_per_s": single, "pendulum_steps_per_s": pendulum, "ratio": single / pendulum},
        "vector": {},
    }
    for n in n_envs_list:
        rate = vector_rate(env_id, n, seconds, repeats, backend_kwargs={"engine": engine, "threads": threads})
        cart = vector_rate("CartPole-v1", n, seconds, repeats)
        out["vector"][int(n)] = {"env_steps_per_s": rate, "cartpole_env_steps_per_s": cart, "ratio": rate / cart}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env-id", default="cj_envs/LatticeShape-v0")
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ns", type=int, nargs="+", default=list(DEFAULT_NS))
    ap.add_argument("--engine", default="auto", choices=("auto", "numpy", "numba"))
    ap.add_argument("--threads", type=int, default=1, help="numba threads of the vector env (numba engine)")
    args = ap.parse_args()
    res = measure(args.env_id, args.ns, args.seconds, args.repeats, args.engine, args.threads)
    s = res["single"]
    print(f"{res['env_id']}  engine={res['engine']} threads={res['threads']}")
    print(f"{'single env (gym.make)':32s} {s['steps_per_s']:>12,.0f} steps/s   "
          f"Pendulum-v1 {s['pendulum_steps_per_s']:>10,.0f}   ratio {s['ratio']:.3f}")
    print(f"{'vector env, N':32s} {'env-steps/s':>12s}   {'CartPole-v1':>22s}   ratio")
    for n, v in res["vector"].items():
        print(f"{n:32d} {v['env_steps_per_s']:>12,.0f}   {v['cartpole_env_steps_per_s']:>22,.0f}   {v['ratio']:.3f}")


if __name__ == "__main__":
    main()
