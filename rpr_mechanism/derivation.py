"""Chapter 2's equations derived symbolically from a planar tree, and generated as Python code.

From :class:`rpr_mechanism.planar.PlanarTree` this module builds, with sympy, the loop
closures phi(q) (Eq. 2.1), the task equations f(q) (Eq. 2.3), Gamma = d[phi; f]/dq (Eqs. 2.2,
2.4, 2.5) with its first and second time derivatives (Eqs. 2.6, 2.14), the open tree's mass
matrix M(q) and bias vector B(q, qd) of Lagrange's equations (Eq. 2.7) with their time
derivatives (Eq. 2.12), the potential energy, and the frames' positions.  Inertial
parameters stay symbols (four per body: mass, the centre's two in-plane components, the
moment of inertia about the normal), so that one derivation serves every model error.

The expressions are written out as one Python function per kernel (common subexpressions
eliminated) whose arguments are the components of the vectors and the trigonometric
functions to use: Python floats with :mod:`math` for one state, arrays with numpy for a batch
(see :mod:`rpr_mechanism.kernels`).  :func:`kernel_source` returns that module's text;
:func:`array_kernel_source` the kernels of :data:`FUSED_KERNELS` (several outputs, one
elimination) reading and writing arrays, for numba (:mod:`rpr_mechanism.compiled`).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from rpr_mechanism.errors import DescriptionError
from rpr_mechanism.planar import PlanarTree

__all__ = [
    "BODY_PARAMETERS",
    "FUSED_KERNELS",
    "KERNELS",
    "array_kernel_source",
    "closure_rows",
    "kernel_source",
]

BODY_PARAMETERS = ("mass", "centre_u", "centre_v", "inertia")
"""A body's four inertial parameters, in the parameter vector's order [kg, m, m, kg m^2]."""

KERNELS = {  # the order of rpr_mechanism.kernels.KERNEL_NAMES
    "closure": ("q",),
    "task": ("q",),
    "gamma": ("q",),
    "gamma_dot": ("q", "qd"),
    "gamma_ddot_qd": ("q", "qd", "qdd"),
    "mass": ("q", "par"),
    "mass_dot": ("q", "qd", "par"),
    "bias": ("q", "qd", "par"),
    "bias_dot": ("q", "qd", "qdd", "par"),
    "potential": ("q", "par"),
    "frame_positions": ("q",),
}
"""Each generated kernel and the vectors it takes."""

FUSED_KERNELS = {
    "closure_gamma": (("q",), ("closure", "gamma")),
    "forward_terms": (("q", "qd", "par"), ("gamma_closure", "gamma_dot_closure", "mass", "bias")),
    "regular_terms": (
        ("q", "qd", "par"),
        ("gamma", "gamma_closure", "gamma_dot_qd", "mass", "bias"),
    ),
    "dynamics": (("q", "qd", "par"), ("gamma", "gamma_dot", "mass", "bias")),
    "dynamics_rates": (("q", "qd", "qdd", "par"), ("gamma_ddot_qd", "mass_dot", "bias_dot")),
    "singularity_lines": (("q",), ("singularity_lines",)),
}
"""The compiled module's kernels of several outputs, one elimination of common subexpressions
(the sines and cosines computed once): each name's vectors, then the kernels it evaluates.
``gamma_closure`` and ``gamma_dot_closure`` are the first k rows (Gamma^G) of Gamma and
Gamma-dot, ``gamma_dot_qd`` Gamma-dot qd (m,), ``singularity_lines`` the two lines of
``singularity_angle``, f2 - f1 and f4 - f3 (6,) [m] (zeros without it)."""

_MATRICES = ("gamma", "gamma_dot", "gamma_closure", "gamma_dot_closure", "mass", "mass_dot")
"""The kernels whose outputs are matrices of m columns (written ``out[i, j]`` by fused kernels)."""

CONSTANT_TOLERANCE = 1e-13
"""Constants of the description smaller than this are exact zeros (rounding of rpy rotations)."""


def _constant(value: float) -> sp.Expr:
    if abs(value) < CONSTANT_TOLERANCE:
        return sp.Integer(0)
    if abs(value - round(value)) < CONSTANT_TOLERANCE:
        return sp.Integer(round(value))
    return sp.Float(value, 17)


def _rotate(angle: sp.Expr, vector: tuple[sp.Expr, sp.Expr]) -> tuple[sp.Expr, sp.Expr]:
    if angle == 0:
        return vector
    c, s = sp.cos(angle), sp.sin(angle)
    return (c * vector[0] - s * vector[1], s * vector[0] + c * vector[1])


def _frame_pose(
    tree: PlanarTree, name: str, q: list[sp.Symbol]
) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(u, v, delta): a frame's in-plane position [m] and rotation since q = 0 [rad]."""
    u, v, delta = sp.Integer(0), sp.Integer(0), sp.Integer(0)
    for index, offset, axis, sign, prismatic in tree.frames[name].path:
        local = (_constant(offset[0]), _constant(offset[1]))
        if index >= 0 and prismatic:
            local = (
                local[0] + _constant(axis[0]) * q[index],
                local[1] + _constant(axis[1]) * q[index],
            )
        du, dv = _rotate(delta, local)
        u, v = u + du, v + dv
        if index >= 0 and not prismatic:
            delta = delta + _constant(sign) * q[index]
    return u, v, delta


