"""``crowdnav-pz screen``: the screening ladder of worlds (:mod:`crowdnav_pz.experiment.screening`).

Each cell is one ``reproduce`` experiment in ``OUT/<cell>``; running the command again resumes
every cell where it stopped (finished learnings are kept). When every chosen cell has finished,
``OUT/screening.md`` and ``OUT/screening.csv`` say which cells qualify.

Exit status: 0 when the table is written; 1 when a learning failed; 130 after Ctrl-C (run the
same command again to continue); 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from crowdnav_pz.files.atomic import check_output_directory

DEFAULT_LEARNINGS = 8
"""Learnings per cell and method (seeds 0..N-1)."""
DEFAULT_TEST_EPISODES = 100
"""Greedy test episodes per learning (the evaluations during training decide the screening)."""


def add_parser(commands: argparse._SubParsersAction) -> None:
    """Register ``screen``."""
    from crowdnav_pz.experiment.screening import EVAL_EPISODES, EVAL_EVERY, LADDER, QUALIFIES

    parser = commands.add_parser(
        "screen",
        help="screen a ladder of worlds for ones where learning is neither instant nor impossible",
        description=f"Run CADRL (or --methods) in every cell of the ladder and tabulate which "
        f"cells qualify ({QUALIFIES}). Cells: {', '.join(LADDER)}.",
    )
    parser.add_argument("--out", type=Path, required=True, help="screening directory")
    parser.add_argument(
        "--cells",
        default=",".join(LADDER),
        help="comma-separated cells, in table order (default: all)",
    )
    parser.add_argument(
        "--methods", default="none", help="comma-separated methods (default: none, CADRL)"
    )
    parser.add_argument(
        "--learnings", type=int, default=DEFAULT_LEARNINGS, help="learnings per cell (default 8)"
    )
    parser.add_argument(
        "--test-episodes",
        type=int,
        default=DEFAULT_TEST_EPISODES,
        help=f"greedy test episodes per learning (default {DEFAULT_TEST_EPISODES})",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="RL episodes per learning (default 1001, the paper's; fewer for a smoke run)",
    )
    parser.add_argument(
        "--eval-every",
        type=int,
        default=EVAL_EVERY,
        help=f"RL episodes between evaluations during training (default {EVAL_EVERY})",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=EVAL_EPISODES,
        help=f"held-out scenarios per evaluation (default {EVAL_EPISODES})",
    )
    parser.add_argument("--workers", type=int, default=None, help="learnings at once")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def screen_main(namespace: argparse.Namespace) -> int:
    """Run ``screen``."""
    from crowdnav_pz.experiment.backends import ExperimentInterrupted
    from crowdnav_pz.experiment.runner import run_experiment
    from crowdnav_pz.experiment.screening import (
        LADDER,
        cell_args,
        screening_markdown,
        screening_row,
        write_screening,
    )

    cells = [c.strip() for c in namespace.cells.split(",") if c.strip()]
    unknown = [c for c in cells if c not in LADDER]
    if not cells or unknown:
        raise ValueError(
            f"--cells {namespace.cells!r}: {unknown[0] if unknown else 'none given'} is not a "
            f"cell; accepted: {', '.join(LADDER)}"
        )
    methods = tuple(m.strip() for m in namespace.methods.split(",") if m.strip())
    if "none" not in methods:
        raise ValueError(f"--methods {namespace.methods!r} must include none (CADRL decides)")
    out = check_output_directory(namespace.out)
    plans = [
        cell_args(
            out,
            cell,
            learnings=namespace.learnings,
            methods=methods,
            test_episodes=namespace.test_episodes,
            episodes=namespace.episodes,
            eval_every=namespace.eval_every,
            eval_episodes=namespace.eval_episodes,
            workers=namespace.workers,
            progress=not namespace.no_progress,
        )
        for cell in cells
    ]  # every cell's settings checked before any work
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for cell, args in zip(cells, plans, strict=True):
        print(f"crowdnav-pz screen: cell {cell} in {args.out}", flush=True)
        try:
            report, result = run_experiment(args)
        except ExperimentInterrupted:
            print(
                f"crowdnav-pz screen: interrupted in cell {cell}; run the same command to continue",
                file=sys.stderr,
            )
            return 130
        if result is None:
            for name, error in report.failed:
                print(f"crowdnav-pz screen: learning {name} failed: {error}", file=sys.stderr)
            return 1
        rows.append(screening_row(cell, args.out))
    write_screening(out, rows)
    print(screening_markdown(rows), end="")
    print(f"screening directory: {out} (screening.md, screening.csv, one folder per cell)")
    return 0
