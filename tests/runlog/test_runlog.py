"""MCAP run logs: bit-exact content, Foxglove schemas, metadata, crash safety, info/replay."""

from __future__ import annotations

import gc
import json
import math
import os
import re
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, cast

import foxglove
import jsonschema
import mujoco
import numpy as np
import pytest
from foxglove.mcap import MCAPWriteOptions
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import Writer

from mjhop import gait, runlog
from mjhop.cli import main
from mjhop.gait import begin_run
from mjhop.params import BODIES, MODEL_XML, Gains, HopperParams, standing_drop
from mjhop.quantities import com_motion, energy
from mjhop.runlog import scene, sdk
from mjhop.runlog import schema as rs
from mjhop.runlog.writer import LogWriter
from mjhop.sim import Event, GridFirsts, Sampler, SimulationError, Simulator, stepping

FIXTURES = Path(__file__).parent / "fixtures" / "foxglove"
HOPS = 5
V_D = 0.5
STATE_RATE, FRAME_RATE = 1000.0, 100.0


def bits(a: Any) -> bytes:
    """The IEEE bytes of an array (or a number) as float64: equal bits, not just equal values."""
    return np.asarray(a, dtype=np.float64).tobytes()


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> runlog.LoggedRun:
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    return runlog.record_run(path, v_d=V_D, hops=HOPS, case="A")


@pytest.fixture(scope="module")
def log(logged: runlog.LoggedRun) -> runlog.RunLog:
    return runlog.read_run(logged.path)


@pytest.fixture(scope="module")
def reference() -> dict[str, Any]:
    """The same run stepped one step at a time: every step's state, the events, the result."""
    sim = Simulator(Gains())
    begin_run(sim, "drop", V_D)  # v_d ramped up from rest, as record_run does
    steps: dict[float, tuple[np.ndarray, ...]] = {}
    events: list[tuple[str, float, np.ndarray]] = []

    def keep() -> None:
        d = sim.data
        steps[d.time] = (
            d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), np.array([sim.K_v, int(sim.phase)])
        )  # fmt: skip

    keep()
    strides = 0
    while strides < HOPS:
        event = sim.step()
        keep()
        if event is not None:
            events.append((event.value, sim.time, sim.x_hat()))
            strides += int(event is Event.LIFTOFF)
    plain = Simulator(Gains())
    begin_run(plain, "drop", V_D)
    return {"steps": steps, "events": events, "result": plain.run(HOPS), "sim": sim}


def test_logged_run_equals_the_plain_run_bit_for_bit(
    logged: runlog.LoggedRun, log: runlog.RunLog, reference: dict[str, Any]
) -> None:
    want = reference["result"]
    assert rs.dumps(logged.result.to_json()) == rs.dumps(want.to_json())
    assert rs.dumps(log.result) == rs.dumps(want.to_json())
    s = log.strides
    assert list(s["index"]) == list(range(1, HOPS + 1))
    for key in ("t_liftoff", "period", "toe_apex", "com_apex", "speed", "sigma", "K_v"):
        assert bits(s[key]) == bits([getattr(r, key) for r in want.strides]), key
    for key in ("t_touchdown", "rebound_speed", "slip", "penetration"):
        assert bits(s[f"impact.{key}"]) == bits([getattr(r, key) for r in want.impacts]), key


def test_state_messages_are_the_simulator_state_on_the_grid(
    log: runlog.RunLog, reference: dict[str, Any]
) -> None:
    st, steps = log.state, reference["steps"]
    n = len(st["time"])
    end = reference["result"].strides[-1].t_liftoff
    half = 0.5e-4  # dt / 2
    grid = np.arange(n) / STATE_RATE
    # one sample per grid time up to the end, each at the first step ending at or after t_k - dt/2
    assert n == math.floor((end + half) * STATE_RATE) + 1
    assert np.all(st["time"] >= grid - half - 1e-12) and np.all(st["time"] < grid + half + 1e-12)
    assert list(st["log_time"]) == [round(t * 1e9) for t in st["time"]]
    for i, t in enumerate(st["time"]):
        qpos, qvel, ctrl, kv_phase = steps[float(t)]
        assert bits(st["q"][i]) == bits(qpos) and bits(st["qdot"][i]) == bits(qvel)
        assert bits(st["torques"][i]) == bits(ctrl)
        assert bits(st["K_v"][i]) == bits(kv_phase[0]) and st["phase"][i] == kv_phase[1]
    # derived quantities: exactly what mjhop.quantities gives after mj_forward at that state
    model = reference["sim"].model
    d = mujoco.MjData(model)
    for i in range(0, n, 97):
        d.qpos[:], d.qvel[:] = st["q"][i], st["qdot"][i]
        mujoco.mj_forward(model, d)
        cm = com_motion(model, d)
        assert bits([st["x_G"][i], st["xdot_G"][i], st["Pi_A"][i], st["E"][i]]) == bits(
            [cm.x_G, cm.xdot_G, cm.Pi_A, energy(d)]
        )


