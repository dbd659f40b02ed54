"""Step-rate benchmark of every env (the same as ``cj-envs bench``; ``--help`` for the options).

    python scripts/bench.py --json results/bench.json --md results/BENCH.md
    python scripts/bench.py --quick            # smoke run: a few seconds
"""

import sys

from cj_envs.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
