"""Hypothesis hardening of the env's public entry points.

Covered: env construction and ``reset`` (random, often invalid, keyword arguments), ``step``
(random action dicts: valid, NaN, inf, huge, wrongly shaped, wrong types, missing and unknown
agents) and random valid rollouts.

The common property: every rejection is a ``ValueError`` with a message naming what was wrong,
nothing else escapes, and whatever is accepted gives finite numbers inside their ranges.

Comments marked ``FOUND`` pin, with ``@example``, an input that these tests found the package
mishandling (each comment gives the input, the old symptom and the fix).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from hardening_support import EITHER, INVALID, VALID, action_value, finite, head_to_goal, nonfinite
from hypothesis import assume, example, given, note, settings
from hypothesis import strategies as st

from crowdnav_pz import OUTCOMES, SCENARIOS, RewardConfig, parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.crowdnav_v0 import CrowdNavEnv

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
