"""The checksum manifest of a checkpoint folder (``crowdnav_pz.files.manifest``) and its use
before anything unpickles an RLlib checkpoint (``integrations/rllib.py``, the RLlib example).

RLlib itself is not in this venv (``tests_rllib/`` loads real checkpoints): every refusal here
happens before RLlib is imported, which is the point, since RLlib's loaders unpickle.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import pytest
from support import load_example

from crowdnav_pz.files.checked_json import read_json, write_json
from crowdnav_pz.files.manifest import (
    MANIFEST_FILE,
    file_digest,
    folder_digests,
    verify_manifest,
    write_manifest,
)
from crowdnav_pz.integrations.rllib import check_checkpoint, load_policies

MARKER = "payload_ran"
"""The file a planted pickle's payload creates when something unpickles it."""


class Payload:
    """A pickle that, when loaded, creates ``MARKER`` in the folder it names (what a planted
    checkpoint file could do, harmlessly)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def __reduce__(self) -> tuple:
        return (Path.touch, (self.folder / MARKER,))


@pytest.fixture
def checkpoint(tmp_path: Path) -> Path:
    """A folder shaped like an RLlib algorithm checkpoint, with its manifest."""
    folder = tmp_path / "checkpoint"
    module = folder / "learner_group" / "learner" / "rl_module" / "robot"
    module.mkdir(parents=True)
    (folder / "algorithm_state.pkl").write_bytes(pickle.dumps({"iteration": 3}))
    (module / "module_state.pkl").write_bytes(pickle.dumps({"weights": [0.5, -1.0]}))
    (module / "metadata.json").write_text('{"class": "PPOTorchRLModule"}\n')
    write_manifest(folder)
    return folder


def test_the_manifest_lists_every_file_with_its_sha256(checkpoint: Path) -> None:
    record = read_json(checkpoint / MANIFEST_FILE)
    state = "learner_group/learner/rl_module/robot/module_state.pkl"
    assert record["format"] == 1
    assert sorted(record["files"]) == [
        "algorithm_state.pkl",
        "learner_group/learner/rl_module/robot/metadata.json",
        state,
    ]
    assert record["files"][state] == file_digest(checkpoint / state)
    verify_manifest(checkpoint)  # as saved: accepted
    assert check_checkpoint(checkpoint) == checkpoint.resolve()


def _plant(checkpoint: Path) -> Path:
    """Replace the robot module's state by a pickle that runs code."""
    state = checkpoint / "learner_group" / "learner" / "rl_module" / "robot" / "module_state.pkl"
    state.write_bytes(pickle.dumps(Payload(checkpoint.parent)))
    return state


def test_a_planted_pickle_is_refused_before_anything_reads_it(checkpoint: Path) -> None:
    state = _plant(checkpoint)
    with pytest.raises(ValueError) as refused:
        load_policies(checkpoint)
    message = str(refused.value)
    assert f"{state}: changed since the save" in message and "runs code" in message
    assert "--trust" in message and "\n" not in message
    assert not (checkpoint.parent / MARKER).exists()
    pickle.loads(state.read_bytes())  # the payload is real: unpickled, it runs
    assert (checkpoint.parent / MARKER).exists()


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("flip", "changed since the save"),
        ("add", "not in crowdnav_pz_manifest.json (added after the save)"),
        ("remove", "listed in crowdnav_pz_manifest.json but missing"),
        ("symlink", "a symbolic link; a checkpoint holds plain files only"),
        ("fifo", "not a regular file"),
        ("no manifest", "has no checksum manifest"),
        ("manifest edited", "checksum mismatch"),
        ("manifest format", "manifest format 2 is not supported"),
        ("manifest files", "must be a table of relative paths to SHA-256 digests"),
        ("manifest not JSON", "not a readable JSON file"),
        ("manifest a folder", "has no checksum manifest"),
    ],
)
def test_any_change_after_the_save_is_refused_naming_it(
    checkpoint: Path, damage: str, message: str
) -> None:
    module = checkpoint / "learner_group" / "learner" / "rl_module" / "robot"
    manifest = checkpoint / MANIFEST_FILE
    if damage == "flip":
        data = bytearray((module / "metadata.json").read_bytes())
        data[3] ^= 0x01
        (module / "metadata.json").write_bytes(bytes(data))
    elif damage == "add":
        (module / "extra.pkl").write_bytes(b"planted")
    elif damage == "remove":
        (checkpoint / "algorithm_state.pkl").unlink()
    elif damage == "symlink":
        (module / "module_state.pkl").unlink()
        (module / "module_state.pkl").symlink_to(checkpoint / "algorithm_state.pkl")
    elif damage == "fifo":
        os.mkfifo(module / "pipe")
    elif damage == "no manifest":
        manifest.unlink()
    elif damage == "manifest edited":
        manifest.write_text(manifest.read_text().replace('"format": 1', '"format": 1 '))
        record = json.loads(manifest.read_text())
        first = next(iter(record["files"]))
        record["files"][first] = "0" * 64
        manifest.write_text(json.dumps(record))
    elif damage in ("manifest format", "manifest files"):
        record = read_json(manifest)
        if damage == "manifest format":
            record["format"] = 2
        else:
            record["files"] = ["algorithm_state.pkl"]
        write_json(manifest, record)  # a fresh checksum: only the contents are wrong
    elif damage == "manifest not JSON":
        manifest.write_bytes(b"\xff\xfe not json")
    elif damage == "manifest a folder":
        manifest.unlink()
        manifest.mkdir()
    with pytest.raises(ValueError, match="runs code it holds") as refused:
        check_checkpoint(checkpoint)
    assert message in str(refused.value)
    assert "\n" not in str(refused.value)
    with pytest.raises(ValueError, match=message.split(" (")[0].split(";")[0]):
        verify_manifest(checkpoint)


