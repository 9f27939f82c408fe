"""The module paths ``agents/`` had before its split by job still import, and give the very
objects of the modules that now hold them (so ``isinstance`` checks, registrations and
monkeypatching of the new modules see one class, one function)."""

from __future__ import annotations

import importlib
from types import ModuleType

import gymnasium
import pytest

MOVED = {
    "crowdnav_pz.agents.cadrl": "crowdnav_pz.agents.policies.cadrl",
    "crowdnav_pz.agents.linear": "crowdnav_pz.agents.policies.linear",
    "crowdnav_pz.agents.mlp": "crowdnav_pz.agents.policies.mlp",
    "crowdnav_pz.agents.networks": "crowdnav_pz.agents.policies.networks",
    "crowdnav_pz.agents.rotation": "crowdnav_pz.agents.policies.rotation",
    "crowdnav_pz.agents.registry": "crowdnav_pz.agents.policies.registry",
    "crowdnav_pz.agents.orca": "crowdnav_pz.agents.policies.orca",
    "crowdnav_pz.agents.orca.api": "crowdnav_pz.agents.policies.orca.api",
    "crowdnav_pz.agents.orca.policy": "crowdnav_pz.agents.policies.orca.policy",
    "crowdnav_pz.agents.orca.solver": "crowdnav_pz.agents.policies.orca.solver",
    "crowdnav_pz.agents.policies": "crowdnav_pz.agents.policies.driver",
    "crowdnav_pz.agents.views": "crowdnav_pz.agents.views.envs",
    "crowdnav_pz.agents.vector": "crowdnav_pz.agents.views.vector_envs",
    "crowdnav_pz.agents.config": "crowdnav_pz.agents.training.settings",
    "crowdnav_pz.agents.episodes": "crowdnav_pz.agents.training.play",
    "crowdnav_pz.agents.train": "crowdnav_pz.agents.training.train",
    "crowdnav_pz.agents.learner": "crowdnav_pz.agents.training.learner",
    "crowdnav_pz.agents.sgd": "crowdnav_pz.agents.training.sgd",
    "crowdnav_pz.agents.replay": "crowdnav_pz.agents.training.replay",
    "crowdnav_pz.agents.rundir": "crowdnav_pz.agents.training.rundir",
    "crowdnav_pz.agents.presets": "crowdnav_pz.agents.training.presets",
    "crowdnav_pz.agents.evaluation": "crowdnav_pz.agents.training.evaluation",
    "crowdnav_pz.agents.progress": "crowdnav_pz.agents.training.progress",
    "crowdnav_pz.experiment.runs": "crowdnav_pz.experiment.trained_runs",
}
"""Old module path -> the module that holds its contents now."""


def _public(module: ModuleType) -> list[str]:
    names = getattr(module, "__all__", None)
    if names is None:
        names = [name for name in vars(module) if not name.startswith("_")]
    return sorted(names)


@pytest.mark.parametrize(("old", "new"), sorted(MOVED.items()))
def test_an_old_path_gives_the_new_modules_objects(old: str, new: str) -> None:
    old_module, new_module = importlib.import_module(old), importlib.import_module(new)
    assert old_module is not new_module
    names = _public(new_module)
    assert names, new
    missing = [name for name in names if not hasattr(old_module, name)]
    assert not missing, f"{old} lacks {missing}"
    other = [name for name in names if getattr(old_module, name) is not getattr(new_module, name)]
    assert not other, f"{old} has other objects for {other}"


def test_the_public_names_the_docs_show_are_the_moved_ones() -> None:
    from crowdnav_pz.agents import config, orca, policies, views
    from crowdnav_pz.agents.policies import driver
    from crowdnav_pz.agents.policies import orca as new_orca
    from crowdnav_pz.agents.training import settings
    from crowdnav_pz.agents.views import envs

    assert orca.orca_velocities is new_orca.orca_velocities
    assert orca.ORCAPolicy is new_orca.ORCAPolicy
    assert new_orca.ORCAPolicy.__module__ == "crowdnav_pz.agents.policies.orca.policy"
    for name in ("PolicyDriver", "load_policy", "POLICY_NAMES", "make_policy", "Policy"):
        assert getattr(policies, name) is getattr(driver, name), name
    assert views.RobotNavEnv is envs.RobotNavEnv and views.HumanNavEnv is envs.HumanNavEnv
    # the settings' make_policy was renamed (two functions of one name); the old name stays
    assert config.make_policy is settings.make_robot_policy
    assert not hasattr(settings, "make_policy")
    assert policies.make_policy is not config.make_policy


def test_the_gymnasium_ids_build_the_moved_views() -> None:
    from crowdnav_pz.agents.views import HumanNavEnv, RobotNavEnv
    from crowdnav_pz.agents.views.vector_envs import RobotNavVectorEnv

    robot = gymnasium.make("crowdnav_pz/RobotNav-v0")
    human = gymnasium.make("crowdnav_pz/HumanNav-v0")
    vector = gymnasium.make_vec(
        "crowdnav_pz/RobotNav-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    try:
        assert type(robot.unwrapped) is RobotNavEnv
        assert type(human.unwrapped) is HumanNavEnv
        assert type(vector.unwrapped) is RobotNavVectorEnv
    finally:
        robot.close()
        human.close()
        vector.close()
