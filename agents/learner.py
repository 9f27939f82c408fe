"""A fused SGD-with-momentum trainer for the value network: forward, backward and update by hand.

The network is small (13-150-100-100-1) and a learning takes ~10^5 steps of batch 100, so the
per-call overhead of autograd and ``torch.optim`` dominates the arithmetic. This learner does
exactly what ``MSELoss`` + ``loss.backward()`` + ``torch.optim.SGD(momentum=0.9)`` do
(dampening 0, no Nesterov, no weight decay: ``buf = m buf + g; p -= lr buf``), with the
gradients written out, no autograd graph and in-place updates of the network's own
parameters. ``tests/test_cadrl.py`` checks it against autograd + ``torch.optim.SGD``.

With several humans the value of a joint state is the minimum over the pairwise values
(CADRL's rule); the gradient then flows through the minimising pair only, as autograd's.
"""

from __future__ import annotations

import numpy as np
import torch

from agents.cadrl import ROTATED_SIZE, ValueNetwork


class ValueLearner:
    """Mean-squared-error regression of ``min_h V(pair_h)`` onto targets, SGD with momentum."""

    def __init__(self, network: ValueNetwork, learning_rate: float, momentum: float = 0.9) -> None:
        if not (0.0 < learning_rate < np.inf):
            raise ValueError(f"learning_rate={learning_rate!r} must be a finite number > 0")
        if not (0.0 <= momentum < 1.0):
            raise ValueError(f"momentum={momentum!r} must be in [0, 1)")
        self.network = network
        self.learning_rate = float(learning_rate)
        self.momentum = float(momentum)
        linears = network.linears
        self._weights = [layer.weight.detach() for layer in linears]  # (out, in), shared storage
        self._biases = [layer.bias.detach() for layer in linears]
        self._weight_buffers = [torch.zeros_like(w) for w in self._weights]
        self._bias_buffers = [torch.zeros_like(b) for b in self._biases]

    def train_batch(self, states: np.ndarray, targets: np.ndarray) -> float:
        """One SGD step on a batch; returns the batch's mean squared error before the step.

        Args:
            states: rotated joint states, float32 ``(B, H, 13)`` (``H`` humans per state).
            targets: value targets, ``(B,)``.
        """
        batch, humans = states.shape[0], states.shape[1]
        hidden = [
            torch.from_numpy(np.ascontiguousarray(states, dtype=np.float32)).reshape(
                -1, ROTATED_SIZE
            )
        ]
        target = torch.from_numpy(np.ascontiguousarray(targets, dtype=np.float32))
        weights, biases = self._weights, self._biases
        last = len(weights) - 1
        for index in range(len(weights)):
            out = torch.addmm(biases[index], hidden[-1], weights[index].t())
            hidden.append(out.relu_() if index < last else out)
        values = hidden[-1].reshape(batch, humans)
        if humans == 1:
            prediction = values[:, 0]
            error = prediction - target
            grad = (error * (2.0 / batch)).reshape(-1, 1)
        else:
            prediction, argmin = values.min(dim=1)
            error = prediction - target
            grad = torch.zeros_like(values)
            grad.scatter_(1, argmin[:, None], (error * (2.0 / batch))[:, None])
            grad = grad.reshape(-1, 1)
        loss = float(error.square().mean())
        weight_grads: list[torch.Tensor] = [grad] * len(weights)  # placeholders, filled below
        bias_grads: list[torch.Tensor] = [grad] * len(weights)
        for index in range(last, -1, -1):
            weight_grads[index] = grad.t().mm(hidden[index])
            bias_grads[index] = grad.sum(dim=0)
            if index > 0:
                # ReLU's backward as autograd does it: zero where the activation is not > 0
                grad = torch.ops.aten.threshold_backward(grad.mm(weights[index]), hidden[index], 0)
        # SGD with momentum for all parameters at once: buf = m buf + g; p -= lr buf
        buffers = self._weight_buffers + self._bias_buffers
        torch._foreach_mul_(buffers, self.momentum)
        torch._foreach_add_(buffers, weight_grads + bias_grads)
        torch._foreach_add_(self._weights + self._biases, buffers, alpha=-self.learning_rate)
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
