"""The batched offline engine and the sweep grammar."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from rpr_analysis.offline import simulate, simulate_batch
from rpr_analysis.scenarios import THESIS_SCENARIOS, load_manipulator, load_scenarios
from rpr_analysis.sim import main
from rpr_analysis.sweep import SweepError, parse_axis, parse_grid, run_sweep, sweep_scenario

MIXED = [
    "1",
    "9",
    "arc-two-crossings",
    "12",
    "3",
    "waypoints-rotating",
    "inconsistent-saturated",
    "8-blend",
]  # PD/PID, both eps, both models, cubic, saturation; an arc and a waypoint curve (piecewise
# laws); the blended law beside the hard switch
MIXED_CONTINUOUS = ["1", "arc-two-crossings", "inconsistent-saturated", "8-blend"]
# Continuous sampling evaluates the same law at each RK4 stage (four times the cost per run):
# a piecewise law, saturation and the blend suffice beside zoh's whole mix.


@pytest.mark.parametrize(
    "sampling, mixed", [("zoh", MIXED), ("continuous", MIXED_CONTINUOUS)], ids=["zoh", "continuous"]
)
def test_batch_equals_single_runs(sampling: str, mixed: list[str]) -> None:
    plant = load_manipulator()
    scenarios = load_scenarios()
    batch = simulate_batch([scenarios[s] for s in mixed], plant, sampling)
    for sid, got in zip(mixed, batch):
        want = simulate(scenarios[sid], plant, sampling)
        # Same equations on stacked arrays; numpy's vectorised sin/cos and batched solves may
        # round differently from the single-run path by an ulp, amplified to ~1e-12 over 1000 steps.
        np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-9, err_msg=sid)
        np.testing.assert_allclose(got.qd, want.qd, rtol=0, atol=1e-9, err_msg=sid)
        # The efforts are the gains (c3 = omega0^3, about 3e4) times those state differences:
        # up to 3e-8 N on another CPU's vector code (seen on scenario 12 at 2e-9 N).
        np.testing.assert_allclose(got.efforts, want.efforts, rtol=1e-9, atol=3e-8, err_msg=sid)
        np.testing.assert_array_equal(got.mode, want.mode, err_msg=sid)
        np.testing.assert_array_equal(got.limited, want.limited, err_msg=sid)


def test_batch_needs_a_common_time_base() -> None:
    scenarios = load_scenarios()
    from dataclasses import replace

    shorter = replace(scenarios["2"], duration=0.5)
    with pytest.raises(ValueError, match="different dt / duration"):
        simulate_batch([scenarios["1"], shorter], load_manipulator())


def test_good_grids() -> None:
    assert parse_axis("eps_deg=0.25:2.0:0.25") == (
        "eps_deg",
        pytest.approx([0.25 * i for i in range(1, 9)]),
    )
    assert parse_axis("omega0=20:60:10")[1] == [20, 30, 40, 50, 60]
    assert parse_axis("mass_scale=0.9,0.95,1")[1] == [0.9, 0.95, 1.0]
    grid = parse_grid(["eps_deg=0.5:1.0:0.5", "omega0=30,50"])
    assert grid == [
        {"eps_deg": 0.5, "omega0": 30},
        {"eps_deg": 0.5, "omega0": 50},
        {"eps_deg": 1.0, "omega0": 30},
        {"eps_deg": 1.0, "omega0": 50},
    ]
    sc = sweep_scenario(load_scenarios()["5"], {"eps_deg": 1.0, "omega0": 50, "mass_scale": 0.9})
    assert sc.controller.singularity_eps == pytest.approx(math.radians(1.0))
    assert sc.controller.gains() == (100.0, 2500.0, 0.0) and sc.mass_scale == 0.9
    assert parse_axis("blend_width_deg=0:1:0.5")[1] == [0.0, 0.5, 1.0]  # 0: the hard switch
    sc = sweep_scenario(load_scenarios()["5"], {"blend_width_deg": 89.0, "eps_deg": 0.5})
    assert sc.controller.blend_width == pytest.approx(math.radians(89.0))  # eps first, then band
    assert sc.id == "5:blend_width_deg=89,eps_deg=0.5"


def test_a_mechanism_scenario_takes_the_settings_of_its_unit(capsys) -> None:
    scenarios = load_scenarios()
    point = {"eps_deg": 2.0, "blend_width_deg": 1.0, "omega0": 40.0, "mass_scale": 0.9}
    fivebar = sweep_scenario(scenarios["fivebar-line"], point)  # its distance: an angle
    assert fivebar.controller.singularity_eps == pytest.approx(math.radians(2.0))
    assert fivebar.controller.blend_width == pytest.approx(math.radians(1.0))
    rpr3 = sweep_scenario(scenarios["3rpr-line"], point)  # unitless: its own eps and band
    assert rpr3.controller.singularity_eps == 0.02 and rpr3.controller.blend_width == 0.0
    for sc in (fivebar, rpr3):
        assert sc.controller.gains() == (80.0, 1600.0, 0.0) and sc.mass_scale == 0.9
    # rpr-sim --set gives every scenario of the file the point: the 3-RPR's must not stop it.
    assert main(["--scenario", "1", "--set", "eps_deg=1.0", "--quiet"]) == 0
    capsys.readouterr()
    # A sweep takes the keys of its base's unit only (test_mechanism_sweep runs them).
    with pytest.raises(SweepError, match="give eps instead"):
        run_sweep(scenarios["3rpr-line"], [point], load_manipulator())


@pytest.mark.parametrize(
    "axis, message",
    [
        ("eps_deg=2.0:1.0:0.25", "is empty (stop < start)"),
        ("omega0=20:60:0", "step=0 must be > 0"),
        ("omega0=20:60:-5", "step=-5 must be > 0"),
        ("gain=1:2:1", "unknown key 'gain'"),
        ("omega0=abc", "'abc' is not a number"),
        ("omega0", "must look like key=start:stop:step"),
        ("eps_deg=0:1:0.5", "eps_deg=0 is outside the accepted range (0, 90)"),
        ("blend_width_deg=-0.5,1", "blend_width_deg=-0.5 is outside the accepted range [0, 90)"),
        ("omega0=1:2", "a range is start:stop:step"),
    ],
)
def test_bad_grids_give_one_sentence_and_exit_2(axis: str, message: str, capsys) -> None:
    with pytest.raises(SweepError, match=re.escape(message)):
        parse_axis(axis)
    assert main(["--sweep", axis]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_sweep_cli_writes_json_and_tradeoff_figures(tmp_path: Path, capsys) -> None:
    out, plots = tmp_path / "sweep.json", tmp_path / "plots"
    assert (
        main(
            [
                "--sweep",
                "eps_deg=0.5,1.0",
                "omega0=30,50",
                "--json",
                str(out),
                "--plots",
                str(plots),
            ]
        )
        == 0
    )
    doc = json.loads(out.read_text())
    assert doc["sweep"]["runs"] == 4 and len(doc["runs"]) == 4
    by_point = {(r["eps_deg"], r["omega0"]): r for r in doc["runs"]}
    # scenario 5 swept to (eps 1 deg, omega0 30) is scenario 7: same onset as its own run
    assert by_point[(1.0, 30)]["t_onset"] < by_point[(0.5, 30)]["t_onset"]
    for name in ("sweep-jumps-vs-eps.png", "sweep-vs-omega0.png"):
        data = (plots / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert "4 runs around scenario 5" in capsys.readouterr().out


def test_sweep_of_the_blend_width_against_eps(tmp_path: Path, capsys) -> None:
    out, plots = tmp_path / "sweep.json", tmp_path / "plots"
    axes = ["eps_deg=0.5,1.0", "blend_width_deg=0,1"]
    assert main(["--sweep", *axes, "--json", str(out), "--plots", str(plots)]) == 0
    runs = {(r["eps_deg"], r["blend_width_deg"]): r for r in json.loads(out.read_text())["runs"]}
    assert len(runs) == 4
    for eps in (0.5, 1.0):
        hard, blended = runs[(eps, 0.0)], runs[(eps, 1.0)]
        assert hard["blended_steps"] == 0 < blended["blended_steps"]
        # the band takes the jump out: the largest step near the crossing falls by 4x or more
        assert max(blended["max_effort_step"]) < 0.25 * max(hard["max_effort_step"])
    data = (plots / "sweep-blend-width.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert "max step F2 [N]" in capsys.readouterr().out


@pytest.mark.parametrize("sampling", ["zoh", "continuous"])
def test_one_run_alone_is_one_state_and_equals_the_same_run_in_a_batch(sampling: str) -> None:
    plant = load_manipulator()
    scenarios = load_scenarios()
    thesis = [scenarios[sid] for sid in THESIS_SCENARIOS]  # Table 1 and Figures 8-14
    batch = simulate_batch(thesis, plant, sampling)
    for sc, in_batch in zip(thesis, batch):
        (alone,) = simulate_batch([sc], plant, sampling)
        if sc.id == "5":
            # N = 1 is one state (floats, rpr_plant.arrays), not a batch of one: simulate's
            # path bit for bit (a batch of one differs from it in the last bits).
            want = simulate(sc, plant, sampling)
            for name in ("q", "qd", "efforts", "error", "mode", "limited"):
                np.testing.assert_array_equal(getattr(alone, name), getattr(want, name))
        # Against the batch: the state to 1e-12 (m, rad and their rates; seen: 3e-13).  The
        # efforts are the law's gains (up to omega0^3 = 1.25e5) times such differences: they
        # agree to 1e-12 times the largest gain (seen: 6e-13 times it), or to 1e-12 relative
        # where they are large (the inconsistent run's 2e4 N at the singularity; seen: 6e-14).
        for name in ("q", "qd", "error"):
            np.testing.assert_allclose(
                getattr(alone, name), getattr(in_batch, name), rtol=0, atol=1e-12, err_msg=sc.id
            )
        scale = max(sc.controller.gains())
        for name in ("efforts", "demanded"):
            np.testing.assert_allclose(
                getattr(alone, name),
                getattr(in_batch, name),
                rtol=1e-12,
                atol=1e-12 * scale,
                err_msg=sc.id,
            )
        np.testing.assert_array_equal(alone.mode, in_batch.mode, err_msg=sc.id)
        np.testing.assert_array_equal(alone.limited, in_batch.limited, err_msg=sc.id)
