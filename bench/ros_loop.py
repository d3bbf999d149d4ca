"""Round trip of a bare rclpy ping-pong between two processes against one lockstep step.

Prints one JSON object: the median and p99 round trip [us] of a JointState
(5 joints, position, velocity and effort filled like /joint_states, as CDR
bytes) sent by this process and echoed by a second one on the nodes' QoS
(publishers ``STEP_QOS``, readers ``LATEST_QOS``), the wall time of one
control step of ``rpr-run --scenario 1`` in lockstep with the recorder on
(the plant's own wall time per step from its ``finished`` event, median of
three runs), and their ratio.

Between the two it measures the loop's messages alone
(``lockstep_transport_us``): a lockstep in which this process publishes
what the plant publishes per step and a second one answers with what the
controller publishes, with the recorder recording all of it, but nobody
integrates or evaluates a law.  The ping-pong and that loop run in the
machine state rpr-run gives the nodes (see :func:`pingpong_rtt`).

Everything runs on one private ROS domain (``ROS_DOMAIN_ID`` of the
environment if set) with localhost-only discovery and rpr-run's Fast DDS
profile.  ``--quick`` runs 200 round trips and steps and one 0.2 s run (for
the test suite).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from rpr_analysis.run import (
    FASTDDS_PROFILES_FILE,
    FASTDDS_PROFILES_VARIABLE,
    allocate_domain,
    events_path,
    node_cpus,
    node_setup,
    pin_to_cpu,
    recorder_matched_topics,
    stop_process,
)
from rpr_analysis.scenarios import config_dir, read_yaml
from rpr_interfaces import topics
from rpr_interfaces.cdr import (
    clock_cdr,
    diagnostics_cdr,
    effort_command_cdr,
    joint_state_cdr,
    marker_array_cdr,
    pose_cdr,
    stamp_from_cdr,
    vector3_cdr,
)
from rpr_interfaces.contract import EVENT_FINISHED, OK, ContractError, parse_event
from rpr_interfaces.qos import LATCHED_QOS, LATEST_QOS, STEP_QOS
from rpr_interfaces.realtime import CpuLatencyRequest
from rpr_interfaces.topics import TOPIC_TRUE_JOINT_STATES, TOPIC_TYPES
from rpr_plant.markers import (
    DEFAULT_MARKERS_RATE,
    desired_path_markers,
    desired_pose_markers,
    marker_interval,
    plant_markers,
)
from rpr_plant.model import ManipulatorParams
from rpr_plant.plant_parameters import (
    DEFAULT_CPU_WAKEUP_LATENCY_US,
    DEFAULT_INITIAL_Q,
    DEFAULT_MARKERS_EPS,
)
from rpr_plant.stepping import DIAGNOSTICS_EVERY

PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"
RPR_RUN = str(Path(sys.executable).with_name("rpr-run"))
SCENARIO = "1"
MARKERS_EVERY = marker_interval(DEFAULT_MARKERS_RATE, 1e-3)
"""Steps between two marker messages of the nodes at their default rate."""
LOCKSTEP_RUNS = 3
MATCH_TIMEOUT = 30.0
"""Wall seconds allowed for the two ping-pong processes to discover each other."""
REPLY_TIMEOUT = 5.0
"""Wall seconds a timed ping may wait for its pong."""
RETRY_PERIOD = 0.2
"""Wall seconds after which an unanswered warm-up ping is sent again (discovery may lag)."""

PLANT_COUNTERS = ("rejected", "stale", "late", "missing", "timeouts", "overruns")
"""The incident counters of the plant's ``finished`` event."""
PLANT_LOOP_FIGURES = ("latency_p50", "latency_p99", "jitter_p99")
"""The realtime loop figures [us] of the plant's ``finished`` event (realtime runs only)."""


class BenchError(RuntimeError):
    """A measurement could not be taken; the text says why."""


# ---------------------------------------------------------------------------
# Shared with bench/realtime.py: domain, rpr-run, the plant's figures
# ---------------------------------------------------------------------------


