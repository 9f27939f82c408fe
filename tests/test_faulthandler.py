"""The suite prints a stack when a test aborts, crashes or hangs (issue 25): pytest's
faulthandler plugin is on, with ``faulthandler_timeout`` from pyproject.toml.

A native abort (a Rust panic in a reader, a C assertion) kills the pytest process at once;
without a stack, CI's log would only show that the run stopped.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SUITE_BUDGET = 600.0
"""The whole suite's time budget (s): no single test may need longer."""


def test_faulthandler_is_on_with_a_timeout_within_the_suites_budget(
    pytestconfig: pytest.Config,
) -> None:
    assert pytestconfig.pluginmanager.has_plugin("faulthandler")
    timeout = float(pytestconfig.getini("faulthandler_timeout"))
    assert 60.0 <= timeout <= SUITE_BUDGET
    ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "no:faulthandler" not in ini.get("addopts", "")
    assert "no:faulthandler" not in os.environ.get("PYTEST_ADDOPTS", "")


def test_a_test_that_aborts_prints_its_stack_with_the_projects_settings(tmp_path: Path) -> None:
    test = tmp_path / "test_abort.py"
    test.write_text(
        textwrap.dedent(
            """
            import os

            def deep_in_a_reader():
                os.abort()

            def test_that_aborts():
                deep_in_a_reader()
            """
        )
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONFAULTHANDLER", "PYTEST_ADDOPTS")}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-c",
            str(ROOT / "pyproject.toml"),
            "--rootdir",
            str(tmp_path),
            "-p",
            "no:cacheprovider",
            str(test),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
        check=False,
    )
    assert result.returncode != 0
    assert "Fatal Python error: Aborted" in result.stderr
    assert 'test_abort.py", line 5 in deep_in_a_reader' in result.stderr
    assert "in test_that_aborts" in result.stderr
