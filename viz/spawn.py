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
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import rerun as rr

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


def _listening(port: int) -> bool:
    with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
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


def _stop(process: subprocess.Popen[bytes]) -> None:
    """Stop the viewer and its children (``rerun`` is a launcher of the binary)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def start_viewer(port: int | None = None, timeout: float | None = None) -> ViewerStart:
    """Start rerun's viewer listening on ``port`` (default :data:`VIEWER_PORT`), as rerun's
    ``spawn`` does, or find the one already listening there.

    The viewer opens its port before its window, so a viewer that cannot open a window
    listens for a moment and exits: it counts as started once it has listened for
    :data:`SETTLE` s and is still running.

    Returns:
        :class:`ViewerStart`: the gRPC address once the viewer listens; else why not, in one
        line (the executable is missing, the viewer exited and its last log line, or it did
        not listen within ``timeout`` s, :data:`START_TIMEOUT` by default; then it is
        stopped).
    """
    port = VIEWER_PORT if port is None else port
    timeout = START_TIMEOUT if timeout is None else timeout
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    if _listening(port):  # a viewer is already there (rerun's spawn connects to it too)
        return ViewerStart(url)
    here = str(Path(sys.executable).parent)  # the venv's bin, also when it is not on PATH
    executable = shutil.which("rerun") or shutil.which("rerun", path=here)
    if executable is None:
        return ViewerStart(None, "cannot start a viewer: the rerun executable is not on PATH")
    with tempfile.NamedTemporaryFile(
        prefix="rerun-viewer-", suffix=".log", delete=False
    ) as log_file:
        log = Path(log_file.name)
        process = subprocess.Popen(
            [executable, "--port", str(port), "--expect-data-soon"],
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # Ctrl-C in the terminal stops the recording, not the viewer
        )
    deadline = time.monotonic() + timeout
    listened_at = None
    while time.monotonic() < deadline:
        status = process.poll()
        if status is not None:
            last = _last_line(log)
            log.unlink(missing_ok=True)
            reason = f": {last}" if last else ""
            return ViewerStart(None, f"the viewer exited at start with status {status}{reason}")
        if listened_at is None and _listening(port):
            listened_at = time.monotonic()
        if listened_at is not None and time.monotonic() - listened_at >= SETTLE:
            return ViewerStart(url, process=process)
        time.sleep(0.05)
    _stop(process)
    log.unlink(missing_ok=True)
    return ViewerStart(None, f"the viewer did not start on port {port} within {timeout:g} s")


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
