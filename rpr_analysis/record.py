"""``rpr-record``: the recorder node, a ``ros2 bag record`` for this system.

Subscribes to the system's topics with ``raw=True`` and writes the CDR
bytes rclpy receives, untouched, into a rosbag2 bag (metadata version 9,
MCAP storage, optional zstd chunk compression) with the rosbags writer, so
no rosbag2 install is needed.  The log time of every message is its header
stamp: the first field of every topic's message is a builtin_interfaces/Time
(``Header.stamp`` or ``Clock.clock``), and a MarkerArray's markers share their
first marker's header stamp, read straight from the bytes
(:func:`rpr_interfaces.cdr.header_stamp`).  In
lockstep, where /clock and the stamps advance together, that is what
``ros2 bag record --use-sim-time`` writes.  The /parameter_events
(:data:`~rpr_interfaces.topics.TOPIC_PARAMETER_EVENTS`, recorded when
``topics`` names it, as rpr-run does) are stamped by their nodes' wall
clocks instead; each is logged right after the newest /effort_commands
message written before it (:func:`rpr_analysis.bagio.parameter_event_log_time`),
which places a change of the controller's settings before the first
command it can affect.
The forward commands
(:mod:`rpr_interfaces.command_interface`) carry no stamp: each is logged 1 ns
after the newest log time written so far, just after the state it answers
in lockstep, so their log times increase strictly and a reader ordering by
log time keeps their order of arrival (by which the bag reader pairs them
with the states).  /robot_description (published once, at start-up, on a
transient-local writer, which a reader however late still gets) carries no
stamp either: it is logged at 0, the start of the run.

Events on standard output (:mod:`rpr_interfaces.contract`): ``started``
(``bag``, ``topics``), one ``matched`` per topic when its first publisher is
matched, ``finished`` (``messages``, ``counts`` per topic) once the bag is
closed.  The readers keep a deep history (:data:`rpr_interfaces.qos.READER_QOS`)
so that a recorder slower than a lockstep loop loses nothing.

SIGINT and SIGTERM stop the spinning; the messages already received are
written and the bag is closed (metadata.yaml with the message count of each
topic); stop signals that come after that are ignored.  After a hard kill
(SIGKILL) the bag has no metadata.yaml and its .mcap file no summary;
:func:`rpr_analysis.bagio.read_bag` recovers the complete chunks from it.
So that a hard kill loses little, chunks are small and reach the file as
soon as they close: at :data:`CHUNK_BYTES` or after :data:`CHUNK_PERIOD` of
wall time, whichever comes first (rosbags alone keeps up to 1 MiB, a whole
run, in memory).

A write that fails (a full disk) ends the recording: the .mcap file is cut
back to its last complete chunk, so that it stays readable the same way,
no metadata.yaml (nor its .tmp) is left, the reason goes out in one line
("the disk holding BAG is full after N messages") and as an ``error``
event, and the recorder exits with
:data:`~rpr_interfaces.contract.EXIT_FAILURE`.
"""

from __future__ import annotations

import errno
import importlib
import io
import os
import signal
import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from functools import partial
from io import BytesIO
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter, write_record, write_string, write_uint32
from rosbags.typesys import Stores, get_typestore

from rpr_analysis.bagio import (
    EARLY_CUSTOM_DATA,
    ROBOT_DESCRIPTION_LOG_TIME,
    parameter_event_log_time,
)
from rpr_analysis.cli import default_bag_path
from rpr_analysis.record_parameters import PARAMETER_SPECS, RECORDABLE_TOPICS
from rpr_interfaces.cdr import header_stamp
from rpr_interfaces.command_interface import FORWARD_COMMAND_TYPE, TOPIC_FORWARD_COMMANDS
from rpr_interfaces.contract import (
    EVENT_ERROR,
    EVENT_FINISHED,
    EVENT_MATCHED,
    EVENT_STARTED,
    EXIT_FAILURE,
    EXIT_OK,
)
from rpr_interfaces.node_kit import emit_event, help_epilog, node_main
from rpr_interfaces.qos import PARAMETER_EVENTS_QOS, READER_QOS, ROBOT_DESCRIPTION_QOS, STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_EFFORT_COMMANDS,
    TOPIC_PARAMETER_EVENTS,
    TOPIC_ROBOT_DESCRIPTION,
)

