"""Bad configuration files: rpr-run and rpr-sim refuse them before any node starts, in one line.

Each case is config/scenarios.yaml with one mutation (test_scenarios covers
the key-level ones: unknown keys, a wrong type, a missing key, zeta <= 0,
...).  The documented outcome of every case is the same: ConfigError from
load_scenarios, and exit code 2 with one line ``rpr-run: error: FILE
(scenario ID): ...`` naming the key, no traceback, no node started, when
the scenario asked for is the broken one (issue 20: a broken scenario no
longer blocks the others of its file; test_reliability_inputs).

Geometry rules (rpr_analysis.scenarios.scenario_from_dict): initial_q must
close the loop to within LOOP_CLOSURE_TOLERANCE (0.05 rad on theta2, 0.05 m
on zeta2); both leg lengths must stay above MIN_LEG_LENGTH (1 cm) all along
the path (rpr_control.paths.check_workspace, certified between its samples);
0 < t_d < duration; the time law must be planned: one crossing request per
crossing of the path, in time order, a monotone law, a given law that stays
on the path.  A consistent law on a path that never meets the singularity
is a normal run.
"""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from rpr_analysis import run, sim
from rpr_analysis.scenarios import LOOP_CLOSURE_TOLERANCE, ConfigError, config_dir, load_scenarios

BIN = Path(sys.executable).parent
THETA3 = math.radians(320.0)
OFFSET = (0.2 * math.cos(THETA3), 0.2 * math.sin(THETA3))
"""P - B = c e^(j theta3) for the default manipulator (c = 0.2 m, alpha = 0), theta3 = 320 deg."""


def _path(x0: float, y0: float, direction_deg: float, length: float) -> dict[str, float]:
    return {
        "x0": x0,
        "y0": y0,
        "direction_deg": direction_deg,
        "length": length,
        "theta3_deg": 320.0,
    }


def _set(section: str, **values: Any) -> Callable[[dict], None]:
    """A mutation setting keys of ``defaults`` (section "") or of ``defaults.<section>``."""
    return lambda d: (d["defaults"][section] if section else d["defaults"]).update(values)


