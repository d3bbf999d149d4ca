"""ROS messages as CDR bytes, written (and the loop's messages read) without rclpy's conversion.

rclpy converts a message object to C and back on every publish and receipt;
publishing the serialized bytes instead (``Publisher.publish(bytes)``) and
subscribing with ``raw=True`` skips both conversions (the gain is in
docs/performance.md).  The nodes publish their per-step messages this way:
the JointStates of the control loop (:func:`joint_state_cdr`,
:func:`effort_command_cdr`, read back by :func:`parse_joint_state` and
:func:`parse_effort_command`), the Float64MultiArray of the forward command
interface (:func:`forward_command_cdr`, :func:`parse_forward_command`),
/clock, the poses, the tracking error, the diagnostics and the markers
(:func:`marker_array_cdr`: rclpy takes about a millisecond to build and
convert one MarkerArray of the mechanism).

Encoding: OMG CDR, little endian (encapsulation 0x0001, what rmw_fastrtps
writes), fields in message order with each primitive aligned to its size
relative to the start of the payload; a double sequence is its uint32 count,
then (when not empty) the doubles aligned to 8.  The encoders write zero
padding and no trailing bytes; :func:`decode_joint_state` reads any valid
encoding, whatever its padding bytes hold.  Conversions are strict: a
message that is unreadable, non-finite, of the wrong length or names the
wrong joints raises :class:`MessageError` with one sentence saying what is
wrong.  No rclpy here: the tools read the same bytes.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import numpy as np

from rpr_interfaces.contract import ACTUATED_JOINT_NAMES, JOINT_NAMES
from rpr_interfaces.topics import FRAME_ID, PACKAGE

__all__ = [
    "CDR_LE",
    "CdrError",
    "MARKER_ACTION_CODES",
    "MARKER_TYPE_CODES",
    "JointStateFields",
    "MarkerFields",
    "MessageError",
    "clock_cdr",
    "decode_joint_state",
    "diagnostics_cdr",
    "effort_command_cdr",
    "decode_float64_multi_array",
    "encode_diagnostic_status",
    "encode_float64_multi_array",
    "encode_joint_state",
    "encode_marker_array",
    "encode_stamped_doubles",
    "encode_time",
    "forward_command_cdr",
    "header_stamp",
    "joint_state_cdr",
    "marker_array_cdr",
    "message_stamp",
    "parse_effort_command",
    "parse_forward_command",
    "parse_joint_state",
    "pose_cdr",
    "seconds_from_ns",
    "stamp_from_cdr",
    "step_time_ns",
    "vector3_cdr",
]

CDR_LE = b"\x00\x01\x00\x00"
"""Encapsulation header of little-endian plain CDR."""
_HEADER = 4
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")


class CdrError(ValueError):
    """Bytes that are not the little-endian CDR message expected; the text says where they stop."""


@dataclass(frozen=True)
class JointStateFields:
    """The fields of a JointState: stamp [ns], frame_id, names and three float64 vectors."""

    ns: int
    frame_id: str
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def _pad(offset: int, size: int) -> int:
    """Padding bytes that align payload ``offset`` to ``size``."""
    return -offset % size


def _string(text: str, offset: int) -> bytes:
    """A CDR string (aligned uint32 length with the NUL, bytes, NUL) at payload ``offset``."""
    raw = text.encode() + b"\x00"
    return bytes(_pad(offset, 4)) + _U32.pack(len(raw)) + raw


@lru_cache(maxsize=16)
def _frame_and_names(frame_id: str, names: tuple[str, ...]) -> bytes:
    """frame_id and the name sequence, encoded from payload offset 8 (after the stamp)."""
    out = _string(frame_id, 8)
    out += bytes(_pad(8 + len(out), 4)) + _U32.pack(len(names))
    for name in names:
        out += _string(name, 8 + len(out))
    return out


def _time(ns: int) -> bytes:
    """builtin_interfaces/Time (int32 sec, uint32 nanosec) of ``ns`` >= 0, at payload offset 0."""
    return _STAMP.pack(*divmod(ns, 1_000_000_000))


def encode_time(ns: int) -> bytes:
    """The CDR bytes of a message that is one builtin_interfaces/Time (a Clock); ``ns`` >= 0."""
    return CDR_LE + _time(ns)


def encode_stamped_doubles(ns: int, frame_id: str, values: Sequence[float]) -> bytes:
    """The CDR bytes of a message that is a std_msgs/Header then float64 fields only, in order.

    E.g. geometry_msgs/PoseStamped (position x, y, z, orientation x, y, z, w)
    or Vector3Stamped (x, y, z); stamped ``ns`` [ns since the epoch, >= 0].
    """
    head = _time(ns) + _string(frame_id, 8)
    return CDR_LE + head + bytes(_pad(len(head), 8)) + struct.pack(f"<{len(values)}d", *values)


def encode_diagnostic_status(
    ns: int,
    frame_id: str,
    level: bytes,
    name: str,
    message: str,
    hardware_id: str,
    values: Mapping[str, str],
) -> bytes:
    """The CDR bytes of a diagnostic_msgs/DiagnosticArray holding one status, stamped ``ns`` (>= 0).

    ``level`` is the one-byte DiagnosticStatus level; ``values`` the status's key-value pairs.
    """
    out = bytearray(CDR_LE) + _time(ns)

    def string(text: str) -> None:
        out.extend(_string(text, len(out) - _HEADER))

    def count(n: int) -> None:
        out.extend(bytes(_pad(len(out) - _HEADER, 4)) + _U32.pack(n))

    string(frame_id)
    count(1)
    out.extend(level)
    for text in (name, message, hardware_id):
        string(text)
    count(len(values))
    for key, value in values.items():
        string(key)
        string(value)
    return bytes(out)


def encode_joint_state(
    ns: int,
    frame_id: str,
    names: Sequence[str],
    position: np.ndarray,
    velocity: np.ndarray,
    effort: np.ndarray,
) -> bytes:
    """The CDR bytes of a JointState stamped ``ns`` [ns since the epoch, >= 0]; float64 vectors."""
    out = bytearray(CDR_LE) + _time(ns) + _frame_and_names(frame_id, tuple(names))
    for values in (position, velocity, effort):
        data = np.ascontiguousarray(values, dtype="<f8")
        out += bytes(_pad(len(out) - _HEADER, 4)) + _U32.pack(data.size)
        if data.size:
            out += bytes(_pad(len(out) - _HEADER, 8)) + data.tobytes()
    return bytes(out)


class _Reader:
    """Reads CDR primitives from a payload, aligned, with bounds checks."""

    def __init__(self, data: bytes) -> None:
        if len(data) < _HEADER or data[:2] != CDR_LE[:2]:
            raise CdrError(
                f"not little-endian CDR (encapsulation {bytes(data[:2]).hex() or 'missing'}, "
                f"expected {CDR_LE[:2].hex()})"
            )
        self.data = memoryview(data)
        self.offset = 0

    def _take(self, size: int, align: int, what: str) -> int:
        start = self.offset + _pad(self.offset, align)
        end = start + size
        if end > len(self.data) - _HEADER:
            raise CdrError(f"truncated at {what}: {len(self.data)} bytes, {end + _HEADER} needed")
        self.offset = end
        return _HEADER + start

    def stamp(self) -> int:
        self._take(8, 4, "the stamp")
        return stamp_from_cdr(self.data)

    def u32(self, what: str) -> int:
        return _U32.unpack_from(self.data, self._take(4, 4, what))[0]

    def string(self, what: str) -> str:
        length = self.u32(what)
        start = self._take(length, 1, what)
        raw = bytes(self.data[start : start + length])
        if length == 0 or raw[-1] != 0:
            raise CdrError(f"{what} is not a NUL-terminated string")
        try:
            return raw[:-1].decode()
        except UnicodeDecodeError:
            raise CdrError(f"{what} is not UTF-8") from None

    def doubles(self, what: str) -> np.ndarray:
        count = self.u32(what)
        if count == 0:
            return np.empty(0)
        start = self._take(8 * count, 8, what)
        return np.frombuffer(self.data, dtype="<f8", count=count, offset=start).astype(
            float
        )  # a copy


_EMPTY_LAYOUT = struct.Struct("<III")
"""A MultiArrayLayout without dimensions (dim count 0, data_offset 0), then the data count."""


def encode_float64_multi_array(values: np.ndarray) -> bytes:
    """The CDR bytes of a std_msgs/Float64MultiArray of ``values`` (float64) with an empty layout.

    An empty ``layout.dim`` is what ros2_control's forward command controllers
    read: they take ``data`` alone.
    """
    data = np.ascontiguousarray(values, dtype="<f8")
    out = CDR_LE + _EMPTY_LAYOUT.pack(0, 0, data.size)
    if data.size:
        out += bytes(_pad(len(out) - _HEADER, 8)) + data.tobytes()
    return out


def decode_float64_multi_array(data: bytes) -> np.ndarray:
    """The ``data`` of the Float64MultiArray encoded in ``data``; CdrError if it is not one.

    The layout (any dimensions, data_offset) is read past and not used.
    """
    reader = _Reader(data)
    for i in range(reader.u32("the layout's dimension count")):
        reader.string(f"the label of dimension {i}")
        reader.u32(f"the size of dimension {i}")
        reader.u32(f"the stride of dimension {i}")
    reader.u32("the layout's data_offset")
    return reader.doubles("data")


_KNOWN_HEADS: dict[bytes, tuple[str, tuple[str, ...]]] = {}
"""Encodings (from payload offset 8, zero padded) of the frame_id and names decoded so far."""
_MAX_KNOWN_HEADS = 16


def decode_joint_state(data: bytes) -> JointStateFields:
    """The fields of the JointState encoded in ``data``; CdrError if it is not one.

    The frame_id and the names repeat from message to message: bytes that
    start with an encoding already decoded (as :func:`encode_joint_state`
    writes it) skip reading them again.
    """
    reader = _Reader(data)
    ns = reader.stamp()
    for head, (frame_id, names) in _KNOWN_HEADS.items():
        if reader.data[_HEADER + 8 : _HEADER + 8 + len(head)] == head:
            reader.offset += len(head)
            break
    else:
        frame_id = reader.string("frame_id")
        names = tuple(reader.string(f"name {i}") for i in range(reader.u32("the name count")))
        if len(_KNOWN_HEADS) < _MAX_KNOWN_HEADS:
            _KNOWN_HEADS[_frame_and_names(frame_id, names)] = (frame_id, names)
    return JointStateFields(
        ns,
        frame_id,
        names,
        reader.doubles("position"),
        reader.doubles("velocity"),
        reader.doubles("effort"),
    )


def stamp_from_cdr(data: bytes | memoryview) -> int:
    """Integer nanoseconds of the Time that opens a CDR message; CdrError if too short.

    ``data`` is a serialized message with its 4-byte encapsulation header
    (byte 1 odd: little endian, else big endian); sec (int32) and nanosec
    (uint32) follow it -- a std_msgs/Header's stamp, or a rosgraph_msgs/Clock.
    """
    return _stamp_at(data, _HEADER)


def _stamp_at(data: bytes | memoryview, start: int) -> int:
    """Integer nanoseconds of the Time at byte ``start`` of a CDR message; CdrError if too short."""
    if len(data) < start + 8:
        raise CdrError(f"truncated at the stamp: {len(data)} bytes, {start + 8} needed")
    sec, nanosec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, start)
    return sec * 1_000_000_000 + nanosec


_STAMP_OFFSETS: dict[str, int] = {"visualization_msgs/msg/MarkerArray": 4}
"""Payload offset of the stamp by message type where it is not 0: a MarkerArray opens with
its marker count, then the first marker's header."""


