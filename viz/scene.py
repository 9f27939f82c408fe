"""Pure geometry and colours of the recorded scene: the subgoal cone, the arena, the palette.

No rerun here: these functions turn env arrays into the arrays a recording logs, so they can
be tested (and reused by other front ends) on their own.
"""

from __future__ import annotations

import numpy as np

from crowdnav_pz.observation import observation_index
from crowdnav_pz.shaping.subgoals import CONE_HIGH_DEG, CONE_LOW_DEG

CONE_LENGTH = 2.0
"""Drawn length of the subgoal cone's sides (m); the subgoal's cone itself is unbounded."""
CONE_ARC_POINTS = 9
"""Points on the cone's drawn arc."""

ROBOT_COLOR = (31, 119, 180, 255)
"""RGBA of the robot (blue)."""
HUMAN_COLOR = (255, 127, 14, 255)
"""RGBA of an ORCA human (orange)."""
LEARNED_HUMAN_COLOR = (148, 103, 189, 255)
"""RGBA of a learned human (purple)."""
CONE_IDLE_COLOR = (150, 150, 150, 255)
"""RGBA of a cone whose subgoal is not achieved yet this episode (grey)."""
CONE_ACHIEVED_COLOR = (44, 160, 44, 255)
"""RGBA of a cone whose subgoal was achieved earlier this episode (green)."""
CONE_INSIDE_COLOR = (0, 220, 90, 255)
"""RGBA of a cone with the robot inside it now (bright green)."""
ARENA_COLOR = (120, 120, 120, 255)
"""RGBA of the arena's border."""


def cone_polygons(
    positions: np.ndarray, velocities: np.ndarray, length: float = CONE_LENGTH
) -> tuple[np.ndarray, np.ndarray]:
    """Closed outlines of the "behind the human" cone for a batch of human states.

    The cone holds the directions whose angle from the human's velocity is in
    ``[CONE_LOW_DEG, CONE_HIGH_DEG]`` (135..225 degrees), the same definition as
    :func:`crowdnav_pz.shaping.subgoals.behind_human`; it is drawn as the apex, an arc of radius
    ``length`` and the apex again.

    Args:
        positions: human centres (m), ``(..., 2)``.
        velocities: human velocities (m/s), ``(..., 2)``.
        length: drawn side length (m), > 0.

    Returns:
        ``(outlines, defined)``: float64 ``(..., CONE_ARC_POINTS + 2, 2)`` outlines, and bool
        ``(...)``, False where the velocity is exactly zero (no heading, no cone).
    """
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    heading = np.arctan2(velocities[..., 1], velocities[..., 0])
    offsets = np.radians(np.linspace(CONE_LOW_DEG, CONE_HIGH_DEG, CONE_ARC_POINTS))
    angles = heading[..., None] + offsets  # (..., P)
    arc = positions[..., None, :] + length * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    apex = positions[..., None, :]
    outlines = np.concatenate([apex, arc, apex], axis=-2)
    defined = (velocities[..., 0] != 0.0) | (velocities[..., 1] != 0.0)
    return outlines, defined


def arena_outline(bound: float) -> np.ndarray:
    """The square ``[-bound, bound]^2`` as a closed strip (m), float64 ``(5, 2)``."""
    b = float(bound)
    return np.array([[-b, -b], [b, -b], [b, b], [-b, b], [-b, -b]])


def robot_observations(states: np.ndarray) -> np.ndarray:
    """The robot's observations, batched over time, exactly as the env builds them.

    Args:
        states: full states ``[px, py, vx, vy, r, gx, gy, v_pref, theta]``, ``(T, A, 9)``,
            robot first.

    Returns:
        float32 ``(T, 9 + 5 (A - 1))``: the robot's row of
        :func:`crowdnav_pz.observation.build_observations` at every time.
    """
    states = np.asarray(states)
    index = observation_index(states.shape[1])[0]
    return states.reshape(states.shape[0], -1)[:, index].astype(np.float32)
