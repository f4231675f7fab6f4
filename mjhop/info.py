"""What ``mjhop info`` prints about a run log."""

from __future__ import annotations

import hashlib

import numpy as np

from mjhop.runlog import RunLog
from mjhop.runlog.schema import RESULT_META, VERSIONS_META

_START_NAMES = {"drop": "standing drop", "gait": "periodic gait", "given": "given state"}


def describe(log: RunLog) -> list[str]:
    """The lines ``mjhop info`` prints.

    Parameters
    ----------
    log
        The run log, complete or not.

    Returns
    -------
    list[str]
        The lines, without newlines: file, status, run settings, simulated span, channels,
        strides, outcome and versions.
    """
    run = log.run
    lines = [f"file: {log.path}"]
    if log.complete:
        lines.append("status: complete")
    else:
        lines.append(f"status: INCOMPLETE: {log.stop}")
    case = f", case {run['case']}" if run.get("case") else ""
    start = _START_NAMES.get(run.get("start", ""))  # a log may lack it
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
    fb = log.feedback  # checked as a feedback file: an edited one is a LogError
    if fb is not None:
        span = f"{fb.nodes[0]:+g} .. {fb.nodes[-1]:+g} m/s"
        lines.append(f"feedback: on {', '.join(fb.inputs)}, {len(fb.nodes)} nodes, v_d {span}")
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
