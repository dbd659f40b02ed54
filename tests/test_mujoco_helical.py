"""The MuJoCo backends of the helical joint and of the two-joint series (issue 11, H): env
checkers, spaces, determinism, a short cross-validation against the analytic models, the
generated XML, the missing-extra error and the vector env's refusal. The full tables:
scripts/bench_mujoco_helical.py."""

from __future__ import annotations

import builtins
import dataclasses
import importlib
import math
import sys
import warnings
import xml.etree.ElementTree as ET

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends import BackendError, available_backends, make_backend
from cj_envs.models import helical_joint as hj
from cj_envs.models.mjcf.helical import (
    CABLE_NAMES,
    SERIES_CABLE_NAMES,
    chain_constants,
    helical_joint_mjcf,
    helical_series_mjcf,
)

mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed (pip install cj_envs[mujoco])")

ENV_ID = "cj_envs/HelicalReach-v0"
N_LINKS = 10  # fast; the tolerance below holds at 10 links (see the bench's table for more)


def _make(**kwargs):
    return gym.make(ENV_ID, backend="mujoco", backend_kwargs={"n_links": N_LINKS}, **kwargs)


def test_registered_with_its_extra():
    assert "mujoco" in available_backends("helical")
    from cj_envs.backends import _REQUIRES

    assert _REQUIRES[("helical", "mujoco")] == "mujoco"


def test_missing_mujoco_is_a_clear_error(monkeypatch):
    real_import = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("No module named 'mujoco'", name="mujoco")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "cj_envs.backends.mujoco_helical", raising=False)
    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    with pytest.raises(BackendError, match=r"needs 'mujoco'.*pip install cj_envs\[mujoco\]"):
        make_backend("helical", "mujoco", hj.HelicalJointParams())
    monkeypatch.setattr(builtins, "__import__", real_import)
    importlib.import_module("cj_envs.backends.mujoco_helical")


def test_gymnasium_and_sb3_checkers_pass_without_warnings():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = _make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=True)
    env.close()


def test_same_spaces_as_analytic():
    mj, an = _make(), gym.make(ENV_ID)
    assert mj.observation_space == an.observation_space
    assert mj.action_space == an.action_space
    obs, _ = mj.reset(seed=3)
    assert mj.observation_space.contains(obs)


def _rollout(seed: int, n: int = 15):
    env = _make()
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        out.append(np.append(obs, reward))
        if term or trunc:
            break
    return out


def test_seeded_determinism():
    a, b = _rollout(5), _rollout(5)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = _rollout(6)
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("forces", [(8.0, 0.0), (-12.0, 20.0), (25.0, -25.0), (0.0, -30.0)])
def test_rest_state_matches_the_analytic_model(forces):
    """At the default 20 links: tip within 1 % of l_0 and θ within 1° of eqs. (16)-(20) (the
    bench's p95 over 200 actuations: 0.50 %, 0.62°), the tensions and compression as applied."""
    p = hj.HelicalJointParams()
    be = make_backend("helical", "mujoco", p)
    f = np.array(forces)
    be.reset(forces=f)
    an = hj.joint_statics(f, p)
    assert be.settle_info()["settled"]
    assert np.linalg.norm(be.tip_position() - an.tip_position) < 0.01 * p.l_0
    assert abs(be.bending_angles()[0] - an.theta) < np.radians(1.0)
    assert be.batch.statics.compression[0] == pytest.approx(an.compression, rel=0.02)
    assert be.yield_ratios()[0] == pytest.approx(an.yield_ratio, rel=0.02)
    np.testing.assert_allclose(be.cable_pulls(), an.pulled, rtol=0.02, atol=1e-3)
    np.testing.assert_array_equal(be.cable_forces(), f)


def test_more_links_are_closer_to_the_continuum():
    p = hj.HelicalJointParams()
    f = np.array([-25.0, 25.0])
    an = hj.joint_statics(f, p).tip_position
    errors = []
    for n in (4, 8, 16):
        be = make_backend("helical", "mujoco", p, n_links=n)
        be.reset(forces=f)
        errors.append(np.linalg.norm(be.tip_position() - an))
    assert errors[0] > errors[1] > errors[2]


