"""Whether a simulated state is one of the manipulator's: finite, legs > 0, the loop closed.

A diverging closed loop (gains too high for the step, a law evaluated where
it does not hold, no effort holding the platform up) drives the state to
huge or non-finite values within a few steps; integrating on would give
NaN efforts, NaN messages and numpy's RuntimeWarnings.  The plant
(:mod:`rpr_plant.stepping`) and the offline engine
(:mod:`rpr_analysis.offline`) check every state they integrate with
:func:`unphysical_states` and stop at the first one that fails, with the
one line of :func:`divergence_report`.

A state is physical when q and qd are finite, both leg lengths zeta1 and
zeta2 are > 0 m, and the loop closure (Eqs. 4.1-4.2) holds to
:data:`LOOP_CLOSURE_DRIFT`: every integrated state is projected onto it
in closed form (:func:`~rpr_plant.model.project_onto_loop_closure`), so it
fails only where round-off on a state of huge magnitude breaks the
projection itself.

numpy only; one state (5,) or a batch (..., 5).
"""

from __future__ import annotations

import numpy as np

from rpr_plant.model import JointVector, Manipulator, ManipulatorParams, loop_closure

__all__ = ["LOOP_CLOSURE_DRIFT", "divergence_report", "state_fault", "unphysical_states"]

LOOP_CLOSURE_DRIFT = 1e-6
"""Largest |phi| [m] (Eqs. 4.1-4.2) of a physical state; a projected one is at ~1e-15 m."""


def unphysical_states(p: Manipulator, q: JointVector, qd: JointVector) -> np.ndarray:
    """Which states are not physical (see the module docstring), shape (...) bool.

    Parameters
    ----------
    q, qd : JointVector, shape (..., 5)
        Joint positions [rad, m, rad, m, rad] and rates.
    """
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    with np.errstate(all="ignore"):
        finite = np.all(np.isfinite(q), axis=-1) & np.all(np.isfinite(qd), axis=-1)
        legs = (q[..., 1] > 0.0) & (q[..., 3] > 0.0)
        closed = np.all(np.abs(loop_closure(p, q)) <= LOOP_CLOSURE_DRIFT, axis=-1)
    return ~(finite & legs & closed)


def state_fault(p: ManipulatorParams, q: JointVector, qd: JointVector) -> str | None:
    """What makes one state q, qd (5,) unphysical, in words naming it; None if it is physical."""
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    state = f"q = [{', '.join(f'{v:.4g}' for v in q)}], qd = [{', '.join(f'{v:.4g}' for v in qd)}]"
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        return f"the state is not finite ({state})"
    short = [f"zeta{i} = {q[j]:.4g} m" for i, j in ((1, 1), (2, 3)) if not q[j] > 0.0]
    if short:
        return f"leg length {' and '.join(short)} <= 0 ({state})"
    with np.errstate(all="ignore"):
        drift = float(np.max(np.abs(loop_closure(p, q))))
    if not drift <= LOOP_CLOSURE_DRIFT:
        return (
            f"the loop closure is broken by {drift:.3g} m > {LOOP_CLOSURE_DRIFT:g} m "
            f"(a state of that size is beyond round-off; {state})"
        )
    return None


def divergence_report(step: int, dt: float, fault: str, efforts: JointVector) -> str:
    """One line: the step k whose state is unphysical, ``fault``, the efforts, the likely cause.

    ``dt`` [s] the step; ``efforts`` (3,) [N.m, N, N] those held over the step before.
    """
    shown = ", ".join(f"{v:.4g}" for v in np.asarray(efforts, dtype=float))
    return (
        f"the simulation diverged at step {step} (t = {step * dt:.6g} s): {fault}, after "
        f"efforts [{shown}] over the step before; likely cause: {_effort_cause(efforts)}"
    )


def _effort_cause(efforts: JointVector) -> str:
    """The likely cause of a divergence under the efforts (3,) [N.m, N, N] held over the step."""
    efforts = np.asarray(efforts, dtype=float)
    if not np.any(efforts):
        return (
            "zero efforts held: nothing carries the platform (the controller's law failed "
            "and holds zeros, or the watchdog applied zero_effort)"
        )
    return (
        f"the closed loop diverged under efforts up to {np.max(np.abs(efforts)):.3g}: gains too "
        "high for the step dt, or a law used where it does not hold (singularity_eps too wide)"
    )
