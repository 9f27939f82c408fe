"""The rules of an episode, shared by the single env and the vector env.

:class:`~crowdnav_pz.crowdnav_v0.CrowdNavEnv` (one world, agents by name) and
:class:`~crowdnav_pz.vector.CrowdNavVectorEnv` (``N`` worlds as arrays) both call this module
for everything around the step itself (:func:`crowdnav_pz.transition.world_step`):

* the configuration from keyword arguments (:func:`build_config`);
* who is in a world and what each agent is (:class:`AgentTable`: names, index, radii, speed
  limits, action form) and the spaces (:func:`observation_space`, :func:`action_spaces`,
  :func:`state_space`);
* the world's arrays and one step of them (:class:`WorldArrays`, :func:`step_world`);
* actions: checks, their error messages and taming (:func:`commands_from_mapping` for the
  single env's dict, :func:`commands_from_array` for the vector env's array,
  :func:`tame_commands` for both);
* the robot's outcome and how an episode ends for each agent (:data:`OUTCOMES`,
  :func:`outcome_conditions`, :func:`robot_outcome`, :func:`outcome_codes`,
  :func:`terminates`, :func:`agent_end`, :func:`may_end`).

A new outcome, an obstacle or a new kind of agent is added here once; both envs follow. The
rules are written so that one function serves a single world (Python bools and floats, the
single env's hot path) and a batch (numpy arrays, the vector env) alike.
"""

from __future__ import annotations

import dataclasses
import reprlib
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from crowdnav_pz.config import MAX_STEPS, CrowdNavConfig
from crowdnav_pz.geometry import as_complex
from crowdnav_pz.numbers import check_int
from crowdnav_pz.observation import GOAL, POSITION, SELF_SIZE, THETA, VELOCITY
from crowdnav_pz.transition import WorldStep, pair_separation, row_min, world_step

OUTCOMES: tuple[str, ...] = ("success", "collision", "timeout")
"""The robot's episode outcomes, as reported in ``infos[agent]["outcome"]`` (the vector env
reports the index into this tuple, -1 while the episode goes on)."""
OUTCOME_PRIORITY: tuple[str, ...] = ("collision", "success", "timeout")
"""The order in which the outcomes are tested (:func:`outcome_conditions` gives one condition
each, in this order): a collision on the step that reaches the goal is a collision."""
TERMINATING_OUTCOMES: tuple[str, ...] = ("success", "collision")
"""Outcomes that terminate the episode (an absorbing final state); the others truncate it."""
REWARD_TERMS: tuple[str, ...] = ("goal", "collision", "discomfort")
"""The reward's terms, in the order of :class:`crowdnav_pz.rewards.RewardTerms`."""
HUGE = 1e6
"""Commands beyond this (m/s) are tamed before clipping (:func:`tame_commands`)."""

_PRIORITY_CODES = tuple(OUTCOMES.index(name) for name in OUTCOME_PRIORITY)
"""The codes of :data:`OUTCOME_PRIORITY`, in its order."""
_TERMINATES = np.array([name in TERMINATING_OUTCOMES for name in OUTCOMES] + [False])
"""Whether outcome code ``k`` terminates; ``[-1]`` (no outcome yet) is False."""
_PLAIN_PAIRS = (tuple, list)
_REALS = {float, int} | {np.dtype(code).type for code in "efdgbhilqBHILQ"}
"""Types the fast path of :func:`commands_from_mapping` takes as a coordinate: Python's and
numpy's floats and integers (``bool`` is not one)."""


def build_config(
    config: CrowdNavConfig | None, max_cycles: int | None, overrides: dict[str, Any]
) -> CrowdNavConfig:
    """The world's configuration from an env's arguments: ``config`` (default: the paper's
    world) with ``overrides`` (field name -> value) and ``max_cycles`` (steps, which sets
    ``time_limit = max_cycles * time_step``).

    Raises:
        ValueError: a ``config`` of another type, an unknown override, a bad ``max_cycles`` or
            any field out of its range (naming it).
    """
    base = CrowdNavConfig() if config is None else config
    if not isinstance(base, CrowdNavConfig):
        raise ValueError(f"config must be a CrowdNavConfig, got {type(base).__name__}")
    unknown = sorted(set(overrides) - set(CrowdNavConfig.field_names()))
    if unknown:
        raise ValueError(
            f"unknown argument(s) {', '.join(unknown)}; accepted: "
            f"{', '.join(CrowdNavConfig.field_names())}, max_cycles, render_mode"
        )
    if max_cycles is not None:
        check_int("max_cycles", max_cycles, 1, MAX_STEPS, unit="steps")
        step = overrides.get("time_step", base.time_step)
        if isinstance(step, int | float) and not isinstance(step, bool):  # else refused below
            overrides = {**overrides, "time_limit": max_cycles * step}
    return dataclasses.replace(base, **overrides) if overrides else base


