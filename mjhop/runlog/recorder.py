"""Record a run to a log: simulate it and write its messages as it goes (:func:`record_run`).

Crash safety: a log is written to ``FILE.<pid>.part`` (:func:`mjhop.files.part_path`: unique
per run, never a symlink, never a killed run's part file) and renamed to ``FILE`` only when the
run has finished, so a file under its final name is whole; a second run to the same ``FILE``
refuses while the first holds its lock (:func:`mjhop.files.atomic_write`). The writer is
finished in ``finally`` on any error (the ``.part`` file stays, readable, without
``mjhop.result``). Every ``flush_every`` of
simulated time (:data:`FLUSH_EVERY`) the open chunk is closed and the file flushed before
progress is reported, so a process killed with SIGKILL leaves a ``.part`` file readable up to
at least the last progress it reported.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import math
import platform
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjhop.feedback import StrideFeedback
from mjhop.files import atomic_write
from mjhop.gait import begin_run
from mjhop.messages import plain
from mjhop.pacing import Pacer
from mjhop.params import (
    MODEL_XML,
    Gains,
    ModelError,
    file_assets,
    has_includes,
    load_model,
    standalone_mjcf,
)
from mjhop.runlog.scene import FrameProbe, scene
from mjhop.runlog.schema import (
    ERROR_META,
    EVENT_TOPIC,
    FEEDBACK_META,
    GAINS_META,
    INITIAL_META,
    LOG_ERROR,
    LOG_INFO,
    LOG_TOPIC,
    LOG_WARNING,
    PARAMS_META,
    RESULT_META,
    RUN_META,
    SCENE_TOPIC,
    STRIDE_TOPIC,
    TF_TOPIC,
    VERSIONS_META,
    stamp,
)
from mjhop.runlog.writer import LogWriter, StateBatch
from mjhop.sim import (
    MAX_STRIDE_TIME,
    Event,
    GridFirsts,
    ImpactRecord,
    RunResult,
    Sampler,
    SimulationError,
    Simulator,
    StrideRecord,
    stepping,
)
from mjhop.sim.records import record_dict

#: Seed of the run: the simulation is deterministic and has no noise source.
SEED = 0
#: Simulated time between flushes, s: about 20 ms of wall time at case A, and what a killed
#: run can lose. A flush costs about 0.2 ms of wall time whatever it writes (``bench/bench_log.py
#: --parts``: flushed every 0.1 s, the logged run's CPU time is 1.16-1.18 times the plain run's;
#: every 0.5 s, 1.11-1.14).
FLUSH_EVERY = 0.5

ProgressCallback = Callable[[float, int], None]


def versions(sim: Simulator) -> dict[str, str]:
    """Versions of what produced a log (and the simulator backend, bit-identical either way).

    Parameters
    ----------
    sim
        The simulator of the run.

    Returns
    -------
    dict[str, str]
        The versions of mjhop, MuJoCo, Python, mcap, foxglove-sdk and numpy, and ``"backend"``.
    """
    return {**_installed_versions(), "backend": sim.backend}


@functools.cache
def _installed_versions() -> dict[str, str]:
    """The versions of the installed packages (a look-up costs about 1 ms)."""
    return {
        "mjhop": importlib_metadata.version("mjhop"),
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
        "mcap": importlib_metadata.version("mcap"),
        "foxglove-sdk": importlib_metadata.version("foxglove-sdk"),
        "numpy": np.__version__,
    }


_STATES, _MESSAGE, _FLUSH = range(3)
_Item = tuple[Any, ...]


class _Recorder:
    """Writes the messages of a run as it is simulated: the state at the sample times and the
    frames at every state sample that is the first on or after a frame grid time, the events
    and strides, flushes followed by progress reports.

    The state is sampled by the simulator itself (``sampler``, a :class:`~mjhop.sim.Sampler`
    on the state grid: rows with the derived quantities, taken inside the stepping loop); its
    rows are moved to ``rows`` and counted as one item (:meth:`add_rows`) before any other item,
    so the items stay in time order. Between flushes the simulating loop only turns each event
    into an item (a copy of the state it needs); at every flush the rows are encoded together
    and the items written in order (:meth:`_handle`), each frame after its state sample.
    Batching keeps the simulator's working set in the cache between samples: writing after
    every sample slows the stepping itself by about 20 us per sample. A writer thread would
    not help: handing the GIL over after every C stepping call costs more than the overlap
    gains, even with a free core. Use as a context manager: leaving it, also on an error of
    the simulation, writes what is still pending."""

    def __init__(
        self,
        log: LogWriter,
        sim: Simulator,
        progress: ProgressCallback | None,
        state_rate: float = 1000.0,
        frame_rate: float = 100.0,
    ) -> None:
        self.log = log
        self.sim = sim
        self.progress = progress
        self.sampler = Sampler(sim, state_rate)
        self.probe = FrameProbe(sim.model, self.sampler.probe)
        #: the frames are on the grid k / frame_rate, each at the sample nearest to it
        self.frame_grid = GridFirsts(frame_rate, 0.5 * sim.dt)
        self._q = slice(1, 1 + sim.model.nq)  # q in a sampler row
        self.n_strides = 0
        self.pending: list[_Item] = []
        self.rows: list[np.ndarray] = []
        self._emit = self.pending.append
        self.broken = False
        d = sim.data
        self._qpos, self._qvel = d.qpos, d.qvel
        # phase and K_v change only at events: kept here, refreshed in event()
        self._phase, self._K_v = int(sim.phase), sim.K_v

    def __enter__(self) -> _Recorder:
        return self

    def __exit__(self, *_: Any) -> None:
        if not self.broken:  # a run that stopped on an error keeps its last samples
            self._write_pending()

    def add_rows(self, rows: np.ndarray) -> None:
        """The sampler's rows handed over by the stepping loop, as one item."""
        if len(rows):
            self.rows.append(rows)
            self._emit((_STATES, len(rows)))

    def _write_pending(self) -> None:
        batch = self.pending[:]
        self.pending.clear()
        self.broken = True  # until the batch is written: an error there ends the writing
        rows = np.concatenate(self.rows) if self.rows else np.empty((0, self.sampler.row_len))
        self.rows = []
        states, frames = self.log.states(rows), self._frames(rows)
        for item in batch:
            self._handle(item, states, frames)
        self.broken = False

    # ---- the simulating loop
    def flush(self, t: float, strides: int) -> None:
        """Write what is pending, close the open chunk and flush the file, then report
        progress(t, strides)."""
        self._emit((_FLUSH, t, strides))
        self._write_pending()

    def event(self, event: Event) -> None:
        """The event (and the stride, at a lift-off) with the state there."""
        sim, emit = self.sim, self._emit
        t = sim.time
        self._phase, self._K_v = int(sim.phase), sim.K_v
        if event is Event.LIFTOFF:
            assert sim.last_stride is not None and sim.last_impact is not None
            self.n_strides += 1
            rec = {**record_dict(sim.last_stride), "impact": record_dict(sim.last_impact)}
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
    def _frames(self, rows: np.ndarray) -> deque[tuple[int, float, bytes]]:
        """The frames of sampler rows, (row, time, message), at each row that is the first on
        or after a time of the frame grid."""
        at = self.frame_grid.firsts(rows[:, 0].tolist())
        if not at:
            return deque()
        times = rows[at, 0].tolist()
        return deque(zip(at, times, self.probe.messages(times, rows[at, self._q])))

    def _handle(
        self, item: _Item, states: StateBatch, frames: deque[tuple[int, float, bytes]]
    ) -> None:
        kind = item[0]
        if kind == _STATES:
            self._write_states(states, item[1], frames)
        elif kind == _MESSAGE:
            _, topic, t, payload = item
            self.log.message(topic, t, payload)
        else:
            _, t, strides = item
            self.log.flush()
            if self.progress is not None:
                self.progress(t, strides)

    def _write_states(
        self, states: StateBatch, n: int, frames: deque[tuple[int, float, bytes]]
    ) -> None:
        """The next n state messages, each frame after the state message of its row."""
        end = states.next + n
        while frames and frames[0][0] < end:
            i, t, message = frames.popleft()
            states.publish(i + 1 - states.next)
            self.log.write(TF_TOPIC, t, message)
        states.publish(end - states.next)


