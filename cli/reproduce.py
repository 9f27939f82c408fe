"""``crowdnav-pz reproduce``: the paper's experiment, every learning a run directory, then tables.

The experiment (SPEC, "The experiment to reproduce"): the methods CADRL (shaping ``none``),
CADRL+DTA (``dta``) and CADRL+NRS (``nrs``), ``learnings`` learnings each (seeds
``0 .. learnings - 1``) on the default world, with the paper's budget (TrainConfig's defaults)
unless overridden. ``--ablation`` adds DTA with each open-point option switched
(``dta+update_on_failure``, ``dta+zero_terminal_potential``, ``dta+shape_lookahead``).

Layout of ``--out DIR``:

* ``experiment.json``: the experiment's settings (methods, learnings, budget) and the package
  version; ``--resume`` with other settings is refused;
* ``runs/<method>_seed<S>/``: one ordinary run directory per learning, exactly what
  ``crowdnav-pz train --shaping <method> --seed S --out ...`` makes (so ``crowdnav-pz
  evaluate`` and ``train --resume`` work on it); a method ``dta+OPTION`` is ``--shaping dta``
  with that option switched;
* ``curves_total_reward.png``, ``curves_navigation_time.png`` and ``curves.csv``: per training
  episode, the running mean over ``window`` (20) episodes of each learning, then the mean and
  standard error over learnings (one line and shaded band per method);
* ``table.md``, ``table.csv``, ``results.json``: success, navigation time (timeouts counted as
  the 25 s limit: ``evaluation.json``'s ``navigation_time``), collision and total reward, and
  the first training episode at which the running mean of total reward reaches ``0.08``, each
  as mean +- standard error over learnings, next to the paper's numbers.

Statistics: the standard error is ``std(ddof=1) / sqrt(n)`` over the ``n`` learnings; it is
NaN for ``n = 1`` (``null`` in JSON, empty in CSV, ``n/a`` in the table). The running mean at
episode ``e`` is the mean over episodes ``e - window + 1 .. e``, so curves start at episode
``window - 1`` (episode numbers are 0-based, as in ``episodes.csv``). A learning whose running
mean never reaches the threshold is counted as "not reached": the table reports
"reached in k/n" and the mean +- standard error of the first-reach episode over those k.

Execution: every learning is an independent process (``--backend local``: a spawn-context
process pool with ``--workers`` processes, default the cores this process may use) or a Ray
task with ``num_cpus=1`` (``--backend ray``); both call the same :func:`run_learning`
(``Trainer(threads=1).run(resume=True)``), so results are byte-identical. A finished learning
is one with ``evaluation.json``; it is never retrained. Ctrl-C asks every running learning to
stop at its next episode boundary with a checkpoint and exits with 130; ``--resume`` then runs
only what is missing, and on a finished experiment only aggregates again. (On the Ray
backend, Ctrl-C cancels the tasks; each keeps its last periodic checkpoint.)
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import importlib.util
import io
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from concurrent import futures
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from crowdnav_pz import __version__
from crowdnav_pz.agents.config import TrainConfig
from crowdnav_pz.agents.rundir import read_episodes
from crowdnav_pz.agents.train import Trainer, TrainingInterrupted
from crowdnav_pz.experiment.shapers import build_shaper
from crowdnav_pz.files.atomic import (
    atomic_open,
    check_output_directory,
    holds_files,
    remove_stale_temporaries,
)
from crowdnav_pz.files.checked_json import read_json, write_json
from crowdnav_pz.files.faults import fault_point
from crowdnav_pz.shaping import SHAPING_METHODS, SHAPING_OPTIONS, resolve_options

PAPER_METHODS: tuple[str, ...] = ("none", "dta", "nrs")
"""The paper's three methods: CADRL, CADRL+DTA, CADRL+NRS."""
ABLATION_OPTIONS: tuple[str, ...] = tuple(
    name for name, default in SHAPING_OPTIONS["dta"].items() if isinstance(default, bool)
)
"""DTA's open-point options (SPEC "Shaping"), each switched in one ``--ablation`` method."""
ABLATION_METHODS: tuple[str, ...] = tuple(f"dta+{name}" for name in ABLATION_OPTIONS)
"""The methods ``--ablation`` adds: ``dta+update_on_failure`` and so on."""
PAPER_RESULTS: Mapping[str, Mapping[str, float]] = {
    method: dict(
        zip(("success_rate", "navigation_time", "collision_rate", "total_reward"), row, strict=True)
    )
    for method, row in (
        ("dta", (0.5, 17.2, 0.0, 0.19)),
        ("none", (0.4, 18.4, 0.0, 0.17)),
        ("nrs", (0.1, 22.7, 0.0, 0.04)),
    )
}
"""The paper's table (success rate, navigation time in s, collision rate, total reward)."""
TABLE_METRICS: tuple[tuple[str, str, int, int], ...] = (
    ("success_rate", "success", 2, 1),
    ("navigation_time", "nav. time (s)", 1, 1),
    ("collision_rate", "collision", 2, 2),
    ("total_reward", "total reward", 3, 2),
)
"""``evaluation.json`` keys of the table, column titles, decimals (ours, the paper's)."""
EXTRA_METRICS: tuple[str, ...] = (
    "timeout_rate",
    "navigation_time_success",
    "discomfort_frequency",
)
"""Further ``evaluation.json`` keys summarised in ``results.json`` (None values are skipped)."""
WINDOW = 20
"""Episodes of the running mean of the learning curves (the paper's figures)."""
REACH_THRESHOLD = 0.08
"""Total reward the paper's text uses to compare learning speed ("reached 0.08")."""
OUTPUT_FILES: tuple[str, ...] = (
    "curves_total_reward.png",
    "curves_navigation_time.png",
    "curves.csv",
    "table.md",
    "table.csv",
    "results.json",
)
"""What an experiment writes next to ``experiment.json`` and ``runs/``."""
CURVE_COLUMNS: tuple[str, ...] = (
    "method",
    "episode",
    "learnings",
    "total_reward_mean",
    "total_reward_se",
    "navigation_time_mean",
    "navigation_time_se",
)
"""Columns of ``curves.csv`` (one row per method and episode where the running mean exists)."""
EXPERIMENT_FORMAT = 1
"""Version of ``experiment.json``'s layout."""
BACKENDS: tuple[str, ...] = ("local", "ray")
"""Where learnings run: a local spawn process pool, or Ray tasks."""

