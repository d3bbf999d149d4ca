"""Reliability, second pass (issue 13, items 1-6 and 13): what adversarial use broke.

Each test reproduces one item of the issue and checks the outcome that
docs/reliability.md documents.  The signal tests drive a real ``rpr-run``
and its three node processes.  The project's modules are imported whole and
their new names looked up inside the tests, so that every test also runs
(and fails) against the code from before the fixes.
"""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import pytest
import yaml
from conftest import next_domain_id, worker_domains
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from support import (
    TS,
    alive,
    closed_bag_counts,
    line_scenario_file,
    messages_on_disk,
    node_pids,
    rows_on_disk,
    run_messages,
    tmpfs,
    wait_for,
    write_recorded_bag,
)

from rpr_analysis import bagio, cli, record, run, sweep
from rpr_analysis.offline import simulate
from rpr_analysis.scenarios import (
    ConfigError,
    config_dir,
    load_manipulator,
    load_scenario,
    load_scenarios,
    read_yaml,
)
from rpr_interfaces.contract import EVENT_FINISHED, parse_event
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import TOPIC_EFFORT_COMMANDS, TOPIC_TYPES

BIN = Path(sys.executable).parent
LONG = "long"
"""The scenario of :func:`long_run_files`: 20 s of lockstep, long enough to signal it midway."""


def tool(name: str, *args: object, **kwargs) -> subprocess.CompletedProcess:
    """Run one of the console scripts to its end (60 s at most); its output as text."""
    return subprocess.run(
        [str(BIN / name), *map(str, args)], capture_output=True, text=True, timeout=60, **kwargs
    )


def one_error_line(done: subprocess.CompletedProcess, prog: str) -> str:
    """The single stderr line of a refused command (and that there is only one, no traceback)."""
    err = done.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"{prog}: error: "), err
    return err


@pytest.fixture(scope="module")
def long_run_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A scenario file with one 20 s run that never nears the singularity, and a params file.

    The run is the thesis' manipulator on the first 0.3 m of its path with a
    cubic time law (no singular crossing, nothing the later validation items
    refuse); the params file gives the plant a 30 s command watchdog, so that
    a loaded machine cannot end the run before the test signals it.
    """
    root = tmp_path_factory.mktemp("long")
    scenarios = line_scenario_file(root / "long.yaml", LONG, 20.0)
    params = root / "params.yaml"
    params.write_text(yaml.safe_dump({"plant": {"ros__parameters": {"command_timeout": 30.0}}}))
    return scenarios, params


def _default_sigint() -> None:
    """In the child before exec: SIGINT as in a terminal's foreground job (even if ignored here)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class LongRun:
    """``rpr-run`` of the long scenario in its own session, once its three nodes run.

    ``nodes``: node module -> PID; ``stderr``: the file rpr-run writes its lines into.
    """

    def __init__(self, tmp_path: Path, files: tuple[Path, Path], bag: Path | None = None) -> None:
        scenarios, params = files
        self.bag = tmp_path / "bag" if bag is None else bag
        self.domain = next_domain_id()
        self.stderr = tmp_path / "rpr-run.err"
        with open(self.stderr, "w") as err:
            self.proc = subprocess.Popen(
                [
                    str(BIN / "rpr-run"),
                    "--scenarios-file",
                    str(scenarios),
                    "--scenario",
                    LONG,
                    "--params",
                    str(params),
                    "--bag",
                    str(self.bag),
                    "--quiet",
                    "--domain-id",
                    str(self.domain),
                ],
                stdout=subprocess.DEVNULL,
                stderr=err,
                start_new_session=True,
                preexec_fn=_default_sigint,
            )
        wait_for(lambda: self.running() and len(node_pids(self.proc.pid)) == 3, "the three nodes")
        self.nodes = node_pids(self.proc.pid)

    def running(self) -> bool:
        assert self.proc.poll() is None, f"rpr-run ended early: {self.stderr.read_text()}"
        return True

    def wait_for_recording(self) -> None:
        wait_for(lambda: self.running() and rows_on_disk(self.bag) > 0, "the first recorded steps")

    def lines(self) -> list[str]:
        return self.stderr.read_text().strip().splitlines()

    def cleanup(self) -> None:
        for pid in [self.proc.pid, *self.nodes.values()]:
            if alive(pid):
                os.kill(pid, signal.SIGCONT)
                os.kill(pid, signal.SIGKILL)
        self.proc.wait(timeout=30)


