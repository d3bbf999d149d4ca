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
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rpr_analysis.scenarios import Scenario
from rpr_control.law import ControlOutput, LawTerms, SampledController, switching_law
from rpr_control.trajectory import DesiredMotion
from rpr_plant.dynamics import forward_dynamics, rk4, rk4_step
from rpr_plant.model import Manipulator, ManipulatorParams, project_onto_loop_closure

__all__ = ["CSV_COLUMNS", "SAMPLINGS", "TimeSeries", "simulate", "simulate_batch"]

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

    t (N,) [s]; q, qd (N, 5) [SI]; efforts, demanded (N, 3) [N.m, N, N]
    (applied, and before saturation); limited (N, 3) bool; error (N, 3)
    e = x_d - x [m, m, rad]; mode (N,) 0 regular / 1 modified / 2 blended; distance (N,)
    to the singularity [rad].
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
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(CSV_COLUMNS)
            for k in range(len(self.t)):
                writer.writerow(
                    [
                        repr(float(self.t[k])),
                        *map(repr, self.q[k].tolist()),
                        *map(repr, self.qd[k].tolist()),
                        *map(repr, self.efforts[k].tolist()),
                        *map(repr, self.error[k].tolist()),
                        int(self.mode[k]),
                    ]
                )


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
) -> _Recorder:
    """The closed loop for one run (q (5,)) or N runs at once (q (N, 5), stacked inputs).

    ``dt`` [s]; ``steps`` control steps after t = 0, recorded at t_k = k dt.
    """
    rec = _Recorder(steps + 1, q.shape[:-1])
    if sampling == "zoh":
        controller = SampledController(terms, model, motion, dt, np.zeros(q.shape[:-1] + (3,)))
        for k in range(steps + 1):
            t = k * dt
            out = controller.step(t, q, qd)
            rec.add(k, t, q, qd, out)
            if k < steps:
                q, qd = rk4_step(plant, q, qd, out.efforts, dt)
        return rec

    integrating = np.asarray(terms.integrating)[..., None]

    def closed_loop(t: float, y: np.ndarray) -> np.ndarray:
        out = switching_law(terms, model, motion, t, y[..., 0:5], y[..., 5:10], y[..., 10:13])
        qdd, _ = forward_dynamics(plant, y[..., 0:5], y[..., 5:10], out.efforts)
        return np.concatenate((y[..., 5:10], qdd, np.where(integrating, out.error, 0.0)), axis=-1)

    integral = np.zeros(q.shape[:-1] + (3,))
    for k in range(steps + 1):
        t = k * dt
        rec.add(k, t, q, qd, switching_law(terms, model, motion, t, q, qd, integral))
        if k < steps:
            y = rk4(closed_loop, t, np.concatenate((q, qd, integral), axis=-1), dt)
            q, qd = project_onto_loop_closure(plant, y[..., 0:5], y[..., 5:10])
            integral = y[..., 10:13]
    return rec


def _check_sampling(sampling: str) -> None:
    """ValueError naming ``sampling`` and the accepted values unless it is in :data:`SAMPLINGS`."""
    if sampling not in SAMPLINGS:
        raise ValueError(f"sampling={sampling!r} is not one of {', '.join(SAMPLINGS)}")


def simulate(scenario: Scenario, plant: ManipulatorParams, sampling: str = "zoh") -> TimeSeries:
    """Run one scenario closed loop; see the module docstring for the samplings.

    Parameters
    ----------
    scenario : Scenario
        Settings, motion, initial state, dt and duration.
    plant : ManipulatorParams
        The true manipulator (the controller's model is derived from it by the scenario).
    sampling : {"zoh", "continuous"}

    Returns
    -------
    TimeSeries
        One row per control step t_k = k dt, k = 0 .. steps.
    """
    _check_sampling(sampling)
    model = scenario.controller_model(plant)
    q, qd = scenario.initial_state(plant)
    return _closed_loop(
        scenario.controller.law_terms(),
        model,
        scenario.motion(model),
        plant,
        q,
        qd,
        scenario.dt,
        scenario.steps,
        sampling,
    ).series()


def simulate_batch(
    scenarios: Sequence[Scenario], plant: ManipulatorParams, sampling: str = "zoh"
) -> list[TimeSeries]:
    """Run N scenarios at once, as arrays with a leading batch axis; one series per scenario.

    The same code as :func:`simulate`, evaluated on stacked states, settings,
    controller models (:class:`~rpr_plant.model.ManipulatorBatch`) and desired
    motions; the scenarios must share dt and duration (ValueError otherwise).
    Equals N calls of :func:`simulate` to round-off.
    """
    _check_sampling(sampling)
    timing = {(s.dt, s.steps) for s in scenarios}
    if len(timing) != 1:
        raise ValueError(
            f"scenarios with different dt / duration cannot run in one batch: {sorted(timing)}"
        )
    ((dt, steps),) = timing
    models = [s.controller_model(plant) for s in scenarios]
    states = [s.initial_state(plant) for s in scenarios]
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
    )
    return [rec.series(i) for i in range(len(scenarios))]
