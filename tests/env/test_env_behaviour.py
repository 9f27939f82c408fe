"""Hand-computed behaviour of the env: start state, d_min inside a step, rewards, episode end."""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest
from gymnasium.utils import seeding

from crowdnav_pz import REWARD_PRESETS, CrowdNavConfig, parallel_env
from crowdnav_pz.scenarios import (
    PAPER_HUMAN_START,
    SCENARIO_BUILDERS,
    SCENARIOS,
    CircleCrossing,
    PaperScenario,
    SquareCrossing,
)

STILL = {"robot_0": (0.0, 0.0), "human_0": (0.0, 0.0)}


def test_paper_starting_observation():
    env = parallel_env()
    observations, infos = env.reset(seed=0)
    hx, hy = PAPER_HUMAN_START
    robot = [0, -4, 0, 0, 0.3, 0, 4, 1, math.pi / 2, hx, hy, 0, 0, 0.3]
    human = [hx, hy, 0, 0, 0.3, -hx, -hy, 1, math.atan2(-hy, -hx), 0, -4, 0, 0, 0.3]
    np.testing.assert_array_equal(observations["robot_0"], np.array(robot, dtype=np.float32))
    np.testing.assert_array_equal(observations["human_0"], np.array(human, dtype=np.float32))
    assert infos["robot_0"]["outcome"] is None
    assert infos["robot_0"]["d_min"] == pytest.approx(math.hypot(hx, hy + 4) - 0.6)


def _crossing(reward="paper", robot_speed=1.0):
    """Robot and human pass each other inside one step; both step ends are 0.1245 m apart."""
    env = parallel_env(reward=reward)
    # relative segment from (0.25, 0.68) to (-0.25, 0.68): closest at mid-step, 0.68 m
    shift = 0.125 * (robot_speed + 1.0) / 2.0
    starts = [(-shift, -0.34), (shift, 0.34)]
    env.reset(options={"starts": starts, "goals": [(0, 4), (-4, 0)]})
    return env.step({"robot_0": (robot_speed, 0.0), "human_0": (-1.0, 0.0)})


@pytest.mark.parametrize(
    ("preset", "expected"),
    [("paper", -0.1 - 0.08 / 2), ("crowdnav", (0.08 - 0.2) * 0.5 * 0.25)],
)
def test_d_min_is_found_inside_the_step_not_at_its_ends(preset, expected):
    _, rewards, terminations, truncations, infos = _crossing(preset)
    for agent in ("robot_0", "human_0"):
        assert infos[agent]["d_min"] == pytest.approx(0.08, abs=1e-12)
        assert rewards[agent] == pytest.approx(expected, abs=1e-12)
        assert infos[agent]["reward_terms"]["discomfort"] == pytest.approx(expected, abs=1e-12)
        assert infos[agent]["reward_terms"]["goal"] == 0.0
        assert not terminations[agent] and not truncations[agent]
    # the same pass sampled only at the step's ends looks comfortable
    assert math.hypot(0.25, 0.68) - 0.6 > 0.2 - 0.08


def test_scr_scales_crowdnav_discomfort_by_the_unused_speed():
    _, rewards, *_, infos = _crossing("scr", robot_speed=0.5)
    crowdnav = (0.08 - 0.2) * 0.5 * 0.25
    assert infos["robot_0"]["d_min"] == pytest.approx(0.08, abs=1e-12)
    assert rewards["robot_0"] == pytest.approx(crowdnav * (1 - 0.5), abs=1e-12)
    assert rewards["human_0"] == pytest.approx(0.0, abs=1e-12)  # at full speed


@pytest.mark.parametrize("preset", REWARD_PRESETS)
def test_collision_ends_the_episode_for_everyone(preset):
    env = parallel_env(reward=preset)
    env.reset(options={"starts": [(0, -0.4), (0, 0.4)], "goals": [(0, 4), (0, -4)]})
    _, rewards, terminations, truncations, infos = env.step(
        {"robot_0": (0.0, 1.0), "human_0": (0.0, -1.0)}
    )
    # gap 0.2 m closes at 2 m/s: overlap by 0.3 m at the end of the step
    assert infos["robot_0"]["d_min"] == pytest.approx(-0.3)
    assert rewards == {"robot_0": -0.25, "human_0": -0.25}
    assert terminations == {"robot_0": True, "human_0": True}
    assert truncations == {"robot_0": False, "human_0": False}
    assert infos["robot_0"]["outcome"] == "collision"
    assert infos["robot_0"]["collisions"] == ("human_0",)
    assert env.agents == []
    with pytest.raises(ValueError, match="after the episode ended"):
        env.step(STILL)


