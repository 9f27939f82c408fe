"""Why a learning works or fails, as files a user can look at: ``crowdnav-pz diagnose RUN``.

For one finished run directory, :func:`diagnose_run` writes into an output folder:

* ``value_maps.png``: the robot's value ``V`` (its value network's, by default CADRL's pairwise
  rule, :func:`crowdnav_pz.agents.policies.cadrl.observation_values`) over robot positions on the
  plane, at rest (velocity 0), with the humans where the first test episode starts them; left after
  imitation (the run's imitation replayed: it is deterministic, so this is the network the run's
  RL started from), right after RL (``model.pt``). On each: the greedy robot's path in the first
  test episode (solid) and its humans' (dashed), over the scene's square widened to hold the
  robot's greedy paths (a human's path may leave it), and the robot's paths in the first
  imitation demonstrations (thin, grey). A greedy robot climbs ``V``; where ``V`` is highest
  away from the goal, it walks there.
* ``outcomes.png``: over the RL episodes, the running share (window ``window``) of successes,
  collisions and timeouts, and of episodes stored in the replay memory (CrowdNav stores
  successes and collisions only, unless ``store_timeouts``): a learning whose greedy robot
  never succeeds stores only its collisions and learns from nothing else.
* ``diagnosis.json`` (checksummed JSON): the figures' numbers: per phase (``imitation``, ``rl``)
  the greedy test episode's outcome, steps, start / closest / final distance to the goal (m),
  ``V`` at the start, and where on the grid ``V`` is highest and its distance to the goal; the
  demonstrations' count of distinct robot paths; the RL episodes' outcome counts, stored share,
  first success and the last ``window`` episodes' success share (``window`` shrinks to the
  number of RL episodes for a shorter learning).

Torch is needed (the value network); the plots are drawn by :mod:`crowdnav_pz.viz.plots`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_pz import ROBOT, parallel_env
from crowdnav_pz.agents.policies.cadrl import CADRLPolicy, observation_values
from crowdnav_pz.agents.policies.networks import StateValueNetwork
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.evaluation import greedy_actors
from crowdnav_pz.agents.training.learner import stores
from crowdnav_pz.agents.training.play import Episode, play_episode
from crowdnav_pz.agents.training.rundir import read_episodes
from crowdnav_pz.agents.training.settings import (
    PHASE_IL,
    PHASE_TEST,
    TrainConfig,
    episode_seed,
    human_policy,
)
from crowdnav_pz.agents.training.train import Trainer
from crowdnav_pz.experiment.diagnosis_defaults import DIAGNOSIS_FILES, RESOLUTION, WINDOW
from crowdnav_pz.experiment.shapers import build_shaper
from crowdnav_pz.experiment.statistics import running_mean
from crowdnav_pz.experiment.trained_runs import TrainedRun, load_trained_run
from crowdnav_pz.files.atomic import check_output_directory
from crowdnav_pz.files.checked_json import write_json
from crowdnav_pz.numbers import check_int

DEMONSTRATIONS_DRAWN = 20
"""At most this many imitation demonstrations are drawn on the value maps."""
OUTCOMES: tuple[str, ...] = ("success", "collision", "timeout")


@dataclass(frozen=True)
class ValueMap:
    """``V`` over robot positions at rest, the others frozen at their start."""

    xs: np.ndarray
    """Grid x coordinates (m), ``(W,)``."""
    ys: np.ndarray
    """Grid y coordinates (m), ``(H,)``."""
    values: np.ndarray
    """``V`` at each grid point, float64 ``(H, W)`` (row ``i`` is ``ys[i]``)."""

    def best(self) -> tuple[float, float]:
        """The grid point (m) where ``V`` is highest."""
        row, column = np.unravel_index(int(np.argmax(self.values)), self.values.shape)
        return float(self.xs[column]), float(self.ys[row])


def value_map(
    network: StateValueNetwork,
    observation: np.ndarray,
    bounds: tuple[float, float, float, float],
    resolution: int = RESOLUTION,
    *,
    unicycle: bool = False,
) -> ValueMap:
    """``V`` of the robot's ``observation`` ``(9 + 5 H,)`` moved to every grid point, at rest.

    Args:
        network: the robot's value network.
        observation: the robot's observation (its goal, radius, ``v_pref`` and the others are
            kept; its position becomes each grid point, its velocity 0).
        bounds: ``(x_min, x_max, y_min, y_max)`` of the grid (m).
        resolution: grid points per axis (2 .. 501).
        unicycle: the robot is a unicycle (its heading then counts, kept as observed).
    """
    check_int("resolution", resolution, 2, 501)
    x_min, x_max, y_min, y_max = bounds
    xs = np.linspace(x_min, x_max, resolution)
    ys = np.linspace(y_min, y_max, resolution)
    grid = np.repeat(np.asarray(observation, dtype=np.float64)[None, :], resolution**2, axis=0)
    grid_x, grid_y = np.meshgrid(xs, ys)
    grid[:, 0] = grid_x.ravel()
    grid[:, 1] = grid_y.ravel()
    grid[:, 2:4] = 0.0
    values = observation_values(network, grid, unicycle=unicycle)
    return ValueMap(xs, ys, values.reshape(resolution, resolution))


def _paths(played: Episode, humans: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """The robot's path ``(T + 1, 2)`` and each human's (m) from an episode's observations."""
    observations = np.vstack([played.observations, played.final_observation[None, :]])
    robot = observations[:, 0:2].astype(np.float64)
    others = [observations[:, 9 + 5 * h : 11 + 5 * h].astype(np.float64) for h in range(humans)]
    return robot, others


