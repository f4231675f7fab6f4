"""Figures of continuation results: the branch diagram (and the two-parameter chart).

:func:`branch_diagram` draws, from ``mjhop-analyse continue --json`` reports, the parameter
against max |mu| of the nontrivial multipliers (stable stretches solid, unstable dashed, the
unit circle dotted, every bifurcation and event marked and named) and, below, the period per
stride.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.analysis.figures.paper import MODEL_COLOURS, FigureError, check_figure_path
from mjhop.pictures.style import house_style, pyplot, save_figure

MARKERS = {"fold": "s", "branch point": "P", "flip": "v", "neimark-sacker": "D"}
#: Top of the |mu| axis of the branch diagram (larger values are clipped and said so).
Y_CLIP = 2.2


def _runs(points: list[dict[str, Any]]) -> list[tuple[bool, list[dict[str, Any]]]]:
    """The points cut into stretches of one verdict (neighbouring stretches share a point)."""
    runs: list[tuple[bool, list[dict[str, Any]]]] = []
    for pt in points:
        stable = bool(pt["orbit_stable"])
        if runs and runs[-1][0] == stable:
            runs[-1][1].append(pt)
        else:
            runs.append((stable, ([runs[-1][1][-1]] if runs else []) + [pt]))
    return runs


def branch_diagram(reports: Sequence[dict[str, Any]], out: str | Path) -> None:
    """Write the branch diagram of ``reports`` (continue --json objects) to ``out``.

    Parameters
    ----------
    reports
        The runs of ``mjhop-analyse continue --json`` (its ``runs``), one colour per model.
    out
        The image file (.png, .pdf, .svg).

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written, or no report has a
        branch point.
    """
    path = check_figure_path(out)
    if not reports or not any(b["points"] for r in reports for b in r["branches"]):
        raise FigureError("no branch points to plot")
    models = sorted({r["model"] for r in reports})
    plt = pyplot()
    with house_style():
        fig, (ax, ax2) = plt.subplots(
            2, 1, figsize=(8.6, 6.0), sharex=True, gridspec_kw={"height_ratios": [2, 1.1]}
        )
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        labelled: set[str] = set()
        for rep in reports:
            colour = MODEL_COLOURS[models.index(rep["model"]) % len(MODEL_COLOURS)]
            for br in rep["branches"]:
                n = br["period_strides"]
                lw = 1.8 if n == 1 else 1.1
                for stable, pts in _runs(br["points"]):
                    p = [q["p"] for q in pts]
                    key = f"{rep['model']}, period {n}, {'stable' if stable else 'unstable'}"
                    ax.plot(p, [q["max_abs"] for q in pts], "-" if stable else "--", color=colour,
                            lw=lw, label=None if key in labelled else key)  # fmt: skip
                    labelled.add(key)
                    ax2.plot(p, [q["period"] / n for q in pts], "-" if stable else "--",
                             color=colour, lw=lw)  # fmt: skip
                for bif in br["bifurcations"]:
                    _mark(ax, bif, colour, models.index(rep["model"]))
        top = max(q["max_abs"] for r in reports for b in r["branches"] for q in b["points"])
        if top > Y_CLIP:  # a point at a nonsmooth end can have a meaningless huge |mu|
            low = min(q["max_abs"] for r in reports for b in r["branches"] for q in b["points"])
            ax.set_ylim(min(low, 1.0) - 0.05, Y_CLIP)
            ax.set_title(f"(max |μ| clipped at {Y_CLIP:g}; largest {top:.3g})", loc="right",
                         fontsize=7)  # fmt: skip
        ax.set_ylabel("max |μ| (nontrivial)")
        ax.legend(loc="best", fontsize=7)
        ax2.set_ylabel("period per stride [s]")
        ax2.set_xlabel(reports[0]["param"])
        ax.set_title(f"Continuation in {reports[0]['param']}")
        save_figure(fig, path)


def _short(name: str) -> str:
    """An event's or a nonsmooth point's name as a figure label."""
    if "friction" in name:
        return "friction = 1.5"
    return "nonsmooth" if "jumps" in name else name


def _mark(ax: Any, bif: dict[str, Any], colour: str, k: int) -> None:
    """Mark and name a bifurcation or event; the k-th model's labels go above (k even) or
    below (k odd) the curve, so that two models' labels do not overlap."""
    y = min(bif["point"]["max_abs"], Y_CLIP)
    if bif["multiplier"] is None:
        ax.plot([bif["p"]], [y], "o", mfc="white", color=colour, ms=6)
        text = _short(bif["name"])
    else:
        ax.plot([bif["p"]], [y], MARKERS.get(bif["name"], "o"), color=colour, ms=7)
        mu = bif["multiplier"]
        text = f"{bif['name']} {bif['p']:.4f}\nμ = {mu['re']:.3f}{mu['im']:+.3f}i"
    offset = (4, 8) if k % 2 == 0 else (4, -26)
    if bif["multiplier"] is None:  # events below the bifurcation labels
        offset = (offset[0], offset[1] - 16 if k % 2 else offset[1] + 22)
    ax.annotate(text, (bif["p"], y), xytext=offset, textcoords="offset points", fontsize=7,
                color=colour)  # fmt: skip


