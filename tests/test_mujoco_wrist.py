"""The MuJoCo backend of the pneumatic wrist (issue 11, W): env checkers, spaces, determinism, a
short cross-validation of the chain's statics against K(q) of eq. (5) and of its dynamics against
the analytic backend, the generated XML, the missing-extra error. The full tables:
scripts/bench_mujoco_wrist.py."""

from __future__ import annotations

import builtins
import importlib
import sys
import warnings
import xml.etree.ElementTree as ET

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends import BackendError, available_backends, make_backend
from cj_envs.models import pneumatic_wrist as pw
from cj_envs.models.mjcf.wrist import ACTUATOR_NAMES, WIRE_NAMES, wire_stiffness_correction, wrist_mjcf

mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed (pip install cj_envs[mujoco])")

IDS = ("cj_envs/WristSuture-v0", "cj_envs/WristSutureForce-v0")


def test_registered_with_its_extra():
    from cj_envs.backends import _REQUIRES

    assert "mujoco" in available_backends("wrist")
    assert _REQUIRES[("wrist", "mujoco")] == "mujoco"


def test_missing_mujoco_is_a_clear_error(monkeypatch):
    real_import = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("No module named 'mujoco'", name="mujoco")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "cj_envs.backends.mujoco_wrist", raising=False)
    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    with pytest.raises(BackendError, match=r"needs 'mujoco'.*pip install cj_envs\[mujoco\]"):
        make_backend("wrist", "mujoco", pw.WristParams())
    monkeypatch.setattr(builtins, "__import__", real_import)
    importlib.import_module("cj_envs.backends.mujoco_wrist")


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
        e = gym.make(env_id, backend="mujoco", randomization="moderate")
        obs, _ = e.reset(seed=seed)
        e.action_space.seed(seed)
        out = [obs]
        for _ in range(5):
            out.append(e.step(e.action_space.sample())[0])
        return np.array(out)

    a, b = rollout(3), rollout(3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, rollout(4))


def test_xml_names_units_and_links():
    xml = wrist_mjcf(pw.WristParams(), n_links=5)
    root = ET.fromstring(xml)
    assert [t.get("name") for t in root.iter("spatial")] == list(WIRE_NAMES)
    assert [a.get("name") for a in root.iter("motor")] == list(ACTUATOR_NAMES)
    assert len([j for j in root.iter("joint") if j.get("type") == "ball"]) == 5
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site_xpos[m.site("tip").id], [0, 0, 0.020], atol=1e-12)  # L = 20 mm in m
    np.testing.assert_allclose(d.ten_length[:4], 0.020, atol=1e-12)  # the wires run the spring's length
    with pytest.raises(ValueError, match="n_links"):
        wrist_mjcf(pw.WristParams(), n_links=1)
    with pytest.raises(ValueError, match="rod_dynamics"):
        make_backend("wrist", "mujoco", pw.WristParams(), rod_dynamics="pistons")


def test_wire_correction_is_the_nonlinear_part_of_K():
    p = pw.WristParams()
    q = np.array([0.7, 1.2])
    b = pw.bending_vector(q)
    linear = (p.EsIs + 4 * p.EwIw) / p.L * (b @ np.array([[-1, 0, 1, 0], [0, -1, 0, 1]])) / (2 * p.r)
    np.testing.assert_allclose(np.array(wire_stiffness_correction(*b, p)) + linear, pw.elastic_force(q, p),
                               rtol=1e-12, atol=1e-12)


def test_statics_against_K_of_q():
    """MuJoCo's chain held by the analytic wire forces K(q) rests at q: a few poses, 6 links."""
    p = pw.WristParams()
    be = make_backend("wrist", "mujoco", p)
    rng = np.random.default_rng(0)
    for _ in range(4):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.2, 1.5)])
        res = be.equilibrium(pw.elastic_force(q, p), q0=q)
        assert res["settled"]
        db = np.linalg.norm(pw.bending_vector(res["q"]) - pw.bending_vector(q))
        assert np.degrees(db) < 1.0  # the bench: p95 0.7 deg at 6 links
        k_mj = pw.elastic_force(res["q"], p)
        assert np.linalg.norm(k_mj - pw.elastic_force(q, p)) < 0.015 * np.linalg.norm(k_mj)


