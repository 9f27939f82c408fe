"""CrowdNav's ORCA policy: observations in, holonomic velocities out.

:class:`ORCAPolicy` reads observations in the layout of :mod:`crowdnav_pz.observation` (own
state ``[px, py, vx, vy, r, gx, gy, v_pref, theta]`` then ``[px, py, vx, vy, r]``
per other agent; m, m/s, rad), validates them in one vectorised pass, fills the solver as
CrowdNav fills its RVO2 simulator (radius ``r + RADIUS_MARGIN + safety_space``, maximum speed
``v_pref``, CrowdNav's preferred velocity turned by ``tie_break_angle``) and calls the kernels
of :mod:`crowdnav_pz.agents.policies.orca.solver`. Its one departure from RVO2: a ``linearProgram3``
velocity more than :data:`LP3_SPEED_TOLERANCE` above ``v_pref`` is scaled back to ``v_pref``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from crowdnav_pz.agents.policies.orca.api import (
    MAX_SAFETY_SPACE,
    TIME_RANGE,
    OrcaSolution,
    _checked_line_parameters,
    _is_real,
    _solution,
    check_orca_number,
)
from crowdnav_pz.agents.policies.orca.solver import (
    BoolArray,
    FloatArray,
    IntArray,
    _agent_lines,
    _LineParameters,
    _preferred_velocity,
    _rotation,
    _solve,
)
from crowdnav_pz.observation import (
    GOAL,
    OTHER_SIZE,
    POSITION,
    RADIUS,
    SELF_SIZE,
    V_PREF,
    VELOCITY,
)

try:  # the decision loop in C, built at install when a C compiler is there (pyproject.toml)
    import crowdnav_pz.agents.policies.orca._compiled as _compiled
except ImportError:  # pragma: no cover - exercised only on machines without a compiler
    _compiled = None

COMPILED = _compiled is not None
"""Whether :meth:`ORCAPolicy.act` and :meth:`ORCAPolicy.act_batch` run the compiled decision
loop (``agents/policies/orca/_compiled.c``, float for float the numpy kernels, so the same bits) on
float32 C-contiguous observations; otherwise, and for every other input, the numpy path."""

_FLOAT32 = np.dtype(np.float32)

RADIUS_MARGIN = 0.01
"""Metres CrowdNav adds to every radius before handing it to RVO2."""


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
    rotation: tuple[float, float] | None
    """Tie-break rotation ``(cos, sin)``, None when the angle is 0."""
    compiled: bytes
    """The same parameters packed for the compiled loop (float64s, ``_compiled.c``'s order)."""


@dataclass(frozen=True)
class ORCAPolicy:
    """CrowdNav's ORCA policy for one agent (or many), reading the env's observations.

    Construct with no arguments for CrowdNav's parameters. :meth:`act` maps one observation
    ``[px, py, vx, vy, r, gx, gy, v_pref, theta] + [px, py, vx, vy, r] * k`` (float32; m,
    m/s, rad) to a holonomic velocity ``(vx, vy)`` in m/s; :meth:`act_batch` does the same
    for a (B, 9 + 5k) array in one vectorised solve (``act`` is ``act_batch`` on one row).
    The result equals RVO2's (CrowdNav's ``ORCA.predict``) up to the tie-breaking rotation
    and the speed cap on ``linearProgram3`` results (:meth:`act_batch`); see
    :mod:`crowdnav_pz.agents.policies.orca`.
    """

    neighbor_dist: float = 10.0
    """m; other agents at least this far away are ignored (> 0 and <= 1e6)."""
    max_neighbors: int = 10
    """At most this many nearest agents are avoided (an integer in 0 .. 10000)."""
    time_horizon: float = 5.0
    """s; horizon of the agent velocity obstacles (in [1e-6, 1e6])."""
    time_horizon_obst: float = 5.0
    """s; horizon for static obstacles, kept for obstacle lines (in [1e-6, 1e6]; unused for
    now)."""
    safety_space: float = 0.0
    """m; added to the agent's and every neighbour's radius, as CrowdNav (in [0, 1e4])."""
    time_step: float = 0.25
    """s; the env's dt, horizon of the overlap case (in [1e-6, 1e6])."""
    tie_break_angle: float = 1e-6
    """rad; fixed counter-clockwise rotation of the preferred velocity that breaks exact
    head-on symmetry (in [0, 1e-3]; 0 disables it)."""

    def __post_init__(self) -> None:
        """Validate the parameters; raise ValueError naming the field, its value and the
        accepted range (:data:`~crowdnav_pz.agents.policies.orca.api.TIME_RANGE` for the times,
        ``neighbor_dist`` up to :data:`~crowdnav_pz.agents.policies.orca.api.MAX_NEIGHBOR_DIST`,
        ``max_neighbors`` up to :data:`~crowdnav_pz.agents.policies.orca.api.MAX_NEIGHBORS`,
        ``safety_space`` up to :data:`~crowdnav_pz.agents.policies.orca.api.MAX_SAFETY_SPACE`)."""
        _checked_line_parameters(
            self.time_step, self.time_horizon, self.neighbor_dist, self.max_neighbors, np.float32
        )
        check_orca_number("time_horizon_obst", self.time_horizon_obst, *TIME_RANGE, "s")
        check_orca_number("safety_space", self.safety_space, 0, MAX_SAFETY_SPACE, "m")
        angle = self.tie_break_angle
        if not _is_real(angle) or not 0 <= angle <= 1e-3:
            raise ValueError(f"tie_break_angle must be in [0, 1e-3] (rad), got {angle!r}")

    @cached_property
    def _setup(self) -> _PolicySetup:
        """The parameters in the form the hot path uses (computed on first use)."""
        lines = _checked_line_parameters(
            self.time_step, self.time_horizon, self.neighbor_dist, self.max_neighbors, np.float32
        )
        rotation = _rotation(float(self.tie_break_angle))
        packed = (
            lines.inv_time_step,
            lines.inv_time_horizon,
            lines.reach_sq,
            lines.max_neighbors,
            RADIUS_MARGIN,
            float(self.safety_space),
            bool(self.safety_space),
            rotation is not None,
            *(rotation or (1.0, 0.0)),
            np.float32(1 + LP3_SPEED_TOLERANCE),
        )
        return _PolicySetup(
            lines=lines,
            radius_margin=np.array(RADIUS_MARGIN),
            safety_space=np.array(float(self.safety_space)) if self.safety_space else None,
            rotation=rotation,
            compiled=np.array(packed, dtype=np.float64).tobytes(),
        )

    def act(self, observation: ArrayLike) -> NDArray[np.float32]:
        """Velocity for one agent.

        Args:
            observation: (9 + 5k,) the agent's observation in the env's layout.

        Returns:
            (2,) float32 velocity ``(vx, vy)``, m/s, of speed at most ``v_pref``.

        Raises:
            ValueError: if the observation is not 1-D of length 9 + 5k, is non-finite, or
                holds a negative radius or ``v_pref``.
        """
        velocity = self._act_compiled(observation, 1)
        if velocity is not None:
            return velocity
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
            observations: (B, 9 + 5k) observations in the env's layout, all with the same k.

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
        velocity = self._act_compiled(observations, 2)
        if velocity is not None:
            return velocity
        return self._act_batch_numpy(observations)

    def _act_compiled(self, observations: ArrayLike, ndim: int) -> NDArray[np.float32] | None:
        """The compiled loop's velocities, ``(2,)`` for one observation (``ndim`` 1) or
        ``(B, 2)`` for a batch (``ndim`` 2); None when it does not take the input (not a
        native float32 C-contiguous array of that rank, wider than :data:`MAX_OTHERS` others,
        or a row it cannot decide): the numpy path then answers, or raises the error that
        names the bad value. A misaligned array (a view into a byte buffer at an odd offset)
        is copied first: C reads floats only at float alignment; the copy holds the same
        values, so the same bits come out."""
        if (
            _compiled is None
            or type(observations) is not np.ndarray
            or observations.dtype is not _FLOAT32
            or observations.ndim != ndim
            or not observations.flags.c_contiguous
            or observations.shape[-1] > _MAX_WIDTH
        ):
            return None
        if not observations.flags.aligned:
            observations = observations.copy()
        rows = observations.shape[0] if ndim == 2 else 1
        velocity = np.empty((*observations.shape[:-1], 2), dtype=np.float32)
        width = observations.shape[-1]
        if _compiled.act_rows(observations, width, self._setup.compiled, velocity) != rows:
            return None
        return velocity

    def _act_batch_numpy(self, observations: ArrayLike) -> NDArray[np.float32]:
        """:meth:`act_batch` by the numpy kernels (the reference the compiled loop equals)."""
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
            observations: (B, 9 + 5k) observations in the env's layout, all with the same k.

        Returns:
            :class:`OrcaSolution` with float32 (B, 2) velocities in m/s.

        Raises:
            ValueError: as :meth:`act_batch`.
        """
        return _solution(*self._solve(observations)[:4])

    def _solve(
        self, observations: ArrayLike
    ) -> tuple[FloatArray, IntArray | None, BoolArray | None, int, FloatArray]:
        """:meth:`solve` as :func:`~crowdnav_pz.agents.policies.orca.solver._solve` returns it, plus
        the line count ``L`` and the speed limits: the float32 (2, B) velocities,
        ``lp2_fail_line`` and ``used_lp3`` (None when ``linearProgram2`` never failed), ``L``,
        the (B,) float32 ``v_pref``."""
        columns = _observation_columns(observations)  # (9 + 5k, B) float32
        setup = self._setup
        width, batch = columns.shape
        count = (width - SELF_SIZE) // OTHER_SIZE
        if not batch:
            return np.zeros((2, 0), dtype=np.float32), None, None, 0, columns[V_PREF]
        others = columns[SELF_SIZE:].reshape(count, OTHER_SIZE, batch)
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
            columns[POSITION],
            columns[VELOCITY],
            radii[0:1],
            others[POSITION],
            others[VELOCITY],
            radii[1:],
            None,
            setup.lines,
        )
        max_speed = columns[V_PREF]
        pref = _preferred_velocity(wide[POSITION], wide[GOAL], wide[V_PREF], setup.rotation)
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


MAX_OTHERS = 1_000_000
"""Most other agents one observation may hold (its width is at most ``9 + 5 * MAX_OTHERS``);
a world holds at most 1000 humans. The compiled loop keeps the same bound."""
_MAX_WIDTH = SELF_SIZE + OTHER_SIZE * MAX_OTHERS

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
        others = np.arange(SELF_SIZE + RADIUS, width, OTHER_SIZE)
        checked = np.r_[RADIUS, V_PREF, others]
        lower = np.full((width, 1), -_FLOAT32_MAX, dtype=np.float32)
        lower[checked] = 0.0
        rows = (lower, np.r_[RADIUS, others], checked)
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
    if width < SELF_SIZE or (width - SELF_SIZE) % OTHER_SIZE or width > _MAX_WIDTH:
        raise ValueError(
            f"observations must have width 9 + 5k with 0 <= k <= {MAX_OTHERS} "
            f"({_OBSERVATION_FORM}), got width {width}"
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
    name = f"v_pref (index {V_PREF})" if column == V_PREF else f"radius (index {column})"
    raise ValueError(
        f"{name} must be >= 0, got {checked[index, row]} at observation {row}; "
        f"observations are {_OBSERVATION_FORM}"
    )
