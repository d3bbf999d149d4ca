"""Tests of the 2-RPR's robot.urdf (config/mechanisms/2rpr) against the model and the thesis.

References: config/manipulator.yaml (thesis Section 4.6) through
ManipulatorParams for masses, inertias and lengths; the model's task
equations and geometry.py's points for the kinematics; the mass-centre
positions of Eqs. (4.34)-(4.38), written out here.  The URDF chain is
evaluated with homogeneous transforms built here from its <origin> and
<axis> elements (URDF's fixed-axis roll-pitch-yaw, R = Rz Ry Rx).  Positions
agree to 1e-12 m: a few products of O(1) values on both sides, and the URDF
holds the parameters' decimal values exactly as the YAML does.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from support import consistent_states

from rpr_analysis.scenarios import config_dir
from rpr_interfaces.contract import JOINT_NAMES
from rpr_plant.geometry import CYLINDER_LENGTH, mechanism_points
from rpr_plant.model import ManipulatorParams, inverse_kinematics, loop_closure, platform_pose

URDF = config_dir() / "mechanisms" / "2rpr" / "robot.urdf"
TOL = 1e-12
THESIS_INITIAL_Q = (1.0439, 1.1960, 1.7023, 0.7729, 5.5501)
"""Section 4.6's initial joint values [rad, m, rad, m, rad], before closing the loop."""

BODIES = {"leg1_cylinder": 1, "leg1_piston": 2, "leg2_cylinder": 3, "leg2_piston": 4, "platform": 5}
"""URDF link -> the thesis' link number i (mass m_i, inertia I_i, offset g_i)."""


@pytest.fixture(scope="module")
def robot() -> ET.Element:
    return ET.parse(URDF).getroot()


@pytest.fixture(scope="module")
def params() -> ManipulatorParams:
    return ManipulatorParams.from_dict(
        yaml.safe_load((config_dir() / "manipulator.yaml").read_text())
    )


def floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def rotation(rpy: np.ndarray) -> np.ndarray:
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def origin_transform(element: ET.Element | None) -> np.ndarray:
    t = np.eye(4)
    if element is not None:
        t[:3, :3] = rotation(floats(element.get("rpy", "0 0 0")))
        t[:3, 3] = floats(element.get("xyz", "0 0 0"))
    return t


def joint_motion(joint: ET.Element, value: float) -> np.ndarray:
    """The joint's own motion: a rotation about its axis (Rodrigues) or a slide along it."""
    t = np.eye(4)
    kind = joint.get("type")
    if kind == "fixed":
        return t
    axis = floats(joint.find("axis").get("xyz"))
    axis = axis / np.linalg.norm(axis)
    if kind == "prismatic":
        t[:3, 3] = value * axis
    else:
        assert kind in ("revolute", "continuous")
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        t[:3, :3] = np.eye(3) + math.sin(value) * k + (1 - math.cos(value)) * k @ k
    return t


def urdf_values(q: np.ndarray) -> dict[str, float]:
    """The URDF joint values of the model's q (the mapping the URDF's comment states)."""
    return {
        "theta1": q[0],
        "zeta1": q[1],
        "theta3_minus_theta1": q[4] - q[0],
        "theta2": q[2],
        "zeta2": q[3],
    }


def link_transforms(robot: ET.Element, values: dict[str, float]) -> dict[str, np.ndarray]:
    """Each link's pose in base_link (4x4), walking the tree from the root."""
    joints = {j.find("child").get("link"): j for j in robot.findall("joint")}
    out = {"base_link": np.eye(4)}

    def pose(link: str) -> np.ndarray:
        if link not in out:
            joint = joints[link]
            out[link] = (
                pose(joint.find("parent").get("link"))
                @ origin_transform(joint.find("origin"))
                @ joint_motion(joint, values.get(joint.get("name"), 0.0))
            )
        return out[link]

    for link in robot.findall("link"):
        pose(link.get("name"))
    return out


def initial_q(p: ManipulatorParams) -> np.ndarray:
    """The thesis' initial pose, loop closed (theta1, zeta1, theta3 kept: thesis-notes 2)."""
    q, _ = inverse_kinematics(p, platform_pose(p, np.array(THESIS_INITIAL_Q)))
    assert np.allclose(q, THESIS_INITIAL_Q, atol=1e-3)
    np.testing.assert_allclose(loop_closure(p, q), 0.0, atol=TOL)
    return q


def test_the_tree_and_its_joints(robot: ET.Element) -> None:
    links = {link.get("name") for link in robot.findall("link")}
    joints = {j.get("name"): j for j in robot.findall("joint")}
    movable = {name for name, j in joints.items() if j.get("type") != "fixed"}
    assert movable == set(urdf_values(np.zeros(5)))
    # The model's joint names, except the absolute theta3, are the URDF's.
    assert set(JOINT_NAMES) - movable == {"theta3"}
    children = [j.find("child").get("link") for j in joints.values()]
    assert len(children) == len(set(children)) == len(links) - 1, "a tree: one parent per link"
    assert links - set(children) == {"base_link"}
    for name in ("zeta1", "zeta2"):
        limit = joints[name].find("limit")
        assert (float(limit.get("lower")), float(limit.get("upper"))) == (
            CYLINDER_LENGTH,
            2.0 * CYLINDER_LENGTH,
        )
    efforts = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())["defaults"]
    limits = efforts["controller"]["effort_limits"]
    for name, limit in zip(("theta1", "zeta1", "zeta2"), limits):
        assert float(joints[name].find("limit").get("effort")) == limit
    closure = yaml.safe_load((URDF.parent / "robot.yaml").read_text())["closed_loop"]
    assert closure == [["leg2_piston", "platform_D"]]


