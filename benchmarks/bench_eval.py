"""What the greedy evaluations during training (``eval.csv``) add to a learning.

Run ``python -m crowdnav_pz.benchmarks.bench_eval``. One learning per world with the default
``--eval-every 25 --eval-episodes 100``; the time spent inside the evaluations is measured in
the same run as the rest of the learning (CPU time of this process, so that other load on the
machine moves both alike), and reported as a share of the learning without them (target
<= 25 %). Also one evaluation of 100 scenarios batched (the vector env and one batched
lookahead per step) against the same 100 episodes played one after the other.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

from crowdnav_pz import CrowdNavConfig, parallel_env
from crowdnav_pz.agents.training.evaluation import play_batch
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.agents.training.settings import (
    TrainConfig,
    eval_seeds,
    human_policy,
    make_robot_policy,
)
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.experiment.shapers import build_shaper

WORLDS: dict[str, dict[str, Any]] = {
    "paper": {},
    "circle_crossing_5": {"scenario": "circle_crossing", "num_humans": 5},
}
"""The worlds measured (``CrowdNavConfig`` keyword arguments)."""


def eval_share(world: dict[str, Any], episodes: int, il_episodes: int) -> dict[str, float]:
    """CPU seconds of one DTA learning and of its evaluations during training."""
    config = TrainConfig(
        seed=0, preset="robust", shaping="dta", il_episodes=il_episodes, episodes=episodes,
        test_episodes=1, world=CrowdNavConfig(**world),
    )  # fmt: skip
    spent = [0.0]
    with tempfile.TemporaryDirectory() as folder:
        trainer = Trainer(config, Path(folder) / "run", shaper=build_shaper(config), progress=False)
        evaluate = trainer.evaluate_during_training

        def timed(episode: int) -> dict[str, str]:
            start = time.process_time()
            try:
                return evaluate(episode)
            finally:
                spent[0] += time.process_time() - start

        trainer.evaluate_during_training = timed  # type: ignore[method-assign]
        start = time.process_time()
        trainer.run()
        total = time.process_time() - start
    points = len(config.eval_points())
    return {
        "learning_s": total - spent[0],
        "evaluations_s": spent[0],
        "points": points,
        "share": spent[0] / (total - spent[0]),
    }


def batched_speedup(world: dict[str, Any]) -> dict[str, float]:
    """Seconds of one evaluation (100 scenarios) batched and played one by one."""
    config = TrainConfig(seed=0, world=CrowdNavConfig(**world))
    import torch

    from crowdnav_pz.agents.policies.networks import make_network

    network = make_network(config, torch.Generator().manual_seed(0))
    seeds = eval_seeds(config)
    start = time.process_time()
    play_batch(make_robot_policy(config, network), config, seeds, human_policy(config), learned={})
    batched = time.process_time() - start
    env, policy, humans = (
        parallel_env(config.world),
        make_robot_policy(config, network),
        human_policy(config),
    )
    start = time.process_time()
    for seed in seeds:
        play_episode(env, lambda o, w: policy.act(o, world_state=w), humans, seed)
    alone = time.process_time() - start
    return {"batched_s": batched, "sequential_s": alone, "speedup": alone / batched}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Print and return the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200, help="RL episodes per learning")
    parser.add_argument("--il-episodes", type=int, default=30, help="imitation episodes")
    args = parser.parse_args(argv)
    torch_threads()
    results: dict[str, Any] = {}
    for name, world in WORLDS.items():
        share = eval_share(world, args.episodes, args.il_episodes)
        speed = batched_speedup(world)
        results[name] = {**share, **speed}
        print(
            f"{name}: evaluations add {share['share']:.1%} to the learning "
            f"({share['evaluations_s']:.1f} s of CPU over {share['points']} points vs "
            f"{share['learning_s']:.1f} s); one evaluation of 100 scenarios batched "
            f"{speed['batched_s']:.2f} s vs {speed['sequential_s']:.2f} s one by one "
            f"({speed['speedup']:.1f}x)",
            flush=True,
        )
    return results


def torch_threads() -> None:
    """One torch thread, as the train command runs."""
    import torch

    torch.set_num_threads(1)


if __name__ == "__main__":
    main()
