"""Recording cost: per env step, per episode, and per RL training episode (``--record-every 1``).

Run ``python -m crowdnav_pz.benchmarks.bench_record``. Three figures, each the best of several
repeats:

* an ORCA-driven episode of the default world played plain and through
  :class:`crowdnav_pz.viz.recorder.RecordingWrapper` (the added time per step and per episode);
* RL training episodes (CADRL decisions, 100 SGD batches each, DTA shaping) with and without
  ``Trainer(record=...)`` recording every episode, each to its own ``.rrd`` file as
  ``train --record-every 1`` does: the ratio is the issue's target (<= 1.25).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.experiment.recording import training_recorder
from crowdnav_pz.experiment.shapers import build_shaper
from crowdnav_pz.viz.rrd import recorded_env


def bench_episode(repeat: int, episodes: int) -> tuple[float, float, int]:
    """Milliseconds per ORCA episode plain and recorded, and the episode's steps."""
    orca = ORCAPolicy()

    def robot(observation, _):
        return orca.act(observation)

    env = parallel_env()
    steps = play_episode(env, robot, orca, 0).steps
    plain, recorded = [], []
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(repeat):
            start = time.perf_counter()
            for seed in range(episodes):
                play_episode(env, robot, orca, seed)
            plain.append((time.perf_counter() - start) / episodes)
            start = time.perf_counter()
            with recorded_env(env, Path(folder) / "bench.rrd") as recording:
                for seed in range(episodes):
                    play_episode(recording, robot, orca, seed)
            recorded.append((time.perf_counter() - start) / episodes)
    return min(plain) * 1e3, min(recorded) * 1e3, steps


def bench_training(repeat: int, episodes: int) -> tuple[float, float]:
    """Milliseconds per RL training episode without and with recording every episode."""
    config = TrainConfig(seed=4, shaping="dta", il_episodes=30, episodes=episodes, test_episodes=1)
    results = {False: [], True: []}
    with tempfile.TemporaryDirectory() as folder:
        for attempt in range(repeat):
            for record in (False, True):
                out = Path(folder) / f"run_{attempt}_{record}"
                hook = training_recorder(out, 1) if record else None
                trainer = Trainer(
                    config, out, shaper=build_shaper(config), progress=False, record=hook
                )
                trainer._prepare_directory(resume=False)
                trainer.imitate()
                trainer.phase = 1
                trainer.robot.copy_to_target()
                start = time.perf_counter()
                trainer.reinforce()
                results[record].append((time.perf_counter() - start) / episodes)
    return min(results[False]) * 1e3, min(results[True]) * 1e3


def figures(quick: bool = True, repeat: int | None = None, episodes: int | None = None) -> list:
    """:func:`main`'s rows as :class:`crowdnav_pz.benchmarks.suite.Figure` (quick: 3 repeats x 10
    episodes)."""
    from crowdnav_pz.benchmarks.suite import Figure

    torch.set_num_threads(1)
    repeat = repeat or (3 if quick else 5)
    episodes = episodes or (10 if quick else 20)
    plain, recorded, steps = bench_episode(repeat, episodes)
    train_plain, train_recorded = bench_training(repeat, episodes)
    return [
        Figure(f"ORCA episode ({steps} steps), plain", plain, "ms"),
        Figure("ORCA episode, recorded", recorded, "ms"),
        Figure("recording cost per step", (recorded - plain) / steps * 1e3, "us"),
        Figure("RL training episode (100 SGD batches), plain", train_plain, "ms"),
        Figure("RL training episode, --record-every 1", train_recorded, "ms"),
        Figure("ratio recorded / plain", train_recorded / train_plain, "x", target="<= 1.25"),
    ]


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="repeats (best is reported)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per repeat")
    options = parser.parse_args()
    torch.set_num_threads(1)
    plain, recorded, steps = bench_episode(options.repeat, options.episodes)
    train_plain, train_recorded = bench_training(options.repeat, options.episodes)
    rows = [
        (f"ORCA episode ({steps} steps), plain", plain, "ms", ""),
        ("ORCA episode, recorded", recorded, "ms", ""),
        ("recording cost per step", (recorded - plain) / steps * 1e3, "us", ""),
        ("RL training episode (100 SGD batches), plain", train_plain, "ms", ""),
        ("RL training episode, --record-every 1", train_recorded, "ms", ""),
        ("ratio recorded / plain", train_recorded / train_plain, "x", "1.25"),
    ]
    print(f"| {'figure':46s} | {'best':>9s} | unit | target |")
    print(f"|{'-' * 48}|{'-' * 11}|------|--------|")
    for name, value, unit, target in rows:
        print(f"| {name:46s} | {value:9.2f} | {unit:4s} | {target:>6s} |")


if __name__ == "__main__":
    main()
