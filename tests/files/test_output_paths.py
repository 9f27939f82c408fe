"""Where the commands write: ``--out`` resolved, never through a planted symbolic link."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from crowdnav_pz.cli.main import main
from crowdnav_pz.files.atomic import check_output_directory

TINY_TRAIN = ["train", "--seed", "3", "--il-episodes", "2", "--il-epochs", "1", "--episodes",
              "1", "--test-episodes", "1", "--no-progress"]  # fmt: skip


def test_the_folder_is_resolved_and_nothing_is_made(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    (tmp_path / "parent").symlink_to(tmp_path / "real")
    assert check_output_directory(tmp_path / "a" / "sub" / ".." / "x") == tmp_path / "a" / "x"
    assert check_output_directory(tmp_path / "parent" / "run") == tmp_path / "real" / "run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parent", "real"]  # nothing made
    assert check_output_directory(tmp_path / "real") == tmp_path / "real"


@pytest.mark.parametrize("dangling", [True, False])
def test_a_symbolic_link_as_the_folder_is_refused(tmp_path: Path, dangling: bool) -> None:
    target = tmp_path / "elsewhere"
    if not dangling:
        target.mkdir()
    link = tmp_path / "out"
    link.symlink_to(target)
    state = ", which does not exist" if dangling else ""
    with pytest.raises(ValueError) as raised:
        check_output_directory(link)
    assert str(raised.value) == (
        f"--out {link} is a symbolic link (to {target}{state}); pass the folder itself"
    )


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny run, trained with ``--out sub/../../run`` from inside ``a/``."""
    root = tmp_path_factory.mktemp("relative")
    (root / "a").mkdir()
    cwd = Path.cwd()
    os.chdir(root / "a")
    try:
        assert main([*TINY_TRAIN, "--out", "sub/../../run"]) == 0
    finally:
        os.chdir(cwd)
    assert not (root / "a" / "sub").exists()  # no stray folder on the way
    assert sorted(p.name for p in root.iterdir()) == ["a", "run"]
    return root / "run"


def test_train_through_dot_dot_writes_the_resolved_folder_only(run: Path) -> None:
    assert (run / "config.json").is_file() and (run / "model.pt").is_file()


@pytest.mark.parametrize("dangling", [True, False])
def test_train_into_a_symbolic_link_exits_2_and_writes_nothing(
    tmp_path: Path, dangling: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "elsewhere"
    if not dangling:
        target.mkdir()
    link = tmp_path / "out"
    link.symlink_to(target)
    assert main([*TINY_TRAIN, "--out", str(link)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--out {link} is a symbolic link (to {target}" in err[0]
    assert (not target.exists()) if dangling else list(target.iterdir()) == []


def test_record_never_writes_through_a_planted_link(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (out / "replay.rrd.partial").symlink_to(victim)  # the old fixed temporary name
    assert main(["record", str(run), "--episodes", "1", "--out", str(out)]) == 0
    assert victim.read_text() == "precious"
    replay = out / "replay.rrd"
    assert replay.is_file() and not replay.is_symlink()
    assert sorted(p.name for p in out.iterdir()) == ["replay.rrd", "replay.rrd.partial"]
    capsys.readouterr()
    link = tmp_path / "linked"
    link.symlink_to(out)
    assert main(["record", str(run), "--episodes", "1", "--out", str(link), "--force"]) == 2
    assert "is a symbolic link" in capsys.readouterr().err
