"""The hybrid arm's numba engine against the numpy reference implementation.

The kernel (``cj_envs/models/_hybrid_arm_kernels.py``) mirrors the PCC residual, the quasi-Newton
iteration of ``_newton_batch`` and the frames of ``cj_envs/models/hybrid_arm.py``; these tests
are what keep the two the same: residuals at random shapes (with every load), cold solves of
random problems over stacked randomized params, a warm-started walk (Broyden estimates carried
from step to step), a singular Jacobian, the fallback on a problem the iteration leaves
unconverged, the serial and the threaded batch, and the envs on either engine. They need numba
(the ``fast`` extra) and are skipped, saying so, without it; the engine-selection tests run
either way.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401
from cj_envs.backends.hybrid_arm import AnalyticHybridArmBackend
from cj_envs.models import hybrid_arm as ha
from cj_envs.models._params import stack_params

HAS_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(
    not HAS_NUMBA, reason="numba is not installed (pip install 'cj_envs[fast]'): the numba engine is not tested"
)
AGREE = 1e-9  # mm / rad·mm⁻¹·mm: the engines differ by rounding only (same iteration, same steps)
FIELDS = ("disk_frames", "tip_frame", "pitch_frame", "roll_frame", "jaw_points")


def _kernels():
    return pytest.importorskip("cj_envs.models._hybrid_arm_kernels")


def _problems(n: int, seed: int = 0):
    """n random problems: randomized params (stacked), base tensions, wrist poses, insertions, tip loads."""
    rng = np.random.default_rng(seed)
    nominal = ha.HybridArmParams()
    params = [dataclasses.replace(nominal, backbone_E=nominal.backbone_E * rng.uniform(0.7, 1.3),
                                  wiring_radius=rng.uniform(4.8, 5.2), payload_mass=rng.uniform(0.0, 20.0),
                                  disk_mass=rng.uniform(2.0, 2.8), pitch_link_length=rng.uniform(6.0, 10.0),
                                  backbone_diameter=rng.uniform(0.9, 1.2)) for _ in range(n)]
    tensions = rng.uniform(0.5, 17.0, (n, nominal.n_shafts))
    wrist = np.stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-3.0, 3.0, n), rng.uniform(0.0, 1.0, n)], axis=-1)
    return stack_params(params), tensions, wrist, rng.uniform(0.0, 60.0, n), rng.normal(scale=0.05, size=(n, 6))


def _assert_same(a: ha.HybridArmStateBatch, b: ha.HybridArmStateBatch, atol: float = AGREE) -> None:
    for name in FIELDS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name)
    np.testing.assert_allclose(a.curvatures, b.curvatures, rtol=0, atol=atol * 1e-2, err_msg="curvatures")
    np.testing.assert_array_equal(a.converged, b.converged)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_allclose(a.residual, b.residual, rtol=0, atol=1e-9)


@needs_numba
def test_residual_matches_numpy_with_every_load():
    K = _kernels()
    params, tensions, wrist, _, load = _problems(40, seed=1)
    rng = np.random.default_rng(2)
    n = params.n_units
    phi = rng.normal(scale=0.15, size=(40, n, 2))
    phi[:5] *= 4.0  # the closed forms of the arc coefficients (θ > 0.25 rad), not only the series
    for gravity, tip_load in ((True, load), (True, None), (False, None), (False, load[:, :3])):
        problem = ha._PCCStatics(params, tensions, ha._as_tip_load(tip_load), gravity, wrist)
        ref = problem.residual(phi).reshape(40, -1)
        per_unit, unit_tensions, scal, sum_coef, w_coef = ha._kernel_problem(
            params, tensions, ha._as_tip_load(tip_load), gravity, wrist, np.zeros(40))
        got = K.residual_batch(phi.reshape(40, -1), per_unit, unit_tensions, scal, sum_coef, w_coef, ha._WRIST_BASE,
                               ha._TIP_ROT_C)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-10)


@needs_numba
@pytest.mark.parametrize("loads", ["gravity", "tip_load", "none"])
def test_cold_solves_of_random_problems_agree(loads):
    params, tensions, wrist, insertion, load = _problems(24, seed=3)
    kw = {"gravity": loads != "none", "tip_load": load if loads == "tip_load" else None, "insertion": insertion,
          "wrist": wrist}
    a = ha.solve_statics_batch(tensions, params, engine="numpy", **kw)
    b = ha.solve_statics_batch(tensions, params, engine="numba", **kw)
    assert a.converged.all()
    _assert_same(a, b)
    np.testing.assert_allclose(a.inverse_jacobian, b.inverse_jacobian, rtol=1e-6, atol=1e-8)


@needs_numba
def test_a_warm_started_walk_agrees_step_by_step_single_and_threaded():
    """An env-like walk, warm-started from each engine's own previous state: the Broyden
    estimates carried over agree too (else the iteration counts would drift apart); a batch of
    300 on two threads gives the bits of one thread."""
    rng = np.random.default_rng(4)
    p = ha.HybridArmParams()
    for size in (3, 300):
        t = np.full((size, 6), 6.0)
        w = np.zeros((size, 3))
        a = b = prev = None
        for _ in range(12 if size == 3 else 4):
            t = np.clip(t + rng.uniform(-1.0, 1.0, t.shape), 2.0, 17.0)
            w[:, :2] = np.clip(w[:, :2] + rng.uniform(-0.1, 0.1, (size, 2)), -1.5, 1.5)
            a = ha.solve_statics_batch(t, p, wrist=w, guess=a, engine="numpy")
            b = ha.solve_statics_batch(t, p, wrist=w, guess=b, engine="numba")
            _assert_same(a, b)
            if size == 300:
                c = ha.solve_statics_batch(t, p, wrist=w, guess=prev, engine="numba", threads=2)
                for name in FIELDS + ("curvatures", "inverse_jacobian", "residual", "iterations"):
                    np.testing.assert_array_equal(getattr(c, name), getattr(b, name), err_msg=name)
            prev = b
    # solve_statics (a batch of one) on either engine, warm-started from its HybridArmState
    sa = sb = None
    for _ in range(8):
        t = np.clip(6.0 + rng.uniform(-3.0, 3.0, 6), 2.0, 17.0)
        sa = ha.solve_statics(t, p, guess=sa, wrist=(0.3, -0.5, 0.2), insertion=12.0, engine="numpy")
        sb = ha.solve_statics(t, p, guess=sb, wrist=(0.3, -0.5, 0.2), insertion=12.0, engine="numba")
        np.testing.assert_allclose(sa.tip_frame, sb.tip_frame, atol=AGREE)
        assert sa.iterations == sb.iterations and sb.converged
    # what the lean single path leaves to the batch path (a tip load, no gravity) agrees too
    for kw in ({"tip_load": (0.02, -0.05, 0.01)}, {"gravity": False}, {"tip_load": (0, 0, 0, 1.0, 0, 0)}):
        sa = ha.solve_statics(t, p, guess=sa, wrist=(-0.4, 1.0, 0.5), engine="numpy", **kw)
        sb = ha.solve_statics(t, p, guess=sb, wrist=(-0.4, 1.0, 0.5), engine="numba", **kw)
        np.testing.assert_allclose(sa.tip_frame, sb.tip_frame, atol=AGREE)
        np.testing.assert_allclose(sa.curvatures, sb.curvatures, atol=AGREE * 1e-2)
        assert sa.iterations == sb.iterations and sb.converged


@needs_numba
def test_unconverged_problems_get_the_fallback_and_fail_alike():
    """max_iter=1 leaves every problem unconverged by the iteration: both engines hand them to the
    same MINPACK fallback (from starts equal to rounding) and reach the same shapes and verdicts,
    finite. MINPACK's function counts may differ by a few: its path is sensitive to rounding."""
    params, tensions, wrist, insertion, _ = _problems(5, seed=5)
    a = ha.solve_statics_batch(tensions, params, wrist=wrist, insertion=insertion, max_iter=1, engine="numpy")
    b = ha.solve_statics_batch(tensions, params, wrist=wrist, insertion=insertion, max_iter=1, engine="numba")
    np.testing.assert_array_equal(a.converged, b.converged)
    np.testing.assert_allclose(a.tip_frame, b.tip_frame, atol=1e-7)
    assert np.all(b.iterations > 1)  # the fallback's function calls are counted
    assert np.all(np.isfinite(b.tip_frame)) and np.all(np.isfinite(b.residual))


