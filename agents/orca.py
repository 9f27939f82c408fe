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
# mask; vectors are (2, ...) arrays, x first. Stacking the two components lets one numpy call
# do the x and the y operation, which halves the calls on the small batches where call
# overhead, not arithmetic, is the cost. Every stacked operation is the same float operation
# on each component as the unstacked formula quoted next to it, so the results are unchanged.


class _Constants(NamedTuple):
    """0-d arrays of one float dtype: as cheap as array operands in numpy calls, and they
    keep every operation in that dtype (like Python scalars, unlike NumPy scalars)."""

    zero: FloatArray
    half: FloatArray
    one: FloatArray
    minus_one: FloatArray
    epsilon: FloatArray
    minus_epsilon: FloatArray
    inf: FloatArray
    minus_inf: FloatArray
    perp: FloatArray
    """(2, 1, 1) ``[1, -1]``: ``v[::-1] * perp`` is ``(vy, -vx)``, ``v`` turned clockwise."""
    turn: FloatArray
    """(2, 1, 1) ``[-1, 1]``: ``v[::-1] * turn`` is ``(-vy, vx)``, ``v`` turned anticlockwise."""


def _make_constants(dtype: type[np.floating]) -> _Constants:
    """The :class:`_Constants` of ``dtype``."""

    def scalar(value: float) -> FloatArray:
        return np.array(value, dtype=dtype)

    return _Constants(
        zero=scalar(0.0),
        half=scalar(0.5),
        one=scalar(1.0),
        minus_one=scalar(-1.0),
        epsilon=scalar(RVO_EPSILON),
        minus_epsilon=scalar(-RVO_EPSILON),
        inf=scalar(np.inf),
        minus_inf=scalar(-np.inf),
        perp=np.array([1.0, -1.0], dtype=dtype)[:, None, None],
        turn=np.array([-1.0, 1.0], dtype=dtype)[:, None, None],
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
    ``[i, 0] = i``; ``"arange"``: (B,) intp, ``0 .. B - 1``; ``"gather6"``: (6, 1, 1) intp,
    ``[k] = k * size`` (offsets of the six planes of a flattened (6, N, B) array whose planes
    hold ``size = N * B`` values).
    """
    key = (kind, size)
    helper = _INDEX_CACHE.get(key)
    if helper is None:
        if kind == "j_before_i":
            helper = np.tri(size, size, -1, dtype=bool).T[:, :, None].copy()
        elif kind == "line":
            helper = np.arange(size)[:, None]
        elif kind == "arange":
            helper = np.arange(size)
        else:
            helper = (np.arange(6) * size)[:, None, None]
        _INDEX_CACHE[key] = helper
    return helper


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
    reach_sq = np.array(radius * radius, dtype=dist_sq.dtype)
    in_range = dist_sq < reach_sq
    if neighbor_mask is not None:
        in_range &= neighbor_mask
    count = min(max_neighbors, dist_sq.shape[0])
    order, _, selected = _select_neighbors(dist_sq, in_range, count, _CONSTANTS[dist_sq.dtype.type])
    if order is None:
        return np.zeros((count, dist_sq.shape[1]), dtype=np.intp), selected
    return order, selected


def _select_neighbors(
    dist_sq: FloatArray, in_range: BoolArray, count: int, const: _Constants
) -> tuple[IntArray | None, IntArray | None, BoolArray]:
    """The ``count`` nearest in-range candidates of each decision, in distance order.

    Args:
        dist_sq: (N, B) squared distances.
        in_range: (N, B) bool, which candidates are neighbours (in range and existing).
        count: ``min(max_neighbors, N)``.
        const: constants of ``dist_sq``'s dtype.

    Returns:
        ``(order, flat, selected)``: ``order`` (K, B) holds the indices of the ``K = count``
        nearest candidates (ties in input order) and ``flat`` the same as flat indices into
        an (N, B) array (``candidate * B + decision``); both are None when no reordering is
        needed (``N <= 1``: the first ``count`` candidates). ``selected`` (K, B) tells which
        of them are neighbours (these come first).
    """
    candidates, batch = dist_sq.shape
    if candidates <= 1:
        return None, None, in_range[:count]
    everyone = np.count_nonzero(in_range) == in_range.size
    key = dist_sq if everyone else np.where(in_range, dist_sq, const.inf)
    order = np.argsort(key, axis=0, kind="stable")[:count]
    flat = order * batch
    flat += _index_helper("arange", batch)
    # Everyone in range: the first ``count`` slots are all neighbours.
    return order, flat, in_range[:count] if everyone else np.take(in_range, flat)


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
    """:func:`agent_orca_lines` on validated arrays of one dtype.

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
    # Per candidate, in one (8, N, B) array: w (filled in below), relative position p_rel
    # (neighbour minus agent), relative velocity v_rel (agent minus neighbour), squared
    # distance, combined radius.
    state = np.empty((8, candidates, batch), dtype=dtype)
    relative_position = state[2:4]
    np.subtract(neighbor_position, position[:, None], out=relative_position)
    np.subtract(velocity[:, None], neighbor_velocity, out=state[4:6])
    square = relative_position * relative_position
    np.add(square[0], square[1], out=state[6])  # RVO2: dx * dx + dy * dy
    np.add(radius, neighbor_radius, out=state[7])
    in_range = state[6] < params.reach_sq
    if neighbor_mask is not None:
        in_range &= neighbor_mask
    _, flat, selected = _select_neighbors(state[6], in_range, count, const)
    if flat is None:
        state = state[:, :count]
    else:  # gather the chosen neighbours into distance order, all six planes at once
        gathered = np.empty((8, count, batch), dtype=dtype)
        offsets = _index_helper("gather6", candidates * batch)
        np.take(state[2:], flat + offsets, out=gathered[2:], mode="clip")
        state = gathered
    w, relative_position, relative_velocity = state[0:2], state[2:4], state[4:6]
    dist_sq, combined_radius = state[6], state[7]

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
    np.subtract(relative_velocity, inv_horizon * relative_position, out=w)  # v_rel - p_rel / h
    # (w . w, w . p_rel) at once: w times the (2, 2, K, B) view [w, p_rel] of the state.
    products = w * state[0:4].reshape(2, 2, count, batch)
    w_sq, w_dot_p = products[:, 0] + products[:, 1]
    if collisions == collision.size:
        circle = collision
    else:
        circle = (w_dot_p < const.zero) & (w_dot_p * w_dot_p > combined_sq * w_sq)
        if collisions:
            circle |= collision
    circles = np.count_nonzero(circle)

    lines = np.empty((4, count, batch), dtype=dtype)
    direction, point = lines[0:2], lines[2:4]
    if circles < circle.size:
        # Legs: tangents of the velocity-obstacle cone, the left one when det(p, w) > 0.
        if circles:
            leg = np.sqrt(np.maximum(dist_sq - combined_sq, const.zero))
            # 1 / (dist_sq + (dist_sq == 0)): only used where dist_sq > 0
            inv_dist_sq = const.one / np.where(dist_sq == const.zero, const.one, dist_sq)
        else:  # no overlap: dist_sq > combined_sq >= 0, so both guards are no-ops
            leg = np.sqrt(dist_sq - combined_sq)
            inv_dist_sq = const.one / dist_sq
        products = relative_position * w[::-1]
        side = np.where(products[0] - products[1] > const.zero, const.one, const.minus_one)
        # (rpx * leg - side * rpy * r, side * rpx * r + rpy * leg) * inv_dist_sq * side
        # (side is +-1, so multiplying by it in any order is exact).
        across = relative_position[::-1] * combined_radius
        across *= side * const.turn
        across += relative_position * leg
        across *= inv_dist_sq
        np.multiply(across, side, out=direction)
        products = relative_velocity * direction
        v_dot_leg = products[0] + products[1]
        np.subtract(v_dot_leg * direction, relative_velocity, out=point)
    degenerate = None
    if circles:
        # Cut-off circle (also the collision case): the line is perpendicular to w.
        w_len = np.sqrt(w_sq)
        zero_length = w_len == const.zero
        divisor = w_len
        if np.count_nonzero(zero_length):
            degenerate = circle & zero_length
            divisor = np.where(zero_length, const.one, w_len)  # w_len + (w_len == 0)
        unit = w * (const.one / divisor)  # RVO2 divides a vector this way
        scale = combined_radius * inv_horizon - w_len
        target = lines if circles == circle.size else np.empty_like(lines)
        np.multiply(unit[::-1], const.perp, out=target[0:2])  # (uy, -ux)
        np.multiply(scale, unit, out=target[2:4])
        if target is not lines:
            np.copyto(lines, target, where=circle)
    # point = v + 0.5 * (the circle's or the leg's offset)
    np.multiply(const.half, point, out=point)
    np.add(velocity[:, None], point, out=point)

    active = selected if degenerate is None else selected & ~degenerate
    if np.count_nonzero(active) < active.size:
        lines = np.where(active, lines, const.zero)
    return lines, active


# --- the linear programs ---------------------------------------------------------------------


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
    candidate, feasible = _linear_program1(
        _stack_lines(lines), np.asarray(radius), np.asarray(optimum), direction_opt
    )
    return candidate[0], candidate[1], feasible


def _linear_program1(
    lines: FloatArray,
    radius: FloatArray,
    optimum: FloatArray,
    direction_opt: bool,
    radius_sq: FloatArray | None = None,
) -> tuple[FloatArray, BoolArray]:
    """:func:`linear_program1` on a (4, L, B) line array.

    Returns:
        ``(candidate, feasible)``: (2, L, B) candidate results and (L, B) feasibility.
    """
    const = _CONSTANTS[lines.dtype.type]
    size = lines.shape[1]
    direction, point = lines[0:2], lines[2:4]
    # [p . d, p . p]: (px * dx + py * dy, px * px + py * py)
    products = point * lines.reshape(2, 2, *lines.shape[1:])
    dot, point_sq = products[:, 0] + products[:, 1]
    if radius_sq is None:
        radius_sq = radius * radius
    discriminant = dot * dot + radius_sq - point_sq
    feasible = discriminant >= const.zero
    root = np.sqrt(np.maximum(discriminant, const.zero))
    minus_dot = -dot
    t_left = minus_dot - root
    t_right = minus_dot + root
    if size > 1:
        # Pair grid [j, i, b]: how line j bounds line i (only j < i counts).
        before = _index_helper("j_before_i", size)
        swapped_j = lines[1::-1, :, None]  # (dy_j, dx_j)
        # (dx_i * dy_j, dy_i * dx_j) and (dy_j * (px_i - px_j), dx_j * (py_i - py_j))
        products = direction[:, None] * swapped_j
        denominator = products[0] - products[1]
        products = swapped_j * (point[:, None] - point[:, :, None])
        numerator = products[1] - products[0]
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
    infeasible). Every ``linearProgram1`` is solved up front (:func:`linear_program1`, at the
    first violation: none is needed while the optimum satisfies every line), so the walk
    itself is a loop over the lines of a few vectorised operations on ``(B,)`` arrays.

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
    result, fail_line = _linear_program2(
        _stack_lines(lines), np.asarray(radius), np.asarray(optimum), direction_opt
    )
    return np.array(result), fail_line  # never a view of ``optimum``


