"""``robustness`` (GSN, survivable steps and pushes, the basin estimate,
:mod:`analysis.robustness`) and ``step-response`` (v_d step responses in MuJoCo,
:mod:`analysis.step_response`)."""

from __future__ import annotations

import argparse
import json

from analysis import robustness, robustness_figures, step_response
from analysis.cli._shared import Subparsers, add_case_or_speed, gains_only, target_v_d
from analysis.figures import check_figure_path
from analysis.robustness_figures import robustness_figure, step_response_figure
from analysis.step_response import step_responses
from mjhop.cli import add_set_arg, finite_float, positive_int
from mjhop.params import Gains, SettingError, apply_gains


def cmd_robustness(args: argparse.Namespace) -> int:
    """Run ``robustness``: GSN (reference, checked in MuJoCo), survivable steps and pushes,
    the basin estimate (:mod:`analysis.robustness`)."""
    if args.png:
        check_figure_path(args.png)
    gains_only(args, "robustness", "the robustness trials use the MJCF's springs")
    parts = [p for p in args.only.split(",") if p] if args.only else list(robustness.DEFAULT_PARTS)
    bad = [p for p in parts if p not in robustness.PARTS]
    if bad:
        raise SettingError(f"--only {args.only}: unknown part(s) {bad}; "
                           f"choose from {','.join(robustness.PARTS)}")  # fmt: skip
    if args.samples < 1 or not args.scale > 0:
        raise SettingError(f"--samples {args.samples} --scale {args.scale}: need >= 1 and > 0")
    if args.spread is not None and not args.spread > 0:
        raise SettingError(f"--spread {args.spread}: the terrain spread must be > 0 m")
    v_d = target_v_d(args, "A")
    gains = apply_gains(Gains(), args.set)
    doc = robustness.report(gains, v_d, parts, args.samples, args.scale, args.seed, args.workers,
                            args.spread)  # fmt: skip
    if args.png and "gsn" in doc:
        robustness_figure(doc, args.png)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(robustness_figures.summary(doc))
    return 0


def cmd_step_response(args: argparse.Namespace) -> int:
    """Run ``step-response``: the default gains, and the ``--gains``/``--set`` ones beside them."""
    if args.png:
        check_figure_path(args.png)
    gains_only(args, "step-response", "the runs use the MJCF's springs")
    sets = {"default": Gains()}
    if args.set:
        sets[args.label] = apply_gains(Gains(), args.set)
    sets = step_response.with_compared(sets, args.compare)
    docs = {label: step_responses(gains, args.feedforward) for label, gains in sets.items()}
    if args.png:
        step_response_figure(docs, args.png)
    print(json.dumps(docs, indent=2) if args.json else step_response.summary(docs))
    return 0


def add_robustness(sub: Subparsers) -> None:
    """Register ``robustness``."""
    rb = sub.add_parser("robustness", help="GSN, survivable steps and pushes, basin (MuJoCo)")
    add_case_or_speed(rb, case_help="the paper's case (default A)")
    rb.add_argument("--only", help=f"comma-separated parts of {','.join(robustness.PARTS)}")
    rb.add_argument("--samples", type=int, default=robustness.BASIN_SAMPLES,
                    help="basin samples (default %(default)s)")  # fmt: skip
    rb.add_argument("--scale", type=finite_float, default=robustness.BASIN_SCALE,
                    help="basin perturbation, in gait envelopes (default %(default)s)")  # fmt: skip
    rb.add_argument("--seed", type=int, default=0, help="basin (and terrain) seed (default 0)")
    rb.add_argument("--spread", type=finite_float, help="mfpt: terrain height spread in m")
    rb.add_argument("--workers", type=positive_int, help="processes for the basin samples")
    rb.add_argument("--png", help="image of the GSN check: MuJoCo against the linear response")
    rb.add_argument("--json", action="store_true", help="print one JSON object")
    add_set_arg(rb)
    rb.set_defaults(func=cmd_robustness)


def add_step_response(sub: Subparsers) -> None:
    """Register ``step-response``."""
    st = sub.add_parser("step-response", help="v_d step responses in MuJoCo (defaults vs --gains)")
    st.add_argument("--label", default="designed", help="name of the --gains/--set set")
    st.add_argument("--png", help="image: speed per stride, one line per gain set")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    st.add_argument("--compare", type=step_response.compared_set, action="append", default=[],
                    metavar="LABEL=FILE", help="one more gains file (repeatable)")  # fmt: skip
    st.add_argument("--feedforward", action="store_true",
                    help="each set also with the K_v feed-forward at v_d changes")  # fmt: skip
    add_set_arg(st)
    st.set_defaults(func=cmd_step_response)
