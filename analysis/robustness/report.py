"""The robustness report of one gait: GSN, survivable disturbances, the basin estimate and MFPT
(:mod:`~mjhop.analysis.robustness.disturbances`, :mod:`~mjhop.analysis.robustness.gsn`,
:mod:`~mjhop.analysis.robustness.mfpt`)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from mjhop.analysis.robustness.disturbances import (
    BASIN_SAMPLES,
    BASIN_SCALE,
    CHECK_STRIDES,
    RETURN_STRIDE,
    RETURN_TOL,
    SPEED_SCALE,
    basin,
    gsn_report,
    mujoco_gait,
    survivable_disturbances,
)
from mjhop.analysis.robustness.gsn import UNITS
from mjhop.analysis.robustness.mfpt import SPREAD, mfpt
from mjhop.feedback import StrideFeedback
from mjhop.params import Gains

#: The parts of a report (``mjhop-analyse robustness --only``), and those run by default.
PARTS = ("gsn", "survival", "basin", "mfpt")
DEFAULT_PARTS = PARTS[:3]


def report(
    gains: Gains,
    v_d: float,
    parts: Sequence[str] = DEFAULT_PARTS,
    samples: int = BASIN_SAMPLES,
    scale: float = BASIN_SCALE,
    seed: int = 0,
    workers: int | None = None,
    spread: float | None = None,
    progress: Callable[[str], None] | None = None,
    feedback: StrideFeedback | None = None,
) -> dict[str, Any]:
    """The robustness report at v_d: some parts of :data:`PARTS`, with the wall time of each;
    with a stride ``feedback``, of the closed loop (MuJoCo's trials through the simulator's
    feedback, the GSN on the reference model's closed loop).

    Parameters
    ----------
    gains
        The controller gains.
    v_d
        Target speed (m/s).
    parts
        The parts to run, of :data:`PARTS`, in this order.
    samples
        The basin's number of samples.
    scale
        The basin samples' scale s (in envelopes).
    seed
        The basin's seed, also MFPT's.
    workers
        Processes for the basin and the closed loop's Newton (None: one per core).
    spread
        ``mfpt``: :mod:`mjhop.analysis.robustness.mfpt` on terrain of this spread, m (None: its
        SPREAD).
    progress
        Called with each part's name when it is done.
    feedback
        The stride feedback (None: the paper's controller).

    Returns
    -------
    dict[str, Any]
        ``v_d``, ``gains``, ``period`` (T*, s), ``return`` (the return criterion), ``seconds``
        (the wall time per part) and one entry per part run.

    Raises
    ------
    ValueError
        If a part is not one of :data:`PARTS`.
    FeedbackError
        v_d lies outside the feedback's nodes.
    """
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise ValueError(f"unknown part(s) {bad}; choose from {list(PARTS)}")
    if feedback is not None:
        feedback.check(v_d)
    gait = mujoco_gait(gains, v_d, feedback, workers)
    doc: dict[str, Any] = {
        "v_d": v_d,
        "gains": gains.as_dict(),
        "period": gait.period,
        "return": {
            "stride": RETURN_STRIDE,
            "checked_strides": CHECK_STRIDES,
            "tolerance": RETURN_TOL,
            "speed_scale": SPEED_SCALE,
        },
        "seconds": {},
    }
    jobs: dict[str, Callable[[], Any]] = {
        "gsn": lambda: gsn_report(gait),
        "survival": lambda: survivable_disturbances(gait),
        "basin": lambda: basin(gait, samples, scale, seed, workers),
        "mfpt": lambda: mfpt(gait, SPREAD if spread is None else spread, seed=seed),
    }
    for part in parts:
        start = time.perf_counter()
        doc[part] = jobs[part]()
        doc["seconds"][part] = time.perf_counter() - start
        if progress is not None:
            progress(part)
    return doc


def report_text(doc: dict[str, Any]) -> str:
    """The report as a few lines of text.

    Parameters
    ----------
    doc
        A report of :func:`report`.

    Returns
    -------
    str
        One line for the header and one or more per part.
    """
    loop = f", closed by the stride feedback {doc['feedback']}" if "feedback" in doc else ""
    lines = [f"robustness at v_d = {doc['v_d']:+g} m/s{loop} (T* = {doc['period']:.5f} s)"]
    if "gsn" in doc:
        for name in ("step", "push"):
            part = doc["gsn"][name]
            cells = ", ".join(
                f"{k} {v:.4g} {UNITS[k]}/{part['per']}" for k, v in part["gsn"].items()
            )
            worst = max(part["check"]["relative_difference"].values())
            lines.append(f"  GSN {name}: {cells} (MuJoCo check: worst relative difference "
                         f"{worst:.3g} over {part['check']['strides']} strides)")  # fmt: skip
    if "survival" in doc:
        s = doc["survival"]
        lines.append(f"  largest step down {1e3 * s['step_down']['value']:.1f} mm, step up "
                     f"{1e3 * s['step_up']['value']:.1f} mm; push forwards "
                     f"{s['push_forward']['value']:.2f} N s, backwards "
                     f"{s['push_backward']['value']:.2f} N s")  # fmt: skip
    if "basin" in doc:
        b = doc["basin"]
        lines.append(f"  basin: {b['returned']} of {b['samples']} returned ({b['fraction']:.2f};"
                     f" scale {b['scale']:g} envelopes, seed {b['seed']}); the others: "
                     f"{b['failures']}")  # fmt: skip
    if "mfpt" in doc:
        m = doc["mfpt"]
        lo, hi = m["interval"]
        value = "none failed" if m["mfpt"] is None else f"{m['mfpt']:.1f} strides"
        lines.append(f"  MFPT on terrain of spread {1e3 * m['spread']:g} mm: {value} (95 %: "
                     f"{lo:.1f} .. {'inf' if hi is None else f'{hi:.1f}'}; {m['failures']} "
                     f"failures in {m['strides']} strides, {m['episodes']} episodes: "
                     f"{m['by_kind']})")  # fmt: skip
    return "\n".join(lines)