def _linear_program2(
    lines: FloatArray, radius: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, IntArray]:
    """:func:`linear_program2` on a (4, L, B) line array (the result may be ``optimum``)."""
    const = _CONSTANTS[lines.dtype.type]
    size, batch = lines.shape[1:]
    radius_sq = None
    if direction_opt:
        result = optimum * radius
    else:
        square = optimum * optimum
        norm_sq = square[0] + square[1]
        radius_sq = radius * radius
        outside = norm_sq > radius_sq
        result = optimum
        if np.count_nonzero(outside):  # the optimum scaled back onto the disc
            inv_norm = const.one / np.sqrt(np.where(outside, norm_sq, const.one))
            result = np.where(outside, (optimum * inv_norm) * radius, optimum)
    fail_line = np.empty(batch, dtype=np.intp)
    fail_line.fill(size)
    if size == 0:
        return result, fail_line
    swapped, point = lines[1::-1], lines[2:4]  # (dy, dx) and (px, py)
    candidate = feasible = running = None
    for i in range(size):
        # det(d_i, p_i - result) > 0: dx * (py - ry) - dy * (px - rx)
        products = swapped[:, i] * (point[:, i] - result)
        violated = products[1] - products[0] > const.zero
        if running is not None:
            violated &= running
        if not np.count_nonzero(violated):
            continue
        if candidate is None:
            candidate, feasible = _linear_program1(lines, radius, optimum, direction_opt, radius_sq)
        take = violated & feasible[i]
        result = np.where(take, candidate[:, i], result)
        stop = violated ^ take  # violated but infeasible: RVO2 returns i, result unchanged
        if np.count_nonzero(stop):
            fail_line[stop] = i
            running = ~stop if running is None else running ^ stop
            if not np.count_nonzero(running):
                break
    return result, fail_line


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
    """:func:`linear_program3` on a (4, L, B) line array and its (L, B) active mask."""
    const = _CONSTANTS[lines.dtype.type]
    size, batch = active.shape
    pending = active & (_index_helper("line", size) >= begin_line)
    base, column = np.nonzero(pending)
    direction_i = lines[0:2, base, column]  # (2, P): line i of every pending pair
    pair_radius = radius[column]
    # Projected lines come from lines j < i (so j <= L - 2), plus every obstacle line.
    width = max(size - 1, num_obstacle_lines)
    if width == 0:
        # Nothing to project: the furthest point of the disc into line i's side.
        candidate, ok_pairs = direction_i[::-1] * const.turn[:, 0] * pair_radius, True
    else:
        point_i = lines[2:4, base, column]
        lines_j = lines[:, :width, column]  # (4, W, P)
        direction_j, point_j = lines_j[0:2], lines_j[2:4]
        swapped_j = lines_j[1::-1]  # (dy_j, dx_j)
        direction_i, point_i = direction_i[:, None], point_i[:, None]
        products = direction_i * swapped_j  # det(d_i, d_j) = dx_i * dy_j - dy_i * dx_j
        determinant = products[0] - products[1]
        parallel = np.abs(determinant) <= const.epsilon
        products = direction_i * direction_j
        same_direction = parallel & (products[0] + products[1] > const.zero)
        # (dx_j * (py_i - py_j) - dy_j * (px_i - px_j)) / det
        products = swapped_j * (point_i - point_j)
        along = (products[1] - products[0]) / (determinant + parallel)
        projected = np.empty_like(lines_j)
        np.add(point_i, along * direction_i, out=projected[2:4])
        np.copyto(projected[2:4], const.half * (point_i + point_j), where=parallel)
        difference = direction_j - direction_i
        square = difference * difference
        norm = np.sqrt(square[0] + square[1])
        inv_norm = const.one / np.where(norm > const.zero, norm, const.one)
        np.multiply(difference, inv_norm, out=projected[0:2])
        line_j = _index_helper("line", width)
        proj_active = active[:width, column] & (line_j < base) & ~same_direction
        if num_obstacle_lines:
            obstacle = line_j < num_obstacle_lines
            np.copyto(projected, lines_j, where=obstacle)
            proj_active = np.where(obstacle, active[:width, column], proj_active)
        projected = np.where(proj_active, projected, const.zero)
        optimum = direction_i[::-1, 0] * const.turn[:, 0]  # (-dy_i, dx_i)
        candidate, fail = _linear_program2(projected, pair_radius, optimum, True)
        ok_pairs = fail == width
    ok = np.zeros((size, batch), dtype=bool)
    ok[base, column] = ok_pairs
    candidates = np.zeros((2, size, batch), dtype=lines.dtype)
    candidates[:, base, column] = candidate

    swapped, point = lines[1::-1], lines[2:4]
    result = start
    distance = np.zeros(batch, dtype=lines.dtype)
    for i in range(int(begin_line.min()), size):
        products = swapped[:, i] * (point[:, i] - result)
        # The worst violation can be negative, so skipped lines need the pending mask here.
        worse = (products[1] - products[0] > distance) & pending[i]
        if not np.count_nonzero(worse):
            continue
        take = worse & ok[i]
        result = np.where(take, candidates[:, i], result)
        products = swapped[:, i] * (point[:, i] - result)
        distance = np.where(worse, products[1] - products[0], distance)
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
        _stack_lines(lines), np.asarray(lines.active), max_speed, pref_velocity, num_obstacle_lines
    )
    return OrcaSolution(velocity=velocity.T, lp2_fail_line=fail_line, used_lp3=used_lp3)


