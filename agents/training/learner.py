"""One CADRL learner: the value network and everything that trains it.

The robot and every learned human each own one :class:`Learner` (built by
:meth:`Learner.robot` and :meth:`Learner.human`): a value network (the run's ``network``, built
by :func:`~crowdnav_pz.agents.policies.networks.make_network`) and its target network, its optimiser
(:func:`~crowdnav_pz.agents.training.sgd.make_learner`: the fused SGD for CADRL's MLP), a replay
memory of (rotated joint state, value target) pairs, a ``numpy.random.Generator`` for
exploration and replay sampling, and a shaper. The training procedure that drives them is
:class:`crowdnav_pz.agents.training.train.Trainer`.

Which episodes are stored: those the agent ends in ``success`` or ``collision``; with
``store_timeouts`` also ``timeout`` and ``truncated`` (the robot's episode ended while the
human walked), whose last TD target is bootstrapped at the cut. The targets are CrowdNav's
push-time TD targets (:func:`td_targets`), or with ``value_target="monte_carlo"`` the discounted
returns of the rest of the episode.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from crowdnav_pz.agents.policies.cadrl import CADRLPolicy, joint_states, rotate
from crowdnav_pz.agents.policies.networks import StateValueNetwork, make_network, network_values
from crowdnav_pz.agents.training.play import NoShaping, Shaper, returns_to_go
from crowdnav_pz.agents.training.progress import progress_bar
from crowdnav_pz.agents.training.replay import ReplayMemory
from crowdnav_pz.agents.training.settings import (
    TrainConfig,
    make_human_policy,
    make_robot_policy,
    seed_of,
)
from crowdnav_pz.agents.training.sgd import AutogradLearner, ValueLearner, make_learner
from crowdnav_pz.config import ROBOT, human_name

STORED_OUTCOMES: tuple[str, ...] = ("success", "collision")
"""An agent's outcomes whose episodes are always stored (the others only with
``store_timeouts``)."""
CUT_OUTCOMES: tuple[str, ...] = ("timeout", "truncated")
"""Outcomes of an episode cut before the agent's end: its last target is bootstrapped."""


def stores(outcome: str, store_timeouts: bool) -> bool:
    """Whether an episode ended with ``outcome`` goes to the replay memory: a success or a
    collision, and with ``store_timeouts`` every other outcome too."""
    return outcome in STORED_OUTCOMES or store_timeouts


