"""Time the numpy ORCA (``crowdnav_pz.agents.policies.orca``) against RVO2 (pyrvo), per decision.

Run with ``python -m crowdnav_pz.benchmarks.bench_orca`` (pyrvo is the test oracle: ``pip install
--no-deps pyrvo==0.4.3``). RVO2 is timed the way CrowdNav's ``ORCA.predict`` uses it: per
decision, build a simulator holding the deciding agent and every other agent, set the
preferred velocities, ``doStep`` (which computes every simulated agent's velocity, as
CrowdNav's simulator does), read the deciding agent's velocity. For the crowd of 64 the table
also shows RVO2's best case, one shared simulator stepping all 64 agents at once.

``ORCAPolicy`` runs its compiled decision loop when it is built (``policy.COMPILED``); one row
times the numpy kernels on the same decisions for reference. The last figures are the paper's
world as a user steps it: one parallel ``step()`` plus the human's ``act()``, read in RVO2
decisions timed in the same run (a fresh simulator per decision, as above, and the cheaper
persistent simulator whose agents are moved each decision); the target is at most 9 fresh
decisions, the cost of a step with its RVO2 human in the authors' CrowdNav.

States are CrowdNav-like and seeded: radius 0.3 m, v_pref 1 m/s, speeds up to 1 m/s, agents
uniform in a square (6 m for the 11-agent groups, 16 m for the crowd of 64), single
neighbours 0.7-5 m away. Each row prints microseconds per decision (best of several
repeats), the ratio ours / RVO2, the largest velocity difference between the two (RVO2 is
given the policy's own preferred velocities, tie-break rotation included, so 0 means
bit-identical) and the share of decisions that needed linearProgram3.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pyrvo

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy, preferred_velocity
from crowdnav_pz.agents.policies.orca import policy as orca_policy
from crowdnav_pz.observation import (
    GOAL,
    OTHER_SIZE,
    POSITION,
    PX,
    PY,
    RADIUS,
    SELF_SIZE,
    V_PREF,
    VX,
    VY,
)

OWN, OTHER = SELF_SIZE, OTHER_SIZE
POLICY = ORCAPolicy()
PARAMS = (POLICY.neighbor_dist, POLICY.max_neighbors, POLICY.time_horizon, 5.0)


def crowd_observations(rng: np.random.Generator, agents: int, side: float) -> np.ndarray:
    """Observations of all ``agents`` agents of one random crowd, (agents, 9 + 5 (agents-1))."""
    position = rng.uniform(-side / 2, side / 2, (agents, 2))
    heading = rng.uniform(0, 2 * np.pi, agents)
    velocity = rng.uniform(0, 1, (agents, 1)) * np.stack((np.cos(heading), np.sin(heading)), 1)
    goal = rng.uniform(-side / 2, side / 2, (agents, 2))
    state = np.concatenate((position, velocity, np.full((agents, 1), 0.3)), axis=1)
    rows = []
    for agent in range(agents):
        own = np.r_[state[agent], goal[agent], 1.0, heading[agent]]
        rows.append(np.r_[own, np.delete(state, agent, axis=0).ravel()])
    return np.array(rows, dtype=np.float32)


def pair_observations(rng: np.random.Generator, count: int) -> np.ndarray:
    """``count`` two-agent observations with the other agent 0.7-5 m away."""
    rows = []
    for _ in range(count):
        row = crowd_observations(rng, 2, 8.0)[0]
        angle, distance = rng.uniform(0, 2 * np.pi), rng.uniform(0.7, 5.0)
        row[OWN : OWN + 2] = row[POSITION] + distance * np.array([np.cos(angle), np.sin(angle)])
        rows.append(row)
    return np.array(rows, dtype=np.float32)


def pyrvo_decision(observation: np.ndarray, pref: tuple[float, float]) -> tuple[float, float]:
    """One decision as CrowdNav's ORCA.predict: fresh simulator, everyone in it, one step."""
    own = observation[:OWN].tolist()
    sim = pyrvo.RVOSimulator(POLICY.time_step, *PARAMS, 0.3, 1.0)
    sim.add_agent((own[PX], own[PY]), *PARAMS, own[RADIUS] + 0.01, own[V_PREF], (own[VX], own[VY]))
    others = observation[OWN:].reshape(-1, OTHER).tolist()
    for px, py, vx, vy, radius in others:
        sim.add_agent((px, py), *PARAMS, radius + 0.01, 1.0, (vx, vy))
    sim.set_agent_pref_velocity(0, pref)
    for index in range(len(others)):
        sim.set_agent_pref_velocity(index + 1, (0.0, 0.0))
    sim.do_step()
    velocity = sim.get_agent_velocity(0)
    return velocity.x, velocity.y


