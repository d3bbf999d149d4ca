"""The two command interfaces between the controller and the plant (or a ros2_control robot).

* ``joint_state`` (the default): the efforts go out as a sensor_msgs/JointState
  on /effort_commands, stamped like the state they answer, named
  theta1, zeta1, zeta2 (:func:`rpr_interfaces.cdr.effort_command_cdr`).
* ``forward_command``: what ros2_control's forward command controllers
  (``effort_controllers/JointGroupEffortController``) take -- a
  std_msgs/Float64MultiArray on ``/<controller_name>/commands``, default
  :data:`TOPIC_FORWARD_COMMANDS`, the values in the order of the
  controller's ``joints`` parameter (our controller's ``actuated_joints``),
  no stamp, no names (:func:`rpr_interfaces.cdr.forward_command_cdr`).
  Such a controller drops non-finite commands and holds the last one
  forever, so our controller sends one zero command when it stops.

Pairing without a stamp.  In lockstep the plant has exactly one state
outstanding: it publishes state k + 1 only after it has taken a command
while awaiting state k.  The controller answers every state it takes exactly
once (a state not newer than the last answered one gets no command), its
state reader and the plant's command reader are reliable and volatile (no
command from before the reader existed), so the first command that arrives
while state k is outstanding is the answer to state k: the plant gives an
unstamped command the stamp of its newest state
(:meth:`rpr_plant.stepping.PlantSession.newest_stamp_ns`).
A command that never comes trips the command watchdog, which stops a
lockstep run, so no later command can be taken for a state it does not
answer.  A second publisher on the command topic would break this; run one
controller.  In realtime the same rule attributes a command to the newest
state, which is exact while the controller answers each state before the
next one goes out.  A bag of such a run pairs the n-th command with the
n-th answered state (:mod:`rpr_analysis.bagio`).

No ROS import: the bag reader uses these names.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from rpr_interfaces.contract import ACTUATED_JOINT_NAMES

__all__ = [
    "COMMAND_INTERFACES",
    "FORWARD_COMMAND",
    "FORWARD_COMMAND_TYPE",
    "JOINT_STATE",
    "TOPIC_FORWARD_COMMANDS",
    "actuated_order",
    "check_command_topic",
]

JOINT_STATE = "joint_state"
FORWARD_COMMAND = "forward_command"
COMMAND_INTERFACES: tuple[str, ...] = (JOINT_STATE, FORWARD_COMMAND)
"""Values of the nodes' ``command_interface`` parameter; the first is the default."""

TOPIC_FORWARD_COMMANDS = "/effort_controller/commands"
"""Default ``command_topic``: the commands topic of a forward command controller named
``effort_controller``."""
FORWARD_COMMAND_TYPE = "std_msgs/msg/Float64MultiArray"
"""The message type of the forward command topic (rosbag2 spelling)."""

_ABSOLUTE_TOPIC = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")


def check_command_topic(topic: str) -> str:
    """``topic`` if it is an absolute ROS topic name, else ValueError in one sentence."""
    if not _ABSOLUTE_TOPIC.fullmatch(topic):
        raise ValueError(
            f"parameter command_topic={topic!r} must be an absolute ROS topic name: "
            "'/' then tokens of letters, digits and '_' separated by '/', none starting "
            "with a digit (e.g. /effort_controller/commands)"
        )
    return topic


def actuated_order(actuated_joints: Sequence[str]) -> np.ndarray:
    """Indices into [T1, F1, F2] giving the efforts in the order ``actuated_joints`` names them.

    ``efforts[actuated_order(names)]`` holds the effort of ``names[i]`` at i.
    ValueError in one sentence unless ``actuated_joints`` names theta1, zeta1
    and zeta2 once each.
    """
    names = list(actuated_joints)
    if sorted(names) != sorted(ACTUATED_JOINT_NAMES):
        raise ValueError(
            f"parameter actuated_joints={names!r} must name each of "
            f"{', '.join(ACTUATED_JOINT_NAMES)} exactly once, in the order of the command's values"
        )
    return np.array([ACTUATED_JOINT_NAMES.index(name) for name in names])
