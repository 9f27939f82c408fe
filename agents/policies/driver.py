"""One interface for every policy, a loader for trained runs, and a driver for parallel envs.

Every policy of this package (:class:`~crowdnav_pz.agents.policies.orca.ORCAPolicy`,
:class:`~crowdnav_pz.agents.policies.linear.LinearPolicy`,
:class:`~crowdnav_pz.agents.policies.cadrl.CADRLPolicy`) satisfies :class:`Policy`: it maps one
agent's observation in the env's layout (float32 ``(9 + 5 k,)``: own ``[px, py, vx, vy, r, gx, gy,
v_pref, theta]`` then ``[px, py, vx, vy, r]`` of every other agent; m, m/s, rad) to that agent's
action ``(2,)`` (a velocity ``(vx, vy)`` in m/s, or ``(v, rotation)`` for a unicycle robot), and a
batch ``(B, 9 + 5 k)`` to ``(B, 2)``.

* :func:`make_policy` builds one from a name of the registry (``"orca"``, ``"linear"``,
  :mod:`crowdnav_pz.agents.policies.registry`) or a trained run directory; :func:`load_policy` loads
  a run directory and refuses one whose world does not fit (another number of humans, other
  robot kinematics).
* :class:`PolicyDriver` drives any subset of a parallel env's agents with given policies, the
  agents that share one policy object through one ``act_batch`` call, so that one agent can be
  trained by an outside learner while the others run fixed policies (and, with
  :meth:`PolicyDriver.act_into`, the same agents of ``N`` worlds of a vector env at once)::

      driver = PolicyDriver({"human_0": orca, "human_1": orca}, env.possible_agents)
      observations, infos = env.reset(seed=0)
      while env.agents:
          actions = {**driver.actions(observations, live=env.agents), "robot_0": my_action}
          observations, rewards, terminations, truncations, infos = env.step(actions)

This module imports no torch: CADRL (and torch) is imported only when a run directory is
loaded.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import DTypeLike

from crowdnav_pz.agents.policies.registry import POLICIES, RegisteredNames
from crowdnav_pz.config import ROBOT, CrowdNavConfig
from crowdnav_pz.observation import observation_size

if TYPE_CHECKING:
    from crowdnav_pz.agents.policies.cadrl import CADRLPolicy

__all__ = [
    "POLICY_NAMES",
    "Policy",
    "PolicyDriver",
    "UnicycleAdapter",
    "load_policy",
    "make_policy",
]

POLICY_NAMES: Sequence[str] = RegisteredNames()
"""Policies :func:`make_policy` builds by name (besides a trained run directory): the names of
the registry (:data:`crowdnav_pz.agents.policies.registry.POLICIES`) as they are when read."""


@runtime_checkable
class Policy(Protocol):
    """What every agent's policy offers: single and batched decisions, and an episode reset.

    Observations are in the env's layout (see the module docstring), float32 ``(D,)`` with
    ``D = 9 + 5 k`` (``k`` other agents); actions are the agent's env action ``(2,)``:
    ``(vx, vy)`` in m/s for a holonomic agent, ``(v, rotation)`` (m/s, rad) for a unicycle.
    """

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The action ``(2,)`` for one observation ``(D,)``."""

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """The actions ``(B, 2)`` for ``B`` observations ``(B, D)``, row by row as :meth:`act`."""

    def reset(self) -> None:
        """Forget any per-episode memory; called before every episode."""


@dataclass(frozen=True)
class UnicycleAdapter:
    """Drives a unicycle robot with a velocity policy (ORCA, straight-to-goal).

    The inner policy's velocity ``(vx, vy)`` (m/s) becomes the unicycle action
    ``(speed, rotation)`` that holds it for the step: speed ``|v|`` (m/s) and rotation from the
    observed heading ``theta`` (index 8) to the velocity's direction, in ``[-pi, pi]`` (rad);
    a zero velocity gives ``(0, 0)``. This is how CADRL's imitation phase drives a unicycle
    robot with its ORCA demonstrator.
    """

    policy: Policy
    """The velocity policy."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The unicycle action float32 ``(2,)`` for one observation ``(9 + 5 k,)``."""
        observation = np.asarray(observation)
        if observation.ndim != 1:
            raise ValueError(
                f"act() takes one observation of shape (9 + 5k,), got {observation.shape}"
            )
        return self.act_batch(observation[None])[0]

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """Unicycle actions float32 ``(B, 2)`` for observations ``(B, 9 + 5 k)``."""
        observations = np.asarray(observations)
        velocity = np.asarray(self.policy.act_batch(observations), dtype=np.float64)
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        heading = np.arctan2(velocity[:, 1], velocity[:, 0])
        theta = observations[:, 8].astype(np.float64)
        turn = np.remainder(heading - theta + math.pi, math.tau) - math.pi  # in [-pi, pi)
        rotation = np.where(speed > 0.0, turn, 0.0)
        return np.stack([speed, rotation], axis=1).astype(np.float32)

    def reset(self) -> None:
        """Reset the inner policy."""
        self.policy.reset()


