"""``mjhop-analyse sweep``: orbits and verdicts over a range of speeds, and the stable
range's edges (:mod:`mjhop.analysis.floquet.sweep`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from mjhop.analysis.cli._shared import (
    MODELS,
    Subparsers,
    add_feedback_arg,
    add_quiet,
    feedback_of,
    model_names,
    progress_bar,
    speeds_arg,
)
from mjhop.analysis.continuation.branches import orbit_at
from mjhop.analysis.continuation.family import Setting, build_map
from mjhop.analysis.figures.paper import check_figure_path, stability_diagram
from mjhop.analysis.floquet.sweep import stable_range, sweep
from mjhop.analysis.maps.poincare import PoincareMap
from mjhop.cli import add_set_arg, float_in, workers_count
from mjhop.pool import Workers, executor


def _sweep_model(name: str, args: argparse.Namespace, workers: Workers) -> dict[str, Any]:
    """One model's sweep with a progress bar, and its stable range."""

    fb = feedback_of(args)

    def map_at(v: float) -> PoincareMap:
        return build_map(name, Setting(v, args.set), fb)

    x_start = None
    if args.set:  # the first orbit by continuation from the nearest known one
        v0 = min((float(v) for v in args.speeds), key=abs)
        x_start = orbit_at(name, Setting(v0, args.set), workers)[0]
    desc = f"sweep {name}"
    with progress_bar(args, len(args.speeds), desc) as bar:
        rows, orbits = sweep(map_at, args.speeds, workers, lambda _: bar.update(), x_start)
    edges = stable_range(map_at, rows, orbits, args.edge_tol, workers)
    return {
        "rows": [r.as_dict() for r in rows],
        "stable_range": None if edges is None else list(edges),
    }


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run ``sweep``: rows per model, the stable range, optional JSON/PNG.

    Parameters
    ----------
    args
        The parsed command line of ``sweep``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    FigureError
        If ``--png`` is of an unsupported type or cannot be written (checked before the run).
    """
    if args.png:
        check_figure_path(args.png)
    if args.scheduler is None:
        models = {name: _sweep_model(name, args, args.workers) for name in model_names(args.model)}
    else:  # every finite-difference stride on the cluster
        with executor(None, args.scheduler) as pool:
            models = {name: _sweep_model(name, args, pool) for name in model_names(args.model)}
    parameters = {k: v for k, v in Setting(0.0, args.set).as_dict().items() if k != "v_d"}
    doc = {"parameters": parameters, "models": models}
    if args.png:
        stability_diagram({k: v["rows"] for k, v in models.items()}, args.png)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        for name, model in models.items():
            _print_sweep(name, model)
    return 0


def _print_sweep(name: str, model: dict[str, Any]) -> None:
    yes = {True: "yes", False: "no"}
    print(f"model {name}")
    head = ("v_d", "T [s]", "apex [mm]", "max|mu| int", "|mu| ctrl", "internal", "orbit")
    print("  " + " ".join(f"{h:>11}" for h in head))
    for r in model["rows"]:
        if r["error"]:
            print(f"  {r['v_d']:+11.3f}  no orbit: {r['error']}")
            continue
        cells = (
            f"{r['v_d']:+11.3f}",
            f"{r['period']:11.5f}",
            f"{1e3 * r['toe_apex']:11.3f}",
            f"{r['max_internal_abs']:11.5f}",
            f"{r['controlled_abs']:11.5f}",
            f"{yes[r['internal_stable']]:>11}",
            f"{yes[r['orbit_stable']]:>11}",
        )
        print("  " + " ".join(cells))
    edges = model["stable_range"]
    if edges is None:
        print("  stable range: none")
    else:
        print(f"  stable range: {edges[0]:+.3f} .. {edges[1]:+.3f} m/s")


def add_sweep(sub: Subparsers) -> None:
    """Register ``sweep``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``sweep``, whose ``func`` is its command.
    """
    sw = sub.add_parser("sweep", help="orbits and verdicts over a range of speeds")
    sw.add_argument(
        "--speeds",
        type=speeds_arg,
        required=True,
        help="LOW:HIGH:N or V1,V2,... (m/s; mjhop.speeds)",
    )
    sw.add_argument("--model", choices=[*sorted(MODELS), "both"], default="mujoco")
    sw.add_argument("--png", help="stability diagram image")
    sw.add_argument("--json", action="store_true", help="print one JSON object")
    sw.add_argument(
        "--edge-tol", type=float_in(1e-9, 1.0), default=0.02, help="edge bisection tolerance"
    )
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=workers_count, help="processes for finite differences")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a Dask scheduler (tcp://host:port) for them")  # fmt: skip
    add_quiet(sw)
    add_feedback_arg(sw)
    add_set_arg(sw)
    sw.set_defaults(func=cmd_sweep)
