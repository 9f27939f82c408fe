"""Hypothesis hardening of the public entry points.

Covered: env construction and ``reset`` (random, often invalid, keyword arguments), ``step``
(random action dicts: valid, NaN, inf, huge, wrongly shaped, wrong types, missing and unknown
agents), random valid rollouts, ORCA (random crowds; random, often invalid, observations and
pure-function inputs) and the shapers (DTA and NRS over random trajectories).

The common property: every rejection is a ``ValueError`` with a message naming what was wrong,
nothing else escapes, and whatever is accepted gives finite numbers inside their ranges.

Comments marked ``FOUND`` pin, with ``@example``, an input that these tests found the package
mishandling (each comment gives the input, the old symptom and the fix).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, example, given, note, settings
from hypothesis import strategies as st

from crowdnav_pz import OUTCOMES, SCENARIOS, RewardConfig, parallel_env
from crowdnav_pz.agents.orca import LP3_SPEED_TOLERANCE, RADIUS_MARGIN, ORCAPolicy, orca_velocities
from crowdnav_pz.crowdnav_v0 import CrowdNavEnv
from crowdnav_pz.observation import build_observations
from crowdnav_pz.shaping import DTAShaper, NRSShaper, Subgoal, SubgoalSeries, make_shaper

# --------------------------------------------------------------------------- helpers

NUMERIC_FIELDS = (
    "robot_radius",
    "robot_v_pref",
    "human_radius",
    "human_v_pref",
    "circle_radius",
    "start_noise",
    "square_width",
)
"""``CrowdNavConfig`` fields that take one real number."""

BAD_NUMBERS: tuple[object, ...] = (
    0,
    0.0,
    -0.0,
    -1,
    -0.25,
    math.nan,
    math.inf,
    -math.inf,
    1e300,
    -1e300,
    1e-320,
    10**400,  # a Python int beyond every float
    True,
    "0.25",
    None,
    [0.25],
    1j,
)
"""Values that no numeric field should take silently (some are valid for some fields)."""


def bad_number() -> st.SearchStrategy[object]:
    """Any of :data:`BAD_NUMBERS` or any float at all (NaN, inf, subnormal, huge)."""
    return st.one_of(st.sampled_from(BAD_NUMBERS), st.floats())


VALID_FIELD_VALUES: dict[str, st.SearchStrategy[object]] = {
    "robot_radius": st.floats(0.05, 0.6),
    "robot_v_pref": st.floats(0.1, 3.0),
    "human_radius": st.floats(0.05, 0.6),
    "human_v_pref": st.floats(0.1, 3.0),
    "circle_radius": st.floats(2.0, 8.0),
    "start_noise": st.floats(0.0, 1.0),
    "square_width": st.floats(4.0, 15.0),
}


@st.composite
def env_kwargs(draw: st.DrawFn) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Keyword arguments for ``parallel_env``, and the ``RewardConfig`` kwargs (or None) when
    ``reward`` is to be built inside the test (its construction is part of what is tested)."""
    kwargs: dict[str, Any] = {}
    reward_kwargs: dict[str, Any] | None = None
    wild = False  # whether a size field may be out of its sane range
    for name in draw(st.sets(st.sampled_from(NUMERIC_FIELDS), max_size=3)):
        if draw(st.booleans()):
            kwargs[name] = draw(VALID_FIELD_VALUES[name])
        else:
            kwargs[name] = draw(bad_number())
            wild = wild or "v_pref" not in name
    if draw(st.booleans()):
        kwargs["scenario"] = draw(
            st.one_of(
                st.sampled_from(SCENARIOS),
                st.sampled_from(["corridor", "", "Paper", None, 3, ("paper",)]),
            )
        )
    if draw(st.booleans()):
        kwargs["num_humans"] = draw(
            st.one_of(
                st.integers(1, 6),
                st.sampled_from([0, -1, 1.0, 2.5, True, "2", None, np.int64(2)]),
            )
        )
    if draw(st.booleans()):
        kwargs["robot_kinematics"] = draw(
            st.sampled_from(["holonomic", "unicycle", "diff", "", None, 1])
        )
    timing = draw(st.sampled_from(["default", "limit", "cycles", "bad"]))
    if timing == "limit":
        kwargs["time_step"] = draw(st.sampled_from([0.1, 0.2, 0.25, 0.5, 1.0]))
        kwargs["time_limit"] = draw(st.sampled_from([2.0, 5.0, 10.0, 25.0]))
    elif timing == "cycles":
        kwargs["time_step"] = draw(st.one_of(st.sampled_from([0.1, 0.25, 1.0]), bad_number()))
        kwargs["max_cycles"] = draw(
            st.one_of(st.integers(1, 200), st.sampled_from([0, -3, 2.0, True, None, 10**400]))
        )
    elif timing == "bad":
        name = draw(st.sampled_from(["time_step", "time_limit"]))
        kwargs[name] = draw(bad_number())
    reward = draw(st.sampled_from(["default", "name", "config", "bad"]))
    if reward == "name":
        kwargs["reward"] = draw(st.sampled_from(["paper", "crowdnav", "scr"]))
    elif reward == "bad":
        kwargs["reward"] = draw(st.sampled_from(["nice", "", None, 5, {"preset": "paper"}]))
    elif reward == "config":
        reward_kwargs = {}
        if draw(st.booleans()):
            reward_kwargs["preset"] = draw(
                st.sampled_from(["paper", "crowdnav", "scr", "nice", None])
            )
        for name, valid in (
            ("success_reward", st.floats(-2.0, 2.0)),
            ("collision_penalty", st.floats(-1.0, 0.0)),
            ("discomfort_dist", st.floats(0.0, 0.5)),
            ("discomfort_factor", st.floats(0.0, 2.0)),
        ):
            if draw(st.booleans()):
                reward_kwargs[name] = draw(st.one_of(valid, valid, bad_number()))
    # Not with wild sizes: they are refused anyway (lengths <= 1e4 m). FOUND: grid_image drew one
    # line per metre, so parallel_env(render_mode="rgb_array", robot_radius=1e6) took ~18 s;
    # the grid is now coarsened to at most MAX_GRID_LINES lines.
    if not wild and draw(st.integers(0, 9)) == 0:
        kwargs["render_mode"] = draw(st.sampled_from(["rgb_array", "human", ""]))
    if draw(st.integers(0, 14)) == 0:
        kwargs["num_robots"] = 2  # not an argument
    return kwargs, reward_kwargs


