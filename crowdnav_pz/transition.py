"""A world's step, and one agent's step outcome for many hypothetical actions at once.

:func:`world_step` is the step of every agent of one world (the single env's ``step()``) or of
``N`` worlds at once (:class:`crowdnav_pz.vector.CrowdNavVectorEnv`): every pair of agents.
:func:`step_outcome` is what a planner such as CADRL looks ahead with: one agent's candidate
actions against the others' predicted motion. Both compose the same pure functions
(:func:`~crowdnav_pz.dynamics.step_velocity`,
:func:`~crowdnav_pz.geometry.closest_separation`, :func:`~crowdnav_pz.geometry.reached_goal`,
:func:`~crowdnav_pz.rewards.reward_terms`), so the lookahead sees exactly the env's physics and
reward. A planner that scores a batch of one shape every decision passes a :class:`StepWork`
(preallocated arrays) and gets the same bits without allocating.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from crowdnav_pz.dynamics import advance, holonomic_velocity, step_velocity
from crowdnav_pz.geometry import as_complex, closest_separation, reached_goal
from crowdnav_pz.observation import GOAL, POSITION, RADIUS, SELF_SIZE, THETA, V_PREF, VELOCITY
from crowdnav_pz.rewards import RewardConfig, RewardTerms, quiet_terms, reward_terms


class WorldStep(NamedTuple):
    """What one step does to every agent of a world (or of a batch of worlds, leading ``W``);
    ``A`` agents, robot first."""

    velocity: np.ndarray
    """Velocity held during the step (m/s), complex ``W + (A,)``."""
    theta: np.ndarray
    """Heading after the step (rad), ``W + (A,)``."""
    separation: np.ndarray
    """Closest separation of every pair during the step (m), ``W + (A, A)``; ``+inf`` on the
    diagonal (an agent is not its own neighbour)."""
    d_min: np.ndarray
    """Each agent's closest separation to any other (m), ``W + (A,)``."""
    position: np.ndarray
    """Position after the step (m), complex ``W + (A,)``."""
    reached_goal: np.ndarray
    """Whether each agent ends the step at its goal, bool ``W + (A,)``."""
    terms: RewardTerms
    """Each agent's unshaped reward terms, ``W + (A,)``."""


def pair_separation(
    position: np.ndarray, velocity: np.ndarray | complex, radius_sum: np.ndarray, time_step: float
) -> np.ndarray:
    """Closest separation of every pair of agents of a world during a step (m).

    Args:
        position: positions at the step's start (m), complex ``W + (A,)``.
        velocity: velocities during the step (m/s), complex ``W + (A,)``, or ``0j`` (at rest).
        radius_sum: ``r_i + r_j`` (m), ``(A, A)`` with ``-inf`` on the diagonal.
        time_step: ``dt`` (s); 0 gives the separation at the start.

    Returns:
        float64 ``W + (A, A)``: ``[..., i, j]`` is the separation of agents ``i`` and ``j``.
    """
    if position.ndim == 1:  # one world: [i, j] = x_i - x_j in one call
        relative = np.subtract.outer(position, position)
    else:
        relative = position[..., :, None] - position[..., None, :]
    if not isinstance(velocity, np.ndarray):
        moving = velocity
    elif velocity.ndim == 1:
        moving = np.subtract.outer(velocity, velocity)
    else:
        moving = velocity[..., :, None] - velocity[..., None, :]
    return closest_separation(relative, moving, radius_sum, time_step)


def start_state(
    starts: np.ndarray, goals: np.ndarray, radius: np.ndarray, v_pref: np.ndarray
) -> np.ndarray:
    """The full state of a world (or a batch ``W`` of worlds) at an episode's start: everyone
    at rest at its start, facing its goal.

    Args:
        starts: start positions (m), ``W + (A, 2)``.
        goals: goals (m), ``W + (A, 2)``.
        radius: radii (m), ``(A,)``.
        v_pref: speed limits (m/s), ``(A,)``.

    Returns:
        float64 ``W + (A, 9)`` in the layout of :mod:`crowdnav_pz.observation`.
    """
    state = np.empty((*np.shape(starts)[:-1], SELF_SIZE))
    state[..., POSITION] = starts
    state[..., VELOCITY] = 0.0
    state[..., RADIUS] = radius
    state[..., GOAL] = goals
    state[..., V_PREF] = v_pref
    heading = goals - starts
    state[..., THETA] = np.arctan2(heading[..., 1], heading[..., 0])
    return state


