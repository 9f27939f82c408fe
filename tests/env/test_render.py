"""``render_mode="rgb_array"``: the picture, its world->pixel mapping, and it changes nothing.

Pixel positions come from the mapping documented in ``crowdnav_pz.render``, recomputed here.
"""

from __future__ import annotations

import math
import pickle
import warnings

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import render_test

import crowdnav_pz
from crowdnav_pz import crowdnav_v0, parallel_env
from crowdnav_pz import render as rendering
from crowdnav_pz.render import (
    BACKGROUND,
    GRID_COLOUR,
    HUMAN_COLOUR,
    ROBOT_COLOUR,
    grid_image,
    pixel_of,
    render_frame,
)
from crowdnav_pz.scenarios import PAPER_HUMAN_START

ROBOT = np.array(ROBOT_COLOUR, dtype=np.uint8)
HUMAN = np.array(HUMAN_COLOUR, dtype=np.uint8)


def _pixel(env, x, y):
    """``(row, column)`` of world point ``(x, y)`` (m) by the documented mapping, not the code's."""
    x_min, x_max, y_min, y_max = env.render_bounds
    height, width = env.FRAME_SIZE
    column = (x - x_min) * width / (x_max - x_min)
    row = (y_max - y) * height / (y_max - y_min)
    return math.floor(row), math.floor(column)


def _walk(env, seed, steps, render=True):
    """A seeded episode of seeded random actions: ``(frames, transitions)``."""
    observations, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames = [env.render()] if render else []
    transitions = [(observations, infos)]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {agent: rng.uniform(-1.0, 1.0, 2) for agent in env.agents}
        transitions.append(env.step(actions))
        if render:
            frames.append(env.render())
    return frames, transitions


def test_frame_is_a_new_uint8_height_width_3_array_each_call():
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8
    assert frame.shape == (*crowdnav_v0.CrowdNavEnv.FRAME_SIZE, 3) == (480, 480, 3)
    assert frame.flags.c_contiguous
    frame[:] = 0  # a consumer keeping or editing frames (RecordVideo) changes nothing after
    again = env.render()
    assert not np.shares_memory(frame, again)
    assert again.max() == 255


def test_paper_view_is_fixed_square_whole_metres():
    env = parallel_env(render_mode="rgb_array")
    # paper extent 4 m + 1 m + radius 0.3 m, rounded up
    assert env.render_bounds == (-6.0, 6.0, -6.0, 6.0)
    env.reset(seed=0)
    env.step({"robot_0": (0.0, 1.0), "human_0": (1.0, 0.0)})
    assert env.render_bounds == (-6.0, 6.0, -6.0, 6.0)
    wide = parallel_env(scenario="square_crossing", num_humans=2, square_width=12.0)
    assert wide.render_bounds == (-8.0, 8.0, -8.0, 8.0)  # 6 + 1 + 0.3


def test_centre_pixels_have_the_agent_colours_and_the_mapping_is_the_documented_one():
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    hx, hy = PAPER_HUMAN_START
    assert _pixel(env, 0.0, -4.0) == pixel_of(0.0, -4.0, env.render_bounds, env.FRAME_SIZE)
    assert _pixel(env, 0.0, -4.0) == (400, 240)  # 40 px/m, y up
    np.testing.assert_array_equal(frame[_pixel(env, 0.0, -4.0)], ROBOT)
    np.testing.assert_array_equal(frame[_pixel(env, hx, hy)], HUMAN)
    # goals: crosses in the agent's colour, centred on the goal
    np.testing.assert_array_equal(frame[_pixel(env, 0.0, 4.0)], ROBOT)
    np.testing.assert_array_equal(frame[_pixel(env, -hx, -hy)], HUMAN)
    # the background between grid lines, and a grid line every metre
    np.testing.assert_array_equal(frame[_pixel(env, 2.5, -2.5)], BACKGROUND)
    np.testing.assert_array_equal(frame[_pixel(env, 2.0, -2.5)], GRID_COLOUR)
    np.testing.assert_array_equal(frame[_pixel(env, 2.5, -3.0)], GRID_COLOUR)
    # the centre keeps its colour while moving: the velocity line lies under the disc
    for _ in range(3):
        env.step({"robot_0": (0.6, 0.8), "human_0": (1.0, 0.0)})
    state = env.world_state
    frame = env.render()
    np.testing.assert_array_equal(frame[_pixel(env, *state[0, :2])], ROBOT)
    np.testing.assert_array_equal(frame[_pixel(env, *state[1, :2])], HUMAN)


