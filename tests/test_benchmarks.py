"""The benchmark suite's machinery: the table, the JSON results and one real quick module.

Timing values are never asserted (they depend on the machine), only the structure.
"""

from __future__ import annotations

import json

import pytest

from crowdnav_pz.benchmarks import bench_env, suite
from crowdnav_pz.benchmarks.suite import Figure

COLUMNS = ["figure", "ours", "anchor", "ratio", "unit"]


def stub(quick: bool = True) -> list[Figure]:
    return [
        Figure("with anchor", 2.0, "us", anchor=4.0, anchor_name="pyrvo"),
        Figure("with target", 15.0, "us", target="<= 30"),
        Figure("bare", 1.5, "ms"),
    ]


def cells(line: str) -> list[str]:
    assert line.startswith("|") and line.endswith("|")
    return [cell.strip() for cell in line[1:-1].split("|")]


def test_figure_ratio():
    assert Figure("a", 2.0, "us", 4.0, "pyrvo").ratio == pytest.approx(0.5)
    assert Figure("a", 15.0, "us", target="<= 30").ratio == pytest.approx(0.5)
    assert Figure("a", 1.25, "x", target="<= 1.25").target_value == pytest.approx(1.25)
    assert Figure("a", 1.0, "ms").ratio is None


def test_table_format():
    text = suite.table([("stub", figure) for figure in stub()])
    lines = text.splitlines()
    assert cells(lines[0]) == COLUMNS
    assert set(lines[1]) <= set("|-:")
    assert len({len(line) for line in lines}) == 1  # aligned columns
    rows = [cells(line) for line in lines[2:]]
    assert [row[0] for row in rows] == ["stub: with anchor", "stub: with target", "stub: bare"]
    assert rows[0][2] == "4.00 (pyrvo)" and rows[0][3] == "0.50"
    assert rows[1][2] == "<= 30 (target)" and rows[1][3] == "0.50"
    assert rows[2][2:4] == ["", ""] and rows[2][4] == "ms"


def check_payload(payload: dict, modules: list[str]) -> None:
    assert payload["modules"] == modules
    assert isinstance(payload["date"], str) and payload["runtime_s"] >= 0
    machine = payload["machine"]
    for key in ("platform", "python", "numpy", "torch", "cpu_count", "cpu_model"):
        assert machine[key], key
    assert "load_start" in machine and "load_end" in machine
    assert payload["figures"]
    for entry in payload["figures"]:
        assert entry["module"] in modules
        assert set(entry) >= {"name", "value", "unit", "anchor", "anchor_name", "target", "ratio"}
        assert isinstance(entry["value"], float)


def test_run_and_write_with_stub(tmp_path):
    payload = suite.run(["stub"], registry={"stub": stub})
    rows = payload.pop("rows")
    assert len(rows) == 3
    out = tmp_path / "deeper" / "results.json"
    suite.write_json(out, payload)
    saved = json.loads(out.read_text())
    check_payload(saved, ["stub"])
    assert saved["anchors"] == {"stub: with anchor": {"name": "pyrvo", "value": 4.0}}
    assert [path.name for path in out.parent.iterdir()] == ["results.json"]  # no temp file left


def test_only_rejects_unknown_modules():
    assert suite.parse_only("env, orca") == ["env", "orca"]
    assert suite.parse_only(None) == list(suite.MODULES)
    with pytest.raises(Exception, match="nope"):
        suite.parse_only("env,nope")


def test_command_line_on_env_with_tiny_loops(tmp_path, capsys, monkeypatch):
    real = bench_env.figures

    def tiny(quick: bool = True) -> list[Figure]:
        return real(quick=quick, number=20, repeat=1)

    monkeypatch.setattr(bench_env, "figures", tiny)
    out = tmp_path / "results.json"
    payload = suite.main(["--only", "env", "--out", str(out)])
    saved = json.loads(out.read_text())
    assert saved == json.loads(json.dumps(payload))
    check_payload(saved, ["env"])
    assert len(saved["figures"]) == 6  # import, --help, two steps, two lookaheads
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    assert cells(lines[0]) == COLUMNS
    assert len(lines) == 2 + len(saved["figures"])
    assert all(cells(line)[0].startswith("env: ") for line in lines[2:])
