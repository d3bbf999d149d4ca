"""``python -m rpr_interfaces.domain_probe [TOPIC ...]``: who is on this ROS domain already.

``rpr-run`` runs it when the DDS ports of the domain it was asked for are
bound by someone (:mod:`rpr_analysis.run` imports no rclpy), to name them.
It joins the domain of its environment (``ROS_DOMAIN_ID``,
``ROS_AUTOMATIC_DISCOVERY_RANGE``) as a node with no publisher and no
subscription, watches the ROS graph until it has seen a node and the graph
stayed the same for :data:`SETTLE_TIME`, or for :data:`DISCOVERY_TIME` at
most, and prints one ``finished`` event (:mod:`rpr_interfaces.contract`)
with ``nodes`` (the full names of the other nodes) and ``endpoints`` (one
``{"node", "kind", "topic"}`` per publisher or subscription of another
participant on one of the topics given; ``kind`` is ``publisher`` or
``subscription``).

Exit codes: :data:`~rpr_interfaces.contract.EXIT_OK` once the event is
printed, :data:`~rpr_interfaces.contract.EXIT_FAILURE` if rclpy cannot join
the domain (an ``error`` event says why).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from rpr_interfaces.contract import EVENT_ERROR, EVENT_FINISHED, EXIT_FAILURE, EXIT_OK
from rpr_interfaces.node_kit import emit_event

__all__ = ["DISCOVERY_TIME", "NODE_NAME", "SETTLE_TIME", "main", "survey"]

NODE_NAME = "rpr_domain_probe"

DISCOVERY_TIME = 4.0
"""Longest watch [s]: a Fast DDS participant that misses the probe's announcements is
heard at its next periodic one, every 3 s by default (see docs/performance.md)."""

SETTLE_TIME = 0.5
"""Once a node is seen, the watch ends when the graph stayed the same this long [s]."""

POLL_PERIOD = 0.05
"""Period [s] of the graph queries while watching."""


def _full_name(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def survey(node: Node, topics: Sequence[str]) -> tuple[list[str], list[dict[str, str]]]:
    """The other nodes on ``node``'s domain and their endpoints on ``topics``, as seen now.

    Returns (node names, endpoints), both sorted; ``node`` itself is left out.
    """
    own = node.get_fully_qualified_name()
    nodes = {_full_name(ns, name) for name, ns in node.get_node_names_and_namespaces()}
    endpoints = set()
    for topic in topics:
        for kind, infos in (
            ("publisher", node.get_publishers_info_by_topic(topic)),
            ("subscription", node.get_subscriptions_info_by_topic(topic)),
        ):
            for info in infos:
                endpoints.add((_full_name(info.node_namespace, info.node_name), kind, topic))
    return sorted(nodes - {own}), [
        {"node": name, "kind": kind, "topic": topic}
        for name, kind, topic in sorted(endpoints)
        if name != own
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Watch the graph, print the finished event; ``argv``: the topics to look at."""
    topics = list(sys.argv[1:] if argv is None else argv)
    context = rclpy.Context()
    try:
        rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = Node(NODE_NAME, context=context, start_parameter_services=False)
    except RuntimeError as exc:  # RCLError: e.g. a ROS_DOMAIN_ID that rcl refuses
        context.try_shutdown()
        emit_event(EVENT_ERROR, NODE_NAME, code=EXIT_FAILURE, message=str(exc).splitlines()[0])
        return EXIT_FAILURE
    try:
        start = time.monotonic()
        seen, changed = survey(node, topics), start
        while time.monotonic() - start < DISCOVERY_TIME:
            # the graph is kept up to date by the middleware's own threads: no spinning needed
            time.sleep(POLL_PERIOD)
            now, latest = time.monotonic(), survey(node, topics)
            if latest != seen:
                seen, changed = latest, now
            elif seen[0] and now - changed >= SETTLE_TIME:
                break
    finally:
        node.destroy_node()
        context.try_shutdown()
    nodes, endpoints = seen
    emit_event(
        EVENT_FINISHED,
        NODE_NAME,
        code=EXIT_OK,
        message=f"{len(nodes)} other node(s), {len(endpoints)} endpoint(s) on the topics",
        nodes=nodes,
        endpoints=endpoints,
    )
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