def _broken(xy: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """The curve's points with a NaN row wherever it skips a column (no crossing there), so
    that the line is not drawn across the gap."""
    index = [int(np.argmin(np.abs(columns - px))) for px in xy[:, 0]]
    rows: list[np.ndarray] = []
    for i, (j, row) in enumerate(zip(index, xy, strict=True)):
        if i and j != index[i - 1] + 1:
            rows.append(np.full(2, np.nan))
        rows.append(row)
    return np.array(rows)


CURVE_STYLES = {"fold": "k-s", "branch point": "k-P", "flip": "m-v", "neimark-sacker": "k-D"}
#: Curves of events (the required friction) and of nonsmooth points: not bifurcations.
EVENT_STYLE, NONSMOOTH_STYLE = "g-o", "c:x"


def stability_chart(doc: dict[str, Any], out: str | Path) -> None:
    """Write the two-parameter chart of :func:`mjhop.analysis.continuation.chart.chart`'s JSON to
    ``out``: max |mu| shaded on the grid (diverging at 1, grey where no orbit was found), the
    unit level of the grid dotted, the continued boundary curves solid and named.

    Parameters
    ----------
    doc
        The chart's JSON document (``mjhop-analyse chart --json``).
    out
        The image file (.png, .pdf, .svg).

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written, or no grid point
        has an orbit.
    """
    from matplotlib.colors import TwoSlopeNorm

    path = check_figure_path(out)
    x, y = np.array(doc["x"]["values"]), np.array(doc["y"]["values"])
    grid = np.array([[np.nan if v is None else v for v in row] for row in doc["max_abs"]])
    if not np.isfinite(grid).any():
        raise FigureError("no orbit anywhere on the chart's grid")
    plt = pyplot()
    with house_style():
        fig, ax = plt.subplots(figsize=(7.4, 5.6))
        ax.set_facecolor("0.82")
        lo, hi = float(np.nanmin(grid)), float(np.nanmax(grid))
        norm = TwoSlopeNorm(1.0, vmin=min(lo, 0.99), vmax=max(hi, 1.01))
        mesh = ax.pcolormesh(x, y, grid, shading="nearest", cmap="RdBu_r", norm=norm)
        fig.colorbar(mesh, ax=ax, label="max |μ| (nontrivial), grey: no orbit")
        if np.isfinite(grid).sum() >= 4 and lo < 1.0 < hi:
            ax.contour(x, y, grid, levels=[1.0], colors="0.3", linestyles=":", linewidths=1.0)
        for name, lines in doc["boundaries"].items():
            style = CURVE_STYLES.get(name, NONSMOOTH_STYLE if "nonsmooth" in name else EVENT_STYLE)
            for k, pts in enumerate(lines):
                xy = _broken(np.array([row[:2] for row in pts], dtype=float), x)
                ax.plot(xy[:, 0], xy[:, 1], style, ms=3.5, lw=1.6,
                        label=f"{name} (continued)" if k == 0 else None)  # fmt: skip
        ax.set_xlabel(doc["x"]["name"])
        ax.set_ylabel(doc["y"]["name"])
        ax.set_title(f"Stability chart, {doc['model']} model: {doc['x']['name']} vs "
                     f"{doc['y']['name']}")  # fmt: skip
        if doc["boundaries"]:
            ax.legend(loc="best", fontsize=7)
        save_figure(fig, path)