def test_masses_and_inertias_are_the_thesis(robot: ET.Element, params: ManipulatorParams) -> None:
    links = {link.get("name"): link for link in robot.findall("link")}
    for name, i in BODIES.items():
        inertial = links[name].find("inertial")
        assert float(inertial.find("mass").get("value")) == getattr(params, f"m{i}")
        inertia = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        assert inertia["izz"] == getattr(params, f"I{i}")
        assert inertia["ixy"] == inertia["ixz"] == inertia["iyz"] == 0.0
        assert inertia["ixx"] == inertia["iyy"] >= 0.0
        assert inertia["ixx"] + inertia["iyy"] == pytest.approx(inertia["izz"], abs=1e-15)
    assert {n for n, link in links.items() if link.find("inertial") is not None} == set(BODIES)


def mass_centres(p: ManipulatorParams, q: np.ndarray) -> dict[str, np.ndarray]:
    """Eqs. (4.34)-(4.38): G1..G5 in the base frame (leg 2's from C = (a, 0))."""
    t1, z1, t2, z2, t3 = q
    u1, u2 = np.array([math.cos(t1), math.sin(t1)]), np.array([math.cos(t2), math.sin(t2)])
    c = np.array([p.a, 0.0])
    g5 = np.array([math.cos(t3 + p.beta), math.sin(t3 + p.beta)])
    return {
        "leg1_cylinder": p.g1 * u1,
        "leg1_piston": (z1 - p.g2) * u1,
        "leg2_cylinder": c + p.g3 * u2,
        "leg2_piston": c + (z2 - p.g4) * u2,
        "platform": z1 * u1 + p.g5 * g5,
    }


def states(p: ManipulatorParams) -> list[np.ndarray]:
    return [initial_q(p)] + [q for q, _ in consistent_states(p, 10, seed=21)]


def test_kinematics_equal_the_model_and_the_geometry(
    robot: ET.Element, params: ManipulatorParams
) -> None:
    p = params
    links = {link.get("name"): link for link in robot.findall("link")}
    for q in states(p):
        frames = link_transforms(robot, urdf_values(q))
        m = mechanism_points(p, q)

        def at(link: str, local=(0.0, 0.0, 0.0)) -> np.ndarray:
            point = frames[link] @ np.array([*local, 1.0])
            assert abs(point[2]) < TOL, "everything lies in the plane z = 0"
            return point[:2]

        for link, point in (
            ("leg1_cylinder", m.A),
            ("leg1_piston", m.B),
            ("platform", m.B),
            ("platform_P", m.P),
            ("leg2_cylinder", m.C),
            ("leg2_piston", m.D),
        ):
            np.testing.assert_allclose(at(link), point, atol=TOL, err_msg=link)
        np.testing.assert_allclose(at("platform_P"), platform_pose(p, q)[:2], atol=TOL)
        # The platform's x axis is at theta3, and D lies at x = b on it: the closed loop.
        x_axis = frames["platform"][:2, 0]
        np.testing.assert_allclose(x_axis, [math.cos(q[4]), math.sin(q[4])], atol=TOL)
        np.testing.assert_allclose(at("platform", (p.b, 0.0, 0.0)), m.D, atol=TOL)
        for link, centre in mass_centres(p, q).items():
            local = floats(links[link].find("inertial/origin").get("xyz"))
            np.testing.assert_allclose(at(link, local), centre, atol=TOL, err_msg=link)
        # The leg visuals are geometry.py's barrels and rods: centred on them, along them.
        for link, segment in (
            ("leg1_cylinder", m.cylinder1),
            ("leg1_piston", m.piston1),
            ("leg2_cylinder", m.cylinder2),
            ("leg2_piston", m.piston2),
        ):
            visual = links[link].find("visual")
            placed = frames[link] @ origin_transform(visual.find("origin"))
            np.testing.assert_allclose(placed[:2, 3], segment.mean(axis=0), atol=TOL)
            along = (segment[1] - segment[0]) / CYLINDER_LENGTH
            np.testing.assert_allclose(placed[:2, 2], along, atol=TOL, err_msg=link)
            length = float(visual.find("geometry/cylinder").get("length"))
            assert length == CYLINDER_LENGTH
        box = links["platform"].find("visual")
        placed = frames["platform"] @ origin_transform(box.find("origin"))
        np.testing.assert_allclose(placed[:2, 3], 0.5 * (m.B + m.D), atol=TOL)
        assert floats(box.find("geometry/box").get("size"))[0] == p.b
