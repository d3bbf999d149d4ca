"""SCHED_FIFO for a realtime loop (rpr_interfaces.realtime), in a real child process.

The child runs the context manager and prints each thread's policy before,
inside and after the block.  Whether the request is granted depends on the
machine (CAP_SYS_NICE); both outcomes are checked for what they promise.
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
helper = threading.Thread(target=stop.wait)  # a second thread, like the DDS ones
helper.start()
def policies():
    return sorted(os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task"))
before = policies()
with FifoScheduling(int(sys.argv[1])) as fifo:
    inside, outcome = policies(), fifo.outcome
after = policies()
stop.set()
helper.join()
print(json.dumps({"before": before, "inside": inside, "after": after, "outcome": outcome}))
"""


def probe(priority: int) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(priority)],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    return json.loads(done.stdout)


def test_every_thread_runs_fifo_inside_the_block_and_as_before_after_it() -> None:
    seen = probe(50)
    assert len(seen["before"]) == 2 and seen["after"] == seen["before"]
    if seen["outcome"].startswith("could not"):  # no CAP_SYS_NICE here: nothing changes
        assert seen["inside"] == seen["before"] and "normal scheduling" in seen["outcome"]
    else:
        assert seen["outcome"] == "SCHED_FIFO priority 50 for all threads"
        assert seen["inside"] == [os.SCHED_FIFO, os.SCHED_FIFO]


def test_priority_zero_changes_nothing() -> None:
    seen = probe(0)
    assert seen["inside"] == seen["before"] == seen["after"]
    assert seen["outcome"] == "normal scheduling (no realtime priority requested)"


@pytest.mark.parametrize("priority", [-1, MAX_PRIORITY + 1])
def test_an_out_of_range_priority_is_one_clear_error(priority: int) -> None:
    with pytest.raises(
        ValueError,
        match=rf"realtime priority {priority} must be in \[0, 99\] \(0: normal scheduling\)",
    ):
        FifoScheduling(priority)
