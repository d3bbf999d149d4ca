"""``rpr-study``: robustness studies -- a grid of settings times Monte Carlo draws, on Dask.

A study file (YAML) names a base scenario and how to vary it:

.. code-block:: yaml

    base: "5"                      # scenario id
    scenarios_file: my.yaml        # optional: where base is; relative to the study file
                                   # (default: the shipped config/scenarios.yaml)
    manipulator_file: arm.yaml     # optional; relative to the study file
    sampling: zoh                  # optional: zoh | continuous
    grid:                          # one axis per key, in this order: a list or "start:stop:step"
      eps_deg: [0.25, 0.5, 1.0]
      omega0: "20:60:20"
      noise_scale: [0, 1, 2]
    monte_carlo:
      samples: 20                  # runs per grid point
      seed: 2026
      noise: {distribution: gaussian, std: [10 values]}   # optional; std also
                                   # {positions: 1.0e-4, rates: 1.0e-2} or by name
                                   # {theta1: 1.0e-4, zeta1_rate: 1.0e-2} (unlisted: 0)
      parameter_error: {distribution: uniform, width: 0.05}  # optional, or instead
      model_error: {leg1_cylinder: 0.05, platform: 0.1}      # relative std per URDF body
    success:                       # every criterion given must hold
      effort_limits: controller    # or [T1 N.m, F1 N, F2 N], or {theta1: 250, zeta2: 300}
      error_after_crossing: [2.0, 2.0, 0.5]   # [mm, mm, deg], or {x: 2.0, yaw: 0.5}
      no_saturation: true
      cross_every_singularity: true

Grid keys (:data:`GRID_KEYS`): the controller settings of the sweep
(:data:`~rpr_analysis.sweep.SWEEP_KEYS`), ``dt`` [s], ``noise_scale`` (the
noise's standard deviations are ``std`` times it) and ``delay_steps``
(command delay, whole control steps).  Names: the measured values
:data:`NOISE_NAMES`, the bodies :data:`MODEL_ERROR_BODIES`, the actuated joints
(:data:`~rpr_interfaces.contract.ACTUATED_JOINT_NAMES`) and the task coordinates
:data:`TASK_NAMES`; a bound not named is not checked.  Run ``i`` is grid point ``i //
samples``, sample ``i % samples``; its random draws come from
``numpy.random.default_rng([seed, i])`` alone, so a run's figures do not
depend on how the runs are chunked, on the number of workers or on the
scheduler.

Runs sharing dt are grouped into chunks, each simulated as one numpy
batch (:func:`rpr_analysis.offline.simulate_batch`) by a Dask task; only
per-run figures travel back.  Every finished chunk's runs are appended to
``DIR/runs.jsonl`` at once (one JSON object per line), the study file is
copied to ``DIR/study.yaml`` and the sha256 of every file the study reads
is kept in ``DIR/inputs.json``; ``--resume`` runs only the missing ones,
once it has found the same inputs and only runs of this study in
runs.jsonl (``--restart`` starts over, the old files moved to
``DIR/previous/``).  One rpr-study at a time holds DIR (``flock``).  At the
end ``runs.jsonl`` is replaced by its lines sorted by run index, and
``DIR/summary.json`` and ``DIR/figures/`` are written.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import itertools
import json
import logging
import math
import os
import shlex
import shutil
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from rpr_analysis.cli import (
    ProgressLine,
    fail,
    interruptible,
    output_problem,
    warn,
)
from rpr_analysis.metrics import compute_metrics, crossing_windows, error_report_units
from rpr_analysis.offline import (
    SAMPLINGS,
    TimeSeries,
    Uncertainty,
    controller_model,
    simulate_batch,
)
from rpr_analysis.scenarios import (
    ConfigError,
    Scenario,
    check_keys,
    config_dir,
    load_manipulator,
    load_scenarios,
    read_yaml,
)
from rpr_analysis.sweep import SETTING_KEYS, SweepError, parse_axis, sweep_scenario
from rpr_interfaces.contract import ACTUATED_JOINT_NAMES, JOINT_NAMES
from rpr_plant.model import MODEL_ERROR_PARAMETERS, ManipulatorParams, drive_determinant
from rpr_plant.sensors import MEASURED_VALUES

__all__ = [
    "CHUNK_ROUNDS",
    "CRITERIA",
    "EFFICIENT_CHUNK_RUNS",
    "GRID_KEYS",
    "MAX_RUNS",
    "MODEL_ERROR_BODIES",
    "MODEL_ERROR_STD_LIMIT",
    "NOISE_GROUPS",
    "NOISE_NAMES",
    "PARAMETER_ERROR_DISTRIBUTIONS",
    "QUANTILES",
    "TASK_NAMES",
    "TASK_RUN_STEPS",
    "WORST_RUNS",
    "RunProgress",
    "RunSpec",
    "Study",
    "StudyError",
    "SuccessCriterion",
    "build_parser",
    "load_study",
    "main",
    "plan_chunks",
    "read_runs",
    "run_chunk",
    "run_figures",
    "summarize",
    "write_figures",
]

PROG = "rpr-study"

GRID_KEYS: dict[str, tuple[str, float, float, bool, bool]] = {
    **SETTING_KEYS,
    "noise_scale": ("factor on the noise's standard deviations", 0.0, 1e3, True, True),
    "delay_steps": ("command delay [control steps]", 0.0, 1000.0, True, True),
}
"""Grid key -> (meaning, lower bound, upper bound, whether each bound is accepted), as
:data:`~rpr_analysis.sweep.SWEEP_KEYS`; ``delay_steps`` takes whole numbers."""

MAX_RUNS = 10_000_000
"""The most runs a study may have."""

TASK_RUN_STEPS = 1_500_000
"""Run-steps (runs x control steps) of the largest chunk: about 250 MB of series in a worker."""

EFFICIENT_CHUNK_RUNS = 500
"""The fewest runs a chunk is cut to for more rounds: a batch's step costs a fixed time for its
numpy calls besides its runs' share, which a smaller chunk does not amortize (see
docs/performance.md)."""

CHUNK_ROUNDS = 4
"""Chunks per worker aimed at (for progress and balance), within the two bounds above."""

WORST_RUNS = 10
"""How many of the worst runs the summary lists, with their rpr-sim command."""

CRITERIA: tuple[str, ...] = ("diverged", "effort", "error", "saturation", "crossing")
"""What can make a run fail: the simulation diverged, a peak effort over its limit, the error
after the last crossing over its bound, a saturated step, a singularity not crossed."""

QUANTILES: tuple[float, ...] = (0.05, 0.5, 0.95)
"""The quantiles of the summary's metric figures (besides the largest value)."""

NOISE_NAMES: tuple[str, ...] = (*JOINT_NAMES, *(f"{name}_rate" for name in JOINT_NAMES))
"""The measured values by name, in the order of ``noise.std``'s list: the joints of the wire
contract (:data:`~rpr_interfaces.contract.JOINT_NAMES`), then their rates (``NAME_rate``)."""

NOISE_GROUPS: dict[str, slice] = {
    "positions": slice(0, len(JOINT_NAMES)),
    "rates": slice(len(JOINT_NAMES), 2 * len(JOINT_NAMES)),
}
"""``noise.std: {positions: S, rates: R}``: one standard deviation for every joint position
[rad or m], one for every rate [rad/s or m/s]."""

