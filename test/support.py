"""The helpers the test modules share; no test module imports another.

Parameter sets and random states (the physics and law tests), the system's messages as
rclpy message objects built from the nodes' CDR bytes, a lockstep run's messages and bags
written as the recorder writes them (rosbags), a publisher of every topic, rpr-run of one
scenario, and readers of bags and of rpr-run's processes.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from mcap.exceptions import McapError
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

import rpr_mechanism.mechanism as engine
from rpr_analysis import record
from rpr_analysis.bagio import BagError, read_bag, read_messages_with_mcap
from rpr_analysis.metrics import EFFORT_COLUMNS
from rpr_analysis.offline import TimeSeries, simulate
from rpr_analysis.record import message_class, offered_qos
from rpr_analysis.scenarios import config_dir, load_manipulator, load_scenario, read_yaml
from rpr_interfaces.cdr import (
    clock_cdr,
    diagnostics_cdr,
    effort_command_cdr,
    joint_state_cdr,
    marker_array_cdr,
    pose_cdr,
    vector3_cdr,
)
from rpr_interfaces.contract import ACTUATED_JOINT_NAMES, CONTROLLER_STATUS, JOINT_NAMES, OK
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    PACKAGE,
    TOPIC_CLOCK,
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_PLATFORM_MARKERS,
    TOPIC_POSE,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
    TOPIC_TRUE_JOINT_STATES,
    TOPIC_TYPES,
)
from rpr_plant.markers import (
    DEFAULT_MARKERS_RATE,
    desired_pose_markers,
    marker_interval,
    plant_markers,
)
from rpr_plant.model import (
    ManipulatorParams,
    platform_pose,
    project_onto_loop_closure,
    singularity_distance,
)

__all__ = [
    "tmpfs",
    "random_consistent_states",
    "CUSTOM",
    "DEFAULT",
    "DT_NS",
    "OTHER",
    "PARAM_SETS",
    "PUBLISHED_STEPS",
    "Publisher",
    "RPR_RUN",
    "TS",
    "alive",
    "assert_markers_match_poses",
    "clock_message",
    "closed_bag_counts",
    "consistent_states",
    "diagnostics_message",
    "effort_command_message",
    "foreground_sigint",
    "joint_state_message",
    "line_scenario_file",
    "marker_array_message",
    "message",
    "messages_on_disk",
    "node_pids",
    "pose_message",
    "recorded_messages",
    "rows_on_disk",
    "run_messages",
    "run_scenario",
    "spin_until",
    "stamp_from_ns",
    "stamp_to_ns",
    "vector3_message",
    "wait_for",
    "write_bag",
    "write_recorded_bag",
]

DEFAULT = ManipulatorParams()
# Everything different from the defaults, alpha and beta != 0 in particular,
# unequal g_i and masses, so that a dropped or swapped parameter in a closed form shows up.
OTHER = ManipulatorParams(
    a=1.3,
    b=0.45,
    c=0.25,
    alpha=0.3,
    m1=2.5,
    m2=1.2,
    m3=1.7,
    m4=1.1,
    m5=0.8,
    I1=0.06,
    I2=0.025,
    I3=0.045,
    I4=0.035,
    I5=0.015,
    g1=0.12,
    g2=0.18,
    g3=0.16,
    g4=0.11,
    g5=0.21,
    beta=0.2,
    gravity=9.5,
)
PARAM_SETS = [pytest.param(DEFAULT, id="default"), pytest.param(OTHER, id="other")]


def consistent_states(
    p: ManipulatorParams, n: int, seed: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """N random (q, qd) on the loop closure with both legs longer than 0.3 m."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = rng.uniform(-3.0 * math.pi, 3.0 * math.pi, 5)
        q[[1, 3]] = rng.uniform(0.5, 1.5, 2)
        qc, qdc = project_onto_loop_closure(p, q, rng.normal(size=5))
        if qc[3] > 0.3:
            out.append((qc, qdc))
    return out