def closure_rows(tree: PlanarTree, q: list[sp.Symbol], home: np.ndarray) -> list[sp.Expr]:
    """phi(q) of Eq. (2.1): per loop [A, B], p_B - p_A in the plane (and a '6d' loop's angle).

    [m, rad].

    ``home`` fixes the multiple of 2 pi in a '6d' loop's angle.  Raises
    :class:`DescriptionError` when a loop's frames are on the same branch (no loop) or apart
    along the normal (the loop cannot close in the plane).
    """
    description = tree.description
    where = description.directory / "robot.yaml"
    rows = []
    values = dict(zip(q, home.tolist(), strict=True))
    for (a, b), kind in zip(description.closed_loop, description.closure_types, strict=True):
        path_a = {step[0] for step in tree.frames[a].path if step[0] >= 0}
        path_b = {step[0] for step in tree.frames[b].path if step[0] >= 0}
        if path_a <= path_b or path_b <= path_a:
            raise DescriptionError(
                f"{where}: closed_loop [{a}, {b}]: the two frames are on the same branch of the "
                "tree, so they close no loop (name a frame on each side of the cut joint)"
            )
        apart = tree.frames[a].normal_offset - tree.frames[b].normal_offset
        if abs(apart) > 1e-9:
            raise DescriptionError(
                f"{where}: closed_loop [{a}, {b}]: the frames are {apart:.6g} m apart along the "
                "plane's normal, so they never coincide"
            )
        ua, va, da = _frame_pose(tree, a, q)
        ub, vb, db = _frame_pose(tree, b, q)
        rows += [ub - ua, vb - va]
        if kind == "6d":
            normal_in_a = tree.frames[a].rotation0.T @ tree.normal
            normal_in_b = tree.frames[b].rotation0.T @ tree.normal
            if np.abs(normal_in_a - normal_in_b).max() > 1e-9:
                raise DescriptionError(
                    f"{where}: closed_loop [{a}, {b}] ('6d'): the frames are tilted against each "
                    "other out of the plane, so they never coincide"
                )
            angle = db - da + _constant(tree.frames[b].angle0 - tree.frames[a].angle0)
            turns = round(float(angle.subs(values)) / (2 * math.pi))
            rows.append(angle - 2 * sp.pi * turns)
    return rows


def _task(tree: PlanarTree, q: list[sp.Symbol]) -> list[sp.Expr]:
    description = tree.description
    u, v, delta = _frame_pose(tree, description.effector, q)
    h = tree.frames[description.effector].normal_offset
    coordinates = []
    for name in description.task:
        if name == "yaw":
            coordinates.append(delta + _constant(tree.frames[description.effector].angle0))
            continue
        axis = np.eye(3)["xyz".index(name)]
        e1, e2 = tree.basis
        coordinates.append(
            _constant(axis @ e1) * u
            + _constant(axis @ e2) * v
            + _constant(h * (axis @ tree.normal))
        )
    return coordinates


def _rate(expression: sp.Expr, q: list[sp.Symbol], qd: list[sp.Symbol]) -> sp.Expr:
    return sum(
        (sp.diff(expression, qi) * qdi for qi, qdi in zip(q, qd, strict=True)), sp.Integer(0)
    )


