"""The offline engine: plant and switching controller in one process, no ROS.

The plant always integrates the true model (RK4, fixed step); the controller
uses its own model (scaled in the modelling-error scenarios).  Two samplings:

* ``zoh`` -- the law is evaluated once per step on the state at t_k and its
  efforts are held over [t_k, t_k + dt] (what the ROS nodes do); the PID
  integral advances by the rectangle rule;
* ``continuous`` -- the law is re-evaluated at every RK4 stage and the PID
  integral is a state of the integrator (what the thesis' Simulink model did).

Each run yields a :class:`TimeSeries` with one row per control step
t_k = k dt, k = 0..N, the efforts being those applied over the step that
starts at t_k (at the last row: what the law asks for there).

An :class:`Uncertainty` adds what a real loop has and the thesis' runs had
not (only with ``zoh``, except the model factors):

* measurement noise (:mod:`rpr_plant.sensors`): the controller sees the true
  state plus seeded Gaussian noise; the series keeps the TRUE state, and its
  error and distance are those of the true state too (the mode is the law's,
  decided on the measured one);
* a command delay of k control steps: the efforts applied over [t_j, t_j +
  dt] are those the law computed at t_{j-k}, zero before the first one
  arrives (a pure transport delay of k dt).  The series' efforts, demanded
  and limited are the applied command's.  The ROS nodes have no such
  setting: in the realtime mode the delay is the loop's own (the command of
  a state is applied from the step its arrival falls in);
* parameter error: the controller's model (the scenario's, scaled by its
  ``mass_scale``) with each of
  :data:`~rpr_plant.model.MODEL_ERROR_PARAMETERS` multiplied by its own factor.

With no uncertainty (None, or every value zero and no factors) a run is
bit for bit the run without one.

Every integrated state is checked as the plant node checks it
(:mod:`rpr_plant.divergence`): the first one that is not finite, has a leg
length <= 0 or breaks the loop closure stops the runs with a
:class:`RunFailure` naming the scenario, the step, the state and the likely
cause, as does a law that fails; the arithmetic of a diverging step raises
no RuntimeWarnings.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rpr_analysis.scenarios import Scenario
from rpr_control.law import (
    REGULAR,
    ControlOutput,
    LawTerms,
    SampledController,
    switching_law,
    switching_mode,
    wrap_angle,
)
from rpr_control.trajectory import DesiredMotion
from rpr_plant.divergence import divergence_report, state_fault, unphysical_states
from rpr_plant.dynamics import forward_dynamics, rk4, rk4_step
from rpr_plant.model import (
    Manipulator,
    ManipulatorParams,
    platform_pose,
    project_onto_loop_closure,
    singularity_distance,
)
from rpr_plant.sensors import MEASURED_VALUES, MeasurementNoise, check_noise_std

__all__ = [
    "CSV_COLUMNS",
    "SAMPLINGS",
    "RunFailure",
    "TimeSeries",
    "Uncertainty",
    "controller_model",
    "simulate",
    "simulate_batch",
    "write_series_csv",
]

SAMPLINGS: tuple[str, ...] = ("zoh", "continuous")

CSV_COLUMNS: tuple[str, ...] = (
    "t",
    "q1",
    "q2",
    "q3",
    "q4",
    "q5",
    "qd1",
    "qd2",
    "qd3",
    "qd4",
    "qd5",
    "T1",
    "F1",
    "F2",
    "ex",
    "ey",
    "eth",
    "mode",
)


@dataclass
class TimeSeries:
    """A closed-loop run sampled at the control steps.

    t (N,) [s]; q, qd (N, 5) [SI], the plant's true state; efforts, demanded
    (N, 3) [N.m, N, N] (applied, and before saturation); limited (N, 3)
    bool; error (N, 3) e = x_d - x of the true pose [m, m, rad]; mode (N,)
    0 regular / 1 modified / 2 blended; distance (N,) of the true state to
    the singularity [rad].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    efforts: np.ndarray
    demanded: np.ndarray
    limited: np.ndarray
    error: np.ndarray
    mode: np.ndarray
    distance: np.ndarray

    def write_csv(self, path: Path) -> None:
        """One row per control step with :data:`CSV_COLUMNS` (SI units)."""
        write_series_csv(path, CSV_COLUMNS, self)