def test_displacement_mode_meets_the_pulls():
    p = hj.HelicalJointParams()
    be = make_backend("helical", "mujoco", p, n_links=N_LINKS)
    pulls = np.array([0.8, -0.5])
    be.reset(pulls=pulls)
    assert not be.solver_failed()
    np.testing.assert_allclose(be.cable_pulls(), pulls, atol=1e-12)
    sim = be.batch.sim
    shortening = ((sim.rest_lengths - sim.cable_lengths()) / 1e-3)[0]  # +x, +y, −x, −y
    np.testing.assert_allclose([shortening[0], -shortening[3]], pulls, atol=2e-4)


def test_tip_load_bends_the_joint_like_the_loaded_chain():
    p = hj.HelicalJointParams()
    be = make_backend("helical", "mujoco", p, n_links=N_LINKS)
    load = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])  # 0.3 N sideways at the tip
    be.set_tip_load(load)
    be.reset(forces=np.zeros(2))
    an = hj.loaded_statics(np.zeros((1, 2)), hj.JointCoefficients.of(p), load[None])
    assert be.tip_position()[0] > 1.0
    assert np.linalg.norm(be.tip_position() - an.tip_position[0]) < 0.01 * p.l_0


def test_set_params_by_fields_and_by_rebuild():
    p = hj.HelicalJointParams()
    be = make_backend("helical", "mujoco", p, n_links=N_LINKS)
    f = np.array([10.0, 5.0])
    be.reset(forces=f)
    model = be.model
    stiffer = p.with_material("CoCrMo")
    be.set_params(stiffer)
    assert be.model is model  # a material is set as fields
    np.testing.assert_allclose(be.tip_position(), hj.joint_statics(f, stiffer).tip_position, atol=0.01 * p.l_0)
    longer = hj.HelicalJointParams(l_0=50.0)
    be.set_params(longer)
    assert be.model is not model  # the geometry rebuilds
    np.testing.assert_allclose(be.tip_position(), hj.joint_statics(f, longer).tip_position, atol=0.01 * 50.0)


def test_cable_friction_is_refused():
    with pytest.raises(ValueError, match="cable friction is not modelled"):
        make_backend("helical", "mujoco", hj.HelicalJointParams(cable_mu=0.1))


def test_generated_xml_names_every_element_and_compiles():
    p = hj.HelicalJointParams()
    xml = helical_joint_mjcf(p, n_links=6)
    root = ET.fromstring(xml)
    world = root.find("worldbody")
    # the worldbody's elements, tendons and actuators (a tendon path's <site site=…/> is a reference)
    elements = [*list(world.iter())[1:], *root.find("tendon"), *root.find("actuator")]
    assert {el.tag for el in elements} >= {"body", "joint", "site", "spatial", "motor", "camera", "geom", "light"}
    for el in elements:
        tag = el.tag
        if tag != "inertial":
            assert el.get("name"), f"an unnamed <{tag}>"
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.nu == 4 and m.ntendon == 4 and m.njnt == 6 + 7
    for name in CABLE_NAMES:
        assert m.tendon(name).id >= 0 and m.actuator(name.replace("cable_", "motor_")).id >= 0
    assert m.site("tip").id >= 0 and m.camera("side").id >= 0
    c = chain_constants(p, 6)
    # n·EI/L: the six balls in series have the joint's rotational stiffness D/(2 c_θ) (N·mm/rad)
    k_balls = m.jnt_stiffness[[m.joint(f"bend{i}").id for i in range(1, 7)]]
    assert 1.0 / np.sum(1.0 / k_balls) / 1e-3 == pytest.approx(0.5 * p.D / p.bending_compliance)
    k_slides = m.jnt_stiffness[[m.joint(f"axial{i}").id for i in range(7)]]
    assert np.sum(1.0 / k_slides) * 1e3 == pytest.approx(p.axial_compliance)  # mm/N
    assert c.segment == pytest.approx(p.l_0 / 6 * 1e-3)


def test_vector_env_refuses_the_mujoco_backend():
    with pytest.raises((BackendError, ValueError), match="vectorization_mode='sync'"):
        gym.make_vec(ENV_ID, num_envs=2, backend="mujoco", backend_kwargs={"n_links": N_LINKS})
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", backend="mujoco",
                        backend_kwargs={"n_links": N_LINKS})
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, envs.single_observation_space.shape[0])
    envs.close()