__all__ = [
    "CHUNK_BYTES",
    "CHUNK_PERIOD",
    "PARAMETER_SPECS",
    "RECORDABLE_TOPICS",
    "ChunkedMcapStorage",
    "ChunkedWriter",
    "RecorderError",
    "RecorderNode",
    "check_topics",
    "main",
    "message_class",
    "offered_qos",
    "parse_custom_data",
    "record",
]

NODE_NAME = "recorder"

BAG_VERSION = 9
"""rosbag2 metadata version written (Jazzy's)."""

INFINITE_DURATION = QosTime(9223372036, 854775807)
"""RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec)."""

SPIN_PERIOD = 0.1
"""Longest wait of one spin [s]: how soon a stop request is seen."""

FLUSH_QUIET = 0.1
"""After a stop request: written once no message came for this long [s] ..."""

FLUSH_LIMIT = 10.0
"""... or, at the latest, after this long [s]."""

_TOPIC_QOS: dict[str, tuple[QoSProfile, QoSProfile]] = {
    TOPIC_PARAMETER_EVENTS: (PARAMETER_EVENTS_QOS, PARAMETER_EVENTS_QOS),
    TOPIC_ROBOT_DESCRIPTION: (ROBOT_DESCRIPTION_QOS, ROBOT_DESCRIPTION_QOS),
}
"""(offered QoS written into the bag, reader QoS) of the topics whose writers are not the
per-step ones (:data:`~rpr_interfaces.qos.STEP_QOS`, read with
:data:`~rpr_interfaces.qos.READER_QOS`)."""

CHUNK_BYTES = 64 * 1024
"""An MCAP chunk is closed and written once it holds this many bytes (uncompressed) ..."""

CHUNK_PERIOD = 0.2
"""... or, if it holds messages, every this many seconds of wall time: what a SIGKILL can lose."""

MCAP_METADATA_OPCODE = 0x0C
"""The opcode of an MCAP Metadata record."""

MCAP_MESSAGE_OPCODE = 0x05
"""The opcode of an MCAP Message record."""

MCAP_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
"""An MCAP Message record up to its data: opcode, record length, channel id, sequence, log
time, publish time (little-endian, as rosbags writes them)."""

MCAP_MESSAGE_FIELDS = MCAP_MESSAGE_HEAD.size - 9
"""The bytes of a Message record's fields before its data (the record length counts them)."""

MATCH_POLL = 0.02
"""Period [s] of the check for topics whose first publisher has been matched."""


class RecorderError(ValueError):
    """The recorder cannot start with these parameters; the text says why."""


def offered_qos(profile: QoSProfile) -> Qos:
    """The rosbag2 offered-QoS entry of a publisher using ``profile``.

    History, depth, reliability and durability are the profile's; deadline,
    lifespan and liveliness are what Fast DDS reports for a profile leaving
    them at their defaults (infinite durations, automatic liveliness).
    """
    return Qos(
        QosHistory[profile.history.name],
        profile.depth,
        QosReliability[profile.reliability.name],
        QosDurability[profile.durability.name],
        INFINITE_DURATION,
        INFINITE_DURATION,
        QosLiveliness.AUTOMATIC,
        INFINITE_DURATION,
        profile.avoid_ros_namespace_conventions,
    )


def parse_custom_data(items: Sequence[str]) -> dict[str, str]:
    """``["key=value", ...]`` as a dict; RecorderError for an item without a key."""
    pairs = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise RecorderError(f"custom_data item {item!r} is not of the form key=value")
        pairs[key.strip()] = value
    return pairs


