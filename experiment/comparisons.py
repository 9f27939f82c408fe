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

A difference is *detected* when the test's p-value is below ``1 - CONFIDENCE`` (5 %);
``better`` names the method it favours (``"-"`` when none). :func:`paper_ordering` then says
whether the paper's ordering DTA >= CADRL > NRS holds at that level: "DTA >= CADRL" unless CADRL
is detected better, "CADRL > NRS" only if CADRL is detected better.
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
            "better": self.better,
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
    if n <= EXACT_SIGN_FLIPS_UP_TO:
        bits = (np.arange(2**n)[:, None] >> np.arange(n)) & 1
        signs = 1.0 - 2.0 * bits
    else:
        rng = np.random.default_rng(seed)
        signs = np.vstack([np.ones(n), rng.choice([-1.0, 1.0], size=(samples, n))])
    means = np.abs(signs @ differences) / n
    observed = abs(float(differences.mean()))
    tolerance = 1e-12 * (1.0 + observed)  # ties (0/1 outcomes) count as reaching it
    return float(np.mean(means >= observed - tolerance))


def compare_methods(
    values: Mapping[str, Mapping[str, Sequence[float | None]]],
    samples: int = BOOTSTRAP_SAMPLES,
    confidence: float = CONFIDENCE,
) -> tuple[Comparison, ...]:
    """Every ordered pair of methods (in mapping order) on every metric of :data:`COMPARED`.

    Args:
        values: method -> metric -> one value per seed ``0 .. n-1`` (None: that learning lacks
            it, so its seed is left out of the pairs).
        samples: bootstrap resamples.
        confidence: two-sided confidence (a difference is detected at ``1 - confidence``).
    """
    methods = list(values)
    comparisons = []
    for index, first in enumerate(methods):
        for second in methods[index + 1 :]:
            for metric, higher in COMPARED.items():
                a, b = values[first][metric], values[second][metric]
                # seeds 0 .. n-1 of each: a method with fewer learnings shares its first seeds
                shared = zip(a, b, strict=False)
                pairs = [(x, y) for x, y in shared if x is not None and y is not None]
                differences = np.array([x - y for x, y in pairs], dtype=float)
                mean, low, high = bootstrap_interval(differences, samples, confidence)
                p_value = sign_flip_p_value(differences)
                better = "-"
                if p_value < 1.0 - confidence and mean != 0:
                    better = first if (mean > 0) == higher else second
                comparisons.append(
                    Comparison(first, second, metric, len(pairs), mean, low, high, better, p_value)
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
        }
    return values


def paper_ordering(comparisons: Sequence[Comparison]) -> dict[str, Any]:
    """Whether DTA >= CADRL > NRS holds, per metric, at the test's level (5 %).

    Returns:
        ``{metric: {"dta >= none": bool, "dta > none": bool, "none > nrs": bool, "holds":
        bool}}`` for the metrics where the experiment has the methods ``dta``, ``none`` and
        ``nrs``; empty otherwise. ``dta >= none``: CADRL is not detected better (a difference
        the test cannot tell from 0 counts as ``>=``); ``dta > none``: DTA is detected
        better; ``none > nrs``: CADRL is detected better; ``holds``: the first and the last.
    """
    found = {(c.first, c.second, c.metric): c for c in comparisons}

    def favoured(a: str, b: str, metric: str) -> str | None:
        comparison = found.get((a, b, metric)) or found.get((b, a, metric))
        return None if comparison is None else comparison.better

    verdict: dict[str, Any] = {}
    for metric in COMPARED:
        dta_none = favoured("dta", "none", metric)
        none_nrs = favoured("none", "nrs", metric)
        if dta_none is None or none_nrs is None:
            continue
        first = dta_none != "none"
        second = none_nrs == "none"
        verdict[metric] = {
            "dta >= none": first,
            "dta > none": dta_none == "dta",
            "none > nrs": second,
            "holds": first and second,
        }
    return verdict


def comparisons_markdown(
    comparisons: Sequence[Comparison],
    labels: Mapping[str, str],
    confidence: float = CONFIDENCE,
) -> str:
    """The comparisons as a Markdown table, then the paper's ordering per metric."""
    percent = f"{confidence:.0%}"
    level = f"{1.0 - confidence:.0%}"
    lines = [
        f"| A | B | metric | seeds | mean of A - B | {percent} interval | p | favours |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in comparisons:
        interval = "n/a" if not np.isfinite(c.low) else f"[{c.low:.3g}, {c.high:.3g}]"
        difference = "n/a" if not np.isfinite(c.difference) else f"{c.difference:.3g}"
        p_value = "n/a" if not np.isfinite(c.p_value) else f"{c.p_value:.3g}"
        favours = labels.get(c.better, c.better)
        lines.append(
            f"| {labels.get(c.first, c.first)} | {labels.get(c.second, c.second)} | {c.metric} "
            f"| {c.pairs} | {difference} | {interval} | {p_value} | {favours} |"
        )
    lines.append("")
    lines.append(
        "Paired over seeds (learning i of each method has seed i). p: two-sided p-value of the "
        "paired sign-flip test (exact: every assignment of signs to the differences); a "
        f"difference is detected, and the method it favours named, when p < {level}. The "
        f"interval: percentile bootstrap of the mean difference, {BOOTSTRAP_SAMPLES} resamples, "
        f"{percent} two-sided (its size; with few seeds it is too narrow to decide by). "
        "first_reach: the first training episode whose running mean of total reward reaches "
        "the threshold (lower is better; never reached counts as the learning's RL episodes)."
    )
    for metric, verdict in paper_ordering(comparisons).items():
        lines.append(
            f"- {metric}: the paper's ordering DTA >= CADRL > NRS "
            f"{'holds' if verdict['holds'] else 'does not hold'} at {percent} "
            f"(DTA >= CADRL, i.e. CADRL not detected better: "
            f"{'yes' if verdict['dta >= none'] else 'no'}; DTA detected better than CADRL: "
            f"{'yes' if verdict['dta > none'] else 'no'}; CADRL detected better than NRS: "
            f"{'yes' if verdict['none > nrs'] else 'no'})."
        )
    return "\n".join(lines) + "\n"
