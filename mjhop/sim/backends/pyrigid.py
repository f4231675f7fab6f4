"""The Python backend of the rigid stance (:class:`~mjhop.sim.backends.rigidcore.RigidCore`):
what ``mjhop/sim/backends/_rigid.c`` runs in C, with the same MuJoCo calls and the same
floating-point operations in the same order (the readable spec of it; see there for the
model). The law is :func:`mjhop.control.stance_torques`."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjhop.control import stance_torques
from mjhop.sim.backends.core import Workspace
from mjhop.sim.backends.layout import Code, Halt, HopRigid
from mjhop.sim.backends.pycore import PyCore, flagged
from mjhop.sim.policy import STATE_SPEC

#: The twin's body whose interaction force with the world is the pin's reaction: the foot.
FOOT = 1


class PyRigid:
    """The rigid stance in Python on a simulator's workspace and its pinned twin.

    Parameters
    ----------
    ws
        The simulator's workspace (the contact-free full model, its constants and event state).
    twin
        The pinned twin (:func:`mjhop.ideal.pinned_model`), its time step the simulator's.
    twin_data
        Its data.
    state
        The rigid stance's state (its ``start`` buffer is ``start``'s).
    start
        The twin's saved pre-step state (``STATE_SPEC``).
    """

    def __init__(
        self,
        ws: Workspace,
        twin: mujoco.MjModel,
        twin_data: mujoco.MjData,
        state: HopRigid,
        start: np.ndarray,
    ) -> None:
        self.ws, self.twin, self.twin_data, self.r, self.start = ws, twin, twin_data, state, start
        self._full = PyCore(ws)  # its fall checks on the full model

    def sync(self) -> None:
        """``hop_rigid_sync``: the full model's data at the pinned state (q = [x_A, h,
        q_twin], qdot = [0, 0, qdot_twin], the twin's time and controls, the kinematics)."""
        ws, td = self.ws, self.twin_data
        d = ws.data
        d.qpos[0], d.qpos[1] = self.r.x_A, ws.const.ground
        d.qpos[2:] = td.qpos
        d.qvel[0], d.qvel[1] = 0.0, 0.0
        d.qvel[2:] = td.qvel
        d.ctrl[:] = td.ctrl
        d.time = td.time
        mujoco.mj_kinematics(ws.model, d)
        ws.ev.t_step = d.time

    def _lift(self) -> float:
        """M g h: the potential energy of the pin's height (the twin's energy is measured from
        the pin, the full model's from z = 0)."""
        c = self.ws.const
        return -c.mass * float(self.ws.model.opt.gravity[2]) * c.ground

    def _torques(self, h_pot: float) -> None:
        """The stance law (15)-(17), if on, plus the extra torques (after ``mj_step1``)."""
        ws, td = self.ws, self.twin_data
        extra, ctrl = ws.ev.extra, td.ctrl
        if not ws.const.law_enabled:
            ctrl[0], ctrl[1], ctrl[2] = extra[0], extra[1], extra[2]
            return
        _, th12, th23, th_r = td.qpos.tolist()
        E_pot, E_kin = td.energy.tolist()
        law = stance_torques(ws.gains, th12, th23, th_r, float(td.qvel[3]), E_pot + E_kin + h_pot)
        ctrl[0], ctrl[1], ctrl[2] = law[0] + extra[0], law[1] + extra[1], law[2] + extra[2]

    def _twin_step(self, h_pot: float, h: float) -> None:
        """mj_step1, the stance torques, mj_step2 in the twin, with step length h."""
        twin, td = self.twin, self.twin_data
        twin.opt.timestep = h
        try:
            mujoco.mj_step1(twin, td)
            self._torques(h_pot)
            mujoco.mj_step2(twin, td)
        finally:
            twin.opt.timestep = self.ws.const.dt

    def _reaction(self, h_pot: float) -> tuple[float, float]:
        """(lambda_x, lambda_z) of the pin at the current state with the stance torques there
        (eq. 9): mj_step1, the torques, the acceleration stages, ``mj_rnePostConstraint``."""
        twin, td = self.twin, self.twin_data
        mujoco.mj_step1(twin, td)
        self._torques(h_pot)
        mujoco.mj_forwardSkip(twin, td, mujoco.mjtStage.mjSTAGE_VEL, 1)
        mujoco.mj_rnePostConstraint(twin, td)
        return float(td.cfrc_int[FOOT, 3]), float(td.cfrc_int[FOOT, 5])

    def impact(self) -> Code:
        """``hop_rigid_impact``: F2G, the impact map (5)-(6) at the landed touchdown,
        qdot+ = qdot- + H^-1 G^T Lambda, Lambda = -(G H^-1 G^T)^-1 G qdot-, G = [I_2 0] (the
        slides are the tiptoe), into the twin.

        Returns
        -------
        Code
            ``Code.TOUCHDOWN``, or ``Code.SLIP`` if the impulse leaves the friction cone.
        """
        ws, r, td = self.ws, self.r, self.twin_data
        m, d = ws.model, ws.data
        nv = m.nv
        mujoco.mj_forward(m, d)
        y = np.zeros((2, nv))
        y[0, 0] = y[1, 1] = 1.0
        x = np.empty_like(y)
        mujoco.mj_solveM(m, d, x, y)
        A00, A10, A01, A11 = float(x[0, 0]), float(x[0, 1]), float(x[1, 0]), float(x[1, 1])
        det = A00 * A11 - A01 * A10
        v0, v1 = float(d.qvel[0]), float(d.qvel[1])
        L_x = -(A11 * v0 - A01 * v1) / det
        L_z = -(A00 * v1 - A10 * v0) / det
        v, a, b = d.qvel.tolist(), x[0].tolist(), x[1].tolist()
        qdot = [v[i] + a[i] * L_x + b[i] * L_z for i in range(nv)]
        r.x_A = float(d.qpos[0])
        mujoco.mj_resetData(self.twin, td)
        td.qpos[:] = d.qpos[2:]
        td.qvel[:] = qdot[2:]
        td.time = d.time
        r.lambda_z_peak = 0.0
        r.k = 0
        r.lambda_x, r.lambda_z = L_x, L_z
        r.required_friction = abs(L_x) / L_z if L_z > 0.0 else math.inf
        self.sync()
        if not abs(L_x) <= r.friction * L_z:
            r.halt = int(Halt.IMPACT_SLIP)
            return Code.SLIP
        return Code.TOUCHDOWN

    def _slipped(self, lambda_x: float, lambda_z: float) -> bool:
        """Whether the loaded stance force is outside the friction cone."""
        r = self.r
        if lambda_z > r.lambda_z_peak:
            r.lambda_z_peak = lambda_z
        if lambda_z < r.load_fraction * r.lambda_z_peak:
            return False
        ratio = abs(lambda_x) / lambda_z
        if ratio > r.required_friction:
            r.required_friction = ratio
        return ratio > r.friction

    def _needs_look(self) -> bool:
        """Does the periodic check need a look at the full model (on the twin)?"""
        td, r, c = self.twin_data, self.r, self.ws.const
        v, x = td.qvel.tolist(), td.site_xpos
        if any(abs(w) > c.omega_max for w in v):
            return True
        zB, zC, zD = float(x[r.site_B, 2]), float(x[r.site_C, 2]), float(x[r.site_D, 2])
        return zB < 0.0 or zC < 0.0 or zD < 0.0 or zD < c.hip_min

    def _unhealthy(self) -> bool:
        """``hop_unhealthy`` on the full model's data (what ``check_health`` then names)."""
        return self._full.unhealthy()

    def _land_liftoff(self, h_pot: float) -> Code:
        """G2F (eq. 7): bisect the last step's length on lambda_z > 0, land on the lift-off,
        x_G = x_A + the twin's CoM there (then the full model's ``mj_forward``)."""
        ws, r, twin, td = self.ws, self.r, self.twin, self.twin_data
        c = ws.const
        lo, hi = 0.0, c.dt
        for _ in range(c.bisections):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            mujoco.mj_setState(twin, td, self.start, STATE_SPEC)
            self._twin_step(h_pot, mid)
            if self._reaction(h_pot)[1] > 0.0:
                lo = mid
            else:
                hi = mid
        mujoco.mj_setState(twin, td, self.start, STATE_SPEC)
        self._twin_step(h_pot, hi)
        if not math.isfinite(float(td.time)):
            r.halt = int(Halt.NONFINITE_TIME)
            return Code.UNSTABLE
        mujoco.mj_kinematics(twin, td)
        mujoco.mj_comPos(twin, td)
        r.x_G = r.x_A + float(td.subtree_com[FOOT, 0])
        self.sync()
        mujoco.mj_forward(ws.model, ws.data)
        return Code.STRIDE

    def _halt(self, halt: Halt) -> Code:
        self.r.halt = int(halt)
        return Code.SLIP if halt is Halt.STANCE_SLIP else Code.UNSTABLE

    def stance(self, t_stop: float, max_steps: int) -> Code:
        """``hop_rigid_stance``: pinned stance steps until ``t_stop``, ``max_steps``, a
        lift-off, a slip, an instability or a fall to name (see ``_rigid.c``).

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most steps to take.

        Returns
        -------
        Code
            ``Code.RUNNING``, ``Code.STRIDE`` (the lift-off landed, x_G in the state),
            ``Code.SLIP``, ``Code.UNSTABLE`` (the state's ``halt`` says which) or
            ``Code.HEALTH`` (the full model's state fails the fall checks).
        """
        r, twin, td, start = self.r, self.twin, self.twin_data, self.start
        h_pot = self._lift()
        forward_done = False
        for _ in range(max_steps):
            if td.time >= t_stop:
                break
            mujoco.mj_getState(twin, td, start, STATE_SPEC)
            if forward_done:
                mujoco.mj_Euler(twin, td)
            else:
                self._twin_step(h_pot, self.ws.const.dt)
            v = td.qvel
            if not math.isfinite(v[0] + v[1] + v[2] + v[3]):
                return self._halt(Halt.NONFINITE)
            lambda_x, lambda_z = self._reaction(h_pot)
            forward_done = True
            r.k += 1
            if lambda_z <= 0.0:
                if flagged(td):
                    return self._halt(Halt.WARNING)
                return self._land_liftoff(h_pot)
            if self._slipped(lambda_x, lambda_z):
                r.lambda_x, r.lambda_z = lambda_x, lambda_z
                self.sync()
                return self._halt(Halt.STANCE_SLIP)
            if r.k % r.check_every == 0 and self._needs_look():
                if flagged(td):
                    return self._halt(Halt.WARNING)
                self.sync()
                if self._unhealthy():
                    return Code.HEALTH
        if flagged(td):
            return self._halt(Halt.WARNING)
        self.sync()
        return Code.HEALTH if self._unhealthy() else Code.RUNNING
