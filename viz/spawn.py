"""Start rerun's desktop viewer for ``--viewer spawn`` and tell, in one line, when it cannot.

rerun's own ``spawn`` starts the viewer with the caller's terminal as its output and returns
whether or not it came up; a viewer that cannot open a window (a ``DISPLAY`` that leads
nowhere, no GPU driver) then leaves a multi-line log, and streaming to it fails seconds later
with a traceback. :func:`start_viewer` starts the same ``rerun`` executable with its output
in a log file, waits until it listens on its port or exits, and returns either the address to
stream to or the reason it failed (the last line of its log), so that the caller can record
to the file alone and say why in one line. :func:`flush_stream` turns the same failure met
later (a viewer that went away before it took the stream) into one line too.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import rerun as rr

LOOPBACK = "127.0.0.1"
"""The address everything started here listens on unless told otherwise."""
VIEWER_PORT = 9876
"""The port the spawned viewer listens on (rerun's default)."""
START_TIMEOUT = 15.0
"""Seconds to wait for the viewer to listen before giving up."""
SETTLE = 1.5
"""Seconds a viewer must keep running after it opened its port to count as started."""
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


@dataclass(frozen=True)
class ViewerStart:
    """What :func:`start_viewer` found: ``url`` to stream to, or ``failure`` (one line)."""

    url: str | None
    failure: str | None = None
    process: subprocess.Popen[bytes] | None = None
    """The viewer's process when this call started it (None when one was already there)."""


def listening(port: int, host: str = LOOPBACK) -> bool:
    """Whether something accepts connections on ``host:port`` (``0.0.0.0`` and ``::``: on
    the loopback address)."""
    host = LOOPBACK if host in ("0.0.0.0", "::") else host
    with contextlib.suppress(OSError), socket.create_connection((host, port), 0.2):
        return True
    return False


def _last_line(log: Path) -> str:
    """The last non-empty line of the viewer's log, without colour codes, at most 200
    characters."""
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return ""
    lines = [_ANSI.sub("", line).strip() for line in text.splitlines()]
    lines = [line for line in lines if line]
    return lines[-1][:200] if lines else ""


def stop_process(process: subprocess.Popen[bytes]) -> None:
    """Stop a process started by :func:`start_rerun` and its children: SIGTERM to its process
    group, SIGKILL after 5 s."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=5)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def rerun_executable() -> str | None:
    """The ``rerun`` program: ``RERUN_CLI_PATH`` when set (as rerun's own launcher reads it),
    else the binary that ``rerun-sdk`` ships (not the Python launcher on ``PATH``, which would
    run it as a grandchild that outlives a killed parent), else ``rerun`` on ``PATH``."""
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    with contextlib.suppress(ImportError):
        import rerun_cli

        binary = Path(rerun_cli.__file__).parent / "rerun"
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    here = str(Path(sys.executable).parent)  # the venv's bin, also when it is not on PATH
    return shutil.which("rerun") or shutil.which("rerun", path=here)


def _parent_death_signal() -> Callable[[], object] | None:
    """A function for the child to call before exec: Linux sends it SIGTERM when its parent
    dies (``prctl(PR_SET_PDEATHSIG)``), so that nothing started here outlives a killed command.
    Looked up here, in the parent, so that the child only makes the call."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    return lambda: prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG


def start_rerun(
    arguments: list[str],
    port: int,
    *,
    what: str = "the viewer",
    timeout: float | None = None,
    settle: float = 0.0,
    host: str = LOOPBACK,
    outlive: bool = False,
) -> tuple[subprocess.Popen[bytes] | None, str | None]:
    """Start ``rerun *arguments`` with its output in a log file and wait until it listens on
    ``host:port`` and has kept running for ``settle`` s.

    It runs in its own process group (Ctrl-C in the terminal reaches this process, which
    stops it, not the child directly); unless ``outlive``, it also gets SIGTERM when this
    process dies.

    Returns:
        ``(process, None)`` once it listens, else ``(None, why)`` in one line naming
        ``what``: the executable is missing, it exited (and its last log line), or it did not
        listen within ``timeout`` s (:data:`START_TIMEOUT` by default; then it is stopped).
    """
    timeout = START_TIMEOUT if timeout is None else timeout
    executable = rerun_executable()
    if executable is None:
        return None, f"cannot start {what}: the rerun executable is not on PATH"
    with tempfile.NamedTemporaryFile(prefix="rerun-", suffix=".log", delete=False) as log_file:
        log = Path(log_file.name)
        process = subprocess.Popen(
            [executable, *arguments],
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=None if outlive else _parent_death_signal(),
        )
    deadline = time.monotonic() + timeout
    listened_at = None
    try:
        while time.monotonic() < deadline:
            status = process.poll()
            if status is not None:
                last = _last_line(log)
                reason = f": {last}" if last else ""
                return None, f"{what} exited at start with status {status}{reason}"
            if listened_at is None and listening(port, host):
                listened_at = time.monotonic()
            if listened_at is not None and time.monotonic() - listened_at >= settle:
                return process, None
            time.sleep(0.05)
        stop_process(process)
        return None, f"{what} did not start on port {port} within {timeout:g} s"
    finally:
        log.unlink(missing_ok=True)


def start_viewer(port: int | None = None, timeout: float | None = None) -> ViewerStart:
    """Start rerun's desktop viewer listening on ``127.0.0.1:port`` (default
    :data:`VIEWER_PORT`), as rerun's ``spawn`` does but on the loopback interface only, or find
    the one already listening there. The viewer stays open when this process ends.

    The viewer opens its port before its window, so a viewer that cannot open a window
    listens for a moment and exits: it counts as started once it has listened for
    :data:`SETTLE` s and is still running.

    Returns:
        :class:`ViewerStart`: the gRPC address once the viewer listens; else why not, in one
        line (see :func:`start_rerun`).
    """
    port = VIEWER_PORT if port is None else port
    url = f"rerun+http://{LOOPBACK}:{port}/proxy"
    if listening(port):  # a viewer is already there (rerun's spawn connects to it too)
        return ViewerStart(url)
    arguments = ["--port", str(port), "--expect-data-soon", "--bind", LOOPBACK]
    process, failure = start_rerun(
        arguments, port, what="the viewer", timeout=timeout, settle=SETTLE, outlive=True
    )
    return ViewerStart(None, failure) if process is None else ViewerStart(url, process=process)


def start_grpc_server(port: int | None = None) -> ViewerStart:
    """Start rerun's gRPC proxy on ``127.0.0.1:port`` (default :data:`VIEWER_PORT`) for
    ``--viewer serve``: viewers connect to the returned address (``rerun --connect URL``) and
    get the stream, late ones included. It ends with this process (or :func:`stop_process`).

    ``rerun.GrpcServerSink`` would serve in this process, but on every interface and with no
    address to choose; this is the same server (rerun's ``--serve-grpc``) on the loopback
    interface.
    """
    port = VIEWER_PORT if port is None else port
    if listening(port):
        return ViewerStart(None, f"cannot start the gRPC server: port {port} is taken")
    arguments = ["--serve-grpc", "--bind", LOOPBACK, "--port", str(port)]
    process, failure = start_rerun(arguments, port, what="the gRPC server")
    if process is None:
        return ViewerStart(None, failure)
    return ViewerStart(f"rerun+http://{LOOPBACK}:{port}/proxy", process=process)


def flush_stream(stream: rr.RecordingStream) -> None:
    """``stream.flush()``; a live viewer that never took the stream (rerun raises "gRPC has
    been unable to connect") is a one-line ``RuntimeWarning``, not an error: the file sink
    has everything."""
    try:
        stream.flush()
    except RuntimeError as error:
        warnings.warn(
            f"the live viewer did not take the stream ({error}); the file is still written",
            RuntimeWarning,
            stacklevel=2,
        )
