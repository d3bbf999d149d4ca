"""Linux realtime scheduling (SCHED_FIFO) for a process that keeps deadlines.

Under the normal scheduler a process that wakes for its deadline may wait
for another process to finish its time slice on the same CPU.  A SCHED_FIFO
thread preempts every normal one at once.  Measured here (2026-12-15,
bench/realtime.py, the recorder sharing the plant's CPU): the realtime
plant's step jitter p99 went from 0.28-0.63 ms to 0.09-0.15 ms and its late
commands from 0.9-2.4 % to 0.5-0.6 %.  ros2_control's controller manager
does the same for its loop thread (priority 50, and a warning where that is
not permitted).

Setting it needs CAP_SYS_NICE or an ``rtprio`` limit (usually root);
without, the process keeps the normal scheduler and the outcome says why.
A FIFO thread that never sleeps would starve the CPU's other processes (the
kernel's realtime throttling still leaves them 5 %); a loop that sleeps
until its next deadline does not.
"""

from __future__ import annotations

import os

MAX_PRIORITY = 99
"""Highest SCHED_FIFO priority Linux accepts (0 here means: keep the normal scheduler)."""


class FifoScheduling:
    """Context manager: every thread of this process under SCHED_FIFO at ``priority`` (1-99; 0: none).

    Threads started inside the block inherit the policy; on exit the threads
    that were there keep their previous policy again (a test process that
    ran a realtime plant in-process goes on as before).  A refused request
    does not raise: :attr:`outcome` says what was done, in one sentence.
    """

    def __init__(self, priority: int) -> None:
        if not 0 <= priority <= MAX_PRIORITY:
            raise ValueError(f"realtime priority {priority!r} must be in [0, {MAX_PRIORITY}] (0: normal scheduling)")
        self.priority = priority
        self.outcome = "normal scheduling (no realtime priority requested)"
        self._previous: dict[int, tuple[int, int]] = {}

    def __enter__(self) -> "FifoScheduling":
        if self.priority == 0:
            return self
        try:
            for tid in map(int, os.listdir("/proc/self/task")):
                try:
                    previous = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(self.priority))
                except ProcessLookupError:
                    continue  # the thread ended meanwhile
                self._previous[tid] = previous
        except PermissionError as exc:
            self._restore()
            self.outcome = (f"could not use SCHED_FIFO priority {self.priority} ({exc.strerror}: needs "
                            f"CAP_SYS_NICE or an rtprio limit); normal scheduling")
            return self
        self.outcome = f"SCHED_FIFO priority {self.priority} for all threads"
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
