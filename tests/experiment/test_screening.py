"""``crowdnav-pz screen``: the ladder's cells as resumable experiments, and the table."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from crowdnav_pz.cli.main import main
from crowdnav_pz.experiment.screening import LADDER, ScreeningRow, screening_row


def _row(final: float, reach: list[float]) -> ScreeningRow:
    return ScreeningRow("c", "", len(reach), {"value": final, "low": 0, "high": 1}, 0.5, reach, 0)


@pytest.mark.parametrize(
    ("final", "reach", "qualifies"),
    [
        (0.2, [1001, 1001], True),  # the range's ends are in
        (0.9, [0, 0], True),
        (0.95, [0, 50, 100], False),  # instant: everyone at 0.9 within 100 episodes
        (0.95, [0, 101], True),  # ... unless they spread over more than 100
        (0.1, [1001, 1001], False),  # impossible
    ],
)
def test_a_cell_qualifies_by_final_success_or_spread(final, reach, qualifies) -> None:
    assert _row(final, reach).qualifies is qualifies


def test_a_smoke_screen_runs_resumes_and_tabulates(tmp_path: Path, capsys) -> None:
    out = tmp_path / "screen"
    argv = ["screen", "--out", str(out), "--cells", "robust_il0", "--learnings", "2",
            "--episodes", "3", "--test-episodes", "1", "--workers", "1",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "screening.csv").open()))
    assert [r["cell"] for r in rows] == ["robust_il0"] and rows[0]["learnings"] == "2"
    assert rows[0]["qualifies"] in ("true", "false")
    stored = json.loads((out / "robust_il0" / "experiment.json").read_text())["experiment"]
    assert (stored["eval_every"], stored["eval_episodes"]) == (50, 50)  # screening's defaults
    run_config = json.loads(
        (out / "robust_il0" / "runs" / "none_seed0" / "config.json").read_text()
    )["train"]
    assert (run_config["eval_every"], run_config["eval_episodes"]) == (50, 50)
    assert screening_row("robust_il0", out / "robust_il0").learnings == 2
    assert "| robust_il0 |" in (out / "screening.md").read_text()
    before = (out / "robust_il0" / "runs" / "none_seed0" / "model.pt").read_bytes()
    capsys.readouterr()
    assert main(argv) == 0  # again: resumes (nothing left to learn), the same table
    assert (out / "robust_il0" / "runs" / "none_seed0" / "model.pt").read_bytes() == before
    assert list(csv.DictReader((out / "screening.csv").open())) == rows
    assert main([*argv[:-1], "--learnings", "3", "--no-progress"]) == 2  # other settings
    assert "another experiment's settings" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--cells", "nowhere", "nowhere is not a cell"),
        ("--methods", "dta", "must include none"),
        ("--eval-episodes", "0", "--eval-episodes 0 must be >= 1"),
        ("--eval-every", "-1", "--eval-every -1 must be >= 0"),
    ],
)
def test_bad_screen_arguments_exit_2(tmp_path: Path, capsys, option, value, message) -> None:
    out = tmp_path / "bad"
    assert main(["screen", "--out", str(out), option, value]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_the_ladder_has_the_issues_cells() -> None:
    assert LADDER["paper_store_timeouts"] == {"preset": "paper", "store_timeouts": True}
    assert [LADDER[f"circle_crossing_{n}"]["num_humans"] for n in (1, 3, 5)] == [1, 3, 5]
    assert [LADDER[f"robust_il{n}"]["il_episodes"] for n in (0, 30, 300)] == [0, 30, 300]
    assert LADDER["crowdnav_reward"]["reward"] == "crowdnav"
