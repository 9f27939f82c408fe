"""``crowdnav-pz compare DIR...``: an experiment's tables and comparisons recomputed from its
committed records (``results.json``, ``experiment.json``), no run directories needed."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Register ``compare`` (importing nothing of the learner: ``--help`` stays fast)."""
    parser = commands.add_parser(
        "compare",
        help="recompute an experiment's tables and paired comparisons from its results.json",
        description="Recompute every number of the tables and comparisons of each experiment "
        "directory from its results.json and experiment.json, writing table.md, table.csv, "
        "results.json, comparisons.md and comparisons.json again (the learning curves stay "
        "as they are), and print the paper's ordering.",
    )
    parser.add_argument("folders", type=Path, nargs="+", metavar="DIR", help="experiment dirs")


def compare_main(namespace: argparse.Namespace) -> int:
    """Run ``compare``."""
    from crowdnav_pz.experiment.comparisons import paper_ordering
    from crowdnav_pz.experiment.records import aggregate_from_records, rewrite_tables
    from crowdnav_pz.files.atomic import check_output_directory

    folders = [check_output_directory(folder) for folder in namespace.folders]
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
    return 0
