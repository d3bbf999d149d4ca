"""The controller node against the offline engine, its parameters and its guard rails.

In-process tests drive a :class:`ControllerNode` on a private context with
scripted /joint_states (the states of an offline zoh run) and compare what it
publishes with the offline efforts; parameters are changed through the
parameter services as ``ros2 param set`` would.  Subprocess tests run the
``rpr-controller`` console script.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from support import DT_NS, joint_state_message, stamp_to_ns
from visualization_msgs.msg import MarkerArray

from rpr_analysis.offline import TimeSeries, simulate
from rpr_analysis.scenarios import Scenario, load_manipulator, load_scenario, node_parameters
from rpr_control.configuration import controller_from_parameters
from rpr_control.controller_node import ControllerNode
from rpr_control.controller_parameters import PARAMETER_SPECS, TUNABLE_NAMES
from rpr_control.guard import GuardedController
from rpr_control.law import BLENDED, MODIFIED, REGULAR, ControllerSettings, switching_law
from rpr_interfaces.cdr import joint_state_cdr, parse_effort_command, seconds_from_ns, step_time_ns
from rpr_interfaces.contract import (
    ERROR,
    EVENT_FINISHED,
    EVENT_STARTED,
    EXIT_OK,
    MODE_NAMES,
    OK,
    WARN,
    ControllerStatus,
    parse_event,
)
from rpr_interfaces.node_kit import ParameterError
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
)
from rpr_plant.markers import marker_interval
from rpr_plant.model import ManipulatorParams, platform_pose

WAIT_S = 15.0
CONTROLLER_EXE = Path(sys.executable).with_name("rpr-controller")


@cache
def offline(sid: str) -> tuple[Scenario, ManipulatorParams, TimeSeries]:
    """Scenario, plant parameters and the offline zoh run of a scenario."""
    scenario = load_scenario(sid)
    plant = load_manipulator()
    return scenario, plant, simulate(scenario, plant, "zoh")


def scenario_parameters(scenario: Scenario, plant: ManipulatorParams) -> dict[str, Any]:
    """The controller node's parameters for a scenario: what rpr-run passes."""
    return node_parameters(scenario, plant)["controller"]