@needs_numba
def test_inverse_and_a_singular_jacobian_handed_back_to_numpy():
    """The kernel's LU inverse equals LAPACK's to rounding; a singular Jacobian is refused (the
    kernel then hands the problem back) and the numpy engine's iteration and pseudo-inverse take
    over from the problem's start, giving the numpy engine's answer."""
    K = _kernels()
    rng = np.random.default_rng(6)
    J = rng.normal(size=(6, 6))
    H, LU, perm = np.empty((6, 6)), np.empty((6, 6)), np.empty(6, dtype=np.int64)
    assert K._inverse(J, H, LU, perm)
    np.testing.assert_allclose(H, np.linalg.inv(J), rtol=1e-12, atol=1e-12)
    before = H.copy()
    J[:, 2] = 0.0  # rank 5: an exact zero pivot
    assert not K._inverse(J, H, LU, perm)
    np.testing.assert_array_equal(H, before)
    J[0, 0] = np.nan
    assert K._inverse(J, H, LU, perm) and np.isnan(H).all()
    # the Python half: rows marked handed back (iterations −1) are solved by the numpy engine
    params, tensions, wrist, insertion, _ = _problems(3, seed=8)
    ref = ha.solve_statics_batch(tensions, params, wrist=wrist, insertion=insertion, engine="numpy")
    k = 2 * params.n_units
    phi, H = np.ones((3, k)), np.ones((3, k, k))  # where the kernel stopped: anything
    out = ha._numba_outputs(3, params.n_units)
    out[0][:], out[1][:] = np.nan, -1

    def start(rows):  # the problems' starts: straight, no estimate
        return np.zeros((rows.size, k)), np.full((rows.size, k, k), np.nan)

    ha._fallback_rows(params, tensions, None, True, wrist, insertion, phi, H, ha.DEFAULT_TOL, 50, out, start)
    np.testing.assert_allclose(out[3], ref.tip_frame, atol=AGREE)
    np.testing.assert_array_equal(out[1], ref.iterations)
    np.testing.assert_allclose(H, ref.inverse_jacobian, rtol=1e-12, atol=1e-12)


