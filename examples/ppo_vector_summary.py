"""The table and curves of several ``examples/ppo_vector.py`` runs.

::

    python examples/ppo_vector_summary.py runs/ppo/* --out docs/results/ppo_vector

Groups the runs (directories holding ``result.json`` and ``curve.csv``) by world and shaping and
writes into ``--out``: ``summary.json`` (every run's result, and per group the mean and sample
standard deviation over its seeds), ``summary.md`` (the table) and ``curves.png`` (the share of
training episodes that succeeded, per rollout, mean over seeds; one panel per world).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from crowdnav_pz.files.atomic import atomic_open

FIGURES = ("test_success", "test_collision", "test_timeout", "test_time_to_goal_s",
           "wall_seconds", "steps_per_second")  # fmt: skip
STYLES = {"none": "-", "distance": "--", "dta": ":", "nrs": "-."}
WIDTHS = {"none": 4.0, "distance": 2.0, "dta": 2.0, "nrs": 2.0}
"""The unshaped curve is wide and drawn first, so that an identical shaped one shows on it."""


def load(run: Path) -> dict[str, Any]:
    """A run's ``result.json`` and its ``curve.csv`` rows."""
    result = json.loads((run / "result.json").read_text())
    with (run / "curve.csv").open() as handle:
        result["curve"] = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]
    result["run"] = run.name
    return result


def _world(args: dict[str, Any]) -> str:
    humans = args["num_humans"]
    return f"{args['scenario']}, {humans} human{'s' if humans > 1 else ''}, {args['reward']} reward"


def _mean_sd(values: list[float]) -> tuple[float, float]:
    values = [v for v in values if v is not None]
    if not values:
        return float("nan"), float("nan")
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def summarize(runs: list[Path], out: Path) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.md`` and ``curves.png`` into ``out``."""
    results = [load(run) for run in sorted(runs)]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for result in results:
        groups[(_world(result["args"]), result["args"]["shaping"])].append(result)
    table = []
    for (world, shaping), members in sorted(groups.items()):
        row: dict[str, Any] = {"world": world, "shaping": shaping,
                               "seeds": sorted(m["args"]["seed"] for m in members)}  # fmt: skip
        for figure in FIGURES:
            row[figure] = _mean_sd([m[figure] for m in members])
        row["steps"] = members[0]["steps"]
        table.append(row)
    lines = [
        "| world | shaping | seeds | greedy success | collision | timeout | time to goal (s) "
        "| wall time (s) | steps/s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in table:
        cells = [f"{row[f][0]:.3f} ± {row[f][1]:.3f}" for f in FIGURES[:3]]
        cells.append("n/a" if np.isnan(row[FIGURES[3]][0]) else f"{row[FIGURES[3]][0]:.2f}")
        cells += [f"{row['wall_seconds'][0]:.0f}", f"{row['steps_per_second'][0]:.0f}"]
        seeds = ", ".join(map(str, row["seeds"]))
        lines.append(f"| {row['world']} | {row['shaping']} | {seeds} | " + " | ".join(cells) + " |")
    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / "summary.md") as handle:
        handle.write("\n".join(lines) + "\n")
    payload = {
        "groups": table,
        "runs": [{k: v for k, v in r.items() if k != "curve"} for r in results],
    }
    with atomic_open(out / "summary.json") as handle:
        handle.write(json.dumps(payload, indent=2) + "\n")

    worlds = sorted({world for world, _ in groups})
    figure, axes = plt.subplots(1, len(worlds), figsize=(6 * len(worlds), 4), squeeze=False)
    for axis, world in zip(axes[0], worlds, strict=True):
        for (group_world, shaping), members in sorted(groups.items()):
            if group_world != world:
                continue
            steps = np.array([row["steps"] for row in members[0]["curve"]])
            length = min(len(m["curve"]) for m in members)
            share = np.mean([[row["success"] for row in m["curve"][:length]] for m in members], 0)
            seeds = f"{len(members)} seed{'s' if len(members) > 1 else ''}"
            plain = shaping == "none"
            axis.plot(
                steps[:length],
                np.nan_to_num(share),
                STYLES.get(shaping, "-"),
                linewidth=WIDTHS.get(shaping, 2.0),
                zorder=1 if plain else 2,
                alpha=0.6 if plain else 1.0,
                label=f"{shaping} ({seeds})",
            )
        axis.set_title(world)
        axis.set_xlabel("environment steps")
        axis.set_ylabel("training episodes that succeeded")
        axis.set_ylim(-0.02, 1.02)
        axis.legend()
    figure.tight_layout()
    with atomic_open(out / "curves.png", "wb") as handle:
        figure.savefig(handle, format="png", dpi=100)
    plt.close(figure)
    return payload


def main(argv: list[str] | None = None) -> None:
    """Parse the run directories and ``--out``; write the summary; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="ppo_vector.py --out directories")
    parser.add_argument("--out", type=Path, required=True, help="directory for the summary")
    options = parser.parse_args(argv)
    missing = [run for run in options.runs if not (run / "result.json").is_file()]
    if missing:
        parser.error(f"not a ppo_vector.py run (no result.json): {missing[0]}")
    summarize(options.runs, options.out)
    print((options.out / "summary.md").read_text(), end="")


if __name__ == "__main__":
    main()
