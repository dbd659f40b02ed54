"""Bad input to the helical, wrist and tube envs: refused when the env is made (every numeric
kwarg, naming it) or when it steps (actions of another shape, not finite); actions outside
[-1, 1] are clipped as each Action Space section says; observation clipping is flagged in
``info["obs_clipped"]``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.envs.helical_reach import HelicalReach2Env, HelicalReachEnv
from cj_envs.envs.notched_tube_reach import NotchedTubeReachEnv
from cj_envs.envs.wrist_suture import WristSutureEnv

gym.register_envs(cj_envs)

#: kwarg → what it takes: "pos" (> 0), "nonneg" (>= 0), "frac" ((0, 1]), "unit" ([0, 1]),
#: "int_nonneg" / "int_pos" (integers >= 0 / >= 1); "pos_or_none" accepts None as well
_HELICAL = {
    "max_force": "pos", "max_pull": "pos_or_none", "force_rate": "pos", "control_frequency": "pos",
    "target_force_fraction": "frac", "init_noise": "unit", "success_threshold_mm": "pos",
    "success_threshold_deg": "pos", "distance_weight": "nonneg", "ctrl_weight": "nonneg", "yield_penalty": "nonneg",
}
KWARGS = {
    HelicalReachEnv: _HELICAL,
    HelicalReach2Env: _HELICAL,
    WristSutureEnv: {
        "n_preview": "int_nonneg", "control_frequency": "pos", "sim_frequency": "pos", "tracking_weight": "nonneg",
        "ctrl_weight": "nonneg", "rate_weight": "nonneg", "init_noise_deg": "nonneg",
    },
    NotchedTubeReachEnv: {
        "max_delta": "frac", "max_pull": "pos", "pretension": "nonneg", "steps_per_target": "int_pos",
        "target_range": "frac", "success_threshold_mm": "pos", "dist_weight": "nonneg", "ctrl_weight": "nonneg",
        "success_bonus": "nonneg", "tip_noise_mm": "nonneg",
    },
}
_WRONG_TYPE = ["1.0", None, True, [1.0], {"value": 1.0}]
_NOT_FINITE = [math.nan, math.inf, -math.inf]
_BAD_VALUES = {
    "pos": [0, 0.0, -1.0, -1e-12],
    "nonneg": [-1, -1e-12],
    "frac": [0.0, -0.1, 1.5],
    "unit": [-0.1, 1.5],
    "int_nonneg": [-1],
    "int_pos": [0, -3],
}
_GOOD_VALUES = {  # numpy scalars and the edges of each range are accepted
    "pos": [np.float32(2.5), np.int64(3), 1e-3], "nonneg": [0, np.float64(0.5)], "frac": [1, np.float32(0.5)],
    "unit": [0, 1.0], "int_nonneg": [0, np.int64(2)], "int_pos": [1, np.int32(10)],
}


def _cases():
    for cls, kwargs in KWARGS.items():
        for name, kind in kwargs.items():
            base = kind.removesuffix("_or_none")
            wrong = [v for v in _WRONG_TYPE if not (v is None and kind.endswith("_or_none"))]
            if base.startswith("int"):
                wrong = [*wrong, 2.5, 3.0, np.float64(3.0)]  # a float for an integer, even a whole one
            for v in wrong:
                yield pytest.param(cls, name, v, TypeError, id=f"{cls.__name__}-{name}-{v!r}")
            for v in [*_NOT_FINITE, *_BAD_VALUES[base]] if not base.startswith("int") else _BAD_VALUES[base]:
                yield pytest.param(cls, name, v, ValueError, id=f"{cls.__name__}-{name}-{v!r}")


@pytest.mark.parametrize(("cls", "kwarg", "value", "error"), list(_cases()))
def test_a_bad_kwarg_is_refused_by_name(cls, kwarg, value, error):
    with pytest.raises(error, match=rf"\b{kwarg}\b"):
        cls(**{kwarg: value})


@pytest.mark.parametrize(("cls", "kwarg", "kind"), [(c, k, v) for c, kw in KWARGS.items() for k, v in kw.items()],
                         ids=lambda x: getattr(x, "__name__", str(x)))
def test_good_values_are_accepted(cls, kwarg, kind):
    values = _GOOD_VALUES[kind.removesuffix("_or_none")] + ([None] if kind.endswith("_or_none") else [])
    if cls is WristSutureEnv and kwarg.endswith("frequency"):  # sim_frequency a whole multiple of control's
        values = [np.float32(100.0), np.int64(25), 200] if kwarg == "control_frequency" else [
            np.float32(2000.0), np.int64(500), 5000]
    for value in values:
        env = cls(**{kwarg: value})
        env.reset(seed=0)
        env.step(env.action_space.sample())


def test_kwarg_errors_through_gym_make_and_the_vector_envs():
    with pytest.raises(TypeError, match="n_preview"):
        gym.make("cj_envs/WristSuture-v0", n_preview="3")
    with pytest.raises(TypeError, match="steps_per_target"):
        gym.make_vec("cj_envs/NotchedTubeReach-v0", num_envs=2, steps_per_target=12.5)
    with pytest.raises(ValueError, match="max_force"):
        gym.make_vec("cj_envs/HelicalReach2-v0", num_envs=2, max_force=math.nan)


def test_wrist_frequencies_and_reference_values():
    with pytest.raises(ValueError, match="sim_frequency must be a whole multiple of control_frequency"):
        WristSutureEnv(control_frequency=30.0)  # 1000 / 30 internal steps
    with pytest.raises(ValueError, match="sim_frequency"):
        WristSutureEnv(control_frequency=1000.0, sim_frequency=500.0)  # fewer internal steps than control steps
    with pytest.raises(ValueError, match="sim_frequency must be finite and >= 500"):
        WristSutureEnv(sim_frequency=100.0)  # internal steps longer than the simulator's 2 ms
    for key, bad, error in (("amplitude_deg", "90", TypeError), ("level_deg", None, TypeError),
                            ("frequency_hz", -0.1, ValueError), ("phase_rad", math.nan, ValueError),
                            ("direction_deg", math.inf, ValueError)):
        with pytest.raises(error, match=f"reference {key}"):
            WristSutureEnv(reference={"kind": "suture", key: bad})
    with pytest.raises(TypeError, match="reference amplitude_deg"):
        gym.make("cj_envs/WristSuture-v0").reset(options={"reference": {"amplitude_deg": "big"}})


def test_helical_tip_load_and_target_forces_name_themselves():
    for bad in ("abc", [1.0, 2.0], [0, 0, 0, 0, 0, math.nan]):
        with pytest.raises(ValueError, match="tip_load"):
            HelicalReachEnv(tip_load=bad)
    env = HelicalReachEnv()
    with pytest.raises(ValueError, match="target_forces"):
        env.reset(options={"target_forces": "abc"})


# --- actions ------------------------------------------------------------------------------
STEP_IDS = ["cj_envs/HelicalReach-v0", "cj_envs/HelicalReach2-v0", "cj_envs/WristSuture-v0",
            "cj_envs/WristSutureForce-v0", "cj_envs/NotchedTubeReach-v0", "cj_envs/NotchedTubeReachDelta-v0"]


def _same_step(a, b):
    (oa, ra, ta, tra, ia), (ob, rb, tb, trb, ib) = a, b
    np.testing.assert_array_equal(oa, ob)
    assert ra == rb and ta == tb and tra == trb
    assert {k: v for k, v in ia.items() if k.startswith("reward_")} == {k: v for k, v in ib.items()
                                                                        if k.startswith("reward_")}


@pytest.mark.parametrize("env_id", STEP_IDS)
def test_actions_outside_the_box_are_clipped(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    a.reset(seed=4)
    b.reset(seed=4)
    n = a.action_space.shape[0]
    rng = np.random.default_rng(0)
    for k in range(6):
        wild = rng.uniform(-6.0, 6.0, n)
        wild[k % n] = 40.0 * (-1) ** k  # far beyond the bound
        _same_step(a.step(wild), b.step(np.clip(wild, -1.0, 1.0)))


@pytest.mark.parametrize("env_id", ["cj_envs/HelicalReach-v0", "cj_envs/WristSuture-v0", "cj_envs/NotchedTubeReach-v0"])
def test_vector_envs_clip_alike(env_id):
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    ref = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=1)
    ref.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(4):
        wild = rng.uniform(-8.0, 8.0, (2, *vec.single_action_space.shape))
        o1, r1, *_ = vec.step(wild)
        o2, r2, *_ = ref.step(np.clip(wild, -1.0, 1.0))
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


@pytest.mark.parametrize("env_id", STEP_IDS)
def test_bad_actions_say_action_and_the_shape(env_id):
    env = gym.make(env_id).unwrapped  # the env's own checks (no PassiveEnvChecker in front)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    for bad in (np.zeros(n + 1), np.zeros((1, n)), np.zeros(n - 1), 0.5, []):
        with pytest.raises(ValueError, match=rf"action must have shape \({n},\)") as err:
            env.step(bad)
        assert f"got shape {np.shape(bad)}" in str(err.value)
    for bad in ("left", [0.1] * (n - 1) + ["x"], None, {"a": 1}):
        with pytest.raises(ValueError, match="action must"):
            env.step(bad)
    for v in (math.nan, math.inf, -math.inf):
        a = np.zeros(n)
        a[-1] = v
        with pytest.raises(ValueError, match="action must be finite"):
            env.step(a)
    # a list of floats is an action; the state was not touched by the refused ones
    env.step([0.0] * n)


def test_the_step_keeps_no_reference_to_the_callers_action():
    env = gym.make("cj_envs/HelicalReach-v0").unwrapped
    env.reset(seed=0)
    a = np.array([3.0, -0.5])
    env.step(a)
    assert a.tolist() == [3.0, -0.5]  # clipped in a copy
    assert env._prev_action.tolist() == [[1.0, -0.5]]


# --- observation clipping flagged ---------------------------------------------------------
@pytest.mark.parametrize("env_id", ["cj_envs/HelicalReach-v0", "cj_envs/HelicalReach2-v0", "cj_envs/WristSuture-v0",
                                    "cj_envs/NotchedTubeReach-v0"])
def test_obs_clipped_is_a_bool_in_reset_and_step_infos(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    assert info["obs_clipped"] is False
    for _ in range(5):
        *_, info = env.step(env.action_space.sample())
        assert info["obs_clipped"] is False
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    _, info = vec.reset(seed=0)
    assert info["obs_clipped"].dtype == bool and not info["obs_clipped"].any()
    *_, info = vec.step(vec.action_space.sample())
    assert info["obs_clipped"].dtype == bool and info["_obs_clipped"].all()


def test_wrist_rod_speed_past_its_bound_is_flagged():
    # wide randomization and bang-bang valves: seed 34 drives a rod past 500 mm/s at step 15
    env = gym.make("cj_envs/WristSuture-v0", randomization="wide")
    env.reset(seed=34)
    rng = np.random.default_rng(34)
    flagged = 0
    for _ in range(40):
        obs, *_, info = env.step(rng.choice([-1.0, 1.0], size=4).astype(np.float32))
        speeds = np.abs(env.unwrapped.backend.wire_velocities())
        assert info["obs_clipped"] == bool(speeds.max() > 500.0)  # nothing else clips here
        if info["obs_clipped"]:
            flagged += 1
            assert np.abs(obs[4:8]).max() == 500.0  # what the observation shows: pinned at the bound
    assert flagged >= 1


def test_tube_tip_beyond_its_bounds_is_flagged():
    env = gym.make("cj_envs/NotchedTubeReach-v0", tip_noise_mm=200.0)  # the noisy tip leaves the box
    _, info = env.reset(seed=0)
    flags = [info["obs_clipped"]] + [env.step(np.zeros(2, np.float32))[-1]["obs_clipped"] for _ in range(5)]
    assert all(flags)
    vec = gym.make_vec("cj_envs/NotchedTubeReach-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       tip_noise_mm=200.0)
    _, info = vec.reset(seed=0)
    assert info["obs_clipped"].all()


def test_helical_target_beyond_the_bounds_is_flagged():
    env = HelicalReachEnv()
    env.reset(seed=0)
    env._target_position = np.array([[0.0, 0.0, 10.0 * env._total_length()]])  # far above any reach
    *_, info = env.step(np.zeros(2))
    assert info["obs_clipped"] is True


@pytest.mark.parametrize(("env_id", "backend_kwargs", "error", "match"), [
    ("cj_envs/NotchedTubeReach-v0", {"tol": "small"}, TypeError, "tol"),
    ("cj_envs/NotchedTubeReach-v0", {"tol": None}, TypeError, "tol"),
    ("cj_envs/NotchedTubeReach-v0", {"tol": -1e-9}, ValueError, "tol"),
    ("cj_envs/NotchedTubeReach-v0", {"max_iter": 10.5}, TypeError, "max_iter"),
    ("cj_envs/NotchedTubeReach-v0", {"max_iter": 0}, ValueError, "max_iter"),
    ("cj_envs/NotchedTubeReach-v0", {"tip_force": [1.0, 2.0]}, ValueError, "tip_force"),
    ("cj_envs/NotchedTubeReach-v0", {"tip_force": "down"}, TypeError, "tip_force"),
    ("cj_envs/HelicalReach-v0", {"pull_rate": "abc"}, TypeError, "pull_rate"),
    ("cj_envs/HelicalReach-v0", {"pull_rate": -1.0}, ValueError, "pull_rate"),
])
def test_bad_backend_kwargs_name_the_key(env_id, backend_kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make(env_id, backend_kwargs=backend_kwargs)
