"""Study files: scenarios_file, noise by name, model error per URDF body, success by name.

- An old-format study (STUDY below, the shipped eps-omega0-noise.yaml) gives the runs it
  gave before these keys: its draws equal, bit for bit, those recorded with the code
  before them (numpy's PCG64 streams are fixed), its figures to 1e-9 relative; and the same
  study written with the new keys gives the same runs.jsonl byte for byte.
- ``model_error`` scales the hand model's m_k, I_k, g_k of the body the URDF link is: the hand
  model with the study's factors against the engine (rpr_mechanism) with the same factors on
  that link, the total energy (coordinate-free) at 20 random states to 1e-12 relative (both
  are O(1) sums of a few hundred products).
- Every refusal is one ``rpr-study: error:`` line naming the value and the known names.
- A worst run's rpr-sim command, run from another directory, reproduces its figures (1e-9).
"""

from __future__ import annotations

import json
import math
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from support import random_consistent_states

import rpr_mechanism.mechanism as engine
from rpr_analysis.study import (
    MODEL_ERROR_BODIES,
    NOISE_NAMES,
    TASK_NAMES,
    load_study,
    main,
    run_chunk,
)
from rpr_interfaces.contract import ACTUATED_JOINT_NAMES
from rpr_mechanism import load_mechanism
from rpr_plant import model as hand

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
WAIT = 60.0
"""Seconds rpr-sim may take on a loaded machine (it normally takes two)."""

STUDY = {
    "base": "short",  # bench/short_line_scenarios.yaml: 75 steps of 4 ms through one crossing
    "scenarios_file": "short.yaml",
    "chunk_runs": 4,
    "grid": {"eps_deg": [0.5, 1.0], "noise_scale": [0.0, 1.0]},
    "monte_carlo": {
        "samples": 2,
        "seed": 22,
        "noise": {"std": [2e-4] * 5 + [2e-3] * 5},
        "parameter_error": {"distribution": "normal", "width": 0.03},
    },
    "success": {
        "effort_limits": "controller",
        "error_after_crossing": [2.0, 2.0, 0.5],
        "cross_every_singularity": True,
    },
}
"""A study of the earlier format: 8 runs of 0.3 s."""

OLD_RUNS = {
    1: (
        2029936861,
        [0.9747337727058191, 0.9393821280878748, 1.032636673072203, 1.0449627214959152],
        [299.64645190094905, 237.9506337851227, 297.89378388484505],
        [1.9698887352221084, 1.286816836254534, 0.48075210266712665],
        ["effort"],
    ),
    6: (
        1606223262,
        [1.0279260223729045, 0.9992505320725099, 1.004041155639733, 0.9554225367803085],
        [294.5594207539372, 234.1979435287127, 298.86628957221416],
        [2.6362263944786912, 1.6989808200268408, 0.25087616089040726],
        ["effort", "error"],
    ),
}
"""Runs of STUDY before these keys: noise seed, the first four model factors, peak_effort
[N.m, N, N], error_after_crossing [mm, mm, deg], failures."""

SHIPPED_LAST_DRAW = (25410014, [1.0173457957200127, 1.018509338195636, 1.00963515181791])
"""eps-omega0-noise.yaml's run 1279 before these keys: noise seed, first three factors."""


def write_study(directory: Path, study: dict, name: str = "tiny") -> Path:
    """The study file ``name``.yaml and the short line's scenario file in ``directory``."""
    shutil.copy(ROOT / "bench" / "short_line_scenarios.yaml", directory / "short.yaml")
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def new_format(study: dict) -> dict:
    """``study`` (of STUDY's form) with every value given by name."""
    out = json.loads(json.dumps(study))
    out["monte_carlo"]["noise"]["std"] = {"positions": 2e-4, "rates": 2e-3}
    out["success"]["error_after_crossing"] = {"x": 2.0, "y": 2.0, "yaw": 0.5}
    out["success"]["effort_limits"] = dict(zip(ACTUATED_JOINT_NAMES, (250.0, 300.0, 300.0)))
    return out


