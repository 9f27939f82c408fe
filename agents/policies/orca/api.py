"""ORCA's checked public functions: one per step of RVO2's ``computeNewVelocity``.

:func:`orca_velocities` is the whole computation for ``B`` decisions in the usual
batch-first layout (positions (B, 2), neighbours (B, N, 2)); the building blocks take the
solver's batch-last layout (``(2, B)`` vectors, ``(L, B)`` lines, ``(N, B)`` neighbours):
:func:`select_neighbors`, :func:`agent_orca_lines` (the :class:`OrcaLines`),
:func:`linear_program1`, :func:`linear_program2`, :func:`linear_program3` and
:func:`solve_orca_program` (an :class:`OrcaSolution`), and :func:`preferred_velocity`
(CrowdNav's). Each converts its arguments, checks what it documents under ``Raises``, and
calls its kernel in :mod:`crowdnav_pz.agents.policies.orca.solver`. Units: m, m/s, s.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from crowdnav_pz.agents.policies.orca.solver import (
    BoolArray,
    FloatArray,
    IntArray,
    _agent_lines,
    _line_parameters,
    _linear_program1,
    _linear_program2,
    _linear_program3,
    _LineParameters,
    _preferred_velocity,
    _rotation,
    _solve,
    _sort_neighbors,
)
from crowdnav_pz.numbers import INTEGERS, REALS, check_int, finite_float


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


def _stack_lines(lines: OrcaLines) -> FloatArray:
    """The (4, L, B) ``[dx, dy, px, py]`` array of a public :class:`OrcaLines`."""
    return np.stack(lines[:4])


def _as_orca_lines(lines: FloatArray, active: BoolArray) -> OrcaLines:
    """A public :class:`OrcaLines` viewing a (4, L, B) line array."""
    return OrcaLines(lines[0], lines[1], lines[2], lines[3], active)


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
        time_step: s, horizon of the collision (overlap) case, in :data:`TIME_RANGE`.
        time_horizon: s, horizon of the velocity obstacles, in :data:`TIME_RANGE`.
        neighbor_dist: m, neighbour search radius, > 0 and <= :data:`MAX_NEIGHBOR_DIST`.
        max_neighbors: at most this many lines per decision, 0 .. :data:`MAX_NEIGHBORS`.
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
    as one block (see :func:`~crowdnav_pz.agents.policies.orca.solver._lookahead`); on the lines it
    jumps over it would change nothing.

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
    """The public :class:`OrcaSolution` of the results of
    :func:`~crowdnav_pz.agents.policies.orca.solver._solve` for ``size`` lines."""
    batch = velocity.shape[1]
    if used_lp3 is None:
        used_lp3 = np.zeros(batch, dtype=bool)
    return OrcaSolution(
        velocity=velocity.T, lp2_fail_line=_fail_lines(fail_line, size, batch), used_lp3=used_lp3
    )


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
        time_step: s, simulation step (horizon of the overlap case), in :data:`TIME_RANGE`.
        time_horizon: s, horizon of the agent velocity obstacles, in :data:`TIME_RANGE`.
        neighbor_dist: m, neighbour search radius, > 0 and <= :data:`MAX_NEIGHBOR_DIST`.
        max_neighbors: maximum number of neighbours considered, 0 .. :data:`MAX_NEIGHBORS`.
        dtype: arithmetic precision; ``np.float32`` (default) repeats RVO2's float32
            operations one for one (RVO2's results), ``np.float64`` runs the same algorithm
            in double (``linearProgram3`` is ill-conditioned near parallel lines, so the two
            can differ by ~1e-3 m/s in dense crowds).

    Returns:
        (B, 2) float64 new velocities, m/s, of norm at most ``max_speed`` up to rounding, as
        RVO2's: its ``linearProgram3`` can exceed it by a few percent in rare dense cases
        (:meth:`~crowdnav_pz.agents.policies.orca.policy.ORCAPolicy.act_batch` caps those).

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


MAX_NEIGHBORS = 10_000
"""Most neighbours an ORCA decision may avoid (``max_neighbors``); a world holds at most 1000
humans (:data:`crowdnav_pz.config.MAX_HUMANS`). The compiled loop keeps the same bound."""
MAX_NEIGHBOR_DIST = 1e6
"""Largest ``neighbor_dist`` accepted (m): 100 times the largest world
(:data:`crowdnav_pz.config.MAX_LENGTH`), and its square stays far inside float32."""
TIME_RANGE = (1e-6, 1e6)
"""Accepted range of ``time_step``, ``time_horizon`` and ``time_horizon_obst`` (s): their float32
inverses (RVO2 divides by them) stay finite and the velocity obstacles far from overflow."""
MAX_SAFETY_SPACE = 1e4
"""Largest ``safety_space`` accepted (m), the largest world length."""


def check_orca_number(
    name: str, value: object, low: float, high: float, unit: str, *, above: bool = False
) -> float:
    """``value`` as a float if it is a finite real number (never a bool) in ``[low, high]``
    (``(low, high]`` when ``above``), else a ``ValueError`` naming ``name``, the value and the
    accepted range in ``unit``."""
    number = finite_float(value, REALS)
    accepted = f"{'>' if above else '>='} {low:g} and <= {high:g} ({unit})"
    if number is None or not (low < number if above else low <= number) or number > high:
        raise ValueError(f"{name}={value!r} must be a finite number {accepted}")
    return number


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
    """Validate the line builder's parameters and return their
    :class:`~crowdnav_pz.agents.policies.orca.solver._LineParameters`.

    ``time_step`` and ``time_horizon`` in :data:`TIME_RANGE` (s), ``neighbor_dist`` in
    ``(0, MAX_NEIGHBOR_DIST]`` (m), ``max_neighbors`` an integer in ``0 .. MAX_NEIGHBORS``.

    Raises:
        ValueError: naming the bad parameter, its value and the accepted range.
    """
    low, high = TIME_RANGE
    time_step = check_orca_number("time_step", time_step, low, high, "s")
    time_horizon = check_orca_number("time_horizon", time_horizon, low, high, "s")
    neighbor_dist = check_orca_number(
        "neighbor_dist", neighbor_dist, 0, MAX_NEIGHBOR_DIST, "m", above=True
    )
    max_neighbors = check_int("max_neighbors", max_neighbors, 0, MAX_NEIGHBORS, types=INTEGERS)
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be np.float32 or np.float64, got {dtype!r}")
    return _line_parameters(dtype, time_step, time_horizon, neighbor_dist, max_neighbors)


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
