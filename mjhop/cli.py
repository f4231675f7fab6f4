"""``mjhop``: command-line front end of the simulator.

``mjhop run`` simulates one of the paper's cases (or any v_d) from the standing drop and prints a
row per stride and a summary, or one JSON object with ``--json`` (keys documented in the README).
A user error (bad file, bad value) prints one line on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from mjhop.feedback import load_feedback
from mjhop.gait import STARTS, begin_run
from mjhop.params import (
    MODEL_XML,
    SPRING_NAMES,
    SUPPORTED_SPEEDS,
    Gains,
    GainsFileError,
    HopperParams,
    ModelError,
    SettingError,
    apply_gains,
    apply_params,
    file_settings,
    get_case,
    load_model,
    parse_settings,
    patch_mjcf,
    patch_model,
    spring_settings,
)
from mjhop.pictures.viewer import NoDisplayError
from mjhop.schedule import GainSchedule, load_gains_file
from mjhop.sim import RAMP_RATE, RunResult, SimulationError, Simulator

if TYPE_CHECKING:
    from mjhop.feedback import StrideFeedback
    from mjhop.runlog.recorder import LiveFeed

Command = Callable[[argparse.Namespace], int]


class UserError(Exception):
    """A problem with the user's input: reported in one line, no traceback."""


#: The commands that follow a schedule along a varying v_d (``continue --param v_d``); every
#: other command evaluates it at its one fixed speed.
FOLLOWS_V_D = ("continue",)


def command_gains(args: argparse.Namespace, free: Sequence[str] = ()) -> Gains:
    """The gain set of a command given a schedule as ``--gains FILE``: G(v_d) at its
    ``--speed``, else at its ``--case``'s v_d.

    Parameters
    ----------
    args
        The parsed command line; ``args.gains`` holds the :class:`mjhop.schedule.GainSchedule`.
    free
        The parameters the command varies; where it varies v_d, only :data:`FOLLOWS_V_D` take a
        schedule.

    Returns
    -------
    Gains
        The schedule's gains at the command's one speed.

    Raises
    ------
    SettingError
        Prefixed ``--gains:``, for a command without a fixed speed or a speed outside the nodes.
    """
    schedule = args.gains
    assert isinstance(schedule, GainSchedule)
    speed, case = getattr(args, "speed", None), getattr(args, "case", None)
    try:
        if "v_d" in free and args.command not in FOLLOWS_V_D:
            raise SettingError(f"a gain schedule cannot be held fixed along {args.command}'s v_d")
        if speed is None and case is None:
            raise SettingError(
                f"a gain schedule needs one speed: {args.command} takes --gains FILE with a "
                f"schedule only at a fixed --speed or --case"
            )
        return schedule.at(float(speed) if speed is not None else get_case(str(case)).v_d)
    except (SettingError, ValueError) as exc:
        raise SettingError(f"--gains: {exc}") from None


def finite_float(text: str) -> float:
    """argparse type: a finite float, or an error naming the value.

    Parameters
    ----------
    text
        The argument as typed.

    Returns
    -------
    float
        The value.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not a number, or not a finite one.
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def port_number(text: str) -> int:
    """argparse type: a TCP port, 0 (any free one) to 65535.

    Parameters
    ----------
    text
        The argument as typed.

    Returns
    -------
    int
        The port.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not an integer in 0..65535.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number (0-65535)") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a port number (0-65535; 0: a free one)")
    return value


#: ``--live``: simulated seconds between flushes, i.e. between the bursts of messages the
#: server sends (and the pacing waits), unless ``--flush-every`` is given.
LIVE_FLUSH = 0.05


def add_feedback_arg(p: argparse.ArgumentParser) -> None:
    """``--feedback FILE``: the stride feedback of a file (:mod:`mjhop.feedback`).

    Parameters
    ----------
    p
        The subcommand's parser.
    """
    p.add_argument("--feedback", metavar="FILE",
                   help="with the stride feedback of this file (mjhop.feedback)")  # fmt: skip


def add_live_args(p: argparse.ArgumentParser) -> None:
    """``--live [--live-port N]``: serve the run to Foxglove over WebSocket, at real time.

    Parameters
    ----------
    p
        The (sub)command's parser the options are added to.
    """
    p.add_argument("--live", action="store_true",
                   help="serve the run's channels live on ws://127.0.0.1:PORT (Foxglove: Open "
                   "connection, Foxglove WebSocket), paced to real time")  # fmt: skip
    p.add_argument("--live-port", type=port_number, metavar="N",
                   help="the WebSocket port (default 8765; 0: a free one)")  # fmt: skip


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1.

    Parameters
    ----------
    text
        The argument as typed.

    Returns
    -------
    int
        The value.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not an integer, or is below 1.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


