"""The plant's command watchdog against a real controller process that is killed mid-run.

The plant (``rpr-plant``) and the controller (``rpr-controller``) run as
subprocesses with the parameters of scenario 1 (written with
:func:`rpr_analysis.scenarios.node_parameters`, as rpr-run does); an
in-process observer records /joint_states and the plant's /diagnostics
statuses.  The controller is stopped with SIGKILL, so it gets no chance to
say goodbye.

* lockstep: the plant detects the silence after ``command_timeout``, reports
  an ERROR diagnostic naming the step, the time and the policy, and exits 3
  promptly: it does not wait for acknowledgements the dead controller's
  reader will never send, yet a live recorder's bag holds every state and,
  last, that ERROR diagnostic: the plant waits for the diagnostic's
  acknowledgement on its own, however long the dead reader holds the rest.
  The recorder is stopped (SIGSTOP) from before the kill until the ERROR has
  gone out, so that it cannot have acknowledged the ERROR before the plant
  decides to exit, the interleaving that once left a bag ending in OK; an
  in-process test forces it exactly, with acknowledgements faked.
* realtime: the plant detects it after 20 ms, applies the policy at every
  step (zero efforts, or the last good command) and keeps running; a new
  controller process takes over, the plant reports the resumption and
  completes the run with exit code 0.

The detection latencies are printed (``pytest -s``); apart from the plant's
own lower bound (latency >= command_timeout) nothing depends on the speed
of the machine.  The realtime runs put the scenario in a horizontal plane
(gravity 0, plant and controller alike) and kill the controller after the
motion has ended, so the unpowered manipulator stays where it is and the
new controller takes over from a sane state.  The new controller's process
is started (Python imports done) while the first one runs and creates its
node when told to after the kill, so the outage does not depend on how long
imports take on a loaded machine.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from support import DT_NS, spin_until, stamp_to_ns

from rpr_analysis.bagio import read_raw_messages
from rpr_analysis.scenarios import (
    load_manipulator,
    load_scenario,
    node_parameters,
    ros_parameter_file,
)
from rpr_interfaces.cdr import stamp_from_cdr
from rpr_interfaces.contract import ERROR, EVENT_FINISHED, WARN, parse_event
from rpr_interfaces.node_kit import ParameterError
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import TOPIC_DIAGNOSTICS, TOPIC_EFFORT_COMMANDS, TOPIC_JOINT_STATES
from rpr_plant.plant_node import PlantNode
from rpr_plant.stepping import FLUSH_TIMEOUT

BIN = Path(sys.executable).parent
SCENARIO = "1"
KILL_AFTER_LOCKSTEP = 0.2
"""Simulated time [s] seen on /joint_states before the lockstep controller is killed."""
KILL_AFTER_REALTIME = 1.1
"""Simulated time [s] before the realtime controller is killed: the motion ended at 1 s."""
REALTIME_DURATION = 8.0
"""Simulated (= wall) seconds of a realtime run: the kill at 1.1 s, the outage and the new
controller, which takes 1-2 s to start and be matched (more on a loaded machine)."""
WAIT = 30.0
"""Bound [s] on every wait for a process or a message."""
DRAIN = 5.0
"""Wall seconds the observer may still read after the plant exited (see System.spin_until)."""
STANDBY = (
    "import sys; from rpr_control.controller_node import main; sys.stdin.readline(); "
    "main(['rpr-controller', *sys.argv[1:]])"
)
"""A controller process that creates its node once a line arrives on its stdin."""

Event = tuple[float, int, DiagnosticStatus]
"""A plant status: wall time it was received (time.monotonic), header stamp [ns], status."""


class Observer(Node):
    """Records /joint_states and the plant's diagnostic statuses.

    Both are taken raw: the states are deserialised only when a test looks at
    them, and the controller's statuses (one per step) are skipped unread, so
    the observer keeps up with a realtime run on a busy machine.
    """

    def __init__(self, context) -> None:
        super().__init__("watchdog_observer", context=context)
        self._states: list[bytes] = []
        self.plant: list[Event] = []
        self.create_subscription(
            JointState, TOPIC_JOINT_STATES, self._states.append, STEP_QOS, raw=True
        )
        self.create_subscription(
            DiagnosticArray, TOPIC_DIAGNOSTICS, self._on_diagnostics, STEP_QOS, raw=True
        )

    def _on_diagnostics(self, data: bytes) -> None:
        if b"plant" not in data:
            return
        msg = deserialize_message(data, DiagnosticArray)
        now, ns = time.monotonic(), stamp_to_ns(msg.header.stamp)
        self.plant += [(now, ns, s) for s in msg.status if s.name == "plant"]

    def newest_state_ns(self) -> int:
        """Stamp [ns] of the newest state received (-1 before any)."""
        if not self._states:
            return -1
        return stamp_to_ns(deserialize_message(self._states[-1], JointState).header.stamp)

    def states(self) -> dict[int, np.ndarray]:
        """Every state received: stamp [ns] -> effort (5,)."""
        msgs = (deserialize_message(data, JointState) for data in self._states)
        return {stamp_to_ns(m.header.stamp): np.array(m.effort) for m in msgs}


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def timeout_events(events: list[Event]) -> list[Event]:
    """The plant's ERROR statuses that detected a command timeout (one per timeouts count)."""
    seen, found = set(), []
    for event in events:
        status = event[2]
        count = values(status)["timeouts"]
        if status.level == ERROR and "command timeout" in status.message and count not in seen:
            seen.add(count)
            found.append(event)
    return found


