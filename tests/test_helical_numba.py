"""The helical joint's numba statics (``cj_envs/models/_helical_kernels.py``) against the numpy
reference of ``joint_statics``: random forces over stacked per-joint coefficients and shared
ones, zero forces and each sign; the envs on either engine; the engine selection. The kernel
tests need numba (the ``fast`` extra) and are skipped, saying so, without it.
"""

from __future__ import annotations

import importlib.util
import sys

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401
from cj_envs.backends import BackendError
from cj_envs.models import helical_joint as hj
from cj_envs.models._params import stack_params
from cj_envs.randomization import Randomizer

HAS_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(
    not HAS_NUMBA, reason="numba is not installed (pip install 'cj_envs[fast]'): the numba engine is not tested"
)
ID = "cj_envs/HelicalReach-v0"
SERIES_ID = "cj_envs/HelicalReach2-v0"


def _forces(rng: np.random.Generator, n: int) -> np.ndarray:
    f = rng.uniform(-40.0, 40.0, (n, 2))
    f[0] = 0.0  # the straight joint: θ = 0 exactly
    f[1, 0] = 0.0  # one pair slack
    f[2] = [-1e-9, 3e-12]  # tiny bends (the half-angle arc near θ = 0)
    return f


@needs_numba
@pytest.mark.parametrize("shared", [False, True])
def test_kernel_agrees_with_numpy(shared):
    rng = np.random.default_rng(1 if shared else 2)
    n = 50
    if shared:
        c = hj.JointCoefficients.of(hj.HelicalJointParams.from_material("316L"))
    else:
        rand = Randomizer.from_arg("materials", hj.HelicalJointParams(), "HelicalReach")
        c = hj.JointCoefficients.of(stack_params([rand.sample(rng)[0] for _ in range(n)]))
        assert np.ptp(np.asarray(c.bending_compliance)) > 0
    f = _forces(rng, n)
    ref = hj.joint_statics(f, c, friction=False)
    fast = hj.joint_statics(f, c, friction=False, engine="numba")
    for name, a, b in zip(ref._fields, ref, fast, strict=True):
        assert a.shape == b.shape, name
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(fast.tip_position[0], [0.0, 0.0, np.asarray(c.l_0).reshape(-1)[0]])
    # other shapes, and the friction path, run numpy on either engine
    one = hj.joint_statics(f[3], c if shared else hj.JointCoefficients.of(hj.HelicalJointParams()), engine="numba")
    assert one.tip_position.shape == (3,)


@needs_numba
@pytest.mark.parametrize("shared", [False, True])
def test_series_kernel_agrees_with_numpy(shared):
    rng = np.random.default_rng(3 if shared else 4)
    n = 40
    if shared:
        c = hj.SeriesCoefficients.of(hj.HelicalSeriesParams().with_distal_material("In718"))
    else:
        rand = Randomizer.from_arg("wide", hj.HelicalSeriesParams(), "HelicalReach2")
        c = hj.SeriesCoefficients.of(stack_params([rand.sample(rng)[0] for _ in range(n)]))
    f = np.concatenate([_forces(rng, n), _forces(rng, n)[::-1]], axis=1)
    ref = hj.series_statics(f, c, friction=False)
    fast = hj.series_statics(f, c, friction=False, engine="numba")
    for name, a, b in zip(ref._fields, ref, fast, strict=True):
        assert a.shape == b.shape, name
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12, err_msg=name)


@needs_numba
def test_kernel_refuses_coefficients_of_another_batch():
    c = hj.JointCoefficients.of(stack_params([hj.HelicalJointParams.from_material(m) for m in ("TC4", "316L")]))
    with pytest.raises(ValueError, match="one row per joint"):
        hj.joint_statics(np.zeros((3, 2)), c, friction=False, engine="numba")


@needs_numba
@pytest.mark.parametrize(("env_id", "kwargs"), [(ID, {"randomization": "materials"}),
                                                (ID, {"action_mode": "displacement"}),
                                                (SERIES_ID, {"randomization": "moderate"}),
                                                (SERIES_ID, {"action_mode": "displacement", "target": "pose"})])
def test_envs_agree_across_engines(env_id, kwargs):
    envs = {e: gym.make_vec(env_id, num_envs=3, max_episode_steps=12, backend_kwargs={"engine": e}, **kwargs)
            for e in ("numpy", "numba")}
    single = {e: gym.make(env_id, backend_kwargs={"engine": e}, **kwargs) for e in ("numpy", "numba")}
    k = envs["numpy"].single_action_space.shape[0]
    assert envs["numba"].batch.engine == "numba" and envs["numpy"].batch.engine == "numpy"
    rng = np.random.default_rng(0)
    for e in envs:
        envs[e].reset(seed=4)
        single[e].reset(seed=4)
    for _ in range(30):  # autoresets (vector) and yields
        a = rng.uniform(-1, 1, (3, k)).astype(np.float32)
        out = {e: v.step(a) for e, v in envs.items()}
        out1 = {e: v.step(a[0]) for e, v in single.items()}
        for o in (out, out1):
            np.testing.assert_allclose(o["numba"][0], o["numpy"][0], rtol=1e-6, atol=1e-6)  # float32 obs
            np.testing.assert_allclose(o["numba"][1], o["numpy"][1], rtol=1e-9, atol=1e-9)
            np.testing.assert_array_equal(o["numba"][2], o["numpy"][2])
        if out1["numpy"][2] or out1["numpy"][3]:
            for e in single:
                single[e].reset()


def test_engine_selection(monkeypatch):
    env = gym.make(ID)
    assert env.unwrapped.backend.engine == ("numba" if HAS_NUMBA else "numpy")  # the envs' default: auto
    assert gym.make(ID, backend_kwargs={"engine": "numpy"}).unwrapped.backend.engine == "numpy"
    with pytest.raises(ValueError, match="unknown engine"):
        gym.make(ID, backend_kwargs={"engine": "cuda"})
    # numba made unimportable: "auto" falls back to numpy, "numba" is a clear error
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "cj_envs.models._helical_kernels", raising=False)
    monkeypatch.setattr(hj, "_kernels", None)  # as in a process that never loaded them
    with pytest.raises(BackendError, match=r"cj_envs\[fast\]"):
        gym.make(ID, backend_kwargs={"engine": "numba"})
    assert gym.make(ID, backend_kwargs={"engine": "auto"}).unwrapped.backend.engine == "numpy"
