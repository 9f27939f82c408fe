"""Tests of the numpy ORCA (``crowdnav_pz.agents.policies.orca``) against RVO2 itself and on
behaviours.

The oracle is ``pyrvo`` (RVO2-Library 2.x wrapped for Python; a test-only dependency,
``pip install --no-deps pyrvo==0.4.3``), driven the way CrowdNav's ``ORCA.predict`` drives its
``rvo2`` simulator: a fresh simulator per decision holding the deciding agent and every other
agent, radii ``r + 0.01 + safety_space``, the others' preferred velocities zero, one
``doStep``, then the deciding agent's new velocity.
"""

from __future__ import annotations

import re

import hypothesis.extra.numpy as hnp
import numpy as np
import pyrvo
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from crowdnav_pz.agents.policies.orca import (
    LP3_SPEED_TOLERANCE,
    RADIUS_MARGIN,
    OrcaLines,
    ORCAPolicy,
    agent_orca_lines,
    linear_program1,
    linear_program2,
    linear_program3,
    orca_velocities,
    preferred_velocity,
    select_neighbors,
    solve_orca_program,
    solver,
)

OWN, OTHER = 9, 5

# No state may make the maths divide by zero or produce NaN, even on the way.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


# --- the oracle ------------------------------------------------------------------------------


def crowdnav_pref_velocity(observation: np.ndarray) -> tuple[float, float]:
    """CrowdNav's rule, written independently: goal direction, speed min(v_pref, dist / 1 s)."""
    px, py, _, _, _, gx, gy, v_pref, _ = (float(value) for value in observation[:OWN])
    velocity = np.array((gx - px, gy - py))
    speed = float(np.linalg.norm(velocity))
    pref = velocity / speed * v_pref if speed > v_pref else velocity
    return float(pref[0]), float(pref[1])


def rvo2_velocity(
    observation: np.ndarray, policy: ORCAPolicy, pref: tuple[float, float]
) -> tuple[float, float]:
    """The deciding agent's new velocity from a fresh pyrvo simulator, as CrowdNav builds it."""
    own = [float(value) for value in observation[:OWN]]
    others = np.asarray(observation[OWN:], dtype=np.float64).reshape(-1, OTHER)
    params = (
        policy.neighbor_dist,
        policy.max_neighbors,
        policy.time_horizon,
        policy.time_horizon_obst,
    )
    margin = RADIUS_MARGIN + policy.safety_space
    sim = pyrvo.RVOSimulator(policy.time_step, *params, 0.3, 1.0)
    sim.add_agent((own[0], own[1]), *params, own[4] + margin, own[7], (own[2], own[3]))
    for px, py, vx, vy, radius in others.tolist():
        sim.add_agent((px, py), *params, radius + margin, 1.0, (vx, vy))
    sim.set_agent_pref_velocity(0, pref)
    for index in range(len(others)):
        sim.set_agent_pref_velocity(index + 1, (0.0, 0.0))
    sim.do_step()
    velocity = sim.get_agent_velocity(0)
    return velocity.x, velocity.y


def rvo2_batch(observations: np.ndarray, policy: ORCAPolicy, prefs: np.ndarray) -> np.ndarray:
    """:func:`rvo2_velocity` for every row, with the given (B, 2) preferred velocities."""
    return np.array(
        [
            rvo2_velocity(row, policy, (float(pref[0]), float(pref[1])))
            for row, pref in zip(observations, prefs, strict=True)
        ]
    )


def our_pref(observations: np.ndarray, angle: float = 0.0) -> np.ndarray:
    """The policy's own preferred velocities, (B, 2) float64."""
    obs = observations.astype(np.float64)
    return preferred_velocity(obs[:, 0:2].T, obs[:, 5:7].T, obs[:, 7], angle).T


# --- random states ---------------------------------------------------------------------------


def random_observations(rng: np.random.Generator, count: int, others: int, side: float):
    """``count`` float32 observations of an agent among ``others`` agents in a square.

    Positions are uniform in a ``side`` x ``side`` square (dense squares overlap agents and
    make lp2 infeasible), speeds up to 1.5 m/s in random directions, radii 0.1-0.5 m,
    v_pref 0.2-1.5 m/s; a fifth of the goals are the position itself, a fifth within 1 m.
    """
    total = others + 1
    position = rng.uniform(-side / 2, side / 2, (count, total, 2))
    speed = rng.uniform(0.0, 1.5, (count, total, 1))
    heading = rng.uniform(0.0, 2 * np.pi, (count, total, 1))
    velocity = speed * np.concatenate((np.cos(heading), np.sin(heading)), axis=2)
    radius = rng.uniform(0.1, 0.5, (count, total))
    kind = rng.uniform(size=count)
    goal = rng.uniform(-6.0, 6.0, (count, 2))
    near = kind < 0.4
    goal[near] = position[near, 0] + rng.uniform(-0.7, 0.7, (int(near.sum()), 2))
    goal[kind < 0.2] = position[kind < 0.2, 0]
    own = np.concatenate(
        (
            position[:, 0],
            velocity[:, 0],
            radius[:, :1],
            goal,
            rng.uniform(0.2, 1.5, (count, 1)),
            heading[:, 0],
        ),
        axis=1,
    )
    rest = np.concatenate((position[:, 1:], velocity[:, 1:], radius[:, 1:, None]), axis=2)
    return np.concatenate((own, rest.reshape(count, -1)), axis=1).astype(np.float32)


