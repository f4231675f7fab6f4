"""What a simulation reports: the stride, impact and fall records, a run's result, the events
and the errors."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np


class SimulationError(RuntimeError):
    """MuJoCo reported an instability or the state became non-finite."""


class FallError(RuntimeError):
    """The hopper fell where a stride was required (e.g. in a Poincare map)."""


class Event(Enum):
    """The events the simulator's stepping stops at (see :mod:`mjhop.sim`)."""

    TOUCHDOWN = "touchdown"
    LIFTOFF = "liftoff"
    SPLIT_STANCE = "split_stance"
    FALL = "fall"


@dataclass(frozen=True)
class StrideRecord:
    """One stride, lift-off to lift-off. Speeds in m/s, lengths in m, times in s.

    ``speed`` is the x_G difference over the period T; ``sigma`` is eq. (18) at this lift-off
    with the stride's target ``v_d`` (which a speed ramp moves from stride to stride) and ``K_v``
    the value after the update (22).

    Attributes
    ----------
    index
        The stride's number in the run, from 1.
    t_liftoff
        Time of the lift-off that ends it (s).
    period
        The period T, lift-off to lift-off (s).
    toe_apex
        The tiptoe's highest z_A in the flight (m).
    com_apex
        The CoM's highest z_G in the flight (m).
    speed
        The x_G difference over T (m/s).
    sigma
        Eq. (18) at this lift-off.
    K_v
        K_v after the update (22).
    flight_time
        Previous lift-off to touchdown (s).
    stance_time
        Touchdown to lift-off (s).
    v_d
        The stride's target speed (m/s).
    """

    index: int
    t_liftoff: float
    period: float
    toe_apex: float
    com_apex: float
    speed: float
    sigma: float
    K_v: float
    flight_time: float
    stance_time: float
    v_d: float


@dataclass(frozen=True)
class ImpactRecord:
    """One touchdown: its rebound, slip and penetration.

    Attributes
    ----------
    t_touchdown
        Time of the touchdown (s).
    rebound_speed
        The largest upward tiptoe speed in the first 20 ms of the stance (m/s).
    slip
        The largest tiptoe motion minus the sphere's rolling, up to 5 ms before lift-off (m).
    penetration
        The largest depth of the tiptoe below the ground in the stance (m).
    """

    t_touchdown: float
    rebound_speed: float
    slip: float
    penetration: float


@dataclass(frozen=True)
class Fall:
    """How the run ended physically (the thresholds are in :mod:`mjhop.sim.policy`).

    Attributes
    ----------
    time
        When the fall was detected (s).
    reason
        A one-line description.
    kind
        One of :data:`FALL_KINDS`.
    """

    time: float
    reason: str
    kind: str


#: "below_ground": the ankle, knee or hip below the ground; "hip_low": the hip D less than
#: HIP_MIN_HEIGHT above it; "runaway": a joint faster than OMEGA_MAX; "collapsed": COLLAPSE_STRIDES
#: strides in a row shorter than MIN_PERIOD; "slip": a rigid stance (:mod:`mjhop.sim.rigid`) that
#: needs more friction than the MJCF's, |lambda_x| > mu lambda_z.
FALL_KINDS = ("below_ground", "hip_low", "runaway", "collapsed", "slip")


@dataclass(frozen=True)
class RunResult:
    """The records of a run, with the summary of ``mjhop run --json`` (README: "`mjhop run`").

    Attributes
    ----------
    v_d
        The run's target speed (m/s).
    hops
        The strides asked for.
    strides
        The stride records, in order.
    impacts
        The impact records, one per stride.
    fall
        The fall that ended the run, or ``None``.
    split_stances
        The number of split stances seen.
    """

    v_d: float
    hops: int
    strides: list[StrideRecord]
    impacts: list[ImpactRecord]
    fall: Fall | None
    split_stances: int

    SETTLED = 10

    def summary(self) -> dict[str, Any]:
        """The summary of the run.

        Returns
        -------
        dict[str, Any]
            ``mean_speed`` (m/s), ``speed_error`` (against ``v_d``), ``toe_apex_spread`` (m)
            and ``speed_spread`` (m/s) over the last ``SETTLED`` strides (NaN without
            strides); ``settled_impacts`` (the last ``SETTLED``) and ``worst_impacts``
            (all): the largest rebound speed, slip and penetration.
        """
        last = self.strides[-self.SETTLED :]
        settled = self.impacts[-self.SETTLED :]
        speeds = [s.speed for s in last]
        apexes = [s.toe_apex for s in last]
        mean = float(np.mean(speeds)) if speeds else math.nan
        return {
            "mean_speed": mean,
            "speed_error": mean - self.v_d,
            "toe_apex_spread": float(np.ptp(apexes)) if apexes else math.nan,
            "speed_spread": float(np.ptp(speeds)) if speeds else math.nan,
            "settled_impacts": _worst(settled),
            "worst_impacts": _worst(self.impacts),
        }

    def to_json(self) -> dict[str, Any]:
        """The run as JSON-ready data (``mjhop run --json``).

        Returns
        -------
        dict[str, Any]
            The fields, ``fell``, every record as a dict (:func:`record_dict`) and the
            :meth:`summary`.
        """
        return {
            "v_d": self.v_d,
            "hops": self.hops,
            "fell": self.fall is not None,
            "fall": record_dict(self.fall) if self.fall else None,
            "split_stances": self.split_stances,
            "strides": [record_dict(s) for s in self.strides],
            "impacts": [record_dict(i) for i in self.impacts],
            "summary": self.summary(),
        }


def _worst(impacts: list[ImpactRecord]) -> dict[str, float]:
    keys = ("rebound_speed", "slip", "penetration")
    return {k: max((getattr(i, k) for i in impacts), default=math.nan) for k in keys}


def record_dict(record: StrideRecord | ImpactRecord | Fall) -> dict[str, Any]:
    """The fields of a record (all scalars) as a dict, in field order: ``dataclasses.asdict``
    without its deep copy, which costs 20x more.

    Parameters
    ----------
    record
        A stride, impact or fall record.

    Returns
    -------
    dict[str, Any]
        Field name to value.
    """
    return dict(vars(record))