def header_stamp(data: bytes | memoryview, msgtype: str) -> int:
    """Integer nanoseconds of a message's stamp, from its CDR bytes; CdrError if too short.

    The stamp of every message of the system opens it (:func:`stamp_from_cdr`),
    except a MarkerArray's, which is its first marker's header stamp (all its
    markers share one).  ``msgtype`` in rosbag2 spelling
    (``visualization_msgs/msg/MarkerArray``).
    """
    return _stamp_at(data, _HEADER + _STAMP_OFFSETS.get(msgtype, 0))


MARKER_TYPE_CODES: dict[str, int] = {
    "ARROW": 0,
    "CUBE": 1,
    "SPHERE": 2,
    "CYLINDER": 3,
    "LINE_STRIP": 4,
    "LINE_LIST": 5,
    "TEXT_VIEW_FACING": 9,
}
"""visualization_msgs/Marker's type constants by name (those a viewer of this system needs)."""

MARKER_ACTION_CODES: dict[str, int] = {"ADD": 0, "DELETE": 2}
"""visualization_msgs/Marker's action constants by name."""


class MarkerFields(Protocol):
    """What :func:`encode_marker_array` reads of a marker (``rpr_plant.markers`` has one).

    ``type`` and ``action`` are keys of :data:`MARKER_TYPE_CODES` and
    :data:`MARKER_ACTION_CODES`; position [m], orientation (quaternion x, y,
    z, w), scale, colour (RGBA), points [m] as (x, y, z).
    """

    namespace: str
    id: int
    type: str
    action: str
    position: Sequence[float]
    orientation: Sequence[float]
    scale: Sequence[float]
    colour: Sequence[float]
    points: Sequence[Sequence[float]]
    text: str


