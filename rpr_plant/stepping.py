"""How the simulated plant steps, apart from ROS: run protocols, watchdog, loop statistics.

Plain Python state objects owned by :class:`rpr_plant.plant_node.PlantNode`
(as ros2/demos' topic_monitor owns its topic statistics): the node feeds
them the commands it receives and the time -- every method that needs the
clock takes ``now_ns``, nanoseconds of a monotonic clock -- and publishes,
logs and reports what they return.  Nothing here imports rclpy or reads a
clock, so the protocols are unit-tested with a fake clock.

* :class:`LockstepSession` -- publish the state at t_k, wait for the command
  stamped t_k, integrate one step with :func:`rpr_plant.dynamics.rk4_step`,
  repeat.  The command for the last state (k = N) ends the run without a
  further step: N + 1 states, N + 1 commands.
* :class:`RealtimeSession` -- steps on an absolute-deadline schedule of
  period dt with a zero-order hold on the latest valid command, and counts
  late commands (arrived after their step was integrated), missing ones
  (never arrived) and overruns (steps that started after their deadline).
  The command that answers the newest state is integrated as soon as it
  arrives, so the next state goes out at its deadline; a command that
  arrives later than that is integrated at the deadline, as is the policy
  after a timeout.
* :class:`CommandWatchdog` -- when no valid command arrives within
  ``command_timeout``, the run applies ``timeout_policy`` (``zero_effort``:
  all efforts 0; ``hold_last``: the last valid command).  Lockstep then ends
  with exit code 3; realtime goes on applying the policy at every step until
  commands return, then holds the newest one again and reports the
  resumption (a restarted controller takes over).
* :class:`LoopStatistics` -- the realtime loop's state-to-command latency and step-period jitter.
* :class:`StartupGate` -- when enough readers and a controller are matched to start stepping.

Every integrated state is checked (:mod:`rpr_plant.divergence`): a state that
is not finite, has a leg length <= 0 or breaks the loop closure ends the run
(exit code 3) with one line naming the step, the state and the likely cause,
before it is published.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from rpr_interfaces.cdr import seconds_from_ns, step_time_ns
from rpr_interfaces.contract import ERROR, EXIT_FAILURE, EXIT_OK, OK, WARN, PlantStatus
from rpr_interfaces.topics import TOPIC_EFFORT_COMMANDS, TOPIC_JOINT_STATES
from rpr_plant.divergence import divergence_report, state_fault
from rpr_plant.dynamics import rk4_step
from rpr_plant.model import ManipulatorParams, project_onto_loop_closure
from rpr_plant.sensors import MEASURED_VALUES, MeasurementNoise, check_noise_std

__all__ = [
    "DIAGNOSTICS_EVERY",
    "FLUSH_AFTER_TIMEOUT",
    "FLUSH_TIMEOUT",
    "MODES",
    "SETTLE_TIME",
    "TIMEOUT_POLICIES",
    "CommandWatchdog",
    "End",
    "LockstepSession",
    "LoopStatistics",
    "PlantCounters",
    "PlantSession",
    "PlantSettings",
    "RealtimeSession",
    "Report",
    "Startup",
    "StartupGate",
    "State",
    "make_session",
]

MODES: tuple[str, ...] = ("lockstep", "realtime")
TIMEOUT_POLICIES: tuple[str, ...] = ("zero_effort", "hold_last")

DIAGNOSTICS_EVERY = 100
"""Steps between two periodic plant diagnostics (and between two late-command reports)."""

SETTLE_TIME = 0.3
"""Wall time [s] between the endpoints being matched and the first state."""

FLUSH_TIMEOUT = 3.5
"""Bound [s] on the wait for acknowledgements at the end of a run; Fast DDS readers acknowledge
on the writer's periodic heartbeat (every 3 s by default, 0.1 s with rpr-run's
config/fastdds.xml), so a complete flush takes up to ~3 s."""

FLUSH_AFTER_TIMEOUT = 0.3
"""Bound [s] on that wait after a start-up or command timeout: the silent peer may be dead, and a
dead reader stays matched (never acknowledging) until its lease expires.  A live reader
acknowledges on the next heartbeat, 0.1 s with config/fastdds.xml; the states of a lockstep run
stopped by a timeout went out command_timeout before the wait, so only the final diagnostic is
new to it."""


def _ns(seconds: float) -> int:
    """Seconds as integer nanoseconds."""
    return int(round(seconds * 1e9))


@dataclass(frozen=True)
class PlantSettings:
    """What a run is: stepping mode, step dt [s], steps N, the watchdog, the model, the start.

    Build it with :meth:`from_values`, which validates everything.
    """

    mode: str
    dt: float
    steps: int
    command_timeout: float
    timeout_policy: str
    params: ManipulatorParams
    initial_q: np.ndarray
    """Initial joint positions (5,) [rad, m, rad, m, rad], on the loop closure."""
    initial_qd: np.ndarray
    """Initial joint rates (5,), zero projected onto the loop closure."""
    noise_std: tuple[float, ...] = (0.0,) * MEASURED_VALUES
    """Standard deviations of the measured state (10,) [rad, m, rad, m, rad, then per s]
    (:mod:`rpr_plant.sensors`); all zero: /joint_states is the true state."""
    noise_seed: int = 0
    """Seed of the measurement noise."""

    @property
    def dt_ns(self) -> int:
        """The step [ns]."""
        return _ns(self.dt)

    @classmethod
    def from_values(
        cls,
        *,
        mode: str,
        dt: float,
        duration: float,
        command_timeout: float,
        timeout_policy: str,
        initial_q: Sequence[float],
        manipulator: Mapping[str, float],
        measurement_noise_std: Sequence[float] = (0.0,) * MEASURED_VALUES,
        noise_seed: int = 0,
    ) -> PlantSettings:
        """The settings of the parameter values; ValueError naming a value that cannot be used.

        ``duration`` [s] becomes round(duration / dt) steps; ``initial_q`` is
        projected onto the loop closure, at rest; ``manipulator`` holds every
        field of :class:`ManipulatorParams`; ``measurement_noise_std`` and
        ``noise_seed`` are those of :class:`~rpr_plant.sensors.MeasurementNoise`.
        """
        noise_std = check_noise_std(measurement_noise_std, "parameter measurement_noise_std")
        MeasurementNoise(noise_std, noise_seed)  # validates the seed
        if mode not in MODES:
            raise ValueError(f"parameter mode={mode!r} must be one of {', '.join(MODES)}")
        if timeout_policy not in TIMEOUT_POLICIES:
            raise ValueError(
                f"parameter timeout_policy={timeout_policy!r} must be "
                f"one of {', '.join(TIMEOUT_POLICIES)}"
            )
        steps = int(round(duration / dt))
        if steps < 1:
            raise ValueError(
                f"parameter duration={duration!r} s is shorter than one step dt={dt!r} s"
            )
        params = ManipulatorParams(
            **{f.name: manipulator[f.name] for f in fields(ManipulatorParams)}
        )
        q0 = np.asarray(initial_q, dtype=float)
        if q0.shape != (5,) or not np.all(np.isfinite(q0)) or q0[1] <= 0.0 or q0[3] <= 0.0:
            raise ValueError(
                f"parameter initial_q={q0.tolist()!r} must be 5 finite values "
                f"[rad, m, rad, m, rad] with leg lengths zeta1, zeta2 > 0 m"
            )
        try:
            q, qd = project_onto_loop_closure(params, q0, np.zeros(5))
        except ValueError as exc:
            raise ValueError(f"parameter initial_q={q0.tolist()!r}: {exc}") from None
        return cls(
            mode,
            dt,
            steps,
            command_timeout,
            timeout_policy,
            params,
            q,
            qd,
            tuple(noise_std.tolist()),
            noise_seed,
        )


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


@dataclass(frozen=True)
class State:
    """A state for the node to publish: step k, q and qd (5,) [SI], the efforts (3,) that led to it.

    ``efforts`` [N.m, N, N] are those integrated over the step before (zero for state 0).
    """

    step: int
    q: np.ndarray
    qd: np.ndarray
    efforts: np.ndarray


@dataclass(frozen=True)
class Report:
    """An incident for the node to report: a diagnostic (level, message), and a log line.

    ``log`` is the log line's severity, ``logging.INFO`` or ``logging.ERROR``, or 0 for a
    diagnostic alone.
    """

    level: bytes
    message: str
    log: int = 0


@dataclass(frozen=True)
class End:
    """The end of a run: exit code, level of the final diagnostic, what ended it.

    ``level`` is ERROR for a failure (the node logs ``message`` as an error
    too); a complete run with incidents (any counter but overruns) is WARN.
    """

    code: int
    level: bytes
    message: str


class Startup(enum.Enum):
    """What the start-up check concluded."""

    WAIT = "wait"
    START = "start"
    TIMEOUT = "timeout"


class StartupGate:
    """Stepping starts once enough readers and a controller have been matched for SETTLE_TIME.

    Parameters
    ----------
    required_subscribers
        Readers of /joint_states to wait for.
    timeout
        Wall time [s] to wait for them, counted from ``created_ns``.
    created_ns
        When the node came up [ns].
    command_topic
        The topic the controller publishes its commands on.
    """

    def __init__(
        self,
        required_subscribers: int,
        timeout: float,
        created_ns: int,
        command_topic: str = TOPIC_EFFORT_COMMANDS,
    ) -> None:
        self.required_subscribers = required_subscribers
        self.timeout = timeout
        self.command_topic = command_topic
        self._deadline_ns = created_ns + _ns(timeout)
        self._matched_ns: int | None = None

    def check(self, subscribers: int, controllers: int, now_ns: int) -> Startup:
        """START once matched without a break for SETTLE_TIME; TIMEOUT when unmatched past it."""
        if subscribers >= self.required_subscribers and controllers >= 1:
            if self._matched_ns is None:
                self._matched_ns = now_ns
            return Startup.START if now_ns - self._matched_ns >= _ns(SETTLE_TIME) else Startup.WAIT
        self._matched_ns = None
        return Startup.TIMEOUT if now_ns > self._deadline_ns else Startup.WAIT

    def reason(self, subscribers: int, controllers: int) -> str:
        """What the ERROR diagnostic and the log say about a start-up timeout."""
        return (
            f"start-up timeout: after startup_timeout = {self.timeout:g} s "
            f"{TOPIC_JOINT_STATES} has {subscribers} of {self.required_subscribers} "
            f"required subscriber(s) and {self.command_topic} has {controllers} "
            f"publisher(s)"
        )


class CommandWatchdog:
    """Trips when no valid command has come for longer than the command timeout.

    Parameters
    ----------
    timeout
        ``command_timeout`` [s of wall time]; exactly that long without a
        command is not a timeout, longer is.
    policy
        The efforts a tripped watchdog applies: ``zero_effort`` or ``hold_last``.
    """

    def __init__(self, timeout: float, policy: str) -> None:
        self.timeout_ns = _ns(timeout)
        self.policy = policy
        self.tripped = False
        self.last_valid_ns = 0

    def start(self, now_ns: int) -> None:
        """Start watching at ``now_ns``, as if a valid command had come then."""
        self.last_valid_ns = now_ns
        self.tripped = False

    def command(self, now_ns: int) -> float | None:
        """A valid command at ``now_ns``: the outage [s] it ends if the watchdog had tripped."""
        outage = (now_ns - self.last_valid_ns) / 1e9 if self.tripped else None
        self.last_valid_ns = now_ns
        self.tripped = False
        return outage

    def check(self, now_ns: int, since_ns: int | None = None) -> float | None:
        """Trip if silent for longer than the timeout; the latency [s] if it trips now, else None.

        Silent since ``since_ns`` (default: the last valid command); the
        latency is counted from the last valid command.
        """
        since = self.last_valid_ns if since_ns is None else since_ns
        if self.tripped or now_ns - since <= self.timeout_ns:
            return None
        self.tripped = True
        return (now_ns - self.last_valid_ns) / 1e9

    def efforts(self, held: np.ndarray) -> np.ndarray:
        """Efforts [T1, F1, F2] the policy applies: zeros, or ``held`` (the last valid command)."""
        return held if self.policy == "hold_last" else np.zeros(3)


class LoopStatistics:
    """When each state went out and when its command came back, for the realtime loop's figures.

    Parameters
    ----------
    steps
        N: states 0..N are recorded.
    dt_ns
        The step [ns], the period the jitter is measured against.
    """

    def __init__(self, steps: int, dt_ns: int) -> None:
        self.dt_ns = dt_ns
        self._sent_ns = np.zeros(steps + 1, dtype=np.int64)
        self._latency_ns = np.full(steps + 1, -1, dtype=np.int64)

    def state_sent(self, k: int, now_ns: int) -> None:
        """The state of step k went out at ``now_ns``."""
        self._sent_ns[k] = now_ns

    def command_received(self, k: int, now_ns: int) -> None:
        """The command answering state k came at ``now_ns``."""
        self._latency_ns[k] = now_ns - self._sent_ns[k]

    def figures(self, last_step: int) -> dict[str, float]:
        """latency_p50/p99 and jitter_p99 [us] over states 0..last_step (empty before step 1).

        latency: from sending the state of step k to receiving the command
        stamped k (answered steps only); jitter: |interval between sending
        states k - 1 and k - dt|, the deviation of the step period.
        """
        if last_step < 1:
            return {}
        latency = self._latency_ns[self._latency_ns >= 0]
        jitter = np.abs(np.diff(self._sent_ns[: last_step + 1]) - self.dt_ns)
        figures = {}
        if latency.size:
            figures.update(
                latency_p50=float(np.percentile(latency, 50)) / 1e3,
                latency_p99=float(np.percentile(latency, 99)) / 1e3,
            )
        figures["jitter_p99"] = float(np.percentile(jitter, 99)) / 1e3
        return figures


class PlantSession:
    """What both modes share: the state, the held command, the counters, the watchdog, the end.

    ``step`` is the newest state's step, ``held`` the command held [T1, F1,
    F2], ``ended`` the :class:`End` once the run is over and ``wall_time``
    its wall time [s] from :meth:`start` to the end.
    """

    mode = ""

    def __init__(self, settings: PlantSettings) -> None:
        self.settings = settings
        self.counters = PlantCounters()
        self.watchdog = CommandWatchdog(settings.command_timeout, settings.timeout_policy)
        self.step = 0
        self.q, self.qd = settings.initial_q, settings.initial_qd
        self.applied = np.zeros(3)
        """Efforts integrated into the newest state."""
        self.held = np.zeros(3)
        self.started = False
        self.start_ns = 0
        self.ended: End | None = None
        self.wall_time = 0.0
        self._timeout_text = ""
        self._dt_ns = settings.dt_ns

    def state(self) -> State:
        """The newest state."""
        return State(self.step, self.q, self.qd, self.applied)

    def start(self, now_ns: int) -> None:
        """Stepping starts at ``now_ns``: the watchdog counts from here."""
        self.started = True
        self.start_ns = now_ns
        self.watchdog.start(now_ns)

    def reject(self) -> int:
        """Count an unusable command (the last good one stays held); the count so far."""
        self.counters.rejected += 1
        return self.counters.rejected

    def fail_startup(self, reason: str, now_ns: int) -> End:
        """End the run on a start-up timeout (exit code 3)."""
        self.counters.timeouts += 1
        return self._end(EXIT_FAILURE, ERROR, reason, now_ns)

    def newest_stamp_ns(self) -> int:
        """The stamp [ns] of the newest state: the one an unstamped (forward) command answers.

        In lockstep it is the one state outstanding, so taking each unstamped
        command as stamped so pairs it with the state it answers (why:
        :mod:`rpr_interfaces.command_interface`); in realtime it attributes a
        command to the newest state.
        """
        return step_time_ns(self.step, self._dt_ns)

    def _stamped_step(self, stamp: int | None) -> int | None:
        """The step whose state a command stamped ``stamp`` [ns] answers; None if it names none."""
        if stamp is None:
            return None
        k, rest = divmod(stamp, self._dt_ns)
        return k if rest == 0 else None

    def running_status(self) -> tuple[bytes, str]:
        """Level and message of the periodic diagnostic: the timeout while tripped, else OK."""
        return (ERROR, self._timeout_text) if self.watchdog.tripped else (OK, "running")

    def status(self) -> PlantStatus:
        """The values of the plant's diagnostic at the newest step."""
        c = self.counters
        return PlantStatus(
            self.mode,
            self.step,
            seconds_from_ns(step_time_ns(self.step, self._dt_ns)),
            c.rejected,
            c.late,
            c.missing,
            c.timeouts,
            self.watchdog.policy,
            c.last_timeout_latency,
        )

    @property
    def flush_timeout(self) -> float:
        """Bound [s] on the wait for acknowledgements at the end (shorter after a timeout)."""
        return FLUSH_AFTER_TIMEOUT if self.counters.timeouts else FLUSH_TIMEOUT

    def loop_statistics(self) -> dict[str, float]:
        """Loop quality figures [us] (realtime only; see :class:`LoopStatistics`)."""
        return {}

    def figures(self) -> dict[str, float | int]:
        """The run's figures for the finished event: steps, published, wall [s], counters."""
        c = self.counters
        return {
            "steps": self.step,
            "published": self.step + 1 if self.started else 0,
            "wall": self.wall_time,
            "rejected": c.rejected,
            "stale": c.stale,
            "late": c.late,
            "missing": c.missing,
            "timeouts": c.timeouts,
            "overruns": c.overruns,
            "last_timeout_latency": c.last_timeout_latency,
            **self.loop_statistics(),
        }

    def summary(self) -> str:
        """The final log line of an ended run."""
        c = self.counters
        wall = self.wall_time
        per_step = wall / max(self.step, 1)
        ratio = self.step * self.settings.dt / wall if wall > 0.0 else 0.0
        late_share = c.late / (self.settings.steps + 1)
        detected = (
            ""
            if math.isnan(c.last_timeout_latency)
            else f" (last detected {c.last_timeout_latency * 1e3:.1f} ms after the last valid "
            f"command, {self.watchdog.policy})"
        )
        loop = "".join(
            f", {name.replace('_', ' ')} {value:.0f} us"
            for name, value in self.loop_statistics().items()
        )
        return (
            f"finished ({self.ended.message}): {self.step} steps, {wall:.3f} s wall "
            f"({per_step * 1e3:.3f} ms/step), sim/wall {ratio:.3f}; rejected {c.rejected}, "
            f"stale {c.stale}, late {c.late} ({late_share:.1%}), missing {c.missing}, "
            f"timeouts {c.timeouts}{detected}, overruns {c.overruns}{loop}"
        )

    def _timed_out(self, latency: float) -> str:
        """Count a command timeout ``latency`` [s] after the last valid command; what to report."""
        self.counters.timeouts += 1
        self.counters.last_timeout_latency = latency
        return (
            f"command timeout: no command for step {self.step} (t = "
            f"{self.step * self.settings.dt:.6g} s) within command_timeout = "
            f"{self.settings.command_timeout:g} s, {latency:.4f} s since the last valid one; "
            f"{self.watchdog.policy} applied {self.watchdog.efforts(self.held).tolist()}"
        )

    def _integrate(self, efforts: np.ndarray) -> tuple[np.ndarray, np.ndarray, str | None]:
        """(q, qd, fault): the state one step on with ``efforts`` held (Eq. 4.101, RK4).

        ``fault`` says why that state is not physical
        (:func:`rpr_plant.divergence.state_fault`), None if it is; the
        arithmetic of a diverging step raises no warnings.
        """
        with np.errstate(all="ignore"):
            try:
                q, qd = rk4_step(self.settings.params, self.q, self.qd, efforts, self.settings.dt)
            except ValueError as exc:  # leg 2 of zero length: no pose closes the loop
                return self.q, self.qd, str(exc)
        return q, qd, state_fault(self.settings.params, q, qd)

    def _diverged(self, fault: str, efforts: np.ndarray, now_ns: int) -> End:
        """End the run (exit code 3) on the unphysical state of the next step."""
        report = divergence_report(self.step + 1, self.settings.dt, fault, efforts)
        return self._end(EXIT_FAILURE, ERROR, f"{report}; run stopped", now_ns)

    def _end(self, code: int, level: bytes, message: str, now_ns: int) -> End:
        self.wall_time = (now_ns - self.start_ns) / 1e9 if self.started else 0.0
        c = self.counters
        if level != ERROR and (c.rejected or c.stale or c.late or c.missing or c.timeouts):
            level = WARN
        self.ended = End(code, level, message)
        return self.ended


