"""The lattice env's arguments are checked when the env is made, each error naming its argument.

Every numeric kwarg is probed with a string, None, a bool, an array, NaN, ±inf, a negative, 0 and
(for the integers) a float; the string kwargs with a wrong string and a non-string. The native
vector env makes its template from the same kwargs, so it refuses them alike.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.envs.lattice_shape import LatticeShapeEnv

gym.register_envs(cj_envs)
ID = "cj_envs/LatticeShape-v0"

NAN, INF = math.nan, math.inf
_NOT_NUMBERS = [("0.5", TypeError), (None, TypeError), (True, TypeError), (np.array([1.0]), TypeError),
                ([1.0], TypeError), (NAN, ValueError), (INF, ValueError), (-INF, ValueError)]
#: scales and tolerances: > 0
POSITIVE = ["max_tendon_mm", "dt", "min_bend_rad", "position_tolerance_mm", "normal_tolerance_deg",
            "vertex_tolerance_mm", "single_cycle_margin"]
#: reward weights: >= 0
WEIGHTS = ["error_weight", "normal_weight_mm", "energy_weight", "time_weight", "success_bonus"]

CASES = (
    [(k, v, e) for k in POSITIVE for v, e in [*_NOT_NUMBERS, (-1.0, ValueError), (0.0, ValueError), (0, ValueError)]]
    + [(k, v, e) for k in WEIGHTS for v, e in [*_NOT_NUMBERS, (-0.1, ValueError), (-1, ValueError)]]
    + [("min_bend_rad", 3.5, ValueError), ("normal_tolerance_deg", 181.0, ValueError)]
    + [("tendon_levels", v, e) for v, e in [("161", TypeError), (None, TypeError), (True, TypeError),
                                            (np.array([161]), TypeError), (161.0, TypeError), (160.5, TypeError),
                                            (NAN, TypeError), (INF, TypeError), (1, ValueError), (0, ValueError),
                                            (-5, ValueError)]]
    + [("n_cycles", v, e) for v, e in [("2", ValueError), ("randomly", ValueError), (None, TypeError),
                                       (True, TypeError), (2.0, TypeError), (NAN, TypeError), (INF, TypeError),
                                       (0, ValueError), (4, ValueError), (-1, ValueError), ([2], TypeError)]]
    + [(k, v, e) for k in ("goal", "observe", "action_mode")
       for v, e in [("nope", ValueError), (None, TypeError), (1, TypeError), (np.array(["tip"]), TypeError)]]
    + [("backend", v, e) for v, e in [(None, TypeError), (1, TypeError), (["analytic"], TypeError)]]
    + [("backend_kwargs", v, e) for v, e in [("mode", TypeError), (3, TypeError), ({"dt": 2.0}, ValueError)]]
)


@pytest.mark.parametrize("kwarg, value, error", CASES, ids=[f"{k}={v!r}" for k, v, _ in CASES])
def test_a_bad_kwarg_is_refused_naming_it(kwarg, value, error):
    with pytest.raises(error, match=kwarg):
        LatticeShapeEnv(**{kwarg: value})


@pytest.mark.parametrize("kwarg", ["tendon_levels", "max_tendon_mm", "n_cycles", "goal"])
def test_gym_make_and_the_vector_env_refuse_them_alike(kwarg):
    bad = {"tendon_levels": 1.5, "max_tendon_mm": NAN, "n_cycles": 7, "goal": "shape"}[kwarg]
    with pytest.raises((TypeError, ValueError), match=kwarg):
        gym.make(ID, **{kwarg: bad})
    with pytest.raises((TypeError, ValueError), match=kwarg):
        gym.make_vec(ID, num_envs=2, **{kwarg: bad})


@pytest.mark.parametrize("kwargs", [
    {"tendon_levels": np.int64(41), "action_mode": "multidiscrete"},
    {"max_tendon_mm": np.float32(6.5), "dt": 2, "min_bend_rad": 0.3, "n_cycles": np.int64(2)},
    {"error_weight": 0, "energy_weight": 0.0, "success_bonus": np.float64(5.0), "normal_tolerance_deg": 180},
    {"position_tolerance_mm": 0.5, "vertex_tolerance_mm": 3, "single_cycle_margin": 1.0, "goal": "vertices"},
])
def test_good_kwargs_are_taken_as_python_numbers(kwargs):
    env = LatticeShapeEnv(**kwargs)
    for k, v in kwargs.items():
        got = getattr(env, k)
        if isinstance(v, str):
            assert got == v
            continue
        assert got == pytest.approx(float(v)) and type(got) is (int if k in ("tendon_levels", "n_cycles") else float)
    env.reset(seed=0)
    env.step(env.action_space.sample())


@pytest.mark.parametrize("kwargs, words", [
    ({"min_bend_rad": 1.2}, "min_bend_rad=1.2"),  # no pull within 8 mm bends a crease this far
    ({"max_tendon_mm": 0.02}, "max_tendon_mm=0.02"),  # too little tendon for any 0.15 rad bend
    ({"single_cycle_margin": 50.0}, "single_cycle_margin=50.0"),  # no multi-cycle shape is that far from one cycle
])
def test_arguments_that_leave_no_target_are_refused_when_the_env_is_made(kwargs, words):
    with pytest.raises(ValueError, match="leave no target") as err:
        LatticeShapeEnv(**kwargs)
    assert words in str(err.value)


def test_the_probe_checks_only_the_cycles_the_env_draws():
    # one cycle needs no margin against single cycles: any margin is fine for n_cycles=1
    LatticeShapeEnv(n_cycles=1, single_cycle_margin=50.0).reset(seed=0)
    with pytest.raises(ValueError, match="leave no target"):
        LatticeShapeEnv(n_cycles=2, single_cycle_margin=50.0)


def test_the_reset_option_n_cycles_is_checked_alike():
    env = LatticeShapeEnv()
    for bad, error in ((2.0, TypeError), (None, TypeError), (0, ValueError), ("3", ValueError)):
        with pytest.raises(error, match="n_cycles"):
            env.reset(seed=0, options={"n_cycles": bad})
    _, info = env.reset(seed=0, options={"n_cycles": np.int64(3)})
    assert info["n_target_cycles"] == 3
