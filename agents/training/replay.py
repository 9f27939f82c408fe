"""Replay memory of (rotated joint state, value target) pairs, CrowdNav's ``ReplayMemory``.

A ring buffer of fixed capacity: once full, each new item overwrites the oldest. Targets are
fixed when an item is pushed (CrowdNav computes the TD target with the target network at the
end of each episode). Batches are drawn without replacement from a seeded generator only.
"""

from __future__ import annotations

import numpy as np

from crowdnav_pz.agents.policies.cadrl import ROTATED_SIZE
from crowdnav_pz.numbers import bounded_int


class ReplayMemory:
    """Preallocated float32 storage for ``capacity`` items of ``humans`` pairwise states."""

    def __init__(self, capacity: int, humans: int) -> None:
        if bounded_int(capacity, 1) is None:
            raise ValueError(f"capacity={capacity!r} must be an integer >= 1")
        if bounded_int(humans, 1) is None:
            raise ValueError(f"humans={humans!r} must be an integer >= 1")
        self.capacity = capacity
        self.humans = humans
        self.states = np.zeros((capacity, humans, ROTATED_SIZE), dtype=np.float32)
        self.values = np.zeros(capacity, dtype=np.float32)
        self.size = 0
        self.position = 0

    def __len__(self) -> int:
        return self.size

    def push(self, states: np.ndarray, values: np.ndarray) -> None:
        """Append items: ``states`` ``(N, humans, 13)``, ``values`` ``(N,)``."""
        count = len(states)
        if states.shape[1:] != (self.humans, ROTATED_SIZE) or values.shape != (count,):
            raise ValueError(
                f"push() needs states (N, {self.humans}, {ROTATED_SIZE}) and values (N,); "
                f"got {states.shape} and {values.shape}"
            )
        index = (self.position + np.arange(count)) % self.capacity
        self.states[index] = states
        self.values[index] = values
        self.position = int((self.position + count) % self.capacity)
        self.size = min(self.capacity, self.size + count)

    def sample(self, rng: np.random.Generator, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """A batch of ``min(batch_size, len)`` distinct items: ``(states, values)``."""
        if self.size == 0:
            raise ValueError("sample() from an empty replay memory")
        index = rng.choice(self.size, size=min(batch_size, self.size), replace=False)
        # ``take`` copies the same rows as fancy indexing, in a quarter of the time
        return self.states.take(index, axis=0), self.values.take(index)

    def epoch(self, rng: np.random.Generator, batch_size: int):
        """Every item once, shuffled, in batches of ``batch_size`` (the last may be smaller)."""
        order = rng.permutation(self.size)
        for start in range(0, self.size, batch_size):
            index = order[start : start + batch_size]
            yield self.states.take(index, axis=0), self.values.take(index)

    def state_dict(self) -> dict[str, object]:
        """The stored items and ring position (for a checkpoint)."""
        return {
            "capacity": self.capacity,
            "humans": self.humans,
            "size": self.size,
            "position": self.position,
            "states": self.states[: self.size].copy(),
            "values": self.values[: self.size].copy(),
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore what :meth:`state_dict` returned (same capacity and humans)."""
        if (state["capacity"], state["humans"]) != (self.capacity, self.humans):
            raise ValueError(
                f"replay memory in the checkpoint has capacity {state['capacity']} and "
                f"{state['humans']} humans; this run needs {self.capacity} and {self.humans}"
            )
        size = int(state["size"])  # type: ignore[arg-type]
        self.states[:size] = state["states"]
        self.values[:size] = state["values"]
        self.size = size
        self.position = int(state["position"])  # type: ignore[arg-type]
