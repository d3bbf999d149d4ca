"""Topic names, message types and frame of the system (no ROS import: the bag reader uses them)."""

from __future__ import annotations

__all__ = [
    "FRAME_ID",
    "PACKAGE",
    "TOPIC_CLOCK",
    "TOPIC_DESIRED_POSE",
    "TOPIC_DIAGNOSTICS",
    "TOPIC_EFFORT_COMMANDS",
    "TOPIC_JOINT_STATES",
    "TOPIC_POSE",
    "TOPIC_TRACKING_ERROR",
    "TOPIC_TRUE_JOINT_STATES",
    "TOPIC_TYPES",
]

PACKAGE = "rpr_singularity_control"
"""The ROS 2 package; also the hardware_id of every diagnostic status."""

FRAME_ID = "world"
"""header.frame_id of every stamped message."""

TOPIC_JOINT_STATES = "/joint_states"
"""The joint state the controller sees: measured, with the plant's measurement noise if any."""
TOPIC_TRUE_JOINT_STATES = "/plant/true_joint_states"
"""The plant's true joint state, published beside /joint_states when the measurement is noisy."""
TOPIC_EFFORT_COMMANDS = "/effort_commands"
TOPIC_CLOCK = "/clock"
TOPIC_POSE = "/platform/pose"
TOPIC_DESIRED_POSE = "/platform/desired_pose"
TOPIC_TRACKING_ERROR = "/controller/tracking_error"
TOPIC_DIAGNOSTICS = "/diagnostics"

TOPIC_TYPES: dict[str, str] = {
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_TRUE_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_EFFORT_COMMANDS: "sensor_msgs/msg/JointState",
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_DESIRED_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_TRACKING_ERROR: "geometry_msgs/msg/Vector3Stamped",
    TOPIC_DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}
"""Every topic of the system and its message type (rosbag2 spelling)."""