def head_to_goal(env: CrowdNavEnv) -> dict[str, np.ndarray]:
    """Every live agent's action towards its goal at ``v_pref`` (the robot's unicycle form
    keeps its heading, which faces the goal after ``reset``)."""
    state = env.world_state
    actions = {}
    for name in env.agents:
        i = env.possible_agents.index(name)
        px, py, _, _, _, gx, gy, v_pref, _ = state[i]
        if i == 0 and env.config.robot_kinematics == "unicycle":
            actions[name] = np.array([v_pref, 0.0])
            continue
        to_goal = np.array([gx - px, gy - py])
        distance = float(np.hypot(*to_goal))
        actions[name] = to_goal / distance * v_pref if distance > 0 else np.zeros(2)
    return actions


def assert_step_output_finite(env: CrowdNavEnv, output: tuple[Any, ...]) -> None:
    """Observations finite float32 in their space; rewards and infos' numbers finite."""
    observations, rewards, terminations, truncations, infos = output
    space = env.observation_space(env.possible_agents[0])
    assert set(observations) == set(rewards) == set(terminations) == set(truncations)
    assert set(observations) == set(infos)
    for agent, observation in observations.items():
        assert observation.dtype == np.float32
        assert np.isfinite(observation).all(), (agent, observation)
        assert space.contains(observation), (agent, observation)
        assert isinstance(rewards[agent], float) and math.isfinite(rewards[agent])
        info = infos[agent]
        assert math.isfinite(info["d_min"]), info  # there is always a neighbour
        assert all(math.isfinite(value) for value in info["reward_terms"].values()), info
        assert info["outcome"] in (None, *OUTCOMES)


def assert_names_a_field(error: ValueError, names: set[str]) -> None:
    """The message is non-empty and names one of the offending arguments."""
    message = str(error)
    assert message, "a ValueError without a message"
    assert any(name in message for name in names), (message, names)


# --------------------------------------------------------------------------- 1. construction


# FOUND: each @example below is an argument that let something other than a ValueError escape,
# or gave non-finite observations; CrowdNavConfig and RewardConfig now check types before
# arithmetic, and bound every length (1e4 m), speed (100 m/s), time step (60 s), episode
# (1e7 steps), crowd (1000 humans) and reward parameter (1e6).
@settings(max_examples=600, deadline=None)
@given(drawn=env_kwargs(), seed=st.integers(0, 2**32 - 1))
# time_step=1e-320 (or time_step=1e-300, time_limit=1e10): time_limit / time_step overflows to
# inf and CrowdNavConfig.__post_init__'s round(inf) raises OverflowError.
@example(drawn=({"time_step": 1e-320}, None), seed=0)
# A Python int beyond every float: math.isfinite(10**400) raises OverflowError in
# crowdnav_pz.config._positive (any numeric field), and max_cycles=10**400 overflows in
# episode.build_config (max_cycles * time_step).
@example(drawn=({"robot_radius": 10**400}, None), seed=0)
@example(drawn=({"time_step": 0.25, "max_cycles": 10**400}, None), seed=0)
# RewardConfig(success_reward="1") (or None, or 10**400): np.isfinite raises TypeError in
# RewardConfig.__post_init__; RewardConfig(discomfort_factor=[0.25]) raises TypeError at its
# "< 0" comparison.
@example(drawn=({}, {"success_reward": "1"}), seed=0)
@example(drawn=({}, {"discomfort_factor": [0.25]}), seed=0)
# robot_v_pref=1e300: the ValueError comes from gymnasium's Box ("Box low is out of bounds of
# the dtype range, low=-1e+300") and names no field.
@example(drawn=({"robot_v_pref": 1e300}, None), seed=0)
# robot_radius=1e300 (or circle_radius / start_noise / square_width = 1e300 with their
# scenario) is accepted, but the float32 observations hold inf (radius or positions).
@example(drawn=({"robot_radius": 1e300}, None), seed=0)
@example(drawn=({"scenario": "circle_crossing", "circle_radius": 1e300}, None), seed=0)
# time_step=1e300 with max_cycles=1 is accepted; the first step moves the robot by 1e300 m,
# so its float32 observation holds inf.
@example(drawn=({"time_step": 1e300, "max_cycles": 1}, None), seed=0)
def test_construction_accepts_or_names_the_field_and_valid_worlds_stay_finite(
    drawn: tuple[dict[str, Any], dict[str, Any] | None], seed: int
) -> None:
    """Property: ``parallel_env(**kwargs)`` (and ``RewardConfig(**kw)``) either succeed or
    raise a ValueError whose message names an offending argument; a world that is built
    resets (or refuses with a ValueError naming ``num_humans``) to finite float32 observations
    inside the observation space, and one step towards the goals keeps them so."""
    kwargs, reward_kwargs = drawn
    kwargs = dict(kwargs)
    names = set(kwargs)
    try:
        if reward_kwargs is not None:
            names |= {"reward", *reward_kwargs}
            kwargs["reward"] = RewardConfig(**reward_kwargs)
        env = parallel_env(**kwargs)
    except ValueError as error:
        assert_names_a_field(error, names)
        return
    note(f"config: {env.config}")
    try:
        observations, infos = env.reset(seed=seed)
    except ValueError as error:  # a random scenario too crowded to place its humans
        assert env.config.scenario != "paper"
        assert_names_a_field(error, {"num_humans"})
        return
    space = env.observation_space("robot_0")
    assert list(observations) == env.possible_agents == list(infos)
    for observation in observations.values():
        assert observation.dtype == np.float32
        assert np.isfinite(observation).all(), observation
        assert space.contains(observation), observation
    assert env.state_space.contains(env.state())
    assert_step_output_finite(env, env.step(head_to_goal(env)))
    assert env.state_space.contains(env.state())
    if env.render_mode == "rgb_array":
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.shape == (*env.FRAME_SIZE, 3)


# --------------------------------------------------------------------------- 2. step()

VALID, INVALID, EITHER = "valid", "invalid", "either"
"""Tags of a drawn action: must be accepted, must be refused, or may be either."""

