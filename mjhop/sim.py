"""Event-located simulation of the hopper in MuJoCo (Sec. 2.2).

MuJoCo advances with its fixed step, except that a touchdown (F2G, eq. 4: z_A crosses 0
downwards) and a lift-off (G2F, eq. 7: the vertical contact force reaches 0) are each landed on
by a shortened step. The controller phase switches exactly there, and K_v jumps at lift-off by
eq. (22). Without this the event times, and with them the torque switch, are quantized to the
step, and a finite-difference Poincare map has jumps (see the README, "The simulator").

The controller runs between ``mj_step1`` and ``mj_step2`` (where MuJoCo's control callback runs),
so several simulators in one process never share state. Event policy (all times in seconds):

* touchdown is armed once the foot is airborne after the CoM apex (z_A > 0, zdot_G <= 0): at a
  soft-contact lift-off the tiptoe is still slightly below z = 0;
* the shortened touchdown step aims at z_A = ``TOUCHDOWN_TARGET`` (just below 0), so that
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
"""

from __future__ import annotations

import copy
import ctypes
import math
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjhop import _core, mjwarn
from mjhop._core import HopConst, HopSampler, HopState
from mjhop.control import (
    K_v_update,
    Phase,
    flight_torques,
    sigma,
    stance_torques,
)
from mjhop.params import N_HAT, N_Q, Gains, HopperParams, load_model
from mjhop.quantities import ROOT_BODY, Pi_A_from

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION

TOUCHDOWN_TARGET = -1e-12
LIFTOFF_GUARD = 0.010
LIFTOFF_BISECTIONS = 40
REBOUND_WINDOW = 0.020
#: A split stance that stays off the ground longer than this (s) is a lift-off after all.
MAX_AIRBORNE = 0.002
#: A tiptoe higher than this (m) in the stance phase has left the ground: the stance ends there.
#: 30x the highest stance z_A on the orbits of the supported range (16 um, the soft contact
#: creeping out before the eq. (9) lift-off), half the tiptoe sphere's radius.
AIRBORNE_HEIGHT = 5e-4
#: A fall: a hinge (th1, th12, th23, th_r) spinning faster than this (rad/s) means the leg is
#: out of control. 5x the fastest joint on the orbits of the supported range (19 rad/s, the
#: ankle at touchdown).
OMEGA_MAX = 100.0
SLIP_END_MARGIN = 0.005
#: A fall: the hip D less than this (m) above the ground, or the ankle, knee or hip below it.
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
    """How the run ended physically: ``kind`` is one of :data:`FALL_KINDS`."""

    time: float
    reason: str
    kind: str


#: "below_ground": the ankle, knee or hip below the ground; "hip_low": the hip D below
#: HIP_MIN_HEIGHT; "runaway": a joint faster than OMEGA_MAX; "collapsed": COLLAPSE_STRIDES
#: strides in a row shorter than MIN_PERIOD.
FALL_KINDS = ("below_ground", "hip_low", "runaway", "collapsed")


@dataclass
class _RunState:
    """Stride-level state kept in Python: the previous lift-off (eq. 18), counters, the fall."""

    t_prev_liftoff: float = 0.0
    x_G_prev_liftoff: float = 0.0
    n_strides: int = 0
    fall: Fall | None = None
    #: the fall has been returned as Event.FALL (stepping on is then an error)
    fall_reported: bool = False
    #: strides in a row shorter than MIN_PERIOD
    n_short: int = 0


@dataclass(frozen=True)
class Snapshot:
    """A complete simulator state: MuJoCo's integration state (with warmstart), the event state,
    the saved pre-step states the event location uses, the slip tracker and the v_d of a ramp."""

    mj_state: np.ndarray
    events: HopState
    run: _RunState
    bufs: np.ndarray
    ring: np.ndarray
    v_d: float


# Codes returned by a stepping loop (both backends; see _core.c).
_RUNNING, _TOUCHDOWN, _LIFTOFF, _HEALTH, _SPLIT, _AIRBORNE, _LIFTOFF_HERE = range(7)


