"""Time-to-criterion with censoring: Kaplan-Meier curves, their median, and the log-rank test.

A learning's time to a criterion (e.g. the first training episode whose running mean of the
total reward reaches a threshold) is *censored* when the learning ends before it gets there:
all that is known is that its time exceeds the budget. Leaving such learnings out of a mean
(survivorship) favours methods that rarely succeed; these estimators keep them.

* :func:`kaplan_meier`: the product-limit estimate of ``S(t) = P(T > t)``;
* :func:`median_time`: the smallest event time where ``S`` drops to 0.5 or below (``inf``
  when it never does: more than half the learnings are censored before that);
* :func:`log_rank_p_value`: the two-sided p-value of the log-rank test that two groups have
  the same hazard (chi-square with one degree of freedom; ``NaN`` when no event happens).

Pure functions of arrays; no random draw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _times_and_events(
    times: Sequence[float], observed: Sequence[bool]
) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(times, dtype=float).reshape(-1)
    e = np.asarray(observed, dtype=bool).reshape(-1)
    if t.shape != e.shape:
        raise ValueError(f"{len(t)} times and {len(e)} event flags; they must pair up")
    if not np.isfinite(t).all():
        raise ValueError("times must be finite numbers (a censored time is the budget)")
    return t, e


def kaplan_meier(times: Sequence[float], observed: Sequence[bool]) -> tuple[np.ndarray, np.ndarray]:
    """The Kaplan-Meier estimate of the survival function.

    Args:
        times: ``(n,)`` the event time of each subject, or its censoring time.
        observed: ``(n,)`` True where the event happened at ``times[i]``, False where the
            subject was censored then (a censored subject counts as at risk at its own time).

    Returns:
        ``(event_times, survival)``: the distinct event times, ascending, and ``S(t)`` just
        after each, ``(k,)`` each (empty without events).
    """
    t, e = _times_and_events(times, observed)
    event_times = np.unique(t[e])
    survival = np.empty(len(event_times))
    s = 1.0
    for index, time in enumerate(event_times):
        at_risk = int(np.sum(t >= time))
        events = int(np.sum((t == time) & e))
        s *= 1.0 - events / at_risk
        survival[index] = s
    return event_times, survival


def median_time(times: Sequence[float], observed: Sequence[bool]) -> float:
    """The Kaplan-Meier median: the first event time where ``S(t) <= 0.5``; ``inf`` if the
    estimate never drops that low (NaN without subjects)."""
    t, _ = _times_and_events(times, observed)
    if not len(t):
        return float("nan")
    event_times, survival = kaplan_meier(times, observed)
    below = np.flatnonzero(survival <= 0.5 + 1e-12)
    return float(event_times[below[0]]) if len(below) else float("inf")


def log_rank_p_value(
    times_a: Sequence[float],
    observed_a: Sequence[bool],
    times_b: Sequence[float],
    observed_b: Sequence[bool],
) -> float:
    """Two-sided p-value of the log-rank test of equal hazards in groups ``a`` and ``b``.

    At each distinct event time, with ``n`` subjects at risk (``n_a`` of them in ``a``) and
    ``d`` events, ``a``'s expected events are ``d n_a / n`` with hypergeometric variance
    ``d (n_a / n)(1 - n_a / n)(n - d) / (n - 1)``; the statistic ``(O_a - E_a)^2 / V`` is
    chi-square with one degree of freedom under the null, so ``p = erfc(sqrt(chi2 / 2))``.
    NaN when the variance is 0 (no event, or every subject in one group).
    """
    ta, ea = _times_and_events(times_a, observed_a)
    tb, eb = _times_and_events(times_b, observed_b)
    times = np.concatenate([ta, tb])
    events = np.concatenate([ea, eb])
    in_a = np.concatenate([np.ones(len(ta), bool), np.zeros(len(tb), bool)])
    observed_minus_expected = 0.0
    variance = 0.0
    for time in np.unique(times[events]):
        at_risk = times >= time
        n = int(at_risk.sum())
        n_a = int((at_risk & in_a).sum())
        d = int(((times == time) & events).sum())
        d_a = int(((times == time) & events & in_a).sum())
        share = n_a / n
        observed_minus_expected += d_a - d * share
        if n > 1:
            variance += d * share * (1.0 - share) * (n - d) / (n - 1)
    if variance <= 0.0:
        return float("nan")
    chi2 = observed_minus_expected**2 / variance
    return float(math.erfc(math.sqrt(chi2 / 2.0)))