finite = st.floats(-1e6, 1e6, allow_nan=False)
huge = st.sampled_from([1e30, -1e30, 1e300, -1e300, 2e6])
component = st.one_of(finite, finite, huge)
nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def action_value(draw: st.DrawFn, valid_only: bool = False) -> tuple[object, str]:
    """One agent's action and its tag (:data:`VALID`, :data:`INVALID`, :data:`EITHER`)."""
    kinds = ["valid"] if valid_only else ["valid", "nonfinite", "shape", "type", "odd"]
    kind = draw(st.sampled_from(kinds))
    form = draw(st.sampled_from(["tuple", "list", "float64", "float32", "int"]))
    if kind == "valid":
        x, y = draw(component), draw(component)
        if form == "float32":
            value = np.array([x, y], dtype=np.float32)
            finite32 = bool(np.isfinite(value).all())
            return value, VALID if finite32 else INVALID  # 1e300 is inf in float32
        if form == "int":
            return np.array([int(max(-1e15, min(1e15, x))), int(y % 1e6)]), VALID
        return _shaped(form, [x, y]), VALID
    if kind == "nonfinite":
        values = [draw(component), draw(component)]
        values[draw(st.integers(0, 1))] = draw(nonfinite)
        return _shaped("float64" if form in ("float32", "int") else form, values), INVALID
    if kind == "shape":
        return draw(
            st.sampled_from(
                [
                    np.zeros(3),
                    np.zeros((2, 2)),
                    np.zeros((1, 2)),
                    np.zeros(1),
                    np.zeros(0),
                    1.0,
                    np.float64(0.5),
                    (),
                    [],
                    [[0.0, 0.0]],
                    (0.0, 0.0, 0.0),
                    [1.0, [2.0]],
                    None,
                ]
            )
        ), INVALID
    if kind == "type":
        return draw(
            st.sampled_from(["fast", b"ab", {"vx": 1.0}, object(), {1.0, 2.0}, iter([1.0, 2.0])])
        ), INVALID
    # FOUND (fixed: refused now): complex numbers (imaginary part dropped with a warning),
    # numeric strings, bools and object arrays were converted to float silently
    if draw(st.booleans()):
        return np.array([0.5, -0.25], dtype=np.float16), VALID
    return draw(
        st.sampled_from(
            [
                np.array([1.0 + 1.0j, 0.0]),
                np.array([1.0 + 0.0j, 0.0]),
                ("1", "2"),
                (True, False),
                np.array([True, True]),
                np.array([1, 2], dtype=object),
            ]
        )
    ), INVALID


def _shaped(form: str, values: list[float]) -> object:
    if form == "tuple":
        return tuple(values)
    if form == "list":
        return list(values)
    return np.array(values, dtype=np.float64)


@st.composite
def action_dict(draw: st.DrawFn, live: list[str]) -> tuple[object, str]:
    """An actions argument for ``step`` and its tag."""
    if draw(st.integers(0, 19)) == 0:  # not a Mapping at all
        return draw(st.sampled_from([None, [(0.0, 0.0)] * len(live), (0.0, 0.0), "go"])), INVALID
    # all agents valid, or all but one, or anything at all
    mode = draw(st.sampled_from(["valid", "one", "any"]))
    odd_one = draw(st.sampled_from(live))
    actions: dict[object, object] = {}
    tags = []
    for name in live:
        free = mode == "any" or (mode == "one" and name == odd_one)
        if free and draw(st.integers(0, 5)) == 0:
            tags.append(INVALID)  # missing agent
            continue
        value, tag = draw(action_value(valid_only=not free))
        actions[name] = value
        tags.append(tag)
    if mode != "valid" and draw(st.integers(0, 5)) == 0:
        key = draw(st.sampled_from(["robot_1", "human_99", "Robot_0", "", 0, None, ("robot_0",)]))
        actions[key] = (0.0, 0.0)
        tags.append(INVALID)
    tag = INVALID if INVALID in tags else EITHER if EITHER in tags else VALID
    return actions, tag


@settings(max_examples=700, deadline=None)
@given(
    data=st.data(),
    seed=st.integers(0, 2**32 - 1),
    scenario=st.sampled_from(SCENARIOS),
    humans=st.integers(1, 4),
    kinematics=st.sampled_from(["holonomic", "unicycle"]),
    warmup=st.integers(0, 2),
)
def test_step_refuses_bad_actions_cleanly_and_accepts_every_finite_velocity(
    data: st.DataObject,
    seed: int,
    scenario: str,
    humans: int,
    kinematics: str,
    warmup: int,
) -> None:
    """Property: ``step(actions)`` either raises a ValueError whose message names the action
    or agent at fault, leaving the env exactly as it was (a following valid step works), or
    steps with finite observations (in their space), rewards and infos. Actions that must be
    refused (NaN, inf, wrong shape or type, missing or unknown agents, not a dict) are;
    every finite 2-vector, however huge, is accepted."""
    humans = 1 if scenario == "paper" else humans
    env = parallel_env(scenario=scenario, num_humans=humans, robot_kinematics=kinematics)
    env.reset(seed=seed)
    for _ in range(warmup):
        if env.agents:
            env.step(head_to_goal(env))
    assume(env.agents)
    actions, tag = data.draw(action_dict(list(env.agents)), label="actions")
    before = (env.world_state, env.num_steps, list(env.agents), env.outcome)
    try:
        output = env.step(actions)  # type: ignore[arg-type]
    except ValueError as error:
        assert tag != VALID, f"a valid action was refused: {error}"
        message = str(error)
        assert "action" in message or "agent" in message, message
        np.testing.assert_array_equal(env.world_state, before[0])
        assert (env.num_steps, list(env.agents), env.outcome) == before[1:]
        assert_step_output_finite(env, env.step(head_to_goal(env)))  # still usable
        return
    assert tag != INVALID, f"an invalid action was accepted: {actions!r}"
    assert_step_output_finite(env, output)
    assert env.num_steps == before[1] + 1


@st.composite
def layout(draw: st.DrawFn, agents: int, limit: float) -> tuple[object, bool]:
    """A ``starts`` or ``goals`` reset option for ``agents`` agents and whether it is valid: a
    finite ``(agents, 2)`` array with every coordinate within ``+-limit``."""
    kind = draw(st.sampled_from(["valid", "valid", "valid", "value", "shape", "type"]))
    coordinate = st.floats(-limit, limit)
    points = draw(st.lists(st.tuples(coordinate, coordinate), min_size=agents, max_size=agents))
    array = np.array(points, dtype=np.float64)
    if kind == "valid":
        return draw(st.sampled_from([array, array.tolist(), array.astype(np.float32)])), True
    if kind == "value":
        bad = draw(st.one_of(nonfinite, st.floats(limit * 1.01, 1e300), st.just(-2 * limit)))
        array[draw(st.integers(0, agents - 1)), draw(st.integers(0, 1))] = bad
        return array, False
    if kind == "shape":
        wrong = [array[:-1], array[:, :1], array[None], np.zeros((agents, 3)), []]
        return draw(st.sampled_from(wrong)), False
    junk = ["origin", None, {"robot_0": (0, 0)}, [["a", "b"]] * agents]
    return draw(st.sampled_from(junk)), False


