"""The env with the learners people use: SB3, SuperSuit and TorchRL, through the examples.

Each consumer runs the way ``examples/`` shows it (the tests import the examples and run them
with tiny budgets): SB3's PPO on the Gymnasium view ``crowdnav_pz/RobotNav-v0``, one PPO policy
shared by every agent through SuperSuit, a TorchRL rollout of the parallel env, and the plain
PettingZoo loop. Needs the ``ecosystem`` extra (part of ``dev``); skipped without it.
"""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from support import load_example

import crowdnav_pz
from crowdnav_pz.agents.policies.orca import ORCAPolicy

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")
pytest.importorskip("torchrl")

from stable_baselines3.common.env_checker import check_env  # noqa: E402


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Small networks: one thread is fastest (several fight over a busy machine's cores)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def parameters(model) -> dict[str, torch.Tensor]:
    return {name: value.detach().clone() for name, value in model.policy.state_dict().items()}


# ---------------------------------------------------------------- plain PettingZoo loop
def test_pettingzoo_loop_example_plays_episodes(capsys):
    loop = load_example("pettingzoo_loop")
    episodes = loop.main(["--episodes", "2", "--scenario", "circle_crossing", "--num-humans", "3"])
    assert len(episodes) == 2
    for episode in episodes:
        assert episode.outcome in crowdnav_pz.OUTCOMES
        assert 1 <= episode.steps <= 100
        assert math.isfinite(episode.robot_return)
    assert capsys.readouterr().out.splitlines()[-1].startswith("pettingzoo_loop: 2 episodes:")


# ---------------------------------------------------------------- SB3 on the Gymnasium view
def test_robot_view_passes_sb3_env_checker():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's advice counts as a failure too
        check_env(gymnasium.make("crowdnav_pz/RobotNav-v0"))


def test_sb3_ppo_learns_on_robot_view():
    example = load_example("sb3_ppo_robot")
    args = example.RobotPPOArgs(steps=2048, n_steps=512, episodes=1)
    model = example.make_model(args)
    before = parameters(model)
    model.learn(total_timesteps=args.steps)
    assert model.num_timesteps == 2048
    after = parameters(model)
    assert any(not torch.equal(before[name], after[name]) for name in before)

    env = gymnasium.make(example.ENV_ID)
    observation, _ = env.reset(seed=3)
    actions, _ = model.predict(np.stack([observation, env.observation_space.sample()]))
    assert actions.shape == (2, 2)
    assert all(env.action_space.contains(action) for action in actions)

    outcomes, mean_return = example.evaluate(model, episodes=1, seed=0, num_humans=1)
    assert sum(outcomes.values()) == 1
    assert set(outcomes) <= set(crowdnav_pz.OUTCOMES)
    assert math.isfinite(mean_return)


def test_sb3_ppo_on_robot_view_is_deterministic_for_a_seed():
    example = load_example("sb3_ppo_robot")
    args = example.RobotPPOArgs(steps=128, n_steps=64, num_humans=2)  # random starts
    first = parameters(example.make_model(args).learn(total_timesteps=args.steps))
    second = parameters(example.make_model(args).learn(total_timesteps=args.steps))
    assert first.keys() == second.keys()
    assert all(torch.equal(first[name], second[name]) for name in first)


def test_sb3_example_main_prints_its_result(capsys):
    example = load_example("sb3_ppo_robot")
    result = example.main(["--steps", "64", "--n-steps", "64", "--episodes", "1"])
    assert result.steps == 64
    assert sum(result.outcomes.values()) == 1
    assert capsys.readouterr().out.startswith("sb3_ppo_robot: 64 steps; 1 greedy episodes:")


# ---------------------------------------------------------------- SuperSuit: one shared policy
@pytest.mark.parametrize("kwargs", [{}, {"scenario": "circle_crossing", "num_humans": 4}])
def test_every_agent_has_the_same_spaces(kwargs):
    """What ``pettingzoo_env_to_vec_env_v1`` needs: one observation and one action space."""
    env = crowdnav_pz.parallel_env(**kwargs)
    robot = crowdnav_pz.ROBOT
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(robot)
        assert env.action_space(agent) is env.action_space(robot)


def test_black_death_keeps_a_finished_human_until_the_robot_ends():
    """A human at its goal becomes a zero slot (reward 0, not done) until the episode ends."""
    import supersuit

    example = load_example("supersuit_shared_policy")
    vec_env = supersuit.pettingzoo_env_to_vec_env_v1(example.BlackDeath(crowdnav_pz.parallel_env()))
    observations, _ = vec_env.reset(seed=0)
    first_observations = observations.copy()
    orca = ORCAPolicy()
    parked_at = None
    for step in range(1, 101):  # the robot stands still: a timeout after 100 steps
        human_action = orca.act(observations[1]) if parked_at is None else np.ones(2)
        actions = np.stack([np.zeros(2, np.float32), human_action]).astype(np.float32)
        observations, rewards, terminations, truncations, _ = vec_env.step(actions)
        done = terminations | truncations
        if step < 100:
            assert not done.any()
        if parked_at is None and rewards[1] == 1.0:  # the goal term: the human is there
            parked_at = step
        elif parked_at is not None and step < 100:
            assert not observations[1].any() and rewards[1] == 0.0
    assert parked_at is not None and parked_at < 100
    assert done.all()  # the timeout ends the episode for both slots ...
    assert truncations[0] and not terminations[0]  # ... the robot's as the env says
    assert terminations[1]  # the human's, finished earlier, as terminated
    np.testing.assert_array_equal(observations, first_observations)  # and it reset


def test_supersuit_feeds_sb3_ppo_with_every_agent(capsys):
    example = load_example("supersuit_shared_policy")
    args = example.SharedPolicyArgs(steps=256, n_steps=64, num_humans=2)
    model = example.train(args)
    assert model.num_timesteps >= 256  # whole rollouts: 64 steps x 3 slots each
    assert model.get_env().num_envs == 3  # robot_0, human_0, human_1: one slot each
    outcome, steps, returns = example.play(model, seed=0, num_humans=2)
    assert outcome in crowdnav_pz.OUTCOMES and 1 <= steps <= 100
    assert returns.keys() == {"robot_0", "human_0", "human_1"}
    assert all(math.isfinite(value) for value in returns.values())

    first, again = parameters(model), parameters(example.train(args))  # the same seed ...
    assert all(torch.equal(first[name], again[name]) for name in first)  # ... the same policy

    result = example.main(["--steps", "128", "--n-steps", "64"])
    assert result.steps == 128 and result.num_agents == 2
    assert capsys.readouterr().out.startswith("supersuit_shared_policy: 128 steps over 2 agent")


# ---------------------------------------------------------------- TorchRL
def test_torchrl_rollout_shapes_and_rewards():
    example = load_example("torchrl_rollout")
    env = example.make_env(seed=0, scenario="circle_crossing", num_humans=2)
    assert env.group_map == {"robot": ["robot_0"], "human": ["human_0", "human_1"]}
    rollout = env.rollout(120, break_when_any_done=False)
    assert rollout.batch_size == torch.Size([120])
    size = 9 + 5 * 2
    for group, count in (("robot", 1), ("human", 2)):
        assert rollout[group, "observation"].shape == (120, count, size)
        assert rollout[group, "action"].shape == (120, count, 2)
        assert rollout[group, "mask"].shape == (120, count)
        reward = rollout["next", group, "reward"]
        assert reward.shape == (120, count, 1) and torch.isfinite(reward).all()
        for key in ("done", "terminated", "truncated"):
            assert rollout["next", group, key].shape == (120, count, 1)
        info = rollout["next", group, "info"]
        assert set(info.keys()) >= {"outcome", "d_min", "reward_goal", "reward_discomfort"}
    assert rollout["next", "done"].shape == (120, 1)
    assert rollout["next", "done"].any()  # 120 steps hold at least one episode end
    ended = rollout["next", "done"].squeeze(-1)
    outcome = rollout["next", "robot", "info", "outcome"].squeeze(-1)
    assert (outcome[ended] >= 0).all() and (outcome[~ended] == -1).all()


def test_torchrl_masks_a_human_at_goal_and_the_episode_goes_on(capsys):
    example = load_example("torchrl_rollout")
    rollout = example.main(["--steps", "110", "--humans", "orca"])
    mask = rollout["human", "mask"].squeeze(-1)
    episode_end = int(rollout["next", "done"].squeeze(-1).nonzero()[0])
    absent = (~mask[: episode_end + 1]).nonzero().squeeze(-1)
    assert len(absent) > 0, "the ORCA human reaches its goal before the robot's episode ends"
    parked = int(absent[0]) - 1  # the step on which the human arrived
    assert rollout["next", "human", "terminated"][parked].all()
    assert not rollout["next", "done"][parked].any()  # ... and the episode went on
    assert rollout["next", "human", "reward"][parked].item() == 1.0
    assert not mask[parked + 1 : episode_end + 1].any()  # absent until the episode ends
    assert mask[episode_end + 1 :].all()  # and back after the reset
    assert capsys.readouterr().out.startswith("torchrl_rollout: 110 steps, groups robot=1")
