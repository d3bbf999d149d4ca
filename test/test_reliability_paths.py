"""Issue 20, paths and planning: reach and sample bounds, ends on the singularity, (4.107) at speed.

References: the thesis' manipulator (Section 4.6, max(a, b, c) = a = 1 m, so
the reach of :func:`rpr_control.paths.max_leg_length` is 10 m) and its line,
which crosses the drive singularity at s_d = 0.6618041289032811 m; the
consistency condition (4.107) evaluated directly on the planned motion
(:func:`rpr_plant.model.consistency_residual`), independently of the
planner's affine split of it.
"""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis import plan as plan_cli
from rpr_analysis import run as run_cli
from rpr_analysis import sim as sim_cli
from rpr_analysis.plan import EXIT_BAD_INPUT, check_scenario
from rpr_analysis.scenarios import config_dir, load_scenario, read_yaml
from rpr_control.paths import (
    MAX_SAMPLES,
    ArcPath,
    LinePath,
    WaypointPath,
    find_crossings,
    max_leg_length,
    sample_grid,
)
from rpr_control.planner import AUTO, CONSISTENT_RESIDUAL, plan_motion
from rpr_plant.model import (
    ManipulatorParams,
    consistency_residual,
    inverse_kinematics,
    joint_accelerations,
    singularity_distance,
)

THESIS = ManipulatorParams()
S_D = 0.6618041289032811
"""The thesis line's crossing [m]: a line of this length ends on the singular point."""

MAX_PEAK_BYTES = 5e6
"""Most memory [B] (tracemalloc peak) a refused huge path may take: the refusal takes 40-200 kB
(65 poses); sampling the capped fine grid (9.6 MB of derivatives) would exceed it, and main
asked for 7.5 GiB (the line) and 39 GiB (the arc)."""


def scenario_file(tmp_path: Path, path: dict, **overrides: object) -> Path:
    """A scenario file holding scenario ``s``: the defaults with ``path``, a planned start.

    ``crossings: auto`` and ``initial_q: null`` (the run starts on the path's first pose);
    ``overrides`` replace top-level keys.
    """
    defaults = dict(read_yaml(config_dir() / "scenarios.yaml")["defaults"])
    for key in ("t_d", "v_d"):
        defaults.pop(key)
    defaults.update(initial_q=None, crossings=AUTO, **overrides)
    defaults["path"] = path
    file = tmp_path / "s.yaml"
    file.write_text(yaml.safe_dump({"defaults": defaults, "scenarios": {"s": {}}}))
    return file


THESIS_LINE = {"type": "line", "x0": 0.8, "y0": 0.916, "direction_deg": 200.0, "theta3_deg": 320.0}


def refused(main, file: Path, capsys) -> str:
    """Run a tool's ``main`` on scenario ``s`` of ``file``: it exits 2 with one line; that line."""
    assert main(["--scenario", "s", "--scenarios-file", str(file)]) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    return lines[0]


# ---------------------------------------------------------------------------
# Item 5: size limits on paths
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "where"),
    [
        (dict(THESIS_LINE, length=1.0e6), "s = 15625 m of its 1e+06 m"),
        (
            {
                "type": "arc",
                "center": [0.6, 0.69],
                "radius": 1.0e6,
                "start_deg": 50.0,
                "sweep_deg": 300.0,
                "theta3_deg": 300.0,
            },
            "s = 0 m of its 5.23599e+06 m",
        ),
        (
            {
                "type": "waypoints",
                "points": [
                    [0.8, 0.916, 320.0],
                    [1e6, 0.0, 320.0],
                    [0.0, 1e6, 320.0],
                    [0.9, 0.9, 320.0],
                ],
            },
            "s = 56805.6 m of its 3.63556e+06 m",
        ),
    ],
    ids=["line-1e6", "arc-radius-1e6", "waypoints-out-1e6"],
)
def test_a_path_beyond_the_reach_is_refused_at_once_by_plan_sim_and_run(
    tmp_path: Path, capsys, path: dict, where: str
) -> None:
    file = scenario_file(tmp_path, path)
    # The memory bound stands for the time too (no test depends on wall-clock speed): the
    # work is proportional to the samples taken, 65 poses here.
    tracemalloc.start()
    try:
        line = refused(plan_cli.main, file, capsys)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MAX_PEAK_BYTES
    assert line.startswith("rpr-plan: error: ") and "path: the path goes out of the" in line
    assert where in line and "m, more than the reach of 10 m (10 times the manipulator's" in line
    for main, prog in ((sim_cli.main, "rpr-sim"), (run_cli.main, "rpr-run")):
        assert refused(main, file, capsys) == line.replace("rpr-plan", prog, 1)


