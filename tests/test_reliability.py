"""Runs that die lose nothing: real training subprocesses killed (SIGTERM, SIGKILL) and resumed,
atomic checkpoints, the normalizer of every checkpoint, and leaderboard writes that fail.

The killed runs step their env through a tiny wrapper that sleeps ``SLOW_STEP_S`` per step (set
only for the run that is killed), so a run is still going when its first checkpoint appears —
the tests wait for that file, never for a fixed time — and the resumed run is fast.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

ENV = "cj_envs/HelicalReach-v0"  # the fastest env

SLOW_WRAPPER = '''
import os
import time

import gymnasium as gym


class SlowStep(gym.Wrapper):
    def step(self, action):
        time.sleep(float(os.environ.get("SLOW_STEP_S", "0")))
        return self.env.step(action)
'''

PPO_CONF = """
cj_envs/HelicalReach-v0:
  n_timesteps: 1500
  env_wrapper: slowstep.SlowStep
  policy: MlpPolicy
  n_envs: 1
  n_steps: 250
  batch_size: 50
  n_epochs: 1
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=[16])"
"""

SAC_CONF = """
cj_envs/HelicalReach-v0:
  n_timesteps: 800
  env_wrapper: slowstep.SlowStep
  policy: MlpPolicy
  learning_starts: 100
  batch_size: 32
  buffer_size: 5000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[16])"
"""


def _env(tmp_path: Path, slow: float) -> dict[str, str]:
    return {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path), "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1",
            "SLOW_STEP_S": str(slow)}


def _setup(tmp_path: Path, conf: str) -> Path:
    (tmp_path / "slowstep.py").write_text(SLOW_WRAPPER)
    path = tmp_path / "conf.yml"
    path.write_text(conf)
    return path


def _start(tmp_path: Path, algo: str, conf: Path, save_freq: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "cj_envs", "train", "--algo", algo, "--env", ENV, "--conf-file", str(conf),
           "--save-freq", str(save_freq), "--num-threads", "1", "--log-dir", str(tmp_path / "runs")]
    return subprocess.Popen(cmd, cwd=tmp_path, env=_env(tmp_path, 0.005), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for(proc: subprocess.Popen, pattern: str, root: Path, timeout: float = 60.0) -> Path:
    """The first file matching ``pattern`` under ``root``, while ``proc`` still runs."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hits = sorted(root.glob(pattern))
        if hits:
            return hits[0]
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the run ended (rc {proc.returncode}) before {pattern} appeared:\n{err}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f"no {pattern} after {timeout} s")


def _resume(tmp_path: Path, run_dir: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cj_envs", "train", "--resume", str(run_dir), "--num-threads", "1"],
                          cwd=tmp_path, env=_env(tmp_path, 0.0), capture_output=True, text=True, timeout=120)


def _steps(zip_path: Path) -> int:
    with zipfile.ZipFile(zip_path) as zf:
        return int(json.loads(zf.read("data"))["num_timesteps"])


def test_sigterm_saves_the_interrupted_model_and_resume_reaches_the_budget(tmp_path, monkeypatch):
    from cj_envs.training import load_agent

    monkeypatch.syspath_prepend(str(tmp_path))  # load_agent imports the run's wrapper
    conf = _setup(tmp_path, PPO_CONF)
    proc = _start(tmp_path, "ppo", conf, save_freq=250)
    first = _wait_for(proc, "runs/*/checkpoints/model_250_steps.zip", tmp_path)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    run_dir = first.parent.parent
    assert proc.returncode == 128 + signal.SIGTERM, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "interrupted by SIGTERM" in lines[0] and f"--resume {run_dir}" in lines[0]

    interrupted = run_dir / "model_interrupted.zip"
    steps = _steps(interrupted)
    assert 250 <= steps < 1500 and steps % 250 == 0  # PPO: the rollouts it trained on, none half
    # every model file is evaluated with the statistics saved beside it
    from stable_baselines3.common.vec_env import VecNormalize

    for model_file, stats in (("model_interrupted.zip", "vecnormalize_interrupted.pkl"),
                              ("checkpoints/model_250_steps.zip", "checkpoints/model_vecnormalize_250_steps.pkl")):
        agent = load_agent(run_dir, model_file=model_file)
        saved = VecNormalize.load(str(run_dir / stats), agent.obs_normalizer.venv)
        assert np.array_equal(agent.obs_normalizer.obs_rms.mean, saved.obs_rms.mean), model_file
        assert agent.obs_normalizer.obs_rms.count == saved.obs_rms.count

    out = _resume(tmp_path, run_dir)
    assert out.returncode == 0, out.stderr
    assert _steps(run_dir / "model.zip") == 1500  # what the uninterrupted run does
    (record,) = [json.loads(line) for line in (run_dir / "resumes.jsonl").read_text().splitlines()]
    assert record["from"] == "model_interrupted.zip" and record["num_timesteps"] == steps
    assert (run_dir / "vecnormalize.pkl").is_file()


