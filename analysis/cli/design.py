"""``design``: gains minimising the worst nontrivial |mu| (eq. 28) or the gait sensitivity norm
over a speed range, verified on MuJoCo (:mod:`mjhop.analysis.design.gains`)."""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from mjhop.analysis.cli._shared import Subparsers, add_quiet, progress_bar, speeds_arg
from mjhop.analysis.design.gains import OBJECTIVES
from mjhop.cli import gains_file, int_in, positive_int, workers_count
from mjhop.files import check_output
from mjhop.params import Gains, SettingError


def cmd_design(args: argparse.Namespace) -> int:
    """Run ``design``: optimise, verify on MuJoCo, print the before/after table, write the
    gains file.

    Parameters
    ----------
    args
        The parsed command line of ``design``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If ``--gains`` names an unknown or repeated gain, or ``--out`` is not a writable
        ``.json`` file (both checked before the run).
    """
    from mjhop.analysis.design import gains as design

    names = design.parse_names(args.names)
    if args.out:  # before the run, not after it
        check_output(args.out, (".json",), SettingError, "gains file")
    speeds = [float(v) for v in args.speeds]
    if args.start is not None and not isinstance(args.start, Gains):
        raise SettingError(
            "--start takes a gains file of one gain set (version 1); this one holds a gain "
            "schedule (design searches one gain set; `mjhop-analyse schedule` builds schedules)"
        )
    start_gains = args.start or Gains()
    space = design.Space(names, start_gains)
    start = design.first_candidate("reference", speeds, start_gains)

    bar = progress_bar(args, args.max_evals, f"design {args.objective}")

    def log(n: int, cand: design.Candidate) -> None:
        bar.update(n - bar.n)
        bar.set_postfix_str(f"J {cand.objective:.4f}, best {designer.score(designer.best()):.4f}")

    designer = design.Designer(space, start, log=log, objective_name=args.objective)
    t0 = time.perf_counter()
    with bar:
        best = design.optimise(designer, args.max_evals, restarts=args.restarts)
    seconds = time.perf_counter() - t0
    with progress_bar(args, 2, "design: verify on MuJoCo") as check:
        rows = {}
        for when, cand in (("before", start), ("after", best)):
            rows[when] = [r.as_dict() for r in design.verify_candidate(cand, args.workers)]
            check.update()
    doc: dict[str, Any] = {
        "objective": args.objective,
        "speeds": speeds,
        "designed": list(names),
        "bounds": {n: [design.BOUNDS[n].lo, design.BOUNDS[n].hi] for n in names},
        "J_before": start.objective,
        "J_after": best.objective,
        "objective_before": designer.value(designer.start),
        "objective_after": designer.value(best),
        "gsn_before": list(designer.start.gsn),
        "gsn_after": list(best.gsn),
        "friction_excess_after": designer.excess_friction(best),
        "required_friction": {
            "before": [p.required_friction for p in start.points],
            "after": [p.required_friction for p in best.points],
            "cap": [designer.friction_cap(p) for p in start.points],
        },
        "evaluations": designer.evaluations,
        "seconds": seconds,
        "gains_before": start.gains.as_dict(),
        "gains": best.gains.as_dict(),
        "table": rows,
        "pin": design.pin("reference", best).as_dict(),
    }
    if args.out:
        best.gains.write(args.out, note={k: v for k, v in doc.items() if k != "gains"})
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        _print_design(doc)
    return 0


def _print_design(doc: dict[str, Any]) -> None:
    lo, hi, n = doc["speeds"][0], doc["speeds"][-1], len(doc["speeds"])
    print(f"design ({doc['objective']}): J = worst nontrivial |mu| over v_d = "
          f"{lo:+g} .. {hi:+g} m/s ({n} speeds)")  # fmt: skip
    print(f"  J {doc['J_before']:.4f} -> {doc['J_after']:.4f} on the reference model in "
          f"{doc['evaluations']} evaluations ({doc['seconds']:.0f} s)")  # fmt: skip
    print("  gain       before        after")
    for n, v in doc["gains"].items():
        print(f"  {n:<8} {doc['gains_before'][n]:10.6g} {v:12.6g}")
    head = ("v_d", "ref ctrl", "ref int", "ref worst", "MJ worst", "|diff|")
    for when in ("before", "after"):
        print(f"  {when}: " + " ".join(f"{h:>9}" for h in head))
        for r in doc["table"][when]:
            cells = [f"{r['v_d']:+9.3f}"] + [
                "        -" if r[k] is None else f"{r[k]:9.4f}"
                for k in ("reference_controlled", "reference_internal", "reference_worst",
                          "mujoco_worst", "worst_diff")
            ]  # fmt: skip
            print("         " + " ".join(cells) + (f"  {r['failure']}" if r["failure"] else ""))
    p = doc["pin"]
    mode = ", ".join(f"{k} {v:.2f}" for k, v in p["mode"].items() if v >= 0.2)
    sens = ", ".join(f"{k} {v:+.3f}" for k, v in p["sensitivities"].items())
    print(f"  J is set by the {p['label']} multiplier |mu| = {p['abs']:.4f} at v_d = "
          f"{p['v_d']:+g} m/s; its mode (|component| >= 0.2 of the largest): {mode}")  # fmt: skip
    print(f"  its d|mu|/d ln(gain): {sens}")


def add_design(sub: Subparsers) -> None:
    """Register ``design``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``design``, whose ``func`` is its command.
    """
    de = sub.add_parser("design", help="gains minimising the worst nontrivial |mu| over speeds")
    de.add_argument("--speeds", type=speeds_arg, required=True, help="LOW:HIGH:N in m/s")
    de.add_argument("--gains", dest="names", metavar="NAME,...",
                    help="the gains to design (default: all ten)")  # fmt: skip
    de.add_argument("--objective", choices=OBJECTIVES, default="spectral",
                    help="spectral: the worst nontrivial |mu| (eq. 28); gsn: the worst gait "
                    "sensitivity norm of the speed (ground step, push) relative to the "
                    "start's")  # fmt: skip
    de.add_argument("--start", type=gains_file, metavar="FILE",
                    help="a gains file to start from (default: the paper's gains)")  # fmt: skip
    de.add_argument("--max-evals", type=positive_int, default=400,
                    help="candidate evaluations at most (default 400)")  # fmt: skip
    de.add_argument("--restarts", type=int_in(0, 100), default=3,
                    help="Nelder-Mead restarts (default 3)")  # fmt: skip
    de.add_argument("--out", help="write the designed gains file (JSON) here")
    de.add_argument("--json", action="store_true", help="print one JSON object")
    de.add_argument("--workers", type=workers_count, help="processes for MuJoCo's FD monodromy")
    add_quiet(de)
    de.set_defaults(func=cmd_design)
