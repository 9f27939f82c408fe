"""What the hypothesis hardening tests of the env, the agents and the shaping share: drawn
actions tagged with whether they must be accepted, and a step of every live agent towards its
goal (importable as ``hardening_support``: ``tests/`` is on the path through its
``conftest.py``)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from crowdnav_pz.crowdnav_v0 import CrowdNavEnv


def head_to_goal(env: CrowdNavEnv) -> dict[str, np.ndarray]:
    """Every live agent's action towards its goal at ``v_pref`` (the robot's unicycle form
    keeps its heading, which faces the goal after ``reset``)."""
    state = env.world_state
    actions = {}
    for name in env.agents:
        i = env.possible_agents.index(name)
        px, py, _, _, _, gx, gy, v_pref, _ = state[i]
        if i == 0 and env.config.robot_kinematics == "unicycle":
            actions[name] = np.array([v_pref, 0.0])
            continue
        to_goal = np.array([gx - px, gy - py])
        distance = float(np.hypot(*to_goal))
        actions[name] = to_goal / distance * v_pref if distance > 0 else np.zeros(2)
    return actions


VALID, INVALID, EITHER = "valid", "invalid", "either"
"""Tags of a drawn action: must be accepted, must be refused, or may be either."""

finite = st.floats(-1e6, 1e6, allow_nan=False)
huge = st.sampled_from([1e30, -1e30, 1e300, -1e300, 2e6])
component = st.one_of(finite, finite, huge)
nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def action_value(draw: st.DrawFn, valid_only: bool = False) -> tuple[object, str]:
    """One agent's action and its tag (:data:`VALID`, :data:`INVALID`, :data:`EITHER`)."""
    kinds = ["valid"] if valid_only else ["valid", "nonfinite", "shape", "type", "odd"]
    kind = draw(st.sampled_from(kinds))
    form = draw(st.sampled_from(["tuple", "list", "float64", "float32", "int"]))
    if kind == "valid":
        x, y = draw(component), draw(component)
        if form == "float32":
            value = np.array([x, y], dtype=np.float32)
            finite32 = bool(np.isfinite(value).all())
            return value, VALID if finite32 else INVALID  # 1e300 is inf in float32
        if form == "int":
            return np.array([int(max(-1e15, min(1e15, x))), int(y % 1e6)]), VALID
        return _shaped(form, [x, y]), VALID
    if kind == "nonfinite":
        values = [draw(component), draw(component)]
        values[draw(st.integers(0, 1))] = draw(nonfinite)
        return _shaped("float64" if form in ("float32", "int") else form, values), INVALID
    if kind == "shape":
        return draw(
            st.sampled_from(
                [
                    np.zeros(3),
                    np.zeros((2, 2)),
                    np.zeros((1, 2)),
                    np.zeros(1),
                    np.zeros(0),
                    1.0,
                    np.float64(0.5),
                    (),
                    [],
                    [[0.0, 0.0]],
                    (0.0, 0.0, 0.0),
                    [1.0, [2.0]],
                    None,
                ]
            )
        ), INVALID
    if kind == "type":
        return draw(
            st.sampled_from(["fast", b"ab", {"vx": 1.0}, object(), {1.0, 2.0}, iter([1.0, 2.0])])
        ), INVALID
    # FOUND (fixed: refused now): complex numbers (imaginary part dropped with a warning),
    # numeric strings, bools and object arrays were converted to float silently
    if draw(st.booleans()):
        return np.array([0.5, -0.25], dtype=np.float16), VALID
    return draw(
        st.sampled_from(
            [
                np.array([1.0 + 1.0j, 0.0]),
                np.array([1.0 + 0.0j, 0.0]),
                ("1", "2"),
                (True, False),
                np.array([True, True]),
                np.array([1, 2], dtype=object),
            ]
        )
    ), INVALID


def _shaped(form: str, values: list[float]) -> object:
    if form == "tuple":
        return tuple(values)
    if form == "list":
        return list(values)
    return np.array(values, dtype=np.float64)