# ---------------------------------------------------------------------- agents and spaces
@dataclasses.dataclass(frozen=True, eq=False)
class AgentTable:
    """Who is in a world and what each agent is, robot first (``A = 1 + num_humans``).

    Build it with :meth:`from_config`; every per-agent array is in the order of ``names``.
    """

    names: tuple[str, ...]
    """``robot_0``, ``human_0`` .. ``human_{n-1}``."""
    index: dict[str, int]
    """Name -> position in ``names``."""
    radius: np.ndarray
    """Disc radii (m), float64 ``(A,)``."""
    v_pref: np.ndarray
    """Preferred (and largest) speeds (m/s), float64 ``(A,)``."""
    radius_sum: np.ndarray
    """``r_i + r_j`` (m), ``(A, A)``, ``-inf`` on the diagonal (no one is its own neighbour)."""
    unicycle: np.ndarray
    """Whether each agent commands ``(v, rotation)`` instead of ``(vx, vy)``, bool ``(A,)``."""

    @classmethod
    def from_config(cls, config: CrowdNavConfig) -> AgentTable:
        """The agents of ``config``'s world: the robot (its radius, speed and kinematics),
        then the humans (holonomic)."""
        count = config.num_agents
        radius = np.full(count, config.human_radius)
        radius[0] = config.robot_radius
        v_pref = np.full(count, config.human_v_pref)
        v_pref[0] = config.robot_v_pref
        radius_sum = radius[:, None] + radius[None, :]
        np.fill_diagonal(radius_sum, -np.inf)  # an agent is not its own neighbour
        unicycle = np.zeros(count, dtype=bool)
        unicycle[0] = config.robot_kinematics == "unicycle"
        names = tuple(config.agent_names)
        index = {name: i for i, name in enumerate(names)}
        return cls(names, index, radius, v_pref, radius_sum, unicycle)

    def __len__(self) -> int:
        return len(self.names)

    def agent_index(self, agent: str) -> int:
        """The position of ``agent`` in :attr:`names`.

        Raises:
            ValueError: naming ``agent`` and the agents there are.
        """
        try:
            return self.index[agent]
        except (KeyError, TypeError):
            raise ValueError(
                f"unknown agent {agent!r}; agents are {', '.join(self.names)}"
            ) from None

    def action_form(self, index: int) -> str:
        """How agent ``index``'s action reads, for error messages."""
        if self.unicycle[index]:
            return "(v, rotation) with v in m/s and rotation in rad"
        return "(vx, vy) in m/s"


def observation_space(config: CrowdNavConfig) -> gymnasium.spaces.Box:
    """Every agent's observation space: float32 ``(9 + 5 num_humans,)`` with the bounds of the
    single env's table (``position_bound``, ``max_v_pref``, the largest radius, ``+-pi``)."""
    bound = config.position_bound
    speed = config.max_v_pref
    radius = max(config.robot_radius, config.human_radius)
    own_low = [-bound, -bound, -speed, -speed, 0.0, -bound, -bound, 0.0, -np.pi]
    own_high = [bound, bound, speed, speed, radius, bound, bound, speed, np.pi]
    other_low = [-bound, -bound, -speed, -speed, 0.0]
    other_high = [bound, bound, speed, speed, radius]
    others = config.num_agents - 1
    low = np.array(own_low + other_low * others, dtype=np.float32)
    high = np.array(own_high + other_high * others, dtype=np.float32)
    return gymnasium.spaces.Box(low, high, dtype=np.float32)


