"""Unit tests of rpr_plant.stepping: the plant's protocols driven by a fake clock, without ROS.

Times are written in milliseconds of a fake monotonic clock (``ms(x)`` gives
the nanoseconds the state objects take).  The states a session takes are
compared with :func:`rpr_plant.dynamics.rk4_step` run here with the efforts
the test sent: the session must integrate exactly those (bit for bit, as the
same function is evaluated on the same numbers).
"""

from __future__ import annotations

import logging
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from support import DT_NS

from rpr_interfaces.contract import ERROR, EXIT_FAILURE, EXIT_OK, OK, WARN
from rpr_plant.dynamics import rk4_step
from rpr_plant.model import ManipulatorParams, project_onto_loop_closure
from rpr_plant.stepping import (
    DIAGNOSTICS_EVERY,
    FLUSH_AFTER_TIMEOUT,
    FLUSH_TIMEOUT,
    SETTLE_TIME,
    CommandWatchdog,
    End,
    LockstepSession,
    LoopStatistics,
    PlantSettings,
    RealtimeSession,
    Report,
    Startup,
    StartupGate,
    State,
    make_session,
)

DT = 1e-3
Q0 = (1.0439, 1.1960, 1.7023, 0.7729, 5.5501)
MODEL = ManipulatorParams().to_dict()


def ms(t: float) -> int:
    """Fake-clock time [ns] of ``t`` milliseconds."""
    return int(round(t * 1_000_000))


def settings(mode: str = "lockstep", steps: int = 5, timeout: float = 0.5, policy="zero_effort"):
    return PlantSettings.from_values(
        mode=mode,
        dt=DT,
        duration=steps * DT,
        command_timeout=timeout,
        timeout_policy=policy,
        initial_q=Q0,
        manipulator=MODEL,
    )


def efforts(k: int) -> np.ndarray:
    """The command [T1, F1, F2] the tests answer state k with (different at every step)."""
    return np.array([20.0 * np.sin(0.3 * k), 15.0 - 0.5 * k, -8.0 + 0.25 * k])


