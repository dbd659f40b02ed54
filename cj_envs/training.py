"""Training SB3 agents from rl-baselines3-zoo style configs.

``configs/<algo>.yml`` has one entry per env ID, in the zoo's format (``n_timesteps: !!float
1e5``, ``policy``, ``n_envs``, ``normalize``, ``policy_kwargs: "dict(net_arch=[256, 256])"``,
``learning_rate: lin_3e-4``, ``env_wrapper``, ``replay_buffer_class: HerReplayBuffer``, …), so
the same files work with ``python -m rl_zoo3.train --gym-packages cj_envs --conf-file
configs/sac.yml``. Env keyword arguments are not a zoo key: give them to :func:`train`
(``env_kwargs=``, CLI ``--env-kwargs``) as the zoo does on its command line.

:func:`load_hyperparams` reads an entry into a typed :class:`Hyperparams` and rejects unknown
keys (a key that is neither a zoo key nor an argument of the algorithm's constructor). The
strings the zoo evaluates as Python (``policy_kwargs``, ``replay_buffer_kwargs``,
``normalize``) are parsed by a small whitelist evaluator instead of ``eval``.

:func:`train` runs one training job: run directory ``runs/<env>__<algo>__<seed>__<time>``
(cleanrl's naming) with the resolved ``config.yml``, periodic checkpoints, the final
``model.zip`` (and ``vecnormalize.pkl``), and — if the run dies or is interrupted (Ctrl-C,
SIGTERM from ``timeout``, ``docker stop`` or a cluster scheduler) — ``model_interrupted.zip``
with what was learnt so far. Every model file has its VecNormalize statistics beside it:

=============================================  ==================================================
``model.zip``                                  ``vecnormalize.pkl``
``model_interrupted.zip``                      ``vecnormalize_interrupted.pkl``
``checkpoints/model_<N>_steps.zip``            ``checkpoints/model_vecnormalize_<N>_steps.pkl``
=============================================  ==================================================

and, for ``model.zip``, a copy of its statistics at ``<env>/vecnormalize.pkl`` (``<env>`` the ID with
``/`` as ``-``, e.g. ``cj_envs-HelicalReach-v0``), which is where rl_zoo3 looks for them when it
continues a model (``python -m rl_zoo3.train ... -i runs/<run>/model.zip``).
Off-policy algorithms (SAC, TD3, DDPG, DQN) save their replay buffer with every checkpoint
(``checkpoints/model_replay_buffer_<N>_steps.pkl``) and with the interrupted model
(``replay_buffer_interrupted.pkl``). Only the newest checkpoint's buffer is kept (an older one is
deleted once a newer checkpoint is complete), so a run holds at most two buffers on disk, each
the size of the buffer (``buffer_size`` transitions). Every file is written to a temporary file
in the same folder and renamed (``os.replace``), so a run killed during a save leaves the previous
file whole, never a truncated one; a checkpoint's model zip is written last, after its
statistics and buffer.

``train(resume=run_dir)`` (``cj-envs train --resume RUN``) continues a run from its newest
*valid* checkpoint or interrupted model (a zip that does not read back is skipped) with its
VecNormalize statistics, replay buffer and step counter, to the budget the run was started with
(SB3's ``reset_num_timesteps=False``). An on-policy algorithm (PPO, A2C) updates its weights only
after a full rollout, so its checkpoints are taken at rollout boundaries and its interrupted model
counts the steps of the rollouts it trained on: the partial rollout is collected again on resume,
and the resumed run ends at the same step count as an uninterrupted one.

:func:`open_run` reads a run folder — ours, or one rl_zoo3 wrote (``logs/<algo>/<env>_<n>/`` with
``<env>/config.yml``, ``<env>/args.yml``, ``<env>/vecnormalize.pkl`` and ``<env>.zip`` /
``best_model.zip`` / ``rl_model_<N>_steps.zip``) — into a :class:`RunFolder`: algorithm, env, seed,
env kwargs, the model file to load with its statistics and the steps it trained. A run that did not
finish (interrupted, or killed) can be read too, from its newest valid model, with a note saying so.
:func:`load_agent` turns a run folder back into an :class:`cj_envs.evaluation.SB3Agent`, with the
normalization statistics of the model file it loads.

``progress_bar=True`` draws a bar on stderr (steps, steps/s, time left, the mean return and success
rate of the last 100 episodes); the CLI shows it by default when stderr is a terminal.
"""

from __future__ import annotations

import ast
import dataclasses
import datetime as _dt
import importlib
import inspect
import json
import os
import re
import signal
import sys
import threading
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cj_envs.config_files import find_config, load_yaml, resource_path
from cj_envs.registration import env_class

__all__ = [
    "ALGOS",
    "Hyperparams",
    "load_hyperparams",
    "parse_python_literal",
    "make_train_env",
    "train",
    "TrainedRun",
    "TrainingInterrupted",
    "ResumePoint",
    "find_resume_point",
    "vecnormalize_path_for",
    "zoo_env_name",
    "RunFolder",
    "open_run",
    "load_agent",
    "load_run_config",
    "train_time",
    "read_evaluations",
]

#: algorithm name → "module:Class" (imported lazily; stable-baselines3 is the ``train`` extra)
ALGOS: dict[str, str] = {
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "a2c": "stable_baselines3:A2C",
    "dqn": "stable_baselines3:DQN",
    "tqc": "sb3_contrib:TQC",
}

#: zoo keys handled here rather than passed to the algorithm
_ZOO_KEYS = {"n_timesteps", "policy", "n_envs", "normalize", "env_wrapper", "frame_stack",
             "policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs", "noise_type", "noise_std",
             "monitor_kwargs", "callback", "vec_env_wrapper"}
_UNSUPPORTED = {"frame_stack", "callback", "vec_env_wrapper", "monitor_kwargs"}
_SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")

# names the configs may use inside "dict(...)" strings, as the zoo's files do
_NAMES: dict[str, str] = {
    "nn.ReLU": "torch.nn:ReLU", "nn.Tanh": "torch.nn:Tanh", "nn.ELU": "torch.nn:ELU",
    "nn.LeakyReLU": "torch.nn:LeakyReLU", "nn.SiLU": "torch.nn:SiLU", "nn.GELU": "torch.nn:GELU",
    "th.optim.Adam": "torch.optim:Adam", "th.optim.AdamW": "torch.optim:AdamW",
    "HerReplayBuffer": "stable_baselines3:HerReplayBuffer",
}

#: wrappers of a config that shape training only (a curriculum): not applied when a run is evaluated
def _training_only(cls: type) -> bool:
    return bool(getattr(cls, "training_only", False))


def _import(path: str) -> Any:
    module, _, attr = path.partition(":")
    if not attr:
        module, _, attr = path.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except ImportError as exc:
        raise ImportError(
            f"{path!r} needs {exc.name!r}: install the training extra with `pip install cj_envs[train]`"
        ) from exc
    except AttributeError as exc:
        raise ImportError(f"{module!r} has no attribute {attr!r}") from exc


