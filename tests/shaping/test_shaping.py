"""The shaping package: the behind-cone, subgoal series, DTA (by hand), NRS, the factory,
resuming, bad input, and potential-based shaping's policy invariance on small exact MDPs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdnav_pz import OUTCOMES, parallel_env
from crowdnav_pz.shaping import (
    ANGLE_TOLERANCE_DEG,
    RECORDED_WHEN_SET,
    RECORDED_WHEN_SET_BY_METHOD,
    SHAPING_METHODS,
    SHAPING_OPTION_HELP,
    SHAPING_OPTIONS,
    DTAShaper,
    NoShaper,
    NRSShaper,
    Subgoal,
    SubgoalSeries,
    behind_angle,
    behind_human,
    behind_human_subgoal,
    default_series,
    in_cone,
    make_shaper,
    resolve_options,
    shaping_term,
)
from crowdnav_pz.shaping.distance import GoalDistanceShaper
from crowdnav_pz.shaping.subgoals import CONE_HIGH_DEG, CONE_LOW_DEG

GAMMA = 0.9**0.25  # the learner's per-step discount, 0.9 ** (dt v_pref) = 0.9740037464252967


def observation(robot=(0.0, 0.0), humans=(((0.0, 0.0), (1.0, 0.0)),), goal=(0.0, 4.0)):
    """A robot observation ``[own 9 | (px, py, vx, vy, r) per human]``, float32."""
    values = [robot[0], robot[1], 0.0, 0.0, 0.3, goal[0], goal[1], 1.0, 0.0]
    for (px, py), (vx, vy) in humans:
        values += [px, py, vx, vy, 0.3]
    return np.array(values, dtype=np.float32)


# One human at the origin walking along +x: the robot at (1, 0) is in front (0 degrees), at
# (-1, 0) behind (180 degrees).
FRONT = observation(robot=(1.0, 0.0))
BEHIND = observation(robot=(-1.0, 0.0))


def cones(*behind: bool) -> np.ndarray:
    """Robot at the origin, human ``i`` at ``(0, 2 (i + 1))``; the robot is behind human ``i``
    (human walking away from it, 180 degrees) iff ``behind[i]``, else in front (0 degrees)."""
    humans = [((0.0, 2.0 * (i + 1)), (0.0, 1.0 if b else -1.0)) for i, b in enumerate(behind)]
    return observation(humans=humans)


def flag_series(names="ABC", edges=()):
    """A series whose subgoal ``names[j]`` holds when ``observation[j] == 1``."""

    def flag(j):
        return lambda obs: np.asarray(obs)[..., j] == 1.0

    return SubgoalSeries([Subgoal(name, flag(j)) for j, name in enumerate(names)], edges)


def flags(*on: int, size: int = 9) -> np.ndarray:
    out = np.zeros(size, dtype=np.float32)
    out[list(on)] = 1.0
    return out


# --------------------------------------------------------------------------- the cone
@pytest.mark.parametrize(
    ("robot", "angle", "inside"),
    [
        ((-1.0, 0.0), 180.0, True),  # straight behind
        ((1.0, 0.0), 0.0, False),  # straight in front
        ((0.0, 1.0), 90.0, False),  # left side
        ((0.0, -1.0), 270.0, False),  # right side
        ((-1.0, 1.0), 135.0, True),  # exactly on the lower boundary
        ((-1.0, -1.0), 225.0, True),  # exactly on the upper boundary
        ((-1.0, 1.001), None, False),  # just outside the lower boundary (134.97 degrees)
        ((-1.0, 0.999), None, True),  # just inside (135.03 degrees)
        ((-1.0, -1.001), None, False),  # just outside the upper boundary
    ],
)
def test_behind_cone_on_hand_made_geometries(robot, angle, inside):
    obs = observation(robot=robot)
    if angle is not None:
        assert behind_angle(obs) == angle  # exact: atan2 of the cross and dot products
    assert bool(behind_human(obs)) is inside


@pytest.mark.parametrize(
    ("velocity", "relative", "expected"),
    [
        ((1, 0), (-1, 1), 135.0),
        ((1, 0), (-1, -1), 225.0),
        ((0, 1), (-1, -1), 135.0),
        ((1, 1), (-1, 0), 135.0),
        ((1, 1), (0, -1), 225.0),
        ((-1, 0), (1, -1), 135.0),
        ((3, 4), (-7, -1), 135.0),
        ((3, 4), (1, -7), 225.0),
        ((2, 0), (-3, 3), 135.0),
    ],
)
def test_exact_boundaries_are_exactly_135_or_225_and_inside(velocity, relative, expected):
    human = (0.5, -2.0)
    robot = (human[0] + relative[0], human[1] + relative[1])
    obs = observation(robot=robot, humans=[(human, velocity)])
    assert behind_angle(obs) == expected
    assert behind_human(obs)


@settings(max_examples=200, deadline=None)
@given(
    vx=st.integers(-40, 40),
    vy=st.integers(-40, 40),
    scale=st.integers(1, 5),
    px=st.integers(-10, 10),
    py=st.integers(-10, 10),
    upper=st.booleans(),
)
def test_integer_boundary_geometries_are_in_the_cone_and_one_degree_out_is_not(
    vx, vy, scale, px, py, upper
):
    if vx == 0 and vy == 0:
        vx = 1
    # d = scale * R(+-135 deg) v * sqrt(2): integer, exactly on the boundary.
    dx, dy = (-vx + vy, -vx - vy) if upper else (-vx - vy, vx - vy)
    obs = observation(robot=(px + scale * dx, py + scale * dy), humans=[((px, py), (vx, vy))])
    assert behind_angle(obs) == (225.0 if upper else 135.0)
    assert behind_human(obs)
    # Rotate d one degree out of the cone: never inside.
    turn = math.radians(1.0 if upper else -1.0)
    ox = scale * (dx * math.cos(turn) - dy * math.sin(turn))
    oy = scale * (dx * math.sin(turn) + dy * math.cos(turn))
    outside = observation(robot=(px + ox, py + oy), humans=[((px, py), (vx, vy))])
    assert not behind_human(outside)


def test_angle_agrees_with_the_difference_of_headings_away_from_rounding():
    rng = np.random.default_rng(3)
    obs = np.stack(
        [observation(robot=r, humans=[(h, v)]) for r, h, v in rng.normal(size=(500, 3, 2))]
    )
    own, human = obs[:, :2].astype(np.float64), obs[:, 9:11].astype(np.float64)
    velocity = obs[:, 11:13].astype(np.float64)
    d = own - human
    reference = np.degrees(
        np.arctan2(d[:, 1], d[:, 0]) - np.arctan2(velocity[:, 1], velocity[:, 0])
    )
    angle = behind_angle(obs)
    assert angle.shape == (500,)
    assert ((angle >= 0) & (angle < 360)).all()
    np.testing.assert_allclose(np.cos(np.radians(angle)), np.cos(np.radians(reference)), atol=1e-9)
    np.testing.assert_allclose(np.sin(np.radians(angle)), np.sin(np.radians(reference)), atol=1e-9)
    np.testing.assert_array_equal(behind_human(obs), (angle >= 135) & (angle <= 225))


def test_a_human_at_rest_gives_no_angle_and_no_subgoal():
    still = observation(robot=(-1.0, 0.0), humans=[((0.0, 0.0), (0.0, 0.0))])
    assert math.isnan(behind_angle(still))
    assert not behind_human(still)
    assert not in_cone(np.nan)


def test_cone_tolerance_accepts_rounding_only():
    assert in_cone(135.0 - ANGLE_TOLERANCE_DEG / 2) and in_cone(225.0 + ANGLE_TOLERANCE_DEG / 2)
    assert not in_cone(135.0 - 1e-6) and not in_cone(225.0 + 1e-6)
    assert in_cone(np.nextafter(135.0, 0.0))  # one ulp below, as the heading difference gives


def test_behind_human_is_batched_and_picks_the_right_human():
    batch = np.stack([cones(True, False), cones(False, True), cones(True, True)])
    np.testing.assert_array_equal(behind_human(batch, 0), [True, False, True])
    np.testing.assert_array_equal(behind_human(batch, 1), [False, True, True])
    grid = np.broadcast_to(FRONT, (2, 3, FRONT.size)).copy()
    grid[1, 2] = BEHIND
    assert behind_human(grid).tolist() == [[False] * 3, [False, False, True]]
    assert behind_angle(grid).shape == (2, 3)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((FRONT, 1), "human=1 is out of range.*accepted 0..0"),
        ((FRONT, -1), "human=-1 must be an integer >= 0"),
        ((FRONT, 0.5), "human=0.5 must be an integer"),
        ((FRONT[:12], 0), "last axis of 12; expected 9 \\+ 5 k"),
    ],
)
def test_cone_rejects_bad_arguments(args, message):
    with pytest.raises(ValueError, match=message):
        behind_human(*args)


# --------------------------------------------------------------------------- series
def test_chain_states_and_progress_ignore_out_of_order_achievements():
    series = SubgoalSeries.chain(flag_series("AB").subgoals)
    assert series.is_chain and series.num_states == 3
    assert series.states == (frozenset(), frozenset("A"), frozenset("AB"))
    assert series.available(0) == ("A",) and series.available(2) == ()
    z = series.advance(0, flags(1))  # B before A: does not count
    assert z == 0
    z = series.advance(z, flags(0, 1))  # A and B together: only A (B was not available)
    assert z == series.index({"A"}) == 1
    z = series.advance(z, flags())  # nothing: A is never lost
    assert z == 1
    z = series.advance(z, flags(1))
    assert z == series.index(["A", "B"]) == 2
    assert series.advance(z, flags()) == 2


def test_dag_any_available_subgoal_and_simultaneous_ones_all_count():
    series = flag_series("ABC")  # unordered
    assert not series.is_chain and series.num_states == 8
    assert series.states[0] == frozenset() and series.states[-1] == frozenset("ABC")
    assert [len(s) for s in series.states] == [0, 1, 1, 1, 2, 2, 2, 3]
    assert series.states[1:4] == (frozenset("A"), frozenset("B"), frozenset("C"))
    z = series.advance(0, flags(2))  # C first is fine
    assert series.achieved(z) == frozenset("C")
    z = series.advance(z, flags(0, 1))  # A and B on the same step: both
    assert series.achieved(z) == frozenset("ABC")


def test_dag_with_edges_enumerates_down_sets_and_waits_for_predecessors():
    series = flag_series("ABC", edges=[("A", "C"), ("B", "C")])
    assert series.states == (
        frozenset(),
        frozenset("A"),
        frozenset("B"),
        frozenset("AB"),
        frozenset("ABC"),
    )
    z = series.advance(0, flags(0, 2))  # C needs A and B: only A
    assert series.achieved(z) == frozenset("A")
    assert series.available(z) == ("B",)
    z = series.advance(z, flags(1, 2))  # B now; C was not available before the step
    assert series.achieved(z) == frozenset("AB")
    z = series.advance(z, flags(2))
    assert series.achieved(z) == frozenset("ABC")
    with pytest.raises(ValueError, match="not a reachable abstract state"):
        series.index({"C"})
    with pytest.raises(ValueError, match="unknown subgoal 'D'"):
        series.index({"D"})


@settings(max_examples=60, deadline=None)
@given(bits=st.lists(st.integers(0, 7), min_size=1, max_size=20), edges=st.booleans())
def test_advance_batch_matches_advance_row_by_row(bits, edges):
    series = flag_series("ABC", edges=[("A", "C")] if edges else ())
    batch = np.stack([flags(*[j for j in range(3) if b >> j & 1]) for b in bits])
    for z in range(series.num_states):
        expected = [series.advance(z, row) for row in batch]
        assert series.advance_batch(z, batch).tolist() == expected
        assert all(series.achieved(z) <= series.achieved(e) for e in expected)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: flag_series("AB", edges=[("A", "B"), ("B", "A")]), "cycle: 'A' -> 'B' -> 'A'"),
        (lambda: flag_series("ABC", edges=[("A", "B"), ("B", "C"), ("C", "B")]), "'B' -> 'C'"),
        (lambda: flag_series("A", edges=[("A", "A")]), "cycle: 'A' -> 'A'"),
        (lambda: flag_series("AB", edges=[("A", "Z")]), "unknown subgoal 'Z'"),
        (lambda: flag_series("AB", edges=[("A",)]), "must be a pair"),
        (lambda: flag_series("AA"), "'A' appears twice"),
        (lambda: SubgoalSeries([]), "at least one subgoal"),
        (lambda: SubgoalSeries(["A"]), "is not a Subgoal"),
        (lambda: flag_series("ABCDEFGHIJKLM"), "more than 4096 abstract states"),
        (lambda: default_series(0), "num_humans=0 must be an integer >= 1"),
        (lambda: default_series(13), "accepted 1..12 humans"),
        (lambda: Subgoal("", lambda o: o), "non-empty string"),
        (lambda: Subgoal("A", 3), "is not callable"),
        (lambda: behind_human_subgoal(-2), "human=-2"),
    ],
)
def test_series_validation_names_the_problem(build, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(".", r"\.")):
        build()


def test_default_series():
    one = default_series(1)
    assert one.is_chain and one.names == ("behind human_0",) and one.num_states == 2
    three = default_series(3)
    assert three.names == ("behind human_0", "behind human_1", "behind human_2")
    assert three.edges == () and three.num_states == 8
    z = three.advance(0, cones(False, True, False))
    assert three.achieved(z) == {"behind human_1"}
    assert three.any_satisfied(
        np.stack([cones(False, False, False), cones(False, False, True)])
    ).tolist() == [False, True]


# --------------------------------------------------------------------------- DTA by hand
def expect(shaper, transition, want):
    """One step ``(s, r, s', done, outcome)``, then the hand-computed ``(F, r_h, k, z, V)``
    (``r_h``, ``k``, ``z`` and ``V`` as they are after this step's updates)."""
    s, r, s_next, done, outcome = transition
    F, r_h, k, z, V = want
    assert shaper.step(s, r, s_next, done, outcome=outcome) == pytest.approx(F, abs=1e-12)
    assert shaper.accumulated_reward == pytest.approx(r_h, abs=1e-12)
    assert shaper.duration == k
    assert shaper.abstract_state == z
    np.testing.assert_allclose(shaper.values, V, rtol=0, atol=1e-12)


# The scripted trajectory: front, front, front, behind (subgoal), behind, goal. Rewards
# -0.2, -0.1, 0, -0.1, +1. alpha_v = 0.5, gamma_v = 0.9, gamma = 0.9 ** 0.25.
def episode_1(shaper, outcome_in_step=True):
    """V = [0, 0] before: every F is 0."""
    shaper.reset(FRONT)
    # F = g*0 - 0 = 0; r_h = 0.9^0 * -0.2 = -0.2; k = 1
    expect(shaper, (FRONT, -0.2, FRONT, False, None), (0.0, -0.2, 1, 0, [0, 0]))
    # r_h = -0.2 + 0.9^1 * -0.1 = -0.29; k = 2
    expect(shaper, (FRONT, -0.1, FRONT, False, None), (0.0, -0.29, 2, 0, [0, 0]))
    # subgoal: r_h = -0.29 + 0.9^2 * 0 = -0.29, k = 3;
    # V0 += 0.5 (-0.29 + 0.9^3 * V1 - V0) = 0.5 (-0.29 + 0 - 0) = -0.145; restart r_h = 0, k = 0
    expect(shaper, (FRONT, 0.0, BEHIND, False, None), (0.0, 0.0, 0, 1, [-0.145, 0]))
    # z1: r_h = 0.9^0 * -0.1 = -0.1; k = 1 (F = g V1 - V1 = 0)
    expect(shaper, (BEHIND, -0.1, BEHIND, False, None), (0.0, -0.1, 1, 1, [-0.145, 0]))
    # goal: r_h = -0.1 + 0.9^1 * 1 = 0.8, k = 2; V1 += 0.5 (0.8 - 0) = 0.4; then r_h, k = 0
    outcome = "success" if outcome_in_step else None
    if outcome_in_step:
        expect(shaper, (BEHIND, 1.0, FRONT, True, outcome), (0.0, 0.0, 0, 1, [-0.145, 0.4]))
    else:  # the update waits for end_episode: r_h = 0.8, k = 2 pending, V unchanged
        expect(shaper, (BEHIND, 1.0, FRONT, True, None), (0.0, 0.8, 2, 1, [-0.145, 0.0]))
        assert shaper.phase == "terminal"
    shaper.end_episode("success")
    assert shaper.summary() == {"subgoals": 1, "values": pytest.approx([-0.145, 0.4])}
    assert shaper.abstract_state == 1 and shaper.phase == "idle"


def episode_2(shaper, final_F=-0.010398501429881302):
    """V = [-0.145, 0.4] before; F now uses the V of before each step's update."""
    shaper.reset(FRONT)
    # F = (g - 1) V0 = -0.025996253574703254 * -0.145 = 0.0037694567683319714; r_h = -0.2
    expect(
        shaper,
        (FRONT, -0.2, FRONT, False, None),
        (0.0037694567683319714, -0.2, 1, 0, [-0.145, 0.4]),
    )
    expect(
        shaper,
        (FRONT, -0.1, FRONT, False, None),
        (0.0037694567683319714, -0.29, 2, 0, [-0.145, 0.4]),
    )
    # subgoal: F = g V1 - V0 = 0.9740037464252967 * 0.4 + 0.145 = 0.5346014985701187 (old V0);
    # V0 += 0.5 (-0.29 + 0.729 * 0.4 + 0.145) = 0.5 * 0.1466 = 0.0733 -> V0 = -0.0717
    expect(
        shaper, (FRONT, 0.0, BEHIND, False, None), (0.5346014985701187, 0.0, 0, 1, [-0.0717, 0.4])
    )
    # F = (g - 1) V1 = -0.010398501429881302; r_h = -0.1, k = 1
    expect(
        shaper,
        (BEHIND, -0.1, BEHIND, False, None),
        (-0.010398501429881302, -0.1, 1, 1, [-0.0717, 0.4]),
    )
    # goal: F with V1 before the update; r_h = 0.8, k = 2; V1 += 0.5 (0.8 - 0.4) -> 0.6
    expect(shaper, (BEHIND, 1.0, FRONT, True, "success"), (final_F, 0.0, 0, 1, [-0.0717, 0.6]))
    shaper.end_episode("success")


def test_dta_follows_algorithm_1_by_hand_with_the_papers_options():
    shaper = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5, gamma_v=0.9)
    episode_1(shaper)
    episode_2(shaper)
    # Collision without a subgoal, no update on failure (the paper): V unchanged.
    shaper.reset(FRONT)
    # F = (g - 1) V0 = 0.025996253574703254 * 0.0717 = 0.0018639313813062232; r_h = -0.1
    expect(
        shaper,
        (FRONT, -0.1, FRONT, False, None),
        (0.0018639313813062232, -0.1, 1, 0, [-0.0717, 0.6]),
    )
    # collision: same F (s' not terminal-zeroed); r_h = -0.1 + 0.9 * -0.25 = -0.325: dropped
    expect(
        shaper,
        (FRONT, -0.25, FRONT, True, "collision"),
        (0.0018639313813062232, 0.0, 0, 0, [-0.0717, 0.6]),
    )
    shaper.end_episode("collision")
    assert shaper.summary() == {"subgoals": 0, "values": pytest.approx([-0.0717, 0.6])}
    # Collision on the step that achieves the subgoal: Algorithm 1's subgoal update fires.
    shaper.reset(FRONT)
    # F = g * 0.6 + 0.0717 = 0.656102247855178; r_h = -0.25, k = 1;
    # V0 += 0.5 (-0.25 + 0.9 * 0.6 + 0.0717) = 0.18085 -> V0 = 0.10915
    expect(
        shaper,
        (FRONT, -0.25, BEHIND, True, "collision"),
        (0.656102247855178, 0.0, 0, 1, [0.10915, 0.6]),
    )
    shaper.end_episode("collision")
    assert shaper.summary()["subgoals"] == 1


def test_dta_update_on_failure_by_hand():
    shaper = DTAShaper(
        default_series(1), gamma=GAMMA, alpha_v=0.5, gamma_v=0.9, update_on_failure=True
    )
    episode_1(shaper)
    episode_2(shaper)  # successes are the same with the option on
    shaper.reset(FRONT)
    expect(
        shaper,
        (FRONT, -0.1, FRONT, False, None),
        (0.0018639313813062232, -0.1, 1, 0, [-0.0717, 0.6]),
    )
    # collision: r_h = -0.325, k = 2; V0 += 0.5 (-0.325 - -0.0717) = -0.12665 -> -0.19835
    expect(
        shaper,
        (FRONT, -0.25, FRONT, True, "collision"),
        (0.0018639313813062232, 0.0, 0, 0, [-0.19835, 0.6]),
    )
    shaper.end_episode("collision")
    # timeout: F = 0.025996253574703254 * 0.19835 = 0.005156356896542391; r_h = 0;
    # V0 += 0.5 (0 + 0.19835) -> -0.099175
    shaper.reset(FRONT)
    expect(
        shaper,
        (FRONT, 0.0, FRONT, True, "timeout"),
        (0.005156356896542391, 0.0, 0, 0, [-0.099175, 0.6]),
    )
    shaper.end_episode("timeout")
    # failure on a subgoal step: terminal target r_h (not the subgoal's bootstrap)
    shaper.reset(FRONT)
    # F = g * 0.6 + 0.099175 = 0.683577247855178; V0 += 0.5 (-0.25 + 0.099175) -> -0.1745875
    expect(
        shaper,
        (FRONT, -0.25, BEHIND, True, "collision"),
        (0.683577247855178, 0.0, 0, 1, [-0.1745875, 0.6]),
    )
    shaper.end_episode("collision")


def test_dta_zero_terminal_potential_by_hand():
    shaper = DTAShaper(
        default_series(1), gamma=GAMMA, alpha_v=0.5, gamma_v=0.9, zero_terminal_potential=True
    )
    episode_1(shaper)  # V1 was 0 on the final step: F = -V1 = 0 either way
    episode_2(shaper, final_F=-0.4)  # final F = g * 0 - V1 = -0.4 (V unchanged by the option)
    shaper.reset(FRONT)
    # terminal s': F = -V0 = 0.0717
    expect(shaper, (FRONT, -0.25, FRONT, True, "collision"), (0.0717, 0.0, 0, 0, [-0.0717, 0.6]))
    shaper.end_episode("collision")


def test_dta_shape_lookahead_is_stored_and_changes_nothing_else():
    results = []
    for lookahead in (False, True):
        shaper = DTAShaper(
            default_series(1), gamma=GAMMA, alpha_v=0.5, gamma_v=0.9, shape_lookahead=lookahead
        )
        episode_1(shaper)
        episode_2(shaper)
        assert shaper.shape_lookahead is lookahead
        assert shaper.options["shape_lookahead"] is lookahead
        results.append(shaper.values.tolist())
    assert results[0] == results[1]


def test_dta_outcome_may_come_with_the_step_or_with_end_episode():
    in_step = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    deferred = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    episode_1(in_step, outcome_in_step=True)
    episode_1(deferred, outcome_in_step=False)
    assert in_step.state_dict() == deferred.state_dict()


def test_dta_with_the_papers_defaults():
    shaper = make_shaper("dta", gamma=GAMMA, num_humans=1)
    assert shaper.options == _recorded_defaults("dta")
    shaper.reset(FRONT)
    shaper.step(FRONT, -0.2, FRONT, False)
    shaper.step(FRONT, -0.1, BEHIND, False)  # r_h = -0.2 + 0.9 * -0.1 = -0.29, k = 2
    # V0 += 0.001 (-0.29 + 0.81 * 0 - 0) = -0.00029
    np.testing.assert_allclose(shaper.values, [-0.00029, 0.0], atol=1e-15)
    shaper.step(BEHIND, 1.0, BEHIND, True)
    shaper.end_episode("success")  # V1 += 0.001 (1 - 0)
    np.testing.assert_allclose(shaper.summary()["values"], [-0.00029, 0.001], atol=1e-15)


def test_dta_potentials_follow_the_current_abstract_state():
    shaper = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5, zero_terminal_potential=True)
    episode_1(shaper)  # V = [-0.145, 0.4]
    shaper.reset(FRONT)
    assert shaper.potential(FRONT) == pytest.approx(-0.145)
    candidates = np.stack([FRONT, BEHIND, BEHIND])
    np.testing.assert_allclose(shaper.potential_batch(candidates), [-0.145, 0.4, 0.4])
    terminal = np.array([False, False, True])
    np.testing.assert_allclose(shaper.potential_batch(candidates, terminal), [-0.145, 0.4, 0.0])
    shaper.step(FRONT, 0.0, BEHIND, False)  # V0 += 0.5 (0 + 0.9 * 0.4 + 0.145) -> 0.1075
    np.testing.assert_allclose(shaper.values, [0.1075, 0.4])
    assert shaper.potential(FRONT) == pytest.approx(0.4)  # z = z1 now, whatever s looks like
    np.testing.assert_allclose(shaper.potential_batch(candidates[:2]), [0.4, 0.4])


