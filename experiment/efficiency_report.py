"""The sample-efficiency files of an experiment, from its learnings' evaluation curves.

:func:`write_efficiency` writes, next to the other outputs of ``reproduce``, when every learning
has an ``eval.csv`` (:data:`EFFICIENCY_FILES`, each atomically):

* ``efficiency.json`` (checksummed JSON):
  :func:`~crowdnav_pz.experiment.efficiency.efficiency_report`;
* ``efficiency.md``: per method the area under the success curve, the final success and the
  RL episodes to success 0.9 (mean and IQM with 95 % stratified bootstrap intervals; censored
  learnings counted), then every ordered pair of methods: the probability of improvement with
  its interval, the paired mean difference, the sign-flip p-value and the smallest effect the
  seeds could detect at 80 % power;
* ``curves_eval_success.png``: each method's mean greedy success at every evaluation point,
  with a 95 % bootstrap band over its learnings;
* ``profiles_auc.png``: performance profiles of the area under the success curve (the share of
  learnings above each ``tau``), with pointwise 95 % bands;
* ``improvement_auc.png``: with CADRL (``none``) and another method, each other method's
  probability of improvement over CADRL on the area under the success curve, with its 95 %
  interval (0.5: no improvement).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_pz.agents.training.rundir import EVAL_FILE
from crowdnav_pz.experiment.efficiency import (
    CONFIDENCE,
    EvalCurve,
    efficiency_report,
    interval_estimates,
    learning_scores,
    performance_profile_band,
    read_eval_curve,
)
from crowdnav_pz.files.atomic import atomic_open
from crowdnav_pz.files.checked_json import write_json

EFFICIENCY_FILES: tuple[str, ...] = (
    "efficiency.json",
    "efficiency.md",
    "curves_eval_success.png",
    "profiles_auc.png",
    "improvement_auc.png",
)
"""What :func:`write_efficiency` writes (``improvement_auc.png`` only with CADRL and another
method)."""
REPORT_REPS = 5000
"""Bootstrap resamples of an experiment's efficiency report (reproduce and compare)."""
PROFILE_TAUS = np.linspace(0.0, 1.0, 51)
"""Thresholds of the performance profiles (area under the success curve)."""


def read_curves(runs: Mapping[str, Sequence[Path]]) -> dict[str, list[EvalCurve]] | None:
    """Every learning's evaluation curve by method, or None when one has no ``eval.csv``."""
    if any(not (Path(d) / EVAL_FILE).exists() for paths in runs.values() for d in paths):
        return None
    return {method: [read_eval_curve(d) for d in paths] for method, paths in runs.items()}


def _cell(estimate: Mapping[str, float], decimals: int = 3) -> str:
    return (
        f"{estimate['value']:.{decimals}f} [{estimate['low']:.{decimals}f}, "
        f"{estimate['high']:.{decimals}f}]"
    )


