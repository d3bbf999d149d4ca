"""Wall time of the offline engine: single runs, one batch, a 200-run sweep.

The 14 scenario runs (zoh) one after another, the same 14 as one batch, and
a 200-run sweep (eps x omega0 x mass_scale) as one batch.

Prints one JSON object.  ``--quick`` runs two scenarios and a 4-run sweep (for the test suite).
"""

from __future__ import annotations

import argparse
import json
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
    json.dump(
        {
            "offline_runs": len(scenarios),
            "offline_14_runs_s": round(single, 3),
            "offline_14_batched_s": round(batched, 3),
            "sweep_runs": len(grid),
            "sweep_200_runs_s": round(sweep, 3),
        },
        sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
