"""The ``cj-envs`` command line (also ``python -m cj_envs``).

Verbs::

    cj-envs list                                   # registered env IDs, agents, presets
    cj-envs train --algo sac --env cj_envs/WristSuture-v0 [--seed 0] [--n-timesteps N]
                  [--conf-file configs/sac.yml] [--env-kwargs '{"reference": "random"}']
                  [--randomization moderate] [--log-dir runs] [--save-freq N] [--evaluate] [--db PATH]
    cj-envs train --resume RUN                     # continue a killed run to its budget
    cj-envs evaluate --env ID --agent cascade|random|<run dir> [--episodes N] [--seed S]
                  [--env-kwargs JSON] [--record] [--db PATH] [--notes TEXT]
    cj-envs leaderboard [--env ID] [--db PATH] [--add-row KEPT.json]
    cj-envs demo  [--n-timesteps N] [--db PATH]    # short train + evaluate + leaderboard row
    cj-envs bench [--env ID ...] [--ns 1 64 1024 4096] [--seconds S] [--training] [--quick]
                  [--json PATH] [--md PATH]        # steps/s against Pendulum, Reacher, CartPole
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

DEFAULT_ENV = "cj_envs/WristSuture-v0"


def _json_arg(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON: {exc.msg} in {text!r}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def _randomization_kwargs(args: argparse.Namespace, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    if getattr(args, "randomization", None):
        if "randomization" in env_kwargs:
            raise SystemExit("give the randomization either with --randomization or in --env-kwargs, not both")
        env_kwargs = {**env_kwargs, "randomization": args.randomization}
    return env_kwargs


def _print_row(result: Any) -> None:
    summary = result.summary
    keys = [k for k in summary if not k.endswith(("_median", "_iqm"))]
    print(f"{result.agent} on {result.env_id} ({int(summary['n_episodes'])} episodes):")
    for k in keys:
        if k != "n_episodes":
            print(f"  {k:28s} {summary[k]:.4g}")


def cmd_list(args: argparse.Namespace) -> int:
    import cj_envs
    from cj_envs.agents import agents_for
    from cj_envs.randomization import preset_names

    for env_id in cj_envs.ENV_IDS:
        print(f"{env_id}\n  agents: {', '.join(agents_for(env_id))}\n  randomization presets: "
              f"{', '.join(preset_names(env_id))}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from cj_envs.training import train

    runtime = {"verbose": args.verbose, "progress_bar": args.progress, "tensorboard": args.tensorboard,
               "num_threads": args.num_threads, "save_freq": args.save_freq}
    if args.resume is not None:
        # the run's config.yml says what it trains; only options of this process may be given
        given = [flag for flag, value in (
            ("--env", args.env), ("--seed", args.seed), ("--n-timesteps", args.n_timesteps),
            ("--conf-file", args.conf_file), ("--env-kwargs", args.env_kwargs),
            ("--randomization", args.randomization), ("--vec-env", args.vec_env),
        ) if value is not None]
        if given:
            raise ValueError(f"--resume continues the run as its config.yml says; do not pass {', '.join(given)}")
        run = train(args.algo, resume=args.resume, **runtime)
    else:
        if args.algo is None:
            raise ValueError("--algo is required (or --resume RUN)")
        env_kwargs = _randomization_kwargs(args, args.env_kwargs or {})
        run = train(
            args.algo, args.env or DEFAULT_ENV, seed=args.seed or 0, n_timesteps=args.n_timesteps,
            conf_file=args.conf_file, env_kwargs=env_kwargs, log_dir=args.log_dir, vec_env=args.vec_env or "auto",
            **runtime,
        )
    print(f"trained {run.config['algo']} on {run.config['env_id']} ({run.config['n_timesteps']} steps): "
          f"{run.run_dir}")
    if args.evaluate:
        return _evaluate_run(run.run_dir, args)
    return 0


def _evaluate_run(run_dir: Path, args: argparse.Namespace) -> int:
    from cj_envs.evaluation import evaluate
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.training import load_agent, load_run_config

    cfg = load_run_config(run_dir)
    agent = load_agent(run_dir)
    env_kwargs = {k: v for k, v in cfg.get("env_kwargs", {}).items() if k != "randomization"}
    env_kwargs.update(getattr(args, "eval_env_kwargs", None) or {})
    result = evaluate(cfg["env_id"], agent, n_episodes=args.episodes, seed=args.eval_seed, env_kwargs=env_kwargs)
    _print_row(result)
    if getattr(args, "record", True):
        lb = Leaderboard(args.db)
        rand = cfg.get("env_kwargs", {}).get("randomization") or "nominal"
        lb.add_result(
            result, algo=cfg["algo"], train_seed=cfg["seed"], n_timesteps=cfg["n_timesteps"],
            train_randomization=rand if isinstance(rand, str) else "custom", eval_domain="nominal",
            config=cfg, model_path=str(Path(run_dir) / "model.zip"), notes=getattr(args, "notes", "") or "",
        )
        print(f"recorded in {lb.path}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from cj_envs.agents import make_agent
    from cj_envs.evaluation import evaluate
    from cj_envs.leaderboard import Leaderboard

    if Path(args.agent).is_dir():
        args.eval_env_kwargs = args.env_kwargs
        return _evaluate_run(Path(args.agent), args)
    agent, needed = make_agent(args.env, args.agent)
    env_kwargs = {**needed, **(args.env_kwargs or {})}
    result = evaluate(args.env, agent, n_episodes=args.episodes, seed=args.eval_seed, env_kwargs=env_kwargs)
    _print_row(result)
    if args.record:
        lb = Leaderboard(args.db)
        lb.add_result(result, algo=None, config={"env_kwargs": env_kwargs}, notes=args.notes or "")
        print(f"recorded in {lb.path}")
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from cj_envs.leaderboard import Leaderboard

    lb = Leaderboard(args.db)
    for path in args.add_row or ():
        row_id = lb.add_kept_row(path)
        print(f"stored {path} as row {row_id} of {lb.path}")
    print(lb.markdown(args.env))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The README's first command: train a short baseline on the default env and rank it."""
    from cj_envs.agents import make_agent
    from cj_envs.evaluation import evaluate
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.training import load_agent, train

    lb = Leaderboard(args.db)
    # both on the force-reference variant of the default env, so they share one leaderboard table
    env_id = "cj_envs/WristSutureForce-v0"
    print(f"[1/3] evaluating the paper's cascade controller on {env_id}")
    agent, needed = make_agent(env_id, "cascade")
    res = evaluate(env_id, agent, n_episodes=args.episodes, env_kwargs=needed)
    _print_row(res)
    lb.add_result(res, config={"env_kwargs": needed, **agent.gains}, notes="demo")
    print(f"[2/3] training SAC for {args.n_timesteps} steps on {env_id}")
    run = train("sac", env_id, seed=args.seed, n_timesteps=args.n_timesteps,
                log_dir=args.log_dir, hyperparams={"learning_starts": min(1000, args.n_timesteps // 2)},
                num_threads=args.num_threads)
    print("[3/3] evaluating it on the eq. (7) reference")
    res = evaluate(env_id, load_agent(run.run_dir), n_episodes=args.episodes)
    _print_row(res)
    lb.add_result(res, algo="sac", train_seed=args.seed, n_timesteps=args.n_timesteps, config=run.config,
                  model_path=str(run.model_path), notes="demo (short run)")
    print(f"\nleaderboard ({lb.path}):\n")
    print(lb.markdown(env_id))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cj-envs", description="cj_envs: continuum surgical manipulator envs")
    sub = p.add_subparsers(dest="verb", required=True)

    sub.add_parser("list", help="registered env IDs, their agents and randomization presets").set_defaults(
        func=cmd_list)

    def common_eval(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--episodes", type=int, default=None, help="episodes (default: the env's protocol)")
        sp.add_argument("--eval-seed", type=int, default=None, help="first evaluation seed (default: protocol)")
        sp.add_argument("--db", default=None, help="leaderboard SQLite file (default results/leaderboard.sqlite)")
        sp.add_argument("--notes", default="", help="free text stored with the row")

    t = sub.add_parser("train", help="train an SB3 agent from configs/<algo>.yml (or continue one: --resume)")
    t.add_argument("--algo", default=None, help="required unless --resume")
    t.add_argument("--env", default=None, help=f"env ID (default {DEFAULT_ENV})")
    t.add_argument("--seed", type=int, default=None, help="training seed (default 0)")
    t.add_argument("--n-timesteps", type=int, default=None)
    t.add_argument("--conf-file", default=None)
    t.add_argument("--env-kwargs", type=_json_arg, default=None, help="JSON object of env kwargs")
    t.add_argument("--randomization", default=None, help="randomization preset (nominal, moderate, wide)")
    t.add_argument("--log-dir", default="runs")
    t.add_argument("--vec-env", choices=["auto", "native", "dummy", "subproc"], default=None,
                   help="auto (default): the native batched vector env when the config has n_envs > 1 and no "
                   "env_wrapper, else SB3's DummyVecEnv")
    t.add_argument("--save-freq", type=int, default=None,
                   help="env steps between checkpoints (default: a tenth of the budget)")
    t.add_argument("--resume", default=None, metavar="RUN",
                   help="continue the run in directory RUN from its newest valid checkpoint (or interrupted "
                   "model) to its original budget; its config.yml gives algo, env, seed and kwargs")
    t.add_argument("--num-threads", type=int, default=None,
                   help="torch threads for training (default: torch's; 1 is fastest for these small MLPs)")
    t.add_argument("--verbose", type=int, default=0)
    t.add_argument("--progress", action="store_true", help="show a progress bar")
    t.add_argument("--tensorboard", action="store_true", help="log to <run>/tb")
    t.add_argument("--evaluate", action="store_true", help="evaluate the trained model and record it")
    common_eval(t)
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("evaluate", help="evaluate an agent on the env's protocol")
    e.add_argument("--env", default=DEFAULT_ENV)
    e.add_argument("--agent", required=True, help="a classical agent name (see `list`) or a training run dir")
    e.add_argument("--env-kwargs", type=_json_arg, default=None)
    e.add_argument("--record", action="store_true", help="store the result in the leaderboard")
    common_eval(e)
    e.set_defaults(func=cmd_evaluate)

    lb = sub.add_parser("leaderboard", help="print the leaderboard as Markdown")
    lb.add_argument("--env", default=None)
    lb.add_argument("--db", default=None)
    lb.add_argument("--add-row", action="append", default=None, metavar="FILE",
                    help="first store a row kept in FILE when its write failed (repeatable)")
    lb.set_defaults(func=cmd_leaderboard)

    d = sub.add_parser("demo", help="train a short baseline on the default env, evaluate, print the leaderboard")
    d.add_argument("--n-timesteps", type=int, default=20_000)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--episodes", type=int, default=5)
    d.add_argument("--log-dir", default="runs")
    d.add_argument("--db", default=None)
    d.add_argument("--num-threads", type=int, default=1, help="torch threads for the training (default 1)")
    d.set_defaults(func=cmd_demo)

    b = sub.add_parser("bench", help="steps/s of every env (single and native vector) against Gymnasium's envs")
    b.add_argument("--env", action="append", default=None, help="an env ID (repeatable; default: all)")
    b.add_argument("--backend", action="append", default=None, help="a backend (repeatable; default: all)")
    b.add_argument("--ns", type=int, nargs="+", default=None, help="vector sizes (default 1 64 1024 4096)")
    b.add_argument("--seconds", type=float, default=None, help="length of each timed window (default 1)")
    b.add_argument("--repeats", type=int, default=None, help="timed windows per rate; the median is kept (3)")
    b.add_argument("--training", action="store_true", help="also SB3 PPO/SAC training frames/s (1 thread)")
    b.add_argument("--training-steps", type=int, default=None, help="steps per training measure (2048)")
    b.add_argument("--quick", action="store_true", help="smoke mode: N = 1, 8; 0.05 s windows; one repeat")
    b.add_argument("--json", default=None, help="write the results as JSON here")
    b.add_argument("--md", default=None, help="write the Markdown tables here")
    b.add_argument("--silent", action="store_true", help="no progress lines on stderr")
    b.set_defaults(func=cmd_bench)
    return p


def cmd_bench(args: argparse.Namespace) -> int:
    from cj_envs import bench

    ns = args.ns or ([1, 8] if args.quick else list(bench.DEFAULT_NS))
    seconds = args.seconds if args.seconds is not None else (0.05 if args.quick else 1.0)
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 3)
    if seconds <= 0 or repeats < 1 or any(n < 1 for n in ns):
        raise ValueError("--seconds must be > 0, --repeats >= 1 and every --ns >= 1")
    steps = args.training_steps if args.training_steps is not None else (64 if args.quick else 2048)
    log = (lambda msg: print(f"  {msg}", file=sys.stderr, flush=True)) if not args.silent else None
    res = bench.run_bench(args.env or None, ns=ns, seconds=seconds, repeats=repeats, training=args.training,
                          training_steps=steps, backends=args.backend or None, log=log)
    bench.write(res, args.json, args.md)
    print(bench.to_markdown(res))
    for path in (args.json, args.md):
        if path:
            print(f"wrote {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from cj_envs.leaderboard import LeaderboardError
    from cj_envs.training import TrainingInterrupted

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except TrainingInterrupted as exc:  # SIGINT/SIGTERM: what was learnt is saved; say where, no traceback
        print(f"cj-envs {args.verb}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"cj-envs {args.verb}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, KeyError, FileNotFoundError, TypeError, LeaderboardError) as exc:
        if os.environ.get("CJ_ENVS_DEBUG"):
            raise
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc  # KeyError's str() adds quotes
        print(f"cj-envs {args.verb}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
