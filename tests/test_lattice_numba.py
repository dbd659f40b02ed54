"""The lattice's numba engine against its numpy reference (``_fm_lattice_kernels`` mirrors
``fm_lattice``'s statics, shapes and transition; they must agree to 1e-9)."""

from __future__ import annotations

import dataclasses
import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.backends.lattice import AnalyticLatticeBatch
from cj_envs.envs.lattice_shape import sample_targets
from cj_envs.models import fm_lattice as fl
from cj_envs.models._params import stack_params
from cj_envs.randomization import Randomizer

gym.register_envs(cj_envs)
HAS_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(
    not HAS_NUMBA, reason="numba is not installed (pip install 'cj_envs[fast]'): the numba engine is not tested"
)
TOL = 1e-9  # the solves stop at |∂U/∂q| ≤ 1e-9 N·mm and |L − L_free| ≤ 1e-8 mm; both engines take the same steps
P = fl.LatticeParams()
QUERIES = ("vertex_positions", "tip_frame", "eyelet_positions", "temperatures", "melted", "compliant_axes",
           "bend_axes", "segment_bends", "tendon_tension", "tendon_displacement", "tendon_saturated", "converged")
STATICS = ("angles", "tension", "tendon_length", "tendon_displacement", "slack", "saturated", "converged",
           "residual", "length_residual", "iterations")


def _worst(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    same_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
    return float(np.max(np.where(same_inf, 0.0, np.abs(a - b)), initial=0.0))


def _random_rows(rng, B: int):
    """Selections under random references (locked segments solid), warm starts and tensions."""
    ref_axes = rng.integers(0, 4, (B, 3))
    ref_bends = np.where(ref_axes > 0, rng.uniform(-1.2, 1.2, (B, 3)), 0.0)
    axes = rng.integers(0, 4, (B, 3))
    axes = np.where((ref_axes > 0) & (axes != ref_axes), 0, axes)
    angles = rng.uniform(-0.6, 0.6, (B, 3)) * (rng.random((B, 1)) < 0.7)
    tension = np.where(rng.random(B) < 0.5, rng.uniform(0.0, 25.0, B), 0.0)
    return axes, ref_axes, ref_bends, angles, tension


@needs_numba
@pytest.mark.parametrize("routing", ["eyelets", "channel"])
@pytest.mark.parametrize("mode", ["displacement", "tension"])
def test_statics_agree_on_random_rows(mode, routing):
    rng = np.random.default_rng(11)
    B = 600
    base = dataclasses.replace(P, tendon_routing=routing)
    params = stack_params([dataclasses.replace(base, joint_stiffness=float(rng.uniform(3, 8)),
                                               tendon_height=float(rng.uniform(2.6, 3.4)),
                                               tendon_force_max=float(rng.uniform(16, 24)),
                                               silicone_memory=float(rng.uniform(0.0, 1.0))) for _ in range(B)])
    axes, ra, rb, angles, tension = _random_rows(rng, B)
    cmd = rng.uniform(0, 10, B) if mode == "displacement" else rng.uniform(0, 5, B) * (rng.random(B) < 0.9)
    c = fl._Consts.of(params)
    ref = fl._solve_rows(axes, ra, rb, angles, tension, cmd, c, mode)
    fast = fl._solve_rows_numba(axes, ra, rb, angles, tension, cmd, fl.kernel_constants(params, B), c.channel, mode)
    for name in STATICS:
        assert _worst(getattr(ref, name), getattr(fast, name)) <= TOL, name
    # every branch was taken: slack, stall, tendon-loaded solves
    if mode == "displacement":
        assert ref.slack.sum() > 10 and ref.saturated.sum() > 10 and (~ref.slack & ~ref.saturated).sum() > 10
    assert ref.converged.all()


@needs_numba
@pytest.mark.parametrize("routing", ["eyelets", "channel"])
@pytest.mark.parametrize("mode", ["displacement", "tension"])
def test_backends_agree_over_random_heater_and_tendon_sequences(mode, routing):
    rng = np.random.default_rng(3 if mode == "displacement" else 4)
    n = 24
    base = dataclasses.replace(P, tendon_routing=routing)
    rand = Randomizer.from_arg("wide", base, "LatticeShape")
    ref, fast = (AnalyticLatticeBatch(base, n, mode=mode, engine=e) for e in ("numpy", "numba"))
    assert (ref.engine, fast.engine) == ("numpy", "numba")
    hi = 8.0 if mode == "displacement" else 3.0
    committed = saturated = 0
    zones = np.zeros((n, 6), dtype=bool)
    for t in range(120):
        if t % 40 == 30:  # some lattices reset with drawn params (per-env constants)
            idx = rng.choice(n, 6, replace=False)
            draws = [rand.sample(rng)[0] for _ in idx]
            for b in (ref, fast):
                b.set_env_params(idx, draws)
                b.reset(idx)
        if t % 20 == 0:
            zones = rng.random((n, 6)) < 0.5
        heat = (zones & ((t % 40) < 20)).astype(float)
        cmd = rng.uniform(0, hi, n) if t % 3 else np.full(n, 1.0)  # held commands: solutions reused
        ref.step(heat, cmd)
        fast.step(heat, cmd)
        for q in QUERIES:
            assert _worst(getattr(ref, q)(), getattr(fast, q)()) <= TOL, (q, t)
        a, b = ref.state, fast.state
        for name in ("ref_axes", "ref_bends", "angles", "tension", "time", "command"):
            assert _worst(getattr(a, name), getattr(b, name)) <= TOL, (name, t)
        for name in STATICS:
            assert _worst(getattr(a.statics, name), getattr(b.statics, name)) <= TOL, (name, t)
        committed += int((a.ref_axes > 0).sum())
        saturated += int(ref.tendon_saturated().sum())
    assert committed > 50, "no successive melting happened"
    assert mode == "tension" or saturated > 0, "the tendon never stalled"


@needs_numba
def test_queries_are_new_arrays_every_step_and_state_follows_the_params():
    b = AnalyticLatticeBatch(P, 2, engine="numba")
    axes, verts = b.compliant_axes(), b.vertex_positions()
    b.step(np.ones((2, 6)), np.full(2, 2.0))
    for _ in range(10):
        b.step(np.tile([1.0, 0, 0, 0, 0, 0], (2, 1)), np.full(2, 2.0))
    assert np.all(axes == 0) and np.all(verts == fl.grid_vertices(P))  # an earlier info keeps its values
    assert b.state.command is not None and b.state.statics is not None
    b.set_params(dataclasses.replace(P, joint_stiffness=6.0))
    assert b.state.command is None  # new params: every statics is solved afresh


@needs_numba
def test_target_draws_are_the_same_on_both_engines():
    rng = np.random.default_rng(5)
    params = [dataclasses.replace(P, joint_stiffness=float(rng.uniform(3, 8)),
                                  tendon_height=float(rng.uniform(2.6, 3.4))) for _ in range(30)]
    counts = [1 + i % 3 for i in range(30)]
    draws = [sample_targets([np.random.default_rng(i) for i in range(30)], params, counts, engine=e,
                            max_displacement=8.0) for e in ("numpy", "numba")]
    for (r1, c1), (r2, c2) in zip(*draws, strict=True):
        assert r1.axes == r2.axes and len(c1) == len(c2)
        assert _worst(r1.bends, r2.bends) <= TOL


@needs_numba
@pytest.mark.parametrize("env_id", ["cj_envs/LatticeShape-v0", "cj_envs/LatticeShapeDiscrete-v0"])
def test_env_trajectories_agree_on_both_engines(env_id):
    envs = [gym.make(env_id, randomization="wide", backend_kwargs={"engine": e}) for e in ("numpy", "numba")]
    assert envs[1].unwrapped.backend.engine == "numba"
    obs = [e.reset(seed=4)[0] for e in envs]
    envs[0].action_space.seed(4)
    for _ in range(150):
        a = envs[0].action_space.sample()
        out = [e.step(a) for e in envs]
        np.testing.assert_allclose(out[0][0], out[1][0], rtol=0, atol=1e-6)
        assert abs(out[0][1] - out[1][1]) <= 1e-9
        assert out[0][2:4] == out[1][2:4]
        if out[0][2] or out[0][3]:
            obs = [e.reset()[0] for e in envs]
            np.testing.assert_array_equal(obs[0], obs[1])
    for e in envs:
        e.close()


def test_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="engine"):
        AnalyticLatticeBatch(P, 2, engine="cuda")
    with pytest.raises(ValueError, match="engine"):
        gym.make("cj_envs/LatticeShape-v0", backend_kwargs={"engine": "fast"})


