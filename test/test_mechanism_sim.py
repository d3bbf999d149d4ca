"""rpr-sim on a mechanism's scenarios: the 2-RPR through the engine, the five-bar, the 3-RPR.

- Table 1's scenarios 1..12 written with ``mechanism: 2rpr`` (the shipped scenarios' path,
  start, timing and settings in the mechanism format) run through ``rpr-sim --scenario all``
  (one batch of twelve through rpr_analysis.mechanism_offline) reproduce the figures of
  the hand-derived path (rpr_analysis.sim on the shipped scenarios): the crossing (s, t, v,
  a) to 1e-9 relative, the onset, exit and singular sample times and the modified-law steps
  exactly, Tables 2-5 within 1e-7 mm / deg and Tables 6-9 within 1e-6 N.m / N.  Why these
  tolerances: the runs are the same equations evaluated differently (the engine's generated
  kernels against the hand-derived model, 1e-13 relative at a state, test_mechanism_engine)
  and the closed loop on the thesis' 1 s line does not let the differences grow.  Measured
  over the twelve runs: errors 9e-12 mm / deg, efforts 7e-9 N.m / N (of peaks up to
  1486 N.m: 5e-12 relative; the largest near the crossing, where the regular law's
  efforts grow as 1 / distance), crossings 7e-16 relative; margins of 1e4, 140 and 1e6.
  A chaotic growth after a crossing is possible on a long arc with two crossings (issue
  21, item 7: e-fold every 0.05 s), not on this line.
- A five-bar and a 3-RPR crossing scenario (docs/mechanism-scenarios.yaml of the design)
  written in the test run through ``rpr-sim`` (main): exit 0, the JSON's figures keyed by
  the mechanism's names with their units (N.m for revolute, N for prismatic actuators; the
  3-RPR's distance unitless), the signed measure of |A| of the time series' states changes
  sign once, the position error after the neighbourhood below 0.5 mm, the CSV's columns
  those of issue 21 item 6; the printed summary names the coordinates and actuators.
- ``--set`` changes a mechanism's run (omega0, eps_deg with a singularity_angle) and refuses
  eps_deg for a unitless distance.
- compute_metrics and named_figures on a series made by hand (3 efforts, 2 task
  coordinates, a unitless distance): the figures at the samples they name, keyed by name.
- The options that do not apply to a mechanism and a ``--noise-std`` of another count than
  2 m (10 for the hand-derived 2-RPR) are one sentence and exit 2; 2 m values run.

The mechanisms' kernels are derived and compiled once per test session, in the cache
test_mechanism_offline and test_compiled_kernels use.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis.mechanism_offline import MechanismTimeSeries
from rpr_analysis.metrics import ReportColumns, compute_metrics, named_figures
from rpr_analysis.scenarios import load_manipulator, load_scenarios
from rpr_analysis.sim import main, run_batches, scenario_result
from rpr_analysis.tables import format_crossing_tables
from rpr_control.law import MODIFIED
from rpr_mechanism import load_mechanism
from rpr_mechanism.mechanism import signed_singularity_measure
from rpr_plant.model import MODEL_ERROR_PARAMETERS

MECHANISMS = Path(__file__).resolve().parents[1] / "config" / "mechanisms"
TABLE_1 = [str(i) for i in range(1, 13)]
HAND_START = (1.0439, 1.1960, 1.7023, 0.7729, 5.5501)
"""config/scenarios.yaml's initial_q: theta1, zeta1, theta2, zeta2, theta3 [rad, m]."""

ERROR_KEYS = ("ss_error_before", "max_error_inside", "max_error_after", "ss_error_after")
EFFORT_KEYS = ("max_effort", "jump_onset", "jump_exit", "effort_at_singularity")
ERROR_NAMES = ("e_x", "e_y", "e_yaw")
EFFORT_NAMES = ("theta1_effort", "zeta1_effort", "zeta2_effort")
ERROR_TOLERANCE = 1e-7
"""mm and deg: the measured differences are 9e-12 (see the module docstring)."""
EFFORT_TOLERANCE = 1e-6
"""N.m and N: the measured differences are 7e-9 (see the module docstring)."""

FIVEBAR_LINE = {
    "mechanism": "fivebar",
    "duration": 0.4,
    "dt": 0.001,
    "mass_scale": 1.0,
    "path": {"type": "line", "x0": 0.015, "y0": 0.068, "direction_deg": 100.0, "length": 0.08},
    "trajectory": "consistent",
    "crossings": "auto",
    "controller": {
        "controller_type": "PD",
        "omega0": 30.0,
        "eps_deg": 1.0,
        "switching": True,
        "saturate": False,
        "effort_limits": [0.3, 0.22],
    },
}
THREE_RPR_LINE = {
    "mechanism": "3rpr",
    "duration": 0.6,
    "dt": 0.001,
    "mass_scale": 1.0,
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
    "controller": {
        "controller_type": "PD",
        "omega0": 30.0,
        "eps": 0.02,
        "switching": True,
        "saturate": False,
        "effort_limits": [67.0, 41.0, 45.0],
    },
}


