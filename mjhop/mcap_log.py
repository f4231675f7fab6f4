"""Run logs in MCAP: record a run, read it back, describe it, replay it.

A log holds JSON messages (``jsonschema`` schemas) on these channels (topic: schema):

* ``/hopper/state``: ``mjhop.State``, the state on a grid of simulated time (default 1 kHz):
  time, q, qdot, phase (0 flight, 1 stance), torques (the motor torques of the step that ended
  there), K_v, x_G, xdot_G, Pi_A, E;
* ``/hopper/stride``: ``mjhop.Stride``, one per lift-off: the stride record of
  ``mjhop run --json`` with the touchdown's impact record under ``impact``;
* ``/hopper/event``: ``mjhop.Event``, every touchdown, lift-off, split stance and fall, with its
  time and the state there;
* ``/hopper/tf``: ``foxglove.FrameTransforms``, world -> body frames (default 100 Hz);
* ``/hopper/scene``: ``foxglove.SceneUpdate``, the segment shapes in their body frames (once);
* ``/hopper/log``: ``foxglove.Log``, the events as log lines.

Metadata records ``mjhop.run`` (v_d, hops, case, seed, rates, time step, MJCF name and sha256),
``mjhop.gains``, ``mjhop.params``, ``mjhop.initial_state``, ``mjhop.versions`` (values are JSON
texts, floats exact) and, once the run has finished, ``mjhop.result`` (``mjhop run --json``'s
object, wall time); an aborted run gets ``mjhop.error`` instead. The attachment is the exact MJCF
the run was compiled from. Message log times are simulated time in nanoseconds.

Crash safety: a log is written to ``FILE.part`` and renamed to ``FILE`` only when the run has
finished, so a file under its final name is whole. The writer is finished in ``finally`` on any
error (the ``.part`` file stays, readable, without ``mjhop.result``). Every ``flush_every`` of
simulated time (0.1 s) the open chunk is closed and the file flushed before progress is
reported, so a process killed with SIGKILL leaves a ``.part`` file readable up to at least the
last progress it reported.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import json
import math
import os
import platform
import re
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, fields
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import IO, Any

import foxglove
import mujoco
import numpy as np
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from mjhop.gait import start_state
from mjhop.params import BODIES, MODEL_XML, Gains, ModelError, check_structure
from mjhop.sim import (
    MAX_STRIDE_TIME,
    Event,
    ImpactRecord,
    RunResult,
    Sampler,
    SimulationError,
    Simulator,
    StrideRecord,
)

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

PART_SUFFIX = ".part"
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Chunks are closed at every flush; this only bounds a chunk if flushes are rare.
CHUNK_SIZE = 4 << 20
#: Seed of the run: the simulation is deterministic and has no noise source.
SEED = 0

#: foxglove.LogLevel values.
LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4

ProgressCallback = Callable[[float, int], None]


class LogError(ValueError):
    """A file that is not a readable, complete mjhop run log."""


# ---------------------------------------------------------------------------- JSON
def _load_orjson() -> Any:
    try:
        return importlib.import_module("orjson")
    except ImportError:
        return None


_ORJSON: Any = _load_orjson()


def json_clean(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None (JSON has no NaN or infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_clean(v) for v in obj]
    return obj


def dumps_std(obj: Any) -> bytes:
    """Compact JSON with the standard library; floats exact, NaN and infinities as null."""
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:
        return json.dumps(json_clean(obj), separators=(",", ":"), allow_nan=False).encode()


def dumps(obj: Any) -> bytes:
    """Compact JSON, floats exact (shortest round-trip form), NaN and infinities as null.

    Uses ``orjson`` where it is installed (about 5x faster on the state messages), else
    :func:`dumps_std`; the two give the same values.
    """
    if _ORJSON is not None:
        return bytes(_ORJSON.dumps(obj))
    return dumps_std(obj)


# ---------------------------------------------------------------------------- schemas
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

STATE_SCHEMA = _object(
    "mjhop.State",
    "Hopper state at one instant of simulated time",
    {
        "time": _num("simulated time, s"),
        "q": _vec(6, "q = [x_A, z_A, th1, th12, th23, th_r], m and rad"),
        "qdot": _vec(6, "dq/dt, m/s and rad/s"),
        "phase": _PHASE,
        "torques": _vec(3, "motor torques [M_B, M_C, M_D] of the step that ended here, N m"),
        "K_v": _num("speed-loop offset K_v (eq. 22), m"),
        "x_G": _num("horizontal position of the centre of mass, m"),
        "xdot_G": _num("horizontal velocity of the centre of mass, m/s"),
        "Pi_A": _num("angular momentum about the tiptoe A (eq. 14), kg m^2/s"),
        "E": _num("total mechanical energy, J"),
    },
)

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

#: topic -> (schema name, schema).
CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    STATE_TOPIC: ("mjhop.State", STATE_SCHEMA),
    STRIDE_TOPIC: ("mjhop.Stride", STRIDE_SCHEMA),
    EVENT_TOPIC: ("mjhop.Event", EVENT_SCHEMA),
    TF_TOPIC: ("foxglove.FrameTransforms", FOXGLOVE_SCHEMAS["foxglove.FrameTransforms"]),
    SCENE_TOPIC: ("foxglove.SceneUpdate", FOXGLOVE_SCHEMAS["foxglove.SceneUpdate"]),
    LOG_TOPIC: ("foxglove.Log", FOXGLOVE_SCHEMAS["foxglove.Log"]),
}


def stamp(t: float) -> dict[str, int]:
    """Simulated time t (s) as a Foxglove time {sec, nsec}."""
    sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


# ---------------------------------------------------------------------------- model
def compile_mjcf(xml: bytes, name: str = "hopper.xml") -> mujoco.MjModel:
    """Compile an MJCF text (a log's attachment) and check that it is the hopper."""
    try:
        model = mujoco.MjModel.from_xml_string(xml.decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        lines = str(exc).strip().splitlines()
        raise ModelError(f"malformed MJCF {name}: {lines[0] if lines else 'parse error'}") from None
    check_structure(model)
    return model


def versions(sim: Simulator) -> dict[str, str]:
    """Versions of what produced a log (and the simulator backend, bit-identical either way)."""
    return {
        "mjhop": importlib_metadata.version("mjhop"),
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
        "mcap": importlib_metadata.version("mcap"),
        "foxglove-sdk": importlib_metadata.version("foxglove-sdk"),
        "numpy": np.__version__,
        "backend": sim.backend,
    }


class _Probe:
    """Body poses at a configuration q, computed by ``mj_kinematics`` on a separate ``MjData``,
    so that logging cannot perturb the simulation (the simulator's own derived fields are one
    step stale after ``mj_step2``; the state's derived quantities come from the simulator's
    :class:`~mjhop.sim.Sampler`, on a separate ``MjData`` too). The numpy views are made once:
    each attribute access builds a new one."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = p = mujoco.MjData(model)
        self.bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in BODIES]
        self._qpos, self._xpos, self._xquat = p.qpos, p.xpos, p.xquat

    def update(self, qpos: list[float]) -> None:
        """Set q and compute the body poses."""
        self._qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)

    def transforms(self, t: float) -> dict[str, Any]:
        """foxglove.FrameTransforms: world -> each body frame."""
        ts = stamp(t)
        xpos, xquat = self._xpos.tolist(), self._xquat.tolist()
        out = []
        for name, i in zip(BODIES, self.bodies):
            x, y, z = xpos[i]
            w, qx, qy, qz = xquat[i]
            out.append(
                {
                    "timestamp": ts,
                    "parent_frame_id": WORLD_FRAME,
                    "child_frame_id": name,
                    "translation": {"x": x, "y": y, "z": z},
                    "rotation": {"x": qx, "y": qy, "z": qz, "w": w},
                }
            )
        return {"transforms": out}


def _xyz(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}


def _geom_pose(model: mujoco.MjModel, g: int, offset: float = 0.0) -> dict[str, Any]:
    """foxglove.Pose of geom g (or of the point ``offset`` along its axis) in its body frame."""
    quat = model.geom_quat[g]
    shift = np.zeros(3)
    mujoco.mju_rotVecQuat(shift, np.array([0.0, 0.0, offset]), quat)
    w, qx, qy, qz = quat.tolist()
    return {
        "position": _xyz(*(model.geom_pos[g] + shift).tolist()),
        "orientation": {"x": qx, "y": qy, "z": qz, "w": w},
    }


def _geom_primitives(model: mujoco.MjModel, g: int) -> dict[str, list[dict[str, Any]]]:
    """Geom g as Foxglove primitives: a capsule is a cylinder and two spheres; the floor plane
    a thin 40 m x 1 m slab under z = its height."""
    mat = int(model.geom_matid[g])
    r, gr, b, a = (model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]).tolist()
    color = {"r": r, "g": gr, "b": b, "a": a}
    size = model.geom_size[g].tolist()
    typ = int(model.geom_type[g])
    out: dict[str, list[dict[str, Any]]] = {"cubes": [], "spheres": [], "cylinders": []}
    if typ == mujoco.mjtGeom.mjGEOM_PLANE:
        x, y, z = model.geom_pos[g].tolist()
        level = {
            "position": _xyz(x, y, z - 0.001),
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        }
        out["cubes"].append({"pose": level, "size": _xyz(40.0, 1.0, 0.002), "color": color})
    elif typ == mujoco.mjtGeom.mjGEOM_SPHERE:
        d = 2 * size[0]
        out["spheres"].append({"pose": _geom_pose(model, g), "size": _xyz(d, d, d), "color": color})
    elif typ in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        d, h = 2 * size[0], 2 * size[1]
        out["cylinders"].append(
            {
                "pose": _geom_pose(model, g),
                "size": _xyz(d, d, h),
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": color,
            }
        )
        if typ == mujoco.mjtGeom.mjGEOM_CAPSULE:
            for end in (-size[1], size[1]):
                pose = _geom_pose(model, g, end)
                out["spheres"].append({"pose": pose, "size": _xyz(d, d, d), "color": color})
    elif typ == mujoco.mjtGeom.mjGEOM_BOX:
        dims = _xyz(*(2 * s for s in size))
        out["cubes"].append({"pose": _geom_pose(model, g), "size": dims, "color": color})
    return out


def scene(model: mujoco.MjModel) -> dict[str, Any]:
    """foxglove.SceneUpdate: one entity per body (and the world), its geoms as primitives in
    the body's frame, shown until replaced (lifetime 0)."""
    prims: dict[int, dict[str, list[dict[str, Any]]]] = {}
    for g in range(model.ngeom):
        lists = prims.setdefault(
            int(model.geom_bodyid[g]), {"cubes": [], "spheres": [], "cylinders": []}
        )
        for kind, items in _geom_primitives(model, g).items():
            lists[kind].extend(items)
    entities = []
    for body, lists in prims.items():
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) if body else WORLD_FRAME
        entities.append(
            {
                "timestamp": stamp(0.0),
                "frame_id": name,
                "id": name,
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": True,
                "metadata": [],
                "arrows": [],
                **lists,
                "lines": [],
                "triangles": [],
                "texts": [],
                "models": [],
            }
        )
    return {"deletions": [], "entities": entities}


# ---------------------------------------------------------------------------- writing
class _LogWriter:
    """An MCAP file with this log's channels: chunked, zstd, JSON messages.

    Written with the Foxglove SDK's writer (Rust): 1.2 us per message, against 7 us for the
    ``mcap`` package's Python ``Writer``, which alone made a 1 kHz state log cost 0.2 of the
    simulation's time (bench/bench_log.py). The ``mcap`` package reads the files. One SDK
    ``Context`` per log keeps its channels apart from any other log in the process. The
    channels are the SDK's typed ``BaseChannel``, made by ``Context._create_channel`` (what
    ``foxglove.Channel`` does inside): ``foxglove.Channel`` objects stay in a process-wide
    registry that closing does not empty (15 kB per log, schemas included, in a batch worker),
    and ``BaseChannel.log`` skips ``Channel.log``'s dispatch on the message type (1 us per
    message). The SDK reports a failed write (disk full, file too large) as a RuntimeError at
    the next flush or metadata write (messages are written with their chunk); it is raised as
    an ``OSError`` naming the file, and ``failed`` stays set: the file takes no more writes."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.failed = False
        try:
            self._open(path)
        except OSError as exc:  # "No such file or directory (os error 2)"
            reason = exc.strerror or re.sub(r" \(os error \d+\)$", "", str(exc))
            raise OSError(f"cannot write {path}: {reason}") from None

    def _open(self, path: Path) -> None:
        self.context = foxglove.Context()
        options = MCAPWriteOptions(
            compression=MCAPCompression.Zstd,
            chunk_size=CHUNK_SIZE,
            compression_level=1,  # smaller and faster than the default 3 on these messages
            compression_threads=0,  # single-threaded: deterministic and no extra cores
            profile="",
        )
        self.writer = foxglove.open_mcap(
            path, allow_overwrite=True, context=self.context, writer_options=options
        )
        self.channels = {
            topic: self.context._create_channel(
                topic,
                message_encoding="json",
                schema=foxglove.Schema(name=name, encoding="jsonschema", data=dumps(schema)),
            )
            for topic, (name, schema) in CHANNELS.items()
        }
        #: topic -> log(data, log_time in ns)
        self.publish: dict[str, Callable[[bytes, int], None]] = {
            topic: ch.log for topic, ch in self.channels.items()
        }

    def message(self, topic: str, t: float, payload: dict[str, Any]) -> None:
        self.publish[topic](dumps(payload), round(t * 1e9))

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        with self._writing():
            self.writer.write_metadata(name, {k: dumps(v).decode() for k, v in values.items()})

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        with self._writing():
            self.writer.attach(
                log_time=0, create_time=0, name=name, media_type=media_type, data=data
            )

    def flush(self) -> None:
        """Close the open chunk and flush the file."""
        with self._writing():
            self.writer.flush()

    @contextlib.contextmanager
    def _writing(self) -> Iterator[None]:
        try:
            yield
        except RuntimeError as exc:  # "FoxgloveError: MCAP error: I/O error from writing..."
            self.failed = True
            reason = str(exc).removeprefix("FoxgloveError: ").removeprefix("MCAP error: ")
            raise OSError(f"cannot write {self.path}: {reason}") from None

    def __enter__(self) -> _LogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: Any) -> None:
        """Write the summary and close the file (also after an error: then a failure to close
        does not hide that error), then the channels."""
        try:
            with self._writing():
                self.writer.close()
        except OSError:
            if exc_type is None:
                raise
        finally:
            for channel in self.channels.values():
                channel.close()


_STATES, _FRAMES, _MESSAGE, _FLUSH = range(4)
_Item = tuple[Any, ...]


class _Recorder:
    """Writes the messages of a run as it is simulated: the state and frames at the sample
    times, the events and strides, flushes followed by progress reports.

    The state is sampled by the simulator itself (``sampler``, a :class:`~mjhop.sim.Sampler`
    on the state grid: rows with the derived quantities, taken inside the stepping loop); its
    rows are moved to the items as one item (:meth:`drain`) before any other item, so the
    items stay in time order. Between flushes the simulating loop only turns each into an
    item (a copy of the state it needs); at every flush the items are written
    (:meth:`_handle`: JSON, MCAP).
    Batching keeps the simulator's working set in the cache between samples: writing
    after every sample slowed the stepping itself by about 20 us per sample. (A writer thread
    was tried as well: the hand-over of the GIL after every C stepping call cost more than the
    overlap gained, even with a free core.) Use as a context manager: leaving it, also on an
    error of the simulation, writes what is still pending."""

    def __init__(
        self,
        log: _LogWriter,
        sim: Simulator,
        progress: ProgressCallback | None,
        state_rate: float = 1000.0,
    ) -> None:
        self.log = log
        self.sim = sim
        self.progress = progress
        self.probe = _Probe(sim.model)
        self.sampler = Sampler(sim, state_rate)
        m = sim.model
        self._cuts = np.cumsum([1, m.nq, m.nv, m.nu]).tolist()
        self.n_strides = 0
        self.pending: list[_Item] = []
        self._emit = self.pending.append
        self.broken = False
        d = sim.data
        self._data, self._qpos, self._qvel = d, d.qpos, d.qvel
        # phase and K_v change only at events: kept here, refreshed in event()
        self._phase, self._K_v = int(sim.phase), sim.K_v

    def __enter__(self) -> _Recorder:
        return self

    def __exit__(self, *_: Any) -> None:
        if not self.broken:  # a run that stopped on an error keeps its last samples
            self._write_pending()

    def drain(self) -> None:
        """Move the sampler's rows to the items (one item)."""
        rows = self.sampler.take()
        if rows:
            self._emit((_STATES, rows))

    def _write_pending(self) -> None:
        self.drain()
        batch = self.pending[:]
        self.pending.clear()
        self.broken = True  # until the batch is written: an error there ends the writing
        for item in batch:
            self._handle(item)
        self.broken = False

    # ---- the simulating loop
    def frames(self) -> None:
        """The frame transforms at the current time."""
        self.drain()
        self._emit((_FRAMES, self._data.time, self._qpos.tolist()))

    def flush(self, t: float, strides: int) -> None:
        """Write what is pending, close the open chunk and flush the file, then report
        progress(t, strides)."""
        self._emit((_FLUSH, t, strides))
        self._write_pending()

    def event(self, event: Event) -> None:
        """The event (and the stride, at a lift-off) with the state there."""
        sim, emit = self.sim, self._emit
        self.drain()
        t = sim.time
        self._phase, self._K_v = int(sim.phase), sim.K_v
        if event is Event.LIFTOFF:
            assert sim.last_stride is not None and sim.last_impact is not None
            self.n_strides += 1
            rec = {**asdict(sim.last_stride), "impact": asdict(sim.last_impact)}
            emit((_MESSAGE, STRIDE_TOPIC, t, rec))
        detail = sim.fall.reason if event is Event.FALL and sim.fall is not None else ""
        msg = {
            "time": t,
            "kind": event.value,
            "stride": self.n_strides,
            "detail": detail,
            "q": self._qpos.tolist(),
            "qdot": self._qvel.tolist(),
            "K_v": self._K_v,
            "phase": self._phase,
        }
        emit((_MESSAGE, EVENT_TOPIC, t, msg))
        level = {Event.SPLIT_STANCE: LOG_WARNING, Event.FALL: LOG_ERROR}.get(event, LOG_INFO)
        text = f"{event.value} at t={t:.6f} s (stride {self.n_strides})"
        line = {
            "timestamp": stamp(t),
            "level": level,
            "message": text + (f": {detail}" if detail else ""),
            "name": "mjhop",
            "file": "",
            "line": 0,
        }
        emit((_MESSAGE, LOG_TOPIC, t, line))

    # ---- the writing
    def _handle(self, item: _Item) -> None:
        kind, message = item[0], self.log.message
        if kind == _STATES:
            self._write_states(item[1])
        elif kind == _FRAMES:
            _, t, qpos = item
            self.probe.update(qpos)
            message(TF_TOPIC, t, self.probe.transforms(t))
        elif kind == _MESSAGE:
            _, topic, t, payload = item
            message(topic, t, payload)
        else:
            _, t, strides = item
            self.log.flush()
            if self.progress is not None:
                self.progress(t, strides)

    def _write_states(self, rows: list[list[float]]) -> None:
        """mjhop.State messages of the sampler's rows (the one loop per logged sample)."""
        a, b, c, e = self._cuts
        publish = self.log.publish[STATE_TOPIC]
        for row in rows:
            t = row[0]
            msg = {
                "time": t,
                "q": row[a:b],
                "qdot": row[b:c],
                "phase": int(row[e + 1]),
                "torques": row[c:e],
                "K_v": row[e],
                "x_G": row[e + 2],
                "xdot_G": row[e + 3],
                "Pi_A": row[e + 4],
                "E": row[e + 5],
            }
            publish(dumps(msg), round(t * 1e9))


class _Grid:
    """Sample times k / rate (k = 0, 1, ...); a grid time is due from ``due`` = k / rate - dt/2
    on (the steps are dt long except at events)."""

    def __init__(self, rate: float, half_step: float) -> None:
        self.rate, self.half, self.k = rate, half_step, 0
        self.due = -half_step

    def passed(self, t: float) -> None:
        """Move to the first grid time still ahead of t."""
        k = self.k + 1
        while k / self.rate - self.half <= t:
            k += 1
        self.k, self.due = k, k / self.rate - self.half


def _simulate(
    sim: Simulator,
    rec: _Recorder,
    hops: int,
    frame_rate: float,
    flush_every: float,
) -> RunResult:
    """Step ``hops`` strides (or to a fall), sampling the state and frames on their grids.

    A grid time t_k is sampled at the end of the first step that ends at or after t_k - dt/2.
    ``advance`` returns early at an event; the loop logs the event and goes on towards the
    same grid time. The state is sampled by the simulator (``rec.sampler``, the same rule
    applied inside the stepping loop), the frames here."""
    half = 0.5 * sim.dt
    frames = _Grid(frame_rate, half)
    states = rec.sampler
    sim.sampler = states
    try:
        return _simulate_sampled(sim, rec, hops, frames, flush_every)
    finally:
        sim.sampler = None


def _simulate_sampled(
    sim: Simulator, rec: _Recorder, hops: int, frames: _Grid, flush_every: float
) -> RunResult:
    states = rec.sampler
    data, advance = sim.data, sim.advance
    sim.sample_due()  # the initial state
    strides: list[StrideRecord] = []
    impacts: list[ImpactRecord] = []
    t_limit = data.time + MAX_STRIDE_TIME * hops
    t_flush = data.time + flush_every
    splits = 0
    done = False
    while True:
        t = data.time
        if t >= frames.due:
            rec.frames()
            frames.passed(t)
        if t >= t_flush or done:
            rec.flush(t, len(strides))
            t_flush = (math.floor(t / flush_every) + 1) * flush_every
            if done:
                break
        if states.full:
            rec.drain()
        event = advance(frames.due)
        if event is None:
            if data.time > t_limit:
                raise SimulationError(f"no progress: {len(strides)} strides by t={t_limit} s")
            continue
        rec.event(event)
        if event is Event.LIFTOFF:
            assert sim.last_stride is not None and sim.last_impact is not None
            strides.append(sim.last_stride)
            impacts.append(sim.last_impact)
            done = len(strides) >= hops
        elif event is Event.SPLIT_STANCE:
            splits += 1
        elif event is Event.FALL:
            done = True
    return RunResult(sim.v_d, hops, strides, impacts, sim.fall, splits)


@dataclass(frozen=True)
class LoggedRun:
    """What :func:`record_run` returns: the run's records, the file, the wall time (s)."""

    result: RunResult
    path: Path
    wall_time: float


def part_path(path: str | Path) -> Path:
    """The temporary name a log is written under until it is complete."""
    p = Path(path)
    return p.with_name(p.name + PART_SUFFIX)


def record_run(
    path: str | Path,
    *,
    v_d: float,
    hops: int,
    gains: Gains | None = None,
    xml_path: str | Path | None = None,
    mjcf: bytes | None = None,
    mjcf_name: str | None = None,
    case: str | None = None,
    x_hat0: np.ndarray | None = None,
    start: str | None = None,
    state_rate: float = 1000.0,
    frame_rate: float = 100.0,
    flush_every: float = 0.1,
    progress: ProgressCallback | None = None,
) -> LoggedRun:
    """Simulate ``hops`` strides at v_d from ``x_hat0``, or else from ``start`` (``"drop"``, the
    standing drop, the default, or ``"gait"``: :func:`mjhop.gait.start_state`), and log them.
    With ``x_hat0`` given, ``start`` only names it in the metadata (default ``"given"``).

    The MJCF is ``mjcf`` (bytes, named ``mjcf_name``) if given, else the file ``xml_path``
    (default: the package's model); it is compiled from exactly the bytes that are attached.
    ``progress(t, strides)`` is called after every flush (every ``flush_every`` s simulated);
    an exception it raises ends the run (the ``.part`` file stays).
    The strides are bit-identical to ``Simulator.run`` from the same state.
    """
    if hops < 1:
        raise ValueError(f"hops={hops} must be a positive number of strides")
    for name, rate in (("state_rate", state_rate), ("frame_rate", frame_rate)):
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"{name}={rate!r} must be a positive rate in Hz")
    if not (math.isfinite(flush_every) and flush_every > 0):
        raise ValueError(f"flush_every={flush_every!r} must be a positive time in s")
    if mjcf is None:
        src = Path(xml_path) if xml_path is not None else MODEL_XML
        try:
            mjcf = src.read_bytes()
        except OSError as exc:
            raise ModelError(f"cannot read MJCF file {src}: {exc.strerror}") from None
        mjcf_name = mjcf_name or src.name
    mjcf_name = mjcf_name or "hopper.xml"
    sim = Simulator(gains, v_d, model=compile_mjcf(mjcf, mjcf_name))
    if x_hat0 is None:
        start = start or "drop"
        x0 = start_state(start, sim.v_d, sim.params, sim.gains, mjcf)
    else:
        x0, start = np.asarray(x_hat0, dtype=float), start or "given"
    sim.reset(x0)

    final = Path(path)
    part = part_path(final)
    t0 = time.perf_counter()
    log = _LogWriter(part)
    with log:
        try:
            log.metadata(
                RUN_META,
                {
                    "v_d": sim.v_d,
                    "hops": hops,
                    "case": case,
                    "start": start,
                    "seed": SEED,
                    "state_rate": float(state_rate),
                    "frame_rate": float(frame_rate),
                    "flush_every": float(flush_every),
                    "timestep": sim.dt,
                    "mjcf": mjcf_name,
                    "mjcf_sha256": hashlib.sha256(mjcf).hexdigest(),
                },
            )
            log.metadata(GAINS_META, sim.gains.as_dict())
            log.metadata(PARAMS_META, asdict(sim.params))
            log.metadata(INITIAL_META, {"x_hat": x0.tolist(), "phase": int(sim.phase)})
            log.metadata(VERSIONS_META, versions(sim))
            log.attach(mjcf_name, "application/xml", mjcf)
            log.message(SCENE_TOPIC, 0.0, scene(sim.model))
            with _Recorder(log, sim, progress, state_rate) as rec:
                result = _simulate(sim, rec, hops, frame_rate, flush_every)
            wall = time.perf_counter() - t0
            log.metadata(
                RESULT_META,
                {"result": result.to_json(), "end_time": sim.time, "wall_time": wall},
            )
        except BaseException as exc:
            if not log.failed:
                error = {"error": f"{type(exc).__name__}: {exc}", "time": sim.time}
                log.metadata(ERROR_META, error)
            raise
    os.replace(part, final)
    return LoggedRun(result, final, wall)


