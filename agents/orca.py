"""ORCA, the humans' collision-avoidance policy, as exact batched numpy.

ORCA (Optimal Reciprocal Collision Avoidance; van den Berg, Guy, Lin and Manocha,
"Reciprocal n-body collision avoidance", 2011) lets every agent pick, each step, the velocity
closest to its preferred velocity inside the intersection of one half-plane per neighbour
(the "ORCA line": the agent takes half of the responsibility for leaving the velocity
obstacle that the neighbour induces over a time horizon) and the disc of admissible speeds.
That 2-D linear program is solved incrementally; when the half-planes have no common point
inside the disc (dense crowds), a 3-D program instead minimises the largest violation.

What is reproduced
------------------
RVO2's ``Agent::computeNewVelocity`` (RVO2-Library 2.x, the C++ code behind CrowdNav's
``rvo2`` and behind ``pyrvo``) for agent neighbours, branch for branch:

* neighbours: the other agents whose squared centre distance is ``< neighbor_dist**2``
  (strict, as ``Agent::insertAgentNeighbor``), at most ``max_neighbors`` of them, nearest
  first; exactly equal distances keep the input order, and at the ``max_neighbors`` cut-off
  the earlier one wins (RVO2's strict ``<``). RVO2 keeps its kd-tree traversal order
  instead, which is the insertion order while at most 10 agents are simulated (one kd-tree
  leaf); with 11 or more agents *and* bit-identical float32 distances the line order, or the
  neighbours kept at the cut-off, can differ from RVO2;
* one ORCA line per neighbour: cut-off circle or left/right leg when apart (``det > 0``
  picks the left leg, so an exactly head-on pair takes the right leg, as RVO2) and, when
  they already overlap, the cut-off circle of time ``time_step``
  (``w = v_rel - p_rel / time_step``);
* ``linearProgram2`` (the point closest to the preferred velocity within the ``max_speed``
  disc) and, when it fails on a line, ``linearProgram3`` from that line on, with RVO2's
  ``RVO_EPSILON = 1e-5`` for (almost) parallel lines.

Arithmetic: by default every quantity is float32 and is computed with the same operations in
the same order as RVO2 (a reciprocal then a product where RVO2 divides a vector, and so on),
so for the same preferred velocity the velocities equal RVO2's bit for bit (the test-suite
checks thousands of random states against ``pyrvo``). That matters: ``linearProgram3``
divides by determinants as small as ``RVO_EPSILON``, so the same algorithm in float64
(``dtype=np.float64``) can differ from RVO2 by ~1e-3 m/s in dense crowds. One deliberate
difference: an overlapping neighbour whose ``w`` has zero float length (same position and
velocity as the agent, or differences so small that ``|w|**2`` underflows) makes RVO2 divide
by zero, giving a NaN line that its solver skips or, after an underflow, a NaN velocity;
here that line is inactive, which the solver skips.

Obstacles are not implemented yet. The solver already takes a line set whose first
``num_obstacle_lines`` lines are obstacle lines (hard constraints that ``linearProgram3``
keeps), so static obstacles only need a line builder.

How it is vectorised
--------------------
Everything runs over a batch of ``B`` independent decisions. The building blocks use a
batch-last layout (``(L, B)`` lines, ``(N, B)`` neighbours) so that every pair grid keeps the
batch as its contiguous inner axis; :func:`orca_velocities` and :class:`ORCAPolicy` take the
usual batch-first arrays. ``linearProgram1`` only depends on the lines, not on the running
result, so the solver computes it for every line at once and then walks the lines as RVO2
does with a few ``(B,)``-wide operations per line; ``linearProgram3`` likewise
solves all its projected programs as one batch and only scans the lines in order; so the
only Python loops run over line indices, never over decisions.

Small batches (the env asks for one decision per step) cost what their numpy calls cost,
about half a microsecond each whatever their size, so the one implementation is written to
make few and cheap calls without changing a single operation: x and y go through one call
where both operands are (2, ...) arrays; constants are 0-d arrays of the working dtype
(cheaper operands than Python or NumPy scalars); work that cannot change the result is
skipped: the cut-off-circle or the leg formulas when no line takes them, the horizon choice
when no pair overlaps, the neighbour sort with one candidate, ``linearProgram1`` when the
preferred velocity satisfies every line, ``linearProgram3`` when ``linearProgram2``
succeeded; and with up to 16 decisions the walks of ``linearProgram2`` and ``3`` test the
remaining lines as one block and jump to the next line where anything changes, instead of
stepping through the lines where nothing does. Observations are validated in one vectorised
pass.

Parameters (fields of :class:`ORCAPolicy`, CrowdNav's values)

=================== ======== ====================================================
field               default  meaning
=================== ======== ====================================================
neighbor_dist       10 m     only agents closer than this are neighbours
max_neighbors       10       at most this many nearest neighbours give a line
time_horizon        5 s      horizon of the agent-agent velocity obstacles
time_horizon_obst   5 s      horizon for obstacles (kept for obstacle lines; unused)
safety_space        0 m      added to every radius (own and neighbours')
time_step           0.25 s   the env's dt; an overlap is resolved within one step
tie_break_angle     1e-6 rad rotation of the preferred velocity (see below)
=================== ======== ====================================================

Observation read by :meth:`ORCAPolicy.act` (one agent, SPEC layout, float32; m, m/s, rad):
``[px, py, vx, vy, r, gx, gy, v_pref, theta]`` then ``[px, py, vx, vy, r]`` per other agent,
so length ``9 + 5 k``. The radius used is ``r + 0.01 + safety_space`` for the agent and for
every neighbour (as CrowdNav fills its RVO2 simulator), the maximum speed is the agent's own
``v_pref``, and the preferred velocity points at the goal with speed
``min(v_pref, distance_to_goal / 1 s)`` (CrowdNav's rule: it slows down in the last metre),
zero at the goal. ``theta`` is ignored: the output is a holonomic velocity ``(vx, vy)``.

Tie-breaking: an exactly symmetric head-on meeting is a fixed point of ORCA (RVO2 stalls the
two agents nose to nose). The policy breaks the mirror symmetry deterministically by rotating
the preferred velocity counter-clockwise by the fixed angle ``tie_break_angle`` (1e-6 rad, a
change of at most 1e-6 m/s, far below float32 noise in the oracle tests). A fixed rotation is
enough, so no random generator is involved and the policy is a pure function of its
observation. It does not unjam genuine gridlocks: a perfectly symmetric ring of 10 agents
swapping sides gridlocks in RVO2 too (random start jitter, as in ``circle_crossing``, avoids
it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache, cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "OBSERVATION_OTHER_SIZE",
    "OBSERVATION_OWN_SIZE",
    "RADIUS_MARGIN",
    "RVO_EPSILON",
    "ORCAPolicy",
    "OrcaLines",
    "OrcaSolution",
    "agent_orca_lines",
    "linear_program1",
    "linear_program2",
    "linear_program3",
    "orca_velocities",
    "preferred_velocity",
    "select_neighbors",
    "solve_orca_program",
]

RVO_EPSILON = 1e-5
"""RVO2's tolerance for (almost) parallel lines in the linear programs."""