def as_overrides(values: dict[str, Any]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


def as_cli(values: dict[str, Any]) -> list[str]:
    """-p NAME:=VALUE arguments (YAML spelling) for the console script."""

    def spell(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ",".join(repr(float(x)) for x in v) + "]"
        return repr(v) if isinstance(v, float) else str(v)

    out = []
    for k, v in values.items():
        out += ["-p", f"{k}:={spell(v)}"]
    return out


class Harness:
    """A test node beside the controller: publishes states, collects what the controller says."""

    def __init__(self, context: rclpy.Context, controller: ControllerNode | None) -> None:
        self.controller = controller
        self.node = rclpy.create_node("harness", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        if controller is not None:
            self.executor.add_node(controller)
        self.commands: dict[int, np.ndarray] = {}
        self.errors: dict[int, np.ndarray] = {}
        self.answered: dict[int, Any] = {}
        self.rejected: list[Any] = []
        self.pub = self.node.create_publisher(JointState, TOPIC_JOINT_STATES, STEP_QOS)
        self.subs = [
            self.node.create_subscription(
                JointState, TOPIC_EFFORT_COMMANDS, self._on_command, STEP_QOS
            ),
            self.node.create_subscription(
                Vector3Stamped, TOPIC_TRACKING_ERROR, self._on_error, STEP_QOS
            ),
            self.node.create_subscription(
                DiagnosticArray, TOPIC_DIAGNOSTICS, self._on_diag, STEP_QOS
            ),
        ]
        self.client = AsyncParameterClient(self.node, "controller")
        self.spin_until(
            lambda: (
                self.pub.get_subscription_count() > 0
                and all(s.get_publisher_count() > 0 for s in self.subs)
            )
        )

    def _on_command(self, msg: JointState) -> None:
        ns, efforts = parse_effort_command(msg)
        self.commands[ns] = efforts

    def _on_error(self, msg: Vector3Stamped) -> None:
        v = msg.vector
        self.errors[stamp_to_ns(msg.header.stamp)] = np.array([v.x, v.y, v.z])

    def _on_diag(self, msg: DiagnosticArray) -> None:
        status = msg.status[0]
        if status.name == "controller/input":
            self.rejected.append(status)
        elif status.name == "controller":
            ns = stamp_to_ns(msg.header.stamp)
            assert ns not in self.answered, "two controller statuses for one state"
            self.answered[ns] = status

    def spin_until(self, done: Callable[[], bool], timeout: float = WAIT_S) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            assert time.monotonic() < deadline, "timed out waiting for the controller"
            self.executor.spin_once(timeout_sec=0.02)

    def step(self, ns: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, Any]:
        """Publish one state, wait for its command, tracking error and diagnostic."""
        self.pub.publish(joint_state_message(ns, q, qd, np.zeros(5)))
        self.spin_until(lambda: ns in self.commands and ns in self.answered and ns in self.errors)
        return self.commands[ns], self.answered[ns]

    def reject(self, msg: JointState) -> Any:
        """Publish a state the controller must refuse; return the rejection diagnostic."""
        count = len(self.rejected)
        self.pub.publish(msg)
        self.spin_until(lambda: len(self.rejected) > count)
        return self.rejected[-1]

    def call(self, future: Any) -> Any:
        self.executor.spin_until_future_complete(future, timeout_sec=WAIT_S)
        assert future.done(), "parameter service did not answer"
        return future.result()

    def set(self, parameters: list[Parameter], atomic: bool = False) -> list[Any]:
        """Set parameters through the services; the SetParametersResult(s)."""
        assert self.client.wait_for_services(timeout_sec=WAIT_S)
        if atomic:
            return [self.call(self.client.set_parameters_atomically(parameters)).result]
        return list(self.call(self.client.set_parameters(parameters)).results)

    def get(self, names: list[str]) -> list[Any]:
        assert self.client.wait_for_services(timeout_sec=WAIT_S)
        return [
            parameter_value_to_python(v)
            for v in self.call(self.client.get_parameters(names)).values
        ]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def harness(ros_context: rclpy.Context):
    """A controller with scenario 5's parameters, and the harness beside it."""
    scenario, plant, _ = offline("5")
    controller = ControllerNode(
        context=ros_context, parameter_overrides=as_overrides(scenario_parameters(scenario, plant))
    )
    h = Harness(ros_context, controller)
    try:
        yield h
    finally:
        h.close()
        controller.destroy_node()


def expected_output(settings: ControllerSettings, sid: str, k: int):
    """What the law gives at offline state k with other settings (PD: no memory)."""
    scenario, plant, ts = offline(sid)
    model = scenario.controller_model(plant)
    return switching_law(
        settings,
        model,
        scenario.motion(model),
        seconds_from_ns(step_time_ns(k, DT_NS)),
        ts.q[k],
        ts.qd[k],
        np.zeros(3),
    )


def check_answer(h: Harness, ts: TimeSeries, k: int) -> None:
    """The controller's answer to offline state k equals the offline run's."""
    ns = step_time_ns(k, DT_NS)
    efforts, status = h.step(ns, ts.q[k], ts.qd[k])
    np.testing.assert_allclose(efforts, ts.efforts[k], rtol=0.0, atol=1e-9, err_msg=f"k={k}")
    np.testing.assert_allclose(h.errors[ns], ts.error[k], rtol=0.0, atol=1e-12, err_msg=f"k={k}")
    values = {kv.key: kv.value for kv in status.values}
    assert set(values) == {
        "mode",
        "singularity_distance",
        "saturated",
        "demanded",
        "nonfinite_count",
    }
    assert values["mode"] == str(int(ts.mode[k])), k
    assert status.message == MODE_NAMES[int(ts.mode[k])]
    assert float(values["singularity_distance"]) == ts.distance[k]
    demanded = np.array([float(v) for v in values["demanded"].split(",")])
    np.testing.assert_allclose(demanded, ts.demanded[k], rtol=0.0, atol=1e-9)
    names = [n for n, lim in zip(("T1", "F1", "F2"), ts.limited[k]) if lim]
    assert values["saturated"] == ",".join(names)
    assert status.level == (WARN if names else OK)
    assert values["nonfinite_count"] == "0"


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "sid, last", [("5", 640), ("9", 60), ("inconsistent-saturated", 630), ("5-blend", 640)]
)
def test_efforts_equal_offline_zoh(ros_context: rclpy.Context, sid: str, last: int) -> None:
    # A contiguous block from k = 0 (the PID integral has memory); scenario 5
    # goes through the modified-law interval (k = 615..624), the saturated one
    # runs into the limits near the singularity with the regular law.
    scenario, plant, ts = offline(sid)
    controller = ControllerNode(
        context=ros_context, parameter_overrides=as_overrides(scenario_parameters(scenario, plant))
    )
    h = Harness(ros_context, controller)
    try:
        for k in range(last + 1):
            check_answer(h, ts, k)
        assert sorted(h.commands) == [step_time_ns(k, DT_NS) for k in range(last + 1)]
    finally:
        h.close()
        controller.destroy_node()
    if sid in ("5", "5-blend"):
        assert (ts.mode[: last + 1] == MODIFIED).any()
    assert (ts.mode[: last + 1] == BLENDED).any() == (sid == "5-blend")
    if sid == "inconsistent-saturated":
        assert ts.limited[: last + 1].any()


@pytest.mark.timeout(60)
def test_runtime_tuning_takes_effect_at_next_state(harness: Harness) -> None:
    _, _, ts = offline("5")
    base = harness.controller.settings
    for k in range(3):
        check_answer(harness, ts, k)

    assert all(r.successful for r in harness.set([Parameter("omega0", value=40.0)]))
    faster = base.with_changes(omega0=40.0)
    for k in (3, 4):
        efforts, _ = harness.step(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k])
        np.testing.assert_allclose(
            efforts, expected_output(faster, "5", k).efforts, rtol=0.0, atol=1e-12
        )
        assert np.abs(efforts - ts.efforts[k]).max() > 1e-3

    # Explicit gains equal to the binomial ones of omega0 = 30 give the offline efforts again.
    assert all(
        r.successful
        for r in harness.set(
            [Parameter("c1", value=60.0), Parameter("c2", value=900.0)], atomic=True
        )
    )
    check_answer(harness, ts, 5)
    assert all(
        r.successful
        for r in harness.set([Parameter("c1", value=0.0), Parameter("c2", value=0.0)], atomic=True)
    )

    # eps widened to 2 deg: a state 1.9 deg from the singularity gets the modified law.
    k = 599
    assert ts.mode[k] == REGULAR and 1.5 < math.degrees(ts.distance[k]) < 2.0
    assert all(
        r.successful for r in harness.set([Parameter("singularity_eps", value=math.radians(2.0))])
    )
    efforts, status = harness.step(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k])
    wide = faster.with_changes(singularity_eps=math.radians(2.0))
    expected = expected_output(wide, "5", k)
    assert expected.mode == MODIFIED and status.message == "modified"
    np.testing.assert_allclose(efforts, expected.efforts, rtol=0.0, atol=1e-12)

    # A band of 1 deg above eps = 2 deg: a state 2.5 deg past the crossing gets the blended law.
    k = 645
    assert 2.4 < math.degrees(ts.distance[k]) < 2.6
    assert all(
        r.successful for r in harness.set([Parameter("blend_width", value=math.radians(1.0))])
    )
    efforts, status = harness.step(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k])
    wide = wide.with_changes(blend_width=math.radians(1.0))
    expected = expected_output(wide, "5", k)
    assert expected.mode == BLENDED and status.message == "blended"
    np.testing.assert_allclose(efforts, expected.efforts, rtol=0.0, atol=1e-12)
    modified_alone = expected_output(
        wide.with_changes(blend_width=0.0, singularity_eps=0.1), "5", k
    )
    assert np.abs(efforts - modified_alone.efforts).max() > 1e-3  # the band is not the switch

    # Saturation switched on with tiny limits, both in one update.
    assert all(
        r.successful
        for r in harness.set(
            [Parameter("saturate", value=True), Parameter("effort_limits", value=[1.0, 2.0, 3.0])],
            atomic=True,
        )
    )
    efforts, status = harness.step(step_time_ns(k + 1, DT_NS), ts.q[k + 1], ts.qd[k + 1])
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == WARN and values["saturated"] == "T1,F1,F2"
    np.testing.assert_array_equal(np.abs(efforts), [1.0, 2.0, 3.0])
    assert harness.controller.settings == wide.with_changes(
        saturate=True, effort_limits=(1.0, 2.0, 3.0)
    )