BAD_SCENARIO_FILES: dict[str, tuple[Callable[[dict], None], str]] = {
    "t_d after the end": (
        _set("", t_d=1.5),
        "(scenario 1): t_d=1.5 s must lie in (0, duration=1.0) s",
    ),
    "t_d at zero in one scenario": (
        lambda d: d["scenarios"]["2"].update(t_d=0),
        "(scenario 2): t_d=0.0 s must lie in (0, duration=1.0) s",
    ),
    "theta2 off the loop": (
        _set("", initial_q=[1.0439, 1.1960, 2.2, 0.7729, 5.5501]),
        "initial_q does not close the loop of the manipulator: it needs theta2 = 1.7023 rad",
    ),
    "zeta2 off the loop": (
        _set("", initial_q=[1.0439, 1.1960, 1.7023, 1.5, 5.5501]),
        "not 1.7023 rad and 1.5 m (accepted: within 0.05 rad and 0.05 m)",
    ),
    "path through the base of leg 1": (  # B passes through A between two samples
        _set("", path=_path(OFFSET[0] + 0.503, OFFSET[1], 180.0, 1.0)),
        "(scenario 1): path: the path leaves the workspace at s = 0.503000 m of 1.000000 m, "
        "pose (x_P, y_P, theta3) = (0.1532 m, -0.1286 m, 320.00 deg): leg 1 length zeta1 "
        "falls to",
    ),
    "path through the base of leg 2": (  # D passes through C
        _set("", path=_path(1.0 - OFFSET[0], -OFFSET[1] + 0.4, -90.0, 0.8)),
        "path: the path leaves the workspace at s = 0.400000 m of 0.800000 m",
    ),
    "path 5 mm from the base of leg 1": (  # closer than MIN_LEG_LENGTH
        _set("", trajectory="cubic", path=_path(OFFSET[0] + 0.5, OFFSET[1] + 0.005, 180.0, 1.0)),
        "at s = 0.500000 m of 1.000000 m, pose (x_P, y_P, theta3) = (0.1532 m, -0.1236 m, "
        "320.00 deg): leg 1 length zeta1 falls to 5.00e-03 m (both leg lengths must stay "
        "above 0.01 m all along the path)",
    ),
    "unknown path type": (
        lambda d: d["scenarios"]["arc-two-crossings"]["path"].update(type="spiral"),
        "(scenario arc-two-crossings): path.type='spiral' is not one of line, arc, waypoints",
    ),
    "arc without its radius": (
        lambda d: d["scenarios"]["arc-two-crossings"]["path"].pop("radius"),
        "(scenario arc-two-crossings): missing key 'path.radius'",
    ),
    "a line's key on an arc": (
        lambda d: d["scenarios"]["arc-two-crossings"]["path"].update(length=1.0),
        "unknown key 'path.length'; accepted: center, radius, start_deg, sweep_deg, theta3_deg, "
        "theta3_end_deg, type",
    ),
    "waypoint of two numbers": (
        lambda d: d["scenarios"]["waypoints-rotating"]["path"]["points"].__setitem__(1, [0.3, 0.9]),
        "(scenario waypoints-rotating): path.points[1]=[0.3, 0.9] must be three numbers",
    ),
    "one crossing given for two": (
        lambda d: d["scenarios"]["arc-two-crossings"].update(crossings=[{"t": 0.3, "v": 2.0}]),
        "(scenario arc-two-crossings): crossings: 1 crossing(s) given, but the path crosses the "
        "drive singularity 2 time(s) (at s = 0.3651, 1.3104 m)",
    ),
    "crossings out of order": (
        lambda d: d["scenarios"]["arc-two-crossings"].update(
            crossings=[{"t": 0.7, "v": 2.0}, {"t": 0.3, "v": 2.0}]
        ),
        "crossings: crossing 2 (s = 1.3104 m): t=0.3 s must be later than crossing 1's t=0.7 s",
    ),
    "crossing without its speed": (
        lambda d: d["scenarios"]["arc-two-crossings"].update(
            crossings=[{"t": 0.3, "speed": 2.0}, {"t": 0.7, "v": 2.0}]
        ),
        "unknown key 'crossings[0].speed'; accepted: t, v",
    ),
    "crossings as a word": (
        lambda d: d["scenarios"]["arc-two-crossings"].update(crossings="automatic"),
        "crossings='automatic' must be auto or a list of {t: s, v: m/s}",
    ),
    "t_d / v_d for two crossings": (
        lambda d: d["scenarios"]["arc-two-crossings"].pop("crossings"),
        "t_d/v_d time one crossing, but the path crosses the drive singularity 2 times "
        "(at s = 0.3651, 1.3104 m); give crossings",
    ),
    "a request no monotone law meets": (
        lambda d: d["scenarios"]["waypoints-rotating"].update(crossings=[{"t": 0.1, "v": 5.0}]),
        "(scenario waypoints-rotating): crossings: the time law is not monotone",
    ),
    "the printed sextic on an arc": (
        lambda d: d["scenarios"]["arc-two-crossings"].update(trajectory="thesis_sextic"),
        "trajectory: trajectory='thesis_sextic' does not fit the path: the time law ends at "
        "s = 1.5 m instead of L = 1.5708 m",
    ),
    "consistent law without t_d": (
        lambda d: d["defaults"].pop("t_d"),
        "(scenario 1): missing key 't_d' (or crossings)",
    ),
    "section of the wrong type": (_set("", path=5), "path must be a mapping"),
    "duration as text": (_set("", duration="1 s"), "duration='1 s' must be a finite number"),
    "dt not a number": (_set("", dt=float("nan")), "dt=nan must be a finite number"),
    "boolean as a number": (_set("", mass_scale=True), "mass_scale=True must be a finite number"),
    "negative blend width": (
        _set("controller", blend_width_deg=-1.0),
        "(scenario 1): blend_width=-0.017453292519943295 is outside the accepted range "
        "[0, 1.56207] rad (the upper bound is pi/2 - singularity_eps)",
    ),
    "blend band beyond pi/2": (
        lambda d: d["scenarios"]["8-blend"]["controller"].update(blend_width_deg=89.5),
        "(scenario 8-blend): blend_width=1.562069680534925 is outside the accepted range "
        "[0, 1.55334] rad",
    ),
    "blend width as text": (
        _set("controller", blend_width_deg="1 deg"),
        "controller.blend_width_deg='1 deg' must be a finite number",
    ),
    "switching as text": (
        _set("controller", switching="yes"),
        "switching and saturate must be booleans",
    ),
    "missing nested key": (
        lambda d: d["defaults"]["path"].pop("length"),
        "missing key 'path.length'",
    ),
    "scenario not a mapping": (
        lambda d: d["scenarios"].update({"1": 5}),
        "scenario '1' must be a mapping",
    ),
    "misspelt top-level key": (
        lambda d: d.update(default=d.pop("defaults")),
        "top-level keys must be exactly 'defaults' and 'scenarios'",
    ),
}

ACCEPTED_NEAR_MISSES: dict[str, Callable[[dict], None]] = {
    "initial_q rounded (theta2 0.02 rad off)": _set(
        "", initial_q=[1.0439, 1.1960, 1.72, 0.7729, 5.5501]
    ),
    "path passing 0.05 m beside the base of leg 1": _set(
        "", trajectory="cubic", path=_path(OFFSET[0] + 0.5, OFFSET[1] + 0.05, 180.0, 1.0)
    ),
    "cubic law on a path that misses the singularity": lambda d: (
        d["defaults"]["path"].update(length=0.3),
        d["defaults"].update(trajectory="cubic"),
    ),
    "consistent law on a path that misses the singularity": lambda d: d["defaults"]["path"].update(
        length=0.3
    ),
    "a thesis scenario started on the path": lambda d: d["scenarios"]["1"].update(initial_q=None),
}


