"""Late commands, state-to-command latency, step jitter and peak memory of a 10 s realtime run.

Runs ``rpr-run --scenario 1 --realtime`` with the plant's ``duration`` set to
10 s (the controller keeps the scenario's 1 s motion and holds its end pose
afterwards) and prints one JSON object:

* late and missing commands as the plant counts them, and their share of
  the N + 1 states that each await a command (the plant reads commands one
  deep, so "missing" includes commands that arrived but were overwritten by
  a newer one before it took them), beside the number of commands the
  controller sent (the bag's /effort_commands count);
* p50 / p99 of the state-to-command latency and p99 of the step jitter, from
  an in-process observer node subscribed (best effort, raw) to /joint_states
  and /effort_commands that logs the wall arrival time of every stamp:
  latency = arrival of the command stamped k - arrival of the state stamped
  k; jitter = |interval between the arrivals of states k and k + 1 - dt|, a
  proxy for the plant's step-start jitter as seen by a subscriber (the plant
  waits for three /joint_states subscribers: controller, recorder, observer);
* the plant's achieved wall time per step and its overrun count, and the
  observer's own CPU time per wall second (its share of the 2 cores);
* peak resident memory (VmHWM) [MiB] of the plant, controller and recorder,
  polled from /proc while the run goes on.

``--quick`` runs 1 s (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState

from ros_loop import SCENARIO, BenchError, bench_domain, finish_run, start_run
from rpr_analysis.record import cdr_stamp_ns
from rpr_analysis.run import NODE_MODULES
from rpr_analysis.scenarios import load_scenario
from rpr_plant.ros_interface import TOPIC_EFFORT_COMMANDS, TOPIC_JOINT_STATES

DURATION = 10.0
QUICK_DURATION = 1.0
RSS_POLL = 0.25
"""Wall seconds between two reads of the nodes' VmHWM."""
OBSERVER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Best effort: the plant's writers wait for no acknowledgement from the observer."""


class PeakMemory:
    """Peak resident memory (VmHWM) of the node processes a running rpr-run started, polled from /proc."""

    def __init__(self, parent: int) -> None:
        self.parent = parent
        self.pids: dict[str, int] = {}
        self.peak_kib: dict[str, int] = {}

    def _find_pids(self) -> None:
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
                argv = (stat.parent / "cmdline").read_bytes().split(b"\0") if ppid == self.parent else []
            except (OSError, ValueError, IndexError):
                continue  # the process ended while it was read
            for node, module in NODE_MODULES.items():
                if module.encode() in argv:
                    self.pids[node] = int(stat.parent.name)

    def poll(self) -> None:
        """Read the VmHWM [KiB] of every node process alive (VmHWM only grows: the last read is the peak)."""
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
        """{plant, controller, recorder}: peak resident memory [MiB]; BenchError if one was never read."""
        if set(self.peak_kib) != set(NODE_MODULES):
            raise BenchError(f"peak memory was read for {sorted(self.peak_kib)} only, not for every node")
        return {node: round(kib / 1024, 1) for node, kib in sorted(self.peak_kib.items())}


class Observer:
    """Wall arrival time (monotonic ns) of every stamp on /joint_states and /effort_commands.

    The /joint_states subscription is created only once the /effort_commands
    one is matched with the controller: the plant, waiting for three
    /joint_states subscribers, cannot start before the observer hears the
    controller.
    """

    def __init__(self, context: rclpy.Context) -> None:
        self.node = rclpy.create_node("bench_observer", context=context)
        self.states: dict[int, int] = {}
        self.commands: dict[int, int] = {}
        self._commands_sub = self._subscribe(TOPIC_EFFORT_COMMANDS, self.commands)
        self._states_sub = None

    def _subscribe(self, topic: str, arrivals: dict[int, int]) -> Subscription:
        return self.node.create_subscription(
            JointState, topic, lambda data: arrivals.setdefault(cdr_stamp_ns(data), time.monotonic_ns()),
            OBSERVER_QOS, raw=True)

    def poll(self) -> None:
        """Subscribe to /joint_states as soon as the controller's /effort_commands is matched."""
        if self._states_sub is None and self._commands_sub.get_publisher_count() >= 1:
            self._states_sub = self._subscribe(TOPIC_JOINT_STATES, self.states)

    def latency_ns(self) -> np.ndarray:
        """Arrival of the command stamped k - arrival of the state stamped k, for every k seen on both."""
        return np.array([self.commands[k] - self.states[k] for k in sorted(set(self.states) & set(self.commands))],
                        dtype=np.int64)

    def jitter_ns(self, dt_ns: int) -> np.ndarray:
        """|arrival of state k + 1 - arrival of state k - dt| for every consecutive pair seen."""
        stamps = np.array(sorted(self.states), dtype=np.int64)
        arrivals = np.array([self.states[k] for k in stamps], dtype=np.int64)
        return np.abs(np.diff(arrivals)[np.diff(stamps) == dt_ns] - dt_ns)


