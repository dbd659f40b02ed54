"""The ``cj-envs`` command line (also ``python -m cj_envs``).

Verbs::

    cj-envs list                                   # registered env IDs, agents, presets
    cj-envs train --algo sac --env cj_envs/WristSuture-v0 [--seed 0] [--n-timesteps N]
                  [--conf-file configs/sac.yml] [--env-kwargs '{"reference": "random"}']
                  [--randomization moderate] [--log-dir runs] [--save-freq N] [--evaluate] [--db PATH]
                  [--no-progress]
    cj-envs train --resume RUN                     # continue a killed run to its budget
    cj-envs evaluate --env ID --agent cascade|random [--episodes N] [--eval-seed S]
                  [--env-kwargs JSON] [--record] [--db PATH] [--notes TEXT]
    cj-envs evaluate --agent RUN [--record]        # a run folder: cj_envs' or rl_zoo3's (logs/<algo>/<env>_<n>)
    cj-envs leaderboard [--env ID] [--db PATH] [--add-row KEPT.json] [--format md|csv|html] [--out PATH]
    cj-envs demo  [--n-timesteps N] [--db PATH]    # the paper's controller vs a fresh PPO, ranked, and a picture
    cj-envs enjoy RUN [--video out.gif|out.mp4] [--episodes 1] [--seed S] [--max-steps N]
    cj-envs enjoy --agent NAME --env ID [...]      # episodes rendered, with the target and the error
    cj-envs sweep --envs ID ... --algos sac tqc --seeds 0 1 2 [--n-timesteps N] [--address ray://HOST:10001]
                  [--serial] [--num-cpus 2] [--eval-freq N] [--db PATH]   # Ray tasks, rows into the store
    cj-envs tune --algo sac --env ID [--n-trials 20] [--n-timesteps 20000] [--storage sqlite:///…]
                  [--study-name S] [--out best.yml]   # Optuna search; best config in zoo format
    cj-envs bench [--env ID ...] [--ns 1 64 1024 4096] [--seconds S] [--training] [--quick]
                  [--json PATH] [--md PATH]        # steps/s against Pendulum, Reacher, CartPole
    cj-envs dataset --system SYSTEM --out DIR [--train N --val N --test N] [--workers 2]  # SYSTEM: hybrid_arm, ...
    cj-envs fit --system SYSTEM --data DIR --out PATH.pt [--log-dir TB] [--max-minutes M]

Config paths (``--conf-file configs/ppo.yml``) are found relative to the working directory, else
among the configs the package ships, so the commands work from any directory. Training draws a
progress bar on stderr when it is a terminal (``--no-progress`` hides it, ``--progress`` forces it).

Every error ends the command with one line on stderr and a non-zero exit status (2; 128 + the
signal for an interrupted training); ``CJ_ENVS_DEBUG=1`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

DEFAULT_ENV = "cj_envs/WristSuture-v0"
#: the demo's task: the fastest env, whose classical baseline inverts the paper's statics model
DEMO_ENV = "cj_envs/HelicalReach-v0"


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors as one line (and the ``--help`` to read) instead of a usage block."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _json_arg(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON: {exc.msg} in {text!r}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is registered, else ``ValueError`` with the closest registered IDs."""
    import difflib

    import gymnasium as gym

    import cj_envs

    if env_id in gym.registry:
        return env_id
    ours = list(cj_envs.ENV_IDS)
    namespace, _, name = env_id.rpartition("/")
    # names are compared without their namespace and case (a user may leave out "cj_envs/"); a
    # "cj_envs/..." ID is compared with ours only
    pool = ours if namespace == "cj_envs" else ours + [k for k in gym.registry if k not in ours]
    by_name: dict[str, str] = {}
    for key in pool:
        by_name.setdefault(key.rpartition("/")[2].lower(), key)
    exact = [key for low, key in by_name.items() if low == name.lower()]
    matches = exact or [by_name[c] for c in difflib.get_close_matches(name.lower(), list(by_name), n=3, cutoff=0.6)]
    if matches:
        hint = f"did you mean {' or '.join(matches)}?"
    else:
        hint = f"no registered ID is close; the cj_envs IDs are {', '.join(ours)} (`cj-envs list`)"
    raise ValueError(f"unknown env ID {env_id!r}: {hint}")


