"""What a run log holds: its topics, metadata names, message schemas and their encodings.

``/hopper/state`` (1 kHz) is protobuf: the schema ``mjhop.State`` is a ``FileDescriptorSet``
and every message has the same fields in the same order, so a batch of sampler rows is encoded
in one numpy pass (:func:`encode_states`) and decoded the same way (:func:`decode_states`).
The other channels are JSON with ``jsonschema`` schemas: mjhop's own (``mjhop.Stride``,
``mjhop.Event``) and Foxglove's (``foxglove.FrameTransforms``, ``foxglove.SceneUpdate``,
``foxglove.Log``). JSON floats are written in their shortest exact form (orjson), NaN and
infinities as null.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import orjson
from google.protobuf import descriptor_pb2

from mjhop.sim import Event, ImpactRecord, StrideRecord

STATE_TOPIC = "/hopper/state"
STRIDE_TOPIC = "/hopper/stride"
EVENT_TOPIC = "/hopper/event"
TF_TOPIC = "/hopper/tf"
SCENE_TOPIC = "/hopper/scene"
LOG_TOPIC = "/hopper/log"
WORLD_FRAME = "world"

RUN_META = "mjhop.run"
GAINS_META = "mjhop.gains"
PARAMS_META = "mjhop.params"
INITIAL_META = "mjhop.initial_state"
VERSIONS_META = "mjhop.versions"
RESULT_META = "mjhop.result"
ERROR_META = "mjhop.error"
#: The stride feedback a run used (:mod:`mjhop.feedback`), only in the log of such a run.
FEEDBACK_META = "mjhop.feedback"

#: foxglove.LogLevel values.
LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4


class LogError(ValueError):
    """A file that is not a readable, complete mjhop run log."""


# ---------------------------------------------------------------------------- JSON
def json_clean(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None (JSON has no NaN or infinity).

    Parameters
    ----------
    obj
        A value; dicts, lists and tuples are cleaned recursively (tuples become lists).

    Returns
    -------
    Any
        The cleaned copy (other values as they are).
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_clean(v) for v in obj]
    return obj


def dumps(obj: Any) -> bytes:
    """Compact JSON, floats exact (shortest round-trip form), NaN and infinities as null.

    Parameters
    ----------
    obj
        A JSON-serializable value (orjson's types).

    Returns
    -------
    bytes
        The JSON text, UTF-8.
    """
    return orjson.dumps(obj)


def stamp(t: float) -> dict[str, int]:
    """Simulated time t (s) as a Foxglove time {sec, nsec}.

    Parameters
    ----------
    t
        Simulated time (s).

    Returns
    -------
    dict[str, int]
        ``{"sec": ..., "nsec": ...}``, t rounded to the nanosecond.
    """
    sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


# ---------------------------------------------------------------------------- mjhop.State
#: (field, number of doubles, meaning), in the order of the fields (numbered from 1).
STATE_FIELDS: tuple[tuple[str, int, str], ...] = (
    ("time", 1, "simulated time, s"),
    ("q", 6, "q = [x_A, z_A, th1, th12, th23, th_r], m and rad"),
    ("qdot", 6, "dq/dt, m/s and rad/s"),
    ("torques", 3, "motor torques [M_B, M_C, M_D] of the step that ended here, N m"),
    ("K_v", 1, "speed-loop offset K_v (eq. 22), m"),
    ("x_G", 1, "horizontal position of the centre of mass, m"),
    ("xdot_G", 1, "horizontal velocity of the centre of mass, m/s"),
    ("Pi_A", 1, "angular momentum about the tiptoe A (eq. 14), kg m^2/s"),
    ("E", 1, "total mechanical energy, J"),
)
#: The controller phase, 0 flight, 1 stance: the last field (a uint32).
PHASE_FIELD = "phase"
#: The reader's column order (as the state's JSON messages had them).
STATE_COLUMNS = ("time", "q", "qdot", "phase", "torques", "K_v", "x_G", "xdot_G", "Pi_A", "E")
#: Where each column of a :class:`~mjhop.sim.Sampler` row
#: [time, q, qdot, ctrl, K_v, phase, x_G, xdot_G, Pi_A, E] goes: the doubles in field order.
_ROW_DOUBLES = [*range(17), 18, 19, 20, 21]
_ROW_PHASE = 17

_FIELD = descriptor_pb2.FieldDescriptorProto
_LEN, _I64, _VARINT = 2, 1, 0  # protobuf wire types


def state_descriptor() -> bytes:
    """The ``FileDescriptorSet`` of ``mjhop.State`` (proto3: repeated doubles packed).

    Returns
    -------
    bytes
        The serialized descriptor set: the fields of :data:`STATE_FIELDS`, then ``phase``.
    """
    msg = descriptor_pb2.DescriptorProto(name="State")
    for number, (name, n, _) in enumerate(STATE_FIELDS, start=1):
        label = _FIELD.LABEL_REPEATED if n > 1 else _FIELD.LABEL_OPTIONAL
        msg.field.add(
            name=name, number=number, json_name=name, label=label, type=_FIELD.TYPE_DOUBLE
        )
    msg.field.add(
        name=PHASE_FIELD,
        number=len(STATE_FIELDS) + 1,
        json_name=PHASE_FIELD,
        label=_FIELD.LABEL_OPTIONAL,
        type=_FIELD.TYPE_UINT32,
    )
    proto = descriptor_pb2.FileDescriptorProto(
        name="mjhop/state.proto", package="mjhop", syntax="proto3", message_type=[msg]
    )
    return descriptor_pb2.FileDescriptorSet(file=[proto]).SerializeToString()


def _state_layout() -> tuple[np.dtype, np.ndarray, np.ndarray]:
    """The fixed wire layout of an ``mjhop.State`` message: a numpy record of the values at
    their offsets, and the positions and values of the bytes between them (the field keys and
    the packed lengths). A scalar double is key + 8 bytes; a packed repeated one key + length
    + 8 n bytes; the phase key + one varint byte (0 or 1: written also when 0, which proto3
    readers accept)."""
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    key = bytearray()
    key_pos: list[int] = []

    def put(name: str, fmt: Any, size: int, prefix: bytes) -> None:
        start = len(key_pos) and offsets[-1] + np.dtype(formats[-1]).itemsize
        key_pos.extend(range(start, start + len(prefix)))
        key.extend(prefix)
        names.append(name)
        formats.append(fmt)
        offsets.append(start + len(prefix))

    for number, (name, n, _) in enumerate(STATE_FIELDS, start=1):
        if n == 1:
            put(name, "<f8", 8, bytes([number << 3 | _I64]))
        else:
            put(name, ("<f8", n), 8 * n, bytes([number << 3 | _LEN, 8 * n]))
    put(PHASE_FIELD, "u1", 1, bytes([(len(STATE_FIELDS) + 1) << 3 | _VARINT]))
    size = offsets[-1] + 1
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})
    return dtype, np.array(key_pos), np.frombuffer(bytes(key), np.uint8)


STATE_DTYPE, _KEY_POS, _KEY_BYTES = _state_layout()
#: Bytes per ``mjhop.State`` message.
STATE_SIZE = STATE_DTYPE.itemsize


def encode_states(rows: np.ndarray) -> tuple[bytes, list[int]]:
    """Sampler rows as ``mjhop.State`` messages laid end to end, each ``STATE_SIZE`` bytes
    (the doubles are the rows' own bits), and their log times (the rows' times in ns,
    rounded half to even as ``round`` does).

    Parameters
    ----------
    rows
        Sampler rows [time, q, qdot, ctrl, K_v, phase, x_G, xdot_G, Pi_A, E], shape (N, 22).

    Returns
    -------
    data : bytes
        The N messages end to end, N * ``STATE_SIZE`` bytes.
    log_times : list[int]
        Each row's time in ns.
    """
    if len(rows) == 0:
        return b"", []
    a = np.asarray(rows, dtype=np.float64)
    raw = np.empty((len(a), STATE_SIZE), np.uint8)
    raw[:, _KEY_POS] = _KEY_BYTES
    rec = raw.view(STATE_DTYPE)[:, 0]
    col = 0
    for name, n, _ in STATE_FIELDS:
        rec[name] = a[:, _ROW_DOUBLES[col]] if n == 1 else a[:, _ROW_DOUBLES[col : col + n]]
        col += n
    rec[PHASE_FIELD] = a[:, _ROW_PHASE]
    return raw.tobytes(), np.rint(a[:, 0] * 1e9).astype(np.int64).tolist()


def decode_states(data: bytes) -> dict[str, np.ndarray]:
    """The columns of ``mjhop.State`` messages laid end to end (as :func:`encode_states` writes
    them), in :data:`STATE_COLUMNS` order: float64, (N, n) for the vectors, ``phase`` int64.

    Parameters
    ----------
    data
        The messages end to end.

    Returns
    -------
    dict[str, numpy.ndarray]
        Column name -> its values, one row per message.

    Raises
    ------
    ValueError
        The length is not a multiple of ``STATE_SIZE``, a message's fields are not the
        schema's in order, or a phase is not 0 or 1.
    """
    if len(data) % STATE_SIZE:
        raise ValueError(f"mjhop.State messages are {STATE_SIZE} bytes, got {len(data)} in all")
    raw = np.frombuffer(data, np.uint8).reshape(-1, STATE_SIZE)
    if not np.all(raw[:, _KEY_POS] == _KEY_BYTES):
        raise ValueError("an mjhop.State message whose fields are not the schema's, in order")
    rec = raw.view(STATE_DTYPE)[:, 0]
    if np.any(rec[PHASE_FIELD] > 1):
        raise ValueError("an mjhop.State phase outside 0 (flight), 1 (stance)")
    cols = {name: rec[name].copy() for name, _, _ in STATE_FIELDS}
    cols[PHASE_FIELD] = rec[PHASE_FIELD].astype(np.int64)
    return {name: cols[name] for name in STATE_COLUMNS}


# ---------------------------------------------------------------------------- JSON schemas
def _num(description: str) -> dict[str, Any]:
    return {"type": "number", "description": description}


def _vec(n: int, description: str) -> dict[str, Any]:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


def _fg(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    """A Foxglove-style object schema: every field required (as in the published schemas)."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": list(props),
    }