def two_agent_states() -> np.ndarray:
    """3000 seeded two-agent states: a third overlapping, some beyond neighbor_dist."""
    rng = np.random.default_rng(2024)
    obs = random_observations(rng, 3000, 1, side=4.0)
    # Place the other agent at a controlled offset: overlapping, close, or far away.
    distance = np.concatenate(
        (rng.uniform(0.0, 0.6, 1000), rng.uniform(0.6, 3.0, 1200), rng.uniform(3.0, 12.0, 800))
    )
    angle = rng.uniform(0.0, 2 * np.pi, 3000)
    obs[:, OWN] = obs[:, 0] + distance * np.cos(angle)
    obs[:, OWN + 1] = obs[:, 1] + distance * np.sin(angle)
    return obs


def crowd_states() -> list[np.ndarray]:
    """560 seeded crowds of 3..10 agents (70 of each size) in 1.5-4 m squares."""
    rng = np.random.default_rng(7)
    groups = []
    for others in range(2, 10):
        groups.append(
            np.concatenate(
                [random_observations(rng, 1, others, rng.uniform(1.5, 4.0)) for _ in range(70)]
            )
        )
    return groups


@pytest.fixture(scope="module")
def two_agent() -> np.ndarray:
    return two_agent_states()


@pytest.fixture(scope="module")
def crowds() -> list[np.ndarray]:
    return crowd_states()


# --- agreement with RVO2 ---------------------------------------------------------------------
def _rvo2(policy: ORCAPolicy, observations: np.ndarray) -> np.ndarray:
    """The solver's float32 velocities, RVO2's (``act_batch`` less its linearProgram3 cap)."""
    return policy.solve(observations).velocity


def test_two_agents_match_rvo2(two_agent: np.ndarray) -> None:
    policy = ORCAPolicy()
    ours = _rvo2(policy, two_agent)
    prefs = np.array([crowdnav_pref_velocity(row) for row in two_agent])
    reference = rvo2_batch(two_agent, policy, prefs)
    assert ours.dtype == np.float32 and ours.shape == (3000, 2)
    assert np.abs(ours - reference).max() <= 1e-4
    # The states cover every branch of the line construction and of the solver.
    offset = two_agent[:, OWN : OWN + 2] - two_agent[:, 0:2]
    distance = np.hypot(offset[:, 0], offset[:, 1])
    overlapping = distance <= two_agent[:, 4] + two_agent[:, OWN + 4] + 2 * RADIUS_MARGIN
    assert overlapping.sum() > 500
    assert (distance >= policy.neighbor_dist).sum() > 100
    # Apart and in range: cut-off circle, left leg and right leg all occur (RVO2's tests).
    apart = ~overlapping & (distance < policy.neighbor_dist)
    relative_velocity = two_agent[:, 2:4] - two_agent[:, OWN + 2 : OWN + 4]
    w = relative_velocity - offset / policy.time_horizon
    combined = two_agent[:, 4] + two_agent[:, OWN + 4] + 2 * RADIUS_MARGIN
    w_dot_p = (w * offset).sum(axis=1)
    cut_off = (w_dot_p < 0) & (w_dot_p**2 > combined**2 * (w * w).sum(axis=1))
    left_leg = offset[:, 0] * w[:, 1] - offset[:, 1] * w[:, 0] > 0
    for branch in (cut_off, ~cut_off & left_leg, ~cut_off & ~left_leg):
        assert (apart & branch).sum() > 200
    used_lp3 = policy.solve(two_agent).used_lp3
    assert 0.02 < used_lp3.mean() < 0.9


def test_crowds_match_rvo2_and_exercise_lp3(crowds: list[np.ndarray]) -> None:
    policy = ORCAPolicy()
    lp3 = []
    for group in crowds:
        prefs = np.array([crowdnav_pref_velocity(row) for row in group])
        reference = rvo2_batch(group, policy, prefs)
        assert np.abs(_rvo2(policy, group) - reference).max() <= 1e-4
        lp3.append(policy.solve(group).used_lp3)
    # Dense crowds make lp2 infeasible; lp3 must really have run, and not everywhere.
    share = np.concatenate(lp3).mean()
    assert 0.2 < share < 0.95


