"""The MuJoCo backend of the notched tube (issue 11, N): env checkers, spaces, determinism, a
short cross-validation against the CEIS chain, the hysteresis loop, the generated XML, rendering.
The full table: scripts/bench_mujoco_notched_tube.py."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401 - registers the envs
from cj_envs.backends import BackendError, available_backends, make_backend
from cj_envs.models.notched_tube import NotchedTubeParams, hysteresis_loop, solve_statics

mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed (pip install cj_envs[mujoco])")

from cj_envs.models.mjcf.notched_tube import notched_tube_mjcf, tube_constants  # noqa: E402

IDS = ("cj_envs/NotchedTubeReach-v0", "cj_envs/NotchedTubeReachDelta-v0")
REACH = 72.0  # mm, the notched part (base tube's end to the tip)


def test_registered_with_its_extra():
    from cj_envs.backends import _REQUIRES

    assert "mujoco" in available_backends("notched_tube")
    assert _REQUIRES[("notched_tube", "mujoco")] == "mujoco"


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_pass_and_spaces_are_the_analytic_ones(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env, analytic = gym.make(env_id, backend="mujoco"), gym.make(env_id)
    assert env.observation_space == analytic.observation_space
    assert env.action_space == analytic.action_space
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=True)
    env.close()


def _rollout(seed: int, n: int = 8):
    env = gym.make(IDS[0], backend="mujoco")
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        assert info["settled"] and not info["solver_failed"] and info["settle_steps"] >= 1
        out.append(np.append(obs, reward))
    return out


def test_seeded_determinism():
    a, b, c = _rollout(4), _rollout(4), _rollout(5)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("pulls", [(14.715, 0.0, 0.0, 0.0), (4.0, 0.0, 0.0, 9.0), (0.0, 6.0, 12.0, 0.0)])
def test_rest_state_matches_the_ceis_chain(pulls):
    """From rest (deforming branch), 2 hinges per beam, gravity on: the tip within 0.7 % of the
    notched length of the analytic model (the bench's p95 over 200 actuations is smaller), the
    gap tensions within 1 %, the bending angles within 0.01 rad."""
    p = NotchedTubeParams()
    be = make_backend("notched_tube", "mujoco", p)
    f = np.array(pulls)
    be.step(f)
    an = solve_statics(f, p)
    assert be.converged() and be.settle_info()["settled"]
    assert np.linalg.norm(be.tip_position() - an.tip_position) < 0.007 * REACH
    np.testing.assert_allclose(be.segment_tensions(), an.segment_tension, rtol=0.01, atol=1e-9)
    np.testing.assert_allclose(be.bending_angles(), an.bending_angles, atol=0.01)
    np.testing.assert_allclose(be.wire_pulls(), f)
    np.testing.assert_allclose(be.wire_shortening(), an.wire_shortening, rtol=0.02, atol=0.02)  # mm drawn in
    assert be.backbone().shape == an.backbone.shape
    np.testing.assert_allclose(be.backbone()[-1], be.tip_position())


def test_more_links_are_closer_to_the_ceis_chain():
    p = NotchedTubeParams()
    f = np.array([12.0, 0.0, 0.0, 5.0])
    an = solve_statics(f, p).tip_position
    errors = []
    for links in (1, 2, 4):
        be = make_backend("notched_tube", "mujoco", p, links_per_beam=links)
        be.step(f)
        errors.append(np.linalg.norm(be.tip_position() - an))
    assert errors[0] > 2 * errors[1] > 4 * errors[2]


def test_hysteresis_loop_follows_the_analytic_one():
    """The paper's 0 → 1.5 kg → 0 loop on the +x wire: unloading first sticks (the tip stays),
    then returns on another path than the loading one, as the analytic model's; without friction
    the two paths are the same."""
    p = NotchedTubeParams()
    loop = hysteresis_loop(p)  # 0.1 kg steps: the first release (1.5 → 1.4 kg) stays inside the cones
    be = make_backend("notched_tube", "mujoco", p)
    tips = []
    for tension in loop.pulls:
        be.step(np.array([tension, 0.0, 0.0, 0.0]))
        tips.append(be.tip_position())
    tips = np.array(tips)
    assert np.max(np.linalg.norm(tips - loop.tip_positions, axis=1)) < 0.005 * REACH
    m_up, up, down = type(loop)(loop.masses, loop.pulls, tips, loop.loading, loop.converged).branches()
    gap = down[:, 0] - up[:, 0]  # unloading minus loading tip x at the same load
    assert gap[len(gap) // 2] > 2.0  # mm: the paths differ by millimetres mid-loop (analytic: ~3 mm)
    # the first release sticks: the tip moves < 1 µm (a loading step of 0.1 kg moves it ~2 mm)
    np.testing.assert_allclose(tips[len(m_up)], tips[len(m_up) - 1], atol=1e-3)
    frictionless = make_backend("notched_tube", "mujoco", NotchedTubeParams(mu=0.0))
    x = []
    for tension in (0.0, 7.0, 14.0, 7.0):
        frictionless.step(np.array([tension, 0.0, 0.0, 0.0]))
        x.append(frictionless.tip_position()[0])
    assert x[3] == pytest.approx(x[1], abs=1e-3)


def test_tip_from_rest_keeps_the_state_and_payload_droops():
    p = NotchedTubeParams()
    be = make_backend("notched_tube", "mujoco", p)
    be.reset(pull_history=[np.array([14.0, 0.0, 0.0, 0.0]), np.array([6.0, 0.0, 0.0, 0.0])])
    tip = be.tip_position()
    memory = be.segment_tensions()
    from_rest = be.tip_from_rest(np.array([6.0, 0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(be.tip_position(), tip)
    np.testing.assert_array_equal(be.segment_tensions(), memory)
    assert from_rest[0] < tip[0] - 1.0  # the loading branch at 6 N bends less than after 14 N
    heavy = NotchedTubeParams(payload_mass=20.0)
    be.set_params(heavy)
    be.reset()
    an = solve_statics(np.zeros(4), heavy).tip_position
    assert be.tip_position()[1] < -3.0  # 20 g at the tip of the horizontal tube
    assert np.linalg.norm(be.tip_position() - an) < 0.005 * REACH


def test_set_params_modulus_by_fields_and_thickness_by_rebuild():
    p = NotchedTubeParams()
    be = make_backend("notched_tube", "mujoco", p)
    f = np.array([10.0, 0.0, 0.0, 0.0])
    be.step(f)
    model = be.model
    soft = NotchedTubeParams(E=50e3)
    be.set_params(soft)
    assert be.model is model
    be.reset(pull_history=[f])
    assert np.linalg.norm(be.tip_position() - solve_statics(f, soft).tip_position) < 0.005 * REACH
    thin = NotchedTubeParams(beam_thickness=0.48)
    be.set_params(thin)
    assert be.model is not model
    be.reset(pull_history=[f])
    assert np.linalg.norm(be.tip_position() - solve_statics(f, thin).tip_position) < 0.005 * REACH


def test_bad_inputs_are_refused_by_name():
    p = NotchedTubeParams()
    with pytest.raises(ValueError, match="links_per_beam"):
        make_backend("notched_tube", "mujoco", p, links_per_beam=0)
    with pytest.raises(ValueError, match="unknown backend_kwargs"):
        make_backend("notched_tube", "mujoco", p, n_links=3)
    with pytest.raises(ValueError, match="tip_force"):
        make_backend("notched_tube", "mujoco", p, tip_force=[1.0, 2.0])
    be = make_backend("notched_tube", "mujoco", p)
    with pytest.raises(ValueError, match="wire pulls"):
        be.step(np.array([1.0, -1.0, 0.0, 0.0]))
    with pytest.raises(BackendError, match="vectorization_mode='sync'"):
        be.batched(2)


def test_tip_force_acts_at_the_tip_like_the_analytic_one():
    p = NotchedTubeParams()
    force = np.array([0.0, 0.2, 0.0])  # N, lifts the drooping tip
    be = make_backend("notched_tube", "mujoco", p, tip_force=force)
    be.step(np.array([5.0, 0.0, 0.0, 0.0]))
    an = solve_statics(np.array([5.0, 0.0, 0.0, 0.0]), p, tip_force=force).tip_position
    assert an[1] > 1.0
    assert np.linalg.norm(be.tip_position() - an) < 0.005 * REACH


def test_dynamic_mode_lags_then_comes_to_the_quasi_static_rest():
    """The tip approaches over several steps and stops where one quasi-static step from rest
    ends (the wire slides toward the base all the way: the deforming edge of every cone)."""
    env = gym.make(IDS[0], backend="mujoco", backend_kwargs={"dynamic": True})
    env.reset(seed=0, options={"history": "rest"})
    xs = [env.step(np.array([1.0, 0.0], np.float32))[4]["tip_position_mm"][0] for _ in range(12)]
    assert xs[0] < xs[1] < xs[2]  # still moving after the first steps
    assert abs(xs[-1] - xs[-2]) < 1e-3
    static = make_backend("notched_tube", "mujoco", NotchedTubeParams())
    static.step(env.unwrapped.wire_pulls(np.array([1.0, 0.0])))
    assert xs[-1] == pytest.approx(static.tip_position()[0], abs=0.02)
    env.close()


def test_generated_xml_names_every_element_and_has_the_beam_stiffness():
    p = NotchedTubeParams()
    xml = notched_tube_mjcf(p, links_per_beam=3)
    root = ET.fromstring(xml)
    elements = [*list(root.find("worldbody").iter())[1:], *root.find("tendon"), *root.find("actuator")]
    for el in elements:
        if el.tag != "inertial":
            assert el.get("name"), f"an unnamed <{el.tag}>"
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.njnt == 12 * 3 and m.site("tip").id >= 0 and m.camera("side").id >= 0
    k = m.jnt_stiffness[[m.joint(f"beam5_hinge{j}").id for j in (1, 2, 3)]]
    assert 1.0 / np.sum(1.0 / k) / 1e-3 == pytest.approx(p.EI / p.beam_length)  # n·EI/L in series: EI/L
    # x wires cross all 12 gaps, y wires (anchored in ring 2) 11: one motor per wire and gap
    assert m.nu == 12 + 11 + 12 + 11
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site_xpos[m.site("tip").id], [0.0, 0.0, 0.142])
    rings = sum(m.body_mass[m.body(f"ring{i}").id] for i in range(1, 13))
    assert rings == pytest.approx(12 * (p.ring_mass + p.beam_mass) * 1e-3)
    assert tube_constants(p, 3).gravity == pytest.approx((0.0, -9.81, 0.0))


def test_env_renders_mujoco_frames_with_the_target():
    env = gym.make(IDS[0], backend="mujoco", render_mode="rgb_array")
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as exc:  # no OpenGL context on this machine (MUJOCO_GL unset without a display)
        pytest.skip(f"no offscreen GL: {exc}")
    assert frame.shape == (480, 720, 3) and frame.dtype == np.uint8
    hidden = env.unwrapped.backend.render(720, 480)
    assert np.abs(frame.astype(int) - hidden.astype(int)).sum() > 0
    env.step(np.array([1.0, 0.0], np.float32))
    assert np.abs(env.render().astype(int) - frame.astype(int)).sum() > 0
    env.close()


def test_randomization_presets_run_on_the_mujoco_backend():
    env = gym.make(IDS[0], backend="mujoco", randomization="wide")
    _, info = env.reset(seed=1)
    assert "payload_mass" in info["randomized"]
    _, _, _, _, info = env.step(np.array([0.5, -0.5], np.float32))
    assert info["settled"]
    env.close()


def test_vector_env_refuses_it_and_sync_vectorization_runs():
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gym.make_vec(IDS[0], num_envs=2, backend="mujoco")
    envs = gym.make_vec(IDS[0], num_envs=2, vectorization_mode="sync", backend="mujoco")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 12)
    envs.close()


def test_missing_mujoco_names_the_extra(monkeypatch):
    import builtins
    import importlib
    import sys

    real_import = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("No module named 'mujoco'", name="mujoco")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "cj_envs.backends.mujoco_notched_tube", raising=False)
    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    with pytest.raises(BackendError, match=r"needs 'mujoco'.*pip install cj_envs\[mujoco\]"):
        make_backend("notched_tube", "mujoco", NotchedTubeParams())
    monkeypatch.setattr(builtins, "__import__", real_import)
    importlib.import_module("cj_envs.backends.mujoco_notched_tube")


def test_numba_friction_rule_mirrors_the_numpy_one():
    pytest.importorskip("numba", reason="the fast extra is not installed")
    p = NotchedTubeParams()
    history = [np.array([14.0, 0.0, 0.0, 9.0]), np.array([6.0, 0.0, 0.0, 3.0])]
    tips = []
    for engine in ("numpy", "numba"):
        be = make_backend("notched_tube", "mujoco", p, engine=engine)
        assert be.engine == engine
        be.reset(pull_history=history)
        memory = be.segment_tensions()
        for pulls in (history[-1], np.array([3.0, 2.0, 0.0, 0.0]), np.array([14.0, 0.0, 0.0, 9.0])):
            np.testing.assert_allclose(be.gap_tensions(pulls, memory, engine="numba"),
                                       be.gap_tensions(pulls, memory, engine="numpy"), rtol=1e-12, atol=1e-12)
        tips.append(be.tip_position())
    np.testing.assert_allclose(tips[0], tips[1], atol=1e-9)
    with pytest.raises(ValueError, match="unknown engine"):
        make_backend("notched_tube", "mujoco", p, engine="cuda")


def test_applied_wire_forces_are_the_tendon_motors_forces():
    """Without tendons the backend applies the gap tensions as hinge torques: at a bent state they
    equal what MuJoCo's gap-tendon motors apply (numpy and numba), and the rest states of both
    models are the same."""
    p = NotchedTubeParams()
    engines = ["numpy"]
    try:
        import numba  # noqa: F401

        engines.append("numba")
    except ImportError:
        pass
    with_tendons = make_backend("notched_tube", "mujoco", p, tendons=True, engine="numpy")
    with_tendons.step(np.array([9.0, 4.0, 0.0, 0.0]))
    sim = with_tendons.sim
    tensions = np.random.default_rng(3).uniform(0.0, 10.0, (p.n_wires, p.n_beams))
    sim.data.ctrl[:] = 0.0
    sim.data.ctrl[sim.motor_flat] = tensions[sim.crosses]
    mujoco.mj_forward(sim.model, sim.data)
    reference = sim.data.qfrc_actuator[sim.hinge_dof]
    assert np.abs(reference).max() > 1e-3
    pulls = [np.array([9.0, 4.0, 0.0, 0.0]), np.array([0.0, 2.0, 12.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])]
    for engine in engines:
        bare = make_backend("notched_tube", "mujoco", p, tendons=False, engine=engine)
        assert bare.model.ntendon == 0 and bare.model.nu == 0
        bare.sim.data.qpos[:] = sim.data.qpos
        mujoco.mj_forward(bare.model, bare.sim.data)
        np.testing.assert_allclose(bare.gap_forces(tensions), reference, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(bare.wire_shortening(), with_tendons.wire_shortening(), atol=1e-12)
        both = make_backend("notched_tube", "mujoco", p, tendons=True, engine=engine)
        bare.reset()
        for q in pulls:
            bare.step(q)
            both.step(q)
            np.testing.assert_allclose(bare.tip_position(), both.tip_position(), atol=1e-8)
            assert bare.settle_info() == both.settle_info()
    with pytest.raises(TypeError, match="tendons"):
        make_backend("notched_tube", "mujoco", p, tendons="no")
    with pytest.raises(ValueError, match="tensions"):
        bare.gap_forces(np.zeros(3))
    assert "<tendon>" not in notched_tube_mjcf(p, wire_tendons=False)


def test_settle_default_converges_faster_to_the_same_rest():
    """The quasi-static default (ω_a·dt = 15, ζ = 8.5) settles in fewer MuJoCo steps than the
    generator's pair (3, 2) and to the same rest state; dynamic mode keeps the generator's."""
    from cj_envs.backends.mujoco_notched_tube import SETTLE_DAMPING_RATIO, SETTLE_OMEGA_DT

    p = NotchedTubeParams()
    fast = make_backend("notched_tube", "mujoco", p)
    slow = make_backend("notched_tube", "mujoco", p, omega_dt=3.0, damping_ratio=2.0)
    assert fast.sim.mjcf["omega_dt"] == SETTLE_OMEGA_DT and fast.sim.mjcf["damping_ratio"] == SETTLE_DAMPING_RATIO
    assert "omega_dt" not in make_backend("notched_tube", "mujoco", p, dynamic=True).sim.mjcf
    steps = np.zeros(2)
    for pulls in np.random.default_rng(2).uniform(0.0, 14.7, (6, 4)):
        for k, be in enumerate((fast, slow)):
            be.reset()
            be.step(pulls)
            assert be.settle_info()["settled"]
            steps[k] += be.settle_info()["settle_steps"]
        np.testing.assert_allclose(fast.tip_position(), slow.tip_position(), atol=1e-4)
    assert steps[0] < 0.75 * steps[1]


def test_pickled_backend_steps_like_the_original():
    """A pickled (or deep-copied) backend steps exactly as the original: the kernels' bound MjData
    views are rebound to the copy's data and the numba module is loaded again."""
    import copy
    import pickle

    for kwargs in ({}, {"dynamic": True}):
        be = make_backend("notched_tube", "mujoco", NotchedTubeParams(), **kwargs)
        be.step(np.array([5.0, 2.0, 0.0, 0.0]))
        copies = [pickle.loads(pickle.dumps(be)), copy.deepcopy(be)]
        for b in (be, *copies):
            b.step(np.array([9.0, 3.0, 0.0, 1.0]))
        for c in copies:
            np.testing.assert_array_equal(c.tip_position(), be.tip_position())
