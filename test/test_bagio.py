"""rpr_analysis.bagio: a bag written like the nodes write it reads back as the offline run."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest
from support import CUSTOM, DT_NS, run_messages, write_bag

from rpr_analysis.bagio import BagError, read_bag, read_messages_with_mcap
from rpr_analysis.offline import TimeSeries, simulate
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_interfaces.topics import (
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_TRACKING_ERROR,
    TOPIC_TYPES,
)


@pytest.fixture(scope="module")
def offline_run():
    plant = load_manipulator()
    return simulate(load_scenario("5"), plant, "zoh"), plant


@pytest.fixture(scope="module")
def run_bag(offline_run, tmp_path_factory):
    series, plant = offline_run
    path = tmp_path_factory.mktemp("bags") / "run5"
    return path, write_bag(path, run_messages(series, plant))


def assert_series_equal(got: TimeSeries, want: TimeSeries, rows: int | None = None) -> None:
    rows = len(want.t) if rows is None else rows
    assert len(got.t) == rows
    for name in ("t", "q", "qd", "efforts", "demanded", "error", "distance"):
        np.testing.assert_allclose(
            getattr(got, name), getattr(want, name)[:rows], rtol=0, atol=1e-12, err_msg=name
        )
    np.testing.assert_array_equal(got.mode, want.mode[:rows])
    np.testing.assert_array_equal(got.limited, want.limited[:rows])


def test_bagio_imports_no_rclpy():
    code = "import sys, rpr_analysis.bagio; sys.exit('rclpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_read_bag_rebuilds_the_offline_run(offline_run, run_bag):
    series, _ = offline_run
    path, counts = run_bag
    assert series.mode.any() and series.mode[0] == 0, "scenario 5 should switch to the modified law"
    run = read_bag(path)
    assert_series_equal(run.series, series)
    assert run.counts == counts
    assert run.counts == read_messages_with_mcap(path)
    assert run.custom_data == CUSTOM
    assert run.topics == TOPIC_TYPES
    assert run.complete


def test_saturated_run_keeps_limited_and_demanded(offline_run, tmp_path):
    series, plant = offline_run
    limited = np.zeros_like(series.limited)
    limited[5:9, 0] = limited[7, 2] = True
    demanded = series.demanded + limited * 100.0
    sat = TimeSeries(**{**series.__dict__, "limited": limited, "demanded": demanded})
    write_bag(tmp_path / "bag", run_messages(sat, plant))
    assert_series_equal(read_bag(tmp_path / "bag").series, sat)


def test_missing_path(tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        read_bag(tmp_path / "nothing")


def test_directory_without_a_bag(tmp_path):
    (tmp_path / "notes.txt").write_text("no bag here")
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        read_bag(tmp_path)


def test_file_that_is_not_mcap(tmp_path):
    (tmp_path / "run.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match="is not an MCAP file"):
        read_bag(tmp_path)


def test_bag_lacking_effort_commands(offline_run, tmp_path):
    series, plant = offline_run
    topics = [t for t in TOPIC_TYPES if t != TOPIC_EFFORT_COMMANDS]
    write_bag(tmp_path / "bag", run_messages(series, plant), topics)
    with pytest.raises(BagError, match="no /effort_commands messages"):
        read_bag(tmp_path / "bag")


def test_truncated_mcap_with_metadata(run_bag, tmp_path):
    copy = tmp_path / "bag"
    shutil.copytree(run_bag[0], copy)
    mcap = copy / "run5.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="unreadable or truncated") as exc:
        read_bag(copy)
    assert "\n" not in str(exc.value)


def test_metadata_deleted_reads_the_mcap(offline_run, run_bag, tmp_path):
    copy = tmp_path / "bag"
    shutil.copytree(run_bag[0], copy)
    (copy / "metadata.yaml").unlink()
    run = read_bag(copy)
    assert_series_equal(run.series, offline_run[0])
    assert run.counts == run_bag[1]
    assert run.custom_data == CUSTOM
    assert run.complete


@pytest.mark.parametrize("compress", [True, False], ids=["zstd", "none"])
def test_killed_recorder_yields_the_complete_steps(offline_run, tmp_path, compress):
    """No metadata.yaml, .mcap cut short: the rows of the complete chunks, up to a whole step."""
    series, plant = offline_run
    long_run = TimeSeries(**{k: np.concatenate([v, v, v]) for k, v in series.__dict__.items()})
    long_run.t = np.arange(len(long_run.t)) * DT_NS * 1e-9
    path = tmp_path / "bag"
    write_bag(path, run_messages(long_run, plant), compress=compress)
    (path / "metadata.yaml").unlink()
    mcap = path / "bag.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    run = read_bag(path)
    assert not run.complete
    assert run.custom_data == {}
    rows = len(run.series.t)
    assert 0 < rows < len(long_run.t)
    assert_series_equal(run.series, long_run, rows)
    assert run.counts[TOPIC_JOINT_STATES] >= rows


def test_lost_message_in_the_middle_is_an_error(offline_run, tmp_path):
    series, plant = offline_run
    messages = [
        m
        for m in run_messages(series, plant)
        if not (m[0] == TOPIC_TRACKING_ERROR and m[1] == 10 * DT_NS)
    ]
    write_bag(tmp_path / "bag", messages)
    with pytest.raises(BagError, match=r"0\.01 s has no /controller/tracking_error"):
        read_bag(tmp_path / "bag")


def test_unanswered_last_state_is_dropped(offline_run, tmp_path):
    series, plant = offline_run
    last = (len(series.t) - 1) * DT_NS
    messages = [
        m
        for m in run_messages(series, plant)
        if not (m[0] == TOPIC_EFFORT_COMMANDS and m[1] == last)
    ]
    write_bag(tmp_path / "bag", messages)
    assert_series_equal(read_bag(tmp_path / "bag").series, series, len(series.t) - 1)
