"""Training CADRL: imitation learning, then RL, then evaluation, in a resumable run directory.

CrowdNav's procedure as the paper ran it (SPEC, "CADRL"):

1. **Imitation**: ``il_episodes`` episodes with the robot driven by ORCA (safety space
   0.15 m); every robot state of a success or collision episode goes to the replay memory with
   its discounted return as value target; ``il_epochs`` epochs of SGD (lr 0.01, momentum 0.9,
   batch 100) over the memory.
2. **RL**: ``episodes`` episodes, epsilon-greedy with epsilon linear from 0.5 to 0.4 over all
   episodes (``epsilon_schedule="authors"``: 0.5 to 0.1 over 500, the authors' code). After
   each success or collision episode its states go to the memory with TD targets
   ``r + F + gamma_step V_target(s')`` (``r + F`` at the last step), then ``train_batches``
   batches of SGD (lr 0.001); the target network is copied every ``target_update`` episodes.
   Timeout episodes are not stored, as CrowdNav (``store_timeouts=True`` stores them,
   bootstrapping at the truncation).
3. **Evaluation**: ``test_episodes`` greedy episodes, no learning.

Run directory: ``config.json`` (every setting and the package version), ``episodes.csv`` (one
row per RL episode), ``checkpoint.pt`` (everything needed to continue: networks, optimiser,
replay memory, generator state, CSV rows), ``model.pt`` (the final value network),
``evaluation.json``. Every file is written atomically except ``episodes.csv``, an append-only
log (synced before each checkpoint, which records its rows); a run killed at any moment and
resumed ends with the same bytes as an uninterrupted one. Resuming checks what it reads and
refuses a damaged file by name (:mod:`crowdnav_pz.agents.runfiles`; ``episodes.csv`` against the
checkpoint's rows, :func:`check_episodes_csv`).

Randomness: one ``numpy.random.Generator`` (exploration and replay sampling) and one
``torch.Generator`` (network initialisation), both from ``seed``; each episode's env seed is
derived from ``(seed, phase, episode)``. Torch runs single-threaded by default so that
parallel learnings do not fight for cores.

Learned humans (``human="cadrl"``, issue 8)
-------------------------------------------
Every human ``human_<i>`` (env agent index ``1 + i``) gets its own CADRL learner
(:class:`HumanLearner`), trained in the same episodes as the robot, every agent acting through
the parallel env on the same pre-step state:

* its own :class:`~crowdnav_pz.agents.cadrl.ValueNetwork` initialised from a ``torch.Generator``
  seeded by ``SeedSequence([seed, 0, 1 + i])`` (the robot's is ``[seed, 0]``), its own target
  network, replay memory (same capacity), SGD learner (same rates and momentum), shaper, and its own
  ``numpy.random.Generator`` from ``SeedSequence([seed, 1 + i])`` for its exploration and replay
  sampling. The robot's generators are untouched, so its random stream is the one it would draw
  anyway (its *episodes* differ, since the humans do);
* its policy: :class:`~crowdnav_pz.agents.cadrl.CADRLPolicy` on the human's own observation (the
  others: robot first, then the other humans), holonomic, the full circle of headings (the humans
  are holonomic; ``constrained_actions`` is the robot's), the config's ``human_model`` as its
  lookahead of the others (constant velocity by default; ``orca`` uses ``env.world_state`` and its
  ``agent_index``), epsilon-greedy on the robot's schedule during RL, greedy in tests;
* its step discount ``gamma^(dt v_pref_human)``; TD targets ``r + F + gamma_step
  V_target(s')`` over its own steps (``r + F`` at a terminal last step) with the env's
  reward *of that human*;
* **imitation**: during imitation the humans are ORCA, so each human's own ORCA trajectory is
  its demonstration: its states with their discounted returns go to its memory (same rule as
  the robot's: only episodes the human ends in ``success`` or ``collision``, unless
  ``store_timeouts``), then ``il_epochs`` epochs of SGD at ``il_learning_rate``, after the
  robot's epochs, one human after the other;
* **which RL episodes are stored**: a human's own episode
  (:class:`~crowdnav_pz.agents.episodes.AgentTrack`) ends in ``success`` (it reached its goal: the
  env parks it), ``collision`` (the robot collided with it), ``timeout`` (time limit while it walks)
  or ``truncated`` (the robot's episode terminated while it walks). As for the robot, only
  ``success`` and ``collision`` are stored, unless ``store_timeouts`` (then ``timeout`` and
  ``truncated`` are stored too, bootstrapped at the cut). Each human then trains ``train_batches``
  batches and copies its target network every ``target_update`` episodes, exactly as the robot;
* **shaping** (``human_shaping``): the same plug-in as the robot's, asked for ``F`` on the
  human's own transitions; ``truncated`` is reported to it as ``timeout``. For ``dta``/``nrs``
  the CLI's series for human ``i`` is "pass behind each other agent" (the robot first, then
  the other humans, one subgoal each, unordered for several; ``behind robot_0`` ...), the same
  cone test as the robot's subgoal applied to the human's observation: a human that gives way
  by passing behind the robot. Its options are the method's defaults (the robot's
  ``shaping_options`` are the robot's); ``shape_lookahead`` is not offered for humans.

Run files with learned humans: ``episodes.csv`` adds ``human_<i>_return`` (its discounted
unshaped return over its own steps), ``human_<i>_outcome`` and ``human_<i>_loss`` after the
robot's columns; ``model_human_<i>.pt`` next to ``model.pt``; ``checkpoint.pt`` adds
``humans`` (every learner's networks, optimiser, memory, generator, shaper);
``evaluation.json`` adds ``humans`` (per human outcome rates and total reward). With
``human="orca"`` or ``"linear"`` every file is byte for byte what it was before learned humans
existed (``human_shaping`` at its default is left out of ``config.json``).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import json
import signal
import sys
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdnav_pz import CrowdNavConfig, RewardConfig, __version__, parallel_env
from crowdnav_pz.agents.cadrl import (
    ROTATED_SIZE,
    CADRLPolicy,
    ValueNetwork,
    evaluate,
    joint_states,
    rotate,
)
from crowdnav_pz.agents.episodes import (
    HUMAN_OUTCOMES,
    AgentActor,
    AgentTrack,
    Episode,
    EpisodeCache,
    NoShaping,
    Shaper,
    discounted,
    play_episode,
    returns_to_go,
    summarise,
)
from crowdnav_pz.agents.learner import ValueLearner
from crowdnav_pz.agents.linear import LinearPolicy
from crowdnav_pz.agents.orca import ORCAPolicy
from crowdnav_pz.agents.replay import ReplayMemory
from crowdnav_pz.agents.runfiles import (
    append_text,
    atomic_open,
    check_output_directory,
    holds_files,
    read_json,
    read_torch,
    remove_stale_temporaries,
    sync,
    write_json,
    write_torch,
)
from crowdnav_pz.config import human_name
from crowdnav_pz.faults import fault_point

HUMAN_POLICIES: tuple[str, ...] = ("orca", "linear", "cadrl")
"""Policies that can drive the humans: fixed ``orca`` or ``linear``, or ``cadrl`` (learned
alongside the robot, one learner per human; ORCA during imitation)."""
HUMAN_SHAPING_METHODS: tuple[str, ...] = ("none", "dta", "nrs")
"""Shaping of learned humans (``shaping.SHAPING_METHODS``, repeated: agents does not import
shaping; ``tests/test_learned_humans.py`` checks they agree)."""
HUMAN_CSV_FIELDS: tuple[str, ...] = ("return", "outcome", "loss")
"""Per learned human ``i``, ``episodes.csv`` adds ``human_<i>_<field>`` for each of these."""
_DEFAULT_OMITTED: dict[str, Any] = {"human_shaping": "none"}
"""Settings added after the first release: left out of :meth:`TrainConfig.to_dict` at their
default, so a run without them keeps the bytes (and the resumability) it always had."""
EPSILON_SCHEDULES: tuple[str, ...] = ("paper", "authors")
"""``paper``: 0.5 -> 0.4 linearly over all RL episodes; ``authors``: 0.5 -> 0.1 over 500."""
CSV_COLUMNS: tuple[str, ...] = (
    "episode",
    "outcome",
    "steps",
    "navigation_time",
    "return",
    "epsilon",
    "loss",
    "min_separation",
    "shaping_return",
    "subgoals",
    "potentials",
)
"""Columns of ``episodes.csv``: ``return`` is the unshaped discounted total reward;
``shaping_return`` the sum of the shaping terms F, ``subgoals`` the subgoals achieved and
``potentials`` the shaper's potential table after the episode (JSON; empty without shaping)."""

