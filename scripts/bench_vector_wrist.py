"""Speed of the pneumatic wrist envs: the single env against Pendulum-v1, the native vector env
(WristSutureVectorEnv) against CartPole-v1's vector env, measured side by side in one process.

The machine may be shared and noisy: every number is the median of ``--repeats`` runs, and the
ratios to the yardsticks measured in the same run are what to compare across machines.

Usage::

    python scripts/bench_vector_wrist.py                       # both IDs, both engines, N = 1, 64, 1024, 4096
    python scripts/bench_vector_wrist.py --ids cj_envs/WristSuture-v0 --n 1 64 --seconds 1
    python scripts/bench_vector_wrist.py --engines numpy       # the numpy reference only

``--engines`` picks the simulator engines to measure (``backend_kwargs={"engine": ...}``):
``numpy`` (the reference implementation) and ``numba`` (the compiled control step, needs
``pip install 'cj_envs[fast]'``; skipped with a note when numba is missing). Each engine's rows
have their own yardstick runs beside them. Before measuring, the script reports the kernel's
compile cost in a fresh process (first call, and the call that loads it from numba's cache).

``measure(env_id, n_envs_list, seconds)`` returns the numbers as a dict (the table is printed
from it), for the general ``cj-envs bench``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from typing import Any

import cj_envs  # noqa: F401  (registers the IDs)
from cj_envs.bench import measure_single, measure_vector

IDS = ("cj_envs/WristSuture-v0", "cj_envs/WristSutureForce-v0")
N_ENVS = (1, 64, 1024, 4096)
_POOL = 16  # pre-drawn random actions, cycled (the sampler is not what is measured)


def _single_rate(env_id: str, seconds: float, **kwargs: Any) -> float:
    """Steps/s of ``gym.make(env_id)`` (its wrappers included) under random actions: one window
    of :func:`cj_envs.bench.measure_single`."""
    return measure_single(env_id, seconds=seconds, repeats=1, **kwargs)


def _vector_rate(env_id: str, num_envs: int, seconds: float, **kwargs: Any) -> float:
    """Env-steps/s (num_envs × steps/s) of the native vector env: one window (at least 3 steps)
    of :func:`cj_envs.bench.measure_vector`."""
    return measure_vector(env_id, num_envs, seconds=seconds, repeats=1, min_steps=3, **kwargs)


def measure(env_id: str, n_envs_list: Sequence[int] = N_ENVS, seconds: float = 2.0, *, repeats: int = 3,
            **env_kwargs: Any) -> dict[str, Any]:
    """Medians over ``repeats`` of: the single env's steps/s and Pendulum-v1's, and per N the
    vector env's env-steps/s and CartPole-v1's vector env's; with the ratios."""
    single, pendulum = [], []
    for _ in range(repeats):
        pendulum.append(_single_rate("Pendulum-v1", seconds / 2))
        single.append(_single_rate(env_id, seconds, **env_kwargs))
    out: dict[str, Any] = {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "repeats": repeats,
        "single": {"steps_per_s": statistics.median(single), "pendulum_steps_per_s": statistics.median(pendulum)},
        "vector": {},
    }
    out["single"]["ratio_to_pendulum"] = out["single"]["steps_per_s"] / out["single"]["pendulum_steps_per_s"]
    for n in n_envs_list:
        ours, cart = [], []
        for _ in range(repeats):
            cart.append(_vector_rate("CartPole-v1", n, seconds / 2))
            ours.append(_vector_rate(env_id, n, seconds, **env_kwargs))
        row = {"env_steps_per_s": statistics.median(ours), "cartpole_env_steps_per_s": statistics.median(cart)}
        row["ratio_to_cartpole"] = row["env_steps_per_s"] / row["cartpole_env_steps_per_s"]
        out["vector"][int(n)] = row
    return out


def table(results: Sequence[dict[str, Any]]) -> str:
    lines = ["| env | N | env-steps/s | yardstick | yardstick env-steps/s | ratio |",
             "|-----|---|-------------|-----------|-----------------------|-------|"]
    for r in results:
        kw = {k: v for k, v in r["env_kwargs"].items() if k != "backend_kwargs"}
        engine = r["env_kwargs"].get("backend_kwargs", {}).get("engine")
        name = r["env_id"] + (f" [{engine}]" if engine else "") + (f" {kw}" if kw else "")
        s = r["single"]
        lines.append(f"| {name} | single (gym.make) | {s['steps_per_s']:,.0f} | Pendulum-v1 | "
                     f"{s['pendulum_steps_per_s']:,.0f} | {s['ratio_to_pendulum']:.4f} |")
        for n, v in r["vector"].items():
            lines.append(f"| {name} | {n} | {v['env_steps_per_s']:,.0f} | CartPole-v1 vector | "
                         f"{v['cartpole_env_steps_per_s']:,.0f} | {v['ratio_to_cartpole']:.4f} |")
    return "\n".join(lines)


_COMPILE_PROBE = """
import time
t0 = time.perf_counter()
import numpy as np
from cj_envs.models.pneumatic_wrist import WristSimulator
sim = WristSimulator(engine="numba")
t1 = time.perf_counter()
sim.advance(sim.rest_state(), np.zeros(4), 20)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def compile_cost() -> dict[str, float]:
    """Seconds a fresh process spends on the numba kernel: importing numba with the simulator,
    then its first call, once with an empty numba cache (compiling) and once more (loading the
    machine code the first process cached)."""
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("compile", "cached"):
            run = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], capture_output=True, text=True, env=env,
                                 check=True)
            imp, first = map(float, run.stdout.split())
            out[f"import_s_{label}"], out[f"first_call_s_{label}"] = imp, first
    return out


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ids", nargs="+", default=list(IDS))
    ap.add_argument("--n", nargs="+", type=int, default=list(N_ENVS), help="numbers of envs of the vector env")
    ap.add_argument("--seconds", type=float, default=2.0, help="measuring time per run (s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--randomization", default=None, help="a preset (moderate, wide) for the wrist envs")
    ap.add_argument("--json", default=None, help="also write the numbers here")
    ap.add_argument("--engines", nargs="+", default=["numpy", "numba"], choices=["numpy", "numba"],
                    help="simulator engines to measure")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.seconds <= 0 or any(n < 1 for n in args.n):
        ap.error("--repeats and --n must be >= 1 and --seconds > 0")
    engines = list(args.engines)
    report: dict[str, Any] = {"results": []}
    if "numba" in engines:
        if importlib.util.find_spec("numba") is None:
            print("numba is not installed (pip install 'cj_envs[fast]'): the numba engine is not measured")
            engines.remove("numba")
        else:
            cost = report["numba_compile"] = compile_cost()
            print(f"numba kernel in a fresh process: import {cost['import_s_compile']:.2f} s, first call "
                  f"{cost['first_call_s_compile']:.2f} s compiling, {cost['first_call_s_cached']:.2f} s from the cache")
    kw = {"randomization": args.randomization} if args.randomization else {}
    for engine in engines:
        for i in args.ids:
            res = measure(i, args.n, args.seconds, repeats=args.repeats, backend_kwargs={"engine": engine}, **kw)
            res["engine"] = engine
            report["results"].append(res)
    print(table(report["results"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)


if __name__ == "__main__":
    main()
