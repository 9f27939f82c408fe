"""One agent's step outcome for many hypothetical actions at once: what a planner looks ahead with.

The env's ``step()`` evaluates every pair of agents; a planner such as CADRL evaluates one
agent's candidate actions against the others' predicted motion. Both compose the same pure
functions (:func:`~crowdnav_pz.dynamics.step_velocity`,
:func:`~crowdnav_pz.geometry.closest_separation`, :func:`~crowdnav_pz.geometry.reached_goal`,
:func:`~crowdnav_pz.rewards.reward_terms`), so the lookahead sees exactly the env's physics and
reward.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from crowdnav_pz.dynamics import advance
from crowdnav_pz.geometry import as_complex, closest_separation, reached_goal
from crowdnav_pz.rewards import RewardConfig, RewardTerms, reward_terms


class StepOutcome(NamedTuple):
    """What one step does to the agent, for a batch of shape ``S``."""

    position: np.ndarray
    """Position after the step (m) as complex ``x + 1j y``, ``S`` (see :attr:`position_xy`)."""
    d_min: np.ndarray
    """Closest separation to any other agent during the step (m), ``S``."""
    reached_goal: np.ndarray
    """Whether the agent ends the step at its goal, bool ``S``."""
    terms: RewardTerms
    """The unshaped reward terms, each ``S``; ``terms.total`` is the reward."""

    @property
    def position_xy(self) -> np.ndarray:
        """Position after the step (m) as real ``S + (2,)``."""
        return np.stack([self.position.real, self.position.imag], axis=-1)

    @property
    def reward(self) -> np.ndarray:
        """The env's reward for the step, ``S``."""
        return self.terms.total

    @property
    def done(self) -> np.ndarray:
        """Whether the step ends the agent's episode (collision or goal), bool ``S``."""
        return (self.d_min < 0.0) | self.reached_goal


def step_outcome(
    velocity: np.ndarray,
    position: np.ndarray,
    goal: np.ndarray,
    radius: float,
    v_pref: float,
    others_position: np.ndarray,
    others_velocity: np.ndarray,
    others_radius: np.ndarray | float,
    *,
    time_step: float,
    reward: RewardConfig,
) -> StepOutcome:
    """The outcome of one step for a batch of candidate velocities of one agent.

    Velocities are what the agent holds during the step: turn actions into them with
    :func:`crowdnav_pz.dynamics.step_velocity` (a fixed holonomic action set needs that only
    once). Planar arguments are real ``(..., 2)`` or complex ``(...)``.

    Args:
        velocity: candidate velocities (m/s), ``S + (2,)`` real or ``S`` complex, e.g. 81.
        position: the agent's position (m), broadcastable to ``S``.
        goal: the agent's goal (m), broadcastable to ``S``.
        radius: the agent's radius (m).
        v_pref: the agent's speed limit (m/s).
        others_position: the other agents' positions at the step's start (m), broadcastable
            to ``S + (H,)``.
        others_velocity: the other agents' velocities during the step (m/s), a prediction
            (constant velocity, ORCA, ...), broadcastable to ``S + (H,)``.
        others_radius: their radii (m), broadcastable to ``S + (H,)``.
        time_step: ``dt`` (s).
        reward: the env's reward parameters.

    Returns:
        :class:`StepOutcome` with arrays of batch shape ``S``.
    """
    moving = as_complex(velocity)
    here = as_complex(position)
    separation = closest_separation(
        as_complex(others_position) - here[..., None],
        as_complex(others_velocity) - moving[..., None],
        radius + np.asarray(others_radius),
        time_step,
    )
    d_min = separation[..., 0] if separation.shape[-1] == 1 else separation.min(axis=-1)
    new_position = advance(here, moving, time_step)
    arrived = reached_goal(new_position, as_complex(goal), radius)
    speed = np.abs(moving) if reward.preset == "scr" else None
    terms = reward_terms(d_min, arrived, speed, v_pref, time_step, reward)
    return StepOutcome(new_position, d_min, arrived, terms)
