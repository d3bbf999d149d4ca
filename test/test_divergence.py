"""Issue 13, item 10: a diverging simulation stops with one line, no NaN and no RuntimeWarning.

Reproductions of the issue: ``omega0 = 10000`` (the accepted maximum) on
scenario 1 puts zeta1 at -5.3e6 m after two steps; ``eps_deg: 89`` makes
the modified law fail at rest at t = 0 (since issue 20 a scenario file cannot
ask for it -- its path starts within eps of the singularity -- so it is set
on scenario 1 in memory, as a live change of singularity_eps would).  The plant's sessions
(:mod:`rpr_plant.stepping`), the offline engine and ``rpr-sim`` must stop
at the first unphysical state (:mod:`rpr_plant.divergence`), naming the
step, the state and the likely cause; ``rpr-run`` reports the plant's line
and leaves a closed bag.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import next_domain_id
from support import DEFAULT, consistent_states

from rpr_analysis import sim
from rpr_analysis.bagio import read_bag
from rpr_analysis.offline import RunFailure, simulate, simulate_batch
from rpr_analysis.scenarios import (
    Scenario,
    config_dir,
    load_manipulator,
    load_scenarios,
    read_yaml,
)
from rpr_control.guard import GuardedController
from rpr_control.law import SampledController
from rpr_interfaces.contract import ERROR, EXIT_FAILURE
from rpr_plant.divergence import LOOP_CLOSURE_DRIFT, state_fault, unphysical_states
from rpr_plant.model import ManipulatorParams, loop_closure
from rpr_plant.stepping import End, LockstepSession, PlantSettings, RealtimeSession, State

BIN = Path(sys.executable).parent
Q0 = (1.0439, 1.1960, 1.7023, 0.7729, 5.5501)
HUGE = np.array([0.0, 1e9, 0.0])
"""F1 = 1e9 N on leg 1: the state leaves the manipulator's within a few steps."""


def plant_settings(mode: str, steps: int = 50) -> PlantSettings:
    return PlantSettings.from_values(
        mode=mode,
        dt=1e-3,
        duration=steps * 1e-3,
        command_timeout=1.0,
        timeout_policy="zero_effort",
        initial_q=Q0,
        manipulator=DEFAULT.to_dict(),
    )


