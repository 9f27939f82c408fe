"""Crashes and damage: SIGKILL and SIGINT at exact points, damaged files, a full disk.

Each kill is armed through ``CROWDNAV_PZ_FAULT`` (see :mod:`crowdnav_pz.files.faults`), so it
happens at the same place in every run: no test depends on timing. Every killed run is then
finished with ``--resume`` and compared byte for byte with an uninterrupted run.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import shutil
import signal
import struct
import subprocess
import time
import zipfile
from pathlib import Path

import pytest
from support import TINY_TRAIN, run_cli

from crowdnav_pz.agents.training import rundir
from crowdnav_pz.agents.training.rundir import read_torch, write_torch
from crowdnav_pz.cli.main import main
from crowdnav_pz.files.checked_json import read_json, write_json
from crowdnav_pz.files.faults import ENV_VAR, fault_point, parse_fault
from crowdnav_pz.viz.rrd import inspect_recording

TINY = [*TINY_TRAIN, "--seed", "3"]
"""Train: 2 imitation epochs, 16 RL episodes, checkpoints after RL episodes 0, 4, 8, 12, 16."""
EXPERIMENT = [
    "--methods", "none,dta", "--learnings", "1", "--il-episodes", "3", "--episodes", "6",
    "--test-episodes", "2", "--workers", "1", "--window", "3",
]  # fmt: skip
"""Reproduce: two learnings (CADRL, DTA) run one after the other by one worker process."""


def _run(command: list[str], fault: str | None = None) -> subprocess.CompletedProcess:
    """``crowdnav-pz *command --no-progress`` in a new session (``killgroup`` kills only it)."""
    return run_cli(*command, "--no-progress", fault=fault)


def _files(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (recordings aside), by relative path."""
    return {
        str(path.relative_to(root)): path.read_bytes()
        for path in sorted(root.rglob("*"))
        if path.is_file() and path.suffix != ".rrd"
    }


def _recordings(run: Path) -> dict[str, list[tuple]]:
    """Per recording file: its episodes' (episode, steps, outcome, separation, subgoals)."""
    folder = run / "recordings"
    return {
        path.name: [dataclasses.astuple(s) for s in inspect_recording(path)]
        for path in sorted(folder.iterdir())
    }


