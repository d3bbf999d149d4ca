"""Shared fixtures: every ROS test runs on its own domain, localhost only.

Domain ids come from the same lock files as ``rpr-run``'s (one flock per id in
/tmp), so tests, concurrent test sessions and rpr-run invocations on this
machine never share a domain.  Under pytest-xdist (``make test`` runs two
workers) each worker draws from its own share of the ids (worker i of n: every
n-th id from the i-th): an id that :func:`next_domain_id` hands to an rpr-run
is free, not held, until that rpr-run locks it, and the other worker must not
take it in between.
"""

from __future__ import annotations

import os
import random

import pytest

from rpr_analysis.run import (
    DOMAIN_IDS,
    FASTDDS_PROFILES_FILE,
    FASTDDS_PROFILES_VARIABLE,
    allocate_domain,
)
from rpr_analysis.scenarios import config_dir

# The nodes the tests start get rpr-run's Fast DDS defaults (short heartbeats).
os.environ.setdefault(FASTDDS_PROFILES_VARIABLE, str(config_dir() / FASTDDS_PROFILES_FILE))


def worker_domains() -> list[int]:
    """The calling xdist worker's share of the domain ids, shuffled (all of them without xdist)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    share = list(DOMAIN_IDS)[int(worker.removeprefix("gw")) % count :: count]
    return random.sample(share, len(share))


def next_domain_id() -> int:
    """A domain id that no rpr-run or test holds right now, for ``rpr-run --domain-id``.

    Not held: rpr-run locks it itself (a concurrent allocation could take it in between,
    in which case rpr-run refuses with one clear line rather than sharing it).
    """
    with allocate_domain(candidates=worker_domains()) as lease:
        return lease.domain


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch):
    """A private, locked ROS domain for this test; also exported for subprocesses it starts."""
    with allocate_domain(candidates=worker_domains()) as lease:
        monkeypatch.setenv("ROS_DOMAIN_ID", str(lease.domain))
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        yield lease.domain


@pytest.fixture
def ros_context(ros_domain: int):
    """An initialised rclpy.Context on the test's private domain, shut down afterwards."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        yield context
    finally:
        context.try_shutdown()
