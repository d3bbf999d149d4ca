"""Concurrent rpr-run invocations on one machine never share a ROS domain.

The allocator of :mod:`rpr_analysis.run` is tested in-process (different ids
for two leases, a held id is skipped, a held --domain-id is refused); then
two lockstep runs of different scenarios go at the same time and must give
the very bags they give alone: the time series of rpr-sim zoh to 1e-9 (what
a lockstep run gives alone, test_run) and one message per step on each
per-step topic.  Had they shared a domain, each plant would take the other
controller's commands and each recorder would store both runs.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from support import RPR_RUN

from rpr_analysis.bagio import read_bag
from rpr_analysis.offline import simulate
from rpr_analysis.run import DOMAIN_IDS, DomainError, allocate_domain, domain_lock_path
from rpr_analysis.scenarios import load_manipulator, load_scenario
from rpr_interfaces.topics import (
    TOPIC_CLOCK,
    TOPIC_DESIRED_POSE,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_POSE,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
)

SCENARIOS = ("1", "9")
RUN_TIMEOUT = 240.0
PER_STEP_TOPICS = (
    TOPIC_CLOCK,
    TOPIC_JOINT_STATES,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_POSE,
    TOPIC_DESIRED_POSE,
    TOPIC_TRACKING_ERROR,
    TOPIC_SINGULARITY_DISTANCE,
)
"""Topics with one message per control step (and one for the initial state)."""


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


@pytest.mark.timeout(600)
def test_concurrent_runs_do_not_see_each_other(ros_domain, tmp_path):
    together = {s: _start(s, tmp_path / f"together-{s}") for s in SCENARIOS}
    domains = {s: _finish(proc) for s, proc in together.items()}
    assert len(set(domains.values())) == len(SCENARIOS)

    plant = load_manipulator()
    for s in SCENARIOS:
        run = read_bag(tmp_path / f"together-{s}")
        assert run.custom_data["scenario"] == s
        assert run.parameter_changes == (), s
        # What a lockstep run gives alone is the offline zoh run (test_run); a shared domain
        # would mix the other run's states and commands into this one.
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
        # A recorder that also stored the other run would hold twice as many messages.
        for topic in PER_STEP_TOPICS:
            assert run.counts[topic] == len(offline.t), f"scenario {s}: {topic}"
