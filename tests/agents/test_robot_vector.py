"""gymnasium.make_vec("crowdnav_pz/RobotNav-v0"): the native vector env against SyncVectorEnv."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

import crowdnav_pz
from crowdnav_pz import ROBOT_NAV_ID
from crowdnav_pz.agents.views.vector_envs import RobotNavVectorEnv

WORLDS = [
    {},
    {"scenario": "circle_crossing", "num_humans": 5},
    {
        "scenario": "square_crossing",
        "num_humans": 2,
        "reward": "scr",
        "robot_kinematics": "unicycle",
    },
]


def _robot_actions(
    rng: np.random.Generator, observations: np.ndarray, unicycle: bool
) -> np.ndarray:
    to_goal = observations[:, 5:7] - observations[:, 0:2]
    actions = 0.5 * to_goal + rng.normal(0.0, 0.5, to_goal.shape)
    if unicycle:
        turn = np.arctan2(to_goal[:, 1], to_goal[:, 0]) - observations[:, 8]
        actions[:, 0] = rng.uniform(0.3, 1.2, len(actions))
        actions[:, 1] = np.mod(turn + np.pi, 2 * np.pi) - np.pi
    return actions.astype(np.float32)


@pytest.mark.parametrize("world", WORLDS, ids=["paper", "circle5", "square2-unicycle-scr"])
@pytest.mark.parametrize(
    "mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next", "same"]
)
def test_native_vector_env_equals_sync_vector_env_of_single_envs(world, mode):
    num_envs, seed = 4, 3
    native = gymnasium.make_vec(
        ROBOT_NAV_ID,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=mode,
        **world,
    )
    sync = gymnasium.make_vec(
        ROBOT_NAV_ID,
        num_envs=num_envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        **world,
    )
    assert isinstance(native, RobotNavVectorEnv) and isinstance(sync, SyncVectorEnv)
    assert native.metadata["autoreset_mode"] == mode
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    assert native.observation_space == sync.observation_space
    assert native.action_space == batch_space(native.single_action_space, num_envs)
    got, _ = native.reset(seed=seed)
    want, _ = sync.reset(seed=seed)
    np.testing.assert_array_equal(got, want)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(70):
        actions = _robot_actions(rng, got, world.get("robot_kinematics") == "unicycle")
        got, rewards, terminated, truncated, infos = native.step(actions)
        want, want_rewards, want_terminated, want_truncated, want_infos = sync.step(actions)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(rewards, want_rewards)
        np.testing.assert_array_equal(terminated, want_terminated)
        np.testing.assert_array_equal(truncated, want_truncated)
        stepped = (
            ~infos["autoreset"] if mode == AutoresetMode.NEXT_STEP else np.ones(num_envs, bool)
        )
        np.testing.assert_array_equal(infos["d_min"][stepped], want_infos["d_min"][stepped])
        if mode == AutoresetMode.SAME_STEP and (terminated | truncated).any():
            over = terminated | truncated
            np.testing.assert_array_equal(infos["_final_obs"], want_infos["_final_obs"])
            for i in np.flatnonzero(over):
                np.testing.assert_array_equal(infos["final_obs"][i], want_infos["final_obs"][i])
                final, want_final = infos["final_info"], want_infos["final_info"]
                assert final["d_min"][i] == want_final["d_min"][i]
                assert final["outcome"][i] == crowdnav_pz.OUTCOMES.index(want_final["outcome"][i])
        ends += int((terminated | truncated).sum())
    assert ends >= num_envs


def test_make_vec_builds_the_native_env_by_default_with_world_keywords():
    envs = gymnasium.make_vec(ROBOT_NAV_ID, num_envs=3, num_humans=4, scenario="circle_crossing")
    assert isinstance(envs, RobotNavVectorEnv)
    assert envs.world.num_humans == 4
    observations, infos = envs.reset(seed=0)
    assert observations.shape == (3, 9 + 5 * 4) and observations.dtype == np.float32
    assert envs.observation_space.contains(observations)
    _, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    assert rewards.shape == terminated.shape == truncated.shape == (3,)
    assert rewards.dtype == np.float64 and terminated.dtype == bool
    assert set(infos) >= {
        "outcome",
        "d_min",
        "reached_goal",
        "reward_goal",
        "autoreset",
        "episode_steps",
    }


def test_vector_env_refuses_bad_arguments_by_name():
    with pytest.raises(ValueError, match="render_mode"):
        RobotNavVectorEnv(2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="'nobody' for 'human_0' is unknown"):
        RobotNavVectorEnv(2, humans="nobody")
    envs = RobotNavVectorEnv(2)
    with pytest.raises(ValueError, match="before reset"):
        envs.step(np.zeros((2, 2)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected real numbers of shape \(2, 2\)"):
        envs.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"'robot_0' in world 1"):
        envs.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))


def test_linear_humans_are_batched_too():
    native = RobotNavVectorEnv(3, humans="linear", num_humans=2, scenario="circle_crossing")
    single = [
        gymnasium.make(ROBOT_NAV_ID, humans="linear", num_humans=2, scenario="circle_crossing")
        for _ in range(3)
    ]
    got, _ = native.reset(seed=8)
    for i, env in enumerate(single):
        np.testing.assert_array_equal(got[i], env.reset(seed=8 + i)[0])
    for _ in range(10):
        actions = np.full((3, 2), 0.3, dtype=np.float32)
        got, rewards, *_ = native.step(actions)
        for i, env in enumerate(single):
            observation, reward, terminated, truncated, _ = env.step(actions[i])
            np.testing.assert_array_equal(got[i], observation)
            assert rewards[i] == reward
            assert not (terminated or truncated)
    assert crowdnav_pz.VECTOR_ENTRY_POINTS[ROBOT_NAV_ID].endswith(":RobotNavVectorEnv")


def test_a_seed_list_with_none_keeps_that_worlds_generator_going_as_sync_does():
    world = {"num_humans": 2, "scenario": "circle_crossing"}
    native = gymnasium.make_vec(ROBOT_NAV_ID, num_envs=2, **world)
    sync = gymnasium.make_vec(ROBOT_NAV_ID, num_envs=2, vectorization_mode="sync", **world)
    np.testing.assert_array_equal(native.reset(seed=0)[0], sync.reset(seed=0)[0])
    np.testing.assert_array_equal(native.reset(seed=[None, 7])[0], sync.reset(seed=[None, 7])[0])
    np.testing.assert_array_equal(native.reset()[0], sync.reset()[0])


def test_same_step_final_info_is_the_steps_infos_with_their_own_masks():
    envs = RobotNavVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, max_cycles=1)
    envs.reset(seed=0)
    _, _, _, truncated, infos = envs.step(np.zeros((2, 2)))
    assert truncated.all()
    worlds = envs.worlds
    assert infos["_final_obs"] is not infos["_final_info"]
    final = infos["final_info"]
    assert "final_obs" not in final and final["outcome"].tolist() == [2, 2]  # timeout
    assert worlds.autoreset_mode == AutoresetMode.SAME_STEP
