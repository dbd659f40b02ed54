"""Sweeps (cj_envs.sweep): job keys, resuming, one writer; a real local Ray run behind ``slow``."""

from __future__ import annotations

import importlib.util
import json

import pytest

from cj_envs.leaderboard import Leaderboard, config_fingerprint
from cj_envs.sweep import Job, done_keys, jobs_for, run_job, run_sweep

ENV = "cj_envs/HelicalReach-v0"
TINY = {"n_timesteps": 300, "hyperparams": {"learning_starts": 100}}


def _fake_runner(calls):
    def runner(job, log_dir, num_threads=None):
        calls.append(job)
        if job.seed == 13:
            raise RuntimeError("diverged\nat step 7")
        return {"env_id": job.env_id, "agent": job.algo, "algo": job.algo, "train_seed": job.seed,
                "n_timesteps": job.n_timesteps, "metrics": {"final_error_mm": 1.0 + job.seed}, "n_episodes": 5,
                "config": {"sweep_job": job.key(), "train_wall_s": 1.0 + job.seed}}
    return runner


def test_job_keys_and_validation():
    a, b = jobs_for([ENV], ["sac"], [0, 1], **TINY)
    assert a.key() != b.key() and len(a.key()) == 10
    assert a.key() == Job(ENV, "sac", 0, **TINY).key()  # a pure function of what the job computes
    assert a.key() == Job(ENV, "sac", 0, notes="other words", eval_freq=50, **TINY).key()
    assert a.key() != Job(ENV, "sac", 0, n_timesteps=301, hyperparams=TINY["hyperparams"]).key()
    assert a.run_name().startswith("cj_envs_HelicalReach-v0__sac__0__")
    for bad, match in (({"seed": "0"}, "seed"), ({"n_timesteps": 0}, "n_timesteps"), ({"env_kwargs": []}, "env_kwargs"),
                       ({"n_episodes": 0}, "n_episodes")):
        with pytest.raises(ValueError, match=match):
            Job(**{"env_id": ENV, "algo": "sac", "seed": 0, **bad})


def test_serial_sweep_writes_rows_and_a_rerun_skips_done_jobs(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    calls: list[Job] = []
    jobs = jobs_for([ENV], ["sac"], [0, 1, 13], n_timesteps=300)
    report = run_sweep(jobs, lb, backend="serial", log_dir=tmp_path, runner=_fake_runner(calls))
    assert len(report.written) == 2 and not report.skipped
    assert [(j.seed, err) for j, err in report.failed] == [(13, "RuntimeError: diverged at step 7")]
    assert done_keys(lb) == {jobs[0].key(), jobs[1].key()}
    # the seeds form one entry: the job key and wall time are not part of the configuration
    assert len({config_fingerprint(r["config"]) for r in lb.rows()}) == 1
    (entry,) = lb.entries(ENV)
    assert sorted(entry["seeds"]) == [0, 1]
    calls.clear()
    again = run_sweep(jobs, lb, backend="serial", log_dir=tmp_path, runner=_fake_runner(calls))
    assert [j.seed for j in calls] == [13] and [j.seed for j in again.skipped] == [0, 1]
    assert len(lb.rows()) == 2


def test_sweep_arguments_are_checked(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    job = Job(ENV, "sac", 0)
    with pytest.raises(ValueError, match="backend"):
        run_sweep([job], lb, backend="dask")
    with pytest.raises(ValueError, match="address"):
        run_sweep([job], lb, backend="serial", address="ray://x:10001")
    with pytest.raises(ValueError, match="twice"):
        run_sweep([job, Job(ENV, "sac", 0)], lb, backend="serial")
    with pytest.raises(ValueError, match="num_cpus"):
        run_sweep([job], lb, num_cpus=0)
    assert not lb.exists()


def test_run_job_trains_evaluates_and_a_trained_run_is_not_trained_again(tmp_path):
    job = Job(ENV, "sac", 0, eval_freq=150, eval_episodes=2, n_episodes=5, **TINY)
    row = run_job(job, tmp_path)
    run_dir = tmp_path / job.run_name()
    assert row["config"]["sweep_job"] == job.key() and row["train_seed"] == 0 and row["n_timesteps"] == 300
    assert row["config"]["train_wall_s"] > 0 and "budget 300 steps" in row["notes"]
    assert row["n_episodes"] == 5 and "final_error_mm" in row["metrics"]
    curve = [json.loads(line) for line in (run_dir / "evaluations.jsonl").read_text().splitlines()]
    assert [c["num_timesteps"] for c in curve] == [150, 300] and all("final_error_mm" in c for c in curve)
    stamp = (run_dir / "model.zip").stat().st_mtime_ns
    again = run_job(job, tmp_path)  # a finished run not yet recorded: evaluated only
    assert (run_dir / "model.zip").stat().st_mtime_ns == stamp
    assert again["metrics"] == row["metrics"]
    Leaderboard(tmp_path / "lb.sqlite").add(**row)


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray (pip install 'cj_envs[ray]')")
def test_ray_sweep_of_two_tiny_jobs_writes_two_rows_and_resumes(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    jobs = jobs_for([ENV], ["sac"], [0, 1], **TINY)
    report = run_sweep(jobs, lb, backend="ray", num_cpus=2, log_dir=tmp_path / "runs")
    assert not report.failed and len(report.written) == 2
    rows = lb.rows(ENV)
    assert sorted(r["train_seed"] for r in rows) == [0, 1]
    assert {r["config"]["sweep_job"] for r in rows} == {j.key() for j in jobs}
    again = run_sweep(jobs, lb, backend="ray", num_cpus=2, log_dir=tmp_path / "runs")
    assert not again.written and len(again.skipped) == 2 and len(lb.rows()) == 2
