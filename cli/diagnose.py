"""``crowdnav-pz diagnose RUN --out DIR``: why a learning works or fails, as PNG and JSON.

See :mod:`crowdnav_pz.experiment.diagnosis` for what the files show.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``diagnose``'s options."""
    from crowdnav_pz.experiment.diagnosis_defaults import DIAGNOSIS_FILES, RESOLUTION, WINDOW

    parser.add_argument("run", type=Path, help="a trained run directory (with model.pt)")
    parser.add_argument(
        "--out", type=Path, required=True, help=f"folder for {', '.join(DIAGNOSIS_FILES)}"
    )
    parser.add_argument(
        "--resolution",
        type=int,
        default=RESOLUTION,
        help=f"grid points per axis of the value maps (2 .. 501); default {RESOLUTION}",
    )
    parser.add_argument(
        "--window",
        type=int,
        default=WINDOW,
        help=f"running-share window of the outcomes plot (RL episodes, >= 1); default {WINDOW}",
    )
    parser.add_argument("--force", action="store_true", help="overwrite files in --out")


def diagnose_main(namespace: argparse.Namespace) -> int:
    """Run ``diagnose``: write the value maps, the outcomes plot and diagnosis.json."""
    import torch

    from crowdnav_pz.experiment.diagnosis import DIAGNOSIS_FILES, diagnose_run

    torch.set_num_threads(1)  # imitation is replayed as train ran it: single-threaded
    record = diagnose_run(
        namespace.run,
        namespace.out,
        resolution=namespace.resolution,
        window=namespace.window,
        force=namespace.force,
    )
    for phase in ("imitation", "rl"):
        part = record[phase]
        print(
            f"{phase:>9}: greedy {part['greedy_outcome']} in {part['greedy_steps']} steps, "
            f"closest to goal {part['closest_distance_to_goal']:.2f} m; V highest "
            f"{part['value_best_distance_to_goal']:.2f} m from the goal"
        )
    rl = record["rl"]
    counts = ", ".join(f"{k} {v}" for k, v in rl["counts"].items())
    stored = "n/a" if rl["stored_share"] is None else f"{rl['stored_share']:.2f}"
    print(f"RL episodes: {rl['episodes']} ({counts}); stored share {stored}")
    print(f"wrote {', '.join(str(Path(namespace.out) / n) for n in DIAGNOSIS_FILES)}")
    return 0