INVALID_UPDATES = [
    ("eps zero", [Parameter("singularity_eps", value=0.0)]),
    ("eps negative", [Parameter("singularity_eps", value=-0.1)]),
    ("eps pi/2", [Parameter("singularity_eps", value=math.pi / 2)]),
    ("eps too large", [Parameter("singularity_eps", value=2.0)]),
    ("negative blend width", [Parameter("blend_width", value=-0.01)]),
    ("blend width NaN", [Parameter("blend_width", value=float("nan"))]),
    ("blend band beyond pi/2", [Parameter("blend_width", value=math.pi / 2 - 0.001)]),
    ("blend width integer", [Parameter("blend_width", value=1)]),
    ("negative omega0", [Parameter("omega0", value=-5.0)]),
    ("omega0 string", [Parameter("omega0", value="fast")]),
    ("omega0 integer", [Parameter("omega0", value=40)]),
    ("NaN gain", [Parameter("c1", value=float("nan"))]),
    ("negative c2", [Parameter("c2", value=-1.0)]),
    ("limits of length 2", [Parameter("effort_limits", value=[250.0, 300.0])]),
    ("negative limit", [Parameter("effort_limits", value=[250.0, -300.0, 300.0])]),
    ("integer limits", [Parameter("effort_limits", value=[250, 300, 300])]),
    ("NaN limit", [Parameter("effort_limits", value=[250.0, float("nan"), 300.0])]),
    ("unknown controller_type", [Parameter("controller_type", value="PDD")]),
    ("switching as string", [Parameter("switching", value="yes")]),
    ("read-only trajectory", [Parameter("trajectory", value="cubic")]),
    ("read-only mass scale", [Parameter("model.mass_scale", value=1.0)]),
    ("read-only manipulator", [Parameter("manipulator.m1", value=3.0)]),
    ("read-only dt", [Parameter("dt", value=0.002)]),
]


