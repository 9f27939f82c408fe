"""Many CrowdNav worlds stepped in one call: the native batched form of the parallel env.

``CrowdNavVectorEnv(num_envs, **world)`` holds ``N`` independent worlds of one configuration
(any scenario, 1 .. 1000 humans, holonomic or unicycle robot, any reward preset) as arrays,
and steps all of their agents with one call of the same pure functions the single env
composes (:func:`crowdnav_pz.transition.world_step`), by the same rules for actions,
outcomes and each agent's end (:mod:`crowdnav_pz.episode`): no second copy of either. Every
agent acts, robot first; the robot's Gymnasium vector env with ORCA humans is
``gymnasium.make_vec("crowdnav_pz/RobotNav-v0", num_envs=N)``
(:class:`crowdnav_pz.agents.views.vector_envs.RobotNavVectorEnv`), built on this one.

Arrays (``N`` worlds, ``A = 1 + num_humans`` agents, ``D = 9 + 5 num_humans``)
-----------------------------------------------------------------------------
* ``reset(seed=s)`` -> ``(observations (N, A, D) float32, infos)``; world ``i`` is seeded
  with ``s + i`` (as Gymnasium's ``SyncVectorEnv``), or with ``seed[i]`` for a list.
* ``step(actions)``: ``actions`` ``(N, A, 2)``, any real dtype, every agent's action as the
  single env takes it (``(vx, vy)`` m/s, or the unicycle robot's ``(v, rotation)``).
  Returns ``(observations (N, A, D) float32, rewards (N, A) float64, terminations (N, A)
  bool, truncations (N, A) bool, infos)``.
* Entries of agents that did not act in the step (finished earlier, or their world was
  reset by this call) are reward 0, not terminated, not truncated; ``infos["acted"]`` tells
  which did. The actions of agents that are not live (``infos["live"]`` of the previous
  call) are ignored, NaN included; the others must be finite (``ValueError`` naming the
  world and agent otherwise).

World ``i``'s observations, rewards, flags and infos equal, bit for bit, those of
``crowdnav_pz.parallel_env(**world)`` reset with seed ``s + i`` and given the same actions,
across its episodes (tested): a human that reaches its goal is terminated on that step,
stops and stays as a standing disc (``acted`` false from then on); the episode ends for every
agent when the robot's does.

Autoreset (Gymnasium 1.x's modes, ``gymnasium.vector.AutoresetMode``)
----------------------------------------------------------------------
* ``NEXT_STEP`` (default, Gymnasium's default): the step that ends world ``i``'s episode
  returns its final observations; the next ``step()`` ignores world ``i``'s actions, resets
  it (its generator goes on: the next layout is the single env's next ``reset()``) and
  returns its first observations with reward 0 and no flag set (``infos["autoreset"][i]``).
* ``SAME_STEP``: world ``i`` is reset within the step that ends it; the returned
  observations and infos are the new episode's first, the final ones are in
  ``infos["final_obs"][i]`` and ``infos["final_info"]`` (arrays of the step's infos; masks
  ``infos["_final_obs"]``, ``infos["_final_info"]``); rewards and flags are the final step's.

Infos (arrays over worlds and agents)
-------------------------------------
* ``outcome`` int8 ``(N,)``: index of the robot's outcome in ``crowdnav_pz.OUTCOMES``
  (``success``, ``collision``, ``timeout``) on the step that ends the episode, else -1;
* ``d_min`` ``(N, A)``: closest separation during the step (m, ``inf`` without neighbours);
* ``reached_goal`` ``(N, A)``; ``collisions`` ``(N, A, A)`` bool (``[i, a, b]``: agent ``a``
  overlapped agent ``b``);
* ``reward_goal``, ``reward_collision``, ``reward_discomfort`` ``(N, A)``: the reward's terms
  (flat keys, as :class:`crowdnav_pz.wrappers.NumericInfos` names them: consumers such as
  TorchRL turn infos into tensors);
* ``acted`` ``(N, A)``; ``live`` ``(N, A)``: the agents whose actions the next ``step()`` uses;
* ``episode_steps`` int ``(N,)``: steps of each world's current episode;
* ``autoreset`` ``(N,)`` (``NEXT_STEP``).

The arrays are new on every call.

numpy and gymnasium only, like the rest of :mod:`crowdnav_pz`; no rendering (record single
episodes with the single env).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode

from crowdnav_pz import episode
from crowdnav_pz.config import CrowdNavConfig
from crowdnav_pz.episode import REWARD_TERMS as REWARD_TERMS  # re-exported: its public home
from crowdnav_pz.episode import (
    AgentTable,
    WorldArrays,
    agent_end,
    build_config,
    codes_terminate,
    commands_from_array,
    outcome_codes,
    outcome_conditions,
    rest_d_min,
    step_world,
)
from crowdnav_pz.numbers import INTEGERS, bounded_int, check_int
from crowdnav_pz.observation import observation_index
from crowdnav_pz.transition import start_state

MAX_WORLDS = 1_000_000
"""Largest ``num_envs`` accepted."""
AUTORESET_MODES: tuple[AutoresetMode, ...] = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
"""Autoreset modes the vector envs implement."""


def check_autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """``mode`` as an :class:`~gymnasium.vector.AutoresetMode` of :data:`AUTORESET_MODES`
    (the enum or its value, ``"NextStep"``/``"SameStep"``).

    Raises:
        ValueError: naming the mode and the accepted ones.
    """
    try:
        value = AutoresetMode(mode)
    except ValueError:
        value = None
    if value not in AUTORESET_MODES:
        accepted = ", ".join(f"AutoresetMode.{m.name} ({m.value!r})" for m in AUTORESET_MODES)
        raise ValueError(f"autoreset_mode={mode!r} is not supported; accepted: {accepted}")
    return value


def _copy(infos: dict[str, Any]) -> dict[str, Any]:
    """A copy of a step's infos (every value an array)."""
    return {key: value.copy() for key, value in infos.items()}


