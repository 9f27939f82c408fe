"""Every committed experiment's tables recompute, byte for byte, from its committed records
(``results.json``, ``experiment.json``): ``crowdnav-pz compare`` run on a copy changes
nothing."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from crowdnav_pz.cli.main import main
from crowdnav_pz.experiment.records import TABLE_FILES, aggregate_from_records

EFFICIENCY_FILES = ("efficiency.json", "efficiency.md")

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
EXPERIMENTS = sorted(
    path.parent.relative_to(RESULTS).as_posix()
    for path in RESULTS.rglob("results.json")
    if (path.parent / "experiment.json").exists()
)
"""Every committed experiment directory (the screening's cells included), relative to
docs/results."""


def test_the_committed_experiments_are_found():
    assert {"paper", "robust", "store_timeouts", "circle_crossing"} <= set(EXPERIMENTS)


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_committed_tables_recompute_from_the_committed_records(name, tmp_path, capsys):
    copy = tmp_path / name.replace("/", "_")
    shutil.copytree(RESULTS / name, copy)
    assert main(["compare", str(copy)]) == 0
    assert f"{copy}: tables rewritten" in capsys.readouterr().out
    files = [*TABLE_FILES]
    if (RESULTS / name / "efficiency.json").exists():  # from each learning's eval.csv
        files += EFFICIENCY_FILES
    if (RESULTS / name / "verdict.md").exists():  # from efficiency.json and comparisons.json
        files.append("verdict.md")
    for file in files:
        assert (copy / file).read_bytes() == (RESULTS / name / file).read_bytes(), file


def test_the_screening_table_recomputes_from_its_cells(tmp_path, capsys):
    copy = tmp_path / "screening"
    shutil.copytree(RESULTS / "screening", copy)
    for file in ("screening.md", "circle_crossing_3/efficiency.json"):  # screening.csv: the order
        (copy / file).write_text("stale\n")
    assert main(["compare", str(copy)]) == 0
    assert f"{copy}: screening table rewritten" in capsys.readouterr().out
    for file in ("screening.md", "screening.csv", "circle_crossing_3/efficiency.json"):
        assert (copy / file).read_bytes() == (RESULTS / "screening" / file).read_bytes(), file


def test_compare_refuses_a_damaged_record_and_writes_nothing(tmp_path, capsys):
    good, bad = tmp_path / "good", tmp_path / "bad"
    shutil.copytree(RESULTS / "paper", good)
    shutil.copytree(RESULTS / "paper", bad)
    text = (bad / "results.json").read_text()
    (bad / "results.json").write_text(text.replace('"reached": 3', '"reached": 4', 1))
    before = {file: (good / file).read_bytes() for file in TABLE_FILES}
    (good / "table.md").write_text("stale\n")
    assert main(["compare", str(good), str(bad)]) == 2
    assert "results.json" in capsys.readouterr().err
    assert (good / "table.md").read_text() == "stale\n"  # checked all before writing any
    assert all((good / f).read_bytes() == before[f] for f in TABLE_FILES if f != "table.md")
    with pytest.raises(ValueError, match=r"no experiment\.json"):
        aggregate_from_records(tmp_path)


EVIDENCE = RESULTS / "evidence"


def test_the_evidence_index_and_the_readmes_verdicts_come_from_the_records(tmp_path):
    from crowdnav_pz.experiment.merge import write_index

    copy = tmp_path / "evidence"
    shutil.copytree(EVIDENCE, copy)
    (copy / "index.csv").write_text("stale\n")
    write_index(copy)
    assert (copy / "index.csv").read_bytes() == (EVIDENCE / "index.csv").read_bytes()
    readme = (EVIDENCE / "README.md").read_text()
    worlds = sorted(p.parent for p in EVIDENCE.glob("*/verdict.md"))
    assert worlds, "every published world has its verdict"
    for world in worlds:  # every sentence of each generated verdict, word for word
        for line in (world / "verdict.md").read_text().splitlines():
            if line.startswith("- **"):
                assert line in readme, f"{world.name}: {line[:60]}..."


def test_the_readmes_evidence_sentences_quote_the_generated_verdict():
    """The numbers of README.md's evidence paragraph (between ``<!-- evidence:WORLD -->``
    markers) all stand in that world's verdict.md, so that none is typed by hand."""
    import re

    readme = (RESULTS.parents[1] / "README.md").read_text()
    blocks = re.findall(r"<!-- evidence:(\w+) -->(.*?)<!-- /evidence -->", readme, re.S)
    assert blocks, "README.md states the evidence between <!-- evidence:WORLD --> markers"
    for world, text in blocks:
        verdict = (EVIDENCE / world / "verdict.md").read_text()
        numbers = re.findall(r"[-+]?\d+\.\d+(?:e-\d+)?", text)
        assert numbers, world
        for number in numbers:
            assert number in verdict, f"{world}: {number} is not in its verdict.md"
