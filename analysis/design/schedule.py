"""A gain schedule in v_d that widens the stable range: the target energy E0 follows the forward
kinetic energy.

Why E0. The stance law (15)-(16) regulates the total energy E to E0. On a gait at v_d the
forward kinetic energy takes about m v_d^2 / 2 of it, and what is left above the standing
energy (667.28 J for the MJCF) is the vertical hop. With a fixed E0 the hop flattens as |v_d|
grows (the flight time shrinks) until, near m v_d^2 / 2 ~ E0 - 667.28 J (20 J for the paper's
E0: |v_d| ~ 0.76 m/s), the period-1 orbits end (a fold, then an ill-posed touchdown). A
Nelder-Mead design of all ten gains at single speeds beyond that
(:mod:`mjhop.analysis.design.gains`,
each node started from its neighbour) moves the fold by only 0.02-0.04 m/s per node.

The schedule (:func:`energy_schedule`): inside |v_d| <= v_in the base gain set (the spectral
design, stable there); at outer nodes the base set with
E0(v) = E0_base + dE + m (v^2 - v_in^2) / 2, the hop's energy held dE above the base's at v_in.
Between nodes each gain is linear in v_d (:mod:`mjhop.schedule`).

Its orbits (:func:`schedule_orbits`) are continued along the schedule on the reference model,
node to node from the orbit at v_d = 0 (a homotopy between adjacent speeds moves v_d and the
gains linearly together: exactly the schedule's path between them), never settled from the
drop; each is measured against the physical bounds
(:func:`mjhop.analysis.continuation.limits.stride_limits`)
and verified on MuJoCo (:func:`verify_schedule`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjhop.analysis.continuation.branches import homotopy, orbit_at
from mjhop.analysis.continuation.family import Setting, build_map
from mjhop.analysis.continuation.limits import stride_limits
from mjhop.analysis.design import gains as design
from mjhop.analysis.floquet.monodromy import linearize
from mjhop.analysis.floquet.multipliers import analyse
from mjhop.analysis.floquet.orbit import NoOrbitError, periodic_orbit
from mjhop.params import Gains, HopperParams, SettingError, load_model
from mjhop.pool import Workers
from mjhop.schedule import GainSchedule


@functools.cache
def mass() -> float:
    """The hopper's total mass m (kg) in the MJCF.

    Returns
    -------
    float
        m in kg (computed once).
    """
    return HopperParams.from_model(load_model()).mass


def energy_schedule(
    base: Gains, v_in: float, nodes: Sequence[float], extra_energy: float
) -> GainSchedule:
    """The schedule of the module docstring: ``base`` at -v_in, +v_in and at every node inside;
    at outer nodes ``base`` with E0 = E0_base + extra_energy + m (v^2 - v_in^2) / 2.

    Parameters
    ----------
    base
        The inner gain set (its E0 is E0_base).
    v_in
        The inner speed (m/s): ``base`` holds for |v_d| <= v_in.
    nodes
        The other node speeds (m/s).
    extra_energy
        dE (J): the hop's energy above the base's at v_in.

    Returns
    -------
    GainSchedule
        The schedule over the sorted nodes, -v_in and +v_in among them.

    Raises
    ------
    SettingError
        If ``v_in`` is not positive.
    """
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
    its MuJoCo check.

    Attributes
    ----------
    point
        The orbit on the reference model.
    gains
        The schedule's gain set at the point's speed.
    limits
        The orbit against the physical bounds
        (:func:`mjhop.analysis.continuation.limits.stride_limits`).
    mujoco
        The orbit on MuJoCo (None before :func:`verify_schedule`, or if it has none).
    failure
        Why MuJoCo has no orbit ("" if it has one or was not checked).
    """

    point: design.SpeedPoint
    gains: Gains
    limits: dict[str, Any]
    mujoco: design.SpeedPoint | None = None
    failure: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The row of the ``schedule`` output.

        Returns
        -------
        dict
            ``v_d``; worst, controlled and internal |mu| on the reference model
            (``reference_*``); ``mujoco_worst`` and ``worst_diff`` (None without a MuJoCo
            orbit); ``E0``; ``limits``; ``failure`` (None if none).
        """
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
    schedule: GainSchedule,
    speeds: Sequence[float],
    progress: Callable[[float], None] | None = None,
) -> tuple[list[ScheduledPoint], list[str]]:
    """The orbits at ``speeds`` (and v_d = 0), continued along the schedule outwards from
    v_d = 0 on the reference model through every node on the way (so that each homotopy, linear
    in v_d and the gains, is the schedule's own path), and for each direction where it
    stopped, why (the speed it could not reach and the homotopy's end).

    Parameters
    ----------
    schedule
        The gain schedule.
    speeds
        The speeds v_d (m/s) whose orbits are wanted.
    progress
        Called with each speed whose orbit is found (None: not called).

    Returns
    -------
    points : list of ScheduledPoint
        The orbits found, v_d = 0 among them, in increasing v_d.
    ends : list of str
        Per direction where the continuation stopped, why (empty if every speed was reached).

    Raises
    ------
    NoOrbitError
        If the orbit at v_d = 0 is not found.
    """
    done = progress or (lambda v: None)
    x0 = orbit_at("reference", Setting(0.0, schedule.at(0.0).as_dict()))[0]
    out = {0.0: _point(schedule, 0.0, x0)}
    done(0.0)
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
                done(v)
            v0 = v
    return [out[v] for v in sorted(out)], ends


def _verify_point(p: ScheduledPoint, workers: Workers) -> ScheduledPoint:
    v = p.point.v_d
    pmap = build_map("mujoco", Setting(v, p.gains.as_dict()))
    try:
        orbit = periodic_orbit(pmap, p.point.x_hat, workers=workers)
    except NoOrbitError as exc:
        return ScheduledPoint(p.point, p.gains, p.limits, None, str(exc))
    mono = linearize(pmap, orbit.x_hat, "fd", workers)[2]
    mj = design.SpeedPoint(v, orbit.x_hat, mono, analyse(mono))
    return ScheduledPoint(p.point, p.gains, p.limits, mj)


def verify_schedule(
    points: Sequence[ScheduledPoint],
    workers: Workers = None,
    progress: Callable[[float], None] | None = None,
) -> list[ScheduledPoint]:
    """Each point on MuJoCo (as :func:`mjhop.analysis.design.gains.verify_candidate`): Newton
    shooting on the FD map
    from the reference orbit at the schedule's gains there, its FD monodromy and multipliers.

    Parameters
    ----------
    points
        The reference orbits (:func:`schedule_orbits`).
    workers
        Processes for the finite differences (None: this process).
    progress
        Called with each point's v_d when it is done (None: not called).

    Returns
    -------
    list of ScheduledPoint
        The points with ``mujoco`` set, or ``failure`` where MuJoCo has no orbit; in the order
        of ``points``.
    """
    out = []
    for p in points:
        out.append(_verify_point(p, workers))
        if progress is not None:
            progress(p.point.v_d)
    return out
