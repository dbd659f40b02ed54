"""LatticeShape's cycle action modes (issue 14): one env step = one melt/bend/solidify cycle.

``action_mode="cycle"`` (``cj_envs/LatticeShapeCycles-v0``, MultiDiscrete) and ``"cycle_box"``
(Box): the cycle run inside the env with the flat modes' physics, the stop/freeze action, the
checks, the single/vector identity of ``cycle_box`` (``cycle`` is covered by the registry's
tests/test_vector_envs.py), and the planner's plan executed as cycles.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from vector_check import assert_matches_sync

import cj_envs  # noqa: F401
from cj_envs.agents.lattice_planner import LatticeCyclePlanner
from cj_envs.envs.lattice_shape import cycle_zones

ID = "cj_envs/LatticeShapeCycles-v0"


def test_spaces_and_registration():
    env = gym.make(ID)
    assert env.spec.max_episode_steps == 4
    assert env.action_space == gym.spaces.MultiDiscrete([4, 4, 4, 161])
    box = gym.make(ID, action_mode="cycle_box")
    assert box.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    assert env.observation_space == gym.make("cj_envs/LatticeShape-v0").observation_space


def test_cycle_zones():
    z = cycle_zones(np.array([[1, 2, 3], [0, 0, 0]]))
    assert z.tolist() == [[True, False, False, True, True, True], [False] * 6]


@pytest.mark.parametrize("mode", ["cycle", "cycle_box"])
def test_planned_cycles_freeze_the_target(mode):
    """The planner's one-segment cycles: every cycle ends frozen, the time runs 24 s a cycle, the
    last one succeeds (exactly for the continuous pull, within the tolerance for 0.05 mm levels)."""
    env = gym.make(ID, n_cycles=2, action_mode=mode)
    agent = LatticeCyclePlanner()
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        agent.reset(env, obs, info)
        for k in range(1, len(agent.plan) + 1):
            obs, reward, term, trunc, info = env.step(agent.act(obs))
            assert info["shape_frozen"] and info["t_s"] == 24.0 * k
            terms = sum(info[t] for t in ("reward_error", "reward_energy", "reward_time", "reward_success"))
            assert reward == pytest.approx(terms)
            assert 0.0 < info["heater_seconds"] < 24.0 * k * 6
        assert term and info["is_success"], info
        if mode == "cycle_box":
            assert info["tip_error_mm"] < 1e-3 and info["normal_error_deg"] < 1e-3


def test_stop_freezes_and_only_the_clock_runs():
    env = gym.make(ID, n_cycles=2)
    obs, _ = env.reset(seed=3)
    obs, _, _, _, info = env.step(np.array([2, 0, 0, 40]))  # melt segment 1's diagonal b, pull 2 mm
    assert info["segment_bends_rad"][0] < -0.1  # ω_1,2 bends negative
    before = obs.copy()
    obs, reward, term, trunc, info = env.step(np.array([0, 0, 0, 160]))  # stop: the pull is ignored
    np.testing.assert_array_equal(obs[env.unwrapped.obs_slices["shape"]], before[env.unwrapped.obs_slices["shape"]])
    assert info["heater_seconds"] == pytest.approx(env.unwrapped._heater_seconds)
    assert info["reward_energy"] == 0.0 and info["t_s"] == 48.0 and info["shape_frozen"]
    obs, _, term, trunc, _ = env.step(np.array([0, 0, 0, 0]))
    obs, _, term, trunc, _ = env.step(np.array([0, 0, 0, 0]))
    assert trunc and not term  # four cycles


def test_bad_actions_and_arguments_are_named():
    env = gym.make(ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="not in"):
        env.step(np.array([4, 0, 0, 0]))
    with pytest.raises(ValueError, match="integers"):
        env.step(np.array([1.0, 0.0, 0.0, 3.5]))
    box = gym.make(ID, action_mode="cycle_box")
    box.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        box.step(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="cycle_steps"):
        gym.make(ID, cycle_steps=5)
    with pytest.raises(TypeError, match="cycle_steps"):
        gym.make(ID, cycle_steps=24.0)
    with pytest.raises(ValueError, match="displacement"):
        gym.make(ID, backend_kwargs={"mode": "tension"})


def test_box_decoding_bins():
    env = gym.make(ID, action_mode="cycle_box").unwrapped
    sel, pull = env._decode_cycle_batch(np.array([[-1.0, -0.5, 0.0, 1.0], [0.49, 0.5, 1.0, -1.0]]))
    assert sel.tolist() == [[0, 1, 2], [2, 3, 3]]
    assert pull.tolist() == [8.0, 0.0]


def test_cycle_box_vector_matches_sync():
    assert_matches_sync(ID, num_envs=3, steps=9, reset_some_at=2, action_mode="cycle_box", n_cycles=2)
