"""Task logic of cj_envs/NotchedTubeReach-v0 and its model-inversion baseline."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.agents import make_agent
from cj_envs.envs.notched_tube_reach import axis_wires
from cj_envs.evaluation import evaluate
from cj_envs.models.notched_tube import NotchedTubeParams
from cj_envs.training import load_agent, load_hyperparams, train

gym.register_envs(cj_envs)
ENV_ID = "cj_envs/NotchedTubeReach-v0"


def _make(**kwargs):
    return gym.make(ENV_ID, **kwargs)


def _tip_from_rest(env, u):
    base = env.unwrapped
    return base.backend.tip_from_rest(base.wire_pulls(np.asarray(u, dtype=float)))


def test_success_is_decided_at_the_threshold():
    env = _make()
    u = np.array([0.5, -0.3], dtype=np.float32)
    tip = _tip_from_rest(env, u)
    for offset, success in ((0.0, True), (0.99, True), (1.01, False)):
        target = tip + np.array([0.0, 0.0, offset])
        env.reset(seed=0, options={"history": "rest", "targets": [target]})
        obs, r, term, trunc, info = env.step(u)
        assert info["tip_error_mm"] == pytest.approx(offset, abs=1e-6)
        assert info["is_success"] is success
        assert r == pytest.approx(-0.1 * offset - 0.05 * np.mean(u.astype(float) ** 2), abs=1e-6)
        np.testing.assert_allclose(obs[6:9], target - tip, atol=1e-4)


def test_the_same_pull_gives_a_different_tip_when_returning():
    env = _make()
    u = np.array([0.5, 0.0], dtype=np.float32)
    env.reset(seed=0, options={"history": "rest"})
    env.step(np.array([0.9, 0.0], dtype=np.float32))
    _, _, _, _, back = env.step(u)
    env.reset(seed=0, options={"history": "rest"})
    _, _, _, _, up = env.step(u)
    # released from 0.9 the tube stays more bent than pulled to 0.5 from rest
    assert back["tip_position_mm"][0] > up["tip_position_mm"][0] + 1.0
    np.testing.assert_allclose(up["wire_pull_N"], back["wire_pull_N"])
    # and with μ = 0 there is no memory
    env0 = _make(params=dataclasses.replace(NotchedTubeParams(), mu=0.0))
    env0.reset(seed=0, options={"history": "rest"})
    env0.step(np.array([0.9, 0.0], dtype=np.float32))
    _, _, _, _, back0 = env0.step(u)
    env0.reset(seed=0, options={"history": "rest"})
    _, _, _, _, up0 = env0.step(u)
    np.testing.assert_allclose(back0["tip_position_mm"], up0["tip_position_mm"], atol=1e-6)


def test_targets_change_every_hold_and_metrics_read_the_hold_ends():
    env = _make(steps_per_target=5)
    obs, info = env.reset(seed=4)
    targets, infos = [obs[3:6].copy()], []
    for _ in range(15):
        obs, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        infos.append(info)
        targets.append(obs[3:6].copy())
    ends = [i for i, inf in enumerate(infos) if inf["hold_end"]]
    assert ends == [4, 9, 14]
    assert not np.allclose(targets[4], targets[5]) and np.allclose(targets[1], targets[4])
    assert [inf["target_index"] for inf in infos[:6]] == [0, 0, 0, 0, 0, 1]
    metrics = env.unwrapped.episode_metrics(infos)
    settled = np.mean([infos[i]["tip_error_mm"] for i in ends])
    assert metrics["settled_error_mm"] == pytest.approx(settled)
    # holding u = 0 leaves the tube near straight: the targets are off the axis, so no success
    assert metrics["success"] == 0.0 and metrics["settled_error_mm"] > 1.0
    assert obs[11] == pytest.approx(0.0) and infos[1]["target_index"] == 0


def test_sampled_targets_are_reachable():
    env = _make()
    base = env.unwrapped
    for seed in range(3):
        env.reset(seed=seed, options={"history": "rest"})
        target = base._target
        inv, _ = make_agent(ENV_ID, "inverse")
        obs = base._obs()
        inv.reset(env, obs, {})
        _, _, _, _, info = env.step(inv.act(obs))
        # from rest the loading-branch inversion is exact on the nominal tube
        assert info["tip_error_mm"] < 1e-3, (seed, target)


def test_delta_mode_moves_the_command_by_max_delta():
    env = _make(action_mode="delta", max_delta=0.1)
    env.reset(seed=0, options={"history": "rest"})
    obs, *_ = env.step(np.array([1.0, -0.5], dtype=np.float32))
    np.testing.assert_allclose(obs[9:11], [0.1, -0.05], atol=1e-7)
    for _ in range(15):
        obs, *_ = env.step(np.array([1.0, 1.0], dtype=np.float32))
    np.testing.assert_allclose(obs[9:11], [1.0, 1.0])


def test_solver_failure_keeps_the_previous_state():
    env = _make(backend_kwargs={"max_iter": 1})
    env.reset(seed=0, options={"history": "rest"})
    tip0 = env.unwrapped.backend.tip_position()
    obs, r, term, trunc, info = env.step(np.array([0.8, 0.4], dtype=np.float32))
    assert info["solver_failed"] is True
    np.testing.assert_allclose(info["tip_position_mm"], tip0)
    np.testing.assert_allclose(obs[9:11], [0.0, 0.0])
    assert np.all(np.isfinite(obs)) and np.isfinite(r)


def test_open_loop_inversion_misses_on_the_way_back_feedback_fixes_it():
    open_loop, _ = make_agent(ENV_ID, "inverse")
    closed, _ = make_agent(ENV_ID, "inverse_feedback")
    errors = {}
    for name, agent in (("open", open_loop), ("closed", closed)):
        env = _make(steps_per_target=10)
        env.reset(seed=0, options={"history": "rest"})
        # target: the tip of u = 0.45 from rest, reached after a large pull (returning)
        target = _tip_from_rest(env, [0.45, 0.2])
        obs, info = env.reset(seed=0, options={"history": "rest", "targets": [_tip_from_rest(env, [0.95, 0.2]),
                                                                                target]})
        agent.reset(env, obs, info)
        for _ in range(20):
            obs, _, _, _, info = env.step(agent.act(obs))
        errors[name] = info["tip_error_mm"]
        offsets = info["tip_position_mm"] - info["target_mm"]
    assert errors["open"] > 2.0  # friction holds the tube bent: the loading-branch model is wrong here
    # the feedback removes the x–y error; what is left is along z (≈ 0.18 mm): on the returning
    # branch the tip that matches the target's x and y sits at another height
    assert errors["closed"] < 0.25 and np.abs(offsets[:2]).max() < 0.02


def test_baseline_evaluation_protocol():
    agent, kw = make_agent(ENV_ID, "inverse")
    res = evaluate(ENV_ID, agent, n_episodes=2, env_kwargs=kw)
    ep = res.episodes[0]
    assert {"settled_error_mm", "success", "mean_error_mm", "final_error_mm"} <= set(ep)
    assert res.summary["settled_error_mm"] < 3.0
    rnd, _ = make_agent(ENV_ID, "random")
    assert evaluate(ENV_ID, rnd, n_episodes=1).summary["settled_error_mm"] > res.summary["settled_error_mm"]


def test_bad_arguments_are_named():
    for kwargs, name in (({"action_mode": "torque"}, "action_mode"), ({"max_pull": -1.0}, "max_pull"),
                         ({"steps_per_target": 0}, "steps_per_target"), ({"tip_noise_mm": -0.1}, "tip_noise_mm"),
                         ({"target_range": 1.5}, "target_range")):
        with pytest.raises(ValueError, match=name):
            _make(**kwargs)
    env = _make()
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"goal": 1})
    with pytest.raises(ValueError, match="history"):
        env.reset(seed=0, options={"history": "loaded"})
    with pytest.raises(ValueError, match="wire_angles"):
        axis_wires(dataclasses.replace(NotchedTubeParams(), wire_angles=(0.0, 1.0, 2.0, 3.0)))


def test_tip_noise_is_seeded():
    a = _make(tip_noise_mm=0.2)
    b = _make(tip_noise_mm=0.2)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    np.testing.assert_array_equal(oa, ob)
    clean = _make()
    oc, _ = clean.reset(seed=5)
    assert 0 < np.abs(oa[:3] - oc[:3]).max() < 2.0


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_configs_load_and_smoke_train(tmp_path, algo):
    assert load_hyperparams(algo, ENV_ID).n_timesteps >= 1e5
    assert load_hyperparams(algo, "cj_envs/NotchedTubeReachDelta-v0").n_timesteps >= 1e5
    assert load_hyperparams("td3", ENV_ID).n_timesteps >= 1e5
    if algo == "sac":
        overrides = {"learning_starts": 150, "batch_size": 32}
    else:
        overrides = {"n_steps": 64, "batch_size": 64, "n_envs": 2, "n_epochs": 2}
    run = train(algo, ENV_ID, seed=1, n_timesteps=200, log_dir=tmp_path, hyperparams=overrides)
    res = evaluate(ENV_ID, load_agent(run.run_dir), n_episodes=1)
    assert np.isfinite(res.episodes[0]["settled_error_mm"])


def test_success_bonus_is_a_separate_reward_term():
    env = _make(success_bonus=2.0)
    u = np.array([0.3, 0.3], dtype=np.float32)
    tip = _tip_from_rest(env, u)
    env.reset(seed=0, options={"history": "rest", "targets": [tip + [0.0, 0.0, 0.5]]})
    _, r, _, _, info = env.step(u)
    assert info["is_success"] and info["reward_success"] == 2.0
    assert r == pytest.approx(info["reward_dist"] + info["reward_ctrl"] + 2.0)
    plain = _make()
    plain.reset(seed=0, options={"history": "rest", "targets": [tip]})
    assert plain.step(u)[4]["reward_success"] == 0.0  # the registered IDs have no bonus