def action_spaces(config: CrowdNavConfig) -> dict[str, gymnasium.spaces.Box]:
    """Each agent's action space by name: ``Box(-v_pref, v_pref, (2,))`` for a holonomic
    agent (one object for all agents of the same ``v_pref``), ``Box([-v_pref, -pi], [v_pref,
    pi])`` for a unicycle robot."""
    holonomic = {
        v_pref: _holonomic_action_space(v_pref)
        for v_pref in {config.robot_v_pref, config.human_v_pref}
    }
    names = config.agent_names
    spaces = {name: holonomic[config.human_v_pref] for name in names[1:]}
    spaces[names[0]] = (
        holonomic[config.robot_v_pref]
        if config.robot_kinematics == "holonomic"
        else _unicycle_action_space(config.robot_v_pref)
    )
    return spaces


def state_space(observation: gymnasium.spaces.Box, num_agents: int) -> gymnasium.spaces.Box:
    """The world's state space: every agent's full state (the own part of ``observation``),
    robot first, float32 ``(9 num_agents,)``."""
    return gymnasium.spaces.Box(
        np.tile(observation.low[:SELF_SIZE], num_agents),
        np.tile(observation.high[:SELF_SIZE], num_agents),
        dtype=np.float32,
    )


def _holonomic_action_space(v_pref: float) -> gymnasium.spaces.Box:
    return gymnasium.spaces.Box(-v_pref, v_pref, shape=(2,), dtype=np.float32)


def _unicycle_action_space(v_pref: float) -> gymnasium.spaces.Box:
    return gymnasium.spaces.Box(
        np.array([-v_pref, -np.pi], dtype=np.float32),
        np.array([v_pref, np.pi], dtype=np.float32),
        dtype=np.float32,
    )


# ---------------------------------------------------------------------- the world's arrays
class WorldArrays:
    """The full state of one world, ``(A, 9)``, or of a batch, ``W + (A, 9)`` (float64, zeros
    until reset), with complex views ``x + 1j y`` into it.

    Args:
        shape: ``(A,)`` or ``W + (A,)``.
    """

    __slots__ = ("full", "goal", "position", "velocity")

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.full = np.zeros((*shape, SELF_SIZE))
        """Every agent's ``[px, py, vx, vy, r, gx, gy, v_pref, theta]``, ``shape + (9,)``."""
        self.position = as_complex(self.full[..., POSITION])
        """Positions (m), complex ``shape``, a view."""
        self.velocity = as_complex(self.full[..., VELOCITY])
        """Velocities held during the last step (m/s), complex ``shape``, a view."""
        self.goal = as_complex(self.full[..., GOAL])
        """Goals (m), complex ``shape``, a view."""


def step_world(
    world: WorldArrays, command: np.ndarray, agents: AgentTable, config: CrowdNavConfig
) -> WorldStep:
    """Advance ``world`` in place by one step of ``config.time_step`` with ``command``
    (float64 ``W + (A, 2)``, finite: :func:`commands_from_mapping` or
    :func:`commands_from_array`); returns the step's :class:`~crowdnav_pz.transition.WorldStep`
    (separations, ``d_min``, arrivals, reward terms)."""
    step = world_step(
        world.position,
        world.goal,
        world.full[..., THETA],
        command,
        radius=agents.radius,
        radius_sum=agents.radius_sum,
        v_pref=agents.v_pref,
        robot_kinematics=config.robot_kinematics,
        time_step=config.time_step,
        reward=config.reward,
    )
    world.position[...] = step.position
    world.velocity[...] = step.velocity
    world.full[..., THETA] = step.theta
    return step


def rest_d_min(position: np.ndarray, agents: AgentTable) -> np.ndarray:
    """Each agent's separation to its nearest neighbour at rest (m), ``W + (A,)`` for
    positions complex ``W + (A,)``: the ``d_min`` a reset reports."""
    return row_min(pair_separation(position, 0j, agents.radius_sum, 0.0))


