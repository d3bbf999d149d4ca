"""rpr-study, issue 20: inputs, runs.jsonl lines, locks, workers, addresses, Ctrl-C, full disks.

Resumes that mix inputs, bad runs.jsonl lines, a locked DIR, more workers than cores,
scheduler addresses, Ctrl-C, a full disk and the dashboard port.

Most tests run ``main`` in this process against one in-process Dask cluster of the module
(``--scheduler``), on a study of 8 runs of 75 steps (under a second each); the three that are
about the local cluster rpr-study starts itself (workers, dashboard port, Ctrl-C) run
``rpr-study`` as a process.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml
from support import foreground_sigint, tmpfs

from rpr_analysis.scenarios import config_dir, read_yaml
from rpr_analysis.study import load_study, main, run_chunk

BIN = Path(sys.executable).parent
WAIT = 60.0
"""Seconds any wait may take on a loaded machine (it normally takes one or two)."""

SCENARIOS = read_yaml(Path(__file__).resolve().parents[1] / "bench" / "short_line_scenarios.yaml")
"""A 0.3 s line through one crossing (at t = 0.12 s), 75 steps of 4 ms."""

STUDY = {
    "base": "short",
    "scenarios_file": "short.yaml",
    "manipulator_file": "arm.yaml",
    "chunk_runs": 2,
    "grid": {"eps_deg": [0.5, 1.0]},
    "monte_carlo": {
        "samples": 4,
        "seed": 5,
        "parameter_error": {"distribution": "uniform", "width": 0.05},
    },
    "success": {"effort_limits": "controller", "cross_every_singularity": True},
}
"""8 runs, in chunks of two."""


def write_study(directory: Path, samples: int = 4) -> Path:
    """The study file, its scenario file and its manipulator file in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "short.yaml").write_text(yaml.safe_dump(SCENARIOS))
    shutil.copyfile(config_dir() / "manipulator.yaml", directory / "arm.yaml")
    study = {**STUDY, "monte_carlo": {**STUDY["monte_carlo"], "samples": samples}}
    path = directory / "tiny.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def reference(study_file: Path) -> str:
    """runs.jsonl of the study run here as one chunk (a run's line depends on nothing else)."""
    study = load_study(study_file)
    return "".join(line + "\n" for line in run_chunk(study, range(study.runs)))


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """The address of a Dask cluster of one worker thread in this process."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as cluster:
        yield cluster.scheduler_address


def study_main(study_file: Path, out: Path, scheduler: str, *args: str) -> int:
    return main([str(study_file), "--out", str(out), "--scheduler", scheduler, "--quiet", *args])


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory, scheduler: str) -> Path:
    """A directory holding ``in/`` (the study's files) and ``out/`` (the complete study)."""
    directory = tmp_path_factory.mktemp("template")
    assert study_main(write_study(directory / "in"), directory / "out", scheduler) == 0
    return directory


@pytest.fixture
def finished(template: Path, tmp_path: Path) -> tuple[Path, Path]:
    """(study file, DIR) of a complete study: a copy of the template's, in ``tmp_path``.

    DIR/inputs.json names the template's files: the copy is a study moved elsewhere.
    """
    shutil.copytree(template, tmp_path, dirs_exist_ok=True)
    return tmp_path / "in" / "tiny.yaml", tmp_path / "out"


def one_error(capsys: pytest.CaptureFixture[str]) -> str:
    """The one stderr line of an ``rpr-study: error:`` (nothing else on stderr)."""
    err = capsys.readouterr().err
    assert err.startswith("rpr-study: error: ") and err.count("\n") == 1, err
    return err


def rpr_study(
    *args: str, preexec_fn: Callable[[], object] | None = None, **kwargs: object
) -> subprocess.Popen:
    """rpr-study in its own session (so that a signal to its group reaches its workers too).

    With SIGINT at its default, as in a terminal, even if this test inherited it ignored;
    ``preexec_fn`` runs in the child after that.
    """

    def preexec() -> None:
        foreground_sigint()
        if preexec_fn is not None:
            preexec_fn()

    return subprocess.Popen(
        [str(BIN / "rpr-study"), *args, "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=preexec,
        **kwargs,
    )


def group_gone(pgid: int) -> bool:
    """Whether no process of the group ``pgid`` is left, after up to WAIT seconds."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


# --- item 2: --resume checks every input ---------------------------------------------------------

CHANGES = {
    "scenario file": ("short.yaml", "mass_scale: 0.95", "mass_scale: 0.5"),
    "manipulator file": ("arm.yaml", "m5: 1.0\n", "m5: 1.1\n"),
    "study file": ("tiny.yaml", "seed: 5", "seed: 6"),
}


@pytest.mark.parametrize("what", sorted(CHANGES))
def test_resume_refuses_when_an_input_is_not_the_one_the_study_began_with(
    what: str,
    finished: tuple[Path, Path],
    template: Path,
    scheduler: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    study_file, out = finished
    name, old, new = CHANGES[what]
    changed = study_file.parent / name
    assert old in changed.read_text()
    changed.write_text(changed.read_text().replace(old, new))
    before = (out / "runs.jsonl").read_bytes()
    assert study_main(study_file, out, scheduler, "--resume") == 2
    err = one_error(capsys)
    began = template / "in" / name
    assert f"the {what} {changed} is not the one the study in {out} began with ({began})" in err
    assert "give --restart to start the study over" in err, err
    assert (out / "runs.jsonl").read_bytes() == before


def test_a_study_without_the_sha256_of_its_inputs_is_not_resumed(
    finished: tuple[Path, Path], scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A DIR of an older rpr-study (no inputs.json): its inputs cannot be compared."""
    study_file, out = finished
    (out / "inputs.json").unlink()
    assert study_main(study_file, out, scheduler, "--resume") == 2
    err = one_error(capsys)
    assert f"--resume: {out / 'inputs.json'} is missing or unreadable" in err, err
    assert "give --restart to start it over" in err, err


def test_restart_keeps_the_previous_study_and_records_the_new_inputs(
    finished: tuple[Path, Path], scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    study_file, out = finished
    scenarios = study_file.parent / "short.yaml"
    scenarios.write_text(scenarios.read_text().replace("mass_scale: 0.95", "mass_scale: 0.5"))
    before = {name: (out / name).read_bytes() for name in ("runs.jsonl", "inputs.json")}
    assert study_main(study_file, out, scheduler, "--restart") == 0
    for name, text in before.items():
        assert (out / "previous" / name).read_bytes() == text
    assert (out / "runs.jsonl").read_text() == reference(study_file)
    scenarios.write_text(scenarios.read_text().replace("mass_scale: 0.5", "mass_scale: 0.6"))
    assert study_main(study_file, out, scheduler, "--resume") == 2
    assert f"the scenario file {scenarios} changed since the study in {out} began" in one_error(
        capsys
    )


# --- item 12: runs.jsonl checked before anything is rewritten ------------------------------------


def _edit(record: dict, **changes: object) -> str:
    return json.dumps({**record, **changes}, separators=(",", ":"))


MALFORMED = {
    "no keys but run": lambda r: '{"run": 0}',
    "success a string": lambda r: _edit(r, success="yes"),
    "not JSON": lambda r: '{"run": 0, "point"',
    "run out of range": lambda r: _edit(r, run=99),
    "another study's point": lambda r: _edit(r, point=1),
    "metrics of two values": lambda r: _edit(r, metrics={**r["metrics"], "peak_effort": [1, 2]}),
    "unknown failure": lambda r: _edit(r, success=False, failures=["bad luck"]),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_line_is_refused_naming_it_and_the_file_is_left_alone(
    case: str, finished: tuple[Path, Path], scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    study_file, out = finished
    runs = out / "runs.jsonl"
    lines = runs.read_text().splitlines()
    assert len(lines) == 8
    lines[2] = MALFORMED[case](json.loads(lines[2]))  # run 2, line 3
    runs.write_text("\n".join(lines) + "\n")
    before = runs.read_bytes()
    capsys.readouterr()
    assert study_main(study_file, out, scheduler, "--resume") == 2
    err = one_error(capsys)
    assert f"{runs}: line 3: " in err and "the file is left as it is" in err, err
    assert "give --restart to start the study over" in err, err
    assert runs.read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == [
        "figures",
        "inputs.json",
        "runs.jsonl",
        "study.yaml",
        "summary.json",
    ]


def test_a_line_twice_counts_once_and_a_differing_duplicate_is_refused(
    finished: tuple[Path, Path], scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    study_file, out = finished
    runs = out / "runs.jsonl"
    complete = runs.read_text()
    first = complete.splitlines()[0]
    runs.write_text(complete + first + "\n")
    assert study_main(study_file, out, scheduler, "--resume") == 0
    assert runs.read_text() == complete
    record = json.loads(first)
    other = _edit(
        record, draws={**record["draws"], "noise_seed": record["draws"]["noise_seed"] + 1}
    )
    runs.write_text(complete + other + "\n")
    capsys.readouterr()
    assert study_main(study_file, out, scheduler, "--resume") == 2
    assert "line 9: run 0 is also on line 1" in one_error(capsys)


# --- item 18: one rpr-study per DIR --------------------------------------------------------------


@pytest.mark.timeout(120)
def test_a_second_study_on_the_same_out_is_refused_while_the_first_holds_it(
    tmp_path: Path, scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """The first study waits on a cluster without workers, so it holds DIR as long as needed."""
    from distributed import LocalCluster

    study_file = write_study(tmp_path / "in")
    out = tmp_path / "out"
    with LocalCluster(
        n_workers=0,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as idle:
        first = rpr_study(str(study_file), "--out", str(out), "--scheduler", idle.scheduler_address)
        try:
            deadline = time.monotonic() + WAIT
            while not (out / "study.yaml").exists():  # written once it holds the lock
                assert first.poll() is None, first.communicate()[1]
                assert time.monotonic() < deadline, "the first study never began"
                time.sleep(0.05)
            for args in (["--resume"], [], ["--restart"]):
                assert study_main(study_file, out, scheduler, *args) == 2
                err = one_error(capsys)
                assert f"--out {out} is in use by another rpr-study" in err, err
        finally:
            os.killpg(first.pid, signal.SIGKILL)
            first.communicate(timeout=WAIT)
    descriptor = os.open(out, os.O_RDONLY)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the lock died with its holder
    finally:
        os.close(descriptor)


# --- items 7 and 20 (dashboard): the local cluster -----------------------------------------------


@pytest.fixture(scope="module")
def one_core_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, Path]:
    """(exit code, stderr, DIR) of ``rpr-study --workers 2`` on one core, port 8787 taken."""
    directory = tmp_path_factory.mktemp("cores")
    study_file = write_study(directory)
    blocker = socket.socket()
    try:
        blocker.bind(("", 8787))  # what another study's scheduler would hold
        blocker.listen()
    except OSError as exc:
        assert exc.errno == errno.EADDRINUSE  # already taken: as good
    try:
        cpu = min(os.sched_getaffinity(0))
        process = rpr_study(
            str(study_file),
            "--out",
            str(directory / "out"),
            "--workers",
            "2",
            preexec_fn=lambda: os.sched_setaffinity(0, {cpu}),
        )
        _, err = process.communicate(timeout=WAIT)
    finally:
        blocker.close()
    return process.returncode, err, directory / "out"


@pytest.mark.timeout(120)
def test_more_workers_than_cores_are_cut_to_the_cores_in_one_line(
    one_core_run: tuple[int, str, Path],
) -> None:
    code, err, out = one_core_run
    assert code == 0, err
    assert (
        "rpr-study: warning: --workers 2 is more than the 1 core this process may use; "
        "starting 1 worker\n"
    ) in err, err
    assert len((out / "runs.jsonl").read_text().splitlines()) == 8


@pytest.mark.timeout(120)
def test_the_local_cluster_takes_no_fixed_dashboard_port(
    one_core_run: tuple[int, str, Path],
) -> None:
    code, err, _ = one_core_run
    assert code == 0, err
    assert err.count("\n") == 1 and "8787" not in err and "Traceback" not in err, err


# --- item 11: scheduler addresses ----------------------------------------------------------------


@pytest.mark.parametrize(
    "address", ["127.0.0.1", "bogus://x", "tcp://127.0.0.1", "tcp://:8786", "h:0", "h:70000"]
)
def test_a_scheduler_address_without_host_and_port_is_one_sentence(
    address: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study_file = write_study(tmp_path)
    out = tmp_path / "out"
    assert study_main(study_file, out, address) == 2
    err = one_error(capsys)
    assert f"--scheduler {address}: give tcp://HOST:PORT or HOST:PORT with a PORT in 1-65535" in err
    assert not out.exists()


# --- item 19: Ctrl-C -----------------------------------------------------------------------------


@pytest.mark.timeout(180)
def test_ctrl_c_stops_the_study_in_one_line_and_resume_completes_it(
    tmp_path: Path, scheduler: str
) -> None:
    """SIGINT to the process group, as a terminal's Ctrl-C: the workers get it too.

    It is sent once the cluster is up (DIR/study.yaml written), while the 16 runs (8 chunks)
    run: a second or more of work on one worker, against the test's 20 ms of polling (and
    were the test slower, the figures after the runs take longer still).
    """
    study_file = write_study(tmp_path / "in", samples=8)
    out = tmp_path / "out"
    process = rpr_study(str(study_file), "--out", str(out), "--workers", "1")
    deadline = time.monotonic() + WAIT
    while not (out / "study.yaml").exists():
        assert process.poll() is None, process.communicate()[1]
        assert time.monotonic() < deadline, "the study never began"
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=WAIT)
    assert process.returncode == 130, err
    assert err == "rpr-study: error: interrupted\n"
    assert group_gone(process.pid), "a worker outlived the interrupted study"
    runs = out / "runs.jsonl"
    kept = runs.read_text().split("\n")[:-1] if runs.exists() else []  # its complete lines
    assert study_main(study_file, out, scheduler, "--resume") == 0
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert [json.loads(line)["run"] for line in lines] == list(range(16))
    assert set(kept) <= set(lines)


# --- item 13: a full disk ------------------------------------------------------------------------


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 1 MB tmpfs (root only): room for a study of 8 runs and its figures."""
    with tmpfs(tmp_path / "small", "1m") as mount:
        yield mount


def fill(disk: Path, room: int = 0) -> Path:
    """Fill ``disk`` but for ``room`` bytes; the file that fills it."""
    filler = disk / "filler"
    with open(filler, "wb", buffering=0) as fh, pytest.raises(OSError) as full:
        while True:
            fh.write(b"\0" * 4096)
    assert full.value.errno == errno.ENOSPC
    os.truncate(filler, max(0, filler.stat().st_size - room))
    return filler


def test_a_full_disk_before_the_runs_is_one_sentence_naming_the_file(
    small_disk: Path, tmp_path: Path, scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    study_file = write_study(tmp_path / "in")
    fill(small_disk)
    out = small_disk / "out"
    assert study_main(study_file, out, scheduler) == 2
    err = one_error(capsys)
    assert f"cannot write {out / 'inputs.json'} (No space left on device); nothing was run" in err
    assert not out.exists()  # made for the lock, and removed: nothing was written


def test_a_disk_that_fills_during_the_runs_keeps_them_and_resume_completes_them(
    small_disk: Path, tmp_path: Path, scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Three free pages: inputs.json and study.yaml take one each, 8 lines of runs take three."""
    study_file = write_study(tmp_path / "in")
    filler = fill(small_disk, room=3 * 4096)
    out = small_disk / "out"
    assert study_main(study_file, out, scheduler) == 1
    err = one_error(capsys)
    assert f"cannot write {out / 'runs.jsonl'} (No space left on device); the runs" in err, err
    filler.unlink()
    assert study_main(study_file, out, scheduler, "--resume") == 0
    assert (out / "runs.jsonl").read_text() == reference(study_file)


def test_a_broken_scenario_beside_the_base_is_a_warning_not_a_refusal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Item 20: one broken scenario of the study's scenarios file blocked the study."""
    study_file = write_study(tmp_path)
    scenarios = yaml.safe_load((tmp_path / "short.yaml").read_text())
    scenarios["scenarios"]["broken"] = {"controller": {"omgea0": 30.0}}
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(scenarios))
    study = load_study(study_file)
    assert study.runs == 8
    warning = capsys.readouterr().err
    assert warning.count("\n") == 1 and "rpr-study: warning:" in warning and "omgea0" in warning