#: The most worker processes a command starts: beyond, they only compete for the cores.
MAX_WORKERS = min(64, 8 * (os.cpu_count() or 1))
#: Bounds of the run options (what the physics and the machine allow): strides of a run or a
#: video, log rates (the time step is 1e-4 s: no more than one state per step), flush interval.
MAX_HOPS = 100_000
#: Bound on abs(v_d) in m/s (the analysed range is +-0.65; beyond 5 m/s no stride is possible).
MAX_SPEED = 5.0
MAX_VIDEO_HOPS = 1_000
MAX_STATE_RATE = 10_000.0
MAX_FRAME_RATE = 1_000.0
FLUSH_EVERY_RANGE = (1e-3, 1e4)


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: an integer in lo..hi, else an error naming the value and the bounds.

    Parameters
    ----------
    lo
        The smallest value allowed.
    hi
        The largest value allowed.

    Returns
    -------
    Callable[[str], int]
        The parser of one argument; it raises ``argparse.ArgumentTypeError`` for a text that is
        not an integer (or is over 30 characters) or a value outside lo..hi.
    """

    def parse(text: str) -> int:
        try:
            value = int(text) if len(text) <= 30 else None
        except ValueError:
            value = None
        if value is None:
            more = f"... ({len(text)} characters)" if len(text) > 40 else ""
            shown = f"{text[:40]!r}{more}"
            raise argparse.ArgumentTypeError(f"{shown} is not an integer in {lo}..{hi}")
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} must be an integer in {lo}..{hi}")
        return value

    parse.__name__ = "integer"
    return parse


def float_in(lo: float, hi: float, *, open_lo: bool = False) -> Callable[[str], float]:
    """argparse type: a finite float in [lo, hi] (``(lo, hi]`` if ``open_lo``).

    Parameters
    ----------
    lo
        The lower bound.
    hi
        The upper bound (allowed).
    open_lo
        Whether ``lo`` itself is refused.

    Returns
    -------
    Callable[[str], float]
        The parser of one argument; it raises ``argparse.ArgumentTypeError`` for a text that is
        not a finite number or a value outside the bounds.
    """
    bounds = f"{'(' if open_lo else '['}{lo:g}, {hi:g}]"

    def parse(text: str) -> float:
        value = finite_float(text)
        if not ((lo < value if open_lo else lo <= value) and value <= hi):
            raise argparse.ArgumentTypeError(f"{text!r} must be a number in {bounds}")
        return value

    parse.__name__ = "number"
    return parse


#: argparse type of ``--workers N`` on every command: local processes, 1..MAX_WORKERS.
workers_count = int_in(1, MAX_WORKERS)
#: argparse type of ``--speed V`` on every command: a target speed within +-MAX_SPEED.
speed_value = float_in(-MAX_SPEED, MAX_SPEED)


class SetAction(argparse.Action):
    """``--set NAME=VALUE`` (repeatable) into a dict, checked by
    :func:`mjhop.params.parse_settings`; a bad item is a one-line argparse error (status 2)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:  # fmt: skip
        done = dict(getattr(namespace, self.dest) or {})
        try:
            item = parse_settings([str(values)])
        except SettingError as exc:
            parser.error(str(exc))
        if set(item) & set(done):
            parser.error(f"parameter {next(iter(item))!r} given twice in --set")
        setattr(namespace, self.dest, {**done, **item})


def gains_file(text: str) -> Gains | GainSchedule:
    """argparse type: the gains or gain schedule of a gains file
    (:func:`mjhop.schedule.load_gains_file`).

    Parameters
    ----------
    text
        The path to the gains file (JSON).

    Returns
    -------
    Gains or GainSchedule
        The file's gain set, or its gain schedule.

    Raises
    ------
    argparse.ArgumentTypeError
        With the message of the :class:`mjhop.params.GainsFileError` the file raised.
    """
    try:
        return load_gains_file(text)
    except GainsFileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_gains_arg(p: argparse.ArgumentParser) -> None:
    """``--gains FILE``: a gains file, parsed by :func:`gains_file`.

    Parameters
    ----------
    p
        The (sub)command's parser the option is added to.
    """
    p.add_argument("--gains", type=gains_file, metavar="FILE",
                   help="a gains file (JSON, as `mjhop-analyse design` writes); "
                        "--set wins over its values")  # fmt: skip


def add_set_arg(p: argparse.ArgumentParser) -> None:
    """``--set NAME=VALUE`` and ``--gains FILE`` (merged by :func:`merge_gains_file`).

    Parameters
    ----------
    p
        The (sub)command's parser the options are added to.
    """
    p.add_argument("--set", action=SetAction, default={}, metavar="NAME=VALUE",
                   help="a gain, or a spring: k_B, k_C, alpha12, alpha23 (repeatable; "
                        "wins over --gains)")  # fmt: skip
    add_gains_arg(p)