def test_trust_skips_the_check_and_a_missing_folder_is_named(tmp_path: Path) -> None:
    folder = tmp_path / "old"
    folder.mkdir()
    assert check_checkpoint(folder, trust=True) == folder.resolve()  # no manifest, trusted
    with pytest.raises(ValueError, match="no such checkpoint folder"):
        check_checkpoint(tmp_path / "missing", trust=True)
    with pytest.raises(ValueError, match="not a folder"):
        folder_digests(tmp_path / "missing")


def test_a_rewritten_manifest_accepts_the_new_contents(checkpoint: Path) -> None:
    """What the manifest does not protect against (docs/rllib.md): whoever can write the
    folder can write a new manifest too."""
    _plant(checkpoint)
    write_manifest(checkpoint)
    verify_manifest(checkpoint)


# ---------------------------------------------------------------------- the RLlib example
@pytest.fixture
def example_run(checkpoint: Path) -> Path:
    """A run folder of ``examples/rllib_multiagent.py`` around :func:`checkpoint`."""
    run = checkpoint.parent
    settings = {"world": {"scenario": "circle_crossing", "num_humans": 2}, "learned_humans": True}
    (run / "config.json").write_text(json.dumps(settings))
    return run


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.mark.parametrize("command", ["evaluate", "record", "train"])
def test_the_example_refuses_a_planted_checkpoint_in_one_line(
    example_run: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    example = load_example("rllib_multiagent")
    state = _plant(example_run / "checkpoint")
    argv = {
        "evaluate": ["evaluate", str(example_run), "--episodes", "1"],
        "record": ["record", str(example_run), "--out", str(example_run / "replay")],
        "train": ["train", "--out", str(example_run), "--resume", "--iterations", "2"],
    }[command]
    before = _files(example_run)
    assert example.main(argv) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error
    assert f"{state}: changed since the save" in error and "--trust" in error
    assert _files(example_run) == before and not (example_run / MARKER).exists()
    assert not (example_run / "replay").exists()


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ("[" * 100_000 + "]" * 100_000, "not a readable JSON file"),
        ('{"world": null, "learned_humans": true}', "world=None must be the world's settings"),
        ('{"world": {"num_humans": 2}, "learned_humans": 1}', "learned_humans=1 must be true"),
        ("[1, 2]", "not this example's settings"),
    ],
)
def test_the_example_refuses_a_hostile_config_in_one_line(
    example_run: Path, settings: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    example = load_example("rllib_multiagent")
    config = example_run / "config.json"
    config.write_text(settings)
    assert example.main(["evaluate", str(example_run), "--episodes", "1"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"{config}: {message}" in error


def test_the_example_says_what_trust_means(capsys: pytest.CaptureFixture[str]) -> None:
    example = load_example("rllib_multiagent")
    for command in ("evaluate", "record", "train"):
        with pytest.raises(SystemExit):
            example.main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "--trust" in text and "runs any code it holds" in text, command
