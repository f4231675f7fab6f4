"""Wall time of the analyser on MuJoCo, against bare ``mj_step`` for the same strides.

1. ``floquet --model both`` for one case (reference + MuJoCo, in-process, default workers);
2. a 17-speed MuJoCo sweep (default workers);
3. the MuJoCo part's wall time as a ratio to the time the same number of strides (the same
   simulated steps, counted in a single-process rerun) takes with bare ``mj_step(m, d, N)`` in
   one process: no controller, no event location, no analysis. Measured in the same run.

Targets (2-core machine): floquet both <= 10 s per case; that ratio <= 4.
Usage: ``python bench/bench_floquet.py [--case B] [--speeds=-0.6:0.6:17]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from mjhop.analysis.floquet.compare import solve
from mjhop.analysis.floquet.sweep import sweep
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.params import CASES, Gains
from mjhop.speeds import parse_speeds


class CountingMap(MuJoCoMap):
    """A MuJoCo map that counts the simulator steps of its strides (in this process)."""

    steps = 0

    def __call__(self, x_hat: np.ndarray):  # type: ignore[no-untyped-def]
        out = super().__call__(x_hat)
        CountingMap.steps += self.sim.ev.n_steps
        return out

    def with_gains(self, gains: Gains) -> CountingMap:
        return CountingMap(gains, self.v_d, self.contact, self.xml_path)


def bare_seconds(steps: int) -> float:
    """Bare mj_step(m, d, N) over ``steps`` steps of the hopper in stance-and-flight."""
    sim = MuJoCoMap(Gains(), 0.0).sim
    model, data = sim.model, sim.data
    mujoco.mj_resetData(model, data)
    data.qpos[:] = [0.0, 0.0, 2.25, -1.0, 0.45, 0.0]
    start = time.perf_counter()
    mujoco.mj_step(model, data, steps)
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="B", choices=sorted(CASES))
    ap.add_argument("--speeds", default="-0.6:0.6:17", type=parse_speeds)
    args = ap.parse_args()
    v_d = CASES[args.case].v_d

    start = time.perf_counter()
    ref = solve(ReferenceMap.load(v_d))
    t_ref = time.perf_counter() - start
    start = time.perf_counter()
    solve(MuJoCoMap(Gains(), v_d), ref.orbit.x_hat)
    t_mj = time.perf_counter() - start
    print(f"floquet --model both, case {args.case}: {t_ref + t_mj:.2f} s "
          f"(reference {t_ref:.2f} s, MuJoCo {t_mj:.2f} s; target <= 10 s)")  # fmt: skip

    start = time.perf_counter()
    sweep(lambda v: MuJoCoMap(Gains(), v), args.speeds)
    t_sweep = time.perf_counter() - start
    print(f"MuJoCo sweep over {len(args.speeds)} speeds: {t_sweep:.1f} s")

    # The same work in one process, counting simulator steps, then bare mj_step for them.
    CountingMap.steps = 0
    solve(CountingMap(Gains(), v_d), ref.orbit.x_hat, workers=1)
    steps = CountingMap.steps
    t_bare = bare_seconds(steps)
    print(f"MuJoCo floquet: {steps} simulator steps; bare mj_step {t_bare:.2f} s; "
          f"ratio (analysis wall / bare) = {t_mj / t_bare:.2f} (target <= 4)")  # fmt: skip

    CountingMap.steps = 0
    sweep(lambda v: CountingMap(Gains(), v), args.speeds, workers=1)
    t_bare = bare_seconds(CountingMap.steps)
    print(f"MuJoCo sweep: {CountingMap.steps} simulator steps; bare mj_step {t_bare:.2f} s; "
          f"ratio = {t_sweep / t_bare:.2f} (target <= 4)")  # fmt: skip


if __name__ == "__main__":
    main()
