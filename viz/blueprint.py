"""The default rerun blueprint of a crowdnav-pz recording, built in one place."""

from __future__ import annotations

import rerun.blueprint as rrb

WORLD = "world"
"""Root of the scene: ``world/robot_0``, ``world/humans/human_<i>``, ``world/cone``."""
METRICS = "metrics"
"""Root of the time series: reward, shaping, potential, abstract state, value, d_min."""
EVENTS = "events"
"""The ``TextLog`` of episode starts, subgoals, collisions, goals and outcomes."""
EPISODES = "episodes"
"""One summary row per episode (outcome, steps, min separation, subgoals), at its last step."""
DESCRIPTION = "description"
"""The world's settings as a static text document."""


def default_blueprint() -> rrb.Blueprint:
    """Top-down 2-D view of ``world`` on the left; the time series and events on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin=WORLD, name="top-down (m; rerun draws y downwards)"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=METRICS, name="metrics"),
                rrb.TextLogView(origin=EVENTS, name="events"),
                row_shares=[3, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
