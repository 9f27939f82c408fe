"""Merging experiments run in pieces (other seeds, other sessions, other machines) into one
published experiment directory whose records are small enough to commit.

A sweep too long for one sitting runs as several ``reproduce`` directories of the same
settings over other seeds (``--first-seed``, ``--learnings``); :func:`merge_experiments` takes
them, and earlier merged directories, and writes one experiment directory that holds, per
learning, only what its numbers come from (:data:`PUBLISHED_FILES`):

* ``config.json``, ``evaluation.json`` and ``eval.csv`` as the run wrote them, and its
  ``provenance.json`` when it has one (where and on what machine type it ran);
* ``learning.json`` (:func:`learning_summary`): the RL episodes, environment steps and
  outcomes of training, and the first episode whose running mean of the training return
  reaches the experiment's threshold (from ``episodes.csv``, which is not kept).

Then ``results.json`` from those records and every table from it
(:func:`crowdnav_pz.experiment.records.rewrite_tables`: what ``crowdnav-pz compare`` recomputes).

What is refused, with a ``ValueError`` naming the directory and the setting: sources whose
settings differ in anything but their seeds, or whose aggregation settings differ; a learning
run with other settings than its experiment's; a seed present in two sources with different
files (the same seed gives the same bytes on one machine type only: the message names both
machine types); seeds that leave a gap. Seeds where some method has not finished are left out
(and named in the returned report), so that a sweep interrupted mid-seed merges its finished
seeds.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crowdnav_pz.agents.training.provenance import PROVENANCE_FILE, read_provenance
from crowdnav_pz.agents.training.rundir import (
    CONFIG_FILE,
    EVAL_FILE,
    EVALUATION_FILE,
    read_episodes,
    read_evaluation,
)
from crowdnav_pz.experiment.plan import (
    ExperimentConfig,
    experiment_record,
    read_aggregation,
    read_experiment,
    run_name,
)
from crowdnav_pz.experiment.statistics import Aggregate, first_reach, method_summary
from crowdnav_pz.files.atomic import atomic_open, holds_files
from crowdnav_pz.files.checked_json import read_json, write_json

SUMMARY_FILE = "learning.json"
"""A published learning's training summary (:func:`learning_summary`)."""
SUMMARY_FORMAT = 1
"""Version of ``learning.json``'s layout."""
PUBLISHED_FILES: tuple[str, ...] = (CONFIG_FILE, EVALUATION_FILE, EVAL_FILE, SUMMARY_FILE)
"""What a published learning keeps (and ``provenance.json`` when the run has one)."""
_OUTCOMES = ("success", "collision", "timeout")


@dataclass(frozen=True)
class MergeReport:
    """What :func:`merge_experiments` wrote and left out."""

    out: Path
    """The merged experiment directory."""
    seeds: range
    """The merged seeds (every method has each)."""
    left_out: tuple[tuple[str, int], ...]
    """``(method, seed)`` of learnings not finished (their seeds are left out)."""


def learning_summary(run_dir: Path, window: int, threshold: float) -> dict[str, Any]:
    """A finished learning's training summary: ``learning.json`` when the directory holds one
    (a published learning; refused when it was made for another ``window``/``threshold``),
    else from its ``episodes.csv`` (checked against its checkpoint)::

        {"format": 1, "rl_episodes": 1001, "env_steps": 61234,
         "outcomes": {"success": 612, "collision": 40, "timeout": 349},
         "first_reach": {"window": 20, "threshold": 0.08, "episode": 83}}

    ``first_reach.episode`` is null when the running mean never reaches the threshold.
    """
    run_dir = Path(run_dir)
    path = run_dir / SUMMARY_FILE
    if path.exists():
        summary = read_json(path)
        reach = summary.get("first_reach") if isinstance(summary, dict) else None
        if summary.get("format") != SUMMARY_FORMAT or not isinstance(reach, dict):
            raise ValueError(f"{path}: not a learning summary (format {SUMMARY_FORMAT})")
        if (reach.get("window"), reach.get("threshold")) != (window, threshold):
            raise ValueError(
                f"{path}: first_reach is for window {reach.get('window')}, threshold "
                f"{reach.get('threshold')}; this merge aggregates with window {window}, "
                f"threshold {threshold}"
            )
        return summary
    rows = read_episodes(run_dir)
    source = run_dir / "episodes.csv"
    try:
        returns = [float(row["return"]) for row in rows]
        steps = sum(int(row["steps"]) for row in rows)
        outcomes = [row["outcome"] for row in rows]
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{source}: not a number ({error})") from None
    return {
        "format": SUMMARY_FORMAT,
        "rl_episodes": len(rows),
        "env_steps": steps,
        "outcomes": {name: outcomes.count(name) for name in _OUTCOMES},
        "first_reach": {
            "window": window,
            "threshold": threshold,
            "episode": first_reach(returns, window, threshold),
        },
    }


