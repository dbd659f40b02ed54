"""Benchmark of the pneumatic wrist: tracking on eq. (7) and the simulator's speed.

Prints three tables:

1. tracking RMSE (deg) of δ and θ on the suturing reference of eq. (7) (and on the 1-DOF test
   of eq. 6) for the cascade controller and every SB3 policy given or trained here, side by
   side, each evaluated on the env's fixed evaluation seeds and stored in the leaderboard;
2. env steps per second (valve and force mode, one env, median of repeats);
3. simulator throughput of the batched model (env-steps/s per batch size).

Usage::

    python scripts/bench_wrist.py                          # cascade + speed
    python scripts/bench_wrist.py --runs runs/<dir> ...    # + trained policies
    python scripts/bench_wrist.py --train ppo:300000 --train residual-sac:30000 --seed 0
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from cj_envs.agents import make_agent
from cj_envs.config_files import configs_dir
from cj_envs.evaluation import evaluate
from cj_envs.leaderboard import Leaderboard
from cj_envs.models.pneumatic_wrist import WristParams, WristSimulator
from cj_envs.training import load_agent, load_run_config, train

ID = "cj_envs/WristSuture-v0"
FORCE_ID = "cj_envs/WristSutureForce-v0"


def _row(name: str, res7, res6) -> list[str]:
    s7, s6 = res7.summary, res6.summary
    return [name, f"{s7['rmse_delta_deg']:.3f}", f"{s7['rmse_theta_deg']:.3f}", f"{s7['max_tracking_error_deg']:.2f}",
            f"{s6['rmse_theta_deg']:.3f}", f"{s7['return']:.1f}"]


def tracking_table(runs: list[Path], db: str | None, episodes: int | None) -> None:
    lb = Leaderboard(db)
    rows = []
    agent, needed = make_agent(FORCE_ID, "cascade")
    res7 = evaluate(FORCE_ID, agent, n_episodes=episodes, env_kwargs=needed)
    res6 = evaluate(FORCE_ID, agent, n_episodes=episodes, env_kwargs={"reference": "bend"},
                    protocol=_protocol_with_reference("bend"))
    lb.add_result(res7, config={"env_kwargs": needed, **agent.gains}, notes="bench_wrist")
    rows.append(_row("cascade (force mode)", res7, res6))
    for run_dir in runs:
        cfg = load_run_config(run_dir)
        agent = load_agent(run_dir)
        kw = {k: v for k, v in cfg.get("env_kwargs", {}).items() if k not in ("randomization", "reference")}
        res7 = evaluate(cfg["env_id"], agent, n_episodes=episodes, env_kwargs=kw)
        res6 = evaluate(cfg["env_id"], agent, n_episodes=episodes, env_kwargs={**kw, "reference": "bend"},
                        protocol=_protocol_with_reference("bend"))
        wrapped = bool(cfg.get("hyperparams", {}).get("env_wrapper"))
        name = f"{cfg['algo']}{' residual' if wrapped else ''} ({cfg['env_id'].split('/')[1]}, {cfg['n_timesteps']})"
        lb.add_result(res7, agent=f"{cfg['algo']}-residual" if wrapped else cfg["algo"], algo=cfg["algo"],
                      train_seed=cfg["seed"], n_timesteps=cfg["n_timesteps"], config=cfg,
                      model_path=str(Path(run_dir) / "model.zip"), notes="bench_wrist")
        rows.append(_row(name, res7, res6))
    head = ["agent", "δ RMSE eq.7 (deg)", "θ RMSE eq.7 (deg)", "max err eq.7 (deg)", "θ RMSE eq.6 (deg)",
            "return eq.7"]
    print("\n## Tracking (fixed evaluation seeds; lower is better)\n")
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print(f"\nleaderboard rows written to {lb.path}")


def _protocol_with_reference(ref: str):
    import dataclasses

    from cj_envs.envs.wrist_suture import WristSutureEnv

    return dataclasses.replace(WristSutureEnv.eval_protocol, env_kwargs={"reference": ref})


def speed_table(repeats: int = 5, steps: int = 500) -> None:
    import gymnasium as gym

    print("\n## Env step rate (one env, median of repeats)\n")
    print("| env | steps/s |")
    print("|---|---|")
    for env_id in (ID, FORCE_ID):
        env = gym.make(env_id)
        env.reset(seed=0)
        a = np.zeros(4, np.float32)
        rates = []
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(steps):
                env.step(a)
            rates.append(steps / (time.perf_counter() - t))
            env.reset()
        print(f"| {env_id} | {statistics.median(rates):,.0f} |")

    print("\n## Batched simulator (valve mode, 20 internal steps per control step)\n")
    print("| batch | env-steps/s | per env relative to batch 1 |")
    print("|---|---|---|")
    sim = WristSimulator(WristParams())
    base = None
    for batch in (1, 16, 256, 4096):
        state = sim.rest_state(np.array([0.0, 1.0]), batch_shape=(batch,))
        cmd = np.random.default_rng(0).uniform(-1, 1, (batch, 4))
        n = max(2, 2000 // batch)
        rates = []
        for _ in range(3):
            t = time.perf_counter()
            s = state
            for _ in range(n):
                s = sim.advance(s, cmd, 20)
            rates.append(n * batch / (time.perf_counter() - t))
        rate = statistics.median(rates)
        base = base or rate
        print(f"| {batch} | {rate:,.0f} | ×{rate / base:.0f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", nargs="*", default=[], type=Path, help="training run directories to evaluate")
    ap.add_argument("--train", action="append", default=[],
                    help="ALGO:STEPS to train first (ppo, sac, residual-sac), e.g. ppo:300000")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--log-dir", default="runs")
    ap.add_argument("--episodes", type=int, default=None, help="evaluation episodes (default: the protocol's)")
    ap.add_argument("--db", default=None)
    ap.add_argument("--no-speed", action="store_true")
    args = ap.parse_args()
    runs = list(args.runs)
    for spec in args.train:
        algo, _, steps = spec.partition(":")
        conf = None
        if algo == "residual-sac":
            algo, conf = "sac", configs_dir() / "residual" / "sac.yml"
        run = train(algo, FORCE_ID, seed=args.seed, n_timesteps=int(float(steps)) if steps else None,
                    conf_file=conf, log_dir=args.log_dir)
        print(f"trained {spec}: {run.run_dir}")
        runs.append(run.run_dir)
    tracking_table(runs, args.db, args.episodes)
    if not args.no_speed:
        speed_table()


if __name__ == "__main__":
    main()
