"""Paired comparisons of an experiment's methods over seeds: a test and a confidence interval.

Learning ``i`` of every method uses seed ``i`` (the same demonstrations, the same test
episodes), so methods are compared pair by pair over the seeds they share: for each ordered
pair of methods ``(A, B)`` (table order, ``A`` before ``B``) and each metric, the differences
``d_i = A_i - B_i`` over the shared seeds, their mean, and

* the two-sided p-value of the paired sign-flip (randomisation) test of "no difference": the
  share of the ``2^n`` assignments of signs to the ``d_i`` whose mean is at least as far from 0
  as the observed one. Exact (every assignment) up to :data:`EXACT_SIGN_FLIPS_UP_TO` seeds,
  else :data:`SIGN_FLIP_SAMPLES` random assignments. It is valid for any number of seeds (with
  ``n`` seeds it cannot go below ``2 / 2^n``: 5 seeds or fewer never detect a difference at
  5 %), where the percentile bootstrap is far too confident (with 2 seeds it calls about half
  of equal pairs different);
* a percentile bootstrap interval of the mean difference (:data:`BOOTSTRAP_SAMPLES` resamples
  of the seeds with replacement), to show the size of the difference; ``n/a`` below 2 seeds.

Every random draw comes from ``numpy.random.default_rng(BOOTSTRAP_SEED)``: the same inputs
give the same numbers.

Metrics (:data:`COMPARED`):

* ``success_rate``: greedy test success rate after learning (higher is better);
* ``total_reward``: greedy test total reward (higher is better);
* ``first_reach``: the first training episode at which the running mean of total reward
  reaches the threshold (lower is better). A learning that never reaches it counts as its
  number of RL episodes (censored at the budget: a conservative reading that never favours a
  method for failing).

A difference is *detected* when the test's p-value, Holm-adjusted over the metrics of the
pair (:func:`holm`: three tests per pair, so that one pair's family of metrics keeps a 5 % error
rate), is below ``1 - CONFIDENCE`` (5 %); ``better`` names the method it favours (``"-"`` when
none). A test that detects nothing does not show that the methods are equal: equality within a
stated margin (:data:`EQUIVALENCE_MARGINS`) is tested apart, by two one-sided sign-flip tests
(TOST, :func:`equivalence_p_value`); each comparison's ``verdict`` is then ``"<A> better"``,
``"<B> better"``, ``"equivalent"`` (within the margin, at 5 %) or ``"not detected"`` (neither:
the seeds cannot tell). For ``first_reach`` the log-rank test on the times with the censored
learnings marked as such (:mod:`crowdnav_pz.experiment.survival`) is given too.
:func:`paper_ordering` says per metric whether the paper's ordering DTA >= CADRL > NRS
``holds`` (DTA better or equivalent, and CADRL better than NRS), is ``contradicted`` (CADRL
better than DTA, or NRS better than or equivalent to CADRL) or stays ``undetermined``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

BOOTSTRAP_SAMPLES = 10_000
"""Bootstrap resamples of the seeds."""
BOOTSTRAP_SEED = 0
"""Seed of the generator of the bootstrap (and of the sign flips beyond the exact test)."""
CONFIDENCE = 0.95
"""Two-sided confidence of the intervals; a difference is detected at ``1 - CONFIDENCE``."""
EXACT_SIGN_FLIPS_UP_TO = 16
"""Seeds up to which the sign-flip test enumerates every assignment (``2^16`` of them)."""
SIGN_FLIP_SAMPLES = 100_000
"""Random sign assignments of the test beyond :data:`EXACT_SIGN_FLIPS_UP_TO` seeds."""
COMPARED: Mapping[str, bool] = {"success_rate": True, "total_reward": True, "first_reach": False}
"""Compared metric -> whether higher is better."""
EQUIVALENCE_MARGINS: Mapping[str, float] = {
    "success_rate": 0.1,
    "total_reward": 0.05,
    "first_reach": 50.0,
}
"""Compared metric -> the margin within which two methods count as equivalent: 0.1 of test
success, 0.05 of total reward (about a quarter of the paper's 0.19), 50 RL episodes to the
criterion (half the paper's claimed advantage of about 100)."""
VERDICTS: tuple[str, ...] = ("better", "equivalent", "not detected")
"""The kinds of :attr:`Comparison.verdict`: ``"<method> better"``, ``"equivalent"``, ``"not
detected"``."""


@dataclass(frozen=True)
class Comparison:
    """One metric of one ordered pair of methods, paired over seeds."""

    first: str
    """Method ``A``."""
    second: str
    """Method ``B``."""
    metric: str
    """A key of :data:`COMPARED`."""
    pairs: int
    """Seeds both methods have."""
    difference: float
    """Mean over the seeds of ``A - B`` (NaN without pairs)."""
    low: float
    """Lower end of the bootstrap interval of the mean difference (NaN below 2 pairs)."""
    high: float
    """Upper end."""
    better: str
    """The method the test favours (p-value below ``1 - CONFIDENCE``), or ``"-"``."""
    p_value: float = float("nan")
    """Two-sided p-value of the paired sign-flip test (NaN without pairs)."""
    p_holm: float = float("nan")
    """:attr:`p_value` Holm-adjusted over the pair's metrics (decides :attr:`better`)."""
    margin: float = float("nan")
    """The equivalence margin of the metric (:data:`EQUIVALENCE_MARGINS`)."""
    p_equivalence: float = float("nan")
    """p-value of equivalence within +/- :attr:`margin` (TOST; NaN without pairs)."""
    p_log_rank: float = float("nan")
    """``first_reach`` only: two-sided p-value of the log-rank test, censored learnings marked
    (NaN for other metrics, or without an event)."""
    mde: float = float("nan")
    """The smallest mean difference these seeds could detect: a paired t-test at 5 % with 80 %
    power at the observed spread (``minimal_detectable_effect`` of
    :mod:`crowdnav_pz.experiment.efficiency`; NaN below 2 pairs)."""

    @property
    def verdict(self) -> str:
        """``"<method> better"`` (detected, Holm-adjusted), ``"equivalent"`` (within the
        margin at the test's level) or ``"not detected"``."""
        if self.better != "-":
            return f"{self.better} better"
        if self.p_equivalence < 1.0 - CONFIDENCE:
            return "equivalent"
        return "not detected"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN as None)."""

        def number(value: float) -> float | None:
            return None if not np.isfinite(value) else float(value)

        return {
            "first": self.first,
            "second": self.second,
            "metric": self.metric,
            "pairs": self.pairs,
            "difference": number(self.difference),
            "low": number(self.low),
            "high": number(self.high),
            "p_value": number(self.p_value),
            "p_holm": number(self.p_holm),
            "better": self.better,
            "margin": number(self.margin),
            "p_equivalence": number(self.p_equivalence),
            "p_log_rank": number(self.p_log_rank),
            "verdict": self.verdict,
            "mde": number(self.mde),
        }


def bootstrap_interval(
    differences: np.ndarray,
    samples: int = BOOTSTRAP_SAMPLES,
    confidence: float = CONFIDENCE,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float]:
    """``(mean, low, high)`` of the mean of ``differences`` ``(n,)``: the percentile bootstrap
    interval over ``samples`` resamples with replacement; NaN mean without differences, NaN
    ends below 2 differences (one seed says nothing about the spread)."""
    differences = np.asarray(differences, dtype=float)
    if len(differences) < 2:
        mean = float(differences.mean()) if len(differences) else float("nan")
        return mean, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(differences), size=(samples, len(differences)))
    means = differences[picks].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return float(differences.mean()), float(low), float(high)


def sign_flip_p_value(
    differences: np.ndarray, samples: int = SIGN_FLIP_SAMPLES, seed: int = BOOTSTRAP_SEED
) -> float:
    """Two-sided p-value of the paired sign-flip test that the differences ``(n,)`` are
    centred on 0: the share of sign assignments whose ``|mean|`` reaches the observed one
    (every ``2^n`` of them up to :data:`EXACT_SIGN_FLIPS_UP_TO` differences, else ``samples``
    random ones plus the observed); NaN without differences."""
    differences = np.asarray(differences, dtype=float)
    n = len(differences)
    if n == 0:
        return float("nan")
    signs = _sign_matrix(n, samples, seed)
    means = np.abs(signs @ differences) / n
    observed = abs(float(differences.mean()))
    tolerance = 1e-12 * (1.0 + observed)  # ties (0/1 outcomes) count as reaching it
    return float(np.mean(means >= observed - tolerance))


def _sign_matrix(n: int, samples: int, seed: int) -> np.ndarray:
    """Every assignment of signs to ``n`` differences (up to :data:`EXACT_SIGN_FLIPS_UP_TO`),
    else the identity and ``samples`` random ones, ``(assignments, n)``."""
    if n <= EXACT_SIGN_FLIPS_UP_TO:
        bits = (np.arange(2**n)[:, None] >> np.arange(n)) & 1
        return 1.0 - 2.0 * bits
    rng = np.random.default_rng(seed)
    return np.vstack([np.ones(n), rng.choice([-1.0, 1.0], size=(samples, n))])


def equivalence_p_value(
    differences: np.ndarray,
    margin: float,
    samples: int = SIGN_FLIP_SAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> float:
    """p-value of "the mean difference lies within ``(-margin, margin)``" by two one-sided
    sign-flip tests (TOST): ``H0: mean <= -margin`` tested on ``d + margin`` (upper tail) and
    ``H0: mean >= margin`` on ``d - margin`` (lower tail); the larger of the two p-values.
    NaN without differences; 1 when ``margin`` is 0."""
    differences = np.asarray(differences, dtype=float)
    n = len(differences)
    if n == 0:
        return float("nan")
    if not margin > 0.0:
        return 1.0
    signs = _sign_matrix(n, samples, seed)
    p_values = []
    for shifted, upper in ((differences + margin, True), (differences - margin, False)):
        means = signs @ shifted / n
        observed = float(shifted.mean())
        tolerance = 1e-12 * (1.0 + abs(observed))
        hits = means >= observed - tolerance if upper else means <= observed + tolerance
        p_values.append(float(np.mean(hits)))
    return max(p_values)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of a family of p-values (NaN entries left out of the family
    and returned as NaN): the ``i``-th smallest of ``m`` becomes ``max_{j <= i} min(1,
    (m - j + 1) p_(j))``."""
    values = np.asarray(p_values, dtype=float)
    adjusted = np.full(len(values), np.nan)
    kept = np.flatnonzero(np.isfinite(values))
    order = kept[np.argsort(values[kept], kind="stable")]
    m = len(order)
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(values[index])))
        adjusted[index] = running
    return adjusted.tolist()