@dataclass(frozen=True)
class _Learning:
    method: str
    seed: int
    source: Path
    files: Mapping[str, bytes]
    summary: Mapping[str, Any]
    evaluation: Mapping[str, Any]
    machine: str
    """Its last start's ``cpu_capability`` (``unrecorded`` without provenance.json)."""


def _settings(experiment: ExperimentConfig) -> dict[str, Any]:
    """The settings that must agree between merged pieces (all but the seeds)."""
    data = dataclasses.asdict(experiment)
    for name in ("first_seed", "learnings"):
        del data[name]
    return data


def _read_learning(
    experiment: ExperimentConfig, method: str, seed: int, run_dir: Path, aggregation: Mapping
) -> _Learning | None:
    """A learning's published files, or None when it has not finished."""
    if not (run_dir / EVALUATION_FILE).exists():
        return None
    evaluation = read_evaluation(run_dir / EVALUATION_FILE)
    config = read_json(run_dir / CONFIG_FILE)
    wanted = experiment.train_config(method, seed).to_dict()
    if not isinstance(config, dict) or config.get("train") != wanted:
        raise ValueError(
            f"{run_dir / CONFIG_FILE}: not the settings of {method} seed {seed} in this experiment"
        )
    summary = learning_summary(run_dir, aggregation["window"], aggregation["threshold"])
    files = {name: (run_dir / name).read_bytes() for name in (CONFIG_FILE, EVALUATION_FILE)}
    if (run_dir / EVAL_FILE).exists():
        files[EVAL_FILE] = (run_dir / EVAL_FILE).read_bytes()
    machine = "unrecorded"
    if (run_dir / PROVENANCE_FILE).exists():
        starts = read_provenance(run_dir / PROVENANCE_FILE)  # checked
        files[PROVENANCE_FILE] = (run_dir / PROVENANCE_FILE).read_bytes()
        machine = str(starts[-1].get("cpu_capability", machine)) if starts else machine
    return _Learning(method, seed, run_dir, files, summary, evaluation, machine)


def _same(a: _Learning, b: _Learning) -> bool:
    keys = (CONFIG_FILE, EVALUATION_FILE, EVAL_FILE)
    return all(a.files.get(k) == b.files.get(k) for k in keys) and a.summary == b.summary


def merge_experiments(sources: Sequence[Path], out: Path) -> MergeReport:
    """Merge the experiment directories ``sources`` into ``out`` (see the module docstring).

    ``out`` may be one of the sources (a published directory grows by the new seeds); else it
    must be empty or absent. Everything is read and checked before anything is written.
    """
    sources = [Path(source) for source in sources]
    out = Path(out)
    if not sources:
        raise ValueError("name at least one experiment directory to merge")
    base: dict[str, Any] | None = None
    aggregation: dict[str, Any] | None = None
    first: ExperimentConfig | None = None
    found: dict[tuple[str, int], _Learning] = {}
    unfinished: set[tuple[str, int]] = set()
    for source in sources:
        experiment = read_experiment(source)
        if experiment is None:
            raise ValueError(f"{source}: no experiment.json (not an experiment directory)")
        stored = read_aggregation(source)
        if base is None:
            base, aggregation, first = _settings(experiment), stored, experiment
        elif _settings(experiment) != base:
            other = _settings(experiment)
            differing = [k for k in base if base[k] != other[k]]
            raise ValueError(
                f"{source}: another experiment's settings than {sources[0]} "
                f"({', '.join(f'{k}: {other[k]!r} vs {base[k]!r}' for k in differing)})"
            )
        elif stored != aggregation:
            raise ValueError(f"{source}: aggregation {stored} differs from {aggregation}")
        for seed in experiment.seeds:
            for method in experiment.methods:
                run_dir = source / "runs" / run_name(method, seed)
                learning = _read_learning(experiment, method, seed, run_dir, stored)
                if learning is None:
                    unfinished.add((method, seed))
                    continue
                known = found.get((method, seed))
                if known is not None and not _same(known, learning):
                    raise ValueError(
                        f"{method} seed {seed} differs between {known.source} (machine type "
                        f"{known.machine}) and {learning.source} (machine type "
                        f"{learning.machine}); keep one of them"
                    )
                found[(method, seed)] = learning
    assert first is not None and aggregation is not None
    methods = first.methods
    seeds = sorted({seed for _, seed in found} | {seed for _, seed in unfinished})
    complete = [s for s in seeds if all((m, s) in found for m in methods)]
    if not complete:
        raise ValueError(f"no seed has every method finished in {', '.join(map(str, sources))}")
    gaps = sorted(set(range(complete[0], complete[-1] + 1)) - set(complete))
    if gaps:
        raise ValueError(
            f"the finished seeds leave a gap: {', '.join(map(str, gaps))} missing between "
            f"{complete[0]} and {complete[-1]}; finish them first"
        )
    left_out = tuple(
        sorted((m, s) for m in methods for s in seeds if s not in complete and (m, s) in found)
        + sorted(unfinished)
    )
    if holds_files(out) and out.resolve() not in {source.resolve() for source in sources}:
        raise ValueError(f"--out {out} is not empty and is not one of the merged directories")
    merged = dataclasses.replace(first, first_seed=complete[0], learnings=len(complete))
    _write(out, merged, aggregation, [found[(m, s)] for s in complete for m in methods])
    return MergeReport(out, merged.seeds, left_out)


