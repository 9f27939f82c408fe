"""Hypothesis hardening of the shapers (DTA and NRS over random trajectories and env episodes;
random, often invalid, arguments of their ``step`` and constructors).

The common property: every rejection is a ``ValueError`` with a message naming what was wrong,
nothing else escapes, and whatever is accepted gives finite numbers inside their ranges.

Comments marked ``FOUND`` pin, with ``@example``, an input that these tests found the package
mishandling (each comment gives the input, the old symptom and the fix).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hardening_support import head_to_goal
from hypothesis import example, given, settings
from hypothesis import strategies as st

from crowdnav_pz import OUTCOMES, SCENARIOS, parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.shaping import DTAShaper, NRSShaper, Subgoal, SubgoalSeries, make_shaper

# --------------------------------------------------------------------------- 4. shaping

GAMMA = 0.9**0.25
"""The learner's per-step discount in the paper's world."""


def flag_series(size: int, edges: list[tuple[int, int]], chain: bool) -> SubgoalSeries:
    """Subgoals ``g0 .. g{size-1}``; ``g_j`` holds when ``observation[j] == 1``."""

    def flag(j: int) -> Callable[[np.ndarray], np.ndarray]:
        return lambda observation: np.asarray(observation)[..., j] == 1.0

    subgoals = [Subgoal(f"g{j}", flag(j)) for j in range(size)]
    if chain:
        return SubgoalSeries.chain(subgoals)
    return SubgoalSeries.dag(subgoals, [(f"g{a}", f"g{b}") for a, b in edges])


@st.composite
def trajectories(draw: st.DrawFn, size: int) -> list[tuple[list[tuple[float, int]], str]]:
    """Episodes of env-like rewards: each a list of ``(reward, subgoal bits of s')`` and an
    outcome (``abandoned``: reset mid-episode). Rewards follow the paper preset: 0 or a
    discomfort in [-0.2, 0) while running; the final step's is +1 on success, -0.25 on
    collision, 0 or a discomfort on timeout."""
    episodes = []
    for _ in range(draw(st.integers(1, 8))):
        outcome = draw(st.sampled_from([*OUTCOMES, "abandoned"]))
        steps = []
        for _ in range(draw(st.integers(1, 15))):
            reward = draw(st.one_of(st.just(0.0), st.floats(-0.2, 0.0, exclude_max=True)))
            steps.append((reward, draw(st.integers(0, 2**size - 1))))
        if outcome == "success":
            steps[-1] = (1.0, steps[-1][1])
        elif outcome == "collision":
            steps[-1] = (-0.25, steps[-1][1])
        episodes.append((steps, outcome))
    return episodes


@settings(max_examples=400, deadline=None)
@given(
    data=st.data(),
    size=st.integers(1, 4),
    chain=st.booleans(),
    alpha_v=st.one_of(st.floats(1e-3, 1.0), st.just(1.0)),
    gamma_v=st.floats(0.05, 0.99),
    gamma=st.floats(0.5, 1.0),
    update_on_failure=st.booleans(),
    zero_terminal_potential=st.booleans(),
    outcome_with_step=st.booleans(),
)
def test_dta_values_stay_finite_and_within_the_bounds_the_rewards_imply(
    data: st.DataObject,
    size: int,
    chain: bool,
    alpha_v: float,
    gamma_v: float,
    gamma: float,
    update_on_failure: bool,
    zero_terminal_potential: bool,
    outcome_with_step: bool,
) -> None:
    """Property: over many episodes of random env-like rewards and random subgoal patterns,
    on chains and partially ordered series, with and without the open-point options, DTA's
    table V stays finite and within ``[min(0, r_min), max(0, r_max)] / (1 - gamma_v)`` (every
    target ``r_h + gamma_v^k V(z')`` lies there by induction and V moves towards targets by
    ``alpha_v <= 1``); F is finite and ``|F| <= (1 + gamma) max|V|``, potentials too. NRS on
    the same trajectories gives F in ``{gamma eta - eta, gamma eta, -eta, 0}`` and counts the
    same subgoals."""
    forward = [(a, b) for a in range(size) for b in range(a + 1, size)]  # always a DAG
    edges = data.draw(st.lists(st.sampled_from(forward), max_size=4)) if forward else []
    series = flag_series(size, edges, chain)
    shaper = DTAShaper(
        series,
        gamma=gamma,
        alpha_v=alpha_v,
        gamma_v=gamma_v,
        update_on_failure=update_on_failure,
        zero_terminal_potential=zero_terminal_potential,
    )
    eta = data.draw(st.floats(-2.0, 2.0), label="eta")
    nrs = NRSShaper(series, gamma=gamma, eta=eta, zero_terminal_potential=zero_terminal_potential)
    nrs_values = [gamma * eta - eta, gamma * eta, -eta, 0.0]
    episodes = data.draw(trajectories(size), label="episodes")
    rewards = [reward for steps, _ in episodes for reward, _ in steps]
    low = min(0.0, *rewards) / (1 - gamma_v)
    high = max(0.0, *rewards) / (1 - gamma_v)
    tol = 1e-9 * max(1.0, high - low)

    def bits(code: int) -> np.ndarray:
        return np.array([(code >> j) & 1 for j in range(size)], dtype=np.float32)

    for steps, outcome in episodes:
        s = bits(0)
        shaper.reset(s)
        nrs.reset(s)
        for t, (reward, code) in enumerate(steps):
            s_next = bits(code)
            last = t == len(steps) - 1 and outcome != "abandoned"
            given_outcome = outcome if last and outcome_with_step else None
            F_nrs = nrs.step(s, reward, s_next, last, outcome=given_outcome)
            assert min(abs(F_nrs - value) for value in nrs_values) <= 1e-12, (F_nrs, nrs_values)
            F = shaper.step(s, reward, s_next, last, outcome=given_outcome)
            values = shaper.values
            assert math.isfinite(F)
            assert abs(F) <= (1 + gamma) * max(-low, high) + tol
            assert np.isfinite(values).all()
            assert (values >= low - tol).all() and (values <= high + tol).all(), values
            assert math.isfinite(shaper.accumulated_reward)
            s = s_next
        if outcome != "abandoned":
            shaper.end_episode(outcome)
            nrs.end_episode(outcome)
            assert nrs.summary()["subgoals"] == shaper.summary()["subgoals"]
        values = shaper.values
        assert np.isfinite(values).all()
        assert (values >= low - tol).all() and (values <= high + tol).all(), values
        assert 0 <= shaper.abstract_state < series.num_states
        batch = np.stack([bits(code) for code in range(2**size)])
        potentials = shaper.potential_batch(batch, np.arange(2**size) % 2 == 0)
        assert np.isfinite(potentials).all()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scenario=st.sampled_from(SCENARIOS),
    humans=st.integers(1, 3),
    method=st.sampled_from(["dta", "nrs"]),
    zero_terminal_potential=st.booleans(),
    eta=st.floats(-5.0, 5.0),
    episodes=st.integers(1, 4),
)
def test_shapers_on_env_episodes_give_finite_bounded_shaping(
    seed: int,
    scenario: str,
    humans: int,
    method: str,
    zero_terminal_potential: bool,
    eta: float,
    episodes: int,
) -> None:
    """Property: DTA and NRS (default series: pass behind each human) driven through the
    learner's protocol by real robot observations, rewards and outcomes of episodes with
    ORCA humans and a noisy straight-to-goal robot give finite F; NRS's F is one of
    ``gamma eta - eta, gamma eta, -eta, 0``; DTA's V stays within the reward bounds."""
    humans = 1 if scenario == "paper" else humans
    options: dict[str, object] = {"zero_terminal_potential": zero_terminal_potential}
    if method == "nrs":
        options["eta"] = eta
    else:
        options.update(alpha_v=0.5, gamma_v=0.9, update_on_failure=True)
    shaper = make_shaper(method, gamma=GAMMA, num_humans=humans, **options)
    env = parallel_env(scenario=scenario, num_humans=humans, max_cycles=40)
    rng = np.random.default_rng(seed)
    orca = ORCAPolicy()
    low, high = -0.25 / (1 - 0.9), 1.0 / (1 - 0.9)
    for episode in range(episodes):
        observations, _ = env.reset(seed=seed + episode)
        shaper.reset(observations["robot_0"])
        while env.agents:
            actions = {
                name: orca.act(observations[name]) for name in env.agents if name != "robot_0"
            }
            actions["robot_0"] = orca.act(observations["robot_0"]) + rng.normal(0, 0.5, 2)
            s = observations["robot_0"]
            observations, rewards, *_, infos = env.step(actions)
            done = not env.agents
            F = shaper.step(
                s,
                rewards["robot_0"],
                observations["robot_0"],
                done,
                outcome=infos["robot_0"]["outcome"] if done else None,
            )
            assert math.isfinite(F)
            if method == "nrs":
                candidates = [GAMMA * eta - eta, GAMMA * eta, -eta, 0.0]
                assert min(abs(F - c) for c in candidates) <= 1e-12, (F, candidates)
            else:
                assert abs(F) <= (1 + GAMMA) * high + 1e-9
        shaper.end_episode(env.outcome)
        values = np.array(shaper.summary()["values"])
        assert np.isfinite(values).all()
        assert (values >= low - 1e-9).all() and (values <= high + 1e-9).all()


BAD_STEP_ARGUMENTS: dict[str, list[object]] = {
    # the last one: a Python int beyond every float
    "reward": [math.nan, math.inf, -math.inf, np.float32("nan"), "0.1", None, True, 10**400],
    "done": [None, "yes", 2, 1.0, [True]],
    "outcome": ["win", 3, "SUCCESS"],
    "observation": [np.zeros((1, 14)), np.zeros(()), np.zeros((14, 1)), "s"],
    "next_observation": [np.zeros(13), np.zeros((2, 14)), np.zeros(()), np.zeros(9)],
}
"""Arguments of ``step`` that every shaper must refuse (``observation`` is only used by its
shape by DTA, so only shapes are listed for it)."""


@settings(max_examples=300, deadline=None)
@given(
    method=st.sampled_from(["none", "dta", "nrs"]),
    argument=st.sampled_from(sorted(BAD_STEP_ARGUMENTS)),
    choice=st.integers(0, 99),
    reward=st.floats(-0.25, 1.0),
    steps=st.integers(0, 3),
)
# FOUND (fixed): reward=10**400 (a Python int too large for a float) made
# crowdnav_pz.shaping.potential.check_finite's math.isfinite raise OverflowError, not ValueError.
@example(method="dta", argument="reward", choice=7, reward=0.0, steps=0)
def test_shaper_step_refuses_bad_arguments_without_changing_its_state(
    method: str, argument: str, choice: int, reward: float, steps: int
) -> None:
    """Property: a shaper's ``step`` raises a ValueError with a message for a bad reward,
    done flag, outcome or observation, and is then unchanged (same ``state_dict``: phase,
    abstract state, values) and keeps working (a following valid step gives a finite F)."""
    shaper = make_shaper(method, gamma=GAMMA, num_humans=1)
    env = parallel_env()
    observations, _ = env.reset(seed=0)
    s = observations["robot_0"]
    shaper.reset(s)
    for _ in range(steps):
        s_next = env.step(head_to_goal(env))[0]["robot_0"]
        shaper.step(s, reward, s_next, False)
        s = s_next
    choices = BAD_STEP_ARGUMENTS[argument]
    bad = choices[choice % len(choices)]
    call: dict[str, Any] = {"observation": s, "reward": reward, "next_observation": s}
    call["done"] = argument == "outcome"  # an outcome is only accepted on the final step
    call[argument] = bad
    before = shaper.state_dict()
    try:
        F = shaper.step(
            call["observation"],
            call["reward"],
            call["next_observation"],
            call["done"],
            outcome=call.get("outcome"),
        )
    except ValueError as error:
        assert str(error), "a ValueError without a message"
        assert shaper.state_dict() == before
        assert math.isfinite(shaper.step(s, reward, s, False))
        return
    pytest.fail(f"{argument}={bad!r} was accepted (F={F!r})")


def test_nrs_and_dta_constructors_refuse_non_series() -> None:
    """The shaper classes refuse a missing series with a ValueError naming it."""
    for cls in (DTAShaper, NRSShaper):
        with pytest.raises(ValueError, match="series"):
            cls(None, gamma=GAMMA)  # type: ignore[arg-type]
