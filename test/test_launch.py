"""launch/rpr.launch.py and the package metadata, checked without ROS' launch (not on PyPI)."""

from __future__ import annotations

import ast
import configparser
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from rpr_analysis.scenarios import load_manipulator, load_scenario, node_parameters

ROOT = Path(__file__).resolve().parents[1]


def console_scripts() -> dict[str, str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    entries = [ast.literal_eval(e) for e in value.elts]
                    return dict(tuple(part.strip() for part in e.split("=")) for e in entries)
    raise AssertionError("no console_scripts in setup.py")


def launch_nodes() -> tuple:
    tree = ast.parse((ROOT / "launch" / "rpr.launch.py").read_text())
    assert any(
        isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
        for n in tree.body
    )
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == "NODES":
            return ast.literal_eval(node.value)
    raise AssertionError("launch file has no NODES table")


def test_launch_file_names_existing_executables_and_parameter_files() -> None:
    scripts = console_scripts()
    nodes = launch_nodes()
    assert {name for name, _ in nodes} == {"plant", "controller", "recorder"}
    for name, executable in nodes:
        module = scripts[executable].split(":")[0]
        assert (ROOT / (module.replace(".", "/") + ".py")).is_file(), executable
        params = yaml.safe_load((ROOT / "config" / f"{name}.yaml").read_text())
        assert list(params) == [name] and list(params[name]) == ["ros__parameters"]


def test_launch_parameter_files_are_scenario_5() -> None:
    expected = node_parameters(load_scenario("5"), load_manipulator())
    for node in ("plant", "controller"):
        params = yaml.safe_load((ROOT / "config" / f"{node}.yaml").read_text())[node][
            "ros__parameters"
        ]
        assert params == expected[node], node


def test_colcon_layout() -> None:
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert cfg["develop"]["script_dir"] == "$base/lib/rpr_singularity_control"
    assert cfg["install"]["install_scripts"] == "$base/lib/rpr_singularity_control"
    assert (ROOT / "resource" / "rpr_singularity_control").is_file()
    setup = (ROOT / "setup.py").read_text()
    for needle in (
        "share/ament_index/resource_index/packages",
        'glob("config/*.yaml")',
        'glob("launch/*.launch.py")',
    ):
        assert needle in setup
    packages = sorted(p.parent.name for p in ROOT.glob("*/__init__.py"))
    assert packages == [
        "rpr_analysis",
        "rpr_control",
        "rpr_interfaces",
        "rpr_mechanism",
        "rpr_plant",
    ]
    for package in packages:  # colcon and pip both install every package
        assert f'"{package}"' in setup, package
    pkg = ET.parse(ROOT / "package.xml").getroot()
    assert pkg.get("format") == "3" and pkg.findtext("name") == "rpr_singularity_control"
    assert pkg.find("export/build_type").text == "ament_python"
    deps = {e.text for e in pkg.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "geometry_msgs", "rosgraph_msgs", "diagnostic_msgs"} <= deps


def test_launch_places_the_nodes_as_rpr_run_does() -> None:
    """The file places the nodes with rpr-run's functions (read from its syntax tree)."""
    source = (ROOT / "launch" / "rpr.launch.py").read_text()
    tree = ast.parse(source)
    (cpus,) = [
        n.value for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "CPUS"
    ]
    assert ast.unparse(cpus) == "node_cpus()"
    (node,) = [
        n for n in ast.walk(tree) if isinstance(n, ast.Call) and ast.unparse(n.func) == "Node"
    ]
    prefix = {k.arg: ast.unparse(k.value) for k in node.keywords}["prefix"]
    assert prefix == "launch_prefix(name, CPUS)"
