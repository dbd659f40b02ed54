"""Arguments, actions and the clipping flag of the hybrid arm envs (issues 15 and 16).

Every numeric argument of a bad type or value is refused when the env is made, by an error that
names it; actions of the wrong shape or non-finite ones are refused naming the action and its
shape, out-of-range ones clipped; ``info["obs_clipped"]`` says when an observation was clipped.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.envs.hybrid_arm_reach import HybridArmReachEnv, HybridArmReachGoalEnv, HybridArmReachVectorEnv

gym.register_envs(cj_envs)

REACH = "cj_envs/HybridArmReach-v0"
IDS = [REACH, "cj_envs/HybridArmReachGoal-v0", "cj_envs/HybridArmReachGoalDense-v0"]

# kwargs > 0 (a length, an angle, a step)
POSITIVE = ["success_threshold_mm", "approach_tolerance_deg", "tension_step_n", "pitch_step_deg",
            "roll_step_deg", "insertion_step_mm", "pitch_range_deg", "max_tension"]
WEIGHTS = ["distance_weight", "orientation_weight"]  # >= 0
NOT_A_NUMBER = ["2.0", None, True, [1.0], np.ones(2)]
NOT_FINITE = [math.nan, math.inf, -math.inf]

CASES = (
    [(k, v, TypeError) for k in POSITIVE + WEIGHTS for v in NOT_A_NUMBER]
    + [(k, v, ValueError) for k in POSITIVE + WEIGHTS for v in NOT_FINITE + [-1.0]]
    + [(k, 0.0, ValueError) for k in POSITIVE]
    + [("max_tension", 2.0, ValueError),  # the pretension: no range left
       ("max_tension", 1.0, ValueError),
       ("pitch_range_deg", 120.0, ValueError),  # beyond the wrist's ±90°
       ("approach_tolerance_deg", 181.0, ValueError)]
    + [("marker_disks", v, TypeError) for v in ("5", 5, (5.0, 10), (5, "10"), (True,))]
    + [("marker_disks", v, ValueError) for v in ((), (-1,), (11,), (5, 12))]
    + [(k, v, TypeError) for k in ("approach_direction", "random_start") for v in ("False", 1, 0.0, None)]
    + [(k, v, TypeError) for k in ("action_mode", "reward_type") for v in (1, None)]
    + [("action_mode", "torque", ValueError), ("reward_type", "shaped", ValueError)]
    + [("backend_kwargs", v, TypeError) for v in ("tol", [("tol", 1e-6)], 3)]
    + [("backend", v, TypeError) for v in (1, None)]
    + [("params", "single_segment", TypeError)]
)
BACKEND_CASES = (
    [("tol", v, TypeError) for v in ("1e-6", None, True)]
    + [("tol", v, ValueError) for v in (0.0, -1e-6, math.nan, math.inf)]
    + [("max_iter", v, TypeError) for v in (50.0, "50", None, True)]
    + [("max_iter", v, ValueError) for v in (0, -3)]
    + [("gravity", v, TypeError) for v in ("False", 1, None)]
    + [("tip_load", v, ValueError) for v in ("down", [0.0, -1.0], [0.0, math.nan, 0.0], np.zeros((2, 3)))]
)


@pytest.mark.parametrize(("kwarg", "value", "error"), CASES,
                         ids=[f"{k}={v!r}" for k, v, _ in CASES])
def test_a_bad_kwarg_is_refused_naming_it(kwarg, value, error):
    with pytest.raises(error, match=kwarg):
        HybridArmReachEnv(**{kwarg: value})


@pytest.mark.parametrize(("key", "value", "error"), BACKEND_CASES,
                         ids=[f"{k}={v!r}" for k, v, _ in BACKEND_CASES])
def test_a_bad_backend_kwarg_is_refused_naming_it(key, value, error):
    with pytest.raises(error, match=rf"backend_kwargs\['{key}'\]"):
        HybridArmReachEnv(backend_kwargs={key: value})


def test_good_kwargs_of_other_number_types_are_taken():
    env = HybridArmReachEnv(success_threshold_mm=np.float32(1.5), max_tension=40, distance_weight=0,
                            marker_disks=np.array([3, 10]), pitch_range_deg=np.int64(45),
                            backend_kwargs={"tol": 1e-6, "max_iter": np.int64(40), "tip_load": (0, 0, -0.1)})
    assert env.success_threshold_mm == 1.5 and type(env.success_threshold_mm) is float
    assert env.command_high[0] == 40.0 and env.distance_weight == 0.0
    assert env.marker_disks == (3, 10) and all(type(k) is int for k in env.marker_disks)
    assert env.command_high[6] == pytest.approx(math.radians(45))
    assert env.backend.max_iter == 40 and np.allclose(env.backend.tip_load, [0, 0, -0.1])
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", IDS)
def test_actions_are_checked_and_clipped(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    for bad in (np.zeros(8), np.zeros((3, 3)), np.zeros((1, 9)), 0.0):
        with pytest.raises(ValueError, match=r"action must have shape \(9,\)"):
            env.step(bad)
    for bad in (["a"] * 9, None, {"a": 1}):
        with pytest.raises(ValueError, match=r"action must .*shape \(9,\)"):
            env.step(bad)
    for value in (math.nan, math.inf):
        a = np.zeros(9)
        a[3] = value
        with pytest.raises(ValueError, match="action must be finite"):
            env.step(a)
    # beyond the bounds: the same as at the bounds
    a = np.array([3.0, -7.0, 1.0, 0.5, 20.0, -1.0, 1e6, -2.0, 1.5])
    ref = gym.make(env_id)
    ref.reset(seed=0)
    env.reset(seed=0)
    o1, r1, *_ = env.step(a)
    o2, r2, *_ = ref.step(np.clip(a, -1, 1).astype(np.float32))
    if isinstance(o1, dict):
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k])
    else:
        np.testing.assert_array_equal(o1, o2)
    assert r1 == r2


@pytest.mark.parametrize("env_cls", [HybridArmReachEnv, HybridArmReachGoalEnv])
def test_obs_clipped_flags_a_target_beyond_the_bounds(env_cls):
    env = env_cls()
    _, info = env.reset(seed=0)
    assert info["obs_clipped"] is False
    _, _, _, _, info = env.step(np.zeros(9, dtype=np.float32))
    assert info["obs_clipped"] is False
    far = np.array([0.0, 0.0, 1000.0])  # beyond the reach: its observation entries are clipped
    obs, info = env.reset(seed=0, options={"target": far})
    assert info["obs_clipped"] is True and env.observation_space.contains(obs)
    if env_cls is HybridArmReachEnv:
        assert info["tip_error_mm"] > 700.0  # the info keeps the true error
    else:  # the goal env judges the goal vectors as observed (so compute_reward agrees): clipped
        assert info["tip_error_mm"] < 700.0
    _, _, _, _, info = env.step(np.zeros(9, dtype=np.float32))
    assert info["obs_clipped"] is True


def test_obs_clipped_in_the_vector_env_per_env():
    venv = HybridArmReachVectorEnv(num_envs=3)
    _, info = venv.reset(seed=0)
    assert info["obs_clipped"].dtype == bool and not info["obs_clipped"].any()
    _, info = venv.reset(seed=0, options={"target": [0.0, 0.0, 1000.0]})
    assert info["obs_clipped"].all()
    _, info = venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.zeros((3, 9), dtype=np.float32))
    assert info["obs_clipped"].dtype == bool and not info["obs_clipped"].any()
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.full((3, 9), np.nan))