RADIUS_MARGIN = 0.01
"""Metres CrowdNav adds to every radius before handing it to RVO2."""

OBSERVATION_OWN_SIZE = 9
"""Length of an agent's own full state ``[px, py, vx, vy, r, gx, gy, v_pref, theta]``."""

OBSERVATION_OTHER_SIZE = 5
"""Length of another agent's observable state ``[px, py, vx, vy, r]``."""

FloatArray = NDArray[np.floating]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


class OrcaLines(NamedTuple):
    """A batch of directed lines; each line allows the half-plane on its left.

    Every field has shape ``(L, B)``: ``L`` line slots for ``B`` decisions (batch last, so
    that the solver's pair grids keep the batch as their contiguous inner axis). A line is
    the set of velocities ``point + t * direction``; a velocity ``v`` satisfies it when
    ``det(direction, point - v) <= 0``. Directions are unit vectors, points are in m/s.
    Slots with ``active`` false must have all-zero direction and point (the builders ensure
    it); such a zero line can neither be violated nor bound another line, so the solver
    skips it as RVO2 skips a NaN line, which lets decisions have different line counts.
    """

    direction_x: FloatArray
    direction_y: FloatArray
    point_x: FloatArray
    point_y: FloatArray
    active: BoolArray


class OrcaSolution(NamedTuple):
    """Result of :func:`solve_orca_program` for ``B`` decisions.

    ``velocity`` (B, 2) is the new velocity in m/s, in the lines' dtype; ``lp2_fail_line``
    (B,) is the index of the line on which ``linearProgram2`` failed, or ``L`` when it
    succeeded; ``used_lp3`` (B,) tells whether ``linearProgram3`` ran (``lp2_fail_line < L``).
    """

    velocity: FloatArray
    lp2_fail_line: IntArray
    used_lp3: BoolArray


# --- internals: constants, index helpers, the stacked line layout ----------------------------
#
# Internally a line set is one (4, L, B) array ``lines`` holding ``[dx, dy, px, py]`` (so
# ``lines[0:2]`` are the directions and ``lines[2:4]`` the points) plus the (L, B) ``active``
# mask; vectors are (2, ...) arrays, x first. At small B a numpy call costs about the same
# whatever its size, so what counts is the number of calls and how cheap each one is: two
# components are handled by one call where both operands are such (2, ...) arrays (or 0-d),
# component by component where a scalar field would have to be broadcast against them (a
# broadcasting call costs about two plain ones). Either way each element gets the very float
# operation of RVO2's formula, quoted next to the code, so the results are unchanged.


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


def _stack_lines(lines: OrcaLines) -> FloatArray:
    """The (4, L, B) ``[dx, dy, px, py]`` array of a public :class:`OrcaLines`."""
    return np.stack(lines[:4])


def _as_orca_lines(lines: FloatArray, active: BoolArray) -> OrcaLines:
    """A public :class:`OrcaLines` viewing a (4, L, B) line array."""
    return OrcaLines(lines[0], lines[1], lines[2], lines[3], active)


# --- neighbours and ORCA lines ---------------------------------------------------------------


def select_neighbors(
    dist_sq: FloatArray,
    neighbor_mask: BoolArray | None,
    *,
    neighbor_dist: float,
    max_neighbors: int,
) -> tuple[IntArray, BoolArray]:
    """Choose and order the neighbours of each decision as RVO2's kd-tree query does.

    Args:
        dist_sq: (N, B) squared centre distances to the N candidates, m^2 (RVO2 computes
            them in float32 as ``dx * dx + dy * dy``).
        neighbor_mask: (N, B) bool, true where a candidate exists; None for all.
        neighbor_dist: m; a candidate is a neighbour when ``dist_sq < neighbor_dist**2``
            (in ``dist_sq``'s dtype).
        max_neighbors: keep at most this many nearest neighbours (>= 0).

    Returns:
        ``(order, selected)``, both (K, B) with ``K = min(max_neighbors, N)``: ``order`` holds
        candidate indices by distance ascending (ties in input order), ``selected`` tells
        which slots hold real neighbours (the others come last).
    """
    radius = dist_sq.dtype.type(neighbor_dist)
    in_range = dist_sq < radius * radius
    if neighbor_mask is not None:
        in_range &= neighbor_mask
    count = min(max_neighbors, dist_sq.shape[0])
    if dist_sq.shape[0] <= 1:
        return np.zeros((count, dist_sq.shape[1]), dtype=np.intp), in_range[:count]
    order, everyone = _sort_neighbors(dist_sq, in_range, count, np.inf)
    if everyone:  # the first ``count`` slots are all neighbours
        return order, in_range[:count]
    return order, in_range[order, np.arange(dist_sq.shape[1])]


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


