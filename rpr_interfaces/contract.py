"""The wire contract of the system beyond topic names: names, diagnostic keys, events, exit codes.

Everything a writer and a reader must agree on is defined here once: the
nodes write with these definitions and the tools (``rpr-run``, the bag
reader, the reports) read with them.  Pure standard library, so that tools
that never talk to ROS import it without rclpy.

Events are how a node tells the program that started it what it is doing:
one JSON object per line on the node's standard output (its log goes to
standard error).  Every event has ``event`` (its kind), ``node`` and
``wall_time`` [s since the epoch], plus the fields :data:`EVENT_FIELDS`
requires for its kind:

* ``started`` -- the node is up; the plant adds ``mode``, ``steps``, ``dt``, the
  controller ``parameters`` (every parameter's value, name -> value);
* ``progress`` -- the plant's simulated time ``sim_time`` of ``duration`` [s];
* ``matched`` -- the recorder matched the first publisher on ``topic``;
* ``finished`` -- the node's work is over: ``code`` (its exit code),
  ``message``, and figures of its own (the plant: ``steps`` published,
  ``wall`` [s], the incident counters, ``sent``: topic -> messages published);
* ``error`` -- the node failed or refused to start: ``code``, ``message``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ACTUATED_JOINT_NAMES",
    "CONTROLLER_INPUT_STATUS",
    "CONTROLLER_NODE",
    "CONTROLLER_STATUS",
    "EFFORT_NAMES",
    "ERROR",
    "EVENT_ERROR",
    "EVENT_FIELDS",
    "EVENT_FINISHED",
    "EVENT_MATCHED",
    "EVENT_PROGRESS",
    "EVENT_STARTED",
    "EXIT_FAILURE",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_USAGE",
    "JOINT_NAMES",
    "MODE_NAMES",
    "OK",
    "PLANT_STATUS",
    "STALE",
    "WARN",
    "ContractError",
    "ControllerStatus",
    "Event",
    "PlantStatus",
    "format_event",
    "parse_event",
]

JOINT_NAMES: tuple[str, ...] = ("theta1", "zeta1", "theta2", "zeta2", "theta3")
"""Names of the joints of q, in the model's order (rad, m, rad, m, rad)."""

ACTUATED_JOINT_NAMES: tuple[str, ...] = ("theta1", "zeta1", "zeta2")
"""The actuated joints, in the order of the efforts."""

EFFORT_NAMES: tuple[str, ...] = ("T1", "F1", "F2")
"""The efforts on the actuated joints [N.m, N, N]."""

OK, WARN, ERROR, STALE = b"\x00", b"\x01", b"\x02", b"\x03"
"""diagnostic_msgs/DiagnosticStatus levels (one byte each)."""

CONTROLLER_NODE = "controller"
"""The controller node's name; ``/controller`` in its /parameter_events."""

PLANT_STATUS = "plant"
"""Name of the plant's DiagnosticStatus."""
CONTROLLER_STATUS = "controller"
"""Name of the controller's DiagnosticStatus for every state it answered."""
CONTROLLER_INPUT_STATUS = "controller/input"
"""Name of the controller's DiagnosticStatus for a state it rejected; apart from
CONTROLLER_STATUS, so that a reader keyed on answered states' stamps never sees two
statuses for one stamp."""

MODE_NAMES: dict[int, str] = {0: "regular", 1: "modified", 2: "blended"}
"""The control law's mode on the wire (the controller status's ``mode`` value and message):
the regular law (Eq. 4.171) alone, the modified law (Eq. 4.224) alone, or the two blended in
the band above the neighbourhood (``blend_width`` > 0)."""

EXIT_OK, EXIT_USAGE, EXIT_FAILURE, EXIT_INTERRUPTED = 0, 2, 3, 130
"""Exit codes of every node: done what it was started for (the plant's run complete, the
bag closed, the replay played, the controller stopped on request); a usage or parameter
error, nothing started; started but failed (a timeout, a lost peer, a full disk);
interrupted by SIGINT / SIGTERM before its work was done."""


class ContractError(ValueError):
    """Data that does not follow the contract; the text names what is wrong."""


