"""The Python backend of :class:`~mjhop.sim.backends.core.Core`: the per-step loop that ``_core.c``
runs
in C, with the same floating-point operations in the same order (the readable spec of it). The
law is :mod:`mjhop.control`'s and the CoM motion :mod:`mjhop.quantities`'."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mjhop.control import Phase, flight_torques, mujoco_torques
from mjhop.quantities import ROOT_BODY, ComMotion, Pi_A_from, com_motion
from mjhop.sim.backends.core import Workspace
from mjhop.sim.backends.layout import Code
from mjhop.sim.policy import (
    AIRBORNE_HEIGHT,
    CHECK_EVERY,
    HIP_MIN_HEIGHT,
    LIFTOFF_GUARD,
    MAX_AIRBORNE,
    OMEGA_MAX,
    REBOUND_WINDOW,
    SLIP_END_MARGIN,
    STATE_SPEC,
)

if TYPE_CHECKING:
    from mjhop.sim.sampler import Sampler


def flagged(d: mujoco.MjData) -> bool:
    """MuJoCo set a warning, or the state is not finite.

    Parameters
    ----------
    d
        The MuJoCo data.

    Returns
    -------
    bool
        True if a warning is set or qpos or qvel has a non-finite entry.
    """
    return bool(
        d.warning.number.any() or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
    )


def applied_torques(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """(M_B, M_C, M_D) the motors applied in the last step: the controls within the torque
    limits, as MuJoCo clamps them.

    Parameters
    ----------
    m
        The MuJoCo model (the actuators' control ranges).
    d
        The MuJoCo data (the controls).

    Returns
    -------
    numpy.ndarray
        The applied torques (N m), shape (3,).
    """
    u = d.ctrl
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    return np.where(m.actuator_ctrllimited != 0, np.minimum(np.maximum(u, lo), hi), u)


class PyCore:
    """The per-step loop in Python on a workspace (see :class:`~mjhop.sim.backends.core.Core`).

    Parameters
    ----------
    ws
        The workspace it steps on.
    """

    def __init__(self, ws: Workspace) -> None:
        self.ws = ws

    # ---- the law
    def torques(self, cm: ComMotion | None = None) -> None:
        """The law of the current phase at the current state (after ``mj_step1``), plus the
        extra torques: eqs. (11)-(14) in flight, (15)-(17) in stance.

        Parameters
        ----------
        cm
            The CoM motion at this state, if the caller has it (the flight step does); then
            the phase must be flight.
        """
        ws = self.ws
        ev, d = ws.ev, ws.data
        if not ws.const.law_enabled:
            law: tuple[float, float, float] = (0.0, 0.0, 0.0)
        elif cm is None:
            law = mujoco_torques(ws.model, d, ws.gains, Phase(ev.phase), ev.K_v)
        else:  # mujoco_torques in flight, without computing cm again
            q, v = d.qpos, d.qvel
            law = flight_torques(
                ws.gains, v[3], v[4], q[0], v[0], cm.x_G, cm.xdot_G, cm.Pi_A, ev.K_v
            )
        extra, ctrl = ev.extra, d.ctrl
        ctrl[0], ctrl[1], ctrl[2] = law[0] + extra[0], law[1] + extra[1], law[2] + extra[2]

    def controlled_step(self) -> None:
        """mj_step1, the law of the current phase (:meth:`torques`), mj_step2."""
        m, d = self.ws.model, self.ws.data
        mujoco.mj_step1(m, d)
        self.torques()
        mujoco.mj_step2(m, d)

    def rigid_normal_force(self) -> float:
        """-lambda_z of eq. (9) at the state of the last ``mj_fwdAcceleration``: with the
        constraint Jacobian G = [I_2 0], lambda = (G H^-1 G^T)^-1 G qacc_smooth.

        Returns
        -------
        float
            The normal force -lambda_z (N).
        """
        m, d = self.ws.model, self.ws.data
        y = np.zeros((2, m.nv))
        y[0, 0] = y[1, 1] = 1.0
        x = np.empty_like(y)
        mujoco.mj_solveM(m, d, x, y)
        A00, A10, A01, A11 = x[0, 0], x[0, 1], x[1, 0], x[1, 1]
        det = A00 * A11 - A01 * A10
        return -float((-A10 * d.qacc_smooth[0] + A00 * d.qacc_smooth[1]) / det)

    def force_here(self) -> float:
        """The eq. (9) force at the current state with the stance torques there (mj_step1, the
        law, ``mj_fwdActuation``, ``mj_fwdAcceleration``; the state is not advanced).

        Returns
        -------
        float
            The normal force -lambda_z (N).
        """
        m, d = self.ws.model, self.ws.data
        mujoco.mj_step1(m, d)
        self.torques()
        mujoco.mj_fwdActuation(m, d)
        mujoco.mj_fwdAcceleration(m, d)
        return self.rigid_normal_force()

    # ---- event landing (hop_land_* in _core.c)
    def _step_of(self, h: float) -> None:
        """A controlled step of length h (the model's time step restored after it)."""
        m = self.ws.model
        m.opt.timestep = h
        try:
            self.controlled_step()
        finally:
            m.opt.timestep = self.ws.const.dt

    def land_touchdown(self) -> None:
        """F2G (eq. 4): shorten the step that crossed the ground z_A = h to end at
        z_A = h + ``TOUCHDOWN_TARGET``, then start the stance (phase, arming, trackers)."""
        ws = self.ws
        m, d, ev, c = ws.model, ws.data, ws.ev, ws.const
        target = c.ground + c.touchdown_target
        if d.qpos[1] < target:
            a = float(d.qacc[1])
            mujoco.mj_setState(m, d, ws.bufs[ev.flip], STATE_SPEC)
            z0, v0 = float(d.qpos[1]), float(d.qvel[1])
            # Euler: z(h) = z0 + h (v0 + h a); solve z(h) = target for the root in (0, dt].
            cc = z0 - target
            disc = v0 * v0 - 4.0 * a * cc
            h = 2.0 * cc / (-v0 + math.sqrt(max(disc, 0.0)))
            self._step_of(min(max(h, 0.0), c.dt))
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

    def land_liftoff(self) -> None:
        """G2F (eq. 7): bisect the previous step's length on "eq. (9) force > 0"
        (``const.bisections`` halvings at most) and land on the lift-off."""
        ws = self.ws
        start = ws.bufs[1 - ws.ev.flip].copy()
        lo, hi = 0.0, ws.const.dt
        for _ in range(ws.const.bisections):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            mujoco.mj_setState(ws.model, ws.data, start, STATE_SPEC)
            self._step_of(mid)
            if self.force_here() > 0.0:
                lo = mid
            else:
                hi = mid
        mujoco.mj_setState(ws.model, ws.data, start, STATE_SPEC)
        self._step_of(hi)

    def land_here(self) -> None:
        """A lift-off at the start of the step just taken: back to that start."""
        ws = self.ws
        mujoco.mj_setState(ws.model, ws.data, ws.bufs[ws.ev.flip], STATE_SPEC)

    # ---- the stepping loop
    def advance(self, t_stop: float, max_steps: int, sampler: Sampler | None) -> Code:
        """Step until ``time >= t_stop``, ``max_steps`` steps or an event (see
        :meth:`~mjhop.sim.backends.core.Core.advance`); a pending sample row is completed.

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most MuJoCo steps to take.
        sampler : ~mjhop.sim.sampler.Sampler or None
            The state sampler, or ``None`` for no sampling.

        Returns
        -------
        Code
            The event stopped at, or ``Code.RUNNING``.
        """
        code = self._advance(t_stop, max_steps, sampler)
        if sampler is not None and sampler.grid.pending:
            self._derive_on_probe(sampler)
        return code

    def _advance(self, t_stop: float, max_steps: int, sampler: Sampler | None) -> Code:
        ev, sp, d = self.ws.ev, sampler, self.ws.data
        for k in range(max_steps):
            if d.time >= t_stop or (sp is not None and sp.full):
                break
            if d.time < ev.t_step:  # MuJoCo reset the data after an instability
                return Code.HEALTH
            ev.t_step = d.time
            code = self.stance_step(sp) if ev.phase else self.flight_step(sp)
            ev.n_steps += 1
            ev.controls_changed = 0
            if code == Code.LIFTOFF:
                if sp is not None:
                    self.retract_row_at(sp, ev.t_step)
                return code
            # a split stance or the airborne fallback past a lift-off was none (see _core.c)
            if code in (Code.SPLIT, Code.AIRBORNE):
                if not self.liftoff_ahead():
                    return code
                if code == Code.SPLIT:
                    ev.n_split -= 1
                return Code.LIFTOFF
            if code != Code.RUNNING:
                return code
            if ev.n_steps % CHECK_EVERY == 0 and self.unhealthy():
                return Code.HEALTH
            sampling = sp is not None and d.time >= sp.grid.due and not sp.full
            fills = sampling and sp is not None and sp.grid.n_rows + 1 >= sp.grid.cap
            stopping = d.time >= t_stop or k + 1 >= max_steps or fills
            if stopping and self.liftoff_ahead():
                return Code.LIFTOFF
            if sampling:
                assert sp is not None
                self._take_row(sp)
                sp.grid.pending = 1
        return Code.HEALTH if flagged(d) else Code.RUNNING  # see the end of advance in _core.c

    def flight_step(self, sp: Sampler | None) -> Code:
        """One flight step: the flight law, the apex trackers, touchdown arming (once the toe is
        above the ground and the CoM descends; armed, the pre-step state is saved) and the
        touchdown test.

        Parameters
        ----------
        sp : ~mjhop.sim.sampler.Sampler or None
            The state sampler, or ``None`` for no sampling.

        Returns
        -------
        Code
            ``Code.TOUCHDOWN`` if armed and the toe is below the ground height, else
            ``Code.RUNNING``.
        """
        ws = self.ws
        m, d, ev, h = ws.model, ws.data, ws.ev, ws.const.ground
        cur = ws.bufs[ev.flip]
        if ev.armed:
            mujoco.mj_getState(m, d, cur, STATE_SPEC)
        mujoco.mj_step1(m, d)
        cm = com_motion(m, d)
        self.torques(cm)
        if sp is not None and sp.grid.pending:
            self._derive_row(sp, d)
        z_A = d.qpos[1]
        if z_A > ev.toe_apex:
            ev.toe_apex = z_A
        if cm.z_G > ev.com_apex:
            ev.com_apex = cm.z_G
        if not ev.armed and z_A > h and cm.zdot_G <= 0.0:
            ev.armed = 1
            mujoco.mj_getState(m, d, cur, STATE_SPEC)
        mujoco.mj_step2(m, d)
        return Code.TOUCHDOWN if ev.armed and d.qpos[1] < h else Code.RUNNING

    def stance_step(self, sp: Sampler | None) -> Code:
        """One stance step: the stance law, the lift-off test on the eq. (9) force (after the
        lift-off guard), the stance trackers and the tests for a lost or split contact.

        Parameters
        ----------
        sp : ~mjhop.sim.sampler.Sampler or None
            The state sampler, or ``None`` for no sampling.

        Returns
        -------
        Code
            ``Code.LIFTOFF`` (or ``Code.LIFTOFF_HERE`` if the caller has just changed the
            torques or the state), ``Code.AIRBORNE``, ``Code.SPLIT`` or ``Code.RUNNING``.
        """
        ws = self.ws
        m, d, ev = ws.model, ws.data, ws.ev
        guarded = d.time - ev.t_touchdown < LIFTOFF_GUARD
        ev.flip ^= 1
        mujoco.mj_getState(m, d, ws.bufs[ev.flip], STATE_SPEC)
        mujoco.mj_step1(m, d)
        if sp is not None and sp.grid.pending:
            mujoco.mj_subtreeVel(m, d)
            self._derive_row(sp, d)
        self.torques()
        mujoco.mj_step2(m, d)
        # the force is that at the step's start: the lift-off lies in the previous step, or at
        # that start if the caller has just changed the torques (see _core.c)
        if not guarded and self.rigid_normal_force() <= 0.0:
            return Code.LIFTOFF_HERE if ev.controls_changed else Code.LIFTOFF
        self.track_stance()
        if d.qpos[1] > ws.const.ground + AIRBORNE_HEIGHT:  # thrown off: the stance ends here
            return Code.AIRBORNE
        if (d.efc_force[0] if d.nefc > 0 else 0.0) > 0.0:  # MuJoCo's soft contact force
            ev.soft_lost = 0
        elif not ev.soft_lost:
            ev.soft_lost = 1
            ev.t_soft_lost = d.time
            if not guarded:  # in the guard window it is the first contact step's bounce
                ev.n_split += 1
                return Code.SPLIT
        elif d.time - ev.t_soft_lost > MAX_AIRBORNE:
            return Code.AIRBORNE
        return Code.RUNNING

    def track_stance(self) -> None:
        """Rebound, penetration and the slip ring: samples older than SLIP_END_MARGIN can no
        longer lie within it of the lift-off, so they fold into a running maximum."""
        ws = self.ws
        d, ev, c = ws.data, ws.ev, ws.const
        t, z_A, zdot_A = d.time, d.qpos[1], d.qvel[1]
        if t - ev.t_touchdown <= REBOUND_WINDOW and zdot_A > ev.rebound:
            ev.rebound = zdot_A
        if c.ground - z_A > ev.penetration:
            ev.penetration = c.ground - z_A
        rolling = c.tip_radius * (d.qpos[2] - ev.th1_td)
        slip = abs(d.qpos[0] - ev.x_A_td + rolling)
        ring_t, ring_s, cap = ws.ring[0], ws.ring[1], c.ring_cap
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

    def liftoff_ahead(self) -> bool:
        """liftoff_ahead of _core.c: is the current state already past a lift-off? (The next
        stance step's own test, made before the state is handed out; see there.)

        Returns
        -------
        bool
            True if in stance, past the lift-off guard, and the eq. (9) force here is not
            positive (then the saved buffer flips and the step is counted).
        """
        ws = self.ws
        m, d, ev = ws.model, ws.data, ws.ev
        if not ev.phase or d.time - ev.t_touchdown < LIFTOFF_GUARD:
            return False
        nxt = ws.bufs[1 - ev.flip]
        mujoco.mj_getState(m, d, nxt, STATE_SPEC)
        if self.force_here() > 0.0:
            mujoco.mj_setState(m, d, nxt, STATE_SPEC)
            return False
        ev.flip ^= 1
        ev.n_steps += 1  # the step that saw the lift-off, as stance_step counts it
        return True

    def unhealthy(self) -> bool:
        """Does the periodic check (instability, fall, runaway joint) need a look?

        Returns
        -------
        bool
            True if :func:`flagged`, a hinge rate exceeds ``OMEGA_MAX``, a site B, C or D is
            below the ground, or the hip D is less than ``HIP_MIN_HEIGHT`` above it.
        """
        d, c = self.ws.data, self.ws.const
        if flagged(d):
            return True
        if np.abs(d.qvel[2:]).max() > OMEGA_MAX:
            return True
        z = d.site_xpos[[c.site_B, c.site_C, c.site_D], 2]
        return bool(z.min() < c.ground or z[2] < c.ground + HIP_MIN_HEIGHT)

    # ---- the sampler (see hop_sampler in _core.c: a row is pending until the next step)
    def sample_due(self, sp: Sampler) -> None:
        """hop_sample_due of _core.c: a complete row, if due.

        Parameters
        ----------
        sp : ~mjhop.sim.sampler.Sampler
            The state sampler.
        """
        if self.ws.data.time < sp.grid.due or sp.grid.n_rows >= sp.grid.cap:
            return
        self._take_row(sp)
        self._derive_on_probe(sp)

    def _take_row(self, sp: Sampler) -> None:
        """take_row of _core.c: the direct part of a row and the grid step."""
        ws = self.ws
        g, d, m = sp.grid, ws.data, ws.model
        t = d.time
        head = [ws.ev.K_v, ws.ev.phase]
        sp.rows[g.n_rows, : sp.row_len - 4] = np.concatenate(
            [[t], d.qpos, d.qvel, applied_torques(m, d), head]
        )
        g.n_rows += 1
        g.k_prev, g.due_prev = g.k, g.due
        k = g.k + 1
        while g.t0 + k / g.rate - g.half <= t:
            k += 1
        g.k = k
        g.due = g.t0 + k / g.rate - g.half

    def _derive_row(self, sp: Sampler, p: mujoco.MjData) -> None:
        """derive_row of _core.c: x_G, xdot_G, Pi_A, E of the last row from the data p (its
        stages and subtree velocities computed at the row's state)."""
        x_G, z_G = p.subtree_com[ROOT_BODY, 0], p.subtree_com[ROOT_BODY, 2]
        xdot_G, zdot_G = p.subtree_linvel[ROOT_BODY, 0], p.subtree_linvel[ROOT_BODY, 2]
        M = self.ws.const.mass
        Pi_A = Pi_A_from(
            p.subtree_angmom[ROOT_BODY, 1], x_G - p.qpos[0], z_G - p.qpos[1], M * xdot_G, M * zdot_G
        )
        sp.rows[sp.grid.n_rows - 1, sp.row_len - 4 :] = (
            x_G,
            xdot_G,
            Pi_A,
            p.energy[0] + p.energy[1],
        )
        sp.grid.pending = 0

    def _derive_on_probe(self, sp: Sampler) -> None:
        p, d = sp.probe, self.ws.data
        p.qpos[:] = d.qpos
        p.qvel[:] = d.qvel
        for stage in sp.STAGES:
            stage(self.ws.model, p)
        self._derive_row(sp, p)

    @staticmethod
    def retract_row_at(sp: Sampler, t: float) -> None:
        """retract_row_at of _core.c: take back a row taken at t, past the lift-off just seen.

        Parameters
        ----------
        sp : ~mjhop.sim.sampler.Sampler
            The state sampler.
        t
            The time (s) of the row to take back; a last row at another time stays.
        """
        g = sp.grid
        if g.n_rows == 0 or sp.rows[g.n_rows - 1, 0] != t:
            return
        g.n_rows -= 1
        g.pending = 0
        g.k, g.due = g.k_prev, g.due_prev
