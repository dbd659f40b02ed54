"""cj-envs tune: an Optuna study in SQLite, continued when run again, its best config in zoo format."""

from __future__ import annotations

import pytest

from cj_envs.training import load_hyperparams
from cj_envs.tune import sample_params, tune

ENV = "cj_envs/HelicalReach-v0"


def test_a_tiny_study_writes_a_zoo_config_and_continues(tmp_path):
    pytest.importorskip("optuna")
    kw = {"n_timesteps": 200, "eval_episodes": 2, "log_dir": tmp_path, "study_name": "s"}
    first = tune("sac", ENV, n_trials=1, **kw)
    assert (tmp_path / "s.db").is_file() and first.storage.startswith("sqlite:///")
    assert first.metric == "final_error_mm" and first.best_value > 0  # lower is better: minimized
    hp = load_hyperparams("sac", ENV, first.config_path)  # the zoo format reads back
    assert hp.algo_kwargs["learning_rate"] == pytest.approx(first.best_params["learning_rate"])
    assert hp.n_timesteps == load_hyperparams("sac", ENV).n_timesteps  # the config's budget, not the trials'
    assert "net_arch" in hp.build_algo_kwargs()["policy_kwargs"]
    second = tune("sac", ENV, n_trials=1, **kw)  # the same study, one more trial
    assert len(second.study.trials) == 2
    assert (tmp_path / "s" / "trial_1" / "model.zip").is_file()


def test_bad_arguments_fail_before_a_study_exists(tmp_path):
    pytest.importorskip("optuna")
    with pytest.raises(ValueError, match="n_trials"):
        tune("sac", ENV, n_trials=0, log_dir=tmp_path)
    with pytest.raises(ValueError, match="no search space"):
        tune("dqn", ENV, log_dir=tmp_path, conf_file=None)
    with pytest.raises(ValueError, match="no search space"):
        sample_params(None, "dqn")
    assert not list(tmp_path.glob("*.db"))