class System:
    """The plant and controller processes of one test, and the observer spinning beside them."""

    def __init__(self, context, tmp_path: Path, realtime: bool, plant: dict, manipulator: dict):
        params = node_parameters(load_scenario(SCENARIO), load_manipulator(), realtime)
        params["plant"].update(plant, **manipulator)
        params["controller"].update(manipulator)
        self.files = {}
        for node in ("plant", "controller"):
            self.files[node] = tmp_path / f"{node}.yaml"
            self.files[node].write_text(ros_parameter_file(node, params[node]))
        self.tmp_path = tmp_path
        self.observer = Observer(context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.observer)
        self.controllers: list[subprocess.Popen] = []
        self.plant_log = tmp_path / "plant.log"
        with open(self.plant_log, "w") as log:
            self.plant = subprocess.Popen(
                [str(BIN / "rpr-plant"), "--ros-args", "--params-file", str(self.files["plant"])],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )

    def start_controller(self, standby: bool = False) -> subprocess.Popen:
        """Start an rpr-controller process; on ``standby`` it waits for :meth:`go` first."""
        command = [sys.executable, "-c", STANDBY] if standby else [str(BIN / "rpr-controller")]
        with open(self.tmp_path / f"controller-{len(self.controllers)}.log", "w") as log:
            proc = subprocess.Popen(
                [*command, "--ros-args", "--params-file", str(self.files["controller"])],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.PIPE,
            )
        self.controllers.append(proc)
        return proc

    @staticmethod
    def go(proc: subprocess.Popen) -> None:
        """Let a standby controller create its node."""
        proc.stdin.write(b"go\n")
        proc.stdin.flush()

    def spin_until(
        self,
        condition: Callable[[], object],
        what: str,
        timeout: float = WAIT,
        plant_may_exit: bool = False,
    ) -> None:
        """Spin the observer until ``condition()``; fail naming ``what`` after ``timeout``.

        Unless ``plant_may_exit``, also fail once the plant has exited and the observer has
        read for DRAIN more seconds: on a loaded machine the observer can lag seconds behind
        the 1 kHz states, with what the plant published before its exit still queued.
        """
        end = time.monotonic() + timeout
        exited_at = None
        while not condition():
            now = time.monotonic()
            assert now < end, f"timed out after {timeout:g} s waiting for {what}"
            if not plant_may_exit and self.plant.poll() is not None:
                exited_at = now if exited_at is None else exited_at
                assert now - exited_at < DRAIN, (
                    f"the plant exited with {self.plant.returncode} while waiting for {what}"
                )
            self.executor.spin_once(timeout_sec=0.01)

    def kill_controller_after(self, sim_time: float) -> float:
        """Start a controller, SIGKILL it at the state of ``sim_time`` [s]; when (monotonic)."""
        controller = self.start_controller()
        self.spin_until(
            lambda: self.observer.newest_state_ns() >= sim_time * 1e9,
            f"t = {sim_time} s on {TOPIC_JOINT_STATES}",
        )
        return kill(controller)

    def wait_for_plant(self) -> str:
        """Spin until the plant has exited; its output."""
        self.spin_until(
            lambda: self.plant.poll() is not None, "the plant to exit", plant_may_exit=True
        )
        return self.plant_log.read_text()

    def close(self) -> None:
        for proc in (self.plant, *self.controllers):
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=10)
            if proc.stdin is not None:
                proc.stdin.close()
        self.executor.shutdown()
        self.observer.destroy_node()