@settings(max_examples=400, deadline=None)
@given(
    data=st.data(),
    scenario=st.sampled_from(SCENARIOS),
    humans=st.integers(1, 4),
    which=st.sampled_from(["both", "starts", "goals", "neither"]),
    extra=st.booleans(),
)
def test_reset_options_refuse_bad_layouts_and_place_good_ones_exactly(
    data: st.DataObject, scenario: str, humans: int, which: str, extra: bool
) -> None:
    """Property: ``reset(options={"starts": ..., "goals": ...})`` either raises a ValueError
    naming the option (missing partner, wrong shape or type, non-finite, beyond the scenario's
    extent + 1 m) or starts everyone exactly there, with finite observations in their space
    that stay so after a step; unknown keys only warn."""
    humans = 1 if scenario == "paper" else humans
    env = parallel_env(scenario=scenario, num_humans=humans)
    limit = env.config.position_bound - env.config.max_v_pref * env.config.time_limit
    options: dict[str, object] = {"colour": "red"} if extra else {}
    valid = which in ("both", "neither")
    for key in ("starts", "goals"):
        if which in ("both", key):
            options[key], ok = data.draw(layout(1 + humans, limit), label=key)
            valid = valid and ok
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the warning on unknown keys
        try:
            observations, _ = env.reset(seed=0, options=options)
        except ValueError as error:
            assert not valid, f"valid options refused: {error}"
            assert "option" in str(error) or "starts" in str(error), str(error)
            return
    assert valid, f"invalid options accepted: {options!r}"
    space = env.observation_space("robot_0")
    for observation in observations.values():
        assert np.isfinite(observation).all() and space.contains(observation), observation
    if which == "both":
        np.testing.assert_array_equal(
            env.world_state[:, 0:2], np.asarray(options["starts"], dtype=np.float64)
        )
        np.testing.assert_array_equal(
            env.world_state[:, 5:7], np.asarray(options["goals"], dtype=np.float64)
        )
    assert_step_output_finite(env, env.step(head_to_goal(env)))


@settings(max_examples=300, deadline=None)
@given(
    view=st.sampled_from(["robot", "human"]),
    kinematics=st.sampled_from(["holonomic", "unicycle"]),
    seed=st.integers(0, 2**32 - 1),
    actions=st.lists(action_value(), min_size=1, max_size=8),
)
def test_single_agent_views_refuse_bad_actions_and_stay_usable(
    view: str, kinematics: str, seed: int, actions: list[tuple[object, str]]
) -> None:
    """Property: the Gymnasium views (``RobotNavEnv``, ``HumanNavEnv``) refuse exactly the
    actions the parallel env refuses, with a ValueError naming the action, without moving the
    world; accepted actions give a finite observation in the space and a finite reward."""
    from crowdnav_pz.agents.views import HumanNavEnv, RobotNavEnv

    cls = RobotNavEnv if view == "robot" else HumanNavEnv
    env = cls(scenario="circle_crossing", num_humans=2, robot_kinematics=kinematics)
    observation, _ = env.reset(seed=seed)
    assert np.isfinite(observation).all()
    for action, tag in actions:
        before = env.parallel_env.world_state
        try:
            observation, reward, terminated, truncated, _ = env.step(action)
        except ValueError as error:
            assert tag != VALID, f"a valid action was refused: {error}"
            assert "action" in str(error), str(error)
            np.testing.assert_array_equal(env.parallel_env.world_state, before)
            continue
        assert tag != INVALID, f"an invalid action was accepted: {action!r}"
        assert np.isfinite(observation).all() and env.observation_space.contains(observation)
        assert math.isfinite(reward)
        if terminated or truncated:
            break


def reward_range_check(
    reward: float, terms: Mapping[str, float], config: RewardConfig, dt: float
) -> None:
    """The reward is the sum of its terms, exactly one of which may be non-zero, each in the
    range its preset allows."""
    assert reward == pytest.approx(sum(terms.values()), abs=1e-12)
    assert sum(value != 0.0 for value in terms.values()) <= 1, terms
    assert terms["goal"] in (0.0, config.success_reward)
    assert terms["collision"] in (0.0, config.collision_penalty)
    discomfort = terms["discomfort"]
    dd = config.discomfort_dist
    if config.preset == "paper":
        assert discomfort == 0.0 or -0.1 - 0.5 * dd - 1e-12 <= discomfort <= -0.1 + 1e-12
    else:
        assert -dd * config.discomfort_factor * dt - 1e-12 <= discomfort <= 0.0


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scenario=st.sampled_from(SCENARIOS),
    humans=st.integers(1, 5),
    kinematics=st.sampled_from(["holonomic", "unicycle"]),
    preset=st.sampled_from(["paper", "crowdnav", "scr"]),
    human_policy=st.sampled_from(["orca", "random"]),
    moves=st.lists(st.tuples(finite, finite), min_size=10, max_size=60),
    scale=st.sampled_from([1e-3, 1.0, 3.0]),
)
# FOUND (fixed: the factor is clipped at 0): with the scr preset a discomfort term could be
# positive (~+1e-18):
# the env's speed clip leaves an ORCA human at speed 1.0000000000000002 for v_pref 1, so
# rewards.reward_terms' factor (1 - speed / v_pref) is -2.2e-16 and flips the sign. The
# example: circle_crossing, 2 ORCA humans, the robot standing still, seed 10. Smaller:
# parallel_env(reward="scr"); reset(seed=0, options={"starts": [(0, 0), (0.75, 0)],
# "goals": [(0, 4), (4, 0)]}); step({"robot_0": (0, 0), "human_0": np.float32 array
# (0.97092944, -0.23936586)}) gives human_0 a reward of +1.39e-18.
@example(
    seed=10,
    scenario="circle_crossing",
    humans=2,
    kinematics="holonomic",
    preset="scr",
    human_policy="orca",
    moves=[(0.0, 0.0)] * 18,
    scale=1e-3,
)
def test_random_valid_rollouts_stay_finite_within_speed_and_reward_ranges(
    seed: int,
    scenario: str,
    humans: int,
    kinematics: str,
    preset: str,
    human_policy: str,
    moves: list[tuple[float, float]],
    scale: float,
) -> None:
    """Property: along random valid rollouts (random robot commands, ORCA or random humans)
    every observation is finite and in its space, no agent moves faster than its ``v_pref``
    (+1e-6), and every reward is the sum of its terms within the preset's range; the episode
    ends only with an outcome, and a step after the end is a ValueError."""
    humans = 1 if scenario == "paper" else humans
    env = parallel_env(
        scenario=scenario, num_humans=humans, robot_kinematics=kinematics, reward=preset
    )
    config = env.config
    observations, _ = env.reset(seed=seed)
    orca = ORCAPolicy()
    v_pref = np.array([config.robot_v_pref] + [config.human_v_pref] * humans)
    for t, move in enumerate(moves):
        command = np.array(move) * scale / 1e6  # from tiny up to a few m/s (clipped)
        actions: dict[str, Any] = {"robot_0": command}
        for k, name in enumerate(env.agents):
            if name != "robot_0":
                actions[name] = (
                    orca.act(observations[name])
                    if human_policy == "orca"
                    else np.roll(command, k) * (-1) ** k
                )
        if "robot_0" not in env.agents:
            break
        output = env.step(actions)
        observations = output[0]
        assert_step_output_finite(env, output)
        speed = np.hypot(*env.world_state[:, 2:4].T)
        assert (speed <= v_pref + 1e-6).all(), (speed, v_pref)
        for name, reward in output[1].items():
            reward_range_check(reward, output[4][name]["reward_terms"], config.reward, 0.25)
        if not env.agents:
            assert output[4]["robot_0"]["outcome"] in OUTCOMES
            assert env.outcome in OUTCOMES
            assert env.outcome != "timeout" or t + 1 == config.max_steps
            with pytest.raises(ValueError, match="after the episode ended"):
                env.step(actions)
            break


