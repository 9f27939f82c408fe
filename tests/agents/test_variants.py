"""Learner variants and presets: recorded in config.json, deterministic, resumed exactly.

``il_scenario`` (varied demonstrations), ``value_target="monte_carlo"``, DTA's
``learn_from_demonstrations``, and ``--preset robust`` (their combination).
"""

from __future__ import annotations

import dataclasses
import json
import signal
from pathlib import Path

import numpy as np
import pytest
import torch
from support import TINY_TRAIN, file_bytes, run_cli

from crowdnav_pz import CrowdNavConfig
from crowdnav_pz.agents.training.play import returns_to_go
from crowdnav_pz.agents.training.presets import PRESET_NAMES, PRESETS, preset_shaping_options
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.cli.main import main
from crowdnav_pz.experiment.plan import ExperimentConfig
from crowdnav_pz.experiment.shapers import build_shaper
from crowdnav_pz.shaping import SHAPING_OPTIONS, make_shaper, resolve_options

CROWD = CrowdNavConfig(scenario="circle_crossing", num_humans=3)
FILES = ("episodes.csv", "evaluation.json", "config.json", "model.pt", "checkpoint.pt")


def _train_config(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / "run"
    assert main(["train", *TINY_TRAIN, *args, "--out", str(out), "--no-progress"]) == 0
    return json.loads((out / "config.json").read_text())["train"]


# ---------------------------------------------------------------------- settings
def test_new_settings_are_left_out_of_the_record_at_their_default():
    data = TrainConfig().to_dict()
    assert not {"il_scenario", "value_target", "preset"} & set(data)
    assert "learn_from_demonstrations" not in resolve_options("dta")
    assert "learn_from_demonstrations" not in make_shaper("dta", gamma=0.9, num_humans=1).options
    varied = TrainConfig(il_scenario="circle_crossing", value_target="monte_carlo")
    data = varied.to_dict()
    assert data["il_scenario"] == "circle_crossing" and data["value_target"] == "monte_carlo"
    assert TrainConfig.from_dict(data) == varied


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"il_scenario": "maze"}, "il_scenario 'maze' is unknown; accepted: same, paper"),
        ({"value_target": "mc"}, "value_target 'mc' is unknown; accepted: td, monte_carlo"),
        ({"preset": "fast"}, "preset 'fast' is unknown; accepted: paper, robust"),
        (
            {
                "il_scenario": "paper",
                "world": CrowdNavConfig(scenario="circle_crossing", num_humans=3),
            },
            "il_scenario 'paper': num_humans=3",
        ),
    ],
)
def test_bad_variant_settings_are_refused_with_the_accepted_values(settings, message):
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(")):
        TrainConfig(**settings)


def test_the_imitation_world_is_the_world_in_another_scenario():
    config = TrainConfig(il_scenario="circle_crossing")
    assert config.il_world == dataclasses.replace(config.world, scenario="circle_crossing")
    plain = TrainConfig()
    assert plain.il_world is plain.world


# ---------------------------------------------------------------------- behaviour
def _imitated(tmp_path: Path, **settings) -> Trainer:
    config = TrainConfig(il_episodes=6, il_epochs=1, episodes=0, **settings)
    trainer = Trainer(config, tmp_path / "run", shaper=build_shaper(config), progress=False)
    trainer.imitate()
    return trainer


def test_varied_demonstrations_differ_and_the_paper_world_repeats_one(tmp_path):
    def distinct(trainer: Trainer) -> int:
        states, _ = trainer.robot.memory.sample(np.random.default_rng(0), 10_000)
        return len(np.unique(states.reshape(len(states), -1), axis=0))

    same = _imitated(tmp_path / "a")
    varied = _imitated(tmp_path / "b", il_scenario="circle_crossing")
    one_episode = len(same.robot.memory) / 6  # six copies of one demonstration
    assert len(same.robot.memory) % 6 == 0 and distinct(same) == one_episode
    assert distinct(varied) > 2 * one_episode


def test_monte_carlo_targets_are_the_discounted_returns_of_the_rest_of_the_episode(tmp_path):
    config = TrainConfig(
        il_episodes=0, episodes=1, train_batches=0, value_target="monte_carlo", store_timeouts=True
    )
    trainer = Trainer(config, tmp_path / "run", progress=False)
    learner = trainer.robot
    observations = np.zeros((5, 14), dtype=np.float32)
    observations[:, 0] = np.arange(5)  # five distinct states
    observations[:, 6] = 4.0
    observations[:, 7] = 1.0
    observations[:, 9] = 3.0
    rewards = np.array([0.0, -0.1, 0.0, 0.0, 0.0])
    learner.learn(0, "timeout", observations, rewards, observations[-1])
    _, targets = learner.memory.sample(np.random.default_rng(0), 5)
    expected = returns_to_go(rewards, learner.discount).astype(np.float32)
    assert sorted(targets.tolist()) == sorted(expected.tolist())  # no bootstrap at the cut


def test_dta_learns_its_values_from_the_demonstrations_only_when_asked(tmp_path):
    options = {"gamma_v": 0.9**0.25, "alpha_v": 0.1}
    plain = _imitated(
        tmp_path / "a", shaping="dta", shaping_options=resolve_options("dta", options)
    )
    assert np.all(plain.shaper.values == 0.0)  # the paper: V is 0 until the first RL success
    taught = _imitated(
        tmp_path / "b",
        shaping="dta",
        shaping_options=resolve_options("dta", {**options, "learn_from_demonstrations": True}),
    )
    values = taught.shaper.values
    # six successful demonstrations: V(z_1) (subgoal passed) above V(z_0), both in (0, 1)
    assert 0.0 < values[0] < values[1] < 1.0


# ---------------------------------------------------------------------- presets
def test_the_paper_preset_is_every_default():
    assert PRESET_NAMES[0] == "paper"
    assert TrainConfig.from_preset("paper") == TrainConfig()
    for method in SHAPING_OPTIONS:
        assert preset_shaping_options("paper", method, 0.97) == {}


def test_the_robust_preset_is_recorded_with_every_setting_and_explicit_options_win(tmp_path):
    config = _train_config(tmp_path / "a", "--preset", "robust", "--shaping", "dta")
    assert config["preset"] == "robust" and config["il_scenario"] == "circle_crossing"
    step_discount = TrainConfig().step_discount
    assert config["shaping_options"] == resolve_options(
        "dta", {"gamma_v": step_discount, "alpha_v": 0.1, "learn_from_demonstrations": True}
    )
    given = _train_config(
        tmp_path / "b", "--preset", "robust", "--shaping", "dta", "--il-scenario", "same",
        "--dta-alpha-v", "0.5",
    )  # fmt: skip
    assert given["preset"] == "robust" and "il_scenario" not in given  # back at its default
    assert given["shaping_options"]["alpha_v"] == 0.5
    assert given["shaping_options"]["gamma_v"] == step_discount
    assert set(PRESETS["robust"].train) <= set(TrainConfig.__dataclass_fields__)


def test_a_robust_run_is_deterministic_and_resumes_exactly_after_a_kill(tmp_path):
    args = ("--preset", "robust", "--shaping", "dta", "--value-target", "monte_carlo",
            "--store-timeouts", "--seed", "2")  # fmt: skip
    runs = {}
    for name in ("a", "b"):
        runs[name] = tmp_path / name
        result = run_cli("train", *TINY_TRAIN, *args, "--out", str(runs[name]), "--no-progress")
        assert result.returncode == 0, result.stderr
    killed = tmp_path / "killed"
    command = ["train", *TINY_TRAIN, *args, "--out", str(killed), "--no-progress"]
    assert run_cli(*command, fault="rl.episode@9:kill").returncode == -signal.SIGKILL
    assert run_cli("train", "--out", str(killed), "--resume", "--no-progress").returncode == 0
    reference = file_bytes(runs["a"], FILES)
    assert file_bytes(runs["b"], FILES) == reference
    assert file_bytes(killed, FILES) == reference
    state = torch.load(killed / "checkpoint.pt", weights_only=True)
    assert state["shaper"]["options"]["learn_from_demonstrations"] is True
    assert state["shaper"]["values"][1] > 0.0  # learned from the demonstrations


def test_an_experiment_under_the_robust_preset_flips_the_presets_options():
    paper = ExperimentConfig(methods=("none", "dta"))
    assert "preset" not in paper.to_dict()
    assert paper.train_config("dta", 0) == dataclasses.replace(
        TrainConfig(), shaping="dta", shaping_options=resolve_options("dta")
    )
    robust = ExperimentConfig(
        methods=("none", "dta", "dta+learn_from_demonstrations", "dta+gamma_v=0.9"),
        preset="robust",
    )
    assert robust.to_dict()["preset"] == "robust"
    assert ExperimentConfig.from_dict(robust.to_dict()) == robust
    base = robust.train_config("dta", 3)
    assert base.seed == 3 and base.preset == "robust" and base.il_scenario == "circle_crossing"
    assert base.shaping_options["learn_from_demonstrations"] is True
    assert base.shaping_options["gamma_v"] == base.step_discount
    without = robust.train_config("dta+learn_from_demonstrations", 3).shaping_options
    assert "learn_from_demonstrations" not in without  # flipped back to the default (off)
    assert without["gamma_v"] == base.step_discount
    assert robust.train_config("dta+gamma_v=0.9", 3).shaping_options["gamma_v"] == 0.9
