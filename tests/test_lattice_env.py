"""Task logic of cj_envs/LatticeShape-v0 (the generic checks are in tests/test_envs.py)."""

from __future__ import annotations

import importlib.util
import math

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.agents.lattice_planner import LatticePlanner, fit_bends
from cj_envs.envs.lattice_shape import single_cycle_family
from cj_envs.models import fm_lattice as fl
from cj_envs.models.fm_lattice import LatticeParams, LatticeReference

gym.register_envs(cj_envs)
ENV_ID = "cj_envs/LatticeShape-v0"
P = LatticeParams()
needs_numba = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                 reason="numba is not installed (pip install 'cj_envs[fast]')")


def _goal(env, obs):
    base = env.unwrapped
    g = np.array(obs[base.obs_slices["goal"]], dtype=float)
    if base.goal == "tip_pose":
        g[:3] *= 60.0
    else:
        g *= 60.0
    return g


def _hold(env):
    """An action with every heater off and the tendon command at its actual displacement."""
    base = env.unwrapped
    d = base.backend.tendon_displacement()
    return np.concatenate([-np.ones(6), [2 * d / base.max_tendon_mm - 1]]).astype(np.float32)


@pytest.mark.parametrize("goal", ["tip_pose", "tip_position", "vertices"])
def test_goal_in_the_observation_is_the_target_shape(goal):
    env = gym.make(ENV_ID, goal=goal)
    obs, _ = env.reset(seed=1)
    shape = fl.lattice_shape((0, 0, 0), np.zeros(3), P, env.unwrapped.target_reference)
    if goal == "vertices":
        expected = shape.vertices.ravel()
    elif goal == "tip_position":
        expected = shape.tip[:3, 3]
    else:
        expected = np.concatenate([shape.tip[:3, 3], shape.tip[:3, 2]])
    np.testing.assert_allclose(_goal(env, obs), expected, atol=1e-4)  # float32 observation


def test_targets_replay_as_feasible_cycles():
    env = gym.make(ENV_ID)
    for seed in range(6):
        env.reset(seed=seed)
        base = env.unwrapped
        ref = LatticeReference()
        assert 1 <= len(base.target_cycles) <= 3
        for cycle in base.target_cycles:
            st = fl.solve_displacement(cycle["axes"], cycle["displacement_mm"], P, ref)
            assert st.converged and not st.saturated and not st.slack
            np.testing.assert_allclose(st.angles, cycle["angles"], atol=1e-6)
            melted = np.array(cycle["axes"]) > 0
            assert np.all(np.abs(st.angles[melted]) >= base.min_bend_rad)
            ref = fl.solidify(ref, cycle["axes"], st.angles)
        np.testing.assert_allclose(ref.bends, base.target_reference.bends, atol=1e-6)


def test_single_cycle_family_is_the_statics():
    fam = single_cycle_family(P)
    rng = np.random.default_rng(0)
    from cj_envs.envs.lattice_shape import _SELECTIONS

    for _ in range(6):
        c, j = int(rng.integers(len(_SELECTIONS))), int(rng.integers(len(fam.s)))
        st = fl.solve_tension(_SELECTIONS[c], fam.s[j] * P.joint_stiffness, P)
        # the table interpolates θ(s) linearly between grid points: microns at the tip
        np.testing.assert_allclose(fl.tip_pose(_SELECTIONS[c], st.angles, P), fam.tips[c, j], atol=5e-3)


def test_two_cycle_targets_are_out_of_reach_of_one_cycle():
    """Checked against the statics itself: the target's own axes, pulled once from flat to any
    displacement, miss it by more than the tolerance (and the family says the same)."""
    env = gym.make(ENV_ID, n_cycles=2)
    fam = single_cycle_family(P)
    for seed in range(4):
        env.reset(seed=seed)
        base = env.unwrapped
        ref = base.target_reference
        target = fl.lattice_shape((0, 0, 0), np.zeros(3), P, ref)
        assert fam.margin(target, "tip_pose", (1.0, 3.0, 1.5)) > base.single_cycle_margin
        axes = np.array(ref.axes)
        q, f = None, None
        best = math.inf
        for d in np.linspace(0.05, 8.0, 160):
            st = fl.solve_displacement(axes, d, P, q0=q, tension0=f)
            q, f = st.angles, st.tension
            tip = fl.tip_pose(axes, st.angles, P)
            pos = np.linalg.norm(tip[:3, 3] - target.tip[:3, 3])
            ang = math.degrees(math.acos(np.clip(tip[:3, 2] @ target.tip[:3, 2], -1, 1)))
            best = min(best, max(pos / 1.0, ang / 3.0))
        assert best > 1.0


