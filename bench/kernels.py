"""Compare the backends of the compiled kernels (issue 24) on every shipped mechanism.

For each mechanism and backend: forward dynamics, one RK4 step with the efforts held followed
by the projection onto the loop closure, the regular law's efforts (Eq. 3.18), the modified
law's efforts (Eq. 3.41) and the singularity distance; one state (us per call) and batches of
500 and 1950 runs (us per run-step).  Backends: the numpy engine (rpr_mechanism.mechanism),
numba (rpr_mechanism.compiled), JAX on CPU (jit of the same generated kernels, vmap for a
batch; skipped when jax is not installed), the hand-derived 2-RPR (rpr_plant, rpr_control) and
Pinocchio's constrained forward dynamics (one state).  Each figure is the minimum over
``--repeats`` timed loops of about 50 ms (the machine is shared; JAX: at most 3 of 10 ms,
docs/performance.md says why).  Prints one JSON object; ``--quick`` times
few loops of one mechanism (smoke test), ``--mechanism NAME`` (repeatable) the named ones only.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import rpr_mechanism.mechanism as engine
from rpr_mechanism import load_mechanism
from rpr_mechanism.compiled import compile_mechanism
from rpr_mechanism.kinematics import project_onto_closure
from rpr_plant.model import HAND_FROM_URDF

__all__ = ["main"]

MECHANISMS = Path(__file__).resolve().parents[1] / "config" / "mechanisms"
SHIPPED = ("2rpr", "fivebar", "3rpr")
ALGORITHMS = ("forward_dynamics", "rk4_step", "regular_law", "modified_law", "distance")
STEP = 1e-3


def best_time(fn: Callable[[], object], repeats: int, budget: float) -> float:
    """The minimum over ``repeats`` loops of the time of one fn() [s], loops of ~``budget`` s."""
    fn()
    start = time.perf_counter()
    fn()
    count = max(1, int(budget / max(time.perf_counter() - start, 1e-7)))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(count):
            fn()
        best = min(best, (time.perf_counter() - start) / count)
    return best


def consistent_states(mechanism: engine.Mechanism, count: int, seed: int):
    """Closed configurations near home, rates in the null space of Gamma^G, away from Type II."""
    rng = np.random.default_rng(seed)
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    qs, qds = [], []
    while len(qs) < count:
        guess = mechanism.home + rng.normal(scale=0.05, size=mechanism.home.shape)
        q, residual = engine.solve_closure(mechanism, guess, fixed=mechanism.actuated)
        if residual > 1e-12 or engine.singularity_distance(mechanism, q) < 0.05:
            continue
        null = np.linalg.svd(engine.gamma(mechanism, q)[:k])[2][k:].T
        qs.append(q)
        qds.append(null @ rng.normal(size=null.shape[1]))
    return np.array(qs), np.array(qds)


def numpy_engine(mechanism: engine.Mechanism) -> dict[str, Callable]:
    """The numpy engine's algorithms; the RK4 step composed of its forward dynamics."""
    m = len(mechanism.joint_names)

    def rk4_step(q, qd, efforts):
        def derivative(y):
            qdd, _ = engine.forward_dynamics(mechanism, y[..., :m], y[..., m:], efforts)
            return np.concatenate((y[..., m:], qdd), axis=-1)

        y = np.concatenate((q, qd), axis=-1)
        k1 = derivative(y)
        k2 = derivative(y + 0.5 * STEP * k1)
        k3 = derivative(y + 0.5 * STEP * k2)
        k4 = derivative(y + STEP * k3)
        y = y + (STEP / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return project_onto_closure(mechanism, y[..., :m], y[..., m:])

    return {
        "forward_dynamics": lambda q, qd, t, u, ud: engine.forward_dynamics(mechanism, q, qd, t),
        "rk4_step": lambda q, qd, t, u, ud: rk4_step(q, qd, t),
        "regular_law": lambda q, qd, t, u, ud: engine.regular_law_efforts(mechanism, q, qd, u),
        "modified_law": lambda q, qd, t, u, ud: engine.modified_law_efforts(
            mechanism, q, qd, u, ud
        ),
        "distance": lambda q, qd, t, u, ud: engine.singularity_distance(mechanism, q),
    }


def numba_kernels(mechanism: engine.Mechanism) -> dict[str, Callable]:
    """rpr_mechanism.compiled."""
    c = compile_mechanism(mechanism)
    return {
        "forward_dynamics": lambda q, qd, t, u, ud: c.forward_dynamics(q, qd, t),
        "rk4_step": lambda q, qd, t, u, ud: c.rk4_step(q, qd, t, STEP),
        "regular_law": lambda q, qd, t, u, ud: c.regular_law_efforts(q, qd, u),
        "modified_law": lambda q, qd, t, u, ud: c.modified_law_efforts(q, qd, u, ud),
        "distance": lambda q, qd, t, u, ud: c.singularity_distance(q),
    }


def jax_kernels(mechanism: engine.Mechanism) -> dict[str, Callable]:
    """The generated kernels traced by JAX (float64), the algorithms of the engine in jnp."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    functions = mechanism.kernels.functions
    m, n = len(mechanism.joint_names), len(mechanism.task_names)
    k = m - n
    par = jnp.asarray(mechanism.parameters)
    actuated, unactuated = list(mechanism.actuated), list(mechanism.unactuated)
    on, off = (list(i) for i in mechanism.effector_branch)
    prefer = jnp.ones(k)
    if mechanism.singular_row is not None:
        prefer = prefer.at[unactuated.index(mechanism.singular_row)].set(1.0 + 1e-9)

    def kernel(name, shape, *vectors):
        values = functions[name](*vectors, jnp.cos, jnp.sin)
        return jnp.stack([jnp.asarray(v, dtype=float) for v in values]).reshape(shape)

    def forward(q, qd, efforts):
        g, gd = kernel("gamma", (m, m), q)[:k], kernel("gamma_dot", (m, m), q, qd)[:k]
        system = jnp.block([[kernel("mass", (m, m), q, par), -g.T], [g, jnp.zeros((k, k))]])
        applied = jnp.zeros(m).at[jnp.array(actuated)].set(efforts)
        rhs = jnp.concatenate((applied - kernel("bias", (m,), q, qd, par), -gd @ qd))
        return jnp.linalg.solve(system, rhs)[:m]

    def project(q, qd):
        def not_closed(state):
            return (jnp.max(jnp.abs(kernel("closure", (k,), state[0]))) >= 1e-13) & (state[1] < 30)

        def newton(state):
            q, i = state
            jac = kernel("gamma", (m, m), q)[:k][:, jnp.array(off)]
            step = jnp.linalg.solve(jac, kernel("closure", (k,), q))
            return q.at[jnp.array(off)].add(-step), i + 1

        q = jax.lax.while_loop(not_closed, newton, (q, 0))[0]
        g = kernel("gamma", (m, m), q)[:k]
        rates = jnp.linalg.solve(g[:, jnp.array(off)], -g[:, jnp.array(on)] @ qd[jnp.array(on)])
        return q, qd.at[jnp.array(off)].set(rates)

    def rk4(q, qd, efforts):
        a1 = forward(q, qd, efforts)
        q2, v2 = q + 0.5 * STEP * qd, qd + 0.5 * STEP * a1
        a2 = forward(q2, v2, efforts)
        q3, v3 = q + 0.5 * STEP * v2, qd + 0.5 * STEP * a2
        a3 = forward(q3, v3, efforts)
        q4, v4 = q + STEP * v3, qd + STEP * a3
        a4 = forward(q4, v4, efforts)
        return project(
            q + (STEP / 6) * (qd + 2 * v2 + 2 * v3 + v4),
            qd + (STEP / 6) * (a1 + 2 * a2 + 2 * a3 + a4),
        )

    def a_transpose(g):
        z = jnp.zeros((n, m)).at[jnp.arange(n), jnp.array(actuated)].set(1.0)
        return jnp.concatenate((g[:k], z)).T

    def accelerations(g, gd, qd, u):
        return jnp.linalg.solve(g, jnp.concatenate((jnp.zeros(k), u)) - gd @ qd)

    def regular(q, qd, u):
        g = kernel("gamma", (m, m), q)
        qdd = accelerations(g, kernel("gamma_dot", (m, m), q, qd), qd, u)
        rows = kernel("mass", (m, m), q, par) @ qdd + kernel("bias", (m,), q, qd, par)
        return jnp.linalg.solve(a_transpose(g), rows)[k:]

    def modified(q, qd, u, u_dot):
        g, gd = kernel("gamma", (m, m), q), kernel("gamma_dot", (m, m), q, qd)
        qdd = accelerations(g, gd, qd, u)
        jerk_rhs = jnp.concatenate((jnp.zeros(k), u_dot)) - 2 * gd @ qdd
        qddd = jnp.linalg.solve(g, jerk_rhs - kernel("gamma_ddot_qd", (m,), q, qd, qdd))
        rows_g, rows_gd = g[:k].T[jnp.array(unactuated)], gd[:k].T[jnp.array(unactuated)]
        norms = jnp.linalg.norm(rows_g, axis=-1)
        norm_rates = jnp.sum(rows_g * rows_gd, axis=-1) / norms
        unit = rows_g / norms[:, None]
        unit_dot = rows_gd / norms[:, None] - rows_g * (norm_rates / norms**2)[:, None]
        gram_dot = unit_dot @ unit.T
        values, vectors = jnp.linalg.eigh(unit @ unit.T)
        v, others = vectors[:, 0], vectors[:, 1:]
        v_dot = -others @ ((others.T @ ((gram_dot + gram_dot.T) @ v)) / (values[1:] - values[0]))
        choice = jnp.argmax(jnp.abs(v) * prefer)
        w, w_dot = v / norms, v_dot / norms - v * norm_rates / norms**2
        c = jnp.zeros(m).at[jnp.array(unactuated)].set(w / w[choice])
        c_dot = (w_dot * w[choice] - w * w_dot[choice]) / w[choice] ** 2
        c_dot = jnp.zeros(m).at[jnp.array(unactuated)].set(c_dot)
        a_t = a_transpose(g)
        a_t_dot = jnp.zeros((m, m)).at[:, :k].set(gd[:k].T)
        mass = kernel("mass", (m, m), q, par)
        rows = mass @ qdd + kernel("bias", (m,), q, qd, par)
        rates = (
            mass @ qddd
            + kernel("mass_dot", (m, m), q, qd, par) @ qdd
            + kernel("bias_dot", (m,), q, qd, qdd, par)
        )
        s = jnp.array(unactuated)[choice]
        d_t = a_t.at[s].set(a_t_dot.T @ c + a_t.T @ c_dot)
        rhs = rows.at[s].set(c @ rates + c_dot @ rows)
        return jnp.linalg.solve(d_t, rhs)[k:]

    lines = mechanism.description.singularity_angle
    links = list(mechanism.description.links)

    def distance(q):
        if lines is not None:
            points = kernel("frame_positions", (len(links), 3), q)
            (a, b), (c, d) = ((links.index(f1), links.index(f2)) for f1, f2 in lines)
            u, v = points[b] - points[a], points[d] - points[c]
            angle = jnp.arctan2(jnp.linalg.norm(jnp.cross(u, v)), u @ v)
            return jnp.minimum(angle, jnp.pi - angle)
        rows_g = kernel("gamma", (m, m), q)[:k].T[jnp.array(unactuated)]
        unit = rows_g / jnp.linalg.norm(rows_g, axis=-1, keepdims=True)
        return jnp.linalg.svd(unit, compute_uv=False)[-1]

    one = {
        "forward_dynamics": lambda q, qd, t, u, ud: forward(q, qd, t),
        "rk4_step": lambda q, qd, t, u, ud: rk4(q, qd, t),
        "regular_law": lambda q, qd, t, u, ud: regular(q, qd, u),
        "modified_law": lambda q, qd, t, u, ud: modified(q, qd, u, ud),
        "distance": lambda q, qd, t, u, ud: distance(q),
    }
    single = {name: jax.jit(fn) for name, fn in one.items()}
    batch = {name: jax.jit(jax.vmap(fn)) for name, fn in one.items()}

    def call(name):
        def run(q, qd, t, u, ud):
            function = single[name] if np.ndim(q) == 1 else batch[name]
            return jax.block_until_ready(function(q, qd, t, u, ud))

        return run

    return {name: call(name) for name in ALGORITHMS}


def hand_derived() -> dict[str, Callable]:
    """The hand-derived 2-RPR (states mapped from the URDF's joints to the hand model's)."""
    from rpr_control import law
    from rpr_plant import model
    from rpr_plant.dynamics import forward_dynamics, rk4_step

    p = model.ManipulatorParams()
    return {
        "forward_dynamics": lambda q, qd, t, u, ud: forward_dynamics(p, q, qd, t),
        "rk4_step": lambda q, qd, t, u, ud: rk4_step(p, q, qd, t, STEP),
        "regular_law": lambda q, qd, t, u, ud: law.regular_law_efforts(p, q, qd, u),
        "modified_law": lambda q, qd, t, u, ud: law.modified_law_efforts(p, q, qd, u, ud),
        "distance": lambda q, qd, t, u, ud: model.singularity_distance(q),
    }


def pinocchio_forward(mechanism: engine.Mechanism, directory: Path) -> Callable:
    """Pinocchio's constrained forward dynamics of the URDF (one RigidConstraintModel a loop)."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(directory / "robot.urdf"))
    model.gravity.linear = mechanism.description.gravity
    data = model.createData()
    constraints = pin.StdVec_RigidConstraintModel()
    for (a, b), kind in zip(
        mechanism.description.closed_loop, mechanism.description.closure_types, strict=True
    ):
        frame_a, frame_b = model.frames[model.getFrameId(a)], model.frames[model.getFrameId(b)]
        contact = pin.ContactType.CONTACT_3D if kind == "3d" else pin.ContactType.CONTACT_6D
        constraints.append(
            pin.RigidConstraintModel(
                contact,
                model,
                frame_a.parentJoint,
                frame_a.placement,
                frame_b.parentJoint,
                frame_b.placement,
                pin.ReferenceFrame.LOCAL,
            )
        )
    constraint_data = pin.StdVec_RigidConstraintData()
    for constraint in constraints:
        constraint_data.append(constraint.createData())
    pin.initConstraintDynamics(model, data, constraints, constraint_data)
    settings = pin.ProximalSettings(1e-14, 1e-12, 100)
    names = [model.names[i] for i in range(1, model.njoints)]
    order = [mechanism.joint_index(j) for j in names]
    continuous = [joint.nq == 2 for joint in model.joints[1:]]
    where = [names.index(mechanism.joint_names[j]) for j in mechanism.actuated]

    def forward(q, qd, efforts, u, u_dot):
        values = []
        for index, two in zip(order, continuous, strict=True):
            values += [np.cos(q[index]), np.sin(q[index])] if two else [q[index]]
        tau = np.zeros(len(names))
        tau[where] = efforts
        return pin.constraintDynamics(
            model,
            data,
            np.array(values),
            qd[order],
            tau,
            constraints,
            constraint_data,
            settings,
        )

    return forward


def measure(
    backend: dict[str, Callable], states: tuple, sizes: tuple[int, ...], repeats: int, budget
) -> dict[str, float]:
    """Microseconds per call of one state, and per run-step of each batch size."""
    figures = {}
    for name, fn in backend.items():
        one = tuple(v[0] for v in states)
        figures[f"{name}_one_us"] = 1e6 * best_time(lambda: fn(*one), repeats, budget)
        for size in sizes:
            batch = tuple(v[:size] for v in states)
            per_batch = best_time(lambda: fn(*batch), repeats, budget)
            figures[f"{name}_{size}_us_per_run_step"] = 1e6 * per_batch / size
    return figures


BACKENDS = ("numpy_engine", "numba", "jax", "hand_derived", "pinocchio")


def time_backend(
    backend: str, quick: bool, repeats: int, names: tuple[str, ...] = SHIPPED
) -> dict[str, dict[str, float]]:
    """The figures of one backend on the mechanisms ``names`` it serves (mechanism -> figures)."""
    names, sizes = (("fivebar",), (5,)) if quick else (names, (500, 1950))
    budget = 0.001 if quick else 0.05
    if backend == "jax" and not quick:  # longer loops hung in block_until_ready on this host
        repeats, budget = min(repeats, 3), 0.01
    figures = {}
    for name in names:
        if backend == "hand_derived" and name != "2rpr":
            continue
        mechanism = load_mechanism(MECHANISMS / name)
        q, qd = consistent_states(mechanism, max(sizes), seed=1)
        rng = np.random.default_rng(2)
        tasks = [rng.normal(size=(len(q), len(mechanism.task_names))) for _ in range(3)]
        states = (q, qd, 5.0 * tasks[0], tasks[1], tasks[2])
        print(f"timing {backend} on {name} ...", file=sys.stderr, flush=True)
        if backend == "pinocchio":
            forward = pinocchio_forward(mechanism, MECHANISMS / name)
            one = tuple(v[0] for v in states)
            figures[name] = {
                "forward_dynamics_one_us": 1e6 * best_time(lambda: forward(*one), repeats, budget)
            }
        elif backend == "hand_derived":
            hand = (q @ HAND_FROM_URDF.T, qd @ HAND_FROM_URDF.T, *states[2:])
            figures[name] = measure(hand_derived(), hand, sizes, repeats, budget)
        else:
            build = {"numpy_engine": numpy_engine, "numba": numba_kernels, "jax": jax_kernels}
            figures[name] = measure(build[backend](mechanism), states, sizes, repeats, budget)
    return figures


def main(argv: list[str] | None = None) -> int:
    """Time every backend and print the JSON object; returns the exit code 0.

    Each backend runs in a process of its own (``--backend``): numba's LLVM and XLA's in one
    process hung XLA's compilation on this machine.  A backend whose package is missing
    (jax, pinocchio) is left out.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one mechanism, few loops")
    parser.add_argument("--repeats", type=int, default=7, help="timed loops; the minimum counts")
    parser.add_argument("--backend", choices=BACKENDS, help="time this backend alone")
    parser.add_argument(
        "--mechanism", choices=SHIPPED, action="append", help="time this mechanism (repeatable)"
    )
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    names = tuple(args.mechanism or SHIPPED)
    if args.backend is not None:
        print(json.dumps(time_backend(args.backend, args.quick, repeats, names)))
        return 0
    results: dict[str, object] = {"load_average": list(os.getloadavg()), "cpus": os.cpu_count()}
    for backend in BACKENDS:
        command = [sys.executable, __file__, "--backend", backend, "--repeats", str(repeats)]
        command += [f"--mechanism={name}" for name in names]
        done = subprocess.run(
            command + (["--quick"] if args.quick else []), capture_output=True, text=True
        )
        if done.returncode != 0:
            print(f"{backend}: left out ({done.stderr.strip().splitlines()[-1]})", file=sys.stderr)
            continue
        for name, figures in json.loads(done.stdout).items():
            results.setdefault(name, {})[backend] = figures
    results["load_average_after"] = list(os.getloadavg())
    print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
