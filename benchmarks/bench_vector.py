"""Many worlds in one step: the native vector env against one env per world, same run.

For 1 and 5 ORCA humans (the paper's world; circle_crossing), per world-step (us):

* the single ``crowdnav_pz/RobotNav-v0`` step (its humans' ``act_batch`` included): the anchor;
* Gymnasium's ``SyncVectorEnv`` of 16 single envs (``make_vec(..., vectorization_mode="sync")``);
* the native vector env (``make_vec(...)``,
  :class:`crowdnav_pz.agents.views.vector_envs.RobotNavVectorEnv`) at ``N`` = 1, 16, 256, 1024, 4096
  worlds.

The ratio column is the time per world-step over the single env's, so ``1 / ratio`` is the
throughput multiple (target at N = 1024 with 1 human: at least 50x, a ratio <= 0.02). Robot
actions are uniform in the action box; worlds reset themselves (NEXT_STEP autoreset).
Memory per world is the ``tracemalloc`` peak of building, resetting and stepping 4096 worlds,
divided by 4096.

``python -m crowdnav_pz.benchmarks.bench_vector`` prints the table.
"""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Callable

import gymnasium
import numpy as np

import crowdnav_pz
from crowdnav_pz import ROBOT_NAV_ID

WORLDS = {1: {}, 5: {"scenario": "circle_crossing", "num_humans": 5}}
"""Humans -> the world's keywords."""
SIZES = (1, 16, 256, 1024, 4096)


def _per_call_us(call: Callable[[int], object], seconds: float, repeat: int) -> float:
    """Best over ``repeat`` loops of at least ``seconds`` of the time per call (us)."""
    for k in range(3):
        call(k)
    best = np.inf
    for _ in range(repeat):
        count, start = 0, time.perf_counter()
        while True:
            call(count)
            count += 1
            elapsed = time.perf_counter() - start
            if elapsed >= seconds:
                break
        best = min(best, elapsed / count)
    return best * 1e6


def single_step_us(humans: int, seconds: float, repeat: int) -> float:
    """One ``RobotNav-v0`` step (us), resetting at each episode's end."""
    env = gymnasium.make(ROBOT_NAV_ID, **WORLDS[humans])
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (512, 2)).astype(np.float32)

    def call(k: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[k % 512])
        if terminated or truncated:
            env.reset()

    return _per_call_us(call, seconds, repeat)


def vector_step_us(humans: int, num_envs: int, mode: str, seconds: float, repeat: int) -> float:
    """One step of ``num_envs`` worlds (us per world-step); ``mode`` ``native`` or ``sync``."""
    vectorization = "vector_entry_point" if mode == "native" else "sync"
    envs = gymnasium.make_vec(
        ROBOT_NAV_ID, num_envs=num_envs, vectorization_mode=vectorization, **WORLDS[humans]
    )
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (64, num_envs, 2)).astype(np.float32)
    return _per_call_us(lambda k: envs.step(actions[k % 64]), seconds, repeat) / num_envs


def memory_per_world_kb(humans: int, num_envs: int = 4096) -> float:
    """``tracemalloc`` peak (KiB) of building, resetting and stepping ``num_envs`` worlds,
    per world."""
    tracemalloc.start()
    try:
        envs = gymnasium.make_vec(ROBOT_NAV_ID, num_envs=num_envs, **WORLDS[humans])
        envs.reset(seed=0)
        envs.step(np.zeros((num_envs, 2), dtype=np.float32))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / num_envs / 1024


def figures(quick: bool = True, seconds: float | None = None, repeat: int | None = None) -> list:
    """The figures as :class:`crowdnav_pz.benchmarks.suite.Figure` (quick: shorter loops, N up
    to 1024)."""
    from crowdnav_pz.benchmarks.suite import Figure

    seconds = seconds or (0.15 if quick else 0.5)
    repeat = repeat or (3 if quick else 5)
    sizes = [n for n in SIZES if not quick or n <= 1024]
    rows = []
    for humans in WORLDS:
        single = single_step_us(humans, seconds, repeat)
        label = f"{humans} ORCA human{'s' if humans > 1 else ''}"
        anchor = f"RobotNav-v0 step, {label}"
        rows.append(Figure(f"RobotNav-v0 step, {label}", single, "us"))
        sync = vector_step_us(humans, 16, "sync", seconds, repeat)
        rows.append(
            Figure(f"SyncVectorEnv N=16, {label}, per world-step", sync, "us", single, anchor)
        )
        for n in sizes:
            value = vector_step_us(humans, n, "native", seconds, repeat)
            rows.append(
                Figure(f"vector env N={n}, {label}, per world-step", value, "us", single, anchor)
            )
            if n == 1024:
                rows.append(
                    Figure(
                        f"throughput at N=1024 over the single env, {label}",
                        single / value,
                        "x",
                        target=">= 50" if humans == 1 else "",
                    )
                )
        rows.append(
            Figure(f"memory per world, {label}, N=4096", memory_per_world_kb(humans), "KiB")
        )
    return rows


def main() -> None:
    """Print the table."""
    from crowdnav_pz.benchmarks.suite import table

    print(f"# crowdnav_pz {crowdnav_pz.__version__}, numpy {np.__version__}")
    print(table([("vector", figure) for figure in figures(quick=False)]))


if __name__ == "__main__":
    main()
