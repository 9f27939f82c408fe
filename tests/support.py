"""What several test modules share: the tiny training budget and running the CLI in a
subprocess (importable as ``support``: ``tests/`` is on the path through its ``conftest.py``)."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

from crowdnav_pz.files.faults import ENV_VAR

TINY_TRAIN: tuple[str, ...] = (
    "--il-episodes", "3", "--il-epochs", "2", "--episodes", "16", "--test-episodes", "3",
    "--train-batches", "5", "--checkpoint-every", "4", "--target-update", "5",
)  # fmt: skip
"""``train`` options of a tiny learning: 2 imitation epochs, 16 RL episodes, checkpoints after
RL episodes 0, 4, 8, 12, 16."""


def run_cli(
    *args: str, fault: str | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """``crowdnav-pz *args`` in a new process session, output captured; ``fault`` arms a fault
    point (``CROWDNAV_PZ_FAULT``, e.g. ``"rl.episode@7:kill"``). On a timeout the whole session
    (workers included) is killed."""
    env = {key: value for key, value in os.environ.items() if key != ENV_VAR}
    if fault is not None:
        env[ENV_VAR] = fault
    argv = [sys.executable, "-m", "crowdnav_pz.cli.main", *args]
    with subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True,
    ) as process:  # fmt: skip
        try:
            stdout, stderr = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            raise
    return subprocess.CompletedProcess(argv, process.returncode, stdout, stderr)


def file_bytes(run: Path, names: Iterable[str]) -> dict[str, bytes]:
    """The bytes of the files ``names`` of directory ``run``."""
    return {name: (Path(run) / name).read_bytes() for name in names}


EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load_example(name: str) -> ModuleType:
    """``examples/<name>.py`` as a module (the examples are scripts, not a package)."""
    module_name = f"crowdnav_examples_{name}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module  # dataclasses look their module up while being built
    spec.loader.exec_module(module)
    return module


def _descendants(root: int) -> set[int]:
    """``root`` and every process below it (from ``/proc/<pid>/stat``'s parent field)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = {root}, [root]
    while frontier:
        parent = frontier.pop()
        for pid, its_parent in parents.items():
            if its_parent == parent and pid not in found:
                found.add(pid)
                frontier.append(pid)
    return found


def _address(hex_address: str) -> str:
    """An address of ``/proc/net/tcp`` (``0100007F``) or ``tcp6`` (32 hex digits) as text."""
    import ipaddress

    raw = bytes.fromhex(hex_address)
    # the kernel prints each 32-bit word in host (little-endian) order
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    return str(ipaddress.ip_address(words))


def listening_sockets(root: int) -> list[tuple[str, int]]:
    """``(address, port)`` of every TCP socket that ``root`` or a process below it listens on
    (read from ``/proc``: the sockets in each process's ``fd/``, their state in
    ``/proc/net/tcp`` and ``tcp6``). ``::ffff:127.0.0.1`` is reported as ``127.0.0.1``."""
    import ipaddress

    inodes: set[str] = set()
    for pid in _descendants(root):
        try:
            links = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for link in links:
            try:
                target = os.readlink(link)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == "0A" and inode in inodes:  # 0A: LISTEN
                hex_address, hex_port = local.split(":")
                address = ipaddress.ip_address(_address(hex_address))
                if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped:
                    address = address.ipv4_mapped
                found.append((str(address), int(hex_port, 16)))
    return sorted(found)
