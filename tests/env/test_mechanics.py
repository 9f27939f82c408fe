"""The pure, batched mechanics: against brute force, the env's step, and hypothesis."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdnav_pz import RewardConfig, geometry, parallel_env, rewards
from crowdnav_pz.dynamics import (
    advance,
    clip_speed,
    holonomic_velocity,
    unicycle_velocity,
    wrap_angle,
)
from crowdnav_pz.geometry import as_complex, closest_separation, reached_goal
from crowdnav_pz.observation import build_observations, split_observation
from crowdnav_pz.rewards import quiet_terms, reward_terms
from crowdnav_pz.transition import StepWork, row_min, step_outcome, world_step


def _brute_force_separation(p, v, radius_sum, dt, samples=20001):
    t = np.linspace(0.0, dt, samples)
    track = p[None, :] + t[:, None] * v[None, :]
    return np.hypot(track[:, 0], track[:, 1]).min() - radius_sum


def test_closest_separation_matches_brute_force_on_random_pairs():
    rng = np.random.default_rng(0)
    p = rng.uniform(-2, 2, (300, 2))
    v = rng.uniform(-3, 3, (300, 2))
    v[:20] = 0.0  # standing still relative to each other
    got = closest_separation(p, v, 0.6, 0.25)
    expected = [_brute_force_separation(p[i], v[i], 0.6, 0.25) for i in range(300)]
    # brute force samples the segment: it can only overestimate, by at most |v| dt / samples
    np.testing.assert_allclose(got, expected, atol=1e-4)
    assert np.all(got <= np.array(expected) + 1e-12)


def test_closest_separation_real_and_complex_forms_agree_and_broadcast():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(81, 3, 2))
    v = rng.normal(size=(81, 3, 2))
    real = closest_separation(p, v, np.full(3, 0.6), 0.25)
    cplx = closest_separation(as_complex(p), as_complex(v), np.full(3, 0.6), 0.25)
    assert real.shape == (81, 3)
    np.testing.assert_array_equal(real, cplx)
    # float32 and non-contiguous inputs are accepted too
    sliced = closest_separation(p.astype(np.float32)[:, ::2], v[:, ::2], 0.6, 0.25)
    np.testing.assert_allclose(sliced, real[:, ::2], rtol=1e-5, atol=1e-6)


def test_closest_separation_of_complex64_pairs_is_the_float64_result():
    """Complex64 vectors are taken as they are (not widened): still the exact segment
    minimum, for pairs closing in, passing through each other and moving apart. (A relative
    velocity of exactly 0 is left out: the offset that keeps ``p / v`` finite is below
    float32's range, so numpy warns there, though the result is still ``|p| - r``.)"""
    p = np.array([2.0 + 0j, 1.0 + 0.5j, 1.0 + 0j, 0.5 - 0.5j])
    v = np.array([-4.0 + 0j, -8.0 + 0j, 2.0 + 0j, 1.0 - 1.0j])  # the last two move apart
    wide = closest_separation(p, v, 0.6, 0.25)
    with np.errstate(all="raise"):
        narrow = closest_separation(p.astype(np.complex64), v.astype(np.complex64), 0.6, 0.25)
    np.testing.assert_allclose(narrow, wide, atol=1e-6)
    np.testing.assert_allclose(wide, [1.0 - 0.6, 0.5 - 0.6, 0.4, math.hypot(0.5, 0.5) - 0.6])


def test_as_complex_reads_any_real_layout_and_refuses_other_shapes():
    assert as_complex(np.array([[3, 4], [-1, 2]])).tolist() == [3 + 4j, -1 + 2j]  # integers
    wide = np.arange(12.0).reshape(2, 6)
    np.testing.assert_array_equal(as_complex(wide[:, ::3]), [0 + 3j, 6 + 9j])  # strided
    np.testing.assert_array_equal(as_complex(wide.T[:2].T), [0 + 1j, 6 + 7j])  # column-major
    contiguous = np.array([[1.0, 2.0]])
    assert np.shares_memory(as_complex(contiguous), contiguous)  # viewed, not copied
    with pytest.raises(
        ValueError, match=r"^planar vectors must have shape \(\.\.\., 2\), got \(3, 3\)$"
    ):
        as_complex(np.zeros((3, 3)))


def test_geometry_constants_are_read_only_float64_scalars():
    constant = geometry._constant(0.25)
    assert constant.shape == () and constant.dtype == np.float64 and float(constant) == 0.25
    with pytest.raises(ValueError, match="read-only"):
        constant[...] = 1.0


def test_reached_goal_is_strict():
    assert reached_goal(np.array([0.0, 0.29]), np.zeros(2), 0.3)
    assert not reached_goal(np.array([0.0, 0.3]), np.zeros(2), 0.3)


def test_clip_speed_keeps_direction_and_short_vectors():
    velocity = np.array([[3.0, 4.0], [0.3, -0.4], [0.0, 0.0]])
    np.testing.assert_allclose(clip_speed(velocity, 1.0), [[0.6, 0.8], [0.3, -0.4], [0, 0]])


def test_holonomic_heading_follows_motion_and_is_kept_when_still():
    velocity, theta = holonomic_velocity(np.array([[0.0, 0.0], [0.0, -2.0]]), 0.7, 1.0)
    np.testing.assert_allclose(velocity, [[0.0, 0.0], [0.0, -1.0]])
    np.testing.assert_allclose(theta, [0.7, -math.pi / 2])


def test_unicycle_clips_speed_and_rotation_and_wraps_heading():
    velocity, theta = unicycle_velocity(np.array([-5.0, 10.0]), 3.0, 1.0)
    expected_theta = wrap_angle(3.0 + math.pi)
    assert theta == pytest.approx(expected_theta)
    np.testing.assert_allclose(velocity, [-math.cos(expected_theta), -math.sin(expected_theta)])
    assert -math.pi <= float(wrap_angle(np.float64(math.pi))) < math.pi


def test_reward_terms_precedence_and_presets():
    d_min = np.array([-0.1, 0.05, 0.05, 0.3, np.inf])
    reached = np.array([True, True, False, False, False])
    paper = reward_terms(d_min, reached, None, 1.0, 0.25, RewardConfig())
    np.testing.assert_allclose(paper.total, [-0.25, 1.0, -0.125, 0.0, 0.0])
    np.testing.assert_allclose(paper.goal, [0, 1, 0, 0, 0])
    np.testing.assert_allclose(paper.collision, [-0.25, 0, 0, 0, 0])
    crowdnav = reward_terms(d_min, reached, None, 1.0, 0.25, RewardConfig("crowdnav"))
    np.testing.assert_allclose(crowdnav.discomfort, [0, 0, -0.15 * 0.5 * 0.25, 0, 0])
    speed = np.array([0.0, 0.0, 0.25, 0.0, 0.0])
    scr = reward_terms(d_min, reached, speed, 1.0, 0.25, RewardConfig("scr"))
    np.testing.assert_allclose(scr.discomfort, [0, 0, -0.15 * 0.5 * 0.25 * 0.75, 0, 0])
    with pytest.raises(ValueError, match="speed"):
        reward_terms(d_min, reached, None, 1.0, 0.25, RewardConfig("scr"))


def test_reward_parameters_scale_their_terms_and_scr_reads_speed_over_v_pref():
    d_min = np.array([-0.1, 0.05, 0.1, np.inf])
    reached = np.array([False, True, False, False])
    config = RewardConfig(success_reward=2.5, collision_penalty=-0.5)
    terms = reward_terms(d_min, reached, None, 1.0, 0.25, config)
    np.testing.assert_allclose(terms.goal, [0, 2.5, 0, 0])
    np.testing.assert_allclose(terms.collision, [-0.5, 0, 0, 0])
    np.testing.assert_allclose(terms.total, [-0.5, 2.5, -0.1 - 0.05, 0])
    # scr scales crowdnav's term by 1 - speed / v_pref: at 2 m/s of 4, by a half
    scr = RewardConfig("scr", discomfort_factor=0.5)
    fast = reward_terms(np.array([0.1]), np.array([False]), np.array([2.0]), 4.0, 0.25, scr)
    np.testing.assert_allclose(fast.discomfort, [(0.1 - 0.2) * 0.5 * 0.25 * 0.5])
    at_v_pref = reward_terms(np.array([0.1]), np.array([False]), np.array([0.5]), 0.5, 0.25, scr)
    assert at_v_pref.discomfort[0] == 0.0
    with pytest.raises(
        ValueError, match=r"^the scr reward preset needs the agents' speed; got None$"
    ):
        reward_terms(np.array([0.1]), np.array([False]), None, 1.0, 0.25, scr)


def test_reward_terms_of_python_and_numpy_scalars_are_float64_and_the_arrays_terms():
    config = RewardConfig()
    for d_min, reached in ((0.05, False), (np.float32(0.125), False), (0.3, True), (-0.5, True)):
        terms = reward_terms(d_min, reached, None, 1.0, 0.25, config)
        batch = reward_terms(np.array([float(d_min)]), np.array([reached]), None, 1.0, 0.25, config)
        for term, expected in zip(terms, batch, strict=True):
            assert term.dtype == np.float64 and term.shape == ()
            assert float(term) == float(expected[0])
    assert float(reward_terms(0.3, True, None, 1.0, 0.25, config).goal) == 1.0


def test_reward_terms_follow_the_config_when_configs_alternate():
    """Two worlds' rewards computed in turn (a sweep, a vector of envs): each call uses its
    own config's parameters, however the constants are kept between calls."""
    near = np.array([0.1, 0.4])
    reached = np.array([False, True])
    small = RewardConfig(success_reward=1.0, discomfort_dist=0.2)
    large = RewardConfig(success_reward=3.0, discomfort_dist=0.5)
    for _ in range(2):
        a = reward_terms(near, reached, None, 1.0, 0.25, small)
        b = reward_terms(near, reached, None, 1.0, 0.25, large)
        np.testing.assert_allclose(a.total, [-0.1 - 0.05, 1.0])
        np.testing.assert_allclose(b.total, [-0.1 - 0.05, 3.0])
        quiet = np.array([0.3, 0.35])
        assert (reward_terms(quiet, np.zeros(2, bool), None, 1.0, 0.25, small).total == 0).all()
        np.testing.assert_allclose(
            reward_terms(quiet, np.zeros(2, bool), None, 1.0, 0.25, large).total,
            [-0.1 - 0.15, -0.1 - 0.175],
        )


def test_the_first_quiet_batch_of_a_process_has_the_formulas_terms(monkeypatch):
    """The quiet batch's remembered terms start empty in a new process (here: reset)."""
    monkeypatch.setattr(rewards, "_recent_quiet", [(None, ())])
    config = RewardConfig("crowdnav")
    terms = reward_terms(np.full(3, 0.5), np.zeros(3, bool), None, 1.0, 0.25, config)
    assert [term.tolist() for term in terms] == [[0.0] * 3] * 3


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"success_reward": math.nan},
            r"^reward success_reward=nan must be a finite number within \+-1e\+06$",
        ),
        ({"discomfort_dist": math.inf}, r"^reward discomfort_dist=inf must be a finite number"),
        ({"success_reward": "1"}, r"^reward success_reward='1' must be a finite number"),
        ({"success_reward": 1e6 + 1}, r"^reward success_reward=1000001\.0 must be a finite number"),
        ({"collision_penalty": -2e6}, r"^reward collision_penalty=-2000000\.0 must be a finite"),
        (
            {"collision_penalty": 1e-9},
            r"^reward collision_penalty=1e-09 must be <= 0 \(a penalty\)$",
        ),
        ({"discomfort_dist": -0.1}, r"^reward discomfort_dist=-0\.1 must be >= 0 \(m\)$"),
        ({"discomfort_factor": -1.0}, r"^reward discomfort_factor=-1\.0 must be >= 0$"),
        ({"preset": "nope"}, r"^reward preset 'nope' is unknown; accepted: paper, crowdnav, scr$"),
    ],
)
def test_bad_reward_parameters_are_refused_naming_field_value_and_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RewardConfig(**kwargs)


