"""Damaged and crafted ``.rrd`` files: reading one never aborts and never accepts a bad value.

rerun's reader panics (SIGABRT, which Python cannot catch) on some damaged files; the file is
decoded in a child process (``viz/rrd_decode.py``) so that such a panic is one ``ValueError``
naming the file. Every value ``inspect`` reads is checked: a crafted file holding ``inf``, a
list where one value belongs, an unknown outcome or a negative count is refused, naming the
entity, the row and the field. ``docs/robustness.md`` ("Hostile files") has the figures.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun as rr
from rerun import any_batch_value

import crowdnav_pz.viz.rrd as rrd
from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.cli.main import main
from crowdnav_pz.viz.recorder import OUTCOMES
from crowdnav_pz.viz.rrd import EpisodeSummary, inspect_recording, recorded_env

FLIPS, OVERWRITES = (int(n) for n in os.environ.get("CROWDNAV_PZ_DAMAGE", "24,8").split(","))
"""Random one-bit flips of a real recording (the issue's probe counted 2 aborts in 120), and
random runs of 1 to 16 random bytes written over it. Each read is a child process (about 2 s):
CI runs 24 and 8; ``CROWDNAV_PZ_DAMAGE=120,40 pytest tests/viz/test_hostile_recordings.py``
gives the figures of docs/robustness.md (4 to 8 minutes)."""


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two recorded episodes of the paper's world (an ORCA robot): about 200 KB."""
    path = tmp_path_factory.mktemp("hostile_rrd") / "two.rrd"
    orca = ORCAPolicy()
    with recorded_env(parallel_env(), path) as env:
        for seed in (3, 4):
            play_episode(env, lambda observation, _: orca.act(observation), orca, seed)
    return path


def _outcome(path: Path) -> str:
    """``read`` (a clean parse, every value in range), ``crashed`` (the reader died: one
    ValueError naming the signal) or ``refused`` (one ValueError); anything else escapes and
    fails the test."""
    try:
        summaries = inspect_recording(path)
    except ValueError as error:
        text = str(error)
        assert text.startswith(f"{path}: ") and "\n" not in text, text
        return "crashed" if "the reader crashed" in text else "refused"
    for summary in summaries:
        assert isinstance(summary, EpisodeSummary) and summary.outcome in OUTCOMES
        assert 0 <= summary.episode < 2**63 and 0 <= summary.subgoals_achieved < 2**63
        assert summary.min_separation is None or math.isfinite(summary.min_separation)
    return "read"


@pytest.mark.slow
def test_random_damage_is_read_or_refused_never_a_crash(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = recording.read_bytes()
    rng = np.random.default_rng(25)
    counts: dict[str, Counter[str]] = {"bit flips": Counter(), "byte overwrites": Counter()}
    for k in range(FLIPS + OVERWRITES):
        damaged = bytearray(data)
        if k < FLIPS:
            kind = "bit flips"
            damaged[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        else:
            kind = "byte overwrites"
            length = int(rng.integers(1, 17))
            start = int(rng.integers(len(data) - length))
            damaged[start : start + length] = rng.integers(0, 256, length, dtype=np.uint8).tobytes()
        path = tmp_path / f"damaged_{k}.rrd"
        path.write_bytes(bytes(damaged))
        counts[kind][_outcome(path)] += 1
        path.unlink()
    assert sum(counts["bit flips"].values()) == FLIPS
    assert sum(counts["byte overwrites"].values()) == OVERWRITES
    with capsys.disabled():  # the figures docs/robustness.md quotes
        print(f"\n{len(data)} bytes: " + "; ".join(f"{k} {dict(v)}" for k, v in counts.items()))


@pytest.mark.parametrize("cut", [0, 1, 7, 100, 5000, -1000, -1])
def test_a_truncated_recording_is_read_or_refused(recording: Path, tmp_path: Path, cut: int):
    path = tmp_path / "cut.rrd"
    path.write_bytes(recording.read_bytes()[:cut])
    assert _outcome(path) in ("read", "refused")


def test_a_reader_killed_by_a_signal_is_one_error_naming_the_file_and_the_panic(
    recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What a Rust panic does to the child (abort, SIGABRT), imitated exactly."""
    message = "thread 'main' panicked at arrow-ipc/src/convert.rs:1:\nnot implemented: Type NONE\n"
    panic = f"import os, sys; sys.stderr.write({message!r}); sys.stderr.flush(); os.abort()"
    monkeypatch.setattr(rrd, "decoder_command", lambda path: [sys.executable, "-c", panic])
    with pytest.raises(ValueError) as refused:
        inspect_recording(recording)
    assert str(refused.value) == (
        f"{recording}: not a readable crowdnav-pz recording (the reader crashed: SIGABRT: "
        "not implemented: Type NONE)"
    )


def test_a_reader_that_writes_garbage_or_fails_is_one_error(
    recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for code, message in [
        ("print('[' * 100000)", "the reader's output is not a decoded recording"),
        ("print('{\"entities\": [1]}')", "the reader's output is not a table of chunks"),
        ("raise SystemExit(3)", "the reader failed with exit status 3"),
    ]:
        monkeypatch.setattr(rrd, "decoder_command", lambda path, c=code: [sys.executable, "-c", c])
        with pytest.raises(ValueError, match="^" + str(recording)) as refused:
            inspect_recording(recording)
        assert message in str(refused.value)


# ---------------------------------------------------------------------- crafted values
@pytest.fixture(autouse=True)
def fresh_value_types(monkeypatch: pytest.MonkeyPatch) -> None:
    """rerun keeps the first type logged under an ``AnyValues`` name for the whole process
    (``subgoals_achieved`` as int64 after a real recording); each test starts afresh."""
    monkeypatch.setattr(any_batch_value, "ANY_VALUE_TYPE_REGISTRY", any_batch_value.TypeRegistry())


def _craft(path: Path, episode: int = 0, **values: Any) -> Path:
    """A recording of one ``episodes`` row holding ``values`` (rerun's ``AnyValues``) and one
    ``metrics/d_min`` row, both of episode ``episode``; a value rerun would drop (with a
    warning) is an error here."""
    stream = rr.RecordingStream("crowdnav-pz")
    stream.save(str(path))
    indexes = [rr.TimeColumn("episode", sequence=[episode]), rr.TimeColumn("step", sequence=[3])]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        columns = rr.AnyValues.columns(**values)
    stream.send_columns("metrics/d_min", indexes=indexes, columns=rr.Scalars.columns(scalars=[0.5]))
    stream.send_columns("episodes", indexes=indexes, columns=columns)
    stream.flush()
    stream.disconnect()
    return path


CRAFTED: dict[str, tuple[dict[str, Any], str]] = {
    "subgoals inf": (
        {"subgoals_achieved": np.array([np.inf])},
        "subgoals_achieved=inf must be an integer >= 0 and <= 9223372036854775807",
    ),
    "subgoals 2.0": ({"subgoals_achieved": np.array([2.0])}, "subgoals_achieved=2.0 must be"),
    "subgoals [[]]": ({"subgoals_achieved": [[]]}, "subgoals_achieved=[] must hold exactly one"),
    "subgoals -3": ({"subgoals_achieved": [-3]}, "subgoals_achieved=-3 must be >= 0"),
    "outcome [[]]": ({"outcome": [[]]}, "outcome=[] must hold exactly one value"),
    "outcome two": ({"outcome": [["success", "collision"]]}, "must hold exactly one value"),
    "outcome unknown": ({"outcome": ["won"]}, "outcome=['won'] is unknown; accepted: success"),
    "no subgoals column": ({"subgoals_achieved": None}, "episodes has columns of different"),
}
"""Crafted ``episodes`` values (the others valid: outcome success, 1 subgoal) and the refusal."""


@pytest.mark.parametrize("case", CRAFTED, ids=list(CRAFTED))
def test_a_crafted_value_is_refused_naming_the_entity_row_and_field(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    changed, message = CRAFTED[case]
    values = {"outcome": ["success"], "subgoals_achieved": [1], **changed}
    values = {name: value for name, value in values.items() if value is not None}
    path = _craft(tmp_path / "crafted.rrd", **values)
    with pytest.raises(ValueError) as refused:
        inspect_recording(path)
    assert str(refused.value).startswith(f"{path}: episodes")
    assert message in str(refused.value)
    before = sorted(tmp_path.iterdir())
    assert main(["inspect", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and message in error and str(path) in error
    assert sorted(tmp_path.iterdir()) == before


def test_the_crafted_recording_with_valid_values_is_read(tmp_path: Path) -> None:
    """The harness itself: the same recording with valid values is read back."""
    path = _craft(tmp_path / "valid.rrd", outcome=["success"], subgoals_achieved=[2**63 - 1])
    read = EpisodeSummary(0, steps=1, outcome="success", min_separation=0.5,
                          subgoals_achieved=2**63 - 1)  # fmt: skip
    assert inspect_recording(path) == [read]


TABLES: dict[str, tuple[dict[str, Any], str]] = {
    "outcome inf": ({"outcome": [[math.inf]]}, "outcome=[inf] is unknown"),
    "subgoals [[[]]]": ({"subgoals_achieved": [[[]]]}, "subgoals_achieved=[] must be an integer"),
    "subgoals 10**30": ({"subgoals_achieved": [[10**30]]}, f"subgoals_achieved={10**30} must be"),
    "subgoals True": ({"subgoals_achieved": [[True]]}, "subgoals_achieved=True must be"),
    "episode inf": ({"episode": [math.inf]}, "episode=inf must be an integer"),
    "episode -1": ({"episode": [-1]}, "episode=-1 must be >= 0"),
    "outcome a dict": ({"outcome": [[{"$repr": "x"}]]}, "is unknown"),
}
"""Values rerun would not write but a forged file's decoder output could hold: the checks of
``inspect_recording`` on the decoded table itself."""


@pytest.mark.parametrize("case", TABLES, ids=list(TABLES))
def test_a_decoded_table_with_a_bad_value_is_refused(
    monkeypatch: pytest.MonkeyPatch, case: str
) -> None:
    changed, message = TABLES[case]
    episodes = {"episode": [0], "outcome": [["success"]], "subgoals_achieved": [[1]], **changed}
    table = {
        "episodes": [episodes],
        "metrics/d_min": [{"episode": [0], "Scalars:scalars": [[0.5]]}],
    }
    monkeypatch.setattr(rrd, "read_columns", lambda path: table)
    with pytest.raises(ValueError, match=r"^x\.rrd: episodes row 0: ") as refused:
        inspect_recording("x.rrd")
    assert message in str(refused.value)


@pytest.mark.parametrize(
    ("scalars", "message"),
    [([["x"]], "must hold one number"), ([[]], "must hold exactly one value"),
     ([[0.5, 0.6]], "must hold exactly one value"), ([[True]], "must hold one number")],
)  # fmt: skip
def test_a_bad_separation_is_refused(
    monkeypatch: pytest.MonkeyPatch, scalars: list, message: str
) -> None:
    table = {
        "episodes": [{"episode": [0], "outcome": [["success"]], "subgoals_achieved": [[1]]}],
        "metrics/d_min": [{"episode": [0], "Scalars:scalars": scalars}],
    }
    monkeypatch.setattr(rrd, "read_columns", lambda path: table)
    with pytest.raises(ValueError, match=r"^x\.rrd: metrics/d_min row 0: ") as refused:
        inspect_recording("x.rrd")
    assert message in str(refused.value)
