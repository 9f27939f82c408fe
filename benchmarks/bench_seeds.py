"""Many learnings in one process: what a seed dimension in the weights would buy.

Run ``python -m crowdnav_pz.benchmarks.bench_seeds``. A CADRL learning spends most of its time
in SGD (100 batches of 100 states after every RL episode, and the imitation epochs); the rest is
playing episodes (lookahead, env steps), TD targets, replay sampling and evaluation. This
module measures, in one run on one thread:

* the solo SGD step (:class:`crowdnav_pz.agents.training.sgd.ValueLearner`, the fused step a
  learning uses) per seed;
* the same step for ``K`` seeds at once (``K`` = 1, 4, 16, 64): the weights with a seed
  dimension, ``baddbmm`` forward, ``bmm`` backward, one momentum update for all seeds;
  whether its weights after the step are the solo step's bits (per seed), and its time per
  seed-step against the solo one;
* the SGD share of a short whole learning (its SGD steps x the solo step time over its wall
  time), and from it the learnings per core-hour a batched learner would reach if only its
  SGD were batched (Amdahl: ``1 / ((1 - s) + s / r)``) and if everything else were free too
  (``r / s``, the ceiling).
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
from crowdnav_pz.agents.training.sgd import ValueLearner
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.benchmarks.suite import Figure
from crowdnav_pz.experiment.plan import ExperimentConfig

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


def sgd_share(episodes: int, solo_us: float) -> float:
    """The share of a short learning's wall time its SGD steps take (steps x ``solo_us``):
    circle_crossing with one human, the robust preset, 30 imitation episodes, 2 epochs."""
    experiment = ExperimentConfig(
        preset="robust", scenario="circle_crossing", il_episodes=30, episodes=episodes,
        test_episodes=1, eval_every=0,
    )  # fmt: skip
    config = dataclasses.replace(
        experiment.train_config("none", 0), il_epochs=2, checkpoint_every=10_000
    )
    with tempfile.TemporaryDirectory() as folder:
        trainer = Trainer(config, Path(folder) / "run", progress=False)
        start = time.perf_counter()
        trainer.run()
        elapsed = time.perf_counter() - start
        imitation = -(-len(trainer.robot.memory) // config.batch_size) * config.il_epochs
    steps = episodes * config.train_batches + imitation
    return min(1.0, steps * solo_us * 1e-6 / elapsed)


def figures(quick: bool = True) -> list[Figure]:
    """The solo and batched SGD steps, bit equality, the SGD share and the projections."""
    torch.set_num_threads(1)
    repeat, calls = (3, 200) if quick else (5, 1000)
    solo = solo_step_us(16, repeat, calls)
    result = [Figure("solo fused SGD step, batch 100, per seed", solo, "us")]
    ratios = {}
    for count in SEEDS:
        batched = batched_step_us(count, repeat, calls)
        ratios[count] = solo / batched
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
    share = sgd_share(20 if quick else 100, solo)
    result.append(Figure("SGD share of a learning's wall time", share, ""))
    for count in SEEDS:
        amdahl = 1.0 / ((1.0 - share) + share / ratios[count])
        result.append(
            Figure(f"K={count}: learnings per core-hour x, SGD batched only", amdahl, "x")
        )
    result.append(
        Figure("K=16: ceiling x, every other cost free", ratios[16] / share, "x", target=">= 3")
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