# ---------------------------------------------------------------------------- reading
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
    """Decodes the records of a stream into a :class:`RunLog`'s parts."""

    def __init__(self) -> None:
        self.schema_names: dict[int, str] = {}
        self.topics: dict[int, str] = {}
        self.schemas: dict[str, str] = {}
        self.rows: dict[str, list[dict[str, Any]]] = {}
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
            topic = self.topics[record.channel_id]
            self.rows[topic].append(json.loads(record.data))
            self.times[topic].append(record.log_time)
        elif isinstance(record, Schema):
            self.schema_names[record.id] = record.name
        elif isinstance(record, Channel):
            if record.id not in self.topics:
                self.topics[record.id] = record.topic
                self.schemas[record.topic] = self.schema_names.get(record.schema_id, "")
                self.rows[record.topic] = []
                self.times[record.topic] = []
        elif isinstance(record, Metadata):
            self.metadata[record.name] = {k: json.loads(v) for k, v in record.metadata.items()}
        elif isinstance(record, Attachment):
            self.attachments[record.name] = bytes(record.data)


def _ends_inside(stream: IO[bytes], start: int, size: int) -> bool:
    """Does the file end inside the record at ``start``? (Also when its length is still the
    writer's placeholder, 2^64 - 1, for a chunk that was never closed.)"""
    stream.seek(start)
    head = stream.read(9)
    if len(head) < 9:
        return True
    (length,) = struct.unpack("<Q", head[1:])
    return start + 9 + length > size


