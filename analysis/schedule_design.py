"""A gain schedule in v_d that widens the stable range: the target energy E0 follows the forward
kinetic energy.

Why E0. The stance law (15)-(16) regulates the total energy E to E0. On a gait at v_d the
forward kinetic energy takes about m v_d^2 / 2 of it, and what is left above the standing
energy (667.28 J for the MJCF) is the vertical hop. With a fixed E0 the hop flattens as |v_d|
grows (the flight time shrinks) until, near m v_d^2 / 2 ~ E0 - 667.28 J (20 J for the paper's
E0: |v_d| ~ 0.76 m/s), the period-1 orbits end (a fold, then an ill-posed touchdown). A
Nelder-Mead design of all ten gains at single speeds beyond that (:mod:`analysis.design`,
each node started from its neighbour) moves the fold by only 0.02-0.04 m/s per node.

The schedule (:func:`energy_schedule`): inside |v_d| <= v_in the base gain set (the spectral
design, stable there); at outer nodes the base set with
E0(v) = E0_base + dE + m (v^2 - v_in^2) / 2, the hop's energy held dE above the base's at v_in.
Between nodes each gain is linear in v_d (:mod:`mjhop.schedule`).

Its orbits (:func:`schedule_orbits`) are continued along the schedule on the reference model,
node to node from the orbit at v_d = 0 (a homotopy between adjacent speeds moves v_d and the
gains linearly together: exactly the schedule's path between them), never settled from the
drop; each is measured against the physical bounds (:func:`analysis.gait_limits.stride_limits`)
and verified on MuJoCo (:func:`verify`).
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis import design
from analysis.figures import check_figure_path, save_figure
from analysis.floquet import analyse
from analysis.gait_continuation import homotopy, orbit_at
from analysis.gait_family import Setting, build_map
from analysis.gait_limits import stride_limits
from analysis.monodromy import linearize
from analysis.orbit import NoOrbitError, periodic_orbit
from analysis.robustness_figures import SET_COLOURS
from mjhop.cli import finite_float, gains_file, positive_int
from mjhop.files import check_output
from mjhop.params import Gains, HopperParams, SettingError, load_model
from mjhop.runplot import house_style, pyplot
from mjhop.schedule import GainSchedule
from mjhop.speeds import parse_speeds


@functools.cache
def mass() -> float:
    """The hopper's total mass m (kg) in the MJCF."""
    return HopperParams.from_model(load_model()).mass


def energy_schedule(
    base: Gains, v_in: float, nodes: Sequence[float], extra_energy: float
) -> GainSchedule:
    """The schedule of the module docstring: ``base`` at -v_in, +v_in and at every node inside;
    at outer nodes ``base`` with E0 = E0_base + extra_energy + m (v^2 - v_in^2) / 2."""
    if not v_in > 0:
        raise SettingError(f"--inner {v_in!r} must be a positive speed in m/s")
    speeds = sorted({-float(v_in), float(v_in), *(float(v) for v in nodes)})

    def at(v: float) -> Gains:
        if abs(v) <= v_in:
            return base
        return base.with_(E0=base.E0 + extra_energy + 0.5 * mass() * (v * v - v_in * v_in))

    return GainSchedule(tuple(speeds), tuple(at(v) for v in speeds))


@dataclass(frozen=True)
class ScheduledPoint:
    """The scheduled controller's orbit at one speed on the reference model, its limits and
    its MuJoCo check (None before :func:`verify`)."""

    point: design.SpeedPoint
    gains: Gains
    limits: dict[str, Any]
    mujoco: design.SpeedPoint | None = None
    failure: str = ""

    def as_dict(self) -> dict[str, Any]:
        mj = self.mujoco
        return {
            "v_d": self.point.v_d,
            "reference_worst": self.point.worst,
            "reference_controlled": self.point.abs_of("controlled"),
            "reference_internal": self.point.abs_of("internal"),
            "mujoco_worst": None if mj is None else mj.worst,
            "worst_diff": None if mj is None else abs(mj.worst - self.point.worst),
            "E0": self.gains.E0,
            "limits": self.limits,
            "failure": self.failure or None,
        }


def _point(schedule: GainSchedule, v: float, x_hat: np.ndarray) -> ScheduledPoint:
    gains = schedule.at(v)
    point = design.speed_point("reference", v, gains, x_hat)
    return ScheduledPoint(point, gains, stride_limits(Setting(v, gains.as_dict()), x_hat))


