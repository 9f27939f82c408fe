"""Subgoals for several humans: behind each human in any order (the default, a partial order
without edges) or in turn (``chain_subgoals``, a chain), through the factory, the method names,
the CLI and a run's records."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import run_cli

from crowdnav_pz.experiment.methods import ABLATION_METHODS, parse_method
from crowdnav_pz.shaping import (
    SERIES_OPTIONS,
    SHAPING_OPTIONS,
    SubgoalSeries,
    behind_human_subgoal,
    default_series,
    make_shaper,
    resolve_options,
)

GAMMA = 0.9**0.25


def cones(*behind: bool) -> np.ndarray:
    """A robot observation ``[own 9 | (px, py, vx, vy, r) per human]``: robot at the origin,
    goal at (0, 10), human ``i`` at ``(0, 2 (i + 1))`` walking away from the robot (the robot
    is behind it, 180 degrees) iff ``behind[i]``, else towards it (in front, 0 degrees)."""
    values = [0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 10.0, 1.0, 0.0]
    for i, b in enumerate(behind):
        values += [0.0, 2.0 * (i + 1), 0.0, 1.0 if b else -1.0, 0.3]
    return np.array(values, dtype=np.float32)


def test_chained_default_series_has_one_state_per_prefix():
    chain = default_series(3, chain=True)
    assert chain.is_chain and chain.num_states == 4
    assert chain.edges == (
        ("behind human_0", "behind human_1"),
        ("behind human_1", "behind human_2"),
    )
    unordered = default_series(3)
    assert not unordered.is_chain and unordered.edges == () and unordered.num_states == 8
    # one human: both are the paper's chain [behind human_0]
    assert default_series(1, chain=True).names == default_series(1).names
    assert default_series(1, chain=True).num_states == default_series(1).num_states == 2
    # chained, more than 12 humans fit (n + 1 states)
    assert default_series(20, chain=True).num_states == 21
    with pytest.raises(ValueError, match="chain=1 must be True or False"):
        default_series(3, chain=1)


def test_a_human_passed_out_of_turn_counts_only_in_the_unordered_series():
    chain, unordered = default_series(3, chain=True), default_series(3)
    # behind human_1 first: the unordered series records it, the chain waits for human_0
    assert unordered.achieved(unordered.advance(0, cones(False, True, False))) == {"behind human_1"}
    z = chain.advance(0, cones(False, True, False))
    assert z == 0 and chain.achieved(z) == frozenset()
    z = chain.advance(z, cones(True, True, False))  # human_0 now; human_1 was not available
    assert chain.achieved(z) == {"behind human_0"}
    z = chain.advance(z, cones(False, True, False))
    assert chain.achieved(z) == {"behind human_0", "behind human_1"}
    z = chain.advance(z, cones(False, False, True))
    assert z == chain.num_states - 1


@pytest.mark.parametrize("method", ["dta", "nrs"])
def test_factory_builds_the_chain_and_records_the_option_only_when_set(method):
    assert "chain_subgoals" in SHAPING_OPTIONS[method] and "chain_subgoals" in SERIES_OPTIONS
    assert "chain_subgoals" not in resolve_options(method)
    assert resolve_options(method, {"chain_subgoals": True})["chain_subgoals"] is True
    chained = make_shaper(method, gamma=GAMMA, num_humans=3, chain_subgoals=True)
    assert chained.series.is_chain and chained.series.num_states == 4
    plain = make_shaper(method, gamma=GAMMA, num_humans=3)
    assert not plain.series.is_chain and plain.series.num_states == 8
    # the shaper's own options (its state) hold only what configures the shaper itself
    assert chained.options == plain.options == resolve_options(method)
    with pytest.raises(ValueError, match="chain_subgoals=2 must be True or False"):
        make_shaper(method, gamma=GAMMA, num_humans=3, chain_subgoals=2)
    custom = SubgoalSeries([behind_human_subgoal(0), behind_human_subgoal(1)])
    with pytest.raises(ValueError, match="a custom series fixes its own order"):
        make_shaper(method, gamma=GAMMA, num_humans=2, series=custom, chain_subgoals=True)


def test_dta_value_table_has_one_entry_per_abstract_state():
    chained = make_shaper("dta", gamma=GAMMA, num_humans=3, chain_subgoals=True)
    plain = make_shaper("dta", gamma=GAMMA, num_humans=3)
    assert len(chained.values) == 4 and len(plain.values) == 8
    # a chained shaper's state does not load into an unordered one
    with pytest.raises(ValueError):
        plain.load_state_dict(chained.state_dict())


def test_method_name_and_ablation():
    method = parse_method("dta+chain_subgoals")
    assert method.name == "dta+chain_subgoals"
    assert method.shaping_options["chain_subgoals"] is True
    assert method.label == "CADRL+DTA (chain_subgoals)"
    assert "dta+chain_subgoals" not in ABLATION_METHODS


def test_a_run_with_chained_subgoals_records_it_and_resumes_exactly(tmp_path):
    """Killed mid-learning and resumed, a chained run ends with the uninterrupted run's bytes
    (the DTA table of 4 chained states restored from its checkpoint)."""

    def args(out):
        return [
            "train", "--preset", "robust", "--shaping", "dta", "--chain-subgoals",
            "--scenario", "circle_crossing", "--num-humans", "3", "--il-episodes", "4",
            "--episodes", "6", "--test-episodes", "2", "--eval-every", "0",
            "--checkpoint-every", "1", "--out", str(out), "--no-progress",
        ]  # fmt: skip

    straight, killed = tmp_path / "straight", tmp_path / "killed"
    assert run_cli(*args(straight)).returncode == 0
    config = json.loads((straight / "config.json").read_text())
    assert config["train"]["shaping_options"]["chain_subgoals"] is True
    assert run_cli(*args(killed), fault="rl.episode@3:kill").returncode != 0
    assert run_cli("train", "--out", str(killed), "--resume", "--no-progress").returncode == 0
    for name in ("model.pt", "episodes.csv", "checkpoint.pt"):
        assert (killed / name).read_bytes() == (straight / name).read_bytes(), name
