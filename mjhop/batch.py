"""Headless batch runs over a grid of speeds and gains, one MCAP log per run.

Every run is ``hops`` strides at its v_d with its gains, from the standing drop or on the
periodic gait (``start``), logged by :func:`mjhop.runlog.record_run`. The runs go to a
``concurrent.futures``-style executor: local worker processes
(:mod:`mjhop.pool`) by default, or a Dask cluster
(``dask.distributed``, the optional extra ``dask``) through its ``Client.get_executor``; both
through the same code path. The MJCF is read once and shipped with every task, so remote
workers need no file. Runs are deterministic and independent, so the results do not depend on
the number of workers or the executor.

Outputs in the batch directory: ``runNNN_vd+0.5000[_NAME=V...].mcap`` per run, and, once every
run is done, ``summary.json`` (``{"grid": ..., "runs": [...]}``) and ``summary.csv`` (one row per
run, nested keys dotted), both written under a temporary name and renamed. A run's row has the
keys of ``mjhop run --json`` (``v_d``, ``hops``, ``fell``, ``fall``, ``split_stances``,
``summary``; not ``parameters``, which ``gains`` and ``springs`` replace) plus ``run``,
``file``, ``start``, ``gains``, ``springs`` (the spring settings of ``--set``, patched into the
run's MJCF), ``n_strides``, ``toe_apex`` (mean tiptoe apex of the settled strides, the same
ones as ``summary.mean_speed``), ``wall_time`` and ``error``: null, or the message of a run that
raised ``SimulationError`` (a numerical blow-up; its ``file`` is null and its aborted log stays
as ``FILE.part``). NaN is written as null. ``resume`` skips every run whose complete file
exists (its row is read back from the file).

With a stride feedback (:mod:`mjhop.feedback`, ``mjhop batch --feedback FILE``) every run is the
closed loop, logged with the ``mjhop.feedback`` metadata as ``mjhop run --out`` logs it (so
``mjhop replay`` re-runs it with the same law); ``summary.json`` has ``feedback`` (the law's
file form), and a row ``saturated_strides`` (the lift-offs whose correction the box clipped;
null for a resumed row, which the log does not record). Every v_d must lie within the law's
nodes.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import hashlib
import io
import itertools
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mjhop.feedback import StrideFeedback
from mjhop.files import check_out_dir, write_text
from mjhop.gait import STARTS, GaitTable
from mjhop.params import (
    MODEL_XML,
    Gains,
    ModelError,
    SettingError,
    apply_gains,
    check_setting,
    load_model,
    patch_mjcf,
    split_setting,
    spring_settings,
)
from mjhop.pool import executor
from mjhop.runlog import read_summary, record_run
from mjhop.runlog.reader import flatten
from mjhop.runlog.schema import FEEDBACK_META, GAINS_META, RESULT_META, RUN_META, json_clean
from mjhop.sim import RunResult, SimulationError

SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"


class BatchError(ValueError):
    """A malformed grid, an unusable output directory, a conflicting existing file."""


# ---------------------------------------------------------------------------- the grid
def parse_set(items: Sequence[str]) -> dict[str, list[float]]:
    """``NAME=V1,V2,...`` items -> {name: values}.

    Parameters
    ----------
    items
        The ``--set`` items: gains or springs by name (:data:`mjhop.params.SETTABLE`), each
        value checked by :func:`mjhop.params.check_setting`.

    Returns
    -------
    dict[str, list[float]]
        The values of each name, in the order given.

    Raises
    ------
    BatchError
        If an item is malformed, its name is given twice or unknown, or a value is not a
        physical number.
    """
    out: dict[str, list[float]] = {}
    for item in items:
        try:
            name, values = split_setting(item, out, "NAME=V1,V2,...")
        except SettingError as exc:
            raise BatchError(str(exc)) from None
        try:
            numbers = [float(v) for v in values.split(",")]
        except ValueError:
            raise BatchError(f"malformed --set {item!r}: values must be numbers") from None
        try:
            out[name] = [check_setting(name, v) for v in numbers]
        except SettingError as exc:
            raise BatchError(f"--set {item!r}: {exc}") from None
    return out


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch: its index, v_d (m/s), the gains it changes, strides, file name, and
    its start (:data:`mjhop.gait.STARTS`).

    Attributes
    ----------
    index
        The run's number in the batch, from 0.
    v_d
        Target speed (m/s).
    changes
        The gain and spring settings of the run, by name.
    hops
        Strides to run.
    file
        The log's file name in the batch directory.
    start
        ``"drop"`` (the standing drop) or ``"gait"`` (the periodic gait).
    base
        The gains the changes apply to (the ``--gains`` file's, else the defaults).
    """

    index: int
    v_d: float
    changes: dict[str, float] = field(hash=False)
    hops: int
    file: str
    start: str = "drop"
    base: Gains = Gains()

    @property
    def gains(self) -> Gains:
        """``base`` (the ``--gains`` file's, else the defaults) with the run's changes."""
        return apply_gains(self.base, self.changes)

    def mjcf(self, base: bytes) -> bytes:
        """The run's MJCF: ``base`` with its spring settings patched in.

        Parameters
        ----------
        base
            The batch's MJCF text.

        Returns
        -------
        bytes
            The patched MJCF, or ``base`` itself when the run changes no spring.
        """
        return patch_mjcf(base, self.changes) if spring_settings(self.changes) else base


