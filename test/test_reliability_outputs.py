"""Reliability, third pass (issue 20): the command-line tools' outputs.

Items 8 (animation frames and progress), 13 (a full disk outside
``rpr-run``) and, of item 20, broken pipes and ``rpr-plan``'s missing
directories.  The project's modules are imported whole and their new names
looked up inside the tests, so that every test also runs (and fails)
against the code from before the fixes.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from matplotlib.figure import Figure
from support import tmpfs

from rpr_analysis import animate, cli, plan, report, sim
from rpr_analysis.scenarios import config_dir, read_yaml

BIN = Path(sys.executable).parent
REFERENCE = Path(__file__).resolve().parents[1] / "bags" / "reference" / "scenario-5"
"""The shipped bag of scenario 5: 1 s, one crossing at 0.62 s."""
FULL = os.strerror(errno.ENOSPC)


@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    """``--scenarios-file F --scenario short``: 0.2 s on the first 0.3 m of the thesis' line, cubic.

    The run never nears the singularity; it is short to keep the tests fast.
    """
    data = read_yaml(config_dir() / "scenarios.yaml")
    defaults = dict(data["defaults"], duration=0.2, t_d=0.1, trajectory="cubic")
    defaults["path"] = dict(defaults["path"], length=0.3)
    path = tmp_path_factory.mktemp("short") / "short.yaml"
    path.write_text(yaml.safe_dump({"defaults": defaults, "scenarios": {"short": {}}}))
    return ["--scenarios-file", str(path), "--scenario", "short"]


def error_line(err: str, prog: str) -> str:
    """The single stderr line of a refused command (and that there is only one, no traceback)."""
    err = err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"{prog}: error: "), err
    return err


def files_below(directory: Path) -> list[str]:
    """Every file below ``directory`` (hidden ones too), relative, sorted."""
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*") if p.is_file())


# --- item 13: a full disk ------------------------------------------------------------------------


def test_atomic_write_renames_a_whole_file_and_keeps_the_old_one_when_the_disk_is_full(
    tmp_path: Path,
) -> None:
    """The old file survives a failed write, no partial file is left, the error names the file.

    A symbolic link stays one (its target is written), a device is written in place.
    """
    out = tmp_path / "out.json"
    with cli.atomic_write(out) as partial:
        assert partial.parent == tmp_path and partial.suffix == ".json"
        partial.write_text("old")
    assert files_below(tmp_path) == ["out.json"] and out.read_text() == "old"
    with pytest.raises(OSError) as caught, cli.atomic_write(out) as partial:
        partial.write_text("new, half writ")
        raise OSError(errno.ENOSPC, FULL)  # what write(2) says on a full disk: no file name
    assert (caught.value.errno, caught.value.filename) == (errno.ENOSPC, str(out))
    assert files_below(tmp_path) == ["out.json"] and out.read_text() == "old"
    link = tmp_path / "link.json"
    link.symlink_to(out)
    with cli.atomic_write(link) as partial:
        partial.write_text("through the link")
    assert link.is_symlink() and out.read_text() == "through the link"
    with cli.atomic_write(Path(os.devnull)) as partial:  # no regular file: written in place
        assert partial == Path(os.devnull)


@pytest.fixture
def full_writes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every text file and figure is written halfway, then the disk is full (as write(2) says)."""

    def write_text(self: Path, data: str, *args: object, **kwargs: object) -> int:
        with open(self, "w") as stream:
            stream.write(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, FULL)

    def savefig(self: Figure, fname: object, *args: object, **kwargs: object) -> None:
        Path(str(fname)).write_bytes(b"\x89PNG\r\n\x1a\n")
        raise OSError(errno.ENOSPC, FULL)

    monkeypatch.setattr(Path, "write_text", write_text)
    monkeypatch.setattr(Figure, "savefig", savefig)


@pytest.mark.usefixtures("full_writes")
def test_a_full_disk_names_the_file_and_leaves_no_partial_output(
    tmp_path: Path, capsys, short: list[str]
) -> None:
    """rpr-sim --json, rpr-plan --json, rpr-report --plots: one line naming the file, no file left.

    Before the fix: ``cannot write None: No space left on device`` and a half-written file.
    """
    out, plots = tmp_path / "out.json", tmp_path / "plots"
    for prog, main, argv, named in [
        ("rpr-sim", sim.main, [*short, "--quiet", "--json", str(out)], out),
        ("rpr-plan", plan.main, [*short, "--json", str(out)], out),
        (
            "rpr-report",
            report.main,
            [str(REFERENCE), "--plots", str(plots)],
            plots / "scenario-5.png",
        ),
    ]:
        assert main(argv) == 2, prog
        err = capsys.readouterr().err
        assert error_line(err, prog) == f"{prog}: error: cannot write {named}: {FULL}"
        assert files_below(tmp_path) == [], prog


