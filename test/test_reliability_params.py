"""Reliability, third pass (issue 20, items 3, 6 and 16): ``rpr-run --params``.

Item 3: the bag's custom_data kept the scenario's saturation, limits,
crossings and thesis flag under a --params file that changed them, so
``rpr-report`` computed the figures against settings the run never had.
Item 6: a --params file giving only the controller ``command_interface``
was accepted and the run waited for its whole --timeout.  Item 16: a
--params file giving the recorder a ``bag`` was accepted and the run failed
after its end.  Every check but one runs before any node starts; the
project's modules are imported whole and their new names looked up inside
the tests, so that every test also runs (and fails) against the code from
before the fixes.  Runs that a regression would start are bounded by
``--timeout``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import next_domain_id
from support import line_scenario_file

from rpr_analysis import report, run
from rpr_analysis.bagio import read_bag
from rpr_analysis.scenarios import (
    load_manipulator,
    load_scenario,
    recorded_crossing_times,
    recorded_thesis,
)
from rpr_control.planner import plan_motion
from rpr_interfaces.contract import EVENT_STARTED, Event

BIN = Path(sys.executable).parent
TIMEOUT = "20"
"""rpr-run's --timeout in the refusal tests [s]: a regression that starts the run ends."""


def params_file(tmp_path: Path, sections: dict) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({n: {"ros__parameters": v} for n, v in sections.items()}))
    return path


