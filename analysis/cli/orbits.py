"""``mjhop-analyse orbits``: the gait table over the supported speed range (``--write``:
``assets/orbits.json``)."""

from __future__ import annotations

import argparse
import json

from mjhop.analysis.cli._shared import Subparsers, gains_only
from mjhop.analysis.floquet.gait_table import gait_table
from mjhop.cli import add_set_arg, workers_count
from mjhop.gait import ORBITS_JSON
from mjhop.params import Gains, apply_gains


def cmd_orbits(args: argparse.Namespace) -> int:
    """Run ``orbits``: the gait table; written to assets/orbits.json with ``--write``.

    Parameters
    ----------
    args
        The parsed command line of ``orbits``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    SettingError
        If ``--set`` names a spring parameter (the gait table records gains only).
    """
    gains_only(args, "orbits", "the gait table records gains, not springs")
    table = gait_table(gains=apply_gains(Gains(), args.set), workers=args.workers)
    if args.write:
        table.write(args.out)
        span = f"{table.v_d[0]:+.2f} .. {table.v_d[-1]:+.2f} m/s"
        print(f"wrote {len(table.v_d)} orbits ({span}) to {args.out}")
    else:
        print(json.dumps(table.to_json(), indent=1))
    return 0


def add_orbits(sub: Subparsers) -> None:
    """Register ``orbits``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``orbits``, whose ``func`` is its command.
    """
    ob = sub.add_parser("orbits", help="the gait table over the supported speed range")
    ob.add_argument("--write", action="store_true", help="write it (default: print the JSON)")
    ob.add_argument("--out", default=str(ORBITS_JSON), help="where --write writes")
    ob.add_argument("--workers", type=workers_count, help="processes for finite differences")
    add_set_arg(ob)
    ob.set_defaults(func=cmd_orbits)
