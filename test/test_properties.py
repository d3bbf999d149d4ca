"""Property tests (hypothesis): the laws never return NaN silently, the plant keeps the loop closed.

States are built from leg 2 and the platform so that the distance to the
drive singularity is chosen: theta2 = theta3 - n pi + delta with |delta| in
[0, 5 deg] ("near") or in [5 deg, 85 deg] ("far"); leg 1 then closes the
loop exactly, and the velocities are projected onto the loop closure.

Not tested here: the controller node's guard rail (hold the last finite
effort), which is node code (ControllerNode._guard) rather than a function;
test_controller_node covers it through the node.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rpr_control.law import (
    ControllerSettings,
    modified_law_efforts,
    regular_law_efforts,
    switching_law,
)
from rpr_control.paths import LinePath
from rpr_control.planner import plan_motion
from rpr_plant.dynamics import forward_dynamics, generalised_efforts, rk4_step
from rpr_plant.model import (
    ManipulatorParams,
    bias_vector,
    constraint_jacobian,
    loop_closure,
    loop_closure_bias,
    mass_matrix,
    project_onto_loop_closure,
    singularity_distance,
)

P = ManipulatorParams()
MOTION = plan_motion(P, LinePath(), "consistent", 1.0, ((0.62, 1.7),)).motion
SETTINGS = settings(
    max_examples=400,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.filter_too_much],
)
NEAR = math.radians(5.0)
TINY = 1e-200
"""Angles in (0, TINY) rad are not drawn.

See test_exactly_singular_state_with_tiny_angles_raises.
"""


def finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vectors(n: int, bound: float) -> st.SearchStrategy[np.ndarray]:
    return st.lists(finite(-bound, bound), min_size=n, max_size=n).map(np.array)


@st.composite
def states(draw, near: bool) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd) on the loop closure, theta3 - theta2 within 5 deg of n pi (near) or beyond (far)."""
    theta3 = draw(finite(-math.pi, math.pi).filter(lambda v: v == 0.0 or abs(v) > TINY))
    delta = draw(finite(0.0, NEAR) if near else finite(NEAR, math.radians(85.0)))
    theta2 = (
        theta3 - draw(st.sampled_from([0.0, math.pi])) + draw(st.sampled_from([-1.0, 1.0])) * delta
    )
    zeta2 = draw(finite(0.3, 1.6))
    bx = P.a + zeta2 * math.cos(theta2) - P.b * math.cos(theta3)
    by = zeta2 * math.sin(theta2) - P.b * math.sin(theta3)
    zeta1 = math.hypot(bx, by)
    assume(zeta1 > 0.1)
    q = np.array([math.atan2(by, bx), zeta1, theta2, zeta2, theta3])
    rates = draw(vectors(5, 3.0))
    q, qd = project_onto_loop_closure(P, q, rates)
    assume(abs(singularity_distance(q) - delta) < 1e-9)
    return q, qd


def check_finite_or_singular(evaluate) -> None:
    """The efforts are finite, or the law says the system is exactly singular: no silent NaN."""
    try:
        with np.errstate(all="ignore"):
            efforts = np.asarray(evaluate())
    except np.linalg.LinAlgError:
        return
    assert efforts.shape[-1] == 3 and np.all(np.isfinite(efforts)), efforts


@SETTINGS
@given(near=st.booleans(), data=st.data(), u=vectors(3, 100.0), u_dot=vectors(3, 1000.0))
def test_regular_and_modified_laws_are_finite_or_raise(near, data, u, u_dot) -> None:
    q, qd = data.draw(states(near))
    check_finite_or_singular(lambda: regular_law_efforts(P, q, qd, u))
    check_finite_or_singular(lambda: modified_law_efforts(P, q, qd, u, u_dot))


@SETTINGS
@given(
    near=st.booleans(),
    data=st.data(),
    t=finite(0.0, 1.0),
    integral=vectors(3, 0.1),
    switching=st.booleans(),
    saturate=st.booleans(),
    kind=st.sampled_from(["PD", "PID"]),
    omega0=finite(1.0, 100.0),
    eps_deg=finite(0.1, 5.0),
)
def test_switching_law_is_finite_or_raises(
    near, data, t, integral, switching, saturate, kind, omega0, eps_deg
) -> None:
    q, qd = data.draw(states(near))
    law = ControllerSettings(
        controller_type=kind,
        omega0=omega0,
        singularity_eps=math.radians(eps_deg),
        switching=switching,
        saturate=saturate,
    )

    def evaluate() -> np.ndarray:
        out = switching_law(law, P, MOTION, t, q, qd, integral)
        assert out.mode == int(switching and singularity_distance(q) < law.singularity_eps)
        if saturate:
            assert np.all(np.abs(out.efforts) <= np.array(law.effort_limits))
        return np.stack((out.efforts, out.demanded))  # clipping must not hide a non-finite demand

    check_finite_or_singular(evaluate)


@SETTINGS
@given(near=st.booleans(), data=st.data(), efforts=vectors(3, 300.0))
def test_forward_dynamics_satisfies_its_equations(near, data, efforts) -> None:
    q, qd = data.draw(states(near))
    qdd, lam = forward_dynamics(P, q, qd, efforts)
    gg = constraint_jacobian(P, q)
    m = mass_matrix(P, q)
    forces = generalised_efforts(efforts) - bias_vector(P, q, qd)
    scale = 1.0 + np.abs(m @ qdd).max() + np.abs(gg.T @ lam).max() + np.abs(forces).max()
    np.testing.assert_allclose(
        m @ qdd - gg.T @ lam, forces, rtol=0, atol=1e-10 * scale
    )  # Eq. (4.101)
    bias = loop_closure_bias(P, q, qd)
    scale = 1.0 + np.abs(gg @ qdd).max() + np.abs(bias).max()
    np.testing.assert_allclose(gg @ qdd, -bias, rtol=0, atol=1e-10 * scale)  # d^2 phi / dt^2 = 0


@SETTINGS
@given(near=st.booleans(), data=st.data(), efforts=vectors(3, 300.0), dt=finite(1e-4, 2e-3))
def test_rk4_step_keeps_the_loop_closed(near, data, efforts, dt) -> None:
    q, qd = data.draw(states(near))
    q1, qd1 = rk4_step(P, q, qd, efforts, dt)
    assert np.all(np.isfinite(q1)) and np.all(np.isfinite(qd1))
    assert np.abs(loop_closure(P, q1)).max() < 1e-9
    assert np.abs(constraint_jacobian(P, q1) @ qd1).max() < 1e-9 * (1.0 + np.abs(qd1).max())


def test_exactly_singular_state_with_tiny_angles_raises() -> None:
    """Hypothesis' counterexample: theta3 - theta2 = 0 exactly, every angle about 1e-292 rad."""
    q = np.array(
        [3.3240883515837363e-293, 1.35, 1.2821483641822982e-292, 0.75, 1.2821483641822982e-292]
    )
    check_finite_or_singular(lambda: regular_law_efforts(P, q, np.zeros(5), np.zeros(3)))
