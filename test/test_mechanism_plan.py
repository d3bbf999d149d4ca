"""rpr-plan on a mechanism's scenario (issue 21 items 6 and 9): the engine's plan and efforts.

The references:

- A five-bar written here (not shipped: motors 0.2 m apart, proximal links 0.15 m, distal
  links 0.12 m, uniform rods).  On the vertical line x = 0 with the elbows out, the distal
  links are mirror images, so they align only when both are horizontal: the elbows are
  then level with the tip, l2 to either side, and the crossing is at
  y* = sqrt(l1^2 - (l2 - d/2)^2), s = y* - y0 (geometry, not the engine).  To 1e-9 m (the
  planner bisects to 1e-14 m).
- The 2-RPR through the engine (``mechanism: 2rpr``, the thesis' line timed as Table 1's
  scenario 1) against the hand-derived 2-RPR's rpr-plan on the same line.  The two models
  agree to 1e-10 at random states (test_mechanism_engine) and the engine's ideal state is
  solved to 1e-13; the regular law near the crossing amplifies those differences by the
  inverse of the distance to the singularity (down to eps = 0.5 deg = 0.0087 rad).
  Measured: 1.1e-9 N at most over the run (t = 0.612 s, 0.013 rad from the singularity),
  1.5e-10 N between the peaks; asserted: 1e-7 N and 1e-8 relative, the same steps in the
  modified law and the same peak times.
- The method matters: the consistent plan's predicted efforts stay within limits set at
  twice its own peaks, while the cubic law with the regular law throughout predicts, at the
  sample nearest the crossing, efforts more than 100 times larger (the regular law's M*^P
  grows as 1/|A|; measured 156 times, residual of (2.11) 0.16: the path crosses at 29 % of
  its length, off the cubic's inflection, where its acceleration is not the one (2.11)
  needs).
- Every bad description or mechanism scenario of issue 21 item 9 reaches the user of
  rpr-plan as one line, ``rpr-plan: error: <file> (scenario <id>): ...``, exit code 2.

rpr-sim does not run a mechanism's scenario yet (rpr_analysis.sim is the hand-derived
2-RPR's): the other half of "through rpr-plan and rpr-sim" waits for it.

Each mechanism is compiled once per test session, in its cache (test/conftest.py).
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis.plan import EXIT_BAD_INPUT, EXIT_CONSISTENT, EXIT_NOT, check_scenario, main
from rpr_analysis.scenarios import config_dir, load_manipulator, load_scenarios
from rpr_mechanism.mechanism import signed_singularity_measure

RPR_PLAN = str(Path(sys.executable).with_name("rpr-plan"))
RPR_SIM = str(Path(sys.executable).with_name("rpr-sim"))
MECHANISMS = config_dir() / "mechanisms"

# The five-bar written here [m, kg].
D, L1, L2, M1, M2 = 0.2, 0.15, 0.12, 0.3, 0.15
Y0, LENGTH, DURATION = 0.12, 0.10, 0.3
Y_CROSSING = math.sqrt(L1**2 - (L2 - D / 2) ** 2)


def rod(name: str, length: float, mass: float) -> str:
    """A URDF link: a uniform rod along its x axis (izz = m L^2 / 12, a lamina in the plane)."""
    izz = mass * length**2 / 12.0
    return (
        f'<link name="{name}"><inertial><origin xyz="{length / 2!r} 0 0" rpy="0 0 0"/>'
        f'<mass value="{mass!r}"/><inertia ixx="{izz / 2!r}" ixy="0" ixz="0" iyy="{izz / 2!r}" '
        f'iyz="0" izz="{izz!r}"/></inertial></link>'
    )


def joint(name: str, kind: str, parent: str, child: str, x: float) -> str:
    """A URDF joint at (x, 0, 0) of its parent, about z unless fixed."""
    axis = "" if kind == "fixed" else '<axis xyz="0 0 1"/>'
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{x!r} 0 0" rpy="0 0 0"/>{axis}</joint>'
    )


def elbow_out(motor: np.ndarray, tip: np.ndarray, side: float) -> tuple[float, float]:
    """(qa, qp) [rad] of the leg from ``motor`` to ``tip``, its elbow on the ``side`` (-1: left)."""
    to_tip = tip - motor
    r = np.linalg.norm(to_tip)
    a = (L1**2 - L2**2 + r**2) / (2 * r)
    normal = np.array([-to_tip[1], to_tip[0]]) / r
    elbows = [motor + a * to_tip / r + sign * math.sqrt(L1**2 - a**2) * normal for sign in (1, -1)]
    elbow = max(elbows, key=lambda e: side * e[0])
    qa = math.atan2(*(elbow - motor)[::-1])
    qp = math.atan2(*(tip - elbow)[::-1]) - qa
    return qa, math.remainder(qp, 2 * math.pi)


def write_fivebar(directory: Path) -> Path:
    """The five-bar of this module as robot.urdf + robot.yaml, home at the tip (0, Y0)."""
    directory.mkdir(parents=True)
    parts = [rod("proximal1", L1, M1), rod("distal1", L2, M2), rod("proximal2", L1, M1)]
    parts += [rod("distal2", L2, M2), '<link name="tip1"/>', '<link name="tip2"/>']
    parts += [
        joint("qa1", "revolute", "base_link", "proximal1", -D / 2),
        joint("qp1", "continuous", "proximal1", "distal1", L1),
        joint("tip1_frame", "fixed", "distal1", "tip1", L2),
        joint("qa2", "revolute", "base_link", "proximal2", D / 2),
        joint("qp2", "continuous", "proximal2", "distal2", L1),
        joint("tip2_frame", "fixed", "distal2", "tip2", L2),
    ]
    urdf = '<?xml version="1.0"?>\n<robot name="test_fivebar"><link name="base_link"/>'
    (directory / "robot.urdf").write_text(urdf + "\n".join(parts) + "</robot>\n")
    tip = np.array([0.0, Y0])
    qa1, qp1 = elbow_out(np.array([-D / 2, 0.0]), tip, -1.0)
    qa2, qp2 = elbow_out(np.array([D / 2, 0.0]), tip, 1.0)
    description = {
        "closed_loop": [["tip1", "tip2"]],
        "type": ["3d"],
        "name_mot": ["qa1", "qa2"],
        "effector": "tip1",
        "task": ["x", "y"],
        "gravity": [0.0, 0.0, -9.81],
        "home": {"qa1": qa1, "qp1": qp1, "qa2": qa2, "qp2": qp2},
        "singularity_angle": [["distal1", "tip1"], ["distal2", "tip2"]],
    }
    (directory / "robot.yaml").write_text(yaml.safe_dump(description))
    return directory


def scenario_file(directory: Path, scenarios: dict) -> Path:
    """A scenario file with the shipped file's defaults (the 2-RPR's) and ``scenarios``."""
    shipped = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    path = directory / "scenarios.yaml"
    path.write_text(yaml.safe_dump({"defaults": shipped["defaults"], "scenarios": scenarios}))
    return path


def fivebar_scenario(limits: list[float], **changes: object) -> dict:
    """The written five-bar's line x = 0 from y = Y0 up through the crossing."""
    scenario = {
        "mechanism": "written",
        "duration": DURATION,
        "path": {"type": "line", "x0": 0.0, "y0": Y0, "direction_deg": 90.0, "length": LENGTH},
        "trajectory": "consistent",
        "crossings": "auto",
        "controller": {"eps_deg": 1.0, "effort_limits": limits},
    }
    return {**scenario, **changes}


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The written five-bar's directory and its consistent plan's predicted peaks [N.m]."""
    directory = tmp_path_factory.mktemp("written")
    write_fivebar(directory / "written")
    file = scenario_file(directory, {"probe": fivebar_scenario([1e3, 1e3])})
    check = check_scenario(load_scenarios(file)["probe"], load_manipulator())
    return {"directory": directory, "peaks": check.peaks}


def run_plan(file: Path, sid: str, *options: str) -> tuple[int, str, str]:
    """rpr-plan as a process: (exit code, stdout, stderr)."""
    done = subprocess.run(
        [RPR_PLAN, "--scenario", sid, "--scenarios-file", str(file), *options],
        capture_output=True,
        text=True,
        timeout=300,
    )
    return done.returncode, done.stdout, done.stderr


def test_a_written_fivebar_plans_and_crosses_where_its_geometry_says(
    written: dict, tmp_path: Path
) -> None:
    """rpr-plan as a process: exit 0 within limits of twice the peaks, 1 below them."""
    peaks = written["peaks"]
    assert np.all(np.isfinite(peaks)) and np.all(peaks > 0.0)
    file = scenario_file(
        written["directory"],
        {
            "roomy": fivebar_scenario([float(v) for v in 2.0 * peaks]),
            "tight": fivebar_scenario([float(v) for v in 0.5 * peaks]),
        },
    )
    code, out, err = run_plan(file, "roomy", "--json", str(tmp_path / "plan.json"))
    assert code == EXIT_CONSISTENT, err
    lines = out.splitlines()
    assert (
        lines[1].startswith("mechanism: test_fivebar (")
        and "actuated qa1, qa2, task (x, y)" in (lines[1])
    )
    assert lines[2] == "path: line from (x, y) = (0.0000, 0.1200) m along 90.00 deg, L = 0.1000 m"
    assert f"crossing 1: s = {Y_CROSSING - Y0:.4f} m" in out and "(2.11)" in out
    assert lines[-1] == "verdict: consistent and within the effort limits"
    document = json.loads((tmp_path / "plan.json").read_text())
    (entry,) = document["scenarios"]
    (crossing,) = entry["crossings"]
    assert crossing["s"] == pytest.approx(Y_CROSSING - Y0, abs=1e-9)
    assert entry["mechanism"] == "test_fivebar"
    assert entry["effort_units"] == {"qa1": "N.m", "qa2": "N.m"}
    assert entry["distance_unit"] == "rad"
    assert list(entry["predicted_max_effort"]) == ["qa1", "qa2"]
    assert [abs(v) for v in entry["predicted_max_effort"].values()] == pytest.approx(peaks)
    assert entry["effort_limits"] == dict(zip(("qa1", "qa2"), 2.0 * peaks))
    singular = document["singular_point"]
    assert singular["s"] == pytest.approx(Y_CROSSING - Y0, abs=1e-9)
    assert list(singular["q"]) == ["qa1", "qp1", "qa2", "qp2"]
    code, out, _ = run_plan(file, "tight", "--plots", str(tmp_path / "figures"))
    assert code == EXIT_NOT
    reasons = out.splitlines()[
        out.splitlines().index("verdict: not ready to run as planned:") + 1 :
    ]
    assert [r.split(" peaks at ")[0] for r in reasons] == [
        "  - the predicted qa1",
        "  - the predicted qa2",
    ]
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == [
        "plan-tight-efforts.png",
        "plan-tight-path.png",
        "plan-tight-time-law.png",
    ]


def test_a_written_fivebar_runs_through_rpr_sim_across_its_singularity(
    written: dict, tmp_path: Path
) -> None:
    """rpr-sim as a process on the same description: it crosses with the predicted efforts.

    The run starts on the path at rest, with the controller's exact model and no noise, so it
    tracks the plan to well under a millimetre: its peak efforts equal the predicted ones to a
    few percent (the tracking error of the first milliseconds moves them slightly), the signed
    measure of A along the recorded states changes sign once, and the columns are named by
    the description's joints (issue 21 item 6).
    """
    limits = [float(v) for v in 2.0 * written["peaks"]]
    file = scenario_file(written["directory"], {"roomy": fivebar_scenario(limits)})
    series, result = tmp_path / "run.csv", tmp_path / "run.json"
    done = subprocess.run(
        [RPR_SIM, "--scenario", "roomy", "--scenarios-file", str(file), "--quiet"]
        + ["--timeseries", str(series), "--json", str(result)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    header = series.read_text().splitlines()[0].split(",")
    joints = ["qa1", "qp1", "qa2", "qp2"]
    assert header == [
        "t",
        *joints,
        *(f"{j}_rate" for j in joints),
        "qa1_effort",
        "qa2_effort",
        "e_x",
        "e_y",
        "mode",
    ]
    rows = np.loadtxt(series, delimiter=",", skiprows=1)
    efforts = rows[:, 9:11]
    assert np.max(np.abs(efforts), axis=0) == pytest.approx(written["peaks"], rel=0.05)
    assert np.max(np.abs(rows[20:, 11:13])) < 0.5e-3  # m, after the start's transient
    mechanism = load_scenarios(file, chosen="roomy")["roomy"].mechanism
    measure, _ = signed_singularity_measure(mechanism, rows[:, 1:5], rows[:, 5:9])
    assert np.count_nonzero(np.diff(np.sign(measure)) != 0) == 1
    (entry,) = json.loads(result.read_text())["scenarios"]
    (crossing,) = entry["crossings"]
    assert crossing["s"] == pytest.approx(Y_CROSSING - Y0, abs=1e-9)


def test_the_cubic_law_without_switching_predicts_far_larger_efforts(
    written: dict, capsys: pytest.CaptureFixture
) -> None:
    """The same path: the consistent plan within 2x its peaks, the cubic over 100x them."""
    limits = [float(v) for v in 2.0 * written["peaks"]]
    cubic = fivebar_scenario(limits, trajectory="cubic")
    cubic["controller"] = {**cubic["controller"], "switching": False}
    del cubic["crossings"]
    file = scenario_file(written["directory"], {"cubic": cubic})
    assert main(["--scenario", "cubic", "--scenarios-file", str(file)]) == EXIT_NOT
    out = capsys.readouterr().out
    assert "(INCONSISTENT)" in out
    check = check_scenario(load_scenarios(file)["cubic"], load_manipulator())
    assert np.all(check.peaks > 100.0 * written["peaks"]), check.peaks / written["peaks"]


def test_the_2rpr_through_the_engine_predicts_the_hand_derived_efforts(tmp_path: Path) -> None:
    """``mechanism: 2rpr`` on the thesis' line against scenario 1 (module docstring)."""
    shipped = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    line = dict(shipped["defaults"]["path"])
    line["yaw_deg"] = line.pop("theta3_deg")
    engine = {
        "mechanism": "2rpr",
        "path": line,
        "t_d": 0.62,
        "v_d": 1.7,
        "controller": {"eps_deg": 0.5, "effort_limits": [250.0, 300.0, 300.0]},
    }
    file = scenario_file(tmp_path, {"1": shipped["scenarios"]["1"], "engine": engine})
    plant = load_manipulator()
    scenarios = load_scenarios(file, plant)
    hand, ours = (check_scenario(scenarios[sid], plant) for sid in ("1", "engine"))
    assert ours.effort_names == ("theta1", "zeta1", "zeta2")
    assert ours.effort_units == hand.effort_units == ("N.m", "N", "N")
    np.testing.assert_allclose(ours.predicted.efforts, hand.predicted.efforts, rtol=0, atol=1e-7)
    np.testing.assert_allclose(ours.peaks, hand.peaks, rtol=1e-8)
    np.testing.assert_array_equal(ours.peak_times, hand.peak_times)
    np.testing.assert_array_equal(ours.predicted.mode, hand.predicted.mode)
    assert ours.ok and hand.ok


