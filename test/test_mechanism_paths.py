"""Paths, crossings, the planner and scenarios for any mechanism (rpr_control.mechanism_paths).

- The 2-RPR through the engine (config/mechanisms/2rpr) against the hand-derived planner
  (rpr_control.paths, rpr_control.planner with ManipulatorParams): the thesis' line (s_d =
  0.6618041289032811 m, a_P = 10.7488 m/s^2 at 1.7 m/s, Section 4.6) and both crossings of
  arc-two-crossings.  Crossings to 1e-10 m (both bisect to 1e-14 m: measured 1e-14),
  accelerations and joint states to 1e-9 relative (measured 1e-13).  The URDF's joints are
  (theta1, zeta1, theta3 - theta1, theta2, zeta2), the hand model's (theta1, zeta1, theta2,
  zeta2, theta3): q_urdf = T q_hand.
- The five-bar's vertical line through the middle crosses where the distal links align: by
  its geometry (motors 0.118 m apart, all links 0.09 m: docs/mechanisms.md) the elbows are
  then level with the tip, 0.09 m either side of it, so y = sqrt(0.09^2 - (0.09 - 0.059)^2);
  the 3-RPR (similar triangles) where its yaw is 0, half way along a path whose yaw goes
  linearly from -10 to +10 deg.  To 1e-10 m.
- plan_motion with a Mechanism: a consistent plan whose crossings meet Eq. (2.11) to the
  planner's ACCEPTED_RESIDUAL, cached like the hand model's.
- Scenarios naming a mechanism (a scenario file written here): they load, start where they
  say, and every refusal is one sentence (ConfigError naming the file and the scenario).
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis.scenarios import (
    LOOP_CLOSURE_TOLERANCE,
    ConfigError,
    config_dir,
    load_scenario,
    load_scenarios,
)
from rpr_control import mechanism_paths as mp
from rpr_control import planner
from rpr_control.paths import ArcPath, LinePath, WaypointPath, find_crossings
from rpr_mechanism import Mechanism, load_mechanism
from rpr_mechanism.mechanism import loop_closure, singularity_distance
from rpr_plant.model import URDF_FROM_HAND, ManipulatorParams

MECHANISMS = Path(__file__).resolve().parents[1] / "config" / "mechanisms"
THESIS_LINE = LinePath(0.8, 0.916, math.radians(200.0), 1.5, math.radians(320.0))
FIVEBAR_CROSSING_Y = math.sqrt(0.09**2 - (0.09 - 0.059) ** 2)


@pytest.fixture(autouse=True)
def private_cache(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every test module run derives into a cache of its own (shared by its tests)."""
    monkeypatch.setenv("RPR_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "mechanism-cache"))


@pytest.fixture(scope="module")
def mechanisms(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Mechanism]:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RPR_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "mechanism-cache"))
        return {name: load_mechanism(MECHANISMS / name) for name in ("2rpr", "fivebar", "3rpr")}


def test_the_2rpr_through_the_engine_crosses_and_plans_as_the_hand_derived_planner(
    mechanisms: dict[str, Mechanism],
) -> None:
    rpr2, hand = mechanisms["2rpr"], ManipulatorParams()
    arc = load_scenario("arc-two-crossings").path
    assert mp.task_columns(rpr2) == (0, 1, 2)
    for path, speeds, count in ((THESIS_LINE, (1.7,), 1), (arc, (2.4276, 2.0941), 2)):
        ours, theirs = mp.find_crossings(rpr2, path), find_crossings(hand, path)
        assert len(ours.s) == len(theirs.s) == count and ours.tangencies == ()
        np.testing.assert_allclose(ours.s, theirs.s, rtol=0.0, atol=1e-10)
        for s in theirs.s:
            for v in speeds:
                a = planner.consistent_acceleration(hand, path, s, v)
                assert mp.consistent_acceleration(rpr2, path, s, v) == pytest.approx(a, rel=1e-9)
                q, qd, qdd, residual = mp.crossing_state(rpr2, path, s, v, a)
                q_h, qd_h, qdd_h, residual_h = planner.crossing_state(hand, path, s, v, a)
                for got, want in ((q, q_h), (qd, qd_h), (qdd, qdd_h)):
                    np.testing.assert_allclose(
                        got, URDF_FROM_HAND @ want, rtol=0.0, atol=1e-9 * np.abs(want).max()
                    )
                assert residual < 1e-12 and residual_h < 1e-12
    (s_d,) = mp.find_crossings(rpr2, THESIS_LINE).s
    assert s_d == pytest.approx(0.6618041289032811, abs=1e-10)
    assert mp.consistent_acceleration(rpr2, THESIS_LINE, s_d, 1.7) == pytest.approx(
        10.7488, abs=5e-5
    )


