"""/robot_description and the markers' frame: the plant's mechanism parameter (issue 22, 2-3).

The plant publishes the URDF of its ``mechanism`` (a description directory, default the shipped
2-RPR) once, on a transient-local writer: a subscription made after it was published, the
recorder's included, still gets it, equal to the file byte for byte (checked on a copy with
CRLF line ends and a non-ASCII comment, which a text-mode read would change).  The markers are
in the URDF's root link (a copy of the 2-RPR whose root is renamed), a description other than
the 2-RPR's is refused in one sentence, and the bag rpr-run records holds the URDF, which
:func:`rpr_analysis.bagio.robot_description` reads back.  In-process nodes on an explicit
Context (``ros_context``, on the test's own domain), every wait bounded.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosbags.interfaces import QosDurability, QosReliability
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from support import DT_NS, effort_command_message, spin_until, stamp_to_ns
from visualization_msgs.msg import MarkerArray

from rpr_analysis.bagio import (
    ROBOT_DESCRIPTION_LOG_TIME,
    BagError,
    read_raw_messages,
    robot_description,
)
from rpr_analysis.record import RecorderNode
from rpr_interfaces.cdr import marker_array_cdr
from rpr_interfaces.node_kit import ParameterError
from rpr_interfaces.qos import ROBOT_DESCRIPTION_QOS, STEP_QOS
from rpr_interfaces.topics import (
    ROBOT_DESCRIPTION_TYPE,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_PLATFORM_MARKERS,
    TOPIC_ROBOT_DESCRIPTION,
)
from rpr_mechanism import DescriptionError
from rpr_plant.marker_messages import marker_array
from rpr_plant.markers import plant_markers
from rpr_plant.model import ManipulatorParams, project_onto_loop_closure
from rpr_plant.plant_node import PlantNode
from rpr_plant.plant_parameters import DEFAULT_INITIAL_Q, plant_description

ROOT = Path(__file__).resolve().parents[1]
MECHANISMS = ROOT / "config" / "mechanisms"
SHIPPED_URDF = MECHANISMS / "2rpr" / "robot.urdf"
REFERENCE_BAG = ROOT / "bags" / "reference" / "scenario-5"
PLANT = Path(sys.executable).with_name("rpr-plant")
ROOT_NAME = "ground"
"""The root link of the renamed copy (the shipped 2-RPR's is base_link)."""
STEPS = 4
"""Control steps of the in-process runs (markers at every one)."""


def renamed_copy(directory: Path) -> Path:
    """A copy of the 2-RPR description whose root link is ROOT_NAME, its URDF with CRLF lines."""
    shutil.copytree(MECHANISMS / "2rpr", directory)
    urdf = directory / "robot.urdf"
    text = SHIPPED_URDF.read_bytes().decode("utf-8").replace('"base_link"', f'"{ROOT_NAME}"')
    urdf.write_bytes(text.replace("\n", "\r\n").encode("utf-8"))
    return directory


def plant_overrides(mechanism: str | None) -> list[Parameter]:
    """A plant of STEPS lockstep steps drawing markers at every step, with ``mechanism``."""
    overrides = [
        Parameter("duration", Parameter.Type.DOUBLE, STEPS * 1e-3),
        Parameter("markers_rate", Parameter.Type.DOUBLE, 1000.0),
        Parameter("startup_timeout", Parameter.Type.DOUBLE, 20.0),
    ]
    if mechanism is not None:
        overrides.append(Parameter("mechanism", Parameter.Type.STRING, mechanism))
    return overrides


class Viewer(Node):
    """Answers each state with zero efforts; keeps the markers and /robot_description it gets."""

    def __init__(self, context) -> None:
        super().__init__("viewer", context=context)
        self.markers: list[MarkerArray] = []
        self.descriptions: list[String] = []
        self._commands = self.create_publisher(JointState, TOPIC_EFFORT_COMMANDS, STEP_QOS)
        self.create_subscription(JointState, TOPIC_JOINT_STATES, self._on_state, STEP_QOS)
        self.create_subscription(MarkerArray, TOPIC_PLATFORM_MARKERS, self.markers.append, STEP_QOS)
        self.create_subscription(
            String, TOPIC_ROBOT_DESCRIPTION, self.descriptions.append, ROBOT_DESCRIPTION_QOS
        )

    def _on_state(self, msg: JointState) -> None:
        k = stamp_to_ns(msg.header.stamp) // DT_NS
        self._commands.publish(effort_command_message(k * DT_NS, [0.0, 0.0, 0.0]))


def run_plant(context, mechanism: str | None) -> tuple[PlantNode, Viewer]:
    """Run a plant with ``mechanism`` against a Viewer until it finishes (bounded)."""
    plant = PlantNode(context=context, parameter_overrides=plant_overrides(mechanism))
    viewer = Viewer(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(plant)
    executor.add_node(viewer)
    try:
        assert plant.run(executor) == 0
        assert plant.flush()
        spin_until(executor, lambda: len(viewer.markers) == STEPS + 1 and viewer.descriptions, 10.0)
    finally:
        executor.shutdown()
    return plant, viewer


def test_the_plant_publishes_its_urdf_byte_for_byte_and_draws_in_its_root_frame(
    ros_context, tmp_path, monkeypatch
):
    copy = renamed_copy(tmp_path / "renamed")
    monkeypatch.chdir(tmp_path)  # the parameter is relative to the working directory
    plant, viewer = run_plant(ros_context, "renamed")
    try:
        assert [d.data.encode("utf-8") for d in viewer.descriptions] == [
            (copy / "robot.urdf").read_bytes()
        ]
        assert b"\r\n" in (copy / "robot.urdf").read_bytes()
        frames = {m.header.frame_id for array in viewer.markers for m in array.markers}
        assert frames == {ROOT_NAME}
        assert sum(len(array.markers) for array in viewer.markers) >= 10 * (STEPS + 1)
        assert plant.outputs.sent[TOPIC_ROBOT_DESCRIPTION] == 1
    finally:
        viewer.destroy_node()
        plant.destroy_node()


def test_the_default_is_the_shipped_2rpr_and_its_frame_base_link(ros_context):
    plant, viewer = run_plant(ros_context, None)
    try:
        assert viewer.descriptions[0].data.encode("utf-8") == SHIPPED_URDF.read_bytes()
        assert "Özdemir" in viewer.descriptions[0].data  # UTF-8 beyond ASCII, kept
        frames = {m.header.frame_id for array in viewer.markers for m in array.markers}
        assert frames == {"base_link"}
    finally:
        viewer.destroy_node()
        plant.destroy_node()


@pytest.mark.timeout(60)
def test_a_late_subscriber_and_the_recorder_get_the_urdf(ros_context, tmp_path):
    """Both subscribe after the plant has published (at start-up): transient local hands it over."""
    plant = PlantNode(context=ros_context, parameter_overrides=plant_overrides(None))
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    late = Node("late_viewer", context=ros_context)
    got: list[String] = []
    bag = tmp_path / "bag"
    recorder = None
    try:
        assert plant.outputs.sent == {TOPIC_ROBOT_DESCRIPTION: 1}  # published, nobody listening
        late.create_subscription(String, TOPIC_ROBOT_DESCRIPTION, got.append, ROBOT_DESCRIPTION_QOS)
        recorder = RecorderNode(
            context=ros_context,
            parameter_overrides=[
                Parameter("bag", Parameter.Type.STRING, str(bag)),
                Parameter("topics", Parameter.Type.STRING_ARRAY, [TOPIC_ROBOT_DESCRIPTION]),
            ],
        )
        executor.add_node(late)
        executor.add_node(recorder)
        spin_until(executor, lambda: got and recorder.counts[TOPIC_ROBOT_DESCRIPTION] == 1, 20.0)
        assert recorder.close() == {TOPIC_ROBOT_DESCRIPTION: 1}
        assert len(got) == 1
    finally:
        executor.shutdown()
        for node in (recorder, late, plant):
            if node is not None:
                node.destroy_node()
    assert got[0].data.encode("utf-8") == SHIPPED_URDF.read_bytes()
    assert robot_description(bag).encode("utf-8") == SHIPPED_URDF.read_bytes()
    (message,) = read_raw_messages(bag).messages
    assert (message.msgtype, message.log_time_ns) == (ROBOT_DESCRIPTION_TYPE, 0)
    assert ROBOT_DESCRIPTION_LOG_TIME == 0
    (qos,) = message.offered_qos  # what rpr-replay republishes it with
    assert qos.durability == QosDurability.TRANSIENT_LOCAL
    assert qos.reliability == QosReliability.RELIABLE and qos.depth == 1


def test_the_bag_of_rpr_run_holds_the_urdf(scenario_5_run):
    bag = scenario_5_run[0]
    messages = [m for m in read_raw_messages(bag).messages if m.topic == TOPIC_ROBOT_DESCRIPTION]
    assert len(messages) == 1
    assert robot_description(bag).encode("utf-8") == SHIPPED_URDF.read_bytes()


def test_a_bag_without_it_says_so():
    with pytest.raises(BagError, match=f"has no {TOPIC_ROBOT_DESCRIPTION} message"):
        robot_description(REFERENCE_BAG)


def test_a_mechanism_other_than_the_2rpr_is_refused_in_one_sentence(ros_context):
    with pytest.raises(ParameterError) as refused:
        PlantNode(context=ros_context, parameter_overrides=plant_overrides("fivebar"))
    message = str(refused.value)
    assert message.startswith(f"mechanism='fivebar' ({MECHANISMS / 'fivebar'}) is not a")
    assert "actuated qa1, qa2" in message and "actuated theta1, zeta1, zeta2" in message
    assert "\n" not in message and message.count(". ") == 0


def test_rpr_plant_exits_2_on_another_mechanism_or_an_unknown_one(ros_domain):
    for value, words in (
        ("3rpr", "is not a description of the 2-RPR"),
        ("no-such-mechanism", "is neither a directory relative to the working directory"),
    ):
        done = subprocess.run(
            [str(PLANT), "--ros-args", "-p", f"mechanism:={value}"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2, done.stderr
        assert "Traceback" not in done.stderr
        (line,) = done.stderr.strip().splitlines()
        assert line.startswith(f"rpr-plant: error: mechanism={value!r}") and words in line


def test_plant_description_resolves_like_a_scenario(tmp_path):
    copy = renamed_copy(tmp_path / "renamed")
    here = plant_description("renamed", base=tmp_path)
    assert (here.description.directory, here.description.root) == (copy.resolve(), ROOT_NAME)
    assert here.urdf.encode("utf-8") == (copy / "robot.urdf").read_bytes()
    absolute = plant_description(str(copy), base=ROOT)  # an absolute path stands for itself
    assert absolute.description.directory == copy.resolve()
    shipped = plant_description("2rpr", base=tmp_path)  # not under base: the shipped one
    assert shipped.description.directory == (MECHANISMS / "2rpr").resolve()
    with pytest.raises(DescriptionError, match=r"mechanism='' must be a directory"):
        plant_description("", base=tmp_path)


@pytest.mark.parametrize("frame", [ROOT_NAME, "a", "base_link_of_a_longer_name"])
def test_both_marker_encoders_put_the_frame_they_are_given(frame):
    """The nodes' CDR markers against the rclpy messages, in a frame other than base_link."""
    p = ManipulatorParams()
    q, _ = project_onto_loop_closure(p, np.array(DEFAULT_INITIAL_Q), np.zeros(5))
    descriptions = plant_markers(p, q, 0.01)
    back = deserialize_message(marker_array_cdr(7, descriptions, frame), MarkerArray)
    sent = marker_array(descriptions, 7, frame)
    assert {m.header.frame_id for m in back.markers} == {frame}
    assert [m.header for m in back.markers] == [m.header for m in sent.markers]
