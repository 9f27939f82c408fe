"""Fuzz ORCAPolicy's compiled loop against the numpy kernels, meant to run under ASan/UBSan.

Run by ``scripts/sanitize_orca.sh``, which builds ``agents/policies/orca/_compiled.c`` with
``-fsanitize=address,undefined`` into a temporary folder and starts this script with
``LD_PRELOAD`` of libasan; this script loads that build in place of the installed one
(``--module PATH``) and checks, with hypothesis drawing the inputs:

* ``policy``: random parameters (``max_neighbors`` 0..40 and the 10000 maximum, every
  range end of the times, ``neighbor_dist``, ``safety_space``, the tie break) and random
  observation batches (0..12 rows of 0..40 others, beyond the loop's 32 stack lines; values
  from a crowd, from the whole float32 range, subnormals, zeros, agents on top of each other,
  a few invalid rows), in aligned, misaligned and strided buffers: ``act_batch`` and ``act``
  give the numpy path's bits (NaN only where numpy has NaN), or the same ValueError;
* ``raw``: ``_compiled.act_rows`` called directly with hostile arguments (any width up to
  2**63 - 1, any float64 in any parameter slot, buffers of every size, type, offset and
  rank, wrong ``out`` buffers): it returns a row count or -1, or raises TypeError /
  ValueError / OverflowError, and never reads or writes out of bounds (ASan would abort).

Prints one JSON line: examples per check, rows decided, NaN results, mismatches, seconds.
Exit status 1 on a mismatch (the sanitizers themselves abort the process on a finding).

    python scripts/sanitize_orca_fuzz.py --module /tmp/x/_compiled.cpython-311-x86_64-linux-gnu.so
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.policies.orca import policy as orca_policy

COUNTS: dict[str, int] = {"policy": 0, "raw": 0, "rows": 0, "nan_rows": 0, "refused": 0}
MISMATCHES: list[str] = []

PARAMETERS = st.fixed_dictionaries(
    {},
    optional={
        "max_neighbors": st.one_of(st.integers(0, 40), st.just(10_000)),
        "neighbor_dist": st.sampled_from([1e-30, 0.5, 2.0, 10.0, 1e6]),
        "time_horizon": st.sampled_from([1e-6, 0.1, 5.0, 1e6]),
        "time_step": st.sampled_from([1e-6, 0.25, 60.0, 1e6]),
        "safety_space": st.sampled_from([0.0, 0.05, 1e4]),
        "tie_break_angle": st.sampled_from([0.0, 1e-6, 1e-3]),
    },
)

CROWD = st.floats(-5.0, 5.0, width=32)
ANY_FLOAT32 = st.floats(width=32, allow_nan=False, allow_infinity=False, allow_subnormal=True)
VALUES = st.one_of(CROWD, CROWD, CROWD, ANY_FLOAT32, st.sampled_from([0.0, -0.0, 0.3, 1.0]))


@st.composite
def observations(draw: st.DrawFn) -> np.ndarray:
    """A (B, 9 + 5k) float32 batch: mostly valid rows, some agents stacked on each other,
    at times an invalid row (negative radius or v_pref, NaN, inf)."""
    batch = draw(st.integers(0, 12))
    others = draw(st.sampled_from([0, 1, 2, 3, 5, 10, 31, 32, 33, 40]))
    width = 9 + 5 * others
    flat = draw(st.lists(VALUES, min_size=batch * width, max_size=batch * width))
    obs = np.array(flat, dtype=np.float32).reshape(batch, width)
    if batch:
        obs[:, 4] = np.abs(obs[:, 4])
        obs[:, 7] = np.abs(obs[:, 7])
        obs[:, 13::5] = np.abs(obs[:, 13::5])
        if others and draw(st.booleans()):  # a neighbour exactly on the agent: w = 0
            obs[0, 9:14] = obs[0, 0:5]
        if others > 1 and draw(st.booleans()):  # two neighbours at the same distance
            obs[:, 14:19] = obs[:, 9:14]
        if draw(st.integers(0, 9)) == 0:
            row = draw(st.integers(0, batch - 1))
            column = draw(st.sampled_from([0, 4, 7, width - 1]))
            obs[row, column] = draw(st.sampled_from([np.nan, np.inf, -1.0]))
    return obs


def laid_out(obs: np.ndarray, layout: str) -> np.ndarray:
    """``obs`` in another memory layout holding the same values."""
    if layout == "misaligned":
        raw = np.zeros(obs.nbytes + 1, dtype=np.uint8)
        view = raw[1:].view(np.float32).reshape(obs.shape)
        view[...] = obs
        return view
    if layout == "strided":
        return np.repeat(obs, 2, axis=-1)[..., ::2]
    return obs


def same_or_nan(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bits, or NaN in both at the same places (a NaN's payload may differ)."""
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    nan = np.isnan(a)
    return bool((nan == np.isnan(b)).all()) and a[~nan].tobytes() == b[~nan].tobytes()


def outcome(call: object) -> tuple[str, np.ndarray | None]:
    """``('ok', velocities)`` or ``('ValueError: ...', None)``."""
    try:
        return "ok", call()  # type: ignore[operator]
    except ValueError as error:
        return f"ValueError: {error}", None