def test_reward_parameters_at_their_range_ends_are_accepted():
    RewardConfig(success_reward=1e6, collision_penalty=-1e6, discomfort_dist=1e6)
    RewardConfig(success_reward=-1e6, collision_penalty=0.0, discomfort_dist=0.0)
    RewardConfig(discomfort_factor=0.0)
    RewardConfig(discomfort_factor=1e6)


def test_observation_split_inverts_build():
    state = np.arange(3 * 9, dtype=np.float64).reshape(3, 9)
    observations = build_observations(state)
    assert observations.shape == (3, 19) and observations.dtype == np.float32
    own, others = split_observation(observations)
    np.testing.assert_array_equal(own, state.astype(np.float32))
    np.testing.assert_array_equal(others[1], state[[0, 2], :5])  # human_0 sees robot, human_1
    with pytest.raises(ValueError, match="9 \\+ 5 k"):
        split_observation(np.zeros(12))


@pytest.mark.parametrize("num_humans", [1, 4])
def test_batched_81_action_evaluation_equals_the_envs_step(num_humans):
    """A planner's one batched call over 81 robot actions equals 81 env steps."""
    rng = np.random.default_rng(num_humans)
    env = parallel_env(scenario="circle_crossing", num_humans=num_humans)
    config = env.config
    starts = rng.uniform(-1.5, 1.5, (1 + num_humans, 2))
    goals = rng.uniform(-4, 4, (1 + num_humans, 2))
    human_actions = rng.uniform(-1, 1, (num_humans, 2))
    angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    speeds = (np.exp((np.arange(5) + 1) / 5) - 1) / (np.e - 1)
    robot_actions = np.concatenate(
        [
            np.zeros((1, 2)),
            (speeds[:, None, None] * np.stack([np.cos(angles), np.sin(angles)], -1)).reshape(-1, 2),
        ]
    )
    assert robot_actions.shape == (81, 2)

    # batched: (81,) robot candidates against every human at once, in one call
    human_velocity, _ = holonomic_velocity(human_actions, 0.0, config.human_v_pref)
    robot_velocity, _ = holonomic_velocity(robot_actions, 0.0, config.robot_v_pref)
    outcome = step_outcome(
        robot_velocity,
        starts[0],
        goals[0],
        config.robot_radius,
        config.robot_v_pref,
        starts[1:],
        human_velocity,
        config.human_radius,
        time_step=config.time_step,
        reward=config.reward,
    )
    assert outcome.reward.shape == (81,) and outcome.position_xy.shape == (81, 2)

    for k in range(81):
        env.reset(options={"starts": starts, "goals": goals})
        actions = {"robot_0": robot_actions[k]}
        actions |= {f"human_{i}": human_actions[i] for i in range(num_humans)}
        observations, rewards, terminations, _, infos = env.step(actions)
        assert infos["robot_0"]["d_min"] == pytest.approx(outcome.d_min[k], abs=1e-12)
        assert rewards["robot_0"] == pytest.approx(outcome.reward[k], abs=1e-12)
        assert terminations["robot_0"] == bool(outcome.done[k])
        if not terminations["robot_0"]:
            np.testing.assert_allclose(
                observations["robot_0"][:2], outcome.position_xy[k], atol=1e-6
            )


