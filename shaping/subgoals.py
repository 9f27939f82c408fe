"""Subgoals as pure, batched predicates on observations; the paper's "pass behind the human".

An observation is the float32 vector of :mod:`crowdnav_pz.observation`: the observer's own
state ``[px, py, vx, vy, r, gx, gy, v_pref, theta]`` followed by ``[px, py, vx, vy, r]`` for
every other agent. In the robot's observation the others are the humans in index order
(``human_0`` first), so human ``i``'s block starts at index ``9 + 5 i``.

The paper's subgoal (its Fig. 2b): the angle from the human's velocity vector
to the vector from the human to the robot, in degrees in ``[0, 360)``, lies in ``[135, 225]``
(inclusive): the robot is in a 90-degree cone behind the human.

How the angle is computed, and the boundaries. The angle is ``atan2(v x d, v . d)`` (one
``atan2`` of the 2-D cross and dot products of the velocity ``v`` and the human-to-robot vector
``d``, in float64), converted to degrees and wrapped to ``[0, 360)``. This is exact on every
exactly-representable boundary geometry (e.g. ``v = (1, 0)``, ``d = (-1, 1)`` gives exactly
``135.0``; ``v = (3, 4)``, ``d = (-7, -1)`` too): there ``|v x d| = -(v . d)`` exactly and
``atan2(a, -a)`` rounds to the double nearest ``3 pi / 4``, whose degrees are ``135.0``. The
"difference of headings" form ``atan2(dy, dx) - atan2(vy, vx)`` misses such boundaries by a
few ulps (measured: about 5 % of random integer boundary geometries fall just outside, e.g.
at ``134.99999999999997``). To make
the inclusive bounds robust to that kind of rounding whatever the formula, the cone test
accepts angles within :data:`ANGLE_TOLERANCE_DEG` (``1e-9`` degrees) outside
``[135, 225]``. That is far below what a float32 observation can resolve (about ``1e-5``
degrees at 1 m), so it changes nothing but exact-boundary cases.

A human whose velocity is exactly ``(0, 0)`` has no heading: the angle is NaN and the subgoal
is not achieved (an ORCA human at its goal stops exactly). A robot exactly at the human's
centre (``d = 0``) gives ``atan2(0, 0) = 0`` degrees: not behind.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from crowdnav_pz.config import human_name
from crowdnav_pz.numbers import INTEGERS, bounded_int
from crowdnav_pz.observation import PX, PY, VX, VY, split_observation

CONE_LOW_DEG = 135.0
"""Lower bound (inclusive) of the "behind the human" cone, degrees."""
CONE_HIGH_DEG = 225.0
"""Upper bound (inclusive) of the "behind the human" cone, degrees."""
ANGLE_TOLERANCE_DEG = 1e-9
"""Angles this far (degrees) outside ``[135, 225]`` still count as on the boundary."""

Predicate = Callable[[np.ndarray], np.ndarray]
"""A batched subgoal test: observations ``(..., D)`` -> bool ``(...)``."""


def _human_block(observations: np.ndarray, human: int) -> tuple[np.ndarray, np.ndarray]:
    """The observer's own state ``(..., 9)`` and human ``human``'s state ``(..., 5)``, float64."""
    if bounded_int(human, 0, types=INTEGERS) is None:
        raise ValueError(f"human={human!r} must be an integer >= 0")
    own, others = split_observation(np.asarray(observations, dtype=np.float64))
    if human >= others.shape[-2]:
        accepted = f"accepted 0..{others.shape[-2] - 1}" if others.shape[-2] else "none accepted"
        raise ValueError(
            f"human={human} is out of range: the observation of shape "
            f"{np.shape(observations)} holds {others.shape[-2]} other agent(s), {accepted}"
        )
    return own, others[..., human, :]


def behind_angle(observations: np.ndarray, human: int = 0) -> np.ndarray:
    """Angle from human ``human``'s velocity to the human-to-robot vector, degrees.

    Args:
        observations: robot observations, shape ``(..., 9 + 5 k)`` (any float dtype).
        human: index of the human among the other agents, ``0 <= human < k``.

    Returns:
        float64 ``(...)``, counter-clockwise angle in degrees in ``[0, 360)``; NaN where the
        human's velocity is exactly zero.

    Raises:
        ValueError: on a malformed observation or a human index out of range.
    """
    own, other = _human_block(observations, human)
    vx, vy = other[..., VX], other[..., VY]
    dx, dy = own[..., PX] - other[..., PX], own[..., PY] - other[..., PY]
    angle = np.degrees(np.arctan2(vx * dy - vy * dx, vx * dx + vy * dy))
    angle = np.mod(angle, 360.0)
    angle = np.where(angle >= 360.0, 0.0, angle)  # mod of a tiny negative rounds up to 360
    return np.where((vx == 0.0) & (vy == 0.0), np.nan, angle)


def in_cone(angle: np.ndarray) -> np.ndarray:
    """Whether angles (degrees, as :func:`behind_angle` returns) lie in the behind cone.

    The bounds ``[135, 225]`` are inclusive, widened by :data:`ANGLE_TOLERANCE_DEG`; NaN is
    never in the cone.

    Args:
        angle: degrees, any shape.

    Returns:
        bool array of the same shape.
    """
    angle = np.asarray(angle, dtype=np.float64)
    return (angle >= CONE_LOW_DEG - ANGLE_TOLERANCE_DEG) & (
        angle <= CONE_HIGH_DEG + ANGLE_TOLERANCE_DEG
    )


def behind_human(observations: np.ndarray, human: int = 0) -> np.ndarray:
    """Whether the robot is behind human ``human`` (the paper's subgoal), batched.

    Args:
        observations: robot observations, shape ``(..., 9 + 5 k)``.
        human: index of the human among the other agents, ``0 <= human < k``.

    Returns:
        bool ``(...)``: the angle of :func:`behind_angle` is in ``[135, 225]`` degrees
        (inclusive, see the module docstring); False for a human at rest.
    """
    return in_cone(behind_angle(observations, human))


@dataclass(frozen=True)
class Subgoal:
    """A named subgoal: a set of states given by a batched predicate on observations."""

    name: str
    """Unique name within a series, e.g. ``"behind human_0"``."""
    predicate: Predicate
    """Observations ``(..., D)`` -> bool ``(...)``; must be pure."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"subgoal name {self.name!r} must be a non-empty string")
        if not callable(self.predicate):
            raise ValueError(f"subgoal {self.name!r}: predicate {self.predicate!r} is not callable")

    def satisfied(self, observations: np.ndarray) -> np.ndarray:
        """The predicate on ``observations (..., D)``, as a bool array ``(...)``."""
        return np.asarray(self.predicate(observations), dtype=bool)


def behind_human_subgoal(human: int) -> Subgoal:
    """The subgoal ``"behind human_<i>"``: :func:`behind_human` for human ``i``.

    Raises:
        ValueError: if ``human`` is not an integer >= 0.
    """
    if bounded_int(human, 0, types=INTEGERS) is None:
        raise ValueError(f"human={human!r} must be an integer >= 0")
    index = int(human)

    def predicate(observations: np.ndarray) -> np.ndarray:
        return behind_human(observations, index)

    return Subgoal(f"behind {human_name(index)}", predicate)
