"""Top-down frames of the CrowdNav world, rasterised with numpy alone.

Pure functions: arrays of positions (m) in, a ``uint8`` picture ``(height, width, 3)`` out. No
state, no randomness, no drawing library; the env's ``render()`` calls :func:`render_frame`,
then :func:`caption_frame` (the step, time and outcome at the top left, a colour legend at the
bottom left, in the bitmap font of :mod:`crowdnav_pz.glyphs`).

The picture: white background, a light grid every metre, each agent a disc of its true radius
(robot blue, humans orange, with a darker rim), a line along each velocity, each goal as a
cross in its agent's colour, and the trail of past positions as a thin line with a dot per
step. Draw order, bottom to top: grid, trails, goals, velocity lines, human discs, the robot's
disc. A velocity line starts at the centre but lies under its disc, so the part outside the
rim shows where the agent would be ``VELOCITY_HORIZON`` (s) later; the pixel at a disc's centre
always has the disc's colour.

World -> pixel mapping
----------------------
``bounds = (x_min, x_max, y_min, y_max)`` (m) fills a frame of ``size = (height, width)``
pixels, x to the right and y up::

    column = (x - x_min) * width / (x_max - x_min)
    row    = (y_max - y) * height / (y_max - y_min)

in continuous pixel units (:func:`world_to_pixel`): ``frame[i, j]`` covers columns
``[j, j + 1)`` and rows ``[i, i + 1)``, so the world point ``(x, y)`` is shown by
``frame[floor(row), floor(column)]`` (:func:`pixel_of`). Whatever lies outside ``bounds`` is
clipped away.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from crowdnav_pz.glyphs import draw_text, text_size
from crowdnav_pz.numbers import INTEGERS, check_int

Bounds = tuple[float, float, float, float]
"""``(x_min, x_max, y_min, y_max)`` of the world shown (m)."""

FRAME_SIZE: tuple[int, int] = (480, 480)
"""Default frame ``(height, width)`` (pixels)."""

BACKGROUND = (255, 255, 255)
"""Background colour (RGB)."""
GRID_COLOUR = (225, 225, 225)
"""Grid line colour (RGB), one line per ``GRID_SPACING``."""
MAX_GRID_LINES = 100
"""Most grid lines across a frame; a wider world gets a coarser grid."""
GRID_SPACING = 1.0
"""Distance between grid lines (m)."""
ROBOT_COLOUR = (31, 119, 180)
"""The robot's disc, goal and (tinted) trail colour (RGB, blue)."""
HUMAN_COLOUR = (255, 127, 14)
"""Every human's disc, goal and (tinted) trail colour (RGB, orange)."""

VELOCITY_HORIZON = 1.0
"""A velocity line reaches ``velocity * VELOCITY_HORIZON`` beyond the disc's rim (s)."""
VELOCITY_WIDTH = 2
"""Velocity line thickness (pixels)."""
RIM_WIDTH = 1.5
"""Darker rim of each disc, measured inwards from its true radius (pixels)."""
GOAL_HALF_SIZE = 5
"""Half the side of a goal cross (pixels)."""
GOAL_WIDTH = 2
"""Goal cross stroke thickness (pixels)."""
TRAIL_WIDTH = 1
"""Trail line thickness (pixels)."""
TRAIL_DOT = 3
"""Side of the square dot drawn at each past position (pixels)."""

TEXT_COLOUR = (40, 40, 40)
"""Caption and legend text colour (RGB)."""
TEXT_SCALE = 2
"""Pixels per font pixel of captions (a line is ``7 * TEXT_SCALE`` pixels tall)."""
LEGEND = (("robot", ROBOT_COLOUR), ("humans", HUMAN_COLOUR))
"""The legend's entries: a colour swatch and its name; goals are crosses of these colours."""

_DARK = 0.6  # rim and velocity line: the agent's colour times this
_TINT = 0.5  # trail: the agent's colour mixed with this much white


def world_to_pixel(points: np.ndarray, bounds: Bounds, size: tuple[int, int]) -> np.ndarray:
    """Continuous pixel coordinates ``(column, row)`` of world points.

    Args:
        points: ``(..., 2)`` world positions ``(x, y)`` (m).
        bounds: ``(x_min, x_max, y_min, y_max)`` shown by the frame (m).
        size: frame ``(height, width)`` (pixels).

    Returns:
        float64 ``(..., 2)``: ``(column, row)`` in pixels; the module docstring has the formula.
    """
    x_min, x_max, y_min, y_max = bounds
    height, width = size
    points = np.asarray(points, dtype=np.float64)
    column = (points[..., 0] - x_min) * (width / (x_max - x_min))
    row = (y_max - points[..., 1]) * (height / (y_max - y_min))
    return np.stack([column, row], axis=-1)