def check_topics(topics: Sequence[str]) -> list[str]:
    """The topics to record, each once; RecorderError naming an unknown one."""
    for topic in topics:
        if topic not in RECORDABLE_TOPICS:
            raise RecorderError(
                f"topic {topic!r} is not one of the system's topics, {TOPIC_PARAMETER_EVENTS} "
                f"or {TOPIC_FORWARD_COMMANDS}: {', '.join(RECORDABLE_TOPICS)}"
            )
    if not topics:
        raise RecorderError(f"topics is empty; give one or more of {', '.join(RECORDABLE_TOPICS)}")
    return list(dict.fromkeys(topics))


def message_class(msgtype: str) -> type:
    """The rclpy message class of a rosbag2 type name such as ``sensor_msgs/msg/JointState``."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class WholeWrites:
    """An unbuffered binary file whose ``write`` writes every byte or raises OSError.

    The MCAP storage writes through it: after a write that fails (a full
    disk) no part of the record is left in a buffer that a later flush or
    close would still write, so the file can be cut back to its last
    complete chunk (:meth:`truncate`).
    """

    def __init__(self, raw: io.RawIOBase) -> None:
        self.raw = raw

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Write all of ``data`` (looping over short writes); the number of bytes."""
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            written = self.raw.write(view[done:])
            if not written:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            done += written
        return done

    def tell(self) -> int:
        """The file position [bytes]."""
        return self.raw.tell()

    def truncate(self, size: int) -> None:
        """Cut the file to ``size`` bytes and write from there on."""
        self.raw.truncate(size)
        self.raw.seek(size)

    def flush(self) -> None:
        """Nothing to do: every write reached the file."""

    def close(self) -> None:
        """Close the file."""
        self.raw.close()


