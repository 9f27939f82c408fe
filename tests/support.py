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
