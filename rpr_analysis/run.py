"""``rpr-run``: one scenario through the ROS 2 nodes, recorded, summarised.

Starts the recorder, the controller and the plant as three processes on a
private ROS domain with localhost-only discovery, with the scenario's
parameters written as ROS parameter files (the controller on a CPU of its
own, the plant and the recorder on another, the recorder's writing thread at
the lowest priority in realtime: see :func:`node_cpus`, RECORDER_NICENESS), the plant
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
among the free ones in a random order.  A domain is free only if no DDS
participant holds its ports either (:func:`dds_ports_in_use`): a ROS node
that is not this run's (a stray ``rpr-plant``, an orphan) is found before
anything starts, and a requested ``--domain-id`` it is on is refused, with
the nodes named (:mod:`rpr_interfaces.domain_probe`).

Stopping: the nodes run in process groups of their own, so a Ctrl-C in the
terminal reaches rpr-run alone, and rpr-run stops them in order, the recorder
last (:class:`StopSignals`: the first SIGINT / SIGTERM interrupts the run, any
further one is only noted, so the stop is never cut short).  Each node gets
SIGTERM should rpr-run itself die (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import argparse
import ctypes
import difflib
import errno
import fcntl
import math
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from rpr_analysis.bagio import BagError, RecordedRun, read_bag
from rpr_analysis.cli import Progress, default_bag_path, fail, warn
from rpr_analysis.metrics import compute_metrics
from rpr_analysis.record_parameters import PARAMETER_SPECS as RECORDER_SPECS
from rpr_analysis.scenarios import (
    ConfigError,
    Scenario,
    config_dir,
    file_name_part,
    inconsistency_warning,
    load_manipulator,
    load_scenario,
    node_parameters,
    read_yaml,
    recorded_crossing_times,
    recorded_thesis,
    ros_parameter_file,
    run_metadata,
    thesis_scenario,
    with_timing,
)
from rpr_analysis.tables import format_summary
from rpr_control.configuration import controller_from_parameters, plan_from_parameters
from rpr_control.controller_parameters import PARAMETER_SPECS as CONTROLLER_SPECS
from rpr_interfaces.command_interface import (
    COMMAND_INTERFACES,
    FORWARD_COMMAND,
    JOINT_STATE,
    TOPIC_FORWARD_COMMANDS,
)
from rpr_interfaces.contract import (
    ACTUATED_JOINT_NAMES,
    EVENT_ERROR,
    EVENT_FINISHED,
    EVENT_MATCHED,
    EVENT_PROGRESS,
    EVENT_STARTED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    ContractError,
    Event,
    format_event,
    parse_event,
)
from rpr_interfaces.parameter_spec import ParameterSpec
from rpr_interfaces.topics import (
    RECORDED_TOPIC_TYPES,
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
    TOPIC_TYPES,
)
from rpr_plant.plant_parameters import MODE_SPEC, parameter_specs, plant_settings

__all__ = [
    "CONTROLLER_TOPICS",
    "DOMAIN_IDS",
    "DOMAIN_ID_MAX",
    "FASTDDS_PROFILES_FILE",
    "FASTDDS_PROFILES_VARIABLE",
    "NODES",
    "NODE_MODULES",
    "RECORDER_NICENESS",
    "RUN_OWNED",
    "SHARED_PARAMETERS",
    "DomainError",
    "DomainLease",
    "RunError",
    "RunPlan",
    "StopSignals",
    "allocate_domain",
    "build_parser",
    "check_bag_path",
    "interface_topics",
    "check_complete",
    "check_node_scenario",
    "check_node_values",
    "check_params_file",
    "check_started_values",
    "start_values",
    "dds_ports",
    "dds_ports_in_use",
    "describe_foreign_nodes",
    "domain_lock_path",
    "events_path",
    "execute",
    "launch_prefix",
    "main",
    "nice_main_thread",
    "node_cpus",
    "node_environment",
    "node_setup",
    "pin_to_cpu",
    "known_parameters",
    "lost_messages",
    "run_timing",
    "prepare",
    "read_events",
    "recorder_matched_topics",
    "stop_process",
]

PROG = "rpr-run"
NODES = ("recorder", "controller", "plant")
"""Started in this order; the plant once the recorder has matched the controller's topics."""
ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
"""The parameters rclpy declares on every node."""
SHARED_PARAMETERS: dict[str, str | None] = {
    "duration": None,
    "dt": None,
    "command_interface": "use --command-interface",
    "command_topic": f"the recorder records the forward commands on {TOPIC_FORWARD_COMMANDS}",
}
"""Every parameter that the plant and the controller both take and must agree on: name -> None
if a --params file may set it (for both nodes alike: :func:`run_timing` refuses a file that
sets the two apart), else why it may not (rpr-run sets it: :data:`RUN_OWNED`)."""
TIMING = tuple(name for name, owner in SHARED_PARAMETERS.items() if owner is None)
"""The shared parameters a --params file may set: the run's duration and dt."""
RUN_OWNED: dict[tuple[str, str], str] = {
    ("recorder", "bag"): "use --bag",
    ("recorder", "topics"): "rpr-run records every topic of the system",
    ("recorder", "custom_data"): "rpr-run records the values the nodes run with",
    ("plant", "mode"): "use --realtime",
    ("plant", "required_subscribers"): "rpr-run starts the plant for its controller and recorder",
    ("controller", "actuated_joints"): "the plant reads a forward command in the order "
    + ", ".join(ACTUATED_JOINT_NAMES),
    **{
        (node, name): owner
        for name, owner in SHARED_PARAMETERS.items()
        if owner is not None
        for node in ("plant", "controller")
    },
}
"""(node, parameter) -> why a --params file may not set it: rpr-run does, from its options
(the ROS domain is the environment's, ``--domain-id``, not a parameter)."""
CONTROLLER_TOPICS = (
    TOPIC_EFFORT_COMMANDS,
    TOPIC_DESIRED_POSE,
    TOPIC_TRACKING_ERROR,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DIAGNOSTICS,
)
NODE_MODULES = {
    "plant": "rpr_plant.plant_node",
    "controller": "rpr_control.controller_node",
    "recorder": "rpr_analysis.record",
}
FASTDDS_PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
FASTDDS_PROFILES_FILE = "fastdds.xml"
"""config/fastdds.xml: 0.1 s heartbeats and 0.5 s participant announcements (short exit-time
acknowledgement waits, quick discovery of a node that starts last)."""
STOP_TIMEOUT = 30.0
"""Wall seconds a node may take to stop after SIGINT before it is killed."""
RECORDER_NICENESS: dict[str, int] = {"lockstep": 0, "realtime": 19}
"""Scheduling niceness of the recorder's main thread by the plant's mode: 19 in realtime, where
it takes and writes the messages in the loop's idle time, 0 in lockstep, whose loop has no idle
time.  Its DDS threads keep the normal priority (:func:`nice_main_thread`), so that they receive
and acknowledge every message at once, into the readers' histories (10 s of steps deep,
:data:`rpr_interfaces.qos.READER_QOS`), while the writing falls behind (see docs/performance.md)."""
EVENTS_POLL = 0.02
"""Period [s] at which rpr-run reads the recorder's events while it waits for its matches."""
RUN_POLL = 0.05
"""Period [s] at which rpr-run checks its nodes and shows the plant's progress during the run."""


