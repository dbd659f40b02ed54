"""Native vector envs of the helical joint (HelicalReachVectorEnv, HelicalReach2VectorEnv) against
SyncVectorEnv of the single env, in every action and target mode, with randomization and
terminations; and the batched model: statics and pull → tension solves equal the per-element ones."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from vector_check import assert_matches_sync

import cj_envs
from cj_envs.envs.helical_reach import HelicalReach2VectorEnv, HelicalReachVectorEnv
from cj_envs.models import helical_joint as hj
from cj_envs.models._params import stack_params
from cj_envs.models.helical_joint import HelicalJointParams, HelicalSeriesParams

gym.register_envs(cj_envs)
ONE, TWO = "cj_envs/HelicalReach-v0", "cj_envs/HelicalReach2-v0"
RNG = np.random.default_rng(11)


@pytest.mark.parametrize("autoreset_mode", ["next_step", "same_step"])
@pytest.mark.parametrize(("env_id", "kwargs"), [
    (ONE, {"action_mode": "force", "target": "position", "randomization": "wide"}),
    (ONE, {"action_mode": "displacement", "target": "direction", "randomization": "moderate"}),
    (ONE, {"action_mode": "force", "target": "direction", "material": "AlSi10Mg"}),  # yields: terminations
    (TWO, {"action_mode": "force", "target": "pose", "randomization": "wide"}),
    (TWO, {"action_mode": "displacement", "target": "position", "randomization": "moderate"}),
    (TWO, {"action_mode": "displacement", "target": "pose", "distal_material": "AlSi10Mg"}),
    # cable friction (per-env μ through the presets above) and a tip load (the loaded chain)
    (ONE, {"action_mode": "force", "target": "position", "tip_load": [0.2, -0.3, 0.1, 2.0, 0.0, -1.0],
           "randomization": "moderate"}),
    (TWO, {"action_mode": "force", "target": "pose", "tip_load": [0.0, -0.25, 0.0, 0.0, 0.0, 0.0]}),
])
def test_matches_sync(env_id, kwargs, autoreset_mode):
    assert_matches_sync(env_id, num_envs=4, steps=40, autoreset_mode=autoreset_mode, max_episode_steps=12,
                        **kwargs)


@pytest.mark.parametrize("env_id", [ONE, TWO])
def test_per_env_materials_match_the_single_env(env_id):
    """The material choice: per-env params with different materials (object fields in stack_params)."""
    assert_matches_sync(env_id, num_envs=5, steps=30, max_episode_steps=9, randomization="materials")


@pytest.mark.parametrize("env_id", [ONE, TWO])
def test_material_draws_match_the_single_env(env_id):
    native = gym.make_vec(env_id, num_envs=6, randomization="materials")
    sync = gym.make_vec(env_id, num_envs=6, vectorization_mode="sync", randomization="materials")
    _, i1 = native.reset(seed=3)
    _, i2 = sync.reset(seed=3)
    draws = i2["randomized"]
    assert set(i1["randomized"]) == set(draws)
    for name in draws:
        if name.startswith("_"):
            continue
        assert list(i1["randomized"][name]) == list(draws[name])
    assert len(set(draws[next(k for k in draws if not k.startswith("_"))])) > 1  # the envs differ
    native.close()
    sync.close()


def test_yield_terminates_some_envs_and_they_reset():
    """Full tension on AlSi10Mg yields within a few steps: those envs end, the next step resets them."""
    venv = gym.make_vec(ONE, num_envs=4, material="AlSi10Mg")
    venv.reset(seed=0)
    actions = np.zeros((4, 2), dtype=np.float32)
    actions[:2, 0] = 1.0  # envs 0 and 1 pull one cable fully (30 N > the 10 N yield), 2 and 3 rest
    ended = np.zeros(4, dtype=bool)
    for _ in range(5):
        obs, reward, term, trunc, info = venv.step(actions)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        ended |= term
        if term.any():
            assert np.all(info["reward_yield"][term] == -100.0) and np.all(info["yielded"][term])
            break
    assert ended[:2].all() and not ended[2:].any()
    obs, reward, term, trunc, info = venv.step(actions)  # next-step autoreset of the yielded envs
    assert np.all(reward[ended] == 0.0) and not term[ended].any()
    assert np.all(info["_target_forces_n"][ended]) and not np.any(info["_target_forces_n"][~ended])
    venv.close()


def test_vector_env_classes_and_errors():
    venv = gym.make_vec(ONE, num_envs=2)
    assert isinstance(venv.unwrapped, HelicalReachVectorEnv)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="unknown reset options"):
        venv.reset(options={"goal": 1})
    with pytest.raises(ValueError, match="target_forces"):
        venv.reset(options={"target_forces": [1.0, 2.0, 3.0]})
    obs, info = venv.reset(seed=0, options={"target_forces": [[5.0, 0.0], [0.0, -5.0]]})
    np.testing.assert_allclose(info["target_forces_n"], [[5.0, 0.0], [0.0, -5.0]])
    venv.close()
    two = gym.make_vec(TWO, num_envs=2)
    assert isinstance(two.unwrapped, HelicalReach2VectorEnv)
    two.close()


# ------------------------------------------------------------------------------------------
# the batched model: one implementation for the single env and the batch
# ------------------------------------------------------------------------------------------


def _joint_batch():
    ps = [HelicalJointParams.from_material(m) for m in ("TC4", "316L", "AlSi10Mg", "CoCrMo")]
    ps[1] = dataclasses.replace(ps[1], b=0.79, lambda_theta=1.3)
    return ps, stack_params(ps)


def _series_batch():
    s = HelicalSeriesParams()
    ps = [s, dataclasses.replace(s, modulus_factor=0.9, cable_offset=0.8, spacer_length=2.0),
          s.with_distal_material("In718"), dataclasses.replace(s, lambda_theta_factor=1.1, lambda_y_factor=0.95)]
    return ps, stack_params(ps)


def test_batched_joint_statics_equal_per_element_configurations():
    ps, stacked = _joint_batch()
    f = RNG.uniform(-30, 30, (4, 2))
    f[0] = 0.0  # the straight joint
    st = hj.joint_statics(f, hj.JointCoefficients.of(stacked))
    batch_cfg = hj.joint_configuration(f[:, 0], f[:, 1], stacked)
    for i, p in enumerate(ps):
        cfg = hj.joint_configuration(f[i, 0], f[i, 1], p)
        np.testing.assert_allclose(batch_cfg.tip[i], cfg.tip, atol=1e-12)
        np.testing.assert_allclose(st.tip_position[i], cfg.tip[:3, 3], atol=1e-12)
        np.testing.assert_allclose(st.tip_axis[i], cfg.tip[:3, 2], atol=1e-12)
        dL = cfg.cable_displacements
        pulled = [dL[0] if f[i, 0] >= 0 else -dL[2], dL[1] if f[i, 1] >= 0 else -dL[3]]
        np.testing.assert_allclose(st.pulled[i], pulled, atol=1e-12)
        assert st.yield_ratio[i] == pytest.approx(float(cfg.yield_ratio), rel=1e-12)
        assert st.theta[i] == pytest.approx(float(cfg.theta), rel=1e-12)
    np.testing.assert_array_equal(st.tip_position[0], [0.0, 0.0, ps[0].l_0])


def test_batched_series_statics_equal_per_element_configurations():
    ps, stacked = _series_batch()
    f = RNG.uniform(-25, 25, (4, 4))
    st = hj.series_statics(f, hj.SeriesCoefficients.of(stacked))
    batch_cfg = hj.series_configuration(f, stacked)
    batch_dL = hj.series_cable_displacements(f, stacked)
    for i, p in enumerate(ps):
        cfg = hj.series_configuration(f[i], p)
        np.testing.assert_allclose(batch_cfg.tip[i], cfg.tip, atol=1e-12)
        np.testing.assert_allclose(st.tip_position[i], cfg.tip[:3, 3], atol=1e-10)
        np.testing.assert_allclose(st.tip_axis[i], cfg.tip[:3, 2], atol=1e-12)
        np.testing.assert_allclose(st.proximal_end[i], cfg.proximal_tip[:3, 3], atol=1e-10)
        np.testing.assert_allclose(st.yield_ratio[i], cfg.yield_ratio, rtol=1e-12)
        dL = hj.series_cable_displacements(f[i], p)
        np.testing.assert_allclose(batch_dL[i], dL, atol=1e-12)
        pulled = [dL[plus] if f[i, j] >= 0 else -dL[minus]
                  for j, (plus, minus) in enumerate([(0, 2), (1, 3), (4, 6), (5, 7)])]
        np.testing.assert_allclose(st.pulled[i], pulled, atol=1e-12)


def test_batched_pull_solve_equals_per_element_solves():
    ps, stacked = _series_batch()
    pulls = RNG.uniform(-3.0, 3.0, (4, 4))
    forces, ok = hj.series_forces_from_cable_pulls(pulls, stacked)
    assert ok.all()
    for i, p in enumerate(ps):
        f_i, ok_i = hj.series_forces_from_cable_pulls(pulls[i], p)
        assert ok_i
        np.testing.assert_allclose(forces[i], f_i, atol=1e-10)
    # a warm start (right, wrong or partly right) changes the rounds, not the solution
    for guess in (np.abs(forces) > 0, np.zeros((4, 4), bool), RNG.random((4, 4)) < 0.5):
        warm, ok = hj.series_forces_from_cable_pulls(pulls, stacked, taut=guess)
        assert ok.all()
        np.testing.assert_allclose(warm, forces, atol=1e-10)
    # the one-joint closed form with stacked params
    jps, jstacked = _joint_batch()
    u = RNG.uniform(-3.0, 3.0, (4, 2))
    fx, fy = hj.forces_from_cable_pulls(u[:, 0], u[:, 1], jstacked)
    for i, p in enumerate(jps):
        np.testing.assert_allclose([fx[i], fy[i]], hj.forces_from_cable_pulls(u[i, 0], u[i, 1], p), atol=1e-12)


def test_a_failed_solve_leaves_the_other_envs_alone():
    """A degenerate element (zero compliance: A singular) fails alone, with zero forces, never NaN."""
    _, stacked = _series_batch()
    coef = hj.SeriesCoefficients.of(stacked)
    zero = np.array([1.0, 0.0, 1.0, 1.0])

    def rigid_in_env_1(joint):
        return dataclasses.replace(joint, axial_compliance=np.broadcast_to(joint.axial_compliance, 4) * zero,
                                   lever=np.broadcast_to(joint.lever, 4) * zero)

    broken = dataclasses.replace(coef, proximal=rigid_in_env_1(coef.proximal), distal=rigid_in_env_1(coef.distal))
    pulls = RNG.uniform(0.5, 2.0, (4, 4))
    good, ok_good = hj.series_forces_from_cable_pulls(pulls, coef)
    forces, ok = hj.series_forces_from_cable_pulls(pulls, broken)
    assert ok_good.all() and ok.tolist() == [True, False, True, True]
    assert np.all(np.isfinite(forces)) and np.all(forces[1] == 0.0)
    np.testing.assert_allclose(forces[ok], good[ok], atol=1e-12)


def test_vector_backend_keeps_failed_envs_and_steps_the_others(monkeypatch):
    """A failed pull solve in one env of the batch keeps that env's state; the others move."""
    venv = gym.make_vec(TWO, num_envs=3, action_mode="displacement")
    venv.reset(seed=0)
    batch = venv.unwrapped.batch
    before = batch.forces.copy()
    real = hj.series_forces_from_cable_pulls

    def fail_env_1(pulls, params, taut=None):
        forces, ok = real(pulls, params, taut=taut)
        forces[1], ok[1] = np.nan, False
        return forces, ok

    monkeypatch.setattr(hj, "series_forces_from_cable_pulls", fail_env_1)
    obs, reward, term, trunc, info = venv.step(np.full((3, 4), 0.5, dtype=np.float32))
    assert info["solver_failed"].tolist() == [False, True, False]
    np.testing.assert_array_equal(batch.forces[1], before[1])
    assert not np.allclose(batch.forces[[0, 2]], before[[0, 2]])
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    venv.close()


def test_batched_reset_draws_are_the_uniform_calls_bit_for_bit():
    """The reset draws one ``rng.random(k)`` per env and maps it as ``uniform`` does: the same
    doubles as k separate ``rng.uniform(low, high)`` calls from the same generator."""
    from cj_envs.envs.helical_reach import HelicalReachEnv

    for seed in range(5):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        unit = HelicalReachEnv._unit_draws([a], 6)[0]
        expected = [b.uniform(), b.uniform(-np.pi, np.pi), *b.uniform(-0.05, 0.05, 4)]
        got = [unit[0], HelicalReachEnv._uniform(unit[1], -np.pi, np.pi),
               *HelicalReachEnv._uniform(unit[2:], -0.05, 0.05)]
        assert [float(x).hex() for x in got] == [float(x).hex() for x in expected]
        assert a.random() == b.random()  # and the generators are left in the same state
