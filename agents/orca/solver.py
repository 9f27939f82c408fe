"""``crowdnav_pz.agents.orca.solver``, the path of :mod:`crowdnav_pz.agents.policies.orca.solver`
before ``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.orca.solver import *  # noqa: F403
