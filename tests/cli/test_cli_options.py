"""The command line's options are made from the settings dataclasses: help and defaults are the
fields' own (crowdnav_pz.cli.options)."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from crowdnav_pz import CrowdNavConfig
from crowdnav_pz.agents.config import TrainConfig
from crowdnav_pz.cli.main import build_parser
from crowdnav_pz.cli.options import field_default, field_docs, field_help, option_name
from crowdnav_pz.cli.train import (
    SHAPING_FLAGS,
    TRAIN_CHOICES,
    TRAIN_COUNTS,
    TRAIN_FLAGS,
    add_train_arguments,
)
from crowdnav_pz.shaping import SHAPING_OPTIONS


def _train_actions() -> dict[str, argparse.Action]:
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    return {option: action for action in parser._actions for option in action.option_strings}


def test_every_setting_has_a_one_line_doc() -> None:
    for cls in (TrainConfig, CrowdNavConfig):
        docs = field_docs(cls)
        for field in dataclasses.fields(cls):
            assert docs.get(field.name), f"{cls.__name__}.{field.name} has no docstring"
            assert "\n" not in docs[field.name]
            assert "``" not in field_help(cls, field.name)


def test_train_options_carry_the_fields_docs_and_defaults() -> None:
    actions = _train_actions()
    for name in (*TRAIN_COUNTS, *TRAIN_CHOICES, *TRAIN_FLAGS):
        action = actions[option_name(name)]
        assert action.help == field_help(TrainConfig, name)
        assert action.default is None  # not given: the stored or default setting stands
        default = field_default(TrainConfig, name)
        if not isinstance(default, bool):
            assert action.help.endswith(f"(default {default})"), action.help
    assert actions["--seed"].type is int
    assert actions["--shaping"].choices == TRAIN_CHOICES["shaping"]
    assert actions["--num-humans"].help == field_help(CrowdNavConfig, "num_humans")
    assert actions["--reward"].help.endswith("(default paper)")


def test_shaping_flags_show_the_methods_defaults() -> None:
    actions = _train_actions()
    for flag, (name, methods) in SHAPING_FLAGS.items():
        default = SHAPING_OPTIONS[methods[0]][name]
        if not isinstance(default, bool):
            assert actions[flag].help.endswith(f"(default {default})"), flag


def test_field_docs_read_the_docstring_under_each_field() -> None:
    @dataclasses.dataclass
    class Settings:
        speed: float = 1.5
        """Walking speed (m/s)."""
        steps: int = 3
        untouched: bool = False
        """A switch ``with`` markup
        over two lines."""

    docs = field_docs(Settings)
    assert docs == {
        "speed": "Walking speed (m/s).",
        "untouched": "A switch ``with`` markup over two lines.",
    }
    assert field_help(Settings, "speed") == "Walking speed (m/s) (default 1.5)"
    assert field_help(Settings, "untouched") == "A switch with markup over two lines"


def test_the_whole_parser_builds_with_generated_options() -> None:
    parser = build_parser()
    namespace = parser.parse_args(["train", "--out", "x", "--il-episodes", "3", "--store-timeouts"])
    assert namespace.il_episodes == 3 and namespace.store_timeouts is True
    assert namespace.episodes is None


def test_help_version_and_argument_errors_import_no_learning_library():
    """``--help``, ``--version`` and a bad value answer without torch, rerun or matplotlib
    (each costs seconds at start-up); the benchmarks time the whole ``--help``."""
    import subprocess
    import sys

    code = (
        "import sys, contextlib, io\n"
        "from crowdnav_pz.cli.main import main\n"
        "for argv in (['--help'], ['--version'], ['train', '--help'], ['reproduce', '--help'],\n"
        "             ['diagnose', '--help'], ['record', '--help'],\n"
        "             ['train', '--out', 'x', '--episodes', '-3']):\n"
        "    out, err = io.StringIO(), io.StringIO()\n"
        "    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):\n"
        "        try:\n"
        "            main(argv)\n"
        "        except SystemExit:\n"
        "            pass\n"
        "print(sorted(m for m in ('torch', 'rerun', 'matplotlib', 'ray') if m in sys.modules))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--out", "{tmp}/x", "--seed", "-1"], "--seed -1 must be an integer >= 0"),
        (["train", "--out", "{tmp}/x", "--num-humans", "0"], "--num-humans 0 must be >= 1"),
        (["reproduce", "--out", "{tmp}/y", "--learnings", "0"], "--learnings 0 must be"),
        (["rollout", "--seed", "-5"], "--seed -5 must be an integer >= 0"),
        (
            ["train", "--out", "{tmp}/x", "--dta-alpha-v", "0.5"],
            "--dta-alpha-v applies to --shaping dta; this run's shaping is 'none' "
            "(add --shaping dta)",
        ),
    ],
)
def test_errors_name_the_options_as_typed(argv, message, tmp_path, capsys):
    from crowdnav_pz.cli.main import main

    assert main([part.replace("{tmp}", str(tmp_path)) for part in argv]) == 2
    assert message in capsys.readouterr().err
