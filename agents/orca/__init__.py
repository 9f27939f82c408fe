"""``crowdnav_pz.agents.orca``, the path of :mod:`crowdnav_pz.agents.policies.orca` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.orca import *  # noqa: F403
