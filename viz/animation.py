"""Episodes as pictures: an animated GIF of labelled frames and a PNG of the whole trajectory.

The frames are the env's own ``render()`` (``render_mode="rgb_array"``, 480 x 480, its trails
included), drawn bare (``render_caption = False``) and then labelled by :func:`label` with the
env's own caption drawing (:func:`crowdnav_pz.render.caption_frame`): the step, time and
outcome, the subgoal state, a legend of the colours. :func:`write_gif` / :func:`write_png`
write them atomically with Pillow (installed with matplotlib; no external binary).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from crowdnav_pz.files.atomic import atomic_open
from crowdnav_pz.render import caption_frame, step_caption


def caption(step: int, time_step: float, outcome: str | None, subgoals: str | None) -> list[str]:
    """The caption lines: ``step 12  t 3.00 s  running``, then ``subgoals: z1`` when the run's
    shaper tracks subgoals (``subgoals`` None: no such line)."""
    lines = [step_caption(step, time_step, outcome)]
    if subgoals is not None:
        lines.append(f"subgoals: {subgoals}")
    return lines


def label(frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """``frame`` (uint8 ``(H, W, 3)``) with ``lines`` at its top left and the colour legend at
    its bottom left; a new array of the same shape."""
    return caption_frame(np.array(frame, dtype=np.uint8), lines)


def write_gif(path: Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """An animated GIF of ``frames`` at ``fps`` frames per second (looping), written atomically.

    Raises:
        ValueError: without frames, or for a non-positive ``fps``.
    """
    from PIL import Image

    if not frames:
        raise ValueError(f"{path}: no frames to write")
    if not fps > 0:
        raise ValueError(f"fps={fps!r} must be > 0")
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    with atomic_open(Path(path), "wb") as handle:
        images[0].save(
            handle,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=max(20, round(1000 / fps)),
            loop=0,
        )
    return Path(path)


def write_png(path: Path, frame: np.ndarray) -> Path:
    """One frame as a PNG, written atomically."""
    from PIL import Image

    with atomic_open(Path(path), "wb") as handle:
        Image.fromarray(np.asarray(frame, dtype=np.uint8)).save(handle, format="PNG")
    return Path(path)