# --------------------------------------------------------------------------- 3. ORCA


def orca_speed_limit(v_pref: np.ndarray, used_lp3: np.ndarray) -> np.ndarray:
    """The speed ``ORCAPolicy.act_batch`` may return: ``v_pref`` up to float32 rounding where
    ``linearProgram2`` succeeded; where the 3-D fallback ran, RVO2's own float32 result may
    leave the disc by up to ``LP3_SPEED_TOLERANCE`` relative (beyond that it is capped)."""
    return np.where(used_lp3, v_pref * (1 + LP3_SPEED_TOLERANCE) + 1e-6, v_pref * (1 + 1e-6) + 1e-7)


@st.composite
def crowd(draw: st.DrawFn) -> np.ndarray:
    """A (n, 9) full state ``[px, py, vx, vy, r, gx, gy, v_pref, theta]`` of 2..8 agents in a
    box, radii 0.1..0.5 m, v_pref 0.1..2 m/s, current speeds up to v_pref, no two overlapping
    (agents that would overlap an earlier one are left out); every value is float32-exact."""
    half = draw(st.floats(0.6, 3.0))
    unit = st.floats(-1.0, 1.0)
    agents = draw(
        st.lists(
            st.tuples(
                unit,
                unit,
                st.floats(0.1, 0.5),
                st.floats(0.1, 2.0),
                st.floats(0.0, 1.0),
                st.floats(0.0, 2 * math.pi),
                st.floats(-4.0, 4.0),
                st.floats(-4.0, 4.0),
            ),
            min_size=2,
            max_size=8,
        )
    )
    rows: list[list[float]] = []
    for ux, uy, radius, v_pref, fraction, heading, gx, gy in agents:
        px, py = ux * half, uy * half
        if any(math.hypot(px - q[0], py - q[1]) < radius + q[4] + 1e-6 for q in rows):
            continue
        speed = fraction * v_pref
        vx, vy = speed * math.cos(heading), speed * math.sin(heading)
        rows.append([px, py, vx, vy, radius, gx, gy, v_pref, heading])
    assume(len(rows) >= 2)
    return np.array(rows, dtype=np.float32).astype(np.float64)


LP3_LEAVES_THE_DISC = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.0],
        [-1.54150390625, 0.0, 0.5403022766113281, 0.8414709568023682, 0.109375, 0, 0, 1, 1],
        [-0.90234375, -1.203125, 0.07073719799518585, 0.9974949955940247, 0.3125, 0, 0, 1, 1.5],
        [-0.78955078125, 0.90234375, 0.0, 0.0, 0.2734375, 0.0, 0.0, 1.0, 0.0],
    ]
)
"""A crowd of 4 (full states) in which agent 3 needs ``linearProgram3`` and gets the velocity
(0.337493896484375, 0.97393798828125): speed 1.0308 on a v_pref = 1 disc."""


# FOUND: where linearProgram3 runs, RVO2's result can leave the max-speed disc by far more than
# float32 rounding: LP3_LEAVES_THE_DISC gives agent 3 a speed of 1.0308 for v_pref 1 (about
# 0.3 % of the LP3 decisions of random crowds exceed v_pref by > 1e-4 relative, up to ~3 %);
# pyrvo returns the very same velocity. ORCAPolicy.act_batch now scales such a velocity back
# to v_pref (solve keeps RVO2's).
@settings(max_examples=800, deadline=None)
@given(state=crowd())
@example(state=LP3_LEAVES_THE_DISC)
def test_orca_crowds_are_finite_capped_and_feasible_pairs_never_overlap(
    state: np.ndarray,
) -> None:
    """Property: ORCA's velocities for every agent of a random crowd are finite with speed
    <= v_pref (up to rounding, see :func:`orca_speed_limit`); and for every pair of agents
    whose 2-D linear program was feasible (no ``linearProgram3`` fallback), moving both at
    their new velocities for one step (0.25 s) leaves them apart: centre distance >= the sum
    of the true radii (1e-6 tolerance) and even >= the sum of ORCA's radii ``r + 0.01`` (1e-5
    tolerance); a pair that did not overlap in ORCA's radii does not touch at any time within
    the step."""
    policy = ORCAPolicy()
    observations = build_observations(state)
    solution = policy.solve(observations)
    velocity = policy.act_batch(observations).astype(np.float64)
    assert velocity.shape == (len(state), 2)
    assert np.isfinite(velocity).all()
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    v_pref = state[:, 7]
    assert (speed <= orca_speed_limit(v_pref, solution.used_lp3)).all(), (speed, v_pref)
    capped = np.any(velocity != solution.velocity, axis=1)  # only linearProgram3's, if any
    assert (solution.used_lp3 | ~capped).all()
    feasible = ~solution.used_lp3
    note(f"feasible: {feasible.tolist()}")
    dt = policy.time_step
    position, radius = state[:, 0:2], state[:, 4]
    after = position + velocity * dt
    for i in range(len(state)):
        for j in range(i + 1, len(state)):
            if not (feasible[i] and feasible[j]):
                continue
            orca_sum = radius[i] + radius[j] + 2 * RADIUS_MARGIN
            distance = float(np.hypot(*(after[i] - after[j])))
            assert distance >= radius[i] + radius[j] - 1e-6, (i, j, distance)
            assert distance >= orca_sum - 1e-5, (i, j, distance, orca_sum)
            start = float(np.hypot(*(position[i] - position[j])))
            if start >= orca_sum:  # apart in ORCA's radii: no contact during the step
                p = position[j] - position[i]
                v = velocity[j] - velocity[i]
                vv = float(v @ v)
                t = 0.0 if vv == 0.0 else min(max(-float(p @ v) / vv, 0.0), dt)
                closest = float(np.hypot(*(p + v * t)))
                assert closest >= orca_sum - 1e-5, (i, j, closest, orca_sum)


