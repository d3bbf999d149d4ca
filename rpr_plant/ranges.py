"""The accepted ranges of a run's step and duration and of the controller model's mass scale.

Defined once, here, for everything that takes them: the plant's and the
controller's parameter tables (:mod:`rpr_plant.plant_parameters`,
:mod:`rpr_control.controller_parameters`), :meth:`ManipulatorParams.scaled
<rpr_plant.model.ManipulatorParams.scaled>`, and the scenario checks of
:mod:`rpr_analysis.scenarios` (hence ``rpr-sim``, ``rpr-plan``, ``rpr-run``
and ``--sweep``), so that a scenario file accepts what the nodes accept.

* :data:`DT` -- [1e-5, 0.1] s: the RK4 step of the plant and the control
  period (one step for both nodes: commands are stamped with the state's
  step); scenario 1 with dt = 0.3 s or 0.5 s diverges at its second step.
* :data:`DURATION` -- [1e-5, 1e6] s.
* :data:`MASS_SCALE` -- (0, 10): controller model masses and inertias over
  the true ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["DT", "DURATION", "MASS_SCALE", "Range"]


@dataclass(frozen=True)
class Range:
    """An accepted range of a number: bounds, whether each is accepted, unit (may be '')."""

    low: float
    high: float
    unit: str
    low_included: bool = True
    high_included: bool = True

    def __str__(self) -> str:
        """The range as ``[1e-05, 0.1] s``."""
        left, right = "[" if self.low_included else "(", "]" if self.high_included else ")"
        return f"{left}{self.low:g}, {self.high:g}{right} {self.unit}".rstrip()

    def contains(self, value: object) -> bool:
        """Whether ``value`` is a finite number (not a bool) within the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        above = self.low <= value if self.low_included else self.low < value
        below = value <= self.high if self.high_included else value < self.high
        return math.isfinite(value) and above and below

    def check(self, name: str, value: object) -> float:
        """``value`` as a float if the range holds it, else ValueError naming it and the range."""
        if not self.contains(value):
            raise ValueError(f"{name}={value!r} is outside the accepted range {self}")
        return float(value)


DT = Range(1e-5, 0.1, "s")
"""The step of a run [s]: the plant's RK4 step and the controller's sampling period."""

DURATION = Range(1e-5, 1e6, "s")
"""The simulated duration of a run [s]."""

MASS_SCALE = Range(0.0, 10.0, "", low_included=False, high_included=False)
"""Controller model masses and inertias / the true ones."""
