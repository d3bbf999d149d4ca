"""config/scenarios.yaml and config/manipulator.yaml: Table 1 and clear errors on bad files."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis.scenarios import (
    THESIS_SCENARIOS,
    ConfigError,
    config_dir,
    load_manipulator,
    load_scenario,
    load_scenarios,
    node_parameters,
    recorded_crossing_times,
    recorded_thesis,
    recording_metadata,
    thesis_scenario,
)
from rpr_control.configuration import crossings_from_parameters, path_from_parameters
from rpr_control.controller_parameters import PARAMETER_SPECS
from rpr_control.mechanism_paths import task_columns
from rpr_control.paths import ArcPath, LinePath, WaypointPath
from rpr_control.planner import AUTO
from rpr_mechanism.mechanism import task_pose
from rpr_plant.model import ManipulatorParams, platform_pose

TABLE_1 = {  # id: (modelling error, controller type, omega0, eps_deg)
    "1": (False, "PD", 30, 0.5),
    "2": (False, "PD", 50, 0.5),
    "3": (False, "PD", 30, 1.0),
    "4": (False, "PD", 50, 1.0),
    "5": (True, "PD", 30, 0.5),
    "6": (True, "PD", 50, 0.5),
    "7": (True, "PD", 30, 1.0),
    "8": (True, "PD", 50, 1.0),
    "9": (True, "PID", 30, 0.5),
    "10": (True, "PID", 50, 0.5),
    "11": (True, "PID", 30, 1.0),
    "12": (True, "PID", 50, 1.0),
}


NEW_PATHS = {"arc-two-crossings": 2, "waypoints-rotating": 1, "arc-no-crossing": 0}
"""The scenarios of issue 14 and how often each path crosses the drive singularity."""

BLENDED = {"5-blend": "5", "8-blend": "8"}
"""The scenarios of issue 15: a Table 1 scenario with the laws blended over 1 deg."""

MECHANISM_SCENARIOS = {
    "fivebar-line": "fivebar",
    "fivebar-arc": "fivebar",
    "fivebar-no-crossing": "fivebar",
    "3rpr-line": "3rpr",
    "3rpr-arc": "3rpr",
    "3rpr-no-crossing": "3rpr",
}
"""The scenarios of issue 21 (item 4): the shipped five-bar's and 3-RPR's, by mechanism
directory (their runs: test_mechanism_scenarios)."""


def test_scenarios_are_table_1_plus_the_inconsistent_runs() -> None:
    scenarios = load_scenarios()
    thesis = list(TABLE_1) + ["inconsistent", "inconsistent-saturated"]
    assert list(scenarios) == thesis + list(NEW_PATHS) + list(BLENDED) + list(MECHANISM_SCENARIOS)
    assert THESIS_SCENARIOS == tuple(thesis)
    for sid, sc in scenarios.items():
        assert (sc.mechanism is None) == (sid not in MECHANISM_SCENARIOS), sid
        if sc.mechanism is not None:
            continue
        assert thesis_scenario(sc, load_manipulator()) == (sid in thesis), sid
        assert isinstance(sc.path, LinePath) == (sid in thesis or sid in BLENDED), sid
    for sid, (error, kind, omega0, eps_deg) in TABLE_1.items():
        sc = scenarios[sid]
        assert sc.controller.blend_width == 0.0  # the thesis' hard switch
        assert sc.mass_scale == (0.95 if error else 1.0)
        assert sc.controller.controller_type == kind and sc.controller.omega0 == omega0
        assert sc.controller.singularity_eps == pytest.approx(math.radians(eps_deg))
        assert (
            sc.trajectory == "consistent" and sc.controller.switching and not sc.controller.saturate
        )
        assert sc.steps == 1000
    for sid in ("inconsistent", "inconsistent-saturated"):
        sc = scenarios[sid]
        assert sc.trajectory == "cubic" and not sc.controller.switching
        assert sc.controller.controller_type == "PD" and sc.controller.omega0 == 30
    assert scenarios["inconsistent-saturated"].controller.saturate
    assert scenarios["inconsistent-saturated"].controller.effort_limits == (250.0, 300.0, 300.0)
    for sid, table_1 in BLENDED.items():  # Table 1's scenario but for the blend
        blended = scenarios[sid]
        assert blended.controller.blend_width == pytest.approx(math.radians(1.0))
        unblended = blended.controller.with_changes(blend_width=0.0)
        assert replace(blended, id=table_1, controller=unblended) == scenarios[table_1]


def test_new_paths_start_on_their_first_pose_and_cross_as_planned() -> None:
    plant = load_manipulator()
    scenarios = load_scenarios()
    assert isinstance(scenarios["arc-two-crossings"].path, ArcPath)
    assert isinstance(scenarios["waypoints-rotating"].path, WaypointPath)
    assert scenarios["arc-no-crossing"].path.theta3_end == pytest.approx(math.radians(330.0))
    assert scenarios["arc-two-crossings"].crossings == AUTO
    assert scenarios["waypoints-rotating"].crossings == ((0.42, 2.4),)
    assert scenarios["arc-no-crossing"].crossings == ()  # t_d / v_d: nothing to time
    for sid, count in NEW_PATHS.items():
        sc = scenarios[sid]
        assert sc.initial_q is None and sc.trajectory == "consistent"
        q, qd = sc.initial_state(plant)
        np.testing.assert_allclose(platform_pose(plant, q), sc.path.pose(0.0), rtol=0, atol=1e-14)
        assert not qd.any()
        plan = sc.plan(sc.controller_model(plant))
        assert len(plan.crossings) == count and plan.consistent


def test_mechanism_scenarios_run_their_mechanism_from_its_first_pose() -> None:
    scenarios = load_scenarios()
    shipped = config_dir() / "mechanisms"
    for sid, directory in MECHANISM_SCENARIOS.items():
        sc = scenarios[sid]
        mechanism = sc.mechanism
        assert mechanism.description.directory == (shipped / directory).resolve(), sid
        ctrl = sc.controller
        assert len(ctrl.effort_limits) == len(mechanism.actuated_names) == len(mechanism.task_names)
        # The five-bar's distance is the distal links' angle (eps_deg: 1.0); the 3-RPR's the
        # unitless measure of A (eps: 0.02).
        eps = math.radians(1.0) if directory == "fivebar" else 0.02
        assert ctrl.singularity_eps == pytest.approx(eps, rel=1e-15), sid
        assert ctrl.switching and not ctrl.saturate and ctrl.blend_width == 0.0, sid
        assert ctrl.controller_type == "PD" and ctrl.omega0 == 30.0 and sc.mass_scale == 1.0
        assert sc.trajectory == "consistent" and sc.crossings == AUTO and sc.initial_q is None
        q, qd = sc.initial_state(mechanism)
        columns = list(task_columns(mechanism))
        np.testing.assert_allclose(
            task_pose(mechanism, q), sc.path.pose(0.0)[columns], rtol=0, atol=1e-12, err_msg=sid
        )
        assert not qd.any()
        plan = sc.plan(sc.controller_model(mechanism))
        assert len(plan.crossings) == (0 if sid.endswith("no-crossing") else 1), sid


def test_a_path_of_another_type_replaces_the_defaults_path(tmp_path: Path) -> None:
    def mutate(d):
        d["scenarios"]["1"]["path"] = {"length": 1.2}  # a line: merged over the defaults'
        d["scenarios"]["2"]["path"] = {"type": "line", "length": 1.2}  # the same type: merged

    scenarios = load_scenarios(_write(tmp_path, mutate))
    for sid in ("1", "2"):
        assert scenarios[sid].path == LinePath(length=1.2)
    # An arc keeps none of the defaults' line keys (x0 would be refused).
    assert scenarios["arc-two-crossings"].path.center == (0.60, 0.69)


def test_node_parameters_carry_the_path_and_the_crossings_to_the_controller() -> None:
    plant = load_manipulator()
    declared = {spec.name for spec in PARAMETER_SPECS}
    # The nodes run the hand-derived 2-RPR only (rpr-run refuses the others until issue 22).
    for sid, sc in load_scenarios().items():
        if sc.mechanism is not None:
            continue
        params = node_parameters(sc, plant)
        controller = params["controller"]
        assert set(controller) <= declared, sid
        assert path_from_parameters(controller) == sc.path, sid
        request = crossings_from_parameters(controller)
        # No crossing at all is written as auto: the same plan on a path without crossings.
        assert request == (sc.crossings if sc.crossings else AUTO), sid
        np.testing.assert_array_equal(params["plant"]["initial_q"], sc.start_q(plant))


def test_recording_metadata_round_trips_through_custom_data() -> None:
    plant = load_manipulator()
    for sid in ("5", "inconsistent", "arc-two-crossings", "arc-no-crossing"):
        sc = load_scenario(sid)
        custom = {"scenario": sid, **recording_metadata(sc, plant)}
        plan = sc.plan(sc.controller_model(plant))
        assert recorded_crossing_times(custom) == [c.t for c in plan.crossings]
        assert recorded_thesis(custom) == (sid in THESIS_SCENARIOS)
    # A bag from before: the crossings unknown, the thesis' by the scenario id.
    assert recorded_crossing_times({"scenario": "5"}) is None and recorded_thesis({"scenario": "5"})
    assert not recorded_thesis({"scenario": "mine"})


def test_a_changed_thesis_scenario_is_not_the_thesis_run(tmp_path: Path) -> None:
    path = _write(tmp_path, lambda d: d["scenarios"]["5"].update(mass_scale=0.9))
    scenarios = load_scenarios(path)
    assert not thesis_scenario(scenarios["5"], load_manipulator())
    assert thesis_scenario(scenarios["6"], load_manipulator())
    assert not thesis_scenario(scenarios["6"], ManipulatorParams(m1=2.5))


def test_manipulator_file_holds_the_thesis_defaults() -> None:
    assert load_manipulator() == ManipulatorParams()
    assert (config_dir() / "manipulator.yaml").is_file()


def _write(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    mutate(data)
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


BAD_FILES = {
    "unknown top key": (lambda d: d["scenarios"]["1"].update(speed=3), "unknown key 'speed'"),
    "unknown nested key": (
        lambda d: d["defaults"]["controller"].update(kp=1),
        "unknown key 'controller.kp'",
    ),
    "wrong type": (
        lambda d: d["scenarios"]["1"]["controller"].update(omega0="fast"),
        "omega0='fast'",
    ),
    "missing value": (lambda d: d["defaults"].pop("dt"), "missing key 'dt'"),
    "zeta <= 0": (
        lambda d: d["defaults"].update(initial_q=[1.0, -0.2, 1.7, 0.77, 5.55]),
        "zeta1=-0.2",
    ),
    "initial_q length": (lambda d: d["defaults"].update(initial_q=[1.0, 1.2]), "initial_q="),
    "eps out of range": (
        lambda d: d["scenarios"]["3"]["controller"].update(eps_deg=120.0),
        "singularity_eps=",
    ),
    "unknown law": (lambda d: d["defaults"].update(trajectory="quintic"), "trajectory='quintic'"),
    "negative dt": (lambda d: d["defaults"].update(dt=-0.001), "dt=-0.001"),
    "limits length": (
        lambda d: d["defaults"]["controller"].update(effort_limits=[1.0, 2.0]),
        "effort_limits=",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_file_gives_one_sentence_naming_file_and_key(
    tmp_path: Path, case: str
) -> None:
    mutate, expected = BAD_FILES[case]
    path = _write(tmp_path, mutate)
    with pytest.raises(ConfigError) as info:
        load_scenarios(path)
    message = str(info.value)
    assert str(path) in message and expected in message and "\n" not in message


def test_malformed_yaml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("defaults: [1, 2\nscenarios: {")
    with pytest.raises(ConfigError, match="is not valid YAML at line"):
        load_scenarios(bad)
    with pytest.raises(ConfigError, match="cannot be read"):
        load_scenarios(tmp_path / "missing.yaml")
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must hold a mapping"):
        load_scenarios(bad)


def test_bad_manipulator_file(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text("a: 1.0\nb: -0.4\n")
    with pytest.raises(ConfigError, match=r"m\.yaml: manipulator parameter b=-0.4 must be > 0"):
        load_manipulator(path)
    path.write_text("a: 1.0\nlength: 2\n")
    with pytest.raises(ConfigError, match="unknown manipulator parameter 'length'"):
        load_manipulator(path)


def test_unknown_scenario_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="unknown scenario '13'; known: 1, 2"):
        load_scenario("13")


def test_initial_state_is_projected_onto_the_loop_closure() -> None:
    plant = load_manipulator()
    q, qd = load_scenario("1").initial_state(plant)
    assert q[0] == 1.0439 and q[1] == 1.1960 and q[4] == 5.5501
    assert abs(q[2] - 1.7023) < 1e-3 and abs(q[3] - 0.7729) < 1e-3
    assert not qd.any()
