"""A mechanism description: ``robot.urdf`` (the open tree) and ``robot.yaml`` (what closes it).

The contract is ``docs/mechanisms.md``.  :func:`load_description` reads a directory, checks
everything that can be checked without deriving the equations, and returns a
:class:`Description`: plain data (names, numbers, the URDF's joints and links as read) with
the content hash that keys the derivation's cache.

The keys of ``robot.yaml``:

``closed_loop``  pairs of frames (URDF links) that coincide on the real mechanism, one per cut
                 joint (LAAS's example-parallel-robots key);
``type``         per loop, ``3d`` (the points coincide: a cut revolute) or ``6d`` (the frames
                 coincide: a cut rigid joint);
``name_mot``     the actuated joints, in the order of the effort vector;
``effector``     the frame whose pose is the task;
``task``         ``[x, y]`` or ``[x, y, yaw]`` (any two of x, y, z and optionally yaw): the
                 effector's position along the root link's axes and its rotation about the
                 plane's normal;
``gravity``      [m/s^2] in the root frame, default ``[0, 0, -9.81]``;
``home``         ``{joint: value}`` [rad or m], near which the start is solved (others 0);
``singularity_angle``  optional ``[[f1, f2], [f3, f4]]``: the angle between the lines f1->f2 and
                 f3->f4, zero at the drive singularity;
``singular_row`` optional: the unactuated joint whose row of Eq. (2.8) the modified equation
                 (2.13) replaces, where two rows are equally dependent (default: see
                 :mod:`rpr_mechanism.chapter2`).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from rpr_mechanism.errors import DescriptionError
from rpr_mechanism.yaml_files import load_yaml

__all__ = [
    "CLOSURE_TYPES",
    "JOINT_TYPES",
    "TASK_COORDINATES",
    "Description",
    "Inertial",
    "Joint",
    "Link",
    "load_description",
    "rotation_rpy",
]

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
"""URDF joint types of a planar open tree."""

CLOSURE_TYPES = ("3d", "6d")
"""Loop types: ``3d`` the two frames' origins coincide, ``6d`` the frames coincide."""

TASK_COORDINATES = ("x", "y", "z", "yaw")
"""Task coordinates: the effector's position along the root's axes, its yaw about the normal."""

YAML_KEYS = (
    "closed_loop",
    "type",
    "name_mot",
    "effector",
    "task",
    "gravity",
    "home",
    "singularity_angle",
    "singular_row",
)
REQUIRED_KEYS = ("closed_loop", "type", "name_mot", "effector", "task")


@dataclass(frozen=True)
class Inertial:
    """A link's inertia as the URDF gives it: mass [kg], centre [m], tensor [kg m^2]."""

    mass: float
    origin_xyz: np.ndarray
    origin_rpy: np.ndarray
    tensor: np.ndarray


@dataclass(frozen=True)
class Link:
    """A URDF link: its name and inertia (``None`` for a massless frame)."""

    name: str
    inertial: Inertial | None


@dataclass(frozen=True)
class Joint:
    """A URDF joint: type, parent and child links, origin in the parent frame, unit axis."""

    name: str
    type: str
    parent: str
    child: str
    origin_xyz: np.ndarray
    origin_rpy: np.ndarray
    axis: np.ndarray


@dataclass(frozen=True)
class Description:
    """A mechanism read from its directory (see the module docstring for the keys).

    ``joints`` are the URDF's joints in file order (fixed ones included); ``links`` by name;
    ``root`` the link that is no joint's child; ``digest`` the SHA-256 of what the derivation
    depends on (the URDF's bytes and the keys of robot.yaml it reads), the cache's key.
    """

    directory: Path
    name: str
    urdf_text: str
    links: dict[str, Link]
    joints: tuple[Joint, ...]
    root: str
    closed_loop: tuple[tuple[str, str], ...]
    closure_types: tuple[str, ...]
    actuated: tuple[str, ...]
    effector: str
    task: tuple[str, ...]
    gravity: np.ndarray
    home: dict[str, float]
    singularity_angle: tuple[tuple[str, str], tuple[str, str]] | None
    singular_row: str | None
    digest: str

    @property
    def moving_joints(self) -> tuple[Joint, ...]:
        """The open tree's joints (revolute, continuous, prismatic), in URDF order."""
        return tuple(j for j in self.joints if j.type != "fixed")


