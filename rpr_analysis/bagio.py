"""Reading recorded runs back: a rosbag2 MCAP bag -> :class:`~rpr_analysis.offline.TimeSeries`.

No rclpy here: the bag is read with rosbags (and, for an .mcap without its
metadata.yaml, with Foxglove's ``mcap`` stream reader), messages are
deserialised with a rosbags typestore built from the definitions stored in
the bag.

The time series has one row per /joint_states message k (t = stamp * 1e-9,
q, qd), joined by header stamp with the controller's answer to it: the
/effort_commands message (efforts), /controller/tracking_error (error) and
the "controller" status of /diagnostics (mode, singularity distance,
demanded efforts, saturated actuators).  A run with measurement noise has
the plant's true state on /plant/true_joint_states as well: the series then
holds the true q and qd, the true singularity distance and the true error
x_d - x, from /platform/desired_pose and the plant's /platform/pose, so
that reports judge what the manipulator did rather than what the
controller saw (:attr:`RecordedRun.noisy`).  States left unanswered at the end
(a run cut short) are dropped; in a lockstep run a state left unanswered
before answered ones means messages were lost and is an error, while a
realtime run (custom_data ``mode=realtime``) legitimately skips states the
controller had no time for: those rows are dropped and counted.

A run over the forward_command interface (custom_data
``command_interface=forward_command``, or a bag with
/effort_controller/commands and no /effort_commands) has unstamped commands
(std_msgs/Float64MultiArray, values T1, F1, F2): the n-th command, in the
bag's order, answers the n-th answered state (the controller sends one
command with each tracking error and status, in the order of the states;
:mod:`rpr_interfaces.command_interface`).  In lockstep the pairing is
checked: the plant reports the efforts it integrated into state k + 1 in its
effort field, which must be command k; a command lost or rejected on the way
is an error.

A bag without metadata.yaml (its recorder was killed, or its disk filled
up) is read from its .mcap file alone, as far as it is complete: every whole
chunk before the point where the file ends.  Its custom_data then comes from
the MCAP metadata record :data:`EARLY_CUSTOM_DATA` that the recorder writes
at the start of the file.  :class:`RecordedRun` says whether the bag is
truncated: its file ends early, or it holds fewer states than the plant was
to publish (from the ``duration`` and ``dt`` that rpr-run writes into
custom_data).

A bag with a record in the middle of its .mcap file that cannot be read (a
chunk that does not decompress: the file was damaged) is read up to that
record, and :attr:`RecordedRun.corruption` names it; it is truncated too.
Unlike a file that ends early, that file goes on after the bad record (or
ends with its footer's magic bytes).

The /parameter_events a bag holds become :class:`ParameterChange` records
(the parameters a node changed, and the first control step they apply to:
the recorder logs each event right after the newest command written before
it, :func:`parameter_event_log_time`); :meth:`RecordedRun.in_force` gives a
parameter's value at every step of the series.

:func:`read_raw_messages` hands over every message undecoded instead (CDR
bytes, log time, type and offered QoS of its topic), for ``rpr-replay``;
:func:`robot_description` the URDF text the plant published on
/robot_description (the recorder logs it at :data:`ROBOT_DESCRIPTION_LOG_TIME`).
"""

from __future__ import annotations

import math
import os
import struct
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, NamedTuple

import numpy as np
import yaml
import zstandard
from mcap.exceptions import InvalidMagic, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

if sys.version_info >= (3, 14):  # rosbags' zstd, as rosbags imports it
    from compression import zstd
else:
    from backports import zstd

from rpr_analysis.offline import TimeSeries
from rpr_control.law import wrap_angle
from rpr_interfaces.command_interface import (
    FORWARD_COMMAND,
    FORWARD_COMMAND_TYPE,
    TOPIC_FORWARD_COMMANDS,
)
from rpr_interfaces.contract import (
    ACTUATED_JOINT_NAMES,
    CONTROLLER_STATUS,
    JOINT_NAMES,
    ContractError,
    ControllerStatus,
)
from rpr_interfaces.topics import (
    RECORDED_TOPIC_TYPES,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_PARAMETER_EVENTS,
    TOPIC_POSE,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_TRACKING_ERROR,
    TOPIC_TRUE_JOINT_STATES,
    TOPIC_TYPES,
)
from rpr_mechanism.yaml_files import load_yaml
from rpr_plant.model import singularity_distance

__all__ = [
    "EARLY_CUSTOM_DATA",
    "ROBOT_DESCRIPTION_LOG_TIME",
    "SERIES_TOPICS",
    "TRUTH_TOPICS",
    "BagError",
    "ParameterChange",
    "RawBag",
    "RawMessage",
    "RecordedRun",
    "expected_states",
    "parameter_event_log_time",
    "read_bag",
    "read_messages_with_mcap",
    "read_raw_messages",
    "robot_description",
]

