"""The switching law and offline engine of any mechanism against the hand 2-RPR, and crossings.

rpr_control.mechanism_law and rpr_analysis.mechanism_offline:

- The 2-RPR through the engine (config/mechanisms/2rpr; its q is the hand model's mapped by
  URDF_FROM_HAND) runs Table 1's scenario 5 (a model error of 0.95, a consistent crossing) as
  rpr_analysis.offline.simulate does, zoh and continuous: the modes equal, the efforts within
  1e-8 N.m / N, the task errors within 1e-12 m / rad, the states within 1e-11.  Why these
  tolerances: the two models agree to ~1e-13 relative at a state (test_mechanism_engine checks
  1e-10), the compiled kernels agree with the numpy engine to ~1e-13, and the closed loop
  does not let the differences grow: measured over the whole run, before, in and after the
  neighbourhood alike, states 2e-13, errors 6e-15, efforts 1.5e-10 of a peak of 121 (the
  efforts' differences are relative: 1.2e-7 of a peak of 18789 in the inconsistent cubic
  run, whose regular law's efforts grow as 1 / distance at the crossing).  So the runs stay
  comparable after the crossing and the whole run is compared, with margins of 50-100.
- One law evaluation through mechanism_law equals rpr_control.law.switching_law of the hand
  model at random states to 1e-10 (relative to the efforts' size): regular, modified, blended,
  saturated.
- The five-bar and the 3-RPR cross their drive singularity along a path with a sextic time
  law through the crossing, its acceleration the consistent one
  (rpr_mechanism.mechanism.consistent_path_acceleration; rpr_control.planner takes the
  hand model only): the plant's signed singularity measure changes sign, the efforts stay
  those of the motion away from the singularity (at most twice their peak there), the
  position error after the neighbourhood stays below 0.5 mm; the same path with the cubic law
  and the regular law everywhere needs efforts over 100 times larger.
- N runs at once (three models, settings and motions) equal the runs one at a time to 1e-12;
  the CSV carries the mechanism's names; a diverging run stops with a RunFailure, no warning.

Each mechanism is compiled once per test session, in its cache (test/conftest.py).
"""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import rpr_mechanism.mechanism as engine
from rpr_analysis import mechanism_offline, offline
from rpr_analysis.offline import RunFailure
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_control import law as hand_law
from rpr_control.law import BLENDED, MODIFIED, REGULAR, ControllerSettings
from rpr_control.mechanism_law import MechanismController, switching_law
from rpr_control.mechanism_paths import task_columns
from rpr_control.paths import ArcPath, LinePath
from rpr_control.planner import polynomial_time_law
from rpr_control.trajectory import DesiredMotion, cubic_time_law
from rpr_mechanism import load_mechanism
from rpr_mechanism.compiled import compile_mechanism
from rpr_mechanism.kinematics import solve_along, solve_pose
from rpr_plant import model as hand
from rpr_plant.model import URDF_FROM_HAND

MECHANISMS = Path(__file__).resolve().parents[1] / "config" / "mechanisms"


@pytest.fixture(scope="module")
def mechanisms() -> dict[str, engine.Mechanism]:
    """The shipped mechanisms, compiled once a session (in test/conftest.py's cache)."""
    loaded = {name: load_mechanism(MECHANISMS / name) for name in ("2rpr", "fivebar", "3rpr")}
    for mechanism in loaded.values():
        compile_mechanism(mechanism)
    return loaded


