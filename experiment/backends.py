"""Running the learnings of an experiment: on a local process pool or on Ray, with Ctrl-C.

Every learning (:class:`Learning`: a method, its
:class:`~crowdnav_pz.agents.training.settings.TrainConfig` and its run directory) is an independent
process: with :class:`LocalBackend` a worker of a spawn-context process pool (``workers`` processes,
by default the cores this process may use, :func:`default_workers`), with :class:`RayBackend` a Ray
task with ``num_cpus=1``. Both call the same :func:`run_learning` (torch single-threaded in each
worker, then ``Trainer.run(resume=True)``), so results are byte-identical. A finished learning is
one with ``evaluation.json``; it is never retrained.

:func:`execute` runs the pending learnings, at most ``backend.slots`` at once, with a progress
bar on stderr, and reports what each did (:class:`ExecutionReport`). Ctrl-C asks every running
learning to stop at its next episode boundary with a checkpoint, then raises
:class:`ExperimentInterrupted`; a resume runs only what is missing. On the Ray backend Ctrl-C
cancels the tasks; each keeps its last periodic checkpoint (at most ``checkpoint_every``
episodes old).

A local worker dies with the process that started the pool: one whose parent is gone kills
itself within 0.5 s, so a ``kill -9`` of the runner cannot leave a learning writing while a
resume starts it again.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent import futures
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import torch

from crowdnav_pz.agents.training.rundir import EVALUATION_FILE
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.agents.training.train import Trainer, TrainingInterrupted
from crowdnav_pz.experiment.local_ray import start_local_ray
from crowdnav_pz.experiment.plan import RAY_HINT, ReproduceArgs, run_name
from crowdnav_pz.experiment.shapers import build_shaper
from crowdnav_pz.files.faults import fault_point


# ---------------------------------------------------------------------- one learning
@dataclass(frozen=True)
class Learning:
    """One learning to run: its settings and its run directory (picklable, for any backend)."""

    method: str
    """Method name."""
    config: TrainConfig
    """Every setting of the learning (its seed included)."""
    run_dir: Path
    """The run directory (absolute, so that a worker in another folder finds it)."""

    @property
    def name(self) -> str:
        """The run directory's name."""
        return run_name(self.method, self.config.seed)

    @property
    def finished(self) -> bool:
        """Whether the learning has its ``evaluation.json`` (then it is never retrained)."""
        return (self.run_dir / EVALUATION_FILE).exists()


@dataclass(frozen=True)
class LearningResult:
    """What a learning reports back."""

    name: str
    """The run directory's name."""
    status: str
    """``finished``, ``interrupted`` (stopped at a checkpoint), ``not_started`` (Ctrl-C) or
    ``failed`` (its learning raised; only from a group, where the others ran on)."""
    message: str = ""
    """Where it stopped, for ``interrupted``; the error, for ``failed``."""
    evaluation: dict[str, Any] | None = None
    """The evaluation metrics, for ``finished``."""


def learnings(args: ReproduceArgs) -> list[Learning]:
    """Every learning of the experiment, seed by seed (so early results cover every method)."""
    runs = args.runs_dir.resolve()
    experiment = args.experiment
    return [
        Learning(method, experiment.train_config(method, seed), runs / run_name(method, seed))
        for seed in experiment.seeds
        for method in experiment.methods
    ]