def test_dta_over_several_humans_uses_the_unordered_series():
    shaper = make_shaper("dta", gamma=GAMMA, num_humans=2, alpha_v=1.0, gamma_v=0.5)
    shaper.reset(cones(False, False))
    shaper.step(cones(False, False), -0.1, cones(False, True), False)  # behind human_1 first
    assert shaper.achieved == {"behind human_1"}
    # z = {}: V({}) += 1.0 (-0.1 + 0.5 * 0 - 0) = -0.1
    shaper.step(cones(False, True), 0.0, cones(True, False), False)  # then human_0
    assert shaper.achieved == {"behind human_0", "behind human_1"}
    shaper.step(cones(True, False), 1.0, cones(True, True), True)
    shaper.end_episode("success")
    # states: {}, {h0}, {h1}, {h0, h1}; V({h1}) = 0 + 0.5 * 0 = 0 (first), V(both) = 1
    assert shaper.summary() == {"subgoals": 2, "values": [-0.1, 0.0, 0.0, 1.0]}


# --------------------------------------------------------------------------- NRS
def test_nrs_potential_and_shaping_term():
    shaper = NRSShaper(default_series(1), gamma=GAMMA)
    assert shaper.potential(FRONT) == 0.0 and shaper.potential(BEHIND) == 1.0
    shaper.reset(FRONT)
    assert shaper.step(FRONT, 0.0, FRONT, False) == 0.0
    assert shaper.step(FRONT, 0.0, BEHIND, False) == pytest.approx(GAMMA)  # g * 1 - 0
    assert shaper.step(BEHIND, 0.0, BEHIND, False) == pytest.approx(GAMMA - 1)  # g - 1
    assert shaper.step(BEHIND, 0.0, FRONT, False) == -1.0  # 0 - 1
    assert shaper.step(FRONT, 1.0, BEHIND, True) == pytest.approx(GAMMA)  # terminal kept
    shaper.end_episode("success")
    assert shaper.summary() == {"subgoals": 1, "values": []}
    np.testing.assert_array_equal(shaper.potential_batch(np.stack([FRONT, BEHIND])), [0, 1])


