"""One Stable-Baselines3 PPO policy shared by every agent, through SuperSuit.

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` turns the parallel env into a vector env with one
slot per agent (robot and humans alike), and ``concat_vec_envs_v1(...,
base_class="stable_baselines3")`` hands that to SB3, so one PPO policy learns from, and acts
for, every agent. That works because every agent has the same observation space and the same
action space (the very same objects, while the robot is holonomic and ``robot_v_pref ==
human_v_pref``, the defaults).

SuperSuit needs a constant set of agents, but a human that reaches its goal leaves
``env.agents`` before the robot's episode ends. So finished agents are kept in as "black death"
slots: zero observation, reward 0, their actions ignored, until the episode ends for all.
SuperSuit's own ``black_death_v3`` (3.11.0) never reports that end for this env: it ends an
episode only when every agent is terminated *and* truncated at once (fixed upstream by
SuperSuit pull request #265, not in a release yet), so the vector env steps a finished episode
(``ValueError: step() was called after the episode ended``).
:class:`crowdnav_pz.wrappers.BlackDeath` is that wrapper with the end detected as terminated
*or* truncated.

Run it (needs ``pip install -e ".[ecosystem]"``)::

    python examples/supersuit_shared_policy.py            # 2048 steps, a few seconds
    python examples/supersuit_shared_policy.py --steps 20000 --num-humans 3

It trains, then plays one greedy episode with the shared policy driving every agent, and prints
a line such as ``supersuit_shared_policy: 2048 steps ... outcome=timeout ...``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any

import numpy as np
import supersuit
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv

import crowdnav_pz
from crowdnav_pz import ROBOT
from crowdnav_pz.wrappers import BlackDeath


@dataclass(frozen=True)
class SharedPolicyArgs:
    """Options of this example (``--help`` lists them)."""

    steps: int = 2048
    """PPO environment steps in total, over all agents' slots."""
    seed: int = 0
    """Seed of PPO and of the env's resets."""
    num_humans: int = 1
    """Humans in the world (``circle_crossing`` when more than 1, else the paper's world)."""
    n_steps: int = 256
    """PPO rollout length per slot (one slot per agent)."""
    threads: int = 1
    """Torch threads (one is fastest for these small networks, most of all on a busy machine)."""


@dataclass(frozen=True)
class SharedPolicyResult:
    """What one run did."""

    steps: int
    """PPO environment steps taken (over all slots)."""
    num_agents: int
    """Slots of the vector env: one per agent, robot first."""
    outcome: str
    """The robot's outcome in the greedy episode after training."""
    episode_steps: int
    """Steps of that episode."""
    returns: dict[str, float]
    """Undiscounted return of every agent in that episode."""


def env_kwargs(num_humans: int) -> dict[str, Any]:
    """The world: the paper's for one human, ``circle_crossing`` for more."""
    if num_humans == 1:
        return {}
    return {"scenario": "circle_crossing", "num_humans": num_humans}


def make_vec_env(num_vec_envs: int = 1, **kwargs: Any) -> VecEnv:
    """The parallel env as an SB3 vector env: one slot per agent, ``num_vec_envs`` copies."""
    parallel = BlackDeath(crowdnav_pz.parallel_env(**kwargs))
    vec_env = supersuit.pettingzoo_env_to_vec_env_v1(parallel)
    return supersuit.concat_vec_envs_v1(vec_env, num_vec_envs, base_class="stable_baselines3")


def train(args: SharedPolicyArgs) -> PPO:
    """PPO on every agent's experience, one shared policy (cpu, deterministic for a seed)."""
    # PPO(seed=) would call vec_env.seed(), which SuperSuit's ConcatVecEnv lacks
    # (AttributeError): seed python, numpy and torch here, and the env's generator by a
    # seeded reset that SB3's own unseeded resets then go on from
    set_random_seed(args.seed)
    vec_env = make_vec_env(**env_kwargs(args.num_humans))
    vec_env.venv.reset(seed=args.seed)
    model = PPO(
        "MlpPolicy",
        vec_env,
        n_steps=args.n_steps,
        batch_size=64,
        n_epochs=4,
        device="cpu",
        verbose=0,
    )
    return model.learn(total_timesteps=args.steps)


def play(model: PPO, seed: int, num_humans: int) -> tuple[str, int, dict[str, float]]:
    """One greedy episode of the raw parallel env, the shared policy acting for every agent."""
    env = crowdnav_pz.parallel_env(**env_kwargs(num_humans))
    observations, _ = env.reset(seed=seed)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        live = list(env.agents)
        batch = np.stack([observations[agent] for agent in live])
        actions, _ = model.predict(batch, deterministic=True)
        observations, rewards, _, _, infos = env.step(dict(zip(live, actions, strict=True)))
        for agent, reward in rewards.items():
            returns[agent] += reward
    return infos[ROBOT]["outcome"], env.num_steps, returns


def run(args: SharedPolicyArgs) -> SharedPolicyResult:
    """Train the shared policy, then play one greedy episode with it."""
    if args.steps < 1 or args.n_steps < 2 or args.threads < 1:
        raise ValueError(
            f"steps must be >= 1, n_steps >= 2 and threads >= 1; got {args.steps}, "
            f"{args.n_steps}, {args.threads}"
        )
    threads = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    try:
        model = train(args)
        outcome, episode_steps, returns = play(model, args.seed, args.num_humans)
    finally:
        torch.set_num_threads(threads)
    return SharedPolicyResult(
        steps=model.num_timesteps,
        num_agents=model.get_env().num_envs,
        outcome=outcome,
        episode_steps=episode_steps,
        returns=returns,
    )


def parse_args(argv: list[str] | None = None) -> SharedPolicyArgs:
    """``SharedPolicyArgs`` from the command line."""
    defaults = SharedPolicyArgs()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=defaults.steps, help="PPO steps in total")
    parser.add_argument("--seed", type=int, default=defaults.seed, help="PPO and reset seed")
    parser.add_argument(
        "--num-humans", type=int, default=defaults.num_humans, help="humans in the world"
    )
    parser.add_argument(
        "--n-steps", type=int, default=defaults.n_steps, help="PPO rollout length per agent"
    )
    parser.add_argument(
        "--threads", type=int, default=defaults.threads, help="torch threads (default 1)"
    )
    options = parser.parse_args(argv)
    return SharedPolicyArgs(
        steps=options.steps,
        seed=options.seed,
        num_humans=options.num_humans,
        n_steps=options.n_steps,
        threads=options.threads,
    )


def main(argv: list[str] | None = None) -> SharedPolicyResult:
    """Run the example and print its result line."""
    result = run(parse_args(argv))
    returns = " ".join(f"{agent}={value:.3f}" for agent, value in result.returns.items())
    print(
        f"supersuit_shared_policy: {result.steps} steps over {result.num_agents} agent slots; "
        f"greedy episode: outcome={result.outcome} steps={result.episode_steps} "
        f"returns: {returns}"
    )
    return result


if __name__ == "__main__":
    main()