def test_bit_identical_to_rvo2_without_tie_break(
    two_agent: np.ndarray, crowds: list[np.ndarray]
) -> None:
    """Float32 in RVO2's operation order: the very same bits as RVO2, lp3 included."""
    policy = ORCAPolicy(tie_break_angle=0.0)
    for group in [two_agent, *crowds]:
        reference = rvo2_batch(group, policy, our_pref(group))
        np.testing.assert_array_equal(_rvo2(policy, group), reference.astype(np.float32))


def test_small_batches_are_bit_identical_to_rvo2(
    two_agent: np.ndarray, crowds: list[np.ndarray]
) -> None:
    """The env's calls (B = 1..4) skip work and walk the lines in blocks: still RVO2's bits.

    Batches of 1 and 3 take every shortcut (pure leg, pure cut-off circle, all or no pairs
    overlapping, neighbours out of range, lp1 skipped, block walks); 16 and 17 sit on both
    sides of the block-walk limit.
    """
    policy = ORCAPolicy(tie_break_angle=0.0)
    cases = [(two_agent, (1, 4)), *((group, (1, 3, 16, 17)) for group in crowds)]
    for group, chunks in cases:
        reference = rvo2_batch(group, policy, our_pref(group)).astype(np.float32)
        for size in chunks:
            parts = [_rvo2(policy, group[i : i + size]) for i in range(0, len(group), size)]
            np.testing.assert_array_equal(np.concatenate(parts), reference)
    used_lp3 = np.concatenate([policy.solve(row[None]).used_lp3 for row in crowds[2]])
    assert used_lp3.any() and not used_lp3.all()  # single decisions also reach lp3


def test_public_linear_programs_agree_with_the_solver(crowds: list[np.ndarray]) -> None:
    """linear_program1/2/3 and select_neighbors, as exported, tell the solver's story."""
    group = crowds[5].astype(np.float64)  # 8 agents: the decider and 7 others
    others = group[:, OWN:].reshape(len(group), -1, OTHER).transpose(2, 1, 0)  # (5, N, B)
    kwargs = {"time_step": 0.25, "time_horizon": 5.0, "neighbor_dist": 10.0, "max_neighbors": 10}
    lines = agent_orca_lines(
        group[:, 0:2].T, group[:, 2:4].T, group[:, 4] + RADIUS_MARGIN, others[0:2],
        others[2:4], others[4] + RADIUS_MARGIN, **kwargs,
    )  # fmt: skip
    speed = group[:, 7].astype(np.float32)
    pref = our_pref(group).T.astype(np.float32)
    solution = solve_orca_program(lines, speed, pref)
    result, fail_line = linear_program2(lines, speed, pref, False)
    np.testing.assert_array_equal(fail_line, solution.lp2_fail_line)
    lp2_only = ~solution.used_lp3
    assert lp2_only.any() and solution.used_lp3.any()
    np.testing.assert_array_equal(result.T[lp2_only], solution.velocity[lp2_only])
    final = linear_program3(lines, 0, fail_line, speed, result)
    np.testing.assert_array_equal(final.T, solution.velocity)
    x, y, feasible = linear_program1(lines, speed, pref, False)
    assert x.shape == y.shape == feasible.shape == lines.active.shape and feasible.any()
    # A feasible candidate lies on its line and inside the disc (up to float32 rounding).
    on_line = lines.direction_x * (lines.point_y - y) - lines.direction_y * (lines.point_x - x)
    assert np.abs(on_line[feasible & lines.active]).max() < 1e-4
    assert (np.hypot(x, y)[feasible] <= speed[None].repeat(len(x), 0)[feasible] + 1e-4).all()
    # Neighbours come nearest first, ties and the max_neighbors cut-off in input order.
    rpx, rpy = (others[0:2] - group[:, 0:2].T[:, None]).astype(np.float32)
    dist_sq = rpx * rpx + rpy * rpy
    order, selected = select_neighbors(dist_sq, None, neighbor_dist=1.5, max_neighbors=4)
    key = np.where(dist_sq < np.float32(1.5) ** 2, dist_sq, np.inf)
    np.testing.assert_array_equal(order, np.argsort(key, axis=0, kind="stable")[:4])
    np.testing.assert_array_equal(selected, np.isfinite(np.take_along_axis(key, order, 0)))


def test_other_parameters_match_rvo2(crowds: list[np.ndarray]) -> None:
    """Neighbour cut-off, max_neighbors truncation, horizons and safety space as RVO2."""
    policy = ORCAPolicy(
        neighbor_dist=1.5,
        max_neighbors=3,
        time_horizon=2.0,
        time_horizon_obst=1.0,
        safety_space=0.05,
        time_step=0.1,
        tie_break_angle=0.0,
    )
    for group in crowds[3:]:
        reference = rvo2_batch(group, policy, our_pref(group))
        np.testing.assert_array_equal(_rvo2(policy, group), reference.astype(np.float32))


