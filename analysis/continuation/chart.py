"""Two-parameter stability charts: boundary curves by continuation, over a coarse map of max |mu|.

For each of the N_x values of x the gait is continued in y from y0 (the base setting's y, clipped
to [y_LO, y_HI], where the known orbit is nearest) down to y_LO and up to y_HI
(:func:`mjhop.analysis.continuation.branches.continue_gait`, no branch switching). Every
bifurcation the
test functions locate on that branch (to p_tol in y) is a point (x, y*) of a boundary curve
(the curve of that codimension-one condition in the plane); the points of one kind, column by
column in order along y, are joined into curves. The same branches give the shaded map: max
|mu| of the nontrivial multipliers at the N_y grid values of y, interpolated along the branch
between its two points that bracket y (NaN where the branch ended before y: no orbit found
there, and in a column whose start has no orbit). The columns are independent tasks
(:func:`mjhop.analysis.continuation.branches.run_requests`: local processes or a Dask cluster, the
same
numbers either way).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjhop.analysis.continuation.branches import Request, default_settings, run_requests
from mjhop.analysis.continuation.family import PARAMETERS, Setting, check_covered
from mjhop.feedback import StrideFeedback
from mjhop.pool import Workers


@dataclass(frozen=True)
class Axis:
    """A chart axis: parameter ``name`` at ``n`` values from ``lo`` to ``hi``.

    Attributes
    ----------
    name
        The parameter, one of :data:`~mjhop.analysis.continuation.family.PARAMETERS`.
    lo
        The lowest value.
    hi
        The highest value.
    n
        The number of values.
    """

    name: str
    lo: float
    hi: float
    n: int

    @property
    def values(self) -> np.ndarray:
        """The ``n`` values from ``lo`` to ``hi``, evenly spaced."""
        return np.linspace(self.lo, self.hi, self.n)


#: The most values of a chart axis (each column is a continuation: seconds to minutes).
MAX_AXIS_POINTS = 1000


def parse_axis(text: str) -> Axis:
    """``NAME:LO:HI:N`` -> Axis, or a ValueError saying what is wrong.

    Parameters
    ----------
    text
        The axis as ``NAME:LO:HI:N``.

    Returns
    -------
    Axis
        The axis.

    Raises
    ------
    ValueError
        If the text is not four fields, names an unknown parameter, has fields that are not
        numbers, or does not have finite LO < HI and N >= 2.
    """
    parts = text.split(":")
    if len(parts) != 4:
        raise ValueError(f"axis must be NAME:LO:HI:N, got {text!r}")
    name = parts[0]
    if name not in PARAMETERS:
        raise ValueError(f"unknown parameter {name!r} in {text!r}; known: {', '.join(PARAMETERS)}")
    try:
        lo, hi, n = float(parts[1]), float(parts[2]), int(parts[3][:30])
    except ValueError:
        raise ValueError(f"axis must be NAME:LO:HI:N with numbers, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi or n < 2:
        raise ValueError(f"axis needs finite LO < HI and N >= 2, got {text!r}")
    if n > MAX_AXIS_POINTS or len(parts[3]) > 30:
        raise ValueError(
            f"axis {text[:60]!r}: N = {parts[3][:30]} must be at most {MAX_AXIS_POINTS}"
        )
    return Axis(name, lo, hi, n)


def column_requests(
    model: str,
    x: Axis,
    y: Axis,
    base: Setting,
    p_tol: float = 1e-6,
    feedback: StrideFeedback | None = None,
) -> list[list[Request]]:
    """Per value of x, the continuations in y from y0 (the setting's y clipped to [LO, HI]:
    the known orbit is nearest there) to LO and to HI (one of them if y0 is an end).

    Parameters
    ----------
    model
        "reference" or "mujoco".
    x
        The axis across the columns.
    y
        The axis continued in.
    base
        The setting of the other parameters.
    p_tol
        The location accuracy (in y) of bifurcations and ends.
    feedback
        A stride feedback: the closed loop's chart (None: the paper's controller).

    Returns
    -------
    list[list[Request]]
        Per value of x, its one or two requests (no branch switching).
    """
    y0 = float(np.clip(base.get(y.name), y.lo, y.hi))
    columns = []
    for v in x.values:
        at = base.with_(x.name, float(v))
        ends = [e for e in (y.lo, y.hi) if e != y0]
        columns.append(
            [
                Request(
                    model,
                    y.name,
                    y0,
                    e,
                    at,
                    default_settings(y0, e, p_tol),
                    switch=False,
                    feedback=feedback,
                )  # fmt: skip
                for e in ends
            ]
        )
    return columns


def merge_column(reports: list[dict[str, Any]]) -> tuple[dict[str, Any] | None, str]:
    """One column's branch from LO to HI (the part towards LO reversed, then the part towards
    HI) and why it ended at each side; None if no part has an orbit.

    Parameters
    ----------
    reports
        The column's reports (:func:`~mjhop.analysis.continuation.branches.run_request`).

    Returns
    -------
    tuple[dict[str, Any] or None, str]
        The branch (``points`` and ``bifurcations``, in order of y) or None, and the ends
        joined by "; ".
    """
    parts = [r["branches"][0] for r in reports if r["branches"]]
    ends = "; ".join(r["error"] or r["branches"][0]["end"] for r in reports)
    if not parts:
        return None, ends
    if len(parts) == 2:
        down, up = (
            parts if parts[0]["points"][-1]["p"] < parts[1]["points"][-1]["p"] else parts[::-1]
        )
        points = down["points"][::-1] + up["points"][1:]
        bifs = down["bifurcations"][::-1] + up["bifurcations"]
        return {"points": points, "bifurcations": bifs}, ends
    one = parts[0]
    if one["points"][-1]["p"] < one["points"][0]["p"]:
        return {"points": one["points"][::-1], "bifurcations": one["bifurcations"][::-1]}, ends
    return one, ends


def on_grid(points: Sequence[dict[str, Any]], grid: np.ndarray) -> np.ndarray:
    """max |mu| at the grid values, interpolated between the first two branch points that
    bracket each (NaN where none do).

    Parameters
    ----------
    points
        The branch's point reports, in order along it.
    grid
        The values of y.

    Returns
    -------
    numpy.ndarray
        ``max |mu|`` at each grid value, shape (len(grid),).
    """
    out = np.full(len(grid), np.nan)
    for j, g in enumerate(grid):
        for a, b in zip(points, points[1:]):
            if min(a["p"], b["p"]) <= g <= max(a["p"], b["p"]):
                w = 0.0 if b["p"] == a["p"] else (g - a["p"]) / (b["p"] - a["p"])
                out[j] = a["max_abs"] + w * (b["max_abs"] - a["max_abs"])
                break
    if len(points) == 1 and points[0]["p"] == grid[0]:
        out[0] = points[0]["max_abs"]
    return out


def chart(
    model: str,
    x: Axis,
    y: Axis,
    base: Setting,
    workers: Workers = None,
    scheduler: str | None = None,
    p_tol: float = 1e-6,
    progress: Callable[[int, int], None] | None = None,
    feedback: StrideFeedback | None = None,
) -> dict[str, Any]:
    """The chart's JSON: axes, the max |mu| grid (rows: y, columns: x), the boundary curves
    (per bifurcation or event name, its curves: the k-th crossing of each column joined, as
    [x, y, re mu, im mu] rows) and why each column's branch ended.

    Parameters
    ----------
    model
        "reference" or "mujoco".
    x
        The axis across the columns.
    y
        The axis continued in.
    base
        The setting of the other parameters.
    workers
        Local processes (see :func:`~mjhop.analysis.continuation.branches.run_requests`).
    scheduler
        The address of a Dask scheduler (None: local).
    p_tol
        The location accuracy (in y) of the boundary points.
    progress
        ``progress(done, total)`` is called before the first continuation and after each.
    feedback
        A stride feedback: the closed loop's chart (None: the paper's controller); both axes
        must be covered by its nodes (:func:`~mjhop.analysis.continuation.family.check_covered`).

    Returns
    -------
    dict[str, Any]
        ``model``, ``x``, ``y``, ``parameters``, ``max_abs`` (rows: y, columns: x; None where
        no orbit), ``boundaries``, ``ends``, ``seconds`` and ``cpu_seconds``.

    Raises
    ------
    FeedbackError
        With a feedback, an axis or the base v_d that its nodes do not cover.
    """
    if feedback is not None:
        for axis in (x, y):
            check_covered(feedback, axis.name, [axis.lo, axis.hi])
        if "v_d" not in (x.name, y.name):
            check_covered(feedback, "v_d", [base.v_d])
    columns = column_requests(model, x, y, base, p_tol, feedback)
    flat_reqs = [r for col in columns for r in col]
    tick = progress or (lambda done, total: None)
    count = [0]

    def one_done() -> None:
        count[0] += 1
        tick(count[0], len(flat_reqs))

    tick(0, len(flat_reqs))
    flat = run_requests(flat_reqs, workers, scheduler, one_done)
    reports, k = [], 0
    for col in columns:
        reports.append(flat[k : k + len(col)])
        k += len(col)
    merged = [merge_column(reps) for reps in reports]
    mains = [m for m, _ in merged]
    grid = np.array([on_grid(b["points"] if b else [], y.values) for b in mains]).T
    curves: dict[str, list[list[list[float | None]]]] = {}
    for xv, main in zip(x.values, mains, strict=True):
        seen: dict[str, int] = {}
        for bif in main["bifurcations"] if main else []:
            name, mu = bif["name"], bif["multiplier"]
            k = seen[name] = seen.get(name, -1) + 1
            row = [float(xv), bif["p"]] + ([mu["re"], mu["im"]] if mu else [None, None])
            lines = curves.setdefault(name, [])
            lines += [[] for _ in range(k + 1 - len(lines))]
            lines[k].append(row)
    return {
        "model": model,
        "x": {"name": x.name, "values": x.values.tolist()},
        "y": {"name": y.name, "values": y.values.tolist()},
        "parameters": base.as_dict(),
        "max_abs": [[None if math.isnan(v) else float(v) for v in row] for row in grid],
        "boundaries": curves,
        "ends": [ends for _, ends in merged],
        "seconds": sum(rep["seconds"] for rep in flat),
        "cpu_seconds": sum(rep["cpu_seconds"] for rep in flat),
    }