def bench_domain() -> int:
    """A ROS domain that no rpr-run or test holds right now (rpr-run's lock files).

    Not held: rpr-run locks it itself.  Also exports it with localhost-only
    discovery and, unless one is set, rpr-run's Fast DDS profile, for this
    process and its children.
    """
    with allocate_domain() as lease:
        domain = lease.domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault(FASTDDS_PROFILES_VARIABLE, str(config_dir() / FASTDDS_PROFILES_FILE))
    return domain


LONG_SCENARIO = "bench-long"
"""The scenario of a run longer than 1 s (:func:`long_scenarios_file`)."""


def long_scenarios_file(workdir: Path, duration: float) -> Path:
    """A scenarios file with :data:`LONG_SCENARIO`: ``duration`` [s] on the first 0.3 m of the path.

    Both nodes share one timing, and the thesis' time laws hold at 1 s only,
    so a longer run is a cubic on a shorter line, away from the singularity.
    """
    data = read_yaml(config_dir() / "scenarios.yaml")
    defaults = dict(data["defaults"], duration=duration, trajectory="cubic")
    defaults["path"] = dict(defaults["path"], length=0.3)
    path = workdir / "scenarios.yaml"
    path.write_text(yaml.safe_dump({"defaults": defaults, "scenarios": {LONG_SCENARIO: {}}}))
    return path


def start_run(
    workdir: Path,
    domain: int,
    duration: float | None = None,
    realtime: bool = False,
    timeout: float = 600.0,
) -> subprocess.Popen:
    """Start ``rpr-run --scenario 1`` with its bag, logs and parameter files below ``workdir``.

    ``duration`` [s]: instead, a run of that length (:func:`long_scenarios_file`).
    rpr-run's node logs land in ``workdir/rpr-run-*`` (its TMPDIR).
    """
    scenario = ["--scenario", SCENARIO]
    if duration is not None:
        scenario = [
            "--scenarios-file",
            str(long_scenarios_file(workdir, duration)),
            "--scenario",
            LONG_SCENARIO,
        ]
    command = [
        RPR_RUN,
        *scenario,
        "--bag",
        str(workdir / "bag"),
        "--quiet",
        "--keep-logs",
        "--domain-id",
        str(domain),
        "--timeout",
        f"{timeout:g}",
    ]
    if realtime:
        command.append("--realtime")
    out = open(workdir / "rpr-run.out", "w")
    try:
        return subprocess.Popen(
            command,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=dict(os.environ, TMPDIR=str(workdir)),
        )
    finally:
        out.close()


def finish_run(
    proc: subprocess.Popen, workdir: Path, timeout: float
) -> tuple[dict[str, float], str]:
    """Wait for a run of :func:`start_run`; the plant's figures and what rpr-run printed.

    The figures are those of :func:`plant_summary`.  BenchError if rpr-run
    fails or the plant emitted no ``finished`` event.
    """
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        stop_process(proc)
        raise BenchError(f"rpr-run did not finish within {timeout:g} s") from None
    output = (workdir / "rpr-run.out").read_text()
    if proc.returncode != 0:
        raise BenchError(f"rpr-run exited with {proc.returncode}: {output.strip()[-2000:]}")
    logs = sorted(workdir.glob(f"rpr-run-*/{events_path(Path(), 'plant')}"))
    if len(logs) != 1:
        raise BenchError(f"expected one plant events file below {workdir}, found {len(logs)}")
    return plant_summary(logs[0].read_text()), output


