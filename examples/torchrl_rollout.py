"""The parallel env in TorchRL: ``PettingZooWrapper``, a rollout into one TensorDict.

TorchRL groups the agents by name, ``{"robot": ["robot_0"], "human": ["human_0", ...]}``,
and stacks each group's observations, actions, rewards and done flags along an agent
dimension. Two settings matter for this env:

* ``use_mask=True``: a human that reaches its goal leaves ``env.agents`` while the robot's
  episode goes on; the group's ``mask`` then marks it absent (its entries are zeros);
* ``done_on_any=False``: the episode ends when every agent is done, which is when the robot's
  episode ends. TorchRL's default for parallel envs (``any``) would end, and reset, the
  episode as soon as the first human reaches its goal.

TorchRL also turns every ``infos[agent]`` entry into a tensor, which the env's infos do not
all allow (``outcome`` is None or a string, ``collisions`` a tuple of names, ``reward_terms`` a
dict): :class:`crowdnav_pz.wrappers.NumericInfos` gives TorchRL numbers instead
(``outcome`` as an index into ``crowdnav_pz.OUTCOMES``, -1 while the episode goes on; the
collision count; one entry per reward term).

Run it (needs ``pip install -e ".[ecosystem]"``)::

    python examples/torchrl_rollout.py                       # 200 random steps
    python examples/torchrl_rollout.py --humans orca --steps 300 --num-humans 3

It prints a line such as ``torchrl_rollout: 200 steps, groups robot=1 human=1, ...``.
"""

from __future__ import annotations

import argparse
import warnings
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

import crowdnav_pz
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.wrappers import NumericInfos


def make_env(seed: int = 0, **kwargs: Any) -> PettingZooWrapper:
    """``crowdnav_pz.parallel_env(**kwargs)`` as a TorchRL env (mask on, done when all are)."""
    with warnings.catch_warnings():
        # TorchRL warns for any PettingZoo other than the one it was tested with (1.24.3)
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        return PettingZooWrapper(
            NumericInfos(crowdnav_pz.parallel_env(**kwargs)),
            use_mask=True,
            done_on_any=False,
            seed=seed,
        )


@dataclass(frozen=True)
class RolloutArgs:
    """Options of this example (``--help`` lists them)."""

    steps: int = 200
    """Steps of the rollout (episodes reset automatically)."""
    seed: int = 0
    """Seed of the env's reset and of torch (the random actions)."""
    num_humans: int = 1
    """Humans in the world (``circle_crossing`` when more than 1, else the paper's world)."""
    humans: str = "random"
    """What drives the humans: ``random`` actions or ``orca``; the robot acts at random."""


def env_kwargs(num_humans: int) -> dict[str, Any]:
    """The world: the paper's for one human, ``circle_crossing`` for more."""
    if num_humans == 1:
        return {}
    return {"scenario": "circle_crossing", "num_humans": num_humans}


class OrcaHumans:
    """A TorchRL policy: ORCA for the ``human`` group, random actions for the robot."""

    def __init__(self, env: PettingZooWrapper) -> None:
        self.env = env
        self.orca = ORCAPolicy(time_step=env.unwrapped.config.time_step)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = tensordict.update(self.env.full_action_spec.rand())
        observations = tensordict["human", "observation"].numpy()
        tensordict["human", "action"] = torch.as_tensor(self.orca.act_batch(observations))
        return tensordict


def run(args: RolloutArgs) -> TensorDictBase:
    """A rollout of ``args.steps`` steps; returns TorchRL's TensorDict of it."""
    if args.steps < 1 or args.humans not in ("random", "orca"):
        raise ValueError(
            f"steps must be >= 1 and humans random or orca; got {args.steps}, {args.humans!r}"
        )
    torch.manual_seed(args.seed)
    env = make_env(args.seed, **env_kwargs(args.num_humans))
    policy = OrcaHumans(env) if args.humans == "orca" else None
    return env.rollout(args.steps, policy=policy, break_when_any_done=False)


def summary(rollout: TensorDictBase) -> str:
    """The result line of a rollout."""
    groups = " ".join(
        f"{group}={rollout[group, 'observation'].shape[1]}" for group in ("robot", "human")
    )
    episodes = int(rollout["next", "done"].sum())
    robot_reward = float(rollout["next", "robot", "reward"].sum())
    absent = float((~rollout["human", "mask"]).float().mean())
    return (
        f"torchrl_rollout: {rollout.batch_size[0]} steps, groups {groups}, {episodes} episode "
        f"end(s), robot reward sum {robot_reward:.3f}, humans absent (at goal) "
        f"{absent:.1%} of agent-steps"
    )


def parse_args(argv: list[str] | None = None) -> RolloutArgs:
    """``RolloutArgs`` from the command line."""
    defaults = RolloutArgs()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=defaults.steps, help="rollout steps")
    parser.add_argument("--seed", type=int, default=defaults.seed, help="reset and torch seed")
    parser.add_argument(
        "--num-humans", type=int, default=defaults.num_humans, help="humans in the world"
    )
    parser.add_argument(
        "--humans", choices=("random", "orca"), default=defaults.humans, help="human policy"
    )
    options = parser.parse_args(argv)
    return RolloutArgs(
        steps=options.steps, seed=options.seed, num_humans=options.num_humans, humans=options.humans
    )


def main(argv: list[str] | None = None) -> TensorDictBase:
    """Run the example and print its result line."""
    rollout = run(parse_args(argv))
    print(summary(rollout))
    return rollout


if __name__ == "__main__":
    main()
