"""rpr-replay: a recorded run comes back on its topics, complete, in order, with its timing.

The timing is checked in two ways that do not depend on the machine's speed.
:func:`rpr_analysis.replay.play` runs on a fake clock: each message goes out at
exactly its absolute time (log time / rate after the start), and a hold-up
(a sleep that overruns) delays only the messages due meanwhile.  A real
replay is checked for what a busy machine cannot change: no message is
published (DDS source timestamp) before its time after the replay's
``started`` event, so a replay that ignored the timing or the rate would
end early.  How closely a loaded machine keeps the timing is not a test's
business (a replay held up catches up, squeezing the gaps between messages).
"""

from __future__ import annotations

import io
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import IO

import numpy as np
import pytest
from conftest import next_domain_id
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosReliability
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from rpr_analysis import replay as replay_module
from rpr_analysis.bagio import RawBag, read_bag, read_messages_with_mcap, read_raw_messages
from rpr_analysis.cli import Progress
from rpr_analysis.record import message_class, offered_qos
from rpr_analysis.replay import ReplayError, make_plan, play, replay_qos
from rpr_interfaces.cdr import header_stamp, stamp_from_cdr
from rpr_interfaces.contract import (
    EVENT_FINISHED,
    EVENT_STARTED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    parse_event,
)
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    ROBOT_DESCRIPTION_TYPE,
    TOPIC_CLOCK,
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_POSE,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_TYPES,
)

BIN = Path(sys.prefix) / "bin"
CLOCKS = 2e-3
"""Allowance [s] between the replay's clock and the DDS source timestamps: the replay schedules
on the monotonic clock, DDS stamps on the real-time one, which NTP may slew by up to 0.05 %
(1 ms over a 2 s replay)."""

LISTENED = {**TOPIC_TYPES, TOPIC_ROBOT_DESCRIPTION: ROBOT_DESCRIPTION_TYPE}
"""The topics of rpr-run's bag that the listener takes: the per-step ones and the URDF."""

LISTEN_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10_000
)
"""The listener's QoS: deep enough that it loses nothing while Python lags behind a fast replay."""


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    """A lockstep run of scenario 5 (1 s, 1 kHz) recorded by rpr-run (unpinned: other runs pin)."""
    path = tmp_path_factory.mktemp("replay") / "run5"
    subprocess.run(
        [
            BIN / "rpr-run",
            "--scenario",
            "5",
            "--bag",
            path,
            "--quiet",
            "--no-pinning",
            "--domain-id",
            str(next_domain_id()),
        ],
        check=True,
        timeout=120,
        stdout=subprocess.DEVNULL,
    )
    return path


@pytest.fixture(scope="module")
def recorded(bag) -> dict[str, list[tuple[int, bytes]]]:
    """Topic -> [(log time [ns], CDR bytes)] of the bag, in log-time order."""
    topics: dict[str, list[tuple[int, bytes]]] = {}
    for m in read_raw_messages(bag).messages:
        topics.setdefault(m.topic, []).append((m.log_time_ns, m.data))
    return topics


class Listener(Node):
    """Subscribes to every topic of the system; keeps (source timestamp [ns], bytes) per topic.

    The source timestamp is the publisher's real-time clock when it published the message.
    """

    def __init__(self, context) -> None:
        super().__init__("replay_listener", context=context)
        self.got: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in LISTENED}
        for topic, msgtype in LISTENED.items():
            self.create_subscription(
                message_class(msgtype),
                topic,
                lambda data, info, topic=topic: self.got[topic].append(
                    (info["source_timestamp"], data)
                ),
                LISTEN_QOS,
                raw=True,
            )

    def counts(self) -> dict[str, int]:
        return {topic: len(items) for topic, items in self.got.items()}


