"""The batched ORCA kernels: RVO2's ``computeNewVelocity`` for ``B`` decisions at once.

Everything here works on validated arrays of one float dtype (float32 repeats RVO2's
operations one for one; float64 is the same algorithm in double) and checks nothing: the
checked public twins live in :mod:`crowdnav_pz.agents.policies.orca.api`, the observation-reading
policy in :mod:`crowdnav_pz.agents.policies.orca.policy`.

Layout
------
A line set is one (4, L, B) array ``lines`` holding ``[dx, dy, px, py]`` (so ``lines[0:2]``
are the unit directions and ``lines[2:4]`` the points, m/s) plus the (L, B) ``active`` mask;
a line allows the half-plane on its left, and an inactive slot is all zeros, which no
velocity violates and which bounds no other line (the solver skips it, as RVO2 skips a NaN
line). Vectors are (2, ...) arrays, x first. The batch is the last axis (``(L, B)`` lines,
``(N, B)`` neighbours), so that every pair grid keeps it as its contiguous inner axis.

How it is vectorised
--------------------
``linearProgram1`` only depends on the lines, not on the running result, so
:func:`_linear_program1` computes it for every line at once and :func:`_linear_program2`
then walks the lines as RVO2 does with a few ``(B,)``-wide operations per line;
:func:`_linear_program3` likewise solves all its projected programs as one batch and only
scans the lines in order; so the only Python loops run over line indices, never over
decisions.

Small batches (the env asks for one decision per step) cost what their numpy calls cost,
about half a microsecond each whatever their size, so the code makes few and cheap calls
without changing a single operation: x and y go through one call where both operands are
(2, ...) arrays (or 0-d), component by component where a scalar field would have to be
broadcast against them (a broadcasting call costs about two plain ones); constants are 0-d
arrays of the working dtype (cheaper operands than Python or NumPy scalars); work that
cannot change the result is skipped: the cut-off-circle or the leg formulas when no line
takes them, the horizon choice when no pair overlaps, the neighbour sort with one candidate,
``linearProgram1`` when the preferred velocity satisfies every line, ``linearProgram3`` when
``linearProgram2`` succeeded; and with up to 16 decisions the walks of ``linearProgram2`` and
``3`` test the remaining lines as one block and jump to the next line where anything
changes, instead of stepping through the lines where nothing does. Each element still gets
the very float operation of RVO2's formula, quoted next to the code, so the results are
RVO2's bit for bit in float32.
"""

from __future__ import annotations

import math
from functools import cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

RVO_EPSILON = 1e-5
"""RVO2's tolerance for (almost) parallel lines in the linear programs."""

FloatArray = NDArray[np.floating]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


class _Constants(NamedTuple):
    """0-d arrays of one float dtype. As operands they cost no more than arrays of the
    other operand's shape (a Python or NumPy scalar operand makes a small call about 1.5
    times as expensive), and they keep every operation in that dtype, as Python scalars
    do."""

    zero: FloatArray
    half: FloatArray
    one: FloatArray
    epsilon: FloatArray
    minus_epsilon: FloatArray
    inf: FloatArray
    minus_inf: FloatArray


def _make_constants(dtype: type[np.floating]) -> _Constants:
    """The :class:`_Constants` of ``dtype``."""

    def scalar(value: float) -> FloatArray:
        return np.array(value, dtype=dtype)

    return _Constants(
        zero=scalar(0.0),
        half=scalar(0.5),
        one=scalar(1.0),
        epsilon=scalar(RVO_EPSILON),
        minus_epsilon=scalar(-RVO_EPSILON),
        inf=scalar(np.inf),
        minus_inf=scalar(-np.inf),
    )


_CONSTANTS = {dtype: _make_constants(dtype) for dtype in (np.float32, np.float64)}


