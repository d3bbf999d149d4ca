"""What the controller node publishes: its writers and the messages of one answer (CDR bytes).

Apart from :mod:`rpr_control.controller_node` so that the node only wires
things up.  One answer to the state stamped ``ns`` is the command (an
/effort_commands JointState stamped like the state, or with the
``forward_command`` interface a Float64MultiArray in the order of
``actuated_joints``), the desired pose, the tracking error, the distance to
the singularity with the thresholds in force, the desired pose's markers
every few steps and the controller's diagnostic status.  The desired path
goes out once at construction, on a writer that keeps it for late readers.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from rpr_control.guard import Answer
from rpr_control.law import ControllerSettings
from rpr_control.paths import Path
from rpr_interfaces.cdr import (
    diagnostics_cdr,
    effort_command_cdr,
    forward_command_cdr,
    marker_array_cdr,
    pose_cdr,
    vector3_cdr,
)
from rpr_interfaces.contract import CONTROLLER_STATUS, MODE_NAMES
from rpr_interfaces.qos import LATCHED_QOS, STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
)
from rpr_plant.markers import desired_path_markers, desired_pose_markers
from rpr_plant.model import ManipulatorParams

__all__ = ["PATH_MARKER_POINTS", "ZERO_COMMAND_ACK_TIMEOUT", "ControllerOutputs"]

PATH_MARKER_POINTS = 201
"""Poses sampled (evenly in arc length) for the desired path's LINE_STRIP."""
ZERO_COMMAND_ACK_TIMEOUT = 1.0
"""Bound [s] on the wait for the readers to acknowledge the zero command sent on shutdown."""


class ControllerOutputs:
    """The controller's writers on ``node``.

    ``command_topic``: the forward commands' topic, used when ``order`` (the
    indices of ``actuated_joints`` among the efforts) is not None;
    ``markers_every``: the desired pose's markers every that many steps of
    ``dt_ns`` (0: none); ``path``: the desired path, drawn once.
    """

    def __init__(
        self,
        node: Node,
        command_topic: str,
        order: np.ndarray | None,
        markers_every: int,
        dt_ns: int,
        path: Path,
    ) -> None:
        self.order = order
        self._markers_every, self._dt_ns = markers_every, dt_ns
        self._command = (
            node.create_publisher(JointState, TOPIC_EFFORT_COMMANDS, STEP_QOS)
            if order is None
            else node.create_publisher(Float64MultiArray, command_topic, STEP_QOS)
        )
        self._desired = node.create_publisher(PoseStamped, TOPIC_DESIRED_POSE, STEP_QOS)
        self._error = node.create_publisher(Vector3Stamped, TOPIC_TRACKING_ERROR, STEP_QOS)
        self._diagnostics = node.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, STEP_QOS)
        self._distance = node.create_publisher(Vector3Stamped, TOPIC_SINGULARITY_DISTANCE, STEP_QOS)
        self._markers = node.create_publisher(MarkerArray, TOPIC_CONTROLLER_MARKERS, STEP_QOS)
        # The path on a writer of its own that keeps it for late readers, stamped 0.
        poses = path.pose(np.linspace(0.0, path.length, PATH_MARKER_POINTS))
        self._path = node.create_publisher(MarkerArray, TOPIC_CONTROLLER_MARKERS, LATCHED_QOS)
        self._path.publish(marker_array_cdr(0, desired_path_markers(poses)))

    def diagnose(self, ns: int, name: str, level: bytes, message: str, values: dict) -> None:
        """Publish one diagnostic status stamped ``ns`` [ns]."""
        self._diagnostics.publish(diagnostics_cdr(ns, name, level, message, values))

    def answer(
        self,
        ns: int,
        answer: Answer,
        settings: ControllerSettings,
        model: ManipulatorParams,
    ) -> None:
        """Publish the answer to the state stamped ``ns`` [ns]: the command first."""
        self._command.publish(
            effort_command_cdr(ns, answer.efforts)
            if self.order is None
            else forward_command_cdr(answer.efforts[self.order])
        )
        self._desired.publish(pose_cdr(ns, answer.x_d))
        self._error.publish(vector3_cdr(ns, answer.error))
        eps, width = settings.singularity_eps, settings.blend_width
        distance = answer.status.singularity_distance
        self._distance.publish(vector3_cdr(ns, (distance, eps, eps + width)))
        if self._markers_every and round(ns / self._dt_ns) % self._markers_every == 0:
            self._markers.publish(marker_array_cdr(ns, desired_pose_markers(model, answer.x_d)))
        mode, values = MODE_NAMES[answer.status.mode], answer.status.values()
        self.diagnose(ns, CONTROLLER_STATUS, answer.level, mode, values)

    def send_zero_command(self) -> bool:
        """Send one zero forward command, so a ros2_control robot does not hold the last one.

        Waits (at most ZERO_COMMAND_ACK_TIMEOUT) until its readers have it;
        whether they all acknowledged it.  Nothing to do (True) with the
        joint_state interface, whose plant never holds a command beyond its
        watchdog.
        """
        if self.order is None:
            return True
        self._command.publish(forward_command_cdr(np.zeros(len(self.order))))
        return self._command.wait_for_all_acked(Duration(seconds=ZERO_COMMAND_ACK_TIMEOUT))
