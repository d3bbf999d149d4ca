"""Tests of rpr_analysis.animate: frame timing, crossings, and the GIF it writes.

References: the frame count and spacing follow from the definition of the
playback clock (module docstring) by hand; the crossings of a synthetic run
whose P moves across the singularity locus at a known time; the GIF is read
back with Pillow.  The series are short (0.1 s) so the test stays fast, but
for the tools' 1 s runs (the reference bag, scenario 5 offline).
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path

import matplotlib.animation
import numpy as np
import pytest
from PIL import Image, ImageSequence

from rpr_analysis import report, sim
from rpr_analysis.animate import (
    AnimationError,
    animate,
    crossing_times,
    frame_times,
    progress_printer,
)
from rpr_analysis.cli import PROGRESS_PERIOD_TTY
from rpr_analysis.offline import TimeSeries
from rpr_plant.geometry import singularity_locus
from rpr_plant.model import ManipulatorParams, inverse_kinematics, singularity_distance

P = ManipulatorParams()
THETA3 = math.radians(320.0)
T_CROSS = 0.0425
"""When the synthetic run's P crosses the locus [s]: half-way between two 1 ms samples."""


def crossing_series(duration: float = 0.1, t_cross: float = T_CROSS) -> TimeSeries:
    """P moving at 1 m/s across the singularity locus at theta3 = 320 deg, on it at t_cross."""
    t = np.arange(int(round(duration / 0.001)) + 1) * 0.001
    point, direction = singularity_locus(P, THETA3)
    normal = np.array([-direction[1], direction[0]])
    p_on_locus = point + 0.9 * direction
    xy = p_on_locus + (t - t_cross)[:, None] * normal
    q, qd = inverse_kinematics(P, np.column_stack((xy, np.full(len(t), THETA3))))
    distance = singularity_distance(q)
    n = len(t)
    return TimeSeries(
        t=t,
        q=q,
        qd=qd,
        efforts=np.column_stack((np.sin(20 * t), np.cos(20 * t), t)),
        demanded=np.zeros((n, 3)),
        limited=np.zeros((n, 3), dtype=bool),
        error=np.full((n, 3), 0.01),
        mode=(distance < math.radians(0.5)).astype(np.int8),
        distance=distance,
    )


def test_frame_times_at_real_time() -> None:
    times = frame_times(0.0, 1.0, np.array([0.62]), fps=50.0, speed=1.0)
    np.testing.assert_allclose(times, np.arange(51) * 0.02, atol=1e-12)
    assert len(frame_times(0.25, 0.35, np.array([]), fps=50.0)) == 6


def test_frame_times_slow_around_each_crossing() -> None:
    fps, speed, window = 50.0, 0.25, 0.05
    times = frame_times(0.0, 1.0, np.array([0.3, 0.62]), fps, speed, window)
    # Playback: 0.8 s outside the two windows at real time, 0.2 s inside at a quarter speed.
    assert len(times) == math.floor((0.8 + 0.2 / speed) * fps + 1e-9) + 1
    steps = np.diff(times)
    inside = (np.abs(times[:-1] - 0.3) < window - 1e-9) & (np.abs(times[1:] - 0.3) < window)
    np.testing.assert_allclose(steps[inside], speed / fps, atol=1e-12)
    outside = (times[1:] < 0.25 - 1e-9) | (times[:-1] > 0.67 + 1e-9)
    np.testing.assert_allclose(steps[outside], 1.0 / fps, atol=1e-12)
    assert np.all(steps > 0.0)
    # Windows clipped at the ends of the run, and overlapping windows merged.
    assert (
        len(frame_times(0.0, 0.1, np.array([0.0]), fps, speed, window))
        == math.floor((0.05 / speed + 0.05) * fps + 1e-9) + 1
    )
    assert (
        len(frame_times(0.0, 0.1, np.array([0.04, 0.06]), fps, speed, window))
        == math.floor((0.1 / speed) * fps + 1e-9) + 1
    )


def test_crossing_times_of_a_run_across_the_locus() -> None:
    series = crossing_series(t_cross=0.0425)
    crossings = crossing_times(series)
    assert crossings.shape == (1,)
    # Linear interpolation of sin(theta3 - theta2) between samples 0.5 ms from the crossing:
    # theta2 moves by about 1e-3 rad per sample, so the chord errs by far less than 1e-6 s.
    assert crossings[0] == pytest.approx(0.0425, abs=1e-6)
    exactly = crossing_series(t_cross=0.05)
    exactly.q[50, 2] = exactly.q[50, 4]  # sin(theta3 - theta2) exactly 0 at t = 0.05 s
    assert crossing_times(exactly) == pytest.approx([0.05], abs=1e-6)
    still = crossing_series(t_cross=0.5)
    assert crossing_times(still).size == 0


def read_gif(path) -> tuple[list[Image.Image], dict]:
    with Image.open(path) as gif:
        return [frame.convert("RGB") for frame in ImageSequence.Iterator(gif)], gif.info