@pytest.fixture
def system_factory(ros_context, tmp_path):
    """Builds the System of a test on the test's private domain; kills what is left after it."""
    systems: list[System] = []

    def make(realtime: bool, plant: dict, manipulator: dict | None = None) -> System:
        systems.append(System(ros_context, tmp_path, realtime, plant, manipulator or {}))
        return systems[-1]

    yield make
    for system in systems:
        system.close()


def kill(proc: subprocess.Popen) -> float:
    """SIGKILL a process; the wall time (time.monotonic) of the kill."""
    at = time.monotonic()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    return at


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    "mode, given, expected",
    [
        ("lockstep", None, 1.0),
        ("realtime", None, 0.020),
        ("realtime", 0.5, 0.5),
        ("lockstep", 0.25, 0.25),
    ],
)
def test_command_timeout_default_depends_on_the_mode(ros_context, mode, given, expected):
    overrides = [Parameter("mode", value=mode)]
    if given is not None:
        overrides.append(Parameter("command_timeout", value=given))
    plant = PlantNode(context=ros_context, parameter_overrides=overrides)
    try:
        assert plant.settings.command_timeout == expected
        assert plant.get_parameter("command_timeout").value == expected
        assert plant.settings.timeout_policy == "zero_effort"
    finally:
        plant.destroy_node()


@pytest.mark.timeout(30)
def test_unknown_timeout_policy_is_one_clear_error(ros_context):
    with pytest.raises(
        ParameterError, match="timeout_policy='brake' is not one of zero_effort, hold_last"
    ) as info:
        PlantNode(
            context=ros_context, parameter_overrides=[Parameter("timeout_policy", value="brake")]
        )
    assert "\n" not in str(info.value)


