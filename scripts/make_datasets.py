"""Generate the learned estimators' datasets of every system (or those named), as
``cj-envs dataset`` does one at a time, into ``--root/<system>``; finished shards are skipped.

    OMP_NUM_THREADS=1 python scripts/make_datasets.py [--root runs/learned/ds] [--systems hybrid_arm ...]
        [--workers 1] [--seed 0]

Default counts: 98304/8192/8192 samples for the point systems, 2560/256/256 paths of 40 steps for
the notched tube (what the shipped checkpoints were trained on).
"""

from __future__ import annotations

import argparse
import sys

from cj_envs.learned.cli import _DEFAULT_COUNTS
from cj_envs.learned.datasets import generate_dataset
from cj_envs.learned.systems import SYSTEMS, get_system


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="runs/learned/ds")
    ap.add_argument("--systems", nargs="+", default=list(SYSTEMS), choices=list(SYSTEMS))
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    for system in args.systems:
        train, val, test = _DEFAULT_COUNTS[get_system(system).kind]
        r = generate_dataset(system, f"{args.root}/{system}", train=train, val=val, test=test, seed=args.seed,
                             workers=args.workers)
        print(f"{system}: {r['made']} shards made, {r['skipped']} skipped, {r['samples_per_s']:.0f} samples/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
