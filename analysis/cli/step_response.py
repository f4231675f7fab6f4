"""``mjhop-analyse step-response``: v_d step responses in MuJoCo
(:mod:`mjhop.analysis.robustness.step_response`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from mjhop.analysis.cli._shared import (
    Subparsers,
    add_feedback_arg,
    add_quiet,
    feedback_of,
    gains_only,
    progress_bar,
)
from mjhop.analysis.figures.paper import check_figure_path
from mjhop.analysis.figures.robustness import step_response_figure
from mjhop.analysis.robustness import step_response
from mjhop.analysis.robustness.step_response import feedback_steps, step_responses
from mjhop.cli import add_set_arg, gains_file, positive_float
from mjhop.params import Gains, apply_gains


def compared_set(text: str) -> tuple[str, Gains]:
    """argparse type of ``--compare LABEL=FILE``: a label and the gains of a gains file.

    Parameters
    ----------
    text
        The option's value, ``LABEL=FILE``.

    Returns
    -------
    tuple of (str, Gains)
        The label and the file's gain set.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not ``LABEL=FILE``, the file is not a valid gains file, or it holds a
        gain schedule rather than one gain set.
    """
    label, sep, path = text.partition("=")
    if not sep or not label or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LABEL=FILE (a gains file)")
    gains = gains_file(path)
    if not isinstance(gains, Gains):
        raise argparse.ArgumentTypeError(f"{path}: a gain schedule; --compare takes one gain set")
    return label, gains


def cmd_step_response(args: argparse.Namespace) -> int:
    """Run ``step-response``: the default gains, and the ``--gains``/``--set`` ones beside them.

    Parameters
    ----------
    args
        The parsed command line of ``step-response``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If ``--set`` names a spring parameter (the runs use the MJCF's springs).
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.png:
        check_figure_path(args.png)
    gains_only(args, "step-response", "the runs use the MJCF's springs")
    sets = {"default": Gains()}
    if args.set:
        sets[args.label] = apply_gains(Gains(), args.set)
    sets = step_response.with_compared(sets, args.compare)
    fb = feedback_of(args)
    if fb is not None:  # both measured the same way: steps 0 -> +0.5 -> 0, 0 -> -0.5, the drop
        docs = {label: feedback_steps(gains, None, args.rate) for label, gains in sets.items()}
        docs["feedback"] = feedback_steps(Gains(), fb, args.rate)
        print(json.dumps(docs, indent=2) if args.json else feedback_table(docs))
        return 0
    docs = {}
    with progress_bar(args, len(sets), "step-response") as bar:
        for label, gains in sets.items():
            docs[label] = step_responses(gains, args.feedforward)
            bar.update()
    if args.png:
        step_response_figure(docs, args.png)
    print(json.dumps(docs, indent=2) if args.json else step_response.step_table(docs))
    return 0


def add_step_response(sub: Subparsers) -> None:
    """Register ``step-response``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``step-response``, whose ``func`` is its command.
    """
    st = sub.add_parser("step-response", help="v_d step responses in MuJoCo (defaults vs --gains)")
    st.add_argument("--label", default="designed", help="name of the --gains/--set set")
    st.add_argument("--png", help="image: speed per stride, one line per gain set")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    st.add_argument("--compare", type=compared_set, action="append", default=[],
                    metavar="LABEL=FILE", help="one more gains file (repeatable)")  # fmt: skip
    st.add_argument("--feedforward", action="store_true",
                    help="each set also with the K_v feed-forward at v_d changes")  # fmt: skip
    add_quiet(st)
    add_feedback_arg(st)
    st.add_argument("--rate", type=positive_float, default=None,
                    help="with --feedback: v_d ramped at this rate (m/s per stride)")  # fmt: skip
    add_set_arg(st)
    st.set_defaults(func=cmd_step_response)


def feedback_table(docs: dict[str, Any]) -> str:
    """Settling strides (None: never within 1 %), falls, saturation and friction per set.

    Parameters
    ----------
    docs
        The measured steps by set label (as
        :func:`~mjhop.analysis.robustness.step_response.feedback_steps` returns them).

    Returns
    -------
    str
        One line per segment (the gait's steps and the drop) of each set.
    """
    lines = []
    for label, doc in docs.items():
        for seg in [*doc["gait"]["segments"], doc["drop"]]:
            lines.append(
                f"{label:>10} {seg['v_from']:+.2f} -> {seg['v_to']:+.2f}: settles in "
                f"{seg['settling_strides']} strides, fell {seg['fell']}, saturated steps "
                f"{seg['saturated_steps']}, max |f_t|/f_n {seg['max_friction_ratio']:.3f}"
            )
    return "\n".join(lines)
