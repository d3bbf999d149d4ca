"""The offline engine's uncertainty models: measurement noise, command delay, model factors.

References: today's runs (no uncertainty: bit for bit), the law re-evaluated on
the recorded states plus independently drawn noise, RK4 re-integrated from the
recorded true states, and the field-by-field products of the model factors.
"""

from __future__ import annotations

from dataclasses import fields, replace
from functools import cache

import numpy as np
import pytest

from rpr_analysis.offline import (
    TimeSeries,
    Uncertainty,
    controller_model,
    simulate,
    simulate_batch,
)
from rpr_analysis.scenarios import Scenario, load_manipulator, load_scenarios
from rpr_control.law import SampledController, wrap_angle
from rpr_plant.dynamics import rk4_step
from rpr_plant.model import (
    MODEL_ERROR_PARAMETERS,
    PARAMETER_NAMES,
    ManipulatorParams,
    platform_pose,
    singularity_distance,
)

NOISE = (2e-5, 1e-5, 2e-5, 1e-5, 2e-5, 2e-3, 1e-3, 2e-3, 1e-3, 2e-3)
"""Small enough that scenario 5 still crosses the singularity (0.02 mrad, 0.01 mm; per s x 100)."""


@cache
def plant() -> ManipulatorParams:
    return load_manipulator()


@cache
def scenario(sid: str) -> Scenario:
    return load_scenarios()[sid]


def assert_series_identical(a: TimeSeries, b: TimeSeries) -> None:
    for f in fields(TimeSeries):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


def replay_law(sc: Scenario, u: Uncertainty, series: TimeSeries, q: np.ndarray, qd: np.ndarray):
    """The law's outputs at every step on the states (q, qd) (N+1, 5), from a fresh controller."""
    model = controller_model(sc, plant(), u)
    controller = SampledController(sc.controller, model, sc.motion(model), sc.dt, np.zeros(3))
    return [controller.step(t, q[k], qd[k]) for k, t in enumerate(series.t)]


# ---------------------------------------------------------------------------
# No uncertainty: today's runs, bit for bit
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("sampling", ["zoh", "continuous"])
def test_zero_uncertainty_is_todays_run_bit_for_bit(sampling: str) -> None:
    sc = scenario("5")
    today = simulate(sc, plant(), sampling)
    assert_series_identical(simulate(sc, plant(), sampling, Uncertainty()), today)
    zero = Uncertainty(noise_std=(0.0,) * 10, noise_seed=7, delay_steps=0)
    assert_series_identical(simulate(sc, plant(), sampling, zero), today)
    batch = simulate_batch([sc, scenario("1")], plant(), sampling, [zero, Uncertainty()])
    assert_series_identical(batch[0], simulate_batch([sc, scenario("1")], plant(), sampling)[0])


# ---------------------------------------------------------------------------
# Measurement noise
# ---------------------------------------------------------------------------


def test_noisy_run_is_reproducible_and_its_seed_matters() -> None:
    sc = scenario("5")
    u = Uncertainty(noise_std=NOISE, noise_seed=11)
    first = simulate(sc, plant(), uncertainty=u)
    assert_series_identical(simulate(sc, plant(), uncertainty=u), first)
    other = simulate(sc, plant(), uncertainty=replace(u, noise_seed=12))
    assert not np.array_equal(other.q, first.q)
    assert np.all(np.isfinite(first.q)) and (first.mode == 1).any()  # it still crosses


