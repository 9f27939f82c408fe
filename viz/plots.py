"""Learning-curve plots as PNG files (matplotlib's Agg backend, no display, no pyplot).

One figure per quantity, one line per method with a shaded band (mean +- standard error over
learnings), as the paper's learning-curve figures. The figure is built with matplotlib's
object API on an explicit Agg canvas, so nothing here touches pyplot's global state or needs a
display, and the PNG is written atomically (:mod:`crowdnav_pz.files.atomic`)::

    from crowdnav_pz.viz.plots import CurveBand, plot_curves
    band = CurveBand("CADRL+DTA", episodes, mean, standard_error)
    plot_curves("curves_total_reward.png", [band], ylabel="total reward")
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from crowdnav_pz.files.atomic import atomic_open

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
"""The first eight bytes of every PNG file."""


@dataclass(frozen=True)
class CurveBand:
    """One method's curve: a line (mean) and a shaded band (mean +- standard error)."""

    label: str
    """Legend text (the method's name)."""
    episodes: np.ndarray
    """x values: training episode numbers (0-based, as in ``episodes.csv``)."""
    mean: np.ndarray
    """y values: the mean over learnings, same length as ``episodes``."""
    standard_error: np.ndarray
    """Half-width of the band, same length; NaN where undefined (no band drawn there)."""
    linestyle: str = "-"
    """The line's matplotlib style (``"--"`` for a line that may lie on top of another)."""
    low: np.ndarray | None = None
    """The band's lower edge, when it is an interval rather than mean +- standard error
    (``high`` too); same length."""
    high: np.ndarray | None = None
    """The band's upper edge (with ``low``)."""

    @classmethod
    def interval(
        cls, label: str, x: np.ndarray, y: np.ndarray, low: np.ndarray, high: np.ndarray
    ) -> CurveBand:
        """A line ``y`` over ``x`` with the band ``[low, high]`` (e.g. a bootstrap interval)."""
        return cls(label, x, y, np.full(len(y), np.nan), low=low, high=high)

    def __post_init__(self) -> None:
        if (self.low is None) != (self.high is None) or (
            self.low is not None and not len(self.low) == len(self.high) == len(self.mean)
        ):
            raise ValueError(f"curve {self.label!r}: low and high go together, one per point")
        lengths = {len(self.episodes), len(self.mean), len(self.standard_error)}
        if len(lengths) != 1:
            raise ValueError(
                f"curve {self.label!r}: episodes, mean and standard_error differ in length "
                f"({len(self.episodes)}, {len(self.mean)}, {len(self.standard_error)})"
            )


def plot_curves(
    path: str | os.PathLike[str],
    bands: Sequence[CurveBand],
    *,
    ylabel: str,
    title: str = "",
    xlabel: str = "episode",
    reference: float | None = None,
    reference_label: str = "",
    note: str = "",
    size: tuple[float, float] = (6.4, 4.0),
    dpi: int = 120,
) -> Path:
    """Draw ``bands`` into one PNG at ``path`` (written atomically); return the path.

    Args:
        path: the PNG file to (over)write; its folder must exist.
        bands: one curve per method, drawn in order with matplotlib's default colour cycle.
        ylabel: y-axis label (with its unit, e.g. ``"navigation time (s)"``).
        title: figure title.
        xlabel: x-axis label.
        reference: a horizontal dotted line at this y value (e.g. a threshold), or None.
        reference_label: the dotted line's legend entry (default ``"reference y"``).
        note: small text under the plot (e.g. how the band is computed), or empty.
        size: figure size (inches).
        dpi: resolution (dots per inch).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, dpi=dpi, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    drawn = 0
    for index, band in enumerate(bands):
        color = f"C{index % 10}"
        episodes = np.asarray(band.episodes, dtype=float)
        mean = np.asarray(band.mean, dtype=float)
        error = np.asarray(band.standard_error, dtype=float)
        if len(episodes) == 0:
            axes.plot([], [], color=color, label=f"{band.label} (no data)")
            continue
        axes.plot(
            episodes, mean, color=color, linewidth=1.5, linestyle=band.linestyle, label=band.label
        )
        if band.low is not None and band.high is not None:
            axes.fill_between(episodes, band.low, band.high, color=color, alpha=0.25, linewidth=0)
        finite = np.isfinite(error)
        if finite.any():
            axes.fill_between(
                episodes,
                mean - np.where(finite, error, 0.0),
                mean + np.where(finite, error, 0.0),
                where=finite,
                color=color,
                alpha=0.25,
                linewidth=0,
            )
        drawn += 1
    if reference is not None:
        label = reference_label or f"reference {reference:g}"
        axes.axhline(reference, color="0.4", linestyle=":", linewidth=1, label=label)
    if drawn == 0:
        axes.text(0.5, 0.5, "no data", transform=axes.transAxes, ha="center", va="center")
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    if title:
        axes.set_title(title)
    if note:
        figure.supxlabel(note, fontsize="small")
    if bands or reference is not None:
        axes.legend(loc="best", fontsize="small")
    axes.grid(True, alpha=0.3)
    return _save_atomically(figure, Path(path))


@dataclass(frozen=True)
class ValuePanel:
    """One value map: a scalar field over the plane with paths drawn on it."""

    title: str
    """Panel title."""
    xs: np.ndarray
    """Grid x coordinates (m), ``(W,)``."""
    ys: np.ndarray
    """Grid y coordinates (m), ``(H,)``."""
    values: np.ndarray
    """The field at each grid point, ``(H, W)`` (row ``i`` at ``ys[i]``)."""
    robot_path: np.ndarray | None = None
    """The robot's positions (m), ``(T, 2)``, drawn solid, start marked."""
    human_paths: tuple[np.ndarray, ...] = ()
    """Each human's positions (m), ``(T, 2)``, drawn dashed, start marked."""
    demonstrations: tuple[np.ndarray, ...] = ()
    """Further robot paths (m), ``(T, 2)`` each, drawn thin and grey."""
    goal: tuple[float, float] | None = None
    """The robot's goal (m), drawn as a star."""