def _write(
    out: Path,
    experiment: ExperimentConfig,
    aggregation: Mapping[str, Any],
    learnings: Iterable[_Learning],
) -> None:
    from crowdnav_pz.experiment.efficiency_report import write_efficiency
    from crowdnav_pz.experiment.records import committed_eval_curve, rewrite_tables
    from crowdnav_pz.experiment.reports import results_record

    learnings = list(learnings)
    out.mkdir(parents=True, exist_ok=True)
    for learning in learnings:
        run_dir = out / "runs" / run_name(learning.method, learning.seed)
        run_dir.mkdir(parents=True, exist_ok=True)
        for name, data in learning.files.items():
            with atomic_open(run_dir / name, "wb") as handle:
                handle.write(data)
        write_json(run_dir / SUMMARY_FILE, dict(learning.summary))
    window, threshold = int(aggregation["window"]), float(aggregation["threshold"])
    write_json(out / "experiment.json", experiment_record(experiment, window, threshold))
    summaries = []
    for method in experiment.methods:
        own = [
            (out / "runs" / run_name(method, run.seed), run.evaluation,
             run.summary["rl_episodes"], run.summary["first_reach"]["episode"])
            for run in learnings
            if run.method == method
        ]  # fmt: skip
        label = experiment.method_label(method)
        summaries.append(method_summary(method, label, own, experiment.is_paper_world))
    result = Aggregate(window, threshold, tuple(summaries), (), (), experiment.preset)
    write_json(out / "results.json", results_record(result, base=out))
    rewrite_tables(out)
    if all(EVAL_FILE in learning.files for learning in learnings):  # the efficiency plots too
        curves = {
            method: [committed_eval_curve(out / path) for path in summary.run_dirs]
            for method, summary in zip(experiment.methods, summaries, strict=True)
        }
        labels = {method: experiment.method_label(method) for method in experiment.methods}
        write_efficiency(curves, out, labels)


INDEX_COLUMNS: tuple[str, ...] = ("world", "method", "seed", "path")
"""The columns of an evidence index (:func:`write_index`)."""


def write_index(root: Path) -> Path:
    """``root/index.csv``: one row per learning of every experiment directory directly under
    ``root`` (``world`` is the directory's name, ``path`` the learning's folder relative to
    ``root``), worlds in name order, each in its table order, seed by seed; atomically."""
    root = Path(root)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(INDEX_COLUMNS)
    for folder in sorted(p for p in root.iterdir() if (p / "experiment.json").is_file()):
        experiment = read_experiment(folder)
        assert experiment is not None
        for seed in experiment.seeds:
            for method in experiment.methods:
                path = Path(folder.name) / "runs" / run_name(method, seed)
                if not (root / path / EVALUATION_FILE).exists():
                    raise ValueError(f"{root / path}: listed by {folder} but not published")
                writer.writerow([folder.name, method, seed, path.as_posix()])
    with atomic_open(root / "index.csv") as handle:
        handle.write(buffer.getvalue())
    return root / "index.csv"
