"""Event landing for :class:`~mjhop.sim.Simulator` (:class:`Landing`, a part the simulator
owns): the touchdown and lift-off steps shortened onto the events (F2G, eq. 4; G2F, eqs. 7-9;
the steps themselves are the core's ``land_*``, in C or in Python), the stride records closed at
lift-off with the K_v update (eqs. 18, 22), and the fall checks (see :mod:`mjhop.sim` for the
policy)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from mjhop.control import K_v_update, Phase, sigma
from mjhop.quantities import ROOT_BODY
from mjhop.sim.backends.core import Core, Workspace
from mjhop.sim.backends.layout import Code
from mjhop.sim.backends.pycore import flagged
from mjhop.sim.policy import (
    COLLAPSE_STRIDES,
    HIP_MIN_HEIGHT,
    MIN_PERIOD,
    OMEGA_MAX,
    SLIP_END_MARGIN,
    STATE_SPEC,
)
from mjhop.sim.records import Event, Fall, ImpactRecord, SimulationError, StrideRecord
from mjhop.sim.settings import SimSettings
from mjhop.transition import Transition


@dataclass
class RunState:
    """Stride-level state kept in Python: the previous lift-off (eq. 18), counters, the fall.

    Parameters
    ----------
    t_prev_liftoff
        Time of the previous lift-off, or of the run's start (s).
    x_G_prev_liftoff
        x_G at the previous lift-off (m), the reference of sigma (eq. 18).
    n_strides
        Strides closed since the run's start.
    fall
        The recorded fall, or ``None``.
    fall_reported
        Whether the fall has been returned as ``Event.FALL``.
    n_short
        Strides in a row shorter than ``MIN_PERIOD``.
    K_v_paper
        K_v after eq. (22) at the last lift-off, before the stride feedback's correction (m).
    n_saturated
        Lift-offs at which the stride feedback's box clipped the correction.
    transition
        The stride feedback's planned transition in progress (:mod:`mjhop.transition`), or
        ``None``.
    transition_start
        The lift-off (counted as ``n_strides`` there) at which it starts.
    """

    t_prev_liftoff: float = 0.0
    x_G_prev_liftoff: float = 0.0
    n_strides: int = 0
    fall: Fall | None = None
    #: the fall has been returned as Event.FALL (stepping on is then an error)
    fall_reported: bool = False
    #: strides in a row shorter than MIN_PERIOD
    n_short: int = 0
    #: K_v after eq. (22) at the last lift-off, before the stride feedback's correction
    K_v_paper: float = 0.0
    #: lift-offs at which the stride feedback's box clipped the correction
    n_saturated: int = 0
    #: the stride feedback's planned transition in progress, or None
    transition: Transition | None = None
    #: the lift-off (n_strides there) at which the transition starts
    transition_start: int = 0


class Landing:
    """The event landing of one simulator: lands the events the core stops at, closes the
    strides with the K_v update, and records a fall in :attr:`run_state`.

    Parameters
    ----------
    workspace
        The simulator's workspace.
    core
        The simulator's stepping core.
    dt
        The model's time step (s): the longest step, which a shortened step is cut from.
    settings
        The simulator's settings: the v_d and gains of the K_v update (whose ramp then takes
        its step).
    warnings
        The list the simulator's steps collect MuJoCo's warnings in; the last one is the text
        of a MuJoCo instability.
    """

    def __init__(
        self,
        workspace: Workspace,
        core: Core,
        dt: float,
        settings: SimSettings,
        warnings: list[str],
    ) -> None:
        self._ws = workspace
        self._core = core
        self._dt = dt
        self._settings = settings
        self._warnings = warnings
        self.run_state = RunState()
        self.last_stride: StrideRecord | None = None
        self.last_impact: ImpactRecord | None = None
        #: the stride feedback's correction du at the last lift-off (None without feedback)
        self.last_du: np.ndarray | None = None

    def start(self, x_G: float) -> None:
        """A run starts at a lift-off with the CoM at x_G (the reference of sigma, eq. 18).

        Parameters
        ----------
        x_G
            The CoM's horizontal position at the start (m).
        """
        self.run_state = RunState(x_G_prev_liftoff=x_G, K_v_paper=float(self._ws.ev.K_v))
        self.last_stride = None
        self.last_impact = None
        self.last_du = None

    def x_hat_paper(self) -> np.ndarray:
        """The lift-off state x_hat_k the stride feedback sees: [q, qdot, K_v] with K_v after
        eq. (22) and before the feedback's correction (valid at a lift-off).

        Returns
        -------
        numpy.ndarray
            x_hat_k, shape (13,).
        """
        d = self._ws.data
        return np.concatenate([d.qpos, d.qvel, [self.run_state.K_v_paper]])

    def arm_transition(self, transition: Transition | None, start: int) -> None:
        """Start a planned transition (:mod:`mjhop.transition`) at the lift-off counted
        ``start`` (``run_state.n_strides`` there), or end the one in progress (None).

        Parameters
        ----------
        transition
            The transition, one of the stride feedback's, or None.
        start
            Its first lift-off, as ``n_strides`` counts them (0: the start of the run).
        """
        self.run_state.transition = transition
        self.run_state.transition_start = start

    def apply_feedback(self) -> None:
        """The stride feedback at a lift-off (:mod:`mjhop.feedback`), after eq. (22) and the
        ramp's step: du_k = sat(-K(v_d) (x_hat_k - x_hat*(v_d))), or during a planned
        transition its k-th planned correction (:meth:`StrideFeedback.planned_correction
        <mjhop.feedback.StrideFeedback.planned_correction>`; the transition ends after its
        last lift-off or if v_d leaves its v_to); K_v = K_v(22) + du_Kv, and
        the coming stride's gains are :attr:`SimSettings.gains` plus their parts of du.
        Idempotent at one lift-off (it starts from K_v(22) each time), so a change of v_d at
        the lift-off may apply it again. Without a feedback it does nothing."""
        fb = self._settings.feedback
        if fb is None:
            return
        rs, v_d = self.run_state, self._settings.v_d
        tr, k = rs.transition, rs.n_strides - rs.transition_start
        if tr is not None and (k >= tr.strides or v_d != tr.v_to):
            rs.transition = tr = None
        if tr is not None and k >= 0:
            du, clipped = fb.planned_correction(tr, k, self.x_hat_paper(), v_d)
        else:
            du, clipped = fb.correction(self.x_hat_paper(), v_d)
        dK_v, _ = fb.split(du)
        self._ws.ev.K_v = self.run_state.K_v_paper + dK_v
        self._settings.apply_gains(fb.corrected_gains(self._settings.gains, du))
        self.last_du = du
        self.run_state.n_saturated += int(clipped)

    def land(self, code: Code) -> Event | None:
        """Land the event a stepping loop stopped at (see the module docstring of
        :mod:`mjhop.sim`).

        Parameters
        ----------
        code
            What the core's ``advance`` stopped at.

        Returns
        -------
        ~mjhop.sim.records.Event | None
            The event landed on (a fall as ``Event.FALL``), or ``None`` if there was none.

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            On a health stop at a MuJoCo instability or a non-finite state
            (:meth:`check_health`).
        """
        if code == Code.TOUCHDOWN:
            self._core.land_touchdown()
            return Event.TOUCHDOWN
        if code == Code.LIFTOFF:  # G2F (eq. 7): the lift-off bisected and landed by the core
            self._core.land_liftoff()
            self.close_stride()
            return Event.LIFTOFF
        if code == Code.STRIDE:  # a fleet's core has landed the lift-off
            self.close_stride()
            return Event.LIFTOFF
        if code == Code.SPLIT:
            return Event.SPLIT_STANCE
        if code == Code.AIRBORNE:
            self.close_stride()
            return Event.LIFTOFF
        if code == Code.LIFTOFF_HERE:  # at the start of the step just taken
            self._core.land_here()
            self.close_stride()
            return Event.LIFTOFF
        if code == Code.HEALTH:
            self.check_health()
            if self.run_state.fall is None:
                return None
            self.run_state.fall_reported = True
            return Event.FALL
        return None

    def _controlled_step(self, h: float) -> None:
        """mj_step1, the law, mj_step2, with step length h."""
        self._ws.model.opt.timestep = h
        try:
            self._core.controlled_step()
        finally:
            self._ws.model.opt.timestep = self._dt

    def force_after(self, start: np.ndarray, h: float) -> float:
        """The rigid-contact normal force at the state reached from ``start`` by a stance step
        of length h, evaluated with the stance torques there.

        Parameters
        ----------
        start
            A saved pre-step state (``STATE_SPEC``); the data is set to it.
        h
            The step length (s).

        Returns
        -------
        float
            The eq. (9) normal force (N).
        """
        mujoco.mj_setState(self._ws.model, self._ws.data, start, STATE_SPEC)
        self._controlled_step(h)
        return self._core.force_here()

    def close_stride(self, x_G: float | None = None) -> None:
        """G2F (eqs. 8, 18, 22): close the stride record and update K_v.

        Parameters
        ----------
        x_G
            The CoM's horizontal position at the lift-off (m), if the caller has it (the rigid
            engine, :mod:`mjhop.sim.rigid`); ``None``: from the data's kinematics.
        """
        ws, rs = self._ws, self.run_state
        m, d, ev = ws.model, ws.data, ws.ev
        if x_G is None:
            mujoco.mj_kinematics(m, d)  # the landing step left subtree_com at its start state
            mujoco.mj_comPos(m, d)
            x_G = float(d.subtree_com[ROOT_BODY, 0])
        t = float(d.time)
        T = t - rs.t_prev_liftoff
        v_d = self._settings.v_d
        s = sigma(x_G, rs.x_G_prev_liftoff, T, v_d)
        ev.K_v = float(K_v_update(ev.K_v, s, self._settings.gains.P_sigma))
        rs.K_v_paper = ev.K_v
        rs.n_strides += 1
        self._settings.ramp_step()
        self.apply_feedback()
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

    def _impact_record(self, t_end: float) -> ImpactRecord:
        ev, ring = self._ws.ev, self._ws.ring
        cap = self._ws.const.ring_cap
        idx = [(ev.ring_head + k) % cap for k in range(ev.ring_len)]
        recent = [ring[1, i] for i in idx if ring[0, i] <= t_end - SLIP_END_MARGIN]
        slip = max([ev.slip_old_max, *recent])
        return ImpactRecord(ev.t_touchdown, ev.rebound, float(slip), ev.penetration)

    def check_health(self) -> None:
        """Raise on a MuJoCo instability or a non-finite state; record a fall.

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            If MuJoCo set a warning or the state is not finite.
        """
        d, c = self._ws.data, self._ws.const
        if flagged(d):
            names = [mujoco.mjtWarning(i).name for i, w in enumerate(d.warning) if w.number > 0]
            text = f": {self._warnings[-1].strip()}" if self._warnings else ""
            raise SimulationError(
                f"MuJoCo instability at t={max(d.time, self._ws.ev.t_step):.6f} s "
                f"(warnings: {names or 'none'}; "
                f"state finite: {bool(np.all(np.isfinite(d.qpos)))}){text}"
            )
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
