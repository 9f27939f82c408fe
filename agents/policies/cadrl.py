"""CADRL: a value network over the rotated joint state, and a one-step lookahead policy.

Chen, Liu, Everett and How, "Decentralized non-communicating multiagent collision avoidance
with deep reinforcement learning" (2017), as packaged by CrowdNav and used by the paper:

* the joint state of the robot and one human, ``[px, py, vx, vy, r, gx, gy, v_pref, theta,
  px1, py1, vx1, vy1, r1]`` (exactly a 2-agent observation of this env), is turned into the
  agent-centric *rotated* state ``[dg, v_pref, theta, radius, vx, vy, px1, py1, vx1, vy1,
  radius1, da, radius_sum]`` (13 values; x along the direction to the goal, the human's
  position relative to the robot; theta relative to that direction for a unicycle, 0 for a
  holonomic robot, as CrowdNav);
* a value network scores the rotated states with each human, aggregated over the humans
  (:class:`crowdnav_pz.agents.policies.networks.StateValueNetwork`; by default CADRL's MLP
  13 -> 150 -> 100 -> 100 -> 1 with ReLU, whose value with several humans is the minimum over
  humans of the pairwise value, Chen et al. 2017: :mod:`crowdnav_pz.agents.policies.mlp`);
* the policy takes ``argmax_a r(s, a) + gamma^(dt v_pref) V(s')`` over 81 actions, where
  ``s'`` moves the robot by ``a`` and the humans by a model (constant velocity by default, or
  their ORCA reply), and ``r`` is the env's own reward
  (:func:`crowdnav_pz.transition.step_outcome`).
  A step that ends the episode (collision, goal) scores its reward alone.

All 81 candidates are scored with one batched call of the env's pure functions and one
forward pass of the network.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from crowdnav_pz.agents.policies.mlp import (  # noqa: F401 - LAYERS, evaluate: the CADRL API
    LAYERS,
    MLPValueNetwork,
    evaluate,
    forward_into,
    hidden_buffers,
    pair_minimum,
    values_in_blocks,
)
from crowdnav_pz.agents.policies.networks import StateValueNetwork, network_values
from crowdnav_pz.agents.policies.rotation import (  # noqa: F401 - JOINT_SIZE, action_*: the CADRL API
    HUMAN_MODELS,
    JOINT_SIZE,
    ROTATED_SIZE,
    RotatedWork,
    action_headings,
    action_speeds,
    action_velocities,
    joint_states,
    rotate,
    rotated_state,
)
from crowdnav_pz.dynamics import advance
from crowdnav_pz.geometry import as_complex
from crowdnav_pz.observation import (
    GOAL,
    POSITION,
    PX,
    PY,
    RADIUS,
    SELF_SIZE,
    THETA,
    V_PREF,
    VELOCITY,
    build_observations,
    observation_index,
    split_observation,
)
from crowdnav_pz.rewards import RewardConfig
from crowdnav_pz.transition import StepWork, step_outcome

if TYPE_CHECKING:
    from crowdnav_pz.agents.policies.orca import ORCAPolicy

_min = np.minimum.reduce
ValueNetwork = MLPValueNetwork
"""CADRL's value network, under its first name
(:class:`crowdnav_pz.agents.policies.mlp.MLPValueNetwork`)."""


def observation_values(
    network: StateValueNetwork, observations: np.ndarray, *, unicycle: bool = False
) -> np.ndarray:
    """A value network's value of agents' observations ``(..., 9 + 5 H)`` as float64 ``(...)``.

    The states :meth:`CADRLPolicy.scores` gives the network: the rotated joint state with each
    of the ``H`` others (for CADRL's MLP, the minimum of the pairwise values: the worst one
    decides).
    """
    rotated = rotate(joint_states(np.asarray(observations)), unicycle=unicycle)
    return network_values(network, rotated)


def _lookahead_values(network: StateValueNetwork, work: _LookaheadWork) -> np.ndarray:
    """Values ``(actions,)`` of the rotated states in ``work``: the MLP through ``work``'s
    preallocated outputs, any other network in one forward pass."""
    if type(network) is MLPValueNetwork:
        forward_into(network, work.rotated_tensor, work.hidden)
        return pair_minimum(work.values, work.humans)
    states = work.rotated.out.reshape(work.actions, work.humans, ROTATED_SIZE)
    return network_values(network, states)


@dataclass
class _Actions:
    """The candidate velocities of one decision with what depends on them alone."""

    velocities: np.ndarray
    """Candidate velocities (m/s), float64 ``(81, 2)``."""
    moving: np.ndarray
    """The velocities as complex ``(81,)`` (a view)."""
    moving_column: np.ndarray
    """``moving[:, None]`` ``(81, 1)``."""
    discount: np.ndarray
    """``gamma^(dt v_pref)``, a read-only 0-d float64 array (the cheapest ufunc operand)."""
    key: tuple[float, float, float]
    """``(v_pref, time_step, gamma)`` these were computed for."""

    @classmethod
    def build(
        cls, velocities: np.ndarray, v_pref: float, time_step: float, gamma: float
    ) -> _Actions:
        moving = as_complex(velocities)
        discount = np.array(gamma ** (time_step * v_pref))  # CADRLPolicy.step_discount
        discount.flags.writeable = False
        return cls(velocities, moving, moving[:, None], discount, (v_pref, time_step, gamma))


class _LookaheadWork:
    """Preallocated arrays of one lookahead over ``actions`` candidates and ``humans`` others."""

    def __init__(self, actions: int, humans: int) -> None:
        self.actions = actions
        self.humans = humans
        self.step = StepWork(actions, humans)
        self.rotated = RotatedWork((actions, humans), (actions, 1))
        self.rotated_tensor = torch.from_numpy(self.rotated.out).view(-1, ROTATED_SIZE)
        """The rotated states as a ``(actions * humans, 13)`` tensor (shared memory)."""
        step = self.step
        self.position_column = step.position[:, None]
        """:attr:`StepWork.position` as ``(actions, 1)``."""
        self.to_goal_column = step.to_goal[:, None]
        self.goal_distance_column = step.goal_distance[:, None]
        self.hidden = hidden_buffers(actions * humans)
        """The MLP's layer outputs, the last one its pairwise values."""
        self.values = self.hidden[-1].numpy()
        """The MLP's pairwise values, float32 ``(actions * humans, 1)`` (shared memory)."""

    def __deepcopy__(self, memo: dict[int, object]) -> _LookaheadWork:
        # scratch space: a copy gets fresh buffers (a copied tensor would stop sharing memory
        # with the copied numpy array)
        return _LookaheadWork(self.actions, self.humans)

    def __reduce__(self) -> tuple[type, tuple[int, int]]:
        return (_LookaheadWork, (self.actions, self.humans))


