"""Reliability, third pass (issue 20, items 1, 9 and one of 20): stopped, cut and corrupted bags.

Every bag here is written in-process from an offline run with the
recorder's own writer (:func:`test_reliability.write_recorded_bag`), then
stopped early, cut or damaged the way the issue did it; the tools run
in-process (``main(argv)``) to keep the tests fast.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from test_reliability import write_recorded_bag

from rpr_analysis import metrics, report, tables
from rpr_analysis.offline import TimeSeries, simulate
from rpr_analysis.scenarios import (
    load_manipulator,
    load_scenario,
    recorded_crossing_times,
    recording_metadata,
)

ARC = "arc-two-crossings"
"""Two crossings, planned at about 0.348 s and 0.698 s (midpoint 0.523 s) of a 1 s run."""


@pytest.fixture(scope="module")
def arc_run() -> tuple[TimeSeries, list[float], dict[str, str]]:
    """The offline zoh run of :data:`ARC`, its planned crossing times and its bag's metadata."""
    plant = load_manipulator()
    scenario = load_scenario(ARC)
    custom = recording_metadata(scenario, plant)
    return simulate(scenario, plant, "zoh"), recorded_crossing_times(custom), custom


def first_steps(series: TimeSeries, steps: int) -> TimeSeries:
    """The first ``steps`` samples of a series: a run stopped there."""
    return TimeSeries(
        **{f.name: getattr(series, f.name)[:steps] for f in dataclasses.fields(TimeSeries)}
    )


# --- item 1: a stopped, truncated or diverged multi-crossing run -------------------------------


@pytest.mark.parametrize(
    "steps, reached",
    [
        (8, [False, False]),  # a run diverged at step 7 (omega0 10000)
        (400, [True, False]),  # stopped before the midpoint: the second window is empty
        (600, [True, False]),  # after the midpoint, before the second crossing
        (1001, [True, True]),
    ],
)
def test_every_figure_of_a_crossing_the_series_does_not_reach_is_none(
    arc_run, steps: int, reached: list[bool]
) -> None:
    """Issue 20 item 1: no argmin of an empty window; an unreached crossing has no figure."""
    series, times, _ = arc_run
    assert 0.52 < 0.5 * sum(times) < 0.53 and 0.6 < times[1] < 0.7  # the cuts above hold
    whole = metrics.compute_metrics(series, times)
    cut = metrics.compute_metrics(first_steps(series, steps), times)
    assert metrics.reached_crossings(cut) == reached
    for k, is_reached in enumerate(reached):
        figures = {key: cut[f"{key}_per_crossing"][k] for key in metrics.PER_CROSSING_KEYS}
        if not is_reached:
            assert set(figures.values()) == {None}, figures
            continue
        # The samples up to the exit are the whole run's: the same figures, exactly.
        for key in ("t_onset", "t_exit", "t_singular", "jump_onset", "jump_exit"):
            assert figures[key] == whole[f"{key}_per_crossing"][k], key
    assert cut["ss_error_after"] is not None and cut["max_effort"] is not None


def test_the_tables_and_the_summary_name_the_crossing_not_reached(arc_run) -> None:
    series, times, _ = arc_run
    result = {"id": ARC, **metrics.compute_metrics(first_steps(series, 400), times)}
    label = f"#2, {tables.NOT_REACHED}"
    text = tables.format_crossing_tables([result])
    assert text.count(label) == 6, text  # Tables 2-4 and 7-9
    assert tables.markdown_crossing_tables([result]).count(f"| {label} | - | - | - |") == 6
    summary = tables.format_summary(result, 0.001)
    assert f"crossing #2: {tables.NOT_REACHED} (no figures)" in summary
    assert "crossing #1: T9 " in summary and "crossing #2: T" not in summary
    never = {"id": ARC, **metrics.compute_metrics(first_steps(series, 8), times)}
    assert tables.format_summary(never, 0.001).startswith(
        f"{metrics.NEVER_ENTERED} (it ends before its first crossing)\n"
        f"crossing #1: {tables.NOT_REACHED} (no figures)\n"
        f"crossing #2: {tables.NOT_REACHED} (no figures)\n"
    )
    assert f"| {ARC} (crossing {tables.NOT_REACHED}) |" in tables.markdown_tables([never])


def arc_bag(path: Path, arc_run, steps: int | None = None) -> Path:
    """A bag of the :data:`ARC` run as rpr-run records it, holding its first ``steps`` states."""
    write_recorded_bag(path, steps, scenario=ARC, custom=arc_run[2])
    return path


def cut_to_40_percent(tmp_path: Path, arc_run) -> Path:
    """A bare .mcap of the whole :data:`ARC` run cut to 40 % of its bytes (no metadata.yaml)."""
    mcap = arc_bag(tmp_path / "whole", arc_run) / "whole.mcap"
    cut = tmp_path / "cut.mcap"
    data = mcap.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 5])
    return cut


@pytest.mark.parametrize(
    "make, reached",
    [
        (lambda tmp, run: arc_bag(tmp / "stopped", run, 400), [True, False]),
        (lambda tmp, run: arc_bag(tmp / "diverged", run, 8), [False, False]),
        (cut_to_40_percent, [True, False]),
    ],
    ids=["stopped-before-the-midpoint", "diverged-at-step-7", "cut-to-40-percent"],
)
def test_a_stopped_or_cut_multi_crossing_bag_is_reported_for_what_it_holds(
    tmp_path: Path, capsys, arc_run, make, reached: list[bool]
) -> None:
    """Issue 20 item 1: the warning, the partial report, nulls in the JSON; exit 0."""
    bag = make(tmp_path, arc_run)
    out, md = tmp_path / "r.json", tmp_path / "r.md"
    assert report.main([str(bag), "--json", str(out), "--markdown", str(md)]) == 0
    printed = capsys.readouterr()
    assert "Traceback" not in printed.err
    assert printed.err.count("warning: ") == 1 and "the bag is truncated" in printed.err
    (entry,) = json.loads(out.read_text())["scenarios"]
    assert entry["complete"] is False
    for k, is_reached in enumerate(reached):
        for key in metrics.PER_CROSSING_KEYS:
            assert (entry[f"{key}_per_crossing"][k] is not None) == is_reached, (key, k)
        line = f"crossing #{k + 1}: {tables.NOT_REACHED} (no figures)"
        assert (line in printed.out) != is_reached, printed.out
        assert (f"#{k + 1}, {tables.NOT_REACHED}" in md.read_text()) != is_reached
    assert "T6 maximum control torque and forces" in printed.out