def test_dynamics_follow_the_analytic_backend():
    """A valve step drives both backends to the same friction-held bend (within 1 deg)."""
    p = pw.WristParams()
    mj = make_backend("wrist", "mujoco", p)
    an = make_backend("wrist", "analytic", p, engine="numpy")
    for be in (mj, an):
        be.reset(q=np.zeros(2))
    u = np.array([-0.05, 0.0, 0.05, 0.0])
    for _ in range(12):
        mj.step(u)
        an.step(u)
    assert abs(mj.joint_position()[1] - an.joint_position()[1]) < np.radians(1.0)
    # the driven pair; the idle pair's rods follow the chain's small common shortening (0.1 N here)
    np.testing.assert_allclose(mj.cylinder_forces()[[0, 2]], an.cylinder_forces()[[0, 2]], atol=0.05)
    assert np.all(np.abs(mj.cylinder_forces()[[1, 3]]) < 0.3)
    # the force mode holds a bent start: it stays within a degree
    q = np.array([0.4, 0.9])
    mj.reset(q=q)
    for _ in range(10):
        mj.step(pw.elastic_force(q, p), mode="force")
    assert np.degrees(np.linalg.norm(mj.bending_vector() - pw.bending_vector(q))) < 1.0


def test_reset_rows_and_bad_inputs_are_refused():
    be = make_backend("wrist", "mujoco", pw.WristParams())
    with pytest.raises(BackendError, match="one wrist"):
        be.reset(q=np.zeros((2, 2)), rows=np.array([0, 1]))
    with pytest.raises(ValueError, match="theta_max"):
        be.reset(q=np.array([0.0, 2.0]))
    with pytest.raises(ValueError, match="mode"):
        be.step(np.zeros(4), mode="pressure")
    with pytest.raises(ValueError, match="sim_dt"):
        make_backend("wrist", "mujoco", pw.WristParams(), control_dt=0.0205, sim_dt=1e-3)