class _LineParameters(NamedTuple):
    """What :func:`_agent_lines` needs besides the states, precomputed in its dtype."""

    const: _Constants
    inv_time_step: FloatArray
    """0-d ``1 / time_step`` (horizon of the overlap case), computed in the dtype as RVO2."""
    inv_time_horizon: FloatArray
    """0-d ``1 / time_horizon``."""
    reach_sq: FloatArray
    """0-d ``neighbor_dist ** 2``; a candidate is a neighbour when ``dist_sq < reach_sq``."""
    max_neighbors: int


@cache
def _line_parameters(
    dtype: type[np.floating],
    time_step: float,
    time_horizon: float,
    neighbor_dist: float,
    max_neighbors: int,
) -> _LineParameters:
    """The :class:`_LineParameters` of validated parameters (cached: few distinct sets)."""
    one = dtype(1.0)
    reach = dtype(neighbor_dist)
    return _LineParameters(
        const=_CONSTANTS[dtype],
        inv_time_step=np.array(one / dtype(time_step), dtype=dtype),
        inv_time_horizon=np.array(one / dtype(time_horizon), dtype=dtype),
        reach_sq=np.array(reach * reach, dtype=dtype),
        max_neighbors=int(max_neighbors),
    )


_INDEX_CACHE: dict[tuple[str, int], NDArray[np.generic]] = {}


def _index_helper(kind: str, size: int) -> NDArray[np.generic]:
    """Cached index grids, shaped to broadcast against ``(..., B)``.

    ``"j_before_i"``: (L, L, 1) bool, ``[j, i] = j < i``; ``"line"``: (L, 1) intp,
    ``[i, 0] = i``.
    """
    key = (kind, size)
    helper = _INDEX_CACHE.get(key)
    if helper is None:
        if kind == "j_before_i":
            helper = np.tri(size, size, -1, dtype=bool).T[:, :, None].copy()
        else:
            helper = np.arange(size)[:, None]
        _INDEX_CACHE[key] = helper
    return helper


_GATHER_CACHE: dict[tuple[int, int], IntArray] = {}


def _gather_offsets(candidates: int, batch: int) -> IntArray:
    """(6, 1, B) intp ``[k, 0, b] = k * N * B + b``: added to ``candidate * B`` it gives the
    flat index of plane ``k``, candidate, decision ``b`` in a C-ordered (6, N, B) array.
    Cached for small batches (the only ones where building it is a noticeable cost)."""
    key = (candidates, batch)
    offsets = _GATHER_CACHE.get(key)
    if offsets is None:
        offsets = np.arange(6)[:, None, None] * (candidates * batch) + np.arange(batch)
        if batch <= 64:
            _GATHER_CACHE[key] = offsets
    return offsets


def _sort_neighbors(
    dist_sq: FloatArray, in_range: BoolArray, count: int, inf: FloatArray | float
) -> tuple[IntArray, bool]:
    """The ``count`` nearest in-range candidates of each decision, in distance order.

    Args:
        dist_sq: (N, B) squared distances.
        in_range: (N, B) bool, which candidates are neighbours (in range and existing).
        count: ``min(max_neighbors, N)``.
        inf: infinity (in ``dist_sq``'s dtype), the sort key of the others.

    Returns:
        ``(order, everyone)``: (K, B) indices of the ``K = count`` nearest candidates, in
        range first (ties in input order), and whether every candidate is in range.
    """
    everyone = np.count_nonzero(in_range) == in_range.size
    key = dist_sq if everyone else np.where(in_range, dist_sq, inf)
    return np.argsort(key, axis=0, kind="stable")[:count], everyone


