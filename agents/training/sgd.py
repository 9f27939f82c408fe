"""How a value network is trained: fused SGD for CADRL's MLP, autograd for any other network.

:func:`make_learner` picks the trainer of a network: :class:`ValueLearner` (below) for
:class:`~crowdnav_pz.agents.policies.mlp.MLPValueNetwork`, :class:`AutogradLearner`
(``loss.backward()`` and ``torch.optim.SGD`` with the same momentum) for any other
:class:`~crowdnav_pz.agents.policies.networks.StateValueNetwork`. Both regress the network's values
onto targets by mean squared error and take ``train_batch(states (B, H, 13), targets (B,))``.

The fused SGD-with-momentum trainer of the MLP: forward, backward and update by hand.

The network is small (13-150-100-100-1) and a learning takes ~10^5 steps of batch 100, so the
per-call overhead of autograd and ``torch.optim`` dominates the arithmetic. This learner does
exactly what ``MSELoss`` + ``loss.backward()`` + ``torch.optim.SGD(momentum=0.9)`` do
(dampening 0, no Nesterov, no weight decay: ``buf = m buf + g; p -= lr buf``), with the
gradients written out, no autograd graph and in-place updates of the network's own
parameters. ``tests/agents/test_cadrl.py`` checks it against autograd + ``torch.optim.SGD``.

Speed (one core, batch 100): every intermediate lives in a workspace preallocated per batch
shape and every kernel writes into it (``out=``), the gradients of all parameters are views
of one flat vector and so are the momentum buffers, so the momentum update is two flat
element-wise kernels and the parameter update one ``_foreach`` kernel. Each kernel is the one
autograd calls (``addmm`` forward, ``mm`` backward, ``threshold_backward`` for ReLU), so the
results are the same bits as before these buffers were introduced; the only substitution is
the last layer's input gradient, an outer product ``(B, 1) x (1, 100)`` computed as a
broadcast product (one rounding per element either way, hence identical).

With several humans the value of a joint state is the minimum over the pairwise values
(CADRL's rule); the gradient then flows through the minimising pair only, as autograd's.
"""

from __future__ import annotations

import numpy as np
import torch

from crowdnav_pz.agents.policies.mlp import MLPValueNetwork
from crowdnav_pz.agents.policies.networks import StateValueNetwork
from crowdnav_pz.agents.policies.rotation import ROTATED_SIZE
from crowdnav_pz.numbers import REALS, finite_float

_ALIGN = 16
"""Float32 elements per 64 bytes: the alignment of each parameter's piece of the flat vectors."""

_threshold_backward_out = torch.ops.aten.threshold_backward.grad_input
"""``threshold_backward(grad, activation, 0, grad_input=out)``: ReLU's backward, into ``out``."""


class _Workspace:
    """Preallocated intermediates of one SGD step for batches of ``batch`` states of ``humans``.

    Shapes: ``rows = batch * humans`` pairwise states; ``hidden[k]`` the activations entering
    layer ``k`` (``hidden[0]`` is filled by the caller's states), ``(rows, width_k)``;
    ``grads[k]`` the loss gradient with respect to the output of layer ``k``.
    """

    def __init__(self, widths: tuple[int, ...], batch: int, humans: int) -> None:
        rows = batch * humans
        self.scale = 2.0 / batch
        """``d mean((v - t)^2) / d v = (2 / B) (v - t)``."""
        self.hidden = [torch.empty(rows, width) for width in widths]
        """Layer inputs ``(rows, widths[k])`` (index 0 unused: the states are a view)."""
        self.grads = [torch.empty(rows, width) for width in widths[1:]]
        """Gradient at each layer's output ``(rows, widths[k + 1])``."""
        self.error = torch.empty(batch)
        """``prediction - target`` ``(batch,)``."""
        self.square = torch.empty(batch)
        """``error^2`` ``(batch,)``."""
        self.index = torch.empty(batch, 1, dtype=torch.int64)
        """The minimising human of each state ``(batch, 1)`` (several humans only)."""
        self.minimum = torch.empty(batch)
        """The minimum pairwise value ``(batch,)`` (several humans only)."""


