"""The evaluation leaderboard: one SQLite store of evaluated runs, printed as Markdown.

Every evaluation of an agent on an env (a classical controller, a trained SB3 policy, one
seed of a sweep) is one row: env ID, agent, algorithm, training seed and budget, training
randomization, evaluation domain, the metrics of :func:`cj_envs.evaluation.evaluate` (as
JSON), the resolved config, the model path, the git commit and the package version. Rows that
differ only by training seed form one *entry* (same agent, algorithm, budget, training
randomization, evaluation domain and configuration: hyperparameters and env kwargs, see
:func:`config_fingerprint`); an entry with several seeds is reported by the
interquartile mean over seeds with a 95 % stratified-bootstrap confidence interval (rliable's
recommendation, ECOSYSTEM.md), a single run by its value.

The default store is ``results/leaderboard.sqlite`` under the current directory, or the file
named by ``$CJ_ENVS_LEADERBOARD``; SQLite is embedded (no server) and takes concurrent
writers from several processes of a sweep. A store is created (with its folder) by the first row
written to it, never by reading: reading a store that does not exist finds no rows and leaves the
file system as it was (:meth:`Leaderboard.exists` tells the two apart), and an existing store is
read through a read-only connection. A store that cannot be used (not an SQLite file, not a
leaderboard, read-only) raises :class:`LeaderboardError` naming its path; a row whose write fails
is kept as JSON beside its run (or in the current directory) and can be stored later
(:meth:`Leaderboard.add_kept_row`, ``cj-envs leaderboard --add-row FILE``).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import socket
import sqlite3
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cj_envs._version import __version__

__all__ = ["Leaderboard", "LeaderboardError", "default_path", "bootstrap_ci"]

SCHEMA_VERSION = 1
_COLUMNS = (
    "id", "created_at", "env_id", "agent", "algo", "train_seed", "n_timesteps", "train_randomization",
    "eval_domain", "n_episodes", "metrics", "config", "model_path", "git_commit", "version", "host", "notes",
)


def default_path() -> Path:
    """``$CJ_ENVS_LEADERBOARD`` or ``results/leaderboard.sqlite`` under the current directory."""
    return Path(os.environ.get("CJ_ENVS_LEADERBOARD", "results/leaderboard.sqlite"))


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def bootstrap_ci(
    values: Sequence[float], *, reps: int = 2000, alpha: float = 0.05, seed: int = 0
) -> tuple[float, float, float]:
    """IQM of one entry's per-seed ``values`` and its (1 − alpha) percentile-bootstrap interval over
    runs: :func:`cj_envs.stats.stratified_bootstrap_ci` with one task (one stratum)."""
    from cj_envs.stats import stratified_bootstrap_ci

    return stratified_bootstrap_ci(np.asarray(values, dtype=float), reps=reps, alpha=alpha, seed=seed)


class LeaderboardError(RuntimeError):
    """The store cannot be read or written (not an SQLite file, not a leaderboard, read-only, …).
    The message is one line and names the store's path (and, for a failed write, where the row
    was kept)."""


#: the ``add`` arguments a kept row holds (see :meth:`Leaderboard.add`)
_ROW_KEYS = ("env_id", "agent", "algo", "train_seed", "n_timesteps", "train_randomization", "eval_domain",
             "n_episodes", "metrics", "config", "model_path", "notes")


class Leaderboard:
    """An SQLite file of evaluated runs. ``Leaderboard()`` names the default store; the file is
    checked on first use — and created, with its tables, by the first write (:meth:`add`) — so
    that a row computed before a write fails can still be kept."""

    def __init__(self, path: str | os.PathLike | None = None) -> None:
        self.path = Path(path) if path is not None else default_path()
        self._checked = False

    def exists(self) -> bool:
        """Whether the store's file exists (reading one that does not finds no rows)."""
        return self.path.is_file()

    def _connect(self, *, read_only: bool = False) -> sqlite3.Connection:
        if read_only:  # a reader never creates, extends or locks the file for writing
            con = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
        else:
            con = sqlite3.connect(self.path, timeout=30.0)
        con.row_factory = sqlite3.Row
        return con

    def _open(self) -> sqlite3.Connection:
        """A connection to a checked store for writing (created with its tables when the file is new or empty)."""
        if not self._checked:
            self._check_store()
            self._checked = True
        return self._connect()

    def _open_read(self) -> sqlite3.Connection | None:
        """A read-only connection to the checked store, or None when it has no file or no table yet."""
        if self.path.is_dir():
            raise LeaderboardError(f"{self.path} is a folder, not a leaderboard store")
        if not self.path.is_file():
            return None
        try:
            con = self._connect(read_only=True)
        except sqlite3.Error as exc:
            raise LeaderboardError(f"cannot read the leaderboard store {self.path}: {exc}") from exc
        try:
            tables = self._check_tables(con)
        except BaseException as exc:
            con.close()
            if isinstance(exc, sqlite3.OperationalError):
                raise LeaderboardError(f"cannot read the leaderboard store {self.path}: {exc}") from exc
            if isinstance(exc, (sqlite3.DatabaseError, ValueError)):  # "file is not a database", a malformed image
                raise LeaderboardError(f"{self.path} is not a valid leaderboard store: {exc}") from exc
            raise
        if "runs" not in tables:  # an empty file: a store no row was written to
            con.close()
            return None
        return con

    def _check_tables(self, con: sqlite3.Connection) -> set[str]:
        """The store's tables, after checking that they are a leaderboard's (no change is made)."""
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if tables and "runs" not in tables:
            raise LeaderboardError(
                f"{self.path} is not a valid leaderboard store: an SQLite file without a 'runs' table "
                f"(tables: {', '.join(sorted(tables))})"
            )
        if "runs" in tables:
            columns = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
            missing = sorted(set(_COLUMNS) - columns)
            if missing:
                raise LeaderboardError(
                    f"{self.path} is not a valid leaderboard store: its 'runs' table lacks {missing}")
        if "meta" in tables:
            row = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
            if row is not None and int(row[0]) > SCHEMA_VERSION:
                raise LeaderboardError(
                    f"{self.path} has leaderboard schema {row[0]}, newer than this cj_envs ({SCHEMA_VERSION}); "
                    "upgrade cj_envs"
                )
        return tables

    def _check_store(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self._connect() as con:
                tables = self._check_tables(con)
                if "runs" not in tables:
                    con.execute(
                        """CREATE TABLE IF NOT EXISTS runs (
                            id INTEGER PRIMARY KEY AUTOINCREMENT,
                            created_at TEXT NOT NULL, env_id TEXT NOT NULL, agent TEXT NOT NULL,
                            algo TEXT, train_seed INTEGER, n_timesteps INTEGER,
                            train_randomization TEXT NOT NULL, eval_domain TEXT NOT NULL,
                            n_episodes INTEGER NOT NULL, metrics TEXT NOT NULL, config TEXT,
                            model_path TEXT, git_commit TEXT, version TEXT, host TEXT, notes TEXT)"""
                    )
                if "meta" not in tables:
                    con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
                con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
        except sqlite3.OperationalError as exc:  # read-only, locked, a folder that cannot be created
            raise LeaderboardError(f"cannot use the leaderboard store {self.path}: {exc}") from exc
        except (sqlite3.DatabaseError, ValueError) as exc:  # "file is not a database", a malformed image
            raise LeaderboardError(f"{self.path} is not a valid leaderboard store: {exc}") from exc
        except OSError as exc:
            raise LeaderboardError(f"cannot use the leaderboard store {self.path}: {exc}") from exc

    # --- writing --------------------------------------------------------------------------
    def add(
        self,
        *,
        env_id: str,
        agent: str,
        metrics: Mapping[str, float],
        n_episodes: int,
        algo: str | None = None,
        train_seed: int | None = None,
        n_timesteps: int | None = None,
        train_randomization: str = "nominal",
        eval_domain: str = "nominal",
        config: Mapping[str, Any] | None = None,
        model_path: str | None = None,
        notes: str = "",
        keep_dir: str | os.PathLike | None = None,
    ) -> int:
        """Store one evaluated run; returns its row id.

        When the store cannot be written (a corrupt file, a read-only one), the row is not lost:
        it is written as JSON to ``keep_dir`` (default: the folder of ``model_path`` — a training
        run's directory — or else the current directory) and :class:`LeaderboardError` says where;
        :meth:`add_kept_row` (``cj-envs leaderboard --add-row FILE``) stores it later."""
        if not env_id or not agent:
            raise ValueError("env_id and agent must be non-empty")
        if n_episodes < 1:
            raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
        clean = {}
        for k, v in metrics.items():
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"metric {k!r} is not finite ({v}); refusing to store it")
            clean[str(k)] = v
        row = {
            "env_id": env_id, "agent": agent, "algo": algo, "train_seed": train_seed, "n_timesteps": n_timesteps,
            "train_randomization": train_randomization, "eval_domain": eval_domain, "n_episodes": int(n_episodes),
            "metrics": clean, "config": json.loads(json.dumps(dict(config or {}), sort_keys=True, default=str)),
            "model_path": model_path, "notes": notes,
        }
        meta = {"created_at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), "git_commit": _git_commit(),
                "version": __version__, "host": socket.gethostname()}
        try:
            return self._insert(row, meta)
        except (LeaderboardError, sqlite3.Error, OSError) as exc:
            if keep_dir is None:
                keep_dir = Path(model_path).parent if model_path and Path(model_path).parent.is_dir() else Path.cwd()
            kept = self._keep(row, meta, exc, Path(keep_dir))
            what = str(exc) if isinstance(exc, LeaderboardError) else (
                f"could not write to the leaderboard store {self.path}: {exc}")
            raise LeaderboardError(
                f"{what}; the row was kept in {kept} (store it later with "
                f"`cj-envs leaderboard --db <store> --add-row {kept}`)"
            ) from exc

    def _insert(self, row: Mapping[str, Any], meta: Mapping[str, Any]) -> int:
        values = {**row, **meta, "metrics": json.dumps(row["metrics"], sort_keys=True),
                  "config": json.dumps(row["config"], sort_keys=True, default=str)}
        with self._open() as con:
            cur = con.execute(
                f"INSERT INTO runs ({', '.join(_COLUMNS[1:])}) VALUES ({', '.join('?' * (len(_COLUMNS) - 1))})",
                tuple(values[c] for c in _COLUMNS[1:]),
            )
            return int(cur.lastrowid)

    def _keep(self, row: Mapping[str, Any], meta: Mapping[str, Any], exc: BaseException, keep_dir: Path) -> Path:
        stamp = meta["created_at"].replace(":", "").replace("-", "").replace("+0000", "Z")
        agent = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(row["agent"]))
        path = keep_dir / f"leaderboard_row__{agent}__{stamp}__{os.getpid()}.json"
        blob = {"store": str(self.path), "error": str(exc), "row": dict(row), "meta": dict(meta)}
        try:
            keep_dir.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(blob, indent=2, sort_keys=True, default=str) + "\n")
        except OSError as exc2:
            raise LeaderboardError(
                f"could not write to the leaderboard store {self.path} ({exc}), nor keep the row in {path} "
                f"({exc2}); the row: {json.dumps(dict(row), default=str)}"
            ) from exc
        return path

    def add_kept_row(self, path: str | os.PathLike) -> int:
        """Store a row that :meth:`add` kept in a JSON file when its store failed; returns its id."""
        path = Path(path)
        try:
            blob = json.loads(path.read_text())
            row, meta = blob["row"], blob["meta"]
            if set(row) != set(_ROW_KEYS) or not {"created_at", "git_commit", "version", "host"} <= set(meta):
                raise KeyError("the keys of a kept row")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path} is not a leaderboard row kept by cj_envs: {exc}") from exc
        try:
            return self._insert(row, {k: meta[k] for k in ("created_at", "git_commit", "version", "host")})
        except sqlite3.Error as exc:
            raise LeaderboardError(f"cannot write to the leaderboard store {self.path}: {exc}") from exc

    def add_result(self, result: Any, **meta: Any) -> int:
        """Store an :class:`cj_envs.evaluation.EvalResult` (its aggregated summary)."""
        summary = result.summary
        n = int(summary.pop("n_episodes"))
        meta.setdefault("agent", result.agent)
        return self.add(env_id=result.env_id, metrics=summary, n_episodes=n, **meta)

    # --- reading --------------------------------------------------------------------------
    def rows(self, env_id: str | None = None) -> list[dict[str, Any]]:
        """Every stored row (oldest first), metrics and config decoded."""
        q, args = "SELECT * FROM runs", ()
        if env_id is not None:
            q, args = q + " WHERE env_id = ?", (env_id,)
        con = self._open_read()
        if con is None:
            return []
        try:
            records = [dict(r) for r in con.execute(q + " ORDER BY id", args)]
        except sqlite3.Error as exc:
            raise LeaderboardError(f"cannot read the leaderboard store {self.path}: {exc}") from exc
        finally:
            con.close()
        out = []
        for d in records:
            try:
                d["metrics"] = json.loads(d["metrics"])
                d["config"] = json.loads(d["config"]) if d["config"] else {}
            except (TypeError, ValueError) as exc:
                raise LeaderboardError(f"{self.path}: row {d.get('id')} holds invalid JSON ({exc})") from exc
            out.append(d)
        return out

    def entries(self, env_id: str | None = None) -> list[dict[str, Any]]:
        """Rows grouped over training seeds: one entry per (env, agent, algo, budget,
        training randomization, evaluation domain, :func:`config_fingerprint`), with the per-seed
        metric lists.

        A seed recorded more than once (a re-evaluation, or a re-run of the same configuration)
        counts once, by its newest row: an entry's ``seeds`` are distinct."""
        fields = ("env_id", "agent", "algo", "n_timesteps", "train_randomization", "eval_domain")
        groups: dict[tuple, dict[Any, dict[str, Any]]] = {}
        for r in self.rows(env_id):  # ordered by id: a later row replaces an earlier one of its seed
            key = (*(r[f] for f in fields), config_fingerprint(r["config"]))
            groups.setdefault(key, {})[r["train_seed"]] = r
        out = []
        for key, by_seed in groups.items():
            rows = list(by_seed.values())
            g: dict[str, Any] = {
                **dict(zip(fields, key, strict=False)), "config_fingerprint": key[-1],
                "seeds": list(by_seed),
                "n_episodes": sum(r["n_episodes"] for r in rows), "metrics": {},
                "latest": max(r["created_at"] for r in rows),
                "wall_s": [r["config"].get("train_wall_s") for r in rows],
                "runs": rows,
            }
            for r in rows:
                for k, v in r["metrics"].items():
                    g["metrics"].setdefault(k, []).append(v)
            out.append(g)
        return out

    def tables(self, env_id: str | None = None, *, metrics: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """The leaderboard's content, one dict per env (sorted by ID): ``env_id``, ``primary``,
        ``higher_is_better``, ``columns`` (its metric columns), and ``entries`` ranked best first
        by the primary metric's IQM, each entry with its ``label`` (the agent, plus its config
        fingerprint where two entries would print alike) and ``wall_s`` (the per-seed training wall
        times recorded, s). What :meth:`markdown`, :meth:`csv` and :meth:`html` show."""
        entries = self.entries(env_id)
        out = []
        for env in sorted({e["env_id"] for e in entries}):
            rows = [e for e in entries if e["env_id"] == env]
            primary, higher, report = _primary_metric(env)
            cols = list(metrics) if metrics is not None else (list(report) or _default_columns(rows, primary))
            rows.sort(key=lambda e, p=primary, h=higher: _rank_value(e, p, h))
            # entries that would print alike but differ in configuration get its fingerprint
            alike: dict[tuple, set[str]] = {}
            for e in rows:
                alike.setdefault(_shown_key(e), set()).add(e["config_fingerprint"])
            for e in rows:
                e["label"] = e["agent"] + (f" (config {e['config_fingerprint']})"
                                           if len(alike[_shown_key(e)]) > 1 else "")
            out.append({"env_id": env, "primary": primary, "higher_is_better": higher, "columns": cols,
                        "entries": rows})
        return out

    def markdown(self, env_id: str | None = None, *, metrics: Iterable[str] | None = None) -> str:
        """The leaderboard as Markdown: one table per env, best first by the env's primary metric."""
        tables = self.tables(env_id, metrics=metrics)
        if not tables:
            return "_no runs recorded_" + (f" for {env_id}" if env_id else "") + "\n"
        out = []
        for t in tables:
            primary, higher, cols = t["primary"], t["higher_is_better"], t["columns"]
            out.append(f"### {t['env_id']}\n")
            out.append(f"ranked by `{primary}` ({'higher' if higher else 'lower'} is better); "
                       "several seeds: IQM [95 % bootstrap CI]\n")
            head = ["agent", "algo", "train rand.", "eval domain", "timesteps", "train wall", "seeds", "episodes",
                    *cols]
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "|".join("---" for _ in head) + "|")
            for e in t["entries"]:
                cells = [
                    e["label"], e["algo"] or "–", e["train_randomization"], e["eval_domain"],
                    _fmt_steps(e["n_timesteps"]), _fmt_wall(e["wall_s"]), str(len(e["seeds"])), str(e["n_episodes"]),
                ]
                for c in cols:
                    vals = e["metrics"].get(c)
                    cells.append(_fmt_metric(vals))
                out.append("| " + " | ".join(cells) + " |")
            out.append("")
        return "\n".join(out)

    def csv(self, env_id: str | None = None, *, metrics: Iterable[str] | None = None) -> str:
        """The leaderboard as CSV: one line per entry (ranked as in :meth:`markdown`), each metric
        column as its IQM over seeds with ``<metric>_lo`` / ``<metric>_hi`` (the 95 % bootstrap
        interval; equal to the value for one seed, empty where the entry lacks the metric)."""
        import csv as _csv
        import io

        tables = self.tables(env_id, metrics=metrics)
        cols: list[str] = []
        for t in tables:
            cols += [c for c in t["columns"] if c not in cols]
        buf = io.StringIO()
        w = _csv.writer(buf, lineterminator="\n")
        w.writerow(["env_id", "rank", "agent", "algo", "train_randomization", "eval_domain", "n_timesteps",
                    "train_wall_s", "seeds", "n_episodes", "config_fingerprint", "primary_metric",
                    *[f"{c}{s}" for c in cols for s in ("", "_lo", "_hi")]])
        for t in tables:
            for rank, e in enumerate(t["entries"], 1):
                wall = [w for w in e["wall_s"] if w is not None]
                cells = [t["env_id"], rank, e["label"], e["algo"] or "", e["train_randomization"], e["eval_domain"],
                         "" if e["n_timesteps"] is None else e["n_timesteps"],
                         f"{float(np.median(wall)):.1f}" if wall else "", len(e["seeds"]), e["n_episodes"],
                         e["config_fingerprint"], t["primary"]]
                for c in cols:
                    vals = e["metrics"].get(c)
                    cells += [f"{v:.6g}" for v in bootstrap_ci(vals)] if vals else ["", "", ""]
                w.writerow(cells)
        return buf.getvalue()

    def html(self, out_dir: str | os.PathLike, env_id: str | None = None, *, title: str = "cj_envs leaderboard",
             intro: str = "") -> Path:
        """Write a static HTML page (``<out_dir>/index.html``) with its PNG figures; returns its path.
        See :mod:`cj_envs.leaderboard_html`."""
        from cj_envs.leaderboard_html import write_html

        return write_html(self, Path(out_dir), env_id=env_id, title=title, intro=intro)


