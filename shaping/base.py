"""The episode bookkeeping shared by every shaper, and the ``none`` shaper.

Every shaper derives from :class:`SeriesShaper`, whose lifecycle is the protocol the learner
calls (``crowdnav_pz.agents.training.play.Shaper`` names it)::

    reset(observation)                                   # first robot observation s_0
    step(observation, reward, next_observation, done, *, outcome=None) -> F
    end_episode(outcome)                                 # success | collision | timeout
    summary() -> {"subgoals": int, "values": list[float]}
    state_dict() -> dict ; load_state_dict(dict)
    potential(observation) -> float ; potential_batch(next_observations, terminal=None)

Every shaper tracks the episode's progress through its subgoal series (abstract state ``z``,
see :mod:`crowdnav_pz.shaping.series`) so that ``summary()["subgoals"]`` means the same for all
methods, the ``none`` baseline included.

Knowing whether the final ``s'`` is the goal. ``F`` never depends on it (only on ``done``);
DTA's value update does. The shaper takes the outcome from the environment, never guesses it
from geometry: ``step`` accepts ``outcome=`` on the final step (``success``, ``collision`` or
``timeout``; None while the episode goes on), and when the final step comes without it (the
plain protocol, ``done=True`` only), the terminal update waits for ``end_episode(outcome)``,
which always carries the env's authoritative outcome. Between that step and ``end_episode``
the shaper is in the ``terminal`` phase: ``reset`` then raises, and ``state_dict`` records the
pending update so that a resume completes it exactly.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from crowdnav_pz.shaping.potential import (
    check_finite,
    check_flag,
    check_outcome,
    check_unit_interval,
    shaping_term,
)
from crowdnav_pz.shaping.series import SubgoalSeries

PHASES = ("idle", "running", "terminal")
"""``idle``: between episodes; ``running``: after ``reset``; ``terminal``: after the step with
``done=True`` and before ``end_episode``."""


class SeriesShaper:
    """Base class: the protocol's lifecycle, subgoal tracking, state_dict and checks.

    Args:
        series: the subgoal series to track, or None (no subgoals, ``z`` stays 0).
        gamma: the learner's per-step discount in ``(0, 1]`` (``0.9 ** (dt v_pref)``).

    Raises:
        ValueError: on a bad ``series`` or ``gamma``.
    """

    method: ClassVar[str] = ""
    """The method's name in :data:`crowdnav_pz.shaping.factory.SHAPING_METHODS`."""

    def __init__(self, series: SubgoalSeries | None, *, gamma: float) -> None:
        if series is not None and not isinstance(series, SubgoalSeries):
            raise ValueError(f"series={series!r} must be a SubgoalSeries or None")
        self._series = series
        self._gamma = check_unit_interval("gamma", gamma)
        self._phase = "idle"
        self._z = 0
        self._z_next = 0
        self._count = 0
        self._outcome: str | None = None
        self._finished = False

    # ------------------------------------------------------------------ description
    @property
    def series(self) -> SubgoalSeries | None:
        """The tracked subgoal series."""
        return self._series

    @property
    def gamma(self) -> float:
        """The learner's per-step discount used in ``F``."""
        return self._gamma

    @property
    def options(self) -> dict[str, object]:
        """The method's options as resolved (plain values, for a config record)."""
        return {}

    @property
    def phase(self) -> str:
        """``idle``, ``running`` or ``terminal`` (see :data:`PHASES`)."""
        return self._phase

    @property
    def abstract_state(self) -> int:
        """Index of the current abstract state ``z`` (0 before any subgoal)."""
        return self._z

    @property
    def achieved(self) -> frozenset[str]:
        """Names of the subgoals achieved so far this episode."""
        return self._series.achieved(self._z) if self._series is not None else frozenset()

    @property
    def shape_lookahead(self) -> bool:
        """Whether the learner should add ``F`` to its action lookahead (via
        :meth:`potential_batch`); this class only stores and reports it."""
        return False

    # ------------------------------------------------------------------ protocol
    def reset(self, observation: np.ndarray) -> None:
        """Start an episode at its first observation ``s_0`` (shape ``(D,)``): ``z = z_0``.

        An episode still running is abandoned without any update.

        Raises:
            RuntimeError: if the previous episode's final step awaits ``end_episode``.
            ValueError: on a malformed observation.
        """
        if self._phase == "terminal":
            raise RuntimeError(
                "reset() after the final step of an episode: call end_episode(outcome) first"
            )
        _check_observation("observation", observation)
        self._z = self._z_next = 0
        self._count = 0
        self._outcome = None
        self._finished = False
        self._phase = "running"
        self._on_reset()

    def step(
        self,
        observation: np.ndarray,
        reward: float,
        next_observation: np.ndarray,
        done: bool,
        *,
        outcome: str | None = None,
    ) -> float:
        """The shaping term ``F`` of the transition ``s -> s'`` with env reward ``reward``.

        Args:
            observation: ``s``, the robot's observation before the step, ``(D,)``.
            reward: the env's (unshaped) reward of the step.
            next_observation: ``s'``, the robot's observation after the step, ``(D,)``.
            done: True on the step that ends the episode.
            outcome: on the final step, the env's outcome (``success``, ``collision``,
                ``timeout``) if the caller knows it; None otherwise (then ``end_episode``
                supplies it).

        Returns:
            ``F`` as a Python float.

        Raises:
            RuntimeError: outside a running episode.
            ValueError: on malformed arguments, or an outcome on a step that is not final.
        """
        if self._phase != "running":
            raise RuntimeError(
                f"step() in phase {self._phase!r}: call reset(observation) to start an episode"
            )
        _check_observation("observation", observation)
        _check_observation("next_observation", next_observation)
        reward = check_finite("reward", reward)
        done = check_flag("done", done)
        outcome = check_outcome(outcome, optional=True)
        if outcome is not None and not done:
            raise ValueError(f"outcome={outcome!r} given on a step with done=False")
        series = self._series
        z_next = series.advance(self._z, next_observation) if series is not None else 0
        if z_next != self._z:
            self._count += len(series.achieved(z_next)) - len(series.achieved(self._z))
        shaping = self._shaping(observation, next_observation, done, z_next, outcome)
        self._learn(reward, done, z_next)
        if done:
            self._phase = "terminal"
            self._z_next = z_next
            self._outcome = outcome
            if outcome is not None:
                self._finish(outcome)
        else:
            self._z = z_next
        return float(shaping)

    def end_episode(self, outcome: str) -> None:
        """Close the episode after its final step; applies a pending terminal update.

        Raises:
            RuntimeError: unless the final step (``done=True``) came before.
            ValueError: on an unknown outcome, or one that contradicts the final step's.
        """
        outcome = check_outcome(outcome)
        if self._phase != "terminal":
            raise RuntimeError(
                f"end_episode() in phase {self._phase!r}: it must follow the step with done=True"
            )
        if self._outcome is not None and self._outcome != outcome:
            raise ValueError(
                f"end_episode(outcome={outcome!r}) contradicts the final step's "
                f"outcome={self._outcome!r}"
            )
        if not self._finished:
            self._finish(outcome)
        self._outcome = outcome
        self._phase = "idle"

    def summary(self) -> dict[str, Any]:
        """``{"subgoals": achieved this episode, "values": V per abstract state or []}``."""
        return {"subgoals": self._count, "values": self._value_list()}

    def potential(self, observation: np.ndarray) -> float:
        """``Phi(s)`` of the current state ``s`` (shape ``(D,)``)."""
        raise NotImplementedError

    def potential_batch(
        self, next_observations: np.ndarray, terminal: np.ndarray | None = None
    ) -> np.ndarray:
        """``Phi(s')`` of hypothetical next states ``(B, D)`` from the current internal state,
        by the rule of :meth:`_shaping`: 0 for a terminal candidate when the method zeroes a
        terminal potential (a candidate ends the episode by a collision or the goal).

        Args:
            next_observations: candidate next observations, ``(B, D)``.
            terminal: optional bool ``(B,)``: which candidates end the episode.

        Returns:
            float64 ``(B,)``.
        """
        observations, terminal = _check_batch(next_observations, terminal)
        potentials = self._candidate_potentials(observations)
        if terminal is not None and self._zero_terminal_potential(None):
            potentials = np.where(terminal, 0.0, potentials)
        return potentials

    def lookahead_shaping(
        self, observation: np.ndarray, next_observations: np.ndarray, terminal: np.ndarray
    ) -> np.ndarray:
        """``F = gamma Phi(s') - Phi(s)`` of candidate next states, from the current internal
        state (CADRL's ``lookahead_shaping`` hook, for ``shape_lookahead``).

        Args:
            observation: the current state ``s``, ``(D,)``.
            next_observations: candidate next states ``s'``, ``(B, D)``.
            terminal: bool ``(B,)``: which candidates end the episode.

        Returns:
            float64 ``(B,)``.
        """
        next_potential = self.potential_batch(next_observations, terminal=terminal)
        return shaping_term(self._gamma, self.potential(observation), next_potential)

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly, as plain ints, floats, strs, lists, dicts
        (and bools; an absent outcome is ``""``)."""
        return {
            "method": self.method,
            "options": dict(self.options),
            "subgoals": list(self._series.names) if self._series is not None else [],
            "phase": self._phase,
            "abstract_state": self._z,
            "next_abstract_state": self._z_next,
            "subgoals_achieved": self._count,
            "outcome": self._outcome or "",
            "finished": self._finished,
            **self._extra_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` of an identically configured shaper.

        Raises:
            ValueError: if the state is malformed or comes from another method, other
                options or another subgoal series (naming the difference).
        """
        if not isinstance(state, dict):
            raise ValueError(f"shaper state must be a dict, got {type(state).__name__}")
        expected = set(self.state_dict())
        if set(state) != expected:
            raise ValueError(f"shaper state has keys {sorted(state)}; expected {sorted(expected)}")
        mine = self.state_dict()
        for key in ("method", "options", "subgoals"):
            if state[key] != mine[key]:
                raise ValueError(
                    f"shaper state has {key}={state[key]!r}, this shaper has {mine[key]!r}"
                )
        if state["phase"] not in PHASES:
            raise ValueError(f"shaper state phase={state['phase']!r}; accepted: {PHASES}")
        count = self._series.num_states if self._series is not None else 1
        for key in ("abstract_state", "next_abstract_state"):
            _check_int(key, state[key], 0, count - 1)
        _check_int("subgoals_achieved", state["subgoals_achieved"], 0, len(mine["subgoals"]))
        if state["outcome"] != "":
            check_outcome(state["outcome"])
        check_flag("finished", state["finished"])
        self._check_extra_state(state)
        self._phase = state["phase"]
        self._z = int(state["abstract_state"])
        self._z_next = int(state["next_abstract_state"])
        self._count = int(state["subgoals_achieved"])
        self._outcome = state["outcome"] or None
        self._finished = bool(state["finished"])
        self._load_extra_state(state)

    # ------------------------------------------------------------------ hooks
    def _finish(self, outcome: str) -> None:
        self._terminal_update(outcome)
        self._z = self._z_next
        self._finished = True

    def _on_reset(self) -> None:
        """Subclass hook: start-of-episode bookkeeping."""

    def _shaping(
        self,
        observation: np.ndarray,
        next_observation: np.ndarray,
        done: bool,
        z_next: int,
        outcome: str | None,
    ) -> float:
        """``F = gamma Phi(s') - Phi(s)`` of a step, the next-potential rule of every method:
        ``Phi(s') = 0`` on the final step when :meth:`_zero_terminal_potential` says so for its
        outcome, else :meth:`_next_potential`; ``Phi(s)`` is :meth:`potential` (``self._z`` is
        still ``z``, and nothing is learned yet)."""
        zero = done and self._zero_terminal_potential(outcome)
        next_potential = 0.0 if zero else self._next_potential(next_observation, z_next)
        return float(shaping_term(self._gamma, self.potential(observation), next_potential))

    def _zero_terminal_potential(self, outcome: str | None) -> bool:
        """Subclass hook: whether a terminal ``s'`` has potential 0, ``outcome`` the env's (None:
        not known, or a lookahead candidate ending in a collision or at the goal). Here never
        (the paper's methods keep it)."""
        return False

    def _next_potential(self, next_observation: np.ndarray, z_next: int) -> float:
        """Subclass hook: ``Phi(s')`` of a step's ``s'`` (``(D,)``) in abstract state
        ``z_next``; here :meth:`potential` of ``s'``."""
        return self.potential(next_observation)

    def _candidate_potentials(self, observations: np.ndarray) -> np.ndarray:
        """Subclass hook: ``Phi`` of candidate next states ``(B, D)`` from the current
        internal state, float64 ``(B,)``, before the terminal rule of :meth:`potential_batch`."""
        raise NotImplementedError

    def _learn(self, reward: float, done: bool, z_next: int) -> None:
        """Subclass hook: learning on a step after its ``F`` (``self._z`` is still ``z``)."""

    def _terminal_update(self, outcome: str) -> None:
        """Subclass hook: learning at the end of an episode (``self._z_next`` is ``z'``)."""

    def _value_list(self) -> list[float]:
        return []

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _check_extra_state(self, state: dict[str, Any]) -> None:
        """Raise ValueError if the subclass's fields of ``state`` are malformed."""

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        """Restore the subclass's fields (already checked)."""