class LockstepSession(PlantSession):
    """Lockstep: each state waits for its command; the watchdog counts from the state's publication.

    Drive it with :meth:`start` (then publish :meth:`state`), :meth:`command`
    for every command and :meth:`check_timeout` every :attr:`check_period`.
    """

    mode = "lockstep"

    def __init__(self, settings: PlantSettings) -> None:
        super().__init__(settings)
        self._awaited_since_ns = 0

    @property
    def check_period(self) -> float:
        """How often [s] to call :meth:`check_timeout`: a tenth of the timeout, at most 0.1 s."""
        return min(0.1, self.settings.command_timeout / 10.0)

    def start(self, now_ns: int) -> None:
        """Stepping starts at ``now_ns``: state 0 is awaited from now."""
        super().start(now_ns)
        self._awaited_since_ns = now_ns

    def command(
        self, stamp: int | None, efforts: np.ndarray | None, now_ns: int
    ) -> State | End | None:
        """A command stamped ``stamp`` [ns] (None: unreadable) with ``efforts`` (None: rejected).

        Returns the next state to publish, the End (the command for state N)
        or None: a command for any other step than the awaited one is stale.
        A rejected command for the awaited step takes the step with the last
        good command held.
        """
        if not self.started or self.ended or self._stamped_step(stamp) != self.step:
            self.counters.stale += 1
            return None
        if efforts is not None:
            self.held = efforts
            self.watchdog.command(now_ns)
        if self.step == self.settings.steps:
            return self._end(EXIT_OK, OK, "run complete", now_ns)
        q, qd, fault = self._integrate(self.held)
        if fault is not None:
            return self._diverged(fault, self.held, now_ns)
        self.q, self.qd = q, qd
        self.applied = self.held
        self.step += 1
        self._awaited_since_ns = now_ns
        return self.state()

    def check_timeout(self, now_ns: int) -> End | None:
        """The End (exit code 3) if the awaited command is overdue; the policy's efforts held."""
        if not self.started or self.ended:
            return None
        latency = self.watchdog.check(now_ns, since_ns=self._awaited_since_ns)
        if latency is None:
            return None
        reason = self._timed_out(latency)
        self.held = self.watchdog.efforts(self.held)
        return self._end(EXIT_FAILURE, ERROR, f"{reason}, run stopped", now_ns)