def agent_orca_lines(
    position: ArrayLike,
    velocity: ArrayLike,
    radius: ArrayLike,
    neighbor_position: ArrayLike,
    neighbor_velocity: ArrayLike,
    neighbor_radius: ArrayLike,
    neighbor_mask: ArrayLike | None = None,
    *,
    time_step: float,
    time_horizon: float,
    neighbor_dist: float,
    max_neighbors: int,
    dtype: type[np.floating] = np.float32,
) -> OrcaLines:
    """Build the agent-agent ORCA lines of ``B`` decisions, nearest neighbour first.

    All arrays are batch-last, with vector components first.

    Args:
        position: (2, B) agent positions, m.
        velocity: (2, B) agent current velocities, m/s.
        radius: (B,) agent radii, m (already including any margin).
        neighbor_position: (2, N, B) other agents' positions, m.
        neighbor_velocity: (2, N, B) other agents' velocities, m/s.
        neighbor_radius: (N, B) other agents' radii, m.
        neighbor_mask: (N, B) bool, true where the other agent exists; None for all.
        time_step: s, horizon of the collision (overlap) case, > 0.
        time_horizon: s, horizon of the velocity obstacles, > 0.
        neighbor_dist: m, neighbour search radius, > 0.
        max_neighbors: at most this many lines per decision, >= 0.
        dtype: arithmetic precision; ``np.float32`` (default) repeats RVO2's float32
            operations one for one, ``np.float64`` is the same algorithm in double.

    Returns:
        :class:`OrcaLines` of ``dtype``, (L, B) with ``L = min(max_neighbors, N)``.

    Raises:
        ValueError: on inconsistent shapes or out-of-range parameters.
    """
    params = _checked_line_parameters(time_step, time_horizon, neighbor_dist, max_neighbors, dtype)
    position = np.asarray(position, dtype=dtype)
    velocity = np.asarray(velocity, dtype=dtype)
    radius = np.asarray(radius, dtype=dtype)
    neighbor_position = np.asarray(neighbor_position, dtype=dtype)
    neighbor_velocity = np.asarray(neighbor_velocity, dtype=dtype)
    neighbor_radius = np.asarray(neighbor_radius, dtype=dtype)
    if neighbor_mask is not None:
        neighbor_mask = np.asarray(neighbor_mask, dtype=bool)
    _check_line_inputs(
        position,
        velocity,
        radius,
        neighbor_position,
        neighbor_velocity,
        neighbor_radius,
        neighbor_mask,
    )
    lines, active = _agent_lines(
        position,
        velocity,
        radius,
        neighbor_position,
        neighbor_velocity,
        neighbor_radius,
        neighbor_mask,
        params,
    )
    return _as_orca_lines(lines, active)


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
    """:func:`agent_orca_lines` on validated arrays of one dtype (``radius`` may also be
    (1, B), which saves a broadcast when N = 1).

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


def linear_program1(
    lines: OrcaLines, radius: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """RVO2's ``linearProgram1`` for every line of every decision at once.

    For each line ``i``: the best point on line ``i`` inside the disc of ``radius`` and the
    half-planes of the lines ``j < i`` (closest to ``optimum``, or furthest along it when
    ``direction_opt``). These bounds do not depend on the running result of
    ``linearProgram2``, which is why they can all be computed up front.

    Args:
        lines: (L, B) line set.
        radius: (B,) disc radius, m/s.
        optimum: (2, B) optimisation velocity (a unit direction when ``direction_opt``).
        direction_opt: optimise a direction instead of the distance to a point.

    Returns:
        ``(x, y, feasible)``, each (L, B): the candidate result of line ``i`` and whether
        line ``i`` has any admissible point (RVO2 returns false otherwise).
    """
    radius = np.asarray(radius)
    candidate, feasible = _linear_program1(
        _stack_lines(lines), radius * radius, np.asarray(optimum), direction_opt
    )
    return candidate[0], candidate[1], feasible


def _linear_program1(
    lines: FloatArray, radius_sq: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, BoolArray]:
    """:func:`linear_program1` on a (4, L, B) line array, the squared radius and the (2, B)
    optimum; returns the (2, L, B) candidates and the (L, B) feasibility."""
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


def linear_program2(
    lines: OrcaLines, radius: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, IntArray]:
    """RVO2's ``linearProgram2``: the optimum inside the disc and all half-planes.

    RVO2 walks the lines in order and, whenever the running result violates line ``i``,
    replaces it by ``linearProgram1`` on line ``i`` (stopping with failure if that is
    infeasible). Every ``linearProgram1`` is solved up front (:func:`linear_program1`), so the
    walk itself is a loop over the lines of a few vectorised operations on ``(B,)`` arrays.
    No ``linearProgram1`` is solved when the start satisfies every line, and the walk only
    stops at lines where something happens: it starts at the first line that the start
    violates in some decision, and with few decisions it tests the lines after each change
    as one block (see :func:`_lookahead`); on the lines it jumps over it would change
    nothing.

    Args:
        lines: (L, B) line set.
        radius: (B,) disc radius, m/s.
        optimum: (2, B) preferred velocity, m/s (a unit direction when ``direction_opt``).
        direction_opt: optimise a direction (as inside ``linearProgram3``).

    Returns:
        ``(result, fail_line)``: (2, B) result and (B,) index of the failing line, ``L`` when
        every line is satisfied. On failure the result is the one before the failing line,
        as in RVO2.
    """
    size, batch = lines.direction_x.shape
    result, fail_line = _linear_program2(
        _stack_lines(lines), np.asarray(radius)[None], np.asarray(optimum), direction_opt
    )
    return np.array(result), _fail_lines(fail_line, size, batch)


def _fail_lines(fail_line: IntArray | None, size: int, batch: int) -> IntArray:
    """``fail_line`` as returned to users: None (nothing failed) becomes ``L`` everywhere."""
    if fail_line is None:
        fail_line = np.empty(batch, dtype=np.intp)
        fail_line.fill(size)
    return fail_line


def _linear_program2(
    lines: FloatArray, radius: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, IntArray | None]:
    """:func:`linear_program2` on a (4, L, B) line array, the (1, B) radius and the (2, B)
    optimum.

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