def interface_topics(command_interface: str) -> tuple[list[str], tuple[str, ...]]:
    """The topics to record (with /parameter_events) and the controller's topics of a run.

    (:data:`CONTROLLER_TOPICS`, the commands' topic swapped.)

    With ``forward_command`` the controller's commands go out on
    /effort_controller/commands instead of /effort_commands.
    """
    forward = command_interface == FORWARD_COMMAND
    swap = {TOPIC_EFFORT_COMMANDS: TOPIC_FORWARD_COMMANDS if forward else TOPIC_EFFORT_COMMANDS}
    return [swap.get(t, t) for t in RECORDED_TOPIC_TYPES], tuple(
        swap.get(t, t) for t in CONTROLLER_TOPICS
    )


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
    """The command prefix that places ``node`` as rpr-run does (for a launch file).

    The CPU as :func:`node_setup`; for the recorder in realtime, the niceness
    of the whole process, where rpr-run sets that of its main thread alone
    (:func:`nice_main_thread`).  None if there is nothing to place.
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

    A context manager; leaving it closes this process's descriptor of the
    lock.  The lock belongs to the open file description, which the nodes
    share through ``pass_fds``: it is released once the last process holding
    it (rpr-run or a node) closes it or ends, however it ends.  Release never
    unlocks explicitly: ``LOCK_UN`` from any of those descriptors would free
    the domain for everyone while nodes of the run still live on it.
    """

    def __init__(self, domain: int, fd: int) -> None:
        self.domain = domain
        self.fd = fd

    def release(self) -> None:
        """Close this process's descriptor (idempotent); nodes holding the lock keep it."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()


RTPS_PORT_BASE, RTPS_DOMAIN_GAIN, RTPS_PARTICIPANT_GAIN = 7400, 250, 2
"""The RTPS well-known port mapping (DDSI-RTPS 2.5, 9.6.1.1): PB, DG, PG."""
RTPS_UNICAST_OFFSETS = (10, 11)
"""d1 and d3: the unicast ports of a participant, discovery (metatraffic) and user data."""
RTPS_PARTICIPANTS = 120
"""Participant ids probed per domain: Fast DDS gives at most 120 per domain on a host."""
UDP_PORT_MAX = 65535
"""The largest UDP port number."""
DOMAIN_ID_MAX = (UDP_PORT_MAX - RTPS_PORT_BASE - max(RTPS_UNICAST_OFFSETS)) // RTPS_DOMAIN_GAIN
"""The largest ROS domain id, 232: the largest whose participant 0 has its ports below
:data:`UDP_PORT_MAX` (on the highest domains fewer than :data:`RTPS_PARTICIPANTS` fit)."""


def dds_ports(domain: int) -> list[int]:
    """The UDP unicast ports the DDS participants of ``domain`` bind, participant id 0 first.

    Only the ports up to :data:`UDP_PORT_MAX`: a participant whose ports would lie above it
    cannot exist.
    """
    base = RTPS_PORT_BASE + RTPS_DOMAIN_GAIN * domain
    ports = (
        base + offset + RTPS_PARTICIPANT_GAIN * participant
        for participant in range(RTPS_PARTICIPANTS)
        for offset in RTPS_UNICAST_OFFSETS
    )
    return [port for port in ports if port <= UDP_PORT_MAX]


def dds_ports_in_use(domain: int) -> list[int]:
    """The ports of :func:`dds_ports` that some process has bound: the domain has participants.

    Every DDS participant (every ROS node, whatever its discovery range)
    binds its unicast ports on this host at once and exclusively -- that is
    how it picks its participant id -- so a bind test finds it immediately,
    where discovery could take a few seconds.  Empty: nobody is on the domain.
    """
    busy = []
    for port in dds_ports(domain):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(("0.0.0.0", port))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    busy.append(port)
    return busy


def allocate_domain(
    requested: int | None = None,
    candidates: Iterable[int] | None = None,
    in_use: Callable[[int], list[int]] = dds_ports_in_use,
) -> DomainLease:
    """Lock a ROS domain id for one run: ``requested``, or the first free one of ``candidates``.

    ``candidates`` defaults to :data:`DOMAIN_IDS` in a random order, so that
    runs starting together rarely try the same ids; a candidate is free if
    its lock is and ``in_use`` finds no DDS participant on it.  The requested
    domain is only locked: the caller checks it for participants (and names
    them).  DomainError if ``requested`` is held by another run, or if every
    candidate is taken.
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
        if fd is None:
            continue
        if not in_use(domain):
            return DomainLease(domain, fd)
        os.close(fd)
    raise DomainError(
        f"every ROS domain id {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]} is in use by "
        f"another rpr-run (lock files {LOCK_DIR}/rpr-run-domain-*.lock) or by other DDS programs"
    )


