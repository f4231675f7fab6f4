"""The rigid engine's time step: its Floquet multipliers against the reference model's over dt.

MuJoCo's Euler step and the torques held over a step make the rigid engine
(:class:`mjhop.sim.rigid.RigidSimulator`, whose one stride is
:class:`~mjhop.analysis.maps.ideal.IdealMap`) first order in dt: its nontrivial multipliers
move from the reference model's (:mod:`mjhop.analysis.maps.reference`) in proportion to dt. The
engine's time step is the largest dt of the sweep at which every case's largest matched
difference is within :data:`TOLERANCE`, issue 25's target.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mjhop.analysis.floquet.compare import ModelResult, compare, solve
from mjhop.analysis.floquet.orbit import NoOrbitError
from mjhop.analysis.maps.ideal import IdealMap
from mjhop.analysis.maps.reference.model import ReferenceMap
from mjhop.params import CASES, Gains
from mjhop.pool import Workers

#: The time steps of the sweep (s).
DTS = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3)
#: The largest matched nontrivial-multiplier difference allowed (issue 25).
TOLERANCE = 0.01


def rigid_vs_reference(
    v_d: float, dt: float, reference: ModelResult, gains: Gains, workers: Workers = 1
) -> dict[str, Any]:
    """The rigid engine's orbit and multipliers at one dt, against the reference's.

    Parameters
    ----------
    v_d
        The target speed (m/s).
    dt
        The rigid engine's time step (s).
    reference
        The reference model's result at v_d (:func:`~mjhop.analysis.floquet.compare.solve`);
        its orbit starts the rigid engine's orbit search.
    gains
        The controller gains.
    workers
        Where the strides run (:func:`mjhop.pool.map_ordered`).

    Returns
    -------
    dict[str, Any]
        ``dt``, ``max_nontrivial_diff``, ``orbit_diff`` (rigid minus reference) and the
        engine's ``required_friction`` on its orbit (its slip test's max |lambda_x| /
        lambda_z), or ``dt`` and ``no_orbit`` (the reason) where it has no orbit at that dt.
    """
    try:
        result = solve(IdealMap(gains, v_d, dt=dt), reference.orbit.x_hat, workers, "fd")
    except NoOrbitError as exc:
        return {"dt": dt, "no_orbit": str(exc)}
    cmp = compare(result, reference)
    return {
        "dt": dt,
        "max_nontrivial_diff": cmp.max_nontrivial_diff,
        "orbit_diff": cmp.orbit_diff,
        "required_friction": result.orbit.info.required_friction,
    }


def timestep_table(
    dts: Sequence[float] = DTS,
    cases: Sequence[str] = tuple(CASES),
    gains: Gains | None = None,
    workers: Workers = 1,
) -> dict[str, Any]:
    """The sweep over dt at each case, and the largest dt within :data:`TOLERANCE` at all.

    Parameters
    ----------
    dts
        The time steps (s), increasing.
    cases
        The cases' names (:data:`mjhop.params.CASES`).
    gains
        The controller gains (None: the defaults).
    workers
        Where the strides run.

    Returns
    -------
    dict[str, Any]
        ``tolerance``, ``dts``, ``cases`` (per case: ``v_d``, the reference model's
        ``reference_required_friction`` and the ``rows``, one per dt) and ``chosen_dt``
        (:func:`largest_within`).
    """
    gains = gains or Gains()
    table: dict[str, Any] = {}
    for name in cases:
        v_d = CASES[name].v_d
        reference = solve(ReferenceMap.load(v_d, gains), None, workers)
        rows = [rigid_vs_reference(v_d, dt, reference, gains, workers) for dt in dts]
        friction = reference.orbit.info.required_friction
        table[name] = {"v_d": v_d, "reference_required_friction": friction, "rows": rows}
    return {
        "tolerance": TOLERANCE,
        "dts": list(dts),
        "cases": table,
        "chosen_dt": largest_within(table, TOLERANCE),
    }


def largest_within(cases: dict[str, Any], tolerance: float) -> float | None:
    """The largest dt at which every case has an orbit with its difference within tolerance,
    as have all smaller dt of the sweep.

    Parameters
    ----------
    cases
        The ``cases`` of :func:`timestep_table`.
    tolerance
        The largest difference allowed.

    Returns
    -------
    float | None
        The dt (s), or None if the smallest already fails.
    """
    chosen = None
    rows = zip(*(c["rows"] for c in cases.values()), strict=True)
    for at_dt in rows:
        if not all(r.get("max_nontrivial_diff", tolerance + 1) <= tolerance for r in at_dt):
            break
        chosen = at_dt[0]["dt"]
    return chosen
