"""Measurement noise: the joint positions and velocities a controller sees.

The measured state of step k of a run is the true one plus Gaussian noise,

    q_m = q + s_q * z_k[0:5],    qd_m = qd + s_qd * z_k[5:10],

with s = (s_q, s_qd) the run's standard deviations (10 values: theta1
[rad], zeta1 [m], theta2 [rad], zeta2 [m], theta3 [rad], then the same per
second) and z_k the k-th ten standard normal draws of the run's own
generator, ``numpy.random.default_rng(seed)``; draws are taken in that
order whatever the block size, so a run's noise depends on its seed alone,
not on the batch it runs in, and the plant node (one draw of ten per
published state) and the offline engine (blocks of steps) measure the same
sequence.  A run whose standard deviations are all zero measures the true
state exactly and draws nothing.

Pure numpy; one run (q (5,)) or N runs at once (q (N, 5), std (N, 10), N seeds).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["MEASURED_VALUES", "NOISE_BLOCK", "MeasurementNoise", "check_noise_std"]

MEASURED_VALUES = 10
"""Values measured per state: 5 joint positions, then 5 joint velocities."""

NOISE_BLOCK = 64
"""Steps of draws a batch takes from each generator at once (the sequence does not depend on it)."""


def check_noise_std(std: Sequence[float], name: str = "measurement_noise_std") -> np.ndarray:
    """``std`` as an array (10,) [rad, m, rad, m, rad, then per s]; ValueError naming the value.

    Accepted: 10 finite numbers >= 0, positions then velocities.
    """
    values = np.asarray(std, dtype=float) if _numbers(std) else None
    if values is None or values.shape != (MEASURED_VALUES,):
        raise ValueError(
            f"{name}={list(std) if isinstance(std, Sequence) else std!r} must be "
            f"{MEASURED_VALUES} numbers >= 0: standard deviations of theta1 zeta1 theta2 zeta2 "
            "theta3 [rad, m, rad, m, rad], then of their rates [per s]"
        )
    if not (np.all(np.isfinite(values)) and np.all(values >= 0.0)):
        raise ValueError(f"{name}={values.tolist()!r} must be finite numbers >= 0")
    return values


def _numbers(values: object) -> bool:
    """Whether ``values`` is a sequence of real numbers (not bools, not strings)."""
    return isinstance(values, (Sequence, np.ndarray)) and all(
        isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)
        for v in values
    )


def _check_seed(seed: object) -> int:
    """``seed`` as an int >= 0; ValueError naming it otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"noise_seed={seed!r} must be an integer >= 0")
    return int(seed)


class MeasurementNoise:
    """The noise of one run or N runs; :meth:`measure` takes the next state of each.

    Parameters
    ----------
    std : array_like, shape (10,) or (N, 10)
        Standard deviations [rad, m, rad, m, rad, then per s] (see the module docstring).
    seeds : int or sequence of N ints
        Each run's seed (>= 0).
    """

    def __init__(self, std: Sequence[float] | np.ndarray, seeds: int | Sequence[int]) -> None:
        shape = np.shape(std)
        batch = shape[:-1]
        rows = np.reshape(std, (-1, shape[-1])) if len(shape) == 2 else [std]
        self.std = np.array([check_noise_std(list(r)) for r in rows]).reshape(shape)
        seed_list = list(seeds) if batch else [seeds]
        if len(seed_list) != len(rows):
            raise ValueError(f"{len(seed_list)} noise seeds for {len(rows)} runs")
        self._generators = [
            np.random.default_rng(_check_seed(s)) if np.any(r > 0.0) else None
            for s, r in zip(seed_list, self.std.reshape(-1, MEASURED_VALUES))
        ]
        self.active = any(g is not None for g in self._generators)
        """Whether any run has noise (otherwise :meth:`measure` returns the state itself)."""
        self._batch = batch
        self._block = np.zeros((0, *batch, MEASURED_VALUES))
        self._next = 0

    def _draws(self) -> np.ndarray:
        """The next step's standard normal draws, shape (*batch, 10) (zeros for quiet runs)."""
        if self._next == len(self._block):
            steps = 1 if not self._batch else NOISE_BLOCK
            block = np.zeros((steps, len(self._generators), MEASURED_VALUES))
            for i, generator in enumerate(self._generators):
                if generator is not None:
                    block[:, i] = generator.standard_normal((steps, MEASURED_VALUES))
            self._block = block.reshape(steps, *self._batch, MEASURED_VALUES)
            self._next = 0
        self._next += 1
        return self._block[self._next - 1]

    def measure(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured (q_m, qd_m), shapes of q and qd (5,) or (N, 5), of the next step.

        Each call is the next step k = 0, 1, ... of every run.
        """
        if not self.active:
            return q, qd
        noise = self.std * self._draws()
        return q + noise[..., :5], qd + noise[..., 5:]
