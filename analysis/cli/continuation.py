"""``mjhop-analyse continue``: the gait followed in one parameter, its bifurcations and branch
ends (:mod:`mjhop.analysis.continuation.branches`)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from mjhop.analysis.cli._shared import (
    MODELS,
    Subparsers,
    add_case_or_speed,
    add_feedback_arg,
    add_quiet,
    add_scale_out,
    feedback_of,
    model_names,
    progress_bar,
    target_v_d,
)
from mjhop.analysis.continuation.branches import Request, default_settings, run_requests
from mjhop.analysis.continuation.family import PARAMETERS, Setting, check_covered
from mjhop.analysis.figures.branches import branch_diagram
from mjhop.analysis.figures.paper import check_figure_path
from mjhop.cli import add_set_arg, finite_float, float_in
from mjhop.params import SettingError


def cmd_continue(args: argparse.Namespace) -> int:
    """Run ``continue``: a branch per model and target, bifurcations, ends; JSON/PNG.

    Parameters
    ----------
    args
        The parsed command line of ``continue``.

    Returns
    -------
    int
        The exit status: 0, or 1 if a model's continuation reported an error (printed on
        stderr).

    Raises
    ------
    SettingError
        If ``--param`` is also given in ``--set``; a bad ``--feedback`` file, or a parameter
        range or v_d its nodes do not cover (a FeedbackError).
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.png:
        check_figure_path(args.png)
    v_d = target_v_d(args)
    if args.param in args.set:
        raise SettingError(f"--param {args.param} is also given in --set; give it once")
    same = [p_to for p_to in args.p_to if p_to == args.p_from]
    if same:
        raise SettingError(f"--to {same[0]:g} equals --from: a branch needs two distinct ends")
    fb = feedback_of(args)
    if fb is not None:
        check_covered(fb, args.param, [args.p_from, *args.p_to])
        if args.param != "v_d":
            check_covered(fb, "v_d", [v_d])
    reqs = [
        Request(
            model,
            args.param,
            args.p_from,
            p_to,
            Setting(v_d, args.set),
            default_settings(args.p_from, p_to, args.p_tol),
            switch=not args.no_switch,
            stop_at_friction=args.stop_at_friction,
            schedule=getattr(args, "schedule", None) if args.param == "v_d" else None,
            feedback=fb,
        )
        for model in model_names(args.model)
        for p_to in args.p_to
    ]
    with progress_bar(args, len(reqs), f"continue {args.param}") as bar:
        reports = run_requests(reqs, args.workers, args.scheduler, bar.update)
    for rep in reports:
        if rep["error"]:
            print(f"mjhop-analyse continue: error: {rep['model']} model: {rep['error']}",
                  file=sys.stderr)  # fmt: skip
            return 1
    if args.png:
        branch_diagram(reports, args.png)
    doc: dict[str, Any] = {"param": args.param, "from": args.p_from, "to": args.p_to}
    if fb is not None:
        doc["feedback"] = args.feedback
    doc["runs"] = reports
    if args.model == "both":
        doc["model_differences"] = _first_bifurcations(reports)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        for rep in reports:
            _print_continuation(rep)
        for row in doc.get("model_differences", []):
            print(f"to {row['to']:+g}: first bifurcation {row['reference']} (reference) vs "
                  f"{row['mujoco']} (MuJoCo): difference {row['difference']}")  # fmt: skip
    return 0


def _first_bifurcations(reports: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per target, the first bifurcation of each model's period-1 branch and their distance
    in the parameter (None where a model has none)."""
    rows = []
    for p_to in sorted({r["to"] for r in reports}):
        first: dict[str, Any] = {}
        for rep in reports:
            if rep["to"] == p_to:
                bifs = [b for b in rep["branches"][0]["bifurcations"] if b["multiplier"]]
                first[rep["model"]] = (bifs[0]["name"], bifs[0]["p"]) if bifs else None
        ref, mj = first.get("reference"), first.get("mujoco")
        diff = abs(ref[1] - mj[1]) if ref and mj and ref[0] == mj[0] else None
        rows.append({"to": p_to, "reference": ref, "mujoco": mj, "difference": diff})
    return rows


def _print_continuation(rep: dict[str, Any]) -> None:
    yes = {True: "yes", False: "no"}
    print(f"model {rep['model']}: {rep['param']} from {rep['from']:g} to {rep['to']:g} "
          f"({rep['seconds']:.1f} s)")  # fmt: skip
    for br in rep["branches"]:
        print(f"  period-{br['period_strides']} branch ({len(br['points'])} points)")
        head = ("p", "T [s]", "apex [mm]", "th1", "K_v [m]", "max|mu|", "max|mu| int", "stable")
        print("    " + " ".join(f"{h:>11}" for h in head))
        for pt in br["points"]:
            x = pt["x_hat"]
            cells = (
                f"{pt['p']:+11.6g}",
                f"{pt['period']:11.5f}",
                f"{1e3 * pt['toe_apex']:11.3f}",
                f"{x[2]:11.5f}",
                f"{x[12]:+11.5f}",
                f"{pt['max_abs']:11.5f}",
                f"{pt['max_internal_abs']:11.5f}",
                f"{yes[pt['orbit_stable']]:>11}",
            )
            print("    " + " ".join(cells))
        for bif in br["bifurcations"]:
            lo, hi = sorted(bif["bracket"])
            where = f"p = {bif['p']:.7g} (bracket {lo:.9g} .. {hi:.9g})"
            mu = bif["multiplier"]
            if mu is None:
                print(f"    event: {bif['name']} reaches 0 at {where}")
            else:
                print(f"    {bif['name']} at {where}: mu = {mu['re']:+.6f} {mu['im']:+.6f}i, "
                      f"|mu| = {mu['abs']:.6f}")  # fmt: skip
        print(f"    branch ends: {br['end']}")


def add_continue(sub: Subparsers) -> None:
    """Register ``continue``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``continue``, whose ``func`` is its command.
    """
    co = sub.add_parser("continue", help="pseudo-arclength continuation of the gait")
    co.add_argument("--param", required=True, choices=PARAMETERS, help="parameter to vary")
    co.add_argument("--from", dest="p_from", type=finite_float, required=True, help="start")
    co.add_argument("--to", dest="p_to", type=finite_float, action="append", required=True,
                    help="end (repeatable: each continued from --from)")  # fmt: skip
    add_case_or_speed(co, default="B")
    co.add_argument("--model", choices=[*MODELS, "both"], default="reference")
    co.add_argument("--p-tol", type=float_in(1e-12, 1.0), default=1e-6,
                    help="location accuracy of bifurcations, ends (parameter units)")  # fmt: skip
    co.add_argument("--no-switch", action="store_true", help="no period-2 branches at flips")
    co.add_argument("--stop-at-friction", action="store_true",
                    help="end a reference branch where the required friction reaches the "
                         "MJCF's (default: report it and go on)")  # fmt: skip
    co.add_argument("--png", help="branch diagram image")
    co.add_argument("--json", action="store_true", help="print one JSON object")
    add_feedback_arg(co)
    add_scale_out(co)
    add_quiet(co)
    add_set_arg(co)
    co.set_defaults(func=cmd_continue)
