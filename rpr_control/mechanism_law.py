"""The switching inverse-dynamics law of :mod:`rpr_control.law` for any mechanism.

The same law -- the regular law (Eq. 3.18) outside the neighbourhood of the drive
singularity, the modified law (Eq. 3.41) inside it, blended over the band above it
(:func:`~rpr_control.law.blend_weight`), the efforts saturated per actuated joint -- on a
:class:`~rpr_mechanism.compiled.CompiledMechanism`, the controller's own model.  The task
error e = x_d - x is taken in the mechanism's task coordinates (``task``: the effector's
position and, if listed, its yaw, wrapped to [-pi, pi]); the command acceleration u
(Eq. 3.17 / 4.236) and jerk u-dot, the blend and the saturation are
:mod:`rpr_control.law`'s own functions.

The desired motion is a :class:`~rpr_control.trajectory.DesiredMotion`, whose pose has the
columns (x, y, theta3); :func:`rpr_control.mechanism_paths.task_columns` selects the task's.
The singularity distance and ``singularity_eps`` / ``blend_width`` are in radians for a
mechanism with a ``singularity_angle``, unitless otherwise
(:func:`rpr_mechanism.mechanism.singularity_distance`).

One run (q (m,), one model, :class:`~rpr_control.law.ControllerSettings` or
:class:`~rpr_control.law.LawTerms`) or N at once (q (N, m); a model of parameters (N, P) from
:meth:`~rpr_mechanism.mechanism.Mechanism.stack`, or one for all; :meth:`LawTerms.stack`;
:meth:`DesiredMotion.stack`), with the same code.  Pure numpy and the compiled kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpr_control.law import (
    ControllerSettings,
    ControlOutput,
    LawTerms,
    blend_weight,
    command_acceleration,
    command_jerk,
    saturate,
    switching_mode,
    wrap_angle,
)
from rpr_control.mechanism_paths import task_columns
from rpr_control.trajectory import DesiredMotion
from rpr_mechanism.compiled import CompiledMechanism, compile_mechanism
from rpr_mechanism.mechanism import Mechanism, task_pose, task_velocity
from rpr_plant.arrays import is_batch, select

__all__ = ["MechanismController", "switching_law", "yaw_columns"]


def yaw_columns(mechanism: Mechanism) -> list[int]:
    """The indices of the angular task coordinates (``yaw``) in the task vector."""
    return [i for i, name in enumerate(mechanism.task_names) if name == "yaw"]


def _models(model: CompiledMechanism, rows: np.ndarray) -> CompiledMechanism:
    """The controller's model for the runs ``rows`` of a batch (a mask)."""
    mechanism = model.mechanism
    if mechanism.parameters.ndim == 1:  # one model serves every run
        return model
    return compile_mechanism(mechanism.take(rows))


def _switched_efforts(
    model: CompiledMechanism,
    q: np.ndarray,
    qd: np.ndarray,
    u: np.ndarray,
    u_dot: np.ndarray,
    weight: float | np.ndarray,
) -> np.ndarray:
    """The efforts w T_mod + (1 - w) T_reg of Eqs. (3.41) and (3.18), w = ``weight``: (..., n).

    Each law runs only for the runs that need it: w = 1 gives Eq. (3.41)'s efforts and w = 0
    Eq. (3.18)'s exactly (the hard switch); 0 < w < 1 evaluates both.
    """
    if not is_batch(weight):  # one run
        if weight == 0.0:
            return model.regular_law_efforts(q, qd, u)
        modified = model.modified_law_efforts(q, qd, u, u_dot)
        if weight == 1.0:
            return modified
        return weight * modified + (1.0 - weight) * model.regular_law_efforts(q, qd, u)
    uses_modified = weight > 0.0
    if not uses_modified.any():  # a batch's usual step: every run away from the singularity
        return model.regular_law_efforts(q, qd, u)
    demanded = np.zeros(u.shape)
    uses_regular = weight < 1.0
    if uses_regular.any():
        demanded[uses_regular] = _models(model, uses_regular).regular_law_efforts(
            q[uses_regular], qd[uses_regular], u[uses_regular]
        )
    rows = uses_modified
    modified = _models(model, rows).modified_law_efforts(q[rows], qd[rows], u[rows], u_dot[rows])
    w = weight[rows][:, None]
    demanded[rows] = np.where(w == 1.0, modified, w * modified + (1.0 - w) * demanded[rows])
    return demanded


