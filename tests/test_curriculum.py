"""The goal-tolerance curriculum (a training-only zoo env_wrapper)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401
from cj_envs.curriculum import GoalToleranceCurriculum, tolerance_at
from cj_envs.training import _training_only, load_hyperparams

ENV = "cj_envs/HybridArmReachGoal-v0"


def test_tolerance_is_geometric_from_start_to_end():
    kw = {"start_mm": 20.0, "end_mm": 2.0, "steps": 100}
    assert tolerance_at(0, **kw) == 20.0 and tolerance_at(100, **kw) == 2.0 and tolerance_at(10**6, **kw) == 2.0
    assert tolerance_at(50, **kw) == pytest.approx(math.sqrt(20.0 * 2.0))  # halfway: the geometric mean
    assert tolerance_at(25, **kw) == pytest.approx(20.0 * 0.1 ** 0.25)


def test_the_wrapper_sets_the_threshold_at_resets_and_the_reward_follows():
    env = GoalToleranceCurriculum(gym.make(ENV), start_mm=20.0, end_mm=2.0, steps=150)
    _, info = env.reset(seed=0)
    assert info["success_threshold_mm"] == 20.0
    for _ in range(100):
        _, _, _, truncated, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert info["success_threshold_mm"] == 20.0  # unchanged within the episode
    _, info = env.reset(seed=1)
    assert info["success_threshold_mm"] == pytest.approx(20.0 * 0.1 ** (100 / 150))
    # HER's relabelled rewards use the threshold of the moment: 5 mm away is a success at 20 mm, not at 2 mm
    goal = np.zeros(3, dtype=np.float32)
    away = np.array([5.0, 0.0, 0.0], dtype=np.float32)
    env.unwrapped.success_threshold_mm = 20.0
    assert env.unwrapped.compute_reward(away, goal, {}) == 0.0
    env.unwrapped.success_threshold_mm = 2.0
    assert env.unwrapped.compute_reward(away, goal, {}) == -1.0
    env.close()


def test_bad_arguments_and_envs_without_a_threshold():
    for kw, match in (({"start_mm": 0.0}, "start_mm"), ({"end_mm": math.nan}, "end_mm"), ({"steps": 0}, "steps"),
                      ({"steps": 10.5}, "steps")):
        with pytest.raises(ValueError, match=match):
            GoalToleranceCurriculum(gym.make(ENV), **kw)
    with pytest.raises(ValueError, match="success_threshold_mm"):
        GoalToleranceCurriculum(gym.make("cj_envs/WristSuture-v0"))


def test_the_shipped_tqc_entry_uses_it_for_training_only():
    hp = load_hyperparams("tqc", ENV)
    (path, kw), = hp.env_wrapper
    assert path == "cj_envs.curriculum.GoalToleranceCurriculum" and kw == {"start_mm": 20.0, "end_mm": 2.0,
                                                                          "steps": 40000}
    assert _training_only(GoalToleranceCurriculum)  # load_agent leaves it out: the policy is judged at 2 mm
