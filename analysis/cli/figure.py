"""``figure NAME``: the paper's Fig. 3, or the stability diagram / convergence plot of the
analyser's ``sweep`` / ``converge --json`` rows (:mod:`mjhop.analysis.figures.paper`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from mjhop.analysis.cli._shared import Subparsers
from mjhop.analysis.figures.paper import FigureError, convergence_plot, fig3, stability_diagram
from mjhop.sim import SimulationError


def _read_rows(path: str) -> Any:
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise FigureError(f"cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise FigureError(f"{path} is not JSON: {exc.msg} at line {exc.lineno}") from None
    return rows_from_json(doc)


def rows_from_json(doc: Any) -> Any:
    """The rows in a JSON document: the analyser's ``sweep --json`` (``{"models": {name:
    {"rows": [...]}}}``) or ``converge --json`` (``{"rungs": [...]}``) output, ``{"rows": ...}``,
    or the rows themselves.

    Parameters
    ----------
    doc
        The parsed JSON document.

    Returns
    -------
    Any
        ``{model: rows}`` for a ``sweep`` document, else the list of rows (``doc`` itself if
        it has no known key).
    """
    if isinstance(doc, dict):
        if isinstance(doc.get("models"), dict):
            return {k: v["rows"] if isinstance(v, dict) else v for k, v in doc["models"].items()}
        for key in ("rows", "rungs"):
            if key in doc:
                return doc[key]
    return doc


def cmd_figure(args: argparse.Namespace) -> int:
    """Run ``figure NAME``: errors are one line on stderr and exit status 2.

    Parameters
    ----------
    args
        The parsed command line of ``figure``.

    Returns
    -------
    int
        The exit status: 0, or 2 after a bad or missing ``--rows`` file, a bad output path or
        a failed simulation (one line on stderr).
    """
    try:
        if args.name == "fig3":
            out = args.out or "fig3.png"
            data = fig3(out, args.cases, args.hops, args.reference, settle_hops=args.settle)
            for p in data.cases.values():
                n = len(p.liftoffs)
                print(f"case {p.case}: {p.start}; {n} hop{'s' * (n != 1)} in {p.t[-1]:.3f} s")
        elif args.name == "stability":
            rows = _need_rows(args)
            if not isinstance(rows, dict):
                raise FigureError("stability rows must be an object {model: [rows]}")
            stability_diagram(rows, args.out or "stability.png")
        else:
            rows = _need_rows(args)
            if isinstance(rows, dict):
                rows = [r for rs in rows.values() for r in rs]
            convergence_plot(rows, args.out or "convergence.png")
    except (FigureError, ValueError, OSError, SimulationError, KeyError, TypeError) as exc:
        print(f"mjhop-analyse figure: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out or args.name + '.png'}")
    return 0


def _need_rows(args: argparse.Namespace) -> Any:
    if not args.rows:
        raise FigureError(f"figure {args.name} needs --rows FILE.json (the analyser's rows)")
    return _read_rows(args.rows)


def add_figure(sub: Subparsers) -> None:
    """Register ``figure``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``figure``, whose ``func`` is its command.
    """
    p = sub.add_parser("figure", help="draw a figure: fig3 | stability | convergence")
    p.add_argument("name", choices=("fig3", "stability", "convergence"), help="which figure")
    p.add_argument("--out", help="output image (.png, .pdf, .svg); default NAME.png")
    p.add_argument("--cases", default="ABC", help="fig3: cases to draw (default ABC)")
    p.add_argument("--hops", type=int, default=5, help="fig3: hops per case (default 5)")
    p.add_argument("--reference", action="store_true", help="fig3: overlay the reference model")
    p.add_argument("--settle", type=int, default=None,
                   help="fig3: settle this many hops from the standing drop instead of "
                   "starting from assets/orbits.json")  # fmt: skip
    p.add_argument("--rows", help="stability/convergence: the analyser's sweep/converge --json")
    p.set_defaults(func=cmd_figure)
