"""The system's messages as rclpy message objects, for tests: built from the nodes' CDR bytes."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from rpr_interfaces.cdr import (
    clock_cdr,
    diagnostics_cdr,
    effort_command_cdr,
    joint_state_cdr,
    marker_array_cdr,
    pose_cdr,
    vector3_cdr,
)

__all__ = [
    "clock_message",
    "diagnostics_message",
    "effort_command_message",
    "joint_state_message",
    "marker_array_message",
    "pose_message",
    "stamp_from_ns",
    "stamp_to_ns",
    "vector3_message",
]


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