@pytest.mark.timeout(60)
def test_distance_and_markers_follow_the_states(harness: Harness) -> None:
    """The distance with the thresholds in force for every state; markers at 50 Hz; the path.

    The path's start and the desired pose against the offline run's x_d =
    x + e, to 1e-9 m (the same law; rebuilding x_d from e costs round-off only).
    """
    scenario, plant, ts = offline("5")
    distances: dict[int, tuple[float, float, float]] = {}
    markers: list[tuple[int, Any]] = []
    node = harness.node
    node.create_subscription(
        Vector3Stamped,
        TOPIC_SINGULARITY_DISTANCE,
        lambda m: distances.__setitem__(
            stamp_to_ns(m.header.stamp), (m.vector.x, m.vector.y, m.vector.z)
        ),
        STEP_QOS,
    )
    node.create_subscription(  # transient local: the path published before it matched
        MarkerArray,
        TOPIC_CONTROLLER_MARKERS,
        lambda m: markers.append((stamp_to_ns(m.markers[0].header.stamp), m)),
        STEP_QOS,
    )
    harness.spin_until(lambda: len(markers) == 1)
    (path,) = markers[0][1].markers
    assert markers[0][0] == 0 and path.ns == "desired_path" and len(path.points) == 201
    start = [path.points[0].x, path.points[0].y]
    np.testing.assert_allclose(
        start, platform_pose(plant, ts.q[0])[:2] + ts.error[0, :2], atol=1e-9
    )
    every = marker_interval(50.0, 1e-3)
    eps = harness.controller.settings.singularity_eps
    for k in (0, 1, every - 1, every, every + 1):
        _, status = harness.step(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k])
        harness.spin_until(lambda: step_time_ns(k, DT_NS) in distances)
        distance = float(
            ControllerStatus.from_values(
                {kv.key: kv.value for kv in status.values}
            ).singularity_distance
        )
        assert distances[step_time_ns(k, DT_NS)] == (distance, eps, eps)
    assert all(r.successful for r in harness.set([Parameter("blend_width", value=0.01)]))
    k = every + 2
    harness.step(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k])
    harness.spin_until(lambda: step_time_ns(k, DT_NS) in distances)
    assert distances[step_time_ns(k, DT_NS)][1:] == (eps, eps + 0.01)
    harness.spin_until(lambda: len(markers) == 3)
    assert [t for t, _ in markers] == [0, 0, step_time_ns(every, DT_NS)]
    x_d = platform_pose(plant, ts.q[every]) + ts.error[every]
    sphere = markers[2][1].markers[1]
    np.testing.assert_allclose([sphere.pose.position.x, sphere.pose.position.y], x_d[:2], atol=1e-9)