def _same(a, b):
    """Same dtype, shape and bits."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_kernels_give_the_same_bits_into_preallocated_arrays():
    rng = np.random.default_rng(5)
    p = as_complex(rng.normal(size=(81, 3, 2)))
    v = as_complex(rng.normal(size=(81, 3, 2)))
    v[:5] = 0.0
    radius_sum = np.array([0.6, 0.5, -np.inf])
    out, scratch = np.empty((81, 3)), np.empty((81, 3), dtype=np.complex128)
    separation = closest_separation(p, v, radius_sum, 0.25, out=out, scratch=scratch)
    assert separation is out and _same(out, closest_separation(p, v, radius_sum, 0.25))
    # one pair (0-d arrays in, a scalar out) and single precision keep their old types
    assert np.isscalar(closest_separation(np.array([1.0, 0.0]), np.array([0.0, 1.0]), 0.6, 0.25))
    single = closest_separation(p[5:].astype(np.complex64), v[5:].astype(np.complex64), 0.6, 0.25)
    assert single.dtype == np.float32

    position, goal = p[:, 0], as_complex(rng.normal(size=2))
    arrived, distance = np.empty(81, dtype=bool), np.empty(81)
    offset = np.empty(81, dtype=np.complex128)
    result = reached_goal(position, goal, 0.8, out=arrived, distance=distance, scratch=offset)
    assert result is arrived and _same(arrived, reached_goal(position, goal, 0.8))
    assert _same(offset, goal - position) and _same(distance, np.abs(position - goal))

    moved = np.empty(81, dtype=np.complex128)
    assert advance(position, v[:, 0], 0.25, out=moved) is moved
    assert _same(moved, position + v[:, 0] * 0.25)


@pytest.mark.parametrize("preset", ["paper", "crowdnav", "scr"])
def test_quiet_terms_are_the_terms_of_every_quiet_step(preset):
    config = RewardConfig(preset=preset)
    quiet = quiet_terms(0.25, config)
    if preset == "scr":
        assert quiet is None  # the speed enters the discomfort term
        return
    d_min = np.array([0.2, 0.3, 7.0, np.inf])
    terms = reward_terms(d_min, np.zeros(4, dtype=bool), None, 1.0, 0.25, config)
    for term, constant in zip(terms, quiet, strict=True):
        assert _same(term, np.full(4, constant))
    # float32 separations keep float32 discomfort terms
    single = reward_terms(d_min.astype(np.float32), np.zeros(4, dtype=bool), None, 1, 0.25, config)
    assert single.discomfort.dtype == np.float32 and single.goal.dtype == np.float64


def test_holonomic_velocity_has_the_clipping_formulas_bits_with_or_without_a_fast_agent():
    # nobody above v_pref skips the scale (v_pref / v_pref = 1); its bits are the formula's
    rng = np.random.default_rng(2)
    for limit in (0.5, 1.0, 2.0):
        for _ in range(50):
            action = rng.uniform(-1, 1, (3, 2)) * rng.choice([0.0, -0.0, 0.3, 1.0, 1.5], (3, 1))
            theta = rng.uniform(-np.pi, np.pi, 3)
            velocity, heading = holonomic_velocity(action, theta, limit)
            clipped = clip_speed(action, limit)
            expected = np.where(
                np.hypot(action[:, 0], action[:, 1]) > 0,
                np.arctan2(clipped[:, 1], clipped[:, 0]),
                theta,
            )
            assert _same(velocity, clipped) and _same(heading, expected)
            assert velocity is not action and not np.shares_memory(velocity, action)


@pytest.mark.parametrize("preset", ["paper", "crowdnav", "scr"])
@pytest.mark.parametrize("discomfort_dist", [0.2, 0.0])
def test_reward_terms_of_quiet_batches_have_the_formulas_bits(preset, discomfort_dist):
    """reward_terms answers a batch where nothing happens without the formula (the common
    step); its terms, signed zeros included, are the formula's, and fresh arrays."""
    config = RewardConfig(preset=preset, discomfort_dist=discomfort_dist)
    rng = np.random.default_rng(3)
    quiet_seen = 0
    for shape in [(2,), (6,), (4, 3), ()]:
        for _ in range(20):
            d_min = rng.choice([-0.1, 0.0, 0.1, 0.25, 3.0, np.inf], size=shape)
            arrived = rng.random(shape) < 0.05
            speed = rng.uniform(0, 1, shape)
            fast = reward_terms(d_min, arrived, speed, 1.0, 0.25, config)
            formula = rewards._terms(d_min, np.asarray(arrived), speed, 1.0, 0.25, config)
            for term, expected in zip(fast, formula, strict=True):
                assert term.dtype == expected.dtype and term.shape == expected.shape
                assert term.tobytes() == expected.tobytes()
            quiet_seen += not arrived.any() and (d_min >= discomfort_dist).all()
        calm = np.full(shape, np.inf), np.zeros(shape, bool), np.zeros(shape), 1.0, 0.25, config
        assert reward_terms(*calm).goal is not reward_terms(*calm).goal  # new arrays each time
    assert quiet_seen > 5


