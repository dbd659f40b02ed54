"""The leaderboard as CSV and as a static HTML page (figures, learning curves, rliable statistics)."""

from __future__ import annotations

import csv
import io
import json
import shutil
import subprocess

import pytest

from cj_envs.cli import main
from cj_envs.leaderboard import Leaderboard, bootstrap_ci
from cj_envs.leaderboard_html import learning_curve

ENV = "cj_envs/HybridArmReach-v0"  # primary metric: success (higher is better)
PNG = b"\x89PNG\r\n\x1a\n"


def _store(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    lb.add(env_id=ENV, agent="dls_ik", metrics={"success": 1.0, "final_error_mm": 0.01}, n_episodes=100)
    for algo, base in (("sac", 0.5), ("tqc", 0.8)):
        for seed in range(3):
            run = tmp_path / "runs" / f"{algo}{seed}"
            run.mkdir(parents=True)
            (run / "model.zip").write_bytes(b"")
            (run / "evaluations.jsonl").write_text("".join(
                json.dumps({"num_timesteps": n, "wall_s": n / 50, "success": base * n / 3000 + 0.01 * seed}) + "\n"
                for n in (1000, 2000, 3000)) + "{not json\n")
            lb.add(env_id=ENV, agent=algo, algo=algo, train_seed=seed, n_timesteps=3000, n_episodes=100,
                   metrics={"success": base + 0.01 * seed, "final_error_mm": 2.0 - base},
                   model_path=str(run / "model.zip"),
                   config={"train_wall_s": 60.0 * (seed + 1), "sweep_job": f"{algo}{seed}"})
    return lb


def test_csv_has_one_line_per_entry_with_iqm_and_interval(tmp_path):
    lb = _store(tmp_path)
    rows = list(csv.DictReader(io.StringIO(lb.csv())))
    assert [r["agent"] for r in rows] == ["dls_ik", "tqc", "sac"]  # ranked by success
    tqc = rows[1]
    assert tqc["seeds"] == "3" and tqc["n_timesteps"] == "3000" and tqc["train_wall_s"] == "120.0"
    point, lo, hi = bootstrap_ci([0.8, 0.81, 0.82])
    assert [float(tqc[k]) for k in ("success", "success_lo", "success_hi")] == pytest.approx([point, lo, hi], rel=1e-5)
    assert rows[0]["success_lo"] == rows[0]["success_hi"] == "1"  # one run: its value
    md = lb.markdown()
    assert "train wall" in md and "| 2 min |" in md  # the median of 1, 2, 3 min


def test_learning_curve_reads_the_run_beside_the_model(tmp_path):
    lb = _store(tmp_path)
    row = next(r for r in lb.rows() if r["agent"] == "tqc")
    x, y = learning_curve(row, "success")
    assert x.tolist() == [1000, 2000, 3000] and y[-1] == pytest.approx(0.8)  # the broken last line is skipped
    assert learning_curve(row, "no_such_metric") is None
    assert learning_curve({"model_path": None}, "success") is None


def test_html_page_has_a_section_per_env_with_figures_and_statistics(tmp_path):
    lb = _store(tmp_path)
    lb.add(env_id="cj_envs/HelicalReach-v0", agent="inverse", metrics={"final_error_mm": 1e-6}, n_episodes=50)
    page = lb.html(tmp_path / "site", intro="a test page")
    text = page.read_text()
    assert text.count("<section") == 2 and "a test page" in text
    site = tmp_path / "site"
    for name in ("cj_envs_HybridArmReach-v0__success.png", "cj_envs_HybridArmReach-v0__final_error_mm.png",
                 "cj_envs_HybridArmReach-v0__curves.png", "cj_envs_HybridArmReach-v0__profile.png"):
        assert (site / name).read_bytes()[:8] == PNG and f"src='{name}'" in text
    assert not (site / "cj_envs_HelicalReach-v0__curves.png").exists()  # no RL rows there
    # probability of improvement of the best 3-seed entry (tqc) over sac: every tqc run beats every sac one
    assert "Probability of improvement of <b>tqc" in text and "<td class='num'>1</td>" in text


def test_cli_formats(tmp_path, capsys):
    lb = _store(tmp_path)
    db = str(lb.path)
    assert main(["leaderboard", "--db", db, "--format", "csv"]) == 0
    assert capsys.readouterr().out.startswith("env_id,rank,agent")
    assert main(["leaderboard", "--db", db, "--format", "html"]) == 2
    assert "--out DIR" in capsys.readouterr().err
    assert main(["leaderboard", "--db", db, "--format", "html", "--out", str(tmp_path / "h")]) == 0
    assert (tmp_path / "h" / "index.html").is_file()
    assert main(["leaderboard", "--db", db, "--out", str(tmp_path / "lb.md")]) == 0
    assert (tmp_path / "lb.md").read_text().startswith("### ")


BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)


@pytest.mark.skipif(BROWSER is None, reason="no headless Chromium on this machine (apt-get install chromium)")
def test_the_page_renders_in_a_headless_browser(tmp_path):
    page = _store(tmp_path).html(tmp_path / "site")
    shot = tmp_path / "shot.png"
    subprocess.run([BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--screenshot={shot}", "--window-size=1280,2000", page.as_uri()],
                   check=True, capture_output=True, timeout=120)
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size == (1280, 2000)
        # the page is drawn: more than a blank canvas (the tables and charts are not all one colour)
        assert len(im.convert("L").getcolors(maxcolors=1 << 16) or ()) > 20
