"""``provenance.json``: each start of a run records the code, the packages and the machine type."""

from __future__ import annotations

import platform

import numpy as np
import pytest
import torch

from crowdnav_pz.agents.training.provenance import (
    PROVENANCE_FILE,
    provenance,
    read_provenance,
    record_start,
)
from crowdnav_pz.cli.main import main
from crowdnav_pz.files.checked_json import read_json, write_json


def test_an_entry_names_the_versions_and_the_cpu_capability():
    entry = provenance()
    assert entry["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert entry["torch"] == torch.__version__ and entry["numpy"] == np.__version__
    assert entry["python"] == platform.python_version()
    assert entry["machine"] == platform.machine() and "started" not in entry  # no time
    # a checkout names its commit (40 hex digits); an installed copy has none
    assert entry["commit"] is None or len(entry["commit"]) == 40
    assert (entry["dirty"] is None) == (entry["commit"] is None)


def test_a_resume_on_another_machine_type_adds_an_entry_the_same_one_does_not(tmp_path):
    out = tmp_path / "run"
    tiny = ["--il-episodes", "2", "--episodes", "2", "--test-episodes", "1", "--no-progress"]
    assert main(["train", "--out", str(out), *tiny, "--checkpoint-every", "1"]) == 0
    path = out / PROVENANCE_FILE
    first = path.read_bytes()
    assert read_provenance(path) == [provenance()]
    (out / "evaluation.json").unlink()  # the tests run again on a resume
    assert main(["train", "--out", str(out), *tiny, "--checkpoint-every", "1", "--resume"]) == 0
    assert path.read_bytes() == first  # same code, same machine type: the same record
    other = {**provenance(), "cpu_capability": "AVX512"}  # as if started on another machine
    write_json(path, {"format": 1, "starts": [other]})
    (out / "evaluation.json").unlink()
    assert main(["train", "--out", str(out), *tiny, "--checkpoint-every", "1", "--resume"]) == 0
    assert read_provenance(path) == [other, provenance()]


def test_a_damaged_or_foreign_record_is_refused(tmp_path):
    record_start(tmp_path)
    path = tmp_path / PROVENANCE_FILE
    data = read_json(path)
    data["format"] = 99
    write_json(path, data)
    with pytest.raises(ValueError, match="not a provenance record"):
        read_provenance(path)
    text = path.read_text()
    path.write_text(text.replace(f'"{platform.python_version()}"', '"0.0.0"', 1))  # edited
    assert path.read_text() != text
    with pytest.raises(ValueError, match=str(path)):
        record_start(tmp_path)
    assert read_provenance(tmp_path / "absent.json") == []