@dataclass(frozen=True)
class ControllerStatus:
    """The values of the controller's status for one answered state.

    mode: a key of :data:`MODE_NAMES`; singularity_distance [rad]; saturated:
    one flag per effort of :data:`EFFORT_NAMES`; demanded: the efforts before
    saturation [N.m, N, N]; nonfinite_count: law evaluations so far that gave
    no finite effort.
    """

    mode: int
    singularity_distance: float
    saturated: tuple[bool, bool, bool]
    demanded: tuple[float, float, float]
    nonfinite_count: int

    def values(self) -> dict[str, str]:
        """The key-value pairs of the DiagnosticStatus."""
        return {
            "mode": str(self.mode),
            "singularity_distance": repr(float(self.singularity_distance)),
            "saturated": ",".join(n for n, s in zip(EFFORT_NAMES, self.saturated) if s),
            "demanded": ",".join(repr(float(v)) for v in self.demanded),
            "nonfinite_count": str(self.nonfinite_count),
        }

    @classmethod
    def from_values(cls, values: Mapping[str, str]) -> ControllerStatus:
        """Read the key-value pairs back; ContractError naming a missing or unreadable value."""
        try:
            saturated = [name for name in values["saturated"].split(",") if name]
            demanded = tuple(float(v) for v in values["demanded"].split(","))
            mode = int(values["mode"])
            distance = float(values["singularity_distance"])
            nonfinite = int(values["nonfinite_count"])
        except KeyError as exc:
            raise ContractError(f"has no value {exc}") from None
        except ValueError as exc:
            raise ContractError(f"holds a value that is not a number ({exc})") from None
        if unknown := sorted(set(saturated) - set(EFFORT_NAMES)):
            raise ContractError(
                f"names unknown actuators {unknown} as saturated, expected some of "
                f"{', '.join(EFFORT_NAMES)}"
            )
        if len(demanded) != len(EFFORT_NAMES):
            raise ContractError(
                f"has {len(demanded)} demanded efforts, expected {len(EFFORT_NAMES)}"
            )
        if mode not in MODE_NAMES:
            raise ContractError(f"has mode {mode}, expected one of {sorted(MODE_NAMES)}")
        return cls(mode, distance, tuple(n in saturated for n in EFFORT_NAMES), demanded, nonfinite)


@dataclass(frozen=True)
class PlantStatus:
    """The values of the plant's status: its mode (lockstep | realtime), the step and the counters.

    last_timeout_latency [s] is nan before any command timeout.
    """

    mode: str
    step: int
    sim_time: float
    rejected_commands: int
    late_commands: int
    missing_commands: int
    timeouts: int
    timeout_policy: str
    last_timeout_latency: float

    def values(self) -> dict[str, str]:
        """The key-value pairs of the DiagnosticStatus."""
        return {
            "mode": self.mode,
            "step": str(self.step),
            "sim_time": repr(self.sim_time),
            "rejected_commands": str(self.rejected_commands),
            "late_commands": str(self.late_commands),
            "missing_commands": str(self.missing_commands),
            "timeouts": str(self.timeouts),
            "timeout_policy": self.timeout_policy,
            "last_timeout_latency": repr(self.last_timeout_latency),
        }


EVENT_STARTED, EVENT_PROGRESS, EVENT_MATCHED, EVENT_FINISHED, EVENT_ERROR = (
    "started",
    "progress",
    "matched",
    "finished",
    "error",
)

EVENT_FIELDS: dict[str, tuple[str, ...]] = {
    EVENT_STARTED: (),
    EVENT_PROGRESS: ("sim_time", "duration"),
    EVENT_MATCHED: ("topic",),
    EVENT_FINISHED: ("code", "message"),
    EVENT_ERROR: ("code", "message"),
}
"""Event kind -> the fields it must carry besides ``event``, ``node`` and ``wall_time``."""


@dataclass(frozen=True)
class Event:
    """One event of a node: its kind, the node's name, when [s since the epoch], its fields."""

    kind: str
    node: str
    wall_time: float
    fields: dict[str, Any]

    def __getitem__(self, name: str) -> Any:
        return self.fields[name]

    def get(self, name: str, default: Any = None) -> Any:
        """A field, or ``default`` if the event has none of that name."""
        return self.fields.get(name, default)


def _plain(value: Any) -> Any:
    """A JSON-able value: non-finite floats become None (JSON has no nan)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def format_event(kind: str, node: str, **fields: Any) -> str:
    """One event as a JSON line (no newline); ContractError for a bad kind or a missing field."""
    if kind not in EVENT_FIELDS:
        raise ContractError(f"event kind {kind!r} is not one of {', '.join(EVENT_FIELDS)}")
    if missing := [f for f in EVENT_FIELDS[kind] if f not in fields]:
        raise ContractError(f"a {kind} event needs the fields {', '.join(missing)}")
    return json.dumps(
        {"event": kind, "node": node, "wall_time": time.time(), **_plain(fields)}, allow_nan=False
    )


def parse_event(line: str) -> Event | None:
    """The event of one output line; None for a line that is no event.

    A line is an event if it is a JSON object with ``event``.

    ContractError for an event of an unknown kind or without its fields.
    """
    text = line.strip()
    if not text.startswith("{"):
        return None
    try:
        data = json.loads(text)
    except ValueError:
        return None
    if not isinstance(data, dict) or "event" not in data:
        return None
    kind, node = data.pop("event"), data.pop("node", None)
    wall_time = data.pop("wall_time", None)
    if (
        kind not in EVENT_FIELDS
        or not isinstance(node, str)
        or not isinstance(wall_time, (int, float))
    ):
        raise ContractError(f"malformed event line {text[:120]!r}")
    if missing := [f for f in EVENT_FIELDS[kind] if f not in data]:
        raise ContractError(f"the {kind} event of {node} lacks {', '.join(missing)}")
    return Event(kind, node, float(wall_time), data)
