"""Issue 13, item 7: every time law is checked before anything runs, naming what would work.

With the fixed crossing (t_d = 0.62 s, v_d = 1.7 m/s) a 2 s or 60 s
duration used to give a law that runs backwards and off the 1.5 m path
(s = 4.7 m, 3.7e6 m); the printed sextic fits 1 s only.  Every planner user
(scenario checks, rpr-sim, rpr-plan, rpr-run, the controller node) goes
through :func:`rpr_control.planner.plan_motion`, which must refuse such a
law in one sentence naming the duration and the durations that would work.
The refusals and the accepted laws are checked here against s(t) sampled
densely, independently of :func:`~rpr_control.planner.check_time_law`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_analysis import plan
from rpr_analysis.scenarios import ConfigError, config_dir, load_scenarios, read_yaml
from rpr_control.configuration import controller_from_parameters
from rpr_control.controller_parameters import PARAMETER_SPECS
from rpr_control.paths import LinePath
from rpr_control.planner import (
    TimeLawError,
    consistent_acceleration,
    plan_motion,
    polynomial_time_law,
    working_durations,
)
from rpr_plant.model import ManipulatorParams

P = ManipulatorParams()
LINE = LinePath()
THESIS_CROSSING = ((0.62, 1.7),)
SAMPLES = 20001
TOLERANCE = 1e-9
"""[m]: s(t) may dip below its running maximum, or out of [0, L], by round-off only."""


def stays_on_the_path(law, length: float) -> bool:
    """Whether s(t) sampled at SAMPLES points of [0, T] is non-decreasing and within [0, L]."""
    s = np.array([law.evaluate(t)[0] for t in np.linspace(0.0, law.duration, SAMPLES)])
    return bool(
        np.all(np.diff(s) >= -TOLERANCE) and s.min() >= -TOLERANCE and s.max() <= length + TOLERANCE
    )


def interval(message: str) -> tuple[float, float]:
    """The durations 'from about A to B s' a refusal names."""
    found = re.search(r"durations from about ([0-9.e+-]+) to ([0-9.e+-]+) s keep the law", message)
    assert found, message
    return float(found.group(1)), float(found.group(2))


@pytest.mark.parametrize("duration", [2.0, 60.0])
def test_the_fixed_crossing_at_other_durations_is_refused_naming_what_works(
    duration: float,
) -> None:
    """The refusal names the duration and an interval whose inside works and outside does not."""
    with pytest.raises(TimeLawError) as refused:
        plan_motion(P, LINE, "consistent", duration, THESIS_CROSSING)
    message = str(refused.value)
    assert f"with duration={duration!r} s; " in message and "\n" not in message
    low, high = interval(message)
    assert 0.62 < low < 1.0 < high < 2.0  # the thesis' 1 s inside, the refused 2 s outside
    for inside in (low * 1.01, 1.0, high * 0.99):
        assert stays_on_the_path(
            plan_motion(P, LINE, "consistent", inside, THESIS_CROSSING).law, 1.5
        )
    for outside in (low / 1.03, high * 1.03):
        with pytest.raises(TimeLawError):
            plan_motion(P, LINE, "consistent", outside, THESIS_CROSSING)


def test_what_the_planner_refused_does_leave_the_path() -> None:
    """The unchecked consistent polynomial at 2 s (the issue's s = 4.7 m) does leave the path."""
    s_d = plan_motion(P, LINE, "consistent", 1.0, THESIS_CROSSING).crossings[0].s
    a = consistent_acceleration(P, LINE, s_d, 1.7)
    law = polynomial_time_law(1.5, 2.0, [(0.62, s_d, 1.7, a)])
    assert not stays_on_the_path(law, 1.5)


@pytest.mark.parametrize("duration", [0.5, 2.0, 60.0])
def test_the_printed_sextic_is_refused_at_any_duration_but_1_s(duration: float) -> None:
    with pytest.raises(TimeLawError) as refused:
        plan_motion(P, LINE, "thesis_sextic", duration)
    message = str(refused.value)
    assert message.startswith("trajectory='thesis_sextic' does not fit the path: the time law ")
    assert message.endswith("keeps to a path only with duration 1.0 s and a length of 1.5 m")
    assert stays_on_the_path(plan_motion(P, LINE, "thesis_sextic", 1.0).law, 1.5)


@pytest.mark.parametrize("duration", [0.3, 60.0])
def test_the_cubic_fits_any_duration(duration: float) -> None:
    """No false refusal: the cubic scaled to any duration is monotone and ends at L."""
    assert stays_on_the_path(plan_motion(P, LINE, "cubic", duration).law, 1.5)


def test_the_controller_node_refuses_with_the_same_sentence() -> None:
    """The controller's parameters plan through plan_motion: the same refusal, word for word."""
    values = {spec.name: spec.default for spec in PARAMETER_SPECS} | {"duration": 60.0}
    with pytest.raises(ValueError) as node:
        controller_from_parameters(values)
    with pytest.raises(TimeLawError) as planner:
        plan_motion(P, LINE, "consistent", 60.0, THESIS_CROSSING)
    assert str(node.value) == str(planner.value)


def test_scenario_files_and_rpr_plan_refuse_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``defaults: duration: 60.0``: ConfigError naming the file and the key; rpr-plan exit 2."""
    data = read_yaml(config_dir() / "scenarios.yaml")
    data["defaults"]["duration"] = 60.0
    data["scenarios"] = {"1": data["scenarios"]["1"]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as refused:
        load_scenarios(path)
    assert str(refused.value).startswith(f"{path} (scenario 1): t_d/v_d: the time law is not ")
    assert "with duration=60.0 s; durations from about " in str(refused.value)
    assert plan.main(["--scenarios-file", str(path), "--scenario", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "with duration=60.0 s" in err


def test_working_durations_finds_the_interval_nearest_the_request() -> None:
    """A predicate that holds on [2, 5] s: both ends to 1 %, the earliest time respected."""

    def works(T: float) -> None:
        if not 2.0 <= T <= 5.0:
            raise ValueError("no")

    for duration in (0.1, 3.0, 80.0):
        low, high = working_durations(works, duration)
        assert low == pytest.approx(2.0, rel=0.01) and high == pytest.approx(5.0, rel=0.01)
        assert 2.0 <= low and high <= 5.0  # the ends returned are durations that work
    low, _ = working_durations(works, 80.0, earliest=3.0)
    assert low == pytest.approx(3.0, rel=0.01) and low > 3.0
    assert working_durations(works, 80.0, earliest=6.0) is None
