"""``crowdnav_pz.agents.linear``, the path of :mod:`crowdnav_pz.agents.policies.linear` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.linear import *  # noqa: F403
