"""Test-wide settings.

Hypothesis runs derandomized, so CI sees the same examples every time;
``HYPOTHESIS_PROFILE=explore pytest`` draws fresh random examples instead (to hunt for bugs).

The ``slow`` mark: whole modules that run subprocesses killed at fault points, experiments with
Ray, or the ecosystem learners, and single tests marked in place (a wheel build).
``pytest -m "not slow"`` runs the rest in a fraction of the time; CI runs everything.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("explore", derandomize=False, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

SLOW_MODULES: dict[str, str] = {
    "test_faults.py": "subprocesses killed and resumed at exact fault points",
    "test_reproduce.py": "whole experiments, the local and Ray backends",
    "test_ecosystem.py": "SB3, SuperSuit and TorchRL learning on the env",
}
"""Test modules whose every test is ``slow``, and why."""


def pytest_configure(config: pytest.Config) -> None:
    """Torch single-threaded, as the command line and the experiment runner train: a learning
    in a test then has the bytes of the same learning run by ``crowdnav-pz train``."""
    import torch

    torch.set_num_threads(1)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the tests of :data:`SLOW_MODULES` ``slow``."""
    for item in items:
        if item.path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
