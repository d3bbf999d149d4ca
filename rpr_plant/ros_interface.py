"""The ROS 2 interface shared by the nodes: topic names, QoS, message <-> array.

Everything the plant, the controller and the recorder must agree on lives
here, so the nodes stay thin adapters.  The nodes publish every per-step
message as CDR bytes (``*_cdr``, see :mod:`rpr_plant.cdr`); the
``*_message`` functions give the same messages as objects, for tests and
tools.  Conversions are strict: a message that is unreadable, non-finite, of
the wrong length or names the wrong joints raises :class:`MessageError` with
one sentence saying what is wrong.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from rpr_plant.cdr import (
    CdrError, JointStateFields, decode_joint_state, encode_diagnostic_status, encode_joint_state,
    encode_stamped_doubles, encode_time, stamp_from_cdr)
from rpr_plant.model import ACTUATED_JOINT_NAMES, JOINT_NAMES
from rpr_plant.topics import (  # re-exported: the nodes take them from here
    TOPIC_CLOCK,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_POSE,
    TOPIC_TRACKING_ERROR,
    TOPIC_TYPES,
)

PACKAGE = "rpr_singularity_control"

FRAME_ID = "world"
_NO_VALUES = np.empty(0)

STEP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""QoS of every topic: reliable, 1000 messages deep for acknowledgements to catch up (a
reader that takes messages slower than they come needs a deeper history of its own: the
recorder's, rpr_analysis.record.READER_QOS), and transient-local, so a reader matched a
moment after a writer's first message (the recorder, when the controller answers the
first state) still receives it."""

LATEST_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=1, durability=DurabilityPolicy.VOLATILE)
"""Reader QoS of the realtime plant's commands: only the newest one matters."""

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN,
                          DiagnosticStatus.ERROR, DiagnosticStatus.STALE)


RCLError = rclpy_implementation.RCLError
"""What a publish raises when Ctrl-C / SIGTERM shut the context down in the middle of a callback."""


class MessageError(ValueError):
    """A received message cannot be used; the text says why."""


# ---------------------------------------------------------------------------
# Time
# ---------------------------------------------------------------------------

