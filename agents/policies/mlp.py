"""CADRL's value network: an MLP 13 -> 150 -> 100 -> 100 -> 1 per pair, the minimum over humans.

Chen, Liu, Everett and How (2017), as CrowdNav packages it: the MLP (ReLU between layers)
scores the rotated joint state of the agent with each other agent, and the state's value is
the minimum over those pairwise values (the worst one decides). It follows
:class:`crowdnav_pz.agents.policies.networks.StateValueNetwork` (registered as ``mlp``, the
default).

Besides its autograd ``forward``, the MLP has fast paths that give the same bits: numpy
evaluation on detached views of its parameters (:meth:`MLPValueNetwork.values`,
:func:`evaluate`), forward passes into preallocated outputs (:func:`forward_into`, CADRL's
lookahead, then :func:`pair_minimum`), blocks with the last layer's row count fixed
(:func:`values_in_blocks`), and the fused SGD step of
:class:`crowdnav_pz.agents.training.sgd.ValueLearner`.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numpy as np
import torch

from crowdnav_pz.agents.policies.rotation import ROTATED_SIZE

if TYPE_CHECKING:
    from crowdnav_pz.agents.training.settings import TrainConfig

LAYERS: tuple[int, ...] = (ROTATED_SIZE, 150, 100, 100, 1)
"""Widths of the value network, input to output."""
_min = np.minimum.reduce


class MLPValueNetwork(torch.nn.Module):
    """CADRL's value network: 13 -> 150 -> 100 -> 100 -> 1 with ReLU between layers on each
    pair, the minimum over the pairs.

    Args:
        generator: draws the initial weights (PyTorch's default ``Linear`` init); None: the
            global RNG, as ``torch.nn.Linear`` does.
    """

    def __init__(self, generator: torch.Generator | None = None) -> None:
        super().__init__()
        layers: list[torch.nn.Module] = []
        for index, (width_in, width_out) in enumerate(itertools.pairwise(LAYERS)):
            layers.append(torch.nn.Linear(width_in, width_out))
            if index < len(LAYERS) - 2:
                layers.append(torch.nn.ReLU())
        self.layers = torch.nn.Sequential(*layers)
        if generator is not None:
            self.reset_parameters(generator)

    def reset_parameters(self, generator: torch.Generator) -> None:
        """PyTorch's default ``Linear`` init, drawn from ``generator`` (not the global RNG)."""
        with torch.no_grad():
            for layer in self.linears:
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.uniform_(-bound, bound, generator=generator)

    @property
    def linears(self) -> list[torch.nn.Linear]:
        """The four linear layers, input first."""
        return [m for m in self.layers if isinstance(m, torch.nn.Linear)]

    def pairwise(self, rotated: torch.Tensor) -> torch.Tensor:
        """The MLP alone: values ``(..., 1)`` of rotated joint states ``(..., 13)``."""
        return self.layers(rotated)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """Values ``(B,)`` of states ``(B, H, 13)``: the minimum over the ``H`` pairs."""
        return self.layers(states)[..., 0].min(dim=-1).values

    def values(self, states: np.ndarray) -> np.ndarray:
        """Values float64 ``(...)`` of states ``(..., H, 13)`` without autograd
        (:func:`evaluate`, then the minimum over the pairs)."""
        return evaluate(self, states).min(axis=-1)


def build_mlp(config: TrainConfig, generator: torch.Generator | None) -> MLPValueNetwork:
    """The ``mlp`` entry of :data:`crowdnav_pz.agents.policies.networks.NETWORKS` (no setting of
    ``config`` changes it)."""
    return MLPValueNetwork(generator)


def detached_views(network: MLPValueNetwork) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """``(weight^T, bias)`` of each linear layer, detached views of the parameters (kept on the
    network: they stay valid while the parameters are updated in place)."""
    views = network.__dict__.get("_detached")
    if views is None:
        views = [(layer.weight.detach().t(), layer.bias.detach()) for layer in network.linears]
        network.__dict__["_detached"] = views
    return views


def evaluate(network: MLPValueNetwork, rotated: np.ndarray) -> np.ndarray:
    """Pairwise values of rotated joint states ``(..., 13)`` as float64 ``(...)``, without
    autograd.

    Runs on detached views of the parameters (so no autograd bookkeeping and no context
    manager), which stay valid while the parameters are updated in place.
    """
    flat = torch.from_numpy(
        np.ascontiguousarray(rotated, dtype=np.float32).reshape(-1, ROTATED_SIZE)
    )
    views = detached_views(network)
    hidden = flat
    last = len(views) - 1
    for index, (weight_t, bias) in enumerate(views):
        hidden = torch.addmm(bias, hidden, weight_t)
        if index < last:
            hidden = hidden.relu_()
    return hidden.numpy().astype(np.float64).reshape(rotated.shape[:-1])


def hidden_buffers(rows: int) -> list[torch.Tensor]:
    """Fresh outputs of :func:`forward_into` for ``rows`` pairwise states: one float32
    ``(rows, width)`` tensor per layer (fresh ``torch.empty`` ones: MKL's products can depend
    on the output's alignment)."""
    return [torch.empty(rows, width) for width in LAYERS[1:]]


def forward_into(
    network: MLPValueNetwork, rotated: torch.Tensor, hidden: list[torch.Tensor]
) -> None:
    """Pairwise values of rotated states ``(N, 13)`` into preallocated outputs.

    The same ``addmm`` and in-place ReLU calls as :func:`evaluate` (so the same bits).

    Args:
        network: the value network.
        rotated: float32 ``(N, 13)``.
        hidden: :func:`hidden_buffers` of ``N`` rows; the last, ``(N, 1)``, receives the
            pairwise values (aggregate them with :func:`pair_minimum`).
    """
    views = detached_views(network)
    layer_input = rotated
    last = len(views) - 1
    for index, (weight_t, bias) in enumerate(views):
        layer_input = torch.addmm(bias, layer_input, weight_t, out=hidden[index])
        if index < last:
            layer_input.relu_()


def pair_minimum(values: np.ndarray, humans: int) -> np.ndarray:
    """The MLP's aggregation: the minimum over each state's ``humans`` pairwise values, from
    values ``(N * humans, 1)`` (each state's pairs in a row) to ``(N,)`` (a view for one
    human)."""
    return values[:, 0] if humans == 1 else _min(values.reshape(-1, humans), axis=1)


def values_in_blocks(
    network: MLPValueNetwork, rotated: torch.Tensor, rows: int, humans: int
) -> np.ndarray:
    """Values float32 ``(N * rows / humans,)`` of rotated states ``(N * rows, 13)`` (each
    state's ``humans`` pairs in a row), with the bits of :func:`forward_into` on each block of
    ``rows``: the first three layers run on all rows in one product each (they give the same
    bits for any row count), the last one (100 -> 1) once per block, on copies laid out as
    :func:`forward_into` lays them out (MKL's product with one output column rounds
    differently for other row counts)."""
    views = detached_views(network)
    hidden = rotated
    for weight_t, bias in views[:-1]:
        hidden = torch.addmm(bias, hidden, weight_t).relu_()
    weight_t, bias = views[-1]
    block_in = torch.empty(rows, weight_t.shape[0])
    block_out = torch.empty(rows, 1)
    values = np.empty((len(hidden), 1), dtype=np.float32)
    for start in range(0, len(hidden), rows):
        block_in.copy_(hidden[start : start + rows])
        torch.addmm(bias, block_in, weight_t, out=block_out)
        values[start : start + rows] = block_out.numpy()
    return pair_minimum(values, humans)
