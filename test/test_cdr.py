"""Messages as CDR bytes (rpr_interfaces.cdr) against two independent CDR implementations.

References: rclpy's serialize_message / deserialize_message (the C
typesupport of rmw_fastrtps, what the nodes' peers use) and rosbags'
pure-Python CDR codec.  Values are compared exactly: CDR carries the float64
bits unchanged.  rclpy's bytes hold uninitialised padding and a few trailing
bytes, so bytes are compared through decoding, not byte for byte.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from support import pose_message, stamp_from_ns

from rpr_interfaces.cdr import (
    CdrError,
    MessageError,
    decode_joint_state,
    effort_command_cdr,
    encode_diagnostic_status,
    encode_joint_state,
    encode_stamped_doubles,
    encode_time,
    header_stamp,
    joint_state_cdr,
    message_stamp,
    parse_effort_command,
    parse_joint_state,
    stamp_from_cdr,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
RNG = np.random.default_rng(7)

LAYOUTS = {
    "joint state": ("world", ("theta1", "zeta1", "theta2", "zeta2", "theta3"), (5, 5, 5)),
    "effort command": ("world", ("theta1", "zeta1", "zeta2"), (0, 0, 3)),
    "no names, odd lengths": ("", (), (1, 0, 2)),
    "long, unaligned and non-ASCII names": (
        "base_link_frame",
        ("a", "bb", "ccc", "dddd", "zeta\u2081"),
        (3, 2, 7),
    ),
}


def reference_message(
    ns: int, frame_id: str, names: tuple[str, ...], vectors: list[np.ndarray]
) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp_from_ns(ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position, msg.velocity, msg.effort = (v.tolist() for v in vectors)
    return msg


def sample(layout: str) -> tuple[int, str, tuple[str, ...], list[np.ndarray]]:
    frame_id, names, lengths = LAYOUTS[layout]
    return 1_734_567_890_123_456_789, frame_id, names, [RNG.normal(size=n) * 1e3 for n in lengths]


def assert_fields(fields, ns, frame_id, names, vectors) -> None:
    assert (fields.ns, fields.frame_id, fields.names) == (ns, frame_id, names)
    for got, want in zip((fields.position, fields.velocity, fields.effort), vectors):
        np.testing.assert_array_equal(got, want)
        assert got.dtype == np.float64 and got.flags.writeable


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_encoding_reads_back_with_rclpy_and_rosbags(layout: str) -> None:
    ns, frame_id, names, vectors = sample(layout)
    data = encode_joint_state(ns, frame_id, names, *vectors)
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(ns, 1_000_000_000)
    assert msg.header.frame_id == frame_id and tuple(msg.name) == names
    for got, want in zip((msg.position, msg.velocity, msg.effort), vectors):
        np.testing.assert_array_equal(np.array(got), want)
    # rosbags checks the size exactly: no trailing byte is accepted.
    other = TYPESTORE.deserialize_cdr(data, "sensor_msgs/msg/JointState")
    assert other.header.frame_id == frame_id and tuple(other.name) == names
    np.testing.assert_array_equal(other.effort, vectors[2])


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_decoding_reads_rclpy_and_rosbags_encodings(layout: str) -> None:
    ns, frame_id, names, vectors = sample(layout)
    rclpy_bytes = serialize_message(reference_message(ns, frame_id, names, vectors))
    assert_fields(decode_joint_state(rclpy_bytes), ns, frame_id, names, vectors)
    ros = TYPESTORE.types["sensor_msgs/msg/JointState"]
    header = TYPESTORE.types["std_msgs/msg/Header"]
    stamp = TYPESTORE.types["builtin_interfaces/msg/Time"](*divmod(ns, 1_000_000_000))
    rosbags_bytes = TYPESTORE.serialize_cdr(
        ros(header(stamp, frame_id), list(names), *vectors), "sensor_msgs/msg/JointState"
    )
    assert_fields(decode_joint_state(bytes(rosbags_bytes)), ns, frame_id, names, vectors)


def test_a_repeated_head_decodes_as_the_first_one() -> None:
    """The second message of a layout takes the known-head shortcut; padding garbage does not."""
    ns, frame_id, names, vectors = sample("joint state")
    first = encode_joint_state(ns, frame_id, names, *vectors)
    assert_fields(decode_joint_state(first), ns, frame_id, names, vectors)
    vectors = [v + 1.0 for v in vectors]
    assert_fields(
        decode_joint_state(encode_joint_state(ns + 1, frame_id, names, *vectors)),
        ns + 1,
        frame_id,
        names,
        vectors,
    )
    garbage = bytearray(encode_joint_state(ns, frame_id, names, *vectors))
    garbage[4 + 8 + 4 + len(frame_id) + 1] = 0xAB  # a padding byte after "world"'s NUL
    assert_fields(decode_joint_state(bytes(garbage)), ns, frame_id, names, vectors)


def test_every_truncation_is_a_cdr_error() -> None:
    ns, frame_id, names, vectors = sample("joint state")
    data = encode_joint_state(ns, frame_id, names, *vectors)
    for cut in range(len(data)):
        with pytest.raises(CdrError):
            decode_joint_state(data[:cut])
    assert [message_stamp(data[:cut]) for cut in (0, 11, 12)] == [None, None, ns]


@pytest.mark.parametrize(
    "data, fragment",
    [
        (
            b"\x00\x00\x00\x00" + bytes(40),
            "not little-endian CDR (encapsulation 0000, expected 0001)",
        ),
        (b"", "encapsulation missing"),
        (
            b"\x00\x01\x00\x00" + bytes(8) + b"\x05\x00\x00\x00world",
            "frame_id is not a NUL-terminated string",
        ),
        (b"\x00\x01\x00\x00" + bytes(8) + b"\x02\x00\x00\x00\xff\x00", "frame_id is not UTF-8"),
    ],
)
def test_malformed_bytes_say_what_is_wrong(data: bytes, fragment: str) -> None:
    with pytest.raises(CdrError, match=re.escape(fragment)):
        decode_joint_state(data)


def test_stamp_reads_only_the_header_in_either_byte_order() -> None:
    assert stamp_from_cdr(effort_command_cdr(42_000_000, np.ones(3))[:12]) == 42_000_000
    for header, order in ((b"\x00\x01\x00\x00", "little"), (b"\x00\x00\x00\x00", "big")):
        assert (
            stamp_from_cdr(header + (3).to_bytes(4, order) + (7).to_bytes(4, order))
            == 3_000_000_007
        )
    with pytest.raises(CdrError, match=r"^truncated at the stamp: 11 bytes, 12 needed$"):
        stamp_from_cdr(bytes(11))


def test_header_stamp_of_every_type_and_of_a_marker_array() -> None:
    """A MarkerArray's stamp follows its marker count; every other type's opens the message."""
    state = joint_state_cdr(5_000_000, np.ones(5), np.ones(5), np.ones(5))
    assert header_stamp(state, "sensor_msgs/msg/JointState") == 5_000_000
    assert header_stamp(encode_time(9), "rosgraph_msgs/msg/Clock") == 9
    markers = b"\x00\x01\x00\x00" + (2).to_bytes(4, "little") + _stamp(3, 7)
    assert header_stamp(markers, "visualization_msgs/msg/MarkerArray") == 3_000_000_007
    assert stamp_from_cdr(markers) == 2 * 1_000_000_000 + 3  # the count is not the stamp
    with pytest.raises(CdrError, match=r"^truncated at the stamp: 8 bytes, 16 needed$"):
        header_stamp(markers[:8], "visualization_msgs/msg/MarkerArray")  # no marker


def _stamp(sec: int, nanosec: int) -> bytes:
    return sec.to_bytes(4, "little") + nanosec.to_bytes(4, "little")


def test_loop_messages_parse_alike_as_bytes_and_objects() -> None:
    q, qd = np.array([1.0, 1.2, 1.7, 0.78, 5.5]), RNG.normal(size=5)
    state = joint_state_cdr(3_000_000, q, qd, np.zeros(5))
    from_bytes, from_object = (
        parse_joint_state(state),
        parse_joint_state(deserialize_message(state, JointState)),
    )
    assert from_bytes[0] == from_object[0] == 3_000_000
    for a, b, want in zip(from_bytes[1:], from_object[1:], (q, qd)):
        np.testing.assert_array_equal(a, want)
        np.testing.assert_array_equal(b, want)
    command = effort_command_cdr(4_000_000, np.array([1.0, -2.0, 3.0]))
    assert parse_effort_command(command)[0] == 4_000_000
    np.testing.assert_array_equal(parse_effort_command(command)[1], [1.0, -2.0, 3.0])
    with pytest.raises(MessageError, match="^unreadable JointState: truncated at effort: "):
        parse_effort_command(command[:-8])
    with pytest.raises(
        MessageError,
        match=r"effort command names \['theta1', 'zeta1', 'theta2', 'zeta2', "
        r"'theta3'\] are not",
    ):
        parse_effort_command(state)


@pytest.mark.parametrize(
    "frame_id", ["world", "", "abc", "map_frame"]
)  # every padding before the doubles
def test_stamped_doubles_read_back_as_poses_and_vectors(frame_id: str) -> None:
    ns = 2_000_000_017
    values = RNG.normal(size=7)
    pose = deserialize_message(encode_stamped_doubles(ns, frame_id, values), PoseStamped)
    assert (pose.header.stamp.sec, pose.header.stamp.nanosec, pose.header.frame_id) == (
        2,
        17,
        frame_id,
    )
    p, o = pose.pose.position, pose.pose.orientation
    assert [p.x, p.y, p.z, o.x, o.y, o.z, o.w] == values.tolist()
    data = encode_stamped_doubles(ns, frame_id, values[:3])
    vector = TYPESTORE.deserialize_cdr(data, "geometry_msgs/msg/Vector3Stamped")  # exact size
    assert vector.header.frame_id == frame_id
    assert [vector.vector.x, vector.vector.y, vector.vector.z] == values[:3].tolist()
    assert deserialize_message(data, Vector3Stamped).vector.z == values[2]


def test_time_reads_back_as_a_clock() -> None:
    data = encode_time(3_999_999_999)
    clock = deserialize_message(data, Clock).clock
    assert (clock.sec, clock.nanosec) == (3, 999_999_999)
    assert TYPESTORE.deserialize_cdr(data, "rosgraph_msgs/msg/Clock").clock.nanosec == 999_999_999


def test_platform_pose_is_the_yaw_quaternion() -> None:
    pose = pose_message(5_000_000, np.array([0.25, -0.5, 2.0])).pose
    assert (pose.position.x, pose.position.y, pose.position.z) == (0.25, -0.5, 0.0)
    assert (pose.orientation.x, pose.orientation.y) == (0.0, 0.0)
    assert pose.orientation.z == pytest.approx(np.sin(1.0), abs=1e-15)
    assert pose.orientation.w == pytest.approx(np.cos(1.0), abs=1e-15)


@pytest.mark.parametrize(
    "values",
    [{}, {"mode": "1", "demanded": "1.5,-2.25,3.0", "saturated": ""}, {"k\u00e9y": "v" * 13}],
)
def test_diagnostic_status_reads_back_with_rclpy_and_rosbags(values: dict) -> None:
    data = encode_diagnostic_status(
        7_000_000_001, "f", b"\x02", "controller", "modified law", "hw", values
    )
    for array in (
        deserialize_message(data, DiagnosticArray),
        TYPESTORE.deserialize_cdr(data, "diagnostic_msgs/msg/DiagnosticArray"),
    ):  # exact size
        assert (array.header.stamp.sec, array.header.stamp.nanosec, array.header.frame_id) == (
            7,
            1,
            "f",
        )
        (status,) = array.status
        assert status.level in (b"\x02", 2)
        assert (status.name, status.message, status.hardware_id) == (
            "controller",
            "modified law",
            "hw",
        )
        assert {kv.key: kv.value for kv in status.values} == values