@contextmanager
def long_run(
    tmp_path: Path, files: tuple[Path, Path], bag: Path | None = None
) -> Iterator[LongRun]:
    started = LongRun(tmp_path, files, bag)
    try:
        yield started
    finally:
        started.cleanup()


def lock_is_free(domain: int) -> bool:
    """Whether the domain's rpr-run lock can be taken now (it is released again at once)."""
    try:
        run.allocate_domain(domain).release()
    except run.DomainError:
        return False
    return True


def node_events(workdir: Path, node: str) -> list:
    return [
        e
        for e in map(parse_event, (workdir / f"{node}.events.jsonl").read_text().splitlines())
        if e is not None
    ]


# --- item 1: signals -----------------------------------------------------------------------------


def test_the_lease_leaves_the_domain_locked_while_a_node_holds_it() -> None:
    """The flock belongs to the open file description the nodes share: LOCK_UN frees it for all.

    After LOCK_UN in the parent the lock can be taken at once although the child holding
    the descriptor runs on; closing the parent's descriptor only keeps it locked.
    """
    with run.allocate_domain() as lease:
        child = subprocess.Popen(["sleep", "30"], pass_fds=(lease.fd,))
    try:
        assert not lock_is_free(lease.domain)  # rpr-run has let go; its node has not
    finally:
        child.kill()
        child.wait()
    assert lock_is_free(lease.domain)


def test_stop_signals_interrupt_once_and_never_inside_a_deferred_block() -> None:
    signals = run.StopSignals()
    with pytest.raises(KeyboardInterrupt):
        signals(signal.SIGINT, None)
    signals(signal.SIGINT, None)  # the second one only waits for the stop
    signals(signal.SIGTERM, None)
    assert signals.received == 3

    signals = run.StopSignals()
    with pytest.raises(KeyboardInterrupt):
        with signals.deferred():
            signals(signal.SIGTERM, None)  # a node being started is registered first
            started = True
    assert started
    with signals.deferred(deliver=False):
        signals(signal.SIGINT, None)


@pytest.mark.timeout(240)
def test_two_ctrl_c_stop_every_node_the_recorder_last_and_close_the_bag(
    tmp_path: Path, long_run_files: tuple[Path, Path]
) -> None:
    """Issue item 1: SIGINT to rpr-run's process group (as a terminal's Ctrl-C) again and again.

    The second comes at once, inside the stop (which takes 0.1 s at least: the recorder's
    flush); the third 0.3 s after the first, as in the issue, if rpr-run still runs.
    """
    with long_run(tmp_path, long_run_files) as started:
        started.wait_for_recording()
        os.killpg(started.proc.pid, signal.SIGINT)
        time.sleep(0.01)
        os.killpg(started.proc.pid, signal.SIGINT)
        time.sleep(0.3)
        with suppress(ProcessLookupError):
            os.killpg(started.proc.pid, signal.SIGINT)
        assert started.proc.wait(timeout=120) == 130
        still = [node for node, pid in started.nodes.items() if alive(pid)]
        assert still == [], f"{still} outlived rpr-run"
        lines = started.lines()
        assert "Traceback" not in "\n".join(lines)
        assert "interrupted; every node was stopped" in lines[-1]
        assert lock_is_free(started.domain)
        counts = closed_bag_counts(started.bag, one_per_step=False)  # metadata.yaml is there
        # the recorder stopped last: it holds every command the controller sent
        workdir = Path(lines[-1].rsplit("node logs and events in ", 1)[1].rstrip(")"))
        controller = node_events(workdir, "controller")[-1]
        recorder = node_events(workdir, "recorder")[-1]
        assert controller.kind == recorder.kind == EVENT_FINISHED
        assert recorder.wall_time > controller.wall_time
        assert counts[TOPIC_EFFORT_COMMANDS] == controller["answered"]


