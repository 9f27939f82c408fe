"""CrowdNav: a robot and humans crossing paths, every one of them an explicit agent.

| Import               | ``from crowdnav_pz import crowdnav_v0``                             |
|----------------------|---------------------------------------------------------------------|
| Registered ids       | ``pettingzoo.make("parallel" or "aec", "crowdnav_pz/CrowdNav-v0")`` |
| Actions              | Continuous                                                          |
| Parallel API         | Yes (native)                                                        |
| Manual control       | No                                                                  |
| Agents               | ``agents = ['robot_0', 'human_0', ..., 'human_{n-1}']``             |
| Agent count          | ``1 + num_humans`` (2 by default)                                   |
| Action shape         | ``(2,)``                                                            |
| Action values        | ``Box(-v_pref, v_pref, (2,), float32)``; unicycle robot:            |
|                      | ``Box([-v_pref, -pi], [v_pref, pi])``                               |
| Observation shape    | ``(9 + 5 num_humans,)`` (14 by default)                             |
| Observation values   | ``Box(low, high, float32)``, bounds below                           |
| State shape          | ``(9 (1 + num_humans),)``: every agent's full state, robot first    |

Description
-----------
The world of Okudo & Yamada, "Reward Shaping with Subgoals for Social Navigation" (after
CrowdNav, Chen et al. 2019): discs on an open plane, each with a start, a goal and a preferred
speed. By default one robot crosses from (0, -4) to (0, 4) while one human crosses its path.
The robot and every human are agents of the parallel env and receive actions every step; the
humans are usually driven by ORCA (``crowdnav_pz.agents.policies.orca.ORCAPolicy``), but a learned
human is driven the same way. The mechanics are pure functions (``dynamics``, ``geometry``,
``rewards``, ``observation``) that ``step()`` only composes; a planner calls the same functions,
batched. The rules around the step (action checks, outcomes, who terminates or is truncated) are
``crowdnav_pz.episode``'s, which the vector env (``crowdnav_pz.vector``) follows too.

Action space
------------
Holonomic agents (humans always; the robot by default) command a velocity ``(vx, vy)`` in m/s.
A speed above ``v_pref`` is scaled down to ``v_pref`` with its direction kept, so any finite
2-vector is accepted (the Box only bounds what ``sample()`` draws). A unicycle robot commands
``(v, rotation)``: signed speed (m/s) and heading change for the step (rad), clipped to
``[-v_pref, v_pref]`` and ``[-pi, pi]``. A non-finite, wrongly shaped or non-real action
(complex, bool, text) is a ``ValueError``, and the world stays as it was.

Observation space
-----------------
float32, own full state then the observable state of every other agent, robot first then
humans in index order (itself left out):

| Index        | Observation                    | Min            | Max            |
|--------------|--------------------------------|----------------|----------------|
| 0, 1         | own position ``px, py`` (m)    | ``-bound``     | ``bound``      |
| 2, 3         | own velocity ``vx, vy`` (m/s)  | ``-max v_pref``| ``max v_pref`` |
| 4            | own radius (m)                 | 0              | ``max radius`` |
| 5, 6         | own goal ``gx, gy`` (m)        | ``-bound``     | ``bound``      |
| 7            | own ``v_pref`` (m/s)           | 0              | ``max v_pref`` |
| 8            | own heading ``theta`` (rad)    | ``-pi``        | ``pi``         |
| 9+5k, 10+5k  | agent k position (m)           | ``-bound``     | ``bound``      |
| 11+5k, 12+5k | agent k velocity (m/s)         | ``-max v_pref``| ``max v_pref`` |
| 13+5k        | agent k radius (m)             | 0              | ``max radius`` |

``bound`` is ``CrowdNavConfig.position_bound`` (scenario extent + ``max v_pref * time_limit``
+ 1 m: no agent can leave it within an episode). The velocity shown is the one held during
the last step. Every agent's observation space is the same object, as is every holonomic
agent's action space.

Rewards
-------
Every agent gets the same function of its own step (``rewards.reward_terms``): ``collision``
-0.25 when its closest separation ``d_min`` during the step is < 0; else ``goal`` +1 when its
centre ends the step within its radius of its goal; else ``discomfort`` when ``d_min < 0.2 m``:
``-0.1 - d_min / 2`` (preset ``paper``, default), ``(d_min - 0.2) * 0.5 * dt`` (``crowdnav``) or
that times ``(1 - speed / v_pref)`` (``scr``); else 0. ``d_min`` is exact over the step with both
discs at constant velocity (closest point of the relative segment, not only its ends). The
terms are published by name in ``infos[agent]["reward_terms"]``; no shaping is ever added here.

Starting state
--------------
``scenario="paper"`` (default): robot (0, -4) heading to (0, 4); the human at
(-3.598145756365556, -1.1049101069911202) heading to minus that point. ``circle_crossing`` and
``square_crossing`` (CrowdNav's) place ``num_humans`` humans at random, drawn from the
generator seeded by ``reset(seed=)``. Everyone starts at rest facing its goal.

Episode end
-----------
The episode ends for every agent when the robot's does. Termination: the robot collides with
a human (outcome ``collision``) or reaches its goal (``success``). Truncation: the
``max_steps``-th step (``time_limit / dt``, 100 steps = 25 s by default) ends without either
(``timeout``). A human that reaches its goal earlier is terminated on that step, stops there and
stays in the world as a standing disc. Human-human collisions are penalised in that human's
reward and reported in ``infos[agent]["collisions"]``, but end nothing.

``infos[agent]`` holds ``outcome`` (the robot's: ``"success"``, ``"collision"``, ``"timeout"`` or
``None`` while it goes on), ``d_min`` (m, this agent's closest separation during the step;
``inf`` without neighbours), ``reached_goal``, ``collisions`` (names it overlapped) and
``reward_terms`` (``goal``, ``collision``, ``discomfort``).

Arguments
---------
``parallel_env(config=None, *, render_mode=None, max_cycles=None, **overrides)``

* ``config``: a ``CrowdNavConfig``; the defaults are the paper's world.
* ``overrides``: any ``CrowdNavConfig`` field by name, e.g. ``num_humans=5,
  scenario="circle_crossing", reward="crowdnav", robot_kinematics="unicycle"``. Ranges:
  lengths in (0, 1e4] m, speeds in (0, 100] m/s, ``time_step`` in (0, 60] s, 1 .. 1e7 steps,
  1 .. 1000 humans; anything else is a ``ValueError`` naming the field and its range.
* ``max_cycles``: steps before truncation (1 .. 1e7); sets ``time_limit = max_cycles *
  time_step``.
* ``render_mode``: ``None`` (default; ``render()`` warns and returns ``None``) or ``"rgb_array"``:
  ``render()`` returns a top-down uint8 frame ``(480, 480, 3)`` (``CrowdNavEnv.FRAME_SIZE``) of
  the square ``+-(scenario extent + 1 m + max radius)``, rounded up to whole metres
  (``render_bounds``): white, a light grid every 1 m, robot blue and humans orange as discs of
  their radii, velocity lines, goal crosses and this episode's trails (``crowdnav_pz.render``),
  captioned at the top left with the step, the time and the outcome (``running`` until the
  episode ends) and a colour legend at the bottom left; set ``env.render_caption = False``
  for bare frames. Rendering draws no random number and changes nothing in the episode.

Version history
---------------
* v0: first release.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import EzPickle, seeding
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from crowdnav_pz import episode
from crowdnav_pz import render as rendering
from crowdnav_pz.config import CrowdNavConfig
from crowdnav_pz.episode import OUTCOMES as OUTCOMES  # re-exported: its public home
from crowdnav_pz.episode import (
    AgentTable,
    WorldArrays,
    agent_end,
    build_config,
    commands_from_mapping,
    may_end,
    outcome_conditions,
    rest_d_min,
    robot_outcome,
    step_world,
    terminates,
)
from crowdnav_pz.observation import GOAL, POSITION, RADIUS, VELOCITY, build_observations
from crowdnav_pz.transition import start_state


class CrowdNavEnv(ParallelEnv, EzPickle):
    """The CrowdNav world as a PettingZoo ``ParallelEnv``; the module docstring is its manual."""

    metadata = {  # noqa: RUF012 - PettingZoo reads metadata as a class attribute
        "name": "crowdnav_v0",
        "render_modes": ["rgb_array"],
        "is_parallelizable": True,
        "render_fps": 4,
    }

    FRAME_SIZE: tuple[int, int] = rendering.FRAME_SIZE
    """``render()`` frame ``(height, width)`` (pixels), 480 x 480."""

    def __init__(
        self,
        config: CrowdNavConfig | None = None,
        *,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        EzPickle.__init__(
            self, config=config, render_mode=render_mode, max_cycles=max_cycles, **overrides
        )
        self.config = build_config(config, max_cycles, overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            accepted = ", ".join(map(repr, [None, *self.metadata["render_modes"]]))
            raise ValueError(f"render_mode={render_mode!r} is not supported; accepted: {accepted}")
        self.render_mode = render_mode
        # the instance's own copy: frames per second follow this world's time step
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.time_step}
        config = self.config

        self._agents = agents = AgentTable.from_config(config)
        self.possible_agents = list(agents.names)
        self._index = agents.index
        self._num_agents = len(agents)
        self.agents: list[str] = []
        self._observation_space = episode.observation_space(config)
        self._action_spaces = episode.action_spaces(config)
        self.state_space = episode.state_space(self._observation_space, self._num_agents)
        self._world = WorldArrays((self._num_agents,))
        self._state = self._world.full
        self._finished = np.ones(self._num_agents, dtype=bool)
        self._steps = 0
        self._outcome: str | None = None
        self._has_reset = False
        self.np_random, self._np_random_seed = seeding.np_random(None)
        # rendering only: past positions of this episode and the empty grid, fixed per env
        self._trail: list[np.ndarray] = []
        self.render_bounds = _render_bounds(config)
        self._background: np.ndarray | None = None
        self.render_caption = True
        """Whether ``render()`` writes the step, time, outcome and a colour legend."""
        if render_mode is not None:
            self._background = rendering.grid_image(self.render_bounds, self.FRAME_SIZE)

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The observation space of ``agent`` (the same object for every agent and call)."""
        self._agents.agent_index(agent)
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """The action space of ``agent`` (the same object on every call)."""
        self._agents.agent_index(agent)
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` reseeds the only random generator.

        ``options`` may hold ``"starts"`` and ``"goals"``: ``(num_agents, 2)`` arrays (m), robot
        first, that replace the scenario's (a custom start state; both or neither). Other keys
        are ignored with a warning.
        """
        if seed is not None:
            self.np_random, self._np_random_seed = seeding.np_random(seed)
        config = self.config
        starts, goals = config.layout.sample(
            self.np_random,
            config.num_humans,
            config.robot_radius,
            config.human_radius,
            config.reward.discomfort_dist,
        )
        if options:
            starts, goals = self._custom_layout(options, starts, goals)
        state = self._state
        state[:] = start_state(starts, goals, self._agents.radius, self._agents.v_pref)
        self._finished[:] = False
        self._steps = 0
        self._outcome = None
        self._has_reset = True
        self.agents = self.possible_agents[:]
        if self.render_mode is not None:
            self._trail = [state[:, POSITION].copy()]

        d_min = rest_d_min(self._world.position, self._agents)
        observations = build_observations(state)
        zero = {"goal": 0.0, "collision": 0.0, "discomfort": 0.0}
        infos = {
            name: {
                "outcome": None,
                "d_min": float(d_min[i]),
                "reached_goal": False,
                "collisions": (),
                "reward_terms": dict(zero),
            }
            for i, name in enumerate(self.agents)
        }
        return {name: observations[i] for i, name in enumerate(self.agents)}, infos

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance the world by one step of ``dt`` with every live agent's action."""
        if not self._has_reset:
            raise ValueError("step() was called before reset(); call reset() first")
        if not self.agents:
            raise ValueError("step() was called after the episode ended; call reset() first")
        live = self.agents
        command = commands_from_mapping(actions, live, self._agents)
        config = self.config
        state = self._state
        step = step_world(self._world, command, self._agents, config)
        separation, d_min, arrived, terms = (
            step.separation,
            step.d_min,
            step.reached_goal,
            step.terms,
        )
        self._steps += 1
        if self.render_mode is not None:
            self._trail.append(state[:, POSITION].copy())

        d_list = d_min.tolist()
        arrived_list = arrived.tolist()
        outcome = robot_outcome(
            outcome_conditions(d_list[0], arrived_list[0], self._steps, config.max_steps)
        )
        self._outcome = outcome
        episode_over = outcome is not None
        terminated_all = terminates(outcome)

        observations = build_observations(state)
        goal_term = terms.goal.tolist()
        collision_term = terms.collision.tolist()
        discomfort_term = terms.discomfort.tolist()
        any_collision = min(d_list) < 0.0
        obs_out: dict[str, np.ndarray] = {}
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        truncations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        parked: list[int] = []
        ending = may_end(episode_over, arrived_list)
        for name in live:
            i = self._index[name]
            if ending:
                at_goal, terminations[name], truncations[name] = agent_end(
                    episode_over, terminated_all, arrived_list[i], d_list[i]
                )
                if at_goal:
                    parked.append(i)
            else:  # agent_end's flags, all false
                terminations[name] = truncations[name] = False
            obs_out[name] = observations[i]
            rewards[name] = goal_term[i] + collision_term[i] + discomfort_term[i] + 0.0
            infos[name] = {
                "outcome": outcome,
                "d_min": d_list[i],
                "reached_goal": arrived_list[i],
                "collisions": self._collisions(separation[i]) if any_collision else (),
                "reward_terms": {
                    "goal": goal_term[i] + 0.0,  # + 0.0: report 0, never -0.0
                    "collision": collision_term[i] + 0.0,
                    "discomfort": discomfort_term[i] + 0.0,
                },
            }
        if episode_over:
            self._finished[:] = True
            self.agents = []
        elif parked:
            self._finished[parked] = True
            self.agents = [name for name in live if not self._finished[self._index[name]]]
        return obs_out, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Every agent's full state ``[px, py, vx, vy, r, gx, gy, v_pref, theta]``, flat float32."""
        return self._state.reshape(-1).astype(np.float32)

    def render(self) -> np.ndarray | None:
        """The current frame, uint8 ``(height, width, 3)`` = ``(*FRAME_SIZE, 3)``, a new array.

        With ``render_mode="rgb_array"``: top-down over ``render_bounds`` (m); the mapping from
        world to pixels is ``crowdnav_pz.render.world_to_pixel``. Finished agents are drawn where
        they stopped; after the episode ends the last frame can still be rendered. Captioned
        (step, time ``step * dt``, outcome or ``running``; a legend of the colours) unless
        ``render_caption`` is False. With ``render_mode=None`` it warns and returns ``None``
        (PettingZoo's convention).

        Raises:
            ValueError: when called before ``reset()`` (with a render mode).
        """
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() was called with render_mode=None; create the env with "
                'render_mode="rgb_array" to get frames'
            )
            return None
        if not self._has_reset:
            raise ValueError("render() was called before reset(); call reset() first")
        state = self._state
        frame = rendering.render_frame(
            state[:, POSITION],
            state[:, VELOCITY],
            state[:, RADIUS],
            state[:, GOAL],
            self.render_bounds,
            trails=np.stack(self._trail) if self._trail else None,
            size=self.FRAME_SIZE,
            background=self._background,
        )
        if not self.render_caption:
            return frame
        caption = rendering.step_caption(self._steps, self.config.time_step, self._outcome)
        return rendering.caption_frame(frame, [caption])

    def close(self) -> None:
        """Nothing to release."""

    # ------------------------------------------------------------------ helpers
    @property
    def outcome(self) -> str | None:
        """The robot's outcome so far: ``None`` while the episode goes on."""
        return self._outcome

    @property
    def num_steps(self) -> int:
        """Steps taken in the current episode."""
        return self._steps

    @property
    def world_state(self) -> np.ndarray:
        """A copy of the full state, float64 ``(num_agents, 9)``, robot first."""
        return self._state.copy()

    def _custom_layout(
        self, options: dict[str, Any], starts: np.ndarray, goals: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        unknown = sorted(set(options) - {"starts", "goals"})
        if unknown:
            warnings.warn(
                f"reset() ignores unknown option(s) {', '.join(map(repr, unknown))}; "
                "accepted: 'starts', 'goals'",
                stacklevel=3,
            )
        if ("starts" in options) != ("goals" in options):
            raise ValueError("reset(options=...) needs both 'starts' and 'goals', or neither")
        if "starts" not in options:
            return starts, goals
        layout = []
        for key in ("starts", "goals"):
            try:
                value = np.array(options[key], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(
                    f"reset option {key!r} must be a ({self._num_agents}, 2) array of positions "
                    f"(m), got {options[key]!r}"
                ) from None
            if value.shape != (self._num_agents, 2) or not np.isfinite(value).all():
                raise ValueError(
                    f"reset option {key!r} must be a finite ({self._num_agents}, 2) array "
                    f"(m), robot first; got shape {value.shape}"
                )
            limit = self.config.position_bound - self.config.max_v_pref * self.config.time_limit
            if np.abs(value).max() > limit:
                raise ValueError(
                    f"reset option {key!r} has a coordinate of {np.abs(value).max():.6g} m; "
                    f"accepted: within +-{limit:.6g} m (the scenario's extent + 1 m, so that "
                    "observations stay in their space)"
                )
            layout.append(value)
        return layout[0], layout[1]

    def _collisions(self, separation_row: np.ndarray) -> tuple[str, ...]:
        return tuple(self.possible_agents[j] for j in np.flatnonzero(separation_row < 0.0))


def _render_bounds(config: CrowdNavConfig) -> tuple[float, float, float, float]:
    """The square ``render()`` shows (m): every start and goal ``reset()`` accepts, whole discs.

    Half-width: the scenario extent + 1 m (the reach of custom layouts) + the largest radius,
    rounded up to a whole metre so that the frame's edges fall on grid lines.
    """
    reach = config.layout.extent() + 1.0 + max(config.robot_radius, config.human_radius)
    half = float(np.ceil(reach))
    return (-half, half, -half, half)


def parallel_env(config: CrowdNavConfig | None = None, **kwargs: Any) -> CrowdNavEnv:
    """The native parallel env (see the module docstring for the arguments)."""
    return CrowdNavEnv(config, **kwargs)


def raw_env(config: CrowdNavConfig | None = None, **kwargs: Any) -> AECEnv:
    """The AEC form, without wrappers: ``parallel_to_aec(parallel_env(...))``."""
    return parallel_to_aec(parallel_env(config, **kwargs))


def env(config: CrowdNavConfig | None = None, **kwargs: Any) -> AECEnv:
    """The AEC form with PettingZoo's standard order-enforcing wrapper.

    Actions are not clipped to the Box by a wrapper: the env scales an over-speed velocity
    down along its own direction, which a per-component clip would not preserve.
    """
    return wrappers.OrderEnforcingWrapper(raw_env(config, **kwargs))
