"""Reliability, third pass (issue 20, items 4, 10 and one of 20): realtime losses, domain ids.

Item 4: a realtime ``rpr-run`` whose recorder fell behind lost messages and
exited 0; rpr-run now compares the bag's count of each of the plant's topics
with the count the plant sent (its finished event) and fails naming the
losses (before any summary: a bag that lost the steps of a neighbourhood
said that the run never entered it).  The accounting is tested with counts given to it, so
that no test depends on the machine's speed; the load figures behind the
recorder's settings are in docs/performance.md.  Item 10: the largest domain
ids.  Item 20: a ``--delay-steps`` longer than the run.  The project's
modules are imported whole and their new names looked up inside the tests,
so that every test also runs (and fails) against the code from before the
fixes.
"""

from __future__ import annotations

import subprocess
import sys
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore
from support import line_scenario_file

from rpr_analysis import run, sim
from rpr_analysis.bagio import RecordedRun
from rpr_analysis.offline import TimeSeries
from rpr_analysis.record import CHUNK_BYTES, ChunkedWriter
from rpr_interfaces import cdr
from rpr_interfaces.contract import EVENT_FINISHED, Event
from rpr_interfaces.topics import (
    TOPIC_CLOCK,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_POSE,
)

STATES = 4001
"""The states of the issue's 4 s realtime run at 1 kHz."""


def plant_finished(sent: dict[str, int], published: int) -> Event:
    """The plant's finished event of a complete run that sent ``sent`` (topic -> count)."""
    fields = {"code": 0, "message": "run complete", "published": published, "sent": sent}
    return Event(EVENT_FINISHED, "plant", 0.0, fields)


def recorded_run(counts: dict[str, int], steps: int) -> RecordedRun:
    """A bag read back with ``counts`` per topic and ``steps`` complete control steps."""
    zeros = np.zeros((steps, 3))
    series = TimeSeries(
        t=np.arange(steps) * 1e-3,
        q=np.zeros((steps, 5)),
        qd=np.zeros((steps, 5)),
        efforts=zeros,
        demanded=zeros,
        limited=zeros.astype(bool),
        error=zeros,
        mode=np.zeros(steps, dtype=int),
        distance=np.ones(steps),
    )
    return RecordedRun(series, counts, {}, {}, True)


ISSUE_SENT = {TOPIC_JOINT_STATES: STATES, TOPIC_CLOCK: STATES, TOPIC_POSE: STATES}
ISSUE_BAG = {TOPIC_JOINT_STATES: 1808, TOPIC_POSE: 1860, TOPIC_CLOCK: 1713}
"""The counts of the issue's run: what the plant sent, what the bag held."""


def test_the_losses_of_each_plant_topic_are_counted() -> None:
    sent = {**ISSUE_SENT, TOPIC_DIAGNOSTICS: 5}
    # /diagnostics: the controller publishes there too, so the bag's count is not the plant's
    bag = {**ISSUE_BAG, TOPIC_DIAGNOSTICS: 3, TOPIC_EFFORT_COMMANDS: 900}
    assert run.lost_messages(sent, bag) == {
        TOPIC_JOINT_STATES: (1808, STATES),
        TOPIC_CLOCK: (1713, STATES),
        TOPIC_POSE: (1860, STATES),
    }
    assert run.lost_messages(sent, {**ISSUE_SENT, TOPIC_DIAGNOSTICS: 9}) == {}
    # a topic missing from the bag lost all of its messages
    assert run.lost_messages({TOPIC_CLOCK: 10}, {}) == {TOPIC_CLOCK: (0, 10)}


@pytest.mark.parametrize("realtime", [True, False])
def test_a_run_whose_bag_lost_messages_fails_naming_each_topic(realtime: bool) -> None:
    """The issue's realtime run exited 0; in lockstep the step count alone was checked."""
    finished = plant_finished(ISSUE_SENT, STATES)
    with pytest.raises(run.RunError) as caught:
        run.check_complete(recorded_run(ISSUE_BAG, 1700), finished, realtime)
    text = str(caught.value)
    for topic, held in ISSUE_BAG.items():
        assert f"{topic} {held} of {STATES}" in text, text
    # the same counts in full pass (realtime: fewer complete steps, the controller skipped some)
    run.check_complete(recorded_run(ISSUE_SENT, 3500 if realtime else STATES), finished, realtime)


