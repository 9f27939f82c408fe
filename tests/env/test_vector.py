"""The native vector env: world i equals the single env seeded s + i, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import crowdnav_pz
from crowdnav_pz import OUTCOMES
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.vector import CrowdNavVectorEnv, check_autoreset_mode, world_seeds

WORLDS = [
    {},
    {"robot_kinematics": "unicycle"},
    {"scenario": "circle_crossing", "num_humans": 3, "reward": "crowdnav"},
    {
        "scenario": "square_crossing",
        "num_humans": 2,
        "reward": "scr",
        "robot_kinematics": "unicycle",
    },
    {"scenario": "circle_crossing", "num_humans": 5, "max_cycles": 12},
]


_ORCA = ORCAPolicy()


def _actions(
    rng: np.random.Generator, state: np.ndarray, observations: np.ndarray, unicycle: bool
) -> np.ndarray:
    """ORCA humans (so that they park before the episode ends), now and then a wild
    (huge) action, and a noisy, slow robot towards its goal: ``(N, A, 2)``."""
    to_goal = state[..., 5:7] - state[..., 0:2]
    actions = np.empty(to_goal.shape)
    actions[:, 1:] = _ORCA.act_batch(
        observations[:, 1:].reshape(-1, observations.shape[-1])
    ).reshape(actions[:, 1:].shape)
    actions[:, 0] = 0.4 * to_goal[:, 0] + rng.normal(0.0, 0.6, to_goal[:, 0].shape)
    wild = rng.random(actions.shape[:2]) < 0.03
    actions[wild] *= 1e7
    if unicycle:
        heading = np.arctan2(to_goal[:, 0, 1], to_goal[:, 0, 0]) - state[:, 0, 8]
        actions[:, 0, 0] = rng.uniform(0.1, 1.5, len(actions))
        actions[:, 0, 1] = (
            np.mod(heading + np.pi, 2 * np.pi) - np.pi + rng.normal(0, 0.3, len(actions))
        )
    return actions


def _same_info(vector_infos: dict, i: int, agent: int, name: str, info: dict, env) -> None:
    assert vector_infos["d_min"][i, agent] == info["d_min"]
    assert vector_infos["reached_goal"][i, agent] == info["reached_goal"]
    names = tuple(
        env.possible_agents[j] for j in np.flatnonzero(vector_infos["collisions"][i, agent])
    )
    assert names == info["collisions"]
    for term, value in info["reward_terms"].items():
        got = vector_infos[f"reward_{term}"][i, agent]
        assert got == value and np.signbit(got) == np.signbit(value), (term, got, value)
    expected = -1 if info["outcome"] is None else OUTCOMES.index(info["outcome"])
    assert vector_infos["outcome"][i] == expected


@pytest.mark.parametrize(
    "world", WORLDS, ids=lambda w: ",".join(f"{k}={v}" for k, v in w.items()) or "paper"
)
@pytest.mark.parametrize(
    "mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next", "same"]
)
def test_world_i_is_the_single_env_seeded_s_plus_i_across_autoresets(world, mode):
    num_envs, seed, steps = 6, 11, 60
    vector = CrowdNavVectorEnv(num_envs, autoreset_mode=mode, **world)
    singles = [crowdnav_pz.parallel_env(**world) for _ in range(num_envs)]
    observations, infos = vector.reset(seed=seed)
    assert observations.dtype == np.float32
    assert observations.shape == (
        num_envs,
        vector.num_agents,
        vector.single_observation_space.shape[0],
    )
    needs_reset = [False] * num_envs
    for i, env in enumerate(singles):
        first, first_infos = env.reset(seed=seed + i)
        for k, name in enumerate(env.possible_agents):
            np.testing.assert_array_equal(observations[i, k], first[name])
            assert infos["d_min"][i, k] == first_infos[name]["d_min"]
    rng = np.random.default_rng(0)
    unicycle = world.get("robot_kinematics") == "unicycle"
    ends = parked = 0
    for _ in range(steps):
        actions = _actions(rng, vector.world_state, observations, unicycle)
        live_before = infos["live"].copy()
        observations, rewards, terminations, truncations, infos = vector.step(actions)
        for i, env in enumerate(singles):
            if needs_reset[i]:  # NEXT_STEP: this call reset world i
                assert infos["autoreset"][i] and not infos["acted"][i].any()
                first, _ = env.reset()
                for k, name in enumerate(env.possible_agents):
                    np.testing.assert_array_equal(observations[i, k], first[name])
                assert (
                    not rewards[i].any() and not terminations[i].any() and not truncations[i].any()
                )
                needs_reset[i] = False
                continue
            live = env.agents[:]
            assert [bool(x) for x in live_before[i]] == [n in live for n in env.possible_agents]
            got = env.step({name: actions[i, env.possible_agents.index(name)] for name in live})
            single_obs, single_rewards, single_terms, single_truncs, single_infos = got
            over = not env.agents
            final = (
                infos["final_obs"][i]
                if mode == AutoresetMode.SAME_STEP and over
                else observations[i]
            )
            step_infos = infos["final_info"] if mode == AutoresetMode.SAME_STEP and over else infos
            for k, name in enumerate(env.possible_agents):
                if name not in live:
                    assert not step_infos["acted"][i, k] and rewards[i, k] == 0.0
                    assert not terminations[i, k] and not truncations[i, k]
                    continue
                assert step_infos["acted"][i, k]
                np.testing.assert_array_equal(final[k], single_obs[name])
                assert rewards[i, k] == single_rewards[name]
                assert terminations[i, k] == single_terms[name]
                assert truncations[i, k] == single_truncs[name]
                parked += bool(single_terms[name] and not over)
                step_infos = (
                    infos["final_info"] if mode == AutoresetMode.SAME_STEP and over else infos
                )
                _same_info(step_infos, i, k, name, single_infos[name], env)
            if over:
                ends += 1
                if mode == AutoresetMode.NEXT_STEP:
                    needs_reset[i] = True
                    assert not infos["live"][i].any()
                else:
                    assert infos["_final_obs"][i]
                    first, _ = env.reset()
                    for k, name in enumerate(env.possible_agents):
                        np.testing.assert_array_equal(observations[i, k], first[name])
                    assert infos["live"][i].all()
    assert ends >= num_envs  # the test crossed autoresets
    if vector.num_agents > 2 and "max_cycles" not in world:
        assert parked > 0  # and humans that finished before the episode's end


def test_a_reset_after_an_end_cancels_the_pending_autoreset():
    vector = CrowdNavVectorEnv(2, max_cycles=2)
    vector.reset(seed=0)
    vector.step(np.zeros((2, 2, 2)))
    _, _, _, truncations, _ = vector.step(np.zeros((2, 2, 2)))
    assert truncations.all()
    vector.reset(seed=0)
    _, _, _, _, infos = vector.step(np.ones((2, 2, 2)) * 0.5)
    assert not infos["autoreset"].any() and infos["acted"].all()
    np.testing.assert_array_equal(vector.episode_steps, [1, 1])


def test_actions_of_finished_agents_and_reset_worlds_are_ignored_even_nan():
    vector = CrowdNavVectorEnv(2, max_cycles=1)
    vector.reset(seed=0)
    _, _, _, truncations, infos = vector.step(np.zeros((2, 2, 2)))
    assert truncations.all() and not infos["live"].any()
    _, rewards, *_, infos = vector.step(np.full((2, 2, 2), np.nan))
    assert infos["autoreset"].all() and not rewards.any()


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (np.zeros((3, 2, 2)), r"shape \(3, 2, 2\); expected \(2, 2, 2\)"),
        (np.zeros((2, 2)), r"expected \(2, 2, 2\)"),
        (np.array([[["a", "b"]] * 2] * 2), "real array"),
        (np.full((2, 2, 2), 1 + 1j), "real array"),
    ],
)
def test_bad_actions_name_the_expected_shape(actions, message):
    vector = CrowdNavVectorEnv(2)
    vector.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        vector.step(actions)


def test_a_non_finite_action_names_world_and_agent_and_changes_nothing():
    vector = CrowdNavVectorEnv(3)
    vector.reset(seed=0)
    before = vector.world_state
    actions = np.zeros((3, 2, 2))
    actions[2, 1, 0] = np.inf
    with pytest.raises(ValueError, match=r"'human_0' in world 2"):
        vector.step(actions)
    np.testing.assert_array_equal(vector.world_state, before)
    assert not vector.episode_steps.any()


def test_step_before_reset_and_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="before reset"):
        CrowdNavVectorEnv(1).step(np.zeros((1, 2, 2)))
    with pytest.raises(ValueError, match="num_envs"):
        CrowdNavVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        CrowdNavVectorEnv(1, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="autoreset_mode"):
        check_autoreset_mode(AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="num_humans"):
        CrowdNavVectorEnv(1, num_humans=0)
    with pytest.raises(ValueError, match="options"):
        CrowdNavVectorEnv(1).reset(options={"starts": None})


def test_seeds_follow_gymnasium_and_a_list_seeds_each_world():
    assert world_seeds(5, 3) == [5, 6, 7]
    assert world_seeds([1, None, 3], 3) == [1, None, 3]
    assert world_seeds(None, 2) == [None, None]
    for bad, message in (
        ((1, 2), "one per world"),
        (-1, ">= 0"),
        ("7", "integer"),
        ([1.5, 2, 3], "integers"),
    ):
        with pytest.raises(ValueError, match=message):
            world_seeds(bad, 3)
    a = CrowdNavVectorEnv(3, scenario="circle_crossing", num_humans=2)
    b = CrowdNavVectorEnv(3, scenario="circle_crossing", num_humans=2)
    np.testing.assert_array_equal(a.reset(seed=[9, 10, 11])[0], b.reset(seed=9)[0])
    first = a.reset(seed=4)[0]
    assert not np.array_equal(first[0], first[1])  # different worlds
    np.testing.assert_array_equal(first, b.reset(seed=4)[0])
