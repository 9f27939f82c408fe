"""An experiment's tables recomputed from its committed records, without its run directories.

``results.json`` keeps every per-learning number the tables show (each metric's value per
learning, each learning's first-reach episode or ``null``) and ``experiment.json`` the
budget where a learning that never reaches the threshold is censored. :func:`aggregate_from_records`
rebuilds the :class:`~crowdnav_pz.experiment.statistics.Aggregate` from them (without the
learning curves, which need ``episodes.csv``), and :func:`rewrite_tables` writes
:data:`TABLE_FILES` again from it: what ``crowdnav-pz compare DIR...`` does, and what the test
of the committed results (``tests/experiment/test_committed_results.py``) checks byte for byte.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_pz.agents.training.rundir import EVAL_FILE
from crowdnav_pz.experiment.comparisons import compare_methods, values_from_results
from crowdnav_pz.experiment.efficiency import EvalCurve, check_curve, efficiency_report
from crowdnav_pz.experiment.efficiency_report import REPORT_REPS, write_efficiency_tables
from crowdnav_pz.experiment.plan import read_experiment
from crowdnav_pz.experiment.reports import results_record, write_tables
from crowdnav_pz.experiment.screening import screening_row, write_screening
from crowdnav_pz.experiment.statistics import Aggregate, MethodSummary, Statistic
from crowdnav_pz.experiment.survival import median_time
from crowdnav_pz.experiment.verdict import write_verdict
from crowdnav_pz.files.checked_json import read_json

TABLE_FILES: tuple[str, ...] = (
    "table.md",
    "table.csv",
    "results.json",
    "comparisons.md",
    "comparisons.json",
)
"""The files :func:`rewrite_tables` writes (the curves and their plots stay as they are)."""


def _field(source: Path, record: Mapping[str, Any], key: str, kind: type) -> Any:
    value = record.get(key)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ValueError(f"{source}: {key}={value!r} must be a {kind.__name__}")
    return value


def _summary(source: Path, method: str, entry: Mapping[str, Any], budget: int) -> MethodSummary:
    where = f"{source}: methods.{method}"
    if not isinstance(entry, dict):
        raise ValueError(f"{where} must be an object")
    metrics_record = _field(source, entry, "metrics", dict)
    metrics = {}
    for key, value in metrics_record.items():
        values = value.get("values") if isinstance(value, dict) else None
        if not isinstance(values, list) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in values
        ):
            raise ValueError(f"{where}.metrics.{key}.values must be a list of numbers")
        metrics[key] = Statistic.of(values)
    reach = entry.get("first_reach")
    episodes = reach.get("episodes") if isinstance(reach, dict) else None
    if not isinstance(episodes, list) or not all(
        e is None or (isinstance(e, int) and not isinstance(e, bool) and 0 <= e < budget)
        for e in episodes
    ):
        raise ValueError(
            f"{where}.first_reach.episodes must list an episode in [0, {budget}) or null "
            "per learning"
        )
    censored = [float(budget if e is None else e) for e in episodes]
    paper = {key: value["paper"] for key, value in metrics_record.items() if "paper" in value}
    runs = _field(source, entry, "runs", list)
    return MethodSummary(
        method=method,
        label=str(_field(source, entry, "label", str)),
        run_dirs=tuple(Path(path) for path in runs),
        metrics=metrics,
        first_reach=tuple(episodes),
        reach=Statistic.of(censored),
        paper=paper or None,
        reach_median=median_time(censored, [e is not None for e in episodes]),
    )


def aggregate_from_records(folder: Path) -> Aggregate:
    """The tables' :class:`Aggregate` of the experiment in ``folder`` from its
    ``results.json`` and ``experiment.json`` (no learning curves).

    Raises:
        ValueError: a record is missing, damaged (checksums) or malformed (naming the file
            and field).
    """
    folder = Path(folder)
    experiment = read_experiment(folder)
    if experiment is None:
        raise ValueError(f"{folder}: no experiment.json (not an experiment directory)")
    source = folder / "results.json"
    if not source.exists():
        raise ValueError(f"{source}: missing (the experiment has not been aggregated)")
    record = read_json(source)
    methods = _field(source, record, "methods", dict)
    if set(methods) != set(experiment.methods):
        raise ValueError(
            f"{source}: methods {sorted(methods)}; experiment.json has {list(experiment.methods)}"
        )
    ordered = {method: methods[method] for method in experiment.methods}  # table order
    summaries = tuple(
        _summary(source, method, entry, experiment.episodes) for method, entry in ordered.items()
    )
    values = values_from_results({**record, "methods": ordered}, experiment.episodes)
    comparisons = compare_methods(values)
    return Aggregate(
        window=int(_field(source, record, "window", int)),
        threshold=float(_field(source, record, "threshold", float)),
        summaries=summaries,
        curves=(),
        comparisons=comparisons,
        preset=experiment.preset,
    )


def committed_eval_curve(run_dir: Path) -> EvalCurve:
    """A learning's evaluation curve from its committed ``eval.csv`` alone (the run's
    checkpoint, which :func:`crowdnav_pz.experiment.efficiency.read_eval_curve` checks it
    against, is not committed)."""
    path = Path(run_dir) / EVAL_FILE
    try:
        with path.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
        episodes = np.array([int(row["episode"]) for row in rows])
        success = np.array([float(row["success"]) for row in rows])
    except (OSError, KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{path}: not a readable eval.csv ({error})") from None
    return check_curve(episodes, success)


def rewrite_efficiency(folder: Path, result: Aggregate) -> list[Path]:
    """``efficiency.json`` and ``efficiency.md`` again from every learning's committed
    ``eval.csv`` (none when a learning has none: the experiment ran without evaluations)."""
    folder = Path(folder)
    runs = {s.method: [folder / path for path in s.run_dirs] for s in result.summaries}
    if any(not (path / EVAL_FILE).exists() for paths in runs.values() for path in paths):
        return []
    curves = {method: [committed_eval_curve(p) for p in paths] for method, paths in runs.items()}
    labels = {summary.method: summary.label for summary in result.summaries}
    write_efficiency_tables(efficiency_report(curves, reps=REPORT_REPS), folder, labels)
    return [folder / "efficiency.json", folder / "efficiency.md"]


def rewrite_screening(folder: Path) -> list[Path]:
    """``screening.md`` and ``screening.csv`` of a screening directory again from its cells'
    ``efficiency.json``, in the committed table's order (none without a ``screening.csv``)."""
    folder = Path(folder)
    table = folder / "screening.csv"
    if not table.exists():
        return []
    with table.open(newline="") as handle:
        cells = [row["cell"] for row in csv.DictReader(handle)]
    return write_screening(folder, [screening_row(cell, folder / cell) for cell in cells])


def rewrite_tables(folder: Path) -> list[Path]:
    """Write :data:`TABLE_FILES` of the experiment in ``folder`` again from its records, each
    atomically, its efficiency files from the learnings' ``eval.csv`` when they have them, and
    then its ``verdict.md`` (:mod:`crowdnav_pz.experiment.verdict`); return their paths."""
    folder = Path(folder)
    result = aggregate_from_records(folder)
    written = write_tables(result, folder, _with_runs(results_record(result), result))
    written += rewrite_efficiency(folder, result)
    verdict = write_verdict(folder)  # from efficiency.json and comparisons.json, when it has both
    return written + ([verdict] if verdict is not None else [])


def _with_runs(record: dict[str, Any], result: Aggregate) -> dict[str, Any]:
    """``results_record`` keeps the run directories as recorded (relative paths)."""
    for summary in result.summaries:
        record["methods"][summary.method]["runs"] = [str(path) for path in summary.run_dirs]
    return record