def parse_python_literal(text: Any, *, key: str = "value") -> Any:
    """Evaluate a zoo config string like ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``.

    Only literals, lists/tuples/dicts, ``dict(...)`` calls and the whitelisted names
    (``nn.ReLU``, ``nn.Tanh``, …, ``HerReplayBuffer``) are accepted; anything else raises
    ``ValueError`` naming ``key``.
    """
    if not isinstance(text, str):
        return text
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"config key {key!r}: cannot parse {text!r}: {exc.msg}") from exc

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [ev(e) for e in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Dict):
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values, strict=True)}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
            return {kw.arg: ev(kw.value) for kw in node.keywords}
        name = ast.unparse(node)
        if name in _NAMES:
            return _import(_NAMES[name])
        raise ValueError(f"config key {key!r}: {name!r} is not allowed in {text!r}")

    return ev(tree.body)


@dataclasses.dataclass
class Hyperparams:
    """One config entry, read and checked."""

    algo: str
    env_id: str
    n_timesteps: int
    policy: str = "MlpPolicy"
    n_envs: int = 1
    normalize: bool = False
    normalize_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    env_wrapper: list[tuple[str, dict[str, Any]]] = dataclasses.field(default_factory=list)
    algo_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    raw: dict[str, Any] = dataclasses.field(default_factory=dict)  # the entry as written

    def build_algo_kwargs(self) -> dict[str, Any]:
        """Constructor kwargs for the algorithm: schedules and python strings resolved."""
        from stable_baselines3.common.utils import LinearSchedule

        out = dict(self.algo_kwargs)
        for key in _SCHEDULED:
            v = out.get(key)
            if isinstance(v, str):
                kind, _, value = v.partition("_")
                if kind != "lin":
                    raise ValueError(f"config key {key!r}: unknown schedule {v!r}; use lin_<value>")
                start = float(value)
                out[key] = LinearSchedule(start, 0.0, 1.0)
        for key in ("policy_kwargs", "replay_buffer_kwargs"):
            if key in out:
                out[key] = parse_python_literal(out[key], key=key)
        if "replay_buffer_class" in out:
            out["replay_buffer_class"] = parse_python_literal(out["replay_buffer_class"], key="replay_buffer_class")
        if isinstance(out.get("train_freq"), list):
            out["train_freq"] = tuple(out["train_freq"])
        return out


def _algo_class(algo: str) -> type:
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; known: {', '.join(sorted(ALGOS))}")
    return _import(ALGOS[algo])


def _algo_params(algo: str) -> set[str]:
    cls = _algo_class(algo)
    names = set(inspect.signature(cls.__init__).parameters) - {"self", "env", "policy"}
    return names


def load_hyperparams(algo: str, env_id: str, conf_file: str | Path | None = None) -> Hyperparams:
    """Read the entry of ``env_id`` in ``conf_file`` (default ``configs/<algo>.yml``)."""
    known = _ZOO_KEYS | _algo_params(algo)  # an unknown algorithm fails here, first
    path = find_config(conf_file) if conf_file is not None else resource_path(f"{algo}.yml")
    if path is None:
        raise FileNotFoundError(f"no config file for algorithm {algo!r} (configs/{algo}.yml)")
    data = load_yaml(path)
    if env_id not in data:
        raise KeyError(f"{path} has no entry for {env_id!r}; entries: {', '.join(sorted(map(str, data)))}")
    return _hyperparams_from_entry(algo, env_id, data[env_id], f"{path} [{env_id}]", known)


def _hyperparams_from_entry(
    algo: str, env_id: str, entry: Mapping[str, Any], where: str, known: set[str] | None = None
) -> Hyperparams:
    """A config entry (as in the file, or as a run's ``config.yml`` recorded it) read and checked."""
    if known is None:
        known = _ZOO_KEYS | _algo_params(algo)
    raw = dict(entry)
    entry = dict(entry)
    bad = _UNSUPPORTED & set(entry)
    if bad:
        raise ValueError(f"{where}: keys {sorted(bad)} are not supported by cj_envs' trainer")
    unknown = set(entry) - known
    if unknown:
        raise ValueError(
            f"{where}: unknown keys {sorted(unknown)} for {algo}; env kwargs go to --env-kwargs, "
            "not the config"
        )
    if "n_timesteps" not in entry:
        raise ValueError(f"{where}: n_timesteps is required")
    norm = entry.pop("normalize", False)
    norm_kwargs: dict[str, Any] = {}
    if isinstance(norm, str):
        norm = parse_python_literal(norm, key="normalize")
    if isinstance(norm, dict):
        norm_kwargs, norm = dict(norm), True
    if "gamma" in entry and norm:
        norm_kwargs.setdefault("gamma", entry["gamma"])
    parsed_wrappers = _parse_wrappers(entry.pop("env_wrapper", None), where)
    for noise_key in ("noise_type", "noise_std"):
        entry.pop(noise_key, None)  # handled in build: see _action_noise
    hp = Hyperparams(
        algo=algo,
        env_id=env_id,
        n_timesteps=int(float(entry.pop("n_timesteps"))),
        policy=str(entry.pop("policy", "MlpPolicy")),
        n_envs=int(entry.pop("n_envs", 1)),
        normalize=bool(norm),
        normalize_kwargs=norm_kwargs,
        env_wrapper=parsed_wrappers,
        algo_kwargs=entry,
        raw=raw,
    )
    if hp.n_timesteps < 1 or hp.n_envs < 1:
        raise ValueError(f"{where}: n_timesteps and n_envs must be >= 1")
    return hp


def _parse_wrappers(wrappers: Any, where: str) -> list[tuple[str, dict[str, Any]]]:
    """The zoo's ``env_wrapper`` value (a class path, a {class: kwargs} dict, or a list of them)."""
    if not wrappers:
        return []
    if isinstance(wrappers, (str, dict)):
        wrappers = [wrappers]
    out = []
    for w in wrappers:
        if isinstance(w, str):
            out.append((w, {}))
        elif isinstance(w, dict) and len(w) == 1:
            ((cls_path, kw),) = w.items()
            out.append((cls_path, dict(kw or {})))
        else:
            raise ValueError(f"{where}: env_wrapper entries must be 'module.Class' or {{class: kwargs}}")
    return out


def _wrapper_fn(wrappers: list[tuple[str, dict[str, Any]]]) -> Callable[[Any], Any] | None:
    if not wrappers:
        return None
    classes = [(_import(path), kw) for path, kw in wrappers]

    def wrap(env: Any) -> Any:
        for cls, kw in classes:
            env = cls(env, **kw)
        return env

    return wrap


#: the ``vec_env=`` choices of :func:`make_train_env` / ``cj-envs train --vec-env``
VEC_ENVS = ("auto", "native", "dummy", "subproc")


