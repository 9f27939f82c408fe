"""``crowdnav-pz record`` and ``crowdnav-pz inspect``: ``.rrd`` recordings of a trained run.

``record RUN_DIR --episodes N --out FILE.rrd`` replays the run's greedy policy on the run's
own test episodes (the seeds ``evaluate`` uses), with the run's shaper (its learned state from
the checkpoint, when there is one) tracking the subgoals and potentials; ``inspect FILE.rrd``
reads a recording back and prints one line per episode. ``train --record-every K`` records
every K-th RL episode into ``RUN_DIR/recordings/``
(:class:`crowdnav_pz.experiment.recording.TrainingRecorder`).

A run with learned humans (``train --human cadrl``) is replayed with every human acting
greedily from its ``model_human_<i>.pt``; the recording marks them as learned (their own
colour, labelled "(learned)").
"""

from __future__ import annotations

import argparse
from pathlib import Path

from crowdnav_pz.viz.viewers import VIEWERS


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``record``'s options."""
    parser.add_argument("run", type=Path, help="a trained run directory (with model.pt)")
    parser.add_argument("--out", type=Path, required=True, help="the .rrd file to write")
    parser.add_argument(
        "--episodes", type=int, default=2, help="episodes to record (>= 1, default 2)"
    )
    parser.add_argument(
        "--viewer", choices=VIEWERS, default="none", help="also stream to a live viewer"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace --out (and --pictures files) if they exist (default: refuse)",
    )
    parser.add_argument(
        "--pictures",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write DIR/episode_<k>.gif (the episode, frames labelled with step, time, "
        "outcome and subgoals) and DIR/episode_<k>.png (the whole trajectory); default: none",
    )


def add_inspect_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``inspect``'s options."""
    parser.add_argument("recording", type=Path, help="a .rrd file written by crowdnav-pz")


def add_view_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``view``'s options."""
    from crowdnav_pz.viz.serve import DEFAULT_WEB_PORT

    parser.add_argument("recording", type=Path, help="a .rrd file written by crowdnav-pz")
    parser.add_argument(
        "--port",
        type=int,
        default=DEFAULT_WEB_PORT,
        help=f"the web viewer's port; the file is served on the next one (default "
        f"{DEFAULT_WEB_PORT})",
    )
    parser.add_argument(
        "--host",
        default="localhost",
        help="the host name printed in the address (default localhost; the servers listen on "
        "every interface)",
    )


def view_main(namespace: argparse.Namespace) -> int:
    """Run ``view``: serve the recording in rerun's web viewer until Ctrl-C."""
    import threading

    from crowdnav_pz.viz.serve import serve_recording

    served = serve_recording(namespace.recording, web_port=namespace.port, host=namespace.host)
    print(f"serving {served.recording} in rerun's web viewer; open this address in a browser:")
    print(f"  {served.viewer_url}")
    print(f"from another machine, forward both ports first: {served.ssh_hint()}")
    print("Ctrl-C stops", flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        served.stop()
        print("crowdnav-pz view: stopped")
    return 0


def record_main(namespace: argparse.Namespace) -> int:
    """Run ``record``: replay the run's greedy policy into an ``.rrd`` file."""
    from crowdnav_pz.experiment.recording import RecordingInterrupted, record_run

    try:
        done = record_run(
            namespace.run,
            namespace.episodes,
            namespace.out,
            namespace.viewer,
            overwrite=namespace.force,
            pictures=namespace.pictures,
        )
    except RecordingInterrupted as stop:
        print(
            f"crowdnav-pz record: {namespace.out} keeps the {stop.done} finished episode(s) "
            "and the cut one, marked interrupted"
        )
        raise
    print(f"recorded {done} episode(s) of {namespace.run} to {namespace.out}")
    return 0


def inspect_main(namespace: argparse.Namespace) -> int:
    """Run ``inspect``: one line per recorded episode."""
    from crowdnav_pz.viz.rrd import format_summaries, inspect_recording

    print(format_summaries(inspect_recording(namespace.recording)))
    return 0
