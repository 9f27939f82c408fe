"""Stable-Baselines3 PPO learning the robot's task, on the Gymnasium view of the env.

``gymnasium.make("crowdnav_pz/RobotNav-v0")`` (registered by ``import crowdnav_pz``) is the
robot's side of the parallel env as an ordinary single-agent Gymnasium env: the robot acts,
ORCA drives every human. Any Gymnasium learner takes it as it is; here SB3's PPO learns for a
few thousand steps, on the cpu, seeded (two runs with the same seed learn the same policy),
then plays greedy episodes.

Run it (needs ``pip install -e ".[ecosystem]"``)::

    python examples/sb3_ppo_robot.py                    # 4096 steps, a few seconds
    python examples/sb3_ppo_robot.py --steps 200000 --episodes 20

A few thousand steps teach the robot little; the point is the plumbing. It prints a line such
as ``sb3_ppo_robot: 4096 steps; 3 greedy episodes: success=0 collision=0 timeout=3 ...``.
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3 import PPO

import crowdnav_pz  # registers crowdnav_pz/RobotNav-v0 with Gymnasium

ENV_ID = "crowdnav_pz/RobotNav-v0"
"""The Gymnasium id of the robot's view."""


@dataclass(frozen=True)
class RobotPPOArgs:
    """Options of this example (``--help`` lists them)."""

    steps: int = 4096
    """PPO environment steps."""
    seed: int = 0
    """Seed of PPO, its network and the env's resets."""
    episodes: int = 3
    """Greedy evaluation episodes after learning."""
    num_humans: int = 1
    """Humans in the world (``circle_crossing`` when more than 1, else the paper's world)."""
    n_steps: int = 512
    """PPO rollout length between updates."""
    threads: int = 1
    """Torch threads (one is fastest for these small networks, most of all on a busy machine)."""


@dataclass(frozen=True)
class RobotPPOResult:
    """What one run did."""

    steps: int
    """PPO environment steps taken."""
    outcomes: dict[str, int]
    """Greedy episodes per outcome (success, collision, timeout)."""
    mean_return: float
    """Mean undiscounted return of the greedy episodes."""


def env_kwargs(num_humans: int) -> dict[str, Any]:
    """The world: the paper's for one human, ``circle_crossing`` for more."""
    if num_humans == 1:
        return {}
    return {"scenario": "circle_crossing", "num_humans": num_humans}


def make_model(args: RobotPPOArgs) -> PPO:
    """An untrained PPO on the robot's view (cpu, seeded)."""
    env = gymnasium.make(ENV_ID, **env_kwargs(args.num_humans))
    return PPO(
        "MlpPolicy",
        env,
        n_steps=args.n_steps,
        batch_size=64,
        n_epochs=4,
        seed=args.seed,
        device="cpu",
        verbose=0,
    )


def evaluate(model: PPO, episodes: int, seed: int, num_humans: int) -> tuple[Counter, float]:
    """Greedy episodes on a fresh view: outcomes and the mean undiscounted return."""
    env = gymnasium.make(ENV_ID, **env_kwargs(num_humans))
    outcomes: Counter[str] = Counter()
    returns = []
    for episode in range(episodes):
        observation, info = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        outcomes[info["outcome"]] += 1
        returns.append(total)
    env.close()
    return outcomes, float(np.mean(returns)) if returns else 0.0


def run(args: RobotPPOArgs) -> tuple[RobotPPOResult, PPO]:
    """Learn for ``args.steps`` steps, then play ``args.episodes`` greedy episodes."""
    if args.steps < 1 or args.episodes < 0 or args.n_steps < 2 or args.threads < 1:
        raise ValueError(
            f"steps must be >= 1, episodes >= 0, n_steps >= 2 and threads >= 1; got "
            f"{args.steps}, {args.episodes}, {args.n_steps}, {args.threads}"
        )
    threads = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    try:
        model = make_model(args).learn(total_timesteps=args.steps)
        outcomes, mean_return = evaluate(model, args.episodes, args.seed, args.num_humans)
    finally:
        torch.set_num_threads(threads)
    result = RobotPPOResult(
        steps=model.num_timesteps,
        outcomes={outcome: outcomes[outcome] for outcome in crowdnav_pz.OUTCOMES},
        mean_return=mean_return,
    )
    return result, model


def parse_args(argv: list[str] | None = None) -> RobotPPOArgs:
    """``RobotPPOArgs`` from the command line."""
    defaults = RobotPPOArgs()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=defaults.steps, help="PPO steps")
    parser.add_argument("--seed", type=int, default=defaults.seed, help="PPO and reset seed")
    parser.add_argument(
        "--episodes", type=int, default=defaults.episodes, help="greedy episodes after learning"
    )
    parser.add_argument(
        "--num-humans", type=int, default=defaults.num_humans, help="humans in the world"
    )
    parser.add_argument("--n-steps", type=int, default=defaults.n_steps, help="PPO rollout length")
    parser.add_argument(
        "--threads", type=int, default=defaults.threads, help="torch threads (default 1)"
    )
    options = parser.parse_args(argv)
    return RobotPPOArgs(
        steps=options.steps,
        seed=options.seed,
        episodes=options.episodes,
        num_humans=options.num_humans,
        n_steps=options.n_steps,
        threads=options.threads,
    )


def main(argv: list[str] | None = None) -> RobotPPOResult:
    """Run the example and print its result line."""
    args = parse_args(argv)
    result, _ = run(args)
    counts = " ".join(f"{outcome}={count}" for outcome, count in result.outcomes.items())
    print(
        f"sb3_ppo_robot: {result.steps} steps; {args.episodes} greedy episodes: {counts} "
        f"mean return={result.mean_return:.3f}"
    )
    return result


if __name__ == "__main__":
    main()