def merge_gains_file(args: argparse.Namespace, free: tuple[str, ...] = ()) -> None:
    """``args.set`` := the ``--gains`` file's gains under the ``--set`` overrides (a command
    without ``--set NAME=VALUE`` is left alone).

    A gain schedule is first evaluated at the command's speed (:func:`command_gains`), the
    schedule itself kept as ``args.schedule``; where the command follows v_d
    (:data:`FOLLOWS_V_D`) the schedule's gains G(v_d) are the path's
    (:func:`mjhop.analysis.continuation.branches.scheduled_path`), so only the ``--set``
    overrides stay in ``args.set``.

    Parameters
    ----------
    args
        The parsed command line, changed in place.
    free
        Names not taken from the file.
    """
    if isinstance(getattr(args, "gains", None), GainSchedule):  # at the command's speed
        args.schedule, args.gains = args.gains, command_gains(args, free)
        if "v_d" in free:  # the path follows G(v_d): the file's gains are not held fixed
            return
    if isinstance(getattr(args, "set", None), dict):
        args.set = file_settings(args.gains, args.set, free)


def run_mjcf(args: argparse.Namespace) -> bytes | None:
    """The MJCF bytes of a run with spring settings patched in.

    Parameters
    ----------
    args
        The parsed command line (``args.set``, ``args.xml``).

    Returns
    -------
    bytes or None
        The patched MJCF; None when ``--set`` changes no spring (the file as it is).
    """
    if not spring_settings(args.set):
        return None
    return patch_mjcf(Path(args.xml or MODEL_XML), args.set)


def add_target_args(p: argparse.ArgumentParser) -> None:
    """--case A|B|C or --speed V, and --xml.

    Parameters
    ----------
    p
        The (sub)command's parser the options are added to.
    """
    target = p.add_mutually_exclusive_group()
    target.add_argument("--case", help="paper case: A (+0.5 m/s), B (0), C (-0.3 m/s)")
    target.add_argument("--speed", type=speed_value,
                        help="target speed v_d in m/s")  # fmt: skip
    p.add_argument("--xml", help="MJCF file (default: the package's assets/hopper.xml)")


def target_speed(args: argparse.Namespace) -> float:
    """v_d from --speed or --case (default case B).

    Parameters
    ----------
    args
        The parsed command line (``args.speed``, ``args.case``).

    Returns
    -------
    float
        The target speed v_d (m/s).

    Raises
    ------
    UserError
        If ``--case`` names no paper case.
    """
    if args.speed is not None:
        return float(args.speed)
    try:
        return get_case(args.case if args.case is not None else "B").v_d
    except ValueError as exc:
        raise UserError(str(exc)) from None


def warn_unsupported(v_d: float) -> None:
    """One line on stderr when v_d lies outside the analysed stable range.

    Parameters
    ----------
    v_d
        Target speed (m/s), compared with ``mjhop.params.SUPPORTED_SPEEDS``.
    """
    lo, hi = SUPPORTED_SPEEDS
    if not lo <= v_d <= hi:
        print(
            f"mjhop: warning: v_d = {v_d:+g} m/s lies outside the analysed stable range "
            f"{lo:+g} .. {hi:+g} m/s; running anyway (it may fall)",
            file=sys.stderr,
        )


def cmd_run(args: argparse.Namespace) -> int:
    """``mjhop run``: simulate hops and print a row per stride and a summary (or ``--json``).

    With ``--out FILE.mcap`` or ``--live`` the run is logged or served
    (:func:`record_run_to`).

    Parameters
    ----------
    args
        The parsed command line.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    UserError
        If ``--flush-every``, ``--state-rate`` or ``--frame-rate`` is given without ``--out`` or
        ``--live``, ``--live-port`` without ``--live``, or ``--out`` is not a writable
        ``.mcap`` file.
    """
    v_d = target_speed(args)
    if args.out is None and not args.live:
        given = [f"--{k.replace('_', '-')}" for k in ("flush_every", "state_rate", "frame_rate")
                 if getattr(args, k) is not None]  # fmt: skip
        if given:
            verb = "needs" if len(given) == 1 else "need"
            raise UserError(
                f"{', '.join(given)} {verb} --out FILE.mcap or --live (it shapes the log)"
            )
    if args.out is not None:  # before the run: a bad --out fails now, not after it
        from mjhop.files import check_output

        check_output(args.out, (".mcap",), UserError, kind="log")
    warn_unsupported(v_d)
    feedback = None if args.feedback is None else load_feedback(args.feedback)
    saturated = 0
    if args.live_port is not None and not args.live:
        raise UserError(f"--live-port {args.live_port}: only with --live")
    if args.out is not None or args.live:
        result, saturated = record_run_to(args, v_d, feedback)
    else:
        gains, patched = apply_gains(Gains(), args.set), run_mjcf(args)
        model = patch_model(load_model(args.xml), args.set)
        sim = Simulator(gains, v_d, model=model, torque_limits=not args.no_torque_limits)
        sim.feedback = feedback
        mjcf = patched if patched is not None or args.xml is None else Path(args.xml).read_bytes()
        begin_run(sim, args.start, v_d, ramp=not args.no_ramp, mjcf=mjcf)
        result = sim.run(args.hops)
        saturated = sim.run_state.n_saturated
    if args.json:
        doc = {**result.to_json(), "parameters": run_parameters(args)}
        if feedback is not None:
            doc["feedback"] = {"file": args.feedback, "saturated_strides": saturated}
        json.dump(doc, sys.stdout, indent=1)
        print()
    else:
        print_run(result)
    return 0


