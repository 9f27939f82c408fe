"""Kaplan-Meier estimates, their median and the log-rank test, against statsmodels' survival
functions (a test dependency) and cases by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdnav_pz.experiment.survival import kaplan_meier, log_rank_p_value, median_time

survfunc = pytest.importorskip("statsmodels.duration.survfunc")


def test_kaplan_meier_by_hand():
    # times 1, 2, 2+, 3, 4+: S(1) = 4/5, S(2) = 4/5 * 3/4, S(3) = 3/5 * 1/2
    times, survival = kaplan_meier([1, 2, 2, 3, 4], [True, True, False, True, False])
    assert times.tolist() == [1, 2, 3]
    assert survival == pytest.approx([0.8, 0.6, 0.3])
    assert median_time([1, 2, 2, 3, 4], [True, True, False, True, False]) == 3
    # every learning censored: no event time, median beyond the budget
    assert kaplan_meier([1001, 1001], [False, False])[0].size == 0
    assert median_time([1001, 1001], [False, False]) == math.inf
    # exactly half reach it: S drops to 0.5 at the second event
    assert median_time([19, 40, 1001, 1001], [True, True, False, False]) == 40
    assert math.isnan(median_time([], []))


def test_bad_input_names_the_problem():
    with pytest.raises(ValueError, match="3 times and 2 event flags"):
        kaplan_meier([1, 2, 3], [True, False])
    with pytest.raises(ValueError, match="must be finite"):
        median_time([1, np.inf], [True, False])


def test_against_statsmodels_on_random_censored_samples():
    rng = np.random.default_rng(7)
    for _ in range(25):
        n = int(rng.integers(3, 40))
        times = rng.integers(1, 60, size=n).astype(float)
        observed = rng.random(n) < 0.7
        observed[0] = True
        ours_t, ours_s = kaplan_meier(times, observed)
        theirs = survfunc.SurvfuncRight(times, observed.astype(int))
        assert ours_t == pytest.approx(theirs.surv_times)
        assert ours_s == pytest.approx(theirs.surv_prob)
        group = rng.random(n) < 0.5
        group[:2] = [True, False]
        a, b = group, ~group
        _, p_theirs = survfunc.survdiff(times, observed.astype(int), group.astype(int))
        ours = log_rank_p_value(times[a], observed[a], times[b], observed[b])
        assert ours == pytest.approx(p_theirs, rel=1e-9)


def test_log_rank_without_events_is_nan_and_equal_groups_give_p_1():
    assert math.isnan(log_rank_p_value([5, 5], [False, False], [5], [False]))
    assert log_rank_p_value([1, 2, 3], [True] * 3, [1, 2, 3], [True] * 3) == pytest.approx(1.0)