def plant_summary(log: str) -> dict[str, float]:
    """The figures of the plant's last ``finished`` event in its events output ``log``.

    Returns steps, wall [s], ms_per_step (wall time per step [ms]), the
    counters :data:`PLANT_COUNTERS` and, in realtime, the loop figures
    :data:`PLANT_LOOP_FIGURES` with an ``_us`` suffix (those it has).

    Raises
    ------
    BenchError
        If the log holds no ``finished`` event, or a malformed event.
    """
    try:
        events = [e for e in map(parse_event, log.splitlines()) if e is not None]
    except ContractError as exc:
        raise BenchError(f"the plant log holds a malformed event: {exc}") from None
    finished = [e for e in events if e.kind == EVENT_FINISHED]
    if not finished:
        raise BenchError(f"the plant log has no finished event: {log.strip()[-500:]}")
    event = finished[-1]
    summary: dict[str, float] = {
        "steps": int(event["steps"]),
        "wall": float(event["wall"]),
        "ms_per_step": float(event["wall"]) / max(int(event["steps"]), 1) * 1e3,
    }
    summary.update({name: int(event[name]) for name in PLANT_COUNTERS})
    summary.update(
        {f"{name}_us": float(event[name]) for name in PLANT_LOOP_FIGURES if name in event.fields}
    )
    return summary


# ---------------------------------------------------------------------------
# Echo processes
# ---------------------------------------------------------------------------


def serve(name: str, cpu: int | None, setup: Callable[[Node], None]) -> int:
    """Run an echo process until SIGINT: a node ``name`` that ``setup(node)`` equips.

    The process is pinned to CPU ``cpu`` if given.  Returns its exit code, 0.
    """
    if cpu is not None:
        pin_to_cpu(cpu)
    rclpy.init()
    node = rclpy.create_node(name)
    setup(node)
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


def pong(node: Node) -> None:
    """The ping-pong's echo: republish every ping, as it came, on the pong topic."""
    publisher = node.create_publisher(JointState, PONG_TOPIC, STEP_QOS)
    node.create_subscription(JointState, PING_TOPIC, publisher.publish, LATEST_QOS, raw=True)


def controller_messages(node: Node) -> None:
    """The controller's messages without its law: its answer to each /joint_states, in order.

    /effort_commands with the state's stamp first, then /platform/desired_pose,
    /controller/tracking_error, /controller/singularity_distance, /diagnostics
    and every MARKERS_EVERY steps /controller/markers, encoded like
    rpr_control.controller_node does (fixed values of the same sizes; the
    desired path once at the start).
    """
    command = node.create_publisher(JointState, topics.TOPIC_EFFORT_COMMANDS, STEP_QOS)
    desired = node.create_publisher(PoseStamped, topics.TOPIC_DESIRED_POSE, STEP_QOS)
    error = node.create_publisher(Vector3Stamped, topics.TOPIC_TRACKING_ERROR, STEP_QOS)
    distance = node.create_publisher(Vector3Stamped, topics.TOPIC_SINGULARITY_DISTANCE, STEP_QOS)
    diagnostics = node.create_publisher(DiagnosticArray, topics.TOPIC_DIAGNOSTICS, STEP_QOS)
    markers = node.create_publisher(MarkerArray, topics.TOPIC_CONTROLLER_MARKERS, STEP_QOS)
    path = node.create_publisher(MarkerArray, topics.TOPIC_CONTROLLER_MARKERS, LATCHED_QOS)
    values = np.array([0.1, 0.2, 0.3])
    x_d = np.array([0.8, 0.9, 5.5])
    path.publish(marker_array_cdr(0, desired_path_markers(np.linspace(x_d, x_d - 0.5, 201))))
    model = ManipulatorParams()

    def answer(state: bytes) -> None:
        ns = stamp_from_cdr(state)
        command.publish(effort_command_cdr(ns, values))
        desired.publish(pose_cdr(ns, values))
        error.publish(vector3_cdr(ns, values))
        distance.publish(vector3_cdr(ns, values))
        if ns % MARKERS_EVERY == 0:
            markers.publish(marker_array_cdr(ns, desired_pose_markers(model, x_d)))
        diagnostics.publish(
            diagnostics_cdr(
                ns,
                "controller",
                OK,
                "regular",
                {
                    "mode": 0,
                    "singularity_distance": repr(0.1),
                    "saturated": "",
                    "demanded": ",".join(repr(v) for v in values),
                    "nonfinite_count": 0,
                },
            )
        )

    node.create_subscription(JointState, topics.TOPIC_JOINT_STATES, answer, LATEST_QOS, raw=True)


