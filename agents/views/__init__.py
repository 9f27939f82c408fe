"""Gymnasium views of the parallel env: one agent acts, the others run fixed policies.

:mod:`~crowdnav_pz.agents.views.envs` holds the single-world views (RobotNav, HumanNav) and
:mod:`~crowdnav_pz.agents.views.vector_envs` the ``N``-world RobotNav view over the native
vector env (:mod:`crowdnav_pz.vector`). This package's own names are those of ``envs``, so
``from crowdnav_pz.agents.views import RobotNavEnv`` reads as it did when this was one module.
"""

from crowdnav_pz.agents.views import envs
from crowdnav_pz.agents.views.envs import *  # noqa: F403

__all__ = list(envs.__all__)
