"""Shaping for any learner: reward wrappers that add a shaper's ``F`` to the env's reward.

::

    import gymnasium, crowdnav_pz
    from crowdnav_pz.integrations.shaping import ShapedReward, ShapedRewardVector

    env = ShapedReward(gymnasium.make("crowdnav_pz/RobotNav-v0"), "dta", gamma=0.99)
    envs = ShapedRewardVector(gymnasium.make_vec("crowdnav_pz/RobotNav-v0", num_envs=64),
                              "dta", gamma=0.99)

:class:`ShapedParallelEnv` does the same for chosen agents of the PettingZoo parallel env (the
multi-agent learners: RLlib, :mod:`crowdnav_pz.integrations.rllib`). The learner trains on
``reward + F``; ``info["env_reward"]`` holds the env's reward and
``info["shaping"]`` ``F`` (arrays over worlds for the vector wrapper). ``gamma`` is the
learner's discount (PPO's ``gamma``), the one for which potential-based shaping keeps the
optimal policies. Methods: ``dta`` and ``nrs`` (the paper's,
:func:`crowdnav_pz.shaping.make_shaper`, with their options), ``distance``
(:class:`crowdnav_pz.shaping.distance.GoalDistanceShaper`, option ``scale``) and ``none``
(``F = 0``, the bookkeeping kept), or a shaper object.

Each episode is played through its shaper as the CADRL trainer does (``reset`` on the first
observation, ``step`` with the env's outcome on the final step, ``end_episode``), so DTA
updates its table ``V`` by Algorithm 1. The vector wrapper gives each world its own shaper
(its own ``z``, ``r_h``, ``k``); DTA's shapers share one table (``share_table``), and within
a step the worlds are processed in index order, each seeing the updates of the worlds before
it: the same seed gives the same table and rewards. In ``NEXT_STEP`` mode the step that
resets a world starts its shaper's new episode and adds nothing (its reward is 0); in
``SAME_STEP`` mode the final step is shaped with ``infos["final_obs"]`` and the new episode
starts at once.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorWrapper
from pettingzoo.utils.wrappers import BaseParallelWrapper

from crowdnav_pz import ROBOT
from crowdnav_pz.agents.training.play import human_outcome, shaper_outcome
from crowdnav_pz.shaping import SHAPING_METHODS, DTAShaper, SeriesShaper, make_shaper
from crowdnav_pz.wrappers import outcome_name

__all__ = [
    "WRAPPER_METHODS",
    "ShapedParallelEnv",
    "ShapedReward",
    "ShapedRewardVector",
    "shaper_factory",
]

WRAPPER_METHODS: tuple[str, ...] = SHAPING_METHODS
"""Shaping methods the wrappers accept by name."""


def shaper_factory(
    method: str, *, gamma: float, num_humans: int, **options: object
) -> Callable[[], SeriesShaper]:
    """A function that makes a new shaper for ``method`` (checked now, once).

    Raises:
        ValueError: an unknown method (listing :data:`WRAPPER_METHODS`) or a bad option.
    """
    if method not in SHAPING_METHODS:
        raise ValueError(
            f"shaping method {method!r} is unknown; accepted: {', '.join(WRAPPER_METHODS)}"
        )
    make_shaper(method, gamma=gamma, num_humans=num_humans, **options)  # checks
    return lambda: make_shaper(method, gamma=gamma, num_humans=num_humans, **options)


def _final_outcome(told: Any, terminated: Any, truncated: Any) -> str:
    """The outcome of an episode's final step: the env's, else a truncation without one (a
    ``TimeLimit`` wrapper's step limit) is a ``timeout``, else ``collision`` (a termination
    that is not the goal: the env always names a success)."""
    outcome = outcome_name(told)
    if outcome is not None:
        return outcome
    return "timeout" if truncated and not terminated else "collision"


def _shaped_step(
    shaper: SeriesShaper,
    observation: np.ndarray,
    reward: float,
    next_observation: np.ndarray,
    terminated: Any,
    truncated: Any,
    told: Any,
) -> float:
    """``F`` of one step of one episode; a final step also closes the shaper's episode with
    its outcome (``told``: the env's, a code or a name; see :func:`_final_outcome`)."""
    done = bool(terminated or truncated)
    outcome = _final_outcome(told, terminated, truncated) if done else None
    shaping = shaper.step(observation, reward, next_observation, done, outcome=outcome)
    if outcome is not None:
        shaper.end_episode(outcome)
    return shaping


def _num_humans(space: gymnasium.spaces.Box) -> int:
    return (space.shape[-1] - 9) // 5


class ShapedReward(gymnasium.Wrapper):
    """The robot's single env with ``F`` added to its reward (see the module docstring).

    Args:
        env: ``gymnasium.make("crowdnav_pz/RobotNav-v0", ...)`` (or another env with the
            robot's observation layout and ``info["outcome"]`` on the final step).
        shaping: a method of :data:`WRAPPER_METHODS`, or a shaper object.
        gamma: the learner's discount, in ``(0, 1]`` (ignored for a shaper object).
        **options: the method's options (``alpha_v=0.1``, ``scale=0.2``, ...).
    """

    def __init__(
        self,
        env: gymnasium.Env,
        shaping: str | SeriesShaper = "dta",
        *,
        gamma: float = 0.99,
        **options: object,
    ) -> None:
        super().__init__(env)
        if isinstance(shaping, SeriesShaper):
            self.shaper = shaping
        else:
            num_humans = _num_humans(env.observation_space)
            self.shaper = shaper_factory(shaping, gamma=gamma, num_humans=num_humans, **options)()
        self._observation: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and start the shaper's episode."""
        observation, info = self.env.reset(**kwargs)
        self.shaper.reset(observation)
        self._observation = np.array(observation, copy=True)
        return observation, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the env; the reward is the env's plus ``F``."""
        if self._observation is None:
            raise ValueError("step() was called before reset(); call reset() first")
        observation, reward, terminated, truncated, info = self.env.step(action)
        shaping = _shaped_step(
            self.shaper,
            self._observation,
            reward,
            observation,
            terminated,
            truncated,
            info.get("outcome"),
        )
        done = terminated or truncated
        self._observation = None if done else np.array(observation, copy=True)
        info = {**info, "env_reward": reward, "shaping": shaping}
        return observation, reward + shaping, terminated, truncated, info


class ShapedRewardVector(VectorWrapper):
    """The robot's vector env with ``F`` added to every world's reward (module docstring).

    Args:
        envs: a Gymnasium vector env of the robot (``gymnasium.make_vec(
            "crowdnav_pz/RobotNav-v0", ...)``), ``NEXT_STEP`` or ``SAME_STEP`` autoreset.
        shaping: a method of :data:`WRAPPER_METHODS`.
        gamma: the learner's discount, in ``(0, 1]``.
        share_table: DTA only: one table ``V`` for every world (default), or one per world.
        **options: the method's options.

    Raises:
        ValueError: a bad method or option, or an unsupported autoreset mode.
    """

    def __init__(
        self,
        envs: gymnasium.vector.VectorEnv,
        shaping: str = "dta",
        *,
        gamma: float = 0.99,
        share_table: bool = True,
        **options: object,
    ) -> None:
        super().__init__(envs)
        mode = envs.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode={mode!r}; accepted: NEXT_STEP, SAME_STEP")
        self._same_step = mode == AutoresetMode.SAME_STEP
        factory = shaper_factory(
            shaping, gamma=gamma, num_humans=_num_humans(envs.single_observation_space), **options
        )
        self.shapers: list[SeriesShaper] = [factory() for _ in range(envs.num_envs)]
        owner = self.shapers[0]
        if share_table and isinstance(owner, DTAShaper):
            for shaper in self.shapers[1:]:
                shaper.share_table(owner)  # type: ignore[attr-defined]
        self._observations: np.ndarray | None = None
        self._ended = np.zeros(envs.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every world and start every shaper's episode."""
        observations, infos = self.env.reset(seed=seed, options=options)
        for shaper, observation in zip(self.shapers, observations, strict=True):
            shaper.reset(observation)
        self._observations = np.array(observations, copy=True)  # the env may reuse its buffer
        self._ended = np.zeros(len(self.shapers), dtype=bool)
        return observations, infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every world; rewards are the env's plus ``F`` (float64 ``(N,)``)."""
        if self._observations is None:
            raise ValueError("step() was called before reset(); call reset() first")
        observations, rewards, terminated, truncated, infos = self.env.step(actions)
        shaping = np.zeros(len(rewards))
        before = self._observations
        # NEXT_STEP: the worlds that ended on the last call were reset by this one (Gymnasium's
        # rule, so any vector env in that mode works, not only the native one)
        restarted = None if self._same_step else self._ended
        final_infos = infos.get("final_info", {})
        for i, shaper in enumerate(self.shapers):  # the fixed order: world index
            if restarted is not None and restarted[i]:
                shaper.reset(observations[i])
                continue
            done = bool(terminated[i] or truncated[i])
            following, told = observations[i], None
            if done:
                told_by = final_infos if self._same_step else infos
                told = None if told_by.get("outcome") is None else told_by["outcome"][i]
                if self._same_step:
                    following = infos["final_obs"][i]
            shaping[i] = _shaped_step(
                shaper, before[i], float(rewards[i]), following, terminated[i], truncated[i], told
            )
            if done and self._same_step:
                shaper.reset(observations[i])
        self._observations = np.array(observations, copy=True)
        ended = np.logical_or(terminated, truncated)
        self._ended = ended if restarted is None else ended & ~restarted
        infos = {**infos, "env_reward": rewards, "shaping": shaping}
        return observations, rewards + shaping, terminated, truncated, infos


class ShapedParallelEnv(BaseParallelWrapper):
    """The PettingZoo parallel env with ``F`` added to the rewards of ``agents`` (default the
    robot; each agent has its own shaper, fed with its own observations).

    A human's episode ends when it reaches its goal (the env parks it) or with the robot's;
    its shaper is told ``success``, ``collision`` (if it was in the robot's collision) or
    ``timeout`` (:func:`crowdnav_pz.agents.training.play.human_outcome`, as the CADRL trainer).
    ``infos[agent]`` gains ``env_reward`` and ``shaping`` for every shaped agent.

    Args:
        env: ``crowdnav_pz.parallel_env(...)``.
        shaping: a method of :data:`WRAPPER_METHODS`.
        agents: the agents to shape (names of ``env.possible_agents``).
        gamma: the learner's discount, in ``(0, 1]``.
        **options: the method's options.

    Raises:
        ValueError: a bad method or option, or an unknown agent.
    """

    def __init__(
        self,
        env: Any,
        shaping: str = "dta",
        *,
        agents: tuple[str, ...] | list[str] = (ROBOT,),
        gamma: float = 0.99,
        **options: object,
    ) -> None:
        super().__init__(env)
        unknown = [agent for agent in agents if agent not in env.possible_agents]
        if unknown or not agents:
            raise ValueError(
                f"agents={list(agents)!r}: shape some of {', '.join(env.possible_agents)}"
            )
        factory = shaper_factory(
            shaping, gamma=gamma, num_humans=len(env.possible_agents) - 1, **options
        )
        self.shapers: dict[str, SeriesShaper] = {agent: factory() for agent in agents}
        self._observations: dict[str, np.ndarray] = {}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Reset the env and start every shaper's episode."""
        observations, infos = self.env.reset(seed=seed, options=options)
        self._observations = {}
        for agent, shaper in self.shapers.items():
            shaper.reset(observations[agent])
            self._observations[agent] = np.array(observations[agent], copy=True)
        return observations, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Step the env; each shaped agent's reward is the env's plus its ``F``."""
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        rewards, infos = dict(rewards), dict(infos)
        robot_info = infos.get(ROBOT)
        for agent, shaper in self.shapers.items():
            before = self._observations.get(agent)
            if before is None or agent not in rewards:
                continue  # finished earlier
            if agent == ROBOT:
                told = infos[agent].get("outcome")
            else:
                ending = human_outcome(infos[agent], robot_info, agent)
                told = None if ending is None else shaper_outcome(ending)
            done = bool(terminations[agent] or truncations[agent])
            reward = rewards[agent]
            shaping = _shaped_step(
                shaper,
                before,
                reward,
                observations[agent],
                terminations[agent],
                truncations[agent],
                told,
            )
            rewards[agent] = reward + shaping
            infos[agent] = {**infos[agent], "env_reward": reward, "shaping": shaping}
            if done:
                del self._observations[agent]
            else:
                self._observations[agent] = np.array(observations[agent], copy=True)
        return observations, rewards, terminations, truncations, infos