def resolve_vec_env(vec_env: str, hp: Hyperparams) -> str:
    """The vector env a run uses: ``"auto"`` is the native batched env (:mod:`cj_envs.sb3_vec_env`)
    when the config asks for ``n_envs > 1`` and has no ``env_wrapper`` (a single-env wrapper
    cannot wrap a batched env), else SB3's ``DummyVecEnv``."""
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    if vec_env == "native" and hp.env_wrapper:
        wrappers = ", ".join(path for path, _ in hp.env_wrapper)
        raise ValueError(
            f"vec_env='native' cannot apply the config's env_wrapper ({wrappers}) to a batched env; "
            "use vec_env='dummy' (or 'auto', which picks it)"
        )
    if vec_env == "auto":
        return "native" if hp.n_envs > 1 and not hp.env_wrapper else "dummy"
    return vec_env


def make_train_env(
    env_id: str,
    hp: Hyperparams,
    *,
    seed: int,
    env_kwargs: Mapping[str, Any] | None = None,
    monitor_dir: str | None = None,
    vec_env: str = "auto",
) -> Any:
    """The vectorized training env of a config entry (Monitor, wrappers, VecNormalize).

    ``vec_env``: ``"native"`` (the ID's batched vector env through :class:`~cj_envs.sb3_vec_env.SB3VecEnv`,
    one :class:`VecMonitor`), ``"dummy"`` / ``"subproc"`` (SB3's, one ``Monitor`` per env), or
    ``"auto"`` (see :func:`resolve_vec_env`). Env ``i`` is seeded with ``seed + i`` in every case.
    """
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    import cj_envs  # noqa: F401

    spec = gym.spec(env_id)
    kind = resolve_vec_env(vec_env, hp)
    info_keywords = ("is_success",) if getattr(env_class(env_id), "reports_success", False) else ()
    if kind == "native":
        from cj_envs.sb3_vec_env import make_sb3_vec_env

        venv = make_sb3_vec_env(env_id, hp.n_envs, seed=seed, env_kwargs=env_kwargs)
        if monitor_dir is not None:
            Path(monitor_dir).mkdir(parents=True, exist_ok=True)
        venv = VecMonitor(venv, filename=None if monitor_dir is None else str(Path(monitor_dir) / "vec"),
                          info_keywords=info_keywords)
    else:
        vec_cls = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}[kind]
        venv = make_vec_env(
            lambda **kw: spec.make(**kw),
            n_envs=hp.n_envs,
            seed=seed,
            env_kwargs=dict(env_kwargs or {}),
            monitor_dir=monitor_dir,
            wrapper_class=_wrapper_fn(hp.env_wrapper),
            vec_env_cls=vec_cls,
            vec_env_kwargs={"start_method": "forkserver"} if kind == "subproc" else None,
            monitor_kwargs={"info_keywords": info_keywords} if info_keywords else None,
        )
    if hp.normalize:
        venv = VecNormalize(venv, **hp.normalize_kwargs)
    return venv


@dataclasses.dataclass
class TrainedRun:
    """Where a training run left its files."""

    run_dir: Path
    model_path: Path
    vecnormalize_path: Path | None
    config: dict[str, Any]
    #: the env steps the model trained on: the budget rounded up to whole rollouts (PPO with 4 envs
    #: × 500-step rollouts at a budget of 1000 runs 2000), which the leaderboard records
    num_timesteps: int = 0


def _new_run_dir(log_dir: Path, name: str) -> Path:
    """Create ``log_dir/name`` (``name-1``, ``name-2``, … when runs start in the same second)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    for i in range(1000):
        path = log_dir / (name if i == 0 else f"{name}-{i}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise FileExistsError(f"cannot make a new run directory for {name!r} under {log_dir}")


def _slug(env_id: str) -> str:
    return env_id.replace("/", "_")


class TrainingInterrupted(KeyboardInterrupt):
    """Raised by :func:`train` when SIGINT (Ctrl-C) or SIGTERM stopped a run, after it saved
    ``model_interrupted.zip`` (and its statistics and replay buffer). ``str()`` is one line for
    the command line; :attr:`exit_code` is the shell's convention, 128 + the signal number."""

    def __init__(self, signum: int, run_dir: Path, model_path: Path, num_timesteps: int, total: int) -> None:
        self.signum = int(signum)
        self.run_dir = Path(run_dir)
        self.model_path = Path(model_path)
        self.num_timesteps = int(num_timesteps)
        self.total = int(total)
        super().__init__(
            f"interrupted by {self.signal_name} at step {self.num_timesteps} of {self.total}: saved "
            f"{self.model_path}; continue with `cj-envs train --resume {self.run_dir}`"
        )

    @property
    def signal_name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class _Signalled(KeyboardInterrupt):
    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _StopSignals:
    """While training, SIGINT and SIGTERM raise in the main thread (as Ctrl-C does by default);
    once :meth:`defer` is called (the saves after training), they are only recorded, so a second
    signal cannot cut the interrupted model's own save short. Outside the main thread (where
    Python cannot install handlers) nothing is changed."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._deferred = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.received is None:
            self.received = signum
        if not self._deferred:
            raise _Signalled(signum)

    def defer(self) -> None:
        self._deferred = True

    def __exit__(self, *exc: Any) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` to a temporary file beside ``path``, flushed to disk, then renamed onto
    ``path``: a reader (or a run killed mid-save) sees the old file or the new one, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    try:  # the rename itself, durable (POSIX; a no-op elsewhere)
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


_CHECKPOINT_RE = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


def vecnormalize_path_for(model_path: str | Path) -> Path | None:
    """The VecNormalize statistics saved beside a model file (see the module docstring), or None
    for a file name none of :func:`train`'s model files has."""
    model_path = Path(model_path)
    name = model_path.name
    if name == "model.zip":
        return model_path.with_name("vecnormalize.pkl")
    if name == "model_interrupted.zip":
        return model_path.with_name("vecnormalize_interrupted.pkl")
    m = _CHECKPOINT_RE.match(name)
    if m:
        return model_path.with_name(f"{m['prefix']}_vecnormalize_{m['steps']}_steps.pkl")
    return None


def _replay_buffer_path_for(model_path: Path) -> Path | None:
    if model_path.name == "model_interrupted.zip":
        return model_path.with_name("replay_buffer_interrupted.pkl")
    m = _CHECKPOINT_RE.match(model_path.name)
    if m:
        return model_path.with_name(f"{m['prefix']}_replay_buffer_{m['steps']}_steps.pkl")
    return None


def _zip_steps(path: Path) -> int | None:
    """The step counter of an SB3 model zip, or None when it does not read back whole."""
    try:
        with zipfile.ZipFile(path) as zf:
            if zf.testzip() is not None:
                return None
            data = json.loads(zf.read("data"))
        return int(data["num_timesteps"])
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, TypeError, EOFError):
        return None


def _pickle_reads(path: Path) -> bool:
    import pickle

    try:
        with open(path, "rb") as f:
            pickle.load(f)
        return True
    except Exception:  # any unpickling failure means the file cannot be used
        return False