def run_parameters(args: argparse.Namespace) -> dict[str, float]:
    """Every gain and spring parameter of a run (its ``--set`` applied), for ``--json``.

    Parameters
    ----------
    args
        The parsed command line (``args.set``, ``args.xml``).

    Returns
    -------
    dict[str, float]
        The gains of :class:`mjhop.params.Gains` and the springs of
        ``mjhop.params.SPRING_NAMES``, by name.
    """
    p = apply_params(HopperParams.from_model(load_model(args.xml)), args.set)
    springs = {name: float(getattr(p, name)) for name in SPRING_NAMES}
    return {**apply_gains(Gains(), args.set).as_dict(), **springs}


def print_run(result: RunResult) -> None:
    """A row per stride and the summary.

    Parameters
    ----------
    result
        The finished run.
    """
    fall = result.fall
    fell = f"{fall.kind} ({fall.reason}) at t={fall.time:.3f} s" if fall else "no"
    print(f"v_d = {result.v_d:+.3f} m/s")
    print(
        f"{'stride':>6} {'T [s]':>9} {'toe apex [mm]':>14} {'speed [m/s]':>12} "
        f"{'sigma [mm]':>11} {'K_v [mm]':>9}"
    )
    for s in result.strides:
        print(
            f"{s.index:6d} {s.period:9.5f} {1e3 * s.toe_apex:14.3f} {s.speed:12.5f} "
            f"{1e3 * s.sigma:11.4f} {1e3 * s.K_v:9.4f}"
        )
    summ = result.summary()
    print(f"fell: {fell}; split stances: {result.split_stances}")
    print(
        f"last 10 strides: mean speed {summ['mean_speed']:+.5f} m/s "
        f"(error {summ['speed_error']:+.2e}), speed spread {summ['speed_spread']:.2e} m/s, "
        f"toe-apex spread {1e3 * summ['toe_apex_spread']:.4f} mm"
    )
    for key in ("settled_impacts", "worst_impacts"):
        imp = summ[key]
        print(
            f"{key.replace('_', ' ')}: rebound {imp['rebound_speed']:.4f} m/s, "
            f"slip {1e3 * imp['slip']:.4f} mm, penetration {1e3 * imp['penetration']:.4f} mm"
        )


def cmd_render(args: argparse.Namespace) -> int:
    """``mjhop render``: a real-time video of a simulated run (--case/--speed) or a log.

    Parameters
    ----------
    args
        The parsed command line.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    UserError
        If a log is given together with ``--case``/``--speed``, ``--gains`` or
        ``--feedback``.
    """
    from mjhop.pictures import video as render

    out = render.check_output(args.out)
    view = render.View(width=args.width, height=args.height, camera=args.camera)
    if args.log is not None:
        if args.case is not None or args.speed is not None:
            raise UserError("give either a log FILE.mcap or --case/--speed, not both")
        if args.gains is not None:
            raise UserError("--gains is for a simulated run (--case/--speed), not for a log")
        if args.feedback is not None:
            raise UserError("--feedback is for a simulated run (--case/--speed); a log shows "
                            "the run it recorded, feedback included")  # fmt: skip
        traj, model = render.trajectory_from_mcap(args.log, args.allow_incomplete)
    else:
        v_d = target_speed(args)
        fps = args.fps if args.fps is not None else render.DEFAULT_FPS[out.suffix.lower()]
        if out.suffix.lower() == ".gif":
            fps = render.gif_fps(fps)
        case = args.case or ("B" if args.speed is None else None)
        traj = render.simulate(
            v_d,
            args.hops,
            fps,
            start=args.start,
            case=case,
            settle_hops=args.settle,
            xml_path=args.xml,
            max_frames=args.frames,
            gains=args.gains,
            feedback=None if args.feedback is None else load_feedback(args.feedback),
        )
        model = render.render_model(args.xml)
    path, n, fps = render.render_video(
        traj,
        out,
        fps=args.fps,
        view=view,
        max_frames=args.frames,
        model=model,
        progress=not args.quiet,
    )
    print(f"wrote {path}: {n} frames, {view.width}x{view.height}, {fps:g} fps")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``mjhop plot``: time series of a logged run.

    Parameters
    ----------
    args
        The parsed command line.

    Returns
    -------
    int
        The exit status, 0.
    """
    from mjhop.pictures.logplot import plot_run

    path, series = plot_run(args.log, args.out, args.allow_incomplete)
    print(f"wrote {path}: {len(series['t'])} samples, {len(series['stride_t'])} strides")
    return 0


def add_render_parser(sub: argparse._SubParsersAction[Parser]) -> None:
    """``mjhop render [FILE.mcap] [--case A | --speed V] [--gains FILE] --out FILE.mp4|.gif``.

    Parameters
    ----------
    sub
        The subcommands of the ``mjhop`` parser.
    """
    p = sub.add_parser("render", help="render a video (.mp4 or .gif) of hops or of a log")
    p.add_argument("log", nargs="?", help="a run log FILE.mcap (else simulate --case/--speed)")
    add_target_args(p)
    p.add_argument("--hops", type=int_in(1, MAX_VIDEO_HOPS), default=5,
                   help="strides to show (default 5)")  # fmt: skip
    p.add_argument("--out", required=True, help="output video, .mp4 or .gif")
    p.add_argument(
        "--start",
        choices=("gait", "drop"),
        default="gait",
        help="start on the periodic gait (default) or from the standing drop",
    )
    p.add_argument(
        "--settle",
        type=int_in(1, MAX_VIDEO_HOPS),
        default=None,
        help="settle this many hops from the standing drop (ignore orbits.json)",
    )
    p.add_argument(
        "--fps",
        type=float_in(1.0, 240.0),
        default=None,
        help="frames per (simulated and played) second; default 30 mp4, 25 gif",
    )
    p.add_argument("--width", type=int_in(16, 4096), default=640, help="frame width (px)")
    p.add_argument("--height", type=int_in(16, 4096), default=480, help="frame height (px)")
    p.add_argument(
        "--camera",
        choices=("follow", "track"),
        default="follow",
        help="follow: side view following G; track: the MJCF trackcom camera",
    )
    p.add_argument("--frames", type=int_in(1, 1_000_000), default=None,
                   help="stop after N frames")  # fmt: skip
    p.add_argument(
        "--allow-incomplete", action="store_true", help="render what is readable of a truncated log"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_gains_arg(p)
    add_feedback_arg(p)
    p.set_defaults(func=cmd_render)


def add_plot_parser(sub: argparse._SubParsersAction[Parser]) -> None:
    """``mjhop plot FILE.mcap [--out FILE.png]``.

    Parameters
    ----------
    sub
        The subcommands of the ``mjhop`` parser.
    """
    p = sub.add_parser("plot", help="plot the time series of a run log")
    p.add_argument("log", help="a run log FILE.mcap")
    p.add_argument("--out", help="output image (.png, .pdf, .svg); default FILE.png")
    p.add_argument(
        "--allow-incomplete", action="store_true", help="plot what is readable of a truncated log"
    )
    p.set_defaults(func=cmd_plot)


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0.

    Parameters
    ----------
    text
        The argument as typed.

    Returns
    -------
    float
        The value.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not a finite number, or is not positive.
    """
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be positive")
    return value


