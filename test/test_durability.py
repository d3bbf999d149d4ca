"""Recorder durability: a stop signal keeps every message, a hard kill the chunks written.

The recorder closes small MCAP chunks (CHUNK_BYTES, or every CHUNK_PERIOD of
wall time) and flushes them to the file, so a SIGKILL loses at most the open
chunk; SIGINT / SIGTERM close the bag with metadata.yaml.  Streams are
published step by step by an in-process node (every topic once per step,
stamped k ms, as in test_record); the step at which a signal is sent comes
from a seeded RNG.  The last tests signal a real ``rpr-run`` and its recorder.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import next_domain_id
from mcap.reader import make_reader
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore
from support import (
    DT_NS,
    Publisher,
    alive,
    closed_bag_counts,
    message,
    messages_on_disk,
    node_pids,
    rows_on_disk,
    spin_until,
    wait_for,
)

from rpr_analysis.bagio import read_bag
from rpr_analysis.record import CHUNK_BYTES, ChunkedMcapStorage, ChunkedWriter
from rpr_interfaces.contract import JOINT_NAMES
from rpr_interfaces.topics import TOPIC_TYPES

BIN = Path(sys.prefix) / "bin"
TOPICS = tuple(TOPIC_TYPES)


def start_recorder(bag: Path, log: Path) -> subprocess.Popen:
    with open(log, "w") as out:
        return subprocess.Popen(
            [str(BIN / "rpr-record"), "--ros-args", "-p", f"bag:={bag}"],
            stdout=out,
            stderr=subprocess.STDOUT,
        )


@contextmanager
def recording(
    ros_context, bag: Path, log: Path
) -> Iterator[tuple[subprocess.Popen, Publisher, Any]]:
    """An rpr-record process into ``bag`` and a publisher it has matched on every topic.

    Yields (the recorder process, the publisher, the publisher's executor);
    on leaving, the recorder is killed if it still runs.
    """
    proc = start_recorder(bag, log)
    publisher = Publisher(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(publisher)
    try:
        spin_until(executor, publisher.matched)
        yield proc, publisher, executor
    finally:
        stop(proc)
        executor.shutdown()
        publisher.destroy_node()


def publish_steps(executor: SingleThreadedExecutor, publisher: Publisher, steps: range) -> None:
    """Every topic once per step, handing the executor a turn between steps."""
    for k in steps:
        for topic, pub in publisher.pubs.items():
            pub.publish(message(topic, k))
        executor.spin_once(timeout_sec=0.0)


def wait_acked(publisher: Publisher) -> None:
    for pub in publisher.pubs.values():
        assert pub.wait_for_all_acked(Duration(seconds=20))


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_chunked_writer_writes_small_compressed_chunks_to_the_file(tmp_path: Path) -> None:
    """The rosbags internals ChunkedMcapStorage relies on still behave as it assumes.

    If a rosbags release renames them or stops taking the storage class from
    Writer.STORAGE_PLUGINS, this fails instead of the recorder silently
    keeping 1 MiB (a whole run) in memory again.
    """
    typestore = get_typestore(Stores.ROS2_JAZZY)
    data = typestore.serialize_cdr(
        typestore.types["sensor_msgs/msg/JointState"](
            header=typestore.types["std_msgs/msg/Header"](
                stamp=typestore.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                frame_id="world",
            ),
            name=list(JOINT_NAMES),
            position=np.linspace(0.0, 1.0, 5),
            velocity=np.zeros(5),
            effort=np.zeros(5),
        ),
        "sensor_msgs/msg/JointState",
    )
    record = 1 + 8 + 2 + 4 + 8 + 8 + len(data)  # opcode, length, channel, sequence, two times, data
    per_chunk = -(-CHUNK_BYTES // record)
    writer = ChunkedWriter(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    assert type(writer.storage) is ChunkedMcapStorage and isinstance(writer.storage, McapWriter)
    mcap = writer.storage.path
    connection = writer.add_connection(
        "/joint_states", "sensor_msgs/msg/JointState", typestore=typestore
    )
    assert messages_on_disk(mcap) == 0 and mcap.stat().st_size > 0  # the header is on disk already
    written = 3 * per_chunk + per_chunk // 2
    for k in range(written):
        writer.write(connection, k * DT_NS, data)
    pending = len(writer.storage.chunk.msgs[connection.id])
    assert 0 < pending < per_chunk
    assert messages_on_disk(mcap) == written - pending  # three closed chunks
    writer.flush()
    assert not writer.storage.chunk.msgs and messages_on_disk(mcap) == written
    writer.flush()  # nothing open: no empty chunk
    writer.close()
    with open(mcap, "rb") as fh:
        summary = make_reader(fh).get_summary()
    chunks = summary.chunk_indexes
    assert len(chunks) == 4 and summary.statistics.message_count == written
    for chunk in chunks:
        assert chunk.compression == "zstd" and chunk.compressed_size < chunk.uncompressed_size / 2
        assert chunk.uncompressed_size < CHUNK_BYTES + record + 1024  # + schema and channel records
    with AnyReader([tmp_path / "bag"]) as reader:
        assert sum(1 for _ in reader.messages()) == written


@pytest.mark.timeout(90)
@pytest.mark.parametrize(
    ("signum", "seed"),
    [(signal.SIGTERM, 1), (signal.SIGTERM, 2), (signal.SIGINT, 3)],
    ids=["SIGTERM-1", "SIGTERM-2", "SIGINT-3"],
)
def test_stop_signal_in_a_stream_keeps_every_message_received(
    ros_context, tmp_path: Path, signum: int, seed: int
) -> None:
    """Signal at a random step of a stream that goes on: the bag holds every step received before.

    "Received" is what the recorder's readers acknowledged (they may not have taken it out of
    their DDS caches yet); steps published after the signal may or may not be in the bag, but
    only as a contiguous continuation.
    """
    rng = random.Random(seed)
    steps, more = rng.randrange(1, 400), rng.randrange(0, 300)
    bag = tmp_path / "bag"
    with recording(ros_context, bag, tmp_path / "out.txt") as (proc, publisher, executor):
        publish_steps(executor, publisher, range(steps))
        wait_acked(publisher)
        proc.send_signal(signum)
        publish_steps(executor, publisher, range(steps, steps + more))
        assert proc.wait(timeout=30) == 0
    assert "Traceback" not in (tmp_path / "out.txt").read_text()
    counts = closed_bag_counts(bag)  # also: each topic holds steps 0..n-1, in order
    assert set(counts) == set(TOPICS)
    for topic in TOPICS:
        assert steps <= counts[topic] <= steps + more, (topic, counts[topic], steps, more)


@pytest.mark.timeout(60)
def test_a_stop_signal_after_the_bag_is_closed_does_not_kill_the_recorder(
    ros_domain, tmp_path: Path
) -> None:
    """rpr-run SIGINTs a recorder that may already be closing: its exit must stay a clean 0."""
    proc = subprocess.Popen(
        [str(BIN / "rpr-record"), "--ros-args", "-p", f"bag:={tmp_path / 'bag'}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        lines = iter(proc.stdout)
        assert any("recording" in line for line in lines)
        proc.send_signal(signal.SIGTERM)
        assert any(" closed: " in line for line in lines)
        while proc.poll() is None:  # in the recorder's shutdown, after the bag was closed
            proc.send_signal(signal.SIGINT)
            time.sleep(0.01)
        assert proc.wait() == 0
    finally:
        stop(proc)
        proc.stdout.close()
    assert (tmp_path / "bag" / "metadata.yaml").is_file()


@pytest.mark.timeout(90)
def test_sigkill_keeps_the_written_chunks_readable_without_metadata(
    ros_context, tmp_path: Path
) -> None:
    rng = random.Random(4)
    flushed, more = rng.randrange(150, 400), rng.randrange(100, 300)
    bag = tmp_path / "bag"
    with recording(ros_context, bag, tmp_path / "out.txt") as (proc, publisher, executor):
        publish_steps(executor, publisher, range(flushed))
        wait_acked(publisher)
        # the open chunk reaches the file within CHUNK_PERIOD, without any close
        wait_for(lambda: messages_on_disk(bag / "bag.mcap") == flushed * len(TOPICS), "the flush")
        publish_steps(executor, publisher, range(flushed, flushed + more))
        proc.kill()  # in the middle of the second stream
        proc.wait(timeout=30)
    assert not (bag / "metadata.yaml").exists()
    run = read_bag(bag)
    assert not run.complete
    rows = len(run.series.t)
    assert flushed <= rows <= flushed + more
    np.testing.assert_array_equal(run.series.t, np.arange(rows) * DT_NS * 1e-9)
    np.testing.assert_array_equal(run.series.q, np.arange(5.0) + np.arange(rows)[:, None])
    np.testing.assert_array_equal(run.series.efforts[:, 1], 2.0 * np.arange(rows))
    for topic in TOPICS:
        # every topic keeps the flushed steps; the kill cuts the topics of the last steps at
        # different messages, and a topic that no row needs may end a step before the rows
        assert flushed <= run.counts[topic] <= flushed + more
    done = subprocess.run(
        [str(BIN / "rpr-report"), str(bag)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert f"{rows} control steps" in done.stdout


# --- a real rpr-run ------------------------------------------------------------------------------


def _default_sigint() -> None:
    """In the child before exec: SIGINT as in a terminal's foreground job.

    Even if this test runs in the background, where it is inherited as
    ignored, and Python then keeps ignoring it.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class RprRun:
    """``rpr-run --scenario 5`` in its own session, its three nodes, what the bag held early on."""

    def __init__(self, tmp_path: Path) -> None:
        self.bag = tmp_path / "bag"
        self.stderr = tmp_path / "stderr.txt"
        with open(self.stderr, "w") as err:
            self.proc = subprocess.Popen(
                [
                    str(BIN / "rpr-run"),
                    "--scenario",
                    "5",
                    "--bag",
                    str(self.bag),
                    "--quiet",
                    "--domain-id",
                    str(next_domain_id()),
                ],
                stdout=subprocess.DEVNULL,
                stderr=err,
                start_new_session=True,
                preexec_fn=_default_sigint,
            )
        wait_for(lambda: self.running() and len(node_pids(self.proc.pid)) == 3, "the three nodes")
        self.nodes = node_pids(self.proc.pid)
        # the run is under way: its first chunk is on disk
        wait_for(lambda: self.running() and rows_on_disk(self.bag) > 0, "the first recorded steps")
        self.rows_before = rows_on_disk(self.bag)

    def running(self) -> bool:
        assert self.proc.poll() is None, f"rpr-run ended early: {self.stderr.read_text()}"
        return True

    def finish(self) -> tuple[int, str]:
        """rpr-run's exit code and its last stderr line, once it and its nodes have stopped."""
        code = self.proc.wait(timeout=60)
        wait_for(
            lambda: not any(alive(pid) for pid in self.nodes.values()), "the nodes to stop", 30
        )
        lines = self.stderr.read_text().strip().splitlines()
        print(f"rpr-run exit code {code}; stderr:", *lines, sep="\n  ")
        return code, lines[-1] if lines else ""

    def cleanup(self) -> None:
        for pid in [self.proc.pid, *self.nodes.values()]:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        self.proc.wait(timeout=30)