@pytest.mark.timeout(240)
def test_a_killed_rpr_run_takes_its_nodes_down_and_its_lock_lives_until_the_last(
    tmp_path: Path, long_run_files: tuple[Path, Path]
) -> None:
    """SIGKILL to rpr-run: each node gets SIGTERM; the domain stays locked while one lives.

    Every node holds the domain's lock file open (an inherited descriptor of
    rpr-run's flock), so the lock lives until the last of them ends.  The
    lock is then tried again and again while the nodes stop: whenever a node
    is still alive after a try, it was alive during it, and the lock must
    have been taken.  (Holding a node stopped across the kill cannot make the
    window certain: its process group, orphaned, gets SIGHUP and SIGCONT.)
    """
    with long_run(tmp_path, long_run_files) as started:
        started.wait_for_recording()
        lock = run.domain_lock_path(started.domain).resolve()
        for node, pid in started.nodes.items():
            held = {p.resolve() for p in Path(f"/proc/{pid}/fd").iterdir() if p.exists()}
            assert lock in held, f"{node} does not hold {lock}"
        started.proc.kill()
        started.proc.wait(timeout=30)
        deadline = time.monotonic() + 60
        while any(alive(pid) for pid in started.nodes.values()):
            assert time.monotonic() < deadline, "the nodes outlived rpr-run by a minute"
            free = lock_is_free(started.domain)
            living = [node for node, pid in started.nodes.items() if alive(pid)]
            assert not (free and living), f"the domain was free while {living} lived"
            time.sleep(0.01)
        # a process shows as a zombie a moment before the kernel has let go of its files
        wait_for(lambda: lock_is_free(started.domain), "the lock once the nodes are gone", 10)
        closed_bag_counts(started.bag, one_per_step=False)  # the recorder closed it on SIGTERM


# --- item 2: foreign nodes -----------------------------------------------------------------------

STRAY_PLANT = """
import time
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
rclpy.init()
node = Node("plant")
node.create_publisher(JointState, "/joint_states", 10)
print("ready", flush=True)
time.sleep(120)
"""


def test_dds_ports_follow_the_rtps_mapping_and_a_bound_port_marks_a_domain_busy() -> None:
    assert run.dds_ports(0)[:4] == [7410, 7411, 7412, 7413]
    assert run.dds_ports(1)[0] == 7660 and len(set(run.dds_ports(7))) == 240
    with run.allocate_domain() as first, run.allocate_domain() as second:
        busy, free = first.domain, second.domain
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as participant:
        participant.bind(("0.0.0.0", run.dds_ports(busy)[6]))
        assert run.dds_ports_in_use(busy) == [run.dds_ports(busy)[6]]
        with run.allocate_domain(candidates=[busy, free]) as lease:
            assert lease.domain == free  # the busy one is skipped
        with pytest.raises(run.DomainError, match="or by other DDS programs"):
            run.allocate_domain(candidates=[busy])


@pytest.mark.timeout(120)
def test_a_ros_node_binds_the_ports_of_its_domain(ros_context) -> None:
    """The check is the middleware's own behaviour: a participant holds its unicast ports."""
    from rclpy.node import Node

    domain = int(os.environ["ROS_DOMAIN_ID"])
    node = Node("probe_target", context=ros_context)
    try:
        assert set(run.dds_ports(domain)[:2]) <= set(run.dds_ports_in_use(domain))
    finally:
        node.destroy_node()


