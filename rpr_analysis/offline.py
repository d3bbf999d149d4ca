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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rpr_analysis.scenarios import Scenario
from rpr_control.law import ControlOutput, SampledController, switching_law
from rpr_plant.dynamics import forward_dynamics, rk4, rk4_step
from rpr_plant.model import ManipulatorParams, project_onto_loop_closure

SAMPLINGS: tuple[str, ...] = ("zoh", "continuous")

CSV_COLUMNS: tuple[str, ...] = (
    "t", "q1", "q2", "q3", "q4", "q5", "qd1", "qd2", "qd3", "qd4", "qd5",
    "T1", "F1", "F2", "ex", "ey", "eth", "mode")


@dataclass
class TimeSeries:
    """A closed-loop run sampled at the control steps.

    t (N,) [s]; q, qd (N, 5) [SI]; efforts, demanded (N, 3) [N.m, N, N]
    (applied, and before saturation); limited (N, 3) bool; error (N, 3)
    e = x_d - x [m, m, rad]; mode (N,) 0 regular / 1 modified; distance (N,)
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
                writer.writerow([repr(float(self.t[k])), *map(repr, self.q[k].tolist()),
                                 *map(repr, self.qd[k].tolist()), *map(repr, self.efforts[k].tolist()),
                                 *map(repr, self.error[k].tolist()), int(self.mode[k])])


class _Recorder:
    """Collects one row per step into preallocated arrays."""

    def __init__(self, rows: int) -> None:
        self.series = TimeSeries(t=np.zeros(rows), q=np.zeros((rows, 5)), qd=np.zeros((rows, 5)),
                                 efforts=np.zeros((rows, 3)), demanded=np.zeros((rows, 3)),
                                 limited=np.zeros((rows, 3), dtype=bool), error=np.zeros((rows, 3)),
                                 mode=np.zeros(rows, dtype=np.int8), distance=np.zeros(rows))

    def add(self, k: int, t: float, q: np.ndarray, qd: np.ndarray, out: ControlOutput) -> None:
        s = self.series
        s.t[k], s.q[k], s.qd[k] = t, q, qd
        s.efforts[k], s.demanded[k], s.limited[k] = out.efforts, out.demanded, out.limited
        s.error[k], s.mode[k], s.distance[k] = out.error, out.mode, out.distance


def simulate(scenario: Scenario, plant: ManipulatorParams, sampling: str = "zoh") -> TimeSeries:
    """Run one scenario closed loop; see the module docstring for the samplings."""
    if sampling not in SAMPLINGS:
        raise ValueError(f"sampling={sampling!r} is not one of {', '.join(SAMPLINGS)}")
    model = scenario.controller_model(plant)
    motion = scenario.motion(model)
    dt, steps = scenario.dt, scenario.steps
    q, qd = scenario.initial_state(plant)
    rec = _Recorder(steps + 1)
    if sampling == "zoh":
        controller = SampledController(scenario.controller, model, motion, dt)
        for k in range(steps + 1):
            t = k * dt
            out = controller.step(t, q, qd)
            rec.add(k, t, q, qd, out)
            if k < steps:
                q, qd = rk4_step(plant, q, qd, out.efforts, dt)
        return rec.series

    settings = scenario.controller
    pid = settings.controller_type == "PID"

    def closed_loop(t: float, y: np.ndarray) -> np.ndarray:
        out = switching_law(settings, model, motion, t, y[0:5], y[5:10], y[10:13])
        qdd, _ = forward_dynamics(plant, y[0:5], y[5:10], out.efforts)
        return np.concatenate((y[5:10], qdd, out.error if pid else np.zeros(3)))

    integral = np.zeros(3)
    for k in range(steps + 1):
        t = k * dt
        rec.add(k, t, q, qd, switching_law(settings, model, motion, t, q, qd, integral))
        if k < steps:
            y = rk4(closed_loop, t, np.concatenate((q, qd, integral)), dt)
            q, qd = project_onto_loop_closure(plant, y[0:5], y[5:10])
            integral = y[10:13]
    return rec.series
