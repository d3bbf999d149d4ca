"""Chapter 2's algorithms compiled with numba from a mechanism's generated kernels.

:func:`compile_mechanism` returns a :class:`CompiledMechanism`: forward dynamics (Eq. 2.7
with the acceleration-level closure), one RK4 step with the efforts held (zero-order hold)
followed by the projection onto the loop closure, the regular law's efforts (Eq. 3.18), the
modified law's efforts (Eq. 3.41) and the singularity distance, each for one state (vectors
(m,)) and for a batch (N, m), the batch a loop over runs in compiled code.  They compute what
:mod:`rpr_mechanism.mechanism` and :func:`rpr_mechanism.kinematics.project_onto_closure`
compute (the numpy reference of the tests), with these differences of method, equal to
rounding: the saddle system of the forward dynamics by Gaussian elimination without pivoting
(its pivots are never zero, see ``solve_saddle``), the other linear solves with partial
pivoting, A^T mu = rows (Eq. 2.8) through the K unactuated rows (K x K) and the actuated rows,
the eigenvectors of Eq. (2.9)'s Gram matrix by cyclic Jacobi rotations, and the unitless
singularity distance as the square root of that matrix's smallest eigenvalue.

The kernels are written as arrays in, arrays out
(:func:`rpr_mechanism.derivation.array_kernel_source`, the kernels that serve one algorithm
fused into one function so that their sines and cosines are computed once) and joined with
the algorithms and the mechanism's indices into one Python module per description, in
``compiled/`` of :func:`rpr_mechanism.kernels.cache_directory`; numba keeps its machine code
beside it (``__pycache__``).  Every intermediate of an algorithm lives in one work matrix
(shape ``WORK``; the rows ``AT_*`` of each, views taken by slicing): a batch allocates it
once, one-state calls use one per thread, so no run of a batch touches the heap.  The module's name
and first line carry the description's SHA-256, the engine's and this module's versions, so
a changed description builds anew; a module or a machine-code file that does not load is
built again rather than trusted.  The first use of a description builds it (a progress line
on stderr); a process builds or loads each description once.
"""

from __future__ import annotations

import fcntl
import importlib.util
import os
import re
import sys
import tempfile
import threading
from pathlib import Path
from types import ModuleType

import numpy as np

from rpr_mechanism.kernels import ENGINE_VERSION, cache_directory
from rpr_mechanism.kinematics import ITERATIONS, POSITION_TOLERANCE, KinematicsError
from rpr_mechanism.mechanism import ROW_TIE, Mechanism

__all__ = ["COMPILED_VERSION", "CompiledMechanism", "compile_mechanism", "compiled_path"]

COMPILED_VERSION = "4"
"""This module's version: part of every compiled module's key, raised when the algorithms change."""

_SOLVE = '''
@njit(cache=True, error_model="numpy", inline="always")
def {name}(a, b):
    """b <- x of a x = b ({size} unknowns): Gaussian elimination, partial pivoting (a overwritten).

    The size a constant of the module, so that the compiler unrolls the loops.
    """
    for c in range({size}):
        p = c
        for r in range(c + 1, {size}):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if p != c:
            for j in range(c, {size}):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            b[c], b[p] = b[p], b[c]
        inverse = 1.0 / a[c, c]
        for r in range(c + 1, {size}):
            f = a[r, c] * inverse
            for j in range(c + 1, {size}):
                a[r, j] -= f * a[c, j]
            b[r] -= f * b[c]
    for r in range({size} - 1, -1, -1):
        s = b[r]
        for j in range(r + 1, {size}):
            s -= a[r, j] * b[j]
        b[r] = s / a[r, r]
'''
"""Gaussian elimination for one size: ``solve_joints`` (M unknowns), ``solve_closure`` (K)."""

_SOLVES = (("solve_joints", "M"), ("solve_closure", "K"))

