"""The experiment runner: one call from settings to an experiment directory with its reports.

:func:`run_experiment` takes a :class:`~crowdnav_pz.experiment.plan.ReproduceArgs` (already
resolved against the directory: :func:`~crowdnav_pz.experiment.plan.resolve_experiment`) and

1. creates the experiment directory, removes temporaries left by a writer killed before its
   rename, and writes ``experiment.json`` when it has none (first, so that the directory is an
   experiment from then on; :mod:`crowdnav_pz.experiment.plan`);
2. runs every learning without ``evaluation.json`` on the backend the arguments name
   (:mod:`crowdnav_pz.experiment.backends`), printing one line on stderr first when
   ``progress`` is set;
3. when every learning has finished, aggregates the run directories
   (:mod:`crowdnav_pz.experiment.statistics`) and writes the tables and curves
   (:mod:`crowdnav_pz.experiment.reports`).

A finished experiment run again only aggregates again; the outputs are byte-identical.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from crowdnav_pz.experiment.backends import (
    ExecutionReport,
    execute,
    group_learnings,
    learnings,
    make_backend,
)
from crowdnav_pz.experiment.efficiency_report import read_curves, write_efficiency
from crowdnav_pz.experiment.plan import ReproduceArgs, experiment_record
from crowdnav_pz.experiment.reports import write_outputs
from crowdnav_pz.experiment.statistics import Aggregate, aggregate
from crowdnav_pz.experiment.verdict import write_verdict
from crowdnav_pz.files.atomic import remove_stale_temporaries
from crowdnav_pz.files.checked_json import write_json


def run_experiment(args: ReproduceArgs) -> tuple[ExecutionReport, Aggregate | None]:
    """Write ``experiment.json``, run the missing learnings, aggregate if every one finished.

    Returns the report and the aggregate (None when a learning failed or is unfinished). Raises
    :class:`~crowdnav_pz.experiment.backends.ExperimentInterrupted` after Ctrl-C.
    """
    args.out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(args.out)  # left by a writer killed before its rename
    record_path = args.out / "experiment.json"
    if not record_path.exists():  # first, so that the directory is an experiment from now on
        write_json(record_path, experiment_record(args.experiment, args.window, args.threshold))
    args.runs_dir.mkdir(exist_ok=True)
    every = learnings(args)
    pending = [learning for learning in every if not learning.finished]
    report = ExecutionReport()
    if pending:
        backend = make_backend(args, len(group_learnings(pending, args.seeds_per_process)))
        if args.progress:
            print(
                f"crowdnav-pz reproduce: {len(every)} learnings, {len(every) - len(pending)} "
                f"finished, {len(pending)} to run ({args.backend}, {backend.slots} at once)",
                file=sys.stderr,
            )
        try:
            report = execute(
                pending,
                backend,
                progress=args.progress,
                total=len(every),
                seeds_per_process=args.seeds_per_process,
            )
        finally:
            backend.close()
    if report.failed or any(not learning.finished for learning in every):
        return report, None
    runs: dict[str, list[Path]] = {method: [] for method in args.experiment.methods}
    for learning in every:  # seed by seed, so each method's runs are in seed order
        runs[learning.method].append(learning.run_dir)
    experiment = args.experiment
    labels = {method: experiment.method_label(method) for method in experiment.methods}
    result = aggregate(runs, args.window, args.threshold, experiment.is_paper_world, labels)
    result = dataclasses.replace(result, preset=experiment.preset)
    write_outputs(result, args.out)
    curves = read_curves(runs)  # None when a learning ran without evaluations (eval_every=0)
    if curves is not None:
        write_efficiency(curves, args.out, labels)
        write_verdict(args.out)
    return report, result