def test_frames_are_the_body_poses_at_the_state_samples(
    log: runlog.RunLog, reference: dict[str, Any]
) -> None:
    """Each frame is at the first state sample on or after its grid time k / frame_rate - dt/2,
    and its poses are the bodies' xpos and xquat (reordered x, y, z, w) after mj_forward at that
    sample's q, bit for bit."""
    tf, st = log.channels[rs.TF_TOPIC], log.state
    half = 0.5e-4
    firsts = [
        int(np.searchsorted(st["time"], k / FRAME_RATE - half)) for k in range(len(tf["time"]))
    ]
    assert list(tf["log_time"]) == list(st["log_time"][firsts])
    model = reference["sim"].model
    d = mujoco.MjData(model)
    bodies = [model.body(b).id for b in log.frame_ids]
    for j in range(0, len(firsts), 7):
        d.qpos[:] = st["q"][firsts[j]]
        mujoco.mj_forward(model, d)
        assert bits(tf["translation"][j]) == bits(d.xpos[bodies])
        assert bits(tf["rotation"][j]) == bits(d.xquat[bodies][:, [1, 2, 3, 0]])


def test_frames_fall_on_the_steps_a_sampler_at_the_frame_rate_takes() -> None:
    """With a frame rate that divides the state rate, the state samples that GridFirsts picks
    are the steps a Sampler at the frame rate takes in the same run; handed over in pieces,
    the picks are those of the whole (the first time at or after each k / rate - half)."""

    def sample_times(rate: float) -> list[float]:
        sim = Simulator(Gains())
        begin_run(sim, "drop", V_D)
        times: list[float] = []
        for stop in stepping(sim, 0.6, Sampler(sim, rate)):
            times.extend(stop.rows[:, 0].tolist())
        return times

    states, frames = sample_times(STATE_RATE), sample_times(FRAME_RATE)
    half = 0.5e-4
    grid = GridFirsts(FRAME_RATE, half)
    picked = [
        i + start
        for start in range(0, len(states), 37)
        for i in grid.firsts(states[start : start + 37])
    ]
    assert [states[i] for i in picked] == frames
    # several grid times due at one sample: one pick; a time exactly at t_k - half is picked
    times = [0.0, 0.25, 0.5 - 0.1, 0.9, 3.0, 3.05]
    got = GridFirsts(2.0, 0.1).firsts(times)
    want = sorted({int(np.searchsorted(times, k / 2.0 - 0.1)) for k in range(7)} - {len(times)})
    assert got == want == [0, 2, 3, 4]


def test_frame_messages_are_the_json_of_their_transforms() -> None:
    """The frames written from a template are byte for byte what dumps writes of the
    FrameTransforms object, also for numbers of every form (NaN and infinities as null)."""
    edge = [0.1, -0.0, 5e-324, 1e-300, 1e16, 2.0**53 + 2, 1 / 3, math.nan, math.inf, -math.inf]
    rng = np.random.default_rng(7)
    times = [0.0, 1e-9, 0.0105, 1.5, 12345.678901234]
    poses = rng.normal(size=(len(times), len(BODIES), 7))
    poses.flat[: len(edge)] = edge
    got = scene.frame_messages(times, poses)
    for t, p, message in zip(times, poses, got, strict=True):
        want = rs.dumps(scene.frame_transforms(*rs.stamp(t).values(), p.tolist()))
        assert message == want
    assert b"null" in got[0] and b"-0.0" in got[0] and b"5e-324" in got[0]


def test_events_carry_the_state_where_they_were_located(
    log: runlog.RunLog, reference: dict[str, Any]
) -> None:
    ev, want = log.events, reference["events"]
    assert list(ev["kind"]) == [k for k, _, _ in want]
    assert bits(ev["time"]) == bits([t for _, t, _ in want])
    x_hat = np.hstack([ev["q"], ev["qdot"], ev["K_v"][:, None]])
    assert bits(x_hat) == bits([x for _, _, x in want])
    kinds = list(ev["kind"])
    assert kinds.count("touchdown") == kinds.count("liftoff") == HOPS
    assert kinds.count("split_stance") == reference["result"].split_stances
    assert list(log.channels[rs.LOG_TOPIC]["message"]) == [
        f"{k} at t={t:.6f} s (stride {s})" for k, t, s in zip(kinds, ev["time"], ev["stride"])
    ]


def test_counts_metadata_and_attachment(logged: runlog.LoggedRun, log: runlog.RunLog) -> None:
    end = logged.result.strides[-1].t_liftoff
    n_events = len(log.events["kind"])
    assert log.counts == {
        rs.SCENE_TOPIC: 1,
        rs.STATE_TOPIC: math.floor((end + 0.5e-4) * STATE_RATE) + 1,
        rs.TF_TOPIC: math.floor((end + 0.5e-4) * FRAME_RATE) + 1,
        rs.EVENT_TOPIC: n_events,
        rs.LOG_TOPIC: n_events,
        rs.STRIDE_TOPIC: HOPS,
    }
    assert log.complete and log.stop is None
    run = log.run
    assert run["v_d"] == V_D and run["hops"] == HOPS and run["case"] == "A" and run["seed"] == 0
    assert run["state_rate"] == STATE_RATE and run["frame_rate"] == FRAME_RATE
    assert log.gains == Gains()
    sim = Simulator(Gains(), V_D)
    assert HopperParams(**log.metadata[rs.PARAMS_META]) == sim.params
    assert bits(log.initial_state) == bits(standing_drop(sim.params))
    versions = log.metadata[rs.VERSIONS_META]
    assert versions["mujoco"] == mujoco.__version__
    assert versions["python"] == ".".join(map(str, sys.version_info[:3]))
    assert log.mjcf == MODEL_XML.read_bytes()
    assert log.attachments == {"hopper.xml": MODEL_XML.read_bytes()}
    assert log.frame_ids == ["foot", "shank", "thigh", "wheel"]
    bodies = ["world", "foot", "shank", "thigh", "wheel"]
    assert [e["id"] for e in log.scene[0]["entities"]] == bodies
    assert [e["frame_id"] for e in log.scene[0]["entities"]] == bodies
    assert list(log.channels[rs.SCENE_TOPIC]["entities"]) == [5]
    assert log.channels[rs.TF_TOPIC]["translation"].shape == (log.counts[rs.TF_TOPIC], 4, 3)


