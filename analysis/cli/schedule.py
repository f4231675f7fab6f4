"""``schedule``: a gain schedule in v_d with E0 following the forward kinetic energy, its orbits
continued along it, their physical limits and MuJoCo (:mod:`mjhop.analysis.design.schedule`)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from mjhop.analysis.cli._shared import Subparsers, add_quiet, progress_bar, speeds_arg
from mjhop.analysis.design.schedule import (
    energy_schedule,
    mass,
    schedule_orbits,
    verify_schedule,
)
from mjhop.analysis.figures.paper import check_figure_path
from mjhop.analysis.figures.schedule import schedule_figure
from mjhop.cli import finite_float, gains_file, workers_count
from mjhop.files import check_output
from mjhop.params import Gains, SettingError
from mjhop.schedule import GainSchedule


def add_schedule(sub: Subparsers) -> None:
    """``mjhop-analyse schedule``: build the schedule, its orbits, their limits, MuJoCo.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``schedule``, whose ``func`` is its command.
    """
    p = sub.add_parser("schedule", help="a gain schedule in v_d with E0 following m v_d^2 / 2")
    p.add_argument(
        "--base",
        type=gains_file,
        default=Gains(),
        metavar="FILE",
        help="the gains file of the inner set (default: the paper's gains)",
    )
    p.add_argument(
        "--inner",
        type=finite_float,
        default=0.65,
        help="the base set holds for |v_d| <= this (m/s; default 0.65)",
    )
    p.add_argument(
        "--nodes",
        type=speeds_arg,
        default=[],
        help="the outer nodes (m/s): LOW:HIGH:N or V1,V2,... (use --nodes=...)",
    )
    p.add_argument(
        "--extra-energy",
        type=finite_float,
        default=10.0,
        help="dE: the hop's energy above the base's at --inner, J (default 10)",
    )
    p.add_argument(
        "--check",
        type=speeds_arg,
        help="speeds of the orbits to compute, limit and verify on MuJoCo (without it: no "
        "run, only --png of the --compare runs)",
    )
    p.add_argument(
        "--plain",
        action="store_true",
        help="no E0 rule: the base set at every speed (its own range, for comparison)",
    )
    p.add_argument("--label", default="schedule", help="this run's name in --png")
    p.add_argument("--no-mujoco", action="store_true", help="reference model only")
    p.add_argument(
        "--compare",
        nargs="*",
        default=[],
        metavar="JSON",
        help="earlier runs' --json output drawn beside this one in --png",
    )
    p.add_argument("--png", help="image: worst nontrivial |mu| against v_d, both models")
    p.add_argument("--workers", type=workers_count, help="processes for finite differences")
    p.add_argument("--out", help="write the schedule file (JSON) here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_quiet(p)
    p.set_defaults(func=cmd_schedule)  # fmt: skip


def cmd_schedule(args: argparse.Namespace) -> int:
    """Run ``schedule``: the schedule, its orbits (reference), MuJoCo; write and print.

    Parameters
    ----------
    args
        The parsed command line of ``schedule``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If ``--out`` is not a writable ``.json`` file, ``--base`` is a gain schedule rather
        than one gain set, or ``--check`` is missing without both ``--png`` and ``--compare``.
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.out:
        check_output(args.out, (".json",), SettingError, "gains file")
    if args.png:
        check_figure_path(args.png)
    if not isinstance(args.base, Gains):
        raise SettingError("--base must be a gains file of one gain set (version 1)")
    compare = [json.loads(Path(f).read_text()) for f in args.compare]
    if args.check is None:
        if not (args.png and compare):
            raise SettingError("without --check, give --png and the --compare runs to draw")
        schedule_figure(compare, args.png)
        return 0
    t0 = time.perf_counter()
    if args.plain:
        lo, hi = min(-args.inner, *args.nodes), max(args.inner, *args.nodes)
        schedule = GainSchedule((lo, hi), (args.base, args.base))
    else:
        schedule = energy_schedule(args.base, args.inner, args.nodes, args.extra_energy)
    wanted = len({float(v) for v in args.check} | {0.0})
    with progress_bar(args, wanted, "schedule: orbits") as bar:
        points, ends = schedule_orbits(schedule, args.check, lambda v: bar.update())
    if not args.no_mujoco:
        with progress_bar(args, len(points), "schedule: MuJoCo") as bar:
            points = verify_schedule(points, args.workers, lambda v: bar.update())
    doc = {
        "label": args.label,
        "plain": args.plain,
        "base": args.base.as_dict(),
        "inner": args.inner,
        "extra_energy": args.extra_energy,
        "mass": mass(),
        "nodes": list(schedule.nodes),
        "points": [p.as_dict() for p in points],
        "ends": ends,
        "seconds": time.perf_counter() - t0,
    }
    if args.out:
        schedule.write(args.out, note={k: v for k, v in doc.items() if k != "points"})
    if args.png:
        schedule_figure([*compare, doc], args.png)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        _print(doc)
    return 0


def _print(doc: dict[str, Any]) -> None:
    print(
        f"schedule: base set for |v_d| <= {doc['inner']:g} m/s, outside E0 = E0_base + "
        f"{doc['extra_energy']:g} J + m (v^2 - {doc['inner']:g}^2) / 2, m = {doc['mass']:g} kg"
    )
    print("    v_d      E0  ref worst  MJ worst  friction  |M_B|  |M_D|  flight s  lambda_z N")
    for r in doc["points"]:
        lim, mj = r["limits"], r["mujoco_worst"]
        print(f"  {r['v_d']:+.3f} {r['E0']:7.2f} {r['reference_worst']:10.4f} "
              f"{'-' if mj is None else f'{mj:.4f}':>9} {lim['required_friction']:9.3f} "
              f"{lim['peak_torques'][0]:6.0f} {lim['peak_torques'][2]:6.0f} "
              f"{lim['flight_time']:9.4f} {lim['lambda_z_after_impact']:11.0f}")  # fmt: skip
    for end in doc["ends"]:
        print(f"  end: {end}")