def scenario_file(tmp_path: Path, mutate: Callable[[dict], None]) -> Path:
    data = copy.deepcopy(yaml.safe_load((config_dir() / "scenarios.yaml").read_text()))
    mutate(data)
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture
def no_nodes(monkeypatch: pytest.MonkeyPatch) -> None:
    """rpr-run in process, failing the test if it gets as far as starting the nodes."""

    def execute(*_args, **_kwargs):
        raise AssertionError("rpr-run started the nodes")

    monkeypatch.setattr(run, "execute", execute)


def one_line(text: str) -> str:
    text = text.strip()
    assert "Traceback" not in text and len(text.splitlines()) == 1, text
    return text


@pytest.mark.parametrize("case", list(BAD_SCENARIO_FILES))
def test_load_scenarios_names_the_file_the_scenario_and_the_key(tmp_path: Path, case: str) -> None:
    mutate, expected = BAD_SCENARIO_FILES[case]
    path = scenario_file(tmp_path, mutate)
    with pytest.raises(ConfigError) as info:
        load_scenarios(path)
    message = one_line(str(info.value))
    assert message.startswith(f"{path}") and expected in message, message


@pytest.mark.parametrize("case", list(BAD_SCENARIO_FILES))
def test_rpr_run_and_rpr_sim_exit_2_before_starting_anything(
    tmp_path: Path, capsys, no_nodes, case: str
) -> None:
    mutate, expected = BAD_SCENARIO_FILES[case]
    path = scenario_file(tmp_path, mutate)
    with pytest.raises(ConfigError) as info:
        load_scenarios(path)
    named = re.search(r"\(scenario ([^)]+)\)", str(info.value))
    sid = named.group(1) if named else "1"  # the broken scenario, or any for the whole file's
    bag = tmp_path / "bag"
    assert run.main(["--scenario", sid, "--scenarios-file", str(path), "--bag", str(bag)]) == 2
    message = one_line(capsys.readouterr().err)
    assert message.startswith(f"rpr-run: error: {path}") and expected in message
    assert not bag.exists()
    assert sim.main(["--scenario", sid, "--scenarios-file", str(path), "--quiet"]) == 2
    message = one_line(capsys.readouterr().err)
    assert message.startswith(f"rpr-sim: error: {path}") and expected in message


@pytest.mark.parametrize("case", list(ACCEPTED_NEAR_MISSES))
def test_near_misses_are_accepted(tmp_path: Path, case: str) -> None:
    assert LOOP_CLOSURE_TOLERANCE == 0.05
    assert len(load_scenarios(scenario_file(tmp_path, ACCEPTED_NEAR_MISSES[case]))) == 25


@pytest.mark.timeout(120)
@pytest.mark.parametrize("script", ["rpr-run", "rpr-sim"])
def test_console_scripts_print_one_line_and_exit_2(tmp_path: Path, script: str) -> None:
    geometry = scenario_file(tmp_path, BAD_SCENARIO_FILES["path through the base of leg 2"][0])
    broken = tmp_path / "broken.yaml"
    broken.write_text("defaults: {dt: 0.001\nscenarios: [\n")
    for path, expected in ((geometry, "zeta2 falls to"), (broken, "is not valid YAML at line")):
        done = subprocess.run(
            [str(BIN / script), "--scenario", "1", "--scenarios-file", str(path)],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=tmp_path,
        )
        assert done.returncode == 2 and done.stdout == ""
        assert expected in one_line(done.stderr) and str(path) in done.stderr
    assert not (tmp_path / "bags").exists()


BAD_PARAMS_FILES = {  # text of an rpr-run --params file: the one-line error
    "malformed YAML": (
        "controller:\n  ros__parameters: {omega0: 30.0\n",
        "is not valid YAML at line 3",
    ),
    "a list, not a mapping": ("- controller\n- plant\n", "must hold a mapping of keys to values"),
    "no ros__parameters": (
        "controller:\n  omega0: 30.0\n",
        "controller must hold exactly one mapping 'ros__parameters'",
    ),
    "ros__parameters not a mapping": (
        "plant:\n  ros__parameters: [dt, 0.001]\n",
        "plant must hold exactly one mapping 'ros__parameters'",
    ),
    "a second section beside ros__parameters": (
        "recorder:\n  ros__parameters: {compression: none}\n  remap: {}\n",
        "recorder must hold exactly one mapping",
    ),
}


@pytest.mark.parametrize("case", list(BAD_PARAMS_FILES))
def test_bad_params_file_exits_2_before_starting_anything(
    tmp_path: Path, capsys, no_nodes, case: str
) -> None:
    text, expected = BAD_PARAMS_FILES[case]
    params = tmp_path / "params.yaml"
    params.write_text(text)
    assert (
        run.main(["--scenario", "1", "--params", str(params), "--bag", str(tmp_path / "bag")]) == 2
    )
    message = one_line(capsys.readouterr().err)
    assert message.startswith(f"rpr-run: error: {params}: ") and expected in message, message


def test_params_value_of_the_wrong_type_exits_2(tmp_path: Path, capsys, no_nodes) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("plant:\n  ros__parameters: {dt: fast}\n")
    assert (
        run.main(["--scenario", "1", "--params", str(params), "--bag", str(tmp_path / "bag")]) == 2
    )
