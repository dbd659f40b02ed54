"""The cj-envs command line, run as a user would (subprocesses)."""

from __future__ import annotations

import subprocess
import sys


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "cj_envs", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300, env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"})


def test_list(tmp_path):
    out = _cli("list", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "cj_envs/WristSuture-v0" in out.stdout and "cascade" in out.stdout


def test_evaluate_record_and_leaderboard(tmp_path):
    db = tmp_path / "lb.sqlite"
    out = _cli("evaluate", "--env", "cj_envs/WristSutureForce-v0", "--agent", "cascade", "--episodes", "1",
               "--record", "--db", str(db), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "rmse_delta_deg" in out.stdout
    out = _cli("leaderboard", "--db", str(db), cwd=tmp_path)
    assert out.returncode == 0 and "| cascade |" in out.stdout


def test_errors_are_one_clear_line(tmp_path):
    out = _cli("evaluate", "--agent", "oracle", "--episodes", "1", cwd=tmp_path)
    assert out.returncode == 2 and "no agent 'oracle'" in out.stderr and "Traceback" not in out.stderr
    out = _cli("train", "--algo", "sac", "--env-kwargs", "{not json", cwd=tmp_path)
    assert out.returncode == 2 and "not valid JSON" in out.stderr


def test_demo_runs_end_to_end(tmp_path):
    db = tmp_path / "lb.sqlite"
    out = _cli("demo", "--n-timesteps", "200", "--episodes", "1", "--db", str(db), "--log-dir", str(tmp_path / "runs"),
               cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "[3/3]" in out.stdout and "| cascade |" in out.stdout and "| sac |" in out.stdout
    assert list((tmp_path / "runs").glob("*/model.zip"))
