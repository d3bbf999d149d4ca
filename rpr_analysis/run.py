"""``rpr-run``: one scenario through the ROS 2 nodes, recorded, summarised.

Starts the recorder, the controller and the plant as three processes on a
private ROS domain with localhost-only discovery, with the scenario's
parameters written as ROS parameter files (the controller on a CPU of its
own, the plant and the recorder on another, the recorder at the lowest
priority in realtime: see :func:`node_cpus`, RECORDER_NICENESS), the plant
once the recorder has matched the controller's topics; shows the simulated
time while the run goes on; stops the recorder when the plant has finished;
and prints where the bag is and a one-screen summary computed from the bag.

rpr-run follows the nodes through their events (:mod:`rpr_interfaces.contract`),
never their log text: each node's standard output goes to
``<node>.events.jsonl`` and its standard error (its log) to ``<node>.log``
in the run's work directory.  It waits for the recorder's ``matched`` events,
shows the plant's ``progress`` and takes the plant's counters from its
``finished`` event; an error quotes the last lines of the node's log.  This
module does not import rclpy.

Concurrent runs on one machine never share a domain: a run holds an
exclusive ``flock`` on ``/tmp/rpr-run-domain-<N>.lock`` for as long as it
(or any of its nodes, which inherit the lock) lives, and picks its domain
among the free ones in a random order.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from rpr_analysis.bagio import BagError, RecordedRun, read_bag
from rpr_analysis.cli import Progress, default_bag_path, fail
from rpr_analysis.metrics import compute_metrics
from rpr_analysis.scenarios import (
    ConfigError,
    Scenario,
    config_dir,
    inconsistency_warning,
    load_manipulator,
    load_scenario,
    node_parameters,
    read_yaml,
    recorded_crossing_times,
    recorded_thesis,
    recording_metadata,
    ros_parameter_file,
)
from rpr_analysis.tables import format_summary
from rpr_interfaces.contract import (
    EVENT_FINISHED,
    EVENT_MATCHED,
    EVENT_PROGRESS,
    ContractError,
    Event,
    parse_event,
)
from rpr_interfaces.topics import (
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_TRACKING_ERROR,
)

__all__ = [
    "CONTROLLER_TOPICS",
    "DOMAIN_IDS",
    "FASTDDS_PROFILES_FILE",
    "FASTDDS_PROFILES_VARIABLE",
    "NODES",
    "NODE_MODULES",
    "RECORDER_NICENESS",
    "DomainError",
    "DomainLease",
    "RunError",
    "RunPlan",
    "allocate_domain",
    "build_parser",
    "check_complete",
    "check_params_file",
    "domain_lock_path",
    "events_path",
    "execute",
    "launch_prefix",
    "main",
    "node_cpus",
    "node_setup",
    "pin_to_cpu",
    "prepare",
    "read_events",
    "recorder_matched_topics",
    "stop_process",
]

PROG = "rpr-run"
NODES = ("recorder", "controller", "plant")
"""Started in this order; the plant once the recorder has matched the controller's topics."""
CONTROLLER_TOPICS = (
    TOPIC_EFFORT_COMMANDS,
    TOPIC_DESIRED_POSE,
    TOPIC_TRACKING_ERROR,
    TOPIC_DIAGNOSTICS,
)
NODE_MODULES = {
    "plant": "rpr_plant.plant_node",
    "controller": "rpr_control.controller_node",
    "recorder": "rpr_analysis.record",
}
FASTDDS_PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
FASTDDS_PROFILES_FILE = "fastdds.xml"
"""config/fastdds.xml: 0.1 s heartbeats, so the nodes' exit-time acknowledgement waits are short."""
STOP_TIMEOUT = 30.0
"""Wall seconds a node may take to stop after SIGINT before it is killed."""
RECORDER_NICENESS: dict[str, int] = {"lockstep": 0, "realtime": 19}
"""Scheduling niceness of the recorder by the plant's mode: 19 in realtime, where it records in
the loop's idle time, 0 in lockstep, whose loop has no idle time (see docs/performance.md)."""
EVENTS_POLL = 0.02
"""Period [s] at which rpr-run reads the recorder's events while it waits for its matches."""
RUN_POLL = 0.05
"""Period [s] at which rpr-run checks its nodes and shows the plant's progress during the run."""