ECHOES: dict[str, Callable[[Node], None]] = {"pong": pong, "controller": controller_messages}
"""The echo processes this script starts as ``--echo NAME`` (node ``bench_NAME``)."""


@contextmanager
def loop_machine_state(echo: str) -> Iterator[subprocess.Popen]:
    """The echo process ``echo`` started and this process placed, as rpr-run places the nodes.

    Inside: this process on the plant's CPU holding the plant's CPU wake-up
    latency request, the echo on the controller's CPU
    (:func:`rpr_analysis.run.node_cpus`); yields the echo's process.
    """
    cpus = node_cpus()
    affinity = os.sched_getaffinity(0)
    echo_cpu = ["--echo-cpu", str(cpus["controller"])] if cpus else []
    child = subprocess.Popen(
        [sys.executable, __file__, "--echo", echo, *echo_cpu], stdin=subprocess.DEVNULL
    )
    try:
        if cpus:
            pin_to_cpu(cpus["plant"])
        with CpuLatencyRequest(DEFAULT_CPU_WAKEUP_LATENCY_US):
            yield child
    finally:
        stop_process(child)
        os.sched_setaffinity(0, affinity)  # the rpr-run started next must see every CPU


def _wait(
    executor: Executor, done: Callable[[], bool], timeout: float, slice_s: float | None = None
) -> bool:
    """Spin ``executor`` until done() or ``timeout`` [s]; whether done().

    Wakes at least every ``slice_s`` [s] when given.
    """
    end = time.monotonic() + timeout
    while not done():
        left = end - time.monotonic()
        if left <= 0.0:
            return False
        executor.spin_once(timeout_sec=left if slice_s is None else min(left, slice_s))
    return True


