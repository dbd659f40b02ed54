"""The MuJoCo backend of the hybrid arm (issue 11, S): env checkers, spaces, determinism, a short
cross-validation against the PCC and Cosserat statics, field updates against a rebuild, the
params the chain refuses, the missing-extra error and a rendered picture. The full tables:
scripts/bench_mujoco_hybrid_arm.py."""

from __future__ import annotations

import builtins
import dataclasses
import importlib
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends import BackendError, available_backends, make_backend
from cj_envs.backends.hybrid_arm import Actuation
from cj_envs.models.hybrid_arm import HybridArmParams, solve_statics, transmitted_tension

mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed (pip install cj_envs[mujoco])")

from cj_envs.backends.mujoco_hybrid_arm import MujocoHybridArmBackend  # noqa: E402

ENV_ID = "cj_envs/HybridArmReach-v0"
LENGTH = HybridArmParams().backbone_length + HybridArmParams().wrist_length  # 143 mm, the bench's yardstick


def _actuations(n, seed=0):
    rng = np.random.default_rng(seed)
    return [Actuation(tensions=rng.uniform(2, 50, 6), pitch=rng.uniform(-1.5, 1.5), roll=rng.uniform(-3, 3),
                      insertion=rng.uniform(0, 60)) for _ in range(n)]


def test_registered_with_its_extra():
    from cj_envs.backends import _REQUIRES

    assert "mujoco" in available_backends("hybrid_arm")
    assert _REQUIRES[("hybrid_arm", "mujoco")] == "mujoco"


def test_missing_mujoco_is_a_clear_error(monkeypatch):
    real_import = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("No module named 'mujoco'", name="mujoco")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "cj_envs.backends.mujoco_hybrid_arm", raising=False)
    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    with pytest.raises(BackendError, match=r"needs 'mujoco'.*pip install cj_envs\[mujoco\]"):
        make_backend("hybrid_arm", "mujoco", HybridArmParams())
    monkeypatch.setattr(builtins, "__import__", real_import)
    importlib.import_module("cj_envs.backends.mujoco_hybrid_arm")


@pytest.mark.parametrize("backend_kwargs", [{}, {"dynamic": True}], ids=["quasi_static", "dynamic"])
@pytest.mark.parametrize("env_id", [ENV_ID, "cj_envs/HybridArmReachGoal-v0"])
def test_checkers_pass_and_spaces_are_the_analytic_ones(env_id, backend_kwargs):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, backend="mujoco", backend_kwargs=backend_kwargs)
    analytic = gym.make(env_id)
    assert env.observation_space == analytic.observation_space
    assert env.action_space == analytic.action_space
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("backend_kwargs", [{}, {"dynamic": True}], ids=["quasi_static", "dynamic"])
def test_seeded_determinism(backend_kwargs):
    runs = []
    for _ in range(2):
        env = gym.make(ENV_ID, backend="mujoco", backend_kwargs=backend_kwargs)
        obs, _ = env.reset(seed=5)
        env.action_space.seed(5)
        trace = [obs]
        for _ in range(4):
            obs, *_ = env.step(env.action_space.sample())
            trace.append(obs)
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize(("torsion", "links", "kinematics", "bound_mm"),
                         [("rigid", 2, "pcc", 0.5), ("elastic", 1, "cosserat", 1.5)])
def test_rest_states_match_the_analytic_statics(torsion, links, kinematics, bound_mm):
    """A few env-like actuations with gravity: the torsion-rigid chain against the PCC model,
    the elastic one against the Cosserat rod (bounds a little above the bench's maxima)."""
    p = HybridArmParams()
    be = MujocoHybridArmBackend(p, torsion=torsion, links_per_unit=links)
    for act in _actuations(3):
        ref = solve_statics(transmitted_tension(act.tensions, p), p, insertion=act.insertion, wrist=act.wrist,
                            kinematics=kinematics)
        st = be.equilibrium(act, warm_start=False)
        assert st.converged
        assert np.max(np.linalg.norm(st.disk_frames[:, :3, 3] - ref.disk_frames[:, :3, 3], axis=-1)) < bound_mm
        assert np.linalg.norm(st.tip_frame[:3, 3] - ref.tip_frame[:3, 3]) < bound_mm
        assert st.tip_frame[:3, 2] @ ref.tip_frame[:3, 2] > np.cos(np.radians(1.5))