MAX_REPLAY_BYTES = 16 * 2**30
"""Largest replay memory of a run, all learners together (bytes): it bounds ``capacity``."""
CHECKPOINT_FORMAT = 2
"""Version of ``checkpoint.pt``'s layout (2: the episode rows as CSV text)."""
_PHASE_IL = 1
_PHASE_RL = 2
_PHASE_TEST = 3


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a learning; the defaults are the paper's (SPEC, "CADRL")."""

    seed: int = 0
    """Seed of every generator of the run."""
    episodes: int = 1001
    """RL episodes (>= 0)."""
    il_episodes: int = 300
    """Imitation episodes with an ORCA-driven robot (>= 0)."""
    test_episodes: int = 500
    """Greedy evaluation episodes after learning (>= 1)."""
    il_epochs: int = 50
    """Epochs of SGD over the imitation memory (>= 0)."""
    il_learning_rate: float = 0.01
    """SGD learning rate of imitation (> 0)."""
    il_safety_space: float = 0.15
    """Safety space of the demonstrating ORCA robot (m, >= 0)."""
    rl_learning_rate: float = 0.001
    """SGD learning rate of RL (> 0)."""
    momentum: float = 0.9
    """SGD momentum (in [0, 1))."""
    batch_size: int = 100
    """Batch size of both phases (>= 1)."""
    train_batches: int = 100
    """SGD batches after each RL episode (>= 0)."""
    capacity: int = 100_000
    """Replay memory capacity (>= 1)."""
    target_update: int = 50
    """RL episodes between copies of the network into the target network (>= 1)."""
    gamma: float = 0.9
    """Discount per second at v_pref; per step ``gamma^(dt v_pref)`` (in (0, 1])."""
    epsilon_schedule: str = "paper"
    """Exploration schedule: ``paper`` (0.5 -> 0.4 over all) or ``authors`` (0.5 -> 0.1 / 500)."""
    human: str = "orca"
    """Policy of the humans: ``orca``, ``linear`` or ``cadrl`` (learned, one learner each)."""
    human_shaping: str = "none"
    """Reward shaping of learned humans (``none``, ``dta``, ``nrs``); needs ``human="cadrl"``."""
    human_model: str = "constant_velocity"
    """The robot's lookahead model of the humans: ``constant_velocity`` or ``orca``."""
    constrained_actions: bool = False
    """Headings within +-pi/6 of the current one instead of the full circle."""
    store_timeouts: bool = False
    """Also store timeout episodes (bootstrapped at the truncation); CrowdNav drops them."""
    shaping: str = "none"
    """Reward shaping method (``none``, or one of the ``shaping`` package: ``dta``, ``nrs``)."""
    shaping_options: dict[str, Any] = field(default_factory=dict)
    """Options of the shaping method, every one recorded (the shaper is built from them)."""
    checkpoint_every: int = 20
    """RL episodes between checkpoints (>= 1)."""
    world: CrowdNavConfig = field(default_factory=CrowdNavConfig)
    """The environment."""

    def __post_init__(self) -> None:
        for name, low in (
            ("episodes", 0),
            ("il_episodes", 0),
            ("test_episodes", 1),
            ("il_epochs", 0),
            ("batch_size", 1),
            ("train_batches", 0),
            ("capacity", 1),
            ("target_update", 1),
            ("checkpoint_every", 1),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name}={value!r} must be an integer >= {low}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed={self.seed!r} must be an integer >= 0")
        if isinstance(self.world, CrowdNavConfig):
            learners = 1 + (self.world.num_humans if self.human == "cadrl" else 0)
            item_bytes = (self.world.num_humans * ROTATED_SIZE + 1) * 4 * learners  # float32
            if self.capacity * item_bytes > MAX_REPLAY_BYTES:
                raise ValueError(
                    f"capacity={self.capacity!r} with {self.world.num_humans} human(s) and "
                    f"{learners} learner(s) needs {self.capacity * item_bytes / 2**30:.3g} GiB "
                    f"of replay memory; at most {MAX_REPLAY_BYTES / 2**30:g} GiB (capacity <= "
                    f"{MAX_REPLAY_BYTES // item_bytes})"
                )
        for name in ("il_learning_rate", "rl_learning_rate"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value < np.inf):
                raise ValueError(f"{name}={value!r} must be a finite number > 0")
        if not (0.0 <= self.momentum < 1.0):
            raise ValueError(f"momentum={self.momentum!r} must be in [0, 1)")
        if not (0.0 < self.gamma <= 1.0):
            raise ValueError(f"gamma={self.gamma!r} must be in (0, 1]")
        if not (0.0 <= self.il_safety_space < np.inf):
            raise ValueError(f"il_safety_space={self.il_safety_space!r} must be >= 0 (m)")
        choices = (
            ("epsilon_schedule", EPSILON_SCHEDULES),
            ("human", HUMAN_POLICIES),
            ("human_shaping", HUMAN_SHAPING_METHODS),
            ("human_model", ("constant_velocity", "orca")),
        )
        for name, accepted in choices:
            if getattr(self, name) not in accepted:
                raise ValueError(
                    f"{name} {getattr(self, name)!r} is unknown; accepted: {', '.join(accepted)}"
                )
        if not isinstance(self.shaping, str) or not isinstance(self.shaping_options, dict):
            raise ValueError("shaping must be a method name and shaping_options a dict")
        if not isinstance(self.world, CrowdNavConfig):
            raise ValueError(f"world must be a CrowdNavConfig, got {type(self.world).__name__}")
        if self.human_shaping != "none" and self.human != "cadrl":
            raise ValueError(
                f"human_shaping {self.human_shaping!r} shapes learned humans: it needs "
                f"human='cadrl' (got human={self.human!r})"
            )
        if self.human == "cadrl" and self.world.num_humans < 1:  # the world refuses it today
            raise ValueError("human='cadrl' needs at least one human (num_humans >= 1)")

    def epsilon(self, episode: int) -> float:
        """Exploration rate of RL episode ``episode`` (0-based), CrowdNav's linear decay."""
        if self.epsilon_schedule == "paper":
            start, end, decay = 0.5, 0.4, max(self.episodes, 1)
        else:
            start, end, decay = 0.5, 0.1, 500
        if episode >= decay:
            return end
        return start + (end - start) / decay * episode

    @property
    def step_discount(self) -> float:
        """``gamma^(dt v_pref)``: the robot's discount per step."""
        return self.gamma ** (self.world.time_step * self.world.robot_v_pref)

    @property
    def human_step_discount(self) -> float:
        """``gamma^(dt v_pref_human)``: a learned human's discount per step."""
        return self.gamma ** (self.world.time_step * self.world.human_v_pref)

    @property
    def learned_humans(self) -> tuple[str, ...]:
        """Names of the learned humans (all of them with ``cadrl``, else none)."""
        if self.human != "cadrl":
            return ()
        return tuple(human_name(i) for i in range(self.world.num_humans))

    def to_dict(self) -> dict[str, Any]:
        """Every setting as JSON-ready data (nested dataclasses as dicts); settings added
        later (``human_shaping``) are left out at their default (see ``_DEFAULT_OMITTED``)."""
        data = dataclasses.asdict(self)
        for name, default in _DEFAULT_OMITTED.items():
            if data[name] == default:
                del data[name]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """The inverse of :meth:`to_dict`; a ``ValueError`` on unknown or bad fields."""
        if not isinstance(data, dict):
            raise ValueError(f"training settings must be a JSON object, got {data!r}")
        data = dict(data)
        world = data.pop("world", {})
        if not isinstance(world, dict):
            raise ValueError(f"world must be a JSON object of world settings, got {world!r}")
        world = dict(world)
        reward = world.pop("reward", {})
        if not isinstance(reward, dict):
            raise ValueError(f"world.reward must be a JSON object, got {reward!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown training setting(s): {', '.join(unknown)}")
        try:
            return cls(**data, world=CrowdNavConfig(**world, reward=RewardConfig(**reward)))
        except TypeError as error:
            raise ValueError(f"bad settings: {error}") from None


