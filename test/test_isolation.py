"""Concurrent rpr-run invocations on one machine never share a ROS domain.

The allocator of :mod:`rpr_analysis.run` is tested in-process (different ids
for two leases, a held id is skipped, a held --domain-id is refused); then
two lockstep runs of different scenarios go at the same time and must give
the very bags they give alone: same time series (and the same as rpr-sim
zoh) to 1e-9, same message counts.  Had they shared a domain, each plant
would take the other controller's commands and each recorder would store
both runs.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rpr_analysis.bagio import RecordedRun, read_bag
from rpr_analysis.offline import simulate
from rpr_analysis.run import DOMAIN_IDS, DomainError, allocate_domain, domain_lock_path
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_interfaces.topics import TOPIC_PARAMETER_EVENTS

RPR_RUN = str(Path(sys.executable).with_name("rpr-run"))
SCENARIOS = ("1", "9")
RUN_TIMEOUT = 240.0
SERIES_FIELDS = ("t", "q", "qd", "efforts", "demanded", "error", "distance")


def test_two_leases_in_one_process_get_different_domains():
    with allocate_domain() as first, allocate_domain() as second:
        assert first.domain != second.domain
        assert first.domain in DOMAIN_IDS and second.domain in DOMAIN_IDS
        assert domain_lock_path(first.domain) == Path(f"/tmp/rpr-run-domain-{first.domain}.lock")
    assert first.fd == second.fd == -1  # released on leaving the block


def test_a_held_domain_is_skipped_and_refused_when_requested():
    with allocate_domain() as held:
        with allocate_domain() as spare:
            other = spare.domain
        with allocate_domain(candidates=[held.domain, other]) as lease:
            assert lease.domain == other
        with pytest.raises(DomainError, match=f"ROS domain {held.domain} is in use"):
            allocate_domain(held.domain)
        with pytest.raises(DomainError, match="every ROS domain id"):
            allocate_domain(candidates=[held.domain])
        done = subprocess.run(
            [RPR_RUN, "--scenario", "1", "--domain-id", str(held.domain)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2
        err = done.stderr.strip()
        assert len(err.splitlines()) == 1 and f"ROS domain {held.domain} is in use" in err, err
    with allocate_domain(held.domain) as again:  # free once released
        assert again.domain == held.domain


def _start(scenario: str, bag: Path) -> subprocess.Popen:
    # Three runs at once on 2 cores, beside whatever else the machine runs: a generous
    # command timeout, so that the test checks isolation, not the machine's speed.
    params = bag.with_name(f"{bag.name}-params.yaml")
    params.write_text("plant:\n  ros__parameters:\n    command_timeout: 60.0\n")
    return subprocess.Popen(
        [RPR_RUN, "--scenario", scenario, "--bag", str(bag), "--quiet", "--params", str(params)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(proc: subprocess.Popen) -> int:
    """Wait for an rpr-run; assert it succeeded; the ROS domain it reports."""
    try:
        out, err = proc.communicate(timeout=RUN_TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    assert proc.returncode == 0, err + out
    return int(re.search(r"ROS domain (\d+)", err).group(1))


def _assert_same(ours: RecordedRun, theirs: RecordedRun, what: str) -> None:
    # /parameter_events also holds the nodes' declarations of their parameters when the
    # recorder matched them before they declared (start-up timing); neither run changed one
    def per_step(run: RecordedRun) -> dict[str, int]:
        return {t: n for t, n in run.counts.items() if t != TOPIC_PARAMETER_EVENTS}

    assert per_step(ours) == per_step(theirs), what
    assert ours.parameter_changes == theirs.parameter_changes == (), what
    for name in SERIES_FIELDS:
        np.testing.assert_allclose(
            getattr(ours.series, name),
            getattr(theirs.series, name),
            rtol=0,
            atol=1e-9,
            err_msg=f"{what}: {name}",
        )
    np.testing.assert_array_equal(ours.series.mode, theirs.series.mode, err_msg=what)


@pytest.mark.timeout(600)
def test_concurrent_runs_do_not_see_each_other(ros_domain, tmp_path):
    together = {s: _start(s, tmp_path / f"together-{s}") for s in SCENARIOS}
    domains = {s: _finish(proc) for s, proc in together.items()}
    assert len(set(domains.values())) == len(SCENARIOS)
    for s in SCENARIOS:
        _finish(_start(s, tmp_path / f"alone-{s}"))

    plant = load_manipulator()
    for s in SCENARIOS:
        run = read_bag(tmp_path / f"together-{s}")
        assert run.custom_data["scenario"] == s
        _assert_same(run, read_bag(tmp_path / f"alone-{s}"), f"scenario {s}, together vs alone")
        offline = simulate(load_scenario(s), plant, "zoh")
        assert len(run.series.t) == len(offline.t)
        for name in ("q", "qd", "efforts"):
            np.testing.assert_allclose(
                getattr(run.series, name),
                getattr(offline, name),
                rtol=0,
                atol=1e-9,
                err_msg=f"scenario {s}: {name}",
            )
        np.testing.assert_array_equal(run.series.mode, offline.mode)
        assert run.counts["/joint_states"] == run.counts["/effort_commands"] == len(offline.t)