SERIES_TOPICS: dict[str, str] = {
    topic: TOPIC_TYPES[topic]
    for topic in (
        TOPIC_JOINT_STATES,
        TOPIC_EFFORT_COMMANDS,
        TOPIC_TRACKING_ERROR,
        TOPIC_DIAGNOSTICS,
    )
}
"""The topics (and their types) the time series is rebuilt from."""

TRUTH_TOPICS: dict[str, str] = {
    topic: TOPIC_TYPES[topic] for topic in (TOPIC_TRUE_JOINT_STATES, TOPIC_POSE, TOPIC_DESIRED_POSE)
}
"""The topics of the true state and tracking error of a run with measurement noise."""

EARLY_CUSTOM_DATA = "rpr_custom_data"
"""Name of the MCAP metadata record, right after the header, that holds the recorder's
custom_data: a file cut short (no summary, so no rosbag2 record) still tells what run it is."""

ROBOT_DESCRIPTION_LOG_TIME = 0
"""Log time [ns] the recorder gives /robot_description, which has no stamp: the run's start."""

PARAMETER_VALUE_FIELDS: dict[int, str] = {
    1: "bool_value",
    2: "integer_value",
    3: "double_value",
    4: "string_value",
    5: "byte_array_value",
    6: "bool_array_value",
    7: "integer_array_value",
    8: "double_array_value",
    9: "string_array_value",
}
"""The field of an rcl_interfaces/msg/ParameterValue holding the value of each type
(rcl_interfaces/msg/ParameterType's numbers; 0, not set, has none)."""

_TRUNCATED = (McapError, struct.error, ValueError, OverflowError, zstandard.ZstdError)
"""What the mcap stream reader raises where a file ends in the middle of a record, or where
a record (a chunk) in the middle of it cannot be read."""

_UNREADABLE_CHUNK = (
    ReaderError,
    zstd.ZstdError,
    struct.error,
    ValueError,
    IndexError,
    OverflowError,
)
"""What rosbags' MCAP reader raises, while it reads the messages, for a chunk it cannot read."""


class BagError(ValueError):
    """A bag cannot be read or lacks what a time series needs; the text says why."""


def parameter_event_log_time(newest_command_ns: int) -> int:
    """The log time [ns] the recorder gives a /parameter_events message.

    ``newest_command_ns``: the stamp of the newest /effort_commands message
    written before it (-1 before any).  One nanosecond later: a change made
    after the controller answered the state stamped t applies from the first
    state stamped after t, i.e. from the first step stamped at or after this
    log time.  Exact when the recorder keeps pace with the controller; a
    recorder that lags behind places the change earlier, by its lag.
    """
    return newest_command_ns + 1


@dataclass(frozen=True)
class ParameterChange:
    """The parameters one node changed while it was recorded (one /parameter_events message).

    node: its fully qualified name ("/controller"); from_ns: the message's
    log time [ns] (:func:`parameter_event_log_time`): the change applies to
    the control steps stamped at or after it; values: name -> new value (the
    event's changed parameters; its declarations and deletions are left out).
    """

    node: str
    from_ns: int
    values: dict[str, object]


def _parameter_value(value: object) -> object:
    """The Python value of a deserialised rcl_interfaces/msg/ParameterValue (None: not set)."""
    field_name = PARAMETER_VALUE_FIELDS.get(int(value.type))
    if field_name is None:
        return None
    held = getattr(value, field_name)
    return held.tolist() if isinstance(held, np.ndarray) else held