def _episodes(recordings: dict[str, list[tuple]]) -> list[tuple]:
    """Every recorded episode, whichever file holds it."""
    return sorted(episode for episodes in recordings.values() for episode in episodes)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted tiny training run, recording every RL episode."""
    out = tmp_path_factory.mktemp("faults") / "reference"
    result = _run(["train", *TINY, "--record-every", "1", "--out", str(out)])
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def experiment(tmp_path_factory) -> Path:
    """An uninterrupted tiny experiment."""
    out = tmp_path_factory.mktemp("faults") / "experiment"
    result = _run(["reproduce", *EXPERIMENT, "--out", str(out)])
    assert result.returncode == 0, result.stderr
    return out


# ---------------------------------------------------------------------- the fault points
def test_fault_specs_parse_and_bad_ones_are_refused():
    assert parse_fault("write:checkpoint.pt@3") == ("write:checkpoint.pt", 3, "kill")
    assert parse_fault("rl.episode@2:killgroup") == ("rl.episode", 2, "killgroup")
    for text, message in [
        ("rl.episode", "must look like"),
        ("rl.episode@0", "n=0 must be >= 1"),
        ("rl.episode@x", "n='x' must be an integer"),
        ("rl.episode@1:boom", "action 'boom' must be one of"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_fault(text)


def test_an_armed_point_fires_on_its_nth_arrival_only(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "test.point@3:enospc")
    monkeypatch.setattr("crowdnav_pz.files.faults._hits", {})
    fault_point("other.point")
    fault_point("test.point")
    fault_point("test.point")
    with pytest.raises(OSError) as raised:
        fault_point("test.point")
    assert raised.value.errno == errno.ENOSPC
    fault_point("test.point")  # the 4th arrival: nothing


# ---------------------------------------------------------------------- SIGKILL of train
@pytest.mark.parametrize(
    ("fault", "during"),
    [
        ("write:config.json@1", "the first write, of config.json"),
        ("imitation.epoch@2", "imitation"),
        ("rl.episode@7", "RL, three episodes after a checkpoint"),
        ("write:checkpoint.pt@3", "the checkpoint write after RL episode 8"),
        ("write:rl_episodes_000004.rrd@1", "the recording of RL episodes 4..7"),
        ("write:model.pt@1", "the final model write"),
        ("evaluation.episode@2", "evaluation"),
        ("write:evaluation.json@1", "the evaluation write"),
    ],
)
def test_sigkill_of_train_then_resume_gives_the_same_bytes(reference, tmp_path, fault, during):
    out = tmp_path / "killed"
    command = ["train", *TINY, "--record-every", "1", "--out", str(out)]
    killed = _run(command, fault)
    assert killed.returncode == -signal.SIGKILL, (during, killed.stderr)
    assert not (out / "evaluation.json").exists()
    if fault.startswith("write:") and not fault.endswith(".rrd@1"):
        name = fault.removeprefix("write:").split("@")[0]
        assert list(out.glob(f".{name}.*.tmp")), "killed after the write, before the rename"
    resumed = _run([*command, "--resume"])
    assert resumed.returncode == 0, resumed.stderr
    assert _files(out) == _files(reference)  # no stale temporary file either
    assert _recordings(out) == _recordings(reference)
    assert not list(out.rglob("*.tmp"))


# ---------------------------------------------------------------------- SIGKILL of reproduce
@pytest.mark.parametrize(
    "fault",
    [
        "write:experiment.json@1:killgroup",  # the experiment's first file
        "imitation.epoch@30:killgroup",  # the first learning's imitation (50 epochs)
        "rl.episode@9:killgroup",  # the second learning's RL (its 3rd episode)
        "write:checkpoint.pt@2:killgroup",  # the first learning's checkpoint after RL
        "evaluation.episode@2:killgroup",  # the first learning's evaluation
        "write:table.md@1:killgroup",  # aggregation, in the main process
        "write:curves_total_reward.png@1:killgroup",  # the plots
    ],
)
def test_sigkill_of_reproduce_then_resume_gives_the_same_bytes(experiment, tmp_path, fault):
    out = tmp_path / "killed"
    killed = _run(["reproduce", *EXPERIMENT, "--out", str(out)], fault)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert not (out / "curves_navigation_time.png").exists()  # the last output
    # the settings again: a kill before experiment.json landed leaves none stored
    resumed = _run(["reproduce", *EXPERIMENT, "--out", str(out), "--resume"])
    assert resumed.returncode == 0, resumed.stderr
    assert _files(out) == _files(experiment)


def test_sigkill_of_the_runner_alone_stops_its_workers(tmp_path):
    """``kill -9`` of the main process only, while a worker trains (a learning of 400 RL
    episodes, about 15 s): the worker notices within a second and dies too, so no learning
    goes on writing behind the next --resume (whose bytes the kills above check)."""
    fault = "experiment.wait@3:kill"
    command = [*EXPERIMENT, "--episodes", "400", "--out", str(tmp_path / "killed")]
    try:
        killed = _run(["reproduce", *command], fault)
        assert killed.returncode == -signal.SIGKILL, killed.stderr
        deadline = time.monotonic() + 3
        while _workers_of(fault) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _workers_of(fault), "a worker outlived its runner"
    finally:
        for pid in _workers_of(fault):
            os.kill(pid, signal.SIGKILL)


def _workers_of(fault: str) -> list[int]:
    """Live processes started with ``CROWDNAV_PZ_FAULT=fault`` (the runner's workers)."""
    marker = f"{ENV_VAR}={fault}".encode()
    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if marker in environ.read_bytes().split(b"\0"):
                found.append(int(environ.parent.name))
        except OSError:  # gone, or not ours
            continue
    return found


# ---------------------------------------------------------------------- SIGINT
@pytest.mark.parametrize(
    ("fault", "message", "episode"),
    [
        ("rl.episode@6:sigint", "stopped after RL episode 6 of 16", 6),
        ("imitation.epoch@1:sigint", "stopped during imitation", None),
    ],
)
def test_sigint_stops_cleanly_and_resumes_to_the_same_bytes(
    reference, tmp_path, fault, message, episode
):
    out = tmp_path / "interrupted"
    command = ["train", *TINY, "--record-every", "1", "--out", str(out)]
    stopped = _run(command, fault)
    assert stopped.returncode == 130, stopped.stderr
    said = stopped.stdout + stopped.stderr
    assert message in said and "--resume" in said
    assert "Traceback" not in stopped.stderr
    if episode is not None:  # a checkpoint of exactly where it stopped
        assert read_torch(out / "checkpoint.pt")["episode"] == episode
        assert len((out / "episodes.csv").read_text().splitlines()) == 1 + episode
    assert not list(out.glob(".*.tmp"))
    resumed = _run(["train", "--out", str(out), "--resume", "--record-every", "1"])  # stored
    assert resumed.returncode == 0, resumed.stderr
    assert _files(out) == _files(reference)
    # the same recorded episodes; a clean stop closes its segment early (rl_episodes_000004
    # holds 4, 5 and rl_episodes_000006 holds 6, 7 where one file holds 4..7 without a stop)
    assert _episodes(_recordings(out)) == _episodes(_recordings(reference))


# ---------------------------------------------------------------------- damaged files
@pytest.fixture(scope="module")
def killed_run(tmp_path_factory) -> Path:
    """A run killed during RL episode 6: checkpoint after episode 4, episodes.csv has 6 rows."""
    out = tmp_path_factory.mktemp("faults") / "half"
    killed = _run(["train", *TINY, "--out", str(out)], "rl.episode@7")
    assert killed.returncode == -signal.SIGKILL
    assert len((out / "episodes.csv").read_text().splitlines()) == 1 + 6
    return out


@pytest.fixture
def half_run(killed_run, tmp_path) -> Path:
    """A fresh copy of :func:`killed_run` to damage."""
    return Path(shutil.copytree(killed_run, tmp_path / "half"))


def _refused(out: Path, capsys, *names: str) -> str:
    """``train --resume`` on ``out`` exits 2 with one line, and changes no file there."""
    before = _files(out)
    assert main(["train", "--out", str(out), "--resume", "--no-progress"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error
    for name in names:
        assert str(out / name) in error
    assert _files(out) == before
    return error


def _flip(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x01
    path.write_bytes(bytes(data))


def test_a_checkpoint_with_a_flipped_bit_is_refused(half_run, capsys):
    checkpoint = half_run / "checkpoint.pt"
    with zipfile.ZipFile(checkpoint) as archive:  # a tensor's bytes: loadable, but wrong
        member = next(i for i in archive.infolist() if "/data/" in i.filename and i.file_size)
    header = checkpoint.read_bytes()[member.header_offset : member.header_offset + 30]
    name_length, extra_length = struct.unpack("<HH", header[26:30])
    _flip(
        checkpoint, member.header_offset + 30 + name_length + extra_length + member.file_size // 2
    )
    assert "CRC-32 mismatch" in _refused(half_run, capsys, "checkpoint.pt")


def test_a_truncated_checkpoint_is_refused(half_run, capsys):
    checkpoint = half_run / "checkpoint.pt"
    checkpoint.write_bytes(checkpoint.read_bytes()[:-100])
    assert "damaged or truncated" in _refused(half_run, capsys, "checkpoint.pt")


def test_an_edited_config_is_refused_by_its_checksum(half_run, capsys):
    config = half_run / "config.json"
    text = config.read_text()
    config.write_text(text.replace('"episodes": 16', '"episodes": 17'))
    assert "checksum mismatch" in _refused(half_run, capsys, "config.json")


def test_a_truncated_config_is_refused(half_run, capsys):
    config = half_run / "config.json"
    config.write_text(config.read_text()[:-40])
    assert "not a readable JSON file" in _refused(half_run, capsys, "config.json")


def test_a_truncated_episodes_csv_is_refused(half_run, capsys):
    csv = half_run / "episodes.csv"
    csv.write_text("".join(csv.read_text().splitlines(keepends=True)[:3]))  # 2 of 4 rows kept
    error = _refused(half_run, capsys, "episodes.csv")
    assert "differs from the 4 row(s) recorded in" in error and "checkpoint.pt" in error


def test_an_edited_row_of_episodes_csv_is_refused(half_run, capsys):
    csv = half_run / "episodes.csv"
    lines = csv.read_text().splitlines(keepends=True)
    lines[2] = lines[2].replace(",timeout,", ",success,", 1).replace(",collision,", ",success,", 1)
    assert lines[2] != csv.read_text().splitlines(keepends=True)[2]
    csv.write_text("".join(lines))
    assert "line 3 differs" in _refused(half_run, capsys, "episodes.csv")


def test_a_damaged_row_after_the_checkpoint_is_refused(half_run, capsys):
    csv = half_run / "episodes.csv"
    lines = csv.read_text().splitlines(keepends=True)
    lines[6] = "garbage\n"  # episode 5's row: after the checkpoint, still never silently used
    csv.write_text("".join(lines))
    assert "line 7 is not the row of episode 5" in _refused(half_run, capsys, "episodes.csv")


def test_a_row_too_long_for_csv_after_the_checkpoint_is_refused(half_run, capsys):
    csv = half_run / "episodes.csv"
    lines = csv.read_text().splitlines(keepends=True)
    lines[6] = '"' + "x" * 200_000 + '"\n'  # beyond the csv module's field size limit
    csv.write_text("".join(lines))
    assert "not CSV after the checkpoint's rows" in _refused(half_run, capsys, "episodes.csv")


def test_a_refused_resume_leaves_even_the_temporary_files(half_run, capsys):
    (half_run / ".checkpoint.pt.abc123.tmp").write_bytes(b"a killed writer's leftovers")
    config = half_run / "config.json"
    config.write_text(config.read_text().replace('"seed": 3', '"seed": 4'))
    assert "checksum mismatch" in _refused(half_run, capsys, "config.json")


def test_a_row_cut_off_by_the_kill_is_fine(reference, half_run):
    csv = half_run / "episodes.csv"
    csv.write_text(csv.read_text()[:-20])  # the last row cut short, as a kill mid-write would
    resumed = _run(["train", *TINY, "--out", str(half_run), "--resume"])
    assert resumed.returncode == 0, resumed.stderr
    reference_files = {k: v for k, v in _files(reference).items() if "recordings" not in k}
    assert _files(half_run) == reference_files


def test_a_damaged_evaluation_or_model_of_a_finished_run_is_refused(reference, tmp_path, capsys):
    run = tmp_path / "finished"
    result = _run(["train", *TINY, "--out", str(run)])
    assert result.returncode == 0, result.stderr
    evaluation = run / "evaluation.json"
    original = evaluation.read_text()
    evaluation.write_text(original.replace('"episodes": 3', '"episodes": 4'))
    assert "checksum mismatch" in _refused(run, capsys, "evaluation.json")
    evaluation.write_text(original)
    model = run / "model.pt"
    model.write_bytes(model.read_bytes()[:-1])
    assert main(["evaluate", str(run), "--no-progress"]) == 2
    assert f"{model}: damaged or truncated" in capsys.readouterr().err


def test_a_damaged_run_is_named_by_the_aggregation(experiment, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(experiment, out)
    for name in ("table.md", "results.json"):
        (out / name).unlink()
    csv = out / "runs" / "dta_seed0" / "episodes.csv"
    lines = csv.read_text().splitlines(keepends=True)
    csv.write_text("".join(lines[:-1]))
    assert main(["reproduce", "--out", str(out), "--resume", "--no-progress"]) == 2
    error = capsys.readouterr().err
    assert str(csv) in error and "checkpoint.pt" in error
    assert not (out / "table.md").exists() and csv.read_text() == "".join(lines[:-1])


def test_json_checksums_round_trip_and_catch_any_change(tmp_path):
    path = tmp_path / "record.json"
    write_json(path, {"a": [1, 2.5, None], "b": "x"})
    assert read_json(path) == {"a": [1, 2.5, None], "b": "x"}
    stored = json.loads(path.read_text())
    for key, value in (("a", [1, 2.5, 0]), ("b", "y"), ("c", 1)):
        path.write_text(json.dumps({**stored, key: value}))
        with pytest.raises(ValueError, match="checksum mismatch"):
            read_json(path)
    path.write_text(json.dumps({"a": 1}))
    with pytest.raises(ValueError, match="has no sha256 checksum"):
        read_json(path)


# ---------------------------------------------------------------------- a full disk
def test_a_full_disk_during_a_checkpoint_leaves_the_previous_one_and_resumes(reference, tmp_path):
    out = tmp_path / "full"
    command = ["train", *TINY, "--out", str(out)]
    full = _run(command, "write:checkpoint.pt@3:enospc")  # the write after RL episode 8
    assert full.returncode == 1, full.stderr
    error = full.stderr.strip().splitlines()
    assert len(error) == 1 and "Traceback" not in full.stderr
    assert f"could not write {out / 'checkpoint.pt'}" in error[0]
    assert (
        "No space left on device" in error[0] and "previous checkpoint.pt is unchanged" in error[0]
    )
    assert read_torch(out / "checkpoint.pt")["episode"] == 4  # the previous one, whole
    assert not list(out.glob(".*.tmp"))
    resumed = _run([*command, "--resume"])  # space freed
    assert resumed.returncode == 0, resumed.stderr
    reference_files = {k: v for k, v in _files(reference).items() if "recordings" not in k}
    assert _files(out) == reference_files


def test_a_write_that_fails_half_way_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    write_torch(path, {"episode": 1})
    before = path.read_bytes()

    def save_half_then_fail(data, handle):
        handle.write(b"PK\x03\x04 half a checkpoint")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(rundir.torch, "save", save_half_then_fail)
    with pytest.raises(OSError, match=r"could not write .*checkpoint\.pt") as raised:
        write_torch(path, {"episode": 2})
    assert raised.value.errno == errno.ENOSPC
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.pt"]