def test_render_is_a_picture_of_the_bent_joint():
    be = make_backend("helical", "mujoco", hj.HelicalJointParams(), n_links=N_LINKS)
    try:
        straight = be.render(96, 72)
    except Exception as exc:  # no OpenGL context on this machine (MUJOCO_GL unset without a display)
        pytest.skip(f"no offscreen GL: {exc}")
    be.reset(forces=np.array([25.0, 0.0]))
    bent = be.render(96, 72, target=be.tip_position())
    assert straight.shape == bent.shape == (72, 96, 3) and bent.dtype == np.uint8
    assert np.abs(bent.astype(int) - straight.astype(int)).sum() > 0


def test_a_randomization_the_chain_cannot_follow_is_refused_when_the_env_is_made():
    # cable friction is not in the MJCF chain: the moderate preset draws it, so the env refuses it
    # at construction (naming the key), not at some later reset
    with pytest.raises(ValueError, match="cable_mu.*backend 'mujoco'|backend 'mujoco'.*cable_mu"):
        gym.make("cj_envs/HelicalReach-v0", backend="mujoco", randomization="moderate")
    env = gym.make("cj_envs/HelicalReach-v0", backend="mujoco",
                   randomization={"modulus": {"dist": "uniform", "low": 0.9, "high": 1.1}})
    env.reset(seed=0)
    env.close()


def test_env_render_mode_gives_mujoco_frames_with_the_target():
    env = gym.make(ENV_ID, backend="mujoco", backend_kwargs={"n_links": N_LINKS}, render_mode="rgb_array")
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as exc:  # no OpenGL context on this machine (MUJOCO_GL unset without a display)
        pytest.skip(f"no offscreen GL: {exc}")
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    be = env.unwrapped.backend
    hidden = be.render(640, 480)  # the same view with the target marker hidden: the env's frame shows it
    assert np.abs(frame.astype(int) - hidden.astype(int)).sum() > 0
    env.close()


# --- the two-joint series (HelicalReach2-v0) --------------------------------------------------
SERIES_ID = "cj_envs/HelicalReach2-v0"


def _make_series(**kwargs):
    return gym.make(SERIES_ID, backend="mujoco", backend_kwargs={"n_links": N_LINKS}, **kwargs)


def test_series_registered_checkers_pass_and_spaces_are_the_analytic_ones():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    assert "mujoco" in available_backends("helical_series")
    env, an = _make_series(), gym.make(SERIES_ID)
    assert env.observation_space == an.observation_space and env.action_space == an.action_space
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=True)
    env.close()


def _series_rollout(seed: int, n: int = 6, **kwargs):
    env = _make_series(**kwargs)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        assert not info["solver_failed"]
        out.append(np.append(obs, reward))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("mode", ["force", "displacement"])
def test_series_seeded_determinism(mode):
    a, b = _series_rollout(2, action_mode=mode), _series_rollout(2, action_mode=mode)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], _series_rollout(3, n=0, action_mode=mode)[0])


@pytest.mark.parametrize("forces", [(10.0, 0.0, 0.0, 0.0), (0.0, 0.0, 10.0, 0.0), (5.0, -8.0, 12.0, 6.0),
                                    (-20.0, 10.0, -15.0, -10.0)])
def test_series_rest_state_matches_the_analytic_series(forces):
    """20 links per joint: the tip within 0.5 % of the series' length (86.3 mm) of series_statics
    and both bending angles within 0.4°; a distal cable alone bends the proximal joint too (it runs
    through it), by the analytic amount."""
    p = hj.HelicalSeriesParams()
    be = make_backend("helical_series", "mujoco", p)
    f = np.array(forces)
    be.reset(forces=f)
    an = hj.series_statics(f[None], p)
    length = p.proximal.l_0 + p.distal.l_0
    assert be.settle_info()["settled"] and not be.solver_failed()
    assert np.linalg.norm(be.tip_position() - an.tip_position[0]) < 0.005 * length
    np.testing.assert_allclose(be.bending_angles(), an.theta[0], atol=np.radians(0.4))
    np.testing.assert_allclose(be.yield_ratios(), an.yield_ratio[0], rtol=0.03, atol=1e-3)
    np.testing.assert_allclose(be.cable_pulls(), an.pulled[0], rtol=0.03, atol=0.015)
    np.testing.assert_allclose(be.batch.proximal_end[0], an.proximal_end[0], atol=0.005 * length)
    assert be.joint_frames().shape == (2, 4, 4)
    np.testing.assert_allclose(be.joint_frames()[-1][:3, 3], be.tip_position())


