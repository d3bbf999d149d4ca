"""rpr-record: what is published is what the bag holds, readable by rosbags and by mcap."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from support import (
    DT_NS,
    PUBLISHED_STEPS,
    Publisher,
    message,
    spin_until,
)

from rpr_analysis.bagio import read_messages_with_mcap
from rpr_analysis.record import RecorderError, RecorderNode
from rpr_interfaces.contract import (
    EVENT_FINISHED,
    EVENT_MATCHED,
    EVENT_STARTED,
    EXIT_OK,
    parse_event,
)
from rpr_interfaces.node_kit import ParameterError
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_CLOCK,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_TYPES,
)

CUSTOM = {"scenario": "5", "note": "a=b"}
RPR_RECORD = Path(sys.prefix) / "bin" / "rpr-record"
INFINITE = {"sec": 9223372036, "nsec": 854775807}
OFFERED_QOS = [
    {
        "history": "keep_last",
        "depth": 1000,
        "reliability": "reliable",
        "durability": "transient_local",
        "deadline": INFINITE,
        "lifespan": INFINITE,
        "liveliness": "automatic",
        "liveliness_lease_duration": INFINITE,
        "avoid_ros_namespace_conventions": False,
    }
]
"""Jazzy's rosbag2 (metadata version 9) spelling of STEP_QOS as offered by Fast DDS."""


def log_stamp(topic: str, msg) -> object:
    """The stamp a message is logged at: its header's, a Clock's time, a MarkerArray's markers'."""
    if topic == TOPIC_CLOCK:
        return msg.clock
    return msg.markers[0].header.stamp if hasattr(msg, "markers") else msg.header.stamp