def test_noisy_run_records_the_true_state_and_feeds_the_law_the_measured_one() -> None:
    sc = scenario("5")
    u = Uncertainty(noise_std=NOISE, noise_seed=3)
    series = simulate(sc, plant(), uncertainty=u)
    # The true state: RK4 of the plant from each recorded state with the applied efforts
    # reproduces the next one bit for bit (same function, same inputs).
    for k in range(0, len(series.t) - 1, 97):
        q, qd = rk4_step(plant(), series.q[k], series.qd[k], series.efforts[k], sc.dt)
        np.testing.assert_array_equal(q, series.q[k + 1])
        np.testing.assert_array_equal(qd, series.qd[k + 1])
    # The law saw the true state plus the noise drawn independently here (the documented
    # sequence: default_rng(seed).standard_normal, 10 per step): the same efforts bit for bit.
    z = np.random.default_rng(3).standard_normal((len(series.t), 10)) * np.array(NOISE)
    outs = replay_law(sc, u, series, series.q + z[:, :5], series.qd + z[:, 5:])
    np.testing.assert_array_equal(np.array([o.efforts for o in outs]), series.efforts)
    np.testing.assert_array_equal(np.array([o.mode for o in outs]), series.mode)
    # The error and distance are the true state's: x_d - x(q), not the law's measured ones.
    x_d = np.array([o.x_d for o in outs])
    error = x_d - platform_pose(plant(), series.q)
    error[:, 2] = wrap_angle(error[:, 2])
    np.testing.assert_allclose(series.error, error, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(series.distance, singularity_distance(series.q))
    measured_error = np.array([o.error for o in outs])
    assert np.abs(measured_error - series.error).max() > 1e-6  # the two do differ


# ---------------------------------------------------------------------------
# Command delay
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("delay", [1, 3])
def test_delay_shifts_the_applied_efforts_by_k_steps(delay: int) -> None:
    sc = scenario("5")
    u = Uncertainty(delay_steps=delay)
    series = simulate(sc, plant(), uncertainty=u)
    # Before the first command arrives the plant gets zero efforts: a free motion under
    # gravity, integrated here with rk4_step alone.
    np.testing.assert_array_equal(series.efforts[:delay], 0.0)
    np.testing.assert_array_equal(series.demanded[:delay], 0.0)
    assert not series.limited[:delay].any()
    q, qd = series.q[0], series.qd[0]
    for k in range(delay):
        q, qd = rk4_step(plant(), q, qd, np.zeros(3), sc.dt)
        np.testing.assert_array_equal(q, series.q[k + 1])
    # From then on: the law's output of k steps before, the law re-evaluated on the
    # recorded states by a fresh controller (PID integral included).
    outs = replay_law(sc, u, series, series.q, series.qd)
    law = np.array([o.efforts for o in outs])
    np.testing.assert_array_equal(series.efforts[delay:], law[:-delay])
    np.testing.assert_array_equal(
        series.demanded[delay:], np.array([o.demanded for o in outs])[:-delay]
    )
    np.testing.assert_array_equal(series.mode, np.array([o.mode for o in outs]))


def test_noise_and_delay_need_zoh_sampling() -> None:
    for u in (Uncertainty(delay_steps=1), Uncertainty(noise_std=NOISE)):
        with pytest.raises(ValueError, match="sampling='continuous' takes no measurement noise"):
            simulate(scenario("1"), plant(), "continuous", u)


# ---------------------------------------------------------------------------
# Parameter error
# ---------------------------------------------------------------------------


def test_with_factors_scales_each_body_quantity_by_its_own_factor() -> None:
    p = plant()
    factors = [1.0 + 0.01 * (i + 1) for i in range(len(MODEL_ERROR_PARAMETERS))]
    scaled = p.with_factors(factors)
    assert MODEL_ERROR_PARAMETERS == (
        *(f"m{i}" for i in range(1, 6)),
        *(f"I{i}" for i in range(1, 6)),
        *(f"g{i}" for i in range(1, 6)),
    )
    by_name = dict(zip(MODEL_ERROR_PARAMETERS, factors))
    for name in PARAMETER_NAMES:
        assert getattr(scaled, name) == getattr(p, name) * by_name.get(name, 1.0), name


def test_mass_scale_is_the_uniform_case_of_the_factors() -> None:
    # mass_scale multiplies m1..m5 and I1..I5 and leaves the centre offsets g1..g5.
    p = plant()
    for s in (0.95, 1.0, 1.3):
        uniform = p.with_factors((s,) * 10 + (1.0,) * 5)
        assert uniform == p.scaled(s)
        for i in range(1, 6):
            assert getattr(uniform, f"m{i}") == getattr(p, f"m{i}") * s
            assert getattr(uniform, f"I{i}") == getattr(p, f"I{i}") * s
            assert getattr(uniform, f"g{i}") == getattr(p, f"g{i}")
    # Scenario 5 (mass_scale 0.95) is scenario 5 with a true model and the factors 0.95.
    sc = scenario("5")
    assert sc.mass_scale == 0.95
    factors = Uncertainty(model_factors=(0.95,) * 10 + (1.0,) * 5)
    assert_series_identical(
        simulate(replace(sc, mass_scale=1.0), plant(), uncertainty=factors), simulate(sc, plant())
    )


def test_model_factors_multiply_the_scenarios_model() -> None:
    sc = scenario("5")
    factors = tuple(1.0 + 0.02 * ((-1) ** i) for i in range(15))
    model = controller_model(sc, plant(), Uncertainty(model_factors=factors))
    assert model == plant().scaled(0.95).with_factors(factors)
    assert controller_model(sc, plant()) == plant().scaled(0.95)
    for sampling in ("zoh", "continuous"):
        run = simulate(sc, plant(), sampling, Uncertainty(model_factors=factors))
        assert np.all(np.isfinite(run.q))
        assert not np.array_equal(run.efforts, simulate(sc, plant(), sampling).efforts)


@pytest.mark.parametrize(
    "factors, fragment",
    [
        ((1.0,) * 14, "must be 15 values"),
        ((1.0,) * 14 + (0.0,), "g5=0.0 must be a finite number > 0"),
        ((-1.0,) + (1.0,) * 14, "m1=-1.0 must be"),
        ((1.0,) * 5 + (float("nan"),) + (1.0,) * 9, "I1=nan must be"),
    ],
)
def test_bad_model_factors_are_refused(factors, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        plant().with_factors(factors)
    with pytest.raises(ValueError, match=fragment):
        Uncertainty(model_factors=factors)


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"noise_std": (0.1,) * 9}, "must be 10 numbers >= 0"),
        ({"noise_std": (0.1,) * 9 + (-0.1,)}, "must be finite numbers >= 0"),
        ({"noise_std": (float("inf"),) * 10}, "must be finite numbers >= 0"),
        ({"noise_std": ("a",) * 10}, "must be 10 numbers"),
        ({"noise_std": (1e-3,) * 10, "noise_seed": -1}, "noise_seed=-1 must be an integer >= 0"),
        ({"noise_std": (1e-3,) * 10, "noise_seed": 1.5}, "noise_seed=1.5 must be an integer"),
        ({"delay_steps": -1}, "delay_steps=-1 must be an integer >= 0"),
        ({"delay_steps": 2.0}, "delay_steps=2.0 must be an integer >= 0"),
        ({"delay_steps": True}, "delay_steps=True must be an integer >= 0"),
    ],
)
def test_bad_uncertainty_is_refused(changes: dict, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        Uncertainty(**changes)


# ---------------------------------------------------------------------------
# Batches
# ---------------------------------------------------------------------------


def test_batch_with_uncertainties_equals_single_runs() -> None:
    runs = [
        ("5", Uncertainty()),
        ("5", Uncertainty(noise_std=NOISE, noise_seed=1)),
        ("9", Uncertainty(noise_std=NOISE, noise_seed=2, delay_steps=3)),
        ("1", Uncertainty(delay_steps=1, model_factors=(1.05,) * 15)),
        ("5", Uncertainty(noise_std=NOISE, noise_seed=1, delay_steps=2)),
    ]
    batch = simulate_batch([scenario(s) for s, _ in runs], plant(), "zoh", [u for _, u in runs])
    for (sid, u), got in zip(runs, batch):
        want = simulate(scenario(sid), plant(), uncertainty=u)
        # As test_batch: stacked arrays round differently by an ulp, ~1e-12 after 1000 steps.
        np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-9, err_msg=sid)
        np.testing.assert_allclose(got.qd, want.qd, rtol=0, atol=1e-9, err_msg=sid)
        np.testing.assert_allclose(got.efforts, want.efforts, rtol=1e-9, atol=1e-9, err_msg=sid)
        np.testing.assert_array_equal(got.mode, want.mode, err_msg=sid)
    with pytest.raises(ValueError, match="2 uncertainties for 1 scenarios"):
        simulate_batch([scenario("1")], plant(), "zoh", [Uncertainty(), Uncertainty()])
