"""Running learnings (``crowdnav_pz.experiment.backends``): a Ctrl-C that arrives while a
learning is being submitted stops the experiment, and the learning is accounted for."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

import pytest

from crowdnav_pz.experiment.backends import (
    ExperimentInterrupted,
    Learning,
    LearningResult,
    LocalBackend,
    execute,
    learnings,
)
from crowdnav_pz.experiment.plan import ExperimentConfig, ReproduceArgs


@pytest.fixture(autouse=True)
def _ctrl_c_raises():
    """Python's own SIGINT handler for each test: a process started in the background by a
    non-interactive shell inherits SIGINT ignored, and a Ctrl-C would then do nothing."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _learnings(tmp_path: Path, count: int) -> list[Learning]:
    experiment = ExperimentConfig(
        methods=("none",), learnings=count, il_episodes=2, episodes=2, test_episodes=1
    )
    return learnings(ReproduceArgs(out=tmp_path / "exp", experiment=experiment))


class _SignalledBackend:
    """Two slots; the second submit receives a SIGINT halfway (after the learning is queued).
    Nothing finishes until it is interrupted; then every handle reports ``interrupted``."""

    slots = 2

    def __init__(self) -> None:
        self.submitted: list[str] = []
        self.interrupted = False
        self.waits = 0

    def submit(self, group: tuple[Learning, ...]) -> str:
        (learning,) = group  # one learning per process by default
        self.submitted.append(learning.name)
        if len(self.submitted) == 2:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the submit is under way
        return learning.name

    def wait(self, handles: list[Any], timeout: float) -> list[Any]:
        self.waits += 1
        if self.waits > 1000:  # fail rather than spin: the Ctrl-C was lost
            raise AssertionError("the Ctrl-C during the submit never stopped the experiment")
        return list(handles) if self.interrupted else []

    def result(self, handle: Any) -> list[LearningResult]:
        return [LearningResult(handle, "interrupted", "stopped")]

    def interrupt(self, handles: list[Any]) -> None:
        self.interrupted = True

    def terminate(self) -> None:
        raise AssertionError("a single Ctrl-C must not terminate the learnings")

    def close(self) -> None:
        pass


def test_a_ctrl_c_during_a_submit_stops_once_the_learning_is_recorded(tmp_path):
    pending = _learnings(tmp_path, 3)
    backend = _SignalledBackend()
    with pytest.raises(ExperimentInterrupted) as stop:
        execute(pending, backend, progress=False)
    report = stop.value.args[0]
    # both submitted learnings were asked to stop and reported; the third never started
    assert backend.submitted == ["none_seed0", "none_seed1"]
    assert sorted(report.interrupted) == ["none_seed0", "none_seed1"]
    assert report.not_started == ["none_seed2"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


def test_a_ctrl_c_while_the_pool_spawns_a_worker_is_not_lost(tmp_path):
    pending = _learnings(tmp_path, 2)
    backend = LocalBackend(1)
    pool_submit = backend._pool.submit

    def submit_with_ctrl_c(*args: Any) -> Any:
        os.kill(os.getpid(), signal.SIGINT)  # arrives while the worker is being spawned
        return pool_submit(*args)

    backend._pool.submit = submit_with_ctrl_c  # type: ignore[method-assign]
    try:
        with pytest.raises(ExperimentInterrupted) as stop:
            execute(pending, backend, progress=False)
    finally:
        backend.close()
    report = stop.value.args[0]
    assert "none_seed1" in report.not_started  # the queued one never started
    # the submitted one was stopped before or during its learning, and nothing finished
    assert report.finished == [] and report.failed == []
    assert set(report.interrupted + report.not_started) == {"none_seed0", "none_seed1"}
    assert signal.pthread_sigmask(signal.SIG_BLOCK, set()) == set()  # SIGINT unblocked again
