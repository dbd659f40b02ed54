"""The wrist simulator's numba engine against the numpy reference implementation.

The numba kernel (``cj_envs/models/_wrist_kernels.py``) mirrors ``WristSimulator._step`` and
``_force_command`` line group by line group; these tests are what keep the two the same: random
command sequences over stacked randomized params, valve and force modes, the hard stop and
non-finite commands, and the envs built on either engine. They need numba (the ``fast`` extra)
and are skipped, saying so, without it; the engine-selection tests run either way.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401
from cj_envs.backends import BackendError
from cj_envs.models._params import stack_params
from cj_envs.models.pneumatic_wrist import WristParams, WristSimulator, resolve_engine
from cj_envs.randomization import Randomizer

HAS_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(
    not HAS_NUMBA, reason="numba is not installed (pip install 'cj_envs[fast]'): the numba engine is not tested"
)
TOL = 1e-9
FIELDS = ("b", "b_dot", "pressure", "spool", "force_integral", "force_ref_prev")


def _worst(a, c) -> float:
    """Largest |numpy − numba| / (1 + |numpy|) over every state field."""
    return max(float(np.max(np.abs(getattr(a, f) - getattr(c, f)) / (1.0 + np.abs(getattr(a, f)))))
               for f in FIELDS)


def _commands(rng: np.random.Generator, shape: tuple[int, ...], mode: str, steps: int) -> list[np.ndarray]:
    """Random commands with long pushes toward one side (the hard stop), bang-bang and uniform
    stretches, zeros (stiction) and a few non-finite entries. Force references reach 45 N, past
    what a cylinder can give (A_u·P_supply ≈ 30 N), so the integrator winds up to its clamp."""
    scale = 1.0 if mode == "valve" else 45.0
    out = []
    push = np.array([-1.0, -1.0, 1.0, 1.0])
    for k in range(steps):
        phase = (k // 10) % 4
        if phase == 0:
            c = np.broadcast_to(push * rng.choice([-1.0, 1.0], shape[:-1] + (1,)), shape).copy()
        elif phase == 1:
            c = rng.choice([-1.0, 1.0], shape)
        elif phase == 2:
            c = rng.uniform(-1.2, 1.2, shape)
        else:
            c = np.zeros(shape) + rng.uniform(-0.05, 0.05, shape)
        c = c * scale
        if k % 17 == 5:
            c.reshape(-1)[rng.integers(c.size)] = rng.choice([np.nan, np.inf, -np.inf])
        out.append(c)
    return out


@needs_numba
@pytest.mark.parametrize("mode", ["valve", "force"])
@pytest.mark.parametrize("preset", ["wide", "moderate"])
def test_engines_agree_on_stacked_randomized_params(mode, preset):
    rng = np.random.default_rng(7 if mode == "valve" else 8)
    n = 6
    rand = Randomizer.from_arg(preset, WristParams(), "WristSuture")
    params = stack_params([rand.sample(rng)[0] for _ in range(n)])
    ref, fast = WristSimulator(params), WristSimulator(params, engine="numba")
    assert ref.engine == "numpy" and fast.engine == "numba"
    theta_max = np.asarray(params.theta_max)
    q0 = np.stack([rng.uniform(-3, 3, n), rng.uniform(0.0, 0.9, n) * theta_max], axis=-1)
    cap = 1.0 / np.asarray(params.force_ki)
    a = c = ref.rest_state(q0)
    at_stop = at_cap = 0
    for cmd in _commands(rng, (n, 4), mode, 80):
        a = ref.advance(a, cmd, 20, mode=mode)
        c = fast.advance(c, cmd, 20, mode=mode)
        assert _worst(a, c) <= TOL
        at_stop += int(np.sum(np.hypot(a.b[:, 0], a.b[:, 1]) >= theta_max * (1 - 1e-12)))
        at_cap += int(np.sum(np.abs(a.force_integral) >= cap * (1 - 1e-12)))
    assert at_stop > 0, "the command sequence never reached the hard stop"
    assert (at_cap > 0) == (mode == "force"), "the force loop's integrator never reached its clamp"
    assert np.ptp(a.pressure[:, 0]) > 0 and np.all(np.isfinite(c.pressure))


@needs_numba
@pytest.mark.parametrize("mode", ["valve", "force"])
def test_engines_agree_for_one_env_and_shared_params(mode):
    # one env (1-D state fields) and a batch sharing one WristParams: the kernel's other layouts
    rng = np.random.default_rng(3)
    p = dataclasses.replace(WristParams(), mu=1.1, valve_tau=0.01)
    ref, fast = WristSimulator(p), WristSimulator(p, engine="numba")
    for state_q in (np.array([0.4, 0.8]), np.stack([rng.uniform(-3, 3, 3), rng.uniform(0, 1.2, 3)], -1)):
        a = c = ref.rest_state(state_q)
        for cmd in _commands(rng, state_q.shape[:-1] + (4,), mode, 45):
            a = ref.advance(a, cmd, 20, mode=mode)
            c = fast.advance(c, cmd, 20, mode=mode)
            assert c.b.shape == a.b.shape
            assert _worst(a, c) <= TOL


@needs_numba
@pytest.mark.parametrize("mode", ["valve", "force"])
def test_in_place_advance_equals_advance(mode):
    rng = np.random.default_rng(11)
    for engine in ("numpy", "numba"):
        sim = WristSimulator(WristParams(), engine=engine)
        s0 = sim.rest_state(np.array([[0.3, 0.5], [-2.0, 1.0]]))
        live = sim.rest_state(np.array([[0.3, 0.5], [-2.0, 1.0]]))
        arrays = [getattr(live, f) for f in FIELDS]
        for cmd in _commands(rng, (2, 4), mode, 12):
            s0 = sim.advance(s0, cmd, 20, mode=mode)
            sim.advance_in_place(live, cmd, 20, mode=mode)
            assert _worst(s0, live) == 0.0
        assert all(getattr(live, f) is a for f, a in zip(FIELDS, arrays, strict=True))  # no new arrays


@needs_numba
@pytest.mark.parametrize(("env_id", "kwargs"), [
    ("cj_envs/WristSuture-v0", {"randomization": "wide", "reference": "random"}),
    ("cj_envs/WristSutureForce-v0", {"randomization": "moderate"}),
])
def test_envs_agree_across_engines(env_id, kwargs):
    envs = {e: gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", max_episode_steps=12,
                            backend_kwargs={"engine": e}, **kwargs) for e in ("numpy", "numba")}
    single = {e: gym.make(env_id, backend_kwargs={"engine": e}, **kwargs) for e in ("numpy", "numba")}
    assert envs["numba"].unwrapped.backend.engine == "numba" and envs["numpy"].unwrapped.backend.engine == "numpy"
    rng = np.random.default_rng(0)
    for e in envs:
        envs[e].reset(seed=4)
        single[e].reset(seed=4)
    for _ in range(30):  # autoresets after 12 steps (vector) and a full episode of the single env
        a = rng.uniform(-1, 1, (3, 4)).astype(np.float32)
        out = {e: v.step(a) for e, v in envs.items()}
        out1 = {e: v.step(a[0]) for e, v in single.items()}
        for o in (out, out1):
            np.testing.assert_allclose(o["numba"][0], o["numpy"][0], rtol=1e-6, atol=1e-6)  # float32 obs
            np.testing.assert_allclose(o["numba"][1], o["numpy"][1], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(o["numba"][4]["tracking_error_deg"], o["numpy"][4]["tracking_error_deg"],
                                       rtol=1e-9, atol=1e-9)


@needs_numba
@pytest.mark.parametrize("mode", ["valve", "force"])
def test_a_pickled_numba_simulator_continues_identically(mode):
    import pickle

    sim = WristSimulator(WristParams(), engine="numba")
    state = sim.rest_state(np.array([[0.3, 0.5], [-1.0, 0.9]]))
    cmd = np.array([[0.5, -0.5, 0.2, 0.0], [-0.3, 0.4, 0.0, 0.6]]) * (1.0 if mode == "valve" else 20.0)
    sim.advance_in_place(state, cmd, 20, mode=mode)
    sim2, state2 = pickle.loads(pickle.dumps((sim, state)))
    assert sim2.engine == "numba"
    for _ in range(3):
        sim.advance_in_place(state, cmd, 20, mode=mode)
        sim2.advance_in_place(state2, cmd, 20, mode=mode)
    assert _worst(state, state2) == 0.0


@needs_numba
def test_a_second_process_loads_the_compiled_kernel_from_disk():
    WristSimulator(WristParams(), engine="numba").advance(WristSimulator().rest_state(), np.zeros(4), 2)
    code = (
        "import numpy as np\n"
        "from cj_envs.models.pneumatic_wrist import WristSimulator\n"
        "from cj_envs.models import _wrist_kernels as K\n"
        "s = WristSimulator(engine='numba')\n"
        "s.advance(s.rest_state(), np.zeros(4), 2)\n"
        "st = K.advance_rows.stats\n"
        "print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    hits, misses = map(int, out.stdout.split())
    assert hits >= 1 and misses == 0, out.stdout


def test_engine_selection():
    assert resolve_engine("numpy") == "numpy"
    assert resolve_engine("auto") == ("numba" if HAS_NUMBA else "numpy")
    with pytest.raises(ValueError, match="unknown engine"):
        WristSimulator(engine="cuda")
    assert WristSimulator().engine == "numpy"  # the model's default is the reference implementation
    env = gym.make("cj_envs/WristSuture-v0")
    assert env.unwrapped.backend.engine == ("numba" if HAS_NUMBA else "numpy")  # the envs' default: auto


def test_numba_engine_without_numba_names_the_extra(monkeypatch):
    # numba made unimportable: "auto" falls back to numpy, "numba" is a clear error
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "cj_envs.models._wrist_kernels", raising=False)
    assert resolve_engine("auto") == "numpy"
    with pytest.raises(ImportError, match=r"cj_envs\[fast\]"):
        WristSimulator(engine="numba")
    with pytest.raises(BackendError, match=r"cj_envs\[fast\]"):
        gym.make("cj_envs/WristSuture-v0", backend_kwargs={"engine": "numba"})
    assert gym.make("cj_envs/WristSuture-v0", backend_kwargs={"engine": "auto"}).unwrapped.backend.engine == "numpy"


@needs_numba
@pytest.mark.parametrize("mode", ["valve", "force"])
def test_threads_give_the_bits_of_one_thread(mode):
    """A batch split over numba's threads (chunks of rows, stacked randomized params) steps to
    the very bits of the one-thread kernel, and the envs' ``threads`` kwarg reaches it."""
    from cj_envs.models._engines import parallel_chunks

    rng = np.random.default_rng(11)
    n = 700
    assert parallel_chunks(n, 2) == 2 and parallel_chunks(n, 8) == 5 and parallel_chunks(200, 2) == 1
    rand = Randomizer.from_arg("wide", WristParams(), "WristSuture")
    params = stack_params([rand.sample(rng)[0] for _ in range(n)])
    one, many = WristSimulator(params, engine="numba"), WristSimulator(params, engine="numba", threads=3)
    q0 = np.stack([rng.uniform(-3, 3, n), rng.uniform(0.0, 0.9, n) * np.asarray(params.theta_max)], axis=-1)
    a, c = one.rest_state(q0), many.rest_state(q0)
    for cmd in _commands(rng, (n, 4), mode, 12):
        one.advance_in_place(a, cmd, 20, mode=mode)
        many.advance_in_place(c, cmd, 20, mode=mode)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(c, f), err_msg=f)
    env = gym.make("cj_envs/WristSuture-v0", backend_kwargs={"engine": "numba", "threads": 2}).unwrapped
    assert env.backend.threads == 2 and env.backend._sim.threads == 2


def test_threads_are_checked():
    with pytest.raises(ValueError, match="threads=2 needs engine='numba'"):
        gym.make("cj_envs/WristSuture-v0", backend_kwargs={"engine": "numpy", "threads": 2})
    for bad, err in ((0, ValueError), (1.5, TypeError), (True, TypeError), ("2", TypeError)):
        with pytest.raises(err, match="backend_kwargs: threads must be an integer >= 1"):
            gym.make("cj_envs/WristSuture-v0", backend_kwargs={"threads": bad})
    with pytest.raises(ValueError, match="WristSimulator: threads"):
        WristSimulator(WristParams(), threads=2)
