"""The declarative randomization spec: validation, sampling, presets, shifts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cj_envs.models.pneumatic_wrist import WristParams
from cj_envs.randomization import Randomizer, apply_shift, load_preset, preset_names

NOM = WristParams()


@pytest.mark.parametrize(("spec", "match"), [
    ({"mu": {"dist": "gauss", "mean": 1}}, "unknown dist"),
    ({"mu": {"dist": "uniform", "low": 0.5}}, "missing"),
    ({"mu": {"dist": "uniform", "low": 0.5, "high": 0.6, "scale": 2}}, "unknown keys"),
    ({"mu": {"dist": "uniform", "low": 0.9, "high": 0.5}}, "low <= high"),
    ({"mu": {"dist": "loguniform", "low": 0.0, "high": 0.5}}, "> 0"),
    ({"mu": {"dist": "normal", "mean": 0.9, "std": 0.1}}, "missing"),
    ({"mu": {"dist": "uniform", "low": -0.2, "high": 0.5}}, "mu"),
    ({"EsIs": {"dist": "uniform", "low": -0.5, "high": 1.2, "relative": True}}, "EsIs"),
    ({"friction": {"dist": "uniform", "low": 0.0, "high": 1.2}}, "friction"),
    ({"mu": {"dist": "choice", "values": [0.5, 0.6], "p": [0.5, 0.6]}}, "probabilities"),
    ({"mu": {"dist": "choice", "values": ["a"]}}, "numbers"),
    ({"lambda": {"dist": "uniform", "low": 0.9, "high": 1.1}}, "unknown parameter"),
    ({"mu": 0.5}, "mapping"),
])
def test_invalid_specs_name_the_key(spec, match):
    with pytest.raises(ValueError, match=match):
        Randomizer(spec, NOM)


def test_sampling_is_seeded_and_in_range():
    spec = {
        "mu": {"dist": "uniform", "low": 0.7, "high": 1.1},
        "EsIs": {"dist": "normal", "mean": 1.0, "std": 0.5, "low": 0.8, "high": 1.2, "relative": True},
        "modulus": {"dist": "loguniform", "low": 0.5, "high": 2.0},
        "supply_pressure": {"dist": "choice", "values": [0.5, 0.6]},
    }
    r = Randomizer(spec, NOM)
    p1, d1 = r.sample(np.random.default_rng(3))
    p2, d2 = r.sample(np.random.default_rng(3))
    assert d1 == d2 and p1 == p2
    draws = [r.sample(np.random.default_rng(s)) for s in range(200)]
    for p, d in draws:
        assert 0.7 <= p.mu <= 1.1 and p.mu == d["mu"]
        # EsIs: a relative draw, then the modulus group factor on top
        assert p.EsIs == pytest.approx(NOM.EsIs * d["EsIs"] * d["modulus"])
        assert p.EwIw == pytest.approx(NOM.EwIw * d["modulus"])
        assert 0.8 <= d["EsIs"] <= 1.2 and 0.5 <= d["modulus"] <= 2.0
        assert p.supply_pressure in (0.5, 0.6)
    assert len({d["mu"] for _, d in draws}) == 200


def test_empty_spec_is_nominal():
    r = Randomizer({}, NOM)
    assert not r.active
    assert r.sample(np.random.default_rng(0)) == (NOM, {})


def test_presets():
    assert {"nominal", "moderate", "wide"} <= set(preset_names("cj_envs/WristSuture-v0"))
    assert load_preset("cj_envs/WristSuture-v0", "nominal") == {}
    spec = load_preset("cj_envs/WristSuture-v0", "moderate")
    Randomizer(spec, NOM)  # valid
    spec["friction"]["low"] = 123  # the caller's copy; the cached file is untouched
    assert load_preset("cj_envs/WristSuture-v0", "moderate")["friction"]["low"] != 123
    with pytest.raises(ValueError, match="unknown randomization preset"):
        load_preset("cj_envs/WristSuture-v0", "extreme")


def test_apply_shift_groups_and_fields():
    p = apply_shift(NOM, {"friction": 1.5, "modulus": 0.8, "valve_tau": 2.0})
    assert p.mu == pytest.approx(1.35) and p.D == pytest.approx(1.2) and p.C == pytest.approx(0.15)
    assert p.EsIs == pytest.approx(336.0) and p.EwIw == pytest.approx(160.0)
    assert p.valve_tau == pytest.approx(0.01)
    assert dataclasses.replace(p, mu=NOM.mu) != NOM


# --- bad input refused when the env is made -------------------------------------------------

def _tube():
    from cj_envs.models.notched_tube import NotchedTubeParams

    return NotchedTubeParams()


def _uniform(low, high, **kw):
    return {"dist": "uniform", "low": low, "high": high, **kw}


@pytest.mark.parametrize(("spec", "match"), [
    # the centre of the range already breaks r1 < r2 (27 of 50 seeds crashed at reset before)
    ({"inner_radius": _uniform(4.0, 6.0)}, r"\['inner_radius'\].*inner_radius = 5.0 mm must be smaller"),
    # only the high end does
    ({"inner_radius": _uniform(4.0, 5.2)}, r"\['inner_radius'\].*: inner_radius = 5.2 with the other keys"),
    # each key is fine with the other at its centre; only their corner is not
    ({"inner_radius": _uniform(4.0, 4.8), "outer_radius": _uniform(4.6, 5.4)},
     r"\['inner_radius', 'outer_radius'\].*: the corner inner_radius = 4.8, outer_radius = 4.6"),
    # a relative factor: the beams must stay thinner than the inner diameter (8.8 mm; the nominal 0.5 mm × 20)
    ({"beam_thickness": _uniform(1.0, 20.0, relative=True)}, r"\['beam_thickness'\].*inner diameter"),
])
def test_cross_field_constraints_are_checked_on_the_ranges(spec, match):
    with pytest.raises(ValueError, match=match):
        Randomizer(spec, _tube(), env_id="NotchedTubeReach")


def test_cross_field_constraints_of_other_models_and_through_gym_make():
    import gymnasium as gym

    import cj_envs
    from cj_envs.models.fm_lattice import LatticeParams
    from cj_envs.models.helical_joint import HelicalJointParams

    with pytest.raises(ValueError, match=r"\['T_ambient'\].*T_ambient < T_solidify"):
        Randomizer({"T_ambient": _uniform(20.0, 60.0)}, LatticeParams())
    with pytest.raises(ValueError, match=r"\['D_I'\].*D_I = 5.5 mm must be smaller than D_o"):
        Randomizer({"D_I": _uniform(1.0, 5.5)}, HelicalJointParams())
    gym.register_envs(cj_envs)
    with pytest.raises(ValueError, match="inner_radius"):
        gym.make("cj_envs/NotchedTubeReach-v0", randomization={"inner_radius": _uniform(4.0, 6.0)})


def test_a_range_that_passes_its_corners_gives_valid_draws():
    spec = {"inner_radius": _uniform(4.0, 4.8), "outer_radius": _uniform(4.9, 5.4),
            "friction": {"dist": "loguniform", "low": 0.6, "high": 1.6}}
    r = Randomizer(spec, _tube())
    for seed in range(50):
        p, d = r.sample(np.random.default_rng(seed))  # __post_init__ runs on every draw
        assert p.inner_radius < p.outer_radius and p.inner_radius == d["inner_radius"]


@pytest.mark.parametrize(("spec", "match"), [
    ({"mu": {"dist": "uniform", "low": "0.5", "high": 0.9}}, r"\['mu'\].*low must be a number, got '0.5'"),
    ({"mu": {"dist": "uniform", "low": 0.5, "high": None}}, r"\['mu'\].*high must be a number, got None"),
    ({"mu": {"dist": "normal", "mean": 0.5, "std": "0.1", "low": 0.4, "high": 0.6}}, "std must be a number"),
    ({"EsIs": _uniform(0.9, 1.1, relative="yes")}, r"\['EsIs'\]: relative must be true or false"),
    ({"mu": {"dist": "normal", "mean": 1.5, "std": 0.1, "low": 0.7, "high": 1.1}},
     r"\['mu'\].*mean 1.5 lies outside its clip bounds"),
    ({"mu": {"dist": "choice", "values": [0.5], "p": ["a"]}}, "probabilities"),
])
def test_spec_types_are_checked_naming_the_key(spec, match):
    with pytest.raises(ValueError, match=match):
        Randomizer(spec, NOM)


def test_integer_fields_take_integers_only():
    tube = _tube()
    for spec in ({"n_beams": _uniform(10, 14)}, {"n_beams": {"dist": "normal", "mean": 12, "std": 1, "low": 10,
                                                            "high": 14}},
                 {"n_beams": {"dist": "constant", "value": 2, "relative": True}}):
        with pytest.raises(ValueError, match=r"\['n_beams'\].*integer field"):
            Randomizer(spec, tube)
    with pytest.raises(ValueError, match=r"\['n_beams'\].*integer field, got 12.5"):
        Randomizer({"n_beams": {"dist": "choice", "values": [12, 12.5]}}, tube)
    r = Randomizer({"n_beams": {"dist": "choice", "values": [10, 12]}}, tube)
    assert {r.sample(np.random.default_rng(s))[0].n_beams for s in range(20)} == {10, 12}


def test_params_of_the_wrong_type_name_the_field():
    from cj_envs.models.hybrid_arm import HybridArmParams

    with pytest.raises(TypeError, match=r"WristParams\.mu must be a number \(float.*got '0.3' of type str"):
        WristParams(mu="0.3")
    with pytest.raises(TypeError, match=r"WristParams\.EsIs must be a number.*None"):
        dataclasses.replace(NOM, EsIs=None)
    with pytest.raises(TypeError, match=r"HybridArmParams\.shaft_angles must be a tuple of numbers"):
        HybridArmParams(shaft_angles=(0.0, "120", 240.0, 60.0, 180.0, 300.0))
    assert WristParams(mu=np.float32(0.5)).mu == pytest.approx(0.5)  # numpy scalars are numbers
    with pytest.raises(ValueError, match=r"WristParams\.mu"):  # and arrays (a batch) are checked elementwise
        WristParams(mu=np.array([0.5, -0.1]))
