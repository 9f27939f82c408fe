"""Greedy evaluation of a trained policy and the metrics of its episodes (the paper's, as
:func:`~crowdnav_pz.agents.episodes.summarise` defines them)."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.cadrl import CADRLPolicy
from crowdnav_pz.agents.config import (
    MAX_COUNT,
    PHASE_TEST,
    TrainConfig,
    episode_seed,
    human_policy,
)
from crowdnav_pz.agents.episodes import (
    HUMAN_OUTCOMES,
    AgentActor,
    Episode,
    EpisodeCache,
    discounted,
    play_episode,
    summarise,
)
from crowdnav_pz.agents.linear import LinearPolicy
from crowdnav_pz.agents.orca import ORCAPolicy
from crowdnav_pz.agents.progress import progress_bar
from crowdnav_pz.files.faults import fault_point
from crowdnav_pz.numbers import check_int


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
    """``episodes`` greedy test episodes of ``policy`` in ``config.world``; the paper's metrics.

    ``learned`` holds the learned humans' policies by name (they act greedily); then the
    metrics get ``humans``: per human its outcome rates and total reward (its discounted
    unshaped return over its own steps, at its own step discount), see :func:`human_metrics`.

    Greedy CADRL, the humans' policy and the env are deterministic and memoryless, so an
    episode is a function of its start state: with ``reuse`` (default), an episode whose
    start (the env's full state after ``reset``) equals an earlier one's is not replayed but
    counted again. In the paper's fixed world all 500 test episodes are one episode played
    once; the metrics are identical to replaying every one (``reuse=False``, tested).
    """
    check_int("episodes", episodes, 1, MAX_COUNT)
    env = env if env is not None else parallel_env(config.world)
    humans = humans if humans is not None else human_policy(config)

    def robot(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
        return policy.act(observation, world_state=world_state)

    actors = greedy_actors(learned or {})
    cache = EpisodeCache()
    played = []
    for k in progress_bar(range(episodes), progress, "test episodes"):
        fault_point("evaluation.episode")
        seed = episode_seed(config.seed, PHASE_TEST, k)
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