def test_an_old_format_study_gives_the_runs_it_gave(tmp_path: Path) -> None:
    study = load_study(write_study(tmp_path, STUDY))
    lines = run_chunk(study, range(study.runs))
    for run, (seed, factors, peak, after, failures) in OLD_RUNS.items():
        record = json.loads(lines[run])
        assert record["draws"]["noise_seed"] == seed
        assert record["draws"]["model_factors"][:4] == factors
        assert record["metrics"]["peak_effort"] == pytest.approx(peak, rel=1e-9)
        assert record["metrics"]["error_after_crossing"] == pytest.approx(after, rel=1e-9)
        assert record["failures"] == failures
    named = load_study(write_study(tmp_path, new_format(STUDY), "named"))
    assert named.noise_std == study.noise_std and named.success == study.success
    assert run_chunk(named, range(named.runs)) == lines

    shipped = load_study(ROOT / "config" / "studies" / "eps-omega0-noise.yaml")
    assert shipped.noise_std == (1e-4,) * 5 + (1e-2,) * 5
    assert shipped.parameter_error == ("uniform", 0.02) and shipped.model_error is None
    assert shipped.sim_args == ("--scenario", "5") and shipped.runs == 1280
    draws = shipped.draws(1279)
    assert (draws["noise_seed"], draws["model_factors"][:3]) == SHIPPED_LAST_DRAW


@pytest.mark.parametrize("name", ["eps-omega0-noise.yaml", "per-body-model-error.yaml"])
def test_every_shipped_study_file_loads(name: str) -> None:
    study = load_study(ROOT / "config" / "studies" / name)
    assert study.inputs[1][1] == str(ROOT / "config" / "scenarios.yaml")


def test_scenarios_file_is_relative_to_the_study_file(tmp_path: Path) -> None:
    (tmp_path / "studies").mkdir()
    path = write_study(tmp_path, {**STUDY, "scenarios_file": "../short.yaml"})
    moved = tmp_path / "studies" / "tiny.yaml"
    path.rename(moved)
    study = load_study(moved)
    assert study.sim_args == (
        "--scenario",
        "short",
        "--scenarios-file",
        str(tmp_path / "short.yaml"),
    )
    assert ("scenario file", str(tmp_path / "short.yaml")) in [w[:2] for w in study.inputs]
    default = {**STUDY, "base": "5", "grid": {"eps_deg": [0.5]}}
    del default["scenarios_file"]
    shipped = load_study(write_study(tmp_path, default, "default"))
    assert shipped.sim_args == ("--scenario", "5")
    assert shipped.inputs[1][1] == str(ROOT / "config" / "scenarios.yaml")


def test_noise_by_joint_name_puts_each_value_in_the_contract_s_order(tmp_path: Path) -> None:
    study = json.loads(json.dumps(STUDY))
    study["monte_carlo"]["noise"]["std"] = {"theta1": 1e-4, "zeta1_rate": 1e-2, "theta3": 2e-4}
    named = load_study(write_study(tmp_path, study))
    # theta1 zeta1 theta2 zeta2 theta3, then their rates (rpr_interfaces.contract.JOINT_NAMES)
    expected = [1e-4, 0.0, 0.0, 0.0, 2e-4, 0.0, 1e-2, 0.0, 0.0, 0.0]
    assert list(named.noise_std) == expected
    assert NOISE_NAMES[:5] == ("theta1", "zeta1", "theta2", "zeta2", "theta3")
    study["monte_carlo"]["noise"]["std"] = expected
    listed = load_study(write_study(tmp_path, study, "listed"))
    assert run_chunk(named, [6, 7]) == run_chunk(listed, [6, 7])
    study["monte_carlo"]["noise"]["std"] = {"rates": 1e-2}
    assert load_study(write_study(tmp_path, study)).noise_std == (0.0,) * 5 + (1e-2,) * 5


@pytest.fixture(scope="module")
def rpr2(tmp_path_factory: pytest.TempPathFactory) -> engine.Mechanism:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RPR_CACHE_DIR", str(tmp_path_factory.mktemp("mechanism-cache")))
        return load_mechanism(ROOT / "config" / "mechanisms" / "2rpr")


def test_the_names_are_the_2rpr_description_s(rpr2: engine.Mechanism) -> None:
    links = rpr2.description.links
    assert set(MODEL_ERROR_BODIES) == {n for n, link in links.items() if link.inertial is not None}
    assert set(MODEL_ERROR_BODIES) == set(rpr2.body_names)
    assert TASK_NAMES == rpr2.description.task
    assert ACTUATED_JOINT_NAMES == rpr2.description.actuated


