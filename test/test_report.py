"""rpr-report: the reference bag against the offline engine, figures, markdown, bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support import run_messages, write_bag

from rpr_analysis import plots, report, sim
from rpr_analysis.bagio import read_bag
from rpr_analysis.metrics import LATE_WINDOW_START_NS, compute_metrics, sample_times_ns
from rpr_analysis.offline import simulate
from rpr_analysis.scenarios import load_manipulator, load_scenario, recording_metadata

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "bags" / "reference" / "scenario-5"
RPR_REPORT = str(Path(sys.executable).with_name("rpr-report"))


def test_reference_bag_is_small_and_complete() -> None:
    size = sum(f.stat().st_size for f in REFERENCE.iterdir())
    assert size < 2_000_000
    assert {f.name for f in REFERENCE.iterdir()} == {"metadata.yaml", "scenario-5.mcap"}


def _assert_same_metrics(recorded: dict, fresh: dict) -> None:
    """Every figure of compute_metrics agrees to 1e-9 (mm, deg, N.m, N, s); counts exactly.

    The lockstep run equals the offline zoh run to round-off (~1e-12 here), so
    1e-9 leaves margin for it and still catches one sample more or less in a
    window (0.027605 against 0.027584 deg was the "after 0.3 s" boundary sample).
    """
    assert set(fresh) <= set(recorded), set(fresh) - set(recorded)
    for key, value in fresh.items():
        if value is None or isinstance(value, int):
            assert recorded[key] == value, key
        else:
            np.testing.assert_allclose(recorded[key], value, rtol=0, atol=1e-9, err_msg=key)


def test_report_of_the_reference_bag_equals_a_fresh_offline_run(tmp_path: Path, capsys) -> None:
    """A change in the physics or the law shows up here: the bag was recorded by rpr-run."""
    out = tmp_path / "report.json"
    assert report.main([str(REFERENCE), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "T2 steady-state errors before the neighbourhood" in printed and "(-0.4538)" in printed
    doc = json.loads(out.read_text())
    (entry,) = doc["scenarios"]
    assert entry["id"] == "5" and entry["mode"] == "lockstep"
    _assert_same_metrics(entry, compute_metrics(simulate(load_scenario("5"), load_manipulator())))
    assert doc["singular_point"]["a_P"] == pytest.approx(10.7488, abs=1e-4)


def test_bag_and_offline_run_select_the_same_samples_after_0_3_s() -> None:
    """Item 8 of issue 12: "after 0.3 s" means t >= 0.3 s, the same samples from a bag or offline.

    The bag's t is stamp * 1e-9, the offline t is k dt: their floats differ in
    the last bit at the boundary sample t = 0.3 s, their nanoseconds do not.
    """
    recorded = read_bag(REFERENCE).series
    fresh = simulate(load_scenario("5"), load_manipulator(), "zoh")
    assert recorded.t[300] != fresh.t[300]  # 0.30000000000000004 against 0.3: why ns are used
    np.testing.assert_array_equal(sample_times_ns(recorded.t), sample_times_ns(fresh.t))
    assert np.flatnonzero(sample_times_ns(fresh.t) >= LATE_WINDOW_START_NS)[0] == 300
    _assert_same_metrics(compute_metrics(recorded), compute_metrics(fresh))


def test_figures_and_markdown_for_several_bags(tmp_path: Path) -> None:
    other = tmp_path / "scenario-7"
    series = simulate(load_scenario("7"), load_manipulator(), "zoh")
    write_bag(other, run_messages(series, load_manipulator()))
    plot_dir, md = tmp_path / "plots", tmp_path / "out" / "report.md"
    md.parent.mkdir()  # --markdown creates no directory; --plots creates its own
    done = subprocess.run(
        [RPR_REPORT, str(REFERENCE), str(other), "--plots", str(plot_dir), "--markdown", str(md)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in plot_dir.iterdir())
    assert names == ["overlay.png", "scenario-5.png", "scenario-7.png"]
    for name in names:
        data = (plot_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
    text = md.read_text()
    assert text.count("### Table 2") == 2 and "overlay.png" in text
    for line in text.splitlines():
        if line.startswith("!["):
            target = line[line.index("(") + 1 : line.rindex(")")]
            assert (md.parent / target).is_file(), target


def test_bags_and_offline_runs_share_the_figure_function(tmp_path: Path, monkeypatch) -> None:
    assert report.scenario_figure is plots.scenario_figure
    # rpr-sim imports the figures only to draw: it must draw with the same function.
    drawn = []
    monkeypatch.setattr(
        plots, "scenario_figure", lambda run, title, path, limits: drawn.append(run)
    )
    monkeypatch.setattr(plots, "time_law_figure", lambda motions, crossings, path: path)
    scenario, run = load_scenario("5"), object()
    sim.write_figures(load_manipulator(), {"5": scenario}, {"5": run}, "zoh", tmp_path, scenario)
    assert drawn == [run]


def _bag_of(tmp_path: Path, sid: str) -> Path:
    """A bag of an offline zoh run of scenario ``sid``, with the custom_data rpr-run writes."""
    plant = load_manipulator()
    scenario = load_scenario(sid)
    bag = tmp_path / sid
    custom = {"scenario": sid, "mode": "lockstep", **recording_metadata(scenario, plant)}
    write_bag(bag, run_messages(simulate(scenario, plant, "zoh"), plant), custom=custom)
    return bag


def test_inconsistent_run_without_switching_says_it_never_entered(tmp_path: Path) -> None:
    bag = _bag_of(tmp_path, "inconsistent")
    done = subprocess.run([RPR_REPORT, str(bag)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "the run never entered a neighbourhood of the singularity" in done.stdout
    assert "T2 " not in done.stdout and "T6 maximum control torque and forces" in done.stdout
    assert "T5 final errors" in done.stdout and "after the neighbourhood" not in done.stdout
    # Its path crosses: the effort at the singularity is the blow-up (no thesis value for it).
    assert "T9 torque and forces at the singularity" in done.stdout
    assert "thesis values" not in done.stdout


def test_path_without_crossing_reports_no_singular_figures(tmp_path: Path) -> None:
    bag = _bag_of(tmp_path, "arc-no-crossing")
    out = tmp_path / "r.json"
    md = tmp_path / "r.md"
    done = subprocess.run(
        [RPR_REPORT, str(bag), "--json", str(out), "--markdown", str(md)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "the run never entered a neighbourhood of the singularity" in done.stdout
    for absent in ("T9", "T2 ", "after the neighbourhood", "thesis"):
        assert absent not in done.stdout, absent
    doc = json.loads(out.read_text())
    assert doc["singular_point"] is None
    (entry,) = doc["scenarios"]
    assert entry["effort_at_singularity"] is None and entry["t_onset"] is None
    assert entry["effort_at_singularity_per_crossing"] == []
    assert "The run never entered a neighbourhood of the singularity" in md.read_text()


def test_two_crossings_are_reported_one_by_one(tmp_path: Path) -> None:
    bag = _bag_of(tmp_path, "arc-two-crossings")
    out = tmp_path / "r.json"
    done = subprocess.run(
        [RPR_REPORT, str(bag), "--json", str(out)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    (entry,) = json.loads(out.read_text())["scenarios"]
    offline = simulate(load_scenario("arc-two-crossings"), load_manipulator(), "zoh")
    plan = load_scenario("arc-two-crossings").plan(load_manipulator())
    fresh = compute_metrics(offline, [c.t for c in plan.crossings])
    for key in ("jump_onset", "jump_exit", "effort_at_singularity", "max_error_inside"):
        values = entry[f"{key}_per_crossing"]
        assert len(values) == 2 and values[0] == entry[key]
        np.testing.assert_allclose(values, fresh[f"{key}_per_crossing"], rtol=0, atol=1e-9)
    assert done.stdout.count("crossing #1: T7 ") == 1 and "crossing #2: T9 " in done.stdout


def _truncated(tmp_path: Path) -> Path:
    bag = tmp_path / "truncated"
    shutil.copytree(REFERENCE, bag)
    mcap = bag / "scenario-5.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    return bag


def _without_commands(tmp_path: Path) -> Path:
    bag = tmp_path / "no-commands"
    series = simulate(load_scenario("1"), load_manipulator(), "zoh")
    write_bag(
        bag,
        run_messages(series, load_manipulator()),
        topics=("/joint_states", "/clock", "/controller/tracking_error", "/diagnostics"),
    )
    return bag


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda tmp: tmp / "missing", "does not exist"),
        (lambda tmp: (tmp / "plain").mkdir() or tmp / "plain", "not a rosbag2"),
        (_without_commands, "/effort_commands"),
        (_truncated, "truncated"),
    ],
)
def test_bad_bags_give_one_sentence_and_exit_2(tmp_path: Path, make, message) -> None:
    bag = make(tmp_path)
    done = subprocess.run([RPR_REPORT, str(bag)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stdout
    err = done.stderr.strip()
    assert message in err and "Traceback" not in err and len(err.splitlines()) == 1, err


def test_a_bag_named_after_a_mechanism_scenario_is_the_2rpr_it_holds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The nodes run only the hand-derived 2-RPR (rpr-run refuses a mechanism's scenario), so
    # a bag whose scenario id is the shipped five-bar's came from another file: its figures
    # are the 2-RPR's, and the singular point is that of the next bag (scenario 5), not the
    # five-bar's path.
    plant = load_manipulator()
    scenario = load_scenario("5")
    series = simulate(scenario, plant, "zoh")
    custom = {"mode": "lockstep", **recording_metadata(scenario, plant)}
    bags = [tmp_path / "fivebar-line", tmp_path / "5"]
    for bag in bags:
        write_bag(bag, run_messages(series, plant), custom={"scenario": bag.name, **custom})
    out = tmp_path / "r.json"
    assert report.main([*map(str, bags), "--json", str(out)]) == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["singular_point"]["a_P"] == pytest.approx(10.7488, abs=1e-4)
    crossings = [c.t for c in scenario.plan(scenario.controller_model(plant)).crossings]
    fresh = compute_metrics(series, crossings)
    assert [entry["id"] for entry in doc["scenarios"]] == ["fivebar-line", "5"]
    for entry in doc["scenarios"]:
        _assert_same_metrics(entry, fresh)
