"""``crowdnav-pz merge SRC... --out DEST``: experiments run in pieces (other seeds, sessions or
machines) as one published experiment directory of small records
(:mod:`crowdnav_pz.experiment.merge`)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Register ``merge`` (importing nothing of the learner: ``--help`` stays fast)."""
    parser = commands.add_parser(
        "merge",
        help="merge experiment directories of the same settings over other seeds into one",
        description="Merge experiment directories that differ only in their seeds (reproduce "
        "--first-seed/--learnings, on other sessions or machines; earlier merged directories "
        "too) into one experiment directory that keeps, per learning, config.json, "
        "evaluation.json, eval.csv, provenance.json and a training summary (learning.json), "
        "then its tables, comparisons and efficiency files. Seeds where a method has not "
        "finished are left out and listed; the same seed with other bytes in two sources is "
        "refused, naming their machine types.",
    )
    parser.add_argument("sources", type=Path, nargs="+", metavar="SRC", help="experiment dirs")
    parser.add_argument(
        "--out", type=Path, required=True, help="the merged directory (empty, or one of SRC)"
    )
    parser.add_argument(
        "--index",
        action="store_true",
        help="also rewrite index.csv next to --out: one row (world, method, seed, path) per "
        "learning of every experiment directory there",
    )


def merge_main(namespace: argparse.Namespace) -> int:
    """Run ``merge``."""
    from crowdnav_pz.experiment.merge import merge_experiments, write_index
    from crowdnav_pz.files.atomic import check_output_directory

    out = check_output_directory(namespace.out)
    for source in namespace.sources:
        if not source.is_dir():
            raise ValueError(f"{source} is not a directory")
    report = merge_experiments(namespace.sources, out)
    seeds = report.seeds
    print(f"{out}: seeds {seeds.start}..{seeds.stop - 1} ({len(seeds)} per method) merged")
    if report.left_out:
        seeds_left = sorted({seed for _, seed in report.left_out})
        shown = ", ".join(f"{m} seed {s}" for m, s in report.left_out[:6])
        more = f" and {len(report.left_out) - 6} more" if len(report.left_out) > 6 else ""
        print(
            f"  left out: {len(report.left_out)} learning(s) of seeds {seeds_left[0]}.."
            f"{seeds_left[-1]}, where a method has not finished ({shown}{more})"
        )
    if namespace.index:
        print(f"{write_index(out.parent)}: index rewritten")
    return 0
