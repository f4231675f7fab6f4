"""Replay a log: re-run it from its own metadata and MJCF attachment and compare the strides
bit for bit (``mjhop replay``)."""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjhop.params import load_model
from mjhop.runlog.reader import read_run
from mjhop.runlog.schema import dumps
from mjhop.sim import Simulator


def _bits(x: Any) -> Any:
    """A value's exact identity: the IEEE bits of a float, else the value."""
    return struct.pack("<d", x) if isinstance(x, float) else x


@dataclass(frozen=True)
class ReplayReport:
    """Result of :func:`replay`: the strides logged and replayed, the differences found.

    Attributes
    ----------
    logged
        Strides in the log.
    replayed
        Strides of the replay.
    mismatches
        One line per difference found (empty: the replay matches bit for bit).
    """

    logged: int
    replayed: int
    mismatches: list[str]

    @property
    def match(self) -> bool:
        """Whether the replay matches the log: no mismatches."""
        return not self.mismatches


def replay(path: str | Path) -> ReplayReport:
    """Re-run a complete log from its own metadata and MJCF attachment (with
    ``Simulator.run``, the speed ramp and the torque limits as recorded) and compare every
    stride and impact record bit for bit.

    Parameters
    ----------
    path
        A complete run log (``.mcap``).

    Returns
    -------
    ReplayReport
        The strides logged and replayed and the differences found (strides, impacts, the
        fall, split stances, the MJCF's sha256).

    Raises
    ------
    mjhop.runlog.LogError
        The file is not a readable, complete run log.
    mjhop.params.ModelError
        The attached MJCF does not compile or fails the model's checks.
    """
    log = read_run(path)
    run, mismatches = log.run, []
    mjcf = log.mjcf
    if hashlib.sha256(mjcf).hexdigest() != run["mjcf_sha256"]:
        mismatches.append("the MJCF attachment differs from the one recorded (sha256)")
    model = load_model(mjcf, run["mjcf"])
    # a log that records no torque_limits was run with the limits
    limits = run.get("torque_limits", True)
    sim = Simulator(log.gains, run["v_d"], model=model, torque_limits=limits)
    sim.feedback = log.feedback
    sim.reset(log.start_state)
    if sim.feedback is not None and run["start"] == "gait":
        sim.apply_feedback()  # a gait start is a lift-off: corrected at once, as it was
    if sim.feedback is not None and run["start"] == "drop":
        sim.arm_drop_transition()  # its planned transition from the drop, if it has one
    if run.get("ramp", False):
        sim.ramp(run["v_d"], start=0.0)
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
