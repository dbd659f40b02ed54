"""Task logic of HelicalReach-v0 / HelicalReach2-v0 (the generic checks are in test_envs.py)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.agents.helical_inverse import HelicalInverseController
from cj_envs.evaluation import evaluate
from cj_envs.models import helical_joint as hj

gym.register_envs(cj_envs)
ONE, TWO = "cj_envs/HelicalReach-v0", "cj_envs/HelicalReach2-v0"


def _hold(env, forces, n=5):
    """Command fixed tensions (N) for n steps (enough for the 10 N/step slew)."""
    a = np.asarray(forces, dtype=float) / env.unwrapped.max_force
    for _ in range(n):
        out = env.step(a.astype(np.float32))
    return out


def test_default_is_tc4_and_material_is_an_argument():
    env = gym.make(ONE)
    assert env.unwrapped.params.material == "TC4"
    env = gym.make(ONE, material="CoCrMo")
    assert env.unwrapped.params == hj.HelicalJointParams.from_material("CoCrMo")
    two = gym.make(TWO, distal_material="In718")
    assert two.unwrapped.params.distal.material == "In718" and two.unwrapped.params.proximal.material == "18Ni300-HT"
    with pytest.raises(ValueError, match="material"):
        gym.make(ONE, material="steel")
    with pytest.raises(ValueError, match="not both"):
        gym.make(ONE, material="TC4", params=hj.HelicalJointParams())
    with pytest.raises(ValueError, match="action_mode"):
        gym.make(ONE, action_mode="velocity")
    with pytest.raises(ValueError, match="target"):
        gym.make(ONE, target="pose")  # the single joint has 2 DOF: position or direction
    with pytest.raises(ValueError, match="max_force"):
        gym.make(ONE, max_force=-1.0)


def test_spaces_do_not_depend_on_the_material_draw():
    env = gym.make(ONE, randomization="materials")
    obs_space = env.observation_space
    seen = set()
    for seed in range(8):
        _, info = env.reset(seed=seed)
        seen.add(info["randomized"]["material"])
        assert env.observation_space == obs_space
        assert env.unwrapped.params.material == info["randomized"]["material"]
    assert len(seen) > 1


def test_success_at_the_threshold():
    env = gym.make(ONE)
    _, info = env.reset(seed=0, options={"target_forces": [12.0, -5.0]})
    _, _, term, _, info = _hold(env, [12.0, -5.0])
    assert info["tip_error_mm"] < 1e-5 and info["is_success"] and not term  # float32 actions
    # 2 N off on one cable moves the tip by ~ (l_0/2)·(dθ/dF)·2 N ≈ 1.7 mm: a miss at 1 mm, a success at 3 mm
    _, _, _, _, info = _hold(env, [14.0, -5.0])
    assert 1.0 < info["tip_error_mm"] < 3.0 and not info["is_success"]
    loose = gym.make(ONE, success_threshold_mm=3.0)
    loose.reset(seed=0, options={"target_forces": [12.0, -5.0]})
    _, _, _, _, info = _hold(loose, [14.0, -5.0])
    assert info["is_success"]
    # the direction task judges the tip axis only
    d = gym.make(ONE, target="direction")
    d.reset(seed=0, options={"target_forces": [12.0, -5.0]})
    _, r, _, _, info = _hold(d, [12.0, -5.0])
    assert info["axis_error_deg"] < 1e-6 and info["is_success"]
    assert info["reward_distance"] == pytest.approx(-0.1 * info["axis_error_deg"])


def test_tension_slew_rate():
    env = gym.make(ONE)  # 200 N/s at 20 Hz: 10 N per step
    env.reset(seed=1, options={"target_forces": [0.0, 0.0]})
    f0 = env.unwrapped.backend.cable_forces()
    _, _, _, _, info = env.step(np.array([1.0, -1.0], dtype=np.float32))
    assert np.allclose(info["cable_forces_n"] - f0, [10.0, -10.0])
    _, _, _, _, info = _hold(env, [30.0, -30.0], n=3)
    assert np.allclose(info["cable_forces_n"], [30.0, -30.0])


def test_yielding_ends_the_episode_with_the_penalty():
    """AlSi10Mg yields at 10 N (the paper): full tension on one cable is plastic."""
    env = gym.make(ONE, material="AlSi10Mg")
    env.reset(seed=0)
    for _ in range(5):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if term:
            break
    assert term and not trunc and info["yielded"] and info["yield_ratio"] > 1.0
    assert info["reward_yield"] == -100.0 and r < -100.0
    assert env.unwrapped.episode_metrics([info])["yielded"] == 1.0
    assert env.unwrapped.episode_metrics([info])["success"] == 0.0


def test_targets_are_reachable_and_elastic():
    env = gym.make(ONE, material="316L", randomization="wide")  # 316L yields at 20 N of the 30 N range
    for seed in range(30):
        _, info = env.reset(seed=seed)
        f = info["target_forces_n"]
        p = env.unwrapped.params
        assert hj.yield_ratio(f[0], f[1], p) <= 0.9 + 1e-9
    two = gym.make(TWO, randomization="moderate")
    for seed in range(30):
        _, info = two.reset(seed=seed)
        cfg = hj.series_configuration(info["target_forces_n"], two.unwrapped.params)
        assert np.all(cfg.yield_ratio <= 0.9 + 1e-9) and np.all(np.abs(info["target_forces_n"]) <= 27.0 + 1e-9)


def test_displacement_mode_follows_eq_1():
    """Pulling one cable by ΔL bends the joint by ≈ 2ΔL/D (eq. 1), less the compression."""
    env = gym.make(ONE, action_mode="displacement")
    env.reset(seed=0, options={"target_forces": [5.0, 0.0]})
    base = env.unwrapped
    pull = 0.5 * base.max_pull
    for _ in range(10):
        _, _, _, _, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
    p = base.params
    assert base.backend.cable_pulls()[0] == pytest.approx(pull)
    theta = np.radians(info["bending_angles_deg"][0])
    y = hj.axial_compression(*info["cable_forces_n"], p)
    assert theta == pytest.approx(2 * (pull - y) / p.D, rel=1e-9)
    assert theta < hj.bending_angle_from_cable(pull, p)  # eq. (1) ignores the compression


def test_series_distal_cables_bend_the_proximal_joint():
    env = gym.make(TWO)
    env.reset(seed=0, options={"target_forces": [0.0, 0.0, 10.0, 0.0]})
    _, _, _, _, info = _hold(env, [0.0, 0.0, 20.0, 0.0])
    theta = info["bending_angles_deg"]
    assert theta[0] > 0 and theta[1] > theta[0]  # the stiffer proximal joint bends less


def test_series_solver_failure_keeps_the_state(monkeypatch):
    env = gym.make(TWO, action_mode="displacement")
    obs0, _ = env.reset(seed=0)
    # the tension solve fails (and returns garbage): the backend keeps its state and says so
    monkeypatch.setattr(hj, "series_forces_from_cable_pulls",
                        lambda pulls, params, taut=None: (np.full(pulls.shape, np.nan), np.zeros(len(pulls), bool)))
    obs, r, term, trunc, info = env.step(np.ones(4, dtype=np.float32))
    assert info["solver_failed"] and np.all(np.isfinite(obs)) and np.isfinite(r)
    np.testing.assert_array_equal(obs[:18], obs0[:18])  # the tip did not move
    assert env.unwrapped.episode_metrics([info])["solver_failures"] == 1.0


def test_reset_options_are_checked():
    env = gym.make(ONE)
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"goal": [0, 0, 40]})
    with pytest.raises(ValueError, match="target_forces"):
        env.reset(seed=0, options={"target_forces": [1.0, 2.0, 3.0]})


@pytest.mark.parametrize("env_id", [ONE, TWO])
def test_inverse_baseline_reaches_nominal_targets(env_id):
    res = evaluate(env_id, HelicalInverseController(), n_episodes=5)
    assert res.summary["success"] == 1.0 and res.summary["final_error_mm"] < 0.01
    assert res.summary["yielded"] == 0.0


def test_feedback_removes_the_model_error_of_a_randomized_print():
    """Open-loop inversion of the nominal model misses a stiffer/softer print; tip feedback does not."""
    kwargs = {"randomization": {"modulus": {"dist": "uniform", "low": 0.8, "high": 0.85}}}
    open_loop = evaluate(ONE, HelicalInverseController(), n_episodes=5, env_kwargs=kwargs).summary
    closed = evaluate(ONE, HelicalInverseController(feedback_gain=0.7), n_episodes=5, env_kwargs=kwargs).summary
    assert open_loop["final_error_mm"] > 1.0 and open_loop["success"] < 1.0
    assert closed["final_error_mm"] < 0.01 and closed["success"] == 1.0


def test_displacement_control_is_insensitive_to_the_modulus():
    """Eq. (1) is geometry: with pulls commanded, a 20 % softer print moves the tip little."""
    kwargs = {"action_mode": "displacement", "randomization": {"modulus": {"dist": "constant", "value": 0.8}}}
    res = evaluate(ONE, HelicalInverseController(), n_episodes=5, env_kwargs=kwargs).summary
    assert res["final_error_mm"] < 0.3


def test_stress_margin_keeps_the_baseline_elastic():
    env = gym.make(ONE, material="AlSi10Mg")
    agent = HelicalInverseController(feedback_gain=0.7)
    obs, info = env.reset(seed=3, options={"target_forces": [9.5, 0.0]})
    agent.reset(env, obs, info)
    for _ in range(20):
        obs, _, term, _, info = env.step(agent.act(obs))
        assert not term
    assert info["yield_ratio"] <= 0.97 + 1e-6


def test_params_field_replacement_reaches_the_backend():
    env = gym.make(ONE)
    soft = dataclasses.replace(env.unwrapped.params, E=64e3, G=24.1e3)
    env2 = gym.make(ONE, params=soft)
    env.reset(seed=0, options={"target_forces": [5.0, 0.0]})
    env2.reset(seed=0, options={"target_forces": [5.0, 0.0]})
    _, _, _, _, a = _hold(env, [10.0, 0.0])
    _, _, _, _, b = _hold(env2, [10.0, 0.0])
    assert b["bending_angles_deg"][0] > 1.5 * a["bending_angles_deg"][0]


def test_sb3_smoke_training(tmp_path):
    from cj_envs.training import load_agent, train

    run = train("sac", ONE, seed=0, n_timesteps=300, log_dir=tmp_path,
                hyperparams={"learning_starts": 100, "batch_size": 32})
    agent = load_agent(run.run_dir)
    res = evaluate(ONE, agent, n_episodes=1)
    assert np.isfinite(res.summary["final_error_mm"])


# ------------------------------------------------------------------------------------------
# cable friction and the tip load (issue 13): the defaults keep the paper's model
# ------------------------------------------------------------------------------------------

def _rollout(env_id, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(1)
    rewards = []
    for _ in range(12):
        obs, r, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        rewards.append(r)
    return obs, rewards


def test_defaults_reproduce_the_frictionless_unloaded_results():
    """Values recorded before cable friction and tip loads existed (μ = 0 and no load is that model)."""
    c = hj.JointCoefficients.of(hj.HelicalJointParams())
    f = np.array([[3.0, -7.5], [0.0, 0.0], [-12.0, 20.0], [25.0, 1e-9]])
    assert np.allclose(hj.joint_statics(f, c).tip_position, [
        [2.548263502740927, -6.370658756852318, 42.03042441088614], [0.0, 0.0, 43.15],
        [-9.383305848372556, 15.638843080620928, 36.1500415939193],
        [19.450148858348445, 7.780059543339378e-10, 35.53363364174981]], rtol=1e-14, atol=1e-14)
    f4 = np.array([[3.0, -7.5, 4.0, 2.0], [-10.0, 5.0, -6.0, 9.0]])
    assert np.allclose(hj.series_statics(f4, hj.SeriesCoefficients.of(hj.HelicalSeriesParams())).tip_position, [
        [9.767325308514756, -2.6729762248676723, 84.81826710086665],
        [-43.83326504689579, 13.850442594139249, 66.38106226789716]], rtol=1e-14, atol=1e-14)
    obs, rewards = _rollout(TWO)
    assert np.allclose(obs[:6], [29.78496551513672, 5.132054328918457, 78.60918426513672, 0.5437523126602173,
                                 0.0058151609264314175, 0.8392255902290344], rtol=1e-7)
    assert rewards[-1] == pytest.approx(-8.6660565311599, rel=1e-12)
    obs, rewards = _rollout(ONE, action_mode="displacement")
    assert np.allclose(obs[:6], [-3.042731523513794, -7.1469926834106445, 41.7612419128418, -0.14084741473197937,
                                 -0.3308328092098236, 0.9331192970275879], rtol=1e-7)
    assert rewards[-1] == pytest.approx(-0.2598743203407077, rel=1e-12)


def test_hung_weight_through_the_env_and_its_checks():
    """A 20 g weight on the horizontal TC4 joint (gravity along −x): the tip drops as the model's
    loaded chain says, targets are drawn under the load, and a reset option changes it per episode."""
    w = [-0.02 * 9.80665, 0.0, 0.0, 0.0, 0.0, 0.0]
    env = gym.make(ONE, tip_load=w, init_noise=0.0)
    obs, info = env.reset(seed=0, options={"target_forces": [0.0, 0.0]})
    expected = hj.loaded_statics(np.zeros((1, 2)), hj.HelicalJointParams(), np.array([w]))
    assert np.allclose(obs[:3], expected.tip_position[0], atol=1e-5)
    assert obs[0] < -2.5 and info["tip_error_mm"] < 1e-9  # the target is the loaded pose
    assert np.allclose(env.unwrapped.backend.tip_load(), w)
    obs, _ = env.reset(seed=0, options={"target_forces": [0.0, 0.0], "tip_load": np.zeros(6)})
    assert np.allclose(obs[:3], [0.0, 0.0, 43.15], atol=1e-6)
    obs, _ = env.reset(seed=0, options={"target_forces": [0.0, 0.0]})  # back to the kwarg's load
    assert obs[0] < -2.5
    with pytest.raises(ValueError, match="tip_load"):
        gym.make(ONE, tip_load=[1.0, 2.0])
    with pytest.raises(ValueError, match="action_mode='force'"):
        gym.make(ONE, tip_load=w, action_mode="displacement")


def test_randomized_cable_friction_reaches_the_backend():
    env = gym.make(ONE, randomization={"cable_mu": {"dist": "uniform", "low": 0.1, "high": 0.2}})
    _, info = env.reset(seed=0)
    mu = info["randomized"]["cable_mu"]
    assert 0.1 <= mu <= 0.2 and env.unwrapped.params.cable_mu == mu
    _hold(env, [20.0, 0.0])
    p = env.unwrapped.params
    assert np.allclose(env.unwrapped.backend.tip_position(), hj.tip_pose(20.0, 0.0, p)[:3, 3], atol=1e-9)
    assert env.unwrapped.backend.bending_angles()[0] < hj.bending_angle(20.0, 0.0, dataclasses.replace(p, cable_mu=0.0))