def test_success_needs_the_tolerance_and_a_frozen_shape():
    env = gym.make(ENV_ID, goal="tip_position")
    base = env.unwrapped
    target = LatticeReference((3, 0, 0), (0.6, 0.0, 0.0))
    # bends of segment 0 whose tip lies just inside and just outside the 1 mm tolerance
    tip0 = fl.tip_pose((0, 0, 0), np.zeros(3), P, target)[:3, 3]

    def bend_at(err_mm):
        lo, hi = 0.6, 0.7
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            e = np.linalg.norm(fl.tip_pose((3, 0, 0), (mid, 0, 0), P)[:3, 3] - tip0)
            lo, hi = (mid, hi) if e < err_mm else (lo, mid)
        return lo

    for err, expected in ((0.95, True), (1.05, False)):
        env.reset(seed=0, options={"target": {"axes": (3, 0, 0), "bends": (0.6, 0.0, 0.0)}})
        base.backend.reset(reference=LatticeReference((3, 0, 0), (bend_at(err), 0.0, 0.0)))
        _, r, term, trunc, info = env.step(_hold(env))
        assert info["tip_error_mm"] == pytest.approx(err, abs=1e-3)
        assert info["is_success"] is expected and term is expected
        assert info["reward_success"] == (base.success_bonus if expected else 0.0)
    # exactly on target but a zone molten (the flat segment 2, tendon held): not yet a success
    env.reset(seed=0, options={"target": target})
    base.backend.reset(reference=target)
    a = _hold(env)
    a[4] = 1.0
    for _ in range(9):
        _, _, term, _, info = env.step(a)
    assert info["n_melted"] == 1 and info["within_tolerance"] and not info["is_success"] and not term
    a[4] = -1.0
    while info["n_melted"]:
        _, _, term, _, info = env.step(a)
    assert info["is_success"] and term


def test_vertex_goal_succeeds_on_the_largest_vertex_error():
    env = gym.make(ENV_ID, goal="vertices")
    base = env.unwrapped
    target = LatticeReference((1, 0, 0), (0.5, 0.0, 0.0))
    env.reset(seed=0, options={"target": target})
    base.backend.reset(reference=LatticeReference((1, 0, 0), (0.55, 0.0, 0.0)))
    _, _, _, _, info = env.step(_hold(env))
    assert info["vertex_rms_error_mm"] < base.vertex_tolerance_mm < info["vertex_max_error_mm"]
    assert not info["is_success"]


