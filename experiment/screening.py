"""Screening a ladder of worlds: where is learning neither instant nor impossible?

DTA can only show that it learns sooner where the base learner needs time: not where every
learning succeeds from its first RL episode (the robust preset in the paper's world), nor where
none does (the paper's protocol). :data:`LADDER` names cells of graded difficulty; each is one
``reproduce`` experiment (its own directory ``OUT/<cell>``, resumed where it stopped), by default
CADRL alone with 8 learnings. :func:`screening_rows` then reads each cell's ``efficiency.json``
and says whether it *qualifies* as a world to compare methods in (:data:`QUALIFIES`): CADRL's
mean final evaluation success lies in [0.2, 0.9], or its RL episodes to success 0.9 spread over
more than 100 episodes across learnings (the range, censored learnings at the budget).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crowdnav_pz.experiment.plan import ReproduceArgs, resolve_experiment
from crowdnav_pz.files.atomic import atomic_open
from crowdnav_pz.files.checked_json import read_json

LADDER: Mapping[str, Mapping[str, Any]] = {
    "paper_store_timeouts": {"preset": "paper", "store_timeouts": True},
    "circle_crossing_1": {"preset": "robust", "scenario": "circle_crossing", "num_humans": 1},
    "circle_crossing_3": {"preset": "robust", "scenario": "circle_crossing", "num_humans": 3},
    "circle_crossing_5": {"preset": "robust", "scenario": "circle_crossing", "num_humans": 5},
    "robust_il0": {"preset": "robust", "il_episodes": 0},
    "robust_il30": {"preset": "robust", "il_episodes": 30},
    "robust_il300": {"preset": "robust", "il_episodes": 300},
    "crowdnav_reward": {"preset": "robust", "reward": "crowdnav"},
}
"""The screened cells: ``ExperimentConfig`` settings of each (the rest at their defaults:
1001 RL episodes, 500 test episodes unless the screening says fewer)."""
BASE_METHOD = "none"
"""The method whose learnings decide whether a cell qualifies (CADRL)."""
SUCCESS_RANGE = (0.2, 0.9)
"""Mean final success of the base method that qualifies a cell."""
REACH_SPREAD = 100
"""Range (RL episodes) of the base method's episodes to success 0.9 that qualifies a cell."""
QUALIFIES = (
    f"mean final success of CADRL in [{SUCCESS_RANGE[0]}, {SUCCESS_RANGE[1]}], or its RL "
    f"episodes to success 0.9 spread over more than {REACH_SPREAD}"
)
SCREENING_COLUMNS: tuple[str, ...] = (
    "cell",
    "settings",
    "learnings",
    "final_success_mean",
    "final_success_low",
    "final_success_high",
    "auc_iqm",
    "reach_0.9_min",
    "reach_0.9_max",
    "never_reached_0.9",
    "qualifies",
)
"""Columns of ``screening.csv``."""


EVAL_EVERY = 50
"""RL episodes between a screening learning's evaluations (training's default is 25)."""
EVAL_EPISODES = 50
"""Held-out scenarios per evaluation while screening (training's default is 100): screening
is cheap; with several humans the evaluations would otherwise cost more than the learning."""


def cell_args(
    out: Path,
    cell: str,
    *,
    learnings: int,
    methods: Sequence[str],
    test_episodes: int,
    workers: int | None,
    progress: bool,
    episodes: int | None = None,
    eval_every: int = EVAL_EVERY,
    eval_episodes: int = EVAL_EPISODES,
) -> ReproduceArgs:
    """The ``reproduce`` arguments of one cell in ``out / cell`` (resumed when it exists;
    refused when it holds other settings); ``episodes``: RL episodes per learning instead of
    the default 1001; ``eval_every`` / ``eval_episodes``: the evaluations during training."""
    if cell not in LADDER:
        raise ValueError(f"cell {cell!r} is not a screening cell; accepted: {', '.join(LADDER)}")
    requested = {
        **LADDER[cell],
        "methods": tuple(methods),
        "learnings": learnings,
        "test_episodes": test_episodes,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        **({} if episodes is None else {"episodes": episodes}),
    }
    folder = Path(out) / cell
    experiment, _ = resolve_experiment(folder, requested, resume=True)
    return ReproduceArgs(folder, experiment, resume=True, workers=workers, progress=progress)


