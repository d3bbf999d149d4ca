"""Our batch closed loop against MuJoCo: us per run-step with the law over MuJoCo's us per mj_step.

MuJoCo (a bench-only dependency, requirements-bench.txt) steps the same 2-RPR
built as MJCF from the manipulator's parameters (config/manipulator.yaml,
Section 4.6): leg 1 a hinge theta1 and a slide zeta1, the platform a hinge on
leg 1's tip (relative angle theta3 - theta1), leg 2 a hinge theta2 at C and a
slide zeta2, the loop closed at D by a ``connect`` equality, masses, centres
and inertias as in Eqs. (4.34)-(4.38), gravity along -y, RK4 at 1 ms, no
contacts.  It replays the efforts of our scenario 5 run (``mj_step`` with
``ctrl`` set each step, no controller); ``mujoco_step_us`` is the fastest of
``--mujoco-repeats`` 1 s replays, per step.  ``mujoco_acceleration_difference``
is the largest difference of MuJoCo's joint accelerations from our
``forward_dynamics`` over states of that run [rad/s^2, m/s^2]: the two are the
same mechanism up to MuJoCo's soft constraint.

Ours: ``rpr-sim --sweep``'s work without the metrics, a sweep of scenario 5
(eps x omega0 x mass_scale, 1950 and 500 runs of 1 s) built, planned and run
by :func:`rpr_analysis.offline.simulate_batch` (start-up included), each
repeat in a fresh process (no plans cached); ``batch_*_run_step_us`` is the
fastest of ``--repeats`` divided by runs x steps, and ``mujoco_ratio_*`` that
over ``mujoco_step_us`` (the goal of issue 17: <= 0.2).

Prints one JSON object.  ``--quick``: 4 and 2 runs, one repeat (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from rpr_analysis.offline import simulate, simulate_batch
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_analysis.sweep import parse_grid, sweep_scenario
from rpr_plant.dynamics import DEFAULT_STEP, forward_dynamics
from rpr_plant.model import ManipulatorParams

__all__ = ["SWEEPS", "batch_seconds", "main", "mjcf", "mujoco_state"]

BASE_SCENARIO = "5"
SWEEPS = {
    "large": ["eps_deg=0.1:3.0:0.1", "omega0=20:80:5", "mass_scale=0.9,0.95,1.0,1.05,1.1"],
    "small": ["eps_deg=0.1:2.5:0.1", "omega0=20:50:10", "mass_scale=0.9,0.95,1.0,1.05,1.1"],
}
"""The sweeps of scenario 5 timed: 1950 and 500 runs."""
QUICK_SWEEPS = {"large": ["eps_deg=0.5,1.0", "omega0=30,50"], "small": ["eps_deg=0.5,1.0"]}
COMPARED_STATES = range(0, 1001, 50)
"""The rows of the scenario 5 run at which the accelerations are compared."""


def mjcf(p: ManipulatorParams, dt: float = DEFAULT_STEP) -> str:
    """The 2-RPR of the parameters p as an MJCF document (RK4 at ``dt`` [s], SI units).

    Joints in tree order: theta1, zeta1, the platform's angle relative to leg 1
    (theta3 - theta1), theta2, zeta2; motors on theta1, zeta1, zeta2 (T1, F1, F2).
    The ``connect`` is made nearly hard (solimp 0.9999, solref at twice the step).
    """

    def inertial(x: float, y: float, mass: float, inertia: float) -> str:
        # Only the z inertia acts in the plane; x and y equal it (a valid inertia).
        return (
            f'<inertial pos="{x!r} {y!r} 0" mass="{mass!r}" '
            f'diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>'
        )

    centre5 = (p.g5 * math.cos(p.beta), p.g5 * math.sin(p.beta))
    return f"""<mujoco model="2-RPR">
  <option timestep="{dt!r}" integrator="RK4" gravity="0 {-p.gravity!r} 0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="cylinder1">
      <joint name="theta1" type="hinge" axis="0 0 1"/>
      {inertial(p.g1, 0.0, p.m1, p.I1)}
      <body name="piston1">
        <joint name="zeta1" type="slide" axis="1 0 0"/>
        {inertial(-p.g2, 0.0, p.m2, p.I2)}
        <body name="platform">
          <joint name="platform" type="hinge" axis="0 0 1"/>
          {inertial(*centre5, p.m5, p.I5)}
          <site name="D_platform" pos="{p.b!r} 0 0"/>
        </body>
      </body>
    </body>
    <body name="cylinder2" pos="{p.a!r} 0 0">
      <joint name="theta2" type="hinge" axis="0 0 1"/>
      {inertial(p.g3, 0.0, p.m3, p.I3)}
      <body name="piston2">
        <joint name="zeta2" type="slide" axis="1 0 0"/>
        {inertial(-p.g4, 0.0, p.m4, p.I4)}
        <site name="D_leg2" pos="0 0 0"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect site1="D_platform" site2="D_leg2" solref="{2.0 * dt!r} 1"
             solimp="0.9999 0.9999 0.001"/>
  </equality>
  <actuator>
    <motor joint="theta1"/>
    <motor joint="zeta1"/>
    <motor joint="zeta2"/>
  </actuator>