def _agent_lines(
    position: FloatArray,
    velocity: FloatArray,
    radius: FloatArray,
    neighbor_position: FloatArray,
    neighbor_velocity: FloatArray,
    neighbor_radius: FloatArray,
    neighbor_mask: BoolArray | None,
    params: _LineParameters,
) -> tuple[FloatArray, BoolArray]:
    """The agent-agent ORCA lines of ``B`` decisions, nearest neighbour first.

    :func:`crowdnav_pz.agents.policies.orca.api.agent_orca_lines` (which documents the arguments) on
    validated arrays of one dtype; ``radius`` may also be (1, B), which saves a broadcast
    when N = 1.

    Returns:
        ``(lines, active)``: the (4, K, B) ``[dx, dy, px, py]`` line array and its (K, B)
        active mask, ``K = min(max_neighbors, N)``.
    """
    const = params.const
    dtype = position.dtype
    candidates, batch = neighbor_radius.shape
    count = min(params.max_neighbors, candidates)
    if count == 0:
        return np.zeros((4, 0, batch), dtype=dtype), np.zeros((0, batch), dtype=bool)
    # Per candidate: relative position p_rel (neighbour minus agent), relative velocity v_rel
    # (agent minus neighbour), squared distance, combined radius. With several candidates
    # they go into one (6, N, B) array, so that one gather sorts them all.
    if candidates > 1:
        state = np.empty((6, candidates, batch), dtype=dtype)
        outs = state[0:2], state[2:4], state[4], state[5]
    else:  # nothing to sort (outputs passed positionally: None allocates, and is cheapest)
        outs = None, None, None, None
    relative_position = np.subtract(neighbor_position, position[:, None], outs[0])
    relative_velocity = np.subtract(velocity[:, None], neighbor_velocity, outs[1])
    square = relative_position * relative_position
    dist_sq = np.add(square[0], square[1], outs[2])
    combined_radius = np.add(radius, neighbor_radius, outs[3])
    in_range = dist_sq < params.reach_sq
    if neighbor_mask is not None:
        in_range &= neighbor_mask
    if candidates > 1:  # gather the chosen neighbours into distance order, all at once
        order, everyone = _sort_neighbors(dist_sq, in_range, count, const.inf)
        index = order * batch + _gather_offsets(candidates, batch)  # (6, K, B) flat indices
        selected = in_range[:count] if everyone else np.take(in_range, index[0])
        state = np.take(state, index, mode="clip")
        relative_position, relative_velocity = state[0:2], state[2:4]
        dist_sq, combined_radius = state[4], state[5]
    else:
        selected = in_range

    # Each expression keeps RVO2's operation order (bit-identical results in float32).
    combined_sq = combined_radius * combined_radius
    collision = dist_sq <= combined_sq
    collisions = np.count_nonzero(collision)
    # Cut-off centre at p_rel / horizon; the horizon is time_step when already overlapping.
    if not collisions:
        inv_horizon = params.inv_time_horizon
    elif collisions == collision.size:
        inv_horizon = params.inv_time_step
    else:
        inv_horizon = np.where(collision, params.inv_time_step, params.inv_time_horizon)
    w = relative_velocity - inv_horizon * relative_position  # w = v_rel - p_rel / horizon
    wx, wy = w[0], w[1]
    products = w * w
    w_sq = products[0] + products[1]
    if collisions == collision.size:
        circle = collision
    else:
        products = w * relative_position
        w_dot_p = products[0] + products[1]
        circle = (w_dot_p < const.zero) & (w_dot_p * w_dot_p > combined_sq * w_sq)
        if collisions:
            circle |= collision
    circles = np.count_nonzero(circle)

    lines = np.empty((4, count, batch), dtype=dtype)
    point = lines[2:4]
    if circles < circle.size:
        # Legs: tangents of the velocity-obstacle cone, the left one when det(p, w) > 0.
        if circles:
            leg = np.sqrt(np.maximum(dist_sq - combined_sq, const.zero))
            # 1 / (dist_sq + (dist_sq == 0)): only used where dist_sq > 0
            inv_dist_sq = const.one / np.where(dist_sq == const.zero, const.one, dist_sq)
        else:  # no overlap: dist_sq > combined_sq >= 0, so both guards are no-ops
            leg = np.sqrt(dist_sq - combined_sq)
            inv_dist_sq = const.one / dist_sq
        # RVO2: (rpx * leg - side * rpy * r, side * rpx * r + rpy * leg) * inv_dist_sq * side
        # with side = +1 (left leg) or -1. Multiplying by -1 is exact and commutes with
        # rounding, so that is (rpx * side_leg - rpy * r, rpx * r + rpy * side_leg) * inv_dist_sq
        # with side_leg = side * leg: the very same bits. side_leg is +leg where det > 0, else
        # -leg: stepping det one float down first turns +0 negative and keeps every other
        # sign (a NaN det, which only overflowing states give, keeps the NaN's sign).
        rpx, rpy = relative_position[0], relative_position[1]
        det = rpx * wy - rpy * wx  # det(p_rel, w)
        side_leg = np.copysign(leg, np.nextafter(det, const.minus_inf))
        np.multiply(rpx * side_leg - rpy * combined_radius, inv_dist_sq, out=lines[0])
        np.multiply(rpx * combined_radius + rpy * side_leg, inv_dist_sq, out=lines[1])
        products = relative_velocity * lines[0:2]
        v_dot_leg = products[0] + products[1]
        np.subtract(v_dot_leg * lines[0:2], relative_velocity, out=point)
    degenerate = None
    if circles:
        # Cut-off circle (also the collision case): the line is perpendicular to w.
        w_len = np.sqrt(w_sq)
        zero_length = w_len == const.zero
        divisor = w_len
        if np.count_nonzero(zero_length):
            degenerate = circle & zero_length
            divisor = np.where(zero_length, const.one, w_len)  # w_len + (w_len == 0)
        inv_len = const.one / divisor  # RVO2 divides a vector this way
        scale = combined_radius * inv_horizon - w_len
        target = lines if circles == circle.size else np.empty_like(lines)
        ux = wx * inv_len
        uy = np.multiply(wy, inv_len, out=target[0])  # direction (uy, -ux)
        np.negative(ux, out=target[1])
        np.multiply(scale, ux, out=target[2])
        np.multiply(scale, uy, out=target[3])
        if target is not lines:
            np.copyto(lines, target, where=circle)
    # point = v + 0.5 * (the circle's or the leg's offset)
    np.add(velocity[:, None], const.half * point, out=point)

    active = selected if degenerate is None else selected & ~degenerate
    if np.count_nonzero(active) < active.size:
        lines = np.where(active, lines, const.zero)
    return lines, active