def table_1_file(directory: Path) -> Path:
    """Table 1's scenarios 1..12 as config/scenarios.yaml has them, with ``mechanism: 2rpr``."""
    theta1, zeta1, theta2, zeta2, theta3 = HAND_START
    base = {
        "mechanism": "2rpr",
        "path": {"x0": 0.8, "y0": 0.916, "direction_deg": 200.0, "length": 1.5, "yaw_deg": 320.0},
        "initial_q": {
            "theta1": theta1,
            "zeta1": zeta1,
            "theta3_minus_theta1": theta3 - theta1,
            "theta2": theta2,
            "zeta2": zeta2,
        },
        "t_d": 0.62,
        "v_d": 1.7,
    }
    settings = [
        (mass, kind, omega0, eps)
        for mass, kind in ((1.0, "PD"), (0.95, "PD"), (0.95, "PID"))
        for eps in (0.5, 1.0)
        for omega0 in (30.0, 50.0)
    ]
    scenarios = {}
    for sid, (mass, kind, omega0, eps) in zip(TABLE_1, settings):
        controller = {"controller_type": kind, "omega0": omega0, "eps_deg": eps}
        controller["effort_limits"] = [250.0, 300.0, 300.0]
        scenarios[sid] = {**base, "mass_scale": mass, "controller": controller}
    defaults = {
        "duration": 1.0,
        "dt": 0.001,
        "trajectory": "consistent",
        "mass_scale": 1.0,
        "controller": {"switching": True, "saturate": False},
    }
    path = directory / "table1-2rpr.yaml"
    path.write_text(yaml.safe_dump({"defaults": defaults, "scenarios": scenarios}, sort_keys=False))
    return path


def test_table_1_through_the_engine_reproduces_the_hand_derived_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant = load_manipulator()
    shipped = load_scenarios(None, plant)
    chosen = {sid: shipped[sid] for sid in TABLE_1}
    runs = run_batches(chosen, plant, "zoh", quiet=True)
    hand = {sid: scenario_result(chosen[sid], plant, "zoh", runs[sid]) for sid in TABLE_1}
    out = tmp_path / "engine.json"
    argv = ["--scenarios-file", str(table_1_file(tmp_path)), "--scenario", "all"]
    assert main([*argv, "--json", str(out), "--quiet"]) == 0
    engine = {entry["id"]: entry for entry in json.loads(out.read_text())["scenarios"]}
    assert list(engine) == TABLE_1
    # The twelve runs differ, so settings given to the wrong scenario would fail.
    figures = {(h["modified_steps"], *np.round(h["ss_error_after"], 9)) for h in hand.values()}
    assert len(figures) == 12
    for sid in TABLE_1:
        ours, theirs = engine[sid], hand[sid]
        assert ours["mechanism"]["name"] == "rpr_2rpr" and ours["units"]["e_yaw"] == "deg"
        assert ours["units"]["zeta1_effort"] == "N" and ours["units"]["theta1_effort"] == "N.m"
        (c_ours,), (c_theirs,) = ours["crossings"], theirs["crossings"]
        for key in ("s", "t", "v", "a"):
            assert c_ours[key] == pytest.approx(c_theirs[key], rel=1e-9, abs=1e-12), (sid, key)
        for key in ("t_onset", "t_exit", "t_singular", "modified_steps", "saturated_steps"):
            assert ours[key] == theirs[key], (sid, key)
        assert ours["min_distance_deg"] == pytest.approx(theirs["min_distance_deg"], abs=1e-9)
        for keys, names, tolerance in (
            (ERROR_KEYS, ERROR_NAMES, ERROR_TOLERANCE),
            (EFFORT_KEYS, EFFORT_NAMES, EFFORT_TOLERANCE),
        ):
            for key in keys:
                assert list(ours[key]) == list(names), (sid, key)
                np.testing.assert_allclose(
                    [ours[key][n] for n in names],
                    theirs[key],
                    rtol=0,
                    atol=tolerance,
                    err_msg=f"scenario {sid}, {key}",
                )
    assert "warning" not in capsys.readouterr().err  # every crossing consistent


def mechanism_file(directory: Path) -> Path:
    path = directory / "mechanisms.yaml"
    scenarios = {"fivebar-line": FIVEBAR_LINE, "3rpr-line": THREE_RPR_LINE}
    path.write_text(yaml.safe_dump({"defaults": {}, "scenarios": scenarios}, sort_keys=False))
    return path


