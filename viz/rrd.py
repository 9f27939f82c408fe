"""``.rrd`` files: open one for writing (atomically), read one back, summarise its episodes.

Writing goes to a new temporary file next to the target (``.<name>.<random>.tmp``, created
exclusively, so that nothing planted in the folder can redirect it) and is renamed over the
target when the recording closes. When it closes because of an exception (Ctrl-C), the
temporary file replaces the target only if it holds at least one episode (the ones sent
before), else it is removed and the target stays as it was. A killed writer leaves only the
temporary file, which rerun and :class:`rerun.chunk.RrdReader` read up to its last complete
message; an existing target is never touched before the rename.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import uuid
import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rerun as rr

from crowdnav_pz.files.atomic import temporary_sibling
from crowdnav_pz.files.faults import fault_point
from crowdnav_pz.numbers import REALS, check_int
from crowdnav_pz.viz.blueprint import EPISODES, METRICS, default_blueprint
from crowdnav_pz.viz.recorder import OUTCOMES
from crowdnav_pz.viz.rrd_decode import decode_value
from crowdnav_pz.viz.spawn import (
    ViewerStart,
    flush_stream,
    start_grpc_server,
    start_viewer,
    stop_process,
)
from crowdnav_pz.viz.viewers import VIEWERS

APPLICATION_ID = "crowdnav-pz"
"""The rerun application id of every crowdnav-pz recording."""


def _check_output(path: Path) -> None:
    if path.suffix != ".rrd":
        raise ValueError(f"{path}: a recording's file name must end in .rrd")
    if path.is_dir():
        raise ValueError(f"{path} is a directory; give a file name ending in .rrd")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"{path}: {parent} is not a directory")
    if not parent.is_dir():
        raise ValueError(f"{path}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"{path}: the directory {parent} is not writable")


def new_stream(recording_id: str | None = None) -> rr.RecordingStream:
    """An explicit crowdnav-pz rerun stream (no sink yet; ``log_time`` off).

    One stream can write several files in turn (:func:`recording_file` with ``stream=``):
    rerun keeps a few threads per stream for the life of the process, so a long run that
    writes many files should reuse one stream.
    """
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    stream.set_log_time_enabled(False)  # steps and sim_time are the clocks that matter
    return stream


@contextmanager
def recording_file(
    path: str | Path,
    *,
    recording_id: str | None = None,
    viewer: str = "none",
    stream: rr.RecordingStream | None = None,
) -> Iterator[rr.RecordingStream]:
    """An explicit rerun stream writing to ``path`` (``.rrd``), with the default blueprint.

    Args:
        path: the target file; its directory must exist and be writable.
        recording_id: the recording's id (default: a random UUID); ignored with ``stream``.
        viewer: one of :data:`VIEWERS` (only ``none`` with ``stream``).
        stream: a stream from :func:`new_stream` to reuse (its file sink is set to ``path``
            and closed on exit); default: a new stream.

    Yields:
        The :class:`rerun.RecordingStream`; on exit it is flushed and the file renamed into
        place (on an exception only if it holds an episode, see the module docstring).

    Raises:
        ValueError: on a path that cannot be written, an unknown viewer, or a gRPC server
            (``serve``) that cannot start (e.g. its port is taken).

    A desktop viewer (``spawn``) that cannot start (no display, a display that leads
    nowhere, the viewer exits) is a one-line ``RuntimeWarning``, and the file is written
    alone; so is a viewer that stops taking the stream before the end.
    """
    path = Path(path)
    _check_output(path)
    if viewer not in VIEWERS:
        raise ValueError(f"viewer={viewer!r} is unknown; accepted: {', '.join(VIEWERS)}")
    if stream is not None and viewer != "none":
        raise ValueError("a reused stream writes files only: viewer must be 'none'")
    if viewer == "spawn" and not has_display():
        warnings.warn(
            f"{path}: no display for a viewer (DISPLAY and WAYLAND_DISPLAY are unset), so "
            "none is started; the file is still written (watch it where there is a display: "
            f"rerun {path})",
            RuntimeWarning,
            stacklevel=3,
        )
        viewer = "none"
    started = None
    if viewer == "spawn":
        started = start_viewer()
        if started.url is None:
            warnings.warn(
                f"{path}: no viewer ({started.failure}); the file is still written (watch it "
                f"later: crowdnav-pz view {path})",
                RuntimeWarning,
                stacklevel=3,
            )
            viewer = "none"
    server = None
    if viewer == "serve":
        server = start_grpc_server()
        if server.url is None:
            raise ValueError(f"{path}: {server.failure}")
    try:
        partial = _temporary_sibling(path)
    except BaseException:
        _stop_server(server)
        raise
    stream = stream if stream is not None else new_stream(recording_id)
    sinks: list[Any] = [rr.FileSink(str(partial))]
    try:
        if viewer == "spawn" and started is not None:
            sinks.append(rr.GrpcSink(started.url))
        elif server is not None:
            sinks.append(rr.GrpcSink(server.url))
        stream.set_sinks(*sinks, default_blueprint=default_blueprint())
    except Exception as error:  # rerun raises its own kinds for a taken port or a bad path
        stream.disconnect()
        partial.unlink(missing_ok=True)
        _stop_server(server)
        what = {"none": "cannot open it for writing", "spawn": "cannot start a viewer",
                "serve": "cannot stream to the gRPC server"}[viewer]  # fmt: skip
        raise ValueError(f"{path}: {what} ({error})") from None
    try:
        yield stream
    except BaseException:
        _close(stream)
        _stop_server(server)
        if partial.exists() and _holds_episodes(partial):
            os.replace(partial, path)  # an interrupted recording keeps what it finished
        else:
            partial.unlink(missing_ok=True)  # nothing worth keeping: the target stays as it was
        raise
    _close(stream)
    _stop_server(server)
    fault_point(f"write:{path.name}")
    os.replace(partial, path)


def _temporary_sibling(path: Path) -> Path:
    """A new, empty temporary file next to ``path`` for rerun's file sink to write into before
    the rename (:func:`crowdnav_pz.files.atomic.temporary_sibling`)."""
    try:
        descriptor, name = temporary_sibling(path)
    except OSError as error:
        raise ValueError(f"{path}: cannot open it for writing ({error.strerror})") from None
    os.close(descriptor)
    return Path(name)


def _stop_server(server: ViewerStart | None) -> None:
    if server is not None and server.process is not None:
        stop_process(server.process)


def has_display(environ: Mapping[str, str] | None = None) -> bool:
    """Whether a desktop viewer can open a window here: on Linux and the BSDs, ``DISPLAY`` or
    ``WAYLAND_DISPLAY`` is set; other systems are assumed to have a display."""
    environ = os.environ if environ is None else environ
    if not sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def _close(stream: rr.RecordingStream) -> None:
    flush_stream(stream)
    stream.disconnect()


def _holds_episodes(path: Path) -> bool:
    try:
        return EPISODES in read_columns(path)
    except ValueError:
        return False


@dataclass(frozen=True)
class EpisodeSummary:
    """One recorded episode as :func:`inspect_recording` reads it back."""

    episode: int
    """The episode's number (the ``episode`` timeline)."""
    steps: int
    """Env steps recorded (rows of ``metrics/d_min``)."""
    outcome: str
    """``success``, ``collision``, ``timeout``, ``abandoned`` or ``interrupted``."""
    min_separation: float | None
    """Smallest ``d_min`` over the steps (m); None without steps."""
    subgoals_achieved: int
    """Humans the robot passed behind (entered the subgoal cone of)."""


