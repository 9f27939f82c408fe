"""``crowdnav-pz record`` and ``crowdnav-pz inspect``: ``.rrd`` recordings of a trained run.

``record RUN_DIR --episodes N --out FILE.rrd`` replays the run's greedy policy on the run's
own test episodes (the seeds ``evaluate`` uses), with the run's shaper (its learned state from
the checkpoint, when there is one) tracking the subgoals and potentials; ``inspect FILE.rrd``
reads a recording back and prints one line per episode. ``train --record-every K`` records
every K-th RL episode into ``RUN_DIR/recordings/`` (see :func:`training_recorder`).

A run with learned humans (``train --human cadrl``) is replayed with every human acting
greedily from its ``model_human_<i>.pt``; the recording marks them as learned (their own
colour, labelled "(learned)").
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import numpy as np

from agents.episodes import play_episode
from agents.runfiles import read_torch
from agents.train import (
    _PHASE_TEST,
    _check_checkpoint,
    episode_seed,
    greedy_actors,
    human_policy,
    load_human_policies,
    load_run,
)
from crowdnav_pz import parallel_env

RECORDINGS = "recordings"
"""Subdirectory of a run directory that ``train --record-every`` writes to."""
VIEWERS = ("none", "spawn", "serve")
"""``viz.rrd.VIEWERS``, repeated so that building the parser does not import rerun (tested)."""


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


def add_inspect_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``inspect``'s options."""
    parser.add_argument("recording", type=Path, help="a .rrd file written by crowdnav-pz")


def record_main(namespace: argparse.Namespace) -> int:
    """Run ``record``: replay the run's greedy policy into an ``.rrd`` file."""
    episodes = namespace.episodes
    if isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"--episodes {episodes} must be >= 1")
    from viz.rrd import recorded_env

    config, policy = load_run(namespace.run)
    learned = greedy_actors(load_human_policies(namespace.run, config))
    shaper = _trained_shaper(namespace.run, config)
    env = parallel_env(config.world)
    humans = human_policy(config)

    def robot(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
        return policy.act(observation, world_state=world_state)

    done = 0
    with recorded_env(
        env, namespace.out, viewer=namespace.viewer, learned=config.learned_humans
    ) as recording:

        def annotate(values: dict[str, float]) -> None:
            recording.annotate(**values, value=policy.last_value)

        try:
            for k in range(episodes):
                seed = episode_seed(config.seed, _PHASE_TEST, k)
                play_episode(recording, robot, humans, seed, shaper, annotate, learned=learned)
                done += 1
        except KeyboardInterrupt:
            print(f"crowdnav-pz record: interrupted; {namespace.out} holds {done} episode(s)")
            raise
    print(f"recorded {done} episode(s) of {namespace.run} to {namespace.out}")
    return 0


def inspect_main(namespace: argparse.Namespace) -> int:
    """Run ``inspect``: one line per recorded episode."""
    from viz.rrd import format_summaries, inspect_recording

    print(format_summaries(inspect_recording(namespace.recording)))
    return 0


def training_recorder(
    run_dir: Path, every: int, *, learned: tuple[str, ...] = ()
) -> Callable[[Any, int], AbstractContextManager[Any] | None]:
    """The ``Trainer(record=...)`` hook recording RL episodes ``0, K, 2K, ...``.

    Each one goes to ``run_dir/recordings/rl_episode_<episode>.rrd`` (one file per episode,
    written atomically, so a resumed run rewrites exactly the episodes it replays).
    ``learned`` names the learned humans (marked as such in the recording).

    Raises:
        ValueError: if ``every`` is not an integer >= 1.
    """
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"--record-every {every!r} must be an integer >= 1")
    from viz.rrd import recorded_env

    folder = Path(run_dir) / RECORDINGS

    def record(env: Any, episode: int) -> AbstractContextManager[Any] | None:
        if episode % every:
            return None
        folder.mkdir(exist_ok=True)
        name = f"rl_episode_{episode:06d}"
        return recorded_env(
            env,
            folder / f"{name}.rrd",
            episode=episode,
            recording_id=f"{run_dir.name}-{name}",
            learned=learned,
        )

    return record


def _trained_shaper(run_dir: Path, config: Any) -> Any:
    """The run's shaper with its learned state (DTA's V) when the checkpoint holds one."""
    from crowdnav_pz_cli.train import build_shaper

    shaper = build_shaper(config)
    path = Path(run_dir) / "checkpoint.pt"
    if path.exists():
        stored = read_torch(path, _check_checkpoint)["shaper"]
        if isinstance(stored, dict) and stored:
            try:
                shaper.load_state_dict(stored)
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError(f"{path}: shaping state does not fit the run ({error})") from None
    return shaper