def test_nrs_eta_zero_terminal_potential_and_several_humans():
    shaper = make_shaper("nrs", gamma=GAMMA, num_humans=2, eta=2.5, zero_terminal_potential=True)
    shaper.reset(cones(False, False))
    assert shaper.step(cones(False, False), 0.0, cones(False, True), False) == pytest.approx(
        GAMMA * 2.5
    )  # any human's cone
    assert shaper.step(cones(False, True), 0.0, cones(True, True), True) == -2.5  # 0 - eta
    shaper.end_episode("timeout")
    batch = np.stack([cones(False, False), cones(True, False), cones(True, True)])
    np.testing.assert_array_equal(shaper.potential_batch(batch), [0.0, 2.5, 2.5])
    np.testing.assert_array_equal(
        shaper.potential_batch(batch, np.array([False, True, False])), [0.0, 0.0, 2.5]
    )
    assert shaper.summary()["subgoals"] == 2


def test_none_shaper_is_zero_but_counts_subgoals():
    shaper = make_shaper("none", gamma=GAMMA, num_humans=1)
    assert isinstance(shaper, NoShaper) and shaper.options == {}
    shaper.reset(FRONT)
    assert shaper.step(FRONT, 0.0, BEHIND, False) == 0.0
    assert shaper.potential(BEHIND) == 0.0
    np.testing.assert_array_equal(shaper.potential_batch(np.stack([FRONT, BEHIND])), [0, 0])
    shaper.step(BEHIND, 1.0, BEHIND, True)
    shaper.end_episode("success")
    assert shaper.summary() == {"subgoals": 1, "values": []}
    bare = NoShaper()
    bare.reset(FRONT)
    bare.step(FRONT, 0.0, BEHIND, True)
    bare.end_episode("timeout")
    assert bare.summary() == {"subgoals": 0, "values": []}


