"""Potential-based shaping ``F = gamma Phi(s') - Phi(s)`` and the checks shared by the shapers.

Ng, Harada and Russell (1999): adding ``F(s, s') = gamma Phi(s') - Phi(s)`` to every reward
leaves the optimal policies of an episodic MDP unchanged provided the potential of every
terminal (absorbing) state is 0. ``F`` is added to the learner's value targets,
never to the reported return.
"""

from __future__ import annotations

import numpy as np

from crowdnav_pz import OUTCOMES
from crowdnav_pz.numbers import REALS, finite_float


def shaping_term(
    gamma: float,
    potential: np.ndarray | float,
    next_potential: np.ndarray | float,
    *,
    terminal: np.ndarray | bool = False,
    zero_terminal_potential: bool = False,
) -> np.ndarray:
    """``F = gamma * Phi(s') - Phi(s)``, with ``Phi(s') = 0`` for terminal ``s'`` if asked.

    Args:
        gamma: the learner's per-step discount, in ``(0, 1]``.
        potential: ``Phi(s)``, any shape broadcastable with the others.
        next_potential: ``Phi(s')``.
        terminal: whether ``s'`` is terminal (bool, broadcastable).
        zero_terminal_potential: if True, a terminal ``s'`` has potential 0, so ``F = -Phi(s)``.

    Returns:
        float64 array of the broadcast shape (0-d for scalars).
    """
    next_potential = np.asarray(next_potential, dtype=np.float64)
    if zero_terminal_potential:
        next_potential = np.where(terminal, 0.0, next_potential)
    return gamma * next_potential - np.asarray(potential, dtype=np.float64)


def check_unit_interval(name: str, value: object) -> float:
    """``value`` as a float if it is a real number in ``(0, 1]``.

    Raises:
        ValueError: naming ``name``, the value and the accepted range.
    """
    number = finite_float(value, REALS)
    if number is None or not 0.0 < number <= 1.0:
        raise ValueError(f"{name}={value!r} must be a number in (0, 1]")
    return number


def check_finite(name: str, value: object) -> float:
    """``value`` as a float if it is a finite real number.

    Raises:
        ValueError: naming ``name`` and the value.
    """
    number = finite_float(value, REALS)
    if number is None:
        raise ValueError(f"{name}={value!r} must be a finite number")
    return number


def check_flag(name: str, value: object) -> bool:
    """``value`` as a bool if it is ``True`` or ``False`` (numpy bools accepted).

    Raises:
        ValueError: naming ``name`` and the value.
    """
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name}={value!r} must be True or False")
    return bool(value)


def check_outcome(outcome: object, *, optional: bool = False) -> str | None:
    """``outcome`` if it is one of ``success``, ``collision``, ``timeout`` (or None if allowed).

    Raises:
        ValueError: naming the value and the accepted ones.
    """
    if outcome is None and optional:
        return None
    if not isinstance(outcome, str) or outcome not in OUTCOMES:
        accepted = ", ".join(OUTCOMES) + (" or None" if optional else "")
        raise ValueError(f"outcome={outcome!r} is unknown; accepted: {accepted}")
    return outcome