PROBE_MODULE = "rpr_interfaces.domain_probe"
PROBE_TIMEOUT = 30.0
"""Wall seconds the domain probe may take (it listens for a few seconds) before it is killed."""


def describe_foreign_nodes(env: Mapping[str, str], ports: Sequence[int]) -> str:
    """Who is on the domain of ``env`` (whose DDS ``ports`` are bound), in words.

    A graph query in a child process (:mod:`rpr_interfaces.domain_probe`:
    this module imports no rclpy) with the nodes' environment ``env``, which
    names the domain.  Names every node and its publishers and subscriptions
    on the system's topics; where the query names nobody (a bare DDS
    program, or discovery slower than the probe), the ports.
    """
    try:
        done = subprocess.run(
            [sys.executable, "-m", PROBE_MODULE, *TOPIC_TYPES],
            env=env,
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT,
            stdin=subprocess.DEVNULL,
            process_group=0,
        )
        events = [e for e in map(parse_event, done.stdout.splitlines()) if e is not None]
    except (subprocess.TimeoutExpired, ContractError):
        events = []
    found = next((e for e in events if e.kind == EVENT_FINISHED), None)
    nodes: dict[str, dict[str, list[str]]] = {}
    if found is not None:
        for name in found["nodes"]:
            nodes.setdefault(name, {})
        for endpoint in found["endpoints"]:
            kinds = nodes.setdefault(endpoint["node"], {})
            kinds.setdefault(endpoint["kind"], []).append(endpoint["topic"])
    if not nodes:
        shown = ", ".join(map(str, ports[:4])) + (", ..." if len(ports) > 4 else "")
        return f"DDS participants that no graph query could name hold its ports ({shown})"
    parts = []
    for name, kinds in sorted(nodes.items()):
        roles = [
            f"{verb} {', '.join(sorted(kinds[kind]))}"
            for kind, verb in (("publisher", "publishes"), ("subscription", "subscribes to"))
            if kind in kinds
        ]
        parts.append(f"node {name}" + (f" ({'; '.join(roles)})" if roles else ""))
    return ", ".join(parts)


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


def known_parameters() -> dict[str, tuple[str, ...]]:
    """The names of the parameters each node declares: its ParameterSpec table and rclpy's own."""
    return {
        "recorder": (*(s.name for s in RECORDER_SPECS), *ROS_PARAMETERS),
        "controller": (*(s.name for s in CONTROLLER_SPECS), *ROS_PARAMETERS),
        "plant": (MODE_SPEC.name, *(s.name for s in parameter_specs()), *ROS_PARAMETERS),
    }