def _object(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    """An mjhop object schema: every field required, no others allowed."""
    return {**_fg(title, description, props), "additionalProperties": False}


_PHASE = {"type": "integer", "enum": [0, 1], "description": "controller phase: 0 flight, 1 stance"}

STRIDE_SCHEMA = _object(
    "mjhop.Stride",
    "One stride, lift-off to lift-off: the stride record of `mjhop run --json`",
    {
        **{
            f.name: {"type": "integer"} if f.name == "index" else {"type": "number"}
            for f in fields(StrideRecord)
        },
        "impact": _object(
            "mjhop.Impact",
            "The stride's touchdown: the impact record of `mjhop run --json`",
            {f.name: {"type": "number"} for f in fields(ImpactRecord)},
        ),
    },
)

EVENT_SCHEMA = _object(
    "mjhop.Event",
    "A located event and the state there",
    {
        "time": _num("simulated time, s"),
        "kind": {"type": "string", "enum": [e.value for e in Event]},
        "stride": {"type": "integer", "description": "strides completed so far"},
        "detail": {"type": "string", "description": "the reason of a fall, else empty"},
        "q": _vec(6, "q at the event"),
        "qdot": _vec(6, "dq/dt at the event"),
        "K_v": _num("K_v after the event, m"),
        "phase": _PHASE,
    },
)


def _fg_time(title: str = "time") -> dict[str, Any]:
    """A Foxglove time (sec >= 0) or duration (sec of either sign), nsec in [0, 1e9)."""
    sec: dict[str, Any] = (
        {"type": "integer", "minimum": 0} if title == "time" else {"type": "integer"}
    )
    nsec = {"type": "integer", "minimum": 0, "maximum": 999999999}
    return {
        "type": "object",
        "title": title,
        "properties": {"sec": sec, "nsec": nsec},
        "required": ["sec", "nsec"],
    }


def _fg_numbers(title: str, names: str) -> dict[str, Any]:
    return _fg(title, title, {n: {"type": "number"} for n in names})


def _fg_pose() -> dict[str, Any]:
    return _fg(
        "foxglove.Pose",
        "A position and orientation",
        {
            "position": _fg_numbers("foxglove.Vector3", "xyz"),
            "orientation": _fg_numbers("foxglove.Quaternion", "xyzw"),
        },
    )


def _fg_array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


def _fg_primitive(title: str, extra: dict[str, Any]) -> dict[str, Any]:
    props = {"pose": _fg_pose(), "size": _fg_numbers("foxglove.Vector3", "xyz"), **extra}
    return _fg(title, title, {**props, "color": _fg_numbers("foxglove.Color", "rgba")})


FOXGLOVE_SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransforms": _fg(
        "foxglove.FrameTransforms",
        "An array of FrameTransform messages",
        {
            "transforms": _fg_array(
                _fg(
                    "foxglove.FrameTransform",
                    "A transform between two reference frames in 3D space",
                    {
                        "timestamp": _fg_time(),
                        "parent_frame_id": {"type": "string"},
                        "child_frame_id": {"type": "string"},
                        "translation": _fg_numbers("foxglove.Vector3", "xyz"),
                        "rotation": _fg_numbers("foxglove.Quaternion", "xyzw"),
                    },
                )
            )
        },
    ),
    "foxglove.SceneUpdate": _fg(
        "foxglove.SceneUpdate",
        "An update to the entities displayed in a 3D scene",
        {
            "deletions": _fg_array({"type": "object"}),
            "entities": _fg_array(
                _fg(
                    "foxglove.SceneEntity",
                    "A visual element in a 3D scene",
                    {
                        "timestamp": _fg_time(),
                        "frame_id": {"type": "string"},
                        "id": {"type": "string"},
                        "lifetime": _fg_time("duration"),
                        "frame_locked": {"type": "boolean"},
                        "metadata": _fg_array({"type": "object"}),
                        "arrows": _fg_array({"type": "object"}),
                        "cubes": _fg_array(_fg_primitive("foxglove.CubePrimitive", {})),
                        "spheres": _fg_array(_fg_primitive("foxglove.SpherePrimitive", {})),
                        "cylinders": _fg_array(
                            _fg_primitive(
                                "foxglove.CylinderPrimitive",
                                {
                                    "bottom_scale": {"type": "number"},
                                    "top_scale": {"type": "number"},
                                },
                            )
                        ),
                        "lines": _fg_array({"type": "object"}),
                        "triangles": _fg_array({"type": "object"}),
                        "texts": _fg_array({"type": "object"}),
                        "models": _fg_array({"type": "object"}),
                    },
                )
            ),
        },
    ),
    "foxglove.Log": _fg(
        "foxglove.Log",
        "A log message",
        {
            "timestamp": _fg_time(),
            "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5]},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
    ),
}