def test_model_error_scales_the_body_the_urdf_link_is(
    rpr2: engine.Mechanism, tmp_path: Path
) -> None:
    study = json.loads(json.dumps(STUDY))
    del study["monte_carlo"]["parameter_error"]
    stds = dict(zip(MODEL_ERROR_BODIES, (0.05, 0.1, 0.15, 0.2, 0.12)))
    study["monte_carlo"]["model_error"] = stds
    loaded = load_study(write_study(tmp_path, study))
    factors = dict(zip(hand.MODEL_ERROR_PARAMETERS, loaded.draws(4)["model_factors"]))
    scaled = rpr2
    for link, k in MODEL_ERROR_BODIES.items():
        kinds = {"mass": f"m{k}", "inertia": f"I{k}", "centre": f"g{k}"}
        scaled = scaled.with_factors({kind: factors[n] for kind, n in kinds.items()}, (link,))
    p = hand.ManipulatorParams().with_factors(list(factors.values()))
    qu, qdu = random_consistent_states(rpr2, 20, seed=5)
    # the hand model's (theta1, zeta1, theta2, zeta2, theta3) from the URDF's (theta1, zeta1,
    # theta3 - theta1, theta2, zeta2); the energy is the same in both coordinates
    q, qd = (
        np.column_stack([u[:, 0], u[:, 1], u[:, 3], u[:, 4], u[:, 0] + u[:, 2]]) for u in (qu, qdu)
    )
    np.testing.assert_allclose(
        engine.total_energy(scaled, qu, qdu), hand.total_energy(p, q, qd), rtol=1e-12
    )
    assert not np.allclose(
        engine.total_energy(rpr2, qu, qdu), hand.total_energy(p, q, qd), rtol=1e-6
    )  # the factors change the energy

    study["monte_carlo"]["model_error"] = {"leg1_piston": 0.1}
    one = load_study(write_study(tmp_path, study))
    moved = [
        n for n, f in zip(hand.MODEL_ERROR_PARAMETERS, one.draws(4)["model_factors"]) if f != 1
    ]
    assert moved == ["m2", "I2", "g2"]
    study["monte_carlo"]["model_error"] = dict.fromkeys(MODEL_ERROR_BODIES, 0.05)
    every = load_study(write_study(tmp_path, study))
    study["monte_carlo"]["parameter_error"] = {"distribution": "normal", "width": 0.05}
    del study["monte_carlo"]["model_error"]
    normal = load_study(write_study(tmp_path, study))
    assert every.draws(7) == normal.draws(7)


def test_success_bounds_by_name_check_only_the_named_coordinates(tmp_path: Path) -> None:
    study = json.loads(json.dumps(STUDY))
    study["success"] = {"error_after_crossing": {"yaw": 0.5}, "effort_limits": {"zeta2": 300.0}}
    success = load_study(write_study(tmp_path, study)).success
    assert success.error_bound == (math.inf, math.inf, 0.5)
    assert success.effort_limits == (math.inf, math.inf, 300.0)
    metrics = {
        "diverged": None,
        "peak_effort": [900.0, 900.0, 150.0],
        "error_after_crossing": [50.0, 50.0, 0.25],
        "saturated_steps": 0,
        "crossed": 1,
        "crossings": 1,
    }
    assert success.failures(metrics) == [] and success.margin(metrics) == 0.5
    metrics["error_after_crossing"][2] = 0.6
    metrics["peak_effort"][2] = 330.0
    assert success.failures(metrics) == ["effort", "error"]
    assert success.margin(metrics) == pytest.approx(1.2)


def _changed(section: str, key: str, value: object) -> dict:
    study = json.loads(json.dumps(STUDY))
    study[section][key] = value
    return study


def _noise(std: object) -> dict:
    study = json.loads(json.dumps(STUDY))
    study["monte_carlo"]["noise"]["std"] = std
    return study


def _model_error(value: object, keep_parameter_error: bool = False) -> dict:
    study = json.loads(json.dumps(STUDY))
    if not keep_parameter_error:
        del study["monte_carlo"]["parameter_error"]
    study["monte_carlo"]["model_error"] = value
    return study


