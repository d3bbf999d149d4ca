"""Measurement noise (rpr_plant.sensors) and the noisy plant node against the offline engine.

The reference noise is drawn here from ``numpy.random.default_rng(seed)``, the
sequence the module documents; the ROS test runs the plant node and the
controller node in lockstep on one executor and compares the true states on
/plant/true_joint_states and the noise on /joint_states with an offline zoh
run of the same scenario and seed; a bag of a noisy run (written as in
test_bagio) reads back as the true run.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from support import run_messages, stamp_to_ns, write_bag

from rpr_analysis.bagio import BagError, read_bag
from rpr_analysis.offline import Uncertainty, controller_model, simulate
from rpr_analysis.scenarios import (
    load_manipulator,
    load_scenario,
    node_parameters,
    ros_parameter_file,
)
from rpr_control.controller_node import ControllerNode
from rpr_control.law import SampledController
from rpr_interfaces.node_kit import ParameterError
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_JOINT_STATES,
    TOPIC_POSE,
    TOPIC_TRUE_JOINT_STATES,
    TOPIC_TYPES,
)
from rpr_plant.plant_node import PlantNode
from rpr_plant.plant_parameters import parameter_specs
from rpr_plant.sensors import NOISE_BLOCK, MeasurementNoise, check_noise_std

STD = np.array([1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 0.1, 0.2, 0.3, 0.4, 0.5])
NODE_STD = [2e-5, 1e-5, 2e-5, 1e-5, 2e-5, 2e-3, 1e-3, 2e-3, 1e-3, 2e-3]
"""Small enough for scenario 5 to stay close to its noise-free run (0.02 mrad, 0.01 mm)."""


def reference_noise(seed: int, steps: int, std=STD) -> np.ndarray:
    """(steps, 10): the documented sequence, std times default_rng(seed)'s standard normals."""
    return np.random.default_rng(seed).standard_normal((steps, 10)) * np.asarray(std)


def measure_steps(noise: MeasurementNoise, q: np.ndarray, qd: np.ndarray, steps: int):
    """(measured q, measured qd), each (steps, *q.shape), of ``steps`` calls on the same state."""
    rows = [noise.measure(q, qd) for _ in range(steps)]
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])


# ---------------------------------------------------------------------------
# The noise model
# ---------------------------------------------------------------------------


def test_one_run_adds_its_seeds_documented_sequence() -> None:
    q, qd = np.linspace(0.5, 1.5, 5), np.linspace(-1.0, 1.0, 5)
    steps = 2 * NOISE_BLOCK + 17  # whatever the block size, across block boundaries
    mq, mqd = measure_steps(MeasurementNoise(STD, 42), q, qd, steps)
    z = reference_noise(42, steps)
    # (q + n) - q recovers n to the rounding of the sum: |q| <= 1.5 gives 2.2e-16.
    np.testing.assert_allclose(mq - q, z[:, :5], rtol=0, atol=5e-16)
    np.testing.assert_allclose(mqd - qd, z[:, 5:], rtol=0, atol=5e-16)


def test_a_runs_noise_depends_on_its_seed_alone_not_on_its_batch() -> None:
    q, qd = np.zeros((3, 5)), np.zeros((3, 5))
    std = np.array([STD, np.zeros(10), 2.0 * STD])
    steps = NOISE_BLOCK + 5
    mq, mqd = measure_steps(MeasurementNoise(std, [5, 6, 7]), q, qd, steps)
    for i, seed in enumerate([5, 6, 7]):
        z = reference_noise(seed, steps, std[i])
        np.testing.assert_array_equal(mq[:, i], z[:, :5])
        np.testing.assert_array_equal(mqd[:, i], z[:, 5:])
    # Reordered in another batch, run 7 draws the same.
    mq2, _ = measure_steps(MeasurementNoise(std[[2, 0]], [7, 5]), q[:2], qd[:2], steps)
    np.testing.assert_array_equal(mq2[:, 0], mq[:, 2])


def test_zero_noise_measures_the_true_state_itself() -> None:
    noise = MeasurementNoise(np.zeros(10), 1)
    q, qd = np.ones(5), np.full(5, -0.0)
    assert not noise.active
    mq, mqd = noise.measure(q, qd)
    assert mq is q and mqd is qd


