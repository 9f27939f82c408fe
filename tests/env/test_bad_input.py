"""Bad input: clear ValueErrors at the boundary, one-line CLI errors with exit status 2."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from crowdnav_pz import CrowdNavConfig, RewardConfig, parallel_env
from crowdnav_pz.cli.main import main
from crowdnav_pz.numbers import INTEGERS, check_int


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"time_step": -0.25}, "time_step=-0.25 must be > 0"),
        ({"time_step": math.nan}, "time_step=nan must be a finite number"),
        ({"time_limit": 25.1}, "multiple of time_step"),
        ({"num_humans": 0}, "num_humans=0 must be >= 1"),
        ({"num_humans": 2.0}, "must be an integer"),
        ({"num_humans": 3}, "paper scenario has exactly 1 human"),
        ({"robot_radius": 0.0}, "robot_radius=0.0 must be > 0"),
        ({"human_radius": -1}, "human_radius=-1 must be > 0"),
        ({"human_v_pref": 0}, "human_v_pref=0 must be > 0"),
        ({"scenario": "corridor"}, "scenario 'corridor' is unknown; accepted: paper"),
        ({"reward": "nice"}, "reward preset 'nice' is unknown; accepted: paper, crowdnav, scr"),
        ({"robot_kinematics": "diff"}, "robot_kinematics 'diff' is unknown"),
        ({"start_noise": -0.1}, "start_noise=-0.1 must be >= 0 and <= 10000 (m)"),
    ],
)
def test_bad_config_values_are_rejected_with_field_and_range(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        CrowdNavConfig(**kwargs)
    with pytest.raises(ValueError):
        parallel_env(**kwargs)


@pytest.mark.parametrize(
    ("value", "low", "high", "message"),
    [
        (0, 1, 5, "n=0 must be >= 1 and <= 5 (steps)"),
        (6, 1, 5, "n=6 must be >= 1 and <= 5 (steps)"),
        (-1, 0, None, "n=-1 must be >= 0 (steps)"),
        (True, 0, None, "n=True must be an integer >= 0 (steps)"),
        (2.0, 1, 5, "n=2.0 must be an integer >= 1 and <= 5 (steps)"),
        ("3", 1, 5, "n='3' must be an integer >= 1 and <= 5 (steps)"),
        (np.int64(3), 1, 5, "n=np.int64(3) must be an integer >= 1 and <= 5 (steps)"),
    ],
)
def test_check_int_names_the_value_and_the_accepted_range(value, low, high, message):
    with pytest.raises(ValueError) as error:
        check_int("n", value, low, high, unit="steps")
    assert str(error.value) == message


def test_check_int_returns_a_python_int():
    assert check_int("n", 10**30, 1) == 10**30
    number = check_int("n", np.int64(3), 1, 5, types=INTEGERS)
    assert number == 3 and type(number) is int
    with pytest.raises(ValueError, match=r"^n=np\.False_ must be an integer >= 0$"):
        check_int("n", np.False_, 0, types=INTEGERS)


def test_bad_reward_values_and_unknown_env_arguments():
    with pytest.raises(ValueError, match=r"collision_penalty=0\.5 must be <= 0"):
        RewardConfig(collision_penalty=0.5)
    with pytest.raises(ValueError, match="discomfort_dist=-1 must be >= 0"):
        RewardConfig(discomfort_dist=-1)
    with pytest.raises(ValueError, match="unknown argument\\(s\\) num_robots"):
        parallel_env(num_robots=2)
    with pytest.raises(ValueError, match=r"max_cycles=0 must be >= 1 and <= 10000000 \(steps\)"):
        parallel_env(max_cycles=0)
    with pytest.raises(ValueError, match=r"max_cycles=2\.0 must be an integer >= 1 and <= 1000"):
        parallel_env(max_cycles=2.0)
    with pytest.raises(ValueError, match="render_mode='human' is not supported"):
        parallel_env(render_mode="human")


def test_crowded_random_scenario_fails_at_reset_with_a_hint():
    env = parallel_env(scenario="circle_crossing", num_humans=60)
    with pytest.raises(ValueError, match="could not place human"):
        env.reset(seed=0)


def test_step_before_reset():
    with pytest.raises(ValueError, match="before reset"):
        parallel_env().step({"robot_0": (0, 0), "human_0": (0, 0)})


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        ({"robot_0": (math.nan, 0.0), "human_0": (0, 0)}, "'robot_0' is \\[nan, 0.0\\]"),
        ({"robot_0": (0.0, 0.0), "human_0": (math.inf, 0)}, "'human_0' is \\[inf, 0.0\\]"),
        ({"robot_0": (0.0, 0.0, 1.0), "human_0": (0, 0)}, "'robot_0' has shape \\(3,\\)"),
        ({"robot_0": [[0.0, 0.0]], "human_0": (0, 0)}, "'robot_0' has shape \\(1, 2\\)"),
        ({"robot_0": "fast", "human_0": (0, 0)}, "'robot_0' is 'fast'"),
        ({"robot_0": (0.0, 0.0)}, "no action for live agent 'human_0'"),
        ({"robot_0": (0, 0), "human_0": (0, 0), "human_7": (0, 0)}, "unknown agent 'human_7'"),
        ([(0, 0), (0, 0)], "actions must be a dict"),
    ],
)
def test_bad_actions_name_the_agent_value_and_form(actions, message):
    env = parallel_env()
    env.reset(seed=0)
    before = env.world_state
    with pytest.raises(ValueError, match=message):
        env.step(actions)
    np.testing.assert_array_equal(env.world_state, before)  # nothing moved
    assert env.num_steps == 0


def test_unknown_agent_space_lookup():
    with pytest.raises(ValueError, match="unknown agent 'robot_1'"):
        parallel_env().observation_space("robot_1")


def test_bad_reset_options():
    env = parallel_env()
    with pytest.raises(ValueError, match="both 'starts' and 'goals'"):
        env.reset(options={"starts": [(0, 0), (1, 1)]})
    with pytest.raises(ValueError, match="finite \\(2, 2\\) array"):
        env.reset(options={"starts": [(0, 0)], "goals": [(0, 1)]})
    with pytest.raises(ValueError, match="within \\+-5 m"):
        env.reset(options={"starts": [(0, 0), (90, 0)], "goals": [(0, 1), (1, 0)]})
    with pytest.warns(UserWarning, match="ignores unknown option"):
        env.reset(options={"speed": 3})


def test_cli_bad_value_is_one_line_and_exit_2(capsys):
    assert main(["rollout", "--num-humans", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["crowdnav-pz rollout: error: --num-humans 0 must be >= 1 and <= 1000"]


def test_cli_unknown_choice_exits_2():
    with pytest.raises(SystemExit) as exit_info:
        main(["rollout", "--scenario", "corridor"])
    assert exit_info.value.code == 2


def test_cli_default_rollout_orca_human_avoids_the_straight_robot(capsys):
    assert main(["rollout"]) == 0
    fields = dict(item.split("=") for item in capsys.readouterr().out.split())
    assert fields["outcome"] == "success"  # the ORCA human steps aside
    assert float(fields["min_separation"].rstrip("m")) >= 0.0
    assert main(["rollout", "--humans", "linear"]) == 0  # two straight walkers collide
    assert "outcome=collision" in capsys.readouterr().out


def test_cli_rollout_prints_outcome_steps_and_separation():
    result = subprocess.run(
        [sys.executable, "-m", "crowdnav_pz.cli.main", "rollout", "--seed", "3"],
        capture_output=True,
        text=True,
        check=True,
    )
    line = result.stdout.strip()
    assert line.startswith("outcome=") and " steps=" in line and " min_separation=" in line
    outcome = line.split()[0].split("=")[1]
    assert outcome in {"success", "collision", "timeout"}