def test_a_killed_sac_run_resumes_from_its_newest_checkpoint_with_its_replay_buffer(tmp_path):
    conf = _setup(tmp_path, SAC_CONF)
    proc = _start(tmp_path, "sac", conf, save_freq=200)
    _wait_for(proc, "runs/*/checkpoints/model_200_steps.zip", tmp_path)
    proc.send_signal(signal.SIGKILL)  # no handler runs: only what is on disk counts
    proc.communicate(timeout=60)
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert not (run_dir / "model_interrupted.zip").exists()
    zips = sorted((run_dir / "checkpoints").glob("model_*_steps.zip"))
    assert zips and all(zipfile.ZipFile(z).testzip() is None for z in zips)  # atomic: none half-written
    newest = max(_steps(z) for z in zips)
    # only the newest checkpoint keeps its replay buffer (the disk bound)
    assert [p.name for p in (run_dir / "checkpoints").glob("model_replay_buffer_*")] == [
        f"model_replay_buffer_{newest}_steps.pkl"]

    out = _resume(tmp_path, run_dir)
    assert out.returncode == 0, out.stderr
    assert _steps(run_dir / "model.zip") == 800
    (record,) = [json.loads(line) for line in (run_dir / "resumes.jsonl").read_text().splitlines()]
    assert record["num_timesteps"] == newest and record["replay_buffer"] is True
    # the buffer went on from the killed run's transitions, not from an empty one
    from stable_baselines3.common.save_util import load_from_pkl

    (buf_path,) = (run_dir / "checkpoints").glob("model_replay_buffer_*_steps.pkl")
    last = int(buf_path.name.split("_")[3])
    assert last > newest and load_from_pkl(buf_path).pos == last


@pytest.fixture(scope="module")
def short_sac_run(tmp_path_factory):
    """A finished 300-step SAC run with checkpoints every 100 steps (in-process, ~seconds)."""
    from cj_envs.training import train

    tmp = tmp_path_factory.mktemp("sac")
    run = train("sac", ENV, n_timesteps=300, save_freq=100, log_dir=tmp, vec_env="dummy", num_threads=1,
                hyperparams={"learning_starts": 50, "batch_size": 32, "buffer_size": 1000,
                             "policy_kwargs": "dict(net_arch=[16])"})
    return run.run_dir