def _dynamics(tree: PlanarTree, q, qd, par) -> tuple[sp.Matrix, sp.Matrix, sp.Expr]:
    """M (Eq. 2.7), B = C(q, qd) qd + dU/dq, and U, from the bodies' Jacobians."""
    m = len(q)
    gravity = tree.basis @ tree.description.gravity
    mass = sp.zeros(m, m)
    bias = sp.zeros(m, 1)
    potential = sp.Integer(0)
    for k, body in enumerate(tree.bodies):
        mk, cu, cv, ik = par[4 * k : 4 * k + 4]
        u, v, delta = _frame_pose(tree, body.link, q)
        du, dv = _rotate(delta, (cu, cv))
        x, y = u + du, v + dv
        jx = sp.Matrix([[sp.diff(x, qi) for qi in q]])
        jy = sp.Matrix([[sp.diff(y, qi) for qi in q]])
        jw = sp.Matrix([[sp.diff(delta, qi) for qi in q]])
        mass += mk * (jx.T * jx + jy.T * jy) + ik * (jw.T * jw)
        # Centripetal and Coriolis accelerations of the centre: d/dt(J qd) at qdd = 0.
        ax = _rate((jx * sp.Matrix(qd))[0], q, qd)
        ay = _rate((jy * sp.Matrix(qd))[0], q, qd)
        bias += mk * (jx.T * ax + jy.T * ay) - mk * (
            jx.T * _constant(gravity[0]) + jy.T * _constant(gravity[1])
        )
        potential -= mk * (_constant(gravity[0]) * x + _constant(gravity[1]) * y)
    return mass, bias, potential


def _symbols(prefix: str, count: int) -> list[sp.Symbol]:
    return list(sp.symbols(f"{prefix}0:{count}", real=True)) if count else []


def kernel_source(tree: PlanarTree, home: np.ndarray, header: str) -> str:
    """The text of a Python module defining every kernel of :data:`KERNELS` for ``tree``.

    Each kernel ``name(q, [qd, qdd,] [par,] cos, sin)`` takes the vectors' components
    (sequences of floats or of arrays) and returns the flat tuple of its outputs' entries
    (row-major for matrices).  ``header`` is written as the first line (the cache key).
    """
    return _module(_outputs(tree, home), header)


def array_kernel_source(tree: PlanarTree, home: np.ndarray, header: str) -> str:
    """The kernels of :data:`FUSED_KERNELS` written for a compiler (numba): arrays in and out.

    Each ``name(vectors..., outputs...)`` reads the components of its vectors (1-D float
    arrays) and writes its kernels' outputs, matrices into 2-D arrays (``out[i, j]``) and
    vectors into 1-D ones, with one elimination of common subexpressions over all of them.
    ``cos`` and ``sin`` are :mod:`math`'s, imported by the module.  ``header`` is the first
    line.
    """
    vectors, outputs = _outputs(tree, home)
    lines = [header, '"""Generated by rpr_mechanism.derivation; do not edit."""', ""]
    lines += ["from math import cos, sin", ""]
    for name, (arguments, kernels) in FUSED_KERNELS.items():
        lines += _fused_function(name, arguments, kernels, vectors, outputs)
    return "\n".join(lines) + "\n"


