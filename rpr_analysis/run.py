"""``rpr-run``: one scenario through the ROS 2 nodes, recorded, summarised.

Starts the recorder, the controller and the plant as three processes on a
private ROS domain with localhost-only discovery, with the scenario's
parameters written as ROS parameter files (the controller on a CPU of its
own, the plant and the recorder on another, the recorder at the lowest
priority in realtime: see :func:`node_cpus`, RECORDER_NICENESS), the plant
once the recorder has matched the controller's topics; shows the simulated
time while the run goes on; stops the recorder when the plant has finished;
and prints where the bag is and a one-screen summary computed from the bag.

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
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

from rpr_analysis.bagio import BagError, RecordedRun, read_bag
from rpr_analysis.metrics import compute_metrics
from rpr_analysis.record import MATCH_POLL, MATCHED_PREFIX
from rpr_analysis.scenarios import (
    ConfigError,
    Scenario,
    config_dir,
    load_manipulator,
    load_scenario,
    node_parameters,
    read_yaml,
    ros_parameter_file,
)
from rpr_analysis.tables import format_summary
from rpr_interfaces.topics import (
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_TRACKING_ERROR,
)
from rpr_interfaces.contract import EVENT_FINISHED, EVENT_PROGRESS, Event, parse_event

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
"""Scheduling niceness of the recorder, by the plant's mode.

Realtime, 19: the plant and the controller take the CPU first.  On 2 cores
the three nodes need about 1.7 of them in realtime.  At equal priority the
recorder delayed the control loop (late commands 64-77 %, median
state-to-command latency 1.3-1.5 ms, 2026-12-14); at niceness 19 it records
in the loop's idle time.  (SCHED_IDLE, tried 2026-12-15, cut the realtime
step jitter further; a test-suite run with it once lost the controller's
topics, which later also happened at niceness 19: rpr-run did not wait for
the recorder to discover the controller, see _wait_for_recorder.  With the
realtime plant under SCHED_FIFO, niceness 19 is enough.)