@pytest.mark.parametrize("sampling", ["zoh", "continuous"])
def test_the_2rpr_through_the_engine_runs_scenario_5_as_the_hand_model(
    mechanisms: dict[str, engine.Mechanism], sampling: str
) -> None:
    plant = load_manipulator()
    scenario = load_scenario("5")
    ours_plant = mechanisms["2rpr"]
    theirs = offline.simulate(scenario, plant, sampling)
    q0, qd0 = scenario.initial_state(plant)
    ours = mechanism_offline.simulate(
        ours_plant,
        ours_plant.scaled(scenario.mass_scale),
        scenario.controller,
        scenario.motion(scenario.controller_model(plant)),
        q0 @ URDF_FROM_HAND.T,
        qd0 @ URDF_FROM_HAND.T,
        scenario.duration,
        scenario.dt,
        sampling,
    )
    assert len(ours.t) == len(theirs.t) == scenario.steps + 1
    np.testing.assert_array_equal(ours.mode, theirs.mode)
    assert (theirs.mode == MODIFIED).sum() > 5  # the run crosses
    np.testing.assert_allclose(ours.efforts, theirs.efforts, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ours.error, theirs.error, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.q, theirs.q @ URDF_FROM_HAND.T, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ours.qd, theirs.qd @ URDF_FROM_HAND.T, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ours.distance, theirs.distance, rtol=0, atol=1e-11)