def _next_observations(
    position: np.ndarray,
    velocities: np.ndarray,
    own: np.ndarray,
    theta: np.ndarray | None,
    others_next: np.ndarray,
) -> np.ndarray:
    """The agent's observations after each candidate, ``(N, 9 + 5 H)`` float64.

    Args:
        position: the agent's position after each candidate (m), complex ``(N,)``.
        velocities: the candidates (m/s), ``(N, 2)``.
        own: the agent's own state before the step ``(9,)``.
        theta: the heading after each candidate (rad), ``(N, 1)``; ``None`` keeps ``own[THETA]``.
        others_next: the others' observable states after the step ``(H, 5)``.
    """
    count = len(velocities)
    next_observations = np.empty((count, SELF_SIZE + others_next.size))
    next_observations[:, PX] = position.real
    next_observations[:, PY] = position.imag
    next_observations[:, VELOCITY] = velocities
    next_observations[:, RADIUS:SELF_SIZE] = own[RADIUS:SELF_SIZE]
    if theta is not None:
        next_observations[:, THETA] = np.broadcast_to(theta, (count, 1))[:, 0]
    next_observations[:, SELF_SIZE:] = others_next.reshape(-1)
    return next_observations


# ---------------------------------------------------------------------------- policy


@dataclass
class CADRLPolicy:
    """Greedy (or epsilon-greedy) one-step lookahead on a value network.

    The policy drives one holonomic or unicycle agent from its observation in the env's
    layout; the output is an env action (a velocity for holonomic, ``(v, rotation)`` for a
    unicycle).
    """

    network: StateValueNetwork = field(default_factory=MLPValueNetwork)
    """The value network (shared with a trainer, which updates it in place)."""
    time_step: float = 0.25
    """The env's ``dt`` (s)."""
    gamma: float = 0.9
    """Discount per second of travel at ``v_pref``: the step discount is ``gamma^(dt v_pref)``."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The env's reward parameters (the lookahead scores with the env's reward)."""
    kinematics: str = "holonomic"
    """The agent's kinematics: ``holonomic`` or ``unicycle``."""
    constrained: bool = False
    """Headings within +-pi/6 of the current one (the paper's variant) instead of all 16."""
    human_model: str = "constant_velocity"
    """How the others move in ``s'``: ``constant_velocity`` or ``orca`` (needs their goals)."""
    orca: ORCAPolicy | None = None
    """The ORCA model of the others for ``human_model="orca"`` (default parameters if None)."""
    lookahead_shaping: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None
    """Optional shaping of the action choice: ``(observation (D,), next observations (81, D),
    terminal (81,) bool) -> F (81,)``, added to each candidate's score (``shape_lookahead``)."""

    def __post_init__(self) -> None:
        if not (0.0 < self.gamma <= 1.0):
            raise ValueError(f"gamma={self.gamma!r} must be in (0, 1]")
        if not (0.0 < self.time_step < math.inf):
            raise ValueError(f"time_step={self.time_step!r} must be a finite number > 0 (s)")
        if self.kinematics not in ("holonomic", "unicycle"):
            raise ValueError(
                f"kinematics {self.kinematics!r} is unknown; accepted: holonomic, unicycle"
            )
        if self.human_model not in HUMAN_MODELS:
            raise ValueError(
                f"human_model {self.human_model!r} is unknown; accepted: {', '.join(HUMAN_MODELS)}"
            )
        if self.human_model == "orca" and self.orca is None:
            from crowdnav_pz.agents.policies.orca import ORCAPolicy

            self.orca = ORCAPolicy(time_step=self.time_step)
        self._velocities: dict[float, np.ndarray] = {}
        self.last_value = math.nan
        """The lookahead score of the last greedy action of :meth:`act` (NaN after a random
        exploratory one): what a recording shows as the chosen action's value."""

    def step_discount(self, v_pref: float) -> float:
        """``gamma^(dt v_pref)``: the discount of one step."""
        return self.gamma ** (self.time_step * v_pref)

    def candidate_velocities(self, own: np.ndarray) -> np.ndarray:
        """The 81 velocities ``(81, 2)`` available from an own state ``(9,)``."""
        v_pref = float(own[V_PREF])
        if self.constrained:
            return action_velocities(v_pref, constrained=True, heading=float(own[THETA]))
        cached = self._velocities.get(v_pref)
        if cached is None:
            cached = self._velocities[v_pref] = action_velocities(v_pref)
        return cached

    def to_action(self, velocity: np.ndarray, own: np.ndarray) -> np.ndarray:
        """The env action (float32 ``(2,)``) that holds ``velocity`` for an own state."""
        if self.kinematics == "holonomic":
            return np.asarray(velocity, dtype=np.float32)
        speed = float(np.hypot(*velocity))
        if speed == 0.0:
            return np.zeros(2, dtype=np.float32)
        rotation = math.remainder(
            math.atan2(velocity[1], velocity[0]) - float(own[THETA]), math.tau
        )
        return np.array([speed, rotation], dtype=np.float32)

    def predict_others(
        self, observation: np.ndarray, world_state: np.ndarray | None, agent_index: int = 0
    ) -> np.ndarray:
        """The others' velocities during the next step (m/s), ``(H, 2)``.

        ``constant_velocity`` keeps their observed velocities. ``orca`` computes each one's
        ORCA reply to the current state from what it observes, which needs the env's full
        state (``env.world_state``, privileged information, as the paper's code had by
        querying the simulator) and this agent's row in it.
        """
        _, others = split_observation(observation)
        if self.human_model == "constant_velocity":
            return others[:, VELOCITY]
        if world_state is None:
            raise ValueError("human_model='orca' needs the env's world_state (A, 9)")
        assert self.orca is not None
        their = np.delete(build_observations(np.asarray(world_state)), agent_index, axis=0)
        return self.orca.act_batch(their).astype(np.float64)

    def scores(
        self,
        observation: np.ndarray,
        world_state: np.ndarray | None = None,
        agent_index: int = 0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Lookahead scores of the candidates: ``(velocities (81, 2), scores (81,))``.

        One :func:`~crowdnav_pz.transition.step_outcome` call (the env's physics and reward)
        and one :func:`rotated_state` call over all candidates, on arrays cached on the policy,
        then one forward pass. A batch in which every step is quiet (``StepOutcome.quiet``)
        scores its one reward plus the discounted value; otherwise a step that ends the
        episode scores its reward alone.
        """
        observation = np.ascontiguousarray(observation, dtype=np.float64)
        own, others = split_observation(observation)
        actions = self._actions(own)
        humans = others.shape[0]
        work = self.__dict__.get("_lookahead_work")
        if work is None or work.humans != humans or work.actions != len(actions.moving):
            work = self.__dict__["_lookahead_work"] = _LookaheadWork(len(actions.moving), humans)
        dt = self.time_step
        radius = float(own[RADIUS])
        v_pref = float(own[V_PREF])
        unicycle = self.kinematics == "unicycle"
        if self.human_model == "constant_velocity":
            others_moving = others[:, VELOCITY].view(np.complex128)[:, 0]
        else:
            others_moving = as_complex(self.predict_others(observation, world_state, agent_index))
        others_position = others[:, POSITION].view(np.complex128)[:, 0]
        outcome = step_outcome(
            actions.moving,
            own[POSITION].view(np.complex128)[0, ...],  # 0-d arrays: the cheapest operands
            own[GOAL].view(np.complex128)[0, ...],
            radius,
            v_pref,
            others_position,
            others_moving,
            others[:, RADIUS],
            time_step=dt,
            reward=self.reward,
            work=work.step,
        )
        # s': the agent moved by each candidate (81, 1), the others by the model (H,)
        moving = actions.moving_column
        theta = np.where(moving != 0, np.angle(moving), float(own[THETA])) if unicycle else 0.0
        moved = advance(others_position, others_moving, dt)
        rotated_state(
            position=work.position_column,  # outcome.position as (81, 1)
            velocity=moving,
            radius=radius,
            to_goal=work.to_goal_column,
            v_pref=v_pref,
            theta=theta,
            other_position=moved,
            other_velocity=others_moving,
            other_radius=others[:, RADIUS],
            unicycle=unicycle,
            goal_distance=work.goal_distance_column,
            work=work.rotated,
        )
        value = _lookahead_values(self.network, work)  # (81,), the humans aggregated
        discounted = np.multiply(value, actions.discount, dtype=np.float64)
        if outcome.quiet is not None:  # one reward for all, and no step ends the episode
            score = np.add(outcome.quiet.total, discounted, out=discounted)
        else:
            score = outcome.reward + discounted * ~outcome.done  # a final step scores r alone
        if self.lookahead_shaping is not None:
            others_next = np.stack(
                [moved.real, moved.imag, others_moving.real, others_moving.imag, others[:, RADIUS]],
                axis=1,
            )
            next_observations = _next_observations(
                outcome.position, actions.velocities, own, theta if unicycle else None, others_next
            )
            score = score + self.lookahead_shaping(observation, next_observations, outcome.done)
        return actions.velocities, score

    def _actions(self, own: np.ndarray) -> _Actions:
        """The candidate actions of an own state ``(9,)`` with their per-action constants."""
        key = (float(own[V_PREF]), self.time_step, self.gamma)
        if not self.constrained:
            cached = self.__dict__.get("_actions_cache")
            if cached is not None and cached.key == key:
                return cached
        actions = _Actions.build(self.candidate_velocities(own), *key)
        if not self.constrained:
            self.__dict__["_actions_cache"] = actions
        return actions

    def act(
        self,
        observation: np.ndarray,
        *,
        epsilon: float = 0.0,
        rng: np.random.Generator | None = None,
        world_state: np.ndarray | None = None,
        agent_index: int = 0,
    ) -> np.ndarray:
        """The env action for one observation ``(9 + 5 H,)``: greedy, or random w.p. epsilon."""
        observation = np.asarray(observation)
        # one sum catches any NaN or inf (an overflow to inf would be far out of the space)
        if observation.ndim != 1 or not math.isfinite(float(observation.sum())):
            raise ValueError(
                f"act() takes one finite observation of shape (9 + 5 H,), got shape "
                f"{observation.shape}"
            )
        own = observation[:SELF_SIZE].astype(np.float64)
        if epsilon > 0.0:
            if rng is None:
                raise ValueError("epsilon > 0 needs a seeded rng (numpy Generator)")
            if rng.random() < epsilon:
                velocities = self.candidate_velocities(own)
                self.last_value = math.nan
                return self.to_action(velocities[rng.integers(len(velocities))], own)
        velocities, score = self.scores(observation, world_state, agent_index)
        best = int(np.argmax(score))
        self.last_value = float(score[best])
        return self.to_action(velocities[best], own)

    def act_batch(
        self,
        observations: np.ndarray,
        world_states: np.ndarray | None = None,
        agent_index: int = 0,
    ) -> np.ndarray:
        """Greedy actions ``(B, 2)`` for a batch of observations ``(B, 9 + 5 H)``: row ``b``'s
        action is, bit for bit, ``act(observations[b], world_state=world_states[b])`` (tested).

        One :meth:`scores_batch` over all rows (with ``lookahead_shaping``, which scores one
        observation at a time, a loop of :meth:`scores`). ``world_states`` ``(B, A, 9)``: each
        row's env full state, needed by ``human_model="orca"``; ``agent_index`` the deciding
        agent's row in them.
        """
        observations = np.asarray(observations)
        if observations.ndim != 2 or not math.isfinite(float(observations.sum())):
            raise ValueError(
                f"act_batch() takes finite (B, 9 + 5 H) observations, got shape "
                f"{observations.shape}"
            )
        if len(observations) == 0:
            return np.zeros((0, 2), dtype=np.float32)
        if self.lookahead_shaping is not None:
            return np.stack(
                [
                    self.act(
                        row,
                        world_state=None if world_states is None else world_states[index],
                        agent_index=agent_index,
                    )
                    for index, row in enumerate(observations)
                ]
            )
        velocities, score = self.scores_batch(observations, world_states, agent_index)
        best = np.argmax(score, axis=1)
        chosen = velocities[np.arange(len(best)), best]
        if self.kinematics == "holonomic":
            return chosen.astype(np.float32)
        own = observations[:, :SELF_SIZE].astype(np.float64)
        return np.stack([self.to_action(v, o) for v, o in zip(chosen, own, strict=True)])

    def scores_batch(
        self,
        observations: np.ndarray,
        world_states: np.ndarray | None = None,
        agent_index: int = 0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`scores` of ``B`` observations at once: ``(velocities (B, 81, 2), scores (B,
        81))``, row ``b`` bit for bit ``scores(observations[b], world_states[b])`` (without
        ``lookahead_shaping``, which :meth:`act_batch` applies row by row).

        The env's physics, reward and the rotated states are computed for all rows in one call
        each; the network's first three layers run on all ``B x 81 x H`` states in one product
        each, its last layer (100 -> 1) once per row, on copies laid out as :meth:`scores`
        lays them out: MKL's product with one output column rounds differently for other row
        counts (the first three layers give the same bits for any row count, tested).
        """
        observations = np.ascontiguousarray(observations, dtype=np.float64)
        own, others = split_observation(observations)  # (B, 9), (B, H, 5)
        batch, humans = others.shape[0], others.shape[1]
        v_pref = float(own[0, V_PREF])
        radius = float(own[0, RADIUS])
        if not (np.all(own[:, V_PREF] == v_pref) and np.all(own[:, RADIUS] == radius)):
            raise ValueError("scores_batch() takes the observations of one agent kind (one v_pref "
                             "and radius)")  # fmt: skip
        action_sets = [self._actions(row) for row in own] if self.constrained else None
        if action_sets is None:
            actions = self._actions(own[0])
            velocities = np.broadcast_to(actions.velocities, (batch, *actions.velocities.shape))
            moving = np.broadcast_to(actions.moving, (batch, len(actions.moving)))
        else:
            actions = action_sets[0]
            velocities = np.stack([a.velocities for a in action_sets])
            moving = np.stack([a.moving for a in action_sets])
        dt = self.time_step
        unicycle = self.kinematics == "unicycle"
        others_position = others[..., POSITION].view(np.complex128)[..., 0]  # (B, H)
        if self.human_model == "constant_velocity":
            others_moving = others[..., VELOCITY].view(np.complex128)[..., 0]
        else:
            others_moving = as_complex(self._predict_orca_batch(world_states, agent_index, batch))
        position = own[:, POSITION].view(np.complex128)  # (B, 1)
        outcome = step_outcome(
            moving,
            position,
            own[:, GOAL].view(np.complex128),
            radius,
            v_pref,
            others_position[:, None, :],
            others_moving[:, None, :],
            others[:, None, :, RADIUS],
            time_step=dt,
            reward=self.reward,
        )
        moving_column = moving[..., None]  # (B, 81, 1)
        if unicycle:
            theta = np.where(moving_column != 0, np.angle(moving_column), own[:, THETA, None, None])
        else:
            theta = 0.0
        moved = advance(others_position, others_moving, dt)
        to_goal = own[:, GOAL].view(np.complex128) - outcome.position  # (B, 81)
        rotated = rotated_state(
            position=outcome.position[..., None],
            velocity=moving_column,
            radius=radius,
            to_goal=to_goal[..., None],
            v_pref=v_pref,
            theta=theta,
            other_position=moved[:, None, :],
            other_velocity=others_moving[:, None, :],
            other_radius=others[:, None, :, RADIUS],
            unicycle=unicycle,
        )
        count = moving.shape[1]
        value = self._values_batch(rotated, count, humans).reshape(batch, count)
        discounted = np.multiply(value, actions.discount, dtype=np.float64)
        general = outcome.reward + discounted * ~outcome.done  # a final step scores r alone
        quiet = StepWork.unbuffered().quiet_terms(dt, self.reward)
        if quiet is None:
            return velocities, general
        # the rows whose every candidate is quiet score as scores() does for them
        calm = ~outcome.reached_goal.any(axis=1) & (
            _min(outcome.d_min, axis=1) >= self.reward.discomfort_dist
        )
        return velocities, np.where(calm[:, None], quiet.total + discounted, general)

    def _predict_orca_batch(
        self, world_states: np.ndarray | None, agent_index: int, batch: int
    ) -> np.ndarray:
        """:meth:`predict_others` with ``human_model="orca"`` for ``B`` worlds, ``(B, H, 2)``."""
        if world_states is None:
            raise ValueError("human_model='orca' needs each row's world_state (B, A, 9)")
        states = np.asarray(world_states, dtype=np.float64)
        if states.ndim != 3 or len(states) != batch:
            raise ValueError(f"world_states must be (B={batch}, A, 9), got {states.shape}")
        agents = states.shape[1]
        observations = states.reshape(batch, -1).take(observation_index(agents), axis=1)
        observations = observations.astype(np.float32).reshape(batch, agents, -1)
        their = np.delete(observations, agent_index, axis=1)
        assert self.orca is not None
        replies = self.orca.act_batch(their.reshape(-1, their.shape[-1]))
        return replies.astype(np.float64).reshape(batch, agents - 1, 2)

    def _values_batch(self, rotated: np.ndarray, count: int, humans: int) -> np.ndarray:
        """Values ``(B x count,)`` of rotated states ``(B, count, humans, 13)`` with the bits of
        :meth:`scores` on each row of ``count`` candidates (see :meth:`scores_batch`)."""
        if type(self.network) is MLPValueNetwork:
            flat = torch.from_numpy(rotated.reshape(-1, ROTATED_SIZE))
            return values_in_blocks(self.network, flat, count * humans, humans)
        states = rotated.reshape(-1, count, humans, ROTATED_SIZE)
        return np.concatenate([network_values(self.network, row) for row in states])

    def reset(self) -> None:
        """Nothing to reset between episodes (the policy is memoryless)."""