@pytest.fixture(scope="module")
def diverging(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Scenario 1 of the shipped file with omega0 = 1e4 (``om``)."""
    data = read_yaml(config_dir() / "scenarios.yaml")
    data["scenarios"] = {
        "1": data["scenarios"]["1"],
        "om": {"controller": {"omega0": 10000.0}},
    }
    path = tmp_path_factory.mktemp("diverging") / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def eps_89(diverging: Path, plant: ManipulatorParams) -> Scenario:
    """Scenario 1 with eps_deg = 89 (``eps``), set in memory: its path starts 46.6 deg away."""
    one = load_scenarios(diverging, plant)["1"]
    settings = one.controller.with_changes(singularity_eps=math.radians(89.0))
    return dataclasses.replace(one, id="eps", controller=settings)


def test_unphysical_states_batch_and_single_agree() -> None:
    """Finite, legs > 0 and phi within LOOP_CLOSURE_DRIFT: each broken one is named."""
    (q, qd), (q2, qd2) = consistent_states(DEFAULT, 2, seed=3)
    nan = q.copy()
    nan[0] = math.nan
    short = q.copy()
    short[3] = -0.2
    broken = q2.copy()
    broken[4] += 1e-3  # theta3 turned without closing the loop: phi ~ b * 1e-3 m
    assert np.max(np.abs(loop_closure(DEFAULT, broken))) > 100 * LOOP_CLOSURE_DRIFT
    states = np.array([q, nan, short, broken, q2])
    rates = np.array([qd, qd, qd, qd2, qd2])
    assert unphysical_states(DEFAULT, states, rates).tolist() == [False, True, True, True, False]
    faults = [state_fault(DEFAULT, a, b) for a, b in zip(states, rates)]
    assert faults[0] is None and faults[4] is None
    assert faults[1].startswith("the state is not finite (q = [nan, ")
    assert faults[2].startswith("leg length zeta2 = -0.2 m <= 0 (q = [")
    assert faults[3].startswith("the loop closure is broken by ")
    assert not unphysical_states(DEFAULT, q, qd) and unphysical_states(DEFAULT, nan, qd)


def test_a_fall_under_zero_efforts_stays_physical() -> None:
    """No false alarm: the platform falling freely for 1 s (zeta1 to 3.3 m) is a physical motion."""
    session = LockstepSession(plant_settings("lockstep", steps=1000))
    session.start(0)
    for k in range(1000):
        assert isinstance(session.command(k * 1_000_000, np.zeros(3), k), State)
    assert session.q[1] > 3.0 and not unphysical_states(DEFAULT, session.q, session.qd)


def test_lockstep_plant_stops_at_the_first_unphysical_state() -> None:
    """The End (exit code 3, ERROR) names the step, the state and the efforts; no NaN goes out."""
    session = LockstepSession(plant_settings("lockstep"))
    session.start(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        outcomes = [session.command(k * 1_000_000, HUGE, k) for k in range(50)]
    ends = [i for i, o in enumerate(outcomes) if isinstance(o, End)]
    assert ends, "the session integrated on"
    k = ends[0] + 1  # the step whose state failed
    end = outcomes[ends[0]]
    assert (end.code, end.level) == (EXIT_FAILURE, ERROR) and session.ended == end
    assert end.message.startswith(f"the simulation diverged at step {k} (t = {k * 1e-3:g} s): ")
    assert "after efforts [0, 1e+09, 0]" in end.message and "likely cause: " in end.message
    assert end.message.endswith("run stopped") and "\n" not in end.message
    assert session.step == k - 1 and not unphysical_states(DEFAULT, session.q, session.qd)
    assert all(isinstance(o, State) for o in outcomes[: ends[0]])
    assert all(o is None for o in outcomes[ends[0] + 1 :])  # ended: later commands are stale


def test_realtime_plant_stops_at_the_first_unphysical_state() -> None:
    """advance() gives the End at the step's deadline instead of an unphysical state."""
    session = RealtimeSession(plant_settings("realtime"))
    session.start(0)
    session.schedule(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k in range(50):
            session.command(k * 1_000_000, HUGE, k * 1_000_000 + 1000)
            session.close_step((k + 1) * 1_000_000)
            outcome = session.advance()
            if isinstance(outcome, End):
                break
            session.state_sent((k + 1) * 1_000_000)
    assert isinstance(outcome, End), "the session integrated on"
    assert outcome.code == EXIT_FAILURE and outcome.level == ERROR
    assert outcome.message.startswith(f"the simulation diverged at step {k + 1} ")
    assert session.step == k and not unphysical_states(DEFAULT, session.q, session.qd)


def test_the_nodes_loop_with_eps_89_stops_at_the_first_unphysical_state(diverging: Path) -> None:
    """The controller node's guard rail and the lockstep plant, without ROS, on eps_deg = 89.

    The law fails at rest at t = 0 (zero efforts held), then drives the state
    away; the plant used to integrate on to NaN (step 763).  Now the session
    ends at the first unphysical state, with no warning, and every state it
    took is physical.
    """
    plant = load_manipulator()
    scenario = eps_89(diverging, plant)
    model = scenario.controller_model(plant)
    guarded = GuardedController(
        SampledController(scenario.controller, model, scenario.motion(model), scenario.dt)
    )
    session = LockstepSession(
        PlantSettings.from_values(
            mode="lockstep",
            dt=scenario.dt,
            duration=scenario.duration,
            command_timeout=1.0,
            timeout_policy="zero_effort",
            initial_q=scenario.start_q(plant),
            manipulator=plant.to_dict(),
        )
    )
    session.start(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k in range(scenario.steps + 1):
            answer = guarded.answer(k * scenario.dt, session.q, session.qd)
            if k == 0:
                assert answer.failure is not None  # the law fails at rest: zeros held
            outcome = session.command(k * 1_000_000, answer.efforts, k)
            if isinstance(outcome, End):
                break
            assert not unphysical_states(DEFAULT, session.q, session.qd)
    assert isinstance(outcome, End) and outcome.code == EXIT_FAILURE
    assert k < scenario.steps and session.step == k
    assert outcome.message.startswith(f"the simulation diverged at step {k + 1} ")


@pytest.mark.parametrize("sampling", ["zoh", "continuous"])
def test_offline_engine_names_the_scenario_step_and_state_without_warnings(
    diverging: Path, sampling: str
) -> None:
    """omega0 = 1e4: found at step 2 (zoh: zeta1 = -5.3e6 m); in a batch, the failing run named."""
    plant = load_manipulator()
    scenarios = load_scenarios(diverging, plant)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(RunFailure) as single:
            simulate(scenarios["om"], plant, sampling)
        with pytest.raises(RunFailure) as batch:
            simulate_batch([scenarios["1"], scenarios["om"]], plant, sampling)
    text = str(single.value)
    assert text.startswith("scenario om: the simulation diverged at step 2 (t = 0.002 s): "), text
    assert "likely cause: the closed loop diverged" in text
    assert sampling != "zoh" or "leg length zeta1 = -5.332e+06 m <= 0 (q = [" in text
    assert str(batch.value) == text and batch.value.run == (1,)


def test_a_law_failing_at_rest_in_the_modified_law_names_its_cause(diverging: Path) -> None:
    """eps_deg = 89: the modified law runs 40 deg from the singularity, singular at rest."""
    plant = load_manipulator()
    with pytest.raises(RunFailure) as failure:
        simulate(eps_89(diverging, plant), plant)
    text = str(failure.value)
    assert text.startswith("scenario eps: the control law failed at step 0 (t = 0 s): "), text
    assert "likely cause: the modified law (Eq. 4.224) runs 40.5 deg" in text
    assert "singularity_eps = 89 deg), with the platform at rest" in text


def test_rpr_sim_of_a_diverging_scenario_is_one_line_and_exit_1(
    diverging: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Exit code 1 (docs/reliability.md), one error line, no RuntimeWarning, no traceback."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = sim.main(["--scenarios-file", str(diverging), "--scenario", "om", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert err.startswith("rpr-sim: error: scenario om: the simulation diverged at step 2 "), err
    assert len(err.splitlines()) == 1


def test_rpr_run_of_a_diverging_scenario_stops_the_plant_and_closes_the_bag(
    diverging: Path, tmp_path: Path
) -> None:
    """The plant exits 3 with its line, rpr-run exits 1 quoting it, the bag is closed."""
    bag = tmp_path / "bag"
    done = subprocess.run(
        [
            str(BIN / "rpr-run"),
            "--scenarios-file",
            str(diverging),
            "--scenario",
            "om",
            "--bag",
            str(bag),
            "--domain-id",
            str(next_domain_id()),
            "--quiet",
            "--no-pinning",
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    err = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert err[-1].startswith(
        "rpr-run: error: the plant failed (exit code 3): the simulation diverged at step 2 "
    ), err[-1]
    assert (bag / "metadata.yaml").is_file()
    recorded = read_bag(bag)
    assert len(recorded.series.t) == 2  # states 0 and 1, each answered; the unphysical one not sent
    assert np.all(np.isfinite(recorded.series.q))