def rotation_rpy(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw rotation R = Rz(yaw) Ry(pitch) Rx(roll), shape (3, 3)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _fail(where: Path, message: str) -> DescriptionError:
    return DescriptionError(f"{where}: {message}")


def _vector(element: ET.Element | None, attribute: str, default: str, where: Path) -> np.ndarray:
    text = default if element is None else element.get(attribute, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise _fail(where, f"{attribute}={text!r} is not three numbers") from None
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise _fail(where, f"{attribute}={text!r} is not three finite numbers")
    return values


def _inertial(element: ET.Element | None, link: str, where: Path) -> Inertial | None:
    if element is None:
        return None
    mass_element = element.find("mass")
    inertia = element.find("inertia")
    if mass_element is None or inertia is None:
        raise _fail(where, f"link {link!r}: an <inertial> needs <mass> and <inertia>")
    try:
        mass = float(mass_element.get("value", "nan"))
        i = {k: float(inertia.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    except ValueError:
        raise _fail(where, f"link {link!r}: mass and inertia must be numbers") from None
    if not (math.isfinite(mass) and mass >= 0.0):
        raise _fail(where, f"link {link!r}: mass {mass} must be a finite number >= 0 kg")
    origin = element.find("origin")
    tensor = np.array(
        [
            [i["ixx"], i["ixy"], i["ixz"]],
            [i["ixy"], i["iyy"], i["iyz"]],
            [i["ixz"], i["iyz"], i["izz"]],
        ]
    )
    if not np.all(np.isfinite(tensor)):
        raise _fail(where, f"link {link!r}: the inertia tensor must be finite")
    return Inertial(
        mass,
        _vector(origin, "xyz", "0 0 0", where),
        _vector(origin, "rpy", "0 0 0", where),
        tensor,
    )


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _fail(
            path, "does not exist (a mechanism directory holds robot.urdf and robot.yaml)"
        ) from None
    except (OSError, UnicodeDecodeError) as error:
        raise _fail(path, f"cannot be read ({error})") from None


def _read_urdf(path: Path) -> tuple[str, str, dict[str, Link], tuple[Joint, ...]]:
    text = _read_text(path)
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as error:
        raise _fail(path, f"is not valid XML ({error})") from None
    if robot.tag != "robot":
        raise _fail(path, f"the root element is <{robot.tag}>, not <robot>")
    links: dict[str, Link] = {}
    for element in robot.findall("link"):
        name = element.get("name")
        if not name:
            raise _fail(path, "a <link> has no name")
        if name in links:
            raise _fail(path, f"link {name!r} is defined twice")
        links[name] = Link(name, _inertial(element.find("inertial"), name, path))
    joints = []
    for element in robot.findall("joint"):
        name, kind = element.get("name"), element.get("type")
        if not name:
            raise _fail(path, "a <joint> has no name")
        if kind not in JOINT_TYPES:
            raise _fail(
                path,
                f"joint {name!r} is of type {kind!r}: a planar mechanism's open tree has "
                f"{', '.join(JOINT_TYPES)} joints only",
            )
        parent, child = element.find("parent"), element.find("child")
        if parent is None or child is None:
            raise _fail(path, f"joint {name!r} needs a <parent> and a <child>")
        parent_name, child_name = parent.get("link", ""), child.get("link", "")
        for link in (parent_name, child_name):
            if link not in links:
                raise _fail(path, f"joint {name!r} names the unknown link {link!r}")
        origin = element.find("origin")
        axis = _vector(element.find("axis"), "xyz", "1 0 0", path)
        norm = float(np.linalg.norm(axis))
        if kind != "fixed" and norm < 1e-12:
            raise _fail(path, f"joint {name!r} has a zero axis")
        joints.append(
            Joint(
                name,
                kind,
                parent_name,
                child_name,
                _vector(origin, "xyz", "0 0 0", path),
                _vector(origin, "rpy", "0 0 0", path),
                axis / norm if norm > 0 else axis,
            )
        )
    names = [j.name for j in joints]
    for name in names:
        if names.count(name) > 1:
            raise _fail(path, f"joint {name!r} is defined twice")
    children = [j.child for j in joints]
    for child in children:
        if children.count(child) > 1:
            raise _fail(path, f"link {child!r} is the child of two joints: URDF describes a tree")
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise _fail(path, f"the tree must have one root link, found {roots}")
    return text, robot.get("name", path.parent.name), links, tuple(joints)


def _did_you_mean(value: str, known: list[str]) -> str:
    close = difflib.get_close_matches(value, known, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _frame(value: object, key: str, links: dict[str, Link], where: Path) -> str:
    if not isinstance(value, str) or value not in links:
        raise _fail(
            where,
            f"{key}: {value!r} is not a frame (a link) of robot.urdf"
            + (_did_you_mean(value, list(links)) if isinstance(value, str) else ""),
        )
    return value


def _joint(value: object, key: str, joints: dict[str, Joint], where: Path) -> str:
    if not isinstance(value, str) or value not in joints:
        raise _fail(
            where,
            f"{key}: {value!r} is not a joint of robot.urdf"
            + (_did_you_mean(value, list(joints)) if isinstance(value, str) else ""),
        )
    if joints[value].type == "fixed":
        raise _fail(where, f"{key}: joint {value!r} is fixed")
    return value


def _pairs(
    value: object, key: str, links: dict[str, Link], where: Path
) -> tuple[tuple[str, str], ...]:
    if not isinstance(value, list) or not all(isinstance(p, list) and len(p) == 2 for p in value):
        raise _fail(where, f"{key} must be a list of [frame, frame] pairs, not {value!r}")
    return tuple((_frame(a, key, links, where), _frame(b, key, links, where)) for a, b in value)


def _number(value: object, key: str, where: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(where, f"{key}={value!r} must be a finite number")
    return float(value)


def _read_yaml(path: Path) -> dict:
    text = _read_text(path)
    try:
        data = load_yaml(text)
    except yaml.YAMLError as error:
        raise _fail(path, f"is not valid YAML ({str(error).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise _fail(
            path, "must be a mapping of keys (closed_loop, type, name_mot, effector, task, ...)"
        )
    for key in data:
        if key not in YAML_KEYS:
            raise _fail(
                path,
                f"unknown key {key!r}{_did_you_mean(str(key), list(YAML_KEYS))}; "
                f"known: {', '.join(YAML_KEYS)}",
            )
    for key in REQUIRED_KEYS:
        if key not in data:
            raise _fail(path, f"the key {key!r} is missing")
    return data


def load_description(directory: str | Path) -> Description:
    """Read and check the mechanism in ``directory`` (``robot.urdf`` + ``robot.yaml``).

    Raises
    ------
    DescriptionError
        Missing files or keys, an unknown frame or joint, a joint type that is not planar,
        wrong types; one sentence naming the file and the value.  The checks that need the
        equations (planarity, closures, A square, home) are those of
        :func:`rpr_mechanism.planar.planar_tree`
        and :class:`rpr_mechanism.mechanism.Mechanism`'s.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise _fail(
            directory,
            "is not a directory (a mechanism is a directory with robot.urdf and robot.yaml)",
        )
    urdf_path, yaml_path = directory / "robot.urdf", directory / "robot.yaml"
    text, name, links, joints = _read_urdf(urdf_path)
    data = _read_yaml(yaml_path)
    by_name = {j.name: j for j in joints}
    closed_loop = _pairs(data["closed_loop"], "closed_loop", links, yaml_path)
    types = data["type"]
    if not isinstance(types, list) or len(types) != len(closed_loop):
        raise _fail(
            yaml_path, f"type must list one of {CLOSURE_TYPES} per closed_loop pair, not {types!r}"
        )
    for kind in types:
        if kind not in CLOSURE_TYPES:
            raise _fail(yaml_path, f"type {kind!r} is not one of {', '.join(CLOSURE_TYPES)}")
    actuated = data["name_mot"]
    if not isinstance(actuated, list) or not actuated:
        raise _fail(yaml_path, f"name_mot must list the actuated joints, not {actuated!r}")
    actuated = tuple(_joint(j, "name_mot", by_name, yaml_path) for j in actuated)
    if len(set(actuated)) != len(actuated):
        raise _fail(yaml_path, f"name_mot names a joint twice: {list(actuated)}")
    effector = _frame(data["effector"], "effector", links, yaml_path)
    task = data["task"]
    if (
        not isinstance(task, list)
        or any(t not in TASK_COORDINATES for t in task)
        or len(set(task)) != len(task)
        or sum(t != "yaw" for t in task) != 2
    ):
        raise _fail(
            yaml_path,
            f"task={task!r} must be two of x, y, z (the effector's position along the root's "
            "axes), optionally with yaw: [x, y] or [x, y, yaw]",
        )
    gravity = data.get("gravity", [0.0, 0.0, -9.81])
    if not isinstance(gravity, list) or len(gravity) != 3:
        raise _fail(yaml_path, f"gravity={gravity!r} must be [gx, gy, gz] in m/s^2")
    gravity = np.array([_number(g, "gravity", yaml_path) for g in gravity])
    home_data = data.get("home", {}) or {}
    if not isinstance(home_data, dict):
        raise _fail(yaml_path, f"home must map joints to values, not {home_data!r}")
    home = {
        _joint(j, "home", by_name, yaml_path): _number(v, f"home.{j}", yaml_path)
        for j, v in home_data.items()
    }
    angle = data.get("singularity_angle")
    if angle is not None:
        lines = _pairs(angle, "singularity_angle", links, yaml_path)
        if len(lines) != 2:
            raise _fail(
                yaml_path,
                f"singularity_angle must be two lines [[f1, f2], [f3, f4]], not {angle!r}",
            )
        angle = (lines[0], lines[1])
    singular_row = data.get("singular_row")
    if singular_row is not None:
        singular_row = _joint(singular_row, "singular_row", by_name, yaml_path)
        if singular_row in actuated:
            raise _fail(
                yaml_path, f"singular_row {singular_row!r} is actuated; it must be a passive joint"
            )
    derived_from = {
        "closed_loop": closed_loop,
        "type": types,
        "effector": effector,
        "task": task,
        "gravity": gravity.tolist(),
        "home": home if "6d" in types else None,  # the turns of a '6d' loop's angle
    }
    digest = hashlib.sha256(
        urdf_path.read_bytes() + json.dumps(derived_from, sort_keys=True).encode()
    ).hexdigest()
    root = next(n for n in links if n not in {j.child for j in joints})
    return Description(
        directory=directory,
        name=name,
        urdf_text=text,
        links=links,
        joints=joints,
        root=root,
        closed_loop=closed_loop,
        closure_types=tuple(types),
        actuated=actuated,
        effector=effector,
        task=tuple(task),
        gravity=gravity,
        home=home,
        singularity_angle=angle,
        singular_row=singular_row,
        digest=digest,
    )
