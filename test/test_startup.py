"""What the offline tools import at start-up: numpy and the project, no plotting, Dask or ROS.

``rpr-sim`` and ``rpr-plan`` load matplotlib only to draw (``--plots``, ``--animate``),
``rpr-study`` Dask and matplotlib only to study, and none imports rclpy, rosbags or sympy:
their ``--help`` and a run without figures pay for none of them.  Each check runs in a
fresh interpreter (this one has them loaded already), reading ``sys.modules`` after the
import and after ``--help``.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("matplotlib", "PIL", "dask", "distributed", "rclpy", "rosbags", "sympy")
"""Top-level packages the offline tools must not load before they plot, animate or study."""

PROBE = """
import contextlib, io, json, sys
import {module} as tool
with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
    if hasattr(tool, "main"):
        tool.main(["--help"])
print(json.dumps({{"modules": sorted({{m.split(".")[0] for m in sys.modules}}),
                  "help": out.getvalue()}}))
"""


def loaded_after_help(module: str) -> tuple[set[str], str]:
    """The top-level packages loaded after importing ``module`` and running its ``--help``.

    Also what the help printed ("" for a module without ``main``).
    """
    done = subprocess.run(
        [sys.executable, "-c", PROBE.format(module=module)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    report = json.loads(done.stdout)
    return set(report["modules"]), report["help"]


@pytest.mark.parametrize(
    "module, program",
    [
        ("rpr_analysis.sim", "rpr-sim"),
        ("rpr_analysis.plan", "rpr-plan"),
        ("rpr_analysis.study", "rpr-study"),  # Dask and the figures in the functions that study
    ],
)
def test_the_offline_tools_start_without_plotting_dask_or_ros(module: str, program: str) -> None:
    modules, help_text = loaded_after_help(module)
    assert help_text.startswith(f"usage: {program}")
    assert {"numpy", "rpr_analysis", "rpr_control", "rpr_plant"} <= modules  # the probe works
    assert modules.isdisjoint(HEAVY), sorted(modules.intersection(HEAVY))


def test_the_probe_sees_matplotlib_once_the_figures_are_imported() -> None:
    modules, _ = loaded_after_help("rpr_analysis.plots")
    assert "matplotlib" in modules and modules.isdisjoint({"dask", "rclpy", "rosbags"})