@dataclass
class RecordedRun:
    """A run read back from a bag.

    series: the rebuilt time series; counts: messages per topic in the bag;
    custom_data: metadata.yaml's custom_data (empty if none); topics: topic ->
    message type of every topic present; complete: False when the bag was
    read from an .mcap file that ends early (no summary), or that is
    corrupted (see ``corruption``); unanswered: states
    of a realtime run that the controller skipped; expected_states: how many
    /joint_states messages a whole run holds (None if the bag does not say);
    noisy: the run's measurement was noisy, so the series' q, qd, error and
    distance are the true state's (see the module docstring), not the
    controller's view; parameter_changes: the recorded /parameter_events
    changes, in log-time order; corruption: the sentence naming the record
    of the .mcap file that cannot be read (None if there is none), the
    series holds what comes before it.
    """

    series: TimeSeries
    counts: dict[str, int]
    custom_data: dict[str, str]
    topics: dict[str, str]
    complete: bool
    unanswered: int = 0
    expected_states: int | None = None
    noisy: bool = False
    parameter_changes: tuple[ParameterChange, ...] = ()
    corruption: str | None = None

    def first_row(self, change: ParameterChange) -> int:
        """The row of the series from which ``change`` applies (the row count if none)."""
        stamps = np.rint(self.series.t * 1e9).astype(np.int64)
        return int(np.searchsorted(stamps, change.from_ns, side="left"))

    def in_force(self, node: str, name: str, start: object) -> list[object]:
        """The value of ``node``'s parameter ``name`` at each row of the series.

        ``start``: its value before the first recorded change (what the run
        was started with); then each change applies from its :meth:`first_row` on.
        """
        values, value, first = [], start, 0
        for change in self.parameter_changes:
            if change.node != node or name not in change.values:
                continue
            row = self.first_row(change)
            values += [value] * (row - first)
            value, first = change.values[name], row
        return values + [value] * (len(self.series.t) - first)

    @property
    def states(self) -> int:
        """The /joint_states messages the bag holds."""
        return self.counts.get(TOPIC_JOINT_STATES, 0)

    @property
    def steps(self) -> int:
        """The control steps of the series: the states with their answer (the report's count)."""
        return len(self.series.t)

    @property
    def truncated(self) -> bool:
        """Whether the bag lacks part of its run: its file ends early, or states are missing."""
        return not self.complete or (
            self.expected_states is not None and self.states < self.expected_states
        )

    def truncation(self) -> str:
        """What is missing, in one sentence ('' if the bag is whole)."""
        if not self.truncated:
            return ""
        what = "corrupted" if self.corruption else "truncated"
        cut = "" if self.complete or self.corruption else " (its .mcap file ends early)"
        last = float(self.series.t[-1]) if len(self.series.t) else 0.0
        if self.expected_states is None:
            return (
                f"the bag is {what}{cut}: {self.steps} control steps recorded up to "
                f"t = {last:g} s, of an unknown number expected (no plant duration and dt "
                "in its custom_data)"
            )
        return (
            f"the bag is {what}{cut}: {self.steps} of the {self.expected_states} control "
            f"steps expected are recorded (up to t = {last:g} s)"
        )


def expected_states(custom_data: dict[str, str]) -> int | None:
    """States a whole run publishes, round(duration / dt) + 1, from custom_data; None if absent."""
    try:
        duration, dt = float(custom_data["duration"]), float(custom_data["dt"])
    except (KeyError, ValueError):
        return None
    if not (math.isfinite(duration) and math.isfinite(dt) and duration > 0 < dt):
        return None
    return round(duration / dt) + 1


@dataclass
class _Contents:
    """What a storage reader hands over: every topic, counts, the series topics' messages."""

    topics: dict[str, str]
    counts: dict[str, int]
    messages: dict[str, list]
    custom_data: dict[str, str]
    complete: bool
    parameter_changes: list[ParameterChange]
    corruption: str | None = None


_DECODED: dict[str, str] = {
    **SERIES_TOPICS,
    **TRUTH_TOPICS,
    TOPIC_PARAMETER_EVENTS: RECORDED_TOPIC_TYPES[TOPIC_PARAMETER_EVENTS],
    TOPIC_FORWARD_COMMANDS: FORWARD_COMMAND_TYPE,
}
"""The topics :func:`_collect` deserialises (those of another type are only counted)."""


def _collect(
    path: Path,
    topics: dict[str, str],
    stream: Iterator[tuple[str, int, bytes]],
    deserialize: Callable[[bytes, str], object],
) -> tuple[dict[str, int], dict[str, list], list[ParameterChange]]:
    """Count every message; deserialise those of the series, the truth and the parameter events.

    Only messages of the right type of :data:`SERIES_TOPICS`,
    :data:`TRUTH_TOPICS`, the forward commands and /parameter_events are deserialised.
    ``stream``: (topic, log time [ns], CDR bytes); ``topics`` (topic -> type)
    may grow while it is read.  Returns the counts, the decoded topics'
    messages and the parameter changes in log-time order.
    """
    counts: dict[str, int] = {}
    messages: dict[str, list] = {
        topic: [] for topic in (*SERIES_TOPICS, *TRUTH_TOPICS, TOPIC_FORWARD_COMMANDS)
    }
    changes: list[ParameterChange] = []
    for topic, log_ns, data in stream:
        counts[topic] = counts.get(topic, 0) + 1
        if topics[topic] != _DECODED.get(topic):
            continue
        try:
            message = deserialize(data, topics[topic])
            if topic == TOPIC_PARAMETER_EVENTS:
                values = {p.name: _parameter_value(p.value) for p in message.changed_parameters}
                if values:
                    changes.append(ParameterChange(message.node, log_ns, values))
            else:
                messages[topic].append(message)
        except (
            AnyReaderError,
            SerdeError,
            TypesysError,
            ValueError,
            IndexError,
            struct.error,
        ) as exc:
            raise BagError(
                f"{path}: message {counts[topic]} of {topic} cannot be deserialised ({exc})"
            ) from None
    changes.sort(key=lambda c: c.from_ns)
    return {topic: counts.get(topic, 0) for topic in topics}, messages, changes


def _custom_data(info: object) -> dict[str, str]:
    """custom_data of a rosbag2 bagfile-information mapping, as str -> str."""
    custom = info.get("custom_data") if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in (custom or {}).items()}


