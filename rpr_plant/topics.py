"""Topic names and message types of the system (no ROS import: the bag reader uses them too)."""

TOPIC_JOINT_STATES = "/joint_states"
TOPIC_EFFORT_COMMANDS = "/effort_commands"
TOPIC_CLOCK = "/clock"
TOPIC_POSE = "/platform/pose"
TOPIC_DESIRED_POSE = "/platform/desired_pose"
TOPIC_TRACKING_ERROR = "/controller/tracking_error"
TOPIC_DIAGNOSTICS = "/diagnostics"

TOPIC_TYPES: dict[str, str] = {
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_EFFORT_COMMANDS: "sensor_msgs/msg/JointState",
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_DESIRED_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_TRACKING_ERROR: "geometry_msgs/msg/Vector3Stamped",
    TOPIC_DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}
"""Every topic of the system and its message type (rosbag2 spelling)."""
