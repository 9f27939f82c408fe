"""Hypothesis hardening of the agents' public entry points.

Covered: the Gymnasium single-agent views (random, often invalid, actions) and ORCA (random
crowds; random, often invalid, observations and pure-function inputs).

The common property: every rejection is a ``ValueError`` with a message naming what was wrong,
nothing else escapes, and whatever is accepted gives finite numbers inside their ranges.

Comments marked ``FOUND`` pin, with ``@example``, an input that these tests found the package
mishandling (each comment gives the input, the old symptom and the fix).
"""

from __future__ import annotations

import math

import numpy as np
from hardening_support import INVALID, VALID, action_value, nonfinite
from hypothesis import assume, example, given, note, settings
from hypothesis import strategies as st

from crowdnav_pz.agents.policies.orca import (
    LP3_SPEED_TOLERANCE,
    RADIUS_MARGIN,
    ORCAPolicy,
    orca_velocities,
)
from crowdnav_pz.observation import build_observations

# --------------------------------------------------------------------------- the views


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
    from crowdnav_pz.agents.views.envs import HumanNavEnv, RobotNavEnv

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
