"""The forward_command interface (ros2_control's forward command controllers), end to end.

References: rclpy's serialize_message / deserialize_message and rosbags' CDR
codec for the Float64MultiArray bytes; the offline zoh engine
(:func:`rpr_analysis.offline.simulate`) for the controller's efforts and the
offline RK4 (:func:`rpr_plant.dynamics.rk4_step`) for the plant's states; a
joint_state run through the same nodes for the forward_command run.  Float64
values pass through CDR unchanged, so codec comparisons are exact.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from support import DT_NS, run_messages, run_scenario

from rpr_analysis.bagio import BagError, read_bag, read_messages_with_mcap, read_raw_messages
from rpr_analysis.offline import TimeSeries, simulate
from rpr_analysis.record import offered_qos
from rpr_analysis.run import interface_topics, read_events
from rpr_analysis.scenarios import load_manipulator, load_scenario, node_parameters
from rpr_control.controller_node import ControllerNode
from rpr_interfaces.cdr import (
    CdrError,
    MessageError,
    decode_float64_multi_array,
    encode_float64_multi_array,
    forward_command_cdr,
    joint_state_cdr,
    parse_forward_command,
    parse_joint_state,
    step_time_ns,
)
from rpr_interfaces.command_interface import (
    FORWARD_COMMAND,
    FORWARD_COMMAND_TYPE,
    TOPIC_FORWARD_COMMANDS,
    actuated_order,
    check_command_topic,
)
from rpr_interfaces.contract import (
    ACTUATED_JOINT_NAMES,
    CONTROLLER_STATUS,
    EVENT_FINISHED,
    EVENT_STARTED,
    EXIT_OK,
    JOINT_NAMES,
    WARN,
    parse_event,
)
from rpr_interfaces.node_kit import ParameterError
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    RECORDED_TOPIC_TYPES,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_TRACKING_ERROR,
    TOPIC_TYPES,
)
from rpr_plant.dynamics import generalised_efforts, rk4_step
from rpr_plant.model import ManipulatorParams, project_onto_loop_closure
from rpr_plant.plant_node import PlantNode
from rpr_plant.plant_parameters import DEFAULT_INITIAL_Q
from rpr_plant.stepping import LockstepSession, PlantSettings, Startup, StartupGate

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
RNG = np.random.default_rng(16)
DT = 1e-3
WAIT_S = 30.0
"""Bound [s] on every wait for a message or a process (the machine is shared)."""
BIN = Path(sys.executable).parent
FORWARD = [Parameter("command_interface", value=FORWARD_COMMAND)]


def scripted_efforts(k: int) -> np.ndarray:
    """Efforts [T1, F1, F2] the fake controller answers state k with (varied per step)."""
    return np.array([20.0 * np.sin(0.3 * k), 15.0 - 0.5 * k, -8.0 + 0.25 * k])


def spin_until(executor, done: Callable[[], bool], what: str, timeout: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        executor.spin_once(timeout_sec=0.02)


# ---------------------------------------------------------------------------
# The bytes
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("count", [0, 1, 3, 7])
def test_float64_multi_array_bytes_read_back_with_rclpy_and_rosbags(count: int) -> None:
    values = RNG.normal(size=count) * 1e3
    data = encode_float64_multi_array(values)
    msg = deserialize_message(data, Float64MultiArray)
    assert list(msg.data) == values.tolist()
    assert (list(msg.layout.dim), msg.layout.data_offset) == ([], 0)
    theirs = TYPESTORE.deserialize_cdr(data, FORWARD_COMMAND_TYPE)  # refuses trailing bytes
    assert theirs.data.tolist() == values.tolist() and list(theirs.layout.dim) == []
    np.testing.assert_array_equal(decode_float64_multi_array(data), values)


@pytest.mark.parametrize("labels", [[], ["joints"], ["a", "bb", "ccc", "zeta\u2081"]])
def test_decoding_reads_any_layout_as_rclpy_and_rosbags_write_it(labels: list[str]) -> None:
    values = RNG.normal(size=3)
    msg = Float64MultiArray(data=values.tolist())
    msg.layout.dim = [MultiArrayDimension(label=s, size=3, stride=3) for s in labels]
    msg.layout.data_offset = 5
    ours = decode_float64_multi_array(serialize_message(msg))
    np.testing.assert_array_equal(ours, values)
    theirs = TYPESTORE.serialize_cdr(
        TYPESTORE.deserialize_cdr(serialize_message(msg), FORWARD_COMMAND_TYPE),
        FORWARD_COMMAND_TYPE,
    )
    np.testing.assert_array_equal(decode_float64_multi_array(theirs), values)
    np.testing.assert_array_equal(parse_forward_command(msg), values)  # the object path too


def test_every_truncation_is_an_error_that_says_where() -> None:
    msg = Float64MultiArray(data=[1.0, 2.0, 3.0])
    msg.layout.dim = [MultiArrayDimension(label="joints", size=3, stride=3)]
    with_layout = bytes(  # exact length, unlike rclpy's bytes
        TYPESTORE.serialize_cdr(
            TYPESTORE.deserialize_cdr(serialize_message(msg), FORWARD_COMMAND_TYPE),
            FORWARD_COMMAND_TYPE,
        )
    )
    for whole in (forward_command_cdr(np.array([1.0, 2.0, 3.0])), with_layout):
        np.testing.assert_array_equal(decode_float64_multi_array(whole), [1.0, 2.0, 3.0])
        for end in range(4, len(whole)):
            with pytest.raises(CdrError, match="^truncated at "):
                decode_float64_multi_array(whole[:end])
            with pytest.raises(MessageError, match="^unreadable Float64MultiArray: truncated at"):
                parse_forward_command(whole[:end])
    with pytest.raises(MessageError, match="not little-endian CDR"):
        parse_forward_command(b"\x00\x00\x00\x00" + bytes(12))


@pytest.mark.parametrize(
    "values, words",
    [
        ([1.0, math.nan, 2.0], r"holds a non-finite value \(\[1.0, nan, 2.0\]\)"),
        ([math.inf, 0.0, 2.0], "holds a non-finite value"),
        ([1.0, 2.0], "has 2 values, expected 3"),
        ([1.0, 2.0, 3.0, 4.0], "has 4 values, expected 3"),
        ([], "has 0 values, expected 3"),
    ],
)
def test_unusable_forward_commands_say_why(values: list[float], words: str) -> None:
    with pytest.raises(MessageError, match=f"^forward command {words}"):
        parse_forward_command(forward_command_cdr(np.array(values)))


def shuffled_state(
    ns: int, q: np.ndarray, qd: np.ndarray, rng: np.random.Generator, extra: int
) -> JointState:
    """A /joint_states message as joint_state_broadcaster may send it: any order, more joints.

    The extra joints hold NaN positions and velocities: they must be ignored.
    """
    names = list(JOINT_NAMES) + [f"gripper_{i}" for i in range(extra)]
    position = list(q) + [math.nan] * extra
    velocity = list(qd) + [math.nan] * extra
    order = rng.permutation(len(names))
    msg = JointState(
        name=[names[i] for i in order],
        position=[float(position[i]) for i in order],
        velocity=[float(velocity[i]) for i in order],
        effort=[0.0] * len(names),
    )
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    return msg


@pytest.mark.parametrize("extra", [0, 1, 4])
def test_joint_states_are_read_by_name_in_any_order(extra: int) -> None:
    q, qd = np.array([1.0, 1.2, 1.7, 0.78, 5.5]), RNG.normal(size=5)
    ns = 7 * DT_NS
    rng = np.random.default_rng(extra)
    for _ in range(5):
        msg = shuffled_state(ns, q, qd, rng, extra)
        for form in (msg, serialize_message(msg)):
            got_ns, got_q, got_qd = parse_joint_state(form)
            assert got_ns == ns
            np.testing.assert_array_equal(got_q, q)
            np.testing.assert_array_equal(got_qd, qd)


def test_joint_states_lacking_a_joint_or_naming_one_twice_are_refused() -> None:
    q, qd = np.array([1.0, 1.2, 1.7, 0.78, 5.5]), np.zeros(5)
    lacking = JointState(name=["theta1", "zeta1", "zeta2", "theta3"], position=q[[0, 1, 3, 4]])
    lacking.velocity = [0.0] * 4
    with pytest.raises(MessageError, match=r"lack \['theta2'\]"):
        parse_joint_state(serialize_message(lacking))
    twice = JointState(name=[*JOINT_NAMES, "zeta1"], position=[*q, 2.0], velocity=[*qd, 0.0])
    with pytest.raises(MessageError, match=r"name \['zeta1'\] more than once"):
        parse_joint_state(serialize_message(twice))
    short = JointState(name=[*JOINT_NAMES, "gripper"], position=list(q), velocity=[*qd, 0.0])
    with pytest.raises(MessageError, match="position has 5 values, expected 6"):
        parse_joint_state(serialize_message(short))
    nan_q = q.copy()
    nan_q[2] = math.nan
    with pytest.raises(MessageError, match="non-finite"):
        parse_joint_state(shuffled_state(0, nan_q, qd, np.random.default_rng(1), 2))
    state = joint_state_cdr(0, q, qd, np.zeros(5))  # the plant's own order: the fast path
    np.testing.assert_array_equal(parse_joint_state(state)[1], q)


def test_actuated_joints_order_the_values_and_must_name_each_once() -> None:
    efforts = np.array([10.0, 20.0, 30.0])  # T1, F1, F2
    np.testing.assert_array_equal(efforts[actuated_order(ACTUATED_JOINT_NAMES)], efforts)
    np.testing.assert_array_equal(
        efforts[actuated_order(["zeta2", "theta1", "zeta1"])], [30.0, 10.0, 20.0]
    )
    for bad in (["theta1", "zeta1"], ["theta1", "theta1", "zeta2"], ["theta1", "zeta1", "theta2"]):
        with pytest.raises(ValueError, match=r"^parameter actuated_joints=.* exactly once"):
            actuated_order(bad)


@pytest.mark.parametrize("topic", ["/effort_controller/commands", "/a", "/arm_2/_cmd"])
def test_absolute_topic_names_are_accepted(topic: str) -> None:
    assert check_command_topic(topic) == topic


@pytest.mark.parametrize("topic", ["", "/", "effort/commands", "/a//b", "/a/2b", "/a b", "/a/"])
def test_other_topic_names_are_refused_in_one_sentence(topic: str) -> None:
    with pytest.raises(ValueError, match=r"^parameter command_topic=.* absolute ROS topic name"):
        check_command_topic(topic)


def lockstep_settings(steps: int) -> PlantSettings:
    return PlantSettings.from_values(
        mode="lockstep",
        dt=DT,
        duration=steps * DT,
        command_timeout=0.5,
        timeout_policy="zero_effort",
        initial_q=DEFAULT_INITIAL_Q,
        manipulator=ManipulatorParams().to_dict(),
    )


def test_unstamped_commands_pair_with_the_states_as_stamped_ones_do() -> None:
    """Lockstep: stamping each command like the newest state is the stamped protocol."""
    stamped, unstamped = (
        LockstepSession(lockstep_settings(6)),
        LockstepSession(lockstep_settings(6)),
    )
    for session in (stamped, unstamped):
        session.start(0)
    for k in range(7):
        assert unstamped.newest_stamp_ns() == step_time_ns(k, DT_NS)
        a = stamped.command(step_time_ns(k, DT_NS), scripted_efforts(k), k)
        b = unstamped.command(unstamped.newest_stamp_ns(), scripted_efforts(k), k)
        if k < 6:
            assert (a.step, b.step) == (k + 1, k + 1)
            np.testing.assert_array_equal(a.q, b.q)
            np.testing.assert_array_equal(a.qd, b.qd)
        else:  # the command for the last state ends the run
            assert a.code == b.code == EXIT_OK
    # The zero command the controller sends when it stops comes after the end: not taken.
    assert unstamped.command(unstamped.newest_stamp_ns(), np.zeros(3), 7) is None
    assert unstamped.counters.stale == 1 and unstamped.step == 6


def test_start_up_timeout_names_the_forward_command_topic() -> None:
    gate = StartupGate(1, 0.1, 0, TOPIC_FORWARD_COMMANDS)
    assert gate.check(1, 0, 200_000_000) is Startup.TIMEOUT
    assert f"and {TOPIC_FORWARD_COMMANDS} has 0 publisher(s)" in gate.reason(1, 0)


# ---------------------------------------------------------------------------
# The controller node
# ---------------------------------------------------------------------------


def scenario_five() -> tuple[dict[str, Any], TimeSeries]:
    scenario, plant = load_scenario("5"), load_manipulator()
    return node_parameters(scenario, plant)["controller"], simulate(scenario, plant, "zoh")


class CommandListener:
    """A test node that publishes /joint_states and keeps every forward command, in order."""

    def __init__(self, context: rclpy.Context, topic: str = TOPIC_FORWARD_COMMANDS) -> None:
        self.node = rclpy.create_node("listener", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.commands: list[np.ndarray] = []
        self.pub = self.node.create_publisher(JointState, TOPIC_JOINT_STATES, STEP_QOS)
        self.sub = self.node.create_subscription(
            Float64MultiArray, topic, lambda m: self.commands.append(np.array(m.data)), STEP_QOS
        )

    def wait_for_controller(self) -> None:
        spin_until(
            self.executor,
            lambda: self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0,
            "the controller's endpoints",
        )

    def step(self, msg: JointState) -> np.ndarray:
        count = len(self.commands)
        self.pub.publish(msg)
        spin_until(self.executor, lambda: len(self.commands) > count, "a forward command")
        assert len(self.commands) == count + 1
        return self.commands[-1]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.mark.timeout(120)
def test_controller_answers_shuffled_states_with_commands_in_actuated_joints_order(
    ros_context: rclpy.Context,
) -> None:
    # k = 0..40 contiguous (the law's integral, if any, has memory); efforts to 1e-9 as
    # test_controller_node's: t = ns * 1e-9 in the node, k dt offline (one ulp apart).
    params, ts = scenario_five()
    joints = ["zeta2", "theta1", "zeta1"]
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    overrides += [*FORWARD, Parameter("actuated_joints", value=joints)]
    controller = ControllerNode(context=ros_context, parameter_overrides=overrides)
    listener = CommandListener(ros_context)
    listener.executor.add_node(controller)
    try:
        listener.wait_for_controller()
        rng = np.random.default_rng(5)
        for k in range(41):
            msg = shuffled_state(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k], rng, extra=k % 3)
            command = listener.step(msg)
            want = dict(zip(ACTUATED_JOINT_NAMES, ts.efforts[k]))
            np.testing.assert_allclose(
                command, [want[j] for j in joints], rtol=0.0, atol=1e-9, err_msg=f"k={k}"
            )
        assert controller.answered == 41 and controller.rejected == 0
    finally:
        listener.close()
        controller.destroy_node()


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("command_interface", "ros2_control", "is not one of joint_state, forward_command"),
        ("command_topic", "effort_controller/commands", "absolute ROS topic name"),
        ("actuated_joints", ["theta1", "zeta1", "theta2"], "exactly once"),
    ],
)
def test_bad_command_parameters_are_refused_by_both_nodes(
    ros_context: rclpy.Context, name: str, value: Any, words: str
) -> None:
    makers = [ControllerNode] if name == "actuated_joints" else [ControllerNode, PlantNode]
    for make in makers:
        with pytest.raises(ParameterError, match=f"^parameter {name}=.*{words}"):
            make(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


@pytest.mark.timeout(120)
def test_controller_sends_one_zero_command_when_stopped(ros_context: rclpy.Context) -> None:
    """ros2_control holds the last command forever: SIGINT makes the controller send zeros."""
    params, ts = scenario_five()
    spelled = []
    for key, value in {**params, "command_interface": FORWARD_COMMAND}.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif isinstance(value, list):
            value = "[" + ",".join(repr(float(x)) for x in value) + "]"
        spelled += ["-p", f"{key}:={value}"]
    proc = subprocess.Popen(
        [str(BIN / "rpr-controller"), "--ros-args", *spelled],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    listener = CommandListener(ros_context)
    try:
        listener.wait_for_controller()
        for k in (0, 1):
            command = listener.step(shuffled_state(k * DT_NS, ts.q[k], ts.qd[k], RNG, 1))
            np.testing.assert_allclose(command, ts.efforts[k], rtol=0.0, atol=1e-9)
            assert np.any(command != 0.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=WAIT_S)
        # It waited for the listener's acknowledgement before it exited: the zero is here.
        spin_until(listener.executor, lambda: len(listener.commands) >= 3, "the zero command")
        listener.executor.spin_once(timeout_sec=0.1)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        listener.close()
    assert proc.returncode == EXIT_OK, stderr
    assert "Traceback" not in stderr and "not acknowledged" not in stderr
    assert len(listener.commands) == 3
    np.testing.assert_array_equal(listener.commands[-1], np.zeros(3))
    events = [e for e in map(parse_event, stdout.splitlines()) if e is not None]
    assert [e.kind for e in events] == [EVENT_STARTED, EVENT_FINISHED]
    assert events[-1]["answered"] == 2


# ---------------------------------------------------------------------------
# The plant node
# ---------------------------------------------------------------------------


class FakeForwardController(Node):
    """Answers the k-th /joint_states message with ``script(k)``: forward command bytes."""

    def __init__(self, context, script: Callable[[int], bytes]) -> None:
        super().__init__("fake_forward_controller", context=context)
        self.script = script
        self.states: list[JointState] = []
        self.rejections: list[str] = []
        self._pub = self.create_publisher(Float64MultiArray, TOPIC_FORWARD_COMMANDS, STEP_QOS)
        self.create_subscription(JointState, TOPIC_JOINT_STATES, self._on_state, STEP_QOS)
        self.create_subscription(DiagnosticArray, TOPIC_DIAGNOSTICS, self._on_diagnostics, STEP_QOS)

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        self._pub.publish(self.script(len(self.states) - 1))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == "plant" and status.level == WARN and "rejected" in status.message:
                self.rejections.append(status.message)


def run_forward_plant(context, script: Callable[[int], bytes], duration: float):
    plant = PlantNode(
        context=context, parameter_overrides=[*FORWARD, Parameter("duration", value=duration)]
    )
    fake = FakeForwardController(context, script)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(plant)
    executor.add_node(fake)
    try:
        plant.run(executor)  # bounded by the plant's start-up and command timeouts
        assert plant.finished.done() and plant.flush()
        steps = plant.session.step
        spin_until(executor, lambda: len(fake.states) == steps + 1, "the last state")
    finally:
        executor.shutdown()
        plant.destroy_node()
        fake.destroy_node()
    return plant, fake


def assert_states_follow_rk4(states: list[JointState], applied: list[np.ndarray]) -> None:
    """States 0..N are the offline RK4 from the start with ``applied`` held, bit for bit."""
    p = ManipulatorParams()
    q, qd = project_onto_loop_closure(p, np.array(DEFAULT_INITIAL_Q), np.zeros(5))
    assert len(states) == len(applied) + 1
    for k, msg in enumerate(states):
        assert (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) == k * DT_NS
        np.testing.assert_array_equal(msg.position, q, err_msg=f"q at step {k}")
        np.testing.assert_array_equal(msg.velocity, qd, err_msg=f"qd at step {k}")
        effort = np.zeros(5) if k == 0 else generalised_efforts(applied[k - 1])
        np.testing.assert_array_equal(msg.effort, effort, err_msg=f"effort at step {k}")
        if k < len(applied):
            q, qd = rk4_step(p, q, qd, applied[k], DT)


@pytest.mark.timeout(60)
def test_lockstep_plant_steps_with_forward_commands_bit_for_bit(ros_context) -> None:
    plant, fake = run_forward_plant(
        ros_context, lambda k: forward_command_cdr(scripted_efforts(k)), 0.03
    )
    assert plant.finished.result() == 0
    c = plant.session.counters
    assert (plant.session.step, c.rejected, c.stale, c.timeouts) == (30, 0, 0, 0)
    assert_states_follow_rk4(fake.states, [scripted_efforts(k) for k in range(30)])


BAD_STEP = 2
BAD_FORWARD: dict[str, tuple[bytes, str]] = {
    "nan": (forward_command_cdr(np.array([1.0, math.nan, 2.0])), "non-finite"),
    "inf": (forward_command_cdr(np.array([math.inf, 0.0, 2.0])), "non-finite"),
    "short": (forward_command_cdr(np.array([1.0, 2.0])), "has 2 values, expected 3"),
    "long": (forward_command_cdr(np.ones(5)), "has 5 values, expected 3"),
    "truncated": (forward_command_cdr(np.ones(3))[:20], "unreadable Float64MultiArray"),
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("variant", sorted(BAD_FORWARD))
def test_bad_forward_command_is_rejected_with_a_reason_and_last_good_held(
    ros_context, variant: str
) -> None:
    bad, reason = BAD_FORWARD[variant]

    def script(k: int) -> bytes:
        return bad if k == BAD_STEP else forward_command_cdr(scripted_efforts(k))

    plant, fake = run_forward_plant(ros_context, script, 0.005)
    assert plant.finished.result() == 0
    # The bad command still answers its state (the held one is integrated): no stale count.
    assert (plant.session.counters.rejected, plant.session.counters.stale) == (1, 0)
    applied = [scripted_efforts(k) for k in range(5)]
    applied[BAD_STEP] = applied[BAD_STEP - 1]
    assert_states_follow_rk4(fake.states, applied)
    assert len(fake.rejections) == 1 and reason in fake.rejections[0]


# ---------------------------------------------------------------------------
# Bags of forward-command runs
# ---------------------------------------------------------------------------


def test_run_topics_swap_the_command_topic() -> None:
    recorded, controller = interface_topics(FORWARD_COMMAND)
    assert TOPIC_FORWARD_COMMANDS in recorded and TOPIC_EFFORT_COMMANDS not in recorded
    assert set(recorded) == set(RECORDED_TOPIC_TYPES) - {TOPIC_EFFORT_COMMANDS} | {
        TOPIC_FORWARD_COMMANDS
    }
    assert TOPIC_FORWARD_COMMANDS in controller and TOPIC_EFFORT_COMMANDS not in controller
    assert interface_topics("joint_state")[0] == list(RECORDED_TOPIC_TYPES)


def forward_messages(series: TimeSeries, plant: ManipulatorParams, skip: set[int] = frozenset()):
    """(topic, log time, type, CDR bytes) of a run as rpr-record logs a forward-command one.

    test_bagio's messages of the run, with the commands unstamped and logged
    1 ns after the newest log time; ``skip``: states the controller does not
    answer (realtime).
    """
    newest = -1
    for topic, ns, msg in run_messages(series, plant):
        answer = topic in (TOPIC_EFFORT_COMMANDS, TOPIC_DESIRED_POSE, TOPIC_TRACKING_ERROR) or (
            topic == TOPIC_DIAGNOSTICS and msg.status[0].name == CONTROLLER_STATUS
        )
        if answer and ns // DT_NS in skip:
            continue
        if topic == TOPIC_EFFORT_COMMANDS:
            data = encode_float64_multi_array(np.asarray(msg.effort))
            yield TOPIC_FORWARD_COMMANDS, newest + 1, FORWARD_COMMAND_TYPE, data
            newest += 1
            continue
        newest = max(newest, ns)
        yield topic, ns, TOPIC_TYPES[topic], TYPESTORE.serialize_cdr(msg, TOPIC_TYPES[topic])


def write_forward_bag(path: Path, messages, custom: dict[str, str]) -> None:
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    for key, value in custom.items():
        writer.set_custom_data(key, value)
    with writer:
        connections: dict[str, Any] = {}
        for topic, ns, msgtype, data in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(
                    topic,
                    msgtype,
                    typestore=TYPESTORE,
                    offered_qos_profiles=[offered_qos(STEP_QOS)],
                )
            writer.write(connections[topic], ns, data)


@pytest.fixture(scope="module")
def short_offline() -> tuple[TimeSeries, ManipulatorParams]:
    """The first 60 steps of scenario 5's offline zoh run (a bag's worth of pairing)."""
    plant = load_manipulator()
    ts = simulate(load_scenario("5"), plant, "zoh")
    return TimeSeries(**{f: getattr(ts, f)[:60] for f in ts.__dataclass_fields__}), plant


def test_a_forward_bag_reads_back_as_its_run(tmp_path: Path, short_offline) -> None:
    series, plant = short_offline
    messages = list(forward_messages(series, plant))
    zero = (TOPIC_FORWARD_COMMANDS, messages[-1][1] + 1, FORWARD_COMMAND_TYPE)
    messages.append((*zero, encode_float64_multi_array(np.zeros(3))))  # the one on shutdown
    write_forward_bag(tmp_path / "bag", messages, {"command_interface": FORWARD_COMMAND})
    run = read_bag(tmp_path / "bag")
    np.testing.assert_array_equal(run.series.efforts, series.efforts)
    np.testing.assert_array_equal(run.series.q, series.q)
    np.testing.assert_array_equal(run.series.t, np.arange(60) * DT_NS * 1e-9)
    assert run.counts[TOPIC_FORWARD_COMMANDS] == 61 and run.unanswered == 0
    # Without custom_data the topics say it: no /effort_commands, a forward command topic.
    write_forward_bag(tmp_path / "bare", messages, {})
    np.testing.assert_array_equal(read_bag(tmp_path / "bare").series.efforts, series.efforts)


def test_a_lost_forward_command_is_an_error_in_lockstep(tmp_path: Path, short_offline) -> None:
    series, plant = short_offline
    messages = list(forward_messages(series, plant))
    commands = [i for i, m in enumerate(messages) if m[0] == TOPIC_FORWARD_COMMANDS]
    del messages[commands[20]]
    write_forward_bag(tmp_path / "bag", messages, {"command_interface": FORWARD_COMMAND})
    with pytest.raises(BagError, match=r"stamped 0\.02 s are not the .* lost or rejected"):
        read_bag(tmp_path / "bag")


def test_a_realtime_forward_bag_pairs_commands_with_the_answered_states(
    tmp_path: Path, short_offline
) -> None:
    series, plant = short_offline
    skip = {7, 8, 31}
    custom = {"command_interface": FORWARD_COMMAND, "mode": "realtime"}
    write_forward_bag(tmp_path / "bag", forward_messages(series, plant, skip), custom)
    run = read_bag(tmp_path / "bag")
    kept = [k for k in range(60) if k not in skip]
    assert run.unanswered == len(skip)
    np.testing.assert_array_equal(run.series.efforts, series.efforts[kept])
    np.testing.assert_array_equal(run.series.t, np.array(kept) * DT_NS * 1e-9)


# ---------------------------------------------------------------------------
# rpr-run over both interfaces
# ---------------------------------------------------------------------------

RUN_DURATION = 1.0
"""Duration [s] of the rpr-run comparison: scenario 5's whole run, approach, crossing and exit."""