@pytest.mark.parametrize(
    "sid, name, errors, efforts, unit, distance",
    [
        ("fivebar-line", "fivebar", ("e_x", "e_y"), ("qa1_effort", "qa2_effort"), "N.m", "deg"),
        (
            "3rpr-line",
            "3rpr",
            ("e_x", "e_y", "e_yaw"),
            ("rho1_effort", "rho2_effort", "rho3_effort"),
            "N",
            "1",
        ),
    ],
)
def test_a_crossing_scenario_of_a_mechanism_runs_through_rpr_sim(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    sid: str,
    name: str,
    errors: tuple[str, ...],
    efforts: tuple[str, ...],
    unit: str,
    distance: str,
) -> None:
    out, series = tmp_path / "run.json", tmp_path / "run.csv"
    argv = ["--scenarios-file", str(mechanism_file(tmp_path)), "--scenario", sid]
    assert main([*argv, "--json", str(out), "--timeseries", str(series)]) == 0
    printed = capsys.readouterr().out
    mechanism = load_mechanism(MECHANISMS / name)
    (entry,) = json.loads(out.read_text())["scenarios"]
    assert entry["mechanism"] == {
        "name": mechanism.name,
        "directory": str(mechanism.description.directory),
    }
    assert entry["units"] == {
        **dict.fromkeys(efforts, unit),
        **{e: "deg" if e == "e_yaw" else "mm" for e in errors},
        "distance": distance,
    }
    eps_key = "eps_deg" if distance == "deg" else "eps"
    assert entry["law"][eps_key] == pytest.approx(1.0 if distance == "deg" else 0.02)
    assert list(entry["law"]["effort_limits"]) == list(mechanism.actuated_names)
    assert ("min_distance_deg" in entry) == (distance == "deg")
    (crossing,) = entry["crossings"]
    assert 0.0 < crossing["t"] < entry["duration"] and crossing["residual"] < 1e-9
    assert list(entry["max_effort"]) == list(efforts)
    assert list(entry["max_error_after"]) == list(errors)
    assert entry["modified_steps"] > 0 and entry["t_exit"] is not None
    after = [abs(entry["max_error_after"][e]) for e in errors if e != "e_yaw"]
    assert max(after) < 0.5  # mm
    # The time series: issue 21 item 6's columns, and |A| of its states changes sign once.
    rows = list(csv.reader(series.open()))
    joints = mechanism.joint_names
    assert rows[0] == [
        "t",
        *joints,
        *(f"{j}_rate" for j in joints),
        *efforts,
        *errors,
        "mode",
    ]
    values = np.array(rows[1:], dtype=float)
    assert len(values) == round(entry["duration"] / entry["dt"]) + 1
    q = values[:, 1 : 1 + len(joints)]
    measure, _ = signed_singularity_measure(mechanism, q, np.zeros_like(q))
    assert np.count_nonzero(np.diff(np.sign(measure))) == 1
    peaks = np.abs(values[:, 1 + 2 * len(joints) : 1 + 2 * len(joints) + len(efforts)]).max(0)
    np.testing.assert_allclose(peaks, [abs(entry["max_effort"][e]) for e in efforts], rtol=1e-12)
    # The printed summary and tables name the coordinates and the actuators.
    assert f"peak |{efforts[0]}| " in printed and f"{errors[-1]} [" in printed
    assert f"crossing #1: s = {crossing['s']:.6f} m" in printed
    if distance == "1":
        assert "(unitless)" in printed


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--markdown", "t.md"], "--markdown does not apply to a mechanism's scenario yet"),
        (
            ["--model-factors", *["1"] * len(MODEL_ERROR_PARAMETERS)],
            "--model-factors does not apply",
        ),
        (
            ["--noise-std", *["0.001"] * 10],
            "--noise-std has 10 values; scenario fivebar-line runs the mechanism 'fivebar' of "
            "m = 4 joints (qa1, qp1, qa2, qp2), which takes 2 m = 8",
        ),
    ],
)
def test_what_does_not_apply_to_a_mechanism_is_one_sentence_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    argv = ["--scenarios-file", str(mechanism_file(tmp_path)), "--scenario", "fivebar-line"]
    assert main([*argv, *extra]) == 2
    # Only the engine's lines of a first derivation (a cold cache) may precede the error.
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("rpr-sim")]
    assert line.startswith("rpr-sim: error: ") and message in line


