"""A pytest plugin for ``scripts/sanitize_orca.sh --with-tests``: the ORCA tests with the
sanitized build of the compiled loop (``CROWDNAV_PZ_COMPILED_ORCA``, a path) in place of the
installed one. Not collected by the suite (it lives outside ``tests/``)."""

from __future__ import annotations

import importlib.util
import os

import pytest

from crowdnav_pz.agents.policies.orca import policy as orca_policy

PATH = os.environ["CROWDNAV_PZ_COMPILED_ORCA"]
_spec = importlib.util.spec_from_file_location("crowdnav_pz.agents.policies.orca._compiled", PATH)
assert _spec is not None and _spec.loader is not None, PATH
SANITIZED = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(SANITIZED)
orca_policy._compiled = SANITIZED


def pytest_report_header(config: pytest.Config) -> str:
    """Say which build the ORCA tests call."""
    return f"compiled ORCA loop: {SANITIZED.__file__} (sanitized)"
