"""The straight-to-goal policy: walk towards the goal, ignoring everyone else.

CrowdNav's ``linear`` policy, with one change: the speed is ``min(v_pref, distance / dt)`` so
that the agent lands on its goal instead of overshooting it. It reads one agent's observation
in the env's layout (see :mod:`crowdnav_pz.observation`) and returns a holonomic velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdnav_pz.numbers import finite_float
from crowdnav_pz.observation import GOAL, POSITION, V_PREF, split_observation


@dataclass(frozen=True)
class LinearPolicy:
    """Head straight for the goal at ``v_pref``, slowing to stop on it."""

    time_step: float = 0.25
    """The env's step (s): within ``v_pref * time_step`` of its goal the agent slows down."""

    def __post_init__(self) -> None:
        time_step = finite_float(self.time_step)
        if time_step is None or time_step <= 0:
            raise ValueError(f"time_step={self.time_step!r} must be a finite number > 0 (s)")

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The velocity ``(vx, vy)`` (m/s), float32 ``(2,)``, for one ``(9 + 5k,)`` observation."""
        observation = np.asarray(observation)
        if observation.ndim != 1:
            raise ValueError(
                f"act() takes one observation of shape (9 + 5k,), got {observation.shape}; "
                "use act_batch() for a batch"
            )
        return self.act_batch(observation[None])[0]

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """Velocities ``(B, 2)`` float32 for a batch of observations ``(B, 9 + 5k)``."""
        observations = np.asarray(observations, dtype=np.float64)
        if observations.ndim != 2:
            raise ValueError(
                f"act_batch() takes observations of shape (B, 9 + 5k), got {observations.shape}"
            )
        own, _ = split_observation(observations)
        if not np.isfinite(own).all():
            raise ValueError("observations must be finite; got a NaN or inf in the own state")
        to_goal = own[:, GOAL] - own[:, POSITION]
        distance = np.hypot(to_goal[:, 0], to_goal[:, 1])
        speed = np.minimum(own[:, V_PREF], distance / self.time_step)
        with np.errstate(invalid="ignore", divide="ignore"):
            direction = np.where(distance[:, None] > 0, to_goal / distance[:, None], 0.0)
        return (direction * speed[:, None]).astype(np.float32)

    def reset(self) -> None:
        """Nothing to reset between episodes: the policy is a pure function of its observation."""