def switching_law(
    settings: ControllerSettings | LawTerms,
    model: CompiledMechanism,
    motion: DesiredMotion,
    t: float,
    q: np.ndarray,
    qd: np.ndarray,
    integral_error: np.ndarray,
) -> ControlOutput:
    """The switching inverse-dynamics law (Eqs. 3.18 / 3.41), blended or not, of any mechanism.

    Parameters
    ----------
    settings : ControllerSettings or LawTerms
        ``effort_limits`` one per actuated joint (``name_mot`` order); for N runs, stacked
        terms (:meth:`LawTerms.stack`).
    model : CompiledMechanism
        The controller's model: one set of parameters, or N.
    motion : DesiredMotion
        One, or N (:meth:`DesiredMotion.stack`); its columns
        :func:`~rpr_control.mechanism_paths.task_columns` are used.
    t : float
        Time of the measurement [s].
    q, qd : ndarray, shape (m,) or (N, m)
        Measured joint positions and rates (URDF order) [rad or m, per s].
    integral_error : ndarray, shape (n,) or (N, n)
        Integral of the task error [m.s, rad.s] (used by PID only).

    Returns
    -------
    ControlOutput
        Its efforts, demanded and limited (..., n) in ``name_mot`` order [N.m or N]; error,
        velocity_error and x_d (..., n) in task order [m, rad]; the distance [rad or 1].

    Raises
    ------
    numpy.linalg.LinAlgError
        If the efforts are not finite: the law's system is singular (the regular law exactly
        at a drive singularity, the modified law at rest).
    """
    terms = settings if isinstance(settings, LawTerms) else settings.law_terms()
    mechanism = model.mechanism
    x_d, xd_d, xdd_d, xddd_d = motion.evaluate(t)
    columns = list(task_columns(mechanism))
    if columns != [0, 1, 2]:  # a planar task of fewer coordinates, or in another order
        x_d, xd_d, xdd_d, xddd_d = (v[..., columns] for v in (x_d, xd_d, xdd_d, xddd_d))
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    error = x_d - task_pose(mechanism, q)
    for i in yaw_columns(mechanism):
        error[..., i] = wrap_angle(error[..., i])
    velocity_error = xd_d - task_velocity(mechanism, q, qd)
    u = command_acceleration(terms.gains, xdd_d, velocity_error, error, integral_error)
    u_dot = command_jerk(terms.gains, xddd_d, xdd_d, u, velocity_error, error)
    distance = model.singularity_distance(q)
    eps, width = terms.singularity_eps, terms.blend_width
    mode = switching_mode(terms.switching, distance, eps, width)
    weight = select(terms.switching, blend_weight(distance, eps, width), 0.0)
    demanded = _switched_efforts(model, q, qd, u, u_dot, weight)
    if not np.all(np.isfinite(demanded)):
        raise np.linalg.LinAlgError(
            "the law's efforts are not finite: its system is singular (the regular law exactly "
            "at a drive singularity, or the modified law at rest)"
        )
    clipped, limited = saturate(demanded, terms.effort_limits)
    on = np.asarray(terms.saturate)[..., None]
    efforts = np.where(on, clipped, demanded)
    return ControlOutput(
        efforts, demanded, limited & on, mode, distance, error, velocity_error, x_d
    )


@dataclass
class MechanismController:
    """The switching law of any mechanism at a fixed sampling period, owning the PID integral.

    As :class:`rpr_control.law.SampledController`: each :meth:`step` evaluates the law at the
    sample, then advances the integral of the task error by the rectangle rule (e_k dt).  For
    N runs give stacked settings (:class:`LawTerms`), a model of N parameter sets (or one)
    and N motions, and states (N, m).  ``integral_error`` (n,) or (N, n) [m.s, rad.s]: zeros
    at the first step unless given.
    """

    settings: ControllerSettings | LawTerms
    model: CompiledMechanism
    motion: DesiredMotion
    dt: float = 1e-3
    integral_error: np.ndarray | None = None

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> ControlOutput:
        """Evaluate the law for the state (q, qd) (m,) or (N, m) measured at t [s]."""
        terms = self.settings if isinstance(self.settings, LawTerms) else self.settings.law_terms()
        if self.integral_error is None:
            q = np.asarray(q, dtype=float)
            self.integral_error = np.zeros(q.shape[:-1] + (len(self.model.mechanism.task_names),))
        out = switching_law(terms, self.model, self.motion, t, q, qd, self.integral_error)
        integrating = np.asarray(terms.integrating)[..., None]
        self.integral_error = self.integral_error + np.where(integrating, out.error * self.dt, 0.0)
        return out