def write_series_csv(path: Path, columns: Sequence[str], series: TimeSeries) -> None:
    """``columns``, then per control step t, q, qd, the efforts, the error and the mode.

    ``series``: a :class:`TimeSeries`, or any series with those arrays (a mechanism's); every
    number written as Python's repr (round-trip exact).
    """
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for k in range(len(series.t)):
            writer.writerow(
                [
                    repr(float(series.t[k])),
                    *map(repr, series.q[k].tolist()),
                    *map(repr, series.qd[k].tolist()),
                    *map(repr, series.efforts[k].tolist()),
                    *map(repr, series.error[k].tolist()),
                    int(series.mode[k]),
                ]
            )


@dataclass(frozen=True)
class Uncertainty:
    """What one run's loop gets wrong (see the module docstring); the defaults: nothing.

    ``noise_std`` (10,): standard deviations of the measured theta1 zeta1
    theta2 zeta2 theta3 [rad, m, rad, m, rad], then of their rates [per s];
    ``noise_seed`` (int >= 0) seeds the run's own generator;
    ``delay_steps`` (int >= 0) the command delay in control steps (``zoh``
    only); ``model_factors`` one factor > 0 per
    :data:`~rpr_plant.model.MODEL_ERROR_PARAMETERS`, multiplying the
    controller's model, or None for none.  Invalid values raise ValueError
    naming the value.
    """

    noise_std: tuple[float, ...] = (0.0,) * MEASURED_VALUES
    noise_seed: int = 0
    delay_steps: int = 0
    model_factors: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise_std", tuple(check_noise_std(self.noise_std).tolist()))
        MeasurementNoise(self.noise_std, self.noise_seed)  # validates the seed
        if isinstance(self.delay_steps, bool) or not (
            isinstance(self.delay_steps, (int, np.integer)) and self.delay_steps >= 0
        ):
            raise ValueError(f"delay_steps={self.delay_steps!r} must be an integer >= 0")
        if self.model_factors is not None:
            factors = tuple(self.model_factors)
            ManipulatorParams().with_factors(factors)  # validates them
            object.__setattr__(self, "model_factors", factors)

    @property
    def noisy(self) -> bool:
        """Whether the measurement has noise."""
        return any(s > 0.0 for s in self.noise_std)


def controller_model(
    scenario: Scenario, plant: ManipulatorParams, uncertainty: Uncertainty | None = None
) -> ManipulatorParams:
    """The controller's model of a run: the scenario's, times the uncertainty's model factors.

    Plan the run's desired motion (and its crossing times) with it:
    ``scenario.plan(controller_model(scenario, plant, uncertainty))``.
    """
    model = scenario.controller_model(plant)
    if uncertainty is None or uncertainty.model_factors is None:
        return model
    return model.with_factors(uncertainty.model_factors)


class RunFailure(ArithmeticError):
    """A run that cannot go on: its state is not physical, or its law failed, at some step.

    ``run`` is the run's index in its batch (``()`` unbatched, None when the
    failing law does not say which run); the message says the rest.
    """

    def __init__(self, message: str, run: tuple[int, ...] | None) -> None:
        super().__init__(message)
        self.run = run


def _check_states(
    plant: ManipulatorParams, q: np.ndarray, qd: np.ndarray, efforts: np.ndarray, k: int, dt: float
) -> None:
    """RunFailure for the first run whose state q, qd (..., 5) of step k is not physical."""
    bad = unphysical_states(plant, q, qd)
    if bad.any():
        run = tuple(int(i) for i in np.argwhere(bad)[0])
        fault = state_fault(plant, q[run], qd[run])
        raise RunFailure(divergence_report(k, dt, fault, efforts[run]), run)


def _named(failure: RunFailure, scenarios: Sequence[Scenario]) -> RunFailure:
    """``failure`` with the scenario it happened in (or those it may have) named first."""
    ids = [scenarios[failure.run[0]].id] if failure.run else [s.id for s in scenarios]
    named = f"scenario {ids[0]}" if len(ids) == 1 else f"one of scenarios {', '.join(ids)}"
    return RunFailure(f"{named}: {failure}", failure.run)


