"""Hypothesis over every reader of a file the package did not just write: bytes in, a clean
error out.

Each reader gets its file replaced by random bytes or by the real file with bytes changed,
cut or inserted, and the checksummed JSON files and ``checkpoint.pt`` also get valid files
whose one value was replaced by a drawn one (a fresh checksum, fresh CRC-32s: a forger's
file). Whatever the bytes, a reader either returns (the file is fine) or raises one
``ValueError`` whose text names the file and is one line; any other exception fails here.

==================  ==========================================================================
file                reader
==================  ==========================================================================
config.json         ``rundir.load_run_config`` (train --resume, evaluate, record, diagnose)
episodes.csv        ``rundir.read_episodes`` (reproduce's aggregation)
evaluation.json     ``rundir.read_evaluation`` (train --resume, the aggregation)
checkpoint.pt       ``Trainer._restore`` (train --resume)
model.pt            ``rundir.load_run`` (evaluate, record, ``load_policy``)
experiment.json     ``plan.read_experiment``, ``plan.read_aggregation`` (reproduce --resume)
replay.rrd          ``rrd.inspect_recording`` (inspect; a child process per file, so fewer cases)
manifest            ``manifest.verify_manifest`` (before an RLlib checkpoint is loaded)
==================  ==========================================================================

There is no ``eval.csv``: a run's evaluation is ``evaluation.json``.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import TINY_TRAIN

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.agents.training.rundir import (
    load_run,
    load_run_config,
    read_episodes,
    read_evaluation,
)
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.cli.main import main
from crowdnav_pz.experiment.plan import (
    ExperimentConfig,
    experiment_record,
    read_aggregation,
    read_experiment,
)
from crowdnav_pz.files.checked_json import json_digest, read_json, write_json
from crowdnav_pz.files.manifest import MANIFEST_FILE, verify_manifest, write_manifest
from crowdnav_pz.viz.rrd import inspect_recording, recorded_env

FAST = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)  # fmt: skip
"""Readers in this process: 60 drawn files each."""
CHILD = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
"""The ``.rrd`` reader starts a child process per file (about 1.5 s): 12 drawn files."""


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run, an experiment folder's experiment.json, a recording and a
    checkpoint-like folder with its manifest: the valid files the draws start from."""
    root = tmp_path_factory.mktemp("readers")
    assert main(["train", *TINY_TRAIN, "--out", str(root / "run"), "--no-progress"]) == 0
    (root / "experiment").mkdir()
    write_json(root / "experiment" / "experiment.json", experiment_record(ExperimentConfig()))
    orca = ORCAPolicy()
    with recorded_env(parallel_env(), root / "replay.rrd") as env:
        play_episode(env, lambda observation, _: orca.act(observation), orca, 3)
    folder = root / "checkpoint"
    (folder / "module").mkdir(parents=True)
    (folder / "module" / "state.pkl").write_bytes(b"\x80\x04K\x01.")
    (folder / "rllib_checkpoint.json").write_text('{"type": "Algorithm"}\n')
    write_manifest(folder)
    return root


def _restore(run: Path) -> None:
    config, _ = load_run_config(run)
    Trainer(config, run, progress=False)._restore()


READERS: dict[str, tuple[str, Callable[[Path], object]]] = {
    "config.json": ("run", load_run_config),
    "episodes.csv": ("run", read_episodes),
    "evaluation.json": ("run", lambda run: read_evaluation(run / "evaluation.json")),
    "checkpoint.pt": ("run", _restore),
    "model.pt": ("run", load_run),
    "experiment.json": ("experiment", lambda out: (read_experiment(out), read_aggregation(out))),
    "replay.rrd": (".", lambda root: inspect_recording(root / "replay.rrd")),
    MANIFEST_FILE: ("checkpoint", verify_manifest),
}
"""Per file: the folder under :func:`originals` that holds it, and its reader (given that
folder)."""


def read_or_refuse(originals: Path, name: str, contents: bytes) -> str:
    """Copy the folder of file ``name``, put ``contents`` in the file, run its reader:
    ``"read"``, or ``"refused"`` for one ``ValueError`` naming the file in one line (for the
    manifest: it or a file of its folder). Any other exception escapes."""
    folder, reader = READERS[name]
    with tempfile.TemporaryDirectory() as scratch:
        copy = Path(scratch) / "copy"
        source = originals / folder
        if folder == ".":
            copy.mkdir()
            shutil.copy(source / name, copy / name)
        else:
            shutil.copytree(source, copy)
        path = copy / name
        path.write_bytes(contents)
        try:
            reader(copy)
        except ValueError as error:
            text = str(error)
            # the manifest's reader names the file that differs from it (or the manifest)
            assert str(copy if name == MANIFEST_FILE else path) in text, text
            assert "\n" not in text, text
            return "refused"
        return "read"


