"""The plant node: the simulated 2-RPR manipulator, stepped by the efforts it is sent.

``PlantNode`` (node ``plant``) is a thin rclpy adapter around
:mod:`rpr_plant.stepping` (the protocols, the watchdog, the loop statistics):
its ROS parameters become a :class:`~rpr_plant.stepping.PlantSettings`; the
commands (CDR bytes: /effort_commands, or ros2_control forward commands on
``command_topic``, paired as :mod:`rpr_interfaces.command_interface` explains)
and the monotonic clock feed the mode's session (lockstep: event driven;
realtime: a wall-clock schedule, under SCHED_FIFO); the states it takes go
out through :class:`rpr_plant.plant_outputs.PlantOutputs`.

Stepping starts once enough subscribers are matched on /joint_states and a
controller publishes on the command topic.  Events (JSON lines on stdout,
:mod:`rpr_interfaces.contract`): ``started``, ``progress`` every 5 % of the
run, ``finished`` with the run's figures and ``sent`` (messages published per topic,
which rpr-run compares with the bag).  Exit codes of :func:`main`: 0 run complete, 2
invalid parameter, 3 start-up or command timeout or a diverged state, 130 Ctrl-C / SIGTERM.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Sequence

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rpr_interfaces import cdr, contract, realtime, topics
from rpr_interfaces.command_interface import FORWARD_COMMAND, check_command_topic
from rpr_interfaces.node_kit import ParameterError, emit_event, help_epilog, node_main
from rpr_interfaces.qos import LATEST_QOS
from rpr_plant import stepping
from rpr_plant.markers import marker_interval
from rpr_plant.plant_outputs import PlantOutputs
from rpr_plant.plant_parameters import MODE_SPEC, parameter_specs, plant_description, plant_settings

__all__ = ["PlantNode", "main"]

PROGRESS_EVENTS = 20
"""How many progress events a run emits (every 5 % of the run)."""
STARTUP_POLL = 0.02
"""Period [s] of the start-up check of the ROS graph."""


class PlantNode(Node):
    """The simulated manipulator (node ``plant``); see the module docstring.

    Drive it with :meth:`run` on an executor that holds it (and, in tests, the
    fake controller).  ``finished`` is a Future whose result is the exit code
    once the run has ended; ``settings`` and ``session`` (step, counters,
    loop statistics) are those of :mod:`rpr_plant.stepping`.
    """

    def __init__(
        self, *, context: Context | None = None, parameter_overrides: list[Parameter] | None = None
    ) -> None:
        super().__init__("plant", context=context, parameter_overrides=parameter_overrides)
        try:
            mode = MODE_SPEC.declare(self)
            values = {spec.name: spec.declare(self) for spec in parameter_specs(mode)}
            self.settings = plant_settings(mode, values)
            mechanism = plant_description(values["mechanism"])
            forward = values["command_interface"] == FORWARD_COMMAND
            forward_topic = check_command_topic(values["command_topic"])
            command_topic = forward_topic if forward else topics.TOPIC_EFFORT_COMMANDS
        except ValueError as exc:
            self.destroy_node()
            raise ParameterError(str(exc)) from None
        self.session = stepping.make_session(self.settings)
        self.finished = Future()
        self._values = values
        self._progress_every = max(1, self.settings.steps // PROGRESS_EVENTS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._watchdog_timer = None
        self.outputs = PlantOutputs(
            self,
            self.settings,
            mechanism,
            values["publish_clock"],
            marker_interval(values["markers_rate"], self.settings.dt),
            values["markers_eps"],
        )
        # Only the newest command matters: one in flight in lockstep, no stale ones in realtime.
        kind, on_command = (
            (Float64MultiArray, self._on_forward_command)
            if forward
            else (JointState, self._on_command)
        )
        self._command_sub = self.create_subscription(
            kind, command_topic, on_command, LATEST_QOS, raw=True
        )
        required = values["required_subscribers"]
        self._gate = stepping.StartupGate(
            required, values["startup_timeout"], time.monotonic_ns(), command_topic
        )
        self._startup_timer = self.create_timer(
            STARTUP_POLL, self._check_startup, clock=self._steady
        )
        self.get_logger().info(
            f"{mode} plant, dt = {self.settings.dt:g} s, {self.settings.steps} steps: waiting for "
            f"{required} subscriber(s) on {topics.TOPIC_JOINT_STATES} and a publisher on "
            f"{command_topic}"
        )

    def _publish_state(self, state: stepping.State) -> None:
        """Publish a state (:meth:`PlantOutputs.state`), the diagnostics and progress due."""
        ns = cdr.step_time_ns(state.step, self.settings.dt_ns)
        self.outputs.state(ns, state)
        if state.step % stepping.DIAGNOSTICS_EVERY == 0:
            self._publish_diagnostics(*self.session.running_status())
        if state.step % self._progress_every == 0:
            duration = self.settings.steps * self.settings.dt
            sim_time = cdr.seconds_from_ns(ns)
            emit_event(contract.EVENT_PROGRESS, "plant", sim_time=sim_time, duration=duration)

    def _publish_diagnostics(self, level: bytes, message: str) -> None:
        ns = cdr.step_time_ns(self.session.step, self.settings.dt_ns)
        self.outputs.diagnose(ns, level, message, self.session.status().values())

    def _report(self, report: stepping.Report) -> None:
        # Two call sites: rclpy's logger refuses a second severity from one line.
        if report.log == logging.ERROR:
            self.get_logger().error(report.message)
        elif report.log == logging.INFO:
            self.get_logger().info(report.message)
        self._publish_diagnostics(report.level, report.message)

    def flush(self) -> bool:
        """Wait (bounded: FLUSH_TIMEOUT, then session.flush_timeout) until all are acknowledged."""
        return self.outputs.flush(self.session.flush_timeout, stepping.FLUSH_TIMEOUT)

    def _check_startup(self) -> None:
        subscribers = self.outputs.states.get_subscription_count()
        controllers = self._command_sub.get_publisher_count()
        now = time.monotonic_ns()
        verdict = self._gate.check(subscribers, controllers, now)
        if verdict is stepping.Startup.WAIT:
            return
        self._startup_timer.cancel()
        if verdict is stepping.Startup.TIMEOUT:
            reason = self._gate.reason(subscribers, controllers)
            self._finish(self.session.fail_startup(reason, now))
            return
        s = self.settings
        self.get_logger().info(f"starting {s.mode} run: {s.steps} steps of {s.dt:g} s")
        emit_event(contract.EVENT_STARTED, "plant", mode=s.mode, steps=s.steps, dt=s.dt)
        self.session.start(time.monotonic_ns())
        if isinstance(self.session, stepping.LockstepSession):
            period = self.session.check_period
            self._watchdog_timer = self.create_timer(
                period, self._check_timeout, clock=self._steady
            )
            self._publish_state(self.session.state())

    def _check_timeout(self) -> None:
        self._finish(self.session.check_timeout(time.monotonic_ns()))

    def _finish(self, end: stepping.End | None) -> None:
        """Report the end of the run: error line, summary, final diagnostic, finished event."""
        if end is None or self.finished.done():
            return
        if self._watchdog_timer is not None:
            self._watchdog_timer.cancel()
        if end.level == contract.ERROR:
            self.get_logger().error(end.message)
        self.get_logger().info(self.session.summary())
        self._publish_diagnostics(end.level, end.message)
        figures = {**self.session.figures(), "sent": self.outputs.sent}
        emit_event(contract.EVENT_FINISHED, "plant", code=end.code, message=end.message, **figures)
        self.finished.set_result(end.code)

    def _on_command(self, msg: bytes) -> None:
        """One /effort_commands message, received as CDR bytes."""
        efforts: np.ndarray | None
        try:
            stamp, efforts = cdr.parse_effort_command(msg)
        except cdr.MessageError as exc:  # the stamp may still be readable: it names the step
            stamp, efforts = cdr.message_stamp(msg), None
            stamped = "without a readable stamp"
            if stamp is not None:
                stamped = f"stamped {cdr.seconds_from_ns(stamp)!r} s"
            self._reject(f"effort command {stamped}", exc)
        self._take(stamp, efforts)

    def _on_forward_command(self, msg: bytes) -> None:
        """One forward command (Float64MultiArray, CDR bytes): the answer to the newest state."""
        efforts: np.ndarray | None
        stamp = self.session.newest_stamp_ns()
        try:
            efforts = cdr.parse_forward_command(msg)
        except cdr.MessageError as exc:
            efforts = None
            self._reject(f"forward command for t = {cdr.seconds_from_ns(stamp)!r} s", exc)
        self._take(stamp, efforts)

    def _reject(self, what: str, exc: cdr.MessageError) -> None:
        """Count, log (throttled) and diagnose an unusable command; the last good one is held."""
        count = self.session.reject()
        self.get_logger().warning(
            f"rejected {what} ({count} so far), holding the last good one: {exc}",
            throttle_duration_sec=1.0,
        )
        self._publish_diagnostics(contract.WARN, f"rejected command: {exc}")

    def _take(self, stamp: int | None, efforts: np.ndarray | None) -> None:
        """Hand a command (``efforts`` None: rejected) to the session; publish what follows."""
        outcome = self.session.command(stamp, efforts, time.monotonic_ns())
        if isinstance(outcome, stepping.State):
            self._publish_state(outcome)
        elif isinstance(outcome, stepping.Report):
            self._report(outcome)
        else:
            self._finish(outcome)

    def run(self, executor: Executor) -> int:
        """Spin ``executor`` (which holds this node) until the run has ended; the exit code.

        Lockstep runs are event driven, so this only spins; a realtime run
        keeps its schedule here, spinning the executor between deadlines, with
        this (the loop) thread alone under SCHED_FIFO (``realtime_priority``).
        The CPU wake-up latency request (``cpu_wakeup_latency_us``) is held
        throughout.
        """
        with realtime.CpuLatencyRequest(self._values["cpu_wakeup_latency_us"]) as request:
            self.get_logger().info(request.outcome)
            while not (self.session.started or self.finished.done()):
                executor.spin_once(timeout_sec=STARTUP_POLL)
            if isinstance(self.session, stepping.RealtimeSession) and not self.finished.done():
                with realtime.FifoScheduling(self._values["realtime_priority"]) as scheduling:
                    self.get_logger().info(scheduling.outcome)
                    self._run_realtime(executor, self.session)
            while not self.finished.done() and self.context.ok():
                executor.spin_once(timeout_sec=STARTUP_POLL)
        return self.finished.result() if self.finished.done() else contract.EXIT_INTERRUPTED

    def _run_realtime(self, executor: Executor, session: stepping.RealtimeSession) -> None:
        """Absolute-deadline schedule of period dt; then wait for the last command and finish."""
        self._publish_state(session.schedule(time.monotonic_ns()))
        for _ in range(self.settings.steps):
            deadline = session.deadline_ns()
            if session.overran(time.monotonic_ns()):
                executor.spin_once(timeout_sec=0.0)
            while (remaining := deadline - time.monotonic_ns()) > 0:
                executor.spin_once(timeout_sec=remaining * 1e-9)
            for report in session.close_step(time.monotonic_ns()):
                self._report(report)
            state = session.advance()
            if isinstance(state, stepping.End):  # the state diverged
                self._finish(state)
                return
            session.state_sent(time.monotonic_ns())
            self._publish_state(state)
        give_up = time.monotonic_ns() + session.watchdog.timeout_ns
        while not session.last_answered and (left := give_up - time.monotonic_ns()) > 0:
            executor.spin_once(timeout_sec=left * 1e-9)
        self._finish(session.finish(time.monotonic_ns()))


def _run_and_flush(node: PlantNode, executor: Executor) -> int:
    """Run the plant, then wait (bounded) until its readers have acknowledged everything."""
    code = node.run(executor)
    node.flush()
    return code


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``rpr-plant``: run one plant until the run is complete; the exit code.

    ``args`` is a full argument vector (program name first), default sys.argv.
    """
    return node_main(
        args,
        prog="rpr-plant",
        node_name="plant",
        description="Simulated 2-RPR manipulator: integrates the dynamics (RK4) and publishes "
        "/joint_states (measured), /plant/true_joint_states (with measurement noise), "
        "/platform/pose, /clock, /diagnostics, /platform/markers and /robot_description; takes "
        "efforts on /effort_commands, or as ros2_control forward commands on command_topic.",
        epilog=help_epilog(
            [MODE_SPEC, *parameter_specs()],
            "For the plant, exit code 0 is a complete run and 3 a start-up or command timeout "
            "or a diverged (non-finite or non-physical) state.",
        ),
        make_node=PlantNode,
        run=_run_and_flush,
    )


if __name__ == "__main__":
    sys.exit(main())