_ALGORITHMS = '''
TOLERANCE = {tolerance!r}
ITERATIONS = {iterations!r}


@njit(cache=True, error_model="numpy", inline="always")
def matrix(work, at, rows, cols):
    """The (rows, cols) view of work's rows from ``at`` (a slice: no reshape, no heap)."""
    return work[at : at + rows, :cols]


@njit(cache=True, error_model="numpy", inline="always")
def vector(work, at, size):
    """The (size,) view of work's row ``at``."""
    return work[at, :size]


@njit(cache=True, error_model="numpy", inline="always")
def solve_saddle(a, b):
    """b <- x of a x = b for a = [[M, -Gamma^G^T], [Gamma^G, 0]] (M + K unknowns; a overwritten).

    Gaussian elimination without pivoting: the first M pivots are those of the mass matrix
    (symmetric positive definite), the last K those of Gamma^G M^-1 Gamma^G^T (positive definite
    while the closure rows are independent), so none is zero.
    """
    for c in range(M + K):
        inverse = 1.0 / a[c, c]
        for r in range(c + 1, M + K):
            f = a[r, c] * inverse
            for j in range(c + 1, M + K):
                a[r, j] -= f * a[c, j]
            b[r] -= f * b[c]
    for r in range(M + K - 1, -1, -1):
        s = b[r]
        for j in range(r + 1, M + K):
            s -= a[r, j] * b[j]
        b[r] = s / a[r, r]


@njit(cache=True, error_model="numpy", inline="always")
def matvec(a, x, out):
    """out <- a x, a (M, M)."""
    for i in range(M):
        s = 0.0
        for j in range(M):
            s += a[i, j] * x[j]
        out[i] = s


@njit(cache=True, error_model="numpy")
def gram(a, b, out):
    """out <- a b^T, a and b (K, K)."""
    for i in range(K):
        for j in range(K):
            s = 0.0
            for k in range(K):
                s += a[i, k] * b[j, k]
            out[i, j] = s


@njit(cache=True, error_model="numpy")
def eigen(matrix_in, work):
    """Eigenvalues (ascending) and eigenvectors (columns) of the symmetric (K, K) matrix_in.

    Cyclic Jacobi rotations on a copy; the results are views of ``work``.
    """
    a = matrix(work, AT_EIGEN_A, K, K)
    v = matrix(work, AT_EIGEN_V, K, K)
    values = vector(work, AT_EIGEN_VALUES, K)
    for i in range(K):
        for j in range(K):
            a[i, j] = matrix_in[i, j]
            v[i, j] = 1.0 if i == j else 0.0
    for _ in range(50):
        off, total = 0.0, 0.0
        for i in range(K):
            for j in range(K):
                total += a[i, j] * a[i, j]
                if i != j:
                    off += a[i, j] * a[i, j]
        if off <= 1e-30 * total:
            break
        for p in range(K):
            for r in range(p + 1, K):
                if a[p, r] == 0.0:
                    continue
                theta = (a[r, r] - a[p, p]) / (2.0 * a[p, r])
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(K):
                    akp, akr = a[k, p], a[k, r]
                    a[k, p], a[k, r] = c * akp - s * akr, s * akp + c * akr
                for k in range(K):
                    apk, ark = a[p, k], a[r, k]
                    a[p, k], a[r, k] = c * apk - s * ark, s * apk + c * ark
                for k in range(K):
                    vkp, vkr = v[k, p], v[k, r]
                    v[k, p], v[k, r] = c * vkp - s * vkr, s * vkp + c * vkr
    for i in range(K):
        values[i] = a[i, i]
    for i in range(1, K):  # insertion sort, stable: the columns follow their values
        j = i
        while j > 0 and values[j] < values[j - 1]:
            values[j], values[j - 1] = values[j - 1], values[j]
            for k in range(K):
                v[k, j], v[k, j - 1] = v[k, j - 1], v[k, j]
            j -= 1
    return values, v


@njit(cache=True, error_model="numpy")
def forward_into(q, qd, efforts, par, work, qdd, lam):
    """qdd (M,) and lambda (K,) of [[M, -Gamma^G^T], [Gamma^G, 0]] [qdd; lambda] = rhs.

    The kernels write M, Gamma^G and B into their places in the system and its right side.
    """
    system = matrix(work, AT_SYSTEM, M + K, M + K)
    rhs = vector(work, AT_RHS, M + K)
    gd = matrix(work, AT_GAMMA_DOT, M, M)
    forward_terms(q, qd, par, matrix(work, AT_SYSTEM + M, K, M), gd, system, rhs)
    for i in range(M):
        rhs[i] = -rhs[i]
    for a in range(N):
        rhs[ACTUATED[a]] += efforts[a]
    for r in range(K):
        s = 0.0
        for j in range(M):
            system[j, M + r] = -system[M + r, j]
            s += gd[r, j] * qd[j]
        for j in range(K):
            system[M + r, M + j] = 0.0
        rhs[M + r] = -s
    solve_saddle(system, rhs)
    for i in range(M):
        qdd[i] = rhs[i]
    for r in range(K):
        lam[r] = rhs[M + r]


@njit(cache=True, error_model="numpy")
def project(q, qd, work):
    """phi(q) = 0 by Newton on the off-branch joints, then their rates; in place; converged?"""
    phi = vector(work, AT_PHI, K)
    g = matrix(work, AT_GAMMA, M, M)
    jac = matrix(work, AT_JACOBIAN, K, K)
    step = vector(work, AT_STEP, K)
    converged = False
    for _ in range(ITERATIONS):
        closure_gamma(q, phi, g)
        worst = 0.0
        for i in range(K):
            worst = max(worst, abs(phi[i]))
        if worst < TOLERANCE:
            converged = True
            break
        for i in range(K):
            step[i] = phi[i]
            for j in range(K):
                jac[i, j] = g[i, OFF[j]]
        solve_closure(jac, step)
        finite = True
        for j in range(K):
            q[OFF[j]] -= step[j]
            finite = finite and np.isfinite(q[OFF[j]])
        if not finite:
            break
    if not converged:
        return False
    for i in range(K):  # g is Gamma at the converged q
        s = 0.0
        for j in ON:
            s -= g[i, j] * qd[j]
        step[i] = s
        for j in range(K):
            jac[i, j] = g[i, OFF[j]]
    solve_closure(jac, step)
    for j in range(K):
        qd[OFF[j]] = step[j]
    return True


@njit(cache=True, error_model="numpy")
def rk4_into(q, qd, efforts, par, dt, work, q_next, qd_next):
    """One RK4 step of [q, qd]' = [qd, qdd] with the efforts held, then :func:`project`."""
    acc = vector(work, AT_ACC, M)
    lam = vector(work, AT_LAM, K)
    qs = vector(work, AT_STAGE_Q, M)
    vs = vector(work, AT_STAGE_QD, M)
    sq = vector(work, AT_SUM_Q, M)
    sv = vector(work, AT_SUM_QD, M)
    forward_into(q, qd, efforts, par, work, acc, lam)
    for i in range(M):
        sq[i], sv[i] = qd[i], acc[i]
        qs[i], vs[i] = q[i] + 0.5 * dt * qd[i], qd[i] + 0.5 * dt * acc[i]
    forward_into(qs, vs, efforts, par, work, acc, lam)
    for i in range(M):
        sq[i] += 2.0 * vs[i]
        sv[i] += 2.0 * acc[i]
        qs[i], vs[i] = q[i] + 0.5 * dt * vs[i], qd[i] + 0.5 * dt * acc[i]
    forward_into(qs, vs, efforts, par, work, acc, lam)
    for i in range(M):
        sq[i] += 2.0 * vs[i]
        sv[i] += 2.0 * acc[i]
        qs[i], vs[i] = q[i] + dt * vs[i], qd[i] + dt * acc[i]
    forward_into(qs, vs, efforts, par, work, acc, lam)
    for i in range(M):
        sq[i] += vs[i]
        sv[i] += acc[i]
        q_next[i] = q[i] + (dt / 6.0) * sq[i]
        qd_next[i] = qd[i] + (dt / 6.0) * sv[i]
    return project(q_next, qd_next, work)


@njit(cache=True, error_model="numpy", inline="always")
def lifted_solve(square, task_vector, x):
    """x <- Gamma^-1 ([0; task_vector] - x) (Eqs. 3.11, 2.14); square: Gamma, overwritten."""
    for i in range(M):
        x[i] = -x[i]
    for i in range(N):
        x[K + i] += task_vector[i]
    solve_joints(square, x)


@njit(cache=True, error_model="numpy", inline="always")
def copy_matrix(a, out):
    """out <- a, (M, M)."""
    for i in range(M):
        for j in range(M):
            out[i, j] = a[i, j]


@njit(cache=True, error_model="numpy", inline="always")
def actuated_efforts(g, rows, s, replaced, value, work, out):
    """out <- the last N entries of mu of A^T mu = rows (Eq. 2.8, A^T = [Gamma^G^T  Z^T]).

    The rows of the unactuated joints hold Gamma^G^T's alone: K equations in mu's first K
    entries (the row of joint ``s``, if s >= 0, replaced by ``replaced`` (K,) = ``value``, as
    Eq. (2.15) does); each actuated row then gives its effort.
    """
    jac = matrix(work, AT_JACOBIAN, K, K)
    lam = vector(work, AT_LAM, K)
    for i in range(K):
        j = UNACTUATED[i]
        for r in range(K):
            jac[i, r] = replaced[r] if j == s else g[r, j]
        lam[i] = value if j == s else rows[j]
    solve_closure(jac, lam)
    for a in range(N):
        t = rows[ACTUATED[a]]
        for r in range(K):
            t -= g[r, ACTUATED[a]] * lam[r]
        out[a] = t


@njit(cache=True, error_model="numpy")
def regular_into(q, qd, u, par, work, out):
    """Eq. (3.18) as Eq. (3.11) and Eq. (2.8) solved for mu: out <- the efforts (N,).

    The kernel writes Gamma into the matrix that the solve overwrites, Gamma^G's rows apart.
    """
    g = matrix(work, AT_GAMMA, K, M)
    mm = matrix(work, AT_MASS, M, M)
    b = vector(work, AT_BIAS, M)
    square = matrix(work, AT_SQUARE, M, M)
    qdd = vector(work, AT_ACC, M)
    rows = vector(work, AT_ROWS, M)
    regular_terms(q, qd, par, square, g, qdd, mm, b)
    lifted_solve(square, u, qdd)
    matvec(mm, qdd, rows)
    for i in range(M):
        rows[i] += b[i]
    actuated_efforts(g, rows, -1, rows, 0.0, work, out)


@njit(cache=True, error_model="numpy")
def unit_rows(g, gd, unit, unit_dot, norms, norm_rates):
    """The unactuated rows of Gamma^G^T scaled to unit length, their rates, norms and rates."""
    for r in range(K):
        s, sd = 0.0, 0.0
        for j in range(K):
            s += g[j, UNACTUATED[r]] ** 2
            sd += g[j, UNACTUATED[r]] * gd[j, UNACTUATED[r]]
        norms[r] = np.sqrt(s)
        norm_rates[r] = sd / norms[r]
        for j in range(K):
            unit[r, j] = g[j, UNACTUATED[r]] / norms[r]
            unit_dot[r, j] = (
                gd[j, UNACTUATED[r]] / norms[r]
                - g[j, UNACTUATED[r]] * norm_rates[r] / norms[r] ** 2
            )


@njit(cache=True, error_model="numpy")
def combination(g, gd, work, c, c_dot):
    """c, c-dot (M,) of Eq. (2.9) (rpr_mechanism.mechanism.singular_combination); returns s."""
    unit = matrix(work, AT_UNIT, K, K)
    unit_dot = matrix(work, AT_UNIT_DOT, K, K)
    norms = vector(work, AT_NORMS, K)
    norm_rates = vector(work, AT_NORM_RATES, K)
    products = matrix(work, AT_GRAM, K, K)
    products_dot = matrix(work, AT_GRAM_DOT, K, K)
    v_dot = vector(work, AT_V_DOT, K)
    unit_rows(g, gd, unit, unit_dot, norms, norm_rates)
    gram(unit, unit, products)
    values, vectors = eigen(products, work)
    gram(unit_dot, unit, products_dot)
    for i in range(K):
        for j in range(i, K):
            both = products_dot[i, j] + products_dot[j, i]
            products_dot[i, j], products_dot[j, i] = both, both
    for i in range(K):
        v_dot[i] = 0.0
    for j in range(1, K):
        coefficient = 0.0
        for i in range(K):
            pulled = 0.0
            for k in range(K):
                pulled += products_dot[i, k] * vectors[k, 0]
            coefficient += vectors[i, j] * pulled
        coefficient /= values[j] - values[0]
        for i in range(K):
            v_dot[i] -= vectors[i, j] * coefficient
    biggest = 0.0
    for r in range(K):
        biggest = max(biggest, abs(vectors[r, 0]))
    choice = -1
    if PREFERRED >= 0 and abs(vectors[PREFERRED, 0]) >= (1.0 - ROW_TIE) * biggest:
        choice = PREFERRED
    else:
        for r in range(K):
            if choice < 0 and abs(vectors[r, 0]) >= (1.0 - ROW_TIE) * biggest:
                choice = r
    ws = vectors[choice, 0] / norms[choice]
    ws_dot = (
        v_dot[choice] / norms[choice] - vectors[choice, 0] * norm_rates[choice] / norms[choice] ** 2
    )
    for i in range(M):
        c[i], c_dot[i] = 0.0, 0.0
    for r in range(K):
        w = vectors[r, 0] / norms[r]
        w_dot = v_dot[r] / norms[r] - vectors[r, 0] * norm_rates[r] / norms[r] ** 2
        c[UNACTUATED[r]] = w / ws
        c_dot[UNACTUATED[r]] = (w_dot * ws - w * ws_dot) / ws**2
    return UNACTUATED[choice]


@njit(cache=True, error_model="numpy")
def modified_into(q, qd, u, u_dot, par, work, out):
    """Eq. (3.41) as Eqs. (3.11), (2.14) and Eq. (2.15) solved for mu: out <- the efforts (N,)."""
    g = matrix(work, AT_GAMMA, M, M)
    gd = matrix(work, AT_GAMMA_DOT, M, M)
    mm = matrix(work, AT_MASS, M, M)
    b = vector(work, AT_BIAS, M)
    square = matrix(work, AT_SQUARE, M, M)
    qdd = vector(work, AT_ACC, M)
    rows = vector(work, AT_ROWS, M)
    extra = vector(work, AT_GAMMA_DDOT_QD, M)
    mass_rate = matrix(work, AT_MASS_DOT, M, M)
    bias_rate = vector(work, AT_BIAS_DOT, M)
    qddd = vector(work, AT_JERK, M)
    rates = vector(work, AT_RATES, M)
    replaced = vector(work, AT_REPLACED, M)
    c = vector(work, AT_C, M)
    c_dot = vector(work, AT_C_DOT, M)
    dynamics(q, qd, par, g, gd, mm, b)
    matvec(gd, qd, qdd)
    copy_matrix(g, square)
    lifted_solve(square, u, qdd)
    dynamics_rates(q, qd, qdd, par, extra, mass_rate, bias_rate)
    matvec(gd, qdd, qddd)
    for i in range(M):
        qddd[i] = 2.0 * qddd[i] + extra[i]
    copy_matrix(g, square)
    lifted_solve(square, u_dot, qddd)
    s = combination(g, gd, work, c, c_dot)
    matvec(mm, qdd, rows)
    matvec(mm, qddd, rates)
    matvec(mass_rate, qdd, replaced)
    for i in range(M):
        rows[i] += b[i]
        rates[i] = rates[i] + replaced[i] + bias_rate[i]
    for j in range(K):  # (A^T-dot c + A^T c-dot)'s first K entries; the others are zero
        t = 0.0
        for i in range(M):
            t += g[j, i] * c_dot[i]
        for i in range(M):
            t += gd[j, i] * c[i]
        replaced[j] = t
    value = 0.0
    for i in range(M):
        value += c[i] * rates[i] + c_dot[i] * rows[i]
    actuated_efforts(g, rows, s, replaced, value, work, out)


@njit(cache=True, error_model="numpy")
def distance_into(q, work):
    """The singularity distance (rpr_mechanism.mechanism.singularity_distance)."""
    if HAS_LINES:
        lines = vector(work, AT_LINES, 6)
        singularity_lines(q, lines)
        u0, u1, u2, v0, v1, v2 = lines[0], lines[1], lines[2], lines[3], lines[4], lines[5]
        cross = np.sqrt(
            (u1 * v2 - u2 * v1) ** 2 + (u2 * v0 - u0 * v2) ** 2 + (u0 * v1 - u1 * v0) ** 2
        )
        angle = np.arctan2(cross, u0 * v0 + u1 * v1 + u2 * v2)
        return min(angle, np.pi - angle)
    g = matrix(work, AT_GAMMA, M, M)
    unit = matrix(work, AT_UNIT, K, K)
    unit_dot = matrix(work, AT_UNIT_DOT, K, K)
    norms = vector(work, AT_NORMS, K)
    norm_rates = vector(work, AT_NORM_RATES, K)
    products = matrix(work, AT_GRAM, K, K)
    closure_gamma(q, vector(work, AT_PHI, K), g)
    unit_rows(g, g, unit, unit_dot, norms, norm_rates)
    gram(unit, unit, products)
    return np.sqrt(max(eigen(products, work)[0][0], 0.0))


@njit(cache=True, error_model="numpy")
def row(par, i):
    return par[i] if par.shape[0] > 1 else par[0]


@njit(cache=True, error_model="numpy")
def forward_batch(q, qd, efforts, par, qdd, lam):
    work = np.empty(WORK)
    for i in range(q.shape[0]):
        forward_into(q[i], qd[i], efforts[i], row(par, i), work, qdd[i], lam[i])


@njit(cache=True, error_model="numpy")
def rk4_batch(q, qd, efforts, par, dt, q_next, qd_next, ok):
    work = np.empty(WORK)
    for i in range(q.shape[0]):
        ok[i] = rk4_into(q[i], qd[i], efforts[i], row(par, i), dt, work, q_next[i], qd_next[i])


@njit(cache=True, error_model="numpy")
def regular_batch(q, qd, u, par, out):
    work = np.empty(WORK)
    for i in range(q.shape[0]):
        regular_into(q[i], qd[i], u[i], row(par, i), work, out[i])


@njit(cache=True, error_model="numpy")
def modified_batch(q, qd, u, u_dot, par, out):
    work = np.empty(WORK)
    for i in range(q.shape[0]):
        modified_into(q[i], qd[i], u[i], u_dot[i], row(par, i), work, out[i])


@njit(cache=True, error_model="numpy")
def distance_batch(q, out):
    work = np.empty(WORK)
    for i in range(q.shape[0]):
        out[i] = distance_into(q[i], work)
'''


