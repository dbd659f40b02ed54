"""The cj-envs command line, run as a user would (subprocesses), and its errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

HELICAL = "cj_envs/HelicalReach-v0"  # the fastest env

# PPO with 4 envs × 500-step rollouts: a budget of 1000 steps runs one whole rollout of 2000
PPO_4x500 = """
cj_envs/HelicalReach-v0:
  n_timesteps: 1000
  policy: MlpPolicy
  n_envs: 4
  n_steps: 500
  batch_size: 500
  n_epochs: 1
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=[16])"
"""


def _cli(*args, cwd, env=None):
    return subprocess.run([sys.executable, "-m", "cj_envs", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300,
                          env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", **(env or {})})


def _one_error_line(out: subprocess.CompletedProcess) -> str:
    assert out.returncode != 0, out.stdout
    assert "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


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
    assert out.returncode == 2 and "no agent 'oracle'" in _one_error_line(out)
    out = _cli("train", "--algo", "sac", "--env-kwargs", "{not json", cwd=tmp_path)
    assert out.returncode == 2 and "not valid JSON" in _one_error_line(out)


@pytest.mark.parametrize(("env_id", "expected"), [
    ("cj_envs/HelicalReach-v1", "did you mean cj_envs/HelicalReach-v0"),
    ("HelicalReach-v0", "did you mean cj_envs/HelicalReach-v0?"),  # the namespace left out
    ("cj_envs/wristsuture-v0", "did you mean cj_envs/WristSuture-v0?"),
    ("cj_envs/Nope-v0", "the cj_envs IDs are cj_envs/WristSuture-v0"),
])
@pytest.mark.parametrize("verb", ["train", "evaluate"])
def test_an_unknown_env_id_is_one_line_with_close_matches(tmp_path, env_id, expected, verb):
    args = ["--algo", "ppo"] if verb == "train" else ["--agent", "random"]
    line = _one_error_line(_cli(verb, "--env", env_id, *args, cwd=tmp_path))
    assert f"unknown env ID {env_id!r}" in line and expected in line
    assert not (tmp_path / "runs").exists()


def test_every_error_exits_non_zero_with_one_line(tmp_path):
    garbage = tmp_path / "garbage.yml"
    garbage.write_text("cj_envs/HelicalReach-v0: [unclosed\n")
    (tmp_path / "not_a_run").mkdir()
    cases = [
        (["train"], "--algo is required"),
        (["train", "--algo"], "expected one argument"),  # argparse's own errors too
        (["frobnicate"], "invalid choice"),
        (["train", "--algo", "ppo", "--env", HELICAL, "--conf-file", "nope.yml"], "config file not found: nope.yml"),
        (["train", "--algo", "ppo", "--env", HELICAL, "--conf-file", garbage], "not a YAML file"),
        (["train", "--algo", "sack", "--env", HELICAL], "unknown algorithm 'sack'"),
        (["train", "--resume", tmp_path / "gone"], "no such run folder"),
        (["evaluate", "--agent", "runs/nothing_here"], "no such run folder: runs/nothing_here"),
        (["evaluate", "--agent", tmp_path / "not_a_run"], "is not a training run folder"),
        (["leaderboard", "--db", tmp_path / "missing.sqlite"], "no such leaderboard store"),
        (["bench", "--env", "cj_envs/Nope-v0", "--quick"], "unknown env ID"),
    ]
    for args, expected in cases:
        out = _cli(*args, cwd=tmp_path)
        line = _one_error_line(out)
        assert expected in line, (args, line)
    assert not (tmp_path / "missing.sqlite").exists()


def test_leaderboard_outside_the_repo_creates_nothing(tmp_path):
    line = _one_error_line(_cli("leaderboard", cwd=tmp_path))
    assert "no leaderboard store at results/leaderboard.sqlite" in line
    assert list(tmp_path.iterdir()) == []
    env = {"CJ_ENVS_LEADERBOARD": str(tmp_path / "deep" / "lb.sqlite")}
    line = _one_error_line(_cli("leaderboard", cwd=tmp_path, env=env))
    assert "$CJ_ENVS_LEADERBOARD" in line and list(tmp_path.iterdir()) == []
    # a write creates the store (and its folder) where it is asked to
    out = _cli("evaluate", "--env", HELICAL, "--agent", "random", "--episodes", "1", "--record", cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "deep" / "lb.sqlite").is_file()
    out = _cli("leaderboard", cwd=tmp_path, env=env)
    assert out.returncode == 0 and "| random |" in out.stdout


def test_recorded_steps_are_the_steps_that_ran_and_progress_is_optional(tmp_path):
    from cj_envs.leaderboard import Leaderboard

    conf = tmp_path / "ppo.yml"
    conf.write_text(PPO_4x500)
    db = tmp_path / "lb.sqlite"
    out = _cli("train", "--algo", "ppo", "--env", HELICAL, "--conf-file", conf, "--num-threads", "1",
               "--evaluate", "--episodes", "1", "--db", db, "--progress", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "(2000 steps)" in out.stdout
    assert "2k/1k steps" in out.stderr  # the bar, drawn on stderr when asked for
    (row,) = Leaderboard(db).rows()
    assert row["n_timesteps"] == 2000 and row["algo"] == "ppo"
    (run_dir,) = (tmp_path / "runs").iterdir()
    out = _cli("evaluate", "--agent", run_dir, "--episodes", "1", "--record", "--db", db, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert [r["n_timesteps"] for r in Leaderboard(db).rows()] == [2000, 2000]
    # not a terminal and no flag: no bar
    out = _cli("train", "--algo", "ppo", "--env", HELICAL, "--conf-file", conf, "--num-threads", "1", cwd=tmp_path)
    assert out.returncode == 0 and "steps" not in out.stderr, out.stderr
    line = _one_error_line(_cli("evaluate", "--env", "cj_envs/WristSuture-v0", "--agent", run_dir, cwd=tmp_path))
    assert f"is a run on {HELICAL}" in line


def test_an_interrupted_or_killed_run_is_evaluated_with_a_note(tmp_path):
    import shutil

    conf = tmp_path / "ppo.yml"
    conf.write_text(PPO_4x500.replace("n_timesteps: 1000", "n_timesteps: 4000"))
    out = _cli("train", "--algo", "ppo", "--env", HELICAL, "--conf-file", conf, "--num-threads", "1",
               "--save-freq", "2000", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    (run_dir,) = (tmp_path / "runs").iterdir()
    killed = shutil.copytree(run_dir, tmp_path / "killed")
    (killed / "model.zip").unlink()  # as SIGKILL leaves a run: checkpoints only
    out = _cli("evaluate", "--agent", killed, "--episodes", "1", "--record", "--db", tmp_path / "lb.sqlite",
               cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    (note,) = out.stderr.strip().splitlines()
    assert note.startswith("note: ") and "did not finish (step 2000 of 4000)" in note
    assert "checkpoints/model_2000_steps.zip" in note and "final_error_mm" in out.stdout

    interrupted = shutil.copytree(killed, tmp_path / "interrupted")
    shutil.copy(interrupted / "checkpoints" / "model_2000_steps.zip", interrupted / "model_interrupted.zip")
    shutil.copy(interrupted / "checkpoints" / "model_vecnormalize_2000_steps.pkl",
                interrupted / "vecnormalize_interrupted.pkl")
    out = _cli("evaluate", "--agent", interrupted, "--episodes", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "was interrupted (step 2000 of 4000): evaluating model_interrupted.zip" in out.stderr

    from cj_envs.leaderboard import Leaderboard

    (row,) = Leaderboard(tmp_path / "lb.sqlite").rows()
    assert row["n_timesteps"] == 2000 and "did not finish" in row["notes"]


def test_demo_runs_end_to_end_and_leaves_the_repository_alone(tmp_path):
    import matplotlib.image

    out = _cli("demo", "--n-timesteps", "2000", "--episodes", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "[4/4]" in out.stdout and "| inverse |" in out.stdout and "| ppo |" in out.stdout
    assert "leaderboard (runs/leaderboard.sqlite)" in out.stdout  # a user-local store, not results/
    assert not (tmp_path / "results").exists()
    png = Path(out.stdout.strip().splitlines()[-1].rpartition(": ")[2])
    assert png.suffix == ".png" and (tmp_path / png).is_file()
    image = matplotlib.image.imread(tmp_path / png)
    assert image.shape[0] > 400 and image.shape[1] > 800 and image.std() > 0.01  # drawn, not blank
    assert list((tmp_path / "runs").glob("*/model.zip"))
