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
(cleanrl's naming) with the resolved ``config.yml``, periodic checkpoints (model and
VecNormalize statistics), the final ``model.zip``, and — if the run dies or is interrupted —
``model_interrupted.zip`` with what was learnt so far. :func:`load_agent` turns a run directory
back into an :class:`cj_envs.evaluation.SB3Agent`.
"""

from __future__ import annotations

import ast
import dataclasses
import datetime as _dt
import importlib
import inspect
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cj_envs.config_files import load_yaml, resource_path
from cj_envs.registration import env_class

__all__ = [
    "ALGOS",
    "Hyperparams",
    "load_hyperparams",
    "parse_python_literal",
    "make_train_env",
    "train",
    "TrainedRun",
    "load_agent",
    "load_run_config",
]

#: algorithm name → "module:Class" (imported lazily; stable-baselines3 is the ``train`` extra)
ALGOS: dict[str, str] = {
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "a2c": "stable_baselines3:A2C",
    "dqn": "stable_baselines3:DQN",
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
    path = Path(conf_file) if conf_file is not None else resource_path(f"{algo}.yml")
    if path is None:
        raise FileNotFoundError(f"no config file for algorithm {algo!r} (configs/{algo}.yml)")
    data = load_yaml(path)
    if env_id not in data:
        raise KeyError(f"{path} has no entry for {env_id!r}; entries: {', '.join(sorted(map(str, data)))}")
    entry = dict(data[env_id])
    bad = _UNSUPPORTED & set(entry)
    if bad:
        raise ValueError(f"{path} [{env_id}]: keys {sorted(bad)} are not supported by cj_envs' trainer")
    unknown = set(entry) - known
    if unknown:
        raise ValueError(
            f"{path} [{env_id}]: unknown keys {sorted(unknown)} for {algo}; env kwargs go to --env-kwargs, "
            "not the config"
        )
    if "n_timesteps" not in entry:
        raise ValueError(f"{path} [{env_id}]: n_timesteps is required")
    norm = entry.pop("normalize", False)
    norm_kwargs: dict[str, Any] = {}
    if isinstance(norm, str):
        norm = parse_python_literal(norm, key="normalize")
    if isinstance(norm, dict):
        norm_kwargs, norm = dict(norm), True
    if "gamma" in entry and norm:
        norm_kwargs.setdefault("gamma", entry["gamma"])
    parsed_wrappers = _parse_wrappers(entry.pop("env_wrapper", None), f"{path} [{env_id}]")
    for noise_key in ("noise_type", "noise_std"):
        entry.pop(noise_key, None)  # handled in build: see _action_noise
    raw = dict(data[env_id])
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
        raise ValueError(f"{path} [{env_id}]: n_timesteps and n_envs must be >= 1")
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


def train(
    algo: str,
    env_id: str,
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
) -> TrainedRun:
    """Train ``algo`` on ``env_id`` from its config entry; see the module docstring.

    ``hyperparams`` override entries of the config (as the zoo's ``--hyperparams``);
    ``save_freq`` (env steps, default n_timesteps/10) spaces the checkpoints. ``vec_env``: see
    :func:`make_train_env` (``"auto"``: the native batched env for ``n_envs > 1``). ``num_threads``
    sets torch's intra-op threads for this process (as the zoo's ``--num-threads``; None leaves
    torch's default). The small MLPs here train fastest on 1 thread, and several runs side by side
    on a few cores slow down badly when each one spawns a thread per core.
    """
    import gymnasium as gym
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.utils import set_random_seed

    import cj_envs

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
    if num_threads is not None:
        if int(num_threads) != num_threads or num_threads < 1:
            raise ValueError(f"num_threads must be an int >= 1 (or None), got {num_threads!r}")
        import torch

        torch.set_num_threads(int(num_threads))
    vec_kind = resolve_vec_env(vec_env, hp)  # before the run dir exists: a bad choice leaves nothing behind
    env_kwargs = dict(env_kwargs or {})
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = _new_run_dir(Path(log_dir), run_name or f"{_slug(env_id)}__{algo}__{seed}__{stamp}")
    config = {
        "algo": algo, "env_id": env_id, "seed": int(seed), "n_timesteps": total, "env_kwargs": env_kwargs,
        "hyperparams": hp.raw | dict(hyperparams or {}), "conf_file": str(conf_file or f"configs/{algo}.yml"),
        "cj_envs_version": cj_envs.__version__, "created": stamp, "vec_env": vec_kind,
    }
    import yaml

    (run_dir / "config.yml").write_text(yaml.safe_dump(_jsonable(config), sort_keys=False))

    set_random_seed(seed)
    venv = make_train_env(env_id, hp, seed=seed, env_kwargs=env_kwargs, monitor_dir=str(run_dir / "monitor"),
                          vec_env=vec_kind)
    cls = _algo_class(algo)
    kwargs = hp.build_algo_kwargs()
    kwargs.update(_action_noise(hp, venv))
    model = cls(hp.policy, venv, seed=seed, verbose=verbose, device="cpu",
                tensorboard_log=str(run_dir / "tb") if tensorboard else None, **kwargs)
    every = max((save_freq or max(total // 10, 1)) // hp.n_envs, 1)
    ckpt = CheckpointCallback(save_freq=every, save_path=str(run_dir / "checkpoints"), name_prefix="model",
                              save_vecnormalize=hp.normalize)
    vecnorm_path = run_dir / "vecnormalize.pkl" if hp.normalize else None
    try:
        model.learn(total_timesteps=total, callback=ckpt, progress_bar=progress_bar)
    except BaseException:
        model.save(run_dir / "model_interrupted.zip")
        if vecnorm_path is not None:
            model.get_vec_normalize_env().save(str(run_dir / "vecnormalize_interrupted.pkl"))
        raise
    finally:
        venv.close()
    model_path = run_dir / "model.zip"
    model.save(model_path)
    if vecnorm_path is not None:
        model.get_vec_normalize_env().save(str(vecnorm_path))
    return TrainedRun(run_dir=run_dir, model_path=model_path, vecnormalize_path=vecnorm_path, config=config)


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
    """The ``config.yml`` a training run wrote."""
    path = Path(run_dir) / "config.yml"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a training run directory (no config.yml)")
    return load_yaml(path)


def load_agent(run_dir: str | Path, *, deterministic: bool = True, model_file: str | None = None) -> Any:
    """An :class:`~cj_envs.evaluation.SB3Agent` from a run directory (model + VecNormalize)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import cj_envs  # noqa: F401
    from cj_envs.evaluation import SB3Agent

    run_dir = Path(run_dir)
    cfg = load_run_config(run_dir)
    path = run_dir / (model_file or "model.zip")
    if not path.is_file():
        interrupted = run_dir / "model_interrupted.zip"
        hint = f"; an interrupted run left {interrupted.name}" if interrupted.is_file() else ""
        raise FileNotFoundError(f"no model at {path}{hint}")
    model = _algo_class(cfg["algo"]).load(path, device="cpu")
    normalizer = None
    vn = run_dir / "vecnormalize.pkl"
    if vn.is_file():
        dummy = DummyVecEnv([lambda: gym.make(cfg["env_id"], **cfg.get("env_kwargs", {}))])
        normalizer = VecNormalize.load(str(vn), dummy)
        normalizer.training = False
        normalizer.norm_reward = False
    # the wrappers the policy was trained under are part of the policy (e.g. a residual action)
    from cj_envs.wrappers import ResidualAction

    wrappers = _parse_wrappers(cfg.get("hyperparams", {}).get("env_wrapper"), str(run_dir))
    # by class, not by name: a path may be "module.Class" or "module:Class", or a subclass
    residual = any(issubclass(_import(path), ResidualAction) for path, _ in wrappers)
    return SB3Agent(model, obs_normalizer=normalizer, deterministic=deterministic,
                    name=f"{cfg['algo']}-residual" if residual else cfg["algo"], env_wrapper=_wrapper_fn(wrappers))
