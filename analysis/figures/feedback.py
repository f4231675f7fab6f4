"""The stride feedback figure: the worst nontrivial |mu| against v_d, the paper's gains beside
the feedback (:mod:`mjhop.analysis.design.feedback`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mjhop.analysis.figures.paper import check_figure_path, save_figure
from mjhop.pictures.style import house_style, pyplot


def feedback_figure(report: dict[str, Any], out: str | Path, target: float = 0.3) -> None:
    """Worst nontrivial |mu| against v_d from a ``feedback`` report: the paper's gains and the
    feedback, MuJoCo (dots, finite differences) and the reference model (lines); ``target``
    and |mu| = 1 marked.

    Parameters
    ----------
    report
        The JSON report of ``mjhop-analyse feedback``.
    out
        The image path (a supported extension, a writable folder).
    target
        The acceptance line.

    Raises
    ------
    FigureError
        A bad image path.
    """
    path = check_figure_path(out)
    nodes = [n for n in report["nodes"] if n["error"] is None]
    v = [n["v_d"] for n in nodes]
    plt = pyplot()
    with house_style():
        fig, ax = plt.subplots(figsize=(8.0, 4.2))
        for key, label, style in (
            ("paper_max_nontrivial_abs", "paper's gains, MuJoCo", "o"),
            ("reference_paper_max_nontrivial_abs", "paper's gains, reference", "-"),
            ("max_nontrivial_abs", "feedback, MuJoCo", "s"),
            ("reference_max_nontrivial_abs", "feedback, reference", "--"),
        ):
            ax.plot(v, [n[key] for n in nodes], style, ms=4, mfc="none", label=label)
        ax.axhline(1.0, color="0.3", lw=0.8)
        ax.axhline(target, color="0.5", lw=0.8, ls=":")
        ax.set_ylim(0.0, 1.1)
        ax.set_xlabel("v_d [m/s]")
        ax.set_ylabel("worst nontrivial |mu|")
        ax.set_title("Stride feedback: worst nontrivial Floquet multiplier along v_d")
        ax.legend(loc="best", fontsize=7)
        save_figure(fig, path)