def test_the_2rpr_planned_through_the_engine_equals_the_hand_derived_plan(
    mechanisms: dict[str, Mechanism],
) -> None:
    """plan_motion with the Mechanism and with ManipulatorParams: the same law and crossings."""
    rpr2, hand = mechanisms["2rpr"], ManipulatorParams()
    ours = planner.plan_motion(rpr2, THESIS_LINE, "consistent", 1.0, ((0.62, 1.7),))
    theirs = planner.plan_motion(hand, THESIS_LINE, "consistent", 1.0, ((0.62, 1.7),))
    assert ours.kind == theirs.kind == "polynomial"
    np.testing.assert_allclose(ours.law.coefficients, theirs.law.coefficients, rtol=1e-9)
    (c,), (h,) = ours.crossings, theirs.crossings
    assert (c.t, c.v) == (h.t, h.v)
    assert c.a == pytest.approx(h.a, rel=1e-9)
    cubic = planner.plan_motion(rpr2, THESIS_LINE, "cubic", 1.0)
    (c,), (h,) = cubic.crossings, planner.plan_motion(hand, THESIS_LINE, "cubic", 1.0).crossings
    assert c.t == pytest.approx(h.t, abs=1e-12) and c.a_required == pytest.approx(
        h.a_required, rel=1e-9
    )
    assert not c.consistent


def test_the_fivebar_and_the_3rpr_cross_where_their_geometry_says(
    mechanisms: dict[str, Mechanism],
) -> None:
    fivebar, three = mechanisms["fivebar"], mechanisms["3rpr"]
    assert mp.task_columns(fivebar) == (0, 1)
    up = LinePath(0.0, 0.05, math.radians(90.0), 0.08, 0.0)
    mp.check_workspace(fivebar, up)
    (s,) = mp.find_crossings(fivebar, up).s
    assert 0.05 + s == pytest.approx(FIVEBAR_CROSSING_Y, abs=1e-10)
    q = mp.solve_path(fivebar, up, np.array([s]))
    assert float(singularity_distance(fivebar, q[0])) < 1e-9
    assert np.max(np.abs(loop_closure(fivebar, q))) < 1e-12
    yaw = (math.radians(-10.0), math.radians(10.0))
    arc = ArcPath((0.0, 0.0), 0.02, 0.0, math.pi, *yaw)
    line = WaypointPath(((-0.01, 0.0, yaw[0]), (0.01, 0.0, yaw[1])))
    for path in (arc, line):
        mp.check_workspace(three, path)
        (s,) = mp.find_crossings(three, path).s
        assert s == pytest.approx(path.length / 2.0, abs=1e-10)


@pytest.mark.parametrize("name", ["fivebar", "3rpr"])
def test_a_consistent_plan_for_a_mechanism_meets_the_consistency_condition(
    name: str, mechanisms: dict[str, Mechanism]
) -> None:
    mechanism = mechanisms[name]
    path = (
        LinePath(0.0, 0.05, math.radians(90.0), 0.08, 0.0)
        if name == "fivebar"
        else ArcPath((0.0, 0.0), 0.02, 0.0, math.pi, math.radians(-10.0), math.radians(20.0))
    )
    plan = planner.plan_motion(mechanism, path, "consistent", 1.0)
    (crossing,) = plan.crossings
    assert crossing.residual <= planner.ACCEPTED_RESIDUAL and plan.consistent
    assert crossing.q.shape == (len(mechanism.joint_names),)
    s, v, a, _ = (float(x) for x in plan.law.evaluate(crossing.t))
    assert s == pytest.approx(crossing.s, abs=1e-12)
    assert mp.crossing_state(mechanism, path, s, v, a)[3] <= planner.ACCEPTED_RESIDUAL
    assert planner.plan_motion(mechanism, path, "consistent", 1.0) is plan  # cached
    cubic = planner.plan_motion(mechanism, path, "cubic", 1.0)  # crossing off its inflection
    assert not cubic.consistent and cubic.crossings[0].residual > 1e-3


def scenario_file(tmp_path: Path, scenarios: dict) -> Path:
    """A scenario file with the shipped file's defaults (the 2-RPR's) and ``scenarios``."""
    shipped = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump({"defaults": shipped["defaults"], "scenarios": scenarios}))
    return path