def _law_failure(
    exc: Exception, k: int, dt: float, terms: LawTerms, q: np.ndarray, qd: np.ndarray
) -> RunFailure:
    """The RunFailure of a law that raised ``exc`` at step k on q, qd (..., 5).

    For a single run in the modified law's range, the likely cause: that law
    (Eq. 4.224) holds near the singularity only, and at rest its system
    (Eq. 4.109, H = 0 at qd = 0) is singular.
    """
    message = f"the control law failed at step {k} (t = {k * dt:.6g} s): {exc}"
    if q.size == 5:
        distance = float(singularity_distance(q.reshape(5)))
        eps, width = (float(np.ravel(v)[0]) for v in (terms.singularity_eps, terms.blend_width))
        if switching_mode(bool(np.ravel(terms.switching)[0]), distance, eps, width) != REGULAR:
            at_rest = ", with the platform at rest (H of Eq. 4.109 is 0)" if not qd.any() else ""
            message += (
                f"; likely cause: the modified law (Eq. 4.224) runs {np.degrees(distance):.3g} "
                f"deg from the singularity (singularity_eps = {np.degrees(eps):.3g} deg)"
                f"{at_rest}, where it does not hold; a smaller eps_deg keeps it near the "
                "singularity"
            )
    return RunFailure(message, None if q.size > 5 else ())


class _Recorder:
    """Collects one row per step into preallocated arrays of shape (steps, *batch, ...)."""

    def __init__(self, rows: int, batch: tuple[int, ...]) -> None:
        self.t = np.zeros(rows)
        self.q, self.qd = np.zeros((rows, *batch, 5)), np.zeros((rows, *batch, 5))
        self.efforts, self.demanded = np.zeros((rows, *batch, 3)), np.zeros((rows, *batch, 3))
        self.limited = np.zeros((rows, *batch, 3), dtype=bool)
        self.error = np.zeros((rows, *batch, 3))
        self.mode = np.zeros((rows, *batch), dtype=np.int8)
        self.distance = np.zeros((rows, *batch))

    def add(self, k: int, t: float, q: np.ndarray, qd: np.ndarray, out: ControlOutput) -> None:
        self.t[k], self.q[k], self.qd[k] = t, q, qd
        self.efforts[k], self.demanded[k], self.limited[k] = out.efforts, out.demanded, out.limited
        self.error[k], self.mode[k], self.distance[k] = out.error, out.mode, out.distance

    def series(self, *run: int) -> TimeSeries:
        """The time series of one run (no index: the unbatched run)."""
        return TimeSeries(
            t=self.t.copy(),
            q=self.q[:, *run],
            qd=self.qd[:, *run],
            efforts=self.efforts[:, *run],
            demanded=self.demanded[:, *run],
            limited=self.limited[:, *run],
            error=self.error[:, *run],
            mode=self.mode[:, *run],
            distance=self.distance[:, *run],
        )


class _CommandDelay:
    """The commands a plant applies ``delays`` (*batch) ints >= 0 steps after the law made them.

    A ring of the law's last max(delays) + 1 outputs; before a run's first
    command arrives its plant gets zero efforts (none demanded, none limited).
    """

    def __init__(self, delays: np.ndarray, batch: tuple[int, ...]) -> None:
        self.delays = delays
        self.size = int(delays.max()) + 1
        self.efforts = np.zeros((self.size, *batch, 3))
        self.demanded = np.zeros((self.size, *batch, 3))
        self.limited = np.zeros((self.size, *batch, 3), dtype=bool)
        self.runs = tuple(np.indices(batch))
        self.k = 0

    def push(self, out: ControlOutput) -> ControlOutput:
        """``out``, made at the next step, with the command applied at that step instead."""
        slot = self.k % self.size
        self.efforts[slot], self.demanded[slot], self.limited[slot] = (
            out.efforts,
            out.demanded,
            out.limited,
        )
        rows = ((self.k - self.delays) % self.size, *self.runs)
        self.k += 1
        return replace(
            out,
            efforts=self.efforts[rows],
            demanded=self.demanded[rows],
            limited=self.limited[rows],
        )


