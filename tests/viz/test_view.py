"""``crowdnav-pz view``: rerun's web viewer and the recording over HTTP, no display needed."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.orca import ORCAPolicy
from crowdnav_pz.cli.main import main
from crowdnav_pz.viz.rrd import recorded_env
from crowdnav_pz.viz.serve import serve_recording


def _free_pair() -> int:
    """A port ``p`` with ``p`` and ``p + 1`` free."""
    for _ in range(100):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        if port < 65534:
            with socket.socket() as other:
                if other.connect_ex(("127.0.0.1", port + 1)) != 0:
                    return port
    raise RuntimeError("no free pair of ports")


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("view") / "episode.rrd"
    orca = ORCAPolicy()
    with recorded_env(parallel_env(), path) as env:
        observations, _ = env.reset(seed=0)
        while env.agents:
            observations, *_ = env.step({a: orca.act(observations[a]) for a in env.agents})
    return path


def test_view_serves_the_viewer_page_and_the_recording_until_ctrl_c(recording: Path) -> None:
    port = _free_pair()
    child = subprocess.Popen(
        [sys.executable, "-m", "crowdnav_pz.cli.main", "view", str(recording), "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        lines = [child.stdout.readline() for _ in range(4)]
        address = lines[1].strip()
        assert address == (
            f"http://localhost:{port}/?url=http%3A%2F%2Flocalhost%3A{port + 1}%2Fepisode.rrd"
        )
        assert f"ssh -L {port}:localhost:{port} -L {port + 1}:localhost:{port + 1}" in lines[2]
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read()
        assert b"<html" in page and b"re_viewer" in page  # rerun's web viewer
        wasm = urllib.request.urlopen(f"http://127.0.0.1:{port}/re_viewer_bg.wasm", timeout=30)
        assert wasm.read(4) == b"\0asm"
        data = urllib.request.urlopen(f"http://127.0.0.1:{port + 1}/episode.rrd", timeout=10)
        assert data.headers["Access-Control-Allow-Origin"] == "*"
        assert data.read() == recording.read_bytes()
        with pytest.raises(urllib.error.HTTPError, match="404"):
            urllib.request.urlopen(f"http://127.0.0.1:{port + 1}/etc/passwd", timeout=10)
        time.sleep(0.2)
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    assert "crowdnav-pz view: stopped" in out


def test_view_refuses_a_missing_file_and_a_taken_port(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(tmp_path / "missing.rrd")]) == 2
    assert "no such recording file" in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ValueError, match=f"port {port} is taken"):
            serve_recording(recording, web_port=port)
    with pytest.raises(ValueError, match="web_port=0 must be a port number"):
        serve_recording(recording, web_port=0)


# ------------------------------------------------------------------ --viewer spawn start-up


def _fake_rerun(folder: Path, body: str) -> None:
    """A ``rerun`` executable in ``folder`` running the Python ``body`` (argv as sys.argv)."""
    script = folder / "rerun"
    script.write_text(f"#!{sys.executable}\nimport socket, sys, time\n{body}\n")
    script.chmod(0o755)


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        (
            "print('Error: no X server here'); sys.exit(3)",
            "exited at start with status 3: Error: no X server here",
        ),
        # opens its port, then fails to open its window: listening is not enough
        (
            "s = socket.socket(); s.bind(('127.0.0.1', int(sys.argv[2]))); s.listen()\n"
            "time.sleep(0.2); print('window failed'); sys.exit(1)",
            "exited at start with status 1: window failed",
        ),
        ("time.sleep(60)", "did not start on port"),
    ],
)
def test_a_viewer_that_cannot_start_is_one_line_and_leaves_nothing_running(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, body: str, expected: str
) -> None:
    from crowdnav_pz.viz import spawn

    _fake_rerun(tmp_path, body)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    started = spawn.start_viewer(port=_free_pair(), timeout=3.0)
    assert started.url is None and started.process is None
    assert expected in started.failure and "\n" not in started.failure


def test_a_viewer_that_listens_and_stays_is_started(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from crowdnav_pz.viz import spawn

    _fake_rerun(
        tmp_path,
        "s = socket.socket(); s.bind(('127.0.0.1', int(sys.argv[2]))); s.listen()\ntime.sleep(60)",
    )
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    port = _free_pair()
    started = spawn.start_viewer(port=port, timeout=10.0)
    try:
        assert started.failure is None and started.url == f"rerun+http://127.0.0.1:{port}/proxy"
        assert started.process is not None and started.process.poll() is None
        again = spawn.start_viewer(port=port)  # one is there: it is used, none is started
        assert again.url == started.url and again.process is None
    finally:
        spawn._stop(started.process)
