"""One test of "a finite real number" and one of "an integer in a range" for every boundary
that takes numbers."""

from __future__ import annotations

import math

import numpy as np

PYTHON_REALS: tuple[type, ...] = (int, float)
"""Python's real number types (``bool`` is excluded separately): what configs store."""
REALS: tuple[type, ...] = (int, float, np.integer, np.floating)
"""Python's and numpy's real number types."""
PYTHON_INTEGERS: tuple[type, ...] = (int,)
"""Python's integer type (``bool`` is excluded separately): what configs store."""
INTEGERS: tuple[type, ...] = (int, np.integer)
"""Python's and numpy's integer types."""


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


def check_int(
    name: str,
    value: object,
    low: int,
    high: int | None = None,
    *,
    unit: str = "",
    types: tuple[type, ...] = PYTHON_INTEGERS,
) -> int:
    """``value`` as an int if it is an instance of ``types`` (never a bool) in ``low .. high``
    (no upper bound when ``high`` is None), else a ``ValueError`` that names ``name``, the value
    and the accepted range, with ``unit`` in parentheses when given::

        num_humans=2.0 must be an integer >= 1 and <= 1000    (not an integer)
        num_humans=0 must be >= 1 and <= 1000                 (out of range)
    """
    accepted = f">= {low}" if high is None else f">= {low} and <= {high}"
    if unit:
        accepted = f"{accepted} ({unit})"
    if isinstance(value, bool | np.bool_) or not isinstance(value, types):
        raise ValueError(f"{name}={value!r} must be an integer {accepted}")
    number = int(value)
    if number < low or (high is not None and number > high):
        raise ValueError(f"{name}={value!r} must be {accepted}")
    return number