@st.composite
def mutated(draw: st.DrawFn, original: bytes) -> bytes:
    """``original`` with up to 8 bytes changed, then maybe cut short or given inserted bytes
    (or, one draw in five, entirely random bytes)."""
    if draw(st.integers(0, 4)) == 0:
        return draw(st.binary(max_size=4096))
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 8))):
        index = draw(st.integers(0, len(data) - 1))
        data[index] = draw(st.integers(0, 255))
    action = draw(st.sampled_from(["keep", "cut", "insert"]))
    if action == "cut":
        data = data[: draw(st.integers(0, len(data)))]
    elif action == "insert":
        at = draw(st.integers(0, len(data)))
        data[at:at] = draw(st.binary(min_size=1, max_size=64))
    return bytes(data)


@pytest.mark.parametrize("name", [n for n in READERS if n != "replay.rrd"])
@FAST
@given(data=st.data())
def test_damaged_bytes_are_read_or_refused_naming_the_file(
    originals: Path, name: str, data: st.DataObject
) -> None:
    folder, _ = READERS[name]
    original = (originals / folder / name).read_bytes()
    read_or_refuse(originals, name, data.draw(mutated(original)))


@CHILD
@given(data=st.data())
def test_a_damaged_recording_is_read_or_refused_naming_it(
    originals: Path, data: st.DataObject
) -> None:
    original = (originals / "replay.rrd").read_bytes()
    read_or_refuse(originals, "replay.rrd", data.draw(mutated(original)))


# ---------------------------------------------------------------------- forged values
JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**40), max_value=10**40)
    | st.floats()
    | st.text(max_size=20),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)
"""JSON values, NaN and infinities included (Python's json writes them)."""


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path into nested dicts and lists of ``value`` (the empty path: the root)."""
    paths = [prefix]
    if isinstance(value, dict):
        for key, item in value.items():
            paths += _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            paths += _paths(item, (*prefix, index))
    return paths


def _replace(value: Any, path: tuple, new: Any) -> Any:
    """``value`` with the item at ``path`` replaced by ``new`` (a copy where it changes)."""
    if not path:
        return new
    head, *rest = path
    if isinstance(value, dict):
        return {**value, head: _replace(value[head], tuple(rest), new)}
    items = list(value)
    items[head] = _replace(items[head], tuple(rest), new)
    return items


@pytest.mark.parametrize("name", ["config.json", "evaluation.json", "experiment.json",
                                  MANIFEST_FILE])  # fmt: skip
@FAST
@given(data=st.data())
def test_a_forged_json_value_with_a_valid_checksum_is_read_or_refused(
    originals: Path, name: str, data: st.DataObject
) -> None:
    folder, _ = READERS[name]
    record = read_json(originals / folder / name)
    path = data.draw(st.sampled_from(_paths(record)[1:]), label="path")
    forged = _replace(record, path, data.draw(JSON_VALUES, label="value"))
    forged["sha256"] = json_digest(json.loads(json.dumps(forged)))  # as write_json would
    read_or_refuse(originals, name, json.dumps(forged).encode())


TENSORS = st.builds(
    lambda shape, fill: torch.full(shape, fill),
    st.lists(st.integers(0, 3), max_size=3).map(tuple),
    st.sampled_from([0.0, 1.0, -2.5, math.nan, math.inf, -math.inf]),
)
"""Small float tensors, NaN and infinities included."""
TORCH_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=8)
    | TENSORS,
    lambda children: st.lists(children, max_size=3)
    | st.dictionaries(st.text(max_size=8), children, max_size=3),
    max_leaves=8,
)  # fmt: skip
"""What ``torch.load(weights_only=True)`` reads back: Python values and tensors."""


@FAST
@given(data=st.data())
def test_a_forged_checkpoint_value_is_restored_or_refused(
    originals: Path, data: st.DataObject
) -> None:
    state = torch.load(originals / "run" / "checkpoint.pt", weights_only=True)
    path = data.draw(st.sampled_from(_paths(state)[1:]), label="path")
    forged = _replace(state, path, data.draw(TORCH_VALUES, label="value"))
    with tempfile.TemporaryDirectory() as scratch:
        file = Path(scratch) / "checkpoint.pt"
        torch.save(forged, file)
        contents = file.read_bytes()
    read_or_refuse(originals, "checkpoint.pt", contents)


@FAST
@given(data=st.data())
def test_forged_model_weights_are_loaded_or_refused(originals: Path, data: st.DataObject) -> None:
    weights = torch.load(originals / "run" / "model.pt", weights_only=True)
    name = data.draw(st.sampled_from(sorted(weights)), label="weight")
    value = data.draw(TENSORS | TORCH_VALUES, label="value")
    forged = {**weights, name: value}
    with tempfile.TemporaryDirectory() as scratch:
        file = Path(scratch) / "model.pt"
        torch.save(forged, file)
        contents = file.read_bytes()
    if read_or_refuse(originals, "model.pt", contents) == "read":  # only a weight that fits
        assert isinstance(value, torch.Tensor) and value.shape == weights[name].shape
        assert bool(torch.isfinite(value).all())
