"""Soak: a million env steps and thousands of training episodes, watching memory and numbers.

Run ``python -m crowdnav_pz.benchmarks.soak`` (not in CI; about 5-10 minutes on one core). Two
phases:

1. ``--steps`` (1,000,000) parallel-env steps in rotating worlds (the paper's, circle crossing
   with 5 humans, square crossing with 3), actions alternating per episode between uniform
   random samples of the action space and ORCA for every agent;
2. one learning with ``--episodes`` (2,000) RL episodes (DTA shaping, the paper's world,
   imitation 300 episodes), in a temporary run directory.

Throughout it samples the process's resident set size (``/proc/self/statm``) and counts the
non-finite values in observations, rewards, ``d_min`` and the training losses. It prints the
steps, episodes, peak RSS, RSS growth after warm-up, and the non-finite count, and writes them
as JSON to ``--out`` (default ``benchmarks/soak.json``, atomically).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.experiment.shapers import build_shaper
from crowdnav_pz.files.atomic import atomic_open

WORLDS = (
    {},
    {"scenario": "circle_crossing", "num_humans": 5},
    {"scenario": "square_crossing", "num_humans": 3},
)
"""The worlds phase 1 rotates through, one episode each in turn."""


def rss_mb() -> float:
    """Resident set size of this process (MB)."""
    with open("/proc/self/statm") as handle:
        pages = int(handle.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def env_phase(total_steps: int, seed: int) -> dict[str, float]:
    """``total_steps`` env steps; returns steps, episodes, RSS figures, non-finite count."""
    envs = [parallel_env(**world) for world in WORLDS]
    orca = ORCAPolicy()
    rng = np.random.default_rng(seed)
    steps = episodes = non_finite = 0
    samples: list[float] = []
    start = time.perf_counter()
    while steps < total_steps:
        env = envs[episodes % len(envs)]
        observations, _ = env.reset(seed=int(rng.integers(2**31)))
        random_actions = episodes % 2 == 0
        while env.agents and steps < total_steps:
            if random_actions:
                actions = {
                    agent: rng.uniform(env.action_space(agent).low, env.action_space(agent).high)
                    for agent in env.agents
                }
            else:
                replies = orca.act_batch(np.stack([observations[a] for a in env.agents]))
                actions = dict(zip(env.agents, replies, strict=True))
            observations, rewards, _, _, infos = env.step(actions)
            for agent, observation in observations.items():
                non_finite += int(np.size(observation) - np.isfinite(observation).sum())
                non_finite += 0 if math.isfinite(rewards[agent]) else 1
                non_finite += 0 if math.isfinite(infos[agent]["d_min"]) else 1
            steps += 1
            if steps % 20_000 == 0:
                samples.append(rss_mb())
        episodes += 1
    warm = samples[len(samples) // 10] if samples else rss_mb()
    return {
        "steps": steps,
        "episodes": episodes,
        "seconds": time.perf_counter() - start,
        "rss_peak_mb": max(samples, default=rss_mb()),
        "rss_growth_after_warmup_mb": (samples[-1] - warm) if samples else 0.0,
        "non_finite": non_finite,
    }


def training_phase(episodes: int, seed: int) -> dict[str, float]:
    """One learning of ``episodes`` RL episodes; RSS and non-finite values of its CSV."""
    config = TrainConfig(seed=seed, shaping="dta", episodes=episodes, test_episodes=10,
                         checkpoint_every=100)  # fmt: skip
    start = time.perf_counter()
    before = rss_mb()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run"
        trainer = Trainer(config, out, shaper=build_shaper(config), progress=True)
        metrics = trainer.run()
        after = rss_mb()
        with (out / "episodes.csv").open() as handle:
            rows = list(csv.DictReader(handle))
        non_finite = sum(
            0 if math.isfinite(float(row[key])) else 1
            for row in rows
            for key in ("return", "loss", "min_separation", "shaping_return")
            if row[key] != ""
        )
    return {
        "episodes": len(rows),
        "seconds": time.perf_counter() - start,
        "rss_before_mb": before,
        "rss_after_mb": after,
        "non_finite": non_finite,
        "success_rate": metrics["success_rate"],
    }


def main() -> None:
    """Run both phases, print and write the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps (phase 1)")
    parser.add_argument("--episodes", type=int, default=2000, help="RL episodes (phase 2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of both phases")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/soak.json"))
    options = parser.parse_args()
    torch.set_num_threads(1)
    result = {
        "env": env_phase(options.steps, options.seed),
        "training": training_phase(options.episodes, options.seed),
        "peak_rss_mb": 0.0,
    }
    result["peak_rss_mb"] = max(result["env"]["rss_peak_mb"], result["training"]["rss_after_mb"])
    print(json.dumps(result, indent=2))
    with atomic_open(options.out) as handle:
        handle.write(json.dumps(result, indent=2, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