def _greedy_episode(policy: CADRLPolicy, config: TrainConfig, learned: dict[str, CADRLPolicy]):
    env = parallel_env(config.world)
    seed = episode_seed(config.seed, PHASE_TEST, 0)

    def robot(observation: np.ndarray, world_state: np.ndarray) -> np.ndarray:
        return policy.act(observation, world_state=world_state)

    start, _ = env.reset(seed=seed)
    played = play_episode(env, robot, human_policy(config), seed, learned=greedy_actors(learned))
    return np.asarray(start[ROBOT], dtype=np.float64), played


def _demonstration_paths(config: TrainConfig) -> tuple[list[np.ndarray], int]:
    """The robot's paths in the first imitation demonstrations (distinct ones, at most
    :data:`DEMONSTRATIONS_DRAWN`) and how many distinct paths all of them hold."""
    world = config.il_world
    env = parallel_env(world)
    demonstrator = ORCAPolicy(time_step=world.time_step, safety_space=config.il_safety_space)
    to_action = CADRLPolicy(time_step=world.time_step, kinematics=world.robot_kinematics).to_action

    def robot(observation: np.ndarray, _: np.ndarray) -> np.ndarray:
        return to_action(demonstrator.act(observation), observation)

    humans = human_policy(config)
    seen: dict[bytes, np.ndarray] = {}
    for episode in range(config.il_episodes):
        played = play_episode(env, robot, humans, episode_seed(config.seed, PHASE_IL, episode))
        path, _ = _paths(played, world.num_humans)
        seen.setdefault(path.tobytes(), path)
    paths = list(seen.values())
    return paths[:DEMONSTRATIONS_DRAWN], len(paths)


def imitation_network(config: TrainConfig) -> StateValueNetwork:
    """The run's value network after imitation, by replaying its (deterministic) imitation."""
    trainer = Trainer(config, Path("unused"), shaper=build_shaper(config), progress=False)
    trainer.imitate()
    return trainer.policy.network


def _phase_record(
    start: np.ndarray, played: Episode, paths: np.ndarray, values: ValueMap, goal: np.ndarray
) -> dict[str, Any]:
    distances = np.hypot(*(paths - goal).T)
    best = values.best()
    nearest = (np.argmin(np.abs(values.ys - start[1])), np.argmin(np.abs(values.xs - start[0])))
    start_value = float(values.values[nearest])
    return {
        "greedy_outcome": played.outcome,
        "greedy_steps": played.steps,
        "start_distance_to_goal": float(distances[0]),
        "closest_distance_to_goal": float(distances.min()),
        "final_distance_to_goal": float(distances[-1]),
        "value_at_start": start_value,  # at the grid point nearest the start
        "value_best": float(values.values.max()),
        "value_best_at": list(best),
        "value_best_distance_to_goal": float(np.hypot(best[0] - goal[0], best[1] - goal[1])),
    }


def training_outcomes(
    rows: list[dict[str, str]], store_timeouts: bool, window: int = WINDOW
) -> dict[str, Any]:
    """The RL episodes' outcome counts, stored share, first success, and running shares.

    Args:
        rows: ``episodes.csv``'s rows (``outcome`` per RL episode, in order).
        store_timeouts: the run stores timeouts too.
        window: running-share window (>= 1).

    Returns:
        ``counts`` (outcome -> episodes), ``stored_share``, ``first_success`` (None: never),
        ``last_success_share`` (over the last ``window`` episodes; None without episodes) and
        ``curves``: ``episodes`` ``(N - window + 1,)`` with the running share per outcome and
        of stored episodes (empty when fewer than ``window`` episodes).
    """
    check_int("window", window, 1)
    outcomes = [row["outcome"] for row in rows]
    stored = np.array([stores(o, store_timeouts) for o in outcomes], dtype=float)
    successes = [k for k, o in enumerate(outcomes) if o == "success"]
    shares = {name: running_mean([o == name for o in outcomes], window) for name in OUTCOMES}
    shares["stored"] = running_mean(stored, window)
    last = outcomes[-window:]
    return {
        "episodes": len(outcomes),
        "counts": {name: outcomes.count(name) for name in OUTCOMES},
        "stored_share": float(stored.mean()) if len(stored) else None,
        "first_success": successes[0] if successes else None,
        "last_success_share": (last.count("success") / len(last)) if last else None,
        "curves": {"episodes": np.arange(len(shares["stored"])) + window - 1, **shares},
    }


