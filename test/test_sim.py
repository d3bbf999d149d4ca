"""rpr-sim from the command line: tables, JSON schema, CSV, figures, errors."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from rpr_analysis.offline import CSV_COLUMNS
from rpr_analysis.sim import main

SCENARIO_KEYS = {
    "id",
    "sampling",
    "trajectory",
    "t_onset",
    "t_exit",
    "t_singular",
    "ss_error_before",
    "max_error_inside",
    "max_error_after",
    "ss_error_after",
    "max_effort",
    "jump_onset",
    "jump_exit",
    "effort_at_singularity",
    "saturated_steps",
    "max_abs_error_after_0_3s",
}


def test_one_scenario_prints_tables_and_writes_json_csv_and_figures(tmp_path: Path, capsys) -> None:
    out_json, out_csv, plots = tmp_path / "r.json", tmp_path / "ts.csv", tmp_path / "plots"
    assert (
        main(
            [
                "--scenario",
                "5",
                "--json",
                str(out_json),
                "--timeseries",
                str(out_csv),
                "--plots",
                str(plots),
                "--markdown",
                str(tmp_path / "t.md"),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "Table 2: Steady-state errors before the neighbourhood" in printed
    assert "-0.4538" in printed  # the thesis' value printed beside ours
    doc = json.loads(out_json.read_text())
    sp = doc["singular_point"]
    assert set(sp) == {"s", "t", "q", "qd", "qdd", "a_P", "coefficients"}
    assert round(sp["s"], 4) == 0.6618 and sp["t"] == 0.62 and len(sp["coefficients"]) == 5
    (entry,) = doc["scenarios"]
    assert SCENARIO_KEYS <= set(entry) and entry["id"] == "5" and entry["sampling"] == "zoh"
    rows = list(csv.reader(out_csv.open()))
    assert tuple(rows[0]) == CSV_COLUMNS and len(rows) == 1002
    assert float(rows[1][0]) == 0.0 and float(rows[-1][0]) == pytest.approx(1.0)
    assert {r[-1] for r in rows[1:]} == {"0", "1"}
    for name in ("scenario-5.png", "time-laws.png"):
        data = (plots / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert "| scenario |" in (tmp_path / "t.md").read_text()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenario", "13"], "unknown scenario '13'"),
        (["--scenario", "all", "--timeseries", "x.csv"], "--timeseries needs a single --scenario"),
        (["--scenario", "1", "--scenarios-file", "/nonexistent.yaml"], "cannot be read"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(argv, message, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_console_script_help_and_bad_sampling() -> None:
    exe = Path(sys.executable).with_name("rpr-sim")
    done = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "--sampling" in done.stdout
    done = subprocess.run(
        [str(exe), "--scenario", "1", "--sampling", "fast"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "invalid choice: 'fast'" in done.stderr
