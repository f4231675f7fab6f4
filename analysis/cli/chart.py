"""``mjhop-analyse chart``: the two-parameter stability chart
(:mod:`mjhop.analysis.continuation.chart`)."""

from __future__ import annotations

import argparse
import json

from mjhop.analysis.cli._shared import (
    MODELS,
    Subparsers,
    add_case_or_speed,
    add_feedback_arg,
    add_quiet,
    add_scale_out,
    axis_arg,
    feedback_of,
    progress_bar,
    target_v_d,
)
from mjhop.analysis.continuation.chart import chart
from mjhop.analysis.continuation.family import Setting
from mjhop.analysis.figures.branches import stability_chart
from mjhop.analysis.figures.paper import check_figure_path
from mjhop.cli import add_set_arg, float_in
from mjhop.params import SettingError


def cmd_chart(args: argparse.Namespace) -> int:
    """Run ``chart``: boundary curves by continuation in y at each x, the max |mu| map.

    Parameters
    ----------
    args
        The parsed command line of ``chart``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If ``--x`` and ``--y`` name the same parameter, or an axis is also in ``--set``; a bad
        ``--feedback`` file, or an axis or v_d its nodes do not cover (a FeedbackError).
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.png:
        check_figure_path(args.png)
    if args.x.name == args.y.name:
        raise SettingError(f"--x and --y must be different parameters, got {args.x.name} twice")
    both = {args.x.name, args.y.name} & set(args.set)
    if both:
        raise SettingError(f"{', '.join(sorted(both))} is a chart axis and also in --set")
    v_d = target_v_d(args)
    base = Setting(v_d, args.set)
    fb = feedback_of(args)
    with progress_bar(args, None, f"chart {args.model}") as bar:

        def tick(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        doc = chart(args.model, args.x, args.y, base, args.workers, args.scheduler, args.p_tol,
                    tick, fb)  # fmt: skip
    if fb is not None:
        doc["feedback"] = args.feedback
    if args.png:
        stability_chart(doc, args.png)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(f"stability chart, model {doc['model']}: {args.x.name} x {args.y.name} "
          f"({args.x.n} x {args.y.n}, {doc['seconds']:.1f} s of continuation)")  # fmt: skip
    for name, lines in doc["boundaries"].items():
        for k, pts in enumerate(lines):
            cells = ", ".join(f"({p[0]:.4g}, {p[1]:.6g})" for p in pts)
            print(f"  {name} curve {k + 1}: {cells}")
    return 0


def add_chart(sub: Subparsers) -> None:
    """Register ``chart``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``chart``, whose ``func`` is its command.
    """
    ch = sub.add_parser("chart", help="two-parameter stability chart")
    ch.add_argument("--x", type=axis_arg, required=True, help="NAME:LO:HI:N (the columns)")
    ch.add_argument("--y", type=axis_arg, required=True, help="NAME:LO:HI:N (continued in)")
    add_case_or_speed(ch, default="B")
    ch.add_argument("--model", choices=MODELS, default="reference")
    ch.add_argument(
        "--p-tol", type=float_in(1e-12, 1.0), default=1e-6, help="boundary accuracy in y"
    )
    ch.add_argument("--png", help="chart image")
    ch.add_argument("--json", action="store_true", help="print one JSON object")
    add_feedback_arg(ch)
    add_scale_out(ch)
    add_quiet(ch)
    add_set_arg(ch)
    ch.set_defaults(func=cmd_chart)
