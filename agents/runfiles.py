"""Files of a run directory, written atomically (temp file in the same folder, then rename).

A reader never sees a half-written file: a crash or ``SIGKILL`` leaves either the old file or
the new one (and perhaps a stale ``.<name>.*.tmp`` sibling, which
:func:`remove_stale_temporaries` clears). A failed write (a full disk) leaves the old file as
it was and raises an ``OSError`` naming the file.

Reading checks integrity and names the file on any problem, so a damaged file is never used:
JSON run files carry a ``sha256`` of their contents (:func:`json_digest`), torch files are zip
archives whose every member's CRC-32 is checked before ``torch.load``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import torch

from crowdnav_pz.faults import fault_point

CHECKSUM_KEY = "sha256"
"""The key of a JSON run file's checksum (see :func:`json_digest`)."""


@contextlib.contextmanager
def atomic_open(path: Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path``; on success flush, fsync and rename it over ``path``.

    On an error nothing at ``path`` changes and the temporary file is removed.
    """
    path = Path(path)
    try:
        descriptor, temporary = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=".tmp", dir=path.parent
        )
    except OSError as error:
        raise _write_error(path, error) from None
    try:
        os.chmod(descriptor, 0o666 & ~_umask())  # mkstemp makes 0600; a run file is a normal file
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


def check_output_directory(path: Path, option: str = "--out") -> None:
    """A ``ValueError`` naming ``option`` unless ``path`` is a directory, or can be made one
    (its nearest existing ancestor is a writable directory). Nothing is created here."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise ValueError(f"{option} {path} exists and is not a directory")
        if not os.access(path, os.W_OK):
            raise ValueError(f"{option} {path}: the directory is not writable")
        return
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{option} {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK):
        raise ValueError(f"{option} {path}: cannot create it in {ancestor} (not writable)")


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


def json_digest(data: Any) -> str:
    """SHA-256 (hex) of ``data`` as canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def write_json(path: Path, data: Any, *, checksum: bool = True) -> None:
    """``data`` as indented JSON with sorted keys, atomically.

    With ``checksum`` (default; ``data`` must be a dict) the file gets a ``"sha256"`` key,
    :func:`json_digest` of the other keys, which :func:`read_json` verifies.
    """
    if checksum:
        if not isinstance(data, dict) or CHECKSUM_KEY in data:
            raise ValueError(f"{path}: a checksummed JSON file holds a dict without {CHECKSUM_KEY}")
        data = json.loads(json.dumps(data))  # as it reads back: str keys, lists for tuples
        data[CHECKSUM_KEY] = json_digest(data)
    with atomic_open(path) as handle:
        json.dump(data, handle, indent=2, sort_keys=True)
        handle.write("\n")


def read_json(path: Path, *, checksum: bool = True) -> Any:
    """JSON from ``path``; a ``ValueError`` naming the file when it is unreadable or not JSON.

    With ``checksum`` (default) the file must be a dict whose ``"sha256"`` matches its other
    keys (a truncated, edited or damaged file is refused); the result is without that key.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (IsADirectoryError, NotADirectoryError):
        raise ValueError(f"{path}: not a file") from None
    except OSError as error:  # the machine or the permissions, not the file's contents
        raise OSError(error.errno, f"could not read {path} ({error.strerror})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable JSON file ({error})") from None
    if not checksum:
        return data
    if not isinstance(data, dict) or not isinstance(data.get(CHECKSUM_KEY), str):
        raise ValueError(f"{path}: has no {CHECKSUM_KEY} checksum, so it cannot be trusted")
    stored = data.pop(CHECKSUM_KEY)
    if stored != json_digest(data):
        raise ValueError(
            f"{path}: checksum mismatch: the file was changed or damaged after it was written"
        )
    return data


def write_torch(path: Path, data: Any) -> None:
    """``torch.save(data)`` atomically."""
    with atomic_open(path, "wb") as handle:
        torch.save(data, handle)


def read_torch(path: Path, check: Callable[[Any], str | None] | None = None) -> Any:
    """``torch.load`` (weights only) with a ``ValueError`` naming the file on any problem.

    The zip archive's CRC-32s are checked first: a truncated or damaged file is refused.

    ``check`` returns an error text for a loaded object of the wrong structure.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (IsADirectoryError, NotADirectoryError):
        raise ValueError(f"{path}: not a file") from None
    except OSError as error:  # the machine or the permissions, not the file's contents
        raise OSError(error.errno, f"could not read {path} ({error.strerror})") from None
    except Exception as error:  # zipfile raises several kinds for a damaged archive
        problem = f"damaged or truncated (not a whole torch file: {error})"
        raise ValueError(f"{path}: {problem}") from None
    if damaged is not None:
        raise ValueError(f"{path}: damaged (CRC-32 mismatch in {damaged})")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except Exception as error:  # torch raises many kinds for a damaged file
        text = re.sub(r"\x1b\[[0-9;]*m", "", " ".join(str(error).split()))  # one plain line
        raise ValueError(
            f"{path}: not a readable checkpoint ({type(error).__name__}: {text[:300]})"
        ) from None
    problem = check(data) if check is not None else None
    if problem:
        raise ValueError(f"{path}: {problem}")
    return data
