"""``crowdnav_pz.agents.episodes``, the path of :mod:`crowdnav_pz.agents.training.play` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.play import *  # noqa: F403