def _flattened(parameters: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    """A ``ros__parameters`` mapping with nested mappings as dotted names (``path.x0``)."""
    out: dict[str, object] = {}
    for key, value in parameters.items():
        if isinstance(value, dict):
            out.update(_flattened(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def check_params_file(path: Path, expected: dict[str, dict[str, object]]) -> None:
    """A --params file must be a ROS parameter file for our nodes; ConfigError otherwise.

    Every name must be one its node declares (:func:`known_parameters`;
    for ``/**``, one that any node declares): ROS would ignore a typo.  A
    parameter that rpr-run sets itself (:data:`RUN_OWNED`: the bag, the
    plant's mode, the command interface, ...) is refused with the option
    to use.  A value whose type differs from the one the scenario gives the
    same parameter is refused too: ROS would keep the first file's value
    silently.
    """
    data = read_yaml(path)
    declared = known_parameters()
    for node, section in data.items():
        if node not in (*NODES, "/**"):
            raise ConfigError(f"{path}: unknown node {node!r}; accepted: {', '.join(NODES)}, /**")
        if (
            not isinstance(section, dict)
            or set(section) != {"ros__parameters"}
            or not isinstance(section["ros__parameters"], dict)
        ):
            raise ConfigError(f"{path}: {node} must hold exactly one mapping 'ros__parameters'")
        targets = NODES if node == "/**" else (node,)
        for key, value in _flattened(section["ros__parameters"]).items():
            if not any(key in declared[target] for target in targets):
                names = sorted({name for target in targets for name in declared[target]})
                close = difflib.get_close_matches(key, names, n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise ConfigError(
                    f"{path}: unknown parameter {node}.{key}{hint}; known: {', '.join(names)}"
                )
            for target in targets:
                if (target, key) in RUN_OWNED:
                    raise ConfigError(
                        f"{path}: {node}.{key} is set by rpr-run, not by --params: "
                        f"{RUN_OWNED[target, key]}"
                    )
                known = expected.get(target, {})
                if key in known and _ros_type(value) != _ros_type(known[key]):
                    raise ConfigError(
                        f"{path}: {node}.{key}={value!r} is of type {_ros_type(value)}, but the "
                        f"{target}'s {key} is of type {_ros_type(known[key])} (e.g. {known[key]!r})"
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
    controller_topics: tuple[str, ...] = CONTROLLER_TOPICS
    """The controller's topics the recorder must have matched before the plant starts."""
    controller_values: dict[str, object] = field(default_factory=dict)
    """Every value the controller starts with (:func:`start_values`), which the bag records."""

    def command(self, node: str) -> list[str]:
        """The command line that starts ``node`` with its parameter files."""
        files = ["--params-file", str(self.workdir / f"{node}.yaml")]
        if self.extra_params is not None:
            files += ["--params-file", str(self.extra_params)]
        return [sys.executable, "-m", NODE_MODULES[node], "--ros-args", *files]


def _overrides(data: Mapping[str, object], node: str) -> dict[str, object]:
    """The values a checked --params file (``data``) gives ``node``: ``/**``, then its own."""
    declared = known_parameters()[node]
    out: dict[str, object] = {}
    for section in ("/**", node):
        given = _flattened(data.get(section, {}).get("ros__parameters", {}))
        out.update({key: value for key, value in given.items() if key in declared})
    return out


def _specs(node: str, values: Mapping[str, object]) -> list[ParameterSpec]:
    """The ParameterSpecs of the plant (for the mode in ``values``) or of the controller."""
    if node == "plant":
        return [MODE_SPEC, *parameter_specs(str(values.get("mode", MODE_SPEC.default)))]
    return list(CONTROLLER_SPECS)


def start_values(
    parameters: Mapping[str, Mapping[str, object]], extra_params: Path | None
) -> dict[str, dict[str, object]]:
    """Every value the plant and the controller start with: name -> value per node.

    ``parameters``: those rpr-run writes (:func:`rpr_analysis.scenarios.node_parameters`);
    over the defaults of the rest, and under the values of the --params file
    ``extra_params`` (checked by :func:`check_params_file`), as ROS applies them.
    """
    data = {} if extra_params is None else read_yaml(extra_params)
    out = {}
    for node in ("plant", "controller"):
        given = {**parameters[node], **_overrides(data, node)}
        out[node] = {spec.name: spec.default for spec in _specs(node, given)} | given
    return out


def check_node_values(parameters: Mapping[str, Mapping[str, object]], extra_params: Path) -> None:
    """The plant's and the controller's values as they will start, validated as the nodes do.

    ``parameters``: the scenario's (:func:`rpr_analysis.scenarios.node_parameters`);
    over them the defaults of the rest and the --params file's values
    (:func:`start_values`).
    Each value is checked by its ParameterSpec, then the whole by what the
    node builds from it (:func:`rpr_plant.plant_parameters.plant_settings`,
    :func:`rpr_control.configuration.controller_from_parameters`: the law's
    settings, the model, the path, the time law).  ConfigError naming the
    file and the node.
    """
    for node, values in start_values(parameters, extra_params).items():
        try:
            for spec in _specs(node, values):
                spec.check(values[spec.name])
            if node == "plant":
                plant_settings(values["mode"], values)
            else:
                controller_from_parameters(values)
        except ValueError as exc:
            raise ConfigError(f"{extra_params}: {node}: {exc}") from None


def check_node_scenario(scenario: Scenario) -> None:
    """ConfigError if the ROS nodes cannot run ``scenario``, in one sentence.

    The nodes run the hand-derived 2-RPR only: a scenario with ``mechanism:`` runs offline
    (``rpr-sim``, :mod:`rpr_analysis.mechanism_offline`) until issue 22 puts them on the
    engine.
    """
    if scenario.mechanism is not None:
        raise ConfigError(
            f"scenario {scenario.id} runs the mechanism {scenario.mechanism.name!r}, and the ROS "
            "nodes run only the hand-derived 2-RPR until issue 22 (every tool takes any "
            f"mechanism, the nodes first); run it offline with rpr-sim --scenario {scenario.id}"
        )


def run_timing(scenario: Scenario, extra_params: Path | None) -> tuple[object, object]:
    """(duration, dt) [s] of both nodes: the scenario's, as a --params file overrides them.

    In the file a node's own section wins over ``/**``, as in ROS.
    ConfigError if the file gives the plant and the controller different
    values: they run on one timing (the commands are stamped with the
    states' steps).  The values are checked by
    :func:`rpr_analysis.scenarios.with_timing`.
    """
    if extra_params is None:
        return scenario.duration, scenario.dt
    data = read_yaml(extra_params)
    timing = {}
    for node in ("plant", "controller"):
        given = _overrides(data, node)
        timing[node] = {
            "duration": given.get("duration", scenario.duration),
            "dt": given.get("dt", scenario.dt),
        }
    for key in TIMING:
        plant, controller = timing["plant"][key], timing["controller"][key]
        if plant != controller:
            raise ConfigError(
                f"{extra_params}: sets the plant's {key} to {plant!r} s but the controller's to "
                f"{controller!r} s; both nodes run on one timing: set {key} under /** (both "
                "nodes) or in the scenario file"
            )
    return timing["plant"]["duration"], timing["plant"]["dt"]


def node_environment(domain: int) -> dict[str, str]:
    """The environment of the run's nodes: its domain, localhost discovery, our Fast DDS profile."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault(FASTDDS_PROFILES_VARIABLE, str(config_dir() / FASTDDS_PROFILES_FILE))
    return env


def prepare(
    scenario: Scenario,
    bag: Path,
    realtime: bool,
    domain: int,
    extra_params: Path | None,
    inherited_fds: tuple[int, ...] = (),
    pin: bool = True,
    command_interface: str = JOINT_STATE,
) -> RunPlan:
    """Write the three parameter files into a fresh temporary directory.

    ``pin``: pin the loop's nodes to their CPUs (:func:`node_cpus`);
    ``command_interface``: that of the controller and the plant (the
    recorder records its command topic and /parameter_events).  The bag's
    custom_data records the scenario, the mode, the command interface and
    what ``rpr-report`` computes the figures with: the saturation, the
    crossing times, the duration and dt the controller runs with
    (:func:`start_values`: the scenario's under ``extra_params``), and
    whether the run is the thesis' (its scenario is, and ``extra_params``
    changes none of the plant's and the controller's values).  The
    controller's started event is checked against them
    (:func:`check_started_values`).
    """
    plant = load_manipulator()
    params = node_parameters(scenario, plant, realtime)
    recorded, controller_topics = interface_topics(command_interface)
    for node in ("plant", "controller"):
        params[node]["command_interface"] = command_interface
    values = start_values(params, extra_params)
    controller = values["controller"]
    thesis = thesis_scenario(scenario, plant) and values == start_values(params, None)
    limits = ",".join(repr(float(v)) for v in controller["effort_limits"])
    metadata = run_metadata(plan_from_parameters(controller), thesis)
    params["recorder"] = {
        "bag": str(bag),
        "custom_data": [
            f"scenario={scenario.id}",
            f"mode={'realtime' if realtime else 'lockstep'}",
            f"saturate={'true' if controller['saturate'] else 'false'}",
            f"effort_limits={limits}",
            f"command_interface={command_interface}",
            *(f"{k}={v}" for k, v in metadata.items()),
            f"duration={controller['duration']!r}",
            f"dt={controller['dt']!r}",
        ],
        "topics": recorded,
    }
    workdir = Path(tempfile.mkdtemp(prefix="rpr-run-"))
    for node in NODES:
        (workdir / f"{node}.yaml").write_text(ros_parameter_file(node, params[node]))
    return RunPlan(
        scenario,
        bag,
        workdir,
        node_environment(domain),
        extra_params,
        inherited_fds,
        node_cpus() if pin else {},
        "realtime" if realtime else "lockstep",
        controller_topics,
        controller,
    )


_LIBC = ctypes.CDLL(None, use_errno=True)
PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal a process gets when its parent dies."""


def node_setup(node: str, cpus: Mapping[str, int]) -> Callable[[], None]:
    """What runs in a node's child process before exec: its CPU.

    The child also asks for SIGTERM once its parent (rpr-run) dies, so that
    no node outlives a killed rpr-run (the recorder then closes its bag).
    """
    parent = os.getpid()

    def place() -> None:
        _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # rpr-run died before the request was in place
            os.kill(os.getpid(), signal.SIGTERM)
        if node in cpus:
            pin_to_cpu(cpus[node])

    return place


def nice_main_thread(pid: int, niceness: int) -> None:
    """Raise the niceness of the main thread of process ``pid`` alone by ``niceness`` (to 19).

    Linux keeps a niceness per thread, and ``setpriority(PRIO_PROCESS, pid)``
    sets that of the thread whose id is ``pid``, the main one: the threads
    the process has started keep theirs.  Nothing if the process has ended
    (the caller finds it stopped).
    """
    if niceness:
        with suppress(ProcessLookupError):
            base = os.getpriority(os.PRIO_PROCESS, pid)
            os.setpriority(os.PRIO_PROCESS, pid, min(19, base + niceness))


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


class StopSignals:
    """rpr-run's SIGINT / SIGTERM handler: the first one interrupts the run, later ones wait.

    The first signal raises KeyboardInterrupt, unless it comes inside
    :meth:`deferred` (while a node is being started or stopped), which then
    raises it as it ends.  Every later signal is only counted (and the first
    of them, if it comes during the stop, answered with a note on stderr):
    the stop that the first one started -- every node, the recorder last, so
    that the bag is closed -- is never cut short, nor is the exit after it.
    """

    def __init__(self) -> None:
        self.received = 0
        self.deferring = False
        self.interrupted = False

    def __call__(self, signum: int, frame: object) -> None:
        """The handler: count the signal; interrupt unless deferring or interrupted already."""
        self.received += 1
        if self.received == 2 and self.deferring:
            print(
                f"{PROG}: stopping the nodes, the recorder last so that the bag is closed "
                f"(each gets {STOP_TIMEOUT:g} s); further signals are ignored",
                file=sys.stderr,
            )
        if not self.deferring:
            self._interrupt()

    def _interrupt(self) -> None:
        """KeyboardInterrupt, the first time only."""
        if not self.interrupted:
            self.interrupted = True
            raise KeyboardInterrupt

    @contextmanager
    def deferred(self, deliver: bool = True) -> Iterator[None]:
        """A block that no signal interrupts; KeyboardInterrupt after it if one came.

        Without ``deliver`` a signal that came in the block is dropped (once a
        run's nodes have all been stopped there is nothing left to interrupt).
        """
        outer, self.deferring = self.deferring, True
        try:
            yield
        finally:
            self.deferring = outer
        if self.received and not outer:
            if deliver:
                self._interrupt()
            self.interrupted = True

    def install(self) -> dict[int, object]:
        """Handle SIGINT and SIGTERM from now on; returns the handlers they had."""
        return {signum: signal.signal(signum, self) for signum in (signal.SIGINT, signal.SIGTERM)}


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


def execute(
    plan: RunPlan,
    timeout: float,
    progress: Progress | None,
    signals: StopSignals | None = None,
) -> tuple[float, Event]:
    """Run the three nodes; returns the run's wall time [s] and the plant's finished event.

    RunError on failure.  The progress comes from the plant's events, not from
    /clock: a /clock subscriber slows the loop (see docs/performance.md).
    However it ends, every node is stopped before this returns, the recorder
    last; ``signals`` (rpr-run's handler, if installed) keeps a signal from
    cutting a node's start or the stop short.
    """
    signals = StopSignals() if signals is None else signals
    procs: dict[str, subprocess.Popen] = {}
    logs = {node: open(plan.workdir / f"{node}.log", "w+") for node in NODES}
    events = {node: events_path(plan.workdir, node) for node in NODES}
    try:
        for node in NODES:
            # the run starts once the recorder records what the controller sends
            if node == "plant":
                _wait_for_recorder(procs, logs, events, timeout, plan.controller_topics)
                _check_controller_values(procs, logs, events, timeout, plan.controller_values)
                # its DDS threads exist now: they keep their priority
                nice_main_thread(procs["recorder"].pid, RECORDER_NICENESS[plan.mode])
            with open(events[node], "w") as out, signals.deferred():
                procs[node] = subprocess.Popen(
                    plan.command(node),
                    env=plan.env,
                    stdout=out,
                    stderr=logs[node],
                    stdin=subprocess.DEVNULL,
                    pass_fds=plan.inherited_fds,
                    preexec_fn=node_setup(node, plan.cpus),
                    process_group=0,  # a terminal's Ctrl-C reaches rpr-run only: it stops them
                )
        started = time.monotonic()
        shown = 0
        while procs["plant"].poll() is None:
            time.sleep(RUN_POLL)
            if progress is not None:
                shown = _show_progress(progress, events["plant"], started, shown)
            for node in ("recorder", "controller"):
                if procs[node].poll() is not None:
                    raise _stopped_early(node, procs[node], logs[node], events[node])
            if time.monotonic() - started > timeout:
                raise RunError(f"the run did not finish within {timeout:g} s of wall time")
        wall = time.monotonic() - started
        if progress is not None:
            _show_progress(progress, events["plant"], started, shown)
        if procs["recorder"].poll() is not None:
            raise _stopped_early(
                "recorder", procs["recorder"], logs["recorder"], events["recorder"]
            )
        if procs["plant"].returncode != 0:
            raise RunError(
                f"the plant failed (exit code {procs['plant'].returncode}): "
                + _failure(logs["plant"], events["plant"])
            )
        stopping = time.monotonic()
        with signals.deferred():
            code = stop_process(procs["recorder"])
        if code < 0 and time.monotonic() - stopping < STOP_TIMEOUT:
            # It closes the bag on SIGINT, so a signal exit that stop_process did not cause means
            # something else killed it -- possibly just before the plant finished.
            raise _stopped_early(
                "recorder", procs["recorder"], logs["recorder"], events["recorder"]
            )
        if code != 0:
            raise RunError(
                "the recorder did not close the bag cleanly: "
                + _failure(logs["recorder"], events["recorder"])
            )
        return wall, _finished_event(events["plant"], logs["plant"])
    finally:
        with signals.deferred(deliver=False):
            for node in ("plant", "controller", "recorder"):  # the recorder last: it keeps the rest
                if node in procs:
                    stop_process(procs[node])
        if progress is not None:
            progress.close()
        for fh in logs.values():
            fh.close()


def _failure(log: TextIO, events: Path) -> str:
    """Why a node failed, on one line: its error event's message, else its last log lines.

    A finished event with a nonzero code (the plant's) counts as an error event.
    """
    try:
        errors = [
            e["message"]
            for e in read_events(events)
            if e.kind == EVENT_ERROR or (e.kind == EVENT_FINISHED and e["code"] != EXIT_OK)
        ]
    except RunError:
        errors = []
    return errors[-1] if errors else _tail(log)


def _stopped_early(node: str, proc: subprocess.Popen, log: TextIO, events: Path) -> RunError:
    """The error for a node that ended before the run did."""
    return RunError(
        f"the {node} stopped early (exit code {proc.returncode}): {_failure(log, events)}"
    )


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
    events: Mapping[str, Path],
    timeout: float,
    topics: Collection[str],
) -> None:
    """Wait until the recorder has matched a publisher on each of ``topics``, or RunError.

    The plant waits for the recorder's reader of /joint_states, but nothing
    else waits for the recorder to discover the controller: on a loaded
    machine a short lockstep run could end first, and its bag would lack
    the controller's topics.
    """
    end = time.monotonic() + timeout
    while True:
        waiting = set(topics) - recorder_matched_topics(events["recorder"])
        if not waiting:
            return
        for node, proc in procs.items():
            if proc.poll() is not None:
                raise _stopped_early(node, proc, logs[node], events[node])
        if time.monotonic() > end:
            raise RunError(
                f"the recorder matched no publisher on {', '.join(sorted(waiting))} "
                f"within {timeout:g} s"
            )
        time.sleep(EVENTS_POLL)


def _check_controller_values(
    procs: Mapping[str, subprocess.Popen],
    logs: Mapping[str, TextIO],
    events: Mapping[str, Path],
    timeout: float,
    expected: Mapping[str, object],
) -> None:
    """Wait for the controller's started event; RunError unless it runs with ``expected``.

    The event reports every parameter's value as the node read it: read back
    from the node, the values the bag's custom_data was written from are
    checked before the plant starts (:func:`check_started_values`).
    """
    end = time.monotonic() + timeout
    while True:
        started = [e for e in read_events(events["controller"]) if e.kind == EVENT_STARTED]
        if started:
            check_started_values(expected, started[0])
            return
        if procs["controller"].poll() is not None:
            raise _stopped_early(
                "controller", procs["controller"], logs["controller"], events["controller"]
            )
        if time.monotonic() > end:
            raise RunError(f"the controller reported no started event within {timeout:g} s")
        time.sleep(EVENTS_POLL)


def check_started_values(expected: Mapping[str, object], started: Event) -> None:
    """RunError naming the first value of the controller's started event not in ``expected``.

    ``expected``: name -> value (:func:`start_values`), compared as an event
    carries it (a non-finite value as None); ``started``: the controller's
    started event, whose ``parameters`` are its values.
    """
    wire = parse_event(format_event(EVENT_STARTED, started.node, parameters=dict(expected)))
    for name, value in started["parameters"].items():
        if name in expected and wire["parameters"][name] != value:
            raise RunError(
                f"the controller started with {name}={value!r}, not {expected[name]!r} as "
                "rpr-run's parameter files give it: the bag would not record what it runs with"
            )


def _finished_event(plant_events: Path, plant_log: TextIO) -> Event:
    """The plant's finished event; RunError if it emitted none."""
    for event in reversed(read_events(plant_events)):
        if event.kind == EVENT_FINISHED:
            return event
    raise RunError("the plant ended without its finished event: " + _tail(plant_log))


def lost_messages(sent: Mapping[str, int], counts: Mapping[str, int]) -> dict[str, tuple[int, int]]:
    """The plant's topics of which the bag holds fewer messages than were sent.

    ``sent``: the plant's count per topic (the ``sent`` of its finished
    event); ``counts``: the bag's.  Returns topic -> (messages in the bag,
    messages sent), in the order of ``sent``.  A topic that the controller
    publishes on too (/diagnostics, one of :data:`CONTROLLER_TOPICS`) has
    no count of the plant's alone to compare, and is left out.
    """
    return {
        topic: (counts.get(topic, 0), number)
        for topic, number in sent.items()
        if topic not in CONTROLLER_TOPICS and counts.get(topic, 0) < number
    }


def check_complete(recorded: RecordedRun, finished: Event, realtime: bool) -> None:
    """The bag must hold every message the plant sent (:func:`lost_messages`), or RunError.

    In lockstep, each of its states must be answered in it, too.
    """
    lost = lost_messages(finished["sent"], recorded.counts)
    if lost:
        listing = ", ".join(f"{topic} {held} of {sent}" for topic, (held, sent) in lost.items())
        raise RunError(
            f"the bag lost messages that the plant sent: {listing} (the recorder fell behind "
            "the run)"
        )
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
        help="scenario id of config/scenarios.yaml (1..12, inconsistent, inconsistent-saturated, "
        "...; not a mechanism's scenario, which rpr-sim runs)",
    )
    parser.add_argument(
        "--bag",
        type=Path,
        metavar="DIR",
        help="bag directory to create; its parent is created if missing "
        "(default bags/<scenario>-<UTC time to the ms>-d<ROS domain>)",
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
        "--command-interface",
        choices=COMMAND_INTERFACES,
        default=COMMAND_INTERFACES[0],
        help="how the controller sends the efforts to the plant: joint_state (stamped "
        "JointState on /effort_commands) or forward_command (ros2_control's Float64MultiArray "
        f"on {TOPIC_FORWARD_COMMANDS}) (default %(default)s)",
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
        help=f"ROS domain id, 0..{DOMAIN_ID_MAX} (default: a free one "
        f"of {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]}, locked for the run so that concurrent "
        "runs never share it; a domain with other DDS participants is never used)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=600.0,
        metavar="S",
        help="wall-time limit of the run [s], > 0 (default 600)",
    )
    parser.add_argument(
        "--no-pinning",
        action="store_true",
        help="let the nodes run on any CPU (default: the "
        "controller alone on the second CPU, the plant and the recorder on the first)",
    )
    parser.add_argument(
        "--keep-logs",
        action="store_true",
        help="keep the nodes' logs, events and parameter files (the rpr-run-* temporary "
        "directory) after a successful run too; after a failure they are always kept",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    return parser


def check_bag_path(bag: Path) -> None:
    """A bag directory rpr-run can create: new, in a writable directory; ConfigError otherwise.

    A missing parent directory is created here, before anything starts.
    """
    if bag.exists() or bag.is_symlink():
        raise ConfigError(f"bag directory {bag} already exists; choose another --bag")
    parent = bag.parent
    if parent.exists() and not parent.is_dir():
        raise ConfigError(f"--bag {bag}: {parent} is a file, not a directory")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"--bag {bag}: its directory {parent} cannot be created ({exc.strerror or exc})"
        ) from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--bag {bag}: directory {parent} is not writable")


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rpr-run``; ``argv`` without the program name; returns the exit code.

    SIGINT and SIGTERM are :class:`StopSignals`'s while it runs.
    """
    args = build_parser().parse_args(argv)
    signals = StopSignals()
    previous = signals.install()
    try:
        return _run(args, signals)
    except KeyboardInterrupt:
        return fail(PROG, "interrupted (no node was running)", EXIT_INTERRUPTED)
    finally:
        if not signals.received:  # after one, later signals stay ignored up to the exit
            for signum, handler in previous.items():
                signal.signal(signum, handler)


def _run(args: argparse.Namespace, signals: StopSignals) -> int:
    """Check the input, lock a domain, run, summarise: the exit code."""
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        return fail(PROG, f"--timeout={args.timeout!r} must be a finite number of seconds > 0")
    if args.domain_id is not None and not 0 <= args.domain_id <= DOMAIN_ID_MAX:
        return fail(
            PROG, f"--domain-id={args.domain_id} is outside the accepted range [0, {DOMAIN_ID_MAX}]"
        )
    try:
        scenario = load_scenario(args.scenario, args.scenarios_file, warn=lambda m: warn(PROG, m))
        check_node_scenario(scenario)
        if args.params is not None:
            check_params_file(
                args.params, node_parameters(scenario, load_manipulator(), args.realtime)
            )
            duration, dt = run_timing(scenario, args.params)
            scenario = with_timing(scenario, duration, dt, load_manipulator(), str(args.params))
            check_node_values(
                node_parameters(scenario, load_manipulator(), args.realtime), args.params
            )
        if args.bag is not None:
            check_bag_path(args.bag)
    except ConfigError as exc:
        return fail(PROG, str(exc))
    warning = inconsistency_warning(scenario, load_manipulator())
    if warning is not None:
        print(f"{PROG}: warning: {warning}", file=sys.stderr)
    try:
        lease = allocate_domain(args.domain_id)
    except DomainError as exc:
        return fail(PROG, str(exc), 2 if args.domain_id is not None else 1)
    with lease:
        if args.domain_id is not None and (ports := dds_ports_in_use(lease.domain)):
            who = describe_foreign_nodes(node_environment(lease.domain), ports)
            return fail(
                PROG,
                f"ROS domain {lease.domain} is in use outside rpr-run: {who}; stop them, "
                "or choose another --domain-id or leave it out",
            )
        bag = args.bag
        if bag is None:
            bag = default_bag_path(file_name_part(scenario.id), f"d{lease.domain}")
            try:
                check_bag_path(bag)
            except ConfigError as exc:
                return fail(PROG, str(exc))
        plan = prepare(
            scenario,
            bag,
            args.realtime,
            lease.domain,
            args.params,
            (lease.fd,),
            pin=not args.no_pinning,
            command_interface=args.command_interface,
        )
        progress = None if args.quiet else Progress("simulated", scenario.duration)
        print(
            f"rpr-run: scenario {scenario.id}, {'realtime' if args.realtime else 'lockstep'}, "
            f"{args.command_interface}, ROS domain {lease.domain}, bag {bag}",
            file=sys.stderr,
        )
        try:
            wall, plant_summary = execute(plan, args.timeout, progress, signals)
            recorded = read_bag(bag)
            check_complete(recorded, plant_summary, args.realtime)
        except KeyboardInterrupt:
            kept = (
                f"the bag {bag} holds what was recorded up to the interrupt"
                if bag.exists()
                else "no bag was written"
            )
            return fail(
                PROG,
                f"interrupted; every node was stopped and {kept} "
                f"(node logs and events in {plan.workdir})",
                EXIT_INTERRUPTED,
            )
        except (RunError, BagError) as exc:
            return fail(PROG, f"{exc} (node logs and events in {plan.workdir})", 1)
    if args.keep_logs:
        print(f"rpr-run: node logs and events in {plan.workdir}", file=sys.stderr)
    else:
        shutil.rmtree(plan.workdir, ignore_errors=True)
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
