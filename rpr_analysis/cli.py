"""What the command-line tools of rpr_analysis share: errors, outputs, bag names, progress."""

from __future__ import annotations

import contextlib
import functools
import os
import secrets
import sys
from collections.abc import Callable, Iterable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

from rpr_interfaces.contract import EXIT_INTERRUPTED

__all__ = [
    "PROGRESS_PERIOD_LOG",
    "PROGRESS_PERIOD_TTY",
    "Progress",
    "ProgressLine",
    "atomic_write",
    "default_bag_path",
    "fail",
    "interruptible",
    "output_problem",
    "warn",
]

PROGRESS_PERIOD_TTY = 0.25
"""Wall seconds between updates of the progress line on a terminal ..."""

PROGRESS_PERIOD_LOG = 1.0
"""... and between progress lines written to a file or pipe."""


def fail(prog: str, message: str, code: int = 2) -> int:
    """Print ``prog: error: message`` on stderr; returns ``code`` (2: bad input, nothing done)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def interruptible(prog: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Decorate a tool's ``main``: Ctrl-C gives ``prog: error: interrupted`` and exit code 130.

    Instead of Python's KeyboardInterrupt traceback.  A standard output
    whose reader has gone (``rpr-sim ... | head``) ends the tool quietly with
    exit code 1, as Python's documentation of SIGPIPE recommends: the rest
    of its output goes to the null device, and so does the flush at exit.
    """

    def decorate(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def guarded(*args: object, **kwargs: object) -> int:
            try:
                code = main(*args, **kwargs)
                sys.stdout.flush()
                return code
            except KeyboardInterrupt:
                return fail(prog, "interrupted", EXIT_INTERRUPTED)
            except BrokenPipeError:
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 1

        return guarded

    return decorate


def warn(prog: str, message: str) -> None:
    """Print ``prog: warning: message`` on stderr."""
    print(f"{prog}: warning: {message}", file=sys.stderr)


def _not_writable(directory: Path) -> bool:
    return not os.access(directory, os.W_OK | os.X_OK)


def output_problem(
    files: Iterable[tuple[str, Path | None]], directories: Iterable[tuple[str, Path | None]] = ()
) -> str | None:
    """Why an output cannot be written, in one sentence; None if every one can.

    ``files``: (option, path) of each file to write, whose directory must
    exist already (it is not created); ``directories``: (option, path) of
    each directory to write into, created if missing in a directory that
    exists.  A None path is an output not asked for.  Tools check every
    output with this before they write any, so a refused one leaves nothing
    half-written.
    """
    for option, path in files:
        if path is None:
            continue
        parent = path.parent
        if path.is_dir():
            return f"{option} {path}: is a directory, not a file"
        if not parent.is_dir():
            return f"{option} {path}: directory {parent} does not exist (it is not created)"
        if _not_writable(parent) or (path.exists() and not os.access(path, os.W_OK)):
            return f"{option} {path}: {path if path.exists() else parent} is not writable"
    for option, path in directories:
        if path is None:
            continue
        if path.exists() and not path.is_dir():
            return f"{option} {path}: is a file, not a directory"
        if not path.exists() and not path.parent.is_dir():
            return f"{option} {path}: directory {path.parent} does not exist (it is not created)"
        if _not_writable(path if path.exists() else path.parent):
            return f"{option} {path}: {path if path.exists() else path.parent} is not writable"
    return None


@contextlib.contextmanager
def atomic_write(path: Path) -> Iterator[Path]:
    """Write ``path`` whole or not at all: the block writes the temporary file it is given.

    The temporary file is in the same directory, hidden, named after
    ``path`` and ending in the same suffix (writers that pick the format by
    the suffix keep working).  When the block ends it is flushed to the disk
    and renamed onto ``path``; if the block or the flush fails it is removed,
    and a file already at ``path`` is left as it was.  A symbolic link is
    followed (its target is replaced); a path that exists but is no regular
    file (``/dev/stdout``, a FIFO) is given to the block itself.

    Raises
    ------
    OSError
        The failure (a full disk, a vanished directory), its ``filename``
        ``path`` itself rather than the temporary file's.
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        yield path
        return
    target = Path(os.path.realpath(path))
    partial = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp{target.suffix}")
    try:
        yield partial
        descriptor = os.open(partial, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)
        os.replace(partial, target)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def default_bag_path(name: str, tag: str) -> Path:
    """``bags/<name>-<UTC time to the millisecond>-<tag>`` below the working directory.

    ``tag`` tells apart bags begun in the same millisecond: ``rpr-run`` gives
    its ROS domain (``d7``: no other run holds it meanwhile), the recorder
    its process id (``p1234``).
    """
    now = datetime.now(UTC)
    stamp = f"{now.strftime('%Y%m%dT%H%M%S')}.{now.microsecond // 1000:03d}Z"
    return Path("bags") / f"{name}-{stamp}-{tag}"


class ProgressLine:
    r"""One progress line on a stream, that knows whether the stream is a terminal.

    On a terminal the line is rewritten in place (``\r``), at most every
    :data:`PROGRESS_PERIOD_TTY`; into a file or pipe each update is a line of
    its own, at most every :data:`PROGRESS_PERIOD_LOG`, so that a log holds
    no carriage returns and a few lines only.  The caller passes the time
    ``now`` [s] of one monotonic clock of its choice (the line never reads a
    clock itself).

    Parameters
    ----------
    stream
        Where the line goes (default: standard error).
    """

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.period = PROGRESS_PERIOD_TTY if self.tty else PROGRESS_PERIOD_LOG
        self.next_at = -float("inf")

    def due(self, now: float) -> bool:
        """Whether a line shown at ``now`` would be the first for a period."""
        return now >= self.next_at

    def write(self, now: float, line: str) -> None:
        """Show ``line`` now; the next one is due a period after ``now``."""
        self.next_at = now + self.period
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        """End the line on a terminal."""
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


class Progress(ProgressLine):
    """A :class:`ProgressLine` ``<label> t = <sim_time> / <duration> s`` and a detail (the pass).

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
        super().__init__(stream)
        self.label = label
        self.duration = duration

    def show(self, now: float, sim_time: float, detail: str = "") -> None:
        """Write the line now; the next one is due a period after ``now``."""
        line = f"  {self.label} t = {sim_time:7.3f} / {self.duration:.3f} s"
        if detail:
            line += f"   {detail}"
        self.write(now, line)

    def update(self, now: float, sim_time: float, detail: str = "") -> None:
        """Write the line if it is due, or if ``sim_time`` is the end."""
        if self.due(now) or sim_time >= self.duration:
            self.show(now, sim_time, detail)
