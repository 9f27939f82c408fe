"""RLlib (Ray's RL library) over the crowdnav-pz parallel env: multi-agent PPO, and its policies
back as crowdnav-pz policies.

Install the extra first (``pip install -e ".[rllib]"``: ``ray[rllib]`` 2.61, which pins
gymnasium 1.2.2). ::

    from crowdnav_pz.integrations.rllib import ppo_config, load_policies

    config = ppo_config({"scenario": "circle_crossing", "num_humans": 5}, seed=0)
    algo = config.build_algo()
    algo.train()
    save_checkpoint(algo, "/abs/path/checkpoint")  # algo.save, then its checksum manifest
    policies = load_policies("/abs/path/checkpoint")  # {"robot": ..., "human": ...}

The env is the PettingZoo parallel env wrapped by RLlib's own ``ParallelPettingZooEnv``
(registered as :data:`ENV_NAME`); every agent is an RLlib agent, ``robot_0`` on the module
``robot`` and every human on the one module ``human`` (:func:`policy_mapping`); a human that
reaches its goal leaves the episode as the env defines (terminated, no more actions), the
others go on until the robot's episode ends. With ``learned_humans=False`` the humans stay on
ORCA inside the env (``crowdnav_pz/RobotNav-v0``, single agent) and only ``robot`` learns:
the comparison the example reports. ``shaping`` adds a shaper's ``F`` to the robot's reward
(:class:`crowdnav_pz.integrations.shaping.ShapedParallelEnv`; ``shape_humans`` to the
humans' too).

Checkpoints run code when loaded: RLlib's ``RLModule.from_checkpoint`` and
``Algorithm.restore_from_path`` unpickle the checkpoint's files, and a pickle can run anything.
:func:`save_checkpoint` writes a checksum manifest (:mod:`crowdnav_pz.files.manifest`: the
SHA-256 of every file) right after ``algo.save``; :func:`load_policies` and
:func:`restore_checkpoint` verify it before RLlib reads a byte, and refuse a checkpoint without
one or with any file added, removed or changed since (``trust=True`` skips the check: for a
checkpoint you saved yourself before manifests existed). The manifest is not a signature: it
stops a file planted or swapped after the save, not someone who can write the whole folder.

Actions: RLlib samples from a diagonal Gaussian and clips to the action space
(``clip_actions=True``, ``normalize_actions=False``); :class:`RLModulePolicy` acts with the
Gaussian's mean, clipped the same way (the greedy policy).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from crowdnav_pz import ROBOT, CrowdNavConfig, parallel_env
from crowdnav_pz.files.manifest import verify_manifest, write_manifest

ENV_NAME = "crowdnav_pz_parallel"
"""RLlib's name of the multi-agent env (``env_config``: the world's fields plus ``shaping``,
``shaping_gamma``, ``shape_humans``)."""
ROBOT_ENV_NAME = "crowdnav_pz_robot"
"""RLlib's name of the robot's single-agent env (ORCA humans; the same ``env_config``)."""
MODULES: tuple[str, ...] = ("robot", "human")
"""The RLModules: one for the robot, one shared by every human."""
ENV_KEYS: tuple[str, ...] = ("shaping", "shaping_gamma", "shape_humans")
"""``env_config`` keys that are not world fields."""


def policy_mapping(agent_id: str, *args: Any, **kwargs: Any) -> str:
    """The module of an agent: ``robot`` for ``robot_0``, ``human`` for every ``human_<i>``."""
    return "robot" if agent_id == ROBOT else "human"


def _world(env_config: Mapping[str, Any]) -> dict[str, Any]:
    return {key: value for key, value in env_config.items() if key not in ENV_KEYS}


def make_multi_agent_env(env_config: Mapping[str, Any]) -> Any:
    """RLlib's ``ParallelPettingZooEnv`` over ``crowdnav_pz.parallel_env(**world)``, shaped
    when ``env_config["shaping"]`` names a method other than ``none``."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from crowdnav_pz.integrations.shaping import ShapedParallelEnv

    env = parallel_env(**_world(env_config))
    shaping = env_config.get("shaping", "none")
    if shaping != "none":
        agents = env.possible_agents if env_config.get("shape_humans", False) else (ROBOT,)
        env = ShapedParallelEnv(
            env, shaping, agents=agents, gamma=float(env_config.get("shaping_gamma", 1.0))
        )
    return ParallelPettingZooEnv(env)


