"""``cj-envs enjoy``: episodes of a trained run or a classical agent rendered to a GIF (or MP4)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from PIL import Image

from cj_envs.cli import main


def _frames(path):
    with Image.open(path) as im:
        n = im.n_frames
        im.seek(n - 1)
        last = np.asarray(im.convert("RGB"))
        return n, im.size, im.info.get("duration"), last


def test_a_classical_agent_to_a_gif(tmp_path, capsys):
    out = tmp_path / "tube.gif"
    rc = main(["enjoy", "--agent", "inverse", "--env", "cj_envs/NotchedTubeReach-v0", "--video", str(out),
               "--episodes", "2", "--max-steps", "4", "--seed", "7"])
    assert rc == 0
    n, size, duration, last = _frames(out)
    assert n == 2 * (1 + 4)  # per episode: its reset and every step
    assert size == (720, 480 + 32)  # the env's frame under the banner
    assert duration == 40  # the env's 25 frames/s
    assert last.std() > 10  # drawn, not blank
    text = capsys.readouterr().out
    assert "episode 1 (seed 7): 4 steps" in text and "episode 2 (seed 8): 4 steps" in text
    assert f"wrote 10 frames (0.4 s) to {out}" in text


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from cj_envs.training import train

    run = train("ppo", "cj_envs/HelicalReach-v0", n_timesteps=128, log_dir=tmp_path_factory.mktemp("runs"),
                hyperparams={"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}, num_threads=1)
    return run.run_dir


def test_a_trained_run_to_its_default_gif(tiny_run, capsys):
    rc = main(["enjoy", str(tiny_run), "--max-steps", "6", "--fps", "10"])
    assert rc == 0
    n, size, duration, _ = _frames(tiny_run / "enjoy.gif")
    assert (n, size, duration) == (7, (480, 512), 100)
    # the protocol's first seed and task, as evaluate runs them
    assert "episode 1 (seed 50000): 6 steps" in capsys.readouterr().out


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is None, reason="needs imageio-ffmpeg")
def test_a_trained_run_to_an_mp4(tiny_run, tmp_path):
    import imageio.v2 as imageio

    out = tmp_path / "ppo.mp4"
    assert main(["enjoy", str(tiny_run), "--video", str(out), "--max-steps", "9"]) == 0
    reader = imageio.get_reader(out)
    assert reader.count_frames() == 10 and reader.get_meta_data()["size"] == (480, 512)


def test_mp4_without_ffmpeg_says_what_to_do(tmp_path, capsys, monkeypatch):
    real = importlib.util.find_spec

    def find_spec(name, *args):
        return None if name == "imageio_ffmpeg" else real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    rc = main(["enjoy", "--agent", "random", "--env", "cj_envs/HelicalReach-v0", "--video", str(tmp_path / "x.mp4")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "imageio-ffmpeg" in err and ".gif" in err
    assert not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["enjoy"], "give a run folder"),
    (["enjoy", "runs/nope", "--agent", "random"], "not both"),
    (["enjoy", "runs/nope"], "no such run folder: runs/nope"),
    (["enjoy", "--agent", "inverse"], "needs --env"),
    (["enjoy", "--agent", "cascade", "--env", "cj_envs/HelicalReach-v0"], "no agent 'cascade'"),
    (["enjoy", "--agent", "random", "--env", "cj_envs/Nope-v0"], "unknown env ID"),
    (["enjoy", "--agent", "random", "--env", "cj_envs/HelicalReach-v0", "--video", "a.avi"], ".gif or .mp4"),
    (["enjoy", "--agent", "random", "--env", "cj_envs/HelicalReach-v0", "--episodes", "0"], "--episodes"),
])
def test_errors_are_one_line(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_a_run_on_another_env_is_refused(tiny_run, capsys):
    assert main(["enjoy", str(tiny_run), "--env", "cj_envs/WristSuture-v0"]) == 2
    assert "is a run on cj_envs/HelicalReach-v0" in capsys.readouterr().err
