"""The one integer check (crowdnav_pz.numbers): bounds, bools, numpy integers, its messages."""

from __future__ import annotations

import numpy as np
import pytest

from crowdnav_pz.numbers import INTEGERS, bounded_int, check_int


def test_bounded_int_takes_integers_within_the_bounds_only() -> None:
    assert bounded_int(3, 1, 3) == 3 and bounded_int(0, 0) == 0 and bounded_int(-7) == -7
    assert bounded_int(4, 1, 3) is None and bounded_int(0, 1) is None
    assert bounded_int(True) is None and bounded_int(np.True_, types=INTEGERS) is None
    assert bounded_int(2.0) is None and bounded_int("2") is None
    assert bounded_int(np.int64(5)) is None  # Python ints only by default
    value = bounded_int(np.int64(5), 0, types=INTEGERS)
    assert value == 5 and type(value) is int


def test_check_int_says_integer_only_for_a_non_integer() -> None:
    with pytest.raises(ValueError, match=r"^num_humans=2\.0 must be an integer >= 1 and <= 9$"):
        check_int("num_humans", 2.0, 1, 9)
    with pytest.raises(ValueError, match=r"^num_humans=0 must be >= 1 and <= 9 \(humans\)$"):
        check_int("num_humans", 0, 1, 9, unit="humans")
    assert check_int("num_envs", 10**12, 1) == 10**12
