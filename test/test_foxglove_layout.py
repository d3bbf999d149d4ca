"""config/foxglove-layout.json: the Foxglove layout names only what the reference bag holds.

Reference: the bag itself (bags/reference/scenario-5, recorded by rpr-run),
read with rosbags; the layout is checked against the structure of
Foxglove's "Import from file" format (configById, layout, globalVariables,
userNodes, playbackConfig; panels named "Type!id", a layout tree of
first/second splits over those names) and its message-path syntax
(/topic.field.field[index]).
"""

from __future__ import annotations

import json
import re
from numbers import Real
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from rpr_interfaces.topics import (
    FRAME_ID,
    PACKAGE,
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_PLATFORM_MARKERS,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
)

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = json.loads((ROOT / "config" / "foxglove-layout.json").read_text())
REFERENCE = ROOT / "bags" / "reference" / "scenario-5"
PATH = re.compile(
    r"^(?P<topic>(/[A-Za-z0-9_]+)+)(?P<fields>(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?)+)$"
)


@pytest.fixture(scope="module")
def first_messages() -> dict[str, object]:
    """The first message of every topic of the reference bag, deserialised."""
    first: dict[str, object] = {}
    with AnyReader([REFERENCE]) as reader:
        for connection, _, data in reader.messages():
            if connection.topic not in first:
                first[connection.topic] = reader.deserialize(data, connection.msgtype)
    return first


def panels(tree: object) -> list[str]:
    """The panel ids of a layout tree, left to right."""
    if isinstance(tree, str):
        return [tree]
    assert set(tree) <= {"direction", "first", "second", "splitPercentage"}
    assert tree["direction"] in ("row", "column")
    return panels(tree["first"]) + panels(tree["second"])


def resolve(message: object, fields: str) -> object:
    """The value at a Foxglove message path's fields (".a.b[2]") of a message."""
    value = message
    for name, index in re.findall(r"\.([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?", fields):
        value = getattr(value, name)
        if index:
            value = value[int(index)]
    return value


def test_layout_has_the_import_format_and_every_panel_is_configured() -> None:
    assert set(LAYOUT) == {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    shown = panels(LAYOUT["layout"])
    assert sorted(shown) == sorted(LAYOUT["configById"]) and len(set(shown)) == len(shown)
    kinds = {panel.split("!")[0] for panel in shown}
    assert {"3D", "Plot", "DiagnosticSummary", "DiagnosticStatusPanel"} <= kinds


def test_the_3d_panel_follows_base_link_with_both_marker_topics(first_messages) -> None:
    (scene,) = [c for p, c in LAYOUT["configById"].items() if p.startswith("3D!")]
    assert scene["followTf"] == FRAME_ID == "base_link"
    shown = {topic for topic, options in scene["topics"].items() if options["visible"]}
    assert shown == {TOPIC_PLATFORM_MARKERS, TOPIC_CONTROLLER_MARKERS}
    for topic in shown:
        assert {m.header.frame_id for m in first_messages[topic].markers} == {FRAME_ID}
    assert {layer["frameId"] for layer in scene["layers"].values()} == {FRAME_ID}


def test_every_plotted_path_is_a_number_in_the_reference_bag(first_messages) -> None:
    plotted = {}
    for panel, config in LAYOUT["configById"].items():
        if panel.startswith("Plot!"):
            for path in config["paths"]:
                match = PATH.match(path["value"])
                assert match, f"{path['value']} is not a message path"
                topic = match["topic"]
                assert topic in first_messages, f"{panel}: {topic} is not in the bag"
                value = resolve(first_messages[topic], match["fields"])
                assert isinstance(value, Real) and not isinstance(value, bool), path["value"]
                plotted.setdefault(topic, []).append(match["fields"])
    assert plotted == {
        TOPIC_TRACKING_ERROR: [".vector.x", ".vector.y", ".vector.z"],
        TOPIC_EFFORT_COMMANDS: [".effort[0]", ".effort[1]", ".effort[2]"],
        TOPIC_SINGULARITY_DISTANCE: [".vector.x", ".vector.y", ".vector.z"],
    }


def test_the_diagnostics_panels_show_the_recorded_statuses(first_messages) -> None:
    configs = [c for p, c in LAYOUT["configById"].items() if p.startswith("Diagnostic")]
    assert {c["topicToRender"] for c in configs} == {TOPIC_DIAGNOSTICS}
    (status,) = [c for c in configs if "selectedName" in c]
    with AnyReader([REFERENCE]) as reader:
        names = {
            (s.hardware_id, s.name)
            for connection, _, data in reader.messages()
            if connection.topic == TOPIC_DIAGNOSTICS
            for s in reader.deserialize(data, connection.msgtype).status
        }
    assert (status["selectedHardwareId"], status["selectedName"]) in names
    assert status["selectedHardwareId"] == PACKAGE