def compare_methods(
    values: Mapping[str, Mapping[str, Sequence[float | None]]],
    samples: int = BOOTSTRAP_SAMPLES,
    confidence: float = CONFIDENCE,
) -> tuple[Comparison, ...]:
    """Every ordered pair of methods (in mapping order) on every metric of :data:`COMPARED`.

    Args:
        values: method -> metric -> one value per seed ``0 .. n-1`` (None: that learning lacks
            it, so its seed is left out of the pairs); optionally ``first_reach_observed``:
            per learning whether it reached the criterion (else its value is censored), which
            adds the log-rank test.
        samples: bootstrap resamples.
        confidence: two-sided confidence (a difference is detected at ``1 - confidence``).
    """
    from crowdnav_pz.experiment.efficiency import minimal_detectable_effect
    from crowdnav_pz.experiment.survival import log_rank_p_value

    methods = list(values)
    comparisons = []
    for index, first in enumerate(methods):
        for second in methods[index + 1 :]:
            family = []
            for metric, higher in COMPARED.items():
                a, b = values[first][metric], values[second][metric]
                # seeds 0 .. n-1 of each: a method with fewer learnings shares its first seeds
                shared = zip(a, b, strict=False)
                pairs = [(x, y) for x, y in shared if x is not None and y is not None]
                differences = np.array([x - y for x, y in pairs], dtype=float)
                mean, low, high = bootstrap_interval(differences, samples, confidence)
                margin = EQUIVALENCE_MARGINS[metric]
                log_rank = float("nan")
                observed = f"{metric}_observed"
                if observed in values[first] and observed in values[second]:
                    log_rank = log_rank_p_value(
                        [x for x in a if x is not None],
                        values[first][observed],
                        [y for y in b if y is not None],
                        values[second][observed],
                    )
                family.append(
                    {
                        "metric": metric,
                        "higher": higher,
                        "pairs": len(pairs),
                        "mean": mean,
                        "low": low,
                        "high": high,
                        "p": sign_flip_p_value(differences),
                        "margin": margin,
                        "equivalence": equivalence_p_value(differences, margin),
                        "log_rank": log_rank,
                        "mde": minimal_detectable_effect(differences),
                    }
                )
            adjusted = holm([entry["p"] for entry in family])
            for entry, p_holm in zip(family, adjusted, strict=True):
                better = "-"
                if p_holm < 1.0 - confidence and entry["mean"] != 0:
                    better = first if (entry["mean"] > 0) == entry["higher"] else second
                comparisons.append(
                    Comparison(
                        first,
                        second,
                        entry["metric"],
                        entry["pairs"],
                        entry["mean"],
                        entry["low"],
                        entry["high"],
                        better,
                        entry["p"],
                        p_holm,
                        entry["margin"],
                        entry["equivalence"],
                        entry["log_rank"],
                        entry["mde"],
                    )
                )
    return tuple(comparisons)