def compiled_path(mechanism: Mechanism) -> Path:
    """The compiled module of ``mechanism``'s description (numba's files in its __pycache__)."""
    description = mechanism.description
    name = re.sub(r"\W", "_", description.name)
    stem = f"rpr_{name}_{description.digest[:16]}_v{ENGINE_VERSION}_c{COMPILED_VERSION}"
    return cache_directory() / "compiled" / f"{stem}.py"


def _work_layout(m: int, k: int) -> list[str]:
    """The named work arrays as rows of one work matrix: first rows ``AT_*``, shape ``WORK``.

    A matrix of r rows takes r rows, a vector one; the work matrix has M + K columns (at least
    6), enough for every one.
    """
    rows = {
        "GAMMA": m,
        "GAMMA_DOT": m,
        "MASS": m,
        "BIAS": 1,
        "SYSTEM": m + k,
        "RHS": 1,
        "ACC": 1,
        "LAM": 1,
        "STAGE_Q": 1,
        "STAGE_QD": 1,
        "SUM_Q": 1,
        "SUM_QD": 1,
        "PHI": 1,
        "JACOBIAN": k,
        "STEP": 1,
        "SQUARE": m,
        "ROWS": 1,
        "GAMMA_DDOT_QD": 1,
        "MASS_DOT": m,
        "BIAS_DOT": 1,
        "JERK": 1,
        "RATES": 1,
        "REPLACED": 1,
        "C": 1,
        "C_DOT": 1,
        "UNIT": k,
        "UNIT_DOT": k,
        "NORMS": 1,
        "NORM_RATES": 1,
        "GRAM": k,
        "GRAM_DOT": k,
        "V_DOT": 1,
        "EIGEN_A": k,
        "EIGEN_V": k,
        "EIGEN_VALUES": 1,
        "LINES": 1,
    }
    lines, at = [], 0
    for name, count in rows.items():
        lines.append(f"AT_{name} = {at}")
        at += count
    return [*lines, f"WORK = ({at}, {max(m + k, 6)})"]