def pixel_of(x: float, y: float, bounds: Bounds, size: tuple[int, int]) -> tuple[int, int]:
    """Index ``(row, column)`` of the pixel showing the world point ``(x, y)`` (m)."""
    column, row = world_to_pixel(np.array([x, y]), bounds, size)
    return math.floor(row), math.floor(column)


def grid_image(
    bounds: Bounds, size: tuple[int, int] = FRAME_SIZE, spacing: float = GRID_SPACING
) -> np.ndarray:
    """The empty world: white with a 1-pixel light line at every multiple of ``spacing``
    (times a power of 10 in a world wider than :data:`MAX_GRID_LINES` lines).

    Args:
        bounds: ``(x_min, x_max, y_min, y_max)`` shown by the frame (m).
        size: frame ``(height, width)`` (pixels).
        spacing: distance between grid lines (m), > 0.

    Returns:
        uint8 ``(height, width, 3)``; a line on a frame edge is drawn on the edge pixel.
    """
    _check_frame(bounds, size)
    if not spacing > 0:
        raise ValueError(f"spacing={spacing!r} must be > 0 (m)")
    height, width = size
    x_min, x_max, y_min, y_max = bounds
    while max(x_max - x_min, y_max - y_min) / spacing > MAX_GRID_LINES:  # a huge world
        spacing *= 10.0
    frame = np.empty((height, width, 3), dtype=np.uint8)
    frame[:] = BACKGROUND
    xs = np.arange(math.ceil(x_min / spacing), math.floor(x_max / spacing) + 1) * spacing
    ys = np.arange(math.ceil(y_min / spacing), math.floor(y_max / spacing) + 1) * spacing
    columns = np.floor(world_to_pixel(np.stack([xs, np.full_like(xs, y_min)], -1), bounds, size))
    rows = np.floor(world_to_pixel(np.stack([np.full_like(ys, x_min), ys], -1), bounds, size))
    frame[:, np.clip(columns[:, 0].astype(int), 0, width - 1)] = GRID_COLOUR
    frame[np.clip(rows[:, 1].astype(int), 0, height - 1), :] = GRID_COLOUR
    return frame


def agent_colours(num_agents: int) -> np.ndarray:
    """The env's colours: ``ROBOT_COLOUR`` for agent 0, ``HUMAN_COLOUR`` for the rest.

    Returns:
        uint8 ``(num_agents, 3)`` RGB.
    """
    colours = np.empty((num_agents, 3), dtype=np.uint8)
    colours[:] = HUMAN_COLOUR
    colours[:1] = ROBOT_COLOUR
    return colours