@pytest.mark.timeout(90)
def test_lockstep_controller_killed_plant_reports_and_exits_3(system_factory):
    timeout = 1.0
    system = system_factory(False, {"duration": 5.0, "command_timeout": timeout})
    obs = system.observer
    killed_at = system.kill_controller_after(KILL_AFTER_LOCKSTEP)
    system.spin_until(
        lambda: timeout_events(obs.plant), "the ERROR diagnostic", plant_may_exit=True
    )
    output = system.wait_for_plant()
    received_at, ns, status = timeout_events(obs.plant)[0]

    assert system.plant.returncode == 3, output
    v = values(status)
    step = int(v["step"])
    assert ns == step * DT_NS and max(obs.states()) == ns  # the state awaiting its command
    assert f"no command for step {step} " in status.message
    assert "zero_effort applied [0.0, 0.0, 0.0]" in status.message
    assert "run stopped" in status.message
    assert v["timeout_policy"] == "zero_effort" and v["timeouts"] == "1"
    latency = float(v["last_timeout_latency"])
    assert timeout <= latency < timeout + WAIT
    errors = [line for line in output.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1 and "command timeout" in errors[0], output
    assert "Traceback" not in output
    print(
        f"\nlockstep: detected {latency * 1e3:.1f} ms after the last valid command "
        f"(command_timeout {timeout * 1e3:g} ms); the ERROR diagnostic reached the test "
        f"{(received_at - killed_at) * 1e3:.1f} ms after the kill"
    )


EXIT_MARGIN = 2.0
"""Allowance [s] beyond command_timeout + 1 s for the exit after a dead controller on a loaded
machine, where the teardown of the process after rclpy's shutdown can take a second.  A plant that
waited FLUSH_TIMEOUT for the dead reader's acknowledgements would exit at least command_timeout +
FLUSH_TIMEOUT after the kill: beyond this bound."""


@pytest.mark.timeout(90)
def test_lockstep_plant_exits_promptly_after_a_dead_controller_and_the_bag_is_complete(
    system_factory, tmp_path
):
    timeout = 0.5
    bag = tmp_path / "bag"
    with open(tmp_path / "recorder.log", "w") as log:
        recorder = subprocess.Popen(
            [str(BIN / "rpr-record"), "--ros-args", "-p", f"bag:={bag}"],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
    try:
        # The controller, the observer and the recorder read /joint_states.
        system = system_factory(
            False, {"duration": 20.0, "command_timeout": timeout, "required_subscribers": 3}
        )
        controller = system.start_controller()
        system.spin_until(
            lambda: system.observer.newest_state_ns() >= KILL_AFTER_LOCKSTEP * 1e9,
            f"t = {KILL_AFTER_LOCKSTEP} s on {TOPIC_JOINT_STATES}",
        )
        os.kill(recorder.pid, signal.SIGSTOP)  # it acknowledges nothing until SIGCONT
        try:
            killed_at = kill(controller)
            system.spin_until(
                lambda: timeout_events(system.observer.plant), "the ERROR", plant_may_exit=True
            )
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        output = system.wait_for_plant()
        exit_after = time.monotonic() - killed_at
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=WAIT) == 0, (tmp_path / "recorder.log").read_text()
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10)

    assert system.plant.returncode == 3, output
    assert timeout + FLUSH_TIMEOUT > timeout + 1.0 + EXIT_MARGIN  # the bound tells the two apart
    assert exit_after < timeout + 1.0 + EXIT_MARGIN, output
    finished = [e for e in map(parse_event, output.splitlines()) if e and e.kind == EVENT_FINISHED]
    published = finished[-1]["published"]
    messages = read_raw_messages(bag).messages
    states = [stamp_from_cdr(m.data) for m in messages if m.topic == TOPIC_JOINT_STATES]
    assert states == [k * DT_NS for k in range(published)]
    plant_statuses = [
        s
        for m in messages
        if m.topic == TOPIC_DIAGNOSTICS
        for s in deserialize_message(m.data, DiagnosticArray).status
        if s.name == "plant"
    ]
    assert plant_statuses[-1].level == ERROR and "command timeout" in plant_statuses[-1].message
    print(
        f"\nlockstep: the plant exited {exit_after:.2f} s after the controller's SIGKILL "
        f"(command_timeout {timeout:g} s); the bag holds all {published} states"
    )


STALL = 0.2
"""Wall time [s] a stalled recorder takes to acknowledge the final diagnostic, once waited for."""


class SilentController(Node):
    """A controller that is matched (reads /joint_states, publishes commands) and never answers.

    It collects the plant's diagnostic statuses.
    """

    def __init__(self, context) -> None:
        super().__init__("silent_controller", context=context)
        self.statuses: list[DiagnosticStatus] = []
        self.create_subscription(JointState, TOPIC_JOINT_STATES, lambda _: None, STEP_QOS)
        self.create_publisher(JointState, TOPIC_EFFORT_COMMANDS, STEP_QOS)
        self.create_subscription(DiagnosticArray, TOPIC_DIAGNOSTICS, self._on_status, STEP_QOS)

    def _on_status(self, msg: DiagnosticArray) -> None:
        self.statuses += [s for s in msg.status if s.name == "plant"]


