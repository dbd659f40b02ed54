"""The native vector env of the notched tube and the batched statics it steps.

``NotchedTubeReachVectorEnv`` must give, env by env, what ``SyncVectorEnv`` of the single env
gives on the same seeds and actions (both action modes, randomized params, tip noise, holds
ending inside the episode, episodes ending at different times); the batched ``solve_statics``
must give each element its own single solve, failures included.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from vector_check import assert_matches_sync

import cj_envs  # noqa: F401
from cj_envs.backends.notched_tube import AnalyticNotchedTubeBatch
from cj_envs.envs.notched_tube_reach import NotchedTubeReachVectorEnv
from cj_envs.models import notched_tube as nt
from cj_envs.models._params import stack_params

P0 = nt.NotchedTubeParams()
IDS = ["cj_envs/NotchedTubeReach-v0", "cj_envs/NotchedTubeReachDelta-v0"]


@pytest.mark.parametrize("autoreset_mode", ["next_step", "same_step"])
@pytest.mark.parametrize("env_id, randomization", [(IDS[0], "moderate"), (IDS[1], "wide")])
def test_matches_sync_vector_env(env_id, randomization, autoreset_mode):
    # holds of 4 steps (a target drawn inside the episode), episodes of 9 steps, half the envs
    # reset at step 5: episodes end at different steps; tip noise drawn at every step
    assert_matches_sync(env_id, num_envs=4, steps=24, autoreset_mode=autoreset_mode, max_episode_steps=9,
                        randomization=randomization, steps_per_target=4, tip_noise_mm=0.05)


def test_matches_sync_from_rest_without_randomization():
    assert_matches_sync(IDS[0], num_envs=3, steps=14, max_episode_steps=6, reset_some_at=3)


def test_reset_options_and_seeding():
    venv = gym.make_vec(IDS[0], num_envs=3, max_episode_steps=20)
    single = gym.make(IDS[0])
    target = np.array([5.0, -3.0, 140.0])
    obs, info = venv.reset(seed=11, options={"history": "rest", "targets": [target]})
    np.testing.assert_allclose(obs[:, 3:6], np.tile(target, (3, 1)), atol=1e-4)
    np.testing.assert_array_equal(obs[:, 9:11], 0.0)
    o1, _ = single.reset(seed=12, options={"history": "rest", "targets": [target]})
    np.testing.assert_array_equal(obs[1], o1)  # env i is seeded with seed + i
    with pytest.raises(ValueError, match="unknown reset options"):
        venv.reset(seed=0, options={"goal": 1})
    venv.close()


def test_only_the_analytic_backend_is_batched():
    with pytest.raises(ValueError, match="analytic"):
        NotchedTubeReachVectorEnv(2, backend="mujoco")


def test_batched_solve_equals_single_solves_with_stacked_params():
    params = [P0, dataclasses.replace(P0, mu=0.2, E=55e3), dataclasses.replace(P0, beam_thickness=0.62),
              dataclasses.replace(P0, wire_radius=4.1)]
    rng = np.random.default_rng(3)
    pulls = np.zeros((4, 4))
    pulls[:, :2] = rng.uniform(0.0, 14.0, (4, 2))
    stacked = stack_params(params)
    assert np.shape(stacked.EI) == (4,)
    batch = nt.solve_statics(pulls, stacked)
    warm_pulls = pulls * 0.6  # released: some segments stick
    warm = nt.solve_statics(warm_pulls, stacked, batch)
    for i, p in enumerate(params):
        one = nt.solve_statics(pulls[i], p)
        again = nt.solve_statics(warm_pulls[i], p, one)
        for got, ref in ((batch, one), (warm, again)):
            np.testing.assert_allclose(got.tip_pose[i], ref.tip_pose, rtol=0, atol=1e-12)
            np.testing.assert_allclose(got.segment_tension[i], ref.segment_tension, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(got.slip[i], ref.slip)
            assert got.converged[i] and ref.converged
    assert not np.allclose(batch.tip_position[0], batch.tip_position[1])  # the params did differ
    assert (warm.slip == 0).any()
    with pytest.raises(ValueError, match="broadcast"):
        nt.solve_statics(np.zeros((3, 4)), stacked)


def test_a_failed_element_does_not_disturb_the_others_and_is_not_nan():
    hard = dataclasses.replace(P0, mu=1.0)
    params = stack_params([P0, hard, dataclasses.replace(P0, E=70e3)])
    pulls = np.array([[12.0, 5.0, 0, 0], [100.0, 60.0, 0, 0], [3.0, 0, 0, 9.0]])
    batch = nt.solve_statics(pulls, params, max_iter=40)
    assert batch.converged.tolist() == [True, False, True]
    assert np.all(np.isfinite(batch.tip_pose)) and np.all(np.isfinite(batch.residual))
    assert batch.residual[1] > 1e-3
    for i, p in ((0, P0), (2, dataclasses.replace(P0, E=70e3))):
        one = nt.solve_statics(pulls[i], p, max_iter=40)
        np.testing.assert_allclose(batch.tip_pose[i], one.tip_pose, rtol=0, atol=1e-12)
    # the batch backend keeps the failed tube's previous equilibrium, and only that one's
    tubes = AnalyticNotchedTubeBatch(params, 3, max_iter=40)
    tubes.step(np.array([[5.0, 0, 0, 0], [5.0, 0, 0, 0], [5.0, 0, 0, 0]]))
    before = tubes.state.tip_position.copy()
    tubes.step(pulls)
    assert tubes.converged.tolist() == [True, False, True]
    np.testing.assert_array_equal(tubes.state.tip_position[1], before[1])
    np.testing.assert_array_equal(tubes.state.wire_pull[1], [5.0, 0, 0, 0])
    np.testing.assert_allclose(tubes.state.tip_position[0], batch.tip_position[0], atol=1e-6)
    assert not np.allclose(tubes.state.tip_position[2], before[2])


def test_vector_env_reports_a_failed_solve_per_env():
    # without the tube's weight, which takes a few sweeps to settle even at rest
    venv = gym.make_vec(IDS[0], num_envs=2, backend_kwargs={"max_iter": 1},
                        params=dataclasses.replace(P0, gravity_accel=0.0))
    venv.reset(seed=0, options={"history": "rest"})
    obs, reward, term, trunc, info = venv.step(np.array([[0.8, 0.4], [0.0, 0.0]], dtype=np.float32))
    # a pull needs more than one sweep; holding the unloaded tube at rest converges in one
    assert info["solver_failed"].tolist() == [True, False]
    np.testing.assert_array_equal(obs[0, 9:11], [0.0, 0.0])
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    venv.close()