MODEL_ERROR_BODIES: dict[str, int] = {
    "leg1_cylinder": 1,
    "leg1_piston": 2,
    "leg2_cylinder": 3,
    "leg2_piston": 4,
    "platform": 5,
}
"""The links with mass of config/mechanisms/2rpr/robot.urdf -> the hand model's body number k:
``model_error`` on a link scales m_k, I_k and g_k of :data:`MODEL_ERROR_PARAMETERS`
(Eqs. 4.34-4.38: G1 at g1 from A along leg 1, G2 at g2 before B, G3 at g3 from C, G4 at g4
before D, G5 at g5 from B; docs/robustness.md)."""

TASK_NAMES: tuple[str, ...] = ("x", "y", "yaw")
"""The task coordinates of the hand 2-RPR (its robot.yaml's ``task``): x_P, y_P [mm in the
success bounds] and theta3 [deg]; ``error_after_crossing`` may name them."""

MODEL_ERROR_STD_LIMIT = 0.25
"""The largest relative standard deviation (excluded) of a normal model factor: the factors
stay > 0 (4 standard deviations)."""

_TOP_KEYS = {"base", "grid", "monte_carlo", "success"}
_OPTIONAL_TOP_KEYS = {"scenarios_file", "manipulator_file", "sampling", "chunk_runs"}
_MC_KEYS = {"samples", "seed"}
_OPTIONAL_MC_KEYS = {"noise", "parameter_error", "model_error"}
_NOISE_KEYS = {"std"}
_NOISE_DISTRIBUTIONS = ("gaussian",)
_PARAMETER_ERROR_KEYS = {"distribution", "width"}
PARAMETER_ERROR_DISTRIBUTIONS: tuple[str, ...] = ("uniform", "normal")
_SUCCESS_KEYS = {
    "effort_limits",
    "error_after_crossing",
    "no_saturation",
    "cross_every_singularity",
}


class StudyError(ValueError):
    """A study file that cannot be run; the text says why in one sentence."""


@dataclass(frozen=True)
class SuccessCriterion:
    """What a successful run is; each criterion None / False is not checked.

    effort_limits (3,) [N.m, N, N] the largest |effort| allowed; error_bound (3,)
    [mm, mm, deg] the largest |error| allowed after the last crossing (an inf bound, a
    coordinate a study file's mapping does not name, is never broken); no_saturation:
    no step saturated; cross_every_singularity: the plant crossed every planned crossing.
    """

    effort_limits: tuple[float, float, float] | None
    error_bound: tuple[float, float, float] | None
    no_saturation: bool
    cross_every_singularity: bool

    def failures(self, metrics: dict[str, Any]) -> list[str]:
        """The :data:`CRITERIA` a run's figures break (empty: a success)."""
        if metrics.get("diverged") is not None:
            return ["diverged"]
        out = []
        if self.effort_limits is not None and any(
            p > lim for p, lim in zip(metrics["peak_effort"], self.effort_limits)
        ):
            out.append("effort")
        after = metrics["error_after_crossing"]
        if self.error_bound is not None and any(e > b for e, b in zip(after, self.error_bound)):
            out.append("error")
        if self.no_saturation and metrics["saturated_steps"] > 0:
            out.append("saturation")
        if self.cross_every_singularity and metrics["crossed"] < metrics["crossings"]:
            out.append("crossing")
        return out

    def margin(self, metrics: dict[str, Any]) -> float:
        """How close a run is to failing: its largest ratio figure / limit (inf: diverged)."""
        if metrics.get("diverged") is not None:
            return math.inf
        ratios = [0.0]
        for values, limits in (
            (metrics["peak_effort"], self.effort_limits),
            (metrics["error_after_crossing"], self.error_bound),
        ):
            if limits is not None:
                ratios += [v / lim for v, lim in zip(values, limits)]
        return max(ratios)


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: its index, grid point and sample, settings and random draws."""

    index: int
    point: int
    sample: int
    settings: dict[str, float]
    draws: dict[str, Any]


@dataclass(frozen=True)
class Study:
    """A validated study file (see the module docstring).

    ``axes``: (key, values) in file order; ``noise_std`` (10,) the standard
    deviations of the measurement noise at noise_scale 1 (positions [rad, m,
    rad, m, rad] then velocities [rad/s, m/s, ...]), None without noise;
    ``parameter_error``: (distribution, width) of each model factor,
    None without; ``model_error`` (15,): the relative standard deviation of each normal
    factor of :data:`~rpr_plant.model.MODEL_ERROR_PARAMETERS` (its body's, by
    :data:`MODEL_ERROR_BODIES`), None without; ``sim_args``: the rpr-sim options that
    name the base scenario;
    ``inputs``: (what, path, sha256 of its bytes) of each file the study reads (the
    study file, the scenario file and the manipulator file, the shipped ones included).
    """

    name: str
    base: Scenario
    plant: ManipulatorParams
    sampling: str
    axes: tuple[tuple[str, tuple[float, ...]], ...]
    samples: int
    seed: int
    noise_std: tuple[float, ...] | None
    parameter_error: tuple[str, float] | None
    success: SuccessCriterion
    sim_args: tuple[str, ...]
    chunk_runs: int | None = None
    inputs: tuple[tuple[str, str, str], ...] = ()
    model_error: tuple[float, ...] | None = None

    @property
    def points(self) -> list[dict[str, float]]:
        """The grid points, the last axis varying fastest."""
        keys = [k for k, _ in self.axes]
        return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in self.axes))]

    @property
    def runs(self) -> int:
        """The number of runs: grid points x samples."""
        return math.prod(len(v) for _, v in self.axes) * self.samples

    def draws(self, index: int) -> dict[str, Any]:
        """Run ``index``'s random draws, from ``default_rng([seed, index])`` alone.

        ``noise_seed``: the seed of its measurement noise; ``model_factors`` (15,): the factor
        of each of :data:`~rpr_plant.model.MODEL_ERROR_PARAMETERS` (each body's mass, inertia
        and centre offset) in the controller's model, with a parameter error or a model error
        (``1 + s_j z_j``, z_j standard normal: a model error of s on every body draws the
        factors of the normal parameter error of width s).
        """
        rng = np.random.default_rng([self.seed, index])
        out: dict[str, Any] = {"noise_seed": int(rng.integers(2**31))}
        if self.parameter_error is not None:
            distribution, width = self.parameter_error
            if distribution == "uniform":
                factors = rng.uniform(1.0 - width, 1.0 + width, len(MODEL_ERROR_PARAMETERS))
            else:
                factors = 1.0 + width * rng.standard_normal(len(MODEL_ERROR_PARAMETERS))
            out["model_factors"] = [float(f) for f in factors]
        elif self.model_error is not None:
            z = rng.standard_normal(len(MODEL_ERROR_PARAMETERS))
            out["model_factors"] = [float(f) for f in 1.0 + np.asarray(self.model_error) * z]
        return out

    def run(self, index: int, points: Sequence[dict[str, float]] | None = None) -> RunSpec:
        """The :class:`RunSpec` of run ``index`` (``points``: :attr:`points`, if at hand)."""
        points = self.points if points is None else points
        point = index // self.samples
        return RunSpec(index, point, index % self.samples, points[point], self.draws(index))

    def scenario(self, spec: RunSpec) -> Scenario:
        """The base scenario with a run's controller settings and dt."""
        return sweep_scenario(
            self.base, {k: v for k, v in spec.settings.items() if k in SETTING_KEYS}
        )

    def uncertainty(self, spec: RunSpec) -> Uncertainty:
        """A run's noise (the study's std times its noise_scale), delay and model factors."""
        scale = spec.settings.get("noise_scale", 1.0)
        std = (0.0,) * MEASURED_VALUES if self.noise_std is None else self.noise_std
        factors = spec.draws.get("model_factors")
        return Uncertainty(
            noise_std=tuple(scale * s for s in std),
            noise_seed=spec.draws["noise_seed"],
            delay_steps=int(spec.settings.get("delay_steps", 0)),
            model_factors=None if factors is None else tuple(factors),
        )

    def sim_command(self, spec: RunSpec) -> str:
        """The ``rpr-sim`` command that runs ``spec`` alone, with its draws."""
        settings = [f"{k}={v!r}" for k, v in spec.settings.items() if k in SETTING_KEYS]
        words = ["rpr-sim", *self.sim_args, "--sampling", self.sampling]
        if settings:
            words += ["--set", *settings]
        u = self.uncertainty(spec)
        if u.noisy:
            words += ["--noise-std", *map(repr, u.noise_std), "--noise-seed", str(u.noise_seed)]
        if u.delay_steps:
            words += ["--delay-steps", str(u.delay_steps)]
        if u.model_factors is not None:
            words += ["--model-factors", *map(repr, u.model_factors)]
        return shlex.join(words)


