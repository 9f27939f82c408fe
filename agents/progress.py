"""``crowdnav_pz.agents.progress``, the path of :mod:`crowdnav_pz.agents.training.progress` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.progress import *  # noqa: F403
