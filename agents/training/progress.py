"""Progress bars of long work (tqdm on stderr), off when ``enabled`` is false."""

from __future__ import annotations

import sys
from typing import Any


def progress_bar(iterable: Any, enabled: bool, description: str, **kwargs: Any) -> Any:
    """``iterable`` wrapped in a tqdm bar named ``description`` (``iterable`` itself when not
    ``enabled``); ``kwargs`` go to tqdm."""
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(
        iterable, desc=description, leave=False, file=sys.stderr, dynamic_ncols=True, **kwargs
    )
