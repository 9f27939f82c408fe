"""Observation layout and the pure functions that build and split observations.

Every agent sees, as float32, its own full state followed by the observable state of every
other agent, robot first then humans in index order (itself left out)::

    index  0   1   2   3   4  5   6   7       8      | 9+5k .. 13+5k
    value  px  py  vx  vy  r  gx  gy  v_pref  theta  | px py vx vy r   (other agent k)

Units: positions and goals in m, velocities in m/s, radius in m, v_pref in m/s, theta in rad.
Robot and humans share one layout, so a policy written for one can drive the other.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

SELF_FIELDS: tuple[str, ...] = ("px", "py", "vx", "vy", "radius", "gx", "gy", "v_pref", "theta")
"""The agent's own full state, indices 0..8."""
OTHER_FIELDS: tuple[str, ...] = ("px", "py", "vx", "vy", "radius")
"""An other agent's observable state, 5 values each."""
SELF_SIZE = len(SELF_FIELDS)
OTHER_SIZE = len(OTHER_FIELDS)

# The columns by name. An other agent's 5 values are the first 5 of the own state, so
# ``PX`` .. ``RADIUS``, ``POSITION`` and ``VELOCITY`` index both ``own`` and each row of
# ``others`` (see :func:`split_observation`), and the full state of every agent (the rows of
# ``(A, 9)``, :func:`build_observations`).
PX, PY, VX, VY, RADIUS, GX, GY, V_PREF, THETA = range(SELF_SIZE)
"""Column indices: position (m), velocity (m/s), radius (m), goal (m), ``v_pref`` (m/s),
heading (rad)."""
POSITION = slice(PX, PY + 1)
"""``px, py`` (m): own, or an other agent's."""
VELOCITY = slice(VX, VY + 1)
"""``vx, vy`` (m/s): own, or an other agent's."""
GOAL = slice(GX, GY + 1)
"""``gx, gy`` (m): own state only."""


def observation_size(num_agents: int) -> int:
    """Length of each agent's observation in a world of ``num_agents`` agents."""
    return SELF_SIZE + OTHER_SIZE * (num_agents - 1)


@lru_cache(maxsize=64)
def observation_index(num_agents: int) -> np.ndarray:
    """Flat indices into a ``(num_agents, 9)`` full-state array, one row per observer.

    Returns:
        int array of shape ``(num_agents, observation_size(num_agents))``, read-only.
    """
    rows = []
    for observer in range(num_agents):
        index = list(range(observer * SELF_SIZE, (observer + 1) * SELF_SIZE))
        for other in range(num_agents):
            if other != observer:
                index.extend(other * SELF_SIZE + k for k in range(OTHER_SIZE))
        rows.append(index)
    table = np.array(rows, dtype=np.intp)
    table.flags.writeable = False
    return table


def build_observations(full_state: np.ndarray) -> np.ndarray:
    """Every agent's observation from the world's full state.

    Args:
        full_state: per-agent ``[px, py, vx, vy, r, gx, gy, v_pref, theta]``, shape ``(A, 9)``,
            robot first.

    Returns:
        float32 array of shape ``(A, 9 + 5 (A - 1))``; row ``i`` is agent ``i``'s observation.
    """
    index = observation_index(full_state.shape[0])
    return full_state.reshape(-1).take(index).astype(np.float32)


def split_observation(observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An observation (or a batch of them) split into the own state and the others' states.

    Args:
        observation: shape ``(..., 9 + 5 k)``.

    Returns:
        ``(own (..., 9), others (..., k, 5))``, views of the input.

    Raises:
        ValueError: when the last axis is not ``9 + 5 k`` long.
    """
    observation = np.asarray(observation)
    shape = observation.shape
    length = shape[-1] if shape else 0
    if length < SELF_SIZE or (length - SELF_SIZE) % OTHER_SIZE:
        raise ValueError(
            f"observation of shape {observation.shape} has a last axis of {length}; "
            f"expected 9 + 5 k (own state then 5 values per other agent)"
        )
    if len(shape) == 1:  # one observation, every decision: the cheapest slicing
        return observation[:SELF_SIZE], observation[SELF_SIZE:].reshape(-1, OTHER_SIZE)
    own = observation[..., :SELF_SIZE]
    others = observation[..., SELF_SIZE:].reshape(*shape[:-1], -1, OTHER_SIZE)
    return own, others
