"""``crowdnav_pz.agents.presets``, the path of :mod:`crowdnav_pz.agents.training.presets` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.presets import *  # noqa: F403
