"""``mjhop-analyse floquet``: the orbit, DP and labelled multipliers of one or both models
(eq. 28)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from mjhop.analysis.cli._shared import (
    MODELS,
    Subparsers,
    add_case_or_speed,
    add_feedback_arg,
    feedback_of,
    model_names,
    target_v_d,
)
from mjhop.analysis.continuation.branches import orbit_at
from mjhop.analysis.continuation.family import Setting, build_map
from mjhop.analysis.floquet.compare import ModelResult, compare, solve
from mjhop.analysis.floquet.monodromy import monodromy
from mjhop.analysis.floquet.multipliers import Floquet, analyse, match
from mjhop.analysis.floquet.orbit import NoOrbitError, Orbit
from mjhop.analysis.maps.poincare import CONTACT_COORDS, PoincareMap
from mjhop.cli import add_set_arg, workers_count
from mjhop.params import ModelError


def _orbit_summary(orbit: Orbit) -> dict[str, Any]:
    info = orbit.info
    return {
        "period": info.period,
        "flight_time": info.flight_time,
        "stance_time": info.stance_time,
        "toe_apex": info.toe_apex,
        "mean_speed": info.speed,
        "residual": orbit.residual,
        "newton_steps": orbit.newton_steps,
        "settle_hops": orbit.settle_hops,
        "required_friction": info.required_friction,
    }


def _verdicts(fl: Floquet) -> dict[str, Any]:
    return {
        "max_internal_abs": fl.max_internal_abs,
        "internal_stable": fl.internal_stable,
        "orbit_stable": fl.orbit_stable,
    }


def analyse_model(
    pmap: PoincareMap, workers: int | None = None, x0: Any = None
) -> tuple[dict[str, Any], ModelResult]:
    """Orbit, multipliers by the map's best method (and by finite differences beside them where
    that is another method), verdicts; the report and the result it came from.

    Parameters
    ----------
    pmap
        The model's Poincare map.
    workers
        Processes for the finite differences (None: this process).
    x0
        Newton's start, x_hat (13,); None, or no orbit found from it: from the standing drop,
        then the gait table (:func:`~mjhop.analysis.floquet.orbit.periodic_orbit`).

    Returns
    -------
    report : dict
        The orbit summary, the method, the multipliers (and their finite-difference twins,
        matched in order), the verdicts (eq. 28) and the wall time (s); JSON-ready.
    result : ModelResult
        The orbit, monodromy and Floquet analysis the report came from.
    """
    result = solve(pmap, x0, workers=workers, retry=True)
    fl, method = result.floquet, result.mono.method
    start = time.perf_counter()
    fl_fd = fl if method == "fd" else analyse(monodromy(pmap, result.orbit, "fd", workers))
    order, difference = match(fl.multipliers, fl_fd.multipliers)
    report = {
        **_orbit_summary(result.orbit),
        "method": method,
        "multipliers": [m.as_dict() for m in fl.multipliers],
        "fd_multipliers": [fl_fd.multipliers[j].as_dict() for j in order],
        "fd_vs_saltation": None if method == "fd" else difference,
        **_verdicts(fl),
        "seconds": result.seconds + time.perf_counter() - start,
    }
    return report, result


def _print_model(name: str, r: dict[str, Any]) -> None:
    print(f"model {name}")
    print(
        f"  orbit: period {r['period']:.6f} s (flight {r['flight_time']:.6f} s, stance "
        f"{r['stance_time']:.6f} s), tiptoe apex {1e3 * r['toe_apex']:.3f} mm, mean speed "
        f"{r['mean_speed']:+.6f} m/s"
    )
    friction = r["required_friction"]
    print(
        f"  Newton residual {r['residual']:.2e} ({r['newton_steps']} steps after "
        f"{r['settle_hops']} settling hops)"
        + ("" if friction is None else f", required friction {friction:.3f}")
    )
    print(
        f"  {'mu (' + r['method'] + ')':>26} {'|mu|':>9} {'|dmu/dP_s|':>10}  {'label':<12}"
        f"{'mu (finite differences)':>26} {'|diff|':>9}"
    )
    for m, f in zip(r["multipliers"], r["fd_multipliers"], strict=True):
        diff = abs(complex(m["re"], m["im"]) - complex(f["re"], f["im"]))
        print(
            f"  {m['re']:+12.8f} {m['im']:+12.8f}j {m['abs']:9.6f} {m['dmu_dPsigma']:10.5f}  "
            f"{m['label']:<12}{f['re']:+12.8f} {f['im']:+12.8f}j {diff:9.2e}"
        )
    if r["fd_vs_saltation"] is not None:
        print(f"  largest |mu_saltation - mu_fd|: {r['fd_vs_saltation']:.2e}")
    yes = {True: "yes", False: "NO"}
    print(
        f"  internal_stable: {yes[r['internal_stable']]} (max internal |mu| "
        f"{r['max_internal_abs']:.6f}); orbit_stable: {yes[r['orbit_stable']]}"
    )
    print(f"  {r['seconds']:.2f} s")


def cmd_floquet(args: argparse.Namespace) -> int:
    """Run ``floquet``: the report of every chosen model, or one error line.

    Parameters
    ----------
    args
        The parsed command line of ``floquet``.

    Returns
    -------
    int
        The exit status: 0, or 1 if a model has no periodic orbit or its MJCF is missing or
        malformed (one line on stderr).
    """
    v_d = target_v_d(args)
    setting = Setting(v_d, args.set)
    models: dict[str, dict[str, Any]] = {}
    results: dict[str, ModelResult] = {}
    x0 = None
    fb = feedback_of(args)
    try:
        for name in model_names(args.model):
            if args.set:  # by continuation from the nearest known orbit, not from the drop
                x0 = orbit_at(name, setting, args.workers)[0]
            if fb is not None and x0 is None:  # the closed loop's orbit: from the file's x_hat*
                x0 = fb.at(v_d)[1].copy()
                if name == "reference":
                    x0[list(CONTACT_COORDS)] = 0.0
            pmap = build_map(name, setting, fb)
            models[name], results[name] = analyse_model(pmap, args.workers, x0)
            if fb is not None:  # the labels mean little in a closed loop: the worst one
                models[name]["max_nontrivial_abs"] = results[name].floquet.max_nontrivial_abs
            x0 = results[name].orbit.x_hat
    except (NoOrbitError, ModelError) as exc:
        print(f"mjhop-analyse floquet: error: {exc}", file=sys.stderr)
        return 1
    doc: dict[str, Any] = {"v_d": v_d, "parameters": setting.as_dict()}
    if fb is not None:
        doc["feedback"] = args.feedback
    if len(results) == 2:
        cmp = compare(results["mujoco"], results["reference"])
        doc["max_nontrivial_diff"] = cmp.max_nontrivial_diff
        doc["orbit_diff"] = cmp.orbit_diff
        doc["matched"] = [
            {"mujoco": a.as_dict(), "reference": b.as_dict(), "diff": abs(a.mu - b.mu)}
            for a, b in cmp.pairs
        ]
    doc["models"] = models
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    case = "" if args.case is None else f" (case {args.case})"
    print(f"Floquet analysis at v_d = {v_d:+g} m/s{case}")
    for name, report in models.items():
        _print_model(name, report)
    if "matched" in doc:
        _print_matched(doc)
    return 0


def _print_matched(doc: dict[str, Any]) -> None:
    print("MuJoCo vs reference, nontrivial multipliers matched one to one:")
    for row in doc["matched"]:
        a, b = row["mujoco"], row["reference"]
        print(
            f"  {a['re']:+.6f} {a['im']:+.6f}j  {b['re']:+.6f} {b['im']:+.6f}j  "
            f"|diff| {row['diff']:.2e}  ({b['label']})"
        )
    print(f"  max_nontrivial_diff: {doc['max_nontrivial_diff']:.2e}")
    diffs = ", ".join(f"{k} {v:+.2e}" for k, v in doc["orbit_diff"].items())
    print(f"  orbit differences (MuJoCo - reference): {diffs}")


def add_floquet(sub: Subparsers) -> None:
    """Register ``floquet``.

    Parameters
    ----------
    sub
        The ``mjhop-analyse`` subparsers; gains ``floquet``, whose ``func`` is its command.
    """
    fl = sub.add_parser("floquet", help="periodic orbit and labelled Floquet multipliers")
    add_case_or_speed(fl, required=True, case_help="the paper's case (Sec. 4)")
    fl.add_argument(
        "--model", choices=[*sorted(MODELS), "both"], default="both", help="model (default both)"
    )
    fl.add_argument("--json", action="store_true", help="print one JSON object")
    add_feedback_arg(fl)
    fl.add_argument("--workers", type=workers_count, help="processes for finite differences")
    add_set_arg(fl)
    fl.set_defaults(func=cmd_floquet)