def _check_keys(
    path: Path, section: str, data: Any, required: set[str], optional: set[str] = frozenset()
) -> dict[str, Any]:
    """``data`` as a mapping with the required keys and no unknown one; StudyError otherwise."""
    return check_keys(path, section, data, required, optional, StudyError, "the study")


def _integer(path: Path, key: str, value: Any, low: int) -> int:
    """``value`` as a whole number >= ``low``; StudyError naming ``key`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise StudyError(f"{path}: {key}={value!r} must be a whole number >= {low}")
    return value


def _numbers(path: Path, key: str, value: Any, count: int, positive: bool) -> tuple[float, ...]:
    """``value`` as ``count`` finite numbers > 0 (``positive``) or >= 0; StudyError otherwise."""
    bound = "> 0" if positive else ">= 0"
    if not isinstance(value, list) or len(value) != count:
        raise StudyError(f"{path}: {key}={value!r} must be a list of {count} numbers {bound}")
    for v in value:
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
        if not ok or (v <= 0 if positive else v < 0):
            raise StudyError(f"{path}: {key} holds {v!r}; each value must be a number {bound}")
    return tuple(float(v) for v in value)


def _by_name(
    path: Path,
    key: str,
    value: Any,
    names: Sequence[str],
    what: str,
    positive: bool,
    below: float = math.inf,
) -> dict[str, float]:
    """``value`` as a mapping of some of ``names`` (``what`` they are) to finite numbers.

    Each > 0 (``positive``) or >= 0, and < ``below``; StudyError naming the key, the value
    and the accepted names or range otherwise.
    """
    if not isinstance(value, dict) or not value:
        raise StudyError(
            f"{path}: {key}={value!r} must map one or more of {', '.join(names)} to a number"
        )
    bound = "> 0" if positive else ">= 0"
    if below < math.inf:
        bound += f" and < {below:g}"
    out = {}
    for name, v in value.items():
        if name not in names:
            raise StudyError(
                f"{path}: {key} names {name!r}, which is not {what}; the known ones are "
                f"{', '.join(names)}"
            )
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
        if not ok or (v <= 0 if positive else v < 0) or v >= below:
            raise StudyError(f"{path}: {key}.{name}={v!r} must be a number {bound}")
        out[name] = float(v)
    return out


def _per_name(
    path: Path, key: str, value: Any, names: Sequence[str], what: str, positive: bool
) -> tuple[float, ...]:
    """A list of ``len(names)`` numbers, or a mapping by name (unlisted: inf, not checked)."""
    if not isinstance(value, dict):
        return _numbers(path, key, value, len(names), positive)
    given = _by_name(path, key, value, names, what, positive)
    return tuple(given.get(name, math.inf) for name in names)


def _noise_std(path: Path, value: Any) -> tuple[float, ...]:
    """``noise.std``: 10 numbers, ``{positions: S, rates: R}`` or by :data:`NOISE_NAMES`.

    A value not named is 0; StudyError for an unknown name or groups mixed with names.
    """
    key = "monte_carlo.noise.std"
    if isinstance(value, list):
        return _numbers(path, key, value, MEASURED_VALUES, False)
    names = (*NOISE_GROUPS, *NOISE_NAMES)
    given = _by_name(path, key, value, names, "a measured value of the 2-RPR", positive=False)
    groups = sorted(set(given) & set(NOISE_GROUPS))
    if groups and len(groups) != len(given):
        raise StudyError(
            f"{path}: {key} gives {' and '.join(groups)} beside values by joint name; give "
            f"either {' and '.join(NOISE_GROUPS)} or the values by name ({', '.join(NOISE_NAMES)})"
        )
    std = [0.0] * MEASURED_VALUES
    for name, s in given.items():
        if name in NOISE_GROUPS:
            rows = NOISE_GROUPS[name]
            std[rows] = [s] * len(std[rows])
        else:
            std[NOISE_NAMES.index(name)] = s
    return tuple(std)


def _model_error(path: Path, value: Any) -> tuple[float, ...]:
    """``model_error: {LINK: s}`` as the std of each of MODEL_ERROR_PARAMETERS (unlisted: 0)."""
    given = _by_name(
        path,
        "monte_carlo.model_error",
        value,
        tuple(MODEL_ERROR_BODIES),
        "a body (a link with mass) of config/mechanisms/2rpr/robot.urdf",
        positive=False,
        below=MODEL_ERROR_STD_LIMIT,
    )
    body = {k: link for link, k in MODEL_ERROR_BODIES.items()}
    return tuple(given.get(body[int(name[1:])], 0.0) for name in MODEL_ERROR_PARAMETERS)


def _axes(path: Path, grid: Any) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """The ``grid`` mapping as (key, values) in file order, each axis checked by its range."""
    if not isinstance(grid, dict) or not grid:
        raise StudyError(
            f"{path}: grid must map at least one key ({', '.join(GRID_KEYS)}) to its values"
        )
    axes = []
    for key, spec in grid.items():
        if isinstance(spec, list) and spec:
            bad = [v for v in spec if isinstance(v, bool) or not isinstance(v, (int, float))]
            if bad:
                raise StudyError(f"{path}: grid.{key} holds {bad[0]!r}, not a number")
            text = ",".join(repr(float(v)) for v in spec)
        elif isinstance(spec, str):
            text = spec
        else:
            raise StudyError(
                f"{path}: grid.{key}={spec!r} must be a non-empty list of numbers "
                "or a range 'start:stop:step'"
            )
        try:
            _, values = parse_axis(f"{key}={text}", GRID_KEYS)
        except SweepError as exc:
            raise StudyError(f"{path}: grid: {exc}") from None
        if key == "delay_steps" and any(v != round(v) for v in values):
            raise StudyError(f"{path}: grid.delay_steps={spec!r} must hold whole numbers of steps")
        if len(set(values)) != len(values):
            raise StudyError(f"{path}: grid.{key}={spec!r} lists a value twice")
        axes.append(
            (str(key), tuple(int(v) for v in values) if key == "delay_steps" else tuple(values))
        )
    return tuple(axes)


def _success(path: Path, data: Any, base: Scenario) -> SuccessCriterion:
    """The ``success`` mapping; ``effort_limits: controller`` takes the base scenario's."""
    data = _check_keys(path, "success", data, set(), _SUCCESS_KEYS)
    if not data:
        raise StudyError(
            f"{path}: success must give at least one of {', '.join(sorted(_SUCCESS_KEYS))}"
        )
    limits = data.get("effort_limits")
    if limits == "controller":
        limits = tuple(float(v) for v in base.controller.effort_limits)
    elif limits is not None:
        if isinstance(limits, str):
            raise StudyError(
                f"{path}: success.effort_limits={limits!r} must be 'controller', "
                "three numbers > 0 [N.m, N, N] or a mapping by actuated joint "
                f"({', '.join(ACTUATED_JOINT_NAMES)})"
            )
        limits = _per_name(
            path,
            "success.effort_limits",
            limits,
            ACTUATED_JOINT_NAMES,
            "an actuated joint of the 2-RPR",
            positive=True,
        )
    bound = data.get("error_after_crossing")
    if bound is not None:
        bound = _per_name(
            path,
            "success.error_after_crossing",
            bound,
            TASK_NAMES,
            "a task coordinate of the 2-RPR",
            positive=True,
        )
    flags = {}
    for key in ("no_saturation", "cross_every_singularity"):
        value = data.get(key, False)
        if not isinstance(value, bool):
            raise StudyError(f"{path}: success.{key}={value!r} must be true or false")
        flags[key] = value
    return SuccessCriterion(limits, bound, **flags)


