"""Several seeds trained together (their SGD batched over the seeds) give each seed's solo
bytes: every run file, with one or three humans, after a stop and a resume, and through
``reproduce --seeds-per-process``.

Tiny budgets: 10 imitation, 12 RL episodes (an evaluation every 4 on 3 scenarios), 4 tests.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

import crowdnav_pz.agents.training.train as train_module
from crowdnav_pz.agents.training.seeds import SeedGroup, run_together, train_together
from crowdnav_pz.agents.training.train import Trainer, TrainingInterrupted
from crowdnav_pz.cli.main import main
from crowdnav_pz.experiment.plan import ExperimentConfig
from crowdnav_pz.experiment.shapers import build_shaper


def _configs(method: str, seeds: range, humans: int = 1):
    experiment = ExperimentConfig(
        preset="robust", scenario="circle_crossing", num_humans=humans, il_episodes=10,
        episodes=12, test_episodes=4, eval_every=4, eval_episodes=3, store_timeouts=humans > 1,
        methods=(method,),
    )  # fmt: skip
    return [experiment.train_config(method, seed) for seed in seeds]


def _trainers(configs, root: Path) -> list[Trainer]:
    return [
        Trainer(config, root / f"seed{config.seed}", shaper=build_shaper(config), progress=False)
        for config in configs
    ]


def _files(run: Path) -> dict[str, bytes]:
    """Every file of a run directory (provenance.json included: same machine, same code)."""
    return {p.name: p.read_bytes() for p in sorted(run.iterdir())}


def _same_as_alone(configs, together_root: Path, solo_root: Path) -> None:
    for trainer in _trainers(configs, solo_root):
        trainer.run()
    for config in configs:
        name = f"seed{config.seed}"
        solo, together = _files(solo_root / name), _files(together_root / name)
        assert set(solo) == set(together) and "model.pt" in solo
        for file in solo:
            assert together[file] == solo[file], f"seed {config.seed}: {file}"


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize(("method", "humans", "count"), [("dta", 1, 3), ("nrs", 3, 2)])
def test_seeds_trained_together_give_their_solo_bytes(method, humans, count, tmp_path):
    configs = _configs(method, range(count), humans)
    results = train_together(_trainers(configs, tmp_path / "together"))
    assert len(results) == count and all("success_rate" in result for result in results)
    _same_as_alone(configs, tmp_path / "together", tmp_path / "solo")


def test_a_seed_stopped_early_resumes_alone_in_the_group_with_its_solo_bytes(tmp_path, monkeypatch):
    configs = _configs("none", range(3))
    trainers = _trainers(configs, tmp_path / "together")
    calls = {"rl": 0}
    original = train_module.fault_point

    def stop_seed_one(point: str) -> None:
        original(point)
        if point == "rl.episode":
            calls["rl"] += 1
            if calls["rl"] == 8:  # round 3 (RL episode 2) of seed 1: its Ctrl-C
                trainers[1].request_stop()

    monkeypatch.setattr(train_module, "fault_point", stop_seed_one)
    outcomes = run_together(trainers)
    assert isinstance(outcomes[1], TrainingInterrupted) and "after RL episode 3" in str(outcomes[1])
    assert all(isinstance(outcomes[k], dict) for k in (0, 2))
    monkeypatch.setattr(train_module, "fault_point", original)
    # the finished seeds are only read; seed 1 continues from its checkpoint, alone in its group
    resumed = train_together(_trainers(configs, tmp_path / "together"), resume=True)
    assert resumed[0] == outcomes[0] and resumed[2] == outcomes[2]
    _same_as_alone(configs, tmp_path / "together", tmp_path / "solo")


def test_what_cannot_train_together_is_refused(tmp_path):
    a, b = _configs("none", range(2))
    other = dataclasses.replace(b, rl_learning_rate=0.002)
    with pytest.raises(ValueError, match="differ in more than their seed"):
        train_together(_trainers([a, other], tmp_path))
    humans = dataclasses.replace(a, humans="cadrl")
    with pytest.raises(ValueError, match="learned humans"):
        train_together([Trainer(humans, tmp_path / "h", progress=False)])
    trainer = _trainers([a], tmp_path / "net")[0]
    trainer.robot.network = torch.nn.Sequential(torch.nn.Linear(13, 1))
    with pytest.raises(ValueError, match="CADRL's MLP value network only, not Sequential"):
        SeedGroup([trainer.robot])


def test_reproduce_with_seeds_per_process_writes_the_same_files(tmp_path):
    common = [
        "--quick", "--learnings", "2", "--methods", "none,distance", "--il-episodes", "5",
        "--episodes", "6", "--test-episodes", "2", "--eval-every", "3", "--eval-episodes", "2",
        "--workers", "2", "--no-progress",
    ]  # fmt: skip
    for name, per_process in (("alone", "1"), ("together", "2")):
        arguments = ["reproduce", "--out", str(tmp_path / name), *common]
        assert main([*arguments, "--seeds-per-process", per_process]) == 0
    alone = sorted(p for p in (tmp_path / "alone").rglob("*") if p.is_file())
    assert len(alone) > 30
    for path in alone:
        twin = tmp_path / "together" / path.relative_to(tmp_path / "alone")
        assert twin.read_bytes() == path.read_bytes(), path.relative_to(tmp_path / "alone")
    assert main(["reproduce", "--out", str(tmp_path / "x"), "--seeds-per-process", "0"]) == 2
