"""Hostile files: crafted run files, read by the commands that take them, are refused with one
line naming the file and the field, exit status 2, and nothing written.

A damaged file is caught by its checksum (``tests/files/test_faults.py``); these files pass
every checksum, because whoever crafted them recomputed it (``torch.save`` writes fresh
CRC-32s, :func:`crowdnav_pz.files.checked_json.write_json` a fresh ``sha256``). What stops them
is the check of every value read. ``docs/robustness.md`` ("Hostile files") lists the cases
and their outcomes.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch
from support import TINY_TRAIN, run_cli

from crowdnav_pz.agents.training.settings import MAX_COUNT
from crowdnav_pz.cli.main import main
from crowdnav_pz.files.checked_json import read_json, write_json

TINY = [*TINY_TRAIN, "--seed", "3"]
"""A tiny learning: 16 RL episodes, checkpoints every 4, 3 test episodes."""


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run (config.json, episodes.csv, checkpoint.pt, model.pt,
    evaluation.json)."""
    out = tmp_path_factory.mktemp("hostile") / "run"
    assert main(["train", *TINY, "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture
def run(finished: Path, tmp_path: Path) -> Path:
    """A fresh copy of :func:`finished` to craft files in."""
    return Path(shutil.copytree(finished, tmp_path / "run"))


@pytest.fixture
def unfinished(run: Path) -> Path:
    """The copy without its evaluation.json: ``train --resume`` restores its checkpoint."""
    (run / "evaluation.json").unlink()
    return run


def tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root``, by relative path (``{}`` when ``root`` does not exist)."""
    if not root.exists():
        return {}
    return {
        str(path.relative_to(root)): path.read_bytes()
        for path in sorted(root.rglob("*"))
        if path.is_file()
    }


def refused(
    argv: list[str], capsys: pytest.CaptureFixture[str], *watched: Path, names: tuple[str, ...]
) -> str:
    """``crowdnav-pz *argv`` exits 2 with one line on stderr (no traceback) naming every
    string of ``names``, and changes no file under any of ``watched`` (nor makes one)."""
    before = {folder: tree(folder) for folder in watched}
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.endswith("\n"), error
    assert "Traceback" not in error
    for name in names:
        assert name in error, (name, error)
    assert {folder: tree(folder) for folder in watched} == before
    return error


def craft_checkpoint(run: Path, change: Callable[[dict[str, Any]], None]) -> Path:
    """Apply ``change`` to ``run``'s checkpoint and save it back (fresh CRC-32s: only the
    values give it away)."""
    path = run / "checkpoint.pt"
    state = torch.load(path, map_location="cpu", weights_only=True)
    change(state)
    torch.save(state, path)
    return path


def craft_config(run: Path, change: Callable[[dict[str, Any]], None]) -> Path:
    """Apply ``change`` to ``run``'s config.json record and write it back with a fresh
    checksum."""
    path = run / "config.json"
    record = read_json(path)
    change(record)
    write_json(path, record)
    return path


def _nan_weight(state: dict[str, Any]) -> None:
    first = next(iter(state["network"]))
    state["network"][first] = torch.full_like(state["network"][first], math.nan)


def _set(*keys: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """A change that sets ``state[keys[0]][keys[1]]...`` to ``value``."""

    def change(state: dict[str, Any]) -> None:
        target = state
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value

    return change


CHECKPOINT_CASES: dict[str, tuple[Callable[[dict[str, Any]], None], str]] = {
    "rng a string": (_set("rng", value="x"), "rng='x' must be a numpy generator's state"),
    "rng another generator": (
        _set("rng", value={"bit_generator": "MT19937", "state": {"key": [], "pos": 0}}),
        "rng is not this run's generator",
    ),
    # FOUND by test_readers_fuzz (fixed): an OverflowError from numpy escaped
    "rng state negative": (
        _set("rng", "state", "state", value=-1),
        "rng is not this run's generator (Python integer -1 out of bounds for uint64)",
    ),
    "rng uinteger negative": (
        _set("rng", "uinteger", value=-1),
        "rng is not this run's generator",
    ),
    "memory None": (_set("memory", value=None), "memory must be the replay memory's state"),
    "learner None": (_set("learner", value=None), "learner must be the optimiser's state"),
    "episode 10**12": (_set("episode", value=10**12), "episode=1000000000000 must be >= 0"),
    "episode -7": (_set("episode", value=-7), "episode=-7 must be >= 0 and <= 16"),
    "episode a string": (_set("episode", value="16"), "episode='16' must be an integer"),
    "episode short of the run's": (
        _set("episode", value=12),
        "episode=12 after RL must be the run's 16",
    ),
    "phase unknown": (_set("phase", value=7), "phase=7 is unknown"),
    # FOUND by test_readers_fuzz (fixed): a tensor compared to the format was a RuntimeError
    "format an empty tensor": (
        _set("format", value=torch.zeros(0)),
        "checkpoint format tensor([]) is not supported",
    ),
    "phase a tensor": (_set("phase", value=torch.ones(2)), "phase=tensor([1., 1.]) is unknown"),
    "NaN network weights": (_nan_weight, "network["),
    "infinite learning rate": (
        _set("learner", "learning_rate", value=math.inf),
        "learner.learning_rate=inf must be a finite number",
    ),
    "memory beyond capacity": (
        _set("memory", "size", value=10**9),
        "memory: size=1000000000 and position=",
    ),
    "memory count negative": (
        _set("memory", "position", value=-1),
        "memory.position=-1 must be an integer >= 0",
    ),
    "shaper None": (_set("shaper", value=None), "shaper=NoneType must be a shaper's state"),
    "humans not a list": (_set("humans", value="x"), "humans must be a list of learner states"),
    "rows not text": (_set("rows", value=[1, 2]), "its episode rows are not CSV text"),
    "missing field": (lambda state: state.pop("network"), "missing fields"),
}
"""Crafted checkpoint.pt values (each with fresh CRC-32s) and what the refusal says."""


@pytest.mark.parametrize("case", CHECKPOINT_CASES, ids=list(CHECKPOINT_CASES))
def test_a_crafted_checkpoint_is_refused_naming_its_field(
    unfinished: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    change, message = CHECKPOINT_CASES[case]
    path = craft_checkpoint(unfinished, change)
    argv = ["train", *TINY, "--out", str(unfinished), "--resume", "--no-progress"]
    error = refused(argv, capsys, unfinished, names=(str(path), message))
    assert "NaN" in error if case == "NaN network weights" else True


def test_a_checkpoint_whose_rows_miss_episodes_is_refused(
    unfinished: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def drop_rows(state: dict[str, Any]) -> None:
        state["rows"] = "".join(state["rows"].splitlines(keepends=True)[:5])  # 4 of 16 rows

    path = craft_checkpoint(unfinished, drop_rows)
    argv = ["train", *TINY, "--out", str(unfinished), "--resume", "--no-progress"]
    refused(argv, capsys, unfinished, names=(str(path), "4 episode row(s) for episode=16"))


def test_the_untouched_copy_resumes(unfinished: Path) -> None:
    """The harness itself: the same copy, uncrafted, resumes to its evaluation."""
    assert main(["train", *TINY, "--out", str(unfinished), "--resume", "--no-progress"]) == 0
    assert (unfinished / "evaluation.json").is_file()


def test_nan_weights_in_model_pt_are_refused_by_every_reader(
    run: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    model = run / "model.pt"
    weights = torch.load(model, weights_only=True)
    name = next(iter(weights))
    weights[name] = torch.full_like(weights[name], math.nan)
    torch.save(weights, model)
    names = (str(model), f"weights[{name!r}] holds NaN or infinite values")
    refused(["evaluate", str(run), "--no-progress"], capsys, run, names=names)
    out = tmp_path / "replay"
    refused(["record", str(run), "--out", str(out)], capsys, run, out, names=names)
    assert not out.exists()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("test_episodes", 10**30, f"test_episodes={10**30} must be >= 1 and <= {MAX_COUNT}"),
        ("episodes", 10**12, f"episodes={10**12} must be >= 0 and <= {MAX_COUNT}"),
        ("episodes", -7, "episodes=-7 must be >= 0"),
        ("il_epochs", 2.5, "il_epochs=2.5 must be an integer"),
        ("shaping_options", {"bogus": 1}, "shaping option 'bogus' is unknown for method 'none'"),
    ],
)
def test_a_crafted_config_is_refused_by_evaluate_and_record(
    run: Path,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    field: str,
    value: Any,
    message: str,
) -> None:
    path = craft_config(run, _set("train", field, value=value))
    names = (str(path), message)
    refused(["evaluate", str(run), "--no-progress"], capsys, run, names=names)
    out = tmp_path / "replay"
    refused(["record", str(run), "--out", str(out)], capsys, run, out, names=names)
    assert not out.exists()


@pytest.mark.parametrize("shape", ["list", "object"])
def test_a_config_nested_200000_deep_is_refused(
    run: Path, capsys: pytest.CaptureFixture[str], shape: str
) -> None:
    depth = 200_000
    text = "[" * depth + "]" * depth if shape == "list" else '{"a":' * depth + "1" + "}" * depth
    path = run / "config.json"
    path.write_text(text)
    names = (str(path), "not a readable JSON file", "nested")
    refused(["evaluate", str(run), "--no-progress"], capsys, run, names=names)
    refused(["train", *TINY, "--out", str(run), "--resume", "--no-progress"], capsys, run,
            names=names)  # fmt: skip


def test_a_checksummed_config_nested_past_the_limit_is_refused(
    run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    nested: Any = 1
    for _ in range(100):  # deeper than read_json's 64, shallow enough to write and checksum
        nested = [nested]
    path = craft_config(run, _set("extra", value=nested))
    names = (str(path), "nested 101 levels deep; at most 64")
    refused(["evaluate", str(run), "--no-progress"], capsys, run, names=names)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_set("success_rate", value="x"), "success_rate='x' must be a finite number"),
        (_set("collision_rate", value=1.5), "collision_rate=1.5 must be in [0, 1]"),
        (_set("total_reward", value=None), "total_reward=None must be a finite number"),
        (lambda record: record.pop("navigation_time"), "navigation_time=None must be a finite"),
        (_set("episodes", value=10**30), f"episodes={10**30} must be >= 1 and <= {MAX_COUNT}"),
        (_set("navigation_time_success", value=[]), "must be a finite number or null"),
        (_set("humans", value={"human_0": 3}), "humans.human_0=3 must be the human's metrics"),
    ],
)
def test_a_crafted_evaluation_is_refused_by_train_resume(
    run: Path, capsys: pytest.CaptureFixture[str], change: Callable, message: str
) -> None:
    """A finished run's ``train --resume`` prints its stored evaluation: a crafted one was a
    format error naming neither the file nor the field."""
    path = run / "evaluation.json"
    record = read_json(path)
    change(record)
    write_json(path, record)
    argv = ["train", *TINY, "--out", str(run), "--resume", "--no-progress"]
    refused(argv, capsys, run, names=(str(path), message))


def _hostile(run: Path, kind: str) -> Path:
    """Make ``run`` hostile in one way; returns the crafted file."""
    if kind == "checkpoint rng":
        (run / "evaluation.json").unlink()
        return craft_checkpoint(run, _set("rng", value="x"))
    if kind == "checkpoint episode":
        (run / "evaluation.json").unlink()
        return craft_checkpoint(run, _set("episode", value=10**12))
    if kind == "model NaN":
        model = run / "model.pt"
        weights = torch.load(model, weights_only=True)
        weights = {name: torch.full_like(value, math.nan) for name, value in weights.items()}
        torch.save(weights, model)
        return model
    if kind == "config deep":
        (run / "config.json").write_text("[" * 200_000 + "]" * 200_000)
        return run / "config.json"
    if kind == "config shaping":
        return craft_config(run, _set("train", "shaping_options", value={"bogus": 1}))
    raise AssertionError(kind)


@pytest.mark.parametrize(
    ("command", "kind"),
    [
        ("train", "checkpoint rng"),
        ("train", "checkpoint episode"),
        ("train", "config deep"),
        ("evaluate", "model NaN"),
        ("evaluate", "config shaping"),
        ("record", "config deep"),
        ("record", "model NaN"),
        ("diagnose", "config shaping"),
        ("inspect", "rrd"),
    ],
)
def test_a_command_on_a_hostile_run_folder_exits_2_with_one_line(
    run: Path, tmp_path: Path, command: str, kind: str
) -> None:
    """The installed command in its own process, as a user runs it: exit 2, one line on
    stderr naming the file, no traceback, no file written or changed."""
    out = tmp_path / "out"
    if kind == "rrd":
        crafted = tmp_path / "replay.rrd"
        crafted.write_bytes(b"RRF2" + bytes(range(256)) * 4)  # rerun's magic, then garbage
        argv = ["inspect", str(tmp_path)]  # a record folder: its replay.rrd
    else:
        crafted = _hostile(run, kind)
        argv = {
            "train": ["train", *TINY, "--out", str(run), "--resume", "--no-progress"],
            "evaluate": ["evaluate", str(run), "--no-progress"],
            "record": ["record", str(run), "--out", str(out)],
            "diagnose": ["diagnose", str(run), "--out", str(out)],
        }[command]
    before = tree(tmp_path)
    result = run_cli(*argv)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.startswith(f"crowdnav-pz {command}: error: {crafted}"), result.stderr
    assert tree(tmp_path) == before and not out.exists()
