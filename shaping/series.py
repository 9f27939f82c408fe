"""Subgoal series ``(SG, <)``: totally ordered (a chain) or partially ordered (a DAG).

A series is a set of :class:`~crowdnav_pz.shaping.subgoals.Subgoal` with precedence edges ``(a, b)``
("``a`` must be achieved before ``b``"). The abstract state ``z`` of an episode is the set of
subgoals achieved so far, a down-set of the order (every achieved subgoal's predecessors are
achieved). It starts empty each episode and only grows: an achieved subgoal is never lost.

Progress rule (one step ``s -> s'``): the subgoals *available* in ``z`` are those not achieved
whose predecessors are all achieved. Every available subgoal whose predicate holds on ``s'``
is achieved on that step, all of them together. Availability is decided before the step, so a
subgoal that becomes available only because another one is achieved on this same step waits
for a later step (no cascade within a step): in a chain at most one subgoal is achieved per
step, exactly as Algorithm 1 of the paper compares ``s'`` with the next subgoal ``sg_{i+1}``
only. A later chain subgoal satisfied before an earlier one therefore does not count; in a DAG
any available one does.

Abstract states are indexed by a stable integer: the reachable down-sets sorted by size, then
by the sorted positions (in the order the subgoals were given) of their members. A chain of
``n`` subgoals gives ``z_0 = {}, z_1 = {sg_0}, ..., z_n = SG``; ``n`` unordered subgoals give
``2^n`` states, the empty set first and the full set last.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence

import numpy as np

from crowdnav_pz.numbers import INTEGERS, bounded_int
from crowdnav_pz.shaping.subgoals import Subgoal, behind_human_subgoal

MAX_ABSTRACT_STATES = 4096
"""Largest number of abstract states (down-sets) a series may have (12 unordered subgoals)."""


class SubgoalSeries:
    """A partially ordered set of subgoals and its abstract states.

    Args:
        subgoals: the subgoals, at least one, with unique names; their order fixes the state
            indexing (see the module docstring).
        edges: precedence pairs ``(before, after)`` of subgoal names; none means unordered.

    Raises:
        ValueError: no subgoals, a duplicate name, an edge that is not a pair of known names
            (naming it), a cycle (naming its nodes), or more than :data:`MAX_ABSTRACT_STATES`
            abstract states.
    """

    def __init__(self, subgoals: Sequence[Subgoal], edges: Iterable[tuple[str, str]] = ()):
        subgoals = tuple(subgoals)
        if not subgoals:
            raise ValueError("a subgoal series needs at least one subgoal, got none")
        for subgoal in subgoals:
            if not isinstance(subgoal, Subgoal):
                raise ValueError(f"{subgoal!r} is not a Subgoal")
        names = tuple(subgoal.name for subgoal in subgoals)
        position = {}
        for i, name in enumerate(names):
            if name in position:
                raise ValueError(f"subgoal name {name!r} appears twice; names must be unique")
            position[name] = i
        edge_list: list[tuple[str, str]] = []
        for edge in edges:
            if not isinstance(edge, tuple | list) or len(edge) != 2:
                raise ValueError(f"edge {edge!r} must be a pair (before, after) of subgoal names")
            for name in edge:
                if name not in position:
                    raise ValueError(
                        f"edge {tuple(edge)!r} names unknown subgoal {name!r}; known: "
                        + ", ".join(repr(n) for n in names)
                    )
            edge_list.append((edge[0], edge[1]))
        self._subgoals = subgoals
        self._names = names
        self._position = position
        self._edges = tuple(dict.fromkeys(edge_list))
        successors: list[list[int]] = [[] for _ in names]
        predecessor_mask = [0] * len(names)
        for before, after in self._edges:
            successors[position[before]].append(position[after])
            predecessor_mask[position[after]] |= 1 << position[before]
        cycle = _find_cycle(successors)
        if cycle is not None:
            raise ValueError(
                "subgoal edges form a cycle: " + " -> ".join(repr(names[i]) for i in cycle)
            )
        self._predecessor_mask = tuple(predecessor_mask)
        masks = _down_sets(self._predecessor_mask)
        masks.sort(key=lambda mask: (mask.bit_count(), _members(mask)))
        self._masks = tuple(masks)
        self._index = {mask: i for i, mask in enumerate(masks)}
        self._states = tuple(frozenset(names[j] for j in _members(mask)) for mask in masks)
        self._available = tuple(
            tuple(
                j
                for j in range(len(names))
                if not mask >> j & 1 and predecessor_mask[j] & ~mask == 0
            )
            for mask in masks
        )
        self._lookup: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------------ constructors
    @classmethod
    def chain(cls, subgoals: Sequence[Subgoal]) -> SubgoalSeries:
        """A totally ordered series ``subgoals[0] < subgoals[1] < ...``."""
        subgoals = tuple(subgoals)
        names = [subgoal.name for subgoal in subgoals if isinstance(subgoal, Subgoal)]
        return cls(subgoals, itertools.pairwise(names))

    @classmethod
    def dag(
        cls, subgoals: Sequence[Subgoal], edges: Iterable[tuple[str, str]] = ()
    ) -> SubgoalSeries:
        """A partially ordered series with precedence ``edges`` (the constructor, by name)."""
        return cls(subgoals, edges)

    # ------------------------------------------------------------------ description
    @property
    def subgoals(self) -> tuple[Subgoal, ...]:
        """The subgoals, in the order given."""
        return self._subgoals

    @property
    def names(self) -> tuple[str, ...]:
        """The subgoal names, in the order given."""
        return self._names

    @property
    def edges(self) -> tuple[tuple[str, str], ...]:
        """The precedence pairs ``(before, after)`` as given (duplicates removed)."""
        return self._edges

    @property
    def states(self) -> tuple[frozenset[str], ...]:
        """Every reachable abstract state (set of achieved names), in index order."""
        return self._states

    @property
    def num_states(self) -> int:
        """Number of abstract states (``n + 1`` for a chain of ``n``)."""
        return len(self._states)

    @property
    def is_chain(self) -> bool:
        """Whether the order is total (a poset of ``n`` elements has ``n + 1`` down-sets
        exactly when it is a chain)."""
        return self.num_states == len(self._names) + 1

    def __len__(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        kind = "chain" if self.is_chain else "dag"
        return f"SubgoalSeries.{kind}({list(self._names)!r}, edges={list(self._edges)!r})"

    def index(self, achieved: Iterable[str]) -> int:
        """The index of the abstract state with exactly these achieved subgoal names.

        Raises:
            ValueError: on an unknown name or a set that is not a down-set of the order.
        """
        achieved = list(achieved)
        mask = 0
        for name in achieved:
            if name not in self._position:
                raise ValueError(
                    f"unknown subgoal {name!r}; known: " + ", ".join(map(repr, self._names))
                )
            mask |= 1 << self._position[name]
        if mask not in self._index:
            raise ValueError(
                f"{sorted(set(achieved))!r} is not a reachable abstract "
                "state: some achieved subgoal has a predecessor that is not achieved"
            )
        return self._index[mask]

    def achieved(self, state: int) -> frozenset[str]:
        """The achieved subgoal names of abstract state ``state``."""
        return self._states[self._check_state(state)]

    def available(self, state: int) -> tuple[str, ...]:
        """The subgoals that may be achieved next from abstract state ``state``."""
        return tuple(self._names[j] for j in self._available[self._check_state(state)])

    # ------------------------------------------------------------------ progress
    def advance(self, state: int, observation: np.ndarray) -> int:
        """The abstract state after a step into ``observation`` (see the module docstring).

        Args:
            state: current abstract state index.
            observation: the next state ``s'``, shape ``(D,)``.

        Returns:
            the new state index (``state`` itself when nothing available is satisfied).
        """
        observation = np.asarray(observation)
        if observation.ndim != 1:
            raise ValueError(f"observation must have shape (D,), got {observation.shape}")
        mask = self._masks[self._check_state(state)]
        for j in self._available[state]:
            if bool(self._subgoals[j].satisfied(observation)):
                mask |= 1 << j
        return self._index[mask]

    def advance_batch(self, state: int, observations: np.ndarray) -> np.ndarray:
        """:meth:`advance` for ``B`` hypothetical next states from the same ``state``.

        Args:
            state: current abstract state index.
            observations: shape ``(B, D)``.

        Returns:
            int64 ``(B,)`` of state indices.
        """
        observations = np.asarray(observations)
        if observations.ndim != 2:
            raise ValueError(f"observations must have shape (B, D), got {observations.shape}")
        available = self._available[self._check_state(state)]
        code = np.zeros(observations.shape[0], dtype=np.int64)
        for bit, j in enumerate(available):
            code |= self._subgoals[j].satisfied(observations).astype(np.int64) << bit
        return self._lookup_table(state)[code]

    def any_satisfied(self, observations: np.ndarray) -> np.ndarray:
        """Whether each observation satisfies at least one subgoal predicate (order ignored).

        Args:
            observations: shape ``(..., D)``.

        Returns:
            bool ``(...)``.
        """
        result = self._subgoals[0].satisfied(observations)
        for subgoal in self._subgoals[1:]:
            result = result | subgoal.satisfied(observations)
        return result

    # ------------------------------------------------------------------ helpers
    def _check_state(self, state: int) -> int:
        if bounded_int(state, 0, len(self._masks) - 1, INTEGERS) is None:
            raise ValueError(
                f"abstract state {state!r} is out of range; accepted 0..{len(self._masks) - 1}"
            )
        return int(state)

    def _lookup_table(self, state: int) -> np.ndarray:
        """State index for every subset code of the subgoals available in ``state``."""
        table = self._lookup.get(state)
        if table is None:
            available = self._available[state]
            base = self._masks[state]
            table = np.empty(1 << len(available), dtype=np.int64)
            for code in range(len(table)):
                mask = base
                for bit, j in enumerate(available):
                    if code >> bit & 1:
                        mask |= 1 << j
                table[code] = self._index[mask]
            table.flags.writeable = False
            self._lookup[state] = table
        return table


def default_series(num_humans: int, *, chain: bool = False) -> SubgoalSeries:
    """The robot's default series: one subgoal ``"behind human_<i>"`` per human.

    For the paper's single human this is the chain ``[behind human_0]``. For several humans
    the subgoals are unordered by default (a partial order without edges: the robot may pass
    behind the humans in any order, and its abstract state, one of ``2^n``, records which ones
    it has passed behind); with ``chain`` they form the chain ``behind human_0 < behind
    human_1 < ...`` (pass behind each human in turn, ``n + 1`` abstract states; one passed
    out of turn does not count until its predecessors are).

    Raises:
        ValueError: unless ``1 <= num_humans`` and the series fits
            :data:`MAX_ABSTRACT_STATES` (at most 12 humans unordered; any number chained).
    """
    if bounded_int(num_humans, 1) is None:
        raise ValueError(f"num_humans={num_humans!r} must be an integer >= 1")
    if not isinstance(chain, bool):
        raise ValueError(f"chain={chain!r} must be True or False")
    subgoals = [behind_human_subgoal(i) for i in range(num_humans)]
    if num_humans == 1 or chain:
        return SubgoalSeries.chain(subgoals)
    if 1 << num_humans > MAX_ABSTRACT_STATES:
        raise ValueError(
            f"num_humans={num_humans}: {num_humans} unordered subgoals give 2^{num_humans} "
            f"abstract states, more than {MAX_ABSTRACT_STATES}; accepted 1..12 humans (or pass "
            "a custom series, e.g. SubgoalSeries.chain)"
        )
    return SubgoalSeries(subgoals)


def _members(mask: int) -> tuple[int, ...]:
    return tuple(j for j in range(mask.bit_length()) if mask >> j & 1)


def _find_cycle(successors: list[list[int]]) -> list[int] | None:
    """A cycle ``[a, b, ..., a]`` of the directed graph, or None (iterative DFS)."""
    white, grey, black = 0, 1, 2
    colour = [white] * len(successors)
    for root in range(len(successors)):
        if colour[root] != white:
            continue
        path = [root]
        iterators = [iter(successors[root])]
        colour[root] = grey
        while iterators:
            node = next(iterators[-1], None)
            if node is None:
                colour[path.pop()] = black
                iterators.pop()
            elif colour[node] == grey:
                return [*path[path.index(node) :], node]
            elif colour[node] == white:
                colour[node] = grey
                path.append(node)
                iterators.append(iter(successors[node]))
    return None


def _down_sets(predecessor_mask: tuple[int, ...]) -> list[int]:
    """Every down-set (as a bit mask) reachable from the empty set by adding available ones."""
    seen = {0}
    stack = [0]
    while stack:
        mask = stack.pop()
        for j, needed in enumerate(predecessor_mask):
            if not mask >> j & 1 and needed & ~mask == 0:
                grown = mask | 1 << j
                if grown not in seen:
                    seen.add(grown)
                    if len(seen) > MAX_ABSTRACT_STATES:
                        raise ValueError(
                            f"the subgoal series has more than {MAX_ABSTRACT_STATES} abstract "
                            "states; add precedence edges or use fewer subgoals"
                        )
                    stack.append(grown)
    return list(seen)
