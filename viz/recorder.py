"""A PettingZoo parallel-env wrapper that records episodes to an explicit rerun stream.

``RecordingWrapper(env, stream)`` behaves exactly like ``env`` (it only reads the env's state
after ``reset`` and ``step``; it never draws randomness, never changes an action). It buffers
each episode in plain lists and sends it in a few columnar ``send_columns`` calls at the next
``reset``, ``finish`` or ``close``: cheap enough to record every training episode. What a
learner knows and the env does not (the shaping term ``F``, the potential, the abstract state
``z``, the value of the chosen action) is attached to the step just taken with
:meth:`RecordingWrapper.annotate`.

Entity paths (mirroring the scene, as rerun's robotics examples):

==============================  ============================================================
``world/arena``                 the square the observations can reach (static)
``world/robot_0``               position (m) with its radius, colour, label (the latter static)
``world/robot_0/velocity``      velocity arrow (m/s drawn as m per 1 s)
``world/robot_0/trajectory``    the episode's path so far
``world/robot_0/goal``          goal marker (static when the layout never changes)
``world/humans/human_<i>/...``  the same for every human
``world/cone/human_<i>``        the subgoal cone behind human ``i`` (135..225 degrees from
                                its velocity, drawn 2 m long): grey, green once achieved this
                                episode, bright green while the robot is inside
``metrics/reward/<agent>``      each agent's env reward of the step (while it is live)
``metrics/d_min``               the robot's closest separation during the step (m)
``metrics/<name>``              annotations: ``shaping`` (F), ``potential`` (Phi(s')),
                                ``abstract_state`` (z after the step), ``value`` (the chosen
                                action's lookahead score), any other finite number
``events``                      ``TextLog``: episode start, subgoal achieved, human at goal,
                                collision, outcome
``episodes``                    one summary row per episode at its last step (outcome, steps,
                                min_separation, subgoals_achieved, seed)
``description``                 the world's settings (static text)
==============================  ============================================================

Timelines: ``step`` (env steps since the recording began; an episode of ``T`` steps takes
``T + 1`` positions, its start and each step's end), ``sim_time`` (``step * time_step`` as a
duration) and ``episode`` (the episode's number). Both ``step`` and ``sim_time`` run on over
the episodes of a recording, so that scrubbing through a file plays its episodes in order.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection
from dataclasses import asdict
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
from pettingzoo.utils.wrappers import BaseParallelWrapper

from crowdnav_pz import ROBOT
from crowdnav_pz.numbers import INTEGERS, bounded_int
from crowdnav_pz.observation import GOAL, POSITION, RADIUS, VELOCITY
from crowdnav_pz.shaping.subgoals import behind_human
from crowdnav_pz.viz.blueprint import DESCRIPTION, EPISODES, EVENTS, METRICS, WORLD
from crowdnav_pz.viz.scene import (
    ARENA_COLOR,
    CONE_ACHIEVED_COLOR,
    CONE_IDLE_COLOR,
    CONE_INSIDE_COLOR,
    CONE_LENGTH,
    HUMAN_COLOR,
    LEARNED_HUMAN_COLOR,
    ROBOT_COLOR,
    arena_outline,
    cone_polygons,
    robot_observations,
)
from crowdnav_pz.viz.spawn import flush_stream

ANNOTATION_NAMES = ("shaping", "potential", "abstract_state", "value")
"""Annotations with a documented meaning (any other finite number is accepted too)."""
OUTCOMES = ("success", "collision", "timeout", "abandoned", "interrupted")
"""Recorded outcomes: the env's three, ``abandoned`` (reset before the end) and
``interrupted`` (closed before the end)."""


def agent_path(agent: str) -> str:
    """Entity path of an agent: ``world/robot_0`` or ``world/humans/human_<i>``."""
    return f"{WORLD}/{agent}" if agent == ROBOT else f"{WORLD}/humans/{agent}"


class RecordingWrapper(BaseParallelWrapper):
    """Record every episode of a crowdnav-pz parallel env to ``stream``.

    Args:
        env: a :class:`crowdnav_pz.CrowdNavEnv` (or a parallel wrapper of one).
        stream: the explicit rerun stream to log to (the caller opens and closes it, e.g.
            with :func:`crowdnav_pz.viz.rrd.recording_file`).
        episode: number of the first recorded episode (the ``episode`` timeline); each
            ``reset`` after the first counts on.
        static_goals: log goals once as static (True) or at each episode's start (False);
            None: static exactly when the scenario is ``paper`` (a fixed layout).
        learned: names of agents driven by a learned policy (drawn in another colour,
            labelled "(learned)").

    Raises:
        ValueError: on an env that is not crowdnav-pz, or an unknown learned agent.
    """

    def __init__(
        self,
        env: Any,
        stream: rr.RecordingStream,
        *,
        episode: int = 0,
        static_goals: bool | None = None,
        learned: Collection[str] = (),
    ) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not hasattr(base, "world_state") or not hasattr(base, "config"):
            raise ValueError(f"RecordingWrapper needs a crowdnav-pz env, got {type(base).__name__}")
        if not isinstance(stream, rr.RecordingStream):
            raise ValueError(f"stream must be a rerun.RecordingStream, got {type(stream).__name__}")
        if bounded_int(episode, 0) is None:
            raise ValueError(f"episode={episode!r} must be an integer >= 0")
        unknown = sorted(set(learned) - set(base.possible_agents))
        if unknown:
            raise ValueError(
                f"learned agents {unknown} are not in this env; agents: {base.possible_agents}"
            )
        self.stream = stream
        self.config = base.config
        self.learned = frozenset(learned)
        self.static_goals = (
            self.config.scenario == "paper" if static_goals is None else bool(static_goals)
        )
        self._next_episode = episode
        self._next_step = 0
        self._static_logged = False
        self._goals: np.ndarray | None = None
        self._buffer: _EpisodeBuffer | None = None
        self.episodes_recorded = 0
        """Episodes sent to the stream so far."""

    # ------------------------------------------------------------------ env interface
    @property
    def agents(self) -> list[str]:
        """The live agents (the env's)."""
        return self.env.agents

    @property
    def possible_agents(self) -> list[str]:
        """All agents (the env's)."""
        return self.env.possible_agents

    @property
    def world_state(self) -> np.ndarray:
        """The env's full state, float64 ``(A, 9)``."""
        return self.env.unwrapped.world_state

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Send the buffered episode (a running one as ``abandoned``), reset the env and start
        buffering the next one."""
        if self._buffer is not None and self._buffer.outcome is None:
            self._buffer.outcome = "abandoned"
        self.finish()
        observations, infos = self.env.reset(seed=seed, options=options)
        state = self.world_state
        if not self._static_logged:
            self._log_static(state)
        if self.static_goals:
            if self._goals is None:
                self._goals = state[:, GOAL].copy()
            elif not np.array_equal(self._goals, state[:, GOAL]):
                raise ValueError(
                    "this episode's goals differ from the recording's static goals; record "
                    "with static_goals=False for worlds whose goals change"
                )
        self._buffer = _EpisodeBuffer(
            episode=self._next_episode,
            first_step=self._next_step,
            seed=bounded_int(seed, types=INTEGERS),
            states=[state],
        )
        return observations, infos

    def step(self, actions: dict[str, Any]) -> tuple[Any, Any, Any, Any, Any]:
        """Step the env and buffer what it did (sent by the next ``reset``, ``finish`` or
        ``close``, so that annotations of the final step make it in)."""
        if self._buffer is None:
            raise RuntimeError("step() before reset(): call reset() to start an episode")
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        buffer = self._buffer
        buffer.states.append(self.world_state)
        buffer.rewards.append(dict(rewards))
        buffer.annotations.append({})
        step = len(buffer.rewards)
        robot = infos.get(ROBOT, {})
        buffer.d_min.append(float(robot.get("d_min", math.nan)))
        for agent, info in infos.items():
            for other in info.get("collisions", ()):
                if agent < other or other not in infos:  # each pair once
                    buffer.events.append((step, f"collision: {agent} and {other}", "WARN"))
            if agent != ROBOT and terminations.get(agent) and info.get("reached_goal"):
                buffer.events.append((step, f"{agent} reached its goal", "INFO"))
        buffer.outcome = robot.get("outcome")
        return observations, rewards, terminations, truncations, infos

    def annotate(self, **values: float) -> None:
        """Attach learner-side numbers to the step just taken (``metrics/<name>``).

        Known names: ``shaping`` (F of the step), ``potential`` (Phi of the state after it),
        ``abstract_state`` (z after it), ``value`` (the chosen action's lookahead score).
        Non-finite values are skipped (e.g. no value for a random exploratory action).

        Raises:
            RuntimeError: before the first step of an episode.
            ValueError: on a name that is not a simple identifier or a non-number.
        """
        buffer = self._buffer
        if buffer is None or not buffer.annotations:
            raise RuntimeError("annotate() attaches to a step: call it after step()")
        target = buffer.annotations[-1]
        for name, value in values.items():
            if not name.isidentifier():
                raise ValueError(f"annotation name {name!r} must be an identifier")
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise ValueError(f"annotation {name}={value!r} must be a number")
            target[name] = float(value)

    def set_episode(self, number: int, first_step: int | None = None) -> None:
        """Number the next episode ``number`` (the ``episode`` timeline; e.g. the training
        episode when only every K-th is recorded) and, if given, start it at ``first_step``
        on the ``step`` timeline. Call between episodes.

        Raises:
            ValueError: unless ``number`` (and ``first_step``) are integers >= 0.
        """
        for name, value in (("episode number", number), ("first_step", first_step)):
            if value is None and name == "first_step":
                continue
            if bounded_int(value, 0) is None:
                raise ValueError(f"{name} {value!r} must be an integer >= 0")
        self._next_episode = number
        if first_step is not None:
            self._next_step = first_step

    def finish(self) -> None:
        """Send the buffered episode now: with its outcome if it ended, else as
        ``interrupted`` (``reset`` sends a running one as ``abandoned``). No-op without one."""
        buffer = self._buffer
        if buffer is not None:
            self._buffer = None
            self._send(buffer, buffer.outcome or "interrupted")

    def close(self) -> None:
        """Send the buffered episode (see :meth:`finish`), flush the stream, close the env."""
        self.finish()
        flush_stream(self.stream)
        self.env.close()

    # ------------------------------------------------------------------ logging

    def _log_static(self, state: np.ndarray) -> None:
        stream = self.stream
        config = self.config
        stream.log(
            f"{WORLD}/arena",
            rr.LineStrips2D([arena_outline(config.position_bound)], colors=[ARENA_COLOR]),
            static=True,
        )
        settings = {
            key: (asdict(value) if hasattr(value, "__dataclass_fields__") else value)
            for key, value in ((f, getattr(config, f)) for f in config.field_names())
        }
        stream.log(
            DESCRIPTION,
            rr.TextDocument(
                "crowdnav-pz recording\n\n```json\n" + json.dumps(settings, indent=2) + "\n```",
                media_type="text/markdown",
            ),
            static=True,
        )
        for index, agent in enumerate(self.possible_agents):
            color = self._color(agent)
            label = agent + (" (learned)" if agent in self.learned else "")
            stream.log(
                agent_path(agent),
                rr.Points2D.from_fields(
                    radii=[state[index, RADIUS]], colors=[color], labels=[label]
                ),
                static=True,
            )
            if self.static_goals:
                stream.log(
                    f"{agent_path(agent)}/goal",
                    _goal_marker(state[index, GOAL], color),
                    static=True,
                )
        self._static_logged = True

    def _color(self, agent: str) -> tuple[int, int, int, int]:
        if agent == ROBOT:
            return ROBOT_COLOR
        return LEARNED_HUMAN_COLOR if agent in self.learned else HUMAN_COLOR

    def _send(self, buffer: _EpisodeBuffer, outcome: str) -> None:
        """Log one finished (or cut) episode in columns, then its events and summary."""
        stream = self.stream
        # every list has one entry per step (states one more), unless an interrupt landed
        # between their appends: keep the steps all of them hold
        steps = min(len(buffer.states) - 1, len(buffer.rewards), len(buffer.d_min),
                    len(buffer.annotations))  # fmt: skip
        states = np.stack(buffer.states[: steps + 1])  # (T + 1, A, 9)
        buffer.rewards, buffer.d_min = buffer.rewards[:steps], buffer.d_min[:steps]
        buffer.annotations = buffer.annotations[:steps]
        buffer.events = [event for event in buffer.events if event[0] <= steps]
        dt = self.config.time_step
        sequence = buffer.first_step + np.arange(steps + 1)

        def times(rows: np.ndarray) -> list[rr.TimeColumn]:
            return [
                rr.TimeColumn("step", sequence=sequence[rows]),
                rr.TimeColumn("sim_time", duration=sequence[rows] * dt),
                rr.TimeColumn("episode", sequence=np.full(len(rows), buffer.episode)),
            ]

        every = np.arange(steps + 1)
        after = every[1:]
        at_every, at_after = times(every), times(after)  # shared by most streams
        for index, agent in enumerate(self.possible_agents):
            path = agent_path(agent)
            positions = states[:, index, POSITION]
            stream.send_columns(path, indexes=at_every, columns=rr.Points2D.columns(
                positions=positions))  # fmt: skip
            stream.send_columns(
                f"{path}/velocity",
                indexes=at_every,
                columns=rr.Arrows2D.columns(origins=positions, vectors=states[:, index, VELOCITY]),
            )
            stream.send_columns(
                f"{path}/trajectory",
                indexes=at_every,
                columns=rr.LineStrips2D.columns(
                    strips=strips_array(positions[_prefix_index(steps + 1)], every + 1),
                    colors=np.tile(self._color(agent), (steps + 1, 1)),
                ),
            )
            if not self.static_goals:
                first = every[:1]
                stream.send_columns(
                    f"{path}/goal",
                    indexes=times(first),
                    columns=rr.Points2D.columns(
                        positions=states[:1, index, GOAL],
                        radii=[0.12],
                        colors=[self._color(agent)],
                    ),
                )
            live = np.array([agent in r for r in buffer.rewards], dtype=bool)
            if live.any():
                values = np.array([r[agent] for r in buffer.rewards if agent in r])
                stream.send_columns(
                    f"{METRICS}/reward/{agent}",
                    indexes=times(after[live]),
                    columns=rr.Scalars.columns(scalars=values),
                )
        d_min = np.array(buffer.d_min)
        stream.send_columns(
            f"{METRICS}/d_min", indexes=at_after, columns=rr.Scalars.columns(scalars=d_min)
        )
        names = sorted({name for row in buffer.annotations for name in row})
        for name in names:
            values = np.array([row.get(name, math.nan) for row in buffer.annotations])
            finite = np.isfinite(values)
            if finite.any():
                stream.send_columns(
                    f"{METRICS}/{name}",
                    indexes=times(after[finite]),
                    columns=rr.Scalars.columns(scalars=values[finite]),
                )
        achieved = self._log_cones(states, at_every, every)
        events = [(0, self._start_text(buffer), "INFO")]
        events += [
            (int(first), f"subgoal achieved: behind {human}", "INFO")
            for human, first in achieved.items()
        ]
        events += buffer.events
        min_separation = float(np.nanmin(d_min)) if steps and np.isfinite(d_min).any() else None
        summary = (
            f"episode {buffer.episode}: {outcome} after {steps} steps ({steps * dt:g} s), "
            + (f"min separation {min_separation:.3f} m, " if min_separation is not None else "")
            + f"subgoals achieved {len(achieved)}"
        )
        events.append((steps, summary, "INFO" if outcome == "success" else "WARN"))
        events.sort(key=lambda event: event[0])  # stable: start first, outcome last
        rows = np.array([event[0] for event in events])
        stream.send_columns(
            EVENTS,
            indexes=times(rows),
            columns=rr.TextLog.columns(
                text=[event[1] for event in events], level=[event[2] for event in events]
            ),
        )
        stream.send_columns(
            EPISODES,
            indexes=times(np.array([steps])),
            columns=rr.AnyValues.columns(
                outcome=[outcome],
                steps=[steps],
                min_separation=[math.nan if min_separation is None else min_separation],
                subgoals_achieved=[len(achieved)],
                seed=[-1 if buffer.seed is None else buffer.seed],
            ),
        )
        flush_stream(stream)
        self._next_episode = buffer.episode + 1
        self._next_step = buffer.first_step + steps + 1
        self.episodes_recorded += 1

    def _log_cones(
        self, states: np.ndarray, at_every: list[rr.TimeColumn], every: np.ndarray
    ) -> dict[str, int]:
        """Log each human's cone per step; return ``{human: first step inside}``."""
        humans = self.possible_agents[1:]
        if not humans:
            return {}
        # float32, as the env's observations the shaper tests, so both agree on the boundary
        observations = robot_observations(states)
        achieved: dict[str, int] = {}
        for index, human in enumerate(humans):
            outlines, defined = cone_polygons(
                states[:, index + 1, POSITION], states[:, index + 1, VELOCITY], CONE_LENGTH
            )
            inside = behind_human(observations, index)
            inside[0] = False  # a subgoal is achieved by a step's next state, never by s_0
            hits = np.flatnonzero(inside)
            first = int(hits[0]) if len(hits) else len(every)
            if len(hits):
                achieved[human] = first
            colors = np.where(
                inside[:, None],
                np.array(CONE_INSIDE_COLOR),
                np.where((every >= first)[:, None], CONE_ACHIEVED_COLOR, CONE_IDLE_COLOR),
            )
            self.stream.send_columns(
                f"{WORLD}/cone/{human}",
                indexes=at_every,
                columns=rr.LineStrips2D.columns(
                    strips=strips_array(
                        outlines[defined].reshape(-1, 2),
                        np.full(int(defined.sum()), outlines.shape[-2]),
                    ),
                    colors=colors[defined],
                ).partition(defined.astype(np.int64)),
            )
        return achieved

    @staticmethod
    def _start_text(buffer: _EpisodeBuffer) -> str:
        seed = f" (seed {buffer.seed})" if buffer.seed is not None else ""
        return f"episode {buffer.episode} starts{seed}"


class _EpisodeBuffer:
    """What one episode accumulates until it is sent (plain lists, cheap to append)."""

    __slots__ = ("annotations", "d_min", "episode", "events", "first_step", "outcome", "rewards",
                 "seed", "states")  # fmt: skip

    def __init__(
        self, *, episode: int, first_step: int, seed: int | None, states: list[np.ndarray]
    ) -> None:
        self.episode = episode
        self.first_step = first_step
        self.seed = seed
        self.states = states
        self.rewards: list[dict[str, float]] = []
        self.d_min: list[float] = []
        self.annotations: list[dict[str, float]] = []
        self.events: list[tuple[int, str, str]] = []
        self.outcome: str | None = None


_STRIP_TYPE = rr.components.LineStrip2DBatch._ARROW_DATATYPE


def strips_array(points: np.ndarray, lengths: np.ndarray) -> pa.Array:
    """Line strips as one Arrow array, rerun's ``LineStrip2D`` layout, built without a Python
    loop (rerun converts a list of strips one by one, ~30 us each).

    Args:
        points: every strip's points one after the other (m), ``(N, 2)``.
        lengths: points per strip, ints ``(S,)`` summing to ``N``.

    Returns:
        An Arrow ``list<fixed_size_list<float32, 2>>`` array of ``S`` strips.
    """
    offsets = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    flat = pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1))
    values = pa.FixedSizeListArray.from_arrays(flat, type=_STRIP_TYPE.value_type)
    return pa.ListArray.from_arrays(pa.array(offsets), values, type=_STRIP_TYPE)


def _prefix_index(count: int) -> np.ndarray:
    """``[0, 0, 1, 0, 1, 2, ...]``: the points of every prefix ``[:1], [:2], ..., [:count]``."""
    return np.tril_indices(count)[1]


def _goal_marker(goal: np.ndarray, color: tuple[int, int, int, int]) -> rr.Points2D:
    return rr.Points2D([goal], radii=[0.12], colors=[color])