def test_shapers_on_real_env_episodes_through_the_learners_protocol():
    from crowdnav_pz.agents.policies.linear import LinearPolicy
    from crowdnav_pz.agents.training.play import (
        play_episode,  # the learner's loop (positional done, no outcome)
    )

    env = parallel_env()
    walker = LinearPolicy()

    def robot(observation, _state):
        return walker.act(observation)

    nrs = make_shaper("nrs", gamma=GAMMA, num_humans=1)
    played = play_episode(env, robot, walker, seed=0, shaper=nrs)
    states = np.concatenate([played.observations, played.final_observation[None]])
    phi = behind_human(states).astype(float)
    np.testing.assert_allclose(played.shaping, GAMMA * phi[1:] - phi[:-1])
    dta = make_shaper("dta", gamma=GAMMA, num_humans=1, alpha_v=0.5)
    for seed in range(3):
        played = play_episode(env, robot, walker, seed=seed, shaper=dta)
        assert dta.phase == "idle" and len(played.shaping) == played.steps
    assert np.isfinite(dta.summary()["values"]).all()


# --------------------------------------------------------------------------- resuming
def plain(value):
    """Whether a state_dict holds only plain Python values."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(plain(v) for v in value)
    return type(value) in (int, float, str, bool)


SCRIPT = [
    (FRONT, -0.2, FRONT),
    (FRONT, -0.1, FRONT),
    (FRONT, 0.05, BEHIND),
    (BEHIND, -0.1, FRONT),
    (FRONT, 1.0, BEHIND),
]


@pytest.mark.parametrize("method", SHAPING_METHODS)
@pytest.mark.parametrize("cut", [0, 2, 3, 5])
def test_state_dict_round_trip_resumes_exactly_mid_episode(method, cut):
    options = {"dta": {"alpha_v": 0.3, "update_on_failure": True}, "nrs": {"eta": 0.7}}
    options = options.get(method, {})

    def fresh():
        return make_shaper(method, gamma=GAMMA, num_humans=1, **options)

    def play(shaper, steps, start=0):
        out = []
        for i, (s, r, s2) in enumerate(steps, start):
            out.append(shaper.step(s, r, s2, i == len(SCRIPT) - 1))
        return out

    original = fresh()
    for _ in range(2):  # a finished episode first, so that V is not all zeros
        original.reset(FRONT)
        play(original, SCRIPT)
        original.end_episode("success")
    original.reset(FRONT)
    before = play(original, SCRIPT[:cut])
    state = original.state_dict()
    assert plain(state)
    resumed = fresh()
    resumed.load_state_dict(json.loads(json.dumps(state)))
    assert resumed.state_dict() == state
    rest = [play(shaper, SCRIPT[cut:], cut) for shaper in (original, resumed)]
    assert rest[0] == rest[1] and len(before + rest[0]) == len(SCRIPT)
    for shaper in (original, resumed):
        shaper.end_episode("collision")
    assert original.state_dict() == resumed.state_dict()
    assert original.summary() == resumed.summary()


def test_state_dict_round_trip_in_the_terminal_phase_completes_the_pending_update():
    original = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    episode_1(original)
    original.reset(FRONT)
    original.step(FRONT, 0.0, BEHIND, False)
    original.step(BEHIND, 1.0, FRONT, True)  # no outcome: V1's update is pending
    resumed = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    resumed.load_state_dict(json.loads(json.dumps(original.state_dict())))
    assert resumed.phase == "terminal"
    for shaper in (original, resumed):
        shaper.end_episode("success")
    assert original.summary() == resumed.summary()
    assert original.summary()["values"][1] == pytest.approx(0.4 + 0.5 * (1.0 - 0.4))


def test_load_state_dict_rejects_mismatches():
    dta = DTAShaper(default_series(1), gamma=GAMMA)
    state = dta.state_dict()
    with pytest.raises(ValueError, match="options="):
        DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5).load_state_dict(state)
    with pytest.raises(ValueError, match="method='dta'"):
        NRSShaper(default_series(1), gamma=GAMMA).load_state_dict(
            {**NRSShaper(default_series(1), gamma=GAMMA).state_dict(), "method": "dta"}
        )
    with pytest.raises(ValueError, match="keys"):
        NRSShaper(default_series(1), gamma=GAMMA).load_state_dict(state)
    with pytest.raises(ValueError, match="subgoals="):
        DTAShaper(flag_series("A"), gamma=GAMMA).load_state_dict(state)
    for key, value, message in [
        ("values", [0.0], "list of 2 numbers"),
        ("values", [0.0, math.nan], "finite number"),
        ("k", -1, "k=-1"),
        ("abstract_state", 2, "abstract_state=2 must be an integer in 0..1"),
        ("phase", "paused", "phase='paused'"),
        ("outcome", "win", "outcome='win'"),
    ]:
        with pytest.raises(ValueError, match=message):
            DTAShaper(default_series(1), gamma=GAMMA).load_state_dict({**state, key: value})
    with pytest.raises(ValueError, match="must be a dict"):
        dta.load_state_dict([])


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("method", "kwargs", "message"),
    [
        ("sarsa", {}, "shaping method 'sarsa' is unknown; accepted: none, dta, nrs"),
        ("dta", {"eta": 1.0}, "option 'eta' is unknown for method 'dta'; accepted: alpha_v,"),
        ("none", {"alpha_v": 0.1}, "option 'alpha_v' is unknown for method 'none'; accepted"),
        ("nrs", {"alpha_v": 0.1}, "accepted: eta, zero_terminal_potential, shape_lookahead"),
        ("dta", {"alpha_v": 0.0}, "alpha_v=0.0 must be a number in (0, 1]"),
        ("dta", {"alpha_v": 1.5}, "alpha_v=1.5 must be a number in (0, 1]"),
        ("dta", {"alpha_v": math.nan}, "alpha_v=nan must be a number in (0, 1]"),
        ("dta", {"alpha_v": True}, "alpha_v=True must be a number"),
        ("dta", {"gamma_v": 0}, "gamma_v=0 must be a number in (0, 1]"),
        ("dta", {"gamma_v": 1.01}, "gamma_v=1.01"),
        ("dta", {"gamma": 0.0}, "gamma=0.0 must be a number in (0, 1]"),
        ("nrs", {"gamma": -0.5}, "gamma=-0.5 must be a number in (0, 1]"),
        ("none", {"gamma": 2}, "gamma=2 must be a number in (0, 1]"),
        ("nrs", {"eta": math.inf}, "eta=inf must be a finite number"),
        ("nrs", {"eta": math.nan}, "eta=nan must be a finite number"),
        ("nrs", {"eta": "1"}, "eta='1' must be a finite number"),
        ("dta", {"update_on_failure": 1}, "update_on_failure=1 must be True or False"),
        ("nrs", {"zero_terminal_potential": "no"}, "zero_terminal_potential='no'"),
        ("dta", {"num_humans": 0}, "num_humans=0 must be an integer >= 1"),
        ("dta", {"num_humans": 13}, "accepted 1..12 humans"),
        ("dta", {"series": "behind"}, "series='behind' must be a SubgoalSeries"),
    ],
)
def test_factory_rejects_bad_methods_options_and_values(method, kwargs, message):
    kwargs = {"gamma": GAMMA, "num_humans": 1, **kwargs}
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make_shaper(method, **kwargs)


def test_constructors_validate_too():
    with pytest.raises(ValueError, match="series=None must be a SubgoalSeries"):
        DTAShaper(None, gamma=GAMMA)
    with pytest.raises(ValueError, match="gamma_v=-1"):
        DTAShaper(default_series(1), gamma=GAMMA, gamma_v=-1)
    with pytest.raises(ValueError, match="shape_lookahead=None"):
        NRSShaper(default_series(1), gamma=GAMMA, shape_lookahead=None)


def test_protocol_misuse_is_reported():
    shaper = make_shaper("dta", gamma=GAMMA, num_humans=1)
    with pytest.raises(RuntimeError, match="call reset"):
        shaper.step(FRONT, 0.0, FRONT, False)
    with pytest.raises(RuntimeError, match="must follow the step with done=True"):
        shaper.end_episode("success")
    shaper.reset(FRONT)
    with pytest.raises(ValueError, match="outcome='success' given on a step with done=False"):
        shaper.step(FRONT, 0.0, FRONT, False, outcome="success")
    with pytest.raises(ValueError, match="outcome='crash' is unknown; accepted: success"):
        shaper.step(FRONT, 0.0, FRONT, True, outcome="crash")
    with pytest.raises(ValueError, match="reward=nan must be a finite number"):
        shaper.step(FRONT, math.nan, FRONT, False)
    with pytest.raises(ValueError, match="done=1 must be True or False"):
        shaper.step(FRONT, 0.0, FRONT, 1)
    with pytest.raises(ValueError, match=r"next_observation must have shape \(D,\)"):
        shaper.step(FRONT, 0.0, FRONT[None], False)
    with pytest.raises(ValueError, match=r"must have shape \(B, D\)"):
        shaper.potential_batch(FRONT)
    with pytest.raises(ValueError, match="terminal must be a bool array of shape"):
        shaper.potential_batch(FRONT[None], np.array([1]))
    assert shaper.duration == 0  # rejected steps changed nothing
    shaper.step(FRONT, 0.0, FRONT, True, outcome="collision")
    with pytest.raises(RuntimeError, match="call end_episode"):
        shaper.reset(FRONT)
    with pytest.raises(ValueError, match="contradicts the final step's outcome='collision'"):
        shaper.end_episode("success")
    with pytest.raises(ValueError, match="outcome='lost' is unknown"):
        shaper.end_episode("lost")
    shaper.end_episode("collision")
    with pytest.raises(RuntimeError, match="phase 'idle'"):
        shaper.end_episode("collision")


def _recorded_defaults(method):
    """A method's default options as recorded: those added later only when set."""
    later = RECORDED_WHEN_SET | RECORDED_WHEN_SET_BY_METHOD.get(method, frozenset())
    return {k: v for k, v in SHAPING_OPTIONS[method].items() if k not in later}