class ProgressLine:
    """``mjhop run --out`` progress on stderr: simulated time and strides, every 0.5 s of
    simulated time (one line each; rewritten in place on a terminal).

    Parameters
    ----------
    hops
        The strides the run is to simulate, shown as the total.
    """

    EVERY = 0.5

    def __init__(self, hops: int) -> None:
        self.hops = hops
        self.next = 0.0
        self.tty = sys.stderr.isatty()

    def __call__(self, t: float, strides: int) -> None:
        if t < self.next:
            return
        self.next = (math.floor(t / self.EVERY) + 1) * self.EVERY
        line = f"mjhop run: t = {t:.3f} s simulated, {strides}/{self.hops} strides"
        print(line, end="\r" if self.tty else "\n", file=sys.stderr, flush=True)


def record_run_to(
    args: argparse.Namespace, v_d: float, feedback: StrideFeedback | None = None
) -> tuple[RunResult, int]:
    """``mjhop run --out FILE.mcap``: the run, logged (see :mod:`mjhop.runlog`); with
    ``--live`` also (or only) served over WebSocket, paced to real time.

    Parameters
    ----------
    args
        The parsed command line.
    v_d
        Target speed (m/s).
    feedback
        The stride feedback of ``--feedback`` (recorded in the log), or None.

    Returns
    -------
    tuple[RunResult, int]
        The run's result, and the strides whose feedback correction the box clipped.
    """
    from mjhop.runlog import record_run
    from mjhop.runlog.sdk import LIVE_PORT

    case = args.case or ("B" if args.speed is None else None)
    progress = ProgressLine(args.hops)
    patched = run_mjcf(args)
    live: dict[str, Any] = {}
    if args.live:
        port = LIVE_PORT if args.live_port is None else args.live_port
        live = {"live_port": port, "on_live": partial(announce_live, "run"), "pace": 1.0}
        if args.flush_every is None:
            live["flush_every"] = LIVE_FLUSH
    logged = record_run(
        args.out,
        v_d=v_d,
        hops=args.hops,
        gains=apply_gains(Gains(), args.set),
        xml_path=None if patched is not None else args.xml,
        mjcf=patched,
        mjcf_name=None if patched is None else Path(args.xml or MODEL_XML).name,
        case=case,
        start=args.start,
        state_rate=args.state_rate if args.state_rate is not None else 1000.0,
        frame_rate=args.frame_rate if args.frame_rate is not None else 100.0,
        **({} if args.flush_every is None else {"flush_every": args.flush_every}),
        progress=progress,
        ramp=not args.no_ramp,
        torque_limits=not args.no_torque_limits,
        feedback=feedback,
        **live,
    )
    end = "\n" if progress.tty else ""
    if logged.path is not None:
        print(f"{end}mjhop run: wrote {logged.path}", file=sys.stderr)
    elif end:
        print(file=sys.stderr)
    return logged.result, logged.saturated_strides