def strict(schema: Any) -> Any:
    """The schema with no extra properties allowed anywhere (catches misspelt field names)."""
    if isinstance(schema, dict):
        out: dict[str, Any] = {k: strict(v) for k, v in schema.items()}
        if schema.get("type") == "object" and "properties" in schema:
            out["additionalProperties"] = False
        return out
    if isinstance(schema, list):
        return [strict(v) for v in schema]
    return schema


def test_messages_validate_against_the_published_and_embedded_schemas(
    logged: runlog.LoggedRun,
) -> None:
    published = {
        f"foxglove.{n}": json.loads((FIXTURES / f"{n}.json").read_text())
        for n in ("FrameTransforms", "SceneUpdate", "Log")
    }
    seen: dict[str, int] = {}
    validators: dict[str, list[Any]] = {}
    with logged.path.open("rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            assert schema is not None
            if channel.topic == rs.STATE_TOPIC:  # protobuf: test_state_messages_are_protobuf
                continue
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            if schema.name not in validators:
                embedded = json.loads(schema.data)
                assert embedded["title"] == schema.name
                wanted = [embedded]
                if schema.name.startswith("foxglove."):
                    wanted.append(strict(published[schema.name]))
                validators[schema.name] = [
                    jsonschema.validators.validator_for(w)(w) for w in wanted
                ]
            doc = json.loads(message.data)
            for validator in validators[schema.name]:
                validator.validate(doc)
            if schema.name.startswith("foxglove."):
                ts = [doc["timestamp"]] if "timestamp" in doc else [
                    x["timestamp"] for x in doc.get("transforms", doc.get("entities", []))
                ]  # fmt: skip
                assert all(t["sec"] * 10**9 + t["nsec"] == message.log_time for t in ts)
    assert set(seen) == set(rs.CHANNELS)
    names = {rs.CHANNELS[t].schema_name for t in seen}
    assert {"foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Log"} <= names
    for name, schema in published.items():
        assert rs.FOXGLOVE_SCHEMAS[name]["title"] == schema["title"] == name
        assert rs.FOXGLOVE_SCHEMAS[name]["required"] == schema["required"]
    # the published schemas do catch a missing field or a float nanosecond
    frame = {
        "timestamp": {"sec": 0, "nsec": 0.5},
        "parent_frame_id": "world",
        "child_frame_id": "foot",
        "translation": {"x": 0, "y": 0, "z": 0},
        "rotation": {"x": 0, "y": 0, "z": 0, "w": 1},
    }
    tf: dict[str, Any] = {"transforms": [frame]}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(tf, published["foxglove.FrameTransforms"])
    tf["transforms"][0]["timestamp"]["nsec"] = 0
    jsonschema.validate(tf, published["foxglove.FrameTransforms"])
    del tf["transforms"][0]["rotation"]["w"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(tf, published["foxglove.FrameTransforms"])


def test_state_messages_are_protobuf_as_the_protobuf_runtime_reads_them(
    logged: runlog.LoggedRun, log: runlog.RunLog
) -> None:
    """Decoded by Google's protobuf runtime from the FileDescriptorSet in the file (as
    Foxglove does), every /hopper/state message gives the numbers read_run gives, bit for
    bit; re-serialised by the runtime, a message with no zero field is the same bytes."""
    with logged.path.open("rb") as f:
        messages = [
            (schema, message)
            for schema, channel, message in make_reader(f).iter_messages()
            if channel.topic == rs.STATE_TOPIC
        ]
    schema = messages[0][0]
    assert schema.name == "mjhop.State" and schema.encoding == "protobuf"
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    state = message_factory.GetMessageClass(pool.FindMessageTypeByName("mjhop.State"))
    decoded = [state.FromString(m.data) for _, m in messages]
    st = log.state
    assert len(decoded) == len(st["time"])
    for key in ("time", "q", "qdot", "torques", "K_v", "x_G", "xdot_G", "Pi_A", "E"):
        got = [list(getattr(d, key)) if st[key].ndim > 1 else getattr(d, key) for d in decoded]
        assert bits(got) == bits(st[key]), key
    assert [d.phase for d in decoded] == st["phase"].tolist() and set(st["phase"]) == {0, 1}
    # proto3 leaves out a field that is 0: take a message where none is
    whole = [i for i, d in enumerate(decoded) if d.phase and np.all(log_row(st, i) != 0)]
    i = whole[len(whole) // 2]
    assert decoded[i].SerializeToString() == messages[i][1].data


def log_row(st: dict[str, np.ndarray], i: int) -> np.ndarray:
    return np.hstack([np.ravel(st[k][i]) for k in st if k != "log_time"]).astype(float)


def test_json_is_exact_and_has_no_nan() -> None:
    """The JSON messages and metadata: floats in a form that reads back to the same bits,
    NaN and infinities as null (JSON has neither)."""
    edge = [0.1, -0.0, 5e-324, 1e-300, 1e16, 2.0**53 + 2, 1 / 3, -123456.789e-7]
    doc = json.loads(rs.dumps({"x": edge, "nan": math.nan, "inf": [math.inf, -math.inf]}))
    assert doc["nan"] is None and doc["inf"] == [None, None]
    assert b"".join(struct.pack("<d", v) for v in doc["x"]) == bits(edge)
    assert rs.json_clean({"a": [math.nan, 1.5], "b": math.inf}) == {"a": [None, 1.5], "b": None}


def truncated_copy(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


def test_read_run_refuses_a_truncated_file_unless_asked(log: runlog.RunLog, tmp_path: Path) -> None:
    cut = truncated_copy(log.path, tmp_path / "cut.mcap", 0.5)
    with pytest.raises(runlog.LogError, match=r"incomplete: truncated at byte \d+"):
        runlog.read_run(cut)
    part = runlog.read_run(cut, allow_incomplete=True)
    assert not part.complete and part.result is None
    n = len(part.state["time"])
    assert 0 < n < len(log.state["time"])
    for key in ("time", "q", "qdot", "E"):  # the readable part is the file's own prefix
        assert bits(part.state[key]) == bits(log.state[key][:n])
    assert part.end_time == part.state["time"][-1] < log.end_time


def test_read_run_reports_corruption_and_foreign_files(log: runlog.RunLog, tmp_path: Path) -> None:
    data = bytearray(log.path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    damaged = runlog.read_run(bad, allow_incomplete=True)
    assert not damaged.complete and damaged.stop is not None
    assert re.match(r"(corrupt|truncated) ", damaged.stop)
    (tmp_path / "text.mcap").write_text("not an mcap file\n")
    for path, msg in ((tmp_path / "text.mcap", "not an MCAP file"),
                      (tmp_path / "missing.mcap", "cannot read")):  # fmt: skip
        with pytest.raises(runlog.LogError, match=msg):
            runlog.read_run(path, allow_incomplete=True)


def test_an_error_mid_run_leaves_a_finished_part_file(tmp_path: Path) -> None:
    final = tmp_path / "abort.mcap"

    def stop_at(t: float, strides: int) -> None:
        if t >= 0.3:
            raise RuntimeError("stopped by the test")

    with pytest.raises(RuntimeError, match="stopped by the test"):
        runlog.record_run(final, v_d=0.0, hops=3, progress=stop_at)
    assert not final.exists()
    part = runlog.part_path(final)
    with pytest.raises(runlog.LogError, match="aborted: RuntimeError: stopped by the test"):
        runlog.read_run(part)
    got = runlog.read_run(part, allow_incomplete=True)
    assert got.end_time >= 0.3 and got.metadata[rs.ERROR_META]["time"] >= 0.3


def test_each_flush_closes_a_chunk_at_its_interval_then_reports_progress(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With flush_every = 0.25 s: one chunk per flush, each flush at the first stop at or after
    a multiple of 0.25 s (within one step) or at the last stride, every chunk's messages at or
    before its flush; ``mjhop run --flush-every`` says the recorder's default."""
    flushes: list[float] = []
    logged = runlog.record_run(tmp_path / "f.mcap", v_d=0.0, hops=3, flush_every=0.25,
                               progress=lambda t, strides: flushes.append(t))  # fmt: skip
    with logged.path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) == len(flushes) >= 3
    dt = Simulator(v_d=0.0).dt
    for t in flushes[:-1]:
        assert 0.0 <= t - 0.25 * round(t / 0.25) < dt + 1e-12
    for chunk, t in zip(chunks, flushes, strict=True):
        assert chunk.message_end_time <= round(t * 1e9)
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert f"default {runlog.FLUSH_EVERY}," in " ".join(capsys.readouterr().out.split())


def test_a_simulation_error_keeps_the_samples_since_the_last_flush(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    advance = Simulator.advance
    raised_at: list[float] = []

    def failing(self: Simulator, t_stop: float) -> Event | None:
        if self.time > 0.355:
            raised_at.append(self.time)
            raise SimulationError("injected by the test")
        return advance(self, t_stop)

    monkeypatch.setattr(Simulator, "advance", failing)
    final = tmp_path / "blowup.mcap"
    with pytest.raises(SimulationError, match="injected"):
        runlog.record_run(final, v_d=0.0, hops=3, flush_every=0.1)
    log = runlog.read_run(runlog.part_path(final), allow_incomplete=True)
    assert log.stop == "the run was aborted: SimulationError: injected by the test"
    # everything sampled up to the error is kept, also what came after the last flush (0.3 s):
    # one sample per grid time k / rate - dt/2 <= the time of the error
    assert log.end_time <= raised_at[0]
    assert len(log.state["time"]) == math.floor((raised_at[0] + 0.5e-4) * STATE_RATE) + 1


def rewrite(
    src: Path, dst: Path, edit: Any = bytes, json_state: bool = False, meta: Any = None
) -> None:
    """A copy of the log whose attachment is ``edit(bytes)`` and, with ``json_state``, whose
    /hopper/state messages are JSON objects with the same fields (a form read_run reads too),
    everything else the same."""
    with src.open("rb") as f, dst.open("wb") as out:
        reader = make_reader(f)
        writer = Writer(out)
        writer.start()
        ids: dict[int, int] = {}
        schemas: dict[int, int] = {}
        summary = reader.get_summary()
        assert summary is not None
        for sid, schema in summary.schemas.items():
            data, encoding = schema.data, schema.encoding
            if json_state and schema.name == "mjhop.State":
                data, encoding = rs.dumps({"title": "mjhop.State", "type": "object"}), "jsonschema"
            schemas[sid] = writer.register_schema(schema.name, encoding, data)
        for cid, ch in summary.channels.items():
            to_json = json_state and ch.topic == rs.STATE_TOPIC
            encoding = "json" if to_json else ch.message_encoding
            ids[cid] = writer.register_channel(ch.topic, encoding, schemas[ch.schema_id])
        for record in reader.iter_metadata():
            values = dict(record.metadata)
            writer.add_metadata(record.name, meta(record.name, values) if meta else values)
        for att in reader.iter_attachments():
            writer.add_attachment(att.create_time, att.log_time, att.name, att.media_type,
                                  edit(att.data))  # fmt: skip
        for _, ch, msg in reader.iter_messages():
            data = msg.data
            if json_state and ch.topic == rs.STATE_TOPIC:
                cols = rs.decode_states(data)
                data = rs.dumps({k: v[0].tolist() for k, v in cols.items()})
            writer.add_message(ids[ch.id], msg.log_time, data, msg.publish_time, msg.sequence)
        writer.finish()


def test_a_log_with_json_state_messages_reads_the_same(log: runlog.RunLog, tmp_path: Path) -> None:
    old = tmp_path / "json_state.mcap"
    rewrite(log.path, old, json_state=True)
    with old.open("rb") as f:
        first = next(make_reader(f).iter_messages(topics=[rs.STATE_TOPIC]))
    assert first[1].message_encoding == "json" and json.loads(first[2].data)["phase"] in (0, 1)
    got = runlog.read_run(old)
    assert list(got.state) == list(log.state)
    for key, want in log.state.items():
        assert got.state[key].dtype == want.dtype and bits(got.state[key]) == bits(want), key


def test_replay_matches_and_an_edited_attachment_does_not(
    logged: runlog.LoggedRun, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(logged.path)]) == 0
    assert f"MATCH: {HOPS} strides identical bit for bit" in capsys.readouterr().out
    same = tmp_path / "same.mcap"
    rewrite(logged.path, same)
    assert runlog.replay(same).match
    edited = tmp_path / "edited.mcap"
    rewrite(logged.path, edited, lambda b: b.replace(b'stiffness="600"', b'stiffness="601"', 1))
    report = runlog.replay(edited)
    assert not report.match and report.logged == report.replayed == HOPS
    assert report.mismatches[0] == "the MJCF attachment differs from the one recorded (sha256)"
    assert any(m.startswith("stride 1 t_liftoff:") for m in report.mismatches)
    assert main(["replay", str(edited)]) == 1
    assert "MISMATCH" in capsys.readouterr().out


def test_info_and_replay_of_bad_files_fail_in_one_line(
    logged: runlog.LoggedRun, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", str(logged.path)]) == 0
    out = capsys.readouterr().out
    assert "status: complete" in out and "/hopper/state" in out
    cut = truncated_copy(logged.path, tmp_path / "cut.mcap", 0.6)
    assert main(["info", str(cut)]) == 1
    assert "status: INCOMPLETE: truncated at byte" in capsys.readouterr().out
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(100))
    (tmp_path / "text.mcap").write_text("hello\n")
    cases = [("replay", cut, "is incomplete"), ("info", tmp_path / "text.mcap", "not an MCAP"),
             ("replay", tmp_path / "text.mcap", "not an MCAP"),
             ("info", tmp_path / "junk.mcap", "not an mjhop run log"),
             ("replay", tmp_path / "nope.mcap", "cannot read")]  # fmt: skip
    for cmd, path, msg in cases:
        assert main([cmd, str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and err.startswith(f"mjhop {cmd}: error: ") and msg in err


def test_run_out_writes_the_log_and_the_same_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "c.mcap"
    assert main(["run", "--case", "C", "--hops", "3", "--json", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert main(["run", "--case", "C", "--hops", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == doc
    assert re.search(r"mjhop run: t = \d+\.\d{3} s simulated, \d/3 strides", captured.err)
    assert f"wrote {out}" in captured.err
    log = runlog.read_run(out)
    assert log.run["case"] == "C" and len(log.strides["index"]) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.mcap"]
    missing = tmp_path / "no" / "such" / "dir.mcap"
    assert main(["run", "--hops", "1", "--out", str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjhop run: error: cannot write") and "\n" not in err
    assert not (tmp_path / "no").exists()


def test_sigkill_leaves_a_part_file_readable_to_the_last_progress(tmp_path: Path) -> None:
    """Kill a logging run (SIGKILL) after about 1 s of wall time: the .part file's readable
    state reaches within 0.1 s of simulated time of the last progress line it printed."""
    out = tmp_path / "killed.mcap"
    cmd = [sys.executable, "-m", "mjhop.cli", "run", "--case", "A", "--hops", "200",
           "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    started = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            started.set()

    reader = threading.Thread(target=read)
    reader.start()
    t0 = time.monotonic()
    try:
        assert started.wait(120), "no progress reported"
        time.sleep(max(0.0, 1.0 - (time.monotonic() - t0)) + 0.3)
        assert proc.poll() is None, "the run finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(30)
        reader.join(30)
    assert proc.returncode == -signal.SIGKILL
    progress = [float(m.group(1)) for m in map(re.compile(r"t = ([\d.]+) s simulated").search,
                                                lines) if m]  # fmt: skip
    assert progress, lines
    assert not out.exists()
    part = runlog.part_path(out, proc.pid)
    log = runlog.read_run(part, allow_incomplete=True)
    assert not log.complete
    margin = log.end_time - progress[-1]
    print(f"SIGKILL: last progress t = {progress[-1]:.3f} s, readable to {log.end_time:.3f} s "
          f"(margin {margin:+.3f} s)")  # fmt: skip
    assert margin >= -0.1
    assert len(log.state["time"]) == math.floor((log.end_time + 0.5e-4) * STATE_RATE) + 1
    info = subprocess.run([sys.executable, "-m", "mjhop.cli", "info", str(part)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert info.returncode == 1 and "status: INCOMPLETE" in info.stdout


def test_run_on_the_gait_logs_its_start_and_replays(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``mjhop run --start gait``: from the periodic orbit at v_d (here +0.6 m/s, where the
    standing drop collapses after ~3 s), the same strides with and without --out; the start
    is in the metadata and the replay matches."""
    out = tmp_path / "gait.mcap"
    argv = ["run", "--speed", "0.6", "--start", "gait", "--hops", "3", "--json"]
    assert main([*argv, "--out", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out) == doc
    assert abs(doc["summary"]["speed_error"]) <= 1e-6 and doc["fall"] is None
    log = runlog.read_run(out)
    assert log.run["start"] == "gait" and runlog.replay(out).match
    assert main(["info", str(out)]) == 0
    assert "3 hops asked from the periodic gait" in capsys.readouterr().out
    for speed, msg in (("0.8", "outside the gait table's range"), ("0.3", "")):
        code = main(["run", "--speed", speed, "--start", "gait", "--hops", "1"])
        err = capsys.readouterr().err.strip()
        assert code == (2 if msg else 0) and (msg in err if msg else err == ""), err
    with pytest.raises(ValueError, match="start='up': choose one of drop, gait"):
        runlog.record_run(tmp_path / "up.mcap", v_d=0.0, hops=1, start="up")
    bad = tmp_path / "orbits.json"
    bad.write_text("{")
    monkeypatch.setattr(gait, "ORBITS_JSON", bad)
    with pytest.raises(ValueError, match=r"start 'gait': cannot read .*orbits.json \(JSONDecode"):
        runlog.record_run(tmp_path / "bad.mcap", v_d=0.0, hops=1, start="gait")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gait.mcap", "orbits.json"]


def test_the_sdk_adapter_gives_each_log_its_own_channels(tmp_path: Path) -> None:
    """mjhop.runlog.sdk on the installed foxglove-sdk: two files open at once, a channel of the
    same topic on each, and each file holds its own schema, encoding and message only. (An
    SDK without the private call it relies on fails here with SdkError saying so.)"""
    spec = rs.CHANNELS[rs.STATE_TOPIC]
    options = MCAPWriteOptions(compression=None, profile="")
    opened = [sdk.open_mcap(tmp_path / f"{i}.mcap", options) for i in range(2)]
    channels = [sdk.create_channel(context, rs.STATE_TOPIC, spec) for context, _ in opened]
    for i, channel in enumerate(channels):
        channel.log(b"message %d" % i, 1000 + i)
    for (_, writer), channel in zip(opened, channels):
        writer.close()
        channel.close()
    for i in range(2):
        with (tmp_path / f"{i}.mcap").open("rb") as f:
            got = [(s.name, s.encoding, s.data, c.topic, c.message_encoding, m.data, m.log_time)
                   for s, c, m in make_reader(f).iter_messages()]  # fmt: skip
        want = (spec.schema_name, spec.schema_encoding, spec.schema_data, rs.STATE_TOPIC,
                spec.message_encoding, b"message %d" % i, 1000 + i)  # fmt: skip
        assert got == [want]


def test_an_sdk_without_the_private_call_is_named_in_one_line() -> None:
    """What the adapter says when Context._create_channel is missing: the installed version,
    the missing name, and the fix (a context object lacking it stands in for a changed SDK)."""
    spec = rs.CHANNELS[rs.STATE_TOPIC]
    with pytest.raises(sdk.SdkError) as err:
        sdk.create_channel(cast(Any, object()), rs.STATE_TOPIC, spec)
    message = str(err.value)
    assert "\n" not in message and message.startswith("foxglove-sdk ")
    assert "Context._create_channel is gone" in message and "mjhop/runlog/sdk.py" in message


def rss() -> int:
    """Resident set size of this process, bytes."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_logs_leave_nothing_behind_in_the_foxglove_sdk(tmp_path: Path) -> None:
    """Each log's channels go with it: 600 log files written one after the other leave no
    ``foxglove.Channel`` alive and grow the process by less than 2 kB per log. Measured: 0.04
    kB per log; with ``foxglove.Channel(..., context=...)``, which the SDK keeps in a
    process-wide registry, 12 kB per log and 6 more live channels per log."""

    def write(i: int) -> None:
        with LogWriter(tmp_path / f"r{i % 4}.mcap") as log:
            log.metadata(rs.RUN_META, {"i": i})
            log.states([[float(k)] * 22 for k in range(3)]).publish(3)

    def channels() -> int:
        gc.collect()
        return sum(isinstance(o, foxglove.Channel) for o in gc.get_objects())

    for i in range(50):  # the SDK's and the allocator's own first growth
        write(i)
    n0, rss0 = channels(), rss()
    for i in range(600):
        write(i)
    assert channels() == n0
    assert rss() - rss0 < 600 * 2000


def test_a_full_disk_fails_in_one_line_and_keeps_the_part_file(tmp_path: Path) -> None:
    """The file may grow to 50 kB only (RLIMIT_FSIZE): the run stops at the first flush that
    cannot be written with one line naming the file, and exit status 2; the .part file is
    readable up to where it was cut (inside a chunk that was never closed: truncated)."""
    import resource

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))

    out = tmp_path / "full.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "mjhop.cli", "run", "--hops", "3", "--out", str(out),
         "--flush-every", "0.1"], capture_output=True, text=True, preexec_fn=limit, timeout=120,
    )  # fmt: skip
    last = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode == 2, proc.stderr
    (part,) = tmp_path.glob("full.mcap.*.part")
    assert last.startswith(f"mjhop run: error: cannot write {part}: I/O error")
    assert "Traceback" not in proc.stderr and not out.exists()
    log = runlog.read_run(part, allow_incomplete=True)
    assert log.stop is not None and log.stop.startswith("truncated at byte")
    assert log.end_time >= 0.1  # what the flushes before the full one wrote
    # no stride yet: its channel has no records in the file, and is listed all the same
    assert log.counts[rs.STRIDE_TOPIC] == 0 and len(log.strides["log_time"]) == 0
    assert list(log.counts) == list(rs.CHANNELS) and log.schemas[rs.STRIDE_TOPIC] == "mjhop.Stride"


#: ``mjhop run`` with its log's file descriptor turned into /dev/full (every write: ENOSPC)
#: from the first batch of states on, after the metadata: chunks then fail while messages are
#: logged, where the SDK cannot raise and reports each message on its logger.
_FULL_DISK_RUN = """
import os, sys
from pathlib import Path
from mjhop.cli import main
from mjhop.runlog.writer import LogWriter
states = LogWriter.states
def full(self, rows):
    if not getattr(self, "_full", False):
        self._full = True
        target, dev = str(Path(self.path).resolve()), os.open("/dev/full", os.O_WRONLY)
        for fd in os.listdir("/proc/self/fd"):
            try:
                if os.readlink(f"/proc/self/fd/{fd}") == target:
                    os.dup2(dev, int(fd))
            except OSError:
                pass
        os.close(dev)
    return states(self, rows)
LogWriter.states = full
sys.exit(main(sys.argv[1:]))
"""


def test_a_disk_full_while_messages_are_logged_is_one_line_naming_the_reason(
    tmp_path: Path,
) -> None:
    """Issue 23, finding 12: the SDK's Rust "error logging message" reports (one for each
    message after the failure, 150 000 here) do not reach the user; the error names ENOSPC."""
    out = tmp_path / "full.mcap"
    proc = subprocess.run(
        [sys.executable, "-c", _FULL_DISK_RUN, "run", "--hops", "60", "--flush-every", "100",
         "--state-rate", "10000", "--out", str(out)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    (part,) = tmp_path.glob("full.mcap.*.part")
    assert proc.stderr == f"mjhop run: error: cannot write {part}: No space left on device\n"
    assert not out.exists()


@pytest.mark.parametrize(
    ("report", "reason"),
    [
        ('error logging message: McapError(Io(Os { code: 28, kind: StorageFull, message: "No '
         'space left on device" }))', "No space left on device"),
        ("error logging message: McapError(Io(Custom { kind: Other, error: File too large (os "
         "error 27) }))", "File too large"),
        ("error logging message: McapError(AttemptedWriteAfterFailure)",
         "McapError(AttemptedWriteAfterFailure)"),
    ],
    ids=["os-error", "custom-error", "no-os-error"],
)  # fmt: skip
def test_sink_errors_keep_the_first_report_and_its_reason(report: str, reason: str) -> None:
    import logging

    handler = sdk.capture_sink_errors()
    logger = logging.getLogger(sdk.SINK_LOGGER)
    try:
        logger.warning(report)
        logger.warning("error logging message: McapError(AttemptedWriteAfterFailure)")
        assert handler.count == 2 and handler.reason() == reason
        assert not logger.propagate
    finally:
        sdk.release_sink_errors(handler)
    assert logger.propagate and handler not in logger.handlers


def _edit(name: str, key: str, value: Any) -> Any:
    """A metadata edit for :func:`rewrite`: ``key`` of record ``name`` set to the JSON text
    ``value`` (None: removed)."""

    def edit(record: str, values: dict[str, str]) -> dict[str, str]:
        if record == name:
            values = {k: v for k, v in values.items() if k != key}
            if value is not None:
                values[key] = value
        return values

    return edit


@pytest.mark.parametrize(
    ("record", "key", "value", "needle"),
    [
        (rs.RUN_META, "v_d", None, "v_d = '(missing)' must be a finite number"),
        (rs.RUN_META, "v_d", "null", "v_d = None must be a finite number"),
        (rs.RUN_META, "v_d", '"fast"', "v_d = 'fast' must be"),
        (rs.RUN_META, "seed", "1.5", "seed = 1.5 must be an integer"),
        (rs.RUN_META, "hops", "1000000000000", "must be an integer in 1..100000"),
        (rs.RUN_META, "mjcf_sha256", "7", "mjcf_sha256 = 7 must be 64 hex digits"),
        (rs.GAINS_META, "P", None, "P = '(missing)' must be a finite number"),
        (rs.GAINS_META, "Q", "1.0", "unknown gain(s) ['Q']"),
        (rs.RESULT_META, "wall_time", None, "wall_time = '(missing)' must be a finite number"),
        (rs.INITIAL_META, "x_hat", "[1, 2]", "x_hat = [1, 2] must be a list of 13"),
    ],
)  # fmt: skip
def test_edited_metadata_is_one_line_in_info_and_replay(
    record: str, key: str, value: Any, needle: str, log: runlog.RunLog, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """Issue 23, findings 9 and 10: a log with missing, null or wrong-typed metadata is one
    line naming the field and what it must be, in info and replay (never a default)."""
    edited = tmp_path / "edited.mcap"
    rewrite(log.path, edited, meta=_edit(record, key, value))
    for command in ("info", "replay"):
        assert main([command, str(edited)]) == 2
        out, err = capsys.readouterr()
        assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err


def test_info_checks_the_crcs_the_footer_and_chunk_sizes(
    log: runlog.RunLog, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 23, finding 11: appended garbage, a doubled log, a flipped byte in the footer's
    CRC or in the data are not "complete"; a chunk that declares 400 MB uncompressed is refused
    before it is decompressed."""
    import struct

    data = log.path.read_bytes()
    footer = len(data) - 8 - 29
    summary_start = struct.unpack("<Q", data[footer + 9 : footer + 17])[0]
    flip_crc = bytearray(data)
    flip_crc[-9] ^= 0x01
    flip_data = bytearray(data)
    flip_data[summary_start - 100] ^= 0x01  # in the last chunk or before the data end
    first_chunk = data.index(b"\x06", 8)
    huge = bytearray(data)
    huge[first_chunk + 9 + 16 : first_chunk + 9 + 24] = struct.pack("<Q", 400 << 20)
    cases = {
        "garbage": data + b"garbage\n",
        "doubled": data + data,
        "footer_crc": bytes(flip_crc),
        "data_byte": bytes(flip_data),
        "huge_chunk": bytes(huge),
    }
    assert main(["info", str(log.path)]) == 0
    capsys.readouterr()
    for name, content in cases.items():
        path = tmp_path / f"{name}.mcap"
        path.write_bytes(content)
        rc = main(["info", str(path)])
        out, err = capsys.readouterr()
        assert rc in (1, 2) and "status: complete" not in out, (name, out, err)
        assert "Traceback" not in err and len(err.splitlines()) <= 1, (name, err)


def test_a_model_with_file_assets_is_not_logged_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 23, finding 5 (assets): a log carries the MJCF text alone, so a model that loads a
    mesh or texture file of its own is refused before anything is written (a log whose replay
    depends on a file it does not carry is a lost run), in one line naming the element."""
    from mjhop.cli import main
    from mjhop.params import MODEL_XML, file_assets

    text = MODEL_XML.read_text()
    asset = '<asset><texture name="grain" type="2d" file="grain.png"/></asset>'
    xml = tmp_path / "textured.xml"
    xml.write_text(text.replace("<worldbody>", asset + "<worldbody>", 1))
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "grain.png", np.full((8, 8, 3), 128, np.uint8))  # it compiles
    assert file_assets(xml.read_bytes()) == [("texture", "grain.png")]
    assert file_assets(MODEL_XML.read_bytes()) == []  # the package's model is self-contained
    out = tmp_path / "x.mcap"
    assert main(["run", "--hops", "2", "--xml", str(xml), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "<texture file='grain.png'>" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grain.png", "textured.xml"]
    assert main(["run", "--hops", "2", "--xml", str(xml)]) == 0  # without a log it runs


@pytest.mark.parametrize("start", ["gait", "drop"])
def test_a_feedback_run_is_logged_and_replays_bit_for_bit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], start: str
) -> None:
    """Issue 24: the MCAP log records the stride feedback (the file and the start state before
    its correction) and replay runs it again: MATCH, strides and corrections identical; the
    logged run equals the same run without a log; a log without feedback has no such record."""
    from mjhop.cli import main
    from mjhop.params import asset
    from mjhop.runlog import read_run
    from mjhop.runlog.schema import FEEDBACK_META

    fb = str(asset("feedback.json"))
    out = tmp_path / f"fb_{start}.mcap"
    argv = ["run", "--speed", "0.5", "--start", start, "--hops", "6", "--json", "--feedback", fb]
    assert main([*argv, "--out", str(out)]) == 0
    logged = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    plain = json.loads(capsys.readouterr().out)
    assert logged["strides"] == plain["strides"] and logged["feedback"] == plain["feedback"]
    log = read_run(out)
    assert log.feedback is not None and FEEDBACK_META in log.metadata
    assert main(["replay", str(out)]) == 0
    assert "MATCH" in capsys.readouterr().out
    assert main(["info", str(out)]) == 0
    assert "feedback: on K_v" in capsys.readouterr().out
    assert main(["run", "--hops", "2", "--out", str(tmp_path / "no_fb.mcap")]) == 0
    assert FEEDBACK_META not in read_run(tmp_path / "no_fb.mcap").metadata
