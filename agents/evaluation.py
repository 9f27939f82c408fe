"""``crowdnav_pz.agents.evaluation``, the path of :mod:`crowdnav_pz.agents.training.evaluation`
before ``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.evaluation import *  # noqa: F403