def stamp_from_ns(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def clock_message(ns: int) -> Clock:
    """:func:`rpr_interfaces.cdr.clock_cdr` as a message object."""
    return deserialize_message(clock_cdr(ns), Clock)


def joint_state_message(ns: int, q: np.ndarray, qd: np.ndarray, effort: np.ndarray) -> JointState:
    """:func:`rpr_interfaces.cdr.joint_state_cdr` as a message object."""
    return deserialize_message(joint_state_cdr(ns, q, qd, effort), JointState)


def effort_command_message(ns: int, efforts: np.ndarray) -> JointState:
    """:func:`rpr_interfaces.cdr.effort_command_cdr` as a message object."""
    return deserialize_message(effort_command_cdr(ns, efforts), JointState)


def pose_message(ns: int, x: np.ndarray) -> PoseStamped:
    """:func:`rpr_interfaces.cdr.pose_cdr` as a message object."""
    return deserialize_message(pose_cdr(ns, x), PoseStamped)


def vector3_message(ns: int, v: np.ndarray) -> Vector3Stamped:
    """:func:`rpr_interfaces.cdr.vector3_cdr` as a message object."""
    return deserialize_message(vector3_cdr(ns, v), Vector3Stamped)


def marker_array_message(ns: int, markers: list) -> MarkerArray:
    """:func:`rpr_interfaces.cdr.marker_array_cdr` as a message object."""
    return deserialize_message(marker_array_cdr(ns, markers), MarkerArray)


def diagnostics_message(
    ns: int, name: str, level: bytes, message: str, values: Mapping[str, object]
) -> DiagnosticArray:
    """:func:`rpr_interfaces.cdr.diagnostics_cdr` as a message object."""
    return deserialize_message(diagnostics_cdr(ns, name, level, message, values), DiagnosticArray)


TS = get_typestore(Stores.ROS2_JAZZY)

_TYPES = TS.types

DT_NS = 1_000_000
"""The control period of the runs and message streams of the tests [ns]."""

CUSTOM = {"scenario": "5", "sampling": "zoh"}


def _header(ns: int, frame_id: str = "world"):
    stamp = _TYPES["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return _TYPES["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def _joint_state(ns: int, names, position=(), velocity=(), effort=()):
    return _TYPES["sensor_msgs/msg/JointState"](
        header=_header(ns),
        name=list(names),
        position=np.array(position, dtype=np.float64),
        velocity=np.array(velocity, dtype=np.float64),
        effort=np.array(effort, dtype=np.float64),
    )


def _pose(ns: int, x):
    return _TYPES["geometry_msgs/msg/PoseStamped"](
        header=_header(ns),
        pose=_TYPES["geometry_msgs/msg/Pose"](
            position=_TYPES["geometry_msgs/msg/Point"](x=float(x[0]), y=float(x[1]), z=0.0),
            orientation=_TYPES["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=math.sin(0.5 * x[2]), w=math.cos(0.5 * x[2])
            ),
        ),
    )


def _diagnostics(ns: int, name: str, level: int, message: str, values: dict[str, str]):
    status = _TYPES["diagnostic_msgs/msg/DiagnosticStatus"](
        level=level,
        name=name,
        message=message,
        hardware_id=PACKAGE,
        values=[_TYPES["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()],
    )
    return _TYPES["diagnostic_msgs/msg/DiagnosticArray"](header=_header(ns, ""), status=[status])


def run_messages(series: TimeSeries, plant):
    """(topic, stamp, message) of a lockstep run in the order the nodes publish them."""
    applied = np.zeros(5)
    for k in range(len(series.t)):
        ns = k * DT_NS
        x = platform_pose(plant, series.q[k])
        yield TOPIC_CLOCK, ns, _TYPES["rosgraph_msgs/msg/Clock"](clock=_header(ns).stamp)
        yield (
            TOPIC_JOINT_STATES,
            ns,
            _joint_state(ns, JOINT_NAMES, series.q[k], series.qd[k], applied),
        )
        yield TOPIC_POSE, ns, _pose(ns, x)
        if k % 100 == 0:
            yield (
                TOPIC_DIAGNOSTICS,
                ns,
                _diagnostics(
                    ns,
                    "plant",
                    0,
                    "lockstep",
                    {
                        "mode": "lockstep",
                        "step": str(k),
                        "sim_time": repr(ns * 1e-9),
                        "rejected_commands": "0",
                        "late_commands": "0",
                        "missing_commands": "0",
                        "timeouts": "0",
                    },
                ),
            )
        yield (
            TOPIC_EFFORT_COMMANDS,
            ns,
            _joint_state(ns, ACTUATED_JOINT_NAMES, effort=series.efforts[k]),
        )
        yield TOPIC_DESIRED_POSE, ns, _pose(ns, x + series.error[k])
        ex, ey, eth = map(float, series.error[k])
        yield (
            TOPIC_TRACKING_ERROR,
            ns,
            _TYPES["geometry_msgs/msg/Vector3Stamped"](
                header=_header(ns), vector=_TYPES["geometry_msgs/msg/Vector3"](x=ex, y=ey, z=eth)
            ),
        )
        saturated = [n for n, hit in zip(EFFORT_COLUMNS, series.limited[k]) if hit]
        yield (
            TOPIC_DIAGNOSTICS,
            ns,
            _diagnostics(
                ns,
                CONTROLLER_STATUS,
                1 if saturated else 0,
                "modified" if series.mode[k] else "regular",
                {
                    "mode": str(int(series.mode[k])),
                    "singularity_distance": repr(float(series.distance[k])),
                    "saturated": ",".join(saturated),
                    "demanded": ",".join(map(repr, series.demanded[k].tolist())),
                    "nonfinite_count": "0",
                },
            ),
        )
        applied = np.array(
            [series.efforts[k][0], series.efforts[k][1], 0.0, series.efforts[k][2], 0.0]
        )


def write_bag(
    path: Path,
    messages,
    topics=tuple(TOPIC_TYPES),
    compress: bool = True,
    custom: dict[str, str] = CUSTOM,
) -> dict[str, int]:
    """A bag like rpr-record writes (MCAP, zstd chunks, version 9); the count per topic.

    ``custom``: its custom_data (default: scenario 5's, as older rpr-run bags have it).
    """
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    for key, value in custom.items():
        writer.set_custom_data(key, value)
    counts = dict.fromkeys(topics, 0)
    with writer:
        qos = [offered_qos(STEP_QOS)]
        connections = {
            t: writer.add_connection(t, TOPIC_TYPES[t], typestore=TS, offered_qos_profiles=qos)
            for t in topics
        }
        for topic, ns, msg in messages:
            if topic in connections:
                writer.write(connections[topic], ns, TS.serialize_cdr(msg, TOPIC_TYPES[topic]))
                counts[topic] += 1
    return counts


def line_scenario_file(path: Path, scenario: str, duration: float) -> Path:
    """Write a scenario file holding ``scenario``: the first 0.3 m of the thesis' line, cubic.

    ``duration`` [s]; the time law's midpoint is half of it.  The run never nears the
    singularity.
    """
    data = read_yaml(config_dir() / "scenarios.yaml")
    defaults = dict(data["defaults"], duration=duration, t_d=duration / 2, trajectory="cubic")
    defaults["path"] = dict(defaults["path"], length=0.3)
    path.write_text(yaml.safe_dump({"defaults": defaults, "scenarios": {scenario: {}}}))
    return path


def write_recorded_bag(
    path: Path,
    steps: int | None = None,
    duration: str = "1.0",
    scenario: str = "5",
    custom: dict[str, str] | None = None,
) -> None:
    """A scenario (5: 1001 states) written as the recorder writes it, its first ``steps`` only.

    ``custom``: custom_data besides the scenario id, mode, duration and dt.
    """
    series = simulate(load_scenario(scenario), load_manipulator(), "zoh")
    writer = record.ChunkedWriter(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    for key, value in {
        "scenario": scenario,
        "mode": "lockstep",
        "duration": duration,
        "dt": "0.001",
        **(custom or {}),
    }.items():
        writer.set_custom_data(key, value)
    writer.open()
    qos = [record.offered_qos(STEP_QOS)]
    connections = {
        t: writer.add_connection(t, TOPIC_TYPES[t], typestore=TS, offered_qos_profiles=qos)
        for t in TOPIC_TYPES
    }
    for topic, ns, msg in run_messages(series, load_manipulator()):
        if steps is None or ns < steps * 1_000_000:
            writer.write(connections[topic], ns, TS.serialize_cdr(msg, TOPIC_TYPES[topic]))
    writer.close()


PUBLISHED_STEPS = 40
"""Messages per topic that :class:`Publisher` publishes."""


_Q_MARKERS = np.array([1.0439, 1.1960, 1.7023, 0.7729, 5.5501])
"""Joints drawn by the markers (the thesis' initial pose; the loop closure does not matter)."""


def message(topic: str, k: int):
    """Message k of a topic, built like the nodes build it, stamped k * 1 ms."""
    ns = k * DT_NS
    x = np.array([0.1 * k, 0.2, 0.01 * k])
    return {
        TOPIC_JOINT_STATES: lambda: joint_state_message(
            ns, np.arange(5.0) + k, np.arange(5.0) - k, np.zeros(5)
        ),
        TOPIC_TRUE_JOINT_STATES: lambda: joint_state_message(
            ns, np.arange(5.0) + k, np.arange(5.0) - k, np.zeros(5)
        ),
        TOPIC_EFFORT_COMMANDS: lambda: effort_command_message(ns, np.array([k, 2.0 * k, 3.0 * k])),
        TOPIC_CLOCK: lambda: clock_message(ns),
        TOPIC_POSE: lambda: pose_message(ns, x),
        TOPIC_DESIRED_POSE: lambda: pose_message(ns, x + 0.001),
        TOPIC_TRACKING_ERROR: lambda: vector3_message(ns, np.array([1e-3, -2e-3, 3e-3 * k])),
        TOPIC_SINGULARITY_DISTANCE: lambda: vector3_message(ns, np.array([0.1 * k, 0.01, 0.02])),
        TOPIC_PLATFORM_MARKERS: lambda: marker_array_message(
            ns, plant_markers(ManipulatorParams(), _Q_MARKERS + 0.001 * k, 0.01)
        ),
        TOPIC_CONTROLLER_MARKERS: lambda: marker_array_message(
            ns, desired_pose_markers(ManipulatorParams(), x)
        ),
        TOPIC_DIAGNOSTICS: lambda: diagnostics_message(
            ns,
            "controller",
            OK,
            "regular",
            {
                "mode": 0,
                "singularity_distance": repr(0.5),
                "saturated": "",
                "demanded": "1.0,2.0,3.0",
                "nonfinite_count": 0,
            },
        ),
    }[topic]()


class Publisher(Node):
    """One publisher per topic of the system."""

    def __init__(self, context) -> None:
        super().__init__("test_publisher", context=context)
        self.pubs = {
            topic: self.create_publisher(message_class(msgtype), topic, STEP_QOS)
            for topic, msgtype in TOPIC_TYPES.items()
        }

    def matched(self) -> bool:
        return all(p.get_subscription_count() >= 1 for p in self.pubs.values())

    def publish_all(self) -> None:
        for k in range(PUBLISHED_STEPS):
            for topic, pub in self.pubs.items():
                pub.publish(message(topic, k))


def spin_until(executor, condition, timeout: float = 30.0) -> None:
    """Spin ``executor`` until ``condition()`` holds; fail after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        executor.spin_once(timeout_sec=0.05)


RPR_RUN = str(Path(sys.executable).with_name("rpr-run"))


def run_scenario(
    root: Path, sid: str, *options: str
) -> tuple[Path, subprocess.CompletedProcess, Path]:
    """A lockstep rpr-run of scenario ``sid`` below ``root``: the bag, the process, its workdir.

    ``options``: more of rpr-run's options.
    """
    from conftest import next_domain_id

    bag = root / f"scenario-{sid}"
    temp = root / f"tmp-{sid}"
    temp.mkdir()
    done = subprocess.run(
        [
            RPR_RUN,
            "--scenario",
            sid,
            "--bag",
            str(bag),
            "--quiet",
            "--keep-logs",
            "--domain-id",
            str(next_domain_id()),
            *options,
        ],
        capture_output=True,
        text=True,
        timeout=240,
        env=dict(os.environ, TMPDIR=str(temp)),
    )
    assert done.returncode == 0, done.stderr
    (workdir,) = temp.glob("rpr-run-*")
    return bag, done, workdir


def recorded_messages(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """(log time [ns], message) of every topic of a bag."""
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([bag]) as reader:
        for connection, log_time, data in reader.messages():
            msg = reader.deserialize(data, connection.msgtype)
            out.setdefault(connection.topic, []).append((log_time, msg))
    return out


def assert_markers_match_poses(m: dict[str, list[tuple[int, object]]]) -> None:
    """In a 1 s bag: P and the desired P equal the poses of the same stamp, at 50 Hz, red iff < eps.

    Exact comparisons: the plant and the controller write the same floats into
    the pose, the markers and the singularity distance.
    """
    poses = {t: msg.pose for t, msg in m[TOPIC_POSE]}
    desired = {t: msg.pose for t, msg in m[TOPIC_DESIRED_POSE]}
    distance = {t: msg.vector for t, msg in m[TOPIC_SINGULARITY_DISTANCE]}
    joints = {t: np.array(msg.position) for t, msg in m[TOPIC_JOINT_STATES]}
    markers_every = marker_interval(DEFAULT_MARKERS_RATE, 0.001)
    expected = [k * 1_000_000 for k in range(0, 1001, markers_every)]
    assert [t for t, _ in m[TOPIC_PLATFORM_MARKERS]] == expected
    red = []
    for t, array in m[TOPIC_PLATFORM_MARKERS]:
        assert {stamp_to_ns(marker.header.stamp) for marker in array.markers} == {t}
        sphere = next(marker for marker in array.markers if marker.ns == "P")
        assert sphere.pose == poses[t]
        singular = next(mk for mk in array.markers if (mk.ns, mk.id) == ("singularity", 0))
        d = distance[t]
        assert d.x == singularity_distance(joints[t])
        red.append(singular.action == Marker.ADD)
        assert red[-1] == (d.x < d.y)
    assert any(red) and not all(red)
    (path_time, path), *answers = m[TOPIC_CONTROLLER_MARKERS]
    assert path_time == 0 and [mk.ns for mk in path.markers] == ["desired_path"]
    assert [t for t, _ in answers] == expected
    for t, array in answers:
        sphere = next(marker for marker in array.markers if marker.id == 1)
        assert sphere.ns == "desired_pose" and sphere.pose == desired[t]


def messages_on_disk(mcap: Path) -> int:
    """Messages in the complete records of an .mcap file that may still be being written."""
    count = 0
    with open(mcap, "rb") as fh:
        try:
            for entry in StreamReader(fh).records:
                count += isinstance(entry, Message)
        except (McapError, ValueError):
            pass
    return count


def rows_on_disk(bag: Path) -> int:
    """Control steps :func:`read_bag` rebuilds from what is on disk now (0 if none yet)."""
    try:
        return len(read_bag(bag).series.t)
    except BagError:
        return 0


def wait_for(condition: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
    """Poll ``condition()`` every 50 ms until it holds; fail naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def closed_bag_counts(bag: Path, one_per_step: bool = True) -> dict[str, int]:
    """Messages per topic of a cleanly closed bag; metadata.yaml, rosbags and mcap must agree.

    With ``one_per_step`` (the streams of :func:`publish_steps`) every topic
    holds the steps 0, 1, ... n-1 in order: nothing lost in the middle.
    """
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    listed = {
        e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]
    }
    counts = dict.fromkeys(listed, 0)
    with AnyReader([bag]) as reader:
        for connection, log_time, _ in reader.messages():
            if one_per_step:
                assert log_time == counts[connection.topic] * DT_NS, connection.topic
            counts[connection.topic] += 1
    assert counts == listed == read_messages_with_mcap(bag)
    assert info["message_count"] == sum(counts.values())
    return counts


def node_pids(run_pid: int) -> dict[str, int]:
    """PIDs of rpr-run's children by node module (rpr_analysis.record, ...).

    A thread of rpr-run or a child can end while it is read; what vanished is left out.
    """
    pids = {}
    for task in Path(f"/proc/{run_pid}/task").iterdir():
        try:
            children = (task / "children").read_text().split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        for pid in children:
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except (FileNotFoundError, ProcessLookupError):
                continue
            if b"-m" in argv:
                pids[argv[argv.index(b"-m") + 1].decode()] = int(pid)
    return pids


def alive(pid: int) -> bool:
    """A process exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def random_consistent_states(mechanism: engine.Mechanism, count: int, seed: int):
    """Closed configurations near home and velocities in the null space of Gamma^G.

    The joints are perturbed, the loop closed by Newton's method; away from drive singularities.
    """
    rng = np.random.default_rng(seed)
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    states = []
    while len(states) < count:
        guess = mechanism.home + rng.normal(scale=0.05, size=mechanism.home.shape)
        q, residual = engine.solve_closure(mechanism, guess, fixed=mechanism.actuated)
        if residual > 1e-12 or engine.singularity_distance(mechanism, q) < 0.05:
            continue
        null = np.linalg.svd(engine.gamma(mechanism, q)[:k])[2][k:].T
        states.append((q, null @ rng.normal(size=null.shape[1])))
    return np.array([s[0] for s in states]), np.array([s[1] for s in states])


@contextmanager
def tmpfs(mount: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` (mount's -o size=, e.g. "100k") at ``mount`` (root only: else skip)."""
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=True)


def foreground_sigint() -> None:
    """``preexec_fn`` of a process that a test stops as a terminal's Ctrl-C would: SIGINT default.

    A job that a non-interactive shell starts in the background (``make test &``, a CI
    runner) inherits SIGINT ignored, and so does every process it starts; Python then
    installs no KeyboardInterrupt handler, and a tool that relies on it ignores the test's
    SIGINT.  A terminal's foreground job has SIGINT at its default.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
