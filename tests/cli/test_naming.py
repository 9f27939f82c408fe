"""One naming scheme: ``humans`` is the humans' policy everywhere (the settings, ``--humans``,
the views' ``humans=``), ``human`` one human (``HumanNav-v0(human=0)``); the earlier names
still work for one release, with a one-line warning, and old run files still load."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.cli.main import build_parser


def test_old_run_files_with_human_load_as_humans() -> None:
    data = TrainConfig(humans="linear").to_dict()
    assert data["humans"] == "linear" and "human" not in data
    data["human"] = data.pop("humans")  # a config.json of an earlier version
    assert TrainConfig.from_dict(data) == TrainConfig(humans="linear")
    with pytest.raises(ValueError, match="humans 'robot' is unknown"):
        TrainConfig.from_dict({**data, "human": "robot"})


def test_rollout_human_still_works_with_a_one_line_warning() -> None:
    def rollout(*options: str) -> subprocess.CompletedProcess[str]:
        command = [sys.executable, "-m", "crowdnav_pz.cli.main", "rollout", *options]
        return subprocess.run(command, capture_output=True, text=True, check=True, timeout=120)

    new, old = rollout("--humans", "linear"), rollout("--human", "linear")
    assert old.stdout == new.stdout and new.stderr == ""
    assert old.stderr == (
        "crowdnav-pz: warning: --human is renamed --humans (same values); --human goes in a "
        "later release\n"
    )


def test_train_human_is_an_alias_of_humans_with_its_choices() -> None:
    parser = build_parser()
    with pytest.warns(FutureWarning, match="--human is renamed --humans"):
        namespace = parser.parse_args(["train", "--out", "x", "--human", "cadrl"])
    assert namespace.humans == "cadrl"
    assert parser.parse_args(["train", "--out", "x"]).humans is None  # the stored setting
    with pytest.raises(SystemExit), pytest.warns(FutureWarning):
        parser.parse_args(["train", "--out", "x", "--human", "robot"])


@pytest.mark.parametrize("command", ["train", "rollout"])
def test_help_shows_humans_and_not_the_old_name(command: str) -> None:
    parser = build_parser()
    subparsers = next(
        action for action in parser._actions if isinstance(action, argparse._SubParsersAction)
    )
    text = subparsers.choices[command].format_help()
    assert "--humans" in text and "--human " not in text and "--human\n" not in text