REFUSED = {
    "unknown joint in the noise": (
        _noise({"theta4": 1e-4}),
        "monte_carlo.noise.std names 'theta4', which is not a measured value of the 2-RPR; the "
        "known ones are positions, rates, theta1, zeta1, theta2, zeta2, theta3, theta1_rate, ",
    ),
    "groups beside names": (
        _noise({"positions": 1e-4, "zeta1_rate": 1e-2}),
        "gives positions beside values by joint name; give either positions and rates",
    ),
    "negative noise": (_noise({"rates": -1.0}), "std.rates=-1.0 must be a number >= 0"),
    "noise not a list or mapping": (_noise("big"), "std='big' must map one or more of"),
    "unknown body": (
        _model_error({"leg3_piston": 0.1}),
        "monte_carlo.model_error names 'leg3_piston', which is not a body (a link with mass) of "
        "config/mechanisms/2rpr/robot.urdf; the known ones are leg1_cylinder, leg1_piston, "
        "leg2_cylinder, leg2_piston, platform",
    ),
    "model error too wide": (
        _model_error({"platform": 0.3}),
        "model_error.platform=0.3 must be a number >= 0 and < 0.25",
    ),
    "model error and parameter error": (
        _model_error({"platform": 0.1}, keep_parameter_error=True),
        "gives both parameter_error (one width for every body) and model_error",
    ),
    "unknown task coordinate": (
        _changed("success", "error_after_crossing", {"x": 1.0, "z": 1.0}),
        "success.error_after_crossing names 'z', which is not a task coordinate of the 2-RPR; "
        "the known ones are x, y, yaw",
    ),
    "unactuated joint's limit": (
        _changed("success", "effort_limits", {"theta2": 10.0}),
        "names 'theta2', which is not an actuated joint of the 2-RPR; the known ones are "
        "theta1, zeta1, zeta2",
    ),
    "zero bound by name": (
        _changed("success", "error_after_crossing", {"yaw": 0}),
        "success.error_after_crossing.yaw=0 must be a number > 0",
    ),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_a_bad_new_key_is_refused_in_one_sentence(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study, expected = REFUSED[case]
    assert main([str(write_study(tmp_path, study)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rpr-study: error: ") and err.count("\n") == 1, err
    assert expected in err, err
    assert not (tmp_path / "out").exists()


def test_a_missing_scenarios_file_names_both_paths(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_study(tmp_path, {**STUDY, "scenarios_file": "gone/short.yaml"})
    assert main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"rpr-study: error: {path}: scenarios_file='gone/short.yaml' names "
        f"{tmp_path / 'gone' / 'short.yaml'}, which is not a file (the name is relative to the "
        "study file's directory)\n"
    )


@pytest.mark.timeout(180)
def test_a_worst_run_of_a_new_format_study_is_reproduced_by_its_command(tmp_path: Path) -> None:
    (tmp_path / "studies").mkdir()
    study = new_format(_model_error({"leg2_piston": 0.1, "platform": 0.2}))
    study["monte_carlo"]["noise"]["std"] = {"zeta2": 2e-4, "theta3_rate": 2e-3}
    study["scenarios_file"] = "../short.yaml"
    path = write_study(tmp_path, study)
    moved = tmp_path / "studies" / "new.yaml"
    path.rename(moved)
    out = tmp_path / "out"
    assert main([str(moved), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    records = {r["run"]: r for r in map(json.loads, (out / "runs.jsonl").read_text().splitlines())}
    worst = json.loads((out / "summary.json").read_text())["worst_runs"]
    noisy = next(w for w in worst if records[w["run"]]["settings"]["noise_scale"] == 1.0)
    words = shlex.split(noisy["command"])
    assert "--noise-std" in words and "--model-factors" in words
    (tmp_path / "elsewhere").mkdir()
    done = subprocess.run(
        [str(BIN / words[0]), *words[1:], "--json", str(tmp_path / "run.json"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=WAIT,
        cwd=tmp_path / "elsewhere",
    )
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "run.json").read_text())["scenarios"][0]
    metrics = records[noisy["run"]]["metrics"]
    assert [abs(v) for v in result["max_effort"]] == pytest.approx(metrics["peak_effort"], rel=1e-9)
    assert [abs(v) for v in result["ss_error_after"]] == pytest.approx(
        metrics["final_error"], rel=1e-9
    )
    assert yaml.safe_load((out / "study.yaml").read_text()) == study
