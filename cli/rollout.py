"""``crowdnav-pz rollout``: one episode of the world with fixed policies, summarised."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from crowdnav_pz import ROBOT, SCENARIOS, CrowdNavConfig, parallel_env
from crowdnav_pz.agents.policies.driver import PolicyDriver
from crowdnav_pz.agents.policies.linear import LinearPolicy
from crowdnav_pz.agents.policies.registry import RegisteredNames, build_policy
from crowdnav_pz.cli.options import add_renamed_option

HUMAN_POLICIES: Sequence[str] = RegisteredNames()
"""Policies ``--humans`` accepts: the policy registry's names, as they are when read."""


@dataclass(frozen=True)
class RolloutArgs:
    """Arguments of ``crowdnav-pz rollout``."""

    seed: int = 0
    """Seed of ``reset(seed=)`` (the random scenarios draw from it), >= 0."""
    scenario: str = "paper"
    """World layout: paper, circle_crossing or square_crossing."""
    num_humans: int = 1
    """Number of humans (1 for the paper scenario)."""
    humans: str = "orca"
    """Policy driving every human: ``orca`` (default) or ``linear`` (straight to the goal)."""


@dataclass(frozen=True)
class RolloutResult:
    """Summary of one episode."""

    outcome: str
    """The robot's outcome: success, collision or timeout."""
    steps: int
    """Steps taken."""
    time: float
    """Episode length (s)."""
    min_separation: float
    """Smallest robot-human separation over the episode (m; centre distance minus radii)."""
    robot_return: float
    """Undiscounted sum of the robot's rewards."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the rollout options on ``parser``."""
    defaults = RolloutArgs()
    parser.add_argument(
        "--seed", type=int, default=defaults.seed, help="reset seed (>= 0, default 0)"
    )
    parser.add_argument(
        "--scenario", choices=SCENARIOS, default=defaults.scenario, help="world layout"
    )
    parser.add_argument(
        "--num-humans", type=int, default=defaults.num_humans, help="number of humans (>= 1)"
    )
    humans = parser.add_argument(
        "--humans",
        choices=HUMAN_POLICIES,
        default=defaults.humans,
        help=f"policy of every human (default {defaults.humans})",
    )
    add_renamed_option(parser, "--human", humans)  # its name in earlier versions


def run(args: RolloutArgs) -> RolloutResult:
    """Play one episode: a straight-to-goal robot, humans on ``args.humans``."""
    if args.humans not in HUMAN_POLICIES:
        raise ValueError(
            f"--humans {args.humans!r} is unknown; accepted: {', '.join(HUMAN_POLICIES)}"
        )
    if isinstance(args.seed, bool) or not isinstance(args.seed, int) or args.seed < 0:
        raise ValueError(f"--seed {args.seed!r} must be an integer >= 0")
    config = CrowdNavConfig(scenario=args.scenario, num_humans=args.num_humans)
    env = parallel_env(config)
    robot = LinearPolicy(time_step=config.time_step)
    humans = build_policy(args.humans, config)  # one object: every human in one batched call
    driver = PolicyDriver(dict.fromkeys(env.possible_agents[1:], humans), env.possible_agents)
    observations, infos = env.reset(seed=args.seed)
    driver.reset()
    min_separation = infos[ROBOT]["d_min"]
    robot_return = 0.0
    outcome = None
    while env.agents:
        actions = {ROBOT: robot.act(observations[ROBOT])}
        actions.update(driver.actions(observations, live=env.agents))
        observations, rewards, _, _, infos = env.step(actions)
        min_separation = min(min_separation, infos[ROBOT]["d_min"])
        robot_return += rewards[ROBOT]
        outcome = infos[ROBOT]["outcome"]
    return RolloutResult(
        outcome=str(outcome),
        steps=env.num_steps,
        time=env.num_steps * config.time_step,
        min_separation=float(min_separation),
        robot_return=float(np.round(robot_return, 6)),
    )


def main(namespace: argparse.Namespace) -> int:
    """Run the subcommand from parsed arguments; print the summary."""
    args = RolloutArgs(
        seed=namespace.seed,
        scenario=namespace.scenario,
        num_humans=namespace.num_humans,
        humans=namespace.humans,
    )
    result = run(args)
    print(
        f"outcome={result.outcome} steps={result.steps} time={result.time:.2f}s "
        f"min_separation={result.min_separation:.3f}m robot_return={result.robot_return:.4f}"
    )
    return 0