def test_options_added_later_are_recorded_only_when_set():
    assert {"learn_from_demonstrations", "chain_subgoals"} == RECORDED_WHEN_SET
    assert resolve_options("distance") == {"scale": 0.1}  # its lookahead option came later
    assert resolve_options("distance", {"shape_lookahead": True})["shape_lookahead"] is True
    assert "shape_lookahead" in resolve_options("nrs")  # recorded from the start
    assert "learn_from_demonstrations" not in resolve_options("dta")
    set_ = resolve_options("dta", {"learn_from_demonstrations": True})
    assert set_["learn_from_demonstrations"] is True
    shaper = make_shaper("dta", gamma=GAMMA, num_humans=1, learn_from_demonstrations=True)
    assert shaper.learns_from_demonstrations and shaper.options == set_
    with pytest.raises(ValueError, match="learn_from_demonstrations"):
        resolve_options("dta", {"learn_from_demonstrations": 2})


def test_options_table_matches_the_shapers():
    assert set(SHAPING_OPTIONS) == set(SHAPING_METHODS)
    for method in SHAPING_METHODS:
        shaper = make_shaper(method, gamma=GAMMA, num_humans=1)
        assert shaper.method == method
        assert shaper.options == _recorded_defaults(method) == resolve_options(method)
        assert all(name in SHAPING_OPTION_HELP for name in SHAPING_OPTIONS[method])
    resolved = resolve_options("nrs", {"eta": np.float32(3.0), "shape_lookahead": np.True_})
    assert resolved == {"eta": 3.0, "zero_terminal_potential": False, "shape_lookahead": True}
    assert type(resolved["eta"]) is float and type(resolved["shape_lookahead"]) is bool
    with pytest.raises(ValueError, match="alpha_v=2 must be a number in"):
        resolve_options("dta", {"alpha_v": 2})
    with pytest.raises(TypeError):
        SHAPING_OPTIONS["dta"]["alpha_v"] = 0.5  # type: ignore[index]


# --------------------------------------------------------------------------- invariance
def q_values(P, R, terminal, gamma, tol=1e-13):
    """Optimal ``Q (S, A)`` of an episodic MDP by value iteration.

    ``P (S, A, S)`` transition probabilities, ``R (S, A, S)`` rewards, ``terminal (S,)``
    absorbing states (their value is 0, their rows are ignored).
    """
    V = np.zeros(P.shape[0])
    for _ in range(200_000):
        Q = (P * (R + gamma * np.where(terminal, 0.0, V)[None, None, :])).sum(-1)
        new = np.where(terminal, 0.0, Q.max(axis=1))
        if np.abs(new - V).max() < tol:
            return Q
        V = new
    raise AssertionError("value iteration did not converge")


def random_mdp(seed):
    rng = np.random.default_rng(seed)
    live, dead, actions = rng.integers(2, 6), rng.integers(1, 3), rng.integers(2, 4)
    S = live + dead
    terminal = np.arange(S) >= live
    P = 0.9 * rng.dirichlet(np.ones(S), size=(S, actions))
    P[:, :, live:] += 0.1 / dead  # every action ends the episode with probability >= 0.1
    R = rng.uniform(-1, 1, size=(S, actions, S))
    return P, R, terminal, rng


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), zeroed=st.booleans())
def test_potential_based_shaping_keeps_the_optimal_policy_when_terminal_potential_is_0(
    seed, zeroed
):
    P, R, terminal, rng = random_mdp(seed)
    phi = rng.uniform(-2, 2, size=len(terminal))
    if not zeroed:
        phi[terminal] = 0.0  # Phi(terminal) = 0 by construction, else by the option
    F = shaping_term(
        GAMMA,
        phi[:, None],
        phi[None, :],
        terminal=terminal[None, :],
        zero_terminal_potential=zeroed,
    )
    Q = q_values(P, R, terminal, GAMMA)
    shaped = q_values(P, R + F[:, None, :], terminal, GAMMA)
    live = ~terminal
    # Ng et al. (1999): Q'(s, a) = Q(s, a) - Phi(s), so the greedy actions are the same.
    np.testing.assert_allclose(shaped[live], Q[live] - phi[live, None], atol=1e-9)
    ordered = np.sort(Q[live], axis=1)
    clear = ordered[:, -1] - ordered[:, -2] > 1e-7
    np.testing.assert_array_equal(shaped[live].argmax(axis=1)[clear], Q[live].argmax(axis=1)[clear])


def corridor_mdp(shaper=None):
    """Start A -> B -> C -> goal G (+1, terminal) the long way, or A -> S in one step: S is in
    the behind-cone and terminal (a timeout, reward 0). Without shaping the long way is best
    (gamma^2 > 0). ``F`` of every transition comes from ``shaper``'s own ``step``."""
    human = [((0.0, 0.0), (1.0, 0.0))]
    obs = [observation(robot=(x, 0.0), humans=human) for x in (1.0, 2.0, 3.0, 4.0)]
    obs.append(observation(robot=(-1.0, 0.0), humans=human))  # S: behind the human
    A, B, C, G, S = range(5)
    terminal = np.array([False, False, False, True, True])
    P = np.zeros((5, 2, 5))
    R = np.zeros((5, 2, 5))
    edges = {(A, 0): (B, 0.0), (A, 1): (S, 0.0), (B, 0): (C, 0.0), (B, 1): (C, 0.0)}
    edges |= {(C, 0): (G, 1.0), (C, 1): (G, 1.0)}
    for (s, a), (s2, r) in edges.items():
        P[s, a, s2] = 1.0
        R[s, a, s2] = r
        if shaper is not None:
            outcome = ("success" if s2 == G else "timeout") if terminal[s2] else None
            shaper.reset(obs[s])
            R[s, a, s2] += shaper.step(obs[s], r, obs[s2], bool(terminal[s2]), outcome=outcome)
            if outcome is None:
                shaper.step(obs[s2], 0.0, obs[s2], True, outcome="timeout")
            shaper.end_episode(outcome or "timeout")
    return P, R, terminal, A