def test_invalid_settings_are_rejected_and_change_nothing(harness: Harness) -> None:
    _, _, ts = offline("5")
    before = harness.get(list(TUNABLE_NAMES))
    settings = harness.controller.settings
    for what, update in INVALID_UPDATES:
        (result,) = harness.set(update)
        assert not result.successful, what
        assert result.reason.strip(), what
    for what, update in [
        (
            "one bad value among good ones",
            [
                Parameter("omega0", value=40.0),
                Parameter("switching", value=False),
                Parameter("singularity_eps", value=2.0),
            ],
        ),
        (
            "bad limits with good gains",
            [
                Parameter("c1", value=60.0),
                Parameter("c2", value=900.0),
                Parameter("effort_limits", value=[1.0, 2.0]),
            ],
        ),
        ("bad gain combination", [Parameter("c1", value=60.0), Parameter("c2", value=0.0)]),
    ]:
        (result,) = harness.set(update, atomic=True)
        assert not result.successful and result.reason.strip(), what
    assert harness.get(list(TUNABLE_NAMES)) == before
    assert harness.controller.settings == settings
    check_answer(harness, ts, 0)


@pytest.mark.timeout(60)
def test_rejection_reasons_name_the_value(harness: Harness) -> None:
    (r,) = harness.set([Parameter("singularity_eps", value=0.0)])
    assert "singularity_eps=0.0" in r.reason and "pi" not in r.reason and "1.5708" in r.reason
    (r,) = harness.set([Parameter("blend_width", value=1.57)])
    assert "blend_width=1.57" in r.reason and "pi/2 - singularity_eps" in r.reason
    (r, _) = harness.set([Parameter("c1", value=60.0), Parameter("c2", value=0.0)])
    assert "c1=60.0" in r.reason and "c2=0.0" in r.reason
    (r,) = harness.set([Parameter("controller_type", value="PDD")])
    assert "'PDD'" in r.reason and "PID" in r.reason
    (r,) = harness.set([Parameter("omega0", value=40)])
    assert "DOUBLE" in r.reason and "INTEGER" in r.reason
    (r,) = harness.set([Parameter("trajectory", value="cubic")])
    assert "read-only" in r.reason


def state(ns: int, q: np.ndarray, qd: np.ndarray, **change: Any) -> JointState:
    msg = joint_state_message(ns, q, qd, np.zeros(5))
    for key, value in change.items():
        setattr(msg, key, value)
    return msg


@pytest.mark.timeout(60)
def test_malformed_and_stale_states_get_no_command(harness: Harness) -> None:
    _, _, ts = offline("5")
    q, qd = ts.q[1], ts.qd[1]
    ns = step_time_ns(1, DT_NS)
    bad_q = q.copy()
    bad_q[1] = 0.0
    neg_q = q.copy()
    neg_q[3] = -0.5
    nan_q = q.copy()
    nan_q[2] = math.nan
    inf_qd = qd.copy()
    inf_qd[4] = math.inf
    malformed = [
        ("names", state(ns, q, qd, name=["a", "b", "c", "d", "e"]), "names"),
        ("twice", state(ns, q, qd, name=["theta1", "theta1", "theta2", "zeta2", "theta3"]), "lack"),
        ("NaN", state(ns, nan_q, qd), "non-finite"),
        ("inf", state(ns, q, inf_qd), "non-finite"),
        ("short position", state(ns, q[:4], qd), "4 values"),
        ("no velocity", state(ns, q, qd, velocity=[]), "0 values"),
        ("zeta1 = 0", state(ns, bad_q, qd), "zeta1=0.0"),
        ("zeta2 < 0", state(ns, neg_q, qd), "zeta2=-0.5"),
        # The controller reads /joint_states as CDR bytes: bytes that are not a JointState.
        (
            "truncated bytes",
            joint_state_cdr(ns, q, qd, np.zeros(5))[:100],
            "unreadable JointState: truncated",
        ),
        ("big-endian bytes", b"\x00\x00\x00\x00" + bytes(60), "not little-endian CDR"),
    ]
    for what, msg, words in malformed:
        status = harness.reject(msg)
        assert status.level == ERROR, what
        assert words in status.message, (what, status.message)
    check_answer(harness, ts, 1)
    for stale_k in (1, 0):
        status = harness.reject(state(step_time_ns(stale_k, DT_NS), ts.q[stale_k], ts.qd[stale_k]))
        assert status.level == WARN and "not newer" in status.message
    check_answer(harness, ts, 2)
    assert sorted(harness.commands) == [step_time_ns(1, DT_NS), step_time_ns(2, DT_NS)]
    values = {kv.key: kv.value for kv in harness.rejected[-1].values}
    assert values == {"rejected_states": str(len(malformed) + 2)}


