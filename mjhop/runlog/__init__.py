"""Run logs in MCAP: record a run (:func:`record_run`), read it back (:func:`read_run`, a
:class:`RunLog`), replay it (:func:`replay`).

A log has the channels of :data:`~mjhop.runlog.schema.CHANNELS`: the state on a grid of
simulated time (protobuf ``mjhop.State``), the strides and events (JSON ``mjhop.Stride``,
``mjhop.Event``), and for Foxglove's 3D view and log panel the body frames, the scene and the
events as log lines (JSON ``foxglove.FrameTransforms``, ``foxglove.SceneUpdate``,
``foxglove.Log``); message log times are simulated time in nanoseconds. Its metadata are
``mjhop.run`` (v_d, hops, case, seed, rates, time step, MJCF name and sha256), ``mjhop.gains``,
``mjhop.params``, ``mjhop.initial_state``, ``mjhop.versions`` (values are JSON texts, floats
exact) and, once the run has finished, ``mjhop.result`` (``mjhop run --json``'s object, wall
time); an aborted run gets ``mjhop.error`` instead. The attachment is the exact MJCF the run
was compiled from.

Modules: ``schema`` (topics, schemas, encodings), ``scene`` (frames and shapes for the 3D
view), ``sdk`` (the Foxglove SDK calls), ``writer`` (the MCAP file), ``recorder`` (simulating
and writing), ``reader``, ``replay``.
"""

from mjhop.files import part_path
from mjhop.runlog.reader import RunLog, read_run, read_summary
from mjhop.runlog.recorder import FLUSH_EVERY, LoggedRun, record_run
from mjhop.runlog.replay import ReplayReport, replay
from mjhop.runlog.schema import LogError

__all__ = [
    "FLUSH_EVERY",
    "LogError",
    "LoggedRun",
    "ReplayReport",
    "RunLog",
    "part_path",
    "read_run",
    "read_summary",
    "record_run",
    "replay",
]
