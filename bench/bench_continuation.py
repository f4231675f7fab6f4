"""Wall and CPU time of the gait continuation and of the stability charts, measured in one run.

1. the v_d continuation on the reference model from 0 to both ends (-0.9 and +0.9: the
   branch ends before), the two directions on two local processes, and the same in this
   process alone (their ratio is the parallel speed-up on this machine);
2. a chart on the reference model (``--chart-n N``: N x N, (v_d, P_sigma) by default), on two
   processes; optionally (``--mujoco``) the same chart on MuJoCo.

Targets (2-core machine): the v_d continuation to both ends <= 60 s; a 20 x 20 reference
chart <= 10 min. The machine is shared: the CPU time of this process and its children is
printed beside the wall time (a loaded machine stretches the wall time only).
Usage: ``python bench/bench_continuation.py [--to 0.9] [--chart-n 20] [--x v_d:-0.8:0.8:N]
[--y P_sigma:0.05:0.6:N] [--mujoco] [--png-dir docs]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from collections.abc import Callable
from typing import Any

from mjhop.analysis.continuation.branches import Request, default_settings, run_requests
from mjhop.analysis.continuation.chart import chart, parse_axis
from mjhop.analysis.continuation.family import Setting
from mjhop.analysis.figures.branches import stability_chart


def cpu_seconds() -> float:
    """User + system CPU time of this process and its waited-for children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def timed(label: str, fn: Callable[[], Any]) -> tuple[Any, float]:
    wall0, cpu0 = time.perf_counter(), cpu_seconds()
    out = fn()
    wall, cpu = time.perf_counter() - wall0, cpu_seconds() - cpu0
    print(f"{label}: {wall:.1f} s wall, {cpu:.1f} s CPU")
    return out, wall


def vd_requests(end: float) -> list[Request]:
    return [
        Request("reference", "v_d", 0.0, e, Setting(0.0), default_settings(0.0, e))
        for e in (end, -end)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--to", type=float, default=0.9, help="continue v_d from 0 to +-TO")
    ap.add_argument("--chart-n", type=int, default=0, help="N for the N x N chart (0: none)")
    ap.add_argument("--x", default="v_d:-0.8:0.8", help="NAME:LO:HI of the chart's x")
    ap.add_argument("--y", default="P_sigma:0.05:0.6", help="NAME:LO:HI of the chart's y")
    ap.add_argument("--mujoco", action="store_true", help="the chart on MuJoCo too")
    ap.add_argument("--png-dir", help="write the charts there as PNG")
    args = ap.parse_args()

    reports, wall_2 = timed("v_d continuation, reference, both ends, 2 processes",
                            lambda: run_requests(vd_requests(args.to), workers=2))  # fmt: skip
    for rep in reports:
        main_branch = rep["branches"][0]
        names = [f"{b['name']} at {b['p']:+.6f}" for b in main_branch["bifurcations"]]
        print(f"  to {rep['to']:+g}: {len(main_branch['points'])} points, {', '.join(names)}; "
              f"ends: {main_branch['end']}; {rep['cpu_seconds']:.1f} s CPU")  # fmt: skip
    _, wall_1 = timed("the same in one process", lambda: run_requests(vd_requests(args.to)))
    print(f"  speed-up on 2 processes: {wall_1 / wall_2:.2f}")

    if args.chart_n >= 2:
        x = parse_axis(f"{args.x}:{args.chart_n}")
        y = parse_axis(f"{args.y}:{args.chart_n}")
        for model in ("reference", "mujoco") if args.mujoco else ("reference",):
            doc, _ = timed(f"{x.n} x {y.n} chart ({x.name}, {y.name}), {model}, 2 processes",
                           lambda m=model: chart(m, x, y, Setting(0.0), workers=2))  # fmt: skip
            if args.png_dir:
                out = os.path.join(args.png_dir, f"chart_{x.name}_{y.name}_{model}.png")
                stability_chart(doc, out)
                print(f"  wrote {out}")


if __name__ == "__main__":
    main()