def row_min(values: np.ndarray) -> np.ndarray:
    """``values.min(axis=-1)`` for a last axis of at least one element: the same numbers, by
    elementwise ``np.minimum`` over a short axis (a reduction over a few elements per row
    costs more than the elementwise calls)."""
    count = values.shape[-1]
    if count > _SHORT_AXIS:
        return values.min(axis=-1)
    result = values[..., 0]
    for k in range(1, count):
        result = np.minimum(result, values[..., k])
    return result if count > 1 else result.copy()


_SHORT_AXIS = 8
"""Longest last axis that :func:`row_min` walks element by element."""


def world_step(
    position: np.ndarray,
    goal: np.ndarray,
    theta: np.ndarray,
    command: np.ndarray,
    *,
    radius: np.ndarray,
    radius_sum: np.ndarray,
    v_pref: np.ndarray,
    robot_kinematics: str,
    time_step: float,
    reward: RewardConfig,
) -> WorldStep:
    """One step of every agent of a world, or of a batch ``W`` of worlds of one configuration.

    Humans move holonomically; agent 0, the robot, per ``robot_kinematics``. Every command is
    held for the whole step; separations are exact over it
    (:func:`~crowdnav_pz.geometry.closest_separation`). Nothing is written in place.

    Args:
        position: positions at the step's start (m), complex ``W + (A,)``.
        goal: goals (m), complex ``W + (A,)``.
        theta: headings before the step (rad), ``W + (A,)``.
        command: actions, float64 ``W + (A, 2)``: ``(vx, vy)`` (m/s), or the robot's
            ``(v, rotation)`` (m/s, rad) when it is a unicycle; finite.
        radius: radii (m), ``(A,)``.
        radius_sum: ``r_i + r_j`` (m), ``(A, A)``, ``-inf`` on the diagonal.
        v_pref: speed limits (m/s), ``(A,)``.
        robot_kinematics: ``holonomic`` or ``unicycle``.
        time_step: ``dt`` (s).
        reward: the reward parameters.

    Returns:
        :class:`WorldStep` with arrays of batch shape ``W``.
    """
    velocity, new_theta = holonomic_velocity(command, theta, v_pref)
    if robot_kinematics != "holonomic":
        robot_velocity, robot_theta = step_velocity(
            command[..., 0, :], theta[..., 0], v_pref[0], robot_kinematics
        )
        velocity[..., 0, :] = robot_velocity
        new_theta[..., 0] = robot_theta
    moving = as_complex(velocity)
    separation = pair_separation(position, moving, radius_sum, time_step)
    d_min = row_min(separation)
    new_position = advance(position, moving, time_step)
    arrived = reached_goal(new_position, goal, radius)
    speed = np.abs(moving) if reward.preset == "scr" else None
    terms = reward_terms(d_min, arrived, speed, v_pref, time_step, reward)
    # without namedtuple's __new__ (a keyword-handling call)
    return tuple.__new__(
        WorldStep, (moving, new_theta, separation, d_min, new_position, arrived, terms)
    )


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
    quiet: RewardTerms | None = None
    """When every step of the batch is quiet (no collision, goal not reached, ``d_min >=
    discomfort_dist``; not detected for the ``scr`` preset): the terms they all have, of
    shape ``()`` (:func:`~crowdnav_pz.rewards.quiet_terms`), and no step ends the episode.
    Else ``None``."""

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