_MARKER_CODES = struct.Struct("<3i")
_MARKER_BODY = struct.Struct("<10d4fiI?")
"""Pose (position, orientation), scale, colour (float32), lifetime 0 (forever), frame_locked."""


def _aligned_block(*parts: str | int) -> bytes:
    """Strings (str) and sequence counts (int) from a 4-aligned payload offset, padded to 4.

    The same bytes at any payload offset that is a multiple of 4.
    """
    out = bytearray()
    for part in parts:
        if isinstance(part, str):
            out += _string(part, len(out))
        else:
            out += bytes(_pad(len(out), 4)) + _U32.pack(part)
    return bytes(out + bytes(_pad(len(out), 4)))


@lru_cache(maxsize=64)
def _marker_names(frame_id: str, namespace: str) -> bytes:
    """A marker's header.frame_id and ns (after its stamp)."""
    return _aligned_block(frame_id, namespace)


_MARKER_MIDDLE = _aligned_block(0, "") + _time(0) + _aligned_block("", "", 0, 0)
"""After a marker's points: no colors, no texture_resource, an empty texture (header,
format, data), no uv_coordinates."""
_MARKER_TAIL = _aligned_block("", "", 0) + b"\x00"
"""After a marker's text: no mesh_resource, an empty mesh_file, mesh_use_embedded_materials
false."""