def node_cpus(allowed: Collection[int] | None = None) -> dict[str, int]:
    """The CPU each node is pinned to: the plant and the recorder on one, the controller alone.

    The controller's answer is the loop's critical path, so it gets the
    second CPU this process may use to itself (see docs/performance.md);
    ``allowed`` defaults to this process's affinity; with fewer than two CPUs
    nothing is pinned (empty).
    """
    cpus = sorted(os.sched_getaffinity(0) if allowed is None else allowed)
    if len(cpus) < 2:
        return {}
    return {"plant": cpus[0], "controller": cpus[1], "recorder": cpus[0]}


def launch_prefix(node: str, cpus: Mapping[str, int], mode: str = "lockstep") -> str | None:
    """The command prefix that places ``node`` as :func:`node_setup` does (for a launch file).

    None if there is nothing to place.
    """
    parts = [f"taskset -c {cpus[node]}"] if node in cpus else []
    if node == "recorder" and RECORDER_NICENESS[mode]:
        parts.append(f"nice -n {RECORDER_NICENESS[mode]}")
    return " ".join(parts) or None


def pin_to_cpu(cpu: int) -> None:
    """Restrict the calling process (and the children it starts later) to one CPU."""
    os.sched_setaffinity(0, {cpu})


class RunError(RuntimeError):
    """The run could not be completed; the text says why."""


DOMAIN_IDS = range(1, 102)
"""Domain ids a run picks from: 0 is the default of every other ROS program, and above 101
the DDS ports of a domain reach into the Linux ephemeral port range."""
LOCK_DIR = Path("/tmp")
"""Where the lock files live: one place for every user and TMPDIR of the machine."""


class DomainError(RuntimeError):
    """No ROS domain could be locked for this run; the text says why."""


def domain_lock_path(domain: int) -> Path:
    """The lock file of a ROS domain id."""
    return LOCK_DIR / f"rpr-run-domain-{domain}.lock"


def _lock(domain: int) -> int | None:
    """An open descriptor holding the exclusive flock of ``domain``; None if it is taken."""
    path = domain_lock_path(domain)
    try:
        try:
            fd = os.open(path, os.O_RDONLY)
        except FileNotFoundError:
            fd = os.open(path, os.O_RDONLY | os.O_CREAT, 0o644)
    except OSError:
        return None  # e.g. another user's lock file that this user may not open
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


class DomainLease:
    """A ROS domain id held for a run: the exclusive flock of its lock file.

    A context manager; leaving it releases the lock.  The kernel releases it
    too when the process ends, however it ends, unless a node process that
    was handed ``fd`` (``pass_fds``) still runs on the domain.
    """

    def __init__(self, domain: int, fd: int) -> None:
        self.domain = domain
        self.fd = fd

    def release(self) -> None:
        """Unlock and close (idempotent)."""
        if self.fd >= 0:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = -1

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def allocate_domain(
    requested: int | None = None, candidates: Iterable[int] | None = None
) -> DomainLease:
    """Lock a ROS domain id for one run: ``requested``, or the first free one of ``candidates``.

    ``candidates`` defaults to :data:`DOMAIN_IDS` in a random order, so that
    runs starting together rarely try the same ids.  DomainError if
    ``requested`` is held by another run, or if every candidate is.
    """
    if requested is not None:
        fd = _lock(requested)
        if fd is None:
            raise DomainError(
                f"ROS domain {requested} is in use by another rpr-run "
                f"({domain_lock_path(requested)} is locked); choose another "
                f"--domain-id or leave it out"
            )
        return DomainLease(requested, fd)
    order = random.sample(DOMAIN_IDS, len(DOMAIN_IDS)) if candidates is None else candidates
    for domain in order:
        fd = _lock(domain)
        if fd is not None:
            return DomainLease(domain, fd)
    raise DomainError(
        f"every ROS domain id {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]} is in use by "
        f"another rpr-run (lock files {LOCK_DIR}/rpr-run-domain-*.lock)"
    )