def values_from_results(record: Mapping[str, Any], rl_episodes: int) -> dict[str, dict[str, list]]:
    """The per-seed inputs of :func:`compare_methods` from a ``results.json`` record.

    Args:
        record: a ``results.json`` (its methods' per-learning ``values``, in seed order).
        rl_episodes: the experiment's RL episodes per learning (``experiment.json``), where a
            learning that never reaches the threshold is censored.
    """
    values: dict[str, dict[str, list]] = {}
    for method, entry in record["methods"].items():
        metrics = entry["metrics"]
        learnings = len(entry["first_reach"]["episodes"])
        for key in ("success_rate", "total_reward"):
            if len(metrics[key]["values"]) != learnings:  # a missing value: seeds unknown
                raise ValueError(
                    f"{method}: {len(metrics[key]['values'])} {key} values for {learnings} "
                    "learnings; the values cannot be paired by seed"
                )
        values[method] = {
            "success_rate": list(metrics["success_rate"]["values"]),
            "total_reward": list(metrics["total_reward"]["values"]),
            "first_reach": [
                float(rl_episodes if episode is None else episode)
                for episode in entry["first_reach"]["episodes"]
            ],
            "first_reach_observed": [
                episode is not None for episode in entry["first_reach"]["episodes"]
            ],
        }
    return values


