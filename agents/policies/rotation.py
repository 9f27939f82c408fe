"""CADRL's input, numpy only: the rotated joint state, and the robot's candidate actions.

The agent-centric *rotated* state of Chen et al. 2017, as CrowdNav computes it, batched
(:func:`rotate`, :func:`rotated_state` on preallocated :class:`RotatedWork` arrays), the
pairwise joint states of an observation (:func:`joint_states`) and the 81-action set
(:func:`action_velocities`). :mod:`crowdnav_pz.agents.policies.cadrl` (torch) scores them; these
parts need no torch, so that the command line can read the constants without importing it.
"""

from __future__ import annotations

import math

import numpy as np

from crowdnav_pz.geometry import as_complex
from crowdnav_pz.observation import (
    GOAL,
    POSITION,
    RADIUS,
    SELF_SIZE,
    THETA,
    V_PREF,
    VELOCITY,
    split_observation,
)

JOINT_SIZE = 14
"""Length of a pairwise joint state (robot full state + one human's observable state)."""
ROTATED_SIZE = 13
"""Length of the rotated joint state the network reads."""
HUMAN_MODELS: tuple[str, ...] = ("constant_velocity", "orca")
"""How the lookahead predicts the humans' next step."""


# ---------------------------------------------------------------------------- state


def joint_states(observation: np.ndarray) -> np.ndarray:
    """Pairwise joint states of an observation: own full state with each other agent's.

    Args:
        observation: one agent's observation ``(..., 9 + 5 H)``.

    Returns:
        ``(..., H, 14)``: row ``h`` is ``own state + other agent h``.
    """
    own, others = split_observation(observation)
    own = np.broadcast_to(own[..., None, :], (*others.shape[:-1], SELF_SIZE))
    return np.concatenate([own, others], axis=-1)


def rotate(joint: np.ndarray, *, unicycle: bool = False) -> np.ndarray:
    """Rotated joint states, CrowdNav's ``CADRL.rotate``, batched over leading axes.

    Args:
        joint: ``(..., 14)`` joint states (see :data:`JOINT_SIZE`).
        unicycle: keep theta relative to the goal direction (else 0, as CrowdNav).

    Returns:
        ``(..., 13)`` float32 ``[dg, v_pref, theta, radius, vx, vy, px1, py1, vx1, vy1,
        radius1, da, radius_sum]``; lengths in m, speeds in m/s, theta in rad.
    """
    joint = np.asarray(joint, dtype=np.float64)
    position = as_complex(joint[..., POSITION])
    other = joint[..., SELF_SIZE:]
    return rotated_state(
        position=position,
        velocity=as_complex(joint[..., VELOCITY]),
        radius=joint[..., RADIUS],
        to_goal=as_complex(joint[..., GOAL]) - position,
        v_pref=joint[..., V_PREF],
        theta=joint[..., THETA],
        other_position=as_complex(other[..., POSITION]),
        other_velocity=as_complex(other[..., VELOCITY]),
        other_radius=other[..., RADIUS],
        unicycle=unicycle,
    )


def rotated_state(
    *,
    position: np.ndarray,
    velocity: np.ndarray,
    radius: np.ndarray | float,
    to_goal: np.ndarray,
    v_pref: np.ndarray | float,
    theta: np.ndarray | float,
    other_position: np.ndarray,
    other_velocity: np.ndarray,
    other_radius: np.ndarray | float,
    unicycle: bool,
    goal_distance: np.ndarray | None = None,
    work: RotatedWork | None = None,
) -> np.ndarray:
    """The rotated joint state from its parts, broadcast together; planar values complex.

    The frame is turned by ``u = conj(g - p) / |g - p|`` (multiplying by ``u`` rotates the
    direction to the goal onto +x), so every rotated vector is one complex product. A state
    exactly on its goal gets ``u = 0`` (such a state ends the episode; its value is never used).

    Args:
        position: the agent's position ``p`` (m).
        velocity: its velocity (m/s).
        radius: its radius (m).
        to_goal: ``g - p``, its goal relative to it (m).
        v_pref: its preferred speed (m/s).
        theta: its heading (rad), read for a unicycle only.
        other_position: the other agent's position (m).
        other_velocity: its velocity (m/s).
        other_radius: its radius (m).
        unicycle: keep theta relative to the goal direction (else 0).
        goal_distance: ``|g - p|`` (m) when known (e.g. from the goal test of
            :func:`~crowdnav_pz.transition.step_outcome`); computed when ``None``.
        work: optional :class:`RotatedWork` for this batch; the result is then its
            :attr:`RotatedWork.out`, overwritten by the next call with it. The same bits
            either way.

    Returns:
        float32 ``S + (13,)``, ``S`` the broadcast shape of the planar arguments (the others
        must broadcast to it).
    """
    if work is None:
        planar = (position, velocity, to_goal, other_position, other_velocity)
        work = RotatedWork(
            np.broadcast_shapes(*(np.shape(value) for value in planar)), np.shape(to_goal)
        )
    dg = np.abs(to_goal, out=work.goal_distance) if goal_distance is None else goal_distance
    floor = _DISTANCE_FLOOR if dg.dtype is _FLOAT else 1e-12
    unit = np.divide(
        np.conj(to_goal, out=work.unit),
        np.maximum(dg, floor, out=work.distance_floor),
        out=work.unit,
    )
    relative = np.subtract(other_position, position, out=work.relative)
    staging = work.staging
    staging[..., 0] = dg
    if unicycle:
        staging[..., 2] = theta - np.angle(to_goal)
    np.multiply(velocity, unit, out=work.own_velocity)
    np.multiply(relative, unit, out=work.other_relative)
    np.multiply(other_velocity, unit, out=work.other_velocity)
    np.abs(relative, out=staging[..., 11])
    constants = (unicycle, _exact(v_pref), _exact(radius), _exact(other_radius))
    if work.constants != constants:
        staging[..., 1] = v_pref
        if not unicycle:
            staging[..., 2] = 0.0
        staging[..., 3] = radius
        staging[..., 10] = other_radius
        staging[..., 12] = radius + other_radius
        work.constants = constants
    np.copyto(work.out, staging)
    return work.out


