"""``rpr-record``: the recorder node, a ``ros2 bag record`` for this system.

Subscribes to the system's topics with ``raw=True`` and writes the CDR
bytes rclpy receives, untouched, into a rosbag2 bag (metadata version 9,
MCAP storage, optional zstd chunk compression) with the rosbags writer, so
no rosbag2 install is needed.  The log time of every message is its header
stamp: the first field of every topic's message is a builtin_interfaces/Time
(``Header.stamp`` or ``Clock.clock``), read straight from the bytes.  In
lockstep, where /clock and the stamps advance together, that is what
``ros2 bag record --use-sim-time`` writes.

SIGINT and SIGTERM stop the spinning; the messages already received are
written and the bag is closed (metadata.yaml with the message count of each
topic); stop signals that come after that are ignored.  After a hard kill (SIGKILL) the bag has no metadata.yaml and its
.mcap file no summary; :func:`rpr_analysis.bagio.read_bag` recovers the
complete chunks from it.  So that a hard kill loses little, chunks are small
and reach the file as soon as they close: at :data:`CHUNK_BYTES` or after
:data:`CHUNK_PERIOD` of wall time, whichever comes first (rosbags alone keeps
up to 1 MiB, a whole run, in memory).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from functools import partial
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import remove_ros_args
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
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore

from rpr_interfaces.cdr import stamp_from_cdr
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import TOPIC_TYPES

COMPRESSIONS: tuple[str, ...] = ("zstd", "none")
"""Values of the ``compression`` parameter: zstd MCAP chunks, or none."""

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

CHUNK_BYTES = 64 * 1024
"""An MCAP chunk is closed and written once it holds this many bytes (uncompressed) ..."""

CHUNK_PERIOD = 0.2
"""... or, if it holds messages, every this many seconds of wall time: what a SIGKILL can lose."""
MATCH_POLL = 0.02
"""Period [s] of the check for topics whose first publisher has been matched."""
READER_QOS = QoSProfile(
    reliability=STEP_QOS.reliability,
    history=STEP_QOS.history,
    depth=10_000,
    durability=STEP_QOS.durability,
)
"""QoS of the recorder's readers: the writers' STEP_QOS with a history of 10 s of 1 kHz steps.

A reader acknowledges what it receives, then keeps it until its callback
takes it; a recorder slower than a lockstep loop (8 s runs, 2026-12-15)
fell 1500-2300 messages behind, and its readers, 1000 deep like the
writers, dropped the oldest ones.  The history grows only while the recorder
is behind (about 2 kB per message held).  Realtime runs, alternating 4 and 4:
late commands 0.40-0.76 % with 10000, 0.42-0.65 % with 1000 (60000 looked
slightly worse, 0.46-0.68 % against 0.37-0.50 %)."""
MATCHED_PREFIX = "publisher matched on "
"""Start of the log line for a topic's first matched publisher (rpr-run waits for the controller's)."""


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


def default_bag_path() -> str:
    """``bags/record-<UTC time>`` below the working directory."""
    return f"bags/record-{datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ')}"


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
        if topic not in TOPIC_TYPES:
            raise RecorderError(
                f"topic {topic!r} is not one of the system's topics: {', '.join(TOPIC_TYPES)}"
            )
    if not topics:
        raise RecorderError(f"topics is empty; give one or more of {', '.join(TOPIC_TYPES)}")
    return list(dict.fromkeys(topics))


def message_class(msgtype: str) -> type:
    """The rclpy message class of a rosbag2 type name such as ``sensor_msgs/msg/JointState``."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class ChunkedMcapStorage(McapWriter):
    """rosbags' MCAP storage writer with small chunks that reach the file when they close.

    rosbags 0.11.9 has no chunk-size option: ``McapWriter.write`` closes its
    pending chunk (``self.chunk``, whose ``bio`` buffers the chunk's records)
    once it exceeds 1 MiB, and writes into a buffered file (``self.bio``).
    This subclass closes the chunk at :data:`CHUNK_BYTES`, on :meth:`flush`,
    and flushes the file after the header and after every chunk, so a killed
    process leaves every closed chunk on disk.  Compression and the summary
    are rosbags' own.  test_durability checks these internals, so a rosbags
    release that changes them fails the tests instead of silently going back
    to 1 MiB chunks.
    """

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.bio.flush()

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Add one message to the open chunk; close the chunk once it reaches CHUNK_BYTES."""
        super().write(connection, timestamp, data)
        if self.chunk.bio.tell() >= CHUNK_BYTES:
            self.close_chunk()

    def close_chunk(self) -> None:
        """Compress and write the open chunk and its message indexes, then flush the file."""
        super().close_chunk()
        self.bio.flush()

    def flush(self) -> None:
        """Close the open chunk now if it holds a message."""
        if self.chunk.msgs:
            self.close_chunk()


class ChunkedWriter(Writer):
    """The rosbags rosbag2 writer with :class:`ChunkedMcapStorage` as its MCAP storage."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: ChunkedMcapStorage}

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
    rclpy.exceptions.ParameterException
        A parameter override has the wrong type.
    """

    def __init__(
        self,
        *,
        context: rclpy.Context | None = None,
        parameter_overrides: list[Parameter] | None = None,
    ) -> None:
        super().__init__("recorder", context=context, parameter_overrides=parameter_overrides)
        bag = self.declare_parameter(
            "bag",
            default_bag_path(),
            ParameterDescriptor(
                description="output directory of the rosbag2 bag; must not exist yet",
                read_only=True,
            ),
        ).value
        topics = (
            self.declare_parameter(
                "topics",
                list(TOPIC_TYPES),
                ParameterDescriptor(
                    description="topics to record (absolute names)",
                    additional_constraints=f"each one of {', '.join(TOPIC_TYPES)}",
                    read_only=True,
                ),
            ).value
            or []
        )
        compression = self.declare_parameter(
            "compression",
            COMPRESSIONS[0],
            ParameterDescriptor(
                description="MCAP chunk compression",
                additional_constraints=" | ".join(COMPRESSIONS),
                read_only=True,
            ),
        ).value
        custom = (
            self.declare_parameter(
                "custom_data",
                Parameter.Type.STRING_ARRAY,
                ParameterDescriptor(
                    type=ParameterType.PARAMETER_STRING_ARRAY,
                    description="key=value items written into metadata.yaml custom_data (default none)",
                    read_only=True,
                ),
            ).value
            or []
        )
        topics = check_topics(topics)
        if compression not in COMPRESSIONS:
            raise RecorderError(
                f"compression={compression!r} is not one of {', '.join(COMPRESSIONS)}"
            )
        custom_data = parse_custom_data(custom)

        self.path = Path(bag)
        self.writer = self._open_writer(compression, custom_data)
        self.counts: dict[str, int] = dict.fromkeys(topics, 0)
        typestore = get_typestore(Stores.ROS2_JAZZY)
        qos = offered_qos(STEP_QOS)
        self._unmatched: dict[str, Subscription] = {}
        for topic in topics:
            connection = self.writer.add_connection(
                topic,
                TOPIC_TYPES[topic],
                typestore=typestore,
                serialization_format="cdr",
                offered_qos_profiles=[qos],
            )
            self._unmatched[topic] = self.create_subscription(
                message_class(TOPIC_TYPES[topic]),
                topic,
                partial(self._on_message, topic, connection),
                READER_QOS,
                raw=True,
            )
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(CHUNK_PERIOD, self.writer.flush, clock=steady)
        self._match_timer = self.create_timer(MATCH_POLL, self._log_matches, clock=steady)
        self._closed = False
        self.get_logger().info(f"recording {len(topics)} topics into {self.path}")

    def _log_matches(self) -> None:
        """Log each topic once, when its first publisher is matched (rpr-run waits for these lines)."""
        for topic, subscription in list(self._unmatched.items()):
            if subscription.get_publisher_count() > 0:
                self.get_logger().info(f"{MATCHED_PREFIX}{topic}")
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

    def _on_message(self, topic: str, connection: Connection, data: bytes) -> None:
        self.writer.write(connection, stamp_from_cdr(data), data)
        self.counts[topic] += 1

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return sum(self.counts.values())

    def close(self) -> dict[str, int]:
        """Write the bag's index and metadata.yaml (once); the message count per topic."""
        if not self._closed:
            self.destroy_timer(self._flush_timer)
            self.writer.close()
            self._closed = True
            listing = ", ".join(f"{topic} {count}" for topic, count in self.counts.items())
            self.get_logger().info(
                f"bag {self.path} closed: {self.message_count} messages ({listing})"
            )
        return dict(self.counts)