def linear_program3(
    lines: OrcaLines,
    num_obstacle_lines: int,
    begin_line: IntArray,
    radius: FloatArray,
    start: FloatArray,
) -> FloatArray:
    """RVO2's ``linearProgram3``: minimise the largest violation of the non-obstacle lines.

    For each line ``i`` from ``begin_line`` on that the running result violates by more than
    the current worst violation, a direction-optimising ``linearProgram2`` runs on the lines
    ``j < i`` projected onto line ``i`` (plus the obstacle lines, which stay hard). Those
    programs do not depend on the running result, so the programs of every candidate pair
    (line ``i``, decision), with ``i`` active and ``>= begin_line``, run as one batch; only the
    short scan over ``i`` is sequential.

    Args:
        lines: (L, B) line set; the first ``num_obstacle_lines`` are obstacle lines.
        num_obstacle_lines: number of leading obstacle lines (0 for agents only).
        begin_line: (B,) line on which ``linearProgram2`` failed; ``L`` leaves the decision's
            result as it is.
        radius: (B,) disc radius, m/s.
        start: (2, B) result left by ``linearProgram2``, m/s.

    Returns:
        (2, B) new velocity, m/s.
    """
    result = _linear_program3(
        _stack_lines(lines),
        np.asarray(lines.active),
        num_obstacle_lines,
        np.asarray(begin_line),
        np.asarray(radius),
        np.asarray(start),
    )
    return np.array(result)  # never a view of ``start``


def _linear_program3(
    lines: FloatArray,
    active: BoolArray,
    num_obstacle_lines: int,
    begin_line: IntArray,
    radius: FloatArray,
    start: FloatArray,
) -> FloatArray:
    """:func:`linear_program3` on a (4, L, B) line array, its (L, B) active mask, the (B,)
    radius and the (2, B) start; returns the (2, B) result (possibly ``start`` itself)."""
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


def solve_orca_program(
    lines: OrcaLines,
    max_speed: ArrayLike,
    pref_velocity: ArrayLike,
    num_obstacle_lines: int = 0,
) -> OrcaSolution:
    """Pick the new velocities from ORCA lines: ``linearProgram2``, then ``3`` if it fails.

    Args:
        lines: (L, B) line set, obstacle lines first (none yet: agent lines only).
        max_speed: (B,) radius of the admissible-velocity disc, m/s, >= 0.
        pref_velocity: (2, B) preferred velocities (components first), m/s.
        num_obstacle_lines: number of leading obstacle lines in ``lines`` (kept hard by
            ``linearProgram3``); 0 for agent lines only.

    Returns:
        :class:`OrcaSolution` with the (B, 2) velocities (in the lines' dtype) and which
        branch ran.

    Raises:
        ValueError: on inconsistent shapes or a bad ``num_obstacle_lines``.
    """
    size, batch = lines.direction_x.shape
    dtype = lines.direction_x.dtype
    max_speed = np.asarray(max_speed, dtype=dtype)
    pref_velocity = np.array(pref_velocity, dtype=dtype)  # a copy: the result may be it
    if max_speed.shape != (batch,) or pref_velocity.shape != (2, batch):
        raise ValueError(
            f"max_speed must have shape ({batch},) and pref_velocity (2, {batch}) for "
            f"{batch} decisions, got {max_speed.shape} and {pref_velocity.shape}"
        )
    if not 0 <= num_obstacle_lines <= size:
        raise ValueError(
            f"num_obstacle_lines must be in [0, {size}] (the line count), got {num_obstacle_lines}"
        )
    velocity, fail_line, used_lp3 = _solve(
        _stack_lines(lines),
        np.asarray(lines.active),
        max_speed,
        pref_velocity,
        num_obstacle_lines,
    )
    return _solution(velocity, fail_line, used_lp3, size)


def _solution(
    velocity: FloatArray, fail_line: IntArray | None, used_lp3: BoolArray | None, size: int
) -> OrcaSolution:
    """The public :class:`OrcaSolution` of :func:`_solve`'s results for ``size`` lines."""
    batch = velocity.shape[1]
    if used_lp3 is None:
        used_lp3 = np.zeros(batch, dtype=bool)
    return OrcaSolution(
        velocity=velocity.T, lp2_fail_line=_fail_lines(fail_line, size, batch), used_lp3=used_lp3
    )


def _solve(
    lines: FloatArray,
    active: BoolArray,
    max_speed: FloatArray,
    pref_velocity: FloatArray,
    num_obstacle_lines: int,
) -> tuple[FloatArray, IntArray | None, BoolArray | None]:
    """:func:`solve_orca_program` on a (4, L, B) line array, the (B,) ``max_speed`` and the
    (2, B) preferred velocities: ``(velocity, fail_line, used_lp3)`` with the (2, B) new
    velocity (possibly ``pref_velocity`` itself); ``fail_line`` and ``used_lp3`` are None
    when ``linearProgram2`` succeeded everywhere."""
    velocity, fail_line = _linear_program2(lines, max_speed[None], pref_velocity, False)
    if fail_line is None:
        return velocity, None, None
    used_lp3 = fail_line < lines.shape[1]
    # Decisions whose lp2 succeeded have begin line L: lp3 leaves their result alone.
    velocity = _linear_program3(lines, active, num_obstacle_lines, fail_line, max_speed, velocity)
    return velocity, fail_line, used_lp3