def _solve(
    lines: FloatArray,
    active: BoolArray,
    max_speed: FloatArray,
    pref_velocity: FloatArray,
    num_obstacle_lines: int,
) -> tuple[FloatArray, IntArray, BoolArray]:
    """:func:`solve_orca_program` on a (4, L, B) line array: ``(velocity (2, B), fail_line,
    used_lp3)``; ``velocity`` may be ``pref_velocity`` itself."""
    velocity, fail_line = _linear_program2(lines, max_speed, pref_velocity, direction_opt=False)
    used_lp3 = fail_line < lines.shape[1]
    if np.count_nonzero(used_lp3):
        # Decisions whose lp2 succeeded have begin line L: lp3 leaves their result alone.
        velocity = _linear_program3(
            lines, active, num_obstacle_lines, fail_line, max_speed, velocity
        )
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
        (B, 2) float64 new velocities, m/s, of norm at most ``max_speed`` (up to rounding).

    Raises:
        ValueError: on inconsistent shapes or out-of-range parameters.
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
    mask = None if neighbor_mask is None else np.asarray(neighbor_mask, dtype=bool).T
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
    The result equals RVO2's (CrowdNav's ``ORCA.predict``) up to the tie-breaking rotation;
    see the module docstring.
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
            (B, 2) float32 velocities, m/s.

        Raises:
            ValueError: if the array is not 2-D of width 9 + 5k, is non-finite, or holds a
                negative radius or ``v_pref``.
        """
        velocity, _, _ = self._solve(observations)
        return np.ascontiguousarray(velocity.T)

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
        velocity, fail_line, used_lp3 = self._solve(observations)
        return OrcaSolution(velocity=velocity.T, lp2_fail_line=fail_line, used_lp3=used_lp3)

    def _solve(self, observations: ArrayLike) -> tuple[FloatArray, IntArray, BoolArray]:
        """:meth:`solve` as ``(velocity (2, B) float32, lp2_fail_line, used_lp3)``."""
        columns, checked = _observation_columns(observations)  # (9 + 5k, B) float32
        setup = self._setup
        count = (columns.shape[0] - OBSERVATION_OWN_SIZE) // OBSERVATION_OTHER_SIZE
        batch = columns.shape[1]
        if not batch:
            return (
                np.zeros((2, 0), dtype=np.float32),
                np.zeros(0, dtype=np.intp),
                np.zeros(0, dtype=bool),
            )
        others = columns[OBSERVATION_OWN_SIZE:].reshape(count, OBSERVATION_OTHER_SIZE, batch)
        # CrowdNav adds the margins in double precision; RVO2 then stores float32. ``checked``
        # holds the own radius, v_pref (unused here) and every other agent's radius.
        radii = checked.astype(np.float64)
        radii += setup.radius_margin
        if setup.safety_space is not None:
            radii += setup.safety_space
        radii = radii.astype(np.float32)
        max_speed = columns[7]
        lines, active = _agent_lines(
            columns[0:2],
            columns[2:4],
            radii[0],
            others[:, 0:2].transpose(1, 0, 2),
            others[:, 2:4].transpose(1, 0, 2),
            radii[2:],
            None,
            setup.lines,
        )
        own = columns[:8].astype(np.float64)  # CrowdNav works in double precision
        pref = _preferred_velocity(own[0:2], own[5:7], own[7], setup.rotation)
        return _solve(lines, active, max_speed, pref.astype(np.float32), num_obstacle_lines=0)


_CHECKED_ROWS: dict[int, IntArray] = {}
_REAL_DTYPES: dict[np.dtype, bool] = {}


def _observation_columns(observations: ArrayLike) -> tuple[NDArray[np.float32], FloatArray]:
    """Validate a (B, 9 + 5k) observation array and return it as (9 + 5k, B) float32.

    Returns:
        ``(columns, checked)``: the (9 + 5k, B) float32 columns and the (2 + k, B) rows of
        them that must be >= 0: the own radius, ``v_pref``, then every other agent's radius.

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
    rows = _CHECKED_ROWS.get(width)
    if rows is None:  # own radius and v_pref, then every other agent's radius
        rows = np.r_[4, 7, OBSERVATION_OWN_SIZE + 4 : width : OBSERVATION_OTHER_SIZE]
        _CHECKED_ROWS[width] = rows
    checked = columns.take(rows, axis=0)
    if not obs.shape[0]:
        return columns, checked
    if not np.isfinite(columns).all():
        column, row = np.argwhere(~np.isfinite(columns))[0]
        raise ValueError(
            f"observations must be finite in float32, got {obs[row, column]} at observation "
            f"{row}, index {column}"
        )
    if checked.min() < 0:
        index, row = np.argwhere(checked < 0)[0]
        column = int(rows[index])
        name = "v_pref (index 7)" if column == 7 else f"radius (index {column})"
        raise ValueError(
            f"{name} must be >= 0, got {checked[index, row]} at observation {row}; "
            f"observations are {_OBSERVATION_FORM}"
        )
    return columns, checked
