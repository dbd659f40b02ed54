"""Step-rate benchmark of every env against Gymnasium's own envs (``cj-envs bench``).

Measured in one process, side by side, so the ratios hold on a noisy shared machine:

* every ID and backend through ``gym.make`` (the single env with its wrappers, random actions
  from a fixed pool, resets included), against ``Pendulum-v1`` and ``Reacher-v5`` (MuJoCo);
* every ID's native vector env (``gym.make_vec``, next-step autoreset) at N = 1, 64, 1024, 4096
  in env-steps per second (N × vector steps/s), against ``CartPole-v1``'s own vector env at the
  same N;
* optionally, SB3 training throughput (PPO on the native vector env, SAC on one env; frames per
  second on one torch thread).

Each rate is the median over ``repeats`` timed windows of ``seconds`` each (after one warm-up
step). :func:`run_bench` returns a JSON-able dict; :func:`to_markdown` prints it as tables;
the aims of the speed issue are checked in :func:`check_aims` and shown beside the ratios.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["measure_single", "measure_vector", "measure_training", "run_bench", "to_markdown", "check_aims",
           "AIMS", "DEFAULT_NS"]

DEFAULT_NS = (1, 64, 1024, 4096)

#: the speed issue's aims per system: single env vs Pendulum-v1; vector env at N vs CartPole's at N
AIMS: dict[str, dict[str, Any]] = {
    "helical": {"single": 0.25, "vector": (4096, 0.2)},
    "helical_series": {"single": 0.25, "vector": (4096, 0.2)},
    "wrist": {"single": 0.25, "vector": (4096, 0.05)},
    "lattice": {"single": 0.25, "vector": (4096, 0.05)},
    "hybrid_arm": {"single": 0.05, "vector": (1024, 0.01)},
    "notched_tube": {"single": 0.05, "vector": (1024, 0.01)},
}


def _median_rate(run_window: Callable[[float], tuple[int, float]], seconds: float, repeats: int) -> float:
    rates = []
    for _ in range(max(1, repeats)):
        n, dt = run_window(seconds)
        rates.append(n / dt if dt > 0 else float("nan"))
    return float(statistics.median(rates))


def _action_pool(space: Any, n: int, seed: int) -> list[Any]:
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def measure_single(env_id: str, *, seconds: float = 1.0, repeats: int = 3, seed: int = 0,
                   **kwargs: Any) -> float:
    """Steps per second of ``gym.make(env_id, **kwargs)`` with random actions (resets included)."""
    import gymnasium as gym

    env = gym.make(env_id, **kwargs)
    try:
        pool = _action_pool(env.action_space, 256, seed)
        env.reset(seed=seed)
        env.step(pool[0])
        state = {"k": 0}

        def window(sec: float) -> tuple[int, float]:
            n, t0 = 0, time.perf_counter()
            k = state["k"]
            while True:
                _, _, term, trunc, _ = env.step(pool[k % len(pool)])
                k += 1
                n += 1
                if term or trunc:
                    env.reset()
                if n % 8 == 0 and time.perf_counter() - t0 >= sec:
                    break
            state["k"] = k
            return n, time.perf_counter() - t0

        return _median_rate(window, seconds, repeats)
    finally:
        env.close()


def measure_vector(env_id: str, num_envs: int, *, seconds: float = 1.0, repeats: int = 3, seed: int = 0,
                   min_steps: int = 2, **kwargs: Any) -> float:
    """Env-steps per second (N × steps/s) of the native vector env of ``env_id`` at ``num_envs``."""
    import gymnasium as gym

    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    try:
        pool = _action_pool(venv.action_space, 16, seed)
        venv.reset(seed=seed)
        venv.step(pool[0])
        state = {"k": 0}

        def window(sec: float) -> tuple[int, float]:
            n, t0 = 0, time.perf_counter()
            k = state["k"]
            while True:
                venv.step(pool[k % len(pool)])
                k += 1
                n += 1
                if n >= min_steps and time.perf_counter() - t0 >= sec:
                    break
            state["k"] = k
            return n * num_envs, time.perf_counter() - t0

        return _median_rate(window, seconds, repeats)
    finally:
        venv.close()


def measure_training(env_id: str, algo: str, *, steps: int, n_envs: int = 1, seed: int = 0,
                     **env_kwargs: Any) -> float:
    """SB3 training frames per second on one torch thread (``algo`` = "ppo" on the native vector
    env with ``n_envs`` envs, "sac" on ``n_envs`` envs; defaults, small networks)."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecMonitor

    from cj_envs.sb3_vec_env import make_sb3_vec_env

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        venv = VecMonitor(make_sb3_vec_env(env_id, n_envs, seed=seed, env_kwargs=env_kwargs))
        policy = "MultiInputPolicy" if _is_dict(venv) else "MlpPolicy"
        if algo == "ppo":
            n_steps = max(8, steps // (2 * n_envs))
            model = PPO(policy, venv, n_steps=n_steps, batch_size=min(64, n_steps * n_envs), n_epochs=2,
                        seed=seed, device="cpu")
        elif algo == "sac":
            model = SAC(policy, venv, learning_starts=min(100, steps // 4), seed=seed, device="cpu")
        else:
            raise ValueError(f"algo must be 'ppo' or 'sac', got {algo!r}")
        model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default makes a tempdir/SB3-<time> folder
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps)
        dt = time.perf_counter() - t0
        venv.close()
        return model.num_timesteps / dt
    finally:
        torch.set_num_threads(threads)


def _is_dict(venv: Any) -> bool:
    from gymnasium import spaces

    return isinstance(venv.observation_space, spaces.Dict)


def _cartpole_vector(num_envs: int, seconds: float, repeats: int) -> float:
    return measure_vector("CartPole-v1", num_envs, seconds=seconds, repeats=repeats)


def run_bench(
    env_ids: Iterable[str] | None = None,
    *,
    ns: Sequence[int] = DEFAULT_NS,
    seconds: float = 1.0,
    repeats: int = 3,
    training: bool = False,
    training_steps: int = 2048,
    backends: Sequence[str] | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Measure the yardsticks and every env (see the module docstring); returns a JSON-able dict.

    ``backends``: the backends to measure, each on the envs whose system has it (default every
    backend registered for the env's system; one whose dependencies do not import gets a row
    with its error). A backend that none of the envs has raises ``ValueError``.
    """
    import gymnasium as gym

    import cj_envs
    from cj_envs.backends import BackendError, available_backends
    from cj_envs.registration import env_class

    say = log or (lambda _msg: None)
    ids = list(env_ids) if env_ids is not None else list(cj_envs.ENV_IDS)
    for env_id in ids:  # an unknown ID fails before anything is timed
        if env_id not in cj_envs.ENV_IDS:
            raise ValueError(f"{env_id!r} is not a cj_envs ID; known: {', '.join(cj_envs.ENV_IDS)}")
    if backends is not None:  # and so does a backend that none of the envs has
        offered = {b for env_id in ids for b in available_backends(env_class(env_id).system)}
        unknown = [b for b in backends if b not in offered]
        if unknown:
            raise ValueError(f"no env measured here has backend {', '.join(map(repr, unknown))}; "
                             f"theirs: {', '.join(map(repr, sorted(offered)))}")
    out: dict[str, Any] = {
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "gymnasium": gym.__version__,
                    "processor": platform.processor() or platform.machine(), "cj_envs": cj_envs.__version__},
        "settings": {"seconds": seconds, "repeats": repeats, "ns": list(ns)},
        "yardsticks": {}, "envs": {},
    }
    ys = out["yardsticks"]
    say("yardstick Pendulum-v1")
    ys["Pendulum-v1"] = measure_single("Pendulum-v1", seconds=seconds, repeats=repeats)
    try:
        import mujoco  # noqa: F401

        say("yardstick Reacher-v5")
        ys["Reacher-v5"] = measure_single("Reacher-v5", seconds=seconds, repeats=repeats)
    except ImportError:
        ys["Reacher-v5"] = None
    ys["CartPole-v1 vector"] = {}
    for n in ns:
        say(f"yardstick CartPole-v1 vector N={n}")
        ys["CartPole-v1 vector"][str(n)] = _cartpole_vector(n, seconds, repeats)
    for env_id in ids:
        system = env_class(env_id).system
        # the asked backends that this env's system has (e.g. "learned" exists for some systems only)
        names = available_backends(system) if backends is None else [
            b for b in backends if b in available_backends(system)]
        for backend in names:
            key = f"{env_id} [{backend}]"
            row: dict[str, Any] = {"env_id": env_id, "system": system, "backend": backend}
            try:
                say(f"{key}: single")
                row["single"] = measure_single(env_id, seconds=seconds, repeats=repeats, backend=backend)
            except (BackendError, ImportError) as exc:
                row["error"] = str(exc)
                out["envs"][key] = row
                continue
            row["single_vs_pendulum"] = row["single"] / ys["Pendulum-v1"]
            if ys["Reacher-v5"]:
                row["single_vs_reacher"] = row["single"] / ys["Reacher-v5"]
            row["vector"], row["vector_vs_cartpole"] = {}, {}
            for n in ns:
                say(f"{key}: vector N={n}")
                try:
                    rate = measure_vector(env_id, n, seconds=seconds, repeats=repeats, backend=backend)
                except (BackendError, ImportError, AttributeError, ValueError, gym.error.Error) as exc:
                    # e.g. a backend the native vector env does not batch: say so in the table
                    row["vector_error"] = f"no native vector env: {str(exc).splitlines()[0]}"
                    break
                row["vector"][str(n)] = rate
                row["vector_vs_cartpole"][str(n)] = rate / ys["CartPole-v1 vector"][str(n)]
            if training and "vector_error" not in row:  # PPO trains on the native vector env
                row["train_fps"] = {}
                for algo, n_envs in (("ppo", 8), ("sac", 1)):
                    say(f"{key}: {algo} training")
                    try:
                        row["train_fps"][algo] = measure_training(env_id, algo, steps=training_steps,
                                                                  n_envs=n_envs, backend=backend)
                    except (AssertionError, ValueError) as exc:  # e.g. SAC on a MultiDiscrete action space
                        row["train_fps"][algo] = None
                        row.setdefault("train_errors", {})[algo] = str(exc).splitlines()[0]
            row["aims"] = check_aims(row)
            out["envs"][key] = row
    return out


def check_aims(row: dict[str, Any]) -> dict[str, Any]:
    """The speed aims of the row's system, each with the measured ratio and whether it is met."""
    aim = AIMS.get(row.get("system", ""))
    if aim is None or row.get("backend") != "analytic":
        return {}
    res: dict[str, Any] = {}
    if "single_vs_pendulum" in row:
        r = row["single_vs_pendulum"]
        res["single"] = {"aim": aim["single"], "ratio": r, "met": bool(r >= aim["single"])}
    n, target = aim["vector"]
    r = row.get("vector_vs_cartpole", {}).get(str(n))
    if r is not None:
        res["vector"] = {"n": n, "aim": target, "ratio": r, "met": bool(r >= target)}
    return res


def _fmt_rate(x: float | None) -> str:
    if x is None or not np.isfinite(x):
        return "–"
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.0f}"


def to_markdown(res: dict[str, Any]) -> str:
    """The benchmark as Markdown tables (rates in steps/s; ratios to the yardsticks)."""
    ys = res["yardsticks"]
    ns = res["settings"]["ns"]
    lines = ["## Yardsticks (steps/s)", "", "| env | steps/s |", "|---|---|",
             f"| Pendulum-v1 (gym.make) | {_fmt_rate(ys['Pendulum-v1'])} |",
             f"| Reacher-v5 (gym.make, MuJoCo) | {_fmt_rate(ys.get('Reacher-v5'))} |"]
    for n in ns:
        lines.append(f"| CartPole-v1 vector, N = {n} | {_fmt_rate(ys['CartPole-v1 vector'][str(n)])} |")
    lines += ["", "## Single env through gym.make", "",
              "| env [backend] | steps/s | × Pendulum | × Reacher | aim (× Pendulum) |", "|---|---|---|---|---|"]
    for key, row in res["envs"].items():
        if "error" in row:
            lines.append(f"| {key} | {row['error']} | | | |")
            continue
        aim = row.get("aims", {}).get("single")
        aim_s = f"≥ {aim['aim']} {'✓' if aim['met'] else '✗'}" if aim else ""
        lines.append(f"| {key} | {_fmt_rate(row['single'])} | {row['single_vs_pendulum']:.3f} | "
                     f"{row.get('single_vs_reacher', float('nan')):.3f} | {aim_s} |")
    head = " | ".join(f"N = {n}" for n in ns)
    lines += ["", "## Native vector env (env-steps/s, and × CartPole-v1's vector env at the same N)", "",
              f"| env [backend] | {head} | aim |", "|---|" + "---|" * (len(ns) + 1)]
    for key, row in res["envs"].items():
        if "error" in row:
            continue
        cells = []
        for n in ns:
            r = row.get("vector", {}).get(str(n))
            c = row.get("vector_vs_cartpole", {}).get(str(n))
            cells.append("–" if r is None else f"{_fmt_rate(r)} ({c:.3g}×)")
        aim = row.get("aims", {}).get("vector")
        aim_s = f"N = {aim['n']}: ≥ {aim['aim']}× {'✓' if aim['met'] else '✗'}" if aim else ""
        if "vector_error" in row:
            aim_s = row["vector_error"]
        lines.append(f"| {key} | " + " | ".join(cells) + f" | {aim_s} |")
    if any("train_fps" in row for row in res["envs"].values()):
        lines += ["", "## SB3 training throughput (frames/s, 1 torch thread)", "",
                  "| env [backend] | PPO (8 native envs) | SAC (1 env) |", "|---|---|---|"]
        for key, row in res["envs"].items():
            t = row.get("train_fps")
            if t:
                errs = row.get("train_errors", {})
                cells = [_fmt_rate(t[a]) if t[a] is not None else ("– (n/a: " + errs.get(a, "")[:40] + ")")
                         for a in ("ppo", "sac")]
                lines.append(f"| {key} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"


def write(res: dict[str, Any], json_path: str | Path | None, md_path: str | Path | None) -> None:
    """Write the result as JSON and/or Markdown (parent folders are made)."""
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(res, indent=2))
    if md_path:
        Path(md_path).parent.mkdir(parents=True, exist_ok=True)
        Path(md_path).write_text(to_markdown(res))