@pytest.mark.parametrize("preset", ["paper", "crowdnav", "scr"])
@pytest.mark.parametrize("humans", [1, 4])
def test_step_outcome_into_a_workspace_equals_the_allocating_call(preset, humans):
    """Quiet and eventful batches, as a planner makes them, with and without a StepWork."""
    reward = RewardConfig(preset=preset)
    rng = np.random.default_rng(humans)
    velocity = as_complex(rng.uniform(-1, 1, (81, 2)))
    work = StepWork(81, humans)
    kinds = set()
    for trial in range(30):
        position = as_complex(rng.uniform(-3, 3, 2))
        goal = position + as_complex(rng.uniform(-1, 1, 2)) * (0.3 if trial % 3 == 0 else 5)
        spread = 0.7 if trial % 2 else 6.0
        others = position + as_complex(rng.uniform(-1, 1, (humans, 2))) * spread
        others_velocity = as_complex(rng.uniform(-1, 1, (humans, 2)))
        args = (velocity, position, goal, 0.3, 1.0, others, others_velocity, np.full(humans, 0.3))
        kwargs = {"time_step": 0.25, "reward": reward}
        fresh = step_outcome(*args, **kwargs)
        kept = step_outcome(*args, **kwargs, work=work)
        assert kept.position is work.position and kept.reached_goal is work.arrived
        for name in ("position", "d_min", "reached_goal", "reward", "done"):
            assert _same(getattr(kept, name), getattr(fresh, name)), name
        for a, b in zip(kept.terms, fresh.terms, strict=True):
            assert _same(a, b)
        assert _same(work.to_goal, goal - kept.position)
        assert _same(work.goal_distance, np.abs(kept.position - goal))
        # a quiet batch is flagged, and its terms are those of a full evaluation
        assert (kept.quiet is None) == (fresh.quiet is None)
        speed = np.abs(velocity) if preset == "scr" else None
        full = reward_terms(fresh.d_min, fresh.reached_goal, speed, 1.0, 0.25, reward)
        for a, b in zip(fresh.terms, full, strict=True):
            assert _same(a, b)
        if kept.quiet is not None:
            assert not kept.done.any()
            assert _same(kept.reward, np.full(81, kept.quiet.total))
        kinds.add(kept.quiet is None)
    assert kinds == ({True} if preset == "scr" else {True, False})


