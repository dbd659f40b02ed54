"""Runs that interoperate with rl-baselines3-zoo (rl_zoo3 2.x).

``cj-envs evaluate`` reads an rl_zoo3 run folder (``logs/<algo>/<env>_<n>/`` with ``<env>.zip``,
``best_model.zip``, and ``<env>/config.yml``, ``<env>/args.yml``, ``<env>/vecnormalize.pkl``, the
YAML files being ``OrderedDict`` dumps), and rl_zoo3's ``-i runs/<run>/model.zip`` finds our run's
VecNormalize statistics. The first tests build the folder as rl_zoo3 2.9's ``ExperimentManager``
writes it (``yaml.dump`` of sorted ``OrderedDict``s, ``VecNormalize.save``, ``model.save``), so they
run without rl_zoo3; the last ones run rl_zoo3 itself when it is installed.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
import yaml

ENV = "cj_envs/HelicalReach-v0"
ENV_NAME = "cj_envs-HelicalReach-v0"  # rl_zoo3's folder name for the ID
HAS_ZOO = importlib.util.find_spec("rl_zoo3") is not None

HYPERPARAMS = {"n_timesteps": 128, "policy": "MlpPolicy", "n_envs": 1, "n_steps": 64, "batch_size": 64,
               "n_epochs": 1, "normalize": "dict(norm_obs=True, norm_reward=True)",
               "policy_kwargs": "dict(net_arch=[8])"}


def _env(extra: dict | None = None) -> dict[str, str]:
    # rl_zoo3's models log through SB3's default folder: the tests' one (conftest), not tempdir/SB3-<time>
    logdir = {"SB3_LOGDIR": os.environ["SB3_LOGDIR"]} if "SB3_LOGDIR" in os.environ else {}
    return {"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", **logdir, **(extra or {})}


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "cj_envs", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300, env=_env())


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory) -> Path:
    """``logs/ppo/cj_envs-HelicalReach-v0_1`` as rl_zoo3 2.9 leaves it after ``--seed 7 -n 128``."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import cj_envs  # noqa: F401

    run = tmp_path_factory.mktemp("zoo") / "logs" / "ppo" / f"{ENV_NAME}_1"
    params = run / ENV_NAME
    params.mkdir(parents=True)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ENV)]), norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [8]}, seed=7,
                device="cpu")
    model.learn(128)
    # ExperimentManager._save_config: the sorted config entry and the sorted command-line args
    with open(params / "config.yml", "w") as f:
        yaml.dump(OrderedDict(sorted(HYPERPARAMS.items())), f)
    args = {"algo": "ppo", "env": ENV, "env_kwargs": None, "seed": 7, "n_timesteps": -1, "gym_packages": ["cj_envs"],
            "conf_file": "ppo.yml", "log_folder": "logs", "trained_agent": "", "vec_env": "dummy"}
    with open(params / "args.yml", "w") as f:
        yaml.dump(OrderedDict(sorted(args.items())), f)
    model.save(run / f"{ENV_NAME}.zip")  # the final model
    model.save(run / "best_model.zip")  # the EvalCallback's
    venv.save(str(params / "vecnormalize.pkl"))
    return run


def test_the_fixture_is_in_rl_zoo3s_format(zoo_run):
    text = (zoo_run / ENV_NAME / "config.yml").read_text()
    assert text.startswith("!!python/object/apply:collections.OrderedDict\n- - - batch_size\n")
    with pytest.raises(yaml.constructor.ConstructorError):
        yaml.safe_load(text)  # why reading it needed more than a safe loader