def test_the_largest_domain_ids_are_accepted_and_probed() -> None:
    """--domain-id 232 raised OverflowError in the port probe (participant ports above 65535)."""
    assert isinstance(run.dds_ports_in_use(232), list)  # binds without an OverflowError
    ports = run.dds_ports(232)
    assert ports[:2] == [7400 + 250 * 232 + 10, 7400 + 250 * 232 + 11]
    assert max(ports) <= 65535 and len(ports) < len(run.dds_ports(231))
    # 232, ROS 2's documented largest id, is the last one whose participant 0 has ports
    assert run.DOMAIN_ID_MAX == 232 and 7400 + 250 * 233 + 10 > 65535


@pytest.mark.parametrize("domain", ["-1", "233"])
def test_a_domain_id_beyond_the_range_is_refused_naming_it(domain: str, capsys) -> None:
    assert run.main(["--scenario", "5", "--domain-id", domain]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"rpr-run: error: --domain-id={domain} is outside the accepted range [0, 232]"
    with pytest.raises(SystemExit):
        run.main(["--help"])
    assert "ROS domain id, 0..232" in " ".join(capsys.readouterr().out.split())


def test_a_command_delay_longer_than_the_run_is_refused(tmp_path: Path, capsys) -> None:
    """--delay-steps 100000 ran 1000 steps on zero efforts without a word."""
    scenarios = line_scenario_file(tmp_path / "s.yaml", "short", 0.01)  # 10 steps
    argv = ["--scenario", "short", "--scenarios-file", str(scenarios), "--quiet"]
    assert sim.main([*argv, "--delay-steps", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "rpr-sim: error: --delay-steps=10 must be below the 10 control steps of scenario short "
        "(with a delay that long no command reaches the plant)"
    )
    assert sim.main([*argv, "--delay-steps", "9"]) == 0


def thread_niceness(pid: int, tid: int) -> int:
    """The niceness of thread ``tid`` of process ``pid`` (field 19 of its stat)."""
    stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
    return int(stat.rsplit(")", 1)[1].split()[16])


def test_only_the_recorders_main_thread_is_niced() -> None:
    """A whole niced recorder starved its DDS threads: samples the writers no longer held."""
    child = (
        "import threading, time\n"
        "threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n"
        "print(threading.get_native_id(), *(t.native_id for t in threading.enumerate()[1:]),"
        " flush=True)\n"
        "time.sleep(30)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE, text=True)
    try:
        main_tid, other_tid = map(int, proc.stdout.readline().split())
        base = thread_niceness(proc.pid, other_tid)
        run.nice_main_thread(proc.pid, run.RECORDER_NICENESS["realtime"])
        assert main_tid == proc.pid
        assert thread_niceness(proc.pid, main_tid) == min(19, base + 19)
        assert thread_niceness(proc.pid, other_tid) == base
    finally:
        proc.kill()
        proc.wait()
    run.nice_main_thread(proc.pid, 19)  # ended: nothing to do, no error


def test_the_recorders_message_records_are_rosbags_own(tmp_path: Path) -> None:
    """The recorder packs a message record at once: the same bytes, index and statistics."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    storages = []
    for name in ("packed", "rosbags"):
        writer = ChunkedWriter(tmp_path / name, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        states = writer.add_connection(
            TOPIC_JOINT_STATES, "sensor_msgs/msg/JointState", typestore=typestore
        )
        clock = writer.add_connection(TOPIC_CLOCK, "rosgraph_msgs/msg/Clock", typestore=typestore)
        write = (
            writer.storage.write if name == "packed" else partial(McapWriter.write, writer.storage)
        )
        for k in (3, 1, 2):  # out of order: the chunk's and the file's first and last times
            ns = k * 1_000_000
            write(states, ns, cdr.joint_state_cdr(ns, np.full(5, k), np.zeros(5), np.ones(3)))
            write(clock, ns + 1, cdr.clock_cdr(ns))
        storages.append(writer.storage)
    packed, own = storages
    assert 0 < packed.chunk.bio.tell() < CHUNK_BYTES  # all in the open chunk
    assert packed.chunk.bio.getvalue() == own.chunk.bio.getvalue()
    assert packed.chunk.msgs == own.chunk.msgs and packed.channel_stats == own.channel_stats
    for storage in (packed.chunk, packed):
        other = own.chunk if storage is packed.chunk else own
        assert (storage.message_start_time, storage.message_end_time) == (
            other.message_start_time,
            other.message_end_time,
        )
