"""Cost of MCAP logging, and batch throughput with 1 and 2 worker processes.

1. The same run (case A from the standing drop, v_d ramped up from rest as ``record_run`` does
   by default, ``mjhop.gait.begin_run``) without logging (``Simulator.run``) and logged by
   ``record_run`` with the defaults (``/hopper/state`` at 1 kHz, ``/hopper/tf`` at 100 Hz, the
   scene, events, strides, a flush every 0.5 s simulated) to a new file, interleaved and
   repeated in one process (these machines are noisy): the printed ratios are (logged time) /
   (plain time) of the wall and of the CPU time, best of the repeats, target <= 1.15. Also the
   ratios against the plain run without the ramp (the logged run then simulates about 7 % more
   steps) with each logged run replacing the file of the one before (about 1.5 ms wall on ext4).
   The simulator backend is whatever ``Simulator`` picks (``MJHOP_BACKEND=python`` forces
   Python).
2. With ``--parts``, where the logging cost goes: the same run sampled at 1 kHz but not logged,
   and logged without the frames, without the state and the frames, uncompressed, and flushed
   every 0.1 s (CPU time over the plain run's, best of the repeats, interleaved).
3. A small batch (``--batch-speeds`` x ``--batch-hops``) with ``--workers`` 1 and 2: runs per
   second and the speed-up.

Usage: ``python bench/bench_log.py [--hops N] [--repeats R] [--parts] [--batch-speeds S]
[--batch-hops H]``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from mjhop import batch
from mjhop.gait import begin_run
from mjhop.params import CASES, standing_drop
from mjhop.runlog import read_run, record_run, writer
from mjhop.runlog.schema import STATE_TOPIC
from mjhop.sim import Sampler, Simulator, stepping
from mjhop.speeds import parse_speeds

Times = tuple[float, float]  # wall, CPU (s)


def _clock() -> Times:
    return time.perf_counter(), time.process_time()


def _since(t0: Times) -> Times:
    t1 = _clock()
    return t1[0] - t0[0], t1[1] - t0[1]


def time_plain(v_d: float, hops: int, ramp: bool = True) -> tuple[Times, Simulator]:
    """The plain run from the standing drop (with the speed ramp of ``record_run`` unless
    ``ramp`` is false)."""
    t0 = _clock()
    sim = Simulator(v_d=v_d)
    if ramp:
        begin_run(sim, "drop", v_d)
    else:
        sim.reset(standing_drop(sim.params))
    sim.run(hops)
    return _since(t0), sim


def time_logged(v_d: float, hops: int, path: Path) -> Times:
    t0 = _clock()
    record_run(path, v_d=v_d, hops=hops)
    return _since(t0)


def bench_logging(hops: int, repeats: int) -> None:
    v_d = CASES["A"].v_d
    inf = (float("inf"),) * 2
    best: dict[str, Times] = {"plain": inf, "logged": inf, "unramped": inf, "replaced": inf}
    with tempfile.TemporaryDirectory() as tmp:
        path, new = Path(tmp) / "run.mcap", Path(tmp) / "new.mcap"
        for _ in range(repeats):
            plain, sim = time_plain(v_d, hops)
            best["plain"] = min(best["plain"], plain)
            best["logged"] = min(best["logged"], time_logged(v_d, hops, new))
            new.unlink()
            unramped, unramped_sim = time_plain(v_d, hops, ramp=False)
            best["unramped"] = min(best["unramped"], unramped)
            best["replaced"] = min(best["replaced"], time_logged(v_d, hops, path))
        log = read_run(path)
        n_state = log.counts[STATE_TOPIC]
        size = path.stat().st_size
    sim_s = log.end_time
    p, g, u, r = best["plain"], best["logged"], best["unramped"], best["replaced"]
    print(
        f"logging ({hops} hops, {sim_s:.2f} s simulated, backend={sim.backend}, {n_state} state "
        f"messages, {sum(log.counts.values())} in all; file {size / 1e6:.2f} MB, "
        f"{size / 1e6 / sim_s:.2f} MB per simulated s)"
    )
    print(
        f"  plain {p[0]:.3f} s wall / {p[1]:.3f} s CPU, logged to a new file {g[0]:.3f} s / "
        f"{g[1]:.3f} s: ratio (logged/plain) wall {g[0] / p[0]:.2f}, CPU {g[1] / p[1]:.2f} "
        f"(target <= 1.15); {1e6 * (g[1] - p[1]) / n_state:.1f} us CPU per state sample"
    )
    print(
        f"  against the plain run without the ramp ({unramped_sim.ev.n_steps} steps, against "
        f"{sim.ev.n_steps}) {u[0]:.3f} s / {u[1]:.3f} s, logged replacing the file "
        f"{r[0]:.3f} s / {r[1]:.3f} s: ratio wall {r[0] / u[0]:.2f}, CPU {r[1] / u[1]:.2f}"
    )


def bench_parts(hops: int, repeats: int) -> None:
    v_d = CASES["A"].v_d
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"

        def plain() -> None:
            time_plain(v_d, hops)

        def sampled() -> None:
            sim = Simulator(v_d=v_d)
            begin_run(sim, "drop", v_d)
            for _ in stepping(sim, math.inf, Sampler(sim, 1000.0)):
                if sim.run_state.n_strides >= hops:
                    break

        def logged(**kw: float) -> Callable[[], None]:
            return lambda: record_run(path, v_d=v_d, hops=hops, **kw)

        def uncompressed() -> None:
            kept, writer.COMPRESSION = writer.COMPRESSION, None
            try:
                record_run(path, v_d=v_d, hops=hops)
            finally:
                writer.COMPRESSION = kept

        runs = {
            "sampled, not logged": sampled,
            "logged": logged(),
            "logged, no frames": logged(frame_rate=1e-9),
            "logged, no state, no frames": logged(state_rate=1e-9, frame_rate=1e-9),
            "logged uncompressed": uncompressed,
            "logged, flushed every 0.1 s": logged(flush_every=0.1),
        }
        best = {"plain": math.inf} | {name: math.inf for name in runs}
        for _ in range(repeats):
            for name, run in {"plain": plain, **runs}.items():
                t0 = time.process_time()
                run()
                best[name] = min(best[name], time.process_time() - t0)
    for name in runs:
        print(f"  {name}: CPU {best[name] / best['plain']:.3f} of the plain run's")


def bench_batch(n_speeds: int, hops: int) -> None:
    specs = batch.make_grid(parse_speeds(f"-0.3:0.5:{n_speeds}"), {}, hops)
    walls = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            batch.run_batch(specs, tmp, workers=workers, progress=False)
            walls[workers] = time.perf_counter() - t0
        print(
            f"batch {n_speeds} runs x {hops} hops, {workers} worker(s): {walls[workers]:.2f} s "
            f"({n_speeds / walls[workers]:.2f} runs/s)"
        )
    print(f"  speed-up 2 workers / 1 worker = {walls[1] / walls[2]:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hops", type=int, default=20, help="strides of the logged run")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--parts", action="store_true", help="where the logging cost goes")
    ap.add_argument("--batch-speeds", type=int, default=8, help="runs in the batch")
    ap.add_argument("--batch-hops", type=int, default=20, help="strides per batch run")
    args = ap.parse_args()
    bench_logging(args.hops, args.repeats)
    if args.parts:
        bench_parts(args.hops, args.repeats)
    bench_batch(args.batch_speeds, args.batch_hops)


if __name__ == "__main__":
    main()