@dataclasses.dataclass
class ResumePoint:
    """What :func:`find_resume_point` found to continue a run from."""

    model_path: Path
    num_timesteps: int
    vecnormalize_path: Path | None
    replay_buffer_path: Path | None  # None: not saved (on-policy) or lost
    skipped: list[str]  # newer candidates that did not read back, with the reason


def find_resume_point(run_dir: str | Path, *, normalize: bool = False) -> ResumePoint | None:
    """The newest valid model of a run: among its periodic checkpoints and
    ``model_interrupted.zip``, the one with the most steps whose zip reads back whole (and, when
    the run normalizes, whose VecNormalize statistics do too). None when there is none."""
    run_dir = Path(run_dir)
    candidates = sorted((run_dir / "checkpoints").glob("model_*_steps.zip"))
    if (run_dir / "model_interrupted.zip").is_file():
        candidates.append(run_dir / "model_interrupted.zip")
    scored = []
    skipped: list[str] = []
    for path in candidates:
        steps = _zip_steps(path)
        if steps is None:
            skipped.append(f"{path.name} (not a whole model zip)")
            continue
        scored.append((steps, path.stat().st_mtime, path))
    for steps, _, path in sorted(scored, key=lambda t: (t[0], t[1]), reverse=True):
        vn = vecnormalize_path_for(path) if normalize else None
        if vn is not None and not (vn.is_file() and _pickle_reads(vn)):
            skipped.append(f"{path.name} (its {vn.name} is missing or unreadable)")
            continue
        rb = _replay_buffer_path_for(path)
        rb = rb if rb is not None and rb.is_file() else None
        return ResumePoint(path, steps, vn, rb, skipped)
    return None


def _run_normalizes(cfg: Mapping[str, Any]) -> bool:
    norm = dict(cfg.get("hyperparams") or {}).get("normalize", False)
    if isinstance(norm, str):
        norm = parse_python_literal(norm, key="normalize")
    return bool(norm)


def _is_off_policy(model: Any) -> bool:
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    return isinstance(model, OffPolicyAlgorithm)


def _save_checkpoint(model: Any, save_dir: Path, steps: int) -> None:
    """Statistics and replay buffer first, the model zip last: a checkpoint whose zip exists is
    complete. Older replay buffers are deleted once this one is written (the disk bound)."""
    vn = model.get_vec_normalize_env()
    if vn is not None:
        _atomic_write(save_dir / f"model_vecnormalize_{steps}_steps.pkl", lambda t: vn.save(str(t)))
    off_policy = _is_off_policy(model)
    buffer = save_dir / f"model_replay_buffer_{steps}_steps.pkl"
    if off_policy:
        _atomic_write(buffer, model.save_replay_buffer)
    _atomic_write(save_dir / f"model_{steps}_steps.zip", model.save)
    if off_policy:
        for old in save_dir.glob("model_replay_buffer_*_steps.pkl"):
            if old != buffer:
                old.unlink(missing_ok=True)