def _header(mechanism: Mechanism) -> str:
    key = f"{mechanism.description.digest}-v{ENGINE_VERSION}-c{COMPILED_VERSION}"
    return f"# rpr_mechanism compiled kernels {key}"


def _source(mechanism: Mechanism) -> str:
    from rpr_mechanism.derivation import FUSED_KERNELS, array_kernel_source  # sympy: to build

    kernels = array_kernel_source(mechanism.tree, mechanism.home, _header(mechanism))
    preferred = (
        -1 if mechanism.singular_row is None else mechanism.unactuated.index(mechanism.singular_row)
    )
    m, n = len(mechanism.joint_names), len(mechanism.task_names)
    on, off = mechanism.effector_branch
    constants = [
        "import numpy as np",
        "from numba import njit",
        "",
        f"M, K, N = {m}, {m - n}, {n}",
        f"ACTUATED = np.array({list(mechanism.actuated)})",
        f"UNACTUATED = np.array({list(mechanism.unactuated)})",
        f"ON, OFF = np.array({list(on)}), np.array({list(off)})",
        f"PREFERRED, ROW_TIE = {preferred}, {ROW_TIE!r}",
        f"HAS_LINES = {mechanism.description.singularity_angle is not None}",
        *_work_layout(m, m - n),
        "",
    ]
    jitted = [f'{name} = njit(cache=True, error_model="numpy")({name})' for name in FUSED_KERNELS]
    solves = [_SOLVE.format(name=name, size=size) for name, size in _SOLVES]
    algorithms = _ALGORITHMS.format(tolerance=POSITION_TOLERANCE, iterations=ITERATIONS)
    return "\n".join([kernels, *constants, *jitted, *solves, algorithms])