# --- the linear programs ---------------------------------------------------------------------
#
# A result (one velocity per decision) is a (2, B) array; its components are read through
# (1, B) views, so that with one line (L = 1) every operation between a result and a line's
# (1, B) slice, or a line plane, has operands of one shape: numpy's cheapest path, which is
# what counts at small B.


def _linear_program1(
    lines: FloatArray, radius_sq: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, BoolArray]:
    """RVO2's ``linearProgram1`` for every line of every decision at once
    (:func:`crowdnav_pz.agents.policies.orca.api.linear_program1`) on a (4, L, B) line array, the
    squared radius and the (2, B) optimum; returns the (2, L, B) candidates and the (L, B)
    feasibility."""
    const = _CONSTANTS[lines.dtype.type]
    size = lines.shape[1]
    dx, dy, px, py = lines[0], lines[1], lines[2], lines[3]
    direction, point = lines[0:2], lines[2:4]
    products = point * direction
    dot = products[0] + products[1]  # px * dx + py * dy
    products = point * point
    discriminant = dot * dot + radius_sq - (products[0] + products[1])
    feasible = discriminant >= const.zero
    root = np.sqrt(np.maximum(discriminant, const.zero))
    minus_dot = -dot
    t_left = minus_dot - root
    t_right = minus_dot + root
    if size > 1:
        # Pair grid [j, i, b]: how line j bounds line i (only j < i counts).
        before = _index_helper("j_before_i", size)
        dx_j, dy_j = dx[:, None], dy[:, None]
        denominator = dx[None] * dy_j - dy[None] * dx_j
        numerator = dx_j * (py[None] - py[:, None]) - dy_j * (px[None] - px[:, None])
        parallel = np.abs(denominator) <= const.epsilon
        # A parallel line j with the feasible side away from line i empties line i.
        feasible &= ~(parallel & (numerator < const.zero) & before).any(axis=0)
        t = numerator / (denominator + parallel)  # + 1 where parallel: discarded anyway
        right = (denominator > const.epsilon) & before
        left = (denominator < const.minus_epsilon) & before
        t_right = np.minimum(t_right, np.where(right, t, const.inf).min(axis=0))
        t_left = np.maximum(t_left, np.where(left, t, const.minus_inf).max(axis=0))
        feasible &= t_left <= t_right
    if direction_opt:
        products = optimum[:, None] * direction
        t_best = np.where(products[0] + products[1] > const.zero, t_right, t_left)
    else:
        products = direction * (optimum[:, None] - point)  # d . (optimum - p)
        t_best = np.minimum(np.maximum(products[0] + products[1], t_left), t_right)
    return point + t_best * direction, feasible


