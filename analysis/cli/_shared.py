"""What the ``mjhop-analyse`` subcommands share: the option types and the option groups that
several subcommands take (the parser class is :class:`mjhop.cli.Parser`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from tqdm import tqdm

from mjhop.analysis.continuation.chart import Axis, parse_axis
from mjhop.analysis.continuation.family import MODEL_NAMES
from mjhop.cli import speed_value, workers_count
from mjhop.feedback import StrideFeedback, load_feedback
from mjhop.params import SettingError, get_case, spring_settings
from mjhop.speeds import parse_speeds

#: The models ``--model`` offers.
MODELS = MODEL_NAMES
#: ``--model both``: solved in this order (MuJoCo's Newton starts on the reference orbit).
BOTH = ("reference", "mujoco")
#: What ``add_parser`` returns for ``mjhop-analyse``'s subcommands.
Subparsers = argparse._SubParsersAction


def show_progress(args: argparse.Namespace) -> bool:
    """Whether a command shows a progress bar: only on a terminal (stderr a TTY), and neither
    with ``--quiet`` nor with ``--json`` (whose output is for a program, not a person).

    Parameters
    ----------
    args
        The parsed command line; ``quiet`` and ``json`` are read if present.

    Returns
    -------
    bool
        True if a bar is to be drawn on stderr.
    """
    if getattr(args, "quiet", False) or getattr(args, "json", False):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


def progress_bar(args: argparse.Namespace, total: int | None, desc: str) -> tqdm[Any]:
    """A tqdm bar on stderr that draws only where :func:`show_progress` says so (a disabled
    bar otherwise: its ``update`` costs nothing and it prints nothing).

    Parameters
    ----------
    args
        The parsed command line (``quiet``, ``json``).
    total
        The number of steps, or None if unknown.
    desc
        The bar's label.

    Returns
    -------
    tqdm
        The bar; use it as a context manager.
    """
    return tqdm(total=total, desc=desc, file=sys.stderr, disable=not show_progress(args),
                leave=False, dynamic_ncols=True)  # fmt: skip


def add_quiet(p: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress bar (there is none off a terminal or with ``--json`` either).

    Parameters
    ----------
    p
        The subcommand's parser; gains the option.
    """
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def model_names(choice: str) -> tuple[str, ...]:
    """The models of ``--model``, in solving order (``both``: :data:`BOTH`).

    Parameters
    ----------
    choice
        The ``--model`` value: ``mujoco``, ``reference`` or ``both``.

    Returns
    -------
    tuple of str
        The model names to solve, in order.
    """
    return BOTH if choice == "both" else (choice,)


def speeds_arg(text: str) -> list[float]:
    """argparse type of ``--speeds`` (the :mod:`mjhop.speeds` grammar).

    Parameters
    ----------
    text
        The option's value, e.g. ``LOW:HIGH:N``.

    Returns
    -------
    list of float
        The speeds v_d (m/s).

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` does not parse (argparse reports it as a bad argument).
    """
    try:
        return parse_speeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def axis_arg(text: str) -> Axis:
    """argparse type of ``chart --x/--y`` (``NAME:LO:HI:N``).

    Parameters
    ----------
    text
        The option's value.

    Returns
    -------
    Axis
        The parameter's name and its grid.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not a valid axis (an unknown name, a bad number, ``LO >= HI`` or
        ``N < 2``); argparse reports it as a bad argument.
    """
    try:
        return parse_axis(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def gains_only(args: argparse.Namespace, command: str, why: str) -> None:
    """Refuse spring parameters in ``--set`` for a command that varies gains only.

    Parameters
    ----------
    args
        The parsed command line; ``set`` is read.
    command
        The subcommand's name, for the message.
    why
        Why the command takes gains only, for the message.

    Raises
    ------
    SettingError
        If ``--set`` names a spring parameter.
    """
    springs = spring_settings(args.set)
    if springs:
        raise SettingError(f"{command} --set takes gains only ({why}); got {', '.join(springs)}")


def add_scale_out(p: argparse.ArgumentParser) -> None:
    """``--workers N`` or ``--scheduler ADDRESS``: where the command's tasks run.

    Parameters
    ----------
    p
        The subcommand's parser; gains the two options, mutually exclusive.
    """
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=workers_count,
                       help="local processes, one task each (default: this process)")  # fmt: skip
    where.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:port)")


def add_case_or_speed(
    p: argparse.ArgumentParser,
    *,
    required: bool = False,
    default: str | None = None,
    case_help: str | None = None,
) -> None:
    """``--case A|B|C`` (the paper's cases, Sec. 4) or ``--speed V``, one of them.

    Parameters
    ----------
    p
        The subcommand's parser; gains the two options, mutually exclusive.
    required
        Whether one of the two must be given.
    default
        The default of ``--case``.
    case_help
        The help text of ``--case``.
    """
    target = p.add_mutually_exclusive_group(required=required)
    target.add_argument("--case", choices=("A", "B", "C"), default=default, help=case_help)
    target.add_argument("--speed", type=speed_value, help="target speed v_d in m/s")


def target_v_d(args: argparse.Namespace, default_case: str = "B") -> float:
    """v_d from ``--speed``, else from ``--case`` (``default_case`` if neither is given).

    Parameters
    ----------
    args
        The parsed command line; ``speed`` and ``case`` are read.
    default_case
        The paper's case (A, B or C) taken when neither option is given.

    Returns
    -------
    float
        The target speed v_d (m/s).
    """
    if args.speed is not None:
        return float(args.speed)
    return get_case(args.case or default_case).v_d


def add_feedback_arg(parser: argparse.ArgumentParser) -> None:
    """``--feedback FILE``: analyse the closed loop of the stride feedback
    (:mod:`mjhop.feedback`); read by :func:`feedback_of`.

    Parameters
    ----------
    parser
        The subcommand's parser; gains ``--feedback``.
    """
    parser.add_argument("--feedback", metavar="FILE",
                        help="analyse the closed loop of this stride feedback file")  # fmt: skip


def feedback_of(args: argparse.Namespace) -> StrideFeedback | None:
    """The law of ``--feedback`` (None without it); a bad file is a one-line
    :class:`~mjhop.feedback.FeedbackError` (a SettingError: exit status 2).

    Parameters
    ----------
    args
        The parsed command line (``args.feedback``, if the parser has it).

    Returns
    -------
    StrideFeedback or None
        The law of the file, or None without ``--feedback``.

    Raises
    ------
    FeedbackError
        If the file cannot be read or is not a valid feedback file.
    """
    path = getattr(args, "feedback", None)
    return None if path is None else load_feedback(path)