def refused(tmp_path: Path, sections: dict, capsys: pytest.CaptureFixture[str]) -> str:
    """The one error line of an rpr-run of scenario 1 under ``sections``: exit 2, no node."""
    path = params_file(tmp_path, sections)
    code = run.main(
        ["--scenario", "1", "--quiet", "--timeout", TIMEOUT, "--bag", str(tmp_path / "bag")]
        + ["--params", str(path)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "bag").exists()
    return err.removeprefix(f"rpr-run: error: {path}: ")


def custom_data(tmp_path: Path, scenario: str, sections: dict | None) -> dict[str, str]:
    """The custom_data rpr-run gives the recorder of ``scenario`` under ``sections``."""
    path = None if sections is None else params_file(tmp_path, sections)
    plan = run.prepare(load_scenario(scenario), tmp_path / "bag", False, 0, path, pin=False)
    try:
        text = (plan.workdir / "recorder.yaml").read_text()
    finally:
        shutil.rmtree(plan.workdir)
    items = yaml.safe_load(text)["recorder"]["ros__parameters"]["custom_data"]
    return dict(item.split("=", 1) for item in items)


# Item 3: the bag records the values the nodes run with.


def test_the_bag_records_the_settings_of_the_params_file(tmp_path: Path) -> None:
    """Saturation, limits and crossings of the file, not scenario 5's; no longer the thesis'."""
    sections = {
        "controller": {
            "saturate": True,
            "effort_limits": [200.0, 250.0, 260.0],
            "crossings": {"auto": False, "t": [0.6], "v": [1.6]},
        }
    }
    custom = custom_data(tmp_path, "5", sections)
    assert (custom["saturate"], custom["effort_limits"]) == ("true", "200.0,250.0,260.0")
    # Independent reference: the planner's crossing time for (t, v) = (0.6 s, 1.6 m/s).
    scenario = load_scenario("5")
    model = scenario.controller_model(load_manipulator())
    planned = plan_motion(model, scenario.path, "consistent", 1.0, ((0.6, 1.6),))
    assert recorded_crossing_times(custom) == [c.t for c in planned.crossings]
    assert recorded_crossing_times(custom) != recorded_crossing_times(
        custom_data(tmp_path, "5", None)
    )
    assert not recorded_thesis(custom)


@pytest.mark.parametrize(
    ("sections", "thesis"),
    [
        (None, True),
        ({"controller": {"omega0": 30.0}}, True),  # scenario 1's own value: still its run
        ({"controller": {"path": {"length": 1.4}}}, False),
        ({"plant": {"initial_q": [1.05, 1.196, 1.7023, 0.7729, 5.5501]}}, False),
    ],
    ids=["no-params", "same-value", "path-length", "plant-initial_q"],
)
def test_a_params_file_that_changes_a_value_is_no_thesis_run(
    tmp_path: Path, sections: dict | None, thesis: bool
) -> None:
    """rpr-run's summary and rpr-report print thesis values by the bag's thesis flag."""
    assert recorded_thesis(custom_data(tmp_path, "1", sections)) is thesis


def test_a_controller_that_runs_other_values_than_the_bag_records_stops_the_run() -> None:
    """The controller's started event, read back from the node, must hold the recorded values."""
    expected = {"saturate": False, "effort_limits": [250.0, 300.0, 300.0], "omega0": 30.0}
    same = Event(EVENT_STARTED, "controller", 0.0, {"parameters": dict(expected)})
    run.check_started_values(expected, same)
    # An event carries a non-finite value as null (JSON has no nan): the same value.
    unset = Event(EVENT_STARTED, "controller", 0.0, {"parameters": {"path.theta3_end": None}})
    run.check_started_values({"path.theta3_end": float("nan")}, unset)
    other = Event(EVENT_STARTED, "controller", 0.0, {"parameters": {**expected, "omega0": 35.0}})
    with pytest.raises(run.RunError, match=r"the controller started with omega0=35\.0, not 30\.0"):
        run.check_started_values(expected, other)


def test_a_run_records_the_saturation_of_its_params_file(tmp_path: Path) -> None:
    """Through the nodes (0.2 s): the bag's limits are the file's, and the report draws them."""
    scenarios = line_scenario_file(tmp_path / "line.yaml", "line", 0.2)
    limits = [200.0, 250.0, 260.0]
    path = params_file(tmp_path, {"controller": {"saturate": True, "effort_limits": limits}})
    bag = tmp_path / "bag"
    done = subprocess.run(
        [str(BIN / "rpr-run"), "--scenario", "line", "--scenarios-file", str(scenarios)]
        + ["--params", str(path), "--bag", str(bag), "--domain-id", str(next_domain_id())]
        + ["--no-pinning", "--quiet", "--timeout", "120"],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr
    recorded = read_bag(bag)
    assert recorded.custom_data["saturate"] == "true"
    assert recorded.custom_data["effort_limits"] == "200.0,250.0,260.0"
    drawn = report.effort_limits(recorded)
    assert drawn is not None and (drawn == limits).all()


# Item 6: every parameter both nodes take is checked in one place.

NOT_SHARED = {
    "markers_rate": "each node's markers have a rate of their own",
    "use_sim_time": "rclpy's, on every node",
    "start_type_description_service": "rclpy's, on every node",
}
"""Parameters both nodes declare that need not agree (and manipulator.*: the controller's
model may differ from the plant, as a model error does)."""


def test_the_table_of_shared_parameters_holds_every_one_both_nodes_declare() -> None:
    """Independent reference: the names the plant's and the controller's tables both declare."""
    known = run.known_parameters()
    both = set(known["plant"]) & set(known["controller"])
    shared = {n for n in both if n not in NOT_SHARED and not n.startswith("manipulator.")}
    assert shared == set(run.SHARED_PARAMETERS)


@pytest.mark.parametrize(
    ("sections", "message"),
    [
        (
            {"controller": {"command_interface": "forward_command"}},
            "controller.command_interface is set by rpr-run, not by --params: "
            "use --command-interface",
        ),
        (
            {"/**": {"command_interface": "forward_command"}},
            "/**.command_interface is set by rpr-run, not by --params: use --command-interface",
        ),
        (
            {"plant": {"command_topic": "/my_commands"}},
            "plant.command_topic is set by rpr-run, not by --params: the recorder records the "
            "forward commands on /effort_controller/commands",
        ),
        (
            {"controller": {"dt": 0.002}},
            "sets the plant's dt to 0.001 s but the controller's to 0.002 s; both nodes run on "
            "one timing: set dt under /** (both nodes) or in the scenario file",
        ),
    ],
    ids=["controller-command_interface", "all-command_interface", "plant-command_topic", "dt"],
)
def test_a_shared_parameter_set_apart_is_refused_before_the_run(
    tmp_path: Path, capsys, sections: dict, message: str
) -> None:
    assert refused(tmp_path, sections, capsys) == message


# Item 16: what rpr-run sets is refused in --params, with the option to use.


@pytest.mark.parametrize(
    ("sections", "message"),
    [
        (
            {"recorder": {"bag": "bags/p"}},
            "recorder.bag is set by rpr-run, not by --params: use --bag",
        ),
        ({"/**": {"bag": "bags/p"}}, "/**.bag is set by rpr-run, not by --params: use --bag"),
        (
            {"plant": {"mode": "realtime"}},
            "plant.mode is set by rpr-run, not by --params: use --realtime",
        ),
        (
            {"recorder": {"topics": ["/joint_states"]}},
            "recorder.topics is set by rpr-run, not by --params: rpr-run records every topic "
            "of the system",
        ),
        (
            {"recorder": {"custom_data": ["scenario=5"]}},
            "recorder.custom_data is set by rpr-run, not by --params: rpr-run records the values "
            "the nodes run with",
        ),
        (
            {"plant": {"required_subscribers": 3}},
            "plant.required_subscribers is set by rpr-run, not by --params: rpr-run starts the "
            "plant for its controller and recorder",
        ),
        (
            {"controller": {"actuated_joints": ["zeta2", "zeta1", "theta1"]}},
            "controller.actuated_joints is set by rpr-run, not by --params: the plant reads a "
            "forward command in the order theta1, zeta1, zeta2",
        ),
    ],
    ids=["bag", "all-bag", "mode", "topics", "custom_data", "required_subscribers", "order"],
)
def test_what_rpr_run_sets_is_refused_in_params(
    tmp_path: Path, capsys, sections: dict, message: str
) -> None:
    assert refused(tmp_path, sections, capsys) == message


def test_the_recorder_compression_stays_a_params_setting(tmp_path: Path) -> None:
    """What rpr-run does not set is still taken (the refusal is not of the whole section)."""
    path = params_file(tmp_path, {"recorder": {"compression": "none"}})
    expected = {"plant": {}, "controller": {}}
    run.check_params_file(path, expected)