def _linear_program2(
    lines: FloatArray, radius: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, IntArray | None]:
    """RVO2's ``linearProgram2`` (:func:`crowdnav_pz.agents.policies.orca.api.linear_program2`) on a
    (4, L, B) line array, the (1, B) radius and the (2, B) optimum.

    Returns:
        ``(result, fail_line)``: the (2, B) result (possibly ``optimum`` itself) and the (B,)
        failing lines, or None when no decision failed.
    """
    const = _CONSTANTS[lines.dtype.type]
    size, batch = lines.shape[1:]
    radius_sq = radius * radius
    if direction_opt:
        result = optimum * radius
    else:
        square = optimum * optimum
        norm_sq = square[0:1] + square[1:2]
        outside = norm_sq > radius_sq
        result = optimum
        if np.count_nonzero(outside):  # the optimum scaled back onto the disc
            inv_norm = const.one / np.sqrt(np.where(outside, norm_sq, const.one))
            result = np.where(outside, (optimum * inv_norm) * radius, optimum)
    if size == 0:
        return result, None
    dx, dy, px, py = lines[0], lines[1], lines[2], lines[3]
    x, y = result[0:1], result[1:2]
    # det(d, p - result) > 0: the result violates the line. Every line against the start:
    violated = dx * (py - y) - dy * (px - x) > const.zero
    violations = np.count_nonzero(violated)
    if not violations:
        return result, None
    candidate, feasible = _linear_program1(lines, radius_sq, optimum, direction_opt)
    # The walk: ``violated`` holds the violations of lines ``begin ..`` under the current
    # result. The first of them violated in some decision is the next line where anything
    # happens (the walk leaves the result alone on the lines before it).
    window = _lookahead(size, batch)
    begin = 0
    fail_line = running = None
    while True:
        if violations:
            if len(violated) > 1:
                row = int(violated.argmax()) // batch
                violated = violated[row : row + 1]
                violations = np.count_nonzero(violated)
            else:
                row = 0
            i = begin + row
            take = violated & feasible[i : i + 1]
            takes = np.count_nonzero(take)
            if takes:
                result = np.where(take, candidate[:, i], result)
                x, y = result[0:1], result[1:2]
            if takes < violations:  # violated but infeasible: RVO2 returns i, result unchanged
                stop = violated ^ take
                if fail_line is None:
                    fail_line = np.empty(batch, dtype=np.intp)
                    fail_line.fill(size)
                    running = ~stop
                else:
                    running ^= stop
                fail_line[stop[0]] = i
                if not np.count_nonzero(running):
                    break
            begin = i + 1
        else:
            begin += len(violated)
        if begin >= size:
            break
        j = slice(begin, min(size, begin + window))
        violated = dx[j] * (py[j] - y) - dy[j] * (px[j] - x) > const.zero
        if running is not None:
            violated &= running
        violations = np.count_nonzero(violated)
    return result, fail_line