@pytest.fixture
def listener(ros_context):
    node = Listener(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()


def start_replay(
    bag: Path, *options: str, log: IO[str], events: IO[str] | None = None
) -> subprocess.Popen:
    """rpr-replay waiting for the listener, its stderr into ``log``, its events into ``events``."""
    return subprocess.Popen(
        [BIN / "rpr-replay", bag, "--wait-for-subscribers", "1", *options],
        stdout=subprocess.DEVNULL if events is None else events,
        stderr=log,
        stdin=subprocess.DEVNULL,
    )


def spin_until(executor, condition, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        executor.spin_once(timeout_sec=0.01)


def replay(listener, bag: Path, *options: str, expected: dict[str, int], log: Path) -> str:
    """Run rpr-replay to its end while listening; its stderr once ``expected`` counts arrived.

    Its events go to ``log`` with the suffix .events.
    """
    node, executor = listener
    with open(log, "w") as fh, open(log.with_suffix(".events"), "w") as events:
        proc = start_replay(bag, *options, log=fh, events=events)
        try:
            spin_until(executor, lambda: proc.poll() is not None, timeout=40)
            spin_until(
                executor,
                lambda: all(node.counts()[t] >= n for t, n in expected.items()),
                timeout=10,
            )
        finally:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert proc.returncode == 0, text
    return text


def assert_never_early(
    listener,
    bag: Path,
    recorded,
    rate: float,
    topics: list[str] | None,
    check: Callable[[], None],
    log: Path,
) -> None:
    """Replay ``topics`` (None: all); ``check`` what arrived; no /joint_states message was early.

    Message i, logged ``t_i`` after the bag's first, is due ``t_i / rate`` after the start of
    the pass, which comes after the ``started`` event; its source timestamp must not be
    earlier than that event's wall time plus ``t_i / rate`` (less :data:`CLOCKS`).
    """
    node, _ = listener
    topic = TOPIC_JOINT_STATES
    expected = {t: len(recorded[t]) for t in topics or recorded}
    options = ["--rate", str(rate), *(["--topics", *topics] if topics else [])]
    replay(listener, bag, *options, expected=expected, log=log)
    check()
    events = [e for e in map(parse_event, log.with_suffix(".events").read_text().splitlines()) if e]
    started = next(e for e in events if e.kind == EVENT_STARTED).wall_time
    first = min(ns for topic_items in recorded.values() for ns, _ in topic_items)
    due = np.array([(ns - first) * 1e-9 / rate for ns, _ in recorded[topic]])
    published = np.array([ns * 1e-9 for ns, _ in node.got[topic]]) - started
    print(
        f"{topic} at rate {rate:g}: published {np.min(published - due) * 1e3:.1f} ms or more "
        f"after its time ({len(due)} messages, the last due {due[-1]:.3f} s after the start)"
    )
    assert np.all(published >= due - CLOCKS), (
        f"{np.sum(published < due - CLOCKS)} of {len(due)} messages on {topic} were published "
        f"before their time (the earliest {np.max(due - published) * 1e3:.1f} ms early)"
    )


class FakeTime:
    """``time`` for :func:`~rpr_analysis.replay.play`: a clock that only sleeps advance.

    Sleep number ``held`` (0-based) overruns by ``hold`` [s], as a busy machine holds a
    process up; ``published`` collects (clock [s], bytes) of each publish.
    """

    def __init__(self, held: int, hold: float) -> None:
        self.now, self.sleeps, self.held, self.hold = 100.0, 0, held, hold
        self.published: list[tuple[float, bytes]] = []

    def perf_counter(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.now += seconds + (self.hold if self.sleeps == self.held else 0.0)
        self.sleeps += 1

    def publish(self, data: bytes) -> None:
        self.published.append((self.now, data))


@pytest.mark.parametrize("rate", [1.0, 0.5, 4.0])
def test_play_publishes_at_the_absolute_times_and_catches_up_after_a_hold_up(
    recorded, monkeypatch, rate
):
    """The bag's /joint_states and /platform/pose on a fake clock, one sleep held up 25.37 ms.

    Each message is due at start + log time / rate (the bag's first log time at 0); the
    reference is computed here from the log times: a message goes out at its time, or,
    if the clock has passed it (the hold-up), at once; messages after the hold-up are
    back on the absolute schedule (a relative one would stay that late).
    """
    hold, held = 0.02537, 300  # no multiple of a gap: no message falls due at its end
    clock = FakeTime(held, hold)
    monkeypatch.setattr(
        replay_module, "time", SimpleNamespace(perf_counter=clock.perf_counter, sleep=clock.sleep)
    )
    first = min(ns for items in recorded.values() for ns, _ in items)
    events = sorted(
        (ns - first, data)
        for topic in (TOPIC_JOINT_STATES, TOPIC_POSE)
        for ns, data in recorded[topic]
    )
    schedule = [(ns * 1e-9 / rate, clock.publish, data) for ns, data in events]
    start = clock.now
    play(schedule, rate, Progress("replay", 1.0, io.StringIO()), 1, False)

    assert [data for _, data in clock.published] == [data for _, data in events]
    expected, now, sleeps = [], start, 0
    for ns, _ in events:
        due = start + ns * 1e-9 / rate
        if due > now:
            now = due + (hold if sleeps == held else 0.0)
            sleeps += 1
        expected.append(now)
    got = np.array([t for t, _ in clock.published])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    late = got - (start + np.array([ns * 1e-9 / rate for ns, _ in events]))
    assert np.all(late >= -1e-9) and late.max() == pytest.approx(hold, abs=1e-9)
    assert late[-1] == pytest.approx(0.0, abs=1e-9)  # back on the absolute schedule


@pytest.mark.timeout(90)
def test_every_message_arrives_in_order_with_its_timing(bag, recorded, listener, tmp_path):
    node, _ = listener

    def check() -> None:
        got = {topic: n for topic, n in node.counts().items() if n}
        assert got == {topic: len(items) for topic, items in recorded.items()}
        for topic, items in recorded.items():
            assert [data for _, data in node.got[topic]] == [data for _, data in items], topic
            if topic not in TOPIC_TYPES:  # /robot_description: no stamp
                continue
            stamps = np.array(
                [header_stamp(data, TOPIC_TYPES[topic]) for _, data in node.got[topic]]
            )
            assert np.all(np.diff(stamps) >= 0), topic
            # Plant and controller statuses may share a stamp, and so do the desired path and
            # the first desired pose (0).
            if topic not in (TOPIC_DIAGNOSTICS, TOPIC_CONTROLLER_MARKERS):
                assert np.all(np.diff(stamps) > 0), topic

    assert_never_early(listener, bag, recorded, 1.0, None, check, tmp_path / "replay.log")


@pytest.mark.timeout(90)
def test_rate_scales_the_timing(bag, recorded, listener, tmp_path):
    node, _ = listener
    topic = TOPIC_JOINT_STATES

    def check() -> None:
        assert {t: n for t, n in node.counts().items() if n} == {topic: len(recorded[topic])}
        assert [data for _, data in node.got[topic]] == [data for _, data in recorded[topic]]

    # Slower than recorded: the last state is due 2 s after the start, not 1 s.
    assert_never_early(listener, bag, recorded, 0.5, [topic], check, tmp_path / "replay.log")


@pytest.mark.timeout(60)
def test_topics_filter_and_clock_from_the_log_times(bag, recorded, listener, tmp_path):
    """/clock is left out by --topics, so --clock publishes one per distinct log time."""
    node, _ = listener
    topics = [TOPIC_EFFORT_COMMANDS, TOPIC_POSE]
    log_times = sorted({ns for topic in topics for ns, _ in recorded[topic]})
    expected = {**{topic: len(recorded[topic]) for topic in topics}, TOPIC_CLOCK: len(log_times)}
    replay(
        listener,
        bag,
        "--rate",
        "10",
        "--clock",
        "--topics",
        *topics,
        expected=expected,
        log=tmp_path / "replay.log",
    )
    assert {t: n for t, n in node.counts().items() if n} == expected
    for topic in topics:
        assert [data for _, data in node.got[topic]] == [data for _, data in recorded[topic]]
    assert [stamp_from_cdr(data) for _, data in node.got[TOPIC_CLOCK]] == log_times


@pytest.mark.timeout(60)
def test_loop_repeats_until_interrupted(bag, recorded, listener, tmp_path):
    node, executor = listener
    topic = TOPIC_JOINT_STATES
    per_pass = len(recorded[topic])
    log, out = tmp_path / "replay.log", tmp_path / "events.jsonl"
    with open(log, "w") as fh, open(out, "w") as events:
        proc = start_replay(bag, "--rate", "5", "--loop", "--topics", topic, log=fh, events=events)
        try:
            spin_until(executor, lambda: node.counts()[topic] > 2 * per_pass, timeout=40)
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=20) == EXIT_OK  # --loop: stopping is how its work ends
        finally:
            proc.kill()
            proc.wait()
    stamps = np.array([header_stamp(data, TOPIC_TYPES[topic]) for _, data in node.got[topic]])
    recorded_stamps = [header_stamp(data, TOPIC_TYPES[topic]) for _, data in recorded[topic]]
    restarts = np.flatnonzero(np.diff(stamps) < 0) + 1
    # Each pass ends on the bag's last stamp and the next starts on its first; a
    # loaded machine may drop a few of the first pass's messages before the
    # reliable match settles, so the first restart is not required at per_pass.
    assert len(restarts) >= 2
    assert stamps[restarts[:2]].tolist() == [recorded_stamps[0]] * 2
    assert stamps[restarts[:2] - 1].tolist() == [recorded_stamps[-1]] * 2
    assert restarts[1] - restarts[0] == per_pass
    text = log.read_text()
    assert "stopped in pass" in text and "Traceback" not in text
    started, finished = [e for e in map(parse_event, out.read_text().splitlines()) if e]
    assert (started.kind, started["messages"], started["topics"]) == (
        EVENT_STARTED,
        per_pass,
        [topic],
    )
    assert finished.kind == EVENT_FINISHED and finished["code"] == EXIT_OK
    assert finished["passes"] >= 3 and finished["message"].startswith("stopped in pass")


@pytest.mark.timeout(60)
def test_a_replay_stopped_before_its_end_exits_130(bag, listener, tmp_path):
    node, executor = listener
    with open(tmp_path / "replay.log", "w") as fh:
        proc = start_replay(bag, "--rate", "0.1", "--topics", TOPIC_JOINT_STATES, log=fh)
        try:
            spin_until(executor, lambda: node.counts()[TOPIC_JOINT_STATES] > 0, timeout=40)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=20) == EXIT_INTERRUPTED
        finally:
            proc.kill()
            proc.wait()
    text = (tmp_path / "replay.log").read_text()
    assert "stopped in pass 1" in text and "Traceback" not in text


@pytest.mark.timeout(60)
def test_truncated_mcap_replays_its_complete_part(bag, listener, tmp_path):
    """No metadata.yaml, an .mcap cut short (a killed recorder): the whole chunks are replayed."""
    node, _ = listener
    source = read_raw_messages(bag).messages
    path = tmp_path / "long"
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with writer:
        topics = {m.topic: m for m in source}
        connections = {
            topic: writer.add_connection(
                topic, m.msgtype, typestore=typestore, offered_qos_profiles=list(m.offered_qos)
            )
            for topic, m in topics.items()
        }
        for k in range(3):
            for m in source:
                writer.write(connections[m.topic], m.log_time_ns + k * 2_000_000_000, m.data)
    (path / "metadata.yaml").unlink()
    mcap = path / "long.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size * 2 // 3])
    complete = read_raw_messages(path)
    kept = sum(m.topic == TOPIC_JOINT_STATES for m in complete.messages)
    assert not complete.complete and 0 < kept < 3 * len(source)
    text = replay(
        listener,
        path,
        "--rate",
        "4",
        "--topics",
        TOPIC_JOINT_STATES,
        expected={TOPIC_JOINT_STATES: kept},
        log=tmp_path / "replay.log",
    )
    assert node.counts()[TOPIC_JOINT_STATES] == kept
    assert "ends early" in text


def bad_inputs(bag: Path, tmp_path: Path) -> dict[str, tuple[list, str]]:
    """Case -> (rpr-replay arguments, expected part of the error line)."""
    (tmp_path / "plain").mkdir()
    (tmp_path / "notes.txt").write_text("no bag")
    (tmp_path / "garbage.mcap").write_bytes(b"not an mcap file at all")
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    mcap = next(cut.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    headless = tmp_path / "headless"
    shutil.copytree(cut, headless)
    (headless / "metadata.yaml").unlink()
    (headless / mcap.name).write_bytes(data[:400])
    return {
        "missing": ([tmp_path / "nothing"], "does not exist"),
        "plain directory": ([tmp_path / "plain"], "is not a rosbag2 bag"),
        "text file": ([tmp_path / "notes.txt"], "neither a rosbag2 bag directory nor an .mcap"),
        "not mcap": ([tmp_path / "garbage.mcap"], "is not an MCAP file"),
        "truncated": ([cut], "unreadable or truncated"),
        "truncated, no metadata, no whole chunk": ([headless], "holds no complete message"),
        "rate 0": ([bag, "--rate", "0"], "--rate=0.0 must be a finite number > 0"),
        "rate negative": ([bag, "--rate=-2"], "--rate=-2.0 must be"),
        "rate infinite": ([bag, "--rate", "inf"], "--rate=inf must be"),
        "unknown topic": (
            [bag, "--topics", TOPIC_JOINT_STATES, "/nope"],
            "topic '/nope' has no messages in",
        ),
    }


@pytest.mark.timeout(60)
def test_bad_inputs_give_one_line_and_exit_2(bag, tmp_path):
    cases = bad_inputs(bag, tmp_path)
    procs = {
        case: subprocess.Popen(
            [BIN / "rpr-replay", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for case, (args, _) in cases.items()
    }
    for case, proc in procs.items():
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 2, (case, err)
        assert err.count("\n") == 1 and err.startswith("rpr-replay: error: "), (case, err)
        assert cases[case][1] in err, (case, err)
        assert out == ""


def test_raw_messages_agree_with_the_other_readers(bag, recorded):
    counts = {topic: len(items) for topic, items in recorded.items()}
    # the bag also has connections without messages (the true states of a quiet run, the
    # parameter events of an untuned one); only the counts of the others are compared
    with_messages = {topic: n for topic, n in read_bag(bag).counts.items() if n}
    assert counts == with_messages == {t: n for t, n in read_messages_with_mcap(bag).items() if n}
    alone = read_raw_messages(next(bag.glob("*.mcap")))
    assert alone.complete and alone.messages == read_raw_messages(bag).messages


def test_unknown_topic_lists_the_bags_topics(bag, recorded):
    with pytest.raises(ReplayError, match="its topics are " + ", ".join(sorted(recorded))):
        make_plan(read_raw_messages(bag), str(bag), ["/nope"], clock=False)


def test_help():
    done = subprocess.run(
        [BIN / "rpr-replay", "--help"], capture_output=True, text=True, timeout=30
    )
    assert done.returncode == 0
    assert done.stdout.startswith("usage: rpr-replay") and "--wait-for-subscribers" in done.stdout
    assert "Exit codes:" in done.stdout


def test_clock_of_the_bag_is_replayed_instead(bag, recorded):
    plan = make_plan(read_raw_messages(bag), str(bag), None, clock=True)
    assert sum(topic == TOPIC_CLOCK for _, topic, _ in plan.events) == len(recorded[TOPIC_CLOCK])
    assert any("the bag's /clock is replayed" in notice for notice in plan.notices)


def test_plan_keeps_log_time_order_and_equal_times_together(bag, recorded):
    plan = make_plan(read_raw_messages(bag), str(bag), None, clock=False)
    offsets = [ns for ns, _, _ in plan.events]
    assert offsets[0] == 0 and offsets == sorted(offsets) and plan.duration_ns == offsets[-1]
    assert len(set(offsets)) == len(recorded[TOPIC_JOINT_STATES])
    assert plan.notices == []  # a complete bag, every topic with its recorded QoS


def test_recorded_qos_is_used():
    qos = replay_qos([offered_qos(STEP_QOS)])
    assert (qos.reliability, qos.history, qos.depth, qos.durability) == (
        STEP_QOS.reliability,
        STEP_QOS.history,
        1000,
        STEP_QOS.durability,
    )


def test_mixed_offers_give_a_profile_every_subscriber_matches():
    reliable = offered_qos(STEP_QOS)
    best_effort = reliable._replace(reliability=QosReliability.BEST_EFFORT, depth=10)
    qos = replay_qos([reliable, best_effort])
    assert qos.reliability.name == "BEST_EFFORT" and qos.depth == 1000


def test_missing_or_unknown_qos_falls_back_with_one_notice(bag, recorded):
    assert replay_qos([]) is None
    assert replay_qos([offered_qos(STEP_QOS)._replace(reliability=QosReliability.UNKNOWN)]) is None
    raw = read_raw_messages(bag)
    stripped = RawBag([m._replace(offered_qos=()) for m in raw.messages], complete=True)
    plan = make_plan(stripped, "bag", None, clock=False)
    assert all(qos == STEP_QOS for _, qos in plan.topics.values())
    assert [n for n in plan.notices if "no usable recorded QoS" in n] == [
        f"no usable recorded QoS for {', '.join(sorted(recorded))}; "
        "publishing reliable, keep-last 1000"
    ]