# --- the pure function and the policy --------------------------------------------------------


def orca_velocities(
    position: ArrayLike,
    velocity: ArrayLike,
    radius: ArrayLike,
    max_speed: ArrayLike,
    pref_velocity: ArrayLike,
    neighbor_position: ArrayLike,
    neighbor_velocity: ArrayLike,
    neighbor_radius: ArrayLike,
    neighbor_mask: ArrayLike | None = None,
    *,
    time_step: float,
    time_horizon: float,
    neighbor_dist: float,
    max_neighbors: int,
    dtype: type[np.floating] = np.float32,
) -> NDArray[np.float64]:
    """ORCA's new velocity for ``B`` independent decisions (RVO2's computeNewVelocity).

    Args:
        position: (B, 2) agent positions, m.
        velocity: (B, 2) agent current velocities, m/s.
        radius: (B,) agent radii, m.
        max_speed: (B,) agent maximum speeds, m/s.
        pref_velocity: (B, 2) preferred velocities, m/s.
        neighbor_position: (B, N, 2) other agents' positions, m.
        neighbor_velocity: (B, N, 2) other agents' velocities, m/s.
        neighbor_radius: (B, N) other agents' radii, m.
        neighbor_mask: (B, N) bool, true where the other agent exists; None for all.
        time_step: s, simulation step (horizon of the overlap case), > 0.
        time_horizon: s, horizon of the agent velocity obstacles, > 0.
        neighbor_dist: m, neighbour search radius, > 0.
        max_neighbors: maximum number of neighbours considered, >= 0.
        dtype: arithmetic precision; ``np.float32`` (default) repeats RVO2's float32
            operations one for one (RVO2's results), ``np.float64`` runs the same algorithm
            in double (``linearProgram3`` is ill-conditioned near parallel lines, so the two
            can differ by ~1e-3 m/s in dense crowds).

    Returns:
        (B, 2) float64 new velocities, m/s, of norm at most ``max_speed`` up to rounding, as
        RVO2's: its ``linearProgram3`` can exceed it by a few percent in rare dense cases
        (:meth:`ORCAPolicy.act_batch` caps those).

    Raises:
        ValueError: on inconsistent shapes, out-of-range parameters, a value that is not
            finite (a neighbour's only where it exists) or a negative radius or speed.
    """
    position, velocity, pref_velocity = (
        np.asarray(value) for value in (position, velocity, pref_velocity)
    )
    neighbor_position, neighbor_velocity, neighbor_radius = (
        np.asarray(value) for value in (neighbor_position, neighbor_velocity, neighbor_radius)
    )
    if position.ndim != 2 or position.shape[1] != 2:
        raise ValueError(f"position must have shape (B, 2), got {position.shape}")
    batch = position.shape[0]
    if neighbor_position.ndim != 3 or neighbor_position.shape[::2] != (batch, 2):
        raise ValueError(
            f"neighbor_position must have shape ({batch}, N, 2), got {neighbor_position.shape}"
        )
    count = neighbor_position.shape[1]
    shapes = {
        "velocity": (velocity.shape, (batch, 2)),
        "radius": (np.shape(radius), (batch,)),
        "max_speed": (np.shape(max_speed), (batch,)),
        "pref_velocity": (pref_velocity.shape, (batch, 2)),
        "neighbor_velocity": (neighbor_velocity.shape, (batch, count, 2)),
        "neighbor_radius": (neighbor_radius.shape, (batch, count)),
    }
    if neighbor_mask is not None:
        shapes["neighbor_mask"] = (np.shape(neighbor_mask), (batch, count))
    for name, (actual, shape) in shapes.items():
        if actual != shape:
            raise ValueError(f"{name} must have shape {shape}, got {actual}")
    params = _checked_line_parameters(time_step, time_horizon, neighbor_dist, max_neighbors, dtype)
    mask = None if neighbor_mask is None else np.asarray(neighbor_mask, dtype=bool)
    _check_orca_values(
        {"position": position, "velocity": velocity, "radius": radius, "max_speed": max_speed,
         "pref_velocity": pref_velocity},
        {"neighbor_position": neighbor_position, "neighbor_velocity": neighbor_velocity,
         "neighbor_radius": neighbor_radius},
        mask,
    )  # fmt: skip
    mask = None if mask is None else mask.T
    lines, active = _agent_lines(
        np.asarray(position.T, dtype=dtype),
        np.asarray(velocity.T, dtype=dtype),
        np.asarray(radius, dtype=dtype),
        np.asarray(neighbor_position.transpose(2, 1, 0), dtype=dtype),
        np.asarray(neighbor_velocity.transpose(2, 1, 0), dtype=dtype),
        np.asarray(neighbor_radius.T, dtype=dtype),
        mask,
        params,
    )
    new_velocity, _, _ = _solve(
        lines,
        active,
        np.asarray(max_speed, dtype=dtype),
        np.asarray(pref_velocity.T, dtype=dtype),
        num_obstacle_lines=0,
    )
    return new_velocity.T.astype(np.float64)


def _check_orca_values(
    own: dict[str, ArrayLike], neighbors: dict[str, NDArray[np.generic]], mask: BoolArray | None
) -> None:
    """``ValueError`` naming the first argument of :func:`orca_velocities` that is not finite
    (a neighbour's values only where ``mask`` is true) or, for radii and ``max_speed``, < 0."""
    for name, value in (*own.items(), *neighbors.items()):
        array = np.asarray(value)
        if not np.issubdtype(array.dtype, np.number) or np.iscomplexobj(array):
            raise ValueError(f"{name} must hold real numbers, got dtype {array.dtype}")
        if mask is not None and name in neighbors:
            array = array[mask]
        if not np.isfinite(array).all():
            raise ValueError(f"{name} must be finite, got {array[~np.isfinite(array)][0]}")
        if name in ("radius", "max_speed", "neighbor_radius") and (array < 0).any():
            raise ValueError(f"{name} must be >= 0, got {array[array < 0][0]}")


