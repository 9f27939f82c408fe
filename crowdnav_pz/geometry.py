"""Pure, batched geometry: closest approach during a step, goal arrival.

All functions broadcast over leading axes and never touch an environment object. Planar
vectors are given either as real arrays of shape ``(..., 2)`` or as complex arrays of shape
``(...)`` (``x + 1j y``); the complex form is what the hot paths use, since it needs fewer
numpy calls. A caller that repeats a call on arrays of one shape (a planner scoring its
candidates every decision) may pass preallocated ``out`` and ``scratch`` arrays: the result is
then written into ``out`` and is the same, bit for bit, as without them.
"""

from __future__ import annotations

import numpy as np

_COMPLEX = np.dtype(np.complex128)


def as_complex(vectors: np.ndarray) -> np.ndarray:
    """Planar vectors ``(..., 2)`` as complex ``(...)``; complex input is returned as is.

    A float64 array whose last axis is contiguous is viewed, not copied.
    """
    if type(vectors) is np.ndarray and (vectors.dtype is _COMPLEX or vectors.dtype.kind == "c"):
        return vectors  # the hot path: already complex
    vectors = np.asarray(vectors)
    if vectors.dtype.kind == "c":
        return vectors.astype(np.complex128, copy=False)
    if vectors.shape[-1:] != (2,):
        raise ValueError(f"planar vectors must have shape (..., 2), got {vectors.shape}")
    if vectors.dtype != np.float64 or vectors.strides[-1] != 8:
        vectors = np.ascontiguousarray(vectors, dtype=np.float64)
    return vectors.view(np.complex128)[..., 0]


def closest_separation(
    relative_position: np.ndarray,
    relative_velocity: np.ndarray,
    radius_sum: np.ndarray | float,
    time_step: float,
    *,
    out: np.ndarray | None = None,
    scratch: np.ndarray | None = None,
) -> np.ndarray:
    """Minimum separation of two discs moving at constant velocity for one step.

    The other agent is at ``relative_position`` (m) from this one at the start of the step and
    moves at ``relative_velocity`` (m/s) relative to it (the signs may be flipped together);
    the closest point of the relative segment ``[p, p + v dt]`` to the origin is found exactly,
    so a pass-through inside the step is caught even when both ends of the step are far apart.

    Args:
        relative_position: ``p_other - p_self`` at the step's start (m), ``(..., 2)`` real or
            ``(...)`` complex.
        relative_velocity: ``v_other - v_self`` during the step (m/s), same form.
        radius_sum: sum of the two radii (m), broadcastable to ``(...)``; ``-inf`` marks a pair
            to ignore (the result is ``+inf`` there).
        time_step: step duration ``dt`` (s), >= 0.
        out: optional float64 array of shape ``(...)`` that receives the result.
        scratch: optional complex128 array of shape ``(...)`` for the intermediate values; it
            must not be an input.

    Returns:
        ``d_min`` (m), float64 of shape ``(...)`` (``out`` when given): closest centre distance
        minus ``radius_sum`` (negative when the discs overlap at some time in the step).
    """
    p = as_complex(relative_position)
    v = as_complex(relative_velocity)
    tiny, zero = _CONSTANTS if v.dtype is _COMPLEX else (_TINY, 0.0)
    # t* = -Re(p conj(v)) / |v|^2 = -Re(p / v), clipped to [0, dt]; written as p - v s with
    # s = clip(Re(p / v), -dt, 0) to save a negation. The tiny real offset keeps v = 0 finite:
    # there v s = 0 whatever s is, so the closest point is p itself, as it must be.
    quotient = np.divide(p, np.add(v, tiny, out=scratch), out=scratch)
    s = np.minimum(np.maximum(quotient.real, -time_step, out=out), zero, out=out)
    closest = np.subtract(p, np.multiply(v, s, out=scratch), out=scratch)
    return np.subtract(np.abs(closest, out=out), radius_sum, out=out)


_TINY = 1e-290
"""Offset that keeps ``p / v`` finite for ``v = 0`` (for ``|p| < 1e18`` m) without changing
any quotient of a relative speed above ~1e-274 m/s."""


def _constant(value: float) -> np.ndarray:
    """``value`` as a read-only 0-d float64 array.

    As the operand of a ufunc on float64 or complex128 arrays it gives the same values and
    result dtype as the Python number, without numpy converting the number on every call.
    (With float32 or complex64 arrays the result would be float64: there use the number.)
    """
    array = np.array(value, dtype=np.float64)
    array.flags.writeable = False
    return array


_CONSTANTS = (_constant(_TINY), _constant(0.0))
"""``_TINY`` and ``0``, the operands used with complex128 velocities (see :func:`_constant`)."""


def reached_goal(
    position: np.ndarray,
    goal: np.ndarray,
    radius: np.ndarray | float,
    *,
    out: np.ndarray | None = None,
    distance: np.ndarray | None = None,
    scratch: np.ndarray | None = None,
) -> np.ndarray:
    """Whether each centre lies strictly within its radius of its goal.

    Args:
        position: agent centres (m), ``(..., 2)`` real or ``(...)`` complex.
        goal: goal positions (m), same form.
        radius: agent radii (m), broadcastable to ``(...)``.
        out: optional bool array of shape ``(...)`` that receives the result.
        distance: optional float64 array of shape ``(...)`` that receives the distance from
            each centre to its goal (m).
        scratch: optional complex128 array of shape ``(...)`` that receives ``goal - position``
            (m).

    Returns:
        bool array of shape ``(...)`` (``out`` when given).
    """
    offset = np.subtract(as_complex(goal), as_complex(position), out=scratch)
    return np.less(np.abs(offset, out=distance), radius, out=out)