class Simulator:
    """The hopper in MuJoCo with the paper's controller and event-located phase switches.

    ``Simulator(gains, v_d)`` loads ``assets/hopper.xml`` (or ``xml_path``; or a compiled
    ``model``, which is copied: the simulator changes its time step at events).

    ``backend``: ``"c"`` runs the per-step loop in the compiled core (``mjhop/_core.c``),
    ``"python"`` runs it in Python with the control law of :mod:`mjhop.control` called between
    ``mj_step1`` and ``mj_step2``; both give bit-identical trajectories. ``"auto"`` (default)
    takes the C core where a C compiler is available.

    ``extra_torque`` (3 numbers, N m) is added to the law's (M_B, M_C, M_D) in every step, and
    ``law_enabled = False`` switches the paper's law off (the Gymnasium environment's residual
    and torque modes). The motors apply at most the MJCF's ``ctrlrange`` (the torque limits);
    ``torque_limits=False`` lifts them (the paper's unbounded motors).
    """

    def __init__(
        self,
        gains: Gains | None = None,
        v_d: float = 0.0,
        *,
        model: mujoco.MjModel | None = None,
        xml_path: str | Path | None = None,
        backend: str = "auto",
        torque_limits: bool = True,
    ) -> None:
        if backend not in ("auto", "c", "python"):
            raise ValueError(f"backend={backend!r}: choose 'auto', 'c' or 'python'")
        self.model = copy.deepcopy(model) if model is not None else load_model(xml_path)
        if not torque_limits:
            self.model.actuator_ctrllimited[:] = 0
        self.params = HopperParams.from_model(self.model)
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self.mass = float(self.model.body_subtreemass[ROOT_BODY])
        self._lib = None if backend == "python" else _core.load()
        if backend == "c" and self._lib is None:
            raise RuntimeError("the C core could not be built (no C compiler?); use 'python'")
        self.backend = "c" if self._lib is not None else "python"
        site = {s: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, s) for s in "BCD"}
        self._const = HopConst(
            mass=self.mass,
            tip_radius=self.params.tip_radius,
            liftoff_guard=LIFTOFF_GUARD,
            rebound_window=REBOUND_WINDOW,
            slip_end_margin=SLIP_END_MARGIN,
            hip_min=HIP_MIN_HEIGHT,
            max_airborne=MAX_AIRBORNE,
            airborne_height=AIRBORNE_HEIGHT,
            omega_max=OMEGA_MAX,
            root=ROOT_BODY,
            site_B=site["B"],
            site_C=site["C"],
            site_D=site["D"],
            check_every=CHECK_EVERY,
            ring_cap=int(SLIP_END_MARGIN / self.dt) + 16,
            spec=int(STATE_SPEC),
            law_enabled=1,
            ground=0.0,
        )
        self._floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._wheel = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "wheel")
        if self._floor < 0 or self._wheel < 0:
            raise ValueError("the model needs a geom 'floor' and a body 'wheel' (see hopper.xml)")
        self._floor_z0 = float(self.model.geom_pos[self._floor, 2])
        self.gains = gains if gains is not None else Gains()
        self.v_d = v_d
        n = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self._bufs = np.zeros((2, n))
        self._ring = np.zeros((2, self._const.ring_cap))
        self.ev = HopState()
        self.run_state = _RunState()
        self.last_stride: StrideRecord | None = None
        self.last_impact: ImpactRecord | None = None
        #: MuJoCo's warning text since the last reset (see :mod:`mjhop.mjwarn`)
        self.mujoco_warnings: list[str] = []
        #: a :class:`Sampler` made for this simulator: stepping then samples on its grid
        self.sampler: Sampler | None = None
        p, dp = ctypes.c_void_p, ctypes.POINTER(ctypes.c_double)
        self._c_args = (
            p(self.model._address),
            p(self.data._address),
            ctypes.byref(self._const),
            ctypes.byref(self.ev),
        )
        self._c_arrays = (
            self._bufs.ctypes.data_as(dp),
            self._ring[0].ctypes.data_as(dp),
            self._ring[1].ctypes.data_as(dp),
        )

    # ------------------------------------------------------------------ settings
    @property
    def torque_limits(self) -> tuple[float, float, float]:
        """The largest torque magnitude (N m) each motor (M_B, M_C, M_D) applies; inf where
        the limit is lifted."""
        m = self.model
        lim = [
            float(m.actuator_ctrlrange[i, 1]) if m.actuator_ctrllimited[i] else math.inf
            for i in range(3)
        ]
        return (lim[0], lim[1], lim[2])

    @property
    def gains(self) -> Gains:
        return self._gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self._gains = gains
        for name in ("D_B", "D_C", "P", "D", "P_Pi", "E0", "P_E", "P_r", "D_r"):
            setattr(self._const, name, getattr(gains, name))

    @property
    def v_d(self) -> float:
        return self._v_d

    @v_d.setter
    def v_d(self, v_d: float) -> None:
        """The speed the loop (18)-(22) tracks from now on (this ends a :meth:`ramp`)."""
        if not math.isfinite(v_d):
            raise ValueError(f"v_d={v_d!r} must be a finite speed in m/s")
        self._v_d = self.v_target = float(v_d)
        self._ramp_rate = 0.0

    def ramp(self, v_target: float, rate: float = RAMP_RATE, start: float | None = None) -> None:
        """Move v_d towards ``v_target`` at every lift-off, after the K_v update of the stride
        just closed (eqs. 18 and 22 use the v_d of that stride): by RAMP_GAIN times the gap,
        at most ``rate`` (m/s), and onto it once the gap is below RAMP_SNAP. v_d starts at
        ``start`` (default: where it is)."""
        if start is not None:
            self.v_d = start
        if not math.isfinite(v_target):
            raise ValueError(f"v_target={v_target!r} must be a finite speed in m/s")
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate={rate!r} must be a positive speed step in m/s per stride")
        self.v_target = float(v_target)
        self._ramp_rate = float(rate)

    @property
    def law_enabled(self) -> bool:
        return bool(self._const.law_enabled)

    @law_enabled.setter
    def law_enabled(self, on: bool) -> None:
        if int(bool(on)) != self._const.law_enabled:
            self._const.law_enabled = int(bool(on))
            self.ev.controls_changed = 1

    @property
    def extra_torque(self) -> tuple[float, float, float]:
        e = self.ev.extra
        return (e[0], e[1], e[2])

    @extra_torque.setter
    def extra_torque(self, tau: Any) -> None:
        values = [float(x) for x in tau]
        if len(values) != 3 or not all(math.isfinite(x) for x in values):
            raise ValueError(f"extra_torque must be 3 finite numbers (N m), got {tau!r}")
        if values != list(self.ev.extra):
            self.ev.extra[:] = values
            self.ev.controls_changed = 1

    @property
    def ground_height(self) -> float:
        """The height h (m) of the ground under the tiptoe (default 0): touchdown is at z_A = h
        (eq. 4 with the guard moved), and the stance-end, below-ground and hip-height rules are
        measured from it. MuJoCo's floor geom moves with it. The control law is not told: E in
        eq. (17) keeps MuJoCo's potential energy from z = 0, so a step is a disturbance. A
        setting like ``extra_torque``: kept by :meth:`reset`, not part of a :class:`Snapshot`."""
        return float(self._const.ground)

    @ground_height.setter
    def ground_height(self, h: float) -> None:
        h = float(h)
        if not math.isfinite(h):
            raise ValueError(f"ground_height={h!r} must be a finite height in m")
        self._const.ground = h
        self.model.geom_pos[self._floor, 2] = self._floor_z0 + h

    def apply_impulse(self, p_x: float) -> None:
        """A horizontal impulse p_x (N s) on the upper body (the wheel, at its centre D), at once:
        qdot += H^-1 J_D^T (p_x, 0, 0), with H and the Jacobian J_D of D at the current state.
        In flight this changes the total horizontal momentum by exactly p_x. In stance the
        tiptoe takes its share of the jump as a slip velocity, which MuJoCo's soft no-slip contact
        then removes within its time constant (solref), as in any step; the stance goes on
        unless the eq. (9) force at the new state is no longer positive, which is then a lift-off
        at this instant (as after a torque change)."""
        p_x = float(p_x)
        if not math.isfinite(p_x):
            raise ValueError(f"p_x={p_x!r} must be a finite impulse in N s")
        m, d = self.model, self.data
        with mjwarn.captured(self.mujoco_warnings):
            mujoco.mj_forward(m, d)  # H and the kinematics at the current state
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacBodyCom(m, d, jacp, None, self._wheel)
        dq = np.empty((1, m.nv))
        mujoco.mj_solveM(m, d, dq, p_x * jacp[:1])
        d.qvel[:] += dq[0]
        with mjwarn.captured(self.mujoco_warnings):
            mujoco.mj_forward(m, d)
        self.ev.controls_changed = 1

    def applied_torques(self) -> np.ndarray:
        """(M_B, M_C, M_D) the motors applied in the last step: the controls within the torque
        limits, as MuJoCo clamps them."""
        m, u = self.model, self.data.ctrl
        lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
        return np.where(m.actuator_ctrllimited != 0, np.minimum(np.maximum(u, lo), hi), u)

    # ------------------------------------------------------------------ state
    def reset(self, x_hat: np.ndarray, phase: Phase = Phase.FLIGHT) -> None:
        """Start from x_hat = [q, qdot, K_v] at time 0, taken as a lift-off (its x_G and time are
        the previous lift-off for sigma, eq. 18). ``extra_torque`` is kept."""
        x_hat = np.asarray(x_hat, dtype=float)
        if x_hat.shape != (N_HAT,) or not np.all(np.isfinite(x_hat)):
            raise ValueError(f"x_hat must be {N_HAT} finite numbers, got {x_hat!r}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = x_hat[:N_Q]
        d.qvel[:] = x_hat[N_Q : 2 * N_Q]
        self.mujoco_warnings = []
        with mjwarn.captured(self.mujoco_warnings):
            mujoco.mj_forward(m, d)
        extra = list(self.ev.extra)
        ctypes.memset(ctypes.addressof(self.ev), 0, ctypes.sizeof(self.ev))
        self.ev.extra[:] = extra
        self.ev.phase = int(phase)
        self.ev.K_v = float(x_hat[-1])
        self.ev.toe_apex = self.ev.com_apex = -math.inf
        self._bufs[:] = 0.0
        self._ring[:] = 0.0
        self.run_state = _RunState(x_G_prev_liftoff=float(d.subtree_com[ROOT_BODY, 0]))
        self.last_stride = None
        self.last_impact = None

    def x_hat(self) -> np.ndarray:
        """The augmented state [q, qdot, K_v] (eq. 23)."""
        return np.concatenate([self.data.qpos, self.data.qvel, [self.ev.K_v]])

    @property
    def phase(self) -> Phase:
        return Phase(self.ev.phase)

    @property
    def K_v(self) -> float:
        return float(self.ev.K_v)

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def fall(self) -> Fall | None:
        return self.run_state.fall

    def save(self) -> Snapshot:
        state = np.empty(self._bufs.shape[1])
        mujoco.mj_getState(self.model, self.data, state, STATE_SPEC)
        return Snapshot(
            state,
            self.ev.copy(),
            copy.copy(self.run_state),
            self._bufs.copy(),
            self._ring.copy(),
            self._v_d,
        )

    def restore(self, snap: Snapshot) -> None:
        mujoco.mj_setState(self.model, self.data, snap.mj_state, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)
        ctypes.memmove(
            ctypes.addressof(self.ev), ctypes.addressof(snap.events), ctypes.sizeof(self.ev)
        )
        self.run_state = copy.copy(snap.run)
        self._bufs[:] = snap.bufs
        self._ring[:] = snap.ring
        self._v_d = snap.v_d  # the ramp's progress

    # ------------------------------------------------------------------ stepping
    def step(self) -> Event | None:
        """One step (shortened at an event); the event it lands on, if any."""
        return self._advance(math.inf, 1)

    def advance(self, t_stop: float) -> Event | None:
        """Step until ``time >= t_stop`` or an event, whichever comes first (or, with a
        ``sampler``, until it is full: then the return is None before t_stop)."""
        while self.data.time < t_stop:
            event = self._advance(t_stop, 1 << 62)
            if event is not None:
                return event
            if self.sampler is not None and self.sampler.full:
                break
        return None

    def sample_due(self) -> None:
        """Let the ``sampler`` take the current state if it is due (as after a step)."""
        sp = self.sampler
        if sp is None:
            return
        if self._lib is not None:
            self._lib.hop_sample_due(sp.address)
        else:
            self._py_sample_due(sp)

    def _advance(self, t_stop: float, max_steps: int) -> Event | None:
        with mjwarn.captured(self.mujoco_warnings):
            return self._advance_captured(t_stop, max_steps)

    def _advance_captured(self, t_stop: float, max_steps: int) -> Event | None:
        rs = self.run_state
        if rs.fall is not None:
            if not rs.fall_reported:  # recorded at an event landed by the last call
                rs.fall_reported = True
                return Event.FALL
            raise SimulationError(f"the hopper fell at t={rs.fall.time:.4f} s; reset first")
        sp = self.sampler
        if sp is not None and self._lib is not None:
            code = self._lib.hop_advance_sampled(sp.address, t_stop, max_steps)
        elif self._lib is not None:
            code = self._lib.hop_advance(*self._c_args, *self._c_arrays, t_stop, max_steps)
        else:
            code = self._py_advance(t_stop, max_steps)
        event = self._handle(code)
        if code not in (_RUNNING, _HEALTH) and self._flagged():
            self._check_health()  # the event landing's steps went unstable: raises
        if code != _RUNNING:  # event landing may have stepped back in time
            self.ev.t_step = self.data.time
        if sp is not None and code != _RUNNING:
            self.sample_due()  # the state the event was landed on (a step that was redone)
        return event

    def _handle(self, code: int) -> Event | None:
        """Land the event a stepping loop stopped at (see the module docstring)."""
        if code == _TOUCHDOWN:
            self._land_touchdown()
            return Event.TOUCHDOWN
        if code == _LIFTOFF:
            return self._land_liftoff()
        if code == _SPLIT:
            return Event.SPLIT_STANCE
        if code == _AIRBORNE:
            self._close_stride()
            return Event.LIFTOFF
        if code == _LIFTOFF_HERE:  # at the start of the step just taken
            mujoco.mj_setState(self.model, self.data, self._bufs[self.ev.flip], STATE_SPEC)
            self._close_stride()
            return Event.LIFTOFF
        if code == _HEALTH:
            self._check_health()
            if self.run_state.fall is None:
                return None
            self.run_state.fall_reported = True
            return Event.FALL
        return None

    # ---- the Python backend: the per-step loop that _core.c runs in C
    def _py_advance(self, t_stop: float, max_steps: int) -> int:
        ev, sp, d = self.ev, self.sampler, self.data
        for k in range(max_steps):
            if d.time >= t_stop or (sp is not None and sp.full):
                break
            if d.time < ev.t_step:  # MuJoCo reset the data after an instability
                return _HEALTH
            ev.t_step = d.time
            code = self._py_stance_step() if ev.phase else self._py_flight_step()
            ev.n_steps += 1
            ev.controls_changed = 0
            if code == _LIFTOFF:
                if sp is not None:
                    self._py_retract_row_at(sp, ev.t_step)
                return code
            # a split stance or the airborne fallback past a lift-off was none (see _core.c)
            if code in (_SPLIT, _AIRBORNE):
                if not self._py_liftoff_ahead():
                    return code
                if code == _SPLIT:
                    ev.n_split -= 1
                return _LIFTOFF
            if code != _RUNNING:
                return code
            if ev.n_steps % CHECK_EVERY == 0 and self._unhealthy():
                return _HEALTH
            sampling = sp is not None and d.time >= sp.grid.due and not sp.full
            fills = sampling and sp is not None and sp.grid.n_rows + 1 >= sp.grid.cap
            stopping = d.time >= t_stop or k + 1 >= max_steps or fills
            if stopping and self._py_liftoff_ahead():
                return _LIFTOFF
            if sampling:
                assert sp is not None
                self._py_sample_due(sp)
        return _HEALTH if self._flagged() else _RUNNING  # see the end of advance in _core.c

    @staticmethod
    def _py_retract_row_at(sp: Sampler, t: float) -> None:
        """retract_row_at of _core.c: take back a row taken at t, past the lift-off just seen."""
        g = sp.grid
        if g.n_rows == 0 or sp.rows[g.n_rows - 1, 0] != t:
            return
        g.n_rows -= 1
        g.k, g.due = g.k_prev, g.due_prev

    def _py_liftoff_ahead(self) -> bool:
        """liftoff_ahead of _core.c: is the current state already past a lift-off? (The next
        stance step's own test, made before the state is handed out; see there.)"""
        m, d, ev = self.model, self.data, self.ev
        if not ev.phase or d.time - ev.t_touchdown < LIFTOFF_GUARD:
            return False
        nxt = self._bufs[1 - ev.flip]
        mujoco.mj_getState(m, d, nxt, STATE_SPEC)
        if self._force_here() > 0.0:
            mujoco.mj_setState(m, d, nxt, STATE_SPEC)
            return False
        ev.flip ^= 1
        ev.n_steps += 1  # the step that saw the lift-off, as _py_stance_step counts it
        return True

    def _py_sample_due(self, sp: Sampler) -> None:
        """hop_sample_due of _core.c: the row and the grid step, with the same operations."""
        g, d = sp.grid, self.data
        t = d.time
        if t < g.due or g.n_rows >= g.cap:
            return
        p = sp.probe
        p.qpos[:] = d.qpos
        p.qvel[:] = d.qvel
        for stage in Sampler.STAGES:
            stage(self.model, p)
        x_G, z_G = p.subtree_com[ROOT_BODY, 0], p.subtree_com[ROOT_BODY, 2]
        xdot_G, zdot_G = p.subtree_linvel[ROOT_BODY, 0], p.subtree_linvel[ROOT_BODY, 2]
        M = self.mass
        Pi_A = Pi_A_from(
            p.subtree_angmom[ROOT_BODY, 1], x_G - p.qpos[0], z_G - p.qpos[1], M * xdot_G, M * zdot_G
        )
        E = p.energy[0] + p.energy[1]
        sp.rows[g.n_rows] = np.concatenate(
            [
                [t],
                d.qpos,
                d.qvel,
                self.applied_torques(),
                [self.ev.K_v, self.ev.phase, x_G, xdot_G, Pi_A, E],
            ]
        )
        g.n_rows += 1
        g.k_prev, g.due_prev = g.k, g.due
        k = g.k + 1
        while k / g.rate - g.half <= t:
            k += 1
        g.k = k
        g.due = k / g.rate - g.half

    def _torques(self) -> tuple[float, float, float]:
        """The law of the current phase at the current state (after ``mj_step1``), plus
        ``extra_torque``: eqs. (11)-(14) in flight, (15)-(17) in stance."""
        d, ev = self.data, self.ev
        if not self._const.law_enabled:
            law: tuple[float, float, float] = (0.0, 0.0, 0.0)
        elif ev.phase:
            qpos, qvel = d.qpos, d.qvel
            E = d.energy[0] + d.energy[1]
            law = stance_torques(self.gains, qpos[3], qpos[4], qpos[5], qvel[5], E)
        else:
            law = self._flight_law(self._com())
        extra = ev.extra
        return law[0] + extra[0], law[1] + extra[1], law[2] + extra[2]

    def _flight_law(
        self, cm: tuple[float, float, float, float, float]
    ) -> tuple[float, float, float]:
        qpos, qvel = self.data.qpos, self.data.qvel
        x_G, xdot_G, _, _, Pi_A = cm
        return flight_torques(
            self.gains, qvel[3], qvel[4], qpos[0], qvel[0], x_G, xdot_G, Pi_A, self.ev.K_v
        )

    def _com(self) -> tuple[float, float, float, float, float]:
        """x_G, xdot_G, z_G, zdot_G, Pi_A (see :mod:`mjhop.quantities`)."""
        m, d = self.model, self.data
        mujoco.mj_subtreeVel(m, d)
        x_G, _, z_G = d.subtree_com[ROOT_BODY]
        xdot_G, _, zdot_G = d.subtree_linvel[ROOT_BODY]
        M = self.mass
        Pi_A = Pi_A_from(
            d.subtree_angmom[ROOT_BODY, 1], x_G - d.qpos[0], z_G - d.qpos[1], M * xdot_G, M * zdot_G
        )
        return x_G, xdot_G, z_G, zdot_G, Pi_A

    def _set_ctrl(self, tau: tuple[float, ...]) -> None:
        ctrl = self.data.ctrl
        ctrl[0], ctrl[1], ctrl[2] = tau

    def _py_flight_step(self) -> int:
        m, d, ev = self.model, self.data, self.ev
        cur = self._bufs[ev.flip]
        if ev.armed:
            mujoco.mj_getState(m, d, cur, STATE_SPEC)
        mujoco.mj_step1(m, d)
        cm = self._com()
        if self._const.law_enabled:
            law = self._flight_law(cm)
        else:
            law = (0.0, 0.0, 0.0)
        extra = ev.extra
        self._set_ctrl((law[0] + extra[0], law[1] + extra[1], law[2] + extra[2]))
        z_A, z_G, zdot_G = d.qpos[1], cm[2], cm[3]
        if z_A > ev.toe_apex:
            ev.toe_apex = z_A
        if z_G > ev.com_apex:
            ev.com_apex = z_G
        if not ev.armed and z_A > self._const.ground and zdot_G <= 0.0:
            ev.armed = 1
            mujoco.mj_getState(m, d, cur, STATE_SPEC)
        mujoco.mj_step2(m, d)
        return _TOUCHDOWN if ev.armed and d.qpos[1] < self._const.ground else _RUNNING

    def _py_stance_step(self) -> int:
        m, d, ev = self.model, self.data, self.ev
        guarded = d.time - ev.t_touchdown < LIFTOFF_GUARD
        ev.flip ^= 1
        mujoco.mj_getState(m, d, self._bufs[ev.flip], STATE_SPEC)
        self._controlled_step()
        # the force is that at the step's start: the lift-off lies in the previous step, or at
        # that start if the caller has just changed the torques (see _core.c)
        if not guarded and self._rigid_normal_force() <= 0.0:
            return _LIFTOFF_HERE if ev.controls_changed else _LIFTOFF
        self._py_track_stance()
        if d.qpos[1] > self._const.ground + AIRBORNE_HEIGHT:  # thrown off: the stance ends here
            return _AIRBORNE
        if self._normal_force() > 0.0:
            ev.soft_lost = 0
        elif not ev.soft_lost:
            ev.soft_lost = 1
            ev.t_soft_lost = d.time
            if not guarded:  # in the guard window it is the first contact step's bounce
                ev.n_split += 1
                return _SPLIT
        elif d.time - ev.t_soft_lost > MAX_AIRBORNE:
            return _AIRBORNE
        return _RUNNING

    def _py_track_stance(self) -> None:
        """Rebound, penetration and the slip ring: samples older than SLIP_END_MARGIN can no
        longer lie within it of the lift-off, so they fold into a running maximum."""
        d, ev = self.data, self.ev
        t, z_A, zdot_A = d.time, d.qpos[1], d.qvel[1]
        if t - ev.t_touchdown <= REBOUND_WINDOW and zdot_A > ev.rebound:
            ev.rebound = zdot_A
        h = self._const.ground
        if h - z_A > ev.penetration:
            ev.penetration = h - z_A
        rolling = self.params.tip_radius * (d.qpos[2] - ev.th1_td)
        slip = abs(d.qpos[0] - ev.x_A_td + rolling)
        ring_t, ring_s, cap = self._ring[0], self._ring[1], self._const.ring_cap
        while ev.ring_len > 0 and ring_t[ev.ring_head] <= t - SLIP_END_MARGIN:
            if ring_s[ev.ring_head] > ev.slip_old_max:
                ev.slip_old_max = ring_s[ev.ring_head]
            ev.ring_head = (ev.ring_head + 1) % cap
            ev.ring_len -= 1
        if ev.ring_len < cap:
            tail = (ev.ring_head + ev.ring_len) % cap
            ring_t[tail] = t
            ring_s[tail] = slip
            ev.ring_len += 1

    def _flagged(self) -> bool:
        """MuJoCo set a warning, or the state is not finite."""
        d = self.data
        return bool(
            d.warning.number.any()
            or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
        )

    def _unhealthy(self) -> bool:
        d = self.data
        if self._flagged():
            return True
        if np.abs(d.qvel[2:]).max() > OMEGA_MAX:
            return True
        z = d.site_xpos[[self._const.site_B, self._const.site_C, self._const.site_D], 2]
        h = self._const.ground
        return bool(z.min() < h or z[2] < h + HIP_MIN_HEIGHT)

    # ---- event location, shared by both backends
    def _controlled_step(self, h: float | None = None) -> None:
        """mj_step1, the law, mj_step2; with step length h if given."""
        m, d = self.model, self.data
        if h is not None:
            m.opt.timestep = h
        try:
            if self._lib is not None:
                self._lib.hop_controlled_step(*self._c_args)
            else:
                mujoco.mj_step1(m, d)
                self._set_ctrl(self._torques())
                mujoco.mj_step2(m, d)
        finally:
            m.opt.timestep = self.dt

    def _land_touchdown(self) -> None:
        """F2G (eq. 4): shorten the step that crossed the ground z_A = h to end at
        z_A = h + TOUCHDOWN_TARGET."""
        m, d, ev = self.model, self.data, self.ev
        target = self._const.ground + TOUCHDOWN_TARGET
        if d.qpos[1] < target:
            a = float(d.qacc[1])
            mujoco.mj_setState(m, d, self._bufs[ev.flip], STATE_SPEC)
            z0, v0 = float(d.qpos[1]), float(d.qvel[1])
            # Euler: z(h) = z0 + h (v0 + h a); solve z(h) = target for the root in (0, dt].
            c = z0 - target
            disc = v0 * v0 - 4.0 * a * c
            h = 2.0 * c / (-v0 + math.sqrt(max(disc, 0.0)))
            self._controlled_step(min(max(h, 0.0), self.dt))
        ev.phase = int(Phase.STANCE)
        ev.armed = 0
        ev.soft_lost = 0
        ev.t_touchdown = float(d.time)
        ev.x_A_td = float(d.qpos[0])
        ev.th1_td = float(d.qpos[2])
        ev.rebound = 0.0
        ev.penetration = 0.0
        ev.slip_old_max = 0.0
        ev.ring_head = ev.ring_len = 0

    def _rigid_normal_force(self) -> float:
        """-lambda_z of eq. (9) at the state of the last ``mj_fwdAcceleration``: with the
        constraint Jacobian G = [I_2 0], lambda = (G H^-1 G^T)^-1 G qacc_smooth."""
        if self._lib is not None:
            return float(self._lib.hop_rigid_normal_force(*self._c_args[:2]))
        m, d = self.model, self.data
        y = np.zeros((2, m.nv))
        y[0, 0] = y[1, 1] = 1.0
        x = np.empty_like(y)
        mujoco.mj_solveM(m, d, x, y)
        A00, A10, A01, A11 = x[0, 0], x[0, 1], x[1, 0], x[1, 1]
        det = A00 * A11 - A01 * A10
        return -float((-A10 * d.qacc_smooth[0] + A00 * d.qacc_smooth[1]) / det)

    def _normal_force(self) -> float:
        """Normal contact force MuJoCo computed in the last step (at the step's start state)."""
        d = self.data
        return float(d.efc_force[0]) if d.nefc > 0 else 0.0

    def _force_after(self, start: np.ndarray, h: float) -> float:
        """The rigid-contact normal force at the state reached from ``start`` by a stance step
        of length h, evaluated with the stance torques there."""
        mujoco.mj_setState(self.model, self.data, start, STATE_SPEC)
        self._controlled_step(h)
        return self._force_here()

    def _force_here(self) -> float:
        """The rigid-contact normal force at the current state with the stance torques there
        (the first half of a stance step: mj_step1, the law, the smooth acceleration)."""
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)
        if self._lib is not None:
            self._lib.hop_torques(*self._c_args)
        else:
            self._set_ctrl(self._torques())
        mujoco.mj_fwdActuation(m, d)
        mujoco.mj_fwdAcceleration(m, d)
        return self._rigid_normal_force()

    def _land_liftoff(self) -> Event:
        """G2F (eq. 7): bisect the previous step's length on "rigid normal force > 0" and land
        on the lift-off."""
        m, d = self.model, self.data
        start = self._bufs[1 - self.ev.flip].copy()
        lo, hi = 0.0, self.dt
        for _ in range(LIFTOFF_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            if self._force_after(start, mid) > 0.0:
                lo = mid
            else:
                hi = mid
        mujoco.mj_setState(m, d, start, STATE_SPEC)
        self._controlled_step(hi)
        self._close_stride()
        return Event.LIFTOFF

    def _close_stride(self) -> None:
        """G2F (eqs. 8, 18, 22): close the stride record and update K_v."""
        m, d, ev, rs = self.model, self.data, self.ev, self.run_state
        mujoco.mj_kinematics(m, d)  # the landing step left subtree_com at its start state
        mujoco.mj_comPos(m, d)
        t = float(d.time)
        x_G = float(d.subtree_com[ROOT_BODY, 0])
        T = t - rs.t_prev_liftoff
        v_d = self.v_d
        s = sigma(x_G, rs.x_G_prev_liftoff, T, v_d)
        ev.K_v = float(K_v_update(ev.K_v, s, self.gains.P_sigma))
        if self._ramp_rate > 0.0:
            self._ramp_step()
        rs.n_strides += 1
        rs.n_short = rs.n_short + 1 if T < MIN_PERIOD else 0
        if rs.n_short >= COLLAPSE_STRIDES and rs.fall is None:
            rs.fall = Fall(
                t, f"{rs.n_short} strides in a row shorter than {MIN_PERIOD} s", "collapsed"
            )
        self.last_stride = StrideRecord(
            index=rs.n_strides,
            t_liftoff=t,
            period=T,
            toe_apex=ev.toe_apex,
            com_apex=ev.com_apex,
            speed=(x_G - rs.x_G_prev_liftoff) / T,
            sigma=float(s),
            K_v=ev.K_v,
            flight_time=ev.t_touchdown - rs.t_prev_liftoff,
            stance_time=t - ev.t_touchdown,
            v_d=v_d,
        )
        self.last_impact = self._impact_record(t)
        ev.phase = int(Phase.FLIGHT)
        rs.t_prev_liftoff = t
        rs.x_G_prev_liftoff = x_G
        ev.toe_apex = ev.com_apex = -math.inf

    def _ramp_step(self) -> None:
        gap = self.v_target - self._v_d
        if abs(gap) < RAMP_SNAP:
            self._v_d = self.v_target
        else:
            self._v_d += max(-self._ramp_rate, min(self._ramp_rate, RAMP_GAIN * gap))

    def _impact_record(self, t_end: float) -> ImpactRecord:
        ev = self.ev
        cap = self._const.ring_cap
        idx = [(ev.ring_head + k) % cap for k in range(ev.ring_len)]
        recent = [self._ring[1, i] for i in idx if self._ring[0, i] <= t_end - SLIP_END_MARGIN]
        slip = max([ev.slip_old_max, *recent])
        return ImpactRecord(ev.t_touchdown, ev.rebound, float(slip), ev.penetration)

    def _check_health(self) -> None:
        """Raise on a MuJoCo instability or a non-finite state; record a fall."""
        d = self.data
        if self._flagged():
            names = [mujoco.mjtWarning(i).name for i, w in enumerate(d.warning) if w.number > 0]
            text = f": {self.mujoco_warnings[-1].strip()}" if self.mujoco_warnings else ""
            raise SimulationError(
                f"MuJoCo instability at t={max(d.time, self.ev.t_step):.6f} s "
                f"(warnings: {names or 'none'}; "
                f"state finite: {bool(np.all(np.isfinite(d.qpos)))}){text}"
            )
        c = self._const
        for name, i in zip("BCD", (c.site_B, c.site_C, c.site_D)):
            if d.site_xpos[i, 2] < c.ground:
                self.run_state.fall = Fall(
                    float(d.time), f"point {name} below the ground", "below_ground"
                )
                return
        if d.site_xpos[c.site_D, 2] < c.ground + HIP_MIN_HEIGHT:
            reason = f"hip D less than {HIP_MIN_HEIGHT} m above the ground"
            self.run_state.fall = Fall(float(d.time), reason, "hip_low")
            return
        for name, rate in zip(("th1", "th12", "th23", "th_r"), d.qvel[2:]):
            if abs(rate) > OMEGA_MAX:
                self.run_state.fall = Fall(
                    float(d.time),
                    f"joint {name} at {rate:.0f} rad/s (limit {OMEGA_MAX:.0f})",
                    "runaway",
                )
                return

    # ------------------------------------------------------------------ runs
    def stride_map(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideRecord]:
        """Poincare map at lift-off: x_hat (taken as a lift-off) -> the next lift-off state."""
        self.reset(x_hat)
        while True:
            event = self.advance(MAX_STRIDE_TIME)
            if event is Event.LIFTOFF:
                assert self.last_stride is not None
                return self.x_hat(), self.last_stride
            if event is Event.FALL:
                assert self.fall is not None
                raise FallError(f"fell during the stride at v_d={self.v_d}: {self.fall.reason}")
            if event is None:
                raise FallError(f"no lift-off within {MAX_STRIDE_TIME} s at v_d={self.v_d}")

    def run(self, hops: int) -> RunResult:
        """Step until ``hops`` lift-offs (or a fall) and collect the records."""
        if hops < 1:
            raise ValueError(f"hops={hops} must be a positive number of strides")
        strides: list[StrideRecord] = []
        impacts: list[ImpactRecord] = []
        t_limit = self.data.time + MAX_STRIDE_TIME * hops
        while len(strides) < hops:
            event = self.advance(t_limit)
            if event is Event.LIFTOFF:
                assert self.last_stride is not None and self.last_impact is not None
                strides.append(self.last_stride)
                impacts.append(self.last_impact)
            elif event is Event.FALL:
                break
            elif event is None:
                raise SimulationError(f"no progress: {len(strides)} strides by t={t_limit} s")
        return RunResult(self.v_target, hops, strides, impacts, self.fall, int(self.ev.n_split))


class Sampler:
    """Samples a simulator's state on the time grid k / rate (k = 0, 1, ...) from inside its
    stepping loop: set ``sim.sampler`` to it. The grid time t_k is taken at the end of the first
    step that ends at or after t_k - dt/2 (after an event step, at the state it was landed on).
    A row is [time, qpos, qvel, applied torques (:meth:`Simulator.applied_torques`), K_v, phase,
    x_G, xdot_G, Pi_A, E], the derived
    quantities as :mod:`mjhop.quantities` gives them after ``mj_forward`` (computed on a
    separate ``MjData``). No row lies past a lift-off: one taken at the state where the next
    step sees a lift-off (seen one step late, and landed in the step before) is taken back,
    and the last row before a return is tested at once. Up to ``cap`` rows are kept;
    ``advance`` returns early (None) when it is full, and :meth:`take` empties it, so the
    caller's loop must take the rows (``run`` and ``stride_map`` do not: detach the sampler,
    ``sim.sampler = None``, before them)."""

    #: the stages of ``mj_forward`` that the derived quantities need (hop_sample_due)
    STAGES = (
        mujoco.mj_kinematics,
        mujoco.mj_comPos,
        mujoco.mj_energyPos,
        mujoco.mj_crb,
        mujoco.mj_comVel,
        mujoco.mj_energyVel,
        mujoco.mj_subtreeVel,
    )

    def __init__(self, sim: Simulator, rate: float, cap: int = 256) -> None:
        if not (math.isfinite(rate) and rate > 0) or cap < 1:
            raise ValueError(f"rate={rate!r} must be a positive rate in Hz, cap={cap} >= 1")
        m = sim.model
        self.row_len = 1 + m.nq + m.nv + m.nu + 6
        self.rows = np.zeros((cap, self.row_len))
        self.probe = mujoco.MjData(m)
        half = 0.5 * sim.dt
        bufs, ring_t, ring_s = sim._c_arrays
        self.grid = HopSampler(
            m=m._address,
            d=sim.data._address,
            c=ctypes.addressof(sim._const),
            s=ctypes.addressof(sim.ev),
            bufs=ctypes.cast(bufs, ctypes.c_void_p),
            ring_t=ctypes.cast(ring_t, ctypes.c_void_p),
            ring_s=ctypes.cast(ring_s, ctypes.c_void_p),
            rows=self.rows.ctypes.data,
            probe=self.probe._address,
            rate=float(rate),
            half=half,
            due=-half,
            due_prev=-half,
            k=0,
            k_prev=0,
            row_len=self.row_len,
            cap=cap,
            n_rows=0,
        )
        self.address = ctypes.addressof(self.grid)
        self._sim = sim  # keeps the arrays the pointers point into alive

    @property
    def due(self) -> float:
        """The time from which the next grid time is due."""
        return float(self.grid.due)

    @property
    def full(self) -> bool:
        return self.grid.n_rows >= self.grid.cap

    def take(self) -> list[list[float]]:
        """The rows taken since the last call (as lists of floats), oldest first."""
        n = self.grid.n_rows
        self.grid.n_rows = 0
        return self.rows[:n].tolist()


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
            "fall": asdict(self.fall) if self.fall else None,
            "split_stances": self.split_stances,
            "strides": [asdict(s) for s in self.strides],
            "impacts": [asdict(i) for i in self.impacts],
            "summary": self.summary(),
        }


def _worst(impacts: list[ImpactRecord]) -> dict[str, float]:
    keys = ("rebound_speed", "slip", "penetration")
    return {k: max((getattr(i, k) for i in impacts), default=math.nan) for k in keys}