def encode_marker_array(ns: int, frame_id: str, markers: Sequence[MarkerFields]) -> bytes:
    """The CDR bytes of a visualization_msgs/MarkerArray, every marker stamped ``ns`` (>= 0).

    Each marker in ``frame_id``, living until replaced or deleted, with no
    per-point colours, texture, UV coordinates or mesh.  KeyError for a type
    or action not in :data:`MARKER_TYPE_CODES` / :data:`MARKER_ACTION_CODES`.
    """
    out = bytearray(CDR_LE) + _U32.pack(len(markers))
    stamp = _time(ns)
    for m in markers:
        # Every marker starts at a multiple of 4 (it ends with a bool: pad after it).
        out += bytes(_pad(len(out) - _HEADER, 4)) + stamp + _marker_names(frame_id, m.namespace)
        out += _MARKER_CODES.pack(m.id, MARKER_TYPE_CODES[m.type], MARKER_ACTION_CODES[m.action])
        out += bytes(_pad(len(out) - _HEADER, 8))
        out += _MARKER_BODY.pack(*m.position, *m.orientation, *m.scale, *m.colour, 0, 0, False)
        out += bytes(_pad(len(out) - _HEADER, 4)) + _U32.pack(len(m.points))
        if m.points:
            out += bytes(_pad(len(out) - _HEADER, 8))
            out += struct.pack(f"<{3 * len(m.points)}d", *(v for p in m.points for v in p))
        out += _MARKER_MIDDLE + _string(m.text, 0)
        out += bytes(_pad(len(out) - _HEADER, 4)) + _MARKER_TAIL
    return bytes(out)


