"""Reliability, third pass (issue 20, items 1, 9 and one of 20): stopped, cut and corrupted bags.

Every bag here is written in-process from an offline run with the
recorder's own writer (:func:`test_reliability.write_recorded_bag`), then
stopped early, cut or damaged the way the issue did it; rpr-report runs
in-process (``main(argv)``) to keep the tests fast, rpr-replay (a ROS node)
as a process on the test's own domain.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest
from support import write_recorded_bag

from rpr_analysis import metrics, report, tables
from rpr_analysis.bagio import BagError, read_bag, read_raw_messages
from rpr_analysis.offline import TimeSeries, simulate
from rpr_analysis.scenarios import (
    load_manipulator,
    load_scenario,
    recorded_crossing_times,
    recording_metadata,
)
from rpr_interfaces.contract import EVENT_STARTED, EXIT_FAILURE, parse_event

BIN = Path(sys.executable).parent
SWEPT = (0.1, 0.3, 0.5, 0.7, 0.9)
"""Where (fraction of the file) the 256 bytes of the sweep are overwritten."""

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


@pytest.fixture(scope="module")
def whole_bag(tmp_path_factory: pytest.TempPathFactory, arc_run) -> tuple[bytes, bytes]:
    """The whole :data:`ARC` bag's (.mcap bytes, metadata.yaml bytes)."""
    bag = arc_bag(tmp_path_factory.mktemp("arc") / "whole", arc_run)
    return (bag / "whole.mcap").read_bytes(), (bag / "metadata.yaml").read_bytes()


def copy_of(bag: Path, whole: tuple[bytes, bytes], mcap: bytes, metadata: bool) -> Path:
    """A bag directory ``bag`` holding ``mcap`` as its .mcap file, and the whole bag's metadata."""
    bag.mkdir()
    if metadata:
        (bag / "metadata.yaml").write_bytes(whole[1])
    (bag / "whole.mcap").write_bytes(mcap)
    return bag


