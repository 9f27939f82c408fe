"""The robot's navigation task over ``N`` worlds at once: a native Gymnasium vector env.

``import crowdnav_pz`` registers it as the vector entry point of ``crowdnav_pz/RobotNav-v0``::

    import gymnasium, crowdnav_pz

    envs = gymnasium.make_vec("crowdnav_pz/RobotNav-v0", num_envs=1024,
                              vectorization_mode="vector_entry_point")
    observations, infos = envs.reset(seed=0)          # (1024, 14) float32
    observations, rewards, terminated, truncated, infos = envs.step(actions)   # actions (1024, 2)

Each step, every human of every world is decided by one ``act_batch`` call of the humans'
policy (ORCA by default: one batched solve over ``N x num_humans`` decisions, through
:meth:`crowdnav_pz.agents.policies.driver.PolicyDriver.act_into`), then
:class:`crowdnav_pz.vector.CrowdNavVectorEnv` steps all worlds at once. World ``i`` is,
bit for bit, ``gymnasium.make("crowdnav_pz/RobotNav-v0")`` reset with seed ``s + i`` and
given the same actions, across autoresets (tested). ``vectorization_mode="sync"`` still
builds Gymnasium's ``SyncVectorEnv`` of single envs (the same numbers, one Python env per
world).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from crowdnav_pz.agents.policies.driver import Policy, PolicyDriver, make_policy
from crowdnav_pz.agents.views.envs import PolicySpec, check_keywords
from crowdnav_pz.config import ROBOT, CrowdNavConfig, human_name
from crowdnav_pz.vector import REWARD_TERMS, CrowdNavVectorEnv

__all__ = ["RobotNavVectorEnv"]


class RobotNavVectorEnv(VectorEnv):
    """``N`` worlds of ``crowdnav_pz/RobotNav-v0``: the robot acts, one policy drives every human.

    Args:
        num_envs: ``N``, 1 .. 1e6.
        config: the world, as for ``crowdnav_pz.parallel_env`` (default: the paper's).
        humans: the humans' policy, one object for every human of every world: ``"orca"``
            (default), ``"linear"`` (or another name of the policy registry), a trained run
            directory, or a
            :class:`~crowdnav_pz.agents.policies.driver.Policy` whose ``act_batch`` is a pure
            function of its observations (a CADRL policy with ``human_model="orca"`` needs
            each world's full state and is refused).
        max_cycles: steps before truncation (1 .. 1e7).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP`` (final
            observations in ``infos["final_obs"]``, mask ``infos["_final_obs"]``).
        render_mode: only ``None`` (record episodes with the single env).
        **overrides: any ``CrowdNavConfig`` field (``num_humans=5``, ``scenario=...``).

    Spaces: ``single_observation_space`` and ``single_action_space`` are the single env's;
    ``observation_space`` ``(N, 9 + 5 num_humans)`` and ``action_space`` ``(N, 2)`` batch them.

    Infos (arrays over worlds): the robot's entries of the world's infos (``outcome`` int8 index
    into ``crowdnav_pz.OUTCOMES`` or -1, ``d_min``, ``reached_goal``, ``reward_goal``,
    ``reward_collision``, ``reward_discomfort``; every value an array, so TorchRL reads them),
    ``episode_steps``, and ``autoreset`` (``NEXT_STEP``) or ``final_obs``, ``final_info`` and
    their masks ``_final_obs``, ``_final_info`` (``SAME_STEP``, as Gymnasium's).

    Raises:
        ValueError: naming the bad argument and its accepted range.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 1,
        config: CrowdNavConfig | None = None,
        *,
        humans: PolicySpec = "orca",
        max_cycles: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported by the vector env; accepted: "
                "None (render episodes with gymnasium.make('crowdnav_pz/RobotNav-v0', "
                "render_mode='rgb_array'))"
            )
        check_keywords(
            "RobotNav-v0 (vector)",
            overrides,
            ("num_envs", "config", "humans", "max_cycles", "autoreset_mode", "render_mode"),
        )
        self._world = world = CrowdNavVectorEnv(
            num_envs, config, max_cycles=max_cycles, autoreset_mode=autoreset_mode, **overrides
        )
        self.num_envs = world.num_envs
        self.autoreset_mode = world.autoreset_mode  # as SyncVectorEnv (TorchRL reads it)
        self.render_mode = None
        self.metadata = {
            **type(self).metadata,
            "autoreset_mode": world.autoreset_mode,
            "render_fps": 1.0 / world.config.time_step,
        }
        self.single_observation_space = world.observation_space(ROBOT)
        self.single_action_space = world.action_space(ROBOT)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        policy = make_policy(humans, world.config, agent=human_name(0))
        agents = world.possible_agents
        self._driver = PolicyDriver(dict.fromkeys(agents[1:], policy), agents)
        if self._driver.needs_world_state:
            raise ValueError(
                "humans: a CADRL policy with human_model='orca' needs each world's full state, "
                "which the vector env does not pass; use gymnasium.make('crowdnav_pz/RobotNav-v0')"
            )
        self._humans: Policy = policy
        self._observations: np.ndarray | None = None
        self._commands = np.zeros((self.num_envs, world.num_agents, 2))

    @property
    def world(self) -> CrowdNavConfig:
        """The worlds' configuration."""
        return self._world.config

    @property
    def worlds(self) -> CrowdNavVectorEnv:
        """The batched world underneath, every agent's arrays (read it; stepping it directly
        desynchronises this env)."""
        return self._world

    @property
    def humans(self) -> Policy:
        """The humans' policy."""
        return self._humans

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in every world; world ``i`` is seeded with ``seed + i``.

        Returns:
            ``(observations (N, 9 + 5 num_humans) float32, infos)``.
        """
        observations, infos = self._world.reset(seed=seed, options=options)
        self._driver.reset()
        self._observations = observations
        return observations[:, 0], self._robot_infos(infos)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of ``dt`` in every world: ``actions`` ``(N, 2)`` for the robots.

        Raises:
            ValueError: before ``reset()``, or for actions of another shape, dtype, or a
                non-finite value for a robot that acts (naming the world).
        """
        if self._observations is None:
            raise ValueError("step() was called before reset(); call reset() first")
        world = self._world
        actions = np.asarray(actions)
        shape = (self.num_envs, 2)
        if actions.shape != shape or actions.dtype.kind not in "fiu":
            raise ValueError(
                f"actions have shape {actions.shape} and dtype {actions.dtype}; expected real "
                f"numbers of shape {shape}: each world's robot action"
            )
        observations = self._observations
        commands = self._commands
        commands[:, 0] = actions
        self._driver.act_into(observations, commands)  # every human of every world at once
        observations, rewards, terminations, truncations, infos = world.step(commands)
        self._observations = observations
        robot = self._robot_infos(infos)
        if "final_obs" in infos:
            robot["final_obs"] = infos["final_obs"][:, 0]
            robot["_final_obs"] = infos["_final_obs"]
            robot["final_info"] = self._robot_infos(infos["final_info"])
            robot["_final_info"] = infos["_final_info"]
        return observations[:, 0], rewards[:, 0], terminations[:, 0], truncations[:, 0], robot

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""

    @staticmethod
    def _robot_infos(infos: dict[str, Any]) -> dict[str, Any]:
        robot = {
            "outcome": infos["outcome"],
            "d_min": infos["d_min"][:, 0],
            "reached_goal": infos["reached_goal"][:, 0],
            **{f"reward_{term}": infos[f"reward_{term}"][:, 0] for term in REWARD_TERMS},
            "episode_steps": infos["episode_steps"],
        }
        if "autoreset" in infos:
            robot["autoreset"] = infos["autoreset"]
        return robot

    def __repr__(self) -> str:
        world = self.world
        return (
            f"RobotNavVectorEnv(num_envs={self.num_envs}, num_humans={world.num_humans}, "
            f"scenario={world.scenario!r}, autoreset_mode={self._world.autoreset_mode.name})"
        )
