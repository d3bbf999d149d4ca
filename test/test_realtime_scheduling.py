"""SCHED_FIFO for a realtime loop (rpr_interfaces.realtime), in a real child process.

The child's main thread runs the context manager, as the plant's loop thread
does, beside threads started before the block and named as Fast DDS names
its own (a reception thread ``dds.shm.7410``, the asynchronous writer
``dds.asyn.0.0``) and a thread started inside the block; it prints each
thread's policy before, inside and after the block.  Only the loop and the
reception thread may be FIFO: a FIFO asynchronous writer thread
busy-waiting for a lock held by the preempted loop thread hung realtime runs
(docs/performance.md).  Whether the request is granted depends on the
machine (CAP_SYS_NICE or an rtprio limit): which outcome to expect is found
independently, by a child that calls sched_setscheduler itself, and the refused
outcome is also produced on purpose, in a child without CAP_SYS_NICE and with
RLIMIT_RTPRIO 0 (util-linux ``setpriv``), so both branches are checked each on
its own.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys

import pytest

from rpr_interfaces.realtime import MAX_PRIORITY, RECEPTION_THREAD_NAMES, FifoScheduling

PROBE = """
import json, os, sys, threading
from rpr_interfaces.realtime import FifoScheduling
stop = threading.Event()
def start_thread(name=None):
    named = threading.Event()
    def work():
        if name is not None:
            with open("/proc/thread-self/comm", "w") as comm:
                comm.write(name)
        named.set()
        stop.wait()
    thread = threading.Thread(target=work)
    thread.start()
    named.wait()
    return thread
def policies(*threads):
    return [os.sched_getscheduler(0)] + [os.sched_getscheduler(t.native_id) for t in threads]
earlier = [start_thread("dds.shm.7410"), start_thread("dds.asyn.0.0")]
before = policies(*earlier)
with FifoScheduling(int(sys.argv[1])) as fifo:
    started_inside = start_thread()
    inside, outcome = policies(*earlier, started_inside), fifo.outcome
after = policies(*earlier, started_inside)
stop.set()
print(json.dumps({"before": before, "inside": inside, "after": after, "outcome": outcome}))
"""
NORMAL = os.sched_getscheduler(0)
"""The policy the probe starts with: this process's (the child inherits it)."""
FIFO = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
"""The policy of a FIFO thread as the kernel reports it (with the reset-on-fork flag)."""


SETPRIV = shutil.which("setpriv")
REFUSED = [SETPRIV, "--bounding-set=-sys_nice", "--inh-caps=-sys_nice"]
"""A command prefix that runs the child without CAP_SYS_NICE (RLIMIT_RTPRIO 0 is set too)."""
CAN_FIFO = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))"
"""The independent test: may a child of ours switch itself to SCHED_FIFO priority 50?"""


def no_rtprio() -> None:
    """In the child before exec: no realtime priority through the rlimit either."""
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))


def child(code: str, *args: str, refused: bool = False) -> subprocess.CompletedProcess:
    """``python -c CODE ARGS`` as this process's child, or one that may not use SCHED_FIFO."""
    return subprocess.run(
        [*(REFUSED if refused else []), sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=30,
        preexec_fn=no_rtprio if refused else None,
    )


def probe(priority: int, refused: bool = False) -> dict:
    """Policies [main, reception, async writer(, started inside)] before, inside, after."""
    done = child(PROBE, str(priority), refused=refused)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_only_the_loop_and_reception_threads_run_fifo_inside_the_block() -> None:
    if child(CAN_FIFO).returncode != 0:
        pytest.skip("this machine refuses SCHED_FIFO to the tests (no CAP_SYS_NICE, no rtprio)")
    seen = probe(50)
    assert seen["before"] == [NORMAL] * 3 and seen["after"] == [NORMAL] * 4
    assert seen["outcome"] == (
        "SCHED_FIFO priority 50 for the loop thread and 1 message reception thread(s); "
        "the other threads keep the normal scheduler"
    )
    assert seen["inside"] == [FIFO, FIFO, NORMAL, NORMAL]


@pytest.mark.skipif(SETPRIV is None, reason="needs util-linux setpriv to drop CAP_SYS_NICE")
def test_without_the_right_to_fifo_nothing_changes_and_the_outcome_says_why() -> None:
    refusal = child(CAN_FIFO, refused=True)
    assert refusal.returncode != 0 and "PermissionError" in refusal.stderr  # the premise
    seen = probe(50, refused=True)
    assert seen["before"] == [NORMAL] * 3 and seen["after"] == [NORMAL] * 4
    assert seen["inside"] == [NORMAL] * 4
    assert seen["outcome"] == (
        "could not use SCHED_FIFO priority 50 (Operation not permitted: needs CAP_SYS_NICE "
        "or an rtprio limit); normal scheduling"
    )


@pytest.mark.parametrize(
    "name, reception",
    [
        ("dds.shm.7410", True),
        ("dds.udp.7411", True),
        ("dds.tcp.5100", True),
        ("dds.shm.wdog", False),
        ("dds.asyn.0.0", False),
        ("dds.ev.0", False),
        ("python", False),
    ],
)
def test_reception_threads_are_fast_dds_transport_port_threads(name: str, reception: bool) -> None:
    assert bool(RECEPTION_THREAD_NAMES.fullmatch(name)) is reception


def test_priority_zero_changes_nothing() -> None:
    seen = probe(0)
    assert seen["before"] == [NORMAL] * 3 and seen["inside"] == seen["after"] == [NORMAL] * 4
    assert seen["outcome"] == "normal scheduling (no realtime priority requested)"


@pytest.mark.parametrize("priority", [-1, MAX_PRIORITY + 1])
def test_an_out_of_range_priority_is_one_clear_error(priority: int) -> None:
    with pytest.raises(
        ValueError,
        match=rf"realtime priority {priority} must be in \[0, 99\] \(0: normal scheduling\)",
    ):
        FifoScheduling(priority)
