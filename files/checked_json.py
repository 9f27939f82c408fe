"""JSON files with a checksum: written atomically, refused on read when damaged or edited.

A checksummed file is a dict with a ``"sha256"`` key, :func:`json_digest` of its other keys
(canonical JSON: sorted keys, no spaces), which :func:`read_json` verifies; the error names the
file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from crowdnav_pz.files.atomic import atomic_open

CHECKSUM_KEY = "sha256"
"""The key of a JSON run file's checksum (see :func:`json_digest`)."""
MAX_DEPTH = 64
"""Deepest nesting of lists and objects :func:`read_json` accepts (a run file nests 4 deep)."""


def json_digest(data: Any) -> str:
    """SHA-256 (hex) of ``data`` as canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def nesting_depth(data: Any) -> int:
    """How deeply lists and dicts nest in ``data`` (a scalar: 0, ``[]``: 1, ``[[1]]``: 2),
    counted without recursion, so that any depth is measured."""
    deepest = 0
    pending: list[tuple[Any, int]] = [(data, 0)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        pending.extend((child, depth + 1) for child in children)
    return deepest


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
    except RecursionError:  # nested deeper than the interpreter's recursion limit
        raise ValueError(
            f"{path}: not a readable JSON file (nested deeper than {MAX_DEPTH} levels)"
        ) from None
    except ValueError as error:  # JSONDecodeError, UnicodeDecodeError, an int of 4300+ digits
        raise ValueError(f"{path}: not a readable JSON file ({error})") from None
    depth = nesting_depth(data)
    if depth > MAX_DEPTH:
        raise ValueError(
            f"{path}: not a readable JSON file (nested {depth} levels deep; at most {MAX_DEPTH})"
        )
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