def test_discs_have_their_true_radius_and_the_robot_is_drawn_on_top():
    env = parallel_env(render_mode="rgb_array", robot_radius=0.5, human_radius=0.25)
    env.reset(options={"starts": [(0.0, 0.0), (0.6, 0.0)], "goals": [(0.0, 4.0), (-4.0, 0.0)]})
    frame = env.render()
    scale = env.FRAME_SIZE[1] / (env.render_bounds[1] - env.render_bounds[0])  # px / m
    background = grid_image(env.render_bounds, env.FRAME_SIZE)
    drawn = (frame != background).any(axis=-1)
    top, left = _pixel(env, -1.0, 1.0)
    bottom, right = _pixel(env, 1.0, -1.0)
    drawn[:top] = drawn[bottom:] = drawn[:, :left] = drawn[:, right:] = False  # not the goals
    expected = math.pi * (0.5**2 + 0.25**2) * scale**2  # the two discs overlap a little
    overlap = _lens_area(0.5, 0.25, 0.6) * scale**2
    assert drawn.sum() == pytest.approx(expected - overlap, rel=0.03)
    # just inside and just outside the robot's radius, along x
    row, _ = _pixel(env, 0.0, 0.0)
    assert drawn[row, _pixel(env, -0.5 + 0.5 / scale, 0.0)[1]]
    assert not drawn[row, _pixel(env, -0.5 - 1.5 / scale, 0.0)[1]]
    # where they overlap (x in 0.35..0.5), the robot wins
    np.testing.assert_array_equal(frame[_pixel(env, 0.42, 0.0)], ROBOT)
    np.testing.assert_array_equal(frame[_pixel(env, 0.7, 0.0)], HUMAN)


def _lens_area(r1, r2, d):
    """Area of the intersection of two discs of radii r1, r2 whose centres are d apart (m^2)."""
    a = r1**2 * math.acos((d**2 + r1**2 - r2**2) / (2 * d * r1))
    b = r2**2 * math.acos((d**2 + r2**2 - r1**2) / (2 * d * r2))
    c = 0.5 * math.sqrt((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2))
    return a + b - c


def test_frame_changes_where_agents_move_and_not_when_they_stand_still():
    env = parallel_env(render_mode="rgb_array")
    env.render_caption = False  # the caption's step count changes every step
    env.reset(seed=0)
    start = env.render()
    env.step({"robot_0": (0.0, 0.0), "human_0": (0.0, 0.0)})
    np.testing.assert_array_equal(env.render(), start)  # no velocity, trail under the disc
    env.step({"robot_0": (0.0, 1.0), "human_0": (0.0, 0.0)})
    moved = env.render()
    changed = (moved != start).any(axis=-1)
    assert changed.any()
    rows, columns = np.nonzero(changed)
    # only around the robot: its disc moved 0.25 m up, its velocity line reaches 1 m beyond
    top, left = _pixel(env, -0.35, -4.0 + 0.25 + 0.3 + 1.0 + 0.1)
    bottom, right = _pixel(env, 0.35, -4.0 - 0.35)
    assert top <= rows.min() and rows.max() <= bottom
    assert left <= columns.min() and columns.max() <= right
    # the robot's old centre now shows its trail, not the robot
    assert not np.array_equal(moved[_pixel(env, 0.0, -4.0 - 0.2)], ROBOT)
    np.testing.assert_array_equal(moved[_pixel(env, 0.0, -3.75)], ROBOT)