def render_frame(
    positions: np.ndarray,
    velocities: np.ndarray,
    radii: np.ndarray,
    goals: np.ndarray,
    bounds: Bounds,
    *,
    trails: np.ndarray | None = None,
    colours: np.ndarray | None = None,
    size: tuple[int, int] = FRAME_SIZE,
    background: np.ndarray | None = None,
) -> np.ndarray:
    """One top-down frame of the world (the module docstring describes the picture).

    Args:
        positions: ``(A, 2)`` disc centres (m), robot first.
        velocities: ``(A, 2)`` velocities (m/s); a zero velocity draws no line.
        radii: ``(A,)`` disc radii (m).
        goals: ``(A, 2)`` goal positions (m).
        bounds: ``(x_min, x_max, y_min, y_max)`` shown by the frame (m).
        trails: ``(T, A, 2)`` past positions (m), oldest first; ``None`` or ``T = 0`` draws
            none.
        colours: ``(A, 3)`` uint8 RGB per agent; default :func:`agent_colours`. Lower indices
            are drawn on top (the robot over the humans).
        size: frame ``(height, width)`` (pixels).
        background: a ``(height, width, 3)`` uint8 image to draw on (copied, not modified),
            normally ``grid_image(bounds, size)`` computed once; default computes it.

    Returns:
        A new C-contiguous uint8 array ``(height, width, 3)``.

    Raises:
        ValueError: on inconsistent shapes, empty bounds or a wrongly sized background.
    """
    _check_frame(bounds, size)
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    num_agents = len(positions)
    if (
        positions.shape != (num_agents, 2)
        or velocities.shape != (num_agents, 2)
        or goals.shape != (num_agents, 2)
        or radii.shape != (num_agents,)
    ):
        raise ValueError(
            "positions, velocities and goals must be (A, 2) and radii (A,) for the same A; got "
            f"{positions.shape}, {velocities.shape}, {goals.shape} and {radii.shape}"
        )
    if colours is None:
        colours = agent_colours(num_agents)
        robot = np.arange(num_agents) == 0
        groups = [(colours[0], robot), (colours[-1], ~robot)][: min(num_agents, 2)]
    else:
        colours = np.asarray(colours, dtype=np.uint8)
        if colours.shape != (num_agents, 3):
            raise ValueError(f"colours must be ({num_agents}, 3) RGB, got shape {colours.shape}")
        groups = _colour_groups(colours)
    height, width = size
    if background is None:
        frame = grid_image(bounds, size)
    elif background.shape != (height, width, 3) or background.dtype != np.uint8:
        raise ValueError(
            f"background must be uint8 ({height}, {width}, 3), got {background.dtype} "
            f"{background.shape}"
        )
    else:
        frame = background.copy()

    if trails is not None and len(trails):
        trails = np.asarray(trails, dtype=np.float64)
        if trails.ndim != 3 or trails.shape[1:] != (num_agents, 2):
            raise ValueError(f"trails must be (T, {num_agents}, 2), got shape {trails.shape}")
        trail_px = world_to_pixel(trails, bounds, size)
    else:
        trail_px = None
    goal_px = world_to_pixel(goals, bounds, size)
    cross = np.array([[-1.0, -1.0], [-1.0, 1.0]]) * GOAL_HALF_SIZE  # the two strokes' starts
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    moving = speed > 0.0
    direction = velocities / np.where(moving, speed, 1.0)[:, None]
    tips = positions + direction * radii[:, None] + velocities * VELOCITY_HORIZON
    tip_px = world_to_pixel(tips, bounds, size)
    centre_px = world_to_pixel(positions, bounds, size)

    # one pass per layer and colour (a scalar colour per paint is what keeps this fast)
    if trail_px is not None:
        for colour, members in groups:
            tint = (colour * (1.0 - _TINT) + 255.0 * _TINT).astype(np.uint8)
            path = trail_px[:, members]
            _draw_segments(
                frame, path[:-1].reshape(-1, 2), path[1:].reshape(-1, 2), tint, TRAIL_WIDTH
            )
            _draw_points(frame, path.reshape(-1, 2), tint, TRAIL_DOT)
    for colour, members in groups:
        centres = goal_px[members]
        starts = (centres[:, None, :] + cross[None]).reshape(-1, 2)
        ends = (centres[:, None, :] - cross[None]).reshape(-1, 2)
        _draw_segments(frame, starts, ends, colour, GOAL_WIDTH)
    for colour, members in groups:
        shown = members & moving
        if shown.any():
            dark = (colour * _DARK).astype(np.uint8)
            _draw_segments(frame, centre_px[shown], tip_px[shown], dark, VELOCITY_WIDTH)

    scale = np.array([width / (bounds[1] - bounds[0]), height / (bounds[3] - bounds[2])])
    dark = (colours * _DARK).astype(np.uint8)
    _draw_discs(frame, centre_px, radii[:, None] * scale, colours, dark)
    return frame


# ---------------------------------------------------------------------- rasteriser
def step_caption(step: int, time_step: float, outcome: str | None) -> str:
    """The caption of a frame: ``step 12  t 3.00 s  running`` (or the episode's outcome)."""
    return f"step {step}  t {step * time_step:.2f} s  {outcome or 'running'}"


