"""``crowdnav-pz diagnose``: value maps, greedy paths, training outcomes, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from crowdnav_pz import ROBOT, parallel_env
from crowdnav_pz.agents.policies.cadrl import evaluate, joint_states, observation_values, rotate
from crowdnav_pz.agents.training.rundir import load_run, read_episodes
from crowdnav_pz.agents.training.settings import PHASE_TEST, episode_seed
from crowdnav_pz.cli.main import main
from crowdnav_pz.experiment.diagnosis import (
    DIAGNOSIS_FILES,
    imitation_network,
    training_outcomes,
    value_map,
)
from crowdnav_pz.viz.plots import PNG_SIGNATURE

TINY = ["--il-episodes", "5", "--test-episodes", "2", "--no-progress"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """Two tiny learnings of seed 0: one with 8 RL episodes, one with none."""
    root = tmp_path_factory.mktemp("diagnose")
    made = {}
    for name, episodes in (("rl", "8"), ("imitation", "0")):
        made[name] = root / name
        argv = ["train", "--seed", "0", *TINY, "--episodes", episodes, "--out", str(made[name])]
        assert main(argv) == 0
    return made


def test_diagnose_writes_the_figures_and_their_numbers(runs, tmp_path, capsys):
    out = tmp_path / "diagnosis"
    argv = ["diagnose", str(runs["rl"]), "--out", str(out), "--resolution", "9", "--window", "3"]
    assert main(argv) == 0
    assert sorted(path.name for path in out.iterdir()) == sorted(DIAGNOSIS_FILES)
    for name in ("value_maps.png", "outcomes.png"):
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE
    record = json.loads((out / "diagnosis.json").read_text())
    rows = read_episodes(runs["rl"])
    rl = record["rl"]
    assert rl["episodes"] == len(rows) == 8
    assert rl["counts"] == {o: sum(r["outcome"] == o for r in rows)
                            for o in ("success", "collision", "timeout")}  # fmt: skip
    stored = sum(r["outcome"] != "timeout" for r in rows) / 8
    assert rl["stored_share"] == pytest.approx(stored)
    assert rl["window"] == 3
    assert record["demonstrations"] == {"episodes": 5, "distinct_robot_paths": 1}  # paper world
    for phase in ("imitation", "rl"):
        part = record[phase]
        assert part["start_distance_to_goal"] == pytest.approx(8.0)  # (0, -4) to (0, 4)
        assert part["closest_distance_to_goal"] <= part["start_distance_to_goal"]
        assert part["greedy_outcome"] in ("success", "collision", "timeout")
    text = capsys.readouterr().out
    assert "imitation: greedy" in text and "stored share" in text
    # a second call refuses to overwrite; --force overwrites
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err
    assert main([*argv, "--force", "--window", "50"]) == 0  # 8 RL episodes: a window of 8
    assert json.loads((out / "diagnosis.json").read_text())["rl"]["window"] == 8


def test_the_replayed_imitation_is_the_runs_own(runs):
    config, policy = load_run(runs["imitation"])  # no RL: model.pt is the imitated network
    network = imitation_network(config)
    for ours, theirs in zip(network.state_dict().values(), policy.network.state_dict().values(),
                            strict=True):  # fmt: skip
        assert torch.equal(ours, theirs)


def test_value_map_is_the_pairwise_value_of_the_moved_robot(runs):
    config, policy = load_run(runs["rl"])
    env = parallel_env(config.world)
    observations, _ = env.reset(seed=episode_seed(config.seed, PHASE_TEST, 0))
    start = np.asarray(observations[ROBOT], dtype=np.float64)
    values = value_map(policy.network, start, (-2.0, 2.0, -3.0, 3.0), 5)
    assert values.values.shape == (5, 5)
    assert list(values.xs) == [-2.0, -1.0, 0.0, 1.0, 2.0]
    moved = start.copy()
    moved[0:4] = [1.0, -1.5, 0.0, 0.0]  # column 3, row 1
    expected = evaluate(policy.network, rotate(joint_states(moved))).min()
    assert values.values[1, 3] == pytest.approx(expected, rel=1e-6)
    assert observation_values(policy.network, moved[None, :])[0] == pytest.approx(expected)
    assert values.best() in [(float(x), float(y)) for x in values.xs for y in values.ys]
    with pytest.raises(ValueError, match="resolution=1 must be"):
        value_map(policy.network, start, (-2.0, 2.0, -3.0, 3.0), 1)


def test_training_outcomes_counts_and_running_shares():
    rows = [{"outcome": o} for o in ("timeout", "collision", "success", "timeout", "success")]
    dropped = training_outcomes(rows, store_timeouts=False, window=2)
    assert dropped["counts"] == {"success": 2, "collision": 1, "timeout": 2}
    assert dropped["stored_share"] == pytest.approx(0.6) and dropped["first_success"] == 2
    assert dropped["last_success_share"] == 0.5
    curves = dropped["curves"]
    assert list(curves["episodes"]) == [1, 2, 3, 4]
    assert list(curves["success"]) == [0.0, 0.5, 0.5, 0.5]
    assert list(curves["stored"]) == [0.5, 1.0, 0.5, 0.5]
    kept = training_outcomes(rows, store_timeouts=True, window=2)
    assert kept["stored_share"] == 1.0 and list(kept["curves"]["stored"]) == [1.0] * 4
    none = training_outcomes([], store_timeouts=False, window=3)
    assert none["stored_share"] is None and none["first_success"] is None
    assert len(none["curves"]["episodes"]) == 0
    with pytest.raises(ValueError, match="window=0 must be"):
        training_outcomes(rows, store_timeouts=False, window=0)


@pytest.mark.parametrize(
    ("extra", "mentions"),
    [
        (["--resolution", "1"], "--resolution 1"),  # as typed
        (["--resolution", "502"], "--resolution 502"),
        (["--window", "0"], "--window 0"),
    ],
)
def test_diagnose_rejects_bad_options_before_writing(runs, tmp_path, capsys, extra, mentions):
    out = tmp_path / "never"
    assert main(["diagnose", str(runs["rl"]), "--out", str(out), *extra]) == 2
    assert mentions in capsys.readouterr().err and not out.exists()


def test_diagnose_of_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["diagnose", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert str(tmp_path) in capsys.readouterr().err and not (tmp_path / "out").exists()