def _exact(value: np.ndarray | float) -> object:
    """A key equal for two values only when they hold the same float64 bits (0.0 vs -0.0)."""
    if type(value) is float:
        return value if value else value.hex()  # 0.0 == -0.0, but not their hex
    if type(value) is np.ndarray and value.dtype is _FLOAT:
        return (value.shape, value.tobytes())
    value = np.asarray(value, dtype=np.float64)
    return (value.shape, value.tobytes())


_FLOAT = np.dtype(np.float64)
_DISTANCE_FLOOR = np.array(1e-12)
"""The floor of ``|g - p|`` (m) as a read-only 0-d array, the operand for float64 distances
(the Python number's values and dtype there, without its conversion on every call)."""
_DISTANCE_FLOOR.flags.writeable = False
_min = np.minimum.reduce


class RotatedWork:
    """Preallocated arrays for :func:`rotated_state` on a batch of shape ``S``.

    Args:
        shape: ``S``, the broadcast shape of the planar arguments, e.g. ``(81, H)``.
        frame_shape: the shape of ``to_goal`` (where the frame is computed), e.g. ``(81, 1)``;
            ``S`` by default.
    """

    def __init__(self, shape: tuple[int, ...], frame_shape: tuple[int, ...] | None = None) -> None:
        self.shape = tuple(shape)
        self.frame_shape = self.shape if frame_shape is None else tuple(frame_shape)
        frame = self.frame_shape
        self.goal_distance = np.empty(frame)
        self.unit = np.empty(frame, dtype=np.complex128)
        self.distance_floor = np.empty(frame)
        self.relative = np.empty(self.shape, dtype=np.complex128)
        self.staging = np.zeros((*self.shape, ROTATED_SIZE))
        """The rotated states in float64, cast once into :attr:`out`."""
        self.own_velocity = self.staging[..., 4:6].view(np.complex128)[..., 0]
        self.other_relative = self.staging[..., 6:8].view(np.complex128)[..., 0]
        self.other_velocity = self.staging[..., 8:10].view(np.complex128)[..., 0]
        self.out = np.empty((*self.shape, ROTATED_SIZE), dtype=np.float32)
        """The result, float32 ``S + (13,)``."""
        self.constants: tuple[object, ...] | None = None
        """``(unicycle, v_pref, radius, other radius)`` of the constant columns written."""

    def __deepcopy__(self, memo: dict[int, object]) -> RotatedWork:
        # the complex views must alias the copy's own staging array
        return RotatedWork(self.shape, self.frame_shape)

    def __reduce__(self) -> tuple[type, tuple[tuple[int, ...], tuple[int, ...]]]:
        return (RotatedWork, (self.shape, self.frame_shape))


# ---------------------------------------------------------------------------- actions


def action_speeds(v_pref: float, count: int = 5) -> np.ndarray:
    """CADRL's exponentially spaced speeds ``(e^((i+1)/count) - 1) / (e - 1) * v_pref`` (m/s)."""
    return (np.exp((np.arange(count) + 1) / count) - 1.0) / (math.e - 1.0) * v_pref


def action_headings(constrained: bool, headings: int = 16) -> np.ndarray:
    """Heading offsets (rad): the full circle, or within +-pi/6 of the current heading."""
    if constrained:
        return np.linspace(-math.pi / 6, math.pi / 6, headings)
    return np.linspace(0.0, 2.0 * math.pi, headings, endpoint=False)


def action_velocities(
    v_pref: float, *, constrained: bool = False, heading: float = 0.0
) -> np.ndarray:
    """The 81 candidate velocities ``(81, 2)`` (m/s): stop, then 5 speeds x 16 headings.

    Unconstrained headings are absolute (``heading`` is ignored); constrained ones are
    offsets from ``heading`` (rad), the paper's variant.
    """
    angles = action_headings(constrained) + (heading if constrained else 0.0)
    ring = action_speeds(v_pref)[:, None, None] * np.stack([np.cos(angles), np.sin(angles)], -1)
    return np.concatenate([np.zeros((1, 2)), ring.reshape(-1, 2)])


# ---------------------------------------------------------------------------- network
