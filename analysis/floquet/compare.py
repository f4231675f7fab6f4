"""Two models side by side: orbit, labelled multipliers, their one-to-one match.

:func:`solve` finds a map's periodic orbit and its labelled Floquet multipliers;
:func:`compare` matches the nontrivial multipliers (controlled and internal) of two results one
to one (the assignment that minimises the total distance) and reports the largest matched
difference, ``max_nontrivial_diff``, with the orbit-level differences (period, flight and stance
time, tiptoe apex, K_v on the orbit), each as ``a - b``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mjhop.analysis.floquet.monodromy import Monodromy, default_method, monodromy
from mjhop.analysis.floquet.multipliers import Floquet, Multiplier, analyse, match
from mjhop.analysis.floquet.orbit import Orbit, periodic_orbit
from mjhop.analysis.maps.poincare import K_V, PoincareMap
from mjhop.pool import Workers


@dataclass(frozen=True)
class ModelResult:
    """A map's orbit, monodromy, labelled multipliers and the wall time they took.

    Attributes
    ----------
    orbit
        The periodic orbit (:func:`~mjhop.analysis.floquet.orbit.periodic_orbit`).
    mono
        DP and dDP/dP_sigma at the orbit's lift-off state.
    floquet
        The labelled multipliers of ``mono``.
    seconds
        Wall time of the orbit search and the Floquet analysis (s).
    """

    orbit: Orbit
    mono: Monodromy
    floquet: Floquet
    seconds: float

    def orbit_quantities(self) -> dict[str, float]:
        """The orbit-level quantities :func:`compare` takes the differences of.

        Returns
        -------
        dict[str, float]
            ``period``, ``flight_time``, ``stance_time`` (s), ``toe_apex`` (m) and ``K_v`` (m)
            at the orbit's lift-off state.
        """
        info = self.orbit.info
        return {
            "period": info.period,
            "flight_time": info.flight_time,
            "stance_time": info.stance_time,
            "toe_apex": info.toe_apex,
            "K_v": float(self.orbit.x_hat[K_V]),
        }


@dataclass(frozen=True)
class Comparison:
    """Matched nontrivial multipliers (a, b pairs), their largest difference, orbit diffs.

    Attributes
    ----------
    pairs
        Each nontrivial multiplier of a with its partner in b, in a's order.
    max_nontrivial_diff
        The largest abs(mu_a - mu_b) over the pairs.
    orbit_diff
        ``a - b`` of each :meth:`ModelResult.orbit_quantities` entry.
    """

    pairs: list[tuple[Multiplier, Multiplier]]
    max_nontrivial_diff: float
    orbit_diff: dict[str, float]


def solve(
    pmap: PoincareMap,
    x0: np.ndarray | None = None,
    workers: Workers = None,
    method: str | None = None,
    retry: bool = False,
) -> ModelResult:
    """Orbit (from x0, default the standing drop) and Floquet analysis of ``pmap``.

    Parameters
    ----------
    pmap
        The lift-off Poincaré map.
    x0
        The start of the orbit search, shape (13,): x_hat = [q, qdot, K_v] (None: the standing
        drop).
    workers
        Where the strides run (:func:`mjhop.pool.map_ordered`).
    method
        The monodromy method, ``"saltation"`` or ``"fd"`` (None: :func:`default_method` of
        ``pmap``).
    retry
        If no orbit is found from ``x0``, search again as without it
        (:func:`~mjhop.analysis.floquet.orbit.periodic_orbit`).

    Returns
    -------
    ModelResult
        The orbit, its monodromy, the labelled multipliers and the wall time.

    Raises
    ------
    NoOrbitError
        If :func:`~mjhop.analysis.floquet.orbit.periodic_orbit` finds no orbit.
    """
    start = time.perf_counter()
    orbit = periodic_orbit(pmap, x0, workers=workers, retry=retry)
    mono = monodromy(pmap, orbit, method or default_method(pmap), workers)
    return ModelResult(orbit, mono, analyse(mono), time.perf_counter() - start)


def compare(a: ModelResult, b: ModelResult) -> Comparison:
    """Match a's nontrivial multipliers to b's one to one (see the module docstring).

    Parameters
    ----------
    a, b
        The two models' results (a's nontrivial multipliers are matched to b's; the differences
        are ``a - b``).

    Returns
    -------
    Comparison
        The matched pairs, their largest difference and the orbit-level differences.
    """
    ma, mb = a.floquet.nontrivial, b.floquet.nontrivial
    order, largest = match(ma, mb)
    qa, qb = a.orbit_quantities(), b.orbit_quantities()
    return Comparison(
        pairs=[(m, mb[j]) for m, j in zip(ma, order, strict=True)],
        max_nontrivial_diff=largest,
        orbit_diff={k: qa[k] - qb[k] for k in qa},
    )
