"""Recordings of learnings: every K-th RL episode during training, and replays of a trained run.

:class:`TrainingRecorder` is the ``Trainer(record=...)`` hook of ``train --record-every K``;
:func:`record_run` replays a trained run's greedy policy on the run's own test episodes (the
seeds ``evaluate`` uses) into an ``.rrd`` file, with the run's shaper (its trained state)
tracking the subgoals and potentials. A run with learned humans is replayed with every human
acting greedily from its own model; the recording marks them as learned.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import AbstractContextManager, ExitStack, contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.training.evaluation import greedy_actors
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.agents.training.settings import PHASE_TEST, episode_seed, human_policy
from crowdnav_pz.experiment.trained_runs import load_trained_run
from crowdnav_pz.files.atomic import check_output_directory, remove_stale_temporaries
from crowdnav_pz.numbers import bounded_int

RECORDINGS = "recordings"
"""Subdirectory of a run directory that ``train --record-every`` writes to."""


class RecordingInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`record_run`; ``done`` episodes were finished (the file keeps them
    and the cut one, marked interrupted)."""

    def __init__(self, done: int) -> None:
        super().__init__(done)
        self.done = done


def record_run(
    run_dir: Path,
    episodes: int,
    out: Path,
    viewer: str = "none",
    *,
    overwrite: bool = False,
    pictures: Path | None = None,
    make_folder: bool = False,
) -> int:
    """Replay ``episodes`` greedy test episodes of the trained run in ``run_dir`` into ``out``.

    Args:
        run_dir: a finished run directory.
        episodes: test episodes to record (>= 1), the first ones ``evaluate`` plays.
        out: the ``.rrd`` file (written when the recording ends).
        viewer: also stream to a live viewer (:data:`crowdnav_pz.viz.rrd.VIEWERS`).
        overwrite: replace an existing ``out`` (``record --force``); without it an existing
            file is refused, as ``train`` and ``reproduce`` refuse a used ``--out``.
        pictures: also write, per episode ``k``, ``pictures/episode_<k>.gif`` (the env's own
            frames, labelled with step, time, outcome and the subgoals achieved) and
            ``pictures/episode_<k>.png`` (the last frame: the whole trajectory); the folder is
            made if needed, and existing pictures are refused unless ``overwrite``.
        make_folder: make ``out``'s folder (with its parents) once the run has loaded;
            without it the folder must exist.

    Returns:
        the episodes recorded.

    Raises:
        ValueError: on a bad count, a bad run directory or an unwritable ``out``.
        RecordingInterrupted: on Ctrl-C, after ``out`` kept what was recorded.
    """
    if bounded_int(episodes, 1) is None:
        raise ValueError(f"--episodes {episodes} must be >= 1")
    out = Path(out)
    if out.is_file() and not overwrite:
        raise ValueError(f"--out {out} exists; pass --force to replace it")
    if pictures is not None:
        pictures = check_output_directory(Path(pictures), "--pictures")
        taken = [
            pictures / f"episode_{k}.{kind}"
            for k in range(episodes)
            for kind in ("gif", "png")
            if (pictures / f"episode_{k}.{kind}").exists()
        ]
        if taken and not overwrite:
            raise ValueError(f"--pictures: {taken[0]} exists; pass --force to replace it")
    from crowdnav_pz.viz.rrd import recorded_env

    run = load_trained_run(run_dir, shaper=True)
    if make_folder:
        out.parent.mkdir(parents=True, exist_ok=True)
    config, policy = run.config, run.policy
    learned = greedy_actors(run.learned)
    env = parallel_env(config.world, render_mode=None if pictures is None else "rgb_array")
    env.render_caption = False  # label() writes the caption with the subgoal state
    humans = human_policy(config)
    frames: list[np.ndarray] = []

    def picture() -> np.ndarray:
        from crowdnav_pz.viz.animation import caption, label

        shaper = run.shaper
        achieved = None if shaper is None else ", ".join(sorted(shaper.achieved)) or "none"
        lines = caption(env.num_steps, config.world.time_step, env.outcome, achieved)
        return label(env.render(), lines)

    def robot(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
        if pictures is not None:
            frames.append(picture())
        return policy.act(observation, world_state=world_state)

    done = 0
    with recorded_env(env, out, viewer=viewer, learned=config.learned_humans) as recording:

        def annotate(values: dict[str, float]) -> None:
            recording.annotate(**values, value=policy.last_value)

        try:
            for k in range(episodes):
                seed = episode_seed(config.seed, PHASE_TEST, k)
                run.restore_shaper()  # every replay starts from the trained state
                play_episode(recording, robot, humans, seed, run.shaper, annotate, learned=learned)
                if pictures is not None:
                    _write_pictures(pictures, k, [*frames, picture()], config.world.time_step)
                    frames.clear()
                done += 1
        except KeyboardInterrupt:
            raise RecordingInterrupted(done) from None
    return done


def _write_pictures(folder: Path, episode: int, frames: list[np.ndarray], time_step: float) -> None:
    from crowdnav_pz.viz.animation import write_gif, write_png

    folder.mkdir(parents=True, exist_ok=True)
    write_gif(folder / f"episode_{episode}.gif", frames, fps=1.0 / time_step)
    write_png(folder / f"episode_{episode}.png", frames[-1])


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
    stops, :meth:`close`); a killed run leaves the segment's temporary file
    (``.<name>.<random>.tmp``, readable up to its last whole message), and ``--resume`` removes
    it and replays from the checkpoint that began the segment, so it rewrites exactly that
    file. One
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
            if bounded_int(value, 1) is None:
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
            remove_stale_temporaries(self.folder)  # a killed run's cut segment: rewritten now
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
