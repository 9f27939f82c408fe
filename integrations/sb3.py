"""Stable-Baselines3 over a Gymnasium vector env: ``PPO("MlpPolicy", SB3VecEnv(envs))``.

::

    import gymnasium, crowdnav_pz
    from gymnasium.vector import AutoresetMode
    from stable_baselines3 import PPO
    from crowdnav_pz.integrations.sb3 import SB3VecEnv

    envs = gymnasium.make_vec("crowdnav_pz/RobotNav-v0", num_envs=64,
                              autoreset_mode=AutoresetMode.SAME_STEP)
    model = PPO("MlpPolicy", SB3VecEnv(envs), seed=0).learn(100_000)

SB3's ``VecEnv`` resets a finished env within the step and reports its last observation in
``infos[i]["terminal_observation"]``: Gymnasium's ``SAME_STEP`` autoreset, so the adapter
refuses a vector env in another mode. Per world and step it gives SB3 what its own
``DummyVecEnv`` gives: ``dones = terminated | truncated``, and on a world's final step
``TimeLimit.truncated`` (truncated and not terminated: SB3 bootstraps from the terminal
observation then), ``terminal_observation``, ``outcome`` (``success``/``collision``/
``timeout``) and ``is_success`` (SB3's success-rate logging). ``seed(s)`` seeds world ``i``
with ``s + i`` at the next ``reset()``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from crowdnav_pz.wrappers import outcome_name

__all__ = ["SB3AgentsVecEnv", "SB3VecEnv"]


class _OneTarget(VecEnv):
    """An SB3 ``VecEnv`` whose slots all live in one object, ``self._target`` (a vector env or
    batched worlds): attributes and methods are that object's, reported once per slot asked."""

    _target: Any

    def close(self) -> None:
        """Close the object underneath."""
        self._target.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The object's attribute, once per index (the slots share it)."""
        return [getattr(self._target, attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set the object's attribute (for every slot: they share it)."""
        setattr(self._target, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call the object's method once, reported for every index asked."""
        result = getattr(self._target, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """False for every slot: the slots are not single Gymnasium envs."""
        return [False] * self._count(indices)

    def _count(self, indices: VecEnvIndices) -> int:
        return len(list(self._get_indices(indices)))


class SB3VecEnv(_OneTarget):
    """An SB3 ``VecEnv`` stepping a Gymnasium vector env (``SAME_STEP`` autoreset) in one call.

    Args:
        envs: a ``gymnasium.vector.VectorEnv`` whose ``metadata["autoreset_mode"]`` is
            ``AutoresetMode.SAME_STEP``, e.g. ``gymnasium.make_vec("crowdnav_pz/RobotNav-v0",
            num_envs=N, autoreset_mode=AutoresetMode.SAME_STEP)`` (possibly wrapped, e.g. by
            :class:`crowdnav_pz.integrations.shaping.ShapedRewardVector`).

    Raises:
        ValueError: for another kind of env or another autoreset mode.
    """

    def __init__(self, envs: gymnasium.vector.VectorEnv) -> None:
        if not isinstance(envs, gymnasium.vector.VectorEnv):
            raise ValueError(
                f"envs must be a gymnasium.vector.VectorEnv, got {type(envs).__name__}"
            )
        mode = envs.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"envs have autoreset_mode={mode!r}; SB3 needs AutoresetMode.SAME_STEP (make "
                "them with autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)"
            )
        self.envs = self._target = envs
        self._actions: np.ndarray | None = None
        super().__init__(envs.num_envs, envs.single_observation_space, envs.single_action_space)

    def reset(self) -> np.ndarray:
        """Reset every world (with the seeds given to :meth:`seed`, if any); observations
        ``(N, D)``."""
        seeds = self._seeds
        seed = None if all(value is None for value in seeds) else list(seeds)
        options = self._options[0] if self._options and self._options[0] else None
        if any(option != self._options[0] for option in self._options):
            raise ValueError("set_options: the vector env takes one options dict for all worlds")
        observations, _ = self.envs.reset(seed=seed, options=options)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        """Keep ``actions`` ``(N, ...)`` for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every world; ``(observations, rewards float32 (N,), dones (N,), infos list)``."""
        if self._actions is None:
            raise ValueError("step_wait() without step_async(actions)")
        observations, rewards, terminated, truncated, infos = self.envs.step(self._actions)
        self._actions = None
        dones = np.logical_or(terminated, truncated)
        per_world: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final_obs = infos["final_obs"]
            final_info = infos.get("final_info", {})
            outcomes = final_info.get("outcome")
            for i in np.flatnonzero(dones).tolist():
                outcome = None if outcomes is None else outcome_name(outcomes[i])
                per_world[i] = {
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "terminal_observation": final_obs[i],
                    "outcome": outcome,
                    "is_success": outcome == "success",
                }
        return observations, np.asarray(rewards, dtype=np.float32), dones, per_world


class SB3AgentsVecEnv(_OneTarget):
    """Every agent of ``N`` worlds as one SB3 env slot: one policy shared by robot and humans.

    Slot ``w * A + a`` is agent ``a`` (robot first) of world ``w`` of a
    :class:`crowdnav_pz.vector.CrowdNavVectorEnv` in ``SAME_STEP`` autoreset: SB3 sees
    ``N x A`` envs with the world's per-agent observation and action space (which must be the
    same for every agent: a holonomic robot with ``robot_v_pref == human_v_pref``, the
    defaults). An agent that finishes before its world's episode ends (a human at its goal)
    stays in as a "black death" slot until then: zero observation, reward 0, its actions
    ignored (as :class:`crowdnav_pz.wrappers.BlackDeath` for one world). When a world's
    episode ends, all its slots are done; an agent that finished earlier counts as
    terminated, the others as the world says (``TimeLimit.truncated`` on a timeout), and
    ``terminal_observation`` is the agent's last real observation (zeros after black death).

    Args:
        worlds: the batched worlds, ``autoreset_mode=AutoresetMode.SAME_STEP``.

    Raises:
        ValueError: for another autoreset mode or agents with different spaces.
    """

    def __init__(self, worlds: Any) -> None:
        from crowdnav_pz.vector import CrowdNavVectorEnv

        if not isinstance(worlds, CrowdNavVectorEnv):
            raise ValueError(f"worlds must be a CrowdNavVectorEnv, got {type(worlds).__name__}")
        if worlds.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"worlds have autoreset_mode={worlds.autoreset_mode!r}; SB3 needs "
                "AutoresetMode.SAME_STEP"
            )
        spaces = [worlds.action_space(name) for name in worlds.possible_agents]
        if any(space != spaces[0] for space in spaces):
            raise ValueError(
                "every agent needs the same action space for one shared policy (a holonomic "
                f"robot with robot_v_pref == human_v_pref); got {sorted(set(map(str, spaces)))}"
            )
        self.worlds = self._target = worlds
        self.agents_per_world = worlds.num_agents
        self._actions: np.ndarray | None = None
        self._live = np.ones((worlds.num_envs, worlds.num_agents), dtype=bool)
        super().__init__(
            worlds.num_envs * worlds.num_agents,
            worlds.single_observation_space,
            worlds.action_space(worlds.possible_agents[0]),
        )

    def reset(self) -> np.ndarray:
        """Reset every world; observations ``(N A, D)``. After ``seed(s)`` world ``w`` is
        seeded with ``s + w``, as a world of the single env would be (not with its first
        slot's ``s + w A``)."""
        first = self._seeds[0]
        observations, infos = self.worlds.reset(seed=None if first is None else int(first))
        self._live = infos["live"]
        self._reset_seeds()
        self._reset_options()
        return observations.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        """Keep ``actions`` ``(N A, 2)`` for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every world; per-slot observations, rewards, dones and infos."""
        if self._actions is None:
            raise ValueError("step_wait() without step_async(actions)")
        worlds = self.worlds
        shape = (worlds.num_envs, worlds.num_agents)
        actions = np.asarray(self._actions, dtype=np.float64).reshape(*shape, -1)
        self._actions = None
        observations, rewards, terminated, truncated, infos = worlds.step(actions)
        acted = infos["final_info"]["acted"] if "final_info" in infos else infos["acted"]
        over = infos.get("_final_obs", np.zeros(worlds.num_envs, dtype=bool))
        black = ~self._live  # finished before this step: zero observation, reward 0
        shown = np.where(black[..., None] & ~over[:, None, None], 0.0, observations)
        dones = np.repeat(over, worlds.num_agents)
        per_slot: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if over.any():
            final = np.where((~acted)[..., None], 0.0, infos["final_obs"])
            outcomes = infos["final_info"]["outcome"]
            for w in np.flatnonzero(over).tolist():
                outcome = outcome_name(outcomes[w])
                for a in range(worlds.num_agents):
                    per_slot[w * worlds.num_agents + a] = {
                        "TimeLimit.truncated": bool(truncated[w, a] and not terminated[w, a]),
                        "terminal_observation": final[w, a].astype(np.float32),
                        "outcome": outcome,
                        "agent": worlds.possible_agents[a],
                    }
        self._live = infos["live"]
        return (
            shown.reshape(self.num_envs, -1).astype(np.float32),
            rewards.reshape(-1).astype(np.float32),
            dones,
            per_slot,
        )