@pytest.mark.parametrize(
    "shape", [(1,), (5,), (3, 1), (4, 2), (12, 3), (2, 8), (2, 9), (3, 4, 12), (2, 5, 3)]
)
def test_row_min_is_the_minimum_over_the_last_axis_in_a_new_array(shape):
    values = np.random.default_rng(sum(shape)).normal(size=shape)
    result = row_min(values)
    assert _same(result, values.min(axis=-1))
    assert not np.shares_memory(result, values)


def _outcome_args(velocity, position, humans, seed, spread=0.7):
    """A candidate batch against ``humans`` others near ``position``: step_outcome's args."""
    rng = np.random.default_rng(seed)
    others = 0.5 + as_complex(rng.uniform(-1, 1, (humans, 2))) * spread
    others_velocity = as_complex(rng.uniform(-1, 1, (humans, 2)))
    goal = 8.0 + 8.0j
    return (velocity, position, goal, 0.3, 1.0, others, others_velocity, np.full(humans, 0.3))


@pytest.mark.parametrize("spread", [0.7, 40.0])  # eventful, and quiet (everyone far away)
def test_step_outcome_of_a_grid_of_candidates_is_each_candidates_own_outcome(spread):
    """A (4, 5) grid of velocities, each from its own position, against 3 others: every
    element is the outcome of that candidate alone, with or without a workspace."""
    rng = np.random.default_rng(7)
    velocity = as_complex(rng.uniform(-1, 1, (4, 5, 2)))
    position = as_complex(rng.uniform(-0.5, 0.5, (4, 5, 2)))
    args = _outcome_args(velocity, position, 3, seed=2, spread=spread)
    kwargs = {"time_step": 0.25, "reward": RewardConfig()}
    for work in (None, StepWork((4, 5), 3)):
        grid = step_outcome(*args, **kwargs, work=work)
        assert grid.d_min.shape == grid.reward.shape == (4, 5)
        for i, j in np.ndindex(4, 5):
            one = step_outcome(velocity[i, j], position[i, j], *args[2:], **kwargs)
            assert grid.d_min[i, j] == one.d_min and grid.reward[i, j] == one.reward
            assert grid.reached_goal[i, j] == one.reached_goal
            assert grid.position[i, j] == one.position
    assert (grid.quiet is not None) == (spread > 1)


