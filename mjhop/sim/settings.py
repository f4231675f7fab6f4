"""The settings of a :class:`~mjhop.sim.Simulator` that may change between advances: the gains
or their schedule in v_d, the target speed and its ramp (with the optional K_v feed-forward),
the law switch, the extra torques, the torque limits, the ground height, and the impulse on
the upper body."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from mjhop import mjwarn, params
from mjhop.messages import plain
from mjhop.params import Gains
from mjhop.schedule import GainSchedule
from mjhop.sim.backends.core import Workspace
from mjhop.sim.backends.layout import HopConst, HopState
from mjhop.sim.backends.pycore import applied_torques
from mjhop.sim.policy import RAMP_RATE


class Settings:
    """The settings part of :class:`~mjhop.sim.Simulator` (which sets up these attributes)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    workspace: Workspace
    ev: HopState
    mujoco_warnings: list[str]
    v_target: float
    _const: HopConst
    _gains: Gains
    _v_d: float
    _ramp_rate: float
    _floor: int
    _floor_z0: float
    _wheel: int
    _K_v_feedforward: Callable[[float], float] | None = None
    _schedule: GainSchedule | None = None

    @property
    def torque_limits(self) -> tuple[float, float, float]:
        """The largest torque magnitude (N m) each motor (M_B, M_C, M_D) applies; inf where
        the limit is lifted (:func:`mjhop.params.torque_limits`)."""
        return params.torque_limits(self.model)

    @property
    def gains(self) -> Gains:
        return self._gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self._gains = self.workspace.gains = gains
        for name in ("D_B", "D_C", "P", "D", "P_Pi", "E0", "P_E", "P_r", "D_r"):
            setattr(self._const, name, getattr(gains, name))

    @property
    def schedule(self) -> GainSchedule | None:
        """A gain schedule in v_d (:mod:`mjhop.schedule`), or None (default: the gains stay as
        set). With a schedule the gains are G(v_d) from now on and follow v_d wherever it
        changes: set, at each stride boundary of a :meth:`ramp`, at a restore."""
        return self._schedule

    @schedule.setter
    def schedule(self, schedule: GainSchedule | None) -> None:
        if schedule is not None:  # defined where v_d is and goes, before anything changes
            schedule.at(self._v_d)
            schedule.at(self.v_target)
        self._schedule = schedule
        self._on_speed_change()

    @property
    def K_v_feedforward(self) -> Callable[[float], float] | None:
        """The K_v feed-forward, an extension of the paper's controller (None, the default: the
        paper's): the orbits' K_v*(v_d) in m, e.g. :meth:`mjhop.gait.GaitTable.K_v` of the
        gains in use, which raises ValueError naming a speed it does not cover. It must cover
        v_d and the ramp's target when set. See :meth:`_feed_forward`."""
        return self._K_v_feedforward

    @K_v_feedforward.setter
    def K_v_feedforward(self, K_v_star: Callable[[float], float] | None) -> None:
        if K_v_star is not None:
            K_v_star(self._v_d)
            K_v_star(self.v_target)
        self._K_v_feedforward = K_v_star

    def _check_speed(self, v: float) -> None:
        """Before v_d moves to or towards v: raise ValueError naming v if the schedule or the
        feed-forward's table does not cover it, so that no stride stops halfway on it (their
        ranges are intervals: the speeds between v_d and v are covered too)."""
        if self._schedule is not None:
            self._schedule.at(v)
        if self._K_v_feedforward is not None:
            self._K_v_feedforward(v)

    def _on_speed_change(self) -> None:
        """Where v_d changes: a scheduled controller takes the gains G(v_d)."""
        if self._schedule is not None:
            self.gains = self._schedule.at(self._v_d)

    @property
    def v_d(self) -> float:
        return self._v_d

    @v_d.setter
    def v_d(self, v_d: float) -> None:
        """The speed the loop (18)-(22) tracks from now on (this ends a :meth:`ramp`)."""
        if not math.isfinite(v_d):
            raise ValueError(f"v_d={plain(v_d)} must be a finite speed in m/s")
        self._check_speed(v_d)
        self.v_target = float(v_d)
        self._ramp_rate = 0.0
        self._move_v_d(float(v_d))

    def _move_v_d(self, v_new: float) -> None:
        """The one place v_d changes during a run (the setter, a ramp's step at a lift-off):
        the optional K_v feed-forward, then v_d, then the scheduled gains G(v_d)."""
        self._feed_forward(v_new)
        self._v_d = v_new
        self._on_speed_change()

    def _feed_forward(self, v_new: float) -> None:
        """The K_v feed-forward at a change of v_d to ``v_new`` (only with
        :attr:`K_v_feedforward`): K_v += K_v*(v_new) - K_v*(v_d). The loop's state becomes the
        deviation K_v - K_v*(v_d), which a change of v_d leaves as it is: a hopper on the orbit
        at the old v_d places its tiptoe for the new orbit at once (eq. 14), and eqs. (18)-(22)
        remove only the residual. At constant v_d it does nothing: the stride map and its
        multipliers are the paper's. The state of a :meth:`reset` is taken as it is (set v_d
        before a reset that starts a run at it)."""
        K_v_star = self._K_v_feedforward
        if K_v_star is not None and v_new != self._v_d:
            self.ev.K_v += K_v_star(v_new) - K_v_star(self._v_d)

    def ramp(self, v_target: float, rate: float = RAMP_RATE, start: float | None = None) -> None:
        """Move v_d towards ``v_target`` at every lift-off, after the K_v update of the stride
        just closed (eqs. 18 and 22 use the v_d of that stride): by RAMP_GAIN times the gap,
        at most ``rate`` (m/s), and onto it once the gap is below RAMP_SNAP. v_d starts at
        ``start`` (default: where it is)."""
        if start is not None:
            self.v_d = start
        if not math.isfinite(v_target):
            raise ValueError(f"v_target={plain(v_target)} must be a finite speed in m/s")
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate={plain(rate)} must be a positive speed step in m/s per stride")
        self._check_speed(v_target)  # the ramp ends where the schedule and the table reach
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
            raise ValueError(f"extra_torque must be 3 finite numbers (N m), got {plain(tau)}")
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
            raise ValueError(f"ground_height={plain(h)} must be a finite height in m")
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
            raise ValueError(f"p_x={plain(p_x)} must be a finite impulse in N s")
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
        return applied_torques(self.model, self.data)
