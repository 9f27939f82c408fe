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


_INDEX_CACHE: dict[tuple[str, int], NDArray[np.generic]] = {}


def _index_helper(kind: str, size: int) -> NDArray[np.generic]:
    """Cached index grids for ``size`` lines, shaped to broadcast against ``(..., B)``.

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
    key = np.where(in_range, dist_sq, np.inf)
    order = np.argsort(key, axis=0, kind="stable")[:count]
    return order, in_range[order, np.arange(dist_sq.shape[1])]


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
    _check_positive("time_step", time_step)
    _check_positive("time_horizon", time_horizon)
    _check_positive("neighbor_dist", neighbor_dist)
    if isinstance(max_neighbors, bool) or not isinstance(max_neighbors, (int, np.integer)):
        raise ValueError(f"max_neighbors must be an integer >= 0, got {max_neighbors!r}")
    if max_neighbors < 0:
        raise ValueError(f"max_neighbors must be an integer >= 0, got {max_neighbors!r}")
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be np.float32 or np.float64, got {dtype!r}")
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
    px, py, vx, vy = position[0], position[1], velocity[0], velocity[1]
    nvx, nvy = neighbor_velocity[0], neighbor_velocity[1]
    rpx, rpy = neighbor_position[0] - px, neighbor_position[1] - py
    dist_sq = rpx * rpx + rpy * rpy
    order, selected = select_neighbors(
        dist_sq, neighbor_mask, neighbor_dist=neighbor_dist, max_neighbors=max_neighbors
    )
    count, batch = order.shape
    if neighbor_position.shape[1] > 1:
        # Gather the chosen neighbours into distance order.
        columns = np.arange(batch)
        rpx, rpy = rpx[order, columns], rpy[order, columns]
        dist_sq = dist_sq[order, columns]
        nvx, nvy = nvx[order, columns], nvy[order, columns]
        neighbor_radius = neighbor_radius[order, columns]
    else:
        rpx, rpy, dist_sq = rpx[:count], rpy[:count], dist_sq[:count]
        nvx, nvy, neighbor_radius = nvx[:count], nvy[:count], neighbor_radius[:count]

    # Each expression keeps RVO2's operation order (bit-identical results in float32).
    rvx, rvy = vx - nvx, vy - nvy
    combined_radius = radius + neighbor_radius
    combined_sq = combined_radius * combined_radius
    collision = dist_sq <= combined_sq
    # Cut-off centre at p_rel / horizon; the horizon is time_step when already overlapping.
    one = dtype(1.0)
    inv_horizon = np.full_like(dist_sq, one / dtype(time_horizon))
    inv_horizon[collision] = one / dtype(time_step)
    wx = rvx - inv_horizon * rpx
    wy = rvy - inv_horizon * rpy
    w_sq = wx * wx + wy * wy
    w_dot_p = wx * rpx + wy * rpy
    circle = collision | ((w_dot_p < 0.0) & (w_dot_p * w_dot_p > combined_sq * w_sq))

    # Cut-off circle (also the collision case): the line is perpendicular to w.
    w_len = np.sqrt(w_sq)
    degenerate = circle & (w_len == 0.0)
    inv_len = 1.0 / (w_len + (w_len == 0.0))  # RVO2 divides a vector this way
    ux, uy = wx * inv_len, wy * inv_len
    circle_scale = combined_radius * inv_horizon - w_len

    # Legs: tangents of the velocity-obstacle cone, the left one when det(p, w) > 0.
    leg = np.sqrt(np.maximum(dist_sq - combined_sq, 0.0))
    inv_dist_sq = 1.0 / (dist_sq + (dist_sq == 0.0))  # only used where dist_sq > 0
    side = (rpx * wy - rpy * wx > 0.0).astype(dtype) * 2.0 - 1.0  # +1: left leg
    leg_x = (rpx * leg - side * rpy * combined_radius) * inv_dist_sq * side
    leg_y = (side * rpx * combined_radius + rpy * leg) * inv_dist_sq * side
    v_dot_leg = rvx * leg_x + rvy * leg_y

    active = selected & ~degenerate
    direction_x = np.where(circle, uy, leg_x)
    direction_y = np.where(circle, -ux, leg_y)
    point_x = vx + 0.5 * np.where(circle, circle_scale * ux, v_dot_leg * leg_x - rvx)
    point_y = vy + 0.5 * np.where(circle, circle_scale * uy, v_dot_leg * leg_y - rvy)
    return OrcaLines(
        direction_x=np.where(active, direction_x, 0.0),
        direction_y=np.where(active, direction_y, 0.0),
        point_x=np.where(active, point_x, 0.0),
        point_y=np.where(active, point_y, 0.0),
        active=active,
    )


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
    dx, dy, px, py, _ = lines
    size = dx.shape[0]
    dot = px * dx + py * dy
    discriminant = dot * dot + radius * radius - (px * px + py * py)
    feasible = discriminant >= 0.0
    root = np.sqrt(np.maximum(discriminant, 0.0))
    t_left = -dot - root
    t_right = -dot + root
    if size > 1:
        # Pair grid [j, i, b]: how line j bounds line i (only j < i counts).
        dxi, dyi, pxi, pyi = dx[None], dy[None], px[None], py[None]
        dxj, dyj, pxj, pyj = dx[:, None], dy[:, None], px[:, None], py[:, None]
        before = _index_helper("j_before_i", size)
        denominator = dxi * dyj - dyi * dxj
        numerator = dxj * (pyi - pyj) - dyj * (pxi - pxj)
        parallel = np.abs(denominator) <= RVO_EPSILON
        # A parallel line j with the feasible side away from line i empties line i.
        feasible &= ~(parallel & (numerator < 0.0) & before).any(axis=0)
        t = numerator / (denominator + parallel)  # + 1 where parallel: discarded anyway
        right = (denominator > RVO_EPSILON) & before
        left = (denominator < -RVO_EPSILON) & before
        t_right = np.minimum(t_right, np.where(right, t, np.inf).min(axis=0))
        t_left = np.maximum(t_left, np.where(left, t, -np.inf).max(axis=0))
        feasible &= t_left <= t_right
    ox, oy = optimum
    if direction_opt:
        t_best = np.where(ox * dx + oy * dy > 0.0, t_right, t_left)
    else:
        t_best = np.minimum(np.maximum(dx * (ox - px) + dy * (oy - py), t_left), t_right)
    return px + t_best * dx, py + t_best * dy, feasible


def linear_program2(
    lines: OrcaLines, radius: FloatArray, optimum: FloatArray, direction_opt: bool
) -> tuple[FloatArray, IntArray]:
    """RVO2's ``linearProgram2``: the optimum inside the disc and all half-planes.

    RVO2 walks the lines in order and, whenever the running result violates line ``i``,
    replaces it by ``linearProgram1`` on line ``i`` (stopping with failure if that is
    infeasible). Every ``linearProgram1`` is solved up front (:func:`linear_program1`), so the
    walk itself is a loop over the lines of a few vectorised operations on ``(B,)`` arrays.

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
    ox, oy = optimum
    if direction_opt:
        start_x, start_y = ox * radius, oy * radius
    else:
        norm_sq = ox * ox + oy * oy
        outside = norm_sq > radius * radius
        inv_norm = 1.0 / np.sqrt(np.where(outside, norm_sq, 1.0))
        start_x = np.where(outside, (ox * inv_norm) * radius, ox)
        start_y = np.where(outside, (oy * inv_norm) * radius, oy)
    if size == 0:
        return np.stack((start_x, start_y)), np.zeros(batch, dtype=np.intp)
    cand_x, cand_y, feasible = linear_program1(lines, radius, optimum, direction_opt)
    dx, dy, px, py, _ = lines
    res_x, res_y = start_x, start_y
    fail_line = np.full(batch, size, dtype=np.intp)
    running = np.ones(batch, dtype=bool)
    for i in range(size):
        violated = (dx[i] * (py[i] - res_y) - dy[i] * (px[i] - res_x) > 0.0) & running
        take = violated & feasible[i]
        res_x = np.where(take, cand_x[i], res_x)
        res_y = np.where(take, cand_y[i], res_y)
        stop = violated ^ take  # violated but infeasible: RVO2 returns i, result unchanged
        fail_line = np.where(stop, i, fail_line)
        running ^= stop
    return np.stack((res_x, res_y)), fail_line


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
    dx, dy, px, py, active = lines
    size, batch = dx.shape
    base, column = np.nonzero(active & (_index_helper("line", size) >= begin_line))
    dxi, dyi = dx[base, column], dy[base, column]
    # Projected lines come from lines j < i (so j <= L - 2), plus every obstacle line.
    width = max(size - 1, num_obstacle_lines)
    if width == 0:
        # Nothing to project: the furthest point of the disc into line i's side.
        candidate, ok_pairs = np.stack((-dyi * radius[column], dxi * radius[column])), True
    else:
        pxi, pyi = px[base, column], py[base, column]
        dxj, dyj = dx[:width, column], dy[:width, column]
        pxj, pyj = px[:width, column], py[:width, column]
        determinant = dxi * dyj - dyi * dxj  # det(d_i, d_j), grid [j, pair]
        parallel = np.abs(determinant) <= RVO_EPSILON
        same_direction = parallel & (dxi * dxj + dyi * dyj > 0.0)
        along = (dxj * (pyi - pyj) - dyj * (pxi - pxj)) / (determinant + parallel)
        proj_px = np.where(parallel, 0.5 * (pxi + pxj), pxi + along * dxi)
        proj_py = np.where(parallel, 0.5 * (pyi + pyj), pyi + along * dyi)
        diff_x, diff_y = dxj - dxi, dyj - dyi
        norm = np.sqrt(diff_x * diff_x + diff_y * diff_y)
        inv_norm = 1.0 / np.where(norm > 0.0, norm, 1.0)
        proj_dx, proj_dy = diff_x * inv_norm, diff_y * inv_norm
        line_j = _index_helper("line", width)
        proj_active = active[:width, column] & (line_j < base) & ~same_direction
        if num_obstacle_lines:
            obstacle = line_j < num_obstacle_lines
            proj_px = np.where(obstacle, pxj, proj_px)
            proj_py = np.where(obstacle, pyj, proj_py)
            proj_dx = np.where(obstacle, dxj, proj_dx)
            proj_dy = np.where(obstacle, dyj, proj_dy)
            proj_active = np.where(obstacle, active[:width, column], proj_active)
        projected = OrcaLines(
            direction_x=np.where(proj_active, proj_dx, 0.0),
            direction_y=np.where(proj_active, proj_dy, 0.0),
            point_x=np.where(proj_active, proj_px, 0.0),
            point_y=np.where(proj_active, proj_py, 0.0),
            active=proj_active,
        )
        optimum = np.stack((-dyi, dxi))
        candidate, fail = linear_program2(projected, radius[column], optimum, True)
        ok_pairs = fail == width
    ok = np.zeros((size, batch), dtype=bool)
    ok[base, column] = ok_pairs
    cand_x = np.zeros((size, batch), dtype=dx.dtype)
    cand_y = np.zeros((size, batch), dtype=dx.dtype)
    cand_x[base, column] = candidate[0]
    cand_y[base, column] = candidate[1]

    res_x, res_y = start
    distance = np.zeros(batch, dtype=dx.dtype)
    for i in range(int(begin_line.min()), size):
        violation = dx[i] * (py[i] - res_y) - dy[i] * (px[i] - res_x)
        # The worst violation can be negative, so skipped lines need the active mask here.
        worse = (violation > distance) & active[i] & (begin_line <= i)
        take = worse & ok[i]
        res_x = np.where(take, cand_x[i], res_x)
        res_y = np.where(take, cand_y[i], res_y)
        new_violation = dx[i] * (py[i] - res_y) - dy[i] * (px[i] - res_x)
        distance = np.where(worse, new_violation, distance)
    return np.stack((res_x, res_y))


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
    pref_velocity = np.asarray(pref_velocity, dtype=dtype)
    if max_speed.shape != (batch,) or pref_velocity.shape != (2, batch):
        raise ValueError(
            f"max_speed must have shape ({batch},) and pref_velocity (2, {batch}) for "
            f"{batch} decisions, got {max_speed.shape} and {pref_velocity.shape}"
        )
    if not 0 <= num_obstacle_lines <= size:
        raise ValueError(
            f"num_obstacle_lines must be in [0, {size}] (the line count), got {num_obstacle_lines}"
        )
    velocity, fail_line = linear_program2(lines, max_speed, pref_velocity, direction_opt=False)
    used_lp3 = fail_line < size
    if np.count_nonzero(used_lp3):
        # Decisions whose lp2 succeeded have begin line L: lp3 leaves their result alone.
        velocity = linear_program3(lines, num_obstacle_lines, fail_line, max_speed, velocity)
    return OrcaSolution(velocity=velocity.T, lp2_fail_line=fail_line, used_lp3=used_lp3)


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
    mask = None if neighbor_mask is None else np.asarray(neighbor_mask).T
    lines = agent_orca_lines(
        position.T,
        velocity.T,
        radius,
        neighbor_position.transpose(2, 1, 0),
        neighbor_velocity.transpose(2, 1, 0),
        neighbor_radius.T,
        mask,
        time_step=time_step,
        time_horizon=time_horizon,
        neighbor_dist=neighbor_dist,
        max_neighbors=max_neighbors,
        dtype=dtype,
    )
    solution = solve_orca_program(lines, max_speed, pref_velocity.T)
    return solution.velocity.astype(np.float64)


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
    to_goal = np.asarray(goal, dtype=np.float64) - np.asarray(position, dtype=np.float64)
    square = to_goal * to_goal
    distance = np.sqrt(square[0] + square[1])
    v_pref = np.asarray(v_pref, dtype=np.float64)
    slow = distance > v_pref  # CrowdNav: unit speed beyond 1 m, distance / 1 s inside
    scale = np.where(slow, v_pref / np.where(slow, distance, 1.0), 1.0)
    pref = to_goal * scale
    if tie_break_angle:
        cos, sin = math.cos(tie_break_angle), math.sin(tie_break_angle)
        pref = np.array([[cos, -sin], [sin, cos]]) @ pref
    return pref


