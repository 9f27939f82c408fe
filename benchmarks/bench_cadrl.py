"""CADRL speed: one greedy decision, one training batch, one RL episode, one full learning.

Run ``python -m crowdnav_pz.benchmarks.bench_cadrl`` (add ``--full`` for a whole default learning:
IL 300 + RL 1001 + 500 tests, about a minute or two). Single-threaded torch, as training runs. Each
micro figure is the best of several timed loops.

Targets: a decision <= 100 us; a full learning < 60 s on one core. The authors'
CrowdNav-based code, timed on this kind of machine: 26.7 ms per decision, about 1 s per
early RL episode, 35-40 minutes per learning.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import torch

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.cadrl import CADRLPolicy
from crowdnav_pz.agents.policies.networks import make_network
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.agents.training.sgd import make_learner
from crowdnav_pz.agents.training.train import Trainer


def _network() -> object:
    """The default run's value network (CADRL's MLP), seed 0."""
    return make_network(TrainConfig(), torch.Generator().manual_seed(0))


def best_us(function, number: int, repeat: int) -> float:
    """Best time per call over ``repeat`` loops of ``number`` calls (us)."""
    return min(timeit.repeat(function, number=number, repeat=repeat)) / number * 1e6


def bench_decision(number: int, repeat: int, num_humans: int = 1) -> float:
    """Microseconds per greedy decision (81 actions, constant-velocity lookahead)."""
    scenario = "paper" if num_humans == 1 else "circle_crossing"
    env = parallel_env(scenario=scenario, num_humans=num_humans)
    observations, _ = env.reset(seed=0)
    policy = CADRLPolicy(network=_network())
    observation = observations["robot_0"]
    return best_us(lambda: policy.act(observation), number, repeat)


def bench_batch(number: int, repeat: int) -> float:
    """Microseconds per SGD step of batch 100 (forward, backward, momentum update).

    The batches cycle through 100 different random ones, as replay sampling gives: repeating
    one batch drives the momentum buffers of dead units into float32 subnormals (``0.9 x``
    a subnormal of a few ulps rounds back to itself), which makes every element-wise kernel
    several times slower than in a real learning.
    """
    learner = make_learner(_network(), 0.001)  # the MLP's fused step
    rng = np.random.default_rng(0)
    batches = [
        (rng.normal(size=(100, 1, 13)).astype(np.float32), rng.normal(size=100).astype(np.float32))
        for _ in range(100)
    ]
    cycle = itertools.cycle(batches)
    return best_us(lambda: learner.train_batch(*next(cycle)), number, repeat)


def bench_episode(repeat: int) -> tuple[float, int]:
    """Milliseconds per RL-style episode (epsilon 0.5, ORCA human, no training) and its steps."""
    env = parallel_env()
    policy = CADRLPolicy(network=_network())
    humans = ORCAPolicy()
    rng = np.random.default_rng(0)

    def robot(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
        return policy.act(observation, epsilon=0.5, rng=rng)

    steps = play_episode(env, robot, humans, 0).steps
    best = min(timeit.repeat(lambda: play_episode(env, robot, humans, 0), number=1, repeat=repeat))
    return best * 1e3, steps


def bench_full(seed: int) -> dict[str, float]:
    """Seconds of a whole default learning, per phase."""
    with tempfile.TemporaryDirectory() as folder:
        trainer = Trainer(TrainConfig(seed=seed), Path(folder) / "run", progress=False)
        trainer._prepare_directory(resume=False)
        times = {}
        start = time.perf_counter()
        trainer.imitate()
        times["imitation (300 episodes, 50 epochs)"] = time.perf_counter() - start
        trainer.phase = 1
        trainer.robot.copy_to_target()
        start = time.perf_counter()
        trainer.reinforce()
        times["RL (1001 episodes x 100 batches)"] = time.perf_counter() - start
        start = time.perf_counter()
        metrics = trainer.test()
        times["evaluation (500 episodes)"] = time.perf_counter() - start
        times["total"] = sum(times.values())
        times["success_rate"] = metrics["success_rate"]
    return times


def figures(quick: bool = True, full: bool = False, seed: int = 4) -> list:
    """:func:`main`'s rows as :class:`crowdnav_pz.benchmarks.suite.Figure` (``full``: the whole
    learning).

    Quick: half the calls per timed loop and 3 timed loops (3 episodes).
    """
    from crowdnav_pz.benchmarks.suite import Figure

    torch.set_num_threads(1)
    scale, repeat = (0.5, 3) if quick else (1.0, 5)

    def calls(number: int) -> int:
        return max(1, round(number * scale))

    episode_ms, steps = bench_episode(3 if quick else 5)
    result = [
        Figure(
            "greedy decision, 81 actions, 1 human",
            bench_decision(calls(2000), repeat),
            "us",
            target="<= 100",
        ),
        Figure(
            "greedy decision, 81 actions, 5 humans", bench_decision(calls(1000), repeat, 5), "us"
        ),
        Figure("SGD step, batch 100", bench_batch(calls(1000), repeat), "us"),
        Figure(f"RL episode ({steps} steps, no training)", episode_ms, "ms"),
    ]
    if full:
        for name, value in bench_full(seed).items():
            if name == "success_rate":
                result.append(Figure(f"full learning (seed {seed}): success rate", value, ""))
            else:
                target = "< 60" if name == "total" else ""
                result.append(Figure(f"full learning: {name}", value, "s", target=target))
    return result


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="also time a whole default learning")
    parser.add_argument("--seed", type=int, default=4, help="seed of the full learning")
    options = parser.parse_args()
    torch.set_num_threads(1)
    episode_ms, steps = bench_episode(5)
    rows = [
        ("greedy decision, 81 actions, 1 human", bench_decision(2000, 5), "us", "100"),
        ("greedy decision, 81 actions, 5 humans", bench_decision(1000, 5, 5), "us", ""),
        ("SGD step, batch 100", bench_batch(1000, 5), "us", ""),
        (f"RL episode ({steps} steps, no training)", episode_ms, "ms", ""),
    ]
    if options.full:
        for name, seconds in bench_full(options.seed).items():
            if name == "success_rate":
                print(f"# full learning (seed {options.seed}) success rate: {seconds}")
            else:
                rows.append(
                    (f"full learning: {name}", seconds, "s", "60" if name == "total" else "")
                )
    print(f"| {'figure':52s} | {'best':>9s} | unit | target |")
    print(f"|{'-' * 54}|{'-' * 11}|------|--------|")
    for name, value, unit, target in rows:
        print(f"| {name:52s} | {value:9.1f} | {unit:4s} | {target:>6s} |")


if __name__ == "__main__":
    main()