def cmd_info(args: argparse.Namespace) -> int:
    """``mjhop info FILE.mcap``: a log's summary; exit 1 if the log is incomplete.
    ``mjhop info --layout [--out FILE.json]``: the Foxglove layout's path, or a copy of it.

    Parameters
    ----------
    args
        The parsed command line.

    Returns
    -------
    int
        The exit status: 0, or 1 for an incomplete log.

    Raises
    ------
    UserError
        If ``--out`` is given without ``--layout``, no log file is given without
        ``--layout``, or a log file is given with ``--layout``.
    """
    from mjhop.info import describe
    from mjhop.runlog import read_run

    if args.layout:
        return _info_layout(args)
    if args.out:
        raise UserError(f"--out {args.out}: only with --layout (a copy of the Foxglove layout)")
    if args.file is None:
        raise UserError("give a run log FILE.mcap, or --layout for the Foxglove layout")
    log = read_run(args.file, allow_incomplete=True)
    print("\n".join(describe(log)))
    return 0 if log.complete else 1


def _info_layout(args: argparse.Namespace) -> int:
    from mjhop.files import check_output, write_text
    from mjhop.runlog.layout import layout_path

    if args.file is not None:
        raise UserError(f"--layout takes no log file (got {args.file}); it prints the layout path")
    if not args.out:
        print(layout_path())
        return 0
    out = check_output(args.out, (".json",), UserError, "layout")
    write_text(out, layout_path().read_text())
    print(f"mjhop info: wrote the Foxglove layout to {out}", file=sys.stderr)
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """``mjhop replay FILE.mcap``: re-run a log from its metadata and MJCF; exit 1 on a
    mismatch.

    Parameters
    ----------
    args
        The parsed command line.

    Returns
    -------
    int
        The exit status: 0 if the strides match bit for bit, else 1.
    """
    from mjhop.runlog import replay

    report = replay(args.file)
    if report.match:
        print(f"replay: MATCH: {report.logged} strides identical bit for bit ({args.file})")
        return 0
    print(f"replay: MISMATCH: {len(report.mismatches)} differences ({args.file})")
    for line in report.mismatches[:20]:
        print(f"  {line}")
    if len(report.mismatches) > 20:
        print(f"  ... and {len(report.mismatches) - 20} more")
    return 1


def cmd_batch(args: argparse.Namespace) -> int:
    """``mjhop batch``: a grid of logged runs and their summary. A run that raised
    ``SimulationError`` (a numerical blow-up) is an outcome of the grid, not an error of the
    batch: its row says so, and a warning names it.

    Parameters
    ----------
    args
        The parsed command line.

    Returns
    -------
    int
        The exit status, 0.
    """
    from mjhop import batch
    from mjhop.speeds import parse_speeds

    speeds = parse_speeds(args.speeds)
    sets = batch.parse_set(args.set)
    specs = batch.make_grid(speeds, sets, args.hops, args.start, args.gains)
    feedback = None if args.feedback is None else load_feedback(args.feedback)
    rows = batch.run_batch(
        specs,
        args.out,
        xml_path=args.xml,
        state_rate=args.state_rate if args.state_rate is not None else 1000.0,
        frame_rate=args.frame_rate if args.frame_rate is not None else 100.0,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        grid={"speeds": speeds, "hops": args.hops, "set": sets, "start": args.start},
        ramp=not args.no_ramp,
        torque_limits=not args.no_torque_limits,
        feedback=feedback,
    )
    fell = sum(1 for r in rows if r["fell"])
    failed = [r for r in rows if r["error"] is not None]
    print(f"batch: {len(rows)} runs in {args.out} ({fell} fell, {len(failed)} failed); "
          f"{batch.SUMMARY_JSON}, {batch.SUMMARY_CSV}")  # fmt: skip
    for r in failed:
        print(f"mjhop batch: warning: run {r['run']} (v_d = {r['v_d']:+.4f}): {r['error']}",
              file=sys.stderr)  # fmt: skip
    return 0


def add_start_arg(p: argparse.ArgumentParser) -> None:
    """--start drop|gait, --no-ramp and --no-torque-limits.

    Parameters
    ----------
    p
        The (sub)command's parser the options are added to.
    """
    p.add_argument("--start", choices=STARTS, default="drop",
                   help="the standing drop (default) or the periodic gait of "
                        "assets/orbits.json at v_d")  # fmt: skip
    p.add_argument("--no-ramp", action="store_true",
                   help=f"from the drop, track v_d from the first stride instead of ramping "
                        f"it up from 0 (at most {RAMP_RATE} m/s per stride)")  # fmt: skip
    p.add_argument(
        "--no-torque-limits",
        action="store_true",
        help="lift the motors' torque limits (the paper's unbounded motors)",
    )


