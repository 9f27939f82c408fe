"""``crowdnav-pz merge``: pieces over other seeds merge into the tables the whole would give.

Tiny budgets (5 imitation, 6 RL, 2 test episodes, an evaluation every 3 RL episodes on 2
scenarios); two methods (CADRL and the goal-distance potential) over seeds 3, 4, 5.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import pytest

from crowdnav_pz.cli.main import main
from crowdnav_pz.experiment.merge import PUBLISHED_FILES, SUMMARY_FILE, learning_summary
from crowdnav_pz.files.checked_json import read_json, write_json

COMMON = [
    "--il-episodes", "5", "--episodes", "6", "--test-episodes", "2", "--eval-every", "3",
    "--eval-episodes", "2", "--window", "3", "--threshold", "-0.05", "--methods",
    "none,distance", "--preset", "robust", "--scenario", "circle_crossing", "--no-progress",
    "--workers", "2",
]  # fmt: skip
COMPARED = (
    "table.md",
    "table.csv",
    "comparisons.md",
    "comparisons.json",
    "efficiency.json",
    "verdict.md",
)


def _reproduce(out: Path, first: int, count: int) -> None:
    options = ["--first-seed", str(first), "--learnings", str(count)]
    assert main(["reproduce", "--out", str(out), *options, *COMMON]) == 0


@pytest.fixture(scope="module")
def pieces(tmp_path_factory) -> dict[str, Path]:
    """The whole (seeds 3..5) and two pieces of it (3..4 and 5)."""
    root = tmp_path_factory.mktemp("merge")
    paths = {"whole": root / "whole", "a": root / "a", "b": root / "b"}
    _reproduce(paths["whole"], 3, 3)
    _reproduce(paths["a"], 3, 2)
    _reproduce(paths["b"], 5, 1)
    return paths


def test_pieces_merge_into_the_wholes_tables_with_small_records(pieces, tmp_path, capsys):
    out = tmp_path / "evidence" / "world"
    assert main(["merge", str(pieces["a"]), str(pieces["b"]), "--out", str(out), "--index"]) == 0
    printed = capsys.readouterr().out
    assert f"{out}: seeds 3..5 (3 per method) merged" in printed
    for name in COMPARED:  # the same numbers as the experiment run in one piece
        assert (out / name).read_bytes() == (pieces["whole"] / name).read_bytes(), name
    record = read_json(out / "experiment.json")
    assert record["seeds"] == [3, 4, 5] and record["experiment"]["first_seed"] == 3
    run = out / "runs" / "distance_seed4"
    kept = {path.name for path in run.iterdir()}
    assert kept == {*PUBLISHED_FILES, "provenance.json"}  # no episodes.csv, model or checkpoint
    whole = pieces["whole"] / "runs" / "distance_seed4"
    for name in ("config.json", "evaluation.json", "eval.csv"):
        assert (run / name).read_bytes() == (whole / name).read_bytes()
    summary = read_json(run / SUMMARY_FILE)
    with (whole / "episodes.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert summary["rl_episodes"] == 6 == len(rows)
    assert summary["env_steps"] == sum(int(row["steps"]) for row in rows)
    assert sum(summary["outcomes"].values()) == 6
    results = read_json(out / "results.json")
    reached = results["methods"]["distance"]["first_reach"]["episodes"]
    assert (
        reached
        == read_json(pieces["whole"] / "results.json")["methods"]["distance"]["first_reach"][
            "episodes"
        ]
    )
    with (out.parent / "index.csv").open(newline="") as handle:
        index = list(csv.DictReader(handle))
    assert [(r["method"], r["seed"]) for r in index[:3]] == [
        ("none", "3"),
        ("distance", "3"),
        ("none", "4"),
    ]
    assert len(index) == 6 and all((out.parent / r["path"] / "eval.csv").exists() for r in index)
    assert {r["world"] for r in index} == {"world"}
    verdict = (out / "verdict.md").read_text()
    efficiency = read_json(out / "efficiency.json")
    (auc,) = (p for p in efficiency["pairs"] if (p["a"], p["b"], p["metric"]) == (
        "distance", "none", "auc"))  # fmt: skip
    assert "seeds 3-5 (3 paired learnings per method)" in verdict
    assert "**CADRL+goal distance** " in verdict
    assert f"AUC {auc['mean_difference']:+.3f} (p " in verdict
    # compare recomputes the merged directory from its records, byte for byte
    before = {name: (out / name).read_bytes() for name in COMPARED}
    assert main(["compare", str(out)]) == 0
    assert before == {name: (out / name).read_bytes() for name in COMPARED}
    # a published directory grows: merging it with itself and a piece it already has
    assert main(["merge", str(out), str(pieces["b"]), "--out", str(out)]) == 0
    assert before == {name: (out / name).read_bytes() for name in COMPARED}


def test_a_summary_is_read_back_for_its_own_aggregation_only(pieces):
    run = pieces["whole"] / "runs" / "none_seed3"
    summary = learning_summary(run, 3, -0.05)
    published = pieces["whole"].parent / "published"
    shutil.copytree(run, published)
    (published / "episodes.csv").unlink()
    write_json(published / SUMMARY_FILE, summary)
    assert learning_summary(published, 3, -0.05) == summary
    with pytest.raises(
        ValueError, match=re.escape("window 3, threshold -0.05; this merge aggregates")
    ):
        learning_summary(published, 5, -0.05)


def test_what_merge_refuses_and_what_it_leaves_out(pieces, tmp_path, capsys):
    # another setting than the seeds
    other = tmp_path / "other"
    shutil.copytree(pieces["b"], other)
    record = read_json(other / "experiment.json")
    record["experiment"]["episodes"] = 7
    write_json(other / "experiment.json", record)
    assert main(["merge", str(pieces["a"]), str(other), "--out", str(tmp_path / "x")]) == 2
    assert "another experiment's settings" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    # the same seed with other bytes
    clash = tmp_path / "clash"
    shutil.copytree(pieces["b"], clash)
    evaluation = clash / "runs" / "none_seed5" / "evaluation.json"
    data = read_json(evaluation)
    data["success_rate"] = 1.0 - data["success_rate"]
    write_json(evaluation, data)
    assert main(["merge", str(pieces["whole"]), str(clash), "--out", str(tmp_path / "y")]) == 2
    error = capsys.readouterr().err
    assert "none seed 5 differs between" in error and "machine type AVX" in error
    # an unfinished seed is left out and named; a gap is refused
    partial = tmp_path / "partial"
    shutil.copytree(pieces["whole"], partial)
    (partial / "runs" / "distance_seed5" / "evaluation.json").unlink()
    assert main(["merge", str(partial), "--out", str(tmp_path / "z")]) == 0
    printed = capsys.readouterr().out
    assert "seeds 3..4 (2 per method) merged" in printed and "distance seed 5" in printed
    holed = tmp_path / "holed"
    shutil.copytree(pieces["whole"], holed)
    (holed / "runs" / "none_seed4" / "evaluation.json").unlink()
    assert main(["merge", str(holed), "--out", str(tmp_path / "w")]) == 2
    assert "gap: 4 missing between 3 and 5" in capsys.readouterr().err
    assert not (tmp_path / "w").exists()
    # an occupied --out that is not a source
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "note.txt").write_text("mine")
    assert main(["merge", str(pieces["a"]), "--out", str(occupied)]) == 2
    assert "is not empty" in capsys.readouterr().err
    assert json.dumps(sorted(p.name for p in occupied.iterdir())) == '["note.txt"]'


def test_the_verdict_says_faster_slower_or_not_detected_from_the_records(pieces, tmp_path):
    from crowdnav_pz.experiment.verdict import verdict_text

    out = tmp_path / "world"
    assert main(["merge", str(pieces["whole"]), "--out", str(out)]) == 0
    efficiency = read_json(out / "efficiency.json")
    comparisons = read_json(out / "comparisons.json")
    for entry in comparisons["comparisons"]:
        entry["p_value"] = 0.5  # the test success: nothing detected
    write_json(out / "comparisons.json", comparisons)
    for p_value, difference, expected in (
        (0.5, 0.2, "differs from CADRL by nothing these seeds detect"),
        (0.01, 0.2, "learns faster than CADRL (detected at 5 %)"),
        (0.01, -0.2, "learns slower than CADRL (detected at 5 %)"),
    ):
        for pair in efficiency["pairs"]:
            if pair["metric"] == "auc":
                pair["p_value"], pair["mean_difference"] = p_value, difference
        write_json(out / "efficiency.json", efficiency)
        assert f"**CADRL+goal distance** {expected}. AUC {difference:+.3f}" in verdict_text(out)