# ---------------------------------------------------------------------------
# The system's messages
# ---------------------------------------------------------------------------

_NO_VALUES = np.empty(0)


class MessageError(ValueError):
    """A received message cannot be used; the text says why."""


def step_time_ns(step: int, dt_ns: int) -> int:
    """Simulated time of control step k [ns]: k * dt."""
    return step * dt_ns


def seconds_from_ns(ns: int) -> float:
    """Simulated time [s] of a stamp in ns; the core's float t."""
    return ns * 1e-9


def clock_cdr(ns: int) -> bytes:
    """rosgraph_msgs/Clock carrying the simulated time [ns], as published (CDR bytes)."""
    return encode_time(ns)


def _finite_vector(values: np.ndarray, length: int, what: str, check: bool = True) -> np.ndarray:
    """``values`` if it holds ``length`` values (with ``check``: finite ones), else MessageError."""
    if values.shape != (length,):
        raise MessageError(f"{what} has {values.size} values, expected {length}")
    if check and not np.isfinite(values).all():
        raise MessageError(f"{what} holds a non-finite value ({values.tolist()})")
    return values


def _joint_state_fields(msg: object) -> JointStateFields:
    """The fields of a JointState received as CDR bytes (``raw=True``) or as an object."""
    if isinstance(msg, bytes):
        try:
            return decode_joint_state(msg)
        except CdrError as exc:
            raise MessageError(f"unreadable JointState: {exc}") from None
    stamp = msg.header.stamp
    return JointStateFields(
        int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        msg.header.frame_id,
        tuple(msg.name),
        np.array(msg.position, dtype=float),
        np.array(msg.velocity, dtype=float),
        np.array(msg.effort, dtype=float),
    )


def message_stamp(msg: bytes) -> int | None:
    """The stamp [ns] of a message's CDR bytes; None if the bytes hold none."""
    try:
        return stamp_from_cdr(msg)
    except CdrError:
        return None


def joint_state_cdr(ns: int, q: np.ndarray, qd: np.ndarray, effort: np.ndarray) -> bytes:
    """/joint_states as the plant publishes it (CDR bytes).

    The five joints' position [rad, m], velocity [rad/s, m/s] and the effort
    applied [N.m, N], (5,) each.
    """
    return encode_joint_state(ns, FRAME_ID, JOINT_NAMES, q, qd, effort)


@lru_cache(maxsize=16)
def _joint_indices(names: tuple[str, ...]) -> np.ndarray | str:
    """Where each of JOINT_NAMES is in ``names``, or why that cannot be read (a sentence)."""
    missing = [name for name in JOINT_NAMES if name not in names]
    repeated = [name for name in JOINT_NAMES if names.count(name) > 1]
    if missing or repeated:
        problem = f"lack {missing}" if missing else f"name {repeated} more than once"
        return f"joint state names {list(names)} {problem}; they must hold {list(JOINT_NAMES)}"
    return np.array([names.index(name) for name in JOINT_NAMES])


