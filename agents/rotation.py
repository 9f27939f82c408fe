"""``crowdnav_pz.agents.rotation``, the path of :mod:`crowdnav_pz.agents.policies.rotation` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.rotation import *  # noqa: F403