def test_series_displacement_meets_the_taut_cables_pulls():
    p = hj.HelicalSeriesParams()
    be = make_backend("helical_series", "mujoco", p, n_links=N_LINKS)
    pulls = np.array([0.2, -0.3, 0.5, 0.1])
    be.reset(pulls=pulls)
    assert not be.solver_failed()
    taut = be.cable_forces() != 0.0
    assert taut.sum() >= 2
    np.testing.assert_allclose(be.cable_pulls()[taut], pulls[taut], atol=2e-4)


def test_series_set_params_by_fields_and_by_rebuild():
    p = hj.HelicalSeriesParams()
    be = make_backend("helical_series", "mujoco", p, n_links=N_LINKS)
    f = np.array([8.0, 3.0, 6.0, -4.0])
    be.reset(forces=f)
    model = be.model
    length = p.proximal.l_0 + p.distal.l_0
    for new in (dataclasses.replace(p, modulus_factor=1.15), p.with_distal_material("In718")):
        be.set_params(new)
        assert be.model is model  # stiffness only: model fields
        assert np.linalg.norm(be.tip_position() - hj.series_statics(f[None], new).tip_position[0]) < 0.01 * length
    spaced = dataclasses.replace(p, spacer_length=5.0)
    be.set_params(spaced)
    assert be.model is not model  # the geometry rebuilds
    assert np.linalg.norm(be.tip_position() - hj.series_statics(f[None], spaced).tip_position[0]) < 0.01 * length


def test_series_xml_names_and_stiffness():
    p = hj.HelicalSeriesParams()
    xml = helical_series_mjcf(p, n_links=5)
    root = ET.fromstring(xml)
    elements = [*list(root.find("worldbody").iter())[1:], *root.find("tendon"), *root.find("actuator")]
    for el in elements:
        if el.tag != "inertial":
            assert el.get("name"), f"an unnamed <{el.tag}>"
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.nu == 8 and m.ntendon == 8
    assert [m.tendon(i).name for i in range(8)] == list(SERIES_CABLE_NAMES)
    for prefix, joint in (("proximal_", p.effective_proximal), ("distal_", p.effective_distal)):
        k = m.jnt_stiffness[[m.joint(f"{prefix}bend{i}").id for i in range(1, 6)]]
        assert 1.0 / np.sum(1.0 / k) / 1e-3 == pytest.approx(0.5 * joint.D / joint.bending_compliance)
    # the distal cables pass the proximal joint at its holes turned by the offset
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    anchor = d.site_xpos[m.site("cable2_px_anchor").id]
    assert math.atan2(anchor[1], anchor[0]) == pytest.approx(p.cable_offset)
    with pytest.raises(ValueError, match="cable friction"):
        helical_series_mjcf(dataclasses.replace(p, cable_mu=0.05))


def test_series_friction_preset_is_refused_and_modulus_runs():
    with pytest.raises(ValueError, match="cable_mu"):
        gym.make(SERIES_ID, backend="mujoco", randomization="moderate")
    env = _make_series(randomization={"modulus": {"dist": "uniform", "low": 0.9, "high": 1.1}})
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()