def caption_frame(
    frame: np.ndarray, lines: Sequence[str], *, legend: bool = True, scale: int = TEXT_SCALE
) -> np.ndarray:
    """Write ``lines`` at the top left of ``frame`` and, with ``legend``, the colours' legend
    (:data:`LEGEND`, plus "x goals") at the bottom left, each on a white box; in place.

    Args:
        frame: uint8 ``(H, W, 3)``, e.g. from :func:`render_frame`.
        lines: caption lines, top to bottom (the font of :mod:`crowdnav_pz.glyphs`: lower
            case, digits and a little punctuation; clipped at the frame's right edge).
        legend: whether to draw the legend.
        scale: pixels per font pixel (>= 1).

    Returns:
        ``frame``.
    """
    check_int("scale", scale, 1, 16)
    margin, gap = 2 * scale + 2, 2 * scale
    row = margin
    for line in lines:
        height, _ = draw_text(frame, line, row, margin, TEXT_COLOUR, scale=scale, box=BACKGROUND)
        row += height + gap
    if legend:
        height = text_size("x", scale)[0]
        swatch = 7 * scale  # the height of a capital, above the descenders
        row = frame.shape[0] - margin - height
        column = margin
        for name, colour in LEGEND:
            top, left = max(row - 2, 0), max(column - 2, 0)
            frame[top : row + swatch + 2, left : column + swatch + 2] = BACKGROUND
            frame[row : row + swatch, column : column + swatch] = colour
            column += swatch + scale
            text = draw_text(frame, name, row, column, TEXT_COLOUR, scale=scale, box=BACKGROUND)
            column += text[1] + 5 * scale
        draw_text(frame, "x goals", row, column, TEXT_COLOUR, scale=scale, box=BACKGROUND)
    return frame


def _check_frame(bounds: Sequence[float], size: Sequence[int]) -> None:
    if len(bounds) != 4 or not (bounds[0] < bounds[1] and bounds[2] < bounds[3]):
        raise ValueError(f"bounds={bounds!r} must be (x_min, x_max, y_min, y_max) with min < max")
    if len(size) != 2:
        raise ValueError(f"size={size!r} must be (height, width), positive integers (pixels)")
    for index, pixels in enumerate(size):
        check_int(f"size[{index}]", pixels, 1, unit="pixels", types=INTEGERS)


@lru_cache(maxsize=8)
def _brush(width: int) -> np.ndarray:
    """Integer ``(width**2, 2)`` offsets of a square brush of side ``width`` pixels (read-only)."""
    steps = np.arange(width) - (width - 1) // 2
    brush = np.stack(np.meshgrid(steps, steps), axis=-1).reshape(-1, 2)
    brush.flags.writeable = False
    return brush


def _pixels(frame: np.ndarray) -> np.ndarray:
    """A flat view of a C-contiguous ``(H, W, 3)`` uint8 frame, one 3-byte item per pixel.

    Writing whole pixels through it is several times faster than ``frame.reshape(-1, 3)[i]``.
    """
    return frame.reshape(-1, 3).view("V3").reshape(-1)


def _rgb(colours: np.ndarray) -> np.ndarray:
    """uint8 ``(..., 3)`` RGB as 3-byte items ``(...)``, for assigning through :func:`_pixels`."""
    return np.ascontiguousarray(colours, dtype=np.uint8).view("V3")[..., 0]