def read_columns(path: str | Path) -> dict[str, list[dict[str, list[Any]]]]:
    """Every chunk of the file's recording, as ``{entity path: [columns of one chunk]}``.

    Each chunk's columns map a column name (``step``, ``episode``, ``Points2D:positions``, ...)
    to its Python values, one per row. ``log_time`` and row ids are left out.

    The file is decoded in a child process (:mod:`crowdnav_pz.viz.rrd_decode`, one per file):
    rerun's reader aborts the process on some damaged files (a Rust panic, SIGABRT), and here
    that is the child's death, reported as a ``ValueError``.

    Raises:
        ValueError: on a missing or unreadable file, one that is not a rerun recording, or one
            that crashes the reader (naming the file and, for a crash, the signal and the
            reader's message).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such recording file")
    document = _decode_in_child(path)
    if "error" in document:
        raise ValueError(f"{path}: {document['error']}")
    entities = document.get("entities")
    if not isinstance(entities, dict) or not all(
        isinstance(chunks, list)
        and all(
            isinstance(chunk, dict) and all(isinstance(v, list) for v in chunk.values())
            for chunk in chunks
        )
        for chunks in entities.values()
    ):
        raise ValueError(f"{path}: not a readable crowdnav-pz recording (the reader's output "
                         "is not a table of chunks)")  # fmt: skip
    return entities


def decoder_command(path: Path) -> list[str]:
    """The child's command line: this Python running ``rrd_decode.py`` as a script (``-P``: its
    folder not on ``sys.path``), so the child imports rerun and the standard library only, not
    the ``crowdnav_pz`` package (half a second less per file)."""
    return [sys.executable, "-P", str(Path(__file__).with_name("rrd_decode.py")), str(path)]


def _decode_in_child(path: Path) -> dict[str, Any]:
    """The JSON document of :mod:`crowdnav_pz.viz.rrd_decode` on ``path``, run as a child;
    a ``ValueError`` naming the file when the child dies or writes anything else."""
    environment = {**os.environ, "RUST_BACKTRACE": "0"}  # a panic: its message, no stack
    child = subprocess.run(decoder_command(path), capture_output=True, env=environment,
                           check=False)  # fmt: skip
    if child.returncode == -signal.SIGINT:
        raise KeyboardInterrupt  # Ctrl-C reached the child first
    problem = None
    if child.returncode < 0:
        try:
            name = signal.Signals(-child.returncode).name
        except ValueError:
            name = f"signal {-child.returncode}"
        problem = f"the reader crashed: {name}"
    elif child.returncode != 0:
        problem = f"the reader failed with exit status {child.returncode}"
    else:
        try:
            document = json.loads(child.stdout, object_hook=decode_value)
        except (ValueError, RecursionError):
            document = None
        if isinstance(document, dict) and (
            isinstance(document.get("error"), str) or "entities" in document
        ):
            return document
        problem = "the reader's output is not a decoded recording"
    detail = _reader_message(child.stderr)
    raise ValueError(
        f"{path}: not a readable crowdnav-pz recording ({problem}"
        + (f": {detail}" if detail else "")
        + ")"
    )


def _reader_message(stderr: bytes) -> str:
    """The reason a child gave on stderr, on one line: a Rust panic's message (the line after
    ``panicked at``), else its last line; at most 200 characters."""
    lines = [line.strip() for line in stderr.decode("utf-8", "replace").splitlines()]
    lines = [line for line in lines if line]
    for index, line in enumerate(lines[:-1]):
        if "panicked at" in line:
            return lines[index + 1][:200]
    return lines[-1][:200] if lines else ""


def column(entities: dict[str, list[dict[str, list[Any]]]], entity: str, name: str) -> list[Any]:
    """One column of one entity over all its chunks (in file order); [] when absent."""
    values: list[Any] = []
    for chunk in entities.get(entity, []):
        values.extend(chunk.get(name, []))
    return values


MAX_COUNT = 2**63 - 1
"""Largest episode number and subgoal count a recording may hold (rerun's int64)."""


def inspect_recording(path: str | Path) -> list[EpisodeSummary]:
    """Per-episode steps, outcome, minimum separation and subgoals of a crowdnav-pz file.

    Steps and the minimum separation come from the ``metrics/d_min`` stream, the outcome and
    the subgoals from each episode's ``episodes`` summary row. Every value is checked: an
    episode number and a subgoal count are integers in ``0 .. 2**63 - 1``, an outcome one of
    :data:`~crowdnav_pz.viz.recorder.OUTCOMES`, a separation one real number (m), each row
    holding exactly one value of each.

    Raises:
        ValueError: on a file that is not a readable crowdnav-pz recording or holds a value out
            of its range (naming the file, the entity, the field and the accepted values).
    """
    entities = read_columns(path)
    if EPISODES not in entities:
        raise ValueError(f"{path}: not a crowdnav-pz recording (no {EPISODES!r} entity)")
    separations: dict[int, list[float]] = {}
    d_min = f"{METRICS}/d_min"
    for row, (episode, value) in enumerate(
        _rows(path, entities, d_min, ("episode", "Scalars:scalars"))
    ):
        where = f"{path}: {d_min} row {row}"
        number = _count(where, "episode", episode)
        separation = _single(where, "Scalars:scalars", value)
        if isinstance(separation, bool) or not isinstance(separation, REALS):
            raise ValueError(f"{where}: Scalars:scalars={value!r} must hold one number (m)")
        separations.setdefault(number, []).append(float(separation))
    summaries = []
    for row, (episode, outcome, subgoals) in enumerate(
        _rows(path, entities, EPISODES, ("episode", "outcome", "subgoals_achieved"))
    ):
        where = f"{path}: {EPISODES} row {row}"
        number = _count(where, "episode", episode)
        name = _single(where, "outcome", outcome)
        if name not in OUTCOMES:
            raise ValueError(f"{where}: outcome={outcome!r} is unknown; accepted: "
                             f"{', '.join(OUTCOMES)}")  # fmt: skip
        values = [v for v in separations.get(number, []) if math.isfinite(v)]
        summaries.append(
            EpisodeSummary(
                episode=number,
                steps=len(separations.get(number, [])),
                outcome=name,
                min_separation=min(values) if values else None,
                subgoals_achieved=_count(
                    where, "subgoals_achieved", _single(where, "subgoals_achieved", subgoals)
                ),
            )
        )
    return summaries


def _rows(
    path: str | Path, entities: dict[str, list[dict[str, list[Any]]]], entity: str,
    names: tuple[str, ...],
) -> list[tuple[Any, ...]]:  # fmt: skip
    """The rows of ``entity``'s columns ``names`` over the file (each column as long as the
    others, else a ``ValueError`` naming the file and the entity)."""
    columns = [column(entities, entity, name) for name in names]
    if len({len(values) for values in columns}) > 1:
        counts = ", ".join(f"{n} {len(v)}" for n, v in zip(names, columns, strict=True))
        raise ValueError(f"{path}: {entity} has columns of different lengths ({counts})")
    return list(zip(*columns, strict=True))


def _single(where: str, name: str, value: Any) -> Any:
    """The one value of a cell that must hold exactly one (rerun logs each as a list)."""
    if not isinstance(value, list) or len(value) != 1:
        raise ValueError(f"{where}: {name}={value!r} must hold exactly one value")
    return value[0]


def _count(where: str, name: str, value: Any) -> int:
    """``value`` as an integer in ``0 .. MAX_COUNT``, else a ``ValueError`` naming ``where``."""
    try:
        return check_int(name, value, 0, MAX_COUNT)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def format_summaries(summaries: list[EpisodeSummary]) -> str:
    """A plain-text table of :func:`inspect_recording`'s rows, with a total line."""
    lines = [f"{'episode':>7}  {'steps':>5}  {'outcome':<11}  {'min sep (m)':>11}  subgoals"]
    for s in summaries:
        separation = f"{s.min_separation:.3f}" if s.min_separation is not None else "-"
        lines.append(
            f"{s.episode:>7}  {s.steps:>5}  {s.outcome:<11}  {separation:>11}  "
            f"{s.subgoals_achieved:>8}"
        )
    outcomes = [s.outcome for s in summaries]
    counts = ", ".join(f"{name} {outcomes.count(name)}" for name in sorted(set(outcomes)))
    lines.append(f"{len(summaries)} episode(s): {counts}" if summaries else "0 episodes")
    return "\n".join(lines)


@contextmanager
def recorded_env(
    env: Any,
    path: str | Path,
    *,
    episode: int = 0,
    viewer: str = "none",
    recording_id: str | None = None,
    learned: tuple[str, ...] = (),
) -> Iterator[Any]:
    """``env`` wrapped in a :class:`crowdnav_pz.viz.recorder.RecordingWrapper` writing to ``path``.

    On exit the buffered episode is sent (see ``RecordingWrapper.finish``) and the file is
    renamed into place; ``env`` itself stays open (the caller owns it).

    Raises:
        ValueError: as :func:`recording_file` and
        :class:`~crowdnav_pz.viz.recorder.RecordingWrapper`.
    """
    from crowdnav_pz.viz.recorder import RecordingWrapper

    with recording_file(path, recording_id=recording_id, viewer=viewer) as stream:
        wrapper = RecordingWrapper(env, stream, episode=episode, learned=learned)
        try:
            yield wrapper
        finally:
            wrapper.finish()