def test_chord_correction_is_what_makes_one_link_per_unit_accurate():
    p = HybridArmParams()
    act = _actuations(1)[0]
    ref = solve_statics(transmitted_tension(act.tensions, p), p, insertion=act.insertion, wrist=act.wrist)
    errors = {}
    for corrected in (False, True):
        be = MujocoHybridArmBackend(p, torsion="rigid", chord_correction=corrected)
        tip = be.equilibrium(act, warm_start=False).tip_frame[:3, 3]
        errors[corrected] = np.linalg.norm(tip - ref.tip_frame[:3, 3])
    assert errors[False] > 10.0 > 1.0 > errors[True]


def test_payload_sags_the_arm_like_the_analytic_model():
    p = HybridArmParams()
    loaded = dataclasses.replace(p, payload_mass=100.0)
    act = Actuation(tensions=np.full(6, 2.0))
    be = MujocoHybridArmBackend(loaded, torsion="rigid", links_per_unit=2)
    st = be.equilibrium(act, warm_start=False)
    ref = solve_statics(transmitted_tension(act.tensions, p), loaded)
    free = solve_statics(transmitted_tension(act.tensions, p), p)
    assert free.tip_frame[1, 3] - ref.tip_frame[1, 3] > 20.0  # 100 g sags the tip by tens of mm
    assert np.linalg.norm(st.tip_frame[:3, 3] - ref.tip_frame[:3, 3]) < 0.03 * LENGTH


def test_set_params_by_fields_equals_a_rebuild():
    p = HybridArmParams()
    q = dataclasses.replace(p, backbone_E=0.8 * p.backbone_E, disk_mass=1.2 * p.disk_mass, guide_tube_mu=0.15)
    act = _actuations(1, seed=3)[0]
    be = MujocoHybridArmBackend(p)
    be.set_params(q)
    fresh = MujocoHybridArmBackend(q)
    np.testing.assert_allclose(be.equilibrium(act, warm_start=False).disk_frames,
                               fresh.equilibrium(act, warm_start=False).disk_frames, atol=1e-6)
    be.set_params(dataclasses.replace(q, disk_spacing=13.0))  # geometry: rebuilt
    assert "13" in f"{be.model.body('link2').pos[2] * 1e3:.1f}"


def test_what_the_chain_cannot_follow_is_refused():
    p = HybridArmParams()
    with pytest.raises(ValueError, match="GJ"):
        MujocoHybridArmBackend(dataclasses.replace(p, backbone_GJ=1e5))
    with pytest.raises(ValueError, match="unknown backend_kwargs"):
        MujocoHybridArmBackend(p, n_links=3)
    with pytest.raises(ValueError, match="links_per_unit"):
        MujocoHybridArmBackend(p, links_per_unit=0)
    with pytest.raises(ValueError, match="GJ"):
        gym.make(ENV_ID, backend="mujoco", randomization={"backbone_GJ": {"dist": "uniform", "low": 4e3, "high": 2e4}})


def test_settle_is_reported_and_an_unsettled_step_is_a_solver_failure():
    env = gym.make(ENV_ID, backend="mujoco")
    env.reset(seed=0)
    env.unwrapped.backend.max_settle_steps = 2  # the cap, far too low to reach rest
    command = env.unwrapped._command.copy()
    _, _, _, _, info = env.step(np.ones(9, dtype=np.float32))
    assert info["solver_failed"]
    assert env.unwrapped.backend.settle_info() == {"settle_steps": 2, "settled": False}
    np.testing.assert_array_equal(env.unwrapped._command, command)