def test_nrs_with_a_terminal_subgoal_state_changes_the_optimal_policy():
    P, R, terminal, start = corridor_mdp()
    plain_q = q_values(P, R, terminal, GAMMA)
    assert plain_q[start].argmax() == 0  # the long way: gamma^2 = 0.9487 > 0
    assert plain_q[start].tolist() == pytest.approx([GAMMA**2, 0.0])
    nrs = make_shaper("nrs", gamma=GAMMA, num_humans=1)
    shaped = q_values(*corridor_mdp(nrs)[:3], GAMMA)
    # Into the cone and stop: F = gamma * eta - 0 = 0.974, never paid back: beats gamma^2.
    assert shaped[start].tolist() == pytest.approx([GAMMA**2, GAMMA])
    assert shaped[start].argmax() == 1
    fixed = make_shaper("nrs", gamma=GAMMA, num_humans=1, zero_terminal_potential=True)
    restored = q_values(*corridor_mdp(fixed)[:3], GAMMA)
    assert restored[start].argmax() == 0
    assert restored[start].tolist() == pytest.approx([GAMMA**2, 0.0])


# --------------------------------------------------------------------------- DTA bounds
@settings(max_examples=80, deadline=None)
@given(
    alpha_v=st.floats(1e-3, 1.0),
    gamma_v=st.floats(0.05, 0.99),
    humans=st.sampled_from([1, 2]),
    update_on_failure=st.booleans(),
    zero_terminal_potential=st.booleans(),
    episodes=st.lists(
        st.tuples(
            st.lists(
                st.tuples(st.floats(-0.25, 1.0), st.booleans(), st.booleans()),
                min_size=1,
                max_size=25,
            ),
            st.sampled_from(OUTCOMES),
        ),
        min_size=1,
        max_size=6,
    ),
)
def test_dta_values_stay_finite_and_within_the_reward_bounds(
    alpha_v, gamma_v, humans, update_on_failure, zero_terminal_potential, episodes
):
    shaper = make_shaper(
        "dta",
        gamma=GAMMA,
        num_humans=humans,
        alpha_v=alpha_v,
        gamma_v=gamma_v,
        update_on_failure=update_on_failure,
        zero_terminal_potential=zero_terminal_potential,
    )
    rewards = [r for steps, _ in episodes for r, _, _ in steps]
    low = min(0.0, min(rewards)) / (1 - gamma_v)  # |r_h + gamma_v^k V| stays in [low, high]
    high = max(0.0, max(rewards)) / (1 - gamma_v)
    for steps, outcome in episodes:
        s = cones(*[False] * humans)
        shaper.reset(s)
        for t, (r, b0, b1) in enumerate(steps):
            s_next = cones(b0, b1)[: 9 + 5 * humans]
            last = t == len(steps) - 1
            F = shaper.step(s, r, s_next, last, outcome=outcome if last else None)
            assert math.isfinite(F) and abs(F) <= (1 + GAMMA) * max(-low, high) + 1e-12
            s = s_next
        shaper.end_episode(outcome)
        values = np.array(shaper.summary()["values"])
        assert np.isfinite(values).all()
        assert (values >= low - 1e-12).all() and (values <= high + 1e-12).all()


# ------------------------------------------------------------------- the goal-distance potential
def test_goal_distance_potential_is_minus_scale_times_the_distance_to_the_goal():
    shaper = GoalDistanceShaper(gamma=0.9, scale=0.2)
    assert shaper.method == "distance" and shaper.options == {"scale": 0.2}
    state = observation(robot=(1.0, 2.0), goal=(4.0, 6.0))  # 5 m from the goal
    assert shaper.potential(state) == pytest.approx(-1.0)
    batch = np.stack([state, observation(robot=(0.0, 0.0), goal=(0.0, 3.0))])
    np.testing.assert_allclose(shaper.potential_batch(batch), [-1.0, -0.6])
    np.testing.assert_allclose(shaper.potential_batch(batch, np.array([False, True])), [-1.0, 0])
    assert GoalDistanceShaper(gamma=0.9).potential(state) == pytest.approx(-0.5)  # scale 0.1
    with pytest.raises(ValueError, match="observation must have shape"):
        shaper.potential(batch)


def test_goal_distance_shaping_of_each_step_and_of_the_final_one_by_outcome():
    """``F = gamma Phi(s') - Phi(s)``; the final state's potential is 0 after a success or a
    collision (absorbing) and when no outcome is known, kept after a timeout (a cut)."""
    shaper = GoalDistanceShaper(gamma=0.9, scale=0.5)
    far, near = observation(goal=(0.0, 4.0)), observation(robot=(0.0, 1.0), goal=(0.0, 4.0))
    shaper.reset(far)
    assert shaper.step(far, 0.0, near, False) == pytest.approx(0.9 * -1.5 + 2.0)
    for outcome, final in (("success", 0.0), ("collision", 0.0), (None, 0.0), ("timeout", -1.5)):
        shaper.reset(far)
        value = shaper.step(far, 0.0, near, True, outcome=outcome)
        assert value == pytest.approx(0.9 * final + 2.0), outcome
        shaper.end_episode(outcome or "success")


@pytest.mark.parametrize("scale", [0.0, -0.1, 100.5, math.nan, math.inf, "0.1", None, True])
def test_goal_distance_scale_out_of_range_is_refused(scale):
    with pytest.raises(ValueError, match=r"^scale=.* must be a number in \(0, 100\] \(1/m\)$"):
        GoalDistanceShaper(gamma=0.9, scale=scale)


def test_goal_distance_scale_at_its_range_end_is_accepted():
    assert GoalDistanceShaper(gamma=0.9, scale=100.0).options == {"scale": 100.0}
    assert GoalDistanceShaper(gamma=0.9, scale=1e-9).options == {"scale": 1e-9}


# ------------------------------------------------------------------- state and argument checks
@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("values", [0.0, True], r"^shaper state values\[\.\.\.\]=True must be a finite number$"),
        ("values", [0.0, "1"], r"^shaper state values\[\.\.\.\]='1' must be a finite number$"),
        ("r_h", math.inf, r"^shaper state r_h=inf must be a finite number$"),
        ("r_h", True, r"^shaper state r_h=True must be a finite number$"),
        ("k", True, r"^shaper state k=True must be an integer >= 0$"),
        ("k", 1.0, r"^shaper state k=1\.0 must be an integer >= 0$"),
        (
            "abstract_state",
            True,
            r"^shaper state abstract_state=True must be an integer in 0\.\.1$",
        ),
        (
            "subgoals_achieved",
            2,
            r"^shaper state subgoals_achieved=2 must be an integer in 0\.\.1$",
        ),
        ("finished", "no", r"^finished='no' must be True or False$"),
    ],
)
def test_load_state_dict_names_the_bad_field_and_its_range(key, value, message):
    state = DTAShaper(default_series(1), gamma=GAMMA).state_dict()
    with pytest.raises(ValueError, match=message):
        DTAShaper(default_series(1), gamma=GAMMA).load_state_dict({**state, key: value})


def test_state_of_a_shaper_without_series_round_trips_with_one_abstract_state():
    shaper = NoShaper()
    state = json.loads(json.dumps(shaper.state_dict()))
    assert state["subgoals"] == []
    NoShaper().load_state_dict(state)
    with pytest.raises(
        ValueError, match=r"^shaper state abstract_state=1 must be an integer in 0\.\.0$"
    ):
        NoShaper().load_state_dict({**state, "abstract_state": 1})
    with pytest.raises(ValueError, match=r"^shaper state must be a dict, got list$"):
        NoShaper().load_state_dict([state])


def test_the_empty_state_of_the_former_learner_default_restores_an_idle_none_shaper():
    """Checkpoints of earlier versions hold ``{}`` for a learner without a shaper."""
    series = default_series(1)
    shaper = NoShaper(series, gamma=GAMMA)
    observation = np.zeros(14)
    shaper.reset(observation)
    shaper.load_state_dict({})
    assert shaper.phase == "idle" and shaper.state_dict() == NoShaper(series).state_dict()
    shaper.reset(observation)  # an episode starts from it
    assert shaper.step(observation, 1.0, observation, True, outcome="success") == 0.0
    with pytest.raises(ValueError, match="expected"):
        DTAShaper(series, gamma=GAMMA).load_state_dict({})  # only the none method's


def test_a_resumed_finished_episode_keeps_its_outcome_and_is_not_updated_again():
    """The final step gave its outcome, so the terminal update is done: the resumed shaper
    refuses another outcome and ``end_episode`` changes no value."""
    original = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    episode_1(original)
    original.reset(FRONT)
    original.step(FRONT, 0.0, BEHIND, False)
    original.step(BEHIND, 1.0, FRONT, True, outcome="success")
    resumed = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    resumed.load_state_dict(json.loads(json.dumps(original.state_dict())))
    with pytest.raises(ValueError, match="contradicts the final step's outcome='success'"):
        resumed.end_episode("collision")
    for shaper in (original, resumed):
        shaper.end_episode("success")
    assert resumed.summary() == original.summary()


