"""Hyperparameter search with Optuna (``cj-envs tune``), as rl-baselines3-zoo's ``--optimize`` does.

Each trial samples hyperparameters (:func:`sample_params`: learning rate, batch size, discount,
soft-update rate and net size for the off-policy algorithms; learning rate, rollout length,
discount, GAE λ, entropy coefficient and net size for PPO/A2C), trains ``n_timesteps`` steps from
the env's config entry with them, and scores the policy on ``eval_episodes`` episodes of the env's
protocol task — seeds from the protocol's seed + 200 000, so the leaderboard's own evaluation
episodes are never tuned on — by the protocol's primary metric (maximized or minimized as the
protocol says). The study lives in SQLite by default (``sqlite:///runs/tune/<study>.db``): a
search stopped half-way continues when run again with the same study name, and several processes
may share it. The best trial's config is written in the zoo's format (``{env_id: entry}``, the
entry the config file has, with the best values in it), ready for ``cj-envs train --conf-file``
or ``python -m rl_zoo3.train --conf-file``.

Trials are not pruned (each trains to its budget); the sampler is Optuna's TPE, seeded.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

__all__ = ["sample_params", "tune", "TuneResult", "NET_ARCHS"]

#: the net sizes a trial chooses among (hidden layers of the policy and value/Q nets)
NET_ARCHS = {"small": [64, 64], "medium": [128, 128], "big": [256, 256]}
_OFF_POLICY = ("sac", "tqc", "td3", "ddpg")
_ON_POLICY = ("ppo", "a2c")


def sample_params(trial: Any, algo: str) -> dict[str, Any]:
    """The hyperparameters of one trial, as config overrides (``policy_kwargs`` a zoo string)."""
    if algo not in _OFF_POLICY + _ON_POLICY:
        raise ValueError(f"cj-envs tune has no search space for {algo!r}; it tunes "
                         f"{', '.join(_OFF_POLICY + _ON_POLICY)}")
    net = trial.suggest_categorical("net_arch", list(NET_ARCHS))
    params: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.8, 0.9, 0.95, 0.98, 0.99]),
    }
    if algo in _OFF_POLICY:
        params["batch_size"] = trial.suggest_categorical("batch_size", [64, 128, 256])
        params["tau"] = trial.suggest_categorical("tau", [0.005, 0.01, 0.02, 0.05])
        params["policy_kwargs"] = f"dict(net_arch={NET_ARCHS[net]})"
    elif algo in _ON_POLICY:
        params["n_steps"] = trial.suggest_categorical("n_steps", [64, 128, 256, 512])
        params["gae_lambda"] = trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98])
        params["ent_coef"] = trial.suggest_float("ent_coef", 1e-8, 0.05, log=True)
        arch = NET_ARCHS[net]
        params["policy_kwargs"] = f"dict(net_arch=dict(pi={arch}, vf={arch}))"
        if algo == "ppo":
            params["batch_size"] = trial.suggest_categorical("batch_size", [64, 128, 256])
    return params


@dataclasses.dataclass
class TuneResult:
    """A finished search: the study, its best trial's overrides and score, and the config written."""

    study: Any
    best_params: dict[str, Any]
    best_value: float
    metric: str
    config_path: Path
    storage: str


def tune(
    algo: str,
    env_id: str,
    *,
    n_trials: int = 20,
    n_timesteps: int = 20_000,
    eval_episodes: int = 10,
    seed: int = 0,
    conf_file: str | Path | None = None,
    env_kwargs: dict[str, Any] | None = None,
    storage: str | None = None,
    study_name: str | None = None,
    log_dir: str | Path = "runs/tune",
    out: str | Path | None = None,
    num_threads: int | None = 1,
    timeout_s: float | None = None,
) -> TuneResult:
    """Run ``n_trials`` more trials of the study (created, or continued when it exists) and write
    the best config to ``out`` (default ``<log_dir>/<study>/best_<algo>.yml``). A trial whose
    training fails is recorded as failed and the search goes on; a search with no complete
    trial raises ``RuntimeError``."""
    import optuna
    import yaml

    import cj_envs  # noqa: F401
    from cj_envs.evaluation import _protocol_of, evaluate
    from cj_envs.training import load_agent, load_hyperparams, train

    for name, value, low in (("n_trials", n_trials, 1), ("n_timesteps", n_timesteps, 1),
                             ("eval_episodes", eval_episodes, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    sample_params(optuna.trial.FixedTrial({"net_arch": "small", "learning_rate": 1e-3, "gamma": 0.9,
                                           "batch_size": 64, "tau": 0.01, "n_steps": 64, "gae_lambda": 0.95,
                                           "ent_coef": 1e-3}), algo)  # no search space: fail now
    hp = load_hyperparams(algo, env_id, conf_file)  # an unknown env / config fails before the study
    protocol = _protocol_of(env_id)
    metric, higher = protocol.primary_metric, protocol.higher_is_better
    study_name = study_name or f"{env_id.replace('/', '_')}__{algo}"
    log_dir = Path(log_dir)
    if storage is None:
        log_dir.mkdir(parents=True, exist_ok=True)
        storage = f"sqlite:///{(log_dir / f'{study_name}.db').resolve()}"
    study = optuna.create_study(study_name=study_name, storage=storage, load_if_exists=True,
                                direction="maximize" if higher else "minimize",
                                sampler=optuna.samplers.TPESampler(seed=seed))
    kwargs = dict(env_kwargs or {})
    eval_kwargs = {k: v for k, v in kwargs.items() if k != "randomization"}

    def objective(trial: Any) -> float:
        params = sample_params(trial, algo)
        run = train(algo, env_id, seed=seed, n_timesteps=n_timesteps, conf_file=conf_file, env_kwargs=kwargs,
                    hyperparams=params, log_dir=log_dir / study_name, run_name=f"trial_{trial.number}",
                    num_threads=num_threads)
        result = evaluate(env_id, load_agent(run.run_dir), n_episodes=eval_episodes, seed=protocol.seed + 200_000,
                          env_kwargs=eval_kwargs)
        value = float(result.summary.get(metric, math.nan))
        if not math.isfinite(value):
            raise RuntimeError(f"trial {trial.number}: the evaluation gave no finite {metric!r}")
        trial.set_user_attr("run_dir", str(run.run_dir))
        return value

    study.optimize(objective, n_trials=n_trials, timeout=timeout_s, catch=(Exception,))
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise RuntimeError(f"no trial of study {study_name!r} ({storage}) completed; see its failed trials")
    best = study.best_trial
    overrides = sample_params(optuna.trial.FixedTrial(best.params), algo)
    entry = dict(hp.raw)
    entry.update(overrides)
    out_path = Path(out) if out is not None else log_dir / study_name / f"best_{algo}.yml"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    header = (f"# rl-baselines3-zoo format; written by `cj-envs tune` (study {study_name!r}, {storage}):\n"
              f"# best of {len(complete)} trials of {n_timesteps} steps, {metric} = {best.value:.6g} on "
              f"{eval_episodes} tuning episodes (trial {best.number})\n")
    out_path.write_text(header + yaml.safe_dump({env_id: entry}, sort_keys=False))
    return TuneResult(study=study, best_params=dict(best.params), best_value=float(best.value), metric=metric,
                      config_path=out_path, storage=storage)