def _ros_type(value: object) -> str:
    """The ROS parameter type a YAML value gets."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, list):
        return (_ros_type(value[0]) if value else "empty") + " array"
    return "string"


def check_params_file(path: Path, expected: dict[str, dict[str, object]]) -> None:
    """A --params file must be a ROS parameter file for our nodes; ConfigError otherwise.

    A value whose type differs from the one the scenario gives the same
    parameter is refused too: ROS would keep the first file's value silently.
    """
    data = read_yaml(path)
    for node, section in data.items():
        if node not in (*NODES, "/**"):
            raise ConfigError(f"{path}: unknown node {node!r}; accepted: {', '.join(NODES)}, /**")
        if (
            not isinstance(section, dict)
            or set(section) != {"ros__parameters"}
            or not isinstance(section["ros__parameters"], dict)
        ):
            raise ConfigError(f"{path}: {node} must hold exactly one mapping 'ros__parameters'")
        for key, value in section["ros__parameters"].items():
            for target in NODES if node == "/**" else (node,):
                known = expected.get(target, {})
                if key in known and _ros_type(value) != _ros_type(known[key]):
                    raise ConfigError(
                        f"{path}: {node}.{key}={value!r} is a {_ros_type(value)}, but the "
                        f"{target}'s {key} is a {_ros_type(known[key])} (e.g. {known[key]!r})"
                    )


@dataclass
class RunPlan:
    """What rpr-run starts: parameter files, bag path, environment."""

    scenario: Scenario
    bag: Path
    workdir: Path
    env: dict[str, str]
    extra_params: Path | None
    inherited_fds: tuple[int, ...] = ()
    """Descriptors the nodes inherit: the domain lock, held until the last of them ends."""
    cpus: dict[str, int] = field(default_factory=dict)
    """The CPU of each pinned node (:func:`node_cpus`); empty: none is pinned."""
    mode: str = "lockstep"
    """The plant's mode, lockstep or realtime: it sets the recorder's niceness."""

    def command(self, node: str) -> list[str]:
        """The command line that starts ``node`` with its parameter files."""
        files = ["--params-file", str(self.workdir / f"{node}.yaml")]
        if self.extra_params is not None:
            files += ["--params-file", str(self.extra_params)]
        return [sys.executable, "-m", NODE_MODULES[node], "--ros-args", *files]


def prepare(
    scenario: Scenario,
    bag: Path,
    realtime: bool,
    domain: int,
    extra_params: Path | None,
    inherited_fds: tuple[int, ...] = (),
    pin: bool = True,
) -> RunPlan:
    """Write the three parameter files into a fresh temporary directory.

    ``pin``: pin the loop's nodes to their CPUs (:func:`node_cpus`).
    """
    plant = load_manipulator()
    params = node_parameters(scenario, plant, realtime)
    limits = ",".join(repr(v) for v in scenario.controller.effort_limits)
    params["recorder"] = {
        "bag": str(bag),
        "custom_data": [
            f"scenario={scenario.id}",
            f"mode={'realtime' if realtime else 'lockstep'}",
            f"saturate={'true' if scenario.controller.saturate else 'false'}",
            f"effort_limits={limits}",
            *(f"{k}={v}" for k, v in recording_metadata(scenario, plant).items()),
        ],
    }
    workdir = Path(tempfile.mkdtemp(prefix="rpr-run-"))
    for node in NODES:
        (workdir / f"{node}.yaml").write_text(ros_parameter_file(node, params[node]))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault(FASTDDS_PROFILES_VARIABLE, str(config_dir() / FASTDDS_PROFILES_FILE))
    return RunPlan(
        scenario,
        bag,
        workdir,
        env,
        extra_params,
        inherited_fds,
        node_cpus() if pin else {},
        "realtime" if realtime else "lockstep",
    )


def node_setup(node: str, cpus: Mapping[str, int], mode: str) -> Callable[[], None]:
    """What runs in a node's child process before exec: the recorder's niceness, a node's CPU.

    ``mode``: the plant's, lockstep or realtime (see RECORDER_NICENESS).
    """

    def place() -> None:
        if node == "recorder":
            os.nice(RECORDER_NICENESS[mode])
        if node in cpus:
            pin_to_cpu(cpus[node])

    return place


def stop_process(proc: subprocess.Popen, timeout: float = STOP_TIMEOUT) -> int:
    """SIGINT a child, wait, kill if it does not stop; returns its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def events_path(workdir: Path, node: str) -> Path:
    """The file that takes a node's standard output, its events."""
    return workdir / f"{node}.events.jsonl"


