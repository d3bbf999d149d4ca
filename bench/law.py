"""Time one call of the regular law, the modified law, the forward dynamics and one RK4 step.

Prints one JSON object: median and p99 in microseconds of each, after a
warm-up, over the states of scenario 5's run (the modified law on those inside the
neighbourhood, where it is defined: at rest its modified row vanishes).  ``--quick``
runs few iterations (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable

import numpy as np

from rpr_analysis.offline import simulate
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_control.law import command_jerk, modified_law_efforts, regular_law_efforts
from rpr_plant.dynamics import forward_dynamics, rk4_step

__all__ = ["main", "time_calls"]


def time_calls(fn: Callable[[int], object], count: int, warmup: int) -> tuple[float, float]:
    """(median, p99) wall time of fn(i) [us] over ``count`` calls after ``warmup`` calls."""
    for i in range(warmup):
        fn(i)
    samples = np.empty(count)
    clock = time.perf_counter_ns
    for i in range(count):
        t0 = clock()
        fn(i)
        samples[i] = clock() - t0
    return float(np.median(samples) / 1e3), float(np.percentile(samples, 99) / 1e3)


def main(argv: list[str] | None = None) -> int:
    """Time the calls and print the JSON object; returns the exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few iterations (smoke test)")
    parser.add_argument("--count", type=int, default=20000, help="timed calls per function")
    args = parser.parse_args(argv)
    count, warmup = (200, 20) if args.quick else (args.count, 2000)

    plant = load_manipulator()
    series = simulate(load_scenario("5"), plant, "zoh")
    model = plant.scaled(0.95)
    n = len(series.t)
    u = np.array([1.0, -2.0, 0.5])
    u_dot = np.array([10.0, 5.0, -3.0])
    gains = (60.0, 900.0, 0.0)
    jerk = command_jerk(gains, u_dot, u, u, np.zeros(3), np.zeros(3))

    inside = np.flatnonzero(series.mode == 1)
    outside = np.flatnonzero(series.mode == 0)

    def state(i: int, rows: np.ndarray = np.arange(n)) -> tuple[np.ndarray, np.ndarray]:
        k = rows[i % len(rows)]
        return series.q[k], series.qd[k]

    results = {}
    for key, fn in (
        ("law_regular", lambda i: regular_law_efforts(model, *state(i, outside), u)),
        ("law_modified", lambda i: modified_law_efforts(model, *state(i, inside), u, jerk)),
        ("forward_dynamics", lambda i: forward_dynamics(plant, *state(i), series.efforts[i % n])),
        ("rk4_step", lambda i: rk4_step(plant, *state(i), series.efforts[i % n], 1e-3)),
    ):
        median, p99 = time_calls(fn, count, warmup)
        results[f"{key}_us"] = round(median, 2)
        results[f"{key}_p99_us"] = round(p99, 2)
    json.dump(results, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
