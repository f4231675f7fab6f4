"""``mjhop-analyse transition``: plan the stride feedback's speed transitions by shooting on
MuJoCo (:mod:`mjhop.analysis.design.transition`), write them into the feedback file (version
2), and measure the speed steps with and without them beside the paper's gains
(:func:`mjhop.analysis.robustness.step_response.feedback_steps`)."""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from typing import Any

from mjhop.analysis.cli._shared import Subparsers, add_quiet
from mjhop.analysis.design.transition import Plan, plan_transition
from mjhop.analysis.robustness.step_response import feedback_steps
from mjhop.cli import finite_float, gains_file, positive_int, workers_count
from mjhop.feedback import StrideFeedback, load_feedback
from mjhop.files import check_output, write_text
from mjhop.params import Gains, SettingError
from mjhop.pool import map_ordered
from mjhop.transition import DROP


def planned_step(text: str) -> tuple[float | str, float, int]:
    """argparse type of ``--plan SOURCE:V_TO:N``: a step (SOURCE a speed in m/s, or
    ``drop``), its target and the lift-offs the plan covers.

    Parameters
    ----------
    text
        The option's value.

    Returns
    -------
    tuple
        (source, v_to, N).

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not SOURCE:V_TO:N with finite speeds and N >= 1.
    """
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        v_from = 0.0 if parts[0] == DROP else float(parts[0])
        v_to, n = float(parts[1]), int(parts[2])
        if n < 1 or not (math.isfinite(v_from) and math.isfinite(v_to)):
            raise ValueError
        source: float | str = DROP if parts[0] == DROP else v_from
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--plan {text!r}: expected SOURCE:V_TO:N (SOURCE a speed in m/s or 'drop', "
            f"N >= 1 lift-offs)"
        ) from None
    return source, v_to, n


def compared_gains(text: str) -> tuple[str, Gains]:
    """argparse type of ``--compare LABEL=FILE`` (one gain set).

    Parameters
    ----------
    text
        The option's value.

    Returns
    -------
    tuple
        The label and the gains.

    Raises
    ------
    argparse.ArgumentTypeError
        If it is not LABEL=FILE of a gains file holding one gain set.
    """
    label, sep, path = text.partition("=")
    if not sep or not label or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LABEL=FILE (a gains file)")
    gains = gains_file(path)
    if not isinstance(gains, Gains):
        raise argparse.ArgumentTypeError(f"{path}: a gain schedule; --compare takes one gain set")
    return label, gains


def _plan(job: tuple[StrideFeedback, Gains, float | str, float, int]) -> Plan:
    """One plan (:func:`plan_transition`), for :func:`mjhop.pool.map_ordered`."""
    return plan_transition(*job)


def _steps(job: tuple[Gains, StrideFeedback | None, int, float]) -> dict[str, Any]:
    """One set's measured steps (:func:`feedback_steps`), for :func:`mjhop.pool.map_ordered`."""
    gains, fb, hold, kick = job
    return feedback_steps(gains, fb, hold=hold, kick=kick)


