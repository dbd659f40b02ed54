"""Config parsing and short training runs (the smoke tests of the training pipeline)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

import cj_envs
from cj_envs.config_files import configs_dir, load_yaml
from cj_envs.evaluation import evaluate
from cj_envs.registration import MUJOCO_ENV_IDS
from cj_envs.training import ALGOS, load_agent, load_hyperparams, parse_python_literal, train

CONFIG_FILES = sorted(p for p in configs_dir().rglob("*.yml") if p.stem in ALGOS)
ENTRIES = [(p, env_id) for p in CONFIG_FILES for env_id in load_yaml(p)]


def test_every_config_file_is_found():
    assert any(p.name == "sac.yml" for p in CONFIG_FILES) and any(p.name == "ppo.yml" for p in CONFIG_FILES)


@pytest.mark.parametrize(("path", "env_id"), ENTRIES, ids=[f"{p.parent.name}/{p.name}:{e}" for p, e in ENTRIES])
def test_config_entries_parse_and_name_registered_envs(path, env_id):
    assert env_id in cj_envs.ENV_IDS + MUJOCO_ENV_IDS, f"{path}: {env_id} is not a registered ID"
    hp = load_hyperparams(path.stem, env_id, path)
    kwargs = hp.build_algo_kwargs()
    assert hp.n_timesteps >= 1000
    assert isinstance(kwargs, dict)


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "sac.yml"
    p.write_text(text)
    return p


def test_unknown_keys_are_rejected(tmp_path):
    p = _write(tmp_path, "cj_envs/WristSuture-v0:\n  n_timesteps: 1000\n  learning_rat: 0.001\n")
    with pytest.raises(ValueError, match="learning_rat"):
        load_hyperparams("sac", "cj_envs/WristSuture-v0", p)
    p = _write(tmp_path, "cj_envs/WristSuture-v0:\n  n_timesteps: 1000\n  env_kwargs: {a: 1}\n")
    with pytest.raises(ValueError, match="env kwargs go to --env-kwargs"):
        load_hyperparams("sac", "cj_envs/WristSuture-v0", p)
    p = _write(tmp_path, "cj_envs/WristSuture-v0:\n  n_timesteps: 1000\n  frame_stack: 4\n")
    with pytest.raises(ValueError, match="not supported"):
        load_hyperparams("sac", "cj_envs/WristSuture-v0", p)
    with pytest.raises(KeyError, match="no entry"):
        load_hyperparams("sac", "cj_envs/Nope-v0", p)
    with pytest.raises(ValueError, match="unknown algorithm"):
        load_hyperparams("sack", "cj_envs/WristSuture-v0", p)


def test_python_literal_whitelist():
    import torch

    v = parse_python_literal("dict(net_arch=dict(pi=[64, 64], vf=[64]), activation_fn=nn.Tanh, log_std_init=-1)")
    assert v == {"net_arch": {"pi": [64, 64], "vf": [64]}, "activation_fn": torch.nn.Tanh, "log_std_init": -1}
    for bad in ("__import__('os').system('true')", "dict(a=open('x'))", "lambda: 1", "nn.Module"):
        with pytest.raises(ValueError, match="not allowed|cannot parse"):
            parse_python_literal(bad, key="policy_kwargs")


def test_schedules():
    hp = load_hyperparams("ppo", "cj_envs/WristSuture-v0")
    lr = hp.build_algo_kwargs()["learning_rate"]
    assert lr(1.0) == pytest.approx(3e-4) and lr(0.5) == pytest.approx(1.5e-4)


@pytest.mark.parametrize(("algo", "env_id", "overrides"), [
    ("sac", "cj_envs/WristSutureForce-v0", {"learning_starts": 100, "batch_size": 64}),
    ("ppo", "cj_envs/WristSuture-v0", {"n_steps": 64, "batch_size": 64, "n_envs": 2}),
])
def test_smoke_training_saves_and_evaluates(tmp_path, algo, env_id, overrides):
    run = train(algo, env_id, seed=1, n_timesteps=300, log_dir=tmp_path, hyperparams=overrides,
                env_kwargs={"reference": "random"})
    assert run.model_path.is_file() and (run.run_dir / "config.yml").is_file()
    assert list((run.run_dir / "checkpoints").glob("model_*_steps.zip"))
    if load_hyperparams(algo, env_id).normalize:
        assert run.vecnormalize_path.is_file()
    res = evaluate(env_id, load_agent(run.run_dir), n_episodes=1)
    assert "rmse_delta_deg" in res.episodes[0]


@pytest.mark.parametrize("spelling", ["cj_envs.wrappers.ResidualAction", "cj_envs.wrappers:ResidualAction"])
def test_residual_config_trains_through_its_wrapper(tmp_path, spelling):
    conf = tmp_path / "sac.yml"
    text = (configs_dir() / "residual" / "sac.yml").read_text()
    assert "cj_envs.wrappers.ResidualAction" in text
    conf.write_text(text.replace("cj_envs.wrappers.ResidualAction", spelling))
    run = train("sac", "cj_envs/WristSutureForce-v0", conf_file=conf, n_timesteps=200, log_dir=tmp_path,
                hyperparams={"learning_starts": 100, "batch_size": 32})
    agent = load_agent(run.run_dir)
    assert agent.env_wrapper is not None and agent.name == "sac-residual"
    env = agent.env_wrapper(gym.make("cj_envs/WristSutureForce-v0"))
    obs, info = env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert "base_action" in info and "residual_action" in info


def test_an_interrupted_run_keeps_what_it_learnt(tmp_path, monkeypatch):
    from stable_baselines3 import SAC

    def boom(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(SAC, "learn", boom)
    with pytest.raises(KeyboardInterrupt):
        train("sac", "cj_envs/WristSuture-v0", n_timesteps=100, log_dir=tmp_path, run_name="dies")
    assert (tmp_path / "dies" / "model_interrupted.zip").is_file()
    with pytest.raises(FileNotFoundError, match="interrupted"):
        load_agent(tmp_path / "dies")
    monkeypatch.undo()
    from cj_envs.training import open_run

    run = open_run(tmp_path / "dies", allow_incomplete=True)  # what `cj-envs evaluate` does
    assert run.model_path.name == "model_interrupted.zip" and run.num_timesteps == 0
    assert "was interrupted (step 0 of 100): evaluating model_interrupted.zip" in run.note
    assert load_agent(tmp_path / "dies", allow_incomplete=True).name == "sac"


def test_runs_started_together_get_their_own_directories(tmp_path):
    from cj_envs.training import _new_run_dir

    a = _new_run_dir(tmp_path, "x")
    b = _new_run_dir(tmp_path, "x")
    assert a != b and a.is_dir() and b.is_dir()


def test_num_threads_is_set_and_checked(tmp_path):
    import torch

    with pytest.raises(ValueError, match="num_threads"):
        train("sac", "cj_envs/WristSuture-v0", n_timesteps=10, log_dir=tmp_path, run_name="bad", num_threads=0)
    assert not (tmp_path / "bad").exists()
    before = torch.get_num_threads()
    try:
        train("sac", "cj_envs/WristSuture-v0", n_timesteps=10, log_dir=tmp_path, num_threads=2)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_config_paths_resolve_from_the_package_in_any_directory(tmp_path, monkeypatch):
    from cj_envs.config_files import find_config

    monkeypatch.chdir(tmp_path)
    shipped = configs_dir() / "residual" / "sac.yml"
    assert find_config("configs/residual/sac.yml") == shipped == find_config("residual/sac.yml")
    hp = load_hyperparams("sac", "cj_envs/WristSutureForce-v0", "configs/residual/sac.yml")
    assert hp.env_wrapper  # the residual entry, read from the package
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "sac.yml").write_text("cj_envs/WristSuture-v0:\n  n_timesteps: 1234\n")
    assert find_config("configs/sac.yml") == Path("configs/sac.yml")  # a file here wins
    assert load_hyperparams("sac", "cj_envs/WristSuture-v0", "configs/sac.yml").n_timesteps == 1234
    with pytest.raises(FileNotFoundError, match=f"configs/nope.yml .*{tmp_path}.*shipped configs"):
        find_config("configs/nope.yml")


def test_rl_zoo3_run_yaml_is_read_without_building_objects(tmp_path):
    from collections import OrderedDict

    import yaml

    p = tmp_path / "config.yml"
    with open(p, "w") as f:
        yaml.dump(OrderedDict([("n_timesteps", 1000), ("policy", "MlpPolicy"), ("train_freq", (1, "episode"))]), f)
    assert load_yaml(p) == {"n_timesteps": 1000, "policy": "MlpPolicy", "train_freq": (1, "episode")}
    p.write_text("!!python/object/apply:os.system [echo hi]\n")
    with pytest.raises(ValueError, match="not a YAML file cj_envs can read"):
        load_yaml(p)


def test_steps_that_ran_progress_bar_and_zoo_statistics(tmp_path, capsys):
    # PPO with 4 envs x 500-step rollouts at a budget of 1000 runs one rollout: 2000 steps
    run = train("ppo", "cj_envs/HelicalReach-v0", n_timesteps=1000, log_dir=tmp_path, num_threads=1,
                progress_bar=True, hyperparams={"n_envs": 4, "n_steps": 500, "batch_size": 500, "n_epochs": 1,
                                                "policy_kwargs": "dict(net_arch=[8])"})
    assert run.num_timesteps == 2000 and run.config["n_timesteps"] == 1000
    err = capsys.readouterr().err
    assert "ppo" in err and "2k/1k steps" in err
    assert (run.run_dir / "cj_envs-HelicalReach-v0" / "vecnormalize.pkl").is_file()
