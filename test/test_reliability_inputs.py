"""Reliability, third pass (issue 20): the input files and their checks.

Items 15, 17 and part of 20: numbers read as YAML 1.2 and ROS 2 read them,
keys and scenario ids given twice refused, scenario ids that cannot become
file names, one broken scenario no longer blocking the others of its file,
and range texts that state the accepted range.  Every test runs in this
process (one builds a controller node, exchanging no message) in well under
two seconds.  The names the fixes added are looked up inside the tests, so
that every test also runs (and fails) against the code from before them.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from rpr_analysis import plan, plots, run, scenarios, sim, sweep
from rpr_analysis.scenarios import (
    ConfigError,
    config_dir,
    load_scenario,
    node_parameters,
    read_yaml,
)
from rpr_control.controller_parameters import PARAMETER_SPECS as CONTROLLER_SPECS
from rpr_control.law import ControllerSettings
from rpr_plant.model import ManipulatorParams

PLANT = ManipulatorParams()

ARC_NO_CROSSING = (
    "{type: arc, center: [0.80, 0.616], radius: 3e-1, start_deg: 90.0, sweep_deg: -180.0, "
    "theta3_deg: 320.0, theta3_end_deg: 330.0}"
)
"""The shipped ``arc-no-crossing`` path (never crosses, plans quickly), its radius written 3e-1."""


ARC = "    initial_q: null\n    path: " + ARC_NO_CROSSING.replace("3e-1", "0.3")
"""A scenario's lines: the shipped ``arc-no-crossing`` (1 s, ready to run by rpr-plan)."""


def scenario_file(path: Path, entries: str) -> Path:
    """Write a scenario file: the shipped defaults and ``entries``, its ``scenarios``' YAML text.

    ``entries`` is the text of the mapping's lines, each indented by two spaces, written
    as is so that a test controls how each number is spelt.
    """
    defaults = read_yaml(config_dir() / "scenarios.yaml")["defaults"]
    path.write_text(yaml.safe_dump({"defaults": defaults}) + "scenarios:\n" + entries)
    return path


