"""``crowdnav_pz.agents.rundir``, the path of :mod:`crowdnav_pz.agents.training.rundir` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.rundir import *  # noqa: F403
