"""``rpr-sim --sweep`` around a mechanism's scenario, through the mechanism engine.

- A 2x2 sweep of fivebar-line (omega0 x eps_deg, its distance an angle) and of 3rpr-line
  (omega0 x eps, its distance unitless) exits 0, and every grid point's figures, keyed by
  actuated joint and task coordinate, equal those of a single ``rpr-sim --set`` run of that
  point (the same engine, alone rather than in a batch) to 1e-9; the points differ (the
  settings reach the runs); the table names every actuator and coordinate.
- The refusals are one sentence and exit 2: a neighbourhood key of the other unit (naming the
  right one), ``--plots``, ``--noise-std``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rpr_analysis.sim import main

SWEEPS = {
    "fivebar-line": ["omega0=20,40", "eps_deg=0.5,1.0"],
    "3rpr-line": ["omega0=20,40", "eps=0.02,0.04"],
}


def _leaves(value: Any, where: str = "") -> dict[str, Any]:
    """The numbers (and None) of a JSON value, by path."""
    if isinstance(value, dict):
        return {
            k: v for key, item in value.items() for k, v in _leaves(item, f"{where}/{key}").items()
        }
    if isinstance(value, list):
        return {
            k: v for i, item in enumerate(value) for k, v in _leaves(item, f"{where}[{i}]").items()
        }
    return {where: value}


def _assert_same_figures(swept: dict[str, Any], alone: dict[str, Any], keys: list[str]) -> None:
    """Every figure of a sweep's run equals the single run's: numbers to 1e-9, the rest exactly."""
    figures = {k: v for k, v in swept.items() if k not in (*keys, "id")}
    assert figures, "the sweep's run has no figures"
    a, b = _leaves(figures), _leaves({k: alone[k] for k in figures})
    assert a.keys() == b.keys()
    for path, value in a.items():
        if isinstance(value, float):
            np.testing.assert_allclose(value, b[path], rtol=1e-9, atol=1e-9, err_msg=path)
        else:
            assert value == b[path], path


@pytest.mark.parametrize("base", list(SWEEPS))
def test_every_point_of_a_mechanism_sweep_equals_its_single_run(
    base: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    axes = SWEEPS[base]
    assert main(["--scenario", base, "--sweep", *axes, "--json", str(tmp_path / "s.json")]) == 0
    printed = capsys.readouterr().out
    sweep = json.loads((tmp_path / "s.json").read_text())
    header, runs = sweep["sweep"], sweep["runs"]
    assert header["runs"] == len(runs) == 4 and header["axes"] == axes
    units = header["units"]
    efforts = [n for n in units if n.endswith("_effort")]
    errors = [n for n in units if n.startswith("e_")]
    assert len(efforts) == {"fivebar-line": 2, "3rpr-line": 3}[base]
    assert set(runs[0]["max_effort"]) == set(efforts)
    assert set(runs[0]["max_error_after"]) == set(errors)
    for name in efforts:
        assert f"peak |{name}| [{units[name]}]" in printed
    for name in errors:
        assert f"{name} after [{units[name]}]" in printed
    keys = [axis.partition("=")[0] for axis in axes]
    # The points differ: eps widens the neighbourhood, omega0 changes the tracking.
    assert runs[0]["modified_steps"] < runs[1]["modified_steps"]
    assert runs[0]["max_error_after"] != runs[2]["max_error_after"]
    for k, run in enumerate(runs):
        settings = [f"{key}={run[key]!r}" for key in keys]
        out = tmp_path / f"alone{k}.json"
        assert main(["--scenario", base, "--set", *settings, "--json", str(out), "--quiet"]) == 0
        (alone,) = json.loads(out.read_text())["scenarios"]
        law = alone["law"]
        for key in keys:
            assert law[key] == pytest.approx(run[key], rel=1e-12)
        _assert_same_figures(run, alone, keys)


@pytest.mark.parametrize(
    "base, extra, message",
    [
        (
            "3rpr-line",
            ["--sweep", "eps_deg=1"],
            "sweep axis eps_deg: scenario 3rpr-line runs the mechanism 'three_rpr', whose "
            "distance to the singularity is the unitless measure of A (no singularity_angle): "
            "give eps instead",
        ),
        (
            "fivebar-line",
            ["--sweep", "blend_width=0.1"],
            "sweep axis blend_width: scenario fivebar-line runs the mechanism 'fivebar', whose "
            "distance to the singularity is an angle: give blend_width_deg instead",
        ),
        (
            "5",
            ["--sweep", "eps=0.1"],
            "scenario 5 runs the hand-derived 2-RPR, whose distance to the singularity is an "
            "angle: give eps_deg instead",
        ),
        ("3rpr-line", ["--set", "eps_deg=1"], "--set eps_deg: scenario 3rpr-line"),
        ("fivebar-line", ["--set", "eps=0.1"], "--set eps: scenario fivebar-line"),
        ("3rpr-line", ["--sweep", "eps=1.5"], "eps=1.5 is outside the accepted range (0, 1)"),
        (
            "3rpr-line",
            ["--sweep", "eps=0.5", "blend_width=0.6"],
            "must satisfy eps + blend_width <= 1",
        ),
        (
            "fivebar-line",
            ["--sweep", "omega0=20,40", "--plots", "figs"],
            "--plots of a sweep draws the 2-RPR's trade-offs only: scenario fivebar-line runs",
        ),
        (
            "fivebar-line",
            ["--sweep", "omega0=20,40", "--noise-std", *["0.001"] * 8],
            "--noise-std, --delay-steps and --model-factors do not apply to a sweep",
        ),
    ],
)
def test_what_a_mechanism_sweep_refuses_is_one_sentence_and_exit_2(
    base: str,
    extra: list[str],
    message: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["--scenario", base, *extra]) == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("rpr-sim")]
    assert line.startswith("rpr-sim: error: ") and message in line, line
    assert not (tmp_path / "figs").exists()
