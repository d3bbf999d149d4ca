"""Live tuning of the controller node: every update all or nothing, explicit gains one at a time.

rclpy's own SetParameters service sets a request's parameters one by one (the
on-set callback sees one at a time), so a plain request with a good and a bad
value applied the good one.  The node answers SetParameters itself and sets
the request as one update; these tests call the services as ``ros2 param set``
and ``ros2 param load`` do (SetParameters, not SetParametersAtomically) and
read the values back through GetParameters.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import pytest
import rclpy
from rcl_interfaces.msg import ParameterEvent
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from rpr_analysis.scenarios import load_manipulator, load_scenario, node_parameters
from rpr_control.configuration import completed_gains
from rpr_control.controller_node import ControllerNode
from rpr_control.controller_parameters import TUNABLE_NAMES
from rpr_control.law import binomial_gains

WAIT_S = 30.0
GAINS = ["c1", "c2", "c3"]


class Tuner:
    """A parameter client beside a controller node (scenario 5: PD, omega0 = 30 rad/s)."""

    def __init__(self, context: rclpy.Context) -> None:
        values = node_parameters(load_scenario("5"), load_manipulator())["controller"]
        self.controller = ControllerNode(
            context=context, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]
        )
        self.node = rclpy.create_node("tuner", context=context)
        self.events: list[ParameterEvent] = []
        self.node.create_subscription(ParameterEvent, "/parameter_events", self.events.append, 100)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.controller)
        self.client = AsyncParameterClient(self.node, "controller")
        assert self.client.wait_for_services(timeout_sec=WAIT_S)

    def call(self, future: Any) -> Any:
        self.executor.spin_until_future_complete(future, timeout_sec=WAIT_S)
        assert future.done(), "parameter service did not answer"
        return future.result()

    def set(self, **values: Any) -> list[Any]:
        """A plain (non-atomic) SetParameters request; its results, one per parameter."""
        parameters = [Parameter(k, value=v) for k, v in values.items()]
        results = list(self.call(self.client.set_parameters(parameters)).results)
        assert len(results) == len(parameters)
        return results

    def get(self, names: list[str]) -> list[Any]:
        values = self.call(self.client.get_parameters(names)).values
        return [parameter_value_to_python(v) for v in values]

    def spin_until(self, done: Callable[[], bool]) -> None:
        deadline = time.monotonic() + WAIT_S
        while not done():
            assert time.monotonic() < deadline, "timed out"
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.controller.destroy_node()


@pytest.fixture
def tuner(ros_context: rclpy.Context):
    t = Tuner(ros_context)
    try:
        yield t
    finally:
        t.close()


@pytest.mark.timeout(90)
def test_a_plain_set_parameters_request_is_all_or_nothing(tuner: Tuner) -> None:
    before = tuner.get(list(TUNABLE_NAMES))
    settings = tuner.controller.settings
    refused = [
        # The case: eps = 5.0 rad is beyond pi/2; omega0 = 40 alone is valid.
        ({"omega0": 40.0, "singularity_eps": 5.0}, ["singularity_eps", "5.0"]),
        # The bad value first, then a good one.
        ({"effort_limits": [1.0, 2.0], "saturate": True}, ["effort_limits", "3 values"]),
        ({"omega0": 40.0, "trajectory": "cubic"}, ["read-only", "trajectory"]),
        ({"switching": False, "omega0": 40}, ["omega0", "INTEGER"]),
        ({"omega0": 40.0, "no_such_parameter": 1.0}, ["no_such_parameter"]),
    ]
    for update, words in refused:
        results = tuner.set(**update)
        assert not any(r.successful for r in results), update
        for r in results:
            assert "nothing" in r.reason and all(w in r.reason for w in words), (update, r.reason)
        assert tuner.get(list(TUNABLE_NAMES)) == before, update
        assert tuner.controller.settings == settings, update

    # A valid request is applied whole, as one parameter event.
    count = len(tuner.events)
    eps = math.radians(1.0)
    assert all(r.successful for r in tuner.set(omega0=40.0, singularity_eps=eps, saturate=True))
    assert tuner.get(["omega0", "singularity_eps", "saturate"]) == [40.0, eps, True]
    assert tuner.controller.settings == settings.with_changes(
        omega0=40.0, singularity_eps=eps, saturate=True
    )
    tuner.spin_until(
        lambda: any(e.node == "/controller" for e in tuner.events[count:]),
    )
    (event,) = [e for e in tuner.events[count:] if e.node == "/controller"]
    assert sorted(p.name for p in event.changed_parameters) == [
        "omega0",
        "saturate",
        "singularity_eps",
    ]


@pytest.mark.timeout(90)
def test_the_node_api_sets_a_list_all_or_nothing_too(tuner: Tuner) -> None:
    settings = tuner.controller.settings
    results = tuner.controller.set_parameters(
        [Parameter("omega0", value=40.0), Parameter("singularity_eps", value=5.0)]
    )
    assert [r.successful for r in results] == [False, False]
    assert tuner.controller.get_parameter("omega0").value == 30.0
    assert tuner.controller.settings == settings


@pytest.mark.timeout(90)
def test_explicit_gains_can_be_set_one_at_a_time(tuner: Tuner) -> None:
    # Scenario 5 runs PD with binomial gains of omega0 = 30 rad/s: 60, 900.
    assert tuner.get(GAINS) == [0.0, 0.0, 0.0]
    assert tuner.controller.settings.gains() == (60.0, 900.0, 0.0)

    # One gain set alone switches to explicit gains, the others start from the binomial ones.
    assert [r.successful for r in tuner.set(c1=80.0)] == [True]
    assert tuner.get(GAINS) == [80.0, 900.0, 0.0]
    assert tuner.controller.settings.gains() == (80.0, 900.0, 0.0)
    assert [r.successful for r in tuner.set(c2=1600.0)] == [True]
    assert tuner.controller.settings.gains() == (80.0, 1600.0, 0.0)
    assert tuner.get(["omega0"]) == [30.0]  # omega0 is kept, unused by explicit gains

    # c1 (or c2) = 0 alone returns to the binomial gains of omega0.
    assert [r.successful for r in tuner.set(c1=0.0)] == [True]
    assert tuner.get(GAINS) == [0.0, 0.0, 0.0]
    assert tuner.controller.settings.gains() == (60.0, 900.0, 0.0)

    # PID: the integral gain alone, from the binomial gains of the omega0 in force.
    assert all(r.successful for r in tuner.set(controller_type="PID", omega0=20.0))
    assert [r.successful for r in tuner.set(c3=5000.0)] == [True]
    assert tuner.get(GAINS) == [60.0, 1200.0, 5000.0]
    assert tuner.controller.settings.gains() == (60.0, 1200.0, 5000.0)

    # A gain the request sets is never replaced: c1 = 0 with c2 > 0 is refused, nothing changes.
    results = tuner.set(c1=0.0, c2=400.0)
    assert not any(r.successful for r in results)
    assert "c1=0.0" in results[0].reason and "c2=400.0" in results[0].reason
    assert tuner.get(GAINS) == [60.0, 1200.0, 5000.0]
    # A refused gain changes nothing either (a negative one, from explicit and from binomial).
    assert [r.successful for r in tuner.set(c2=-1.0)] == [False]
    assert [r.successful for r in tuner.set(c2=0.0)] == [True]  # back to binomial
    assert tuner.get(GAINS) == [0.0, 0.0, 0.0]
    assert [r.successful for r in tuner.set(c1=float("nan"))] == [False]
    assert tuner.get(GAINS) == [0.0, 0.0, 0.0]
    assert tuner.controller.settings.gains() == binomial_gains(20.0, "PID")


IN_FORCE = {"omega0": 30.0, "controller_type": "PD", "c1": 0.0, "c2": 0.0, "c3": 0.0}
EXPLICIT = {**IN_FORCE, "c1": 80.0, "c2": 1600.0, "c3": 0.0}


@pytest.mark.parametrize(
    "in_force, update, added",
    [
        (IN_FORCE, {"c1": 80.0}, {"c2": 900.0, "c3": 0.0}),
        (IN_FORCE, {"c3": 5.0}, {"c1": 60.0, "c2": 900.0}),
        (IN_FORCE, {"c2": 1.0, "omega0": 10.0}, {"c1": 20.0, "c3": 0.0}),
        (IN_FORCE, {"c1": 1.0, "controller_type": "PID"}, {"c2": 2700.0, "c3": 27000.0}),
        (IN_FORCE, {"c1": 0.0}, {}),  # binomial stays binomial
        (IN_FORCE, {"c1": 1.0, "c2": 2.0, "c3": 3.0}, {}),  # all three given
        (IN_FORCE, {"omega0": 40.0}, {}),  # no gain in the update
        (IN_FORCE, {"c1": 1.0, "omega0": "fast"}, {}),  # refused for omega0 anyway
        (IN_FORCE, {"c1": 1.0, "controller_type": "PDD"}, {}),  # refused for the type anyway
        (IN_FORCE, {"c1": 1.0, "omega0": 1e300}, {}),  # its square overflows: refused anyway
        (EXPLICIT, {"c1": 90.0}, {}),
        (EXPLICIT, {"c3": 0.0}, {}),  # PD's unused integral gain, explicit stays explicit
        (EXPLICIT, {"c1": 0.0}, {"c2": 0.0, "c3": 0.0}),
        (EXPLICIT, {"c2": 0.0}, {"c1": 0.0, "c3": 0.0}),
        (EXPLICIT, {"c1": 0.0, "c2": 5.0}, {"c3": 0.0}),  # refused by validation afterwards
    ],
)
def test_completed_gains(
    in_force: dict[str, Any], update: dict[str, Any], added: dict[str, float]
) -> None:
    # References: the binomial gains of Section 4.6, PD (2 w0, w0^2, 0), PID (3 w0, 3 w0^2, w0^3).
    assert completed_gains(in_force, update) == added
