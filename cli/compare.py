"""``crowdnav-pz compare DIR...``: an experiment's tables and comparisons recomputed from its
committed records (``results.json``, ``experiment.json``), no run directories needed."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Register ``compare`` (importing nothing of the learner: ``--help`` stays fast)."""
    parser = commands.add_parser(
        "compare",
        help="recompute an experiment's tables and paired comparisons from its results.json",
        description="Recompute every number of the tables and comparisons of each experiment "
        "directory from its results.json and experiment.json, writing table.md, table.csv, "
        "results.json, comparisons.md and comparisons.json again (the learning curves stay "
        "as they are), efficiency.json and efficiency.md from the learnings' eval.csv, and "
        "print the paper's ordering; a screening directory: each of its cells, then its table.",
    )
    parser.add_argument("folders", type=Path, nargs="+", metavar="DIR", help="experiment dirs")


def compare_main(namespace: argparse.Namespace) -> int:
    """Run ``compare``."""
    from crowdnav_pz.experiment.comparisons import paper_ordering
    from crowdnav_pz.experiment.records import (
        aggregate_from_records,
        rewrite_screening,
        rewrite_tables,
    )
    from crowdnav_pz.files.atomic import check_output_directory

    folders = []
    for folder in map(check_output_directory, namespace.folders):
        if (folder / "screening.csv").exists():  # a screening directory: each of its cells
            with (folder / "screening.csv").open(newline="") as handle:
                folders += [folder / row["cell"] for row in csv.DictReader(handle)]
        else:
            folders.append(folder)
    for folder in folders:
        aggregate_from_records(folder)  # every folder checked before any is written
    for folder in folders:
        rewrite_tables(folder)
        ordering = paper_ordering(aggregate_from_records(folder).comparisons)
        print(f"{folder}: tables rewritten")
        for metric, verdict in ordering.items():
            print(
                f"  {metric}: DTA >= CADRL > NRS {verdict['ordering']} (DTA vs CADRL: "
                f"{verdict['dta vs none']}; CADRL vs NRS: {verdict['none vs nrs']})"
            )
    for folder in map(check_output_directory, namespace.folders):
        if rewrite_screening(folder):
            print(f"{folder}: screening table rewritten")
    return 0
