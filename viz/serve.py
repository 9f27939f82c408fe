"""Watch a recording on a machine without a display: rerun's web viewer served over HTTP.

:func:`serve_recording` serves two things until it is stopped, both on the loopback interface
unless ``bind`` names another:

* rerun's web viewer (its page and WebAssembly) on ``web_port``, by a child process of the
  ``rerun`` command that ``rerun-sdk`` installs (``rerun --serve-web --bind ADDRESS``: the
  Python ``rerun.serve_web_viewer`` listens on every interface and takes no address);
* the ``.rrd`` file itself on ``data_port`` (``web_port + 1``), by a small HTTP server in this
  process that answers ``GET`` and ``HEAD`` of that one file by its name and nothing else
  (``404`` for every other path, ``405`` for every other method), with a CORS header for the
  viewer's own origin only.

The address to open is the viewer's page with ``?url=`` pointing at the file, so a browser on
this machine, or on a laptop through an ssh tunnel of both ports, shows the recording. Nothing
needs a display here; ``crowdnav-pz view FILE.rrd`` is the command.
"""

from __future__ import annotations

import http.server
import ipaddress
import os
import socket
import subprocess
import threading
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path

from crowdnav_pz.numbers import bounded_int
from crowdnav_pz.viz.spawn import LOOPBACK, listening, start_rerun, stop_process

DEFAULT_WEB_PORT = 9090
"""The web viewer's port (rerun's own default); the file is served on the next one."""
VIEWER_START_TIMEOUT = 30.0
"""Seconds to wait for rerun's web viewer to listen before giving up."""
_CHUNK = 1 << 20
"""Bytes per read when sending the file."""


def is_loopback(address: str) -> bool:
    """Whether ``address`` (an IP address or ``localhost``) reaches this machine only."""
    if address == "localhost":
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


