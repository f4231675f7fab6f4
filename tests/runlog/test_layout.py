"""The shipped Foxglove layout against a fresh run log: every topic and message path it names
exists in the log's channels and schemas, and a renamed field breaks the check."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory
from mcap.reader import make_reader

from mjhop.runlog.layout import (
    ChannelSchema,
    layout_path,
    load_layout,
    parse_path,
    references,
    unresolved,
)
from mjhop.runlog.schema import STATE_TOPIC, STRIDE_TOPIC

MJHOP = [sys.executable, "-m", "mjhop.cli"]


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("layout") / "run.mcap"
    cmd = [*MJHOP, "run", "--case", "B", "--hops", "4", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=60)
    return out


def _channels(path: Path) -> dict[str, ChannelSchema]:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {
        c.topic: ChannelSchema(
            summary.schemas[c.schema_id].name,
            summary.schemas[c.schema_id].encoding,
            summary.schemas[c.schema_id].data,
        )
        for c in summary.channels.values()
    }


def _first_messages(path: Path) -> dict[str, Any]:
    """The first message of each topic, decoded to JSON-like values."""
    out: dict[str, Any] = {}
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic in out:
                continue
            if schema.encoding == "protobuf":
                pool = descriptor_pool.DescriptorPool()
                for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(file)
                cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
                msg = cls.FromString(message.data)
                out[channel.topic] = json_format.MessageToDict(
                    msg, preserving_proto_field_name=True, always_print_fields_with_no_presence=True
                )
            else:
                out[channel.topic] = json.loads(message.data)
    return out


def test_the_layout_is_package_data_and_names_the_panels_asked_for() -> None:
    layout = load_layout()
    assert layout_path().name == "foxglove_layout.json" and layout_path().is_file()
    kinds = {panel.split("!")[0] for panel in layout["configById"]}
    assert {"3D", "Plot", "Log", "RawMessages"} <= kinds
    plotted = {
        (r.topic, r.path) for r in references(layout) if r.panel.startswith("Plot") and r.numeric
    }
    assert {
        (STRIDE_TOPIC, ("speed",)),
        (STRIDE_TOPIC, ("v_d",)),
        (STATE_TOPIC, ("K_v",)),
        *((STATE_TOPIC, ("q", i)) for i in (2, 3, 4, 5)),
    } <= plotted
    three_d = layout["configById"]["3D!hopper"]
    assert set(three_d["topics"]) == {"/hopper/scene", "/hopper/tf"}
    # every panel of configById is placed in the split tree, and only those
    placed: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, str):
            placed.append(node)
        else:
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"])


def test_every_topic_and_path_of_the_layout_is_in_a_fresh_log(log: Path) -> None:
    layout = load_layout()
    assert unresolved(layout, _channels(log)) == []
    first = _first_messages(log)
    for ref in references(layout):
        value: Any = first[ref.topic]
        for step in ref.path:
            value = value[step]
        if ref.numeric:
            assert isinstance(value, (int, float)), str(ref)
    frames = {t["child_frame_id"] for t in first["/hopper/tf"]["transforms"]}
    three_d = layout["configById"]["3D!hopper"]
    assert three_d["followTf"] in frames
    assert first["/hopper/tf"]["transforms"][0]["parent_frame_id"] == three_d["fixedFrame"]


def _renamed_json(channel: ChannelSchema, old: str, new: str) -> ChannelSchema:
    schema = json.loads(channel.data)
    schema["properties"] = {new if k == old else k: v for k, v in schema["properties"].items()}
    return dataclasses.replace(channel, data=json.dumps(schema).encode())


def _renamed_proto(channel: ChannelSchema, old: str, new: str) -> ChannelSchema:
    fds = descriptor_pb2.FileDescriptorSet.FromString(channel.data)
    for field in fds.file[0].message_type[0].field:
        if field.name == old:
            field.name = new
    return dataclasses.replace(channel, data=fds.SerializeToString())


def test_a_renamed_field_breaks_the_check(log: Path) -> None:
    layout = load_layout()
    channels = _channels(log)
    json_renamed = {**channels, STRIDE_TOPIC: _renamed_json(channels[STRIDE_TOPIC], "v_d", "vd")}
    bad = unresolved(layout, json_renamed)
    assert len(bad) == 1 and "/hopper/stride.v_d" in bad[0] and "no field 'v_d'" in bad[0]
    proto_renamed = {**channels, STATE_TOPIC: _renamed_proto(channels[STATE_TOPIC], "q", "qpos")}
    bad = unresolved(layout, proto_renamed)
    assert len(bad) == 4 and all("no field 'q'" in b for b in bad)  # q[2] .. q[5]
    gone = {k: v for k, v in channels.items() if k != "/hopper/log"}
    assert unresolved(layout, gone) == ["Log!events: /hopper/log: no channel /hopper/log"]


def test_a_mistyped_path_in_the_layout_breaks_the_check(log: Path) -> None:
    layout = load_layout()
    layout["configById"]["Plot!speed"]["paths"][0]["value"] = "/hopper/stride.impact"
    layout["configById"]["Plot!joints"]["paths"][0]["value"] = "/hopper/state.K_v[0]"
    bad = unresolved(layout, _channels(log))
    assert sorted(bad) == [
        "Plot!joints: /hopper/state.K_v[0]: [0] on a non-repeated field",
        "Plot!speed: /hopper/stride.impact: not a number (type 'object')",
    ]


def test_parse_path() -> None:
    assert parse_path("/hopper/state.q[2]") == ("/hopper/state", ("q", 2))
    assert parse_path("/hopper/log") == ("/hopper/log", ())
    with pytest.raises(ValueError, match="unsupported message path"):
        parse_path("/hopper/state.q[:]")


def test_info_layout_prints_the_path_and_writes_a_copy(tmp_path: Path) -> None:
    shown = subprocess.run([*MJHOP, "info", "--layout"], capture_output=True, text=True)
    assert shown.returncode == 0 and shown.stderr == ""
    assert Path(shown.stdout.strip()) == layout_path()
    out = tmp_path / "hopper.json"
    wrote = subprocess.run([*MJHOP, "info", "--layout", "--out", str(out)], capture_output=True)
    assert wrote.returncode == 0
    assert out.read_bytes() == layout_path().read_bytes()


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["info"], "give a run log FILE.mcap, or --layout"),
        (["info", "--layout", "--out", "x.txt"], "unsupported layout extension '.txt'"),
        (["info", "--out", "x.json", "run.mcap"], "--out x.json: only with --layout"),
        (["info", "--layout", "run.mcap"], "--layout takes no log file (got run.mcap)"),
    ],
)
def test_info_layout_errors_are_one_line(tmp_path: Path, argv: list[str], says: str) -> None:
    r = subprocess.run([*MJHOP, *argv], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and says in r.stderr
    assert not list(tmp_path.iterdir())
