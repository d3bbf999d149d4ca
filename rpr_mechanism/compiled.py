"""Chapter 2's algorithms compiled with numba from a mechanism's generated kernels.

:func:`compile_mechanism` returns a :class:`CompiledMechanism`: forward dynamics (Eq. 2.7
with the acceleration-level closure), one RK4 step with the efforts held (zero-order hold)
followed by the projection onto the loop closure, the regular law's efforts (Eq. 3.18), the
modified law's efforts (Eq. 3.41) and the singularity distance, each for one state (vectors
(m,)) and for a batch (N, m), the batch a loop over runs in compiled code.  They compute what
:mod:`rpr_mechanism.mechanism` and :func:`rpr_mechanism.kinematics.project_onto_closure`
compute (the numpy reference of the tests), with these differences of method, equal to
rounding: the linear solves (m + k unknowns at most) by Gaussian elimination with partial
pivoting, the eigenvectors of Eq. (2.9)'s Gram matrix by cyclic Jacobi rotations, and the
unitless singularity distance as the square root of that matrix's smallest eigenvalue.

The kernels are written as arrays in, arrays out
(:func:`rpr_mechanism.derivation.array_kernel_source`) and joined with the algorithms and the
mechanism's indices into one Python module per description, in ``compiled/`` of
:func:`rpr_mechanism.kernels.cache_directory`; numba keeps its machine code beside it
(``__pycache__``).  The module's name and first line carry the description's SHA-256, the
engine's and this module's versions, so a changed description builds anew; a module or a
machine-code file that does not load is built again rather than trusted.  The first use of a
description builds it (a progress line on stderr); a process builds or loads each description
once.
"""

from __future__ import annotations

import importlib.util
import os
import re
import sys
import tempfile
from pathlib import Path
from types import ModuleType

import numpy as np

from rpr_mechanism.kernels import ENGINE_VERSION, cache_directory
from rpr_mechanism.kinematics import ITERATIONS, POSITION_TOLERANCE, KinematicsError
from rpr_mechanism.mechanism import ROW_TIE, Mechanism

__all__ = ["COMPILED_VERSION", "CompiledMechanism", "compile_mechanism", "compiled_path"]

COMPILED_VERSION = "3"
"""This module's version: part of every compiled module's key, raised when the algorithms change."""

