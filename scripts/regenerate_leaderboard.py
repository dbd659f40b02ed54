"""Regenerate the whole leaderboard, resumably, in chunks: every registered ID's classical agents
and random, and every SB3 algorithm that has a config entry for it (configs/<algo>.yml), per seed.

    python scripts/regenerate_leaderboard.py --plan                 # the jobs left, with time estimates
    python scripts/regenerate_leaderboard.py --max-hours 1.9        # one chunk (< 2 h on 2 cores)
    python scripts/regenerate_leaderboard.py --seeds 0 1 2 --envs cj_envs/HelicalReach2-v0 --algos sac ppo

Rows already in the store (``--db``, default results/leaderboard.sqlite) are skipped: a classical
or random agent's by its (env, agent) key, an RL job's by its sweep job key
(:mod:`cj_envs.sweep`); run the command again for the next chunk. A chunk starts a job only when
its estimate fits the time left (``--max-hours``), so a chunk ends within its limit unless an
estimate is badly off; a job cut short (killed) continues from its newest checkpoint in the next
chunk. Estimates: the config's budget over a training rate per algorithm measured with
``cj-envs bench --training`` on these cores (results/BENCH.md, 1 torch thread: SAC 58-91, PPO with
8 native envs 1.8-8.4 k frames/s), halved for the machine being shared, plus the evaluation.
``--budget-scale`` multiplies every config budget (e.g. 0.2 for a quick table; the rows record
the steps they trained). ``--ray`` runs the RL jobs as Ray tasks (local, ``--num-cpus``) instead
of one after the other.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

#: training env-steps/s assumed per algorithm on a shared 2-core machine (about half of BENCH.md's)
RATES = {"sac": 30.0, "tqc": 25.0, "td3": 35.0, "ddpg": 35.0, "ppo": 1500.0, "a2c": 1500.0, "dqn": 60.0}


def classical_key(env_id: str, agent: str) -> str:
    return hashlib.sha1(json.dumps(["classical", env_id, agent]).encode()).hexdigest()[:10]


def algos_with_entries(env_id: str) -> list[str]:
    """The algorithms whose shipped configs/<algo>.yml has an entry for ``env_id``."""
    from cj_envs.config_files import configs_dir, load_yaml
    from cj_envs.training import ALGOS

    return sorted(p.stem for p in configs_dir().glob("*.yml") if p.stem in ALGOS and env_id in load_yaml(p))


def plan(envs, algos, seeds, budget_scale, done):
    """[(kind, env_id, agent_or_job, estimate_s)] of every job not done yet."""
    from cj_envs.agents import agents_for
    from cj_envs.sweep import Job
    from cj_envs.training import load_hyperparams

    out = []
    for env_id in envs:
        for agent in agents_for(env_id):
            if classical_key(env_id, agent) not in done:
                out.append(("classical", env_id, agent, 60.0))
        for algo in algos_with_entries(env_id):
            if algos and algo not in algos:
                continue
            budget = load_hyperparams(algo, env_id).n_timesteps
            steps = max(int(budget * budget_scale), 1000)
            for seed in seeds:
                job = Job(env_id, algo, int(seed), n_timesteps=steps if budget_scale != 1.0 else None,
                          eval_freq=max(steps // 10, 500), notes="scripts/regenerate_leaderboard.py")
                if job.key() not in done:
                    out.append(("rl", env_id, job, steps / RATES.get(algo, 30.0) + 120.0))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--db", default="results/leaderboard.sqlite")
    p.add_argument("--envs", nargs="+", default=None, help="default: every registered ID")
    p.add_argument("--algos", nargs="+", default=None, help="default: every algorithm with a config entry")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--budget-scale", type=float, default=1.0)
    p.add_argument("--max-hours", type=float, default=1.9, help="the chunk's time limit (default 1.9 h)")
    p.add_argument("--plan", action="store_true", help="print the jobs left and their estimates; run nothing")
    p.add_argument("--log-dir", default="runs/regenerate")
    p.add_argument("--ray", action="store_true", help="RL jobs as Ray tasks on a local Ray (--num-cpus)")
    p.add_argument("--num-cpus", type=int, default=2)
    args = p.parse_args(argv)
    if not args.budget_scale > 0:
        p.error(f"--budget-scale must be > 0, got {args.budget_scale}")

    import cj_envs
    from cj_envs.agents import make_agent
    from cj_envs.evaluation import evaluate
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.sweep import done_keys, run_sweep

    envs = args.envs or list(cj_envs.ENV_IDS)
    unknown = [e for e in envs if e not in cj_envs.ENV_IDS]
    if unknown:
        p.error(f"unknown env IDs {unknown}; see `cj-envs list`")
    lb = Leaderboard(args.db)
    done = done_keys(lb)
    todo = plan(envs, args.algos, args.seeds, args.budget_scale, done)
    total = sum(t[3] for t in todo)
    print(f"{len(todo)} jobs left, about {total / 3600:.1f} h on this machine (chunks of {args.max_hours} h)")
    if args.plan:
        for kind, env_id, what, est in todo:
            label = what if kind == "classical" else (
                f"{what.algo} seed {what.seed} ({what.n_timesteps or 'config'} steps)")
            print(f"  {est / 60:7.1f} min  {env_id}  {label}")
        return 0
    t0 = time.monotonic()
    limit = args.max_hours * 3600

    def fits(est: float) -> bool:
        return time.monotonic() - t0 + est <= limit

    for _, env_id, agent, est in [t for t in todo if t[0] == "classical"]:
        if not fits(est):
            break
        a, env_kwargs = make_agent(env_id, agent)
        result = evaluate(env_id, a, env_kwargs=env_kwargs)
        config = {"env_kwargs": env_kwargs, "sweep_job": classical_key(env_id, agent)}
        row = lb.add_result(result, algo=None, config=config, notes="scripts/regenerate_leaderboard.py")
        print(f"{env_id} {agent}: row {row}", flush=True)
    jobs = []
    for _, _, job, est in [t for t in todo if t[0] == "rl"]:
        if fits(est + sum(e for _, e in jobs) / (args.num_cpus if args.ray else 1)):
            jobs.append((job, est))
    if jobs:
        report = run_sweep([j for j, _ in jobs], lb, log_dir=args.log_dir, backend="ray" if args.ray else "serial",
                           num_cpus=args.num_cpus,
                           on_row=lambda job, row: print(f"{job.env_id} {job.algo} seed {job.seed}: row {row}",
                                                         flush=True))
        for job, err in report.failed:
            print(f"failed: {job.env_id} {job.algo} seed {job.seed}: {err}", file=sys.stderr)
    left = plan(envs, args.algos, args.seeds, args.budget_scale, done_keys(lb))
    print(f"chunk done in {(time.monotonic() - t0) / 3600:.2f} h; {len(left)} jobs left"
          + (" (run again for the next chunk)" if left else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
