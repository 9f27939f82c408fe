"""Many learnings in one process: the seed-batched SGD step, and whole learnings together.

Run ``python -m crowdnav_pz.benchmarks.bench_seeds`` (``--full``: 100 RL episodes per
learning and K up to 64). A CADRL learning spends most of its time in SGD (100 batches of 100
states after every RL episode, and the imitation epochs); the rest is playing episodes
(lookahead, env steps), TD targets, replay sampling and evaluation. In one run, on one thread:

* the solo SGD step (:class:`crowdnav_pz.agents.training.sgd.ValueLearner`, the fused step a
  learning uses) per seed, against the same step for ``K`` seeds at once (``K`` = 1, 4, 16,
  64; :class:`crowdnav_pz.agents.training.seeds.SeedBatch`, what
  :func:`~crowdnav_pz.agents.training.seeds.train_together` steps), and whether the batched
  step leaves every seed with the solo step's bits;
* whole short learnings (circle_crossing, one human, CADRL+DTA): the wall time per learning of
  ``K`` learnings trained together (:func:`crowdnav_pz.agents.training.seeds.train_together`)
  against the same ``K`` trained one after the other; the ratio is the inverse of the gain in
  learnings per core-hour.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from crowdnav_pz.agents.policies.mlp import MLPValueNetwork
from crowdnav_pz.agents.training.seeds import SeedBatch, train_together
from crowdnav_pz.agents.training.sgd import ValueLearner
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.benchmarks.suite import Figure
from crowdnav_pz.experiment.plan import ExperimentConfig
from crowdnav_pz.experiment.shapers import build_shaper

BATCH = 100
"""States per SGD batch (the learner's)."""
SEEDS = (1, 4, 16, 64)
"""Seed counts of the batched step."""


def _networks(count: int) -> list[MLPValueNetwork]:
    return [MLPValueNetwork(torch.Generator().manual_seed(seed)) for seed in range(count)]


def _data(count: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    states = rng.standard_normal((count, BATCH, 1, 13)).astype(np.float32)
    return states, rng.standard_normal((count, BATCH)).astype(np.float32)


def _best(function, repeat: int, calls: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def solo_step_us(count: int, repeat: int, calls: int) -> float:
    """Microseconds per seed of ``count`` solo fused SGD steps, one after the other."""
    states, targets = _data(count)
    learners = [ValueLearner(network, 0.001) for network in _networks(count)]

    def run() -> None:
        for k, learner in enumerate(learners):
            learner.train_batch(states[k], targets[k])

    return _best(run, repeat, max(1, calls // count)) / count * 1e6


def batched_step_us(count: int, repeat: int, calls: int) -> float:
    """Microseconds per seed of one :meth:`SeedBatch.step` of ``count`` seeds."""
    states, targets = _data(count)
    seeds = SeedBatch(_networks(count))
    batches = [(states[k], targets[k]) for k in range(count)]
    seconds = _best(lambda: seeds.step(batches, 0.001, 0.9), repeat, max(1, calls // count))
    return seconds / count * 1e6


def bits_equal(count: int, steps: int = 3) -> bool:
    """Whether ``steps`` batched steps leave every seed's weights with the solo steps' bits."""
    states, targets = _data(count)
    solo, batched = _networks(count), _networks(count)
    learners = [ValueLearner(network, 0.001) for network in solo]
    seeds = SeedBatch(batched)
    batches = [(states[k], targets[k]) for k in range(count)]
    for _ in range(steps):
        for k, learner in enumerate(learners):
            learner.train_batch(states[k], targets[k])
        seeds.step(batches, 0.001, 0.9)
    return all(
        torch.equal(a.detach(), b.detach())
        for one, other in zip(solo, batched, strict=True)
        for a, b in zip(one.parameters(), other.parameters(), strict=True)
    )


def _learning_configs(count: int, episodes: int) -> list:
    """``count`` short learnings (seeds 0 ..): circle_crossing with one human, the robust
    preset, CADRL+DTA, 30 imitation episodes and 5 epochs, no evaluation during training."""
    experiment = ExperimentConfig(
        preset="robust", scenario="circle_crossing", il_episodes=30, episodes=episodes,
        test_episodes=10, eval_every=0, methods=("dta",),
    )  # fmt: skip
    return [
        dataclasses.replace(experiment.train_config("dta", seed), il_epochs=5,
                            checkpoint_every=10_000)
        for seed in range(count)
    ]  # fmt: skip


def learnings_seconds(count: int, episodes: int, together: bool) -> float:
    """Wall seconds per learning of ``count`` short learnings, one after the other or trained
    together (:func:`crowdnav_pz.agents.training.seeds.train_together`)."""
    with tempfile.TemporaryDirectory() as folder:
        trainers = [
            Trainer(config, Path(folder) / str(config.seed), shaper=build_shaper(config),
                    progress=False)
            for config in _learning_configs(count, episodes)
        ]  # fmt: skip
        start = time.perf_counter()
        if together:
            train_together(trainers)
        else:
            for trainer in trainers:
                trainer.run()
        return (time.perf_counter() - start) / count


def figures(quick: bool = True) -> list[Figure]:
    """The solo and batched SGD steps with their bit equality, then whole learnings: per
    learning, solo against trained together, for each seed count."""
    torch.set_num_threads(1)
    repeat, calls = (3, 200) if quick else (5, 1000)
    solo = solo_step_us(16, repeat, calls)
    result = [Figure("solo fused SGD step, batch 100, per seed", solo, "us")]
    for count in SEEDS:
        batched = batched_step_us(count, repeat, calls)
        same = "same bits" if bits_equal(count) else "other bits"
        result.append(
            Figure(
                f"K={count} seeds batched, per seed-step ({same} as solo)",
                batched,
                "us",
                anchor=solo,
                anchor_name="solo step",
            )
        )
    episodes = 20 if quick else 100
    for count in SEEDS[:3] if quick else SEEDS:
        alone = learnings_seconds(count, episodes, together=False)
        together = learnings_seconds(count, episodes, together=True)
        result.append(
            Figure(
                f"K={count}: a learning ({episodes} RL episodes) trained together vs alone",
                together,
                "s",
                anchor=alone,
                anchor_name="alone",
                target="<= 0.33" if count == 16 else "",
            )
        )
    return result


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="longer loops and learning")
    arguments = parser.parse_args()
    from crowdnav_pz.benchmarks.suite import table

    print(table([("seeds", figure) for figure in figures(quick=not arguments.full)]))


if __name__ == "__main__":
    main()