def read_events(path: Path) -> list[Event]:
    """The events a node has written into ``path`` so far, in order ([] if there is no file yet).

    Only complete lines count: the node may be writing the last one.
    RunError for an event that does not follow the contract.
    """
    try:
        lines = path.read_text().split("\n")[:-1]
    except FileNotFoundError:
        return []
    try:
        return [event for event in map(parse_event, lines) if event is not None]
    except ContractError as exc:
        raise RunError(f"{path} holds an event that breaks the contract: {exc}") from None


def recorder_matched_topics(events: Path) -> set[str]:
    """The topics whose first publisher the recorder writing its events into ``events`` matched."""
    return {e["topic"] for e in read_events(events) if e.kind == EVENT_MATCHED}


def execute(plan: RunPlan, timeout: float, progress: Progress | None) -> tuple[float, Event]:
    """Run the three nodes; returns the run's wall time [s] and the plant's finished event.

    RunError on failure.  The progress comes from the plant's events, not from
    /clock: a /clock subscriber slows the loop (see docs/performance.md).
    """
    procs: dict[str, subprocess.Popen] = {}
    logs = {node: open(plan.workdir / f"{node}.log", "w+") for node in NODES}
    events = {node: events_path(plan.workdir, node) for node in NODES}
    try:
        for node in NODES:
            # the run starts once the recorder records what the controller sends
            if node == "plant":
                _wait_for_recorder(procs, logs, events["recorder"], timeout)
            with open(events[node], "w") as out:
                procs[node] = subprocess.Popen(
                    plan.command(node),
                    env=plan.env,
                    stdout=out,
                    stderr=logs[node],
                    stdin=subprocess.DEVNULL,
                    pass_fds=plan.inherited_fds,
                    preexec_fn=node_setup(node, plan.cpus, plan.mode),
                )
        started = time.monotonic()
        shown = 0
        while procs["plant"].poll() is None:
            time.sleep(RUN_POLL)
            if progress is not None:
                shown = _show_progress(progress, events["plant"], started, shown)
            for node in ("recorder", "controller"):
                if procs[node].poll() is not None:
                    raise RunError(
                        f"the {node} stopped early (exit code {procs[node].returncode}): "
                        + _tail(logs[node])
                    )
            if time.monotonic() - started > timeout:
                raise RunError(f"the run did not finish within {timeout:g} s of wall time")
        wall = time.monotonic() - started
        if progress is not None:
            _show_progress(progress, events["plant"], started, shown)
        if procs["recorder"].poll() is not None:
            raise RunError(
                f"the recorder stopped early (exit code {procs['recorder'].returncode}): "
                + _tail(logs["recorder"])
            )
        if procs["plant"].returncode != 0:
            raise RunError(
                f"the plant failed (exit code {procs['plant'].returncode}): " + _tail(logs["plant"])
            )
        stopping = time.monotonic()
        code = stop_process(procs["recorder"])
        if code < 0 and time.monotonic() - stopping < STOP_TIMEOUT:
            # It closes the bag on SIGINT, so a signal exit that stop_process did not cause means
            # something else killed it -- possibly just before the plant finished.
            raise RunError(
                f"the recorder stopped early (exit code {code}): " + _tail(logs["recorder"])
            )
        if code != 0:
            raise RunError(f"the recorder did not close the bag cleanly: {_tail(logs['recorder'])}")
        return wall, _finished_event(events["plant"], logs["plant"])
    finally:
        for node in ("plant", "controller", "recorder"):  # the recorder last: it keeps the rest
            if node in procs:
                stop_process(procs[node])
        if progress is not None:
            progress.close()
        for fh in logs.values():
            fh.close()


