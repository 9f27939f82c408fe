"""PettingZoo wrappers that make the parallel env fit consumers with stricter expectations.

* :class:`BlackDeath`: finished agents stay in the episode as zero-observation, zero-reward
  slots until the robot's episode ends (SuperSuit's vector envs need a constant agent set;
  SuperSuit 3.11's own ``black_death_v3`` never ends an episode of this env, see the class).
* :class:`NumericInfos`: every info entry a number (TorchRL's ``PettingZooWrapper`` turns infos
  into tensors; the env's ``outcome`` is a string or None and ``collisions`` a tuple).

numpy and pettingzoo only, like the rest of :mod:`crowdnav_pz`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo.utils import BaseParallelWrapper

from crowdnav_pz.episode import OUTCOMES


class BlackDeath(BaseParallelWrapper):
    """Keep finished agents in the episode as zero-observation, zero-reward agents.

    ``supersuit.black_death_v3`` with the episode's end taken as every live agent terminated
    or truncated (PettingZoo's meaning; 3.11.0 requires both). While the episode goes on every
    possible agent is reported, none of them done; at its end all of them are done and
    ``agents`` empties, which is what ``pettingzoo_env_to_vec_env_v1`` needs to reset.
    """

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        observations, infos = self.env.reset(seed=seed, options=options)
        self.agents = self.env.agents[:]
        return {**self._black(observations), **observations}, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        live_actions = {agent: actions[agent] for agent in self.env.agents}
        observations, rewards, terminations, truncations, infos = self.env.step(live_actions)
        episode_over = not self.env.agents  # the robot's episode ended, for every agent
        done = dict.fromkeys(self.agents, episode_over)
        observations = {**self._black(observations), **observations}
        rewards = {**dict.fromkeys(self.agents, 0.0), **rewards}
        infos = {**{agent: {} for agent in self.agents}, **infos}
        if episode_over:
            # finished earlier (at the goal) counts as terminated; the others as the env says
            terminated = {agent: terminations.get(agent, True) for agent in self.agents}
            truncated = {agent: truncations.get(agent, False) for agent in self.agents}
            self.agents = []
            return observations, rewards, terminated, truncated, infos
        return observations, rewards, done, dict(done), infos

    def _black(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            agent: np.zeros_like(self.observation_space(agent).low)
            for agent in self.agents
            if agent not in observations
        }


class NumericInfos(BaseParallelWrapper):
    """The env with every info entry a number, as TorchRL's ``PettingZooWrapper`` needs.

    ``outcome``: index into ``crowdnav_pz.OUTCOMES``, -1 while the episode goes on; ``d_min``
    (m); ``reached_goal``; ``collisions``: how many agents it overlapped; ``reward_goal``,
    ``reward_collision``, ``reward_discomfort``: the named reward terms.
    """

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, float]]]:
        observations, infos = self.env.reset(seed=seed, options=options)
        self.agents = self.env.agents
        return observations, numeric_infos(infos)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        self.agents = self.env.agents
        return observations, rewards, terminations, truncations, numeric_infos(infos)


def numeric_infos(infos: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """The env's infos with every entry a number (see :class:`NumericInfos`)."""
    return {
        agent: {
            "outcome": outcome_code(info["outcome"]),
            "d_min": float(info["d_min"]),
            "reached_goal": bool(info["reached_goal"]),
            "collisions": len(info["collisions"]),
            **{f"reward_{term}": float(value) for term, value in info["reward_terms"].items()},
        }
        for agent, info in infos.items()
    }


def outcome_name(value: Any) -> str | None:
    """The inverse of :func:`outcome_code`: a code (-1: None) or a name, as a name or None
    (vector envs report codes, single envs names)."""
    if value is None or isinstance(value, str):
        return value
    code = int(value)
    return None if code < 0 else OUTCOMES[code]


def outcome_code(outcome: str | None) -> int:
    """``outcome`` as a number: its index in ``crowdnav_pz.OUTCOMES``, -1 for None."""
    return -1 if outcome is None else OUTCOMES.index(outcome)
