"""What the plant node publishes: its writers and the messages of one state (CDR bytes).

Apart from :mod:`rpr_plant.plant_node` so that the node only wires things
up.  At start-up the URDF of the plant's mechanism goes out once on
/robot_description (transient local: every reader, however late, gets it),
exactly as its file holds it.  A state goes out on /joint_states first (the
controller starts on it) as measured (:mod:`rpr_plant.sensors`: the next
draw of the noise, each state published once in step order), then the true
state on /plant/true_joint_states when the measurement is noisy, /clock (if
published), the platform's true pose and, every ``markers_every`` steps, the
mechanism's markers, in the frame of the URDF's root link.
"""

from __future__ import annotations

import time
from collections import Counter

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from rpr_interfaces import cdr, topics
from rpr_interfaces.contract import PLANT_STATUS
from rpr_interfaces.qos import ROBOT_DESCRIPTION_QOS, STEP_QOS
from rpr_plant.dynamics import generalised_efforts
from rpr_plant.markers import plant_markers
from rpr_plant.model import platform_pose
from rpr_plant.plant_parameters import PlantMechanism
from rpr_plant.sensors import MeasurementNoise
from rpr_plant.stepping import PlantSettings, State

__all__ = ["PlantOutputs"]


class PlantOutputs:
    """The plant's writers on ``node``; publishes ``mechanism``'s URDF on /robot_description.

    ``publish_clock``: whether /clock is published; ``markers_every``: the
    markers every that many steps (0: none), red below ``markers_eps`` [rad], in the frame
    of the URDF's root link.
    :attr:`sent` counts the messages published so far on each topic.
    """

    def __init__(
        self,
        node: Node,
        settings: PlantSettings,
        mechanism: PlantMechanism,
        publish_clock: bool,
        markers_every: int,
        markers_eps: float,
    ) -> None:
        self._settings, self._logger = settings, node.get_logger()
        self._markers_every, self._markers_eps = markers_every, markers_eps
        self._frame_id = mechanism.description.root
        self._published: Counter[Publisher] = Counter()
        self._sensor = MeasurementNoise(settings.noise_std, settings.noise_seed)
        self.states = node.create_publisher(JointState, topics.TOPIC_JOINT_STATES, STEP_QOS)
        self._true_states = (
            node.create_publisher(JointState, topics.TOPIC_TRUE_JOINT_STATES, STEP_QOS)
            if self._sensor.active
            else None
        )
        self._clock = (
            node.create_publisher(Clock, topics.TOPIC_CLOCK, STEP_QOS) if publish_clock else None
        )
        self._pose = node.create_publisher(PoseStamped, topics.TOPIC_POSE, STEP_QOS)
        self._diagnostics = node.create_publisher(
            DiagnosticArray, topics.TOPIC_DIAGNOSTICS, STEP_QOS
        )
        self._markers = (
            node.create_publisher(MarkerArray, topics.TOPIC_PLATFORM_MARKERS, STEP_QOS)
            if markers_every
            else None
        )
        self._description = node.create_publisher(
            String, topics.TOPIC_ROBOT_DESCRIPTION, ROBOT_DESCRIPTION_QOS
        )
        self._publish(self._description, String(data=mechanism.urdf))

    def state(self, ns: int, state: State) -> None:
        """Publish ``state``, stamped ``ns`` [ns]: /joint_states first, then the rest."""
        effort = generalised_efforts(state.efforts)
        q, qd = self._sensor.measure(state.q, state.qd)
        self._publish(self.states, cdr.joint_state_cdr(ns, q, qd, effort))
        if self._true_states is not None:
            self._publish(self._true_states, cdr.joint_state_cdr(ns, state.q, state.qd, effort))
        if self._clock is not None:
            self._publish(self._clock, cdr.clock_cdr(ns))
        params = self._settings.params
        self._publish(self._pose, cdr.pose_cdr(ns, platform_pose(params, state.q)))
        if self._markers is not None and state.step % self._markers_every == 0:
            markers = plant_markers(params, state.q, self._markers_eps)
            self._publish(self._markers, cdr.marker_array_cdr(ns, markers, self._frame_id))

    def diagnose(self, ns: int, level: bytes, message: str, values: dict) -> None:
        """Publish the plant's diagnostic status stamped ``ns`` [ns]."""
        self._publish(
            self._diagnostics, cdr.diagnostics_cdr(ns, PLANT_STATUS, level, message, values)
        )

    def _publish(self, publisher: Publisher, data: bytes | String) -> None:
        """Publish ``data`` (CDR bytes or a message) and count it (:attr:`sent`)."""
        publisher.publish(data)
        self._published[publisher] += 1

    @property
    def sent(self) -> dict[str, int]:
        """Topic -> the number of messages published on it so far."""
        return {publisher.topic_name: count for publisher, count in self._published.items()}

    def flush(self, timeout: float, verdict_timeout: float) -> bool:
        """Wait until every message is acknowledged, the last diagnostic first; whether all were.

        The final diagnostic (the plant's verdict) waits alone, up to ``verdict_timeout`` [s]:
        after a command timeout it is all that live readers lack, while a dead controller's
        reader of /joint_states never acknowledges and would spend a shared budget whole.
        Then the others wait ``timeout`` [s] in all.  A wait run out is logged.
        """
        verdict = self._diagnostics.wait_for_all_acked(Duration(seconds=verdict_timeout))
        if not verdict:
            self._logger.warning(
                f"the final diagnostic was not acknowledged within {verdict_timeout:g} s"
            )
        end = time.monotonic() + timeout
        acked = True
        writers = (self._clock, self.states, self._true_states, self._pose, self._markers)
        for pub in (*writers, self._description):
            if pub is not None:
                left = max(end - time.monotonic(), 0.0)
                acked = pub.wait_for_all_acked(Duration(seconds=left)) and acked
        if not acked:
            self._logger.warning(f"not every message was acknowledged within {timeout:g} s")
        return verdict and acked
