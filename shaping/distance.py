"""A goal-distance potential: ``Phi(s) = -scale * |goal - position|``, the classic dense shaping.

Not one of the paper's methods (the method ``distance`` of
:data:`~crowdnav_pz.shaping.SHAPING_METHODS`, the sanity reference of the evidence: a potential
that needs no subgoals); it is the baseline potential that general-purpose learners (PPO over
the vector env) are compared with. ``F = gamma Phi(s') - Phi(s)`` with ``Phi(s') = 0`` when
``s'`` is terminal (a collision or the goal, never a timeout: a truncated episode's last state
is not absorbing), which keeps the optimal policies of the discounted episodic task (a final
step without an outcome counts as terminal) (Ng, Harada and Russell 1999): the shaping of a
whole episode sums to ``-Phi(s_0)`` plus discounting, whatever the robot does.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from crowdnav_pz.episode import TERMINATING_OUTCOMES
from crowdnav_pz.numbers import REALS, finite_float
from crowdnav_pz.observation import GX, GY, PX, PY
from crowdnav_pz.shaping.base import SeriesShaper, _check_observation
from crowdnav_pz.shaping.potential import check_flag
from crowdnav_pz.shaping.series import SubgoalSeries

TERMINAL_OUTCOMES = TERMINATING_OUTCOMES
"""Outcomes whose final state is absorbing (potential 0); a timeout is a truncation (the env's
:data:`crowdnav_pz.episode.TERMINATING_OUTCOMES`)."""


class GoalDistanceShaper(SeriesShaper):
    """``Phi(s) = -scale * distance to the goal`` (m), 0 at a terminal ``s'``.

    Args:
        series: a subgoal series to track (only counted, as the ``none`` method does: the
            potential ignores it), or None.
        gamma: the learner's per-step discount, in ``(0, 1]``.
        scale: 1/m, in ``(0, 100]``; the default 0.1 makes the potential of the paper's start
            (8 m from the goal) -0.8, the size of the goal reward.
        shape_lookahead: the learner adds ``F`` to its action lookahead too (without it, a
            learner that shapes its targets only ranks the next states by ``V - Phi``).

    Raises:
        ValueError: naming the bad argument and its range.
    """

    method: ClassVar[str] = "distance"

    def __init__(
        self,
        series: SubgoalSeries | None = None,
        *,
        gamma: float,
        scale: float = 0.1,
        shape_lookahead: bool = False,
    ) -> None:
        super().__init__(series, gamma=gamma)
        self._lookahead = check_flag("shape_lookahead", shape_lookahead)
        number = finite_float(scale, REALS)
        if number is None or not 0.0 < number <= 100.0:
            raise ValueError(f"scale={scale!r} must be a number in (0, 100] (1/m)")
        self._scale = number

    @property
    def options(self) -> dict[str, object]:
        """``{"scale": ...}``, and ``shape_lookahead`` when set."""
        options: dict[str, object] = {"scale": self._scale}
        if self._lookahead:  # left out at its default: earlier records stay as they are
            options["shape_lookahead"] = True
        return options

    @property
    def shape_lookahead(self) -> bool:
        """Whether the learner should add ``F`` to its action lookahead."""
        return self._lookahead

    def potential(self, observation: np.ndarray) -> float:
        """``-scale * |goal - position|`` of an observation ``(D,)``."""
        _check_observation("observation", observation)
        return -self._scale * math.hypot(
            float(observation[GX]) - float(observation[PX]),
            float(observation[GY]) - float(observation[PY]),
        )

    def _candidate_potentials(self, observations: np.ndarray) -> np.ndarray:
        observations = np.asarray(observations, dtype=np.float64)
        return -self._scale * np.hypot(
            observations[:, GX] - observations[:, PX], observations[:, GY] - observations[:, PY]
        )

    def _zero_terminal_potential(self, outcome: str | None) -> bool:
        """A final ``s'`` is absorbing (potential 0) unless the episode timed out."""
        return outcome is None or outcome in TERMINAL_OUTCOMES
