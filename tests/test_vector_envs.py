"""The native vector envs, parametrized over the registry: every ID has one, made by
``gym.make_vec``, with the single env's spaces, seeded determinism, the single env's trajectories
(a short cross-check; each system's own tests/test_vector_<system>.py goes through every mode),
clear errors, and the SB3 adapter that ``cj-envs train`` uses for ``n_envs > 1``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from vector_check import assert_matches_sync

import cj_envs
from cj_envs.envs.vector import CJVectorEnv
from cj_envs.registration import env_class, vector_env_class

ENV_IDS = list(cj_envs.ENV_IDS)


def _flat(obs):
    if isinstance(obs, dict):
        return np.concatenate([np.asarray(obs[k]).reshape(len(obs[k]), -1) for k in sorted(obs)], axis=1)
    return np.asarray(obs)


def _flat_one(obs):
    if isinstance(obs, dict):
        return np.concatenate([np.ravel(obs[k]) for k in sorted(obs)])
    return np.ravel(obs)


def _innermost(venv):
    """The SB3 vec env under SB3's wrappers (VecMonitor, VecNormalize)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return venv


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_id_has_a_native_vector_env(env_id):
    cls = vector_env_class(env_id)
    assert issubclass(cls, CJVectorEnv)
    assert cls.single_env_class is env_class(env_id)
    venv = gym.make_vec(env_id, num_envs=3)  # the vector entry point is the default mode
    try:
        assert isinstance(venv.unwrapped, cls)
        single = gym.make(env_id)
        assert venv.single_observation_space == single.observation_space
        assert venv.single_action_space == single.action_space
        assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
        assert venv.unwrapped.max_episode_steps == gym.spec(env_id).max_episode_steps
        obs, info = venv.reset(seed=0)
        assert venv.observation_space.contains(obs)
        venv.action_space.seed(0)
        obs, reward, term, trunc, info = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs)
        assert reward.shape == (3,) and reward.dtype == np.float64 and np.all(np.isfinite(reward))
        assert term.shape == trunc.shape == (3,) and term.dtype == trunc.dtype == np.bool_
    finally:
        venv.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_determinism(env_id):
    def run():
        venv = gym.make_vec(env_id, num_envs=3, randomization="moderate")
        obs, _ = venv.reset(seed=11)
        out = [_flat(obs)]
        venv.action_space.seed(5)
        for _ in range(4):
            obs, reward, *_ = venv.step(venv.action_space.sample())
            out += [_flat(obs), reward[:, None]]
        venv.close()
        return np.concatenate(out, axis=1)

    np.testing.assert_array_equal(run(), run())


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_matches_sync_vector_env(env_id):
    # short episodes, half the envs reset part-way: episodes end at different steps
    assert_matches_sync(env_id, num_envs=3, steps=14, max_episode_steps=5, randomization="moderate", reset_some_at=2)


def test_same_step_autoreset_matches_sync():
    assert_matches_sync("cj_envs/HelicalReach-v0", num_envs=3, steps=14, max_episode_steps=5,
                        autoreset_mode="same_step", randomization="moderate")


def test_bad_arguments_are_named():
    env_id = "cj_envs/HelicalReach-v0"
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(env_id, num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        gym.make_vec(env_id, num_envs=2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="render_mode"):
        gym.make_vec(env_id, num_envs=2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="max_force"):  # the single env's own validation
        gym.make_vec(env_id, num_envs=2, max_force=-1.0)
    venv = gym.make_vec(env_id, num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):  # the right size in the wrong shape: no reshape
        venv.step(np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(2, dtype=bool)})


def test_seed_list_and_reset_mask_leave_other_envs_alone():
    venv = gym.make_vec("cj_envs/HelicalReach-v0", num_envs=3)
    obs0, _ = venv.reset(seed=[4, None, 6])
    single = gym.make("cj_envs/HelicalReach-v0")
    np.testing.assert_allclose(obs0[0], single.reset(seed=4)[0], atol=1e-6)
    np.testing.assert_allclose(obs0[2], single.reset(seed=6)[0], atol=1e-6)
    mask = np.array([False, True, False])
    obs1, info = venv.reset(seed=9, options={"reset_mask": mask})
    np.testing.assert_array_equal(obs1[[0, 2]], obs0[[0, 2]])
    np.testing.assert_allclose(obs1[1], single.reset(seed=10)[0], atol=1e-6)  # env 1 of seed 9 → 9 + 1
    assert info["_randomized"].tolist() == [False, True, False]


# --- the SB3 adapter ----------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["cj_envs/HelicalReach-v0", "cj_envs/HybridArmReachGoal-v0"])
def test_sb3_adapter_matches_dummy_vec_env(env_id):
    from stable_baselines3.common.env_util import make_vec_env

    from cj_envs.sb3_vec_env import make_sb3_vec_env

    n = 3
    native = make_sb3_vec_env(env_id, n, seed=3, env_kwargs={"max_episode_steps": 4})
    dummy = make_vec_env(lambda: gym.make(env_id, max_episode_steps=4), n_envs=n, seed=3)
    o1, o2 = native.reset(), dummy.reset()
    np.testing.assert_allclose(_flat(o1), _flat(o2), atol=1e-6)
    dummy.action_space.seed(0)
    ends = 0
    for _ in range(9):
        a = np.stack([dummy.action_space.sample() for _ in range(n)])
        native.step_async(a)
        dummy.step_async(a)
        r1, r2 = native.step_wait(), dummy.step_wait()
        np.testing.assert_allclose(_flat(r1[0]), _flat(r2[0]), atol=1e-6)
        np.testing.assert_allclose(r1[1], r2[1], atol=1e-5)
        np.testing.assert_array_equal(r1[2], r2[2])
        for i in np.flatnonzero(r2[2]):
            ends += 1
            np.testing.assert_allclose(_flat_one(r1[3][i]["terminal_observation"]),
                                       _flat_one(r2[3][i]["terminal_observation"]), atol=1e-6)
            assert r1[3][i]["TimeLimit.truncated"] == r2[3][i]["TimeLimit.truncated"]
            assert r1[3][i]["is_success"] == r2[3][i]["is_success"]
    assert ends >= n
    if isinstance(native.observation_space, gym.spaces.Dict):  # HER's query reaches the single env
        ach = np.zeros((2, *native.observation_space["achieved_goal"].shape))
        des = np.ones_like(ach)
        r = native.env_method("compute_reward", ach, des, [{}, {}], indices=[0])[0]
        assert r.shape == (2,)
    native.close()
    dummy.close()


