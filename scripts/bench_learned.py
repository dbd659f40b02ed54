"""Benchmarks of the learned estimators (issue 12): held-out accuracy and speed against the
analytic models, in one run.

    OMP_NUM_THREADS=1 python scripts/bench_learned.py --data runs/learned/ds [--systems hybrid_arm notched_tube]
        [--seconds 1] [--repeats 3] [--ns 1 1024] [--json results/learned_bench.json]
        [--perception] [--perception-epochs 60]

* accuracy: the shipped checkpoint of each system on the test split of ``DATA/<system>`` (made by
  ``cj-envs dataset --system S --out DATA/S``, seeds disjoint from training): mean and 95th
  percentile position error, mm and % of the manipulator's length, of the tip (the arm's jaw tip,
  the tube's tip; the tube by loading and unloading step) and of every output point;
* speed: env steps/s of the analytic and the learned backend of the reach env, measured
  alternately in the same run (:func:`cj_envs.bench.measure_single` at batch 1,
  :func:`~cj_envs.bench.measure_vector` for the native vector env at each N), and their ratio;
* ``--perception``: the hybrid arm's shape perception (:mod:`cj_envs.learned.perception`),
  trained on the arm's train split, backbone error on its test split vs markers and noise.

Medians of ``--repeats`` windows; all on one thread.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

ENVS = {"hybrid_arm": "cj_envs/HybridArmReach-v0", "notched_tube": "cj_envs/NotchedTubeReach-v0"}


def accuracy(system: str, data: Path) -> dict:
    from cj_envs.learned.datasets import load_split
    from cj_envs.learned.inference import Estimator
    from cj_envs.learned.training import test_errors

    est = Estimator(system=system)
    return test_errors(est, load_split(data / system, "test", system))


def speed(system: str, ns: list[int], seconds: float, repeats: int, inference: str) -> dict:
    from cj_envs.bench import measure_single, measure_vector

    env_id = ENVS[system]
    out: dict = {}
    for n in ns:
        rates = {}
        for backend, kw in (("analytic", {}), ("learned", {"backend_kwargs": {"inference": inference}})):
            if n == 1:
                rates[backend] = measure_single(env_id, seconds=seconds, repeats=repeats, backend=backend, **kw)
            else:
                rates[backend] = measure_vector(env_id, n, seconds=seconds, repeats=repeats, backend=backend, **kw)
        rates["ratio"] = rates["learned"] / rates["analytic"]
        out[str(n)] = rates
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="runs/learned/ds", help="folder of the datasets, one per system")
    ap.add_argument("--systems", nargs="+", default=list(ENVS), choices=list(ENVS))
    ap.add_argument("--ns", type=int, nargs="+", default=[1, 1024])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--inference", default="auto", choices=["auto", "torch", "numpy"])
    ap.add_argument("--no-speed", action="store_true")
    ap.add_argument("--perception", action="store_true", help="also train and score the arm's shape perception")
    ap.add_argument("--perception-epochs", type=int, default=60)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    import torch

    torch.set_num_threads(1)
    data = Path(args.data)
    res: dict = {"accuracy": {}, "speed": {}, "inference": args.inference}
    for system in args.systems:
        acc = accuracy(system, data)
        res["accuracy"][system] = acc
        L = acc["length_mm"]
        print(f"\n## {system}: test split, {acc['samples']} samples, length {L:g} mm")
        print("| error of | mean (mm) | p95 (mm) | mean (% L) | p95 (% L) | max (mm) |\n|---|---|---|---|---|---|")
        for key in ("tip", "tip_loading", "tip_unloading", "points"):
            if key in acc:
                e = acc[key]
                print(f"| {key} | {e['mean_mm']:.3f} | {e['p95_mm']:.3f} | {e['mean_pct']:.2f} | {e['p95_pct']:.2f} "
                      f"| {e['max_mm']:.2f} |")
        sys.stdout.flush()
        if not args.no_speed:
            sp = speed(system, args.ns, args.seconds, args.repeats, args.inference)
            res["speed"][system] = sp
            print(f"\n| {system} env steps/s | analytic | learned ({args.inference}) | ratio |\n|---|---|---|---|")
            for n, r in sp.items():
                where = "single env (batch 1)" if n == "1" else f"vector env, N = {n}"
                print(f"| {where} | {r['analytic']:,.0f} | {r['learned']:,.0f} | {r['ratio']:.1f}x |")
            sys.stdout.flush()
    if args.perception:
        from cj_envs.learned.perception import evaluate_perception

        res["perception"] = evaluate_perception(data / "hybrid_arm", epochs=args.perception_epochs)
        print("\n## hybrid arm shape perception: motor tensions + noisy markers -> every disk (test split)")
        print("| markers (disks) | noise (mm) | mean disk error (mm) | p95 (mm) | tip disk mean (mm) |")
        print("|---|---|---|---|---|")
        for row in res["perception"]["rows"]:
            print(f"| {row['markers']} | {row['noise_mm']:g} | {row['mean_mm']:.3f} | {row['p95_mm']:.3f} | "
                  f"{row['last_disk_mean_mm']:.3f} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