def make_robot_env(env_config: Mapping[str, Any]) -> gymnasium.Env:
    """``crowdnav_pz/RobotNav-v0`` (the robot alone, ORCA humans), shaped as above."""
    import crowdnav_pz.agents  # noqa: F401  (registers the Gymnasium ids)
    from crowdnav_pz.integrations.shaping import ShapedReward

    env = gymnasium.make("crowdnav_pz/RobotNav-v0", **_world(env_config))
    shaping = env_config.get("shaping", "none")
    if shaping != "none":
        env = ShapedReward(env, shaping, gamma=float(env_config.get("shaping_gamma", 1.0)))
    return env


def register_envs() -> None:
    """Register :data:`ENV_NAME` and :data:`ROBOT_ENV_NAME` with Ray Tune's registry (in this
    process; RLlib's workers rebuild them from the registry)."""
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_multi_agent_env)
    register_env(ROBOT_ENV_NAME, make_robot_env)


def ppo_config(
    env_config: Mapping[str, Any],
    *,
    learned_humans: bool = True,
    seed: int = 0,
    workers: int = 0,
    train_batch: int = 4000,
    minibatch: int = 256,
    epochs: int = 10,
    lr: float = 3e-4,
    gamma: float = 0.99,
    hidden: Sequence[int] = (256, 256),
) -> Any:
    """RLlib's PPO (new API stack) for the world ``env_config``.

    Args:
        env_config: the world's fields (``scenario``, ``num_humans``, ...) and optionally
            ``shaping`` (a method of :data:`crowdnav_pz.integrations.shaping.WRAPPER_METHODS`),
            ``shaping_gamma`` (its discount, default 1), ``shape_humans``.
        learned_humans: humans on the shared module ``human`` (multi-agent); else the robot
            alone against ORCA humans.
        seed: RLlib's seed (``debugging(seed=)``) and the envs'.
        workers: remote env runners (0: sample in this process).
        train_batch, minibatch, epochs, lr, gamma, hidden: PPO's settings (per learner).

    Returns:
        a ``PPOConfig``; ``.build_algo()`` makes the algorithm.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    CrowdNavConfig(**_world(env_config))  # a bad field fails here, naming it
    register_envs()
    config = (
        PPOConfig()
        .environment(
            ENV_NAME if learned_humans else ROBOT_ENV_NAME,
            env_config=dict(env_config),
            normalize_actions=False,
            clip_actions=True,
        )
        .env_runners(num_env_runners=workers, num_cpus_per_env_runner=1)
        .training(
            train_batch_size_per_learner=train_batch,
            minibatch_size=minibatch,
            num_epochs=epochs,
            lr=lr,
            gamma=gamma,
        )
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(hidden)))
        .debugging(seed=seed)
    )
    if learned_humans:
        config = config.multi_agent(policies=set(MODULES), policy_mapping_fn=policy_mapping)
    return config


class RLModulePolicy:
    """A trained RLModule as a crowdnav-pz policy (``act``, ``act_batch``, ``reset``): the
    mean of its Gaussian, clipped to the action space (RLlib's greedy action)."""

    def __init__(self, module: Any, action_space: gymnasium.spaces.Box) -> None:
        self.module = module
        self.low = np.asarray(action_space.low, dtype=np.float32)
        self.high = np.asarray(action_space.high, dtype=np.float32)
        self._distribution = module.get_inference_action_dist_cls()

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """(B, D) observations -> (B, 2) float32 actions."""
        import torch

        batch = torch.as_tensor(np.asarray(observations, dtype=np.float32))
        with torch.no_grad():
            inputs = self.module.forward_inference({"obs": batch})["action_dist_inputs"]
            actions = self._distribution.from_logits(inputs).to_deterministic().sample()
        return np.clip(actions.numpy().astype(np.float32), self.low, self.high)

    def act(self, observation: np.ndarray, **_: Any) -> np.ndarray:
        """One observation -> its (2,) action."""
        return self.act_batch(np.asarray(observation)[None])[0]

    def reset(self) -> None:
        """Nothing to reset: the module is feed-forward."""


TRUST_HELP = (
    "load the checkpoint without checking its checksum manifest: RLlib unpickles checkpoint "
    "files, so loading one runs any code it holds; only for a checkpoint you saved yourself "
    "(e.g. before manifests existed)"
)
"""What ``--trust`` means, for the example's options."""


def save_checkpoint(algo: Any, checkpoint: str | os.PathLike[str]) -> Path:
    """``algo.save(checkpoint)``, then the checksum manifest of every file it wrote
    (:func:`crowdnav_pz.files.manifest.write_manifest`); returns the checkpoint's path."""
    path = Path(checkpoint).resolve()
    algo.save(str(path))
    write_manifest(path)
    return path


def check_checkpoint(checkpoint: str | os.PathLike[str], *, trust: bool = False) -> Path:
    """The checkpoint's resolved path, once its files are the ones :func:`save_checkpoint`
    saved (unless ``trust``).

    Raises:
        ValueError: naming the folder or the file: no such folder, no manifest, a file added,
            removed or changed since the save, a symbolic link (``trust`` skips all but the
            first).
    """
    path = Path(checkpoint).resolve()
    if not path.is_dir():
        raise ValueError(f"{checkpoint}: no such checkpoint folder")
    if not trust:
        try:
            verify_manifest(path)
        except ValueError as error:
            raise ValueError(
                f"{error}; refusing to load it, since loading an RLlib checkpoint runs code it "
                "holds (--trust / trust=True loads it anyway)"
            ) from None
    return path


def restore_checkpoint(
    algo: Any, checkpoint: str | os.PathLike[str], *, trust: bool = False
) -> None:
    """``algo.restore_from_path(checkpoint)`` after :func:`check_checkpoint`."""
    algo.restore_from_path(str(check_checkpoint(checkpoint, trust=trust)))


def module_path(checkpoint: str | os.PathLike[str], module: str) -> Path:
    """Where an algorithm checkpoint keeps ``module``'s RLModule."""
    return Path(checkpoint).resolve() / "learner_group" / "learner" / "rl_module" / module


def load_policies(
    checkpoint: str | os.PathLike[str],
    env_config: Mapping[str, Any] | None = None,
    *,
    trust: bool = False,
) -> dict[str, RLModulePolicy]:
    """The greedy policies of an algorithm checkpoint, by module (``robot``, and ``human``
    when it has one; a single-agent run's one module is the robot's); no Ray cluster needed.

    The checkpoint's checksum manifest is verified first (:func:`check_checkpoint`; ``trust``
    skips it): RLlib unpickles the modules' files.

    Raises:
        ValueError: as :func:`check_checkpoint`, or when ``checkpoint`` holds no ``robot``
            module.
    """
    checkpoint = check_checkpoint(checkpoint, trust=trust)  # before RLlib reads any file
    from ray.rllib.core import DEFAULT_MODULE_ID
    from ray.rllib.core.rl_module.rl_module import RLModule

    paths = {name: module_path(checkpoint, name) for name in MODULES}
    if not paths["robot"].is_dir():  # a single-agent run (ORCA humans): RLlib's default module
        paths["robot"] = module_path(checkpoint, DEFAULT_MODULE_ID)
    if not paths["robot"].is_dir():
        raise ValueError(f"{checkpoint}: not an RLlib checkpoint with a 'robot' module")
    env = parallel_env(**_world(env_config or {}))
    policies = {}
    for name, path in paths.items():
        if path.is_dir():
            agent = ROBOT if name == "robot" else env.possible_agents[-1]
            space = env.action_space(agent)
            policies[name] = RLModulePolicy(RLModule.from_checkpoint(str(path)), space)
    return policies
