"""crowdnav_pz: the CrowdNav world as a PettingZoo environment (numpy only, no torch).

Importing the package registers ``crowdnav_pz/CrowdNav-v0`` with PettingZoo's registry
(``crowdnav/CrowdNav-v0``, the old id, still works for one release, with a deprecation
warning)::

    import crowdnav_pz, pettingzoo
    env = pettingzoo.make("parallel", "crowdnav_pz/CrowdNav-v0")

and two single-agent views with Gymnasium's (``crowdnav_pz.agents.views.envs``; imported only by
``make``)::

    import crowdnav_pz, gymnasium
    env = gymnasium.make("crowdnav_pz/RobotNav-v0")   # the robot acts, ORCA humans
    env = gymnasium.make("crowdnav_pz/HumanNav-v0")   # human 0 acts, ORCA robot and humans
    envs = gymnasium.make_vec("crowdnav_pz/RobotNav-v0", num_envs=1024)   # 1024 worlds at once

and the batched worlds themselves, every agent acting (:mod:`crowdnav_pz.vector`)::

    from crowdnav_pz.vector import CrowdNavVectorEnv
    worlds = CrowdNavVectorEnv(1024, num_humans=5, scenario="circle_crossing")

The mechanics live in pure modules: :mod:`crowdnav_pz.dynamics` (kinematics),
:mod:`crowdnav_pz.geometry` (closest approach, goal arrival), :mod:`crowdnav_pz.rewards`
(reward presets), :mod:`crowdnav_pz.observation` (layout), :mod:`crowdnav_pz.scenarios`
(starts and goals); :mod:`crowdnav_pz.crowdnav_v0` composes them into the env, and
:mod:`crowdnav_pz.vector` into ``N`` worlds at once, both by the rules of
:mod:`crowdnav_pz.episode` (agents, action checks, outcomes, termination).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import gymnasium
from pettingzoo import aec_registry, parallel_registry, register

from crowdnav_pz.config import ROBOT, CrowdNavConfig, human_name
from crowdnav_pz.crowdnav_v0 import OUTCOMES, CrowdNavEnv, env, parallel_env, raw_env
from crowdnav_pz.rewards import REWARD_PRESETS, RewardConfig
from crowdnav_pz.scenarios import SCENARIOS

ENV_ID = "crowdnav_pz/CrowdNav-v0"
"""The id under which the env is registered with PettingZoo (both ``aec`` and ``parallel``):
the package's one namespace, as the Gymnasium ids'."""
ROBOT_NAV_ID = "crowdnav_pz/RobotNav-v0"
"""Gymnasium id of ``crowdnav_pz.agents.views.envs.RobotNavEnv`` (the robot acts)."""
HUMAN_NAV_ID = "crowdnav_pz/HumanNav-v0"
"""Gymnasium id of ``crowdnav_pz.agents.views.envs.HumanNavEnv`` (one human acts)."""
GYMNASIUM_IDS: dict[str, str] = {
    ROBOT_NAV_ID: "crowdnav_pz.agents.views.envs:RobotNavEnv",
    HUMAN_NAV_ID: "crowdnav_pz.agents.views.envs:HumanNavEnv",
}
"""Gymnasium ids of the single-agent views and their entry points (strings: registering them
imports nothing from ``agents``)."""
VECTOR_ENTRY_POINTS: dict[str, str] = {
    ROBOT_NAV_ID: "crowdnav_pz.agents.views.vector_envs:RobotNavVectorEnv",
}
"""Native vector envs: ``gymnasium.make_vec(id, num_envs=N)`` builds these (N worlds in one
call) instead of a ``SyncVectorEnv`` of single envs."""

try:
    __version__ = version("crowdnav-pz")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

if ENV_ID not in parallel_registry:
    register("parallel", ENV_ID, entry_point="crowdnav_pz.crowdnav_v0:parallel_env")
if ENV_ID not in aec_registry:
    register("aec", ENV_ID, entry_point="crowdnav_pz.crowdnav_v0:env")
for _gym_id, _entry_point in GYMNASIUM_IDS.items():
    if _gym_id not in gymnasium.registry:
        gymnasium.register(
            _gym_id,
            entry_point=_entry_point,
            vector_entry_point=VECTOR_ENTRY_POINTS.get(_gym_id),
        )

__all__ = [
    "ENV_ID",
    "GYMNASIUM_IDS",
    "HUMAN_NAV_ID",
    "OUTCOMES",
    "REWARD_PRESETS",
    "ROBOT",
    "ROBOT_NAV_ID",
    "SCENARIOS",
    "VECTOR_ENTRY_POINTS",
    "CrowdNavConfig",
    "CrowdNavEnv",
    "RewardConfig",
    "env",
    "human_name",
    "parallel_env",
    "raw_env",
]