_TRAIN_DEFAULTS = TrainConfig()
_LABELS = {"none": "CADRL", "dta": "CADRL+DTA", "nrs": "CADRL+NRS"}
_RAY_HINT = "--backend ray needs ray: pip install 'crowdnav-pz[ray]'"


# ---------------------------------------------------------------------- methods
@dataclass(frozen=True)
class Method:
    """A method of the experiment: a shaping method with some boolean options switched."""

    shaping: str
    """The shaping method (``none``, ``dta`` or ``nrs``)."""
    switched: tuple[str, ...] = ()
    """Boolean options of ``shaping`` set to the opposite of their default, in table order."""

    @property
    def name(self) -> str:
        """``shaping`` then ``+option`` per switched option, e.g. ``dta+shape_lookahead``."""
        return "+".join((self.shaping, *self.switched))

    @property
    def label(self) -> str:
        """Display name: ``CADRL``, ``CADRL+DTA``, ``CADRL+DTA (shape_lookahead)``."""
        base = _LABELS.get(self.shaping, self.shaping)
        return f"{base} ({', '.join(self.switched)})" if self.switched else base

    @property
    def shaping_options(self) -> dict[str, object]:
        """The method's full, resolved option set (as a run's ``config.json`` records it)."""
        defaults = SHAPING_OPTIONS[self.shaping]
        return resolve_options(self.shaping, {name: not defaults[name] for name in self.switched})


def parse_method(name: str) -> Method:
    """The method named ``shaping[+option...]``; a ``ValueError`` naming it when unknown."""
    if not isinstance(name, str):
        raise ValueError(f"method {name!r} must be a string")
    shaping, *options = name.strip().split("+")
    accepted = ", ".join((*PAPER_METHODS, *ABLATION_METHODS))
    if shaping not in SHAPING_METHODS:
        raise ValueError(
            f"method {name!r} is unknown; accepted: {accepted} (or METHOD+OPTION for another "
            "boolean shaping option)"
        )
    flags = [key for key, value in SHAPING_OPTIONS[shaping].items() if isinstance(value, bool)]
    for option in options:
        if option not in flags:
            raise ValueError(
                f"method {name!r}: {option!r} is not a boolean option of {shaping!r}; accepted: "
                f"{', '.join(flags) if flags else 'none'}"
            )
    if len(set(options)) != len(options):
        raise ValueError(f"method {name!r} switches an option twice")
    return Method(shaping, tuple(option for option in flags if option in options))


def method_label(name: str) -> str:
    """Display name of a method name (the name itself when it is not a method)."""
    try:
        return parse_method(name).label
    except ValueError:
        return name


# ---------------------------------------------------------------------- settings
def _check_count(name: str, value: object, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name}={value!r} must be an integer >= {low}")


