"""The QoS profiles of the system's topics."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_parameter_events,
)

__all__ = [
    "LATCHED_QOS",
    "LATEST_QOS",
    "PARAMETER_EVENTS_QOS",
    "READER_QOS",
    "ROBOT_DESCRIPTION_QOS",
    "STEP_QOS",
]

STEP_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""QoS of every topic's writer: reliable, 1000 messages deep for acknowledgements to catch up,
and transient-local, so a reader matched a moment after a writer's first message (the
recorder, when the controller answers the first state) still receives it.  A reader that
takes messages slower than they come needs a deeper history of its own: :data:`READER_QOS`."""

LATEST_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    durability=DurabilityPolicy.VOLATILE,
)
"""Reader QoS of the control loop's inputs (the plant's commands, the controller's states):
only the newest message matters."""

LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""QoS of a message published once that every reader, however late, must get (a "latched"
topic): the desired path on /controller/markers, on a writer of its own, so that the
desired-pose markers published after it never push it out of the writer's history.  A
viewer gets it with a transient-local reader (RViz: Durability Policy Transient Local)."""

ROBOT_DESCRIPTION_QOS = LATCHED_QOS
"""QoS of /robot_description, writer and readers: reliable, transient local, depth 1 (what
robot_state_publisher offers), the plant publishing it once at start-up."""

READER_QOS = QoSProfile(
    reliability=STEP_QOS.reliability,
    history=STEP_QOS.history,
    depth=10_000,
    durability=STEP_QOS.durability,
)
"""QoS of the recorder's readers: :data:`STEP_QOS` with a history of 10 s of 1 kHz steps.

A reader acknowledges what it receives, then keeps it until its callback
takes it; a recorder slower than a lockstep loop falls behind, and a reader
as deep as the writers would drop the oldest messages.  The history grows
only while the recorder is behind (about 2 kB per message held); see
docs/performance.md for the measurements behind the depth."""

PARAMETER_EVENTS_QOS = qos_profile_parameter_events
"""QoS of /parameter_events, ROS's own (every node's writer): reliable, 1000 deep,
volatile; a transient-local reader such as :data:`READER_QOS` would match none of them."""
