"""NRS: naive reward shaping with a fixed potential on subgoal states (the paper's baseline).

``Phi(s) = eta`` when ``s`` is a subgoal state, 0 otherwise, and ``F = gamma Phi(s') - Phi(s)``
every step. "Subgoal state" means: ``s`` satisfies at least one predicate of the series (for
the default series, the robot is in the behind-cone of some human); the order of the series
and what was achieved before play no part, so ``Phi`` is a function of ``s`` alone. The
series' progress is still tracked for ``summary()["subgoals"]``.

The paper sets ``eta = 1`` (the goal reward) and does not zero the potential of terminal
states; a terminal ``s'`` in the cone then earns ``gamma eta`` that no later ``-eta`` takes
back, which breaks Ng et al.'s policy invariance. ``zero_terminal_potential`` restores it.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from crowdnav_pz.shaping.base import SeriesShaper, _check_observation
from crowdnav_pz.shaping.potential import check_finite, check_flag
from crowdnav_pz.shaping.series import SubgoalSeries


class NRSShaper(SeriesShaper):
    """Naive reward shaping (see the module docstring).

    Args:
        series: the subgoal series whose predicates define the subgoal states.
        gamma: the learner's per-step discount in ``(0, 1]``.
        eta: the potential of a subgoal state, a finite number (paper: 1).
        zero_terminal_potential: the potential of a terminal ``s'`` is 0 (paper: no).
        shape_lookahead: the learner adds ``F`` to its action lookahead through
            :meth:`potential_batch` (paper: no); stored and reported only.

    Raises:
        ValueError: naming the bad argument, its value and the accepted range.
    """

    method: ClassVar[str] = "nrs"

    def __init__(
        self,
        series: SubgoalSeries,
        *,
        gamma: float,
        eta: float = 1.0,
        zero_terminal_potential: bool = False,
        shape_lookahead: bool = False,
    ) -> None:
        if not isinstance(series, SubgoalSeries):
            raise ValueError(f"series={series!r} must be a SubgoalSeries")
        super().__init__(series, gamma=gamma)
        self._eta = check_finite("eta", eta)
        self._zero_terminal = check_flag("zero_terminal_potential", zero_terminal_potential)
        self._lookahead = check_flag("shape_lookahead", shape_lookahead)

    @property
    def options(self) -> dict[str, object]:
        """``eta``, ``zero_terminal_potential``, ``shape_lookahead``."""
        return {
            "eta": self._eta,
            "zero_terminal_potential": self._zero_terminal,
            "shape_lookahead": self._lookahead,
        }

    @property
    def shape_lookahead(self) -> bool:
        """Whether the learner should add ``F`` to its action lookahead."""
        return self._lookahead

    def potential(self, observation: np.ndarray) -> float:
        """``Phi(s)``: ``eta`` if ``s`` (shape ``(D,)``) is a subgoal state, else 0."""
        _check_observation("observation", observation)
        assert self._series is not None
        return self._eta if bool(self._series.any_satisfied(observation)) else 0.0

    def _candidate_potentials(self, observations: np.ndarray) -> np.ndarray:
        assert self._series is not None
        return np.where(self._series.any_satisfied(observations), self._eta, 0.0)

    def _zero_terminal_potential(self, outcome: str | None) -> bool:
        return self._zero_terminal
