"""The episode rules both envs call (crowdnav_pz.episode): one world and a batch agree."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from crowdnav_pz import CrowdNavConfig
from crowdnav_pz.episode import (
    HUGE,
    OUTCOMES,
    AgentTable,
    agent_end,
    codes_terminate,
    may_end,
    outcome_codes,
    outcome_conditions,
    robot_outcome,
    tame_commands,
    terminates,
)

CASES = list(itertools.product([-0.1, 0.0, 0.5], [False, True], [3, 100]))
"""(robot d_min (m), robot arrived, steps) with max_steps = 100."""


def test_outcomes_follow_the_priority_collision_success_timeout() -> None:
    assert robot_outcome(outcome_conditions(-0.1, True, 100, 100)) == "collision"
    assert robot_outcome(outcome_conditions(0.0, True, 100, 100)) == "success"
    assert robot_outcome(outcome_conditions(0.5, False, 100, 100)) == "timeout"
    assert robot_outcome(outcome_conditions(0.5, False, 99, 100)) is None
    assert [terminates(name) for name in (*OUTCOMES, None)] == [True, True, False, False]


def test_batched_outcomes_and_ends_are_the_single_worlds() -> None:
    d_min = np.array([case[0] for case in CASES])
    arrived = np.array([case[1] for case in CASES])
    steps = np.array([case[2] for case in CASES])
    codes = outcome_codes(outcome_conditions(d_min, arrived, steps, 100))
    assert codes.dtype == np.int8
    over = codes >= 0
    batch = agent_end(over, codes_terminate(codes), arrived, d_min)
    for k, (distance, at_goal, count) in enumerate(CASES):
        outcome = robot_outcome(outcome_conditions(distance, at_goal, count, 100))
        assert codes[k] == (-1 if outcome is None else OUTCOMES.index(outcome))
        single = agent_end(outcome is not None, terminates(outcome), at_goal, distance)
        assert all(type(flag) is bool for flag in single)
        assert single == tuple(bool(flags[k]) for flags in batch)
    # a truncated agent is never terminated, and only an ended episode truncates
    parked, terminated, truncated = batch
    assert not (terminated & truncated).any() and not (truncated & ~over).any()
    assert (parked == (arrived & (d_min >= 0.0))).all()


def test_huge_commands_are_scaled_along_their_direction_or_clipped_for_a_unicycle() -> None:
    command = np.array([[3e6, -4e6], [3.0, -4.0], [5e6, 0.25]])
    tamed = tame_commands(command, np.array([False, False, True]))
    np.testing.assert_array_equal(tamed[0], [3e6 * (HUGE / 4e6), -HUGE])
    np.testing.assert_array_equal(tamed[1], command[1])
    np.testing.assert_array_equal(tamed[2], [HUGE, 0.25])


def test_the_agent_table_names_and_sizes_every_agent() -> None:
    config = CrowdNavConfig(
        num_humans=2, scenario="circle_crossing", robot_radius=0.4, robot_kinematics="unicycle"
    )
    agents = AgentTable.from_config(config)
    assert agents.names == ("robot_0", "human_0", "human_1") and len(agents) == 3
    assert agents.agent_index("human_1") == 2
    np.testing.assert_array_equal(agents.radius, [0.4, 0.3, 0.3])
    assert agents.radius_sum[0, 1] == pytest.approx(0.7) and agents.radius_sum[1, 1] == -np.inf
    assert agents.unicycle.tolist() == [True, False, False]
    assert agents.action_form(0).startswith("(v, rotation)")
    with pytest.raises(ValueError, match=r"unknown agent 'human_2'; agents are robot_0, human_0"):
        agents.agent_index("human_2")
    with pytest.raises(ValueError, match=r"unknown agent \[1\]"):
        agents.agent_index([1])  # unhashable


def test_no_flag_is_set_unless_the_episode_ends_or_someone_arrives() -> None:
    for over, terminated_all, arrived, d_min in itertools.product(
        [False, True], [False, True], [False, True], [-0.1, 0.0, 0.5]
    ):
        if terminated_all and not over:
            continue  # a terminating outcome ends the episode
        flags = agent_end(over, terminated_all, arrived, d_min)
        if not may_end(over, [arrived]):
            assert flags == (False, False, False)
