"""Learned estimators (issue 12): datasets, fit, checkpoints, backend="learned" for the hybrid arm
and the notched tube. Fast: tiny datasets, few epochs; the shipped checkpoints for the rest."""

from __future__ import annotations

import dataclasses
import json
import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")

import cj_envs  # noqa: E402,F401
from cj_envs.backends.hybrid_arm import Actuation  # noqa: E402
from cj_envs.learned.checkpoints import CheckpointError, load_checkpoint, shipped_checkpoint  # noqa: E402
from cj_envs.learned.datasets import generate_dataset, load_split  # noqa: E402
from cj_envs.learned.inference import Estimator  # noqa: E402
from cj_envs.learned.training import fit  # noqa: E402

ARM, TUBE = "cj_envs/HybridArmReach-v0", "cj_envs/NotchedTubeReach-v0"
HELICAL, HELICAL2 = "cj_envs/HelicalReach-v0", "cj_envs/HelicalReach2-v0"


@pytest.fixture(scope="module")
def arm_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("arm")
    report = generate_dataset("hybrid_arm", root, train=384, val=128, test=128, shard_size=128, seed=3, workers=1,
                              progress=False)
    return root, report


def test_dataset_shards_record_their_seed_and_resume(arm_data):
    root, report = arm_data
    assert report["made"] == 5 and report["skipped"] == 0 and report["samples_per_s"] > 0
    with np.load(root / "val-00000.npz") as z:
        meta = json.loads(str(z["meta"]))
        assert meta["seed"] == 3 and meta["split"] == "val" and meta["system"] == "hybrid_arm"
        assert "backbone_E" in meta["fields"] and z["actuation"].shape == (128, 8)
    train, val = load_split(root, "train"), load_split(root, "val")
    assert len(train["outputs"]) == 384 and not np.isin(val["actuation"][:, 0], train["actuation"][:, 0]).any()
    again = generate_dataset("hybrid_arm", root, train=384, val=128, test=128, shard_size=128, seed=3, workers=1,
                             progress=False)
    assert again["made"] == 0 and again["skipped"] == 5
    with pytest.raises(ValueError, match="seed"):
        generate_dataset("hybrid_arm", root, train=384, val=128, test=128, shard_size=128, seed=4, progress=False)


def test_fit_lowers_the_validation_loss_deterministically(arm_data, tmp_path):
    root, _ = arm_data
    kw = dict(max_epochs=6, arch={"hidden": 32, "layers": 2}, batch_size=64, verbose=False)
    a = fit("hybrid_arm", root, tmp_path / "a.pt", log_dir=tmp_path / "tb", **kw)
    assert a["val_loss"] < 0.9 * a["first_val_loss"]
    assert list((tmp_path / "tb").glob("events.out.tfevents.*"))
    fit("hybrid_arm", root, tmp_path / "b.pt", **kw)
    ca, cb = load_checkpoint(tmp_path / "a.pt"), load_checkpoint(tmp_path / "b.pt")
    assert all(np.array_equal(ca["state_dict"][k].numpy(), cb["state_dict"][k].numpy()) for k in ca["state_dict"])
    assert ca["dataset_hash"] == cb["dataset_hash"] and ca["system"] == "hybrid_arm"
    assert ca["metrics"]["tip"]["mean_mm"] > 0 and ca["structure"]["disks_per_segment"] == [5, 5]


def test_tube_sequences_fit(tmp_path):
    generate_dataset("notched_tube", tmp_path / "d", train=24, val=8, test=8, shard_size=8, workers=1, progress=False)
    with np.load(tmp_path / "d" / "train-00000.npz") as z:
        assert z["actuation"].shape == (8, 40, 4) and z["outputs"].shape[:2] == (8, 40)
    r = fit("notched_tube", tmp_path / "d", tmp_path / "t.pt", max_epochs=4, arch={"hidden": 32}, batch_size=4,
            verbose=False)
    assert r["val_loss"] < r["first_val_loss"]
    assert {"tip_loading", "tip_unloading"} <= set(r["metrics"])