def _randomization_kwargs(args: argparse.Namespace, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    if getattr(args, "randomization", None):
        if "randomization" in env_kwargs:
            raise ValueError("give the randomization either with --randomization or in --env-kwargs, not both")
        env_kwargs = {**env_kwargs, "randomization": args.randomization}
    return env_kwargs


def _print_row(result: Any) -> None:
    summary = result.summary
    keys = [k for k in summary if not k.endswith(("_median", "_iqm"))]
    print(f"{result.agent} on {result.env_id} ({int(summary['n_episodes'])} episodes):")
    for k in keys:
        if k != "n_episodes":
            print(f"  {k:28s} {summary[k]:.4g}")


def _note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr, flush=True)


def _show_progress(args: argparse.Namespace) -> bool:
    """``--progress`` / ``--no-progress`` as given, else whether stderr (where the bar is drawn) is a terminal."""
    flag = getattr(args, "progress", None)
    return sys.stderr.isatty() if flag is None else bool(flag)


def cmd_list(args: argparse.Namespace) -> int:
    import cj_envs
    from cj_envs.agents import agents_for
    from cj_envs.randomization import preset_names
    from cj_envs.registration import MUJOCO_ENV_IDS

    for env_id in cj_envs.ENV_IDS:
        print(f"{env_id}\n  agents: {', '.join(agents_for(env_id))}\n  randomization presets: "
              f"{', '.join(preset_names(env_id))}")
    for env_id in MUJOCO_ENV_IDS:
        print(f"{env_id}  [MuJoCo only: pip install cj_envs[mujoco]; no native vector env]\n  agents: "
              f"{', '.join(agents_for(env_id))}\n  randomization presets: {', '.join(preset_names(env_id))}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from cj_envs.training import train

    runtime = {"verbose": args.verbose, "progress_bar": _show_progress(args), "tensorboard": args.tensorboard,
               "num_threads": args.num_threads, "save_freq": args.save_freq, "eval_freq": args.eval_freq,
               "eval_episodes": args.eval_episodes}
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
        env_id = check_env_id(args.env or DEFAULT_ENV)
        env_kwargs = _randomization_kwargs(args, args.env_kwargs or {})
        run = train(
            args.algo, env_id, seed=args.seed or 0, n_timesteps=args.n_timesteps,
            conf_file=args.conf_file, env_kwargs=env_kwargs, log_dir=args.log_dir, vec_env=args.vec_env or "auto",
            **runtime,
        )
    print(f"trained {run.config['algo']} on {run.config['env_id']} ({run.num_timesteps} steps): {run.run_dir}")
    if args.evaluate:
        return _evaluate_run(run.run_dir, args)
    return 0


def _evaluate_run(path: Path, args: argparse.Namespace) -> int:
    """Evaluate a run folder (cj_envs' or rl_zoo3's; an unfinished one from its newest model, with a note)."""
    from cj_envs.evaluation import evaluate
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.training import load_agent, open_run

    run = open_run(path, allow_incomplete=True)
    env_arg = getattr(args, "eval_env", None)
    if env_arg is not None and env_arg != run.env_id:
        raise ValueError(f"{run.path} is a run on {run.env_id}, not {env_arg}: leave out --env, or give its ID")
    if run.note:
        _note(run.note)
    agent = load_agent(run)
    env_kwargs = {k: v for k, v in run.env_kwargs.items() if k != "randomization"}
    env_kwargs.update(getattr(args, "eval_env_kwargs", None) or {})
    result = evaluate(run.env_id, agent, n_episodes=args.episodes, seed=args.eval_seed, env_kwargs=env_kwargs)
    _print_row(result)
    if getattr(args, "record", True):
        lb = Leaderboard(args.db)
        rand = run.env_kwargs.get("randomization") or "nominal"
        notes = " ".join(n for n in (getattr(args, "notes", "") or "", run.note or "") if n)
        if run.layout != "cj_envs":
            notes = " ".join(n for n in (f"{run.layout} run", notes) if n)
        lb.add_result(
            result, algo=run.algo, train_seed=run.seed, n_timesteps=run.num_timesteps,
            train_randomization=rand if isinstance(rand, str) else "custom", eval_domain="nominal",
            config=run.config, model_path=str(run.model_path), notes=notes,
        )
        print(f"recorded in {lb.path}")
    return 0


def _looks_like_path(agent: str) -> bool:
    return os.sep in agent or "/" in agent or agent.startswith((".", "~")) or agent.endswith(".zip")


def cmd_evaluate(args: argparse.Namespace) -> int:
    from cj_envs.agents import CLASSICAL, make_agent
    from cj_envs.evaluation import evaluate
    from cj_envs.leaderboard import Leaderboard

    if args.env is not None:
        check_env_id(args.env)
    is_name = args.agent == "random" or any(name == args.agent for _, name in CLASSICAL)
    if not is_name and (Path(args.agent).expanduser().exists() or _looks_like_path(args.agent)):
        if not Path(args.agent).expanduser().exists():
            raise FileNotFoundError(f"no such run folder: {args.agent}")
        args.eval_env_kwargs = args.env_kwargs
        args.eval_env = args.env
        return _evaluate_run(Path(args.agent).expanduser(), args)
    env_id = args.env or DEFAULT_ENV
    agent, needed = make_agent(env_id, args.agent)
    env_kwargs = {**needed, **(args.env_kwargs or {})}
    result = evaluate(env_id, agent, n_episodes=args.episodes, seed=args.eval_seed, env_kwargs=env_kwargs)
    _print_row(result)
    if args.record:
        lb = Leaderboard(args.db)
        lb.add_result(result, algo=None, config={"env_kwargs": env_kwargs}, notes=args.notes or "")
        print(f"recorded in {lb.path}")
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from cj_envs.leaderboard import Leaderboard

    lb = Leaderboard(args.db)
    for path in args.add_row or ():  # a write: this may create the store
        row_id = lb.add_kept_row(path)
        print(f"stored {path} as row {row_id} of {lb.path}")
    if not lb.exists():
        if args.db is not None:
            raise FileNotFoundError(f"no such leaderboard store: {args.db}")
        where = ("$CJ_ENVS_LEADERBOARD" if os.environ.get("CJ_ENVS_LEADERBOARD")
                 else "the default, relative to the current directory")
        raise FileNotFoundError(
            f"no leaderboard store at {lb.path} ({where}); give --db PATH, or record a row first "
            "(`cj-envs evaluate --record`, `cj-envs train --evaluate`)"
        )
    if args.env is not None:
        check_env_id(args.env)
    fmt = args.format
    if fmt == "html":
        if args.out is None:
            raise ValueError("--format html writes a folder (index.html and its PNGs): give --out DIR")
        page = lb.html(args.out, args.env)
        print(f"wrote {page}")
        return 0
    text = lb.csv(args.env) if fmt == "csv" else lb.markdown(args.env)
    if args.out is not None:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The README's first command: the paper's controller against a PPO policy trained now, in one
    ranked table, and a picture of both on one target."""
    from cj_envs.agents import make_agent
    from cj_envs.evaluation import evaluate
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.training import load_agent, train

    t0 = time.monotonic()
    env_id = DEMO_ENV
    conf = Path(__file__).resolve().parent / "data" / "demo_ppo.yml"
    # a user-local store: the demo never writes into the committed results/leaderboard.sqlite
    db = args.db or os.environ.get("CJ_ENVS_LEADERBOARD") or str(Path(args.log_dir) / "leaderboard.sqlite")
    lb = Leaderboard(db)
    n_ep = "its protocol's" if args.episodes is None else str(args.episodes)
    print(f"[1/4] the paper's statics model inverted (agent 'inverse'), on {n_ep} targets of {env_id}", flush=True)
    inverse, needed = make_agent(env_id, "inverse")
    res = evaluate(env_id, inverse, n_episodes=args.episodes, env_kwargs=needed)
    _print_row(res)
    lb.add_result(res, config={"env_kwargs": needed}, notes="demo")
    print(f"[2/4] training PPO on {env_id} ({conf.name}: 16 envs in one batched vector env)", flush=True)
    run = train("ppo", env_id, seed=args.seed, n_timesteps=args.n_timesteps, conf_file=conf, log_dir=args.log_dir,
                num_threads=args.num_threads, progress_bar=_show_progress(args))
    print(f"      {run.num_timesteps} steps in {time.monotonic() - t0:.0f} s so far: {run.run_dir}")
    print("[3/4] evaluating the PPO policy on the same targets", flush=True)
    ppo = load_agent(run.run_dir)
    res = evaluate(env_id, ppo, n_episodes=args.episodes)
    _print_row(res)
    lb.add_result(res, algo="ppo", train_seed=args.seed, n_timesteps=run.num_timesteps, config=run.config,
                  model_path=str(run.model_path), notes="demo")
    print(f"\nleaderboard ({lb.path}):\n")
    print(lb.markdown(env_id))
    print("[4/4] drawing one episode of each on the protocol's first target", flush=True)
    png = draw_episodes(env_id, {"inverse": (inverse, needed), "ppo": (ppo, {})}, run.run_dir / "episode.png")
    print(f"done in {time.monotonic() - t0:.0f} s. The picture of the episodes: {png}")
    return 0


def cmd_enjoy(args: argparse.Namespace) -> int:
    """An episode (or several) of a trained run or a classical agent, rendered to a GIF or MP4."""
    from cj_envs.agents import make_agent
    from cj_envs.training import load_agent, open_run

    if (args.run is None) == (args.agent is None):
        raise ValueError("give a run folder (cj-envs enjoy RUN) or a classical agent (--agent NAME --env ID), "
                         "not both and not neither")
    if args.episodes < 1 or (args.max_steps is not None and args.max_steps < 1):
        raise ValueError("--episodes and --max-steps must be >= 1")
    if args.run is not None:
        if not Path(args.run).expanduser().exists():
            raise FileNotFoundError(f"no such run folder: {args.run}")
        run = open_run(args.run, allow_incomplete=True)
        if args.env is not None and args.env != run.env_id:
            raise ValueError(f"{run.path} is a run on {run.env_id}, not {args.env}: leave out --env, or give its ID")
        if run.note:
            _note(run.note)
        env_id, agent = run.env_id, load_agent(run)
        env_kwargs = {k: v for k, v in run.env_kwargs.items() if k != "randomization"}
        default_video = run.path / "enjoy.gif"
    else:
        if args.env is None:
            raise ValueError("--agent NAME needs --env ID (a run folder knows its env)")
        env_id = check_env_id(args.env)
        agent, env_kwargs = make_agent(env_id, args.agent)
        default_video = Path(f"{env_id.rpartition('/')[2]}__{args.agent}.gif")
    video = Path(args.video) if args.video else default_video
    writer = _video_writer(video, args.fps)  # fails before the episodes run when the format cannot be written
    env_kwargs.update(args.env_kwargs or {})
    frames, fps, lines = _enjoy_frames(env_id, agent, env_kwargs, episodes=args.episodes, seed=args.seed,
                                       max_steps=args.max_steps)
    for line in lines:
        print(line)
    video.parent.mkdir(parents=True, exist_ok=True)
    writer(frames, args.fps or fps)
    print(f"wrote {len(frames)} frames ({len(frames) / (args.fps or fps):.1f} s) to {video}")
    return 0


def _video_writer(path: Path, fps: float | None) -> Any:
    """A function (frames, fps) → None writing ``path``: a GIF with Pillow, an MP4 with imageio's
    ffmpeg plugin (checked now: ImportError saying what to install, or to write a .gif)."""
    import importlib.util

    if fps is not None and not fps > 0:
        raise ValueError(f"--fps must be > 0, got {fps}")
    suffix = path.suffix.lower()
    if suffix == ".gif":
        def write_gif(frames: list[Any], fps: float) -> None:
            from PIL import Image

            images = [Image.fromarray(f) for f in frames]
            # GIF durations are whole centiseconds; loop=0 repeats
            images[0].save(path, save_all=True, append_images=images[1:], duration=max(20, round(1000 / fps)), loop=0)

        return write_gif
    if suffix == ".mp4":
        if importlib.util.find_spec("imageio") is None or importlib.util.find_spec("imageio_ffmpeg") is None:
            raise ImportError(f"writing {path.name} needs imageio with its ffmpeg plugin "
                              "(pip install imageio imageio-ffmpeg); or give --video with a .gif name")

        def write_mp4(frames: list[Any], fps: float) -> None:
            import imageio.v2 as imageio

            with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=16) as w:
                for f in frames:
                    w.append_data(f)

        return write_mp4
    raise ValueError(f"--video {path}: the name must end in .gif or .mp4")


def _enjoy_frames(env_id: str, agent: Any, env_kwargs: dict[str, Any], *, episodes: int, seed: int | None,
                  max_steps: int | None) -> tuple[list[Any], float, list[str]]:
    """Frames (uint8 arrays) of ``episodes`` episodes of ``agent`` from reset seeds ``seed``,
    ``seed`` + 1, … (default: the env's evaluation protocol, its task and first seeds), each frame
    the env's own picture under a banner (agent, episode, step, return, the task's error); the
    env's frame rate; a line per episode."""
    import gymnasium as gym
    import numpy as np
    from matplotlib import font_manager
    from PIL import Image, ImageDraw, ImageFont

    from cj_envs.evaluation import _protocol_of

    font = ImageFont.truetype(font_manager.findfont("DejaVu Sans"), 11)  # the font matplotlib ships

    protocol = _protocol_of(env_id)
    env = gym.make(env_id, render_mode="rgb_array", **{**env_kwargs, **dict(protocol.env_kwargs)})
    wrap = getattr(agent, "env_wrapper", None)
    if wrap is not None:
        env = wrap(env)
    key = getattr(env.unwrapped, "shaping_distance_key", None)  # the task's error, in info
    stem, _, suffix = (key or "").rpartition("_")
    label, unit = (stem.replace("_", " "), {"mm": " mm", "deg": "°"}[suffix]) if suffix in ("mm", "deg") else (
        (key or "").replace("_", " "), "")
    s0 = protocol.seed if seed is None else seed
    frames, lines = [], []

    def framed(ep: int, step: int, ret: float, info: dict[str, Any]) -> Any:
        frame = env.render()
        banner = Image.new("RGB", (frame.shape[1], 32), "white")  # 32 px: heights stay multiples of 16 (MP4)
        error = f"   {label} {float(info[key]):.3f}{unit}" if key in info else ""
        draw = ImageDraw.Draw(banner)
        draw.text((6, 2), f"{agent.name} on {env_id}, episode {ep + 1}/{episodes} (seed {s0 + ep})", fill="black",
                  font=font)
        draw.text((6, 16), f"step {step}   return {ret:.2f}{error}", fill="black", font=font)
        return np.concatenate([np.asarray(banner), frame], axis=0)

    try:
        for ep in range(episodes):
            obs, info = env.reset(seed=s0 + ep, options=dict(protocol.reset_options) or None)
            agent.reset(env, obs, info)
            ret, step, done = 0.0, 0, False
            frames.append(framed(ep, step, ret, info))
            while not done and (max_steps is None or step < max_steps):
                obs, reward, terminated, truncated, info = env.step(agent.act(obs))
                ret += float(reward)
                step += 1
                done = terminated or truncated
                frames.append(framed(ep, step, ret, info))
            error = f", final {label} {float(info[key]):.3f}{unit}" if key in info else ""
            lines.append(f"episode {ep + 1} (seed {s0 + ep}): {step} steps, return {ret:.2f}{error}")
        fps = float(env.metadata.get("render_fps") or 25)
    finally:
        env.close()
    return frames, fps, lines


def draw_episodes(env_id: str, agents: dict[str, tuple[Any, dict[str, Any]]], path: Path, *,
                  steps: tuple[int, ...] = (1, 2, 4, 50)) -> Path:
    """One row per agent of ``env.render()`` frames after the given steps of one episode (the first
    seed of the env's evaluation protocol), written to ``path`` as a PNG."""
    import gymnasium as gym
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from cj_envs.evaluation import _protocol_of

    protocol = _protocol_of(env_id)
    rows = []
    for name, (agent, env_kwargs) in agents.items():
        env = gym.make(env_id, render_mode="rgb_array", **{**env_kwargs, **dict(protocol.env_kwargs)})
        wrap = getattr(agent, "env_wrapper", None)
        if wrap is not None:
            env = wrap(env)
        try:
            obs, info = env.reset(seed=protocol.seed, options=dict(protocol.reset_options) or None)
            agent.reset(env, obs, info)
            frames, step, done = [], 0, False
            while not done and step < max(steps):
                obs, _, terminated, truncated, info = env.step(agent.act(obs))
                step += 1
                done = terminated or truncated
                if step in steps or done:
                    frames.append((step, env.render(), info.get("tip_error_mm")))
        finally:
            env.close()
        rows.append((name, frames))
    n_cols = max(len(f) for _, f in rows)
    h, w = rows[0][1][0][1].shape[:2]
    dpi = 100
    fig = Figure(figsize=(n_cols * w / dpi, (len(rows) * (h + 30) + 40) / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    fig.suptitle(f"{env_id}: one episode per agent (reset seed {protocol.seed}, the evaluation protocol's first)",
                 fontsize=12)
    for r, (name, frames) in enumerate(rows):
        for c, (step, frame, error) in enumerate(frames):
            ax = fig.add_subplot(len(rows), n_cols, r * n_cols + c + 1)
            ax.imshow(frame)
            ax.set_axis_off()
            err = f": tip error {error:.2f} mm" if isinstance(error, float) else ""
            ax.set_title(f"{name}, after step {step}{err}", fontsize=11)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=1 - 70 / fig.bbox.height, wspace=0.02, hspace=0.08)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cj-envs", description="cj_envs: continuum surgical manipulator envs")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=_Parser)

    sub.add_parser("list", help="registered env IDs, their agents and randomization presets").set_defaults(
        func=cmd_list)

    def common_eval(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--episodes", type=int, default=None, help="episodes (default: the env's protocol)")
        sp.add_argument("--eval-seed", type=int, default=None, help="first evaluation seed (default: protocol)")
        sp.add_argument("--db", default=None, help="leaderboard SQLite file (default $CJ_ENVS_LEADERBOARD or "
                        "results/leaderboard.sqlite under the current directory; created by the first row)")
        sp.add_argument("--notes", default="", help="free text stored with the row")

    def progress_flag(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="draw a progress bar on stderr (default: when stderr is a terminal)")

    t = sub.add_parser("train", help="train an SB3 agent from configs/<algo>.yml (or continue one: --resume)")
    t.add_argument("--algo", default=None, help="required unless --resume")
    t.add_argument("--env", default=None, help=f"env ID (default {DEFAULT_ENV})")
    t.add_argument("--seed", type=int, default=None, help="training seed (default 0)")
    t.add_argument("--n-timesteps", type=int, default=None)
    t.add_argument("--conf-file", default=None, help="zoo-style config (default configs/<algo>.yml; a relative "
                   "path not found here is looked up among the shipped configs)")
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
    progress_flag(t)
    t.add_argument("--tensorboard", action="store_true", help="log to <run>/tb")
    t.add_argument("--eval-freq", type=int, default=None, help="env steps between evaluations during training "
                   "(<run>/evaluations.jsonl: the learning curve of the leaderboard's HTML page)")
    t.add_argument("--eval-episodes", type=int, default=10, help="protocol episodes of each such evaluation")
    t.add_argument("--evaluate", action="store_true", help="evaluate the trained model and record it")
    common_eval(t)
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("evaluate", help="evaluate an agent on the env's protocol")
    e.add_argument("--env", default=None, help=f"env ID (default {DEFAULT_ENV}; a run folder's own env)")
    e.add_argument("--agent", required=True, help="a classical agent name (see `list`), or a training run folder "
                   "(cj_envs' runs/<run>, or rl_zoo3's logs/<algo>/<env>_<n>), or a model zip inside one")
    e.add_argument("--env-kwargs", type=_json_arg, default=None)
    e.add_argument("--record", action="store_true", help="store the result in the leaderboard")
    common_eval(e)
    e.set_defaults(func=cmd_evaluate)

    lb = sub.add_parser("leaderboard", help="the leaderboard as Markdown, CSV or a static HTML page with figures")
    lb.add_argument("--env", default=None)
    lb.add_argument("--format", choices=["md", "csv", "html"], default="md",
                    help="md (default) or csv to stdout (or --out FILE); html: a folder --out DIR with index.html, a "
                    "bar chart per metric and the RL rows' learning curves")
    lb.add_argument("--out", default=None, help="file (md, csv) or folder (html) to write")
    lb.add_argument("--db", default=None, help="the store to print (it must exist; default $CJ_ENVS_LEADERBOARD "
                    "or results/leaderboard.sqlite under the current directory)")
    lb.add_argument("--add-row", action="append", default=None, metavar="FILE",
                    help="first store a row kept in FILE when its write failed (repeatable)")
    lb.set_defaults(func=cmd_leaderboard)

    d = sub.add_parser("demo", help=f"the paper's controller vs PPO trained now on {DEMO_ENV}, ranked, and a "
                       "picture")
    d.add_argument("--n-timesteps", type=int, default=None, help="PPO's budget (default 200k, about a minute)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--episodes", type=int, default=None, help="evaluation episodes (default: the protocol's 50)")
    d.add_argument("--log-dir", default="runs")
    d.add_argument("--db", default=None, help="leaderboard store (default $CJ_ENVS_LEADERBOARD or "
                   "<log-dir>/leaderboard.sqlite)")
    d.add_argument("--num-threads", type=int, default=1, help="torch threads for the training (default 1)")
    progress_flag(d)
    d.set_defaults(func=cmd_demo)

    en = sub.add_parser("enjoy", help="render episodes of a trained run (or a classical agent) to a GIF or MP4")
    en.add_argument("run", nargs="?", default=None, metavar="RUN",
                    help="a training run folder (cj_envs' runs/<run> or rl_zoo3's), or a model zip inside one")
    en.add_argument("--agent", default=None, help="a classical agent instead of a run (see `list`); needs --env")
    en.add_argument("--env", default=None, help="env ID (a run's own by default)")
    en.add_argument("--env-kwargs", type=_json_arg, default=None, help="JSON object of extra env kwargs")
    en.add_argument("--video", default=None, help="output .gif (Pillow) or .mp4 (imageio-ffmpeg); default "
                    "RUN/enjoy.gif, or <Env>__<agent>.gif here")
    en.add_argument("--episodes", type=int, default=1)
    en.add_argument("--seed", type=int, default=None, help="first reset seed (default: the protocol's first)")
    en.add_argument("--max-steps", type=int, default=None, help="at most this many steps per episode")
    en.add_argument("--fps", type=float, default=None, help="frames per second (default: the env's render_fps)")
    en.set_defaults(func=cmd_enjoy)

    sw = sub.add_parser("sweep", help="train + evaluate envs x algos x seeds as Ray tasks (or --serial), each a "
                        "leaderboard row; jobs already in the store are skipped")
    sw.add_argument("--envs", nargs="+", required=True, metavar="ID")
    sw.add_argument("--algos", nargs="+", required=True, metavar="ALGO")
    sw.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], metavar="SEED")
    sw.add_argument("--n-timesteps", type=int, default=None, help="budget of every job (default: the config's)")
    sw.add_argument("--conf-file", default=None, help="zoo-style config (one algorithm; default configs/<algo>.yml)")
    sw.add_argument("--env-kwargs", type=_json_arg, default=None, help="JSON object of env kwargs for every job")
    sw.add_argument("--hyperparams", type=_json_arg, default=None, help="JSON object of config overrides")
    sw.add_argument("--eval-freq", type=int, default=None, help="env steps between learning-curve evaluations")
    sw.add_argument("--eval-episodes", type=int, default=10, help="episodes of each learning-curve evaluation")
    sw.add_argument("--address", default=None, help="an existing Ray cluster (ray://host:10001); default: a local "
                    "Ray on this machine")
    sw.add_argument("--num-cpus", type=int, default=2, help="CPUs of the local Ray (default 2; one job each)")
    sw.add_argument("--serial", action="store_true", help="no Ray: run the jobs one after the other here")
    sw.add_argument("--num-threads", type=int, default=1, help="torch threads per job (default 1)")
    sw.add_argument("--log-dir", default="runs/sweep")
    sw.add_argument("--db", default=None, help="leaderboard store (default $CJ_ENVS_LEADERBOARD or "
                    "results/leaderboard.sqlite under the current directory)")
    sw.add_argument("--notes", default="", help="free text stored with every row")
    sw.set_defaults(func=cmd_sweep)

    tu = sub.add_parser("tune", help="Optuna hyperparameter search (study in SQLite), the best config in zoo format")
    tu.add_argument("--algo", required=True)
    tu.add_argument("--env", required=True, metavar="ID")
    tu.add_argument("--n-trials", type=int, default=20, help="trials to add to the study (default 20)")
    tu.add_argument("--n-timesteps", type=int, default=20_000, help="training steps of each trial (default 20000)")
    tu.add_argument("--eval-episodes", type=int, default=10, help="protocol episodes scoring a trial (default 10)")
    tu.add_argument("--seed", type=int, default=0)
    tu.add_argument("--conf-file", default=None, help="the config whose entry the trials start from "
                    "(default configs/<algo>.yml)")
    tu.add_argument("--env-kwargs", type=_json_arg, default=None)
    tu.add_argument("--storage", default=None, help="Optuna storage URL (default sqlite:///<log-dir>/<study>.db)")
    tu.add_argument("--study-name", default=None, help="default <env>__<algo>; an existing study is continued")
    tu.add_argument("--log-dir", default="runs/tune")
    tu.add_argument("--out", default=None, help="best config file (default <log-dir>/<study>/best_<algo>.yml)")
    tu.add_argument("--num-threads", type=int, default=1)
    tu.add_argument("--timeout", type=float, default=None, help="stop starting trials after this many seconds")
    tu.set_defaults(func=cmd_tune)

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

    from cj_envs.learned.cli import add_parsers as add_learned_parsers

    add_learned_parsers(sub)  # dataset, fit: the learned estimators (cj_envs.learned)
    return p


def cmd_sweep(args: argparse.Namespace) -> int:
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.sweep import jobs_for, run_sweep

    for env_id in args.envs:
        check_env_id(env_id)
    if args.conf_file is not None and len(args.algos) > 1:
        raise ValueError("--conf-file holds one algorithm's entries: give one --algos with it")
    jobs = jobs_for(args.envs, args.algos, args.seeds, n_timesteps=args.n_timesteps, conf_file=args.conf_file,
                    env_kwargs=args.env_kwargs or {}, hyperparams=args.hyperparams or {},
                    eval_freq=args.eval_freq, eval_episodes=args.eval_episodes, notes=args.notes)
    lb = Leaderboard(args.db)
    t0 = time.monotonic()

    def on_row(job: Any, row_id: int) -> None:
        print(f"{job.env_id} {job.algo} seed {job.seed}: row {row_id} ({(time.monotonic() - t0) / 60:.1f} min)",
              flush=True)

    report = run_sweep(jobs, lb, log_dir=args.log_dir, backend="serial" if args.serial else "ray",
                       address=args.address, num_cpus=args.num_cpus, num_threads=args.num_threads, on_row=on_row)
    print(f"sweep: {len(report.written)} rows written to {lb.path}, {len(report.skipped)} jobs already done, "
          f"{len(report.failed)} failed")
    for job, err in report.failed:
        print(f"  failed: {job.env_id} {job.algo} seed {job.seed}: {err}", file=sys.stderr)
    return 1 if report.failed else 0


def cmd_tune(args: argparse.Namespace) -> int:
    from cj_envs.tune import tune

    env_id = check_env_id(args.env)
    result = tune(args.algo, env_id, n_trials=args.n_trials, n_timesteps=args.n_timesteps,
                  eval_episodes=args.eval_episodes, seed=args.seed, conf_file=args.conf_file,
                  env_kwargs=args.env_kwargs, storage=args.storage, study_name=args.study_name,
                  log_dir=args.log_dir, out=args.out, num_threads=args.num_threads, timeout_s=args.timeout)
    print(f"study {result.study.study_name} ({result.storage}): {len(result.study.trials)} trials; best "
          f"{result.metric} = {result.best_value:.6g} with {result.best_params}")
    print(f"best config (zoo format): {result.config_path}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from cj_envs import bench

    for env_id in args.env or ():
        check_env_id(env_id)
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


def _one_line(exc: BaseException) -> str:
    msg = exc.args[0] if isinstance(exc, KeyError) and len(exc.args) == 1 else exc  # KeyError's str() adds quotes
    text = " ".join(str(msg).split())  # a message over several lines, as one
    return text or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    import gymnasium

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
    except (ValueError, KeyError, FileNotFoundError, TypeError, ImportError, LeaderboardError,
            gymnasium.error.Error) as exc:
        if os.environ.get("CJ_ENVS_DEBUG"):
            raise
        print(f"cj-envs {args.verb}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug or an unforeseen failure: still one line, with the way to the traceback
        if os.environ.get("CJ_ENVS_DEBUG"):
            raise
        print(f"cj-envs {args.verb}: error: {type(exc).__name__}: {_one_line(exc)} "
              "(CJ_ENVS_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