def build_parser() -> argparse.ArgumentParser:
    """The ``rpr-record`` command line (everything else comes as ROS parameters)."""
    return argparse.ArgumentParser(
        prog="rpr-record",
        usage="rpr-record [-h] [--ros-args -p NAME:=VALUE ...]",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Record the 2-RPR system's topics into a rosbag2 bag (MCAP, metadata "
        "version 9); the log time of each message is its header stamp (simulated "
        "time). Stop with Ctrl-C or SIGTERM: the bag is then closed cleanly.",
        epilog="ROS parameters (read-only):\n"
        "  bag          output directory, must not exist (default bags/record-<UTC time>)\n"
        f"  topics       topics to record (default all: {', '.join(TOPIC_TYPES)})\n"
        "  compression  MCAP chunk compression: zstd (default) | none\n"
        "  custom_data  key=value items for metadata.yaml, e.g. \"['scenario=5']\"\n\n"
        "example:\n"
        "  rpr-record --ros-args -p bag:=bags/run1 -p compression:=none",
    )


def _spin_until_stopped(node: RecorderNode, executor: EventsExecutor, stop: list[int]) -> None:
    """Spin until a signal is recorded in ``stop``, then take what has arrived already.

    After the signal, quiet time is only the time spent waiting in spins that
    brought no message, so a recorder that is descheduled while messages are
    queued still takes them all.
    """
    while not stop:
        executor.spin_once(timeout_sec=SPIN_PERIOD)
    give_up = time.monotonic() + FLUSH_LIMIT
    quiet = 0.0
    while quiet < FLUSH_QUIET and time.monotonic() < give_up:
        before, started = node.message_count, time.monotonic()
        executor.spin_once(timeout_sec=FLUSH_QUIET / 2)
        quiet = 0.0 if node.message_count != before else quiet + time.monotonic() - started


def main(args: list[str] | None = None) -> None:
    """Entry point of ``rpr-record``; ``args`` is a full argv (program name first)."""
    argv = list(sys.argv if args is None else args)
    build_parser().parse_args(remove_ros_args(argv)[1:])
    stop: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, _frame: stop.append(number))
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = RecorderNode()
    except (RecorderError, ParameterException) as exc:
        print(f"rpr-record: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    # rclpy's events executor takes the 7 messages of a control step without rebuilding a
    # wait set for each: lockstep runs went from 1.85 to 1.3 ms per step with it (the
    # controller does not gain: with it, its answers were held back about 1 s each).
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        _spin_until_stopped(node, executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        for signum in (signal.SIGINT, signal.SIGTERM):
            # the bag is closed: a late stop request (rpr-run's, after the plant has finished)
            # must not turn the clean exit into a death by signal once Python's handlers are gone
            signal.signal(signum, signal.SIG_IGN)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