def paper_ordering(comparisons: Sequence[Comparison]) -> dict[str, Any]:
    """Whether the paper's ordering DTA >= CADRL > NRS holds, per metric, at the tests' level.

    Returns:
        ``{metric: {"dta vs none": verdict, "none vs nrs": verdict, "ordering": word}}`` for
        the metrics where the experiment has the methods ``dta``, ``none`` and ``nrs`` (empty
        otherwise); a verdict is :attr:`Comparison.verdict` (``"dta better"``, ``"none
        better"``, ``"equivalent"``, ``"not detected"``); the word is ``"holds"`` (DTA better
        or equivalent, and CADRL better than NRS), ``"contradicted"`` (CADRL better than DTA,
        or NRS better than or equivalent to CADRL) or ``"undetermined"`` (the seeds cannot
        tell: a difference not detected is not evidence of ">=").
    """
    found = {(c.first, c.second, c.metric): c for c in comparisons}

    def verdict(a: str, b: str, metric: str) -> str | None:
        comparison = found.get((a, b, metric)) or found.get((b, a, metric))
        return None if comparison is None else comparison.verdict

    result: dict[str, Any] = {}
    for metric in COMPARED:
        dta_none = verdict("dta", "none", metric)
        none_nrs = verdict("none", "nrs", metric)
        if dta_none is None or none_nrs is None:
            continue
        if dta_none in ("dta better", "equivalent") and none_nrs == "none better":
            word = "holds"
        elif dta_none == "none better" or none_nrs in ("nrs better", "equivalent"):
            word = "contradicted"
        else:
            word = "undetermined"
        result[metric] = {"dta vs none": dta_none, "none vs nrs": none_nrs, "ordering": word}
    return result


