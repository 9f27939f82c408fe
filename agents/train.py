"""``crowdnav_pz.agents.train``, the path of :mod:`crowdnav_pz.agents.training.train` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.train import *  # noqa: F403