def preferred_velocity(
    position: FloatArray, goal: FloatArray, v_pref: FloatArray, tie_break_angle: float = 0.0
) -> NDArray[np.float64]:
    """CrowdNav's preferred velocity: towards the goal at ``min(v_pref, distance / 1 s)``.

    Computed in float64, as CrowdNav does before handing it to RVO2.

    Args:
        position: (2, B) positions (components first), m.
        goal: (2, B) goals, m.
        v_pref: (B,) preferred speeds, m/s.
        tie_break_angle: rad, counter-clockwise rotation applied to the result.

    Returns:
        (2, B) float64 preferred velocities, m/s; zero at the goal.
    """
    return _preferred_velocity(
        np.asarray(position, dtype=np.float64),
        np.asarray(goal, dtype=np.float64),
        np.asarray(v_pref, dtype=np.float64),
        _rotation(tie_break_angle),
    )


def _preferred_velocity(
    position: FloatArray, goal: FloatArray, v_pref: FloatArray, rotation: FloatArray | None
) -> NDArray[np.float64]:
    """:func:`preferred_velocity` on float64 arrays, with the tie-break rotation matrix
    (None: no rotation)."""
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
    if rotation is not None:
        pref = rotation @ pref
    return pref


@cache
def _rotation(angle: float) -> FloatArray | None:
    """The (2, 2) matrix turning a vector counter-clockwise by ``angle`` rad (None for 0)."""
    if not angle:
        return None
    cos, sin = math.cos(angle), math.sin(angle)
    return np.array([[cos, -sin], [sin, cos]])


def _check_positive(name: str, value: float) -> None:
    """Raise ValueError unless ``value`` is a finite real number > 0."""
    if not _is_real(value) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _is_real(value: object) -> bool:
    """True for int/float (numpy scalars included) but not bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _checked_line_parameters(
    time_step: float,
    time_horizon: float,
    neighbor_dist: float,
    max_neighbors: int,
    dtype: type[np.floating],
) -> _LineParameters:
    """Validate the line builder's parameters and return their :class:`_LineParameters`.

    Raises:
        ValueError: naming the bad parameter.
    """
    _check_positive("time_step", time_step)
    _check_positive("time_horizon", time_horizon)
    _check_positive("neighbor_dist", neighbor_dist)
    if isinstance(max_neighbors, bool) or not isinstance(max_neighbors, (int, np.integer)):
        raise ValueError(f"max_neighbors must be an integer >= 0, got {max_neighbors!r}")
    if max_neighbors < 0:
        raise ValueError(f"max_neighbors must be an integer >= 0, got {max_neighbors!r}")
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be np.float32 or np.float64, got {dtype!r}")
    return _line_parameters(
        dtype, float(time_step), float(time_horizon), float(neighbor_dist), int(max_neighbors)
    )


def _check_line_inputs(
    position: FloatArray,
    velocity: FloatArray,
    radius: FloatArray,
    neighbor_position: FloatArray,
    neighbor_velocity: FloatArray,
    neighbor_radius: FloatArray,
    neighbor_mask: BoolArray | None,
) -> None:
    """Raise ValueError unless the batch-last agent and neighbour shapes agree."""
    if position.ndim != 2 or position.shape[0] != 2:
        raise ValueError(f"position must have shape (2, B), got {position.shape}")
    batch = position.shape[1]
    if neighbor_position.ndim != 3 or neighbor_position.shape[::2] != (2, batch):
        raise ValueError(
            f"neighbor_position must have shape (2, N, {batch}), got {neighbor_position.shape}"
        )
    count = neighbor_position.shape[1]
    expected = {
        "velocity": (velocity, (2, batch)),
        "radius": (radius, (batch,)),
        "neighbor_velocity": (neighbor_velocity, (2, count, batch)),
        "neighbor_radius": (neighbor_radius, (count, batch)),
    }
    if neighbor_mask is not None:
        expected["neighbor_mask"] = (neighbor_mask, (count, batch))
    for name, (array, shape) in expected.items():
        if array.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {array.shape}")


_OBSERVATION_FORM = (
    "rows [px, py, vx, vy, r, gx, gy, v_pref, theta] + [px, py, vx, vy, r] per other agent"
)


class _PolicySetup(NamedTuple):
    """An :class:`ORCAPolicy`'s parameters prepared once for its hot path."""

    lines: _LineParameters
    radius_margin: FloatArray
    """0-d float64 ``RADIUS_MARGIN``, added first (CrowdNav's order)."""
    safety_space: FloatArray | None
    """0-d float64 ``safety_space``, added second; None when 0 (adding 0 changes nothing)."""
    rotation: FloatArray | None
    """Tie-break rotation matrix, None when the angle is 0."""