def _show_progress(progress: Progress, plant_events: Path, started: float, shown: int) -> int:
    """Show the plant's newest progress event if it emitted any after the first ``shown``.

    Returns how many progress events it has emitted so far.
    """
    times = [e["sim_time"] for e in read_events(plant_events) if e.kind == EVENT_PROGRESS]
    if len(times) > shown:
        now = time.monotonic()
        progress.update(now, float(times[-1]), f"wall {now - started:6.1f} s")
    return len(times)


def _wait_for_recorder(
    procs: Mapping[str, subprocess.Popen],
    logs: Mapping[str, TextIO],
    recorder_events: Path,
    timeout: float,
) -> None:
    """Wait until the recorder has matched a publisher on each of CONTROLLER_TOPICS, or RunError.

    The plant waits for the recorder's reader of /joint_states, but nothing
    else waits for the recorder to discover the controller: on a loaded
    machine a short lockstep run could end first, and its bag would lack
    the controller's topics.
    """
    end = time.monotonic() + timeout
    while True:
        waiting = set(CONTROLLER_TOPICS) - recorder_matched_topics(recorder_events)
        if not waiting:
            return
        for node, proc in procs.items():
            if proc.poll() is not None:
                raise RunError(
                    f"the {node} stopped early (exit code {proc.returncode}): " + _tail(logs[node])
                )
        if time.monotonic() > end:
            raise RunError(
                f"the recorder matched no publisher on {', '.join(sorted(waiting))} "
                f"within {timeout:g} s"
            )
        time.sleep(EVENTS_POLL)


def _finished_event(plant_events: Path, plant_log: TextIO) -> Event:
    """The plant's finished event; RunError if it emitted none."""
    for event in reversed(read_events(plant_events)):
        if event.kind == EVENT_FINISHED:
            return event
    raise RunError("the plant ended without its finished event: " + _tail(plant_log))


def check_complete(recorded: RecordedRun, finished: Event, realtime: bool) -> None:
    """In lockstep the bag must hold every state the plant published, each answered, or RunError."""
    published = finished["published"]
    if realtime:
        return
    if len(recorded.series.t) != published:
        raise RunError(
            f"the bag holds {len(recorded.series.t)} complete control steps, but the plant "
            f"published {published} states: messages were lost"
        )


def _tail(fh: TextIO, lines: int = 3) -> str:
    """The last lines a node printed, on one line."""
    fh.flush()
    fh.seek(0)
    text = [line.strip() for line in fh.read().splitlines() if line.strip()]
    return " | ".join(text[-lines:]) if text else "(no output)"