@dataclass(frozen=True)
class ChannelSpec:
    """A channel's schema (name, encoding, data) and its message encoding.

    Attributes
    ----------
    schema_name
        The schema's name (``mjhop.State``, ``foxglove.Log``, ...).
    schema_encoding
        The schema's encoding: ``"protobuf"`` or ``"jsonschema"``.
    schema_data
        The schema: a serialized ``FileDescriptorSet``, or a JSON schema's text.
    message_encoding
        The messages' encoding: ``"protobuf"`` or ``"json"``.
    """

    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str


def _json(name: str, schema: dict[str, Any]) -> ChannelSpec:
    return ChannelSpec(name, "jsonschema", dumps(schema), "json")


#: topic -> its channel, in the order ``mjhop info`` lists them.
CHANNELS: dict[str, ChannelSpec] = {
    STATE_TOPIC: ChannelSpec("mjhop.State", "protobuf", state_descriptor(), "protobuf"),
    STRIDE_TOPIC: _json("mjhop.Stride", STRIDE_SCHEMA),
    EVENT_TOPIC: _json("mjhop.Event", EVENT_SCHEMA),
    **{
        topic: _json(name, FOXGLOVE_SCHEMAS[name])
        for topic, name in (
            (TF_TOPIC, "foxglove.FrameTransforms"),
            (SCENE_TOPIC, "foxglove.SceneUpdate"),
            (LOG_TOPIC, "foxglove.Log"),
        )
    },
}
