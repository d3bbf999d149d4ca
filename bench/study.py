"""Throughput of rpr-study on Dask: run-steps per second with 1 and 2 workers, a 10 000-run study.

* throughput: the same runs of scenario 5 (1 s of 1 ms steps, controller
  settings varied, no noise) as rpr-study's chunks (:func:`rpr_analysis.study.plan_chunks`,
  :func:`~rpr_analysis.study.run_chunk`) on a warm ``LocalCluster`` of 1 and
  of 2 single-threaded worker processes (started, and a chunk run on each,
  before the clock starts); run-steps per second = runs x steps / wall time;
* the 10 000-run study: ``rpr-study`` (eps_deg 10 values x omega0 10 values x
  100 samples of scenario 5) with ``--workers 2``, wall time of the whole
  command: cluster start-up, runs, runs.jsonl, summary and figures.

Prints one JSON object.  ``--quick``: 40 runs and a 200-run study of a 0.3 s scenario
(for the test suite).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from rpr_analysis.study import load_study, plan_chunks, run_chunk

__all__ = ["main", "study_file"]

BENCH = Path(__file__).resolve().parent
THROUGHPUT_RUNS = 2000
STUDY_GRID = {"eps_deg": "0.25:2.5:0.25", "omega0": "15:60:5"}
STUDY_SAMPLES = 100

QUICK_SCENARIOS = BENCH / "short_line_scenarios.yaml"
"""--quick: a 0.3 s line through one crossing, 75 steps of 4 ms (scenario ``short``)."""


def study_file(directory: Path, grid: dict, samples: int, scenarios: Path | None) -> Path:
    """A study over ``grid`` of scenario 5 of the shipped file, or of ``short`` of ``scenarios``."""
    study: dict = {
        "base": "5" if scenarios is None else "short",
        "grid": grid,
        "monte_carlo": {"samples": samples, "seed": 1},
        "success": {"effort_limits": "controller", "cross_every_singularity": True},
    }
    if scenarios is not None:
        study["scenarios_file"] = str(scenarios)
    path = directory / "study.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def throughput(path: Path, runs: int, workers: int) -> float:
    """Run-steps per second of ``runs`` runs of the study on a warm cluster of ``workers``."""
    from distributed import Client, LocalCluster, wait

    study = load_study(path)
    steps = study.base.steps
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, dashboard_address=None, silence_logs=40
        ) as cluster,
        Client(cluster) as client,
    ):
        warm = [
            client.submit(run_chunk, study, [0, 1], key=f"warm-{w}", workers=[w])
            for w in client.nthreads()
        ]
        wait(warm)
        chunks = plan_chunks(study, range(runs), workers)
        t0 = time.perf_counter()
        futures = [
            client.submit(run_chunk, study, c, key=f"chunk-{i}") for i, c in enumerate(chunks)
        ]
        wait(futures)
        elapsed = time.perf_counter() - t0
    return runs * steps / elapsed


def main(argv: list[str] | None = None) -> int:
    """Time the studies and print the JSON object; returns the exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="40 runs, a 200-run study (smoke test)"
    )
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        grid = {"eps_deg": [0.5, 1.0], "omega0": [30.0, 50.0]} if args.quick else STUDY_GRID
        samples = 50 if args.quick else STUDY_SAMPLES
        path = study_file(directory, grid, samples, QUICK_SCENARIOS if args.quick else None)
        runs = 40 if args.quick else THROUGHPUT_RUNS
        one = throughput(path, runs, 1)
        two = throughput(path, runs, 2)
        study = load_study(path)
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "rpr_analysis.study", str(path), "--out", str(directory / "out")]
            + ["--workers", "2", "--quiet"],
            check=True,
            stdin=subprocess.DEVNULL,
        )
        wall = time.perf_counter() - t0
    json.dump(
        {
            "study_run_steps_per_s_1_worker": round(one),
            "study_run_steps_per_s_2_workers": round(two),
            "study_speedup_2_workers": round(two / one, 3),
            "study_runs": study.runs,
            "study_run_steps": study.runs * study.base.steps,
            "study_wall_s": round(wall, 2),
        },
        sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
