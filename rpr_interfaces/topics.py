"""Topic names, message types and frame of the system (no ROS import: the bag reader uses them)."""

from __future__ import annotations

__all__ = [
    "FRAME_ID",
    "PACKAGE",
    "RECORDED_TOPIC_TYPES",
    "ROBOT_DESCRIPTION_TYPE",
    "TOPIC_CLOCK",
    "TOPIC_CONTROLLER_MARKERS",
    "TOPIC_DESIRED_POSE",
    "TOPIC_DIAGNOSTICS",
    "TOPIC_EFFORT_COMMANDS",
    "TOPIC_JOINT_STATES",
    "TOPIC_PARAMETER_EVENTS",
    "TOPIC_PLATFORM_MARKERS",
    "TOPIC_POSE",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_SINGULARITY_DISTANCE",
    "TOPIC_TRACKING_ERROR",
    "TOPIC_TRUE_JOINT_STATES",
    "TOPIC_TYPES",
]

PACKAGE = "rpr_singularity_control"
"""The ROS 2 package; also the hardware_id of every diagnostic status."""

FRAME_ID = "base_link"
"""header.frame_id of every stamped message but the plant's markers: the base frame (origin at
A, x towards C).  The plant's markers are in the root link of its URDF (/robot_description),
which is ``base_link`` for the shipped 2-RPR.

Foxglove's 3D panel takes its frames from the messages and prefers ``base_link`` as its
display frame; RViz needs Fixed Frame set to it.  No /tf is published."""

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
TOPIC_PLATFORM_MARKERS = "/platform/markers"
TOPIC_CONTROLLER_MARKERS = "/controller/markers"
TOPIC_SINGULARITY_DISTANCE = "/controller/singularity_distance"
TOPIC_ROBOT_DESCRIPTION = "/robot_description"
"""The URDF text of the plant's mechanism, exactly its file, published once at start-up on a
transient-local writer (:data:`rpr_interfaces.qos.ROBOT_DESCRIPTION_QOS`), as
robot_state_publisher does: a viewer or recorder however late gets it."""
ROBOT_DESCRIPTION_TYPE = "std_msgs/msg/String"
"""The message type of /robot_description (rosbag2 spelling)."""
TOPIC_PARAMETER_EVENTS = "/parameter_events"
"""ROS's own topic: every node publishes the parameters it declares and changes there."""

TOPIC_TYPES: dict[str, str] = {
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_TRUE_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_EFFORT_COMMANDS: "sensor_msgs/msg/JointState",
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_DESIRED_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_TRACKING_ERROR: "geometry_msgs/msg/Vector3Stamped",
    TOPIC_DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    TOPIC_PLATFORM_MARKERS: "visualization_msgs/msg/MarkerArray",
    TOPIC_CONTROLLER_MARKERS: "visualization_msgs/msg/MarkerArray",
    TOPIC_SINGULARITY_DISTANCE: "geometry_msgs/msg/Vector3Stamped",
}
"""Every per-step topic of the system and its message type (rosbag2 spelling).

/platform/markers (the plant) draws the mechanism and /controller/markers (the controller)
the desired path and pose; /controller/singularity_distance
carries, for every answered state, x = the distance to the drive singularity, y =
singularity_eps and z = singularity_eps + blend_width [rad]: the law is the modified one
while x < y and blended while y <= x < z."""

RECORDED_TOPIC_TYPES: dict[str, str] = {
    **TOPIC_TYPES,
    TOPIC_PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
    TOPIC_ROBOT_DESCRIPTION: ROBOT_DESCRIPTION_TYPE,
}
"""What the recorder can record (and rpr-run records): the per-step topics, the parameter
events and /robot_description."""