def timed_exchanges(
    children: Sequence[subprocess.Popen],
    domain: int,
    what: str,
    build: Callable[[Node], tuple[Callable[[int], None], Callable[[], int], Callable[[], bool]]],
    count: int,
    warmup: int,
    period_ns: int | None = None,
) -> np.ndarray:
    """Wall times [ns] of ``count`` exchanges with the processes ``children`` after ``warmup`` ones.

    build(node) creates this side's publishers and readers and returns
    (send, answered, matched): send(i) publishes exchange i (stamp i), answered()
    is the stamp of the newest answer and matched() whether everyone has
    discovered everyone.  Back to back, or with ``period_ns`` one exchange at
    each multiple of the period (an absolute schedule, sleeping in between,
    like the realtime plant).  An unanswered warm-up exchange is sent again
    (discovery may lag); ``what`` names the exchange in errors.
    """
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("bench_plant_side", context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    send, answered, matched = build(node)
    samples = np.empty(count, dtype=np.int64)
    try:

        def exited() -> bool:
            return any(child.poll() is not None for child in children)

        if (
            not _wait(executor, lambda: exited() or matched(), MATCH_TIMEOUT, RETRY_PERIOD)
            or exited()
        ):
            raise BenchError(
                f"the processes of the {what} exchange did not discover each other within "
                f"{MATCH_TIMEOUT:g} s (exit codes {[child.poll() for child in children]})"
            )
        start = time.monotonic_ns()
        for i in range(warmup + count):
            if period_ns is not None:
                time.sleep(max(0, start + i * period_ns - time.monotonic_ns()) * 1e-9)
            t0 = time.perf_counter_ns()
            send(i)
            if i < warmup:
                while not _wait(executor, lambda: answered() == i, RETRY_PERIOD):
                    if time.perf_counter_ns() - t0 > MATCH_TIMEOUT * 1e9:
                        raise BenchError(
                            f"warm-up {what} {i} got no answer within {MATCH_TIMEOUT:g} s"
                        )
                    send(i)
                continue
            if not _wait(executor, lambda: answered() == i, REPLY_TIMEOUT):
                raise BenchError(f"{what} {i} got no answer within {REPLY_TIMEOUT:g} s")
            samples[i - warmup] = time.perf_counter_ns() - t0
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    return samples


def _newest_stamp(node: Node, topic: str) -> tuple[object, Callable[[], int]]:
    """A raw reader of ``topic`` (the nodes' reader QoS) and a getter of its newest stamp.

    The getter returns the stamp [ns] of the newest message received, -1 before the first.
    """
    last = [-1]
    reader = node.create_subscription(
        JointState,
        topic,
        lambda data: last.__setitem__(0, stamp_from_cdr(data)),
        LATEST_QOS,
        raw=True,
    )
    return reader, lambda: last[0]


# ---------------------------------------------------------------------------
# Ping-pong
# ---------------------------------------------------------------------------


def pingpong_rtt(count: int, warmup: int, domain: int, period_ns: int | None = None) -> np.ndarray:
    """Round-trip times [ns] of ``count`` pings after ``warmup`` ones, against a pong subprocess.

    The floor is measured the way rpr-run runs the nodes: the messages travel
    as CDR bytes like the loop's critical topics (the pong returns the bytes
    it received), both processes spin the nodes' executor (rclpy's
    EventsExecutor, with spin_once), and they run in
    :func:`loop_machine_state`.  ``period_ns``: see :func:`timed_exchanges`.
    """
    vectors = np.random.default_rng(0).normal(size=(3, 5))
    pings = [
        joint_state_cdr(i, *vectors) for i in range(warmup + count)
    ]  # encoded before, not timed

    def build(node: Node) -> tuple[Callable[[int], None], Callable[[], int], Callable[[], bool]]:
        reader, answered = _newest_stamp(node, PONG_TOPIC)
        publisher = node.create_publisher(JointState, PING_TOPIC, STEP_QOS)
        return (
            lambda i: publisher.publish(pings[i]),
            answered,
            lambda: publisher.get_subscription_count() >= 1 and reader.get_publisher_count() >= 1,
        )

    with loop_machine_state("pong") as child:
        return timed_exchanges([child], domain, "ping", build, count, warmup, period_ns)


# ---------------------------------------------------------------------------
# The loop's messages alone
# ---------------------------------------------------------------------------


def lockstep_transport_steps(count: int, warmup: int, domain: int) -> np.ndarray:
    """Wall times [ns] of ``count`` lockstep steps without computation, after ``warmup`` ones.

    Each step this process publishes what the plant publishes (/joint_states,
    /clock, /platform/pose, /diagnostics every DIAGNOSTICS_EVERY steps and
    /platform/markers every MARKERS_EVERY, encoded like rpr_plant.plant_node
    does) and waits for the command that
    :func:`controller_messages` answers with; the recorder (rpr-record, placed
    as rpr-run places it) records every topic into a bag that is thrown away.
    Same topics, QoS, encodings and placement as ``rpr-run --scenario 1``,
    without RK4 and without the law; the encoding of each step's messages is
    timed, as it is part of the nodes' step.
    """
    vectors = np.random.default_rng(0).normal(size=(3, 5))
    model, q_drawn = ManipulatorParams(), np.array(DEFAULT_INITIAL_Q)

    def build(node: Node) -> tuple[Callable[[int], None], Callable[[], int], Callable[[], bool]]:
        reader, answered = _newest_stamp(node, topics.TOPIC_EFFORT_COMMANDS)
        state = node.create_publisher(JointState, topics.TOPIC_JOINT_STATES, STEP_QOS)
        clock = node.create_publisher(Clock, topics.TOPIC_CLOCK, STEP_QOS)
        pose = node.create_publisher(PoseStamped, topics.TOPIC_POSE, STEP_QOS)
        diagnostics = node.create_publisher(DiagnosticArray, topics.TOPIC_DIAGNOSTICS, STEP_QOS)
        markers = node.create_publisher(MarkerArray, topics.TOPIC_PLATFORM_MARKERS, STEP_QOS)

        def send(i: int) -> None:
            state.publish(joint_state_cdr(i, *vectors))
            clock.publish(clock_cdr(i))
            pose.publish(pose_cdr(i, vectors[0, :3]))
            if i % MARKERS_EVERY == 0:
                drawn = plant_markers(model, q_drawn, DEFAULT_MARKERS_EPS)
                markers.publish(marker_array_cdr(i, drawn))
            if i % DIAGNOSTICS_EVERY == 0:
                diagnostics.publish(
                    diagnostics_cdr(
                        i,
                        "plant",
                        OK,
                        "running",
                        {
                            "mode": "lockstep",
                            "step": i,
                            "sim_time": repr(i * 1e-3),
                            "rejected_commands": 0,
                            "late_commands": 0,
                            "missing_commands": 0,
                            "timeouts": 0,
                            "timeout_policy": "hold",
                            "last_timeout_latency": repr(0.0),
                        },
                    )
                )

        return (
            send,
            answered,
            lambda: (
                state.get_subscription_count() >= 2
                and reader.get_publisher_count() >= 1
                # a quiet plant publishes no true states
                and set(TOPIC_TYPES) - {TOPIC_TRUE_JOINT_STATES} <= recorder_matched_topics(log)
            ),
        )

    with tempfile.TemporaryDirectory(prefix="rpr-bench-") as tmp:
        log = Path(tmp) / "recorder.log"
        command = [
            sys.executable,
            "-m",
            "rpr_analysis.record",
            "--ros-args",
            "-p",
            f"bag:={Path(tmp) / 'bag'}",
        ]
        with open(log, "w") as out:
            recorder = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                preexec_fn=node_setup("recorder", node_cpus()),
            )
        try:
            with loop_machine_state("controller") as child:
                return timed_exchanges([child, recorder], domain, "step", build, count, warmup)
        finally:
            stop_process(recorder)