def _colour_groups(colours: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(colour (3,), members (A,) bool)`` for each distinct row of ``colours`` (A, 3)."""
    unique, inverse = np.unique(colours, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return [(colour, inverse == k) for k, colour in enumerate(unique)]


def _draw_points(frame: np.ndarray, points: np.ndarray, colour: np.ndarray, width: int) -> None:
    """Paint a square of side ``width`` (pixels) at each ``(column, row)`` point, in place.

    ``points`` is float ``(N, 2)`` in continuous pixel units, ``colour`` uint8 RGB ``(3,)``.
    """
    height, frame_width = frame.shape[:2]
    cells = np.floor(points).astype(np.intp)
    if width > 1:
        cells = (cells[:, None, :] + _brush(width)[None, :, :]).reshape(-1, 2)
    columns, rows = cells[:, 0], cells[:, 1]
    keep = (columns >= 0) & (columns < frame_width) & (rows >= 0) & (rows < height)
    _pixels(frame)[rows[keep] * frame_width + columns[keep]] = _rgb(colour)


def _draw_segments(
    frame: np.ndarray, starts: np.ndarray, ends: np.ndarray, colour: np.ndarray, width: int
) -> None:
    """Paint straight segments of thickness ``width`` (pixels), in place.

    ``starts`` and ``ends`` are float ``(S, 2)`` ``(column, row)`` in continuous pixel units,
    ``colour`` uint8 RGB ``(3,)``. Each segment is first clipped to the frame (so a segment
    reaching far outside costs no more than one crossing it), then sampled once per pixel
    along its longer axis (a connected line, as a DDA draws it).
    """
    if not len(starts):
        return
    height, frame_width = frame.shape[:2]
    margin = float(width)
    ends_px = np.concatenate([starts, ends])
    if not (
        ends_px.min() >= -margin
        and ends_px[:, 0].max() <= frame_width + margin
        and ends_px[:, 1].max() <= height + margin
    ):
        starts, ends, keep = _clip_segments(
            starts, ends, (-margin, frame_width + margin), (-margin, height + margin)
        )
        if not keep.any():
            return
        starts, ends = starts[keep], ends[keep]
    delta = ends - starts
    counts = np.ceil(np.abs(delta).max(axis=1)).astype(np.intp) + 1
    segment = np.repeat(np.arange(len(starts)), counts)
    first = np.cumsum(counts) - counts
    fraction = (np.arange(counts.sum()) - first[segment]) / np.maximum(counts - 1, 1)[segment]
    points = starts[segment] + fraction[:, None] * delta[segment]
    _draw_points(frame, points, colour, width)


def _clip_segments(
    starts: np.ndarray,
    ends: np.ndarray,
    column_range: tuple[float, float],
    row_range: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Liang-Barsky clipping of ``(S, 2)`` segments to a rectangle (pixel units).

    Returns the clipped ``starts`` and ``ends`` and a bool ``(S,)`` mask of the segments that
    keep a part inside.
    """
    delta = ends - starts
    low = np.zeros(len(starts))
    high = np.ones(len(starts))
    for axis, (lower, upper) in enumerate((column_range, row_range)):
        origin = starts[:, axis]
        step = delta[:, axis]
        flat = step == 0.0
        inside = (origin >= lower) & (origin <= upper)
        safe = np.where(flat, 1.0, step)
        to_lower = (lower - origin) / safe
        to_upper = (upper - origin) / safe
        enter = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(to_lower, to_upper))
        leave = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(to_lower, to_upper))
        low = np.maximum(low, enter)
        high = np.minimum(high, leave)
    keep = low <= high
    return starts + low[:, None] * delta, starts + high[:, None] * delta, keep


def _draw_discs(
    frame: np.ndarray,
    centres: np.ndarray,
    semi_axes: np.ndarray,
    fills: np.ndarray,
    rims: np.ndarray,
) -> None:
    """Paint filled discs (ellipses if the axes' scales differ), lower indices on top, in place.

    ``centres`` and ``semi_axes`` are ``(A, 2)`` ``(column, row)`` in continuous pixel units;
    a pixel is painted when its centre lies inside. The outer ``RIM_WIDTH`` pixels of disc
    ``k`` get ``rims[k]``, the rest ``fills[k]`` (uint8 ``(A, 3)``). Where discs overlap, the
    lowest index wins (resolved explicitly: numpy does not order repeated assignments).
    """
    if not len(centres):
        return
    height, width = frame.shape[:2]
    reach = math.ceil(float(semi_axes.max())) + 1
    offsets = np.arange(-reach, reach + 1)
    base = np.floor(centres).astype(np.intp)
    columns = base[:, 0, None] + offsets  # (A, P)
    rows = base[:, 1, None] + offsets
    across = (columns + 0.5 - centres[:, 0, None]) / semi_axes[:, 0, None]
    down = (rows + 0.5 - centres[:, 1, None]) / semi_axes[:, 1, None]
    squared = down[:, :, None] ** 2 + across[:, None, :] ** 2  # (A, P, P), 1 on the rim
    inside = (
        (squared <= 1.0)
        & ((rows >= 0) & (rows < height))[:, :, None]
        & ((columns >= 0) & (columns < width))[:, None, :]
    )
    flat = (rows[:, :, None] * width + columns[:, None, :])[inside]  # agent ascending
    if not len(flat):
        return
    pixels, first = np.unique(flat, return_index=True)  # first cover = lowest agent index
    agent = np.repeat(np.arange(len(centres)), inside.sum(axis=(1, 2)))[first]
    core = 1.0 - RIM_WIDTH / semi_axes.min(axis=1)
    on_rim = squared[inside][first] > (core**2)[agent]
    colours = np.where(on_rim[:, None], rims[agent], fills[agent])
    _pixels(frame)[pixels] = _rgb(colours)
