"""The recorder's ROS parameters, each declared once (:class:`ParameterSpec`), without rclpy.

Apart from :mod:`rpr_analysis.record` (the node, which needs rclpy) so that
``rpr-run`` can read their names (the keys a ``--params`` file may set for
the recorder) without loading ROS.
"""

from __future__ import annotations

from rpr_interfaces.command_interface import FORWARD_COMMAND_TYPE, TOPIC_FORWARD_COMMANDS
from rpr_interfaces.parameter_spec import ParameterSpec
from rpr_interfaces.topics import RECORDED_TOPIC_TYPES, TOPIC_TYPES

__all__ = ["COMPRESSIONS", "PARAMETER_SPECS", "RECORDABLE_TOPICS"]

COMPRESSIONS: tuple[str, ...] = ("zstd", "none")
"""Values of the ``compression`` parameter: zstd MCAP chunks, or none."""

RECORDABLE_TOPICS: dict[str, str] = {
    **RECORDED_TOPIC_TYPES,
    TOPIC_FORWARD_COMMANDS: FORWARD_COMMAND_TYPE,
}
"""What the recorder can record (topic -> type): the system's topics, /parameter_events and
the forward commands."""

PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "bag",
        "bags/record-<UTC time>-p<process id>",
        "output directory of the rosbag2 bag; must not exist yet",
    ),
    ParameterSpec(
        "topics",
        list(TOPIC_TYPES),
        "topics to record (absolute names); the system's by default",
        constraints=f"each one of {', '.join(RECORDABLE_TOPICS)}",
    ),
    ParameterSpec("compression", COMPRESSIONS[0], "MCAP chunk compression", choices=COMPRESSIONS),
    ParameterSpec(
        "custom_data",
        [],
        "key=value items written into metadata.yaml custom_data",
        constraints="each of the form key=value",
        shown_default="none",
    ),
)
"""The recorder's parameters, all read-only; ``bag`` defaults to a ``default_bag_path``."""
