"""``mjhop``: command-line front end of the simulator.

``mjhop run`` simulates one of the paper's cases (or any v_d) from the standing drop and prints a
row per stride and a summary, or one JSON object with ``--json`` (keys documented in the README).
A user error (bad file, bad value) prints one line on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence

from mjhop.params import ModelError, get_case, standing_drop
from mjhop.sim import RunResult, SimulationError, Simulator

Command = Callable[[argparse.Namespace], int]


class UserError(Exception):
    """A problem with the user's input: reported in one line, no traceback."""


def finite_float(text: str) -> float:
    """argparse type: a finite float, or an error naming the value."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def add_target_args(p: argparse.ArgumentParser) -> None:
    """--case A|B|C or --speed V, and --xml."""
    target = p.add_mutually_exclusive_group()
    target.add_argument("--case", help="paper case: A (+0.5 m/s), B (0), C (-0.3 m/s)")
    target.add_argument("--speed", type=finite_float, help="target speed v_d in m/s")
    p.add_argument("--xml", help="MJCF file (default: the package's assets/hopper.xml)")


def target_speed(args: argparse.Namespace) -> float:
    """v_d from --speed or --case (default case B)."""
    if args.speed is not None:
        return float(args.speed)
    try:
        return get_case(args.case or "B").v_d
    except ValueError as exc:
        raise UserError(str(exc)) from None


def cmd_run(args: argparse.Namespace) -> int:
    v_d = target_speed(args)
    sim = Simulator(v_d=v_d, xml_path=args.xml)
    sim.reset(standing_drop(sim.params))
    result = sim.run(args.hops)
    if args.json:
        json.dump(result.to_json(), sys.stdout, indent=1)
        print()
    else:
        print_run(result)
    return 0


def print_run(result: RunResult) -> None:
    """A row per stride and the summary."""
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
    print(
        f"fell: {result.fall.reason + f' at t={result.fall.time:.3f} s' if result.fall else 'no'}"
        f"; split stances: {result.split_stances}"
    )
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
    """``mjhop render``: a real-time video of a simulated run (--case/--speed) or a log."""
    from mjhop import render

    out = render.check_output(args.out)
    view = render.View(width=args.width, height=args.height, camera=args.camera)
    if args.log is not None:
        if args.case is not None or args.speed is not None:
            raise UserError("give either a log FILE.mcap or --case/--speed, not both")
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
    """``mjhop plot``: time series of a logged run."""
    from mjhop.runplot import plot_run

    path, series = plot_run(args.log, args.out, args.allow_incomplete)
    print(f"wrote {path}: {len(series['t'])} samples, {len(series['stride_t'])} strides")
    return 0


def add_render_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``mjhop render [FILE.mcap] [--case A | --speed V] --out FILE.mp4|FILE.gif``."""
    p = sub.add_parser("render", help="render a video (.mp4 or .gif) of hops or of a log")
    p.add_argument("log", nargs="?", help="a run log FILE.mcap (else simulate --case/--speed)")
    add_target_args(p)
    p.add_argument("--hops", type=positive_int, default=5, help="strides to show (default 5)")
    p.add_argument("--out", required=True, help="output video, .mp4 or .gif")
    p.add_argument(
        "--start",
        choices=("gait", "drop"),
        default="gait",
        help="start on the periodic gait (default) or from the standing drop",
    )
    p.add_argument(
        "--settle",
        type=positive_int,
        default=None,
        help="settle this many hops from the standing drop (ignore orbits.json)",
    )
    p.add_argument(
        "--fps",
        type=finite_float,
        default=None,
        help="frames per (simulated and played) second; default 30 mp4, 25 gif",
    )
    p.add_argument("--width", type=positive_int, default=640, help="frame width (px)")
    p.add_argument("--height", type=positive_int, default=480, help="frame height (px)")
    p.add_argument(
        "--camera",
        choices=("follow", "track"),
        default="follow",
        help="follow: side view following G; track: the MJCF trackcom camera",
    )
    p.add_argument("--frames", type=positive_int, default=None, help="stop after N frames")
    p.add_argument(
        "--allow-incomplete", action="store_true", help="render what is readable of a truncated log"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_render)


def add_plot_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``mjhop plot FILE.mcap [--out FILE.png]``."""
    p = sub.add_parser("plot", help="plot the time series of a run log")
    p.add_argument("log", help="a run log FILE.mcap")
    p.add_argument("--out", help="output image (.png, .pdf, .svg); default FILE.png")
    p.add_argument(
        "--allow-incomplete", action="store_true", help="plot what is readable of a truncated log"
    )
    p.set_defaults(func=cmd_plot)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mjhop", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate hops from the standing drop")
    add_target_args(run)
    run.add_argument("--hops", type=positive_int, default=60, help="strides to simulate")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.set_defaults(func=cmd_run)
    add_render_parser(sub)
    add_plot_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    func: Command = args.func
    try:
        return func(args)
    except (UserError, ModelError, ValueError, SimulationError, OSError) as exc:
        print(f"mjhop {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