def installed_type_hash(msgtype: str) -> str:
    package, _, name = msgtype.split("/")
    data = json.loads((Path(sys.prefix) / "share" / package / "msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in data["type_hashes"] if h["type_name"] == msgtype)


def check_bag(path: Path) -> None:
    """Everything published is in the bag, for metadata.yaml, rosbags and mcap alike."""
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["custom_data"] == CUSTOM
    assert info["message_count"] == PUBLISHED_STEPS * len(TOPIC_TYPES)
    listed = {e["topic_metadata"]["name"]: e for e in info["topics_with_message_count"]}
    assert set(listed) == set(TOPIC_TYPES)
    for topic, entry in listed.items():
        meta = entry["topic_metadata"]
        assert entry["message_count"] == PUBLISHED_STEPS
        assert meta["type"] == TOPIC_TYPES[topic]
        assert meta["serialization_format"] == "cdr"
        assert meta["offered_qos_profiles"] == OFFERED_QOS
        assert meta["type_description_hash"] == installed_type_hash(meta["type"])

    counts = dict.fromkeys(TOPIC_TYPES, 0)
    with AnyReader([path]) as reader:
        for connection, log_time, data in reader.messages():
            msg = reader.deserialize(data, connection.msgtype)
            # the bytes rosbags would write, plus the DDS payload's zero padding to 4 bytes, if any
            cdr = bytes(reader.typestore.serialize_cdr(msg, connection.msgtype))
            assert data in (cdr, cdr + bytes(-len(cdr) % 4))
            stamp = log_stamp(connection.topic, msg)
            assert log_time == stamp.sec * 10**9 + stamp.nanosec == counts[connection.topic] * DT_NS
            if connection.topic == TOPIC_EFFORT_COMMANDS:
                k = counts[connection.topic]
                np.testing.assert_array_equal(msg.effort, [k, 2.0 * k, 3.0 * k])
                assert len(msg.position) == len(msg.velocity) == 0
            counts[connection.topic] += 1
    assert counts == dict.fromkeys(TOPIC_TYPES, PUBLISHED_STEPS)
    assert read_messages_with_mcap(path) == counts

    with open(next(path.glob("*.mcap")), "rb") as fh:
        summary = make_reader(fh).get_summary()
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == OFFERED_QOS
    assert {s.name for s in summary.schemas.values()} == set(TOPIC_TYPES.values())


def custom_overrides() -> list[Parameter]:
    return [
        Parameter(
            "custom_data", Parameter.Type.STRING_ARRAY, [f"{k}={v}" for k, v in CUSTOM.items()]
        )
    ]


def events(text: str) -> list:
    """The events among a node's output lines."""
    return [e for e in map(parse_event, text.splitlines()) if e is not None]


@pytest.mark.timeout(60)
def test_records_every_message_in_process(ros_context, tmp_path, capsys):
    bag = tmp_path / "bag"
    recorder = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("bag", Parameter.Type.STRING, str(bag)),
            *custom_overrides(),
        ],
    )
    publisher = Publisher(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(recorder)
    executor.add_node(publisher)
    try:
        spin_until(executor, publisher.matched)
        # Every topic's first publisher is reported once, as a matched event (rpr-run starts
        # the plant after the controller's).
        spin_until(executor, lambda: not recorder.unmatched)
        publisher.publish_all()
        spin_until(executor, lambda: all(n == PUBLISHED_STEPS for n in recorder.counts.values()))
        assert recorder.close() == dict.fromkeys(TOPIC_TYPES, PUBLISHED_STEPS)
    finally:
        executor.shutdown()
        publisher.destroy_node()
        recorder.destroy_node()
    check_bag(bag)
    matched = [e for e in events(capsys.readouterr().out) if e.kind == EVENT_MATCHED]
    assert sorted(e["topic"] for e in matched) == sorted(TOPIC_TYPES)
    assert {e.node for e in matched} == {"recorder"}


@pytest.mark.timeout(60)
def test_a_recorder_far_behind_the_loop_loses_nothing(ros_context, tmp_path):
    """Three times the writers' depth of states arrive while the recorder takes none: all recorded.

    What a long lockstep run does to a recorder that is slower than the loop:
    its DDS reader receives (and acknowledges) every message while its
    callbacks lag behind, so the reader's history must hold the backlog.
    """
    behind = 3 * STEP_QOS.depth
    bag = tmp_path / "bag"
    recorder = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("bag", Parameter.Type.STRING, str(bag)),
            Parameter("topics", Parameter.Type.STRING_ARRAY, [TOPIC_JOINT_STATES]),
        ],
    )
    publisher = Publisher(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(recorder)
    state = publisher.pubs[TOPIC_JOINT_STATES]
    try:
        spin_until(executor, lambda: state.get_subscription_count() >= 1 and not recorder.unmatched)
        for k in range(behind):  # the recorder's callbacks do not run meanwhile
            state.publish(message(TOPIC_JOINT_STATES, k))
        assert state.wait_for_all_acked(Duration(seconds=20))
        spin_until(executor, lambda: recorder.counts[TOPIC_JOINT_STATES] == behind)
        recorder.close()
    finally:
        executor.shutdown()
        publisher.destroy_node()
        recorder.destroy_node()
    with AnyReader([bag]) as reader:
        assert [t for _, t, _ in reader.messages()] == [k * DT_NS for k in range(behind)]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_subprocess_closes_the_bag_on_signal(ros_context, tmp_path, signum):
    bag = tmp_path / "bag"
    items = ", ".join(f"{k}={v}" for k, v in CUSTOM.items())
    with open(tmp_path / "out.txt", "w") as out, open(tmp_path / "err.txt", "w") as err:
        proc = subprocess.Popen(
            [str(RPR_RECORD), "--ros-args", "-p", f"bag:={bag}", "-p", f"custom_data:=[{items}]"],
            stdout=out,
            stderr=err,
        )
    publisher = Publisher(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(publisher)
    try:
        spin_until(executor, publisher.matched)
        publisher.publish_all()
        for pub in publisher.pubs.values():
            assert pub.wait_for_all_acked(Duration(seconds=20))
        proc.send_signal(signum)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        publisher.destroy_node()
    log = (tmp_path / "err.txt").read_text()
    assert (
        "Traceback" not in log
        and f"bag {bag} closed: {PUBLISHED_STEPS * len(TOPIC_TYPES)} messages" in log
    )
    check_bag(bag)
    out = events((tmp_path / "out.txt").read_text())
    assert [e.kind for e in out] == [EVENT_STARTED] + [EVENT_MATCHED] * len(TOPIC_TYPES) + [
        EVENT_FINISHED
    ]
    assert out[0]["bag"] == str(bag) and out[0]["topics"] == list(TOPIC_TYPES)
    assert sorted(e["topic"] for e in out[1:-1]) == sorted(TOPIC_TYPES)
    finished = out[-1]
    assert finished["code"] == EXIT_OK and finished["messages"] == PUBLISHED_STEPS * len(
        TOPIC_TYPES
    )
    assert finished["counts"] == dict.fromkeys(TOPIC_TYPES, PUBLISHED_STEPS)


def test_help_exits_0():
    done = subprocess.run([str(RPR_RECORD), "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    for name in ("bag", "topics", "compression", "custom_data"):
        assert f"  {name} (default " in done.stdout, name
    assert "Exit codes:" in done.stdout


def test_unknown_topic_exits_2_naming_it(ros_domain, tmp_path):
    bag = tmp_path / "bag"
    done = subprocess.run(
        [
            str(RPR_RECORD),
            "--ros-args",
            "-p",
            f"bag:={bag}",
            "-p",
            "topics:=[/joint_states, /nope]",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert (
        "'/nope'" in done.stderr
        and "/joint_states" in done.stderr
        and "/diagnostics" in done.stderr
    )
    assert not bag.exists()


@pytest.mark.parametrize(
    ("bad", "error", "match"),
    [
        (
            Parameter("compression", value="lz4"),
            ParameterError,
            "compression='lz4' is not one of zstd, none",
        ),
        (Parameter("custom_data", value=["scenario"]), RecorderError, "not of the form key=value"),
        # what `-p topics:=[]` gives
        (Parameter("topics", value=None), RecorderError, "topics is empty"),
        (
            Parameter("topics", value=["/joint_states", "/nope"]),
            RecorderError,
            "'/nope' is not one of the system's topics",
        ),
        (Parameter("bag", value=5), ParameterError, "parameter bag=5 must be a string"),
    ],
    ids=["compression", "custom_data", "no topics", "unknown topic", "bag not a string"],
)
def test_bad_parameters_raise(ros_context, tmp_path, bad, error, match):
    bag = tmp_path / "bag"
    with pytest.raises(error, match=match):
        RecorderNode(
            context=ros_context, parameter_overrides=[Parameter("bag", value=str(bag)), bad]
        )
    assert not bag.exists()


def test_existing_bag_directory_is_refused(ros_context, tmp_path):
    with pytest.raises(RecorderError, match="exists already"):
        RecorderNode(
            context=ros_context, parameter_overrides=[Parameter("bag", value=str(tmp_path))]
        )
