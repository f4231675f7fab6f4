"""The gain schedule figure: the worst nontrivial |mu| against v_d along each schedule
(:mod:`mjhop.analysis.design.schedule`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mjhop.analysis.figures.paper import check_figure_path, save_figure
from mjhop.analysis.figures.robustness import SET_COLOURS
from mjhop.pictures.style import house_style, pyplot

#: The top of the figure's |mu| axis (larger values are marked at it with their value).
TOP = 1.3


def schedule_figure(docs: Sequence[dict[str, Any]], out: str | Path) -> None:
    """Worst nontrivial |mu| against v_d, one colour per run: the reference model as a line,
    MuJoCo as dots; |mu| = 1 marked.

    Parameters
    ----------
    docs
        The runs, each the ``--json`` output of ``mjhop-analyse schedule``.
    out
        The image file (.png, .pdf, .svg).

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written.
    """
    path = check_figure_path(out)
    plt = pyplot()
    with house_style():
        fig, ax = plt.subplots(figsize=(8.0, 4.2))
        for colour, doc in zip(SET_COLOURS, docs, strict=False):
            pts = doc["points"]
            v = [p["v_d"] for p in pts]
            ax.plot(v, [p["reference_worst"] for p in pts], "-", color=colour,
                    label=f"{doc['label']}: reference")  # fmt: skip
            mj = [(p["v_d"], p["mujoco_worst"]) for p in pts if p["mujoco_worst"] is not None]
            if mj:
                ax.plot(*zip(*mj, strict=True), "o", ms=4, mfc="none", color=colour,
                        label=f"{doc['label']}: MuJoCo")  # fmt: skip
            high = [(x, y) for x, y in zip(v, (p["reference_worst"] for p in pts)) if y > TOP]
            for x, y in high:  # off the axis: a triangle at the top, its value beside it
                ax.plot(x, TOP, "^", color=colour, ms=6)
                ax.annotate(f"{y:.2f}", (x, TOP), textcoords="offset points", xytext=(4, -10),
                            color=colour, fontsize=7)  # fmt: skip
        ax.set_ylim(top=TOP)
        ax.axhline(1.0, color="0.3", lw=0.8)
        ax.set_xlabel("v_d [m/s]")
        ax.set_ylabel("worst nontrivial |mu|")
        ax.set_title("Stability along v_d: orbits continued until they end or leave the nodes")
        ax.legend(loc="best", fontsize=7)
        save_figure(fig, path)
