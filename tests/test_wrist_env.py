"""The WristSuture task: references, observation layout, rewards, options and its baseline."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401
from cj_envs.agents.wrist_cascade import WristCascadeController
from cj_envs.envs.wrist_suture import Reference
from cj_envs.evaluation import evaluate
from cj_envs.models.pneumatic_wrist import elastic_force, wire_displacements

ID = "cj_envs/WristSuture-v0"
FORCE_ID = "cj_envs/WristSutureForce-v0"


def test_suture_reference_is_eq7_and_bend_is_eq6():
    t = np.linspace(0, 10, 41)
    q = Reference.parse("suture").q(t)
    np.testing.assert_allclose(np.degrees(q[:, 0]), 90 * np.sin(0.6 * np.pi * t), atol=1e-9)
    np.testing.assert_allclose(np.degrees(q[:, 1]), 60.0)
    q = Reference.parse("bend").q(t)
    np.testing.assert_allclose(q[:, 0], 0.0)
    np.testing.assert_allclose(np.degrees(q[:, 1]), 60 * np.sin(0.6 * np.pi * t), atol=1e-9)


def test_reference_dicts_and_errors():
    r = Reference.parse({"kind": "suture", "amplitude_deg": 30.0})
    assert r.amplitude_deg == 30.0 and r.level_deg == 60.0
    with pytest.raises(ValueError, match="amplitude"):
        Reference.parse({"amplitud_deg": 30.0})
    with pytest.raises(ValueError, match="unknown reference"):
        Reference.parse("circle")


def test_episode_is_ten_seconds_and_never_terminates():
    env = gym.make(ID)
    env.reset(seed=0)
    n, done = 0, False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(4, np.float32))
        assert not term
        n += 1
        done = trunc
    assert n == 500 and info["t"] == pytest.approx(10.0)


def test_observation_layout():
    env = gym.make(ID)
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    np.testing.assert_allclose(obs[0:4], base.backend.wire_positions(), atol=1e-5)
    np.testing.assert_allclose(obs[8:16], base.backend.gauge_pressures(), atol=1e-6)
    np.testing.assert_allclose(obs[16:20], 0.0)
    refs = obs[20:].reshape(base.n_preview + 1, 4)
    for j in range(base.n_preview + 1):
        expected = wire_displacements(base.reference.q(j * base.dt))
        np.testing.assert_allclose(refs[j], expected, atol=1e-5)
    a = np.array([0.1, -0.2, 0.3, -0.4], np.float32)
    obs, *_ = env.step(a)
    np.testing.assert_allclose(obs[16:20], a, atol=1e-7)


def test_reward_terms():
    env = gym.make(ID, tracking_weight=0.2, ctrl_weight=0.0, rate_weight=0.0)
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["reward_ctrl"] == 0.0 and info["reward_rate"] == 0.0
    assert r == pytest.approx(-0.2 * info["tracking_error_deg"])
    env = gym.make(ID, ctrl_weight=0.5, rate_weight=0.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(4, np.float32))
    assert info["reward_ctrl"] == pytest.approx(-0.5)


def test_tracking_errors_are_consistent():
    env = gym.make(ID, init_noise_deg=0.0)
    _, info = env.reset(seed=0)
    # start exactly on the reference
    assert info["tracking_error_deg"] == pytest.approx(0.0, abs=1e-9)
    assert info["delta_defined"]
    for _ in range(25):
        _, _, _, _, info = env.step(np.zeros(4, np.float32))
    # the reference moves on while the valves stay closed: δ error grows, θ stays
    assert abs(info["delta_error_deg"]) > 10
    e = info["tracking_error_deg"]
    th_ref = math.radians(info["q_ref_deg"][1])
    chord = 2 * th_ref * math.sin(math.radians(abs(info["delta_error_deg"])) / 2) / math.radians(1)
    assert e == pytest.approx(chord, rel=0.05)


def test_reset_options_and_unknown_options():
    env = gym.make(ID)
    _, info = env.reset(seed=0, options={"reference": "bend"})
    assert info["reference"]["kind"] == "bend"
    _, info = env.reset(seed=0)
    assert info["reference"]["kind"] == "suture"  # the option was for one episode
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"referense": "bend"})


def test_random_references_vary_with_the_seed():
    env = gym.make(ID, reference="random")
    refs = [env.reset(seed=s)[1]["reference"] for s in range(6)]
    assert len({(r["kind"], round(r["amplitude_deg"], 6)) for r in refs}) == 6
    for r in refs:
        assert r["frequency_hz"] <= 0.45


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"action_mode": "pressure"}, "action_mode"), ({"n_preview": -1}, "n_preview"),
     ({"control_frequency": 2000.0}, "control_frequency"), ({"tracking_weight": -1.0}, "tracking_weight"),
     ({"control_frequency": 30.0}, "whole multiple")],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ID, **kwargs)


def test_non_finite_action_is_an_error():
    env = gym.make(ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0], np.float32))


def test_force_mode_holds_the_pose_with_the_elastic_force():
    env = gym.make(FORCE_ID, init_noise_deg=0.0, reference={"kind": "suture", "amplitude_deg": 0.0})
    env.reset(seed=0)
    base = env.unwrapped
    q = base.backend.joint_position()
    a = (elastic_force(q, base.params) / base.params.max_force).astype(np.float32)
    for _ in range(25):
        _, _, _, _, info = env.step(a)
    assert info["tracking_error_deg"] < 0.5


def test_cascade_tracks_eq7_under_three_degrees():
    res = evaluate(ID, WristCascadeController(), n_episodes=1, env_kwargs={"action_mode": "force"})
    s = res.summary
    assert s["rmse_delta_deg"] < 3.0 and s["rmse_theta_deg"] < 3.0


def test_cascade_gains_are_what_it_was_built_with():
    assert WristCascadeController(kp=3, kd=0.2, v_eps=1, friction_ff=0.5).gains == {
        "kp": 3.0, "kd": 0.2, "v_eps": 1.0, "friction_ff": 0.5}


def test_cascade_refuses_valve_mode():
    env = gym.make(ID)
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="action_mode='force'"):
        WristCascadeController().reset(env, obs, info)


def test_randomization_changes_the_physics_not_the_spaces():
    a = gym.make(ID)
    b = gym.make(ID, randomization={"friction": {"dist": "constant", "value": 2.0}})
    assert a.observation_space == b.observation_space and a.action_space == b.action_space
    oa, _ = a.reset(seed=0)
    ob, info = b.reset(seed=0)
    assert info["randomized"] == {"friction": 2.0}
    assert b.unwrapped.params.mu == pytest.approx(1.8) and b.unwrapped.params.D == pytest.approx(1.6)
    np.testing.assert_allclose(oa[:8], ob[:8])  # same start pose
    act = np.array([0.5, 0.0, -0.5, 0.0], np.float32)
    for _ in range(10):
        oa, *_ = a.step(act)
        ob, *_ = b.step(act)
    assert not np.allclose(oa[:4], ob[:4])


def test_render_shows_the_pose():
    env = gym.make(ID, render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(20):
        env.step(np.array([1.0, 0.0, -1.0, 0.0], np.float32))
    f1 = env.render()
    assert f0.shape == (480, 720, 3)  # the 3D view and the angle traces
    assert np.mean(np.abs(f0.astype(int) - f1.astype(int))) > 0.5


def test_episode_metrics_of_perfect_and_biased_tracking():
    env = gym.make(ID).unwrapped
    infos = [{"tracking_error_deg": 0.0, "theta_error_deg": 0.0, "delta_error_deg": 0.0, "delta_defined": True}] * 5
    m = env.episode_metrics(infos)
    assert m["rmse_delta_deg"] == 0.0 and m["rmse_theta_deg"] == 0.0
    infos = [{"tracking_error_deg": 2.0, "theta_error_deg": -2.0, "delta_error_deg": 3.0, "delta_defined": True},
             {"tracking_error_deg": 2.0, "theta_error_deg": 2.0, "delta_error_deg": 0.0, "delta_defined": False}]
    m = env.episode_metrics(infos)
    assert m["rmse_delta_deg"] == 3.0 and m["rmse_theta_deg"] == 2.0 and m["max_tracking_error_deg"] == 2.0


@pytest.mark.parametrize("engine", ["numpy", "auto"])
def test_step_results_are_not_overwritten_by_later_steps(engine):
    # the env assembles observations in reused buffers and updates the backend state in place:
    # what a step returned must stay as it was
    env = gym.make(FORCE_ID, backend_kwargs={"engine": engine})
    obs0, _ = env.reset(seed=1)
    obs1, _, _, _, info1 = env.step(np.array([0.5, -0.5, 0.2, 0.0], np.float32))
    kept = (obs0.copy(), obs1.copy(), info1["q_deg"].copy(), info1["q_ref_deg"].copy())
    for _ in range(5):
        env.step(np.array([-0.5, 0.5, 0.0, 0.3], np.float32))
    for before, now in zip(kept, (obs0, obs1, info1["q_deg"], info1["q_ref_deg"]), strict=True):
        np.testing.assert_array_equal(before, now)
    assert obs1.dtype == np.float32 and not np.array_equal(obs0, obs1)
    assert isinstance(info1["tracking_error_deg"], float) and isinstance(info1["delta_defined"], bool)