def make_grid(
    speeds: Sequence[float],
    sets: dict[str, list[float]],
    hops: int,
    start: str = "drop",
    base: Gains | None = None,
) -> list[RunSpec]:
    """Every combination of the gain values (outer, in the order given) and the speeds, each
    changing the gains ``base``.

    Parameters
    ----------
    speeds
        Target speeds v_d (m/s).
    sets
        The values of each gain or spring to combine (:func:`parse_set`).
    hops
        Strides per run, at least 1.
    start
        ``"drop"`` or ``"gait"`` (:data:`mjhop.gait.STARTS`).
    base
        The gains the settings change (None: the defaults).

    Returns
    -------
    list[RunSpec]
        The runs, indexed from 0.

    Raises
    ------
    BatchError
        If ``hops`` is below 1 or ``start`` is unknown.
    """
    if hops < 1:
        raise BatchError(f"hops={hops} must be a positive number of strides")
    if start not in STARTS:
        raise BatchError(f"start={start!r}: choose one of {', '.join(STARTS)}")
    names = list(sets)
    specs: list[RunSpec] = []
    for combo in itertools.product(*(sets[n] for n in names)):
        changes = dict(zip(names, combo))
        for v_d in speeds:
            i = len(specs)
            tag = "".join(f"_{n}={v:g}" for n, v in changes.items())
            name = f"run{i:03d}_vd{v_d:+.4f}{tag}.mcap"
            specs.append(RunSpec(i, v_d, changes, hops, name, start, base or Gains()))
    return specs


# ---------------------------------------------------------------------------- one run
@dataclass(frozen=True)
class BatchSettings:
    """What every run of a batch shares: the MJCF (bytes), its name, the log rates, the speed
    ramp from the drop and the torque limits (on or off).

    Attributes
    ----------
    mjcf
        The MJCF text.
    mjcf_name
        Its file name, as the logs record it.
    state_rate
        ``/hopper/state`` messages per simulated second.
    frame_rate
        ``/hopper/tf`` messages per simulated second.
    ramp
        Whether a run from the drop ramps v_d up from 0.
    torque_limits
        Whether the motors' torque limits hold.
    feedback
        The stride feedback every run closes the loop with (None: the paper's controller).
    """

    mjcf: bytes
    mjcf_name: str
    state_rate: float = 1000.0
    frame_rate: float = 100.0
    ramp: bool = True
    torque_limits: bool = True
    feedback: StrideFeedback | None = None


def _row(
    spec: RunSpec,
    result: dict[str, Any] | None,
    wall: float,
    error: str | None,
    saturated: int | None = None,
) -> dict[str, Any]:
    """A run's summary row from its ``mjhop run --json`` object (JSON-clean: NaN -> null);
    ``saturated`` (the feedback's clipped strides) only if given (a run with a feedback)."""
    row: dict[str, Any] = {
        "run": spec.index,
        "file": spec.file if error is None else None,
        "v_d": spec.v_d,
        "hops": spec.hops,
        "start": spec.start,
        "gains": spec.gains.as_dict(),
        "springs": spring_settings(spec.changes),
    }
    if result is None:
        row.update(fell=None, fall=None, split_stances=None, n_strides=None, summary=None)
        row.update(toe_apex=None)
    else:
        settled = result["strides"][-RunResult.SETTLED :]
        apexes = [s["toe_apex"] for s in settled]
        row.update(
            fell=result["fell"],
            fall=result["fall"],
            split_stances=result["split_stances"],
            n_strides=len(result["strides"]),
            summary=result["summary"],
            toe_apex=float(np.mean(apexes)) if apexes else None,
        )
    if saturated is not None:
        row["saturated_strides"] = saturated
    row.update(wall_time=wall, error=error)
    clean: dict[str, Any] = json_clean(row)
    return clean