@st.composite
def orca_observations(draw: st.DrawFn) -> tuple[object, bool]:
    """An ``act_batch`` argument and whether it is a valid observation array: 2-D of width
    ``9 + 5k``, real (not bool), finite in float32, radii and v_pref >= 0."""
    valid_shape = draw(st.booleans())
    if valid_shape:
        shape: tuple[int, ...] = (draw(st.integers(0, 3)), 9 + 5 * draw(st.integers(0, 3)))
    else:
        shape = tuple(draw(st.lists(st.integers(0, 15), max_size=3)))
    size = int(np.prod(shape))
    values = draw(
        st.lists(
            st.one_of(
                st.floats(-10.0, 10.0),
                st.floats(-10.0, 10.0),
                st.floats(-10.0, 10.0),
                st.floats(width=32),
                st.sampled_from([1e39, -1e39, 0.0]),
            ),
            min_size=size,
            max_size=size,
        )
    )
    array = np.array(values, dtype=np.float64).reshape(shape)
    if array.ndim == 2 and array.shape[1] >= 9 and draw(st.booleans()):
        array[:, [4, 7, *range(13, array.shape[1], 5)]] **= 2  # radii and v_pref >= 0, mostly
    if draw(st.booleans()):
        array = np.nan_to_num(array, nan=0.5, posinf=1e30, neginf=-1e30)
    dtype = draw(st.sampled_from(["float32", "float64", "float64", "int64", "bool", "complex"]))
    if dtype == "int64":
        array = np.nan_to_num(array, posinf=0.0, neginf=0.0).clip(-100, 100).astype(np.int64)
    elif dtype == "bool":
        array = array > 0
    elif dtype == "complex":
        array = array.astype(np.complex128)
    else:
        with np.errstate(over="ignore"):
            array = array.astype(dtype)
    valid = (
        array.ndim == 2
        and array.shape[1] >= 9
        and (array.shape[1] - 9) % 5 == 0
        and dtype in ("float32", "float64", "int64")
    )
    if valid:
        with np.errstate(over="ignore"):
            as32 = array.astype(np.float32)
        valid = bool(np.isfinite(as32).all())
        checked = [4, 7, *range(13, array.shape[1], 5)]
        valid = valid and bool((as32[:, checked] >= 0).all())
    return array, valid


@settings(max_examples=900, deadline=None)
@given(drawn=orca_observations())
def test_orca_policy_refuses_bad_observations_and_caps_the_rest(
    drawn: tuple[np.ndarray, bool],
) -> None:
    """Property: ``ORCAPolicy.act_batch`` raises a ValueError naming the problem for every
    malformed observation array (wrong ndim or width, non-real or bool dtype, NaN/inf or
    beyond float32, negative radius or v_pref), and returns finite float32 velocities of
    speed <= v_pref (see :func:`orca_speed_limit`) for every valid one, however extreme its
    (finite) values; ``solve`` and ``act`` agree with it."""
    observations, valid = drawn
    policy = ORCAPolicy()
    try:
        with np.errstate(all="ignore"):  # extreme finite values may overflow on the way
            solution = policy.solve(observations)
            velocity = policy.act_batch(observations)
    except ValueError as error:
        assert not valid, f"a valid observation was refused: {error}"
        assert str(error).startswith(("observations", "radius", "v_pref")), str(error)
        return
    assert valid, "an invalid observation array was accepted"
    assert velocity.dtype == np.float32 and velocity.shape == (observations.shape[0], 2)
    assert np.isfinite(velocity).all(), velocity
    speed = np.hypot(*velocity.astype(np.float64).T)
    v_pref = observations[:, 7].astype(np.float32).astype(np.float64)
    assert (speed <= orca_speed_limit(v_pref, solution.used_lp3)).all(), (speed, v_pref)
    uncapped = ~solution.used_lp3  # act_batch is solve's velocity, but for the lp3 cap
    np.testing.assert_array_equal(solution.velocity[uncapped], velocity[uncapped])
    if len(observations):
        with np.errstate(all="ignore"):
            single = policy.act(observations[0])
        np.testing.assert_array_equal(single, velocity[0])


ORCA_KWARGS = {"time_step": 0.25, "time_horizon": 5.0, "neighbor_dist": 10.0, "max_neighbors": 10}


@st.composite
def orca_arguments(draw: st.DrawFn) -> tuple[dict[str, np.ndarray], str | None]:
    """Arguments of :func:`orca_velocities` for B decisions among N neighbours, and the name
    of the argument that was corrupted (None: all valid)."""
    batch, count = draw(st.integers(1, 3)), draw(st.integers(1, 4))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    arguments = {
        "position": rng.uniform(-3, 3, (batch, 2)),
        "velocity": rng.uniform(-1, 1, (batch, 2)),
        "radius": rng.uniform(0.1, 0.5, batch),
        "max_speed": rng.uniform(0.1, 2.0, batch),
        "pref_velocity": rng.uniform(-1, 1, (batch, 2)),
        "neighbor_position": rng.uniform(-3, 3, (batch, count, 2)),
        "neighbor_velocity": rng.uniform(-1, 1, (batch, count, 2)),
        "neighbor_radius": rng.uniform(0.1, 0.5, (batch, count)),
    }
    corrupt = draw(st.sampled_from([None, None, "value", "negative", "shape"]))
    if corrupt is None:
        return arguments, None
    if corrupt == "negative":
        name = draw(st.sampled_from(["radius", "max_speed", "neighbor_radius"]))
        array = arguments[name].copy()
        array.flat[draw(st.integers(0, array.size - 1))] = -draw(st.floats(0.01, 1.0))
    elif corrupt == "value":
        name = draw(st.sampled_from(sorted(arguments)))
        array = arguments[name].copy()
        array.flat[draw(st.integers(0, array.size - 1))] = draw(nonfinite)
    else:
        name = draw(st.sampled_from(sorted(arguments)))
        array = arguments[name]
        array = draw(st.sampled_from([array[..., :1], array[None], array.reshape(-1)[:1]]))
        if array.shape == arguments[name].shape:
            array = array[None]
    arguments[name] = array
    return arguments, name


