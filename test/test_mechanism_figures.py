"""``rpr-sim --animate`` and ``--plots`` of a mechanism's scenario (issue 22, item 3).

The shipped five-bar and 3-RPR scenarios run once each (module fixture) with ``--animate``
at speed 0.1, ``--plots`` and ``--timeseries``.  References, each independent of the code
drawing them:

* the frame count from the playback clock's definition by hand (rpr_analysis.animate's
  docstring): at 50 frames/s, (T - 2 w) 50 + 2 w 50 / 0.1 + 1 frames for a run of T s with
  one crossing more than w = 50 ms from its ends;
* the links' colour: the distance colour is red (RdYlGn at 0, (165, 0, 38)) within eps,
  i.e. where the law is the modified one (the CSV's mode; no blend, no noise); a frame at
  such a sample holds links' worth of red pixels more (200: lines 4 px wide over 50 px of
  link, a fraction of the coloured links' length at this size; tolerance 40 per channel for
  the GIF's palette) than the first frame, whose
  sample is far from the singularity, and the first and the crossing frame differ in the
  mechanism's panel (the links moved);
* the run figure and the time laws are PNGs named as the 2-RPR's (``scenario-<id>.png``,
  ``time-laws.png``), not blank (over 5000 dark pixels: curves, axes, text).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from rpr_analysis import sim
from rpr_analysis.animate import SLOW_WINDOW, frame_times

SCENARIOS = {"fivebar-line": 0.4, "3rpr-line": 0.6}
"""The shipped scenarios drawn, with their durations [s] (config/scenarios.yaml)."""

RED = np.array([165, 0, 38])
"""RdYlGn at 0: the colour of the links within eps."""


@pytest.fixture(scope="module")
def drawn(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each scenario's output directory: run.gif, run.csv, plots/."""
    directories = {}
    for sid in SCENARIOS:
        directory = tmp_path_factory.mktemp(sid)
        argv = ["--scenario", sid, "--animate", str(directory / "run.gif"), "--speed", "0.1"]
        argv += ["--plots", str(directory / "plots"), "--timeseries", str(directory / "run.csv")]
        assert sim.main([*argv, "--quiet"]) == 0
        directories[sid] = directory
    return directories


def frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as gif:
        return [np.asarray(f.convert("RGB"), dtype=int) for f in ImageSequence.Iterator(gif)]


def read_run(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    return values[:, header.index("t")], values[:, header.index("mode")].astype(int)


def red_pixels(frame: np.ndarray) -> int:
    """Pixels within 40 per channel of :data:`RED` in the mechanism's (left) panel."""
    left = frame[:, : frame.shape[1] // 2]
    return int(np.count_nonzero(np.all(np.abs(left - RED) <= 40, axis=-1)))


@pytest.mark.parametrize("sid", SCENARIOS)
def test_a_mechanism_animates_with_the_frames_of_the_playback_clock(
    drawn: dict[str, Path], sid: str
) -> None:
    duration = SCENARIOS[sid]
    gif = frames(drawn[sid] / "run.gif")
    expected = round((duration - 2 * SLOW_WINDOW) * 50 + 2 * SLOW_WINDOW * 50 / 0.1) + 1
    assert len(gif) == expected
    t, mode = read_run(drawn[sid] / "run.csv")
    modified = t[mode == 1]
    assert modified.size > 0
    crossing = float(np.median(modified))
    times = frame_times(t[0], t[-1], np.array([crossing]), 50.0, 0.1)
    assert len(times) == expected
    nearest = np.abs(t[None, :] - times[:, None]).argmin(axis=1)
    inside = [n for n, k in enumerate(nearest) if mode[k] == 1]
    assert inside and mode[nearest[0]] == 0
    first, singular = gif[0], gif[inside[len(inside) // 2]]
    assert red_pixels(singular) - red_pixels(first) >= 200
    half = first.shape[1] // 2
    assert np.count_nonzero(np.any(first[:, :half] != singular[:, :half], axis=-1)) >= 30


@pytest.mark.parametrize("sid", SCENARIOS)
def test_a_mechanism_plots_its_run_figure_named_as_the_2rpr(
    drawn: dict[str, Path], sid: str
) -> None:
    written = sorted((drawn[sid] / "plots").iterdir())
    assert [f.name for f in written] == [f"scenario-{sid}.png", "time-laws.png"]
    for figure in written:
        with Image.open(figure) as image:
            assert image.format == "PNG"
            pixels = np.asarray(image.convert("L"))
        assert pixels.shape[0] > 400 and pixels.shape[1] > 700
        assert np.count_nonzero(pixels < 128) > 5000