def build_parser() -> argparse.ArgumentParser:
    """The ``rpr-run`` command line."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Run one scenario through the ROS 2 plant and controller nodes, record every "
        "topic to a rosbag2 (MCAP) bag and print a summary.",
    )
    parser.add_argument(
        "--scenario",
        required=True,
        help="scenario id of config/scenarios.yaml (1..12, inconsistent, inconsistent-saturated)",
    )
    parser.add_argument(
        "--bag",
        type=Path,
        metavar="DIR",
        help="bag directory to create (default bags/<scenario>-<UTC time>)",
    )
    parser.add_argument(
        "--params",
        type=Path,
        metavar="FILE",
        help="extra ROS parameter file "
        "(plant: / controller: / recorder: ros__parameters) applied after the scenario's",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="plant steps on a 1 kHz wall clock instead of lockstep",
    )
    parser.add_argument(
        "--scenarios-file",
        type=Path,
        metavar="FILE",
        help="scenario file instead of config/scenarios.yaml",
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        metavar="N",
        help="ROS domain id (default: a free one "
        f"of {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]}, locked for the run so that concurrent "
        "runs never share it)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=600.0,
        metavar="S",
        help="wall-time limit of the run [s] (default 600)",
    )
    parser.add_argument(
        "--no-pinning",
        action="store_true",
        help="let the nodes run on any CPU (default: the "
        "controller alone on the second CPU, the plant and the recorder on the first)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rpr-run``; ``argv`` without the program name; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, args.scenarios_file)
        if args.params is not None:
            check_params_file(
                args.params, node_parameters(scenario, load_manipulator(), args.realtime)
            )
    except ConfigError as exc:
        return fail(PROG, str(exc))
    warning = inconsistency_warning(scenario, load_manipulator())
    if warning is not None:
        print(f"{PROG}: warning: {warning}", file=sys.stderr)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        return fail(PROG, f"--domain-id={args.domain_id} is outside the accepted range [0, 232]")
    bag = args.bag if args.bag is not None else default_bag_path(scenario.id)
    if bag.exists():
        return fail(PROG, f"bag directory {bag} already exists; choose another --bag")
    bag.parent.mkdir(parents=True, exist_ok=True)
    try:
        lease = allocate_domain(args.domain_id)
    except DomainError as exc:
        return fail(PROG, str(exc), 2 if args.domain_id is not None else 1)
    with lease:
        plan = prepare(
            scenario,
            bag,
            args.realtime,
            lease.domain,
            args.params,
            (lease.fd,),
            pin=not args.no_pinning,
        )
        progress = None if args.quiet else Progress("simulated", scenario.duration)
        print(
            f"rpr-run: scenario {scenario.id}, {'realtime' if args.realtime else 'lockstep'}, "
            f"ROS domain {lease.domain}, bag {bag}",
            file=sys.stderr,
        )
        signal.signal(
            signal.SIGTERM, signal.default_int_handler
        )  # SIGTERM stops the nodes like Ctrl-C
        try:
            wall, plant_summary = execute(plan, args.timeout, progress)
            recorded = read_bag(bag)
            check_complete(recorded, plant_summary, args.realtime)
        except KeyboardInterrupt:
            return fail(
                PROG, "interrupted; the bag holds what was recorded up to the interrupt", 130
            )
        except (RunError, BagError) as exc:
            return fail(PROG, f"{exc} (node logs and events in {plan.workdir})", 1)
    custom = recorded.custom_data
    result = {
        "id": scenario.id,
        **compute_metrics(recorded.series, recorded_crossing_times(custom)),
    }
    size = sum(f.stat().st_size for f in bag.iterdir() if f.is_file())
    print(
        f"bag: {bag}  ({size / 1e6:.2f} MB; "
        + ", ".join(f"{topic} {count}" for topic, count in sorted(recorded.counts.items()))
        + ")"
    )
    steps = len(recorded.series.t)
    simulated = float(recorded.series.t[-1]) if steps else 0.0
    print(
        f"run: {steps} control steps, {simulated:g} s simulated in {wall:.2f} s wall "
        f"(simulated/wall = {simulated / wall:.2f}, start-up and shut-down included)"
    )
    print(
        "plant: "
        + ", ".join(
            f"{key} {plant_summary[key]}"
            for key in ("steps", "rejected", "stale", "late", "missing", "timeouts")
        )
    )
    if recorded.unanswered:
        print(
            f"controller: {recorded.unanswered} states left unanswered "
            "(realtime: it answers the newest)"
        )
    print(format_summary(result, scenario.dt, recorded_thesis(custom)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