@needs_numba
@pytest.mark.parametrize("env_id", ["cj_envs/HybridArmReach-v0", "cj_envs/HybridArmReachGoal-v0"])
def test_envs_give_the_same_episode_on_either_engine(env_id):
    rollouts = []
    for engine in ("numpy", "numba"):
        env = gym.make(env_id, randomization="moderate", backend_kwargs={"engine": engine})
        assert env.unwrapped.backend.engine == engine
        obs, _ = env.reset(seed=7)
        env.action_space.seed(7)
        out = [obs]
        for _ in range(25):
            obs, reward, *_ = env.step(env.action_space.sample())
            out.append((obs, reward))
        rollouts.append(out)
    flat = [np.concatenate([np.ravel(v) for v in _leaves(r)]) for r in rollouts]
    np.testing.assert_allclose(flat[0], flat[1], rtol=0, atol=1e-7)


def _leaves(x):
    if isinstance(x, dict):
        for k in sorted(x):
            yield from _leaves(x[k])
    elif isinstance(x, (list, tuple)):
        for v in x:
            yield from _leaves(v)
    else:
        yield np.asarray(x, dtype=float)


@needs_numba
def test_vector_env_on_numba_matches_the_numpy_vector_env():
    envs = [gym.make_vec("cj_envs/HybridArmReach-v0", num_envs=40, randomization="wide",
                         backend_kwargs={"engine": e}) for e in ("numpy", "numba")]
    obs = [e.reset(seed=3)[0] for e in envs]
    np.testing.assert_allclose(obs[0], obs[1], atol=1e-7)
    rng = np.random.default_rng(3)
    for _ in range(10):
        action = rng.uniform(-1, 1, (40, 9)).astype(np.float32)
        out = [e.step(action) for e in envs]
        np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-7)
        np.testing.assert_allclose(out[0][1], out[1][1], atol=1e-7)
        np.testing.assert_array_equal(out[0][4]["solver_failed"], out[1][4]["solver_failed"])


def test_engine_selection_and_errors():
    assert ha.resolve_engine("numpy") == "numpy"
    assert ha.resolve_engine("auto") == ("numba" if HAS_NUMBA else "numpy")
    with pytest.raises(ValueError, match="engine"):
        ha.solve_statics(np.full(6, 3.0), engine="fortran")
    with pytest.raises(ValueError, match="engine"):
        AnalyticHybridArmBackend(ha.HybridArmParams(), engine="gpu")
    with pytest.raises(ValueError, match=r"backend_kwargs\['engine'\]"):
        gym.make("cj_envs/HybridArmReach-v0", backend_kwargs={"engine": "fast"})
    with pytest.raises(ValueError, match="threads"):
        AnalyticHybridArmBackend(ha.HybridArmParams(), engine="numpy", threads=2)
    with pytest.raises(TypeError, match="threads"):
        AnalyticHybridArmBackend(ha.HybridArmParams(), threads=1.5)
    with pytest.raises(ValueError, match="threads"):
        ha.solve_statics_batch(np.full((2, 6), 3.0), engine="numpy", threads=0)
    be = AnalyticHybridArmBackend(ha.HybridArmParams(), engine="auto")
    assert be.engine == ("numba" if HAS_NUMBA else "numpy")
    # the Cosserat solve ignores the engine (numpy either way)
    cos = AnalyticHybridArmBackend(ha.HybridArmParams(), kinematics="cosserat", engine="numpy")
    assert cos.converged()


def test_without_numba_auto_is_numpy_and_numba_names_the_extra(monkeypatch):
    """Where numba is missing, ``"auto"`` solves on numpy and ``"numba"`` is an ImportError
    saying which extra to install (numba hidden here by ``sys.modules``)."""
    import sys

    from cj_envs.models import _engines

    real = _engines.importlib.util.find_spec
    monkeypatch.setattr(_engines.importlib.util, "find_spec",
                        lambda name, *a: None if name == "numba" else real(name, *a))
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "cj_envs.models._hybrid_arm_kernels", raising=False)
    be = AnalyticHybridArmBackend(ha.HybridArmParams())
    assert be.engine == "numpy" and be.converged()
    with pytest.raises(ImportError, match=r"cj_envs\[fast\]"):
        ha.solve_statics(np.full(6, 3.0), engine="numba")
