"""Issue 13, item 8: ``rpr-run`` takes both nodes' timing from one source; no unknown keys.

A ``--params`` file that changed the plant's ``dt`` or ``duration`` alone
ran the controller on another timing, and the summary and the progress line
kept the scenario's (a 10 ms step shown as "(1 steps, 1 ms)", "simulated t
= 20.000 / 1.000 s"); a typo such as ``omgea0`` was ignored.  Now the
timing is derived once (:func:`rpr_analysis.run.run_timing`, checked by
:func:`rpr_analysis.scenarios.with_timing`), a file that sets the two nodes
apart is refused, and every key must be one its node declares (checked
against the names the real nodes declare).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import next_domain_id
from rclpy.parameter import Parameter

from rpr_analysis import run
from rpr_analysis.record import RecorderNode
from rpr_analysis.scenarios import load_manipulator, load_scenario, node_parameters, with_timing
from rpr_control.controller_node import ControllerNode
from rpr_plant.plant_node import PlantNode

BIN = Path(sys.executable).parent


def params_file(tmp_path: Path, sections: dict) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({n: {"ros__parameters": v} for n, v in sections.items()}))
    return path


def refused(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The one error line of an rpr-run that stops with exit code 2 before starting anything."""
    code = run.main(["--scenario", "1", "--quiet", *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    ("sections", "key", "plant", "controller"),
    [
        ({"plant": {"duration": 60.0}}, "duration", 60.0, 1.0),
        ({"plant": {"dt": 0.01}}, "dt", 0.01, 0.001),
        ({"controller": {"duration": 20.0}}, "duration", 1.0, 20.0),
        ({"/**": {"dt": 0.002}, "plant": {"dt": 0.01}}, "dt", 0.01, 0.002),
    ],
    ids=["plant-duration", "plant-dt", "controller-duration", "plant-over-all"],
)
def test_a_params_file_that_sets_the_nodes_apart_is_refused(
    tmp_path: Path, capsys, sections, key: str, plant: float, controller: float
) -> None:
    path = params_file(tmp_path, sections)
    assert refused(["--params", str(path)], capsys) == (
        f"rpr-run: error: {path}: sets the plant's {key} to {plant!r} s but the controller's to "
        f"{controller!r} s; both nodes run on one timing: set {key} under /** (both nodes) or "
        "in the scenario file"
    )


def test_timing_for_both_nodes_is_checked_like_a_scenario_files(tmp_path: Path, capsys) -> None:
    """/** duration 60 s: the time law refused as in a scenario file; dt 0.3 s: the range."""
    err = refused(["--params", str(params_file(tmp_path, {"/**": {"duration": 60.0}}))], capsys)
    assert "(scenario 1): duration: the time law is not monotone" in err
    assert "with duration=60.0 s; durations from about " in err
    err = refused(["--params", str(params_file(tmp_path, {"/**": {"dt": 0.3}}))], capsys)
    assert "dt=0.3 is outside the accepted range [1e-05, 0.1] s" in err


@pytest.mark.parametrize(
    ("sections", "message"),
    [
        (
            {"controller": {"omega0": 1e5}},
            "controller: parameter omega0=100000.0 is outside the accepted range (0, 10000]: ",
        ),
        (
            {"controller": {"model.mass_scale": 1e6}},
            "controller: mass_scale=1000000.0 is outside the accepted range (0, 10)",
        ),
        (
            {"plant": {"timeout_policy": "hold"}},
            "plant: parameter timeout_policy='hold' is not one of zero_effort, hold_last: ",
        ),
        (
            {"plant": {"initial_q": [0.0, -1.0, 0.0, 1.0, 0.0]}},
            "plant: parameter initial_q=[0.0, -1.0, 0.0, 1.0, 0.0] must be 5 finite values ",
        ),
    ],
    ids=["omega0", "mass_scale", "timeout_policy", "initial_q"],
)
def test_values_the_nodes_would_refuse_are_refused_before_they_start(
    tmp_path: Path, capsys, sections, message: str
) -> None:
    """The nodes' own checks (ParameterSpec, plant_settings, controller_from_parameters)."""
    path = params_file(tmp_path, sections)
    assert refused(["--params", str(path)], capsys).startswith(f"rpr-run: error: {path}: {message}")


@pytest.mark.parametrize(
    ("node", "key", "hint"),
    [
        ("controller", "omgea0", " (did you mean omega0?)"),
        ("plant", "comand_timeout", " (did you mean command_timeout?)"),
        ("recorder", "compresion", " (did you mean compression?)"),
        ("/**", "zzz", ""),
    ],
)
def test_unknown_keys_are_refused_with_the_known_ones(
    tmp_path: Path, capsys, node: str, key: str, hint: str
) -> None:
    path = params_file(tmp_path, {node: {key: 1.0}})
    known = run.known_parameters()
    names = sorted(set().union(*known.values())) if node == "/**" else sorted(known[node])
    assert refused(["--params", str(path)], capsys) == (
        f"rpr-run: error: {path}: unknown parameter {node}.{key}{hint}; known: {', '.join(names)}"
    )


def test_nested_keys_are_dotted_names(tmp_path: Path, capsys) -> None:
    """``manipulator: {a: ...}`` is ``manipulator.a`` (as ROS reads it); a nested typo is not."""
    good = params_file(tmp_path, {"plant": {"manipulator": {"a": 0.9}, "command_timeout": 5.0}})
    run.check_params_file(good, node_parameters(load_scenario("1"), load_manipulator()))
    bad = params_file(tmp_path, {"plant": {"manipulator": {"aa": 0.9}}})
    assert "unknown parameter plant.manipulator.aa (did you mean manipulator.a?)" in refused(
        ["--params", str(bad)], capsys
    )


def test_the_known_names_are_those_the_nodes_declare(ros_context, tmp_path: Path) -> None:
    """Independent reference: the parameters the real nodes declare once constructed."""
    bag = Parameter("bag", value=str(tmp_path / "bag"))
    nodes = {
        "plant": PlantNode(context=ros_context),
        "controller": ControllerNode(context=ros_context),
        "recorder": RecorderNode(context=ros_context, parameter_overrides=[bag]),
    }
    try:
        declared = {name: sorted(node._parameters) for name, node in nodes.items()}
    finally:
        for node in nodes.values():
            node.destroy_node()
    assert declared == {name: sorted(names) for name, names in run.known_parameters().items()}


def test_both_nodes_get_the_timing_of_the_params_file(tmp_path: Path) -> None:
    """/** dt and duration: both nodes' files, the bag's custom_data and the scenario agree."""
    path = params_file(tmp_path, {"/**": {"dt": 0.002, "duration": 1.2}})
    scenario = load_scenario("1")
    assert run.run_timing(scenario, path) == (1.2, 0.002)
    timed = with_timing(scenario, 1.2, 0.002, load_manipulator(), str(path))
    assert (timed.duration, timed.dt, timed.steps) == (1.2, 0.002, 600)
    plan = run.prepare(timed, tmp_path / "bag", False, 0, path, pin=False)
    try:
        files = {
            node: yaml.safe_load((plan.workdir / f"{node}.yaml").read_text())[node]
            for node in run.NODES
        }
    finally:
        shutil.rmtree(plan.workdir)
    for node in ("plant", "controller"):
        values = files[node]["ros__parameters"]
        assert (values["duration"], values["dt"]) == (1.2, 0.002)
    custom = files["recorder"]["ros__parameters"]["custom_data"]
    assert "duration=1.2" in custom and "dt=0.002" in custom


def test_a_run_with_another_timing_is_summarised_with_it(tmp_path: Path) -> None:
    """Through the nodes: 600 steps of 2 ms, the progress line out of 1.2 s, no thesis values."""
    path = params_file(tmp_path, {"/**": {"dt": 0.002, "duration": 1.2}})
    done = subprocess.run(
        [
            str(BIN / "rpr-run"),
            "--scenario",
            "1",
            "--params",
            str(path),
            "--bag",
            str(tmp_path / "bag"),
            "--domain-id",
            str(next_domain_id()),
            "--no-pinning",
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, done.stderr
    assert "simulated t =   1.200 / 1.200 s" in done.stderr
    assert "run: 601 control steps, 1.2 s simulated" in done.stdout
    assert "plant: steps 600," in done.stdout
    neighbourhood = next(line for line in done.stdout.splitlines() if "neighbourhood:" in line)
    steps, width = neighbourhood.split("(")[1].split(")")[0].split(", ")
    assert int(width.split()[0]) == 2 * int(steps.split()[0])  # 2 ms a step
    assert "thesis" not in done.stdout
