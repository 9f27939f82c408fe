"""Environment speed: parallel ``step()`` and the batched 81-action lookahead.

Run ``python -m crowdnav_pz.benchmarks.bench_env``. Each figure is the best of several repeats of a
timed loop (the least disturbed by other work on the machine), in microseconds per call.

Targets: <= 30 us per parallel step with 2 agents; <= 30 us for the 81-action
batched evaluation (transition + reward) against one human.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time
import timeit

import numpy as np

from crowdnav_pz import CrowdNavConfig, parallel_env
from crowdnav_pz.transition import step_outcome


def best_us(function, number: int, repeat: int) -> float:
    """Best time per call of ``function`` over ``repeat`` loops of ``number`` calls (us)."""
    return min(timeit.repeat(function, number=number, repeat=repeat)) / number * 1e6


def bench_parallel_step(num_humans: int, number: int, repeat: int) -> float:
    """Microseconds per ``env.step`` (every agent acting, nobody finishing)."""
    scenario = "paper" if num_humans == 1 else "circle_crossing"
    env = parallel_env(scenario=scenario, num_humans=num_humans, time_limit=1e6)
    env.reset(seed=0)
    actions = {agent: np.zeros(2, dtype=np.float32) for agent in env.agents}
    return best_us(lambda: env.step(actions), number, repeat)


def candidate_actions() -> np.ndarray:
    """CADRL's 81 holonomic actions: stop plus 5 exponential speeds x 16 headings, (81, 2)."""
    speeds = (np.exp((np.arange(5) + 1) / 5) - 1) / (np.e - 1)
    angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    ring = speeds[:, None, None] * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    return np.concatenate([np.zeros((1, 2)), ring.reshape(-1, 2)])


def bench_lookahead(num_humans: int, number: int, repeat: int) -> float:
    """Microseconds per batched transition + reward of 81 robot actions vs ``num_humans``."""
    config = CrowdNavConfig()
    rng = np.random.default_rng(0)
    velocities = candidate_actions()  # within v_pref: the held velocities themselves
    humans = rng.uniform(-4, 4, (num_humans, 2))
    human_velocity = rng.uniform(-0.7, 0.7, (num_humans, 2))

    def evaluate() -> None:
        step_outcome(
            velocities,
            np.array([0.0, -4.0]),
            np.array([0.0, 4.0]),
            config.robot_radius,
            config.robot_v_pref,
            humans,
            human_velocity,
            config.human_radius,
            time_step=config.time_step,
            reward=config.reward,
        )

    return best_us(evaluate, number, repeat)


def bench_import(repeat: int) -> float:
    """Microseconds to ``import crowdnav_pz`` in a fresh interpreter (best of ``repeat``)."""
    code = (
        "import time; t = time.perf_counter(); import crowdnav_pz; print(time.perf_counter() - t)"
    )
    runs = [
        float(
            subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, check=True
            ).stdout
        )
        for _ in range(repeat)
    ]
    return min(runs) * 1e6


def bench_cli_help(repeat: int) -> float:
    """Microseconds of a whole ``crowdnav-pz --help`` process (interpreter start included;
    best of ``repeat``): what a user waits for on ``--help``, ``--version`` or a bad argument."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "crowdnav_pz.cli.main", "--help"],
            capture_output=True,
            check=True,
        )
        best = min(best, time.perf_counter() - start)
    return best * 1e6


def run(number: int = 3000, repeat: int = 7) -> list[tuple[str, float, str, float]]:
    """``(figure, value, unit, target or nan)`` rows."""
    return [
        ("import crowdnav_pz (fresh process)", bench_import(repeat) / 1e3, "ms", 1000.0),
        ("crowdnav-pz --help (whole process)", bench_cli_help(repeat) / 1e3, "ms", 1000.0),
        ("parallel step, 2 agents", bench_parallel_step(1, number, repeat), "us", 30.0),
        ("parallel step, robot + 10 humans", bench_parallel_step(10, number, repeat), "us", np.nan),
        ("81-action lookahead, 1 human", bench_lookahead(1, number, repeat), "us", 30.0),
        ("81-action lookahead, 10 humans", bench_lookahead(10, number, repeat), "us", np.nan),
    ]


def figures(quick: bool = True, number: int | None = None, repeat: int | None = None) -> list:
    """The ``run()`` rows as :class:`crowdnav_pz.benchmarks.suite.Figure` (quick: fewer, shorter
    loops)."""
    from crowdnav_pz.benchmarks.suite import Figure

    number = number or (1000 if quick else 3000)
    repeat = repeat or (5 if quick else 7)
    return [
        Figure(name, value, unit, target="" if np.isnan(target) else f"<= {target:.0f}")
        for name, value, unit, target in run(number, repeat)
    ]


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=3000, help="calls per timed loop")
    parser.add_argument("--repeat", type=int, default=7, help="timed loops (best is kept)")
    options = parser.parse_args()
    print(
        f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )
    print(f"| {'figure':36s} | {'best':>8s} | unit | {'target':>6s} |")
    print(f"|{'-' * 38}|{'-' * 10}|------|{'-' * 8}|")
    for name, value, unit, target in run(options.number, options.repeat):
        shown = "" if np.isnan(target) else f"{target:.0f}"
        print(f"| {name:36s} | {value:8.1f} | {unit:4s} | {shown:>6s} |")


if __name__ == "__main__":
    main()
