"""Wall time of one offline run of a mechanism (rpr_analysis.mechanism_offline), kernels cached.

Table 1's scenario 5 (1000 steps of 1 ms, a consistent crossing, the controller's masses
0.95) on the 2-RPR through the engine (config/mechanisms/2rpr), zoh and continuous, beside
the same run through the hand-derived model (rpr_analysis.offline.simulate).  The kernels
are derived and compiled before the clock starts (the first use of a cache builds them);
each figure is the fastest of ``--repeats`` runs in this process, with the 1-minute load
average they ran at.  Then the whole process of one such zoh run (``--one-run``: imports,
loading the cached kernels, planning scenario 5, the run), the fastest of ``--repeats``.
Prints one JSON object; ``--quick`` times one run of each.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from rpr_analysis import mechanism_offline, offline
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_mechanism import load_mechanism
from rpr_mechanism.compiled import compile_mechanism
from rpr_plant.model import URDF_FROM_HAND

__all__ = ["main"]

MECHANISM = Path(__file__).resolve().parents[1] / "config" / "mechanisms" / "2rpr"


def fastest(run: Callable[[], object], repeats: int) -> float:
    """The shortest wall time [s] of ``repeats`` calls of ``run``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    """Time the runs and print the JSON object; returns the exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs timed per figure")
    parser.add_argument("--quick", action="store_true", help="one run of each (smoke test)")
    parser.add_argument("--one-run", action="store_true", help="one zoh run, no figures")
    args = parser.parse_args(argv)
    plant = load_manipulator()
    scenario = load_scenario("5")
    duration = scenario.duration
    repeats = 1 if args.quick else args.repeats
    mechanism = load_mechanism(MECHANISM)
    model = mechanism.scaled(scenario.mass_scale)
    compile_mechanism(mechanism)
    motion = scenario.motion(scenario.controller_model(plant))
    q0, qd0 = scenario.initial_state(plant)
    start = (q0 @ URDF_FROM_HAND.T, qd0 @ URDF_FROM_HAND.T)

    def engine_run(sampling: str) -> Callable[[], object]:
        return lambda: mechanism_offline.simulate(
            mechanism, model, scenario.controller, motion, *start, duration, scenario.dt, sampling
        )

    def hand_run(sampling: str) -> Callable[[], object]:
        return lambda: offline.simulate(scenario, plant, sampling)

    engine_run("zoh")()  # the first call of each entry loads its machine code
    if args.one_run:
        return 0
    steps = int(round(duration / scenario.dt))
    figures = {
        "mechanism_offline_steps": steps,
        "mechanism_offline_zoh_s": fastest(engine_run("zoh"), repeats),
        "mechanism_offline_continuous_s": fastest(engine_run("continuous"), repeats),
        "hand_offline_zoh_s": fastest(hand_run("zoh"), repeats),
        "hand_offline_continuous_s": fastest(hand_run("continuous"), repeats),
    }
    figures["mechanism_offline_zoh_step_us"] = 1e6 * figures["mechanism_offline_zoh_s"] / steps
    command = [sys.executable, __file__, "--one-run"]
    figures["mechanism_offline_process_s"] = fastest(
        lambda: subprocess.run(command, check=True), repeats
    )
    json.dump(
        {
            **{k: round(v, 4) if isinstance(v, float) else v for k, v in figures.items()},
            "load_average_1min": round(os.getloadavg()[0], 2),
        },
        fp=sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
