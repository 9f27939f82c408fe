"""``crowdnav-pz record`` and ``crowdnav-pz inspect``: ``.rrd`` recordings of a trained run.

``record RUN_DIR --episodes N --out FILE.rrd`` replays the run's greedy policy on the run's
own test episodes (the seeds ``evaluate`` uses), with the run's shaper (its learned state from
the checkpoint, when there is one) tracking the subgoals and potentials; ``inspect FILE.rrd``
reads a recording back and prints one line per episode. ``train --record-every K`` records
every K-th RL episode into ``RUN_DIR/recordings/`` (see :class:`TrainingRecorder`).

A run with learned humans (``train --human cadrl``) is replayed with every human acting
greedily from its ``model_human_<i>.pt``; the recording marks them as learned (their own
colour, labelled "(learned)").
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import AbstractContextManager, ExitStack, contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.episodes import play_episode
from crowdnav_pz.agents.runfiles import read_torch
from crowdnav_pz.agents.train import (
    _PHASE_TEST,
    _check_checkpoint,
    episode_seed,
    greedy_actors,
    human_policy,
    load_human_policies,
    load_run,
    shaped_lookahead,
)

RECORDINGS = "recordings"
"""Subdirectory of a run directory that ``train --record-every`` writes to."""
VIEWERS = ("none", "spawn", "serve")
"""``crowdnav_pz.viz.rrd.VIEWERS``, repeated so that building the parser does not import rerun
(tested)."""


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
    from crowdnav_pz.viz.rrd import recorded_env

    config, policy = load_run(namespace.run)
    learned = greedy_actors(load_human_policies(namespace.run, config))
    shaper, stored = trained_shaper(namespace.run, config)
    attach_lookahead(policy, shaper, config)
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
                if stored is not None:  # every replay starts from the trained state
                    shaper.load_state_dict(stored)
                play_episode(recording, robot, humans, seed, shaper, annotate, learned=learned)
                done += 1
        except KeyboardInterrupt:
            print(
                f"crowdnav-pz record: {namespace.out} keeps the {done} finished episode(s) "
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


def training_recorder(
    run_dir: Path, every: int, *, segment: int = 20, learned: tuple[str, ...] = ()
) -> TrainingRecorder:
    """The ``Trainer(record=...)`` hook recording RL episodes ``0, K, 2K, ...``.

    See :class:`TrainingRecorder`; ``segment`` is the run's ``checkpoint_every``.

    Raises:
        ValueError: if ``every`` or ``segment`` is not an integer >= 1.
    """
    return TrainingRecorder(Path(run_dir), every, segment=segment, learned=learned)


class TrainingRecorder:
    """Records every ``every``-th RL episode into ``run_dir/recordings/``, one file per segment.

    A segment runs from a checkpoint (or the episode a run resumed at) to the next checkpoint:
    ``rl_episodes_<first episode>.rrd`` holds the recorded episodes of ``[first, next multiple
    of segment)``. A segment's file is written atomically when the segment ends (or the run
    stops, :meth:`close`); a killed run leaves its ``.partial`` file readable, and ``--resume``
    replays from the checkpoint that began the segment, so it rewrites exactly that file. One
    stream per segment instead of one per episode keeps the cost of opening a recording (its
    blueprint, its sinks) off every episode.

    Args:
        run_dir: the run directory.
        every: record episodes ``0, every, 2 every, ...`` (>= 1).
        segment: episodes between checkpoints (the run's ``checkpoint_every``, >= 1).
        learned: names of learned agents (marked in the recording).

    Raises:
        ValueError: if ``every`` or ``segment`` is not an integer >= 1.
    """

    def __init__(
        self, run_dir: Path, every: int, *, segment: int = 20, learned: tuple[str, ...] = ()
    ) -> None:
        for name, value in (("--record-every", every), ("segment", segment)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} {value!r} must be an integer >= 1")
        self.folder = Path(run_dir) / RECORDINGS
        self.every = every
        self.segment = segment
        self.learned = tuple(learned)
        self._stack: ExitStack | None = None
        self._stream: Any = None
        self._wrapper: Any = None
        self._end = 0

    def __call__(self, env: Any, episode: int) -> AbstractContextManager[Any] | None:
        """None for an episode not to record, else a context yielding the recording env."""
        if episode % self.every:
            return None
        return self._recording(env, episode)

    @contextmanager
    def _recording(self, env: Any, episode: int) -> Iterator[Any]:
        if self._wrapper is None or episode >= self._end or self._wrapper.env is not env:
            self._open(env, episode)
        wrapper = self._wrapper
        # a block of max_steps + 1 steps per episode: unique and the same after a resume, so
        # the segment files (one recording id) open together without overlapping
        wrapper.set_episode(episode, first_step=episode * (env.unwrapped.config.max_steps + 1))
        try:
            yield wrapper
        except BaseException as error:
            self.close(error)
            raise
        wrapper.finish()
        if episode + self.every >= self._end:
            self.close()

    def _open(self, env: Any, episode: int) -> None:
        from crowdnav_pz.viz.recorder import RecordingWrapper
        from crowdnav_pz.viz.rrd import new_stream, recording_file

        self.close()
        self.folder.mkdir(exist_ok=True)
        if self._stream is None:  # one stream for every segment: rerun keeps threads per stream
            self._stream = new_stream(f"{self.folder.parent.name}-training")
        stack = ExitStack()
        stream = stack.enter_context(
            recording_file(self.folder / f"rl_episodes_{episode:06d}.rrd", stream=self._stream)
        )
        self._stack = stack
        self._wrapper = RecordingWrapper(env, stream, episode=episode, learned=self.learned)
        self._end = (episode // self.segment + 1) * self.segment

    def close(self, error: BaseException | None = None) -> None:
        """Send the buffered episode and write the open segment's file (no-op without one).

        With ``error`` (closing because of it), the file is kept only if it holds an episode,
        as :func:`crowdnav_pz.viz.rrd.recording_file` does.
        """
        stack, wrapper = self._stack, self._wrapper
        self._stack = self._wrapper = None
        if stack is None:
            return
        try:
            wrapper.finish()
        finally:
            if error is None:
                stack.close()
            else:
                stack.__exit__(type(error), error, error.__traceback__)


def trained_shaper(run_dir: Path, config: Any) -> tuple[Any, dict[str, Any] | None]:
    """The run's shaper with its learned state (DTA's V) when the checkpoint holds one, and
    that state (to restore before each replayed episode: replaying must not learn)."""
    from crowdnav_pz.cli.train import build_shaper

    shaper = build_shaper(config)
    path = Path(run_dir) / "checkpoint.pt"
    stored = None
    if path.exists():
        stored = read_torch(path, _check_checkpoint)["shaper"]
        if isinstance(stored, dict) and stored:
            try:
                shaper.load_state_dict(stored)
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError(f"{path}: shaping state does not fit the run ({error})") from None
        else:
            stored = None
    return shaper, stored


def attach_lookahead(policy: Any, shaper: Any, config: Any) -> None:
    """Give ``policy`` the shaped lookahead its run trained and was tested with
    (``shape_lookahead``), from ``shaper`` (:func:`crowdnav_pz.agents.train.shaped_lookahead`)."""
    if config.shaping_options.get("shape_lookahead"):
        policy.lookahead_shaping = shaped_lookahead(shaper, config.step_discount)
