"""Atomic file writes: a temporary sibling, fsync, then a rename (torch-free, numpy-free).

A reader never sees a half-written file: a crash or ``SIGKILL`` leaves either the old file or
the new one (and perhaps a stale ``.<name>.*.tmp`` sibling, which
:func:`remove_stale_temporaries` clears). A failed write (a full disk) leaves the old file as
it was and raises an ``OSError`` naming the file. Every write passes the fault point
``write:<file name>`` (:mod:`crowdnav_pz.files.faults`) between its fsync and its rename.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from crowdnav_pz.files.faults import fault_point


@contextlib.contextmanager
def atomic_open(path: Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path``; on success flush, fsync and rename it over ``path``.

    On an error nothing at ``path`` changes and the temporary file is removed.
    """
    path = Path(path)
    descriptor, temporary = temporary_sibling(path)
    try:
        with os.fdopen(
            descriptor, mode, **({} if "b" in mode else {"encoding": "utf-8", "newline": ""})
        ) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        fault_point(f"write:{path.name}")
        os.replace(temporary, path)
        sync(path.parent)  # the rename itself survives a power loss
    except BaseException as error:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        if isinstance(error, OSError) and not isinstance(error, FileNotFoundError):
            raise _write_error(path, error) from None
        raise


def temporary_sibling(path: Path) -> tuple[int, str]:
    """``(descriptor, name)`` of a new file next to ``path``, ``.<name>.<random>.tmp``, created
    exclusively (``mkstemp``: never a fixed name that a planted symlink could redirect) with
    the permissions of a normal file; an ``OSError`` naming ``path``."""
    path = Path(path)
    try:
        descriptor, temporary = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=".tmp", dir=path.parent
        )
    except OSError as error:
        raise _write_error(path, error) from None
    try:
        os.chmod(descriptor, 0o666 & ~_umask())  # mkstemp makes 0600; a run file is a normal file
    except BaseException:
        os.close(descriptor)
        os.unlink(temporary)
        raise
    return descriptor, temporary


def sync(path: Path) -> None:
    """``fsync`` an existing file or directory (a directory: its renames and new files; a file:
    e.g. an append-only log before a checkpoint refers to it)."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _write_error(path: Path, error: OSError) -> OSError:
    """``error`` with a message that names ``path`` and says the old file is unchanged."""
    reason = error.strerror or str(error)
    return OSError(
        error.errno, f"could not write {path} ({reason}); the previous {path.name} is unchanged"
    )


def append_text(path: Path, text: str) -> None:
    """Append ``text`` to ``path`` in one write (not atomic: a reader of an append-only log such
    as ``episodes.csv`` must accept a cut-off last line); an ``OSError`` naming the file."""
    try:
        with Path(path).open("a", encoding="utf-8", newline="") as handle:
            handle.write(text)
    except OSError as error:
        reason = error.strerror or str(error)
        raise OSError(error.errno, f"could not append to {path} ({reason})") from None


def check_output_directory(path: Path, option: str = "--out") -> Path:
    """The folder ``path`` names, resolved (symbolic links of its parents followed, ``..``
    taken away), once it is a directory or can be made one (its nearest existing ancestor is a
    writable directory); a ``ValueError`` naming ``option`` otherwise. Nothing is created here.

    ``path`` itself may not be a symbolic link, dangling or not: a link planted where a run is
    to be written would redirect the writes to wherever it points. Make the folder with
    ``mkdir(parents=True)`` on the returned path: on ``path`` itself, ``sub/../x`` would leave a
    stray ``sub``.
    """
    path = Path(path)
    if path.is_symlink():
        target = os.readlink(path)
        state = "" if path.exists() else ", which does not exist"
        raise ValueError(
            f"{option} {path} is a symbolic link (to {target}{state}); pass the folder itself"
        )
    resolved = path.resolve()
    if resolved.exists():
        if not resolved.is_dir():
            raise ValueError(f"{option} {path} exists and is not a directory")
        if not os.access(resolved, os.W_OK):
            raise ValueError(f"{option} {path}: the directory is not writable")
        return resolved
    ancestor = resolved.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{option} {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK):
        raise ValueError(f"{option} {path}: cannot create it in {ancestor} (not writable)")
    return resolved


def is_temporary(path: Path) -> bool:
    """Whether ``path`` is a temporary file of :func:`atomic_open` (``.<name>.*.tmp``)."""
    name = Path(path).name
    return name.startswith(".") and name.endswith(".tmp")


def holds_files(directory: Path) -> bool:
    """Whether ``directory`` exists and holds anything but temporaries of killed writers."""
    directory = Path(directory)
    return directory.is_dir() and any(not is_temporary(p) for p in directory.iterdir())


def remove_stale_temporaries(directory: Path) -> list[Path]:
    """Delete the temporary files that killed writers left in ``directory``; return them."""
    stale = sorted(p for p in Path(directory).glob(".*.tmp") if is_temporary(p))
    for path in stale:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    return stale


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
