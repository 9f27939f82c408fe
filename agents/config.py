"""``crowdnav_pz.agents.config``, the path of :mod:`crowdnav_pz.agents.training.settings` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.agents.training.settings import *  # noqa: F403
from crowdnav_pz.agents.training.settings import (  # noqa: F401 - the name it had here
    make_robot_policy as make_policy,
)