def test_noise_has_the_stated_standard_deviations() -> None:
    # 20000 draws: the sample std's relative standard error is 1 / sqrt(2 n) = 0.5 %, so 3 %
    # is six of them; the mean is within 6 sigma / sqrt(n) = 4 % of sigma.
    steps = 20000
    mq, mqd = measure_steps(MeasurementNoise(STD, 9), np.zeros(5), np.zeros(5), steps)
    drawn = np.concatenate((mq, mqd), axis=1)
    np.testing.assert_allclose(drawn.std(axis=0), STD, rtol=0.03)
    assert np.all(np.abs(drawn.mean(axis=0)) < 0.045 * STD)


@pytest.mark.parametrize(
    "std, fragment",
    [
        ([0.1] * 9, "must be 10 numbers >= 0"),
        ([0.1] * 11, "must be 10 numbers >= 0"),
        ([0.1] * 9 + [-1e-9], "must be finite numbers >= 0"),
        ([float("nan")] * 10, "must be finite numbers >= 0"),
        ([True] * 10, "must be 10 numbers"),
        ("0.1", "must be 10 numbers"),
    ],
)
def test_bad_standard_deviations_are_refused(std, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        check_noise_std(std)


def test_bad_seeds_are_refused() -> None:
    for seed in (-1, 1.0, True, "3"):
        with pytest.raises(ValueError, match="must be an integer >= 0"):
            MeasurementNoise(STD, seed)
    with pytest.raises(ValueError, match="2 noise seeds for 3 runs"):
        MeasurementNoise(np.array([STD] * 3), [1, 2])


# ---------------------------------------------------------------------------
# The plant node
# ---------------------------------------------------------------------------


class Listener(Node):
    """Records /joint_states and /plant/true_joint_states by step."""

    def __init__(self, context) -> None:
        super().__init__("listener", context=context)
        self.measured: dict[int, JointState] = {}
        self.true: dict[int, JointState] = {}
        self.create_subscription(JointState, TOPIC_JOINT_STATES, self._on_measured, STEP_QOS)
        self.create_subscription(JointState, TOPIC_TRUE_JOINT_STATES, self._on_true, STEP_QOS)

    def _on_measured(self, msg: JointState) -> None:
        self.measured[stamp_to_ns(msg.header.stamp) // 1_000_000] = msg

    def _on_true(self, msg: JointState) -> None:
        self.true[stamp_to_ns(msg.header.stamp) // 1_000_000] = msg


def run_plant_and_controller(
    context, sid: str, duration: float, noise: dict, model: dict | None = None
) -> Listener:
    """Plant (lockstep, with ``noise``) and controller (with ``model``) of ``sid``, one executor."""
    scenario, plant = load_scenario(sid), load_manipulator()
    params = node_parameters(scenario, plant)
    plant_params = {**params["plant"], "duration": duration, **noise}
    plant_node = PlantNode(
        context=context,
        parameter_overrides=[Parameter(k, value=v) for k, v in plant_params.items()],
    )
    controller_params = {**params["controller"], **(model or {})}
    controller = ControllerNode(
        context=context,
        parameter_overrides=[Parameter(k, value=v) for k, v in controller_params.items()],
    )
    listener = Listener(context)
    executor = SingleThreadedExecutor(context=context)
    for node in (plant_node, controller, listener):
        executor.add_node(node)
    try:
        assert plant_node.run(executor) == 0  # bounded by the plant's start-up/command timeouts
        assert plant_node.flush()
        steps = plant_node.settings.steps
        end = time.monotonic() + 30.0
        while len(listener.measured) <= steps and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        for node in (plant_node, controller, listener):
            node.destroy_node()
    return listener


FACTORS = [1.0 + 0.01 * ((-1) ** i) * (1 + i % 4) for i in range(15)]
"""A parameter error of 1-4 % on every mass, inertia and centre offset."""


@pytest.mark.timeout(120)
def test_noisy_lockstep_nodes_with_model_error_equal_the_offline_engine(ros_context) -> None:
    seed, duration, sid = 1234, 0.2, "5"
    listener = run_plant_and_controller(
        ros_context,
        sid,
        duration,
        {"measurement_noise_std": NODE_STD, "noise_seed": seed},
        {"model.factors": FACTORS},
    )
    offline = simulate(
        load_scenario(sid),
        load_manipulator(),
        uncertainty=Uncertainty(
            noise_std=tuple(NODE_STD), noise_seed=seed, model_factors=tuple(FACTORS)
        ),
    )
    steps = int(round(duration / 1e-3)) + 1
    assert sorted(listener.measured) == sorted(listener.true) == list(range(steps))
    true_q = np.array([listener.true[k].position for k in range(steps)])
    true_qd = np.array([listener.true[k].velocity for k in range(steps)])
    measured_q = np.array([listener.measured[k].position for k in range(steps)])
    measured_qd = np.array([listener.measured[k].velocity for k in range(steps)])
    # The same code on the same inputs; the controller's t = ns * 1e-9 differs from the
    # offline k dt by an ulp, which moves the efforts by ~1e-10 (test_run): 1e-9.
    np.testing.assert_allclose(true_q, offline.q[:steps], rtol=0, atol=1e-9)
    np.testing.assert_allclose(true_qd, offline.qd[:steps], rtol=0, atol=1e-9)
    # The noise the node added is the offline engine's for the seed (to the rounding of q + n).
    z = reference_noise(seed, steps, NODE_STD)
    np.testing.assert_allclose(measured_q - true_q, z[:, :5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(measured_qd - true_qd, z[:, 5:], rtol=0, atol=1e-14)


@pytest.mark.timeout(120)
def test_quiet_plant_publishes_the_true_state_alone(ros_context) -> None:
    listener = run_plant_and_controller(ros_context, "1", 0.02, {})
    offline = simulate(load_scenario("1"), load_manipulator())
    assert sorted(listener.measured) == list(range(21)) and listener.true == {}
    q = np.array([listener.measured[k].position for k in range(21)])
    np.testing.assert_allclose(q, offline.q[:21], rtol=0, atol=1e-9)


def test_true_joint_states_is_a_system_topic() -> None:
    assert TOPIC_TYPES[TOPIC_TRUE_JOINT_STATES] == "sensor_msgs/msg/JointState"


@pytest.mark.parametrize(
    "name, value, fragment",
    [
        ("measurement_noise_std", [0.1] * 9, "measurement_noise_std=[0.1, 0.1"),
        ("measurement_noise_std", [0.0] * 9 + [-0.5], "must be finite numbers >= 0"),
        ("noise_seed", -3, "noise_seed=-3 is outside the accepted range"),
    ],
)
def test_bad_noise_parameters_raise_one_clear_error(
    ros_context, name: str, value, fragment: str
) -> None:
    with pytest.raises(ParameterError, match=fragment.replace("[", r"\[")):
        PlantNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


def test_bad_model_factors_parameter_raises_one_clear_error(ros_context) -> None:
    params = node_parameters(load_scenario("5"), load_manipulator())["controller"]
    overrides = [Parameter(k, value=v) for k, v in {**params, "model.factors": [1.0] * 14}.items()]
    with pytest.raises(ParameterError, match=r"model.factors: model factors .* must be 15 values"):
        ControllerNode(context=ros_context, parameter_overrides=overrides)


def test_noise_parameters_are_declared_once() -> None:
    names = [spec.name for spec in parameter_specs()]
    assert names.count("measurement_noise_std") == names.count("noise_seed") == 1


# ---------------------------------------------------------------------------
# Reports of a noisy run use the true state
# ---------------------------------------------------------------------------


def noisy_run_messages(tmp_path, topics=tuple(TOPIC_TYPES), lost=frozenset()):
    """A bag of a noisy offline run written as the nodes publish it; (path, true series, view).

    The controller's view (measured q, qd, its error and distance) goes out as the
    controller publishes it; the plant's /platform/pose and /plant/true_joint_states carry
    the true state; ``lost`` holds the (topic, stamp) of messages left out.
    """
    scenario, plant = load_scenario("5"), load_manipulator()
    u = Uncertainty(noise_std=tuple(NODE_STD), noise_seed=5)
    series = simulate(scenario, plant, uncertainty=u)
    z = reference_noise(5, len(series.t), NODE_STD)
    model = controller_model(scenario, plant, u)
    controller = SampledController(
        scenario.controller, model, scenario.motion(model), scenario.dt, np.zeros(3)
    )
    outs = [
        controller.step(t, series.q[k] + z[k, :5], series.qd[k] + z[k, 5:])
        for k, t in enumerate(series.t)
    ]
    view = replace(
        series,
        q=series.q + z[:, :5],
        qd=series.qd + z[:, 5:],
        error=np.array([o.error for o in outs]),
        distance=np.array([o.distance for o in outs]),
    )
    true_messages = {
        (topic, ns): msg
        for topic, ns, msg in run_messages(series, plant)
        if topic in (TOPIC_POSE, TOPIC_JOINT_STATES)
    }

    def messages():
        for topic, ns, msg in run_messages(view, plant):
            if topic == TOPIC_POSE:
                yield topic, ns, true_messages[TOPIC_POSE, ns]
            else:
                yield topic, ns, msg
            if topic == TOPIC_JOINT_STATES:
                yield TOPIC_TRUE_JOINT_STATES, ns, true_messages[TOPIC_JOINT_STATES, ns]

    path = tmp_path / "noisy"
    write_bag(path, ((t, ns, m) for t, ns, m in messages() if (t, ns) not in lost), topics)
    return path, series, view


def test_a_noisy_runs_bag_reads_back_as_the_true_run(tmp_path) -> None:
    path, series, view = noisy_run_messages(tmp_path)
    run = read_bag(path)
    assert run.noisy and run.counts[TOPIC_TRUE_JOINT_STATES] == len(series.t)
    np.testing.assert_array_equal(run.series.q, series.q)
    np.testing.assert_array_equal(run.series.qd, series.qd)
    np.testing.assert_array_equal(run.series.distance, series.distance)
    # x_d - x from the poses: the quaternion's yaw round trip and x_d = x_m + e_m cost ~1e-16.
    np.testing.assert_allclose(run.series.error, series.error, rtol=0, atol=1e-12)
    assert np.abs(view.error - series.error).max() > 1e-6  # the controller's view differs
    np.testing.assert_array_equal(run.series.efforts, series.efforts)
    np.testing.assert_array_equal(run.series.mode, series.mode)


def test_a_bag_without_true_states_reads_the_controllers_view(tmp_path) -> None:
    topics = tuple(t for t in TOPIC_TYPES if t != TOPIC_TRUE_JOINT_STATES)
    path, _, view = noisy_run_messages(tmp_path, topics)
    run = read_bag(path)
    assert not run.noisy
    np.testing.assert_array_equal(run.series.q, view.q)
    np.testing.assert_allclose(run.series.error, view.error, rtol=0, atol=0)


def test_a_noisy_bag_without_poses_is_refused_in_one_sentence(tmp_path) -> None:
    topics = tuple(t for t in TOPIC_TYPES if t != TOPIC_POSE)
    path, _, _ = noisy_run_messages(tmp_path, topics)
    with pytest.raises(
        BagError, match=r"no /joint_states message has its answer on .*/platform/pose"
    ):
        read_bag(path)


@pytest.mark.timeout(300)
def test_rpr_run_with_noise_records_and_reports_the_true_run(tmp_path) -> None:
    """rpr-run --params with the plant's noise: the bag reads back as the offline true run."""
    from conftest import next_domain_id

    params = tmp_path / "noise.yaml"
    params.write_text(
        ros_parameter_file("plant", {"measurement_noise_std": NODE_STD, "noise_seed": 77})
    )
    bag, temp = tmp_path / "bag", tmp_path / "tmp"
    temp.mkdir()
    done = subprocess.run(
        [
            str(Path(sys.executable).with_name("rpr-run")),
            *("--scenario", "5", "--bag", str(bag), "--params", str(params), "--quiet"),
            *("--domain-id", str(next_domain_id())),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        env=dict(os.environ, TMPDIR=str(temp)),
    )
    assert done.returncode == 0, done.stderr
    recorded = read_bag(bag)
    offline = simulate(
        load_scenario("5"),
        load_manipulator(),
        uncertainty=Uncertainty(noise_std=tuple(NODE_STD), noise_seed=77),
    )
    assert recorded.noisy and len(recorded.series.t) == len(offline.t)
    # As test_run: the controller's t = ns * 1e-9 vs k dt moves the efforts by ~1e-10.
    for name in ("q", "qd", "efforts", "error"):
        np.testing.assert_allclose(
            getattr(recorded.series, name), getattr(offline, name), rtol=0, atol=1e-9, err_msg=name
        )
    np.testing.assert_allclose(recorded.series.distance, offline.distance, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(recorded.series.mode, offline.mode)


def test_a_noisy_bag_needs_every_rows_true_state(tmp_path) -> None:
    last = 1000 * 1_000_000
    # The last state's true state cut off (a killed recorder): that row is dropped.
    path, series, _ = noisy_run_messages(tmp_path, lost={(TOPIC_TRUE_JOINT_STATES, last)})
    run = read_bag(path)
    assert len(run.series.t) == len(series.t) - 1
    np.testing.assert_array_equal(run.series.q, series.q[:-1])
    # One lost in the middle of a lockstep run: messages were lost, said in one sentence.
    lost = {(TOPIC_TRUE_JOINT_STATES, 500 * 1_000_000)}
    path, _, _ = noisy_run_messages(tmp_path / "middle", lost=lost)
    with pytest.raises(BagError, match=r"0.5 s has no /plant/true_joint_states message although"):
        read_bag(path)
