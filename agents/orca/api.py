"""``crowdnav_pz.agents.orca.api``, the path of :mod:`crowdnav_pz.agents.policies.orca.api` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.orca.api import *  # noqa: F403