def test_no_neighbour_at_all_is_the_capped_preferred_velocity() -> None:
    policy = ORCAPolicy(max_neighbors=0)
    obs = np.array([[0, 0, 0.5, 0, 0.3, 3, 4, 1.2, 0, 1, 0, 0, 0, 0.3]], dtype=np.float32)
    # 1.2 m/s towards (3, 4); the tie-break turns it by 1e-6 rad.
    np.testing.assert_allclose(policy.act_batch(obs), [[0.72, 0.96]], atol=2e-6)
    alone = ORCAPolicy().act(obs[0, :OWN])
    np.testing.assert_allclose(alone, [0.72, 0.96], atol=2e-6)


def test_equal_distances_keep_input_order_as_rvo2() -> None:
    """Ties in the neighbour sort keep the input order, as RVO2's kd-tree for <= 10 agents."""
    policy = ORCAPolicy(max_neighbors=2, tie_break_angle=0.0)
    own = [0, 0, 0.4, 0.1, 0.3, 5, 0, 1, 0]
    # Three neighbours at exactly the same distance 1; only the first two count.
    others = [[0, 1, 0.2, -0.5, 0.3], [-1, 0, 0.5, 0.1, 0.3], [1, 0, -0.6, 0.0, 0.3]]
    obs = np.array([own + [value for other in others for value in other]], dtype=np.float32)
    reference = rvo2_batch(obs, policy, our_pref(obs))
    ours = policy.act_batch(obs)
    np.testing.assert_array_equal(ours, reference.astype(np.float32))
    dropped = np.array([own + others[0] + others[1]], dtype=np.float32)
    np.testing.assert_array_equal(ours, policy.act_batch(dropped))
    assert not np.allclose(ours, ORCAPolicy(tie_break_angle=0.0).act_batch(obs))


def test_float64_variant_agrees_on_well_conditioned_states(two_agent: np.ndarray) -> None:
    obs = two_agent.astype(np.float64)
    kwargs = {"time_step": 0.25, "time_horizon": 5.0, "neighbor_dist": 10.0, "max_neighbors": 10}
    args = (
        obs[:, 0:2],
        obs[:, 2:4],
        obs[:, 4] + RADIUS_MARGIN,
        obs[:, 7],
        our_pref(two_agent),
        obs[:, None, OWN : OWN + 2],
        obs[:, None, OWN + 2 : OWN + 4],
        obs[:, None, OWN + 4] + RADIUS_MARGIN,
    )
    single = orca_velocities(*args, **kwargs)
    double = orca_velocities(*args, **kwargs, dtype=np.float64)
    assert single.dtype == double.dtype == np.float64
    np.testing.assert_array_equal(single, ORCAPolicy(tie_break_angle=0.0).act_batch(two_agent))
    assert np.abs(single - double).max() < 1e-4


def test_neighbor_mask_is_the_same_as_leaving_the_agent_out(crowds: list[np.ndarray]) -> None:
    group = crowds[4].astype(np.float64)  # 7 agents: the decider and 6 others
    others = group[:, OWN:].reshape(len(group), -1, OTHER)
    mask = np.ones(others.shape[:2], dtype=bool)
    mask[:, 1::2] = False
    kwargs = {"time_step": 0.25, "time_horizon": 5.0, "neighbor_dist": 10.0, "max_neighbors": 10}
    pref = our_pref(group)
    masked = orca_velocities(
        group[:, 0:2],
        group[:, 2:4],
        group[:, 4],
        group[:, 7],
        pref,
        np.where(mask[:, :, None], others[:, :, 0:2], np.nan),  # hidden agents may be NaN
        others[:, :, 2:4],
        others[:, :, 4],
        mask,
        **kwargs,
    )
    kept = others[:, ::2]
    removed = orca_velocities(
        group[:, 0:2],
        group[:, 2:4],
        group[:, 4],
        group[:, 7],
        pref,
        kept[:, :, 0:2],
        kept[:, :, 2:4],
        kept[:, :, 4],
        **kwargs,
    )
    np.testing.assert_array_equal(masked, removed)


def test_preferred_velocity_rule() -> None:
    position = np.array([[0.0, 0.0, 1.0, 2.0], [0.0, 0.0, 1.0, -1.0]])
    goal = np.array([[3.0, 0.3, 1.0, 2.0], [4.0, 0.4, 1.0, -1.5]])
    v_pref = np.array([1.0, 1.0, 1.0, 0.3])
    pref = preferred_velocity(position, goal, v_pref)
    np.testing.assert_allclose(pref.T, [[0.6, 0.8], [0.3, 0.4], [0.0, 0.0], [0.0, -0.3]])
    for row in range(4):  # same as the independent CrowdNav formula
        observation = np.r_[position[:, row], 0, 0, 0.3, goal[:, row], v_pref[row], 0]
        np.testing.assert_allclose(pref[:, row], crowdnav_pref_velocity(observation))
    turned = preferred_velocity(position, goal, v_pref, 1e-6)
    np.testing.assert_allclose(np.hypot(*turned), np.hypot(*pref), rtol=1e-12)
    cross = pref[0] * turned[1] - pref[1] * turned[0]  # counter-clockwise by 1e-6 rad
    np.testing.assert_allclose(cross, 1e-6 * np.hypot(*pref) ** 2, rtol=1e-6, atol=1e-18)