@pytest.mark.parametrize("system", ["helical", "helical_series"])
def test_cable_forces_without_tendons_are_the_tendon_motors_forces(system):
    """tendons=False drops MuJoCo's cable tendons and applies the cables' generalized forces
    itself: at a bent state they equal MuJoCo's tendon motors' (numpy and numba), and the rest
    states, pulls and settles of both models are the same."""
    from cj_envs.backends.mujoco_helical import cable_forces

    p = hj.HelicalJointParams() if system == "helical" else hj.HelicalSeriesParams()
    n_forces = 2 if system == "helical" else 4
    rng = np.random.default_rng(5)
    with_tendons = make_backend(system, "mujoco", p, n_links=N_LINKS, tendons=True)
    bare = make_backend(system, "mujoco", p, n_links=N_LINKS, tendons=False)
    assert bare.model.ntendon == 0 and bare.model.nu == 0 and with_tendons.model.ntendon == 2 * n_forces
    for forces in rng.uniform(-25.0, 25.0, (3, n_forces)):
        with_tendons.step(forces)
        bare.step(forces)
        np.testing.assert_allclose(bare.tip_position(), with_tendons.tip_position(), atol=1e-9)
        np.testing.assert_allclose(bare.cable_pulls(), with_tendons.cable_pulls(), atol=1e-9)
        assert bare.settle_info() == with_tendons.settle_info()
    sim, sim0 = bare.batch.sim, with_tendons.batch.sim
    d0 = sim0.data
    tensions = rng.uniform(0.0, 20.0, len(sim0.cable_names))
    d0.ctrl[:] = 0.0
    d0.ctrl[sim0.actuators.ravel()] = tensions[sim0.tendons.ravel()]
    mujoco.mj_forward(sim0.model, d0)
    sim.data.qpos[:] = d0.qpos
    mujoco.mj_forward(sim.model, sim.data)
    scale = np.abs(d0.qfrc_actuator).max()
    assert scale > 1.0
    q = cable_forces(sim.model, sim.data, sim.path_sites, sim.path_adr, sim.path_num, tensions)
    np.testing.assert_allclose(q, d0.qfrc_actuator, atol=1e-12 * scale)
    np.testing.assert_allclose(sim.cable_lengths(), d0.ten_length[sim0.tendons], atol=1e-15)
    if bare.batch._kernels is not None:  # numba installed: the kernel the backend runs
        sim.tension[:] = tensions
        bare.batch._kernels.cable_forces(*sim._kernel_args)
        np.testing.assert_allclose(sim.data.qfrc_applied, d0.qfrc_actuator, atol=1e-12 * scale)
    numpy_path = make_backend(system, "mujoco", p, n_links=N_LINKS, tendons=False)
    numpy_path.batch._kernels = None  # as without numba: the numpy cable_forces in the step
    kernel_path = make_backend(system, "mujoco", p, n_links=N_LINKS, tendons=False)
    for b in (numpy_path, kernel_path):
        b.step(np.full(n_forces, 15.0))
    np.testing.assert_allclose(numpy_path.tip_position(), kernel_path.tip_position(), atol=1e-9)
    with pytest.raises(TypeError, match="tendons"):
        make_backend(system, "mujoco", p, n_links=N_LINKS, tendons=1)


def test_settle_default_converges_faster_to_the_same_rest():
    """The backend's settle default (ω·dt = 15, ζ = 8.5) takes fewer MuJoCo steps than the
    generator's (1.5, 1.5) to the same rest state (within the settle tolerance)."""
    from cj_envs.backends.mujoco_helical import SETTLE_DAMPING_RATIO, SETTLE_OMEGA_DT

    p = hj.HelicalJointParams()
    fast = make_backend("helical", "mujoco", p, n_links=N_LINKS)
    slow = make_backend("helical", "mujoco", p, n_links=N_LINKS, timestep=1e-3, damping_ratio=1.5)
    assert fast.batch.sim.model.opt.timestep == pytest.approx(SETTLE_OMEGA_DT / 1500.0)
    assert fast.batch.sim.damping_ratio == SETTLE_DAMPING_RATIO
    steps = np.zeros(2)
    for forces in np.random.default_rng(4).uniform(-30.0, 30.0, (5, 2)):
        for k, be in enumerate((fast, slow)):
            be.reset(forces=forces)
            assert be.settle_info()["settled"]
            steps[k] += be.settle_info()["settle_steps"]
        np.testing.assert_allclose(fast.tip_position(), slow.tip_position(), atol=3e-3)
    assert steps[0] < 0.75 * steps[1]


@pytest.mark.parametrize("system", ["helical", "helical_series"])
def test_pickled_backend_steps_like_the_original(system):
    """A pickled (or deep-copied) backend steps exactly as the original (the kernel's bound
    MjData views rebound to the copy's data, the numba module loaded again)."""
    import copy
    import pickle

    p = hj.HelicalJointParams() if system == "helical" else hj.HelicalSeriesParams()
    forces = np.array([20.0, 5.0]) if system == "helical" else np.array([10.0, 5.0, 3.0, -4.0])
    be = make_backend(system, "mujoco", p, n_links=N_LINKS)
    be.step(0.5 * forces)
    copies = [pickle.loads(pickle.dumps(be)), copy.deepcopy(be)]
    for b in (be, *copies):
        b.step(forces)
    for c in copies:
        np.testing.assert_array_equal(c.tip_position(), be.tip_position())
