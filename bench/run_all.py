"""Run the benchmarks of bench/ one after another and write their figures to bench/results.json.

Each script (law.py, offline.py, study.py, mujoco_ratio.py, ros_loop.py, realtime.py;
mujoco_ratio.py needs requirements-bench.txt, which ``make bench`` installs) runs as a
subprocess and prints one JSON object; their keys are merged into one flat
object (``peak_rss_mb`` stays the per-process object realtime.py prints),
with ``machine`` (nproc, CPU model, kernel, Python, ROS middleware, 1-minute
load average before the first script, whether the plant's CPU wake-up
latency request can be held, UTC date) and ``quick`` added.  The
result is written pretty-printed with sorted keys and printed.  ``--quick``
passes --quick to every script.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

BENCH = Path(__file__).resolve().parent
SCRIPTS = ("law.py", "offline.py", "study.py", "mujoco_ratio.py", "ros_loop.py", "realtime.py")
SCRIPT_TIMEOUT = 1200.0
"""Wall seconds one script may take."""


class BenchError(RuntimeError):
    """A script failed or printed something that is not one JSON object; the text says which."""


def cpu_model() -> str:
    """The "model name" of the first CPU in /proc/cpuinfo ("unknown" if there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def machine_info() -> dict[str, object]:
    """What the figures were measured on."""
    import rclpy

    from rpr_interfaces.realtime import CpuLatencyRequest
    from rpr_plant.plant_parameters import DEFAULT_CPU_WAKEUP_LATENCY_US

    with CpuLatencyRequest(DEFAULT_CPU_WAKEUP_LATENCY_US) as request:
        cpu_wakeup_latency = "the nodes' request can be held" if request.held else request.outcome
    return {
        "nproc": os.cpu_count(),
        "cpu_model": cpu_model(),
        "kernel": platform.release(),
        "python": platform.python_version(),
        "rmw": rclpy.get_rmw_implementation_identifier(),
        "loadavg_1min": round(os.getloadavg()[0], 2),
        "cpu_wakeup_latency": cpu_wakeup_latency,
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def run_script(name: str, quick: bool) -> dict[str, object]:
    """Run bench/<name> and return the JSON object of its last output line."""
    command = [sys.executable, str(BENCH / name), *(["--quick"] if quick else [])]
    print(f"run_all: {name}{' --quick' if quick else ''}", file=sys.stderr, flush=True)
    try:
        done = subprocess.run(
            command,
            capture_output=True,
            text=True,
            timeout=SCRIPT_TIMEOUT,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise BenchError(f"{name} did not finish within {SCRIPT_TIMEOUT:g} s") from None
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        raise BenchError(f"{name} exited with {done.returncode}: {done.stderr.strip()[-2000:]}")
    try:
        result = json.loads(lines[-1])
    except json.JSONDecodeError as exc:
        raise BenchError(f"{name} printed {lines[-1][:200]!r}, not JSON ({exc})") from None
    if not isinstance(result, dict):
        raise BenchError(f"{name} printed a JSON {type(result).__name__}, not an object")
    return result


def merge(parts: dict[str, dict[str, object]]) -> dict[str, object]:
    """One object of the scripts' objects (by script name); BenchError if two print the same key."""
    merged: dict[str, object] = {}
    origin: dict[str, str] = {}
    for name, part in parts.items():
        for key, value in part.items():
            if key in merged:
                raise BenchError(f"{name} and {origin[key]} both print the key {key!r}")
            merged[key], origin[key] = value, name
    return merged


def main(argv: list[str] | None = None) -> int:
    """Run the chosen scripts, write their merged figures to ``--output`` and print them.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (``--quick``, ``--output``,
        ``--scripts``).

    Returns
    -------
    int
        0, or 1 when a script failed or printed no JSON object (the reason on
        stderr; nothing is written).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="pass --quick to every script (smoke test)"
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=BENCH / "results.json",
        metavar="FILE",
        help="where to write the merged figures (default bench/results.json)",
    )
    parser.add_argument(
        "--scripts",
        nargs="+",
        choices=SCRIPTS,
        default=list(SCRIPTS),
        metavar="NAME",
        help=f"scripts to run, among {', '.join(SCRIPTS)} (default all)",
    )
    args = parser.parse_args(argv)
    machine = machine_info()
    try:
        results = merge({name: run_script(name, args.quick) for name in args.scripts})
        if "machine" in results or "quick" in results:
            raise BenchError("a script printed the reserved key 'machine' or 'quick'")
    except BenchError as exc:
        print(f"run_all: error: {exc}", file=sys.stderr)
        return 1
    results.update(machine=machine, quick=args.quick)
    text = json.dumps(results, indent=2, sort_keys=True) + "\n"
    args.output.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