_LOOKAHEAD_MAX_BATCH = 16
"""Largest batch for which the walks check all remaining lines at once (see _lookahead)."""


def _lookahead(size: int, batch: int) -> int:
    """How many lines the walks of ``linearProgram2`` and ``3`` test per step, for ``size``
    lines and ``batch`` decisions.

    Between two lines where something happens (the result or the worst violation changes)
    the walks change nothing, so testing the following lines as one block and jumping to
    the first one that matters is the same walk. With few decisions few lines matter and
    the block saves a step per skipped line; with many, nearly every line matters in some
    decision and one line per step is cheapest.
    """
    return size if batch <= _LOOKAHEAD_MAX_BATCH else 1


def _linear_program3(
    lines: FloatArray,
    active: BoolArray,
    num_obstacle_lines: int,
    begin_line: IntArray,
    radius: FloatArray,
    start: FloatArray,
) -> FloatArray:
    """RVO2's ``linearProgram3`` (:func:`crowdnav_pz.agents.policies.orca.api.linear_program3`) on a
    (4, L, B) line array, its (L, B) active mask, the (B,) radius and the (2, B) start;
    returns the (2, B) result (possibly ``start`` itself)."""
    const = _CONSTANTS[lines.dtype.type]
    size, batch = active.shape
    dx, dy, px, py = lines[0], lines[1], lines[2], lines[3]
    pending = active & (_index_helper("line", size) >= begin_line)
    base, column = np.nonzero(pending)
    dx_i, dy_i = dx[base, column], dy[base, column]  # (P,): line i of every pending pair
    pair_radius = radius[column]
    # The direction to optimise: (-dy_i, dx_i), into line i's side.
    optimum = np.empty((2, base.size), dtype=lines.dtype)
    np.negative(dy_i, out=optimum[0])
    optimum[1] = dx_i
    # Projected lines come from lines j < i (so j <= L - 2), plus every obstacle line.
    width = max(size - 1, num_obstacle_lines)
    if width == 0:
        # Nothing to project: the furthest point of the disc into line i's side.
        candidate, ok_pairs = optimum * pair_radius, True
    else:
        px_i, py_i = px[base, column], py[base, column]
        lines_j = lines[:, :width, column]  # (4, W, P)
        dx_j, dy_j, px_j, py_j = lines_j[0], lines_j[1], lines_j[2], lines_j[3]
        determinant = dx_i * dy_j - dy_i * dx_j  # det(d_i, d_j), grid [j, pair]
        parallel = np.abs(determinant) <= const.epsilon
        same_direction = parallel & (dx_i * dx_j + dy_i * dy_j > const.zero)
        along = (dx_j * (py_i - py_j) - dy_j * (px_i - px_j)) / (determinant + parallel)
        projected = np.empty_like(lines_j)
        np.add(px_i, along * dx_i, out=projected[2])
        np.add(py_i, along * dy_i, out=projected[3])
        np.copyto(projected[2], const.half * (px_i + px_j), where=parallel)
        np.copyto(projected[3], const.half * (py_i + py_j), where=parallel)
        difference_x, difference_y = dx_j - dx_i, dy_j - dy_i
        norm = np.sqrt(difference_x * difference_x + difference_y * difference_y)
        inv_norm = const.one / np.where(norm > const.zero, norm, const.one)
        np.multiply(difference_x, inv_norm, out=projected[0])
        np.multiply(difference_y, inv_norm, out=projected[1])
        line_j = _index_helper("line", width)
        proj_active = active[:width, column] & (line_j < base) & ~same_direction
        if num_obstacle_lines:
            obstacle = line_j < num_obstacle_lines
            np.copyto(projected, lines_j, where=obstacle)
            proj_active = np.where(obstacle, active[:width, column], proj_active)
        projected = np.where(proj_active, projected, const.zero)
        candidate, fail = _linear_program2(projected, pair_radius[None], optimum, True)
        ok_pairs = True if fail is None else fail == width
    ok = np.zeros((size, batch), dtype=bool)
    ok[base, column] = ok_pairs
    candidates = np.zeros((2, size, batch), dtype=lines.dtype)
    candidates[:, base, column] = candidate

    result = start
    x, y = result[0:1], result[1:2]
    distance = np.zeros((1, batch), dtype=lines.dtype)
    window = _lookahead(size, batch)
    begin = int(begin_line.min())
    while begin < size:
        j = slice(begin, min(size, begin + window))
        violation = dx[j] * (py[j] - y) - dy[j] * (px[j] - x)
        # The worst violation can be negative, so skipped lines need the pending mask here.
        worse = (violation > distance) & pending[j]
        if not np.count_nonzero(worse):
            begin = j.stop
            continue
        row = int(worse.argmax()) // batch if len(worse) > 1 else 0
        i = begin + row
        worse = worse[row : row + 1]
        take = worse & ok[i : i + 1]
        result = np.where(take, candidates[:, i], result)
        x, y = result[0:1], result[1:2]
        j = slice(i, i + 1)
        violation = dx[j] * (py[j] - y) - dy[j] * (px[j] - x)
        distance = np.where(worse, violation, distance)
        begin = i + 1
    return result