@pytest.mark.timeout(60)
def test_the_final_error_is_acknowledged_before_exit_while_a_dead_reader_holds_the_states(
    ros_context, monkeypatch
):
    """The flake's interleaving, forced: at the plant's exit flush the ERROR is unacknowledged.

    The controller falls silent, the plant times out and publishes its final ERROR; then
    its writers' acknowledgements are faked: /joint_states has a dead reader (it never
    acknowledges: the wait takes its whole bound) and the recorder, stalled, acknowledges
    /diagnostics only STALL after the wait begins.  The plant must have had that
    acknowledgement when its flush returns, whatever the dead reader took first.
    """
    plant = PlantNode(
        context=ros_context, parameter_overrides=[Parameter("command_timeout", value=0.2)]
    )
    silent = SilentController(ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    for node in (plant, silent):
        executor.add_node(node)
    acknowledged: list[bool] = []

    def dead_reader(timeout: Duration) -> bool:
        time.sleep(timeout.nanoseconds * 1e-9)
        return False

    def stalled_reader(timeout: Duration) -> bool:
        granted = timeout.nanoseconds * 1e-9
        time.sleep(min(granted, STALL))
        acknowledged.append(granted >= STALL)
        return acknowledged[-1]

    try:
        assert plant.run(executor) == 3
        writers = {p.topic_name: p for p in plant.publishers}
        monkeypatch.setattr(writers[TOPIC_JOINT_STATES], "wait_for_all_acked", dead_reader)
        monkeypatch.setattr(writers[TOPIC_DIAGNOSTICS], "wait_for_all_acked", stalled_reader)
        assert not plant.flush()  # the dead reader's states
        assert True in acknowledged, "the plant's flush returned before the ERROR was acknowledged"
        spin_until(executor, lambda: any(s.level == ERROR for s in silent.statuses))
    finally:
        executor.shutdown()
        silent.destroy_node()
        plant.destroy_node()
    assert silent.statuses[-1].level == ERROR and "command timeout" in silent.statuses[-1].message


@pytest.mark.timeout(90)
@pytest.mark.parametrize("policy", ["zero_effort", "hold_last"])
def test_realtime_controller_killed_policy_applied_new_controller_takes_over(
    system_factory, policy
):
    system = system_factory(
        True,
        {"duration": REALTIME_DURATION, "timeout_policy": policy},
        {"manipulator.gravity": 0.0},
    )
    obs = system.observer
    first = system.start_controller()
    second = system.start_controller(standby=True)
    system.spin_until(
        lambda: obs.newest_state_ns() >= KILL_AFTER_REALTIME * 1e9,
        f"t = {KILL_AFTER_REALTIME} s on {TOPIC_JOINT_STATES}",
    )
    killed_at = kill(first)

    def detected() -> list[Event]:
        return [e for e in timeout_events(obs.plant) if e[0] > killed_at]

    system.spin_until(detected, "the ERROR diagnostic of the timeout")
    received_at, detect_ns, status = detected()[0]
    system.go(second)

    def resumed() -> list[Event]:
        return [
            e
            for e in obs.plant
            if e[1] >= detect_ns and e[2].level == WARN and "commands resumed" in e[2].message
        ]

    system.spin_until(resumed, "the plant to report that commands resumed")
    resume_ns, resumption = resumed()[0][1:]
    output = system.wait_for_plant()
    system.spin_until(
        lambda: any(s.message == "run complete" for _, _, s in obs.plant),
        "the plant's final diagnostic",
        10.0,
        plant_may_exit=True,
    )

    assert system.plant.returncode == 0, output
    v = values(status)
    assert v["timeout_policy"] == policy and f"{policy} applied" in status.message
    assert f"no command for step {v['step']} " in status.message
    assert "until commands resume" in status.message
    latency = float(v["last_timeout_latency"])
    assert latency >= 0.020
    # The state at the detection was integrated with the last good command; every state
    # integrated during the outage carries the policy's efforts.
    states = obs.states()
    # The observer may miss a state on a loaded machine: take the newest one it saw up to the
    # detection (integrated with the last good command too).
    last_good = states[max(ns for ns in states if ns <= detect_ns)]
    expected = np.zeros(5) if policy == "zero_effort" else last_good
    assert np.any(last_good != 0.0)
    outage = [effort for ns, effort in states.items() if detect_ns < ns <= resume_ns]
    assert len(outage) > 10
    for effort in outage:
        np.testing.assert_array_equal(effort, expected)
    # After the resumption the new controller's commands are applied again.
    after = [effort for ns, effort in states.items() if ns > resume_ns]
    assert len(after) > 10 and sum(np.any(e != expected) for e in after) > len(after) // 2
    assert "commands resumed after" in output and "Traceback" not in output
    final = values([s for _, _, s in obs.plant if s.message == "run complete"][-1])
    assert int(final["timeouts"]) >= 1 and final["timeout_policy"] == policy
    outage_s = float(resumption.message.split("resumed after ")[1].split(" s")[0])
    print(
        f"\nrealtime {policy}: detected {latency * 1e3:.1f} ms after the last valid command "
        f"(command_timeout 20 ms); the ERROR diagnostic reached the test "
        f"{(received_at - killed_at) * 1e3:.1f} ms after the kill; outage {outage_s:.3f} s, "
        f"{len(outage)} states with the policy's efforts"
    )
