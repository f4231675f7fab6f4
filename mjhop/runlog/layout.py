"""The Foxglove layout shipped with mjhop, and the check of its topics and message paths against
a run log's channels and schemas.

``foxglove_layout.json`` (package data beside this module; ``mjhop info --layout`` prints its
path or writes a copy with ``--out``) is in the layout format Foxglove's "Import from file..."
reads (``configById`` and the split tree ``layout``). Its panels:

- 3D: the scene (``/hopper/scene``) and the body frames (``/hopper/tf``), following the foot;
- Plot: the stride speed and v_d (``/hopper/stride``), K_v (``/hopper/state`` and at each
  lift-off), the joint angles ``q[2..5]`` (``/hopper/state``), against log time (simulated time);
- Log: the events as log lines (``/hopper/log``); Raw Messages: the last ``/hopper/event``.

The run's settings (gains, case, MJCF) are MCAP metadata records only, which no panel shows:
publishing them on a channel would change every log's messages, so the layout leaves them out
(``mjhop info LOG.mcap`` prints them). v_d is on every stride message.

:func:`references` lists what the layout names; :func:`unresolved` says which of them a log's
schemas (JSON schema properties, protobuf descriptor fields) do not have, so that renaming a
schema field breaks the layout's test.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from google.protobuf import descriptor_pb2

#: The file name of the layout (package data of ``mjhop.runlog``).
LAYOUT_NAME = "foxglove_layout.json"
_NUMERIC_PROTO = {
    descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
    descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT,
    descriptor_pb2.FieldDescriptorProto.TYPE_INT32,
    descriptor_pb2.FieldDescriptorProto.TYPE_INT64,
    descriptor_pb2.FieldDescriptorProto.TYPE_UINT32,
    descriptor_pb2.FieldDescriptorProto.TYPE_UINT64,
}
_TOKEN = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


@dataclass(frozen=True)
class Reference:
    """A topic the layout names, with a message path into it (``()``: the topic alone)
    and whether the path must end on a number (a plotted value).

    Attributes
    ----------
    panel
        The panel's id in the layout (``"Plot!..."``, ``"3D!..."``).
    topic
        The topic named.
    path
        The message path's steps into the topic: field names (str) and indices (int).
    numeric
        Whether the path must end on a number.
    """

    panel: str
    topic: str
    path: tuple[str | int, ...] = ()
    numeric: bool = False

    def __str__(self) -> str:
        tail = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in self.path)
        return f"{self.panel}: {self.topic}{tail}"


def layout_path() -> Path:
    """The installed layout file.

    Returns
    -------
    Path
        ``foxglove_layout.json`` in the installed ``mjhop.runlog`` package.
    """
    return Path(str(resources.files("mjhop.runlog").joinpath(LAYOUT_NAME)))


def load_layout(path: str | Path | None = None) -> dict[str, Any]:
    """A layout file's JSON (default: the shipped one).

    Parameters
    ----------
    path
        The layout file (None: :func:`layout_path`).

    Returns
    -------
    dict[str, Any]
        The parsed layout (``configById``, ``layout``).
    """
    return dict(json.loads(Path(path or layout_path()).read_text()))


def parse_path(text: str) -> tuple[str, tuple[str | int, ...]]:
    """A Foxglove message path ``/topic.field[i].field`` as its topic and its steps.

    Parameters
    ----------
    text
        The path: the topic, then ``.name`` and ``[index]`` steps (no filters or slices).

    Returns
    -------
    tuple
        The topic and the steps (names as str, indices as int).

    Raises
    ------
    ValueError
        If the path has anything else after the topic.
    """
    dot = text.find(".")
    topic, rest = (text, "") if dot < 0 else (text[:dot], text[dot:])
    steps: list[str | int] = []
    pos = 0
    for m in _TOKEN.finditer(rest):
        if m.start() != pos:
            break
        steps.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    if pos != len(rest) or not topic.startswith("/"):
        raise ValueError(f"unsupported message path {text!r}: expected /topic.field[i]...")
    return topic, tuple(steps)


def references(layout: Mapping[str, Any]) -> Iterator[Reference]:
    """Every topic and message path the layout's panels name (3D topics, plot series, the log
    topic, the raw-messages path).

    Parameters
    ----------
    layout
        A layout's JSON (:func:`load_layout`).

    Yields
    ------
    Reference
        One per topic or message path named, in panel order.

    Raises
    ------
    ValueError
        A plot series or raw-messages path is not a supported message path (:func:`parse_path`).
    """
    for panel, config in layout["configById"].items():
        kind = panel.split("!")[0]
        if kind == "3D":
            for topic in config.get("topics", {}):
                yield Reference(panel, topic)
        elif kind == "Plot":
            for series in config["paths"]:
                topic, steps = parse_path(series["value"])
                yield Reference(panel, topic, steps, numeric=True)
        elif kind == "Log":
            yield Reference(panel, config["topicToRender"])
        elif kind == "RawMessages":
            topic, steps = parse_path(config["topicPath"])
            yield Reference(panel, topic, steps)


@dataclass(frozen=True)
class ChannelSchema:
    """What :func:`unresolved` needs of a channel: its schema's name, encoding and data.

    Attributes
    ----------
    name
        The schema's name (e.g. ``mjhop.State``).
    encoding
        The schema's encoding (``"jsonschema"`` or ``"protobuf"``; others are not checked).
    data
        The schema's data: a JSON schema's text, or a serialized protobuf
        ``FileDescriptorSet``.
    """

    name: str
    encoding: str
    data: bytes


def unresolved(layout: Mapping[str, Any], channels: Mapping[str, ChannelSchema]) -> list[str]:
    """The layout's references that ``channels`` (topic -> schema) cannot satisfy, each with
    the reason; empty if the layout fits.

    Parameters
    ----------
    layout
        A layout's JSON (:func:`load_layout`).
    channels
        The log's channels: topic -> its schema.

    Returns
    -------
    list of str
        One line per missing topic, field or index, or a non-numeric plotted value.
    """
    bad = []
    for ref in references(layout):
        channel = channels.get(ref.topic)
        if channel is None:
            bad.append(f"{ref}: no channel {ref.topic}")
            continue
        if channel.encoding == "jsonschema":
            why = _json_path(json.loads(channel.data), ref.path, ref.numeric)
        elif channel.encoding == "protobuf":
            why = _proto_path(channel.name, channel.data, ref.path, ref.numeric)
        else:
            why = f"schema encoding {channel.encoding!r} is not checked"
        if why:
            bad.append(f"{ref}: {why}")
    return bad


def _json_path(schema: dict[str, Any], path: tuple[str | int, ...], numeric: bool) -> str:
    node = schema
    for step in path:
        if isinstance(step, int):
            if node.get("type") != "array":
                return f"[{step}] on a non-array"
            if "maxItems" in node and step >= node["maxItems"]:
                return f"[{step}] past the array's {node['maxItems']} items"
            node = node.get("items", {})
        else:
            props = node.get("properties", {})
            if step not in props:
                return f"no field {step!r} (fields: {', '.join(props)})"
            node = props[step]
    if numeric and node.get("type") not in ("number", "integer"):
        return f"not a number (type {node.get('type')!r})"
    return ""


def _proto_path(name: str, data: bytes, path: tuple[str | int, ...], numeric: bool) -> str:
    fds = descriptor_pb2.FileDescriptorSet.FromString(data)
    messages = {
        f"{file.package}.{m.name}".lstrip("."): m for file in fds.file for m in file.message_type
    }
    message = messages.get(name)
    if message is None:
        return f"the schema has no message {name}"
    field: descriptor_pb2.FieldDescriptorProto | None = None
    indexed = True
    for step in path:
        if isinstance(step, int):
            if field is None or field.label != field.LABEL_REPEATED or indexed:
                return f"[{step}] on a non-repeated field"
            indexed = True
            continue
        if field is not None:
            if field.type != field.TYPE_MESSAGE or not indexed:
                return f"no field {step!r} inside {field.name}"
            message = messages[field.type_name.lstrip(".")]
        fields = {f.name: f for f in message.field}
        if step not in fields:
            return f"no field {step!r} (fields: {', '.join(fields)})"
        field = fields[step]
        indexed = field.label != field.LABEL_REPEATED
    if numeric and (field is None or not indexed or field.type not in _NUMERIC_PROTO):
        return "not a number"
    return ""
