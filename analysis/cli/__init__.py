"""``mjhop-analyse``: the stability analyser's command line.

``mjhop-analyse floquet --case A|B|C | --speed V [--model mujoco|reference|both] [--json]``
finds the relative periodic orbit (Newton shooting), DP by the model's best method (the
reference model: variational equations and saltation matrices, eqs. 26-27, with the
finite-difference DP beside it; MuJoCo: finite differences of the event-located simulator) and
the labelled Floquet multipliers with the two verdicts (eq. 28). With ``both`` (the default) the
two models are matched multiplier by multiplier (``max_nontrivial_diff``, orbit differences).

``sweep --speeds LOW:HIGH:N`` scans v_d (orbits continued from speed to speed) and locates the
stable range's edges by bisection; ``converge`` is the soft-to-rigid cross-check ladder;
``orbits --write`` writes the gait table ``assets/orbits.json``; ``figure ...`` draws
:mod:`mjhop.analysis.figures.paper`.

``continue --param NAME --from A --to B`` follows the gait in one parameter by pseudo-arclength
continuation (:mod:`mjhop.analysis.continuation.branches`), locating and naming its bifurcations and
branch ends; ``chart --x NAME:LO:HI:N --y NAME:LO:HI:N`` is the two-parameter stability chart
(:mod:`mjhop.analysis.continuation.chart`). Every command takes ``--set NAME=VALUE`` (a gain or a
spring
parameter, :data:`mjhop.params.SETTABLE`; repeatable); its ``--json`` echoes every parameter
in effect, and with ``--set`` the orbit is found by continuation from the nearest known one.

An error prints one line on stderr. Exit status 2: a bad argument (argparse) or a bad
``--set`` name or value; 1: no periodic orbit at a speed, a missing or malformed MJCF, an
output file of an unsupported type or that cannot be written; 130: Ctrl-C, which stops the
worker processes and writes no output file (every file is written as ``FILE.part`` and renamed
when complete, :mod:`mjhop.files`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from mjhop.analysis.cli import (
    chart,
    continuation,
    converge,
    design,
    feedback,
    figure,
    floquet,
    orbits,
    robustness,
    schedule,
    step_response,
    sweep,
    transition,
)
from mjhop.analysis.figures.paper import FigureError
from mjhop.analysis.floquet.orbit import NoOrbitError
from mjhop.cli import Parser, merge_gains_file
from mjhop.params import ModelError, SettingError

#: Each registers one subcommand; in the order of ``mjhop-analyse --help``.
COMMANDS = (
    floquet.add_floquet,
    sweep.add_sweep,
    converge.add_converge,
    orbits.add_orbits,
    continuation.add_continue,
    chart.add_chart,
    robustness.add_robustness,
    step_response.add_step_response,
    design.add_design,
    feedback.add_feedback,
    transition.add_transition,
    figure.add_figure,
    schedule.add_schedule,
)


def build_parser() -> Parser:
    """The ``mjhop-analyse`` parser: every subcommand sets ``func`` (returns the exit status).

    Returns
    -------
    Parser
        The parser with one subparser per entry of :data:`COMMANDS`.
    """
    parser = Parser(prog="mjhop-analyse", description="Stability analysis of the hopper.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in COMMANDS:
        add(sub)
    return parser


def _axes(args: argparse.Namespace) -> tuple[str, ...]:
    """The parameters a command varies itself (``continue --param``, ``chart --x/--y``)."""
    axes = [getattr(args, "param", None), *(getattr(args, a, None) for a in ("x", "y"))]
    return tuple(a if isinstance(a, str) else a.name for a in axes if a is not None)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``mjhop-analyse``.

    Parameters
    ----------
    argv
        The arguments after the program name; None: ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status: the subcommand's; else (one line on stderr) 2 for a bad ``--set``
        name or value, 1 for no periodic orbit, a missing or malformed MJCF, or an output file
        of an unsupported type or that cannot be written, 130 for Ctrl-C.

    Raises
    ------
    SystemExit
        With status 2, from the parser, on a bad argument (one line on stderr).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    from mjhop.signals import exit_status, signal_name, terminate_as_interrupt

    try:
        with terminate_as_interrupt():  # SIGTERM ends a command as Ctrl-C does (rc 143)
            merge_gains_file(args, _axes(args))
            return int(args.func(args))
    except SettingError as exc:
        print(f"mjhop-analyse {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (NoOrbitError, ModelError, FigureError, OSError) as exc:
        print(f"mjhop-analyse {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except np.linalg.LinAlgError as exc:  # an orbit that is not isolated (P_sigma = 0)
        print(f"mjhop-analyse {args.command}: error: no isolated periodic orbit: a singular "
              f"linear system in the orbit search ({exc}); e.g. P_sigma = 0 leaves the speed "
              f"unregulated", file=sys.stderr)  # fmt: skip
        return 1
    except KeyboardInterrupt as exc:
        print(f"mjhop-analyse {args.command}: {signal_name(exc)}; no output written",
              file=sys.stderr)  # fmt: skip
        return exit_status(exc)
