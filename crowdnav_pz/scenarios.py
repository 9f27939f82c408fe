"""Scenarios: who starts where and heads where, as small objects separate from the world mechanics.

* ``paper``, :class:`PaperScenario`: the paper's fixed world: robot (0, -4) -> (0, 4) m; one
  human from (-3.598145756365556, -1.1049101069911202) m to minus that point.
* ``circle_crossing``, :class:`CircleCrossing` ``(radius, start_noise)``: CrowdNav's; the robot
  as above; each human on the circle of ``radius`` (m) at a uniform angle, each coordinate
  perturbed uniformly in ``+-start_noise`` (m), heading to minus its start.
* ``square_crossing``, :class:`SquareCrossing` ``(width)``: CrowdNav's; the robot as above;
  each human starts at a uniform point of a random half (left or right) of the square of side
  ``width`` (m) centred on the origin and heads to a uniform point of the other half.

Each object is frozen (hashable, picklable) and owns its parameters; :data:`SCENARIO_BUILDERS`
builds one from its name and the flat settings (``CrowdNavConfig``'s fields, which check their
ranges). Random scenarios draw only from the generator passed to ``sample`` (the env's
``np_random``, seeded by ``reset(seed=)``). A human is rejected and redrawn while its start (or
goal) lies closer than ``r_self + r_other + discomfort_dist`` to another agent's start (or goal),
as CrowdNav does.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

PAPER_ROBOT_START = (0.0, -4.0)
"""Robot start in every scenario (m)."""
PAPER_ROBOT_GOAL = (0.0, 4.0)
"""Robot goal in every scenario (m)."""
PAPER_HUMAN_START = (-3.598145756365556, -1.1049101069911202)
"""The paper's human start (m); its goal is minus this point."""

MAX_PLACEMENT_TRIES = 1000
"""Redraws per human before a random scenario is declared impossible to place."""

_ROBOT_EXTENT = max(abs(c) for c in (*PAPER_ROBOT_START, *PAPER_ROBOT_GOAL))
"""Largest absolute coordinate of the robot's start and goal (m)."""