FIVEBAR_LINE = {
    "mechanism": "fivebar",
    "path": {"type": "line", "x0": 0.0, "y0": 0.05, "direction_deg": 90.0, "length": 0.08},
    "crossings": "auto",
    "controller": {"eps_deg": 1.0, "effort_limits": [5.0, 5.0]},
}
THREE_ARC = {
    "mechanism": "3rpr",
    "path": {
        "type": "arc",
        "center": [0.0, 0.0],
        "radius": 0.02,
        "start_deg": 0.0,
        "sweep_deg": 180.0,
        "yaw_deg": -10.0,
        "yaw_end_deg": 10.0,
    },
    "crossings": "auto",
    "controller": {"eps": 0.02, "effort_limits": [100.0, 100.0, 100.0]},
}


def test_scenarios_name_a_mechanism_and_start_where_they_say(
    tmp_path: Path, mechanisms: dict[str, Mechanism]
) -> None:
    """fivebar, 3rpr and 2rpr by name; the 3-RPR's line as theta3_deg, its start off the path."""
    three_line = {
        **THREE_ARC,
        "path": {
            "type": "line",
            "x0": -0.01,
            "y0": 0.0,
            "direction_deg": 0.0,
            "length": 0.02,
            "theta3_deg": -10.0,
            "theta3_end_deg": 10.0,
        },
        "initial_q": {"rho1": 0.309},
    }
    two = {
        "mechanism": "2rpr",
        "path": {
            **yaml.safe_load((config_dir() / "scenarios.yaml").read_text())["defaults"]["path"]
        },
        "t_d": 0.62,
        "v_d": 1.7,
        "controller": {"eps_deg": 0.5, "effort_limits": [250.0, 300.0, 300.0]},
    }
    file = scenario_file(
        tmp_path, {"fb": FIVEBAR_LINE, "arc3": THREE_ARC, "line3": three_line, "two": two}
    )
    loaded = load_scenarios(file)
    for sid, name in (("fb", "fivebar"), ("arc3", "3rpr"), ("line3", "3rpr"), ("two", "2rpr")):
        scenario = loaded[sid]
        mechanism = scenario.mechanism
        assert mechanism.description.directory == (MECHANISMS / name).resolve()
        plan = scenario.plan(scenario.controller_model(mechanism))
        assert len(plan.crossings) == 1 and plan.consistent
        q, qd = scenario.initial_state(mechanism)
        assert np.max(np.abs(loop_closure(mechanism, q))) < 1e-12 and not np.any(qd)
    on_path = loaded["arc3"].initial_state(loaded["arc3"].mechanism)[0]
    np.testing.assert_allclose(
        on_path, mp.initial_configuration(loaded["arc3"].mechanism, loaded["arc3"].path)
    )
    with pytest.raises(TypeError, match="its plant is a Mechanism"):
        loaded["fb"].controller_model(ManipulatorParams())
    three = loaded["line3"].mechanism
    q, _ = loaded["line3"].initial_state(three)
    assert q[three.joint_index("rho1")] == 0.309  # on the effector's branch: kept
    (crossing,) = loaded["two"].plan(loaded["two"].mechanism).crossings
    assert crossing.s == pytest.approx(0.6618041289032811, abs=1e-10)


def broken_fivebar(tmp_path: Path) -> Path:
    """A copy of the five-bar whose robot.yaml lacks name_mot."""
    directory = tmp_path / "broken"
    shutil.copytree(MECHANISMS / "fivebar", directory)
    text = (directory / "robot.yaml").read_text()
    (directory / "robot.yaml").write_text(
        "\n".join(line for line in text.splitlines() if not line.startswith("name_mot"))
    )
    return directory


