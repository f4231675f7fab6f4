"""Event-located simulation of the hopper in MuJoCo (Sec. 2.2).

MuJoCo advances with its fixed step, except that a touchdown (F2G, eq. 4: z_A crosses the
ground height h downwards; h = 0 unless ``Simulator.ground_height`` is set) and a lift-off (G2F,
eq. 7: the vertical contact force reaches 0) are each landed on by a shortened step. The
controller phase switches exactly there, and K_v jumps at lift-off by eq. (22). Without this
the event times, and with them the torque switch, are quantized to the step, and a
finite-difference Poincare map has jumps (see the README, "The simulator").

The controller runs between ``mj_step1`` and ``mj_step2`` (where MuJoCo's control callback runs),
so several simulators in one process never share state. Event policy (all times in seconds):

* touchdown is armed once the foot is airborne after the CoM apex (z_A > h, zdot_G <= 0): at a
  soft-contact lift-off the tiptoe is still slightly below the ground;
* the shortened touchdown step aims at z_A = h + ``TOUCHDOWN_TARGET`` (just below h), so that
  rounding cannot decide whether the next step sees the contact; in flight the Euler step is
  quadratic in its length, so the root is exact;
* lift-off is tested from ``LIFTOFF_GUARD`` after touchdown on (the first contact step can
  reverse the tip velocity for one step). The lift-off condition is the paper's, eq. (7) with
  lambda from eq. (9): the vertical force that a rigid, pinned tiptoe would need at the current
  state, computed from MuJoCo's own H, bias forces and controls, reaches zero. It is evaluated at
  the end of a step with the stance torques, and the step length is bisected on "that force
  > 0". (MuJoCo's soft contact force is not used for the event: it reaches zero early, with the
  tiptoe still pressed in and creeping out, which shifts the multipliers by ~0.3 against the
  rigid model, and in stiffer settings it chatters at lift-off; see the README.) A step's
  force is that of its start state, so a lift-off is seen one step late and landed in the
  previous step. So that no state handed out lies past a lift-off, the state a stepping loop
  stops at gets the next step's test at once (``liftoff_ahead`` in _core.c), and a sampled
  row at the start of a step that sees a lift-off is taken back (``retract_row_at``);
* a split stance: the soft contact lets go while the rigid-contact force is still positive (the
  ground force dips in mid-stance during case A's speed transient; the rigid model has no such
  event). It is counted, and the stance goes on: no phase switch, no K_v update. If the
  tiptoe stays off the ground for ``MAX_AIRBORNE`` (external torques can throw it up while the
  rigid force still says "stance"), the stride is closed there after all (not located: a
  fallback that the paper's controller on its own never takes).

The package: :mod:`~mjhop.sim.policy` (the thresholds above), :mod:`~mjhop.sim.records` (what a
run reports), :mod:`~mjhop.sim.simulator` (:class:`Simulator`, which owns a core, a
:class:`~mjhop.sim.settings.SimSettings` and a :class:`~mjhop.sim.landing.Landing`),
:mod:`~mjhop.sim.settings` (what may change between advances), :mod:`~mjhop.sim.landing` (the
event landing), :mod:`~mjhop.sim.sampler`
(:class:`Sampler` and the stepping loop :func:`stepping`), :mod:`~mjhop.sim.backends.core` (the
:class:`~mjhop.sim.backends.core.Core` interface and the C backend, ``mjhop/sim/backends/_core.c``),
:mod:`~mjhop.sim.backends.pycore` (the Python backend) and :mod:`~mjhop.sim.backends.layout` (the
structs and
codes both share).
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
