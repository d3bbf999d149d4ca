"""rpr-plan: the validator's verdict, exit codes, JSON and figures; its predicted efforts.

References: the exit-code contract of the architecture (0 consistent and
within the limits, 1 not, 2 bad input), the thesis' inconsistent cubic
(residual of (4.107) ~0.93 at the crossing, the regular law unbounded
there), and for the predicted efforts the closed loop itself: a run that
starts on the path with the exact model tracks it to ~1e-4 mm (continuous
sampling), so its efforts are the ideal-tracking ones up to the feedback on
that error.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis.offline import simulate
from rpr_analysis.plan import EXIT_BAD_INPUT, EXIT_CONSISTENT, EXIT_NOT, main, predicted_efforts
from rpr_analysis.scenarios import config_dir, load_manipulator, load_scenario

RPR_PLAN = str(Path(sys.executable).with_name("rpr-plan"))


@pytest.mark.parametrize("sid", ["1", "5", "arc-two-crossings", "waypoints-rotating"])
def test_consistent_scenarios_pass(sid: str, capsys) -> None:
    assert main(["--scenario", sid]) == EXIT_CONSISTENT
    out = capsys.readouterr().out
    assert out.splitlines()[-1] == "verdict: consistent and within the effort limits"
    assert out.count("(consistent)") == {"arc-two-crossings": 2}.get(sid, 1)


def test_path_without_crossing_passes(capsys) -> None:
    assert main(["--scenario", "arc-no-crossing"]) == EXIT_CONSISTENT
    out = capsys.readouterr().out
    assert "crossings: none (the path never meets the drive singularity)" in out
    assert out.splitlines()[-1] == "verdict: consistent (no crossing) and within the effort limits"


def test_inconsistent_scenario_fails_with_one_line_per_reason(capsys) -> None:
    assert main(["--scenario", "inconsistent"]) == EXIT_NOT
    lines = capsys.readouterr().out.splitlines()
    assert lines[3].startswith(
        "crossing 1: s = 0.6618 m, t = 0.4607 s, v = 2.2361 m/s, a required 10.6726 m/s^2, "
        "planned 0.7070 m/s^2, residual of (4.107) 9.34e-01 (INCONSISTENT)"
    )
    reasons = lines[lines.index("verdict: not ready to run as planned:") + 1 :]
    assert len(reasons) == 4
    assert reasons[0].startswith("  - crossing 1 (s = 0.6618 m, t = 0.4607 s) is inconsistent")
    for reason, name in zip(reasons[1:], ("T1", "F1", "F2")):
        assert (
            reason.startswith(f"  - the predicted {name} peaks at ") and "over its limit" in reason
        )


def test_within_limits_is_checked_apart_from_consistency(tmp_path: Path, capsys) -> None:
    # Scenario 1 with a limit below its (consistent) motion's needs: exit 1, one reason.
    data = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    data["scenarios"]["1"]["controller"]["effort_limits"] = [100.0, 300.0, 300.0]
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["--scenario", "1", "--scenarios-file", str(path)]) == EXIT_NOT
    out = capsys.readouterr().out
    assert "(consistent)" in out and "limit 100 N.m: OVER" in out
    (reason,) = out.split("verdict: not ready to run as planned:\n")[1].splitlines()
    assert reason.startswith("  - the predicted T1 peaks at 178.7 N.m at t = 0.000 s")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--scenario", "13"], "unknown scenario '13'"),
        (["--scenario", "1", "--scenarios-file", "/nonexistent.yaml"], "cannot be read"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv: list[str], message: str, capsys) -> None:
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.startswith("rpr-plan: error: ") and message in err and "\n" not in err


def test_malformed_scenario_exits_2_from_the_console_script(tmp_path: Path) -> None:
    data = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    data["scenarios"]["arc-two-crossings"]["crossings"] = [{"t": 0.3, "v": 2.0}]
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    done = subprocess.run(
        [RPR_PLAN, "--scenario", "arc-two-crossings", "--scenarios-file", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == EXIT_BAD_INPUT and done.stdout == ""
    err = done.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "(scenario arc-two-crossings): crossings: 1 crossing(s) given, but the path" in err
    done = subprocess.run([RPR_PLAN, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "Exit codes: 0 consistent" in done.stdout


def test_json_and_figures(tmp_path: Path, capsys) -> None:
    out, plots = tmp_path / "plan.json", tmp_path / "plots"
    argv = ["--scenario", "arc-two-crossings", "--json", str(out), "--plots", str(plots)]
    assert main(argv) == EXIT_CONSISTENT
    doc = json.loads(out.read_text())
    assert set(doc) == {"singular_point", "scenarios"}
    assert round(doc["singular_point"]["s"], 4) == 0.3651
    assert doc["singular_point"]["coefficients"] is None  # a piecewise law
    (entry,) = doc["scenarios"]
    assert entry["id"] == "arc-two-crossings" and entry["kind"] == "local" and entry["chosen"]
    assert [round(c["s"], 4) for c in entry["crossings"]] == [0.3651, 1.3104]
    assert all(c["residual"] < 1e-9 for c in entry["crossings"])
    assert entry["consistent"] and entry["within_limits"] and entry["reasons"] == []
    assert entry["effort_limits"] == [250.0, 300.0, 300.0]
    assert entry["predicted_modified_steps"] > 0
    for name in ("path", "time-law", "efforts"):
        data = (plots / f"plan-arc-two-crossings-{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
    assert main(["--scenario", "arc-no-crossing", "--json", str(out)]) == EXIT_CONSISTENT
    assert json.loads(out.read_text())["singular_point"] is None
    capsys.readouterr()


@pytest.mark.parametrize("sid", ["arc-two-crossings", "waypoints-rotating", "arc-no-crossing"])
def test_predicted_efforts_are_those_of_a_closed_loop_that_tracks_ideally(sid: str) -> None:
    # Exact model, start on the path, continuous sampling: errors ~1e-7 m and ~1e-6 m/s, whose
    # feedback (C1 = 60 1/s, C2 = 900 1/s^2, and the modified law's jerk term) moves the
    # efforts by < 0.1 N.m / N; the modes are the same at every step.
    plant = load_manipulator()
    scenario = load_scenario(sid)
    run = simulate(scenario, plant, "continuous")
    predicted = predicted_efforts(scenario, plant)
    np.testing.assert_array_equal(predicted.t, run.t)
    np.testing.assert_array_equal(predicted.mode, run.mode)
    np.testing.assert_allclose(predicted.efforts, run.efforts, rtol=0, atol=0.1)


def test_predicted_regular_law_is_unbounded_at_an_inconsistent_crossing() -> None:
    predicted = predicted_efforts(load_scenario("inconsistent"), load_manipulator())
    peaks, times = predicted.peaks()
    assert np.all(peaks > 5000.0) and np.all(np.abs(times - 0.461) <= 0.001)
    assert not predicted.mode.any()  # switching off: the regular law throughout
