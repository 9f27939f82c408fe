"""ORCAPolicy's compiled decision loop equals the numpy kernels bit for bit.

``act`` and ``act_batch`` take the compiled loop (agents/orca/_compiled.c) for float32
C-contiguous observations; ``_act_batch_numpy`` is the numpy path they replace. Every
comparison is of the bits (sign of zero included), over states that reach every branch:
legs and cut-off circles, overlaps, a degenerate ``w``, neighbours out of range and beyond
``max_neighbors``, equal distances, ``linearProgram3`` and its speed cap, ``v_pref = 0``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from crowdnav_pz.agents.orca import ORCAPolicy
from crowdnav_pz.agents.orca import policy as orca_policy


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal float32 arrays, bit for bit (so -0.0 differs from 0.0, NaNs compare by bits)."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def random_crowds(rng: np.random.Generator, batch: int, others: int, side: float) -> np.ndarray:
    """``batch`` observations with ``others`` neighbours in a square of half-width ``side``:
    radii 0, 0.3 or 0.5, some neighbours exactly on the agent (position and velocity), some
    pairs at exactly equal distances, v_pref 1, 0.5 or 0."""
    obs = np.zeros((batch, 9 + 5 * others), dtype=np.float32)
    obs[:, 0:2] = rng.uniform(-side, side, (batch, 2))
    obs[:, 2:4] = rng.uniform(-1, 1, (batch, 2))
    obs[:, 4] = 0.3
    obs[:, 5:7] = rng.uniform(-4, 4, (batch, 2))
    obs[:, 7] = rng.choice([1.0, 0.5, 0.0], batch, p=[0.8, 0.15, 0.05])
    obs[:, 8] = rng.uniform(-np.pi, np.pi, batch)
    neighbours = obs[:, 9:].reshape(batch, others, 5)
    neighbours[:, :, 0:2] = rng.uniform(-side, side, (batch, others, 2))
    neighbours[:, :, 2:4] = rng.uniform(-1, 1, (batch, others, 2))
    neighbours[:, :, 4] = rng.choice([0.3, 0.0, 0.5], (batch, others))
    neighbours[::7, 0] = obs[::7, 0:5]  # on top of the agent: a zero-length w
    if others > 2:
        neighbours[::5, 1] = neighbours[::5, 2]  # two neighbours at the same distance
    return obs


POLICIES = [
    {},
    {"max_neighbors": 3},
    {"max_neighbors": 0},
    {"max_neighbors": 40},  # more lines than the loop keeps on its stack
    {"neighbor_dist": 2.0},
    {"safety_space": 0.05},
    {"tie_break_angle": 0.0},
    {"time_horizon": 2.0, "time_step": 0.1},
]


def test_the_compiled_loop_is_built() -> None:
    # pyproject's build compiles it wherever a C compiler is present, as on every CI machine;
    # without it ORCAPolicy still works (the numpy path), only slower
    assert orca_policy.COMPILED, "agents/orca/_compiled.c was not built (no C compiler?)"


def policy_id(params: dict) -> str:
    """A readable test id for a parameter set."""
    return ",".join(f"{name}={value}" for name, value in params.items()) or "default"


@pytest.mark.parametrize("params", POLICIES, ids=policy_id)
def test_compiled_act_batch_has_the_numpy_bits(params: dict) -> None:
    policy = ORCAPolicy(**params)
    rng = np.random.default_rng(len(str(params)))
    used_lp3 = capped = 0
    for others, side in ((1, 3.0), (2, 1.0), (3, 2.0), (5, 1.5), (11, 2.0), (40, 1.0)):
        obs = random_crowds(rng, 300, others, side)
        compiled = policy.act_batch(obs)
        reference = policy._act_batch_numpy(obs)
        assert same_bits(compiled, reference), (params, others)
        solution = policy.solve(obs)
        if solution.used_lp3 is not None:
            used_lp3 += int(solution.used_lp3.sum())
            capped += int((solution.velocity != reference).any(axis=1).sum())
        singles = np.stack([policy.act(row) for row in obs[:40]])
        assert same_bits(singles, reference[:40])
    if params.get("max_neighbors") != 0:
        assert used_lp3 > 100  # linearProgram3 was exercised
    if not params:
        assert capped > 0  # and so was the speed cap on its results


def test_the_speed_cap_case_of_the_numpy_suite_has_the_same_bits() -> None:
    # dense, overlapping crowds: the states where linearProgram3 leaves the max-speed disc
    policy = ORCAPolicy()
    rng = np.random.default_rng(7)
    obs = random_crowds(rng, 2000, 8, 0.6)
    assert same_bits(policy.act_batch(obs), policy._act_batch_numpy(obs))


def test_inputs_the_loop_does_not_take_go_the_numpy_path() -> None:
    policy = ORCAPolicy()
    obs = random_crowds(np.random.default_rng(3), 50, 4, 2.0)
    reference = policy._act_batch_numpy(obs)
    assert same_bits(policy.act_batch(obs.astype(np.float64)), reference)
    assert same_bits(policy.act_batch(np.asfortranarray(obs)), reference)
    assert same_bits(policy.act_batch(obs.tolist()), reference)
    assert same_bits(policy.act_batch(obs.astype(">f4")), reference)
    assert same_bits(policy.act(obs[3].tolist()), reference[3])
    strided = np.repeat(obs, 2, axis=1)[:, ::2]
    assert same_bits(policy.act_batch(strided), reference)
    assert policy.act_batch(obs[:0]).shape == (0, 2)


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        (0, np.nan, "finite"),
        (3, np.inf, "finite"),
        (4, -0.1, "radius"),
        (7, -1.0, "v_pref"),
        (13, -0.3, "radius"),
    ],
)
def test_bad_rows_raise_the_numpy_paths_error(column: int, value: float, message: str) -> None:
    policy = ORCAPolicy()
    obs = random_crowds(np.random.default_rng(4), 5, 2, 2.0)
    obs[3, column] = value
    with pytest.raises(ValueError, match=message):
        policy.act_batch(obs)
    with pytest.raises(ValueError, match=message):
        policy.act(obs[3])
    with pytest.raises(ValueError, match="width"):
        policy.act(np.zeros(11, dtype=np.float32))


finite32 = st.floats(-50.0, 50.0, width=32, allow_subnormal=True)


@settings(max_examples=300, deadline=None)
@given(
    hnp.arrays(np.float32, st.integers(1, 6).map(lambda k: (4, 9 + 5 * k)), elements=finite32),
    st.sampled_from([0.0, 0.3]),
)
def test_any_finite_state_has_the_numpy_bits(obs: np.ndarray, radius: float) -> None:
    obs[:, 4] = np.abs(obs[:, 4]) % 1 + radius
    obs[:, 7] = np.abs(obs[:, 7]) % 2
    obs[:, 13::5] = np.abs(obs[:, 13::5]) % 1 + radius
    policy = ORCAPolicy()
    assert same_bits(policy.act_batch(obs), policy._act_batch_numpy(obs))
