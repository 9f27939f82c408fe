"""``crowdnav_pz.agents.registry``, the path of :mod:`crowdnav_pz.agents.policies.registry` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.registry import *  # noqa: F403
