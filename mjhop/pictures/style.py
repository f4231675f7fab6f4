"""The project's figures: matplotlib on Agg, one house style, checked paths, whole files.

Used by ``mjhop plot`` (:mod:`mjhop.pictures.logplot`) and by the analysis figures
(:mod:`mjhop.analysis.figures.paper`, :mod:`mjhop.analysis.figures.branches`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, cast

from mjhop.files import atomic_write, check_output

#: The image formats a figure may be written as.
PLOT_FORMATS = (".png", ".pdf", ".svg")


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend (imported on first use: it is slow
    to import, and the command lines that never draw should not pay for it).

    Returns
    -------
    module
        The ``matplotlib.pyplot`` module.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@contextmanager
def house_style() -> Iterator[None]:
    """The common look of the project's figures.

    Yields
    ------
    None
        Inside the block, matplotlib's rc settings are the house style's.
    """
    style: dict[str, Any] = {
        "figure.dpi": 110,
        "savefig.dpi": 110,
        "font.size": 9,
        "axes.titlesize": 10,
        "axes.labelsize": 9,
        "axes.grid": True,
        "grid.alpha": 0.3,
        "grid.linewidth": 0.6,
        "legend.fontsize": 8,
        "legend.framealpha": 0.85,
        "axes.spines.top": False,
        "axes.spines.right": False,
        "lines.linewidth": 1.4,
    }
    with pyplot().rc_context(cast(Any, style)):
        yield


def check_plot_path(out: str | Path, error: type[Exception] = ValueError) -> Path:
    """``out`` if its extension is one of :data:`PLOT_FORMATS` and its folder is writable.

    Parameters
    ----------
    out
        The figure's path.
    error
        The exception type raised otherwise.

    Returns
    -------
    pathlib.Path
        ``out`` as a Path.

    Raises
    ------
    Exception
        ``error`` (one line naming the path and what is allowed): a bad extension, a missing
        folder, or no permission to write.
    """
    return check_output(out, PLOT_FORMATS, error, kind="figure")


def save_figure(fig: Any, path: Path) -> None:
    """Save a matplotlib figure atomically (an interrupted save leaves no file) and close it.

    Parameters
    ----------
    fig
        The matplotlib figure (closed afterwards, also on failure).
    path
        The output file; its extension gives the format.
    """
    try:
        with atomic_write(path) as part:
            fig.savefig(part, bbox_inches="tight", format=path.suffix.lstrip(".").lower())
    finally:
        pyplot().close(fig)