@dataclass(frozen=True)
class ORCAPolicy:
    """CrowdNav's ORCA policy for one agent (or many), reading SPEC observations.

    Construct with no arguments for CrowdNav's parameters. :meth:`act` maps one observation
    ``[px, py, vx, vy, r, gx, gy, v_pref, theta] + [px, py, vx, vy, r] * k`` (float32; m,
    m/s, rad) to a holonomic velocity ``(vx, vy)`` in m/s; :meth:`act_batch` does the same
    for a (B, 9 + 5k) array in one vectorised solve (``act`` is ``act_batch`` on one row).
    The result equals RVO2's (CrowdNav's ``ORCA.predict``) up to the tie-breaking rotation
    and the speed cap on ``linearProgram3`` results (:meth:`act_batch`); see the module
    docstring.
    """

    neighbor_dist: float = 10.0
    """m; other agents at least this far away are ignored (> 0)."""
    max_neighbors: int = 10
    """At most this many nearest agents are avoided (>= 0)."""
    time_horizon: float = 5.0
    """s; horizon of the agent velocity obstacles (> 0)."""
    time_horizon_obst: float = 5.0
    """s; horizon for static obstacles, kept for obstacle lines (> 0; unused for now)."""
    safety_space: float = 0.0
    """m; added to the agent's and every neighbour's radius, as CrowdNav (>= 0)."""
    time_step: float = 0.25
    """s; the env's dt, horizon of the overlap case (> 0)."""
    tie_break_angle: float = 1e-6
    """rad; fixed counter-clockwise rotation of the preferred velocity that breaks exact
    head-on symmetry (in [0, 1e-3]; 0 disables it)."""

    def __post_init__(self) -> None:
        """Validate the parameters; raise ValueError naming the field and its range."""
        for name, unit in (
            ("neighbor_dist", "m"),
            ("time_horizon", "s"),
            ("time_horizon_obst", "s"),
            ("time_step", "s"),
        ):
            value = getattr(self, name)
            if not _is_real(value) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0 ({unit}), got {value!r}")
        neighbors = self.max_neighbors
        if isinstance(neighbors, bool) or not isinstance(neighbors, (int, np.integer)):
            raise ValueError(f"max_neighbors must be an integer >= 0, got {neighbors!r}")
        if neighbors < 0:
            raise ValueError(f"max_neighbors must be an integer >= 0, got {neighbors!r}")
        space = self.safety_space
        if not _is_real(space) or not math.isfinite(space) or space < 0:
            raise ValueError(f"safety_space must be a finite number >= 0 (m), got {space!r}")
        angle = self.tie_break_angle
        if not _is_real(angle) or not 0 <= angle <= 1e-3:
            raise ValueError(f"tie_break_angle must be in [0, 1e-3] (rad), got {angle!r}")

    @cached_property
    def _setup(self) -> _PolicySetup:
        """The parameters in the form the hot path uses (computed on first use)."""
        return _PolicySetup(
            lines=_checked_line_parameters(
                self.time_step,
                self.time_horizon,
                self.neighbor_dist,
                self.max_neighbors,
                np.float32,
            ),
            radius_margin=np.array(RADIUS_MARGIN),
            safety_space=np.array(float(self.safety_space)) if self.safety_space else None,
            rotation=_rotation(float(self.tie_break_angle)),
        )

    def act(self, observation: ArrayLike) -> NDArray[np.float32]:
        """Velocity for one agent.

        Args:
            observation: (9 + 5k,) the agent's observation in the SPEC layout.

        Returns:
            (2,) float32 velocity ``(vx, vy)``, m/s, of speed at most ``v_pref``.

        Raises:
            ValueError: if the observation is not 1-D of length 9 + 5k, is non-finite, or
                holds a negative radius or ``v_pref``.
        """
        observation = np.asarray(observation)
        if observation.ndim != 1:
            raise ValueError(
                f"observation must be 1-D of length 9 + 5k ({_OBSERVATION_FORM}), got shape "
                f"{observation.shape}"
            )
        return self.act_batch(observation[None, :])[0]

    def act_batch(self, observations: ArrayLike) -> NDArray[np.float32]:
        """Velocities for ``B`` observations at once (agents or hypothetical states).

        Args:
            observations: (B, 9 + 5k) observations in the SPEC layout, all with the same k.

        Returns:
            (B, 2) float32 velocities, m/s, of speed at most ``v_pref`` (up to rounding).
            RVO2's ``linearProgram3`` can return a speed a few percent above the maximum in a
            dense crowd (rarely; pyrvo does the same); such a velocity, more than
            :data:`LP3_SPEED_TOLERANCE` above ``v_pref``, is scaled back to ``v_pref``: the one
            place where the result departs from RVO2's (:meth:`solve` keeps RVO2's).

        Raises:
            ValueError: if the array is not 2-D of width 9 + 5k, is non-finite, or holds a
                negative radius or ``v_pref``.
        """
        velocity, _, used_lp3, _, max_speed = self._solve(observations)
        if used_lp3 is not None:  # only linearProgram3 can leave the max-speed disc
            velocity = _cap_lp3_speed(velocity, max_speed, used_lp3)
        return np.ascontiguousarray(velocity.T)

    def reset(self) -> None:
        """Nothing to reset between episodes: ORCA is a pure function of its observation."""

    def solve(self, observations: ArrayLike) -> OrcaSolution:
        """The full ORCA solution for ``B`` observations, with the branch each one took.

        This is :meth:`act_batch` before the cast to float32; its ``used_lp3`` field tells
        which decisions needed ``linearProgram3`` (the crowd was too dense for ``lp2``).

        Args:
            observations: (B, 9 + 5k) observations in the SPEC layout, all with the same k.

        Returns:
            :class:`OrcaSolution` with float32 (B, 2) velocities in m/s.

        Raises:
            ValueError: as :meth:`act_batch`.
        """
        return _solution(*self._solve(observations)[:4])

    def _solve(
        self, observations: ArrayLike
    ) -> tuple[FloatArray, IntArray | None, BoolArray | None, int, FloatArray]:
        """:meth:`solve` as :func:`_solve` returns it, plus the line count ``L`` and the
        speed limits: the float32 (2, B) velocities, ``lp2_fail_line`` and ``used_lp3`` (None
        when ``linearProgram2`` never failed), ``L``, the (B,) float32 ``v_pref``."""
        columns = _observation_columns(observations)  # (9 + 5k, B) float32
        setup = self._setup
        width, batch = columns.shape
        count = (width - OBSERVATION_OWN_SIZE) // OBSERVATION_OTHER_SIZE
        if not batch:
            return np.zeros((2, 0), dtype=np.float32), None, None, 0, columns[7]
        others = columns[OBSERVATION_OWN_SIZE:].reshape(count, OBSERVATION_OTHER_SIZE, batch)
        others = others.transpose(1, 0, 2)  # (5, k, B): px, py, vx, vy, r of every other
        # CrowdNav works in double precision (the radius margins, the preferred velocity);
        # RVO2 then stores float32.
        wide = columns.astype(np.float64)
        radius_rows = (_OBSERVATION_ROWS.get(width) or _observation_rows(width))[1]
        radii = wide.take(radius_rows, axis=0) + setup.radius_margin
        if setup.safety_space is not None:
            radii = radii + setup.safety_space
        radii = radii.astype(np.float32)  # own radius, then every other agent's
        lines, active = _agent_lines(
            columns[0:2],
            columns[2:4],
            radii[0:1],
            others[0:2],
            others[2:4],
            radii[1:],
            None,
            setup.lines,
        )
        max_speed = columns[7]
        pref = _preferred_velocity(wide[0:2], wide[5:7], wide[7], setup.rotation)
        velocity, fail_line, used_lp3 = _solve(
            lines, active, max_speed, pref.astype(np.float32), num_obstacle_lines=0
        )
        return velocity, fail_line, used_lp3, lines.shape[1], max_speed


