"""The child process that decodes a ``.rrd`` file: ``python -P .../rrd_decode.py FILE`` (or
``python -m crowdnav_pz.viz.rrd_decode FILE``); it imports the standard library and rerun only.

rerun's reader (Rust: arrow-ipc, arrow-buffer) panics on some damaged files, and a panic there
aborts the whole process (SIGABRT), which Python cannot catch: of 300 random one-bit flips of a
small recording, 5 aborted (``docs/robustness.md``). So :func:`crowdnav_pz.viz.rrd.read_columns`
decodes in this child and only reads its output: one JSON document on stdout, either
``{"entities": {entity path: [columns of one chunk]}}`` or ``{"error": "why"}`` for a file
rerun refuses with an exception. A child that dies (a signal, another exit status) or writes
anything else is the parent's error to report, naming the file.

The values are what ``pyarrow``'s ``to_pylist`` gives, in JSON: numbers (``NaN`` and
``Infinity`` as Python's ``json`` writes them), strings, lists, objects; the few other kinds are
tagged objects that :func:`decode_value` turns back (``{"$timedelta": [days, seconds,
microseconds]}`` for a duration such as ``sim_time``, ``{"$datetime": ISO text}``,
``{"$bytes": base64}``; anything else ``{"$repr": text}``).
"""

from __future__ import annotations

import base64
import datetime
import json
import sys
import warnings
from pathlib import Path
from typing import Any

SKIPPED_COLUMNS: tuple[str, ...] = ("log_time", "rerun.controls.RowId")
"""Columns left out of the decoded chunks."""


def decode_file(path: Path) -> dict[str, Any]:
    """Every chunk of the file's first recording, as the child's JSON document (see the module
    docstring); a rerun exception becomes ``{"error": text}``."""
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a truncated file warns and reads what is whole
            reader = RrdReader(str(path))
            recordings = reader.recordings()
            if not recordings:
                return {"error": "holds no rerun recording"}
            chunks = reader.stream(store=recordings[0]).to_chunks()
            entities: dict[str, list[dict[str, list[Any]]]] = {}
            for chunk in chunks:
                batch = chunk.to_record_batch()
                columns = {
                    name: batch.column(index).to_pylist()
                    for index, name in enumerate(batch.schema.names)
                    if name not in SKIPPED_COLUMNS
                }
                entities.setdefault(str(chunk.entity_path).lstrip("/"), []).append(columns)
    except Exception as error:  # rerun and pyarrow raise their own kinds on a foreign file
        return {"error": f"not a readable rerun recording ({' '.join(str(error).split())})"}
    return {"entities": entities}


def encode_value(value: Any) -> Any:
    """A value ``json`` cannot write, as a tagged object (``default=`` of ``json.dumps``)."""
    if isinstance(value, datetime.timedelta):
        return {"$timedelta": [value.days, value.seconds, value.microseconds]}
    if isinstance(value, datetime.datetime):
        return {"$datetime": value.isoformat()}
    if isinstance(value, bytes | bytearray | memoryview):
        return {"$bytes": base64.b64encode(bytes(value)).decode("ascii")}
    if isinstance(value, tuple):
        return list(value)
    return {"$repr": repr(value)}


def decode_value(item: dict[str, Any]) -> Any:
    """The inverse of :func:`encode_value` (``object_hook`` of ``json.loads``): a tagged object
    back to its value; any other object is returned as it is."""
    if len(item) != 1:
        return item
    ((tag, value),) = item.items()
    try:
        if tag == "$timedelta":
            days, seconds, microseconds = value
            return datetime.timedelta(days=days, seconds=seconds, microseconds=microseconds)
        if tag == "$datetime":
            return datetime.datetime.fromisoformat(value)
        if tag == "$bytes":
            return base64.b64decode(value.encode("ascii"), validate=True)
    except (TypeError, ValueError, OverflowError, AttributeError):
        return item  # not one of ours: the parent's checks see an object where they want data
    return item


def main(argv: list[str] | None = None) -> int:
    """Decode ``argv[0]`` and write the JSON document to stdout; exit status 0."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m crowdnav_pz.viz.rrd_decode FILE.rrd", file=sys.stderr)
        return 64
    document = decode_file(Path(args[0]))
    try:
        text = json.dumps(document, default=encode_value)
    except (RecursionError, ValueError, TypeError) as error:  # a pathological nesting
        text = json.dumps({"error": f"its values cannot be read back ({type(error).__name__})"})
    sys.stdout.write(text)
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
