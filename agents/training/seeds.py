"""Several seeds' learnings in one process, their SGD steps batched over a seed dimension.

A CADRL learning spends most of its time in SGD: after every RL episode, ``train_batches``
steps on batches of ``batch_size`` states, each a handful of small matrix products. For ``K``
learnings that differ only in their seed, :func:`train_together` runs their
:meth:`~crowdnav_pz.agents.training.train.Trainer.phases` in lockstep, one RL episode each per
round, and trains the robots' value networks of every seed whose step is due in one batched
step (:class:`SeedGroup`): ``baddbmm``/``bmm`` over a seed dimension where a solo step calls
``addmm``/``mm``.

**Each learning's files are the bytes it has alone** (tested for every run file): the seeds
share nothing but storage, each draws its batches from its own generator in its own order, and
the batched kernels give the solo kernels' bits: the seed-major storage gives every seed the
solo learner's exact layout (64-byte aligned pieces), the batched products give ``addmm``'s and
``mm``'s bits for these shapes on the machines tested, and the last layer's forward (100 -> 1),
whose batched form rounds differently, is one ``addmm`` per seed. Where a round cannot batch
(not every seed due, batches of different sizes, other learning rates), the seeds step alone
on the same storage.

Storage: every network's parameters become views of one flat float32 vector of ``K`` blocks,
block ``k`` laid out exactly as :class:`~crowdnav_pz.agents.training.sgd.ValueLearner` lays out
its flat momentum buffer (each parameter's piece starting on a 64-byte boundary); the momentum
buffers and gradients are two more such vectors, and each seed's
:class:`~crowdnav_pz.agents.training.sgd.ValueLearner` uses its blocks of them.

The imitation phase (its demonstrations and epochs) and everything after RL (the model, the
tests) run seed by seed. Only the robot's learner is batched; learned humans are refused.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Generator, Sequence
from typing import Any

import numpy as np
import torch

from crowdnav_pz.agents.policies.mlp import MLPValueNetwork
from crowdnav_pz.agents.training.learner import Learner
from crowdnav_pz.agents.training.sgd import ValueLearner, make_learner
from crowdnav_pz.agents.training.train import Trainer, _install_sigint, _restore_sigint

_ALIGN = 16
"""Float32 elements per 64 bytes (the solo learner's alignment of each piece)."""
_threshold_backward = torch.ops.aten.threshold_backward
"""ReLU's backward (the solo step's kernel)."""


class SeedBatch:
    """``K`` MLP value networks in shared seed-major storage, and their batched SGD step.

    Args:
        networks: CADRL's MLPs (the same layout); their parameters become views of
            :attr:`parameters` (same values), so everything that uses a network (its policy's
            lookahead, ``state_dict``) sees the batched updates.

    Raises:
        ValueError: no network, or one that is not CADRL's MLP.
    """

    def __init__(self, networks: Sequence[MLPValueNetwork]) -> None:
        if not networks:
            raise ValueError("a seed batch needs at least one network")
        for network in networks:
            if type(network) is not MLPValueNetwork:
                raise ValueError(
                    f"seeds batch CADRL's MLP value network only, not {type(network).__name__}"
                )
        count = len(networks)
        first = networks[0].linears
        shapes = [tuple(layer.weight.shape) for layer in first]
        shapes += [tuple(layer.bias.shape) for layer in first]
        sizes = [int(np.prod(shape)) for shape in shapes]
        padded = [-(-size // _ALIGN) * _ALIGN for size in sizes]
        starts = np.concatenate(([0], np.cumsum(padded)[:-1])).astype(int).tolist()
        block = int(sum(padded))
        self.count, self.depth = count, len(first)
        self.parameters = torch.zeros(count * block)
        """Every network's parameters, ``K`` blocks laid out as the solo learner's flat buffer."""
        self.buffers = torch.zeros(count * block)
        """The momentum buffers, the same layout."""
        self.gradients = torch.zeros(count * block)
        """The gradients, the same layout."""
        blocks = [flat.view(count, block) for flat in (self.parameters, self.buffers,
                                                       self.gradients)]  # fmt: skip

        def stacked(flat: torch.Tensor) -> list[torch.Tensor]:
            """``(K, *shape)`` views of every parameter's piece over the seeds."""
            return [
                flat[:, start : start + size].view(count, *shape)
                for start, size, shape in zip(starts, sizes, shapes, strict=True)
            ]

        self._parameters, self._buffers, self._gradients = (stacked(b) for b in blocks)
        self._buffer_blocks, self._gradient_blocks = blocks[1], blocks[2]
        for k, network in enumerate(networks):
            parameters = [layer.weight for layer in network.linears]
            parameters += [layer.bias for layer in network.linears]
            for index, parameter in enumerate(parameters):
                view = self._parameters[index][k]
                view.copy_(parameter.detach())
                parameter.data = view
            network.__dict__.pop("_detached", None)  # views of the old parameters

    def storage(self, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Seed ``k``'s momentum buffer and gradient blocks, for its fused
        :class:`~crowdnav_pz.agents.training.sgd.ValueLearner` (``storage=``)."""
        return self._buffer_blocks[k], self._gradient_blocks[k]

    def step(
        self,
        batches: Sequence[tuple[np.ndarray, np.ndarray]],
        learning_rate: float,
        momentum: float,
    ) -> list[float]:
        """One SGD step of every seed on its batch ``(states (B, H, 13), targets (B,))``, the
        same shape for all: the solo step's arithmetic over a seed dimension (MSE of the
        minimum over the humans, SGD with momentum); returns each seed's loss before it."""
        count, depth = len(batches), self.depth
        if count != self.count:
            raise ValueError(f"{count} batches for a batch of {self.count} seeds")
        batch, humans = batches[0][0].shape[0], batches[0][0].shape[1]
        states = torch.from_numpy(
            np.stack([np.ascontiguousarray(s, dtype=np.float32) for s, _ in batches])
        ).view(count, batch * humans, -1)
        targets = torch.from_numpy(np.stack([np.asarray(t, dtype=np.float32) for _, t in batches]))
        weights, biases = self._parameters[:depth], self._parameters[depth:]
        activations = [states]
        for index in range(depth - 1):
            bias = biases[index].unsqueeze(1)
            out = torch.baddbmm(bias, activations[-1], weights[index].transpose(1, 2))
            activations.append(out.relu_())
        hidden, last, last_bias = activations[-1], weights[-1], biases[-1]
        values = torch.stack([torch.addmm(last_bias[k], hidden[k], last[k].t())
                              for k in range(count)])  # fmt: skip
        scale = 2.0 / batch
        if humans == 1:
            error = torch.sub(values.view(count, batch), targets)
            grad = torch.mul(error, scale).view(count, batch, 1)
        else:
            pairs = values.view(count, batch, humans)
            minimum, index = torch.min(pairs, 2, keepdim=True)
            error = torch.sub(minimum.view(count, batch), targets)
            grad = torch.zeros_like(pairs)
            grad.scatter_(2, index, torch.mul(error, scale).view(count, batch, 1))
            grad = grad.view(count, batch * humans, 1)
        losses = [float(torch.square(error[k]).mean()) for k in range(count)]
        gradients = self._gradients
        for index in reversed(range(depth)):
            below = activations[index]
            gradients[index].copy_(torch.bmm(grad.transpose(1, 2), below))
            gradients[depth + index].copy_(torch.sum(grad, 1))
            if index:
                if index == depth - 1:  # (rows, 1) x (1, 100): the solo step's broadcast product
                    grad = torch.mul(grad, weights[index])
                else:
                    grad = torch.bmm(grad, weights[index])
                grad = _threshold_backward(grad, below, 0)
        self.buffers.mul_(momentum).add_(self.gradients)
        torch._foreach_add_(self._parameters, self._buffers, alpha=-learning_rate)
        return losses


class SeedGroup:
    """``K`` learners' robots in one :class:`SeedBatch`, and their due SGD steps.

    Args:
        learners: the learners (CADRL's MLP each, the same settings); each gets a fresh fused
            SGD learner on its blocks of the batch's buffers. Build the group before the
            learners train or act.

    Raises:
        ValueError: a network that is not CADRL's MLP.
    """

    def __init__(self, learners: Sequence[Learner]) -> None:
        if not learners:
            raise ValueError("a seed group needs at least one learner")
        self.learners = list(learners)
        self.batch = SeedBatch([learner.network for learner in learners])
        for k, learner in enumerate(self.learners):
            learner.sgd_storage = self.batch.storage(k)
            learner.sgd = make_learner(
                learner.network, learner.sgd.learning_rate, learner.sgd.momentum,
                storage=learner.sgd_storage,
            )  # fmt: skip

    def train(self, due: Sequence[int]) -> dict[int, list[float]]:
        """The SGD steps due after an RL episode for the learners at indices ``due``, each on
        its own batches in its own order; returns each one's losses (empty while its memory is
        empty), as :meth:`Learner.train_due` would."""
        losses: dict[int, list[float]] = {k: [] for k in due}
        active = sorted(k for k in due if len(self.learners[k].memory))  # the batch's order
        if not active:
            return losses
        config = self.learners[active[0]].config
        for _ in range(config.train_batches):
            batches = {}
            for k in active:
                learner = self.learners[k]
                batches[k] = learner.memory.sample(learner.rng, config.batch_size)
            if self._batchable(active, batches):
                sgd = self.learners[active[0]].sgd
                step = self.batch.step(
                    [batches[k] for k in active], sgd.learning_rate, sgd.momentum
                )
                for k, loss in zip(active, step, strict=True):
                    losses[k].append(loss)
            else:
                for k in active:
                    losses[k].append(self.learners[k].sgd.train_batch(*batches[k]))
        return losses

    def _batchable(self, active: Sequence[int], batches: dict[int, Any]) -> bool:
        """Whether one batched step over every seed does it: all due, same batch shape, same
        rates (a fused learner each)."""
        if len(active) != len(self.learners):
            return False
        shapes = {batches[k][0].shape for k in active}
        rates = {(self.learners[k].sgd.learning_rate, self.learners[k].sgd.momentum)
                 for k in active}  # fmt: skip
        return (
            len(shapes) == 1
            and len(rates) == 1
            and all(isinstance(self.learners[k].sgd, ValueLearner) for k in active)
        )


def _check_together(trainers: Sequence[Trainer]) -> None:
    if not trainers:
        raise ValueError("train_together needs at least one trainer")
    first = dataclasses.replace(trainers[0].config, seed=0)
    for trainer in trainers:
        if dataclasses.replace(trainer.config, seed=0) != first:
            raise ValueError(
                f"learnings trained together differ in more than their seed ({trainer.out})"
            )
        if trainer.human_learners:
            raise ValueError("learnings with learned humans (humans='cadrl') train one by one")


def train_together(trainers: Sequence[Trainer], resume: bool = False) -> list[dict[str, Any]]:
    """Run ``trainers`` (the same settings but the seed, each its own run directory) with
    their robots' SGD batched over the seeds (see the module docstring); return each one's
    evaluation metrics, as :meth:`Trainer.run` would.

    Ctrl-C asks every learning to stop at its next episode boundary (each writes its
    checkpoint); after all have stopped, the first learning's exception is raised (a
    :class:`~crowdnav_pz.agents.training.train.TrainingInterrupted`, or the error of a
    learning that failed: the others run on to their end first).
    """
    outcomes = run_together(trainers, resume)
    for outcome in outcomes:
        if isinstance(outcome, BaseException):
            raise outcome
    return outcomes  # type: ignore[return-value]


def run_together(
    trainers: Sequence[Trainer], resume: bool = False
) -> list[dict[str, Any] | Exception]:
    """:func:`train_together` that returns, per learning, its evaluation metrics or the
    exception that ended it (a stop at a checkpoint, or a failure), instead of raising."""
    _check_together(trainers)
    group = SeedGroup([trainer.robot for trainer in trainers])

    def stop_all() -> None:
        for trainer in trainers:
            trainer.request_stop()

    previous = _install_sigint(stop_all)
    try:
        return _lockstep(group, [trainer.phases(resume) for trainer in trainers])
    finally:
        _restore_sigint(previous)


def _lockstep(
    group: SeedGroup, runs: list[Generator[Learner, list[float], dict[str, Any]]]
) -> list[dict[str, Any] | Exception]:
    """Advance every run to its next due SGD step, train the due ones together, repeat."""
    outcomes: list[dict[str, Any] | Exception | None] = [None] * len(runs)
    sends: dict[int, list[float] | None] = dict.fromkeys(range(len(runs)))
    while sends:
        due = []
        for k, value in sends.items():
            try:
                runs[k].send(value) if value is not None else next(runs[k])
                due.append(k)
            except StopIteration as stop:
                outcomes[k] = stop.value
            except Exception as error:  # kept: the others run on to their end
                outcomes[k] = error
        sends = dict(group.train(due)) if due else {}
    return [outcome for outcome in outcomes if outcome is not None]