class RealtimeSession(PlantSession):
    """Realtime: a step every dt of wall time, zero-order hold, late and missing commands counted.

    Drive it with :meth:`start` and :meth:`schedule` (then publish
    :meth:`state`); then for k = 1..N: at the deadline :meth:`deadline_ns`
    (:meth:`overran` if it was already past), :meth:`close_step`, then
    :meth:`advance`, :meth:`state_sent` and publish; between them
    :meth:`command` for every command; at last :meth:`finish`, once the last
    state is answered or ``command_timeout`` later.
    """

    mode = "realtime"

    def __init__(self, settings: PlantSettings) -> None:
        super().__init__(settings)
        self.statistics = LoopStatistics(settings.steps, self._dt_ns)
        self._answered = np.zeros(settings.steps + 1, dtype=bool)
        self._consumed = -1
        """The newest step whose command can no longer be integrated in time."""
        self._held_step = -1
        self._ahead: tuple[np.ndarray, np.ndarray, str | None, np.ndarray] | None = None
        """(q, qd, fault, efforts) of the next step, integrated when its command arrived."""
        self._origin_ns = 0
        self._late_reported = 0
        self._next_late_report = 0

    def schedule(self, now_ns: int) -> State:
        """The schedule starts at ``now_ns`` with state 0 (which goes out now)."""
        self._origin_ns = now_ns
        self.statistics.state_sent(0, now_ns)
        return self.state()

    def deadline_ns(self) -> int:
        """When the next state is due [ns]."""
        return self._origin_ns + (self.step + 1) * self._dt_ns

    def overran(self, now_ns: int) -> bool:
        """Whether the next step starts after its deadline (counted as an overrun)."""
        if now_ns < self.deadline_ns():
            return False
        self.counters.overruns += 1
        return True

    @property
    def last_answered(self) -> bool:
        """Whether the last state (step N) has had its command."""
        return bool(self._answered[-1])

    def command(self, stamp: int | None, efforts: np.ndarray | None, now_ns: int) -> Report | None:
        """A command stamped ``stamp`` [ns] (None: unreadable) with ``efforts`` (None: rejected).

        The first command for a published step counts (late if that step was
        integrated already); any other is stale.  The newest valid one is
        held.  Returns a Report when it ends an outage (the watchdog had
        tripped), else None.
        """
        k = self._stamped_step(stamp)
        if (
            not self.started
            or self.ended
            or k is None
            or not 0 <= k <= self.step
            or self._answered[k]
        ):
            self.counters.stale += 1
            return None
        self._answered[k] = True
        self.statistics.command_received(k, now_ns)
        if k <= self._consumed:
            self.counters.late += 1
        if efforts is None:
            return None
        if k > self._held_step:
            self.held, self._held_step = efforts, k
        outage = self.watchdog.command(now_ns)
        if k == self.step < self.settings.steps and self._ahead is None:
            # The answer to the newest state: nothing newer can arrive before the next
            # deadline, so integrate now and publish the next state at the deadline itself.
            self._ahead = (*self._integrate(self.held), self.held)
        if outage is None:
            return None
        return Report(
            WARN,
            f"commands resumed after {outage:.3f} s: the command for step {k} "
            f"(t = {k * self.settings.dt:.6g} s) is held",
            logging.INFO,
        )

    def close_step(self, now_ns: int) -> list[Report]:
        """The next step's deadline has come (at ``now_ns``): what to report before it is taken.

        Commands for the steps so far count as late from now on; the watchdog
        may trip (an ERROR, logged); late commands are reported (a WARN) at
        most every DIAGNOSTICS_EVERY steps.
        """
        k = self.step + 1
        self._consumed = k - 1
        reports = []
        latency = self.watchdog.check(now_ns)
        if latency is not None:
            self._timeout_text = f"{self._timed_out(latency)} until commands resume"
            reports.append(Report(ERROR, self._timeout_text, logging.ERROR))
        if self.counters.late > self._late_reported and k >= self._next_late_report:
            self._late_reported = self.counters.late
            self._next_late_report = k + DIAGNOSTICS_EVERY
            reports.append(Report(WARN, f"{self.counters.late} late command(s)"))
        return reports

    def advance(self) -> State | End:
        """Take the next step: integrated ahead, or now with the held command or the policy.

        The End (exit code 3, at the step's deadline) if the new state is not physical.
        """
        if self._ahead is not None and not self.watchdog.tripped:
            q, qd, fault, efforts = self._ahead
        else:
            efforts = self.watchdog.efforts(self.held) if self.watchdog.tripped else self.held
            q, qd, fault = self._integrate(efforts)
        self._ahead = None
        if fault is not None:
            return self._diverged(fault, efforts, self.deadline_ns())
        self.q, self.qd = q, qd
        self.applied = efforts
        self.step += 1
        return self.state()

    def state_sent(self, now_ns: int) -> None:
        """The newest state went out at ``now_ns``."""
        self.statistics.state_sent(self.step, now_ns)

    def finish(self, now_ns: int) -> End:
        """End the complete run: every state without its command by now is missing."""
        self._consumed = self.settings.steps
        self.counters.missing = int(self.settings.steps + 1 - np.count_nonzero(self._answered))
        return self._end(EXIT_OK, OK, "run complete", now_ns)

    def loop_statistics(self) -> dict[str, float]:
        """latency_p50/p99 and jitter_p99 [us] so far (see :meth:`LoopStatistics.figures`)."""
        return self.statistics.figures(self.step)


def make_session(settings: PlantSettings) -> LockstepSession | RealtimeSession:
    """The session of the settings' mode."""
    return {"lockstep": LockstepSession, "realtime": RealtimeSession}[settings.mode](settings)