_VOLATILE_CONFIG_KEYS = {"algo", "env_id", "seed", "n_timesteps", "conf_file", "cj_envs_version", "created",
                         "save_freq", "sweep_job", "train_wall_s"}


def config_fingerprint(config: Mapping[str, Any] | None) -> str:
    """A short hash of what makes two runs the same configuration.

    The stored config minus what differs between runs of one configuration or is a column of its
    own (seed, budget, creation time, version, the config file's path, the checkpoint spacing) and
    minus the env kwargs ``randomization`` (a column) and ``params`` (an evaluation-domain override).
    """
    cfg = {k: v for k, v in dict(config or {}).items() if k not in _VOLATILE_CONFIG_KEYS}
    if isinstance(cfg.get("env_kwargs"), Mapping):
        cfg["env_kwargs"] = {k: v for k, v in cfg["env_kwargs"].items() if k not in ("randomization", "params")}
        if not cfg["env_kwargs"]:
            del cfg["env_kwargs"]
    blob = json.dumps(cfg, sort_keys=True, default=str)
    return hashlib.sha1(blob.encode()).hexdigest()[:6]


def _shown_key(e: dict[str, Any]) -> tuple:
    return (e["agent"], e["algo"], e["n_timesteps"], e["train_randomization"], e["eval_domain"])


