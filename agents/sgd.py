"""``crowdnav_pz.agents.sgd``, the path of :mod:`crowdnav_pz.agents.training.sgd` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.sgd import *  # noqa: F403