@dataclass(frozen=True)
class ExperimentConfig:
    """The experiment's settings, recorded in ``experiment.json``; defaults are the paper's."""

    methods: tuple[str, ...] = PAPER_METHODS
    """Method names (canonical ``shaping[+option...]``), in table order."""
    learnings: int = 10
    """Learnings per method (>= 1); learning ``k`` has seed ``k``."""
    il_episodes: int = _TRAIN_DEFAULTS.il_episodes
    """Imitation episodes of every learning (>= 0)."""
    episodes: int = _TRAIN_DEFAULTS.episodes
    """RL episodes of every learning (>= 0)."""
    test_episodes: int = _TRAIN_DEFAULTS.test_episodes
    """Greedy test episodes after every learning (>= 1)."""
    store_timeouts: bool = _TRAIN_DEFAULTS.store_timeouts
    """Also learn from timeout episodes (``train --store-timeouts``; CrowdNav drops them)."""

    def __post_init__(self) -> None:
        if isinstance(self.methods, str) or not isinstance(self.methods, tuple | list):
            raise ValueError(f"methods={self.methods!r} must be a sequence of method names")
        if not self.methods:
            raise ValueError("methods is empty; name at least one of " + ", ".join(PAPER_METHODS))
        names = tuple(parse_method(name).name for name in self.methods)
        for name in names:
            if names.count(name) > 1:
                raise ValueError(f"method {name!r} is listed twice")
        object.__setattr__(self, "methods", names)
        _check_count("learnings", self.learnings, 1)
        if not isinstance(self.store_timeouts, bool):
            raise ValueError(f"store_timeouts={self.store_timeouts!r} must be true or false")
        self.train_config(names[0], 0)  # TrainConfig checks the budget and names the field

    def train_config(self, method: str, seed: int) -> TrainConfig:
        """The settings of one learning: ``crowdnav-pz train --shaping ... --seed seed``'s."""
        parsed = parse_method(method)
        return dataclasses.replace(
            _TRAIN_DEFAULTS,
            seed=seed,
            shaping=parsed.shaping,
            shaping_options=parsed.shaping_options,
            il_episodes=self.il_episodes,
            episodes=self.episodes,
            test_episodes=self.test_episodes,
            store_timeouts=self.store_timeouts,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return {**dataclasses.asdict(self), "methods": list(self.methods)}

    @classmethod
    def from_dict(cls, data: object) -> ExperimentConfig:
        """The inverse of :meth:`to_dict`; a ``ValueError`` on unknown or bad fields."""
        if not isinstance(data, dict):
            raise ValueError("experiment settings must be a JSON object")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown experiment setting(s): {', '.join(unknown)}")
        values = dict(data)
        if isinstance(values.get("methods"), list):
            values["methods"] = tuple(values["methods"])
        return cls(**values)


QUICK = ExperimentConfig(learnings=2, il_episodes=50, episodes=100, test_episodes=20)
"""``--quick``: 2 learnings per method on a small budget (every output; about a minute on two
cores); explicit options win."""


@dataclass(frozen=True)
class ReproduceArgs:
    """Arguments of ``crowdnav-pz reproduce``: the experiment and how to run it."""

    out: Path
    """Experiment directory (``experiment.json``, ``runs/``, tables, curves)."""
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    """What to run (recorded; ``--resume`` must not change it)."""
    resume: bool = False
    """Continue the experiment in ``out``: run only missing learnings, then aggregate."""
    workers: int | None = None
    """Learnings at once (>= 1); None: the cores this process may use (Ray: cluster CPUs)."""
    backend: str = "local"
    """``local`` (spawn process pool) or ``ray`` (Ray tasks, ``num_cpus=1`` each)."""
    ray_address: str | None = None
    """Address of a Ray cluster to join (``ray.init(address=...)``); None: a local instance."""
    window: int = WINDOW
    """Episodes of the learning curves' running mean (>= 1); an aggregation setting."""
    threshold: float = REACH_THRESHOLD
    """Total reward whose first reach (by the running mean) the table reports."""
    progress: bool = True
    """Show a progress bar (learnings done, running, left) on stderr."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if not isinstance(self.experiment, ExperimentConfig):
            raise ValueError("experiment must be an ExperimentConfig")
        if self.workers is not None:
            _check_count("workers", self.workers, 1)
        if self.backend not in BACKENDS:
            raise ValueError(
                f"backend {self.backend!r} is unknown; accepted: {', '.join(BACKENDS)}"
            )
        if self.ray_address is not None and self.backend != "ray":
            raise ValueError("--ray-address needs --backend ray")
        if self.backend == "ray" and importlib.util.find_spec("ray") is None:
            raise ValueError(_RAY_HINT)
        _check_count("window", self.window, 1)
        if not (isinstance(self.threshold, int | float) and math.isfinite(self.threshold)):
            raise ValueError(f"threshold={self.threshold!r} must be a finite number")

    @property
    def runs_dir(self) -> Path:
        """Where the run directories go."""
        return self.out / "runs"


def default_workers() -> int:
    """The number of cores this process may run on (``sched_getaffinity``, else cpu_count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------------- the directory
def experiment_record(
    experiment: ExperimentConfig, window: int = WINDOW, threshold: float = REACH_THRESHOLD
) -> dict[str, Any]:
    """What ``experiment.json`` holds: the settings (compared on ``--resume``), the default
    aggregation settings of later ``--resume`` runs, the seeds and the run directories."""
    return {
        "format": EXPERIMENT_FORMAT,
        "crowdnav_pz_version": __version__,
        "experiment": experiment.to_dict(),
        "aggregation": {"window": window, "threshold": threshold},
        "seeds": list(range(experiment.learnings)),
        "runs": {
            method: [f"runs/{run_name(method, seed)}" for seed in range(experiment.learnings)]
            for method in experiment.methods
        },
    }


def run_name(method: str, seed: int) -> str:
    """The run directory's name of one learning, e.g. ``dta_seed3``."""
    return f"{method}_seed{seed}"


def read_experiment(out: Path) -> ExperimentConfig | None:
    """The settings in ``out/experiment.json``; None without one; ``ValueError`` if broken."""
    record = _read_record(Path(out) / "experiment.json")
    if record is None:
        return None
    try:
        return ExperimentConfig.from_dict(record["experiment"])
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"{Path(out) / 'experiment.json'}: bad experiment settings ({error})"
        ) from None


def read_aggregation(out: Path) -> dict[str, Any]:
    """The aggregation settings stored in ``out/experiment.json`` (empty without them)."""
    record = _read_record(Path(out) / "experiment.json")
    stored = record.get("aggregation") if record is not None else None
    return dict(stored) if isinstance(stored, dict) else {}


def _read_record(path: Path) -> dict[str, Any] | None:
    if not path.exists():
        return None
    record = read_json(path)
    if not isinstance(record, dict) or "experiment" not in record:
        raise ValueError(f"{path}: not a crowdnav-pz experiment record")
    return record


def resolve_experiment(
    out: Path, requested: Mapping[str, Any], resume: bool
) -> tuple[ExperimentConfig, bool]:
    """The experiment to run in ``out`` and whether ``out`` already holds it.

    ``requested`` holds the settings given on the command line (others take the stored ones on
    ``--resume``, else the defaults). Refused (``ValueError``, nothing written): ``out`` is a
    file; ``out`` holds another experiment's settings; ``out`` holds this experiment without
    ``--resume``; ``out`` is a non-empty directory without ``experiment.json``.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")
    stored = read_experiment(out)
    if stored is None:
        if holds_files(out):  # a killed writer's temporary file does not count
            raise ValueError(
                f"--out {out} is not empty and holds no experiment.json: it is not an "
                "experiment directory; choose another --out"
            )
        return ExperimentConfig(**requested), False
    # on --resume the settings not given are the stored ones; otherwise the defaults
    wanted = dataclasses.replace(stored, **requested) if resume else ExperimentConfig(**requested)
    if wanted != stored:
        raise ValueError(
            f"{out / 'experiment.json'} holds another experiment's settings "
            f"({_differences(stored, wanted)}); resume with the same settings or choose "
            "another --out"
        )
    if not resume:
        raise ValueError(
            f"--out {out} already holds this experiment; pass --resume to finish it (or to "
            "aggregate it again), or choose another --out"
        )
    return stored, True


def _differences(stored: ExperimentConfig, wanted: ExperimentConfig) -> str:
    names = [f.name for f in dataclasses.fields(ExperimentConfig)]
    differing = [n for n in names if getattr(stored, n) != getattr(wanted, n)]
    return ", ".join(
        f"{n}: {_show(getattr(stored, n))} there, {_show(getattr(wanted, n))} here"
        for n in differing
    )


def _show(value: object) -> str:
    return ",".join(value) if isinstance(value, tuple) else repr(value)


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
        return (self.run_dir / "evaluation.json").exists()


@dataclass(frozen=True)
class LearningResult:
    """What a learning reports back."""

    name: str
    """The run directory's name."""
    status: str
    """``finished``, ``interrupted`` (stopped at a checkpoint) or ``not_started`` (Ctrl-C)."""
    message: str = ""
    """Where it stopped, for ``interrupted``."""
    evaluation: dict[str, Any] | None = None
    """The evaluation metrics, for ``finished``."""


def learnings(args: ReproduceArgs) -> list[Learning]:
    """Every learning of the experiment, seed by seed (so early results cover every method)."""
    runs = args.runs_dir.resolve()
    experiment = args.experiment
    return [
        Learning(method, experiment.train_config(method, seed), runs / run_name(method, seed))
        for seed in range(experiment.learnings)
        for method in experiment.methods
    ]


_WORKER_STOP: Any = None  # a worker process's stop event (set by _init_worker), else None


def run_learning(learning: Learning) -> LearningResult:
    """Train (or resume) one learning in its run directory: the same on every backend.

    ``Trainer(config, run_dir, threads=1).run(resume=True)``: a new directory starts, a
    half-finished one continues from its checkpoint, a finished one is only read.
    """
    if _WORKER_STOP is not None and _WORKER_STOP.is_set():
        return LearningResult(learning.name, "not_started")
    config = learning.config
    trainer = Trainer(
        config, learning.run_dir, shaper=build_shaper(config), progress=False, threads=1
    )
    try:
        evaluation = trainer.run(resume=True)
    except TrainingInterrupted as stop:
        return LearningResult(learning.name, "interrupted", str(stop))
    return LearningResult(learning.name, "finished", evaluation=evaluation)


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

    def submit(self, learning: Learning) -> Any:
        """Start one learning; return its handle."""

    def wait(self, handles: list[Any], timeout: float) -> list[Any]:
        """The handles of ``handles`` that are done (waiting at most ``timeout`` s)."""

    def result(self, handle: Any) -> LearningResult:
        """The result of a done handle (raises the learning's error)."""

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

    def submit(self, learning: Learning) -> futures.Future[LearningResult]:
        """Queue ``learning`` on the pool.

        The first submit spawns the workers; SIGINT is ignored meanwhile, so that the workers
        start with it ignored and a Ctrl-C during their start-up cannot kill them half-way.
        """
        try:
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread: leave signals alone
            return self._pool.submit(run_learning, learning)
        try:
            return self._pool.submit(run_learning, learning)
        finally:
            signal.signal(signal.SIGINT, previous)

    def wait(self, handles: list[Any], timeout: float) -> list[Any]:
        """Done futures."""
        done, _ = futures.wait(handles, timeout=timeout, return_when=futures.FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Any) -> LearningResult:
        """The future's result."""
        return handle.result()

    def interrupt(self, handles: list[Any]) -> None:
        """Set the stop event (the workers' watchers signal their Trainers)."""
        self._stop.set()
        for handle in handles:
            handle.cancel()

    def terminate(self) -> None:
        """Kill the worker processes (checkpoints are atomic, so they stay usable)."""
        for child in multiprocessing.active_children():
            child.terminate()

    def close(self) -> None:
        """Shut the pool down, waiting for its workers."""
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayBackend:
    """Ray tasks (``num_cpus=1`` each) on a local instance or a cluster at ``address``.

    The run directories are written by the tasks: on a multi-node cluster ``--out`` must be
    on a file system every node sees, and every node needs this package installed.
    """

    def __init__(self, address: str | None, workers: int | None) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError(_RAY_HINT) from None
        self._ray = ray
        self._owned = not ray.is_initialized()
        if self._owned:
            if address is None:
                ray.init(num_cpus=workers, include_dashboard=False)
            else:
                ray.init(address=address)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = workers if workers is not None else max(1, cpus)
        self._task = ray.remote(num_cpus=1, max_retries=0)(run_learning)

    def submit(self, learning: Learning) -> Any:
        """Start a Ray task."""
        return self._task.remote(learning)

    def wait(self, handles: list[Any], timeout: float) -> list[Any]:
        """Done object refs."""
        done, _ = self._ray.wait(handles, num_returns=1, timeout=timeout)
        return list(done)

    def result(self, handle: Any) -> LearningResult:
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
) -> ExecutionReport:
    """Run ``pending`` on ``backend``, at most ``backend.slots`` at once.

    Raises:
        ExperimentInterrupted: after Ctrl-C (the report is its argument); a second Ctrl-C
            while waiting for the learnings to stop terminates them.
    """
    from tqdm import tqdm

    total = len(pending) if total is None else total
    queue = deque(pending)
    running: dict[Any, Learning] = {}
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
                while queue and len(running) < backend.slots:
                    learning = queue.popleft()
                    running[backend.submit(learning)] = learning
                bar.set_postfix_str(f"running={len(running)} left={len(queue)}")
                fault_point("experiment.wait")
                for handle in backend.wait(list(running), timeout=1.0):
                    _collect(backend, handle, running.pop(handle), report)
                    bar.set_postfix_str(f"running={len(running)} left={len(queue)}", refresh=False)
                    bar.update(1)
        except KeyboardInterrupt:
            bar.set_postfix_str("stopping at checkpoints (Ctrl-C again to kill)")
            report.not_started.extend(learning.name for learning in queue)
            _stop_running(backend, running, report)
            raise ExperimentInterrupted(report) from None
    finally:
        bar.close()
    return report