def _true_tracking(out: ControlOutput, plant: ManipulatorParams, q: np.ndarray) -> ControlOutput:
    """``out`` (the law on a measured state) with the error and distance of the true ``q``.

    e = x_d - x(q) [m, m, rad], the angle wrapped, as
    :func:`~rpr_control.law.switching_law` computes it but on the true pose;
    the singularity distance of q [rad].
    """
    error = out.x_d - platform_pose(plant, q)
    error[..., 2] = wrap_angle(error[..., 2])
    return replace(out, error=error, distance=singularity_distance(q))


def _closed_loop(
    terms: LawTerms,
    model: Manipulator,
    motion: DesiredMotion,
    plant: ManipulatorParams,
    q: np.ndarray,
    qd: np.ndarray,
    dt: float,
    steps: int,
    sampling: str,
    noise: MeasurementNoise,
    delays: np.ndarray,
) -> _Recorder:
    """The closed loop for one run (q (5,)) or N runs at once (q (N, 5), stacked inputs).

    ``dt`` [s]; ``steps`` control steps after t = 0, recorded at t_k = k dt;
    ``noise`` the measurement's and ``delays`` (shape of the batch) the
    command delays [steps] (``zoh`` only: the caller checks).
    """
    rec = _Recorder(steps + 1, q.shape[:-1])
    if sampling == "zoh":
        controller = SampledController(terms, model, motion, dt, np.zeros(q.shape[:-1] + (3,)))
        delay = _CommandDelay(delays, q.shape[:-1]) if np.any(delays) else None
        with np.errstate(all="ignore"):  # every state is checked instead
            for k in range(steps + 1):
                t = k * dt
                try:
                    if noise.active:
                        out = _true_tracking(controller.step(t, *noise.measure(q, qd)), plant, q)
                    else:
                        out = controller.step(t, q, qd)
                except np.linalg.LinAlgError as exc:
                    raise _law_failure(exc, k, dt, terms, q, qd) from None
                if delay is not None:
                    out = delay.push(out)
                rec.add(k, t, q, qd, out)
                if k < steps:
                    q, qd = rk4_step(plant, q, qd, out.efforts, dt)
                    _check_states(plant, q, qd, out.efforts, k + 1, dt)
        return rec

    integrating = np.asarray(terms.integrating)[..., None]

    def closed_loop(t: float, y: np.ndarray) -> np.ndarray:
        out = switching_law(terms, model, motion, t, y[..., 0:5], y[..., 5:10], y[..., 10:13])
        qdd, _ = forward_dynamics(plant, y[..., 0:5], y[..., 5:10], out.efforts)
        return np.concatenate((y[..., 5:10], qdd, np.where(integrating, out.error, 0.0)), axis=-1)

    integral = np.zeros(q.shape[:-1] + (3,))
    with np.errstate(all="ignore"):  # every state is checked instead
        for k in range(steps + 1):
            t = k * dt
            try:
                out = switching_law(terms, model, motion, t, q, qd, integral)
                rec.add(k, t, q, qd, out)
                if k < steps:
                    y = rk4(closed_loop, t, np.concatenate((q, qd, integral), axis=-1), dt)
            except np.linalg.LinAlgError as exc:
                raise _law_failure(exc, k, dt, terms, q, qd) from None
            if k < steps:
                q, qd = project_onto_loop_closure(plant, y[..., 0:5], y[..., 5:10])
                _check_states(plant, q, qd, out.efforts, k + 1, dt)
                integral = y[..., 10:13]
    return rec


def _check_sampling(sampling: str, uncertainties: Sequence[Uncertainty]) -> None:
    """ValueError naming ``sampling`` unless it is in :data:`SAMPLINGS` and fits the uncertainties.

    Noise and delay need ``zoh`` (the continuous law has no sampled measurement or command).
    """
    if sampling not in SAMPLINGS:
        raise ValueError(f"sampling={sampling!r} is not one of {', '.join(SAMPLINGS)}")
    if sampling != "zoh" and any(u.noisy or u.delay_steps for u in uncertainties):
        raise ValueError(
            f"sampling={sampling!r} takes no measurement noise or command delay; use zoh"
        )


