"""``mjhop-analyse``: the stability analyser's command line.

``mjhop-analyse floquet --case A|B|C | --speed V [--model mujoco|reference|both] [--json]``
finds the relative periodic orbit (Newton shooting), DP by the model's best method (the
reference model: variational equations and saltation matrices, eqs. 26-27, with the
finite-difference DP beside it; MuJoCo: finite differences of the event-located simulator) and
the labelled Floquet multipliers with the two verdicts (eq. 28). With ``both`` (the default) the
two models are matched multiplier by multiplier (``max_nontrivial_diff``, orbit differences).

``sweep --speeds LOW:HIGH:N`` scans v_d (orbits continued from speed to speed) and locates the
stable range's edges by bisection; ``converge`` is the soft-to-rigid cross-check ladder;
``orbits --write`` writes the gait table ``assets/orbits.json``; ``figure ...`` is
:mod:`analysis.figures`.

A user error (bad argument, a speed without a periodic orbit) prints one line on stderr and
exits with status 2 (argument) or 1 (no orbit). Ctrl-C stops the worker processes and writes no
output file (every file is written under a temporary name and renamed when complete).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from analysis.compare import ModelResult, compare, solve
from analysis.figures import add_figure_parser
from analysis.floquet import Floquet, analyse, match
from analysis.monodromy import monodromy
from analysis.mujoco_map import MuJoCoMap
from analysis.orbit import NoOrbitError, Orbit
from analysis.poincare import PoincareMap
from analysis.reference import ReferenceModel
from mjhop.params import Gains, ModelError, get_case

#: The models ``--model`` offers: name -> builder (v_d, gains) -> PoincareMap.
MODELS: dict[str, Callable[[float, Gains], PoincareMap]] = {
    "reference": lambda v_d, gains: ReferenceModel.load(v_d, gains),
    "mujoco": lambda v_d, gains: MuJoCoMap(gains, v_d),
}
#: ``--model both``: solved in this order (MuJoCo's Newton starts on the reference orbit).
BOTH = ("reference", "mujoco")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1: {value}")
    return value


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
    that is another method), verdicts; the report and the result it came from."""
    result = solve(pmap, x0, workers=workers)
    fl, method = result.floquet, result.mono.method
    start = time.perf_counter()
    fl_fd = fl if method == "fd" else analyse(monodromy(pmap, result.orbit, "fd", workers))
    order, difference = match(fl, fl_fd)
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


def _model_names(choice: str) -> tuple[str, ...]:
    return BOTH if choice == "both" else (choice,)


def cmd_floquet(args: argparse.Namespace) -> int:
    """Run ``floquet``: the report of every chosen model, or one error line."""
    v_d = args.speed if args.case is None else get_case(args.case).v_d
    models: dict[str, dict[str, Any]] = {}
    results: dict[str, ModelResult] = {}
    x0 = None
    try:
        for name in _model_names(args.model):
            models[name], results[name] = analyse_model(
                MODELS[name](v_d, Gains()), args.workers, x0
            )
            x0 = results[name].orbit.x_hat
    except (NoOrbitError, ModelError) as exc:
        print(f"mjhop-analyse floquet: error: {exc}", file=sys.stderr)
        return 1
    doc: dict[str, Any] = {"v_d": v_d}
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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjhop-analyse", description="Stability analysis of the hopper.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    fl = sub.add_parser("floquet", help="periodic orbit and labelled Floquet multipliers")
    speed = fl.add_mutually_exclusive_group(required=True)
    speed.add_argument("--case", choices=("A", "B", "C"), help="the paper's case (Sec. 4)")
    speed.add_argument("--speed", type=_finite, help="target speed v_d in m/s")
    fl.add_argument(
        "--model", choices=[*sorted(MODELS), "both"], default="both", help="model (default both)"
    )
    fl.add_argument("--json", action="store_true", help="print one JSON object")
    fl.add_argument("--workers", type=_positive_int, help="processes for finite differences")
    fl.set_defaults(func=cmd_floquet)
    add_figure_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``mjhop-analyse``."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