LP3_SPEED_TOLERANCE = 1e-5
"""Relative excess over ``v_pref`` beyond which :meth:`ORCAPolicy.act_batch` scales a
``linearProgram3`` velocity back to ``v_pref`` (below it: RVO2's own rounding, kept)."""


def _cap_lp3_speed(velocity: FloatArray, max_speed: FloatArray, used_lp3: BoolArray) -> FloatArray:
    """(2, B) float32 velocities with every ``used_lp3`` one faster than ``max_speed`` (B,) by
    more than :data:`LP3_SPEED_TOLERANCE` scaled down to ``max_speed``."""
    speed = np.hypot(velocity[0], velocity[1])
    over = used_lp3 & (speed > max_speed * np.float32(1 + LP3_SPEED_TOLERANCE))
    if not over.any():
        return velocity
    capped = velocity.copy()
    capped[:, over] *= (max_speed[over] / speed[over]).astype(np.float32)
    return capped


_OBSERVATION_ROWS: dict[int, tuple[FloatArray, IntArray, IntArray]] = {}
_REAL_DTYPES: dict[np.dtype, bool] = {}
_FLOAT32_MAX = np.array(np.finfo(np.float32).max)


def _observation_rows(width: int) -> tuple[FloatArray, IntArray, IntArray]:
    """Row helpers of observations of ``width`` (cached): ``(lower, radius_rows,
    checked_rows)``.

    ``lower`` (width, 1) float32 is each row's smallest admissible value: 0 for the own
    radius, ``v_pref`` and every other agent's radius, ``-float32 max`` elsewhere;
    ``radius_rows`` are the own radius's row then every other agent's; ``checked_rows`` are
    the rows that must be >= 0 (the own radius, ``v_pref``, the others' radii).
    """
    rows = _OBSERVATION_ROWS.get(width)
    if rows is None:
        others = np.arange(OBSERVATION_OWN_SIZE + 4, width, OBSERVATION_OTHER_SIZE)
        checked = np.r_[4, 7, others]
        lower = np.full((width, 1), -_FLOAT32_MAX, dtype=np.float32)
        lower[checked] = 0.0
        rows = (lower, np.r_[4, others], checked)
        _OBSERVATION_ROWS[width] = rows
    return rows


def _observation_columns(observations: ArrayLike) -> NDArray[np.float32]:
    """Validate a (B, 9 + 5k) observation array and return it as (9 + 5k, B) float32.

    Raises:
        ValueError: naming the bad value and the accepted form.
    """
    obs = np.asarray(observations)
    if obs.ndim != 2:
        raise ValueError(
            f"observations must be a 2-D array (B, 9 + 5k) of {_OBSERVATION_FORM}, got shape "
            f"{obs.shape}"
        )
    width = obs.shape[1]
    if width < OBSERVATION_OWN_SIZE or (width - OBSERVATION_OWN_SIZE) % OBSERVATION_OTHER_SIZE:
        raise ValueError(
            f"observations must have width 9 + 5k ({_OBSERVATION_FORM}), got width {width}"
        )
    real = _REAL_DTYPES.get(obs.dtype)
    if real is None:
        real = np.issubdtype(obs.dtype, np.number) and not np.issubdtype(
            obs.dtype, np.complexfloating
        )
        _REAL_DTYPES[obs.dtype] = real
    if not real:
        raise ValueError(f"observations must be real numbers, got dtype {obs.dtype}")
    columns = np.ascontiguousarray(obs.T, dtype=np.float32)
    rows = _OBSERVATION_ROWS.get(width) or _observation_rows(width)
    lower = rows[0]
    # One pass over everything: finite (NaN fails every comparison) and >= 0 where required.
    good = (columns >= lower) & (columns <= _FLOAT32_MAX)
    if np.count_nonzero(good) < good.size:
        _raise_bad_observation(obs, columns)
    return columns


def _raise_bad_observation(obs: NDArray[np.generic], columns: NDArray[np.float32]) -> None:
    """Raise the ValueError that names the first bad value of ``obs`` (as float32 columns)."""
    if not np.isfinite(columns).all():
        column, row = np.argwhere(~np.isfinite(columns))[0]
        raise ValueError(
            f"observations must be finite in float32, got {obs[row, column]} at observation "
            f"{row}, index {column}"
        )
    rows = _observation_rows(obs.shape[1])[2]
    checked = columns[rows]
    index, row = np.argwhere(checked < 0)[0]
    column = int(rows[index])
    name = "v_pref (index 7)" if column == 7 else f"radius (index {column})"
    raise ValueError(
        f"{name} must be >= 0, got {checked[index, row]} at observation {row}; "
        f"observations are {_OBSERVATION_FORM}"
    )
