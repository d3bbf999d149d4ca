"""OS requests for a loop that keeps deadlines: CPU wake-up latency (PM QoS) and SCHED_FIFO.

Both are Linux requests that need privileges (usually root); a refused
request never raises, the loop runs without it and the object's ``outcome``
says why in one sentence.  What they gained on this project's machine is in
``docs/performance.md``.

:class:`CpuLatencyRequest` -- an idle processor enters an idle state and
waking it for the next message or deadline takes time.  Writing a latency
bound [us] to ``/dev/cpu_dma_latency`` asks the kernel to use only the idle
states that wake within it (0: poll, never halt) for as long as the file
stays open; the kernel drops the request when it is closed or the process
ends.  This is what ``cyclictest`` and tuned's latency-performance profile do.

:class:`FifoScheduling` -- under the normal scheduler a process that wakes
for its deadline or a message may wait for another process to finish its
time slice on the same CPU; a SCHED_FIFO thread preempts every normal one at
once.  ros2_control's controller manager does the same for its loop thread
(priority 50, and a warning where that is not permitted).  Here the loop
thread and the threads its messages arrive through (Fast DDS's reception
threads) run under SCHED_FIFO, and no other: a FIFO thread is never
preempted by one of the same priority, so a FIFO thread that busy-waits for
a lock held by a preempted one keeps it from ever running again.  Fast DDS's
asynchronous writer thread busy-waits so for a writer's lock; with every
thread of the plant under SCHED_FIFO on its one CPU, realtime runs hung
(see docs/performance.md).  A FIFO thread that never sleeps would starve the
CPU's other processes (the kernel's realtime throttling still leaves them
5 %); a loop that sleeps until its next deadline does not.
"""

from __future__ import annotations

import os
import re
import struct
import threading
from pathlib import Path
from types import TracebackType

__all__ = [
    "CPU_LATENCY_DEVICE",
    "MAX_LATENCY_US",
    "MAX_PRIORITY",
    "NO_REQUEST",
    "RECEPTION_THREAD_NAMES",
    "CpuLatencyRequest",
    "FifoScheduling",
]

CPU_LATENCY_DEVICE = Path("/dev/cpu_dma_latency")
NO_REQUEST = -1
"""The latency value that leaves the machine's idle states alone."""
MAX_LATENCY_US = 2_000_000_000
"""Largest request the device takes [us] (it holds a signed 32-bit value)."""


class CpuLatencyRequest:
    """Context manager: hold a wake-up latency bound of ``latency_us`` [us] on every CPU.

    ``latency_us`` = :data:`NO_REQUEST` makes no request.  A request the
    machine refuses (no device, no permission) does not raise: the block
    runs without it.  :attr:`held` tells whether the request is in force and
    :attr:`outcome` says so in one sentence, for the log.
    """

    def __init__(self, latency_us: int, device: Path = CPU_LATENCY_DEVICE) -> None:
        if not (latency_us == NO_REQUEST or 0 <= latency_us <= MAX_LATENCY_US):
            raise ValueError(
                f"CPU wake-up latency {latency_us!r} us must be {NO_REQUEST} (no request) "
                f"or in [0, {MAX_LATENCY_US}] us"
            )
        self.latency_us = latency_us
        self.device = device
        self.held = False
        self.outcome = "no CPU wake-up latency request (the machine's idle states apply)"
        self._fd: int | None = None

    def __enter__(self) -> CpuLatencyRequest:
        if self.latency_us == NO_REQUEST:
            return self
        try:
            self._fd = os.open(self.device, os.O_WRONLY)
            os.write(self._fd, struct.pack("=i", self.latency_us))
        except OSError as exc:
            self._close()
            self.outcome = (
                f"could not request a CPU wake-up latency of {self.latency_us} us on "
                f"{self.device} ({exc.strerror or exc}); the machine's idle states apply"
            )
            return self
        self.held = True
        self.outcome = (
            f"holding a CPU wake-up latency request of {self.latency_us} us on {self.device}"
        )
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._close()

    def _close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self.held = False


MAX_PRIORITY = 99
"""Highest SCHED_FIFO priority Linux accepts (0 here means: keep the normal scheduler)."""
RECEPTION_THREAD_NAMES = re.compile(r"dds\.(udp|tcp|shm)\.\d+")
"""Names of Fast DDS's reception threads, one per transport port (``dds.<transport>.<port>``).

Every message the process receives is read and handed on by one of them.
"""
_FIFO_POLICY = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
"""SCHED_FIFO; the threads a FIFO thread starts get the normal scheduler."""


class FifoScheduling:
    """Context manager: the calling (loop) thread and the reception threads under SCHED_FIFO.

    ``priority`` is 1-99; 0 keeps the normal scheduler.

    The reception threads are the process's threads named as
    :data:`RECEPTION_THREAD_NAMES` when the block is entered.  Every other
    thread keeps its policy, and so do the threads that any of these start
    inside the block (``SCHED_RESET_ON_FORK``): Fast DDS's asynchronous
    writer and event threads stay under the normal scheduler (see the module
    docstring).  On exit the threads have their previous policy again (a test
    process that ran a realtime plant in-process goes on as before).  A
    refused request does not raise: :attr:`outcome` says what was done, in one
    sentence.
    """

    def __init__(self, priority: int) -> None:
        if not 0 <= priority <= MAX_PRIORITY:
            raise ValueError(
                f"realtime priority {priority!r} must be in [0, {MAX_PRIORITY}] "
                "(0: normal scheduling)"
            )
        self.priority = priority
        self.outcome = "normal scheduling (no realtime priority requested)"
        self._previous: dict[int, tuple[int, int]] = {}

    def __enter__(self) -> FifoScheduling:
        if self.priority == 0:
            return self
        try:
            for tid in [threading.get_native_id(), *_reception_threads()]:
                try:
                    previous = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
                    os.sched_setscheduler(tid, _FIFO_POLICY, os.sched_param(self.priority))
                except ProcessLookupError:
                    continue  # the thread ended meanwhile
                self._previous[tid] = previous
        except PermissionError as exc:
            self._restore()
            self.outcome = (
                f"could not use SCHED_FIFO priority {self.priority} ({exc.strerror}: needs "
                f"CAP_SYS_NICE or an rtprio limit); normal scheduling"
            )
            return self
        self.outcome = (
            f"SCHED_FIFO priority {self.priority} for the loop thread and "
            f"{len(self._previous) - 1} message reception thread(s); the other threads keep "
            "the normal scheduler"
        )
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._restore()

    def _restore(self) -> None:
        for tid, (policy, priority) in self._previous.items():
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(priority))
            except ProcessLookupError:
                pass  # the thread has ended
        self._previous.clear()


def _reception_threads() -> list[int]:
    """Thread ids of this process's threads whose name is one of :data:`RECEPTION_THREAD_NAMES`."""
    found = []
    for task in Path("/proc/self/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
        except FileNotFoundError:
            continue  # the thread ended meanwhile
        if RECEPTION_THREAD_NAMES.fullmatch(name):
            found.append(int(task.name))
    return found
