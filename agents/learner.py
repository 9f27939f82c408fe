"""``crowdnav_pz.agents.learner``, the path of :mod:`crowdnav_pz.agents.training.learner` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.learner import *  # noqa: F403
