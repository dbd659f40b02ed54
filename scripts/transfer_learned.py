"""Sim-to-sim transfer of ``backend="learned"`` (issue 12): PPO trained on each backend of an env,
each policy evaluated on both backends with the same episode seeds, and the training wall times
side by side. One process; torch on one thread (set ``OMP_NUM_THREADS=1`` too).

    OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 python scripts/transfer_learned.py \
        [--envs cj_envs/NotchedTubeReach-v0] [--algo ppo] [--timesteps 100000] [--episodes 20] [--out runs/transfer]

PPO runs on the native vector env (``n_envs`` 16, 128-step rollouts, 5 epochs of batches of 512,
learning rate 1e-3: the short-budget settings of ``cj-envs demo``) with the rest of the env's
``configs/ppo.yml`` entry; ``--algo sac`` takes the env's ``configs/sac.yml`` entry as it is (one
env; the arm has no PPO entry). The evaluation is the env's protocol (deterministic actions, seeds from
the protocol's seed) with ``n_episodes`` = ``--episodes``. Prints a table and writes
``<out>/transfer_<algo>.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

#: the short-budget PPO settings (the rest of the env's configs/ppo.yml entry is kept)
PPO_OVERRIDES = {"n_envs": 16, "n_steps": 128, "batch_size": 512, "n_epochs": 5, "learning_rate": 1e-3}
BACKENDS = ("learned", "analytic")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", nargs="+", default=["cj_envs/NotchedTubeReach-v0"])
    ap.add_argument("--algo", default="ppo", choices=["ppo", "sac"])
    ap.add_argument("--timesteps", type=int, default=100_000, help="PPO env steps per training run")
    ap.add_argument("--episodes", type=int, default=20, help="evaluation episodes per (policy, backend)")
    ap.add_argument("--seed", type=int, default=0, help="training seed")
    ap.add_argument("--out", default="runs/transfer")
    args = ap.parse_args(argv)
    if args.timesteps < 1 or args.episodes < 1:
        raise SystemExit("--timesteps and --episodes must be >= 1")

    import cj_envs  # noqa: F401  (registers the IDs)
    from cj_envs.evaluation import evaluate
    from cj_envs.training import load_agent, train

    out = Path(args.out)
    rows = []
    for env_id in args.envs:
        runs = {}
        for backend in BACKENDS:
            t0 = time.perf_counter()
            run = train(args.algo, env_id, seed=args.seed, n_timesteps=args.timesteps,
                        env_kwargs={"backend": backend}, log_dir=out,
                        run_name=f"{env_id.split('/')[-1]}-{args.algo}-{backend}",
                        hyperparams=PPO_OVERRIDES if args.algo == "ppo" else None, num_threads=1)
            runs[backend] = (run, time.perf_counter() - t0)
        for trained_on, (run, wall) in runs.items():
            agent = load_agent(run.run_dir)
            row = {"env_id": env_id, "algo": args.algo, "trained_on": trained_on, "timesteps": run.num_timesteps,
                   "train_wall_s": wall}
            for backend in BACKENDS:
                res = evaluate(env_id, agent, n_episodes=args.episodes, env_kwargs={"backend": backend})
                for key in ("success", "settled_error_mm"):
                    vals = [float(e[key]) for e in res.episodes if key in e]
                    row[f"{key}@{backend}"] = sum(vals) / len(vals) if vals else float("nan")
            s_own = row[f"success@{trained_on}"]
            other = "analytic" if trained_on == "learned" else "learned"
            row["transfer_ratio"] = row[f"success@{other}"] / s_own if s_own > 0 else float("nan")
            rows.append(row)

    out.mkdir(parents=True, exist_ok=True)
    (out / f"transfer_{args.algo}.json").write_text(json.dumps(rows, indent=2))
    print("| env | algo | trained on | steps | train wall (s) | success learned | success analytic | "
          "settled err learned (mm) | settled err analytic (mm) | other/own success |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['env_id'].split('/')[-1]} | {r['algo']} | {r['trained_on']} | {r['timesteps']} | "
              f"{r['train_wall_s']:.1f} | "
              f"{r['success@learned']:.3f} | {r['success@analytic']:.3f} | {r['settled_error_mm@learned']:.3f} | "
              f"{r['settled_error_mm@analytic']:.3f} | {r['transfer_ratio']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
