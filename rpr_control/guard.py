"""The guard rail of the controller node: a failed evaluation holds the last finite efforts; no ROS.

:class:`GuardedController` runs a :class:`~rpr_control.law.SampledController`
and answers every state with an :class:`Answer`: the efforts to apply, the
desired pose and tracking error, and the values and level of the
controller's diagnostic (:class:`~rpr_interfaces.contract.ControllerStatus`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rpr_control.law import SampledController, saturate, switching_mode
from rpr_interfaces.contract import ERROR, OK, WARN, ControllerStatus
from rpr_plant.model import singularity_distance

__all__ = ["Answer", "GuardedController"]


@dataclass(frozen=True)
class Answer:
    """The controller's answer to one state.

    efforts: applied [T1 N.m, F1 N, F2 N] (3,); x_d: desired pose and error =
    x_d - x [m, m, rad] (3,) each, nan where the law failed; status: the
    values of the controller's diagnostic; level: its diagnostic level (OK,
    WARN if an effort was limited, ERROR if the efforts are held); failure:
    why they are held (None: the law's own efforts).
    """

    efforts: np.ndarray
    x_d: np.ndarray
    error: np.ndarray
    status: ControllerStatus
    level: bytes
    failure: str | None


class GuardedController:
    """A SampledController behind the guard rail of the controller node.

    An evaluation that raises ArithmeticError / ValueError or gives a
    non-finite effort is counted (``nonfinite_count``) and answered with the
    last finite applied efforts (zeros before any), clipped to the limits in
    force if saturation is on.

    Parameters
    ----------
    sampled
        The law at its sampling period; its settings may be swapped while it runs.
    """

    def __init__(self, sampled: SampledController) -> None:
        self.sampled = sampled
        self.last_efforts = np.zeros(3)
        self.nonfinite_count = 0

    def answer(self, t: float, q: np.ndarray, qd: np.ndarray) -> Answer:
        """The answer to the state q, qd (5,) [rad, m] and [rad/s, m/s] measured at t [s]."""
        settings = self.sampled.settings
        try:
            with np.errstate(all="ignore"):
                out = self.sampled.step(t, q, qd)
        except (ArithmeticError, ValueError) as exc:
            out, failure = None, f"the control law failed ({exc})"
        else:
            finite = np.all(np.isfinite(out.efforts))
            failure = None if finite else f"non-finite efforts {out.efforts.tolist()}"
        if failure is None:
            self.last_efforts = out.efforts
            efforts, limited = out.efforts, out.limited
            level = WARN if limited.any() else OK
        else:
            self.nonfinite_count += 1
            efforts, limited = self.last_efforts, np.zeros(3, dtype=bool)
            if settings.saturate:
                efforts, limited = saturate(self.last_efforts, settings.effort_limits)
            level = ERROR
        if out is not None:
            mode, distance, demanded, x_d, error = (
                out.mode,
                out.distance,
                out.demanded,
                out.x_d,
                out.error,
            )
        else:
            distance = singularity_distance(q)
            mode = switching_mode(
                settings.switching, distance, settings.singularity_eps, settings.blend_width
            )
            demanded = x_d = error = np.full(3, math.nan)
        status = ControllerStatus(
            int(mode),
            float(distance),
            tuple(bool(v) for v in limited),
            tuple(float(v) for v in demanded),
            self.nonfinite_count,
        )
        return Answer(efforts, x_d, error, status, level, failure)