def _check_rates(learning_rate: float, momentum: float) -> None:
    """Refuse a learning rate outside ``(0, inf)`` or a momentum outside ``[0, 1)``."""
    rate = finite_float(learning_rate, REALS)
    if rate is None or rate <= 0.0:
        raise ValueError(f"learning_rate={learning_rate!r} must be a finite number > 0")
    fraction = finite_float(momentum, REALS)
    if fraction is None or not 0.0 <= fraction < 1.0:
        raise ValueError(f"momentum={momentum!r} must be in [0, 1)")


class ValueLearner:
    """Mean-squared-error regression of ``min_h V(pair_h)`` onto targets, SGD with momentum."""

    def __init__(
        self,
        network: MLPValueNetwork,
        learning_rate: float,
        momentum: float = 0.9,
        *,
        storage: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> None:
        _check_rates(learning_rate, momentum)
        self.network = network
        self.learning_rate = float(learning_rate)
        self.momentum = float(momentum)
        linears = network.linears
        self._weights = [layer.weight.detach() for layer in linears]  # (out, in), shared storage
        self._biases = [layer.bias.detach() for layer in linears]
        self._weights_t = [w.t() for w in self._weights]  # (in, out) views, as autograd's addmm
        self._widths = (linears[0].in_features, *(layer.out_features for layer in linears))
        shapes = [w.shape for w in self._weights] + [b.shape for b in self._biases]
        sizes = [int(np.prod(shape)) for shape in shapes]
        # Each piece starts on a 64-byte boundary, as a fresh tensor does: MKL's result for a
        # product written into ``out=`` depends on the output's alignment on some CPUs (AVX2
        # kernels), and aligned pieces give autograd's bits there too. The padding stays zero.
        padded = [-(-size // _ALIGN) * _ALIGN for size in sizes]
        starts = np.concatenate(([0], np.cumsum(padded)[:-1])).tolist()
        # momentum buffers and gradients: one flat vector each, cut into per-parameter views
        # (``storage``: two such vectors held elsewhere, e.g. a seed's block of a SeedGroup;
        # zeroed here, as a fresh optimiser's)
        if storage is None:
            self._flat_buffer = torch.zeros(sum(padded))
            self._flat_grad = torch.zeros(sum(padded))
        else:
            self._flat_buffer, self._flat_grad = storage
            for flat in storage:
                if flat.shape != (sum(padded),) or flat.dtype != torch.float32:
                    raise ValueError(
                        f"storage of shape {tuple(flat.shape)} ({flat.dtype}); the network "
                        f"needs float32 ({sum(padded)},)"
                    )
                flat.zero_()
        buffer_views, grad_views = [], []
        for flat, views in ((self._flat_buffer, buffer_views), (self._flat_grad, grad_views)):
            for start, size, shape in zip(starts, sizes, shapes, strict=True):
                views.append(flat[start : start + size].view(shape))
        count = len(self._weights)
        self._weight_buffers = buffer_views[:count]
        self._bias_buffers = buffer_views[count:]
        self._buffer_views = buffer_views
        self._weight_grads = grad_views[:count]
        self._bias_grads = grad_views[count:]
        self._parameters = self._weights + self._biases
        self._workspaces: dict[tuple[int, int], _Workspace] = {}

    def _workspace(self, batch: int, humans: int) -> _Workspace:
        key = (batch, humans)
        workspace = self._workspaces.get(key)
        if workspace is None:
            workspace = self._workspaces[key] = _Workspace(self._widths, batch, humans)
        return workspace

    def train_batch(self, states: np.ndarray, targets: np.ndarray) -> float:
        """One SGD step on a batch; returns the batch's mean squared error before the step.

        Args:
            states: rotated joint states, float32 ``(B, H, 13)`` (``H`` humans per state).
            targets: value targets, ``(B,)``.
        """
        batch, humans = states.shape[0], states.shape[1]
        work = self._workspace(batch, humans)
        hidden, grads = work.hidden, work.grads
        weights, weights_t, biases = self._weights, self._weights_t, self._biases
        x = torch.from_numpy(np.ascontiguousarray(states, dtype=np.float32)).view(-1, ROTATED_SIZE)
        target = torch.from_numpy(np.ascontiguousarray(targets, dtype=np.float32))
        # forward: addmm(b, x, W^T) per layer, ReLU in place between layers
        h1, h2, h3, out = hidden[1], hidden[2], hidden[3], grads[3]
        torch.addmm(biases[0], x, weights_t[0], out=h1).relu_()
        torch.addmm(biases[1], h1, weights_t[1], out=h2).relu_()
        torch.addmm(biases[2], h2, weights_t[2], out=h3).relu_()
        torch.addmm(biases[3], h3, weights_t[3], out=out)  # (rows, 1) values, then d loss / d v
        error = work.error
        if humans == 1:
            torch.sub(out.view(batch), target, out=error)
            loss = float(torch.square(error, out=work.square).mean())
            torch.mul(error, work.scale, out=out.view(batch))
        else:
            values = out.view(batch, humans)
            torch.min(values, 1, keepdim=True, out=(work.minimum.view(batch, 1), work.index))
            torch.sub(work.minimum, target, out=error)
            loss = float(torch.square(error, out=work.square).mean())
            values.zero_()
            values.scatter_(1, work.index, torch.mul(error, work.scale).view(batch, 1))
        # backward: dW = g^T h, db = sum g, dh = (g W) where the activation > 0
        weight_grads, bias_grads = self._weight_grads, self._bias_grads
        grad = out
        torch.mm(grad.t(), h3, out=weight_grads[3])
        torch.sum(grad, 0, out=bias_grads[3])
        grad = grads[2]
        torch.mul(out, weights[3], out=grad)  # (rows, 1) x (1, 100): exactly mm's outer product
        _threshold_backward_out(grad, h3, 0, grad_input=grad)
        torch.mm(grad.t(), h2, out=weight_grads[2])
        torch.sum(grad, 0, out=bias_grads[2])
        below = grads[1]
        torch.mm(grad, weights[2], out=below)
        _threshold_backward_out(below, h2, 0, grad_input=below)
        torch.mm(below.t(), h1, out=weight_grads[1])
        torch.sum(below, 0, out=bias_grads[1])
        grad = grads[0]
        torch.mm(below, weights[1], out=grad)
        _threshold_backward_out(grad, h1, 0, grad_input=grad)
        torch.mm(grad.t(), x, out=weight_grads[0])
        torch.sum(grad, 0, out=bias_grads[0])
        # SGD with momentum for all parameters at once: buf = m buf + g; p -= lr buf
        self._flat_buffer.mul_(self.momentum).add_(self._flat_grad)
        torch._foreach_add_(self._parameters, self._buffer_views, alpha=-self.learning_rate)
        return loss

    def state_dict(self) -> dict[str, object]:
        """Momentum buffers and hyper-parameters (the network's own state is saved apart)."""
        return {
            "learning_rate": self.learning_rate,
            "momentum": self.momentum,
            "weight_buffers": [b.clone() for b in self._weight_buffers],
            "bias_buffers": [b.clone() for b in self._bias_buffers],
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.learning_rate = float(state["learning_rate"])  # type: ignore[arg-type]
        self.momentum = float(state["momentum"])  # type: ignore[arg-type]
        for buffers, saved in (
            (self._weight_buffers, state["weight_buffers"]),
            (self._bias_buffers, state["bias_buffers"]),
        ):
            for buffer, value in zip(buffers, saved, strict=True):  # type: ignore[call-overload]
                if buffer.shape != value.shape:
                    raise ValueError(
                        f"optimiser state has a buffer of shape {tuple(value.shape)}; "
                        f"the network needs {tuple(buffer.shape)}"
                    )
                buffer.copy_(value)


class AutogradLearner:
    """Mean-squared-error regression of ``network(states)`` onto targets by autograd and
    ``torch.optim.SGD`` with momentum (dampening 0, no Nesterov, no weight decay): any value
    network (:class:`~crowdnav_pz.agents.policies.networks.StateValueNetwork`).

    Its :meth:`state_dict` holds the rates and one momentum buffer per parameter
    (``buffers``, in ``network.parameters()`` order; zeros before the first step, which
    continue as torch's absent buffer does: ``0.9 x 0 + g = g``).
    """

    def __init__(
        self, network: StateValueNetwork, learning_rate: float, momentum: float = 0.9
    ) -> None:
        _check_rates(learning_rate, momentum)
        self.network = network
        self._parameters = list(network.parameters())
        self._optimiser = torch.optim.SGD(
            self._parameters, lr=float(learning_rate), momentum=float(momentum)
        )

    @property
    def learning_rate(self) -> float:
        """The SGD step size (settable: imitation and RL use different rates)."""
        return float(self._optimiser.param_groups[0]["lr"])

    @learning_rate.setter
    def learning_rate(self, value: float) -> None:
        _check_rates(value, self.momentum)
        self._optimiser.param_groups[0]["lr"] = float(value)

    @property
    def momentum(self) -> float:
        """The SGD momentum."""
        return float(self._optimiser.param_groups[0]["momentum"])

    def train_batch(self, states: np.ndarray, targets: np.ndarray) -> float:
        """One SGD step on a batch; returns the batch's mean squared error before the step.

        Args:
            states: the network's input states, float32 ``(B, H, F)``.
            targets: value targets, ``(B,)``.
        """
        x = torch.from_numpy(np.ascontiguousarray(states, dtype=np.float32))
        target = torch.from_numpy(np.ascontiguousarray(targets, dtype=np.float32))
        self._optimiser.zero_grad()
        loss = torch.nn.functional.mse_loss(self.network(x), target)
        loss.backward()
        self._optimiser.step()
        return float(loss.detach())

    def state_dict(self) -> dict[str, object]:
        """The rates and the momentum buffers (the network's own state is saved apart)."""
        state = self._optimiser.state
        return {
            "learning_rate": self.learning_rate,
            "momentum": self.momentum,
            "buffers": [
                state[p]["momentum_buffer"].clone()
                if state[p].get("momentum_buffer") is not None
                else torch.zeros_like(p.detach())
                for p in self._parameters
            ],
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore what :meth:`state_dict` returned (a ``ValueError`` on a buffer that does not
        fit)."""
        buffers = state["buffers"]
        if not isinstance(buffers, list) or len(buffers) != len(self._parameters):
            raise ValueError(
                f"optimiser state has {len(buffers) if isinstance(buffers, list) else 'no'} "
                f"buffers; the network has {len(self._parameters)} parameters"
            )
        for parameter, value in zip(self._parameters, buffers, strict=True):
            if parameter.shape != value.shape:
                raise ValueError(
                    f"optimiser state has a buffer of shape {tuple(value.shape)}; "
                    f"the network needs {tuple(parameter.shape)}"
                )
        learning_rate, momentum = float(state["learning_rate"]), float(state["momentum"])  # type: ignore[arg-type]
        _check_rates(learning_rate, momentum)
        group = self._optimiser.param_groups[0]
        group["lr"], group["momentum"] = learning_rate, momentum
        for parameter, value in zip(self._parameters, buffers, strict=True):
            self._optimiser.state[parameter]["momentum_buffer"] = value.detach().clone()


def make_learner(
    network: StateValueNetwork,
    learning_rate: float,
    momentum: float = 0.9,
    *,
    storage: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> ValueLearner | AutogradLearner:
    """The trainer of ``network``: the fused :class:`ValueLearner` for CADRL's MLP (exactly
    that class, not a subclass that may change its forward), :class:`AutogradLearner` for any
    other network. ``storage``: the fused learner's flat momentum buffer and gradient, held
    by the caller (a :class:`~crowdnav_pz.agents.training.seeds.SeedGroup`); MLP only."""
    if type(network) is MLPValueNetwork:
        return ValueLearner(network, learning_rate, momentum, storage=storage)
    if storage is not None:
        raise ValueError(f"storage is for the fused MLP learner, not {type(network).__name__}")
    return AutogradLearner(network, learning_rate, momentum)