def test_same_seed_same_frames_other_seed_other_frames():
    kwargs = {"scenario": "circle_crossing", "num_humans": 5, "render_mode": "rgb_array"}
    first, _ = _walk(parallel_env(**kwargs), seed=3, steps=25)
    again, _ = _walk(parallel_env(**kwargs), seed=3, steps=25)
    other, _ = _walk(parallel_env(**kwargs), seed=4, steps=25)
    assert len(first) == len(again) > 1
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0], other[0])


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"scenario": "square_crossing", "num_humans": 4}, {"robot_kinematics": "unicycle"}],
)
def test_rendering_changes_nothing_in_the_episode(kwargs):
    shown = parallel_env(render_mode="rgb_array", **kwargs)
    hidden = parallel_env(**kwargs)
    frames, with_frames = _walk(shown, seed=5, steps=100)
    _, without = _walk(hidden, seed=5, steps=100, render=False)
    assert len(frames) == len(with_frames) == len(without)
    for a, b in zip(with_frames, without, strict=True):
        for part_a, part_b in zip(a, b, strict=True):
            assert part_a.keys() == part_b.keys()
            for agent in part_a:
                if isinstance(part_a[agent], np.ndarray):
                    np.testing.assert_array_equal(part_a[agent], part_b[agent])
                else:
                    assert part_a[agent] == part_b[agent]
    np.testing.assert_array_equal(shown.world_state, hidden.world_state)
    assert shown.np_random.bit_generator.state == hidden.np_random.bit_generator.state
    assert hidden._trail == []  # no bookkeeping without a render mode


def test_trail_is_this_episode_only():
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    start = env.render()
    for _ in range(4):
        env.step({"robot_0": (0.0, 1.0), "human_0": (1.0, 0.0)})
    assert not np.array_equal(env.render(), start)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.render(), start)


def test_finished_human_stays_drawn_where_it_stopped():
    env = parallel_env(render_mode="rgb_array")
    env.reset(options={"starts": [(0.0, -4.0), (3.0, 0.0)], "goals": [(0.0, 4.0), (3.2, 0.0)]})
    env.step({"robot_0": (0.0, 1.0), "human_0": (0.8, 0.0)})  # the human arrives at once
    assert env.agents == ["robot_0"]
    parked = env.world_state[1, :2]
    for _ in range(3):
        env.step({"robot_0": (0.0, 1.0)})
    frame = env.render()
    np.testing.assert_array_equal(frame[_pixel(env, *parked)], HUMAN)
    np.testing.assert_array_equal(env.world_state[1, :2], parked)


