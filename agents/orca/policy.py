"""``crowdnav_pz.agents.orca.policy``, the path of :mod:`crowdnav_pz.agents.policies.orca.policy`
before ``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.orca.policy import *  # noqa: F403
