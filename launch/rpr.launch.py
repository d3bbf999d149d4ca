"""Start the plant, the controller and the recorder with the parameter files of config/.

For users with a full ROS 2 Jazzy install (``ros2 launch rpr_singularity_control
rpr.launch.py``); the files run scenario 5 of the thesis in lockstep.  Without
``launch`` (PyPI install) use ``rpr-run --scenario ID`` instead.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription
from rpr_analysis.run import launch_prefix, node_cpus

PACKAGE = "rpr_singularity_control"
NODES = (("plant", "rpr-plant"), ("controller", "rpr-controller"), ("recorder", "rpr-record"))
CPUS = node_cpus()
"""Placed as under rpr-run in lockstep: rpr_analysis.run.node_cpus and launch_prefix."""


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    return LaunchDescription(
        [
            Node(
                package=PACKAGE,
                executable=executable,
                name=name,
                output="screen",
                parameters=[os.path.join(config, name + ".yaml")],
                prefix=launch_prefix(name, CPUS),
            )
            for name, executable in NODES
        ]
    )