def cmd_transition(args: argparse.Namespace) -> int:
    """Run ``transition``: plan, write the file, measure the steps.

    Parameters
    ----------
    args
        The parsed command line of ``transition``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        A bad output path, a feedback file that is not valid, or a plan that does not
        converge (:class:`~mjhop.analysis.design.transition.PlanError`, one line).
    """
    for path in (args.out, args.report, args.steps):
        if path is not None:
            check_output(path, (".json",), SettingError)
    law = replace(load_feedback(args.feedback), transitions=())
    gains = Gains()
    start = time.perf_counter()
    jobs = [(law, gains, source, v_to, n) for source, v_to, n in args.plan]
    try:
        done = map_ordered(_plan, jobs, args.workers)
    except RuntimeError as exc:
        raise SettingError(str(exc)) from None
    plans = [plan.transition for plan in done]
    rows = [
        {"source": source, "v_to": v_to, "strides": n, "residual": plan.residual,
         "iterations": plan.iterations, "history": list(plan.history), "rows": plan.rows}
        for (source, v_to, n), plan in zip(args.plan, done)
    ]  # fmt: skip
    fb = replace(law, transitions=tuple(plans))
    old = json.loads(open(args.feedback).read()).get("note", {})
    note = {**old, "transitions": "planned by shooting on MuJoCo (mjhop-analyse transition)"}
    fb.write(args.out, note)
    report: dict[str, Any] = {"plans": rows, "seconds": time.perf_counter() - start}
    if args.report:
        write_text(args.report, json.dumps(report, indent=2) + "\n")
    if args.steps:
        write_text(args.steps, json.dumps(step_sets(fb, args), indent=2) + "\n")
    if args.json:
        print(json.dumps(report, indent=2))
    return 0


def step_sets(fb: Any, args: argparse.Namespace) -> dict[str, Any]:
    """The measured steps (:func:`feedback_steps`) of the paper's gains, each ``--compare``
    set, the law without its transitions and with them.

    Parameters
    ----------
    fb
        The feedback with its transitions.
    args
        The command line (``--compare``, ``--hold``, ``--kick``).

    Returns
    -------
    dict
        ``sets``: label -> measured steps; and a ``note``.
    """
    runs: list[tuple[str, Gains, StrideFeedback | None]] = [("paper", Gains(), None)]
    runs += [(label, gains, None) for label, gains in args.compare]
    runs += [("feedback_law", Gains(), replace(fb, transitions=())), ("feedback", Gains(), fb)]
    jobs = [(gains, law, args.hold, 0.0) for _, gains, law in runs]
    labels = [r[0] for r in runs]
    if args.kick:  # the transitions off their plan's start
        jobs.append((Gains(), fb, args.hold, args.kick))
        labels.append("feedback_kicked")
    sets = dict(zip(labels, map_ordered(_steps, jobs, args.workers)))
    return {
        "note": "MuJoCo, measured_segment per step; settling = strides from the step to stay "
        f"within 1 % of it; {args.hold} strides per segment (the drop: 3 times that); "
        "feedback_law: the feedback without its planned transitions; feedback_kicked: the "
        f"feedback with the wheel's rate kicked by {args.kick:g} rad/s at each step from the gait",
        "sets": sets,
    }


def add_transition(sub: Subparsers) -> None:
    """Register ``transition``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``transition``, whose ``func`` is its command.
    """
    tr = sub.add_parser("transition", help="plan the stride feedback's speed transitions")
    tr.add_argument("--feedback", default="assets/feedback.json",
                    help="the feedback file whose law the transitions are for")  # fmt: skip
    tr.add_argument("--plan", type=planned_step, action="append", required=True,
                    metavar="SOURCE:V_TO:N", help="a step to plan (repeatable), e.g. 0:0.5:5 "
                    "or drop:0.5:9")  # fmt: skip
    tr.add_argument("--out", default="feedback.json", help="the feedback file to write")
    tr.add_argument("--report", help="the JSON report of the plans")
    tr.add_argument("--steps", help="also measure the speed steps into this JSON file")
    tr.add_argument("--hold", type=positive_int, default=60, help="strides per step segment")
    tr.add_argument("--compare", type=compared_gains, action="append", default=[],
                    metavar="LABEL=FILE", help="a gains file to measure beside")  # fmt: skip
    tr.add_argument("--kick", type=finite_float, default=0.1,
                    help="also measure the steps with the wheel's rate kicked by this (rad/s; "
                    "0: not)")  # fmt: skip
    tr.add_argument("--workers", type=workers_count, default=1, help="plans run side by side")
    tr.add_argument("--json", action="store_true", help="print the report")
    add_quiet(tr)
    tr.set_defaults(func=cmd_transition)
