"""The live viewers a recording can stream to besides its file (no rerun import here, so that
a command-line parser can offer them without loading rerun)."""

VIEWERS: tuple[str, ...] = ("none", "spawn", "serve")
"""``none``: the file only; ``spawn``: start a local rerun viewer and stream to it; ``serve``:
also serve the stream over gRPC."""