def check_bind_address(address: str) -> str:
    """``address`` if it is an IP address this machine can listen on, else ``ValueError``."""
    try:
        parsed = ipaddress.ip_address(address)
    except ValueError:
        raise ValueError(
            f"--bind {address!r} must be an IP address (127.0.0.1 for this machine only, "
            "0.0.0.0 for every interface)"
        ) from None
    family = socket.AF_INET6 if parsed.version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((address, 0))
        except OSError as error:
            raise ValueError(
                f"--bind {address}: this machine cannot listen there ({error.strerror})"
            ) from None
    return address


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
    bind: str
    """The address both servers listen on."""
    _server: http.server.ThreadingHTTPServer
    _viewer: subprocess.Popen[bytes]
    _stopped: threading.Event = field(default_factory=threading.Event)

    @property
    def data_url(self) -> str:
        """The recording's own address."""
        return f"http://{_url_host(self.host)}:{self.data_port}/" + urllib.parse.quote(
            self.recording.name
        )

    @property
    def viewer_url(self) -> str:
        """The address to open in a browser: the viewer, loading the recording."""
        quoted = urllib.parse.quote(self.data_url, safe="")
        return f"http://{_url_host(self.host)}:{self.web_port}/?url={quoted}"

    @property
    def requests(self) -> list[tuple[str, str, int]]:
        """``(method, path, status)`` of every request the file server answered, in order."""
        return list(self._server.requests)  # type: ignore[attr-defined]

    def ssh_hint(self) -> str:
        """How to reach both ports from another machine."""
        return (
            f"ssh -L {self.web_port}:localhost:{self.web_port} "
            f"-L {self.data_port}:localhost:{self.data_port} <you>@<this machine>"
        )

    def stop(self) -> None:
        """Stop both servers (idempotent): nothing of them listens afterwards."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        stop_process(self._viewer)
        self._server.shutdown()
        self._server.server_close()
        self._server.file.close()  # type: ignore[attr-defined]


class _FileServer(http.server.ThreadingHTTPServer):
    """The HTTP server of one open file; it remembers the requests it answered."""

    daemon_threads = True

    def __init__(
        self, address: tuple[str, int], name: str, file: int, origins: frozenset[str]
    ) -> None:
        family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self.address_family = family
        self.name = name
        self.file = os.fdopen(file, "rb", buffering=0)
        self.size = os.fstat(file).st_size
        self.origins = origins
        self.requests: list[tuple[str, str, int]] = []
        super().__init__(address, _OneFile)


class _OneFile(http.server.BaseHTTPRequestHandler):
    """Answers ``GET``/``HEAD /<the file's name>`` with the file opened at start; ``404`` for
    every other path, ``405`` for every other method; no listing, no other file, no symlink."""

    server: _FileServer
    server_version = "crowdnav-pz"
    sys_version = ""

    def _answer(self, body: bool) -> None:
        wanted = urllib.parse.unquote(urllib.parse.urlsplit(self.path).path)
        if wanted != "/" + self.server.name:
            self._refuse(404, f"only /{self.server.name} is served here")
            return
        self._log(200)
        self.send_response(200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(self.server.size))
        self._cors()
        self.end_headers()
        if body:
            offset = 0
            while offset < self.server.size:
                chunk = os.pread(self.server.file.fileno(), _CHUNK, offset)
                if not chunk:
                    break
                self.wfile.write(chunk)
                offset += len(chunk)

    def do_GET(self) -> None:
        self._answer(body=True)

    def do_HEAD(self) -> None:
        self._answer(body=False)

    def _not_allowed(self) -> None:
        self._refuse(405, "only GET and HEAD", allow=True)

    do_POST = do_PUT = do_DELETE = do_PATCH = _not_allowed  # noqa: N815
    do_OPTIONS = do_TRACE = do_CONNECT = _not_allowed  # noqa: N815

    def _refuse(self, status: int, message: str, allow: bool = False) -> None:
        self._log(status)
        body = f"{status} {message}\n".encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        if allow:
            self.send_header("Allow", "GET, HEAD")
        self._cors()
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _cors(self) -> None:
        origin = self.headers.get("Origin")
        if origin in self.server.origins:
            self.send_header("Access-Control-Allow-Origin", origin)
        self.send_header("Vary", "Origin")

    def _log(self, status: int) -> None:
        self.server.requests.append((self.command, self.path, status))

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """Malformed requests (the base class's own errors) get the same plain answer."""
        self.close_connection = True
        self._refuse(code, message or "bad request")

    def log_message(self, format: str, *args: object) -> None:
        """Quiet: the command prints its own lines."""


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _check_port(name: str, port: int) -> None:
    if bounded_int(port, 1, 65534) is None:
        raise ValueError(f"{name}={port!r} must be a port number in 1 .. 65534")


def _start_viewer(bind: str, web_port: int, data_url: str) -> subprocess.Popen[bytes]:
    """``rerun --serve-web`` on ``bind:web_port``, loading ``data_url``; waits until it listens.

    Given an ``http://`` address of a ``.rrd``, rerun serves only the viewer's files (no gRPC
    server): one listening socket.
    """
    arguments = ["--serve-web", "--bind", bind, "--web-viewer-port", str(web_port), data_url]
    process, failure = start_rerun(
        arguments, web_port, what="rerun's web viewer", timeout=VIEWER_START_TIMEOUT, host=bind
    )
    if process is None:
        raise ValueError(failure)
    return process


def serve_recording(
    recording: str | Path,
    *,
    web_port: int = DEFAULT_WEB_PORT,
    bind: str = LOOPBACK,
    host: str | None = None,
) -> ServedRecording:
    """Serve ``recording`` and rerun's web viewer (see the module docstring); returns once
    both listen.

    Args:
        recording: an existing ``.rrd`` file; it is opened once here and that open file is
            what is served, whatever later appears under its name or in its folder.
        web_port: the viewer's port; the file is served on ``web_port + 1``.
        bind: the address both servers listen on (default the loopback interface).
        host: the host name printed in the addresses (default ``bind``, or ``127.0.0.1``
            when ``bind`` is every interface).

    Raises:
        ValueError: naming the file, the address or the port, when the file is missing or not
            a ``.rrd``, a port is taken, or rerun's viewer cannot start.
    """
    path = Path(recording)
    if path.suffix != ".rrd" or not path.is_file():
        raise ValueError(f"{path}: no such recording file (a .rrd written by crowdnav-pz)")
    _check_port("web_port", web_port)
    check_bind_address(bind)
    if host is None:
        host = LOOPBACK if bind in ("0.0.0.0", "::") else bind
    data_port = web_port + 1
    for port in (web_port, data_port):
        if listening(port, bind):
            raise ValueError(f"port {port} is taken; choose another with --port")
    try:
        file = os.open(path.resolve(), os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as error:
        raise ValueError(f"{path}: cannot open the recording ({error.strerror})") from None
    origins = frozenset(
        f"http://{_url_host(name)}:{web_port}" for name in {LOOPBACK, "localhost", bind, host}
    )
    try:
        server = _FileServer((bind, data_port), path.name, file, origins)
    except OSError as error:
        os.close(file)
        raise ValueError(f"cannot serve {path} on {bind}:{data_port} ({error.strerror})") from None
    data_url = f"http://{_url_host(host)}:{data_port}/" + urllib.parse.quote(path.name)
    try:
        viewer = _start_viewer(bind, web_port, data_url)
    except BaseException:
        server.server_close()
        server.file.close()
        raise
    threading.Thread(target=server.serve_forever, name="crowdnav-pz-rrd", daemon=True).start()
    return ServedRecording(path, web_port, data_port, host, bind, server, viewer)
