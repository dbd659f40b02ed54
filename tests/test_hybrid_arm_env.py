"""Task logic of the hybrid-arm reach envs (HybridArmReach-v0 and its goal variants)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.agents import make_agent
from cj_envs.evaluation import evaluate
from cj_envs.models.hybrid_arm import HybridArmParams

gym.register_envs(cj_envs)

REACH = "cj_envs/HybridArmReach-v0"
GOAL = "cj_envs/HybridArmReachGoal-v0"
GOAL_DENSE = "cj_envs/HybridArmReachGoalDense-v0"
IDS = [REACH, GOAL, GOAL_DENSE]


def zero_action(env):
    return np.zeros(env.action_space.shape, dtype=np.float32)


@pytest.mark.parametrize("env_id", IDS)
def test_success_is_detected_at_the_threshold(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    tip = env.unwrapped.backend.tip_position()
    for offset, expected in ((1.99, True), (2.01, False)):
        env.reset(seed=0, options={"target": tip + np.array([0.0, offset, 0.0])})
        _, reward, _, _, info = env.step(zero_action(env))  # the same set point: the arm stays
        assert info["tip_error_mm"] == pytest.approx(offset, abs=1e-4)
        assert info["is_success"] is expected
        if env_id == GOAL:
            assert reward == (0.0 if expected else -1.0)
        else:
            assert reward == pytest.approx(-offset, abs=1e-4)


def test_approach_direction_joins_the_success():
    env = gym.make(REACH, approach_direction=True, approach_tolerance_deg=10.0)
    env.reset(seed=0)
    base = env.unwrapped
    tip, axis = base.backend.tip_position(), base.backend.approach_direction()
    side = np.cross(axis, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    for angle, expected in ((5.0, True), (15.0, False)):
        a = np.deg2rad(angle)
        env.reset(seed=0, options={"target": tip, "target_approach": np.cos(a) * axis + np.sin(a) * side})
        _, reward, _, _, info = env.step(zero_action(env))
        assert info["goal_angle_deg"] == pytest.approx(angle, abs=1e-3)
        assert info["is_success"] is expected
        assert reward == pytest.approx(-base.orientation_weight * angle - info["tip_error_mm"], abs=1e-6)


@pytest.mark.parametrize("randomization", [None, "wide"])
def test_targets_are_reachable(randomization):
    # the set point a target was sampled from reaches it exactly, under this episode's params
    env = gym.make(REACH, action_mode="absolute", randomization=randomization)
    base = env.unwrapped
    for seed in range(4):
        _, info = env.reset(seed=seed)
        assert info["tip_error_mm"] > 5.0  # the start is not the target
        _, _, _, _, info = env.step(base.action_of_command(base.target_command))
        assert info["tip_error_mm"] < 1e-3 and info["is_success"]


def test_actions_map_onto_the_set_point_ranges():
    env = gym.make(REACH, action_mode="absolute").unwrapped
    env.reset(seed=0)
    lo, hi = env.command_low, env.command_high
    assert np.allclose(env.command_of_action(-np.ones(9)), lo) and np.allclose(env.command_of_action(np.ones(9)), hi)
    assert lo[:6] == pytest.approx(np.full(6, 2.0)) and hi[:6] == pytest.approx(np.full(6, 50.0))  # motor side
    delta = gym.make(REACH).unwrapped
    delta.reset(seed=0)
    start = delta.command_of_action(np.zeros(9))
    step = delta.command_of_action(np.full(9, 0.5))
    assert np.allclose(step - start, np.minimum(0.5 * delta.command_step, delta.command_high - start))
    a = np.linspace(-0.9, 0.9, 9)
    mid = 0.5 * (delta.command_low + delta.command_high)
    assert np.allclose(delta.action_of_command(delta.command_of_action(a, mid), mid), a, atol=1e-6)
    # tensions never go below the pretension, whatever the action
    for _ in range(5):
        _, _, _, _, info = delta.step(-np.ones(9, dtype=np.float32))
    assert np.allclose(delta.backend.actuation().tensions, 2.0)


@pytest.mark.parametrize("env_id", [GOAL, GOAL_DENSE])
@pytest.mark.parametrize("approach", [False, True])
def test_compute_reward_matches_the_step_reward_on_batches(env_id, approach):
    env = gym.make(env_id, approach_direction=approach)
    obs, _ = env.reset(seed=5)
    env.action_space.seed(5)
    achieved, desired, rewards, infos = [], [], [], []
    for _ in range(12):
        obs, r, _, _, info = env.step(env.action_space.sample())
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(r)
        infos.append(info)
    batch = env.unwrapped.compute_reward(np.array(achieved), np.array(desired), np.array(infos))
    assert batch.shape == (12,)
    np.testing.assert_array_equal(batch, np.array(rewards, dtype=np.float32))
    # HER relabels: the achieved goal as desired goal is a success
    relabeled = env.unwrapped.compute_reward(np.array(achieved), np.array(achieved), infos)
    assert np.all(relabeled == 0.0)


def test_sb3_checker_accepts_the_goal_envs_with_an_approach_goal():
    # tests/test_envs.py checks the registered kwargs; the 6-D goal (position + direction) here
    from stable_baselines3.common.env_checker import check_env

    for env_id in (GOAL, GOAL_DENSE):
        env = gym.make(env_id, approach_direction=True)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, warn=True)


def test_solver_failure_keeps_the_previous_state():
    env = gym.make(REACH)
    obs0, _ = env.reset(seed=1)
    backend = env.unwrapped.backend
    backend.tol, backend.max_iter = 1e-300, 1  # no solve can converge now
    action = np.full(9, 0.8, dtype=np.float32)
    obs1, reward, _, _, info = env.step(action)
    assert info["solver_failed"] and np.isfinite(info["solver_residual"])
    np.testing.assert_array_equal(obs1, obs0)  # same shape, same set point
    assert np.isfinite(reward) and np.all(np.isfinite(obs1))
    backend.tol, backend.max_iter = 1e-6, 50
    obs2, _, _, _, info = env.step(action)
    assert not info["solver_failed"] and not np.array_equal(obs2, obs0)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="action_mode"):
        gym.make(REACH, action_mode="torque")
    with pytest.raises(ValueError, match="success_threshold_mm"):
        gym.make(REACH, success_threshold_mm=0.0)
    with pytest.raises(ValueError, match="max_tension"):
        gym.make(REACH, max_tension=1.0)
    with pytest.raises(ValueError, match="pitch_range_deg"):
        gym.make(REACH, pitch_range_deg=120.0)
    with pytest.raises(ValueError, match="marker_disks"):
        gym.make(REACH, marker_disks=(3, 11))
    env = gym.make(REACH)
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"goal": [0, 0, 100]})


def test_single_segment_arm():
    env = gym.make(REACH, params=HybridArmParams.single_segment(), action_mode="absolute")
    obs, info = env.reset(seed=2)
    assert env.action_space.shape == (6,) and env.observation_space.contains(obs)
    base = env.unwrapped
    _, _, _, _, info = env.step(base.action_of_command(base.target_command))
    assert info["is_success"]


@pytest.mark.parametrize("env_id", [REACH, GOAL])
def test_dls_baseline_reaches_the_targets(env_id):
    agent, env_kwargs = make_agent(env_id, "dls_ik")
    res = evaluate(env_id, agent, n_episodes=3, env_kwargs=env_kwargs)
    assert res.summary["success"] == 1.0
    assert res.summary["final_error_mm"] < 0.1
    assert res.summary["steps_to_success"] < 60


def test_dls_baseline_copes_with_a_randomized_plant():
    # it linearizes the nominal model but closes the loop on the measured tip
    agent, _ = make_agent(REACH, "dls_ik")
    res = evaluate(REACH, agent, n_episodes=2, env_kwargs={"randomization": "wide"})
    assert res.summary["success"] == 1.0


def test_sb3_smoke_training(tmp_path):
    from cj_envs.training import load_agent, train

    run = train("sac", REACH, seed=0, n_timesteps=300, log_dir=tmp_path, hyperparams={"learning_starts": 150})
    res = evaluate(REACH, load_agent(run.run_dir), n_episodes=1)
    assert np.isfinite(res.summary["final_error_mm"])


@pytest.mark.parametrize(("algo", "env_id"), [("td3", REACH), ("sac", GOAL)])
def test_config_entries_build_and_learn(algo, env_id, tmp_path):
    from cj_envs.training import load_hyperparams, train

    load_hyperparams(algo, env_id)  # the entry is accepted
    # HER samples only from finished episodes (100 steps): learning starts after the first one
    run = train(algo, env_id, seed=0, n_timesteps=200, log_dir=tmp_path, hyperparams={"learning_starts": 120})
    assert run.model_path.is_file()


def test_her_run_loads_through_load_agent(tmp_path):
    from cj_envs.training import load_agent, train

    run = train("sac", GOAL, seed=0, n_timesteps=150, log_dir=tmp_path, hyperparams={"learning_starts": 120})
    agent = load_agent(run.run_dir)
    env = gym.make(GOAL)
    obs, info = env.reset(seed=0)
    agent.reset(env, obs, info)
    action = agent.act(obs)
    assert env.action_space.contains(np.asarray(action, dtype=env.action_space.dtype))
