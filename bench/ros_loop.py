"""Round trip of a bare rclpy ping-pong between two processes against one lockstep control step.

Prints one JSON object: the median and p99 round trip [us] of a JointState
(5 joints, position, velocity and effort filled like /joint_states, as CDR
bytes) sent by this process and echoed by a second one on the nodes' QoS (publishers
``STEP_QOS``, readers ``LATEST_QOS``), the wall time of one control step of
``rpr-run --scenario 1`` in lockstep with the recorder on (the plant's own
"ms/step" of its final log line, median of three runs), and their ratio.
The ping-pong runs in the machine state rpr-run gives the nodes (see
:func:`pingpong_rtt`).
Everything runs on one private ROS domain (``ROS_DOMAIN_ID`` of the
environment if set) with localhost-only discovery.  ``--quick`` runs 200
round trips and one 0.2 s run (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np
import rclpy
import yaml
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from rpr_analysis.run import allocate_domain, node_cpus, pin_to_cpu, stop_process
from rpr_plant.cdr import stamp_from_cdr
from rpr_plant.cpu_latency import CpuLatencyRequest
from rpr_plant.plant_node import DEFAULT_CPU_WAKEUP_LATENCY_US
from rpr_plant.ros_interface import LATEST_QOS, STEP_QOS, joint_state_cdr

PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"
RPR_RUN = str(Path(sys.executable).with_name("rpr-run"))
SCENARIO = "1"
LOCKSTEP_RUNS = 3
MATCH_TIMEOUT = 30.0
"""Wall seconds allowed for the two ping-pong processes to discover each other."""
REPLY_TIMEOUT = 5.0
"""Wall seconds a timed ping may wait for its pong."""
RETRY_PERIOD = 0.2
"""Wall seconds after which an unanswered warm-up ping is sent again (discovery may lag)."""

_SUMMARY = re.compile(r"finished \((?P<message>[^)]*)\): (?P<steps>\d+) steps, (?P<wall>[\d.]+) s wall "
                      r"\((?P<ms_per_step>[\d.]+) ms/step\)")
_COUNTER = re.compile(r"\b(rejected|stale|late|missing|timeouts|overruns) (\d+)")
_LOOP_FIGURE = re.compile(r"\b(latency p50|latency p99|jitter p99) ([\d.]+) us")


class BenchError(RuntimeError):
    """A measurement could not be taken; the text says why."""


# ---------------------------------------------------------------------------
# Shared with bench/realtime.py: domain, rpr-run, the plant's summary
# ---------------------------------------------------------------------------

def bench_domain() -> int:
    """A ROS domain that no rpr-run or test holds right now (rpr-run's lock files).

    Not held: rpr-run locks it itself.  Also exports it with localhost-only
    discovery, for this process and its children.
    """
    with allocate_domain() as lease:
        domain = lease.domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return domain


def start_run(workdir: Path, domain: int, plant_params: dict[str, object],
              realtime: bool = False, timeout: float = 600.0) -> subprocess.Popen:
    """Start ``rpr-run --scenario 1`` with its bag, logs and node parameter files all below ``workdir``.

    ``plant_params`` (may be empty) go to the plant through ``--params``.
    rpr-run's node logs land in ``workdir/rpr-run-*`` (its TMPDIR).
    """
    command = [RPR_RUN, "--scenario", SCENARIO, "--bag", str(workdir / "bag"), "--quiet",
               "--domain-id", str(domain), "--timeout", f"{timeout:g}"]
    if realtime:
        command.append("--realtime")
    if plant_params:
        params = workdir / "params.yaml"
        params.write_text(yaml.safe_dump({"plant": {"ros__parameters": plant_params}}))
        command += ["--params", str(params)]
    out = open(workdir / "rpr-run.out", "w")
    try:
        return subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=dict(os.environ, TMPDIR=str(workdir)))
    finally:
        out.close()


def finish_run(proc: subprocess.Popen, workdir: Path, timeout: float) -> tuple[dict[str, float], str]:
    """Wait for a run of :func:`start_run`; the plant's summary and what rpr-run printed.

    The summary holds steps, wall [s], ms_per_step, the plant's counters
    (rejected, stale, late, missing, timeouts, overruns) and, in realtime, its
    loop figures latency_p50_us, latency_p99_us and jitter_p99_us.  BenchError if
    rpr-run fails or the plant printed no summary.
    """
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        stop_process(proc)
        raise BenchError(f"rpr-run did not finish within {timeout:g} s") from None
    output = (workdir / "rpr-run.out").read_text()
    if proc.returncode != 0:
        raise BenchError(f"rpr-run exited with {proc.returncode}: {output.strip()[-2000:]}")
    logs = sorted(workdir.glob("rpr-run-*/plant.log"))
    if len(logs) != 1:
        raise BenchError(f"expected one plant log below {workdir}, found {len(logs)}")
    return plant_summary(logs[0].read_text()), output


def plant_summary(log: str) -> dict[str, float]:
    """The figures of the plant's final "finished (...): N steps, W s wall (X ms/step) ..." line."""
    lines = [line for line in log.splitlines() if _SUMMARY.search(line)]
    if not lines:
        raise BenchError(f"the plant log has no summary line: {log.strip()[-500:]}")
    match = _SUMMARY.search(lines[-1])
    summary: dict[str, float] = {"steps": int(match["steps"]), "wall": float(match["wall"]),
                                 "ms_per_step": float(match["ms_per_step"])}
    summary.update({name: int(value) for name, value in _COUNTER.findall(lines[-1])})
    summary.update({name.replace(" ", "_") + "_us": float(value) for name, value in _LOOP_FIGURE.findall(lines[-1])})
    return summary


# ---------------------------------------------------------------------------
# Ping-pong
# ---------------------------------------------------------------------------

def pong(cpu: int | None) -> int:
    """The echo process (on CPU ``cpu`` if given): republish every ping on the pong topic until SIGINT."""
    if cpu is not None:
        pin_to_cpu(cpu)
    rclpy.init()
    node = rclpy.create_node("bench_pong")
    publisher = node.create_publisher(JointState, PONG_TOPIC, STEP_QOS)
    node.create_subscription(JointState, PING_TOPIC, publisher.publish, LATEST_QOS, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=RETRY_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _wait(executor: Executor, done: Callable[[], bool], timeout: float, slice_s: float | None = None) -> bool:
    """Spin ``executor`` until done() or ``timeout`` [s], waking at least every ``slice_s``; whether done()."""
    end = time.monotonic() + timeout
    while not done():
        left = end - time.monotonic()
        if left <= 0.0:
            return False
        executor.spin_once(timeout_sec=left if slice_s is None else min(left, slice_s))
    return True


def pingpong_rtt(count: int, warmup: int, domain: int, period_ns: int | None = None) -> np.ndarray:
    """Round-trip times [ns] of ``count`` pings after ``warmup`` ones, against a pong subprocess.

    Back to back, or with ``period_ns`` one ping at each multiple of the
    period (an absolute schedule, sleeping in between, like the realtime plant).
    The floor is measured the way rpr-run runs the nodes: the messages travel
    as CDR bytes like the loop's critical topics (the pong returns the bytes
    it received), both processes spin the nodes' executor (rclpy's
    EventsExecutor, with spin_once), the pings hold the plant's default CPU
    wake-up latency request, and the ping and the pong processes run on the
    CPUs of the plant and the controller (:func:`rpr_analysis.run.node_cpus`).
    """
    cpus = node_cpus()
    affinity = os.sched_getaffinity(0)
    pong_cpu = ["--pong-cpu", str(cpus["controller"])] if cpus else []
    child = subprocess.Popen([sys.executable, __file__, "--pong", *pong_cpu], stdin=subprocess.DEVNULL)
    try:
        if cpus:
            pin_to_cpu(cpus["plant"])
        with CpuLatencyRequest(DEFAULT_CPU_WAKEUP_LATENCY_US):
            return _pingpong_rtt(child, count, warmup, domain, period_ns)
    finally:
        stop_process(child)
        os.sched_setaffinity(0, affinity)  # the rpr-run started next must see every CPU


def _pingpong_rtt(child: subprocess.Popen, count: int, warmup: int, domain: int,
                  period_ns: int | None) -> np.ndarray:
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("bench_ping", context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    last = [-1]
    subscription = node.create_subscription(
        JointState, PONG_TOPIC, lambda data: last.__setitem__(0, stamp_from_cdr(data)), LATEST_QOS, raw=True)
    publisher = node.create_publisher(JointState, PING_TOPIC, STEP_QOS)
    vectors = np.random.default_rng(0).normal(size=(3, 5))
    samples = np.empty(count, dtype=np.int64)
    try:
        if not _wait(executor, lambda: child.poll() is not None or (
                publisher.get_subscription_count() >= 1 and subscription.get_publisher_count() >= 1),
                MATCH_TIMEOUT, RETRY_PERIOD) or child.poll() is not None:
            raise BenchError(f"the pong process was not discovered within {MATCH_TIMEOUT:g} s"
                             f" (exit code {child.poll()})")
        start = time.monotonic_ns()
        for i in range(warmup + count):
            if period_ns is not None:
                time.sleep(max(0, start + i * period_ns - time.monotonic_ns()) * 1e-9)
            msg = joint_state_cdr(i, *vectors)
            t0 = time.perf_counter_ns()
            publisher.publish(msg)
            if i < warmup:
                while not _wait(executor, lambda: last[0] == i, RETRY_PERIOD):
                    if time.perf_counter_ns() - t0 > MATCH_TIMEOUT * 1e9:
                        raise BenchError(f"warm-up ping {i} got no pong within {MATCH_TIMEOUT:g} s")
                    publisher.publish(msg)
                continue
            if not _wait(executor, lambda: last[0] == i, REPLY_TIMEOUT):
                raise BenchError(f"ping {i} got no pong within {REPLY_TIMEOUT:g} s")
            samples[i - warmup] = time.perf_counter_ns() - t0
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    return samples


# ---------------------------------------------------------------------------
# Lockstep
# ---------------------------------------------------------------------------

def lockstep_step_us(runs: int, domain: int, duration: float | None) -> float:
    """Median over ``runs`` lockstep runs of scenario 1 of the plant's wall time per step [us].

    ``duration`` [s] overrides the plant's only (the controller's ``duration``
    is the length of its motion: shortening it would change the trajectory).
    """
    per_step = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="rpr-bench-") as tmp:
            workdir = Path(tmp)
            proc = start_run(workdir, domain, {} if duration is None else {"duration": duration})
            per_step.append(finish_run(proc, workdir, 600.0)[0]["ms_per_step"] * 1e3)
    return float(np.median(per_step))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="200 round trips, one short run (smoke test)")
    parser.add_argument("--count", type=int, default=2000, help="timed round trips")
    parser.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--pong-cpu", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pong:
        return pong(args.pong_cpu)
    count, warmup, runs, duration = (200, 50, 1, 0.2) if args.quick else (args.count, 500, LOCKSTEP_RUNS, None)
    domain = bench_domain()
    try:
        rtt = pingpong_rtt(count, warmup, domain) / 1e3
        step = lockstep_step_us(runs, domain, duration)
    except BenchError as exc:
        print(f"ros_loop: error: {exc}", file=sys.stderr)
        return 1
    median = float(np.median(rtt))
    json.dump({"pingpong_rtt_us": round(median, 1),
               "pingpong_rtt_p99_us": round(float(np.percentile(rtt, 99)), 1),
               "pingpong_round_trips": count,
               "lockstep_step_us": round(step, 1),
               "lockstep_runs": runs,
               "lockstep_ratio": round(step / median, 2)}, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
