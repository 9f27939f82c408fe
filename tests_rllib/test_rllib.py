"""RLlib over the parallel env (the ``rllib`` extra, its own venv: ray[rllib] pins gymnasium
1.2.2). Run with ``pytest tests_rllib`` there; ``.ci/run`` does."""

from __future__ import annotations

import csv
import json
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest
import ray
import torch
from ray.rllib.utils.pre_checks.env import check_multiagent_environments

import crowdnav_pz
from crowdnav_pz.experiment.local_ray import start_local_ray
from crowdnav_pz.files.manifest import MANIFEST_FILE
from crowdnav_pz.integrations.rllib import (
    load_policies,
    make_multi_agent_env,
    make_robot_env,
    module_path,
    policy_mapping,
    ppo_config,
    restore_checkpoint,
    save_checkpoint,
)

WORLD = {"scenario": "circle_crossing", "num_humans": 2}
TINY = {"train_batch": 200, "minibatch": 100, "epochs": 1, "hidden": (32, 32)}
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "rllib_multiagent.py"


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    start_local_ray(num_cpus=2, log_to_driver=False)
    yield
    ray.shutdown()


def _example():
    import importlib.util

    spec = importlib.util.spec_from_file_location("rllib_multiagent", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["rllib_multiagent"] = module
    spec.loader.exec_module(module)
    return module


def test_the_env_passes_rllibs_checks_plain_and_shaped() -> None:
    check_multiagent_environments(make_multi_agent_env(WORLD))
    shaped = make_multi_agent_env({**WORLD, "shaping": "dta", "shape_humans": True})
    check_multiagent_environments(shaped)
    observations, _ = shaped.reset(seed=0)
    assert set(observations) == {"robot_0", "human_0", "human_1"}
    robot = make_robot_env({**WORLD, "shaping": "distance"})
    observation, _ = robot.reset(seed=0)
    assert robot.observation_space.contains(observation)
    assert [policy_mapping(agent) for agent in observations] == ["robot", "human", "human"]


def _train(seed: int, iterations: int = 2, **kwargs):
    algo = ppo_config(WORLD, seed=seed, workers=0, **TINY, **kwargs).build_algo()
    results = [algo.train() for _ in range(iterations)]
    return algo, results


def _returns(results) -> list[dict]:
    return [result["env_runners"]["agent_episode_returns_mean"] for result in results]


def _losses(results) -> list[tuple[float, ...]]:
    return [
        tuple(
            float(result["learners"][module][name])
            for module in ("robot", "human")
            for name in ("policy_loss", "vf_loss", "entropy")
        )
        for result in results
    ]


def _weights_equal(first, second, module: str = "robot") -> bool:
    state, other = first.get_module(module).state_dict(), second.get_module(module).state_dict()
    return all(torch.equal(value, other[key]) for key, value in state.items())


def test_a_seed_repeats_the_training_and_a_checkpoint_restores_it(tmp_path: Path) -> None:
    algo, results = _train(seed=3)
    again, repeated = _train(seed=3)
    # the same episodes, the same learning: returns, losses and weights
    assert _returns(results) == _returns(repeated) and _losses(results) == _losses(repeated)
    assert _weights_equal(algo, again) and _weights_equal(algo, again, "human")
    other, differing = _train(seed=4, iterations=2)
    assert _losses(differing) != _losses(results) and not _weights_equal(algo, other)
    checkpoint = save_checkpoint(algo, tmp_path / "checkpoint")
    assert (checkpoint / MANIFEST_FILE).is_file()
    restored = ppo_config(WORLD, seed=3, workers=0, **TINY).build_algo()
    restore_checkpoint(restored, checkpoint)
    for module in ("robot", "human"):
        state = restored.get_module(module).state_dict()
        assert all(
            torch.equal(v, algo.get_module(module).state_dict()[k]) for k, v in state.items()
        )
    # the checkpoint's modules as greedy crowdnav-pz policies, without the algorithm
    policies = load_policies(checkpoint, WORLD)
    assert set(policies) == {"robot", "human"}
    env = crowdnav_pz.parallel_env(**WORLD)
    observations, _ = env.reset(seed=0)
    robot = policies["robot"]
    action = robot.act(observations["robot_0"])
    assert action.shape == (2,) and action.dtype == np.float32
    assert env.action_space("robot_0").contains(action)
    module = algo.get_module("robot")
    inputs = module.forward_inference({"obs": torch.as_tensor(observations["robot_0"][None])})
    mean = inputs["action_dist_inputs"][0, :2].numpy()
    np.testing.assert_allclose(
        action,
        np.clip(mean, env.action_space("robot_0").low, env.action_space("robot_0").high),
        rtol=1e-6,
    )
    batch = np.stack([observations["human_0"], observations["human_1"]])
    assert policies["human"].act_batch(batch).shape == (2, 2)
    for trained in (algo, again, other, restored):
        trained.stop()


def test_the_robot_alone_against_orca_humans_has_one_module(tmp_path: Path) -> None:
    algo, results = _train(seed=0, iterations=1, learned_humans=False)
    assert results[0]["env_runners"]["num_env_steps_sampled_lifetime"] >= 200
    save_checkpoint(algo, tmp_path / "checkpoint")
    algo.stop()
    assert set(load_policies(tmp_path / "checkpoint", WORLD)) == {"robot"}


def test_load_policies_refuses_a_folder_that_is_no_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="has no checksum manifest"):
        load_policies(tmp_path)
    with pytest.raises(ValueError, match="not an RLlib checkpoint"):
        load_policies(tmp_path, trust=True)