@pytest.mark.parametrize("engine", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_non_convergence_keeps_the_previous_state(monkeypatch, engine):
    env = gym.make(ENV_ID, backend_kwargs={"engine": engine})
    env.reset(seed=0)
    a = np.array([1, 1, -1, -1, -1, -1, -1], dtype=np.float32)
    for _ in range(9):
        env.step(a)
    be = env.unwrapped.backend
    before = be.vertex_positions()
    if engine == "numpy":
        real = fl._displacement_core  # the batched statics the transition calls

        def broken(*args, **kwargs):
            out = real(*args, **kwargs)
            out.angles = out.angles + 0.3
            out.converged[:] = False
            return out

        monkeypatch.setattr(fl, "_displacement_core", broken)
    else:  # the compiled solve, given no iterations, cannot reach a new pull
        monkeypatch.setattr(be.batch, "_limits", (1e-9, 1e-8, 0))
    a[6] = -0.5  # pull 2 mm (within the crease's reach: a real solve, not the stall)
    obs, r, *_, info = env.step(a)
    assert info["solver_failed"] and np.all(np.isfinite(obs)) and np.isfinite(r)
    np.testing.assert_array_equal(be.vertex_positions(), before)
    monkeypatch.undo()
    *_, info = env.step(a)
    assert not info["solver_failed"] and np.abs(be.vertex_positions() - before).max() > 1.0


def test_backend_in_tension_mode_bends_only_melted_axes():
    from cj_envs.backends import make_backend

    be = make_backend("lattice", "analytic", P, mode="tension")
    be.reset()
    for _ in range(9):
        be.step(np.array([0, 0, 1, 1, 0, 0, 0.0]))
    assert be.compliant_axes().tolist() == [0, 3, 0]
    be.step(np.array([0, 0, 1, 1, 0, 0, 2.0]))  # 2 N
    assert be.tendon_tension() == 2.0 and be.converged()
    bends = be.segment_bends()
    assert bends[0] == 0.0 and bends[2] == 0.0 and bends[1] > 0.3
    # k θ = f·(moment arm): the equilibrium of eq. k q = Jᵀ f
    arm = -fl.tendon_jacobian((0, 3, 0), bends, P)[1]
    assert P.joint_stiffness * bends[1] == pytest.approx(2.0 * arm, rel=1e-8)


def test_action_decoding():
    env = gym.make(ENV_ID)
    base = env.unwrapped
    heaters, d = base._decode(np.array([0.1, -0.1, 0.0, 1, -1, 0.5, -1.0]))
    np.testing.assert_array_equal(heaters, [1, 0, 0, 1, 0, 1])
    assert d == 0.0
    assert base._decode(np.array([0, 0, 0, 0, 0, 0, 1.0]))[1] == pytest.approx(base.max_tendon_mm)
    denv = gym.make("cj_envs/LatticeShapeDiscrete-v0")
    db = denv.unwrapped
    assert isinstance(denv.action_space, gym.spaces.MultiDiscrete)
    heaters, d = db._decode(np.array([1, 0, 1, 0, 0, 1, 80]))
    np.testing.assert_array_equal(heaters, [1, 0, 1, 0, 0, 1])
    assert d == pytest.approx(80 / (db.tendon_levels - 1) * db.max_tendon_mm)
    with pytest.raises(ValueError):
        db._decode(np.array([2, 0, 0, 0, 0, 0, 0]))


def test_arguments_and_reset_options_are_checked():
    with pytest.raises(ValueError, match="goal"):
        gym.make(ENV_ID, goal="tip_orientation")
    with pytest.raises(ValueError, match="n_cycles"):
        gym.make(ENV_ID, n_cycles=4)
    with pytest.raises(ValueError, match="max_tendon_mm"):
        gym.make(ENV_ID, max_tendon_mm=-1.0)
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"targett": None})
    with pytest.raises(ValueError, match="unknown target keys"):
        env.reset(seed=0, options={"target": {"axes": (1, 0, 0), "bend": (0.2, 0, 0)}})
    _, info = env.reset(seed=0, options={"n_cycles": 3})
    assert info["n_target_cycles"] == 3


def test_ik_recovers_the_target_bends():
    ref = LatticeReference((2, 3, 1), (-0.4, 0.7, 0.3))
    shape = fl.lattice_shape((0, 0, 0), np.zeros(3), P, ref)
    target = np.concatenate([shape.tip[:3, 3], shape.tip[:3, 2]])
    axes, bends, res = fit_bends(target, "tip_pose", P)
    assert res < 1e-4
    np.testing.assert_allclose(fl.tip_pose(axes, bends, P), shape.tip, atol=1e-4)


@pytest.mark.parametrize("kwargs", [{}, {"randomization": "moderate"}])
def test_planner_freezes_two_cycle_targets(kwargs):
    env = gym.make(ENV_ID, n_cycles=2, **kwargs)
    agent = LatticePlanner()
    for seed in range(3):
        obs, info = env.reset(seed=500 + seed)
        agent.reset(env, obs, info)
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(agent.act(obs))
            done = term or trunc
        assert info["is_success"], (seed, info["tip_error_mm"], info["normal_error_deg"])
        assert info["t_s"] < 60.0


def test_random_agent_and_episode_metrics():
    from cj_envs.evaluation import RandomAgent, evaluate

    res = evaluate(ENV_ID, RandomAgent(seed=0), n_episodes=2)
    ep = res.episodes[0]
    for key in ("success", "final_error_mm", "final_tip_error_mm", "heater_seconds", "time_to_success_s"):
        assert key in ep and np.isfinite(ep[key])
    assert ep["length"] == 90 and ep["success"] == 0.0


