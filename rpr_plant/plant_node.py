"""rclpy node of the simulated 2-RPR manipulator: integrates, publishes state and /clock.

The node is a thin adapter around :func:`rpr_plant.dynamics.rk4_step`: ROS
parameters become a :class:`~rpr_plant.model.ManipulatorParams` and the run
settings, /effort_commands messages become effort vectors, and the state is
published on /joint_states, /platform/pose, /clock and /diagnostics with the
builders of :mod:`rpr_interfaces.cdr`.

Two modes:

* ``lockstep`` (default) -- publish the state at t_k, wait for the command
  stamped t_k, integrate one step, repeat; event driven (the step runs in the
  command callback), so a run is deterministic and as fast as the machine
  allows.  The command for the last state (k = N) ends the run without a
  further step: N + 1 states, N + 1 commands.
* ``realtime`` -- :meth:`PlantNode.run` steps on an absolute-deadline
  schedule of period dt of wall time (spinning the executor between the
  deadlines) with a zero-order hold on the latest valid command, and counts
  late and missing commands.  The command that answers the newest state is
  integrated as soon as it arrives, so the next state goes out at its
  deadline (a command that arrives later than that is integrated at the
  deadline, as is the policy after a timeout).  The plant's threads run
  under SCHED_FIFO meanwhile (``realtime_priority``).
  :meth:`PlantNode.loop_statistics` (and the final log line) give the
  state-to-command latency and the step-period jitter it measured.

Command watchdog: when no valid command arrives within ``command_timeout``
of wall time (default 1 s in lockstep, 20 ms in realtime), the plant applies
``timeout_policy`` (``zero_effort``: all efforts 0; ``hold_last``: the last
valid command) and publishes an ERROR diagnostic naming the step, the time
since the last valid command and the policy.  Lockstep then stops with exit
code 3; realtime goes on applying the policy at every step (ERROR in the
periodic diagnostics) until commands return, then holds the newest one
again and reports the resumption -- a restarted controller takes over.  The
detection latency (last valid command to detection, wall time) is in
``counters.last_timeout_latency`` and the "last_timeout_latency" diagnostic
value.

Stepping starts once enough subscribers are matched on /joint_states and a
controller publishes on /effort_commands.  Exit codes of :func:`main`: 0 run
complete, 2 invalid parameter, 3 start-up or command timeout, 130 stopped by
Ctrl-C / SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from rpr_interfaces.cdr import (
    MessageError,
    clock_cdr,
    diagnostics_cdr,
    joint_state_cdr,
    message_stamp,
    parse_effort_command,
    pose_cdr,
    seconds_from_ns,
    step_time_ns,
)
from rpr_interfaces.contract import (
    ERROR,
    EVENT_FINISHED,
    EVENT_PROGRESS,
    EVENT_STARTED,
    OK,
    PLANT_STATUS,
    WARN,
    PlantStatus,
)
from rpr_interfaces.node_kit import RCLError, emit_event
from rpr_interfaces.qos import LATEST_QOS, STEP_QOS
from rpr_interfaces.realtime import (
    MAX_LATENCY_US,
    MAX_PRIORITY,
    NO_REQUEST,
    CpuLatencyRequest,
    FifoScheduling,
)
from rpr_interfaces.topics import (
    TOPIC_CLOCK,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_POSE,
)
from rpr_plant.dynamics import generalised_efforts, rk4_step
from rpr_plant.model import ManipulatorParams, platform_pose, project_onto_loop_closure

MODES: tuple[str, ...] = ("lockstep", "realtime")
PROGRESS_LINES = 20
"""How many progress events a run emits (every 5 % of the run)."""
TIMEOUT_POLICIES: tuple[str, ...] = ("zero_effort", "hold_last")
COMMAND_TIMEOUT_DEFAULTS: dict[str, float] = {"lockstep": 1.0, "realtime": 0.020}
"""Default command_timeout [s of wall time] per mode: realtime reacts within 20 control steps."""
DEFAULT_INITIAL_Q: tuple[float, ...] = (1.0439, 1.1960, 1.7023, 0.7729, 5.5501)
"""The thesis' initial pose [rad, m, rad, m, rad] (before projection onto the loop closure)."""

