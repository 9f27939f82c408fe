"""A trained run loaded for use: its settings, greedy policies and shaper, ready to replay.

:func:`load_trained_run` reads a finished run directory (checked, see
:mod:`crowdnav_pz.agents.training.rundir`) and gives the robot's greedy policy with the shaped
lookahead it trained with, the learned humans' greedy policies, and the shaper with its trained
state, as ``evaluate`` and ``record`` use them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crowdnav_pz.agents.policies.cadrl import CADRLPolicy
from crowdnav_pz.agents.training.play import Shaper
from crowdnav_pz.agents.training.rundir import CONFIG_FILE, load_human_policies, load_run
from crowdnav_pz.agents.training.settings import TrainConfig
from crowdnav_pz.experiment.shapers import (
    attach_lookahead,
    check_shaping_settings,
    trained_shaper,
)


@dataclass
class TrainedRun:
    """A finished run, loaded."""

    run_dir: Path
    config: TrainConfig
    policy: CADRLPolicy
    """The robot's greedy policy (with its shaped lookahead when the run trained with one)."""
    learned: dict[str, CADRLPolicy]
    """The learned humans' greedy policies by name (empty without learned humans)."""
    shaper: Shaper | None
    """The run's shaper with its trained state (None when not loaded)."""
    shaper_state: dict[str, Any] | None
    """The shaper's trained state, to restore before each replayed episode (None: stateless)."""

    def restore_shaper(self) -> None:
        """Put the shaper back to its trained state (a replay must not learn)."""
        if self.shaper is not None and self.shaper_state is not None:
            self.shaper.load_state_dict(self.shaper_state)


def load_trained_run(run_dir: Path, *, shaper: bool | None = None) -> TrainedRun:
    """Load the finished run in ``run_dir``.

    Args:
        run_dir: the run directory.
        shaper: load the shaper with its trained state (``True``), not at all (``False``), or
            only when the policy's lookahead needs it (``None``, the run's ``shape_lookahead``).

    Raises:
        ValueError: naming the file, when the directory is not a finished run or a file is
            damaged.
    """
    run_dir = Path(run_dir)
    config, policy = load_run(run_dir)
    check_shaping_settings(config, run_dir / CONFIG_FILE)
    learned = load_human_policies(run_dir, config)
    wanted = bool(config.shaping_options.get("shape_lookahead")) if shaper is None else shaper
    loaded, state = trained_shaper(run_dir, config) if wanted else (None, None)
    if loaded is not None:
        attach_lookahead(policy, loaded, config)
    return TrainedRun(run_dir, config, policy, learned, loaded, state)
