"""Train the learned estimators of every system (or those named) on the datasets of
``scripts/make_datasets.py``, as ``cj-envs fit`` does one at a time; ``--ship`` copies the
checkpoints of the systems with a learned backend into the package data (cj_envs/data/learned/).

    OMP_NUM_THREADS=1 python scripts/fit_estimators.py [--root runs/learned/ds] [--out runs/learned]
        [--systems hybrid_arm notched_tube helical helical_series] [--ship]

The epoch counts below are those of the shipped checkpoints (their wall-time-bounded runs
stopped there), so the same seed and data give the same weights.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from cj_envs.learned.systems import SYSTEMS
from cj_envs.learned.training import fit

#: max epochs per system (where the shipped checkpoints' wall-time-bounded runs stopped)
EPOCHS = {"hybrid_arm": 212, "notched_tube": 74, "helical": 70, "helical_series": 87}
#: the systems with backend="learned", whose checkpoints the package ships
SHIPPED = ("hybrid_arm", "notched_tube", "helical", "helical_series")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="runs/learned/ds")
    ap.add_argument("--out", default="runs/learned")
    ap.add_argument("--systems", nargs="+", default=list(SYSTEMS), choices=list(SYSTEMS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ship", action="store_true",
                    help="copy the checkpoints of the systems with a learned backend into the package")
    args = ap.parse_args(argv)
    for system in args.systems:
        out = Path(args.out) / f"{system}.pt"
        r = fit(system, f"{args.root}/{system}", out, seed=args.seed, max_epochs=EPOCHS[system], patience=25,
                log_dir=Path(args.out) / "tb" / system, verbose=False)
        print(f"{system}: {r['epochs']} epochs, val loss {r['val_loss']:.3e}, tip "
              f"{json.dumps(r['metrics'].get('tip', {}))}")
        if args.ship and system in SHIPPED:
            dest = Path(__file__).resolve().parents[1] / "cj_envs" / "data" / "learned" / f"{system}.pt"
            shutil.copyfile(out, dest)
            print(f"  shipped to {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
