"""The measurements of docs/blending.md: the hard switch against the blended law.

Runs Table 1's scenarios 1-11 (zoh) twice in one batch -- as the thesis
(blend_width 0) and with the band of ``--width`` degrees -- and writes

* ``--markdown``: Tables 2-8 side by side and the effort steps;
* ``--figures``: the efforts within +-50 ms of the crossing, both laws, of
  the scenarios of ``--zoom``;

* ``--figures``: also the sweep blend_width_deg x eps_deg around scenarios 5
  and 8 (``rpr-sim --sweep`` runs the same grid), ``blending-sweep.png``;

and prints, per scenario, the goals of issue 15: the largest effort step
near the crossing over the ordinary one, the change of Tables 2-5 (relative,
or within 0.01 mm / 0.001 deg) and of Table 6, then the sweep's figures.

    .venv/bin/python docs/blending_study.py --markdown /tmp/tables.md --figures docs/figures
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt  # the backend is rpr_analysis.plots' (files only)
import numpy as np

from rpr_analysis.metrics import compute_metrics
from rpr_analysis.offline import simulate_batch
from rpr_analysis.plots import crossing_figure
from rpr_analysis.scenarios import Scenario, load_manipulator, load_scenarios
from rpr_analysis.sweep import parse_grid, run_sweep
from rpr_analysis.tables import markdown_side_by_side

SCENARIOS = [str(i) for i in range(1, 12)]
ERROR_KEYS = ("ss_error_before", "max_error_inside", "max_error_after", "ss_error_after")
FLOOR = np.array([0.01, 0.01, 0.001])
"""Changes of Tables 2-5 below these are within the goal whatever their ratio [mm, mm, deg]."""


SWEEP = ["eps_deg=0.25,0.5,0.75,1.0", "blend_width_deg=0,0.25,0.5,0.75,1,1.5,2,3"]
"""The grid of the doc's sweep (rpr-sim --sweep syntax)."""


def error_change(blended: dict, hard: dict) -> float:
    """The largest change of Tables 2-5 relative to the hard switch's, 0 within FLOOR."""
    worst = 0.0
    for key in ERROR_KEYS:
        ours, theirs = np.array(blended[key]), np.array(hard[key])
        change = np.abs(ours - theirs)
        relative = np.where(change <= FLOOR, 0.0, change / np.abs(theirs))
        worst = max(worst, float(relative.max()))
    return worst


def goal_line(sid: str, blended: dict, hard: dict) -> str:
    """The goals of issue 15 for one scenario, as one line."""
    ratio = np.array(blended["max_effort_step"]) / np.array(blended["ordinary_effort_step"])
    worst = error_change(blended, hard)
    peak = np.abs(np.abs(blended["max_effort"]) - np.abs(hard["max_effort"]))
    peak = float((peak / np.abs(hard["max_effort"])).max())
    largest = np.max([np.abs(np.array(blended[k]) - np.array(hard[k])) for k in ERROR_KEYS], 0)
    met = ratio.max() <= 2.0 and worst <= 0.1 and peak <= 0.05
    return (
        f"{sid:>3}  step / ordinary {ratio[0]:5.2f} {ratio[1]:5.2f} {ratio[2]:5.2f}   "
        f"Tables 2-5 {100 * worst:5.1f} % beyond the floor (largest change {largest[0]:.4f} mm, "
        f"{largest[1]:.4f} mm, {largest[2]:.4f} deg)   Table 6 {100 * peak:6.4f} %   "
        f"{'met' if met else 'NOT met'}"
    )


