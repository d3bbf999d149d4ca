"""The blended law (issue 15): the hard switch kept bit for bit, the weight, the efforts, goals.

With ``blend_width`` = 0 the law must be the thesis' hard switch exactly:
the reference below writes that switch out as the law did before the
blend (Eq. 4.224 below eps, Eq. 4.171 from eps on, for one run and for a
batch, from the law's public building blocks) and is compared bit for bit
with every step of scenarios 5 and 12.  With a band, the weight must be C1
at both edges, the efforts must be the convex combination of the two
laws' (so that, on the true model, the platform acceleration is as close
to u as the worse of the two laws gets it), and on ``5-blend`` and
``8-blend`` the effort steps at the crossing must be gone while Tables 2-6
stay those of the hard switch (the figures of docs/blending.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_analysis.metrics import compute_metrics
from rpr_analysis.offline import TimeSeries, simulate, simulate_batch
from rpr_analysis.scenarios import load_manipulator, load_scenarios
from rpr_control.law import (
    BLENDED,
    MODIFIED,
    REGULAR,
    ControllerSettings,
    LawTerms,
    blend_weight,
    command_acceleration,
    command_jerk,
    modified_law_efforts,
    regular_law_efforts,
    switching_law,
    switching_mode,
    wrap_angle,
)
from rpr_control.trajectory import DesiredMotion
from rpr_plant.arrays import take
from rpr_plant.dynamics import forward_dynamics
from rpr_plant.model import (
    Manipulator,
    ManipulatorParams,
    gamma,
    gamma_dot,
    inverse_kinematics,
    platform_pose,
    platform_velocity,
    project_onto_loop_closure,
    singularity_distance,
)

DEG = math.pi / 180.0
ERROR_TOLERANCE = np.array([0.01, 0.01, 0.001])
"""The goal's absolute floor for Tables 2-5 [mm, mm, deg]: 0.01 mm, and for theta3 0.001 deg
(0.01 mm over the platform's b = 0.4 m is 0.0014 deg)."""
ERROR_TABLES = ("ss_error_before", "max_error_inside", "max_error_after", "ss_error_after")


# ---------------------------------------------------------------------------
# blend_width = 0 is the thesis' hard switch, bit for bit
# ---------------------------------------------------------------------------


def thesis_switch(
    terms: LawTerms,
    model: Manipulator,
    motion: DesiredMotion,
    t: float,
    q: np.ndarray,
    qd: np.ndarray,
    integral: np.ndarray,
) -> np.ndarray:
    """The demanded efforts of the hard switch, written out as the law was before the blend.

    One run (q (5,)) or a batch (q (N, 5), stacked terms, model and motion).
    """
    x_d, xd_d, xdd_d, xddd_d = motion.evaluate(t)
    error = x_d - platform_pose(model, q)
    error[..., 2] = wrap_angle(float(error[2]) if q.ndim == 1 else error[..., 2])
    velocity_error = xd_d - platform_velocity(model, q, qd)
    u = command_acceleration(terms.gains, xdd_d, velocity_error, error, integral)
    modified = np.logical_and(terms.switching, singularity_distance(q) < terms.singularity_eps)

    def modified_efforts(rows):
        p, g = model, terms.gains
        if rows is not ...:
            p, g = model.take(rows), tuple(take(c, rows) for c in terms.gains)
        u_dot = command_jerk(
            g, xddd_d[rows], xdd_d[rows], u[rows], velocity_error[rows], error[rows]
        )
        return modified_law_efforts(p, q[rows], qd[rows], u[rows], u_dot)

    if q.ndim == 1:
        return modified_efforts(...) if modified else regular_law_efforts(model, q, qd, u)
    if not modified.any():
        return regular_law_efforts(model, q, qd, u)
    demanded = np.empty(u.shape)
    regular = ~modified
    if regular.any():
        demanded[regular] = regular_law_efforts(
            model.take(regular), q[regular], qd[regular], u[regular]
        )
    demanded[modified] = modified_efforts(modified)
    return demanded


def assert_every_step_is_the_hard_switch(
    terms: LawTerms,
    model: Manipulator,
    motion: DesiredMotion,
    series: list[TimeSeries],
    dt: float,
) -> int:
    """Each recorded step's efforts equal thesis_switch on its state exactly; modified steps."""
    batch = len(series) > 1
    stacked = {
        name: np.stack([getattr(s, name) for s in series], axis=1) if batch else getattr(s, name)
        for s in series[:1]
        for name in ("q", "qd", "efforts", "error", "mode")
    }
    integral = np.zeros(stacked["q"].shape[1:-1] + (3,))
    integrating = np.asarray(terms.integrating)[..., None]
    for k, t in enumerate(series[0].t):
        want = thesis_switch(terms, model, motion, t, stacked["q"][k], stacked["qd"][k], integral)
        np.testing.assert_array_equal(stacked["efforts"][k], want, err_msg=f"step {k}")
        integral = integral + np.where(integrating, stacked["error"][k] * dt, 0.0)
    assert set(np.unique(stacked["mode"])) <= {REGULAR, MODIFIED}
    return int(np.count_nonzero(stacked["mode"] == MODIFIED))


@pytest.mark.parametrize("sid", ["5", "12"])
def test_zero_width_is_the_hard_switch_at_every_step_of_one_run(sid: str) -> None:
    plant = load_manipulator()
    scenario = load_scenarios()[sid]
    assert scenario.controller.blend_width == 0.0
    model = scenario.controller_model(plant)
    series = simulate(scenario, plant, "zoh")
    terms = scenario.controller.law_terms()
    modified = assert_every_step_is_the_hard_switch(
        terms, model, scenario.motion(model), [series], scenario.dt
    )
    assert modified >= 10  # the neighbourhood was crossed


def test_zero_width_is_the_hard_switch_at_every_step_of_a_batch() -> None:
    plant = load_manipulator()
    scenarios = [load_scenarios()[sid] for sid in ("5", "12")]
    models = [s.controller_model(plant) for s in scenarios]
    series = simulate_batch(scenarios, plant, "zoh")
    modified = assert_every_step_is_the_hard_switch(
        LawTerms.stack([s.controller for s in scenarios]),
        ManipulatorParams.stack(models),
        DesiredMotion.stack([s.motion(m) for s, m in zip(scenarios, models)]),
        series,
        scenarios[0].dt,
    )
    assert modified >= 20


# ---------------------------------------------------------------------------
# The weight
# ---------------------------------------------------------------------------

EPS, WIDTH = 0.5 * DEG, 1.0 * DEG


def test_weight_is_one_below_eps_zero_beyond_the_band_and_the_cubic_between() -> None:
    s = np.linspace(0.0, 1.0, 11)
    inside = EPS + s * WIDTH
    np.testing.assert_allclose(
        blend_weight(inside, EPS, WIDTH), 1.0 - 3.0 * s**2 + 2.0 * s**3, rtol=0, atol=1e-14
    )
    assert blend_weight(0.0, EPS, WIDTH) == 1.0 and blend_weight(0.3 * EPS, EPS, WIDTH) == 1.0
    assert blend_weight(EPS + WIDTH, EPS, WIDTH) == 0.0 and blend_weight(0.5, EPS, WIDTH) == 0.0
    assert blend_weight(EPS + 0.5 * WIDTH, EPS, WIDTH) == pytest.approx(0.5, abs=1e-15)
    # One run (floats) and a batch (arrays, widths and eps per run, 0 among them) agree exactly.
    distance = np.array([0.0, 0.2, EPS, EPS + 1e-9, 0.9 * DEG, EPS + WIDTH, 0.5, EPS, 0.3 * DEG])
    eps = np.full(distance.shape, EPS)
    width = np.array([WIDTH] * 6 + [0.0, 0.0, 0.0])
    batch = blend_weight(distance, eps, width)
    single = [blend_weight(float(d), float(e), float(w)) for d, e, w in zip(distance, eps, width)]
    np.testing.assert_array_equal(batch, single)
    # Width 0 is the hard switch: the modified law strictly below eps, the regular from eps on.
    np.testing.assert_array_equal(batch[6:], [0.0, 0.0, 1.0])


@pytest.mark.parametrize("edge", [EPS, EPS + WIDTH], ids=["eps", "eps + width"])
def test_weight_and_its_derivative_are_continuous_at_both_edges(edge: float) -> None:
    value = blend_weight(edge, EPS, WIDTH)
    for h in (1e-3 * WIDTH, 1e-4 * WIDTH, 1e-5 * WIDTH):
        below, above = blend_weight(edge - h, EPS, WIDTH), blend_weight(edge + h, EPS, WIDTH)
        # Continuous: the weight moves by O(h^2) (the cubic's w' vanishes at the edges)...
        assert abs(below - value) <= 3.0 * (h / WIDTH) ** 2 + 1e-15
        assert abs(above - value) <= 3.0 * (h / WIDTH) ** 2 + 1e-15
        # ... so both one-sided difference quotients tend to the same derivative, 0.
        for quotient in ((value - below) / h, (above - value) / h):
            assert abs(quotient) <= 3.0 * h / WIDTH**2 + 1e-9
    # The quotients inside the band are not zero: the test would see a kink (a C0 ramp: 1 / W).
    inside = EPS + 0.5 * WIDTH
    h = 1e-6 * WIDTH
    slope = (blend_weight(inside + h, EPS, WIDTH) - blend_weight(inside - h, EPS, WIDTH)) / (2 * h)
    assert slope == pytest.approx(-1.5 / WIDTH, rel=1e-6)


def test_modes_of_the_band() -> None:
    assert switching_mode(True, 0.2 * DEG, EPS, WIDTH) == MODIFIED
    assert switching_mode(True, EPS, EPS, WIDTH) == BLENDED
    assert switching_mode(True, 1.2 * DEG, EPS, WIDTH) == BLENDED
    assert switching_mode(True, EPS + WIDTH, EPS, WIDTH) == REGULAR
    assert switching_mode(False, 0.2 * DEG, EPS, WIDTH) == REGULAR
    assert switching_mode(False, 1.2 * DEG, EPS, WIDTH) == REGULAR
    assert switching_mode(True, EPS, EPS, 0.0) == REGULAR  # the hard switch
    modes = switching_mode(
        np.array([True, True, True, False]),
        np.array([0.2, 1.2, 2.0, 0.2]) * DEG,
        np.full(4, EPS),
        np.full(4, WIDTH),
    )
    np.testing.assert_array_equal(modes, [MODIFIED, BLENDED, REGULAR, REGULAR])


# ---------------------------------------------------------------------------
# The blended efforts
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def motion() -> DesiredMotion:
    """Scenario 1's desired motion (the thesis' line, consistent), planned on the true model."""
    plant = load_manipulator()
    return load_scenarios()["1"].motion(plant)


def states_at(motion: DesiredMotion, low: float, high: float, seed: int):
    """(t, q, qd) on the approach to the crossing with distance in (low, high) [rad], perturbed.

    The desired state at t, then q and qd moved by ~1e-3 and projected onto the loop
    closure, so that the errors and the command's feedback terms are not zero.
    """
    plant = load_manipulator()
    rng = np.random.default_rng(seed)
    out = []
    for t in np.linspace(0.40, 0.62, 221):
        x_d, xd_d, *_ = motion.evaluate(float(t))
        q, qd = inverse_kinematics(plant, x_d, xd_d)
        q, qd = project_onto_loop_closure(
            plant, q + 1e-3 * rng.normal(size=5), qd + 1e-2 * rng.normal(size=5)
        )
        if low < singularity_distance(q) < high:
            out.append((float(t), q, qd))
    return out


def platform_acceleration(p: ManipulatorParams, q, qd, efforts) -> np.ndarray:
    """The platform acceleration xdd [m/s^2, m/s^2, rad/s^2] of the plant p under the efforts."""
    qdd, _ = forward_dynamics(p, q, qd, efforts)
    return gamma(p, q)[2:5] @ qdd + gamma_dot(p, q, qd)[2:5] @ qd


def test_blended_efforts_track_u_as_well_as_either_law_away_from_the_singularity(motion) -> None:
    """No modelling error, band 5..15 deg: xdd - u is the w-weighted mean of the laws' own."""
    plant = load_manipulator()
    blended = ControllerSettings(singularity_eps=5.0 * DEG, blend_width=10.0 * DEG)
    regular = ControllerSettings(switching=False)
    modified = ControllerSettings(singularity_eps=20.0 * DEG)
    states = states_at(motion, 5.5 * DEG, 14.5 * DEG, seed=15)
    assert len(states) >= 20
    worst_regular = 0.0
    for t, q, qd in states:
        outs = [switching_law(s, plant, motion, t, q, qd, np.zeros(3)) for s in (blended, regular)]
        out_b, out_r = outs
        out_m = switching_law(modified, plant, motion, t, q, qd, np.zeros(3))
        assert (out_b.mode, out_r.mode, out_m.mode) == (BLENDED, REGULAR, MODIFIED)
        u = command_acceleration(
            blended.gains(), motion.evaluate(t)[2], out_b.velocity_error, out_b.error, np.zeros(3)
        )
        w = blend_weight(out_b.distance, blended.singularity_eps, blended.blend_width)
        assert 0.0 < w < 1.0
        np.testing.assert_allclose(
            out_b.efforts, w * out_m.efforts + (1.0 - w) * out_r.efforts, rtol=1e-13, atol=1e-12
        )
        miss = {
            name: np.abs(platform_acceleration(plant, q, qd, out.efforts) - u).max()
            for name, out in (("blended", out_b), ("regular", out_r), ("modified", out_m))
        }
        worst_regular = max(worst_regular, miss["regular"])
        # The plant is affine in the efforts: the blend misses u by at most the worse law,
        # and (the regular law being exact) by about w times the modified law's miss.
        assert miss["blended"] <= max(miss["regular"], miss["modified"]) + 1e-9
        assert miss["blended"] == pytest.approx(w * miss["modified"], rel=1e-6, abs=1e-8)
    assert worst_regular < 1e-8  # Eq. 3.19 holds for the regular law (round-off only)


def test_efforts_are_c1_in_the_distance_at_both_edges_of_the_band(motion) -> None:
    """On desired states T(d) has no jump and no kink at eps and eps + width; the switch jumps."""
    plant = load_manipulator()
    settings = ControllerSettings(singularity_eps=EPS, blend_width=WIDTH)

    def efforts_at(law: ControllerSettings, distance: float) -> np.ndarray:
        lo, hi = 0.55, 0.6199  # d falls from ~4 deg to ~0 over the approach
        for _ in range(60):  # bisect the time at which the desired state has this distance
            mid = 0.5 * (lo + hi)
            x_d, xd_d, *_ = motion.evaluate(mid)
            q, _ = inverse_kinematics(plant, x_d, xd_d)
            lo, hi = (mid, hi) if singularity_distance(q) > distance else (lo, mid)
        x_d, xd_d, *_ = motion.evaluate(lo)
        q, qd = inverse_kinematics(plant, x_d, xd_d)
        return switching_law(law, plant, motion, lo, q, qd, np.zeros(3)).efforts

    h = 1e-4 * DEG
    for edge in (EPS, EPS + WIDTH):
        below, at, above = (efforts_at(settings, edge + k * h) for k in (-1, 0, 1))
        slope_below, slope_above = (at - below) / h, (above - at) / h  # [N.m, N per rad]
        # C1: the one-sided slopes agree to O(h) (a C0 ramp would differ by J / W, ~20 %).
        np.testing.assert_allclose(slope_above, slope_below, rtol=1e-2, atol=1e-6 / DEG)
        # and the change over 2h shrinks with h: no jump hides in it
        small = np.abs(efforts_at(settings, edge + 0.1 * h) - efforts_at(settings, edge - 0.1 * h))
        assert np.all(small <= 0.2 * np.abs(above - below) + 1e-12), edge
    hard = settings.with_changes(blend_width=0.0)
    jump = np.abs(efforts_at(hard, EPS + 0.1 * h) - efforts_at(hard, EPS - 0.1 * h)).max()
    assert jump > 0.3  # the thesis' switch jumps by the dropped lambda-dot terms, ~0.6 N here


# ---------------------------------------------------------------------------
# The goals on 5-blend and 8-blend (docs/blending.md)
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def goal_runs() -> dict[str, dict]:
    """The figures of 5, 8, 5-blend and 8-blend (zoh), one batch."""
    plant = load_manipulator()
    scenarios = load_scenarios()
    ids = ["5", "8", "5-blend", "8-blend"]
    runs = simulate_batch([scenarios[sid] for sid in ids], plant, "zoh")
    out = {}
    for sid, series in zip(ids, runs):
        sc = scenarios[sid]
        times = [c.t for c in sc.plan(sc.controller_model(plant)).crossings]
        out[sid] = compute_metrics(series, times)
    return out


@pytest.mark.parametrize("sid", ["5-blend", "8-blend"])
def test_blending_keeps_tables_2_to_6(goal_runs, sid: str) -> None:
    blended, hard = goal_runs[sid], goal_runs[sid.removesuffix("-blend")]
    assert (blended["t_onset"], blended["t_exit"]) == (hard["t_onset"], hard["t_exit"])
    assert blended["blended_steps"] >= 15 and hard["blended_steps"] == 0
    for key in ERROR_TABLES:
        ours, theirs = np.array(blended[key]), np.array(hard[key])
        change = np.abs(ours - theirs)
        # within 10 % of the hard switch's, or the absolute floor (mm, mm, deg)
        assert np.all((change <= 0.1 * np.abs(theirs)) | (change <= ERROR_TOLERANCE)), key
    peak, peak_hard = np.abs(blended["max_effort"]), np.abs(hard["max_effort"])
    assert np.all(np.abs(peak - peak_hard) <= 0.05 * peak_hard)  # measured: < 1e-4 relative


def test_5_blend_has_no_visible_jump(goal_runs) -> None:
    blended, hard = goal_runs["5-blend"], goal_runs["5"]
    ratio = np.array(blended["max_effort_step"]) / np.array(blended["ordinary_effort_step"])
    assert np.all(ratio <= 2.0), ratio  # measured 1.21, 1.60, 1.86
    hard_ratio = np.array(hard["max_effort_step"]) / np.array(hard["ordinary_effort_step"])
    assert np.all(hard_ratio >= 10.0), hard_ratio  # the thesis' switch: 10.8, 20.2, 18.5
    # the jumps of Tables 7-8 are steps like the others now (measured 0.27-0.53 N.m, N)
    for key in ("jump_onset", "jump_exit"):
        assert np.all(np.abs(blended[key]) <= 2.0 * np.array(hard["ordinary_effort_step"])), key


def test_8_blend_cuts_the_jump_to_a_quarter(goal_runs) -> None:
    """At eps = 1 deg, w0 = 50 rad/s the step goal (2x) is not met (docs/blending.md: why)."""
    blended, hard = goal_runs["8-blend"], goal_runs["8"]
    largest = np.array(blended["max_effort_step"])
    assert np.all(largest <= 0.3 * np.array(hard["max_effort_step"]))  # measured 0.23-0.25
    ratio = largest / np.array(blended["ordinary_effort_step"])
    assert np.all(ratio <= [3.0, 4.0, 5.0]), ratio  # measured 2.74, 3.62, 4.59