def test_success_at_the_goal():
    env = parallel_env()
    env.reset(options={"starts": [(0, 3.5), (-4, 0)], "goals": [(0, 4), (4, 0)]})
    observations, rewards, terminations, _, infos = env.step(
        {"robot_0": (0.0, 1.0), "human_0": (0.0, 0.0)}
    )
    # the robot ends at (0, 3.75): 0.25 m from its goal, within its radius 0.3
    assert observations["robot_0"][1] == pytest.approx(3.75)
    assert rewards["robot_0"] == 1.0
    assert infos["robot_0"]["outcome"] == "success"
    assert terminations == {"robot_0": True, "human_0": True}


def test_truncation_after_exactly_100_steps_standing_still():
    env = parallel_env()
    env.reset(seed=0)
    for step in range(1, 101):
        _, rewards, terminations, truncations, infos = env.step(STILL)
        assert rewards == {"robot_0": 0.0, "human_0": 0.0}
        assert not any(terminations.values())
        if step < 100:
            assert not any(truncations.values()) and infos["robot_0"]["outcome"] is None
    assert truncations == {"robot_0": True, "human_0": True}
    assert infos["robot_0"]["outcome"] == "timeout"
    assert not any(math.copysign(1, v) < 0 for v in infos["robot_0"]["reward_terms"].values())
    assert env.num_steps == 100 and env.num_steps * env.config.time_step == 25.0
    assert env.agents == []


def test_a_human_at_its_goal_stops_and_leaves_but_stays_in_the_world():
    env = parallel_env()
    env.reset(options={"starts": [(0, -4), (2.0, 0.0)], "goals": [(0, 4), (2.2, 0.0)]})
    observations, rewards, terminations, _, _ = env.step(
        {"robot_0": (0.0, 0.0), "human_0": (1.0, 0.0)}
    )
    assert rewards["human_0"] == 1.0 and terminations["human_0"]
    assert not terminations["robot_0"]
    assert env.agents == ["robot_0"]
    where = observations["robot_0"][9:11].copy()
    # the robot goes on alone; the human's action is no longer asked for and it stands still
    observations, rewards, *_ = env.step({"robot_0": (0.0, 1.0)})
    assert set(rewards) == {"robot_0"}
    np.testing.assert_array_equal(observations["robot_0"][9:11], where)
    np.testing.assert_array_equal(observations["robot_0"][11:13], [0.0, 0.0])


def test_human_human_collision_is_reported_and_penalised_but_ends_nothing():
    env = parallel_env(scenario="circle_crossing", num_humans=2)
    env.reset(
        options={
            "starts": [(0, -4), (-0.35, 2.0), (0.35, 2.0)],
            "goals": [(0, 4), (-4, 2.0), (4, 2.0)],
        }
    )
    _, rewards, terminations, _, infos = env.step(
        {"robot_0": (0.0, 0.0), "human_0": (1.0, 0.0), "human_1": (-1.0, 0.0)}
    )
    assert infos["human_0"]["collisions"] == ("human_1",)
    assert infos["human_1"]["collisions"] == ("human_0",)
    assert rewards["human_0"] == rewards["human_1"] == -0.25
    assert rewards["robot_0"] == 0.0 and infos["robot_0"]["outcome"] is None
    assert not any(terminations.values())