_ALGORITHMS = '''
TOLERANCE = {tolerance!r}
ITERATIONS = {iterations!r}


@njit(cache=True, error_model="numpy")
def solve(a, b):
    """x of a x = b by Gaussian elimination with partial pivoting (a and b overwritten)."""
    n = b.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if p != c:
            for j in range(c, n):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            for j in range(c + 1, n):
                a[r, j] -= f * a[c, j]
            b[r] -= f * b[c]
    x = np.empty(n)
    for r in range(n - 1, -1, -1):
        s = b[r]
        for j in range(r + 1, n):
            s -= a[r, j] * x[j]
        x[r] = s / a[r, r]
    return x


@njit(cache=True, error_model="numpy")
def matvec(a, x):
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[i] += a[i, j] * x[j]
    return out


@njit(cache=True, error_model="numpy")
def eigen(a):
    """Eigenvalues (ascending) and eigenvectors (columns) of the symmetric a, cyclic Jacobi."""
    n = a.shape[0]
    a = a.copy()
    v = np.eye(n)
    for _ in range(50):
        off, total = 0.0, 0.0
        for i in range(n):
            for j in range(n):
                total += a[i, j] * a[i, j]
                if i != j:
                    off += a[i, j] * a[i, j]
        if off <= 1e-30 * total:
            break
        for p in range(n):
            for r in range(p + 1, n):
                if a[p, r] == 0.0:
                    continue
                theta = (a[r, r] - a[p, p]) / (2.0 * a[p, r])
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akr = a[k, p], a[k, r]
                    a[k, p], a[k, r] = c * akp - s * akr, s * akp + c * akr
                for k in range(n):
                    apk, ark = a[p, k], a[r, k]
                    a[p, k], a[r, k] = c * apk - s * ark, s * apk + c * ark
                for k in range(n):
                    vkp, vkr = v[k, p], v[k, r]
                    v[k, p], v[k, r] = c * vkp - s * vkr, s * vkp + c * vkr
    values = np.empty(n)
    for i in range(n):
        values[i] = a[i, i]
    order = np.argsort(values)
    vectors = np.empty((n, n))
    for j in range(n):
        vectors[:, j] = v[:, order[j]]
    return values[order], vectors


@njit(cache=True, error_model="numpy")
def gamma_matrix(q):
    out = np.empty(M * M)
    gamma(q, out)
    return out.reshape((M, M))


@njit(cache=True, error_model="numpy")
def gamma_dot_matrix(q, qd):
    out = np.empty(M * M)
    gamma_dot(q, qd, out)
    return out.reshape((M, M))


@njit(cache=True, error_model="numpy")
def mass_matrix(q, par):
    out = np.empty(M * M)
    mass(q, par, out)
    return out.reshape((M, M))


@njit(cache=True, error_model="numpy")
def bias_vector(q, qd, par):
    out = np.empty(M)
    bias(q, qd, par, out)
    return out


@njit(cache=True, error_model="numpy")
def forward_one(q, qd, efforts, par):
    """qdd (M,) and lambda (K,) of [[M, -Gamma^G^T], [Gamma^G, 0]] [qdd; lambda] = rhs."""
    g = gamma_matrix(q)
    gd = gamma_dot_matrix(q, qd)
    mm = mass_matrix(q, par)
    b = bias_vector(q, qd, par)
    system = np.zeros((M + K, M + K))
    rhs = np.zeros(M + K)
    for i in range(M):
        for j in range(M):
            system[i, j] = mm[i, j]
        rhs[i] = -b[i]
    for a in range(N):
        rhs[ACTUATED[a]] += efforts[a]
    for r in range(K):
        s = 0.0
        for j in range(M):
            system[M + r, j] = g[r, j]
            system[j, M + r] = -g[r, j]
            s += gd[r, j] * qd[j]
        rhs[M + r] = -s
    x = solve(system, rhs)
    return x[:M].copy(), x[M:].copy()


@njit(cache=True, error_model="numpy")
def project(q, qd):
    """phi(q) = 0 by Newton on the off-branch joints, then their rates; in place; converged?"""
    r = np.empty(K)
    jac = np.empty((K, K))
    converged = False
    for _ in range(ITERATIONS):
        closure(q, r)
        worst = 0.0
        for i in range(K):
            worst = max(worst, abs(r[i]))
        if worst < TOLERANCE:
            converged = True
            break
        g = gamma_matrix(q)
        for i in range(K):
            for j in range(K):
                jac[i, j] = g[i, OFF[j]]
        step = solve(jac, r.copy())
        finite = True
        for j in range(K):
            q[OFF[j]] -= step[j]
            finite = finite and np.isfinite(q[OFF[j]])
        if not finite:
            break
    if not converged:
        return False
    g = gamma_matrix(q)
    rhs = np.zeros(K)
    for i in range(K):
        for j in ON:
            rhs[i] -= g[i, j] * qd[j]
        for j in range(K):
            jac[i, j] = g[i, OFF[j]]
    rates = solve(jac, rhs)
    for j in range(K):
        qd[OFF[j]] = rates[j]
    return True


@njit(cache=True, error_model="numpy")
def rk4_one(q, qd, efforts, par, dt):
    """One RK4 step of [q, qd]' = [qd, qdd] with the efforts held, then :func:`project`."""
    a1 = forward_one(q, qd, efforts, par)[0]
    q2, v2 = q + 0.5 * dt * qd, qd + 0.5 * dt * a1
    a2 = forward_one(q2, v2, efforts, par)[0]
    q3, v3 = q + 0.5 * dt * v2, qd + 0.5 * dt * a2
    a3 = forward_one(q3, v3, efforts, par)[0]
    q4, v4 = q + dt * v3, qd + dt * a3
    a4 = forward_one(q4, v4, efforts, par)[0]
    q_next = q + (dt / 6.0) * (qd + 2.0 * v2 + 2.0 * v3 + v4)
    qd_next = qd + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    ok = project(q_next, qd_next)
    return q_next, qd_next, ok


@njit(cache=True, error_model="numpy")
def lifted_solve(g, rhs, task_vector):
    """Gamma^-1 ([0; task_vector] - rhs) (Eqs. 3.11, 2.14)."""
    b = -rhs
    for i in range(N):
        b[K + i] += task_vector[i]
    return solve(g.copy(), b)


@njit(cache=True, error_model="numpy")
def actuation_transpose(g):
    """A^T = [Gamma^G^T  Z^T] of Eq. (2.8)."""
    a_t = np.zeros((M, M))
    for i in range(M):
        for r in range(K):
            a_t[i, r] = g[r, i]
    for a in range(N):
        a_t[ACTUATED[a], K + a] = 1.0
    return a_t


@njit(cache=True, error_model="numpy")
def regular_one(q, qd, u, par):
    """Eq. (3.18) as Eq. (3.11) and Eq. (2.8) solved for mu: the efforts (N,)."""
    g = gamma_matrix(q)
    qdd = lifted_solve(g, matvec(gamma_dot_matrix(q, qd), qd), u)
    rows = matvec(mass_matrix(q, par), qdd) + bias_vector(q, qd, par)
    return solve(actuation_transpose(g), rows)[K:].copy()


@njit(cache=True, error_model="numpy")
def unit_rows(g, gd):
    """The unactuated rows of Gamma^G^T scaled to unit length, their rates, norms and rates."""
    unit = np.empty((K, K))
    unit_dot = np.empty((K, K))
    norms = np.empty(K)
    norm_rates = np.empty(K)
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
    return unit, unit_dot, norms, norm_rates


@njit(cache=True, error_model="numpy")
def gram(a, b):
    """a b^T."""
    out = np.zeros((a.shape[0], b.shape[0]))
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            for k in range(a.shape[1]):
                out[i, j] += a[i, k] * b[j, k]
    return out


@njit(cache=True, error_model="numpy")
def combination(g, gd):
    """c, c-dot (M,) and s of Eq. (2.9) (rpr_mechanism.mechanism.singular_combination)."""
    unit, unit_dot, norms, norm_rates = unit_rows(g, gd)
    values, vectors = eigen(gram(unit, unit))
    gram_dot = gram(unit_dot, unit)
    gram_dot = gram_dot + gram_dot.T
    v = vectors[:, 0].copy()
    pulled = matvec(gram_dot, v)
    v_dot = np.zeros(K)
    for j in range(1, K):
        coefficient = 0.0
        for i in range(K):
            coefficient += vectors[i, j] * pulled[i]
        coefficient /= values[j] - values[0]
        for i in range(K):
            v_dot[i] -= vectors[i, j] * coefficient
    biggest = 0.0
    for r in range(K):
        biggest = max(biggest, abs(v[r]))
    choice = -1
    if PREFERRED >= 0 and abs(v[PREFERRED]) >= (1.0 - ROW_TIE) * biggest:
        choice = PREFERRED
    else:
        for r in range(K):
            if choice < 0 and abs(v[r]) >= (1.0 - ROW_TIE) * biggest:
                choice = r
    w = v / norms
    w_dot = v_dot / norms - v * norm_rates / norms**2
    ws, ws_dot = w[choice], w_dot[choice]
    c = np.zeros(M)
    c_dot = np.zeros(M)
    for r in range(K):
        c[UNACTUATED[r]] = w[r] / ws
        c_dot[UNACTUATED[r]] = (w_dot[r] * ws - w[r] * ws_dot) / ws**2
    return c, c_dot, UNACTUATED[choice]


@njit(cache=True, error_model="numpy")
def modified_one(q, qd, u, u_dot, par):
    """Eq. (3.41) as Eqs. (3.11), (2.14) and Eq. (2.15) solved for mu: the efforts (N,)."""
    g = gamma_matrix(q)
    gd = gamma_dot_matrix(q, qd)
    qdd = lifted_solve(g, matvec(gd, qd), u)
    jerk_bias = 2.0 * matvec(gd, qdd)
    extra = np.empty(M)
    gamma_ddot_qd(q, qd, qdd, extra)
    qddd = lifted_solve(g, jerk_bias + extra, u_dot)
    c, c_dot, s = combination(g, gd)
    a_t = actuation_transpose(g)
    mm = mass_matrix(q, par)
    rows = matvec(mm, qdd) + bias_vector(q, qd, par)
    mass_rate = np.empty(M * M)
    mass_dot(q, qd, par, mass_rate)
    bias_rate = np.empty(M)
    bias_dot(q, qd, qdd, par, bias_rate)
    rates = matvec(mm, qddd) + matvec(mass_rate.reshape((M, M)), qdd) + bias_rate
    replaced = np.zeros(M)
    for j in range(M):
        for i in range(M):
            replaced[j] += a_t[i, j] * c_dot[i]
        if j < K:
            for i in range(M):
                replaced[j] += gd[j, i] * c[i]
    value = 0.0
    for i in range(M):
        value += c[i] * rates[i] + c_dot[i] * rows[i]
    for j in range(M):
        a_t[s, j] = replaced[j]
    rows[s] = value
    return solve(a_t, rows)[K:].copy()


@njit(cache=True, error_model="numpy")
def distance_one(q):
    """The singularity distance (rpr_mechanism.mechanism.singularity_distance)."""
    if HAS_LINES:
        points = np.empty(3 * LINKS)
        frame_positions(q, points)
        u = points[3 * LINES[1] : 3 * LINES[1] + 3] - points[3 * LINES[0] : 3 * LINES[0] + 3]
        v = points[3 * LINES[3] : 3 * LINES[3] + 3] - points[3 * LINES[2] : 3 * LINES[2] + 3]
        cross = np.sqrt(
            (u[1] * v[2] - u[2] * v[1]) ** 2
            + (u[2] * v[0] - u[0] * v[2]) ** 2
            + (u[0] * v[1] - u[1] * v[0]) ** 2
        )
        angle = np.arctan2(cross, u[0] * v[0] + u[1] * v[1] + u[2] * v[2])
        return min(angle, np.pi - angle)
    g = gamma_matrix(q)
    unit = unit_rows(g, g)[0]
    return np.sqrt(max(eigen(gram(unit, unit))[0][0], 0.0))


@njit(cache=True, error_model="numpy")
def row(par, i):
    return par[i] if par.shape[0] > 1 else par[0]


@njit(cache=True, error_model="numpy")
def forward_batch(q, qd, efforts, par, qdd, lam):
    for i in range(q.shape[0]):
        qdd[i], lam[i] = forward_one(q[i], qd[i], efforts[i], row(par, i))


@njit(cache=True, error_model="numpy")
def rk4_batch(q, qd, efforts, par, dt, q_next, qd_next, ok):
    for i in range(q.shape[0]):
        q_next[i], qd_next[i], ok[i] = rk4_one(q[i], qd[i], efforts[i], row(par, i), dt)


@njit(cache=True, error_model="numpy")
def regular_batch(q, qd, u, par, out):
    for i in range(q.shape[0]):
        out[i] = regular_one(q[i], qd[i], u[i], row(par, i))


@njit(cache=True, error_model="numpy")
def modified_batch(q, qd, u, u_dot, par, out):
    for i in range(q.shape[0]):
        out[i] = modified_one(q[i], qd[i], u[i], u_dot[i], row(par, i))


@njit(cache=True, error_model="numpy")
def distance_batch(q, out):
    for i in range(q.shape[0]):
        out[i] = distance_one(q[i])
'''