def test_act_is_act_batch_on_one_row(crowds: list[np.ndarray]) -> None:
    policy = ORCAPolicy()
    batch = policy.act_batch(crowds[0])
    for row, expected in zip(crowds[0][:20], batch[:20], strict=True):
        single = policy.act(row)
        assert single.dtype == np.float32 and single.shape == (2,)
        np.testing.assert_array_equal(single, expected)
    assert policy.act_batch(np.zeros((0, OWN + OTHER), dtype=np.float32)).shape == (0, 2)


def test_obstacle_lines_stay_hard_in_lp3() -> None:
    """The solver's obstacle-line hook: lp3 relaxes agent lines only, never obstacle lines.

    Line 0 allows vx <= 0, line 1 (an agent line) demands vx >= 0.5: infeasible together.
    """
    lines = OrcaLines(
        direction_x=np.zeros((2, 1), dtype=np.float32),
        direction_y=np.array([[1.0], [-1.0]], dtype=np.float32),
        point_x=np.array([[0.0], [0.5]], dtype=np.float32),
        point_y=np.zeros((2, 1), dtype=np.float32),
        active=np.ones((2, 1), dtype=bool),
    )
    pref = np.array([[1.0], [0.0]], dtype=np.float32)
    soft = solve_orca_program(lines, [1.0], pref, num_obstacle_lines=0)
    hard = solve_orca_program(lines, [1.0], pref, num_obstacle_lines=1)
    assert soft.used_lp3[0] and hard.used_lp3[0]
    np.testing.assert_allclose(soft.velocity[0, 0], 0.25, atol=1e-6)  # splits the violation
    assert hard.velocity[0, 0] <= 1e-7  # keeps vx <= 0
    assert np.hypot(*hard.velocity[0]) <= 1.0 + 1e-6


# --- behaviour in closed loop ----------------------------------------------------------------


def observations_of(position, velocity, goal, radius, v_pref) -> np.ndarray:
    """Float32 observations of n agents in the env's layout: own full state, then the others."""
    count = len(position)
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])
    rows = []
    for agent in range(count):
        own = [*position[agent], *velocity[agent], radius, *goal[agent], v_pref, heading[agent]]
        others = [[*position[o], *velocity[o], radius] for o in range(count) if o != agent]
        rows.append(own + [value for other in others for value in other])
    return np.array(rows, dtype=np.float32)


def simulate(policy, start, goal, radius=0.3, v_pref=1.0, time_step=0.25, steps=160):
    """Run every agent on ``policy``; return (steps until all are home or None, min gap).

    The gap is the smallest centre distance minus the sum of radii over every pair, taken at
    the closest point of each step (constant velocities within a step), not only at its ends.
    """
    position, goal = np.array(start, dtype=float), np.array(goal, dtype=float)
    velocity = np.zeros_like(position)
    upper = np.triu_indices(len(position), 1)
    min_gap = np.inf
    for step in range(steps):
        observations = observations_of(position, velocity, goal, radius, v_pref)
        action = policy.act_batch(observations).astype(np.float64)
        relative = (position[:, None] - position[None])[upper]
        relative_velocity = (action[:, None] - action[None])[upper]
        speed_sq = np.maximum((relative_velocity**2).sum(axis=1), 1e-300)
        when = np.clip(-(relative * relative_velocity).sum(axis=1) / speed_sq, 0.0, time_step)
        closest = np.linalg.norm(relative + when[:, None] * relative_velocity, axis=1)
        min_gap = min(min_gap, float(closest.min()) - 2 * radius)
        position += action * time_step
        velocity = action
        if (np.linalg.norm(position - goal, axis=1) < radius).all():
            return step + 1, min_gap
    return None, min_gap


def test_exact_head_on_pair_passes_thanks_to_the_tie_break() -> None:
    start, goal = [[0.0, -4.0], [0.0, 4.0]], [[0.0, 4.0], [0.0, -4.0]]
    arrived, gap = simulate(ORCAPolicy(), start, goal, steps=100)
    assert arrived is not None and arrived <= 50
    assert gap > 0.0
    # Without the tie-break the symmetric pair stalls nose to nose, as RVO2 does.
    stalled, _ = simulate(ORCAPolicy(tie_break_angle=0.0), start, goal, steps=100)
    assert stalled is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ten_agents_swap_across_a_circle(seed: int) -> None:
    """10 agents on a 4 m circle, start jitter +-0.5 m per axis, goals diametrically opposite.

    (Without jitter the perfectly symmetric ring gridlocks, in RVO2 as here.)
    """
    rng = np.random.default_rng(seed)
    angle = 2 * np.pi * np.arange(10) / 10
    start = 4.0 * np.stack((np.cos(angle), np.sin(angle)), axis=1) + rng.uniform(-0.5, 0.5, (10, 2))
    arrived, gap = simulate(ORCAPolicy(), start, -start, steps=200)
    assert arrived is not None
    assert gap >= 0.0


