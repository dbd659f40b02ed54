"""The ``cj-envs dataset`` and ``cj-envs fit`` verbs (the learned estimators' data and training)::

    cj-envs dataset --system hybrid_arm --out runs/learned/ds/hybrid_arm [--train 98304 --val 8192
                    --test 8192] [--shard-size K] [--seed 0] [--workers 2] [--no-progress]
    cj-envs fit --system hybrid_arm --data runs/learned/ds/hybrid_arm --out hybrid_arm.pt [--seed 0]
                [--max-epochs 300] [--patience 20] [--max-minutes M] [--hidden H --layers L]
                [--batch-size B] [--lr LR] [--log-dir runs/learned/tb/hybrid_arm] [--threads 1]

Counts are samples (paths of 40 steps for the notched tube). torch is imported by ``fit`` only.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

__all__ = ["add_parsers", "cmd_dataset", "cmd_fit"]

_DEFAULT_COUNTS = {"points": (98304, 8192, 8192), "sequences": (2560, 256, 256)}


def add_parsers(sub: Any) -> None:
    """Add the ``dataset`` and ``fit`` sub-commands to the ``cj-envs`` parser's subparsers."""
    from cj_envs.learned.systems import SYSTEMS

    d = sub.add_parser("dataset", help="sample a system's analytic model into .npz shards (train/val/test by seed) "
                       "for a learned estimator; finished shards are skipped")
    d.add_argument("--system", required=True, choices=SYSTEMS)
    d.add_argument("--out", required=True, help="dataset folder")
    d.add_argument("--train", type=int, default=None, help="training samples (default 98304 points / 2560 paths)")
    d.add_argument("--val", type=int, default=None, help="validation samples (default 8192 / 256)")
    d.add_argument("--test", type=int, default=None, help="test samples (default 8192 / 256)")
    d.add_argument("--shard-size", type=int, default=None, help="samples per shard (default 2048 points / 64 paths)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--workers", type=int, default=2, help="processes (default 2; 1: this process)")
    d.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    d.set_defaults(func=cmd_dataset)

    f = sub.add_parser("fit", help="train a system's learned estimator on a dataset folder into a checkpoint")
    f.add_argument("--system", required=True, choices=SYSTEMS)
    f.add_argument("--data", required=True, help="dataset folder (from cj-envs dataset)")
    f.add_argument("--out", required=True, help="checkpoint path (.pt)")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--max-epochs", type=int, default=300)
    f.add_argument("--patience", type=int, default=20, help="epochs without a better validation loss before stopping")
    f.add_argument("--max-minutes", type=float, default=None, help="wall-time bound (the best weights are kept)")
    f.add_argument("--hidden", type=int, default=None, help="hidden units (default 256 MLP / 128 GRU)")
    f.add_argument("--layers", type=int, default=None, help="hidden layers of the MLP or the GRU's head")
    f.add_argument("--batch-size", type=int, default=None, help="default 512 points / 32 paths")
    f.add_argument("--lr", type=float, default=2e-3)
    f.add_argument("--log-dir", default=None, help="TensorBoard folder (default: none)")
    f.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    f.add_argument("--quiet", action="store_true", help="no line per epoch")
    f.set_defaults(func=cmd_fit)


def cmd_dataset(args: argparse.Namespace) -> int:
    from cj_envs.learned.datasets import generate_dataset
    from cj_envs.learned.systems import get_system

    defaults = _DEFAULT_COUNTS[get_system(args.system).kind]
    counts = [v if v is not None else dv for v, dv in zip((args.train, args.val, args.test), defaults, strict=True)]
    report = generate_dataset(args.system, args.out, train=counts[0], val=counts[1], test=counts[2],
                              shard_size=args.shard_size, seed=args.seed, workers=args.workers,
                              progress=not args.no_progress)
    print(f"dataset {args.system} in {report['out']}: {report['made']} shards made, {report['skipped']} skipped, "
          f"{report['samples']} samples in {report['seconds']:.1f} s ({report['samples_per_s']:.0f} samples/s, "
          f"{args.workers} worker{'s' if args.workers > 1 else ''})")
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from cj_envs.learned.training import fit

    arch = {k: v for k, v in (("hidden", args.hidden), ("layers", args.layers)) if v is not None}
    report = fit(args.system, args.data, args.out, seed=args.seed, max_epochs=args.max_epochs,
                 patience=args.patience, batch_size=args.batch_size, lr=args.lr, arch=arch or None,
                 log_dir=args.log_dir, max_minutes=args.max_minutes, threads=args.threads, verbose=not args.quiet)
    print(f"fit {args.system}: {report['epochs']} epochs (best {report['best_epoch']}, {report['stopped']}) in "
          f"{report['seconds']:.0f} s; validation loss {report['first_val_loss']:.3e} -> {report['val_loss']:.3e}; "
          f"checkpoint {report['checkpoint']}")
    if report["metrics"]:
        print("test errors: " + json.dumps({k: v for k, v in report["metrics"].items() if isinstance(v, dict)}))
    return 0
