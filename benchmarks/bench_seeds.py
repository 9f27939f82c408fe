"""Many learnings in one process: the seed-batched SGD step, and whole learnings together.

Run ``python -m crowdnav_pz.benchmarks.bench_seeds`` (``--full``: 100 RL episodes per
learning and K up to 64). A CADRL learning spends most of its time in SGD (100 batches of 100
states after every RL episode, and the imitation epochs); the rest is playing episodes
(lookahead, env steps), TD targets, replay sampling and evaluation. In one run, on one thread:

* the solo SGD step (:class:`crowdnav_pz.agents.training.sgd.ValueLearner`, the fused step a
  learning uses) per seed, against the same step for ``K`` seeds at once (``K`` = 1, 4, 16,
  64; :class:`SeedBatchedSGD`, the arithmetic of
  :class:`crowdnav_pz.agents.training.seeds.SeedGroup`), and whether the batched step leaves
  every seed with the solo step's bits;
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
from crowdnav_pz.agents.training.seeds import train_together
from crowdnav_pz.agents.training.sgd import ValueLearner
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.benchmarks.suite import Figure
from crowdnav_pz.experiment.plan import ExperimentConfig
from crowdnav_pz.experiment.shapers import build_shaper

BATCH = 100
"""States per SGD batch (the learner's)."""
SEEDS = (1, 4, 16, 64)
"""Seed counts of the batched step."""


class SeedBatchedSGD:
    """The fused SGD step of ``K`` MLP value networks (one human per state) at once.

    Parameters are stacked over a leading seed dimension in torch's layout: ``weights[k]``
    ``(K, out, in)``, ``biases[k]`` ``(K, 1, out)``; one flat momentum buffer for all of them.
    The kernels are the solo step's with a seed dimension (``baddbmm`` for ``addmm``, ``bmm``
    for ``mm``, ``threshold_backward`` for ReLU), except the last layer's forward (100 -> 1),
    one ``addmm`` per seed: its batched form rounds differently.
    """

    def __init__(self, networks: list[MLPValueNetwork], rate: float, momentum: float = 0.9):
        layers = [network.linears for network in networks]
        self.count = len(networks)
        shapes = [(self.count, *layer.weight.shape) for layer in layers[0]]
        shapes += [(self.count, 1, layer.out_features) for layer in layers[0]]
        sizes = [int(np.prod(shape)) for shape in shapes]
        padded = [-(-size // 16) * 16 for size in sizes]  # 64-byte aligned pieces, as solo
        self.flat = torch.zeros(sum(padded))
        self.buffer = torch.zeros(sum(padded))
        self.grad = torch.zeros(sum(padded))
        starts = np.concatenate(([0], np.cumsum(padded)[:-1])).tolist()

        def views(flat: torch.Tensor) -> list[torch.Tensor]:
            return [
                flat[a : a + n].view(shape)
                for a, n, shape in zip(starts, sizes, shapes, strict=True)
            ]

        self.params, self.grads = views(self.flat), views(self.grad)
        self.buffers = views(self.buffer)
        depth = len(layers[0])
        for index in range(depth):
            self.params[index].copy_(torch.stack([ls[index].weight.detach() for ls in layers]))
            bias = torch.stack([ls[index].bias.detach() for ls in layers])[:, None, :]
            self.params[depth + index].copy_(bias)
        self.rate, self.momentum, self.depth = rate, momentum, depth

    def step(self, states: torch.Tensor, targets: torch.Tensor) -> None:
        """One SGD step of every seed on its batch: ``states`` ``(K, B, 13)``, ``targets``
        ``(K, B)``."""
        depth, params, grads = self.depth, self.params, self.grads
        weights, biases = params[:depth], params[depth:]
        activations = [states]
        for index in range(depth - 1):
            out = torch.baddbmm(biases[index], activations[-1], weights[index].transpose(1, 2))
            activations.append(out.relu_())
        last, hidden = weights[-1], activations[-1]
        values = torch.stack(
            [torch.addmm(biases[-1][k], hidden[k], last[k].t()) for k in range(self.count)]
        )
        batch = states.shape[1]
        grad = torch.sub(values[..., 0], targets).mul_(2.0 / batch).unsqueeze(-1)
        for index in reversed(range(depth)):
            below = activations[index]
            torch.bmm(grad.transpose(1, 2), below, out=grads[index])
            torch.sum(grad, 1, keepdim=True, out=grads[depth + index])
            if index:
                if index == depth - 1:  # (B, 1) x (1, 100): the solo step's broadcast product
                    grad = grad * weights[index]
                else:
                    grad = torch.bmm(grad, weights[index])
                grad = _threshold_backward(grad, below, 0)
        self.buffer.mul_(self.momentum).add_(self.grad)
        torch._foreach_add_(self.params, self.buffers, alpha=-self.rate)


_threshold_backward = torch.ops.aten.threshold_backward
"""ReLU's backward (the solo step's kernel)."""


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
    """Microseconds per seed of one :class:`SeedBatchedSGD` step of ``count`` seeds."""
    states, targets = _data(count)
    sgd = SeedBatchedSGD(_networks(count), 0.001)
    x, t = torch.from_numpy(states[:, :, 0]), torch.from_numpy(targets)
    return _best(lambda: sgd.step(x, t), repeat, max(1, calls // count)) / count * 1e6


def bits_equal(count: int, steps: int = 3) -> bool:
    """Whether ``steps`` batched steps leave every seed's weights with the solo steps' bits."""
    states, targets = _data(count)
    solo = _networks(count)
    learners = [ValueLearner(network, 0.001) for network in solo]
    sgd = SeedBatchedSGD(_networks(count), 0.001)
    x, t = torch.from_numpy(states[:, :, 0]), torch.from_numpy(targets)
    for _ in range(steps):
        for k, learner in enumerate(learners):
            learner.train_batch(states[k], targets[k])
        sgd.step(x, t)
    for k, network in enumerate(solo):
        for index, layer in enumerate(network.linears):
            if not torch.equal(layer.weight.detach(), sgd.params[index][k]):
                return False
            if not torch.equal(layer.bias.detach(), sgd.params[sgd.depth + index][k, 0]):
                return False
    return True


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