def load_policy(
    run_dir: str | os.PathLike[str],
    world: CrowdNavConfig | None = None,
    *,
    agent: str = ROBOT,
) -> CADRLPolicy:
    """The greedy CADRL policy of a trained run directory (``crowdnav-pz train --out DIR``).

    Args:
        run_dir: the run directory (``config.json`` and ``model.pt``).
        world: the world the policy will act in; None: the run's own world (no check).
        agent: the agent it will drive, ``robot_0`` (default) or a human (``human_<i>``):
            decides which kinematics it must have (the world's robot kinematics for the
            robot, holonomic for a human).

    Returns:
        The run's :class:`~crowdnav_pz.agents.policies.cadrl.CADRLPolicy` with the run's own
        settings (time step, discount, reward, lookahead model of the humans); it imports torch.

    Raises:
        ValueError: when the directory is not a finished run (the message names the file),
            or its world does not fit ``world``: another observation size ``9 + 5 (num_agents
            - 1)`` (another number of humans), other kinematics, or another time step (its
            lookahead steps at the run's ``dt``). The message names the run directory and
            both values. Other differences (speeds, radii, rewards) are accepted: the policy
            then scores with the run's own settings.
    """
    from crowdnav_pz.agents.training.rundir import load_run  # torch: only when a run is loaded

    config, policy = load_run(Path(run_dir))
    if world is None:
        return policy
    if not isinstance(world, CrowdNavConfig):
        raise ValueError(f"world must be a CrowdNavConfig or None, got {type(world).__name__}")
    trained = config.world
    trained_size = observation_size(trained.num_agents)
    size = observation_size(world.num_agents)
    kinematics = world.robot_kinematics if agent == ROBOT else "holonomic"
    if trained_size != size or trained.robot_kinematics != kinematics:
        raise ValueError(
            f"{run_dir}: the run's model does not fit this world: it was trained on "
            f"observations of size {trained_size} ({trained.num_humans} human(s), "
            f"{trained.robot_kinematics} robot), this world's {agent} has observations of size "
            f"{size} ({world.num_humans} human(s), {kinematics}); train a run in this world"
        )
    if trained.time_step != world.time_step:  # its lookahead would step at the wrong dt
        raise ValueError(
            f"{run_dir}: the run's model does not fit this world: it was trained with "
            f"time_step={trained.time_step} s, this world has time_step={world.time_step} s"
        )
    return policy


def make_policy(
    name_or_path: str | os.PathLike[str] | Policy,
    world: CrowdNavConfig | None = None,
    *,
    agent: str = ROBOT,
) -> Policy:
    """A policy for ``agent`` of ``world`` from a name, a run directory, or a policy object.

    Args:
        name_or_path: ``"orca"`` (:class:`~crowdnav_pz.agents.policies.orca.ORCAPolicy`, CrowdNav's
            parameters), ``"linear"`` (:class:`~crowdnav_pz.agents.policies.linear.LinearPolicy`,
            straight to the goal) or another name of :data:`POLICY_NAMES` (the registry,
            :mod:`crowdnav_pz.agents.policies.registry`), a trained run directory
            (:func:`load_policy`), or an object satisfying :class:`Policy` (returned as it is).
        world: the world (default: the paper's); its time step is ORCA's and the straight
            policy's, and a run directory must fit it.
        agent: the agent to drive (default ``robot_0``). A velocity policy (a registered
            name) driving a unicycle robot is wrapped in :class:`UnicycleAdapter`.

    Raises:
        ValueError: an unknown name (the message lists the accepted values), a run directory
            that does not fit the world, or an object that is not a :class:`Policy`.
    """
    world = CrowdNavConfig() if world is None else world
    if not isinstance(world, CrowdNavConfig):
        raise ValueError(f"world must be a CrowdNavConfig or None, got {type(world).__name__}")
    if not isinstance(name_or_path, str | os.PathLike):
        if not isinstance(name_or_path, Policy):
            raise ValueError(
                f"policy for {agent!r} is a {type(name_or_path).__name__}, which lacks "
                f"act/act_batch/reset; accepted: {_accepted()}"
            )
        return name_or_path
    unicycle = agent == ROBOT and world.robot_kinematics == "unicycle"
    if isinstance(name_or_path, str) and name_or_path in POLICIES:
        policy = POLICIES[name_or_path](world)
        return UnicycleAdapter(policy) if unicycle else policy
    if Path(name_or_path).is_dir():
        return load_policy(name_or_path, world, agent=agent)
    raise ValueError(
        f"policy {os.fspath(name_or_path)!r} for {agent!r} is unknown (neither a name nor a "
        f"directory); accepted: {_accepted()}"
    )