@pytest.mark.parametrize(("humans", "closest"), [(2, 1), (3, 2), (3, 0)])
def test_d_min_is_the_separation_to_the_closest_of_all_others(humans, closest):
    others = np.array([3.0 + 0j, 0.0 + 3.0j, -3.0 + 0j])[:humans]
    others[closest] *= 0.25  # 0.75 m away: 0.15 m between the discs
    for velocity in (np.zeros(1, complex), np.zeros(4, complex)):
        outcome = step_outcome(
            velocity, 0j, 5 + 5j, 0.3, 1.0, others, np.zeros(humans, complex), 0.3,
            time_step=0.25, reward=RewardConfig(),
        )  # fmt: skip
        np.testing.assert_allclose(outcome.d_min, 0.75 - 0.6)


@pytest.mark.parametrize("humans", [1, 3])
def test_a_workspaces_outcome_arrays_are_its_own_and_its_quiet_terms_read_only(humans):
    """With a StepWork the outcome's arrays are the workspace's (the next call overwrites
    them, nothing is allocated); the terms shared by a quiet batch are read-only."""
    work = StepWork(81, humans)
    velocity = as_complex(np.random.default_rng(0).uniform(-1, 1, (81, 2)))
    kwargs = {"time_step": 0.25, "reward": RewardConfig(), "work": work}
    near = step_outcome(*_outcome_args(velocity, 0j, humans, seed=1), **kwargs)
    d_min, position = near.d_min.copy(), near.position.copy()
    far = step_outcome(*_outcome_args(velocity, 30 + 0j, humans, seed=1, spread=0.1), **kwargs)
    for kept, now, before in (
        (near.d_min, far.d_min, d_min),
        (near.position, far.position, position),
    ):
        assert np.shares_memory(kept, now) and _same(kept, now) and not _same(kept, before)
    assert far.quiet is not None
    for term in far.terms:
        assert not term.flags.writeable
    again = step_outcome(*_outcome_args(velocity, 30 + 0j, humans, seed=1, spread=0.1), **kwargs)
    assert all(a is b for a, b in zip(again.terms, far.terms, strict=True))  # kept, not refilled


