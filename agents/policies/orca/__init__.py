"""ORCA, the humans' collision-avoidance policy, as exact batched numpy (and a C loop).

ORCA (Optimal Reciprocal Collision Avoidance; van den Berg, Guy, Lin and Manocha,
"Reciprocal n-body collision avoidance", 2011) lets every agent pick, each step, the velocity
closest to its preferred velocity inside the intersection of one half-plane per neighbour
(the "ORCA line": the agent takes half of the responsibility for leaving the velocity
obstacle that the neighbour induces over a time horizon) and the disc of admissible speeds.
That 2-D linear program is solved incrementally; when the half-planes have no common point
inside the disc (dense crowds), a 3-D program instead minimises the largest violation.

What is reproduced
------------------
RVO2's ``Agent::computeNewVelocity`` (RVO2-Library 2.x, the C++ code behind CrowdNav's
``rvo2`` and behind ``pyrvo``) for agent neighbours, branch for branch:

* neighbours: the other agents whose squared centre distance is ``< neighbor_dist**2``
  (strict, as ``Agent::insertAgentNeighbor``), at most ``max_neighbors`` of them, nearest
  first; exactly equal distances keep the input order, and at the ``max_neighbors`` cut-off
  the earlier one wins (RVO2's strict ``<``). RVO2 keeps its kd-tree traversal order
  instead, which is the insertion order while at most 10 agents are simulated (one kd-tree
  leaf); with 11 or more agents *and* bit-identical float32 distances the line order, or the
  neighbours kept at the cut-off, can differ from RVO2;
* one ORCA line per neighbour: cut-off circle or left/right leg when apart (``det > 0``
  picks the left leg, so an exactly head-on pair takes the right leg, as RVO2) and, when
  they already overlap, the cut-off circle of time ``time_step``
  (``w = v_rel - p_rel / time_step``);
* ``linearProgram2`` (the point closest to the preferred velocity within the ``max_speed``
  disc) and, when it fails on a line, ``linearProgram3`` from that line on, with RVO2's
  ``RVO_EPSILON = 1e-5`` for (almost) parallel lines.

Arithmetic: by default every quantity is float32 and is computed with the same operations in
the same order as RVO2 (a reciprocal then a product where RVO2 divides a vector, and so on),
so for the same preferred velocity the velocities equal RVO2's bit for bit (the test-suite
checks thousands of random states against ``pyrvo``). That matters: ``linearProgram3``
divides by determinants as small as ``RVO_EPSILON``, so the same algorithm in float64
(``dtype=np.float64``) can differ from RVO2 by ~1e-3 m/s in dense crowds. One deliberate
difference: an overlapping neighbour whose ``w`` has zero float length (same position and
velocity as the agent, or differences so small that ``|w|**2`` underflows) makes RVO2 divide
by zero, giving a NaN line that its solver skips or, after an underflow, a NaN velocity;
here that line is inactive, which the solver skips.

Obstacles are not implemented yet. The solver already takes a line set whose first
``num_obstacle_lines`` lines are obstacle lines (hard constraints that ``linearProgram3``
keeps), so static obstacles only need a line builder.

Parameters (fields of :class:`ORCAPolicy`, CrowdNav's values)

=================== ======== ====================================================
field               default  meaning
=================== ======== ====================================================
neighbor_dist       10 m     only agents closer than this are neighbours
max_neighbors       10       at most this many nearest neighbours give a line
time_horizon        5 s      horizon of the agent-agent velocity obstacles
time_horizon_obst   5 s      horizon for obstacles (kept for obstacle lines; unused)
safety_space        0 m      added to every radius (own and neighbours')
time_step           0.25 s   the env's dt; an overlap is resolved within one step
tie_break_angle     1e-6 rad rotation of the preferred velocity (see below)
=================== ======== ====================================================

Observation read by :meth:`ORCAPolicy.act` (one agent, the layout of
:mod:`crowdnav_pz.observation`, float32; m, m/s, rad): the own state
``[px, py, vx, vy, r, gx, gy, v_pref, theta]`` then ``[px, py, vx, vy, r]`` per other
agent, so length ``9 + 5 k``. The radius used is ``r + RADIUS_MARGIN + safety_space``
(``RADIUS_MARGIN`` = 0.01 m) for the agent and for every neighbour (as CrowdNav fills its
RVO2 simulator), the maximum speed is the agent's own ``v_pref``, and the preferred velocity
points at the goal with speed ``min(v_pref, distance_to_goal / 1 s)`` (CrowdNav's rule: it
slows down in the last metre), zero at the goal. ``theta`` is ignored: the output is a
holonomic velocity ``(vx, vy)``.

Tie-breaking: an exactly symmetric head-on meeting is a fixed point of ORCA (RVO2 stalls the
two agents nose to nose). The policy breaks the mirror symmetry deterministically by rotating
the preferred velocity counter-clockwise by the fixed angle ``tie_break_angle`` (1e-6 rad, a
change of at most 1e-6 m/s, far below float32 noise in the oracle tests). A fixed rotation is
enough, so no random generator is involved and the policy is a pure function of its
observation. It does not unjam genuine gridlocks: a perfectly symmetric ring of 10 agents
swapping sides gridlocks in RVO2 too (random start jitter, as in ``circle_crossing``, avoids
it).

Usage
-----
::

    from crowdnav_pz.agents.policies.orca import ORCAPolicy

    policy = ORCAPolicy()  # CrowdNav's parameters
    velocity = policy.act(observation)  # (2,) float32 (vx, vy), m/s
    velocities = policy.act_batch(observations)  # (B, 2) for a (B, 9 + 5k) array

:func:`orca_velocities` is the same computation on explicit arrays (positions, velocities,
radii, preferred velocities), without the observation layout or CrowdNav's radius margin.

Speed: :meth:`ORCAPolicy.act` and :meth:`ORCAPolicy.act_batch` run a compiled loop over the
decisions (``_compiled.c``, built at install when a C compiler is present, see
``policy.COMPILED``) on float32 C-contiguous observations: the numpy kernels' float operations
in the same order and precision, so the same bits (the tests compare them over every branch),
about 1.5-2.5 us per decision with one neighbour (a fifth of one RVO2 call through pyrvo).
Every other input, :meth:`ORCAPolicy.solve` and the functions below run the numpy kernels.

Modules
-------
* :mod:`crowdnav_pz.agents.policies.orca.policy`: :class:`ORCAPolicy`, its observation parsing and
  checks, :data:`RADIUS_MARGIN` and the ``linearProgram3`` speed cap
  (:data:`LP3_SPEED_TOLERANCE`), the choice of the compiled loop;
* ``crowdnav_pz.agents.policies.orca._compiled`` (``_compiled.c``): the decision loop in C;
* :mod:`crowdnav_pz.agents.policies.orca.api`: the checked public functions, one per step of the
  computation (:func:`select_neighbors`, :func:`agent_orca_lines`, :func:`linear_program1`,
  :func:`linear_program2`, :func:`linear_program3`, :func:`solve_orca_program`,
  :func:`preferred_velocity`, :func:`orca_velocities`) and their :class:`OrcaLines` and
  ``OrcaSolution``;
* :mod:`crowdnav_pz.agents.policies.orca.solver`: the batched kernels they call, which check
  nothing, their caches and constants (``RVO_EPSILON``), and how the work is vectorised.
"""

from crowdnav_pz.agents.policies.orca.api import (
    OrcaLines,
    agent_orca_lines,
    linear_program1,
    linear_program2,
    linear_program3,
    orca_velocities,
    preferred_velocity,
    select_neighbors,
    solve_orca_program,
)
from crowdnav_pz.agents.policies.orca.policy import LP3_SPEED_TOLERANCE, RADIUS_MARGIN, ORCAPolicy

__all__ = [
    "LP3_SPEED_TOLERANCE",
    "RADIUS_MARGIN",
    "ORCAPolicy",
    "OrcaLines",
    "agent_orca_lines",
    "linear_program1",
    "linear_program2",
    "linear_program3",
    "orca_velocities",
    "preferred_velocity",
    "select_neighbors",
    "solve_orca_program",
]
