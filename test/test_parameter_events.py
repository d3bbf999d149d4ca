"""/parameter_events in the bag, and reports that follow the settings in force at each step.

In process, on a private domain: the controller node answers scripted
/joint_states (the states of scenario 5's offline zoh run, fed one at a time
as a lockstep plant would), the recorder records its answers and the
parameter events, and the test changes ``saturate`` and ``effort_limits``
through the SetParameters service between two steps.  The bag then holds
each change with the first step it applies to, and ``rpr-report`` lists the
changes, draws the limits in force and counts the saturated steps against
them (reference: the offline efforts, which are the demanded ones, compared
with the limits the test set).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rclpy
from conftest import worker_domains
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from support import DT_NS, joint_state_message

from rpr_analysis import report
from rpr_analysis.bagio import ParameterChange, RecordedRun, read_bag, read_messages_with_mcap
from rpr_analysis.offline import TimeSeries, simulate
from rpr_analysis.record import RecorderNode
from rpr_analysis.run import allocate_domain
from rpr_analysis.scenarios import load_manipulator, load_scenario, node_parameters
from rpr_control.controller_node import ControllerNode
from rpr_interfaces.cdr import parse_effort_command, step_time_ns
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_PARAMETER_EVENTS,
    TOPIC_TRACKING_ERROR,
)

WAIT_S = 30.0
STEPS = 560
TIGHT = [20.0, 40.0, 60.0]
LOOSE = [60.0, 120.0, 180.0]
CHANGES = {  # step from which it applies -> the update sent just before it
    300: {"saturate": True, "effort_limits": TIGHT},
    420: {"effort_limits": LOOSE},
    500: {"saturate": False},
}
START_LIMITS = [250.0, 300.0, 300.0]


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool]) -> None:
    deadline = time.monotonic() + WAIT_S
    while not done():
        assert time.monotonic() < deadline, "timed out"
        executor.spin_once(timeout_sec=0.02)


def record_tuned_run(context: rclpy.Context, bag: Path) -> None:
    """Scenario 5's states through controller and recorder; CHANGES sent between steps."""
    scenario, plant = load_scenario("5"), load_manipulator()
    ts = simulate(scenario, plant, "zoh")
    values = node_parameters(scenario, plant)["controller"]
    assert values["saturate"] is False and values["effort_limits"] == START_LIMITS
    controller = ControllerNode(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]
    )
    topics = [
        TOPIC_JOINT_STATES,
        TOPIC_EFFORT_COMMANDS,
        TOPIC_TRACKING_ERROR,
        TOPIC_DIAGNOSTICS,
        TOPIC_PARAMETER_EVENTS,
    ]
    custom = ["scenario=5", "mode=lockstep", "saturate=false", "effort_limits=250.0,300.0,300.0"]
    recorder = RecorderNode(
        context=context,
        parameter_overrides=[
            Parameter("bag", value=str(bag)),
            Parameter("topics", value=topics),
            Parameter("custom_data", value=custom),
        ],
    )
    node = rclpy.create_node("scripted_plant", context=context)
    commands: dict[int, np.ndarray] = {}

    def on_command(msg: JointState) -> None:
        ns, efforts = parse_effort_command(msg)
        commands[ns] = efforts

    pub = node.create_publisher(JointState, TOPIC_JOINT_STATES, STEP_QOS)
    node.create_subscription(JointState, TOPIC_EFFORT_COMMANDS, on_command, STEP_QOS)
    client = AsyncParameterClient(node, "controller")
    executor = SingleThreadedExecutor(context=context)
    for n in (controller, recorder, node):
        executor.add_node(n)
    try:
        spin_until(executor, lambda: pub.get_subscription_count() >= 2 and not recorder.unmatched)
        assert client.wait_for_services(timeout_sec=WAIT_S)
        for k in range(STEPS):
            if k in CHANGES:
                # The recorder has written every command so far: the change lands exactly.
                spin_until(executor, lambda: recorder.counts[TOPIC_EFFORT_COMMANDS] == k)
                count = recorder.counts[TOPIC_PARAMETER_EVENTS]
                update = [Parameter(n, value=v) for n, v in CHANGES[k].items()]
                future = client.set_parameters(update)
                executor.spin_until_future_complete(future, timeout_sec=WAIT_S)
                assert all(r.successful for r in future.result().results), k
                spin_until(executor, lambda: recorder.counts[TOPIC_PARAMETER_EVENTS] > count)
            ns = step_time_ns(k, DT_NS)
            pub.publish(joint_state_message(ns, ts.q[k], ts.qd[k], np.zeros(5)))
            spin_until(executor, lambda: ns in commands)
        spin_until(executor, lambda: recorder.counts[TOPIC_DIAGNOSTICS] >= STEPS)
    finally:
        recorder.close()
        executor.shutdown()
        for n in (node, recorder, controller):
            n.destroy_node()


