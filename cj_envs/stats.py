"""Aggregate statistics over training runs, following rliable's protocol (Agarwal et al. 2021,
"Deep Reinforcement Learning at the Edge of the Statistical Precipice").

A *score matrix* holds one score per run (training seed, rows) and task (columns); a single env
is a one-column matrix. NaN marks a run a task lacks (tasks may have different numbers of runs).

* :func:`iqm` — the interquartile mean: the mean of the middle 50 % of the scores, after
  dropping ``floor(n/4)`` from each end (``scipy.stats.trim_mean(x, 0.25)``, rliable's IQM).
* :func:`stratified_bootstrap_ci` — a percentile-bootstrap interval of any aggregate: each
  replicate resamples, with replacement, the runs of every task separately (the strata), keeping
  each task's number of runs, and recomputes the aggregate over all the scores; the interval is the
  (α/2, 1 − α/2) quantiles of the replicates (rliable's ``get_interval_estimates``, method
  ``percentile``, 2000 replicates by default).
* :func:`performance_profile` — for each threshold τ, the fraction of runs whose score beats τ
  (``> τ``, or ``< τ`` for a metric where lower is better), averaged over tasks, with
  stratified-bootstrap intervals per τ (rliable's ``score_distributions``).
* :func:`probability_of_improvement` — P(X > Y): the chance that a run of algorithm X beats a run
  of Y on a task (the Mann–Whitney U statistic over all run pairs, a tie counting ½), averaged over
  tasks, with an interval from resampling the runs of X and of Y within each task.

These are pure numpy; every random draw comes from ``numpy.random.default_rng(seed)``, so a
result is reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "iqm",
    "score_matrix",
    "stratified_bootstrap_ci",
    "performance_profile",
    "probability_of_improvement",
]


def iqm(values: Any) -> float:
    """Interquartile mean of the finite values (all of a score matrix's entries together); NaN when none."""
    x = np.sort(np.asarray(values, dtype=float).ravel())
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return math.nan
    cut = n // 4  # = floor(0.25 n): what scipy's trim_mean(x, 0.25) drops from each end
    return float(np.mean(x[cut:n - cut]))


def score_matrix(columns: Sequence[Sequence[float]]) -> np.ndarray:
    """A (runs × tasks) matrix from per-task score lists of any lengths (short columns padded with NaN)."""
    cols = [np.asarray(c, dtype=float).ravel() for c in columns]
    if not cols or any(c.size == 0 for c in cols):
        raise ValueError("score_matrix needs at least one task, each with at least one run")
    out = np.full((max(c.size for c in cols), len(cols)), np.nan)
    for j, c in enumerate(cols):
        out[: c.size, j] = c
    return out


def _as_matrix(scores: Any) -> np.ndarray:
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"scores must be a (runs,) or (runs, tasks) array with entries, got shape {x.shape}")
    if not np.all(np.isfinite(x).any(axis=0)):
        raise ValueError("every task (column) of the scores needs at least one finite run")
    return x


def _check(reps: int, alpha: float) -> None:
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ValueError(f"reps must be an int >= 1, got {reps!r}")
    if not (0.0 < float(alpha) < 1.0):
        raise ValueError(f"alpha must lie in (0, 1), got {alpha!r}")


def _resample(x: np.ndarray, rng: np.random.Generator, reps: int) -> np.ndarray:
    """(reps, runs, tasks) replicates: each task's finite runs drawn with replacement, as many as it has."""
    out = np.full((reps, *x.shape), np.nan)
    for j in range(x.shape[1]):
        col = x[np.isfinite(x[:, j]), j]
        idx = rng.integers(0, col.size, size=(reps, col.size))
        out[:, : col.size, j] = col[idx]
    return out