class TrainingInterrupted(Exception):  # noqa: N818 - it is a stop, not an error
    """Raised after a clean stop (SIGINT) at an episode boundary with a checkpoint written."""


def episode_seed(seed: int, phase: int, episode: int) -> int:
    """The env seed of one episode, derived from the run's seed; independent of history."""
    return int(np.random.SeedSequence([seed, phase, episode]).generate_state(1)[0])


def human_policy(config: TrainConfig) -> ORCAPolicy | LinearPolicy:
    """The fixed policy of the humans (for ``cadrl``: ORCA, what they imitate)."""
    if config.human in ("orca", "cadrl"):
        return ORCAPolicy(time_step=config.world.time_step)
    return LinearPolicy(time_step=config.world.time_step)


def make_policy(config: TrainConfig, network: ValueNetwork) -> CADRLPolicy:
    """The CADRL policy of a run, on ``network``."""
    world = config.world
    return CADRLPolicy(
        network=network,
        time_step=world.time_step,
        gamma=config.gamma,
        reward=world.reward,
        kinematics=world.robot_kinematics,
        constrained=config.constrained_actions,
        human_model=config.human_model,
    )


def make_human_policy(config: TrainConfig, network: ValueNetwork) -> CADRLPolicy:
    """The CADRL policy of a learned human on ``network`` (holonomic, full circle)."""
    world = config.world
    return CADRLPolicy(
        network=network,
        time_step=world.time_step,
        gamma=config.gamma,
        reward=world.reward,
        kinematics="holonomic",
        constrained=False,
        human_model=config.human_model,
    )


def _seed_of(*entropy: int) -> int:
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])