@needs_numba
@pytest.mark.slow  # compiles the threaded kernels (~20 s on a busy 2-core machine)
def test_threaded_batches_step_as_the_serial_one():
    rng = np.random.default_rng(9)
    n = 600  # two chunks of >= 256 rows
    serial, threaded = (AnalyticLatticeBatch(P, n, engine="numba", threads=t) for t in (1, 2))
    assert (serial.chunks, threaded.chunks) == (1, 2)
    for t in range(40):
        heat = (rng.random((n, 6)) < 0.5).astype(float) * ((t % 20) < 12)
        cmd = rng.uniform(0, 8, n)
        serial.step(heat, cmd)
        threaded.step(heat, cmd)
        for q in QUERIES:
            np.testing.assert_array_equal(getattr(serial, q)(), getattr(threaded, q)(), err_msg=f"{q} at step {t}")
    envs = [gym.make_vec("cj_envs/LatticeShape-v0", num_envs=n, backend_kwargs={"threads": k}) for k in (1, 2)]
    obs = [e.reset(seed=3)[0] for e in envs]
    np.testing.assert_array_equal(*obs)
    for _ in range(5):
        a = envs[0].action_space.sample()
        out = [e.step(a) for e in envs]
        np.testing.assert_array_equal(out[0][0], out[1][0])
        np.testing.assert_array_equal(out[0][1], out[1][1])
    for e in envs:
        e.close()


def test_threads_are_checked():
    with pytest.raises(ValueError, match="threads"):
        AnalyticLatticeBatch(P, 2, engine="numpy", threads=2)
    with pytest.raises(ValueError, match="threads"):
        AnalyticLatticeBatch(P, 2, threads=0)
    with pytest.raises(ValueError, match="threads"):
        gym.make("cj_envs/LatticeShape-v0", backend_kwargs={"threads": 1.5})
