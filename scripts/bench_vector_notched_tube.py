"""Step rates of the notched tube envs, single and native vector, against Gymnasium's yardsticks.

Measured side by side in one process (the machine is shared and noisy: read the ratios):

1. the single env through ``gym.make`` with random actions (resets included) against
   ``gym.make("Pendulum-v1")``;
2. the native vector env (``gym.make_vec``) at N = 1, 64, 1024, 4096 in env-steps/s
   (N × steps/s) against ``gym.make_vec("CartPole-v1", vectorization_mode="vector_entry_point")``
   at the same N;
3. (``--scaling``) one warm :func:`~cj_envs.models.notched_tube.solve_statics` — a step's
   solve, from an equilibrium to new pulls — against the number of beams, for one tube and for
   a batch of 1024;
4. (``--compile``) the numba engine's first call in a fresh process with an empty kernel cache
   (compilation) and with the cache it left (loading), each in its own subprocess.

1 and 2 run once per ``--engines`` (``numpy``, ``numba``: ``backend_kwargs={"engine": ...}``),
side by side with the same yardsticks.

Every rate is the median of ``--repeats`` windows of ``--seconds`` (``cj_envs.bench``'s
harness). :func:`measure` is importable and returns the numbers as a dict.

    python scripts/bench_vector_notched_tube.py [--seconds 1] [--repeats 3] [--ns 1 64 1024 4096]
        [--engines numpy numba] [--scaling] [--compile]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from cj_envs.bench import measure_single, measure_vector
from cj_envs.models import notched_tube as nt

ENV_ID = "cj_envs/NotchedTubeReach-v0"


def measure(env_id: str = ENV_ID, n_envs_list: Sequence[int] = (1, 64, 1024, 4096), seconds: float = 1.0,
            *, repeats: int = 3, engines: Sequence[str] = ("numpy", "numba")) -> dict[str, Any]:
    """Single-env steps/s and vector env-steps/s of ``env_id`` on each engine, with their
    yardsticks and ratios (the yardsticks measured once per row, between the engines)."""
    out: dict[str, Any] = {"env_id": env_id, "seconds": seconds, "repeats": repeats, "engines": list(engines)}
    pendulum = measure_single("Pendulum-v1", seconds=seconds, repeats=repeats)
    single = {e: measure_single(env_id, seconds=seconds, repeats=repeats, backend_kwargs={"engine": e})
              for e in engines}
    out["single"] = {"pendulum_steps_per_s": pendulum,
                     **{e: {"steps_per_s": r, "ratio": r / pendulum} for e, r in single.items()}}
    rows = []
    for n in n_envs_list:
        cartpole = measure_vector("CartPole-v1", n, seconds=seconds, repeats=repeats)
        row: dict[str, Any] = {"num_envs": n, "cartpole_env_steps_per_s": cartpole}
        for e in engines:
            rate = measure_vector(env_id, n, seconds=seconds, repeats=repeats, backend_kwargs={"engine": e})
            row[e] = {"env_steps_per_s": rate, "ratio": rate / cartpole}
        rows.append(row)
    out["vector"] = rows
    return out


def compile_times(repeats: int = 1) -> dict[str, float]:
    """Seconds of the numba engine's first solve in a fresh process (import included): with an
    empty kernel cache (numba compiles) and again with the cache that run left (it loads)."""
    code = ("import time; t = time.perf_counter(); import numpy as np; "
            "from cj_envs.models import notched_tube as nt; "
            "nt.solve_statics(np.array([5.0, 0, 0, 0]), engine='numba'); print(time.perf_counter() - t)")
    out: dict[str, list[float]] = {"compile_s": [], "cached_s": []}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            for key in ("compile_s", "cached_s"):
                res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True)
                out[key].append(float(res.stdout.split()[-1]))
    baseline = subprocess.run([sys.executable, "-c", code.replace("engine='numba'", "engine='numpy'")],
                              capture_output=True, text=True, check=True)
    return {"compile_s": float(np.median(out["compile_s"])), "cached_s": float(np.median(out["cached_s"])),
            "numpy_first_call_s": float(baseline.stdout.split()[-1])}


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def solve_scaling(n_beams_list: Sequence[int] = (2, 4, 8, 12, 16, 22), batch: int = 1024,
                  repeats: int = 3, engine: str = "numpy") -> list[dict[str, Any]]:
    """Time of one warm solve (rest state under pulls P0 → pulls P1, as in an env step) against
    the number of beams, for one tube and for ``batch`` tubes with random pulls."""
    rng = np.random.default_rng(0)
    rows = []
    for n in n_beams_list:
        p = dataclasses.replace(nt.NotchedTubeParams(), n_beams=n)
        p0 = np.zeros((batch, 4))
        p0[:, :2] = rng.uniform(0.0, 14.0, (batch, 2))
        p1 = p0.copy()
        p1[:, :2] = rng.uniform(0.0, 14.0, (batch, 2))
        start_one = nt.solve_statics(p0[0], p, engine=engine)
        start_all = nt.solve_statics(p0, p, engine=engine)
        one = nt.solve_statics(p1[0], p, start_one, engine=engine)
        many = nt.solve_statics(p1, p, start_all, engine=engine)
        t_one = _median_time(lambda a=p1[0], q=p, s=start_one: nt.solve_statics(a, q, s, engine=engine),
                             max(repeats, 5))
        t_all = _median_time(lambda a=p1, q=p, s=start_all: nt.solve_statics(a, q, s, engine=engine), repeats)
        rows.append({"engine": engine, "n_beams": n, "one_ms": t_one * 1e3, "one_iterations": one.iterations,
                     "batch": batch, "batch_ms": t_all * 1e3, "batch_us_per_tube": t_all / batch * 1e6,
                     "batch_iterations_max": many.iterations,
                     "batch_converged": float(np.mean(many.converged))})
    return rows


def print_tables(res: dict[str, Any], scaling: list[dict[str, Any]] | None,
                 compile_s: dict[str, float] | None = None) -> None:
    s = res["single"]
    engines = res["engines"]
    print(f"\n1. single env through gym.make ({res['env_id']}), median of {res['repeats']} × {res['seconds']} s")
    print(f"{'env':<44} {'steps/s':>10} {'vs Pendulum-v1':>15}")
    print(f"{'Pendulum-v1':<44} {s['pendulum_steps_per_s']:>10.0f} {1.0:>15.4f}")
    for e in engines:
        print(f"{res['env_id'] + ' [' + e + ']':<44} {s[e]['steps_per_s']:>10.1f} {s[e]['ratio']:>15.4f}")
    print("\n2. native vector env, env-steps/s (N × steps/s), against CartPole-v1's vector env at the same N")
    head = "".join(f" {e + ' env-steps/s':>20} {'ratio':>9}" for e in engines)
    print(f"{'N':>6} {'CartPole env-steps/s':>21}{head}")
    for r in res["vector"]:
        cells = "".join(f" {r[e]['env_steps_per_s']:>20.0f} {r[e]['ratio']:>9.5f}" for e in engines)
        print(f"{r['num_envs']:>6} {r['cartpole_env_steps_per_s']:>21.0f}{cells}")
    if scaling:
        print("\n3. one warm solve_statics (a step's solve) against the number of beams")
        print(f"{'engine':>7} {'beams':>6} {'one tube ms':>12} {'iters':>6} {'batch':>6} {'batch ms':>9} "
              f"{'us/tube':>8} {'iters (max)':>12} {'converged':>10}")
        for r in scaling:
            print(f"{r['engine']:>7} {r['n_beams']:>6} {r['one_ms']:>12.2f} {r['one_iterations']:>6} {r['batch']:>6} "
                  f"{r['batch_ms']:>9.1f} {r['batch_us_per_tube']:>8.1f} {r['batch_iterations_max']:>12} "
                  f"{r['batch_converged']:>10.3f}")
    if compile_s:
        print("\n4. first solve in a fresh process (import included), s")
        print(f"numba, empty cache (compiles): {compile_s['compile_s']:.1f}; "
              f"numba, cached: {compile_s['cached_s']:.2f}; numpy: {compile_s['numpy_first_call_s']:.2f}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default=ENV_ID)
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ns", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--engines", nargs="+", default=["numpy", "numba"], choices=["numpy", "numba"])
    parser.add_argument("--scaling", action="store_true", help="also time solve_statics against the beam count")
    parser.add_argument("--compile", action="store_true", help="also time the numba kernel's compile and cache load")
    parser.add_argument("--json", default=None, help="write the numbers to this JSON file")
    args = parser.parse_args(argv)
    res = measure(args.env_id, args.ns, args.seconds, repeats=args.repeats, engines=args.engines)
    scaling = None
    if args.scaling:
        scaling = [row for e in args.engines for row in solve_scaling(repeats=args.repeats, engine=e)]
        res["solve_scaling"] = scaling
    compile_s = compile_times() if args.compile else None
    if compile_s:
        res["compile"] = compile_s
    print_tables(res, scaling, compile_s)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return res


if __name__ == "__main__":
    main()
