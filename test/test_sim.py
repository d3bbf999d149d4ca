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


def test_path_without_crossing_runs_and_prints_no_thesis_values(tmp_path: Path, capsys) -> None:
    out_json = tmp_path / "r.json"
    assert main(["--scenario", "arc-no-crossing", "--json", str(out_json)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("The path never crosses the drive singularity")
    assert "arc-no-crossing: the run never entered a neighbourhood of the singularity" in printed
    assert "thesis" not in printed and "Table 9" not in printed and "Table 2" not in printed
    doc = json.loads(out_json.read_text())
    assert doc["singular_point"] is None
    (entry,) = doc["scenarios"]
    assert entry["crossings"] == [] and entry["t_onset"] is None
    assert entry["effort_at_singularity"] is None and entry["jump_onset_per_crossing"] == []


def test_several_crossings_in_the_json_and_the_tables(tmp_path: Path, capsys) -> None:
    out_json = tmp_path / "r.json"
    assert main(["--scenario", "all", "--json", str(out_json), "--quiet"]) == 0
    doc = json.loads(out_json.read_text())
    entries = {e["id"]: e for e in doc["scenarios"]}
    arc = entries["arc-two-crossings"]
    assert [set(c) for c in arc["crossings"]] == [
        {"s", "t", "v", "a", "a_required", "residual"}
    ] * 2
    assert all(c["residual"] < 1e-9 for c in arc["crossings"])
    assert len(arc["jump_onset_per_crossing"]) == 2
    assert arc["jump_onset"] == arc["jump_onset_per_crossing"][0]
    # The thesis' scenarios: one crossing, the same figures as before the lists.
    assert entries["5"]["jump_onset_per_crossing"] == [entries["5"]["jump_onset"]]
    assert entries["inconsistent"]["crossings"][0]["residual"] > 0.5
    assert main(["--scenario", "all"]) == 0
    printed = capsys.readouterr().out
    # The thesis' tables for 1-12 first, the others per crossing after them.
    thesis_table, own_table = printed.index("Table 2: "), printed.index("per crossing - zoh")
    assert thesis_table < printed.index("      12   ") < own_table
    assert "arc-two-crossings  #2 (s = 1.3104 m, t = 0.698 s)" in printed


def test_an_inconsistent_switching_scenario_runs_with_a_warning(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    import yaml

    from rpr_analysis import run
    from rpr_analysis.scenarios import config_dir

    data = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    data["scenarios"]["inconsistent"]["controller"]["switching"] = True
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["--scenario", "inconsistent", "--scenarios-file", str(path), "--quiet"]) == 0
    warning = capsys.readouterr().err.strip().splitlines()[0]
    assert warning.startswith(
        "rpr-sim: warning: scenario inconsistent: the cubic motion is inconsistent at crossing 1 "
        "(s = 0.6618 m, t = 0.461 s): a = 0.707 m/s^2 where (4.107) needs 10.67 m/s^2"
    )

    def execute(*_args, **_kwargs):
        raise run.RunError("stopped before the nodes")

    monkeypatch.setattr(run, "execute", execute)
    bag = tmp_path / "bag"
    args = ["--scenario", "inconsistent", "--scenarios-file", str(path), "--bag", str(bag)]
    assert run.main(args) == 1
    err = capsys.readouterr().err
    assert "rpr-run: warning: scenario inconsistent: the cubic motion is inconsistent" in err
    # Switching off (the thesis' Figures 8-14): no warning.
    assert main(["--scenario", "inconsistent", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
