"""rpr-run end to end: three processes, lockstep, the bag, and determinism against rpr-sim."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from support import RPR_RUN, assert_markers_match_poses, recorded_messages, run_scenario

from rpr_analysis.bagio import read_bag, read_messages_with_mcap
from rpr_analysis.cli import PROGRESS_PERIOD_LOG, Progress
from rpr_analysis.metrics import TABLES, compute_metrics
from rpr_analysis.offline import simulate
from rpr_analysis.run import (
    CONTROLLER_TOPICS,
    NODES,
    RECORDER_NICENESS,
    RunError,
    launch_prefix,
    node_cpus,
    node_setup,
    read_events,
    recorder_matched_topics,
)
from rpr_analysis.scenarios import load_manipulator, load_scenario, recorded_crossing_times
from rpr_interfaces.contract import (
    EVENT_FINISHED,
    EVENT_MATCHED,
    EVENT_PROGRESS,
    EVENT_STARTED,
    EXIT_OK,
    format_event,
)
from rpr_interfaces.topics import RECORDED_TOPIC_TYPES, TOPIC_TRUE_JOINT_STATES, TOPIC_TYPES

PER_STEP_TOPICS = [
    "/joint_states",
    "/effort_commands",
    "/clock",
    "/platform/pose",
    "/platform/desired_pose",
    "/controller/tracking_error",
]


@pytest.fixture
def lockstep_bag(scenario_5_run) -> tuple[Path, str, Path]:
    """The session's lockstep run of scenario 5 through the ROS nodes (conftest), read only.

    The bag, what rpr-run printed, and its work directory (of the node files).
    """
    bag, stdout, _, workdir = scenario_5_run
    return bag, stdout, workdir


def assert_equals_offline(bag: Path, sid: str) -> None:
    """The bag's run is the offline zoh run of ``sid`` to 1e-9, its figures per crossing too."""
    recorded = read_bag(bag)
    scenario = load_scenario(sid)
    offline = simulate(scenario, load_manipulator(), "zoh")
    assert len(recorded.series.t) == len(offline.t) == scenario.steps + 1
    # Same code, same inputs: the only difference is t = ns * 1e-9 in the controller vs k dt
    # offline (one ulp), which moves the efforts by ~1e-10; the issue asks for 1e-9.
    np.testing.assert_allclose(recorded.series.q, offline.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(recorded.series.qd, offline.qd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(recorded.series.efforts, offline.efforts, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(recorded.series.mode, offline.mode)
    times = recorded_crossing_times(recorded.custom_data)
    plan = scenario.plan(scenario.controller_model(load_manipulator()))
    assert times == [c.t for c in plan.crossings]
    ours, theirs = compute_metrics(recorded.series, times), compute_metrics(offline, times)
    for key in ("max_effort_step", "ordinary_effort_step"):
        if theirs[key] is not None:
            np.testing.assert_allclose(ours[key], theirs[key], rtol=0, atol=1e-9, err_msg=key)
    for key in ("modified_steps", "blended_steps"):
        assert ours[key] == theirs[key], key
    for key, _title in TABLES.values():
        if theirs[key] is None:  # a figure of the neighbourhood, of a run that never entered it
            assert ours[key] is None, key
            continue
        np.testing.assert_allclose(ours[key], theirs[key], rtol=0, atol=1e-9, err_msg=key)
        per = f"{key}_per_crossing"
        if per in ours:
            assert len(ours[per]) == len(theirs[per]) == len(times), key
            for a, b in zip(ours[per], theirs[per]):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=per)
    # The same samples: a bag's time is its stamp (ns) * 1e-9, an offline run's k dt.
    for key in ("t_onset_per_crossing", "t_exit_per_crossing", "t_singular_per_crossing"):
        assert [None if t is None else round(t * 1e9) for t in ours[key]] == [
            None if t is None else round(t * 1e9) for t in theirs[key]
        ], key


@pytest.mark.timeout(300)
def test_lockstep_ros_run_equals_the_offline_engine(lockstep_bag) -> None:
    bag, _, _ = lockstep_bag
    assert_equals_offline(bag, "5")


@pytest.mark.timeout(300)
def test_two_crossings_through_the_ros_nodes_equal_the_offline_engine(tmp_path: Path) -> None:
    """The arc crossing twice: path, crossings and planned law from the ROS parameters."""
    bag, done, _ = run_scenario(tmp_path, "arc-two-crossings")
    assert_equals_offline(bag, "arc-two-crossings")
    assert read_bag(bag).custom_data["thesis"] == "false"
    assert "crossing #2 (" not in done.stdout and "crossing #2: T9 " in done.stdout
    assert "(thesis values in parentheses)" not in done.stdout


@pytest.mark.timeout(300)
def test_blended_law_through_the_ros_nodes_equals_the_offline_engine(tmp_path: Path) -> None:
    """5-blend: the band's mode on /diagnostics, the efforts and the step figures to 1e-9."""
    bag, done, _ = run_scenario(tmp_path, "5-blend")
    assert_equals_offline(bag, "5-blend")
    result = compute_metrics(read_bag(bag).series, [0.62])
    ratio = np.array(result["max_effort_step"]) / np.array(result["ordinary_effort_step"])
    assert np.all(ratio <= 2.0), ratio  # the goal of issue 15, as offline (1.21, 1.60, 1.86)
    assert result["blended_steps"] >= 15
    assert "blended law on" in done.stdout and "largest near a crossing / ordinary" in done.stdout


@pytest.mark.timeout(300)
def test_path_without_crossing_runs_and_prints_no_thesis_values(tmp_path: Path) -> None:
    bag, done, _ = run_scenario(tmp_path, "arc-no-crossing")
    assert_equals_offline(bag, "arc-no-crossing")
    assert "the run never entered a neighbourhood of the singularity" in done.stdout
    for absent in ("T9", "T2 ", "after the neighbourhood", "thesis"):
        assert absent not in done.stdout, absent
    tables = [line for line in done.stdout.splitlines() if line.startswith("T")]
    assert [line.split(":")[0] for line in tables] == [
        "T5 final errors",
        "T6 maximum control torque and forces",
    ]
    assert not any("(" in line for line in tables)  # no printed value beside ours
    assert "warning" not in done.stderr


@pytest.mark.timeout(300)
def test_bag_holds_every_message_and_reads_with_both_libraries(lockstep_bag) -> None:
    bag, stdout, _ = lockstep_bag
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    listed = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(listed) == set(RECORDED_TOPIC_TYPES)
    for topic, entry in listed.items():
        assert entry["topic_metadata"]["type"] == RECORDED_TOPIC_TYPES[topic]
    for topic in PER_STEP_TOPICS:  # lockstep: one per control step, nothing lost
        assert listed[topic]["message_count"] == 1001, topic
    # the controller's diagnostics are one per step too; the plant adds its own on top
    assert listed["/diagnostics"]["message_count"] > 1001
    counts = read_messages_with_mcap(bag)
    assert counts == {topic: entry["message_count"] for topic, entry in listed.items()}
    run = read_bag(bag)
    assert run.counts == counts and run.custom_data["scenario"] == "5"
    assert f"bag: {bag}" in stdout and "T9 torque and forces at the singularity" in stdout


@pytest.mark.timeout(300)
def test_markers_of_a_fresh_run_match_its_poses(lockstep_bag) -> None:
    assert_markers_match_poses(recorded_messages(lockstep_bag[0]))


@pytest.mark.timeout(300)
def test_each_node_writes_its_events_and_its_log_apart(lockstep_bag) -> None:
    """stdout: only events, one started and one finished each; stderr: the log, no event."""
    _, _, workdir = lockstep_bag
    events = {node: read_events(workdir / f"{node}.events.jsonl") for node in NODES}
    for node in NODES:
        lines = (workdir / f"{node}.events.jsonl").read_text().splitlines()
        assert len(lines) == len(events[node]), node  # nothing but events
        kinds = [e.kind for e in events[node]]
        assert kinds[0] == EVENT_STARTED and kinds[-1] == EVENT_FINISHED, (node, kinds)
        assert kinds.count(EVENT_STARTED) == kinds.count(EVENT_FINISHED) == 1, node
        assert events[node][-1]["code"] == EXIT_OK, node
        assert {e.node for e in events[node]} == {node}
        log = (workdir / f"{node}.log").read_text()
        assert '"event"' not in log and "Traceback" not in log, node
    progress = [e["sim_time"] for e in events["plant"] if e.kind == EVENT_PROGRESS]
    assert progress == sorted(progress) and progress[-1] == 1.0 and len(progress) == 21
    finished = events["plant"][-1]
    assert finished["steps"] == 1000 and finished["published"] == 1001
    assert finished["rejected"] == finished["missing"] == finished["timeouts"] == 0
    assert events["controller"][-1]["answered"] == 1001
    # the plant publishes the true state only when its measurement is noisy (not here)
    assert recorder_matched_topics(workdir / "recorder.events.jsonl") == set(
        RECORDED_TOPIC_TYPES
    ) - {TOPIC_TRUE_JOINT_STATES}
    assert set(CONTROLLER_TOPICS) <= set(TOPIC_TYPES)
    recorder = events["recorder"][-1]
    assert recorder["counts"] == read_bag(lockstep_bag[0]).counts


def test_import_does_not_load_rclpy() -> None:
    """rpr-run talks to its nodes through processes and event files only."""
    probe = "import sys, rpr_analysis.run; print(sorted(m for m in sys.modules if 'rclpy' in m))"
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip() == "[]"


def test_events_are_read_from_complete_lines_only(tmp_path: Path) -> None:
    path = tmp_path / "recorder.events.jsonl"
    assert read_events(path) == []  # the node has not created it yet
    first = format_event(EVENT_MATCHED, "recorder", topic="/clock")
    second = format_event(EVENT_MATCHED, "recorder", topic="/diagnostics")
    path.write_text(f"{first}\nnot an event\n{second[:20]}")  # the node is writing the last one
    assert [e["topic"] for e in read_events(path)] == ["/clock"]
    path.write_text(f"{first}\nnot an event\n{second}\n")
    assert recorder_matched_topics(path) == {"/clock", "/diagnostics"}
    broken = json.dumps({"event": "matched", "node": "recorder", "wall_time": 1.0})
    path.write_text(broken + "\n")
    with pytest.raises(RunError, match="lacks topic"):
        read_events(path)


def test_progress_line_at_most_once_a_period_and_always_at_the_end() -> None:
    """The clock is the caller's: shown at t = 0, then once a period has passed, and at the end."""
    stream = io.StringIO()
    progress = Progress("simulated", 1.0, stream)
    period = PROGRESS_PERIOD_LOG
    for now, sim_time in [
        (0.0, 0.0),
        (0.5 * period, 0.1),
        (1.1 * period, 0.2),
        (1.2 * period, 1.0),
    ]:
        progress.update(now, sim_time, "wall x")
    progress.close()
    assert stream.getvalue().splitlines() == [
        f"  simulated t = {t:7.3f} / 1.000 s   wall x" for t in (0.0, 0.2, 1.0)
    ]


def test_user_errors_exit_2_with_one_line(tmp_path: Path) -> None:
    cases = [
        (["--scenario", "13"], "unknown scenario '13'"),
        (["--scenario", "5", "--params", str(tmp_path / "missing.yaml")], "cannot be read"),
        (["--scenario", "5", "--domain-id", "300"], "--domain-id=300"),
        (
            ["--scenario", "fivebar-line"],
            "scenario fivebar-line runs the mechanism 'fivebar', and the ROS nodes run only the "
            "hand-derived 2-RPR until issue 22",
        ),
        (
            ["--scenario", "3rpr-arc", "--params", str(tmp_path / "missing.yaml")],
            "run it offline with rpr-sim --scenario 3rpr-arc",
        ),
    ]
    existing = tmp_path / "exists"
    existing.mkdir()
    cases.append((["--scenario", "5", "--bag", str(existing)], "already exists"))
    params = tmp_path / "p.yaml"
    params.write_text("planter:\n  ros__parameters: {dt: 0.001}\n")
    cases.append((["--scenario", "5", "--params", str(params)], "unknown node 'planter'"))
    for argv, message in cases:
        done = subprocess.run([RPR_RUN, *argv], capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, argv
        err = done.stderr.strip()
        assert message in err and "Traceback" not in err and len(err.splitlines()) == 1, err
    done = subprocess.run([RPR_RUN, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "--scenario" in done.stdout


@pytest.mark.parametrize(
    "allowed, expected",
    [
        ({0, 1}, {"plant": 0, "controller": 1, "recorder": 0}),
        ({3, 1, 7}, {"plant": 1, "controller": 3, "recorder": 1}),
        ({2}, {}),  # one CPU: nothing to separate
    ],
)
def test_node_cpus_give_the_controller_a_cpu_of_its_own(allowed, expected) -> None:
    assert node_cpus(allowed) == expected


@pytest.mark.parametrize("node", ["plant", "controller", "recorder"])
def test_node_setup_places_a_child_process(node: str) -> None:
    """In a real child: each node on its CPU, at the normal niceness.

    The recorder's main thread is niced later (test_reliability_realtime).
    """
    allowed = sorted(os.sched_getaffinity(0))
    cpus = {"plant": allowed[-1], "controller": allowed[0], "recorder": allowed[-1]}
    probe = "import os; print(sorted(os.sched_getaffinity(0)), os.getpriority(os.PRIO_PROCESS, 0))"
    done = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=30,
        preexec_fn=node_setup(node, cpus),
    )
    affinity, niceness = done.stdout.rsplit(" ", 1)
    assert affinity == str([cpus[node]])
    assert int(niceness) == os.getpriority(os.PRIO_PROCESS, 0)
    unpinned = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=30,
        preexec_fn=node_setup(node, {}),
    )
    assert unpinned.stdout.rsplit(" ", 1)[0] == str(allowed)


def test_launch_prefix_places_like_node_setup() -> None:
    cpus = {"plant": 0, "controller": 1, "recorder": 0}
    assert [launch_prefix(n, cpus) for n in ("plant", "controller", "recorder")] == [
        "taskset -c 0",
        "taskset -c 1",
        "taskset -c 0",
    ]  # lockstep: the recorder at normal priority
    assert launch_prefix("recorder", cpus, "realtime") == "taskset -c 0 nice -n 19"
    assert (
        launch_prefix("plant", {}),
        launch_prefix("recorder", {}),
        launch_prefix("recorder", {}, "realtime"),
    ) == (None, None, "nice -n 19")
    assert RECORDER_NICENESS == {"lockstep": 0, "realtime": 19}