def simulate(
    scenario: Scenario,
    plant: ManipulatorParams,
    sampling: str = "zoh",
    uncertainty: Uncertainty | None = None,
) -> TimeSeries:
    """Run one scenario closed loop; see the module docstring for the samplings.

    Parameters
    ----------
    scenario : Scenario
        Settings, motion, initial state, dt and duration.
    plant : ManipulatorParams
        The true manipulator (the controller's model is derived from it by the scenario).
    sampling : {"zoh", "continuous"}
    uncertainty : Uncertainty, optional
        Measurement noise, command delay and model factors (default: none).

    Returns
    -------
    TimeSeries
        One row per control step t_k = k dt, k = 0 .. steps.

    Raises
    ------
    RunFailure
        Its state is not physical, or its law failed: the message names the scenario first.
    """
    u = Uncertainty() if uncertainty is None else uncertainty
    _check_sampling(sampling, [u])
    model = controller_model(scenario, plant, u)
    q, qd = scenario.initial_state(plant)
    try:
        rec = _closed_loop(
            scenario.controller.law_terms(),
            model,
            scenario.motion(model),
            plant,
            q,
            qd,
            scenario.dt,
            scenario.steps,
            sampling,
            MeasurementNoise(u.noise_std, u.noise_seed),
            np.array(u.delay_steps),
        )
    except RunFailure as failure:
        raise _named(failure, [scenario]) from None
    return rec.series()


def simulate_batch(
    scenarios: Sequence[Scenario],
    plant: ManipulatorParams,
    sampling: str = "zoh",
    uncertainties: Sequence[Uncertainty] | None = None,
) -> list[TimeSeries]:
    """Run N scenarios at once, as arrays with a leading batch axis; one series per scenario.

    The same code as :func:`simulate`, evaluated on stacked states, settings,
    controller models (:class:`~rpr_plant.model.ManipulatorBatch`) and desired
    motions; the scenarios must share dt and duration (ValueError otherwise).
    ``uncertainties``: one per scenario (None: none), each run drawing its
    noise from its own seed.  Equals N calls of :func:`simulate` to round-off.

    One scenario (N = 1) runs as one state, by :func:`simulate`, not as a batch of one: the
    same equations on floats (:mod:`rpr_plant.arrays`), several times faster than on arrays
    of one element; a batch's last bits may differ from it (numpy's array kernels round
    some functions differently from :mod:`math`), so a caller that needs a run's figures
    to be those of any batch runs it among copies.

    Raises
    ------
    RunFailure
        A run's state is not physical, or a law failed: the message names the scenario first.
    ValueError
        Scenarios of different timing, or one with a ``mechanism``.
    """
    runs = [Uncertainty()] * len(scenarios) if uncertainties is None else list(uncertainties)
    if len(runs) != len(scenarios):
        raise ValueError(f"{len(runs)} uncertainties for {len(scenarios)} scenarios")
    _check_sampling(sampling, runs)
    engine = [s.id for s in scenarios if s.mechanism is not None]
    if engine:
        raise ValueError(
            f"scenario {engine[0]} runs a mechanism through the engine "
            "(rpr_analysis.mechanism_offline), not the hand-derived 2-RPR"
        )
    timing = {(s.dt, s.steps) for s in scenarios}
    if len(timing) != 1:
        raise ValueError(
            f"scenarios with different dt / duration cannot run in one batch: {sorted(timing)}"
        )
    ((dt, steps),) = timing
    if len(scenarios) == 1:
        return [simulate(scenarios[0], plant, sampling, runs[0])]
    models = [controller_model(s, plant, u) for s, u in zip(scenarios, runs)]
    states = [s.initial_state(plant) for s in scenarios]
    try:
        rec = _closed_loop(
            LawTerms.stack([s.controller for s in scenarios]),
            ManipulatorParams.stack(models),
            DesiredMotion.stack([s.motion(m) for s, m in zip(scenarios, models)]),
            plant,
            np.array([q for q, _ in states]),
            np.array([qd for _, qd in states]),
            dt,
            steps,
            sampling,
            MeasurementNoise(np.array([u.noise_std for u in runs]), [u.noise_seed for u in runs]),
            np.array([u.delay_steps for u in runs]),
        )
    except RunFailure as failure:
        raise _named(failure, scenarios) from None
    return [rec.series(i) for i in range(len(scenarios))]