def test_over_speed_is_clipped_along_its_direction_not_rejected():
    env = parallel_env()
    env.reset(seed=0)
    observations, *_ = env.step({"robot_0": (3.0, 4.0), "human_0": (1e300, 0.0)})
    np.testing.assert_allclose(observations["robot_0"][2:4], [0.6, 0.8], rtol=1e-6)
    np.testing.assert_allclose(observations["human_0"][2:4], [1.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(observations["robot_0"][0:2], [0.15, -3.8], rtol=1e-6)


def test_unicycle_robot_turns_then_moves():
    env = parallel_env(robot_kinematics="unicycle")
    observations, _ = env.reset(seed=0)
    assert observations["robot_0"][8] == pytest.approx(math.pi / 2)
    observations, *_ = env.step({"robot_0": (2.0, -math.pi / 2), "human_0": (0.0, 0.0)})
    # speed clipped to 1, heading turned from +y to +x
    np.testing.assert_allclose(observations["robot_0"][0:4], [0.25, -4.0, 1.0, 0.0], atol=1e-6)
    assert observations["robot_0"][8] == pytest.approx(0.0, abs=1e-6)


def test_config_defaults_are_the_papers_world():
    config = CrowdNavConfig()
    assert (config.time_step, config.time_limit, config.max_steps) == (0.25, 25.0, 100)
    assert (config.robot_radius, config.robot_v_pref, config.num_humans) == (0.3, 1.0, 1)
    assert config.reward.preset == "paper"
    assert (config.reward.success_reward, config.reward.collision_penalty) == (1.0, -0.25)


def test_config_builds_the_scenario_object_from_its_flat_fields():
    assert CrowdNavConfig().layout == PaperScenario()
    circle = CrowdNavConfig(scenario="circle_crossing", circle_radius=5.0, start_noise=0.0)
    assert circle.layout == CircleCrossing(radius=5.0, start_noise=0.0)
    square = CrowdNavConfig(scenario="square_crossing", square_width=12.0)
    assert square.layout == SquareCrossing(width=12.0)
    assert SCENARIOS == tuple(SCENARIO_BUILDERS) == ("paper", "circle_crossing", "square_crossing")
    for layout in (PaperScenario(), circle.layout, square.layout):
        assert pickle.loads(pickle.dumps(layout)) == layout
        assert hash(layout) == hash(type(layout)(**vars(layout)))
    # the cached object is not part of the config's fields, pickle or equality
    assert pickle.dumps(circle) == pickle.dumps(dataclasses.replace(circle))
    assert pickle.loads(pickle.dumps(circle)) == circle


def test_scenario_extents_are_the_largest_start_or_goal_coordinate():
    assert PaperScenario().extent() == 4.0  # the robot's start and goal
    assert CircleCrossing(5.0, 0.5).extent() == 5.5
    assert CircleCrossing(2.0, 0.5).extent() == 4.0
    assert SquareCrossing(12.0).extent() == 6.0
    assert SquareCrossing(6.0).extent() == 4.0


def test_circle_crossing_samples_humans_on_the_circle_apart_from_each_other():
    layout = CircleCrossing(radius=5.0, start_noise=0.0)
    rng, _ = seeding.np_random(3)
    starts, goals = layout.sample(rng, 4, 0.3, 0.3, 0.2)
    assert starts.shape == goals.shape == (5, 2) and starts.dtype == np.float64
    np.testing.assert_array_equal(starts[0], [0.0, -4.0])
    np.testing.assert_array_equal(goals[0], [0.0, 4.0])
    np.testing.assert_allclose(np.hypot(*starts[1:].T), 5.0)
    np.testing.assert_array_equal(goals[1:], -starts[1:])
    gaps = np.hypot(*(starts[:, None] - starts[None]).T)[~np.eye(5, dtype=bool)]
    assert gaps.min() >= 0.3 + 0.3 + 0.2
    env = parallel_env(scenario="circle_crossing", num_humans=4, circle_radius=5.0, start_noise=0.0)
    env.reset(seed=3)  # the env draws the same starts from the same seed
    np.testing.assert_array_equal(env.world_state[:, 0:2], starts)


def test_square_crossing_humans_cross_from_one_half_to_the_other():
    rng, _ = seeding.np_random(0)
    starts, goals = SquareCrossing(width=10.0).sample(rng, 6, 0.3, 0.3, 0.2)
    assert starts.shape == goals.shape == (7, 2)
    assert (np.abs(starts[1:]) <= 5.0).all() and (np.abs(goals[1:]) <= 5.0).all()
    assert (np.sign(starts[1:, 0]) != np.sign(goals[1:, 0])).all()


def test_paper_scenario_has_exactly_one_human():
    starts, goals = PaperScenario().sample(np.random.default_rng(0), 1, 0.3, 0.3, 0.2)
    np.testing.assert_array_equal(starts, [[0.0, -4.0], PAPER_HUMAN_START])
    np.testing.assert_array_equal(goals, -starts)
    with pytest.raises(ValueError, match="paper scenario has exactly 1 human"):
        PaperScenario().sample(np.random.default_rng(0), 2, 0.3, 0.3, 0.2)