def _rank_value(entry: dict[str, Any], primary: str, higher: bool) -> float:
    vals = entry["metrics"].get(primary)
    if not vals:
        return math.inf
    from cj_envs.stats import iqm

    v = iqm(vals)
    return -v if higher else v


def _fmt_steps(n: int | None) -> str:
    if n is None:
        return "–"
    return f"{n / 1e6:.2g}M" if n >= 1e6 else (f"{n / 1e3:.3g}k" if n >= 1e3 else str(n))


def _fmt_wall(walls: Sequence[float | None]) -> str:
    """The median training wall time of an entry's seeds (min or h), "–" when none was recorded."""
    known = [float(w) for w in walls if w is not None and math.isfinite(float(w))]
    if not known:
        return "–"
    w = float(np.median(known))
    return f"{w / 3600:.2g} h" if w >= 3600 else f"{w / 60:.2g} min"


def _fmt_metric(vals: Sequence[float] | None) -> str:
    if not vals:
        return "–"
    if len(vals) == 1:
        return f"{vals[0]:.4g}"
    point, lo, hi = bootstrap_ci(vals)
    return f"{point:.4g} [{lo:.3g}, {hi:.3g}]"


def _primary_metric(env_id: str) -> tuple[str, bool, tuple[str, ...]]:
    try:
        from cj_envs.evaluation import _protocol_of

        p = _protocol_of(env_id)
        return p.primary_metric, p.higher_is_better, p.report_metrics
    except Exception:  # an env no longer registered keeps its rows; rank them by return
        return "return", True, ()


def _default_columns(rows: Sequence[dict[str, Any]], primary: str) -> list[str]:
    """The primary metric, then the other per-episode means (not their medians/IQMs), then return."""
    keys: list[str] = []
    for e in rows:
        for k in e["metrics"]:
            if k not in keys and not k.endswith(("_median", "_iqm")) and k not in ("length",):
                keys.append(k)
    ordered = [primary] if primary in keys else []
    ordered += sorted(k for k in keys if k not in (primary, "return"))
    if "return" in keys and primary != "return":
        ordered.append("return")
    return ordered
