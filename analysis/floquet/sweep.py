"""Speed sweeps: the periodic orbit and its Floquet verdicts over a range of v_d.

Each speed's orbit is continued from its neighbour's (Newton starts from the previous lift-off
state, which settles in a few hops where the gait changes smoothly with v_d), outwards from the
speed nearest 0. Where two neighbouring speeds get different verdicts (stable / unstable / no
orbit), the edge between them is located by bisection to ``edge_tol`` (0.02 m/s by default),
continuing from the stable side. A speed is *stable* when its orbit exists and every
nontrivial multiplier is inside the unit circle (``orbit_stable``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import TypeVar

import numpy as np

from mjhop.analysis.floquet.monodromy import monodromy
from mjhop.analysis.floquet.multipliers import analyse
from mjhop.analysis.floquet.orbit import NoOrbitError, Orbit, periodic_orbit
from mjhop.analysis.maps.poincare import PoincareMap
from mjhop.pool import Workers

MapAt = Callable[[float], PoincareMap]


@dataclass(frozen=True)
class SweepRow:
    """One speed of a sweep; ``error`` says why there is no orbit (the other numbers are NaN).

    Parameters
    ----------
    v_d
        The target speed (m/s).
    period
        The orbit's stride period (s).
    toe_apex
        The orbit's tiptoe apex (m).
    max_internal_abs
        The largest modulus of the internal multipliers.
    controlled_abs
        The largest modulus of the controlled multipliers (NaN if there is none).
    internal_stable, orbit_stable
        The verdicts (:class:`~mjhop.analysis.floquet.multipliers.Floquet`; False without an
        orbit).
    error
        The :class:`~mjhop.analysis.floquet.orbit.NoOrbitError` message, or None.
    max_nontrivial_abs
        The worst nontrivial abs(mu) (controlled or internal).
    """

    v_d: float
    period: float
    toe_apex: float
    max_internal_abs: float
    controlled_abs: float
    internal_stable: bool
    orbit_stable: bool
    error: str | None = None
    #: the worst nontrivial |mu| (controlled or internal)
    max_nontrivial_abs: float = math.nan

    def as_dict(self) -> dict[str, object]:
        """The row as a plain dict.

        Returns
        -------
        dict[str, object]
            The fields by name (:func:`dataclasses.asdict`).
        """
        return asdict(self)


def evaluate(
    map_at: MapAt, v_d: float, x0: np.ndarray | None, workers: Workers
) -> tuple[SweepRow, Orbit | None]:
    """The sweep row at v_d (orbit from x0, monodromy by finite differences).

    Parameters
    ----------
    map_at
        The map at a given v_d.
    v_d
        The target speed (m/s).
    x0
        The start of the orbit search, shape (13,) (None, or no orbit found from it: the
        standing drop, then the gait table; :func:`~mjhop.analysis.floquet.orbit.periodic_orbit`).
    workers
        Where the strides run (:func:`mjhop.pool.map_ordered`).

    Returns
    -------
    tuple[SweepRow, Orbit | None]
        The row and the orbit (None, with the row's ``error`` set, if there is no orbit).
    """
    pmap = map_at(v_d)
    try:
        orbit = periodic_orbit(pmap, x0, workers=workers, retry=True)
    except NoOrbitError as exc:
        nan = math.nan
        return SweepRow(v_d, nan, nan, nan, nan, False, False, str(exc)), None
    fl = analyse(monodromy(pmap, orbit, "fd", workers))
    controlled = max((abs(m.mu) for m in fl.of("controlled")), default=math.nan)
    row = SweepRow(
        v_d,
        orbit.info.period,
        orbit.info.toe_apex,
        fl.max_internal_abs,
        controlled,
        fl.internal_stable,
        fl.orbit_stable,
        max_nontrivial_abs=fl.max_nontrivial_abs,
    )
    return row, orbit


T = TypeVar("T")


def outwards(
    speeds: Iterable[float],
    step: Callable[[float, np.ndarray | None], tuple[T, Orbit | None]],
    x_start: np.ndarray | None = None,
) -> list[tuple[float, T]]:
    """``step(v_d, x0)`` over the speeds in increasing order of v_d, called from the speed
    nearest 0 outwards both ways, each with the previous orbit's lift-off state as ``x0``, so
    that an orbit that exists is not missed for want of a good start.

    Parameters
    ----------
    speeds
        The target speeds (m/s).
    step
        Called as ``step(v_d, x0)``; returns its result and the orbit found (None if none,
        the next speed then starts from the last orbit found).
    x_start
        ``x0`` at the speed nearest 0 (None: the standing drop).

    Returns
    -------
    list[tuple[float, T]]
        (v_d, ``step``'s result) in increasing order of v_d.
    """
    grid = sorted(float(v) for v in speeds)
    start = min(range(len(grid)), key=lambda i: abs(grid[i]))
    done: dict[float, T] = {}
    start_orbit: Orbit | None = None
    for branch in (grid[start:], grid[start::-1][1:]):
        x0 = x_start if start_orbit is None else start_orbit.x_hat
        for v_d in branch:
            done[v_d], orbit = step(v_d, x0)
            if orbit is not None:
                x0 = orbit.x_hat
                start_orbit = orbit if v_d == grid[start] else start_orbit
    return [(v, done[v]) for v in grid]


def sweep(
    map_at: MapAt,
    speeds: Iterable[float],
    workers: Workers = None,
    progress: Callable[[SweepRow], None] | None = None,
    x_start: np.ndarray | None = None,
) -> tuple[list[SweepRow], dict[float, Orbit]]:
    """Rows for the speeds (in increasing order), continued :func:`outwards`.

    Parameters
    ----------
    map_at
        The map at a given v_d.
    speeds
        The target speeds (m/s).
    workers
        Where the strides run (:func:`mjhop.pool.map_ordered`).
    progress
        Called with each row as it is computed.
    x_start
        The start of the orbit search at the speed nearest 0 (None: the standing drop).

    Returns
    -------
    tuple[list[SweepRow], dict[float, Orbit]]
        The rows in increasing order of v_d, and the orbits found, by v_d.
    """
    orbits: dict[float, Orbit] = {}

    def step(v_d: float, x0: np.ndarray | None) -> tuple[SweepRow, Orbit | None]:
        row, orbit = evaluate(map_at, v_d, x0, workers)
        if orbit is not None:
            orbits[v_d] = orbit
        if progress is not None:
            progress(row)
        return row, orbit

    return [row for _, row in outwards(speeds, step, x_start)], orbits


def stable_range(
    map_at: MapAt,
    rows: list[SweepRow],
    orbits: dict[float, Orbit],
    edge_tol: float = 0.02,
    workers: Workers = None,
) -> tuple[float, float] | None:
    """The stable interval around the sweep's stable speeds, edges bisected to ``edge_tol``.

    An edge at the end of the sweep is the sweep's end (the range may extend beyond it). If the
    stable speeds are not contiguous, the interval spans the first to the last stable one (the
    README reports the rows).

    Parameters
    ----------
    map_at
        The map at a given v_d.
    rows
        The sweep's rows, in increasing order of v_d (:func:`sweep`).
    orbits
        The sweep's orbits by v_d (the bisection continues from the stable side's).
    edge_tol
        The width (m/s) to which each edge is bisected.
    workers
        Where the strides run (:func:`mjhop.pool.map_ordered`).

    Returns
    -------
    tuple[float, float] or None
        The lowest and highest stable speeds (m/s), or ``None`` if no speed of the sweep is
        stable.
    """
    stable = [i for i, r in enumerate(rows) if r.orbit_stable]
    if not stable:
        return None
    lo_i, hi_i = stable[0], stable[-1]
    lo = rows[lo_i].v_d
    hi = rows[hi_i].v_d
    if lo_i > 0:
        lo = _bisect_edge(map_at, rows[lo_i].v_d, rows[lo_i - 1].v_d, orbits, edge_tol, workers)
    if hi_i < len(rows) - 1:
        hi = _bisect_edge(map_at, rows[hi_i].v_d, rows[hi_i + 1].v_d, orbits, edge_tol, workers)
    return (lo, hi)


def _bisect_edge(
    map_at: MapAt,
    good: float,
    bad: float,
    orbits: dict[float, Orbit],
    edge_tol: float,
    workers: Workers,
) -> float:
    """The last stable speed from ``good`` towards ``bad``, within edge_tol."""
    x_good = orbits[good].x_hat
    while abs(bad - good) > edge_tol:
        mid = 0.5 * (good + bad)
        row, orbit = evaluate(map_at, mid, x_good, workers)
        if row.orbit_stable and orbit is not None:
            good, x_good = mid, orbit.x_hat
        else:
            bad = mid
    return good