# ---------------------------------------------------------------------- actions
def commands_from_mapping(
    actions: Mapping[str, Any], live: list[str], agents: AgentTable
) -> np.ndarray:
    """The single env's actions (agent name -> ``(2,)`` action) as float64 commands
    ``(A, 2)``; agents not in ``live`` get 0 (they stand still), huge values are tamed.

    Raises:
        ValueError: naming the first bad agent or action; nothing is changed.
    """
    if not isinstance(actions, Mapping):
        raise ValueError(
            f"actions must be a dict from agent name to a (2,) action, got {type(actions)}"
        )
    try:
        values = [actions[name] for name in live]
        # fast path: arrays of real numbers (not complex, bool, text), finite and not huge
        # (NaN fails every comparison); anything else is checked one by one
        ok = all(
            v.dtype.kind in "fiu"
            if type(v) is np.ndarray
            else type(v) in _PLAIN_PAIRS and len(v) == 2 and {type(v[0]), type(v[1])} <= _REALS
            for v in values
        )
        if ok:
            stacked = np.asarray(values, dtype=np.float64)
            ok = stacked.shape == (len(live), 2) and all(
                -HUGE < value < HUGE for value in stacked.reshape(-1).tolist()
            )
    except (KeyError, TypeError, ValueError, OverflowError):
        ok = False
    index = agents.index
    if not ok or len(actions) != len(live):
        _check_mapping(actions, live, agents)  # raises on anything it cannot accept
        stacked = tame_commands(
            np.asarray([actions[name] for name in live], dtype=np.float64),
            agents.unicycle[[index[name] for name in live]],
        )
    if len(live) == len(agents.names):
        return stacked
    command = np.zeros((len(agents.names), 2))
    command[[index[name] for name in live]] = stacked
    return command


def _check_mapping(actions: Mapping[str, Any], live: list[str], agents: AgentTable) -> None:
    """Raise a ValueError naming the first bad agent or action (the slow path)."""
    for name in actions:
        agents.agent_index(name)  # unknown names; finished agents' actions are ignored
    for name in live:
        if name not in actions:
            raise ValueError(
                f"no action for live agent {name!r}; every agent in env.agents must act"
            )
        form = agents.action_form(agents.index[name])
        action = actions[name]
        parts = action if isinstance(action, list | tuple) else ()
        try:
            if len(parts) == 2 and {type(part) for part in parts} <= _REALS:
                value = np.array([float(part) for part in parts])  # Python ints of any size
                real = True
            else:
                value = np.asarray(action)
                real = value.dtype.kind in "fiu" and not any(
                    isinstance(part, bool | np.bool_)
                    for part in parts  # bool became 1.0
                )
                value = value.astype(np.float64) if real else value
        except (TypeError, ValueError, OverflowError):
            real = False
        if not real:
            raise ValueError(
                f"action for {name!r} is {reprlib.repr(actions[name])}; expected a finite "
                f"{form} of real numbers"
            ) from None
        if value.shape != (2,):
            raise ValueError(f"action for {name!r} has shape {value.shape}; expected (2,): {form}")
        if not np.isfinite(value).all():
            raise ValueError(
                f"action for {name!r} is {value.tolist()}; expected finite values: {form}"
            )


def commands_from_array(actions: Any, live: np.ndarray, agents: AgentTable) -> np.ndarray:
    """The vector env's actions, any real array ``(N, A, 2)``, as float64 commands; agents
    that are not ``live`` (bool ``(N, A)``) get 0 (their actions are ignored, NaN included),
    huge values are tamed.

    Raises:
        ValueError: another shape, a non-real dtype, or a non-finite value for a live agent
            (naming the world and the agent).
    """
    shape = (*live.shape, 2)
    try:
        array = np.asarray(actions)
    except (TypeError, ValueError):
        array = None
    if array is None or array.dtype.kind not in "fiu":
        kind = "unknown" if array is None else str(array.dtype)
        raise ValueError(
            f"actions must be a real array of shape {shape} (worlds, agents, 2), got dtype {kind}"
        )
    if array.shape != shape:
        raise ValueError(
            f"actions have shape {array.shape}; expected {shape} (worlds, agents, 2): "
            "every agent's (vx, vy) in m/s, or the unicycle robot's (v, rotation)"
        )
    command = np.where(live[..., None], array.astype(np.float64), 0.0)
    if np.less(np.abs(command), HUGE).all():  # finite and not huge (NaN fails it too)
        return command
    largest = np.abs(command).max(axis=-1)
    if not np.isfinite(largest).all():
        world, agent = np.argwhere(~np.isfinite(largest))[0]
        raise ValueError(
            f"action of {agents.names[agent]!r} in world {world} is "
            f"{array[world, agent].tolist()}; expected finite values for every live agent"
        )
    return tame_commands(command, agents.unicycle)


