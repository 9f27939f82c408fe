"""Episodes as pictures: an animated GIF of labelled frames and a PNG of the whole trajectory.

The frames are the env's own ``render()`` (``render_mode="rgb_array"``, 480 x 480, its trails
included); :func:`label` writes a caption strip over the top of each one (step, time, outcome,
the subgoal state and a legend of the colours), and :func:`write_gif` / :func:`write_png`
write them atomically with Pillow (installed with matplotlib; no external binary).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from crowdnav_pz.files.atomic import atomic_open

LEGEND = "blue: robot   orange: humans   x: goals"
"""The colour legend of :func:`crowdnav_pz.render.render_frame` frames."""
_STRIP = 34
"""Height of the caption strip (pixels)."""


def caption(step: int, time_step: float, outcome: str | None, subgoals: str | None) -> str:
    """The first caption line: ``step 12  t = 3.00 s  running  subgoals: z1``."""
    state = outcome or "running"
    text = f"step {step}  t = {step * time_step:.2f} s  {state}"
    return text if subgoals is None else f"{text}  subgoals: {subgoals}"


def label(frame: np.ndarray, text: str, legend: str = LEGEND) -> np.ndarray:
    """``frame`` (uint8 ``(H, W, 3)``) with a white strip over its top holding ``text`` and
    ``legend``; a new array of the same shape."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8))
    draw = ImageDraw.Draw(image)
    draw.rectangle((0, 0, image.width, _STRIP), fill=(255, 255, 255))
    draw.text((6, 3), text, fill=(0, 0, 0))
    draw.text((6, 18), legend, fill=(90, 90, 90))
    return np.asarray(image)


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
