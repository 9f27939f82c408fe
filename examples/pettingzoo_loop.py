"""The plain PettingZoo parallel loop: a straight-to-goal robot among ORCA humans.

Every agent of the parallel env acts each step: the robot heads for its goal at its preferred
speed (read from its own observation), and ORCA (``crowdnav_pz.agents.policies.orca.ORCAPolicy``)
decides every live human in one batched call. A human that reaches its goal leaves ``env.agents``
(it stands there) while the robot's episode goes on; the loop runs while ``env.agents`` is not
empty.

Run it (needs only ``pip install -e .``)::

    python examples/pettingzoo_loop.py                   # the paper's world, 3 episodes
    python examples/pettingzoo_loop.py --scenario circle_crossing --num-humans 5

It prints one line per episode and a summary such as
``pettingzoo_loop: 3 episodes: success=3 collision=0 timeout=0 ...``.
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import dataclass

import numpy as np
import pettingzoo

import crowdnav_pz
from crowdnav_pz import ROBOT
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.observation import GOAL, POSITION, V_PREF


@dataclass(frozen=True)
class LoopArgs:
    """Options of this example (``--help`` lists them)."""

    episodes: int = 3
    """Episodes to play."""
    seed: int = 0
    """Seed of the first episode's reset (episode i uses seed + i)."""
    scenario: str = "paper"
    """World layout: paper, circle_crossing or square_crossing."""
    num_humans: int = 1
    """Humans in the world (1 for the paper scenario)."""


@dataclass(frozen=True)
class EpisodeSummary:
    """One episode."""

    outcome: str
    """The robot's outcome: success, collision or timeout."""
    steps: int
    """Steps taken."""
    robot_return: float
    """Undiscounted sum of the robot's rewards."""
    min_separation: float
    """Smallest separation of the robot from any human (m; centre distance minus radii)."""
    humans_at_goal: int
    """Humans that reached their goals (each then leaves ``env.agents``) in the episode."""


def straight_to_goal(observation: np.ndarray) -> np.ndarray:
    """Velocity ``(vx, vy)`` (m/s) towards the goal at ``v_pref``, from one observation."""
    position, goal, v_pref = observation[POSITION], observation[GOAL], observation[V_PREF]
    to_goal = goal - position
    distance = float(np.hypot(*to_goal))
    return to_goal / distance * v_pref if distance > 0 else np.zeros(2, dtype=np.float32)


def play(env: crowdnav_pz.CrowdNavEnv, orca: ORCAPolicy, seed: int) -> EpisodeSummary:
    """One episode of the parallel loop."""
    observations, infos = env.reset(seed=seed)
    min_separation = infos[ROBOT]["d_min"]
    robot_return = 0.0
    humans_at_goal = 0
    while env.agents:
        humans = [agent for agent in env.agents if agent != ROBOT]
        actions = {ROBOT: straight_to_goal(observations[ROBOT])}
        if humans:
            velocities = orca.act_batch(np.stack([observations[agent] for agent in humans]))
            actions.update(zip(humans, velocities, strict=True))
        observations, rewards, terminations, _, infos = env.step(actions)
        robot_return += rewards[ROBOT]
        min_separation = min(min_separation, infos[ROBOT]["d_min"])
        humans_at_goal += sum(
            terminations[agent] and infos[agent]["reached_goal"] for agent in humans
        )
    return EpisodeSummary(
        outcome=infos[ROBOT]["outcome"],
        steps=env.num_steps,
        robot_return=robot_return,
        min_separation=min_separation,
        humans_at_goal=humans_at_goal,
    )


def run(args: LoopArgs) -> list[EpisodeSummary]:
    """Play ``args.episodes`` episodes; the env comes from PettingZoo's registry."""
    if args.episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {args.episodes}")
    env = pettingzoo.make(
        "parallel", crowdnav_pz.ENV_ID, scenario=args.scenario, num_humans=args.num_humans
    )
    orca = ORCAPolicy(time_step=env.config.time_step)
    return [play(env, orca, args.seed + episode) for episode in range(args.episodes)]


def parse_args(argv: list[str] | None = None) -> LoopArgs:
    """``LoopArgs`` from the command line."""
    defaults = LoopArgs()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=defaults.episodes, help="episodes")
    parser.add_argument("--seed", type=int, default=defaults.seed, help="first reset seed")
    parser.add_argument(
        "--scenario", choices=crowdnav_pz.SCENARIOS, default=defaults.scenario, help="layout"
    )
    parser.add_argument(
        "--num-humans", type=int, default=defaults.num_humans, help="humans in the world"
    )
    options = parser.parse_args(argv)
    return LoopArgs(
        episodes=options.episodes,
        seed=options.seed,
        scenario=options.scenario,
        num_humans=options.num_humans,
    )


def main(argv: list[str] | None = None) -> list[EpisodeSummary]:
    """Run the example and print one line per episode, then the summary."""
    args = parse_args(argv)
    episodes = run(args)
    for index, episode in enumerate(episodes):
        print(
            f"episode {index}: {episode.outcome} after {episode.steps} steps, "
            f"robot return {episode.robot_return:.3f}, min separation "
            f"{episode.min_separation:.3f} m, {episode.humans_at_goal} human(s) at goal"
        )
    counts = Counter(episode.outcome for episode in episodes)
    summary = " ".join(f"{outcome}={counts[outcome]}" for outcome in crowdnav_pz.OUTCOMES)
    mean_steps = np.mean([episode.steps for episode in episodes])
    print(f"pettingzoo_loop: {len(episodes)} episodes: {summary} mean steps={mean_steps:.1f}")
    return episodes


if __name__ == "__main__":
    main()