def rpr_run(root: Path, interface: str) -> tuple[Path, Path]:
    """A lockstep rpr-run of scenario 5 over ``interface``: its bag and its work directory."""
    (root / interface).mkdir()
    bag, done, workdir = run_scenario(root / interface, "5", "--command-interface", interface)
    assert f"lockstep, {interface}," in done.stderr
    return bag, workdir


@pytest.mark.timeout(600)
def test_forward_command_run_equals_the_joint_state_run(tmp_path: Path, scenario_5_run) -> None:
    forward_bag, workdir = rpr_run(tmp_path, FORWARD_COMMAND)
    stamped_bag, _, stderr, _ = scenario_5_run  # joint_state: rpr-run's default interface
    assert "lockstep, joint_state," in stderr
    forward, stamped = read_bag(forward_bag), read_bag(stamped_bag)
    steps = round(RUN_DURATION / DT) + 1
    assert len(forward.series.t) == len(stamped.series.t) == steps
    # The same code on the same inputs; the efforts cross the wire as the same float64 bits,
    # so the runs agree exactly (stronger than the 1e-9 asked for).
    for field in ("t", "q", "qd", "efforts", "demanded", "error", "distance", "mode", "limited"):
        np.testing.assert_array_equal(
            getattr(forward.series, field), getattr(stamped.series, field), err_msg=field
        )
    # And both equal the offline zoh engine to 1e-9 (test_run's tolerance and reason).
    offline = simulate(load_scenario("5"), load_manipulator(), "zoh")
    for field in ("q", "qd", "efforts"):
        np.testing.assert_allclose(
            getattr(forward.series, field),
            getattr(offline, field)[:steps],
            rtol=0,
            atol=1e-9,
            err_msg=field,
        )
    assert forward.custom_data["command_interface"] == FORWARD_COMMAND
    assert forward.topics[TOPIC_FORWARD_COMMANDS] == FORWARD_COMMAND_TYPE
    assert TOPIC_EFFORT_COMMANDS not in forward.topics
    assert forward.counts[TOPIC_FORWARD_COMMANDS] == steps  # the recorder stops first
    assert read_messages_with_mcap(forward_bag)[TOPIC_FORWARD_COMMANDS] == steps
    # The recorder logs each command 1 ns after the newest log time: strictly increasing.
    times = [
        m.log_time_ns
        for m in read_raw_messages(forward_bag).messages
        if m.topic == TOPIC_FORWARD_COMMANDS
    ]
    assert len(times) == steps and all(b > a for a, b in zip(times, times[1:]))
    (finished,) = [
        e for e in read_events(workdir / "plant.events.jsonl") if e.kind == EVENT_FINISHED
    ]
    assert finished["rejected"] == finished["stale"] == finished["timeouts"] == 0
    report = subprocess.run(
        [str(BIN / "rpr-report"), str(forward_bag)], capture_output=True, text=True, timeout=120
    )
    assert report.returncode == 0, report.stderr
