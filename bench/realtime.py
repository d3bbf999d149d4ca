"""Late commands, command latency, step jitter and peak memory of a 10 s realtime run.

Runs ``rpr-run --realtime`` of a 10 s scenario (both nodes share one timing,
so it is a cubic on the first 0.3 m of scenario 1's line,
:func:`ros_loop.long_scenarios_file`) and prints one JSON object:

* late and missing commands as the plant counts them, and their share of
  the N + 1 states that each await a command (the plant reads commands one
  deep, so "missing" includes commands that arrived but were overwritten by
  a newer one before it took them), beside the number of commands the
  controller sent (the bag's /effort_commands count);
* p50 / p99 of the state-to-command latency and p99 of the step jitter, as
  the plant measures them on its own clock (its summary line): latency =
  receipt of the command stamped k - sending of the state of step k;
  jitter = |interval between sending states k - 1 and k - dt|.  No extra
  observer process: the run is the three nodes alone;
* the floor beside them: the round trip of a bare rclpy ping-pong (as in
  bench/ros_loop.py) paced at one ping per millisecond, p50 and p99 -- the
  latency of two processes that sleep between messages, as the nodes do;
* the plant's achieved wall time per step and its overrun count;
* peak resident memory (VmHWM) [MiB] of the plant, controller and recorder,
  polled from /proc while the run goes on.

``--quick`` runs 1 s (for the test suite).  ``--runs N`` makes N runs one
after another and prints each figure as the list of its values, with the
number of runs that hung (did not finish within the run's timeout; see
docs/performance.md, "A realtime run that never finished").
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from ros_loop import BenchError, bench_domain, finish_run, pingpong_rtt, start_run

from rpr_analysis.run import NODE_MODULES

DURATION = 10.0
QUICK_DURATION = 1.0
RSS_POLL = 0.25
"""Wall seconds between two reads of the nodes' VmHWM."""
FLOOR_PINGS = 2000
"""Timed pings of the floor measurement (after FLOOR_WARMUP), one per millisecond.

200 with --quick.
"""
FLOOR_WARMUP = 200
LOOP_FIGURES = ("latency_p50_us", "latency_p99_us", "jitter_p99_us")
"""The plant's realtime loop figures taken from its summary line."""


class RunHung(BenchError):
    """The run did not finish within its timeout (rpr-run's ``--timeout``)."""


class PeakMemory:
    """Peak resident memory (VmHWM) of the node processes a running rpr-run started.

    Polled from /proc: the nodes are the children of ``parent`` (the rpr-run
    process) whose command line names a module of ``NODE_MODULES``.
    """

    def __init__(self, parent: int) -> None:
        self.parent = parent
        self.pids: dict[str, int] = {}
        self.peak_kib: dict[str, int] = {}

    def _find_pids(self) -> None:
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
                argv = (
                    (stat.parent / "cmdline").read_bytes().split(b"\0")
                    if ppid == self.parent
                    else []
                )
            except (OSError, ValueError, IndexError):
                continue  # the process ended while it was read
            for node, module in NODE_MODULES.items():
                if module.encode() in argv:
                    self.pids[node] = int(stat.parent.name)

    def poll(self) -> None:
        """Read the VmHWM [KiB] of every node process alive.

        VmHWM only grows, so the last read of a process is its peak.
        """
        if len(self.pids) < len(NODE_MODULES):
            self._find_pids()
        for node, pid in self.pids.items():
            try:
                status = Path(f"/proc/{pid}/status").read_text()
            except OSError:
                continue  # it has ended; its last read stands
            for line in status.splitlines():
                if line.startswith("VmHWM:"):
                    self.peak_kib[node] = max(self.peak_kib.get(node, 0), int(line.split()[1]))

    def peak_mib(self) -> dict[str, float]:
        """Peak resident memory [MiB] of plant, controller and recorder, by node name.

        Raises
        ------
        BenchError
            If a node's memory was never read.
        """
        if set(self.peak_kib) != set(NODE_MODULES):
            raise BenchError(
                f"peak memory was read for {sorted(self.peak_kib)} only, not for every node"
            )
        return {node: round(kib / 1024, 1) for node, kib in sorted(self.peak_kib.items())}