def schedule_orbits(
    schedule: GainSchedule, speeds: Sequence[float]
) -> tuple[list[ScheduledPoint], list[str]]:
    """The orbits at ``speeds`` (and v_d = 0), continued along the schedule outwards from
    v_d = 0 on the reference model through every node on the way (so that each homotopy, linear
    in v_d and the gains, is the schedule's own path), and for each direction where it
    stopped, why (the speed it could not reach and the homotopy's end)."""
    x0 = orbit_at("reference", Setting(0.0, schedule.at(0.0).as_dict()))[0]
    out = {0.0: _point(schedule, 0.0, x0)}
    ends = []
    for sign in (1.0, -1.0):
        wanted = {float(v) for v in speeds if sign * v > 0}
        far = max((sign * v for v in wanted), default=0.0)
        path = sorted(wanted | {v for v in schedule.nodes if 0 < sign * v < far}, key=abs)
        v0, x = 0.0, x0
        for v in path:
            a, b = Setting(v0, schedule.at(v0).as_dict()), Setting(v, schedule.at(v).as_dict())
            try:
                x = homotopy("reference", a, x, b, 1, f"the scheduled orbit at {v0:+g} m/s")[0]
            except NoOrbitError as exc:
                ends.append(str(exc))
                break
            if v in wanted:
                out[v] = _point(schedule, v, x)
            v0 = v
    return [out[v] for v in sorted(out)], ends


def verify(points: Sequence[ScheduledPoint], workers: int | None = None) -> list[ScheduledPoint]:
    """Each point on MuJoCo (as :func:`analysis.design.verify`): Newton shooting on the FD map
    from the reference orbit at the schedule's gains there, its FD monodromy and multipliers."""
    out = []
    for p in points:
        v = p.point.v_d
        pmap = build_map("mujoco", Setting(v, p.gains.as_dict()))
        try:
            orbit = periodic_orbit(pmap, p.point.x_hat, workers=workers)
        except NoOrbitError as exc:
            out.append(ScheduledPoint(p.point, p.gains, p.limits, None, str(exc)))
            continue
        mono = linearize(pmap, orbit.x_hat, "fd", workers)[2]
        mj = design.SpeedPoint(v, orbit.x_hat, mono, analyse(mono))
        out.append(ScheduledPoint(p.point, p.gains, p.limits, mj))
    return out


# ------------------------------------------------------------------ the command line
def _speeds(text: str) -> list[float]:
    try:
        return parse_speeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_parser(sub: Any) -> None:
    """``mjhop-analyse schedule``: build the schedule, its orbits, their limits, MuJoCo."""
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
        type=_speeds,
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
        type=_speeds,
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
    p.add_argument("--workers", type=positive_int, help="processes for finite differences")
    p.add_argument("--out", help="write the schedule file (JSON) here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_schedule)  # fmt: skip


def cmd_schedule(args: argparse.Namespace) -> int:
    """Run ``schedule``: the schedule, its orbits (reference), MuJoCo; write and print."""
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
    points, ends = schedule_orbits(schedule, args.check)
    if not args.no_mujoco:
        points = verify(points, args.workers)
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


#: The top of the figure's |mu| axis (larger values are marked at it with their value).
TOP = 1.3


def schedule_figure(docs: Sequence[dict[str, Any]], out: str | Path) -> None:
    """Worst nontrivial |mu| against v_d, one colour per run (``--json`` of this command):
    the reference model as a line, MuJoCo as dots; |mu| = 1 marked."""
    path = check_figure_path(out)
    plt = pyplot()
    with house_style():
        fig, ax = plt.subplots(figsize=(8.0, 4.2))
        for colour, doc in zip(SET_COLOURS, docs, strict=False):
            pts = doc["points"]
            v = [p["v_d"] for p in pts]
            ax.plot(v, [p["reference_worst"] for p in pts], "-", color=colour,
                    label=f"{doc['label']}: reference")  # fmt: skip
            mj = [(p["v_d"], p["mujoco_worst"]) for p in pts if p["mujoco_worst"] is not None]
            if mj:
                ax.plot(*zip(*mj, strict=True), "o", ms=4, mfc="none", color=colour,
                        label=f"{doc['label']}: MuJoCo")  # fmt: skip
            high = [(x, y) for x, y in zip(v, (p["reference_worst"] for p in pts)) if y > TOP]
            for x, y in high:  # off the axis: a triangle at the top, its value beside it
                ax.plot(x, TOP, "^", color=colour, ms=6)
                ax.annotate(f"{y:.2f}", (x, TOP), textcoords="offset points", xytext=(4, -10),
                            color=colour, fontsize=7)  # fmt: skip
        ax.set_ylim(top=TOP)
        ax.axhline(1.0, color="0.3", lw=0.8)
        ax.set_xlabel("v_d [m/s]")
        ax.set_ylabel("worst nontrivial |mu|")
        ax.set_title("Stability along v_d: orbits continued until they end or leave the nodes")
        ax.legend(loc="best", fontsize=7)
        save_figure(fig, path)
