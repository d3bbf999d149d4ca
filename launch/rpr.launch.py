"""Start the plant, the controller and the recorder with the parameter files of config/.

For users with a full ROS 2 Jazzy install (``ros2 launch rpr_singularity_control
rpr.launch.py``); the files run scenario 5 of the thesis in lockstep.  Without
``launch`` (PyPI install) use ``rpr-run --scenario ID`` instead.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node
from rpr_analysis.run import node_cpus

PACKAGE = 'rpr_singularity_control'
NODES = (('plant', 'rpr-plant'), ('controller', 'rpr-controller'), ('recorder', 'rpr-record'))
PREFIXES = {'recorder': 'chrt --idle 0',
            **{name: f'taskset -c {cpu}' for name, cpu in node_cpus().items()}}
"""As under rpr-run: the recorder under SCHED_IDLE (rpr_analysis.run.RECORDER_POLICY), the plant and
the controller on a CPU each."""


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    return LaunchDescription([
        Node(package=PACKAGE, executable=executable, name=name, output='screen',
             parameters=[os.path.join(config, name + '.yaml')], prefix=PREFIXES.get(name))
        for name, executable in NODES
    ])
