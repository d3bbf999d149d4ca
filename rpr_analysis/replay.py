"""``rpr-replay``: republishes a recorded bag with its timing, like ``ros2 bag play``.

Every message is published as the CDR bytes the bag holds, on its topic,
with the QoS its publishers offered when it was recorded (read from the
bag; reliable, keep-last 1000 where the bag records none that can be used).
The schedule is absolute: the message logged at t is published at
``t_start + (t - t_first) / rate`` of wall time, messages with the same log
time back to back.  All messages are read before the first is published;
after the last one, the replay waits (a few seconds at most) until reliable
subscribers have acknowledged everything, so that nothing is lost at the end.

``--clock`` publishes rosgraph_msgs/Clock on /clock, one message carrying
each distinct log time just before the messages logged at that time.  The
rule applies to the topics being replayed: when they include the bag's own
/clock, that one is replayed and ``--clock`` adds nothing; when /clock is
left out by ``--topics`` (or the bag has none), ``--clock`` publishes it.

A corrupted bag (a chunk of its .mcap file cannot be read,
:attr:`~rpr_analysis.bagio.RawBag.corruption`) is replayed once, up to the
bad chunk, even with ``--loop``; then one error line names it and the exit
code is 3 (started but failed).

Events on standard output (:mod:`rpr_interfaces.contract`): ``started``
(``messages``, ``topics``) and ``finished`` (``passes``, ``wall`` [s]).  Exit
codes: 0 once the bag is replayed (with ``--loop``: once stopped by Ctrl-C /
SIGTERM), 2 for a bad argument or bag, 3 once a corrupted bag is replayed up
to its bad chunk, 130 for a replay stopped before its end.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import rclpy
from rclpy.duration import Duration
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import Qos, QosTime

from rpr_analysis.bagio import BagError, RawBag, read_raw_messages
from rpr_analysis.cli import Progress, fail
from rpr_analysis.record import message_class
from rpr_interfaces.cdr import clock_cdr
from rpr_interfaces.contract import (
    EVENT_FINISHED,
    EVENT_STARTED,
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
)
from rpr_interfaces.node_kit import EXIT_CODES_HELP, emit_event, node_main
from rpr_interfaces.qos import STEP_QOS
from rpr_interfaces.topics import TOPIC_CLOCK, TOPIC_TYPES

__all__ = [
    "ReplayError",
    "ReplayNode",
    "ReplayPlan",
    "build_parser",
    "main",
    "make_plan",
    "play",
    "replay",
    "replay_qos",
    "resolve_types",
]

PROG = "rpr-replay"
NODE_NAME = "rpr_replay"

SUBSCRIBER_WAIT = 10.0
"""Longest wait for ``--wait-for-subscribers`` [s]."""

ACK_WAIT = 5.0
"""Longest wait, after the last message, for reliable subscribers to acknowledge all [s]."""

RATE_RANGE = (1e-3, 1e6)
"""The accepted --rate: far slower, the waits of a long bag outgrow what a sleep takes (1e-300
overflowed it); far faster, every message goes out at once anyway."""


class ReplayError(ValueError):
    """The bag cannot be replayed as asked; the text says why."""


def _duration(value: QosTime) -> Duration:
    return Duration(seconds=value.sec, nanoseconds=value.nsec)


def _profile(qos: Qos) -> QoSProfile | None:
    """The rclpy profile of one recorded offered QoS; None if one of its policies is unknown."""
    policies = (qos.history, qos.reliability, qos.durability, qos.liveliness)
    if any(policy.name == "UNKNOWN" for policy in policies):
        return None
    try:
        return QoSProfile(
            history=HistoryPolicy[qos.history.name],
            depth=qos.depth,
            reliability=ReliabilityPolicy[qos.reliability.name],
            durability=DurabilityPolicy[qos.durability.name],
            deadline=_duration(qos.deadline),
            lifespan=_duration(qos.lifespan),
            liveliness=LivelinessPolicy[qos.liveliness.name],
            liveliness_lease_duration=_duration(qos.liveliness_lease_duration),
            avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
        )
    except (KeyError, ValueError, TypeError):
        return None


def replay_qos(offered: Sequence[Qos]) -> QoSProfile | None:
    """The QoS to republish a topic with, from the profiles its publishers offered.

    One profile (or several equal ones): that profile.  Different ones: like
    rosbag2's player, a profile every recorded subscriber could have matched
    (reliable only if all were, transient-local only if all were, keep-last
    with the deepest depth).  None if there is none or one cannot be used.
    """
    profiles = [_profile(qos) for qos in offered]
    if not profiles or None in profiles:
        return None
    if all(p == profiles[0] for p in profiles):
        return profiles[0]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(p.depth for p in profiles),
        reliability=(
            ReliabilityPolicy.RELIABLE
            if all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
            else ReliabilityPolicy.BEST_EFFORT
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL
            if all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
            else DurabilityPolicy.VOLATILE
        ),
    )


@dataclass
class ReplayPlan:
    """What one pass publishes.

    topics: topic -> (message type, QoS); events: (log time - first log time
    [ns], topic, CDR bytes) in publishing order; duration_ns: last - first log
    time; notices: what the user should be told once before it starts;
    failure: why the replay fails once its one pass is done (the bag's
    corruption), None if it does not.
    """

    topics: dict[str, tuple[str, QoSProfile]]
    events: list[tuple[int, str, bytes]]
    duration_ns: int
    notices: list[str] = field(default_factory=list)
    failure: str | None = None


def make_plan(bag: RawBag, name: str, topics: Sequence[str] | None, clock: bool) -> ReplayPlan:
    """The replay of ``bag`` (called ``name`` in messages): its topics, or only ``topics``.

    Raises
    ------
    ReplayError
        The bag has no complete message, or a requested topic has no messages in it.
    """
    if not bag.messages:
        raise ReplayError(f"{name}: holds no complete message to replay")
    available = {m.topic: (m.msgtype, m.offered_qos) for m in bag.messages}
    for topic in topics or ():
        if topic not in available:
            raise ReplayError(
                f"topic {topic!r} has no messages in {name}; its topics are "
                f"{', '.join(sorted(available))}"
            )
    chosen = set(topics) if topics else set(available)
    messages = [m for m in bag.messages if m.topic in chosen]
    plan = ReplayPlan({}, [], messages[-1].log_time_ns - messages[0].log_time_ns)
    fallback = []
    for topic in sorted(chosen):
        msgtype, offered = available[topic]
        qos = replay_qos(offered)
        if qos is None:
            fallback.append(topic)
        plan.topics[topic] = (msgtype, qos or STEP_QOS)
    if fallback:
        plan.notices.append(
            f"no usable recorded QoS for {', '.join(fallback)}; publishing reliable, keep-last 1000"
        )
    if bag.corruption is not None:
        plan.failure = f"{bag.corruption}; replayed the {len(messages)} messages before it"
    elif not bag.complete:
        plan.notices.append(
            f"{name}: its .mcap file ends early; only the "
            f"{len(bag.messages)} messages of its complete chunks are there to replay"
        )
    if clock and TOPIC_CLOCK in chosen:
        plan.notices.append(f"the bag's {TOPIC_CLOCK} is replayed; --clock publishes no other")
    generate_clock = clock and TOPIC_CLOCK not in chosen
    if generate_clock:
        plan.topics[TOPIC_CLOCK] = (TOPIC_TYPES[TOPIC_CLOCK], STEP_QOS)
    first, previous = messages[0].log_time_ns, None
    for m in messages:
        if generate_clock and m.log_time_ns != previous:
            plan.events.append((m.log_time_ns - first, TOPIC_CLOCK, clock_cdr(m.log_time_ns)))
        previous = m.log_time_ns
        plan.events.append((m.log_time_ns - first, m.topic, m.data))
    return plan


def resolve_types(plan: ReplayPlan) -> dict[str, tuple[type, QoSProfile]]:
    """Topic -> (message class, QoS); ReplayError for a type that is not installed."""
    resolved = {}
    for topic, (msgtype, qos) in plan.topics.items():
        try:
            resolved[topic] = (message_class(msgtype), qos)
        except (ImportError, AttributeError, ValueError):
            raise ReplayError(
                f"message type {msgtype!r} of {topic} is not installed here"
            ) from None
    return resolved


class ReplayNode(Node):
    """One publisher per replayed topic (node name ``rpr_replay``); no parameters of its own.

    ``topics``: topic -> (message class, QoS).
    """

    def __init__(
        self,
        topics: dict[str, tuple[type, QoSProfile]],
        *,
        context: rclpy.Context | None = None,
        parameter_overrides: list[Parameter] | None = None,
    ) -> None:
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.pubs = {
            topic: self.create_publisher(cls, topic, qos) for topic, (cls, qos) in topics.items()
        }

    def unmatched(self, count: int) -> list[str]:
        """The topics with fewer than ``count`` matched subscriptions."""
        return [topic for topic, pub in self.pubs.items() if pub.get_subscription_count() < count]

    def wait_for_subscribers(self, count: int, timeout: float = SUBSCRIBER_WAIT) -> list[str]:
        """Wait (at most ``timeout`` s) until every topic has ``count`` subscriptions.

        Returns the topics that still have fewer.
        """
        deadline = time.monotonic() + timeout
        while (short := self.unmatched(count)) and time.monotonic() < deadline:
            time.sleep(0.02)
        return short

    def wait_for_acks(self, timeout: float = ACK_WAIT) -> bool:
        """Wait (at most ``timeout`` s in all) until reliable subscribers acknowledged all."""
        deadline = time.monotonic() + timeout
        return all(
            pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
            for pub in self.pubs.values()
        )

    def schedule(
        self, plan: ReplayPlan, rate: float
    ) -> list[tuple[float, Callable[[bytes], None], bytes]]:
        """(wall seconds after the start of a pass, publish function, bytes) of every event."""
        return [
            (ns * 1e-9 / rate, self.pubs[topic].publish, data) for ns, topic, data in plan.events
        ]


def play(
    schedule: list[tuple[float, Callable[[bytes], None], bytes]],
    rate: float,
    progress: Progress,
    pass_number: int,
    loop: bool,
) -> None:
    """One pass: sleep to each event's absolute target time and publish; equal times back to back.

    The progress line shows the pass too if ``loop``.
    """
    perf_counter, sleep = time.perf_counter, time.sleep
    start = perf_counter()
    current = -1.0
    for offset, publish, data in schedule:
        if offset != current:
            current = offset
            now = perf_counter()
            if progress.due(now):
                progress.show(now, offset * rate, f"pass {pass_number}" if loop else "")
            delay = start + offset - now
            if delay > 0:
                sleep(delay)
        publish(data)


def build_parser() -> argparse.ArgumentParser:
    """The ``rpr-replay`` command line."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Republish a recorded rosbag2 (MCAP) bag on its topics with its recorded "
        "timing and QoS, like ros2 bag play. Stop with Ctrl-C or SIGTERM. The ROS domain is "
        "the environment's ROS_DOMAIN_ID.",
        epilog=EXIT_CODES_HELP + " With --loop, Ctrl-C / SIGTERM ends the work: 0.",
    )
    parser.add_argument("bag", metavar="BAG", help="bag directory (or .mcap file)")
    parser.add_argument(
        "--rate",
        type=float,
        default=1.0,
        metavar="R",
        help=f"playback speed: recorded time / wall time (in [{RATE_RANGE[0]:g}, "
        f"{RATE_RANGE[1]:g}], default 1)",
    )
    parser.add_argument("--loop", action="store_true", help="replay again and again until stopped")
    parser.add_argument("--topics", nargs="+", metavar="T", help="replay only these topics")
    parser.add_argument(
        "--clock",
        action="store_true",
        help="publish /clock (rosgraph_msgs/Clock) from the log times, one per distinct "
        "log time, unless the replayed topics include the bag's own /clock",
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=int,
        default=0,
        metavar="N",
        help=f"before starting, wait (at most {SUBSCRIBER_WAIT:g} s) until every replayed "
        "topic has N subscribers (default 0: start at once)",
    )
    return parser


