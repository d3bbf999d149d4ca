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

import fcntl
import json
import os
import random
from pathlib import Path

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


def session_directory(tmp_path_factory: pytest.TempPathFactory, name: str) -> Path:
    """A directory ``name`` of this test session, shared by its xdist workers."""
    root = tmp_path_factory.getbasetemp()
    if "PYTEST_XDIST_WORKER" in os.environ:
        root = root.parent  # this session's directory, not a worker's
    directory = root / name
    directory.mkdir(exist_ok=True)
    return directory


@pytest.fixture(scope="session", autouse=True)
def derived_mechanisms(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The session's mechanism cache (``RPR_CACHE_DIR``), the shipped descriptions derived.

    Every tool the tests start reads (or derives into) it, never the user's cache: a test
    sees the engine as a fresh clone does, and none prints "deriving ..." in the middle of an
    output it checks, since the shipped mechanisms are derived here first, under a lock (the
    other worker waits, then finds them; the cache's files are written whole by rename).
    Modules that time or count derivations set their own cache.
    """
    from rpr_mechanism import load_mechanism

    cache = session_directory(tmp_path_factory, "mechanism-cache")
    os.environ["RPR_CACHE_DIR"] = str(cache)
    with open(cache / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for description in sorted((config_dir() / "mechanisms").iterdir()):
            load_mechanism(description)
    return cache


@pytest.fixture(scope="session")
def scenario_5_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, str, Path]:
    """One lockstep rpr-run of scenario 5 for the whole session, every xdist worker included.

    The bag, what rpr-run printed on stdout and on stderr, and its work directory (the
    nodes' files); the tests only read them.  The first worker to ask makes the run under
    a lock in the session's directory (shared by its workers), the others wait and read it.
    """
    from support import run_scenario

    root = session_directory(tmp_path_factory, "scenario-5-run")
    with open(root / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        made = root / "run.json"
        if not made.exists():
            bag, done, workdir = run_scenario(root, "5")
            made.write_text(
                json.dumps(
                    {
                        "bag": str(bag),
                        "stdout": done.stdout,
                        "stderr": done.stderr,
                        "workdir": str(workdir),
                    }
                )
            )
        run = json.loads(made.read_text())
    return Path(run["bag"]), run["stdout"], run["stderr"], Path(run["workdir"])