def _read_directory(path: Path) -> _Contents:
    """A bag directory with its metadata.yaml, through rosbags' AnyReader."""
    meta = path / "metadata.yaml"
    stopped: list[str] = []
    try:
        info = load_yaml(meta.read_text(encoding="utf-8"))
        with AnyReader([path]) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            counts, messages, changes = _collect(
                path,
                topics,
                _until_unreadable(
                    path, ((c.topic, ns, data) for c, ns, data in reader.messages()), stopped
                ),
                reader.deserialize,
            )
    except UnicodeDecodeError as exc:
        raise BagError(_not_utf8(meta, exc)) from None
    except (AnyReaderError, ReaderError, OSError, yaml.YAMLError) as exc:
        raise BagError(f"{path}: the bag is unreadable or truncated ({exc})") from None
    info = info.get("rosbag2_bagfile_information") if isinstance(info, dict) else None
    corruption = stopped[0] if stopped else None
    return _Contents(
        topics, counts, messages, _custom_data(info), corruption is None, changes, corruption
    )


def _until_unreadable(path: Path, stream: Iterable, stopped: list[str]) -> Iterator:
    """The items of rosbags' ``stream`` of a bag up to a chunk it cannot read.

    There the items end, and the sentence naming the corruption is appended
    to ``stopped``.
    """
    try:
        yield from stream
    except _UNREADABLE_CHUNK as exc:
        stopped.append(
            f"{path}: is corrupted: a chunk of its .mcap file cannot be read "
            f"({exc or type(exc).__name__})"
        )


def _not_utf8(meta: Path, exc: UnicodeDecodeError) -> str:
    """The error for a metadata.yaml that is not UTF-8 text."""
    return f"{meta}: is not UTF-8 text (byte {exc.start} cannot be decoded); it must be YAML"


class _McapScan:
    """The records of one .mcap file, front to back, as far as the file is complete.

    After :meth:`messages` is exhausted: ``topics`` (topic -> type),
    ``info`` (the rosbag2 metadata record, if the file has one),
    ``early_custom_data`` (the :data:`EARLY_CUSTOM_DATA` record's, if any),
    ``whole`` (True if the file ended with its footer) and ``corruption``
    (the sentence naming a record in the middle of the file that cannot be
    read, where the records end; None if the file is whole or only ends early).
    """

    def __init__(self, fh: BinaryIO) -> None:
        self.typestore = get_typestore(Stores.EMPTY)
        self.topics: dict[str, str] = {}
        self.info: object = None
        self.early_custom_data: dict[str, str] = {}
        self.whole = False
        self.corruption: str | None = None
        self._fh = fh
        self._reader = StreamReader(fh, emit_chunks=True)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}

    def _records(self) -> Iterator[object]:
        start, what = 0, "record"  # the record being read: where it starts, what it is
        try:
            for record in self._reader.records:
                if not isinstance(record, Chunk):
                    yield record
                elif record.compression or len(record.data) == record.uncompressed_size:
                    what = "chunk"
                    yield from breakup_chunk(record)
                else:
                    return
                start, what = self._fh.tell(), "record"
        except InvalidMagic:
            raise
        except _TRUNCATED as exc:
            self.corruption = self._corruption(f"the {what} at byte {start}", exc)
            return
        self.whole = True

    def undefined_channel(self, message: Message) -> str:
        """The sentence naming a message record whose channel the file does not define."""
        return (
            f"{self._fh.name}: is corrupted: a message record names channel "
            f"{message.channel_id}, which the file does not define"
        )

    def _corruption(self, record: str, exc: Exception) -> str | None:
        """The sentence naming the unreadable ``record``; None if the file ends in it.

        The record is corrupted, not cut off, if the file goes on after it or
        ends with the MCAP magic bytes its footer ends with (those it starts with).
        """
        end = self._fh.tell()
        size = os.fstat(self._fh.fileno()).st_size
        self._fh.seek(0)
        head = self._fh.read(MAGIC_SIZE)
        self._fh.seek(max(size - MAGIC_SIZE, 0))
        if end >= size and self._fh.read(MAGIC_SIZE) != head:
            return None
        return (
            f"{self._fh.name}: is corrupted: {record} (of {size}) cannot be read "
            f"({exc or type(exc).__name__})"
        )

    def messages(self) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time [ns], CDR bytes) of every complete message."""
        for record in self._records():
            if isinstance(record, Schema):
                self._schemas[record.id] = record
                self.typestore.register(get_types_from_msg(record.data.decode(), record.name))
            elif isinstance(record, Channel):
                self._channels[record.id] = record
                self.topics[record.topic] = self._schemas[record.schema_id].name
            elif isinstance(record, Message):
                if record.channel_id not in self._channels:
                    self.corruption = self.undefined_channel(record)
                    return
                yield self._channels[record.channel_id].topic, record.log_time, record.data
            elif isinstance(record, Metadata) and record.name == "rosbag2":
                self.info = load_yaml(record.metadata.get("serialized_metadata", ""))
            elif isinstance(record, Metadata) and record.name == EARLY_CUSTOM_DATA:
                self.early_custom_data = {str(k): str(v) for k, v in record.metadata.items()}


def _read_mcap(mcap: Path) -> _Contents:
    """One .mcap file alone (no metadata.yaml): every complete record."""
    try:
        with open(mcap, "rb") as fh:
            scan = _McapScan(fh)
            counts, messages, changes = _collect(
                mcap, scan.topics, scan.messages(), scan.typestore.deserialize_cdr
            )
    except InvalidMagic:
        raise BagError(f"{mcap}: is not an MCAP file (its magic bytes are wrong)") from None
    except (OSError, KeyError, TypesysError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(f"{mcap}: the .mcap file is unreadable ({exc})") from None
    custom_data = _custom_data(scan.info) or scan.early_custom_data
    return _Contents(
        scan.topics, counts, messages, custom_data, scan.whole, changes, scan.corruption
    )


def _single_mcap(path: Path) -> Path | None:
    """The one .mcap file of a bag directory (None if there is none)."""
    mcaps = sorted(path.glob("*.mcap"))
    if len(mcaps) > 1:
        raise BagError(
            f"{path}: holds {len(mcaps)} .mcap files and no metadata.yaml telling "
            "which belong to the bag"
        )
    return mcaps[0] if mcaps else None


def _locate(path: Path) -> tuple[Path | None, Path | None]:
    """(bag directory with metadata.yaml, None) or (None, the .mcap file to read alone)."""
    if not path.exists():
        raise BagError(f"{path}: does not exist")
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(f"{path}: is neither a rosbag2 bag directory nor an .mcap file")
        return None, path
    if (path / "metadata.yaml").is_file():
        return path, None
    mcap = _single_mcap(path)
    if mcap is None:
        raise BagError(f"{path}: is not a rosbag2 bag (no metadata.yaml and no .mcap file)")
    return None, mcap


def _read_storage(path: Path) -> _Contents:
    """The contents of a bag directory, or of a bare .mcap file."""
    directory, mcap = _locate(path)
    return _read_directory(directory) if directory is not None else _read_mcap(mcap)


def _stamp_ns(header: object) -> int:
    """Integer nanoseconds of a std_msgs/Header's stamp."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _by_stamp(path: Path, topic: str, items: Iterable[tuple[int, object]]) -> dict[int, object]:
    """Items keyed by stamp [ns]; BagError for two with the same stamp."""
    table: dict[int, object] = {}
    for ns, item in items:
        if ns in table:
            raise BagError(f"{path}: {topic} holds two messages stamped {ns * 1e-9!r} s")
        table[ns] = item
    return table


