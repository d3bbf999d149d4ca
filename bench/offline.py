"""Wall time of all 14 scenario runs (zoh) one after another.

Prints one JSON object.  ``--quick`` runs two scenarios only (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from rpr_analysis.offline import simulate
from rpr_analysis.scenarios import load_manipulator, load_scenarios


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two scenarios only (smoke test)")
    args = parser.parse_args(argv)
    plant = load_manipulator()
    scenarios = list(load_scenarios().values())
    if args.quick:
        scenarios = scenarios[:2]
    t0 = time.perf_counter()
    for scenario in scenarios:
        simulate(scenario, plant, "zoh")
    elapsed = time.perf_counter() - t0
    json.dump({"offline_runs": len(scenarios), "offline_14_runs_s": round(elapsed, 3)}, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