def run_one(
    spec: RunSpec, out_dir: str, settings: BatchSettings, x_hat0: list[float] | None = None
) -> dict[str, Any]:
    """Worker task: record one run into ``out_dir`` and return its summary row.

    Parameters
    ----------
    spec
        The run.
    out_dir
        The batch directory.
    settings
        What the runs share.
    x_hat0
        The state of the run's ``start`` (13 numbers), if found beforehand
        (:func:`gait_starts`); None: the recorder finds it.

    Returns
    -------
    dict[str, Any]
        The run's row (see the module docstring); a run that raised ``SimulationError`` has its
        message under ``error``.
    """
    t0 = time.perf_counter()
    try:
        logged = record_run(
            Path(out_dir) / spec.file,
            v_d=spec.v_d,
            hops=spec.hops,
            gains=spec.gains,
            mjcf=spec.mjcf(settings.mjcf),
            mjcf_name=settings.mjcf_name,
            state_rate=settings.state_rate,
            frame_rate=settings.frame_rate,
            x_hat0=None if x_hat0 is None else np.array(x_hat0),
            start=spec.start,
            ramp=settings.ramp,
            torque_limits=settings.torque_limits,
            feedback=settings.feedback,
        )
    except SimulationError as exc:
        return _row(spec, None, time.perf_counter() - t0, f"SimulationError: {exc}")
    # Through JSON, so that a row is the same whether it comes from here or from the file.
    result = json.loads(json.dumps(json_clean(logged.result.to_json())))
    saturated = None if settings.feedback is None else logged.saturated_strides
    return _row(spec, result, logged.wall_time, None, saturated)


def _resumed_row(spec: RunSpec, path: Path, settings: BatchSettings) -> dict[str, Any] | None:
    """The row of a complete existing file for this spec; None if there is none; an error if
    the file is a complete log of a different run."""
    meta = read_summary(path)
    if meta is None:
        return None
    run, gains = meta[RUN_META], meta[GAINS_META]
    want = {
        "v_d": spec.v_d,
        "hops": spec.hops,
        "state_rate": settings.state_rate,
        "frame_rate": settings.frame_rate,
        "mjcf_sha256": hashlib.sha256(spec.mjcf(settings.mjcf)).hexdigest(),
        "ramp": settings.ramp and spec.start == "drop",
        "torque_limits": settings.torque_limits,
    }
    differs = [k for k, v in want.items() if run.get(k) != v]
    differs += ["start"] if run.get("start", "drop") != spec.start else []
    differs += [k for k, v in spec.gains.as_dict().items() if gains.get(k) != v]
    law = None if settings.feedback is None else settings.feedback.as_doc()
    differs += ["feedback"] if meta.get(FEEDBACK_META, {}).get("file") != law else []
    if differs:
        raise BatchError(
            f"{path} exists but is a log of a different run ({', '.join(differs)} differ); "
            "remove it or use another output directory"
        )
    result = meta[RESULT_META]
    row = _row(spec, result["result"], result["wall_time"], None)
    if settings.feedback is not None:  # not in the log: unknown for a resumed run
        row = {**row, "saturated_strides": None}
    return row


# ---------------------------------------------------------------------------- the batch
def gait_starts(specs: Sequence[RunSpec], mjcf: bytes) -> dict[int, list[float]]:
    """The start state of every run that starts on the gait, by index, found before any run
    starts (and shipped with its task: a remote worker needs no orbits file).

    Parameters
    ----------
    specs
        The runs.
    mjcf
        The batch's MJCF text.

    Returns
    -------
    dict[int, list[float]]
        x_hat (13 numbers) of each run with ``start="gait"``, by its index.

    Raises
    ------
    BatchError
        Naming the run, if its gait cannot be found.
    """
    states = {}
    for spec in specs:
        if spec.start == "gait":
            try:
                table = GaitTable.load(spec.gains, spec.mjcf(mjcf))
                states[spec.index] = table.state(spec.v_d).tolist()
            except ValueError as exc:
                raise BatchError(f"run {spec.index} (v_d = {spec.v_d:+.4f}): {exc}") from None
    return states


