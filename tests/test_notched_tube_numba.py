"""The notched tube's numba engine against the numpy reference implementation.

The kernel (``cj_envs/models/_notched_tube_kernels.py``) mirrors ``solve_statics`` and the CEIS
functions of ``cj_envs/models/notched_tube.py`` function by function, with its own Carlson R_F,
R_D and AGM Jacobi amplitude in place of scipy's; these tests are what keep the two the same:
the elliptic functions against scipy, and whole solves — the paper's loading/unloading loop,
random pulls with stacked randomized params and a tip force, the full branches, a failing
element — and the envs on either engine. They need numba (the ``fast`` extra) and are
skipped, saying so, without it; the engine-selection tests run either way.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from scipy import special

import cj_envs  # noqa: F401
from cj_envs.backends import BackendError
from cj_envs.backends.notched_tube import AnalyticNotchedTubeBatch
from cj_envs.models import notched_tube as nt
from cj_envs.models._params import stack_params
from cj_envs.randomization import Randomizer

HAS_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(
    not HAS_NUMBA, reason="numba is not installed (pip install 'cj_envs[fast]'): the numba engine is not tested"
)
TOL = 1e-10  # the solves' tolerance: relative change of tensions and deflections per sweep
AGREE_MM = 1e-7  # what that tolerance allows between two solvers' tips and tensions (mm, N)
G = nt.STANDARD_GRAVITY
STATE_FIELDS = ("segment_tension", "beam_deflection", "base_curvature", "beam_loads", "ring_frames", "tip_pose",
                "backbone", "wire_shortening")


def _kernels():
    return pytest.importorskip("cj_envs.models._notched_tube_kernels")


def _assert_same_state(a: nt.NotchedTubeState, b: nt.NotchedTubeState, atol: float = AGREE_MM) -> None:
    for name in STATE_FIELDS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name)
    np.testing.assert_array_equal(a.converged, b.converged)
    np.testing.assert_array_equal(a.locked, b.locked)
    # a beam without tip moment (a straight y-beam with slack y-wires: M ~ 1e-15 N·mm) has its
    # zero of curvature at the tip, where rounding decides whether it is counted
    differ = a.inflection_points != b.inflection_points
    assert np.all(np.abs(a.beam_loads[..., 2])[differ] < 1e-9), "inflection points"
    assert a.segment_tension.shape == b.segment_tension.shape and a.branch == b.branch


# ------------------------------------------------------------------------------------------
# the elliptic functions the kernel writes out
# ------------------------------------------------------------------------------------------


@needs_numba
def test_carlson_integrals_and_amplitude_match_scipy():
    K = _kernels()
    rng = np.random.default_rng(0)
    n = 20000
    x, y, z = rng.uniform(0, 2, n), 10 ** rng.uniform(-8, 1, n), rng.uniform(0.01, 3, n)
    x[:200] = 0.0  # the complete integrals: R(0, m1, 1)
    z[200:400] = 1.0
    u = rng.uniform(-8, 8, n)
    m1 = 10 ** rng.uniform(-16, 0, n)  # m = 1 − m1 up to the separatrix
    m1[:50], m1[50:100] = 0.0, 1.0
    u[100:200] = rng.uniform(-1e-6, 1e-6, 100)
    rf, rd, am, am_newton = K.elliptic_arrays(x, y, z, u, m1)
    np.testing.assert_allclose(rf, special.elliprf(x, y, z), rtol=1e-14, atol=0)
    np.testing.assert_allclose(rd, special.elliprd(x, y, z), rtol=1e-14, atol=0)
    assert K.carlson_rf(0.0, 0.0, 1.0) == np.inf and K.carlson_rd(0.0, 0.0, 1.0) == np.inf
    assert np.isnan(K.carlson_rf(-1.0, 1.0, 1.0)) and np.isnan(K.carlson_rd(np.nan, 1.0, 1.0))
    # the AGM against scipy's ellipj where scipy is exact (it takes m, not 1 − m: m1 >= 1e-6) ...
    far = m1 >= 1e-6
    np.testing.assert_allclose(am[far], special.ellipj(u[far], 1.0 - m1[far])[3], rtol=0, atol=1e-13)
    # ... and, with the reference's Newton step near m = 1, against the reference everywhere
    np.testing.assert_allclose(am_newton, nt._ell_am(u.copy(), m1), rtol=0, atol=1e-13)
    # the defining property F(am(u)|m) = u, up to the separatrix (m1 = 0: the Gudermannian)
    np.testing.assert_allclose(nt._ell_f(am_newton, m1), u, rtol=0, atol=1e-13 * (1 + np.abs(u)).max())


@needs_numba
def test_ceis_tip_with_its_slope_and_tangent_matches_the_reference():
    # the loads of the model's slope test: both families of Fig. 4, compression, near-straight
    K = _kernels()
    rng = np.random.default_rng(1)
    n = 400
    fx, fy, ks = rng.uniform(-400, 300, n), rng.uniform(-300, 300, n), rng.uniform(-1.0, 1.0, n)
    near = rng.random(n) < 0.3
    fx[near], fy[near], ks[near] = -rng.uniform(0, 20, near.sum()), rng.uniform(-2, 2, near.sum()), rng.uniform(
        -0.1, 0.1, near.sum())
    fx[:8], fy[:8], ks[:8] = [0, -10, 10, 0, -10, -10, 10, 0], 0.0, [0, 0, 0, 0.1, 0.2, 1e-9, 1e-9, 1e-9]
    EI, L = nt.NotchedTubeParams().EI, 3.0
    f, _c, _s, s0, c0 = nt._force_frame(fx, fy)
    k = np.sqrt(f / EI)
    ref = nt._ceis_tip(ks, np.full(n, L), k, s0, c0)
    assert (ref[4] > 0).any() and (4 * k * k * c0 * c0 < ks * ks).any()
    got = np.array([K.ceis_tip(ks[i], L, k[i], s0[i], c0[i]) for i in range(n)]).T
    for j in range(9):
        scale = np.maximum(np.abs(ref[j]), 1.0)
        assert np.all(np.abs(got[j] - ref[j]) <= 1e-11 * scale), j


# ------------------------------------------------------------------------------------------
# whole solves
# ------------------------------------------------------------------------------------------


@needs_numba
@pytest.mark.parametrize("gravity", [0.0, G])
def test_engines_agree_on_the_papers_hysteresis_loop(gravity):
    params = nt.NotchedTubeParams(gravity_accel=gravity)
    masses = np.concatenate([np.arange(16) * 0.1, np.arange(14, -1, -1) * 0.1])
    ref = fast = None
    sticking = sweeps_ref = sweeps_fast = 0
    for m in masses:
        pull = np.array([m * G, 0.0, 0.0, 0.0])
        ref = nt.solve_statics(pull, params, ref, tol=TOL)
        fast = nt.solve_statics(pull, params, fast, tol=TOL, engine="numba")
        _assert_same_state(ref, fast)
        assert ref.converged and abs(fast.iterations - ref.iterations) <= 1
        sticking += int(np.sum((ref.slip == 0) & (ref.segment_tension > 0)))  # held by friction
        sweeps_ref, sweeps_fast = sweeps_ref + ref.iterations, sweeps_fast + fast.iterations
        np.testing.assert_array_equal(fast.slip, ref.slip)
    assert sticking > 0, "the loop never held a segment by friction (the hysteretic branch untested)"
    assert abs(sweeps_fast - sweeps_ref) <= 3  # the same iteration, not merely the same answer


@needs_numba
@pytest.mark.parametrize("preset", ["moderate", "wide"])
def test_engines_agree_on_random_pulls_with_stacked_randomized_params(preset):
    rng = np.random.default_rng(5 if preset == "wide" else 6)
    n = 12
    rand = Randomizer.from_arg(preset, nt.NotchedTubeParams(), "NotchedTubeReach")
    params = stack_params([rand.sample(rng)[0] for _ in range(n)])
    assert np.ptp(np.asarray(params.mu)) > 0 and np.ptp(np.asarray(params.EI)) > 0
    tip_force = np.zeros((n, 3))
    tip_force[: n // 2] = rng.normal(0.0, 0.2, (n // 2, 3))
    ref = fast = None
    for k in range(20):
        pulls = rng.uniform(0.0, 15.0, (n, 4)) * (rng.random((n, 4)) < 0.6)
        if k % 5 == 4:
            pulls *= 0.3  # a release: segments stick, then slide back
        ref = nt.solve_statics(pulls, params, ref, tip_force=tip_force, tol=TOL)
        fast = nt.solve_statics(pulls, params, fast, tip_force=tip_force, tol=TOL, engine="numba")
        _assert_same_state(ref, fast)
        assert ref.converged.all()
    # the full branches of eq. (8), and the plain sweeps, on the same batch
    for branch in ("deforming", "returning"):
        a = nt.solve_statics(pulls, params, tip_force=tip_force, tol=TOL, branch=branch)
        b = nt.solve_statics(pulls, params, tip_force=tip_force, tol=TOL, branch=branch, engine="numba")
        _assert_same_state(a, b)
        np.testing.assert_array_equal(a.slip, b.slip)
    a = nt.solve_statics(pulls, params, ref, tol=TOL, accelerate=False)
    b = nt.solve_statics(pulls, params, fast, tol=TOL, accelerate=False, engine="numba")
    _assert_same_state(a, b)
    assert a.iterations > fast.iterations or a.iterations > 3


@needs_numba
def test_a_failing_element_fails_alike_and_leaves_the_others_alone():
    # μ = 1 and a 100 N pull: the edges self-lock and the solve reaches its fallback, then fails
    p0 = nt.NotchedTubeParams(gravity_accel=0.0)
    params = stack_params([p0, dataclasses.replace(p0, mu=1.0), dataclasses.replace(p0, E=70e3)])
    pulls = np.array([[12.0, 5.0, 0, 0], [100.0, 60.0, 0, 0], [3.0, 0, 0, 9.0]])
    ref = nt.solve_statics(pulls, params, max_iter=40, tol=TOL)
    fast = nt.solve_statics(pulls, params, max_iter=40, tol=TOL, engine="numba")
    for s in (ref, fast):
        assert s.converged.tolist() == [True, False, True]
        assert s.iterations == 40 and s.residual[1] > 1e-3
        for name in STATE_FIELDS + ("residual",):
            assert np.all(np.isfinite(getattr(s, name))), name
    for i in (0, 2):
        np.testing.assert_allclose(fast.tip_pose[i], ref.tip_pose[i], rtol=0, atol=AGREE_MM)
    # non-convergence within max_iter is reported the same way: finite, not converged
    a = nt.solve_statics(np.array([14.0, 9.0, 0, 0]), p0, max_iter=2)
    b = nt.solve_statics(np.array([14.0, 9.0, 0, 0]), p0, max_iter=2, engine="numba")
    assert not a.converged and not b.converged and np.isfinite(b.residual)
    np.testing.assert_allclose(b.tip_pose, a.tip_pose, rtol=0, atol=AGREE_MM)
    # the batch backend keeps the failed tube's previous equilibrium on either engine
    for engine in ("numpy", "numba"):
        tubes = AnalyticNotchedTubeBatch(params, 3, max_iter=40, engine=engine)
        tubes.step(np.full((3, 4), [5.0, 0, 0, 0]))
        before = tubes.state.tip_position.copy()
        tubes.step(pulls)
        assert tubes.converged.tolist() == [True, False, True]
        np.testing.assert_array_equal(tubes.state.tip_position[1], before[1])


def test_a_prepared_setup_gives_the_same_solve_and_is_checked():
    p = nt.NotchedTubeParams(payload_mass=5.0)
    pulls = np.array([[9.0, 0.0, 0.0, 4.0], [2.0, 7.0, 0.0, 0.0]])
    setup = nt.prepare_statics(p, (2,), [0.0, 0.1, 0.0])
    a = nt.solve_statics(pulls, p, tip_force=[0.0, 0.1, 0.0])
    b = nt.solve_statics(pulls, p, setup=setup)
    _assert_same_state(a, b, atol=0.0)
    with pytest.raises(ValueError, match="leading shape"):
        nt.solve_statics(pulls[0], p, setup=setup)


# ------------------------------------------------------------------------------------------
# the envs on either engine, the compiled cache, engine selection
# ------------------------------------------------------------------------------------------


@needs_numba
@pytest.mark.parametrize(("env_id", "kwargs"), [
    ("cj_envs/NotchedTubeReach-v0", {"randomization": "wide"}),
    ("cj_envs/NotchedTubeReachDelta-v0", {"randomization": "moderate", "tip_noise_mm": 0.1}),
])
def test_envs_agree_across_engines(env_id, kwargs):
    envs = {e: gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", max_episode_steps=12,
                            backend_kwargs={"engine": e}, **kwargs) for e in ("numpy", "numba")}
    single = {e: gym.make(env_id, max_episode_steps=20, backend_kwargs={"engine": e}, **kwargs)
              for e in ("numpy", "numba")}
    assert envs["numba"].unwrapped.backend.engine == "numba" and envs["numpy"].unwrapped.backend.engine == "numpy"
    assert single["numba"].unwrapped.backend.engine == "numba"
    rng = np.random.default_rng(0)
    for e in envs:
        envs[e].reset(seed=4)
        single[e].reset(seed=4)
    for _ in range(28):  # holds end (new targets) and episodes autoreset
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        out = {e: v.step(a) for e, v in envs.items()}
        out1 = {e: v.step(a[0]) for e, v in single.items()}
        if out1["numpy"][3]:
            for v in single.values():
                v.reset()
        for o in (out, out1):
            np.testing.assert_allclose(o["numba"][0], o["numpy"][0], rtol=1e-6, atol=1e-5)  # float32 obs
            np.testing.assert_allclose(o["numba"][1], o["numpy"][1], rtol=0, atol=1e-7)
            np.testing.assert_array_equal(o["numba"][4]["solver_failed"], o["numpy"][4]["solver_failed"])


@needs_numba
def test_a_second_process_loads_the_compiled_kernel_from_disk():
    nt.solve_statics(np.array([1.0, 0, 0, 0]), engine="numba")
    code = (
        "import numpy as np\n"
        "from cj_envs.models import notched_tube as nt\n"
        "from cj_envs.models import _notched_tube_kernels as K\n"
        "nt.solve_statics(np.array([1.0, 0, 0, 0]), engine='numba')\n"
        "st = K.solve_batch.stats\n"
        "print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    hits, misses = map(int, out.stdout.split())
    assert hits >= 1 and misses == 0, out.stdout


def test_engine_selection():
    assert nt.resolve_engine("numpy") == "numpy" and nt.resolve_engine("numba") == "numba"
    assert nt.resolve_engine("auto") == ("numba" if HAS_NUMBA else "numpy")
    with pytest.raises(ValueError, match="unknown engine"):
        nt.solve_statics(np.zeros(4), engine="cuda")
    with pytest.raises(ValueError, match="unknown engine"):
        AnalyticNotchedTubeBatch(nt.NotchedTubeParams(), 2, engine="cuda")
    env = gym.make("cj_envs/NotchedTubeReach-v0")
    assert env.unwrapped.backend.engine == ("numba" if HAS_NUMBA else "numpy")  # the envs' default: auto


def test_numba_engine_without_numba_names_the_extra(monkeypatch):
    # numba made unimportable: "auto" falls back to numpy, "numba" is a clear error
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "cj_envs.models._notched_tube_kernels", raising=False)
    assert nt.resolve_engine("auto") == "numpy"
    with pytest.raises(ImportError, match=r"cj_envs\[fast\]"):
        nt.solve_statics(np.zeros(4), engine="numba")
    with pytest.raises(BackendError, match=r"cj_envs\[fast\]"):
        gym.make("cj_envs/NotchedTubeReach-v0", backend_kwargs={"engine": "numba"})
    env = gym.make("cj_envs/NotchedTubeReach-v0", backend_kwargs={"engine": "auto"})
    assert env.unwrapped.backend.engine == "numpy"


@pytest.mark.slow  # the threaded kernel compiles in ~30 s of CPU on a cold numba cache
@needs_numba
def test_threads_give_the_bits_of_one_thread():
    """A batch solved on numba's threads (chunks of elements, stacked randomized params, warm
    starts from the previous state) gives the very bits of the one-thread kernel."""
    rng = np.random.default_rng(13)
    n = 300
    rand = Randomizer.from_arg("wide", nt.NotchedTubeParams(), "NotchedTubeReach")
    params = stack_params([rand.sample(rng)[0] for _ in range(n)])
    one = many = None
    for _ in range(2):
        pulls = rng.uniform(0.0, 12.0, (n, 4)) * (rng.random((n, 4)) < 0.6)
        one = nt.solve_statics(pulls, params, one, tol=TOL, engine="numba")
        many = nt.solve_statics(pulls, params, many, tol=TOL, engine="numba", threads=2)
        for name in STATE_FIELDS + ("residual", "converged", "slip", "inflection_points"):
            np.testing.assert_array_equal(getattr(one, name), getattr(many, name), err_msg=name)
        assert one.iterations == many.iterations
    tubes = AnalyticNotchedTubeBatch(nt.NotchedTubeParams(), 4, engine="numba", threads=2)
    assert tubes.threads == 2


def test_threads_are_checked():
    with pytest.raises(ValueError, match="threads=2 needs engine='numba'"):
        gym.make("cj_envs/NotchedTubeReach-v0", backend_kwargs={"engine": "numpy", "threads": 2})
    for bad, err in ((0, ValueError), (2.0, TypeError), (False, TypeError)):
        with pytest.raises(err, match="backend_kwargs: threads must be an integer >= 1"):
            gym.make("cj_envs/NotchedTubeReach-v0", backend_kwargs={"threads": bad})
    with pytest.raises(ValueError, match="solve_statics: threads"):
        nt.solve_statics(np.zeros(4), threads=3)