def _accepted() -> str:
    names = ", ".join(repr(name) for name in POLICY_NAMES)
    return f"{names}, a trained run directory (config.json, model.pt) or a Policy object"


def _needs_world_state(policy: object) -> bool:
    """True for CADRL whose lookahead predicts the others' ORCA replies (needs the full state).

    Without ``crowdnav_pz.agents.policies.cadrl`` imported no CADRL policy exists, so torch is never
    imported here.
    """
    cadrl = sys.modules.get("crowdnav_pz.agents.policies.cadrl")
    return (
        cadrl is not None and isinstance(policy, cadrl.CADRLPolicy) and policy.human_model == "orca"
    )


@dataclass(frozen=True)
class _Group:
    """The driven agents that share one policy object."""

    policy: Policy
    names: tuple[str, ...]
    """Their names, in the env's order."""
    index: np.ndarray
    """Their rows in the env's agent order (``env.possible_agents``), int ``(k,)``."""
    columns: slice | np.ndarray
    """The same rows as a slice when they are consecutive (a view, not a copy), else ``index``."""
    needs_world_state: bool
    """A CADRL policy with ``human_model="orca"`` (when the driver was built): decided agent
    by agent, with the full state."""


class PolicyDriver:
    """Actions for a subset of a parallel env's agents from fixed policies, batched.

    The one loop that drives non-learning agents: the Gymnasium views, the training and test
    episodes (:func:`~crowdnav_pz.agents.training.play.play_episode`), ``crowdnav-pz rollout``
    (:meth:`actions`, one parallel env), the native vector env and the batched evaluations
    (:meth:`act_into`, ``N`` worlds at once). Agents that share one policy object are decided
    by one ``act_batch`` call per step (all ORCA humans at once). A CADRL policy whose
    lookahead models the others by ORCA (``human_model="orca"``) needs the env's full state and
    decides agent by agent.

    Args:
        policies: agent name -> :class:`Policy`, for the agents to drive (any subset).
        agents: every agent of the env, ``env.possible_agents`` (robot first): the names
            accepted, and the row order of ``env.world_state``.
        checked: refuse a value that is not a :class:`Policy` (default); False takes any
            object with ``act_batch``, as :func:`~crowdnav_pz.agents.training.play.play_episode`
            takes its humans (:meth:`reset` then needs their ``reset``).

    Raises:
        ValueError: a name not among ``agents`` (the message names it and lists the env's
            agents), or a value that is not a :class:`Policy`.
    """

    def __init__(
        self, policies: Mapping[str, Policy], agents: Sequence[str], *, checked: bool = True
    ) -> None:
        if not isinstance(policies, Mapping):
            raise ValueError(
                f"policies must be a mapping from agent name to policy, got "
                f"{type(policies).__name__}"
            )
        self._possible = tuple(agents)
        index = {name: i for i, name in enumerate(self._possible)}
        accepted: set[int] = set()  # ids of the policy objects already checked
        for name, policy in policies.items():
            if name not in index:
                raise ValueError(
                    f"unknown agent {name!r}; the env's agents are {', '.join(self._possible)}"
                )
            if checked and id(policy) not in accepted:
                if not isinstance(policy, Policy):
                    raise ValueError(
                        f"policy for {name!r} is a {type(policy).__name__}, which lacks "
                        "act/act_batch/reset"
                    )
                accepted.add(id(policy))
        # the driven agents in the env's order, grouped by policy object
        self._driven = tuple(name for name in self._possible if name in policies)
        self._policies = {name: policies[name] for name in self._driven}
        self._index = {name: index[name] for name in self._driven}
        members: dict[int, tuple[Policy, list[str]]] = {}
        for name in self._driven:
            policy = self._policies[name]
            members.setdefault(id(policy), (policy, []))[1].append(name)
        self._groups = tuple(
            _group(policy, tuple(names), [index[name] for name in names])
            for policy, names in members.values()
        )
        # what :meth:`actions` reads every step, unpacked once
        self._steps = tuple((g.policy, g.names, g.needs_world_state) for g in self._groups)

    @property
    def agents(self) -> tuple[str, ...]:
        """The driven agents, in the env's order."""
        return self._driven

    @property
    def policies(self) -> dict[str, Policy]:
        """Agent name -> policy, for the driven agents (a copy)."""
        return dict(self._policies)

    @property
    def needs_world_state(self) -> bool:
        """Whether a driven policy needs the env's full state (CADRL, ``human_model="orca"``)."""
        return any(group.needs_world_state for group in self._groups)

    def reset(self) -> None:
        """Reset every distinct policy once (call at the start of an episode)."""
        for group in self._groups:
            group.policy.reset()

    def actions(
        self,
        observations: Mapping[str, np.ndarray],
        *,
        live: Collection[str] | None = None,
        world_state: np.ndarray | None = None,
        dtype: DTypeLike = np.float32,
    ) -> dict[str, np.ndarray]:
        """The actions ``(2,)`` of the driven agents that are live, by agent name.

        Args:
            observations: agent name -> observation ``(9 + 5 k,)``, as ``reset``/``step``
                return them (other agents' entries are ignored).
            live: the agents still acting (``env.agents``); default: every driven agent in
                ``observations``. After a step, ``observations`` still holds the agents that
                finished on it, so pass ``live=env.agents`` to skip them.
            world_state: the env's full state ``env.world_state`` ``(A, 9)``; needed only by
                a CADRL policy with ``human_model="orca"``.
            dtype: the actions' dtype (float32); None: as each policy returns them.

        Returns:
            A new dict, agent name -> action ``(2,)``, in the env's agent order.

        Raises:
            ValueError: a CADRL policy with ``human_model="orca"`` and no ``world_state``, or
                an ``act_batch`` reply of another shape than ``(agents, 2)``.
        """
        out: dict[str, np.ndarray] = {}
        for policy, names, needs_world_state in self._steps:
            if live is None:
                acting = [name for name in names if name in observations]
            else:
                acting = [name for name in names if name in live and name in observations]
            if not acting:
                continue
            if needs_world_state:
                if world_state is None:
                    raise ValueError(
                        f"the CADRL policy of {acting[0]!r} predicts the others by ORCA "
                        "(human_model='orca') and needs world_state=env.world_state"
                    )
                for name in acting:
                    out[name] = np.asarray(
                        policy.act(  # type: ignore[call-arg]
                            observations[name],
                            world_state=world_state,
                            agent_index=self._index[name],
                        ),
                        dtype=dtype,
                    )
                continue
            replies = _act_batch(policy, np.stack([observations[name] for name in acting]))
            if dtype is not None:
                replies = np.asarray(replies, dtype=dtype)
            out.update(zip(acting, replies, strict=True))
        return out

    def act_into(
        self, observations: np.ndarray, commands: np.ndarray, acting: np.ndarray | None = None
    ) -> None:
        """The driven agents' actions in ``N`` worlds at once, written into ``commands``.

        One ``act_batch`` call per policy object over all its agents of all worlds (the rows
        in world order, then agent order).

        Args:
            observations: every agent's observation in each world, ``(N, A, 9 + 5 k)``, the
                agents in the order of ``agents`` (a vector env's observations).
            commands: ``(N, A, 2)``, the worlds' actions: the driven agents' entries that act
                are written, the others left as they are.
            acting: ``(N, A)`` bool, the entries that act (a running world's walking agent);
                None: every driven agent of every world.

        Raises:
            ValueError: a CADRL policy with ``human_model="orca"`` (it needs each world's
                full state), or an ``act_batch`` reply of another shape.
        """
        for group in self._groups:
            if group.needs_world_state:
                raise ValueError(
                    f"the CADRL policy of {group.names[0]!r} predicts the others by ORCA "
                    "(human_model='orca') and needs each world's full state"
                )
            columns = group.columns
            if acting is None:
                worlds = len(observations)
                stacked = observations[:, columns].reshape(-1, observations.shape[-1])
                replies = _act_batch(group.policy, stacked)
                commands[:, columns] = replies.reshape(worlds, -1, 2)
                continue
            rows, which = np.nonzero(acting[:, columns])
            if len(rows):
                at = group.index[which]
                commands[rows, at] = _act_batch(group.policy, observations[rows, at])

    def __repr__(self) -> str:
        parts = ", ".join(f"{name}: {type(p).__name__}" for name, p in self._policies.items())
        return f"PolicyDriver({{{parts}}})"


def _group(policy: Policy, names: tuple[str, ...], rows: list[int]) -> _Group:
    """The :class:`_Group` of ``policy``'s agents ``names`` at ``rows`` (ascending)."""
    consecutive = rows == list(range(rows[0], rows[0] + len(rows)))
    index = np.array(rows, dtype=np.intp)
    return _Group(
        policy=policy,
        names=names,
        index=index,
        columns=slice(rows[0], rows[0] + len(rows)) if consecutive else index,
        needs_world_state=_needs_world_state(policy),
    )


def _act_batch(policy: Policy, observations: np.ndarray) -> np.ndarray:
    """``policy.act_batch(observations)`` ``(B, 2)``, checked for its shape."""
    replies = policy.act_batch(observations)
    if type(replies) is not np.ndarray:
        replies = np.asarray(replies)
    if replies.shape != (len(observations), 2):
        raise ValueError(
            f"{type(policy).__name__}.act_batch returned shape {replies.shape} for "
            f"{len(observations)} observation(s); expected ({len(observations)}, 2)"
        )
    return replies
