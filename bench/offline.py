"""Wall time of the offline engine: single runs, one batch, a 200-run sweep, one whole process.

The 14 scenario runs (zoh) one after another, the same 14 as one batch, and
a 200-run sweep (eps x omega0 x mass_scale) as one batch.  Then whole processes, the
fastest of :data:`PROCESS_RUNS` each (start-up included): ``rpr-sim --scenario 5 --quiet``
(goal: 1.5 s), ``rpr-sim --help`` and a bare ``python -c 'import numpy'`` (goal: the help
within 3x the import), with the 1-minute load average they ran at.

Prints one JSON object.  ``--quick`` runs two scenarios, a 4-run sweep and each process
once (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from rpr_analysis.offline import simulate, simulate_batch
from rpr_analysis.scenarios import (
    THESIS_SCENARIOS,
    load_manipulator,
    load_scenario,
    load_scenarios,
)
from rpr_analysis.sweep import parse_grid, run_sweep

__all__ = ["main"]

SWEEP_200 = ["eps_deg=0.25:2.0:0.25", "omega0=20:60:10", "mass_scale=0.9,0.95,1.0,1.05,1.1"]
SWEEP_QUICK = ["eps_deg=0.5,1.0", "omega0=30,50"]
PROCESS_RUNS = 5
ONE_RUN = ["-m", "rpr_analysis.sim", "--scenario", "5", "--quiet"]
HELP = ["-m", "rpr_analysis.sim", "--help"]
IMPORT_NUMPY = ["-c", "import numpy"]


def process_seconds(arguments: list[str], runs: int) -> float:
    """The shortest wall time [s] of ``runs`` runs of this interpreter with ``arguments``."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, *arguments], check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    """Time the runs and print the JSON object; returns the exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="two scenarios, a 4-run sweep (smoke test)"
    )
    args = parser.parse_args(argv)
    plant = load_manipulator()
    scenarios = [s for s in load_scenarios().values() if s.id in THESIS_SCENARIOS]  # the 14
    if args.quick:
        scenarios = scenarios[:2]
    t0 = time.perf_counter()
    for scenario in scenarios:
        simulate(scenario, plant, "zoh")
    single = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate_batch(scenarios, plant, "zoh")
    batched = time.perf_counter() - t0
    grid = parse_grid(SWEEP_QUICK if args.quick else SWEEP_200)
    t0 = time.perf_counter()
    run_sweep(load_scenario("5"), grid, plant, "zoh")
    sweep = time.perf_counter() - t0
    runs = 1 if args.quick else PROCESS_RUNS
    one_run, help_, numpy_ = (process_seconds(a, runs) for a in (ONE_RUN, HELP, IMPORT_NUMPY))
    json.dump(
        {
            "offline_runs": len(scenarios),
            "offline_14_runs_s": round(single, 3),
            "offline_14_batched_s": round(batched, 3),
            "sweep_runs": len(grid),
            "sweep_200_runs_s": round(sweep, 3),
            "one_run_process_s": round(one_run, 3),
            "help_process_s": round(help_, 3),
            "import_numpy_process_s": round(numpy_, 3),
            "help_over_import_numpy": round(help_ / numpy_, 2),
            "process_load_1min": round(os.getloadavg()[0], 2),
        },
        sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