def _copy_run(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_resume_skips_a_truncated_checkpoint(short_sac_run, tmp_path, capsys):
    from cj_envs.training import find_resume_point, train

    run_dir = _copy_run(short_sac_run, tmp_path / "run")
    (run_dir / "model.zip").unlink()  # as if killed before the end
    newest = run_dir / "checkpoints" / "model_200_steps.zip"
    data = newest.read_bytes()
    newest.write_bytes(data[: len(data) // 2])  # a torn write (what non-atomic saves left)
    point = find_resume_point(run_dir, normalize=True)
    assert point.model_path.name == "model_100_steps.zip" and point.num_timesteps == 100
    assert point.vecnormalize_path.name == "model_vecnormalize_100_steps.pkl"
    assert any("model_200_steps.zip" in s for s in point.skipped)
    assert point.replay_buffer_path is None  # the buffer is kept for the newest checkpoint only
    run = train(resume=run_dir, vec_env="dummy", num_threads=1)
    assert _steps(run.model_path) == 300
    assert "empty one" in capsys.readouterr().err
    with pytest.raises(ValueError, match="complete"):
        train(resume=run_dir)


def test_resume_refuses_settings_that_the_run_already_has(short_sac_run, tmp_path):
    from cj_envs.training import train

    run_dir = _copy_run(short_sac_run, tmp_path / "run")
    (run_dir / "model.zip").unlink()
    with pytest.raises(ValueError, match="n_timesteps"):
        train(resume=run_dir, n_timesteps=10_000)
    with pytest.raises(ValueError, match="algo"):
        train("ppo", resume=run_dir)
    for ckpt in (run_dir / "checkpoints").glob("model_*_steps.zip"):
        ckpt.unlink()
    with pytest.raises(FileNotFoundError, match="no valid checkpoint"):
        train(resume=run_dir)


def test_a_normalized_model_without_its_statistics_is_not_evaluated_raw(short_sac_run, tmp_path):
    from cj_envs.training import load_agent, vecnormalize_path_for

    run_dir = _copy_run(short_sac_run, tmp_path / "run")
    assert load_agent(run_dir, model_file="checkpoints/model_100_steps.zip").obs_normalizer is not None
    (run_dir / "checkpoints" / "model_vecnormalize_100_steps.pkl").unlink()
    with pytest.raises(FileNotFoundError, match="model_vecnormalize_100_steps.pkl"):
        load_agent(run_dir, model_file="checkpoints/model_100_steps.zip")
    assert vecnormalize_path_for("r/model.zip") == Path("r/vecnormalize.pkl")
    assert vecnormalize_path_for("r/model_interrupted.zip") == Path("r/vecnormalize_interrupted.pkl")
    assert vecnormalize_path_for("r/other.zip") is None


def test_atomic_write_keeps_the_old_file_when_the_writer_dies(tmp_path):
    from cj_envs.training import _atomic_write

    target = tmp_path / "model.zip"
    target.write_bytes(b"old")

    def dies(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _atomic_write(target, dies)
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["model.zip"]
    _atomic_write(target, lambda tmp: tmp.write_bytes(b"new"))
    assert target.read_bytes() == b"new" and os.listdir(tmp_path) == ["model.zip"]


# --- leaderboard writes that fail ---------------------------------------------------------------

def _cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cj_envs", *args], cwd=tmp_path, env=_env(tmp_path, 0.0),
                          capture_output=True, text=True, timeout=120)


def test_a_failed_leaderboard_write_keeps_the_row_and_says_where(tmp_path):
    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"this is not an sqlite file" * 40)
    out = _cli(tmp_path, "evaluate", "--env", ENV, "--agent", "random", "--episodes", "1", "--record",
               "--db", str(bad))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert str(bad) in line and "not a valid leaderboard store" in line
    (kept,) = tmp_path.glob("leaderboard_row__random__*.json")  # a classical agent: the current dir
    assert str(kept.name) in line
    assert "success" in out.stdout  # the result was printed before the write failed
    assert bad.read_bytes().startswith(b"this is not")  # the corrupt file is left as it was

    out = _cli(tmp_path, "leaderboard", "--db", str(bad))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert "not a valid leaderboard store" in line and str(bad) in line

    good = tmp_path / "good.sqlite"
    out = _cli(tmp_path, "leaderboard", "--db", str(good), "--add-row", str(kept))
    assert out.returncode == 0, out.stderr
    assert "| random |" in out.stdout


# --- wild steps: a short, seeded version of scripts/soak.py ---------------------------------------

def _soak_module():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "soak.py"
    spec = importlib.util.spec_from_file_location("cj_envs_soak", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _ids():
    import cj_envs

    return list(cj_envs.ENV_IDS)


@pytest.mark.parametrize("env_id", _ids())
def test_wild_steps_give_no_nan_and_no_exception(env_id):
    soak = _soak_module()
    # actions at the bounds (±1) and far beyond them (±5: the envs clip them), wide randomization
    out = soak.wild_steps(env_id, steps=200, seed=0, kinds=("bound", "beyond"))
    assert out["steps"] == 200 and out["episodes"] >= 1
    assert out["nan"] == 0 and out["exceptions"] == 0, out["errors"]
    assert set(out["kinds"]) == {"bound", "beyond"}


def test_soak_table_counts_and_is_seeded():
    soak = _soak_module()
    a = soak.wild_steps(ENV, steps=60, seed=3)
    b = soak.wild_steps(ENV, steps=60, seed=3)
    assert a == b
    rows = soak.soak([ENV], steps=30, corner_steps=2, seed=0, backends=["analytic"])
    settings = [r["setting"] for r in rows]
    assert settings[0] == "wide" and any(s.startswith("corners of wide") for s in settings)
    md = soak.to_markdown(rows)
    assert "| solver failures | flags |" in md and f"| {ENV} | analytic | wide | 30 |" in md