crowd_arrays = st.integers(0, 5).flatmap(
    lambda others: hnp.arrays(
        np.float32,
        (st.integers(1, 4).map(lambda batch: (batch, OWN + OTHER * others))),
        # A 1 cm grid: exact coincidences and zeros happen, float underflow does not. Rounded
        # to float32 here, so that hypothesis is given values the array can hold exactly.
        elements=st.integers(-300, 300).map(lambda centimetres: np.float32(centimetres / 100)),
    )
)


# Two coincident zero-radius neighbours make linearProgram3 project onto parallel lines:
# RVO2 itself then leaves the 0.005 m/s disc by 1.8e-6 m/s (float32 rounding, amplified).
RVO2_LEAVES_THE_DISC = np.array(
    [[-1.21, 0, -0.01, 0.68, 0.47, 0, 0, 0.01, 0] + [0] * 10 + [-1.73, 1.89, 0.74, -2.58, 1.69]],
    dtype=np.float32,
)


# A 0.01 m/s agent 2 m from its neighbour: RVO2's linearProgram2 itself returns a speed 0.7%
# above v_pref (float32 arithmetic on metre-sized line points); act_batch keeps RVO2's result
# (the env clips every speed to v_pref).
RVO2_LP2_LEAVES_THE_DISC = np.array(
    [[1.96, 0, -0.97, -2.7, 2.66, 0, 0, 0.02, 0, 0, -1.74, -1.11, 0.02, 0.02]], dtype=np.float32
)


@settings(max_examples=300, deadline=None)
@given(crowd_arrays)
@example(RVO2_LEAVES_THE_DISC)
@example(RVO2_LP2_LEAVES_THE_DISC)
def test_speed_never_exceeds_v_pref_and_matches_rvo2(raw: np.ndarray) -> None:
    """The solver equals RVO2; ``act_batch``'s speed is at most ``v_pref`` or RVO2's own speed
    (up to rounding), and at most ``v_pref`` up to the tolerance where linearProgram3 ran."""
    obs = raw.copy()
    obs[:, 4] = np.abs(obs[:, 4]) / 6.0  # radii 0..0.5 m
    obs[:, OWN + 4 :: OTHER] = np.abs(obs[:, OWN + 4 :: OTHER]) / 6.0
    obs[:, 7] = np.abs(obs[:, 7]) / 2.0  # v_pref 0..1.5 m/s
    policy = ORCAPolicy()
    solution = policy.solve(obs)
    raw = solution.velocity.astype(np.float64)
    assert np.isfinite(raw).all()
    prefs = np.array([crowdnav_pref_velocity(row) for row in obs])
    reference = rvo2_batch(obs, policy, prefs)
    assert np.abs(raw - reference).max() <= 1e-4
    # act_batch: at most v_pref up to rounding (RVO2's own float32 rounding is kept) ...
    velocity = policy.act_batch(obs).astype(np.float64)
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    bound = np.maximum(obs[:, 7] * (1 + 1e-6), np.hypot(reference[:, 0], reference[:, 1]))
    lp3_cap = np.minimum(bound, obs[:, 7] * (1 + LP3_SPEED_TOLERANCE))
    assert (speed <= np.where(solution.used_lp3, lp3_cap, bound) + 1e-6).all()
    # ... and RVO2's velocity itself except where linearProgram3 left the disc
    capped = np.any(velocity != raw, axis=1)
    assert (solution.used_lp3 | ~capped).all()
    np.testing.assert_allclose(speed[capped], obs[capped, 7], rtol=1e-6)


LP3_LEAVES_THE_DISC = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.0],
        [-1.54150390625, 0.0, 0.5403022766113281, 0.8414709568023682, 0.109375, 0, 0, 1, 1],
        [-0.90234375, -1.203125, 0.07073719799518585, 0.9974949955940247, 0.3125, 0, 0, 1, 1.5],
        [-0.78955078125, 0.90234375, 0.0, 0.0, 0.2734375, 0.0, 0.0, 1.0, 0.0],
    ]
)
"""Full states ``[px, py, vx, vy, r, gx, gy, v_pref, theta]`` of a crowd of 4 (found by
hypothesis in ``tests/agents/test_hardening_agents.py``)."""


