"""Reward presets and the pure, batched reward function.

Every agent's reward is the same function of its own step outcome (robot and humans alike),
a sum of three named terms that are mutually exclusive, in CrowdNav's order of precedence:

* ``collision``: the agent's closest separation during the step ``d_min < 0`` (m):
  ``collision_penalty`` (-0.25).
* ``goal``: no collision and the agent's centre within its radius of its goal after the step:
  ``success_reward`` (+1).
* ``discomfort``: neither of the above and ``0 <= d_min < discomfort_dist`` (0.2 m); the
  formula depends on the preset:

  ==========  =====================================================  ======================
  preset      discomfort term                                        source
  ==========  =====================================================  ======================
  paper       ``-0.1 - d_min / 2``                                   Chen et al. 2017 (CADRL)
  crowdnav    ``(d_min - discomfort_dist) * factor * dt``            CrowdNav (factor 0.5)
  scr         crowdnav's term ``* (1 - speed / v_pref)``             speed-aware variant
  ==========  =====================================================  ======================

All functions here are pure and broadcast over any leading axes, so that a policy can score
81 candidate actions against every human in one call. A *quiet* step (no collision, goal not
reached, ``d_min >= discomfort_dist``) has the same terms whatever its ``d_min``
(:func:`quiet_terms`), which lets a batch in which every step is quiet skip the formula.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from crowdnav_pz.numbers import finite_float

REWARD_PRESETS: tuple[str, ...] = ("paper", "crowdnav", "scr")
"""Names accepted by :attr:`RewardConfig.preset`."""
MAX_REWARD_PARAMETER = 1e6
"""Largest magnitude of a reward parameter (returns must stay far from float overflow)."""


@dataclass(frozen=True)
class RewardConfig:
    """Reward parameters; ``preset`` selects the discomfort formula."""

    preset: str = "paper"
    """Discomfort formula, one of :data:`REWARD_PRESETS`."""
    success_reward: float = 1.0
    """Reward on reaching the goal (unitless)."""
    collision_penalty: float = -0.25
    """Reward on a collision (unitless, <= 0)."""
    discomfort_dist: float = 0.2
    """Separation below which the discomfort term applies (m, >= 0)."""
    discomfort_factor: float = 0.5
    """Scale of the ``crowdnav`` and ``scr`` discomfort terms (1/s, >= 0)."""

    def __post_init__(self) -> None:
        if self.preset not in REWARD_PRESETS:
            raise ValueError(
                f"reward preset {self.preset!r} is unknown; accepted: {', '.join(REWARD_PRESETS)}"
            )
        for name in ("success_reward", "collision_penalty", "discomfort_dist", "discomfort_factor"):
            value = getattr(self, name)
            number = finite_float(value)
            if number is None or abs(number) > MAX_REWARD_PARAMETER:
                raise ValueError(
                    f"reward {name}={value!r} must be a finite number within "
                    f"+-{MAX_REWARD_PARAMETER:g}"
                )
        if self.collision_penalty > 0:
            raise ValueError(
                f"reward collision_penalty={self.collision_penalty!r} must be <= 0 (a penalty)"
            )
        if self.discomfort_dist < 0:
            raise ValueError(f"reward discomfort_dist={self.discomfort_dist!r} must be >= 0 (m)")
        if self.discomfort_factor < 0:
            raise ValueError(f"reward discomfort_factor={self.discomfort_factor!r} must be >= 0")


class RewardTerms(NamedTuple):
    """The named, unshaped reward terms of one step; each an array of the batch shape."""

    goal: np.ndarray
    collision: np.ndarray
    discomfort: np.ndarray

    @property
    def total(self) -> np.ndarray:
        """Sum of the terms (the environment's reward)."""
        return self.goal + self.collision + self.discomfort


def reward_terms(
    d_min: np.ndarray,
    reached_goal: np.ndarray,
    speed: np.ndarray | None,
    v_pref: np.ndarray | float,
    time_step: float,
    config: RewardConfig,
) -> RewardTerms:
    """The reward terms of a step, batched over any leading shape ``S``.

    Args:
        d_min: closest separation during the step, centre distance minus radii (m), shape S;
            ``inf`` when the agent has no neighbour.
        reached_goal: whether the agent's centre ends the step within its radius of its goal,
            bool, shape S.
        speed: the agent's speed during the step (m/s), shape S; needed by ``scr`` only
            (``None`` is accepted for the other presets).
        v_pref: the agent's preferred speed (m/s), broadcastable to S.
        time_step: step duration ``dt`` (s).
        config: the reward parameters.

    Returns:
        :class:`RewardTerms` of float64 arrays of shape S. A term that does not apply is 0,
        possibly ``-0.0`` (add ``0.0`` before printing if the sign bit matters).
    """
    if type(d_min) is not np.ndarray:
        d_min = np.asarray(d_min, dtype=np.float64)
    if type(reached_goal) is not np.ndarray:
        reached_goal = np.asarray(reached_goal, dtype=bool)
    if (
        d_min.dtype is _FLOAT64
        and config.preset != "scr"
        and not np.count_nonzero(reached_goal)
        # NaN fails >=, and goes the formula's way
        and np.count_nonzero(d_min >= _operands(config, True)[3]) == d_min.size
    ):
        return _quiet_batch(d_min.shape, time_step, config)  # the common step: no event
    return _terms(d_min, reached_goal, speed, v_pref, time_step, config)


def _terms(
    d_min: np.ndarray,
    reached_goal: np.ndarray,
    speed: np.ndarray | None,
    v_pref: np.ndarray | float,
    time_step: float,
    config: RewardConfig,
) -> RewardTerms:
    """:func:`reward_terms` by its formula, on arrays."""
    zero, success, penalty, near_limit, offset, slope = _operands(config, d_min.dtype is _FLOAT64)
    collided = d_min < zero
    blocked = collided | reached_goal  # collision, then goal, take precedence over discomfort
    goal = (reached_goal > collided) * success  # reached and not collided
    collision = collided * penalty
    near = np.minimum(d_min, near_limit)  # finite where the term applies
    if config.preset == "paper":
        value = offset - slope * near
    else:
        value = (near - near_limit) * (config.discomfort_factor * time_step)
        if config.preset == "scr":
            if speed is None:
                raise ValueError("the scr reward preset needs the agents' speed; got None")
            # the env's speed clip can leave speed / v_pref a rounding error above 1
            value = value * np.maximum(0.0, 1.0 - np.asarray(speed) / np.asarray(v_pref))
    discomfort = value * ((d_min < near_limit) > blocked)
    return tuple.__new__(RewardTerms, (goal, collision, discomfort))  # without namedtuple's __new__


_FLOAT64 = np.dtype(np.float64)


def _operands(config: RewardConfig, arrays: bool) -> tuple[np.ndarray | float, ...]:
    """:func:`_operands_of`, kept for the last ``config`` object (frozen): every step of an
    episode asks for the same one, and this spares hashing it."""
    recent_config, recent_arrays, operands = _recent_operands[0]  # one tuple: thread-safe
    if recent_config is config and recent_arrays is arrays:
        return operands
    operands = _operands_of(config, arrays)
    _recent_operands[0] = (config, arrays, operands)
    return operands


@lru_cache(maxsize=64)
def _operands_of(config: RewardConfig, arrays: bool) -> tuple[np.ndarray | float, ...]:
    """The constants of :func:`reward_terms`: ``0``, the success reward, the collision penalty,
    the discomfort distance (m) and the paper formula's ``-0.1`` and ``0.5``.

    With ``arrays`` (for float64 batches) they are read-only 0-d arrays: the same values and
    result dtypes as the Python numbers there, without numpy converting a Python number on
    every call. Other batches get the Python numbers (they keep, e.g., float32 results).
    """
    values = (
        0.0,
        config.success_reward,
        config.collision_penalty,
        config.discomfort_dist,
        -0.1,
        0.5,
    )
    if not arrays:
        return values
    operands = tuple(np.array(value) for value in values)  # int stays int, as the number
    for operand in operands:
        operand.flags.writeable = False
    return operands


_recent_operands: list[tuple[RewardConfig | None, bool, tuple[np.ndarray | float, ...]]] = [
    (None, False, ())
]


def _quiet_batch(shape: tuple[int, ...], time_step: float, config: RewardConfig) -> RewardTerms:
    """:func:`quiet_terms` as new float64 arrays of ``shape``: what :func:`reward_terms` gives
    when nothing happens anywhere in the batch (the same bits: every quiet element's terms
    are the same numbers)."""
    recent_key, values = _recent_quiet[0]  # one tuple: thread-safe
    if recent_key is None or recent_key[0] is not config or recent_key[1] != time_step:
        terms = quiet_terms(time_step, config)
        assert terms is not None  # not scr
        values = tuple(float(term) for term in terms)
        _recent_quiet[0] = ((config, time_step), values)
    arrays = []
    for value in values:
        array = np.empty(shape)
        array.fill(value)
        arrays.append(array)
    return tuple.__new__(RewardTerms, arrays)


_recent_quiet: list[tuple[tuple[RewardConfig, float] | None, tuple[float, ...]]] = [(None, ())]


@lru_cache(maxsize=64)
def quiet_terms(time_step: float, config: RewardConfig) -> RewardTerms | None:
    """The terms of every quiet step (no collision, goal not reached, ``d_min >=
    discomfort_dist``): :func:`reward_terms` of one step without a neighbour.

    Args:
        time_step: step duration ``dt`` (s).
        config: the reward parameters.

    Returns:
        :class:`RewardTerms` of batch shape ``()`` (numpy float64 scalars), or ``None`` for the
        ``scr`` preset (its discomfort term reads the speed, which this does not know).
    """
    if config.preset == "scr":
        return None
    return _terms(np.array(np.inf), np.array(False), None, 1.0, time_step, config)