def reference(start: State, applied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step from ``start`` with ``applied`` held, on the default model."""
    return rk4_step(ManipulatorParams(), start.q, start.qd, applied, DT)


def assert_step(before: State, after: State, applied: np.ndarray) -> None:
    """``after`` is one step after ``before``, integrated with ``applied``, and reports it."""
    q, qd = reference(before, applied)
    assert after.step == before.step + 1
    np.testing.assert_array_equal(after.q, q)
    np.testing.assert_array_equal(after.qd, qd)
    np.testing.assert_array_equal(after.efforts, applied)


def test_stepping_imports_no_rclpy():
    probe = "import sys, rpr_plant.stepping; print('rclpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------


def test_settings_round_the_duration_to_steps_and_start_on_the_loop_closure():
    s = settings(steps=1000)
    assert s.steps == 1000 and s.dt_ns == DT_NS
    q, qd = project_onto_loop_closure(ManipulatorParams(), np.array(Q0), np.zeros(5))
    np.testing.assert_array_equal(s.initial_q, q)
    np.testing.assert_array_equal(s.initial_qd, qd)
    assert make_session(s).mode == "lockstep" and isinstance(make_session(s), LockstepSession)
    assert isinstance(make_session(settings("realtime")), RealtimeSession)


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"mode": "fast"}, "mode='fast' must be one of lockstep, realtime"),
        (
            {"timeout_policy": "brake"},
            "timeout_policy='brake' must be one of zero_effort, hold_last",
        ),
        ({"duration": 4e-4}, "duration=0.0004 s is shorter than one step dt=0.001 s"),
        ({"initial_q": [1.0, 1.2, 1.7, 0.78]}, "must be 5 finite values"),
        ({"initial_q": [1.0, 1.2, 1.7, 0.0, 5.5]}, "zeta1, zeta2 > 0 m"),
        ({"initial_q": [1.0, 1.2, 1.7, 0.78, math.nan]}, "must be 5 finite values"),
        ({"manipulator": {**MODEL, "a": -1.0}}, "a=-1.0 must be > 0"),
    ],
)
def test_settings_refuse_unusable_values_in_one_sentence(change, fragment):
    values = dict(
        mode="lockstep",
        dt=DT,
        duration=1.0,
        command_timeout=0.5,
        timeout_policy="zero_effort",
        initial_q=Q0,
        manipulator=MODEL,
    )
    with pytest.raises(ValueError, match=re.escape(fragment)) as info:
        PlantSettings.from_values(**{**values, **change})
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------------------
# Watchdog
# ---------------------------------------------------------------------------


def test_watchdog_expires_just_after_command_timeout_not_at_it():
    dog = CommandWatchdog(0.5, "zero_effort")
    dog.start(ms(1000))
    assert dog.check(ms(1500)) is None and not dog.tripped  # exactly command_timeout: not yet
    assert dog.check(ms(1500) + 1) == pytest.approx(0.5 + 1e-9, abs=1e-12)  # 1 ns later: expired
    assert dog.tripped
    assert dog.check(ms(1600)) is None  # trips once per outage


def test_watchdog_resume_reports_the_outage_and_watches_again():
    dog = CommandWatchdog(0.02, "zero_effort")
    dog.start(0)
    assert dog.command(ms(15)) is None  # a valid command before any timeout: no outage
    assert dog.check(ms(36)) == pytest.approx(0.021)
    assert dog.command(ms(80)) == pytest.approx(0.065)  # from the last valid command at 15 ms
    assert not dog.tripped
    assert dog.check(ms(100)) is None
    assert dog.check(ms(101)) == pytest.approx(0.021)


def test_watchdog_counts_the_silence_from_since_but_the_latency_from_the_last_valid_command():
    dog = CommandWatchdog(0.5, "zero_effort")
    dog.start(0)
    assert dog.check(ms(700), since_ns=ms(300)) is None
    assert dog.check(ms(801), since_ns=ms(300)) == pytest.approx(0.801)


@pytest.mark.parametrize("policy, expected", [("zero_effort", np.zeros(3)), ("hold_last", None)])
def test_watchdog_policies(policy, expected):
    held = np.array([1.5, -2.0, 3.0])
    applied = CommandWatchdog(0.5, policy).efforts(held)
    np.testing.assert_array_equal(applied, held if expected is None else expected)


# ---------------------------------------------------------------------------
# Lockstep
# ---------------------------------------------------------------------------


def started_lockstep(**kw) -> LockstepSession:
    session = make_session(settings("lockstep", **kw))
    session.start(ms(0))
    return session


def test_lockstep_takes_n_plus_1_states_and_ends_on_the_n_plus_1st_command():
    session = started_lockstep(steps=5)
    states = [session.state()]
    assert states[0].step == 0 and np.all(states[0].efforts == 0.0)
    for k in range(5):
        out = session.command(k * DT_NS, efforts(k), ms(1 + k))
        assert isinstance(out, State)
        assert_step(states[-1], out, efforts(k))
        states.append(out)
    end = session.command(5 * DT_NS, efforts(5), ms(7))
    assert end == End(EXIT_OK, OK, "run complete")
    assert len(states) == 6 and session.step == 5  # N + 1 states, N + 1 commands
    assert session.ended is end and session.wall_time == pytest.approx(0.007)
    assert session.figures()["published"] == 6 and session.figures()["steps"] == 5
    assert session.command(5 * DT_NS, efforts(5), ms(8)) is None  # after the end: stale
    assert session.counters.stale == 1


def test_lockstep_ignores_stale_stamps_and_counts_them():
    session = started_lockstep()
    stale = [None, DT_NS, -DT_NS, DT_NS // 2, 7 * DT_NS]
    for i, stamp in enumerate(stale):
        assert session.command(stamp, efforts(0), ms(i)) is None
    assert session.counters.stale == len(stale) and session.step == 0
    assert isinstance(session.command(0, efforts(0), ms(9)), State)


def test_lockstep_commands_before_the_start_are_stale():
    session = make_session(settings("lockstep"))
    assert session.command(0, efforts(0), ms(1)) is None
    assert session.counters.stale == 1 and session.check_timeout(ms(10_000)) is None


def test_lockstep_rejected_command_takes_the_step_with_the_last_good_one():
    session = started_lockstep()
    first = session.command(0, efforts(0), ms(1))
    assert session.reject() == 1
    second = session.command(DT_NS, None, ms(2))  # rejected: its stamp is known, its efforts not
    assert_step(first, second, efforts(0))
    assert session.counters.rejected == 1
    session.command(2 * DT_NS, efforts(2), ms(3))
    np.testing.assert_array_equal(session.held, efforts(2))


@pytest.mark.parametrize("policy", ["zero_effort", "hold_last"])
def test_lockstep_watchdog_stops_the_run_just_after_command_timeout(policy):
    session = started_lockstep(timeout=0.5, policy=policy)
    session.command(0, efforts(0), ms(100))  # the last valid command
    session.command(DT_NS, None, ms(200))  # a rejected one: awaited from here, not valid
    assert session.check_period == pytest.approx(0.05)
    assert session.check_timeout(ms(700)) is None  # exactly command_timeout after the state
    end = session.check_timeout(ms(700) + 1)
    assert end.code == EXIT_FAILURE and end.level == ERROR
    applied = [0.0, 0.0, 0.0] if policy == "zero_effort" else efforts(0).tolist()
    assert end.message == (
        "command timeout: no command for step 2 (t = 0.002 s) within command_timeout = 0.5 s, "
        f"0.6000 s since the last valid one; {policy} applied {applied}, run stopped"
    )
    np.testing.assert_array_equal(session.held, applied)
    c = session.counters
    assert c.timeouts == 1 and c.last_timeout_latency == pytest.approx(0.6 + 1e-9, abs=1e-12)
    assert session.check_timeout(ms(2000)) is None and session.ended is end
    assert session.command(2 * DT_NS, efforts(2), ms(2001)) is None  # the run is over
    assert session.status().values()["last_timeout_latency"] == repr(c.last_timeout_latency)


def test_lockstep_check_period_is_a_tenth_of_the_timeout_at_most_0_1_s():
    assert started_lockstep(timeout=5.0).check_period == 0.1
    assert started_lockstep(timeout=0.2).check_period == pytest.approx(0.02)


def test_a_complete_run_with_incidents_ends_with_a_warning():
    session = started_lockstep(steps=1)
    session.command(DT_NS, efforts(0), ms(1))  # stale
    session.command(0, efforts(0), ms(2))
    assert session.command(DT_NS, efforts(1), ms(3)) == End(EXIT_OK, WARN, "run complete")


# ---------------------------------------------------------------------------
# Realtime
# ---------------------------------------------------------------------------


def started_realtime(**kw) -> RealtimeSession:
    session = make_session(settings("realtime", **kw))
    session.start(ms(0))
    session.schedule(ms(0))
    return session


def take_step(session: RealtimeSession, now_ns: int) -> tuple[list[Report], State]:
    """The node's step at its deadline: reports, then the next state, sent at ``now_ns``."""
    reports = session.close_step(now_ns)
    state = session.advance()
    session.state_sent(now_ns)
    return reports, state


def test_realtime_schedule_deadlines_and_overruns():
    session = started_realtime(steps=3)
    assert session.deadline_ns() == ms(1)
    assert not session.overran(ms(1) - 1)
    take_step(session, ms(1))
    assert session.deadline_ns() == ms(2)
    assert session.overran(ms(2)) and session.overran(ms(2.5))
    assert session.counters.overruns == 2


def test_realtime_integrates_ahead_the_answer_to_the_newest_state():
    session = started_realtime(steps=3, timeout=0.02)
    s0 = session.state()
    assert session.command(0, efforts(0), ms(0.3)) is None
    _, s1 = take_step(session, ms(1))
    assert_step(s0, s1, efforts(0))
    session.command(DT_NS, efforts(1), ms(1.4))
    session.command(0, efforts(9), ms(1.5))  # answered already: stale, not held
    _, s2 = take_step(session, ms(2))
    assert_step(s1, s2, efforts(1))
    assert session.counters.stale == 1 and session.counters.late == 0


def test_realtime_late_command_is_counted_and_held_at_the_next_deadline():
    session = started_realtime(steps=3)
    _, s1 = take_step(session, ms(1))  # no command for state 0 in time: zero-order hold of zeros
    np.testing.assert_array_equal(s1.efforts, np.zeros(3))
    session.command(0, efforts(0), ms(1.2))  # the answer to state 0, after step 1 was taken
    assert session.counters.late == 1
    _, s2 = take_step(session, ms(2))
    assert_step(s1, s2, efforts(0))  # held from the next deadline on
    session.command(2 * DT_NS, efforts(2), ms(2.3))
    session.command(DT_NS, efforts(1), ms(2.4))  # late, and older than the held one: not held
    assert session.counters.late == 2
    _, s3 = take_step(session, ms(3))
    assert_step(s2, s3, efforts(2))
    session.command(3 * DT_NS, efforts(3), ms(3.2))
    end = session.finish(ms(3.2))
    assert end == End(EXIT_OK, WARN, "run complete")
    assert session.counters.missing == 0


def test_realtime_holds_the_newest_command_whatever_the_order_of_arrival():
    session = started_realtime(steps=4)
    for k in range(1, 4):
        _, state = take_step(session, ms(k))
    session.command(2 * DT_NS, efforts(2), ms(3.1))  # late
    session.command(DT_NS, efforts(1), ms(3.2))  # late, and answers an older state: not held
    _, after = take_step(session, ms(4))
    assert_step(state, after, efforts(2))
    assert session.counters.late == 2


def test_realtime_does_not_use_the_step_integrated_ahead_once_the_watchdog_has_tripped():
    session = started_realtime(steps=3, timeout=0.001)
    s0 = session.state()
    session.command(0, efforts(0), ms(0.3))  # integrated ahead with these efforts
    reports, s1 = take_step(session, ms(1.5))  # an overrun deadline: 1.2 ms of silence
    assert [r.level for r in reports] == [ERROR]
    assert_step(s0, s1, np.zeros(3))  # zero_effort, not the step integrated ahead


def test_realtime_counts_missing_commands_at_the_end():
    session = started_realtime(steps=4)
    session.command(0, efforts(0), ms(0.5))
    for k in range(1, 5):
        take_step(session, ms(k))
    session.command(2 * DT_NS, None, ms(4.5))  # rejected, but it answered step 2: not missing
    session.command(5 * DT_NS, efforts(5), ms(4.6))  # no such state yet: stale
    assert not session.last_answered
    session.finish(ms(25))
    c = session.counters
    assert (c.missing, c.late, c.stale) == (3, 1, 1)  # states 1, 3 and 4 never answered
    assert session.status().values()["missing_commands"] == "3"


def test_realtime_reports_late_commands_at_most_every_diagnostics_every_steps():
    steps = 2 * DIAGNOSTICS_EVERY + 10
    session = started_realtime(steps=steps, timeout=10.0)
    reports = []
    for k in range(1, steps + 1):
        step_reports, _ = take_step(session, ms(k))
        reports += [(k, r) for r in step_reports]
        session.command((k - 1) * DT_NS, efforts(0), ms(k) + 1)  # every answer just too late
    assert [k for k, _ in reports] == [2, 2 + DIAGNOSTICS_EVERY, 2 + 2 * DIAGNOSTICS_EVERY]
    assert all(r.level == WARN and r.log == 0 for _, r in reports)
    assert reports[0][1].message == "1 late command(s)"
    assert reports[1][1].message == f"{DIAGNOSTICS_EVERY + 1} late command(s)"


@pytest.mark.parametrize("policy", ["zero_effort", "hold_last"])
def test_realtime_timeout_applies_the_policy_until_commands_resume(policy):
    session = started_realtime(steps=60, timeout=0.020, policy=policy)
    for k in range(0, 10):  # answered until state 9 (at 9.3 ms); then the controller is silent
        session.command(k * DT_NS, efforts(k), ms(k + 0.3))
        reports, state = take_step(session, ms(k + 1))
        assert reports == [] and session.running_status() == (OK, "running")
    for k in range(11, 30):
        reports, state = take_step(session, ms(k))
        assert reports == []  # silent since 9.3 ms: at 29 ms for 19.7 ms, within command_timeout
    reports, state = take_step(session, ms(30))  # 20.7 ms: expired
    assert session.step == 30 and reports[0].level == ERROR and reports[0].log == logging.ERROR
    assert reports[0].message.endswith("until commands resume")
    assert "no command for step 29 (t = 0.029 s) within command_timeout = 0.02 s, 0.0207 s" in (
        reports[0].message
    )
    assert session.running_status() == (ERROR, reports[0].message)
    expected = np.zeros(3) if policy == "zero_effort" else efforts(9)
    np.testing.assert_array_equal(state.efforts, expected)  # the step taken at the detection
    _, state = take_step(session, ms(31))
    np.testing.assert_array_equal(state.efforts, expected)
    # A new controller answers the newest state: the outage ends, its command is held.
    report = session.command(31 * DT_NS, efforts(31), ms(31.4))
    assert report == Report(
        WARN,
        "commands resumed after 0.022 s: the command for step 31 (t = 0.031 s) is held",
        logging.INFO,
    )
    assert session.running_status() == (OK, "running")
    before = session.state()
    _, state = take_step(session, ms(32))
    assert_step(before, state, efforts(31))
    c = session.counters
    assert c.timeouts == 1 and c.last_timeout_latency == pytest.approx(0.0207)
    assert session.flush_timeout == FLUSH_AFTER_TIMEOUT


def test_realtime_rejected_command_answers_its_step_but_does_not_feed_the_watchdog():
    session = started_realtime(steps=40, timeout=0.020)
    for k in range(1, 22):
        session.command((k - 1) * DT_NS, None, ms(k - 0.5))
        reports, _ = take_step(session, ms(k))
    assert [r.level for r in reports] == [ERROR]  # 21 ms without a valid command
    session.finish(ms(21))
    assert session.counters.missing == 41 - 21 and session.counters.late == 0


def test_realtime_loop_statistics_from_the_fake_clock():
    session = started_realtime(steps=4, timeout=1.0)
    assert session.loop_statistics() == {}  # nothing but state 0 yet
    sent = [ms(0), ms(1.1), ms(2.0), ms(3.3), ms(4.0)]  # periods 1.1, 0.9, 1.3, 0.7 ms
    for k in range(1, 5):
        session.command((k - 1) * DT_NS, efforts(k), sent[k - 1] + 250_000)  # 250 us each
        session.close_step(sent[k])
        session.advance()
        session.state_sent(sent[k])
    figures = session.loop_statistics()
    assert figures["latency_p50"] == pytest.approx(250.0) and figures["latency_p99"] == 250.0
    assert figures["jitter_p99"] == pytest.approx(np.percentile([100, 100, 300, 300], 99))
    assert set(session.figures()) >= {"latency_p50", "latency_p99", "jitter_p99", "overruns"}


def test_loop_statistics_without_answers_give_only_the_jitter():
    stats = LoopStatistics(2, DT_NS)
    stats.state_sent(0, 0)
    stats.state_sent(1, ms(1))
    assert stats.figures(0) == {} and stats.figures(1) == {"jitter_p99": 0.0}


# ---------------------------------------------------------------------------
# Start-up and end
# ---------------------------------------------------------------------------


def test_startup_gate_waits_for_settled_endpoints():
    gate = StartupGate(2, 30.0, ms(0))
    assert gate.check(1, 1, ms(10)) is Startup.WAIT  # one reader of two
    assert gate.check(2, 1, ms(20)) is Startup.WAIT  # matched from here
    assert gate.check(2, 0, ms(30)) is Startup.WAIT  # the controller went: start again
    assert gate.check(2, 1, ms(40)) is Startup.WAIT
    assert gate.check(2, 1, ms(40 + SETTLE_TIME * 1e3) - 1) is Startup.WAIT
    assert gate.check(2, 1, ms(40 + SETTLE_TIME * 1e3)) is Startup.START


def test_startup_gate_times_out_just_after_startup_timeout():
    gate = StartupGate(1, 0.5, ms(100))
    assert gate.check(0, 1, ms(600)) is Startup.WAIT
    assert gate.check(0, 1, ms(600) + 1) is Startup.TIMEOUT
    assert gate.reason(0, 1) == (
        "start-up timeout: after startup_timeout = 0.5 s /joint_states has 0 of 1 required "
        "subscriber(s) and /effort_commands has 1 publisher(s)"
    )
    session = make_session(settings())
    end = session.fail_startup(gate.reason(0, 1), ms(601))
    assert (end.code, end.level) == (EXIT_FAILURE, ERROR) and session.counters.timeouts == 1
    assert session.figures()["published"] == 0 and session.wall_time == 0.0


def test_flush_is_bounded_shorter_after_a_timeout():
    session = started_lockstep()
    assert session.flush_timeout == FLUSH_TIMEOUT
    session.check_timeout(ms(10_000))
    assert session.flush_timeout == FLUSH_AFTER_TIMEOUT < FLUSH_TIMEOUT


def test_summary_and_figures_of_an_ended_run():
    session = started_lockstep(steps=2)
    for k in range(3):
        session.command(k * DT_NS, efforts(k), ms(100 * (k + 1)))
    assert session.summary() == (
        "finished (run complete): 2 steps, 0.300 s wall (150.000 ms/step), sim/wall 0.007; "
        "rejected 0, stale 0, late 0 (0.0%), missing 0, timeouts 0, overruns 0"
    )
    figures = session.figures()
    assert figures["wall"] == pytest.approx(0.3) and math.isnan(figures["last_timeout_latency"])
    assert {k: figures[k] for k in ("steps", "published", "rejected", "timeouts")} == {
        "steps": 2,
        "published": 3,
        "rejected": 0,
        "timeouts": 0,
    }