def test_last_frame_renders_after_the_episode_ends():
    env = parallel_env(render_mode="rgb_array", max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        env.step({"robot_0": (0.0, 1.0), "human_0": (0.0, 0.0)})
    assert env.agents == []
    frame = env.render()
    np.testing.assert_array_equal(frame[_pixel(env, 0.0, -4.0 + 0.75)], ROBOT)


def test_render_before_reset_is_a_clear_error():
    with pytest.raises(ValueError, match=r"render\(\) was called before reset\(\)"):
        parallel_env(render_mode="rgb_array").render()
    # the AEC form: PettingZoo's order-enforcing wrapper says so first
    with pytest.raises(AssertionError, match="reset\\(\\) needs to be called before render"):
        crowdnav_v0.env(render_mode="rgb_array").render()


def test_no_render_mode_warns_and_returns_none():
    env = parallel_env()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode=None"):
        assert env.render() is None


def test_bad_render_mode_lists_the_accepted_ones():
    for mode in ("human", "rgb", "ansi"):
        with pytest.raises(ValueError, match=f"render_mode='{mode}' is not supported; accepted: "):
            parallel_env(render_mode=mode)
    with pytest.raises(ValueError, match="accepted: None, 'rgb_array'"):
        crowdnav_v0.env(render_mode="human")


def test_metadata_is_the_env_own_literal():
    metadata = crowdnav_v0.CrowdNavEnv.metadata
    assert metadata["render_modes"] == ["rgb_array"]
    assert "metadata" in vars(crowdnav_v0.CrowdNavEnv)  # its own literal, not inherited
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    assert env.metadata is not metadata and env.metadata["render_modes"] == ["rgb_array"]
    assert metadata == {**env.metadata, "render_fps": 4}  # the class literal is unchanged
    assert metadata["render_fps"] == 1 / crowdnav_pz.CrowdNavConfig().time_step


def test_aec_env_renders_the_same_frames_as_the_parallel_env():
    aec = crowdnav_v0.env(render_mode="rgb_array")
    parallel = parallel_env(render_mode="rgb_array")
    aec.reset(seed=1)
    parallel.reset(seed=1)
    assert aec.render_mode == "rgb_array"
    np.testing.assert_array_equal(aec.render(), parallel.render())
    actions = {"robot_0": np.array([0.3, 0.9]), "human_0": np.array([0.8, 0.1])}
    for _ in range(3):
        for agent in aec.possible_agents:  # one cycle: the parallel env steps once
            aec.step(actions[agent])
        parallel.step(actions)
        np.testing.assert_array_equal(aec.render(), parallel.render())
    registered = pettingzoo.make("aec", crowdnav_pz.ENV_ID, render_mode="rgb_array")
    registered.reset(seed=1)
    assert registered.render().shape == (480, 480, 3)
    raw = crowdnav_v0.raw_env(render_mode="rgb_array")
    raw.reset(seed=1)
    assert raw.render().shape == (480, 480, 3)


def test_pettingzoo_render_test():
    # render_test builds the env once with render_mode="human" only to read the metadata
    def make(render_mode):
        return crowdnav_v0.env(render_mode=None if render_mode == "human" else render_mode)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the metadata-only env is never rendered
        render_test(make)


def test_pickled_env_renders_the_same_frame():
    env = parallel_env(render_mode="rgb_array", scenario="circle_crossing", num_humans=3)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.render_mode == "rgb_array"
    first, _ = _walk(env, seed=2, steps=5)
    second, _ = _walk(clone, seed=2, steps=5)
    np.testing.assert_array_equal(first[-1], second[-1])


# ---------------------------------------------------------------------- the pure rasteriser
def test_render_frame_clips_what_lies_outside_the_bounds():
    bounds = (-2.0, 2.0, -2.0, 2.0)
    size = (120, 160)  # not square: 40 px/m across, 30 px/m down
    empty = grid_image(bounds, size)
    far = render_frame(
        positions=np.array([[50.0, 0.0], [0.0, -80.0]]),
        velocities=np.array([[-1.0, 0.0], [0.0, 1.0]]),
        radii=np.array([0.3, 0.3]),
        goals=np.array([[60.0, 0.0], [0.0, -90.0]]),
        bounds=bounds,
        size=size,
        trails=np.array([[[1e6, 0.0], [0.0, -1e6]], [[50.0, 0.0], [0.0, -80.0]]]),
    )
    assert far.shape == (120, 160, 3)
    np.testing.assert_array_equal(far, empty)
    # a trail segment crossing the view from far outside is drawn where it crosses
    crossing = render_frame(
        positions=np.array([[50.0, 1.0]]),
        velocities=np.zeros((1, 2)),
        radii=np.array([0.3]),
        goals=np.array([[50.0, 0.0]]),
        bounds=bounds,
        size=size,
        trails=np.array([[[-1e3, 1.0]], [[50.0, 1.0]]]),
    )
    changed = (crossing != empty).any(axis=-1)
    row, _ = pixel_of(0.0, 1.0, bounds, size)
    assert row == 30
    assert changed[row].all() and changed.sum() == size[1]


def test_render_frame_rejects_inconsistent_shapes():
    good = {
        "positions": np.zeros((2, 2)),
        "velocities": np.zeros((2, 2)),
        "radii": np.ones(2),
        "goals": np.zeros((2, 2)),
        "bounds": (-1.0, 1.0, -1.0, 1.0),
    }
    assert render_frame(**good).shape == (480, 480, 3)
    with pytest.raises(ValueError, match="radii"):
        render_frame(**{**good, "radii": np.ones(3)})
    with pytest.raises(ValueError, match="trails must be"):
        render_frame(**good, trails=np.zeros((4, 3, 2)))
    with pytest.raises(ValueError, match="bounds"):
        render_frame(**{**good, "bounds": (1.0, -1.0, -1.0, 1.0)})
    with pytest.raises(ValueError, match="background must be"):
        render_frame(**good, background=np.zeros((10, 10, 3), dtype=np.uint8))


def test_render_frame_default_colours_are_robot_first_then_humans():
    rng = np.random.default_rng(0)
    for num_agents in (1, 2, 6):
        world = {
            "positions": rng.uniform(-3, 3, (num_agents, 2)),
            "velocities": rng.uniform(-1, 1, (num_agents, 2)),
            "radii": np.full(num_agents, 0.3),
            "goals": rng.uniform(-3, 3, (num_agents, 2)),
            "bounds": (-5.0, 5.0, -5.0, 5.0),
            "trails": rng.uniform(-3, 3, (7, num_agents, 2)),
        }
        explicit = np.tile(HUMAN, (num_agents, 1))
        explicit[0] = ROBOT
        np.testing.assert_array_equal(
            render_frame(**world), render_frame(**world, colours=explicit)
        )


def test_render_fps_follows_the_time_step():
    assert parallel_env().metadata["render_fps"] == 4.0
    fast = parallel_env(time_step=0.1, render_mode="rgb_array")
    assert fast.metadata["render_fps"] == pytest.approx(10.0)
    assert crowdnav_v0.CrowdNavEnv.metadata["render_fps"] == 4  # the class literal is untouched


def test_frames_are_captioned_with_step_time_and_outcome_and_carry_a_legend():
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    env.step({"robot_0": (0.0, 0.0), "human_0": (0.0, 0.0)})
    frames.append(env.render())
    env.render_caption = False
    bare = env.render()
    captioned = frames[1]
    differs = (captioned != bare).any(axis=-1)
    rows, columns = np.nonzero(differs)
    height, width = captioned.shape[:2]
    # the caption at the top left and the legend at the bottom left, nothing elsewhere
    top = rows < height // 8
    bottom = rows > height - height // 8
    assert top.any() and bottom.any() and (top | bottom).all()
    assert columns.max() < width * 0.8
    # the legend shows the robot's and the humans' colours; the caption changed with the step
    legend = captioned[height - height // 8 :]
    assert (legend == ROBOT).all(axis=-1).any() and (legend == HUMAN).all(axis=-1).any()
    caption_rows = slice(0, height // 8)
    assert (frames[0][caption_rows] != frames[1][caption_rows]).any()
    assert rendering.step_caption(1, 0.25, None) == "step 1  t 0.25 s  running"
    assert rendering.step_caption(40, 0.25, "success") == "step 40  t 10.00 s  success"


def test_caption_text_is_the_fonts_glyphs_and_is_clipped_at_the_edges():
    from crowdnav_pz.glyphs import GLYPH_HEIGHT, GLYPHS, draw_text, text_size

    frame = np.zeros((20, 40, 3), dtype=np.uint8)
    height, width = draw_text(frame, "1", 0, 0, (255, 255, 255))
    assert (height, width) == (GLYPH_HEIGHT, 5) == text_size("1")
    lit = frame[..., 0] > 0
    expected = np.array([[(row >> (4 - k)) & 1 for k in range(5)] for row in GLYPHS["1"]])
    np.testing.assert_array_equal(lit[:7, :5], expected.astype(bool))
    assert not lit[:, 5:].any()
    assert text_size("ab", 2) == (2 * GLYPH_HEIGHT, 2 * 11)
    assert text_size("A?") == text_size("a#")  # upper case as lower, unknown as '?'
    # partly outside the frame: no error, only the visible part is drawn
    frame[:] = 0
    draw_text(frame, "step 12", 15, 30, (0, 255, 0), box=(9, 9, 9))
    assert (frame[15:, 30:, 1] == 255).any() and frame[:13, :28].max() == 0
