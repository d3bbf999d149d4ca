"""Tests of the plant node (rpr_plant.plant_node).

In-process tests put the plant and a small fake controller on one executor
(explicit context from the ``ros_context`` fixture) and compare what arrives
on the topics with :func:`rpr_plant.dynamics.rk4_step` run offline with the
same efforts: the lockstep plant must reproduce it bit for bit.  Subprocess
tests run the ``rpr-plant`` console script against the same fake controller
and check exit codes, start-up parameter errors and ``--help``.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from support import DT_NS, effort_command_message, pose_message, stamp_from_ns, stamp_to_ns
from visualization_msgs.msg import Marker, MarkerArray

from rpr_interfaces.cdr import effort_command_cdr
from rpr_interfaces.contract import ERROR, OK, WARN
from rpr_interfaces.node_kit import ParameterError
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_CLOCK,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_PLATFORM_MARKERS,
    TOPIC_POSE,
)
from rpr_plant.dynamics import generalised_efforts, rk4_step
from rpr_plant.model import (
    ACTUATED_JOINTS,
    ManipulatorParams,
    platform_pose,
    project_onto_loop_closure,
    singularity_distance,
)
from rpr_plant.plant_node import PlantNode
from rpr_plant.plant_parameters import DEFAULT_INITIAL_Q

PLANT = Path(sys.executable).with_name("rpr-plant")
DT = 1e-3
DIAGNOSTIC_KEYS = {
    "mode",
    "step",
    "sim_time",
    "rejected_commands",
    "late_commands",
    "missing_commands",
    "timeouts",
    "timeout_policy",
    "last_timeout_latency",
}

Script = Callable[[int], list[JointState | bytes]]


def scripted_efforts(k: int) -> np.ndarray:
    """Efforts [T1, F1, F2] the fake controller answers state k with (varied per step)."""
    return np.array([20.0 * np.sin(0.3 * k), 15.0 - 0.5 * k, -8.0 + 0.25 * k])


def answer_all(k: int) -> list[JointState]:
    return [effort_command_message(k * DT_NS, scripted_efforts(k))]


class FakeController(Node):
    """Answers each /joint_states message with the commands ``script(k)``; records every topic."""

    def __init__(self, context, script: Script = answer_all) -> None:
        super().__init__("fake_controller", context=context)
        self.script = script
        self.states: list[JointState] = []
        self.poses: list[PoseStamped] = []
        self.clocks: list[Clock] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.markers: list[MarkerArray] = []
        self._pub = self.create_publisher(JointState, TOPIC_EFFORT_COMMANDS, STEP_QOS)
        self.create_subscription(JointState, TOPIC_JOINT_STATES, self._on_state, STEP_QOS)
        self.create_subscription(PoseStamped, TOPIC_POSE, self.poses.append, STEP_QOS)
        self.create_subscription(Clock, TOPIC_CLOCK, self.clocks.append, STEP_QOS)
        self.create_subscription(
            DiagnosticArray, TOPIC_DIAGNOSTICS, self.diagnostics.append, STEP_QOS
        )
        self.create_subscription(MarkerArray, TOPIC_PLATFORM_MARKERS, self.markers.append, STEP_QOS)

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        for command in self.script(stamp_to_ns(msg.header.stamp) // DT_NS):
            self._pub.publish(command)

    def received(self) -> int:
        """Messages taken so far, over every topic."""
        return sum(map(len, (self.states, self.poses, self.clocks, self.diagnostics, self.markers)))

    def plant_statuses(self):
        return [s for d in self.diagnostics for s in d.status if s.name == "plant"]


def run_in_process(
    context, overrides: list[Parameter], script: Script = answer_all
) -> tuple[PlantNode, FakeController]:
    """Run a plant and a fake controller on one executor until the plant finishes.

    PlantNode.run is bounded by the plant's own start-up and command timeouts.
    """
    plant = PlantNode(context=context, parameter_overrides=overrides)
    fake = FakeController(context, script)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(plant)
    executor.add_node(fake)
    try:
        plant.run(executor)
        assert plant.finished.done(), "plant did not finish"
        assert plant.flush()
        # every state the plant published (steps 0..step) and its last status, which may
        # come before the last states on a loaded machine (topics are not ordered together)
        end = time.monotonic() + 10.0
        while (
            not any(s.message == "run complete" for s in fake.plant_statuses())
            or len(fake.states) < plant.session.step + 1
        ) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        plant.destroy_node()
        fake.destroy_node()
    return plant, fake


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("rate", "eps", "steps"),
    [(0.0, 1.0, []), (250.0, 1.0, [0, 4, 8]), (50.0, 0.0087, [0])],
)
def test_markers_at_their_rate_of_simulated_time(ros_context, rate, eps, steps) -> None:
    """/platform/markers every round(1 / (rate dt)) steps from step 0, none at rate 0.

    P is the pose of the same stamp exactly; the platform is red exactly while
    the state's distance to the singularity (0.71 rad at the start) is below
    markers_eps.
    """
    overrides = [
        Parameter("duration", value=0.01),
        Parameter("markers_rate", value=rate),
        Parameter("markers_eps", value=eps),
    ]
    plant, fake = run_in_process(ros_context, overrides)
    assert plant.finished.result() == 0 and len(fake.states) == 11
    stamps = [stamp_to_ns(m.markers[0].header.stamp) for m in fake.markers]
    assert stamps == [k * DT_NS for k in steps]
    poses = {stamp_to_ns(p.header.stamp): p.pose for p in fake.poses}
    states = {stamp_to_ns(s.header.stamp): np.array(s.position) for s in fake.states}
    for ns, array in zip(stamps, fake.markers):
        by_key = {(m.ns, m.id): m for m in array.markers}
        assert by_key["P", 0].pose == poses[ns]
        red = by_key["singularity", 0].action == Marker.ADD
        assert red == (singularity_distance(states[ns]) < eps)


def offline_states(p: ManipulatorParams, q0, efforts: list[np.ndarray]):
    """States 0..len(efforts) of rk4_step from the projected initial pose at rest."""
    q, qd = project_onto_loop_closure(p, np.asarray(q0, dtype=float), np.zeros(5))
    states = [(q, qd)]
    for e in efforts:
        q, qd = rk4_step(p, q, qd, e, DT)
        states.append((q, qd))
    return states


def assert_states_equal(received: list[JointState], expected, applied: list[np.ndarray]) -> None:
    """Bit-identical positions, velocities; stamps k dt; effort = what ended at the state."""
    assert len(received) == len(expected)
    for k, (msg, (q, qd)) in enumerate(zip(received, expected)):
        assert stamp_to_ns(msg.header.stamp) == k * DT_NS
        assert list(msg.name) == ["theta1", "zeta1", "theta2", "zeta2", "theta3"]
        np.testing.assert_array_equal(np.array(msg.position), q, err_msg=f"q at step {k}")
        np.testing.assert_array_equal(np.array(msg.velocity), qd, err_msg=f"qd at step {k}")
        effort = np.zeros(5) if k == 0 else generalised_efforts(applied[k - 1])
        np.testing.assert_array_equal(np.array(msg.effort), effort, err_msg=f"effort at step {k}")


# ---------------------------------------------------------------------------
# In-process
# ---------------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_lockstep_matches_offline_rk4_bit_for_bit(ros_context):
    q0 = [1.0, 1.2, 1.7, 0.78, 5.5]
    params = ManipulatorParams(m5=1.25, gravity=9.0)
    plant, fake = run_in_process(
        ros_context,
        [
            Parameter("duration", value=0.05),
            Parameter("initial_q", value=q0),
            Parameter("manipulator.m5", value=1.25),
            Parameter("manipulator.gravity", value=9.0),
        ],
    )
    assert plant.finished.result() == 0
    steps = 50
    efforts = [scripted_efforts(k) for k in range(steps)]
    expected = offline_states(params, q0, efforts)
    assert_states_equal(fake.states, expected, efforts)
    assert (
        plant.session.step == steps and plant.session.loop_statistics() == {}
    )  # loop figures are realtime only
    assert [stamp_to_ns(c.clock) for c in fake.clocks] == [k * DT_NS for k in range(steps + 1)]
    assert len(fake.poses) == steps + 1
    for pose, (q, _) in zip(fake.poses, expected):
        want = pose_message(0, platform_pose(params, q)).pose
        assert pose.pose.position == want.position
        assert pose.pose.orientation == want.orientation
    final = fake.plant_statuses()[-1]
    assert final.level == OK and {kv.key for kv in final.values} == DIAGNOSTIC_KEYS
    assert plant.session.counters.rejected == plant.session.counters.stale == 0


def _command(names: list[str], effort: list[float], k: int) -> JointState:
    msg = JointState(name=names, effort=effort)
    msg.header.stamp = stamp_from_ns(k * DT_NS)
    return msg


ACTUATED = ["theta1", "zeta1", "zeta2"]


def _truncated(k: int) -> bytes:
    """The CDR bytes of a good command stamped k, cut in the joint names: the stamp is readable."""
    data = effort_command_cdr(k * DT_NS, np.ones(3))
    return data[: data.index(b"theta1") + 2]


BAD_COMMANDS: dict[str, tuple[Callable[[int], JointState | bytes], str]] = {
    "nan": (partial(_command, ACTUATED, [1.0, float("nan"), 2.0]), "non-finite"),
    "inf": (partial(_command, ACTUATED, [float("inf"), 0.0, 2.0]), "non-finite"),
    "-inf": (partial(_command, ACTUATED, [1.0, 0.0, float("-inf")]), "non-finite"),
    "short": (partial(_command, ACTUATED, [1.0, 2.0]), "has 2 values, expected 3"),
    "empty": (partial(_command, ACTUATED, []), "has 0 values, expected 3"),
    "extra joint": (partial(_command, ACTUATED + ["theta2"], [1.0, 2.0, 3.0, 4.0]), "names"),
    "permuted names": (partial(_command, ["zeta1", "theta1", "zeta2"], [1.0, 2.0, 3.0]), "names"),
    "wrong names": (partial(_command, ["a", "b", "c"], [1.0, 2.0, 3.0]), "names"),
    "truncated bytes": (_truncated, "truncated at name"),
}
"""Unusable commands for the awaited step: built from the step, and what the rejection says."""
BAD_STEP = 2


@pytest.mark.timeout(60)
@pytest.mark.parametrize("variant", sorted(BAD_COMMANDS))
def test_bad_command_is_rejected_and_last_good_held(ros_context, variant):
    bad, reason = BAD_COMMANDS[variant]

    def script(k: int) -> list[JointState | bytes]:
        return [bad(k)] if k == BAD_STEP else answer_all(k)

    plant, fake = run_in_process(ros_context, [Parameter("duration", value=0.005)], script)
    assert plant.finished.result() == 0
    assert plant.session.counters.rejected == 1
    applied = [scripted_efforts(k) for k in range(5)]
    applied[BAD_STEP] = applied[BAD_STEP - 1]
    assert_states_equal(
        fake.states, offline_states(ManipulatorParams(), DEFAULT_INITIAL_Q, applied), applied
    )
    warnings = [s for s in fake.plant_statuses() if s.level == WARN and "rejected" in s.message]
    assert len(warnings) == 1 and reason in warnings[0].message
    final = {kv.key: kv.value for kv in fake.plant_statuses()[-1].values}
    assert final["rejected_commands"] == "1"


@pytest.mark.timeout(60)
def test_unreadable_command_bytes_are_rejected_and_answer_no_step(ros_context):
    """Truncated bytes are rejected; without a readable stamp they answer no step (stale)."""
    plant = PlantNode(context=ros_context, parameter_overrides=[Parameter("duration", value=0.005)])
    sender = Node("sender", context=ros_context)
    pub = sender.create_publisher(JointState, TOPIC_EFFORT_COMMANDS, STEP_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    executor.add_node(sender)

    def spin_until(condition, what: str) -> None:
        end = time.monotonic() + 10.0
        while not condition():
            assert time.monotonic() < end, f"timed out waiting for {what}"
            executor.spin_once(timeout_sec=0.01)

    try:
        spin_until(lambda: pub.get_subscription_count() == 1, "the plant's reader")
        unreadable = [effort_command_cdr(0, np.ones(3))[:30], b"\x00\x01\x00\x00\x01"]
        for count, data in enumerate(unreadable, start=1):  # the stamp readable, then not
            pub.publish(data)
            spin_until(lambda: plant.session.counters.rejected == count, f"rejection {count}")
        # No run has started (nothing reads /joint_states), so both answer no awaited step.
        assert plant.session.counters.stale == 2 and not plant.session.started
        np.testing.assert_array_equal(plant.session.held, np.zeros(3))
    finally:
        executor.shutdown()
        sender.destroy_node()
        plant.destroy_node()


@pytest.mark.timeout(60)
def test_first_command_rejected_holds_zeros_and_stale_ones_are_ignored(ros_context):
    def script(k: int) -> list[JointState]:
        if k == 0:
            return [_command(ACTUATED, [float("nan")] * 3, 0)]
        stale = effort_command_message((k + 7) * DT_NS, np.full(3, 1e3))
        return [stale] + answer_all(k)

    plant, fake = run_in_process(ros_context, [Parameter("duration", value=0.004)], script)
    assert plant.finished.result() == 0
    # The plant reads commands one deep (only the newest matters), so a stale command that is
    # superseded before the callback runs is dropped by DDS instead of being counted.
    assert plant.session.counters.rejected == 1 and plant.session.counters.stale <= 4
    applied = [np.zeros(3)] + [scripted_efforts(k) for k in range(1, 4)]
    assert_states_equal(
        fake.states, offline_states(ManipulatorParams(), DEFAULT_INITIAL_Q, applied), applied
    )
    assert fake.plant_statuses()[-1].level == WARN


@pytest.mark.timeout(60)
def test_realtime_counts_missing_commands_and_timeouts(ros_context):
    def script(k: int) -> list[JointState]:
        return answer_all(k) if k < 20 or 30 <= k < 40 else []

    plant, fake = run_in_process(
        ros_context,
        [
            Parameter("mode", value="realtime"),
            Parameter("duration", value=0.2),
            Parameter("command_timeout", value=0.05),
            Parameter("startup_timeout", value=10.0),
        ],
        script,
    )
    assert plant.finished.result() == 0
    assert len(fake.states) == 201 and plant.session.step == 200
    assert [stamp_to_ns(m.header.stamp) for m in fake.states] == [k * DT_NS for k in range(201)]
    c = plant.session.counters
    # 171 states go unanswered by the script; on a loaded machine a scripted answer can also
    # arrive after the plant has moved on and be superseded (one-deep reader), so >= 171.
    assert 201 - 20 - 10 <= c.missing <= 201 and c.rejected == 0
    # 160 unanswered steps take 0.16 s of wall time on schedule, past the 0.05 s command
    # timeout; a plant that fell behind its schedule (overruns) catches up in a burst that may
    # end before the timeout does
    assert c.timeouts >= 1 or c.overruns > 0
    final = {kv.key: kv.value for kv in fake.plant_statuses()[-1].values}
    assert final["missing_commands"] == str(c.missing) and final["mode"] == "realtime"
    assert final["late_commands"] == str(c.late)
    # Each step integrates the efforts it reports as applied (the command held, or the policy's
    # zeros), whether it was integrated when its command arrived or at its deadline.
    for k in range(1, 201):
        before, after = fake.states[k - 1], fake.states[k]
        applied = np.array(after.effort)[list(ACTUATED_JOINTS)]
        q, qd = rk4_step(
            ManipulatorParams(), np.array(before.position), np.array(before.velocity), applied, DT
        )
        np.testing.assert_array_equal(np.array(after.position), q, err_msg=f"q at step {k}")
        np.testing.assert_array_equal(np.array(after.velocity), qd, err_msg=f"qd at step {k}")
    # The plant's own loop figures [us]: jitter over the 200 step periods, latency over the
    # answered steps (none, if a loaded machine delayed every scripted answer: see above).
    stats = plant.session.loop_statistics()
    answered = 201 - c.missing
    assert set(stats) == {"jitter_p99"} | ({"latency_p50", "latency_p99"} if answered else set())
    assert stats["jitter_p99"] >= 0.0
    if answered:
        assert 0.0 < stats["latency_p50"] <= stats["latency_p99"]


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    "name, value, fragment",
    [
        ("initial_q", [1.0, 1.2, 1.7, 0.78], "initial_q"),
        ("initial_q", [1.0, -1.2, 1.7, 0.78, 5.5], "zeta1, zeta2 > 0"),
        ("mode", "fast", "lockstep, realtime"),
        ("dt", 0.5, "dt"),
        ("duration", 1e-4, "shorter than one step"),
        ("manipulator.a", -1.0, "a=-1.0 must be > 0"),
        ("required_subscribers", 0, "required_subscribers"),
        (
            "cpu_wakeup_latency_us",
            -2,
            r"cpu_wakeup_latency_us=-2 is outside the accepted range \[-1, 2e\+09\]",
        ),
        (
            "realtime_priority",
            100,
            r"realtime_priority=100 is outside the accepted range \[0, 99\]",
        ),
    ],
)
def test_invalid_parameter_raises_one_clear_error(ros_context, name, value, fragment):
    with pytest.raises(ParameterError, match=fragment) as info:
        PlantNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------------------
# Subprocess: the rpr-plant console script
# ---------------------------------------------------------------------------


def drain(executor: SingleThreadedExecutor, fake: FakeController, end: float) -> None:
    """Take what the exited plant delivered but the fake has not read yet.

    A loaded machine can leave part of a realtime run's 1 kHz messages in the reader's
    queue (reliable, 1000 deep) when the plant exits; spin until 0.5 s pass without one.
    """
    received = fake.received()
    quiet_since = time.monotonic()
    while time.monotonic() < min(end, quiet_since + 0.5):
        executor.spin_once(timeout_sec=0.01)
        if fake.received() != received:
            received = fake.received()
            quiet_since = time.monotonic()


def run_plant_process(
    context, ros_args: list[str], script: Script | None = answer_all, timeout: float = 30.0
) -> tuple[int, str, FakeController | None]:
    """Start rpr-plant and serve it with a fake controller (if ``script``): (code, output, fake)."""
    proc = subprocess.Popen(
        [str(PLANT), "--ros-args", *ros_args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    fake = FakeController(context, script) if script is not None else None
    executor = SingleThreadedExecutor(context=context)
    if fake is not None:
        executor.add_node(fake)
    try:
        end = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        if proc.poll() is None:
            proc.kill()
        elif fake is not None:
            drain(executor, fake, time.monotonic() + 10.0)
        output = proc.communicate(timeout=10)[0]
    finally:
        executor.shutdown()
        if fake is not None:
            fake.destroy_node()
    return proc.returncode, output, fake


@pytest.mark.timeout(60)
def test_console_script_lockstep_run_exits_0(ros_context):
    code, output, fake = run_plant_process(ros_context, ["-p", "duration:=0.02"])
    assert code == 0, output
    assert len(fake.states) == 21
    assert "finished (run complete): 20 steps" in output
    assert "Traceback" not in output


@pytest.mark.timeout(60)
def test_console_script_command_timeout_exits_3(ros_context):
    def script(k: int) -> list[JointState]:
        return answer_all(k) if k < 3 else []

    code, output, fake = run_plant_process(
        ros_context, ["-p", "duration:=0.02", "-p", "command_timeout:=0.5"], script, timeout=20.0
    )
    assert code == 3, output
    assert "command timeout: no command for step 3" in output
    assert len(fake.states) == 4
    errors = [s for s in fake.plant_statuses() if s.level == ERROR]
    assert errors and "command timeout" in errors[-1].message
    assert "Traceback" not in output


@pytest.mark.timeout(60)
def test_console_script_startup_timeout_exits_3(ros_context):
    code, output, _ = run_plant_process(
        ros_context, ["-p", "startup_timeout:=0.5"], None, timeout=20.0
    )
    assert code == 3, output
    assert "start-up timeout" in output and "Traceback" not in output


@pytest.mark.timeout(60)
def test_console_script_realtime_run_reports_counts(ros_context):
    code, output, fake = run_plant_process(
        ros_context, ["-p", "mode:=realtime", "-p", "duration:=0.2"]
    )
    assert code == 0, output
    assert len(fake.states) == 201
    summary = [line for line in output.splitlines() if "finished (run complete)" in line]
    assert len(summary) == 1 and "late" in summary[0] and "missing" in summary[0]
    # Held or refused (this depends on the machine), the request's outcome is logged once.
    outcome = (
        r"(holding a CPU wake-up latency request|could not request a CPU wake-up latency) of 0 us"
    )
    assert len(re.findall(outcome, output)) == 1, output
    fifo = r"(SCHED_FIFO priority 50 for the loop thread|could not use SCHED_FIFO priority 50)"
    assert len(re.findall(fifo, output)) == 1, output
    # The latency figures need an answered step; a loaded machine may delay every answer.
    loop = r"latency p50 \d+ us, latency p99 \d+ us, jitter p99 \d+ us$"
    assert re.search(
        loop if "missing 201," not in summary[0] else r"jitter p99 \d+ us$", summary[0]
    ), summary[0]
    final = {kv.key: kv.value for kv in fake.plant_statuses()[-1].values}
    assert final["mode"] == "realtime" and final["step"] == "200"


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "ros_args, fragment",
    [
        (["-p", "dt:=-1.0"], "dt"),
        (["-p", "initial_q:=[1.0, 1.2, 1.7, 0.78]"], "initial_q"),
        (["-p", "mode:=fast"], "mode"),
    ],
)
def test_console_script_bad_parameter_exits_2_with_one_line(ros_domain, ros_args, fragment):
    proc = subprocess.run(
        [str(PLANT), "--ros-args", *ros_args], capture_output=True, text=True, timeout=30
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


@pytest.mark.timeout(30)
def test_console_script_help(ros_domain):
    proc = subprocess.run([str(PLANT), "--help"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0
    for name in (
        "mode",
        "dt",
        "duration",
        "initial_q",
        "command_timeout",
        "publish_clock",
        "required_subscribers",
        "startup_timeout",
        "cpu_wakeup_latency_us",
        "realtime_priority",
        "manipulator.gravity",
    ):
        assert name in proc.stdout