# The shipped mechanisms' scenarios of the design (docs/mechanism-scenarios.yaml of i21-design).
SHIPPED = {
    "fivebar-line": {
        "mechanism": "fivebar",
        "duration": 0.4,
        "path": {"type": "line", "x0": 0.015, "y0": 0.068, "direction_deg": 100.0, "length": 0.08},
        "trajectory": "consistent",
        "crossings": "auto",
        "controller": {"eps_deg": 1.0, "effort_limits": [0.3, 0.22]},
    },
    "3rpr-line": {
        "mechanism": "3rpr",
        "duration": 0.6,
        "path": {
            "type": "line",
            "x0": -0.06,
            "y0": 0.03,
            "direction_deg": -30.0,
            "length": 0.15,
            "yaw_deg": -9.0,
            "yaw_end_deg": 30.0,
        },
        "trajectory": "consistent",
        "crossings": "auto",
        "controller": {"eps": 0.02, "effort_limits": [67.0, 41.0, 45.0]},
    },
}


@pytest.mark.parametrize(
    ("sid", "names", "unit"),
    [("fivebar-line", ("qa1", "qa2"), "N.m"), ("3rpr-line", ("rho1", "rho2", "rho3"), "N")],
)
def test_the_shipped_mechanisms_plan_with_finite_peaks(
    sid: str, names: tuple[str, ...], unit: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    file = scenario_file(tmp_path, {sid: SHIPPED[sid]})
    document = tmp_path / "plan.json"
    assert main(["--scenario", sid, "--scenarios-file", str(file), "--json", str(document)]) == 0
    out = capsys.readouterr().out
    for name in names:
        assert f"  peak |{name}| = " in out and f" {unit} at t = " in out
    (entry,) = json.loads(document.read_text())["scenarios"]
    assert len(entry["crossings"]) == 1 and entry["consistent"]
    peaks = entry["predicted_max_effort"]
    assert list(peaks) == list(names) and all(math.isfinite(v) for v in peaks.values())
    assert entry["predicted_modified_steps"] > 0


FIVEBAR_URDF = (MECHANISMS / "fivebar" / "robot.urdf").read_text()
FIVEBAR_YAML = (MECHANISMS / "fivebar" / "robot.yaml").read_text()
SHIPPED_LINE = SHIPPED["fivebar-line"]
THESIS_YAW = math.radians(320.0)
TYPE_ONE_START = {  # the 2-RPR's leg 1 of length 1e-12 m: B on A (|Gamma| ~ zeta1)
    "mechanism": "2rpr",
    "path": {
        "type": "line",
        "x0": 0.2 * math.cos(THESIS_YAW) - 1e-12,
        "y0": 0.2 * math.sin(THESIS_YAW),
        "direction_deg": 200.0,
        "length": 0.2,
        "yaw_deg": 320.0,
    },
    "crossings": "auto",
    "controller": {"eps_deg": 0.5, "effort_limits": [250.0, 300.0, 300.0]},
}
IN_M = {"mechanism": "m"}
"""The scenario's mechanism is the broken copy of the five-bar, in the directory m."""
BAD = {
    "missing robot.yaml": (None, None, IN_M, r"m/robot\.yaml: does not exist"),
    "unknown frame in closed_loop": (
        None,
        FIVEBAR_YAML.replace("[[tip1, tip2]]", "[[tip1, tip3]]"),
        IN_M,
        "'tip3' is not a frame",
    ),
    "same-branch closure": (
        None,
        FIVEBAR_YAML.replace("[[tip1, tip2]]", "[[distal1, tip1]]"),
        IN_M,
        "on the same branch",
    ),
    "non-planar joint": (
        FIVEBAR_URDF.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 1 0"/>', 2).replace(
            '<axis xyz="0 1 0"/>', '<axis xyz="0 0 1"/>', 1
        ),
        None,
        IN_M,
        "only planar mechanisms are supported",
    ),
    "wrong name_mot count": (
        None,
        FIVEBAR_YAML.replace("[qa1, qa2]", "[qa1]"),
        IN_M,
        r"name_mot lists 1 actuated joints but the task has 2 coordinates \(x, y\)",
    ),
    "home that does not close": (
        FIVEBAR_URDF.replace('xyz="0.059 0 0"', 'xyz="1.059 0 0"'),
        None,
        IN_M,
        r"the loop does not close near home \(\|phi\| = ",
    ),
    "start at a Type-I singularity": (
        None,
        None,
        TYPE_ONE_START,
        r"path: the path starts at an inverse-kinematic \(Type I\) singularity of the mechanism "
        r"'rpr_2rpr' \(s = 0 m, pose \(x, y, yaw\) = ",
    ),
    "path leaving the workspace": (
        None,
        None,
        {"path": {**SHIPPED_LINE["path"], "length": 0.3}},
        r"path: the path leaves the workspace of the mechanism 'fivebar' at s = 0\.\d+ m of "
        r"0\.300000 m",
    ),
}


@pytest.mark.parametrize("case", BAD)
def test_a_bad_description_or_scenario_is_one_sentence_and_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    urdf, robot_yaml, changes, pattern = BAD[case]
    directory = tmp_path / "m"
    shutil.copytree(MECHANISMS / "fivebar", directory)
    if urdf is not None:
        (directory / "robot.urdf").write_text(urdf)
    if robot_yaml is not None:
        (directory / "robot.yaml").write_text(robot_yaml)
    if case == "missing robot.yaml":
        (directory / "robot.yaml").unlink()
    file = scenario_file(tmp_path, {"bad": {**SHIPPED_LINE, **changes}})
    assert main(["--scenario", "bad", "--scenarios-file", str(file)]) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert captured.out == ""
    *progress, error = captured.err.splitlines()  # the engine's notes: deriving a description
    assert all(line.startswith(("deriving the equations of", "derived ")) for line in progress)
    assert error.startswith(f"rpr-plan: error: {file} (scenario bad): ")
    assert re.search(pattern, error), error
