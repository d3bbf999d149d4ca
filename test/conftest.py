"""Shared fixtures: every ROS test runs on its own domain, localhost only."""

from __future__ import annotations

import itertools
import os

import pytest

_DOMAINS = itertools.count()


def next_domain_id() -> int:
    """A ROS_DOMAIN_ID (1..200) unique within this test session and unlikely to clash with others."""
    return 1 + (os.getpid() * 37 + next(_DOMAINS)) % 200


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A private ROS domain for this test; also exported for subprocesses it starts."""
    domain = next_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return domain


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
