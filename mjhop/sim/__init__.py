"""Event-located simulation of the hopper in MuJoCo (Sec. 2.2).

MuJoCo advances with its fixed step, except that a touchdown (F2G, eq. 4) and a lift-off (G2F,
eq. 7) are each landed on by a shortened step; the controller phase switches exactly there and
K_v jumps at lift-off by eq. (22). The event policy (why each rule, and its thresholds in
:mod:`~mjhop.sim.policy`) is written once, in the documentation's page "The simulator and its
event policy" (``docs/simulator.md``).

The package:

* :mod:`~mjhop.sim.simulator`: :class:`Simulator`, which owns a stepping core, a
  :class:`~mjhop.sim.settings.SimSettings` (what may change between advances: gains or their
  schedule, v_d and its ramp, the K_v feed-forward, extra torques, the ground height) and a
  :class:`~mjhop.sim.landing.Landing` (the events landed by the core, stride closing);
* :mod:`~mjhop.sim.rigid`: :class:`~mjhop.sim.rigid.RigidSimulator`, the rigid-contact engine
  (the paper's impact map and pinned stance; the env's ``contact="ideal"``);
* :mod:`~mjhop.sim.sampler`: :class:`Sampler` and the one stepping loop :func:`stepping`;
* :mod:`~mjhop.sim.fleet`: N simulators advanced together in one call of the C core, on
  threads (the env fleet's simulation);
* :mod:`~mjhop.sim.records`: what a run reports (strides, impacts, falls, errors);
* :mod:`~mjhop.sim.policy`: the event thresholds;
* :mod:`~mjhop.sim.backends`: the C and Python stepping cores and the layout they share.
"""

from mjhop.sim.policy import (
    AIRBORNE_HEIGHT,
    CHECK_EVERY,
    COLLAPSE_STRIDES,
    HIP_MIN_HEIGHT,
    LIFTOFF_BISECTIONS,
    LIFTOFF_GUARD,
    MAX_AIRBORNE,
    MAX_STRIDE_TIME,
    MIN_PERIOD,
    OMEGA_MAX,
    RAMP_GAIN,
    RAMP_RATE,
    RAMP_SNAP,
    REBOUND_WINDOW,
    SLIP_END_MARGIN,
    STATE_SPEC,
    TOUCHDOWN_TARGET,
)
from mjhop.sim.records import (
    FALL_KINDS,
    Event,
    Fall,
    FallError,
    ImpactRecord,
    RunResult,
    SimulationError,
    StrideRecord,
)
from mjhop.sim.sampler import GridFirsts, Sampler, Stop, stepping
from mjhop.sim.simulator import Simulator, Snapshot

__all__ = [
    "AIRBORNE_HEIGHT",
    "CHECK_EVERY",
    "COLLAPSE_STRIDES",
    "Event",
    "FALL_KINDS",
    "Fall",
    "FallError",
    "GridFirsts",
    "HIP_MIN_HEIGHT",
    "ImpactRecord",
    "LIFTOFF_BISECTIONS",
    "LIFTOFF_GUARD",
    "MAX_AIRBORNE",
    "MAX_STRIDE_TIME",
    "MIN_PERIOD",
    "OMEGA_MAX",
    "RAMP_GAIN",
    "RAMP_RATE",
    "RAMP_SNAP",
    "REBOUND_WINDOW",
    "RunResult",
    "SLIP_END_MARGIN",
    "STATE_SPEC",
    "Sampler",
    "SimulationError",
    "Simulator",
    "Snapshot",
    "Stop",
    "StrideRecord",
    "TOUCHDOWN_TARGET",
    "stepping",
]