def _check_positive(name: str, value: float) -> None:
    """Raise ValueError unless ``value`` is a finite real number > 0."""
    if not _is_real(value) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _is_real(value: object) -> bool:
    """True for int/float (numpy scalars included) but not bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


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
        velocity = self.solve(observations).velocity
        return np.ascontiguousarray(velocity, dtype=np.float32)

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
        columns = _observation_columns(observations)  # (9 + 5k, B) float32
        count = (columns.shape[0] - OBSERVATION_OWN_SIZE) // OBSERVATION_OTHER_SIZE
        others = columns[OBSERVATION_OWN_SIZE:].reshape(
            count, OBSERVATION_OTHER_SIZE, columns.shape[1]
        )
        # CrowdNav adds the margins in double precision; RVO2 then stores float32.
        radius = (columns[4].astype(np.float64) + RADIUS_MARGIN + self.safety_space).astype(
            np.float32
        )
        neighbor_radius = (
            others[:, 4].astype(np.float64) + RADIUS_MARGIN + self.safety_space
        ).astype(np.float32)
        lines = agent_orca_lines(
            columns[0:2],
            columns[2:4],
            radius,
            others[:, 0:2].transpose(1, 0, 2),
            others[:, 2:4].transpose(1, 0, 2),
            neighbor_radius,
            time_step=self.time_step,
            time_horizon=self.time_horizon,
            neighbor_dist=self.neighbor_dist,
            max_neighbors=self.max_neighbors,
        )
        pref = preferred_velocity(columns[0:2], columns[5:7], columns[7], self.tie_break_angle)
        return solve_orca_program(lines, columns[7], pref)


_CHECKED_COLUMNS: dict[int, IntArray] = {}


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
    if not np.issubdtype(obs.dtype, np.number) or np.issubdtype(obs.dtype, np.complexfloating):
        raise ValueError(f"observations must be real numbers, got dtype {obs.dtype}")
    columns = np.ascontiguousarray(obs.T, dtype=np.float32)
    if not obs.shape[0]:
        return columns
    if not np.isfinite(columns).all():
        column, row = np.argwhere(~np.isfinite(columns))[0]
        raise ValueError(
            f"observations must be finite in float32, got {obs[row, column]} at observation "
            f"{row}, index {column}"
        )
    checked = _CHECKED_COLUMNS.get(width)
    if checked is None:  # own radius and v_pref, then every other agent's radius
        checked = np.r_[4, 7, OBSERVATION_OWN_SIZE + 4 : width : OBSERVATION_OTHER_SIZE]
        _CHECKED_COLUMNS[width] = checked
    values = columns[checked]
    if values.min() < 0:
        index, row = np.argwhere(values < 0)[0]
        column = int(checked[index])
        name = "v_pref (index 7)" if column == 7 else f"radius (index {column})"
        raise ValueError(
            f"{name} must be >= 0, got {values[index, row]} at observation {row}; "
            f"observations are {_OBSERVATION_FORM}"
        )
    return columns
