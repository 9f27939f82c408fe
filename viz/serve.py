"""Watch a recording on a machine without a display: rerun's web viewer served over HTTP.

:func:`serve_recording` serves two things from this process until it is stopped:

* rerun's web viewer (its page and WebAssembly, shipped with ``rerun-sdk``) on ``web_port``;
* the ``.rrd`` file itself on ``data_port`` (``/<file name>``, with a CORS header so that the
  viewer's page may fetch it).

The address to open is the viewer's page with ``?url=`` pointing at the file, so a browser on
this machine, or on a laptop through an ssh tunnel of both ports, shows the recording. Nothing
needs a display here; ``crowdnav-pz view FILE.rrd`` is the command.
"""

from __future__ import annotations

import functools
import http.server
import socket
import threading
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

DEFAULT_WEB_PORT = 9090
"""The web viewer's port (rerun's own default); the file is served on the next one."""


@dataclass(frozen=True)
class ServedRecording:
    """Where a served recording can be watched, and how to stop serving it."""

    recording: Path
    """The ``.rrd`` file."""
    web_port: int
    """The web viewer's port."""
    data_port: int
    """The file's port."""
    host: str
    """The host name in the addresses."""
    _server: http.server.ThreadingHTTPServer

    @property
    def data_url(self) -> str:
        """The recording's own address."""
        return f"http://{self.host}:{self.data_port}/{urllib.parse.quote(self.recording.name)}"

    @property
    def viewer_url(self) -> str:
        """The address to open in a browser: the viewer, loading the recording."""
        return (
            f"http://{self.host}:{self.web_port}/?url={urllib.parse.quote(self.data_url, safe='')}"
        )

    def ssh_hint(self) -> str:
        """How to reach both ports from another machine."""
        return (
            f"ssh -L {self.web_port}:localhost:{self.web_port} "
            f"-L {self.data_port}:localhost:{self.data_port} <you>@<this machine>"
        )

    def stop(self) -> None:
        """Stop serving the file (rerun's viewer server ends with the process)."""
        self._server.shutdown()
        self._server.server_close()


class _OneFile(http.server.SimpleHTTPRequestHandler):
    """Serves exactly one file, by name, with ``Access-Control-Allow-Origin: *``."""

    def __init__(self, *args: object, recording: Path, **kwargs: object) -> None:
        self._recording = recording
        super().__init__(*args, directory=str(recording.parent), **kwargs)  # type: ignore[arg-type]

    def do_GET(self) -> None:
        wanted = urllib.parse.unquote(urllib.parse.urlsplit(self.path).path).lstrip("/")
        if wanted != self._recording.name:
            self.send_error(404, f"only {self._recording.name} is served here")
            return
        super().do_GET()

    def end_headers(self) -> None:
        self.send_header("Access-Control-Allow-Origin", "*")
        super().end_headers()

    def log_message(self, format: str, *args: object) -> None:
        """Quiet: the command prints its own lines."""


def _check_port(name: str, port: int) -> None:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65535:
        raise ValueError(f"{name}={port!r} must be a port number in 1 .. 65534")


def serve_recording(
    recording: str | Path, *, web_port: int = DEFAULT_WEB_PORT, host: str = "localhost"
) -> ServedRecording:
    """Serve ``recording`` and rerun's web viewer (see the module docstring); returns at once.

    Args:
        recording: an existing ``.rrd`` file.
        web_port: the viewer's port; the file is served on ``web_port + 1``.
        host: the host name printed in the addresses (the servers listen on every interface).

    Raises:
        ValueError: naming the file or the port, when the file is missing or not a ``.rrd``,
            or a port is taken.
    """
    path = Path(recording)
    if path.suffix != ".rrd" or not path.is_file():
        raise ValueError(f"{path}: no such recording file (a .rrd written by crowdnav-pz)")
    _check_port("web_port", web_port)
    data_port = web_port + 1
    for port in (web_port, data_port):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            if probe.connect_ex(("127.0.0.1", port)) == 0:
                raise ValueError(f"port {port} is taken; choose another with --port")
    handler = functools.partial(_OneFile, recording=path.resolve())
    try:
        server = http.server.ThreadingHTTPServer(("", data_port), handler)
    except OSError as error:
        raise ValueError(f"cannot serve {path} on port {data_port} ({error})") from None
    threading.Thread(target=server.serve_forever, name="crowdnav-pz-rrd", daemon=True).start()
    import rerun as rr

    try:
        rr.serve_web_viewer(web_port=web_port, open_browser=False)
    except Exception as error:  # rerun raises its own kinds for a taken port
        server.shutdown()
        server.server_close()
        raise ValueError(f"cannot serve rerun's web viewer on port {web_port} ({error})") from None
    return ServedRecording(path, web_port, data_port, host, server)
