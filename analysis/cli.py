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

``continue --param NAME --from A --to B`` follows the gait in one parameter by pseudo-arclength
continuation (:mod:`analysis.gait_continuation`), locating and naming its bifurcations and
branch ends; ``chart --x NAME:LO:HI:N --y NAME:LO:HI:N`` is the two-parameter stability chart
(:mod:`analysis.chart`). Every command takes ``--set NAME=VALUE`` (a gain or a spring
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
import contextlib
import json
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any, NoReturn

from tqdm import tqdm

from analysis import robustness, robustness_figures, schedule_design, step_response
from analysis.branch_figures import branch_diagram, stability_chart
from analysis.chart import Axis, chart, parse_axis
from analysis.compare import ModelResult, compare, solve
from analysis.converge import ladder
from analysis.design import OBJECTIVES
from analysis.figures import (
    FigureError,
    add_figure_parser,
    check_figure_path,
    convergence_plot,
    stability_diagram,
)
from analysis.floquet import Floquet, analyse, match
from analysis.gait_continuation import Request, default_settings, orbit_at, run_requests
from analysis.gait_family import MODEL_NAMES, PARAMETERS, Setting, build_map
from analysis.gait_table import gait_table
from analysis.monodromy import monodromy, strides_on
from analysis.orbit import NoOrbitError, Orbit
from analysis.poincare import PoincareMap
from analysis.robustness_figures import robustness_figure, step_response_figure
from analysis.step_response import step_responses
from analysis.sweep import stable_range, sweep
from mjhop.cli import add_set_arg, finite_float, gains_file, merge_gains_file, positive_int
from mjhop.files import check_output, write_text
from mjhop.gait import ORBITS_JSON
from mjhop.params import Gains, ModelError, SettingError, apply_gains, get_case, spring_settings
from mjhop.speeds import parse_speeds

#: The models ``--model`` offers.
MODELS = MODEL_NAMES
#: ``--model both``: solved in this order (MuJoCo's Newton starts on the reference orbit).
BOTH = ("reference", "mujoco")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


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


def _model_names(choice: str) -> tuple[str, ...]:
    return BOTH if choice == "both" else (choice,)


def cmd_floquet(args: argparse.Namespace) -> int:
    """Run ``floquet``: the report of every chosen model, or one error line."""
    v_d = args.speed if args.case is None else get_case(args.case).v_d
    setting = Setting(v_d, args.set)
    models: dict[str, dict[str, Any]] = {}
    results: dict[str, ModelResult] = {}
    x0 = None
    try:
        for name in _model_names(args.model):
            if args.set:  # by continuation from the nearest known orbit, not from the drop
                x0 = orbit_at(name, setting, args.workers)[0]
            models[name], results[name] = analyse_model(build_map(name, setting), args.workers, x0)
            x0 = results[name].orbit.x_hat
    except (NoOrbitError, ModelError) as exc:
        print(f"mjhop-analyse floquet: error: {exc}", file=sys.stderr)
        return 1
    doc: dict[str, Any] = {"v_d": v_d, "parameters": setting.as_dict()}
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


def _write_json(path: str, doc: Any) -> None:
    write_text(path, json.dumps(doc, indent=2) + "\n")


def _speeds(text: str) -> list[float]:
    try:
        return parse_speeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _sweep_model(name: str, args: argparse.Namespace) -> dict[str, Any]:
    """One model's sweep with a progress bar, and its stable range."""

    def map_at(v: float) -> PoincareMap:
        return build_map(name, Setting(v, args.set))

    x_start = None
    if args.set:  # the first orbit by continuation from the nearest known one
        v0 = min((float(v) for v in args.speeds), key=abs)
        x_start = orbit_at(name, Setting(v0, args.set), args.workers)[0]
    desc = f"sweep {name}"
    with tqdm(total=len(args.speeds), desc=desc, file=sys.stderr, disable=args.quiet) as bar:
        rows, orbits = sweep(map_at, args.speeds, args.workers, lambda _: bar.update(), x_start)
    edges = stable_range(map_at, rows, orbits, args.edge_tol, args.workers)
    return {
        "rows": [r.as_dict() for r in rows],
        "stable_range": None if edges is None else list(edges),
    }


@contextlib.contextmanager
def _strides_on(scheduler: str | None) -> Iterator[None]:
    """The finite-difference strides on the Dask scheduler, if one is given."""
    if scheduler is None:
        yield
        return
    from mjhop.batch import executor

    with executor(None, scheduler) as pool, strides_on(pool):
        yield


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run ``sweep``: rows per model, the stable range, optional JSON/PNG."""
    if args.png:
        check_figure_path(args.png)
    with _strides_on(args.scheduler):
        models = {name: _sweep_model(name, args) for name in _model_names(args.model)}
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


def cmd_converge(args: argparse.Namespace) -> int:
    """Run ``converge``: the soft-to-rigid ladder at one speed."""
    if args.png:
        check_figure_path(args.png)
    v_d = args.speed if args.speed is not None else get_case(args.case).v_d
    _gains_only(args, "converge", "the ideal-contact rung does not patch springs")
    setting = Setting(v_d, args.set)
    x0 = orbit_at("reference", setting, args.workers)[0] if args.set else None
    rungs = ladder(v_d, apply_gains(Gains(), args.set), workers=args.workers, x0=x0)
    rows = [r.as_dict() for r in rungs]
    if args.png:
        convergence_plot(rows, args.png)
    if args.json:
        print(json.dumps({"v_d": v_d, "parameters": setting.as_dict(), "rungs": rows}, indent=2))
        return 0
    print(f"cross-check ladder at v_d = {v_d:+g} m/s (differences from the reference model)")
    head = ("k [1/s^2]", "b [1/s]", "dt [s]", "r [m]", "max|dmu|", "dT [s]", "dK_v [m]", "wall [s]")
    print(f"  {'rung':<14} " + " ".join(f"{h:>10}" for h in head))
    for r in rungs:
        cells = [_num(r.stiffness), _num(r.damping), _num(r.dt), _num(r.radius)]
        cells += [_num(r.max_nontrivial_diff), _num(r.orbit_diff["period"])]
        cells += [_num(r.orbit_diff["K_v"]), f"{r.wall:10.1f}"]
        print(f"  {r.rung:<14} " + " ".join(f"{c:>10}" for c in cells))
    return 0


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.2e}"


def cmd_orbits(args: argparse.Namespace) -> int:
    """Run ``orbits``: the gait table; written to assets/orbits.json with ``--write``."""
    _gains_only(args, "orbits", "the gait table records gains, not springs")
    table = gait_table(gains=apply_gains(Gains(), args.set), workers=args.workers)
    if args.write:
        table.write(args.out)
        span = f"{table.v_d[0]:+.2f} .. {table.v_d[-1]:+.2f} m/s"
        print(f"wrote {len(table.v_d)} orbits ({span}) to {args.out}")
    else:
        print(json.dumps(table.to_json(), indent=1))
    return 0


def cmd_continue(args: argparse.Namespace) -> int:
    """Run ``continue``: a branch per model and target, bifurcations, ends; JSON/PNG."""
    if args.png:
        check_figure_path(args.png)
    v_d = args.speed if args.case is None else get_case(args.case).v_d
    if args.param in args.set:
        raise SettingError(f"--param {args.param} is also given in --set; give it once")
    reqs = [
        Request(
            model,
            args.param,
            args.p_from,
            p_to,
            Setting(v_d, args.set),
            default_settings(args.p_from, p_to, args.p_tol),
            switch=not args.no_switch,
            stop_at_friction=args.stop_at_friction,
            schedule=getattr(args, "schedule", None) if args.param == "v_d" else None,
        )
        for model in _model_names(args.model)
        for p_to in args.p_to
    ]
    reports = run_requests(reqs, args.workers, args.scheduler)
    for rep in reports:
        if rep["error"]:
            print(f"mjhop-analyse continue: error: {rep['model']} model: {rep['error']}",
                  file=sys.stderr)  # fmt: skip
            return 1
    if args.png:
        branch_diagram(reports, args.png)
    doc = {"param": args.param, "from": args.p_from, "to": args.p_to, "runs": reports}
    if args.model == "both":
        doc["model_differences"] = _first_bifurcations(reports)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        for rep in reports:
            _print_continuation(rep)
        for row in doc.get("model_differences", []):
            print(f"to {row['to']:+g}: first bifurcation {row['reference']} (reference) vs "
                  f"{row['mujoco']} (MuJoCo): difference {row['difference']}")  # fmt: skip
    return 0


def _first_bifurcations(reports: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per target, the first bifurcation of each model's period-1 branch and their distance
    in the parameter (None where a model has none)."""
    rows = []
    for p_to in sorted({r["to"] for r in reports}):
        first: dict[str, Any] = {}
        for rep in reports:
            if rep["to"] == p_to:
                bifs = [b for b in rep["branches"][0]["bifurcations"] if b["multiplier"]]
                first[rep["model"]] = (bifs[0]["name"], bifs[0]["p"]) if bifs else None
        ref, mj = first.get("reference"), first.get("mujoco")
        diff = abs(ref[1] - mj[1]) if ref and mj and ref[0] == mj[0] else None
        rows.append({"to": p_to, "reference": ref, "mujoco": mj, "difference": diff})
    return rows


def _print_continuation(rep: dict[str, Any]) -> None:
    yes = {True: "yes", False: "no"}
    print(f"model {rep['model']}: {rep['param']} from {rep['from']:g} to {rep['to']:g} "
          f"({rep['seconds']:.1f} s)")  # fmt: skip
    for br in rep["branches"]:
        print(f"  period-{br['period_strides']} branch ({len(br['points'])} points)")
        head = ("p", "T [s]", "apex [mm]", "th1", "K_v [m]", "max|mu|", "max|mu| int", "stable")
        print("    " + " ".join(f"{h:>11}" for h in head))
        for pt in br["points"]:
            x = pt["x_hat"]
            cells = (
                f"{pt['p']:+11.6g}",
                f"{pt['period']:11.5f}",
                f"{1e3 * pt['toe_apex']:11.3f}",
                f"{x[2]:11.5f}",
                f"{x[12]:+11.5f}",
                f"{pt['max_abs']:11.5f}",
                f"{pt['max_internal_abs']:11.5f}",
                f"{yes[pt['orbit_stable']]:>11}",
            )
            print("    " + " ".join(cells))
        for bif in br["bifurcations"]:
            lo, hi = sorted(bif["bracket"])
            where = f"p = {bif['p']:.7g} (bracket {lo:.9g} .. {hi:.9g})"
            mu = bif["multiplier"]
            if mu is None:
                print(f"    event: {bif['name']} reaches 0 at {where}")
            else:
                print(f"    {bif['name']} at {where}: mu = {mu['re']:+.6f} {mu['im']:+.6f}i, "
                      f"|mu| = {mu['abs']:.6f}")  # fmt: skip
        print(f"    branch ends: {br['end']}")


def cmd_chart(args: argparse.Namespace) -> int:
    """Run ``chart``: boundary curves by continuation in y at each x, the max |mu| map."""
    if args.png:
        check_figure_path(args.png)
    if args.x.name == args.y.name:
        raise SettingError(f"--x and --y must be different parameters, got {args.x.name} twice")
    both = {args.x.name, args.y.name} & set(args.set)
    if both:
        raise SettingError(f"{', '.join(sorted(both))} is a chart axis and also in --set")
    v_d = args.speed if args.case is None else get_case(args.case).v_d
    base = Setting(v_d, args.set)
    doc = chart(args.model, args.x, args.y, base, args.workers, args.scheduler, args.p_tol)
    if args.png:
        stability_chart(doc, args.png)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(f"stability chart, model {doc['model']}: {args.x.name} x {args.y.name} "
          f"({args.x.n} x {args.y.n}, {doc['seconds']:.1f} s of continuation)")  # fmt: skip
    for name, lines in doc["boundaries"].items():
        for k, pts in enumerate(lines):
            cells = ", ".join(f"({p[0]:.4g}, {p[1]:.6g})" for p in pts)
            print(f"  {name} curve {k + 1}: {cells}")
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    """Run ``robustness``: GSN (reference, checked in MuJoCo), survivable steps and pushes,
    the basin estimate (:mod:`analysis.robustness`)."""
    if args.png:
        check_figure_path(args.png)
    _gains_only(args, "robustness", "the robustness trials use the MJCF's springs")
    parts = [p for p in args.only.split(",") if p] if args.only else list(robustness.DEFAULT_PARTS)
    bad = [p for p in parts if p not in robustness.PARTS]
    if bad:
        raise SettingError(f"--only {args.only}: unknown part(s) {bad}; "
                           f"choose from {','.join(robustness.PARTS)}")  # fmt: skip
    if args.samples < 1 or not args.scale > 0:
        raise SettingError(f"--samples {args.samples} --scale {args.scale}: need >= 1 and > 0")
    if args.spread is not None and not args.spread > 0:
        raise SettingError(f"--spread {args.spread}: the terrain spread must be > 0 m")
    v_d = args.speed if args.speed is not None else get_case(args.case or "A").v_d
    gains = apply_gains(Gains(), args.set)
    doc = robustness.report(gains, v_d, parts, args.samples, args.scale, args.seed, args.workers,
                            args.spread)  # fmt: skip
    if args.png and "gsn" in doc:
        robustness_figure(doc, args.png)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(robustness_figures.summary(doc))
    return 0


def cmd_step_response(args: argparse.Namespace) -> int:
    """Run ``step-response``: the default gains, and the ``--gains``/``--set`` ones beside them."""
    if args.png:
        check_figure_path(args.png)
    _gains_only(args, "step-response", "the runs use the MJCF's springs")
    sets = {"default": Gains()}
    if args.set:
        sets[args.label] = apply_gains(Gains(), args.set)
    sets = step_response.with_compared(sets, args.compare)
    docs = {label: step_responses(gains, args.feedforward) for label, gains in sets.items()}
    if args.png:
        step_response_figure(docs, args.png)
    print(json.dumps(docs, indent=2) if args.json else step_response.summary(docs))
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    """Run ``design``: optimise, verify on MuJoCo, print the before/after table, write the
    gains file."""
    from analysis import design

    names = design.parse_names(args.names)
    if args.out:  # before the run, not after it
        check_output(args.out, (".json",), SettingError, "gains file")
    speeds = [float(v) for v in args.speeds]
    start_gains = args.start or Gains()
    space = design.Space(names, start_gains)
    start = design.first_candidate("reference", speeds, start_gains)

    def log(n: int, cand: design.Candidate) -> None:
        if args.quiet:
            return
        best = designer.score(designer.best())
        score = designer.score(cand)
        tail = f" {cand.gains.as_dict()}" if score <= best else ""
        print(f"design: evaluation {n}: J = {cand.objective:.6f}, objective "
              f"{designer.value(cand):.6f}, with the friction excess "
              f"{score:.6f} (best {best:.6f}){tail}", file=sys.stderr)  # fmt: skip

    designer = design.Designer(space, start, log=log, objective_name=args.objective)
    t0 = time.perf_counter()
    best = design.optimise(designer, args.max_evals, restarts=args.restarts)
    seconds = time.perf_counter() - t0
    rows = {
        "before": [r.as_dict() for r in design.verify(start, args.workers)],
        "after": [r.as_dict() for r in design.verify(best, args.workers)],
    }
    doc: dict[str, Any] = {
        "objective": args.objective,
        "speeds": speeds,
        "designed": list(names),
        "bounds": {n: [design.BOUNDS[n].lo, design.BOUNDS[n].hi] for n in names},
        "J_before": start.objective,
        "J_after": best.objective,
        "objective_before": designer.value(designer.start),
        "objective_after": designer.value(best),
        "gsn_before": list(designer.start.gsn),
        "gsn_after": list(best.gsn),
        "friction_excess_after": designer.excess_friction(best),
        "required_friction": {
            "before": [p.required_friction for p in start.points],
            "after": [p.required_friction for p in best.points],
            "cap": [designer.friction_cap(p) for p in start.points],
        },
        "evaluations": designer.evaluations,
        "seconds": seconds,
        "gains_before": start.gains.as_dict(),
        "gains": best.gains.as_dict(),
        "table": rows,
        "pin": design.pin("reference", best).as_dict(),
    }
    if args.out:
        best.gains.write(args.out, note={k: v for k, v in doc.items() if k != "gains"})
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        _print_design(doc)
    return 0


def _print_design(doc: dict[str, Any]) -> None:
    lo, hi, n = doc["speeds"][0], doc["speeds"][-1], len(doc["speeds"])
    print(f"design ({doc['objective']}): J = worst nontrivial |mu| over v_d = "
          f"{lo:+g} .. {hi:+g} m/s ({n} speeds)")  # fmt: skip
    print(f"  J {doc['J_before']:.4f} -> {doc['J_after']:.4f} on the reference model in "
          f"{doc['evaluations']} evaluations ({doc['seconds']:.0f} s)")  # fmt: skip
    print("  gain       before        after")
    for n, v in doc["gains"].items():
        print(f"  {n:<8} {doc['gains_before'][n]:10.6g} {v:12.6g}")
    head = ("v_d", "ref ctrl", "ref int", "ref worst", "MJ worst", "|diff|")
    for when in ("before", "after"):
        print(f"  {when}: " + " ".join(f"{h:>9}" for h in head))
        for r in doc["table"][when]:
            cells = [f"{r['v_d']:+9.3f}"] + [
                "        -" if r[k] is None else f"{r[k]:9.4f}"
                for k in ("reference_controlled", "reference_internal", "reference_worst",
                          "mujoco_worst", "worst_diff")
            ]  # fmt: skip
            print("         " + " ".join(cells) + (f"  {r['failure']}" if r["failure"] else ""))
    p = doc["pin"]
    mode = ", ".join(f"{k} {v:.2f}" for k, v in p["mode"].items() if v >= 0.2)
    sens = ", ".join(f"{k} {v:+.3f}" for k, v in p["sensitivities"].items())
    print(f"  J is set by the {p['label']} multiplier |mu| = {p['abs']:.4f} at v_d = "
          f"{p['v_d']:+g} m/s; its mode (|component| >= 0.2 of the largest): {mode}")  # fmt: skip
    print(f"  its d|mu|/d ln(gain): {sens}")


def _axis(text: str) -> Axis:
    try:
        return parse_axis(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _gains_only(args: argparse.Namespace, command: str, why: str) -> None:
    springs = spring_settings(args.set)
    if springs:
        raise SettingError(f"{command} --set takes gains only ({why}); got {', '.join(springs)}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjhop-analyse", description="Stability analysis of the hopper.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    fl = sub.add_parser("floquet", help="periodic orbit and labelled Floquet multipliers")
    speed = fl.add_mutually_exclusive_group(required=True)
    speed.add_argument("--case", choices=("A", "B", "C"), help="the paper's case (Sec. 4)")
    speed.add_argument("--speed", type=finite_float, help="target speed v_d in m/s")
    fl.add_argument(
        "--model", choices=[*sorted(MODELS), "both"], default="both", help="model (default both)"
    )
    fl.add_argument("--json", action="store_true", help="print one JSON object")
    fl.add_argument("--workers", type=positive_int, help="processes for finite differences")
    add_set_arg(fl)
    fl.set_defaults(func=cmd_floquet)

    sw = sub.add_parser("sweep", help="orbits and verdicts over a range of speeds")
    sw.add_argument(
        "--speeds", type=_speeds, required=True, help="LOW:HIGH:N or V1,V2,... (m/s; mjhop.speeds)"
    )
    sw.add_argument("--model", choices=[*sorted(MODELS), "both"], default="mujoco")
    sw.add_argument("--png", help="stability diagram image")
    sw.add_argument("--json", action="store_true", help="print one JSON object")
    sw.add_argument("--edge-tol", type=finite_float, default=0.02, help="edge bisection tolerance")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, help="processes for finite differences")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a Dask scheduler (tcp://host:port) for them")  # fmt: skip
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    add_set_arg(sw)
    sw.set_defaults(func=cmd_sweep)

    cv = sub.add_parser("converge", help="cross-check ladder from soft to rigid contact")
    target = cv.add_mutually_exclusive_group()
    target.add_argument("--case", choices=("A", "B", "C"), default="B")
    target.add_argument("--speed", type=finite_float, help="target speed v_d in m/s")
    cv.add_argument("--png", help="convergence plot image")
    cv.add_argument("--json", action="store_true", help="print one JSON object")
    cv.add_argument("--workers", type=positive_int, help="processes for finite differences")
    add_set_arg(cv)
    cv.set_defaults(func=cmd_converge)

    ob = sub.add_parser("orbits", help="the gait table over the supported speed range")
    ob.add_argument("--write", action="store_true", help="write it (default: print the JSON)")
    ob.add_argument("--out", default=str(ORBITS_JSON), help="where --write writes")
    ob.add_argument("--workers", type=positive_int, help="processes for finite differences")
    add_set_arg(ob)
    ob.set_defaults(func=cmd_orbits)

    co = sub.add_parser("continue", help="pseudo-arclength continuation of the gait")
    co.add_argument("--param", required=True, choices=PARAMETERS, help="parameter to vary")
    co.add_argument("--from", dest="p_from", type=finite_float, required=True, help="start")
    co.add_argument("--to", dest="p_to", type=finite_float, action="append", required=True,
                    help="end (repeatable: each continued from --from)")  # fmt: skip
    target = co.add_mutually_exclusive_group()
    target.add_argument("--case", choices=("A", "B", "C"), default="B")
    target.add_argument("--speed", type=finite_float, help="target speed v_d in m/s")
    co.add_argument("--model", choices=[*MODELS, "both"], default="reference")
    co.add_argument("--p-tol", type=finite_float, default=1e-6,
                    help="location accuracy of bifurcations, ends (parameter units)")  # fmt: skip
    co.add_argument("--no-switch", action="store_true", help="no period-2 branches at flips")
    co.add_argument("--stop-at-friction", action="store_true",
                    help="end a reference branch where the required friction reaches the "
                         "MJCF's (default: report it and go on)")  # fmt: skip
    co.add_argument("--png", help="branch diagram image")
    co.add_argument("--json", action="store_true", help="print one JSON object")
    _add_scale_out(co)
    add_set_arg(co)
    co.set_defaults(func=cmd_continue)

    ch = sub.add_parser("chart", help="two-parameter stability chart")
    ch.add_argument("--x", type=_axis, required=True, help="NAME:LO:HI:N (the columns)")
    ch.add_argument("--y", type=_axis, required=True, help="NAME:LO:HI:N (continued in)")
    target = ch.add_mutually_exclusive_group()
    target.add_argument("--case", choices=("A", "B", "C"), default="B")
    target.add_argument("--speed", type=finite_float, help="target speed v_d in m/s")
    ch.add_argument("--model", choices=MODELS, default="reference")
    ch.add_argument("--p-tol", type=finite_float, default=1e-6, help="boundary accuracy in y")
    ch.add_argument("--png", help="chart image")
    ch.add_argument("--json", action="store_true", help="print one JSON object")
    _add_scale_out(ch)
    add_set_arg(ch)
    ch.set_defaults(func=cmd_chart)

    rb = sub.add_parser("robustness", help="GSN, survivable steps and pushes, basin (MuJoCo)")
    target = rb.add_mutually_exclusive_group()
    target.add_argument("--case", choices=("A", "B", "C"), help="the paper's case (default A)")
    target.add_argument("--speed", type=finite_float, help="target speed v_d in m/s")
    rb.add_argument("--only", help=f"comma-separated parts of {','.join(robustness.PARTS)}")
    rb.add_argument("--samples", type=int, default=robustness.BASIN_SAMPLES,
                    help="basin samples (default %(default)s)")  # fmt: skip
    rb.add_argument("--scale", type=finite_float, default=robustness.BASIN_SCALE,
                    help="basin perturbation, in gait envelopes (default %(default)s)")  # fmt: skip
    rb.add_argument("--seed", type=int, default=0, help="basin (and terrain) seed (default 0)")
    rb.add_argument("--spread", type=finite_float, help="mfpt: terrain height spread in m")
    rb.add_argument("--workers", type=positive_int, help="processes for the basin samples")
    rb.add_argument("--png", help="image of the GSN check: MuJoCo against the linear response")
    rb.add_argument("--json", action="store_true", help="print one JSON object")
    add_set_arg(rb)
    rb.set_defaults(func=cmd_robustness)

    st = sub.add_parser("step-response", help="v_d step responses in MuJoCo (defaults vs --gains)")
    st.add_argument("--label", default="designed", help="name of the --gains/--set set")
    st.add_argument("--png", help="image: speed per stride, one line per gain set")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    st.add_argument("--compare", type=step_response.compared_set, action="append", default=[],
                    metavar="LABEL=FILE", help="one more gains file (repeatable)")  # fmt: skip
    st.add_argument("--feedforward", action="store_true",
                    help="each set also with the K_v feed-forward at v_d changes")  # fmt: skip
    add_set_arg(st)
    st.set_defaults(func=cmd_step_response)

    de = sub.add_parser("design", help="gains minimising the worst nontrivial |mu| over speeds")
    de.add_argument("--speeds", type=_speeds, required=True, help="LOW:HIGH:N in m/s")
    de.add_argument("--gains", dest="names", metavar="NAME,...",
                    help="the gains to design (default: all ten)")  # fmt: skip
    de.add_argument("--objective", choices=OBJECTIVES, default="spectral",
                    help="spectral: the worst nontrivial |mu| (eq. 28); gsn: the worst gait "
                    "sensitivity norm of the speed (ground step, push) relative to the "
                    "start's")  # fmt: skip
    de.add_argument("--start", type=gains_file, metavar="FILE",
                    help="a gains file to start from (default: the paper's gains)")  # fmt: skip
    de.add_argument("--max-evals", type=positive_int, default=400,
                    help="candidate evaluations at most (default 400)")  # fmt: skip
    de.add_argument("--restarts", type=int, default=3, help="Nelder-Mead restarts (default 3)")
    de.add_argument("--out", help="write the designed gains file (JSON) here")
    de.add_argument("--json", action="store_true", help="print one JSON object")
    de.add_argument("--workers", type=positive_int, help="processes for MuJoCo's FD monodromy")
    de.add_argument("--quiet", action="store_true", help="no progress lines")
    de.set_defaults(func=cmd_design)

    add_figure_parser(sub)
    schedule_design.add_parser(sub)
    return parser


def _add_scale_out(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int,
                       help="local processes, one task each (default: this process)")  # fmt: skip
    where.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:port)")


def _axes(args: argparse.Namespace) -> tuple[str, ...]:
    """The parameters a command varies itself (``continue --param``, ``chart --x/--y``)."""
    axes = [getattr(args, "param", None), *(getattr(args, a, None) for a in ("x", "y"))]
    return tuple(a if isinstance(a, str) else a.name for a in axes if a is not None)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``mjhop-analyse``."""
    args = build_parser().parse_args(argv)
    merge_gains_file(args, _axes(args))
    try:
        return int(args.func(args))
    except SettingError as exc:
        print(f"mjhop-analyse {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (NoOrbitError, ModelError, FigureError, OSError) as exc:
        print(f"mjhop-analyse {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"mjhop-analyse {args.command}: interrupted; no output written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