@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 kB tmpfs (root only), filled by the file ``filler``."""
    with tmpfs(tmp_path / "small", "64k") as mount:
        with pytest.raises(OSError) as caught, open(mount / "filler", "wb") as filler:
            filler.write(bytes(1 << 20))
        assert caught.value.errno == errno.ENOSPC
        yield mount


def test_a_really_full_disk_names_the_file_and_leaves_no_partial_output(
    full_disk: Path, capsys, short: list[str]
) -> None:
    """The same tools (and --timeseries) on a full tmpfs: one line each, nothing but the filler."""
    out, plots = full_disk / "out.json", full_disk / "plots"
    csv = full_disk / "run.csv"
    for prog, main, argv, named in [
        ("rpr-sim", sim.main, [*short, "--quiet", "--json", str(out)], out),
        ("rpr-sim", sim.main, [*short, "--quiet", "--timeseries", str(csv)], csv),
        ("rpr-plan", plan.main, [*short, "--json", str(out)], out),
        (
            "rpr-report",
            report.main,
            [str(REFERENCE), "--plots", str(plots)],
            plots / "scenario-5.png",
        ),
    ]:
        assert main(argv) == 2, prog
        err = capsys.readouterr().err
        assert error_line(err, prog) == f"{prog}: error: cannot write {named}: {FULL}"
        assert files_below(full_disk) == ["filler"], prog


# --- item 8: animation frames and progress -------------------------------------------------------


def test_animation_speeds_that_give_too_many_frames_are_refused_before_the_run(
    tmp_path: Path, capsys
) -> None:
    """The frame count and a speed that fits, exit 2, nothing run (no other line) or written.

    Scenario 5 (and its bag): 1 s with one crossing, 0.9 s at real time and the
    0.1 s around the crossing at ``speed``, 50 frames per second:
    floor((0.9 + 0.1 / speed) 50) + 1 frames.  Before the fix, 1e-300 was a
    ValueError traceback and 1e-6 five million frames.
    """
    gif = tmp_path / "run.gif"
    speeds = [("1e-300", "about 5.0e+300"), ("1e-06", "5000046"), ("0.0001", "50046")]
    cases = [("rpr-sim", sim.main, ["--scenario", "5", "--animate", str(gif)], speeds)]
    cases.append(("rpr-report", report.main, [str(REFERENCE), "--animate", str(gif)], speeds[1:2]))
    for prog, main, argv, speeds in cases:
        for speed, frames in speeds:
            assert main([*argv, "--speed", speed]) == 2, (prog, speed)
            err = error_line(capsys.readouterr().err, prog)
            assert err.startswith(
                f"{prog}: error: speed={float(speed)!r} gives {frames} frames, more than "
                f"{animate.MAX_FRAMES}: a speed of "
            ), err
            fits = float(re.search(r"a speed of (\S+) or more fits$", err).group(1))
            assert fits == 0.0017  # 0.1 / ((MAX_FRAMES - 1) / 50 - 0.9) = 0.00169, rounded up
            assert files_below(tmp_path) == []
    assert len(animate.frame_times(0.0, 1.0, [0.62], speed=0.0017)) <= animate.MAX_FRAMES
    assert len(animate.frame_times(0.0, 1.0, [0.62], speed=0.0016)) > animate.MAX_FRAMES


def test_a_run_too_long_for_any_speed_says_so() -> None:
    """70 s at 50 frames per second is 3501 frames even in real time: no speed fits."""
    with pytest.raises(animate.AnimationError) as caught:
        animate.check_frames(0.0, 70.0, [10.0], speed=0.5)
    assert str(caught.value) == (
        f"a run of 70 s gives 3506 frames at speed=0.5, more than {animate.MAX_FRAMES}: "
        "even real time (speed 1) gives 3501"
    )


def test_animation_progress_into_a_log_is_plain_lines_a_period_apart() -> None:
    """Not a terminal: no carriage return, one line per PROGRESS_PERIOD_LOG, the last always.

    The clock is the test's: 100 frames a tenth of a period apart give the
    frames 1, 11, ..., 91 and 100.
    """
    stream = io.StringIO()
    times = iter(0.1 * cli.PROGRESS_PERIOD_LOG * k for k in range(100))
    progress = animate.progress_printer("run.gif", stream, lambda: next(times))
    for done in range(1, 101):
        progress(done, 100)
    assert "\r" not in stream.getvalue()
    assert stream.getvalue().splitlines() == [
        f"run.gif: {done}/100 frames" for done in [*range(1, 100, 10), 100]
    ]


# --- item 20: broken pipes, rpr-plan's missing directories ---------------------------------------


def test_a_reader_that_goes_away_ends_the_tools_quietly(
    monkeypatch, capsys, short: list[str]
) -> None:
    """Standard output a pipe with no reader: exit code 1, no BrokenPipeError, a quiet stderr.

    As Python's documentation of SIGPIPE recommends, the rest of the output goes
    to the null device (the pipe's descriptor is redirected there).
    """
    for main, argv in [
        (sim.main, short),
        (plan.main, short),
        (report.main, [str(REFERENCE)]),
    ]:
        read, write = os.pipe()
        os.close(read)
        stdout = open(write, "w")
        monkeypatch.setattr(sys, "stdout", stdout)
        try:
            assert main(argv) == 1, main.__module__
            assert os.path.samefile(f"/proc/self/fd/{write}", os.devnull)
        finally:
            stdout.close()
        assert "Error" not in capsys.readouterr().err, main.__module__


def test_rpr_plan_refuses_missing_directories_as_the_other_tools_do(tmp_path: Path, capsys) -> None:
    """--json nodir/x.json and --plots a/b/c: one line, exit 2, nothing created (as rpr-sim)."""
    for option, path, parent in [
        ("--json", tmp_path / "nodir" / "x.json", tmp_path / "nodir"),
        ("--plots", tmp_path / "a" / "b" / "c", tmp_path / "a" / "b"),
    ]:
        assert plan.main(["--scenario", "5", option, str(path)]) == plan.EXIT_BAD_INPUT
        assert error_line(capsys.readouterr().err, "rpr-plan") == (
            f"rpr-plan: error: {option} {path}: directory {parent} does not exist "
            "(it is not created)"
        )
        assert list(tmp_path.iterdir()) == []
    out = tmp_path / "x.json"
    assert plan.main(["--scenario", "5", "--json", str(out)]) == plan.EXIT_CONSISTENT
    assert json.loads(out.read_text())["scenarios"][0]["id"] == "5"
    assert files_below(tmp_path) == ["x.json"]
