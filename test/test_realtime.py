"""The CPU wake-up latency request (rpr_interfaces.realtime), against a stand-in device file.

The real /dev/cpu_dma_latency is a character device whose request lasts as
long as it is open; a regular file in tmp_path shows what was written and
when the file was closed, which is all the class does with it.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import pytest

from rpr_interfaces.realtime import MAX_LATENCY_US, NO_REQUEST, CpuLatencyRequest


def open_fds() -> set[str]:
    return set(os.listdir("/proc/self/fd"))


@pytest.mark.parametrize("latency_us", [0, 20, MAX_LATENCY_US])
def test_request_writes_the_bound_as_a_32_bit_integer_and_holds_it_while_open(
    tmp_path: Path, latency_us: int
):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    before = open_fds()
    with CpuLatencyRequest(latency_us, device) as request:
        assert (
            request.held and str(latency_us) in request.outcome and str(device) in request.outcome
        )
        assert len(open_fds() - before) == 1  # the request lasts as long as this descriptor
    assert not request.held and open_fds() == before
    assert struct.unpack("=i", device.read_bytes()) == (latency_us,)


def test_no_request_leaves_the_device_alone(tmp_path: Path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"untouched")
    with CpuLatencyRequest(NO_REQUEST, device) as request:
        assert not request.held and "no CPU wake-up latency request" in request.outcome
    assert device.read_bytes() == b"untouched"


@pytest.mark.parametrize(
    "make_device",
    [
        lambda tmp: tmp / "missing",  # no such device
        lambda tmp: tmp,  # a directory cannot be opened for writing
    ],
)
def test_a_refused_request_runs_without_it_and_says_why(tmp_path: Path, make_device):
    device = make_device(tmp_path)
    before = open_fds()
    with CpuLatencyRequest(0, device) as request:
        assert not request.held
        assert request.outcome.startswith(
            f"could not request a CPU wake-up latency of 0 us on {device} ("
        )
        assert request.outcome.endswith("the machine's idle states apply")
    assert open_fds() == before


@pytest.mark.parametrize("latency_us", [-2, MAX_LATENCY_US + 1])
def test_an_out_of_range_bound_is_one_clear_error(latency_us: int):
    with pytest.raises(
        ValueError,
        match=rf"latency {latency_us} us must be -1 \(no request\) or in \[0, 2000000000\] us",
    ):
        CpuLatencyRequest(latency_us)