def _csv(rows: list[dict[str, Any]]) -> str:
    """One line per run; the gains and the summary by their own names, other nested keys
    dotted (``fall.time``, ``settled_impacts.slip``); null as an empty field."""
    flat = []
    for row in rows:
        out: dict[str, Any] = {}
        for key, value in row.items():
            if isinstance(value, dict):
                out.update(flatten(value, "" if key in ("gains", "summary") else f"{key}."))
            elif not (key in ("fall", "summary") and value is None):
                out[key] = value
        flat.append(out)
    keys = list(dict.fromkeys(k for r in flat for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for r in flat:
        writer.writerow({k: "" if r.get(k) is None else r[k] for k in keys})
    return buf.getvalue()


def run_batch(
    specs: Sequence[RunSpec],
    out_dir: str | Path,
    *,
    xml_path: str | Path | None = None,
    state_rate: float = 1000.0,
    frame_rate: float = 100.0,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    grid: dict[str, Any] | None = None,
    ramp: bool = True,
    torque_limits: bool = True,
    feedback: StrideFeedback | None = None,
) -> list[dict[str, Any]]:
    """Run the grid, write ``summary.json`` and ``summary.csv``, return the rows (by index).

    Parameters
    ----------
    specs
        The runs (:func:`make_grid`).
    out_dir
        The batch directory (created if needed).
    xml_path
        The MJCF file (None: the package's).
    state_rate
        ``/hopper/state`` messages per simulated second.
    frame_rate
        ``/hopper/tf`` messages per simulated second.
    workers
        The number of local worker processes (None: one per core).
    scheduler
        The address of a Dask scheduler (``tcp://host:port``); None: local processes.
    resume
        Whether a run whose complete file exists is skipped (its row read back from the file).
    progress
        Whether a tqdm bar shows the progress.
    grid
        The grid's description, stored under ``"grid"`` in ``summary.json``.
    ramp
        Whether a run from the drop ramps v_d up from 0.
    torque_limits
        Whether the motors' torque limits hold.
    feedback
        The stride feedback of every run (None: the paper's controller).

    Returns
    -------
    list[dict[str, Any]]
        The runs' rows, in the order of ``specs``.

    Raises
    ------
    ModelError
        If the MJCF cannot be read or is not a valid hopper.
    BatchError
        If a run's gait cannot be found, the directory cannot be written, or (with ``resume``)
        an existing complete file is a log of a different run.
    FeedbackError
        If a run's v_d lies outside the feedback's nodes.
    """
    out = Path(out_dir)
    src = Path(xml_path) if xml_path is not None else MODEL_XML
    try:
        mjcf = src.read_bytes()
    except OSError as exc:
        raise ModelError(f"cannot read MJCF file {src}: {exc.strerror}") from None
    load_model(mjcf, src.name)  # a bad model is one line here, before any worker starts
    if feedback is not None:
        for spec in specs:
            feedback.check(spec.v_d)
    settings = BatchSettings(
        mjcf, src.name, float(state_rate), float(frame_rate), ramp, torque_limits, feedback
    )
    starts = gait_starts(specs, mjcf)
    check_out_dir(out, BatchError)
    rows: dict[int, dict[str, Any]] = {}
    todo = []
    for spec in specs:
        row = _resumed_row(spec, out / spec.file, settings) if resume else None
        if row is None:
            todo.append(spec)
        else:
            rows[spec.index] = row
    with (
        executor(workers, scheduler) as pool,
        tqdm(
            total=len(specs), initial=len(rows), unit="run", desc="batch", disable=not progress
        ) as bar,
    ):
        futures = [
            pool.submit(run_one, spec, str(out), settings, starts.get(spec.index)) for spec in todo
        ]
        try:
            for fut in cf.as_completed(futures):
                row = fut.result()
                rows[row["run"]] = row
                bar.update(1)
        finally:  # on an error or Ctrl-C, do not start the runs still queued
            for fut in futures:
                fut.cancel()
    ordered = [rows[s.index] for s in specs]
    summary = {
        "grid": grid or {},
        "state_rate": settings.state_rate,
        "frame_rate": settings.frame_rate,
        "mjcf": settings.mjcf_name,
        **({} if feedback is None else {"feedback": feedback.as_doc()}),
        "runs": ordered,
    }
    write_text(out / SUMMARY_JSON, json.dumps(summary, indent=1, allow_nan=False) + "\n")
    write_text(out / SUMMARY_CSV, _csv(ordered))
    return ordered