# FOUND (fixed: it now checks values too): orca_velocities validated shapes and parameters
# only; a NaN/inf value or a negative radius/max_speed was silently accepted (a NaN neighbour
# position was ignored, a NaN own position gave the preferred velocity, an inf preferred
# velocity a NaN velocity, a negative max_speed a speed above it).
@settings(max_examples=300, deadline=None)
@given(drawn=orca_arguments())
@example(
    drawn=(
        {
            "position": np.array([[math.nan, 0.0]]),
            "velocity": np.zeros((1, 2)),
            "radius": np.array([0.3]),
            "max_speed": np.array([1.0]),
            "pref_velocity": np.array([[1.0, 0.0]]),
            "neighbor_position": np.array([[[1.0, 0.0]]]),
            "neighbor_velocity": np.zeros((1, 1, 2)),
            "neighbor_radius": np.array([[0.3]]),
        },
        "position",
    )
)
def test_orca_velocities_refuses_bad_values_and_shapes(
    drawn: tuple[dict[str, np.ndarray], str | None],
) -> None:
    """Property: :func:`orca_velocities` raises a ValueError naming the argument when one
    argument has a wrong shape, a NaN/inf value or a negative radius/max_speed; on valid
    arguments it returns finite (B, 2) velocities of speed <= max_speed (up to 5 %: the
    linearProgram3 excess pinned by the crowd test is not this test's concern)."""
    arguments, corrupted = drawn
    try:
        with np.errstate(all="ignore"):
            velocity = orca_velocities(**arguments, **ORCA_KWARGS)
    except ValueError as error:
        assert corrupted is not None, f"valid arguments refused: {error}"
        assert str(error).startswith(f"{corrupted} "), (corrupted, str(error))
        return
    assert corrupted is None, f"corrupted {corrupted!r} accepted, gave {velocity.tolist()}"
    assert np.isfinite(velocity).all()
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    assert (speed <= arguments["max_speed"] * 1.05 + 1e-5).all()


# --------------------------------------------------------------------------- 4. shaping

GAMMA = 0.9**0.25
"""The learner's per-step discount in the paper's world."""


def flag_series(size: int, edges: list[tuple[int, int]], chain: bool) -> SubgoalSeries:
    """Subgoals ``g0 .. g{size-1}``; ``g_j`` holds when ``observation[j] == 1``."""

    def flag(j: int) -> Callable[[np.ndarray], np.ndarray]:
        return lambda observation: np.asarray(observation)[..., j] == 1.0

    subgoals = [Subgoal(f"g{j}", flag(j)) for j in range(size)]
    if chain:
        return SubgoalSeries.chain(subgoals)
    return SubgoalSeries.dag(subgoals, [(f"g{a}", f"g{b}") for a, b in edges])


@st.composite
def trajectories(draw: st.DrawFn, size: int) -> list[tuple[list[tuple[float, int]], str]]:
    """Episodes of env-like rewards: each a list of ``(reward, subgoal bits of s')`` and an
    outcome (``abandoned``: reset mid-episode). Rewards follow the paper preset: 0 or a
    discomfort in [-0.2, 0) while running; the final step's is +1 on success, -0.25 on
    collision, 0 or a discomfort on timeout."""
    episodes = []
    for _ in range(draw(st.integers(1, 8))):
        outcome = draw(st.sampled_from([*OUTCOMES, "abandoned"]))
        steps = []
        for _ in range(draw(st.integers(1, 15))):
            reward = draw(st.one_of(st.just(0.0), st.floats(-0.2, 0.0, exclude_max=True)))
            steps.append((reward, draw(st.integers(0, 2**size - 1))))
        if outcome == "success":
            steps[-1] = (1.0, steps[-1][1])
        elif outcome == "collision":
            steps[-1] = (-0.25, steps[-1][1])
        episodes.append((steps, outcome))
    return episodes


