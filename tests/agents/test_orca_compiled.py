"""ORCAPolicy's compiled decision loop equals the numpy kernels bit for bit.

``act`` and ``act_batch`` take the compiled loop (agents/policies/orca/_compiled.c) for float32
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

from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.policies.orca import policy as orca_policy
from crowdnav_pz.agents.policies.orca.api import MAX_NEIGHBORS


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
    assert orca_policy.COMPILED, "agents/policies/orca/_compiled.c was not built (no C compiler?)"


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


# --- the boundary of the compiled loop (issue 25, part 4) -----------------------------------


ONE = np.array([0, 0, 0, 0, 0.3, 1, 1, 1, 0, 0.5, 0.2, 0, 0, 0.3], dtype=np.float32)
"""An agent going to (1, 1) with a neighbour 0.54 m away, overlapping: its velocity is far from
the preferred one, so a loop that ignored the neighbour would answer (0.707, 0.707)."""


def test_the_loop_keeps_the_python_bounds() -> None:
    assert orca_policy._compiled.MAX_NEIGHBORS == MAX_NEIGHBORS
    assert orca_policy._compiled.MAX_OTHERS == orca_policy.MAX_OTHERS


@pytest.mark.parametrize("count", [2**63, 2**64 + 3, MAX_NEIGHBORS + 1, -1])
def test_max_neighbors_beyond_its_range_is_refused_by_name(count: int) -> None:
    # 2**63 used to reach C as a double whose cast to Py_ssize_t overflowed: the loop then
    # ignored every neighbour and answered the preferred velocity
    with pytest.raises(ValueError, match=rf"max_neighbors={count} must be >= 0 and <= 10000"):
        ORCAPolicy(max_neighbors=count)


def test_the_largest_max_neighbors_avoids_the_neighbour_as_numpy_does() -> None:
    policy = ORCAPolicy(max_neighbors=MAX_NEIGHBORS)
    velocity = policy.act(ONE)
    assert same_bits(velocity, policy._act_batch_numpy(ONE[None])[0])
    preferred = np.float32(np.sqrt(0.5))
    assert not np.allclose(velocity, [preferred, preferred], atol=0.1)  # it did avoid
    obs = random_crowds(np.random.default_rng(11), 100, 12, 1.0)
    assert same_bits(policy.act_batch(obs), policy._act_batch_numpy(obs))


def params_with(**values: float) -> bytes:
    """The default policy's packed parameters with some replaced (by _compiled.c's order)."""
    names = ["inv_time_step", "inv_time_horizon", "reach_sq", "max_neighbors", "radius_margin",
             "safety_space", "has_safety", "has_rotation", "cos", "sin", "lp3_limit"]  # fmt: skip
    packed = np.frombuffer(ORCAPolicy()._setup.compiled, dtype=np.float64).copy()
    for name, value in values.items():
        packed[names.index(name)] = value
    return packed.tobytes()


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("max_neighbors", 2.0**63),
        ("max_neighbors", 1e300),
        ("max_neighbors", -1.0),
        ("max_neighbors", 2.5),
        ("max_neighbors", np.nan),
        ("inv_time_step", 1e39),  # beyond float32: the cast to float would be undefined
        ("inv_time_step", 0.0),
        ("inv_time_horizon", np.inf),
        ("reach_sq", -1.0),
        ("reach_sq", np.nan),
        ("safety_space", -0.5),
        ("has_rotation", 0.5),
        ("cos", 2.0),
        ("lp3_limit", 0.5),
    ],
)
def test_the_loop_refuses_parameters_out_of_range_by_name(name: str, value: float) -> None:
    # the policy never packs these; a direct caller gets an error, never a cast out of range
    out = np.empty(2, dtype=np.float32)
    with pytest.raises(ValueError, match=rf"params\[{name}\]=.* must be"):
        orca_policy._compiled.act_rows(ONE, ONE.size, params_with(**{name: value}), out)


OVERFLOWING_WIDTHS = [2**62, 2**61 + 4, (2**63 - 1) // 4 + 1, 2**63 - 1, 9 + 5 * 10**6 + 5]
"""Widths 9 + 5k (and one beyond) whose byte count ``width * 4`` overflows Py_ssize_t (2**62
wraps to exactly 0), and the first width past ``MAX_OTHERS``."""


@pytest.mark.parametrize("width", OVERFLOWING_WIDTHS)
def test_a_width_whose_byte_count_overflows_is_not_taken(width: int) -> None:
    # width * sizeof(float) used to overflow: a heap-buffer-overflow read under ASan, a division
    # by zero (SIGFPE) in the normal build. Now the width is bounded before any arithmetic,
    # and the loop declines (the numpy path would name the width).
    params = ORCAPolicy()._setup.compiled
    out = np.empty(2, dtype=np.float32)
    assert orca_policy._compiled.act_rows(ONE, width, params, out) == -1  # flat buffer
    assert orca_policy._compiled.act_rows(ONE[None], width, params, out) == -1


def test_a_width_that_is_not_the_last_axis_is_refused() -> None:
    params = ORCAPolicy()._setup.compiled
    out = np.empty(2, dtype=np.float32)
    with pytest.raises(ValueError, match="width 19 differs from the observations' last axis 14"):
        orca_policy._compiled.act_rows(ONE[None], 19, params, out)
    # a flat buffer is rows of the given width: 14 floats are no whole row of 19
    assert orca_policy._compiled.act_rows(ONE, 19, params, out) == -1


def test_a_buffer_that_is_not_native_float32_is_not_taken() -> None:
    params = ORCAPolicy()._setup.compiled
    out = np.empty(2, dtype=np.float32)
    for buffer in (ONE.tobytes(), ONE.astype(">f4"), ONE.astype(np.float64), ONE.view(np.int32)):
        assert orca_policy._compiled.act_rows(buffer, ONE.size, params, out) == -1
    for bad_out in (np.empty(2, np.float64), bytearray(8), np.zeros(9, np.uint8)[1:].view("f4")):
        with pytest.raises(TypeError, match="out must be a writable, aligned float32"):
            orca_policy._compiled.act_rows(ONE, ONE.size, params, bad_out)


def misaligned(obs: np.ndarray) -> np.ndarray:
    """A copy of ``obs`` in a buffer one byte off float alignment (C-contiguous, float32)."""
    raw = np.zeros(obs.nbytes + 1, dtype=np.uint8)
    view = raw[1:].view(np.float32).reshape(obs.shape)
    view[...] = obs
    assert not view.flags.aligned and view.flags.c_contiguous
    return view


def test_misaligned_observations_have_the_numpy_bits() -> None:
    # C reads a float only at float alignment (UBSan reported a misaligned load): the policy
    # hands the loop an aligned copy, and the loop itself refuses a misaligned buffer
    policy = ORCAPolicy()
    obs = random_crowds(np.random.default_rng(12), 60, 5, 1.5)
    reference = policy._act_batch_numpy(obs)
    assert same_bits(policy.act_batch(misaligned(obs)), reference)
    assert same_bits(policy.act(misaligned(obs[7])), reference[7])
    out = np.empty((60, 2), dtype=np.float32)
    params = policy._setup.compiled
    assert orca_policy._compiled.act_rows(misaligned(obs), obs.shape[1], params, out) == -1


def test_too_many_others_are_refused_by_name() -> None:
    width = 9 + 5 * (orca_policy.MAX_OTHERS + 1)
    with pytest.raises(ValueError, match="width 9 \\+ 5k with 0 <= k <= 1000000"):
        ORCAPolicy().act_batch(np.zeros((0, width), dtype=np.float32))
