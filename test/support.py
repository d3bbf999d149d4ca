"""Parameter sets and random states shared by the physics and law tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_plant.model import ManipulatorParams, project_onto_loop_closure

__all__ = ["DEFAULT", "OTHER", "PARAM_SETS", "consistent_states"]

DEFAULT = ManipulatorParams()
# Everything different from the defaults, alpha and beta != 0 in particular,
# unequal g_i and masses, so that a dropped or swapped parameter in a closed form shows up.
OTHER = ManipulatorParams(
    a=1.3,
    b=0.45,
    c=0.25,
    alpha=0.3,
    m1=2.5,
    m2=1.2,
    m3=1.7,
    m4=1.1,
    m5=0.8,
    I1=0.06,
    I2=0.025,
    I3=0.045,
    I4=0.035,
    I5=0.015,
    g1=0.12,
    g2=0.18,
    g3=0.16,
    g4=0.11,
    g5=0.21,
    beta=0.2,
    gravity=9.5,
)
PARAM_SETS = [pytest.param(DEFAULT, id="default"), pytest.param(OTHER, id="other")]


def consistent_states(
    p: ManipulatorParams, n: int, seed: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """N random (q, qd) on the loop closure with both legs longer than 0.3 m."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = rng.uniform(-3.0 * math.pi, 3.0 * math.pi, 5)
        q[[1, 3]] = rng.uniform(0.5, 1.5, 2)
        qc, qdc = project_onto_loop_closure(p, q, rng.normal(size=5))
        if qc[3] > 0.3:
            out.append((qc, qdc))
    return out