def measure_run(duration: float, floor_pings: int, domain: int) -> dict[str, object]:
    """One realtime run of ``duration`` [s] and ``floor_pings`` paced pings; the JSON figures."""
    with tempfile.TemporaryDirectory(prefix="rpr-bench-") as tmp:
        workdir = Path(tmp)
        timeout = 60.0 + 10.0 * duration
        started = time.monotonic()
        proc = start_run(workdir, domain, duration, realtime=True, timeout=timeout)
        memory = PeakMemory(proc.pid)
        while proc.poll() is None:
            memory.poll()
            time.sleep(RSS_POLL)
        try:
            summary, output = finish_run(proc, workdir, timeout)
        except BenchError as exc:
            if time.monotonic() - started >= timeout:  # rpr-run's own timeout stopped it
                raise RunHung(str(exc)) from None
            raise
    recorded = re.search(r"/effort_commands (\d+)", output)
    if recorded is None:
        raise BenchError(f"rpr-run printed no /effort_commands count: {output.strip()[-500:]}")
    missing = [key for key in LOOP_FIGURES if key not in summary]
    if missing:
        raise BenchError(
            f"the plant's summary has no {', '.join(missing)} (no command was answered)"
        )
    floor = pingpong_rtt(floor_pings, FLOOR_WARMUP, domain, period_ns=1_000_000) / 1e3
    expected = summary["steps"] + 1
    return {
        "realtime_steps": summary["steps"],
        "realtime_step_us": round(summary["ms_per_step"] * 1e3, 1),
        "realtime_overruns": summary["overruns"],
        "realtime_late_commands": summary["late"],
        "realtime_missing_commands": summary["missing"],
        "realtime_late_share": round((summary["late"] + summary["missing"]) / expected, 4),
        "realtime_commands_recorded": int(recorded[1]),
        **{f"realtime_{key}": round(summary[key], 1) for key in LOOP_FIGURES},
        "realtime_floor_latency_p50_us": round(float(np.percentile(floor, 50)), 1),
        "realtime_floor_latency_p99_us": round(float(np.percentile(floor, 99)), 1),
        "peak_rss_mb": memory.peak_mib(),
    }


def measure_runs(runs: int, duration: float, floor_pings: int, domain: int) -> dict[str, object]:
    """``runs`` runs of :func:`measure_run`: the number that hung, each figure as a list.

    A run that fails otherwise stops the measurement (BenchError).
    """
    figures: dict[str, list[object]] = {}
    hung = 0
    for _ in range(runs):
        try:
            one = measure_run(duration, floor_pings, domain)
        except RunHung:
            hung += 1
            continue
        for key, value in one.items():
            figures.setdefault(key, []).append(value)
    return {"runs": runs, "hung": hung, **figures}


def main(argv: list[str] | None = None) -> int:
    """Measure one realtime run (or ``--runs N``) and print its figures as one JSON object.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (``--quick``, ``--runs N``).

    Returns
    -------
    int
        0, or 1 when the run did not give its figures (the reason on stderr).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help=f"{QUICK_DURATION:g} s run (smoke test)"
    )
    parser.add_argument(
        "--runs",
        type=int,
        default=1,
        help="runs one after another (more than 1: each figure as a list, and the hung runs)",
    )
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs {args.runs} must be at least 1")
    duration, floor_pings = (
        (QUICK_DURATION, FLOOR_PINGS // 10) if args.quick else (DURATION, FLOOR_PINGS)
    )
    try:
        if args.runs == 1:
            results = measure_run(duration, floor_pings, bench_domain())
        else:
            results = measure_runs(args.runs, duration, floor_pings, bench_domain())
    except BenchError as exc:
        print(f"realtime: error: {exc}", file=sys.stderr)
        return 1
    json.dump(results, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