@pytest.mark.timeout(60)
def test_guard_rail_holds_last_finite_effort(harness: Harness) -> None:
    _, _, ts = offline("5")
    for k in range(3):
        check_answer(harness, ts, k)
    huge = np.full(5, 1e200)
    efforts, status = harness.step(step_time_ns(3, DT_NS), ts.q[3], huge)
    np.testing.assert_array_equal(efforts, ts.efforts[2])
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == ERROR and values["nonfinite_count"] == "1"
    # With saturation on, the held effort is clipped to the limits in force.
    assert all(
        r.successful
        for r in harness.set(
            [Parameter("saturate", value=True), Parameter("effort_limits", value=[1.0, 1.0, 1.0])],
            atomic=True,
        )
    )
    efforts, status = harness.step(step_time_ns(4, DT_NS), ts.q[4], huge)
    np.testing.assert_array_equal(efforts, np.clip(ts.efforts[2], -1.0, 1.0))
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == ERROR and values["nonfinite_count"] == "2"
    # The node keeps working.
    assert all(r.successful for r in harness.set([Parameter("saturate", value=False)]))
    efforts, status = harness.step(step_time_ns(5, DT_NS), ts.q[5], ts.qd[5])
    np.testing.assert_allclose(efforts, ts.efforts[5], rtol=0.0, atol=1e-9)
    assert status.level == OK


@pytest.mark.timeout(60)
def test_guard_rail_when_the_law_raises(harness: Harness, monkeypatch: pytest.MonkeyPatch) -> None:
    _, _, ts = offline("5")
    check_answer(harness, ts, 0)

    def singular(*_: Any) -> None:
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(harness.controller.controller.sampled, "step", singular)
    k = 620
    efforts, status = harness.step(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k])
    np.testing.assert_array_equal(efforts, ts.efforts[0])
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == ERROR and status.message == "modified"
    assert values["nonfinite_count"] == "1" and values["demanded"] == "nan,nan,nan"
    assert float(values["singularity_distance"]) == ts.distance[k]
    assert np.isnan(harness.errors[step_time_ns(k, DT_NS)]).all()
    monkeypatch.undo()
    efforts, status = harness.step(step_time_ns(k + 1, DT_NS), ts.q[k + 1], ts.qd[k + 1])
    np.testing.assert_allclose(efforts, ts.efforts[k + 1], rtol=0.0, atol=1e-9)
    assert status.level == OK


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ([Parameter("singularity_eps", value=2.0)], "singularity_eps"),
        ([Parameter("omega0", value=40)], "omega0"),
        ([Parameter("trajectory", value="foo")], "trajectory"),
        ([Parameter("effort_limits", value=[250.0, 300.0])], "effort_limits"),
        ([Parameter("model.mass_scale", value=20.0)], "mass_scale"),
        ([Parameter("manipulator.m1", value=-1.0)], "m1"),
        ([Parameter("crossings.t", value=[1.5])], r"crossing 1 \(s = 0.6618 m\): t=1.5 s"),
        ([Parameter("crossings.v", value=[1.7, 2.0])], "crossings.t has 1 value"),
        ([Parameter("path.type", value="spiral")], "path.type='spiral' is not one of"),
        (
            [Parameter("path.type", value="arc"), Parameter("path.radius", value=-0.3)],
            "path.type='arc': arc radius=-0.3 m must be > 0",
        ),
        (
            [Parameter("path.type", value="waypoints"), Parameter("path.points", value=[1.0])],
            "path.type='waypoints': points has 1 values",
        ),
        ([Parameter("dt", value=0.0)], "dt"),
    ],
    ids=lambda v: v[-1].name if isinstance(v, list) else None,
)
def test_bad_startup_parameter_raises(
    ros_context: rclpy.Context, overrides: list[Parameter], message: str
) -> None:
    with pytest.raises(ParameterError, match=message):
        ControllerNode(context=ros_context, parameter_overrides=overrides)


