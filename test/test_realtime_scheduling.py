"""SCHED_FIFO for a realtime loop (rpr_interfaces.realtime), in a real child process.

The child's main thread runs the context manager, as the plant's loop thread
does, beside a thread started before the block (like Fast DDS's, started when
the node is made) and one it starts inside the block; it prints each
thread's policy before, inside and after the block.  Only the main thread
may be FIFO: a FIFO Fast DDS thread busy-waiting for a lock held by the
preempted loop thread hung realtime runs (docs/performance.md).  Whether the
request is granted depends on the machine (CAP_SYS_NICE); both outcomes are
checked for what they promise.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from rpr_interfaces.realtime import MAX_PRIORITY, FifoScheduling

PROBE = """
import json, os, sys, threading
from rpr_interfaces.realtime import FifoScheduling
stop = threading.Event()
def start_thread():
    thread = threading.Thread(target=stop.wait)
    thread.start()
    return thread
def policies(*threads):
    return [os.sched_getscheduler(0)] + [os.sched_getscheduler(t.native_id) for t in threads]
earlier = start_thread()
before = policies(earlier)
with FifoScheduling(int(sys.argv[1])) as fifo:
    started_inside = start_thread()
    inside, outcome = policies(earlier, started_inside), fifo.outcome
after = policies(earlier, started_inside)
stop.set()
print(json.dumps({"before": before, "inside": inside, "after": after, "outcome": outcome}))
"""
NORMAL = os.sched_getscheduler(0)
"""The policy the probe starts with: this process's (the child inherits it)."""


def probe(priority: int) -> dict:
    """Policies [main, earlier thread(, thread started inside)] before, inside, after the block."""
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(priority)],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    return json.loads(done.stdout)


def test_only_the_calling_thread_runs_fifo_inside_the_block_and_as_before_after_it() -> None:
    seen = probe(50)
    assert seen["before"] == [NORMAL, NORMAL] and seen["after"] == [NORMAL] * 3
    if seen["outcome"].startswith("could not"):  # no CAP_SYS_NICE here: nothing changes
        assert seen["inside"] == [NORMAL] * 3 and "normal scheduling" in seen["outcome"]
    else:
        assert seen["outcome"] == (
            "SCHED_FIFO priority 50 for the loop thread "
            "(the other threads keep the normal scheduler)"
        )
        # The policy comes back with the reset-on-fork flag, which the started thread shows.
        assert seen["inside"] == [os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, NORMAL, NORMAL]


def test_priority_zero_changes_nothing() -> None:
    seen = probe(0)
    assert seen["before"] == [NORMAL, NORMAL] and seen["inside"] == seen["after"] == [NORMAL] * 3
    assert seen["outcome"] == "normal scheduling (no realtime priority requested)"


@pytest.mark.parametrize("priority", [-1, MAX_PRIORITY + 1])
def test_an_out_of_range_priority_is_one_clear_error(priority: int) -> None:
    with pytest.raises(
        ValueError,
        match=rf"realtime priority {priority} must be in \[0, 99\] \(0: normal scheduling\)",
    ):
        FifoScheduling(priority)
