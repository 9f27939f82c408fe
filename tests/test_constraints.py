"""constraints-dev.txt and constraints-rllib.txt: the pinned test environments agree with
pyproject.toml's ranges."""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def _pins(file: str = "constraints-dev.txt") -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for line in (ROOT / file).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        requirement = Requirement(line)
        (specifier,) = requirement.specifier  # exactly one "==" per line
        assert specifier.operator == "==", line
        name = canonicalize_name(requirement.name)
        assert name not in pins, f"{name} pinned twice"
        pins[name] = Version(specifier.version)
    return pins


def test_every_dependency_of_the_test_environment_is_pinned_inside_its_range() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = project["dependencies"] + project["optional-dependencies"]["dev"]
    pins = _pins()
    for text in requirements:
        requirement = Requirement(text)
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{name} ({text}) has no pin in constraints-dev.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"constraints-dev.txt pins {name}=={pins[name]}, outside pyproject's {text!r}"
        )
    # the CPU wheel the machine holds, and the RVO2 oracle that the README installs apart
    assert pins["torch"] == Version("2.13.0")
    assert pins["pyrvo"] == Version("0.4.3")


def test_the_rllib_environment_is_pinned_inside_the_ranges_with_its_own_gymnasium() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = project["dependencies"] + project["optional-dependencies"]["rllib"]
    pins = _pins("constraints-rllib.txt")
    for text in [*requirements, "pytest>=8"]:
        requirement = Requirement(text)
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{name} ({text}) has no pin in constraints-rllib.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"constraints-rllib.txt pins {name}=={pins[name]}, outside pyproject's {text!r}"
        )
    assert pins["gymnasium"] == Version("1.2.2")  # what ray[rllib] 2.61 pins
    assert pins["torch"] == Version("2.13.0")