class ChunkedMcapStorage(McapWriter):
    """rosbags' MCAP storage writer with small chunks that reach the file when they close.

    rosbags 0.11.9 has no chunk-size option: ``McapWriter.write`` closes its
    pending chunk (``self.chunk``, whose ``bio`` buffers the chunk's records)
    once it exceeds 1 MiB, and writes into a buffered file (``self.bio``).
    This subclass closes the chunk at :data:`CHUNK_BYTES` and on
    :meth:`flush`, and writes the file unbuffered (:class:`WholeWrites`,
    after the header), so a killed process leaves every closed chunk on
    disk.  A write that fails cuts the file back to the end of the last
    complete chunk (``complete_end``) before the error goes on, so what is
    on disk stays readable; ``messages_on_disk`` counts the messages there.
    Compression and the summary are rosbags' own; the message records are
    packed here as rosbags writes them (:meth:`write`).  test_durability and
    test_reliability_realtime check these internals, so a rosbags release
    that changes them fails the tests instead of silently going back to
    1 MiB chunks or writing other records.
    """

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.bio.flush()
        self.bio = WholeWrites(self.bio.detach())
        self.complete_end = self.bio.tell()
        self.messages_on_disk = 0

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Add one message to the open chunk; close the chunk once it reaches CHUNK_BYTES.

        The record, the statistics and the chunk's message index are those
        of ``McapWriter.write``, with the record's head packed at once
        (``McapWriter`` writes it field by field, into a buffer of its own:
        half of a recorder's time per message).
        """
        chunk = self.chunk
        self.message_start_time = min(timestamp, self.message_start_time)
        self.message_end_time = max(timestamp, self.message_end_time)
        self.channel_stats[connection.id] += 1
        chunk.message_start_time = min(timestamp, chunk.message_start_time)
        chunk.message_end_time = max(timestamp, chunk.message_end_time)
        chunk.msgs[connection.id].append((timestamp, chunk.bio.tell()))
        length = MCAP_MESSAGE_FIELDS + len(data)
        head = MCAP_MESSAGE_HEAD.pack(
            MCAP_MESSAGE_OPCODE, length, connection.id, 0, timestamp, timestamp
        )
        chunk.bio.write(head)
        chunk.bio.write(data)
        if chunk.bio.tell() >= CHUNK_BYTES:
            self.close_chunk()

    def close_chunk(self) -> None:
        """Compress and write the open chunk and its message indexes (cut back if that fails)."""
        messages = sum(len(msgs) for msgs in self.chunk.msgs.values())
        try:
            super().close_chunk()
        except OSError:
            self.bio.truncate(self.complete_end)
            raise
        self.complete_end = self.bio.tell()
        self.messages_on_disk += messages

    def flush(self) -> None:
        """Close the open chunk now if it holds a message."""
        if self.chunk.msgs:
            self.close_chunk()

    def write_metadata(self, name: str, values: dict[str, str]) -> None:
        """Write an MCAP metadata record (a name and a string map) into the data section now."""
        record = BytesIO()
        write_string(record, name)
        entries = BytesIO()
        for key, value in values.items():
            write_string(entries, key)
            write_string(entries, value)
        write_uint32(record, entries.tell())
        record.write(entries.getbuffer())
        write_record(self.bio, MCAP_METADATA_OPCODE, record)
        self.complete_end = self.bio.tell()

    def close(self, version: int, metadata: str) -> None:
        """Write the summary and close the file; if that fails, cut back and close, then raise."""
        try:
            super().close(version, metadata)
        except OSError:
            self.bio.truncate(self.complete_end)
            self.bio.close()
            raise


class ChunkedWriter(Writer):
    """The rosbags rosbag2 writer with :class:`ChunkedMcapStorage` as its MCAP storage.

    Opening it also writes the custom_data set so far as the MCAP metadata
    record :data:`~rpr_analysis.bagio.EARLY_CUSTOM_DATA` right after the
    header, so that a file cut short still says what run it holds.
    """

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: ChunkedMcapStorage}

    def open(self) -> None:
        """Create the bag directory and its .mcap file, and write the custom_data record."""
        super().open()
        if isinstance(self.storage, ChunkedMcapStorage) and self.custom_data:
            self.storage.write_metadata(EARLY_CUSTOM_DATA, self.custom_data)

    def flush(self) -> None:
        """Write the open MCAP chunk to the file (nothing if the bag is not open)."""
        if isinstance(self.storage, ChunkedMcapStorage):
            self.storage.flush()


class RecorderNode(Node):
    """Records the system's topics into a rosbag2 MCAP bag (node name ``recorder``).

    Parameters (all read-only): ``bag`` (directory to create), ``topics``,
    ``compression`` (zstd | none), ``custom_data`` (key=value items for
    metadata.yaml).  The bag is open from construction on; the open chunk
    is written every :data:`CHUNK_PERIOD` of wall time; :meth:`close` writes
    its index and metadata.

    Raises
    ------
    RecorderError
        A parameter value is unusable or the bag cannot be created.
    rpr_interfaces.node_kit.ParameterError
        A parameter has the wrong type or a compression that is not one of
        :data:`~rpr_analysis.record_parameters.COMPRESSIONS`.
    rclpy.exceptions.ParameterException
        The ``custom_data`` override has the wrong type.
    """

    def __init__(
        self,
        *,
        context: rclpy.Context | None = None,
        parameter_overrides: list[Parameter] | None = None,
    ) -> None:
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        bag_spec, topics_spec, compression_spec, custom_spec = PARAMETER_SPECS
        bag = replace(bag_spec, default=str(default_bag_path("record", f"p{os.getpid()}"))).declare(
            self
        )
        topics = topics_spec.declare(self) or []  # None: what `-p topics:=[]` gives
        compression = compression_spec.declare(self)
        descriptor = custom_spec.descriptor()
        descriptor.type = ParameterType.PARAMETER_STRING_ARRAY  # no default to take the type from
        custom = (
            self.declare_parameter(custom_spec.name, Parameter.Type.STRING_ARRAY, descriptor).value
            or []
        )
        topics = check_topics(topics)
        custom_data = parse_custom_data(custom)

        self.path = Path(bag)
        self.writer = self._open_writer(compression, custom_data)
        self.counts: dict[str, int] = dict.fromkeys(topics, 0)
        self._newest_command_ns = -1  # the log time of the newest command written
        typestore = get_typestore(Stores.ROS2_JAZZY)
        self._unmatched: dict[str, Subscription] = {}
        for topic in topics:
            offered, reader = _TOPIC_QOS.get(topic, (STEP_QOS, READER_QOS))
            connection = self.writer.add_connection(
                topic,
                RECORDABLE_TOPICS[topic],
                typestore=typestore,
                serialization_format="cdr",
                offered_qos_profiles=[offered_qos(offered)],
            )
            self._unmatched[topic] = self.create_subscription(
                message_class(RECORDABLE_TOPICS[topic]),
                topic,
                partial(
                    self._on_message,
                    topic,
                    connection,
                    RECORDABLE_TOPICS[topic] != FORWARD_COMMAND_TYPE
                    and topic != TOPIC_ROBOT_DESCRIPTION,
                ),
                reader,
                raw=True,
            )
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(CHUNK_PERIOD, self._flush, clock=steady)
        self._match_timer = self.create_timer(MATCH_POLL, self._report_matches, clock=steady)
        self._closed = False
        self._newest_ns = -1
        """The newest log time written [ns] (-1 before any)."""
        self.failure: str | None = None
        """Why writing the bag failed (None while it works); the recording is over then."""
        self.get_logger().info(f"recording {len(topics)} topics into {self.path}")

    def _report_matches(self) -> None:
        """A matched event for each topic once, when its first publisher is matched.

        rpr-run starts the plant once the controller's topics are matched.
        """
        for topic, subscription in list(self._unmatched.items()):
            if subscription.get_publisher_count() > 0:
                emit_event(EVENT_MATCHED, NODE_NAME, topic=topic)
                del self._unmatched[topic]
        if not self._unmatched:
            self._match_timer.cancel()

    def _open_writer(self, compression: str, custom_data: dict[str, str]) -> ChunkedWriter:
        """Create the bag directory and its .mcap file; RecorderError if impossible."""
        if self.path.exists():
            raise RecorderError(
                f"bag directory {str(self.path)!r} exists already; "
                "give a new path (rosbag2 bags are never overwritten)"
            )
        writer = ChunkedWriter(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in custom_data.items():
            writer.set_custom_data(key, value)
        try:
            writer.open()
        except (OSError, WriterError) as exc:
            raise RecorderError(
                f"bag directory {str(self.path)!r} cannot be created "
                f"({getattr(exc, 'strerror', None) or exc})"
            ) from None
        return writer

    @property
    def unmatched(self) -> list[str]:
        """The topics on which no publisher has been matched yet."""
        return list(self._unmatched)

    def _on_message(self, topic: str, connection: Connection, stamped: bool, data: bytes) -> None:
        """Write one message, logged at its stamp (``stamped``) or as the module docstring says."""
        if self.failure is not None:
            return
        if topic == TOPIC_PARAMETER_EVENTS:
            log_ns = parameter_event_log_time(self._newest_command_ns)
        elif stamped:
            log_ns = header_stamp(data, connection.msgtype)
        elif topic == TOPIC_ROBOT_DESCRIPTION:
            log_ns = ROBOT_DESCRIPTION_LOG_TIME
        else:  # a forward command: just after the state it answers
            log_ns = self._newest_ns + 1
        self._newest_ns = max(self._newest_ns, log_ns)
        try:
            self.writer.write(connection, log_ns, data)
        except OSError as exc:
            self._write_failed(exc)
            return
        self.counts[topic] += 1
        if topic in (TOPIC_EFFORT_COMMANDS, TOPIC_FORWARD_COMMANDS):
            self._newest_command_ns = max(log_ns, self._newest_command_ns)

    def _flush(self) -> None:
        if self.failure is not None:
            return
        try:
            self.writer.flush()
        except OSError as exc:
            self._write_failed(exc)

    def _write_failed(self, exc: OSError) -> None:
        """End the recording after a failed write: the bag as far as its complete chunks.

        The storage has cut the .mcap file back to its last complete chunk;
        the file is closed without a summary and no metadata.yaml (nor its
        .tmp) is left, so the bag reads like one whose recorder was killed.
        """
        storage = self.writer.storage
        # no storage: it closed whole, and only metadata.yaml could not be written
        kept = storage.messages_on_disk if storage is not None else self.message_count
        self.writer.abort()
        self.path.joinpath("metadata.yaml.tmp").unlink(missing_ok=True)
        held = f"{kept} messages"
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            quota = " (disk quota exceeded)" if exc.errno == errno.EDQUOT else ""
            self.failure = f"the disk holding {self.path} is full{quota} after {held}"
        else:
            self.failure = f"writing {self.path} failed after {held} ({exc.strerror or exc})"
        self.failure += "; the bag keeps them, without metadata.yaml"
        self._closed = True
        self.destroy_timer(self._flush_timer)
        self.get_logger().error(self.failure)

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return sum(self.counts.values())

    def close(self) -> dict[str, int]:
        """Write the bag's index and metadata.yaml (once); the message count per topic.

        If that write fails, :attr:`failure` says why (see :meth:`_write_failed`).
        """
        if not self._closed:
            self.destroy_timer(self._flush_timer)
            try:
                self.writer.close()
            except OSError as exc:
                self._write_failed(exc)
                return dict(self.counts)
            self._closed = True
            listing = ", ".join(f"{topic} {count}" for topic, count in self.counts.items())
            self.get_logger().info(
                f"bag {self.path} closed: {self.message_count} messages ({listing})"
            )
        return dict(self.counts)


def _spin_until_stopped(node: RecorderNode, executor: Executor, stop: list[int]) -> None:
    """Spin until a signal is recorded in ``stop``, then take what has arrived already.

    After the signal, quiet time is only the time spent waiting in spins that
    brought no message, so a recorder that is descheduled while messages are
    queued still takes them all.
    """
    while not stop and node.failure is None:
        executor.spin_once(timeout_sec=SPIN_PERIOD)
    give_up = time.monotonic() + FLUSH_LIMIT
    quiet = 0.0
    while quiet < FLUSH_QUIET and time.monotonic() < give_up and node.failure is None:
        before, started = node.message_count, time.monotonic()
        executor.spin_once(timeout_sec=FLUSH_QUIET / 2)
        quiet = 0.0 if node.message_count != before else quiet + time.monotonic() - started


def record(node: RecorderNode, executor: Executor, stop: list[int]) -> int:
    """Record until a stop signal is in ``stop``, then close the bag: EXIT_OK.

    Stop signals after the bag is closed are ignored: rpr-run's, once the
    plant has finished, must not turn the clean exit into a death by signal
    once Python's handlers are gone.  A write that fails ends the recording
    at once: one line on stderr, an error event, EXIT_FAILURE.
    """
    emit_event(EVENT_STARTED, NODE_NAME, bag=str(node.path), topics=list(node.counts))
    try:
        _spin_until_stopped(node, executor, stop)
    finally:
        counts = node.close()
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_IGN)
    if node.failure is not None:
        print(f"rpr-record: error: {node.failure}", file=sys.stderr)
        emit_event(EVENT_ERROR, NODE_NAME, code=EXIT_FAILURE, message=node.failure)
        return EXIT_FAILURE
    emit_event(
        EVENT_FINISHED,
        NODE_NAME,
        code=EXIT_OK,
        message=f"bag {node.path} closed",
        messages=node.message_count,
        counts=counts,
    )
    return EXIT_OK


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``rpr-record``; ``args``: the full argument vector (default sys.argv).

    SIGINT and SIGTERM are the recorder's own: they end the recording, and the bag is closed.
    """
    stop: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, _frame: stop.append(number))
    return node_main(
        args,
        prog="rpr-record",
        node_name=NODE_NAME,
        description="Record the 2-RPR system's topics into a rosbag2 bag (MCAP, metadata "
        "version 9); the log time of each message is its header stamp (simulated "
        "time). Stop with Ctrl-C or SIGTERM: the bag is then closed cleanly.",
        epilog=help_epilog(
            PARAMETER_SPECS,
            "example:\n  rpr-record --ros-args -p bag:=bags/run1 -p compression:=none "
            "-p custom_data:=\"['scenario=5']\"",
        ),
        make_node=RecorderNode,
        run=partial(record, stop=stop),
        handle_signals=False,
    )


if __name__ == "__main__":
    sys.exit(main())