def _simulate(sim: Simulator, rec: _Recorder, hops: int, flush_every: float) -> RunResult:
    """Step ``hops`` strides (or to a fall), the state sampled on its grid by the simulator
    (``rec.sampler``: a grid time t_k is sampled at the end of the first step that ends at or
    after t_k - dt/2), pausing at every multiple of ``flush_every`` to flush; the rows and the
    events are logged in the order the stepping loop hands them over."""
    strides: list[StrideRecord] = []
    impacts: list[ImpactRecord] = []
    t_limit = sim.time + MAX_STRIDE_TIME * hops
    t_flush = sim.time + flush_every
    splits = 0
    for stop in stepping(sim, math.inf, rec.sampler, every=flush_every):
        rec.add_rows(stop.rows)
        event = stop.event
        done = event is Event.FALL
        if event is not None:
            rec.event(event)
        elif sim.time > t_limit:
            raise SimulationError(f"no progress: {len(strides)} strides by t={t_limit} s")
        if event is Event.LIFTOFF:
            assert sim.last_stride is not None and sim.last_impact is not None
            strides.append(sim.last_stride)
            impacts.append(sim.last_impact)
            done = len(strides) >= hops
        elif event is Event.SPLIT_STANCE:
            splits += 1
        t = sim.time
        if t >= t_flush or done:
            rec.flush(t, len(strides))
            t_flush = (math.floor(t / flush_every) + 1) * flush_every
        if done:
            break
    return RunResult(sim.v_target, hops, strides, impacts, sim.fall, splits)