class NoShaper(SeriesShaper):
    """The ``none`` method: ``F = 0`` and ``Phi = 0``; still reports the subgoals achieved.

    Args:
        series: the subgoal series to track for ``summary()`` (None: report 0).
        gamma: the learner's per-step discount in ``(0, 1]`` (unused by ``F``; checked).
    """

    method: ClassVar[str] = "none"

    def __init__(self, series: SubgoalSeries | None = None, *, gamma: float = 1.0) -> None:
        super().__init__(series, gamma=gamma)

    def potential(self, observation: np.ndarray) -> float:
        """``Phi(s) = 0``."""
        _check_observation("observation", observation)
        return 0.0

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """:meth:`SeriesShaper.load_state_dict`; an empty dict (the state of the learner's
        default ``none`` shaper in checkpoints of earlier versions) restores an idle shaper."""
        if isinstance(state, dict) and not state:
            state = NoShaper(self._series, gamma=self._gamma).state_dict()
        super().load_state_dict(state)

    def _candidate_potentials(self, observations: np.ndarray) -> np.ndarray:
        return np.zeros(observations.shape[0])


def _check_observation(name: str, observation: np.ndarray) -> None:
    shape = np.shape(observation)
    if len(shape) != 1:
        raise ValueError(f"{name} must have shape (D,), got {shape}")


def _check_batch(
    observations: np.ndarray, terminal: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """``(observations (B, D), terminal (B,) bool or None)`` after shape checks."""
    observations = np.asarray(observations)
    if observations.ndim != 2:
        raise ValueError(f"next_observations must have shape (B, D), got {observations.shape}")
    if terminal is not None:
        terminal = np.asarray(terminal)
        if terminal.shape != observations.shape[:1] or terminal.dtype != np.bool_:
            raise ValueError(
                f"terminal must be a bool array of shape ({observations.shape[0]},), got "
                f"{terminal.dtype} {terminal.shape}"
            )
    return observations, terminal


def _check_int(name: str, value: object, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"shaper state {name}={value!r} must be an integer in {low}..{high}")


def _check_real(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"shaper state {name}={value!r} must be a finite number")