def test_grids_are_capped_and_a_non_finite_arc_length_is_refused() -> None:
    assert sample_grid(LinePath(length=1.0e6)).shape == (MAX_SAMPLES + 1,)
    assert sample_grid(LinePath(length=1.5e300)).shape == (MAX_SAMPLES + 1,)
    np.testing.assert_allclose(np.diff(sample_grid(LinePath(length=64.0))), 1e-3, rtol=1e-9)
    with pytest.raises(ValueError, match=r"arc radius=1e\+308 m sweeping .* not a finite length"):
        ArcPath((0.6, 0.69), 1e308, 0.0, 6.0, 5.0)
    assert max_leg_length(THESIS) == 10.0


def test_a_path_within_the_reach_but_beyond_the_thesis_strokes_still_runs(tmp_path: Path) -> None:
    # A waypoint curve out to legs of 5 m: inside the 10 m reach, so not refused.
    points = [[0.8, 0.916, 320.0], [3.0, 3.0, 320.0], [0.9, 0.916, 320.0]]
    file = scenario_file(
        tmp_path, {"type": "waypoints", "points": points}, trajectory="cubic", duration=4.0
    )
    scenario = load_scenario("s", file)
    assert isinstance(scenario.path, WaypointPath)


# ---------------------------------------------------------------------------
# Item 14: a path that starts or ends on the singularity
# ---------------------------------------------------------------------------


def test_a_line_ending_on_the_singular_point_is_a_tangency_the_planner_refuses() -> None:
    assert find_crossings(THESIS, LinePath()).s[0] == S_D
    line = LinePath(length=S_D)
    found = find_crossings(THESIS, line)
    assert found.s == () and found.tangencies == (S_D,)
    with pytest.raises(ValueError, match="touches the drive singularity without crossing it"):
        plan_motion(THESIS, line, "consistent", 1.0, AUTO)


@pytest.mark.parametrize(
    ("path", "text"),
    [
        (dict(THESIS_LINE, length=S_D), "the path ends 2.036e-13 deg from the drive singularity"),
        (dict(THESIS_LINE, length=S_D - 0.005), "the path ends 0.285 deg from the drive"),
        ("start", "the path starts 2.036e-13 deg from the drive singularity (at s = 0 m"),
    ],
    ids=["ends-on-it", "ends-inside-eps", "starts-on-it"],
)
def test_a_path_starting_or_ending_within_eps_is_refused_by_plan_sim_and_run(
    tmp_path: Path, capsys, path: dict | str, text: str
) -> None:
    if path == "start":
        x = LinePath().pose(S_D)
        path = dict(THESIS_LINE, x0=float(x[0]), y0=float(x[1]), direction_deg=20.0, length=0.5)
    file = scenario_file(tmp_path, path)
    line = refused(plan_cli.main, file, capsys)
    assert line.startswith("rpr-plan: error: ") and text in line
    assert "within eps = 0.5 deg, where a motion at rest cannot cross it" in line
    for main, prog in ((sim_cli.main, "rpr-sim"), (run_cli.main, "rpr-run")):
        assert refused(main, file, capsys) == line.replace("rpr-plan", prog, 1)