def test_integer_values_in_a_loaded_state_learn_as_floats():
    """A hand-written (or JSON-rounded) state may hold V as integers: learning from it is
    learning from the same floats."""
    state = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5).state_dict()
    shapers = []
    for values in ([0, 1], [0.0, 1.0]):
        shaper = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
        shaper.load_state_dict({**state, "values": values})
        shaper.reset(FRONT)
        shaper.step(FRONT, -0.2, BEHIND, False)  # V0 += 0.5 (-0.2 + 0.9 V1 - V0)
        shaper.step(BEHIND, 1.0, FRONT, True, outcome="success")  # V1 += 0.5 (1 - V1)
        shaper.end_episode("success")
        shapers.append(shaper.summary()["values"])
    assert shapers[0] == shapers[1]
    assert shapers[0] == pytest.approx([0.5 * (-0.2 + 0.9 * 1.0), 1.0])  # gamma_v 0.9, one step


def test_potentials_refuse_a_batch_where_one_observation_is_expected():
    batch = np.stack([FRONT, BEHIND])
    for shaper in (NoShaper(), DTAShaper(default_series(1), gamma=GAMMA)):
        with pytest.raises(
            ValueError, match=r"^observation must have shape \(D,\), got \(2, 14\)$"
        ):
            shaper.potential(batch)
        with pytest.raises(ValueError, match=r"^terminal must be a bool array of shape \(2,\)"):
            shaper.potential_batch(batch, np.array([1, 0]))
    np.testing.assert_array_equal(NoShaper().potential_batch(batch, np.array([True, False])), 0)


def test_options_of_a_method_without_options_are_refused_listing_none():
    with pytest.raises(
        ValueError, match=r"^shaping option 'eta' is unknown for method 'none'; accepted: none$"
    ):
        resolve_options("none", {"eta": 1.0})


def test_make_shaper_with_a_custom_series_checks_the_number_of_humans():
    series = flag_series("AB")
    for num_humans in (1, 3):
        assert (
            make_shaper("dta", gamma=GAMMA, num_humans=num_humans, series=series).series is series
        )
    for num_humans in (0, -1, True, 1.5, "2"):
        with pytest.raises(
            ValueError, match=rf"^num_humans={num_humans!r} must be an integer >= 1$"
        ):
            make_shaper("dta", gamma=GAMMA, num_humans=num_humans, series=series)
    with pytest.raises(ValueError, match=r"^series=\['A'\] must be a SubgoalSeries or None$"):
        make_shaper("dta", gamma=GAMMA, num_humans=1, series=["A"])


def test_default_series_takes_1_to_12_humans():
    assert default_series(12).num_states == 4096
    assert default_series(2).num_states == 4
    for num_humans in (True, 0, 13):
        with pytest.raises(ValueError, match=f"num_humans={num_humans!r}"):
            default_series(num_humans)
    for human in (True, -1, 1.0):
        with pytest.raises(ValueError, match="human"):
            behind_human_subgoal(human)


def test_series_index_is_the_state_of_exactly_the_achieved_subgoals():
    series = flag_series("ABC")
    assert series.index([]) == 0
    for z in range(series.num_states):
        assert series.index(series.achieved(z)) == z
    with pytest.raises(ValueError, match=r"^unknown subgoal 'D'; known: 'A', 'B', 'C'$"):
        series.index(["D"])


def test_dag_series_keeps_its_precedence_edges():
    a, b = (
        Subgoal(name, lambda obs, j=j: np.asarray(obs)[..., j] == 1.0)
        for j, name in enumerate("AB")
    )
    ordered = SubgoalSeries.dag([a, b], [("A", "B")])
    assert ordered.num_states == 3  # {}, {A}, {A, B}: B needs A first
    with pytest.raises(ValueError, match="not a reachable abstract state"):
        ordered.index(["B"])
    assert SubgoalSeries.dag([a, b]).num_states == 4


def test_advance_batch_refuses_a_single_observation_naming_its_shape():
    with pytest.raises(ValueError, match=r"^observations must have shape \(B, D\), got \(9,\)$"):
        flag_series("AB").advance_batch(0, flags(0))


def test_more_than_12_humans_need_a_custom_series():
    with pytest.raises(ValueError) as error:
        default_series(13)
    assert str(error.value) == (
        "num_humans=13: 13 unordered subgoals give 2^13 abstract states, more than 4096; "
        "accepted 1..12 humans (or pass a custom series, e.g. SubgoalSeries.chain)"
    )


def test_a_human_index_beyond_the_observation_names_what_it_holds():
    alone = observation(humans=())  # no other agent
    with pytest.raises(ValueError) as error:
        behind_angle(alone, 0)
    assert str(error.value) == (
        "human=0 is out of range: the observation of shape (9,) holds 0 other agent(s), "
        "none accepted"
    )
    with pytest.raises(
        ValueError, match=r"shape \(14,\) holds 1 other agent\(s\), accepted 0\.\.0$"
    ):
        behind_angle(FRONT, 1)


def test_behind_angle_of_a_tiny_negative_angle_is_0_not_360():
    """Just to the right of the human's heading: ``mod`` of a tiny negative angle rounds up
    to 360, which the angle's range ``[0, 360)`` excludes."""
    state = observation(robot=(1.0, 0.0)).astype(np.float64)
    state[1] = -1e-30  # 1e-30 m right of the human's line of motion
    angle = behind_angle(state)
    assert angle == 0.0 and 0.0 <= angle < 360.0


def test_the_cone_bounds_are_inclusive_within_the_tolerance():
    low, high = CONE_LOW_DEG - ANGLE_TOLERANCE_DEG, CONE_HIGH_DEG + ANGLE_TOLERANCE_DEG
    assert in_cone(np.array([low, high])).all()
    assert not in_cone(np.array([np.nextafter(low, 0), np.nextafter(high, 360)])).any()


@pytest.mark.parametrize("zero_terminal", [False, True])
def test_terminal_candidates_have_potential_0_only_under_zero_terminal_potential(zero_terminal):
    shaper = DTAShaper(default_series(1), gamma=GAMMA, zero_terminal_potential=zero_terminal)
    shaper.load_state_dict({**shaper.state_dict(), "values": [0.5, 2.0]})
    shaper.reset(FRONT)
    batch = np.stack([FRONT, BEHIND, BEHIND])
    terminal = np.array([False, False, True])
    expected = [0.5, 2.0, 0.0 if zero_terminal else 2.0]
    np.testing.assert_allclose(shaper.potential_batch(batch, terminal), expected)
    np.testing.assert_allclose(shaper.potential_batch(batch), [0.5, 2.0, 2.0])


def test_a_failure_that_reaches_a_subgoal_bootstraps_over_its_whole_segment():
    """A collision on the step that passes behind the human, two steps into the segment:
    without update_on_failure, ``V0 += alpha (r_h + gamma_v^k V1 - V0)`` with ``k = 2``."""
    shaper = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    shaper.load_state_dict({**shaper.state_dict(), "values": [0.0, 1.0]})
    shaper.reset(FRONT)
    shaper.step(FRONT, -0.1, FRONT, False)
    shaper.step(FRONT, -0.25, BEHIND, True, outcome="collision")
    shaper.end_episode("collision")
    r_h = -0.1 + 0.9 * -0.25
    assert shaper.summary()["values"] == pytest.approx([0.5 * (r_h + 0.9**2 * 1.0), 1.0])


def test_the_state_after_an_episode_records_its_outcome():
    shaper = DTAShaper(default_series(1), gamma=GAMMA)
    shaper.reset(FRONT)
    shaper.step(FRONT, 0.0, FRONT, True)
    shaper.end_episode("timeout")
    assert shaper.phase == "idle" and shaper.state_dict()["outcome"] == "timeout"


def test_lookahead_shaping_is_gamma_times_each_candidates_potential_minus_the_current_one():
    shaper = DTAShaper(default_series(1), gamma=GAMMA, zero_terminal_potential=True)
    shaper.load_state_dict({**shaper.state_dict(), "values": [0.5, 2.0]})
    shaper.reset(FRONT)
    batch = np.stack([FRONT, BEHIND, BEHIND])
    shaping = shaper.lookahead_shaping(FRONT, batch, np.array([False, False, True]))
    np.testing.assert_allclose(shaping, [GAMMA * 0.5 - 0.5, GAMMA * 2.0 - 0.5, -0.5])


def test_series_repr_names_its_kind_subgoals_and_edges():
    assert repr(flag_series("ABC", [("A", "C"), ("B", "C")])) == (
        "SubgoalSeries.dag(['A', 'B', 'C'], edges=[('A', 'C'), ('B', 'C')])"
    )
    assert repr(flag_series("AB", [("A", "B")])) == (
        "SubgoalSeries.chain(['A', 'B'], edges=[('A', 'B')])"
    )