def random_hand_states(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Consistent states of the hand model at random poses and rates, legs > 0.3 m."""
    rng = np.random.default_rng(seed)
    poses = np.column_stack(
        [rng.uniform(0.3, 1.0, 4 * count), rng.uniform(0.5, 1.2, 4 * count)]
        + [rng.uniform(4.5, 6.2, 4 * count)]
    )
    q, qd = hand.inverse_kinematics(hand.ManipulatorParams(), poses, rng.normal(size=poses.shape))
    keep = np.all(np.isfinite(q), axis=-1) & (q[:, 1] > 0.3) & (q[:, 3] > 0.3)
    keep &= hand.singularity_distance(q) > np.radians(0.5)
    return q[keep][:count], qd[keep][:count]


def test_one_law_evaluation_equals_the_hand_law(mechanisms: dict[str, engine.Mechanism]) -> None:
    plant = load_manipulator()
    scenario = load_scenario("5")
    hand_model = plant.scaled(0.95)
    model = compile_mechanism(mechanisms["2rpr"].scaled(0.95))
    motion = scenario.motion(hand_model)
    q, qd = random_hand_states(60, seed=3)
    rng = np.random.default_rng(4)
    modes = []
    for i, (qi, qdi) in enumerate(zip(q, qd)):
        distance = float(hand.singularity_distance(qi))
        # Regular, modified, blended in turn: eps and the band placed about this state.
        eps, width = [(0.5 * distance, 0.0), (1.5 * distance, 0.0), (0.6 * distance, distance)][
            i % 3
        ]
        settings = ControllerSettings(
            controller_type="PID" if i % 2 else "PD",
            singularity_eps=min(eps, 1.5),
            blend_width=min(width, math.pi / 2 - min(eps, 1.5)),
            saturate=i % 4 == 0,
            effort_limits=(50.0, 60.0, 70.0),
        )
        t = float(rng.uniform(0.0, scenario.duration))
        integral = rng.normal(scale=1e-3, size=3)
        theirs = hand_law.switching_law(settings, hand_model, motion, t, qi, qdi, integral)
        ours = switching_law(
            settings, model, motion, t, URDF_FROM_HAND @ qi, URDF_FROM_HAND @ qdi, integral
        )
        size = max(1.0, float(np.max(np.abs(theirs.demanded))))
        np.testing.assert_allclose(ours.demanded, theirs.demanded, rtol=0, atol=1e-10 * size)
        np.testing.assert_allclose(ours.efforts, theirs.efforts, rtol=0, atol=1e-10 * size)
        np.testing.assert_array_equal(ours.limited, theirs.limited)
        for name in ("error", "velocity_error", "x_d", "distance"):
            np.testing.assert_allclose(
                getattr(ours, name), getattr(theirs, name), rtol=0, atol=1e-12, err_msg=name
            )
        assert ours.mode == theirs.mode
        modes.append(ours.mode)
    assert {REGULAR, MODIFIED, BLENDED} <= set(modes)


def crossing_motion(
    mechanism: engine.Mechanism, path, duration: float
) -> tuple[DesiredMotion, np.ndarray, float]:
    """A sextic time law along ``path`` through its drive singularity, consistent there.

    The crossing s_c is bisected on the sign of the signed singularity measure along the
    path; it is passed at t_c = T s_c / L with v = 1.5 L / T and the consistent acceleration.
    Returns the motion, the closed start on the path and t_c.
    """
    columns = list(task_columns(mechanism))
    s = np.linspace(0.0, path.length, 400)
    q, _ = solve_along(mechanism, path.pose(s)[:, columns], mechanism.home)
    measure = engine.signed_singularity_measure(mechanism, q, np.zeros_like(q))[0]
    (changes,) = np.nonzero(np.diff(np.sign(measure)))
    assert len(changes) == 1
    i = int(changes[0])
    low, high = s[i], s[i + 1]
    for _ in range(50):
        middle = 0.5 * (low + high)
        qm, _ = solve_pose(mechanism, path.pose(middle)[columns], q[i])
        sign = np.sign(engine.signed_singularity_measure(mechanism, qm, np.zeros_like(qm))[0])
        low, high = (middle, high) if sign == np.sign(measure[i]) else (low, middle)
    s_c = 0.5 * (low + high)
    q_c, _ = solve_pose(mechanism, path.pose(s_c)[columns], q[i])
    t_c, v = duration * s_c / path.length, 1.5 * path.length / duration
    d = path.derivatives(s_c)
    a = float(engine.consistent_path_acceleration(mechanism, q_c, d[1, columns], d[2, columns], v))
    law = polynomial_time_law(path.length, duration, [(t_c, s_c, v, a)])
    return DesiredMotion(path, law), q[0], t_c


def crossing_path(mechanism: engine.Mechanism):
    """The five-bar's tip straight down through the elbows' line; the 3-RPR's turning arc."""
    if mechanism.task_names == ("x", "y"):
        x, y = engine.task_pose(mechanism, mechanism.home)
        return LinePath(x0=float(x), y0=float(y), direction=-math.pi / 2, length=0.08, theta3=0.0)
    return ArcPath(
        center=(-0.03, 0.0),
        radius=0.03,
        start=0.0,
        sweep=math.pi / 2,
        theta3=math.radians(30.0),
        theta3_end=math.radians(-30.0),
    )


@pytest.mark.parametrize(("name", "eps"), [("fivebar", math.radians(0.5)), ("3rpr", 0.005)])
def test_a_crossing_run_of_another_mechanism(
    mechanisms: dict[str, engine.Mechanism], name: str, eps: float
) -> None:
    mechanism = mechanisms[name]
    path = crossing_path(mechanism)
    motion, q0, t_c = crossing_motion(mechanism, path, 1.0)
    settings = ControllerSettings(
        singularity_eps=eps, effort_limits=(100.0,) * len(mechanism.task_names)
    )
    run = mechanism_offline.simulate(
        mechanism, mechanism, settings, motion, q0, np.zeros_like(q0), 1.2, 1e-3
    )
    measure = engine.signed_singularity_measure(mechanism, run.q, run.qd)[0]
    assert measure[0] * measure[-1] < 0.0
    (neighbourhood,) = np.nonzero(run.mode == MODIFIED)
    assert len(neighbourhood) >= 3
    assert abs(run.t[neighbourhood].mean() - t_c) < 0.01
    before, after = slice(0, neighbourhood[0]), slice(neighbourhood[-1] + 1, None)
    assert np.all(np.isfinite(run.efforts))
    peak = np.max(np.abs(run.efforts))
    assert peak <= 2.0 * np.max(np.abs(run.efforts[before]))
    position = [i for i, task in enumerate(mechanism.task_names) if task != "yaw"]
    assert np.max(np.abs(run.error[after][:, position])) < 5e-4

    cubic = DesiredMotion(path, cubic_time_law(path.length, 1.0))
    try:
        regular = mechanism_offline.simulate(
            mechanism,
            mechanism,
            settings.with_changes(switching=False),
            cubic,
            q0,
            np.zeros_like(q0),
            1.2,
            1e-3,
        )
    except RunFailure:
        return
    assert np.max(np.abs(regular.efforts)) > 100.0 * peak


@pytest.mark.parametrize("sampling", ["zoh", "continuous"])
def test_n_runs_at_once_equal_the_runs_one_at_a_time(
    mechanisms: dict[str, engine.Mechanism], sampling: str, tmp_path: Path
) -> None:
    mechanism = mechanisms["fivebar"]
    path = crossing_path(mechanism)
    consistent, q0, _ = crossing_motion(mechanism, path, 1.0)
    models = [mechanism, mechanism.scaled(0.95), mechanism.scaled(1.05)]
    settings = [
        ControllerSettings(effort_limits=(1.0, 1.0)),
        ControllerSettings(
            controller_type="PID", blend_width=math.radians(1.0), effort_limits=(1.0, 1.0)
        ),
        ControllerSettings(saturate=True, effort_limits=(0.005, 0.004)),
    ]
    motions = [consistent, DesiredMotion(path, cubic_time_law(path.length, 1.0)), consistent]
    starts = np.array([q0, q0, q0])
    duration = 1.0 if sampling == "zoh" else 0.7
    batch = mechanism_offline.simulate_batch(
        mechanism,
        models,
        settings,
        motions,
        starts,
        np.zeros_like(starts),
        duration,
        1e-3,
        sampling,
    )
    for i, ours in enumerate(batch):
        alone = mechanism_offline.simulate(
            mechanism,
            models[i],
            settings[i],
            motions[i],
            q0,
            np.zeros_like(q0),
            duration,
            1e-3,
            sampling,
        )
        for name in ("q", "qd", "efforts", "demanded", "error", "distance"):
            np.testing.assert_allclose(
                getattr(ours, name), getattr(alone, name), rtol=0, atol=1e-12, err_msg=name
            )
        np.testing.assert_array_equal(ours.mode, alone.mode)
        np.testing.assert_array_equal(ours.limited, alone.limited)
    assert batch[2].limited.any() and not batch[0].limited.any()
    assert (batch[1].mode == BLENDED).any()

    batch[0].write_csv(tmp_path / "run.csv")
    with open(tmp_path / "run.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == [
        "t",
        "qa1",
        "qp1",
        "qa2",
        "qp2",
        "qa1_rate",
        "qp1_rate",
        "qa2_rate",
        "qp2_rate",
        "qa1_effort",
        "qa2_effort",
        "e_x",
        "e_y",
        "mode",
    ]
    assert len(rows) == len(batch[0].t) + 1
    k = int(np.argmax(batch[0].mode))  # a row in the neighbourhood
    expected = [batch[0].t[k], *batch[0].q[k], *batch[0].qd[k], *batch[0].efforts[k]]
    np.testing.assert_array_equal(np.array(rows[k + 1][:11], dtype=float), expected)
    assert rows[k + 1][-1] == "1"


def test_a_diverging_run_stops_with_a_run_failure_and_no_warning(
    mechanisms: dict[str, engine.Mechanism],
) -> None:
    mechanism = mechanisms["fivebar"]
    path = crossing_path(mechanism)
    motion = DesiredMotion(path, cubic_time_law(path.length, 1.0))
    settings = ControllerSettings(omega0=500.0, effort_limits=(1.0, 1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(RunFailure, match=r"diverged at step \d+ \(t = .* s\): .*likely cause"):
            mechanism_offline.simulate(
                mechanism, mechanism, settings, motion, mechanism.home, np.zeros(4), 1.0, 1e-2
            )
    controller = MechanismController(settings, compile_mechanism(mechanism), motion)
    with pytest.raises(np.linalg.LinAlgError, match="not finite"):  # the modified law at rest
        controller.settings = settings.with_changes(singularity_eps=1.5)
        controller.step(0.0, mechanism.home, np.zeros(4))
    with pytest.raises(ValueError, match="sampling='rk45' is not one of zoh, continuous"):
        mechanism_offline.simulate(
            mechanism, mechanism, settings, motion, mechanism.home, np.zeros(4), 1.0, 1e-3, "rk45"
        )


def test_measurement_noise_and_a_command_delay(mechanisms: dict[str, engine.Mechanism]) -> None:
    mechanism = mechanisms["fivebar"]
    path = crossing_path(mechanism)
    motion, q0, _ = crossing_motion(mechanism, path, 1.0)
    settings = ControllerSettings(effort_limits=(1.0, 1.0))
    std = (1e-6,) * 4 + (1e-5,) * 4
    noisy = mechanism_offline.MechanismUncertainty(noise_std=std, noise_seed=7)
    delayed = mechanism_offline.MechanismUncertainty(delay_steps=3)
    runs = [noisy, delayed, mechanism_offline.MechanismUncertainty()]
    starts = np.array([q0] * 3)
    batch = mechanism_offline.simulate_batch(
        mechanism,
        [mechanism] * 3,
        [settings] * 3,
        [motion] * 3,
        starts,
        0 * starts,
        0.7,
        1e-3,
        uncertainties=runs,
    )
    alone = [
        mechanism_offline.simulate(
            mechanism, mechanism, settings, motion, q0, 0 * q0, 0.7, 1e-3, uncertainty=run
        )
        for run in runs
    ]
    for ours, theirs in zip(batch, alone):
        np.testing.assert_allclose(ours.q, theirs.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.efforts, theirs.efforts, rtol=0, atol=1e-12)
    # The noise: reproducible by its seed, felt by the run, the series' error the true state's.
    again = mechanism_offline.simulate(
        mechanism, mechanism, settings, motion, q0, 0 * q0, 0.7, 1e-3, uncertainty=noisy
    )
    np.testing.assert_array_equal(again.efforts, alone[0].efforts)
    assert np.max(np.abs(batch[0].efforts - batch[2].efforts)) > 1e-6
    desired = np.array([motion.evaluate(t)[0][:2] for t in batch[0].t])
    true_error = desired - engine.task_pose(mechanism, batch[0].q)
    np.testing.assert_allclose(batch[0].error, true_error, rtol=0, atol=1e-15)
    # The delay: the efforts applied at step k are those the law made at step k - 3 on the
    # recorded state of that step, zero before.
    controller = MechanismController(settings, compile_mechanism(mechanism), motion)
    delayed_run = alone[1]
    made = np.array([controller.step(t, q, qd).efforts for t, q, qd in zip(*_rows(delayed_run))])
    np.testing.assert_array_equal(delayed_run.efforts[:3], 0.0)
    np.testing.assert_array_equal(delayed_run.efforts[3:], made[:-3])
    with pytest.raises(ValueError, match="takes no measurement noise or command delay; use zoh"):
        mechanism_offline.simulate(
            mechanism, mechanism, settings, motion, q0, 0 * q0, 0.7, 1e-3, "continuous", delayed
        )
    with pytest.raises(ValueError, match="noise_std has 2 values; .* needs 8: one per joint"):
        mechanism_offline.simulate(
            mechanism,
            mechanism,
            settings,
            motion,
            q0,
            0 * q0,
            0.7,
            1e-3,
            uncertainty=mechanism_offline.MechanismUncertainty(noise_std=(1.0, 1.0)),
        )
    with pytest.raises(ValueError, match="delay_steps=-1 must be an integer >= 0"):
        mechanism_offline.MechanismUncertainty(delay_steps=-1)


def _rows(series: mechanism_offline.MechanismTimeSeries):
    return series.t, series.q, series.qd