@pytest.fixture
def rpr_run(tmp_path: Path):
    run = RprRun(tmp_path)
    try:
        yield run
    finally:
        run.cleanup()


@pytest.mark.timeout(120)
def test_sigterm_to_the_recorder_of_rpr_run_closes_the_bag(rpr_run: RprRun) -> None:
    os.kill(rpr_run.nodes["rpr_analysis.record"], signal.SIGTERM)
    code, last = rpr_run.finish()
    counts = closed_bag_counts(rpr_run.bag, one_per_step=False)
    run = read_bag(rpr_run.bag)
    assert run.complete and run.counts == counts and run.custom_data["scenario"] == "5"
    assert len(run.series.t) >= rpr_run.rows_before
    # the recorder keeps taking messages for up to FLUSH_LIMIT after the signal: if the plant
    # finishes meanwhile, the run is complete and rpr-run succeeds
    if code == 0:
        assert len(run.series.t) == 1001, "rpr-run exited 0 although its bag misses steps"
    else:
        assert code == 1 and "the recorder stopped early (exit code 0)" in last


@pytest.mark.timeout(120)
def test_sigkill_to_the_recorder_of_rpr_run_leaves_a_readable_mcap(rpr_run: RprRun) -> None:
    os.kill(rpr_run.nodes["rpr_analysis.record"], signal.SIGKILL)
    code, last = rpr_run.finish()
    assert code == 1 and "the recorder stopped early (exit code -9)" in last
    run = read_bag(rpr_run.bag)
    assert len(run.series.t) >= rpr_run.rows_before
    # On a loaded machine the 1 s run may have ended, and the recorder closed the bag, just
    # before the kill came; the bag is then whole.  Otherwise it holds what was written.
    assert run.complete == (rpr_run.bag / "metadata.yaml").exists()