def test_sb3_adapter_needs_same_step_autoreset():
    from cj_envs.sb3_vec_env import SB3VecEnv

    with pytest.raises(ValueError, match="same-step"):
        SB3VecEnv(gym.make_vec("cj_envs/HelicalReach-v0", num_envs=2))


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_sb3_trains_on_the_native_vector_env(algo):
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecMonitor

    from cj_envs.sb3_vec_env import make_sb3_vec_env

    venv = VecMonitor(make_sb3_vec_env("cj_envs/HelicalReach-v0", 4, seed=0), info_keywords=("is_success",))
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    else:
        model = SAC("MlpPolicy", venv, learning_starts=32, batch_size=32, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    assert len(model.ep_info_buffer) >= 4  # episodes of 50 steps ended and were logged
    assert len(model.ep_success_buffer) >= 4  # the success rate reaches SB3's logger
    venv.close()


def test_train_picks_the_native_vector_env(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from cj_envs.sb3_vec_env import SB3VecEnv
    from cj_envs.training import load_hyperparams, load_run_config, make_train_env, resolve_vec_env, train

    hp = load_hyperparams("ppo", "cj_envs/HelicalReach-v0")
    hp.n_envs = 4
    assert resolve_vec_env("auto", hp) == "native"
    venv = make_train_env("cj_envs/HelicalReach-v0", hp, seed=0, monitor_dir=str(tmp_path / "m"))
    assert isinstance(_innermost(venv), SB3VecEnv) and venv.num_envs == 4
    venv.close()
    hp.env_wrapper = [("cj_envs.wrappers.ShapedReward", {})]
    assert resolve_vec_env("auto", hp) == "dummy"
    with pytest.raises(ValueError, match="env_wrapper"):
        resolve_vec_env("native", hp)
    hp1 = load_hyperparams("ppo", "cj_envs/HelicalReach-v0")
    hp1.n_envs = 1
    assert resolve_vec_env("auto", hp1) == "dummy"
    venv = make_train_env("cj_envs/HelicalReach-v0", hp1, seed=0)
    assert isinstance(_innermost(venv), DummyVecEnv)
    venv.close()
    run = train("ppo", "cj_envs/HelicalReach-v0", n_timesteps=256, log_dir=tmp_path,
                hyperparams={"n_envs": 4, "n_steps": 32, "batch_size": 64, "n_epochs": 1}, num_threads=1)
    cfg = load_run_config(run.run_dir)
    assert cfg["vec_env"] == "native"
    assert (run.run_dir / "monitor" / "vec.monitor.csv").is_file()
    assert run.model_path.is_file()


def test_bench_quick_smoke(tmp_path, capsys):
    import json

    from cj_envs.cli import main

    out = tmp_path / "b.json"
    md = tmp_path / "b.md"
    rc = main(["bench", "--quick", "--env", "cj_envs/HelicalReach-v0", "--ns", "1", "4", "--seconds", "0.02",
               "--json", str(out), "--md", str(md), "--silent"])
    assert rc == 0
    res = json.loads(out.read_text())
    row = res["envs"]["cj_envs/HelicalReach-v0 [analytic]"]
    assert row["single"] > 0 and row["vector"]["4"] > 0
    cartpole = res["yardsticks"]["CartPole-v1 vector"]["4"]
    assert row["vector_vs_cartpole"]["4"] == pytest.approx(row["vector"]["4"] / cartpole)
    assert "single" in row["aims"] and "Pendulum-v1" in md.read_text()
    assert main(["bench", "--env", "CartPole-v1", "--quick", "--silent"]) == 2


def test_bench_measures_a_backend_only_where_the_system_has_it(tmp_path):
    """--backend learned with the wrist (no learned backend) and the helical joint (one): the
    helical row is measured, the wrist gets no row; a backend no env has is an error."""
    import json

    from cj_envs.cli import main

    out = tmp_path / "b.json"
    rc = main(["bench", "--quick", "--env", "cj_envs/WristSuture-v0", "--env", "cj_envs/HelicalReach-v0",
               "--backend", "learned", "--ns", "1", "--seconds", "0.02", "--json", str(out), "--silent"])
    assert rc == 0
    rows = json.loads(out.read_text())["envs"]
    assert list(rows) == ["cj_envs/HelicalReach-v0 [learned]"]
    assert rows["cj_envs/HelicalReach-v0 [learned]"]["single"] > 0
    assert main(["bench", "--quick", "--env", "cj_envs/WristSuture-v0", "--backend", "learned", "--silent"]) == 2
