"""Files of a run directory, written atomically (temp file in the same folder, then rename).

A reader never sees a half-written file: a crash or ``SIGKILL`` leaves either the old file or
the new one. Loading checks structure and names the file on any problem.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import torch


@contextlib.contextmanager
def atomic_open(path: Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path``; on success flush, fsync and rename it over ``path``.

    On an error nothing at ``path`` changes and the temporary file is removed.
    """
    path = Path(path)
    descriptor, temporary = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=".tmp", dir=path.parent
    )
    try:
        os.chmod(descriptor, 0o666 & ~_umask())  # mkstemp makes 0600; a run file is a normal file
        with os.fdopen(
            descriptor, mode, **({} if "b" in mode else {"encoding": "utf-8", "newline": ""})
        ) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: Path, data: Any) -> None:
    """``data`` as indented JSON with sorted keys, atomically."""
    with atomic_open(path) as handle:
        json.dump(data, handle, indent=2, sort_keys=True)
        handle.write("\n")


def read_json(path: Path) -> Any:
    """JSON from ``path``; a ``ValueError`` naming the file when it is unreadable or not JSON."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable JSON file ({error})") from None


def write_torch(path: Path, data: Any) -> None:
    """``torch.save(data)`` atomically."""
    with atomic_open(path, "wb") as handle:
        torch.save(data, handle)


def read_torch(path: Path, check: Callable[[Any], str | None] | None = None) -> Any:
    """``torch.load`` (weights only) with a ``ValueError`` naming the file on any problem.

    ``check`` returns an error text for a loaded object of the wrong structure.
    """
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except Exception as error:  # torch raises many kinds for a damaged file
        raise ValueError(
            f"{path}: not a readable checkpoint ({type(error).__name__}: {error})"
        ) from None
    problem = check(data) if check is not None else None
    if problem:
        raise ValueError(f"{path}: {problem}")
    return data