REFUSALS = {
    "out of the workspace": (
        {"path": {**FIVEBAR_LINE["path"], "length": 0.3}},
        r"path: the path leaves the workspace of the mechanism 'fivebar' at s = 0\.1\d+ m of "
        r"0\.300000 m, pose \(x, y\) = \(0\.0000 m, 0\.1\d+ m\)",
    ),
    "ends within eps": (
        {"path": {**FIVEBAR_LINE["path"], "length": FIVEBAR_CROSSING_Y - 0.05 + 1e-4}},
        r"path: the path ends 0\.\d+ deg from the drive singularity .* within eps = 1 deg",
    ),
    "unitless end within eps": (
        {**THREE_ARC, "path": {**THREE_ARC["path"], "yaw_end_deg": 0.5}},
        r"path: the path ends 0\.\d+ \(the unitless singularity measure\) from the drive "
        r"singularity .* within eps = 0\.02 \(the unitless",
    ),
    "effort_limits count": (
        {"controller": {"eps_deg": 1.0, "effort_limits": [5.0, 5.0, 5.0]}},
        r"controller\.effort_limits=\[5\.0, 5\.0, 5\.0\] must list 2 values, one per actuated "
        r"joint of the mechanism 'fivebar' \(qa1, qa2, in name_mot order\)",
    ),
    "yaw on a 2-D task": (
        {"path": {**FIVEBAR_LINE["path"], "yaw_deg": 10.0}},
        r"path\.yaw_deg gives a yaw, but the task of the mechanism 'fivebar' is \(x, y\), "
        "without yaw",
    ),
    "waypoint with a yaw on a 2-D task": (
        {"path": {"type": "waypoints", "points": [[0.0, 0.05, 0.0], [0.0, 0.13, 0.0]]}},
        r"path\.points\[0\]=\[0\.0, 0\.05, 0\.0\] must be 2 numbers \[x m, y m\]",
    ),
    "unknown joint in initial_q": (
        {"initial_q": {"qz": 0.1}},
        r"initial_q names the joint 'qz', which the mechanism 'fivebar' does not have "
        r"\(its joints: qa1, qp1, qa2, qp2\)",
    ),
    "initial_q off the closure": (
        {"initial_q": {"qp2": 2.4}},  # the five-bar starts with qp2 = 2.2534 rad
        rf"initial_q does not close the loop of the mechanism 'fivebar': it needs (qa2|qp2) = "
        rf"\d\.\d+, not \d\.\d+ \(accepted: within {LOOP_CLOSURE_TOLERANCE} rad or m",
    ),
    "an angle eps for a unitless measure": (
        {**THREE_ARC, "controller": {"eps_deg": 1.0, "effort_limits": [1.0, 1.0, 1.0]}},
        r"unknown key 'controller\.eps_deg'; accepted: .*\beps\b",
    ),
    "no such mechanism": (
        {"mechanism": "sixbar"},
        r"mechanism='sixbar' is neither a directory relative to the scenario file .* nor a "
        r"mechanism under .* \(known: 2rpr, 3rpr, fivebar\)",
    ),
    "a bad mechanism directory": (
        {"mechanism": "broken"},
        r"mechanism='broken': .*broken/robot\.yaml.*name_mot",
    ),
}


@pytest.mark.parametrize("case", REFUSALS)
def test_a_bad_mechanism_scenario_is_refused_in_one_sentence(case: str, tmp_path: Path) -> None:
    broken_fivebar(tmp_path)
    changes, pattern = REFUSALS[case]
    file = scenario_file(tmp_path, {"bad": {**FIVEBAR_LINE, **changes}})
    with pytest.raises(ConfigError) as error:
        load_scenarios(file)
    message = str(error.value)
    assert message.startswith(f"{file} (scenario bad): ") and "\n" not in message
    assert re.search(pattern, message), message


def test_a_path_through_a_type_one_singularity_is_refused(mechanisms: dict[str, Mechanism]) -> None:
    """The 2-RPR's line on which leg 1 passes through its base A (zeta1 = 0, |Gamma| = 0).

    And a line that starts there (1e-12 m off: exactly there Newton's method does not converge).

    With theta3 = 320 deg, B = A where P = c e^(j theta3) (c = 0.2 m): the line along x through
    it, offset by 3e-5 m so that the zero falls between samples (the continuation then
    carries zeta1 through zero and det Gamma changes sign).
    """
    theta3 = math.radians(320.0)
    x, y = 0.2 * math.cos(theta3), 0.2 * math.sin(theta3)
    line = LinePath(x - 0.10003, y, 0.0, 0.2, theta3)
    with pytest.raises(ValueError) as error:
        mp.check_workspace(mechanisms["2rpr"], line)
    message = str(error.value)
    assert "\n" not in message
    assert re.fullmatch(
        r"the path reaches an inverse-kinematic \(Type I\) singularity of the mechanism "
        r"'rpr_2rpr' at s = 0\.1001\d+ m of 0\.200000 m, pose \(x, y, yaw\) = \(0\.153\d m, "
        r"-0\.1286 m, 320\.00 deg\): det Gamma falls to -\d\.\d+ times its value at the start "
        r"\(it must stay above 1e-06 all along the path\)",
        message,
    ), message
    start = LinePath(x - 1e-12, y, math.radians(200.0), 0.2, theta3)  # zeta1 = 1e-12 m
    with pytest.raises(ValueError, match=r"^the path starts at an inverse-kinematic \(Type I\) "):
        mp.check_workspace(mechanisms["2rpr"], start)
