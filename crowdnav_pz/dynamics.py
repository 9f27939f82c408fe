"""Pure, batched kinematics: one step of holonomic or unicycle motion.

An agent's action is held constant for the whole step ``dt``. All functions broadcast over
leading axes (agents, candidate actions, hypothetical states) and never touch an env object.

Kinematics
----------
``holonomic``: the action is a velocity ``(vx, vy)`` (m/s); a speed above ``v_pref`` is scaled
down to ``v_pref`` keeping its direction (clipped, not rejected). The heading ``theta`` becomes
the direction of motion, and is kept when the agent stands still.

``unicycle``: the action is ``(v, rotation)``: a signed speed (m/s, clipped to
``[-v_pref, v_pref]``) and the heading change applied at the start of the step (rad, clipped to
``[-pi, pi]``), as CrowdNav's unicycle robot. The agent then moves along its new heading.
"""

from __future__ import annotations

import numpy as np

KINEMATICS: tuple[str, ...] = ("holonomic", "unicycle")
"""Names accepted for an agent's kinematics."""


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angle(s) wrapped into ``[-pi, pi)`` (rad), any shape."""
    return np.mod(np.asarray(angle) + np.pi, 2.0 * np.pi) - np.pi


def clip_speed(velocity: np.ndarray, v_pref: np.ndarray | float) -> np.ndarray:
    """Velocities with speed above ``v_pref`` scaled down to ``v_pref``.

    Args:
        velocity: commanded velocities (m/s), shape ``(..., 2)``, finite.
        v_pref: speed limits (m/s), > 0, broadcastable to ``(...)``.

    Returns:
        float64 array of shape ``(..., 2)``; directions unchanged.
    """
    return _clip_speed(np.asarray(velocity, dtype=np.float64), v_pref)[0]


def _clip_speed(velocity: np.ndarray, v_pref: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    speed = np.hypot(velocity[..., 0], velocity[..., 1])
    scale = v_pref / np.maximum(speed, v_pref)  # 1 below the limit, v_pref / speed above
    return velocity * scale[..., None], speed


def holonomic_velocity(
    action: np.ndarray, theta: np.ndarray, v_pref: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and heading during a step of holonomic motion.

    Args:
        action: commanded ``(vx, vy)`` (m/s), shape ``(..., 2)``, finite.
        theta: heading before the step (rad), broadcastable to ``(...)``.
        v_pref: speed limit (m/s), > 0, broadcastable to ``(...)``.

    Returns:
        ``(velocity (..., 2) m/s, theta (...) rad)``; theta is the direction of motion, or the
        old heading for an agent that stands still.
    """
    action = np.asarray(action, dtype=np.float64)
    x, y = action[..., 0], action[..., 1]
    speed = np.hypot(x, y)
    if np.count_nonzero(speed > v_pref):
        velocity = action * (v_pref / np.maximum(speed, v_pref))[..., None]  # as _clip_speed
        heading = np.arctan2(velocity[..., 1], velocity[..., 0])
    else:  # nobody too fast: the scale would be v_pref / v_pref = 1 exactly, a no-op
        velocity = action.copy()
        heading = np.arctan2(y, x)
    return velocity, np.where(speed > 0.0, heading, theta)


def unicycle_velocity(
    action: np.ndarray, theta: np.ndarray, v_pref: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and heading during a step of unicycle motion.

    Args:
        action: ``(v, rotation)``: signed speed (m/s) and heading change (rad), ``(..., 2)``.
        theta: heading before the step (rad), broadcastable to ``(...)``.
        v_pref: speed limit (m/s), broadcastable to ``(...)``.

    Returns:
        ``(velocity (..., 2) m/s, theta (...) rad)``, theta wrapped into ``[-pi, pi)``.
    """
    action = np.asarray(action, dtype=np.float64)
    v_pref = np.asarray(v_pref, dtype=np.float64)
    speed = np.clip(action[..., 0], -v_pref, v_pref)
    new_theta = wrap_angle(theta + np.clip(action[..., 1], -np.pi, np.pi))
    velocity = np.stack([speed * np.cos(new_theta), speed * np.sin(new_theta)], axis=-1)
    return velocity, new_theta


def step_velocity(
    action: np.ndarray, theta: np.ndarray, v_pref: np.ndarray | float, kinematics: str
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and heading during a step, for the named kinematics (see module docstring)."""
    if kinematics == "holonomic":
        return holonomic_velocity(action, theta, v_pref)
    if kinematics == "unicycle":
        return unicycle_velocity(action, theta, v_pref)
    raise ValueError(f"kinematics {kinematics!r} is unknown; accepted: {', '.join(KINEMATICS)}")


def advance(
    position: np.ndarray,
    velocity: np.ndarray,
    time_step: float,
    *,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Positions after moving at constant ``velocity`` (m/s) for ``time_step`` (s).

    Shapes ``(..., 2)`` real, or ``(...)`` complex (``x + 1j y``); ``out``, optional, is an array
    of the broadcast shape that receives the result (m); it must not be ``position`` itself
    (the step is written into ``out`` before ``position`` is read).
    """
    return np.add(position, np.multiply(velocity, time_step, out=out), out=out)