@pytest.mark.timeout(120)
@pytest.mark.parametrize("group", [True, False], ids=["ctrl-c", "sigint-to-rpr-run"])
def test_sigint_to_rpr_run_stops_its_nodes_and_closes_the_bag(rpr_run: RprRun, group: bool) -> None:
    """Ctrl-C in a terminal signals the whole process group; ``kill -INT`` only rpr-run.

    With Ctrl-C rpr-run may see a node end before its own KeyboardInterrupt and report that
    node instead (exit 1); either way every node stops and the bag is closed.
    """
    if group:
        os.killpg(rpr_run.proc.pid, signal.SIGINT)
    else:
        rpr_run.proc.send_signal(signal.SIGINT)
    code, last = rpr_run.finish()
    assert "Traceback" not in rpr_run.stderr.read_text()
    closed_bag_counts(rpr_run.bag, one_per_step=False)
    run = read_bag(rpr_run.bag)
    assert run.complete and len(run.series.t) >= rpr_run.rows_before
    if code == 0:  # the run had finished before the signal came
        assert len(run.series.t) == 1001
    else:
        assert (code == 130 and "interrupted" in last) or (
            group and code == 1 and "stopped early" in last
        )


@pytest.mark.timeout(120)
def test_sigterm_to_rpr_run_stops_its_nodes_and_closes_the_bag(rpr_run: RprRun) -> None:
    rpr_run.proc.send_signal(signal.SIGTERM)
    assert rpr_run.proc.wait(timeout=60) != -signal.SIGTERM
    rpr_run.finish()
    closed_bag_counts(rpr_run.bag, one_per_step=False)
