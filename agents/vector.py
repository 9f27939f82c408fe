"""``crowdnav_pz.agents.vector``, the path of :mod:`crowdnav_pz.agents.views.vector_envs` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.views.vector_envs import *  # noqa: F403