@pytest.mark.timeout(180)
def test_a_requested_domain_with_a_stray_node_is_refused_naming_it(tmp_path: Path) -> None:
    """Issue item 2: a stray plant on the domain; rpr-run refuses before it starts anything."""
    # The domain stays locked until the stray node is up: from then on its DDS ports keep other
    # allocations (which probe the ports) off the domain, and rpr-run may lock it.
    lease = run.allocate_domain(candidates=worker_domains())
    domain = lease.domain
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    stray = subprocess.Popen(
        [sys.executable, "-c", STRAY_PLANT], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert stray.stdout.readline() == "ready\n"  # its node exists
        lease.release()
        done = tool("rpr-run", "--scenario", "1", "--domain-id", domain, "--quiet", cwd=tmp_path)
        assert done.returncode == 2, done.stderr
        err = one_error_line(done, "rpr-run")
        assert f"ROS domain {domain} is in use outside rpr-run: node /plant" in err, err
        assert "publishes /joint_states" in err, err
    finally:
        lease.release()
        stray.kill()
        stray.wait()
        stray.stdout.close()


# --- item 3: disk full ---------------------------------------------------------------------------


class FullDisk(io.RawIOBase):
    """A raw file that takes ``room`` more bytes, then fails like a full disk (ENOSPC)."""

    def __init__(self, raw: io.RawIOBase, room: int) -> None:
        self.raw, self.room = raw, room

    def write(self, data) -> int:
        if self.room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        taken = self.raw.write(bytes(data)[: self.room])  # a short write first, as the kernel does
        self.room -= taken
        return taken

    def tell(self) -> int:
        return self.raw.tell()

    def seek(self, offset: int, whence: int = 0) -> int:
        return self.raw.seek(offset, whence)

    def truncate(self, size: int | None = None) -> int:
        return self.raw.truncate(size)

    def close(self) -> None:
        self.raw.close()


def messages_in(mcap: Path) -> tuple[int, bool]:
    """Messages in the complete records of an .mcap file, and whether it ends where a record does.

    The second walks the records by their length fields (opcode: 1 byte, length: 8), so a
    partial record at the end shows.
    """
    data = mcap.read_bytes()
    offset = 8  # the magic
    while offset + 9 <= len(data):
        offset += 9 + int.from_bytes(data[offset + 1 : offset + 9], "little")
    return messages_on_disk(mcap), offset == len(data)


@pytest.mark.parametrize("room", [3000, 150_000, 400_000])
def test_a_full_disk_cuts_the_file_back_to_its_last_complete_chunk(
    tmp_path: Path, room: int
) -> None:
    """The storage's file fills up at ``room`` bytes, inside a chunk or inside the summary."""
    series = simulate(load_scenario("5"), load_manipulator(), "zoh")
    writer = record.ChunkedWriter(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.set_custom_data("duration", "1.0")
    writer.set_custom_data("dt", "0.001")
    writer.open()
    storage = writer.storage
    storage.bio.raw = FullDisk(storage.bio.raw, room)
    qos = [record.offered_qos(STEP_QOS)]
    connections = {
        t: writer.add_connection(t, TOPIC_TYPES[t], typestore=TS, offered_qos_profiles=qos)
        for t in TOPIC_TYPES
    }
    with pytest.raises(OSError) as failure:
        for topic, ns, msg in run_messages(series, load_manipulator()):
            writer.write(connections[topic], ns, TS.serialize_cdr(msg, TOPIC_TYPES[topic]))
        writer.close()
    assert failure.value.errno == errno.ENOSPC
    writer.abort()
    mcap = tmp_path / "bag" / "bag.mcap"
    assert mcap.stat().st_size == storage.complete_end
    assert messages_in(mcap) == (storage.messages_on_disk, True)
    if storage.messages_on_disk:
        recorded = bagio.read_bag(tmp_path / "bag")
        assert not recorded.complete and recorded.expected_states == 1001
        assert sum(recorded.counts.values()) == storage.messages_on_disk


def test_a_full_disk_at_metadata_yaml_leaves_no_tmp_file(
    ros_context, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Near the limit the .mcap closes but metadata.yaml.tmp cannot be written."""
    from rclpy.parameter import Parameter

    bag = tmp_path / "bag"
    node = record.RecorderNode(
        context=ros_context, parameter_overrides=[Parameter("bag", value=str(bag))]
    )
    original = Path.write_text

    def full(self: Path, text: str, *args, **kwargs) -> int:
        if self.name == "metadata.yaml.tmp":
            original(self, text[:10])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return original(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    try:
        node.close()
    finally:
        node.destroy_node()
    assert node.failure == (
        f"the disk holding {bag} is full after 0 messages; the bag keeps them, "
        "without metadata.yaml"
    )
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap"]


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 100 kB tmpfs (root only): a bag on it fills it within the first second of a run."""
    with tmpfs(tmp_path / "small", "100k") as mount:
        yield mount


@pytest.mark.timeout(240)
def test_a_full_disk_during_a_run_is_one_line_and_leaves_a_readable_bag(
    small_disk: Path, tmp_path: Path, long_run_files: tuple[Path, Path]
) -> None:
    """Issue item 3 on a real tmpfs: the recorder stops, rpr-run stops the rest, exit code 1."""
    bag = small_disk / "bag"
    with long_run(tmp_path, long_run_files, bag) as started:
        assert started.proc.wait(timeout=180) == 1
        assert not any(alive(pid) for pid in started.nodes.values())
        last = started.lines()[-1]
    assert "Traceback" not in started.stderr.read_text()
    prefix = f"rpr-run: error: the recorder stopped early (exit code 3): the disk holding {bag} "
    assert last.startswith(prefix + "is full after "), last
    written = int(last[len(prefix + "is full after ") :].split()[0])
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap"]  # no metadata.yaml(.tmp)
    recorded = bagio.read_bag(bag)
    assert sum(recorded.counts.values()) == written > 0
    assert recorded.truncated and recorded.expected_states == 20001
    workdir = Path(last.rsplit("node logs and events in ", 1)[1].rstrip(")"))
    assert (workdir / "recorder.log").is_file()  # kept after a failure, and named


# --- item 4: truncated bags ----------------------------------------------------------------------


def killed_recorder_bag(tmp_path: Path) -> Path:
    """A bag whose recorder died: no metadata.yaml, its .mcap file cut in the middle."""
    bag = tmp_path / "killed"
    write_recorded_bag(bag)
    (bag / "metadata.yaml").unlink()
    mcap = bag / "killed.mcap"
    mcap.write_bytes(mcap.read_bytes()[:100_000])
    return bag


def bare_truncated_mcap(tmp_path: Path) -> Path:
    """``truncate -s 100000 x.mcap`` of a copy of a recorded .mcap file."""
    write_recorded_bag(tmp_path / "whole")
    copy = tmp_path / "x.mcap"
    copy.write_bytes((tmp_path / "whole" / "whole.mcap").read_bytes()[:100_000])
    return copy


def short_closed_bag(tmp_path: Path) -> Path:
    """A cleanly closed bag that holds 400 of the 1001 states its plant was to publish."""
    bag = tmp_path / "short"
    write_recorded_bag(bag, steps=400)
    return bag


@pytest.mark.parametrize("make", [killed_recorder_bag, bare_truncated_mcap, short_closed_bag])
def test_a_truncated_bag_is_reported_with_a_warning_and_refused_with_strict(
    tmp_path: Path, make
) -> None:
    """Issue item 4: steps found and expected in one warning line and the JSON; --strict: exit 1."""
    bag = make(tmp_path)
    found = len(bagio.read_bag(bag).series.t)  # the control steps the report counts (issue 20)
    assert 0 < found < 1001
    out = tmp_path / "report.json"
    done = tool("rpr-report", bag, "--json", out)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1, done.stderr
    cut = "" if make is short_closed_bag else " (its .mcap file ends early)"
    assert warnings[0].startswith(f"rpr-report: warning: {bag}: the bag is truncated{cut}: ")
    assert f": {found} of the 1001 control steps expected are recorded (up to t = " in warnings[0]
    assert warnings[0].endswith("; reporting the steps it holds")
    (entry,) = json.loads(out.read_text())["scenarios"]
    assert (entry["complete"], entry["steps"], entry["expected_steps"]) == (False, found, 1001)
    strict = tool("rpr-report", bag, "--strict", "--json", tmp_path / "strict.json")
    assert strict.returncode == 1
    assert f"{found} of the 1001 control steps expected" in one_error_line(strict, "rpr-report")
    assert not (tmp_path / "strict.json").exists()


def test_a_whole_bag_is_complete(tmp_path: Path) -> None:
    write_recorded_bag(tmp_path / "whole")
    recorded = bagio.read_bag(tmp_path / "whole")
    assert not recorded.truncated and recorded.truncation() == ""
    assert recorded.states == recorded.expected_states == 1001


# --- item 5: default bag names -------------------------------------------------------------------


def test_default_bag_names_of_runs_started_together_differ() -> None:
    names = {str(cli.default_bag_path("1", f"d{domain}")) for domain in (3, 4, 5)}
    assert len(names) == 3
    stamp = cli.default_bag_path("1", "d3").name.split("-")[1]
    assert len(stamp) == len("20260101T120000.123Z") and stamp.endswith("Z")


@pytest.mark.timeout(120)
def test_two_recorders_started_together_without_a_bag_name_both_record(
    ros_domain: int, tmp_path: Path
) -> None:
    """The recorder's default name carries its process id: two in the same second do not clash."""
    procs = [
        subprocess.Popen(
            [str(BIN / "rpr-record")],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    try:
        for proc in procs:
            assert "started" in proc.stdout.readline(), proc.stderr.read()
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        assert [proc.wait(timeout=60) for proc in procs] == [0, 0]
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()
            proc.stdout.close()
            proc.stderr.close()
    bags = sorted((tmp_path / "bags").iterdir())
    assert len(bags) == 2 and all((bag / "metadata.yaml").is_file() for bag in bags)


@pytest.mark.timeout(300)
def test_a_run_without_bag_name_leaves_no_temporary_directory(tmp_path: Path) -> None:
    """Default name ``bags/<scenario>-<UTC ms>-d<domain>``; rpr-run-* removed after success."""
    temp = tmp_path / "tmp"
    temp.mkdir()
    short = line_scenario_file(tmp_path / "short.yaml", "short", 0.2)
    domain = next_domain_id()
    done = tool(
        "rpr-run",
        "--scenarios",
        short,
        "--scenario",
        "short",
        "--quiet",
        "--domain-id",
        domain,
        cwd=tmp_path,
        env=dict(os.environ, TMPDIR=str(temp)),
    )
    assert done.returncode == 0, done.stderr
    (bag,) = (tmp_path / "bags").iterdir()
    assert bag.name.startswith("short-") and bag.name.endswith(f"Z-d{domain}")
    assert list(temp.iterdir()) == []


# --- item 6: figures of bags with the same folder name -------------------------------------------


def test_figure_names_are_unique_and_never_the_overlay() -> None:
    paths = [Path("a/run"), Path("b/run"), Path("c/overlay"), Path("a/run"), Path("x/y/run")]
    names = report_figure_names(paths)
    assert names == ["a-run", "b-run", "overlay-2", "a-run-2", "y-run"]


def report_figure_names(paths: list[Path]) -> list[str]:
    from rpr_analysis import report

    return report.figure_names(paths)


def test_plots_of_bags_with_the_same_folder_name_do_not_overwrite_each_other(
    tmp_path: Path,
) -> None:
    """Issue item 6: ``a/run`` and ``b/run``: two figures, each linked once."""
    for parent in ("a", "b"):
        (tmp_path / parent).mkdir()
        write_recorded_bag(tmp_path / parent / "run")
    plots, md = tmp_path / "plots", tmp_path / "report.md"
    done = tool(
        "rpr-report",
        tmp_path / "a" / "run",
        tmp_path / "b" / "run",
        "--plots",
        plots,
        "--markdown",
        md,
    )
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in plots.iterdir()) == ["a-run.png", "b-run.png", "overlay.png"]
    assert "wrote 3 figures" in done.stderr
    links = [line for line in md.read_text().splitlines() if line.startswith("![")]
    assert len(links) == len(set(links)) == 3


# --- item 13: one line instead of a traceback ----------------------------------------------------


@pytest.mark.parametrize("node", ["rpr-controller", "rpr-record"])
@pytest.mark.parametrize(
    "ros_args, message",
    [
        (["--bogus"], "unknown ROS argument(s) --bogus; after --ros-args give"),
        (["-p", "foo"], "invalid ROS arguments: Couldn't parse parameter override rule: '-p foo'"),
        (["--params-file", "/nonexistent.yaml"], "(Error opening YAML file); after --ros-args"),
    ],
)
def test_bad_ros_arguments_are_one_clean_line(node: str, ros_args: list[str], message: str) -> None:
    done = tool(node, "--ros-args", *ros_args)
    assert done.returncode == 2
    err = one_error_line(done, node)
    assert message in err and "/project/src" not in err and ".c:" not in err, err


@pytest.mark.timeout(120)
def test_bag_paths_that_cannot_be_created_are_refused(tmp_path: Path) -> None:
    afile = tmp_path / "file"
    afile.write_text("not a directory")
    done = tool("rpr-run", "--scenario", "1", "--bag", afile / "sub")
    assert done.returncode == 2
    assert f"{afile} is a file, not a directory" in one_error_line(done, "rpr-run")
    done = tool("rpr-run", "--scenario", "1", "--bag", afile / "deeper" / "sub")
    assert done.returncode == 2
    assert "cannot be created (Not a directory)" in one_error_line(done, "rpr-run")


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Iterator[Path]:
    """A read-only tmpfs (root only: permission bits do not stop root)."""
    mount = tmp_path / "ro"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=True)


def test_bags_and_outputs_on_a_read_only_mount_are_refused(
    read_only_dir: Path, tmp_path: Path
) -> None:
    done = tool("rpr-run", "--scenario", "1", "--bag", read_only_dir / "missing" / "bag")
    assert done.returncode == 2
    assert "cannot be created (Read-only file system)" in one_error_line(done, "rpr-run")
    done = tool("rpr-run", "--scenario", "1", "--bag", read_only_dir / "bag")
    assert done.returncode == 2
    assert f"directory {read_only_dir} is not writable" in one_error_line(done, "rpr-run")
    ok = tmp_path / "ok.json"
    done = tool("rpr-sim", "--scenario", "1", "--json", ok, "--plots", read_only_dir / "plots")
    assert done.returncode == 2 and "is not writable" in one_error_line(done, "rpr-sim")
    assert not ok.exists()


def test_every_output_is_checked_before_any_is_written(tmp_path: Path) -> None:
    ok, afile = tmp_path / "ok.json", tmp_path / "file"
    afile.write_text("")
    done = tool("rpr-sim", "--scenario", "1", "--json", ok, "--plots", afile)
    assert done.returncode == 2
    assert f"--plots {afile}: is a file, not a directory" in one_error_line(done, "rpr-sim")
    assert not ok.exists()
    missing = tmp_path / "nonexistent" / "dir" / "x.json"
    for prog, args in [
        ("rpr-sim", ["--scenario", "1", "--json", missing]),
        ("rpr-sim", ["--sweep", "omega0=30,40", "--json", missing]),
        (
            "rpr-report",
            [config_dir().parent / "bags" / "reference" / "scenario-5", "--json", missing],
        ),
    ]:
        done = tool(prog, *args)
        assert done.returncode == 2
        assert f"directory {missing.parent} does not exist" in one_error_line(done, prog)
    assert not (tmp_path / "nonexistent").exists()


def test_metadata_yaml_that_is_not_utf8_is_one_line(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_recorded_bag(bag)
    meta = bag / "metadata.yaml"
    meta.write_bytes(meta.read_bytes().replace(b"custom_data", b"custom_\xff\xfe", 1))
    for prog in ("rpr-report", "rpr-replay"):
        done = tool(prog, bag)
        assert done.returncode == 2
        assert f"{meta}: is not UTF-8 text" in one_error_line(done, prog)


def test_replay_rates_outside_the_range_are_refused(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    write_recorded_bag(bag, steps=10)
    for rate in ("1e-300", "1e9"):
        done = tool("rpr-replay", bag, "--rate", rate)
        assert done.returncode == 2
        assert "is outside the accepted range [0.001, 1e+06]" in one_error_line(done, "rpr-replay")


@pytest.mark.parametrize("timeout", ["0", "-5", "nan", "inf"])
def test_run_timeouts_that_are_not_positive_and_finite_are_refused(timeout: str) -> None:
    done = tool("rpr-run", "--scenario", "1", "--timeout", timeout)
    assert done.returncode == 2
    assert "must be a finite number of seconds > 0" in one_error_line(done, "rpr-run")


def test_omega0_as_text_is_not_a_number(tmp_path: Path) -> None:
    data = read_yaml(config_dir() / "scenarios.yaml")
    data["defaults"]["controller"]["omega0"] = "30"
    bad = tmp_path / "scenarios.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"controller.omega0='30' must be a finite number"):
        load_scenarios(bad)


def test_sweep_accepts_what_scenarios_accept() -> None:
    assert sweep.parse_axis("omega0=1e4") == ("omega0", [1e4])
    with pytest.raises(sweep.SweepError, match=r"outside the accepted range \(0, 10000\]"):
        sweep.parse_axis("omega0=10001")


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    "prog, args", [("rpr-run", ["--scenario", "1"]), ("rpr-sim", ["--scenario", "1", "--quiet"])]
)
def test_ctrl_c_while_starting_is_one_line(tmp_path: Path, prog: str, args: list[str]) -> None:
    """SIGINT while the scenario file is being read (the imports are done): one line, exit 130.

    The scenario file is a FIFO: once the tool has opened it, the test writes
    half of it and the tool waits in its read for the rest when the signal comes.
    """
    fifo = tmp_path / "scenarios.yaml"
    os.mkfifo(fifo)
    text = (config_dir() / "scenarios.yaml").read_bytes()
    proc = subprocess.Popen(
        [str(BIN / prog), "--scenarios-file", str(fifo), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    try:
        writer = os.open(fifo, os.O_WRONLY)  # returns once the tool opened it for reading
        os.write(writer, text[: len(text) // 2])
        time.sleep(0.5)  # the tool is in its read
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        os.close(writer)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1].startswith(f"{prog}: error: interrupted"), err