@pytest.mark.parametrize("algo, env_id", [("ppo", ENV_ID), ("sac", ENV_ID), ("ppo", "cj_envs/LatticeShapeDiscrete-v0")])
def test_sb3_smoke_training(tmp_path, algo, env_id):
    from cj_envs.training import load_agent, train

    over = {"learning_starts": 250} if algo == "sac" else {"n_steps": 64, "batch_size": 64, "n_epochs": 1}
    run = train(algo, env_id, seed=0, n_timesteps=300, log_dir=tmp_path, hyperparams=over)
    assert run.model_path.is_file()
    agent = load_agent(run.run_dir)
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    assert env.action_space.contains(np.asarray(agent.act(obs)).astype(env.action_space.dtype))


@pytest.mark.parametrize("goal", ["tip_pose", "tip_position", "vertices"])
def test_family_margin_equals_scoring_every_member(goal):
    """margin() scores only the members near the target (k-d tree): the same as all of them."""
    from cj_envs.envs.lattice_shape import sample_target

    fam = single_cycle_family(P)
    rng = np.random.default_rng(3)
    for _ in range(8):
        ref, _ = sample_target(rng, P, int(rng.integers(1, 4)))
        shape = fl.lattice_shape((0, 0, 0), np.zeros(3), P, ref)
        tt = shape.tip
        pos = np.linalg.norm(fam.tips[..., :3, 3] - tt[:3, 3], axis=-1)
        if goal == "tip_position":
            brute = pos.min()
        elif goal == "tip_pose":
            c = np.clip(fam.tips[..., :3, 2] @ tt[:3, 2], -1, 1)
            brute = np.min(np.maximum(pos, np.degrees(np.arccos(c)) / 3.0))
        else:
            c, j = np.nonzero(pos <= 4.5)
            err = np.linalg.norm(fam.vertices((c, j)) - shape.vertices, axis=-1).max(-1) if c.size else [4.5]
            brute = min(np.min(err) / 1.5, 3.0)
        assert fam.margin(shape, goal, (1.0, 3.0, 1.5)) == pytest.approx(brute, abs=1e-12)


@pytest.mark.parametrize("goal", ["tip_pose", "tip_position", "vertices"])
def test_family_margins_of_a_batch_equal_one_by_one(goal):
    """margins() of several targets at once (and other tolerances) == margin() of each, and
    == scoring every member for the pose goal."""
    from cj_envs.envs.lattice_shape import sample_targets

    fam = single_cycle_family(P)
    rngs = [np.random.default_rng(s) for s in range(12)]
    refs = [r for r, _ in sample_targets(rngs, [P] * 12, [1, 2, 3] * 4)]
    shapes = [fl.lattice_shape((0, 0, 0), np.zeros(3), P, r) for r in refs]
    tips = np.stack([s.tip for s in shapes])
    verts = np.stack([s.vertices for s in shapes])
    for tols in ((1.0, 3.0, 1.5), (2.5, 6.0, 3.0)):
        batch = fam.margins(tips, verts, goal, tols)
        one = [fam.margin(s, goal, tols) for s in shapes]
        np.testing.assert_allclose(batch, one, rtol=0, atol=1e-12)
        if goal == "tip_pose":
            pos = np.linalg.norm(fam.tips[None, ..., :3, 3] - tips[:, None, None, :3, 3], axis=-1)
            c = np.clip(np.einsum("smk,nk->nsm", fam.tips[..., :3, 2], tips[:, :3, 2]), -1, 1)
            brute = np.maximum(pos / tols[0], np.degrees(np.arccos(c)) / tols[1]).min(axis=(1, 2))
            np.testing.assert_allclose(batch, brute, rtol=0, atol=1e-9)


# ------------------------------------------------------------------------------------------
# actions and the observation bounds (issues 15, 16)