class Scenario(ABC):
    """A layout of starts and goals: the robot's fixed, the humans' placed by the scenario."""

    name: ClassVar[str]
    """The scenario's key in :data:`SCENARIO_BUILDERS` (``CrowdNavConfig.scenario``)."""

    @classmethod
    @abstractmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> Scenario:
        """The scenario with its parameters read from the flat ``settings``
        (``circle_radius``, ``start_noise``, ``square_width``, m)."""

    @abstractmethod
    def extent(self) -> float:
        """Largest absolute coordinate (m) that a start or goal can have."""

    @abstractmethod
    def sample(
        self,
        rng: np.random.Generator,
        num_humans: int,
        robot_radius: float,
        human_radius: float,
        discomfort_dist: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Starts and goals of every agent, robot first then humans in index order.

        Args:
            rng: the only source of randomness.
            num_humans: how many humans to place.
            robot_radius: the robot's disc radius (m).
            human_radius: every human's disc radius (m).
            discomfort_dist: extra clearance kept between starts and between goals (m).

        Returns:
            ``(starts, goals)``, each float64 of shape ``(1 + num_humans, 2)`` (m).

        Raises:
            ValueError: when the humans cannot be placed apart.
        """

    def fixed_sample(
        self, num_humans: int, robot_radius: float, human_radius: float, discomfort_dist: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The starts and goals of a scenario that draws no random number (the same
        ``(starts, goals)`` as :meth:`sample`, read-only), or None for a random one."""
        return None


@dataclass(frozen=True)
class PaperScenario(Scenario):
    """The paper's fixed world: the robot from (0, -4) to (0, 4) m and exactly one human from
    :data:`PAPER_HUMAN_START` to minus that point (m); no parameters, no randomness."""

    name: ClassVar[str] = "paper"

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> PaperScenario:
        """The paper scenario; it reads no setting."""
        return cls()

    def extent(self) -> float:
        """Largest absolute coordinate of a start or goal: 4 m (the robot's)."""
        return max(_ROBOT_EXTENT, *(abs(c) for c in PAPER_HUMAN_START))

    def sample(
        self,
        rng: np.random.Generator,
        num_humans: int,
        robot_radius: float,
        human_radius: float,
        discomfort_dist: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The fixed starts and goals, each float64 ``(2, 2)`` (m), robot first; ``rng``, the
        radii and ``discomfort_dist`` are unused and ``num_humans`` must be 1."""
        if num_humans != 1:
            raise ValueError(
                f"num_humans={num_humans!r}: the paper scenario has exactly 1 human; "
                "use circle_crossing or square_crossing for more"
            )
        human = np.array(PAPER_HUMAN_START)
        starts = np.stack([np.array(PAPER_ROBOT_START), human])
        return starts, np.stack([np.array(PAPER_ROBOT_GOAL), -human])

    def fixed_sample(
        self, num_humans: int, robot_radius: float, human_radius: float, discomfort_dist: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`sample`'s fixed starts and goals, read-only (no generator needed)."""
        starts, goals = self.sample(
            np.random.default_rng(0), num_humans, robot_radius, human_radius, discomfort_dist
        )
        starts.flags.writeable = False
        goals.flags.writeable = False
        return starts, goals


class _Crossing(Scenario):
    """A random scenario: the robot's fixed start and goal, then each human drawn in turn and
    redrawn until it keeps its clearance from the agents placed before it."""

    def sample(
        self,
        rng: np.random.Generator,
        num_humans: int,
        robot_radius: float,
        human_radius: float,
        discomfort_dist: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Starts and goals, each float64 ``(1 + num_humans, 2)`` (m), robot first; a
        ``ValueError`` naming ``num_humans`` when a human cannot be placed apart."""
        starts = [np.array(PAPER_ROBOT_START)]
        goals = [np.array(PAPER_ROBOT_GOAL)]
        radii = [robot_radius]
        for index in range(num_humans):
            min_dists = np.asarray(radii) + human_radius + discomfort_dist
            placed = self._draw_human(rng, np.array(starts), np.array(goals), min_dists)
            if placed is None:
                raise ValueError(
                    f"{self.name}: could not place human {index} apart from the others "
                    f"after {MAX_PLACEMENT_TRIES} draws; use fewer than num_humans="
                    f"{num_humans} or a larger arena"
                )
            starts.append(placed[0])
            goals.append(placed[1])
            radii.append(human_radius)
        return np.stack(starts), np.stack(goals)

    @abstractmethod
    def _draw_human(
        self,
        rng: np.random.Generator,
        starts: np.ndarray,
        goals: np.ndarray,
        min_dists: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """One human's ``(start, goal)`` (m), each ``(2,)``, at least ``min_dists[i]`` (m) from
        ``starts[i]`` and ``goals[i]`` (``(k, 2)``, m) respectively; None after
        :data:`MAX_PLACEMENT_TRIES` failed draws."""


@dataclass(frozen=True)
class CircleCrossing(_Crossing):
    """CrowdNav's circle crossing: each human starts on the circle of ``radius`` (m) about the
    origin at a uniform angle, each coordinate perturbed uniformly in ``+-start_noise`` (m), and
    heads to minus its start."""

    name: ClassVar[str] = "circle_crossing"

    radius: float
    """Radius of the circle the humans start on (m), > 0."""
    start_noise: float
    """Uniform noise on each start coordinate, +- this (m), >= 0."""

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> CircleCrossing:
        """``CircleCrossing(settings["circle_radius"], settings["start_noise"])``."""
        return cls(settings["circle_radius"], settings["start_noise"])

    def extent(self) -> float:
        """Largest absolute coordinate of a start or goal (m): the robot's 4 m or
        ``radius + start_noise``."""
        return max(_ROBOT_EXTENT, self.radius + self.start_noise)

    def _draw_human(
        self,
        rng: np.random.Generator,
        starts: np.ndarray,
        goals: np.ndarray,
        min_dists: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        for _ in range(MAX_PLACEMENT_TRIES):
            angle = rng.random() * 2.0 * np.pi
            noise = (rng.random(2) - 0.5) * 2.0 * self.start_noise
            start = self.radius * np.array([np.cos(angle), np.sin(angle)]) + noise
            goal = -start
            if _far_from(start, starts, min_dists) and _far_from(goal, goals, min_dists):
                return start, goal
        return None


@dataclass(frozen=True)
class SquareCrossing(_Crossing):
    """CrowdNav's square crossing: each human starts at a uniform point of a random half (left
    or right) of the square of side ``width`` (m) centred on the origin and heads to a uniform
    point of the other half."""

    name: ClassVar[str] = "square_crossing"

    width: float
    """Side of the square (m), > 0."""

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> SquareCrossing:
        """``SquareCrossing(settings["square_width"])``."""
        return cls(settings["square_width"])

    def extent(self) -> float:
        """Largest absolute coordinate of a start or goal (m): the robot's 4 m or
        ``width / 2``."""
        return max(_ROBOT_EXTENT, 0.5 * self.width)

    def _draw_human(
        self,
        rng: np.random.Generator,
        starts: np.ndarray,
        goals: np.ndarray,
        min_dists: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        width = self.width
        sign = -1.0 if rng.random() > 0.5 else 1.0
        for _ in range(MAX_PLACEMENT_TRIES):
            start = np.array([rng.random() * width * 0.5 * sign, (rng.random() - 0.5) * width])
            if _far_from(start, starts, min_dists):
                break
        else:
            return None
        for _ in range(MAX_PLACEMENT_TRIES):
            goal = np.array([rng.random() * width * 0.5 * -sign, (rng.random() - 0.5) * width])
            if _far_from(goal, goals, min_dists):
                return start, goal
        return None


def _far_from(point: np.ndarray, others: np.ndarray, min_dists: np.ndarray) -> bool:
    return bool(np.all(np.hypot(*(others - point).T) >= min_dists))


SCENARIO_BUILDERS: dict[str, Callable[[Mapping[str, Any]], Scenario]] = {
    cls.name: cls.from_settings for cls in (PaperScenario, CircleCrossing, SquareCrossing)
}
"""Each scenario name and the constructor of its object from the flat settings (a mapping
that holds ``circle_radius``, ``start_noise`` and ``square_width``, m)."""

SCENARIOS: tuple[str, ...] = tuple(SCENARIO_BUILDERS)
"""Names accepted by ``CrowdNavConfig.scenario``: ``paper``, ``circle_crossing``,
``square_crossing``."""
SCENARIO_SETTINGS: tuple[str, ...] = ("circle_radius", "start_noise", "square_width")
"""The flat settings (``CrowdNavConfig`` fields) that :data:`SCENARIO_BUILDERS` read."""