def _note(message: str) -> None:
    print(f"{PROG}: {message}", file=sys.stderr)


def replay(node: ReplayNode, executor: Executor, plan: ReplayPlan, args: argparse.Namespace) -> int:
    """Publish the plan once, or again and again with ``--loop``; say how it went at the end.

    Returns EXIT_OK once the bag is replayed (and acknowledged, a few seconds
    at most) or, with ``--loop``, stopped by Ctrl-C / SIGTERM; a replay
    stopped before its end returns EXIT_INTERRUPTED, a plan with a
    ``failure`` (a corrupted bag) EXIT_FAILURE after its one pass and the
    error line.  The replay publishes from this thread and needs no
    spinning (``executor`` is unused).
    """
    emit_event(EVENT_STARTED, NODE_NAME, messages=len(plan.events), topics=sorted(plan.topics))
    if args.wait_for_subscribers > 0 and (
        short := node.wait_for_subscribers(args.wait_for_subscribers)
    ):
        _note(
            f"fewer than {args.wait_for_subscribers} subscribers on {', '.join(short)} after "
            f"{SUBSCRIBER_WAIT:g} s; starting anyway"
        )
    schedule = node.schedule(plan, args.rate)
    progress = Progress("replay", plan.duration_ns * 1e-9)
    passes, started = 0, time.perf_counter()
    try:
        while passes == 0 or (args.loop and plan.failure is None):
            passes += 1
            play(schedule, args.rate, progress, passes, args.loop)
        progress.show(time.perf_counter(), progress.duration, f"pass {passes}" if args.loop else "")
    except KeyboardInterrupt:
        code = EXIT_OK if args.loop else EXIT_INTERRUPTED
        wall = time.perf_counter() - started
        message = f"stopped in pass {passes} after {wall:.2f} s wall"
    else:
        code = EXIT_OK
        wall = time.perf_counter() - started
        topics = f"{len(plan.topics)} topic{'s' if len(plan.topics) != 1 else ''}"
        message = f"replayed {len(plan.events)} messages on {topics} in {wall:.2f} s wall"
    finally:
        progress.close()
    _note(message)
    if code == EXIT_OK and not args.loop and not node.wait_for_acks():
        _note(
            f"not every message was acknowledged by the reliable subscribers within {ACK_WAIT:g} s"
        )
    if code == EXIT_OK and plan.failure is not None:
        code = fail(PROG, plan.failure, EXIT_FAILURE)
    emit_event(EVENT_FINISHED, NODE_NAME, code=code, message=message, passes=passes, wall=wall)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rpr-replay``; ``argv`` without the program name; returns the exit code.

    Ctrl-C and SIGTERM stop the replay (KeyboardInterrupt in this thread).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.default_int_handler)
    low, high = RATE_RANGE
    if not (math.isfinite(args.rate) and args.rate > 0):
        return fail(PROG, f"--rate={args.rate!r} must be a finite number > 0", EXIT_USAGE)
    if not low <= args.rate <= high:
        message = f"--rate={args.rate!r} is outside the accepted range [{low:g}, {high:g}]"
        return fail(PROG, message, EXIT_USAGE)
    if args.wait_for_subscribers < 0:
        message = f"--wait-for-subscribers={args.wait_for_subscribers} must be >= 0"
        return fail(PROG, message, EXIT_USAGE)
    try:
        plan = make_plan(read_raw_messages(args.bag), args.bag, args.topics, args.clock)
        types = resolve_types(plan)
    except (BagError, ReplayError) as exc:
        return fail(PROG, str(exc), EXIT_USAGE)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    for notice in plan.notices:
        _note(notice)
    return node_main(
        [PROG],  # the arguments are parsed above; the replay takes no ROS arguments
        prog=PROG,
        node_name=NODE_NAME,
        description=parser.description,
        epilog="",
        make_node=partial(ReplayNode, types),
        run=partial(replay, plan=plan, args=args),
        handle_signals=False,
    )


if __name__ == "__main__":
    sys.exit(main())
