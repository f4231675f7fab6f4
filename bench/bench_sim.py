"""Steps per second of the event-located, controlled simulation vs bare ``mj_step(m, d, N)``.

Both run the same model over the same simulated time from the same settled state of case A,
in the same process, interleaved and repeated (these machines are noisy): the printed ratio is
(bare time) / (controlled time), so 1.0 would be "as fast as MuJoCo's own C loop".
Usage: ``python bench/bench_sim.py [--seconds S] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco

from mjhop.params import CASES, standing_drop
from mjhop.sim import Simulator


def settled(backend: str) -> Simulator:
    sim = Simulator(v_d=CASES["A"].v_d, backend=backend)
    sim.reset(standing_drop(sim.params))
    sim.run(20)
    return sim


def time_controlled(sim: Simulator, seconds: float) -> tuple[float, int]:
    snap = sim.save()
    n0 = sim.ev.n_steps
    t0 = time.perf_counter()
    t_end = sim.time + seconds
    while sim.time < t_end:
        sim.advance(t_end)
    wall = time.perf_counter() - t0
    steps = sim.ev.n_steps - n0
    sim.restore(snap)
    return wall, steps


def time_bare(sim: Simulator, steps: int) -> float:
    snap = sim.save()
    t0 = time.perf_counter()
    mujoco.mj_step(sim.model, sim.data, steps)
    wall = time.perf_counter() - t0
    sim.restore(snap)
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per sample")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    for backend in ("c", "python"):
        sim = settled(backend)
        best_ctrl, best_bare, steps = float("inf"), float("inf"), 0
        for _ in range(args.repeats):
            wall, steps = time_controlled(sim, args.seconds)
            best_ctrl = min(best_ctrl, wall)
            best_bare = min(best_bare, time_bare(sim, steps))
        print(
            f"backend={backend:6s} steps={steps} controlled {1e6 * best_ctrl / steps:6.2f} us/step"
            f"  bare mj_step(m,d,N) {1e6 * best_bare / steps:6.2f} us/step"
            f"  ratio (bare/controlled) = {best_bare / best_ctrl:.2f}  (target >= 0.5)"
        )


if __name__ == "__main__":
    main()
