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


def _problems(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    nominal = HybridArmParams()
    params = [dataclasses.replace(nominal, backbone_E=nominal.backbone_E * rng.uniform(0.7, 1.3),
                                  wiring_radius=rng.uniform(4.8, 5.2), payload_mass=rng.uniform(0.0, 20.0),
                                  disk_mass=rng.uniform(2.0, 2.8)) for _ in range(n)]
    tensions = rng.uniform(2.0, 18.0, (n, nominal.n_shafts))
    wrist = np.stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-3.0, 3.0, n), rng.uniform(0.0, 1.0, n)], axis=-1)
    insertion = rng.uniform(0.0, 60.0, n)
    tip_load = rng.normal(scale=0.05, size=(n, 6))
    return params, tensions, wrist, insertion, tip_load


def _assert_same(batch_state, i, single):
    np.testing.assert_allclose(batch_state.disk_positions[i], single.disk_positions, atol=1e-9)
    np.testing.assert_allclose(batch_state.tip_frame[i], single.tip_frame, atol=1e-9)
    np.testing.assert_allclose(batch_state.jaw_points[i], single.jaw_points, atol=1e-9)
    assert batch_state.converged[i] == single.converged
    assert batch_state.iterations[i] == single.iterations


def test_batched_solve_equals_per_problem_solves():
    params, tensions, wrist, insertion, tip_load = _problems(6)
    batch = solve_statics_batch(tensions, stack_params(params), wrist=wrist, insertion=insertion, tip_load=tip_load)
    assert batch.converged.all() and np.all(batch.residual <= 1e-6)
    singles = [solve_statics(tensions[i], params[i], wrist=wrist[i], insertion=insertion[i], tip_load=tip_load[i])
               for i in range(6)]
    for i, single in enumerate(singles):
        _assert_same(batch, i, single)
    # warm-started steps: each problem from its own shape and inverse Jacobian
    nudged = tensions * 1.05
    warm = solve_statics_batch(nudged, stack_params(params), wrist=wrist, insertion=insertion, tip_load=tip_load,
                               guess=batch)
    for i, single in enumerate(singles):
        alone = solve_statics(nudged[i], params[i], wrist=wrist[i], insertion=insertion[i], tip_load=tip_load[i],
                              guess=single)
        _assert_same(warm, i, alone)
        assert 0 < alone.iterations < 10


def test_a_failing_problem_does_not_disturb_the_others():
    params, tensions, wrist, insertion, tip_load = _problems(5, seed=1)
    stacked = stack_params(params)
    good = solve_statics_batch(tensions, stacked, wrist=wrist, insertion=insertion)
    guess = good.curvatures.copy()
    guess[2] = 0.25  # rad/mm: φ = 3 rad per unit, far from any equilibrium
    hard = solve_statics_batch(tensions, stacked, wrist=wrist, insertion=insertion, guess=guess, max_iter=2)
    alone = solve_statics(tensions[2], params[2], wrist=wrist[2], insertion=insertion[2], guess=guess[2], max_iter=2)
    _assert_same(hard, 2, alone)
    assert np.all(np.isfinite(hard.disk_positions)) and np.all(np.isfinite(hard.residual))
    assert np.all(np.isfinite(hard.inverse_jacobian[2]))
    for i in (0, 1, 3, 4):  # already at their equilibria: untouched by problem 2's trouble
        assert hard.converged[i] and hard.iterations[i] == 0
        np.testing.assert_array_equal(hard.curvatures[i], good.curvatures[i])
    # with no iterations left at all, every problem reports failure, with finite shapes
    none = solve_statics_batch(tensions, stacked, wrist=wrist, tol=1e-300, max_iter=1)
    assert not none.converged.any() and np.all(np.isfinite(none.residual)) and np.all(none.residual > 0)
    assert np.all(np.isfinite(none.disk_positions))


def test_batched_solve_checks_its_inputs():
    p = HybridArmParams()
    t = np.full((3, 6), 2.0)
    with pytest.raises(ValueError, match="insertion"):
        solve_statics_batch(t, p, insertion=[0.0, 61.0, 0.0])
    with pytest.raises(ValueError, match="wrist"):
        solve_statics_batch(t, p, wrist=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="guess"):
        solve_statics_batch(t, p, guess=np.zeros((3, 4, 2)))
    with pytest.raises(ValueError, match="inverse_jacobian"):
        solve_statics_batch(t, p, inverse_jacobian=np.zeros((3, 4, 4)))
    with pytest.raises(ValueError, match="share disks_per_segment"):
        solve_statics_batch(t[:2], stack_params([p, dataclasses.replace(p, disks_per_segment=(4, 6))]))
    with pytest.raises(ValueError, match="with_batched_fields|admissible"):
        p.with_batched_fields(backbone_E=[60e3, -1.0])


def test_vector_env_reports_solver_failure_per_env():
    env = gym.make_vec(REACH, num_envs=3, vectorization_mode="vector_entry_point")
    obs0, _ = env.reset(seed=4)
    base = env.unwrapped
    base._solver["max_iter"], base._solver["tol"] = 1, 1e-300  # no solve can converge now
    obs1, reward, _, _, info = env.step(np.full((3, 9), 0.8, dtype=np.float32))
    assert info["solver_failed"].all() and np.all(np.isfinite(info["solver_residual"]))
    np.testing.assert_array_equal(obs1, obs0)  # every arm kept its shape and set point
    assert np.all(np.isfinite(reward))
    env.close()