def add_rate_args(p: argparse.ArgumentParser) -> None:
    """--state-rate and --frame-rate of a log.

    Parameters
    ----------
    p
        The (sub)command's parser the options are added to.
    """
    p.add_argument("--state-rate", type=float_in(0.0, MAX_STATE_RATE, open_lo=True),
                   help="/hopper/state messages per simulated second (default 1000)")  # fmt: skip
    p.add_argument("--frame-rate", type=float_in(0.0, MAX_FRAME_RATE, open_lo=True),
                   help="/hopper/tf messages per simulated second (default 100)")  # fmt: skip


def add_log_parsers(sub: argparse._SubParsersAction[Parser]) -> None:
    """``mjhop info``, ``mjhop replay``, ``mjhop batch``.

    Parameters
    ----------
    sub
        The subcommands of the ``mjhop`` parser.
    """
    info = sub.add_parser("info", help="summarize a run log FILE.mcap")
    info.add_argument("file", nargs="?", help="a run log FILE.mcap (or a FILE.mcap.part)")
    info.add_argument("--layout", action="store_true",
                      help="print the path of the Foxglove layout shipped with mjhop "
                      "(import it in Foxglove: Layouts, Import from file)")  # fmt: skip
    info.add_argument("--out", metavar="FILE.json", help="with --layout: write a copy here")
    info.set_defaults(func=cmd_info)
    rep = sub.add_parser("replay", help="re-run a log and compare its strides bit for bit")
    rep.add_argument("file", help="a complete run log FILE.mcap")
    rep.set_defaults(func=cmd_replay)
    b = sub.add_parser("batch", help="logged runs over a grid of speeds and gains")
    b.add_argument("--speeds", required=True, help="LOW:HIGH:N or V1,V2,... (m/s; mjhop.speeds)")
    b.add_argument("--hops", type=int_in(1, MAX_HOPS), default=40,
                   help="strides per run (default 40)")  # fmt: skip
    b.add_argument("--set", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="gain values to combine (repeatable; wins over --gains)")  # fmt: skip
    add_gains_arg(b)
    b.add_argument("--out", required=True, help="output directory")
    where = b.add_mutually_exclusive_group()
    where.add_argument("--workers", type=workers_count,
                       help="local processes (default: all cores)")  # fmt: skip
    where.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:port)")
    b.add_argument("--resume", action="store_true", help="skip runs whose complete file exists")
    add_start_arg(b)
    add_feedback_arg(b)
    b.add_argument("--xml", help="MJCF file (default: the package's assets/hopper.xml)")
    add_rate_args(b)
    b.set_defaults(func=cmd_batch)


