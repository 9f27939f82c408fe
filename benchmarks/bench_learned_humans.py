"""Learned humans' cost: time per RL episode and per greedy step, ORCA human vs learned human.

Run ``python -m crowdnav_pz.benchmarks.bench_learned_humans``. An RL episode is one play plus its
storage plus 100 SGD batches per learner (the robot's, and the human's when it learns); each figure
is the best of ``--repeat`` runs of ``--episodes`` episodes, seed 0 of the paper's world.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import timeit
from pathlib import Path

import torch

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.networks import make_network
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.evaluation import greedy_actors
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.agents.training.settings import TrainConfig, make_human_policy, make_robot_policy
from crowdnav_pz.agents.training.train import Trainer


def rl_episode_ms(human: str, episodes: int, repeat: int) -> tuple[float, float]:
    """Best milliseconds per RL episode and the mean steps of an episode."""
    best, steps = float("inf"), 0.0
    for _ in range(repeat):
        config = TrainConfig(seed=0, human=human, il_episodes=10, il_epochs=2, episodes=episodes,
                             test_episodes=1, checkpoint_every=10_000)  # fmt: skip
        with tempfile.TemporaryDirectory() as folder:
            trainer = Trainer(config, Path(folder) / "run", progress=False)
            trainer._prepare_directory(False)
            trainer.imitate()
            trainer.robot.copy_to_target()
            for learner in trainer.human_learners:
                learner.copy_to_target()
            start = time.perf_counter()
            trainer.reinforce()
            elapsed = (time.perf_counter() - start) / episodes
            if elapsed < best:
                best = elapsed
                steps = sum(int(row["steps"]) for row in trainer.rows) / episodes
    return best * 1e3, steps


def greedy_step_us(repeat: int) -> dict[str, float]:
    """Microseconds per step of a greedy episode (CADRL robot), ORCA vs CADRL human."""
    config = TrainConfig(humans="cadrl")
    robot_policy = make_robot_policy(config, make_network(config, torch.Generator().manual_seed(1)))
    human_policy = make_human_policy(config, make_network(config, torch.Generator().manual_seed(2)))
    env, orca = parallel_env(), ORCAPolicy()

    def robot(observation, world_state):
        return robot_policy.act(observation, world_state=world_state)

    learned = greedy_actors({"human_0": human_policy})
    result = {}
    for name, kwargs in (("orca", {}), ("cadrl", {"learned": learned})):
        steps = play_episode(env, robot, orca, 0, **kwargs).steps

        def play(k: dict = kwargs) -> None:
            play_episode(env, robot, orca, 0, **k)

        seconds = min(timeit.repeat(play, number=5, repeat=repeat))
        result[name] = seconds / 5 / steps * 1e6
    return result


def figures(quick: bool = True, repeat: int | None = None, episodes: int | None = None) -> list:
    """:func:`main`'s rows as :class:`crowdnav_pz.benchmarks.suite.Figure` (quick: 3 repeats x 10
    episodes)."""
    from crowdnav_pz.benchmarks.suite import Figure

    torch.set_num_threads(1)
    repeat = repeat or 3
    episodes = episodes or (10 if quick else 20)
    orca_ms, orca_steps = rl_episode_ms("orca", episodes, repeat)
    learned_ms, learned_steps = rl_episode_ms("cadrl", episodes, repeat)
    greedy = greedy_step_us(repeat)
    return [
        Figure(f"RL episode, ORCA human ({orca_steps:.0f} steps)", orca_ms, "ms"),
        Figure(f"RL episode, learned human ({learned_steps:.0f} steps)", learned_ms, "ms"),
        Figure("ratio learned / ORCA", learned_ms / orca_ms, "x"),
        Figure("greedy step, ORCA human", greedy["orca"], "us"),
        Figure("greedy step, learned human", greedy["cadrl"], "us"),
    ]


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="repeats (best is reported)")
    parser.add_argument("--episodes", type=int, default=20, help="RL episodes per repeat")
    options = parser.parse_args()
    torch.set_num_threads(1)
    orca_ms, orca_steps = rl_episode_ms("orca", options.episodes, options.repeat)
    learned_ms, learned_steps = rl_episode_ms("cadrl", options.episodes, options.repeat)
    greedy = greedy_step_us(options.repeat)
    rows = [
        (f"RL episode, ORCA human ({orca_steps:.0f} steps)", orca_ms, "ms"),
        (f"RL episode, learned human ({learned_steps:.0f} steps)", learned_ms, "ms"),
        ("ratio learned / ORCA", learned_ms / orca_ms, "x"),
        ("greedy step, ORCA human", greedy["orca"], "us"),
        ("greedy step, learned human", greedy["cadrl"], "us"),
    ]
    print(f"| {'figure':44s} | {'best':>9s} | unit |")
    print(f"|{'-' * 46}|{'-' * 11}|------|")
    for name, value, unit in rows:
        print(f"| {name:44s} | {value:9.2f} | {unit:4s} |")


if __name__ == "__main__":
    main()