def one_error_line(err: str, prog: str) -> str:
    """The single stderr line of a refused command (and that there is only one, no traceback)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), err
    return lines[0]


def test_numbers_in_exponent_form_are_numbers_in_scenarios_and_params(tmp_path: Path) -> None:
    """Item 17: ``3.5e1`` and ``3e-1`` are numbers (YAML 1.2, as ROS 2 reads a params file).

    PyYAML's YAML 1.1 reading took them for strings and refused them ("must be a finite
    number"; "is a string, but the controller's omega0 is a double").  Exact: the text is
    the decimal value.
    """
    path = scenario_file(
        tmp_path / "s.yaml",
        f"  exp:\n    initial_q: null\n    path: {ARC_NO_CROSSING}\n"
        "    controller: {omega0: 3.5e1}\n",
    )
    scenario = load_scenario("exp", path, PLANT)
    assert scenario.controller.omega0 == 35.0
    assert scenario.path.radius == 0.3
    params = tmp_path / "p.yaml"
    params.write_text("controller:\n  ros__parameters:\n    omega0: 4e1\n    c1: 0e0\n")
    expected = node_parameters(scenario, PLANT)
    run.check_params_file(params, expected)
    run.check_node_values(expected, params)
    assert read_yaml(params)["controller"]["ros__parameters"] == {"omega0": 40.0, "c1": 0.0}


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1.0e6", 1.0e6),
        ("-2E-3", -2.0e-3),
        ("1e3", 1000.0),
        (".5", 0.5),
        ("-.inf", -math.inf),
        ("0x1F", 31),
        ("+7", 7),
        ("1:30", "1:30"),
        ("1_000", "1_000"),
        ("2001-12-14", "2001-12-14"),
        ("yes", True),
    ],
)
def test_scalars_are_read_as_yaml_1_2_and_ros_2_read_them(
    tmp_path: Path, text: str, value: object
) -> None:
    """Item 17: YAML 1.2's core-schema numbers, as a node's --params-file reads them.

    What rclpy gives for each text in a --params-file (checked by hand with a node that
    declares its overrides): 1000000.0, -0.002, 1000.0, 0.5, -inf, 31, 7, '1:30',
    '1_000', '2001-12-14', True.  YAML 1.1 read the first three as text, 1:30 as 90,
    1_000 as 1000 and the date as a date.
    """
    path = tmp_path / "v.yaml"
    path.write_text(f"v: {text}\n")
    read = read_yaml(path)["v"]
    assert read == value and type(read) is type(value)


@pytest.mark.parametrize(
    ("text", "reading"),
    [("017", "17 in YAML 1.2 but octal"), ("0o17", "15 in YAML 1.2 but a string")],
)
def test_integers_yaml_1_2_and_ros_2_read_differently_are_refused(
    tmp_path: Path, text: str, reading: str
) -> None:
    """Item 17: rclpy reads ``017`` as 15 and ``0o17`` as a string: neither is guessed."""
    path = tmp_path / "v.yaml"
    path.write_text(f"a: 1\nv: {text}\n")
    with pytest.raises(ConfigError) as caught:
        read_yaml(path)
    assert str(caught.value) == (
        f"{path}: {text} at line 2 is {reading} to ROS 2; "
        "write the integer in decimal without leading zeros"
    )


def test_a_key_given_twice_is_refused_naming_the_file_the_key_and_the_lines(
    tmp_path: Path,
) -> None:
    """Item 20: PyYAML kept the last of two values of one key (or two scenarios of one id)."""
    params = tmp_path / "p.yaml"
    params.write_text("controller:\n  ros__parameters:\n    omega0: 10.0\n    omega0: 20.0\n")
    with pytest.raises(ConfigError) as caught:
        read_yaml(params)
    assert str(caught.value) == (
        f"{params}: the key 'omega0' is given twice, at line 3 and at line 4; give each key once"
    )
    twice = scenario_file(tmp_path / "s.yaml", f"  a:\n{ARC}\n  a: {{mass_scale: 0.9}}\n")
    lines = twice.read_text().splitlines()
    first, second = lines.index("  a:") + 1, lines.index("  a: {mass_scale: 0.9}") + 1
    with pytest.raises(ConfigError) as caught:
        load_scenario("a", twice, PLANT)
    assert str(caught.value) == (
        f"{twice}: the key 'a' is given twice, at line {first} and at line {second}; "
        "give each key once"
    )
    number_and_text = scenario_file(tmp_path / "n.yaml", f"  5:\n{ARC}\n  '5':\n{ARC}\n")
    with pytest.raises(ConfigError, match="the scenario id '5' is given twice"):
        load_scenario("5", number_and_text, PLANT)


@pytest.mark.parametrize(
    "bad_id", ["../../../escaped", "a/b", "-x", ".hidden", "two words", "x" * 65, "caf\u00e9"]
)
def test_scenario_ids_that_would_misname_files_are_refused(tmp_path: Path, bad_id: str) -> None:
    """Item 15: an id becomes file names (plots, bags), so only a safe set is accepted."""
    quoted = json.dumps(bad_id)  # a JSON string is a double-quoted YAML scalar
    path = scenario_file(tmp_path / "s.yaml", f"  {quoted}:\n{ARC}\n")
    with pytest.raises(ConfigError) as caught:
        load_scenario(bad_id, path, PLANT)
    assert f"scenario id {bad_id!r} is not accepted" in str(caught.value)
    assert scenarios.SCENARIO_ID_PATTERN in str(caught.value)


def test_rpr_sim_refuses_an_escaping_id_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Item 15: ``rpr-sim --plots deep/plots/p`` of id ``../../../escaped`` wrote outside DIR."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "deep" / "plots").mkdir(parents=True)
    path = scenario_file(tmp_path / "s.yaml", f"  ../../../escaped:\n{ARC}\n")
    argv = ["--scenario", "../../../escaped", "--scenarios-file", str(path)]
    code = sim.main([*argv, "--plots", "deep/plots/p", "--quiet"])
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == [
        "deep",
        "deep/plots",
        "s.yaml",
    ]
    assert code == 2
    assert "is not accepted" in one_error_line(capsys.readouterr().err, "rpr-sim")


@pytest.mark.parametrize("text", ["../../../escaped", "a/b", "..", ".", "", "-rf", "5:omega0=20"])
def test_a_derived_file_name_cannot_leave_its_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str
) -> None:
    """Item 15: ids that did not come from a file (a sweep's, a program's) are sanitised too.

    rpr-sim's figure of a scenario whose id is ``text`` is written into the --plots
    directory itself (the figure functions replaced by ones that note the path).
    """
    monkeypatch.setattr(plots, "scenario_figure", lambda series, title, path, limits: path)
    monkeypatch.setattr(plots, "time_law_figure", lambda motions, crossings, path: path)
    base = load_scenario("arc-no-crossing", config_dir() / "scenarios.yaml", PLANT)
    scenario = replace(base, id=text)
    written = sim.write_figures(PLANT, {text: scenario}, {text: None}, "zoh", tmp_path, scenario)
    assert [p.parent for p in written] == [tmp_path, tmp_path]
    part = scenarios.file_name_part(text)
    assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", part), part
    assert written[0].name == f"scenario-{part}.png"


class NodesStarted(Exception):
    """What rpr-run's replaced ``execute`` raises: its checks let the run start."""


