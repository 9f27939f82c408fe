"""Learners over the vector env: SB3's VecEnv adapter, TorchRL, and the shaping wrappers."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from support import load_example

import crowdnav_pz
from crowdnav_pz import ROBOT_NAV_ID
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.views.vector_envs import RobotNavVectorEnv
from crowdnav_pz.integrations.shaping import ShapedReward, ShapedRewardVector, shaper_factory
from crowdnav_pz.shaping import make_shaper
from crowdnav_pz.shaping.distance import GoalDistanceShaper

torch = pytest.importorskip("torch")
sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from crowdnav_pz.integrations.sb3 import SB3VecEnv  # noqa: E402

WORLD = {"scenario": "circle_crossing", "num_humans": 2}


def _towards_goal(rng: np.random.Generator, observations: np.ndarray) -> np.ndarray:
    to_goal = observations[:, 5:7] - observations[:, 0:2]
    return (0.6 * to_goal + rng.normal(0.0, 0.5, to_goal.shape)).clip(-1, 1).astype(np.float32)


# ---------------------------------------------------------------------------------- SB3
def test_sb3_vecenv_equals_dummy_vec_env_of_single_envs():
    num_envs = 4
    native = SB3VecEnv(RobotNavVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **WORLD))
    dummy = DummyVecEnv([lambda: gymnasium.make(ROBOT_NAV_ID, **WORLD) for _ in range(num_envs)])
    native.seed(5)
    dummy.seed(5)
    got, want = native.reset(), dummy.reset()
    np.testing.assert_array_equal(got, want)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(80):
        actions = _towards_goal(rng, got)
        got, rewards, dones, infos = native.step(actions)
        want, want_rewards, want_dones, want_infos = dummy.step(actions)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(rewards, want_rewards)
        np.testing.assert_array_equal(dones, want_dones)
        for i in np.flatnonzero(dones):
            np.testing.assert_array_equal(
                infos[i]["terminal_observation"], want_infos[i]["terminal_observation"]
            )
            assert infos[i]["TimeLimit.truncated"] == want_infos[i]["TimeLimit.truncated"]
            assert infos[i]["outcome"] == want_infos[i]["outcome"]
            assert infos[i]["is_success"] == (want_infos[i]["outcome"] == "success")
            ends += 1
    assert ends >= num_envs


def test_sb3_vecenv_refuses_next_step_autoreset_and_other_objects():
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(RobotNavVectorEnv(2))
    with pytest.raises(ValueError, match=r"gymnasium\.vector\.VectorEnv"):
        SB3VecEnv(gymnasium.make(ROBOT_NAV_ID))


def _ppo_parameters(seed: int) -> list:
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    envs = RobotNavVectorEnv(8, autoreset_mode=AutoresetMode.SAME_STEP)
    venv = SB3VecEnv(ShapedRewardVector(envs, "distance", gamma=0.99))
    venv.seed(seed)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=seed, device="cpu")
    model.learn(512)
    return [p.detach().clone() for p in model.policy.parameters()]


def test_ppo_trains_on_the_vector_env_and_a_seed_repeats_it():
    first, again, other = _ppo_parameters(1), _ppo_parameters(1), _ppo_parameters(2)
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(first, other, strict=True))


# ---------------------------------------------------------------------------------- TorchRL
def test_torchrl_wraps_the_native_vector_env_with_its_batch_size():
    torchrl_gym = pytest.importorskip("torchrl.envs.libs.gym")
    envs = gymnasium.make_vec(ROBOT_NAV_ID, num_envs=3, autoreset_mode=AutoresetMode.SAME_STEP)
    env = torchrl_gym.GymWrapper(envs)
    assert tuple(env.batch_size) == (3,)
    env.set_seed(0)
    rollout = env.rollout(150, break_when_any_done=False)
    assert rollout.batch_size == torch.Size([3, 150])
    assert rollout["observation"].shape == (3, 150, 14)
    done = rollout["next", "done"][..., 0]
    assert done.sum() >= 3  # every world ended at least once (100-step limit)
    # after a world's final step its next observation is the final one, and it starts over
    world, step = (int(x) for x in done.nonzero()[0])
    start = rollout["observation"][world, step + 1]
    assert torch.equal(start[:2], torch.tensor([0.0, -4.0]))  # the paper's robot start


# ---------------------------------------------------------------------------------- shaping
@pytest.mark.parametrize("method", ["dta", "nrs", "distance"])
def test_single_wrapper_adds_the_shapers_f_and_keeps_the_env_reward(method):
    env = ShapedReward(gymnasium.make(ROBOT_NAV_ID, **WORLD), method, gamma=0.95)
    plain = gymnasium.make(ROBOT_NAV_ID, **WORLD)
    manual = shaper_factory(method, gamma=0.95, num_humans=2)()
    rng = np.random.default_rng(3)
    nonzero = 0
    for episode in range(3):
        observation, _ = env.reset(seed=episode)
        same, _ = plain.reset(seed=episode)
        manual.reset(same)
        done = False
        while not done:
            action = _towards_goal(rng, observation[None])[0]
            observation, reward, terminated, truncated, info = env.step(action)
            nxt, env_reward, _, _, plain_info = plain.step(action)
            done = terminated or truncated
            outcome = plain_info["outcome"] if done else None
            f = manual.step(same, env_reward, nxt, done, outcome=outcome)
            if done:
                manual.end_episode(outcome)
            same = nxt
            assert info["env_reward"] == env_reward
            assert info["shaping"] == f
            assert reward == env_reward + f
            nonzero += f != 0.0
    assert nonzero > 0
    assert env.shaper.summary() == manual.summary()


@pytest.mark.parametrize(
    "mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next", "same"]
)
def test_vector_wrapper_equals_single_wrappers_sharing_one_dta_table_in_world_order(mode):
    num_envs, gamma = 4, 0.97
    options = {"alpha_v": 0.5, "gamma_v": 0.97}  # fast table updates: they show within 2 episodes
    vector = ShapedRewardVector(
        RobotNavVectorEnv(num_envs, autoreset_mode=mode, **WORLD), "dta", gamma=gamma, **options
    )
    singles = [
        ShapedReward(gymnasium.make(ROBOT_NAV_ID, **WORLD), "dta", gamma=gamma, **options)
        for _ in range(num_envs)
    ]
    for single in singles[1:]:
        single.shaper.share_table(singles[0].shaper)
    observations, _ = vector.reset(seed=20)
    single_obs = [single.reset(seed=20 + i)[0] for i, single in enumerate(singles)]
    np.testing.assert_array_equal(observations, np.stack(single_obs))
    rng = np.random.default_rng(4)
    pending = [False] * num_envs
    for _ in range(120):
        actions = _towards_goal(rng, observations)
        observations, rewards, _, _, infos = vector.step(actions)
        for i, single in enumerate(singles):  # the documented order: world index
            if pending[i]:  # NEXT_STEP: this step reset world i
                np.testing.assert_array_equal(observations[i], single.reset()[0])
                assert rewards[i] == 0.0 and infos["shaping"][i] == 0.0
                pending[i] = False
                continue
            _, reward, done_term, done_trunc, info = single.step(actions[i])
            assert rewards[i] == reward
            assert infos["shaping"][i] == info["shaping"]
            if done_term or done_trunc:
                if mode == AutoresetMode.NEXT_STEP:
                    pending[i] = True
                else:
                    np.testing.assert_array_equal(observations[i], single.reset()[0])
    np.testing.assert_array_equal(vector.shapers[0].values, singles[0].shaper.values)
    assert np.any(vector.shapers[0].values != 0.0)  # the shared table learned
    assert all(np.shares_memory(s._values, vector.shapers[0]._values) for s in vector.shapers)


def test_vector_wrapper_over_a_sync_vector_env_equals_it_over_the_native_env():
    from gymnasium.vector import SyncVectorEnv

    sync = gymnasium.make_vec(ROBOT_NAV_ID, num_envs=3, vectorization_mode="sync", max_cycles=6)
    assert isinstance(sync, SyncVectorEnv)
    native = RobotNavVectorEnv(3, max_cycles=6)
    shaped = [ShapedRewardVector(envs, "distance", gamma=1.0) for envs in (sync, native)]
    first = [env.reset(seed=1)[0] for env in shaped]
    np.testing.assert_array_equal(first[0], first[1])
    for _ in range(15):  # two autoresets per world
        actions = np.tile(np.array([[0.0, 1.0]], dtype=np.float32), (3, 1))
        steps = [env.step(actions) for env in shaped]
        np.testing.assert_array_equal(steps[0][0], steps[1][0])
        np.testing.assert_array_equal(steps[0][1], steps[1][1])  # shaped rewards
        np.testing.assert_array_equal(steps[0][4]["shaping"], steps[1][4]["shaping"])


def test_wrappers_refuse_an_unknown_method_by_name():
    with pytest.raises(ValueError, match="accepted: none, dta, nrs, distance"):
        ShapedRewardVector(RobotNavVectorEnv(2), "potential")
    with pytest.raises(ValueError, match="alpha_v"):
        ShapedReward(gymnasium.make(ROBOT_NAV_ID), "dta", alpha_v=2.0)


def test_share_table_needs_a_dta_shaper_of_the_same_size():
    one = make_shaper("dta", gamma=0.9, num_humans=1)
    with pytest.raises(ValueError, match="share_table"):
        one.share_table(make_shaper("nrs", gamma=0.9, num_humans=1))


# ---------------------------------------------------------------------------------- distance
def test_goal_distance_shaping_sums_to_minus_the_start_potential_when_undiscounted():
    shaper = GoalDistanceShaper(gamma=1.0, scale=0.2)
    env = crowdnav_pz.parallel_env()
    orca = ORCAPolicy()
    for robot, outcome in ((orca.act, "success"), (lambda o: np.zeros(2), "timeout")):
        observations, _ = env.reset(seed=0)
        start = observations["robot_0"]
        shaper.reset(start)
        total, last = 0.0, start
        while env.agents:
            actions = {name: orca.act(observations[name]) for name in env.agents}
            actions["robot_0"] = robot(observations["robot_0"])
            observations, rewards, _, _, infos = env.step(actions)
            done = not env.agents
            now = observations["robot_0"]
            total += shaper.step(
                last,
                rewards["robot_0"],
                now,
                done,
                outcome=infos["robot_0"]["outcome"] if done else None,
            )
            last = now
        assert infos["robot_0"]["outcome"] == outcome
        shaper.end_episode(outcome)
        expected = -shaper.potential(start) + (
            shaper.potential(last) if outcome == "timeout" else 0.0
        )
        assert math.isclose(total, expected, abs_tol=1e-9)
    with pytest.raises(ValueError, match="scale"):
        GoalDistanceShaper(gamma=0.9, scale=0.0)


# ---------------------------------------------------------------------------------- all agents
def test_agents_vecenv_slots_are_the_worlds_agents_with_black_death():
    from crowdnav_pz.integrations.sb3 import SB3AgentsVecEnv
    from crowdnav_pz.vector import CrowdNavVectorEnv

    world = {"scenario": "circle_crossing", "num_humans": 3}
    worlds = CrowdNavVectorEnv(3, autoreset_mode=AutoresetMode.SAME_STEP, **world)
    venv = SB3AgentsVecEnv(worlds)
    assert venv.num_envs == 3 * 4
    reference = CrowdNavVectorEnv(3, autoreset_mode=AutoresetMode.SAME_STEP, **world)
    venv.seed(7)
    observations = venv.reset()
    expected, infos = reference.reset(seed=7)
    np.testing.assert_array_equal(observations, expected.reshape(12, -1))
    orca = ORCAPolicy()
    black_seen = ends = 0
    for _ in range(120):
        actions = orca.act_batch(observations)  # ORCA for every slot (zeros give zeros: ignored)
        observations, rewards, dones, slot_infos = venv.step(actions)
        live_before = infos["live"]
        expected, want_rewards, terminated, truncated, infos = reference.step(
            actions.reshape(3, 4, 2)
        )
        over = infos.get("_final_obs", np.zeros(3, bool))
        np.testing.assert_array_equal(dones, np.repeat(over, 4))
        np.testing.assert_array_equal(rewards, want_rewards.reshape(-1).astype(np.float32))
        for w in range(3):
            for a in range(4):
                slot = w * 4 + a
                if not over[w] and not live_before[w, a]:  # finished earlier: black death
                    assert not observations[slot].any() and rewards[slot] == 0.0
                    black_seen += 1
                else:
                    np.testing.assert_array_equal(observations[slot], expected[w, a])
                if over[w]:
                    info = slot_infos[slot]
                    assert info["agent"] == reference.possible_agents[a]
                    assert info["TimeLimit.truncated"] == bool(
                        truncated[w, a] and not terminated[w, a]
                    )
                    if live_before[w, a]:
                        np.testing.assert_array_equal(
                            info["terminal_observation"], infos["final_obs"][w, a]
                        )
                    else:
                        assert not info["terminal_observation"].any()
            ends += bool(over[w])
    assert black_seen > 0 and ends >= 3


def test_agents_vecenv_refuses_next_step_and_a_unicycle_robot():
    from crowdnav_pz.integrations.sb3 import SB3AgentsVecEnv
    from crowdnav_pz.vector import CrowdNavVectorEnv

    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3AgentsVecEnv(CrowdNavVectorEnv(2))
    with pytest.raises(ValueError, match="same action space"):
        SB3AgentsVecEnv(
            CrowdNavVectorEnv(
                2, autoreset_mode=AutoresetMode.SAME_STEP, robot_kinematics="unicycle"
            )
        )


def test_all_agents_example_trains_and_tests_every_agent(capsys):
    example = load_example("ppo_vector_all_agents")
    example.main(["--steps", "1536", "--worlds", "4", "--n-steps", "64", "--batch-size", "256",
                  "--test-episodes", "4", "--num-humans", "2"])  # fmt: skip
    line = capsys.readouterr().out
    assert line.startswith("ppo_vector_all_agents: 1536 steps (4 worlds x 3 agents)")
    assert "humans at their goal" in line


def test_ppo_vector_example_writes_its_files_and_refuses_a_used_out(tmp_path, capsys):
    import json

    example = load_example("ppo_vector")
    out = tmp_path / "run"
    example.main(["--steps", "1024", "--worlds", "4", "--n-steps", "64", "--batch-size", "128",
                  "--test-episodes", "6", "--shaping", "dta", "--out", str(out)])  # fmt: skip
    assert capsys.readouterr().out.startswith("ppo_vector: dta on paper (1 humans), 1024 steps")
    result = json.loads((out / "result.json").read_text())
    assert result["steps"] == 1024 and result["test_episodes"] == 6
    rates = [result[f"test_{name}"] for name in crowdnav_pz.OUTCOMES]
    assert math.isclose(sum(rates), 1.0)
    assert (out / "model.zip").stat().st_size > 0
    assert (out / "curve.csv").read_text().startswith("steps,seconds,episodes,success")
    with pytest.raises(SystemExit):
        example.main(["--steps", "64", "--out", str(out)])
    assert "is not empty" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        example.main(["--shaping", "magic"])
    assert "accepted: none, dta, nrs, distance" in capsys.readouterr().err


def test_a_time_limit_truncation_without_outcome_is_shaped_as_a_timeout():
    """Gymnasium's TimeLimit truncates without the env's outcome: not a terminal state."""
    env = ShapedReward(gymnasium.make(ROBOT_NAV_ID, max_episode_steps=3), "distance", gamma=1.0)
    env.reset(seed=0)
    for _ in range(3):  # standing still: Phi(s') = Phi(s), so F = 0 every step, the last too
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        assert info["shaping"] == 0.0
    assert truncated and not terminated and "outcome" in info and info["outcome"] is None
    sync = gymnasium.make_vec(
        ROBOT_NAV_ID, num_envs=2, vectorization_mode="sync", max_episode_steps=3
    )
    shaped = ShapedRewardVector(sync, "distance", gamma=1.0)
    shaped.reset(seed=0)
    for _ in range(3):
        _, _, _, truncated, infos = shaped.step(np.zeros((2, 2), dtype=np.float32))
        assert not infos["shaping"].any()
    assert truncated.all()


def test_the_vector_wrapper_keeps_its_own_copy_of_the_observations():
    from gymnasium.vector import SyncVectorEnv

    made = [
        SyncVectorEnv([lambda: gymnasium.make(ROBOT_NAV_ID)] * 2, copy=copy)
        for copy in (True, False)
    ]
    shaped = [ShapedRewardVector(envs, "distance", gamma=1.0) for envs in made]
    for env in shaped:
        env.reset(seed=0)
    towards_goal = np.tile(np.array([[0.0, 1.0]], dtype=np.float32), (2, 1))
    got = [env.step(towards_goal)[4]["shaping"] for env in shaped]
    np.testing.assert_array_equal(got[0], got[1])
    assert (got[0] > 0).all()  # one step of progress towards the goal


@pytest.mark.parametrize("method", ["dta", "nrs"])
def test_parallel_wrapper_shapes_each_chosen_agent_with_its_own_shaper(method):
    from crowdnav_pz.agents.training.play import human_outcome, shaper_outcome
    from crowdnav_pz.integrations.shaping import ShapedParallelEnv

    shaped_agents = ("robot_0", "human_1")
    env = ShapedParallelEnv(crowdnav_pz.parallel_env(**WORLD), method, agents=shaped_agents)
    plain = crowdnav_pz.parallel_env(**WORLD)
    factory = shaper_factory(method, gamma=0.99, num_humans=2)
    orca = ORCAPolicy()
    rng = np.random.default_rng(5)
    nonzero, endings = 0, set()
    manual = {agent: factory() for agent in shaped_agents}  # learning over the episodes
    for episode in range(4):
        observations, _ = env.reset(seed=episode)
        same, _ = plain.reset(seed=episode)
        for agent, shaper in manual.items():
            shaper.reset(same[agent])
        while plain.agents:
            actions = {agent: orca.act(observations[agent]) for agent in plain.agents}
            actions["robot_0"] = _towards_goal(rng, observations["robot_0"][None])[0]
            observations, rewards, terminations, truncations, infos = env.step(actions)
            nxt, env_rewards, _, _, plain_infos = plain.step(actions)
            for agent in env_rewards:
                if agent not in manual:
                    assert rewards[agent] == env_rewards[agent] and "shaping" not in infos[agent]
                    continue
                done = terminations[agent] or truncations[agent]
                if agent == "robot_0":
                    told = plain_infos[agent]["outcome"]
                else:
                    ending = human_outcome(plain_infos[agent], plain_infos["robot_0"], agent)
                    told = None if ending is None else shaper_outcome(ending)
                outcome = told if done else None
                if done and outcome is None:
                    outcome = "timeout" if truncations[agent] else "collision"
                f = manual[agent].step(same[agent], env_rewards[agent], nxt[agent], done,
                                       outcome=outcome)  # fmt: skip
                if done:
                    manual[agent].end_episode(outcome)
                    endings.add((agent, outcome))
                assert infos[agent]["env_reward"] == env_rewards[agent]
                assert infos[agent]["shaping"] == f and rewards[agent] == env_rewards[agent] + f
                nonzero += f != 0.0
            same = nxt
        for agent in shaped_agents:
            assert env.shapers[agent].summary() == manual[agent].summary()
    assert nonzero > 0 and ("human_1", "success") in endings


def test_parallel_wrapper_refuses_unknown_agents_and_methods():
    from crowdnav_pz.integrations.shaping import ShapedParallelEnv

    with pytest.raises(ValueError, match="human_7"):
        ShapedParallelEnv(crowdnav_pz.parallel_env(**WORLD), "dta", agents=("human_7",))
    with pytest.raises(ValueError, match="accepted"):
        ShapedParallelEnv(crowdnav_pz.parallel_env(**WORLD), "sarsa")
