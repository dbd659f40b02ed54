"""Benchmarks of the hybrid arm: the statics solver, and agents on the reach envs.

``solver`` (default) prints two tables, measured side by side in one run on the same tension
sequence:

1. speed: median time per solve and solves per second, cold (from straight) and warm-started
   from the previous step's state, at the default and a fine tolerance;
2. accuracy: how far the default-tolerance disk positions and tip lie from the fine-tolerance
   (1e-10 N·mm) ones, and the residuals reached.

The sequence is an env-like random walk of the six base tensions (steps of up to ±1 N within
[2, 20] N), wrist pitch/roll and insertion, with gravity; the walk's RNG is seeded here, the
model itself has none.

The speed table has a row per engine (``--engines``, default numpy and numba when installed),
measured alternately on the same sequence.

``scaling`` prints the statics solve time against the number of disks (``--disks``, default
5 10 20 30 40, two equal segments) on each engine: one problem, and a batch of ``--batch``
(1024) problems, each a warm-started step of an env-like walk (:func:`time_walk`); medians of
``--repeats`` windows. ``--threads k`` splits numba's batch over k threads (default 1; the
bits are the same, the time pays only on idle cores).

``env`` evaluates agents on the reach envs' fixed evaluation seeds (the protocol's 100
episodes unless ``--episodes``): the DLS inverse kinematics baseline (nominal plant, the
``moderate`` randomization, and the goal variant), a random agent, and SB3 policies trained
here (``--train sac``, ``--train td3``, ``--train her``, budget ``--n-timesteps`` or the
config's) or given as run directories (``--runs``). Every evaluation is stored in the
leaderboard (``--db``) and the table prints success rate, median and mean final tip error.

    python scripts/bench_hybrid_arm.py solver [--steps 400] [--seed 0] [--engines numpy numba]
    python scripts/bench_hybrid_arm.py scaling [--disks 5 10 20 30 40] [--batch 1024] [--seconds 1] [--repeats 3]
                                               [--threads 1]
    python scripts/bench_hybrid_arm.py env [--train sac --train td3 --train her] [--n-timesteps N]
                                           [--runs runs/<dir> ...] [--db results/leaderboard.sqlite]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import statistics
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cj_envs.models.hybrid_arm import DEFAULT_TOL, HybridArmParams, solve_statics, solve_statics_batch

#: the engines measured by default: numpy, and numba when it is installed
ENGINES = ("numpy", "numba") if importlib.util.find_spec("numba") is not None else ("numpy",)

FINE_TOL = 1e-10


def tension_walk(params: HybridArmParams, steps: int, seed: int) -> list[tuple[np.ndarray, tuple, float]]:
    rng = np.random.default_rng(seed)
    t = np.full(params.n_shafts, params.pretension)
    wrist = np.zeros(2)
    insertion = 0.0
    out = []
    for _ in range(steps):
        t = np.clip(t + rng.uniform(-1.0, 1.0, t.shape), params.pretension, 20.0)
        wrist = np.clip(
            wrist + rng.uniform(-0.1, 0.1, 2),
            [-params.pitch_limit, -params.roll_limit],
            [params.pitch_limit, params.roll_limit],
        )
        insertion = float(np.clip(insertion + rng.uniform(-2.0, 2.0), 0.0, params.insertion_max))
        out.append((t.copy(), (float(wrist[0]), float(wrist[1]), 0.0), insertion))
    return out


def run(params: HybridArmParams, walk, *, warm: bool, tol: float, engine: str = "numpy"):
    times, states, prev = [], [], None
    for t, wrist, insertion in walk:
        start = time.perf_counter()
        state = solve_statics(t, params, wrist=wrist, insertion=insertion, guess=prev if warm else None, tol=tol,
                              engine=engine)
        times.append(time.perf_counter() - start)
        states.append(state)
        prev = state
    return np.array(times), states


def solver_tables(steps: int, seed: int, engines: Sequence[str] = ENGINES) -> None:
    params = HybridArmParams()
    walk = tension_walk(params, steps, seed)
    for engine in engines:
        solve_statics(walk[0][0], params, engine=engine)  # imports, compiles, first-call costs out of the timings

    runs = {}
    for name, warm, tol in [
        ("cold, default tol", False, DEFAULT_TOL),
        ("warm, default tol", True, DEFAULT_TOL),
        ("cold, fine tol", False, FINE_TOL),
        ("warm, fine tol", True, FINE_TOL),
    ]:
        for engine in engines:  # alternately, so that a change of load hits both alike
            label = name if engine == "numpy" else f"{name}, numba"
            runs[label] = run(params, walk, warm=warm, tol=tol, engine=engine)

    base = np.median(runs["cold, default tol"][0])
    print(
        f"hybrid arm statics, dual segment (n = {params.n_units} units, 2n = {2 * params.n_units} unknowns), "
        f"{steps} steps of a tension random walk, gravity on"
    )
    print()
    print("| solver | tol (N·mm) | median ms/solve | solves/s | median iters | converged | speed-up vs cold |")
    print("|---|---|---|---|---|---|---|")
    for name, (times, states) in sorted(runs.items(), key=lambda kv: "numba" in kv[0]):
        tol = FINE_TOL if "fine" in name else DEFAULT_TOL
        med = np.median(times)
        iters = np.median([s.iterations for s in states])
        conv = sum(s.converged for s in states)
        print(
            f"| {name} | {tol:.0e} | {1e3 * med:.3f} | {1 / med:.0f} | {iters:.0f} | {conv}/{len(states)} | "
            f"{base / med:.2f} |"
        )

    print()
    fine = runs["warm, fine tol"][1]
    print(
        "| default-tol run | median disk err (mm) | max disk err (mm) | max tip err (mm) | "
        "max residual (N·mm) | max residual fine (N·mm) |"
    )
    print("|---|---|---|---|---|---|")
    for name in ("cold, default tol", "warm, default tol"):
        states = runs[name][1]
        disk = np.array(
            [
                np.linalg.norm(a.disk_positions - b.disk_positions, axis=1).max()
                for a, b in zip(states, fine, strict=True)
            ]
        )
        tip = np.array([np.linalg.norm(a.tip_position - b.tip_position) for a, b in zip(states, fine, strict=True)])
        res = max(s.residual for s in states)
        res_fine = max(s.residual for s in fine)
        print(f"| {name} | {np.median(disk):.2e} | {disk.max():.2e} | {tip.max():.2e} | {res:.1e} | {res_fine:.1e} |")


# --- solve time against the number of disks ----------------------------------------------------


def time_walk(params: HybridArmParams, size: int, seconds: float, seed: int, gravity: bool = False,
              engine: str = "numpy", threads: int = 1) -> float:
    """Median seconds per warm-started solve of ``size`` problems along a random walk of the
    tensions and the pitch (±0.05 rad), like an env's delta actions. The tensions (6 N start,
    ±0.5 N steps, within [2, 20] N) are scaled by 10 / disks, so that every arm bends about as
    far as the 10-disk one (at full tension a 40-disk arm coils past 2π and finds no nearby
    equilibrium: that would time the fallback, not the solver). Without ``gravity`` by default:
    a 40-disk arm sags under its own weight (~1 N of disks on a 500 mm cantilever) into the same
    coiled regime, whatever the tensions."""
    rng = np.random.default_rng(seed)
    m = params.n_shafts
    scale = 10.0 / params.n_units
    t = np.full((size, m), 6.0 * scale)
    wrist = np.zeros((size, 3))
    one = solve_statics_batch(t[:1], params, wrist=wrist[:1], gravity=gravity, engine=engine)  # one cold solve
    state = dataclasses.replace(one, curvatures=np.repeat(one.curvatures, size, axis=0),
                                inverse_jacobian=np.repeat(one.inverse_jacobian, size, axis=0))
    times: list[float] = []
    start = time.perf_counter()
    while time.perf_counter() - start < seconds or len(times) < 3:
        t = np.clip(t + rng.uniform(-0.5, 0.5, (size, m)) * scale, 2.0 * scale, 20.0 * scale)
        wrist[:, 0] = np.clip(wrist[:, 0] + rng.uniform(-0.05, 0.05, size), -1.5, 1.5)
        t0 = time.perf_counter()
        state = solve_statics_batch(t, params, wrist=wrist, guess=state, gravity=gravity, engine=engine,
                                    threads=threads if engine == "numba" else 1)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def solve_scaling(disks: Sequence[int], batch: int, seconds: float, repeats: int, seed: int = 0,
                  engines: Sequence[str] = ("numpy",), threads: int = 1) -> dict[int, dict[str, float]]:
    """Median time of one warm-started statics solve for ``k`` disks in two segments (k // 2
    proximal), k in ``disks``: one problem (``"<engine> N=1"``) and a batch
    (``"<engine> N=<batch>"``), seconds; the engines measured alternately."""
    out: dict[int, dict[str, float]] = {}
    for total in disks:
        per = total // 2
        params = dataclasses.replace(HybridArmParams(), disks_per_segment=(per, total - per))
        row: dict[str, list[float]] = {}
        for _ in range(repeats):
            for engine in engines:
                for size in (1, batch):
                    row.setdefault(f"{engine} N={size}", []).append(
                        time_walk(params, size, seconds, seed, engine=engine, threads=threads))
        out[total] = {key: statistics.median(v) for key, v in row.items()}
    return out


def scaling_table(disks: Sequence[int], batch: int, seconds: float, repeats: int,
                  engines: Sequence[str] = ENGINES, threads: int = 1) -> None:
    """Print :func:`solve_scaling` as a Markdown table (ms per call, µs per problem in the batch)."""
    note = f"; numba's batch on {threads} thread(s)" if "numba" in engines else ""
    res = solve_scaling(disks, batch, seconds, repeats, engines=engines, threads=threads)
    print(f"warm-started statics solve vs disks (two equal segments, no gravity), medians of {repeats} x "
          f"{seconds:g} s{note}\n")
    head = ["disks"]
    for e in engines:
        head += [f"{e}: 1 problem (ms)", f"{e}: batch of {batch} (ms)", f"{e}: per problem in the batch (us)"]
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---:" for _ in head) + "|")
    for total, row in res.items():
        cells = [str(total)]
        for e in engines:
            one, many = row[f"{e} N=1"], row[f"{e} N={batch}"]
            cells += [f"{one * 1e3:.3f}", f"{many * 1e3:.2f}", f"{many / batch * 1e6:.2f}"]
        print("| " + " | ".join(cells) + " |")


# --- agents on the reach envs ----------------------------------------------------------------

REACH = "cj_envs/HybridArmReach-v0"
GOAL = "cj_envs/HybridArmReachGoal-v0"
GOAL_DENSE = "cj_envs/HybridArmReachGoalDense-v0"
TRAIN_SPECS = {"sac": ("sac", REACH), "td3": ("td3", REACH), "her": ("sac", GOAL), "her-dense": ("sac", GOAL_DENSE)}


def _load(run_dir: Path):
    """An SB3 agent from a run directory. HER models need their env to load, which
    cj_envs.training.load_agent does not pass (yet): those are loaded here with it."""
    from cj_envs.training import load_agent, load_run_config

    cfg = load_run_config(run_dir)
    if "replay_buffer_class" not in cfg.get("hyperparams", {}):
        return load_agent(run_dir), cfg
    import gymnasium as gym
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from cj_envs.evaluation import SB3Agent

    venv = DummyVecEnv([lambda: gym.make(cfg["env_id"], **cfg.get("env_kwargs", {}))])
    model = {"sac": SAC, "td3": TD3}[cfg["algo"]].load(Path(run_dir) / "model.zip", env=venv, device="cpu")
    normalizer = None
    if (Path(run_dir) / "vecnormalize.pkl").is_file():
        normalizer = VecNormalize.load(str(Path(run_dir) / "vecnormalize.pkl"), venv)
        normalizer.training, normalizer.norm_reward = False, False
    return SB3Agent(model, obs_normalizer=normalizer, name=f"{cfg['algo']}-her"), cfg


def env_table(args: argparse.Namespace) -> None:
    from cj_envs.agents import make_agent
    from cj_envs.evaluation import RandomAgent, evaluate
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.training import train

    lb = Leaderboard(args.db)
    rows = []

    def record(label, env_id, agent, *, domain="nominal", env_kwargs=None, train_s=None, **meta):
        start = time.perf_counter()
        res = evaluate(env_id, agent, n_episodes=args.episodes, env_kwargs=env_kwargs)
        eval_s = time.perf_counter() - start
        lb.add_result(res, eval_domain=domain, notes="bench_hybrid_arm", **meta)
        s = res.summary
        rows.append([label, env_id.split("/")[1], domain, str(int(s["n_episodes"])), f"{s['success']:.3f}",
                     f"{s['final_error_mm_median']:.3f}", f"{s['final_error_mm']:.3f}",
                     f"{s.get('steps_to_success_median', float('nan')):.0f}", f"{s['solver_failures']:.2f}",
                     f"{eval_s:.0f}", "–" if train_s is None else f"{train_s:.0f}"])
        print(" | ".join(rows[-1]), flush=True)

    if not args.no_baselines:
        dls, needed = make_agent(REACH, "dls_ik")
        record("dls_ik", REACH, dls, env_kwargs=needed, config={"env_kwargs": needed, "damping_mm": dls.damping_mm})
        record("dls_ik", REACH, dls, domain="moderate", env_kwargs={**needed, "randomization": "moderate"},
               config={"env_kwargs": needed, "damping_mm": dls.damping_mm})
        record("dls_ik", GOAL, dls, env_kwargs=needed, config={"env_kwargs": needed, "damping_mm": dls.damping_mm})
        record("random", REACH, RandomAgent(seed=0))
    run_dirs = [(Path(r), None) for r in args.runs]
    for spec in args.train:
        algo, env_id = TRAIN_SPECS[spec]
        start = time.perf_counter()
        run = train(algo, env_id, seed=args.seed, n_timesteps=args.n_timesteps, log_dir=args.log_dir)
        run_dirs.append((run.run_dir, time.perf_counter() - start))
        print(f"trained {spec}: {run.run_dir}", flush=True)
    for run_dir, train_s in run_dirs:
        agent, cfg = _load(run_dir)
        label = f"{agent.name} ({cfg['n_timesteps']} steps, seed {cfg['seed']})"
        record(label, cfg["env_id"], agent, train_s=train_s, env_kwargs=cfg.get("env_kwargs") or None,
               algo=cfg["algo"], train_seed=cfg["seed"], n_timesteps=cfg["n_timesteps"], config=cfg,
               model_path=str(Path(run_dir) / "model.zip"))

    head = ["agent", "env", "eval domain", "episodes", "success (< 2 mm)", "median final err (mm)",
            "mean final err (mm)", "median steps to success", "solver failures / episode", "eval s", "train s"]
    print()
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print(f"\nleaderboard rows written to {lb.path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what")
    sp = sub.add_parser("solver", help="statics solver speed and accuracy (default)")
    sp.add_argument("--steps", type=int, default=400)
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--engines", nargs="+", default=list(ENGINES), choices=["numpy", "numba"])
    sc = sub.add_parser("scaling", help="statics solve time against the number of disks")
    sc.add_argument("--disks", type=int, nargs="+", default=[5, 10, 20, 30, 40])
    sc.add_argument("--batch", type=int, default=1024)
    sc.add_argument("--seconds", type=float, default=1.0)
    sc.add_argument("--repeats", type=int, default=3)
    sc.add_argument("--engines", nargs="+", default=list(ENGINES), choices=["numpy", "numba"])
    sc.add_argument("--threads", type=int, default=1, help="threads of numba's batch (backend_kwargs threads)")
    ep = sub.add_parser("env", help="agents on the reach envs, into the leaderboard")
    ep.add_argument("--train", action="append", default=[], choices=sorted(TRAIN_SPECS))
    ep.add_argument("--n-timesteps", type=int, default=None, help="training budget (default: the config's)")
    ep.add_argument("--seed", type=int, default=0)
    ep.add_argument("--runs", nargs="*", default=[], help="training run directories to evaluate")
    ep.add_argument("--episodes", type=int, default=None, help="evaluation episodes (default: the protocol's 100)")
    ep.add_argument("--db", default="results/leaderboard.sqlite")
    ep.add_argument("--log-dir", default="runs")
    ep.add_argument("--no-baselines", action="store_true", help="skip the DLS and random rows")
    args = parser.parse_args()
    if args.what == "env":
        env_table(args)
    elif args.what == "scaling":
        scaling_table(args.disks, args.batch, args.seconds, args.repeats, args.engines, args.threads)
    else:
        solver_tables(getattr(args, "steps", 400), getattr(args, "seed", 0), getattr(args, "engines", ENGINES))


if __name__ == "__main__":
    main()