def _relative(study_path: Path, value: Any, key: str) -> Path:
    """A file named by the study file, relative to the study file's directory."""
    if not isinstance(value, str) or not value:
        raise StudyError(f"{study_path}: {key}={value!r} must be a file name")
    path = Path(value)
    return path if path.is_absolute() else (study_path.parent / path).resolve()


def _digest(path: Path) -> str:
    """The sha256 of a file's bytes (hex); StudyError if it cannot be read."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as exc:
        raise StudyError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def load_study(path: Path) -> Study:
    """Read and validate a study file; StudyError (one sentence) on the first problem.

    The base scenario is loaded and checked as rpr-sim does (a mechanism's scenario is
    refused: studies run the hand-derived 2-RPR), every grid point's scenario is built (so
    a dt that does not fit the duration is found here), and the number of runs is bounded
    by :data:`MAX_RUNS`.
    """
    path = Path(path)
    try:
        data = read_yaml(path)
    except ConfigError as exc:
        raise StudyError(str(exc)) from None
    data = _check_keys(path, "", data, _TOP_KEYS, _OPTIONAL_TOP_KEYS)
    sim_args: list[str] = []
    files = {}
    for key, option in (
        ("scenarios_file", "--scenarios-file"),
        ("manipulator_file", "--manipulator-file"),
    ):
        if key in data:
            files[key] = _relative(path, data[key], key)
            if not files[key].is_file():
                raise StudyError(
                    f"{path}: {key}={data[key]!r} names {files[key]}, which is not a file "
                    "(the name is relative to the study file's directory)"
                )
            sim_args += [option, str(files[key])]
    manipulator_file = files.get("manipulator_file", config_dir() / "manipulator.yaml")
    scenarios_file = files.get("scenarios_file", config_dir() / "scenarios.yaml")
    base_id = str(data["base"])
    try:
        plant = load_manipulator(manipulator_file)
    except ConfigError as exc:
        raise StudyError(f"{path}: {exc}") from None
    try:
        # only the base must be valid; the file's other broken scenarios are warned about
        scenarios = load_scenarios(scenarios_file, plant, base_id, lambda m: warn(PROG, m))
    except ConfigError as exc:
        raise StudyError(f"{path}: base={data['base']!r}: {exc}") from None
    sampling = data.get("sampling", "zoh")
    if sampling not in SAMPLINGS:
        raise StudyError(f"{path}: sampling={sampling!r} is not one of {', '.join(SAMPLINGS)}")
    base = scenarios[base_id]
    if base.mechanism is not None:
        raise StudyError(
            f"{path}: base={data['base']!r} runs the mechanism {base.mechanism.name!r}, and "
            "studies run only the hand-derived 2-RPR until issue 22 (every tool takes any "
            f"mechanism, studies among them); run it with rpr-sim --scenario {base_id}"
        )
    axes = _axes(path, data["grid"])
    mc = _check_keys(path, "monte_carlo", data["monte_carlo"], _MC_KEYS, _OPTIONAL_MC_KEYS)
    samples = _integer(path, "monte_carlo.samples", mc["samples"], 1)
    seed = _integer(path, "monte_carlo.seed", mc["seed"], 0)
    noise_std = None
    if "noise" in mc:
        noise = _check_keys(path, "monte_carlo.noise", mc["noise"], _NOISE_KEYS, {"distribution"})
        if noise.get("distribution", "gaussian") not in _NOISE_DISTRIBUTIONS:
            raise StudyError(
                f"{path}: monte_carlo.noise.distribution={noise['distribution']!r} is not one of "
                f"{', '.join(_NOISE_DISTRIBUTIONS)}"
            )
        noise_std = _noise_std(path, noise["std"])
    parameter_error = None
    if "parameter_error" in mc:
        pe = _check_keys(
            path, "monte_carlo.parameter_error", mc["parameter_error"], _PARAMETER_ERROR_KEYS
        )
        if pe["distribution"] not in PARAMETER_ERROR_DISTRIBUTIONS:
            raise StudyError(
                f"{path}: monte_carlo.parameter_error.distribution={pe['distribution']!r} is not "
                f"one of {', '.join(PARAMETER_ERROR_DISTRIBUTIONS)}"
            )
        width = pe["width"]
        top = 1.0 if pe["distribution"] == "uniform" else MODEL_ERROR_STD_LIMIT
        if isinstance(width, bool) or not isinstance(width, (int, float)) or not 0 <= width < top:
            raise StudyError(
                f"{path}: monte_carlo.parameter_error.width={width!r} must be in [0, {top:g}) "
                f"for the {pe['distribution']} distribution (factors stay > 0)"
            )
        parameter_error = (pe["distribution"], float(width))
    model_error = None
    if "model_error" in mc:
        if parameter_error is not None:
            raise StudyError(
                f"{path}: monte_carlo gives both parameter_error (one width for every body) and "
                "model_error (a standard deviation per body); give one of them"
            )
        model_error = _model_error(path, mc["model_error"])
    keys = [k for k, _ in axes]
    if "noise_scale" in keys and noise_std is None:
        raise StudyError(f"{path}: grid.noise_scale needs monte_carlo.noise (the std it scales)")
    uncertain = noise_std is not None and any(noise_std) or "delay_steps" in keys
    if sampling != "zoh" and uncertain:
        raise StudyError(
            f"{path}: sampling={sampling!r} takes no measurement noise or command delay; use zoh"
        )
    success = _success(path, data["success"], base)
    study = Study(
        name=path.stem,
        base=base,
        plant=plant,
        sampling=sampling,
        axes=axes,
        samples=samples,
        seed=seed,
        noise_std=noise_std,
        parameter_error=parameter_error,
        model_error=model_error,
        success=success,
        sim_args=("--scenario", base_id, *sim_args),
        chunk_runs=_integer(path, "chunk_runs", data["chunk_runs"], 2)
        if "chunk_runs" in data
        else None,
        inputs=tuple(
            (what, str(file), _digest(file))
            for what, file in (
                ("study file", path.resolve()),
                ("scenario file", scenarios_file),
                ("manipulator file", manipulator_file),
            )
        ),
    )
    if study.runs > MAX_RUNS:
        raise StudyError(
            f"{path}: the study has {study.runs} runs; at most {MAX_RUNS} are accepted"
        )
    for point in study.points:
        settings = {k: v for k, v in point.items() if k in SETTING_KEYS}
        try:
            scenario = sweep_scenario(base, settings)
        except ValueError as exc:
            raise StudyError(f"{path}: grid point {settings}: {exc}") from None
        if scenario.dt > scenario.duration:
            raise StudyError(
                f"{path}: grid.dt={scenario.dt!r} s must not exceed the scenario's "
                f"duration={scenario.duration!r} s"
            )
    return study


def _abs(values: Sequence[float]) -> list[float]:
    return [abs(float(v)) for v in values]


def run_figures(
    study: Study, scenario: Scenario, uncertainty: Uncertainty, series: TimeSeries
) -> dict[str, Any]:
    """The figures a study keeps of one run (the series stay in the worker).

    ``peak_effort`` (3,) largest |effort| [N.m, N, N]; ``final_error`` (3,)
    |error| at the end; ``error_after_crossing`` (3,) the largest |error|
    after the last crossing -- from the exit of its neighbourhood, or from
    the sample nearest the singularity if the run never left it (the whole
    run from 0.3 s when the path has no crossing) [mm, mm, deg];
    ``saturated_steps``; ``crossings`` planned, ``crossed``: of the crossing
    windows those in which the plant's |A| (Eq. 4.104) changed sign;
    ``max_effort_step`` (3,) or None; ``diverged`` None.
    """
    plan = scenario.plan(controller_model(scenario, study.plant, uncertainty))
    times = [c.t for c in plan.crossings]
    metrics = compute_metrics(series, times)
    err = np.abs(error_report_units(series.error))
    if times:
        exit_ = metrics["t_exit_per_crossing"][-1]
        start_t = metrics["t_singular_per_crossing"][-1] if exit_ is None else exit_
        after = _abs(err[series.t >= start_t].max(axis=0))
    else:
        after = metrics["max_abs_error_after_0_3s"] or _abs(err.max(axis=0))
    sign = np.sign(drive_determinant(study.plant, series.q))
    windows = crossing_windows(series.t, times)
    step = metrics["max_effort_step"]
    return {
        "peak_effort": _abs(metrics["max_effort"]),
        "final_error": _abs(metrics["ss_error_after"]),
        "error_after_crossing": after,
        "saturated_steps": metrics["saturated_steps"],
        "crossings": len(times),
        "crossed": sum(int(sign[w.start] != sign[w.stop - 1]) for w in windows),
        "max_effort_step": None if step is None else _abs(step),
        "diverged": None,
    }


def _record(study: Study, spec: RunSpec, metrics: dict[str, Any]) -> dict[str, Any]:
    failures = study.success.failures(metrics)
    return {
        "run": spec.index,
        "point": spec.point,
        "sample": spec.sample,
        "settings": spec.settings,
        "draws": spec.draws,
        "metrics": metrics,
        "success": not failures,
        "failures": failures,
    }


def _diverged(message: str) -> dict[str, Any]:
    return {
        "peak_effort": None,
        "final_error": None,
        "error_after_crossing": None,
        "saturated_steps": None,
        "crossings": None,
        "crossed": None,
        "max_effort_step": None,
        "diverged": message,
    }


def _simulate(study: Study, specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """The records of ``specs`` run as one batch; a batch that fails is split in halves.

    A batch of one runs as a batch of two copies: :func:`~rpr_analysis.offline.simulate_batch`
    runs one scenario as one state (different from a batch in the last bits), and a run's
    figures must not depend on its chunk.  A run that fails alone is recorded as diverged.
    """
    scenarios = [study.scenario(s) for s in specs]
    uncertainties = [study.uncertainty(s) for s in specs]
    copies = 2 if len(specs) == 1 else 1
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging run overflows
            series = simulate_batch(
                scenarios * copies, study.plant, study.sampling, uncertainties * copies
            )
        if not all(np.isfinite(s.q).all() and np.isfinite(s.efforts).all() for s in series):
            raise ArithmeticError("the state or the efforts are not finite")
    except (ValueError, ArithmeticError) as exc:
        if len(specs) == 1:
            return [_record(study, specs[0], _diverged(str(exc)))]
        half = len(specs) // 2
        return _simulate(study, specs[:half]) + _simulate(study, specs[half:])
    return [
        _record(study, spec, run_figures(study, sc, u, s))
        for spec, sc, u, s in zip(specs, scenarios, uncertainties, series)
    ]


def run_chunk(study: Study, indices: Sequence[int]) -> list[str]:
    """A Dask task: simulate the runs ``indices`` (one dt) as one batch; their JSON lines."""
    points = study.points
    records = _simulate(study, [study.run(i, points) for i in indices])
    return [json.dumps(r, separators=(",", ":")) for r in records]


def plan_chunks(study: Study, indices: Sequence[int], workers: int) -> list[list[int]]:
    """Split runs into chunks of one dt each, of at most :data:`TASK_RUN_STEPS` run-steps.

    (or of at most the study file's ``chunk_runs`` runs, when it gives one).
    Each dt's runs are cut into nearly equal chunks: :data:`CHUNK_ROUNDS` per worker
    unless that makes them smaller than :data:`EFFICIENT_CHUNK_RUNS`, at least ``workers``
    of them (when there are enough runs) and a multiple of ``workers`` when there are
    more; no chunk holds a single run unless its dt has only one.  How the runs are cut
    changes none of their figures.
    """
    points = study.points
    groups: dict[float, list[int]] = {}
    for i in sorted(indices):
        groups.setdefault(points[i // study.samples].get("dt", study.base.dt), []).append(i)
    chunks = []
    for dt, members in groups.items():
        steps = int(round(study.base.duration / dt))
        largest = study.chunk_runs or max(2, TASK_RUN_STEPS // max(steps, 1))
        rounds = math.ceil(len(members) / (CHUNK_ROUNDS * workers))
        target = min(largest, max(EFFICIENT_CHUNK_RUNS, rounds))
        count = max(math.ceil(len(members) / target), min(workers, len(members) // 2), 1)
        if count > workers:  # whole rounds: every worker gets as many chunks
            count = math.ceil(count / workers) * workers
        size = math.ceil(len(members) / count)
        pieces = [members[k : k + size] for k in range(0, len(members), size)]
        if len(pieces) > 1 and len(pieces[-1]) == 1:
            last = pieces.pop()  # first: ``pieces[-2] += pieces.pop()`` indexes before the pop
            pieces[-1] += last
        chunks += pieces
    return chunks


_RECORD_KEYS = ("run", "point", "sample", "settings", "draws", "metrics", "success", "failures")
_TRIPLE_METRICS = ("peak_effort", "final_error", "error_after_crossing", "max_effort_step")
_COUNT_METRICS = ("saturated_steps", "crossings", "crossed")


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _numbers_of(value: Any, count: int) -> bool:
    return (
        isinstance(value, list)
        and len(value) == count
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


def _metrics_problem(metrics: Any) -> str | None:
    """Why ``metrics`` is not what :func:`run_figures` (or a diverged run) gives, or None."""
    keys = ("diverged", *_TRIPLE_METRICS, *_COUNT_METRICS)
    if not isinstance(metrics, dict) or set(metrics) != set(keys):
        return f"metrics must hold exactly {', '.join(keys)}"
    if metrics["diverged"] is not None:
        if not isinstance(metrics["diverged"], str) or any(
            metrics[k] is not None for k in keys[1:]
        ):
            return "metrics of a diverged run must be null but for the 'diverged' text"
        return None
    for key in _TRIPLE_METRICS:
        value = metrics[key]
        if not (value is None and key == "max_effort_step") and not _numbers_of(value, 3):
            return f"metrics.{key}={value!r} is not three numbers"
    for key in _COUNT_METRICS:
        if not _whole(metrics[key]) or metrics[key] < 0:
            return f"metrics.{key}={metrics[key]!r} is not a whole number >= 0"
    return None


def _record_problem(study: Study, points: Sequence[dict[str, float]], record: Any) -> str | None:
    """Why a runs.jsonl record is not one of ``study``'s runs as :func:`run_chunk` writes it."""
    if not isinstance(record, dict) or set(record) != set(_RECORD_KEYS):
        return f"it is not a run record (a JSON object of exactly {', '.join(_RECORD_KEYS)})"
    index = record["run"]
    if not _whole(index) or not 0 <= index < study.runs:
        return f"run={index!r} is not a run of the study (0 to {study.runs - 1})"
    point = index // study.samples
    if (
        record["point"] != point
        or not _whole(record["point"])
        or record["sample"] != index % study.samples
        or not _whole(record["sample"])
        or json.dumps(record["settings"]) != json.dumps(points[point])
    ):
        return f"run {index} has the grid point, sample or settings of another study"
    draws = record["draws"]
    factors = study.parameter_error is not None or study.model_error is not None
    if (
        not isinstance(draws, dict)
        or set(draws) != ({"noise_seed", "model_factors"} if factors else {"noise_seed"})
        or not _whole(draws["noise_seed"])
        or (factors and not _numbers_of(draws["model_factors"], len(MODEL_ERROR_PARAMETERS)))
    ):
        return f"draws={draws!r} are not the draws of a run of this study"
    problem = _metrics_problem(record["metrics"])
    if problem is not None:
        return problem
    failures = record["failures"]
    if not isinstance(failures, list) or not all(f in CRITERIA for f in failures):
        return f"failures={failures!r} is not a list of {', '.join(CRITERIA)}"
    if not isinstance(record["success"], bool) or record["success"] != (not failures):
        return f"success={record['success']!r} does not say whether failures is empty"
    return None


def read_runs(path: Path, study: Study) -> dict[int, str]:
    """The complete lines of a runs.jsonl of ``study`` by run index (a torn last line is left out).

    Every line is checked first (a JSON object of one of the study's runs, its grid point,
    sample and settings, with the figures :func:`run_chunk` writes); the same line twice
    counts once.  StudyError naming the file and the line number on the first other line.
    """
    out: dict[int, str] = {}
    first: dict[int, int] = {}
    if not path.exists():
        return out
    points = study.points
    with open(path, "rb") as fh:
        for number, raw in enumerate(fh, 1):
            if not raw.endswith(b"\n"):
                break
            try:
                line = raw.decode().rstrip("\n")
                record = json.loads(line)
            except ValueError:
                problem: str | None = "it is not a line of JSON"
            else:
                problem = _record_problem(study, points, record)
            if problem is None and out.get(record["run"], line) != line:
                problem = f"run {record['run']} is also on line {first[record['run']]}, otherwise"
            if problem is not None:
                raise StudyError(
                    f"{path}: line {number}: {problem}; the file is left as it is "
                    "(correct or delete the line, or give --restart to start the study over)"
                )
            first.setdefault(record["run"], number)
            out.setdefault(record["run"], line)
    return out


class RunProgress(ProgressLine):
    """``runs 1200 / 10000 (12 %)  480 runs/s  ETA 18 s``: a :class:`ProgressLine` on stderr."""

    def __init__(self, total: int, done: int, stream: TextIO | None = None) -> None:
        super().__init__(stream)
        self.total, self.done, self.start_done = total, done, done
        self.started = time.monotonic()

    def add(self, runs: int) -> None:
        """Count ``runs`` more finished; show the line if it is due or the study is complete."""
        self.done += runs
        now = time.monotonic()
        if not self.due(now) and self.done < self.total:
            return
        rate = (self.done - self.start_done) / max(now - self.started, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        self.write(
            now,
            f"  runs {self.done} / {self.total} ({100.0 * self.done / self.total:.0f} %)  "
            f"{rate:.0f} runs/s  ETA {eta:.0f} s",
        )


def _quantiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    q = np.quantile(values, QUANTILES)
    return {
        **{f"q{round(100 * p):02d}": float(v) for p, v in zip(QUANTILES, q)},
        "max": max(values),
    }


_SUMMARY_METRICS: dict[str, tuple[str, ...]] = {
    "peak_effort": ("T1", "F1", "F2"),
    "error_after_crossing": ("x_P", "y_P", "theta3"),
    "final_error": ("x_P", "y_P", "theta3"),
}


def summarize(study: Study, records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The summary: success rate and metric quantiles per grid point, the worst runs."""
    points = study.points
    by_point: list[list[dict[str, Any]]] = [[] for _ in points]
    for r in records:
        by_point[r["point"]].append(r)
    point_summaries = []
    for settings, members in zip(points, by_point):
        ok = [r for r in members if r["metrics"]["diverged"] is None]
        quantiles = {
            f"{key}_{name}": _quantiles([r["metrics"][key][j] for r in ok])
            for key, names in _SUMMARY_METRICS.items()
            for j, name in enumerate(names)
        }
        quantiles["saturated_steps"] = _quantiles(
            [float(r["metrics"]["saturated_steps"]) for r in ok]
        )
        point_summaries.append(
            {
                "settings": settings,
                "runs": len(members),
                "success_rate": sum(r["success"] for r in members) / len(members),
                "failures": {c: sum(c in r["failures"] for r in members) for c in CRITERIA},
                "quantiles": quantiles,
            }
        )
    ranked = sorted(records, key=lambda r: (-study.success.margin(r["metrics"]), r["run"]))
    worst = [
        {
            "run": r["run"],
            "settings": r["settings"],
            "draws": r["draws"],
            "failures": r["failures"],
            "margin": None if r["metrics"]["diverged"] else study.success.margin(r["metrics"]),
            "command": study.sim_command(study.run(r["run"], points)),
        }
        for r in ranked[:WORST_RUNS]
    ]
    return {
        "study": study.name,
        "runs": len(records),
        "success_rate": sum(r["success"] for r in records) / len(records),
        "axes": {k: list(v) for k, v in study.axes},
        "samples": study.samples,
        "points": point_summaries,
        "worst_runs": worst,
    }


def write_figures(
    study: Study, summary: dict[str, Any], records: Sequence[dict], directory: Path
) -> list[Path]:
    """Success-rate heatmaps over every pair of axes with several values, metric distributions."""
    # matplotlib only here: every Dask worker imports this module to run its chunks.
    from rpr_analysis.plots import metric_distribution_figure, success_heatmap

    varied = [k for k, v in study.axes if len(v) > 1]
    rates = [p["success_rate"] for p in summary["points"]]
    settings = [p["settings"] for p in summary["points"]]
    written = [
        success_heatmap(settings, rates, dict(study.axes), a, b, directory / f"success-{a}-{b}.png")
        for a, b in itertools.combinations(varied, 2)
    ]
    labels = [
        ", ".join(f"{k}={v:g}" for k, v in s.items() if k in varied) or "base" for s in settings
    ]
    for key, names, unit in (
        ("peak_effort", ("T1", "F1", "F2"), ("N.m", "N", "N")),
        ("error_after_crossing", ("x_P", "y_P", "theta3"), ("mm", "mm", "deg")),
    ):
        values = [
            [
                [
                    r["metrics"][key][j]
                    for r in records
                    if r["point"] == p and r["metrics"][key] is not None
                ]
                for p in range(len(settings))
            ]
            for j in range(3)
        ]
        limits = study.success.effort_limits if key == "peak_effort" else study.success.error_bound
        written.append(
            metric_distribution_figure(
                labels, values, names, unit, limits, key.replace("_", " "), directory / f"{key}.png"
            )
        )
    return written


_INPUTS = "inputs.json"
_STUDY_FILES = ("study.yaml", _INPUTS, "runs.jsonl", "summary.json", "figures")
"""What DIR holds of a study (``--restart`` moves them to ``DIR/previous/``)."""


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``rpr-study``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Robustness study of the switching controller: a grid of settings times "
        "Monte Carlo draws of noise and model error, run on Dask (a local cluster by default).",
    )
    parser.add_argument("study", type=Path, metavar="STUDY.yaml", help="the study file")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output directory (default studies/<study name>); one rpr-study at a time "
        "may use it (a lock), another is refused",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes of the local cluster (default: one per core; more than the "
        "cores this process may use are cut to that number, with a warning)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on an existing Dask cluster at tcp://HOST:PORT or HOST:PORT "
        "(dask scheduler / dask worker)",
    )
    again = parser.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="complete the study in DIR: run only the missing runs; refused if a file the study "
        "reads (the study file, its scenario file, its manipulator file) is not the one the "
        f"study began with (DIR/{_INPUTS} holds their sha256) or a line of DIR/runs.jsonl "
        "is not one of its runs",
    )
    again.add_argument(
        "--restart",
        action="store_true",
        help="start the study in DIR over: what DIR holds of a study (study.yaml, "
        f"{_INPUTS}, runs.jsonl, summary.json, figures/) is moved to DIR/previous/ "
        "(replacing an older one)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress line and no table")
    return parser


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _scheduler_problem(address: str) -> str | None:
    """Why ``address`` is not a scheduler address tcp://HOST:PORT or HOST:PORT, or None."""
    scheme, separator, rest = address.rpartition("://")
    host, colon, port = rest.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    number = int(port) if port.isascii() and port.isdigit() else 0
    if (separator and scheme != "tcp") or not colon or not host or not 1 <= number <= 65535:
        return (
            f"--scheduler {address}: give tcp://HOST:PORT or HOST:PORT with a PORT in "
            "1-65535, e.g. tcp://127.0.0.1:8786"
        )
    return None


def _remove_if_empty(directory: Path) -> None:
    with contextlib.suppress(OSError):
        directory.rmdir()


def _lock(directory: Path, stack: contextlib.ExitStack) -> str | None:
    """Hold an exclusive lock (flock) on DIR, created if missing, until ``stack`` closes.

    Why not, in one sentence: another rpr-study holds it, or DIR cannot be made.  A DIR
    made here is removed at the close if nothing was written into it.
    """
    try:
        directory.mkdir()
    except FileExistsError:
        pass
    except OSError as exc:
        return f"--out {directory}: cannot be created ({exc.strerror or exc})"
    else:
        stack.callback(_remove_if_empty, directory)
    try:
        descriptor = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        return f"--out {directory}: cannot be opened ({exc.strerror or exc})"
    stack.callback(os.close, descriptor)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return (
            f"--out {directory} is in use by another rpr-study (it holds the directory's lock); "
            "wait for it to end, or give another --out"
        )
    return None


def _resume_problem(args: argparse.Namespace, study: Study) -> str | None:
    """Why DIR cannot take this study now (one sentence), or None; nothing is written."""
    copy, record = args.out / "study.yaml", args.out / _INPUTS
    if args.resume:
        if not copy.exists():
            return f"--resume: {args.out} holds no study (no study.yaml); run without --resume"
        try:
            began = json.loads(record.read_text())
        except (OSError, ValueError):
            return (
                f"--resume: {record} is missing or unreadable, so the files the study in "
                f"{args.out} began with cannot be compared; give --restart to start it over, "
                "or another --out"
            )
        for what, path, digest in study.inputs:
            entry = began.get(what) if isinstance(began, dict) else None
            if isinstance(entry, dict) and entry.get("sha256") == digest:
                continue
            was = entry.get("path") if isinstance(entry, dict) else None
            if was == path:
                change = f"changed since the study in {args.out} began"
            else:
                change = f"is not the one the study in {args.out} began with ({was})"
            return (
                f"--resume: the {what} {path} {change} (sha256 recorded in {record}); "
                "give --restart to start the study over, or another --out"
            )
        return None
    if not args.restart and (copy.exists() or (args.out / "runs.jsonl").exists()):
        return (
            f"--out {args.out} already holds a study; give --resume to complete it, "
            "--restart to start it over, or another --out"
        )
    return None


class _WriteError(Exception):
    """An output that cannot be written; the text names it."""


@contextlib.contextmanager
def _writing(path: Path) -> Iterator[None]:
    """An OSError inside becomes a _WriteError naming ``path``."""
    try:
        yield
    except OSError as exc:
        raise _WriteError(f"cannot write {path} ({exc.strerror or exc})") from None


def _write_file(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all: a temporary file beside it, synced, renamed over it."""
    temporary = path.with_name(path.name + ".tmp")
    with _writing(path):
        try:
            with open(temporary, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(temporary, path)
        finally:
            temporary.unlink(missing_ok=True)


def _begin(study: Study, args: argparse.Namespace) -> None:
    """Make DIR hold a new study: the sha256 of its inputs, then a copy of the study file.

    With ``--restart`` what DIR held of a study is first moved to DIR/previous/ (an
    older one removed).  _WriteError naming the file that cannot be written.
    """
    out = args.out
    held = [out / name for name in _STUDY_FILES if (out / name).exists()]
    if args.restart and held:
        previous = out / "previous"
        with _writing(previous):
            if previous.exists():
                shutil.rmtree(previous)
            previous.mkdir()
            for path in held:
                os.replace(path, previous / path.name)
    inputs = {what: {"path": path, "sha256": digest} for what, path, digest in study.inputs}
    _write_file(out / _INPUTS, (json.dumps(inputs, indent=1) + "\n").encode())
    _write_file(out / "study.yaml", Path(args.study).read_bytes())  # last: DIR holds a study


def _client(args: argparse.Namespace, stack: contextlib.ExitStack) -> Any:
    """The Dask client of the cluster at --scheduler, or of a new local one; closed by ``stack``.

    The local cluster's threads and worker processes inherit the signal mask of the thread
    that starts them: SIGINT is blocked meanwhile, so a Ctrl-C (which the terminal sends to
    the whole process group) reaches this thread alone, whose ``stack`` then stops them in
    order.  Its scheduler's HTTP server (there is no dashboard) takes a free port.
    """
    from multiprocessing import resource_tracker

    from distributed import Client, LocalCluster

    if args.scheduler is not None:
        return stack.enter_context(Client(args.scheduler, timeout="30s"))
    resource_tracker.ensure_running()  # here: the thread that starts it unblocks SIGINT
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        cluster = stack.enter_context(
            LocalCluster(
                n_workers=args.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.CRITICAL,
            )
        )
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    return stack.enter_context(Client(cluster))


def _execute(
    study: Study, args: argparse.Namespace, client: Any, missing: list[int], done: dict[int, str]
) -> None:
    """Run the missing runs' chunks; append each chunk's lines to runs.jsonl and ``done``."""
    from distributed import as_completed

    workers = max(1, sum(client.nthreads().values()))
    runs_path = args.out / "runs.jsonl"
    progress = None if args.quiet else RunProgress(study.runs, study.runs - len(missing))
    chunks = {}
    for i, chunk in enumerate(plan_chunks(study, missing, workers)):
        key = f"rpr-study-{os.getpid()}-{time.time_ns()}-{i}"
        chunks[key] = (client.submit(run_chunk, study, chunk, key=key, retries=2), chunk)
    try:
        with _writing(runs_path):
            out = open(runs_path, "ab", buffering=0)  # unbuffered: no write left for close()
        with out:
            for future in as_completed([f for f, _ in chunks.values()]):
                lines = future.result()
                data = memoryview("".join(line + "\n" for line in lines).encode())
                with _writing(runs_path):
                    while data:
                        data = data[out.write(data) :]
                    os.fsync(out.fileno())
                done.update(zip(chunks[future.key][1], lines))
                if progress is not None:
                    progress.add(len(lines))
    finally:
        for future, _ in chunks.values():
            future.cancel()
        if progress is not None:
            progress.close()


def _finish(study: Study, out: Path, lines: dict[int, str], quiet: bool) -> None:
    """Write runs.jsonl sorted by run index, summary.json and the figures; print the summary."""
    order = sorted(lines)
    _write_file(out / "runs.jsonl", "".join(lines[i] + "\n" for i in order).encode())
    records = [json.loads(lines[i]) for i in order]
    summary = summarize(study, records)
    _write_file(out / "summary.json", (json.dumps(summary, indent=1) + "\n").encode())
    with _writing(out / "figures"):
        figures = write_figures(study, summary, records, out / "figures")
    if quiet:
        return
    keys = [k for k, _ in study.axes]
    print(f"{study.runs} runs of {study.name}: success rate {summary['success_rate']:.3f}")
    print("  ".join(f"{k:>12}" for k in keys) + "  success")
    for p in summary["points"]:
        print("  ".join(f"{p['settings'][k]:>12g}" for k in keys) + f"  {p['success_rate']:7.3f}")
    print("worst runs (rpr-sim reproduces each alone):")
    for w in summary["worst_runs"]:
        print(f"  run {w['run']} ({', '.join(w['failures']) or 'success'}): {w['command']}")
    print(
        f"wrote {out / 'summary.json'} and {len(figures)} figures to {out / 'figures'}",
        file=sys.stderr,
    )


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rpr-study`` with ``argv`` (default: the process' arguments).

    Returns
    -------
    int
        0 on success; 2 for a bad study file or option, an output that cannot
        be written, a DIR another rpr-study holds, a ``--resume`` whose inputs
        changed or whose runs.jsonl holds a line that is not one of the study's
        runs, or a scheduler that cannot be reached (one ``rpr-study: error:
        ...`` line, nothing run); 1 if a chunk failed for another reason than
        its runs, or an output could not be written after the runs began (the
        finished runs are kept); 130 if interrupted (the finished runs are
        kept: ``--resume`` completes the study).
    """
    args = build_parser().parse_args(argv)
    if args.workers is not None and args.workers < 1:
        return fail(PROG, f"--workers {args.workers} must be >= 1")
    problem = None if args.scheduler is None else _scheduler_problem(args.scheduler)
    if problem is not None:
        return fail(PROG, problem)
    if args.scheduler is None:
        cores = _cores()
        if args.workers is not None and args.workers > cores:
            plural = "s" if cores > 1 else ""
            warn(
                PROG,
                f"--workers {args.workers} is more than the {cores} core{plural} this process "
                f"may use; starting {cores} worker{plural}",
            )
        args.workers = min(args.workers or cores, cores)
    try:
        study = load_study(args.study)
    except StudyError as exc:
        return fail(PROG, str(exc))
    if args.out is None:
        args.out = Path("studies") / study.name
    problem = output_problem([], [("--out", args.out)])
    if problem is not None:
        return fail(PROG, problem)
    with contextlib.ExitStack() as stack:
        problem = _lock(args.out, stack) or _resume_problem(args, study)
        if problem is not None:
            return fail(PROG, problem)
        try:
            done = {} if args.restart else read_runs(args.out / "runs.jsonl", study)
        except StudyError as exc:
            return fail(PROG, str(exc))
        missing = sorted(set(range(study.runs)) - set(done))
        if missing:
            try:
                client = _client(args, stack)
            except (OSError, TimeoutError) as exc:
                return fail(PROG, f"--scheduler {args.scheduler}: cannot be reached ({exc})")
            try:
                if not args.resume:  # DIR's copy of the study once the cluster is there
                    _begin(study, args)
            except _WriteError as exc:
                return fail(PROG, f"{exc}; nothing was run")
            try:
                _truncate_torn_line(args.out / "runs.jsonl")
                _execute(study, args, client, missing, done)
            except _WriteError as exc:
                return fail(PROG, f"{exc}; the runs written are kept: --resume completes them", 1)
            except Exception as exc:  # a task that failed for another reason than its runs
                return fail(
                    PROG,
                    f"a chunk failed ({type(exc).__name__}: {exc}); --resume runs what is missing",
                    1,
                )
        try:
            _finish(study, args.out, done, args.quiet)
        except _WriteError as exc:
            return fail(PROG, f"{exc}; every run is in runs.jsonl: --resume writes the rest", 1)
    return 0


def _truncate_torn_line(path: Path) -> None:
    """Cut a last line without its newline (a client killed while writing it) off the file."""
    if not path.exists():
        return
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end != len(data):
        with _writing(path), open(path, "r+b") as fh:
            fh.truncate(end)


if __name__ == "__main__":
    sys.exit(main())