DEFAULT_REALTIME_PRIORITY = 50
"""Default SCHED_FIFO priority of the realtime plant (see :mod:`rpr_interfaces.realtime`)."""

DEFAULT_CPU_WAKEUP_LATENCY_US = 0
"""Default CPU wake-up latency request [us] (see :mod:`rpr_interfaces.realtime`): idle CPUs poll."""

SETTLE_TIME = 0.3
"""Wall time [s] between the endpoints being matched and the first state."""

STARTUP_POLL = 0.02
"""Period [s] of the start-up check of the ROS graph."""

DIAGNOSTICS_EVERY = 100
"""Steps between two periodic plant diagnostics (and between two late-command reports)."""

FLUSH_TIMEOUT = 3.5
"""Bound [s] on the wait for acknowledgements at the end; Fast DDS readers acknowledge on the
writer's periodic heartbeat (every 3 s by default), so a complete flush takes up to ~3 s."""

EXIT_OK, EXIT_PARAMETER, EXIT_TIMEOUT, EXIT_INTERRUPTED = 0, 2, 3, 130


class ParameterError(ValueError):
    """A start-up parameter of the plant is invalid; the text names it and the accepted values."""


@dataclass(frozen=True)
class _Spec:
    """One ROS parameter of the plant: name, default, description (with units), range."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    shown_default: str | None = None
    """The default as --help shows it, where it depends on another parameter."""

    def descriptor(self) -> ParameterDescriptor:
        """The read-only ParameterDescriptor, with its range if it has one."""
        d = ParameterDescriptor(description=self.description, read_only=True)
        if isinstance(self.default, bool) or self.low is None:
            return d
        if isinstance(self.default, int):
            d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high))]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=self.low, to_value=self.high)]
        return d

    def accepted(self) -> str:
        """The description with the accepted range, for --help."""
        if self.low is None:
            return self.description
        return f"{self.description}; accepted [{self.low:g}, {self.high:g}]"

    def help_line(self) -> str:
        """One --help line: name, default, description and range."""
        default = self.shown_default if self.shown_default is not None else repr(self.default)
        return f"  {self.name} (default {default}): {self.accepted()}"

    def error(self, exc: ParameterException, given: Parameter | None) -> ParameterError:
        """One sentence for a value that declare_parameter refused (range or type)."""
        shown = repr(given.value) if given is not None else "(given)"
        if isinstance(exc, InvalidParameterTypeException):
            kind = {
                bool: "true or false",
                int: "an integer",
                float: "a double (e.g. 1.0)",
                str: "a string",
                list: "a list of doubles (e.g. [1.0, 2.0])",
            }
            return ParameterError(
                f"parameter {self.name}={shown} must be "
                f"{kind[type(self.default)]}: {self.description}"
            )
        return ParameterError(
            f"parameter {self.name}={shown} is outside the accepted range "
            f"[{self.low:g}, {self.high:g}]: {self.description}"
        )


MODE_SPEC = _Spec(
    "mode",
    "lockstep",
    "stepping mode: lockstep (wait for each command) or "
    "realtime (wall-clock schedule, zero-order hold)",
)
"""Declared first: the default of command_timeout depends on it."""


def parameter_specs(mode: str = "lockstep") -> list[_Spec]:
    """Every parameter of the plant after ``mode``, in declaration order, for that mode."""
    shown = ", ".join(f"{v:g} in {m}" for m, v in COMMAND_TIMEOUT_DEFAULTS.items())
    specs = [
        _Spec("dt", 1e-3, "integration and control step [s]", 1e-5, 0.1),
        _Spec("duration", 1.0, "simulated duration of the run [s]", 1e-5, 1e6),
        _Spec(
            "initial_q",
            list(DEFAULT_INITIAL_Q),
            "initial joint positions theta1 zeta1 theta2 "
            "zeta2 theta3 [rad, m, rad, m, rad], projected onto the loop closure, at rest",
        ),
        _Spec(
            "command_timeout",
            COMMAND_TIMEOUT_DEFAULTS[mode],
            "wall time without a valid "
            "command before the watchdog applies timeout_policy; lockstep then stops with exit "
            "code 3, realtime goes on until commands resume [s]",
            1e-3,
            3600.0,
            shown,
        ),
        _Spec(
            "timeout_policy",
            TIMEOUT_POLICIES[0],
            "efforts applied after a command timeout: "
            "zero_effort (all 0) or hold_last (the last valid command)",
        ),
        _Spec("publish_clock", True, "publish the simulated time on /clock"),
        _Spec(
            "required_subscribers",
            1,
            "subscriptions on /joint_states to wait for before stepping",
            1,
            1000,
        ),
        _Spec(
            "startup_timeout",
            30.0,
            "wall time to wait for subscribers and a controller before exit code 3 [s]",
            0.1,
            3600.0,
        ),
        _Spec(
            "realtime_priority",
            DEFAULT_REALTIME_PRIORITY,
            "realtime mode: SCHED_FIFO priority of the "
            "plant's threads while it keeps its deadlines, 0 for the normal scheduler (needs CAP_SYS_NICE; "
            "without, the plant logs so and runs normally)",
            0,
            MAX_PRIORITY,
        ),
        _Spec(
            "cpu_wakeup_latency_us",
            DEFAULT_CPU_WAKEUP_LATENCY_US,
            "CPU wake-up latency requested from the kernel "
            f"(/dev/cpu_dma_latency) while the run goes on, {NO_REQUEST} for no request; 0 keeps "
            "idle CPUs polling, so messages and deadlines are served without a wake-up delay [us]",
            NO_REQUEST,
            MAX_LATENCY_US,
        ),
    ]
    defaults = ManipulatorParams()
    specs += [
        _Spec(
            f"manipulator.{f.name}",
            float(getattr(defaults, f.name)),
            f"plant model: {f.name} [{ManipulatorParams.unit(f.name)}]",
        )
        for f in fields(ManipulatorParams)
    ]
    return specs


@dataclass
class PlantCounters:
    """Incidents of a run, as reported in the plant diagnostics.

    rejected: unusable commands (held the last good one); stale: commands
    stamped with a step that was not awaited (ignored); late: realtime
    commands that arrived after their step was integrated; missing: steps
    whose command never arrived; timeouts: start-up and command timeouts;
    overruns: realtime steps that started after their deadline;
    last_timeout_latency: wall time [s] from the last valid command to the
    detection of the last command timeout (nan before any).
    """

    rejected: int = 0
    stale: int = 0
    late: int = 0
    missing: int = 0
    timeouts: int = 0
    overruns: int = 0
    last_timeout_latency: float = math.nan


class PlantNode(Node):
    """The simulated manipulator (node ``plant``); see the module docstring.

    Drive it with :meth:`run` on an executor that holds it (and, in tests,
    the fake controller).  ``finished`` is a Future whose result is the exit
    code once the run has ended; ``counters`` holds the incidents, ``step``
    the last published step and ``wall_time`` the wall time of the run [s].
    """

    def __init__(
        self, *, context: Context | None = None, parameter_overrides: list[Parameter] | None = None
    ) -> None:
        super().__init__("plant", context=context, parameter_overrides=parameter_overrides)
        try:
            self._read_parameters()
        except ParameterError:
            self.destroy_node()
            raise
        self.counters = PlantCounters()
        self.finished = Future()
        self.step = 0
        self.wall_time = 0.0
        self._q, self._qd = self.initial_state
        self._held = np.zeros(3)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._started = False
        self._t_start = 0.0
        self._awaited_since = 0.0
        self._matched_at: float | None = None
        self._answered = np.zeros(self.steps + 1, dtype=bool)
        self._state_sent_ns = np.zeros(self.steps + 1, dtype=np.int64)
        self._command_latency_ns = np.full(self.steps + 1, -1, dtype=np.int64)
        self._consumed = -1
        self._last_valid = 0.0
        self._in_timeout = False
        self._timeout_text = ""
        self._late_reported = 0
        self._next_late_report = 0
        self._held_step = -1
        self._ahead: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """Realtime: (q, qd, efforts) of the next step, integrated when its command arrived."""
        self._watchdog = None

        self._clock_pub = (
            self.create_publisher(ClockMsg, TOPIC_CLOCK, STEP_QOS) if self.publish_clock else None
        )
        self._state_pub = self.create_publisher(JointState, TOPIC_JOINT_STATES, STEP_QOS)
        self._pose_pub = self.create_publisher(PoseStamped, TOPIC_POSE, STEP_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, STEP_QOS)
        # Only the newest command matters: in lockstep there is one in flight, and in
        # realtime a one-deep reader never makes the loop work through stale commands.
        # The critical topics travel as raw CDR bytes (see rpr_interfaces.cdr).
        self._command_sub = self.create_subscription(
            JointState, TOPIC_EFFORT_COMMANDS, self._on_command, LATEST_QOS, raw=True
        )
        self._t_created = time.monotonic()
        self._startup_timer = self.create_timer(
            STARTUP_POLL, self._check_startup, clock=self._steady
        )
        self.get_logger().info(
            f"{self.mode} plant, dt = {self.dt:g} s, {self.steps} steps: waiting for "
            f"{self.required_subscribers} subscriber(s) on {TOPIC_JOINT_STATES} and a publisher "
            f"on {TOPIC_EFFORT_COMMANDS}"
        )

    # ------------------------------------------------------------------
    # Parameters
    # ------------------------------------------------------------------

    def _declare(self, spec: _Spec) -> object:
        try:
            return self.declare_parameter(spec.name, spec.default, spec.descriptor()).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            # rclpy has no public accessor for the override that was refused.
            given = getattr(self, "_parameter_overrides", {}).get(spec.name)
            raise spec.error(exc, given) from None

    def _read_parameters(self) -> None:
        mode = self._declare(MODE_SPEC)
        if mode not in MODES:
            raise ParameterError(f"parameter mode={mode!r} must be one of {', '.join(MODES)}")
        self.mode: str = mode
        values = {spec.name: self._declare(spec) for spec in parameter_specs(mode)}
        if values["timeout_policy"] not in TIMEOUT_POLICIES:
            raise ParameterError(
                f"parameter timeout_policy={values['timeout_policy']!r} must be "
                f"one of {', '.join(TIMEOUT_POLICIES)}"
            )
        self.timeout_policy: str = values["timeout_policy"]
        self.dt: float = values["dt"]
        self.dt_ns = int(round(self.dt * 1e9))
        self.steps = int(round(values["duration"] / self.dt))
        if self.steps < 1:
            raise ParameterError(
                f"parameter duration={values['duration']!r} s is shorter than "
                f"one step dt={self.dt!r} s"
            )
        self.command_timeout: float = values["command_timeout"]
        self.publish_clock: bool = values["publish_clock"]
        self.required_subscribers: int = values["required_subscribers"]
        self.startup_timeout: float = values["startup_timeout"]
        self.cpu_wakeup_latency_us: int = values["cpu_wakeup_latency_us"]
        self.realtime_priority: int = values["realtime_priority"]
        try:
            self.params = ManipulatorParams(
                **{f.name: values[f"manipulator.{f.name}"] for f in fields(ManipulatorParams)}
            )
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        q0 = np.asarray(values["initial_q"], dtype=float)
        if q0.shape != (5,) or not np.all(np.isfinite(q0)) or q0[1] <= 0.0 or q0[3] <= 0.0:
            raise ParameterError(
                f"parameter initial_q={q0.tolist()!r} must be 5 finite values "
                f"[rad, m, rad, m, rad] with leg lengths zeta1, zeta2 > 0 m"
            )
        try:
            self.initial_state = project_onto_loop_closure(self.params, q0, np.zeros(5))
        except ValueError as exc:
            raise ParameterError(f"parameter initial_q={q0.tolist()!r}: {exc}") from None

    # ------------------------------------------------------------------
    # Publishing
    # ------------------------------------------------------------------

    def _publish_state(self, k: int, applied: np.ndarray) -> None:
        """Publish step k: /joint_states, /clock, /platform/pose (and the periodic diagnostics).

        The state goes first: the controller can compute its answer on the other
        core while the plant publishes the rest.
        """
        ns = step_time_ns(k, self.dt_ns)
        self._state_pub.publish(joint_state_cdr(ns, self._q, self._qd, applied))
        if self._clock_pub is not None:
            self._clock_pub.publish(clock_cdr(ns))
        self._pose_pub.publish(pose_cdr(ns, platform_pose(self.params, self._q)))
        if k % DIAGNOSTICS_EVERY == 0:
            if self._in_timeout:
                self._publish_diagnostics(ERROR, self._timeout_text)
            else:
                self._publish_diagnostics(OK, "running")
        if k % max(1, self.steps // PROGRESS_LINES) == 0:
            emit_event(
                EVENT_PROGRESS, "plant", sim_time=seconds_from_ns(ns), duration=self.steps * self.dt
            )

    def _publish_diagnostics(self, level: bytes, message: str) -> None:
        c = self.counters
        ns = step_time_ns(self.step, self.dt_ns)
        status = PlantStatus(
            self.mode,
            self.step,
            seconds_from_ns(ns),
            c.rejected,
            c.late,
            c.missing,
            c.timeouts,
            self.timeout_policy,
            c.last_timeout_latency,
        )
        self._diag_pub.publish(diagnostics_cdr(ns, PLANT_STATUS, level, message, status.values()))

    def flush(self, timeout: float = FLUSH_TIMEOUT) -> bool:
        """Wait up to ``timeout`` [s] in all until every published message is acknowledged.

        Returns whether every subscriber acknowledged everything in time.
        """
        end = time.monotonic() + timeout
        acked = True
        for pub in (self._clock_pub, self._state_pub, self._pose_pub, self._diag_pub):
            if pub is not None:
                left = max(end - time.monotonic(), 0.0)
                acked = pub.wait_for_all_acked(Duration(seconds=left)) and acked
        return acked

    # ------------------------------------------------------------------
    # Start-up and end
    # ------------------------------------------------------------------

    def _check_startup(self) -> None:
        now = time.monotonic()
        subscribers = self._state_pub.get_subscription_count()
        controllers = self._command_sub.get_publisher_count()
        if subscribers >= self.required_subscribers and controllers >= 1:
            if self._matched_at is None:
                self._matched_at = now
            if now - self._matched_at >= SETTLE_TIME:
                self._startup_timer.cancel()
                self._start()
        elif now - self._t_created > self.startup_timeout:
            self._startup_timer.cancel()
            self.counters.timeouts += 1
            self._fail(
                f"start-up timeout: after startup_timeout = {self.startup_timeout:g} s "
                f"{TOPIC_JOINT_STATES} has {subscribers} of {self.required_subscribers} "
                f"required subscriber(s) and {TOPIC_EFFORT_COMMANDS} has {controllers} "
                f"publisher(s)"
            )
        else:
            self._matched_at = None

    def _start(self) -> None:
        self.get_logger().info(f"starting {self.mode} run: {self.steps} steps of {self.dt:g} s")
        emit_event(EVENT_STARTED, "plant", mode=self.mode, steps=self.steps, dt=self.dt)
        self._t_start = self._last_valid = time.monotonic()
        self._started = True
        if self.mode == "lockstep":
            self._awaited_since = self._t_start
            self._watchdog = self.create_timer(
                min(0.1, self.command_timeout / 10.0),
                self._check_lockstep_timeout,
                clock=self._steady,
            )
            self._publish_state(0, np.zeros(5))

    def _fail(self, reason: str) -> None:
        """End the run with exit code 3: ERROR diagnostic and log line naming the cause."""
        self.get_logger().error(reason)
        self._finish(EXIT_TIMEOUT, ERROR, reason)

    def _finish(self, code: int, level: bytes, message: str) -> None:
        if self.finished.done():
            return
        if self._watchdog is not None:
            self._watchdog.cancel()
        self.wall_time = time.monotonic() - self._t_start if self._started else 0.0
        c = self.counters
        sim = self.step * self.dt
        per_step = self.wall_time / max(self.step, 1)
        ratio = sim / self.wall_time if self.wall_time > 0.0 else 0.0
        late_share = c.late / (self.steps + 1)
        detected = (
            ""
            if math.isnan(c.last_timeout_latency)
            else f" (last detected {c.last_timeout_latency * 1e3:.1f} ms after the last valid "
            f"command, {self.timeout_policy})"
        )
        self.get_logger().info(
            f"finished ({message}): {self.step} steps, {self.wall_time:.3f} s wall "
            f"({per_step * 1e3:.3f} ms/step), sim/wall {ratio:.3f}; rejected {c.rejected}, "
            f"stale {c.stale}, late {c.late} ({late_share:.1%}), missing {c.missing}, "
            f"timeouts {c.timeouts}{detected}, overruns {c.overruns}{self._loop_figures()}"
        )
        if level != ERROR and (c.rejected or c.stale or c.late or c.missing or c.timeouts):
            level = WARN
        self._publish_diagnostics(level, message)
        emit_event(
            EVENT_FINISHED,
            "plant",
            code=code,
            message=message,
            steps=self.step,
            published=self.step + 1 if self._started else 0,
            wall=self.wall_time,
            rejected=c.rejected,
            stale=c.stale,
            late=c.late,
            missing=c.missing,
            timeouts=c.timeouts,
            overruns=c.overruns,
            **self.loop_statistics(),
        )
        self.finished.set_result(code)

    def loop_statistics(self) -> dict[str, float]:
        """Realtime loop quality [us]: latency_p50/p99 and jitter_p99 (empty in lockstep or without data).

        latency: from sending the state of step k to receiving the command
        stamped k (answered steps only); jitter: |interval between sending
        states k - 1 and k - dt|, the deviation of the step period.
        """
        if self.mode != "realtime" or self.step < 1:
            return {}
        latency = self._command_latency_ns[self._command_latency_ns >= 0]
        jitter = np.abs(np.diff(self._state_sent_ns[: self.step + 1]) - self.dt_ns)
        figures = {}
        if latency.size:
            figures.update(
                latency_p50=float(np.percentile(latency, 50)) / 1e3,
                latency_p99=float(np.percentile(latency, 99)) / 1e3,
            )
        figures["jitter_p99"] = float(np.percentile(jitter, 99)) / 1e3
        return figures

    def _loop_figures(self) -> str:
        """The summary line's part for :meth:`loop_statistics`."""
        return "".join(
            f", {name.replace('_', ' ')} {value:.0f} us"
            for name, value in self.loop_statistics().items()
        )

    # ------------------------------------------------------------------
    # Commands
    # ------------------------------------------------------------------

    def _on_command(self, msg: bytes) -> None:
        """One /effort_commands message, received as CDR bytes."""
        efforts: np.ndarray | None
        try:
            stamp, efforts = parse_effort_command(msg)
        except (
            MessageError
        ) as exc:  # the stamp may still be readable: the step it answers is then known
            stamp, efforts = message_stamp(msg), None
            self._reject(stamp, str(exc))
        if stamp is None:  # unreadable: it answers no step
            self.counters.stale += 1
        elif self.mode == "lockstep":
            self._answer_lockstep(stamp, efforts)
        else:
            self._answer_realtime(stamp, efforts)

    def _reject(self, stamp: int | None, reason: str) -> None:
        self.counters.rejected += 1
        stamped = (
            f"stamped {seconds_from_ns(stamp)!r} s"
            if stamp is not None
            else "without a readable stamp"
        )
        self.get_logger().warning(
            f"rejected effort command {stamped} "
            f"({self.counters.rejected} so far), holding the last good one: {reason}",
            throttle_duration_sec=1.0,
        )
        self._publish_diagnostics(WARN, f"rejected command: {reason}")

    def _answer_lockstep(self, stamp: int, efforts: np.ndarray | None) -> None:
        awaited = step_time_ns(self.step, self.dt_ns)
        if not self._started or self.finished.done() or stamp != awaited:
            self.counters.stale += 1
            return
        if efforts is not None:
            self._held = efforts
            self._last_valid = time.monotonic()
        if self.step == self.steps:
            self._finish(EXIT_OK, OK, "run complete")
            return
        self._q, self._qd = rk4_step(self.params, self._q, self._qd, self._held, self.dt)
        self.step += 1
        self._awaited_since = time.monotonic()
        self._publish_state(self.step, generalised_efforts(self._held))

    # ------------------------------------------------------------------
    # Watchdog
    # ------------------------------------------------------------------

    def _policy_efforts(self) -> np.ndarray:
        """Efforts [T1, F1, F2] the timeout policy applies: zeros or the last valid command."""
        return self._held if self.timeout_policy == "hold_last" else np.zeros(3)

    def _count_timeout(self, now: float) -> float:
        """Count a command timeout detected at ``now``; its latency [s] since the last valid one."""
        latency = now - self._last_valid
        self.counters.timeouts += 1
        self.counters.last_timeout_latency = latency
        return latency

    def _timeout_reason(self, latency: float) -> str:
        """What the ERROR diagnostic and the log say about a command timeout at the current step."""
        return (
            f"command timeout: no command for step {self.step} (t = "
            f"{self.step * self.dt:.6g} s) within command_timeout = "
            f"{self.command_timeout:g} s, {latency:.4f} s since the last valid one; "
            f"{self.timeout_policy} applied {self._policy_efforts().tolist()}"
        )

    def _check_lockstep_timeout(self) -> None:
        """Lockstep watchdog (timer): apply the policy, then stop with exit code 3."""
        now = time.monotonic()
        if self.finished.done() or now - self._awaited_since <= self.command_timeout:
            return
        latency = self._count_timeout(now)
        self._held = self._policy_efforts()
        self._fail(f"{self._timeout_reason(latency)}, run stopped")

    def _check_realtime_timeout(self) -> None:
        """Realtime watchdog (every step): enter the timeout, ERROR diagnostic, run goes on."""
        now = time.monotonic()
        if self._in_timeout or now - self._last_valid <= self.command_timeout:
            return
        latency = self._count_timeout(now)
        self._in_timeout = True
        self._timeout_text = f"{self._timeout_reason(latency)} until commands resume"
        self.get_logger().error(self._timeout_text)
        self._publish_diagnostics(ERROR, self._timeout_text)

    def _resume(self, now: float, k: int) -> None:
        """A valid command after a realtime timeout: hold it again, report the outage."""
        self._in_timeout = False
        message = (
            f"commands resumed after {now - self._last_valid:.3f} s: the command for step "
            f"{k} (t = {k * self.dt:.6g} s) is held"
        )
        self.get_logger().info(message)
        self._publish_diagnostics(WARN, message)

    def _answer_realtime(self, stamp: int, efforts: np.ndarray | None) -> None:
        k, rest = divmod(stamp, self.dt_ns)
        if (
            not self._started
            or self.finished.done()
            or rest != 0
            or not 0 <= k <= self.step
            or self._answered[k]
        ):
            self.counters.stale += 1
            return
        self._answered[k] = True
        self._command_latency_ns[k] = time.monotonic_ns() - self._state_sent_ns[k]
        if k <= self._consumed:
            self.counters.late += 1
        if efforts is None:
            return
        if k > self._held_step:
            self._held, self._held_step = efforts, k
        now = time.monotonic()
        if self._in_timeout:
            self._resume(now, k)
        self._last_valid = now
        if k == self.step < self.steps and self._ahead is None:
            # The answer to the newest state: nothing newer can arrive before the next
            # deadline, so integrate now and publish the next state at the deadline itself.
            self._ahead = (
                *rk4_step(self.params, self._q, self._qd, self._held, self.dt),
                self._held,
            )

    # ------------------------------------------------------------------
    # Running
    # ------------------------------------------------------------------

    def run(self, executor: Executor) -> int:
        """Spin ``executor`` (which holds this node) until the run has ended; the exit code.

        Lockstep runs are event driven, so this only spins; a realtime run
        keeps its schedule here, spinning the executor between deadlines, with
        the plant's threads under SCHED_FIFO (``realtime_priority``).  The CPU
        wake-up latency request (``cpu_wakeup_latency_us``) is held throughout.
        """
        with CpuLatencyRequest(self.cpu_wakeup_latency_us) as request:
            self.get_logger().info(request.outcome)
            while not (self._started or self.finished.done()):
                executor.spin_once(timeout_sec=STARTUP_POLL)
            if self.mode == "realtime" and not self.finished.done():
                with FifoScheduling(self.realtime_priority) as scheduling:
                    self.get_logger().info(scheduling.outcome)
                    self._run_realtime(executor)
            while not self.finished.done() and self.context.ok():
                executor.spin_once(timeout_sec=STARTUP_POLL)
        return self.finished.result() if self.finished.done() else EXIT_INTERRUPTED

    def _spin_until(self, executor: Executor, deadline_ns: int) -> None:
        """Handle callbacks until the monotonic clock reaches ``deadline_ns``; count an overrun."""
        if time.monotonic_ns() >= deadline_ns:
            self.counters.overruns += 1
            executor.spin_once(timeout_sec=0.0)
        while (remaining := deadline_ns - time.monotonic_ns()) > 0:
            executor.spin_once(timeout_sec=remaining * 1e-9)

    def _run_realtime(self, executor: Executor) -> None:
        """Absolute-deadline schedule of period dt; then wait for the last command and finish."""
        start = time.monotonic_ns()
        self._state_sent_ns[0] = start
        self._publish_state(0, np.zeros(5))
        for k in range(1, self.steps + 1):
            self._spin_until(executor, start + k * self.dt_ns)
            self._consumed = k - 1
            self._check_realtime_timeout()
            self._report_late_commands(k)
            if self._ahead is not None and not self._in_timeout:
                self._q, self._qd, efforts = self._ahead
            else:
                efforts = self._policy_efforts() if self._in_timeout else self._held
                self._q, self._qd = rk4_step(self.params, self._q, self._qd, efforts, self.dt)
            self._ahead = None
            self.step = k
            self._state_sent_ns[k] = time.monotonic_ns()
            self._publish_state(k, generalised_efforts(efforts))
        give_up = time.monotonic() + self.command_timeout
        while not self._answered[-1] and (left := give_up - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=left)
        self._consumed = self.steps
        self.counters.missing = int(self.steps + 1 - np.count_nonzero(self._answered))
        self._finish(EXIT_OK, OK, "run complete")

    def _report_late_commands(self, k: int) -> None:
        """Late commands in realtime: a WARN diagnostic at most every DIAGNOSTICS_EVERY steps."""
        if self.counters.late > self._late_reported and k >= self._next_late_report:
            self._late_reported = self.counters.late
            self._next_late_report = k + DIAGNOSTICS_EVERY
            self._publish_diagnostics(WARN, f"{self.counters.late} late command(s)")