class HumanLearner:
    """The CADRL learner of one learned human (see the module docstring).

    Args:
        config: the run's settings.
        index: the human's index ``i`` (agent ``human_<i>``, env agent index ``1 + i``).
        shaper: its shaping plug-in (``NoShaping`` when None).
    """

    def __init__(self, config: TrainConfig, index: int, shaper: Shaper | None = None) -> None:
        self.config = config
        self.index = index
        self.name = human_name(index)
        self.agent_index = 1 + index
        """Its row in ``env.world_state`` (the robot is row 0)."""
        generator = torch.Generator().manual_seed(_seed_of(config.seed, 0, self.agent_index))
        self.network = ValueNetwork(generator)
        self.target = copy.deepcopy(self.network)
        self.policy = make_human_policy(config, self.network)
        self.learner = ValueLearner(self.network, config.il_learning_rate, config.momentum)
        self.memory = ReplayMemory(config.capacity, config.world.num_humans)
        self.rng = np.random.default_rng(np.random.SeedSequence([config.seed, self.agent_index]))
        self.shaper: Shaper = shaper if shaper is not None else NoShaping()
        self.discount = config.human_step_discount
        """``gamma^(dt v_pref_human)``, per step."""

    def actor(self, epsilon: float = 0.0) -> AgentActor:
        """Its actor for ``play_episode(learned=...)``: epsilon-greedy with its own generator."""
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

    def stores(self, track: AgentTrack) -> bool:
        """Whether its own episode goes to memory (``success``/``collision``, or any with
        ``store_timeouts``)."""
        return track.outcome in ("success", "collision") or self.config.store_timeouts

    def push_demonstration(self, track: AgentTrack) -> None:
        """Imitation: its states with their discounted returns."""
        values = returns_to_go(track.rewards, self.discount)
        self.memory.push(_rotated_holonomic(track.observations), values.astype(np.float32))

    def imitate(self, stop: Callable[[], None], progress: bool) -> None:
        """``il_epochs`` epochs of SGD over its imitation memory (``stop`` may raise)."""
        config = self.config
        self.learner.learning_rate = config.il_learning_rate
        if len(self.memory) == 0:
            return
        for _ in _bar(range(config.il_epochs), progress, f"imitation epochs {self.name}"):
            stop()
            for states, values in self.memory.epoch(self.rng, config.batch_size):
                self.learner.train_batch(states, values)

    def start_reinforcement(self) -> None:
        """At the first RL episode: a fresh optimiser at the RL learning rate (as the robot)."""
        self.learner = ValueLearner(
            self.network, self.config.rl_learning_rate, self.config.momentum
        )

    def learn(self, track: AgentTrack, episode: int) -> list[float]:
        """After RL episode ``episode``: store (if it does), train, update the target.

        Returns:
            the batches' losses (empty while its memory is empty).
        """
        config = self.config
        if self.stores(track):
            self._store_td(track)
        losses = sgd_batches(self.learner, self.memory, self.rng, config)
        if (episode + 1) % config.target_update == 0:
            self.target.load_state_dict(self.network.state_dict())
        return losses

    def _store_td(self, track: AgentTrack) -> None:
        states = _rotated_holonomic(track.observations)
        cut = track.outcome in ("timeout", "truncated")  # store_timeouts only: bootstrap it
        final = _rotated_holonomic(track.final_observation[None]) if cut else None
        targets = td_targets(self.target, states, track.rewards + track.shaping, self.discount,
                             final)  # fmt: skip
        self.memory.push(states, targets)

    def state_dict(self) -> dict[str, Any]:
        """Everything to continue exactly (networks, optimiser, memory, generator, shaper)."""
        return {
            "name": self.name,
            "network": self.network.state_dict(),
            "target": self.target.state_dict(),
            "learner": self.learner.state_dict(),
            "memory": _tensors(self.memory.state_dict()),
            "rng": self.rng.bit_generator.state,
            "shaper": _shaper_state(self.shaper),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; ``ValueError``/``KeyError`` on a mismatch."""
        if state["name"] != self.name:
            raise ValueError(f"learner state of {state['name']!r} given to {self.name!r}")
        self.network.load_state_dict(state["network"])
        self.target.load_state_dict(state["target"])
        self.learner.load_state_dict(state["learner"])
        self.memory.load_state_dict(_arrays(state["memory"]))
        self.rng.bit_generator.state = state["rng"]
        self.shaper.load_state_dict(state["shaper"])


def _rotated_holonomic(observations: np.ndarray) -> np.ndarray:
    return rotate(joint_states(observations), unicycle=False)


def _tensors(state: dict[str, Any]) -> dict[str, Any]:
    return {k: torch.from_numpy(v) if isinstance(v, np.ndarray) else v for k, v in state.items()}


def _arrays(state: dict[str, Any]) -> dict[str, Any]:
    return {k: v.numpy() if isinstance(v, torch.Tensor) else v for k, v in state.items()}


def sgd_batches(
    learner: ValueLearner, memory: ReplayMemory, rng: np.random.Generator, config: TrainConfig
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
    target: ValueNetwork,
    states: np.ndarray,
    rewards: np.ndarray,
    discount: float,
    final_state: np.ndarray | None = None,
) -> np.ndarray:
    """CrowdNav's push-time TD targets of one stored episode, float32 ``(T,)``.

    ``r_t + discount V_target(s_{t+1})`` for every step but the last, whose target is ``r_T``
    alone, or ``r_T + discount V_target(final_state)`` when the episode was cut (a stored
    timeout). ``states`` are the rotated states ``(T, H, 13)``, ``rewards`` the learner's
    rewards (env reward plus shaping) ``(T,)``; ``V`` is the minimum over the humans.
    """
    targets = np.array(rewards, dtype=np.float64)
    if len(states) > 1:
        targets[:-1] += discount * evaluate(target, states[1:]).min(axis=-1)
    if final_state is not None:
        targets[-1] += discount * float(evaluate(target, final_state).min())
    return targets.astype(np.float32)


def shaped_lookahead(
    shaper: Shaper, discount: float
) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """The ``shape_lookahead`` hook of :class:`~crowdnav_pz.agents.cadrl.CADRLPolicy`: ``F =
    discount Phi(s') - Phi(s)`` of candidate next states ``(B, D)``, from the shaper's current
    state."""

    def lookahead(
        observation: np.ndarray, next_observations: np.ndarray, terminal: np.ndarray
    ) -> np.ndarray:
        now = shaper.potential(observation)
        return discount * shaper.potential_batch(next_observations, terminal=terminal) - now

    return lookahead


class Trainer:
    """One learning in one run directory: ``Trainer(config, out).run(resume=...)``.

    ``shaper`` is the plug-in that adds ``F`` to the learner's targets; without one,
    :class:`~crowdnav_pz.agents.episodes.NoShaping` (``F = 0``, and no subgoal bookkeeping, so the
    CSV's ``subgoals`` column is 0). The CLI passes
    ``crowdnav_pz.shaping.make_shaper(config.shaping, ...)``, whose ``none`` method also counts the
    subgoals that plain CADRL happens to achieve. ``human_shapers`` (one per human, with
    ``human="cadrl"``) are the learned humans' plug-ins; ``NoShaping`` for each when None (required
    for ``human_shaping != "none"``).
    """

    def __init__(
        self,
        config: TrainConfig,
        out: Path,
        *,
        shaper: Shaper | None = None,
        progress: bool = True,
        threads: int | None = 1,
        record: Callable[[Any, int], AbstractContextManager[Any] | None] | None = None,
        human_shapers: Sequence[Shaper] | None = None,
    ) -> None:
        self.config = config
        self.record = record
        self.out = Path(out)
        if shaper is None and config.shaping != "none":
            raise ValueError(
                f"shaping {config.shaping!r} needs its shaper (build it with "
                "crowdnav_pz.shaping.make_shaper from the config's shaping and shaping_options)"
            )
        self.shaper: Shaper = shaper if shaper is not None else NoShaping()
        learned = config.learned_humans
        if human_shapers is None and config.human_shaping != "none":
            raise ValueError(
                f"human_shaping {config.human_shaping!r} needs the humans' shapers (build them "
                "with crowdnav_pz.cli.train.build_human_shapers)"
            )
        if human_shapers is not None and len(human_shapers) != len(learned):
            raise ValueError(
                f"{len(human_shapers)} human shaper(s) given for {len(learned)} learned human(s)"
            )
        self.human_learners = [
            HumanLearner(config, i, human_shapers[i] if human_shapers is not None else None)
            for i in range(len(learned))
        ]
        """One learner per learned human (empty unless ``human="cadrl"``)."""
        self.csv_columns = csv_columns(config)
        self.progress = progress
        if threads is not None:
            torch.set_num_threads(threads)
        world = config.world
        self.env = parallel_env(world)
        self.humans = human_policy(config)
        generator = torch.Generator().manual_seed(
            int(np.random.SeedSequence([config.seed, 0]).generate_state(1)[0])
        )
        self.network = ValueNetwork(generator)
        self.target = copy.deepcopy(self.network)
        self.policy = make_policy(config, self.network)
        if config.shaping_options.get("shape_lookahead"):
            self.policy.lookahead_shaping = shaped_lookahead(self.shaper, config.step_discount)
        self.learner = ValueLearner(self.network, config.il_learning_rate, config.momentum)
        self.memory = ReplayMemory(config.capacity, world.num_humans)
        self.rng = np.random.default_rng(config.seed)
        self.rows: list[dict[str, str]] = []
        self.phase = 0
        self._stop_requested = False

    # ------------------------------------------------------------------ files
    @property
    def paths(self) -> dict[str, Path]:
        """The run directory's files."""
        names = ("config.json", "episodes.csv", "checkpoint.pt", "model.pt", "evaluation.json")
        names += tuple(human_model_file(h.index) for h in self.human_learners)
        return {name: self.out / name for name in names}

    def _prepare_directory(self, resume: bool) -> None:
        record = {"crowdnav_pz_version": __version__, "train": self.config.to_dict()}
        config_path = self.paths["config.json"]
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"--out {self.out} exists and is not a directory")
        occupied = holds_files(self.out)  # a killed writer's temporary file does not count
        if occupied and not resume:
            raise ValueError(
                f"--out {self.out} is not empty; pass --resume to continue that run, or "
                "choose another directory"
            )
        if resume and config_path.exists():
            stored = read_json(config_path)
            if not isinstance(stored, dict) or stored.get("train") != record["train"]:
                differing = _differences(
                    stored.get("train") if isinstance(stored, dict) else None, record["train"]
                )
                raise ValueError(
                    f"{config_path} holds another run's settings ({differing}); resume with the "
                    "same settings or choose another --out"
                )
            return
        if occupied:
            raise ValueError(f"{self.out} has no config.json: it is not a run directory")
        check_output_directory(self.out)
        self.out.mkdir(parents=True, exist_ok=True)
        write_json(config_path, record)

    # ------------------------------------------------------------------ checkpoint
    def _checkpoint(self, episode: int) -> None:
        csv_path = self.paths["episodes.csv"]
        if csv_path.exists():  # on disk before the checkpoint that records its rows
            sync(csv_path)
        write_torch(
            self.paths["checkpoint.pt"],
            {
                "format": CHECKPOINT_FORMAT,
                "phase": self.phase,
                "episode": episode,
                "network": self.network.state_dict(),
                "target": self.target.state_dict(),
                "learner": self.learner.state_dict(),
                "memory": {
                    key: torch.from_numpy(value) if isinstance(value, np.ndarray) else value
                    for key, value in self.memory.state_dict().items()
                },
                "rng": self.rng.bit_generator.state,
                # as text: a list of dicts pickles to other bytes after a resume (shared strings)
                "rows": csv_text(self.csv_columns, self.rows),
                "shaper": _shaper_state(self.shaper),
                **(
                    {"humans": [h.state_dict() for h in self.human_learners]}
                    if self.human_learners
                    else {}
                ),
            },
        )

    def _restore(self) -> int:
        """Load the checkpoint if there is one; return the RL episodes already done."""
        path = self.paths["checkpoint.pt"]
        if not path.exists():
            return 0
        state = read_torch(path, _check_checkpoint)
        try:
            self.network.load_state_dict(state["network"])
            self.target.load_state_dict(state["target"])
            self.learner.load_state_dict(state["learner"])
            memory = {
                key: value.numpy() if isinstance(value, torch.Tensor) else value
                for key, value in state["memory"].items()
            }
            self.memory.load_state_dict(memory)
        except (RuntimeError, ValueError, KeyError) as error:
            raise ValueError(f"{path}: does not fit this run ({_one_line(error)})") from None
        self.rng.bit_generator.state = state["rng"]
        self.rows = parse_rows(state["rows"], path)
        check_episodes_csv(self.paths["episodes.csv"], self.csv_columns, self.rows, path)
        try:
            self.shaper.load_state_dict(state["shaper"])
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{path}: shaping state does not fit this run ({error})") from None
        humans = state.get("humans", [])
        if len(humans) != len(self.human_learners):
            raise ValueError(
                f"{path}: holds {len(humans)} learned human(s); this run has "
                f"{len(self.human_learners)}"
            )
        for learner, saved in zip(self.human_learners, humans, strict=True):
            try:
                learner.load_state_dict(saved)
            except (RuntimeError, ValueError, KeyError, TypeError) as error:
                raise ValueError(
                    f"{path}: state of {learner.name} does not fit this run ({_one_line(error)})"
                ) from None
        self.phase = int(state["phase"])
        return int(state["episode"])

    def _write_csv(self) -> None:
        with atomic_open(self.paths["episodes.csv"]) as handle:
            handle.write(csv_text(self.csv_columns, self.rows))

    # ------------------------------------------------------------------ phases
    def run(self, resume: bool = False) -> dict[str, Any]:
        """Imitation, RL, evaluation; returns the evaluation metrics."""
        self._prepare_directory(resume)
        evaluation_path = self.paths["evaluation.json"]
        if resume and evaluation_path.exists():
            return read_json(evaluation_path)
        done = self._restore() if resume else 0
        remove_stale_temporaries(self.out)  # left by a writer killed before its rename
        previous = _install_sigint(self._request_stop)
        try:
            if self.phase < _PHASE_IL:
                self.imitate()
                self.phase = _PHASE_IL
                self.target.load_state_dict(self.network.state_dict())
                for human in self.human_learners:
                    human.target.load_state_dict(human.network.state_dict())
                self._checkpoint(0)
            if self.phase < _PHASE_RL:
                self.reinforce(start=done)
                self.phase = _PHASE_RL
                write_torch(self.paths["model.pt"], self.network.state_dict())
                for human in self.human_learners:
                    write_torch(
                        self.paths[human_model_file(human.index)], human.network.state_dict()
                    )
                self._checkpoint(self.config.episodes)
            self._stop_if_requested("before evaluation; --resume runs it")
            self._close_recorder()
            metrics = self.test()
        finally:
            self._close_recorder()
            _restore_sigint(previous)
        record = {"crowdnav_pz_version": __version__, **metrics}
        write_json(evaluation_path, record)
        return record

    def imitate(self) -> None:
        """Imitation learning from ORCA demonstrations (see the module docstring)."""
        config = self.config
        world = config.world
        demonstrator = ORCAPolicy(time_step=world.time_step, safety_space=config.il_safety_space)

        def robot(observation: np.ndarray, _: np.ndarray) -> np.ndarray:
            velocity = demonstrator.act(observation)
            return self.policy.to_action(velocity, observation)

        demonstrations = EpisodeCache()  # ORCA demonstrations are deterministic
        track = config.learned_humans  # the humans are ORCA here: their own demonstrations
        for episode in _bar(range(config.il_episodes), self.progress, "imitation episodes"):
            self._stop_if_requested("during imitation; --resume restarts imitation")
            seed = episode_seed(config.seed, _PHASE_IL, episode)
            played = demonstrations.play(self.env, robot, self.humans, seed, track=track)
            if played.outcome in ("success", "collision") or config.store_timeouts:
                values = returns_to_go(played.rewards, config.step_discount)
                self.memory.push(self._rotated(played.observations), values.astype(np.float32))
            for human in self.human_learners:
                if human.stores(played.humans[human.name]):
                    human.push_demonstration(played.humans[human.name])
        self.learner.learning_rate = config.il_learning_rate
        if len(self.memory):
            for _ in _bar(range(config.il_epochs), self.progress, "imitation epochs"):
                fault_point("imitation.epoch")
                self._stop_if_requested("during imitation; --resume restarts imitation")
                for states, values in self.memory.epoch(self.rng, config.batch_size):
                    self.learner.train_batch(states, values)
        for human in self.human_learners:
            human.imitate(
                lambda: self._stop_if_requested("during imitation; --resume restarts imitation"),
                self.progress,
            )

    def reinforce(self, start: int = 0) -> None:
        """RL episodes ``start .. episodes - 1`` (see the module docstring)."""
        config = self.config
        if start == 0:
            self._reset_optimiser()
            for human in self.human_learners:
                human.start_reinforcement()
            self.rows = []
        self.learner.learning_rate = config.rl_learning_rate
        self._write_csv()  # exactly the rows up to the checkpoint
        bar = _bar(
            range(start, config.episodes),
            self.progress,
            "RL episodes",
            total=config.episodes,
            initial=start,
        )
        successes: list[bool] = [row["outcome"] == "success" for row in self.rows][-100:]
        for episode in bar:
            epsilon = config.epsilon(episode)

            def robot(
                observation: np.ndarray, world_state: np.ndarray, eps: float = epsilon
            ) -> np.ndarray:
                return self.policy.act(
                    observation, epsilon=eps, rng=self.rng, world_state=world_state
                )

            learned = {h.name: h.actor(epsilon) for h in self.human_learners}
            played = self._play_rl(robot, episode, learned)
            if played.outcome in ("success", "collision") or config.store_timeouts:
                self._store_td(played)
            losses = sgd_batches(self.learner, self.memory, self.rng, config)
            if (episode + 1) % config.target_update == 0:
                self.target.load_state_dict(self.network.state_dict())
            row = _row(episode, played, epsilon, losses, config, self.shaper.summary())
            for human in self.human_learners:
                track = played.humans[human.name]
                row.update(_human_row(human, track, human.learn(track, episode)))
            fault_point("rl.episode")
            self.rows.append(row)
            append_text(self.paths["episodes.csv"], csv_text(self.csv_columns, [row], header=False))
            successes = [*successes[-99:], played.outcome == "success"]
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(
                    eps=f"{epsilon:.3f}", success=f"{np.mean(successes):.2f}", ret=row["return"][:7]
                )
            finished = episode + 1
            if finished % config.checkpoint_every == 0 or self._stop_requested:
                self._checkpoint(finished)
            if self._stop_requested and finished < config.episodes:
                raise TrainingInterrupted(
                    f"stopped after RL episode {finished} of {config.episodes}; a checkpoint is in "
                    f"{self.paths['checkpoint.pt']}: continue with --resume"
                )

    def _play_rl(
        self,
        robot: Callable[[np.ndarray, np.ndarray], np.ndarray],
        episode: int,
        learned: dict[str, AgentActor] | None = None,
    ) -> Episode:
        """One RL episode, through the recorder when it asks for this one."""
        seed = episode_seed(self.config.seed, _PHASE_RL, episode)
        recording = self.record(self.env, episode) if self.record is not None else None
        extra: dict[str, Any] = {}
        if learned:
            extra = {
                "learned": learned,
                "human_shapers": {h.name: h.shaper for h in self.human_learners},
            }
        if recording is None:
            return play_episode(self.env, robot, self.humans, seed, self.shaper, **extra)
        with recording as env:
            policy = self.policy

            def annotate(values: dict[str, float]) -> None:
                env.annotate(**values, value=policy.last_value)

            return play_episode(env, robot, self.humans, seed, self.shaper, annotate, **extra)

    def test(self, episodes: int | None = None) -> dict[str, Any]:
        """Greedy evaluation episodes, no learning; SPEC's metrics (and the humans')."""
        config = self.config
        count = config.test_episodes if episodes is None else episodes
        return evaluate_policy(
            self.policy,
            config,
            count,
            self.progress,
            self.humans,
            self.env,
            learned={h.name: h.policy for h in self.human_learners},
        )

    # ------------------------------------------------------------------ helpers
    def _rotated(self, observations: np.ndarray) -> np.ndarray:
        unicycle = self.config.world.robot_kinematics == "unicycle"
        return rotate(joint_states(observations), unicycle=unicycle)

    def _store_td(self, played: Episode) -> None:
        states = self._rotated(played.observations)
        cut = played.outcome == "timeout"  # only when store_timeouts: bootstrap the truncation
        final = self._rotated(played.final_observation[None]) if cut else None
        targets = td_targets(self.target, states, played.rewards + played.shaping,
                             self.config.step_discount, final)  # fmt: skip
        self.memory.push(states, targets)

    def _reset_optimiser(self) -> None:
        self.learner = ValueLearner(
            self.network, self.config.rl_learning_rate, self.config.momentum
        )

    def _close_recorder(self) -> None:
        """Let a recorder that keeps files open across episodes (``close()``) write them."""
        close = getattr(self.record, "close", None)
        if close is not None:
            close()

    def _request_stop(self) -> None:
        self._stop_requested = True

    def _stop_if_requested(self, where: str) -> None:
        if self._stop_requested:
            raise TrainingInterrupted(f"stopped {where}")


def evaluate_policy(
    policy: CADRLPolicy,
    config: TrainConfig,
    episodes: int,
    progress: bool = False,
    humans: ORCAPolicy | LinearPolicy | None = None,
    env: Any = None,
    *,
    reuse: bool = True,
    learned: dict[str, CADRLPolicy] | None = None,
) -> dict[str, Any]:
    """``episodes`` greedy test episodes of ``policy`` in ``config.world``; SPEC's metrics.

    ``learned`` holds the learned humans' policies by name (they act greedily); then the
    metrics get ``humans``: per human its outcome rates and total reward (its discounted
    unshaped return over its own steps, at its own step discount), see :func:`human_metrics`.

    Greedy CADRL, the humans' policy and the env are deterministic and memoryless, so an
    episode is a function of its start state: with ``reuse`` (default), an episode whose
    start (the env's full state after ``reset``) equals an earlier one's is not replayed but
    counted again. In the paper's fixed world all 500 test episodes are one episode played
    once; the metrics are identical to replaying every one (``reuse=False``, tested).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be an integer >= 1")
    env = env if env is not None else parallel_env(config.world)
    humans = humans if humans is not None else human_policy(config)

    def robot(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
        return policy.act(observation, world_state=world_state)

    actors = greedy_actors(learned or {})
    cache = EpisodeCache()
    played = []
    for k in _bar(range(episodes), progress, "test episodes"):
        fault_point("evaluation.episode")
        seed = episode_seed(config.seed, _PHASE_TEST, k)
        played.append(
            cache.play(env, robot, humans, seed, learned=actors)
            if reuse
            else play_episode(env, robot, humans, seed, learned=actors)
        )
    metrics = summarise(
        played, config.step_discount, config.world.time_step, config.world.reward.discomfort_dist
    )
    if actors:
        metrics["humans"] = human_metrics(played, config.human_step_discount)
    return metrics


def greedy_actors(policies: dict[str, CADRLPolicy]) -> dict[str, AgentActor]:
    """Greedy actors of learned humans by name (``agent_index`` from the name)."""
    names = sorted(policies)

    def actor(policy: CADRLPolicy, agent_index: int) -> AgentActor:
        def act(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
            return policy.act(observation, world_state=world_state, agent_index=agent_index)

        return act

    return {name: actor(policies[name], 1 + int(name.rsplit("_", 1)[1])) for name in names}


def human_metrics(played: list[Episode], discount: float) -> dict[str, dict[str, float]]:
    """Per tracked human: the share of episodes of each outcome (``<outcome>_rate`` for each of
    ``HUMAN_OUTCOMES``) and ``total_reward``, its mean discounted return over its own steps."""
    result: dict[str, dict[str, float]] = {}
    for name in sorted(played[0].humans):
        tracks = [episode.humans[name] for episode in played]
        outcomes = [track.outcome for track in tracks]
        result[name] = {
            **{f"{o}_rate": outcomes.count(o) / len(tracks) for o in HUMAN_OUTCOMES},
            "total_reward": float(np.mean([discounted(t.rewards, discount) for t in tracks])),
        }
    return result


def load_run(run_dir: Path) -> tuple[TrainConfig, CADRLPolicy]:
    """The settings and the trained greedy policy of a finished run directory."""
    run_dir = Path(run_dir)
    config, _ = load_run_config(run_dir)
    network = ValueNetwork()
    state = read_torch(run_dir / "model.pt", _check_model)
    try:
        network.load_state_dict(state)
    except RuntimeError as error:
        raise ValueError(
            f"{run_dir / 'model.pt'}: does not fit the value network ({_one_line(error)})"
        ) from None
    return config, make_policy(config, network)


def load_run_config(run_dir: Path) -> tuple[TrainConfig, dict[str, Any]]:
    """The settings of a run directory and its whole ``config.json`` record (checksum checked)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such run directory")
    path = run_dir / "config.json"
    record = read_json(path)
    if "train" not in record:
        raise ValueError(f"{path}: not a crowdnav-pz run configuration")
    try:
        return TrainConfig.from_dict(record["train"]), record
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: bad settings ({error})") from None


def load_human_policies(run_dir: Path, config: TrainConfig) -> dict[str, CADRLPolicy]:
    """The learned humans' greedy policies of a finished run, by name (empty without)."""
    policies: dict[str, CADRLPolicy] = {}
    for index, name in enumerate(config.learned_humans):
        path = Path(run_dir) / human_model_file(index)
        network = ValueNetwork()
        try:
            network.load_state_dict(read_torch(path, _check_model))
        except RuntimeError as error:
            raise ValueError(
                f"{path}: does not fit the value network ({_one_line(error)})"
            ) from None
        policies[name] = make_human_policy(config, network)
    return policies


def human_model_file(index: int) -> str:
    """The file name of learned human ``index``'s value network: ``model_human_<i>.pt``."""
    return f"model_human_{index}.pt"


def csv_columns(config: TrainConfig) -> tuple[str, ...]:
    """The columns of a run's ``episodes.csv``: :data:`CSV_COLUMNS`, then per learned human
    ``human_<i>_return``, ``human_<i>_outcome``, ``human_<i>_loss``."""
    extra = tuple(f"{name}_{k}" for name in config.learned_humans for k in HUMAN_CSV_FIELDS)
    return CSV_COLUMNS + extra


def _human_row(human: HumanLearner, track: AgentTrack, losses: list[float]) -> dict[str, str]:
    return {
        f"{human.name}_return": repr(discounted(track.rewards, human.discount)),
        f"{human.name}_outcome": track.outcome,
        f"{human.name}_loss": repr(float(np.mean(losses))) if losses else "",
    }


def _row(
    episode: int,
    played: Episode,
    epsilon: float,
    losses: list[float],
    config: TrainConfig,
    shaping: dict[str, Any],
) -> dict[str, str]:
    world = config.world
    return {
        "episode": str(episode),
        "outcome": played.outcome,
        "steps": str(played.steps),
        "navigation_time": repr(played.steps * world.time_step),
        "return": repr(discounted(played.rewards, config.step_discount)),
        "epsilon": repr(epsilon),
        "loss": repr(float(np.mean(losses))) if losses else "",
        "min_separation": repr(float(played.d_min.min())),
        "shaping_return": repr(float(played.shaping.sum())),
        "subgoals": str(int(shaping.get("subgoals", 0))),
        "potentials": json.dumps([float(v) for v in shaping.get("values", [])]),
    }


def csv_text(columns: Sequence[str], rows: Sequence[dict[str, str]], *, header: bool = True) -> str:
    """``episodes.csv`` holding ``rows`` under the header ``columns`` (``header=False``: the
    rows only, to append)."""
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    if header:
        writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def parse_rows(text: str, source: Path) -> list[dict[str, str]]:
    """The rows of :func:`csv_text` output, as dicts of strings; a ``ValueError`` naming
    ``source`` when they are not CSV."""
    try:
        return list(csv.DictReader(io.StringIO(text, newline="")))
    except csv.Error as error:
        raise ValueError(f"{source}: its episode rows are not CSV ({error})") from None


def check_episodes_csv(
    path: Path, columns: Sequence[str], rows: Sequence[dict[str, str]], checkpoint: Path
) -> None:
    """Refuse, with a ``ValueError`` naming ``path``, an ``episodes.csv`` that does not begin
    with exactly the ``rows`` that ``checkpoint`` records.

    After them it may hold whole rows of the episodes after the checkpoint (a resume replays
    and rewrites those) and a cut-off last line. A missing file is fine: the resume rewrites it
    from the checkpoint. The file is never changed here.
    """
    if not path.exists():
        return
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"{path}: not readable ({error})") from None
    expected = csv_text(columns, rows)
    remedy = f"it is left as it is; move it away and --resume rewrites it from {checkpoint.name}"
    if not text.startswith(expected):
        lines, wanted = text.split("\n"), expected.split("\n")
        line = next(
            (i for i, (a, b) in enumerate(zip(lines, wanted, strict=False)) if a != b),
            min(len(lines), len(wanted)) - 1,
        )
        where = "its header" if line == 0 else f"line {line + 1}"
        raise ValueError(
            f"{path}: {where} differs from the {len(rows)} row(s) recorded in {checkpoint} "
            f"(the file is truncated, damaged or edited); {remedy}"
        )
    *whole, _ = text[len(expected) :].split("\n")  # the last piece: "" or a cut-off row
    try:
        parsed = list(csv.reader(whole))
    except csv.Error as error:
        raise ValueError(
            f"{path}: not CSV after the checkpoint's rows ({error}); {remedy}"
        ) from None
    for offset, line in enumerate(parsed):
        episode = str(len(rows) + offset)
        if len(line) != len(columns) or line[0] != episode:
            raise ValueError(
                f"{path}: line {len(rows) + offset + 2} is not the row of episode {episode} "
                f"(the file is damaged or edited); {remedy}"
            )


