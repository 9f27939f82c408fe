"""Where a learning ran: the code, the packages and the machine type, in ``provenance.json``.

The same seed gives the same learning, bit for bit, on one machine type only: torch's CPU
kernels give other bits on an AVX2 machine than on an AVX-512 one. So every run directory
records what it was started with (:func:`provenance`), and each resume with anything else (a
commit, a version, a machine type) adds an entry; a comparison of bytes between runs names the
machine type (``cpu_capability``) it holds for. The record holds no time: a run killed and
resumed on the same machine and commit has the same ``provenance.json`` as an uninterrupted
one, like every other file of the run.

``provenance.json`` is a checksummed JSON object (:mod:`crowdnav_pz.files.checked_json`)::

    {"format": 1, "starts": [{"commit": "eaa962c...", "dirty": false, "crowdnav_pz": "0.1.0",
      "python": "3.11.2", "numpy": "2.2.6", "torch": "2.13.0", "cpu_capability": "AVX2",
      "machine": "x86_64", "processor": "Intel(R) Xeon(R) ..."}, ...]}
"""

from __future__ import annotations

import contextlib
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdnav_pz import __version__
from crowdnav_pz.files.checked_json import read_json, write_json

PROVENANCE_FILE = "provenance.json"
"""The run directory's provenance record."""
PROVENANCE_FORMAT = 1
"""Version of the record's layout."""
_SOURCE = Path(__file__).resolve().parents[2]
"""The folder the package is imported from (a git checkout when installed editable)."""


def _git(*arguments: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", "-C", str(_SOURCE), *arguments],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def processor_model() -> str:
    """The CPU's model name (the first ``model name`` of ``/proc/cpuinfo``), else
    ``platform.processor()``, else the machine (``x86_64``)."""
    with contextlib.suppress(OSError):  # no /proc: the fallbacks below
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def provenance() -> dict[str, Any]:
    """This process's provenance: the package's git commit and whether its checkout has
    changes (None for both outside a checkout), the versions of crowdnav-pz, Python, numpy and
    torch, torch's CPU capability (``AVX2``, ``AVX512``, ...), the machine and the processor."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {
        "commit": commit,
        "dirty": None if status is None else bool(status),
        "crowdnav_pz": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "machine": platform.machine(),
        "processor": processor_model(),
    }


def read_provenance(path: Path) -> list[dict[str, Any]]:
    """The starts recorded in ``path`` (empty when it does not exist); a ``ValueError`` naming
    the file on a damaged or malformed record."""
    path = Path(path)
    if not path.exists():
        return []
    record = read_json(path)
    starts = record.get("starts") if isinstance(record, dict) else None
    if record.get("format") != PROVENANCE_FORMAT or not isinstance(starts, list):
        raise ValueError(f"{path}: not a provenance record (format {PROVENANCE_FORMAT})")
    if not all(isinstance(start, dict) for start in starts):
        raise ValueError(f"{path}: starts must be a list of objects")
    return starts


def record_start(run_dir: Path) -> dict[str, Any]:
    """Append this process's :func:`provenance` to ``run_dir/provenance.json`` (atomically)
    unless it is the last entry already (a resume with the same code on the same machine
    type); return it."""
    path = Path(run_dir) / PROVENANCE_FILE
    entry = provenance()
    starts = read_provenance(path)
    if not starts or starts[-1] != entry:
        write_json(path, {"format": PROVENANCE_FORMAT, "starts": [*starts, entry]})
    return entry
