"""One test of "a finite real number" for every boundary that takes numbers."""

from __future__ import annotations

import math

import numpy as np

PYTHON_REALS: tuple[type, ...] = (int, float)
"""Python's real number types (``bool`` is excluded separately): what configs store."""
REALS: tuple[type, ...] = (int, float, np.integer, np.floating)
"""Python's and numpy's real number types."""


def finite_float(value: object, types: tuple[type, ...] = PYTHON_REALS) -> float | None:
    """``value`` as a float if it is an instance of ``types`` (never a bool) with a finite
    value, else None. A Python int beyond float's range is None, not an ``OverflowError``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, types):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None
