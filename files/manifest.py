"""A checksum manifest of a folder: the SHA-256 of every file in it, checked before loading.

Some checkpoints cannot be read without running code they hold: RLlib's
(``RLModule.from_checkpoint``, ``Algorithm.restore_from_path``) unpickle their files, and a
pickle can run anything. :func:`write_manifest` records, right after a save, the SHA-256 of
every file under the folder in :data:`MANIFEST_FILE` (inside it; a checksummed JSON file of
:mod:`crowdnav_pz.files.checked_json`, written atomically); :func:`verify_manifest` refuses the
folder unless it holds exactly those files with exactly those contents: a missing manifest, a
file added, removed or changed after the save, a symbolic link or anything but a regular file
is a ``ValueError`` naming it.

What it protects against: a file planted or swapped in a checkpoint after it was saved, by a
process or person that did not also rewrite the manifest (a shared folder, a copied or
downloaded checkpoint, a damaged disk). It is not a signature: whoever can write the folder can
write a new manifest too. Load only checkpoints whose folder nobody else could write.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from crowdnav_pz.files.checked_json import read_json, write_json

MANIFEST_FILE = "crowdnav_pz_manifest.json"
"""The manifest's file name, at the top of the folder it describes."""
MANIFEST_FORMAT = 1
"""Version of the manifest's layout: ``{"format": 1, "files": {relative path: sha256 hex}}``."""
_CHUNK = 1 << 20
"""Bytes read at a time while hashing (1 MiB)."""


def file_digest(path: Path) -> str:
    """SHA-256 (hex) of the file at ``path``, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        while chunk := handle.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def folder_digests(folder: Path) -> dict[str, str]:
    """``{path relative to folder (POSIX): SHA-256 hex}`` of every file under ``folder`` except
    :data:`MANIFEST_FILE` at its top, in sorted order.

    Raises:
        ValueError: naming the entry, on a symbolic link or anything that is neither a regular
            file nor a folder (a manifest describes plain files only), or when ``folder`` is
            not a folder.
    """
    folder = Path(folder)
    if folder.is_symlink() or not folder.is_dir():
        raise ValueError(f"{folder}: not a folder")
    digests: dict[str, str] = {}
    for root, folders, files in os.walk(folder, followlinks=False):
        for name in sorted(folders + files):
            path = Path(root) / name
            relative = path.relative_to(folder).as_posix()
            if path.is_symlink():
                raise ValueError(f"{path}: a symbolic link; a checkpoint holds plain files only")
            if name in folders:
                continue
            if not path.is_file():
                raise ValueError(f"{path}: not a regular file")
            if relative != MANIFEST_FILE:
                digests[relative] = file_digest(path)
    return dict(sorted(digests.items()))


def write_manifest(folder: Path) -> Path:
    """Write :data:`MANIFEST_FILE` into ``folder`` (atomically) with the SHA-256 of every file
    under it; call it right after the save. Returns the manifest's path."""
    folder = Path(folder)
    path = folder / MANIFEST_FILE
    write_json(path, {"format": MANIFEST_FORMAT, "files": folder_digests(folder)})
    return path


def verify_manifest(folder: Path) -> None:
    """Refuse ``folder`` unless it holds exactly the files its manifest lists, unchanged.

    Raises:
        ValueError: naming the manifest or the file: no manifest, a damaged or edited manifest,
            another format, a file missing, added or changed since :func:`write_manifest`, a
            symbolic link or a special file.
    """
    folder = Path(folder)
    path = folder / MANIFEST_FILE
    if not path.is_file() or path.is_symlink():
        raise ValueError(
            f"{folder}: has no checksum manifest ({MANIFEST_FILE}), so nothing shows that its "
            "files are the ones that were saved"
        )
    record = read_json(path)  # its own sha256: a damaged or hand-edited manifest is refused
    listed = record.get("files")
    if record.get("format") != MANIFEST_FORMAT:
        raise ValueError(
            f"{path}: manifest format {record.get('format')!r} is not supported "
            f"(expected {MANIFEST_FORMAT})"
        )
    if not isinstance(listed, dict) or not all(isinstance(v, str) for v in listed.values()):
        raise ValueError(
            f"{path}: files={listed!r:.60} must be a table of relative paths to SHA-256 digests"
        )
    present = folder_digests(folder)
    for relative in sorted(set(listed) | set(present)):
        where = folder / relative
        if relative not in present:
            raise ValueError(f"{where}: listed in {MANIFEST_FILE} but missing")
        if relative not in listed:
            raise ValueError(f"{where}: not in {MANIFEST_FILE} (added after the save)")
        if present[relative] != listed[relative]:
            raise ValueError(
                f"{where}: changed since the save (its SHA-256 differs from {MANIFEST_FILE})"
            )