def cut_to_40_percent(tmp_path: Path, whole: tuple[bytes, bytes]) -> Path:
    """A bare .mcap of the whole :data:`ARC` run cut to 40 % of its bytes (no metadata.yaml)."""
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[0][: len(whole[0]) * 2 // 5])
    return cut


@pytest.mark.parametrize(
    "make, reached",
    [
        (lambda tmp, run, _: arc_bag(tmp / "stopped", run, 400), [True, False]),
        (lambda tmp, run, _: arc_bag(tmp / "diverged", run, 8), [False, False]),
        (lambda tmp, _, whole: cut_to_40_percent(tmp, whole), [True, False]),
    ],
    ids=["stopped-before-the-midpoint", "diverged-at-step-7", "cut-to-40-percent"],
)
def test_a_stopped_or_cut_multi_crossing_bag_is_reported_for_what_it_holds(
    tmp_path: Path, capsys, arc_run, whole_bag, make, reached: list[bool]
) -> None:
    """Issue 20 item 1: the warning, the partial report, nulls in the JSON; exit 0."""
    bag = make(tmp_path, arc_run, whole_bag)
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


# --- item 9: a corrupted chunk -------------------------------------------------------------------


def overwritten(data: bytes, offset: int, fill: bytes) -> bytes:
    """``data`` with the 256 bytes from ``offset`` on replaced by ``fill`` (256 bytes)."""
    return data[:offset] + fill + data[offset + 256 :]


def corrupted_bag(tmp_path: Path, whole: tuple[bytes, bytes], metadata: bool) -> Path:
    """The whole :data:`ARC` bag with 256 bytes overwritten in the middle of its .mcap file."""
    damaged = overwritten(whole[0], len(whole[0]) // 2, b"\xab" * 256)
    return copy_of(tmp_path / "corrupted", whole, damaged, metadata)


@pytest.mark.parametrize("metadata", [True, False], ids=["with-metadata", "mcap-alone"])
def test_a_corrupted_chunk_is_named_and_the_steps_before_it_reported(
    tmp_path: Path, capsys, whole_bag, metadata: bool
) -> None:
    """Issue 20 item 9: the report of the steps before the bad chunk, one error line, exit 1.

    With --strict: exit 2 (a bag that cannot be read), nothing written.
    """
    bag = corrupted_bag(tmp_path, whole_bag, metadata)
    run = read_bag(bag)
    assert run.corruption is not None and run.truncated and 300 < run.steps < 700
    out, md = tmp_path / "r.json", tmp_path / "r.md"
    assert report.main([str(bag), "--json", str(out), "--markdown", str(md)]) == 1
    assert report.EXIT_CORRUPTED == 1
    printed = capsys.readouterr()
    assert "Traceback" not in printed.err and "warning" not in printed.err
    errors = [line for line in printed.err.splitlines() if line.startswith("rpr-report: error: ")]
    assert errors == [
        f"rpr-report: error: {run.corruption}; reported the {run.steps} control steps before it"
    ]
    where = "a chunk of its .mcap file" if metadata else "the chunk at byte "
    assert f": is corrupted: {where}" in run.corruption
    assert f"{run.steps} control steps" in printed.out
    assert f"**Corrupted:** {errors[0].removeprefix('rpr-report: error: ')}.\n" in md.read_text()
    (entry,) = json.loads(out.read_text())["scenarios"]
    assert (entry["complete"], entry["corruption"], entry["steps"]) == (
        False,
        run.corruption,
        run.steps,
    )
    strict = tmp_path / "strict.json"
    assert report.main([str(bag), "--strict", "--json", str(strict)]) == 2
    assert capsys.readouterr().err == f"rpr-report: error: {run.corruption} (--strict)\n"
    assert not strict.exists()


def test_a_bag_cut_short_is_still_truncated_not_corrupted(tmp_path: Path, whole_bag) -> None:
    """The file ends in the middle of a chunk: truncated (exit 0 with a warning), as before."""
    run = read_bag(cut_to_40_percent(tmp_path, whole_bag))
    assert run.truncated and run.corruption is None
    assert run.truncation().startswith("the bag is truncated (its .mcap file ends early): ")


@pytest.mark.parametrize("fraction", SWEPT)
@pytest.mark.parametrize("metadata", [True, False], ids=["with-metadata", "mcap-alone"])
def test_no_256_byte_overwrite_of_a_bag_gives_a_traceback(
    tmp_path: Path, whole_bag, metadata: bool, fraction: float
) -> None:
    """Wherever 256 bytes are overwritten, each reader reads the bag or says why in one line."""
    offset = int(len(whole_bag[0]) * fraction)
    damaged = overwritten(whole_bag[0], offset, bytes((37 * i + 11) % 256 for i in range(256)))
    bag = copy_of(tmp_path / "damaged", whole_bag, damaged, metadata)
    for read in (read_bag, read_raw_messages):
        try:
            read(bag)
        except BagError as exc:
            assert len(str(exc).splitlines()) == 1


@pytest.mark.timeout(60)
def test_replay_of_a_corrupted_bag_stops_at_the_bad_chunk_with_exit_3(
    tmp_path: Path, ros_domain: int, whole_bag
) -> None:
    """Issue 20 item 9: rpr-replay publishes the messages before the bad chunk, then one line.

    Even with --loop: one pass, then exit 3 (started but failed).
    """
    bag = corrupted_bag(tmp_path, whole_bag, metadata=False)
    raw = read_raw_messages(bag)
    assert raw.corruption is not None and 0 < len(raw.messages)
    done = subprocess.run(
        [BIN / "rpr-replay", bag, "--rate", "1000", "--loop"],
        capture_output=True,
        text=True,
        timeout=50,
    )
    assert done.returncode == EXIT_FAILURE == 3, done.stderr
    started = [
        e for e in map(parse_event, done.stdout.splitlines()) if e and e.kind == EVENT_STARTED
    ]
    assert [e["messages"] for e in started] == [len(raw.messages)]
    assert "Traceback" not in done.stderr
    assert done.stderr.splitlines()[-1] == (
        f"rpr-replay: error: {raw.corruption}; replayed the {len(raw.messages)} messages before it"
    )


# --- item 20: the truncation warning counts the report's steps ---------------------------------


def test_the_truncation_warning_counts_the_steps_the_report_counts(
    tmp_path: Path, capsys, whole_bag
) -> None:
    """Issue 20 item 20: a state whose answer the cut lost is not a step, in any of the counts."""
    bag = tmp_path / "cut.mcap"
    bag.write_bytes(whole_bag[0][: len(whole_bag[0]) * 3 // 5])  # past the midpoint: no crash
    run = read_bag(bag)
    steps = len(run.series.t)
    assert run.states == steps + 1  # the last state's answer is past the cut
    out = tmp_path / "r.json"
    assert report.main([str(bag), "--json", str(out)]) == 0
    printed = capsys.readouterr()
    assert f": {steps} of the 1001 control steps expected are recorded" in printed.err
    assert f"== {bag.name} (scenario {ARC}): {steps} control steps, " in printed.out
    assert json.loads(out.read_text())["scenarios"][0]["steps"] == steps