@dataclass(frozen=True)
class LoggedRun:
    """What :func:`record_run` returns: the run's records, the file, the wall time (s).

    Attributes
    ----------
    result
        The run's records.
    path
        The log file, or None for a run only served live.
    wall_time
        Wall time of the simulation (s).
    saturated_strides
        The strides whose stride-feedback correction the box clipped (0 without feedback).
    """

    result: RunResult
    path: Path | None
    wall_time: float
    saturated_strides: int = 0


def record_run(
    path: str | Path | None,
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
    flush_every: float = FLUSH_EVERY,
    progress: ProgressCallback | None = None,
    ramp: bool = True,
    torque_limits: bool = True,
    feedback: StrideFeedback | None = None,
    live_port: int | None = None,
    on_live: Callable[[int], None] | None = None,
    pace: float | None = None,
) -> LoggedRun:
    """Simulate ``hops`` strides at v_d from ``x_hat0``, or else from ``start``, and log them.

    The MJCF is compiled from exactly the bytes that are attached to the log. ``progress`` is
    called after every flush (every ``flush_every`` s simulated); an exception it raises ends
    the run (the ``.part`` file stays). The strides are bit-identical to ``Simulator.run`` from
    the same state.

    Parameters
    ----------
    path
        The log file (.mcap), written as ``FILE.<pid>.part`` and renamed when whole; None: no
        file, only the live stream.
    v_d
        Target speed (m/s).
    hops
        Strides to simulate, at least 1.
    gains
        The controller's gains (None: the defaults).
    xml_path
        The MJCF file, if ``mjcf`` is not given (None: the package's model); its includes are
        inlined.
    mjcf
        The MJCF text to run and attach.
    mjcf_name
        The MJCF's name in the log (default: the file's name, else ``"hopper.xml"``).
    case
        The paper case the run is, recorded in the metadata (None: none).
    x_hat0
        The initial state x_hat = [q, qdot, K_v], shape (13,); None: from ``start``.
    start
        Without ``x_hat0``: ``"drop"`` (the standing drop, the default) or ``"gait"``
        (:func:`mjhop.gait.begin_run`). With ``x_hat0`` given, it only names it in the metadata
        (default ``"given"``).
    state_rate
        ``/hopper/state`` messages per simulated second.
    frame_rate
        ``/hopper/tf`` messages per simulated second.
    flush_every
        Simulated time between flushes (s).
    progress
        Called as ``progress(t, strides)`` after every flush.
    ramp
        Whether, from the drop, v_d is ramped up from rest.
    torque_limits
        Whether the motors' torque limits hold (False lifts them).
    feedback
        A stride feedback (:mod:`mjhop.feedback`) run by the simulator, recorded in the log's
        ``mjhop.feedback`` metadata (with the start state before its correction) so that
        :func:`~mjhop.runlog.replay.replay` runs it again; None: the paper's controller.
    live_port
        Also serve the run on the Foxglove SDK's WebSocket server at 127.0.0.1:``live_port``
        (0: a free port), the same channels and messages as the file; None: not served.
    on_live
        Called as ``on_live(port)`` once the server listens, before the run starts.
    pace
        Simulated seconds per wall second (1: real time), waited for after every flush; None:
        as fast as it computes.

    Returns
    -------
    LoggedRun
        The run's records, the log file and the wall time.

    Raises
    ------
    ValueError
        If ``hops`` is below 1, a rate is not positive and finite, or ``flush_every`` is not a
        positive time.
    ModelError
        If the MJCF cannot be read or is not a valid hopper.
    SimulationError
        If the simulation blows up numerically (the log, with its ``mjhop.error`` record, stays
        as ``FILE.<pid>.part``).
    """
    if hops < 1:
        raise ValueError(f"hops={hops} must be a positive number of strides")
    for name, rate in (("state_rate", state_rate), ("frame_rate", frame_rate)):
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"{name}={plain(rate)} must be a positive rate in Hz")
    if not (math.isfinite(flush_every) and flush_every > 0):
        raise ValueError(f"flush_every={plain(flush_every)} must be a positive time in s")
    if mjcf is None:
        src = Path(xml_path) if xml_path is not None else MODEL_XML
        try:
            mjcf = src.read_bytes()
        except OSError as exc:
            raise ModelError(f"cannot read MJCF file {src}: {exc.strerror}") from None
        mjcf_name = mjcf_name or src.name
        if has_includes(mjcf):  # the log carries one standalone MJCF: the includes inlined
            mjcf = standalone_mjcf(src, mjcf_name)
    mjcf_name = mjcf_name or "hopper.xml"
    for tag, file in file_assets(mjcf, mjcf_name)[:1]:  # a log carries the MJCF text alone
        raise ModelError(
            f"MJCF {mjcf_name}: a logged run's model must be self-contained, but its <{tag} "
            f"file={file!r}> loads a file the log would not carry (use a model without file "
            "assets, or run without --out)"
        )
    sim = Simulator(gains, v_d, model=load_model(mjcf, mjcf_name), torque_limits=torque_limits)
    sim.feedback = feedback
    if x_hat0 is None:
        start = start or "drop"
        begin_run(sim, start, v_d, ramp=ramp, mjcf=mjcf)
    else:
        start = start or "given"
        sim.reset(np.asarray(x_hat0, dtype=float))
        if start == "gait" and feedback is not None:  # a lift-off, as begin_run and replay
            sim.apply_feedback()
    x0 = sim.x_hat()
    ramped = x_hat0 is None and start == "drop" and ramp

    final = None if path is None else Path(path)
    if pace is not None:
        pacer = Pacer(pace)
        report = progress

        def progress(t: float, strides: int) -> None:
            pacer.wait(t)
            if report is not None:
                report(t, strides)

    t0 = time.perf_counter()
    writing = (
        contextlib.nullcontext(None) if final is None else atomic_write(final, keep_partial=True)
    )
    with writing as part, LogWriter(part, live_port) as log:
        if log.server is not None and on_live is not None:
            on_live(log.server.port)
        try:
            log.metadata(
                RUN_META,
                {
                    "v_d": sim.v_target,
                    "ramp": ramped,
                    "torque_limits": torque_limits,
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
            if feedback is not None:  # and the state before the start's correction, if any
                x_paper = x0.copy()
                x_paper[-1] = sim.landing.run_state.K_v_paper
                doc = {"file": feedback.as_doc(), "x_hat_paper": x_paper.tolist()}
                log.metadata(FEEDBACK_META, doc)
            log.metadata(VERSIONS_META, versions(sim))
            log.attach(mjcf_name, "application/xml", mjcf)
            log.message(SCENE_TOPIC, 0.0, scene(sim.model))
            with _Recorder(log, sim, progress, state_rate, frame_rate) as rec:
                result = _simulate(sim, rec, hops, flush_every)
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
    return LoggedRun(result, final, wall, sim.run_state.n_saturated)


class LiveFeed:
    """The channels of a run served live while something else drives the simulator: the viewer
    (``mjhop view --live``) steps ``sim`` frame by frame through :meth:`advance`, and each frame's
    states, frames, events and strides go out on the Foxglove SDK's WebSocket server at
    127.0.0.1:``port`` (0: a free one) with the schemas of a run log. A context manager: leaving
    it stops the server.

    Parameters
    ----------
    sim
        The simulator to step and publish.
    port
        The WebSocket port (0: a free one).
    state_rate, frame_rate
        ``/hopper/state`` and ``/hopper/tf`` messages per simulated second.
    """

    def __init__(
        self, sim: Simulator, port: int, state_rate: float = 1000.0, frame_rate: float = 100.0
    ) -> None:
        self.sim, self.state_rate, self.frame_rate = sim, state_rate, frame_rate
        self.log = LogWriter(None, port)
        assert self.log.server is not None
        self.port: int = self.log.server.port
        self.restart()

    def __enter__(self) -> LiveFeed:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.log.__exit__(*exc)

    def restart(self) -> None:
        """Start the sampling grids anew at the simulator's time (after a reset)."""
        self.rec = _Recorder(self.log, self.sim, None, self.state_rate, self.frame_rate)

    def advance(self, t_stop: float) -> list[Event]:
        """Step to ``t_stop`` (or to a fall), publishing as a run log records.

        Parameters
        ----------
        t_stop
            The simulated time to reach (s).

        Returns
        -------
        list of Event
            The events on the way, in order (a fall ends the list).
        """
        rec, events = self.rec, []
        for stop in stepping(self.sim, t_stop, rec.sampler):
            rec.add_rows(stop.rows)
            if stop.event is not None:
                rec.event(stop.event)
                events.append(stop.event)
        rec.flush(self.sim.time, rec.n_strides)
        return events