def _checkpoint_callback(save_dir: Path, every: int, start_steps: int) -> Any:
    """Checkpoints at the first rollout start past each multiple of ``every`` env steps.

    At a rollout start the model is in a whole state: every collected transition is stored and
    trained on (off-policy), the last rollout's update is done (on-policy)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoints(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_save = (start_steps // every + 1) * every
            self.rollout_start_steps = start_steps

        def _on_rollout_start(self) -> None:
            n = int(self.model.num_timesteps)
            self.rollout_start_steps = n
            if n >= self.next_save:
                _save_checkpoint(self.model, save_dir, n)
                self.next_save = (n // every + 1) * every

        def _on_step(self) -> bool:
            return True

    return Checkpoints()


def train(
    algo: str | None = None,
    env_id: str | None = None,
    *,
    seed: int = 0,
    n_timesteps: int | None = None,
    conf_file: str | Path | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    log_dir: str | Path = "runs",
    run_name: str | None = None,
    save_freq: int | None = None,
    vec_env: str = "auto",
    verbose: int = 0,
    progress_bar: bool = False,
    tensorboard: bool = False,
    hyperparams: Mapping[str, Any] | None = None,
    num_threads: int | None = None,
    resume: str | Path | None = None,
    eval_freq: int | None = None,
    eval_episodes: int = 10,
) -> TrainedRun:
    """Train ``algo`` on ``env_id`` from its config entry; see the module docstring.

    ``hyperparams`` override entries of the config (as the zoo's ``--hyperparams``);
    ``save_freq`` (env steps, default n_timesteps/10) spaces the checkpoints. ``vec_env``: see
    :func:`make_train_env` (``"auto"``: the native batched env for ``n_envs > 1``). ``num_threads``
    sets torch's intra-op threads for this process (as the zoo's ``--num-threads``; None leaves
    torch's default). The small MLPs here train fastest on 1 thread, and several runs side by side
    on a few cores slow down badly when each one spawns a thread per core.

    ``resume``: a run directory to continue (see the module docstring). Its ``config.yml`` gives
    the algorithm, env, seed, env kwargs, hyperparameters, vector env and budget; ``algo`` and
    ``env_id`` may be given only if they match, and ``n_timesteps``, ``conf_file``, ``env_kwargs``
    and ``hyperparams`` not at all; ``save_freq`` defaults to the run's. The resumed envs are
    seeded with ``seed`` + the steps already done, so they do not replay the first episodes.

    ``eval_freq`` (env steps; None: none) evaluates the policy every so many steps on
    ``eval_episodes`` episodes of the env's protocol task (deterministic actions, the training
    wrappers less a curriculum, seeds from the protocol's seed + 100 000 so the final evaluation's
    episodes stay unseen) and appends a line per evaluation to ``<run>/evaluations.jsonl``
    (``num_timesteps``, ``wall_s`` since the run started, the metrics' means): the learning curve
    the leaderboard's HTML page draws. ``<run>/train_time.json`` records the steps and the wall
    time (s) of the training, summed over resumes.

    SIGINT and SIGTERM stop the run with :class:`TrainingInterrupted` after
    ``model_interrupted.zip`` is saved; any other error saves it too and is re-raised.
    """
    import gymnasium as gym
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    import cj_envs

    point = None
    if resume is not None:
        run_dir = Path(resume)
        cfg = load_run_config(run_dir)
        given = {"n_timesteps": n_timesteps, "conf_file": conf_file, "env_kwargs": env_kwargs,
                 "hyperparams": hyperparams, "run_name": run_name}
        bad = sorted(k for k, v in given.items() if v)
        if bad:
            raise ValueError(f"a resumed run keeps the settings of {run_dir / 'config.yml'}; do not pass {bad}")
        for name, value in (("algo", algo), ("env_id", env_id)):
            if value is not None and value != cfg[name]:
                raise ValueError(f"{run_dir} is a run of {name} {cfg[name]!r}, not {value!r}")
        algo, env_id, seed = cfg["algo"], cfg["env_id"], int(cfg["seed"])
        total = int(cfg["n_timesteps"])
        env_kwargs = dict(cfg.get("env_kwargs") or {})
        gym.spec(env_id)
        hp = _hyperparams_from_entry(algo, env_id, cfg.get("hyperparams") or {}, str(run_dir / "config.yml"))
        vec_kind = cfg.get("vec_env") or resolve_vec_env(vec_env, hp)
        if (run_dir / "model.zip").is_file():
            raise ValueError(f"{run_dir} is complete ({run_dir / 'model.zip'} exists): nothing to resume")
        point = find_resume_point(run_dir, normalize=hp.normalize)
        if point is None:
            raise FileNotFoundError(f"{run_dir} has no valid checkpoint or interrupted model to resume from")
        config = cfg
    else:
        if algo is None or env_id is None:
            raise ValueError("train needs algo and env_id (or resume=<run dir>)")
        gym.spec(env_id)  # fails early with gymnasium's message for an unknown ID
        hp = load_hyperparams(algo, env_id, conf_file)
        if hyperparams:
            unknown = set(hyperparams) - (_ZOO_KEYS | _algo_params(algo))
            if unknown:
                raise ValueError(f"unknown hyperparameter overrides {sorted(unknown)} for {algo}")
            for k, v in hyperparams.items():
                if k == "n_timesteps":
                    hp.n_timesteps = int(v)
                elif k == "n_envs":
                    hp.n_envs = int(v)
                elif k == "policy":
                    hp.policy = str(v)
                else:
                    hp.algo_kwargs[k] = v
        total = int(n_timesteps) if n_timesteps is not None else hp.n_timesteps
        if total < 1:
            raise ValueError(f"n_timesteps must be >= 1, got {total}")
        vec_kind = resolve_vec_env(vec_env, hp)  # before the run dir exists: a bad choice leaves nothing behind
    if eval_freq is not None and (isinstance(eval_freq, bool) or int(eval_freq) != eval_freq or eval_freq < 1):
        raise ValueError(f"eval_freq must be an int >= 1 (env steps) or None, got {eval_freq!r}")
    if isinstance(eval_episodes, bool) or int(eval_episodes) != eval_episodes or eval_episodes < 1:
        raise ValueError(f"eval_episodes must be an int >= 1, got {eval_episodes!r}")
    if save_freq is not None and (int(save_freq) != save_freq or save_freq < 1):
        raise ValueError(f"save_freq must be an int >= 1 (env steps) or None, got {save_freq!r}")
    if num_threads is not None:
        if int(num_threads) != num_threads or num_threads < 1:
            raise ValueError(f"num_threads must be an int >= 1 (or None), got {num_threads!r}")
        import torch

        torch.set_num_threads(int(num_threads))
    cls = _algo_class(algo)
    start = point.num_timesteps if point is not None else 0
    if point is None:
        env_kwargs = dict(env_kwargs or {})
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        run_dir = _new_run_dir(Path(log_dir), run_name or f"{_slug(env_id)}__{algo}__{seed}__{stamp}")
        config = {
            "algo": algo, "env_id": env_id, "seed": int(seed), "n_timesteps": total, "env_kwargs": env_kwargs,
            "hyperparams": hp.raw | dict(hyperparams or {}),
            "conf_file": str(find_config(conf_file) if conf_file is not None else f"configs/{algo}.yml"),
            "cj_envs_version": cj_envs.__version__, "created": stamp, "vec_env": vec_kind,
            "save_freq": int(save_freq or max(total // 10, 1)),
        }
        import yaml

        (run_dir / "config.yml").write_text(yaml.safe_dump(_jsonable(config), sort_keys=False))
        monitor_dir = run_dir / "monitor"
    else:
        monitor_dir = run_dir / "monitor" / f"resumed_at_{start}"  # the first run's files stay as they are

    set_random_seed(seed + start)
    if point is None:
        venv = make_train_env(env_id, hp, seed=seed, env_kwargs=env_kwargs, monitor_dir=str(monitor_dir),
                              vec_env=vec_kind)
        kwargs = hp.build_algo_kwargs()
        kwargs.update(_action_noise(hp, venv))
        model = cls(hp.policy, venv, seed=seed, verbose=verbose, device="cpu",
                    tensorboard_log=str(run_dir / "tb") if tensorboard else None, **kwargs)
    else:
        venv = make_train_env(env_id, dataclasses.replace(hp, normalize=False), seed=seed + start,
                              env_kwargs=env_kwargs, monitor_dir=str(monitor_dir), vec_env=vec_kind)
        if point.vecnormalize_path is not None:
            venv = VecNormalize.load(str(point.vecnormalize_path), venv)
            venv.training = True
        model = cls.load(point.model_path, env=venv, device="cpu", verbose=verbose,
                         tensorboard_log=str(run_dir / "tb") if tensorboard else None)
        model._last_obs = None  # the saved last observation is of the old envs: reset the new ones
        if _is_off_policy(model):
            if point.replay_buffer_path is not None:
                model.load_replay_buffer(point.replay_buffer_path)
            else:
                print(f"cj_envs.train: {point.model_path.name} has no replay buffer beside it; "
                      "resuming with an empty one", file=sys.stderr)
        with open(run_dir / "resumes.jsonl", "a") as f:
            f.write(json.dumps({"at": _dt.datetime.now().isoformat(timespec="seconds"),
                                "from": str(point.model_path.relative_to(run_dir)), "num_timesteps": start,
                                "replay_buffer": point.replay_buffer_path is not None,
                                "skipped": point.skipped}) + "\n")
    if not tensorboard:  # SB3's own logger would leave an empty tempdir/SB3-<time> folder per run
        from stable_baselines3.common.logger import configure

        model.set_logger(configure(str(run_dir), ["stdout"] if verbose else []))
    every = int(save_freq or config.get("save_freq") or max(total // 10, 1))
    ckpt = _checkpoint_callback(run_dir / "checkpoints", every, start)
    vecnorm_path = run_dir / "vecnormalize.pkl" if hp.normalize else None
    model_path = run_dir / "model.zip"
    bar = _progress_bar(algo, total) if progress_bar and total > start else None
    callbacks = [ckpt] + ([bar] if bar else [])
    if eval_freq is not None:
        callbacks.append(_eval_callback(run_dir, env_id, env_kwargs, hp, int(eval_freq), int(eval_episodes), start))
    import time

    t0 = time.monotonic()
    with _StopSignals() as stop:
        try:
            try:
                if total > start:
                    model.learn(total_timesteps=total - start, callback=callbacks,
                                reset_num_timesteps=point is None)
            except BaseException as exc:
                stop.defer()
                if not _is_off_policy(model):  # the partial rollout was never trained on: redone on resume
                    model.num_timesteps = min(int(model.num_timesteps), int(ckpt.rollout_start_steps))
                saved = _save_interrupted(model, run_dir)
                if isinstance(exc, KeyboardInterrupt):
                    signum = exc.signum if isinstance(exc, _Signalled) else int(signal.SIGINT)
                    raise TrainingInterrupted(signum, run_dir, saved, model.num_timesteps, total) from exc
                exc.add_note(f"cj_envs.train: saved {saved} at step {model.num_timesteps} of {total}; "
                             f"continue with `cj-envs train --resume {run_dir}`")
                raise
            stop.defer()  # the run is complete: a signal now must not cut its final save short
            if vecnorm_path is not None:
                vn = model.get_vec_normalize_env()
                _atomic_write(vecnorm_path, lambda t: vn.save(str(t)))
                # where rl_zoo3's `-i runs/<run>/model.zip` looks for the statistics of that model
                _atomic_write(run_dir / zoo_env_name(env_id) / "vecnormalize.pkl", lambda t: vn.save(str(t)))
            _atomic_write(model_path, model.save)
        finally:
            _add_train_time(run_dir, int(model.num_timesteps), time.monotonic() - t0)
            if bar is not None:
                bar.close()
            venv.close()
    return TrainedRun(run_dir=run_dir, model_path=model_path, vecnormalize_path=vecnorm_path, config=config,
                      num_timesteps=int(model.num_timesteps))


def train_time(run_dir: str | Path) -> dict[str, float] | None:
    """``{"num_timesteps": …, "wall_s": …}`` of a run's training (all its resumes), or None when
    it has no ``train_time.json`` (a run of an older cj_envs, or rl_zoo3's)."""
    path = Path(run_dir) / "train_time.json"
    try:
        data = json.loads(path.read_text())
        return {"num_timesteps": int(data["num_timesteps"]), "wall_s": float(data["wall_s"])}
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _add_train_time(run_dir: Path, num_timesteps: int, wall_s: float) -> None:
    before = train_time(run_dir) or {"wall_s": 0.0}
    blob = {"num_timesteps": num_timesteps, "wall_s": round(before["wall_s"] + wall_s, 3)}
    try:
        _atomic_write(run_dir / "train_time.json", lambda t: t.write_text(json.dumps(blob) + "\n"))
    except OSError:  # the record of the time must not hide the run's own outcome
        pass


def read_evaluations(run_dir: str | Path) -> list[dict[str, float]]:
    """The lines of a run's ``evaluations.jsonl`` (see :func:`train`'s ``eval_freq``), in step
    order; an empty list when it has none. A line that does not parse (a run killed while
    writing it) is skipped."""
    path = Path(run_dir) / "evaluations.jsonl"
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            d = json.loads(line)
            if isinstance(d, dict) and "num_timesteps" in d:
                out.append(d)
        except ValueError:
            continue
    return sorted(out, key=lambda d: d["num_timesteps"])


def _eval_callback(run_dir: Path, env_id: str, env_kwargs: Mapping[str, Any] | None, hp: Hyperparams,
                   every: int, episodes: int, start_steps: int) -> Any:
    """Evaluate the current policy every ``every`` env steps into ``<run>/evaluations.jsonl``."""
    import time

    from stable_baselines3.common.callbacks import BaseCallback

    from cj_envs.evaluation import SB3Agent, _protocol_of, evaluate

    wrappers = [(p, kw) for p, kw in hp.env_wrapper if not _training_only(_import(p))]
    kwargs = {k: v for k, v in dict(env_kwargs or {}).items() if k != "randomization"}
    protocol = _protocol_of(env_id)
    before = train_time(run_dir) or {"wall_s": 0.0}

    class Evaluations(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_eval = (start_steps // every + 1) * every
            self._t0 = time.monotonic()

        def _on_step(self) -> bool:
            n = int(self.model.num_timesteps)
            if n < self.next_eval:
                return True
            self.next_eval = (n // every + 1) * every
            agent = SB3Agent(self.model, obs_normalizer=self.model.get_vec_normalize_env(), deterministic=True,
                             name=hp.algo, env_wrapper=_wrapper_fn(wrappers))
            result = evaluate(env_id, agent, n_episodes=episodes, seed=protocol.seed + 100_000, env_kwargs=kwargs)
            line = {"num_timesteps": n, "wall_s": round(before["wall_s"] + time.monotonic() - self._t0, 2),
                    **{k: v for k, v in result.summary.items() if not k.endswith(("_median", "_iqm"))}}
            with open(run_dir / "evaluations.jsonl", "a") as f:
                f.write(json.dumps(line) + "\n")
            return True

    return Evaluations()


def _k(n: float) -> str:
    return f"{n / 1e6:.3g}M" if n >= 1e6 else f"{n / 1e3:.3g}k" if n >= 1e3 else f"{n:.0f}"


def _progress_bar(label: str, total: int) -> Any:
    """A callback drawing a progress bar on stderr (rich, part of the ``train`` extra): steps,
    steps/s, elapsed and remaining time, the mean return (and success rate, where the env reports
    one) of the last 100 episodes. None, with a note, when rich is not installed."""
    import time

    try:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    except ImportError:
        print("cj_envs.train: no progress bar (it needs rich: pip install cj_envs[train])", file=sys.stderr)
        return None
    from stable_baselines3.common.callbacks import BaseCallback

    class ProgressBar(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self._progress: Any = None
            self._last = 0.0

        def _on_training_start(self) -> None:
            self._start_steps = int(self.model.num_timesteps)
            self._t0 = time.monotonic()
            self._progress = Progress(
                TextColumn("{task.description}"), BarColumn(bar_width=16), TextColumn("{task.fields[steps]}"),
                TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[stats]}"),
                console=Console(stderr=True), refresh_per_second=4,
            )
            self._task = self._progress.add_task(label, total=total, completed=self._start_steps,
                                                 steps=self._steps_text(), stats="")
            self._progress.start()

        def _steps_text(self) -> str:
            n = int(self.model.num_timesteps)
            rate = (n - self._start_steps) / max(time.monotonic() - self._t0, 1e-9)
            return f"{_k(n)}/{_k(total)} steps {_k(rate)}/s"

        def _stats_text(self) -> str:
            """Of the last 100 training episodes (the exploring policy, so below what evaluation finds)."""
            episodes = list(self.model.ep_info_buffer or ())
            if not episodes:
                return ""
            text = f"return {sum(e['r'] for e in episodes) / len(episodes):.3g}"
            success = list(getattr(self.model, "ep_success_buffer", None) or ())
            if success:
                text += f", success {100 * sum(success) / len(success):.0f} %"
            return text

        def _on_step(self) -> bool:
            now = time.monotonic()
            if now - self._last >= 0.25:  # text formatting is not free; the bar refreshes at 4 Hz anyway
                self._last = now
                self._progress.update(self._task, completed=int(self.model.num_timesteps), steps=self._steps_text(),
                                      stats=self._stats_text())
            return True

        def _on_training_end(self) -> None:
            self.close()

        def close(self) -> None:
            if self._progress is not None:
                self._progress.update(self._task, completed=int(self.model.num_timesteps),
                                      steps=self._steps_text(), stats=self._stats_text())
                self._progress.stop()
                self._progress = None

    return ProgressBar()


def _save_interrupted(model: Any, run_dir: Path) -> Path:
    """``model_interrupted.zip`` with its statistics and (off-policy) replay buffer, the zip last."""
    vn = model.get_vec_normalize_env()
    if vn is not None:
        _atomic_write(run_dir / "vecnormalize_interrupted.pkl", lambda t: vn.save(str(t)))
    if _is_off_policy(model):
        _atomic_write(run_dir / "replay_buffer_interrupted.pkl", model.save_replay_buffer)
    path = run_dir / "model_interrupted.zip"
    _atomic_write(path, model.save)
    return path


def _action_noise(hp: Hyperparams, venv: Any) -> dict[str, Any]:
    kind = hp.raw.get("noise_type")
    if kind is None:
        return {}
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    n = venv.action_space.shape[0]
    sigma = float(hp.raw.get("noise_std", 0.1)) * np.ones(n)
    if kind == "normal":
        return {"action_noise": NormalActionNoise(np.zeros(n), sigma)}
    if kind == "ornstein-uhlenbeck":
        return {"action_noise": OrnsteinUhlenbeckActionNoise(np.zeros(n), sigma)}
    raise ValueError(f"unknown noise_type {kind!r}; use 'normal' or 'ornstein-uhlenbeck'")


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x, default=str))


def load_run_config(run_dir: str | Path) -> dict[str, Any]:
    """The ``config.yml`` a training run of cj_envs wrote."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise FileNotFoundError(f"no such run folder: {run_dir}")
    path = run_dir / "config.yml"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a training run directory (no config.yml)")
    return load_yaml(path)


def zoo_env_name(env_id: str) -> str:
    """The folder name rl_zoo3 gives an env ID (``cj_envs/HelicalReach-v0`` → ``cj_envs-HelicalReach-v0``)."""
    return env_id.replace("/", "-")


@dataclasses.dataclass
class RunFolder:
    """A training run on disk (cj_envs' layout or rl_zoo3's), read by :func:`open_run`."""

    path: Path
    layout: str  # "cj_envs" or "rl_zoo3"
    algo: str
    env_id: str
    seed: int | None
    env_kwargs: dict[str, Any]
    hyperparams: dict[str, Any]  # the config entry the run was trained with, as it recorded it
    n_timesteps: int | None  # the budget it was started with
    model_path: Path  # the model file chosen
    num_timesteps: int | None  # the env steps that model trained on (from its zip)
    vecnormalize_path: Path | None  # its observation statistics, when the run normalized
    config: dict[str, Any]  # what a leaderboard row stores as the run's configuration
    note: str | None = None  # set when the model is not the run's final one (an interrupted run, …)

    @property
    def normalizes(self) -> bool:
        return _run_normalizes({"hyperparams": self.hyperparams})


def _find_zoo_params_dir(path: Path) -> Path | None:
    """The ``<env>/`` folder (with ``args.yml`` and ``config.yml``) of an rl_zoo3 run folder."""
    hits = [d for d in sorted(path.iterdir()) if d.is_dir() and (d / "args.yml").is_file()
            and (d / "config.yml").is_file()]
    return hits[0] if len(hits) == 1 else None


def _run_folders_below(path: Path) -> list[Path]:
    """Run folders one or two levels below ``path`` (for a hint when ``path`` holds runs)."""
    out = []
    for d in sorted(path.glob("*")) + sorted(path.glob("*/*")):
        if d.is_dir() and ((d / "config.yml").is_file() or _find_zoo_params_dir(d) is not None):
            out.append(d)
    return out


def open_run(path: str | Path, *, model_file: str | Path | None = None, allow_incomplete: bool = False) -> RunFolder:
    """Read a training run folder: cj_envs' (``config.yml``, ``model.zip``, …) or rl_zoo3's
    (``logs/<algo>/<env>_<n>/``); ``path`` may also be a model zip inside one.

    The model is ``model_file`` (relative to the run folder, or absolute) when given, else the
    run's final model (``model.zip``; rl_zoo3: ``<env>.zip``). With ``allow_incomplete`` a run
    without one is read from its newest valid model instead — ``model_interrupted.zip`` or a
    checkpoint (rl_zoo3: ``best_model.zip``, then its newest ``rl_model_<N>_steps.zip``) — and
    :attr:`RunFolder.note` says so in one line; without it, ``FileNotFoundError`` names what there is.
    """
    path = Path(path).expanduser()
    if not path.exists():
        raise FileNotFoundError(f"no such run folder: {path}")
    if path.is_file():
        if model_file is not None:
            raise ValueError(f"{path} is a file: give a run folder with model_file, or the model file alone")
        model_file = path.resolve()
        candidates = [path.parent, path.parent.parent]
        run_dir = next((d for d in candidates if (d / "config.yml").is_file() or _find_zoo_params_dir(d)), None)
        if run_dir is None:
            raise FileNotFoundError(f"{path} is not inside a training run folder (cj_envs' or rl_zoo3's)")
    else:
        run_dir = path
    if (run_dir / "config.yml").is_file():
        return _open_cj_run(run_dir, model_file, allow_incomplete)
    params_dir = _find_zoo_params_dir(run_dir)
    if params_dir is not None:
        return _open_zoo_run(run_dir, params_dir, model_file, allow_incomplete)
    below = _run_folders_below(run_dir)
    hint = (f"; it holds run folders, e.g. {below[0]}" + (f" (and {len(below) - 1} more)" if len(below) > 1 else "")
            if below else "")
    raise FileNotFoundError(
        f"{run_dir} is not a training run folder: no config.yml (cj_envs) and no <env>/config.yml with "
        f"args.yml (rl_zoo3){hint}"
    )


def _model_file(run_dir: Path, model_file: str | Path) -> Path:
    p = Path(model_file)
    p = p if p.is_absolute() else run_dir / p
    if not p.is_file():
        raise FileNotFoundError(f"no model at {p}")
    return p


def _open_cj_run(run_dir: Path, model_file: str | Path | None, allow_incomplete: bool) -> RunFolder:
    cfg = load_run_config(run_dir)
    for key in ("algo", "env_id"):
        if key not in cfg:
            raise ValueError(f"{run_dir / 'config.yml'} is not a cj_envs run config (no {key!r})")
    hyperparams = dict(cfg.get("hyperparams") or {})
    note = None
    if model_file is not None:
        model = _model_file(run_dir, model_file)
    elif (run_dir / "model.zip").is_file():
        model = run_dir / "model.zip"
    else:
        point = find_resume_point(run_dir, normalize=_run_normalizes(cfg))
        if point is None or not allow_incomplete:
            interrupted = run_dir / "model_interrupted.zip"
            hint = (f"; an interrupted run left {interrupted.name}" if interrupted.is_file()
                    else f"; its newest valid model is {point.model_path.relative_to(run_dir)}" if point is not None
                    else "")
            raise FileNotFoundError(f"no model at {run_dir / 'model.zip'}{hint}")
        model = point.model_path
        how = "was interrupted" if model.name == "model_interrupted.zip" else "did not finish"
        note = (f"{run_dir} {how} (step {point.num_timesteps} of {cfg.get('n_timesteps', '?')}): "
                f"evaluating {model.relative_to(run_dir)}")
    vn = vecnormalize_path_for(model)
    return RunFolder(
        path=run_dir, layout="cj_envs", algo=str(cfg["algo"]), env_id=str(cfg["env_id"]),
        seed=None if cfg.get("seed") is None else int(cfg["seed"]), env_kwargs=dict(cfg.get("env_kwargs") or {}),
        hyperparams=hyperparams, n_timesteps=cfg.get("n_timesteps"), model_path=model,
        num_timesteps=_zip_steps(model), vecnormalize_path=vn if vn is not None and vn.is_file() else None,
        config=cfg, note=note,
    )


def _open_zoo_run(run_dir: Path, params_dir: Path, model_file: str | Path | None, allow_incomplete: bool) -> RunFolder:
    args = load_yaml(params_dir / "args.yml")
    hyperparams = load_yaml(params_dir / "config.yml")
    if not isinstance(args, dict) or not isinstance(hyperparams, dict) or "algo" not in args or "env" not in args:
        raise ValueError(f"{params_dir} does not hold the args.yml and config.yml rl_zoo3 writes")
    algo, env_id = str(args["algo"]), str(args["env"])
    if algo not in ALGOS:
        raise ValueError(f"{run_dir} is an rl_zoo3 run of {algo!r}, which cj_envs cannot load; "
                         f"it loads {', '.join(sorted(ALGOS))}")
    env_name = zoo_env_name(env_id)
    # as rl_zoo3's enjoy: env kwargs of the config entry, replaced by the command line's when given
    env_kwargs = dict(hyperparams.pop("env_kwargs", None) or {})
    if args.get("env_kwargs") is not None:
        env_kwargs = dict(args["env_kwargs"])
    if hyperparams.get("frame_stack"):
        raise ValueError(f"{run_dir} was trained with frame_stack, which cj_envs' evaluation does not apply")
    budget = int(float(args["n_timesteps"])) if int(float(args.get("n_timesteps") or -1)) > 0 else (
        int(float(hyperparams["n_timesteps"])) if "n_timesteps" in hyperparams else None)
    note = None
    if model_file is not None:
        model = _model_file(run_dir, model_file)
    elif (run_dir / f"{env_name}.zip").is_file():
        model = run_dir / f"{env_name}.zip"
    else:
        found = [p for p in [run_dir / "best_model.zip", *sorted(
            run_dir.glob("rl_model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[-2]), reverse=True)]
            if p.is_file() and _zip_steps(p) is not None]
        if not found or not allow_incomplete:
            hint = f"; it has {found[0].name}" if found else ""
            raise FileNotFoundError(f"no final model {run_dir / (env_name + '.zip')}{hint}")
        model = found[0]
        note = f"{run_dir} has no final model {env_name}.zip (did the run finish?): evaluating {model.name}"
    vn = params_dir / "vecnormalize.pkl"
    config = {"source": "rl_zoo3", "algo": algo, "env_id": env_id, "seed": args.get("seed"),
              "n_timesteps": budget, "env_kwargs": env_kwargs, "hyperparams": hyperparams,
              "conf_file": args.get("conf_file")}
    return RunFolder(
        path=run_dir, layout="rl_zoo3", algo=algo, env_id=env_id,
        seed=None if args.get("seed") is None else int(args["seed"]), env_kwargs=env_kwargs,
        hyperparams=hyperparams, n_timesteps=budget, model_path=model, num_timesteps=_zip_steps(model),
        vecnormalize_path=vn if vn.is_file() else None, config=config, note=note,
    )


def load_agent(run_dir: str | Path, *, deterministic: bool = True, model_file: str | Path | None = None,
               allow_incomplete: bool = False) -> Any:
    """An :class:`~cj_envs.evaluation.SB3Agent` from a run folder (cj_envs' or rl_zoo3's, see
    :func:`open_run`, which ``model_file`` and ``allow_incomplete`` go to) or a :class:`RunFolder`.

    ``model_file``: ``model.zip`` by default, or ``model_interrupted.zip``, or a periodic
    checkpoint ``checkpoints/model_<N>_steps.zip``; the observation normalizer is the VecNormalize
    statistics saved beside that file (see the module docstring; rl_zoo3: ``<env>/vecnormalize.pkl``).
    A run that normalized but whose model file has no statistics beside it raises
    ``FileNotFoundError`` rather than evaluate its policy on raw observations.
    """
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import cj_envs  # noqa: F401
    from cj_envs.evaluation import SB3Agent

    run = run_dir if isinstance(run_dir, RunFolder) else open_run(
        run_dir, model_file=model_file, allow_incomplete=allow_incomplete)
    dummy = DummyVecEnv([lambda: gym.make(run.env_id, **run.env_kwargs)])
    # SB3 cannot set up a HerReplayBuffer without an env, even to predict: give it one
    her = "HerReplayBuffer" in str(run.hyperparams.get("replay_buffer_class", ""))
    model = _algo_class(run.algo).load(run.model_path, device="cpu", **({"env": dummy} if her else {}))
    normalizer = None
    if run.vecnormalize_path is not None:
        normalizer = VecNormalize.load(str(run.vecnormalize_path), dummy)
        normalizer.training = False
        normalizer.norm_reward = False
    elif run.normalizes:
        vn = vecnormalize_path_for(run.model_path) if run.layout == "cj_envs" else None
        expected = (vn.name if vn is not None else "vecnormalize.pkl-style statistics (unknown file name)"
                    ) if run.layout == "cj_envs" else f"{zoo_env_name(run.env_id)}/vecnormalize.pkl"
        raise FileNotFoundError(
            f"{run.path} was trained on normalized observations, but {run.model_path.name} has no statistics "
            f"beside it (expected {expected}); its policy cannot be evaluated on raw observations"
        )
    # the wrappers the policy was trained under are part of the policy (e.g. a residual action)
    from cj_envs.wrappers import ResidualAction

    wrappers = [(path, kw) for path, kw in _parse_wrappers(run.hyperparams.get("env_wrapper"), str(run.path))
                if not _training_only(_import(path))]  # a curriculum is not part of the policy
    # by class, not by name: a path may be "module.Class" or "module:Class", or a subclass
    residual = any(issubclass(_import(path), ResidualAction) for path, _ in wrappers)
    return SB3Agent(model, obs_normalizer=normalizer, deterministic=deterministic,
                    name=f"{run.algo}-residual" if residual else run.algo, env_wrapper=_wrapper_fn(wrappers))
