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

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from crowdnav_pz import OUTCOMES

__all__ = ["SB3VecEnv", "outcome_name"]


def outcome_name(value: Any) -> str | None:
    """An outcome as its name: an index into ``crowdnav_pz.OUTCOMES`` (-1: None) or a name."""
    if value is None or isinstance(value, str):
        return value
    code = int(value)
    return None if code < 0 else OUTCOMES[code]


class SB3VecEnv(VecEnv):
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
        self.envs = envs
        self._actions: np.ndarray | None = None
        super().__init__(envs.num_envs, envs.single_observation_space, envs.single_action_space)

    def reset(self) -> np.ndarray:
        """Reset every world (with the seeds given to :meth:`seed`, if any); observations
        ``(N, D)``."""
        seeds = self._seeds
        seed = None if all(value is None for value in seeds) else list(seeds)
        observations, _ = self.envs.reset(seed=seed)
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

    def close(self) -> None:
        """Close the vector env."""
        self.envs.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per index (its worlds share one object)."""
        return [getattr(self.envs, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set the vector env's attribute (for every world: they share one object)."""
        setattr(self.envs, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call the vector env's method once, reported for every index asked."""
        result = getattr(self.envs, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """False for every world: the worlds are not single Gymnasium envs."""
        return [False] * len(self._indices(indices))

    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        return list(self._get_indices(indices))
