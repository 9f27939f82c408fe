"""The Gymnasium single-agent views RobotNav and HumanNav (``crowdnav_pz.agents.views.envs``)."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import crowdnav_pz
from crowdnav_pz import ROBOT
from crowdnav_pz.agents.policies.driver import load_policy
from crowdnav_pz.agents.policies.linear import LinearPolicy
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.views.envs import HUMAN_NAV_ID, ROBOT_NAV_ID, HumanNavEnv, RobotNavEnv

WORLDS: list[dict[str, Any]] = [
    {},
    {"scenario": "circle_crossing", "num_humans": 3},
    {"scenario": "square_crossing", "num_humans": 2, "reward": "crowdnav"},
    {"scenario": "circle_crossing", "num_humans": 2, "render_mode": "rgb_array"},
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained run in the paper's world (about 2 s)."""
    from crowdnav_pz.cli.main import main

    out = tmp_path_factory.mktemp("views") / "run"
    argv = ["train", "--il-episodes", "3", "--il-epochs", "1", "--episodes", "2"]
    argv += ["--train-batches", "2", "--test-episodes", "1", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    return out


def _checked(env: gymnasium.Env) -> list[str]:
    """check_env's warnings (as texts) on ``env``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(warning.message) for warning in caught]


def _play(env: gymnasium.Env, seed: int, steps: int = 200) -> list[tuple[Any, ...]]:
    """A trajectory under seeded random actions: (obs, reward, terminated, truncated, info)."""
    observation, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    trajectory: list[tuple[Any, ...]] = [(observation, info)]
    for _ in range(steps):
        step = env.step(env.action_space.sample())
        trajectory.append(step)
        if step[2] or step[3]:
            break
    return trajectory


# ---------------------------------------------------------------------------- registration


def test_import_registers_the_views_without_importing_agents_or_torch() -> None:
    code = (
        "import sys, gymnasium, crowdnav_pz; "
        f"assert {ROBOT_NAV_ID!r} in gymnasium.registry; "
        f"assert {HUMAN_NAV_ID!r} in gymnasium.registry; "
        "assert 'crowdnav_pz.agents' not in sys.modules, sorted(sys.modules); "
        "assert 'torch' not in sys.modules, sorted(sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    assert gymnasium.spec(ROBOT_NAV_ID).entry_point == "crowdnav_pz.agents.views.envs:RobotNavEnv"
    assert gymnasium.spec(HUMAN_NAV_ID).entry_point == "crowdnav_pz.agents.views.envs:HumanNavEnv"


# ---------------------------------------------------------------------------- Gymnasium's checker


@pytest.mark.parametrize("world", WORLDS, ids=lambda w: "-".join(map(str, w.values())) or "paper")
@pytest.mark.parametrize("env_id", [ROBOT_NAV_ID, HUMAN_NAV_ID])
def test_check_env_passes_without_warnings(env_id: str, world: dict[str, Any]) -> None:
    env = gymnasium.make(env_id, **world)
    assert _checked(env.unwrapped) == []
    # the made env: only the notice that it is wrapped
    messages = _checked(env)
    assert len(messages) == 1 and "different from the unwrapped" in messages[0]


def test_check_env_on_another_human_and_a_unicycle_robot(run_dir: Path) -> None:
    env = gymnasium.make(HUMAN_NAV_ID, scenario="circle_crossing", num_humans=3, human=2)
    assert env.unwrapped.agent == "human_2" and _checked(env.unwrapped) == []
    env = gymnasium.make(HUMAN_NAV_ID, robot=str(run_dir))
    assert _checked(env.unwrapped) == []
    # a unicycle robot's (v, rotation) Box cannot be [-1, 1]^2: Gymnasium's only remark
    env = gymnasium.make(ROBOT_NAV_ID, robot_kinematics="unicycle")
    messages = _checked(env.unwrapped)
    assert len(messages) == 1 and "normalized space" in messages[0]
    assert _checked(gymnasium.make(HUMAN_NAV_ID, robot_kinematics="unicycle").unwrapped) == []


def test_spaces_metadata_and_render_are_the_parallel_envs() -> None:
    view = RobotNavEnv(scenario="circle_crossing", num_humans=2, render_mode="rgb_array")
    parallel = view.parallel_env
    assert view.observation_space is parallel.observation_space(ROBOT)
    assert view.action_space is parallel.action_space(ROBOT)
    assert view.observation_space.shape == (19,)
    assert view.metadata == {"render_modes": ["rgb_array"], "render_fps": 4.0}
    assert RobotNavEnv.metadata == {"render_modes": ["rgb_array"], "render_fps": 4}
    human = HumanNavEnv(scenario="circle_crossing", num_humans=2, human=1, time_step=0.1)
    assert human.action_space is human.parallel_env.action_space("human_1")
    assert human.metadata["render_fps"] == pytest.approx(10.0)
    view.reset(seed=0)
    frame = view.render()
    assert frame is not None and frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    reference = crowdnav_pz.parallel_env(
        scenario="circle_crossing", num_humans=2, render_mode="rgb_array"
    )
    reference.reset(seed=0)
    np.testing.assert_array_equal(frame, reference.render())


# ---------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("env_id", [ROBOT_NAV_ID, HUMAN_NAV_ID])
def test_same_seed_same_trajectory(env_id: str) -> None:
    world = {"scenario": "circle_crossing", "num_humans": 3}
    first = _play(gymnasium.make(env_id, **world), seed=7)
    again = _play(gymnasium.make(env_id, **world), seed=7)
    other = _play(gymnasium.make(env_id, **world), seed=8)
    assert len(first) > 2
    assert gymnasium.utils.env_checker.data_equivalence(first, again, exact=True)
    assert not np.array_equal(first[0][0], other[0][0])
    env = gymnasium.make(env_id, **world)  # reseeding the same env restarts the same way
    _play(env, seed=1, steps=3)
    assert gymnasium.utils.env_checker.data_equivalence(_play(env, seed=7), first, exact=True)


def test_views_pickle() -> None:
    view = HumanNavEnv(scenario="circle_crossing", num_humans=2, human=1, robot="linear")
    copy = pickle.loads(pickle.dumps(view))
    assert isinstance(copy, HumanNavEnv) and copy.agent == "human_1"
    assert gymnasium.utils.env_checker.data_equivalence(_play(view, 3), _play(copy, 3), exact=True)


# ---------------------------------------------------------------------------- RobotNav


@pytest.mark.parametrize(
    ("world", "seed"),
    [({}, 0), ({"scenario": "circle_crossing", "num_humans": 4}, 3)],
)
def test_robot_nav_with_an_orca_robot_is_the_parallel_env_with_orca_everywhere(
    world: dict[str, Any], seed: int
) -> None:
    orca = ORCAPolicy()
    view = gymnasium.make(ROBOT_NAV_ID, **world)
    parallel = crowdnav_pz.parallel_env(**world)
    observation, info = view.reset(seed=seed)
    observations, infos = parallel.reset(seed=seed)
    np.testing.assert_array_equal(observation, observations[ROBOT])
    assert info == infos[ROBOT]
    ended = False
    while not ended:
        observation, reward, terminated, truncated, info = view.step(orca.act(observation))
        live = parallel.agents
        replies = orca.act_batch(np.stack([observations[name] for name in live]))
        observations, rewards, terminations, truncations, infos = parallel.step(
            dict(zip(live, replies, strict=True))
        )
        np.testing.assert_array_equal(observation, observations[ROBOT])
        assert (reward, terminated, truncated) == (
            rewards[ROBOT],
            terminations[ROBOT],
            truncations[ROBOT],
        )
        assert info == infos[ROBOT]
        ended = terminated or truncated
    assert not parallel.agents and info["outcome"] in ("success", "collision", "timeout")


def test_robot_nav_episode_end() -> None:
    env = gymnasium.make(ROBOT_NAV_ID)
    env.reset(seed=0)
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):  # straight up: the human passes in front
        _, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0]))
        steps += 1
    assert terminated and not truncated
    assert info["outcome"] == "success" and reward == 1.0 and steps < 100
    with pytest.raises(ValueError, match="after the episode ended"):
        env.unwrapped.step(np.zeros(2))
    env = gymnasium.make(ROBOT_NAV_ID, max_cycles=4)
    env.reset(seed=0)
    for _ in range(4):
        *_, terminated, truncated, info = env.step(np.zeros(2))
    assert truncated and not terminated and info["outcome"] == "timeout"


def test_robot_nav_humans_go_through_one_batched_call() -> None:
    class Counting(ORCAPolicy):
        calls: list[int] = []  # noqa: RUF012 - a test probe

        def act_batch(self, observations: Any) -> np.ndarray:
            self.calls.append(len(observations))
            return super().act_batch(observations)

    env = RobotNavEnv(scenario="circle_crossing", num_humans=3, humans=Counting())
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(2))
    assert Counting.calls == [3, 3, 3]


def test_robot_nav_humans_by_name_or_object() -> None:
    def humans_velocity(humans: Any) -> np.ndarray:
        env = RobotNavEnv(humans=humans)
        env.reset(seed=0)
        return env.step(np.zeros(2))[0][11:13]

    straight = humans_velocity("linear")
    np.testing.assert_array_equal(straight, humans_velocity(LinearPolicy()))
    assert not np.array_equal(straight, humans_velocity("orca"))


# ---------------------------------------------------------------------------- HumanNav


def test_human_nav_with_a_trained_robot_plays_the_parallel_env(run_dir: Path) -> None:
    view = gymnasium.make(HUMAN_NAV_ID, robot=str(run_dir))
    robot = load_policy(run_dir)
    orca = ORCAPolicy()
    parallel = crowdnav_pz.parallel_env()
    observation, _ = view.reset(seed=0)
    observations, _ = parallel.reset(seed=0)
    ended = False
    while not ended:
        action = orca.act(observation)
        observation, reward, terminated, truncated, info = view.step(action)
        observations, rewards, terminations, truncations, _ = parallel.step(
            {ROBOT: robot.act(observations[ROBOT]), "human_0": action}
        )
        np.testing.assert_array_equal(observation, observations["human_0"])
        assert (reward, terminated, truncated) == (
            rewards["human_0"],
            terminations["human_0"],
            truncations["human_0"],
        )
        ended = terminated or truncated
    assert info["episode_end"] is not None


def test_human_nav_ends_when_the_human_reaches_its_goal() -> None:
    env = gymnasium.make(HUMAN_NAV_ID)
    orca = ORCAPolicy()
    observation, info = env.reset(seed=0)
    assert info["episode_end"] is None
    terminated = truncated = False
    while not (terminated or truncated):
        observation, reward, terminated, truncated, info = env.step(orca.act(observation))
    assert terminated and not truncated
    assert info["episode_end"] == "goal" and info["outcome"] is None and reward == 1.0
    assert env.unwrapped.parallel_env.agents == [ROBOT]  # the robot goes on without the view


def test_human_nav_ends_with_the_robots_episode() -> None:
    env = gymnasium.make(HUMAN_NAV_ID, robot="linear")
    env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):  # the human stands aside; the robot walks to its goal
        *_, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and not truncated
    assert info["episode_end"] == "success" == info["outcome"] and not info["reached_goal"]
    env = gymnasium.make(HUMAN_NAV_ID, max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        *_, terminated, truncated, info = env.step(np.zeros(2))
    assert truncated and not terminated and info["episode_end"] == "timeout"


def test_human_nav_other_humans_and_robot_share_one_orca_call() -> None:
    env = HumanNavEnv(scenario="circle_crossing", num_humans=3, human=1)
    assert env.driver.agents == ("robot_0", "human_0", "human_2")
    policies = env.driver.policies
    assert policies["robot_0"] is policies["human_0"] is policies["human_2"]


# ---------------------------------------------------------------------------- bad input


def test_step_before_reset_is_an_error() -> None:
    for view in (RobotNavEnv(), HumanNavEnv()):
        with pytest.raises(ValueError, match="before reset"):
            view.step(np.zeros(2))


def test_bad_actions_are_named() -> None:
    env = RobotNavEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"'robot_0'.*shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match=r"'robot_0'.*finite"):
        env.step(np.array([np.nan, 0.0]))


@pytest.mark.parametrize("env_id", [ROBOT_NAV_ID, HUMAN_NAV_ID])
def test_unknown_policy_names_are_refused(env_id: str) -> None:
    keyword = "humans" if env_id == ROBOT_NAV_ID else "robot"
    with pytest.raises(ValueError, match=r"'rvo'.*unknown.*'orca', 'linear'"):
        gymnasium.make(env_id, **{keyword: "rvo"})
    with pytest.raises(ValueError, match=r"'sfm'.*unknown"):
        gymnasium.make(env_id, humans="sfm")


def test_a_run_that_does_not_fit_the_world_is_refused(run_dir: Path) -> None:
    world = {"scenario": "circle_crossing", "num_humans": 2}
    with pytest.raises(ValueError, match="does not fit") as caught:
        gymnasium.make(HUMAN_NAV_ID, robot=str(run_dir), **world)
    message = str(caught.value)
    assert str(run_dir) in message and "size 14" in message and "size 19" in message
    with pytest.raises(ValueError, match="does not fit"):
        gymnasium.make(HUMAN_NAV_ID, robot=run_dir, robot_kinematics="unicycle")
    with pytest.raises(ValueError, match="does not fit"):
        gymnasium.make(ROBOT_NAV_ID, humans=run_dir, **world)


@pytest.mark.parametrize("env_class", [RobotNavEnv, HumanNavEnv])
def test_zero_humans_is_refused_by_the_config(env_class: type) -> None:
    with pytest.raises(ValueError, match=r"num_humans=0 must be >= 1"):
        env_class(scenario="circle_crossing", num_humans=0)


@pytest.mark.parametrize("human", [-1, 3, True, 1.0, "0"])
def test_human_index_out_of_range_is_refused(human: Any) -> None:
    with pytest.raises(ValueError, match=r"accepted: an integer in 0 .. 2") as caught:
        HumanNavEnv(scenario="circle_crossing", num_humans=3, human=human)
    assert f"human={human!r}" in str(caught.value)
    with pytest.raises(ValueError, match=r"human=1 .*0 \.\. 0 \(num_humans=1\)"):
        gymnasium.make(HUMAN_NAV_ID, human=1)
    with pytest.raises(ValueError, match=r"human='human_0' is a str, not the acting human's index"):
        gymnasium.make(HUMAN_NAV_ID, human="human_0")


def test_unknown_world_arguments_and_render_modes_are_refused() -> None:
    with pytest.raises(ValueError, match=r"unknown argument.*num_human"):
        RobotNavEnv(num_human=2)
    with pytest.raises(ValueError, match=r"unknown argument\(s\) robot; accepted: config, humans"):
        RobotNavEnv(robot="orca")  # the robot is the one acting here: humans= drives the rest
    with pytest.raises(ValueError, match=r"accepted: config, human, robot, humans"):
        HumanNavEnv(robots="orca")
    with pytest.raises(ValueError, match="render_mode='human'"):
        HumanNavEnv(render_mode="human")