class Learner:
    """The CADRL learner of one agent (see the module docstring).

    Args:
        config: the run's settings (rates, momentum, capacity, batches, target period).
        name: the agent (``robot_0`` or ``human_<i>``).
        agent_index: its row in ``env.world_state`` (the robot is 0, human ``i`` is ``1 + i``).
        network_seed: seed of the ``torch.Generator`` that initialises its network.
        rng: its generator for exploration and replay sampling.
        make: the policy on a network
            (:func:`~crowdnav_pz.agents.training.settings.make_robot_policy` or
            :func:`~crowdnav_pz.agents.training.settings.make_human_policy`).
        discount: its discount per step, ``gamma^(dt v_pref)``.
        unicycle: whether its rotated states carry a unicycle heading.
        shaper: its shaping plug-in (``NoShaping`` when None).
    """

    def __init__(
        self,
        config: TrainConfig,
        *,
        name: str,
        agent_index: int,
        network_seed: int,
        rng: np.random.Generator,
        make: Callable[[TrainConfig, StateValueNetwork], CADRLPolicy],
        discount: float,
        unicycle: bool,
        shaper: Shaper | None = None,
    ) -> None:
        self.config = config
        self.name = name
        self.agent_index = agent_index
        self.network = make_network(config, torch.Generator().manual_seed(network_seed))
        self.target = copy.deepcopy(self.network)
        self.policy = make(config, self.network)
        self.sgd_storage: tuple[torch.Tensor, torch.Tensor] | None = None
        """Where the fused SGD keeps its momentum buffers and gradients when a
        :class:`~crowdnav_pz.agents.training.seeds.SeedGroup` holds them (None: its own)."""
        self.sgd = make_learner(self.network, config.il_learning_rate, config.momentum)
        self.memory = ReplayMemory(config.capacity, config.world.num_humans)
        self.rng = rng
        self.shaper: Shaper = shaper if shaper is not None else NoShaping()
        self.discount = discount
        """``gamma^(dt v_pref)``, per step."""
        self.unicycle = unicycle

    @classmethod
    def robot(cls, config: TrainConfig, shaper: Shaper | None = None) -> Learner:
        """The robot's learner: network seed ``SeedSequence([seed, 0])``, generator
        ``default_rng(seed)``, the run's kinematics and action set."""
        return cls(
            config,
            name=ROBOT,
            agent_index=0,
            network_seed=seed_of(config.seed, 0),
            rng=np.random.default_rng(config.seed),
            make=make_robot_policy,
            discount=config.step_discount,
            unicycle=config.world.robot_kinematics == "unicycle",
            shaper=shaper,
        )

    @classmethod
    def human(cls, config: TrainConfig, index: int, shaper: Shaper | None = None) -> Learner:
        """Learned human ``index``'s learner: network seed ``SeedSequence([seed, 0, 1 + i])``,
        generator ``SeedSequence([seed, 1 + i])``, holonomic, the full circle of headings."""
        agent_index = 1 + index
        return cls(
            config,
            name=human_name(index),
            agent_index=agent_index,
            network_seed=seed_of(config.seed, 0, agent_index),
            rng=np.random.default_rng(np.random.SeedSequence([config.seed, agent_index])),
            make=make_human_policy,
            discount=config.human_step_discount,
            unicycle=False,
            shaper=shaper,
        )

    # ------------------------------------------------------------------ acting
    def actor(self, epsilon: float = 0.0) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """A learned human's actor for ``play_episode(learned=...)``: epsilon-greedy with its
        own generator (greedy, drawing nothing, at ``epsilon == 0``)."""
        policy, rng, agent_index = self.policy, self.rng, self.agent_index

        def act(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
            return policy.act(
                observation,
                epsilon=epsilon,
                rng=rng if epsilon > 0.0 else None,
                world_state=world_state,
                agent_index=agent_index,
            )

        return act

    # ------------------------------------------------------------------ learning
    def rotated(self, observations: np.ndarray) -> np.ndarray:
        """Its observations ``(T, D)`` as rotated joint states ``(T, H, 13)``."""
        return rotate(joint_states(observations), unicycle=self.unicycle)

    def stores(self, outcome: str) -> bool:
        """Whether an episode it ends with ``outcome`` goes to its memory."""
        return stores(outcome, self.config.store_timeouts)

    def push_returns(self, observations: np.ndarray, rewards: np.ndarray) -> None:
        """Imitation: its states ``(T, D)`` with their discounted returns as targets."""
        values = returns_to_go(rewards, self.discount)
        self.memory.push(self.rotated(observations), values.astype(np.float32))

    def imitate(self, before_epoch: Callable[[], None], progress: bool, description: str) -> None:
        """``il_epochs`` epochs of SGD over its imitation memory at ``il_learning_rate``
        (nothing when the memory is empty); ``before_epoch`` runs first in each (it may
        raise to stop)."""
        config = self.config
        self.sgd.learning_rate = config.il_learning_rate
        if len(self.memory) == 0:
            return
        for _ in progress_bar(range(config.il_epochs), progress, description):
            before_epoch()
            for states, values in self.memory.epoch(self.rng, config.batch_size):
                self.sgd.train_batch(states, values)

    def copy_to_target(self) -> None:
        """The target network becomes a copy of the network."""
        self.target.load_state_dict(self.network.state_dict())

    def start_reinforcement(self) -> None:
        """At the first RL episode: a fresh optimiser at the RL learning rate."""
        self.sgd = make_learner(
            self.network,
            self.config.rl_learning_rate,
            self.config.momentum,
            storage=self.sgd_storage,
        )

    def learn(
        self,
        episode: int,
        outcome: str,
        observations: np.ndarray,
        rewards: np.ndarray,
        final_observation: np.ndarray | None = None,
    ) -> list[float]:
        """After RL episode ``episode``: store it (if it does), train ``train_batches``
        batches, copy the target every ``target_update`` episodes (:meth:`store`, then
        :meth:`train_due`, then :meth:`end_episode`).

        Args:
            episode: the RL episode (0-based).
            outcome: how the agent's episode ended.
            observations: its observations ``(T, D)`` before each of its steps.
            rewards: its learning rewards ``(T,)`` (env reward plus shaping ``F``).
            final_observation: its observation ``(D,)`` after the last step (used to bootstrap
                a cut episode).

        Returns:
            the batches' losses (empty while the memory is empty).
        """
        self.store(outcome, observations, rewards, final_observation)
        losses = self.train_due()
        self.end_episode(episode)
        return losses

    def store(
        self,
        outcome: str,
        observations: np.ndarray,
        rewards: np.ndarray,
        final_observation: np.ndarray | None = None,
    ) -> None:
        """Push an RL episode's states with their targets to the memory, if it stores
        episodes ending with ``outcome`` (arguments as :meth:`learn`)."""
        if not self.stores(outcome):
            return
        states = self.rotated(observations)
        if self.config.value_target == "monte_carlo":
            targets = returns_to_go(rewards, self.discount).astype(np.float32)
        else:
            cut = outcome in CUT_OUTCOMES
            final = self.rotated(final_observation[None]) if cut else None
            targets = td_targets(self.target, states, rewards, self.discount, final)
        self.memory.push(states, targets)

    def train_due(self) -> list[float]:
        """The ``train_batches`` SGD steps after an RL episode (:func:`sgd_batches`)."""
        return sgd_batches(self.sgd, self.memory, self.rng, self.config)

    def end_episode(self, episode: int) -> None:
        """After RL episode ``episode``'s training: copy the target every ``target_update``
        episodes."""
        if (episode + 1) % self.config.target_update == 0:
            self.copy_to_target()

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything to continue exactly: networks, optimiser, memory, generator, shaper."""
        return {
            "name": self.name,
            "network": self.network.state_dict(),
            "target": self.target.state_dict(),
            "learner": self.sgd.state_dict(),
            "memory": memory_tensors(self.memory.state_dict()),
            "rng": self.rng.bit_generator.state,
            "shaper": self.shaper.state_dict(),
        }

    def load_training_state(self, state: dict[str, Any]) -> None:
        """Restore the networks, optimiser and memory of :meth:`state_dict` (``RuntimeError``,
        ``ValueError`` or ``KeyError`` when they do not fit)."""
        self.network.load_state_dict(state["network"])
        self.target.load_state_dict(state["target"])
        self.sgd.load_state_dict(state["learner"])
        self.memory.load_state_dict(memory_arrays(state["memory"]))

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; ``ValueError``/``KeyError`` on a mismatch."""
        if state["name"] != self.name:
            raise ValueError(f"learner state of {state['name']!r} given to {self.name!r}")
        self.load_training_state(state)
        self.rng.bit_generator.state = state["rng"]
        self.shaper.load_state_dict(state["shaper"])


def memory_tensors(state: dict[str, Any]) -> dict[str, Any]:
    """A replay memory's state with its arrays as tensors (as a checkpoint stores them)."""
    return {k: torch.from_numpy(v) if isinstance(v, np.ndarray) else v for k, v in state.items()}


def memory_arrays(state: dict[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`memory_tensors`."""
    return {k: v.numpy() if isinstance(v, torch.Tensor) else v for k, v in state.items()}


def sgd_batches(
    learner: ValueLearner | AutogradLearner,
    memory: ReplayMemory,
    rng: np.random.Generator,
    config: TrainConfig,
) -> list[float]:
    """``config.train_batches`` SGD steps on batches sampled from ``memory``; their losses
    (none while the memory is empty)."""
    if not len(memory):
        return []
    return [
        learner.train_batch(*memory.sample(rng, config.batch_size))
        for _ in range(config.train_batches)
    ]


def td_targets(
    target: StateValueNetwork,
    states: np.ndarray,
    rewards: np.ndarray,
    discount: float,
    final_state: np.ndarray | None = None,
) -> np.ndarray:
    """CrowdNav's push-time TD targets of one stored episode, float32 ``(T,)``.

    ``r_t + discount V_target(s_{t+1})`` for every step but the last, whose target is ``r_T``
    alone, or ``r_T + discount V_target(final_state)`` when the episode was cut (a stored
    timeout). ``states`` are the rotated states ``(T, H, 13)``, ``rewards`` the learner's
    rewards (env reward plus shaping) ``(T,)``; ``V`` is the network's value of the state
    (for CADRL's MLP the minimum over the humans); ``final_state`` is ``(1, H, 13)``.
    """
    targets = np.array(rewards, dtype=np.float64)
    if len(states) > 1:
        targets[:-1] += discount * network_values(target, states[1:])
    if final_state is not None:
        targets[-1] += discount * float(network_values(target, final_state)[0])
    return targets.astype(np.float32)
