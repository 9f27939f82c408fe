"""Gymnasium single-agent views of the CrowdNav parallel env: one agent acts, policies the rest.

``import crowdnav_pz`` registers both (the entry points name this module, so the env package
itself never imports ``agents`` or torch)::

    import gymnasium, crowdnav_pz

    env = gymnasium.make("crowdnav_pz/RobotNav-v0")              # the robot acts, ORCA humans
    env = gymnasium.make("crowdnav_pz/HumanNav-v0", human=0, robot="runs/quick")   # a human acts

or, without importing first, ``gymnasium.make("crowdnav_pz:crowdnav_pz/RobotNav-v0")``. Every
keyword of :func:`crowdnav_pz.parallel_env` (``config``, ``num_humans``, ``scenario``,
``reward``, ``max_cycles``, ``render_mode``, ...) passes through. The spaces, rewards,
observations and infos are the acting agent's in the parallel env, unchanged; the other
agents are driven by :class:`crowdnav_pz.agents.policies.driver.PolicyDriver` (all ORCA humans in
one batched call per step).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import EzPickle

from crowdnav_pz import HUMAN_NAV_ID, ROBOT_NAV_ID
from crowdnav_pz.agents.policies.driver import POLICY_NAMES, Policy, PolicyDriver, make_policy
from crowdnav_pz.config import ROBOT, CrowdNavConfig, human_name
from crowdnav_pz.crowdnav_v0 import CrowdNavEnv
from crowdnav_pz.numbers import INTEGERS, bounded_int

__all__ = ["HUMAN_NAV_ID", "ROBOT_NAV_ID", "HumanNavEnv", "PolicySpec", "RobotNavEnv"]


PolicySpec = str | os.PathLike[str] | Policy
"""A policy as the views take it: ``"orca"``, ``"linear"`` (or another name of the policy
registry, :mod:`crowdnav_pz.agents.policies.registry`), a trained run directory, or an object with
``act``/``act_batch``/``reset`` (see :func:`crowdnav_pz.agents.policies.driver.make_policy`)."""


def check_keywords(name: str, overrides: dict[str, Any], own: tuple[str, ...]) -> None:
    """A ``ValueError`` for keywords that are neither ``own`` nor a world field, listing both.

    Raises:
        ValueError: naming the unknown keywords, the view's own and the world's.
    """
    unknown = sorted(set(overrides) - set(CrowdNavConfig.field_names()))
    if unknown:
        raise ValueError(
            f"{name}: unknown argument(s) {', '.join(unknown)}; accepted: {', '.join(own)}, and "
            f"the world's fields {', '.join(CrowdNavConfig.field_names())}"
        )


class _AgentView(gymnasium.Env[np.ndarray, np.ndarray], EzPickle):
    """One agent of a :class:`~crowdnav_pz.CrowdNavEnv` as a Gymnasium env (shared machinery)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012 - read by make

    def _setup(
        self, env: CrowdNavEnv, agent: str, others: dict[str, Policy], render_mode: str | None
    ) -> None:
        self._env = env
        self._agent = agent
        self._driver = PolicyDriver(others, env.possible_agents)
        self.render_mode = render_mode
        # the instance's own copy: frames per second follow this world's time step
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / env.config.time_step}
        self.observation_space = env.observation_space(agent)
        self.action_space = env.action_space(agent)
        self._observations: dict[str, np.ndarray] = {}
        self._has_reset = False
        self._done = False

    # ------------------------------------------------------------------ properties
    @property
    def parallel_env(self) -> CrowdNavEnv:
        """The parallel env underneath (read it; stepping it directly desynchronises the view)."""
        return self._env

    @property
    def agent(self) -> str:
        """Name of the acting agent in the parallel env (``robot_0``, ``human_<i>``)."""
        return self._agent

    @property
    def world(self) -> CrowdNavConfig:
        """The world's configuration."""
        return self._env.config

    @property
    def driver(self) -> PolicyDriver:
        """The driver of every other agent."""
        return self._driver

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` reseeds the only generator (the scenario's draws).

        ``options`` passes through to the parallel env's ``reset`` (``"starts"``, ``"goals"``).
        Returns the acting agent's observation float32 ``(9 + 5 num_humans,)`` and its info.
        """
        super().reset(seed=seed)
        env = self._env
        env.np_random = self.np_random  # one generator: the view's is the parallel env's
        observations, infos = env.reset(options=options)
        self._driver.reset()
        self._observations = observations
        self._has_reset = True
        self._done = False
        return observations[self._agent], self._info(infos[self._agent], False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one step of ``dt``: ``action`` for the acting agent, policies for the rest.

        Returns ``(observation (9 + 5 num_humans,) float32, reward, terminated, truncated,
        info)``, all of the acting agent (see the class docstring for the episode end).

        Raises:
            ValueError: before ``reset()``, after the episode ended, or for an action the
                parallel env refuses (wrong shape, non-finite; the message names it).
        """
        if not self._has_reset:
            raise ValueError("step() was called before reset(); call reset() first")
        if self._done:
            raise ValueError("step() was called after the episode ended; call reset() first")
        env = self._env
        actions = self._driver.actions(
            self._observations, live=env.agents, world_state=env.world_state
        )
        actions[self._agent] = action
        observations, rewards, terminations, truncations, infos = env.step(actions)
        self._observations = observations
        agent = self._agent
        terminated = bool(terminations[agent])
        truncated = bool(truncations[agent])
        self._done = terminated or truncated
        info = self._info(infos[agent], terminated or truncated)
        return observations[agent], float(rewards[agent]), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The parallel env's frame: uint8 ``(480, 480, 3)`` with ``render_mode="rgb_array"``.

        With ``render_mode=None`` it warns and returns None.
        """
        return self._env.render()

    def close(self) -> None:
        """Close the parallel env (safe to call twice)."""
        self._env.close()

    def _info(self, info: dict[str, Any], ended: bool) -> dict[str, Any]:
        return dict(info)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(agent={self._agent!r}, num_humans={self.world.num_humans}, "
            f"scenario={self.world.scenario!r})"
        )


class RobotNavEnv(_AgentView):
    """The robot's navigation task: the robot acts, a fixed policy drives every human.

    ``gymnasium.make("crowdnav_pz/RobotNav-v0", **kwargs)`` after ``import crowdnav_pz``.

    Description
    -----------
    The CrowdNav world of Okudo & Yamada (``crowdnav_pz.crowdnav_v0``, whose docstring is the
    world's full manual) seen by its robot: by default the robot crosses from (0, -4) m to
    (0, 4) m while one ORCA human crosses its path. Each step the humans' policy decides
    every live human at once (one ``act_batch`` call), then the parallel env steps with the
    robot's action. Exactly the robot's side of ``crowdnav_pz.parallel_env(...)`` played with
    those humans: the same observations, rewards and infos (tested).

    Action Space
    ------------
    The robot's action space in the parallel env: holonomic (default)
    ``Box(-v_pref, v_pref, (2,), float32)``, a velocity ``(vx, vy)`` in m/s (a faster one is
    scaled down to ``v_pref`` keeping its direction; any finite 2-vector is accepted); a
    unicycle robot ``Box([-v_pref, -pi], [v_pref, pi])``: ``(v, rotation)`` in m/s and rad.
    With the default ``robot_v_pref = 1`` the holonomic Box is ``[-1, 1]^2``.

    Observation Space
    -----------------
    ``Box(low, high, (9 + 5 num_humans,), float32)``, the robot's observation:

    ============  =============================  ================  ================
    Index         Observation                    Min               Max
    ============  =============================  ================  ================
    0, 1          robot position ``px, py`` (m)  ``-bound``        ``bound``
    2, 3          robot velocity (m/s)           ``-max v_pref``   ``max v_pref``
    4             robot radius (m)               0                 ``max radius``
    5, 6          robot goal ``gx, gy`` (m)      ``-bound``        ``bound``
    7             robot ``v_pref`` (m/s)         0                 ``max v_pref``
    8             robot heading ``theta`` (rad)  ``-pi``           ``pi``
    9+5k, 10+5k   human k position (m)           ``-bound``        ``bound``
    11+5k, 12+5k  human k velocity (m/s)         ``-max v_pref``   ``max v_pref``
    13+5k         human k radius (m)             0                 ``max radius``
    ============  =============================  ================  ================

    ``bound`` is ``CrowdNavConfig.position_bound`` (m). The velocities are the ones held
    during the last step.

    Rewards
    -------
    The robot's env reward (preset ``paper`` by default): -0.25 on a collision (closest
    separation during the step < 0), else +1 on reaching its goal, else
    ``-0.1 - d_min / 2`` when ``d_min < 0.2`` m (discomfort), else 0. The terms are in
    ``info["reward_terms"]``; nothing is shaped.

    Starting State
    --------------
    The scenario's (``paper``: fixed; ``circle_crossing``, ``square_crossing``: drawn from the
    generator seeded by ``reset(seed=)``), everyone at rest facing its goal.
    ``reset(options={"starts": ..., "goals": ...})`` sets a custom layout ``(1 + num_humans,
    2)`` (m), robot first.

    Episode End
    -----------
    When the robot's episode ends, as in the parallel env. Termination: the robot collides
    with a human (``info["outcome"] == "collision"``) or reaches its goal (``"success"``).
    Truncation: the ``max_steps``-th step (100 = 25 s by default) ends without either
    (``"timeout"``). A human that reaches its goal stops there as a standing disc.

    Info
    ----
    The parallel env's ``infos["robot_0"]``: ``outcome`` (None while the episode goes on),
    ``d_min`` (m), ``reached_goal``, ``collisions``, ``reward_terms``.

    Arguments
    ---------
    ``RobotNavEnv(config=None, *, humans="orca", render_mode=None, max_cycles=None,
    **overrides)``

    * ``config``, ``max_cycles``, ``**overrides``: the world, as for
      ``crowdnav_pz.parallel_env`` (e.g. ``num_humans=5, scenario="circle_crossing"``).
    * ``humans``: the humans' policy, one object for all: ``"orca"`` (default), ``"linear"``
      (straight to the goal), a trained run directory (its CADRL policy, which must fit the
      world), or a :class:`~crowdnav_pz.agents.policies.driver.Policy` object.
    * ``render_mode``: None or ``"rgb_array"`` (the parallel env's 480 x 480 frames).

    Version History
    ---------------
    * v0: first release.
    """

    def __init__(
        self,
        config: CrowdNavConfig | None = None,
        *,
        humans: PolicySpec = "orca",
        render_mode: str | None = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        EzPickle.__init__(
            self,
            config=config,
            humans=humans,
            render_mode=render_mode,
            max_cycles=max_cycles,
            **overrides,
        )
        check_keywords("RobotNav-v0", overrides, ("config", "humans", "render_mode", "max_cycles"))
        env = CrowdNavEnv(config, render_mode=render_mode, max_cycles=max_cycles, **overrides)
        world = env.config
        policy = make_policy(humans, world, agent=human_name(0))
        others = {name: policy for name in env.possible_agents[1:]}
        self._setup(env, ROBOT, others, render_mode)


class HumanNavEnv(_AgentView):
    """One human's navigation task: that human acts, fixed policies drive the robot and the rest.

    ``gymnasium.make("crowdnav_pz/HumanNav-v0", **kwargs)`` after ``import crowdnav_pz``; the
    way to train a learned human against a fixed (ORCA or trained CADRL) robot.

    Description
    -----------
    The CrowdNav world (``crowdnav_pz.crowdnav_v0``) seen by human ``human`` (default 0): by
    default it crosses from (-3.598, -1.105) m to (3.598, 1.105) m while the robot, on ORCA,
    crosses from (0, -4) to (0, 4). Each step the robot's policy and the other humans'
    policy decide (agents sharing one policy object in one ``act_batch`` call), then the
    parallel env steps with this human's action.

    Action Space
    ------------
    The human's action space in the parallel env: ``Box(-human_v_pref, human_v_pref, (2,),
    float32)``, a velocity ``(vx, vy)`` in m/s (humans are holonomic; a faster one is scaled
    down to ``human_v_pref`` keeping its direction; any finite 2-vector is accepted).

    Observation Space
    -----------------
    ``Box(low, high, (9 + 5 num_humans,), float32)``, the human's observation: its own
    ``[px, py, vx, vy, r, gx, gy, v_pref, theta]`` (m, m/s, rad; indices 0-8), then
    ``[px, py, vx, vy, r]`` of the robot (indices 9-13), then of every other human in index
    order (itself left out). Bounds as in :class:`RobotNavEnv`.

    Rewards
    -------
    The human's env reward, the same function as the robot's with its own goal: -0.25 on a
    collision with the robot or another human, else +1 on reaching its goal, else the
    discomfort term when closer than 0.2 m to anyone, else 0 (``info["reward_terms"]``).

    Starting State
    --------------
    As :class:`RobotNavEnv`: the scenario's, seeded by ``reset(seed=)``; ``options`` as the
    parallel env's.

    Episode End
    -----------
    The view ends when this human's episode in the parallel env ends, with the parallel
    env's flags for this human:

    * **terminated**, the human's own end: it reaches its goal without colliding
      (``info["episode_end"] == "goal"``; in the parallel env it stops there and the others
      go on, but this view is over);
    * **terminated**, the episode's end caused by the robot: the robot reaches its goal
      (``"success"``) or collides (``"collision"``, possibly with this human). The world
      ends for every agent, so no further reward can follow: a true terminal state, which
      is how the parallel env flags it too;
    * **truncated**: the time limit (``"timeout"``, 100 steps = 25 s by default), unless the
      human reaches its goal on that very step (then terminated, ``"goal"``).

    ``info["episode_end"]`` is None while the episode goes on; when the human reaches its
    goal on the step the robot's episode ends it says ``"goal"`` and ``info["outcome"]``
    still holds the robot's outcome.

    Info
    ----
    The parallel env's ``infos["human_<i>"]`` (``outcome``: the robot's outcome; ``d_min``,
    ``reached_goal``, ``collisions``, ``reward_terms``), plus ``episode_end`` (above).

    Arguments
    ---------
    ``HumanNavEnv(config=None, *, human=0, robot="orca", humans="orca", render_mode=None,
    max_cycles=None, **overrides)``

    * ``config``, ``max_cycles``, ``**overrides``: the world, as for
      ``crowdnav_pz.parallel_env``; it needs at least one human (``CrowdNavConfig`` refuses
      ``num_humans=0``).
    * ``human``: index of the acting human, ``0 .. num_humans - 1``.
    * ``robot``: the robot's policy: ``"orca"`` (default; wrapped for a unicycle robot),
      ``"linear"``, a trained run directory (``crowdnav-pz train --out DIR``: its greedy CADRL
      policy; refused when its world has another observation size or kinematics), or a
      :class:`~crowdnav_pz.agents.policies.driver.Policy` object.
    * ``humans``: the other humans' policy, one object for all (same choices; default ORCA).
    * ``render_mode``: None or ``"rgb_array"``.

    Version History
    ---------------
    * v0: first release.
    """

    def __init__(
        self,
        config: CrowdNavConfig | None = None,
        *,
        human: int = 0,
        robot: PolicySpec = "orca",
        humans: PolicySpec = "orca",
        render_mode: str | None = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        EzPickle.__init__(
            self,
            config=config,
            human=human,
            robot=robot,
            humans=humans,
            render_mode=render_mode,
            max_cycles=max_cycles,
            **overrides,
        )
        check_keywords(
            "HumanNav-v0",
            overrides,
            ("config", "human", "robot", "humans", "render_mode", "max_cycles"),
        )
        env = CrowdNavEnv(config, render_mode=render_mode, max_cycles=max_cycles, **overrides)
        world = env.config
        count = world.num_humans
        if bounded_int(human, types=INTEGERS) is None:
            raise ValueError(
                f"human={human!r} is a {type(human).__name__}, not the acting human's index; "
                f"accepted: an integer in 0 .. {count - 1} (num_humans={count})"
            )
        if bounded_int(human, 0, count - 1, INTEGERS) is None:
            raise ValueError(
                f"human={human!r} is out of range; accepted: an integer in 0 .. {count - 1} "
                f"(num_humans={count})"
            )
        agent = human_name(int(human))
        human_policy = make_policy(humans, world, agent=agent)
        same = (
            isinstance(robot, str)
            and robot in POLICY_NAMES
            and robot == humans
            and world.robot_kinematics == "holonomic"
        )
        robot_policy = human_policy if same else make_policy(robot, world, agent=ROBOT)
        others: dict[str, Policy] = {ROBOT: robot_policy}
        others.update({name: human_policy for name in env.possible_agents[1:] if name != agent})
        self._setup(env, agent, others, render_mode)

    def _info(self, info: dict[str, Any], ended: bool) -> dict[str, Any]:
        info = dict(info)
        end = None
        if ended:
            at_goal = info["reached_goal"] and info["d_min"] >= 0.0
            end = "goal" if at_goal else info["outcome"]
        info["episode_end"] = end
        return info
