"""The MuJoCo backend of the Field's-metal lattice (issue 11, L): env checkers, spaces,
determinism, the MJCF's kinematics against the product of exponentials, a short cross-validation
of the statics (Fig. 1 cases of paper 004) against the analytic model, locks toggled and re-armed
by successive melting, refusals, frames. The full tables: scripts/bench_mujoco_lattice.py."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends import available_backends, make_backend
from cj_envs.models import fm_lattice as fl
from cj_envs.models.mjcf.lattice import AXIS_JOINTS, lattice_mjcf

mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed (pip install cj_envs[mujoco])")

IDS = ("cj_envs/LatticeShape-v0", "cj_envs/LatticeShapeDiscrete-v0")
P = fl.LatticeParams()


def test_registered_with_its_extra():
    from cj_envs.backends import _REQUIRES

    assert "mujoco" in available_backends("lattice")
    assert _REQUIRES[("lattice", "mujoco")] == "mujoco"


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_spaces_and_determinism(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, backend="mujoco")
    analytic = gym.make(env_id)
    assert env.observation_space == analytic.observation_space
    assert env.action_space == analytic.action_space
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=True)
    sb3_check(env.unwrapped, warn=True)

    def rollout(seed):
        e = gym.make(env_id, backend="mujoco")
        obs, _ = e.reset(seed=seed)
        e.action_space.seed(seed)
        out = [obs]
        for _ in range(4):
            out.append(e.step(e.action_space.sample())[0])
        return np.array(out)

    a, b = rollout(5), rollout(5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, rollout(6))


def test_kinematics_is_the_product_of_exponentials():
    m = mujoco.MjModel.from_xml_string(lattice_mjcf(P))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    for _ in range(10):
        axes = rng.integers(0, 4, 3)
        angles = rng.uniform(-1.4, 1.4, 3) * (axes > 0)
        d.qpos[:] = 0.0
        for i, k in enumerate(axes):
            if k:
                d.qpos[m.jnt_qposadr[m.joint(AXIS_JOINTS[i][k - 1]).id]] = angles[i]
                if k < 3:
                    d.qpos[m.jnt_qposadr[m.joint(f"seg{i}_flap{k}_hinge").id]] = angles[i]
        mujoco.mj_kinematics(m, d)
        v = np.array([d.site_xpos[m.site(f"v{j}").id] for j in range(fl.N_VERTICES)]) * 1e3
        np.testing.assert_allclose(v, fl.vertices(axes, angles, P), atol=1e-9)


@pytest.mark.parametrize("axes", [(3, 3, 3), (1, 1, 1), (2, 0, 1)])  # Fig. 1 (a), (b), (c)
def test_fig1_cases_match_the_analytic_statics(axes):
    be = make_backend("lattice", "mujoco", P)
    be.equilibrium(axes, 2.0)
    assert be.settle_info()["settled"]
    st = fl.solve_displacement(axes, 2.0, P)
    shape = fl.lattice_shape(axes, st.angles, P)
    assert np.abs(be.vertex_positions() - shape.vertices).max() < 0.01 * 60.0 / 100  # 0.01 % of the length
    assert abs(be.tendon_tension() - float(st.tension)) < 0.01 * float(st.tension)
    assert abs(be.tendon_displacement() - 2.0) < 1e-3
    tb = make_backend("lattice", "mujoco", P, mode="tension")
    tb.equilibrium(axes, 1.0)
    shape = fl.lattice_shape(axes, fl.solve_tension(axes, 1.0, P).angles, P)
    assert np.abs(tb.vertex_positions() - shape.vertices).max() < 0.01


def test_stall_beyond_the_reach_is_the_stall_equilibrium():
    be = make_backend("lattice", "mujoco", P)
    be.equilibrium((1, 0, 0), 5.0)  # beyond one diagonal crease's reach (≈ 1.5 mm)
    st = fl.solve_displacement((1, 0, 0), 5.0, P)
    assert be.tendon_saturated() and st.saturated
    assert be.tendon_tension() == pytest.approx(P.tendon_force_max)
    assert abs(be.joint_angles()[0, 0] - st.angles[0]) < 1e-3  # not turned on round past the reach


def test_locks_toggle_and_rearm_on_solidification():
    """Melt segment 0's transverse axis, pull, let it solidify: its lock is re-armed at the bend, which
    stays when the tendon lets go; the env-level step agrees with the analytic backend throughout."""
    mj = make_backend("lattice", "mujoco", P, dt=1.0)
    an = make_backend("lattice", "analytic", P, dt=1.0)
    assert mj.lock_state()["active"].all()
    heat = np.array([1, 1, 0, 0, 0, 0, 2.0])
    for _ in range(10):
        mj.step(heat)
        an.step(heat)
    assert list(mj.compliant_axes()) == [3, 0, 0]
    locks = mj.lock_state()
    assert not locks["active"][0, 2] and locks["active"][0, :2].all() and locks["active"][1:].all()
    bend = mj.joint_angles()[0, 2]
    assert bend > 0.3
    cool = np.array([0, 0, 0, 0, 0, 0, 2.0])
    for _ in range(25):
        mj.step(cool)
        an.step(cool)
    assert list(mj.compliant_axes()) == [0, 0, 0]
    locks = mj.lock_state()
    assert locks["active"].all() and locks["angle"][0, 2] == pytest.approx(bend, abs=1e-9)
    assert mj.reference().axes == (3, 0, 0)
    for _ in range(2):  # the tendon lets go: the frozen bend stays
        mj.step(np.zeros(7))
        an.step(np.zeros(7))
    assert mj.joint_angles()[0, 2] == pytest.approx(bend, abs=1e-6)
    np.testing.assert_allclose(mj.vertex_positions(), an.vertex_positions(), atol=0.01)
    # within the soft locks of the solid segments (~1e-4 rad under the tendon)
    assert mj.reference().bends[0] == pytest.approx(an.reference().bends[0], abs=5e-4)


CHANNEL = fl.LatticeParams(tendon_routing="channel")


def test_channel_routing_is_a_fixed_tendon_with_the_analytic_length():
    """In a channel the tendon's length is L_flat − Σ h ω_x θ: MuJoCo's fixed tendon (plus its
    offset) gives the analytic length at random bends; the visual path is drawn, not driven."""
    from cj_envs.models.mjcf.lattice import tendon_length_offset

    m = mujoco.MjModel.from_xml_string(lattice_mjcf(CHANNEL))
    d = mujoco.MjData(m)
    assert m.tendon("tendon").id is not None and m.tendon("tendon_path").id is not None
    assert m.actuator("pull").trnid[0] == m.tendon("tendon").id
    rng = np.random.default_rng(3)
    for _ in range(5):
        axes = rng.integers(1, 4, 3)
        angles = rng.uniform(-1.2, 1.2, 3)
        d.qpos[:] = 0.0
        for i, k in enumerate(axes):
            d.qpos[m.jnt_qposadr[m.joint(AXIS_JOINTS[i][k - 1]).id]] = angles[i]
        mujoco.mj_forward(m, d)
        length = (d.ten_length[m.tendon("tendon").id] + tendon_length_offset(CHANNEL)) * 1e3
        assert length == pytest.approx(fl.tendon_length(axes, angles, CHANNEL), abs=1e-7)  # 9-digit XML


@pytest.mark.parametrize("axes", [(3, 3, 3), (2, 0, 1)])
def test_channel_statics_match_the_analytic_model(axes):
    """Fig. 1 (a) and (c) in a channel: displacement (2 mm) and tension (1 N) rest shapes and the
    tension within 0.01 % of the length / 0.1 %; the env runs on it with the same spaces."""
    be = make_backend("lattice", "mujoco", CHANNEL)
    be.equilibrium(axes, 2.0)
    st = fl.solve_displacement(axes, 2.0, CHANNEL)
    assert be.settle_info()["settled"]
    assert np.abs(be.vertex_positions() - fl.lattice_shape(axes, st.angles, CHANNEL).vertices).max() < 0.006
    assert be.tendon_tension() == pytest.approx(float(st.tension), rel=1e-3)
    assert be.tendon_displacement() == pytest.approx(2.0, abs=1e-3)
    tb = make_backend("lattice", "mujoco", CHANNEL, mode="tension")
    tb.equilibrium(axes, 1.0)
    shape = fl.lattice_shape(axes, fl.solve_tension(axes, 1.0, CHANNEL).angles, CHANNEL)
    assert np.abs(tb.vertex_positions() - shape.vertices).max() < 0.006
    env = gym.make("cj_envs/LatticeShape-v0", backend="mujoco", params=CHANNEL)
    assert env.observation_space == gym.make("cj_envs/LatticeShape-v0", params=CHANNEL).observation_space
    env.reset(seed=0)
    assert np.all(np.isfinite(env.step(env.action_space.sample())[0]))
    env.close()


def test_refusals():
    with pytest.raises(ValueError, match="tendon_routing"):
        lattice_mjcf(dataclasses.replace(P, tendon_routing="pulley"))
    with pytest.raises(ValueError, match="unknown backend_kwargs"):
        make_backend("lattice", "mujoco", P, n_links=3)
    be = make_backend("lattice", "mujoco", P)
    with pytest.raises(ValueError, match="heater powers"):
        be.step(np.array([2, 0, 0, 0, 0, 0, 1.0]))
    with pytest.raises(ValueError, match="7 entries"):
        be.step(np.zeros(6))


def test_rgb_array_frames():
    env = gym.make("cj_envs/LatticeShape-v0", backend="mujoco", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0
    env.close()