def started(*_args: object, **_kwargs: object) -> None:
    """rpr-run's ``execute`` in these tests: no node starts."""
    raise NodesStarted


def test_one_broken_scenario_no_longer_blocks_the_others_of_its_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Item 20: the scenario asked for is checked (exit 2), each other one warned about.

    rpr-plan runs whole; rpr-run up to the start of its nodes (``execute`` replaced).
    """
    path = scenario_file(
        tmp_path / "s.yaml",
        f"  good:\n{ARC}\n  bad:\n{ARC}\n    controller: {{omega0: -1.0}}\n"
        f"  worse:\n{ARC}\n    mass_scale: 0.0\n",
    )
    warnings: list[str] = []
    assert load_scenario("good", path, PLANT, warn=warnings.append).id == "good"
    assert [w.split(": ")[0] for w in warnings] == [
        f"{path} (scenario bad)",
        f"{path} (scenario worse)",
    ]
    assert plan.main(["--scenario", "good", "--scenarios-file", str(path)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("rpr-plan: warning: ") for line in err), err
    assert plan.main(["--scenario", "bad", "--scenarios-file", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[0].startswith("rpr-plan: error: ") and "(scenario bad): omega0=-1.0 " in lines[0]
    assert len(lines) == 1, lines
    monkeypatch.setattr(run, "execute", started)
    with pytest.raises(NodesStarted):
        run.main(
            ["--scenario", "good", "--scenarios-file", str(path), "--bag", str(tmp_path / "b")]
        )
    err = capsys.readouterr().err.strip().splitlines()
    assert [line.split(": ")[:2] for line in err if "warning" in line] == [
        ["rpr-run", "warning"],
        ["rpr-run", "warning"],
    ], err


RANGE = re.compile(r"outside the accepted range ([\[(][^,]+, [^\])]+[\])])")
"""The range a refusal states, with its ends: ``(0, 10000]``."""


def stated_range(refusal: Exception) -> str:
    """The range with its ends that the one-sentence refusal ``refusal`` states."""
    match = RANGE.search(str(refusal))
    assert match, refusal
    return match.group(1)


@pytest.mark.parametrize(
    ("name", "value", "law_range"),
    [
        ("omega0", 0.0, "(0, 10000]"),
        ("singularity_eps", 0.0, "(0, 1.5708)"),
        ("c1", -1.0, "[0, 1e+09]"),
        ("blend_width", 2.0, "[0, pi/2 - singularity_eps]"),
    ],
)
def test_a_parameter_states_the_range_the_law_accepts(
    name: str, value: float, law_range: str
) -> None:
    """Item 20: each parameter's range has the law's ends (blend_width its real bound).

    The node's table said ``omega0 [0, 10000]`` (and took 0) where the law says
    ``(0, 10000]``.  The law's own refusal of the value (ControllerSettings) is compared
    where it states a fixed range; blend_width's bound depends on singularity_eps (the law
    gives its value).
    """
    (spec,) = [s for s in CONTROLLER_SPECS if s.name == name]
    with pytest.raises(ValueError) as by_spec:
        spec.check(value)
    assert stated_range(by_spec.value) == law_range
    assert f"accepted {law_range}" in spec.help_line()
    gains = {"c1": value, "c2": 1.0, "c3": 0.0} if name == "c1" else {name: value}
    with pytest.raises(ValueError) as by_law:
        ControllerSettings(**gains)
    if name == "blend_width":
        assert "(the upper bound is pi/2 - singularity_eps)" in str(by_law.value)
    else:
        assert stated_range(by_law.value) == law_range


def test_tunable_ranges_are_left_to_the_node_so_that_its_refusal_states_them() -> None:
    """Item 20: a tunable parameter declares no range to ROS; a read-only one still does.

    A live ``blend_width=1e9`` was refused by rclpy's descriptor range check ("out of
    range. Min: 0.0, Max: 1.5707963267948966") before the node's own check could name
    the real bound pi/2 - singularity_eps; the node checks every update itself.
    """
    by_name = {s.name: s for s in CONTROLLER_SPECS}
    for name in ("omega0", "c1", "singularity_eps", "blend_width"):
        descriptor = by_name[name].descriptor()
        assert not descriptor.floating_point_range and not descriptor.read_only, name
    assert by_name["dt"].descriptor().floating_point_range[0].to_value == 0.1


def test_a_live_blend_width_beyond_its_bound_is_refused_with_the_real_bound(
    ros_context,
) -> None:
    """Item 20: the controller node's own refusal (in process; no message is exchanged)."""
    from rclpy.parameter import Parameter

    from rpr_control.controller_node import ControllerNode

    node = ControllerNode(context=ros_context)
    try:
        (result,) = node.set_parameters([Parameter("blend_width", value=1e9)])
        eps = node.settings.singularity_eps
    finally:
        node.destroy_node()
    assert not result.successful
    assert result.reason == (
        f"blend_width=1000000000.0 is outside the accepted range [0, {math.pi / 2 - eps:g}] rad "
        "(the upper bound is pi/2 - singularity_eps)"
    )


def test_a_sweep_or_set_dt_has_the_range_of_scenario_files() -> None:
    """Item 20: ``--set dt=1e-7`` (and a study's dt axis) took (0, 0.1], the nodes [1e-05, 0.1]."""
    with pytest.raises(sweep.SweepError) as caught:
        sweep.parse_axis("dt=1e-7", sweep.SETTING_KEYS)
    assert stated_range(caught.value) == "[1e-05, 0.1]"


def test_a_params_value_of_another_type_is_named_with_its_type(tmp_path: Path) -> None:
    """Item 20: "omega0=40 is a integer, but the controller's omega0 is a double"."""
    params = tmp_path / "p.yaml"
    params.write_text("controller:\n  ros__parameters:\n    omega0: 40\n")
    scenario = load_scenario("5", config_dir() / "scenarios.yaml", PLANT)
    with pytest.raises(ConfigError) as caught:
        run.check_params_file(params, node_parameters(scenario, PLANT))
    assert str(caught.value) == (
        f"{params}: controller.omega0=40 is of type integer, but the controller's omega0 is of "
        "type double (e.g. 30.0)"
    )