def test_act_batch_caps_a_linear_program3_velocity_that_leaves_the_disc() -> None:
    """RVO2 (and ``solve``) give agent 3 of this crowd speed 1.031 for v_pref 1; ``act_batch``
    scales that velocity back to v_pref, same direction, and leaves the others alone."""
    states = LP3_LEAVES_THE_DISC
    crowd = np.array(
        [
            np.concatenate([states[i], *(states[j, :5] for j in range(len(states)) if j != i)])
            for i in range(len(states))
        ],
        dtype=np.float32,
    )
    policy = ORCAPolicy()
    solution = policy.solve(crowd)
    raw = solution.velocity.astype(np.float64)
    reference = rvo2_batch(crowd, policy, np.array([crowdnav_pref_velocity(r) for r in crowd]))
    assert np.abs(raw - reference).max() <= 1e-4  # RVO2 leaves the disc too
    raw_speed = np.hypot(raw[:, 0], raw[:, 1])
    assert raw_speed[3] > 1.03 * crowd[3, 7] and solution.used_lp3[3]
    velocity = policy.act_batch(crowd).astype(np.float64)
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    assert speed[3] == pytest.approx(crowd[3, 7], rel=1e-6)
    np.testing.assert_allclose(velocity[3] / speed[3], raw[3] / raw_speed[3], rtol=1e-6)
    others = np.arange(len(crowd)) != 3
    np.testing.assert_array_equal(velocity[others], raw[others])


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("neighbor_dist", 0.0),
        ("neighbor_dist", -1.0),
        ("time_horizon", 0.0),
        ("time_horizon", -5.0),
        ("time_horizon_obst", 0.0),
        ("time_step", 0.0),
        ("time_step", float("nan")),
        ("safety_space", -0.1),
        ("max_neighbors", -1),
        ("max_neighbors", 2.5),
        ("tie_break_angle", 0.1),
        ("tie_break_angle", -1e-6),
    ],
)
def test_bad_parameters_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        ORCAPolicy(**{field: value})


@pytest.mark.parametrize(
    ("field", "value", "accepted"),
    [
        ("max_neighbors", 2**63, ">= 0 and <= 10000"),
        ("max_neighbors", 10_001, ">= 0 and <= 10000"),
        ("max_neighbors", np.int64(-3), ">= 0 and <= 10000"),
        ("max_neighbors", True, "an integer >= 0 and <= 10000"),
        ("neighbor_dist", 1e7, r"> 0 and <= 1e\+06 \(m\)"),
        ("neighbor_dist", float("inf"), r"> 0 and <= 1e\+06 \(m\)"),
        ("time_horizon", 10**400, r">= 1e-06 and <= 1e\+06 \(s\)"),
        ("time_horizon", 1e-300, r">= 1e-06 and <= 1e\+06 \(s\)"),  # float32(1e-300) is 0
        ("time_step", 1e-7, r">= 1e-06 and <= 1e\+06 \(s\)"),
        ("time_horizon_obst", 1e7, r">= 1e-06 and <= 1e\+06 \(s\)"),
        ("safety_space", 1e5, r">= 0 and <= 10000 \(m\)"),
        ("safety_space", float("nan"), r">= 0 and <= 10000 \(m\)"),
    ],
)
def test_parameters_beyond_their_range_name_value_and_range(
    field: str, value: object, accepted: str
) -> None:
    named = re.escape(f"{field}={value!r}")
    with pytest.raises(ValueError, match=f"^{named} must be .*{accepted}$"):
        ORCAPolicy(**{field: value})


@pytest.mark.parametrize(
    "params",
    [
        {"max_neighbors": 10_000},
        {"neighbor_dist": 1e6},
        {"time_horizon": 1e-6, "time_step": 1e6},
        {"time_horizon": 1e6, "time_step": 1e-6},
        {"safety_space": 1e4},
    ],
)
def test_parameters_at_the_ends_of_their_ranges_give_finite_velocities(params: dict) -> None:
    rng = np.random.default_rng(5)
    obs = np.zeros((50, 9 + 5 * 3), dtype=np.float32)
    obs[:, 0:4] = rng.uniform(-2, 2, (50, 4))
    obs[:, 4] = 0.3
    obs[:, 5:7] = rng.uniform(-4, 4, (50, 2))
    obs[:, 7] = 1.0
    others = obs[:, 9:].reshape(50, 3, 5)
    others[:, :, 0:4] = rng.uniform(-2, 2, (50, 3, 4))
    others[:, :, 4] = 0.3
    velocity = ORCAPolicy(**params).act_batch(obs)
    assert np.isfinite(velocity).all()
    assert (np.hypot(*velocity.T) <= 1 + 1e-4).all()


GOOD = np.array([0, 0, 0, 0, 0.3, 1, 1, 1, 0, 2, 0, 0, 0, 0.3], dtype=np.float32)