@settings(max_examples=400, deadline=None)
@given(
    data=st.data(),
    size=st.integers(1, 4),
    chain=st.booleans(),
    alpha_v=st.one_of(st.floats(1e-3, 1.0), st.just(1.0)),
    gamma_v=st.floats(0.05, 0.99),
    gamma=st.floats(0.5, 1.0),
    update_on_failure=st.booleans(),
    zero_terminal_potential=st.booleans(),
    outcome_with_step=st.booleans(),
)
def test_dta_values_stay_finite_and_within_the_bounds_the_rewards_imply(
    data: st.DataObject,
    size: int,
    chain: bool,
    alpha_v: float,
    gamma_v: float,
    gamma: float,
    update_on_failure: bool,
    zero_terminal_potential: bool,
    outcome_with_step: bool,
) -> None:
    """Property: over many episodes of random env-like rewards and random subgoal patterns,
    on chains and partially ordered series, with and without the open-point options, DTA's
    table V stays finite and within ``[min(0, r_min), max(0, r_max)] / (1 - gamma_v)`` (every
    target ``r_h + gamma_v^k V(z')`` lies there by induction and V moves towards targets by
    ``alpha_v <= 1``); F is finite and ``|F| <= (1 + gamma) max|V|``, potentials too. NRS on
    the same trajectories gives F in ``{gamma eta - eta, gamma eta, -eta, 0}`` and counts the
    same subgoals."""
    forward = [(a, b) for a in range(size) for b in range(a + 1, size)]  # always a DAG
    edges = data.draw(st.lists(st.sampled_from(forward), max_size=4)) if forward else []
    series = flag_series(size, edges, chain)
    shaper = DTAShaper(
        series,
        gamma=gamma,
        alpha_v=alpha_v,
        gamma_v=gamma_v,
        update_on_failure=update_on_failure,
        zero_terminal_potential=zero_terminal_potential,
    )
    eta = data.draw(st.floats(-2.0, 2.0), label="eta")
    nrs = NRSShaper(series, gamma=gamma, eta=eta, zero_terminal_potential=zero_terminal_potential)
    nrs_values = [gamma * eta - eta, gamma * eta, -eta, 0.0]
    episodes = data.draw(trajectories(size), label="episodes")
    rewards = [reward for steps, _ in episodes for reward, _ in steps]
    low = min(0.0, *rewards) / (1 - gamma_v)
    high = max(0.0, *rewards) / (1 - gamma_v)
    tol = 1e-9 * max(1.0, high - low)

    def bits(code: int) -> np.ndarray:
        return np.array([(code >> j) & 1 for j in range(size)], dtype=np.float32)

    for steps, outcome in episodes:
        s = bits(0)
        shaper.reset(s)
        nrs.reset(s)
        for t, (reward, code) in enumerate(steps):
            s_next = bits(code)
            last = t == len(steps) - 1 and outcome != "abandoned"
            given_outcome = outcome if last and outcome_with_step else None
            F_nrs = nrs.step(s, reward, s_next, last, outcome=given_outcome)
            assert min(abs(F_nrs - value) for value in nrs_values) <= 1e-12, (F_nrs, nrs_values)
            F = shaper.step(s, reward, s_next, last, outcome=given_outcome)
            values = shaper.values
            assert math.isfinite(F)
            assert abs(F) <= (1 + gamma) * max(-low, high) + tol
            assert np.isfinite(values).all()
            assert (values >= low - tol).all() and (values <= high + tol).all(), values
            assert math.isfinite(shaper.accumulated_reward)
            s = s_next
        if outcome != "abandoned":
            shaper.end_episode(outcome)
            nrs.end_episode(outcome)
            assert nrs.summary()["subgoals"] == shaper.summary()["subgoals"]
        values = shaper.values
        assert np.isfinite(values).all()
        assert (values >= low - tol).all() and (values <= high + tol).all(), values
        assert 0 <= shaper.abstract_state < series.num_states
        batch = np.stack([bits(code) for code in range(2**size)])
        potentials = shaper.potential_batch(batch, np.arange(2**size) % 2 == 0)
        assert np.isfinite(potentials).all()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scenario=st.sampled_from(SCENARIOS),
    humans=st.integers(1, 3),
    method=st.sampled_from(["dta", "nrs"]),
    zero_terminal_potential=st.booleans(),
    eta=st.floats(-5.0, 5.0),
    episodes=st.integers(1, 4),
)
def test_shapers_on_env_episodes_give_finite_bounded_shaping(
    seed: int,
    scenario: str,
    humans: int,
    method: str,
    zero_terminal_potential: bool,
    eta: float,
    episodes: int,
) -> None:
    """Property: DTA and NRS (default series: pass behind each human) driven through the
    learner's protocol by real robot observations, rewards and outcomes of episodes with
    ORCA humans and a noisy straight-to-goal robot give finite F; NRS's F is one of
    ``gamma eta - eta, gamma eta, -eta, 0``; DTA's V stays within the reward bounds."""
    humans = 1 if scenario == "paper" else humans
    options: dict[str, object] = {"zero_terminal_potential": zero_terminal_potential}
    if method == "nrs":
        options["eta"] = eta
    else:
        options.update(alpha_v=0.5, gamma_v=0.9, update_on_failure=True)
    shaper = make_shaper(method, gamma=GAMMA, num_humans=humans, **options)
    env = parallel_env(scenario=scenario, num_humans=humans, max_cycles=40)
    rng = np.random.default_rng(seed)
    orca = ORCAPolicy()
    low, high = -0.25 / (1 - 0.9), 1.0 / (1 - 0.9)
    for episode in range(episodes):
        observations, _ = env.reset(seed=seed + episode)
        shaper.reset(observations["robot_0"])
        while env.agents:
            actions = {
                name: orca.act(observations[name]) for name in env.agents if name != "robot_0"
            }
            actions["robot_0"] = orca.act(observations["robot_0"]) + rng.normal(0, 0.5, 2)
            s = observations["robot_0"]
            observations, rewards, *_, infos = env.step(actions)
            done = not env.agents
            F = shaper.step(
                s,
                rewards["robot_0"],
                observations["robot_0"],
                done,
                outcome=infos["robot_0"]["outcome"] if done else None,
            )
            assert math.isfinite(F)
            if method == "nrs":
                candidates = [GAMMA * eta - eta, GAMMA * eta, -eta, 0.0]
                assert min(abs(F - c) for c in candidates) <= 1e-12, (F, candidates)
            else:
                assert abs(F) <= (1 + GAMMA) * high + 1e-9
        shaper.end_episode(env.outcome)
        values = np.array(shaper.summary()["values"])
        assert np.isfinite(values).all()
        assert (values >= low - 1e-9).all() and (values <= high + 1e-9).all()


BAD_STEP_ARGUMENTS: dict[str, list[object]] = {
    # the last one: a Python int beyond every float
    "reward": [math.nan, math.inf, -math.inf, np.float32("nan"), "0.1", None, True, 10**400],
    "done": [None, "yes", 2, 1.0, [True]],
    "outcome": ["win", 3, "SUCCESS"],
    "observation": [np.zeros((1, 14)), np.zeros(()), np.zeros((14, 1)), "s"],
    "next_observation": [np.zeros(13), np.zeros((2, 14)), np.zeros(()), np.zeros(9)],
}
"""Arguments of ``step`` that every shaper must refuse (``observation`` is only used by its
shape by DTA, so only shapes are listed for it)."""


@settings(max_examples=300, deadline=None)
@given(
    method=st.sampled_from(["none", "dta", "nrs"]),
    argument=st.sampled_from(sorted(BAD_STEP_ARGUMENTS)),
    choice=st.integers(0, 99),
    reward=st.floats(-0.25, 1.0),
    steps=st.integers(0, 3),
)
# FOUND (fixed): reward=10**400 (a Python int too large for a float) made
# crowdnav_pz.shaping.potential.check_finite's math.isfinite raise OverflowError, not ValueError.
@example(method="dta", argument="reward", choice=7, reward=0.0, steps=0)
def test_shaper_step_refuses_bad_arguments_without_changing_its_state(
    method: str, argument: str, choice: int, reward: float, steps: int
) -> None:
    """Property: a shaper's ``step`` raises a ValueError with a message for a bad reward,
    done flag, outcome or observation, and is then unchanged (same ``state_dict``: phase,
    abstract state, values) and keeps working (a following valid step gives a finite F)."""
    shaper = make_shaper(method, gamma=GAMMA, num_humans=1)
    env = parallel_env()
    observations, _ = env.reset(seed=0)
    s = observations["robot_0"]
    shaper.reset(s)
    for _ in range(steps):
        s_next = env.step(head_to_goal(env))[0]["robot_0"]
        shaper.step(s, reward, s_next, False)
        s = s_next
    choices = BAD_STEP_ARGUMENTS[argument]
    bad = choices[choice % len(choices)]
    call: dict[str, Any] = {"observation": s, "reward": reward, "next_observation": s}
    call["done"] = argument == "outcome"  # an outcome is only accepted on the final step
    call[argument] = bad
    before = shaper.state_dict()
    try:
        F = shaper.step(
            call["observation"],
            call["reward"],
            call["next_observation"],
            call["done"],
            outcome=call.get("outcome"),
        )
    except ValueError as error:
        assert str(error), "a ValueError without a message"
        assert shaper.state_dict() == before
        assert math.isfinite(shaper.step(s, reward, s, False))
        return
    pytest.fail(f"{argument}={bad!r} was accepted (F={F!r})")


def test_nrs_and_dta_constructors_refuse_non_series() -> None:
    """The shaper classes refuse a missing series with a ValueError naming it."""
    for cls in (DTAShaper, NRSShaper):
        with pytest.raises(ValueError, match="series"):
            cls(None, gamma=GAMMA)  # type: ignore[arg-type]