def _collect(backend: Backend, handle: Any, learning: Learning, report: ExecutionReport) -> None:
    try:
        result = backend.result(handle)
    except futures.CancelledError:
        report.not_started.append(learning.name)
    except Exception as error:  # any learning's failure is reported, the others go on
        report.failed.append((learning.name, f"{type(error).__name__}: {error}"))
    else:
        lists = {"finished": report.finished, "interrupted": report.interrupted}
        lists.get(result.status, report.not_started).append(learning.name)


def _stop_running(backend: Backend, running: dict[Any, Learning], report: ExecutionReport) -> None:
    try:
        backend.interrupt(list(running))
        while running:
            for handle in backend.wait(list(running), timeout=0.5):
                _collect(backend, handle, running.pop(handle), report)
    except KeyboardInterrupt:
        backend.terminate()
        report.interrupted.extend(learning.name for learning in running.values())
        running.clear()


# ---------------------------------------------------------------------- aggregation
@dataclass(frozen=True)
class RunData:
    """What aggregation reads from one run directory."""

    run_dir: Path
    """The run directory."""
    returns: np.ndarray
    """Unshaped discounted return of every RL episode (``episodes.csv``'s ``return``)."""
    navigation_times: np.ndarray
    """Length of every RL episode (s): steps x dt, so a timeout counts the full 25 s limit."""
    evaluation: Mapping[str, Any]
    """``evaluation.json``."""


