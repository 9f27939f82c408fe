"""The shapers a run's settings name: the robot's, the learned humans', a trained run's.

The library glue between :mod:`crowdnav_pz.agents` (the learner, which takes any shaper) and
:mod:`crowdnav_pz.shaping` (the shapers, which know nothing of the learner).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crowdnav_pz import ROBOT, human_name
from crowdnav_pz.agents.policies.cadrl import CADRLPolicy
from crowdnav_pz.agents.training.play import Shaper
from crowdnav_pz.agents.training.rundir import CHECKPOINT_FILE, check_checkpoint, read_torch
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.shaping import (
    Subgoal,
    SubgoalSeries,
    behind_human,
    make_shaper,
    resolve_options,
)


def check_shaping_settings(config: TrainConfig, source: Path) -> None:
    """Refuse a run's shaping settings that no shaper takes: an unknown method (``shaping``,
    ``human_shaping``), an option the method does not take or a value out of its range; a
    ``ValueError`` naming ``source`` (the run's ``config.json``) and the field. ``evaluate``,
    ``record`` and ``diagnose`` check a run with this before they use it."""
    try:
        resolve_options(config.shaping, config.shaping_options)
    except ValueError as error:
        raise ValueError(f"{source}: shaping_options: {error}") from None
    try:
        resolve_options(config.human_shaping)
    except ValueError as error:
        raise ValueError(f"{source}: human_shaping: {error}") from None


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


def trained_shaper(run_dir: Path, config: TrainConfig) -> tuple[Shaper, dict[str, Any] | None]:
    """The run's shaper with its learned state (DTA's V) when the checkpoint holds one, and
    that state (to restore before each replayed episode: replaying must not learn)."""
    shaper = build_shaper(config)
    path = Path(run_dir) / CHECKPOINT_FILE
    stored = None
    if path.exists():
        stored = read_torch(path, check_checkpoint)["shaper"]
        if isinstance(stored, dict) and stored:
            try:
                shaper.load_state_dict(stored)
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError(f"{path}: shaping state does not fit the run ({error})") from None
        else:
            stored = None
    return shaper, stored


def attach_lookahead(policy: CADRLPolicy, shaper: Shaper, config: TrainConfig) -> None:
    """Give ``policy`` the shaped lookahead its run trained and was tested with
    (``shape_lookahead``): ``shaper``'s ``F`` of each candidate next state."""
    if config.shaping_options.get("shape_lookahead"):
        policy.lookahead_shaping = shaper.lookahead_shaping