def test_render_is_a_picture_of_the_arm_and_target():
    be = MujocoHybridArmBackend(HybridArmParams())
    try:
        straight = be.render(160, 120)
    except Exception as exc:  # no GL context on this machine
        pytest.skip(f"MuJoCo cannot render here: {exc}")
    be.step(Actuation(tensions=np.array([2, 30, 2, 2, 30, 2.0])))
    bent = be.render(160, 120, target=be.tip_position())
    assert straight.shape == bent.shape == (120, 160, 3) and straight.dtype == np.uint8
    assert straight.std() > 10 and np.mean(np.any(straight != bent, axis=-1)) > 0.01


def test_dynamic_mode_sways_and_comes_to_the_quasi_static_rest():
    """Real masses and gravity, 0.02 s a step: a step change of tension overshoots, sways and
    decays to the rest state of the rescaled quasi-static model (so neither the mass scale nor
    the armature moves the rest state)."""
    be = MujocoHybridArmBackend(HybridArmParams(), dynamic=True)
    act = Actuation(tensions=np.array([2, 30, 2, 2, 30, 2.0]), pitch=0.4, insertion=20.0)
    rest = be.equilibrium(act, warm_start=False).tip_frame[:3, 3]
    start = be.tip_position()
    gaps = []
    for _ in range(400):  # 8 s
        be.step(act)
        gaps.append(np.linalg.norm(be.tip_position() - rest))
    assert np.linalg.norm(start - rest) > 20.0
    assert max(gaps[25:60]) > 1.0  # still swaying after half a second
    assert gaps[-1] < 0.05


def test_wrist_and_insertion_outside_their_limits_are_refused():
    be = MujocoHybridArmBackend(HybridArmParams())
    for bad, name in ((dict(pitch=2.0), "pitch"), (dict(grip=-0.1), "grip"), (dict(roll=float("nan")), "roll"),
                      (dict(insertion=61.0), "insertion")):
        with pytest.raises(ValueError, match=name):
            be.step(Actuation(tensions=np.full(6, 2.0), **bad))
    with pytest.raises(ValueError, match="tensions"):
        be.step(Actuation(tensions=np.array([2.0, -1, 2, 2, 2, 2])))


def test_env_reports_the_settle_and_renders_mujoco_frames():
    env = gym.make(ENV_ID, backend="mujoco", render_mode="rgb_array")
    _, info = env.reset(seed=0)
    assert info["settled"] and info["settle_steps"] >= 1
    _, _, _, _, info = env.step(env.action_space.sample())
    assert {"settle_steps", "settled"} <= set(info)
    try:
        frame = env.render()
    except Exception as exc:  # no GL context on this machine
        pytest.skip(f"MuJoCo cannot render here: {exc}")
    be = env.unwrapped.backend
    assert frame.shape == (480, 640, 3)
    assert np.any(frame != be.render(640, 480))  # the env's frame shows the target marker


def test_dynamic_step_and_its_stability_bound():
    """The dynamic model takes 3 steps of 20/3 ms per 20 ms control step; the generator refuses
    a step that the Rayleigh-damping argument calls unstable, and accepts the defaults."""
    from cj_envs.models.mjcf.hybrid_arm import DYNAMIC_TIMESTEP, hybrid_arm_mjcf, stability_margin

    be = MujocoHybridArmBackend(HybridArmParams(), dynamic=True)
    assert be.sim_steps == 3 and be.live.model.opt.timestep == pytest.approx(DYNAMIC_TIMESTEP)
    assert not np.any(be.live.model.body_gravcomp)  # no weightless carriers without a scene
    assert np.all(be.sim.model.body_gravcomp[be.sim.link_bodies] == 1.0)
    assert stability_margin(DYNAMIC_TIMESTEP, 400.0, 0.05, 27.0) < 0.0  # below 2 beta: every mode
    assert stability_margin(1e-3, 1500.0, 1.5, 1500.0) < 0.0
    assert stability_margin(0.01, 400.0, 0.05, 27.0) > 1.0
    with pytest.raises(ValueError, match="timestep = 0.01 s is unstable"):
        hybrid_arm_mjcf(HybridArmParams(), quasi_static=False, timestep=0.01)
