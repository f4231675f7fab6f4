"""``mjhop-analyse feedback``: design the stride feedback K(v_d), by LQR on MuJoCo's own
linearisation or by the minimax of both models' closed loops (``--method minimax``,
:mod:`mjhop.analysis.design.minimax`), measure it on MuJoCo and the reference model, write the
feedback file, a JSON report and a figure (:mod:`mjhop.analysis.design.feedback`)."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from mjhop.analysis.cli._shared import Subparsers, add_quiet, progress_bar, speeds_arg
from mjhop.analysis.design import feedback as design
from mjhop.analysis.figures.feedback import feedback_figure
from mjhop.analysis.figures.paper import check_figure_path
from mjhop.cli import finite_float, positive_int, workers_count
from mjhop.files import check_output, write_text
from mjhop.gait import GaitTable
from mjhop.params import Gains, SettingError

#: What each method's design uses (the report's "design").
DESCRIPTIONS = {
    "lqr": "LQR on MuJoCo's finite-difference A, B (dP/dx_hat, dP/du)",
    "minimax": "min over K on the shared coordinates of max(rho(A_mj - B_mj K), "
    "rho(A_ref - B_ref K)), |rho_mj - rho_ref| <= delta, the bound k_max: MuJoCo's "
    "finite-difference A, B and the reference's saltation A, FD B",
}


def cmd_feedback(args: argparse.Namespace) -> int:
    """Run ``feedback``: design and measure at each node, then write the outputs.

    Parameters
    ----------
    args
        The parsed command line of ``feedback``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If fewer than two nodes could be designed (no MuJoCo orbit at the others).
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.png:
        check_figure_path(args.png)
    for path in (args.out, args.report):  # before the work: a bad path fails now, not after it
        if path is not None:
            check_output(path, (".json",), SettingError)
    gains = Gains()
    inputs = tuple(args.inputs.split(","))
    w = design.Weights(
        slow=args.slow, q=args.q, q_floor=args.q_floor, r=args.r, k_max=args.k_max,
        iterations=args.iterations, target=args.target, k_max_limit=args.k_max_limit,
    )  # fmt: skip
    table = GaitTable.load(gains)
    cache = None if args.cache is None else Path(args.cache)
    nodes: list[design.NodeResult] = []
    start = time.perf_counter()
    with progress_bar(args, len(args.speeds), "feedback") as bar:
        for v in args.speeds:
            previous = next((n.K for n in reversed(nodes) if n.K is not None), None)
            res = design.design_node(v, gains, inputs, w, table, args.workers,
                                     not args.no_reference, args.method, args.delta,
                                     previous, cache)  # fmt: skip
            nodes.append(res)
            bar.set_postfix_str(f"v_d {v:+.2f}: paper {res.open_mujoco:.3f}, "
                                f"feedback {res.measured_mujoco:.3f}")  # fmt: skip
            bar.update()
    try:
        fb = design.feedback_file(nodes, inputs, gains)
    except ValueError as exc:
        raise SettingError(str(exc)) from None
    report = {
        "inputs": list(inputs),
        "weights": w.__dict__,
        "method": args.method,
        "design": DESCRIPTIONS[args.method],
        "check": "MuJoCo closed loop by FD; reference: saltation A, FD in the gains",
        "nodes": [n.as_dict() for n in nodes],
        "worst_max_nontrivial_abs": max(n.measured_mujoco for n in nodes),
        "worst_reference_gap": max(
            (abs(n.reference - n.measured_mujoco) for n in nodes if math.isfinite(n.reference)),
            default=None,
        ),
        "seconds": time.perf_counter() - start,
    }
    if args.method == "minimax":
        report["delta"] = args.delta
    note = {k: report[k] for k in ("inputs", "weights", "design")}
    fb.write(args.out, note)
    if args.report:
        write_text(args.report, json.dumps(report, indent=2) + "\n")
    if args.png:
        feedback_figure(report, args.png)
    if args.json:
        print(json.dumps(report, indent=2))
    return 0


def add_feedback(sub: Subparsers) -> None:
    """Register ``feedback``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``feedback``, whose ``func`` is its command.
    """
    fb = sub.add_parser("feedback", help="design the stride feedback K(v_d) (LQR or minimax)")
    fb.add_argument("--method", choices=design.METHODS, default="lqr",
                    help="lqr: MuJoCo's linearisation; minimax: robust to both models")  # fmt: skip
    fb.add_argument("--delta", type=finite_float, default=0.02,
                    help="minimax: the largest |rho_mj - rho_ref| (default 0.02)")  # fmt: skip
    fb.add_argument("--cache", help="directory caching the linearisations per node")
    fb.add_argument("--speeds", type=speeds_arg, default=speeds_arg("-0.65:0.65:27"),
                    help="the nodes v_d (default -0.65:0.65:27, step 0.05)")  # fmt: skip
    fb.add_argument("--inputs", default=",".join(design.INPUTS),
                    help="u: K_v and gain names, comma-separated")  # fmt: skip
    fb.add_argument("--r", type=finite_float, default=design.Weights.r, help="input weight")
    fb.add_argument("--q", type=finite_float, default=design.Weights.q, help="slow-mode weight")
    fb.add_argument("--q-floor", type=finite_float, default=design.Weights.q_floor,
                    help="weight on every coordinate")  # fmt: skip
    fb.add_argument("--slow", type=finite_float, default=design.Weights.slow,
                    help="|mu| above which a mode is weighed")  # fmt: skip
    fb.add_argument("--k-max", type=finite_float, default=design.Weights.k_max,
                    help="bound on the relative input change for typical deviations")  # fmt: skip
    fb.add_argument("--iterations", type=positive_int, default=design.Weights.iterations,
                    help="passes re-aiming Q at the closed loop's slow modes")  # fmt: skip
    fb.add_argument("--target", type=finite_float, default=design.Weights.target,
                    help="predicted worst |mu| a node aims at (relaxing --k-max)")  # fmt: skip
    fb.add_argument("--k-max-limit", type=finite_float, default=design.Weights.k_max_limit,
                    help="the largest bound --target may relax --k-max to")  # fmt: skip
    fb.add_argument("--workers", type=workers_count, default=2)
    fb.add_argument("--no-reference", action="store_true", help="skip the reference check")
    fb.add_argument("--out", default="feedback.json", help="the feedback file to write")
    fb.add_argument("--report", help="the JSON report to write")
    fb.add_argument("--png", help="figure: worst nontrivial |mu| against v_d")
    fb.add_argument("--json", action="store_true", help="print the report")
    add_quiet(fb)
    fb.set_defaults(func=cmd_feedback)