def test_one_workspace_for_worlds_of_two_presets_gives_each_its_own_bits():
    """A quiet step's discomfort is -0.0 with the paper's formula and 0.0 with crowdnav's:
    a workspace used for both in turn gives each the allocating call's bits."""
    work = StepWork(81, 1)
    velocity = as_complex(np.random.default_rng(3).uniform(-1, 1, (81, 2)))
    args = _outcome_args(velocity, 30 + 0j, 1, seed=4, spread=0.1)
    for _ in range(2):
        for preset in ("paper", "crowdnav"):
            kwargs = {"time_step": 0.25, "reward": RewardConfig(preset)}
            kept, fresh = step_outcome(*args, **kwargs, work=work), step_outcome(*args, **kwargs)
            assert kept.quiet is not None
            for a, b in zip(kept.terms, fresh.terms, strict=True):
                assert _same(a, b), preset


def test_an_unbuffered_workspace_is_the_allocating_call():
    work = StepWork.unbuffered()
    velocity = as_complex(np.random.default_rng(5).uniform(-1, 1, (81, 2)))
    kwargs = {"time_step": 0.25, "reward": RewardConfig()}
    for position in (0j, 30 + 0j):  # eventful, then quiet
        args = _outcome_args(velocity, position, 2, seed=6)
        first, second = step_outcome(*args, **kwargs, work=work), step_outcome(*args, **kwargs)
        for name in ("position", "d_min", "reached_goal", "reward"):
            assert _same(getattr(first, name), getattr(second, name)), name
        assert not np.shares_memory(first.d_min, step_outcome(*args, **kwargs, work=work).d_min)


