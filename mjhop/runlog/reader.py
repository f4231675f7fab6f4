"""Read a run log back: per-channel numpy arrays, metadata and attachments
(:func:`read_run`), also of a truncated, corrupt or aborted file; the metadata of a complete
one alone (:func:`read_summary`)."""

from __future__ import annotations

import json
import math
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from mjhop.feedback import FeedbackError, StrideFeedback, feedback_from_doc
from mjhop.params import Gains
from mjhop.runlog.schema import (
    CHANNELS,
    ERROR_META,
    EVENT_TOPIC,
    FEEDBACK_META,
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
#: The largest chunk a log may declare (uncompressed), checked before it is decompressed: the
#: writer closes a chunk at 4 MiB (:data:`mjhop.runlog.writer.CHUNK_SIZE`) or at a flush.
MAX_CHUNK_SIZE = 64 << 20
#: The most strides a log may ask to replay (``mjhop run --hops`` allows as many).
MAX_LOG_HOPS = 100_000
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
_CHUNK_OP, _FOOTER_OP, _DATA_END_OP = 0x06, 0x02, 0x0F


def _crc(stream: IO[bytes], start: int, end: int) -> int:
    stream.seek(start)
    crc, left = 0, end - start
    while left > 0:
        block = stream.read(min(left, 1 << 20))
        if not block:
            break
        crc, left = zlib.crc32(block, crc), left - len(block)
    return crc


def check_integrity(stream: IO[bytes], size: int) -> str | None:
    """The MCAP checks the stream reader does not make: every chunk's declared uncompressed size
    (before anything is decompressed), then for a file that claims to be whole, its footer at
    the very end (no bytes appended), the summary CRC and the data section CRC.

    Parameters
    ----------
    stream
        The log, opened for binary reading and seekable (its position is moved).
    size
        The file's size (bytes).

    Returns
    -------
    str or None
        The reason the file is damaged and where (a chunk too large, bytes after the end, a
        corrupt footer, a CRC mismatch), or None if these checks pass.
    """
    pos, op = len(MCAP_MAGIC), -1
    while pos + 9 <= size:  # top-level records: opcode, length, body
        stream.seek(pos)
        head = stream.read(9)
        op, length = head[0], struct.unpack("<Q", head[1:])[0]
        if op == _CHUNK_OP:
            body = stream.read(24)
            if len(body) == 24:
                (uncompressed,) = struct.unpack("<Q", body[16:24])
                if uncompressed > MAX_CHUNK_SIZE and length != (1 << 64) - 1:
                    return (f"corrupt at byte {pos} (a chunk declares {uncompressed} bytes "
                            f"uncompressed; at most {MAX_CHUNK_SIZE})")  # fmt: skip
        if op == _FOOTER_OP or length > size:
            break
        pos += 9 + length
    if op == _FOOTER_OP and pos + _FOOTER.size + len(MCAP_MAGIC) != size:
        return f"corrupt at byte {pos + _FOOTER.size + len(MCAP_MAGIC)} (bytes after the log's end)"
    if size < 2 * len(MCAP_MAGIC) + _FOOTER.size:
        return None
    stream.seek(size - len(MCAP_MAGIC) - _FOOTER.size)
    tail = stream.read(_FOOTER.size + len(MCAP_MAGIC))
    if tail[-len(MCAP_MAGIC) :] != MCAP_MAGIC:
        return None  # no footer at the end: the stream reader reports where it stops
    op, length, summary_start, _, summary_crc = _FOOTER.unpack(tail[: _FOOTER.size])
    footer = size - len(MCAP_MAGIC) - _FOOTER.size
    if op != _FOOTER_OP or length != 20 or summary_start > footer:
        return f"corrupt footer at byte {footer}"
    if pos != footer:
        return f"corrupt at byte {pos} (bytes after the end of the log, or a damaged record)"
    if summary_crc and _crc(stream, summary_start or footer, size - 12) != summary_crc:
        return f"corrupt summary (CRC mismatch, bytes {summary_start}..{footer})"
    data_end = (summary_start or footer) - 13
    stream.seek(data_end)
    record = stream.read(13)
    if len(record) == 13 and record[0] == _DATA_END_OP:
        (data_crc,) = struct.unpack("<I", record[9:])
        if data_crc and _crc(stream, 0, data_end) != data_crc:
            return f"corrupt data section (CRC mismatch, bytes 0..{data_end})"
    return None


def flatten(obj: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one level with dotted keys ({"a": {"b": 1}} -> {"a.b": 1}).

    Parameters
    ----------
    obj
        The nested dict.
    prefix
        Put in front of every key.

    Returns
    -------
    dict[str, Any]
        The flat dict.
    """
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

    Attributes
    ----------
    path
        The log file.
    complete
        Whether the log is whole and its run finished.
    stop
        Where and why reading stopped (None for a complete log).
    metadata
        The metadata records by name (``mjhop.run``, ``mjhop.gains``, ...), decoded from JSON.
    attachments
        The attachments by name (the MJCF of the run).
    channels
        Per topic, the field arrays of its messages.
    counts
        Per topic, the number of messages read.
    schemas
        Per topic, its schema's name.
    scene
        The scene updates, as decoded JSON.
    frame_ids
        The bodies of the transforms, in their order.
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
        """The run's metadata ``mjhop.run`` (v_d, hops, seed, rates, time step, MJCF name)."""
        return self.metadata[RUN_META]

    @property
    def gains(self) -> Gains:
        """The run's gains (the ``mjhop.gains`` metadata)."""
        return Gains(**self.metadata[GAINS_META])

    @property
    def initial_state(self) -> np.ndarray:
        """The initial state x_hat = [q, qdot, K_v], shape (13,), of the metadata."""
        return np.array(self.metadata[INITIAL_META]["x_hat"], dtype=float)

    @property
    def feedback(self) -> StrideFeedback | None:
        """The stride feedback the run used (the ``mjhop.feedback`` metadata), or None.

        Raises
        ------
        LogError
            If the recorded feedback is not a valid feedback file.
        """
        meta = self.metadata.get(FEEDBACK_META)
        if meta is None:
            return None
        try:
            return feedback_from_doc(meta["file"])
        except (FeedbackError, KeyError, TypeError) as exc:
            raise LogError(f"{self.path}: metadata {FEEDBACK_META}: {exc}") from None

    @property
    def start_state(self) -> np.ndarray:
        """The state a replay resets to: the initial state, or with a stride feedback the one
        before the start's correction (which the replay makes again), shape (13,)."""
        if FEEDBACK_META in self.metadata:
            return np.array(self.metadata[FEEDBACK_META]["x_hat_paper"], dtype=float)
        return self.initial_state

    @property
    def mjcf(self) -> bytes:
        """The MJCF the run used, the log's attachment (a :class:`LogError` if missing)."""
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
        """The ``/hopper/state`` channel's arrays (empty if it has none)."""
        return self.channels.get(STATE_TOPIC, {})

    @property
    def strides(self) -> dict[str, np.ndarray]:
        """The ``/hopper/stride`` channel's arrays (empty if it has none)."""
        return self.channels.get(STRIDE_TOPIC, {})

    @property
    def events(self) -> dict[str, np.ndarray]:
        """The ``/hopper/event`` channel's arrays (empty if it has none)."""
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
        damage = check_integrity(stream, size)
        stream.seek(0)
        if damage is not None and "chunk declares" in damage:
            return damage  # nothing is decompressed
        records: Iterator[Any] = iter(StreamReader(stream, validate_crcs=True).records)
        while True:
            start = stream.tell()
            try:
                record = next(records)
            except StopIteration:
                return damage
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

    Parameters
    ----------
    path
        The log file (.mcap, or a .mcap.part).
    allow_incomplete
        Whether a truncated, corrupt or aborted log is returned as far as it is readable, with
        ``complete`` False and ``stop`` saying where and why reading stopped.

    Returns
    -------
    RunLog
        The log.

    Raises
    ------
    LogError
        If the file cannot be read, is not an MCAP file or not an mjhop run log, its metadata
        is missing or of the wrong type (:func:`check_metadata`), a channel cannot be decoded,
        or, unless ``allow_incomplete``, the log is truncated, corrupt or aborted (no
        ``mjhop.result``).
    """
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
    check_metadata(path, col.metadata)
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


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


#: The run metadata a log must hold, with a check and what it must be.
_RUN_FIELDS: dict[str, tuple[Any, str]] = {
    "v_d": (_number, "a finite number"),
    "hops": (lambda x: isinstance(x, int) and not isinstance(x, bool)
             and 1 <= x <= MAX_LOG_HOPS, f"an integer in 1..{MAX_LOG_HOPS}"),
    "seed": (lambda x: isinstance(x, int) and not isinstance(x, bool), "an integer"),
    "state_rate": (lambda x: _number(x) and x > 0, "a positive number"),
    "frame_rate": (lambda x: _number(x) and x > 0, "a positive number"),
    "timestep": (lambda x: _number(x) and x > 0, "a positive number"),
    "mjcf": (lambda x: isinstance(x, str) and x != "", "a file name"),
    "mjcf_sha256": (lambda x: isinstance(x, str) and len(x) == 64
                    and all(c in "0123456789abcdef" for c in x), "64 hex digits"),
}  # fmt: skip


def check_metadata(path: Path, meta: dict[str, dict[str, Any]]) -> None:
    """A one-line :class:`LogError` for metadata that is missing or of the wrong type (an
    edited log): never a silent default.

    Parameters
    ----------
    path
        The log file, for the message.
    meta
        The log's metadata records by name; it must hold ``mjhop.run``.

    Raises
    ------
    LogError
        Naming the record, the key and what it must be, for a missing or bad run field, an
        unknown or non-finite gain, an initial state that is not 13 finite numbers, or a bad
        result record.
    """

    def bad(record: str, key: str, what: str) -> LogError:
        value = meta.get(record, {}).get(key, "(missing)")
        shown = repr(value)[:60]
        return LogError(f"{path}: metadata {record} {key} = {shown} must be {what}")

    run = meta[RUN_META]
    for key, (ok, what) in _RUN_FIELDS.items():
        if key not in run or not ok(run[key]):
            raise bad(RUN_META, key, what)
    names = [f.name for f in fields(Gains)]
    if GAINS_META in meta:
        gains = meta[GAINS_META]
        extra = sorted(set(gains) - set(names))
        if extra:
            raise LogError(f"{path}: metadata {GAINS_META} has unknown gain(s) {extra}")
        for name in names:
            if not _number(gains.get(name)):
                raise bad(GAINS_META, name, "a finite number")
    if INITIAL_META in meta:
        x = meta[INITIAL_META].get("x_hat")
        if not (isinstance(x, list) and len(x) == 13 and all(map(_number, x))):
            raise bad(INITIAL_META, "x_hat", "a list of 13 finite numbers")
    if FEEDBACK_META in meta:
        record = meta[FEEDBACK_META]
        x = record.get("x_hat_paper")
        if not (isinstance(x, list) and len(x) == 13 and all(map(_number, x))):
            raise bad(FEEDBACK_META, "x_hat_paper", "a list of 13 finite numbers")
        if not isinstance(record.get("file"), dict):
            raise bad(FEEDBACK_META, "file", "a feedback file's object")
    if RESULT_META in meta:
        result = meta[RESULT_META]
        if not _number(result.get("wall_time")):
            raise bad(RESULT_META, "wall_time", "a finite number")
        if not isinstance(result.get("result"), dict):
            raise bad(RESULT_META, "result", "an object")


def read_summary(path: str | Path) -> dict[str, dict[str, Any]] | None:
    """The metadata of a complete log (via the file's summary section, without reading the
    messages).

    Parameters
    ----------
    path
        The log file.

    Returns
    -------
    dict[str, dict[str, Any]] or None
        The metadata records by name, or None if the file is missing, incomplete or not an
        mjhop log.
    """
    try:
        with Path(path).open("rb") as stream:
            reader = make_reader(stream)
            meta = {m.name: {k: json.loads(v) for k, v in m.metadata.items()}
                    for m in reader.iter_metadata()}  # fmt: skip
    except Exception:  # a missing, damaged or foreign file: the caller re-creates it
        return None
    return meta if RUN_META in meta and RESULT_META in meta else None
