"""``crowdnav_pz.agents.replay``, the path of :mod:`crowdnav_pz.agents.training.replay` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.replay import *  # noqa: F403