class Payload:
    """A pickle that creates ``marker`` when it is loaded: what a planted file could run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple:
        return (Path.touch, (self.marker,))


def test_a_planted_pickle_in_a_real_checkpoint_is_refused_unless_trusted(tmp_path: Path) -> None:
    algo, _ = _train(seed=0, iterations=1, learned_humans=False)
    checkpoint = save_checkpoint(algo, tmp_path / "checkpoint")
    plain = tmp_path / "plain"  # saved without a manifest, as before manifests existed
    algo.save(str(plain))
    module = next(p for p in module_path(checkpoint, "x").parent.iterdir() if p.is_dir())
    states = sorted(module.glob("*.pkl"))
    assert states, sorted(module.iterdir())  # RLlib keeps the module's state as a pickle
    marker = tmp_path / "payload_ran"
    states[0].write_bytes(pickle.dumps(Payload(marker)))
    with pytest.raises(ValueError, match="changed since the save") as refused:
        load_policies(checkpoint, WORLD)
    assert str(states[0]) in str(refused.value) and "runs code it holds" in str(refused.value)
    with pytest.raises(ValueError, match="changed since the save"):
        restore_checkpoint(algo, checkpoint)
    assert not marker.exists()
    with pytest.raises(ValueError, match="has no checksum manifest"):
        load_policies(plain, WORLD)
    assert set(load_policies(plain, WORLD, trust=True)) == {"robot"}
    with pytest.raises(Exception):  # noqa: B017 - whatever RLlib makes of the payload's result
        load_policies(checkpoint, WORLD, trust=True)
    assert marker.exists()  # trusted: RLlib unpickled the planted file, and its code ran
    algo.stop()


def test_the_example_trains_resumes_evaluates_and_records(tmp_path: Path, capsys) -> None:
    example = _example()
    run = tmp_path / "run"
    common = ["--scenario", "circle_crossing", "--num-humans", "2", "--workers", "0",
              "--train-batch", "200", "--minibatch", "100", "--epochs", "1"]  # fmt: skip
    ray.shutdown()  # the example starts its own
    try:
        assert example.main(["train", "--out", str(run), "--iterations", "1", *common]) == 0
        assert example.main(["train", "--out", str(run), "--iterations", "1", *common]) == 2
        assert "not empty" in capsys.readouterr().err
        resumed = ["train", "--out", str(run), "--iterations", "2", "--resume", *common]
        assert example.main(resumed) == 0
        rows = list(csv.DictReader((run / "curves.csv").open()))
        assert [row["iteration"] for row in rows] == ["0", "1"]
        assert int(rows[1]["env_steps"]) > int(rows[0]["env_steps"])
        assert example.main(["evaluate", str(run), "--episodes", "3"]) == 0
        evaluation = json.loads((run / "evaluation.json").read_text())
        assert evaluation["episodes"] == 3 and 0.0 <= evaluation["humans_success_rate"] <= 1.0
        rates = [evaluation[f"robot_{name}_rate"] for name in ("success", "collision", "timeout")]
        assert sum(rates) == pytest.approx(1.0)
        replay = tmp_path / "replay"
        assert example.main(["record", str(run), "--out", str(replay), "--episodes", "2"]) == 0
        from crowdnav_pz.viz.rrd import inspect_recording

        summaries = inspect_recording(replay / "replay.rrd")
        assert len(summaries) == 2
        assert example.main(["record", str(run), "--out", str(replay)]) == 2
        capsys.readouterr()
        (run / "checkpoint" / "planted.pkl").write_bytes(b"planted after the save")
        assert example.main(["evaluate", str(run), "--episodes", "1"]) == 2
        error = capsys.readouterr().err
        assert "planted.pkl: not in crowdnav_pz_manifest.json" in error and "--trust" in error
        assert example.main(["evaluate", str(run), "--episodes", "1", "--trust"]) == 0
    finally:
        start_local_ray(num_cpus=2, log_to_driver=False)
