"""The world's configuration: one frozen dataclass, validated at construction.

Defaults are the paper's experiment. Every bad value raises a
``ValueError`` that names the field, the value and the accepted range.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import Any

from crowdnav_pz.dynamics import KINEMATICS
from crowdnav_pz.numbers import check_int, finite_float
from crowdnav_pz.rewards import RewardConfig
from crowdnav_pz.scenarios import SCENARIO_BUILDERS, SCENARIO_SETTINGS, SCENARIOS, Scenario

ROBOT = "robot_0"
"""Name of the robot agent."""


def human_name(index: int) -> str:
    """Name of the human with the given index (``human_0`` ...)."""
    return f"human_{index}"


MAX_LENGTH = 1e4
"""Largest radius, circle radius, square width or start noise accepted (m): 10 km."""
MAX_SPEED = 100.0
"""Largest preferred speed accepted (m/s)."""
MAX_TIME_STEP = 60.0
"""Largest time step accepted (s)."""
MAX_STEPS = 10_000_000
"""Largest episode length accepted (steps)."""
MAX_HUMANS = 1000
"""Most humans accepted."""


def _number(name: str, value: object, unit: str, low: str) -> float:
    """``value`` as a float if it is a finite real number (not a bool), else a ``ValueError``."""
    number = finite_float(value)
    if number is None:
        raise ValueError(f"{name}={value!r} must be a finite number {low} ({unit})")
    return number


def _positive(name: str, value: float, unit: str, maximum: float) -> None:
    number = _number(name, value, unit, "> 0")
    if not 0 < number <= maximum:
        raise ValueError(f"{name}={value!r} must be > 0 and <= {maximum:g} ({unit})")


@dataclass(frozen=True)
class CrowdNavConfig:
    """Everything that defines a CrowdNav world; the defaults are the paper's experiment."""

    time_step: float = 0.25
    """Duration of one step ``dt`` (s), in (0, 60]."""
    time_limit: float = 25.0
    """Episode length before truncation (s), a multiple of ``time_step``: 1 .. 1e7 steps."""
    num_humans: int = 1
    """Number of humans, 1 .. 1000 (exactly 1 for the ``paper`` scenario)."""
    scenario: str = "paper"
    """Start and goal layout, one of ``paper``, ``circle_crossing``, ``square_crossing``."""
    robot_radius: float = 0.3
    """Robot disc radius (m), in (0, 1e4] (every length has this range)."""
    robot_v_pref: float = 1.0
    """Robot preferred (and maximum) speed (m/s), in (0, 100] (as ``human_v_pref``)."""
    robot_kinematics: str = "holonomic"
    """Robot action form: ``holonomic`` ``(vx, vy)`` or ``unicycle`` ``(v, rotation)``."""
    human_radius: float = 0.3
    """Human disc radius (m), > 0."""
    human_v_pref: float = 1.0
    """Human preferred (and maximum) speed (m/s), > 0; humans are holonomic."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward parameters; a preset name (``paper``, ``crowdnav``, ``scr``) is accepted too."""
    circle_radius: float = 4.0
    """``circle_crossing``: radius of the circle the humans start on (m), > 0."""
    start_noise: float = 0.5
    """``circle_crossing``: uniform noise on each start coordinate, +- this (m), in [0, 1e4]."""
    square_width: float = 10.0
    """``square_crossing``: side of the square (m), > 0."""

    def __post_init__(self) -> None:
        if isinstance(self.reward, str):
            object.__setattr__(self, "reward", RewardConfig(preset=self.reward))
        elif not isinstance(self.reward, RewardConfig):
            raise ValueError(
                f"reward={self.reward!r} must be a RewardConfig or a preset name "
                "(paper, crowdnav, scr)"
            )
        _positive("time_step", self.time_step, "s", MAX_TIME_STEP)
        _positive("time_limit", self.time_limit, "s", MAX_STEPS * MAX_TIME_STEP)
        steps = self.time_limit / self.time_step
        if not steps <= MAX_STEPS:
            raise ValueError(
                f"time_limit={self.time_limit!r} / time_step={self.time_step!r} = {steps:g} "
                f"steps; at most {MAX_STEPS} are accepted"
            )
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
            raise ValueError(
                f"time_limit={self.time_limit!r} must be a positive multiple of "
                f"time_step={self.time_step!r} (s)"
            )
        check_int("num_humans", self.num_humans, 1, MAX_HUMANS)
        if self.scenario not in SCENARIOS:
            raise ValueError(
                f"scenario {self.scenario!r} is unknown; accepted: {', '.join(SCENARIOS)}"
            )
        if self.scenario == "paper" and self.num_humans != 1:
            raise ValueError(
                f"num_humans={self.num_humans!r}: the paper scenario has exactly 1 human; "
                "use circle_crossing or square_crossing for more"
            )
        if self.robot_kinematics not in KINEMATICS:
            raise ValueError(
                f"robot_kinematics {self.robot_kinematics!r} is unknown; "
                f"accepted: {', '.join(KINEMATICS)}"
            )
        for name in ("robot_radius", "human_radius", "circle_radius", "square_width"):
            _positive(name, getattr(self, name), "m", MAX_LENGTH)
        for name in ("robot_v_pref", "human_v_pref"):
            _positive(name, getattr(self, name), "m/s", MAX_SPEED)
        noise = _number("start_noise", self.start_noise, "m", ">= 0")
        if not 0 <= noise <= MAX_LENGTH:
            raise ValueError(
                f"start_noise={self.start_noise!r} must be >= 0 and <= {MAX_LENGTH:g} (m)"
            )

    @cached_property
    def layout(self) -> Scenario:
        """The scenario object of ``scenario``, built from ``circle_radius``, ``start_noise``
        and ``square_width`` (computed once; not a field, so not in ``fields()`` or ``asdict``)."""
        settings = {name: getattr(self, name) for name in SCENARIO_SETTINGS}
        return SCENARIO_BUILDERS[self.scenario](settings)

    def __getstate__(self) -> dict[str, Any]:
        """The fields only: a pickle (or copy) holds no cached :attr:`layout`."""
        state = dict(self.__dict__)
        state.pop("layout", None)
        return state

    @property
    def max_steps(self) -> int:
        """Steps before truncation: ``time_limit / time_step`` (100 by default)."""
        return round(self.time_limit / self.time_step)

    @property
    def num_agents(self) -> int:
        """Robot plus humans."""
        return 1 + self.num_humans

    @property
    def agent_names(self) -> tuple[str, ...]:
        """``robot_0`` then ``human_0`` .. ``human_{n-1}``: the order of every per-agent array."""
        return (ROBOT, *(human_name(i) for i in range(self.num_humans)))

    @property
    def max_v_pref(self) -> float:
        """The largest speed any agent can have (m/s)."""
        return max(self.robot_v_pref, self.human_v_pref)

    @property
    def position_bound(self) -> float:
        """A bound on every coordinate an agent can reach in an episode (m).

        Scenario extent plus the farthest an agent can travel in ``time_limit``, plus 1 m.
        """
        return self.layout.extent() + self.max_v_pref * self.time_limit + 1.0

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the fields, for building a config from keyword arguments."""
        return tuple(f.name for f in fields(cls))
