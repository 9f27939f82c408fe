"""crowdnav_pz.wrappers: black-death slots for constant agent sets, numeric infos."""

from __future__ import annotations

import numpy as np

from crowdnav_pz import OUTCOMES, parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.wrappers import BlackDeath, NumericInfos, outcome_code


def test_black_death_keeps_every_agent_until_the_robot_ends() -> None:
    env = BlackDeath(parallel_env())
    orca = ORCAPolicy()
    observations, _ = env.reset(seed=0)
    seen_parked = False
    while env.agents:
        assert env.agents == ["robot_0", "human_0"]
        actions = {"robot_0": np.zeros(2), "human_0": orca.act(observations["human_0"])}
        parked = "human_0" not in env.env.agents  # it reached its goal on an earlier step
        observations, rewards, terminations, truncations, _ = env.step(actions)
        assert set(observations) == {"robot_0", "human_0"}
        if parked and env.agents:  # a black-death slot while the robot goes on
            seen_parked = True
            assert not observations["human_0"].any() and rewards["human_0"] == 0.0
            assert not terminations["human_0"] and not truncations["human_0"]
    assert seen_parked
    assert terminations["human_0"] and truncations["robot_0"]  # at its goal; the robot timed out


def test_numeric_infos_are_numbers_and_name_the_outcome() -> None:
    env = NumericInfos(parallel_env())
    _, infos = env.reset(seed=0)
    while env.agents:
        _, _, _, _, infos = env.step({agent: np.zeros(2) for agent in env.agents})
        for info in infos.values():
            assert all(isinstance(v, int | float | bool) for v in info.values()), info
    assert infos["robot_0"]["outcome"] == OUTCOMES.index("timeout") == outcome_code("timeout")
    assert outcome_code(None) == -1