def test_animate_writes_a_gif_of_the_expected_frames(tmp_path) -> None:
    series = crossing_series()
    reported = []
    result = animate(
        series, tmp_path / "run.gif", P, title="synthetic", progress=lambda *a: reported.append(a)
    )
    frames, info = read_gif(tmp_path / "run.gif")
    assert result.frames == len(frames) == 6  # 0.1 s at 50 frames per second, both ends
    assert result.size == (tmp_path / "run.gif").stat().st_size
    assert info["duration"] == 20  # ms per frame: real time
    assert reported == [(k, 6) for k in range(1, 7)]
    assert frames[0].size == (800, 360)
    assert np.any(np.asarray(frames[0]) != np.asarray(frames[-1])), "the mechanism must move"

    slow = animate(series, tmp_path / "slow.gif", P, speed=0.25, slow_window=0.02)
    expected = math.floor((0.06 + 0.04 / 0.25) * 50 + 1e-9) + 1
    assert slow.frames == len(read_gif(tmp_path / "slow.gif")[0]) == expected


def test_animate_refuses_with_one_sentence(tmp_path, monkeypatch) -> None:
    series = crossing_series()
    with pytest.raises(AnimationError, match=r"must end in one of \.gif, \.mp4"):
        animate(series, tmp_path / "run.avi")
    with pytest.raises(AnimationError, match=r"speed=0\.0 must be in \(0, 1\]"):
        animate(series, tmp_path / "run.gif", speed=0.0)
    with pytest.raises(AnimationError, match=r"speed=1\.5 must be in \(0, 1\]"):
        animate(series, tmp_path / "run.gif", speed=1.5)
    monkeypatch.setattr(matplotlib.animation.writers, "is_available", lambda name: False)
    with pytest.raises(AnimationError, match="no ffmpeg executable is available"):
        animate(series, tmp_path / "run.mp4")
    assert list(tmp_path.iterdir()) == []


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_progress_printer_keeps_one_line_on_a_terminal() -> None:
    """Updates a tty period apart rewrite the line; the clock is the test's (0, 1, 2 periods)."""
    stream = Terminal()
    clock = iter([0.0, PROGRESS_PERIOD_TTY, 2.0 * PROGRESS_PERIOD_TTY])
    report = progress_printer("run.gif", stream, lambda: next(clock))
    for k in range(1, 4):
        report(k, 3)
    assert stream.getvalue() == "\rrun.gif: 1/3 frames\rrun.gif: 2/3 frames\rrun.gif: 3/3 frames\n"


REFERENCE = Path(__file__).resolve().parents[1] / "bags" / "reference" / "scenario-5"


def test_rpr_report_animates_a_bag_at_real_time(tmp_path, capsys) -> None:
    """1 s of the reference bag at 50 frames per second: 51 frames of 20 ms, a progress line."""
    gif = tmp_path / "run.gif"
    assert report.main([str(REFERENCE), "--animate", str(gif)]) == 0
    frames, info = read_gif(gif)
    assert len(frames) == 51 and info["duration"] == 20
    assert gif.stat().st_size < 5_000_000
    err = capsys.readouterr().err
    assert f"{gif}: 51/51 frames\n" in err and "\r" not in err  # stderr is not a terminal here
    assert f"wrote {gif}: 51 frames, " in err


def test_rpr_sim_animates_a_scenario_slowed_around_its_crossing(tmp_path, capsys) -> None:
    """Scenario 5 crosses once, at 0.62 s: 0.9 s at real time and 0.1 s at half speed."""
    gif = tmp_path / "sim.gif"
    assert sim.main(["--scenario", "5", "--quiet", "--animate", str(gif), "--speed", "0.5"]) == 0
    expected = math.floor((0.9 + 0.1 / 0.5) * 50 + 1e-9) + 1
    assert len(read_gif(gif)[0]) == expected
    assert f"wrote {gif}: {expected} frames" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--animate", "{tmp}/run.avi"], r"animation file \S+run\.avi must end in one of"),
        (["--animate", "{tmp}/run.gif", "--speed", "0"], r"speed=0\.0 must be in \(0, 1\]"),
        (["--animate", "{tmp}/no/run.gif"], r"--animate \S+: directory \S+ does not exist"),
        (["--animate", "{tmp}/run.mp4"], "no ffmpeg executable is available"),
    ],
)
def test_animation_requests_are_refused_before_any_work(
    tmp_path, capsys, monkeypatch, argv, message
) -> None:
    monkeypatch.setattr(matplotlib.animation.writers, "is_available", lambda name: False)
    argv = [a.format(tmp=tmp_path) for a in argv]
    for main, first in ((report.main, [str(REFERENCE)]), (sim.main, ["--scenario", "5"])):
        assert main(first + argv) == 2
        err = capsys.readouterr().err
        assert re.search(message, err) and len(err.splitlines()) == 1, err
    assert report.main([str(REFERENCE), str(REFERENCE), "--animate", f"{tmp_path}/a.gif"]) == 2
    assert "--animate draws one bag, not 2" in capsys.readouterr().err
    assert sim.main(["--scenario", "all", "--animate", f"{tmp_path}/a.gif"]) == 2
    assert "--animate needs a single --scenario" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