def stratified_bootstrap_ci(
    scores: Any,
    func: Callable[[np.ndarray], float] = iqm,
    *,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``(func(scores), low, high)``: the aggregate and its (1 − alpha) stratified percentile-bootstrap
    interval. ``scores``: (runs,) or (runs, tasks), NaN for a missing run; ``func`` takes such a
    matrix (default :func:`iqm`). One run per task gives the point as both bounds."""
    _check(reps, alpha)
    x = _as_matrix(scores)
    point = float(func(x))
    if np.isfinite(x).sum(axis=0).max() < 2:
        return point, point, point
    reps_x = _resample(x, np.random.default_rng(seed), int(reps))
    if func is iqm and np.isfinite(x).all():  # the same numbers, sorted and trimmed for all replicates at once
        flat = np.sort(reps_x.reshape(int(reps), -1), axis=1)
        cut = flat.shape[1] // 4
        stats = flat[:, cut:flat.shape[1] - cut].mean(axis=1)
    else:
        stats = np.array([func(r) for r in reps_x], dtype=float)
    lo, hi = np.quantile(stats, [alpha / 2, 1 - alpha / 2])
    return point, float(lo), float(hi)


def _fraction_beating(x: np.ndarray, taus: np.ndarray, higher: bool) -> np.ndarray:
    """Mean over tasks of the fraction of a task's runs beating each τ."""
    fin = np.isfinite(x)
    with np.errstate(invalid="ignore"):
        beats = (x[None] > taus[:, None, None]) if higher else (x[None] < taus[:, None, None])
    per_task = (beats & fin[None]).sum(axis=1) / fin.sum(axis=0)[None]
    return per_task.mean(axis=1)


def performance_profile(
    scores: Any,
    taus: Sequence[float],
    *,
    higher_is_better: bool = True,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(profile, low, high)`` at each τ of ``taus``: the fraction of runs scoring ``> τ``
    (``< τ`` when lower is better), averaged over tasks, and its stratified-bootstrap interval."""
    _check(reps, alpha)
    x = _as_matrix(scores)
    t = np.asarray(taus, dtype=float).ravel()
    if t.size == 0 or not np.all(np.isfinite(t)):
        raise ValueError("taus must be a non-empty sequence of finite thresholds")
    point = _fraction_beating(x, t, higher_is_better)
    if np.isfinite(x).sum(axis=0).max() < 2:
        return point, point.copy(), point.copy()
    reps_x = _resample(x, np.random.default_rng(seed), int(reps))
    stats = np.stack([_fraction_beating(r, t, higher_is_better) for r in reps_x])
    lo, hi = np.quantile(stats, [alpha / 2, 1 - alpha / 2], axis=0)
    return point, lo, hi


def _poi(x: np.ndarray, y: np.ndarray, higher: bool) -> float:
    per_task = []
    for j in range(x.shape[1]):
        a, b = x[np.isfinite(x[:, j]), j], y[np.isfinite(y[:, j]), j]
        if not higher:
            a, b = -a, -b
        wins = (a[:, None] > b[None]).mean() + 0.5 * (a[:, None] == b[None]).mean()
        per_task.append(wins)
    return float(np.mean(per_task))


def probability_of_improvement(
    x: Any,
    y: Any,
    *,
    higher_is_better: bool = True,
    reps: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``(P(X > Y), low, high)``: the probability that a run of X beats a run of Y on a task
    (better: higher, or lower when ``higher_is_better`` is False; a tie counts ½), averaged over
    tasks, with a stratified-bootstrap interval (X's and Y's runs resampled within each task).
    ``x`` and ``y``: (runs,) or (runs, tasks) with the same tasks; their run counts may differ."""
    _check(reps, alpha)
    a, b = _as_matrix(x), _as_matrix(y)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y must score the same tasks: {a.shape[1]} vs {b.shape[1]} columns")
    point = _poi(a, b, higher_is_better)
    if max(np.isfinite(a).sum(axis=0).max(), np.isfinite(b).sum(axis=0).max()) < 2:
        return point, point, point
    rng = np.random.default_rng(seed)
    ra, rb = _resample(a, rng, int(reps)), _resample(b, rng, int(reps))
    stats = np.array([_poi(ra[i], rb[i], higher_is_better) for i in range(int(reps))])
    lo, hi = np.quantile(stats, [alpha / 2, 1 - alpha / 2])
    return point, float(lo), float(hi)
