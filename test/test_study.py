"""rpr-study: the same runs.jsonl whatever the workers, scheduler and chunking; nothing lost.

The reference of every comparison is the study run in this process as one
chunk (:func:`rpr_analysis.study.run_chunk`, no Dask): a run's draws
depend on (seed, run index) only, so its line must be the same byte for byte
however it was chunked and wherever it ran.  The study is tiny (12 runs of
75 steps) so that the file runs in well under a minute.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from rpr_analysis.offline import Uncertainty
from rpr_analysis.scenarios import read_yaml
from rpr_analysis.study import Study, load_study, main, plan_chunks, run_chunk

BIN = Path(sys.executable).parent
WAIT = 60.0
"""Seconds any wait may take on a loaded machine (it normally takes one or two)."""

STOP_GRACE = 5.0
"""Seconds a `dask` process may take to exit on SIGTERM before it is killed."""

SCENARIOS = read_yaml(Path(__file__).resolve().parents[1] / "bench" / "short_line_scenarios.yaml")
"""A 0.3 s line through one crossing (at t = 0.12 s), 75 steps of 4 ms."""

STUDY = {
    "base": "short",
    "scenarios_file": "short.yaml",
    "chunk_runs": 3,
    "grid": {"eps_deg": [0.5, 1.0], "noise_scale": [0.0, 1.0]},
    "monte_carlo": {
        "samples": 3,
        "seed": 11,
        "noise": {"std": [1e-4] * 5 + [1e-3] * 5},
        "parameter_error": {"distribution": "uniform", "width": 0.05},
    },
    "success": {
        "effort_limits": "controller",
        "error_after_crossing": [3.0, 3.0, 0.5],
        "no_saturation": True,
        "cross_every_singularity": True,
    },
}


def write_study(directory: Path, study: dict, name: str = "tiny") -> Path:
    """The study file (and its scenario file) in ``directory``."""
    (directory / "short.yaml").write_text(yaml.safe_dump(SCENARIOS))
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_study(tmp_path_factory.mktemp("study"), STUDY)


@pytest.fixture(scope="module")
def reference(study_file: Path) -> str:
    """runs.jsonl of the study run here as a single chunk."""
    study = load_study(study_file)
    return "".join(line + "\n" for line in run_chunk(study, range(study.runs)))


def rpr_study(*args: str) -> subprocess.Popen:
    """rpr-study in its own session (so that killing the group kills its workers too)."""
    return subprocess.Popen(
        [str(BIN / "rpr-study"), *args, "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def finish(process: subprocess.Popen) -> None:
    out, err = process.communicate(timeout=WAIT)
    assert process.returncode == 0, err


@contextlib.contextmanager
def dask_cluster(directory: Path, workers: int) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """`dask scheduler` and ``workers`` `dask worker` (1 thread, no nanny) on ephemeral ports."""
    from distributed import Client

    scheduler_file = directory / "scheduler.json"
    common = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    processes = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0"]
            + ["--no-dashboard", "--scheduler-file", str(scheduler_file)],
            **common,
        )
    ]
    try:
        deadline = time.monotonic() + WAIT
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            assert time.monotonic() < deadline, "the scheduler wrote no scheduler file"
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole, but give its writer the moment to close it
        address = json.loads(scheduler_file.read_text())["address"]
        workers_started = [
            subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny"]
                + ["--no-dashboard", "--host", "127.0.0.1"],
                **common,
            )
            for _ in range(workers)
        ]
        processes += workers_started
        with Client(address, timeout=WAIT) as client:
            client.wait_for_workers(workers, timeout=WAIT)
        yield address, workers_started
    finally:
        # The workers first, each gone before the scheduler: a worker tells the scheduler it
        # leaves, and one whose scheduler has gone may not exit on SIGTERM.
        for process in reversed(processes):
            if process.poll() is None:
                process.terminate()
            try:
                process.wait(timeout=STOP_GRACE)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=WAIT)


def wait_for_lines(path: Path, process: subprocess.Popen) -> int:
    """Wait until ``path`` holds at least one complete line; how many it holds then."""
    deadline = time.monotonic() + WAIT
    while True:
        assert process.poll() is None, "the study ended before it could be interrupted"
        lines = path.read_bytes().count(b"\n") if path.exists() else 0
        if lines:
            return lines
        assert time.monotonic() < deadline, "no run finished"
        time.sleep(0.02)


def test_chunking_and_batch_size_do_not_change_a_run(study_file: Path, reference: str) -> None:
    study = load_study(study_file)
    pieces = [[0], [1, 2], [3, 4, 5, 6, 7], [8, 9, 10, 11]]
    lines = [line for piece in pieces for line in run_chunk(study, piece)]
    assert "".join(line + "\n" for line in lines) == reference
    assert len({json.loads(line)["draws"]["noise_seed"] for line in lines}) == study.runs


def test_a_diverging_run_is_recorded_and_spares_its_chunk(tmp_path: Path) -> None:
    grid = {"omega0": [30.0, 3000.0]}  # 3000 rad/s at 4 ms steps: the loop diverges
    study = load_study(write_study(tmp_path, {**STUDY, "grid": grid}))
    lines = run_chunk(study, range(study.runs))
    records = [json.loads(line) for line in lines]
    assert [r["failures"] for r in records[3:]] == [["diverged"]] * 3
    assert all(r["metrics"]["diverged"] for r in records[3:])
    assert lines[:3] == run_chunk(study, range(3))  # the others as in a chunk of their own
    assert all(r["metrics"]["diverged"] is None for r in records[:3])


def test_chunks_share_dt_and_cover_every_run_once(tmp_path: Path) -> None:
    grid = {"dt": [0.004, 0.002], "eps_deg": [0.5, 1.0]}
    study = load_study(write_study(tmp_path, {**STUDY, "chunk_runs": 4, "grid": grid}))
    points = study.points
    chunks = plan_chunks(study, range(study.runs), workers=2)
    assert sorted(i for c in chunks for i in c) == list(range(study.runs))
    assert all(2 <= len(c) <= 4 for c in chunks)
    assert all(len({points[i // study.samples]["dt"] for i in c}) == 1 for c in chunks)


@pytest.mark.timeout(180)
@pytest.mark.parametrize("workers", ["1", "2"])
def test_local_cluster_gives_the_reference_runs(
    study_file: Path, reference: str, tmp_path: Path, workers: str
) -> None:
    finish(rpr_study(str(study_file), "--out", str(tmp_path / "out"), "--workers", workers))
    assert (tmp_path / "out" / "runs.jsonl").read_text() == reference
    assert (tmp_path / "out" / "study.yaml").read_text() == study_file.read_text()


@pytest.mark.timeout(180)
def test_dask_scheduler_and_two_workers_give_the_reference_runs(
    study_file: Path, reference: str, tmp_path: Path
) -> None:
    with dask_cluster(tmp_path, 2) as (address, _):
        finish(rpr_study(str(study_file), "--out", str(tmp_path / "out"), "--scheduler", address))
    out = tmp_path / "out"
    assert (out / "runs.jsonl").read_text() == reference
    summary = json.loads((out / "summary.json").read_text())
    records = [json.loads(line) for line in reference.splitlines()]
    for p, point in enumerate(summary["points"]):
        members = [r for r in records if r["point"] == p]
        assert point["success_rate"] == sum(r["success"] for r in members) / len(members)
    assert {f.name for f in (out / "figures").iterdir()} == {
        "success-eps_deg-noise_scale.png",
        "peak_effort.png",
        "error_after_crossing.png",
    }


@pytest.mark.timeout(180)
def test_worker_killed_mid_chunk_has_its_chunk_rerun(
    study_file: Path, reference: str, tmp_path: Path
) -> None:
    from distributed import Client

    with dask_cluster(tmp_path, 2) as (address, workers), Client(address, timeout=WAIT) as client:
        pids = client.run(os.getpid)
        study = rpr_study(str(study_file), "--out", str(tmp_path / "out"), "--scheduler", address)
        deadline = time.monotonic() + WAIT
        victim = None
        while victim is None:
            assert time.monotonic() < deadline, "no worker ever ran a chunk"
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                victim = pids[busy[0]]
            time.sleep(0.01)
        os.kill(victim, signal.SIGKILL)
        finish(study)
        assert any(w.poll() is not None for w in workers)
    assert (tmp_path / "out" / "runs.jsonl").read_text() == reference


@pytest.mark.timeout(180)
def test_resume_after_the_client_is_killed(
    study_file: Path, reference: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    study = rpr_study(str(study_file), "--out", str(out), "--workers", "1")
    done = wait_for_lines(out / "runs.jsonl", study)
    os.killpg(study.pid, signal.SIGKILL)
    study.wait(timeout=WAIT)
    assert done < 12
    with open(out / "runs.jsonl", "a") as fh:
        fh.write('{"run": 11, "point": 3, "sam')  # a line torn by the kill
    assert main([str(study_file), "--out", str(out), "--quiet"]) == 2
    assert "give --resume to complete it" in capsys.readouterr().err
    finish(rpr_study(str(study_file), "--out", str(out), "--workers", "1", "--resume"))
    assert (out / "runs.jsonl").read_text() == reference


def test_worst_run_command_reproduces_the_run(
    study_file: Path, reference: str, tmp_path: Path
) -> None:
    study: Study = load_study(study_file)
    record = json.loads(reference.splitlines()[7])  # noise and model error
    spec = study.run(record["run"])
    assert study.uncertainty(spec) != Uncertainty()
    words = shlex.split(study.sim_command(spec))
    done = subprocess.run(
        [str(BIN / words[0]), *words[1:], "--json", str(tmp_path / "run.json"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=WAIT,
        cwd=study_file.parent,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "run.json").read_text())["scenarios"][0]
    # The same draws and the same code: equal to round-off (a batch of one against a chunk).
    assert [abs(v) for v in result["max_effort"]] == pytest.approx(
        record["metrics"]["peak_effort"], rel=1e-9
    )
    assert [abs(v) for v in result["ss_error_after"]] == pytest.approx(
        record["metrics"]["final_error"], rel=1e-9
    )


def _change(path: list, value: object) -> dict:
    """STUDY with the key at ``path`` set to ``value`` (deleted if value is ...)."""
    study = json.loads(json.dumps(STUDY))
    node = study
    for key in path[:-1]:
        node = node[key]
    if value is ...:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return study


MALFORMED = {
    "unknown top key": (_change(["repeat"], 3), "unknown key 'repeat'"),
    "missing grid": (_change(["grid"], ...), "missing key 'grid'"),
    "unknown base": (_change(["base"], "nope"), "base='nope': unknown scenario 'nope'"),
    "unknown axis": (_change(["grid", "gain"], [1.0]), "unknown key 'gain'"),
    "axis out of range": (_change(["grid", "eps_deg"], [0.0, 1.0]), "outside the accepted range"),
    "empty axis": (_change(["grid", "eps_deg"], []), "non-empty list"),
    "fractional delay": (_change(["grid", "delay_steps"], [0.5]), "whole numbers"),
    "band beyond 90 deg": (
        _change(["grid"], {"eps_deg": [80.0], "blend_width_deg": [20.0]}),
        "grid point {'eps_deg': 80.0, 'blend_width_deg': 20.0}",
    ),
    "dt out of range": (_change(["grid", "dt"], [0.2]), "dt=0.2 is outside the accepted range"),
    "samples zero": (_change(["monte_carlo", "samples"], 0), "samples=0"),
    "seed not a number": (_change(["monte_carlo", "seed"], "x"), "seed='x'"),
    "noise of 9 values": (_change(["monte_carlo", "noise", "std"], [1e-4] * 9), "list of 10"),
    "noise_scale without noise": (
        _change(["monte_carlo", "noise"], ...),
        "noise_scale needs monte_carlo.noise",
    ),
    "unknown distribution": (
        _change(["monte_carlo", "parameter_error", "distribution"], "cauchy"),
        "is not one of uniform, normal",
    ),
    "width too large": (_change(["monte_carlo", "parameter_error", "width"], 1.5), "[0, 1)"),
    "empty success": (_change(["success"], {}), "at least one of"),
    "effort limits of two": (_change(["success", "effort_limits"], [1.0, 2.0]), "list of 3"),
    "flag not a bool": (_change(["success", "no_saturation"], "yes"), "true or false"),
    "continuous with noise": (_change(["sampling"], "continuous"), "use zoh"),
    "a mechanism's base": (
        {**_change(["scenarios_file"], ...), "base": "fivebar-line"},  # the shipped file's
        "base='fivebar-line' runs the mechanism 'fivebar', and studies run only the "
        "hand-derived 2-RPR until issue 22",
    ),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_study_is_refused_in_one_sentence(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study, expected = MALFORMED[case]
    path = write_study(tmp_path, study)
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rpr-study: error: ") and err.count("\n") == 1, err
    assert expected in err, err
    assert not out.exists()


def test_not_yaml_and_bad_options_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("grid: [1, 2\n")
    assert main([str(path), "--quiet"]) == 2
    assert "is not valid YAML" in capsys.readouterr().err
    good = write_study(tmp_path, STUDY)
    assert main([str(good), "--workers", "0", "--quiet"]) == 2
    assert "--workers 0 must be >= 1" in capsys.readouterr().err
    assert main([str(good), "--out", str(tmp_path / "none" / "out"), "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--set", "eps_deg=0"], "--set 'eps_deg=0': eps_deg=0 is outside the accepted range"),
        (["--set", "gain=3"], "unknown key 'gain'"),
        (["--set", "omega0=20,30"], "give one value per key"),
        (["--sweep", "omega0=20,30", "--delay-steps", "2"], "do not apply to a sweep"),
        (["--delay-steps", "-1"], "delay_steps=-1 must be an integer >= 0"),
    ],
)
def test_rpr_sim_refuses_bad_settings_and_draws(
    args: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from rpr_analysis.sim import main as sim_main

    assert sim_main(["--scenario", "5", "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rpr-sim: error: ") and expected in err, err
