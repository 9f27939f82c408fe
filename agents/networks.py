"""``crowdnav_pz.agents.networks``, the path of :mod:`crowdnav_pz.agents.policies.networks` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.networks import *  # noqa: F403