def _rollout(env_id, actions, seed=2, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    return [env.step(a) for a in actions]


def test_continuous_actions_beyond_the_bounds_are_clipped_as_documented():
    rng = np.random.default_rng(0)
    inside = [rng.uniform(-1, 1, 7) for _ in range(12)]
    inside += [np.array([1, 1, 0, 0, 0, 0, 1.0])] * 10  # heat segment 0 and pull to the tendon's maximum
    beyond = [np.where(np.abs(a) == 1.0, 7.0 * a, a) for a in inside]  # the bound values pushed far out
    assert any(np.abs(a).max() > 1 for a in beyond)
    for (o1, r1, *_, i1), (o2, r2, *_, i2) in zip(_rollout(ENV_ID, inside), _rollout(ENV_ID, beyond), strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and i1["tendon_command_mm"] == i2["tendon_command_mm"]
    assert i2["tendon_command_mm"] == pytest.approx(8.0)


@pytest.mark.parametrize("env_id", [ENV_ID, "cj_envs/LatticeShapeDiscrete-v0"])
@pytest.mark.parametrize("bad, match", [
    (np.zeros(6), r"action must have shape \(7,\)"),
    (np.zeros((1, 7)), r"action must have shape \(7,\)"),
    ([0.0] * 6 + [np.nan], "action"),
    ([0.0] * 6 + [np.inf], "action"),
    ("abcdefg", r"action must be 7 numbers, shape \(7,\)"),
    (None, r"action must have shape \(7,\)"),
])
def test_bad_actions_are_refused_naming_the_action(env_id, bad, match):
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(bad)


def test_discrete_actions_are_checked_and_used_as_the_same_array():
    env = gym.make("cj_envs/LatticeShapeDiscrete-v0")
    env.reset(seed=0)
    # 160.99 passed an int-cast check and then commanded 8.05 mm, past the 8 mm maximum
    for bad in ([0, 0, 0, 0, 0, 0, 160.99], [0.5, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, -0.2]):
        with pytest.raises(ValueError, match="must be finite integers"):
            env.step(np.array(bad))
    for bad in ([0, 0, 0, 0, 0, 0, 161], [2, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, -1, 0]):
        with pytest.raises(ValueError, match="is not in MultiDiscrete"):
            env.step(np.array(bad))
    # integer-valued floats are those integers, and a float array is used as the int array it equals
    ints = [np.array([1, 0, 0, 0, 0, 1, k]) for k in (0, 40, 160, 160, 80)]
    floats = [a.astype(np.float64) for a in ints]
    for (o1, r1, *_, i1), (o2, r2, *_, i2) in zip(_rollout("cj_envs/LatticeShapeDiscrete-v0", ints),
                                                  _rollout("cj_envs/LatticeShapeDiscrete-v0", floats), strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and i1["tendon_command_mm"] == i2["tendon_command_mm"] <= 8.0
    assert i1["tendon_command_mm"] == pytest.approx(4.0)


def test_obs_clipped_flags_what_the_observation_bounds_hide():
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=0)
    assert info["obs_clipped"] is False
    rng = np.random.default_rng(1)
    for _ in range(20):
        *_, info = env.step(rng.uniform(-1, 1, 7))
        assert info["obs_clipped"] is False  # nominal params stay within the bounds
    # temperatures are observed as T / 100 °C: the presets' rooms (19-31 °C) stay within [0, 1]
    for preset in ("moderate", "wide"):
        env = gym.make(ENV_ID, randomization=preset)
        _, info = env.reset(seed=2)
        clipped = [info["obs_clipped"]]
        for _ in range(200):
            *_, term, trunc, info = env.step(rng.uniform(-1, 1, 7))
            clipped.append(info["obs_clipped"])
            if term or trunc:
                clipped.append(env.reset()[1]["obs_clipped"])
        assert not any(clipped), preset
    # a room below 0 °C lies outside them: clipped to 0 and flagged
    cold = gym.make(ENV_ID, randomization={"T_ambient": {"dist": "uniform", "low": -10.0, "high": -5.0}})
    obs, info = cold.reset(seed=0)
    sl = cold.unwrapped.obs_slices["temperature"]
    assert info["obs_clipped"] is True and np.all(obs[sl] == 0.0)
    *_, info = cold.step(np.array([1, 1, 1, 1, 1, 1, -1.0]))  # heating lifts every zone above 0 °C
    obs = cold.unwrapped._obs()[0]
    assert np.all(obs[sl] > 0.0) and info["obs_clipped"] is False