def test_parameters_build_the_scenarios_controller() -> None:
    """A scenario's node parameters give the offline engine's model, motion and settings."""
    for sid in ("5", "9", "arc-two-crossings", "waypoints-rotating", "arc-no-crossing"):
        scenario, plant, _ = offline(sid)
        sampled = controller_from_parameters(scenario_parameters(scenario, plant))
        model = scenario.controller_model(plant)
        assert sampled.settings == scenario.controller and sampled.model == model
        assert sampled.dt == scenario.dt
        for t in (0.0, 0.3, 0.62, 1.0):
            for ours, theirs in zip(sampled.motion.evaluate(t), scenario.motion(model).evaluate(t)):
                np.testing.assert_array_equal(ours, theirs)


def test_guard_holds_the_last_finite_efforts_without_ros() -> None:
    """The guard rail of the node, driven directly: a non-finite evaluation holds, then recovers."""
    scenario, plant, ts = offline("5")
    guard = GuardedController(controller_from_parameters(scenario_parameters(scenario, plant)))
    first = guard.answer(0.0, ts.q[0], ts.qd[0])
    np.testing.assert_allclose(first.efforts, ts.efforts[0], rtol=0.0, atol=1e-9)
    assert first.failure is None and first.level == OK and first.status.nonfinite_count == 0
    held = guard.answer(1e-3, ts.q[1], np.full(5, 1e200))
    np.testing.assert_array_equal(held.efforts, first.efforts)
    assert held.level == ERROR and held.failure  # the law overflows: efforts held
    assert held.status.nonfinite_count == 1 and guard.nonfinite_count == 1
    # What the node writes reads back through the contract.
    assert ControllerStatus.from_values(first.status.values()) == first.status
    assert np.isnan(held.status.demanded).all() and np.isnan(held.error).all()


def run_exe(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(CONTROLLER_EXE), *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.timeout(30)
def test_help_lists_parameters_and_marks_the_tunable_ones() -> None:
    result = run_exe("--help")
    assert result.returncode == 0, result.stderr
    lines = {
        line.split()[0]: line
        for line in result.stdout.splitlines()
        if line.startswith("  ") and "(default " in line
    }
    assert list(lines) == [spec.name for spec in PARAMETER_SPECS]
    for name, line in lines.items():
        assert (", tunable)" in line) == (name in TUNABLE_NAMES), line
    assert "read-only" in result.stdout and "Exit codes:" in result.stdout


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "args, words",
    [
        (["-p", "singularity_eps:=2.0"], "singularity_eps"),
        (["-p", "trajectory:=foo"], "trajectory='foo'"),
        (["-p", "effort_limits:=[250.0,300.0]"], "effort_limits"),
        (["-p", "omega0:=40"], "omega0"),
        (["-p", "foo"], "ROS arguments"),
    ],
)
def test_bad_startup_parameter_exits_2(ros_domain: int, args: list[str], words: str) -> None:
    result = run_exe("--ros-args", *args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], result.stderr


@pytest.mark.timeout(60)
def test_console_script_answers_a_state_and_stops_on_sigint(ros_context: rclpy.Context) -> None:
    scenario, plant, ts = offline("5")
    args = [str(CONTROLLER_EXE), "--ros-args", *as_cli(scenario_parameters(scenario, plant))]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        h = Harness(ros_context, None)
        try:
            for k in (0, 1):
                efforts, status = h.step(step_time_ns(k, DT_NS), ts.q[k], ts.qd[k])
                np.testing.assert_allclose(efforts, ts.efforts[k], rtol=0.0, atol=1e-9)
                assert status.message == "regular"
        finally:
            h.close()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == EXIT_OK, stderr  # a controller's work ends when it is stopped
    assert "Traceback" not in stderr
    events = [e for e in map(parse_event, stdout.splitlines()) if e is not None]
    assert [e.kind for e in events] == [EVENT_STARTED, EVENT_FINISHED], stdout
    finished = events[-1]
    assert finished["code"] == EXIT_OK and finished["answered"] == 2
    assert finished["rejected"] == finished["nonfinite"] == 0