def test_the_end_inside_eps_is_inside_it_and_one_just_outside_runs(tmp_path: Path) -> None:
    # The second case above ends inside eps, not on the singularity.
    q, _ = inverse_kinematics(THESIS, LinePath().pose(S_D - 0.005))
    assert 0.0 < singularity_distance(q) < math.radians(0.5)
    scenario = load_scenario("s", scenario_file(tmp_path, dict(THESIS_LINE, length=S_D - 0.02)))
    assert scenario.plan(THESIS).crossings == ()


# ---------------------------------------------------------------------------
# Item 20: (4.107) at a very short duration
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("duration", [1e-3, 1e-4, 1e-5])
def test_a_consistent_plan_is_consistent_at_any_speed(duration: float) -> None:
    # CONSISTENT_RESIDUAL (1e-9) is relative to the size of the terms of (4.107) (~v^2):
    # checked here directly on the planned motion, at up to v = 2.8e5 m/s.
    plan = plan_motion(THESIS, LinePath(), "consistent", duration, AUTO)
    (c,) = plan.crossings
    assert c.consistent and c.residual <= CONSISTENT_RESIDUAL
    s, v, a, _ = (float(x) for x in plan.law.evaluate(c.t))
    d = LinePath().derivatives(s)
    q, qd = inverse_kinematics(THESIS, d[0], d[1] * v)
    terms = [
        abs(float(consistency_residual(THESIS, q, qd, joint_accelerations(THESIS, q, qd, xdd))))
        for xdd in (d[2] * v**2, d[1] * a + d[2] * v**2)
    ]
    assert terms[1] <= CONSISTENT_RESIDUAL * terms[0]


def test_rpr_plan_calls_the_short_duration_consistent(tmp_path: Path) -> None:
    file = scenario_file(tmp_path, dict(THESIS_LINE, length=1.5), duration=1e-5, dt=1e-5)
    check = check_scenario(load_scenario("s", file), THESIS)
    assert not any("inconsistent" in reason for reason in check.reasons)


@pytest.mark.parametrize(
    ("controller", "text"),
    [
        ({"path.length": 1.0e6}, "path goes out of the manipulator's reach: at s = 15625 m"),
        ({"singularity_eps": 1.0}, "the path starts 46.6 deg from the drive singularity"),
    ],
    ids=["length-1e6", "eps-1-rad"],
)
def test_rpr_run_params_are_held_to_the_same_path_checks(
    tmp_path: Path, capsys, controller: dict, text: str
) -> None:
    # The controller node's own start-up check (controller_from_parameters), which rpr-run
    # applies to a --params file before anything starts.
    file = scenario_file(tmp_path, dict(THESIS_LINE, length=1.5))
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"controller": {"ros__parameters": controller}}))
    argv = ["--scenario", "s", "--scenarios-file", str(file), "--params", str(params)]
    assert run_cli.main(argv) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert (
        captured.err.startswith(f"rpr-run: error: {params}: controller: ") and text in captured.err
    )
    assert len(captured.err.splitlines()) == 1


def test_a_path_that_comes_within_eps_without_crossing_says_the_modified_law_ran(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Item 14's other half: rpr-sim said "the regular law runs throughout" of such a run."""
    c, s = math.cos(math.radians(200.0)), math.sin(math.radians(200.0))
    turn = [0.8 + 0.645 * c, 0.916 + 0.645 * s, 320.0]  # 17 mm before the singular point
    path = {"type": "waypoints", "points": [[0.8, 0.916, 320.0], turn, [0.75, 0.85, 320.0]]}
    file = scenario_file(tmp_path, path)
    text = yaml.safe_load(file.read_text())
    text["defaults"]["controller"]["eps_deg"] = 2.0
    file.write_text(yaml.safe_dump(text))
    assert sim_cli.main(["--scenario", "s", "--scenarios-file", str(file)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "never crosses the drive singularity but comes within eps" in first
    assert "the modified law ran" in first and "regular law runs throughout" not in first
