"""``mjhop-analyse robustness``: GSN, survivable steps and pushes, the basin estimate and MFPT
(:mod:`mjhop.analysis.robustness.report`)."""

from __future__ import annotations

import argparse
import json

from mjhop.analysis.cli._shared import (
    Subparsers,
    add_case_or_speed,
    add_feedback_arg,
    add_quiet,
    feedback_of,
    gains_only,
    progress_bar,
    target_v_d,
)
from mjhop.analysis.figures.paper import check_figure_path
from mjhop.analysis.figures.robustness import robustness_figure
from mjhop.analysis.robustness import disturbances, report
from mjhop.cli import add_set_arg, finite_float, int_in, workers_count
from mjhop.params import Gains, SettingError, apply_gains


def cmd_robustness(args: argparse.Namespace) -> int:
    """Run ``robustness``: GSN (reference, checked in MuJoCo), survivable steps and pushes,
    the basin estimate (:mod:`mjhop.analysis.robustness.disturbances`).

    Parameters
    ----------
    args
        The parsed command line of ``robustness``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If ``--set`` names a spring parameter, ``--only`` an unknown part, ``--samples`` is
        below 1, or ``--scale`` or ``--spread`` is not positive; a bad ``--feedback`` file
        or a v_d outside its nodes (a FeedbackError).
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.png:
        check_figure_path(args.png)
    gains_only(args, "robustness", "the robustness trials use the MJCF's springs")
    if args.only is not None and not [p for p in args.only.split(",") if p]:
        raise SettingError(
            f"--only {args.only!r} names no part; choose from {','.join(report.PARTS)}"
        )
    parts = [p for p in args.only.split(",") if p] if args.only else list(report.DEFAULT_PARTS)
    bad = [p for p in parts if p not in report.PARTS]
    if bad:
        raise SettingError(f"--only {args.only}: unknown part(s) {bad}; "
                           f"choose from {','.join(report.PARTS)}")  # fmt: skip
    if args.samples < 1 or not args.scale > 0:
        raise SettingError(f"--samples {args.samples} --scale {args.scale}: need >= 1 and > 0")
    if args.spread is not None and not args.spread > 0:
        raise SettingError(f"--spread {args.spread}: the terrain spread must be > 0 m")
    v_d = target_v_d(args, "A")
    gains = apply_gains(Gains(), args.set)
    fb = feedback_of(args)
    if fb is not None:
        fb.check(v_d)
    with progress_bar(args, len(parts), "robustness") as bar:
        doc = report.report(gains, v_d, parts, args.samples, args.scale, args.seed,
                            args.workers, args.spread, lambda part: bar.update(), fb)  # fmt: skip
    if fb is not None:
        doc["feedback"] = args.feedback
    if args.png and "gsn" in doc:
        robustness_figure(doc, args.png)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(report.report_text(doc))
    return 0


def add_robustness(sub: Subparsers) -> None:
    """Register ``robustness``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``robustness``, whose ``func`` is its command.
    """
    rb = sub.add_parser("robustness", help="GSN, survivable steps and pushes, basin (MuJoCo)")
    add_case_or_speed(rb, case_help="the paper's case (default A)")
    rb.add_argument("--only", help=f"comma-separated parts of {','.join(report.PARTS)}")
    rb.add_argument("--samples", type=int, default=disturbances.BASIN_SAMPLES,
                    help="basin samples (default %(default)s)")  # fmt: skip
    rb.add_argument("--scale", type=finite_float, default=disturbances.BASIN_SCALE,
                    help="basin perturbation, in gait envelopes (default %(default)s)")  # fmt: skip
    rb.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0,
                    help="basin (and terrain) seed (default 0)")  # fmt: skip
    rb.add_argument("--spread", type=finite_float, help="mfpt: terrain height spread in m")
    rb.add_argument("--workers", type=workers_count, help="processes for the basin samples")
    rb.add_argument("--png", help="image of the GSN check: MuJoCo against the linear response")
    rb.add_argument("--json", action="store_true", help="print one JSON object")
    add_feedback_arg(rb)
    add_quiet(rb)
    add_set_arg(rb)
    rb.set_defaults(func=cmd_robustness)
