"""Read a run log back: per-channel numpy arrays, metadata and attachments
(:func:`read_run`), also of a truncated, corrupt or aborted file; the metadata of a complete
one alone (:func:`read_summary`)."""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from mjhop.params import Gains
from mjhop.runlog.schema import (
    CHANNELS,
    ERROR_META,
    EVENT_TOPIC,
    GAINS_META,
    INITIAL_META,
    LOG_TOPIC,
    RESULT_META,
    RUN_META,
    SCENE_TOPIC,
    STATE_SIZE,
    STATE_TOPIC,
    STRIDE_TOPIC,
    TF_TOPIC,
    LogError,
    decode_states,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"


def flatten(obj: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one level with dotted keys ({"a": {"b": 1}} -> {"a.b": 1})."""
    out: dict[str, Any] = {}
    for k, v in obj.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _columns(rows: list[dict[str, Any]], log_times: list[int]) -> dict[str, np.ndarray]:
    """Per-field arrays of a channel's messages (nested objects as dotted names)."""
    flat = [flatten(r) for r in rows]
    cols = {k: np.array([r[k] for r in flat]) for k in (flat[0] if flat else {})}
    cols["log_time"] = np.array(log_times, dtype=np.int64)
    return cols


def _seconds(ts: dict[str, int]) -> float:
    return ts["sec"] + ts["nsec"] * 1e-9


@dataclass
class RunLog:
    """A run log read back by :func:`read_run`.

    ``channels[topic]`` maps field names to numpy arrays, one row per message (nested
    objects as dotted names, e.g. ``impact.slip``; every channel has ``log_time`` in ns). The
    transforms have ``time``, ``translation`` (N, bodies, 3) and ``rotation`` (N, bodies, 4, as
    x, y, z, w) with the bodies in ``frame_ids``; the log lines ``time``, ``level``,
    ``message``; the scene updates the numbers of ``entities`` and ``deletions``, and ``scene``
    holds them as decoded JSON. ``complete`` is
    False for a truncated, corrupt or aborted log, and ``stop`` then says where reading stopped.
    """

    path: Path
    complete: bool
    stop: str | None
    metadata: dict[str, dict[str, Any]]
    attachments: dict[str, bytes]
    channels: dict[str, dict[str, np.ndarray]]
    counts: dict[str, int]
    schemas: dict[str, str]
    scene: list[dict[str, Any]]
    frame_ids: list[str]

    @property
    def run(self) -> dict[str, Any]:
        return self.metadata[RUN_META]

    @property
    def gains(self) -> Gains:
        return Gains(**self.metadata[GAINS_META])

    @property
    def initial_state(self) -> np.ndarray:
        return np.array(self.metadata[INITIAL_META]["x_hat"], dtype=float)

    @property
    def mjcf(self) -> bytes:
        name = self.run["mjcf"]
        if name not in self.attachments:
            raise LogError(f"{self.path}: the MJCF attachment {name!r} is missing")
        return self.attachments[name]

    @property
    def result(self) -> dict[str, Any] | None:
        """``mjhop run --json``'s object for a finished run, else None."""
        meta = self.metadata.get(RESULT_META)
        return meta["result"] if meta else None

    @property
    def state(self) -> dict[str, np.ndarray]:
        return self.channels.get(STATE_TOPIC, {})

    @property
    def strides(self) -> dict[str, np.ndarray]:
        return self.channels.get(STRIDE_TOPIC, {})

    @property
    def events(self) -> dict[str, np.ndarray]:
        return self.channels.get(EVENT_TOPIC, {})

    @property
    def end_time(self) -> float:
        """Simulated time of the last readable state message (0 if none)."""
        t = self.state.get("time")
        return float(t[-1]) if t is not None and len(t) else 0.0


class _Collector:
    """Decodes the records of a stream into a :class:`RunLog`'s parts: JSON messages as they
    come, the ``mjhop.State`` messages (protobuf) kept as bytes and decoded together."""

    def __init__(self) -> None:
        self.schema_names: dict[int, str] = {}
        self.topics: dict[int, str] = {}
        self.encodings: dict[int, str] = {}
        self.schemas: dict[str, str] = {}
        self.rows: dict[str, list[dict[str, Any]]] = {}
        self.states: list[bytes] = []
        self.times: dict[str, list[int]] = {}
        self.metadata: dict[str, dict[str, Any]] = {}
        self.attachments: dict[str, bytes] = {}

    def consume(self, stream: IO[bytes]) -> str | None:
        """Read records to the end; None if the file is a whole MCAP, else where it stops
        ("truncated" if the file ends inside a record, else "corrupt")."""
        size = os.fstat(stream.fileno()).st_size
        records: Iterator[Any] = iter(StreamReader(stream, validate_crcs=True).records)
        while True:
            start = stream.tell()
            try:
                record = next(records)
            except StopIteration:
                return None
            except Exception as exc:  # any decoding failure of damaged bytes
                what = "truncated" if _ends_inside(stream, start, size) else "corrupt"
                detail = f" ({type(exc).__name__}: {exc})" if str(exc) else ""
                return f"{what} at byte {start}{detail}"  # where the failing record starts
            try:
                self._add(record)
            except (ValueError, KeyError, TypeError) as exc:
                return f"corrupt record at byte {stream.tell()} ({type(exc).__name__}: {exc})"

    def _add(self, record: Any) -> None:
        if isinstance(record, Message):
            self._message(record)
        elif isinstance(record, Schema):
            self.schema_names[record.id] = record.name
        elif isinstance(record, Channel):
            if record.id not in self.topics:
                self.topics[record.id] = record.topic
                self.encodings[record.id] = record.message_encoding
                self.schemas[record.topic] = self.schema_names.get(record.schema_id, "")
                self.rows[record.topic] = []
                self.times[record.topic] = []
        elif isinstance(record, Metadata):
            self.metadata[record.name] = {k: json.loads(v) for k, v in record.metadata.items()}
        elif isinstance(record, Attachment):
            self.attachments[record.name] = bytes(record.data)

    def _message(self, record: Message) -> None:
        topic, encoding = self.topics[record.channel_id], self.encodings[record.channel_id]
        if encoding == "json":
            self.rows[topic].append(json.loads(record.data))
        elif topic == STATE_TOPIC and encoding == CHANNELS[STATE_TOPIC].message_encoding:
            if len(record.data) != STATE_SIZE:
                raise ValueError(f"an mjhop.State message of {len(record.data)} bytes")
            self.states.append(record.data)
        else:
            raise ValueError(f"{topic} messages in {encoding!r}, not a run log's encoding")
        self.times[topic].append(record.log_time)


def _ends_inside(stream: IO[bytes], start: int, size: int) -> bool:
    """Does the file end inside the record at ``start``? (Also when its length is still the
    writer's placeholder, 2^64 - 1, for a chunk that was never closed.)"""
    stream.seek(start)
    head = stream.read(9)
    if len(head) < 9:
        return True
    (length,) = struct.unpack("<Q", head[1:])
    return start + 9 + length > size


def _channel_columns(topic: str, col: _Collector) -> dict[str, np.ndarray]:
    rows, times = col.rows.get(topic, []), col.times.get(topic, [])
    if topic == STATE_TOPIC and col.states:
        return {**decode_states(b"".join(col.states)), "log_time": np.array(times, np.int64)}
    if topic == TF_TOPIC:
        rows = [
            {
                "time": _seconds(r["transforms"][0]["timestamp"]),
                "translation": [[tf["translation"][c] for c in "xyz"] for tf in r["transforms"]],
                "rotation": [[tf["rotation"][c] for c in "xyzw"] for tf in r["transforms"]],
            }
            for r in rows
        ]
    elif topic == SCENE_TOPIC:
        rows = [{"entities": len(r["entities"]), "deletions": len(r["deletions"])} for r in rows]
    elif topic == LOG_TOPIC:
        rows = [
            {"time": _seconds(r["timestamp"]), "level": r["level"], "message": r["message"]}
            for r in rows
        ]
    return _columns(rows, times)


def read_run(path: str | Path, allow_incomplete: bool = False) -> RunLog:
    """Read a run log into per-channel numpy arrays plus metadata.

    A truncated, corrupt or aborted log (no ``mjhop.result``) raises :class:`LogError` unless
    ``allow_incomplete``: then what is readable is returned, ``complete`` is False and
    ``stop`` says where and why reading stopped."""
    path = Path(path)
    try:
        stream = path.open("rb")
    except OSError as exc:
        raise LogError(f"cannot read {path}: {exc.strerror}") from None
    with stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogError(f"{path} is not an MCAP file")
        stream.seek(0)
        col = _Collector()
        stop = col.consume(stream)
    if RUN_META not in col.metadata:
        why = f"; {stop}" if stop else ""
        raise LogError(f"{path} is not an mjhop run log (no {RUN_META} metadata{why})")
    if stop is None and RESULT_META not in col.metadata:
        error = col.metadata.get(ERROR_META, {}).get("error")
        stop = f"the run was aborted: {error}" if error else "the run did not finish"
    # every channel of CHANNELS, in that order, also one without messages (its records come
    # with its first message), then any other channel of the file
    topics = list({**CHANNELS, **col.times})
    try:
        channels = {t: _channel_columns(t, col) for t in topics}
    except ValueError as exc:
        raise LogError(f"{path}: {exc}") from None
    schemas = {t: col.schemas[t] if t in col.schemas else CHANNELS[t].schema_name for t in topics}
    tf = col.rows.get(TF_TOPIC)
    log = RunLog(
        path=path,
        complete=stop is None,
        stop=stop,
        metadata=col.metadata,
        attachments=col.attachments,
        channels=channels,
        counts={t: len(col.times.get(t, [])) for t in topics},
        schemas=schemas,
        scene=col.rows.get(SCENE_TOPIC, []),
        frame_ids=[f["child_frame_id"] for f in tf[0]["transforms"]] if tf else [],
    )
    if stop is not None and not allow_incomplete:
        raise LogError(
            f"{path} is incomplete: {stop} (state readable up to t = {log.end_time:.3f} s)"
        )
    return log


def read_summary(path: str | Path) -> dict[str, dict[str, Any]] | None:
    """The metadata of a complete log (via the file's summary section, without reading the
    messages), or None if the file is missing, incomplete or not an mjhop log."""
    try:
        with Path(path).open("rb") as stream:
            reader = make_reader(stream)
            meta = {m.name: {k: json.loads(v) for k, v in m.metadata.items()}
                    for m in reader.iter_metadata()}  # fmt: skip
    except Exception:  # a missing, damaged or foreign file: the caller re-creates it
        return None
    return meta if RUN_META in meta and RESULT_META in meta else None
