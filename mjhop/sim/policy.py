"""The event policy's thresholds (s, m, rad/s), named once for both backends (the C core gets
them through ``hop_const``). The module docstring of :mod:`mjhop.sim` says how they are used."""

from __future__ import annotations

import mujoco

#: What a saved pre-step state holds: MuJoCo's integration state (with warmstart).
STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION

#: The shortened touchdown step aims this far (m) below the ground: rounding cannot decide
#: whether the next step sees the contact.
TOUCHDOWN_TARGET = -1e-12
#: Lift-off is tested from this long (s) after touchdown on (the first contact step can
#: reverse the tip velocity for one step).
LIFTOFF_GUARD = 0.010
LIFTOFF_BISECTIONS = 40
#: The rebound speed of an impact is the largest upward tiptoe speed this long (s) after it.
REBOUND_WINDOW = 0.020
#: A split stance that stays off the ground longer than this (s) is a lift-off after all.
MAX_AIRBORNE = 0.002
#: A tiptoe higher than this (m) above the ground in the stance phase has left it: the stance
#: ends there. 30x the highest stance z_A on the orbits of the supported range (16 um, the soft
#: contact creeping out before the eq. (9) lift-off), half the tiptoe sphere's radius.
AIRBORNE_HEIGHT = 5e-4
#: A fall: a hinge (th1, th12, th23, th_r) spinning faster than this (rad/s) means the leg is
#: out of control. 5x the fastest joint on the orbits of the supported range (19 rad/s, the
#: ankle at touchdown).
OMEGA_MAX = 100.0
#: The slip of a stance is measured up to this long (s) before its lift-off.
SLIP_END_MARGIN = 0.005
#: The rigid engine (:mod:`mjhop.sim.rigid`) tests the friction cone while lambda_z is at least
#: this fraction of its peak so far in the stance (the reference model's required friction uses
#: the same fraction of the stance's peak): lambda_x does not vanish at lift-off, and the ratio
#: diverges as lambda_z falls to zero. On the orbits of A, B and C lambda_z is below it only in
#: the last 2 ms of a 110 ms stance.
SLIP_LOAD_FRACTION = 0.05
#: A fall: the hip D less than this (m) above the ground, or the ankle, knee or hip below it.
#: The hip is 0.97 m high or more on every orbit of the supported range: 0.4 m is well below
#: half of that, so no hop of the gait envelope comes near it, and a leg folded that far has
#: stopped hopping. The reference model's hybrid system uses the same threshold.
HIP_MIN_HEIGHT = 0.4
#: Fall and finiteness checks run every this many steps (1 ms at dt = 1e-4).
CHECK_EVERY = 10
#: A stride longer than this (s) means the hopper is stuck (no lift-off or no touchdown).
MAX_STRIDE_TIME = 5.0
#: A fall: COLLAPSE_STRIDES strides in a row shorter than MIN_PERIOD (s): the hopper has stopped
#: hopping and its tiptoe chatters on the ground (a collapsed leg under the stance law). The
#: periods on the orbits of the supported range and of the ramps from the drop are >= 0.216 s.
MIN_PERIOD = 0.05
COLLAPSE_STRIDES = 3
#: The speed ramp from the standing drop (:meth:`Simulator.ramp`): v_d moves towards the
#: target by RAMP_GAIN times the gap, at most RAMP_RATE (m/s) per stride, and lands on it once
#: within RAMP_SNAP (m/s). From rest, a step to v_d = +-0.6 overshoots to 0.98 m/s and collapses;
#: a plain 0.01-0.02 m/s-per-stride ramp reaches +-0.65 but its kink excites the speed loop's
#: slow pair there (|mu| near 1 at the ends of the range), still +-0.02 m/s after 150 strides;
#: the geometric approach lands within 1e-4 m/s.
RAMP_RATE = 0.02
RAMP_GAIN = 0.1
RAMP_SNAP = 1e-6