def check_policy(params: dict, obs: np.ndarray, layout: str) -> None:
    """The compiled path (through the policy) against the numpy path on the same values."""
    COUNTS["policy"] += 1
    policy = ORCAPolicy(**params)
    with np.errstate(all="ignore"):  # extreme states overflow in both paths alike
        reference = outcome(lambda: policy._act_batch_numpy(obs))
        compiled = outcome(lambda: policy.act_batch(laid_out(obs, layout)))
        singles = [outcome(lambda row=row: policy.act(laid_out(row, layout))) for row in obs[:3]]
    if reference[0] != "ok":
        COUNTS["refused"] += 1
        if compiled[0] != reference[0]:
            MISMATCHES.append(f"policy {params} {layout}: {compiled[0]} vs {reference[0]}")
        return
    velocity = reference[1]
    assert velocity is not None
    COUNTS["rows"] += len(obs)
    COUNTS["nan_rows"] += int(np.isnan(velocity).any(axis=1).sum())
    if compiled[0] != "ok" or not same_or_nan(compiled[1], velocity):
        MISMATCHES.append(f"policy {params} {layout}: {obs.tolist()!r}")
    for index, (status, single) in enumerate(singles):
        if status != "ok" or not same_or_nan(single, velocity[index]):
            MISMATCHES.append(f"act {params} {layout} row {index}: {obs[index].tolist()!r}")


WIDTHS = st.one_of(
    st.integers(-10, 300),
    st.sampled_from([2**31, 2**32 + 4, 2**61 + 4, 2**62, (2**63 - 1) // 4 + 1, 2**63 - 1]),
    st.integers(-(2**63), 2**63 - 1),
    st.integers(9 + 5 * 10**6 - 5, 9 + 5 * 10**6 + 10),
)
SLOT_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1.0, -1.0, 0.5, 2.0**63, 2.0**64, 1e39, 10_000.0, 10_001.0]),
)


@st.composite
def raw_arguments(draw: st.DrawFn) -> tuple[object, int, bytes, object]:
    """Arguments for a direct ``act_rows`` call, valid or not in every part."""
    packed = np.frombuffer(ORCAPolicy()._setup.compiled, dtype=np.float64).copy()
    for slot in draw(st.lists(st.integers(0, packed.size - 1), max_size=3)):
        packed[slot] = draw(SLOT_VALUES)
    params = packed.tobytes()
    if draw(st.integers(0, 9)) == 0:
        params = params[: draw(st.integers(0, len(params) - 1))]
    count = draw(st.integers(0, 400))
    obs = np.array(draw(st.lists(VALUES, min_size=count, max_size=count)), dtype=np.float32)
    kind = draw(st.sampled_from(["flat", "rows", "misaligned", "bytes", "float64", "2d-wrong"]))
    width = draw(WIDTHS)
    buffer: object = obs
    if kind == "rows" and count and width > 0 and count % width == 0:
        buffer = obs.reshape(-1, width)
    elif kind == "misaligned":
        buffer = laid_out(obs[None], "misaligned")[0]
    elif kind == "bytes":
        buffer = obs.tobytes()
    elif kind == "float64":
        buffer = obs.astype(np.float64)
    elif kind == "2d-wrong" and count:
        buffer = obs[None]
    out_size = draw(st.integers(0, 200))
    out_kind = draw(st.sampled_from(["float32", "float32", "float64", "misaligned", "readonly"]))
    out: object = np.empty(out_size, dtype=np.float32)
    if out_kind == "float64":
        out = np.empty(out_size, dtype=np.float64)
    elif out_kind == "misaligned":
        out = np.zeros(out_size * 4 + 1, dtype=np.uint8)[1:].view(np.float32)
    elif out_kind == "readonly":
        out = np.empty(out_size, dtype=np.float32).tobytes()
    return buffer, width, params, out


def check_raw(arguments: tuple[object, int, bytes, object]) -> None:
    """A hostile direct call returns a count or -1, or raises a clean error."""
    COUNTS["raw"] += 1
    try:
        with np.errstate(all="ignore"):
            result = orca_policy._compiled.act_rows(*arguments)
    except (TypeError, ValueError, OverflowError, BufferError):
        return
    if not isinstance(result, int) or result < -1:
        MISMATCHES.append(f"raw: act_rows returned {result!r}")


def load(path: Path) -> ModuleType:
    """The sanitized build at ``path``, installed as the policy's compiled loop."""
    spec = importlib.util.spec_from_file_location(
        "crowdnav_pz.agents.policies.orca._compiled", path
    )
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    orca_policy._compiled = module
    return module


def main(argv: list[str] | None = None) -> int:
    """Run both checks and print the JSON summary; exit status 1 on a mismatch."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--module", type=Path, help="the sanitized _compiled build to load")
    parser.add_argument("--examples", type=int, default=2000, help="examples per check")
    parser.add_argument("--seed", type=int, default=0, help="hypothesis seed")
    args = parser.parse_args(argv)
    module = load(args.module) if args.module else orca_policy._compiled
    if module is None:
        print("the compiled loop is not built", file=sys.stderr)
        return 1
    config = settings(
        max_examples=args.examples,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )

    @seed(args.seed)
    @config
    @given(PARAMETERS, observations(), st.sampled_from(["aligned", "misaligned", "strided"]))
    def fuzz_policy(params: dict, obs: np.ndarray, layout: str) -> None:
        check_policy(params, obs, layout)

    @seed(args.seed)
    @config
    @given(raw_arguments())
    def fuzz_raw(arguments: tuple[object, int, bytes, object]) -> None:
        check_raw(arguments)

    start = time.perf_counter()
    fuzz_policy()
    fuzz_raw()
    summary = {
        "module": str(Path(module.__file__).name),
        **COUNTS,
        "mismatches": len(MISMATCHES),
        "seconds": round(time.perf_counter() - start, 1),
    }
    for line in MISMATCHES[:20]:
        print(line, file=sys.stderr)
    print(json.dumps(summary))
    return 1 if MISMATCHES else 0


if __name__ == "__main__":
    sys.exit(main())
