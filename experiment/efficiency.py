"""Sample efficiency of learnings, from their evaluation curves, and aggregates with honest
intervals (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice").

A learning's evaluation curve is its ``eval.csv``: the greedy success rate on the same held-out
scenarios after ``0, K, 2K, ...`` RL episodes and after the last
(:mod:`crowdnav_pz.agents.training.train`). From it, per learning (:func:`learning_scores`):

* ``auc``: the area under the success curve over ``[0, budget]`` RL episodes (trapezoids between
  evaluation points), divided by ``budget``: in ``[0, 1]``, 1 for a learning that succeeds
  everywhere from the start;
* ``reach_0.5`` and ``reach_0.9``: the first evaluation point (RL episodes) whose success is at
  least 0.5 (0.9); a learning that never gets there is *censored*: its value is ``budget`` and
  ``censored`` says so;
* ``final``: the success at the last point.

Across learnings, for a score array ``(runs, tasks)`` (tasks: worlds), the estimators of
rliable (tested against it): the mean, the median, the interquartile mean (:func:`iqm`, the mean
of the middle 50 % of all runs and tasks) and the optimality gap (:func:`optimality_gap`, the
mean shortfall from ``gamma = 1``), each with a 95 % stratified bootstrap interval
(:func:`interval_estimates`: runs resampled with replacement within each task, percentile
interval); the probability of improvement ``P(X > Y)`` (:func:`probability_of_improvement`,
Mann-Whitney's U / (n m) per task, ties counting one half, averaged over tasks) with the interval
of X and Y resampled independently; performance profiles (:func:`performance_profile`: the share
of runs whose score exceeds each threshold ``tau``). For paired seeds,
:func:`minimal_detectable_effect` says which mean paired difference a two-sided paired t-test
at 5 % would detect with 80 % power given the observed spread.

Every random draw comes from a ``numpy.random.Generator`` the caller seeds; nothing here reads
files but :func:`read_eval_curve`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crowdnav_pz.agents.training.rundir import read_eval_csv
from crowdnav_pz.numbers import bounded_int

REACH_LEVELS: tuple[float, ...] = (0.5, 0.9)
"""The success levels of :attr:`LearningScores.reach`."""
CONFIDENCE = 0.95
"""Coverage of the bootstrap intervals."""
BOOTSTRAP_REPS = 20_000
"""Bootstrap resamples of :func:`interval_estimates` (rliable's default is 50 000)."""


@dataclass(frozen=True)
class EvalCurve:
    """One learning's evaluation curve."""

    episodes: np.ndarray
    """RL episodes done at each evaluation point ``(P,)``, increasing, from 0."""
    success: np.ndarray
    """Greedy success rate at each point ``(P,)``, in ``[0, 1]``."""


@dataclass(frozen=True)
class LearningScores:
    """What one learning's evaluation curve says about its sample efficiency."""

    auc: float
    """Area under the success curve over ``[0, budget]``, divided by ``budget`` (in [0, 1])."""
    reach: dict[float, int]
    """Per level of :data:`REACH_LEVELS`: the first RL episode count whose success reaches it
    (``budget`` when none does)."""
    censored: dict[float, bool]
    """Per level: True when the learning never reached it (its ``reach`` is the budget)."""
    final: float
    """Success at the last evaluation point."""
    budget: int
    """RL episodes of the learning (the last evaluation point)."""


def check_curve(episodes: np.ndarray, success: np.ndarray) -> EvalCurve:
    """An :class:`EvalCurve` of ``episodes`` and ``success`` ``(P,)``, or a ``ValueError``
    naming what is wrong (not from 0, not increasing, success outside [0, 1], lengths)."""
    episodes = np.asarray(episodes, dtype=np.int64)
    success = np.asarray(success, dtype=np.float64)
    if episodes.ndim != 1 or episodes.shape != success.shape or len(episodes) < 2:
        raise ValueError(
            f"an evaluation curve needs >= 2 points of (episode, success), got shapes "
            f"{episodes.shape} and {success.shape}"
        )
    if episodes[0] != 0 or np.any(np.diff(episodes) <= 0):
        raise ValueError(f"evaluation episodes must start at 0 and increase, got {episodes}")
    if not np.all(np.isfinite(success)) or np.any((success < 0) | (success > 1)):
        raise ValueError(f"success rates must lie in [0, 1], got {success}")
    return EvalCurve(episodes, success)


def read_eval_curve(run_dir: Path) -> EvalCurve:
    """The evaluation curve of a finished run directory (its ``eval.csv``, checked)."""
    rows = read_eval_csv(Path(run_dir))
    return check_curve(
        np.array([int(r["episode"]) for r in rows]), np.array([float(r["success"]) for r in rows])
    )


def learning_scores(curve: EvalCurve, levels: Sequence[float] = REACH_LEVELS) -> LearningScores:
    """:class:`LearningScores` of one evaluation curve."""
    episodes, success = curve.episodes, curve.success
    budget = int(episodes[-1])
    widths = np.diff(episodes).astype(np.float64)
    auc = float(np.sum(widths * (success[1:] + success[:-1]) / 2.0) / budget)
    reach: dict[float, int] = {}
    censored: dict[float, bool] = {}
    for level in levels:
        hits = np.flatnonzero(success >= level)
        censored[level] = len(hits) == 0
        reach[level] = budget if censored[level] else int(episodes[hits[0]])
    return LearningScores(auc, reach, censored, float(success[-1]), budget)


# ---------------------------------------------------------------------- aggregate estimators
def _scores(scores: np.ndarray) -> np.ndarray:
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim == 1:
        scores = scores[:, None]
    if scores.ndim != 2 or scores.shape[0] < 1 or scores.shape[1] < 1:
        raise ValueError(f"scores must be (runs, tasks) with >= 1 of each, got {scores.shape}")
    if not np.all(np.isfinite(scores)):
        raise ValueError("scores must be finite")
    return scores


def _batch_mean(samples: np.ndarray) -> np.ndarray:
    return samples.mean(axis=1).mean(axis=1)


def _batch_median(samples: np.ndarray) -> np.ndarray:
    return np.median(samples.mean(axis=1), axis=1)


def _batch_iqm(samples: np.ndarray) -> np.ndarray:
    flat = np.sort(samples.reshape(len(samples), -1), axis=1)
    cut = int(0.25 * flat.shape[1])
    return flat[:, cut : flat.shape[1] - cut].mean(axis=1)


def _batch_optimality_gap(samples: np.ndarray, gamma: float = 1.0) -> np.ndarray:
    return gamma - np.minimum(samples, gamma).reshape(len(samples), -1).mean(axis=1)


def _batch_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`probability_of_improvement` of each pair of resamples ``(reps, n, tasks)`` and
    ``(reps, m, tasks)``: ``(reps,)``."""
    a, b = x[:, :, None, :], y[:, None, :, :]
    wins = (a > b).mean(axis=(1, 2)) + 0.5 * (a == b).mean(axis=(1, 2))  # (reps, tasks)
    return wins.mean(axis=1)


def mean(scores: np.ndarray) -> float:
    """The mean over runs of each task's scores, averaged over tasks ``(runs, tasks)``."""
    return float(_batch_mean(_scores(scores)[None])[0])


def median(scores: np.ndarray) -> float:
    """The median over tasks of each task's mean score over runs (rliable's median)."""
    return float(_batch_median(_scores(scores)[None])[0])


def iqm(scores: np.ndarray) -> float:
    """The interquartile mean of all runs and tasks: the mean after dropping the lowest and
    the highest ``floor(N / 4)`` of the ``N`` scores."""
    return float(_batch_iqm(_scores(scores)[None])[0])


def optimality_gap(scores: np.ndarray, gamma: float = 1.0) -> float:
    """``gamma - mean(min(score, gamma))`` over all runs and tasks: how far below ``gamma``."""
    return float(_batch_optimality_gap(_scores(scores)[None], gamma)[0])


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """``P(X > Y)`` (ties count one half) averaged over tasks, X's and Y's runs ``(runs,
    tasks)`` unpaired (rliable's: Mann-Whitney's U / (n m) per task)."""
    x, y = _scores(x), _scores(y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y need the same tasks, got {x.shape[1]} and {y.shape[1]}")
    return float(_batch_improvement(x[None], y[None])[0])


AGGREGATES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "mean": _batch_mean,
    "median": _batch_median,
    "iqm": _batch_iqm,
    "optimality_gap": _batch_optimality_gap,
}
"""The aggregate estimators of :func:`interval_estimates`, by name: each maps resamples
``(reps, runs, tasks)`` to ``(reps,)`` (the public functions are the one-sample case)."""


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its bootstrap interval."""

    value: float
    low: float
    high: float

    def to_dict(self) -> dict[str, float]:
        """JSON-ready."""
        return {"value": self.value, "low": self.low, "high": self.high}


def _resample(scores: np.ndarray, rng: np.random.Generator, reps: int) -> np.ndarray:
    """``reps`` stratified resamples ``(reps, runs, tasks)``: within each task, runs drawn with
    replacement."""
    runs, tasks = scores.shape
    picks = rng.integers(0, runs, size=(reps, runs, tasks))
    return np.take_along_axis(np.broadcast_to(scores, (reps, runs, tasks)), picks, axis=1)


def _interval(values: np.ndarray, confidence: float) -> tuple[float, float]:
    tail = (1.0 - confidence) / 2.0
    low, high = np.percentile(values, [100 * tail, 100 * (1 - tail)])
    return float(low), float(high)


def interval_estimates(
    scores: np.ndarray,
    rng: np.random.Generator,
    *,
    reps: int = BOOTSTRAP_REPS,
    confidence: float = CONFIDENCE,
) -> dict[str, Estimate]:
    """Every estimator of :data:`AGGREGATES` on ``scores`` ``(runs, tasks)`` with its
    stratified percentile bootstrap interval (``reps`` resamples from ``rng``)."""
    scores = _scores(scores)
    samples = _resample(scores, rng, reps)
    return {
        name: Estimate(float(batch(scores[None])[0]), *_interval(batch(samples), confidence))
        for name, batch in AGGREGATES.items()
    }


def improvement_estimate(
    x: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    *,
    reps: int = BOOTSTRAP_REPS,
    confidence: float = CONFIDENCE,
) -> Estimate:
    """:func:`probability_of_improvement` of X over Y with its interval (X's and Y's runs
    resampled independently, within each task)."""
    point = probability_of_improvement(x, y)  # checks the shapes
    x, y = _scores(x), _scores(y)
    boot = _batch_improvement(_resample(x, rng, reps), _resample(y, rng, reps))
    return Estimate(point, *_interval(boot, confidence))


def performance_profile(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """The share of all runs and tasks whose score exceeds each ``tau`` ``(T,)``."""
    flat = _scores(scores).reshape(-1)
    taus = np.asarray(taus, dtype=np.float64)
    return (flat[None, :] > taus[:, None]).mean(axis=1)


def performance_profile_band(
    scores: np.ndarray,
    taus: np.ndarray,
    rng: np.random.Generator,
    *,
    reps: int = BOOTSTRAP_REPS,
    confidence: float = CONFIDENCE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`performance_profile` with its pointwise stratified bootstrap band: ``(profile,
    low, high)``, each ``(T,)``."""
    scores = _scores(scores)
    samples = _resample(scores, rng, reps).reshape(reps, -1)
    taus = np.asarray(taus, dtype=np.float64)
    boot = (samples[:, None, :] > taus[None, :, None]).mean(axis=2)  # (reps, T)
    tail = (1.0 - confidence) / 2.0
    low, high = np.percentile(boot, [100 * tail, 100 * (1 - tail)], axis=0)
    return performance_profile(scores, taus), low, high


# ---------------------------------------------------------------------- power
def student_t_cdf(t: float, df: int) -> float:
    """``P(T <= t)`` for Student's t with an integer ``df >= 1`` (the closed forms of Abramowitz
    and Stegun 26.7.3-4: finite sums in ``cos(theta)``, ``theta = atan(t / sqrt(df))``)."""
    theta = math.atan(abs(t) / math.sqrt(df))
    cosine, sine = math.cos(theta), math.sin(theta)
    if df % 2:  # odd: (2 / pi) (theta + sin cos (1 + 2/3 cos^2 + ... ))
        term, total = 1.0, 1.0 if df > 1 else 0.0
        for k in range(1, (df - 1) // 2):
            term *= (2 * k) / (2 * k + 1) * cosine**2
            total += term
        inside = 2 / math.pi * (theta + (sine * cosine * total if df > 1 else 0.0))
    else:  # even: sin (1 + 1/2 cos^2 + 1*3/(2*4) cos^4 + ...)
        term, total = 1.0, 1.0
        for k in range(1, df // 2):
            term *= (2 * k - 1) / (2 * k) * cosine**2
            total += term
        inside = sine * total
    return 0.5 + (0.5 * inside if t >= 0 else -0.5 * inside)


def student_t_quantile(p: float, df: int) -> float:
    """The ``p`` quantile of Student's t with ``df`` degrees of freedom, by bisection of
    :func:`student_t_cdf` (exact to about 1e-12)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p={p} must lie in (0, 1)")
    if bounded_int(df, 1) is None:
        raise ValueError(f"df={df!r} must be an integer >= 1")
    if df == 1:
        return math.tan(math.pi * (p - 0.5))
    low, high = -1.0, 1.0
    while student_t_cdf(low, df) > p:
        low *= 2
    while student_t_cdf(high, df) < p:
        high *= 2
    for _ in range(200):
        middle = (low + high) / 2
        if student_t_cdf(middle, df) < p:
            low = middle
        else:
            high = middle
        if high - low < 1e-13 * max(1.0, abs(middle)):
            break
    return (low + high) / 2


def minimal_detectable_effect(
    differences: Sequence[float], *, alpha: float = 0.05, power: float = 0.8
) -> float:
    """The mean paired difference that a two-sided paired t-test at ``alpha`` detects with
    probability ``power``, given the spread of the observed ``differences`` ``(n,)``:
    ``(t(1 - alpha / 2, n - 1) + t(power, n - 1)) * sd / sqrt(n)`` (the usual approximation;
    NaN below 2 differences)."""
    values = np.asarray(differences, dtype=np.float64)
    n = len(values)
    if n < 2:
        return float("nan")
    sd = float(np.std(values, ddof=1))
    df = n - 1
    return (
        (student_t_quantile(1 - alpha / 2, df) + student_t_quantile(power, df)) * sd / math.sqrt(n)
    )


def scores_table(
    scores: Mapping[str, Sequence[LearningScores]],
) -> dict[str, dict[str, np.ndarray]]:
    """Per method, the per-learning score arrays ``(runs,)``: ``auc``, ``final``, and
    ``reach_<level>`` (RL episodes, censored ones at the budget)."""
    table: dict[str, dict[str, np.ndarray]] = {}
    for method, learnings in scores.items():
        columns = {
            "auc": np.array([s.auc for s in learnings]),
            "final": np.array([s.final for s in learnings]),
        }
        for level in REACH_LEVELS:
            columns[f"reach_{level}"] = np.array([s.reach[level] for s in learnings], dtype=float)
            columns[f"censored_{level}"] = np.array([s.censored[level] for s in learnings])
        table[method] = columns
    return table


# ---------------------------------------------------------------------- a report
EFFICIENCY_METRICS: tuple[tuple[str, bool], ...] = (
    ("auc", True),
    ("final", True),
    ("reach_0.5", False),
    ("reach_0.9", False),
)
"""The per-learning scores compared, and whether higher is better (the reach episodes: lower;
a censored learning counts as its budget, which never favours a method for failing)."""


def efficiency_report(
    curves: Mapping[str, Sequence[EvalCurve]],
    *,
    seed: int = 0,
    reps: int = BOOTSTRAP_REPS,
) -> dict[str, object]:
    """Every method's scores and aggregates, and every ordered pair of methods compared, as
    JSON-ready data, from each method's evaluation curves (learning ``i`` of every method
    has seed ``i``: pairs are formed over the seeds both have).

    Per method and metric of :data:`EFFICIENCY_METRICS`: the per-learning values, the
    censored count (reach metrics), and :func:`interval_estimates` (scores divided by the
    budget for the reach metrics, so that all lie in [0, 1]). Per pair (A, B) and metric: the
    probability of improvement of A over B with its interval (for the reach metrics, of the
    negated episodes: P(A reaches sooner)), the mean paired difference, the exact or sampled
    sign-flip p-value (:func:`~crowdnav_pz.experiment.comparisons.sign_flip_p_value`) and the
    minimal detectable effect at 80 % power. Draws come from ``numpy.random.default_rng(seed)``.
    """
    from crowdnav_pz.experiment.comparisons import sign_flip_p_value

    rng = np.random.default_rng(seed)
    table = scores_table(
        {
            method: [learning_scores(c) for c in method_curves]
            for method, method_curves in curves.items()
        }
    )
    budgets = {
        method: [int(c.episodes[-1]) for c in method_curves]
        for method, method_curves in curves.items()
    }
    methods: dict[str, object] = {}
    for method, columns in table.items():
        entry: dict[str, object] = {"learnings": len(columns["auc"])}
        for metric, _ in EFFICIENCY_METRICS:
            values = columns[metric]
            scaled = values / np.array(budgets[method]) if metric.startswith("reach") else values
            estimates = interval_estimates(scaled, rng, reps=reps)
            entry[metric] = {
                "values": values.tolist(),
                **(
                    {"censored": int(columns[f"censored_{metric[6:]}"].sum())}
                    if metric.startswith("reach")
                    else {}
                ),
                **{name: estimate.to_dict() for name, estimate in estimates.items()},
            }
        methods[method] = entry
    pairs = []
    names = list(table)
    for a in names:
        for b in names:
            if a == b:
                continue
            shared = min(len(table[a]["auc"]), len(table[b]["auc"]))
            for metric, higher in EFFICIENCY_METRICS:
                x, y = table[a][metric][:shared], table[b][metric][:shared]
                sign = 1.0 if higher else -1.0
                improvement = improvement_estimate(sign * x, sign * y, rng, reps=reps)
                differences = x - y
                pairs.append(
                    {
                        "a": a,
                        "b": b,
                        "metric": metric,
                        "seeds": shared,
                        "mean_difference": float(differences.mean()),
                        "p_value": sign_flip_p_value(differences),
                        "minimal_detectable_effect": minimal_detectable_effect(differences),
                        "probability_of_improvement": improvement.to_dict(),
                    }
                )
    return {
        "confidence": CONFIDENCE,
        "reps": reps,
        "seed": seed,
        "methods": methods,
        "pairs": pairs,
    }