def pyrvo_shared_crowd(observations: np.ndarray, prefs: list[tuple[float, float]]) -> np.ndarray:
    """RVO2's best case for a crowd: one simulator with every agent, one step for all."""
    sim = pyrvo.RVOSimulator(POLICY.time_step, *PARAMS, 0.3, 1.0)
    for row, pref in zip(observations.tolist(), prefs, strict=True):
        sim.add_agent(
            (row[PX], row[PY]), *PARAMS, row[RADIUS] + 0.01, row[V_PREF], (row[VX], row[VY])
        )
        sim.set_agent_pref_velocity(sim.get_num_agents() - 1, pref)
    sim.do_step()
    return np.array([sim.get_agent_velocity(i).to_tuple() for i in range(len(observations))])


def preferred_velocities(observations: np.ndarray) -> list[tuple[float, float]]:
    """The policy's own preferred velocity (tie-break rotation included) of each observation,
    computed as the policy does: what RVO2 is given, so that both solve the same problem."""
    obs64 = observations.astype(np.float64)
    prefs = preferred_velocity(obs64[:, POSITION].T, obs64[:, GOAL].T, obs64[:, V_PREF], 1e-6).T
    return [tuple(pref) for pref in prefs.tolist()]


def pyrvo_persistent() -> Callable[[np.ndarray, tuple[float, float]], tuple[float, float]]:
    """One decision in a kept two-agent simulator (CrowdNav's ``ORCA.predict`` while the agent
    count stays the same): move both agents, set the preferred velocities, ``doStep``, read."""
    sim = pyrvo.RVOSimulator(POLICY.time_step, *PARAMS, 0.3, 1.0)
    for _ in range(2):
        sim.add_agent((0.0, 0.0), *PARAMS, 0.31, 1.0, (0.0, 0.0))

    def decide(observation: np.ndarray, pref: tuple[float, float]) -> tuple[float, float]:
        own, other = observation[:OWN].tolist(), observation[OWN : OWN + OTHER].tolist()
        sim.set_agent_position(0, (own[PX], own[PY]))
        sim.set_agent_velocity(0, (own[VX], own[VY]))
        sim.set_agent_position(1, (other[PX], other[PY]))
        sim.set_agent_velocity(1, (other[VX], other[VY]))
        sim.set_agent_pref_velocity(0, pref)
        sim.set_agent_pref_velocity(1, (0.0, 0.0))
        sim.do_step()
        velocity = sim.get_agent_velocity(0)
        return velocity.x, velocity.y

    return decide


def paper_step_cycle(episodes: int, steps: int = 20) -> Callable[[int], float]:
    """A timer of one parallel ``step()`` of the paper's world plus its ORCA human's ``act()``
    (the robot stands still; ``steps`` steps per episode, before the human can reach its
    goal; resets not timed): ``timer(repeat)`` plays ``episodes`` episodes (seeds follow
    ``repeat``) and returns the seconds per step."""
    env = parallel_env()
    still = np.zeros(2, dtype=np.float32)

    def timer(repeat: int) -> float:
        total = 0.0
        for episode in range(episodes):
            observations, _ = env.reset(seed=repeat * episodes + episode)
            start = time.perf_counter()
            for _ in range(steps):
                human = POLICY.act(observations["human_0"])
                observations = env.step({"robot_0": still, "human_0": human})[0]
            total += time.perf_counter() - start
        return total / (episodes * steps)

    return timer


