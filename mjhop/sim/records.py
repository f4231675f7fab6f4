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
    """One touchdown: largest upward tiptoe speed in the first 20 ms (m/s), slip (tiptoe motion
    minus the sphere's rolling, up to 5 ms before lift-off, m) and penetration (m)."""

    t_touchdown: float
    rebound_speed: float
    slip: float
    penetration: float


@dataclass(frozen=True)
class Fall:
    """How the run ended physically: ``kind`` is one of :data:`FALL_KINDS` (the thresholds are
    in :mod:`mjhop.sim.policy`)."""

    time: float
    reason: str
    kind: str


#: "below_ground": the ankle, knee or hip below the ground; "hip_low": the hip D less than
#: HIP_MIN_HEIGHT above it; "runaway": a joint faster than OMEGA_MAX; "collapsed": COLLAPSE_STRIDES
#: strides in a row shorter than MIN_PERIOD.
FALL_KINDS = ("below_ground", "hip_low", "runaway", "collapsed")


@dataclass(frozen=True)
class RunResult:
    """The records of a run, with the summary of ``mjhop run --json`` (README: "`mjhop run`")."""

    v_d: float
    hops: int
    strides: list[StrideRecord]
    impacts: list[ImpactRecord]
    fall: Fall | None
    split_stances: int

    SETTLED = 10

    def summary(self) -> dict[str, Any]:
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
    without its deep copy, which costs 20x more."""
    return dict(vars(record))
