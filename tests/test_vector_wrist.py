"""WristSutureVectorEnv against SyncVectorEnv of WristSutureEnv, and the batched simulator with
per-env params against one simulator per env."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401
from cj_envs.models._params import stack_params
from cj_envs.models.pneumatic_wrist import WristParams, WristSimulator, elastic_force

sys.path.insert(0, str(Path(__file__).parent))
from vector_check import assert_matches_sync  # noqa: E402

ID = "cj_envs/WristSuture-v0"
FORCE_ID = "cj_envs/WristSutureForce-v0"
# every info key of the env (reset and step)
INFO_KEYS = {"tracking_error_deg", "delta_error_deg", "delta_defined", "theta_error_deg", "q_deg", "q_ref_deg",
             "t", "reward_tracking", "reward_ctrl", "reward_rate", "randomized", "reference", "obs_clipped"}


@pytest.mark.parametrize("autoreset_mode", ["next_step", "same_step"])
@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        (ID, {"randomization": "moderate"}),
        (ID, {"randomization": "wide", "reference": "random"}),
        (ID, {"reference": "bend"}),
        (FORCE_ID, {"randomization": "wide"}),
        (FORCE_ID, {"randomization": "moderate", "reference": "random", "n_preview": 1}),
    ],
)
def test_matches_sync(env_id, kwargs, autoreset_mode):
    assert_matches_sync(env_id, num_envs=4, steps=40, autoreset_mode=autoreset_mode, max_episode_steps=15, **kwargs)


def test_reference_infos_match_sync():
    kw = {"reference": "random", "randomization": "moderate", "max_episode_steps": 4}
    native = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec(ID, num_envs=3, vectorization_mode="sync", **kw)
    _, i1 = native.reset(seed=3)
    _, i2 = sync.reset(seed=3)
    seen = 0
    for _ in range(10):
        ref1, ref2 = i1.get("reference"), i2.get("reference")
        assert (ref1 is None) == (ref2 is None)
        if ref2 is not None:
            np.testing.assert_array_equal(i1["_reference"], i2["_reference"])
            for i in np.flatnonzero(i2["_reference"]):
                assert ref1["kind"][i] == ref2["kind"][i]
                for k in ("amplitude_deg", "level_deg", "frequency_hz", "phase_rad", "direction_deg"):
                    assert ref1[k][i] == pytest.approx(ref2[k][i], rel=1e-12)
                seen += 1
        a = np.zeros((3, 4), np.float32)
        _, _, _, _, i1 = native.step(a)
        _, _, _, _, i2 = sync.step(a)
    assert seen >= 6  # the first reset and the autoresets after steps 4 and 9
    kinds = {native.unwrapped._references[i].kind for i in range(3)}
    assert kinds <= {"suture", "bend"}


def test_reset_option_reference_and_unknown_options():
    env = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point")
    _, info = env.reset(seed=0, options={"reference": "bend"})
    assert list(info["reference"]["kind"]) == ["bend", "bend"]
    _, info = env.reset(options={"reference": "suture", "reset_mask": np.array([False, True])})
    assert env.unwrapped._references[0].kind == "bend" and env.unwrapped._references[1].kind == "suture"
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"referense": "bend"})
    with pytest.raises(ValueError, match="action_mode"):
        gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", action_mode="pressure")


def test_randomized_envs_run_their_own_physics():
    env = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point",
                       randomization={"friction": {"dist": "uniform", "low": 0.5, "high": 2.0}}, init_noise_deg=0.0)
    _, info = env.reset(seed=0)
    mu = [env.unwrapped._params[i].mu for i in range(3)]
    assert len(set(mu)) == 3
    assert mu[0] == pytest.approx(0.9 * info["randomized"]["friction"][0])
    a = np.tile([0.6, 0.0, -0.6, 0.0], (3, 1)).astype(np.float32)
    for _ in range(5):
        obs, *_ = env.step(a)
    assert not np.allclose(obs[0, :4], obs[1, :4]) and not np.allclose(obs[1, :4], obs[2, :4])


# --- batched simulator with per-env params -----------------------------------------------------


def _per_env_params(n: int, seed: int, geometry: bool) -> list[WristParams]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        kw = {"mu": rng.uniform(0.5, 1.5), "D": rng.uniform(0.4, 1.2), "C": rng.uniform(0.05, 0.2),
              "EsIs": rng.uniform(300, 500), "moving_mass": rng.uniform(0.01, 0.03),
              "valve_tau": rng.uniform(0.003, 0.01), "supply_pressure": rng.uniform(0.5, 0.7),
              "dead_volume": rng.uniform(700, 1500), "force_ki": rng.uniform(0.5, 1.5)}
        if geometry:  # the per-env matrices of the simulator (stacks instead of one matrix)
            kw.update(r=rng.uniform(3.2, 3.8), A_u=rng.uniform(45, 55), L=rng.uniform(19, 21))
            kw["A_l"] = kw["A_u"] - 7.0
        out.append(dataclasses.replace(WristParams(), **kw))
    return out


@pytest.mark.parametrize("geometry", [False, True])
@pytest.mark.parametrize("mode", ["valve", "force"])
def test_batched_simulator_with_per_env_params_matches_one_per_env(mode, geometry):
    n = 5
    params = _per_env_params(n, seed=1 + geometry, geometry=geometry)
    rng = np.random.default_rng(0)
    q0 = np.stack([rng.uniform(-3, 3, n), rng.uniform(0.1, 1.2, n)], axis=-1)
    batch_sim = WristSimulator(stack_params(params))
    sims = [WristSimulator(p) for p in params]
    batch = batch_sim.rest_state(q0)
    singles = [s.rest_state(q0[i]) for i, s in enumerate(sims)]
    np.testing.assert_allclose(batch.pressure, np.stack([s.pressure for s in singles]), rtol=1e-13)
    np.testing.assert_allclose(batch.force_ref_prev, np.stack([s.force_ref_prev for s in singles]), rtol=1e-12,
                               atol=1e-12)
    for _ in range(15):
        if mode == "valve":
            cmd = rng.uniform(-1, 1, (n, 4))
        else:
            cmd = elastic_force(q0, stack_params(params)) + rng.uniform(-8, 8, (n, 4))
        batch = batch_sim.advance(batch, cmd, 20, mode=mode)
        singles = [sims[i].advance(singles[i], cmd[i], 20, mode=mode) for i in range(n)]
    for name in ("b", "b_dot", "pressure", "spool", "force_integral", "force_ref_prev"):
        np.testing.assert_allclose(getattr(batch, name), np.stack([getattr(s, name) for s in singles]),
                                   rtol=1e-9, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(batch_sim.cylinder_forces(batch), np.stack([s.cylinder_forces(x)
                               for s, x in zip(sims, singles, strict=True)]), rtol=1e-9, atol=1e-9)
    # the envs really differ: the same command leads them apart
    assert np.ptp(batch.b[:, 0]) > 1e-3


def test_one_env_at_its_limits_does_not_disturb_the_others():
    n = 4
    params = _per_env_params(n, seed=3, geometry=False)
    sim = WristSimulator(stack_params(params))
    q0 = np.array([[0.0, 0.5], [0.0, 1.6], [1.0, 0.3], [2.0, 0.0]])
    state = sim.rest_state(q0)
    singles = [WristSimulator(p).rest_state(q0[i]) for i, p in enumerate(params)]
    cmd = np.array([[np.nan, np.inf, -np.inf, 0.3],  # garbage: sanitised to closed valves
                    [-1.0, 0.0, 1.0, 0.0],  # drives env 1 into the hard stop
                    [0.2, -0.4, 0.1, 0.0],
                    [1e9, -1e9, 0.0, 0.0]])  # beyond range: clipped
    for _ in range(30):
        state = sim.advance(state, cmd, 20)
        singles = [WristSimulator(p).advance(singles[i], cmd[i], 20) for i, p in enumerate(params)]
    assert np.all(np.isfinite(state.b)) and np.all(np.isfinite(state.pressure))
    theta = np.hypot(state.b[:, 0], state.b[:, 1])
    assert theta[1] == pytest.approx(params[1].theta_max, abs=1e-12)  # on its stop, with its own theta_max
    assert np.all(theta <= np.array([p.theta_max for p in params]) + 1e-12)
    for i in range(n):
        np.testing.assert_allclose(state.b[i], singles[i].b, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(state.pressure[i], singles[i].pressure, rtol=1e-10)


def test_backend_resets_only_the_rows_asked():
    from cj_envs.backends.wrist import AnalyticWristBackend

    params = _per_env_params(3, seed=4, geometry=True)
    be = AnalyticWristBackend(WristParams())
    be.set_params(stack_params(params))
    be.reset(q=np.array([[0.0, 0.5], [1.0, 0.7], [2.0, 0.2]]))
    be.step(np.tile([0.5, -0.5, 0.0, 0.2], (3, 1)))
    before = be.state
    kept = {k: getattr(before, k).copy() for k in ("b", "pressure", "spool")}
    be.reset(q=np.array([[math.pi / 2, 0.4]]), rows=np.array([1]))
    fresh = WristSimulator(params[1]).rest_state(np.array([math.pi / 2, 0.4]))
    np.testing.assert_allclose(be.state.pressure[1], fresh.pressure, rtol=1e-13)
    np.testing.assert_allclose(be.state.b[1], fresh.b, atol=1e-15)
    for k, v in kept.items():
        np.testing.assert_array_equal(getattr(be.state, k)[[0, 2]], v[[0, 2]])
    with pytest.raises(ValueError, match="rows"):
        be.reset(q=np.zeros((2, 2)), rows=np.array([1]))


def test_bench_measure_runs_and_reports_ratios():
    sys.path.insert(0, str(Path(__file__).parents[1] / "scripts"))
    from bench_vector_wrist import measure, table

    res = measure(ID, [2], seconds=0.05, repeats=1)
    assert res["single"]["steps_per_s"] > 0 and res["single"]["ratio_to_pendulum"] > 0
    row = res["vector"][2]
    assert row["env_steps_per_s"] > 0 and row["ratio_to_cartpole"] == pytest.approx(
        row["env_steps_per_s"] / row["cartpole_env_steps_per_s"])
    assert "| 2 |" in table([res])


def test_info_arrays_have_the_dtypes_of_sync():
    kw = {"randomization": "moderate", "max_episode_steps": 3}
    native = gym.make_vec(FORCE_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec(FORCE_ID, num_envs=2, vectorization_mode="sync", **kw)
    infos = [(native.reset(seed=0)[1], sync.reset(seed=0)[1])]
    for _ in range(4):  # through an autoreset
        a = np.full((2, 4), 0.1, np.float32)
        infos.append((native.step(a)[-1], sync.step(a)[-1]))
    for i1, i2 in infos:
        for key in INFO_KEYS & set(i2):
            if key not in ("randomized", "reference"):
                assert np.asarray(i1[key]).dtype == np.asarray(i2[key]).dtype, key
                assert np.asarray(i1[key]).shape == np.asarray(i2[key]).shape, key


def test_pickled_vector_env_continues_identically():
    import pickle

    env = gym.make_vec(FORCE_ID, num_envs=3, vectorization_mode="vector_entry_point", randomization="moderate")
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(3):
        env.step(rng.uniform(-1, 1, (3, 4)).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(4):
        a = rng.uniform(-1, 1, (3, 4)).astype(np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