def _stack(path: Path, what: str, rows: list, width: int) -> np.ndarray:
    """Rows of floats as an (N, width) array; BagError if a row has another length."""
    try:
        arr = np.array(rows, dtype=np.float64)
    except ValueError:
        arr = np.zeros(0)
    if arr.shape != (len(rows), width):
        raise BagError(f"{path}: {what} must hold {width} values in every message")
    return arr


def _check_names(
    path: Path, topic: str, table: dict[int, object], stamps: list[int], expected: tuple[str, ...]
) -> None:
    for ns in stamps:
        if list(table[ns].name) != list(expected):
            raise BagError(
                f"{path}: {topic} stamped {ns * 1e-9!r} s names the joints "
                f"{list(table[ns].name)}, expected {list(expected)}"
            )


def _controller_status(path: Path, ns: int, status: object) -> ControllerStatus:
    """The controller's status values of the state stamped ``ns``; BagError if unreadable."""
    try:
        return ControllerStatus.from_values({kv.key: kv.value for kv in status.values})
    except ContractError as exc:
        raise BagError(f"{path}: the controller status stamped {ns * 1e-9!r} s {exc}") from None


def _pose_vector(pose: object) -> tuple[float, float, float]:
    """(x_P, y_P, theta3) [m, m, rad] of a geometry_msgs/Pose: the yaw of its z-axis quaternion."""
    return (
        pose.position.x,
        pose.position.y,
        2.0 * math.atan2(pose.orientation.z, pose.orientation.w),
    )


