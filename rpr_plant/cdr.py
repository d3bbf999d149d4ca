"""ROS messages as CDR bytes, written (and JointState read) without rclpy's message conversion.

rclpy converts a message object to C and back on every publish and receipt;
publishing the serialized bytes instead (``Publisher.publish(bytes)``) and
subscribing with ``raw=True`` skips both conversions.  Measured here
(2026-12-15, bench-style ping-pong pinned to two CPUs, EventsExecutor): a
round trip with a JointState parsed and rebuilt at the far end took
120-150 us as message objects and 60-87 us as bytes.  The nodes publish
their per-step messages this way: the JointStates of the control loop
(:func:`encode_joint_state`, read back by :func:`decode_joint_state`), and
/clock, the poses, the tracking error and the diagnostics (:func:`encode_time`,
:func:`encode_stamped_doubles`, :func:`encode_diagnostic_status`).

Encoding: OMG CDR, little endian (encapsulation 0x0001, what rmw_fastrtps
writes), fields in message order with each primitive aligned to its size
relative to the start of the payload; a double sequence is its uint32 count,
then (when not empty) the doubles aligned to 8.  The encoders write zero
padding and no trailing bytes; :func:`decode_joint_state` reads any valid
encoding, whatever its padding bytes hold.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping, Sequence

import numpy as np

CDR_LE = b"\x00\x01\x00\x00"
"""Encapsulation header of little-endian plain CDR."""
_HEADER = 4
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")


class CdrError(ValueError):
    """Bytes that are not a little-endian CDR JointState; the text says where they stop making sense."""


@dataclass(frozen=True)
class JointStateFields:
    """The fields of a JointState: stamp [ns], frame_id, names and the three value vectors (float64)."""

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
    """A CDR string (aligned uint32 length with the NUL, bytes, NUL) written at payload ``offset``."""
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
    """The CDR bytes of a message that is one builtin_interfaces/Time (rosgraph_msgs/Clock): ``ns`` >= 0."""
    return CDR_LE + _time(ns)


def encode_stamped_doubles(ns: int, frame_id: str, values: Sequence[float]) -> bytes:
    """The CDR bytes of a message that is a std_msgs/Header then float64 fields only, in order.

    E.g. geometry_msgs/PoseStamped (position x, y, z, orientation x, y, z, w)
    or Vector3Stamped (x, y, z); stamped ``ns`` [ns since the epoch, >= 0].
    """
    head = _time(ns) + _string(frame_id, 8)
    return CDR_LE + head + bytes(_pad(len(head), 8)) + struct.pack(f"<{len(values)}d", *values)


def encode_diagnostic_status(ns: int, frame_id: str, level: bytes, name: str, message: str, hardware_id: str,
                             values: Mapping[str, str]) -> bytes:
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


def encode_joint_state(ns: int, frame_id: str, names: Sequence[str], position: np.ndarray,
                       velocity: np.ndarray, effort: np.ndarray) -> bytes:
    """The CDR bytes of a JointState stamped ``ns`` [ns since the epoch, >= 0]; vectors of float64."""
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
            raise CdrError(f"not little-endian CDR (encapsulation {bytes(data[:2]).hex() or 'missing'}, "
                           f"expected {CDR_LE[:2].hex()})")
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
        raw = bytes(self.data[start:start + length])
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
        return np.frombuffer(self.data, dtype="<f8", count=count, offset=start).astype(float)  # a copy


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
        if reader.data[_HEADER + 8:_HEADER + 8 + len(head)] == head:
            reader.offset += len(head)
            break
    else:
        frame_id = reader.string("frame_id")
        names = tuple(reader.string(f"name {i}") for i in range(reader.u32("the name count")))
        if len(_KNOWN_HEADS) < _MAX_KNOWN_HEADS:
            _KNOWN_HEADS[_frame_and_names(frame_id, names)] = (frame_id, names)
    return JointStateFields(ns, frame_id, names, reader.doubles("position"), reader.doubles("velocity"),
                            reader.doubles("effort"))


def stamp_from_cdr(data: bytes | memoryview) -> int:
    """Integer nanoseconds of the builtin_interfaces/Time that opens a CDR message; CdrError if too short.

    ``data`` is a serialized message with its 4-byte encapsulation header
    (byte 1 odd: little endian, else big endian); sec (int32) and nanosec
    (uint32) follow it -- a std_msgs/Header's stamp, or a rosgraph_msgs/Clock.
    """
    if len(data) < _HEADER + 8:
        raise CdrError(f"truncated at the stamp: {len(data)} bytes, {_HEADER + 8} needed")
    sec, nanosec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, _HEADER)
    return sec * 1_000_000_000 + nanosec
