"""The SQLite leaderboard: storing, grouping over seeds, ranking, Markdown."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cj_envs.evaluation import aggregate, iqm
from cj_envs.leaderboard import Leaderboard, bootstrap_ci

ENV = "cj_envs/WristSuture-v0"


def test_rows_round_trip(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    rid = lb.add(env_id=ENV, agent="cascade", metrics={"rmse_delta_deg": 0.6}, n_episodes=10,
                 config={"kp": 5.0})
    rows = lb.rows(ENV)
    assert len(rows) == 1 and rows[0]["id"] == rid
    assert rows[0]["metrics"] == {"rmse_delta_deg": 0.6} and rows[0]["config"] == {"kp": 5.0}
    assert Leaderboard(tmp_path / "lb.sqlite").rows() == rows  # persisted


def test_bad_rows_are_refused(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    with pytest.raises(ValueError, match="not finite"):
        lb.add(env_id=ENV, agent="x", metrics={"rmse_delta_deg": math.nan}, n_episodes=1)
    with pytest.raises(ValueError, match="n_episodes"):
        lb.add(env_id=ENV, agent="x", metrics={}, n_episodes=0)
    assert lb.rows() == []


def test_ranking_uses_the_primary_metric_and_direction(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    lb.add(env_id=ENV, agent="worse", metrics={"rmse_delta_deg": 2.0, "return": -10}, n_episodes=10)
    lb.add(env_id=ENV, agent="better", metrics={"rmse_delta_deg": 0.5, "return": -50}, n_episodes=10)
    md = lb.markdown(ENV)
    assert md.index("| better") < md.index("| worse")  # lower RMSE first although its return is lower
    assert "rmse_delta_deg" in md.splitlines()[4]


def test_seeds_are_grouped_into_an_iqm_with_interval(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    for seed, v in enumerate([1.0, 2.0, 3.0, 4.0, 100.0]):
        lb.add(env_id=ENV, agent="sac", algo="sac", train_seed=seed, n_timesteps=1000,
               metrics={"rmse_delta_deg": v}, n_episodes=10)
    (entry,) = lb.entries(ENV)
    assert entry["seeds"] == [0, 1, 2, 3, 4] and entry["n_episodes"] == 50
    md = lb.markdown(ENV)
    point, lo, hi = bootstrap_ci([1.0, 2.0, 3.0, 4.0, 100.0])
    assert f"{point:.4g} [" in md
    assert lo <= point <= hi


def test_a_seed_recorded_twice_counts_once_by_its_newest_row(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    for seed, v in [(0, 1.0), (1, 2.0), (0, 1.5)]:  # seed 0 re-evaluated
        lb.add(env_id=ENV, agent="sac", algo="sac", train_seed=seed, n_timesteps=1000,
               metrics={"rmse_delta_deg": v}, n_episodes=10)
    lb.add(env_id=ENV, agent="cascade", metrics={"rmse_delta_deg": 0.7}, n_episodes=10)
    lb.add(env_id=ENV, agent="cascade", metrics={"rmse_delta_deg": 0.6}, n_episodes=10)
    sac, cascade = sorted(lb.entries(ENV), key=lambda e: e["agent"], reverse=True)
    assert sorted(sac["seeds"]) == [0, 1] and sac["n_episodes"] == 20
    assert sorted(sac["metrics"]["rmse_delta_deg"]) == [1.5, 2.0]
    assert cascade["metrics"]["rmse_delta_deg"] == [0.6] and cascade["n_episodes"] == 10
    assert len(lb.rows(ENV)) == 5  # nothing is deleted


def test_configurations_are_entries_of_their_own(tmp_path):
    lb = Leaderboard(tmp_path / "lb.sqlite")
    for scale, v in [(0.1, 1.0), (0.3, 2.0)]:
        cfg = {"hyperparams": {"scale": scale}, "env_kwargs": {"randomization": "nominal"}, "seed": 0,
               "created": f"t{scale}", "conf_file": "/somewhere/sac.yml"}
        lb.add(env_id=ENV, agent="sac", algo="sac", train_seed=0, n_timesteps=1000,
               metrics={"rmse_delta_deg": v}, n_episodes=10, config=cfg)
    assert len(lb.entries(ENV)) == 2
    assert "(config " in lb.markdown(ENV)
    # what differs between runs of one configuration does not split it
    lb2 = Leaderboard(tmp_path / "lb2.sqlite")
    for seed in range(2):
        cfg = {"hyperparams": {"scale": 0.1}, "env_kwargs": {"randomization": "moderate", "params": f"p{seed}"},
               "seed": seed, "created": f"t{seed}", "conf_file": f"/run{seed}/sac.yml"}
        lb2.add(env_id=ENV, agent="sac", algo="sac", train_seed=seed, n_timesteps=1000,
                metrics={"rmse_delta_deg": 1.0 + seed}, n_episodes=10, config=cfg)
    (entry,) = lb2.entries(ENV)
    assert entry["seeds"] == [0, 1] and "(config " not in lb2.markdown(ENV)


def test_iqm_and_aggregate():
    assert iqm([1, 2, 3, 4]) == pytest.approx(2.5)
    assert iqm([0, 1, 1, 1, 1, 1, 1, 100]) == pytest.approx(1.0)
    agg = aggregate([{"success": 1.0, "err": 1.0}, {"success": 0.0, "err": 3.0}])
    assert agg["success"] == 0.5 and agg["err"] == 2.0 and agg["err_median"] == 2.0
    assert agg["n_episodes"] == 2.0 and "success_median" not in agg


def test_bootstrap_interval_narrows_with_more_runs():
    rng = np.random.default_rng(0)
    few = bootstrap_ci(rng.normal(0, 1, 5))
    many = bootstrap_ci(rng.normal(0, 1, 200))
    assert (many[2] - many[1]) < (few[2] - few[1])


def test_empty_board(tmp_path):
    assert "no runs" in Leaderboard(tmp_path / "lb.sqlite").markdown()


def test_a_store_that_is_not_a_leaderboard_is_named(tmp_path):
    import sqlite3

    from cj_envs.leaderboard import LeaderboardError

    garbage = tmp_path / "garbage.sqlite"
    garbage.write_bytes(b"\x00not sqlite" * 100)
    with pytest.raises(LeaderboardError, match=f"{garbage}.*not a valid leaderboard store"):
        Leaderboard(garbage).rows()
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as con:
        con.execute("CREATE TABLE songs (title TEXT)")
    with pytest.raises(LeaderboardError, match="without a 'runs' table"):
        Leaderboard(other).markdown()
    with sqlite3.connect(other) as con:  # someone else's file is not extended with our tables
        assert {r[0] for r in con.execute("SELECT name FROM sqlite_master")} == {"songs"}


def test_a_failed_write_keeps_the_row_beside_the_run_and_it_can_be_stored_later(tmp_path, monkeypatch):
    import json
    import sqlite3

    from cj_envs.leaderboard import LeaderboardError

    run_dir = tmp_path / "runs" / "r1"
    run_dir.mkdir(parents=True)
    lb = Leaderboard(tmp_path / "lb.sqlite")
    row = dict(env_id=ENV, agent="sac", algo="sac", train_seed=3, n_timesteps=1000, metrics={"rmse_delta_deg": 0.9},
               n_episodes=4, config={"hyperparams": {"tau": 0.02}}, model_path=str(run_dir / "model.zip"))

    def read_only(self, row, meta):
        raise sqlite3.OperationalError("attempt to write a readonly database")

    monkeypatch.setattr(Leaderboard, "_insert", read_only)
    with pytest.raises(LeaderboardError) as info:
        lb.add(**row)
    (kept,) = run_dir.glob("leaderboard_row__sac__*.json")
    msg = str(info.value)
    assert "\n" not in msg and str(lb.path) in msg and "readonly" in msg and str(kept) in msg
    blob = json.loads(kept.read_text())
    assert blob["store"] == str(lb.path) and blob["row"]["metrics"] == {"rmse_delta_deg": 0.9}
    monkeypatch.undo()

    rid = Leaderboard(tmp_path / "lb.sqlite").add_kept_row(kept)
    (stored,) = Leaderboard(tmp_path / "lb.sqlite").rows()
    assert stored["id"] == rid and stored["created_at"] == blob["meta"]["created_at"]
    assert {k: stored[k] for k in row} == row
    with pytest.raises(ValueError, match="not a leaderboard row"):
        lb.add_kept_row(tmp_path / "lb.sqlite")


def test_reading_creates_nothing_and_works_on_a_read_only_store(tmp_path):
    import os
    import stat

    missing = Leaderboard(tmp_path / "a" / "b" / "lb.sqlite")
    assert missing.rows() == [] and "no runs" in missing.markdown() and not missing.exists()
    assert list(tmp_path.iterdir()) == []  # no folder, no file
    lb = Leaderboard(tmp_path / "lb.sqlite")
    lb.add(env_id=ENV, agent="cascade", metrics={"rmse_delta_deg": 0.6}, n_episodes=10)
    before = (tmp_path / "lb.sqlite").read_bytes()
    os.chmod(tmp_path / "lb.sqlite", stat.S_IRUSR)
    try:
        assert [r["agent"] for r in Leaderboard(tmp_path / "lb.sqlite").rows()] == ["cascade"]
        assert "| cascade |" in Leaderboard(tmp_path / "lb.sqlite").markdown()
    finally:
        os.chmod(tmp_path / "lb.sqlite", stat.S_IRUSR | stat.S_IWUSR)
    assert (tmp_path / "lb.sqlite").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lb.sqlite"]  # no journal left behind
    empty = tmp_path / "empty.sqlite"
    empty.touch()  # a file no row was written to yet reads as an empty store and stays as it is
    assert Leaderboard(empty).rows() == [] and empty.read_bytes() == b""
