"""rliable-style statistics (cj_envs.stats) against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cj_envs.evaluation import iqm as evaluation_iqm
from cj_envs.stats import (
    iqm,
    performance_profile,
    probability_of_improvement,
    score_matrix,
    stratified_bootstrap_ci,
)


def test_iqm_by_hand():
    assert iqm([1, 2, 3, 4]) == 2.5  # drop 1 and 4
    assert iqm([5, 1, 3]) == 3.0  # n = 3: floor(3/4) = 0 dropped, the mean
    assert iqm([10, 0, 1, 2, 3, 4, 5, -7]) == 2.5  # sorted -7 0 1 2 3 4 5 10: mean of 1..4
    assert iqm(list(range(10))) == pytest.approx((2 + 3 + 4 + 5 + 6 + 7) / 6)  # drops 2 each end
    assert iqm([[1, 2], [3, np.nan]]) == 2.0  # a matrix: all its finite scores; 1 2 3 -> mean
    assert math.isnan(iqm([]))
    for n in range(1, 13):  # the leaderboard's per-episode IQM is the same estimator
        x = np.random.default_rng(n).normal(size=n)
        assert iqm(x) == pytest.approx(evaluation_iqm(x))


def test_bootstrap_interval_matches_the_enumerated_distribution():
    # runs [0, 0, 1]: a replicate's mean (= IQM for 3 runs) is k/3, k ~ Binomial(3, 1/3):
    # P = 8/27, 12/27, 6/27, 1/27; the 5 % quantile is 0 and the 95 % one 2/3 (cumulative 26/27 > 0.95)
    point, lo, hi = stratified_bootstrap_ci([0.0, 0.0, 1.0], reps=20_000, alpha=0.1, seed=1)
    assert point == pytest.approx(1 / 3)
    assert lo == 0.0 and hi == pytest.approx(2 / 3)
    # 95 %: the 97.5 % quantile needs k = 3 (cumulative to 2/3 is 26/27 = 0.963 < 0.975)
    assert stratified_bootstrap_ci([0.0, 0.0, 1.0], reps=20_000, seed=1)[1:] == (0.0, 1.0)
    # one run: no interval to draw
    assert stratified_bootstrap_ci([0.7]) == (0.7, 0.7, 0.7)


def test_bootstrap_is_stratified_by_task():
    # task A's runs all 0, task B's all 1: every stratified replicate keeps 2 of each, so the IQM
    # of the 4 scores is always 0.5; an unstratified resample of the 4 would vary
    scores = score_matrix([[0.0, 0.0], [1.0, 1.0]])
    assert scores.shape == (2, 2)
    assert stratified_bootstrap_ci(scores, func=lambda m: float(np.nanmean(m)), reps=500) == (0.5, 0.5, 0.5)
    # unequal run counts are padded with NaN and resampled within their own column only
    padded = score_matrix([[0.0, 0.0, 0.0], [1.0]])
    assert np.isnan(padded[1:, 1]).all()
    assert stratified_bootstrap_ci(padded, func=lambda m: float(np.nanmax(m)), reps=200)[1:] == (1.0, 1.0)


def test_performance_profile_by_hand():
    prof, lo, hi = performance_profile([0.2, 0.5, 0.9], [0.0, 0.5, 0.9], reps=4000, alpha=0.1)
    assert prof.tolist() == pytest.approx([1.0, 1 / 3, 0.0])  # strictly above tau, as rliable
    # at tau 0.5 the replicate fraction is k/3 with k ~ Binomial(3, 1/3): 90 % interval [0, 2/3]
    assert lo[1] == 0.0 and hi[1] == pytest.approx(2 / 3)
    assert lo[0] == hi[0] == 1.0
    errors, _, _ = performance_profile([1.0, 3.0], [2.0], higher_is_better=False)
    assert errors.tolist() == [0.5]  # lower is better: the fraction below tau
    two_tasks, _, _ = performance_profile(score_matrix([[1.0, 0.0], [1.0, 1.0, 1.0, 0.0]]), [0.5])
    assert two_tasks.tolist() == pytest.approx([(1 / 2 + 3 / 4) / 2])  # mean over tasks of per-task fractions


def test_probability_of_improvement_by_hand():
    # X = 3 4 5, Y = 1 2 4: of 9 pairs X wins 7 (3>1 3>2 4>1 4>2 5>1 5>2 5>4), ties 1 (4=4)
    p, lo, hi = probability_of_improvement([3, 4, 5], [1, 2, 4], reps=500)
    assert p == pytest.approx(7.5 / 9)
    assert 0.0 <= lo <= p <= hi <= 1.0
    assert probability_of_improvement([1, 2, 4], [3, 4, 5], reps=10)[0] == pytest.approx(1.5 / 9)
    # lower is better (an error in mm): X's errors 1 2 beat Y's 3 4 in every pair
    assert probability_of_improvement([1, 2], [3, 4], higher_is_better=False, reps=200) == (1.0, 1.0, 1.0)
    # two tasks: the mean of the per-task probabilities (1 on the first, 0 on the second)
    p2 = probability_of_improvement(score_matrix([[2, 2], [0, 0]]), score_matrix([[1, 1], [1, 1]]), reps=10)[0]
    assert p2 == 0.5


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="reps"):
        stratified_bootstrap_ci([1, 2], reps=0)
    with pytest.raises(ValueError, match="alpha"):
        stratified_bootstrap_ci([1, 2], alpha=1.5)
    with pytest.raises(ValueError, match="finite run"):
        stratified_bootstrap_ci([[1.0, np.nan], [2.0, np.nan]])
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(np.ones((2, 2)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="taus"):
        performance_profile([1, 2], [])
    with pytest.raises(ValueError, match="at least one"):
        score_matrix([[1.0], []])


def test_the_vectorized_iqm_bootstrap_equals_the_general_one():
    x = np.random.default_rng(3).normal(size=(7, 2))
    fast = stratified_bootstrap_ci(x, reps=300, seed=5)
    slow = stratified_bootstrap_ci(x, func=lambda m: iqm(m), reps=300, seed=5)
    assert fast == pytest.approx(slow, abs=1e-12)