def best_time(function: Callable[[], object], repeats: int, number: int) -> float:
    """Best wall time of one call, in seconds, over ``repeats`` runs of ``number`` calls."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            function()
        best = min(best, (time.perf_counter() - start) / number)
    return best


@dataclass(frozen=True)
class Row:
    """One line of the table."""

    case: str
    ours_form: str
    ours_us: float
    rvo2_us: float
    max_difference: float
    lp3_share: float


def measure(
    case: str, observations: np.ndarray, batch: int | None, number: int, repeats: int = 7
) -> Row:
    """Time ``observations`` both ways; per-decision microseconds.

    ``batch`` None calls ``act`` once per row; otherwise ``act_batch`` runs on consecutive
    chunks of ``batch`` rows (``len(observations)`` for one call on everything).
    """
    prefs = preferred_velocities(observations)
    decisions = len(observations)

    chunks = (
        []
        if not batch
        else [observations[start : start + batch] for start in range(0, decisions, batch)]
    )

    def ours_batched() -> np.ndarray:
        return np.concatenate([POLICY.act_batch(chunk) for chunk in chunks])

    def ours_single() -> np.ndarray:
        return np.array([POLICY.act(row) for row in observations])

    def ours_numpy() -> np.ndarray:
        return np.array([POLICY._act_batch_numpy(row[None])[0] for row in observations])

    def rvo2() -> np.ndarray:
        pairs = zip(observations, prefs, strict=True)
        return np.array([pyrvo_decision(row, pref) for row, pref in pairs])

    ours = {None: ours_single, 0: ours_numpy}.get(batch, ours_batched)
    difference = float(np.abs(ours() - rvo2()).max())
    ours_s = best_time(ours, repeats, number) / decisions
    rvo2_s = best_time(rvo2, repeats, number) / decisions
    form = {None: "act() per decision", 0: "numpy kernels, 1 by 1"}.get(
        batch, f"act_batch(B={batch})"
    )
    share = float(POLICY.solve(observations).used_lp3.mean())
    return Row(case, form, ours_s * 1e6, rvo2_s * 1e6, difference, share)


def figures(quick: bool = True, scale: float | None = None, repeats: int | None = None) -> list:
    """:func:`main`'s rows as :class:`crowdnav_pz.benchmarks.suite.Figure`, RVO2 (pyrvo) as the
    anchor.

    Quick: half the calls per timed loop (``scale``) and 5 timed loops (``repeats``).
    """
    from crowdnav_pz.benchmarks.suite import Figure

    scale = scale or (0.5 if quick else 1.0)
    repeats = repeats or (5 if quick else 7)

    def calls(number: int) -> int:
        return max(1, round(number * scale))

    rng = np.random.default_rng(0)
    pairs = pair_observations(rng, 64)
    groups = np.concatenate([crowd_observations(rng, 11, 6.0)[:1] for _ in range(64)])
    crowd = crowd_observations(rng, 64, 16.0)
    cadrl = np.repeat(pairs[:1], 81, axis=0)
    cadrl[:, 2:4] = rng.uniform(-1, 1, (81, 2))
    cases = [
        ("1 decision, 1 neighbour", pairs[:8], None, 50),
        ("1 decision, 1 neighbour", pairs[:8], 0, 50),
        ("1 decision, 1 neighbour", pairs[:8], 1, 50),
        ("2 decisions, 1 neighbour each", pairs[:8], 2, 50),
        ("4 decisions, 1 neighbour each", pairs[:8], 4, 50),
        ("1 decision, 10 neighbours", groups[:8], None, 30),
        ("1 decision, 10 neighbours", groups[:8], 1, 30),
        ("4 decisions, 10 neighbours each", groups[:8], 4, 30),
        ("64 decisions, 1 neighbour each", pairs, 64, 40),
        ("81 decisions, 1 neighbour (CADRL)", cadrl, 81, 40),
        ("64 decisions, 10 neighbours each", groups, 64, 10),
        ("crowd of 64, 63 neighbours each", crowd, 64, 3),
    ]
    rows = [
        measure(case, observations, batch, calls(number), repeats)
        for case, observations, batch, number in cases
    ]
    result = [
        Figure(f"{row.case}, {row.ours_form}", row.ours_us, "us", row.rvo2_us, "pyrvo")
        for row in rows
    ]
    prefs = preferred_velocities(crowd)
    shared = best_time(lambda: pyrvo_shared_crowd(crowd, prefs), repeats, calls(20))
    result.append(
        Figure(
            f"crowd of 64, {rows[-1].ours_form}, vs RVO2 one shared sim",
            rows[-1].ours_us,
            "us",
            shared / len(crowd) * 1e6,
            "pyrvo shared sim",
        )
    )
    result.extend(paper_step_figures(pairs[:8], repeats, calls))
    return result


def paper_step_figures(pairs: np.ndarray, repeats: int, calls: Callable[[int], int]) -> list:
    """The paper's step plus its human's ``act()`` against one RVO2 decision, a fresh
    simulator's and a persistent one's, on the decisions ``pairs``; the three are timed in
    turn within each repeat (so that a change of the machine's speed meets all three), best
    of ``repeats``."""
    from crowdnav_pz.benchmarks.suite import Figure

    decide = pyrvo_persistent()
    prefs = preferred_velocities(pairs)
    step = paper_step_cycle(calls(40))
    best = np.full(3, np.inf)
    for repeat in range(repeats):
        fresh = best_time(
            lambda: [pyrvo_decision(row, pref) for row, pref in zip(pairs, prefs, strict=True)],
            1,
            calls(50),
        )
        persistent = best_time(
            lambda: [decide(row, pref) for row, pref in zip(pairs, prefs, strict=True)],
            1,
            calls(50),
        )
        times = (step(repeat), fresh / len(pairs), persistent / len(pairs))
        best = np.minimum(best, times)
    step_us, fresh_us, persistent_us = (best * 1e6).tolist()
    name = "paper world: parallel step + the human's act()"
    return [
        Figure(name, step_us, "us", fresh_us, "pyrvo decision", target="<= 9 x anchor"),
        Figure(name, step_us, "us", persistent_us, "pyrvo decision, persistent sim"),
    ]


def main() -> None:
    """Measure every case and print the table."""
    rng = np.random.default_rng(0)
    pairs = pair_observations(rng, 64)
    groups = np.concatenate([crowd_observations(rng, 11, 6.0)[:1] for _ in range(64)])
    crowd = crowd_observations(rng, 64, 16.0)
    cadrl = np.repeat(pairs[:1], 81, axis=0)
    cadrl[:, 2:4] = rng.uniform(-1, 1, (81, 2))  # 81 hypothetical robot replies
    rows = [
        measure("1 decision, 1 neighbour", pairs[:8], batch=None, number=50),
        measure("1 decision, 1 neighbour", pairs[:8], batch=0, number=50),
        measure("1 decision, 1 neighbour", pairs[:8], batch=1, number=50),
        measure("2 decisions, 1 neighbour each", pairs[:8], batch=2, number=50),
        measure("4 decisions, 1 neighbour each", pairs[:8], batch=4, number=50),
        measure("1 decision, 10 neighbours", groups[:8], batch=None, number=30),
        measure("1 decision, 10 neighbours", groups[:8], batch=1, number=30),
        measure("4 decisions, 10 neighbours each", groups[:8], batch=4, number=30),
        measure("64 decisions, 1 neighbour each", pairs, batch=64, number=40),
        measure("81 decisions, 1 neighbour (CADRL)", cadrl, batch=81, number=40),
        measure("64 decisions, 10 neighbours each", groups, batch=64, number=10),
        measure("crowd of 64, 63 neighbours each", crowd, batch=64, number=3),
    ]
    prefs = preferred_velocities(crowd)
    shared = best_time(lambda: pyrvo_shared_crowd(crowd, prefs), 7, 20) / len(crowd) * 1e6
    shared_difference = np.abs(POLICY.act_batch(crowd) - pyrvo_shared_crowd(crowd, prefs)).max()

    header = (
        f"{'case':<36} {'ours':<22} {'ours us':>9} {'RVO2 us':>9} {'ours/RVO2':>10} "
        f"{'max |dv|':>9} {'lp3':>5}"
    )
    print("per-decision time, ORCAPolicy vs RVO2 (pyrvo 0.4.3, CrowdNav-style per decision)")
    print(header)
    print("-" * len(header))
    for row in rows:
        print(
            f"{row.case:<36} {row.ours_form:<22} {row.ours_us:9.2f} {row.rvo2_us:9.2f} "
            f"{row.ours_us / row.rvo2_us:10.2f} {row.max_difference:9.1e} {row.lp3_share:5.0%}"
        )
    crowd_row = rows[-1]
    step = paper_step_figures(pairs[:8], 7, lambda number: number)
    print(
        f"{'crowd of 64, RVO2 one shared sim':<36} {crowd_row.ours_form:<22} "
        f"{crowd_row.ours_us:9.2f} {shared:9.2f} {crowd_row.ours_us / shared:10.2f} "
        f"{shared_difference:9.1e} {crowd_row.lp3_share:5.0%}"
    )
    print(f"compiled decision loop: {'built' if orca_policy.COMPILED else 'not built'}")
    for figure in step:
        print(
            f"{figure.name}: {figure.value:.1f} us = {figure.ratio:.2f} x {figure.anchor_name} "
            f"({figure.anchor:.2f} us)"
        )


if __name__ == "__main__":
    main()