def stamp_from_ns(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def step_time_ns(step: int, dt_ns: int) -> int:
    """Simulated time of control step k [ns]: k * dt."""
    return step * dt_ns


def seconds_from_ns(ns: int) -> float:
    """Simulated time [s] of a stamp in ns; the core's float t."""
    return ns * 1e-9


def clock_cdr(ns: int) -> bytes:
    """rosgraph_msgs/Clock carrying the simulated time [ns], as published (CDR bytes)."""
    return encode_time(ns)


def clock_message(ns: int) -> Clock:
    """:func:`clock_cdr` as a message object."""
    return deserialize_message(clock_cdr(ns), Clock)


# ---------------------------------------------------------------------------
# Joint states and effort commands
# ---------------------------------------------------------------------------

def _finite_vector(values: np.ndarray, length: int, what: str) -> np.ndarray:
    if values.shape != (length,):
        raise MessageError(f"{what} has {values.size} values, expected {length}")
    if not np.isfinite(values).all():
        raise MessageError(f"{what} holds a non-finite value ({values.tolist()})")
    return values


def _joint_state_fields(msg: JointState | bytes) -> JointStateFields:
    """The fields of a JointState received as an object or as CDR bytes (a ``raw=True`` subscription)."""
    if isinstance(msg, bytes):
        try:
            return decode_joint_state(msg)
        except CdrError as exc:
            raise MessageError(f"unreadable JointState: {exc}") from None
    return JointStateFields(stamp_to_ns(msg.header.stamp), msg.header.frame_id, tuple(msg.name),
                            np.array(msg.position, dtype=float), np.array(msg.velocity, dtype=float),
                            np.array(msg.effort, dtype=float))


def message_stamp(msg: JointState | bytes) -> int | None:
    """The stamp [ns] of a JointState object or CDR bytes; None if the bytes hold none."""
    if not isinstance(msg, bytes):
        return stamp_to_ns(msg.header.stamp)
    try:
        return stamp_from_cdr(msg)
    except CdrError:
        return None


def joint_state_cdr(ns: int, q: np.ndarray, qd: np.ndarray, effort: np.ndarray) -> bytes:
    """/joint_states as the plant publishes it (CDR bytes): the five joints' position [rad, m],
    velocity [rad/s, m/s] and the effort applied [N.m, N] (5,) each."""
    return encode_joint_state(ns, FRAME_ID, JOINT_NAMES, q, qd, effort)


def joint_state_message(ns: int, q: np.ndarray, qd: np.ndarray, effort: np.ndarray) -> JointState:
    """:func:`joint_state_cdr` as a message object."""
    return deserialize_message(joint_state_cdr(ns, q, qd, effort), JointState)


def parse_joint_state(msg: JointState | bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp [ns], q (5,), qd (5,)) of a /joint_states message (object or CDR bytes); MessageError if unusable."""
    fields = _joint_state_fields(msg)
    if fields.names != JOINT_NAMES:
        raise MessageError(f"joint state names {list(fields.names)} are not {list(JOINT_NAMES)}")
    q = _finite_vector(fields.position, 5, "joint state position")
    qd = _finite_vector(fields.velocity, 5, "joint state velocity")
    if q[1] <= 0.0 or q[3] <= 0.0:
        raise MessageError(f"joint state has leg lengths zeta1={float(q[1])!r}, zeta2={float(q[3])!r}; "
                           "both must be > 0 m")
    return fields.ns, q, qd


def effort_command_cdr(ns: int, efforts: np.ndarray) -> bytes:
    """/effort_commands as the controller publishes it (CDR bytes): [T1, F1, F2] [N.m, N, N] on
    theta1, zeta1, zeta2, stamped with the state answered."""
    return encode_joint_state(ns, FRAME_ID, ACTUATED_JOINT_NAMES, _NO_VALUES, _NO_VALUES, efforts)


def effort_command_message(ns: int, efforts: np.ndarray) -> JointState:
    """:func:`effort_command_cdr` as a message object."""
    return deserialize_message(effort_command_cdr(ns, efforts), JointState)


def parse_effort_command(msg: JointState | bytes) -> tuple[int, np.ndarray]:
    """(stamp [ns], efforts (3,)) of an /effort_commands message (object or CDR bytes); MessageError if unusable."""
    fields = _joint_state_fields(msg)
    if fields.names != ACTUATED_JOINT_NAMES:
        raise MessageError(f"effort command names {list(fields.names)} are not {list(ACTUATED_JOINT_NAMES)}")
    return fields.ns, _finite_vector(fields.effort, 3, "effort command")


# ---------------------------------------------------------------------------
# Poses, errors, diagnostics
# ---------------------------------------------------------------------------

def pose_cdr(ns: int, x: np.ndarray) -> bytes:
    """PoseStamped of the platform as published (CDR bytes): P = (x_P, y_P, 0) [m], yaw theta3 [rad]
    as a quaternion."""
    half_yaw = 0.5 * float(x[2])
    return encode_stamped_doubles(ns, FRAME_ID, (float(x[0]), float(x[1]), 0.0,
                                                 0.0, 0.0, math.sin(half_yaw), math.cos(half_yaw)))


def pose_message(ns: int, x: np.ndarray) -> PoseStamped:
    """:func:`pose_cdr` as a message object."""
    return deserialize_message(pose_cdr(ns, x), PoseStamped)


def vector3_cdr(ns: int, v: np.ndarray) -> bytes:
    """Vector3Stamped as published (CDR bytes), e.g. the tracking error e = x_d - x [m, m, rad]."""
    return encode_stamped_doubles(ns, FRAME_ID, [float(c) for c in v])


def vector3_message(ns: int, v: np.ndarray) -> Vector3Stamped:
    """:func:`vector3_cdr` as a message object."""
    return deserialize_message(vector3_cdr(ns, v), Vector3Stamped)


def diagnostics_cdr(ns: int, name: str, level: bytes, message: str, values: Mapping[str, object]) -> bytes:
    """A DiagnosticArray with one status as published (CDR bytes); values are stringified."""
    return encode_diagnostic_status(ns, "", level, name, message, PACKAGE,
                                    {key: str(value) for key, value in values.items()})


def diagnostics_message(ns: int, name: str, level: bytes, message: str,
                        values: Mapping[str, object]) -> DiagnosticArray:
    """:func:`diagnostics_cdr` as a message object."""
    return deserialize_message(diagnostics_cdr(ns, name, level, message, values), DiagnosticArray)
