"""Step rates of the helical-joint envs against Gymnasium's yardsticks, side by side in one run.

* single env through ``gym.make`` with random actions (resets included) vs ``Pendulum-v1``;
* the native vector env (``gym.make_vec``, ``vectorization_mode="vector_entry_point"``) at each
  N, in env-steps/s (N × steps/s), vs ``CartPole-v1``'s vector env at the same N.

Each rate is the median of ``--repeats`` runs of ``--seconds`` each, interleaved with its
yardstick, so the ratios hold on a shared, noisy machine (quote the ratios).

    python scripts/bench_vector_helical.py [--env-ids cj_envs/HelicalReach-v0] [--n-envs 1 64 1024 4096]
        [--seconds 1.0] [--repeats 3] [--kwargs '{"action_mode": "displacement"}'] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from cj_envs.bench import measure_single, measure_vector

ENV_IDS = ("cj_envs/HelicalReach-v0", "cj_envs/HelicalReach2-v0")
SINGLE_YARDSTICK = "Pendulum-v1"
VECTOR_YARDSTICK = "CartPole-v1"


def single_rate(env_id: str, seconds: float, **kwargs: Any) -> float:
    """Steps/s of one env made with ``gym.make`` under random actions (resets included): one
    window of :func:`cj_envs.bench.measure_single`."""
    return measure_single(env_id, seconds=seconds, repeats=1, **kwargs)


def vector_rate(env_id: str, num_envs: int, seconds: float, **kwargs: Any) -> float:
    """Env-steps/s (num_envs × steps/s) of the native vector env under random actions (its
    autoreset included): one window of :func:`cj_envs.bench.measure_vector`."""
    return measure_vector(env_id, num_envs, seconds=seconds, repeats=1, **kwargs)


def measure(env_id: str, n_envs_list: list[int] | tuple[int, ...] = (1, 64, 1024, 4096), seconds: float = 1.0,
            *, repeats: int = 3, **env_kwargs: Any) -> dict[str, Any]:
    """Medians of ``repeats`` interleaved runs: the single env and Pendulum-v1 (steps/s), the
    vector env and CartPole-v1's vector env at each N (env-steps/s), and their ratios."""
    single, pendulum = [], []
    vec: dict[int, list[float]] = {n: [] for n in n_envs_list}
    cart: dict[int, list[float]] = {n: [] for n in n_envs_list}
    for _ in range(repeats):
        single.append(single_rate(env_id, seconds, **env_kwargs))
        pendulum.append(single_rate(SINGLE_YARDSTICK, seconds))
        for n in n_envs_list:
            vec[n].append(vector_rate(env_id, n, seconds, **env_kwargs))
            cart[n].append(vector_rate(VECTOR_YARDSTICK, n, seconds))
    med = statistics.median
    out: dict[str, Any] = {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "single_steps_per_s": med(single),
        "pendulum_steps_per_s": med(pendulum),
        "single_ratio_to_pendulum": med(single) / med(pendulum),
        "vector": {},
    }
    for n in n_envs_list:
        out["vector"][n] = {
            "env_steps_per_s": med(vec[n]),
            "cartpole_env_steps_per_s": med(cart[n]),
            "ratio_to_cartpole": med(vec[n]) / med(cart[n]),
        }
    return out


def table(result: dict[str, Any]) -> str:
    kw = f" {result['env_kwargs']}" if result["env_kwargs"] else ""
    lines = [
        f"### {result['env_id']}{kw}",
        "",
        "| what | steps/s | yardstick | yardstick steps/s | ratio |",
        "|------|--------:|-----------|------------------:|------:|",
        f"| single env (gym.make) | {result['single_steps_per_s']:,.0f} | {SINGLE_YARDSTICK} | "
        f"{result['pendulum_steps_per_s']:,.0f} | {result['single_ratio_to_pendulum']:.3f} |",
    ]
    for n, row in result["vector"].items():
        lines.append(f"| vector env, N = {n} (env-steps/s) | {row['env_steps_per_s']:,.0f} | {VECTOR_YARDSTICK} "
                     f"N = {n} | {row['cartpole_env_steps_per_s']:,.0f} | {row['ratio_to_cartpole']:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-ids", nargs="*", default=list(ENV_IDS), choices=ENV_IDS)
    parser.add_argument("--n-envs", type=int, nargs="*", default=[1, 64, 1024, 4096])
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--kwargs", type=json.loads, default={}, help="env kwargs as JSON")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args(argv)
    if any(n < 1 for n in args.n_envs) or args.seconds <= 0 or args.repeats < 1:
        parser.error("--n-envs must be >= 1, --seconds > 0, --repeats >= 1")
    results = []
    for env_id in args.env_ids:
        result = measure(env_id, args.n_envs, args.seconds, repeats=args.repeats, **args.kwargs)
        results.append(result)
        print(table(result), end="\n\n", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2, default=lambda o: o.item() if isinstance(o, np.generic) else str(o))


if __name__ == "__main__":
    main()