@dataclass(frozen=True)
class ScreeningRow:
    """One cell's screening figures (the base method's learnings)."""

    cell: str
    settings: str
    learnings: int
    final: Mapping[str, float]
    auc_iqm: float
    reach: Sequence[float]
    never_reached: int

    @property
    def qualifies(self) -> bool:
        """Whether the cell qualifies (:data:`QUALIFIES`)."""
        low, high = SUCCESS_RANGE
        return low <= self.final["value"] <= high or max(self.reach) - min(self.reach) > (
            REACH_SPREAD
        )

    def to_csv(self) -> dict[str, str]:
        """The row of ``screening.csv``."""
        return {
            "cell": self.cell,
            "settings": self.settings,
            "learnings": str(self.learnings),
            "final_success_mean": repr(self.final["value"]),
            "final_success_low": repr(self.final["low"]),
            "final_success_high": repr(self.final["high"]),
            "auc_iqm": repr(self.auc_iqm),
            "reach_0.9_min": repr(min(self.reach)),
            "reach_0.9_max": repr(max(self.reach)),
            "never_reached_0.9": str(self.never_reached),
            "qualifies": str(self.qualifies).lower(),
        }


def screening_row(cell: str, folder: Path) -> ScreeningRow:
    """A finished cell's :class:`ScreeningRow`, from its ``efficiency.json``."""
    report = read_json(Path(folder) / "efficiency.json")
    try:
        entry = report["methods"][BASE_METHOD]
        return ScreeningRow(
            cell,
            ", ".join(f"{k}={v}" for k, v in LADDER.get(cell, {}).items()),
            int(entry["learnings"]),
            entry["final"]["mean"],
            float(entry["auc"]["iqm"]["value"]),
            [float(v) for v in entry["reach_0.9"]["values"]],
            int(entry["reach_0.9"]["censored"]),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(
            f"{folder / 'efficiency.json'}: no {BASE_METHOD} scores ({error!r})"
        ) from None


def screening_markdown(rows: Sequence[ScreeningRow]) -> str:
    """``screening.md``."""
    lines = [
        "# Screening: worlds where learning is neither instant nor impossible",
        "",
        f"CADRL's learnings per cell; a cell qualifies when: {QUALIFIES}. Final success: the "
        "last evaluation during training (held-out scenarios), mean with its 95 % bootstrap "
        "interval; AUC: area under the evaluation success curve over the budget, IQM; reach "
        "0.9: RL episodes until evaluation success first reached 0.9 (censored learnings at "
        "the budget).",
        "",
        "| cell | settings | learnings | final success | AUC (IQM) | reach 0.9 range "
        "| never reached 0.9 | qualifies |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        final = row.final
        lines.append(
            f"| {row.cell} | {row.settings} | {row.learnings} "
            f"| {final['value']:.2f} [{final['low']:.2f}, {final['high']:.2f}] "
            f"| {row.auc_iqm:.2f} | {min(row.reach):.0f}-{max(row.reach):.0f} "
            f"| {row.never_reached} | {'yes' if row.qualifies else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def write_screening(out: Path, rows: Sequence[ScreeningRow]) -> list[Path]:
    """``screening.md`` and ``screening.csv`` in ``out``, atomically."""
    out = Path(out)
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=SCREENING_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(row.to_csv() for row in rows)
    for name, content in (
        ("screening.md", screening_markdown(rows)),
        ("screening.csv", text.getvalue()),
    ):
        with atomic_open(out / name) as handle:
            handle.write(content)
    return [out / "screening.md", out / "screening.csv"]
