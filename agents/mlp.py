"""``crowdnav_pz.agents.mlp``, the path of :mod:`crowdnav_pz.agents.policies.mlp` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.policies.mlp import *  # noqa: F403
