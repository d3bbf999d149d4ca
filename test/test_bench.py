"""The benchmark scripts of bench/ run in quick mode and print one JSON object with their keys.

No test looks at a figure: timings depend on the machine.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
LAW_KEYS = {
    f"{name}{suffix}"
    for name in ("law_regular", "law_modified", "forward_dynamics", "rk4_step")
    for suffix in ("_us", "_p99_us")
}
OFFLINE_KEYS = {
    "offline_runs",
    "offline_14_runs_s",
    "one_run_process_s",
    "help_process_s",
    "import_numpy_process_s",
    "help_over_import_numpy",
}
STUDY_KEYS = {
    "study_run_steps_per_s_1_worker",
    "study_run_steps_per_s_2_workers",
    "study_speedup_2_workers",
    "study_runs",
    "study_wall_s",
}
MUJOCO_KEYS = {
    "mujoco_step_us",
    "mujoco_acceleration_difference",
    "batch_large_runs",
    "batch_large_run_step_us",
    "batch_small_runs",
    "batch_small_run_step_us",
    "mujoco_ratio_large",
    "mujoco_ratio_small",
}
ROS_LOOP_KEYS = {
    "pingpong_rtt_us",
    "pingpong_rtt_p99_us",
    "pingpong_round_trips",
    "lockstep_transport_us",
    "lockstep_transport_p99_us",
    "lockstep_transport_ratio",
    "lockstep_step_us",
    "lockstep_runs",
    "lockstep_ratio",
}
REALTIME_KEYS = {
    "realtime_late_share",
    "realtime_late_commands",
    "realtime_missing_commands",
    "realtime_latency_p50_us",
    "realtime_latency_p99_us",
    "realtime_jitter_p99_us",
    "realtime_floor_latency_p50_us",
    "realtime_floor_latency_p99_us",
    "peak_rss_mb",
}
NODES = {"plant", "controller", "recorder"}


def run_quick(script: str, *extra: str, timeout: float = 120.0) -> dict:
    """Run bench/<script> --quick; the JSON object it prints (all of its output)."""
    done = subprocess.run(
        [sys.executable, str(BENCH / script), "--quick", *extra],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert isinstance(result, dict)
    return result


def assert_figures(result: dict, keys: set[str]) -> None:
    """Every key is there and every figure (outside peak_rss_mb) is a finite number."""
    assert keys <= set(result), keys - set(result)
    for key, value in result.items():
        if key != "peak_rss_mb":
            assert isinstance(value, (int, float)) and math.isfinite(value), (key, value)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("script, keys", [("law.py", LAW_KEYS), ("offline.py", OFFLINE_KEYS)])
def test_offline_benches_print_their_figures(script: str, keys: set[str]) -> None:
    assert_figures(run_quick(script), keys)


@pytest.mark.timeout(240)
def test_study_prints_the_throughput_with_one_and_two_workers() -> None:
    result = run_quick("study.py", timeout=220.0)
    assert_figures(result, STUDY_KEYS)
    assert result["study_runs"] == 200  # --quick: 2 x 2 grid points x 50 samples


@pytest.mark.timeout(300)
def test_mujoco_ratio_prints_both_sides_and_the_same_mechanism() -> None:
    pytest.importorskip("mujoco", reason="bench-only dependency: requirements-bench.txt")
    result = run_quick("mujoco_ratio.py", timeout=280.0)
    assert_figures(result, MUJOCO_KEYS)
    assert (result["batch_large_runs"], result["batch_small_runs"]) == (4, 2)
    # MuJoCo's soft loop closure (solimp 0.9999) moves its accelerations by ~1e-4 relative
    # (measured 3.6e-3 rad/s^2 at most on accelerations up to ~30): a wrong mass, centre or
    # joint in the MJCF changes them by 1e-1 or more.
    assert result["mujoco_acceleration_difference"] < 2e-2


@pytest.mark.timeout(150)
def test_ros_loop_prints_the_floor_and_the_lockstep_step(ros_domain: int) -> None:
    result = run_quick("ros_loop.py")
    assert_figures(result, ROS_LOOP_KEYS)
    assert result["pingpong_round_trips"] == 200 and result["lockstep_runs"] == 1


@pytest.mark.timeout(150)
def test_realtime_prints_late_commands_latency_jitter_and_memory(ros_domain: int) -> None:
    result = run_quick("realtime.py")
    assert_figures(result, REALTIME_KEYS)
    assert result["realtime_steps"] == 1000  # --quick: 1 s of 1 ms steps
    # The share is (late + missing) / (steps + 1 commands expected), printed to 4 decimals:
    # equal to the counts' quotient to half a unit of the 4th decimal (5e-5).
    late, missing = result["realtime_late_commands"], result["realtime_missing_commands"]
    assert isinstance(late, int) and isinstance(missing, int) and late >= 0 and missing >= 0
    share = (late + missing) / (result["realtime_steps"] + 1)
    assert result["realtime_late_share"] == pytest.approx(share, rel=0, abs=5e-5)
    peak = result["peak_rss_mb"]
    assert set(peak) == NODES and all(isinstance(v, float) and v > 0.0 for v in peak.values())


@pytest.mark.timeout(60)
def test_run_all_merges_the_scripts_and_adds_the_machine(tmp_path: Path) -> None:
    output = tmp_path / "results.json"
    printed = run_quick("run_all.py", "--scripts", "law.py", "offline.py", "--output", str(output))
    assert json.loads(output.read_text()) == printed
    assert_figures(
        {k: v for k, v in printed.items() if k not in ("machine", "quick")}, LAW_KEYS | OFFLINE_KEYS
    )
    assert printed["quick"] is True
    assert {"nproc", "cpu_model", "python", "date"} <= set(printed["machine"])