def read_episodes(run_dir: Path) -> list[dict[str, str]]:
    """The rows of a finished run's ``episodes.csv``, checked against its ``checkpoint.pt``
    (which records every row): a ``ValueError`` naming the file on any difference."""
    run_dir = Path(run_dir)
    path, checkpoint = run_dir / "episodes.csv", run_dir / "checkpoint.pt"
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    config, _ = load_run_config(run_dir)
    columns = csv_columns(config)
    rows = parse_rows(read_torch(checkpoint, _check_checkpoint)["rows"], checkpoint)
    check_episodes_csv(path, columns, rows, checkpoint)
    if path.stat().st_size != len(csv_text(columns, rows).encode("utf-8")):
        raise ValueError(
            f"{path}: holds rows after the {len(rows)} recorded in {checkpoint}: the run is not "
            "finished, or the file was edited"
        )
    return rows


def _check_checkpoint(data: Any) -> str | None:
    keys = {
        "format",
        "phase",
        "episode",
        "network",
        "target",
        "learner",
        "memory",
        "rng",
        "rows",
        "shaper",
    }
    if not isinstance(data, dict) or not keys <= set(data):
        return "not a crowdnav-pz training checkpoint (missing fields)"
    if data["format"] != CHECKPOINT_FORMAT:
        return (
            f"checkpoint format {data['format']!r} is not supported (expected "
            f"{CHECKPOINT_FORMAT}; format 1 came from development versions before it)"
        )
    if not isinstance(data["rows"], str):
        return "its episode rows are not CSV text"
    return None


def _check_model(data: Any) -> str | None:
    if not isinstance(data, dict) or not all(isinstance(v, torch.Tensor) for v in data.values()):
        return "not a value-network state dict"
    return None


def _one_line(error: BaseException) -> str:
    """``error``'s text on one line (torch's state-dict errors span several)."""
    return " ".join(str(error).split())


def _differences(stored: Any, wanted: dict[str, Any]) -> str:
    if not isinstance(stored, dict):
        return "no settings"
    keys = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    return ", ".join(f"{k}: {stored.get(k)!r} there, {wanted.get(k)!r} here" for k in keys[:3])


def _shaper_state(shaper: Shaper) -> Any:
    return shaper.state_dict()


def _bar(iterable: Any, enabled: bool, description: str, **kwargs: Any) -> Any:
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(
        iterable, desc=description, leave=False, file=sys.stderr, dynamic_ncols=True, **kwargs
    )


def _install_sigint(callback: Callable[[], None]) -> Any:
    try:
        return signal.signal(signal.SIGINT, lambda signum, frame: callback())
    except ValueError:  # not the main thread: no handler, SIGINT stays the default
        return None


def _restore_sigint(previous: Any) -> None:
    if previous is not None:
        signal.signal(signal.SIGINT, previous)
