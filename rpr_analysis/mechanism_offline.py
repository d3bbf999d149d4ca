"""The offline engine for any mechanism: plant and switching controller in one process, no ROS.

As :mod:`rpr_analysis.offline`, with explicit inputs instead of a scenario: the plant is a
:class:`~rpr_mechanism.mechanism.Mechanism` with its true parameters, the controller a model
of the same mechanism (for a model error, ``plant.scaled(mass_scale)``), the law
:mod:`rpr_control.mechanism_law` on the compiled kernels.  Two samplings
(:data:`rpr_analysis.offline.SAMPLINGS`):

* ``zoh`` -- the law is evaluated once per step on the state at t_k and its efforts are held
  over [t_k, t_k + dt] (:meth:`~rpr_mechanism.compiled.CompiledMechanism.rk4_step`: RK4, then
  the projection onto the loop closure); the PID integral advances by the rectangle rule;
* ``continuous`` -- the law is re-evaluated at every RK4 stage (the plant's forward dynamics,
  Eq. 2.7, at each), the PID integral a state of the integrator; the step ends with
  :func:`rpr_mechanism.kinematics.project_onto_closure`.

Each run yields a :class:`MechanismTimeSeries` with one row per control step t_k = k dt,
k = 0..K-1, the efforts being those applied over the step that starts at t_k (at the last
row: what the law asks for there).  N runs of one mechanism run at once with the same code
(:func:`simulate_batch`: one model, settings and desired motion per run).

A :class:`MechanismUncertainty` adds measurement noise and a command delay (``zoh`` only),
as :class:`rpr_analysis.offline.Uncertainty` does for the hand-derived 2-RPR: the controller
sees the true state plus seeded Gaussian noise (one standard deviation per joint position and
per joint rate; each run draws 2 m standard normals a step from its own
``numpy.random.default_rng(seed)``, so its noise does not depend on the batch), and the
efforts applied over [t_j, t_j + dt] are those the law made at t_{j-k}, zero before the first
arrives.  The series keeps the true state, its error and distance those of the true state
(the mode is the law's, on the measured state), its efforts, demanded and limited the applied
command's.  A model error is the controller's model itself (``plant.scaled``,
``plant.with_factors``).

Every integrated state is checked: the first that is not finite, or whose loop does not close
(the projection that ends each step does not converge), stops the runs with a
:class:`~rpr_analysis.offline.RunFailure` naming the step, the time, the state and the likely
cause, as does a law whose efforts are not finite; the arithmetic of a diverging step raises
no RuntimeWarnings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rpr_analysis.offline import SAMPLINGS, RunFailure, write_series_csv
from rpr_control.law import (
    REGULAR,
    ControllerSettings,
    ControlOutput,
    LawTerms,
    switching_mode,
    wrap_angle,
)
from rpr_control.mechanism_law import MechanismController, switching_law, yaw_columns
from rpr_control.trajectory import DesiredMotion
from rpr_mechanism.compiled import CompiledMechanism, compile_mechanism
from rpr_mechanism.kinematics import KinematicsError, project_onto_closure
from rpr_mechanism.mechanism import Mechanism, task_pose
from rpr_plant.divergence import divergence_report
from rpr_plant.dynamics import rk4

__all__ = ["MechanismTimeSeries", "MechanismUncertainty", "simulate", "simulate_batch"]


@dataclass
class MechanismTimeSeries:
    """A closed-loop run of a mechanism sampled at the control steps.

    t (K,) [s]; q, qd (K, m) the plant's state, joints in URDF order (``joint_names``) [rad or
    m, per s]; efforts, demanded (K, n) the applied efforts and those before saturation, in
    ``actuated_names`` order [N.m or N]; limited (K, n) bool; error (K, n) e = x_d - x in
    ``task_names`` order [m, rad]; mode (K,) 0 regular / 1 modified / 2 blended; distance
    (K,) to the singularity [rad or 1].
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
    joint_names: tuple[str, ...]
    actuated_names: tuple[str, ...]
    task_names: tuple[str, ...]

    @property
    def columns(self) -> tuple[str, ...]:
        """The CSV header: t, joints, ``<joint>_rate``, ``<actuated>_effort``, ``e_<task>``, mode.

        The joints by their URDF names, the efforts those applied over the step.
        """
        return (
            "t",
            *self.joint_names,
            *(f"{name}_rate" for name in self.joint_names),
            *(f"{name}_effort" for name in self.actuated_names),
            *(f"e_{name}" for name in self.task_names),
            "mode",
        )

    def write_csv(self, path: Path) -> None:
        """One row per control step with :attr:`columns` (SI units, the efforts applied)."""
        write_series_csv(path, self.columns, self)


