"""PPO at scale: Stable-Baselines3 PPO over N worlds of the native vector env, shaped or not.

::

    python examples/ppo_vector.py --shaping dta --steps 1000000 --out runs/ppo-dta

The robot learns on ``--worlds`` worlds of ``crowdnav_pz/RobotNav-v0`` (ORCA humans, all
worlds stepped in one call: ``gymnasium.make_vec``), with ``--shaping`` ``none``, ``distance``
(a goal-distance potential) or ``dta``/``nrs`` (the paper's shapers through
:class:`crowdnav_pz.integrations.shaping.ShapedRewardVector`, one DTA table for every world).
``--shaping-gamma`` is the discount in ``F = gamma Phi(s') - Phi(s)``: 1 by default (plain
potential differences; for the goal distance the progress reward ``scale (d_t - d_{t+1})``).
With PPO's own 0.99 the term ``(gamma - 1) Phi(s')`` pays the robot for standing far from the
goal, and SB3 bootstraps at the time limit with a critic that does not see the time: PPO
then learned to walk away (measured: 0 of 500 greedy successes after 1M steps, and 0 of
200 after 300k with timeouts made terminal, against 200 of 200 after 300k with 1).
Then its greedy (deterministic) policy plays ``--test-episodes`` episodes on worlds seeded
from 1,000,000 (the training worlds are seeded ``seed .. seed + worlds - 1``).

Writes into ``--out`` (refused when it is not empty): ``result.json`` (the arguments, wall
time, steps per second, the test's success / collision / timeout rates and mean time to
goal), ``curve.csv`` (per PPO rollout: steps, wall seconds, episodes ended and their
success / collision / timeout shares) and ``model.zip`` (SB3's ``PPO.load``). Needs the
``ecosystem`` extra.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from crowdnav_pz import OUTCOMES
from crowdnav_pz.agents.views.vector_envs import RobotNavVectorEnv
from crowdnav_pz.files.atomic import atomic_open, check_output_directory
from crowdnav_pz.integrations.sb3 import SB3VecEnv
from crowdnav_pz.integrations.shaping import WRAPPER_METHODS, ShapedRewardVector
from crowdnav_pz.wrappers import outcome_name

TEST_SEED = 1_000_000
"""World ``i`` of the greedy test is seeded ``TEST_SEED + i``."""


@dataclass(frozen=True)
class PPOArgs:
    """The example's settings (the command-line options, same names)."""

    shaping: str = "none"
    steps: int = 1_000_000
    worlds: int = 64
    seed: int = 0
    scenario: str = "paper"
    num_humans: int = 1
    reward: str = "paper"
    gamma: float = 0.99
    shaping_gamma: float = 1.0
    n_steps: int = 256
    batch_size: int = 2048
    n_epochs: int = 10
    learning_rate: float = 3e-4
    ent_coef: float = 0.0
    test_episodes: int = 500

    def __post_init__(self) -> None:
        if self.shaping not in WRAPPER_METHODS:
            raise ValueError(
                f"shaping={self.shaping!r} is unknown; accepted: {', '.join(WRAPPER_METHODS)}"
            )
        for name, low in (("steps", 1), ("worlds", 1), ("n_steps", 1), ("batch_size", 1),
                          ("n_epochs", 1), ("test_episodes", 0), ("seed", 0)):  # fmt: skip
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name}={value!r} must be an integer >= {low}")
        for name in ("gamma", "shaping_gamma"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be in (0, 1]")

    @property
    def world(self) -> dict[str, Any]:
        """The world's keywords."""
        return {"scenario": self.scenario, "num_humans": self.num_humans, "reward": self.reward}


class _Curve(BaseCallback):
    """Counts the outcomes of the episodes that end in each rollout; shows progress."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.rows: list[dict[str, float]] = []
        self._counts = dict.fromkeys(OUTCOMES, 0)
        self._start = time.perf_counter()
        self._bar = tqdm(total=total, unit="step", unit_scale=True, file=sys.stderr)

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            outcome = info.get("outcome")
            if outcome is not None:
                self._counts[outcome] += 1
        self._bar.update(self.training_env.num_envs)
        return True

    def _on_rollout_end(self) -> None:
        ended = sum(self._counts.values())
        row = {"steps": self.num_timesteps, "seconds": time.perf_counter() - self._start,
               "episodes": ended}  # fmt: skip
        for outcome, count in self._counts.items():
            row[outcome] = count / ended if ended else math.nan
        self.rows.append(row)
        self._bar.set_postfix(success=f"{row['success']:.2f}")
        self._counts = dict.fromkeys(OUTCOMES, 0)

    def _on_training_end(self) -> None:
        self._bar.close()


def make_envs(args: PPOArgs) -> SB3VecEnv:
    """The training worlds, shaped as asked, as an SB3 ``VecEnv``."""
    envs = RobotNavVectorEnv(args.worlds, autoreset_mode=AutoresetMode.SAME_STEP, **args.world)
    if args.shaping != "none":
        envs = ShapedRewardVector(envs, args.shaping, gamma=args.shaping_gamma)
    venv = SB3VecEnv(envs)
    venv.seed(args.seed)
    return venv


def evaluate(model: PPO, args: PPOArgs, worlds: int = 64) -> dict[str, float]:
    """The greedy policy over ``args.test_episodes`` episodes: each test world plays its share
    in order (no bias towards short episodes)."""
    episodes = args.test_episodes
    worlds = max(1, min(worlds, episodes))
    envs = RobotNavVectorEnv(worlds, autoreset_mode=AutoresetMode.SAME_STEP, **args.world)
    quota = np.array([episodes // worlds + (i < episodes % worlds) for i in range(worlds)])
    played = np.zeros(worlds, dtype=int)
    counts = dict.fromkeys(OUTCOMES, 0)
    times: list[float] = []
    observations, _ = envs.reset(seed=TEST_SEED)
    dt = envs.world.time_step
    while (played < quota).any():
        actions, _ = model.predict(observations, deterministic=True)
        observations, _, terminated, truncated, infos = envs.step(actions)
        for i in np.flatnonzero(terminated | truncated).tolist():
            if played[i] < quota[i]:
                final = infos["final_info"]
                outcome = outcome_name(final["outcome"][i])
                counts[outcome] += 1
                if outcome == "success":
                    times.append(float(final["episode_steps"][i]) * dt)
                played[i] += 1
    total = max(1, episodes)
    return {
        "test_episodes": episodes,
        **{f"test_{outcome}": counts[outcome] / total for outcome in OUTCOMES},
        "test_time_to_goal_s": float(np.mean(times)) if times else None,
    }


def run(args: PPOArgs, out: Path | None = None) -> dict[str, Any]:
    """Train and test; write the files into ``out`` when given. Returns ``result.json``."""
    if out is not None:
        check_output_directory(out)
        if out.exists() and any(out.iterdir()):
            raise ValueError(f"--out {out} is not empty; choose a new directory")
    torch.set_num_threads(1)
    venv = make_envs(args)
    model = PPO(
        "MlpPolicy",
        venv,
        seed=args.seed,
        gamma=args.gamma,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.learning_rate,
        ent_coef=args.ent_coef,
        device="cpu",
        verbose=0,
    )
    curve = _Curve(args.steps)
    start = time.perf_counter()
    model.learn(args.steps, callback=curve)
    seconds = time.perf_counter() - start
    result: dict[str, Any] = {
        "args": asdict(args),
        "steps": int(model.num_timesteps),
        "wall_seconds": seconds,
        "steps_per_second": model.num_timesteps / seconds,
        **evaluate(model, args),
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads()},
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        model.save(out / "model.zip")
        with atomic_open(out / "curve.csv") as handle:
            fields = list(curve.rows[0]) if curve.rows else ["steps"]
            writer = csv.DictWriter(handle, fieldnames=fields)
            writer.writeheader()
            writer.writerows(curve.rows)
        with atomic_open(out / "result.json") as handle:
            handle.write(json.dumps(result, indent=2) + "\n")
    return result


def main(argv: list[str] | None = None) -> None:
    """Parse the options (every ``PPOArgs`` field, defaults shown by ``--help``) and run."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    for name, default in asdict(PPOArgs()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    parser.add_argument("--out", type=Path, default=None, help="directory for the result files")
    options = vars(parser.parse_args(argv))
    out = options.pop("out")
    try:
        args = PPOArgs(**options)
        result = run(args, out)
    except ValueError as error:
        parser.error(str(error))
    print(
        f"ppo_vector: {args.shaping} on {args.scenario} ({args.num_humans} humans), "
        f"{result['steps']} steps in {result['wall_seconds']:.0f} s "
        f"({result['steps_per_second']:.0f} steps/s); greedy over {args.test_episodes} episodes: "
        f"success {result['test_success']:.3f}, collision {result['test_collision']:.3f}, "
        f"timeout {result['test_timeout']:.3f}"
    )


if __name__ == "__main__":
    main()