def test_a_batch_whose_closest_approach_is_exactly_the_discomfort_distance_is_quiet():
    velocity = as_complex(np.random.default_rng(8).uniform(-1, 1, (81, 2)))
    args = _outcome_args(velocity, 3 + 0j, 2, seed=9)
    closest = float(step_outcome(*args, time_step=0.25, reward=RewardConfig()).d_min.min())
    assert closest > 0
    at_limit = step_outcome(*args, time_step=0.25, reward=RewardConfig(discomfort_dist=closest))
    assert at_limit.quiet is not None and not at_limit.reward.any()
    inside = RewardConfig(discomfort_dist=np.nextafter(closest, np.inf))
    assert step_outcome(*args, time_step=0.25, reward=inside).quiet is None


def test_a_unicycle_robot_is_limited_by_its_own_v_pref_not_the_humans():
    """world_step with a unicycle robot at 0.5 m/s among humans at 1.5 m/s, all commanded
    to 2 m/s straight ahead: the robot moves 0.5 m/s, the humans 1.5 m/s."""
    position = np.array([0j, 5 + 5j, -5 - 5j])
    radius = np.full(3, 0.3)
    radius_sum = radius[:, None] + radius[None, :]
    np.fill_diagonal(radius_sum, -np.inf)
    step = world_step(
        position, position + 10, np.zeros(3), np.array([[2.0, 0.0], [2.0, 0.0], [2.0, 0.0]]),
        radius=radius, radius_sum=radius_sum, v_pref=np.array([0.5, 1.5, 1.5]),
        robot_kinematics="unicycle", time_step=0.25, reward=RewardConfig(),
    )  # fmt: skip
    np.testing.assert_allclose(step.velocity, [0.5, 1.5, 1.5])
    np.testing.assert_allclose(step.position - position, [0.125, 0.375, 0.375])


finite = st.floats(-1e6, 1e6, allow_nan=False)
action = st.tuples(finite, finite)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    scenario=st.sampled_from(["paper", "circle_crossing", "square_crossing"]),
    kinematics=st.sampled_from(["holonomic", "unicycle"]),
    actions=st.lists(st.lists(action, min_size=4, max_size=4), min_size=1, max_size=30),
)
def test_random_actions_keep_observations_finite_and_in_their_space(
    seed, scenario, kinematics, actions
):
    num_humans = 1 if scenario == "paper" else 3
    env = parallel_env(scenario=scenario, num_humans=num_humans, robot_kinematics=kinematics)
    observations, _ = env.reset(seed=seed)
    space = env.observation_space("robot_0")
    for step_actions in actions:
        if not env.agents:
            break
        chosen = {a: step_actions[i] for i, a in enumerate(env.agents)}
        observations, rewards, *_ = env.step(chosen)
        for agent, observation in observations.items():
            assert np.isfinite(observation).all()
            assert space.contains(observation), (agent, observation)
            assert math.isfinite(rewards[agent])
