"""The native vector env of the lattice (LatticeShapeVectorEnv) and its batched statics.

Random actions rarely melt a zone (a zone needs ~8 s of continuous heating), so besides
``assert_matches_sync`` the equivalence is checked with a scripted policy that melts, pulls,
holds and lets the zones solidify, so references change (successive melting) at different
times in different envs.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from vector_check import _compare_infos, _compare_obs, assert_matches_sync

import cj_envs  # noqa: F401
from cj_envs.envs.lattice_shape import LatticeShapeVectorEnv
from cj_envs.models import fm_lattice as fl
from cj_envs.models.fm_lattice import LatticeParams, LatticeReference, ReferenceBatch

P = LatticeParams()
IDS = ["cj_envs/LatticeShape-v0", "cj_envs/LatticeShapeDiscrete-v0"]


class _CyclePolicy:
    """Per env: heat a random set of zones for 10–14 steps with the tendon held, pull, then
    switch the heaters off and hold for 14–18 steps (the zones solidify, the bend commits)."""

    def __init__(self, n: int, discrete: bool, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.n, self.discrete = n, discrete
        self.phase = np.zeros(n, dtype=int)
        self.left = np.zeros(n, dtype=int)
        self.zones = np.zeros((n, 6), dtype=bool)
        self.pull = np.zeros(n)

    def __call__(self) -> np.ndarray:
        for i in range(self.n):
            if self.left[i] == 0:
                self.phase[i] ^= 1
                if self.phase[i]:  # heat
                    self.zones[i] = self.rng.random(6) < 0.35
                    self.left[i] = self.rng.integers(10, 15)
                else:
                    self.left[i] = self.rng.integers(14, 19)
            if self.phase[i] and self.left[i] <= 3:
                self.pull[i] = np.clip(self.pull[i] + self.rng.uniform(-0.5, 1.5), 0.0, 8.0)
            self.left[i] -= 1
        heat = self.zones & (self.phase[:, None] == 1)
        if self.discrete:
            return np.concatenate([heat, np.round(self.pull / 8.0 * 160)[:, None]], axis=1).astype(np.int64)
        return np.concatenate([np.where(heat, 1.0, -1.0), (self.pull / 4.0 - 1.0)[:, None]], axis=1).astype(np.float32)


def _scripted_matches_sync(env_id, *, num_envs=4, steps=120, autoreset_mode="next_step", seed=3,
                           reset_at=(17, 50), **kwargs):
    modes = gym.vector.AutoresetMode
    mode = {"next_step": modes.NEXT_STEP, "same_step": modes.SAME_STEP}[autoreset_mode]
    native = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                          autoreset_mode=autoreset_mode, **kwargs)
    sync = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode},
                        **kwargs)
    policy = _CyclePolicy(num_envs, "Discrete" in env_id, seed)
    stats = {"melted": 0, "committed": 0, "ends": 0, "taut": 0}
    try:
        o1, i1 = native.reset(seed=seed)
        o2, i2 = sync.reset(seed=seed)
        _compare_obs(o1, o2, "reset obs")
        _compare_infos(i1, i2, "reset info", None)
        for t in range(steps):
            if t in reset_at:
                mask = np.zeros(num_envs, dtype=bool)
                mask[t % 2::2] = True
                o1, i1 = native.reset(options={"reset_mask": mask})
                o2, i2 = sync.reset(options={"reset_mask": mask.copy()})
                _compare_obs(o1, o2, f"masked reset at {t}")
                _compare_infos(i1, i2, f"masked reset info at {t}", None)
            a = policy()
            o1, r1, te1, tr1, i1 = native.step(a.copy())
            o2, r2, te2, tr2, i2 = sync.step(a.copy())
            np.testing.assert_array_equal(te1, te2, err_msg=f"step {t}: terminated")
            np.testing.assert_array_equal(tr1, tr2, err_msg=f"step {t}: truncated")
            _compare_obs(o1, o2, f"step {t}: obs")
            np.testing.assert_allclose(r1, r2, rtol=1e-7, atol=1e-7, err_msg=f"step {t}: reward")
            _compare_infos(i1, i2, f"step {t}: info", None)
            state = native.unwrapped.batch.state
            stats["melted"] += int(np.sum(i2["_n_melted"] & (i2["n_melted"] > 0)))
            stats["committed"] += int(np.sum((state.ref_axes > 0).any(axis=1)))
            stats["taut"] += int(np.sum(i2["_tension_N"] & (i2["tension_N"] > 0)))
            stats["ends"] += int(np.sum(te2 | tr2))
    finally:
        native.close()
        sync.close()
    # the check must have exercised what it is about
    assert stats["melted"] > 50 and stats["committed"] > 20 and stats["taut"] > 20 and stats["ends"] >= num_envs, stats
    return stats


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
@pytest.mark.parametrize("env_id", IDS)
def test_random_actions_match_sync_with_randomization(env_id, mode):
    assert_matches_sync(env_id, num_envs=4, steps=40, autoreset_mode=mode, max_episode_steps=12,
                        randomization="wide")


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
@pytest.mark.parametrize("env_id", IDS)
def test_melt_cycles_match_sync_with_randomization(env_id, mode):
    _scripted_matches_sync(env_id, autoreset_mode=mode, max_episode_steps=45, randomization="moderate")


@pytest.mark.parametrize("kwargs", [
    {"goal": "vertices", "observe": "tip", "n_cycles": 1, "randomization": "wide"},
    {"goal": "tip_position", "n_cycles": 2},
    {"backend_kwargs": {"mode": "tension"}, "n_cycles": 3},
    {"backend_kwargs": {"engine": "numpy"}, "randomization": "moderate"},  # the reference engine's batch
])
def test_modes_match_sync(kwargs):
    _scripted_matches_sync("cj_envs/LatticeShape-v0", steps=90, max_episode_steps=40, **kwargs)


def test_reset_options_apply_to_the_envs_reset():
    venv = gym.make_vec("cj_envs/LatticeShape-v0", num_envs=3)
    target = LatticeReference((3, 0, 1), (0.5, 0.0, 0.3))
    _, info = venv.reset(seed=0, options={"target": target})
    assert all(r == target for r in venv.unwrapped.target_references)
    assert np.all(info["n_target_cycles"] == 0)
    _, info = venv.reset(options={"n_cycles": 3, "reset_mask": np.array([True, False, True])})
    assert info["n_target_cycles"][0] == 3 and info["n_target_cycles"][2] == 3 and not info["_n_target_cycles"][1]
    with pytest.raises(ValueError, match="unknown reset options"):
        venv.reset(options={"targett": None})
    venv.close()
    with pytest.raises(ValueError, match="analytic"):
        LatticeShapeVectorEnv(2, backend="mujoco")


def test_actions_are_checked_as_in_the_single_env():
    venv = gym.make_vec("cj_envs/LatticeShapeDiscrete-v0", num_envs=2)
    venv.reset(seed=0)
    a = np.zeros((2, 7))
    a[:, 6] = 160.0
    _, _, _, _, info = venv.step(a)  # integer-valued floats are those integers
    np.testing.assert_array_equal(info["tendon_command_mm"], [8.0, 8.0])
    a[1, 6] = 159.5  # the base's int cast would make it 159 unasked
    with pytest.raises(ValueError, match="must be finite integers"):
        venv.step(a)
    a[1, 6] = 161
    with pytest.raises(ValueError, match="not in"):
        venv.step(a)
    venv.close()
    cont = gym.make_vec("cj_envs/LatticeShape-v0", num_envs=2)
    cont.reset(seed=0)
    _, _, _, _, info = cont.step(np.full((2, 7), 9.0))  # clipped, as the single env clips
    np.testing.assert_array_equal(info["tendon_command_mm"], [8.0, 8.0])
    cont.close()


def test_obs_clipped_per_env():
    # the wide preset's rooms (19-31 °C) stay within the temperature bounds (T / 100 °C); a
    # room below 0 °C does not: the envs that draw one are flagged, the others not
    spec = {"T_ambient": {"dist": "uniform", "low": -10.0, "high": 30.0}}
    venv = gym.make_vec("cj_envs/LatticeShape-v0", num_envs=6, randomization=spec)
    obs, info = venv.reset(seed=1)
    sl = venv.unwrapped.template.obs_slices["temperature"]
    cold = np.asarray(info["randomized"]["T_ambient"]) < 0.0
    assert info["obs_clipped"].dtype == bool and 0 < cold.sum() < 6, cold
    np.testing.assert_array_equal(info["obs_clipped"], cold)
    np.testing.assert_array_equal(info["obs_clipped"], np.all(obs[:, sl] == 0.0, axis=1))
    _, _, _, _, info = venv.step(np.zeros((6, 7)))
    assert info["obs_clipped"].dtype == bool and info["obs_clipped"].shape == (6,)
    np.testing.assert_array_equal(info["obs_clipped"], cold)  # the compiled task code flags the same
    venv.close()
    wide = gym.make_vec("cj_envs/LatticeShape-v0", num_envs=16, randomization="wide")
    _, info = wide.reset(seed=1)
    assert not info["obs_clipped"].any()
    for _ in range(30):
        *_, info = wide.step(wide.action_space.sample())
        assert not info["obs_clipped"].any()
    wide.close()


# ------------------------------------------------------------------------------------------
# batched statics


def _cases(rng, n):
    axes = rng.integers(0, 4, (n, 3))
    axes[0] = (1, 2, 3)
    refs_axes = np.where(rng.random((n, 3)) < 0.4, axes, 0)
    refs_axes[axes == 0] = rng.integers(0, 4, (n, 3))[axes == 0]
    bends = np.where(refs_axes > 0, rng.uniform(-0.8, 0.8, (n, 3)), 0.0)
    return axes, ReferenceBatch(refs_axes, bends)


def test_batched_statics_equal_one_by_one():
    rng = np.random.default_rng(11)
    n = 40
    axes, refs = _cases(rng, n)
    d = rng.uniform(-1.0, 12.0, n)  # slack, taut and stalled commands
    q0 = rng.uniform(-0.5, 0.5, (n, 3))
    t0 = np.where(rng.random(n) < 0.5, rng.uniform(0.0, 25.0, n), np.nan)
    f = rng.uniform(0.0, 20.0, n)
    bd = fl.solve_displacement(axes, d, P, refs, q0=q0, tension0=t0)
    bt = fl.solve_tension(axes, f, P, refs, q0=q0)
    kinds = set()
    for i in range(n):
        one = fl.solve_displacement(axes[i], d[i], P, refs[i], q0=q0[i],
                                    tension0=None if np.isnan(t0[i]) else t0[i])
        kinds.add((one.slack, one.saturated))
        np.testing.assert_allclose(bd.angles[i], one.angles, atol=1e-12)
        for name in ("tension", "tendon_length", "residual", "length_residual"):
            assert getattr(bd, name)[i] == pytest.approx(getattr(one, name), abs=1e-12), name
        for name in ("slack", "saturated", "converged", "iterations"):
            assert getattr(bd, name)[i] == getattr(one, name), name
        one = fl.solve_tension(axes[i], f[i], P, refs[i], q0=q0[i])
        np.testing.assert_allclose(bt.angles[i], one.angles, atol=1e-12)
        assert bt.converged[i] == one.converged and bt.iterations[i] == one.iterations
    assert kinds >= {(True, False), (False, False), (False, True)}  # every branch ran in the batch
    assert np.all(bd.converged) and np.all(bt.converged)


def test_a_failing_element_leaves_the_others_alone():
    rng = np.random.default_rng(12)
    n = 12
    axes, refs = _cases(rng, n)
    axes[:, :] = np.maximum(axes, 1)
    refs = ReferenceBatch(np.where(refs.axes == axes, refs.axes, 0), np.where(refs.axes == axes, refs.bends, 0.0))
    d = rng.uniform(0.5, 4.0, n)
    full = fl.solve_displacement(axes, d, P, refs)
    starved = fl.solve_displacement(axes, d, P, refs, max_iter=1)  # the fallback gets one step
    # a stiffness so large that no tension within the stall force pulls the tendon: stalls
    k = np.full(n, P.joint_stiffness)
    k[3] = 1e6
    stacked = fl.LatticeParams.__new__(fl.LatticeParams)
    for name, value in P.__dict__.items():
        object.__setattr__(stacked, name, value)
    object.__setattr__(stacked, "joint_stiffness", k)
    mixed = fl.solve_displacement(axes, d, stacked, refs)
    for st in (full, starved, mixed):
        assert np.all(np.isfinite(st.angles)) and np.all(np.isfinite(st.tension))
    assert mixed.saturated[3] and not full.saturated[3]
    others = np.arange(n) != 3
    np.testing.assert_array_equal(mixed.angles[others], full.angles[others])
    # an element that cannot converge reports it, finite, without disturbing the rest
    bad = fl.solve_tension(axes, np.full(n, 10.0), P, refs, max_iter=1)
    good = fl.solve_tension(axes, np.full(n, 10.0), P, refs)
    assert not np.all(bad.converged) and np.all(good.converged) and np.all(np.isfinite(bad.angles))


def test_batched_transition_equals_one_by_one():
    n = 6
    singles = [fl.initial_state(P) for _ in range(n)]
    batch = fl.initial_batch_state(P, n)
    policy = _CyclePolicy(n, False, seed=5)
    for _ in range(70):
        a = policy()
        heat = (a[:, :6] > 0).astype(float)
        pull = 0.5 * (a[:, 6].astype(float) + 1.0) * 8.0
        batch = fl.step_batch(batch, heat, pull, 1.0, P)
        singles = [fl.step(s, heat[i], pull[i], 1.0, P) for i, s in enumerate(singles)]
        for i, s in enumerate(singles):
            np.testing.assert_allclose(batch.angles[i], s.angles, atol=1e-12)
            assert tuple(batch.ref_axes[i]) == s.reference.axes
            np.testing.assert_allclose(batch.ref_bends[i], s.reference.bends, atol=1e-12)
    assert np.any(batch.ref_axes > 0)


@pytest.mark.parametrize("mode, hi", [("displacement", 8.0), ("tension", 6.0)])
@pytest.mark.parametrize("held", [1.0, 0.5, 0.1])
def test_unchanged_statics_inputs_reuse_the_solution(mode, hi, held):
    """A lattice whose axes, reference and command did not change keeps its last solution (no
    solve, 0 iterations); the result equals a fresh warm-started solve of every lattice, whether
    all, half or a few of the batch hold (the three paths of step_batch)."""
    import dataclasses

    from cj_envs.backends.lattice import AnalyticLatticeBatch

    rng = np.random.default_rng(11)
    n = 24
    s = fl.initial_batch_state(P, n)
    cmd = np.zeros(n)
    reused = 0
    for t in range(80):
        if t % 20 == 0:
            zones = rng.random((n, 6)) < 0.5
        heat = (zones & ((t % 40) < 20)).astype(float)
        cmd = np.where(rng.random(n) < 1.0 - held, rng.uniform(0, hi, n), cmd) if t % 7 else rng.uniform(0, hi, n)
        new = fl.step_batch(s, heat, cmd, 1.0, P, mode)
        fresh = fl.step_batch(dataclasses.replace(s, command=None), heat, cmd, 1.0, P, mode)
        for name in ("angles", "tension", "tendon_length", "saturated", "slack", "converged"):
            np.testing.assert_allclose(getattr(new.statics, name), getattr(fresh.statics, name), rtol=0, atol=1e-12,
                                       err_msg=f"{name} at step {t}")
        if s.statics is not None:
            same = np.all(new.axes == s.axes, axis=1) & (cmd == s.command) & s.statics.converged
            np.testing.assert_array_equal(new.statics.iterations[same], 0)
            reused += int(same.sum())
        s = new
    assert reused > 0.3 * n * 80 * held
    # a reset lattice is solved afresh (its command is forgotten), others keep theirs
    b = AnalyticLatticeBatch(P, 3, mode=mode)
    for _ in range(12):
        b.step(np.tile([1.0, 1, 0, 0, 0, 0], (3, 1)), np.full(3, 1.0))
    b.reset([1])
    assert np.isnan(b.state.command[1]) and np.all(b.state.command[[0, 2]] == 1.0)
    b.set_params(dataclasses.replace(P, joint_stiffness=6.0))
    assert b.state.command is None