class StepWork:
    """Preallocated arrays for :func:`step_outcome` on a batch of shape ``S`` against ``H``
    others; the outcome's arrays are these, overwritten by the next call that is given them.

    Args:
        batch: ``S`` (e.g. 81 candidate actions), an int or a shape.
        others: ``H``, the number of other agents.
    """

    __slots__ = (
        "_filled",
        "_quiet",
        "arrived",
        "batch",
        "d_min",
        "goal_distance",
        "others",
        "position",
        "relative_velocity",
        "scratch",
        "separation",
        "to_goal",
    )

    def __init__(self, batch: int | tuple[int, ...], others: int) -> None:
        shape = (batch,) if isinstance(batch, int) else tuple(batch)
        pair = (*shape, others)
        self.batch = shape
        self.others = others
        self.relative_velocity: np.ndarray | None = np.empty(pair, dtype=np.complex128)
        """The others' velocities relative to each candidate's (m/s), ``S + (H,)``."""
        self.scratch: np.ndarray | None = np.empty(pair, dtype=np.complex128)
        """Intermediate values of the closest approach, complex ``S + (H,)``."""
        self.separation: np.ndarray | None = np.empty(pair)
        """Closest separation to each other agent during the step (m), ``S + (H,)``."""
        self.d_min: np.ndarray | None = np.empty(shape)
        """Closest separation to any of them (m), ``S`` (used when ``H > 1``)."""
        self.position: np.ndarray | None = np.empty(shape, dtype=np.complex128)
        """Position after the step (m), complex ``S``."""
        self.to_goal: np.ndarray | None = np.empty(shape, dtype=np.complex128)
        """``goal - position`` after the step (m), complex ``S``."""
        self.goal_distance: np.ndarray | None = np.empty(shape)
        """``|goal - position|`` after the step (m), ``S``."""
        self.arrived: np.ndarray | None = np.empty(shape, dtype=bool)
        """Whether the step ends at the goal, bool ``S``."""
        self._quiet: tuple[RewardConfig | None, float, RewardTerms | None] = (None, 0.0, None)
        self._filled: tuple[RewardTerms | None, RewardTerms | None] = (None, None)

    @classmethod
    def unbuffered(cls) -> StepWork:
        """A workspace without arrays: every result is a new array."""
        work = cls.__new__(cls)
        for name in cls.__slots__:
            setattr(work, name, None)
        work._quiet = (None, 0.0, None)
        work._filled = (None, None)
        return work

    def quiet_terms(self, time_step: float, reward: RewardConfig) -> RewardTerms | None:
        """:func:`~crowdnav_pz.rewards.quiet_terms`, kept for the next call with the same
        ``reward`` object (frozen) and ``time_step`` (no hashing of the config)."""
        kept_reward, kept_time_step, quiet = self._quiet  # one tuple: safe across threads
        if kept_reward is not reward or kept_time_step != time_step:
            quiet = quiet_terms(time_step, reward)
            self._quiet = (reward, time_step, quiet)
        return quiet

    def filled(self, quiet: RewardTerms, shape: tuple[int, ...]) -> RewardTerms:
        """``quiet`` (terms of shape ``()``) filled into arrays of ``shape``: new ones without
        arrays, else read-only ones kept for the next call with the same ``quiet`` object."""
        if self.batch is None:
            return RewardTerms(*(np.full(shape, term) for term in quiet))
        source, filled = self._filled
        if source is not quiet or filled is None:
            filled = RewardTerms(*(np.full(shape, term) for term in quiet))
            for term in filled:
                term.flags.writeable = False
            self._filled = (quiet, filled)
        return filled


_UNBUFFERED = StepWork.unbuffered()
_min = np.minimum.reduce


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
    work: StepWork | None = None,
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
        work: optional :class:`StepWork` for this ``S`` and ``H``; the outcome's arrays are
            then its arrays (read them before the next call with it). The same bits either way.

    Returns:
        :class:`StepOutcome` with arrays of batch shape ``S``.
    """
    buffers = _UNBUFFERED if work is None else work
    moving = as_complex(velocity)
    here = as_complex(position)
    separation = closest_separation(
        as_complex(others_position) - (here[..., None] if here.ndim else here),
        np.subtract(as_complex(others_velocity), moving[..., None], out=buffers.relative_velocity),
        radius + np.asarray(others_radius),
        time_step,
        out=buffers.separation,
        scratch=buffers.scratch,
    )
    if separation.shape[-1] == 1:
        d_min = separation[..., 0]
    else:
        d_min = _min(separation, axis=-1, out=buffers.d_min)
    new_position = advance(here, moving, time_step, out=buffers.position)
    arrived = reached_goal(
        new_position,
        goal,
        radius,
        out=buffers.arrived,
        distance=buffers.goal_distance,
        scratch=buffers.to_goal,
    )
    quiet = buffers.quiet_terms(time_step, reward)
    if (
        quiet is not None
        and d_min.size
        and not np.count_nonzero(arrived)
        and _min(d_min, axis=None) >= reward.discomfort_dist
    ):
        terms = buffers.filled(quiet, d_min.shape)
    else:
        speed = np.abs(moving) if reward.preset == "scr" else None
        terms = reward_terms(d_min, arrived, speed, v_pref, time_step, reward)
        quiet = None
    # tuple.__new__: the namedtuple without its Python-level __new__ (a planner's every call)
    return tuple.__new__(StepOutcome, (new_position, d_min, arrived, terms, quiet))