def _channel_columns(topic: str, rows: list[dict[str, Any]], times: list[int]) -> Any:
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
    topics = list({**CHANNELS, **col.rows})
    rows = {t: col.rows.get(t, []) for t in topics}
    channels = {t: _channel_columns(t, rows[t], col.times.get(t, [])) for t in topics}
    schemas = {t: col.schemas[t] if t in col.schemas else CHANNELS[t][0] for t in topics}
    log = RunLog(
        path=path,
        complete=stop is None,
        stop=stop,
        metadata=col.metadata,
        attachments=col.attachments,
        channels=channels,
        counts={t: len(r) for t, r in rows.items()},
        schemas=schemas,
        scene=col.rows.get(SCENE_TOPIC, []),
        frame_ids=[tf["child_frame_id"] for tf in col.rows[TF_TOPIC][0]["transforms"]]
        if col.rows.get(TF_TOPIC)
        else [],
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


_START_NAMES = {"drop": "standing drop", "gait": "periodic gait", "given": "given state"}


def describe(log: RunLog) -> list[str]:
    """The lines ``mjhop info`` prints."""
    run = log.run
    lines = [f"file: {log.path}"]
    if log.complete:
        lines.append("status: complete")
    else:
        lines.append(f"status: INCOMPLETE: {log.stop}")
    case = f", case {run['case']}" if run.get("case") else ""
    start = _START_NAMES.get(run.get("start", ""))  # not recorded in older logs
    lines.append(
        f"run: v_d = {run['v_d']:+.4f} m/s{case}, {run['hops']} hops asked"
        f"{f' from the {start}' if start else ''}, seed {run['seed']}, "
        f"state {run['state_rate']:g} Hz, frames {run['frame_rate']:g} Hz, dt {run['timestep']:g} s"
    )
    t = log.state.get("time", np.empty(0))
    span = f"{t[0]:.4f} .. {t[-1]:.4f} s (state messages)" if len(t) else "no state messages"
    lines.append(f"simulated: {span}")
    lines.append("channels:")
    for topic, n in log.counts.items():
        lines.append(f"  {topic:16s} {log.schemas.get(topic, ''):26s} {n:8d} messages")
    strides = log.strides
    if strides.get("index") is not None and len(strides["index"]):
        lines.append(
            f"strides: {len(strides['index'])} (last lift-off t = {strides['t_liftoff'][-1]:.4f} s,"
            f" speed {strides['speed'][-1]:+.5f} m/s)"
        )
    else:
        lines.append("strides: 0")
    result = log.result
    if result is not None:
        s = result["summary"]
        fall = result["fall"]
        fell = f"fell ({fall['reason']} at t = {fall['time']:.3f} s)" if fall else "no fall"
        mean = s["mean_speed"]
        speed = "no strides"
        if mean is not None:
            speed = f"mean speed {mean:+.5f} m/s (error {s['speed_error']:+.2e})"
        lines.append(
            f"outcome: {fell}; {speed}; split stances {result['split_stances']}; "
            f"wall time {log.metadata[RESULT_META]['wall_time']:.2f} s"
        )
    else:
        lines.append("outcome: unknown (the run did not finish)")
    v = log.metadata.get(VERSIONS_META, {})
    mjcf = log.attachments.get(run["mjcf"])
    intact = "missing"
    if mjcf is not None:
        ok = hashlib.sha256(mjcf).hexdigest() == run["mjcf_sha256"]
        intact = f"{len(mjcf)} bytes, sha256 {'matches' if ok else 'DIFFERS from'} the recorded one"
    lines.append(
        f"versions: mjhop {v.get('mjhop')}, mujoco {v.get('mujoco')}, python {v.get('python')}; "
        f"MJCF {run['mjcf']}: {intact}"
    )
    return lines


# ---------------------------------------------------------------------------- replay
def _bits(x: Any) -> Any:
    """A value's exact identity: the IEEE bits of a float, else the value."""
    return struct.pack("<d", x) if isinstance(x, float) else x


@dataclass(frozen=True)
class ReplayReport:
    """Result of :func:`replay`: the strides logged and replayed, the differences found."""

    logged: int
    replayed: int
    mismatches: list[str]

    @property
    def match(self) -> bool:
        return not self.mismatches


def replay(path: str | Path) -> ReplayReport:
    """Re-run a complete log from its own metadata and MJCF attachment (with
    ``Simulator.run``) and compare every stride and impact record bit for bit."""
    log = read_run(path)
    run, mismatches = log.run, []
    mjcf = log.mjcf
    if hashlib.sha256(mjcf).hexdigest() != run["mjcf_sha256"]:
        mismatches.append("the MJCF attachment differs from the one recorded (sha256)")
    sim = Simulator(log.gains, run["v_d"], model=compile_mjcf(mjcf, run["mjcf"]))
    sim.reset(log.initial_state)
    result = sim.run(run["hops"]).to_json()
    logged = log.result
    assert logged is not None  # read_run refuses an unfinished log
    n_log, n_rep = len(logged["strides"]), len(result["strides"])
    if n_log != n_rep:
        mismatches.append(f"{n_log} strides logged, {n_rep} replayed")
    stride_cols = log.strides
    for i in range(min(n_log, n_rep)):
        rep = {
            **result["strides"][i],
            **{f"impact.{k}": v for k, v in result["impacts"][i].items()},
        }
        for key, value in rep.items():
            got = stride_cols[key][i].item()
            if _bits(got) != _bits(value):
                mismatches.append(f"stride {i + 1} {key}: logged {got!r}, replayed {value!r}")
    for key in ("fall", "split_stances"):
        if dumps(logged[key]) != dumps(result[key]):
            mismatches.append(f"{key}: logged {logged[key]!r}, replayed {result[key]!r}")
    return ReplayReport(n_log, n_rep, mismatches)