def _solve(
    lines: FloatArray,
    active: BoolArray,
    max_speed: FloatArray,
    pref_velocity: FloatArray,
    num_obstacle_lines: int,
) -> tuple[FloatArray, IntArray | None, BoolArray | None]:
    """``linearProgram2``, then ``3`` where it failed
    (:func:`crowdnav_pz.agents.policies.orca.api.solve_orca_program`), on a (4, L, B) line array,
    the (B,) ``max_speed`` and the (2, B) preferred velocities: ``(velocity, fail_line,
    used_lp3)`` with the (2, B) new velocity (possibly ``pref_velocity`` itself);
    ``fail_line`` and ``used_lp3`` are None when ``linearProgram2`` succeeded everywhere."""
    velocity, fail_line = _linear_program2(lines, max_speed[None], pref_velocity, False)
    if fail_line is None:
        return velocity, None, None
    used_lp3 = fail_line < lines.shape[1]
    # Decisions whose lp2 succeeded have begin line L: lp3 leaves their result alone.
    velocity = _linear_program3(lines, active, num_obstacle_lines, fail_line, max_speed, velocity)
    return velocity, fail_line, used_lp3


def _preferred_velocity(
    position: FloatArray,
    goal: FloatArray,
    v_pref: FloatArray,
    rotation: tuple[float, float] | None,
) -> NDArray[np.float64]:
    """CrowdNav's preferred velocity
    (:func:`crowdnav_pz.agents.policies.orca.api.preferred_velocity`) on float64 arrays, turned by
    the tie-break rotation ``(cos, sin)`` (None: no rotation): ``(cos x - sin y, sin x + cos
    y)``."""
    to_goal = goal - position
    square = to_goal * to_goal
    distance = np.sqrt(square[0] + square[1])
    slow = distance > v_pref  # CrowdNav: unit speed beyond 1 m, distance / 1 s inside
    slows = np.count_nonzero(slow)
    if slows == slow.size:
        pref = to_goal * (v_pref / distance)
    elif slows:
        scale = np.empty(distance.shape)
        scale.fill(1.0)
        np.divide(v_pref, distance, out=scale, where=slow)
        pref = to_goal * scale
    else:
        pref = to_goal  # * 1
    if rotation is not None:  # element by element (a matrix product may fuse the operations)
        cos, sin = rotation
        x, y = pref[0], pref[1]
        pref = np.stack((cos * x - sin * y, sin * x + cos * y))
    return pref


def _rotation(angle: float) -> tuple[float, float] | None:
    """``(cos, sin)`` of a counter-clockwise turn by ``angle`` rad (None for 0)."""
    if not angle:
        return None
    return math.cos(angle), math.sin(angle)
