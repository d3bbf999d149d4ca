"""A CPU wake-up latency request (Linux PM QoS) held while a loop runs.

A processor that has nothing to run enters an idle state; waking it for the
next message or deadline then takes time -- on this project's 2-core virtual
machine a bare 1 kHz rclpy ping-pong took 0.76 ms at p50 and 1.7 ms at p99
with the idle states free, and 0.41 / 0.82 ms while a 0 us request was held
(``bench/realtime.py``'s floor, 2026-12-15).  Writing a latency bound [us] to
``/dev/cpu_dma_latency`` asks the kernel to use only the idle states that
wake within it (0: poll, never halt) for as long as the file stays open; the
kernel drops the request when it is closed or the process ends.  This is
what ``cyclictest`` and tuned's latency-performance profile do.

Opening the device needs write permission on it (usually root); without it
the loop runs with the machine's idle states and :attr:`CpuLatencyRequest.outcome`
says why.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from types import TracebackType
from typing import Optional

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
            raise ValueError(f"CPU wake-up latency {latency_us!r} us must be {NO_REQUEST} (no request) "
                             f"or in [0, {MAX_LATENCY_US}] us")
        self.latency_us = latency_us
        self.device = device
        self.held = False
        self.outcome = "no CPU wake-up latency request (the machine's idle states apply)"
        self._fd: Optional[int] = None

    def __enter__(self) -> "CpuLatencyRequest":
        if self.latency_us == NO_REQUEST:
            return self
        try:
            self._fd = os.open(self.device, os.O_WRONLY)
            os.write(self._fd, struct.pack("=i", self.latency_us))
        except OSError as exc:
            self._close()
            self.outcome = (f"could not request a CPU wake-up latency of {self.latency_us} us on "
                            f"{self.device} ({exc.strerror or exc}); the machine's idle states apply")
            return self
        self.held = True
        self.outcome = f"holding a CPU wake-up latency request of {self.latency_us} us on {self.device}"
        return self

    def __exit__(self, exc_type: Optional[type[BaseException]], exc: Optional[BaseException],
                 traceback: Optional[TracebackType]) -> None:
        self._close()

    def _close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self.held = False