</mujoco>
"""


def mujoco_state(q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Our (q, qd) (5,) as MuJoCo's (qpos, qvel) in the joint order of :func:`mjcf`."""
    order = [0, 1, 4, 2, 3]
    qpos, qvel = q[order], qd[order]
    qpos[2] -= q[0]
    qvel[2] -= qd[0]
    return qpos, qvel


def our_accelerations(qacc: np.ndarray) -> np.ndarray:
    """MuJoCo's qacc (in :func:`mjcf`'s order) as our qdd [theta1, zeta1, theta2, zeta2, theta3]."""
    return np.array([qacc[0], qacc[1], qacc[3], qacc[4], qacc[0] + qacc[2]])


def batch_seconds(axes: list[str]) -> tuple[int, int, float]:
    """(runs, steps, wall seconds) of building and running the sweep ``axes`` of scenario 5."""
    plant, base = load_manipulator(), load_scenario(BASE_SCENARIO)
    grid = parse_grid(axes)
    t0 = time.perf_counter()
    series = simulate_batch([sweep_scenario(base, point) for point in grid], plant, "zoh")
    return len(grid), len(series[0].t) - 1, time.perf_counter() - t0


def fresh_process_batch_seconds(axes: list[str]) -> tuple[int, int, float]:
    """:func:`batch_seconds` in a new interpreter (nothing planned or cached before)."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        return pool.submit(batch_seconds, axes).result()


def mujoco_figures(repeats: int) -> dict[str, float]:
    """MuJoCo's us per step replaying scenario 5's efforts, and its acceleration difference."""
    import mujoco

    plant = load_manipulator()
    series = simulate(load_scenario(BASE_SCENARIO), plant, "zoh")
    model = mujoco.MjModel.from_xml_string(mjcf(plant, DEFAULT_STEP))
    data = mujoco.MjData(model)
    difference = 0.0
    for k in COMPARED_STATES:
        data.qpos[:], data.qvel[:] = mujoco_state(series.q[k], series.qd[k])
        data.ctrl[:] = series.efforts[k]
        mujoco.mj_forward(model, data)
        ours, _ = forward_dynamics(plant, series.q[k], series.qd[k], series.efforts[k])
        difference = max(difference, float(np.abs(our_accelerations(data.qacc) - ours).max()))
    efforts = series.efforts[:-1]
    best = math.inf
    for _ in range(repeats):
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = mujoco_state(series.q[0], series.qd[0])
        t0 = time.perf_counter()
        for effort in efforts:
            data.ctrl[:] = effort
            mujoco.mj_step(model, data)
        best = min(best, (time.perf_counter() - t0) / len(efforts))
    return {
        "mujoco_step_us": round(best * 1e6, 2),
        "mujoco_acceleration_difference": float(f"{difference:.3g}"),
    }


def main(argv: list[str] | None = None) -> int:
    """Time both sides and print the JSON object; returns the exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="4- and 2-run batches, one repeat (smoke test)"
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed batches per size")
    parser.add_argument("--mujoco-repeats", type=int, default=20, help="timed MuJoCo replays")
    args = parser.parse_args(argv)
    sweeps = QUICK_SWEEPS if args.quick else SWEEPS
    repeats, mujoco_repeats = (1, 2) if args.quick else (args.repeats, args.mujoco_repeats)
    results = mujoco_figures(mujoco_repeats)
    for size, axes in sweeps.items():
        print(f"mujoco_ratio: {size} batch", file=sys.stderr, flush=True)
        timings = [fresh_process_batch_seconds(axes) for _ in range(repeats)]
        runs, steps = timings[0][0], timings[0][1]
        per_run_step = min(seconds for _, _, seconds in timings) / (runs * steps) * 1e6
        results[f"batch_{size}_runs"] = runs
        results[f"batch_{size}_run_step_us"] = round(per_run_step, 3)
    # MuJoCo again after the batches: the fastest of both series, under the same load.
    again = mujoco_figures(mujoco_repeats)["mujoco_step_us"]
    results["mujoco_step_us"] = min(results["mujoco_step_us"], again)
    for size in sweeps:
        results[f"mujoco_ratio_{size}"] = round(
            results[f"batch_{size}_run_step_us"] / results["mujoco_step_us"], 3
        )
    json.dump(results, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