def _help_epilog() -> str:
    lines = ["ROS parameters (--ros-args -p NAME:=VALUE; all read-only):"]
    lines += [spec.help_line() for spec in (MODE_SPEC, *parameter_specs())]
    lines.append(
        "Exit codes: 0 run complete, 2 invalid parameter, 3 start-up or command "
        "timeout, 130 stopped by Ctrl-C / SIGTERM."
    )
    return "\n".join(lines)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``rpr-plant``: run one plant until the run is complete.

    ``args`` is a full argument vector (program name first), default sys.argv.
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog="rpr-plant",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Simulated 2-RPR manipulator: integrates the dynamics (RK4) and publishes "
        "/joint_states, /platform/pose, /clock and /diagnostics; takes efforts on "
        "/effort_commands.",
        epilog=_help_epilog(),
    )
    parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    try:
        node = PlantNode()
    except ParameterError as exc:
        print(f"rpr-plant: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return EXIT_PARAMETER
    executor = EventsExecutor()  # spun with spin_once only: see rpr_control.controller_node.main
    executor.add_node(node)
    try:
        code = node.run(executor)
        if not node.flush():
            node.get_logger().warning(
                f"not every message was acknowledged within {FLUSH_TIMEOUT:g} s"
            )
        return code
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_INTERRUPTED
    except RCLError:
        if node.context.ok():
            raise
        return EXIT_INTERRUPTED  # Ctrl-C / SIGTERM shut the context down while publishing
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