def test_wrong_system_or_shape_is_a_clear_error(tmp_path):
    from cj_envs.models.hybrid_arm import HybridArmParams

    with pytest.raises(CheckpointError, match="system 'hybrid_arm', not 'notched_tube'"):
        load_checkpoint(shipped_checkpoint("hybrid_arm"), system="notched_tube")
    with pytest.raises(CheckpointError, match="another hybrid_arm shape"):
        gym.make(ARM, params=HybridArmParams.single_segment(), backend="learned")
    bad = tmp_path / "x.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a cj_envs learned checkpoint"):
        Estimator(bad)
    with pytest.raises(ValueError, match="tip_load"):
        gym.make(ARM, backend="learned", backend_kwargs={"tip_load": [0.0, -0.1, 0.0]})


def _arm_points(env):
    rng = np.random.default_rng(7)
    lo, hi = env.command_low, env.command_high
    return [rng.uniform(lo, hi) for _ in range(12)]


def test_shipped_arm_checkpoint_matches_the_model_within_its_stated_error():
    learned, analytic = gym.make(ARM, backend="learned").unwrapped, gym.make(ARM).unwrapped
    stated = learned.backend.estimator.metrics["tip"]
    errors = []
    for c in _arm_points(learned):
        act = learned._actuation(c)
        a = analytic.backend.equilibrium(act, warm_start=False)
        b = learned.backend.equilibrium(act)
        errors.append(np.linalg.norm(a.tip_frame[:3, 3] - b.tip_frame[:3, 3]))
        assert np.allclose(b.disk_frames[:, :3, 3], a.disk_frames[:, :3, 3], atol=stated["max_mm"])
    assert np.mean(errors) <= 2.0 * stated["mean_mm"] + 0.1 and max(errors) <= stated["max_mm"]


def test_shipped_tube_checkpoint_matches_the_model_on_a_loop():
    learned, analytic = gym.make(TUBE, backend="learned").unwrapped, gym.make(TUBE).unwrapped
    stated = learned.backend.estimator.metrics["tip"]
    for env in (learned, analytic):
        env.reset(seed=0, options={"history": "rest"})
    errors = []
    for u in np.concatenate([np.linspace(0, 0.8, 6), np.linspace(0.8, 0.0, 6)]):
        tips = []
        for env in (learned, analytic):
            env.backend.step(env.wire_pulls(np.array([u, -0.5 * u])))
            tips.append(env.backend.tip_position())
        errors.append(np.linalg.norm(tips[0] - tips[1]))
    assert np.mean(errors) <= 3.0 * stated["mean_mm"] + 0.1 and max(errors) <= stated["max_mm"]


@pytest.mark.parametrize("env_id", [ARM, TUBE, HELICAL, HELICAL2])
def test_learned_envs_have_the_analytic_spaces_and_pass_the_checkers(env_id):
    from gymnasium.utils.env_checker import check_env

    learned, analytic = gym.make(env_id, backend="learned"), gym.make(env_id)
    assert learned.observation_space == analytic.observation_space
    assert learned.action_space == analytic.action_space
    check_env(learned.unwrapped, skip_render_check=True)
    _, info = learned.reset(seed=1)
    assert info["learned_out_of_range"] is False or not info["learned_out_of_range"]


@pytest.mark.parametrize("env_id", [ARM, TUBE, HELICAL, HELICAL2])
def test_vector_env_is_one_forward_pass_and_equals_the_single_env(env_id):
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", backend="learned",
                       randomization="moderate")
    single = gym.make(env_id, backend="learned", randomization="moderate")
    obs, _ = vec.reset(seed=[5, 6, 7])
    o1, _ = single.reset(seed=5)
    actions = np.random.default_rng(0).uniform(-1, 1, (4,) + vec.action_space.shape).astype(np.float32)
    for a in actions:
        obs, _, _, _, info = vec.step(a)
        o1, *_ = single.step(a[0])
    np.testing.assert_allclose(obs[0], o1, atol=1e-4)
    assert info["learned_out_of_range"].shape == (3,)


def test_numpy_and_torch_inference_agree():
    t = gym.make(ARM, backend="learned", backend_kwargs={"inference": "torch"}).unwrapped.backend
    n = gym.make(ARM, backend="learned", backend_kwargs={"inference": "numpy"}).unwrapped.backend
    act = Actuation(np.array([30.0, 2.0, 12.0, 2.0, 40.0, 2.0]), pitch=0.4, roll=-1.0, insertion=10.0)
    assert np.allclose(t.equilibrium(act).disk_frames, n.equilibrium(act).disk_frames, atol=1e-4)