def diagnose_run(
    run_dir: Path,
    out: Path,
    *,
    resolution: int = RESOLUTION,
    window: int = WINDOW,
    force: bool = False,
) -> dict[str, Any]:
    """Write :data:`DIAGNOSIS_FILES` for the finished run ``run_dir`` into ``out``.

    Raises:
        ValueError: ``run_dir`` is not a finished run, a bad ``resolution``/``window``, or
            ``out`` already holds one of the files and ``force`` is False.
    """
    from crowdnav_pz.viz.plots import CurveBand, ValuePanel, plot_curves, plot_value_maps

    check_int("resolution", resolution, 2, 501)
    check_int("window", window, 1)
    out = Path(out)
    existing = [name for name in DIAGNOSIS_FILES if (out / name).exists()]
    if existing and not force:
        raise ValueError(
            f"--out {out} already holds {', '.join(existing)}; pass --force to overwrite, or "
            "choose another folder"
        )
    run: TrainedRun = load_trained_run(Path(run_dir))
    config = run.config
    rows = read_episodes(run.run_dir)
    check_output_directory(out).mkdir(parents=True, exist_ok=True)

    world = config.world
    bounds = parallel_env(world).render_bounds
    unicycle = world.robot_kinematics == "unicycle"
    demonstrations, distinct = _demonstration_paths(config)
    imitated = CADRLPolicy(
        network=imitation_network(config),
        time_step=run.policy.time_step,
        gamma=run.policy.gamma,
        reward=run.policy.reward,
        kinematics=run.policy.kinematics,
        constrained=run.policy.constrained,
        human_model=run.policy.human_model,
    )
    record: dict[str, Any] = {
        "run": str(run.run_dir),
        "seed": config.seed,
        "preset": config.preset,
        "shaping": config.shaping,
        "il_scenario": config.il_scenario,
        "store_timeouts": config.store_timeouts,
        "demonstrations": {"episodes": config.il_episodes, "distinct_robot_paths": distinct},
    }
    phases = []
    for phase, policy, title in (
        ("imitation", imitated, "after imitation"),
        ("rl", run.policy, f"after {len(rows)} RL episodes"),
    ):
        start, played = _greedy_episode(policy, config, run.learned)
        phases.append((phase, policy, title, start, played, *_paths(played, world.num_humans)))
    # the scene's square, widened to whole metres that hold every greedy path
    reach = max(float(np.abs(entry[5]).max()) for entry in phases) + 1.0
    half = max(float(bounds[1]), float(np.ceil(reach)))
    bounds = (-half, half, -half, half)
    panels = []
    for phase, policy, title, start, played, path, human_paths in phases:
        goal = start[5:7]
        values = value_map(policy.network, start, bounds, resolution, unicycle=unicycle)
        record[phase] = _phase_record(start, played, path, values, goal)
        panels.append(
            ValuePanel(
                f"{title}: greedy {played.outcome}",
                values.xs,
                values.ys,
                values.values,
                robot_path=path,
                human_paths=tuple(human_paths),
                demonstrations=tuple(demonstrations),
                goal=(float(goal[0]), float(goal[1])),
            )
        )
    window = max(1, min(window, len(rows)))  # a short learning still gets its curves
    outcomes = training_outcomes(rows, config.store_timeouts, window)
    outcomes["window"] = window
    curves = outcomes.pop("curves")
    record["rl"].update(outcomes)
    plot_value_maps(
        out / "value_maps.png",
        panels,
        note=(
            f"{run.run_dir.name}: V over robot positions at rest, humans at the first test "
            "episode's start; solid: greedy robot, dashed: humans, grey: demonstrations"
        ),
    )
    nan = np.full(len(curves["episodes"]), np.nan)
    plot_curves(
        out / "outcomes.png",
        [
            CurveBand(
                name, curves["episodes"], curves[name], nan, "--" if name == "stored" else "-"
            )
            for name in (*OUTCOMES, "stored")
        ],
        ylabel="share of RL episodes",
        title=f"Outcomes per RL episode ({run.run_dir.name})",
        note=(
            f"running share over {window} episodes; stored (dashed): what goes to the replay memory"
        ),
    )
    write_json(out / "diagnosis.json", record)
    return record