def plot_value_maps(
    path: str | os.PathLike[str],
    panels: Sequence[ValuePanel],
    *,
    note: str = "",
    colorbar: str = "V",
    panel_size: float = 4.2,
    dpi: int = 120,
) -> Path:
    """Draw ``panels`` side by side into one PNG at ``path`` (written atomically).

    Each panel has its own colour scale and colour bar (labelled ``colorbar``); equal axes
    in m.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not panels:
        raise ValueError("plot_value_maps needs at least one panel")
    figure = Figure(
        figsize=(panel_size * len(panels) + 0.6, panel_size + 0.6), dpi=dpi, layout="constrained"
    )
    FigureCanvasAgg(figure)
    for index, panel in enumerate(panels):
        axes = figure.add_subplot(1, len(panels), index + 1)
        mesh = axes.pcolormesh(panel.xs, panel.ys, panel.values, shading="auto", cmap="viridis")
        figure.colorbar(mesh, ax=axes, label=colorbar, shrink=0.85)
        for demonstration in panel.demonstrations:
            axes.plot(*np.asarray(demonstration).T, color="0.85", linewidth=0.6)
        for human in panel.human_paths:
            human = np.asarray(human)
            axes.plot(*human.T, color="tab:orange", linestyle="--", linewidth=1.2)
            axes.plot(*human[0], "o", color="tab:orange", markersize=5)
        if panel.robot_path is not None:
            robot = np.asarray(panel.robot_path)
            axes.plot(*robot.T, color="white", linewidth=1.8)
            axes.plot(*robot[0], "o", color="white", markersize=6, markeredgecolor="black")
        if panel.goal is not None:
            axes.plot(*panel.goal, "*", color="red", markersize=12, markeredgecolor="black")
        axes.set_xlim(float(panel.xs[0]), float(panel.xs[-1]))
        axes.set_ylim(float(panel.ys[0]), float(panel.ys[-1]))
        axes.set_aspect("equal")
        axes.set_xlabel("x (m)")
        axes.set_ylabel("y (m)")
        axes.set_title(panel.title, fontsize="medium")
    if note:
        figure.supxlabel(note, fontsize="small")
    return _save_atomically(figure, Path(path))


def _save_atomically(figure: Figure, path: Path) -> Path:
    """``figure`` as PNG at ``path``, written atomically (temporary sibling, fsync, rename)."""
    with atomic_open(path, "wb") as handle:
        figure.savefig(handle, format="png", metadata={"Software": None})
    return path


def plot_intervals(
    path: str | os.PathLike[str],
    rows: Sequence[tuple[str, float, float, float]],
    *,
    xlabel: str,
    title: str = "",
    reference: float | None = None,
    note: str = "",
    dpi: int = 120,
) -> Path:
    """One horizontal interval per row (``(label, value, low, high)``, top to bottom) into a
    PNG at ``path`` (written atomically), e.g. probabilities of improvement with their
    intervals, on ``[0, 1]``; ``reference``: a vertical dotted line (0.5: no improvement).
    Returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height = 1.2 + 0.45 * max(1, len(rows))
    figure = Figure(figsize=(8.0, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.set_xlim(0.0, 1.0)
    positions = np.arange(len(rows))[::-1]
    for position, (_, value, low, high) in zip(positions, rows, strict=True):
        axes.plot([low, high], [position, position], color="C0", linewidth=3, alpha=0.5)
        axes.plot([value], [position], marker="o", color="C0")
    if reference is not None:
        axes.axvline(reference, color="0.4", linestyle=":", linewidth=1)
    axes.set_yticks(positions, [row[0] for row in rows])
    axes.set_ylim(-0.7, len(rows) - 0.3)
    axes.set_xlabel(xlabel)
    if title:
        axes.set_title(title)
    if note:
        figure.text(0.01, 0.005, note, fontsize=7, color="0.35", ha="left", va="bottom")
    return _save_atomically(figure, Path(path))
