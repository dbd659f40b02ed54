"""Native vector envs of the hybrid-arm reach task and the batched statics solver behind them."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from vector_check import assert_matches_sync

import cj_envs
from cj_envs.models._params import stack_params
from cj_envs.models.hybrid_arm import HybridArmParams, solve_statics, solve_statics_batch

gym.register_envs(cj_envs)

REACH = "cj_envs/HybridArmReach-v0"
GOAL = "cj_envs/HybridArmReachGoal-v0"
GOAL_DENSE = "cj_envs/HybridArmReachGoalDense-v0"


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        (REACH, {"randomization": "moderate"}),
        (REACH, {"randomization": "wide", "action_mode": "absolute", "random_start": True}),
        (GOAL, {"randomization": "moderate", "approach_direction": True}),
        (GOAL_DENSE, {"randomization": "wide"}),
    ],
    ids=["reach-moderate", "reach-wide-absolute-random-start", "goal-approach", "goal-dense-wide"],
)
def test_native_vector_env_matches_sync(env_id, kwargs, mode):
    assert_matches_sync(env_id, num_envs=4, steps=24, autoreset_mode=mode, max_episode_steps=9, **kwargs)