Lockstep, 0: a lockstep loop has no idle time to record in, and no deadline.
At niceness 19 the recorder fell 20-30 % behind the loop, and 8 s runs
lost 7-17 % of their messages (before the recorder's readers kept more than
the writers' 1000, see rpr_analysis.record.READER_QOS); at equal priority it
keeps pace (2 runs of 8 s: all 56089 messages, 0.54-0.67 ms per step
against 0.48-0.65, 2026-12-15)."""


def node_cpus(allowed: Collection[int] | None = None) -> dict[str, int]:
    """The CPU each node is pinned to: the plant and the recorder on the first CPU this process
    may use, the controller alone on the second.

    ``allowed`` defaults to this process's affinity; with fewer than two CPUs
    nothing is pinned (empty).  Measured on 2 cores (bench/realtime.py,
    2026-12-15):

    * the plant and the controller pinned, the recorder free: late commands
      2.6-4.3 % -> 1.2-2.6 %, median state-to-command latency 0.59-0.63 ->
      0.50-0.52 ms; lockstep about 10 % faster per step;
    * later, with the realtime plant integrating ahead, the recorder on the
      plant's CPU instead of free: late 0.7-0.9 % -> 0.4-0.7 %, latency p50
      0.45-0.47 -> 0.38-0.40 ms.  The controller's answer is the critical
      path, and a CPU the recorder never visits keeps the controller's caches
      warm; the plant's work per step is mostly off that path.
    """
    cpus = sorted(os.sched_getaffinity(0) if allowed is None else allowed)
    if len(cpus) < 2:
        return {}
    return {"plant": cpus[0], "controller": cpus[1], "recorder": cpus[0]}


def launch_prefix(node: str, cpus: Mapping[str, int], mode: str = "lockstep") -> str | None:
    """The command prefix that places ``node`` as :func:`node_setup` does (for a launch file); None: none."""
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


def default_bag_path(scenario_id: str) -> Path:
    """``bags/<scenario>-<UTC timestamp>``."""
    return Path("bags") / f"{scenario_id}-{datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ')}"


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
    """The plant's mode, lockstep or realtime: it sets the recorder's niceness (RECORDER_NICENESS)."""

    def command(self, node: str) -> list[str]:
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
    """Write the three parameter files into a fresh temporary directory; ``pin``: pin the loop's nodes."""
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


class Progress:
    """A one-line progress display of the simulated time, fed from the plant's log.

    (Not from /clock: a subscriber woken 1000 times per simulated second slowed
    every step of the plant by 0.2-0.5 ms here.)
    """

    def __init__(self, duration: float, stream=sys.stderr) -> None:
        self.duration = duration
        self.stream = stream
        self.tty = stream.isatty()
        self.sim_time = 0.0
        self.started = time.monotonic()
        self._last_shown = -1.0
        self._log_offset = 0

    def update(self, sim_time: float) -> None:
        self.sim_time = sim_time
        step = 0.0 if self.tty else 0.25 * self.duration
        if sim_time - self._last_shown >= step or sim_time >= self.duration:
            self._last_shown = sim_time
            line = (
                f"  simulated t = {sim_time:6.3f} / {self.duration:.3f} s   "
                f"wall {time.monotonic() - self.started:6.1f} s"
            )
            self.stream.write(("\r" + line) if self.tty else (line + "\n"))
            self.stream.flush()

    def follow(self, log) -> None:
        """Show the newest progress line the plant has logged (it logs one every 5 %)."""
        log.flush()
        log.seek(self._log_offset)
        text = log.read()
        self._log_offset += len(text)
        times = [
            e["sim_time"]
            for e in map(parse_event, text.splitlines())
            if e is not None and e.kind == EVENT_PROGRESS
        ]
        if times:
            self.update(float(times[-1]))
        log.seek(0, 2)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def node_setup(node: str, cpus: Mapping[str, int], mode: str) -> Callable[[], None]:
    """What runs in a node's child process before exec: the recorder's niceness in ``mode``, a pinned node's CPU.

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


def execute(plan: RunPlan, timeout: float, progress: Progress | None) -> tuple[float, str]:
    """Run the three nodes; returns the run's wall time [s] and the plant's last log line.

    RunError on failure.
    """
    procs: dict[str, subprocess.Popen] = {}
    logs = {node: open(plan.workdir / f"{node}.log", "w+") for node in NODES}
    try:
        for node in NODES:
            if (
                node == "plant"
            ):  # the run starts once the recorder records what the controller sends
                _wait_for_recorder(procs, logs, plan.workdir / "recorder.log", timeout)
            procs[node] = subprocess.Popen(
                plan.command(node),
                env=plan.env,
                stdout=logs[node],
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                pass_fds=plan.inherited_fds,
                preexec_fn=node_setup(node, plan.cpus, plan.mode),
            )
        started = time.monotonic()
        while procs["plant"].poll() is None:
            time.sleep(0.05)
            if progress is not None:
                progress.follow(logs["plant"])
            for node in ("recorder", "controller"):
                if procs[node].poll() is not None:
                    raise RunError(
                        f"the {node} stopped early (exit code {procs[node].returncode}): "
                        + _tail(logs[node])
                    )
            if time.monotonic() - started > timeout:
                raise RunError(f"the run did not finish within {timeout:g} s of wall time")
        wall = time.monotonic() - started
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
        return wall, _finished_event(logs["plant"])
    finally:
        for node in (
            "plant",
            "controller",
            "recorder",
        ):  # the recorder last: it keeps what the others sent
            if node in procs:
                stop_process(procs[node])
        if progress is not None:
            progress.close()
        for fh in logs.values():
            fh.close()


def recorder_matched_topics(recorder_log: Path) -> set[str]:
    """The topics on which the recorder logging to ``recorder_log`` has matched a publisher so far."""
    lines = (
        recorder_log.read_text().splitlines()
    )  # its own file offset: the recorder's is not moved
    return {line.split(MATCHED_PREFIX, 1)[1].strip() for line in lines if MATCHED_PREFIX in line}


def _wait_for_recorder(
    procs: Mapping[str, subprocess.Popen],
    logs: Mapping[str, TextIO],
    recorder_log: Path,
    timeout: float,
) -> None:
    """Wait until the recorder has matched a publisher on each of CONTROLLER_TOPICS; RunError if not.

    The plant waits for the recorder's reader of /joint_states, but nothing
    waited for the recorder to discover the controller: on a loaded machine
    (the recorder runs at niceness 19) a 1 s lockstep run once ended first,
    and the bag lacked the controller's topics.
    """
    end = time.monotonic() + timeout
    while True:
        waiting = set(CONTROLLER_TOPICS) - recorder_matched_topics(recorder_log)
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
        time.sleep(MATCH_POLL)


def _finished_event(log: TextIO) -> Event:
    """The plant's finished event in its output; RunError if it emitted none."""
    log.flush()
    log.seek(0)
    for event in map(parse_event, reversed(log.read().splitlines())):
        if event is not None and event.kind == EVENT_FINISHED:
            return event
    raise RunError("the plant ended without its finished event: " + _tail(log))


def check_complete(recorded: RecordedRun, finished: Event, realtime: bool) -> None:
    """In lockstep the bag must hold every state the plant published, each answered; RunError if not."""
    published = finished["published"]
    if realtime:
        return
    if len(recorded.series.t) != published:
        raise RunError(
            f"the bag holds {len(recorded.series.t)} complete control steps, but the plant "
            f"published {published} states: messages were lost"
        )


def _tail(fh, lines: int = 3) -> str:
    """The last lines a node printed, on one line."""
    fh.flush()
    fh.seek(0)
    text = [line.strip() for line in fh.read().splitlines() if line.strip()]
    return " | ".join(text[-lines:]) if text else "(no output)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rpr-run",
        description="Run one scenario through the ROS 2 plant and controller nodes, record every topic "
        "to a rosbag2 (MCAP) bag and print a summary.",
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


def _fail(message: str, code: int = 2) -> int:
    print(f"rpr-run: error: {message}", file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, args.scenarios_file)
        if args.params is not None:
            check_params_file(
                args.params, node_parameters(scenario, load_manipulator(), args.realtime)
            )
    except ConfigError as exc:
        return _fail(str(exc))
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        return _fail(f"--domain-id={args.domain_id} is outside the accepted range [0, 232]")
    bag = args.bag if args.bag is not None else default_bag_path(scenario.id)
    if bag.exists():
        return _fail(f"bag directory {bag} already exists; choose another --bag")
    bag.parent.mkdir(parents=True, exist_ok=True)
    try:
        lease = allocate_domain(args.domain_id)
    except DomainError as exc:
        return _fail(str(exc), 2 if args.domain_id is not None else 1)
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
        progress = None if args.quiet else Progress(scenario.duration)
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
            return _fail("interrupted; the bag holds what was recorded up to the interrupt", 130)
        except (RunError, BagError) as exc:
            return _fail(f"{exc} (node logs in {plan.workdir})", 1)
    result = {"id": scenario.id, **compute_metrics(recorded.series)}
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
            f"controller: {recorded.unanswered} states left unanswered (realtime: it answers the newest)"
        )
    print(format_summary(result, scenario.dt))
    return 0


if __name__ == "__main__":
    sys.exit(main())