def test_rgb_array_frames(tmp_path):
    env = gym.make("cj_envs/WristSuture-v0", backend="mujoco", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # not a blank picture
    env.close()


def test_multirate_engines_agree_and_one_rate_is_the_limit():
    """The pneumatics between MuJoCo steps: numba and Python floats give the same numbers (both
    modes); the default 5 ms MuJoCo step stays within a few degrees of the one-rate 1 ms scheme
    over a valve-driven second without friction (the bench's table: RMS 5.4 deg)."""
    pytest.importorskip("numba")
    import dataclasses

    p = pw.WristParams()
    rng = np.random.default_rng(1)
    cmds = rng.uniform(-1.0, 1.0, (6, 4))
    for mode, scale in (("valve", 1.0), ("force", 12.0)):
        runs = []
        for engine in ("numpy", "numba"):
            be = make_backend("wrist", "mujoco", p, engine=engine)
            assert be.engine == engine and be.mj_timestep == 5e-3
            be.reset(q=np.array([0.2, 0.5]))
            out = []
            for c in cmds:
                be.step(scale * c, mode=mode)
                out.append(np.r_[be.wire_positions(), be.gauge_pressures(), be.spool_positions()])
            runs.append(np.array(out))
        np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-12)
    frictionless = dataclasses.replace(p, D=0.0)
    bends = []
    for h in (1e-3, 5e-3):
        be = make_backend("wrist", "mujoco", frictionless, mj_timestep=h)
        be.reset(q=np.array([0.3, 0.6]))
        for k in range(50):
            be.step(cmds[k // 10] * 0.6)
        bends.append(be.bending_vector())
    assert np.degrees(np.linalg.norm(bends[0] - bends[1])) < 6.0


def test_the_stop_holds_the_cylinders_full_force():
    """Six balls on their cone limits under 30 N per pushing wire: at rest at theta_max (the
    constraint reference scaled for the implicit damping), at 1 ms and 5 ms."""
    p = pw.WristParams()
    for h in (1e-3, 5e-3):
        be = make_backend("wrist", "mujoco", p, mj_timestep=h)
        res = be.equilibrium(np.array([-30.0, 0.0, 30.0, 0.0]), q0=np.zeros(2), max_steps=int(1.0 / h))
        assert res["settled"]
        assert abs(res["q"][1] - p.theta_max) < np.radians(1.0)


def test_mj_timestep_is_checked():
    p = pw.WristParams()
    assert make_backend("wrist", "mujoco", p, rod_dynamics="tendons").mj_timestep == 1e-3  # h² armature
    for bad, match in ((2.5e-3, "whole multiple"), (3e-3, "divides"), (20e-3, "exceeds"), (-1.0, "> 0"),
                       ("5ms", "> 0")):
        with pytest.raises(ValueError, match=match):
            make_backend("wrist", "mujoco", p, mj_timestep=bad)


def test_simulator_constants_are_read_loudly():
    """The backend reads WristSimulator's private pneumatic constants in one place; every one it
    needs is there, and a missing or re-shaped one is a RuntimeError that names it."""
    from cj_envs.backends.mujoco_wrist import SIMULATOR_CONSTANTS, simulator_constant

    s = pw.WristSimulator(pw.WristParams(), dt=1e-3, engine="numpy")
    for name in SIMULATOR_CONSTANTS:
        assert np.isfinite(simulator_constant(s, name, 1)).all()
    assert simulator_constant(s, "v0", 8).shape == (8,)
    assert simulator_constant(s, "force_w", 32).shape == (32,)

    class Renamed:
        _v0 = np.zeros(8)

    with pytest.raises(RuntimeError, match=r"WristSimulator\._flow_k.*pneumatic_wrist changed"):
        simulator_constant(Renamed(), "flow_k", 1)
    with pytest.raises(RuntimeError, match=r"_v0 has 8 entries.*expected 4"):
        simulator_constant(Renamed(), "v0", 4)


def test_human_mode_names_the_missing_display(monkeypatch):
    """render_mode='human' (MuJoCo's viewer, or a matplotlib window on an analytic backend): offered
    by the envs, refused when the env is made without a display (naming it); rgb_array is unchanged."""
    from cj_envs.backends._mujoco_viewer import NoDisplayError, display_problem

    env_cls = type(gym.make("cj_envs/WristSuture-v0").unwrapped)
    assert env_cls.metadata["render_modes"] == ["rgb_array", "human"]
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    # an instance lists only what it can show: Gymnasium's checker renders every listed mode
    assert gym.make("cj_envs/WristSuture-v0", backend="mujoco").unwrapped.metadata["render_modes"] == ["rgb_array"]
    monkeypatch.setenv("DISPLAY", ":99")
    assert "human" in gym.make("cj_envs/WristSuture-v0", backend="mujoco").unwrapped.metadata["render_modes"]
    assert "human" not in gym.make("cj_envs/WristSuture-v0").unwrapped.metadata["render_modes"]
    monkeypatch.delenv("DISPLAY")
    with pytest.raises(NoDisplayError, match=r"needs a display: no display: neither DISPLAY.*rgb_array"):
        gym.make("cj_envs/WristSuture-v0", backend="mujoco", render_mode="human")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(NoDisplayError, match=r"MUJOCO_GL='egl' selects an offscreen GL"):
        gym.make("cj_envs/WristSuture-v0", backend="mujoco", render_mode="human")
    monkeypatch.setenv("DISPLAY", ":99")  # the analytic backend's window: matplotlib is offscreen (Agg) here
    monkeypatch.setenv("MPLBACKEND", "Agg")
    with pytest.raises(NoDisplayError, match=r"(?i)matplotlib window.*backend 'agg' draws offscreen"):
        gym.make("cj_envs/WristSuture-v0", render_mode="human")
    assert display_problem({"DISPLAY": ":0"}, "linux") is None
    assert display_problem({"WAYLAND_DISPLAY": "wayland-0", "MUJOCO_GL": "glfw"}, "linux") is None
    assert display_problem({}, "darwin") is None
    assert "DISPLAY" in display_problem({}, "linux")


def test_human_viewer_follows_the_backend(monkeypatch):
    """With a display (faked, and a stand-in for MuJoCo's window), render() shows the state through
    launch_passive, returns None, and reopens the window on a rebuilt model or after it closed."""
    import mujoco.viewer

    opened = []

    class Handle:
        def __init__(self, model, data):
            self.model, self.data, self.syncs, self.running = model, data, 0, True
            opened.append(self)

        def is_running(self):
            return self.running

        def lock(self):
            import contextlib

            return contextlib.nullcontext()

        def sync(self):
            self.syncs += 1

        def close(self):
            self.running = False

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda m, d, **kw: Handle(m, d))
    env = gym.make("cj_envs/WristSuture-v0", backend="mujoco", render_mode="human",
                   randomization="moderate")
    posed = []
    monkeypatch.setattr(env.unwrapped, "_render_frame", lambda: posed.append(1))  # the offscreen frame: tested above
    env.reset(seed=0)
    assert env.render() is None and env.render() is None
    be = env.unwrapped.backend
    assert len(opened) == 1 and opened[0].model is be.model and opened[0].syncs == 2 and len(posed) == 2
    env.reset(seed=1)  # a new draw of the params rebuilds the model
    env.render()
    assert len(opened) == 2 and opened[1].model is be.model and not opened[0].running
    opened[1].running = False  # the user closed the window
    env.render()
    assert len(opened) == 3
    env.close()
    assert not opened[2].running