def tame_commands(command: np.ndarray, unicycle: np.ndarray) -> np.ndarray:
    """Finite but huge commands brought to a size whose clipping cannot overflow.

    A holonomic velocity beyond :data:`HUGE` is scaled down along its direction (which
    clipping keeps anyway); a unicycle command is clipped per component to ``+-HUGE`` (which
    clipping does anyway). Other commands are returned as they are.

    Args:
        command: finite float64 ``W + (A, 2)``.
        unicycle: which rows are unicycle commands, bool ``(A,)``.

    Returns:
        float64 ``W + (A, 2)``, a new array.
    """
    largest = np.abs(command).max(axis=-1)
    huge = largest > HUGE
    scale = np.where(huge & ~unicycle, HUGE / np.where(huge, largest, 1.0), 1.0)
    clipped = np.where(unicycle[:, None], np.clip(command, -HUGE, HUGE), command)
    return np.where(huge[..., None], clipped * scale[..., None], clipped)


# ---------------------------------------------------------------------- outcomes and ends
def outcome_conditions(
    robot_d_min: Any, robot_arrived: Any, steps: Any, max_steps: int
) -> tuple[Any, ...]:
    """The condition of each outcome of :data:`OUTCOME_PRIORITY`, in that order, after a step.

    Args:
        robot_d_min: the robot's closest separation during the step (m), a float or ``(N,)``.
        robot_arrived: whether it ends the step at its goal, a bool or bool ``(N,)``.
        steps: steps taken in the episode, this one included, an int or ``(N,)``.
        max_steps: the episode's length before truncation.

    Returns:
        ``(collided, arrived, timed_out)``: bools, or bool arrays ``(N,)``.
    """
    return (robot_d_min < 0.0, robot_arrived, steps >= max_steps)


def robot_outcome(conditions: tuple[bool, ...]) -> str | None:
    """The robot's outcome in one world: the first of :data:`OUTCOME_PRIORITY` whose
    condition holds (:func:`outcome_conditions`), or None while the episode goes on."""
    return OUTCOME_PRIORITY[conditions.index(True)] if True in conditions else None


def outcome_codes(conditions: tuple[np.ndarray, ...]) -> np.ndarray:
    """:func:`robot_outcome` over ``N`` worlds: the index into :data:`OUTCOMES`, -1 while the
    episode goes on, int8 ``(N,)``."""
    code: Any = -1
    for index, met in zip(_PRIORITY_CODES[::-1], conditions[::-1], strict=True):
        code = np.where(met, index, code)  # the first condition that holds decides
    return code.astype(np.int8)


def terminates(outcome: str | None) -> bool:
    """Whether ``outcome`` terminates the episode (:data:`TERMINATING_OUTCOMES`); False for
    a truncation (``timeout``) and for None."""
    return outcome in TERMINATING_OUTCOMES


def codes_terminate(codes: np.ndarray) -> np.ndarray:
    """:func:`terminates` for outcome codes (:func:`outcome_codes`), bool of their shape."""
    return _TERMINATES[codes]


def may_end(episode_over: bool, arrived: list[bool]) -> bool:
    """Whether :func:`agent_end` can set any flag of a world's step: only if the episode is
    over or someone reached a goal (``arrived``, one bool per agent); else every agent's
    ``(parked, terminated, truncated)`` is all false (the single env's common step)."""
    return episode_over or True in arrived


def agent_end(
    episode_over: Any, terminated_all: Any, arrived: Any, d_min: Any
) -> tuple[Any, Any, Any]:
    """How the step ends an acting agent's episode (bools, or broadcast bool arrays alike).

    Args:
        episode_over: the robot's episode ended on this step (any outcome).
        terminated_all: it ended with a terminating outcome (:func:`terminates`).
        arrived: the agent ends the step at its goal.
        d_min: its closest separation during the step (m).

    Returns:
        ``(parked, terminated, truncated)``: ``parked``, the agent reaches its goal without
        colliding (it then stops there and stays as a standing disc); ``terminated =
        terminated_all or parked``; ``truncated = episode_over and not terminated``.
    """
    parked = arrived & (d_min >= 0.0)
    terminated = terminated_all | parked
    return parked, terminated, episode_over > terminated  # True > False: over, not terminated
