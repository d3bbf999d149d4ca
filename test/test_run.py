"""rpr-run end to end: three processes, lockstep, the bag, and determinism against rpr-sim."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis.bagio import read_bag, read_messages_with_mcap
from rpr_analysis.metrics import TABLES, compute_metrics
from rpr_analysis.offline import simulate
from rpr_analysis.run import RECORDER_NICENESS, launch_prefix, node_cpus, node_setup
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_interfaces.topics import TOPIC_TYPES

RPR_RUN = str(Path(sys.executable).with_name("rpr-run"))
PER_STEP_TOPICS = [
    "/joint_states",
    "/effort_commands",
    "/clock",
    "/platform/pose",
    "/platform/desired_pose",
    "/controller/tracking_error",
]


@pytest.fixture(scope="module")
def lockstep_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One lockstep run of scenario 5 through the ROS nodes, shared by the tests of this module."""
    from conftest import next_domain_id

    bag = tmp_path_factory.mktemp("run") / "scenario-5"
    done = subprocess.run(
        [
            RPR_RUN,
            "--scenario",
            "5",
            "--bag",
            str(bag),
            "--quiet",
            "--domain-id",
            str(next_domain_id()),
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, done.stderr
    return bag, done.stdout


@pytest.mark.timeout(300)
def test_lockstep_ros_run_equals_the_offline_engine(lockstep_bag) -> None:
    bag, _ = lockstep_bag
    recorded = read_bag(bag).series
    offline = simulate(load_scenario("5"), load_manipulator(), "zoh")
    assert len(recorded.t) == len(offline.t) == 1001
    # Same code, same inputs: the only difference is t = ns * 1e-9 in the controller vs k * dt
    # offline (one ulp), which moves the efforts by ~1e-10; the issue asks for 1e-9.
    np.testing.assert_allclose(recorded.q, offline.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(recorded.qd, offline.qd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(recorded.efforts, offline.efforts, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(recorded.mode, offline.mode)
    ours, theirs = compute_metrics(recorded), compute_metrics(offline)
    for key, _title in TABLES.values():
        np.testing.assert_allclose(ours[key], theirs[key], rtol=0, atol=1e-9, err_msg=key)
    assert ours["t_onset"] == theirs["t_onset"] and ours["t_exit"] == theirs["t_exit"]


@pytest.mark.timeout(300)
def test_bag_holds_every_message_and_reads_with_both_libraries(lockstep_bag) -> None:
    bag, stdout = lockstep_bag
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    listed = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(listed) == set(TOPIC_TYPES)
    for topic, entry in listed.items():
        assert entry["topic_metadata"]["type"] == TOPIC_TYPES[topic]
    for topic in PER_STEP_TOPICS:  # lockstep: one per control step, nothing lost
        assert listed[topic]["message_count"] == 1001, topic
    # the controller's diagnostics are one per step too; the plant adds its own on top
    assert listed["/diagnostics"]["message_count"] > 1001
    counts = read_messages_with_mcap(bag)
    assert counts == {topic: entry["message_count"] for topic, entry in listed.items()}
    run = read_bag(bag)
    assert run.counts == counts and run.custom_data["scenario"] == "5"
    assert f"bag: {bag}" in stdout and "T9 torque and forces at the singularity" in stdout


def test_user_errors_exit_2_with_one_line(tmp_path: Path) -> None:
    cases = [
        (["--scenario", "13"], "unknown scenario '13'"),
        (["--scenario", "5", "--params", str(tmp_path / "missing.yaml")], "cannot be read"),
        (["--scenario", "5", "--domain-id", "300"], "--domain-id=300"),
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


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
@pytest.mark.parametrize("node", ["plant", "controller", "recorder"])
def test_node_setup_places_a_child_process(node: str, mode: str) -> None:
    """In a real child: each node on its CPU, the recorder at its niceness of the mode, the others unchanged."""
    allowed = sorted(os.sched_getaffinity(0))
    cpus = {"plant": allowed[-1], "controller": allowed[0], "recorder": allowed[-1]}
    probe = "import os; print(sorted(os.sched_getaffinity(0)), os.getpriority(os.PRIO_PROCESS, 0))"
    done = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=30,
        preexec_fn=node_setup(node, cpus, mode),
    )
    affinity, niceness = done.stdout.rsplit(" ", 1)
    assert affinity == str([cpus[node]])
    base = os.getpriority(os.PRIO_PROCESS, 0)
    assert int(niceness) == (
        min(19, base + RECORDER_NICENESS[mode]) if node == "recorder" else base
    )
    unpinned = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=30,
        preexec_fn=node_setup(node, {}, mode),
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