@pytest.mark.parametrize(
    ("observation", "message"),
    [
        (GOOD[None, :], "1-D"),
        (GOOD[:10], "9 \\+ 5k"),
        (GOOD[:8], "9 \\+ 5k"),
        (np.r_[GOOD[:4], np.nan, GOOD[5:]], "finite"),
        (np.r_[GOOD[:2], np.inf, GOOD[3:]], "finite"),
        (np.r_[GOOD[:4], -0.3, GOOD[5:]], "radius \\(index 4\\)"),
        (np.r_[GOOD[:13], -0.1], "radius \\(index 13\\)"),
        (np.r_[GOOD[:7], -1.0, GOOD[8:]], "v_pref"),
        (np.array(["a"] * 14), "real numbers"),
    ],
)
def test_bad_observations_are_named(observation: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ORCAPolicy().act(observation)


@pytest.mark.parametrize("observations", [GOOD, GOOD[None, None, :], np.zeros((2, 12))])
def test_bad_batches_are_named(observations: np.ndarray) -> None:
    with pytest.raises(ValueError, match="9 \\+ 5k"):
        ORCAPolicy().act_batch(observations)


def test_bad_pure_function_input() -> None:
    position, velocity = np.zeros((3, 2)), np.zeros((3, 2))
    radius, speed, pref = np.full(3, 0.3), np.ones(3), np.zeros((3, 2))
    neighbors, neighbor_radius = np.ones((3, 2, 2)), np.full((3, 2), 0.3)
    kwargs = {"time_step": 0.25, "time_horizon": 5.0, "neighbor_dist": 10.0, "max_neighbors": 10}
    args = (position, velocity, radius, speed, pref, neighbors, neighbors, neighbor_radius)
    assert orca_velocities(*args, **kwargs).shape == (3, 2)
    with pytest.raises(ValueError, match="radius must have shape"):
        orca_velocities(*args[:2], np.full(2, 0.3), *args[3:], **kwargs)
    with pytest.raises(ValueError, match="neighbor_position must have shape"):
        orca_velocities(*args[:5], np.ones((3, 2)), *args[6:], **kwargs)
    with pytest.raises(ValueError, match="neighbor_mask must have shape"):
        orca_velocities(*args, np.ones((3, 3), dtype=bool), **kwargs)
    with pytest.raises(ValueError, match="max_speed must have shape"):
        orca_velocities(*args[:3], np.ones(2), *args[4:], **kwargs)
    for name, value in [
        ("time_step", 0.0),
        ("time_horizon", -1.0),
        ("neighbor_dist", 0.0),
        ("max_neighbors", -2),
        ("max_neighbors", 2**63),
        ("neighbor_dist", 1e7),
        ("time_horizon", 1e-7),
    ]:
        with pytest.raises(ValueError, match=name):
            orca_velocities(*args, **{**kwargs, name: value})
    with pytest.raises(ValueError, match="dtype"):
        orca_velocities(*args, **kwargs, dtype=np.float16)
    lines = agent_orca_lines(
        position.T, velocity.T, radius, neighbors.transpose(2, 1, 0),
        neighbors.transpose(2, 1, 0), neighbor_radius.T, **kwargs,
    )  # fmt: skip
    with pytest.raises(ValueError, match="num_obstacle_lines"):
        solve_orca_program(lines, speed, pref.T, num_obstacle_lines=3)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_solver_constants_are_rvo2s_numbers_as_0d_arrays_of_the_working_dtype(dtype):
    constants = solver._make_constants(dtype)
    expected = {
        "zero": 0.0, "half": 0.5, "one": 1.0, "epsilon": 1e-5, "minus_epsilon": -1e-5,
        "inf": np.inf, "minus_inf": -np.inf,
    }  # fmt: skip
    assert constants._fields == tuple(expected)
    for name, value in expected.items():
        constant = getattr(constants, name)
        assert constant.shape == () and constant.dtype == dtype, name
        assert constant == dtype(value), name
    assert all(
        np.array_equal(a, b) for a, b in zip(constants, solver._CONSTANTS[dtype], strict=True)
    )


def test_solver_index_grids_and_gather_offsets_built_afresh(monkeypatch):
    """The cached helpers as a new process builds them: ``[j, i] = j < i``, ``[i, 0] = i``,
    and the flat (6, N, B) offsets ``k N B + b``."""
    monkeypatch.setattr(solver, "_INDEX_CACHE", {})
    monkeypatch.setattr(solver, "_GATHER_CACHE", {})
    before = solver._index_helper("j_before_i", 4)
    assert before.shape == (4, 4, 1) and before.dtype == bool
    assert [[bool(before[j, i, 0]) for i in range(4)] for j in range(4)] == [
        [j < i for i in range(4)] for j in range(4)
    ]
    line = solver._index_helper("line", 3)
    assert line.shape == (3, 1) and line[:, 0].tolist() == [0, 1, 2]
    for batch in (2, 70):  # cached, and not
        offsets = solver._gather_offsets(5, batch)
        assert offsets.shape == (6, 1, batch)
        expected = [[[k * 5 * batch + b for b in range(batch)]] for k in range(6)]
        assert offsets.tolist() == expected
    assert solver._index_helper("j_before_i", 4) is before  # kept for the next call