def read_run(run_dir: Path) -> RunData:
    """Read ``episodes.csv`` and ``evaluation.json`` of a finished run directory (both
    checked: the rows against ``checkpoint.pt``, the evaluation by its checksum)."""
    run_dir = Path(run_dir)
    path = run_dir / "episodes.csv"
    rows = read_episodes(run_dir)  # checked against the run's checkpoint
    try:
        values = np.array(
            [(float(row["return"]), float(row["navigation_time"])) for row in rows], dtype=float
        ).reshape(-1, 2)
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{path}: not a number ({error})") from None
    if not np.isfinite(values).all():
        raise ValueError(f"{path}: holds a return or navigation time that is not finite")
    evaluation = read_json(run_dir / "evaluation.json")
    if not isinstance(evaluation, dict):
        raise ValueError(f"{run_dir / 'evaluation.json'}: not an evaluation record")
    return RunData(run_dir, values[:, 0], values[:, 1], evaluation)


def running_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing means over ``window`` values: entry ``i`` is the mean of ``values[i:i+window]``.

    So entry ``i`` belongs to episode ``i + window - 1``; the result has
    ``max(0, len(values) - window + 1)`` entries.
    """
    values = np.asarray(values, dtype=float)
    if len(values) < window:
        return np.zeros(0)
    sums = np.cumsum(np.concatenate([[0.0], values]))
    return (sums[window:] - sums[:-window]) / window


def mean_and_standard_error(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Over axis 0, ignoring NaN: the mean, ``std(ddof=1)/sqrt(n)`` (NaN for n < 2), and n."""
    values = np.asarray(values, dtype=float)
    count = np.sum(np.isfinite(values), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.nansum(values, axis=0)
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        squares = np.nansum((values - mean) ** 2, axis=0)
        std = np.sqrt(squares / np.maximum(count - 1, 1))
        error = np.where(count > 1, std / np.sqrt(np.maximum(count, 1)), np.nan)
    return mean, error, count


def first_reach(returns: np.ndarray, window: int, threshold: float) -> int | None:
    """The first episode (0-based) whose running mean of ``returns`` is >= ``threshold``."""
    means = running_mean(returns, window)
    hits = np.flatnonzero(means >= threshold)
    return int(hits[0]) + window - 1 if len(hits) else None


@dataclass(frozen=True)
class Statistic:
    """A quantity over learnings: its values, mean and standard error."""

    values: tuple[float, ...]
    """One value per learning that has it."""
    mean: float
    """Mean (NaN without values)."""
    standard_error: float
    """``std(ddof=1) / sqrt(n)``; NaN for n < 2."""

    @classmethod
    def of(cls, values: Iterable[float | None]) -> Statistic:
        """The statistic of ``values`` (None entries are left out)."""
        kept = tuple(float(v) for v in values if v is not None)
        mean, error, _ = mean_and_standard_error(np.array(kept, dtype=float).reshape(-1, 1))
        return cls(kept, float(mean[0]), float(error[0]))

    @property
    def count(self) -> int:
        """n."""
        return len(self.values)


@dataclass(frozen=True)
class MethodSummary:
    """One method's row of the table."""

    method: str
    """Method name."""
    label: str
    """Display name."""
    run_dirs: tuple[Path, ...]
    """Its learnings' run directories."""
    metrics: Mapping[str, Statistic]
    """Evaluation metric (``evaluation.json`` key) -> statistic over learnings."""
    first_reach: tuple[int | None, ...]
    """Per learning: first episode whose running mean of total reward reaches the threshold."""
    reach: Statistic
    """The statistic of ``first_reach`` over the learnings that reach it."""
    paper: Mapping[str, float] | None
    """The paper's numbers for this method, or None."""


@dataclass(frozen=True)
class MethodCurves:
    """One method's learning curves: per episode, mean and standard error over learnings."""

    method: str
    """Method name."""
    label: str
    """Display name."""
    episodes: np.ndarray
    """Training episodes (0-based) where the running mean exists."""
    learnings: np.ndarray
    """Learnings contributing at each episode."""
    total_reward: tuple[np.ndarray, np.ndarray]
    """(mean, standard error) of the running mean of the total reward."""
    navigation_time: tuple[np.ndarray, np.ndarray]
    """(mean, standard error) of the running mean of the navigation time (s)."""


@dataclass(frozen=True)
class Aggregate:
    """Everything the tables and curves show."""

    window: int
    """Running-mean window (episodes)."""
    threshold: float
    """First-reach total reward."""
    summaries: tuple[MethodSummary, ...]
    """Table rows, in method order."""
    curves: tuple[MethodCurves, ...]
    """Curves, in method order."""


def aggregate(
    runs: Mapping[str, Sequence[Path]], window: int = WINDOW, threshold: float = REACH_THRESHOLD
) -> Aggregate:
    """Tables and curves of finished run directories, grouped by method (in mapping order)."""
    return aggregate_runs(
        {method: [read_run(path) for path in paths] for method, paths in runs.items()},
        window,
        threshold,
    )


def aggregate_runs(
    runs: Mapping[str, Sequence[RunData]], window: int = WINDOW, threshold: float = REACH_THRESHOLD
) -> Aggregate:
    """:func:`aggregate` on data already read (pure: no file access)."""
    _check_count("window", window, 1)
    summaries = []
    curves = []
    for method, data in runs.items():
        if not data:
            raise ValueError(f"method {method!r} has no finished learning to aggregate")
        label = method_label(method)
        metrics = {
            key: Statistic.of(_metric(run, key) for run in data)
            for key in (*(m[0] for m in TABLE_METRICS), *EXTRA_METRICS)
        }
        reached = tuple(first_reach(run.returns, window, threshold) for run in data)
        summaries.append(
            MethodSummary(
                method,
                label,
                tuple(run.run_dir for run in data),
                metrics,
                reached,
                Statistic.of(reached),
                PAPER_RESULTS.get(method),
            )
        )
        curves.append(_curves(method, label, data, window))
    return Aggregate(window, float(threshold), tuple(summaries), tuple(curves))


def _metric(run: RunData, key: str) -> float | None:
    value = run.evaluation.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{run.run_dir / 'evaluation.json'}: {key}={value!r} is not a number")
    return float(value)


def _curves(method: str, label: str, data: Sequence[RunData], window: int) -> MethodCurves:
    def band(series: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        length = max(len(s) for s in series)
        table = np.full((len(series), length), np.nan)
        for row, values in zip(table, series, strict=True):
            row[: len(values)] = values
        return mean_and_standard_error(table)

    reward_mean, reward_se, count = band([running_mean(run.returns, window) for run in data])
    time_mean, time_se, _ = band([running_mean(run.navigation_times, window) for run in data])
    episodes = np.arange(len(reward_mean)) + window - 1
    return MethodCurves(
        method, label, episodes, count, (reward_mean, reward_se), (time_mean, time_se)
    )


# ---------------------------------------------------------------------- rendering
def _number(value: float) -> str:
    return repr(float(value)) if math.isfinite(value) else ""


def _json_number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _plus_minus(statistic: Statistic, decimals: int) -> str:
    if not statistic.count:
        return "n/a"
    error = (
        f"{statistic.standard_error:.{decimals}f}"
        if math.isfinite(statistic.standard_error)
        else "n/a"
    )
    return f"{statistic.mean:.{decimals}f} ± {error}"


def _reach_text(summary: MethodSummary) -> str:
    reached = f"{summary.reach.count}/{len(summary.first_reach)}"
    if not summary.reach.count:
        return f"reached in {reached}"
    return f"reached in {reached}: {_plus_minus(summary.reach, 0)}"


def table_markdown(result: Aggregate) -> str:
    """``table.md``: the table with the paper's numbers in adjacent columns, and its notes."""
    header = ["method", "learnings"]
    for _, title, _, _ in TABLE_METRICS:
        header += [title, "paper"]
    header.append(f"first episode with total reward >= {result.threshold:g}")
    lines = [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join("---" for _ in header) + " |",
    ]
    for summary in result.summaries:
        cells = [summary.label, str(len(summary.run_dirs))]
        for key, _, decimals, paper_decimals in TABLE_METRICS:
            paper = summary.paper.get(key) if summary.paper else None
            cells += [
                _plus_minus(summary.metrics[key], decimals),
                "" if paper is None else f"{paper:.{paper_decimals}f}",
            ]
        cells.append(_reach_text(summary))
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Mean ± standard error over learnings (std with ddof=1 / sqrt(n); n/a for one "
        "learning). Success and collision are rates over each learning's test episodes; "
        "navigation time (s) is the mean episode length with a timeout counted as the full 25 s "
        "(the paper's way); total reward is the mean discounted, unshaped return. The last "
        f"column: the first training episode (0-based) at which the running mean over "
        f"{result.window} episodes of the total reward reaches {result.threshold:g}, as "
        "'reached in k/n' and the mean ± standard error over those k learnings (learnings that "
        "never reach it are left out of the mean). Paper: Okudo & Yamada, arXiv 2104.06410.",
        "",
    ]
    return "\n".join(lines)


def table_csv(result: Aggregate) -> str:
    """``table.csv``: the table's numbers at full precision (empty cells for NaN/missing)."""
    header = ["method", "label", "learnings"]
    for key, *_ in TABLE_METRICS:
        header += [f"{key}_mean", f"{key}_se", f"{key}_paper"]
    header += ["first_reach_reached", "first_reach_mean", "first_reach_se"]
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for summary in result.summaries:
        row: list[str] = [summary.method, summary.label, str(len(summary.run_dirs))]
        for key, *_ in TABLE_METRICS:
            statistic = summary.metrics[key]
            paper = summary.paper.get(key) if summary.paper else None
            row += [
                _number(statistic.mean),
                _number(statistic.standard_error),
                "" if paper is None else repr(float(paper)),
            ]
        row += [
            str(summary.reach.count),
            _number(summary.reach.mean),
            _number(summary.reach.standard_error),
        ]
        writer.writerow(row)
    return buffer.getvalue()


def curves_csv(result: Aggregate) -> str:
    """``curves.csv``: :data:`CURVE_COLUMNS`, one row per method and episode."""
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CURVE_COLUMNS)
    for curve in result.curves:
        for index, episode in enumerate(curve.episodes):
            writer.writerow(
                [
                    curve.method,
                    str(int(episode)),
                    str(int(curve.learnings[index])),
                    _number(curve.total_reward[0][index]),
                    _number(curve.total_reward[1][index]),
                    _number(curve.navigation_time[0][index]),
                    _number(curve.navigation_time[1][index]),
                ]
            )
    return buffer.getvalue()


def results_record(result: Aggregate, base: Path | None = None) -> dict[str, Any]:
    """``results.json``: every statistic with its per-learning values (NaN as null)."""

    def statistic(value: Statistic) -> dict[str, Any]:
        return {
            "mean": _json_number(value.mean),
            "standard_error": _json_number(value.standard_error),
            "count": value.count,
            "values": list(value.values),
        }

    def place(path: Path) -> str:
        if base is not None:
            with contextlib.suppress(ValueError):
                return str(Path(path).resolve().relative_to(Path(base).resolve()))
        return str(path)

    methods = {}
    for summary in result.summaries:
        metrics = {}
        for key, value in summary.metrics.items():
            metrics[key] = statistic(value)
            if summary.paper and key in summary.paper:
                metrics[key]["paper"] = summary.paper[key]
        methods[summary.method] = {
            "label": summary.label,
            "learnings": len(summary.run_dirs),
            "runs": [place(path) for path in summary.run_dirs],
            "metrics": metrics,
            "first_reach": {
                **statistic(summary.reach),
                "reached": summary.reach.count,
                "episodes": list(summary.first_reach),
            },
        }
    return {
        "crowdnav_pz_version": __version__,
        "window": result.window,
        "threshold": result.threshold,
        "standard_error": "std(ddof=1) / sqrt(n) over learnings; null for n = 1",
        "navigation_time": "mean episode length (s), a timeout counted as the full time limit",
        "first_reach": (
            "first training episode (0-based) whose running mean of total reward over `window` "
            "episodes is >= threshold; null for a learning that never reaches it; mean and "
            "standard_error over the learnings that reach it"
        ),
        "methods": methods,
    }


def write_outputs(result: Aggregate, out: Path) -> list[Path]:
    """Write :data:`OUTPUT_FILES` into ``out``, each atomically; return their paths."""
    from crowdnav_pz.viz.plots import CurveBand, plot_curves

    out = Path(out)
    written = []
    for name, text in (
        ("curves.csv", curves_csv(result)),
        ("table.md", table_markdown(result)),
        ("table.csv", table_csv(result)),
    ):
        with atomic_open(out / name) as handle:
            handle.write(text)
        written.append(out / name)
    write_json(out / "results.json", results_record(result, base=out))
    written.append(out / "results.json")
    note = (
        f"running mean of {result.window} episodes; line: mean, band: ± standard error "
        "over learnings"
    )
    for name, attribute, ylabel, reference in (
        ("curves_total_reward.png", "total_reward", "total reward", result.threshold),
        ("curves_navigation_time.png", "navigation_time", "navigation time (s)", None),
    ):
        bands = [
            CurveBand(
                f"{curve.label} (n={int(curve.learnings.max()) if len(curve.learnings) else 0})",
                curve.episodes,
                getattr(curve, attribute)[0],
                getattr(curve, attribute)[1],
            )
            for curve in result.curves
        ]
        plot_curves(
            out / name,
            bands,
            ylabel=ylabel,
            title=f"{ylabel.split(' (')[0].capitalize()} per training episode",
            reference=reference,
            note=note,
        )
        written.append(out / name)
    return written


# ---------------------------------------------------------------------- the command
def run_experiment(args: ReproduceArgs) -> tuple[ExecutionReport, Aggregate | None]:
    """Write ``experiment.json``, run the missing learnings, aggregate if every one finished.

    Returns the report and the aggregate (None when a learning failed). Raises
    :class:`ExperimentInterrupted` after Ctrl-C.
    """
    args.out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(args.out)  # left by a writer killed before its rename
    record_path = args.out / "experiment.json"
    if not record_path.exists():  # first, so that the directory is an experiment from now on
        write_json(record_path, experiment_record(args.experiment, args.window, args.threshold))
    args.runs_dir.mkdir(exist_ok=True)
    every = learnings(args)
    pending = [learning for learning in every if not learning.finished]
    report = ExecutionReport()
    if pending:
        backend = make_backend(args, len(pending))
        if args.progress:
            print(
                f"crowdnav-pz reproduce: {len(every)} learnings, {len(every) - len(pending)} "
                f"finished, {len(pending)} to run ({args.backend}, {backend.slots} at once)",
                file=sys.stderr,
            )
        try:
            report = execute(pending, backend, progress=args.progress, total=len(every))
        finally:
            backend.close()
    if report.failed or any(not learning.finished for learning in every):
        return report, None
    runs: dict[str, list[Path]] = {method: [] for method in args.experiment.methods}
    for learning in every:  # seed by seed, so each method's runs are in seed order
        runs[learning.method].append(learning.run_dir)
    result = aggregate(runs, args.window, args.threshold)
    write_outputs(result, args.out)
    return report, result


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``reproduce`` on the ``crowdnav-pz`` subcommands; return its parser."""
    parser = subparsers.add_parser(
        "reproduce",
        help="the paper's experiment: every method x learning, then curves and tables",
        description=(
            "Reproduce the paper's experiment: CADRL, CADRL+DTA and CADRL+NRS, --learnings "
            "learnings each, every one a run directory under OUT/runs, then learning curves "
            "(PNG, CSV) and the results table (Markdown, CSV, JSON) next to the paper's numbers."
        ),
    )
    add_arguments(parser)
    return parser


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``reproduce`` (settings default to None: unset ones keep stored values)."""
    defaults = ExperimentConfig()
    parser.add_argument("--out", type=Path, required=True, help="experiment directory")
    parser.add_argument(
        "--learnings",
        type=int,
        default=None,
        help=f"learnings per method, seeds 0..N-1 (default {defaults.learnings})",
    )
    parser.add_argument(
        "--methods",
        default=None,
        help=f"comma-separated methods (default {','.join(PAPER_METHODS)}; also "
        f"{', '.join(ABLATION_METHODS)})",
    )
    parser.add_argument(
        "--ablation",
        action="store_true",
        help=f"add DTA with each open-point option switched: {', '.join(ABLATION_METHODS)}",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"reduced budget: {QUICK.learnings} learnings, {QUICK.il_episodes} imitation, "
        f"{QUICK.episodes} RL, {QUICK.test_episodes} test episodes (explicit options win)",
    )
    for option, name in (
        ("--il-episodes", "il_episodes"),
        ("--episodes", "episodes"),
        ("--test-episodes", "test_episodes"),
    ):
        text = {
            "il_episodes": "imitation episodes per learning",
            "episodes": "RL episodes per learning",
            "test_episodes": "greedy test episodes per learning",
        }[name]
        parser.add_argument(
            option, type=int, default=None, help=f"{text} (default {getattr(defaults, name)})"
        )
    parser.add_argument(
        "--store-timeouts",
        action="store_const",
        const=True,
        default=None,
        help="every learning also learns from timeout episodes (CrowdNav and the default "
        "drop them)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="learnings at once (default: the cores this process may use; ray: cluster CPUs)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="finish the experiment in --out (only missing learnings run), then aggregate",
    )
    parser.add_argument("--backend", choices=BACKENDS, default="local", help="default local")
    parser.add_argument(
        "--ray-address",
        default=None,
        help="Ray cluster to join (ray.init(address=...)); default: a local instance",
    )
    parser.add_argument(
        "--window",
        type=int,
        default=None,
        help=f"running-mean episodes of the curves (default {WINDOW}; on --resume the stored)",
    )
    parser.add_argument(
        "--threshold",
        type=float,
        default=None,
        help=f"total reward whose first reach is reported (default {REACH_THRESHOLD}; on "
        "--resume the stored)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress display")


def args_from_namespace(namespace: argparse.Namespace) -> ReproduceArgs:
    """Check the command line and the state of ``--out``; ``ValueError`` on bad input.

    Nothing is written here. The experiment's settings: the given options (``--quick`` fills
    in the budget options not given), over the stored ones on ``--resume``, else the defaults;
    ``--window`` and ``--threshold`` likewise (they may differ from the stored ones).
    """
    requested: dict[str, Any] = {}
    if namespace.quick:
        requested.update(
            learnings=QUICK.learnings,
            il_episodes=QUICK.il_episodes,
            episodes=QUICK.episodes,
            test_episodes=QUICK.test_episodes,
        )
    for name in ("learnings", "il_episodes", "episodes", "test_episodes", "store_timeouts"):
        if getattr(namespace, name) is not None:
            requested[name] = getattr(namespace, name)
    if namespace.methods is not None:
        names = [name.strip() for name in namespace.methods.split(",") if name.strip()]
        if not names:
            raise ValueError("--methods is empty; name at least one of " + ", ".join(PAPER_METHODS))
        requested["methods"] = tuple(parse_method(name).name for name in names)
    if namespace.ablation:
        base = requested.get("methods", PAPER_METHODS)
        requested["methods"] = (*base, *(m for m in ABLATION_METHODS if m not in base))
    ExperimentConfig(**requested)  # bad values are refused before --out is looked at
    check_output_directory(namespace.out)
    experiment, existing = resolve_experiment(namespace.out, requested, namespace.resume)
    stored = read_aggregation(namespace.out) if existing else {}
    window = namespace.window if namespace.window is not None else stored.get("window", WINDOW)
    threshold = namespace.threshold
    if threshold is None:
        threshold = stored.get("threshold", REACH_THRESHOLD)
    return ReproduceArgs(
        out=namespace.out,
        experiment=experiment,
        resume=namespace.resume,
        workers=namespace.workers,
        backend=namespace.backend,
        ray_address=namespace.ray_address,
        window=window,
        threshold=threshold,
        progress=not namespace.no_progress,
    )


def reproduce_main(namespace: argparse.Namespace) -> int:
    """Run ``reproduce``: 0 when every learning finished and the tables are written, 1 when a
    learning failed, 130 after Ctrl-C (continue with ``--resume``)."""
    args = args_from_namespace(namespace)
    resume_hint = f"crowdnav-pz reproduce --out {args.out} --resume"
    try:
        report, result = run_experiment(args)
    except ExperimentInterrupted as stop:
        report = stop.args[0] if stop.args else ExecutionReport()
        done = sum(learning.finished for learning in learnings(args))
        print(
            f"crowdnav-pz reproduce: interrupted: {done} of {len(learnings(args))} learnings "
            f"finished, {len(report.interrupted)} stopped at a checkpoint, "
            f"{len(report.not_started)} not started; continue with: {resume_hint}",
            file=sys.stderr,
        )
        return 130
    if result is None:
        for name, error in report.failed:
            print(f"crowdnav-pz reproduce: learning {name} failed: {error}", file=sys.stderr)
        print(
            f"crowdnav-pz reproduce: {len(report.failed)} learning(s) failed; fix the cause "
            f"(or delete their run directories) and continue with: {resume_hint}",
            file=sys.stderr,
        )
        return 1
    print(table_markdown(result), end="")
    print(f"experiment directory: {args.out} ({', '.join(OUTPUT_FILES)})")
    return 0
