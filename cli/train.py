"""``crowdnav-pz train`` and ``crowdnav-pz evaluate``: a CADRL learning in a run directory."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from crowdnav_pz import REWARD_PRESETS, ROBOT, SCENARIOS, CrowdNavConfig, human_name
from crowdnav_pz.agents.episodes import Shaper
from crowdnav_pz.agents.runfiles import check_output_directory, read_json
from crowdnav_pz.agents.train import (
    EPSILON_SCHEDULES,
    HUMAN_POLICIES,
    HUMAN_SHAPING_METHODS,
    TrainConfig,
    Trainer,
    TrainingInterrupted,
    evaluate_policy,
    load_human_policies,
    load_run,
)
from crowdnav_pz.shaping import (
    SHAPING_METHODS,
    SHAPING_OPTION_HELP,
    Subgoal,
    SubgoalSeries,
    behind_human,
    make_shaper,
    resolve_options,
)

# option name -> (TrainConfig field, type, help); defaults come from TrainConfig
_SETTINGS: dict[str, tuple[str, type, str]] = {
    "--seed": ("seed", int, "seed of every generator (default 0)"),
    "--episodes": ("episodes", int, "RL episodes (default 1001)"),
    "--il-episodes": ("il_episodes", int, "imitation episodes (default 300)"),
    "--test-episodes": ("test_episodes", int, "greedy test episodes (default 500)"),
    "--il-epochs": ("il_epochs", int, "imitation epochs (default 50)"),
    "--train-batches": ("train_batches", int, "SGD batches per RL episode (default 100)"),
    "--target-update": ("target_update", int, "episodes between target copies (default 50)"),
    "--checkpoint-every": ("checkpoint_every", int, "episodes between checkpoints (default 20)"),
    "--capacity": ("capacity", int, "replay memory capacity (default 100000)"),
}
# shaping option flags -> (option name, type, methods that take it)
_SHAPING_FLAGS: dict[str, tuple[str, type, str]] = {
    "--dta-alpha-v": ("alpha_v", float, "dta"),
    "--dta-gamma-v": ("gamma_v", float, "dta"),
    "--dta-update-on-failure": ("update_on_failure", bool, "dta"),
    "--nrs-eta": ("eta", float, "nrs"),
    "--zero-terminal-potential": ("zero_terminal_potential", bool, "dta, nrs"),
    "--shape-lookahead": ("shape_lookahead", bool, "dta, nrs"),
}
_WORLD: dict[str, tuple[str, type, str]] = {
    "--num-humans": ("num_humans", int, "number of humans (default 1)"),
}


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``train``'s options (defaults None: unset options keep stored settings)."""
    parser.add_argument("--out", type=Path, required=True, help="run directory")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    for option, (_, kind, text) in {**_SETTINGS, **_WORLD}.items():
        parser.add_argument(option, type=kind, default=None, help=text)
    parser.add_argument(
        "--shaping", choices=SHAPING_METHODS, default=None, help="reward shaping (default none)"
    )
    for option, (name, kind, _) in _SHAPING_FLAGS.items():
        text = SHAPING_OPTION_HELP[name]
        if kind is bool:
            parser.add_argument(option, action="store_const", const=True, default=None, help=text)
        else:
            parser.add_argument(option, type=kind, default=None, help=text)
    parser.add_argument(
        "--human",
        choices=HUMAN_POLICIES,
        default=None,
        help="the humans' policy: orca (default), linear, or cadrl (one learner per human, "
        "trained alongside the robot)",
    )
    parser.add_argument(
        "--human-shaping",
        choices=HUMAN_SHAPING_METHODS,
        default=None,
        help="reward shaping of learned humans (needs --human cadrl; default none): subgoals "
        "'pass behind each other agent', the method's default options",
    )
    parser.add_argument(
        "--human-model",
        choices=("constant_velocity", "orca"),
        default=None,
        help="the robot's lookahead model of the humans (default constant_velocity)",
    )
    parser.add_argument(
        "--epsilon-schedule", choices=EPSILON_SCHEDULES, default=None, help="default paper"
    )
    parser.add_argument(
        "--constrained-actions",
        action="store_const",
        const=True,
        default=None,
        help="headings within +-pi/6 of the current one",
    )
    parser.add_argument(
        "--store-timeouts",
        action="store_const",
        const=True,
        default=None,
        help="also learn from timeout episodes (CrowdNav drops them)",
    )
    parser.add_argument("--scenario", choices=SCENARIOS, default=None, help="default paper")
    parser.add_argument("--reward", choices=REWARD_PRESETS, default=None, help="default paper")
    parser.add_argument(
        "--record-every",
        type=int,
        default=None,
        metavar="K",
        help="record RL episodes 0, K, 2K, ... to OUT/recordings/rl_episodes_<first>.rrd, one "
        "file per checkpoint interval (not a run setting)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``evaluate``'s options."""
    parser.add_argument("run", type=Path, help="a finished run directory")
    parser.add_argument("--episodes", type=int, default=None, help="test episodes (default: run's)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_arguments(namespace: argparse.Namespace) -> TrainConfig:
    """The run's settings: stored ones on ``--resume``, defaults otherwise; given options win."""
    base = TrainConfig()
    stored_path = namespace.out / "config.json"
    if namespace.resume and stored_path.exists():
        record = read_json(stored_path)
        if not isinstance(record, dict) or "train" not in record:
            raise ValueError(f"{stored_path}: not a crowdnav-pz run configuration")
        try:
            base = TrainConfig.from_dict(record["train"])
        except ValueError as error:
            raise ValueError(f"{stored_path}: {error}") from None
    given: dict[str, Any] = {}
    for option, (name, _, _) in _SETTINGS.items():
        value = getattr(namespace, option[2:].replace("-", "_"))
        if value is not None:
            given[name] = value
    for name in ("shaping", "human", "human_shaping", "human_model", "epsilon_schedule"):
        if getattr(namespace, name) is not None:
            given[name] = getattr(namespace, name)
    for name in ("constrained_actions", "store_timeouts"):
        if getattr(namespace, name) is not None:
            given[name] = True
    options = {
        name: getattr(namespace, flag[2:].replace("-", "_"))
        for flag, (name, _, _) in _SHAPING_FLAGS.items()
        if getattr(namespace, flag[2:].replace("-", "_")) is not None
    }
    method = given.get("shaping", base.shaping)
    if options or "shaping" in given:
        stored = base.shaping_options if method == base.shaping else {}
        given["shaping_options"] = resolve_options(method, {**stored, **options})
    world: dict[str, Any] = {}
    if namespace.num_humans is not None:
        world["num_humans"] = namespace.num_humans
    if namespace.scenario is not None:
        world["scenario"] = namespace.scenario
    if namespace.reward is not None:
        world["reward"] = namespace.reward
    if world:
        fields = {f.name: getattr(base.world, f.name) for f in dataclasses.fields(CrowdNavConfig)}
        given["world"] = CrowdNavConfig(**{**fields, **world})
    return dataclasses.replace(base, **given) if given else base


def format_evaluation(metrics: dict[str, Any]) -> str:
    """One line of the headline metrics (then one per learned human, if any)."""
    humans = "".join(
        f"\n{name}: success={m['success_rate']:.3f} collision={m['collision_rate']:.3f} "
        f"timeout={m['timeout_rate']:.3f} truncated={m['truncated_rate']:.3f} "
        f"total_reward={m['total_reward']:.4f}"
        for name, m in metrics.get("humans", {}).items()
    )
    return _headline(metrics) + humans


def _headline(metrics: dict[str, Any]) -> str:
    nav_success = metrics.get("navigation_time_success")
    return (
        f"success={metrics['success_rate']:.3f} collision={metrics['collision_rate']:.3f} "
        f"timeout={metrics['timeout_rate']:.3f} navigation_time={metrics['navigation_time']:.2f}s "
        f"(successes: {'-' if nav_success is None else f'{nav_success:.2f}s'}) "
        f"total_reward={metrics['total_reward']:.4f} episodes={metrics['episodes']}"
    )


def build_shaper(config: TrainConfig) -> Shaper:
    """The shaper a run's settings name (``none`` gives the no-op shaper)."""
    return make_shaper(
        config.shaping,
        gamma=config.step_discount,
        num_humans=config.world.num_humans,
        **config.shaping_options,
    )


def human_series(config: TrainConfig, index: int) -> SubgoalSeries:
    """Human ``index``'s subgoal series: "pass behind" each other agent it observes.

    The others in a human's observation are the robot first, then the other humans in index
    order; subgoal ``k`` (named ``behind robot_0``, ``behind human_<j>``) is the robot's cone
    test (:func:`crowdnav_pz.shaping.behind_human`) on the ``k``-th of them: a chain for one other
    agent, unordered (a DAG without edges) for several, as the robot's default series.
    """
    count = config.world.num_humans  # the others of a human: the robot and num_humans - 1
    names = [ROBOT, *(human_name(j) for j in range(count) if j != index)]

    def subgoal(k: int) -> Subgoal:
        return Subgoal(f"behind {names[k]}", lambda observations: behind_human(observations, k))

    subgoals = [subgoal(k) for k in range(count)]
    return SubgoalSeries.chain(subgoals) if count == 1 else SubgoalSeries(subgoals)


def build_human_shapers(config: TrainConfig) -> list[Shaper]:
    """One shaper per learned human (``config.human_shaping``, the method's default options,
    :func:`human_series`); empty without learned humans."""
    return [
        make_shaper(
            config.human_shaping,
            gamma=config.human_step_discount,
            num_humans=config.world.num_humans,
            series=human_series(config, index),
        )
        for index in range(len(config.learned_humans))
    ]


def train_main(namespace: argparse.Namespace) -> int:
    """Run ``train``."""
    config = config_from_arguments(namespace)
    check_output_directory(namespace.out)  # before the Trainer allocates its replay memory
    record = None
    if namespace.record_every is not None:
        from crowdnav_pz.cli.record import training_recorder

        record = training_recorder(
            namespace.out,
            namespace.record_every,
            segment=config.checkpoint_every,
            learned=config.learned_humans,
        )
    trainer = Trainer(
        config,
        namespace.out,
        shaper=build_shaper(config),
        progress=not namespace.no_progress,
        record=record,
        human_shapers=build_human_shapers(config) if config.learned_humans else None,
    )
    try:
        metrics = trainer.run(resume=namespace.resume)
    except TrainingInterrupted as stop:
        print(f"crowdnav-pz train: {stop}")
        return 130
    print(format_evaluation(metrics))
    print(f"run directory: {namespace.out}")
    return 0


def evaluate_main(namespace: argparse.Namespace) -> int:
    """Run ``evaluate``: greedy test episodes of a trained run, printed as JSON."""
    from crowdnav_pz.cli.record import attach_lookahead, trained_shaper

    config, policy = load_run(namespace.run)
    if config.shaping_options.get("shape_lookahead"):  # tested with its shaped lookahead
        attach_lookahead(policy, trained_shaper(namespace.run, config)[0], config)
    episodes = config.test_episodes if namespace.episodes is None else namespace.episodes
    metrics = evaluate_policy(
        policy,
        config,
        episodes,
        progress=not namespace.no_progress,
        learned=load_human_policies(namespace.run, config),
    )
    print(json.dumps(metrics, indent=2, sort_keys=True))
    print(format_evaluation(metrics))
    return 0