@pytest.fixture(scope="module")
def tuned_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bag of one tuned run, on a private domain (as conftest's ros_context, once)."""
    bag = tmp_path_factory.mktemp("tuned") / "bag"
    with allocate_domain(candidates=worker_domains()) as lease, pytest.MonkeyPatch.context() as env:
        env.setenv("ROS_DOMAIN_ID", str(lease.domain))
        env.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=lease.domain)
        try:
            record_tuned_run(context, bag)
        finally:
            context.try_shutdown()
    return bag


def limits_in_force(k: int) -> list[float] | None:
    """What the test set: the limits in force at step k (None: saturation off)."""
    if 300 <= k < 420:
        return TIGHT
    if 420 <= k < 500:
        return LOOSE
    return None


@pytest.mark.timeout(180)
def test_the_bag_holds_each_change_from_the_step_it_applies_to(tuned_bag: Path) -> None:
    run = read_bag(tuned_bag)
    assert len(run.series.t) == STEPS
    ours = [c for c in run.parameter_changes if c.node == "/controller"]
    # Logged 1 ns after the last command before the change: it applies from the next step.
    assert ours == [
        ParameterChange("/controller", step_time_ns(k - 1, DT_NS) + 1, update)
        for k, update in CHANGES.items()
    ]
    assert [run.first_row(c) for c in ours] == list(CHANGES)
    # An independent reader decodes the events too.
    assert read_messages_with_mcap(tuned_bag)[TOPIC_PARAMETER_EVENTS] >= len(CHANGES)
    saturate = run.in_force("/controller", "saturate", False)
    assert saturate == [limits_in_force(k) is not None for k in range(STEPS)]


@pytest.mark.timeout(180)
def test_report_and_plots_follow_the_settings_in_force(tuned_bag: Path, tmp_path: Path) -> None:
    run = read_bag(tuned_bag)
    limits = report.effort_limits(run)
    expected = np.array([limits_in_force(k) or [math.nan] * 3 for k in range(STEPS)])
    np.testing.assert_array_equal(limits, expected)

    # The saturated steps are counted against the limits in force: the offline efforts
    # (unsaturated, so the demanded ones) beyond the limits the test set.
    ts = simulate(load_scenario("5"), load_manipulator(), "zoh")
    beyond = [
        k
        for k in range(STEPS)
        if limits_in_force(k) and (np.abs(ts.efforts[k]) > limits_in_force(k)).any()
    ]
    assert 0 < len(beyond) < STEPS - 300  # the loose limits leave some steps free
    limited = np.flatnonzero(run.series.limited.any(axis=1))
    assert limited.tolist() == beyond
    rows = run.series.limited  # a limited effort equals the limit in force then
    np.testing.assert_array_equal(np.abs(run.series.efforts)[rows], expected[rows])

    out = tmp_path / "report.json"
    assert report.main([str(tuned_bag), "--json", str(out), "--plots", str(tmp_path)]) == 0
    (result,) = json.loads(out.read_text())["scenarios"]
    assert result["saturated_steps"] == len(beyond)
    changes = [c for c in result["parameter_changes"] if c["node"] == "/controller"]
    assert [(c["step"], c["t"], c["values"]) for c in changes] == [
        (k, run.series.t[k], update) for k, update in CHANGES.items()
    ]
    assert (tmp_path / "bag.png").is_file()


def test_limits_without_changes_are_those_of_the_start() -> None:
    # A bag of the first pass (no /parameter_events): the custom_data's limits throughout.
    rows = {n: np.zeros((4, 3)) for n in ("efforts", "demanded", "error")}
    series = TimeSeries(
        t=np.arange(4) * 1e-3,
        q=np.zeros((4, 5)),
        qd=np.zeros((4, 5)),
        limited=np.zeros((4, 3), dtype=bool),
        mode=np.zeros(4, dtype=np.int8),
        distance=np.zeros(4),
        **rows,
    )
    custom = {"saturate": "true", "effort_limits": "1.0,2.0,3.0"}
    run = RecordedRun(series, {}, custom, {}, True)
    np.testing.assert_array_equal(report.effort_limits(run), np.tile([1.0, 2.0, 3.0], (4, 1)))
    run = RecordedRun(series, {}, {**custom, "saturate": "false"}, {}, True)
    assert report.effort_limits(run) is None
    # A change at a stamp between steps applies from the next step.
    change = ParameterChange("/controller", 1_500_000, {"effort_limits": [4.0, 5.0, 6.0]})
    run = RecordedRun(series, {}, custom, {}, True, parameter_changes=(change,))
    np.testing.assert_array_equal(report.effort_limits(run)[:, 0], [1.0, 1.0, 4.0, 4.0])
    other = ParameterChange("/plant", 0, {"saturate": False})
    run = RecordedRun(series, {}, custom, {}, True, parameter_changes=(other,))
    assert np.isfinite(report.effort_limits(run)).all()
