"""Issue 13, item 9: values the nodes refuse are refused by the scenario checks, with one range.

Scenario ``dt: 0.5``, ``0.3``, ``1e-7`` and ``mass_scale: 1e6`` passed the
scenario checks and ``rpr-sim``, then the nodes refused them after starting.
The ranges are now defined once (:mod:`rpr_plant.ranges`); the plant's and
the controller's parameter tables, the controller's model and the scenario
checks all take them from there, so each value is refused by all of them,
naming the same range.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from rpr_analysis import plan, run, sim
from rpr_analysis.scenarios import ConfigError, config_dir, load_scenarios, read_yaml
from rpr_control.configuration import model_from_parameters
from rpr_control.controller_parameters import PARAMETER_SPECS
from rpr_interfaces.node_kit import ParameterError
from rpr_plant import ranges
from rpr_plant.plant_parameters import parameter_specs

REFUSED = [
    pytest.param("dt", 0.5, ranges.DT, id="dt-0.5"),
    pytest.param("dt", 0.3, ranges.DT, id="dt-0.3"),
    pytest.param("dt", 1e-7, ranges.DT, id="dt-1e-7"),
    pytest.param("duration", 2e6, ranges.DURATION, id="duration-2e6"),
    pytest.param("mass_scale", 1e6, ranges.MASS_SCALE, id="mass_scale-1e6"),
]


def scenario_file(tmp_path: Path, **defaults: float) -> Path:
    """The shipped file's scenario 1 alone, its defaults changed."""
    data = read_yaml(config_dir() / "scenarios.yaml")
    data["defaults"].update(defaults)
    data["scenarios"] = {"1": data["scenarios"]["1"]}
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def spec(specs, name: str):
    return next(s for s in specs if s.name == name)


def test_the_nodes_declare_the_ranges_of_rpr_plant_ranges() -> None:
    """Both nodes' dt and duration are declared with the one range (closed bounds)."""
    for name, accepted in (("dt", ranges.DT), ("duration", ranges.DURATION)):
        for table in (parameter_specs(), PARAMETER_SPECS):
            declared = spec(table, name)
            assert (declared.low, declared.high) == (accepted.low, accepted.high)
    assert str(ranges.MASS_SCALE) in spec(PARAMETER_SPECS, "model.mass_scale").accepted()


@pytest.mark.parametrize(("key", "value", "accepted"), REFUSED)
def test_scenario_checks_refuse_what_the_nodes_refuse(
    tmp_path: Path, key: str, value: float, accepted: ranges.Range
) -> None:
    """The scenario check and each node that takes the value refuse it, naming the same range."""
    path = scenario_file(tmp_path, **{key: value})
    with pytest.raises(ConfigError) as refused:
        load_scenarios(path)
    assert str(refused.value) == (
        f"{path} (scenario 1): {key}={value!r} is outside the accepted range {accepted} "
        "(the range of the plant and controller nodes)"
    )
    if key == "mass_scale":
        values = {s.name: s.default for s in PARAMETER_SPECS} | {"model.mass_scale": value}
        with pytest.raises(ValueError, match=r"is outside the accepted range \(0, 10\)"):
            model_from_parameters(values)
        return
    for table in (parameter_specs(), PARAMETER_SPECS):
        with pytest.raises(ParameterError, match=rf"parameter {key}={value!r} is outside"):
            spec(table, key).check(value)


@pytest.mark.parametrize(
    "defaults",
    [{"dt": 0.1}, {"dt": 1e-5}, {"mass_scale": 1.05}],
    ids=["dt-0.1", "dt-1e-5", "mass_scale-1.05"],
)
def test_values_at_and_within_the_bounds_pass_everywhere(tmp_path: Path, defaults) -> None:
    """No check is stricter than the others: the bounds themselves are accepted by all."""
    (scenario,) = load_scenarios(scenario_file(tmp_path, **defaults)).values()
    for key, value in defaults.items():
        assert getattr(scenario, key) == value
        if key == "dt":
            assert spec(parameter_specs(), "dt").check(value) == value
            assert spec(PARAMETER_SPECS, "dt").check(value) == value


@pytest.mark.parametrize(
    ("tool", "options"),
    [(sim.main, ["--quiet"]), (plan.main, []), (run.main, ["--quiet"])],
    ids=["rpr-sim", "rpr-plan", "rpr-run"],
)
def test_tools_refuse_before_anything_starts(
    tmp_path: Path, tool, options: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    """rpr-sim, rpr-plan and rpr-run: one line naming the value and the range, exit 2."""
    path = scenario_file(tmp_path, dt=0.5)
    code = tool(["--scenarios-file", str(path), "--scenario", "1", *options])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "dt=0.5 is outside the accepted range [1e-05, 0.1] s" in err