def _outputs(tree: PlanarTree, home: np.ndarray) -> tuple[dict, dict[str, list[sp.Expr]]]:
    """(the symbol vectors by name, each kernel's output expressions) of :data:`KERNELS`."""
    m = len(tree.joints)
    q, qd, qdd = _symbols("q", m), _symbols("qd", m), _symbols("qdd", m)
    par = _symbols("par", 4 * len(tree.bodies))
    phi = closure_rows(tree, q, home)
    task = _task(tree, q)
    equations = sp.Matrix(phi + task)
    if equations.shape[0] != m:
        raise DescriptionError(
            f"{tree.description.directory / 'robot.yaml'}: the open tree has {m} joints but the "
            f"loops give {len(phi)} closure rows and the task {len(task)} coordinates: Gamma "
            f"(Eq. 2.5) must be square, so the loops must remove {m - len(task)} degrees of freedom"
        )
    gamma = equations.jacobian(q)
    gamma_dot = gamma.applyfunc(lambda e: _rate(e, q, qd))
    # Gamma-ddot qd (Eq. 2.14) = d/dt(Gamma-dot) qd, Gamma-dot depending on q and qd.
    gamma_ddot_qd = (
        gamma_dot.applyfunc(lambda e: _rate(e, q, qd) + _rate(e, qd, qdd))
    ) * sp.Matrix(qd)
    mass, bias, potential = _dynamics(tree, q, qd, par)
    mass_dot = mass.applyfunc(lambda e: _rate(e, q, qd))
    bias_dot = bias.applyfunc(lambda e: _rate(e, q, qd) + _rate(e, qd, qdd))
    positions = []
    for name in tree.description.links:
        u, v, _ = _frame_pose(tree, name, q)
        point = u * _constants(tree.basis[0]) + v * _constants(tree.basis[1])
        point += tree.frames[name].normal_offset * _constants(tree.normal)
        positions += list(point)
    lines = [sp.Integer(0)] * 6
    if tree.description.singularity_angle is not None:
        at = {name: 3 * i for i, name in enumerate(tree.description.links)}
        lines = [
            positions[at[end] + c] - positions[at[start] + c]
            for start, end in tree.description.singularity_angle
            for c in range(3)
        ]
    outputs = {
        "closure": list(phi),
        "task": task,
        "gamma": list(gamma),
        "gamma_dot": list(gamma_dot),
        "gamma_closure": list(gamma[: len(phi), :]),
        "gamma_dot_closure": list(gamma_dot[: len(phi), :]),
        "gamma_dot_qd": list(gamma_dot * sp.Matrix(qd)),
        "gamma_ddot_qd": list(gamma_ddot_qd),
        "mass": list(mass),
        "mass_dot": list(mass_dot),
        "bias": list(bias),
        "bias_dot": list(bias_dot),
        "potential": [potential],
        "frame_positions": positions,
        "singularity_lines": lines,
    }
    return {"q": q, "qd": qd, "qdd": qdd, "par": par}, outputs


def _module(derived: tuple[dict, dict], header: str) -> str:
    vectors, outputs = derived
    lines = [header, '"""Generated by rpr_mechanism.derivation; do not edit."""', ""]
    for name, arguments in KERNELS.items():
        lines += _function(name, arguments, vectors, outputs[name])
    return "\n".join(lines) + "\n"


def _constants(vector: np.ndarray) -> sp.Matrix:
    return sp.Matrix([_constant(float(x)) for x in vector])


def _function(
    name: str, arguments: tuple[str, ...], vectors: dict, outputs: list[sp.Expr]
) -> list[str]:
    printer = _Printer()
    lines = [f"def {name}({', '.join(arguments)}, cos, sin):"]
    for argument in arguments:
        symbols = vectors[argument]
        if symbols:
            lines.append(f"    {', '.join(str(s) for s in symbols)}, = {argument}")
    replacements, reduced = sp.cse(
        [sp.sympify(e) for e in outputs], symbols=sp.numbered_symbols("x")
    )
    for symbol, expression in replacements:
        lines.append(f"    {symbol} = {printer.doprint(expression)}")
    lines.append(f"    return ({', '.join(printer.doprint(e) for e in reduced)},)")
    lines.append("")
    return lines


def _fused_function(
    name: str, arguments: tuple[str, ...], kernels: tuple[str, ...], vectors: dict, outputs: dict
) -> list[str]:
    printer = _Printer()
    m = len(vectors["q"])
    lines = [f"def {name}({', '.join(arguments + kernels)}):"]
    for argument in arguments:
        lines += [f"    {s} = {argument}[{i}]" for i, s in enumerate(vectors[argument])]
    expressions = [sp.sympify(e) for kernel in kernels for e in outputs[kernel]]
    replacements, reduced = sp.cse(expressions, symbols=sp.numbered_symbols("x"))
    for symbol, expression in replacements:
        lines.append(f"    {symbol} = {printer.doprint(expression)}")
    done = 0
    for kernel in kernels:
        for i in range(len(outputs[kernel])):
            where = f"{i // m}, {i % m}" if kernel in _MATRICES else f"{i}"
            lines.append(f"    {kernel}[{where}] = {printer.doprint(reduced[done + i])}")
        done += len(outputs[kernel])
    lines.append("")
    return lines


class _Printer(PythonCodePrinter):
    """Plain names for cos and sin (bound by the caller), floats written in full."""

    def _print_Function(self, expr: sp.Expr) -> str:
        return f"{expr.func.__name__}({', '.join(self._print(a) for a in expr.args)})"

    _print_cos = _print_Function
    _print_sin = _print_Function

    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))

    def _print_Pi(self, expr: sp.Expr) -> str:
        return repr(math.pi)