@dataclass(frozen=True)
class MechanismUncertainty:
    """What one run's loop gets wrong (see the module docstring); the defaults: nothing.

    ``noise_std``: () for no noise, or 2 m standard deviations, of the joint positions in q
    order [rad or m], then of their rates [per s]; ``noise_seed`` (int >= 0) seeds the run's
    own generator; ``delay_steps`` (int >= 0) the command delay in control steps.  Invalid
    values raise ValueError naming the value (the count of ``noise_std`` is checked against
    the mechanism by :func:`simulate`).
    """

    noise_std: tuple[float, ...] = ()
    noise_seed: int = 0
    delay_steps: int = 0

    def __post_init__(self) -> None:
        std = tuple(float(v) for v in self.noise_std)
        if not all(np.isfinite(v) and v >= 0.0 for v in std):
            raise ValueError(f"noise_std={list(std)!r} must be finite numbers >= 0")
        object.__setattr__(self, "noise_std", std)
        for name in ("noise_seed", "delay_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"{name}={value!r} must be an integer >= 0")

    @property
    def noisy(self) -> bool:
        """Whether the measurement has noise."""
        return any(v > 0.0 for v in self.noise_std)


class _Measurement:
    """The measured states of N runs (or one): the true ones plus each run's seeded noise."""

    def __init__(self, runs: Sequence[MechanismUncertainty], m: int, batch: tuple[int, ...]):
        self.std = np.array([u.noise_std if u.noisy else (0.0,) * 2 * m for u in runs])
        self.generators = [np.random.default_rng(u.noise_seed) if u.noisy else None for u in runs]
        self.active = any(g is not None for g in self.generators)
        self.shape = batch + (2 * m,)

    def measure(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The next step's (q_m, qd_m) of the states q, qd (..., m)."""
        if not self.active:
            return q, qd
        draws = np.array(
            [
                np.zeros(self.std.shape[-1]) if g is None else g.standard_normal(self.std.shape[-1])
                for g in self.generators
            ]
        )
        noise = (self.std * draws).reshape(self.shape)
        m = q.shape[-1]
        return q + noise[..., :m], qd + noise[..., m:]


class _CommandDelay:
    """The command each run applies ``delays`` (*batch) steps after the law made it."""

    def __init__(self, delays: np.ndarray, rows: int, batch: tuple[int, ...], n: int) -> None:
        self.delays = delays
        self.made = [np.zeros((rows, *batch, n)) for _ in range(2)]
        self.made_limited = np.zeros((rows, *batch, n), dtype=bool)
        self.runs = tuple(np.indices(batch))

    def applied(self, k: int, out: ControlOutput) -> ControlOutput:
        """``out``, made at step k, with the command applied at step k instead."""
        self.made[0][k], self.made[1][k], self.made_limited[k] = (
            out.efforts,
            out.demanded,
            out.limited,
        )
        source = k - self.delays
        rows = (np.maximum(source, 0), *self.runs)
        arrived = (source >= 0)[..., None]
        return replace(
            out,
            efforts=np.where(arrived, self.made[0][rows], 0.0),
            demanded=np.where(arrived, self.made[1][rows], 0.0),
            limited=arrived & self.made_limited[rows],
        )


def _true_tracking(
    out: ControlOutput, plant: Mechanism, true: CompiledMechanism, q: np.ndarray
) -> ControlOutput:
    """``out`` (the law on a measured state) with the task error and distance of the true q."""
    error = out.x_d - task_pose(plant, q)
    for i in yaw_columns(plant):
        error[..., i] = wrap_angle(error[..., i])
    return replace(out, error=error, distance=true.singularity_distance(q))


class _Recorder:
    """Collects one row per step into preallocated arrays of shape (steps, *batch, ...)."""

    def __init__(self, rows: int, batch: tuple[int, ...], m: int, n: int) -> None:
        self.t = np.zeros(rows)
        self.q, self.qd = np.zeros((rows, *batch, m)), np.zeros((rows, *batch, m))
        self.efforts, self.demanded = np.zeros((rows, *batch, n)), np.zeros((rows, *batch, n))
        self.limited = np.zeros((rows, *batch, n), dtype=bool)
        self.error = np.zeros((rows, *batch, n))
        self.mode = np.zeros((rows, *batch), dtype=np.int8)
        self.distance = np.zeros((rows, *batch))

    def add(self, k: int, t: float, q: np.ndarray, qd: np.ndarray, out) -> None:
        self.t[k], self.q[k], self.qd[k] = t, q, qd
        self.efforts[k], self.demanded[k], self.limited[k] = out.efforts, out.demanded, out.limited
        self.error[k], self.mode[k], self.distance[k] = out.error, out.mode, out.distance

    def series(self, mechanism: Mechanism, *run: int) -> MechanismTimeSeries:
        """The time series of one run (no index: the unbatched run)."""
        return MechanismTimeSeries(
            t=self.t.copy(),
            q=self.q[:, *run],
            qd=self.qd[:, *run],
            efforts=self.efforts[:, *run],
            demanded=self.demanded[:, *run],
            limited=self.limited[:, *run],
            error=self.error[:, *run],
            mode=self.mode[:, *run],
            distance=self.distance[:, *run],
            joint_names=mechanism.joint_names,
            actuated_names=mechanism.actuated_names,
            task_names=mechanism.task_names,
        )


def _state_text(q: np.ndarray, qd: np.ndarray) -> str:
    return f"q = [{', '.join(f'{v:.4g}' for v in q)}], qd = [{', '.join(f'{v:.4g}' for v in qd)}]"


def _check_states(q: np.ndarray, qd: np.ndarray, efforts: np.ndarray, k: int, dt: float) -> None:
    """RunFailure for the first run whose state q, qd (..., m) of step k is not finite.

    The loop of a state is closed by the projection that ends its step (or the step fails).
    """
    bad = ~(np.all(np.isfinite(q), axis=-1) & np.all(np.isfinite(qd), axis=-1))
    if not bad.any():
        return
    run = tuple(int(i) for i in np.argwhere(bad)[0])
    fault = f"the state is not finite ({_state_text(q[run], qd[run])})"
    raise RunFailure(divergence_report(k, dt, fault, efforts[run]), run)


def _open_loop(exc: KinematicsError, k: int, dt: float, efforts: np.ndarray) -> RunFailure:
    """The RunFailure of a step ``k`` whose loop could not be closed (``exc``)."""
    run = () if efforts.ndim == 1 else None
    shown = efforts if efforts.ndim == 1 else efforts[np.argmax(np.max(np.abs(efforts), axis=-1))]
    return RunFailure(divergence_report(k, dt, f"the loop does not close ({exc})", shown), run)


def _law_failure(
    exc: Exception, k: int, dt: float, terms: LawTerms, model: CompiledMechanism, q: np.ndarray
) -> RunFailure:
    """RunFailure: the law raised ``exc`` at step k on q (..., m), and its likely cause."""
    message = f"the control law failed at step {k} (t = {k * dt:.6g} s): {exc}"
    if q.ndim == 1:
        distance = float(model.singularity_distance(q))
        eps, width = float(terms.singularity_eps), float(terms.blend_width)
        if switching_mode(bool(terms.switching), distance, eps, width) != REGULAR:
            message += (
                f"; likely cause: the modified law (Eq. 3.41) runs at distance {distance:.3g} "
                f"from the singularity (singularity_eps = {eps:.3g}), where it does not hold; "
                "a smaller singularity_eps keeps it near the singularity"
            )
        else:
            message += "; likely cause: the regular law (Eq. 3.18) at the drive singularity"
    return RunFailure(message, () if q.ndim == 1 else None)


def _closed_loop(
    plant: Mechanism,
    model: Mechanism,
    terms: LawTerms,
    motion: DesiredMotion,
    q: np.ndarray,
    qd: np.ndarray,
    dt: float,
    steps: int,
    sampling: str,
    runs: Sequence[MechanismUncertainty],
) -> _Recorder:
    """The closed loop for one run (q (m,)) or N runs at once (q (N, m), stacked inputs).

    ``runs``: the uncertainty of each run (one for an unbatched run); noise and delay only
    with ``zoh`` (the caller checks).
    """
    m, n = len(plant.joint_names), len(plant.task_names)
    batch = q.shape[:-1]
    rec = _Recorder(steps + 1, batch, m, n)
    true, controller_model = compile_mechanism(plant), compile_mechanism(model)
    integral = np.zeros(batch + (n,))
    if sampling == "zoh":
        controller = MechanismController(terms, controller_model, motion, dt, integral)
        sensor = _Measurement(runs, m, batch)
        delays = np.array([u.delay_steps for u in runs]).reshape(batch)
        delay = _CommandDelay(delays, steps + 1, batch, n) if delays.any() else None
        with np.errstate(all="ignore"):  # every state is checked instead
            for k in range(steps + 1):
                t = k * dt
                try:
                    if sensor.active:
                        out = controller.step(t, *sensor.measure(q, qd))
                        out = _true_tracking(out, plant, true, q)
                    else:
                        out = controller.step(t, q, qd)
                except np.linalg.LinAlgError as exc:
                    raise _law_failure(exc, k, dt, terms, controller_model, q) from None
                if delay is not None:
                    out = delay.applied(k, out)
                rec.add(k, t, q, qd, out)
                if k < steps:
                    try:
                        q, qd = true.rk4_step(q, qd, out.efforts, dt)
                    except KinematicsError as exc:
                        raise _open_loop(exc, k + 1, dt, out.efforts) from None
                    _check_states(q, qd, out.efforts, k + 1, dt)
        return rec

    integrating = np.asarray(terms.integrating)[..., None]

    def closed_loop(t: float, y: np.ndarray) -> np.ndarray:
        rates = y[..., m : 2 * m]
        out = switching_law(terms, controller_model, motion, t, y[..., :m], rates, y[..., 2 * m :])
        qdd, _ = true.forward_dynamics(y[..., :m], rates, out.efforts)
        return np.concatenate((rates, qdd, np.where(integrating, out.error, 0.0)), axis=-1)

    with np.errstate(all="ignore"):  # every state is checked instead
        for k in range(steps + 1):
            t = k * dt
            try:
                out = switching_law(terms, controller_model, motion, t, q, qd, integral)
                rec.add(k, t, q, qd, out)
                if k < steps:
                    y = rk4(closed_loop, t, np.concatenate((q, qd, integral), axis=-1), dt)
            except np.linalg.LinAlgError as exc:
                raise _law_failure(exc, k, dt, terms, controller_model, q) from None
            if k < steps:
                try:
                    q, qd = project_onto_closure(plant, y[..., :m], y[..., m : 2 * m])
                except KinematicsError as exc:
                    raise _open_loop(exc, k + 1, dt, out.efforts) from None
                _check_states(q, qd, out.efforts, k + 1, dt)
                integral = y[..., 2 * m :]
    return rec


def _steps(
    plant: Mechanism,
    q0: np.ndarray,
    duration: float,
    dt: float,
    sampling: str,
    runs: Sequence[MechanismUncertainty],
) -> int:
    """The number of control steps (duration / dt, rounded); ValueError naming a bad input."""
    if sampling not in SAMPLINGS:
        raise ValueError(f"sampling={sampling!r} is not one of {', '.join(SAMPLINGS)}")
    if sampling != "zoh" and any(u.noisy or u.delay_steps for u in runs):
        raise ValueError(
            f"sampling={sampling!r} takes no measurement noise or command delay; use zoh"
        )
    values = 2 * len(plant.joint_names)
    for u in runs:
        if u.noise_std and len(u.noise_std) != values:
            raise ValueError(
                f"noise_std has {len(u.noise_std)} values; {plant.name} needs {values}: one per "
                f"joint ({', '.join(plant.joint_names)}) [rad or m], then one per joint rate"
            )
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt={dt!r} must be a finite number > 0 s")
    if not (np.isfinite(duration) and duration >= dt):
        raise ValueError(f"duration={duration!r} must be a finite number >= dt = {dt!r} s")
    m = len(plant.joint_names)
    if q0.shape[-1] != m:
        raise ValueError(
            f"q0 has {q0.shape[-1]} joint values; {plant.name} has {m} "
            f"({', '.join(plant.joint_names)})"
        )
    return int(round(duration / dt))


def simulate(
    plant: Mechanism,
    model: Mechanism,
    settings: ControllerSettings,
    motion: DesiredMotion,
    q0: np.ndarray,
    qd0: np.ndarray,
    duration: float,
    dt: float,
    sampling: str = "zoh",
    uncertainty: MechanismUncertainty | None = None,
) -> MechanismTimeSeries:
    """Run one mechanism closed loop; see the module docstring for the samplings.

    Parameters
    ----------
    plant : Mechanism
        The true mechanism (one parameter set).
    model : Mechanism
        The controller's model of it (one parameter set, e.g. ``plant.scaled(0.95)``).
    settings : ControllerSettings
        ``effort_limits`` one per actuated joint.
    motion : DesiredMotion
        Its pose's columns :func:`rpr_control.mechanism_paths.task_columns` are the task's.
    q0, qd0 : ndarray, shape (m,)
        The initial state (closed: phi(q0) = 0, Gamma^G qd0 = 0) [rad or m, per s].
    duration, dt : float
        The run's length and the control step [s].
    sampling : {"zoh", "continuous"}
    uncertainty : MechanismUncertainty, optional
        Measurement noise and command delay (default: none; ``zoh`` only).

    Returns
    -------
    MechanismTimeSeries
        One row per control step t_k = k dt, k = 0 .. round(duration / dt).

    Raises
    ------
    RunFailure
        A state is not physical, or the law failed.
    ValueError
        A sampling, dt, duration, q0 or uncertainty outside the accepted range.
    """
    q0, qd0 = np.array(q0, dtype=float), np.array(qd0, dtype=float)
    runs = [MechanismUncertainty() if uncertainty is None else uncertainty]
    steps = _steps(plant, q0, duration, dt, sampling, runs)
    terms = settings.law_terms()
    rec = _closed_loop(plant, model, terms, motion, q0, qd0, dt, steps, sampling, runs)
    return rec.series(plant)


def simulate_batch(
    plant: Mechanism,
    models: Sequence[Mechanism],
    settings: Sequence[ControllerSettings],
    motions: Sequence[DesiredMotion],
    q0: np.ndarray,
    qd0: np.ndarray,
    duration: float,
    dt: float,
    sampling: str = "zoh",
    uncertainties: Sequence[MechanismUncertainty] | None = None,
) -> list[MechanismTimeSeries]:
    """N runs of one mechanism at once, as arrays with a leading batch axis; one series each.

    The same code as :func:`simulate` on stacked states (q0, qd0 (N, m)), controller models
    (:meth:`Mechanism.stack`), settings (:meth:`LawTerms.stack`) and desired motions
    (:meth:`DesiredMotion.stack`, one duration); the plant's parameters serve every run;
    ``uncertainties`` one per run (None: none), each run drawing its noise from its own seed.
    Equals N calls of :func:`simulate` to round-off.  ValueError if the counts differ.
    """
    q0, qd0 = np.array(q0, dtype=float), np.array(qd0, dtype=float)
    runs = [MechanismUncertainty()] * len(q0) if uncertainties is None else list(uncertainties)
    counts = {len(models), len(settings), len(motions), len(q0), len(qd0), len(runs)}
    if q0.ndim != 2 or len(counts) != 1:
        raise ValueError(
            f"a batch needs one model, settings, motion and state per run: {len(models)} "
            f"models, {len(settings)} settings, {len(motions)} motions, {len(runs)} "
            f"uncertainties, q0 of shape {q0.shape}"
        )
    steps = _steps(plant, q0, duration, dt, sampling, runs)
    rec = _closed_loop(
        plant,
        Mechanism.stack(list(models)),
        LawTerms.stack(settings),
        DesiredMotion.stack(motions),
        q0,
        qd0,
        dt,
        steps,
        sampling,
        runs,
    )
    return [rec.series(plant, i) for i in range(len(q0))]