def test_set_changes_a_mechanism_run_and_refuses_eps_deg_for_a_unitless_distance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    file = str(mechanism_file(tmp_path))
    laws, steps = [], []
    for extra in ([], ["--set", "omega0=45", "eps_deg=2"]):
        out = tmp_path / f"run{len(laws)}.json"
        argv = ["--scenarios-file", file, "--scenario", "fivebar-line", "--json", str(out)]
        assert main([*argv, *extra, "--quiet"]) == 0
        (entry,) = json.loads(out.read_text())["scenarios"]
        laws.append(entry["law"])
        steps.append(entry["modified_steps"])
    assert (laws[0]["omega0"], laws[1]["omega0"]) == (30.0, 45.0)
    assert laws[1]["eps_deg"] == pytest.approx(2.0) and steps[1] > steps[0]
    argv = ["--scenarios-file", file, "--scenario", "3rpr-line", "--set", "eps_deg=1"]
    assert main(argv) == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("rpr-sim")]
    assert "--set eps_deg: scenario 3rpr-line runs the mechanism 'three_rpr'" in line
    assert "no singularity_angle" in line


def test_a_hand_scenario_refuses_a_noise_count_other_than_ten(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["--scenario", "5", "--noise-std", "0.001", "0.001"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line == (
        "rpr-sim: error: --noise-std has 2 values; scenario 5 runs the hand-derived 2-RPR, "
        "which takes 10: theta1 zeta1 theta2 zeta2 theta3 [rad, m], then their rates [per s]"
    )


def test_noise_of_two_m_values_runs_and_changes_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--scenarios-file", str(mechanism_file(tmp_path)), "--scenario", "fivebar-line"]
    results = []
    for noise in ([], ["--noise-std", *["1e-5"] * 4, *["1e-4"] * 4, "--noise-seed", "3"]):
        out = tmp_path / f"run{len(results)}.json"
        assert main([*argv, *noise, "--json", str(out), "--quiet"]) == 0
        (entry,) = json.loads(out.read_text())["scenarios"]
        results.append(entry["ss_error_after"]["e_x"])
    assert results[0] != results[1] and all(math.isfinite(r) for r in results)


def test_the_figures_of_n_columns_by_name_on_a_series_made_by_hand() -> None:
    """compute_metrics and named_figures on 3 efforts, 2 task coordinates, a unitless distance."""
    k = np.arange(401)
    mode = np.where((k >= 100) & (k < 110), MODIFIED, 0).astype(np.int8)
    efforts = np.column_stack([np.sin(k / 50.0), -2.0 * np.cos(k / 70.0), 0.1 * k])
    error = np.column_stack([1e-6 * np.cos(k / 30.0), -2e-6 * np.ones(k.size)])
    distance = np.abs(k - 104.0) / 1000.0
    series = MechanismTimeSeries(
        t=k / 1000.0,
        q=np.zeros((k.size, 4)),
        qd=np.zeros((k.size, 4)),
        efforts=efforts,
        demanded=efforts,
        limited=np.zeros(efforts.shape, dtype=bool),
        error=error,
        mode=mode,
        distance=distance,
        joint_names=("a", "b", "c", "d"),
        actuated_names=("a", "b", "c"),
        task_names=("x", "y"),
    )
    columns = ReportColumns(
        efforts=("a_effort", "b_effort", "c_effort"),
        effort_units=("N.m", "N", "N"),
        errors=("e_x", "e_y"),
        error_units=("mm", "mm"),
        error_scale=(1e3, 1e3),
        distance_unit="1",
    )
    result = compute_metrics(series, [0.104], columns)
    assert (result["t_onset"], result["t_exit"], result["t_singular"]) == (0.1, 0.11, 0.104)
    assert result["min_distance"] == 0.0 and "min_distance_deg" not in result
    assert result["modified_steps"] == 10
    i = int(np.argmax(np.abs(efforts[:, 1])))
    assert result["max_effort"] == [
        efforts[np.argmax(np.abs(efforts[:, 0])), 0],
        efforts[i, 1],
        40.0,
    ]
    np.testing.assert_allclose(result["ss_error_before"], 1e3 * error[99], rtol=1e-15)
    np.testing.assert_allclose(result["jump_exit"], efforts[110] - efforts[109], rtol=1e-15)
    named = named_figures(result, columns)
    assert named["max_effort"] == dict(zip(columns.efforts, result["max_effort"]))
    assert list(named["ss_error_after"]) == ["e_x", "e_y"]
    np.testing.assert_allclose(
        list(named["ss_error_after"].values()), [1e-3 * math.cos(400 / 30.0), -2e-3], rtol=1e-15
    )
    assert named["max_error_after_per_crossing"] == [
        dict(zip(columns.errors, result["max_error_after"]))
    ]
    assert named["t_onset_per_crossing"] == [0.1] and named["modified_steps"] == 10
    lines = format_crossing_tables([{"id": "made", "crossings": [], **result}], "", columns)
    assert "a_effort [N.m]  b_effort [N]  c_effort [N]" in lines and "e_y [mm]" in lines
