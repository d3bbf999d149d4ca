"""Tests of rpr_plant.markers and rpr_plant.marker_messages.

References: the model's kinematics (rpr_plant.model) with the points written
out here from q (A, C, B = zeta1 e^{j theta1}, D = C + zeta2 e^{j theta2}, P
from the task equations), quaternion rotation written out independently, the
PoseStamped the plant publishes (rpr_interfaces.cdr.pose_cdr), and two CDR
codecs (rclpy's typesupport, rosbags') for the messages, and the poses and
joint states recorded beside the markers in the reference bag.  Positions agree to
1e-12 m (a few operations on O(1) values on both sides); P and its
orientation are compared exactly, as promised.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from support import PARAM_SETS, assert_markers_match_poses, consistent_states, recorded_messages
from visualization_msgs.msg import Marker, MarkerArray

from rpr_interfaces.cdr import header_stamp, marker_array_cdr, pose_cdr
from rpr_interfaces.topics import (
    FRAME_ID,
    TOPIC_CLOCK,
    TOPIC_DIAGNOSTICS,
)
from rpr_plant.geometry import CYLINDER_LENGTH, singularity_locus
from rpr_plant.marker_messages import marker_array
from rpr_plant.markers import (
    ACTIONS,
    CONTROLLER_NAMESPACES,
    MARKER_TYPES,
    PLANT_NAMESPACES,
    SINGULAR_COLOUR,
    MarkerDescription,
    desired_path_markers,
    desired_pose_markers,
    marker_interval,
    plant_markers,
)
from rpr_plant.model import (
    ManipulatorParams,
    inverse_kinematics,
    platform_pose,
    singularity_distance,
)

TOL = 1e-12
EPS = math.radians(0.5)


def by_key(markers: list[MarkerDescription]) -> dict[tuple[str, int], MarkerDescription]:
    keys = [(m.namespace, m.id) for m in markers]
    assert len(set(keys)) == len(keys), "a namespace and id must name one marker"
    return dict(zip(keys, markers))


def rotate(quaternion: tuple, v: np.ndarray) -> np.ndarray:
    """The vector v rotated by a unit quaternion (x, y, z, w): v + 2w (u x v) + 2 u x (u x v)."""
    u, w = np.array(quaternion[:3]), quaternion[3]
    return v + 2.0 * w * np.cross(u, v) + 2.0 * np.cross(u, np.cross(u, v))


def states(p: ManipulatorParams, n: int, seed: int) -> list[np.ndarray]:
    return [q for q, _ in consistent_states(p, n, seed)]


@pytest.mark.parametrize("p", PARAM_SETS)
def test_plant_markers_follow_the_model_kinematics(p: ManipulatorParams) -> None:
    for q in states(p, 30, seed=11):
        markers = plant_markers(p, q, EPS)
        m = by_key(markers)
        assert {d.namespace for d in markers} == set(PLANT_NAMESPACES)
        assert all(d.type in MARKER_TYPES and d.action in ACTIONS for d in markers)
        leg1 = np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
        leg2 = np.array([math.cos(q[2]), math.sin(q[2]), 0.0])
        a, c = np.zeros(3), np.array([p.a, 0.0, 0.0])
        b, d = q[1] * leg1, c + q[3] * leg2
        x = platform_pose(p, q)
        half = 0.5 * CYLINDER_LENGTH
        for marker_id, centre, axis in (
            (0, a + half * leg1, leg1),
            (1, b - half * leg1, leg1),
            (2, c + half * leg2, leg2),
            (3, d - half * leg2, leg2),
        ):
            cylinder = m["legs", marker_id]
            assert cylinder.type == "CYLINDER"
            np.testing.assert_allclose(cylinder.position, centre, atol=TOL)
            np.testing.assert_allclose(
                rotate(cylinder.orientation, np.array([0.0, 0.0, 1.0])), axis, atol=TOL
            )
            np.testing.assert_allclose(cylinder.scale[2], CYLINDER_LENGTH, atol=TOL)
        for marker_id, point in enumerate((a, c, b, d)):
            np.testing.assert_allclose(m["joints", marker_id].position, point, atol=TOL)
        polygon = np.array([b, d, [x[0], x[1], 0.0], b])
        np.testing.assert_allclose(m["platform", 0].points, polygon, atol=TOL)
        assert m["platform", 0].type == "LINE_STRIP"
        assert m["P", 0].position == (x[0], x[1], 0.0)
        # The locus segment's ends are drive-singular poses at this theta3.
        ends = np.array(m["singularity", 2].points)[:, 0:2]
        q_ends, _ = inverse_kinematics(p, np.column_stack((ends, [x[2], x[2]])))
        np.testing.assert_allclose(singularity_distance(q_ends), 0.0, atol=1e-9)


def test_p_marker_is_the_published_platform_pose() -> None:
    p = ManipulatorParams()
    for q in states(p, 20, seed=12):
        pose = deserialize_message(pose_cdr(7, platform_pose(p, q)), PoseStamped).pose
        sphere = by_key(plant_markers(p, q, EPS))["P", 0]
        assert sphere.type == "SPHERE"
        assert sphere.position == (pose.position.x, pose.position.y, pose.position.z)
        orientation = pose.orientation
        assert sphere.orientation == (orientation.x, orientation.y, orientation.z, orientation.w)


def singular_states(p: ManipulatorParams) -> list[np.ndarray]:
    """States at distances -2 eps..2 eps of the drive singularity, exactly 0 at index 20.

    A singular pose on the locus, then theta2 turned by the offset: the loop is
    left open by it, which the markers do not mind (they draw q as it is).
    """
    theta3 = math.radians(320.0)
    point, direction = singularity_locus(p, theta3)
    q, _ = inverse_kinematics(p, np.array([*(point + 0.9 * direction), theta3]))
    return [
        q + np.array([0.0, 0.0, offset, 0.0, 0.0])
        for offset in np.linspace(-2.0 * EPS, 2.0 * EPS, 41)
    ]


def test_platform_is_red_exactly_while_below_eps() -> None:
    p = ManipulatorParams()
    seen = set()
    for q in singular_states(p) + states(p, 20, seed=13):
        distance = float(singularity_distance(q))
        for eps in (EPS, distance):
            m = by_key(plant_markers(p, q, eps))
            singular = distance < eps
            seen.add(singular)
            red = m["singularity", 0]
            assert red.action == ("ADD" if singular else "DELETE")
            assert red.colour == SINGULAR_COLOUR
            assert red.points == m["platform", 0].points
            assert m["platform", 0].colour != SINGULAR_COLOUR
            assert (m["singularity", 1].colour == SINGULAR_COLOUR) == singular
            assert m["singularity", 1].text == f"{math.degrees(distance):.2f} deg"
    assert seen == {True, False}


@pytest.mark.parametrize("p", PARAM_SETS)
def test_controller_markers(p: ManipulatorParams) -> None:
    poses = np.array([[0.8, 0.916, 5.58], [0.5, 0.8, 5.58], [0.2, 0.7, 5.6]])
    (path,) = desired_path_markers(poses)
    assert (path.namespace, path.id, path.type) == ("desired_path", 0, "LINE_STRIP")
    np.testing.assert_array_equal(np.array(path.points), np.column_stack((poses[:, :2], [0] * 3)))
    for q in states(p, 10, seed=14):
        x_d = platform_pose(p, q)
        m = by_key(desired_pose_markers(p, x_d))
        assert {ns for ns, _ in m} <= set(CONTROLLER_NAMESPACES)
        assert m["desired_pose", 1].position == (x_d[0], x_d[1], 0.0)
        # At the pose of a state, the desired platform is that state's platform.
        np.testing.assert_allclose(
            m["desired_pose", 0].points,
            by_key(plant_markers(p, q, EPS))["platform", 0].points,
            atol=TOL,
        )


def test_marker_array_frames_stamps_and_fields() -> None:
    p = ManipulatorParams()
    q = states(p, 1, seed=15)[0]
    descriptions = plant_markers(p, q, EPS) + desired_path_markers(np.zeros((2, 3)))
    stamp_ns = 3 * 1_000_000_000 + 250_000_000
    array = marker_array(descriptions, np.int64(stamp_ns))
    assert len(array.markers) == len(descriptions)
    for marker, d in zip(array.markers, descriptions):
        assert marker.header.frame_id == FRAME_ID
        assert (marker.header.stamp.sec, marker.header.stamp.nanosec) == (3, 250_000_000)
        assert (marker.ns, marker.id) == (d.namespace, d.id)
        assert marker.type == getattr(Marker, d.type)
        assert marker.action == getattr(Marker, d.action)
        assert (marker.pose.position.x, marker.pose.orientation.w) == (
            d.position[0],
            d.orientation[3],
        )
        assert (marker.scale.z, marker.color.r, marker.text) == (d.scale[2], d.colour[0], d.text)
        assert [(v.x, v.y, v.z) for v in marker.points] == list(d.points)
    with pytest.raises(ValueError, match="-1 ns must be >= 0"):
        marker_array(descriptions, -1)


def test_marker_array_round_trips_through_both_cdr_codecs() -> None:
    p = ManipulatorParams()
    q = singular_states(p)[20]
    array = marker_array(plant_markers(p, q, EPS), 42)
    data = serialize_message(array)
    back = deserialize_message(data, MarkerArray)
    assert len(back.markers) == len(array.markers)
    for marker, sent in zip(back.markers, array.markers):
        # ColorRGBA is float32 on the wire; every other field comes back as it was.
        colour = [np.float32(getattr(sent.color, c)) for c in "rgba"]
        assert [getattr(marker.color, c) for c in "rgba"] == colour
        marker.color = sent.color
        assert marker == sent
    # What the recorder stores (rclpy's bytes) must decode with the bag tools' codec too.
    decoded = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(
        data, "visualization_msgs/msg/MarkerArray"
    )
    assert [(m.ns, m.id, m.text) for m in decoded.markers] == [
        (m.ns, m.id, m.text) for m in array.markers
    ]
    assert {m.header.frame_id for m in decoded.markers} == {FRAME_ID}
    np.testing.assert_array_equal(
        [m.pose.position.x for m in decoded.markers], [m.pose.position.x for m in array.markers]
    )


@pytest.mark.parametrize("text", ["", "a", "ab", "abc", "abcd", "0.25 deg", "\u00e9\u00e9"])
def test_marker_array_cdr_equals_rclpy_messages(text: str) -> None:
    """The nodes' CDR encoder against rclpy's and rosbags' codecs, at every string alignment."""
    p = ManipulatorParams()
    q = singular_states(p)[20]
    descriptions = (
        plant_markers(p, q, EPS)
        + plant_markers(p, q, 0.0)
        + desired_path_markers(np.array([[0.8, 0.9, 5.5], [0.2, 0.7, 5.6]]))
        + desired_pose_markers(p, platform_pose(p, q))
        + [replace(d, namespace="n" * len(text), text=text) for d in desired_pose_markers(p, q[:3])]
    )
    stamp_ns = 2_000_000_017
    data = marker_array_cdr(stamp_ns, descriptions)
    back = deserialize_message(data, MarkerArray)
    sent = marker_array(descriptions, stamp_ns)
    assert len(back.markers) == len(sent.markers)
    for marker, want in zip(back.markers, sent.markers):
        assert [getattr(marker.color, c) for c in "rgba"] == [
            np.float32(getattr(want.color, c)) for c in "rgba"
        ]
        marker.color = want.color
        assert marker == want
    decoded = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(  # exact size
        data, "visualization_msgs/msg/MarkerArray"
    )
    assert [(m.ns, m.id, m.text) for m in decoded.markers] == [
        (d.namespace, d.id, d.text) for d in descriptions
    ]
    assert header_stamp(data, "visualization_msgs/msg/MarkerArray") == stamp_ns


REFERENCE = Path(__file__).resolve().parents[1] / "bags" / "reference" / "scenario-5"


@pytest.fixture(scope="module")
def reference_messages() -> dict[str, list[tuple[int, object]]]:
    """The messages of the reference bag (scenario 5, rpr-run)."""
    return recorded_messages(REFERENCE)


def test_recorded_markers_match_the_recorded_poses(reference_messages) -> None:
    assert_markers_match_poses(reference_messages)


def test_every_recorded_frame_is_base_link(reference_messages) -> None:
    frames = set()
    for topic, messages in reference_messages.items():
        for _, msg in messages:
            if hasattr(msg, "markers"):
                frames |= {marker.header.frame_id for marker in msg.markers}
            elif topic not in (TOPIC_CLOCK, TOPIC_DIAGNOSTICS):
                frames.add(msg.header.frame_id)
    assert frames == {FRAME_ID} == {"base_link"}


def test_marker_interval_rounds_to_whole_steps() -> None:
    assert marker_interval(50.0, 0.001) == 20
    assert marker_interval(30.0, 0.001) == 33  # 33.3 steps: every 33 ms
    assert marker_interval(2000.0, 0.001) == 1  # faster than the steps: every step
    assert marker_interval(0.0, 0.001) == 0  # off
