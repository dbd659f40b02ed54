"""Benchmark of domain randomization: does training under ``moderate`` randomization keep a
policy working on a shifted plant?

For each env: train one policy on the nominal model and one under its ``moderate`` preset
(same algorithm, budget and seed), evaluate both on the nominal model and on a *shifted*
domain — friction ×1.5, modulus ×0.8, λ ×1.08 (each where the model has that group) — and
report the drop of the env's primary metric from nominal to shifted. Aim (issue 6): the
randomized policy loses less than a third of what the nominal one loses. Every evaluation is
a leaderboard row (``eval_domain`` = ``nominal`` or the shift).

Usage::

    python scripts/bench_randomization.py --envs cj_envs/WristSutureForce-v0 --n-timesteps 100000
    python scripts/bench_randomization.py --runs-nominal runs/a --runs-randomized runs/b   # no training
    python scripts/bench_randomization.py --envs cj_envs/WristSutureForce-v0 --preset wide

``--preset`` picks the randomization of the second policy (default ``moderate``); the table's
columns name the preset each run was trained under (read from its ``config.yml``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import cj_envs  # noqa: F401
from cj_envs.evaluation import evaluate
from cj_envs.leaderboard import Leaderboard
from cj_envs.randomization import apply_shift
from cj_envs.registration import env_class
from cj_envs.training import load_agent, load_run_config, train

SHIFT = {"friction": 1.5, "modulus": 0.8, "lambda": 1.08}
DEFAULT_ALGO = {
    "cj_envs/WristSutureForce-v0": "sac",
    "cj_envs/HybridArmReach-v0": "sac",
    "cj_envs/LatticeShape-v0": "ppo",
    "cj_envs/HelicalReach-v0": "sac",
    "cj_envs/NotchedTubeReach-v0": "sac",
}


def shift_for(env_id: str) -> dict[str, float]:
    """The part of SHIFT that the env's model has (groups it declares)."""
    groups = getattr(env_class(env_id).params_class, "RANDOMIZATION_GROUPS", {})
    return {k: v for k, v in SHIFT.items() if k in groups}


def domain_name(shift: dict[str, float]) -> str:
    return "shift(" + ",".join(f"{k}x{v:g}" for k, v in shift.items()) + ")"


def evaluate_run(run_dir: Path, lb: Leaderboard, episodes: int | None) -> dict[str, float]:
    cfg = load_run_config(run_dir)
    env_id = cfg["env_id"]
    agent = load_agent(run_dir)
    kwargs = {k: v for k, v in cfg.get("env_kwargs", {}).items() if k != "randomization"}
    shift = shift_for(env_id)
    nominal_params = env_class(env_id).params_class()
    out = {}
    protocol = env_class(env_id).eval_protocol
    rand = _preset(cfg)
    for domain, params in (("nominal", None), (domain_name(shift), apply_shift(nominal_params, shift))):
        kw = dict(kwargs) if params is None else {**kwargs, "params": params}
        res = evaluate(env_id, agent, n_episodes=episodes, env_kwargs=kw)
        lb.add_result(res, algo=cfg["algo"], train_seed=cfg["seed"], n_timesteps=cfg["n_timesteps"],
                      train_randomization=rand, eval_domain=domain,
                      config={k: v for k, v in cfg.items() if k != "env_kwargs"} | {"env_kwargs": {
                          k: v for k, v in cfg.get("env_kwargs", {}).items() if k != "params"}},
                      model_path=str(run_dir / "model.zip"), notes="bench_randomization")
        out[domain] = res.summary[protocol.primary_metric]
    return out


def _preset(cfg: dict) -> str:
    rand = cfg.get("env_kwargs", {}).get("randomization")
    return rand if isinstance(rand, str) else ("nominal" if not rand else "custom spec")


def drop(values: dict[str, float], higher_is_better: bool) -> float:
    nominal, shifted = list(values.values())
    return (nominal - shifted) if higher_is_better else (shifted - nominal)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="*", default=list(DEFAULT_ALGO))
    ap.add_argument("--algo", default=None, help="algorithm for every env (default: per env)")
    ap.add_argument("--n-timesteps", type=int, default=None, help="training budget (default: the config's)")
    ap.add_argument("--conf-file", default=None, help="config file (default configs/<algo>.yml)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--num-threads", type=int, default=1, help="torch threads per training run (default 1)")
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--log-dir", default="runs")
    ap.add_argument("--db", default=None)
    ap.add_argument("--runs-nominal", nargs="*", type=Path, default=[])
    ap.add_argument("--runs-randomized", "--runs-moderate", nargs="*", type=Path, default=[],
                    help="runs trained under randomization, paired with --runs-nominal")
    ap.add_argument("--preset", default="moderate", help="randomization preset of the second policy")
    args = ap.parse_args()
    lb = Leaderboard(args.db)
    pairs: list[tuple[str, Path, Path]] = []
    if args.runs_nominal or args.runs_randomized:
        if len(args.runs_nominal) != len(args.runs_randomized):
            raise SystemExit("give as many --runs-randomized as --runs-nominal (pairs)")
        for a, b in zip(args.runs_nominal, args.runs_randomized, strict=True):
            ca, cb = load_run_config(a), load_run_config(b)
            if ca["env_id"] != cb["env_id"]:
                raise SystemExit(f"{a} and {b} were trained on different envs ({ca['env_id']}, {cb['env_id']})")
            if _preset(ca) != "nominal":
                raise SystemExit(f"{a} was trained under randomization {_preset(ca)!r}, not nominal")
            pairs.append((ca["env_id"], a, b))
    else:
        for env_id in args.envs:
            gym.spec(env_id)
            algo = args.algo or DEFAULT_ALGO.get(env_id, "sac")
            runs = []
            for rand in ("nominal", args.preset):
                run = train(algo, env_id, seed=args.seed, n_timesteps=args.n_timesteps, log_dir=args.log_dir,
                            conf_file=args.conf_file, env_kwargs={"randomization": rand},
                            num_threads=args.num_threads)
                print(f"trained {algo} on {env_id} ({rand}): {run.run_dir}", flush=True)
                runs.append(run.run_dir)
            pairs.append((env_id, *runs))
    rows = []
    for env_id, nom_run, mod_run in pairs:
        proto = env_class(env_id).eval_protocol
        a = evaluate_run(nom_run, lb, args.episodes)
        b = evaluate_run(mod_run, lb, args.episodes)
        d_nom, d_mod = drop(a, proto.higher_is_better), drop(b, proto.higher_is_better)
        ratio = d_mod / d_nom if d_nom > 0 else float("nan")
        domains = list(a)
        rows.append([env_id, proto.primary_metric, _preset(load_run_config(mod_run)), f"{a[domains[0]]:.4g}",
                     f"{a[domains[1]]:.4g}", f"{b[domains[0]]:.4g}", f"{b[domains[1]]:.4g}",
                     f"{d_nom:.4g}", f"{d_mod:.4g}",
                     f"{ratio:.2f}" if d_nom > 0 else "n/a (no nominal drop)", domains[1]])
    head = ["env", "metric", "randomized preset", "nominal-trained @nominal", "@shifted",
            "randomized-trained @nominal", "@shifted", "drop nominal-trained", "drop randomized-trained",
            "ratio (aim < 0.33)", "shift"]
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print(f"\nrows written to {lb.path}")


if __name__ == "__main__":
    main()
