"""``mjhop-analyse converge``: the soft-to-rigid cross-check ladder
(:mod:`mjhop.analysis.floquet.ladder`)."""

from __future__ import annotations

import argparse
import json

from mjhop.analysis.cli._shared import (
    Subparsers,
    add_case_or_speed,
    gains_only,
    target_v_d,
)
from mjhop.analysis.continuation.branches import orbit_at
from mjhop.analysis.continuation.family import Setting
from mjhop.analysis.figures.paper import check_figure_path, convergence_plot
from mjhop.analysis.floquet.ladder import ladder
from mjhop.cli import add_set_arg, workers_count
from mjhop.params import Gains, apply_gains


def cmd_converge(args: argparse.Namespace) -> int:
    """Run ``converge``: the soft-to-rigid ladder at one speed.

    Parameters
    ----------
    args
        The parsed command line of ``converge``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If ``--set`` names a spring parameter (the ladder varies gains only).
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.png:
        check_figure_path(args.png)
    v_d = target_v_d(args)
    gains_only(args, "converge", "the ideal-contact rung does not patch springs")
    setting = Setting(v_d, args.set)
    x0 = orbit_at("reference", setting, args.workers)[0] if args.set else None
    rungs = ladder(v_d, apply_gains(Gains(), args.set), workers=args.workers, x0=x0)
    rows = [r.as_dict() for r in rungs]
    if args.png:
        convergence_plot(rows, args.png)
    if args.json:
        print(json.dumps({"v_d": v_d, "parameters": setting.as_dict(), "rungs": rows}, indent=2))
        return 0
    print(f"cross-check ladder at v_d = {v_d:+g} m/s (differences from the reference model)")
    head = ("k [1/s^2]", "b [1/s]", "dt [s]", "r [m]", "max|dmu|", "dT [s]", "dK_v [m]", "wall [s]")
    print(f"  {'rung':<14} " + " ".join(f"{h:>10}" for h in head))
    for r in rungs:
        cells = [_num(r.stiffness), _num(r.damping), _num(r.dt), _num(r.radius)]
        cells += [_num(r.max_nontrivial_diff), _num(r.orbit_diff["period"])]
        cells += [_num(r.orbit_diff["K_v"]), f"{r.wall:10.1f}"]
        print(f"  {r.rung:<14} " + " ".join(f"{c:>10}" for c in cells))
    return 0


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.2e}"


def add_converge(sub: Subparsers) -> None:
    """Register ``converge``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``converge``, whose ``func`` is its command.
    """
    cv = sub.add_parser("converge", help="cross-check ladder from soft to rigid contact")
    add_case_or_speed(cv, default="B")
    cv.add_argument("--png", help="convergence plot image")
    cv.add_argument("--json", action="store_true", help="print one JSON object")
    cv.add_argument("--workers", type=workers_count, help="processes for finite differences")
    add_set_arg(cv)
    cv.set_defaults(func=cmd_converge)
