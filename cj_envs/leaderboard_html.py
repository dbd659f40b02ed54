"""The leaderboard as a static HTML page with matplotlib figures (``cj-envs leaderboard --format html``).

:func:`write_html` writes ``index.html`` and its PNGs into one folder (no script, no external
resource: the folder can be opened from disk or served as it is). One section per env:

* the table of :meth:`cj_envs.leaderboard.Leaderboard.markdown` (IQM over seeds [95 % stratified
  bootstrap interval]);
* a bar chart per metric column: each entry's IQM with its interval as an error bar (a single
  seed has none), on a log axis when the values span more than three decades;
* the learning curves of the RL entries, from their runs' ``evaluations.jsonl`` (written by
  ``train(eval_freq=...)``; the run folder is the one beside the row's ``model_path``): the primary
  metric against env steps, each seed thin and the IQM over seeds bold;
* where at least two entries have three or more seeds each: the performance profile of the
  primary metric (fraction of runs beating τ, with intervals) and the probability of improvement
  of the best such entry over each other one (:mod:`cj_envs.stats`).
"""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_html", "learning_curve"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2em auto;max-width:1250px;color:#222;padding:0 1em}
h1{font-size:1.6em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;font-size:.82em;margin:.6em 0} td,th{border:1px solid #ddd;padding:.25em .5em}
th{background:#f3f3f3} td.num{text-align:right;font-variant-numeric:tabular-nums}
.figs{display:flex;flex-wrap:wrap;gap:.8em} .figs img{max-width:600px;border:1px solid #eee}
nav a{margin-right:.8em} .note{color:#555;font-size:.9em}
"""


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _cell(vals: list[float] | None) -> str:
    from cj_envs.leaderboard import _fmt_metric

    return _fmt_metric(vals)


def _entry_name(e: dict[str, Any]) -> str:
    from cj_envs.leaderboard import _fmt_steps

    parts = [e["label"]]
    if e["algo"] and e["algo"] != e["agent"]:
        parts.append(e["algo"])
    if e["n_timesteps"] is not None:
        parts.append(_fmt_steps(e["n_timesteps"]))
    if e["train_randomization"] != "nominal":
        parts.append(f"train {e['train_randomization']}")
    if e["eval_domain"] != "nominal":
        parts.append(f"eval {e['eval_domain']}")
    if len(e["seeds"]) > 1:
        parts.append(f"{len(e['seeds'])} seeds")
    return " · ".join(parts)


def _bar_chart(entries: list[dict[str, Any]], metric: str, title: str, path: Path) -> bool:
    """A horizontal bar per entry with the metric (IQM and interval); False when no entry has it."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from cj_envs.leaderboard import bootstrap_ci

    rows = [(e, bootstrap_ci(e["metrics"][metric])) for e in entries if e["metrics"].get(metric)]
    if not rows:
        return False
    names = [_entry_name(e) for e, _ in rows]
    point = np.array([p for _, (p, _, _) in rows])
    lo = np.array([p - low for _, (p, low, _) in rows])
    hi = np.array([high - p for _, (p, _, high) in rows])
    fig, ax = plt.subplots(figsize=(7.5, 0.9 + 0.32 * len(rows)), dpi=90)
    y = np.arange(len(rows))
    colors = ["#4c72b0" if e["algo"] else "#dd8452" for e, _ in rows]
    positive = point[np.isfinite(point)]
    log = positive.size > 1 and np.all(positive > 0) and positive.max() / positive.min() > 1e3
    left = positive.min() / 3 if log else None
    ax.barh(y, point - (left or 0), left=left or 0, color=colors, height=0.7)
    several = np.array([len(e["metrics"][metric]) > 1 for e, _ in rows])  # one seed: no interval to draw
    if several.any():
        ax.errorbar(point[several], y[several], xerr=np.vstack([lo, hi])[:, several], fmt="none", ecolor="#222",
                    capsize=3, lw=1)
    if log:
        ax.set_xscale("log")
    ax.set_yticks(y, names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(metric + (" (log scale)" if log else ""), fontsize=8)
    ax.set_title(title, fontsize=9)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def learning_curve(row: dict[str, Any], metric: str, base: Path | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(env steps, metric) of a row's run from its ``evaluations.jsonl``, or None when it has none.
    ``base`` resolves a relative ``model_path`` (default: the current directory)."""
    from cj_envs.training import read_evaluations

    if not row.get("model_path"):
        return None
    model = Path(row["model_path"])
    if not model.is_absolute() and base is not None:
        model = base / model
    run_dir = model.parent if model.parent.name != "checkpoints" else model.parent.parent
    points = [p for p in read_evaluations(run_dir) if isinstance(p.get(metric), (int, float))]
    if not points:
        return None
    return np.array([p["num_timesteps"] for p in points], float), np.array([p[metric] for p in points], float)


def _curves_chart(entries: list[dict[str, Any]], metric: str, title: str, path: Path, base: Path | None) -> bool:
    import matplotlib.pyplot as plt

    from cj_envs.stats import iqm

    curves = []
    for e in entries:
        per_seed = [c for c in (learning_curve(r, metric, base) for r in e["runs"]) if c is not None]
        if per_seed:
            curves.append((e, per_seed))
    if not curves:
        return False
    fig, ax = plt.subplots(figsize=(7.5, 4.0), dpi=90)
    for i, (e, per_seed) in enumerate(curves):
        color = f"C{i % 10}"
        for x, y in per_seed:
            ax.plot(x, y, color=color, alpha=0.35, lw=0.8)
        steps = sorted(set.intersection(*(set(x.tolist()) for x, _ in per_seed)))
        if steps:
            mid = [iqm([y[list(x).index(s)] for x, y in per_seed]) for s in steps]
            ax.plot(steps, mid, color=color, lw=2, label=f"{_entry_name(e)} (IQM)")
    ax.set_xlabel("env steps", fontsize=8)
    ax.set_ylabel(metric, fontsize=8)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def _profile_chart(entries: list[dict[str, Any]], metric: str, higher: bool, title: str, path: Path) -> None:
    import matplotlib.pyplot as plt

    from cj_envs.stats import performance_profile

    allv = np.concatenate([np.asarray(e["metrics"][metric], float) for e in entries])
    lo_v, hi_v = float(np.min(allv)), float(np.max(allv))
    span = hi_v - lo_v or max(abs(hi_v), 1.0)
    taus = np.linspace(lo_v - 0.05 * span, hi_v + 0.05 * span, 60)
    fig, ax = plt.subplots(figsize=(7.5, 3.6), dpi=90)
    for i, e in enumerate(entries):
        prof, lo, hi = performance_profile(e["metrics"][metric], taus, higher_is_better=higher, reps=1000)
        ax.plot(taus, prof, color=f"C{i % 10}", label=_entry_name(e))
        ax.fill_between(taus, lo, hi, color=f"C{i % 10}", alpha=0.2)
    ax.set_xlabel(f"τ ({metric})", fontsize=8)
    ax.set_ylabel(f"fraction of runs with {metric} {'>' if higher else '<'} τ", fontsize=8)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_html(lb: Any, out_dir: Path, *, env_id: str | None = None, title: str = "cj_envs leaderboard",
               intro: str = "", base: Path | None = None) -> Path:
    """Write ``out_dir/index.html`` and its PNGs for the store ``lb``; returns the page's path.
    ``base`` resolves the rows' relative model paths (default: the current directory)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from cj_envs.stats import probability_of_improvement

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tables = lb.tables(env_id)
    esc = html.escape
    parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{esc(title)}</title>"
             f"<style>{_CSS}</style></head><body><h1>{esc(title)}</h1>"]
    if intro:
        parts.append(f"<p class='note'>{esc(intro)}</p>")
    if not tables:
        parts.append("<p>No runs recorded.</p></body></html>")
    else:
        parts.append("<nav>" + "".join(f"<a href='#{_slug(t['env_id'])}'>{esc(t['env_id'].split('/')[-1])}</a>"
                                        for t in tables) + "</nav>")
    for t in tables:
        env, slug, primary, higher = t["env_id"], _slug(t["env_id"]), t["primary"], t["higher_is_better"]
        entries = t["entries"]
        parts.append(f"<section id='{slug}'><h2>{esc(env)}</h2>")
        parts.append(f"<p class='note'>Ranked by <code>{esc(primary)}</code> ({'higher' if higher else 'lower'} is "
                     "better). Several seeds: IQM over seeds [95 % stratified-bootstrap interval]. Orange: classical "
                     "or random agents; blue: trained policies.</p>")
        from cj_envs.leaderboard import _fmt_steps, _fmt_wall

        head = ["agent", "algo", "train rand.", "eval domain", "timesteps", "train wall", "seeds", "episodes",
                *t["columns"]]
        parts.append("<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>")
        for e in entries:
            cells = [e["label"], e["algo"] or "–", e["train_randomization"], e["eval_domain"],
                     _fmt_steps(e["n_timesteps"]), _fmt_wall(e["wall_s"]), str(len(e["seeds"])), str(e["n_episodes"])]
            nums = [_cell(e["metrics"].get(c)) for c in t["columns"]]
            parts.append("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in cells)
                         + "".join(f"<td class='num'>{esc(c)}</td>" for c in nums) + "</tr>")
        parts.append("</table><div class='figs'>")
        for metric in t["columns"]:
            name = f"{slug}__{_slug(metric)}.png"
            if _bar_chart(entries, metric, f"{env.split('/')[-1]}: {metric}", out_dir / name):
                parts.append(f"<img src='{name}' alt='{esc(env)} {esc(metric)} by agent'>")
        name = f"{slug}__curves.png"
        if _curves_chart([e for e in entries if e["algo"]], primary, f"{env.split('/')[-1]}: learning curves "
                         f"({primary}, evaluations during training)", out_dir / name, base):
            parts.append(f"<img src='{name}' alt='{esc(env)} learning curves'>")
        many = [e for e in entries if len(e["seeds"]) >= 3 and e["metrics"].get(primary)
                and len(e["metrics"][primary]) >= 3]
        poi_rows = []
        if len(many) >= 2:
            name = f"{slug}__profile.png"
            _profile_chart(many, primary, higher, f"{env.split('/')[-1]}: performance profiles (entries with >= 3 "
                           "seeds)", out_dir / name)
            parts.append(f"<img src='{name}' alt='{esc(env)} performance profiles'>")
            best = many[0]
            for other in many[1:]:
                p, lo, hi = probability_of_improvement(best["metrics"][primary], other["metrics"][primary],
                                                       higher_is_better=higher, reps=1000)
                poi_rows.append((other, p, lo, hi))
        parts.append("</div>")
        if poi_rows:
            parts.append(f"<p>Probability of improvement of <b>{esc(_entry_name(many[0]))}</b> over the other entries "
                         f"with at least 3 seeds ({esc(primary)}; a tie counts ½):</p><table><tr><th>over</th>"
                         "<th>P(better)</th><th>95 % interval</th></tr>")
            for other, p, lo, hi in poi_rows:
                parts.append(f"<tr><td>{esc(_entry_name(other))}</td><td class='num'>{_fmt(p)}</td>"
                             f"<td class='num'>[{_fmt(lo)}, {_fmt(hi)}]</td></tr>")
            parts.append("</table>")
        parts.append("</section>")
    if tables:
        parts.append("</body></html>")
    page = out_dir / "index.html"
    page.write_text("\n".join(parts))
    return page