def _true_tracking(
    path: Path, tables: dict[str, dict[int, object]], stamps: list[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q, qd, error, distance) of the true state at ``stamps``, from the :data:`TRUTH_TOPICS`.

    ``tables``: each truth topic's messages by stamp, holding every one of
    ``stamps``.  error = x_d - x [m, m, rad], the angle wrapped (as the law
    computes it, on the true pose); distance:
    :func:`~rpr_plant.model.singularity_distance` [rad].
    """
    states, poses, desired = (tables[topic] for topic in TRUTH_TOPICS)
    _check_names(path, TOPIC_TRUE_JOINT_STATES, states, stamps, JOINT_NAMES)
    what = f"{TOPIC_TRUE_JOINT_STATES} "
    q = _stack(path, what + "position", [states[ns].position for ns in stamps], 5)
    qd = _stack(path, what + "velocity", [states[ns].velocity for ns in stamps], 5)
    error = np.array([_pose_vector(desired[ns].pose) for ns in stamps]) - np.array(
        [_pose_vector(poses[ns].pose) for ns in stamps]
    )
    error[:, 2] = wrap_angle(error[:, 2])
    return q, qd, error, singularity_distance(q)


def _forward_efforts(
    path: Path, messages: dict[str, list], stamps: list[int], applied_checked: bool
) -> dict[int, np.ndarray]:
    """The forward commands' efforts keyed by the stamp of the state each answers.

    ``stamps``: the answered states in stamp order; the n-th command answers
    the n-th.  ``applied_checked`` (lockstep): each command must equal the
    efforts the next state reports applied, else BagError.
    """
    commands = [np.asarray(m.data, dtype=np.float64) for m in messages[TOPIC_FORWARD_COMMANDS]]
    efforts = dict(zip(stamps, commands))
    if not applied_checked:
        return efforts
    states = {_stamp_ns(m.header): m for m in messages[TOPIC_JOINT_STATES]}
    actuated = [JOINT_NAMES.index(name) for name in ACTUATED_JOINT_NAMES]
    for ns, after, command in zip(stamps, stamps[1:], commands):
        applied = np.asarray(states[after].effort, dtype=np.float64)
        if applied.shape != (5,) or not np.array_equal(applied[actuated], command):
            raise BagError(
                f"{path}: the efforts applied after the state stamped {ns * 1e-9!r} s are not "
                f"the {TOPIC_FORWARD_COMMANDS} message paired with it by order: a command was "
                "lost or rejected on the way"
            )
    return efforts


def _series(
    path: Path, messages: dict[str, list], skips_allowed: bool, forward: bool
) -> tuple[TimeSeries, int]:
    """One row per answered /joint_states message, in stamp order; and how many were skipped.

    ``forward``: the commands are the unstamped forward commands, paired by order.
    """
    states = _by_stamp(
        path, TOPIC_JOINT_STATES, ((_stamp_ns(m.header), m) for m in messages[TOPIC_JOINT_STATES])
    )
    stamped = {
        TOPIC_TRACKING_ERROR: _by_stamp(
            path,
            TOPIC_TRACKING_ERROR,
            ((_stamp_ns(m.header), m) for m in messages[TOPIC_TRACKING_ERROR]),
        ),
        TOPIC_DIAGNOSTICS: _by_stamp(
            path,
            f"{TOPIC_DIAGNOSTICS} ({CONTROLLER_STATUS!r} status)",
            (
                (_stamp_ns(m.header), s)
                for m in messages[TOPIC_DIAGNOSTICS]
                for s in m.status
                if s.name == CONTROLLER_STATUS
            ),
        ),
    }
    if forward:
        answered = [ns for ns in sorted(states) if all(ns in t for t in stamped.values())]
        commands = {
            TOPIC_FORWARD_COMMANDS: _forward_efforts(path, messages, answered, not skips_allowed)
        }
    else:
        commands = {
            TOPIC_EFFORT_COMMANDS: _by_stamp(
                path,
                TOPIC_EFFORT_COMMANDS,
                ((_stamp_ns(m.header), m) for m in messages[TOPIC_EFFORT_COMMANDS]),
            )
        }
    answers = {**commands, **stamped}
    # A noisy run's row needs its true state and poses too (messages cut off count alike).
    noisy = bool(messages[TOPIC_TRUE_JOINT_STATES])
    truth = {
        topic: _by_stamp(path, topic, ((_stamp_ns(m.header), m) for m in messages[topic]))
        for topic in (TRUTH_TOPICS if noisy else ())
    }
    required = answers | truth
    stamps = sorted(states)
    answered = [all(ns in table for table in required.values()) for ns in stamps]
    last = len(answered) - answered[::-1].index(True) if True in answered else 0
    skipped = [ns for ns, ok in zip(stamps[:last], answered) if not ok]
    if skips_allowed:
        stamps = [ns for ns, ok in zip(stamps, answered) if ok]
        rows = len(stamps)
    else:
        rows = answered.index(False) if False in answered else len(stamps)
    if not skips_allowed and any(answered[rows:]):
        missing = [topic for topic, table in required.items() if stamps[rows] not in table]
        raise BagError(
            f"{path}: the state stamped {stamps[rows] * 1e-9!r} s has no "
            f"{', '.join(missing)} message although later states have theirs "
            "(messages were lost)"
        )
    if rows == 0:
        raise BagError(
            f"{path}: no {TOPIC_JOINT_STATES} message has its answer on {', '.join(required)}"
        )
    stamps = stamps[:rows]
    ((command_topic, table),) = commands.items()
    errors, statuses = stamped.values()
    _check_names(path, TOPIC_JOINT_STATES, states, stamps, JOINT_NAMES)
    if forward:
        efforts = [table[ns] for ns in stamps]
    else:
        _check_names(path, TOPIC_EFFORT_COMMANDS, table, stamps, ACTUATED_JOINT_NAMES)
        efforts = [table[ns].effort for ns in stamps]
    controller = [_controller_status(path, ns, statuses[ns]) for ns in stamps]
    q = _stack(path, f"{TOPIC_JOINT_STATES} position", [states[ns].position for ns in stamps], 5)
    qd = _stack(path, f"{TOPIC_JOINT_STATES} velocity", [states[ns].velocity for ns in stamps], 5)
    error = np.array(
        [[errors[ns].vector.x, errors[ns].vector.y, errors[ns].vector.z] for ns in stamps],
        dtype=np.float64,
    )
    distance = np.array([c.singularity_distance for c in controller], dtype=np.float64)
    if noisy:
        q, qd, error, distance = _true_tracking(path, truth, stamps)
    return TimeSeries(
        t=np.array(stamps, dtype=np.float64) * 1e-9,
        q=q,
        qd=qd,
        efforts=_stack(path, f"{command_topic} effort", efforts, 3),
        demanded=np.array([c.demanded for c in controller], dtype=np.float64).reshape(-1, 3),
        limited=np.array([c.saturated for c in controller], dtype=bool).reshape(-1, 3),
        error=error,
        mode=np.array([c.mode for c in controller], dtype=np.int8),
        distance=distance,
    ), len(skipped)


def read_bag(path: str | Path) -> RecordedRun:
    """Read a recorded run back from a rosbag2 MCAP bag.

    Parameters
    ----------
    path
        The bag directory (or a bare .mcap file).  Without metadata.yaml the
        directory's .mcap file is read alone, as far as it is complete.

    Returns
    -------
    RecordedRun
        The rebuilt time series, the message count per topic, custom_data,
        the topics present, whether the file was complete and how many
        states a whole run holds (:attr:`RecordedRun.truncated`).

    Raises
    ------
    BagError
        The path does not exist or holds no bag, the bag is unreadable or
        truncated, or it lacks a topic (or a message) the time series needs.
    """
    path = Path(path)
    contents = _read_storage(path)
    forward = contents.custom_data.get("command_interface") == FORWARD_COMMAND or (
        TOPIC_EFFORT_COMMANDS not in contents.topics and TOPIC_FORWARD_COMMANDS in contents.topics
    )
    needed = dict(SERIES_TOPICS)
    if forward:
        del needed[TOPIC_EFFORT_COMMANDS]
        needed[TOPIC_FORWARD_COMMANDS] = FORWARD_COMMAND_TYPE
    for topic, msgtype in needed.items():
        if topic not in contents.topics:
            cut = "" if contents.complete else " in the complete part of its .mcap file"
            raise BagError(
                f"{path}: the bag has no {topic} messages{cut}, which the time series "
                f"needs (topics present: {', '.join(contents.topics) or 'none'})"
            )
        if contents.topics[topic] != msgtype:
            raise BagError(f"{path}: {topic} has type {contents.topics[topic]}, expected {msgtype}")
    series, unanswered = _series(
        path,
        contents.messages,
        skips_allowed=contents.custom_data.get("mode") == "realtime",
        forward=forward,
    )
    return RecordedRun(
        series=series,
        counts=contents.counts,
        custom_data=contents.custom_data,
        topics=contents.topics,
        complete=contents.complete,
        unanswered=unanswered,
        expected_states=expected_states(contents.custom_data),
        noisy=bool(contents.messages[TOPIC_TRUE_JOINT_STATES]),
        parameter_changes=tuple(contents.parameter_changes),
        corruption=contents.corruption,
    )


def read_messages_with_mcap(path: str | Path) -> dict[str, int]:
    """Decode every message of a bag's .mcap with ``mcap`` + ``mcap_ros2``; count per topic.

    An independent reader (Foxglove's), used to cross-check the recorder and
    :func:`read_bag`.  Topics of the file's summary without messages count 0.

    Raises
    ------
    BagError
        No .mcap file at ``path``, or it cannot be read or decoded.
    """
    path = Path(path)
    mcap = path if path.is_file() else (_single_mcap(path) if path.is_dir() else None)
    if mcap is None:
        raise BagError(f"{path}: has no .mcap file")
    try:
        with open(mcap, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            counts = {c.topic: 0 for c in summary.channels.values()} if summary else {}
            for _, channel, _, _ in reader.iter_decoded_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    except (OSError, *_TRUNCATED) as exc:
        raise BagError(f"{mcap}: cannot be read with mcap ({exc})") from None
    return counts


class RawMessage(NamedTuple):
    """One message of a bag as stored: undecoded CDR bytes and what its topic was recorded with.

    offered_qos: the offered QoS profiles recorded for the topic (one per
    publisher), empty when the bag records none or they cannot be parsed.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    offered_qos: tuple[Qos, ...]


@dataclass
class RawBag:
    """Every message of a bag, undecoded, in log-time order (storage order among equal times).

    complete: False when the bag was read from an .mcap file that ends early,
    or that is corrupted; corruption: the sentence naming the chunk that
    cannot be read (the messages are those before it), None if none.
    """

    messages: list[RawMessage]
    complete: bool
    corruption: str | None = None


def _raw_directory(path: Path) -> RawBag:
    """A bag directory with its metadata.yaml, through rosbags' rosbag2 reader."""
    stopped: list[str] = []
    try:
        with Reader(path) as reader:
            messages = [
                RawMessage(c.topic, c.msgtype, ns, bytes(data), tuple(c.ext.offered_qos_profiles))
                for c, ns, data in _until_unreadable(path, reader.messages(), stopped)
            ]
    except UnicodeDecodeError as exc:
        raise BagError(_not_utf8(path / "metadata.yaml", exc)) from None
    except (ReaderError, OSError) as exc:
        raise BagError(f"{path}: the bag is unreadable or truncated ({exc})") from None
    except (KeyError, TypeError, AttributeError) as exc:
        raise BagError(f"{path}: metadata.yaml is malformed (bad or missing entry {exc})") from None
    corruption = stopped[0] if stopped else None
    return RawBag(messages, complete=corruption is None, corruption=corruption)


def _channel_qos(channel: Channel) -> tuple[Qos, ...]:
    """The offered QoS profiles of an MCAP channel's metadata; empty if absent or unparseable."""
    try:
        return tuple(parse_qos(channel.metadata.get("offered_qos_profiles", "")))
    except (ReaderError, KeyError, TypeError, AttributeError):
        return ()


def _raw_mcap(mcap: Path) -> RawBag:
    """One .mcap file alone (no metadata.yaml): every complete message."""
    types: dict[int, str] = {}
    channels: dict[int, tuple[str, str, tuple[Qos, ...]]] = {}
    messages: list[RawMessage] = []
    try:
        with open(mcap, "rb") as fh:
            scan = _McapScan(fh)
            for record in scan._records():
                if isinstance(record, Schema):
                    types[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (
                        record.topic,
                        types[record.schema_id],
                        _channel_qos(record),
                    )
                elif isinstance(record, Message):
                    if record.channel_id not in channels:
                        scan.corruption = scan.undefined_channel(record)
                        break
                    topic, msgtype, qos = channels[record.channel_id]
                    messages.append(RawMessage(topic, msgtype, record.log_time, record.data, qos))
    except InvalidMagic:
        raise BagError(f"{mcap}: is not an MCAP file (its magic bytes are wrong)") from None
    except (OSError, KeyError) as exc:
        raise BagError(f"{mcap}: the .mcap file is unreadable ({exc})") from None
    return RawBag(messages, complete=scan.whole, corruption=scan.corruption)


def read_raw_messages(path: str | Path) -> RawBag:
    """Every message of a bag as stored (CDR bytes), with its topic, type, log time and offered QoS.

    Parameters
    ----------
    path
        The bag directory (or a bare .mcap file).  Without metadata.yaml the
        directory's .mcap file is read alone, as far as it is complete.

    Raises
    ------
    BagError
        The path does not exist or holds no bag, or the bag is unreadable or truncated.
    """
    directory, mcap = _locate(Path(path))
    bag = _raw_directory(directory) if directory is not None else _raw_mcap(mcap)
    bag.messages.sort(key=lambda m: m.log_time_ns)
    return bag


def robot_description(path: str | Path) -> str:
    """The URDF text a bag's /robot_description holds (its first message, in log-time order).

    Raises
    ------
    BagError
        The bag cannot be read (:func:`read_raw_messages`), holds no /robot_description
        message, or its message is not a readable std_msgs/msg/String.
    """
    messages = [m for m in read_raw_messages(path).messages if m.topic == TOPIC_ROBOT_DESCRIPTION]
    if not messages:
        raise BagError(
            f"{path}: the bag has no {TOPIC_ROBOT_DESCRIPTION} message (it was recorded "
            "without that topic, or before the plant published it)"
        )
    first = messages[0]
    if first.msgtype != RECORDED_TOPIC_TYPES[TOPIC_ROBOT_DESCRIPTION]:
        raise BagError(
            f"{path}: {TOPIC_ROBOT_DESCRIPTION} has type {first.msgtype}, "
            f"expected {RECORDED_TOPIC_TYPES[TOPIC_ROBOT_DESCRIPTION]}"
        )
    try:
        return get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(first.data, first.msgtype).data
    except (SerdeError, ValueError, IndexError, struct.error) as exc:
        raise BagError(
            f"{path}: the {TOPIC_ROBOT_DESCRIPTION} message cannot be deserialised ({exc})"
        ) from None
