"""Robot and learned humans trained together with RLlib's multi-agent PPO, then evaluated and
recorded.

::

    pip install -e ".[rllib]"      # ray[rllib] 2.61 (gymnasium 1.2.2), in its own venv
    python examples/rllib_multiagent.py train --out runs/rllib --scenario circle_crossing \\
        --num-humans 5 --iterations 50 --workers 2
    python examples/rllib_multiagent.py evaluate runs/rllib --episodes 500
    python examples/rllib_multiagent.py record runs/rllib --out runs/rllib/replay --episodes 2
    crowdnav-pz view runs/rllib/replay

``train`` runs PPO (:func:`crowdnav_pz.integrations.rllib.ppo_config`) with one module for
the robot and one shared by the humans (``--orca-humans``: the robot alone, the humans on
ORCA, the comparison), ``--shaping`` on the robot's reward (``--shape-humans`` also the
humans'), locally (``--workers`` env runners on this machine) or on a Ray cluster
(``--address``). Each iteration appends a row to ``curves.csv`` (env steps, wall seconds,
mean episode return of the robot and of a human, mean episode length) and the algorithm is
checkpointed into ``checkpoint/`` every ``--checkpoint-every`` iterations and at the end;
``--resume`` continues from it (Ctrl-C stops at the next iteration, checkpointed).
``evaluate`` plays the greedy policies (the Gaussians' means) on episodes seeded from
1,000,000 and writes ``evaluation.json``: the robot's success, collision and timeout rates
and mean time to goal, and the humans' success rate (the share of humans that reached their
goal). ``record`` writes those episodes to ``DIR/replay.rrd`` (learned humans marked),
watched with ``crowdnav-pz view`` or ``rerun``.

Loading an RLlib checkpoint runs code it holds (RLlib unpickles its files): every save writes a
checksum manifest into ``checkpoint/`` (the SHA-256 of every file), and ``train --resume``,
``evaluate`` and ``record`` refuse a checkpoint without one or with a file added, removed or
changed since the save. ``--trust`` loads it anyway: only for a checkpoint you saved yourself.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_pz import ROBOT, parallel_env
from crowdnav_pz.experiment.local_ray import start_local_ray
from crowdnav_pz.files.atomic import atomic_open, check_output_directory, holds_files

TEST_SEED = 1_000_000
"""Test episodes are seeded from here (training episodes are seeded by RLlib from --seed)."""
CURVE_FIELDS = (
    "iteration",
    "env_steps",
    "wall_s",
    "robot_return",
    "human_return",
    "episode_length",
    "episodes",
)


def _world(args: argparse.Namespace) -> dict[str, Any]:
    return {"scenario": args.scenario, "num_humans": args.num_humans}


def _env_config(args: argparse.Namespace) -> dict[str, Any]:
    config = {**_world(args), "shaping": args.shaping, "shaping_gamma": args.shaping_gamma}
    if args.shape_humans:
        config["shape_humans"] = True
    return config


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def curve_row(iteration: int, result: dict[str, Any], wall: float) -> dict[str, Any]:
    """One ``curves.csv`` row from an ``algo.train()`` result."""
    runners = result.get("env_runners", {})
    modules = runners.get("module_episode_returns_mean", {}) or {}
    robot = modules.get("robot", runners.get("episode_return_mean"))
    human = modules.get("human")
    agents = runners.get("agent_episode_returns_mean", {}) or {}
    humans = [value for name, value in agents.items() if name != ROBOT]
    return {
        "iteration": iteration,
        "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
        "wall_s": round(wall, 3),
        "robot_return": _number(agents.get(ROBOT, robot)),
        "human_return": _number(np.mean(humans)) if humans else _number(human),
        "episode_length": _number(runners.get("episode_len_mean")),
        "episodes": int(_number(runners.get("num_episodes_lifetime", 0))),
    }


def train(args: argparse.Namespace) -> dict[str, Any]:
    """``train``: PPO iterations into ``args.out`` (see the module docstring)."""
    import ray

    from crowdnav_pz.integrations.rllib import (
        check_checkpoint,
        ppo_config,
        restore_checkpoint,
        save_checkpoint,
    )

    out = args.out.resolve()
    checkpoint = out / "checkpoint"
    settings = {
        "world": _world(args),
        "learned_humans": not args.orca_humans,
        "shaping": args.shaping,
        "shaping_gamma": args.shaping_gamma,
        "shape_humans": args.shape_humans,
        "seed": args.seed,
        "workers": args.workers,
        "train_batch": args.train_batch,
        "minibatch": args.minibatch,
        "epochs": args.epochs,
        "lr": args.lr,
        "gamma": args.gamma,
    }
    if args.resume:
        stored = read_settings(out)
        if checkpoint.is_dir():  # before Ray starts: a refused checkpoint costs nothing
            check_checkpoint(checkpoint, trust=args.trust)
        if stored != settings:
            changed = sorted(k for k in settings if stored.get(k) != settings[k])
            raise ValueError(f"--resume: {out}/config.json has other settings ({changed})")
    else:
        check_output_directory(out)
        if holds_files(out):
            raise ValueError(f"--out {out} is not empty; pass --resume to continue its run")
        out.mkdir(parents=True, exist_ok=True)
        with atomic_open(out / "config.json", "w") as handle:
            json.dump(settings, handle, indent=2)
    config = ppo_config(
        _env_config(args),
        learned_humans=not args.orca_humans,
        seed=args.seed,
        workers=args.workers,
        train_batch=args.train_batch,
        minibatch=args.minibatch,
        epochs=args.epochs,
        lr=args.lr,
        gamma=args.gamma,
    )
    if args.address:
        ray.init(address=args.address, log_to_driver=False)
    else:
        start_local_ray(num_cpus=max(2, args.workers + 1), log_to_driver=False)
    stop = {"requested": False}
    previous = signal.signal(signal.SIGINT, lambda *_: stop.update(requested=True))
    try:
        algo = config.build_algo()
        rows: list[dict[str, Any]] = []
        curves = out / "curves.csv"
        if args.resume and checkpoint.is_dir():
            restore_checkpoint(algo, checkpoint, trust=args.trust)
            with curves.open() as handle:
                rows = list(csv.DictReader(handle))
        start = time.perf_counter() - (float(rows[-1]["wall_s"]) if rows else 0.0)
        first = len(rows)
        for iteration in range(first, args.iterations):
            result = algo.train()
            row = curve_row(iteration, result, time.perf_counter() - start)
            rows.append(row)
            with atomic_open(curves, "w") as handle:
                writer = csv.DictWriter(handle, fieldnames=CURVE_FIELDS, lineterminator="\n")
                writer.writeheader()
                writer.writerows(rows)
            print(
                f"iteration {iteration + 1}/{args.iterations}: {row['env_steps']} env steps, "
                f"robot return {row['robot_return']:.3f}, human return "
                f"{_number(row['human_return']):.3f}, {row['wall_s']:.0f} s",
                flush=True,
            )
            last = iteration + 1 == args.iterations
            if stop["requested"] or last or (iteration + 1) % args.checkpoint_every == 0:
                save_checkpoint(algo, checkpoint)
            if stop["requested"]:
                print(f"stopped after iteration {iteration + 1}; --resume continues", flush=True)
                break
        algo.stop()
    finally:
        signal.signal(signal.SIGINT, previous)
        ray.shutdown()
    steps = int(rows[-1]["env_steps"]) if rows else 0
    wall = float(rows[-1]["wall_s"]) if rows else 0.0
    summary = {
        "iterations": len(rows),
        "env_steps": steps,
        "wall_s": wall,
        "env_steps_per_s": steps / wall if wall else float("nan"),
    }
    with atomic_open(out / "training.json", "w") as handle:
        json.dump(summary, handle, indent=2)
    return summary


def read_settings(run: Path) -> dict[str, Any]:
    """``RUN/config.json`` as ``train`` wrote it; a ``ValueError`` naming the file and the
    field when it is not JSON, or ``world`` is not a dict or ``learned_humans`` not a bool."""
    path = run / "config.json"
    try:
        settings = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file (not a run folder of this example)") from None
    except (ValueError, RecursionError) as error:  # not JSON, not UTF-8, nested too deep
        raise ValueError(f"{path}: not a readable JSON file ({type(error).__name__})") from None
    if not isinstance(settings, dict):
        raise ValueError(f"{path}: not this example's settings (a JSON object)")
    world = settings.get("world")
    if not isinstance(world, dict) or not isinstance(world.get("num_humans"), int):
        raise ValueError(f"{path}: world={world!r:.80} must be the world's settings (a dict)")
    if not isinstance(settings.get("learned_humans"), bool):
        raise ValueError(f"{path}: learned_humans={settings.get('learned_humans')!r:.80} "
                         "must be true or false")  # fmt: skip
    return settings


def _policies(run: Path, trust: bool) -> tuple[dict[str, Any], dict[str, Any]]:
    from crowdnav_pz.integrations.rllib import load_policies

    settings = read_settings(run)
    return settings, load_policies(run / "checkpoint", settings["world"], trust=trust)


def play(settings: dict[str, Any], policies: dict[str, Any], env: Any, seed: int) -> dict:
    """One greedy episode on ``env`` (a parallel env, possibly recorded); the robot's outcome,
    its time and how many humans reached their goal."""
    from crowdnav_pz.agents.policies.orca import ORCAPolicy

    orca = ORCAPolicy(time_step=env.unwrapped.config.time_step)
    human = policies.get("human") if settings["learned_humans"] else None
    observations, infos = env.reset(seed=seed)
    arrived: set[str] = set()
    outcome, steps = None, 0
    while env.agents:
        actions = {}
        humans = [agent for agent in env.agents if agent != ROBOT]
        if humans:
            stacked = np.stack([observations[agent] for agent in humans])
            decided = human.act_batch(stacked) if human is not None else orca.act_batch(stacked)
            actions.update(zip(humans, decided, strict=True))
        if ROBOT in env.agents:
            actions[ROBOT] = policies["robot"].act(observations[ROBOT])
        observations, _, _, _, infos = env.step(actions)
        arrived.update(
            agent for agent, info in infos.items() if agent != ROBOT and info["reached_goal"]
        )
        if ROBOT in infos and infos[ROBOT]["outcome"] is not None:
            outcome, steps = infos[ROBOT]["outcome"], env.unwrapped.num_steps
    return {"outcome": outcome, "steps": steps, "humans_arrived": len(arrived)}


def evaluate(args: argparse.Namespace) -> dict[str, Any]:
    """``evaluate``: greedy test episodes; writes ``RUN/evaluation.json``."""
    run = args.run.resolve()
    settings, policies = _policies(run, args.trust)
    env = parallel_env(**settings["world"])
    episodes = [play(settings, policies, env, TEST_SEED + k) for k in range(args.episodes)]
    outcomes = [episode["outcome"] for episode in episodes]
    time_step = env.config.time_step
    times = [e["steps"] * time_step for e in episodes if e["outcome"] == "success"]
    humans = settings["world"]["num_humans"]
    result = {
        "episodes": args.episodes,
        "robot_success_rate": outcomes.count("success") / len(outcomes),
        "robot_collision_rate": outcomes.count("collision") / len(outcomes),
        "robot_timeout_rate": outcomes.count("timeout") / len(outcomes),
        "robot_time_to_goal_s": float(np.mean(times)) if times else None,
        "humans_success_rate": sum(e["humans_arrived"] for e in episodes)
        / (humans * len(episodes)),
        "learned_humans": settings["learned_humans"],
    }
    with atomic_open(run / "evaluation.json", "w") as handle:
        json.dump(result, handle, indent=2)
    print(json.dumps(result, indent=2))
    return result


def record(args: argparse.Namespace) -> Path:
    """``record``: greedy episodes into ``OUT/replay.rrd``."""
    from crowdnav_pz.viz.rrd import recorded_env

    run = args.run.resolve()
    settings, policies = _policies(run, args.trust)
    check_output_directory(args.out)
    path = args.out / "replay.rrd"
    if path.exists() and not args.force:
        raise ValueError(f"{path} exists; pass --force to replace it")
    args.out.mkdir(parents=True, exist_ok=True)
    env = parallel_env(**settings["world"])
    learned = tuple(env.possible_agents[1:]) if settings["learned_humans"] else ()
    with recorded_env(env, path, learned=learned) as recording:
        for k in range(args.episodes):
            episode = play(settings, policies, recording, TEST_SEED + k)
            print(f"episode {k}: {episode['outcome']} after {episode['steps']} steps")
    print(f"recorded {args.episodes} episode(s) to {path}")
    return path


def parser() -> argparse.ArgumentParser:
    """The command line."""
    from crowdnav_pz.integrations.rllib import TRUST_HELP

    main = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = main.add_subparsers(dest="command", required=True)
    fit = commands.add_parser("train", help="PPO iterations into --out")
    fit.add_argument("--out", type=Path, required=True, help="run folder")
    fit.add_argument("--resume", action="store_true", help="continue the run in --out")
    fit.add_argument("--scenario", default="circle_crossing", help="default circle_crossing")
    fit.add_argument("--num-humans", type=int, default=5, help="default 5")
    fit.add_argument("--orca-humans", action="store_true", help="the robot alone, humans on ORCA")
    fit.add_argument(
        "--shaping", default="none", help="none (default), distance, dta or nrs on the robot"
    )
    fit.add_argument("--shaping-gamma", type=float, default=1.0, help="F's discount (default 1)")
    fit.add_argument("--shape-humans", action="store_true", help="also shape the humans")
    fit.add_argument("--iterations", type=int, default=50, help="PPO iterations (default 50)")
    fit.add_argument("--workers", type=int, default=2, help="env runners (default 2)")
    fit.add_argument("--address", default=None, help="join this Ray cluster (default: local)")
    fit.add_argument("--seed", type=int, default=0, help="default 0")
    fit.add_argument("--train-batch", type=int, default=4000, help="env steps per iteration")
    fit.add_argument("--minibatch", type=int, default=256, help="default 256")
    fit.add_argument("--epochs", type=int, default=10, help="SGD epochs per batch (default 10)")
    fit.add_argument("--lr", type=float, default=3e-4, help="default 3e-4")
    fit.add_argument("--gamma", type=float, default=0.99, help="PPO's discount (default 0.99)")
    fit.add_argument(
        "--checkpoint-every", type=int, default=10, help="iterations between checkpoints"
    )
    fit.add_argument("--trust", action="store_true", help=f"with --resume: {TRUST_HELP}")
    test = commands.add_parser("evaluate", help="greedy test episodes of a run")
    test.add_argument("run", type=Path)
    test.add_argument("--episodes", type=int, default=500, help="default 500")
    test.add_argument("--trust", action="store_true", help=TRUST_HELP)
    show = commands.add_parser("record", help="greedy episodes of a run to OUT/replay.rrd")
    show.add_argument("run", type=Path)
    show.add_argument("--out", type=Path, required=True, help="folder for replay.rrd")
    show.add_argument("--episodes", type=int, default=2, help="default 2")
    show.add_argument("--force", action="store_true", help="replace an existing replay.rrd")
    show.add_argument("--trust", action="store_true", help=TRUST_HELP)
    return main


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; bad input is one line on stderr and exit status 2."""
    args = parser().parse_args(argv)
    for name in ("iterations", "workers", "episodes", "train_batch", "checkpoint_every"):
        value = getattr(args, name, None)
        if value is not None and value < (0 if name == "workers" else 1):
            option = "--" + name.replace("_", "-")
            print(f"rllib_multiagent: {option} {value} is out of range", file=sys.stderr)
            return 2
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    try:
        {"train": train, "evaluate": evaluate, "record": record}[args.command](args)
    except (ValueError, FileNotFoundError) as error:
        print(f"rllib_multiagent: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
