"""What the command-line tools of rpr_analysis share: the one-line error, bag names, progress."""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

__all__ = ["PROGRESS_PERIOD_LOG", "PROGRESS_PERIOD_TTY", "Progress", "default_bag_path", "fail"]

PROGRESS_PERIOD_TTY = 0.25
"""Wall seconds between updates of the progress line on a terminal ..."""

PROGRESS_PERIOD_LOG = 1.0
"""... and between progress lines written to a file or pipe."""


def fail(prog: str, message: str, code: int = 2) -> int:
    """Print ``prog: error: message`` on stderr; returns ``code`` (2: bad input, nothing done)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def default_bag_path(name: str, tag: str) -> Path:
    """``bags/<name>-<UTC time to the millisecond>-<tag>`` below the working directory.

    ``tag`` tells apart bags begun in the same millisecond: ``rpr-run`` gives
    its ROS domain (``d7``: no other run holds it meanwhile), the recorder
    its process id (``p1234``).
    """
    now = datetime.now(UTC)
    stamp = f"{now.strftime('%Y%m%dT%H%M%S')}.{now.microsecond // 1000:03d}Z"
    return Path("bags") / f"{name}-{stamp}-{tag}"


class Progress:
    """A progress line: ``<label> t = <sim_time> / <duration> s``, and a detail such as the pass.

    On a terminal the line is rewritten in place, at most every
    :data:`PROGRESS_PERIOD_TTY`; into a file or pipe a new line is written at
    most every :data:`PROGRESS_PERIOD_LOG`.  The caller passes the time
    ``now`` [s] of one monotonic clock of its choice (the line never reads a
    clock itself).

    Parameters
    ----------
    label
        What the time is of (``simulated``, ``replay``).
    duration
        The time at the end [s].
    stream
        Where the line goes (default: standard error).
    """

    def __init__(self, label: str, duration: float, stream: TextIO | None = None) -> None:
        self.label = label
        self.duration = duration
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.period = PROGRESS_PERIOD_TTY if self.tty else PROGRESS_PERIOD_LOG
        self.next_at = -float("inf")

    def due(self, now: float) -> bool:
        """Whether a line shown at ``now`` would be the first for a period."""
        return now >= self.next_at

    def show(self, now: float, sim_time: float, detail: str = "") -> None:
        """Write the line now; the next one is due a period after ``now``."""
        self.next_at = now + self.period
        line = f"  {self.label} t = {sim_time:7.3f} / {self.duration:.3f} s"
        if detail:
            line += f"   {detail}"
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def update(self, now: float, sim_time: float, detail: str = "") -> None:
        """Write the line if it is due, or if ``sim_time`` is the end."""
        if self.due(now) or sim_time >= self.duration:
            self.show(now, sim_time, detail)

    def close(self) -> None:
        """End the line on a terminal."""
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
