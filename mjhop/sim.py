"""Event-located simulation of the hopper in MuJoCo (Sec. 2.2).

MuJoCo advances with its fixed step, except that a touchdown (F2G, eq. 4: z_A crosses 0
downwards) and a lift-off (G2F, eq. 7: the vertical contact force reaches 0) are each landed on
by a shortened step. The controller phase switches exactly there, and K_v jumps at lift-off by
eq. (22). Without this the event times, and with them the torque switch, are quantized to the
step, and a finite-difference Poincare map has jumps (see DESIGN.md, "Event location").

The controller runs between ``mj_step1`` and ``mj_step2`` (where MuJoCo's control callback runs),
so several simulators in one process never share state. Event policy (all times in seconds):

* touchdown is armed once the foot is airborne after the CoM apex (z_A > 0, zdot_G <= 0): at a
  soft-contact lift-off the tiptoe is still slightly below z = 0;
* the shortened touchdown step aims at z_A = ``TOUCHDOWN_TARGET`` (just below 0), so that
  rounding cannot decide whether the next step sees the contact; in flight the Euler step is
  quadratic in its length, so the root is exact;
* lift-off is tested from ``LIFTOFF_GUARD`` after touchdown on (the first contact step can
  reverse the tip velocity for one step); the force is the one MuJoCo computes at the end of a
  step with the stance torques, and the step length is bisected on "normal force > 0";
* a split stance: if the contact force comes back within ``MIN_FLIGHT`` of a located lift-off
  (soft contact can let go for a fraction of a millisecond when the ground force dips in
  mid-stance; the rigid model has no such event), the loss of contact is counted and the stance
  goes on, with no phase switch and no K_v update. The look-ahead that decides this is rolled
  back, so a caller never sees its steps.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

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
MIN_FLIGHT = 0.002
LIFTOFF_BISECTIONS = 40
REBOUND_WINDOW = 0.020
SLIP_END_MARGIN = 0.005
#: A fall: the hip D below this height (m), or the ankle, knee or hip below the ground.
HIP_MIN_HEIGHT = 0.4
#: Fall and finiteness checks run every this many steps (1 ms at dt = 1e-4).
CHECK_EVERY = 10
#: A stride longer than this (s) means the hopper is stuck (no lift-off or no touchdown).
MAX_STRIDE_TIME = 5.0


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
    and ``K_v`` the value after the update (22).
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
    time: float
    reason: str


@dataclass
class _Events:
    """The controller's and the event detector's discrete state (saved with MuJoCo's)."""

    phase: Phase = Phase.FLIGHT
    K_v: float = 0.0
    t_prev_liftoff: float = 0.0
    x_G_prev_liftoff: float = 0.0
    armed: bool = False
    ignore_liftoff: bool = False
    n_strides: int = 0
    n_split: int = 0
    n_steps: int = 0
    t_touchdown: float = 0.0
    x_A_td: float = 0.0
    th1_td: float = 0.0
    toe_apex: float = -math.inf
    com_apex: float = -math.inf
    rebound: float = 0.0
    penetration: float = 0.0
    slip_t: list[float] = field(default_factory=list)
    slip: list[float] = field(default_factory=list)
    fall: Fall | None = None


@dataclass(frozen=True)
class Snapshot:
    """A complete simulator state: MuJoCo's integration state and the event state."""

    mj_state: np.ndarray
    events: _Events


class Simulator:
    """The hopper in MuJoCo with the paper's controller and event-located phase switches.

    ``Simulator(gains, v_d)`` loads ``assets/hopper.xml`` (or ``xml_path``; or a compiled
    ``model``, which is copied: the simulator changes its time step at events).
    """

    def __init__(
        self,
        gains: Gains | None = None,
        v_d: float = 0.0,
        *,
        model: mujoco.MjModel | None = None,
        xml_path: str | Path | None = None,
    ) -> None:
        if not math.isfinite(v_d):
            raise ValueError(f"v_d={v_d!r} must be a finite speed in m/s")
        self.model = copy.deepcopy(model) if model is not None else load_model(xml_path)
        self.params = HopperParams.from_model(self.model)
        self.data = mujoco.MjData(self.model)
        self.gains = gains if gains is not None else Gains()
        self.v_d = float(v_d)
        self.dt = float(self.model.opt.timestep)
        self.mass = float(self.model.body_subtreemass[ROOT_BODY])
        n = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self._buf = [np.empty(n), np.empty(n)]
        self._fall_sites = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, s) for s in ("B", "C", "D")
        ]
        self.ev = _Events()
        self.last_stride: StrideRecord | None = None
        self.last_impact: ImpactRecord | None = None

    # ------------------------------------------------------------------ state
    def reset(self, x_hat: np.ndarray, phase: Phase = Phase.FLIGHT) -> None:
        """Start from x_hat = [q, qdot, K_v] at time 0, taken as a lift-off (its x_G and time are
        the previous lift-off for sigma, eq. 18)."""
        x_hat = np.asarray(x_hat, dtype=float)
        if x_hat.shape != (N_HAT,) or not np.all(np.isfinite(x_hat)):
            raise ValueError(f"x_hat must be {N_HAT} finite numbers, got shape {x_hat.shape}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = x_hat[:N_Q]
        d.qvel[:] = x_hat[N_Q : 2 * N_Q]
        mujoco.mj_forward(m, d)
        self.ev = _Events(
            phase=phase, K_v=float(x_hat[-1]), x_G_prev_liftoff=float(d.subtree_com[ROOT_BODY, 0])
        )
        self.last_stride = None
        self.last_impact = None

    def x_hat(self) -> np.ndarray:
        """The augmented state [q, qdot, K_v] (eq. 23)."""
        return np.concatenate([self.data.qpos, self.data.qvel, [self.ev.K_v]])

    @property
    def phase(self) -> Phase:
        return self.ev.phase

    @property
    def K_v(self) -> float:
        return self.ev.K_v

    @property
    def time(self) -> float:
        return float(self.data.time)

    def save(self) -> Snapshot:
        state = np.empty_like(self._buf[0])
        mujoco.mj_getState(self.model, self.data, state, STATE_SPEC)
        return Snapshot(state, copy.deepcopy(self.ev))

    def restore(self, snap: Snapshot) -> None:
        mujoco.mj_setState(self.model, self.data, snap.mj_state, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)
        self.ev = copy.deepcopy(snap.events)

    # ------------------------------------------------------------------ stepping
    def step(self) -> Event | None:
        """One step (shortened at an event); the event it lands on, if any."""
        if self.ev.fall is not None:
            raise SimulationError(f"the hopper fell at t={self.ev.fall.time:.4f} s; reset first")
        if self.ev.phase is Phase.FLIGHT:
            event = self._flight_step()
        else:
            event = self._stance_step()
        self.ev.n_steps += 1
        if event is None and self.ev.n_steps % CHECK_EVERY == 0:
            self._check_health()
            if self.ev.fall is not None:
                return Event.FALL
        return event

    def _torques(self) -> tuple[float, float, float]:
        """The control law of the current phase at the current state (after ``mj_step1``)."""
        d, ev, g = self.data, self.ev, self.gains
        qpos, qvel = d.qpos, d.qvel
        if ev.phase is Phase.STANCE:
            E = d.energy[0] + d.energy[1]
            return stance_torques(g, qpos[3], qpos[4], qpos[5], qvel[5], E)
        x_G, xdot_G, _, _, Pi_A = self._com()
        return flight_torques(g, qvel[3], qvel[4], qpos[0], qvel[0], x_G, xdot_G, Pi_A, ev.K_v)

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

    def _controlled_step(self, h: float | None = None) -> None:
        m, d = self.model, self.data
        if h is not None:
            m.opt.timestep = h
        try:
            mujoco.mj_step1(m, d)
            ctrl = d.ctrl
            ctrl[0], ctrl[1], ctrl[2] = self._torques()
            mujoco.mj_step2(m, d)
        finally:
            m.opt.timestep = self.dt

    def _flight_step(self) -> Event | None:
        m, d, ev = self.model, self.data, self.ev
        if ev.armed:
            mujoco.mj_getState(m, d, self._buf[0], STATE_SPEC)
        mujoco.mj_step1(m, d)
        x_G, xdot_G, z_G, zdot_G, Pi_A = self._com()
        g = self.gains
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        ctrl[0], ctrl[1], ctrl[2] = flight_torques(
            g, qvel[3], qvel[4], qpos[0], qvel[0], x_G, xdot_G, Pi_A, ev.K_v
        )
        z_A = qpos[1]
        if z_A > ev.toe_apex:
            ev.toe_apex = float(z_A)
        if z_G > ev.com_apex:
            ev.com_apex = float(z_G)
        if not ev.armed and z_A > 0.0 and zdot_G <= 0.0:
            ev.armed = True
            mujoco.mj_getState(m, d, self._buf[0], STATE_SPEC)
        mujoco.mj_step2(m, d)
        if ev.armed and qpos[1] < 0.0:
            self._land_touchdown()
            return Event.TOUCHDOWN
        return None

    def _land_touchdown(self) -> None:
        """Shorten the step that crossed z_A = 0 so that it ends at z_A = TOUCHDOWN_TARGET."""
        m, d, ev = self.model, self.data, self.ev
        if d.qpos[1] < TOUCHDOWN_TARGET:
            a = float(d.qacc[1])
            mujoco.mj_setState(m, d, self._buf[0], STATE_SPEC)
            z0, v0 = float(d.qpos[1]), float(d.qvel[1])
            # Euler: z(h) = z0 + h (v0 + h a); solve z(h) = target for the root in (0, dt].
            c = z0 - TOUCHDOWN_TARGET
            disc = v0 * v0 - 4.0 * a * c
            h = 2.0 * c / (-v0 + math.sqrt(max(disc, 0.0)))
            self._controlled_step(min(max(h, 0.0), self.dt))
        ev.phase = Phase.STANCE
        ev.armed = False
        ev.ignore_liftoff = False
        ev.t_touchdown = float(d.time)
        ev.x_A_td = float(d.qpos[0])
        ev.th1_td = float(d.qpos[2])
        ev.rebound = 0.0
        ev.penetration = 0.0
        ev.slip_t = []
        ev.slip = []

    def _normal_force(self) -> float:
        """Normal contact force MuJoCo computed in the last step (at the step's start state)."""
        d = self.data
        return float(d.efc_force[0]) if d.nefc > 0 else 0.0

    def _stance_step(self) -> Event | None:
        m, d, ev = self.model, self.data, self.ev
        guarded = d.time - ev.t_touchdown < LIFTOFF_GUARD
        self._buf.reverse()
        mujoco.mj_getState(m, d, self._buf[0], STATE_SPEC)
        self._controlled_step()
        self._track_stance()
        if guarded:
            return None
        force = self._normal_force()
        if ev.ignore_liftoff:
            if force > 0.0:
                ev.ignore_liftoff = False
            return None
        if force > 0.0:
            return None
        # The force at the start of this step (= end of the previous one) is zero: the lift-off
        # lies in the previous step, whose start state is self._buf[1].
        return self._land_liftoff()

    def _track_stance(self) -> None:
        d, ev = self.data, self.ev
        t, z_A, zdot_A = d.time, d.qpos[1], d.qvel[1]
        if t - ev.t_touchdown <= REBOUND_WINDOW and zdot_A > ev.rebound:
            ev.rebound = float(zdot_A)
        if -z_A > ev.penetration:
            ev.penetration = float(-z_A)
        ev.slip_t.append(float(t))
        rolling = self.params.tip_radius * (d.qpos[2] - ev.th1_td)
        ev.slip.append(float(d.qpos[0] - ev.x_A_td + rolling))

    def _force_after(self, start: np.ndarray, h: float) -> float:
        """Normal force at the state reached from ``start`` by a stance step of length h,
        evaluated with the stance torques there."""
        m, d = self.model, self.data
        mujoco.mj_setState(m, d, start, STATE_SPEC)
        self._controlled_step(h)
        mujoco.mj_step1(m, d)
        ctrl = d.ctrl
        ctrl[0], ctrl[1], ctrl[2] = self._torques()
        mujoco.mj_fwdActuation(m, d)
        mujoco.mj_fwdAcceleration(m, d)
        mujoco.mj_fwdConstraint(m, d)
        return float(d.efc_force[0]) if d.nefc > 0 else 0.0

    def _land_liftoff(self) -> Event:
        """Bisect the previous step's length on "normal force > 0", look ahead MIN_FLIGHT to
        tell a split stance from a lift-off, and land on the lift-off."""
        m, d, ev = self.model, self.data, self.ev
        start = self._buf[1].copy()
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
        here = self.save()
        if self._contact_returns():
            self.restore(here)
            ev = self.ev
            ev.ignore_liftoff = True
            ev.n_split += 1
            return Event.SPLIT_STANCE
        self.restore(here)
        self._close_stride()
        return Event.LIFTOFF

    def _contact_returns(self) -> bool:
        """Keep the stance law for MIN_FLIGHT: does the normal force come back?"""
        t_end = self.data.time + MIN_FLIGHT
        while self.data.time < t_end:
            self._controlled_step()
            if self._normal_force() > 0.0:
                return True
        return False

    def _close_stride(self) -> None:
        """G2F (eqs. 8, 18, 22): close the stride record and update K_v."""
        d, ev = self.data, self.ev
        t = float(d.time)
        x_G = float(d.subtree_com[ROOT_BODY, 0])
        T = t - ev.t_prev_liftoff
        s = sigma(x_G, ev.x_G_prev_liftoff, T, self.v_d)
        ev.K_v = float(K_v_update(ev.K_v, s, self.gains.P_sigma))
        ev.n_strides += 1
        self.last_stride = StrideRecord(
            index=ev.n_strides,
            t_liftoff=t,
            period=T,
            toe_apex=ev.toe_apex,
            com_apex=ev.com_apex,
            speed=(x_G - ev.x_G_prev_liftoff) / T,
            sigma=float(s),
            K_v=ev.K_v,
            flight_time=ev.t_touchdown - ev.t_prev_liftoff,
            stance_time=t - ev.t_touchdown,
        )
        self.last_impact = self._impact_record(t)
        ev.phase = Phase.FLIGHT
        ev.t_prev_liftoff = t
        ev.x_G_prev_liftoff = x_G
        ev.toe_apex = -math.inf
        ev.com_apex = -math.inf

    def _impact_record(self, t_end: float) -> ImpactRecord:
        ev = self.ev
        slips = [abs(s) for tt, s in zip(ev.slip_t, ev.slip) if tt <= t_end - SLIP_END_MARGIN]
        return ImpactRecord(ev.t_touchdown, ev.rebound, max(slips, default=0.0), ev.penetration)

    def _check_health(self) -> None:
        d, ev = self.data, self.ev
        if d.warning.number.any() or not (
            math.isfinite(float(d.qpos.sum())) and math.isfinite(float(d.qvel.sum()))
        ):
            names = [w.name for w, s in zip(mujoco.mjtWarning, d.warning) if s.number > 0]
            raise SimulationError(
                f"MuJoCo instability at step {ev.n_steps} (warnings: {names or 'none'}; "
                f"state finite: {bool(np.all(np.isfinite(d.qpos)))})"
            )
        xpos = d.site_xpos
        for name, i in zip("BCD", self._fall_sites):
            if xpos[i, 2] < 0.0:
                ev.fall = Fall(float(d.time), f"point {name} below the ground")
                return
        if xpos[self._fall_sites[2], 2] < HIP_MIN_HEIGHT:
            ev.fall = Fall(float(d.time), f"hip D below {HIP_MIN_HEIGHT} m")

    # ------------------------------------------------------------------ runs
    def advance(self, t_stop: float) -> Event | None:
        """Step until ``time >= t_stop`` or an event, whichever comes first."""
        while self.data.time < t_stop:
            event = self.step()
            if event is not None:
                return event
        return None

    def stride_map(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideRecord]:
        """Poincare map at lift-off: x_hat (taken as a lift-off) -> the next lift-off state."""
        self.reset(x_hat)
        while True:
            event = self.step()
            if event is Event.LIFTOFF:
                assert self.last_stride is not None
                return self.x_hat(), self.last_stride
            if event is Event.FALL:
                assert self.ev.fall is not None
                raise FallError(f"fell during the stride at v_d={self.v_d}: {self.ev.fall.reason}")
            if self.data.time > MAX_STRIDE_TIME:
                raise FallError(f"no lift-off within {MAX_STRIDE_TIME} s at v_d={self.v_d}")

    def run(self, hops: int) -> RunResult:
        """Step until ``hops`` lift-offs (or a fall) and collect the records."""
        if hops < 1:
            raise ValueError(f"hops={hops} must be a positive number of strides")
        strides: list[StrideRecord] = []
        impacts: list[ImpactRecord] = []
        t_limit = self.data.time + MAX_STRIDE_TIME * hops
        while len(strides) < hops:
            event = self.step()
            if event is Event.LIFTOFF:
                assert self.last_stride is not None and self.last_impact is not None
                strides.append(self.last_stride)
                impacts.append(self.last_impact)
            elif event is Event.FALL:
                break
            if self.data.time > t_limit:
                raise SimulationError(f"no progress: {len(strides)} strides by t={t_limit} s")
        return RunResult(self.v_d, hops, strides, impacts, self.ev.fall, self.ev.n_split)


@dataclass(frozen=True)
class RunResult:
    """The records of a run, with the summary of ``mjhop run --json`` (README: "Run output")."""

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