def efficiency_markdown(report: Mapping[str, Any], labels: Mapping[str, str]) -> str:
    """``efficiency.md`` of an :func:`efficiency_report`."""
    level = round(100 * float(report["confidence"]))
    lines = [
        "# Sample efficiency (greedy evaluation during training)",
        "",
        f"Per learning: AUC, the area under its evaluation success curve over the RL budget "
        f"(in [0, 1]); final, its last evaluation's success; reach 0.9, the RL episodes until "
        f"evaluation success first reached 0.9, as a share of the budget (censored learnings "
        f"count as the budget). Mean and IQM over learnings with {level} % stratified "
        f"bootstrap intervals ({report['reps']} resamples).",
        "",
        "| method | learnings | AUC mean | AUC IQM | final mean | final IQM "
        "| reach 0.9 (share of budget) IQM | never reached 0.9 |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for method, entry in report["methods"].items():
        reach = entry["reach_0.9"]
        lines.append(
            f"| {labels.get(method, method)} | {entry['learnings']} "
            f"| {_cell(entry['auc']['mean'])} | {_cell(entry['auc']['iqm'])} "
            f"| {_cell(entry['final']['mean'])} "
            f"| {_cell(entry['final']['iqm'])} | {_cell(reach['iqm'])} "
            f"| {reach['censored']} of {entry['learnings']} |"
        )
    lines += [
        "",
        "Every ordered pair, paired by seed: P(A > B), the probability that a learning of A "
        "scores higher than one of B (for reach: reaches sooner), with its interval; the mean "
        "paired difference A - B; the sign-flip test's p-value; MDE, the smallest mean "
        "difference a paired t-test at 5 % would detect with 80 % power at this spread and "
        "number of seeds.",
        "",
        "| A | B | metric | seeds | P(A > B) | mean A - B | p | MDE |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for pair in report["pairs"]:
        lines.append(
            f"| {labels.get(pair['a'], pair['a'])} | {labels.get(pair['b'], pair['b'])} "
            f"| {pair['metric']} | {pair['seeds']} "
            f"| {_cell(pair['probability_of_improvement'], 2)} "
            f"| {pair['mean_difference']:.3g} | {pair['p_value']:.3g} "
            f"| {pair['minimal_detectable_effect']:.3g} |"
        )
    return "\n".join(lines) + "\n"


def write_efficiency_tables(
    report: Mapping[str, Any], out: Path, labels: Mapping[str, str]
) -> None:
    """Write an :func:`efficiency_report` as ``efficiency.json`` and ``efficiency.md``."""
    write_json(Path(out) / "efficiency.json", report)
    with atomic_open(Path(out) / "efficiency.md") as handle:
        handle.write(efficiency_markdown(report, labels))


def write_efficiency(
    curves: Mapping[str, Sequence[EvalCurve]],
    out: Path,
    labels: Mapping[str, str],
    *,
    seed: int = 0,
    reps: int = REPORT_REPS,
) -> list[Path]:
    """Write :data:`EFFICIENCY_FILES` into ``out``; return their paths."""
    from crowdnav_pz.viz.plots import CurveBand, plot_curves, plot_intervals

    out = Path(out)
    report = efficiency_report(curves, seed=seed, reps=reps)
    write_efficiency_tables(report, out, labels)
    rng = np.random.default_rng(seed)
    success_bands, profile_bands = [], []
    for method, method_curves in curves.items():
        label = f"{labels.get(method, method)} (n={len(method_curves)})"
        points = method_curves[0].episodes
        same = [c for c in method_curves if np.array_equal(c.episodes, points)]
        table = np.stack([c.success for c in same])  # (learnings, points)
        low, high = np.empty(len(points)), np.empty(len(points))
        for index in range(len(points)):
            estimate = interval_estimates(table[:, index], rng, reps=reps)["mean"]
            low[index], high[index] = estimate.low, estimate.high
        success_bands.append(CurveBand.interval(label, points, table.mean(axis=0), low, high))
        auc = np.array([learning_scores(c).auc for c in method_curves])
        profile, low, high = performance_profile_band(auc, PROFILE_TAUS, rng, reps=reps)
        profile_bands.append(CurveBand.interval(label, PROFILE_TAUS, profile, low, high))
    level = round(100 * CONFIDENCE)
    plot_curves(
        out / "curves_eval_success.png",
        success_bands,
        ylabel="greedy success rate",
        xlabel="RL episode",
        title="Greedy success on the held-out scenarios during training",
        note=f"line: mean over learnings, band: {level} % bootstrap interval",
    )
    plot_curves(
        out / "profiles_auc.png",
        profile_bands,
        ylabel="share of learnings with AUC > tau",
        xlabel="tau (area under the success curve)",
        title="Performance profiles",
        note=f"band: pointwise {level} % stratified bootstrap interval",
    )
    rows = [
        (labels.get(pair["a"], pair["a"]), *(pair["probability_of_improvement"][key]
                                             for key in ("value", "low", "high")))
        for pair in report["pairs"]  # type: ignore[union-attr]
        if pair["b"] == "none" and pair["metric"] == "auc"
    ]  # fmt: skip
    if rows:
        plot_intervals(
            out / "improvement_auc.png",
            rows,
            xlabel="P(method > CADRL) on the area under the success curve",
            title="Probability of improvement over CADRL",
            reference=0.5,
            note=f"paired by seed; bar: {level} % bootstrap interval",
        )
    return [out / name for name in EFFICIENCY_FILES if (out / name).exists()]