def test_shared_table_learns_from_both_shapers_and_needs_the_same_size():
    owner = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    other = DTAShaper(default_series(1), gamma=GAMMA, alpha_v=0.5)
    other.share_table(owner)
    other.reset(FRONT)
    other.step(FRONT, 1.0, FRONT, True, outcome="success")  # V0 += 0.5 (1 - 0)
    other.end_episode("success")
    assert owner.summary()["values"] == [0.5, 0.0]
    with pytest.raises(
        ValueError, match=r"^share_table needs a DTAShaper with 2 abstract states, got "
    ):
        other.share_table(DTAShaper(flag_series("AB"), gamma=GAMMA))
    with pytest.raises(ValueError, match="share_table needs a DTAShaper"):
        other.share_table(NoShaper())


def test_shapers_do_not_shape_the_lookahead_unless_asked_and_name_bad_options():
    assert not DTAShaper(default_series(1), gamma=GAMMA).shape_lookahead
    assert not NRSShaper(default_series(1), gamma=GAMMA).shape_lookahead
    assert NRSShaper(default_series(1), gamma=GAMMA, shape_lookahead=True).shape_lookahead
    with pytest.raises(ValueError, match=r"^eta=nan must be a finite number$"):
        NRSShaper(default_series(1), gamma=GAMMA, eta=math.nan)
    with pytest.raises(ValueError, match=r"^zero_terminal_potential='yes' must be True or False$"):
        NRSShaper(default_series(1), gamma=GAMMA, zero_terminal_potential="yes")
    with pytest.raises(ValueError, match=r"^observation must have shape \(D,\), got \(2, 14\)$"):
        NRSShaper(default_series(1), gamma=GAMMA).potential(np.stack([FRONT, BEHIND]))


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("alpha_v", 0.0, r"^alpha_v=0\.0 must be a number in \(0, 1\]$"),
        ("gamma_v", 1.5, r"^gamma_v=1\.5 must be a number in \(0, 1\]$"),
        ("update_on_failure", 1, r"^update_on_failure=1 must be True or False$"),
        ("zero_terminal_potential", "no", r"^zero_terminal_potential='no' must be True or False$"),
        ("shape_lookahead", None, r"^shape_lookahead=None must be True or False$"),
        ("learn_from_demonstrations", 0, r"^learn_from_demonstrations=0 must be True or False$"),
    ],
)
def test_dta_constructor_names_the_bad_option_and_its_range(name, value, message):
    with pytest.raises(ValueError, match=message):
        DTAShaper(default_series(1), gamma=GAMMA, **{name: value})
    with pytest.raises(ValueError, match=r"^gamma=0 must be a number in \(0, 1\]$"):
        DTAShaper(default_series(1), gamma=0)


def test_episode_calls_out_of_order_and_bad_outcomes_are_refused_with_their_message():
    shaper = DTAShaper(default_series(1), gamma=GAMMA)
    assert shaper.accumulated_reward == 0.0 and shaper.duration == 0  # nothing before reset
    batch = np.stack([FRONT, BEHIND])
    with pytest.raises(ValueError, match=r"^observation must have shape \(D,\), got \(2, 14\)$"):
        shaper.reset(batch)
    shaper.reset(FRONT)
    with pytest.raises(ValueError, match=r"^observation must have shape \(D,\), got \(2, 14\)$"):
        shaper.step(batch, 0.0, FRONT, False)
    with pytest.raises(
        ValueError, match=r"^next_observation must have shape \(D,\), got \(2, 14\)$"
    ):
        shaper.step(FRONT, 0.0, batch, False)
    with pytest.raises(
        ValueError,
        match=r"^outcome='win' is unknown; accepted: success, collision, timeout or None$",
    ):
        shaper.step(FRONT, 0.0, FRONT, True, outcome="win")
    shaper.step(FRONT, 0.0, FRONT, True)
    with pytest.raises(RuntimeError) as error:
        shaper.reset(FRONT)
    assert str(error.value) == (
        "reset() after the final step of an episode: call end_episode(outcome) first"
    )
    for outcome in (None, "win"):
        with pytest.raises(
            ValueError,
            match=rf"^outcome={outcome!r} is unknown; accepted: success, collision, timeout$",
        ):
            shaper.end_episode(outcome)
    shaper.end_episode("timeout")


def test_a_new_shaper_is_idle_at_the_first_abstract_state_with_nothing_achieved():
    shaper = DTAShaper(default_series(1), gamma=GAMMA)
    state = shaper.state_dict()
    assert (shaper.phase, shaper.abstract_state, shaper.achieved) == ("idle", 0, frozenset())
    assert (state["abstract_state"], state["next_abstract_state"]) == (0, 0)
    assert (state["subgoals_achieved"], state["outcome"], state["finished"]) == (0, "", False)


@pytest.mark.parametrize("gamma", ["0.9", True, None, 0.0, 1.0000001])
def test_the_discount_must_be_a_real_number_in_the_unit_interval(gamma):
    with pytest.raises(ValueError, match=rf"^gamma={gamma!r} must be a number in \(0, 1\]$"):
        NoShaper(gamma=gamma)
    with pytest.raises(ValueError, match=r"^series='A' must be a SubgoalSeries or None$"):
        NoShaper("A", gamma=GAMMA)


def test_numpy_numbers_are_accepted_as_the_discount():
    assert NoShaper(gamma=np.float32(0.5)).gamma == 0.5
    assert (
        DTAShaper(default_series(1), gamma=np.float64(GAMMA), alpha_v=np.float32(0.25)).gamma
        == GAMMA
    )


def test_shaping_term_zeroes_the_next_potential_only_of_terminal_states_when_asked():
    assert float(shaping_term(0.9, 1.0, 2.0)) == pytest.approx(0.8)
    assert float(shaping_term(0.9, 1.0, 2.0, terminal=True)) == pytest.approx(0.8)
    assert float(shaping_term(0.9, 1.0, 2.0, zero_terminal_potential=True)) == pytest.approx(0.8)
    both = shaping_term(0.9, 1.0, 2.0, terminal=True, zero_terminal_potential=True)
    assert float(both) == -1.0
    np.testing.assert_allclose(
        shaping_term(0.5, 1.0, np.array([2.0, 4.0]), terminal=np.array([True, False]),
                     zero_terminal_potential=True),
        [-1.0, 1.0],
    )  # fmt: skip


def test_series_construction_errors_name_the_problem():
    with pytest.raises(
        ValueError, match=r"^a subgoal series needs at least one subgoal, got none$"
    ):
        SubgoalSeries([])
    with pytest.raises(ValueError) as error:
        flag_series("AB", [("A", "Z")])
    assert str(error.value) == "edge ('A', 'Z') names unknown subgoal 'Z'; known: 'A', 'B'"


def test_a_cycle_is_found_beyond_the_parts_already_searched():
    """A -> B is searched first; the cycle C -> D -> C lies in another part of the graph."""
    with pytest.raises(ValueError, match="cycle"):
        flag_series("ABCD", [("A", "B"), ("C", "D"), ("D", "C")])


def test_a_later_subgoal_may_be_required_before_an_earlier_one():
    reversed_order = flag_series("AB", [("B", "A")])  # B (index 1) before A (index 0)
    assert reversed_order.num_states == 3
    assert {reversed_order.achieved(z) for z in range(3)} == {
        frozenset(),
        frozenset({"B"}),
        frozenset({"A", "B"}),
    }


@pytest.mark.parametrize("state", [-1, 4, True, 1.0])
def test_series_refuses_abstract_states_outside_its_range(state):
    series = flag_series("AB")  # 4 states
    with pytest.raises(ValueError) as error:
        series.advance(state, flags(0))
    assert str(error.value) == f"abstract state {state!r} is out of range; accepted 0..3"


def test_series_advance_takes_one_observation_and_predicates_give_bools():
    series = flag_series("AB")
    with pytest.raises(ValueError, match=r"^observation must have shape \(D,\), got \(2, 9\)$"):
        series.advance(0, np.stack([flags(0), flags(1)]))
    counted = Subgoal("count", lambda obs: np.asarray(obs)[..., 0])  # a number, not a bool
    assert counted.satisfied(flags(0)).dtype == bool and counted.satisfied(flags(0))


def test_shaping_term_is_float64_for_float32_potentials():
    term = shaping_term(0.9, np.float32(0.1), np.float32(0.7))  # computed in float64
    assert term.dtype == np.float64
    assert float(term) == 0.9 * float(np.float32(0.7)) - float(np.float32(0.1))


def test_goal_distance_potentials_of_a_float32_batch_are_each_rows_float64_potential():
    shaper = GoalDistanceShaper(gamma=0.9, scale=np.float32(0.3))  # numpy numbers accepted
    batch = np.stack(
        [observation(robot=(1.1, 2.3), goal=(4.7, 6.1)), observation(robot=(0.2, -3.3))]
    )
    potentials = shaper.potential_batch(batch)
    assert potentials.dtype == np.float64
    assert potentials.tolist() == [shaper.potential(row) for row in batch]