def parse_joint_state(msg: object) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp [ns], q (5,), qd (5,)) of a /joint_states message (CDR bytes or object).

    The joints are read by name, in any order, other joints ignored (as
    ros2_control's joint_state_broadcaster orders them as it likes).
    MessageError if it is unusable: unreadable, a joint missing or named
    twice, a vector not of one value per name, non-finite, or a leg length
    <= 0.
    """
    fields = _joint_state_fields(msg)
    position, velocity = fields.position, fields.velocity
    if fields.names != JOINT_NAMES:
        indices = _joint_indices(fields.names)
        if isinstance(indices, str):
            raise MessageError(indices)
        count = len(fields.names)
        position = _finite_vector(position, count, "joint state position", check=False)[indices]
        velocity = _finite_vector(velocity, count, "joint state velocity", check=False)[indices]
    q = _finite_vector(position, 5, "joint state position")
    qd = _finite_vector(velocity, 5, "joint state velocity")
    if q[1] <= 0.0 or q[3] <= 0.0:
        raise MessageError(
            f"joint state has leg lengths zeta1={float(q[1])!r}, "
            f"zeta2={float(q[3])!r}; both must be > 0 m"
        )
    return fields.ns, q, qd


def effort_command_cdr(ns: int, efforts: np.ndarray) -> bytes:
    """/effort_commands as the controller publishes it (CDR bytes).

    [T1, F1, F2] [N.m, N, N] on theta1, zeta1, zeta2, stamped with the state answered.
    """
    return encode_joint_state(ns, FRAME_ID, ACTUATED_JOINT_NAMES, _NO_VALUES, _NO_VALUES, efforts)


def parse_effort_command(msg: object) -> tuple[int, np.ndarray]:
    """(stamp [ns], efforts (3,)) of an /effort_commands message (CDR bytes or object).

    MessageError if it is unusable.
    """
    fields = _joint_state_fields(msg)
    if fields.names != ACTUATED_JOINT_NAMES:
        raise MessageError(
            f"effort command names {list(fields.names)} are not {list(ACTUATED_JOINT_NAMES)}"
        )
    return fields.ns, _finite_vector(fields.effort, 3, "effort command")


def forward_command_cdr(values: np.ndarray) -> bytes:
    """A forward command (std_msgs/Float64MultiArray, CDR bytes) of efforts [N.m, N]: no stamp.

    ``values`` (3,) in the order of the controller's ``actuated_joints``.
    """
    return encode_float64_multi_array(values)


def parse_forward_command(msg: object) -> np.ndarray:
    """The efforts (3,) [T1, F1, F2] of a forward command (CDR bytes or Float64MultiArray object).

    The values in the order theta1, zeta1, zeta2.  MessageError if it is
    unreadable, not three values or non-finite (the plant then holds the
    last good command, where ros2_control drops it and holds the last one).
    """
    if isinstance(msg, bytes):
        try:
            values = decode_float64_multi_array(msg)
        except CdrError as exc:
            raise MessageError(f"unreadable Float64MultiArray: {exc}") from None
    else:
        values = np.array(msg.data, dtype=float)
    return _finite_vector(values, 3, "forward command")


def pose_cdr(ns: int, x: np.ndarray) -> bytes:
    """PoseStamped of the platform as published (CDR bytes).

    P = (x_P, y_P, 0) [m] and the yaw theta3 [rad] as a quaternion.
    """
    half_yaw = 0.5 * float(x[2])
    return encode_stamped_doubles(
        ns,
        FRAME_ID,
        (float(x[0]), float(x[1]), 0.0, 0.0, 0.0, math.sin(half_yaw), math.cos(half_yaw)),
    )


def vector3_cdr(ns: int, v: np.ndarray) -> bytes:
    """Vector3Stamped as published (CDR bytes), e.g. the tracking error e = x_d - x [m, m, rad]."""
    return encode_stamped_doubles(ns, FRAME_ID, [float(c) for c in v])


def marker_array_cdr(ns: int, markers: Sequence[MarkerFields], frame_id: str = FRAME_ID) -> bytes:
    """A MarkerArray as published (CDR bytes): the markers stamped ``ns`` [ns] in ``frame_id``.

    The plant's are in its URDF's root link; the controller's in FRAME_ID.
    """
    return encode_marker_array(ns, frame_id, markers)


def diagnostics_cdr(
    ns: int, name: str, level: bytes, message: str, values: Mapping[str, object]
) -> bytes:
    """A DiagnosticArray with one status as published (CDR bytes); values are stringified.

    hardware_id is the package.
    """
    return encode_diagnostic_status(
        ns, "", level, name, message, PACKAGE, {key: str(value) for key, value in values.items()}
    )