def default_workers() -> int:
    """The number of cores this process may run on (``sched_getaffinity``, else cpu_count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


_WORKER_STOP: Any = None  # a worker process's stop event (set by _init_worker), else None


def run_learning(learning: Learning) -> LearningResult:
    """Train (or resume) one learning in its run directory: the same on every backend.

    Meant to run in a worker process (a pool worker or a Ray task), whose torch it sets to one
    thread; then ``Trainer(config, run_dir).run(resume=True)``: a new directory starts, a
    half-finished one continues from its checkpoint, a finished one is only read.
    """
    if _WORKER_STOP is not None and _WORKER_STOP.is_set():
        return LearningResult(learning.name, "not_started")
    torch.set_num_threads(1)  # one learning per core: each worker single-threaded
    config = learning.config
    trainer = Trainer(config, learning.run_dir, shaper=build_shaper(config), progress=False)
    try:
        evaluation = trainer.run(resume=True)
    except TrainingInterrupted as stop:
        return LearningResult(learning.name, "interrupted", str(stop))
    return LearningResult(learning.name, "finished", evaluation=evaluation)


def run_learnings(group: Sequence[Learning]) -> list[LearningResult]:
    """Train (or resume) a group of learnings of one method in one worker: alone
    (:func:`run_learning`) for one, else together, their SGD batched over their seeds
    (:func:`crowdnav_pz.agents.training.seeds.run_together`; every run file the same bytes
    as alone). A learning of the group that fails is reported ``failed``; the others go on."""
    if len(group) == 1:
        return [run_learning(group[0])]
    if _WORKER_STOP is not None and _WORKER_STOP.is_set():
        return [LearningResult(learning.name, "not_started") for learning in group]
    from crowdnav_pz.agents.training.seeds import run_together

    torch.set_num_threads(1)
    trainers = [
        Trainer(learning.config, learning.run_dir, shaper=build_shaper(learning.config),
                progress=False)
        for learning in group
    ]  # fmt: skip
    results = []
    for learning, outcome in zip(group, run_together(trainers, resume=True), strict=True):
        if isinstance(outcome, TrainingInterrupted):
            results.append(LearningResult(learning.name, "interrupted", str(outcome)))
        elif isinstance(outcome, Exception):
            message = f"{type(outcome).__name__}: {outcome}"
            results.append(LearningResult(learning.name, "failed", message))
        else:
            results.append(LearningResult(learning.name, "finished", evaluation=outcome))
    return results


def group_learnings(pending: Sequence[Learning], size: int) -> list[tuple[Learning, ...]]:
    """``pending`` in groups of at most ``size`` learnings of one method (seeds in order), for
    :func:`run_learnings`; the groups in the order of their first learning (seed by seed, so
    that early results still cover every method). Learnings with learned humans stay alone."""
    position = {id(learning): index for index, learning in enumerate(pending)}
    by_method: dict[str, list[Learning]] = {}
    for learning in pending:
        by_method.setdefault(learning.method, []).append(learning)
    groups: list[tuple[Learning, ...]] = []
    for items in by_method.values():
        step = 1 if size == 1 or items[0].config.learned_humans else size
        groups += [tuple(items[start : start + step]) for start in range(0, len(items), step)]
    return sorted(groups, key=lambda group: position[id(group[0])])


def _init_worker(stop: Any, runner: int) -> None:
    """Pool worker set-up: ignore SIGINT when idle; turn the stop event into SIGINTs; die with
    the runner (a worker whose parent process is gone kills itself within 0.5 s, so that a
    ``kill -9`` of the runner cannot leave a learning writing while ``--resume`` starts it again).

    The Trainer installs its own SIGINT handler while it runs (a stop at the next episode
    boundary with a checkpoint); a watcher thread sends this process SIGINT every 0.2 s once
    ``stop`` is set, so every learning that is running, or about to start its Trainer, stops.
    """
    global _WORKER_STOP
    _WORKER_STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the runner spawned this process with SIGINT blocked (LocalBackend.submit): a Ctrl-C during
    # its start-up waited, and is dropped now that SIGINT is ignored
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    def watch() -> None:
        stop.wait()
        while True:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)

    def watch_parent() -> None:  # a killed runner must not leave learnings running on
        while os.getppid() == runner:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGKILL)  # as if killed with it: checkpoints are atomic

    threading.Thread(target=watch, name="crowdnav-pz-stop", daemon=True).start()
    threading.Thread(target=watch_parent, name="crowdnav-pz-parent", daemon=True).start()


# ---------------------------------------------------------------------- backends
class Backend(Protocol):
    """Runs learnings somewhere and reports them back."""

    slots: int
    """Learnings at once."""

    def submit(self, group: tuple[Learning, ...]) -> Any:
        """Start a group of learnings (:func:`run_learnings`); return its handle."""

    def wait(self, handles: list[Any], timeout: float) -> list[Any]:
        """The handles of ``handles`` that are done (waiting at most ``timeout`` s)."""

    def result(self, handle: Any) -> list[LearningResult]:
        """The results of a done handle (raises a lone learning's error)."""

    def interrupt(self, handles: list[Any]) -> None:
        """Ask every running learning to stop at a checkpoint, and cancel the rest."""

    def terminate(self) -> None:
        """Stop every learning now (a second Ctrl-C)."""

    def close(self) -> None:
        """Release the workers."""


class LocalBackend:
    """A spawn-context process pool of ``slots`` workers (one single-threaded torch each)."""

    def __init__(self, slots: int) -> None:
        context = multiprocessing.get_context("spawn")
        self.slots = slots
        self._stop = context.Event()
        self._pool = futures.ProcessPoolExecutor(
            max_workers=slots,
            mp_context=context,
            initializer=_init_worker,
            initargs=(self._stop, os.getpid()),
        )

    def submit(self, group: tuple[Learning, ...]) -> futures.Future[list[LearningResult]]:
        """Queue ``group`` on the pool.

        A submit may spawn a worker; SIGINT is blocked in this thread meanwhile, so that the
        worker starts with it blocked (a Ctrl-C during its start-up cannot kill it half-way; it
        unblocks SIGINT once it ignores it). A Ctrl-C meant for this process is not lost: it
        waits for the unblock, or another thread takes it and Python runs the handler in this
        thread, which :func:`execute` holds (``_sigint_held``) until the handle is recorded.
        """
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return self._pool.submit(run_learnings, group)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    def wait(self, handles: list[Any], timeout: float) -> list[Any]:
        """Done futures."""
        done, _ = futures.wait(handles, timeout=timeout, return_when=futures.FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Any) -> list[LearningResult]:
        """The future's result."""
        return handle.result()

    def interrupt(self, handles: list[Any]) -> None:
        """Set the stop event (the workers' watchers signal their Trainers)."""
        self._stop.set()
        for handle in handles:
            handle.cancel()

    def terminate(self) -> None:
        """Kill this pool's worker processes (checkpoints are atomic, so they stay usable);
        other child processes of the caller are left alone."""
        workers = getattr(self._pool, "_processes", None) or {}
        for process in list(workers.values()):
            process.terminate()

    def close(self) -> None:
        """Shut the pool down, waiting for its workers."""
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayBackend:
    """Ray tasks (``num_cpus=1`` each) on a local instance (on the loopback interface only,
    :func:`~crowdnav_pz.experiment.local_ray.start_local_ray`) or a cluster at ``address``.

    The run directories are written by the tasks: on a multi-node cluster ``--out`` must be
    on a file system every node sees, and every node needs this package installed.
    """

    def __init__(self, address: str | None, workers: int | None) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError(RAY_HINT) from None
        self._ray = ray
        self._owned = not ray.is_initialized()
        if self._owned:
            if address is None:
                start_local_ray(num_cpus=workers)
            else:
                ray.init(address=address)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = workers if workers is not None else max(1, cpus)
        self._task = ray.remote(num_cpus=1, max_retries=0)(run_learnings)

    def submit(self, group: tuple[Learning, ...]) -> Any:
        """Start a Ray task."""
        return self._task.remote(group)

    def wait(self, handles: list[Any], timeout: float) -> list[Any]:
        """Done object refs."""
        done, _ = self._ray.wait(handles, num_returns=1, timeout=timeout)
        return list(done)

    def result(self, handle: Any) -> list[LearningResult]:
        """``ray.get`` of the ref, the learning's own error unwrapped."""
        try:
            return self._ray.get(handle)
        except self._ray.exceptions.TaskCancelledError:
            raise futures.CancelledError from None
        except self._ray.exceptions.RayTaskError as error:
            cause = getattr(error, "cause", None)
            raise (cause if isinstance(cause, Exception) else error) from None

    def interrupt(self, handles: list[Any]) -> None:
        """``ray.cancel`` (no force): Ray interrupts the task; what survives is the learning's
        last checkpoint (at most ``checkpoint_every`` episodes old, written atomically), from
        which ``--resume`` continues. Such a learning is reported as not finished."""
        for handle in handles:
            with contextlib.suppress(Exception):
                self._ray.cancel(handle, force=False)

    def terminate(self) -> None:
        """Shut Ray down if this process started it."""
        self.close()

    def close(self) -> None:
        """``ray.shutdown()`` when this backend started the instance."""
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()


def make_backend(args: ReproduceArgs, pending: int) -> Backend:
    """The backend ``args`` names, sized for ``pending`` learnings."""
    if args.backend == "ray":
        return RayBackend(args.ray_address, args.workers)
    return LocalBackend(max(1, min(pending, args.workers or default_workers())))


# ---------------------------------------------------------------------- execution
class ExperimentInterrupted(Exception):  # noqa: N818 - it is a stop, not an error
    """Raised after Ctrl-C, once the running learnings have stopped at their checkpoints."""


@dataclass
class ExecutionReport:
    """What a round of learnings did."""

    finished: list[str] = field(default_factory=list)
    """Run names that finished now."""
    interrupted: list[str] = field(default_factory=list)
    """Run names stopped at a checkpoint (Ctrl-C)."""
    not_started: list[str] = field(default_factory=list)
    """Run names not started (or cancelled) because of Ctrl-C."""
    failed: list[tuple[str, str]] = field(default_factory=list)
    """Run names whose learning raised, with the error."""


def execute(
    pending: Sequence[Learning],
    backend: Backend,
    *,
    progress: bool = True,
    total: int | None = None,
    seeds_per_process: int = 1,
) -> ExecutionReport:
    """Run ``pending`` on ``backend``, at most ``backend.slots`` groups at once, each of up
    to ``seeds_per_process`` learnings of one method (:func:`group_learnings`).

    Raises:
        ExperimentInterrupted: after Ctrl-C (the report is its argument); a second Ctrl-C
            while waiting for the learnings to stop terminates them.
    """
    from tqdm import tqdm

    total = len(pending) if total is None else total
    queue = deque(group_learnings(pending, seeds_per_process))
    running: dict[Any, tuple[Learning, ...]] = {}
    report = ExecutionReport()
    bar = tqdm(
        total=total,
        initial=total - len(pending),
        desc="learnings",
        unit="learning",
        file=sys.stderr,
        dynamic_ncols=True,
        disable=not progress,
    )
    try:
        try:
            while queue or running:
                with _sigint_held():  # a Ctrl-C here stops once ``running`` holds the handle
                    while queue and len(running) < backend.slots:
                        group = queue.popleft()
                        running[backend.submit(group)] = group
                bar.set_postfix_str(f"running={_count(running)} left={_count(queue)}")
                fault_point("experiment.wait")
                for handle in backend.wait(list(running), timeout=1.0):
                    group = running.pop(handle)
                    _collect(backend, handle, group, report)
                    text = f"running={_count(running)} left={_count(queue)}"
                    bar.set_postfix_str(text, refresh=False)
                    bar.update(len(group))
        except KeyboardInterrupt:
            bar.set_postfix_str("stopping at checkpoints (Ctrl-C again to kill)")
            report.not_started.extend(learning.name for group in queue for learning in group)
            _stop_running(backend, running, report)
            raise ExperimentInterrupted(report) from None
    finally:
        bar.close()
    return report


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold a SIGINT that arrives inside the block, and deliver it again at the block's end.

    So a Ctrl-C cannot strike between submitting a learning and recording its handle; the
    signal then reaches the handler in place before the block (Python's raises
    ``KeyboardInterrupt``). Outside the main thread (where handlers cannot be set) a no-op.
    """
    held: list[int] = []
    try:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        # a handler not set from Python reads as None: restore the default action then
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
        if held:  # (an error of the block gives way to the Ctrl-C, as it would have)
            signal.raise_signal(signal.SIGINT)


def _count(groups: Any) -> int:
    """Learnings in groups (a queue of groups, or a mapping whose values are groups)."""
    values = groups.values() if isinstance(groups, dict) else groups
    return sum(len(group) for group in values)


def _collect(
    backend: Backend, handle: Any, group: tuple[Learning, ...], report: ExecutionReport
) -> None:
    try:
        results = backend.result(handle)
    except futures.CancelledError:
        report.not_started.extend(learning.name for learning in group)
    except Exception as error:  # any learning's failure is reported, the others go on
        report.failed.extend((learning.name, f"{type(error).__name__}: {error}")
                             for learning in group)  # fmt: skip
    else:
        lists = {"finished": report.finished, "interrupted": report.interrupted}
        for result in results:
            if result.status == "failed":
                report.failed.append((result.name, result.message))
            else:
                lists.get(result.status, report.not_started).append(result.name)


def _stop_running(
    backend: Backend, running: dict[Any, tuple[Learning, ...]], report: ExecutionReport
) -> None:
    try:
        backend.interrupt(list(running))
        while running:
            for handle in backend.wait(list(running), timeout=0.5):
                _collect(backend, handle, running.pop(handle), report)
    except KeyboardInterrupt:
        backend.terminate()
        report.interrupted.extend(learning.name for group in running.values() for learning in group)
        running.clear()