def _import(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module  # numba's machine code names its module
    spec.loader.exec_module(module)
    return module


def _warm_up(module: ModuleType, mechanism: Mechanism) -> None:
    """Call every entry once at home (compiling it, or loading its machine code)."""
    m, n = len(mechanism.joint_names), len(mechanism.task_names)
    q, qd, tasks = mechanism.home.copy(), np.zeros(m), np.zeros(n)
    par = np.ascontiguousarray(np.atleast_2d(mechanism.parameters)[0])
    work = np.empty(module.WORK)
    module.forward_into(q, qd, tasks, par, work, np.empty(m), np.empty(m - n))
    module.rk4_into(q, qd, tasks, par, 1e-3, work, np.empty(m), np.empty(m))
    module.regular_into(q, qd, tasks, par, work, np.empty(n))
    module.modified_into(q, qd, tasks, tasks, par, work, np.empty(n))
    module.distance_into(q, work)
    qs, qds, ts, pars = q[None], qd[None], tasks[None], par[None]
    module.forward_batch(qs, qds, ts, pars, np.empty((1, m)), np.empty((1, m - n)))
    module.rk4_batch(
        qs, qds, ts, pars, 1e-3, np.empty((1, m)), np.empty((1, m)), np.empty(1, dtype=np.bool_)
    )
    module.regular_batch(qs, qds, ts, pars, np.empty((1, n)))
    module.modified_batch(qs, qds, ts, ts, pars, np.empty((1, n)))
    module.distance_batch(qs, np.empty(1))


def _discard(path: Path) -> None:
    for file in [path, *(path.parent / "__pycache__").glob(f"{path.stem}.*")]:
        file.unlink(missing_ok=True)


def _load(mechanism: Mechanism) -> ModuleType:
    path = compiled_path(mechanism)
    header = _header(mechanism)
    try:
        built = path.read_text(encoding="utf-8").startswith(header + "\n") and any(
            (path.parent / "__pycache__").glob(f"{path.stem}.*.nbi")
        )
    except (OSError, UnicodeDecodeError):
        built = False
    if built:
        try:
            module = _import(path)
            _warm_up(module, mechanism)
            return module
        except Exception:  # noqa: BLE001 - a cache that does not load is built again
            pass
    _discard(path)
    print(
        f"compiling the kernels of {mechanism.description.directory} with numba "
        f"(once; cached in {path.parent}) ...",
        file=sys.stderr,
        flush=True,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(
        "w", dir=path.parent, suffix=".tmp", delete=False, encoding="utf-8"
    ) as file:
        file.write(_source(mechanism))
    os.replace(file.name, path)
    module = _import(path)
    _warm_up(module, mechanism)
    return module


_MODULES: dict[Path, ModuleType] = {}


class CompiledMechanism:
    """The compiled algorithms of one mechanism with its inertial parameters.

    Every method takes one state (q, qd of shape (m,), efforts and task vectors (n,)) or a
    batch (q, qd (N, m); the others (N, n) or one (n,) for all runs); ``mechanism.parameters``
    (P,) serves every run, (N, P) one model a run.  Units and orders as in
    :mod:`rpr_mechanism.mechanism`.
    """

    def __init__(self, mechanism: Mechanism, module: ModuleType) -> None:
        self.mechanism = mechanism
        self._module = module
        self._parameters = np.ascontiguousarray(np.atleast_2d(mechanism.parameters), dtype=float)
        m = len(mechanism.joint_names)
        self._sizes = (m, len(mechanism.task_names))
        self._threads = threading.local()

    def _work(self) -> np.ndarray:
        """The work matrix of one-state calls: one per thread, allocated at its first call."""
        try:
            return self._threads.work
        except AttributeError:
            self._threads.work = np.empty(self._module.WORK)
            return self._threads.work

    def _one_parameters(self) -> np.ndarray:
        if self._parameters.shape[0] != 1:
            raise ValueError("one state needs one model: the mechanism carries a stack of them")
        return self._parameters[0]

    def _batch(self, q: np.ndarray, *vectors: np.ndarray) -> list[np.ndarray]:
        count = q.shape[0]
        if self._parameters.shape[0] not in (1, count):
            raise ValueError(
                f"{self._parameters.shape[0]} models for a batch of {count} states: "
                "give one model or one a state"
            )
        # Writable C-contiguous float arrays, used as they are when they are that already
        # (the kernels only read them): a read-only view (what broadcast_to returns) is another
        # numba type than the warmed-up one and would compile every batch entry again.
        return [
            v
            if v.shape == (count, v.shape[-1]) and v.flags.c_contiguous and v.flags.writeable
            else np.array(np.broadcast_to(v, (count, v.shape[-1])), dtype=float, order="C")
            for v in (q, *vectors)
        ]

    def forward_dynamics(
        self, q: np.ndarray, qd: np.ndarray, efforts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (2.7) with Gamma^G qdd = -Gamma-dot^G qd: qdd (..., m), lambda (..., k)."""
        q, qd, efforts = (np.ascontiguousarray(v, dtype=float) for v in (q, qd, efforts))
        m, n = self._sizes
        if q.ndim == 1:
            qdd, lam = np.empty(m), np.empty(m - n)
            self._module.forward_into(
                q, qd, efforts, self._one_parameters(), self._work(), qdd, lam
            )
            return qdd, lam
        q, qd, efforts = self._batch(q, qd, efforts)
        qdd, lam = np.empty((len(q), m)), np.empty((len(q), m - n))
        self._module.forward_batch(q, qd, efforts, self._parameters, qdd, lam)
        return qdd, lam

    def rk4_step(
        self, q: np.ndarray, qd: np.ndarray, efforts: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of ``dt`` [s] with the efforts held, projected onto the closure.

        Returns the new (q, qd), (..., m) each.  Raises :class:`KinematicsError` when the loop
        of a state does not close (as :func:`rpr_mechanism.kinematics.project_onto_closure`).
        """
        q, qd, efforts = (np.ascontiguousarray(v, dtype=float) for v in (q, qd, efforts))
        if q.ndim == 1:
            q_next, qd_next = np.empty_like(q), np.empty_like(q)
            failed = not self._module.rk4_into(
                q, qd, efforts, self._one_parameters(), float(dt), self._work(), q_next, qd_next
            )
        else:
            q, qd, efforts = self._batch(q, qd, efforts)
            q_next, qd_next = np.empty_like(q), np.empty_like(q)
            ok = np.empty(len(q), dtype=np.bool_)
            self._module.rk4_batch(q, qd, efforts, self._parameters, float(dt), q_next, qd_next, ok)
            failed = not ok.all()
        if failed:
            raise KinematicsError(
                "closing the loop: Newton's method did not converge (the pose is out of reach "
                "or at a singularity)"
            )
        return q_next, qd_next

    def regular_law_efforts(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Eq. (3.18): T = M*^P u + B*, (..., n) in ``name_mot`` order."""
        q, qd, u = (np.ascontiguousarray(v, dtype=float) for v in (q, qd, u))
        if q.ndim == 1:
            out = np.empty(self._sizes[1])
            self._module.regular_into(q, qd, u, self._one_parameters(), self._work(), out)
            return out
        q, qd, u = self._batch(q, qd, u)
        out = np.empty((len(q), self._sizes[1]))
        self._module.regular_batch(q, qd, u, self._parameters, out)
        return out

    def modified_law_efforts(
        self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, u_dot: np.ndarray
    ) -> np.ndarray:
        """Eq. (3.41): T = N*^P u-dot + M*^P u + B*, (..., n) in ``name_mot`` order."""
        q, qd, u, u_dot = (np.ascontiguousarray(v, dtype=float) for v in (q, qd, u, u_dot))
        if q.ndim == 1:
            out = np.empty(self._sizes[1])
            self._module.modified_into(q, qd, u, u_dot, self._one_parameters(), self._work(), out)
            return out
        q, qd, u, u_dot = self._batch(q, qd, u, u_dot)
        out = np.empty((len(q), self._sizes[1]))
        self._module.modified_batch(q, qd, u, u_dot, self._parameters, out)
        return out

    def singularity_distance(self, q: np.ndarray) -> float | np.ndarray:
        """The distance to the drive singularity [rad or 1], a float or (N,)."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.ndim == 1:
            return self._module.distance_into(q, self._work())
        out = np.empty(len(q))
        self._module.distance_batch(q, out)
        return out


def compile_mechanism(mechanism: Mechanism) -> CompiledMechanism:
    """The compiled algorithms of ``mechanism`` (its parameters), built at the first use.

    The module of the description is loaded once per process; another model of the same
    mechanism (:meth:`Mechanism.scaled`, :meth:`Mechanism.stack`) reuses it.  Processes
    sharing a cache build a description's kernels one at a time (a lock file beside them):
    the ones that wait load what the first built.
    """
    path = compiled_path(mechanism)
    if path not in _MODULES:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # one process builds; the others wait, then load
            _MODULES[path] = _load(mechanism)
    return CompiledMechanism(mechanism, _MODULES[path])
