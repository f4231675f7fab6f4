"""Wall time of the reference analyser: orbit + saltation monodromy vs finite differences.

For one case, in one process and repeated (the best of ``--repeats`` counts, these machines are
noisy): the integration time per hop (one stride of the lift-off map at the default tolerance
1e-12), the orbit (settling from the standing drop + Newton), DP by the paper's method
(variational equations + saltation matrices, eqs. 26-27) and DP by central finite differences
(2 x 10 strides in a process pool, ``--workers``, default all cores). Targets (2 cores): the
saltation DP at least 5x faster than finite differences; orbit + saltation DP under 5 s.
Usage: ``python bench/bench_reference.py [--case A|B|C] [--repeats R] [--workers N]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from typing import Any

from mjhop.analysis.floquet.monodromy import monodromy
from mjhop.analysis.floquet.orbit import periodic_orbit
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.params import CASES


def best(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """The shortest wall time of ``repeats`` calls, and the last result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), default="A")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    args = ap.parse_args()
    model = ReferenceMap.load(CASES[args.case].v_d)
    t_orbit, orbit = best(lambda: periodic_orbit(model), args.repeats)
    t_hop, _ = best(lambda: model(orbit.x_hat), 3 * args.repeats)
    t_salt, _ = best(lambda: monodromy(model, orbit, "saltation"), args.repeats)
    t_fd, _ = best(lambda: monodromy(model, orbit, "fd", args.workers), args.repeats)
    print(
        f"case {args.case}: integration {1e3 * t_hop:.1f} ms per hop "
        f"({1e3 * t_hop / orbit.info.period:.0f} ms per simulated second)"
    )
    print(
        f"orbit {t_orbit:.2f} s ({orbit.settle_hops} settling hops, {orbit.newton_steps} Newton "
        f"steps, residual {orbit.residual:.1e})"
    )
    print(
        f"monodromy: saltation {t_salt:.3f} s (= {t_salt / t_hop:.2f} strides), finite "
        f"differences {t_fd:.3f} s (20 strides, {args.workers} workers): "
        f"ratio {t_fd / t_salt:.1f} (target >= 5)"
    )
    print(f"orbit + saltation monodromy {t_orbit + t_salt:.2f} s (target < 5 s)")


if __name__ == "__main__":
    main()
