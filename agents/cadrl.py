"""``crowdnav_pz.agents.cadrl``, the path of :mod:`crowdnav_pz.agents.policies.cadrl` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.cadrl import *  # noqa: F403
