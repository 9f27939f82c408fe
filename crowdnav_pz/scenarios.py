"""Scenarios: who starts where and heads where, as data separate from the world mechanics.

=================  ==========================================================================
scenario           starts and goals
=================  ==========================================================================
paper              the paper's fixed world: robot (0, -4) -> (0, 4); one human from
                   (-3.598145756365556, -1.1049101069911202) to minus that point
circle_crossing    CrowdNav's: the robot as above; each human on the circle of radius
                   ``circle_radius`` at a uniform angle, each coordinate perturbed uniformly in
                   ``+-start_noise``, heading to minus its start
square_crossing    CrowdNav's: the robot as above; each human starts on a random side of a
                   square of width ``square_width`` and heads to a random point on the other side
=================  ==========================================================================

Random scenarios draw only from the generator passed in (the env's ``np_random``, seeded by
``reset(seed=)``). A human is rejected and redrawn while its start (or goal) lies closer than
``r_self + r_other + discomfort_dist`` to another agent's start (or goal), as CrowdNav does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from crowdnav_pz.config import CrowdNavConfig

SCENARIOS: tuple[str, ...] = ("paper", "circle_crossing", "square_crossing")
"""Names accepted by :attr:`CrowdNavConfig.scenario`."""

PAPER_ROBOT_START = (0.0, -4.0)
"""Robot start in every scenario (m)."""
PAPER_ROBOT_GOAL = (0.0, 4.0)
"""Robot goal in every scenario (m)."""
PAPER_HUMAN_START = (-3.598145756365556, -1.1049101069911202)
"""The paper's human start (m); its goal is minus this point."""

MAX_PLACEMENT_TRIES = 1000
"""Redraws per human before a random scenario is declared impossible to place."""


def scenario_extent(config: CrowdNavConfig) -> float:
    """Largest absolute coordinate (m) that a start or goal of ``config``'s scenario can have."""
    robot = max(abs(c) for c in (*PAPER_ROBOT_START, *PAPER_ROBOT_GOAL))
    if config.scenario == "paper":
        return max(robot, *(abs(c) for c in PAPER_HUMAN_START))
    if config.scenario == "circle_crossing":
        return max(robot, config.circle_radius + config.start_noise)
    return max(robot, 0.5 * config.square_width)


def sample_scenario(
    config: CrowdNavConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals of every agent, robot first then humans in index order.

    Args:
        config: the world configuration (scenario, number of humans, radii).
        rng: the only source of randomness (unused by ``paper``).

    Returns:
        ``(starts, goals)``, each float64 of shape ``(1 + num_humans, 2)`` (m).

    Raises:
        ValueError: when a random scenario cannot place its humans apart.
    """
    robot_start = np.array(PAPER_ROBOT_START)
    robot_goal = np.array(PAPER_ROBOT_GOAL)
    if config.scenario == "paper":
        human = np.array(PAPER_HUMAN_START)
        return np.stack([robot_start, human]), np.stack([robot_goal, -human])

    starts = [robot_start]
    goals = [robot_goal]
    radii = [config.robot_radius]
    for index in range(config.num_humans):
        min_dists = np.asarray(radii) + config.human_radius + config.reward.discomfort_dist
        if config.scenario == "circle_crossing":
            start, goal = _circle_human(config, rng, np.array(starts), np.array(goals), min_dists)
        else:
            start, goal = _square_human(config, rng, np.array(starts), np.array(goals), min_dists)
        if start is None:
            raise ValueError(
                f"{config.scenario}: could not place human {index} apart from the others "
                f"after {MAX_PLACEMENT_TRIES} draws; use fewer than num_humans="
                f"{config.num_humans} or a larger arena"
            )
        starts.append(start)
        goals.append(goal)
        radii.append(config.human_radius)
    return np.stack(starts), np.stack(goals)


def _far_from(point: np.ndarray, others: np.ndarray, min_dists: np.ndarray) -> bool:
    return bool(np.all(np.hypot(*(others - point).T) >= min_dists))


def _circle_human(
    config: CrowdNavConfig,
    rng: np.random.Generator,
    starts: np.ndarray,
    goals: np.ndarray,
    min_dists: np.ndarray,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    for _ in range(MAX_PLACEMENT_TRIES):
        angle = rng.random() * 2.0 * np.pi
        noise = (rng.random(2) - 0.5) * 2.0 * config.start_noise
        start = config.circle_radius * np.array([np.cos(angle), np.sin(angle)]) + noise
        goal = -start
        if _far_from(start, starts, min_dists) and _far_from(goal, goals, min_dists):
            return start, goal
    return None, None


def _square_human(
    config: CrowdNavConfig,
    rng: np.random.Generator,
    starts: np.ndarray,
    goals: np.ndarray,
    min_dists: np.ndarray,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    width = config.square_width
    sign = -1.0 if rng.random() > 0.5 else 1.0
    for _ in range(MAX_PLACEMENT_TRIES):
        start = np.array([rng.random() * width * 0.5 * sign, (rng.random() - 0.5) * width])
        if _far_from(start, starts, min_dists):
            break
    else:
        return None, None
    for _ in range(MAX_PLACEMENT_TRIES):
        goal = np.array([rng.random() * width * 0.5 * -sign, (rng.random() - 0.5) * width])
        if _far_from(goal, goals, min_dists):
            return start, goal
    return None, None
