"""config/scenarios.yaml and config/manipulator.yaml: Table 1 and clear errors on bad files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from rpr_analysis.scenarios import (
    ConfigError,
    config_dir,
    load_manipulator,
    load_scenario,
    load_scenarios,
)
from rpr_plant.model import ManipulatorParams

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


def test_scenarios_are_table_1_plus_the_inconsistent_runs() -> None:
    scenarios = load_scenarios()
    assert list(scenarios) == list(TABLE_1) + ["inconsistent", "inconsistent-saturated"]
    for sid, (error, kind, omega0, eps_deg) in TABLE_1.items():
        sc = scenarios[sid]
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