def percentile_us(values_ns: np.ndarray, q: float) -> float:
    """The q-th percentile of nanosecond samples, in us."""
    return round(float(np.percentile(values_ns, q)) / 1e3, 1)


def _cpu_seconds() -> float:
    """User + system CPU time [s] of this process so far."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def observe_run(duration: float, domain: int) -> dict[str, object]:
    """One realtime run of ``duration`` [s] observed from this process; the JSON figures."""
    dt_ns = int(round(load_scenario(SCENARIO).dt * 1e9))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    observer = Observer(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(observer.node)
    cpu_start, wall_start = _cpu_seconds(), time.monotonic()
    try:
        with tempfile.TemporaryDirectory(prefix="rpr-bench-") as tmp:
            workdir = Path(tmp)
            timeout = 60.0 + 10.0 * duration
            proc = start_run(workdir, domain, {"duration": duration, "required_subscribers": 3},
                             realtime=True, timeout=timeout)
            memory = PeakMemory(proc.pid)
            next_poll = 0.0
            while proc.poll() is None:
                executor.spin_once(timeout_sec=0.01)
                observer.poll()
                if time.monotonic() >= next_poll:
                    next_poll = time.monotonic() + RSS_POLL
                    memory.poll()
            summary, output = finish_run(proc, workdir, timeout)
    finally:
        executor.shutdown()
        observer.node.destroy_node()
        context.try_shutdown()
    observer_cpu = (_cpu_seconds() - cpu_start) / (time.monotonic() - wall_start)
    recorded = re.search(r"/effort_commands (\d+)", output)
    if recorded is None:
        raise BenchError(f"rpr-run printed no /effort_commands count: {output.strip()[-500:]}")
    latency, jitter = observer.latency_ns(), observer.jitter_ns(dt_ns)
    if latency.size == 0 or jitter.size == 0:
        raise BenchError(f"the observer saw {len(observer.states)} states and {len(observer.commands)} "
                         f"commands: {latency.size} answered states, {jitter.size} pairs of consecutive states")
    expected = summary["steps"] + 1
    return {
        "realtime_steps": summary["steps"],
        "realtime_step_us": round(summary["ms_per_step"] * 1e3, 1),
        "realtime_overruns": summary["overruns"],
        "realtime_late_commands": summary["late"],
        "realtime_missing_commands": summary["missing"],
        "realtime_late_share": round((summary["late"] + summary["missing"]) / expected, 4),
        "realtime_commands_recorded": int(recorded[1]),
        "realtime_latency_pairs": int(latency.size),
        "realtime_latency_p50_us": percentile_us(latency, 50),
        "realtime_latency_p99_us": percentile_us(latency, 99),
        "realtime_jitter_p99_us": percentile_us(jitter, 99),
        "realtime_observer_cpu_share": round(observer_cpu, 3),
        "peak_rss_mb": memory.peak_mib(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_DURATION:g} s run (smoke test)")
    args = parser.parse_args(argv)
    try:
        results = observe_run(QUICK_DURATION if args.quick else DURATION, bench_domain())
    except BenchError as exc:
        print(f"realtime: error: {exc}", file=sys.stderr)
        return 1
    json.dump(results, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