# ---------------------------------------------------------------------------
# Lockstep
# ---------------------------------------------------------------------------


def lockstep_step_us(runs: int, domain: int) -> float:
    """Median over ``runs`` lockstep runs of scenario 1 of the plant's wall time per step [us].

    Whole runs: both nodes share one timing (a plant-only duration is refused).
    """
    per_step = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="rpr-bench-") as tmp:
            workdir = Path(tmp)
            proc = start_run(workdir, domain)
            per_step.append(finish_run(proc, workdir, 600.0)[0]["ms_per_step"] * 1e3)
    return float(np.median(per_step))


def main(argv: list[str] | None = None) -> int:
    """Measure the floor, the loop's messages and the lockstep step; print them as JSON.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (``--quick``, ``--count``; the
        hidden ``--echo NAME`` and ``--echo-cpu`` run this script as an echo
        process).

    Returns
    -------
    int
        0, or 1 when a measurement could not be taken (the reason on stderr).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="200 round trips and steps, one run (smoke test)"
    )
    parser.add_argument(
        "--count", type=int, default=2000, help="timed round trips and message-only steps"
    )
    parser.add_argument("--echo", choices=sorted(ECHOES), help=argparse.SUPPRESS)
    parser.add_argument("--echo-cpu", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo:
        return serve(f"bench_{args.echo}", args.echo_cpu, ECHOES[args.echo])
    count, warmup, runs = (200, 50, 1) if args.quick else (args.count, 500, LOCKSTEP_RUNS)
    domain = bench_domain()
    try:
        rtt = pingpong_rtt(count, warmup, domain) / 1e3
        transport = lockstep_transport_steps(count, warmup, domain) / 1e3
        step = lockstep_step_us(runs, domain)
    except BenchError as exc:
        print(f"ros_loop: error: {exc}", file=sys.stderr)
        return 1
    median, transport_median = float(np.median(rtt)), float(np.median(transport))
    json.dump(
        {
            "pingpong_rtt_us": round(median, 1),
            "pingpong_rtt_p99_us": round(float(np.percentile(rtt, 99)), 1),
            "pingpong_round_trips": count,
            "lockstep_transport_us": round(transport_median, 1),
            "lockstep_transport_p99_us": round(float(np.percentile(transport, 99)), 1),
            "lockstep_transport_ratio": round(transport_median / median, 2),
            "lockstep_step_us": round(step, 1),
            "lockstep_runs": runs,
            "lockstep_ratio": round(step / median, 2),
        },
        sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