def compiled_path(mechanism: Mechanism) -> Path:
    """The compiled module of ``mechanism``'s description (numba's files in its __pycache__)."""
    description = mechanism.description
    name = re.sub(r"\W", "_", description.name)
    stem = f"rpr_{name}_{description.digest[:16]}_v{ENGINE_VERSION}_c{COMPILED_VERSION}"
    return cache_directory() / "compiled" / f"{stem}.py"


def _header(mechanism: Mechanism) -> str:
    key = f"{mechanism.description.digest}-v{ENGINE_VERSION}-c{COMPILED_VERSION}"
    return f"# rpr_mechanism compiled kernels {key}"


def _source(mechanism: Mechanism) -> str:
    from rpr_mechanism.derivation import KERNELS, array_kernel_source  # sympy: only to build

    kernels = array_kernel_source(mechanism.tree, mechanism.home, _header(mechanism))
    lines = mechanism.description.singularity_angle
    links = list(mechanism.description.links)
    ends = [links.index(f) for pair in lines for f in pair] if lines is not None else [0] * 4
    preferred = (
        -1 if mechanism.singular_row is None else mechanism.unactuated.index(mechanism.singular_row)
    )
    m, n = len(mechanism.joint_names), len(mechanism.task_names)
    on, off = mechanism.effector_branch
    constants = [
        "import numpy as np",
        "from numba import njit",
        "",
        f"M, K, N, LINKS = {m}, {m - n}, {n}, {len(links)}",
        f"ACTUATED = np.array({list(mechanism.actuated)})",
        f"UNACTUATED = np.array({list(mechanism.unactuated)})",
        f"ON, OFF = np.array({list(on)}), np.array({list(off)})",
        f"PREFERRED, ROW_TIE = {preferred}, {ROW_TIE!r}",
        f"HAS_LINES, LINES = {lines is not None}, np.array({ends})",
        "",
    ]
    jitted = [f'{name} = njit(cache=True, error_model="numpy")({name})' for name in KERNELS]
    algorithms = _ALGORITHMS.format(tolerance=POSITION_TOLERANCE, iterations=ITERATIONS)
    return "\n".join([kernels, *constants, *jitted, algorithms])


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
    module.forward_one(q, qd, tasks, par)
    module.rk4_one(q, qd, tasks, par, 1e-3)
    module.regular_one(q, qd, tasks, par)
    module.modified_one(q, qd, tasks, tasks, par)
    module.distance_one(q)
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
        # Writable copies: a read-only view (what broadcast_to returns) is another numba type
        # than the warmed-up one and would compile every batch entry again.
        return [
            np.array(np.broadcast_to(v, (count, v.shape[-1])), dtype=float, order="C")
            for v in (q, *vectors)
        ]

    def forward_dynamics(
        self, q: np.ndarray, qd: np.ndarray, efforts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (2.7) with Gamma^G qdd = -Gamma-dot^G qd: qdd (..., m), lambda (..., k)."""
        q, qd, efforts = (np.asarray(v, dtype=float) for v in (q, qd, efforts))
        if q.ndim == 1:
            return self._module.forward_one(q, qd, efforts, self._one_parameters())
        q, qd, efforts = self._batch(q, qd, efforts)
        m, n = self._sizes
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
        q, qd, efforts = (np.asarray(v, dtype=float) for v in (q, qd, efforts))
        if q.ndim == 1:
            q_next, qd_next, ok = self._module.rk4_one(
                q, qd, efforts, self._one_parameters(), float(dt)
            )
            failed = not ok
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
        q, qd, u = (np.asarray(v, dtype=float) for v in (q, qd, u))
        if q.ndim == 1:
            return self._module.regular_one(q, qd, u, self._one_parameters())
        q, qd, u = self._batch(q, qd, u)
        out = np.empty((len(q), self._sizes[1]))
        self._module.regular_batch(q, qd, u, self._parameters, out)
        return out

    def modified_law_efforts(
        self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, u_dot: np.ndarray
    ) -> np.ndarray:
        """Eq. (3.41): T = N*^P u-dot + M*^P u + B*, (..., n) in ``name_mot`` order."""
        q, qd, u, u_dot = (np.asarray(v, dtype=float) for v in (q, qd, u, u_dot))
        if q.ndim == 1:
            return self._module.modified_one(q, qd, u, u_dot, self._one_parameters())
        q, qd, u, u_dot = self._batch(q, qd, u, u_dot)
        out = np.empty((len(q), self._sizes[1]))
        self._module.modified_batch(q, qd, u, u_dot, self._parameters, out)
        return out

    def singularity_distance(self, q: np.ndarray) -> float | np.ndarray:
        """The distance to the drive singularity [rad or 1], a float or (N,)."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            return self._module.distance_one(q)
        q = np.ascontiguousarray(q)
        out = np.empty(len(q))
        self._module.distance_batch(q, out)
        return out


def compile_mechanism(mechanism: Mechanism) -> CompiledMechanism:
    """The compiled algorithms of ``mechanism`` (its parameters), built at the first use.

    The module of the description is loaded once per process; another model of the same
    mechanism (:meth:`Mechanism.scaled`, :meth:`Mechanism.stack`) reuses it.
    """
    path = compiled_path(mechanism)
    if path not in _MODULES:
        _MODULES[path] = _load(mechanism)
    return CompiledMechanism(mechanism, _MODULES[path])