def world_seeds(seed: int | Sequence[int | None] | None, num_envs: int) -> list[int | None]:
    """One seed per world: ``seed + i`` for an int (Gymnasium's rule), the list itself, or
    ``None`` for all (fresh entropy).

    Raises:
        ValueError: a negative or non-integer seed, or a list of another length.
    """
    if seed is None:
        return [None] * num_envs
    number = bounded_int(seed, types=INTEGERS)
    if number is not None:
        if number < 0:
            raise ValueError(f"seed={seed!r} must be an integer >= 0 (or a list, or None)")
        return [number + i for i in range(num_envs)]
    if isinstance(seed, Sequence) and not isinstance(seed, str | bytes):
        if len(seed) != num_envs:
            raise ValueError(
                f"seed is a list of {len(seed)} seeds; expected one per world ({num_envs})"
            )
        for value in seed:
            if value is not None and bounded_int(value, 0, types=INTEGERS) is None:
                raise ValueError(f"seed list holds {value!r}; accepted: integers >= 0 or None")
        return [None if value is None else int(value) for value in seed]
    raise ValueError(f"seed={seed!r} must be an integer >= 0, a list of them, or None")


class CrowdNavVectorEnv:
    """``N`` CrowdNav worlds, every agent acting, stepped in one call (see the module docstring).

    Args:
        num_envs: ``N``, 1 .. 1e6.
        config: a :class:`~crowdnav_pz.CrowdNavConfig`; the defaults are the paper's world.
        max_cycles: steps before truncation, as for ``crowdnav_pz.parallel_env``.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP``.
        **overrides: any ``CrowdNavConfig`` field by name (``num_humans=5``, ...).

    Raises:
        ValueError: naming the bad argument and its accepted range.
    """

    def __init__(
        self,
        num_envs: int,
        config: CrowdNavConfig | None = None,
        *,
        max_cycles: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **overrides: Any,
    ) -> None:
        check_int("num_envs", num_envs, 1, MAX_WORLDS, unit="worlds")
        self.num_envs = int(num_envs)
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        self.render_mode = None  # no rendering: record single episodes with the single env
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        self.config = config = build_config(config, max_cycles, overrides)
        self._agents = agents = AgentTable.from_config(config)  # the single env's, as arrays
        self.possible_agents: list[str] = list(agents.names)
        self.num_agents = len(agents)
        self._observation_space = episode.observation_space(config)
        self._action_spaces = episode.action_spaces(config)
        self.state_space = episode.state_space(self._observation_space, self.num_agents)
        self._index = observation_index(self.num_agents)
        shape = (self.num_envs, self.num_agents)
        self._world = WorldArrays(shape)
        self._state = self._world.full
        self._finished = np.ones(shape, dtype=bool)
        self._ended = np.zeros(self.num_envs, dtype=bool)  # NEXT_STEP: reset on the next step
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._rngs: list[np.random.Generator] = []
        self._has_reset = False
        self._fixed_layout = config.layout.fixed_sample(
            config.num_humans,
            config.robot_radius,
            config.human_radius,
            config.reward.discomfort_dist,
        )

    # ------------------------------------------------------------------ spaces
    @property
    def single_observation_space(self) -> gymnasium.spaces.Box:
        """Every agent's observation space in one world, ``Box((D,), float32)``."""
        return self._observation_space

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The observation space of ``agent`` in one world (the single env's)."""
        self._agents.agent_index(agent)
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """The action space of ``agent`` in one world (the single env's)."""
        return self._action_spaces[self.possible_agents[self._agents.agent_index(agent)]]

    @property
    def np_random(self) -> list[np.random.Generator]:
        """The worlds' generators, one per world (the only randomness: the scenario's draws)."""
        return list(self._rngs)

    @property
    def world_state(self) -> np.ndarray:
        """A copy of every world's full state, float64 ``(N, A, 9)``, robot first."""
        return self._state.copy()

    @property
    def episode_steps(self) -> np.ndarray:
        """Steps of each world's current episode, int ``(N,)`` (a copy)."""
        return self._steps.copy()

    # ------------------------------------------------------------------ API
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in every world; world ``i`` is seeded with ``seed + i``.

        Returns:
            ``(observations (N, A, D) float32, infos)``; ``infos`` as after a step (``d_min``
            at rest, ``live`` all true, ``outcome`` -1).

        Raises:
            ValueError: on a bad seed, or any ``options`` (custom layouts are the single
                env's: ``reset(options={"starts": ..., "goals": ...})``).
        """
        if options:
            raise ValueError(
                f"reset(options={options!r}) is not supported by the vector env; custom "
                "starts and goals are the single env's (crowdnav_pz.parallel_env)"
            )
        seeds = world_seeds(seed, self.num_envs)
        if not self._rngs:
            self._rngs = [seeding.np_random(value)[0] for value in seeds]
        else:  # a world without a seed keeps its generator going, as SyncVectorEnv's envs do
            for i, value in enumerate(seeds):
                if value is not None:
                    self._rngs[i] = seeding.np_random(value)[0]
        everyone = np.arange(self.num_envs)
        self._reset_worlds(everyone)
        self._ended[:] = False  # a pending NEXT_STEP autoreset is done by this reset
        self._has_reset = True
        shape = (self.num_envs, self.num_agents)
        zero = np.zeros(shape)
        infos = {
            "outcome": np.full(self.num_envs, -1, dtype=np.int8),
            "d_min": rest_d_min(self._world.position, self._agents),
            "reached_goal": np.zeros(shape, dtype=bool),
            "collisions": np.zeros((*shape, self.num_agents), dtype=bool),
            **{f"reward_{term}": zero.copy() for term in REWARD_TERMS},
            "acted": np.zeros(shape, dtype=bool),
            "live": np.ones(shape, dtype=bool),
            "episode_steps": self._steps.copy(),
        }
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            infos["autoreset"] = np.zeros(self.num_envs, dtype=bool)
        return self._observations(), infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every world by one step of ``dt`` (see the module docstring).

        Raises:
            ValueError: before ``reset()``, or for actions of another shape, a non-real
                dtype, or a non-finite value for a live agent (naming world and agent).
        """
        if not self._has_reset:
            raise ValueError("step() was called before reset(); call reset() first")
        config = self.config
        restarting = self._ended.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        live = ~self._finished
        command = commands_from_array(actions, live, self._agents)
        step = step_world(self._world, command, self._agents, config)
        self._steps += 1

        d_min, arrived, terms = step.d_min, step.reached_goal, step.terms
        outcome = outcome_codes(
            outcome_conditions(d_min[:, 0], arrived[:, 0], self._steps, config.max_steps)
        )
        episode_over = outcome >= 0
        parked, terminated, truncated = agent_end(
            episode_over[:, None], codes_terminate(outcome)[:, None], arrived, d_min
        )
        at_goal = live & parked
        terminations = live & terminated
        truncations = live & truncated
        total = terms.goal + terms.collision + terms.discomfort + 0.0
        rewards = np.where(live, total, 0.0)
        reward_terms = {
            f"reward_{name}": np.where(live, value + 0.0, 0.0)  # + 0.0: report 0, never -0.0
            for name, value in zip(REWARD_TERMS, terms, strict=True)
        }
        self._finished |= at_goal
        self._finished[episode_over] = True
        observations = self._observations()
        infos: dict[str, Any] = {
            "outcome": outcome,
            "d_min": d_min,
            "reached_goal": arrived,
            "collisions": step.separation < 0.0,
            **reward_terms,
            "acted": live,
            "episode_steps": self._steps.copy(),
        }

        if restarting is not None:  # NEXT_STEP: the worlds that ended last call start over
            self._ended = episode_over
            if restarting.any():
                self._restart(restarting, observations, infos)
                rewards[restarting] = 0.0
                terminations[restarting] = False
                truncations[restarting] = False
                self._ended = episode_over & ~restarting
            infos["autoreset"] = restarting
        elif episode_over.any():  # SAME_STEP: the ended worlds start over now
            infos["live"] = ~self._finished  # the step's own, kept in final_info
            infos["final_info"] = _copy(infos)
            infos["_final_info"] = episode_over.copy()
            infos["final_obs"] = observations.copy()
            infos["_final_obs"] = episode_over.copy()
            self._restart(episode_over, observations, infos)
        infos["live"] = ~self._finished
        infos["episode_steps"] = self._steps.copy()
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        """Nothing to release."""

    # ------------------------------------------------------------------ helpers
    def _restart(self, worlds: np.ndarray, observations: np.ndarray, infos: dict[str, Any]) -> None:
        """Reset ``worlds`` (bool ``(N,)``); their entries of ``observations`` and ``infos``
        become a reset's (first observations, ``d_min`` at rest, nothing acted)."""
        which = np.flatnonzero(worlds)
        self._reset_worlds(which)
        observations[which] = self._observations(which)
        infos["d_min"] = infos["d_min"].copy()  # the step's arrays may be final_info's
        infos["d_min"][which] = rest_d_min(self._world.position[which], self._agents)
        for key in ("reached_goal", "collisions", "acted"):
            infos[key] = infos[key].copy()
            infos[key][which] = False
        infos["outcome"] = infos["outcome"].copy()
        infos["outcome"][which] = -1
        for term in REWARD_TERMS:
            key = f"reward_{term}"
            infos[key] = np.where(worlds[:, None], 0.0, infos[key])

    def _reset_worlds(self, which: np.ndarray) -> None:
        """Draw new starts and goals for the worlds ``which`` (indices), as the single env's
        ``reset()`` (each from its own generator, in index order)."""
        config = self.config
        if self._fixed_layout is not None:
            starts, goals = self._fixed_layout
            starts = np.broadcast_to(starts, (len(which), *starts.shape))
            goals = np.broadcast_to(goals, (len(which), *goals.shape))
        else:
            layout = config.layout
            drawn = [
                layout.sample(
                    self._rngs[i],
                    config.num_humans,
                    config.robot_radius,
                    config.human_radius,
                    config.reward.discomfort_dist,
                )
                for i in which.tolist()
            ]
            starts = np.stack([pair[0] for pair in drawn])
            goals = np.stack([pair[1] for pair in drawn])
        self._state[which] = start_state(starts, goals, self._agents.radius, self._agents.v_pref)
        self._finished[which] = False
        self._steps[which] = 0

    def _observations(self, which: np.ndarray | None = None) -> np.ndarray:
        """Every agent's observation, float32 ``(N, A, D)`` (or of the worlds ``which``)."""
        state = self._state if which is None else self._state[which]
        flat = state.reshape(state.shape[0], -1)
        return flat.take(self._index, axis=1).astype(np.float32)

    def __repr__(self) -> str:
        config = self.config
        return (
            f"CrowdNavVectorEnv(num_envs={self.num_envs}, num_humans={config.num_humans}, "
            f"scenario={config.scenario!r}, autoreset_mode={self.autoreset_mode.name})"
        )