def comparisons_markdown(
    comparisons: Sequence[Comparison],
    labels: Mapping[str, str],
    confidence: float = CONFIDENCE,
) -> str:
    """The comparisons as a Markdown table, then the paper's ordering per metric."""
    percent = f"{confidence:.0%}"
    level = f"{1.0 - confidence:.0%}"

    def text(value: float) -> str:
        return "n/a" if not np.isfinite(value) else f"{value:.3g}"

    def name(verdict: str) -> str:
        method, separator, rest = verdict.partition(" better")
        return f"{labels.get(method, method)} better" if separator and not rest else verdict

    lines = [
        f"| A | B | metric | seeds | mean of A - B | {percent} interval | p | p (Holm) "
        "| equivalence margin | p (equivalence) | p (log-rank) | verdict | MDE |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in comparisons:
        interval = "n/a" if not np.isfinite(c.low) else f"[{c.low:.3g}, {c.high:.3g}]"
        lines.append(
            f"| {labels.get(c.first, c.first)} | {labels.get(c.second, c.second)} | {c.metric} "
            f"| {c.pairs} | {text(c.difference)} | {interval} | {text(c.p_value)} "
            f"| {text(c.p_holm)} | ±{c.margin:g} | {text(c.p_equivalence)} "
            f"| {text(c.p_log_rank) if c.metric == 'first_reach' else ''} | {name(c.verdict)} "
            f"| {text(c.mde)} |"
        )
    lines.append("")
    lines.append(
        "Paired over seeds (learning i of each method has seed i). p: two-sided p-value of the "
        "paired sign-flip test (exact: every assignment of signs to the differences, up to "
        f"{EXACT_SIGN_FLIPS_UP_TO} seeds); p (Holm): adjusted over the pair's three metrics; a "
        f"difference is detected, and the method it favours named, when p (Holm) < {level}. "
        "p (equivalence): two one-sided sign-flip tests that the mean difference lies within "
        f"the margin (TOST); equivalent when it is < {level}. Not detected: neither (the "
        "seeds cannot tell; this is not evidence that the methods are equal). The interval: "
        f"percentile bootstrap of the mean difference, {BOOTSTRAP_SAMPLES} resamples, "
        f"{percent} two-sided. first_reach: the first training episode whose running mean of "
        "total reward reaches the threshold (lower is better); a learning that never reaches "
        "it counts as its RL episodes (censored), and p (log-rank) tests the times with the "
        "censored learnings marked as such. MDE: the smallest mean difference these seeds "
        "could detect (a paired t-test at 5 % with 80 % power at the observed spread; 0 when "
        "every seed gives the same difference)."
    )
    for metric, verdict in paper_ordering(comparisons).items():
        lines.append(
            f"- {metric}: the paper's ordering DTA >= CADRL > NRS is {verdict['ordering']} "
            f"(DTA vs CADRL: {name(verdict['dta vs none'])}; CADRL vs NRS: "
            f"{name(verdict['none vs nrs'])})."
        )
    return "\n".join(lines) + "\n"