def sweep_figure(bases: dict[str, Scenario], path: Path) -> None:
    """The trade-off of the sweep around each base scenario: one row each, two panels.

    Left: the largest effort step near the crossing over the hard switch's
    ordinary step (the worst of T1, F1, F2); right: the change of Tables
    2-5 against the hard switch at the same eps.  Also printed.
    """
    plant = load_manipulator()
    grid = parse_grid(SWEEP)
    fig, axes = plt.subplots(len(bases), 2, figsize=(9, 3.0 * len(bases)), squeeze=False)
    for (sid, base), (left, right) in zip(bases.items(), axes):
        results = run_sweep(base, grid, plant, "zoh")
        hard = {r["eps_deg"]: r for r in results if r["blend_width_deg"] == 0.0}
        for eps, colour in zip(sorted(hard), ("C0", "C1", "C2", "C3")):
            rows = [r for r in results if r["eps_deg"] == eps]
            widths = [r["blend_width_deg"] for r in rows]
            ordinary = np.array(hard[eps]["ordinary_effort_step"])
            steps = [max(np.array(r["max_effort_step"]) / ordinary) for r in rows]
            changes = [100 * error_change(r, hard[eps]) for r in rows]
            print(
                f"base {sid} eps {eps:g}: "
                + ", ".join(
                    f"W {w:g}: {a:.2f}x {b:.0f} %" for w, a, b in zip(widths, steps, changes)
                )
            )
            left.plot(widths, steps, marker="o", ms=3, color=colour, label=f"eps = {eps:g} deg")
            right.plot(widths, changes, marker="o", ms=3, color=colour)
        left.axhline(2.0, color="k", ls="--", lw=0.8)
        right.axhline(10.0, color="k", ls="--", lw=0.8)
        left.set_yscale("log")
        left.set_yticks([1, 2, 5, 10, 20], ["1", "2", "5", "10", "20"])
        left.minorticks_off()
        left.set_ylabel("largest step / ordinary")
        right.set_ylabel("change of Tables 2-5 [%]")
        for ax in (left, right):
            ax.set_title(f"around scenario {sid}", fontsize=9)
            ax.set_xlabel("blend width [deg]")
            ax.grid(True, lw=0.3)
        left.legend(fontsize=7)
    fig.suptitle("Blend width x eps: no jump (left, goal <= 2) against tracking (right, <= 10 %)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main() -> None:
    """Run the study; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=float, default=1.0, help="band width [deg]")
    parser.add_argument("--markdown", type=Path, help="write the side-by-side tables here")
    parser.add_argument("--figures", type=Path, help="write the crossing figures here")
    parser.add_argument("--zoom", nargs="+", default=["5", "8"], help="scenarios to zoom into")
    args = parser.parse_args()
    plant = load_manipulator()
    scenarios = load_scenarios()
    hard = [scenarios[sid] for sid in SCENARIOS]
    width = math.radians(args.width)
    blended = [replace(s, controller=s.controller.with_changes(blend_width=width)) for s in hard]
    runs = simulate_batch(hard + blended, plant, "zoh")
    results = []
    for scenario, series in zip(hard + blended, runs):
        times = [c.t for c in scenario.plan(scenario.controller_model(plant)).crossings]
        results.append({"id": scenario.id, **compute_metrics(series, times)})
    n = len(SCENARIOS)
    for sid, b, h in zip(SCENARIOS, results[n:], results[:n]):
        print(goal_line(sid, b, h))
    labels = ("hard", f"blend {args.width:g} deg")
    if args.markdown is not None:
        args.markdown.write_text(markdown_side_by_side(results[:n], results[n:], labels) + "\n")
    if args.figures is not None:
        for sid in args.zoom:
            k = SCENARIOS.index(sid)
            sc = hard[k]
            t_c = sc.plan(sc.controller_model(plant)).crossings[0].t
            crossing_figure(
                [runs[k], runs[n + k]],
                labels,
                t_c,
                f"Scenario {sid}: efforts around the crossing",
                args.figures / f"blending-{sid}.png",
            )
        sweep_figure(
            {"5": scenarios["5"], "8": scenarios["8"]}, args.figures / "blending-sweep.png"
        )


if __name__ == "__main__":
    main()