def test_outside_the_training_ranges_warns_once_and_says_so_in_info():
    from cj_envs.backends.learned import LearnedRangeWarning
    from cj_envs.models.hybrid_arm import HybridArmParams

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(ARM, backend="learned", params=HybridArmParams(backbone_E=150e3))
        _, info = env.reset(seed=0)
        env.step(env.action_space.sample())
    hits = [w for w in caught if issubclass(w.category, LearnedRangeWarning)]
    assert len(hits) == 1 and "backbone_E" in str(hits[0].message)
    assert info["learned_out_of_range"]
    inside = gym.make(ARM, backend="learned")
    with warnings.catch_warnings():
        warnings.simplefilter("error", LearnedRangeWarning)
        _, info = inside.reset(seed=0)
    assert not info["learned_out_of_range"]


@pytest.mark.parametrize("system", ["helical", "helical_series"])
def test_helical_estimators_fit(system, tmp_path):
    generate_dataset(system, tmp_path / "d", train=256, val=64, test=64, shard_size=64, workers=1, progress=False)
    r = fit(system, tmp_path / "d", tmp_path / "h.pt", max_epochs=5, arch={"hidden": 32, "layers": 2},
            batch_size=32, verbose=False)
    assert r["val_loss"] < r["first_val_loss"]
    est = Estimator(tmp_path / "h.pt", system=system)
    assert est.metrics["tip"]["mean_mm"] > 0 and est.actuation_range.shape == (len(est.spec.actuation_names), 2)


def test_cli_dataset_and_fit(tmp_path, capsys):
    from cj_envs.cli import main

    d = str(tmp_path / "d")
    assert main(["dataset", "--system", "helical", "--out", d, "--train", "128", "--val", "64", "--test", "64",
                 "--shard-size", "64", "--workers", "1", "--no-progress"]) == 0
    assert "4 shards made, 0 skipped" in capsys.readouterr().out
    assert main(["fit", "--system", "helical", "--data", d, "--out", str(tmp_path / "h.pt"), "--max-epochs", "2",
                 "--hidden", "16", "--layers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "fit helical: 2 epochs" in out and "test errors" in out
    assert main(["fit", "--system", "hybrid_arm", "--data", d, "--out", str(tmp_path / "x.pt")]) == 2
    assert "holds 'helical' samples, not 'hybrid_arm'" in capsys.readouterr().err


@pytest.mark.parametrize("env_id", [HELICAL, HELICAL2])
def test_shipped_helical_checkpoints_match_the_closed_form_within_their_stated_error(env_id):
    learned, analytic = gym.make(env_id, backend="learned").unwrapped, gym.make(env_id).unwrapped
    stated = learned.backend.estimator.metrics["tip"]
    k = learned.backend.n_cables
    forces = np.random.default_rng(3).uniform(-25.0, 25.0, (12, k))  # N, inside the training range (±30)
    batches = [env.backend.batched(len(forces)) for env in (learned, analytic)]
    for b in batches:
        b.reset(np.arange(len(forces)), forces=forces)
    errors = np.linalg.norm(batches[0].tip_position - batches[1].tip_position, axis=-1)
    assert np.mean(errors) <= 3.0 * stated["mean_mm"] + 0.05 and errors.max() <= stated["max_mm"]
    assert np.allclose(np.linalg.norm(batches[0].tip_axis, axis=-1), 1.0)
    assert np.degrees(np.abs(batches[0].theta - batches[1].theta)).max() < 2.0
    assert not batches[0].out_of_range.any()


def test_learned_helical_refuses_a_tip_load_and_flags_out_of_range_params():
    from cj_envs.backends.learned import LearnedRangeWarning
    from cj_envs.models.helical_joint import HelicalJointParams

    env = gym.make(HELICAL, backend="learned").unwrapped
    with pytest.raises(ValueError, match="tip load"):
        env.backend.set_tip_load([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    field = env.backend.estimator.fields[0]
    lo, hi = env.backend.estimator.params_range[0]
    bad = dataclasses.replace(HelicalJointParams(), **{field: hi + 2.0 * (hi - lo)})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(HELICAL, backend="learned", params=bad)
        _, info = env.reset(seed=0)
    assert any(issubclass(w.category, LearnedRangeWarning) and field in str(w.message) for w in caught)
    assert info["learned_out_of_range"]