def glue_negative_values(argv: Sequence[str]) -> list[str]:
    """``--speeds -0.6:0.6:13`` -> ``--speeds=-0.6:0.6:13`` (argparse takes a value starting
    with '-' that is not a plain number for an option).

    Parameters
    ----------
    argv
        The command-line arguments (without the program name).

    Returns
    -------
    list[str]
        The arguments, each value after ``--speeds`` that starts with '-' joined to it.
    """
    out: list[str] = []
    for arg in argv:
        if out and out[-1] == "--speeds" and arg.startswith("-"):
            out[-1] = f"--speeds={arg}"
        else:
            out.append(arg)
    return out


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump), for ``mjhop`` and ``mjhop-analyse``."""

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE`` on stderr and exit with status 2.

        Parameters
        ----------
        message
            The error message.

        Raises
        ------
        SystemExit
            Always, with status 2.
        """
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The ``mjhop`` parser: subcommands run, render, view, plot, info, replay and batch.

    Returns
    -------
    argparse.ArgumentParser
        The parser; each subcommand sets ``func`` to its ``cmd_*`` function.
    """
    parser = Parser(prog="mjhop", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    run = sub.add_parser("run", help="simulate hops (from the standing drop or on the gait)")
    add_target_args(run)
    add_start_arg(run)
    run.add_argument("--hops", type=int_in(1, MAX_HOPS), default=60, help="strides to simulate")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    add_feedback_arg(run)
    run.add_argument("--out", help="log the run to FILE.mcap (progress on stderr)")
    add_live_args(run)
    add_set_arg(run)
    add_rate_args(run)
    run.add_argument("--flush-every", type=float_in(*FLUSH_EVERY_RANGE), metavar="S",
                     help="with --out: close the open chunk and flush the file every S s "
                          "simulated, then report progress (default 0.5, the recorder's "
                          "FLUSH_EVERY)")  # fmt: skip
    run.set_defaults(func=cmd_run)
    add_render_parser(sub)
    add_view_parser(sub)
    add_plot_parser(sub)
    add_log_parsers(sub)
    return parser


def add_view_parser(sub: argparse._SubParsersAction[Parser]) -> None:
    """``mjhop view [LOG.mcap] [--case|--speed] [--start] [--gains] [--set] [--xml]``.

    Parameters
    ----------
    sub
        The subcommands of the ``mjhop`` parser.
    """
    p = sub.add_parser("view", help="the hopper live in MuJoCo's viewer (or a log played back)")
    p.add_argument("log", nargs="?", help="a run log FILE.mcap to play back (default: live)")
    add_target_args(p)
    add_start_arg(p)
    add_set_arg(p)
    p.add_argument("--slowmo", type=positive_float, default=1.0, metavar="F",
                   help="simulated seconds per wall second (default 1: real time; 0.25: four "
                   "times slower)")  # fmt: skip
    add_feedback_arg(p)
    add_live_args(p)
    p.set_defaults(func=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    """``mjhop view``: the controlled hopper in the passive viewer (keys: see
    :mod:`mjhop.pictures.viewer`), or a log's states played back. Without a display: one line,
    rc 2.

    Parameters
    ----------
    args
        The parsed command line.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    UserError
        If ``--live-port`` is given without ``--live``, or a log is given together with
        ``--case``/``--speed``/``--set`` or with ``--live``.
    NoDisplayError
        If there is no display to open the viewer on (:func:`mjhop.pictures.viewer.check_display`).
    """
    import mujoco

    from mjhop.pictures import viewer

    session: viewer.Session
    if args.live_port is not None and not args.live:
        raise UserError(f"--live-port {args.live_port}: only with --live")
    stack = contextlib.ExitStack()  # the live feed, if any, until the window closes
    if args.log is not None:
        from mjhop.runlog import read_run

        if args.case is not None or args.speed is not None or args.set:
            raise UserError("give either a log FILE.mcap or --case/--speed/--set, not both")
        if args.live or args.feedback is not None:
            raise UserError("--live and --feedback act on a live hopper, not a log played back")
        viewer.check_display()  # before reading a large log
        log = read_run(args.log, allow_incomplete=True)
        model = load_model(log.mjcf, log.run["mjcf"])
        data = mujoco.MjData(model)
        state = log.state
        session = viewer.LogPlayer(model, data, state["time"], state["q"], args.slowmo)
    else:
        v_d = target_speed(args)
        warn_unsupported(v_d)
        viewer.check_display()
        gains, patched = apply_gains(Gains(), args.set), run_mjcf(args)
        model = patch_model(load_model(args.xml), args.set)
        sim = Simulator(gains, v_d, model=model, torque_limits=not args.no_torque_limits)
        if args.feedback is not None:  # the stride feedback acts on the live hopper
            sim.feedback = load_feedback(args.feedback)
        schedule = getattr(args, "schedule", None)
        speed_range = SUPPORTED_SPEEDS
        if schedule is not None:
            sim.schedule = schedule
            speed_range = (schedule.nodes[0], schedule.nodes[-1])
        mjcf = patched if patched is not None or args.xml is None else Path(args.xml).read_bytes()
        feed = stack.enter_context(serve_live(sim, args.live_port, "view")) if args.live else None
        session = viewer.HopperSession(sim, args.start, v_d, mjcf=mjcf,
                                       speed_range=speed_range, slowmo=args.slowmo,
                                       ramp=not args.no_ramp, live=feed)  # fmt: skip
        model, data = sim.model, sim.data
    with stack:  # Ctrl-C ends the loop and closes the window: a normal quit
        viewer.view(session, model, data)
    return 0


def serve_live(sim: Simulator, port: int | None, command: str) -> LiveFeed:
    """The live feed of ``mjhop view --live``, its address announced on stderr.

    Parameters
    ----------
    sim
        The simulator the viewer steps.
    port
        The WebSocket port (None: the default, 0: a free one).
    command
        The subcommand, for the announcement.

    Returns
    -------
    LiveFeed
        The feed, serving (leave it as a context manager to stop the server).
    """
    from mjhop.runlog.recorder import LiveFeed
    from mjhop.runlog.sdk import LIVE_PORT

    feed = LiveFeed(sim, LIVE_PORT if port is None else port)
    announce_live(command, feed.port)
    return feed


def announce_live(command: str, port: int) -> None:
    """Say on stderr where a live stream is served (the first line a client waits for).

    Parameters
    ----------
    command
        The subcommand (``run``, ``view``).
    port
        The port the server listens on.
    """
    from mjhop.runlog.sdk import LIVE_HOST

    print(f"mjhop {command}: serving live on ws://{LIVE_HOST}:{port} (Foxglove: Open connection, "
          "Foxglove WebSocket)", file=sys.stderr, flush=True)  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """The ``mjhop`` command line: parse ``argv``, run the subcommand, and turn a user error into
    one line on stderr.

    Parameters
    ----------
    argv
        The arguments after the program name (None: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: the subcommand's, 2 for a user error (bad file, bad value, no display,
        a numerical blow-up), 130 for Ctrl-C and 143 for SIGTERM.
    """
    args = build_parser().parse_args(glue_negative_values(sys.argv[1:] if argv is None else argv))
    func: Command = args.func
    from mjhop.signals import exit_status, signal_name, terminate_as_interrupt

    try:
        with terminate_as_interrupt():
            merge_gains_file(args)
            return func(args)
    except NoDisplayError as exc:
        print(f"mjhop {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (UserError, ModelError, ValueError, SimulationError, OSError) as exc:
        print(f"mjhop {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: nothing under a final name is partial
        print(f"mjhop {args.command}: {signal_name(exc)}; no output completed", file=sys.stderr)
        return exit_status(exc)


if __name__ == "__main__":
    sys.exit(main())
