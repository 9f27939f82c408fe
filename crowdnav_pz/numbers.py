"""One test of "a finite real number" and one of "an integer in a range" for every boundary
that takes numbers.

:func:`finite_float` and :func:`bounded_int` answer the question (the value, or None), so that a
boundary keeps its own words in its error; :func:`check_int` raises with the standard ones."""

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


def bounded_int(
    value: object,
    low: int | None = None,
    high: int | None = None,
    types: tuple[type, ...] = PYTHON_INTEGERS,
) -> int | None:
    """``value`` as an int if it is an instance of ``types`` (never a bool) in ``low .. high``
    (a bound that is None is not checked), else None."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, types):
        return None
    number = int(value)
    if (low is not None and number < low) or (high is not None and number > high):
        return None
    return number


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
    number = bounded_int(value, low, high, types)
    if number is None:
        kind = bounded_int(value, types=types) is None  # not an integer at all
        raise ValueError(f"{name}={value!r} must be {'an integer ' if kind else ''}{accepted}")
    return number
