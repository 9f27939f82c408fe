"""The env against PettingZoo's own checkers, the registry, pickling and determinism."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import numpy as np
import pettingzoo
import pytest
from pettingzoo import aec_registry, parallel_registry
from pettingzoo.env_registry.exceptions import NamespaceNotFound
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    seed_test,
)
from pettingzoo.utils import parallel_to_aec

import crowdnav_pz
from crowdnav_pz import crowdnav_v0

WORLDS = [
    {},
    {"scenario": "circle_crossing", "num_humans": 5},
    {"scenario": "square_crossing", "num_humans": 3, "reward": "crowdnav"},
    {"robot_kinematics": "unicycle", "reward": "scr"},
]


@pytest.mark.parametrize("kwargs", WORLDS)
def test_parallel_api(kwargs):
    env = crowdnav_v0.parallel_env(**kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning is a failure here
        warnings.filterwarnings("ignore", message="reset\\(\\) ignores unknown option")
        parallel_api_test(env, num_cycles=300)


@pytest.mark.parametrize("kwargs", WORLDS)
def test_aec_api_on_parallel_to_aec(kwargs):
    api_test(parallel_to_aec(crowdnav_v0.parallel_env(**kwargs)), num_cycles=300)


def test_aec_env_with_wrappers_passes_api_test():
    api_test(crowdnav_v0.env(), num_cycles=300)


@pytest.mark.parametrize("kwargs", WORLDS[1:3])
def test_seeding(kwargs):
    seed_test(lambda: crowdnav_v0.env(**kwargs), num_cycles=200)
    parallel_seed_test(lambda: crowdnav_v0.parallel_env(**kwargs), num_cycles=200)


def test_max_cycles():
    max_cycles_test(crowdnav_v0)


def test_registered_with_pettingzoo():
    parallel = pettingzoo.make("parallel", crowdnav_pz.ENV_ID, num_humans=1)
    aec = pettingzoo.make("aec", crowdnav_pz.ENV_ID)
    assert isinstance(parallel, crowdnav_v0.CrowdNavEnv)
    assert isinstance(aec, pettingzoo.AECEnv)
    assert parallel.possible_agents == ["robot_0", "human_0"]
    five = pettingzoo.make("parallel", crowdnav_pz.ENV_ID, scenario="circle_crossing", num_humans=5)
    assert five.possible_agents == ["robot_0"] + [f"human_{i}" for i in range(5)]
    assert crowdnav_pz.ENV_ID == "crowdnav_pz/CrowdNav-v0"  # the Gymnasium ids' namespace


@pytest.mark.parametrize("kind", ["parallel", "aec"])
def test_only_the_package_namespace_is_registered(kind):
    """The pre-release alias ``crowdnav/CrowdNav-v0`` is gone: one namespace."""
    with pytest.raises(NamespaceNotFound, match="'crowdnav'"):
        pettingzoo.make(kind, "crowdnav/CrowdNav-v0", num_humans=1)
    ids = parallel_registry.keys() if kind == "parallel" else aec_registry.keys()
    assert [i for i in ids if "CrowdNav" in i] == [crowdnav_pz.ENV_ID]


def _play(env, seed, steps=40):
    """Observations of a seeded episode with seeded random actions."""
    observations, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [np.concatenate([observations[a] for a in env.agents])]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: rng.uniform(-1.5, 1.5, 2) for a in env.agents}
        observations, rewards, *_ = env.step(actions)
        trace.append(np.concatenate([observations[a] for a in observations]))
        trace.append(np.array(list(rewards.values())))
    return trace


def test_pickle_round_trip_gives_the_same_env():
    env = crowdnav_v0.parallel_env(scenario="circle_crossing", num_humans=4, reward="crowdnav")
    clone = pickle.loads(pickle.dumps(env))
    assert clone.config == env.config
    for a, b in zip(_play(env, 7), _play(clone, 7), strict=True):
        np.testing.assert_array_equal(a, b)


def test_same_seed_same_episode_other_seed_other_episode():
    env = crowdnav_v0.parallel_env(scenario="square_crossing", num_humans=3)
    first = _play(env, 11)
    again = _play(env, 11)
    other = _play(env, 12)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0], other[0])


def test_spaces_are_cached_shared_and_contain_observations():
    env = crowdnav_v0.parallel_env(scenario="circle_crossing", num_humans=3)
    spaces = {id(env.observation_space(a)): env.observation_space(a) for a in env.possible_agents}
    assert len(spaces) == 1  # one object for every agent
    assert env.action_space("human_1") is env.action_space("robot_0")
    observations, _ = env.reset(seed=0)
    (space,) = spaces.values()
    assert space.shape == (9 + 5 * 3,)
    for observation in observations.values():
        assert observation.dtype == np.float32
        assert space.contains(observation)
    assert env.state().shape == env.state_space.shape
    assert env.state_space.contains(env.state())


def test_env_package_imports_none_of_the_heavy_or_higher_packages():
    code = (
        "import sys, crowdnav_pz, crowdnav_pz.transition; "
        "print(' '.join(m for m in ('torch', 'rerun', 'crowdnav_pz.agents', "
        "'crowdnav_pz.shaping', 'crowdnav_pz.viz', 'crowdnav_pz.cli') if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == ""
