"""CADRL: rotation, action set, batched lookahead vs the env, the fused learner vs autograd."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from crowdnav_pz import CrowdNavConfig, RewardConfig, parallel_env
from crowdnav_pz.agents.policies.cadrl import (
    CADRLPolicy,
    ValueNetwork,
    action_speeds,
    action_velocities,
    evaluate,
    joint_states,
    rotate,
    rotated_state,
)
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.learner import Learner
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.agents.training.sgd import ValueLearner
from crowdnav_pz.geometry import as_complex
from crowdnav_pz.observation import build_observations
from crowdnav_pz.transition import step_outcome


def _joint(robot_xy, velocity, goal, human_xy, human_velocity, theta=0.0):
    return np.array([*robot_xy, *velocity, 0.3, *goal, 1.0, theta, *human_xy, *human_velocity, 0.3])


@pytest.mark.parametrize(
    ("goal", "velocity", "human", "human_velocity", "expected_v", "expected_h", "expected_hv"),
    [
        # goal along +y: the frame turns by +90 degrees; +y becomes +x
        ((0, 4), (0, 1), (1, 0), (0, -1), (1, 0), (0, -1), (-1, 0)),
        # goal along +x: nothing turns
        ((4, 0), (0.5, 0.2), (1, 2), (0.3, 0), (0.5, 0.2), (1, 2), (0.3, 0)),
        # goal behind (-x): everything flips
        ((-4, 0), (1, 0), (0, 1), (0, 1), (-1, 0), (0, -1), (0, -1)),
    ],
)
def test_rotation_hand_computed(
    goal, velocity, human, human_velocity, expected_v, expected_h, expected_hv
):
    rotated = rotate(_joint((0, 0), velocity, goal, human, human_velocity))
    dg, v_pref, theta, radius, vx, vy, px1, py1, vx1, vy1, radius1, da, radius_sum = rotated
    assert (
        dg == pytest.approx(4.0) and v_pref == 1.0 and theta == 0.0 and radius == pytest.approx(0.3)
    )
    np.testing.assert_allclose([vx, vy], expected_v, atol=1e-6)
    np.testing.assert_allclose([px1, py1], expected_h, atol=1e-6)
    np.testing.assert_allclose([vx1, vy1], expected_hv, atol=1e-6)
    assert da == pytest.approx(math.hypot(*human)) and radius1 == pytest.approx(0.3)
    assert radius_sum == pytest.approx(0.6)


def test_rotation_keeps_unicycle_heading_relative_to_the_goal():
    rotated = rotate(_joint((0, 0), (0, 0), (0, 4), (1, 1), (0, 0), theta=0.0), unicycle=True)
    assert rotated[2] == pytest.approx(-math.pi / 2)


def test_rotation_is_batched_and_translation_invariant():
    rng = np.random.default_rng(0)
    joints = rng.uniform(-3, 3, (50, 14))
    joints[:, [4, 13]] = 0.3
    joints[:, 7] = 1.0
    shifted = joints.copy()
    shifted[:, [0, 5, 9]] += 7.0
    shifted[:, [1, 6, 10]] -= 2.0
    np.testing.assert_allclose(rotate(joints), rotate(shifted), atol=1e-5)
    np.testing.assert_allclose(rotate(joints)[7], rotate(joints[7]), atol=0)


def test_action_set_81_unique_velocities_with_exponential_speeds():
    velocities = action_velocities(1.0)
    assert velocities.shape == (81, 2)
    assert len({tuple(np.round(v, 12)) for v in velocities}) == 81
    speeds = np.hypot(velocities[:, 0], velocities[:, 1])
    expected = [(math.exp((i + 1) / 5) - 1) / (math.e - 1) for i in range(5)]
    np.testing.assert_allclose(action_speeds(1.0), expected)
    np.testing.assert_allclose(np.unique(np.round(speeds, 12)), [0.0, *expected])
    assert speeds.max() == pytest.approx(1.0)
    constrained = action_velocities(1.0, constrained=True, heading=math.pi / 2)
    angles = np.arctan2(constrained[1:, 1], constrained[1:, 0])
    assert np.all(np.abs(angles - math.pi / 2) <= math.pi / 6 + 1e-12)


def _random_network(seed=0):
    return ValueNetwork(torch.Generator().manual_seed(seed))


@pytest.mark.parametrize(
    ("num_humans", "human_model"), [(1, "constant_velocity"), (3, "constant_velocity"), (3, "orca")]
)
def test_batched_lookahead_equals_a_loop_over_actions_with_the_envs_step(num_humans, human_model):
    scenario = "paper" if num_humans == 1 else "circle_crossing"
    env = parallel_env(scenario=scenario, num_humans=num_humans)
    observations, _ = env.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(4):  # move a little so that velocities are not zero
        actions = {agent: rng.uniform(-1, 1, 2) for agent in env.agents}
        observations, *_ = env.step(actions)
    state = env.world_state
    observation = observations["robot_0"]
    policy = CADRLPolicy(network=_random_network(), human_model=human_model)
    velocities, scores = policy.scores(observation, world_state=state)
    discount = policy.step_discount(1.0)
    if human_model == "orca":  # the humans' actual ORCA replies to the current state
        human_velocities = ORCAPolicy().act_batch(
            np.stack([observations[f"human_{i}"] for i in range(num_humans)])
        )
    else:  # constant velocity: the humans keep their velocity
        human_velocities = state[1:, 2:4]
    for k in range(81):
        env.reset(options={"starts": state[:, 0:2], "goals": state[:, 5:7]})
        env._state[:] = state  # the same world, velocities and headings included
        actions = {"robot_0": velocities[k]}
        actions |= {f"human_{i}": human_velocities[i] for i in range(num_humans)}
        next_observations, rewards, terminations, *_ = env.step(actions)
        if terminations["robot_0"]:
            expected = rewards["robot_0"]
        else:
            value = evaluate(policy.network, rotate(joint_states(next_observations["robot_0"])))
            expected = rewards["robot_0"] + discount * value.min()
        assert scores[k] == pytest.approx(expected, abs=2e-5), k


@pytest.mark.parametrize("v_pref", [0.5, 2.0])
def test_lookahead_discounts_a_step_by_the_distance_it_covers_at_v_pref(v_pref):
    """CADRL's discount is per metre travelled at ``v_pref``: one step of ``dt`` s at
    ``v_pref`` m/s is worth ``gamma^(dt v_pref)``; a robot twice as fast covers twice the
    distance per step, so its step discount is the square."""
    env = parallel_env(robot_v_pref=v_pref, human_v_pref=1.0)
    observations, _ = env.reset(seed=5)
    observation = observations["robot_0"]
    assert observation[7] == v_pref
    policy = CADRLPolicy(network=_random_network(3), human_model="constant_velocity")
    velocities, scores = policy.scores(observation, world_state=env.world_state)
    step_discount = 0.9 ** (0.25 * v_pref)  # gamma = 0.9 per metre, dt = 0.25 s
    assert policy.step_discount(v_pref) == pytest.approx(step_discount, rel=1e-12)
    state = env.world_state
    compared = 0
    for k in range(0, 81, 4):
        env.reset(options={"starts": state[:, 0:2], "goals": state[:, 5:7]})
        env._state[:] = state
        next_observations, rewards, terminations, *_ = env.step(
            {"robot_0": velocities[k], "human_0": state[1, 2:4]}
        )
        if terminations["robot_0"]:
            continue
        value = evaluate(policy.network, rotate(joint_states(next_observations["robot_0"])))
        expected = rewards["robot_0"] + step_discount * value.min()
        assert scores[k] == pytest.approx(expected, abs=2e-5), k
        compared += 1
    assert compared > 10


def test_value_targets_discount_by_the_distance_each_agent_covers_at_its_v_pref():
    """A reward ``k`` steps ahead is worth ``gamma^(k dt v_pref)`` now, with each agent's own
    ``v_pref``: a robot at 2 m/s and a learned human at 0.5 m/s, one demonstration ending in
    the goal reward of 1 after three quiet steps."""
    env = parallel_env(robot_v_pref=2.0, human_v_pref=0.5)
    observations, _ = env.reset(seed=0)
    config = TrainConfig(world=CrowdNavConfig(robot_v_pref=2.0, human_v_pref=0.5))
    rewards = np.array([0.0, 0.0, 0.0, 1.0])
    steps_ahead = np.array([3.0, 2.0, 1.0, 0.0])
    for learner, v_pref in ((Learner.robot(config), 2.0), (Learner.human(config, 0), 0.5)):
        agent = "robot_0" if learner.agent_index == 0 else "human_0"
        learner.push_returns(np.stack([observations[agent]] * 4), rewards)
        expected = 0.9 ** (steps_ahead * 0.25 * v_pref)  # gamma 0.9 per metre, dt 0.25 s
        np.testing.assert_allclose(learner.memory.values[:4], expected, rtol=1e-6)


def test_greedy_act_picks_the_best_score_and_epsilon_needs_a_generator():
    env = parallel_env()
    observations, _ = env.reset(seed=0)
    policy = CADRLPolicy(network=_random_network(2))
    velocities, scores = policy.scores(observations["robot_0"])
    np.testing.assert_allclose(
        policy.act(observations["robot_0"]), velocities[np.argmax(scores)], atol=1e-7
    )
    with pytest.raises(ValueError, match="seeded rng"):
        policy.act(observations["robot_0"], epsilon=0.5)
    picks = {
        tuple(policy.act(observations["robot_0"], epsilon=1.0, rng=np.random.default_rng(s)))
        for s in range(20)
    }
    assert len(picks) > 5  # exploration draws from the action set


def test_a_hand_made_value_that_prefers_the_goal_reaches_it_in_the_papers_world():
    network = ValueNetwork()
    with torch.no_grad():
        for layer in network.linears:
            layer.weight.zero_()
            layer.bias.zero_()
        first, second, third, last = network.linears
        first.weight[0, 0] = 1.0  # unit 0 carries dg
        second.weight[0, 0] = 1.0
        third.weight[0, 0] = 1.0
        last.weight[0, 0] = -0.1  # V = -0.1 dg: closer to the goal is better
    policy = CADRLPolicy(network=network)
    orca = ORCAPolicy()
    env = parallel_env()
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {"robot_0": policy.act(observations["robot_0"])}
        if "human_0" in env.agents:
            actions["human_0"] = orca.act(observations["human_0"])
        observations, _, _, _, infos = env.step(actions)
    assert infos["robot_0"]["outcome"] == "success"


@pytest.mark.parametrize("humans", [1, 3])
def test_fused_learner_equals_autograd_and_torch_sgd(humans):
    """Bit for bit: the same kernels in the same order (a short batch, as an epoch's end).

    Single-threaded, as training runs: with several threads torch may split the reductions of
    ``mse_loss`` and of ``square().mean()`` differently (then they agree to ~1 ulp only).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        _check_fused_learner_against_autograd(humans)
    finally:
        torch.set_num_threads(threads)


def _check_fused_learner_against_autograd(humans):
    fused = _random_network(5)
    reference = copy.deepcopy(fused)
    learner = ValueLearner(fused, learning_rate=0.01, momentum=0.9)
    optimiser = torch.optim.SGD(reference.parameters(), lr=0.01, momentum=0.9)
    rng = np.random.default_rng(0)
    for step in range(15):
        batch = (100, 37)[step % 2]
        states = rng.normal(size=(batch, humans, 13)).astype(np.float32)
        targets = rng.normal(size=batch).astype(np.float32)
        loss = learner.train_batch(states, targets)
        optimiser.zero_grad()
        values = reference(torch.from_numpy(states))  # the interface's forward: min over humans
        expected = torch.nn.functional.mse_loss(values, torch.from_numpy(targets))
        expected.backward()
        optimiser.step()
        assert loss == float(expected.detach())
    for ours, theirs in zip(fused.parameters(), reference.parameters(), strict=True):
        assert torch.equal(ours, theirs)
    buffers = learner.state_dict()
    for ours, parameter in zip(
        buffers["weight_buffers"] + buffers["bias_buffers"],  # type: ignore[operator]
        [layer.weight for layer in reference.linears] + [layer.bias for layer in reference.linears],
        strict=True,
    ):
        assert torch.equal(ours, optimiser.state[parameter]["momentum_buffer"])


def test_learner_state_round_trip_continues_identically():
    rng = np.random.default_rng(4)
    batches = [
        (rng.normal(size=(100, 1, 13)).astype(np.float32), rng.normal(size=100).astype(np.float32))
        for _ in range(6)
    ]
    network = _random_network(6)
    learner = ValueLearner(network, learning_rate=0.01)
    for states, targets in batches[:3]:
        learner.train_batch(states, targets)
    copy_network = copy.deepcopy(network)
    restored = ValueLearner(copy_network, learning_rate=0.5, momentum=0.1)
    restored.load_state_dict(learner.state_dict())
    for states, targets in batches[3:]:
        assert learner.train_batch(states, targets) == restored.train_batch(states, targets)
    for ours, theirs in zip(network.parameters(), copy_network.parameters(), strict=True):
        assert torch.equal(ours, theirs)


def test_learner_reduces_the_loss_on_a_small_set():
    network = _random_network(1)
    learner = ValueLearner(network, learning_rate=0.01)
    rng = np.random.default_rng(0)
    states = rng.uniform(-1, 1, (200, 1, 13)).astype(np.float32)
    targets = (states[:, 0, 0] * 0.5 - 0.2).astype(np.float32)
    first = learner.train_batch(states, targets)
    for _ in range(300):
        last = learner.train_batch(states, targets)
    assert last < 0.2 * first


def test_lookahead_shaping_is_added_to_each_candidates_score():
    env = parallel_env()
    observations, _ = env.reset(seed=0)
    observation = observations["robot_0"]
    seen = {}

    def shaping(obs, next_observations, terminal):
        seen["next"] = next_observations
        bonus = np.zeros(len(next_observations))
        bonus[7] = 100.0  # makes candidate 7 the best by far
        return bonus

    plain = CADRLPolicy(network=_random_network(3))
    shaped = CADRLPolicy(network=plain.network, lookahead_shaping=shaping)
    velocities, plain_scores = plain.scores(observation)
    _, shaped_scores = shaped.scores(observation)
    np.testing.assert_allclose(shaped_scores - plain_scores, np.eye(81)[7] * 100.0)
    np.testing.assert_allclose(shaped.act(observation), velocities[7], atol=1e-7)
    # the candidates' next observations are in the env's layout: moved robot, moved human
    next_observations = seen["next"]
    np.testing.assert_allclose(
        next_observations[:, 0:2], observation[0:2] + velocities * 0.25, atol=1e-6
    )
    np.testing.assert_allclose(
        next_observations[:, 9:14], np.tile(observation[9:14], (81, 1)), atol=1e-6
    )


@pytest.mark.parametrize(
    ("num_humans", "kinematics", "constrained", "human_model", "preset"),
    [
        (1, "holonomic", False, "constant_velocity", "paper"),
        (1, "holonomic", False, "constant_velocity", "crowdnav"),
        (1, "holonomic", False, "constant_velocity", "scr"),
        (1, "unicycle", True, "constant_velocity", "paper"),
        (3, "holonomic", False, "constant_velocity", "paper"),
        (3, "holonomic", True, "orca", "crowdnav"),
        (3, "unicycle", False, "orca", "paper"),
    ],
)
def test_lookahead_equals_the_plain_composition_bit_for_bit(
    num_humans, kinematics, constrained, human_model, preset
):
    """``scores`` (cached arrays, the quiet shortcut) vs :func:`_plain_scores`, in quiet states
    and in states where candidates collide, come near or reach the goal."""
    reward = RewardConfig(preset=preset)
    policy = CADRLPolicy(
        network=_random_network(7),
        kinematics=kinematics,
        constrained=constrained,
        human_model=human_model,
        reward=reward,
    )
    scenario = "paper" if num_humans == 1 else "circle_crossing"
    env = parallel_env(
        scenario=scenario, num_humans=num_humans, robot_kinematics=kinematics, reward=reward
    )
    rng = np.random.default_rng(num_humans)
    kinds = set()
    for episode in range(12):
        env.reset(seed=episode)
        state = env.world_state
        # robot somewhere, the goal and the humans at various distances (quiet to overlapping)
        state[0, 0:2] = rng.uniform(-3, 3, 2)
        state[0, 2:4] = rng.uniform(-1, 1, 2)
        state[0, 5:7] = state[0, 0:2] + rng.uniform(-1, 1, 2) * (0.2 if episode % 3 == 0 else 4)
        state[0, 8] = rng.uniform(-np.pi, np.pi)
        for h in range(1, num_humans + 1):
            state[h, 0:2] = state[0, 0:2] + rng.uniform(-1, 1, 2) * (0.8 if episode % 2 else 5)
            state[h, 2:4] = rng.uniform(-1, 1, 2)
        observation = build_observations(state)[0].astype(np.float32)
        velocities, scores = policy.scores(observation, state, 0)
        plain_velocities, plain, outcome = _plain_scores(policy, observation, state)
        assert np.array_equal(velocities, plain_velocities)
        assert scores.tobytes() == plain.tobytes(), episode
        kinds.add(bool((outcome.d_min < reward.discomfort_dist).any() | outcome.reached_goal.any()))
    assert kinds == {False, True}  # both quiet and eventful lookaheads were compared


def _plain_scores(policy, observation, world_state=None):
    """The lookahead from the unbuffered kernels: ``(velocities, scores, StepOutcome)``."""
    observation = np.asarray(observation, dtype=np.float64)
    own, others = observation[:9], observation[9:].reshape(-1, 5)
    velocities = policy.candidate_velocities(own)
    others_moving = as_complex(policy.predict_others(observation, world_state))
    others_position = as_complex(others[:, 0:2])
    outcome = step_outcome(
        velocities, own[0:2], own[5:7], float(own[4]), float(own[7]),
        others_position, others_moving, others[:, 4],
        time_step=policy.time_step, reward=policy.reward,
    )  # fmt: skip
    moving = as_complex(velocities)[:, None]
    unicycle = policy.kinematics == "unicycle"
    theta = np.where(moving != 0, np.angle(moving), float(own[8])) if unicycle else 0.0
    position = outcome.position[:, None]
    rotated = rotated_state(
        position=position,
        velocity=moving,
        radius=float(own[4]),
        to_goal=complex(own[5], own[6]) - position,
        v_pref=float(own[7]),
        theta=theta,
        other_position=others_position + others_moving * policy.time_step,
        other_velocity=others_moving,
        other_radius=others[:, 4],
        unicycle=unicycle,
    )
    value = evaluate(policy.network, rotated).min(axis=1)  # the worst human decides
    discount = policy.step_discount(float(own[7]))
    return velocities, outcome.reward + (discount * value) * ~outcome.done, outcome


def test_lookahead_survives_a_copy_of_a_used_policy():
    env = parallel_env()
    observations, _ = env.reset(seed=0)
    observation = observations["robot_0"]
    policy = CADRLPolicy(network=_random_network(8))
    first = policy.scores(observation)[1]
    twin = copy.deepcopy(policy)  # its scratch buffers must not alias the original's
    moved = observation.copy()
    moved[0:2] += 0.5
    assert twin.scores(moved)[1].tobytes() == _plain_scores(twin, moved)[1].tobytes()
    assert policy.scores(observation)[1].tobytes() == first.tobytes()
