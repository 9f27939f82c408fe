"""CADRL: a value network over the rotated joint state, and a one-step lookahead policy.

Chen, Liu, Everett and How, "Decentralized non-communicating multiagent collision avoidance
with deep reinforcement learning" (2017), as packaged by CrowdNav and used by the paper:

* the joint state of the robot and one human, ``[px, py, vx, vy, r, gx, gy, v_pref, theta,
  px1, py1, vx1, vy1, r1]`` (exactly a 2-agent observation of this env), is turned into the
  agent-centric *rotated* state ``[dg, v_pref, theta, radius, vx, vy, px1, py1, vx1, vy1,
  radius1, da, radius_sum]`` (13 values; x along the direction to the goal, the human's
  position relative to the robot; theta relative to that direction for a unicycle, 0 for a
  holonomic robot, as CrowdNav);
* a value network 13 -> 150 -> 100 -> 100 -> 1 (ReLU) scores it;
* the policy takes ``argmax_a r(s, a) + gamma^(dt v_pref) V(s')`` over 81 actions, where
  ``s'`` moves the robot by ``a`` and the humans by a model (constant velocity by default, or
  their ORCA reply), and ``r`` is the env's own reward
  (:func:`crowdnav_pz.transition.step_outcome`).
  A step that ends the episode (collision, goal) scores its reward alone. With several
  humans, ``V(s')`` is the minimum over humans of the pairwise value (Chen et al. 2017).

All 81 candidates are scored with one batched call of the env's pure functions and one
forward pass of the network.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from crowdnav_pz.geometry import _TINY, as_complex
from crowdnav_pz.observation import SELF_SIZE, build_observations, split_observation
from crowdnav_pz.rewards import RewardConfig, reward_terms
from crowdnav_pz.transition import step_outcome

if TYPE_CHECKING:
    from crowdnav_pz.agents.orca import ORCAPolicy

JOINT_SIZE = 14
"""Length of a pairwise joint state (robot full state + one human's observable state)."""
ROTATED_SIZE = 13
"""Length of the rotated joint state the network reads."""
LAYERS: tuple[int, ...] = (ROTATED_SIZE, 150, 100, 100, 1)
"""Widths of the value network, input to output."""
HUMAN_MODELS: tuple[str, ...] = ("constant_velocity", "orca")
"""How the lookahead predicts the humans' next step."""


# ---------------------------------------------------------------------------- state


def joint_states(observation: np.ndarray) -> np.ndarray:
    """Pairwise joint states of an observation: own full state with each other agent's.

    Args:
        observation: one agent's observation ``(..., 9 + 5 H)``.

    Returns:
        ``(..., H, 14)``: row ``h`` is ``own state + other agent h``.
    """
    own, others = split_observation(observation)
    own = np.broadcast_to(own[..., None, :], (*others.shape[:-1], SELF_SIZE))
    return np.concatenate([own, others], axis=-1)


def rotate(joint: np.ndarray, *, unicycle: bool = False) -> np.ndarray:
    """Rotated joint states, CrowdNav's ``CADRL.rotate``, batched over leading axes.

    Args:
        joint: ``(..., 14)`` joint states (see :data:`JOINT_SIZE`).
        unicycle: keep theta relative to the goal direction (else 0, as CrowdNav).

    Returns:
        ``(..., 13)`` float32 ``[dg, v_pref, theta, radius, vx, vy, px1, py1, vx1, vy1,
        radius1, da, radius_sum]``; lengths in m, speeds in m/s, theta in rad.
    """
    joint = np.asarray(joint, dtype=np.float64)
    return rotated_state(
        position=as_complex(joint[..., 0:2]),
        velocity=as_complex(joint[..., 2:4]),
        radius=joint[..., 4],
        goal=as_complex(joint[..., 5:7]),
        v_pref=joint[..., 7],
        theta=joint[..., 8],
        other_position=as_complex(joint[..., 9:11]),
        other_velocity=as_complex(joint[..., 11:13]),
        other_radius=joint[..., 13],
        unicycle=unicycle,
    )


def rotated_state(
    *,
    position: np.ndarray,
    velocity: np.ndarray,
    radius: np.ndarray | float,
    goal: np.ndarray,
    v_pref: np.ndarray | float,
    theta: np.ndarray | float,
    other_position: np.ndarray,
    other_velocity: np.ndarray,
    other_radius: np.ndarray | float,
    unicycle: bool,
) -> np.ndarray:
    """The rotated joint state from its parts, broadcast together; planar values complex.

    The frame is turned by ``u = conj(g - p) / |g - p|`` (multiplying by ``u`` rotates the
    direction to the goal onto +x), so every rotated vector is one complex product. A state
    exactly on its goal gets ``u = 0`` (such a state ends the episode; its value is never used).

    Returns:
        float32 ``S + (13,)``, ``S`` the broadcast shape of the planar arguments (the others
        must broadcast to it).
    """
    to_goal = goal - position
    dg = np.abs(to_goal)
    unit = np.conj(to_goal) / np.maximum(dg, 1e-12)
    relative = other_position - position
    own_velocity = velocity * unit
    other_rel = relative * unit
    other_vel = other_velocity * unit
    shape = np.broadcast_shapes(own_velocity.shape, other_rel.shape, other_vel.shape)
    out = np.empty((*shape, ROTATED_SIZE), dtype=np.float32)
    out[..., 0] = dg
    out[..., 1] = v_pref
    out[..., 2] = (theta - np.angle(to_goal)) if unicycle else 0.0
    out[..., 3] = radius
    out[..., 4] = own_velocity.real
    out[..., 5] = own_velocity.imag
    out[..., 6] = other_rel.real
    out[..., 7] = other_rel.imag
    out[..., 8] = other_vel.real
    out[..., 9] = other_vel.imag
    out[..., 10] = other_radius
    out[..., 11] = np.abs(relative)
    out[..., 12] = radius + other_radius
    return out


# ---------------------------------------------------------------------------- actions


def action_speeds(v_pref: float, count: int = 5) -> np.ndarray:
    """CADRL's exponentially spaced speeds ``(e^((i+1)/count) - 1) / (e - 1) * v_pref`` (m/s)."""
    return (np.exp((np.arange(count) + 1) / count) - 1.0) / (math.e - 1.0) * v_pref


def action_headings(constrained: bool, headings: int = 16) -> np.ndarray:
    """Heading offsets (rad): the full circle, or within +-pi/6 of the current heading."""
    if constrained:
        return np.linspace(-math.pi / 6, math.pi / 6, headings)
    return np.linspace(0.0, 2.0 * math.pi, headings, endpoint=False)


def action_velocities(
    v_pref: float, *, constrained: bool = False, heading: float = 0.0
) -> np.ndarray:
    """The 81 candidate velocities ``(81, 2)`` (m/s): stop, then 5 speeds x 16 headings.

    Unconstrained headings are absolute (``heading`` is ignored); constrained ones are
    offsets from ``heading`` (rad), the paper's variant.
    """
    angles = action_headings(constrained) + (heading if constrained else 0.0)
    ring = action_speeds(v_pref)[:, None, None] * np.stack([np.cos(angles), np.sin(angles)], -1)
    return np.concatenate([np.zeros((1, 2)), ring.reshape(-1, 2)])


# ---------------------------------------------------------------------------- network


class ValueNetwork(torch.nn.Module):
    """CADRL's value network: 13 -> 150 -> 100 -> 100 -> 1 with ReLU between layers."""

    def __init__(self, generator: torch.Generator | None = None) -> None:
        super().__init__()
        layers: list[torch.nn.Module] = []
        for index, (width_in, width_out) in enumerate(itertools.pairwise(LAYERS)):
            layers.append(torch.nn.Linear(width_in, width_out))
            if index < len(LAYERS) - 2:
                layers.append(torch.nn.ReLU())
        self.layers = torch.nn.Sequential(*layers)
        if generator is not None:
            self.reset_parameters(generator)

    def reset_parameters(self, generator: torch.Generator) -> None:
        """PyTorch's default ``Linear`` init, drawn from ``generator`` (not the global RNG)."""
        with torch.no_grad():
            for layer in self.linears:
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.uniform_(-bound, bound, generator=generator)

    @property
    def linears(self) -> list[torch.nn.Linear]:
        """The four linear layers, input first."""
        return [m for m in self.layers if isinstance(m, torch.nn.Linear)]

    def forward(self, rotated: torch.Tensor) -> torch.Tensor:
        """Values ``(..., 1)`` of rotated joint states ``(..., 13)``."""
        return self.layers(rotated)


def evaluate(network: ValueNetwork, rotated: np.ndarray) -> np.ndarray:
    """Values of rotated joint states ``(..., 13)`` as float64 ``(...)``, without autograd.

    Runs on detached views of the parameters (so no autograd bookkeeping and no context
    manager), which stay valid while the parameters are updated in place.
    """
    flat = torch.from_numpy(
        np.ascontiguousarray(rotated, dtype=np.float32).reshape(-1, ROTATED_SIZE)
    )
    views = network.__dict__.get("_detached")
    if views is None:
        views = [(layer.weight.detach().t(), layer.bias.detach()) for layer in network.linears]
        network.__dict__["_detached"] = views
    hidden = flat
    last = len(views) - 1
    for index, (weight_t, bias) in enumerate(views):
        hidden = torch.addmm(bias, hidden, weight_t)
        if index < last:
            hidden = hidden.relu_()
    return hidden.numpy().astype(np.float64).reshape(rotated.shape[:-1])


def _forward(network: ValueNetwork, rotated: torch.Tensor) -> torch.Tensor:
    """Values ``(N, 1)`` of rotated states ``(N, 13)`` into buffers cached on the network.

    The same ``addmm`` and in-place ReLU calls as :func:`evaluate` (so the same bits), with
    every output preallocated per row count. The result is a buffer: read it before the
    next call with the same row count.
    """
    views = network.__dict__.get("_detached")
    if views is None:
        views = [(layer.weight.detach().t(), layer.bias.detach()) for layer in network.linears]
        network.__dict__["_detached"] = views
    rows = rotated.shape[0]
    cache = network.__dict__.setdefault("_forward_buffers", {})
    outs = cache.get(rows)
    if outs is None:
        outs = cache[rows] = [torch.empty(rows, weight_t.shape[1]) for weight_t, _ in views]
    hidden = rotated
    last = len(views) - 1
    for index, (weight_t, bias) in enumerate(views):
        hidden = torch.addmm(bias, hidden, weight_t, out=outs[index])
        if index < last:
            hidden.relu_()
    return hidden


@dataclass
class _Actions:
    """The candidate velocities of one decision with what depends on them alone."""

    velocities: np.ndarray
    """Candidate velocities (m/s), float64 ``(81, 2)``."""
    v_pref: float
    """The agent's preferred speed these are for (m/s)."""
    moving: np.ndarray
    """The velocities as complex ``(81,)`` (a view)."""
    moving_column: np.ndarray
    """``moving[:, None]`` ``(81, 1)``."""
    moving_dt: np.ndarray
    """``moving * dt``: the displacement of each candidate during a step (m), ``(81,)``."""
    discount: float
    """``gamma^(dt v_pref)``."""
    key: tuple[float, float, float]
    """``(v_pref, time_step, gamma)`` these were computed for."""
    quiet: dict[RewardConfig, float] = field(default_factory=dict)
    """Reward of a candidate that neither collides, arrives nor comes near, per config."""

    @classmethod
    def build(
        cls, velocities: np.ndarray, v_pref: float, time_step: float, gamma: float
    ) -> _Actions:
        moving = as_complex(velocities)
        discount = gamma ** (time_step * v_pref)  # CADRLPolicy.step_discount
        key = (v_pref, time_step, gamma)
        return cls(velocities, v_pref, moving, moving[:, None], moving * time_step, discount, key)

    def quiet_reward(self, reward: RewardConfig) -> float:
        """``reward_terms(...).total`` of a quiet candidate (``d_min >= discomfort_dist``)."""
        value = self.quiet.get(reward)
        if value is None:
            v_pref, time_step, _ = self.key
            terms = reward_terms(
                np.array([np.inf]), np.array([False]), None, v_pref, time_step, reward
            )
            value = self.quiet[reward] = float(terms.total[0])
        return value


class _LookaheadWork:
    """Preallocated arrays of one lookahead over ``actions`` candidates and ``humans`` others."""

    def __init__(self, actions: int, humans: int) -> None:
        self.actions = actions
        self.humans = humans
        pair = (actions, humans)
        self.relative_velocity = np.empty(pair, dtype=np.complex128)
        self.complex_a = np.empty(pair, dtype=np.complex128)
        self.real_a = np.empty(pair)
        self.relative = np.empty(pair, dtype=np.complex128)
        self.position = np.empty(actions, dtype=np.complex128)
        self.to_goal = np.empty(actions, dtype=np.complex128)
        self.unit = np.empty(actions, dtype=np.complex128)
        self.dg = np.empty(actions)
        self.dg_floor = np.empty(actions)
        self.arrived = np.empty(actions, dtype=bool)
        self.rotated64 = np.zeros((*pair, ROTATED_SIZE))
        """The rotated states in float64, cast once into :attr:`rotated32`."""
        self.own_velocity = self.rotated64[..., 4:6].view(np.complex128)[..., 0]
        self.other_relative = self.rotated64[..., 6:8].view(np.complex128)[..., 0]
        self.other_velocity = self.rotated64[..., 8:10].view(np.complex128)[..., 0]
        self.rotated32 = np.empty((*pair, ROTATED_SIZE), dtype=np.float32)
        self.rotated_tensor = torch.from_numpy(self.rotated32).view(-1, ROTATED_SIZE)
        """:attr:`rotated32` as a ``(actions * humans, 13)`` tensor (shared memory)."""
        self.constants: tuple[object, ...] | None = None
        """``(v_pref, radius, unicycle, other radii)`` of the constant columns written."""

    def __deepcopy__(self, memo: dict[int, object]) -> _LookaheadWork:
        # scratch space: a copy gets fresh buffers (a copied tensor would stop sharing memory
        # with the copied numpy array)
        return _LookaheadWork(self.actions, self.humans)

    def __reduce__(self) -> tuple[type, tuple[int, int]]:
        return (_LookaheadWork, (self.actions, self.humans))


# ---------------------------------------------------------------------------- policy


@dataclass
class CADRLPolicy:
    """Greedy (or epsilon-greedy) one-step lookahead on a value network.

    The policy drives one holonomic or unicycle agent from its observation in the env's
    layout; the output is an env action (a velocity for holonomic, ``(v, rotation)`` for a
    unicycle).
    """

    network: ValueNetwork = field(default_factory=ValueNetwork)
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
            from crowdnav_pz.agents.orca import ORCAPolicy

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
        v_pref = float(own[7])
        if self.constrained:
            return action_velocities(v_pref, constrained=True, heading=float(own[8]))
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
        rotation = math.remainder(math.atan2(velocity[1], velocity[0]) - float(own[8]), math.tau)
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
            return others[:, 2:4]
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

        Without ``lookahead_shaping`` this runs :meth:`_scores_fast` (the same floating-point
        operations on preallocated buffers, fewer numpy calls); with it, the reference
        composition :meth:`_scores_reference` of the env's pure functions. Both give the same
        bits (``tests/test_cadrl.py``).
        """
        if self.lookahead_shaping is None:
            return self._scores_fast(observation, world_state, agent_index)
        return self._scores_reference(observation, world_state, agent_index)

    def _actions(self, own: np.ndarray) -> _Actions:
        """The candidate actions of an own state ``(9,)`` with their per-action constants."""
        key = (float(own[7]), self.time_step, self.gamma)
        if not self.constrained:
            cached = self.__dict__.get("_actions_cache")
            if cached is not None and cached.key == key:
                return cached
        actions = _Actions.build(self.candidate_velocities(own), *key)
        if not self.constrained:
            self.__dict__["_actions_cache"] = actions
        return actions

    def _scores_fast(
        self, observation: np.ndarray, world_state: np.ndarray | None, agent_index: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_scores_reference` without shaping, op for op, on cached buffers.

        Every array below is computed by the same numpy ufunc on the same operands as in
        :func:`~crowdnav_pz.transition.step_outcome` and :func:`rotated_state` (so the same
        bits); what is saved is allocation, repeated conversions and the reward terms of a
        "quiet" step (no candidate collides, arrives or comes within the discomfort distance:
        then every reward is the same constant, computed once by
        :func:`~crowdnav_pz.rewards.reward_terms`).
        """
        observation = np.ascontiguousarray(observation, dtype=np.float64)
        own, others = split_observation(observation)
        actions = self._actions(own)
        humans = others.shape[0]
        work = self.__dict__.get("_lookahead_work")
        if work is None or work.humans != humans:
            work = self.__dict__["_lookahead_work"] = _LookaheadWork(len(actions.moving), humans)
        dt = self.time_step
        radius = float(own[4])
        unicycle = self.kinematics == "unicycle"
        if self.human_model == "constant_velocity":
            others_moving = others[:, 2:4].view(np.complex128)[:, 0]
        else:
            others_moving = as_complex(self.predict_others(observation, world_state, agent_index))
        others_position = others[:, 0:2].view(np.complex128)[:, 0]
        here = own[0:2].view(np.complex128)[0]
        moving = actions.moving_column  # (81, 1)
        # closest approach during the step (geometry.closest_separation), (81, H)
        relative_velocity = np.subtract(others_moving, moving, out=work.relative_velocity)
        offset = np.add(relative_velocity, _TINY, out=work.complex_a)
        relative_position = others_position - here  # (H,)
        quotient = np.divide(relative_position, offset, out=work.complex_a)
        s = np.maximum(quotient.real, -dt, out=work.real_a)
        np.minimum(s, 0.0, out=s)
        closest = np.multiply(relative_velocity, s, out=work.complex_a)
        np.subtract(relative_position, closest, out=closest)
        separation = np.abs(closest, out=work.real_a)
        np.subtract(separation, radius + others[:, 4], out=separation)
        d_min = separation[:, 0] if humans == 1 else separation.min(axis=-1)
        # s': the agent moved by each candidate (dynamics.advance), the others by the model
        position = np.add(here, actions.moving_dt, out=work.position)
        to_goal = np.subtract(complex(own[5], own[6]), position, out=work.to_goal)
        rotated = work.rotated64
        dg = np.abs(to_goal, out=work.dg)  # = |position - goal| of geometry.reached_goal
        arrived = np.less(dg, radius, out=work.arrived)
        unit = np.divide(
            np.conj(to_goal, out=work.unit), np.maximum(dg, 1e-12, out=work.dg_floor), out=work.unit
        )
        unit_column = unit[:, None]
        other_next = others_position + others_moving * dt
        relative = np.subtract(other_next, position[:, None], out=work.relative)
        rotated[..., 0] = dg[:, None]
        if unicycle:
            theta = np.where(moving != 0, np.angle(moving), float(own[8]))
            rotated[..., 2] = theta - np.angle(to_goal[:, None])
        np.multiply(moving, unit_column, out=work.own_velocity)
        np.multiply(relative, unit_column, out=work.other_relative)
        np.multiply(others_moving, unit_column, out=work.other_velocity)
        np.abs(relative, out=rotated[..., 11])
        constants = (float(own[7]), radius, unicycle, others[:, 4].tobytes())
        if work.constants != constants:
            rotated[..., 1] = constants[0]
            if not unicycle:
                rotated[..., 2] = 0.0
            rotated[..., 3] = radius
            rotated[..., 10] = others[:, 4]
            rotated[..., 12] = radius + others[:, 4]
            work.constants = constants
        np.copyto(work.rotated32, rotated)
        values = _forward(self.network, work.rotated_tensor).numpy()  # float32 (81 H, 1)
        value = values[:, 0] if humans == 1 else values.reshape(-1, humans).min(axis=1)
        discounted = np.multiply(value, actions.discount, dtype=np.float64)
        quiet = not arrived.any() and float(d_min.min()) >= self.reward.discomfort_dist
        if quiet and self.reward.preset != "scr":
            # every candidate's reward is the quiet constant and none ends the episode
            quiet_reward = actions.quiet_reward(self.reward)
            return actions.velocities, np.add(quiet_reward, discounted, out=discounted)
        speed = np.abs(actions.moving) if self.reward.preset == "scr" else None
        terms = reward_terms(d_min, arrived, speed, float(own[7]), dt, self.reward)
        done = (d_min < 0.0) | arrived
        return actions.velocities, terms.total + discounted * ~done

    def _scores_reference(
        self,
        observation: np.ndarray,
        world_state: np.ndarray | None = None,
        agent_index: int = 0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`scores` composed from the env's pure functions (and ``lookahead_shaping``)."""
        observation = np.asarray(observation, dtype=np.float64)
        own, others = split_observation(observation)
        velocities = self.candidate_velocities(own)
        others_moving = as_complex(self.predict_others(observation, world_state, agent_index))
        others_position = as_complex(others[:, 0:2])
        outcome = step_outcome(
            velocities,
            own[0:2],
            own[5:7],
            float(own[4]),
            float(own[7]),
            others_position,
            others_moving,
            others[:, 4],
            time_step=self.time_step,
            reward=self.reward,
        )
        # s': the agent moved by each candidate (81, 1), the others by the model (H,)
        moving = as_complex(velocities)[:, None]  # a view: velocities are float64 (81, 2)
        theta = (
            np.where(moving != 0, np.angle(moving), float(own[8]))
            if self.kinematics == "unicycle"
            else 0.0
        )
        rotated = rotated_state(
            position=outcome.position[:, None],
            velocity=moving,
            radius=float(own[4]),
            goal=complex(own[5], own[6]),
            v_pref=float(own[7]),
            theta=theta,
            other_position=others_position + others_moving * self.time_step,
            other_velocity=others_moving,
            other_radius=others[:, 4],
            unicycle=self.kinematics == "unicycle",
        )
        values = evaluate(self.network, rotated)  # (81, H)
        value = values.min(axis=1)  # pairwise rule: the worst human decides
        discount = self.step_discount(float(own[7]))
        reward = outcome.reward
        score = reward + (discount * value) * ~outcome.done  # a final step scores r alone
        if self.lookahead_shaping is not None:
            next_observations = np.empty((len(velocities), observation.shape[-1]))
            next_observations[:, 0] = outcome.position.real
            next_observations[:, 1] = outcome.position.imag
            next_observations[:, 2:4] = velocities
            next_observations[:, 4:9] = own[4:9]
            if self.kinematics == "unicycle":
                next_observations[:, 8] = np.broadcast_to(theta, (len(velocities), 1))[:, 0]
            moved = others_position + others_moving * self.time_step
            others_next = np.concatenate(
                [moved.real[:, None], moved.imag[:, None], others_moving.real[:, None],
                 others_moving.imag[:, None], others[:, 4:5]], axis=1
            )  # fmt: skip
            next_observations[:, SELF_SIZE:] = others_next.reshape(-1)
            score = score + self.lookahead_shaping(observation, next_observations, outcome.done)
        return velocities, score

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

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """Greedy actions ``(B, 2)`` for a batch of observations ``(B, 9 + 5 H)``."""
        observations = np.asarray(observations)
        if observations.ndim != 2:
            raise ValueError(
                f"act_batch() takes (B, 9 + 5 H) observations, got {observations.shape}"
            )
        return np.stack([self.act(row) for row in observations])

    def reset(self) -> None:
        """Nothing to reset between episodes (the policy is memoryless)."""