def test_evaluate_and_record_an_rl_zoo3_run(zoo_run, tmp_path):
    from cj_envs.leaderboard import Leaderboard

    db = tmp_path / "lb.sqlite"
    out = _cli("evaluate", "--agent", zoo_run, "--episodes", "2", "--record", "--db", db, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stderr == "" and "ppo on cj_envs/HelicalReach-v0 (2 episodes)" in out.stdout
    (row,) = Leaderboard(db).rows()
    assert (row["algo"], row["train_seed"], row["n_timesteps"], row["n_episodes"]) == ("ppo", 7, 128, 2)
    assert row["model_path"].endswith(f"{ENV_NAME}_1/{ENV_NAME}.zip") and "rl_zoo3 run" in row["notes"]
    assert row["config"]["hyperparams"]["n_steps"] == 64 and row["config"]["source"] == "rl_zoo3"
    # a model zip inside the folder names the model to evaluate
    out = _cli("evaluate", "--agent", zoo_run / "best_model.zip", "--episodes", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr


def test_an_rl_zoo3_run_is_evaluated_with_its_statistics(zoo_run):
    from stable_baselines3.common.vec_env import VecNormalize

    from cj_envs.training import load_agent, open_run

    run = open_run(zoo_run)
    assert (run.layout, run.algo, run.env_id, run.seed, run.num_timesteps) == ("rl_zoo3", "ppo", ENV, 7, 128)
    assert run.normalizes and run.note is None
    agent = load_agent(zoo_run)
    saved = VecNormalize.load(str(zoo_run / ENV_NAME / "vecnormalize.pkl"), agent.obs_normalizer.venv)
    assert np.array_equal(agent.obs_normalizer.obs_rms.mean, saved.obs_rms.mean)
    assert agent.obs_normalizer.training is False


def test_an_rl_zoo3_run_without_its_final_model_or_statistics(zoo_run, tmp_path):
    import shutil

    from cj_envs.training import load_agent, open_run

    run_dir = shutil.copytree(zoo_run, tmp_path / "logs" / "ppo" / f"{ENV_NAME}_2")
    (run_dir / f"{ENV_NAME}.zip").unlink()
    with pytest.raises(FileNotFoundError, match="it has best_model.zip"):
        open_run(run_dir)
    run = open_run(run_dir, allow_incomplete=True)
    assert run.model_path.name == "best_model.zip" and "evaluating best_model.zip" in run.note
    out = _cli("evaluate", "--agent", run_dir, "--episodes", "1", cwd=tmp_path)
    assert out.returncode == 0 and out.stderr.startswith("note: ") and len(out.stderr.splitlines()) == 1
    (run_dir / ENV_NAME / "vecnormalize.pkl").unlink()
    with pytest.raises(FileNotFoundError, match=f"expected {ENV_NAME}/vecnormalize.pkl"):
        load_agent(run_dir, allow_incomplete=True)
    # the zoo's log folder itself is not a run: the error points at one
    out = _cli("evaluate", "--agent", tmp_path / "logs", cwd=tmp_path)
    assert out.returncode == 2 and "it holds run folders, e.g." in out.stderr and f"{ENV_NAME}_2" in out.stderr


def test_our_run_keeps_its_statistics_where_rl_zoo3_looks(tmp_path):
    import pickle

    from cj_envs.training import train

    run = train("ppo", ENV, n_timesteps=64, log_dir=tmp_path, num_threads=1,
                hyperparams={"n_envs": 2, "n_steps": 32, "batch_size": 64, "n_epochs": 1,
                             "policy_kwargs": "dict(net_arch=[8])"})
    zoo_copy = run.run_dir / ENV_NAME / "vecnormalize.pkl"  # rl_zoo3 -i <run>/model.zip reads <run>/<env>/
    assert zoo_copy.is_file()
    with open(zoo_copy, "rb") as f, open(run.vecnormalize_path, "rb") as g:
        a, b = pickle.load(f), pickle.load(g)
    assert np.array_equal(a.obs_rms.mean, b.obs_rms.mean) and a.obs_rms.count == b.obs_rms.count


ZOO_CONF = """
cj_envs/HelicalReach-v0:
  n_timesteps: 500
  policy: 'MlpPolicy'
  n_envs: 2
  n_steps: 125
  batch_size: 125
  n_epochs: 1
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=[16])"
"""


def _zoo(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV, "--gym-packages",
                           "cj_envs", "--conf-file", "ppo.yml", "--num-threads", "1", *args],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300, env=_env())


@pytest.mark.skipif(not HAS_ZOO, reason="rl_zoo3 is not installed (pip install rl_zoo3)")
def test_a_real_rl_zoo3_run_is_evaluated_and_continues_ours(tmp_path):
    from cj_envs.leaderboard import Leaderboard
    from cj_envs.training import train

    (tmp_path / "ppo.yml").write_text(ZOO_CONF)
    out = _zoo(tmp_path, "-f", "logs", "--seed", "3", "--eval-freq", "250", "--eval-episodes", "1")
    assert out.returncode == 0, out.stderr[-2000:]
    run_dir = tmp_path / "logs" / "ppo" / f"{ENV_NAME}_1"
    assert (run_dir / f"{ENV_NAME}.zip").is_file() and (run_dir / ENV_NAME / "vecnormalize.pkl").is_file()
    db = tmp_path / "lb.sqlite"
    out = _cli("evaluate", "--agent", run_dir, "--episodes", "1", "--record", "--db", db, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    (row,) = Leaderboard(db).rows()
    assert (row["algo"], row["train_seed"], row["n_timesteps"]) == ("ppo", 3, 500)

    ours = train("ppo", ENV, n_timesteps=250, log_dir=tmp_path / "runs", num_threads=1,
                 hyperparams={"n_envs": 2, "n_steps": 125, "batch_size": 125, "n_epochs": 1,
                              "policy_kwargs": "dict(net_arch=[16])"})
    out = _zoo(tmp_path, "-f", "logs_continued", "-n", "250", "-i", str(ours.model_path))
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Loading saved VecNormalize stats" in out.stdout and "Loading pretrained agent" in out.stdout
