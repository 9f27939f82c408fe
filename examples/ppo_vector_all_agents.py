"""Learned humans and robot over N worlds: one SB3 PPO policy shared by every agent.

::

    python examples/ppo_vector_all_agents.py --worlds 32 --num-humans 3 --steps 200000

:class:`crowdnav_pz.integrations.sb3.SB3AgentsVecEnv` turns every agent of ``--worlds``
batched worlds (:class:`crowdnav_pz.vector.CrowdNavVectorEnv`, all stepped in one call) into
an SB3 slot, so one PPO policy learns from, and acts for, the robot and every human
(parameter sharing; every agent has the same observation layout and, with a holonomic robot,
the same action space). A human that reaches its goal stays in as a "black death" slot
until its world's episode ends. No ORCA anywhere: the humans are learned too.

Then the greedy shared policy drives every agent of ``--test-episodes`` test episodes (worlds
seeded from 1,000,000) and the script prints the robot's success / collision / timeout rates
and the share of humans that reached their goal, e.g.
``ppo_vector_all_agents: 200704 steps ...; robot success 0.42, collision 0.31, ...``.
Needs the ``ecosystem`` extra.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO

from crowdnav_pz import OUTCOMES
from crowdnav_pz.integrations.sb3 import SB3AgentsVecEnv
from crowdnav_pz.vector import CrowdNavVectorEnv

TEST_SEED = 1_000_000


@dataclass(frozen=True)
class AllAgentsArgs:
    """The example's settings (the command-line options, same names)."""

    steps: int = 200_000
    worlds: int = 32
    num_humans: int = 3
    seed: int = 0
    n_steps: int = 128
    batch_size: int = 2048
    test_episodes: int = 100

    @property
    def world(self) -> dict[str, Any]:
        """The worlds' keywords: circle_crossing (the paper's world has one human only)."""
        scenario = "paper" if self.num_humans == 1 else "circle_crossing"
        return {"scenario": scenario, "num_humans": self.num_humans, "reward": "crowdnav"}


def train(args: AllAgentsArgs) -> tuple[PPO, float]:
    """PPO on every agent of ``args.worlds`` worlds; returns the model and the wall time (s)."""
    torch.set_num_threads(1)
    worlds = CrowdNavVectorEnv(args.worlds, autoreset_mode=AutoresetMode.SAME_STEP, **args.world)
    venv = SB3AgentsVecEnv(worlds)
    venv.seed(args.seed)
    model = PPO(
        "MlpPolicy",
        venv,
        seed=args.seed,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        device="cpu",
        verbose=0,
    )
    start = time.perf_counter()
    model.learn(args.steps)
    return model, time.perf_counter() - start


def evaluate(model: PPO, args: AllAgentsArgs) -> dict[str, float]:
    """The greedy shared policy on every agent over ``args.test_episodes`` episodes (each
    test world plays its share in order)."""
    episodes = args.test_episodes
    count = max(1, min(16, episodes))
    worlds = CrowdNavVectorEnv(count, autoreset_mode=AutoresetMode.SAME_STEP, **args.world)
    quota = np.array([episodes // count + (i < episodes % count) for i in range(count)])
    played = np.zeros(count, dtype=int)
    outcomes = dict.fromkeys(OUTCOMES, 0)
    humans_home = humans = 0
    observations, infos = worlds.reset(seed=TEST_SEED)
    home = np.zeros((count, worlds.num_agents), dtype=bool)
    size = observations.shape[-1]
    while (played < quota).any():
        actions, _ = model.predict(observations.reshape(-1, size), deterministic=True)
        observations, _, _, _, infos = worlds.step(actions.reshape(count, -1, 2))
        step = infos.get("final_info", infos)
        home |= step["reached_goal"] & step["acted"] & (step["d_min"] >= 0.0)
        for w in np.flatnonzero(infos.get("_final_obs", np.zeros(count, bool))).tolist():
            if played[w] < quota[w]:
                outcomes[OUTCOMES[step["outcome"][w]]] += 1
                humans_home += int(home[w, 1:].sum())
                humans += worlds.num_agents - 1
                played[w] += 1
            home[w] = False
    total = max(1, episodes)
    return {
        **{f"robot_{name}": value / total for name, value in outcomes.items()},
        "humans_at_goal": humans_home / max(1, humans),
    }


def main(argv: list[str] | None = None) -> None:
    """Parse the options (every ``AllAgentsArgs`` field; ``--help`` shows the defaults), train,
    test and print one line."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    for name, default in asdict(AllAgentsArgs()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    args = AllAgentsArgs(**vars(parser.parse_args(argv)))
    model, seconds = train(args)
    result = evaluate(model, args)
    print(
        f"ppo_vector_all_agents: {model.num_timesteps} steps ({args.worlds} worlds x "
        f"{args.num_humans + 1} agents) in {seconds:.0f} s; greedy over {args.test_episodes} "
        f"episodes: robot success {result['robot_success']:.2f}, collision "
        f"{result['robot_collision']:.2f}, timeout {result['robot_timeout']:.2f}; humans at "
        f"their goal {result['humans_at_goal']:.2f}"
    )


if __name__ == "__main__":
    main()
