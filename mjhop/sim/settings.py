"""The settings of a :class:`~mjhop.sim.Simulator` that may change between advances
(:class:`SimSettings`, a part the simulator owns): the gains or their schedule in v_d, the target
speed and its ramp (with the optional K_v feed-forward), the law switch, the extra torques and
the ground height. Each is written where the core reads it: the workspace's gains and constants,
the event state, the floor geom."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from mjhop.feedback import StrideFeedback
from mjhop.messages import plain
from mjhop.params import Gains
from mjhop.schedule import GainSchedule
from mjhop.sim.backends.core import Workspace
from mjhop.sim.policy import RAMP_GAIN, RAMP_RATE, RAMP_SNAP


class SimSettings:
    """The settable controller state of one simulator, on its ``workspace``. Starts at ``v_d``
    with the workspace's gains, no schedule, no feed-forward and no ramp.

    Parameters
    ----------
    workspace
        The simulator's workspace, where the settings are written.
    v_d
        The initial target speed (m/s).
    floor
        The id of the floor geom that :attr:`ground_height` moves.

    Raises
    ------
    ValueError
        If ``v_d`` is not finite.
    """

    def __init__(self, workspace: Workspace, v_d: float, floor: int) -> None:
        self._ws = workspace
        self._floor = floor
        self._floor_z0 = float(workspace.model.geom_pos[floor, 2])
        self._schedule: GainSchedule | None = None
        self._K_v_feedforward: Callable[[float], float] | None = None
        self._feedback: StrideFeedback | None = None
        self._base = workspace.gains
        self._v_d = self.v_target = self._ramp_rate = 0.0
        self.gains = workspace.gains
        self.v_d = v_d

    @property
    def gains(self) -> Gains:
        """The gains in use, the paper's or the schedule's G(v_d); with a :attr:`feedback`,
        the ones it corrects (the stride's own are :attr:`applied_gains`)."""
        return self._base

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self._base = gains
        self.apply_gains(gains)

    @property
    def applied_gains(self) -> Gains:
        """The gains the law uses in the current stride: :attr:`gains` plus the stride
        feedback's correction, if any."""
        return self._ws.gains

    def apply_gains(self, gains: Gains) -> None:
        """Write ``gains`` where the cores read them (the stride's gains; :attr:`gains`
        stays).

        Parameters
        ----------
        gains
            The gains for the current stride.
        """
        self._ws.gains = gains
        for name in ("D_B", "D_C", "P", "D", "P_Pi", "E0", "P_E", "P_r", "D_r"):
            setattr(self._ws.const, name, getattr(gains, name))

    @property
    def feedback(self) -> StrideFeedback | None:
        """The stride feedback (:mod:`mjhop.feedback`), or None (default: the paper's
        controller). It must cover v_d and the ramp's target when set. Applied at every
        lift-off after eq. (22) by :meth:`mjhop.sim.landing.Landing.apply_feedback`."""
        return self._feedback

    @feedback.setter
    def feedback(self, feedback: StrideFeedback | None) -> None:
        if feedback is not None:
            feedback.check(self._v_d)
            feedback.check(self.v_target)
        self._feedback = feedback
        if feedback is None:
            self.apply_gains(self._base)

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
        if self._feedback is not None:
            self._feedback.check(v)

    def _on_speed_change(self) -> None:
        """Where v_d changes: a scheduled controller takes the gains G(v_d)."""
        if self._schedule is not None:
            self.gains = self._schedule.at(self._v_d)

    @property
    def v_d(self) -> float:
        """The speed (m/s) the loop (18)-(22) tracks; setting it ends a :meth:`ramp`
        (ValueError if it is not finite or not covered by the schedule or feed-forward)."""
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
        multipliers are the paper's. The state of a :meth:`~mjhop.sim.Simulator.reset` is taken
        as it is (set v_d before a reset that starts a run at it)."""
        K_v_star = self._K_v_feedforward
        if K_v_star is not None and v_new != self._v_d:
            self._ws.ev.K_v += K_v_star(v_new) - K_v_star(self._v_d)

    def ramp(self, v_target: float, rate: float = RAMP_RATE, start: float | None = None) -> None:
        """Move v_d towards ``v_target`` at every lift-off, after the K_v update of the stride
        just closed (eqs. 18 and 22 use the v_d of that stride): by RAMP_GAIN times the gap,
        at most ``rate`` (m/s), and onto it once the gap is below RAMP_SNAP.

        Parameters
        ----------
        v_target
            The speed the ramp ends at (m/s).
        rate
            The largest step of v_d per stride (m/s).
        start
            Where v_d starts (m/s), set as :attr:`v_d` is; default: where it is.

        Raises
        ------
        ValueError
            If ``v_target`` or ``start`` is not finite, ``rate`` is not positive and finite,
            or the schedule or the K_v feed-forward does not cover ``v_target``.
        """
        if start is not None:
            self.v_d = start
        if not math.isfinite(v_target):
            raise ValueError(f"v_target={plain(v_target)} must be a finite speed in m/s")
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate={plain(rate)} must be a positive speed step in m/s per stride")
        self._check_speed(v_target)  # the ramp ends where the schedule and the table reach
        self.v_target = float(v_target)
        self._ramp_rate = float(rate)

    def ramp_step(self) -> None:
        """At a lift-off, after the K_v update of the stride just closed: v_d's step of the
        :meth:`ramp` (none without one)."""
        if self._ramp_rate <= 0.0:
            return
        gap = self.v_target - self._v_d
        if abs(gap) < RAMP_SNAP:
            v_new = self.v_target
        else:
            v_new = self._v_d + max(-self._ramp_rate, min(self._ramp_rate, RAMP_GAIN * gap))
        self._move_v_d(v_new)

    def restore_v_d(self, v_d: float) -> None:
        """v_d where a snapshot took it (a ramp's progress; K_v comes back with the state, so
        no feed-forward), and the scheduled gains there.

        Parameters
        ----------
        v_d
            The snapshot's v_d (m/s).
        """
        self._v_d = v_d
        self._on_speed_change()

    @property
    def law_enabled(self) -> bool:
        """Whether the paper's torque law (eqs. 11-17) runs; off, the motors get the extra
        torques alone."""
        return bool(self._ws.const.law_enabled)

    @law_enabled.setter
    def law_enabled(self, on: bool) -> None:
        if int(bool(on)) != self._ws.const.law_enabled:
            self._ws.const.law_enabled = int(bool(on))
            self._ws.ev.controls_changed = 1

    @property
    def extra_torque(self) -> tuple[float, float, float]:
        """Torques (N m) added to the law's on (th12, th23, th_r), i.e. (M_B, M_C, M_D); set
        three finite numbers (ValueError otherwise)."""
        e = self._ws.ev.extra
        return (e[0], e[1], e[2])

    @extra_torque.setter
    def extra_torque(self, tau: Any) -> None:
        values = [float(x) for x in tau]
        if len(values) != 3 or not all(math.isfinite(x) for x in values):
            raise ValueError(f"extra_torque must be 3 finite numbers (N m), got {plain(tau)}")
        if values != list(self._ws.ev.extra):
            self._ws.ev.extra[:] = values
            self._ws.ev.controls_changed = 1

    @property
    def ground_height(self) -> float:
        """The height h (m) of the ground under the tiptoe (default 0): touchdown is at z_A = h
        (eq. 4 with the guard moved), and the stance-end, below-ground and hip-height rules are
        measured from it. MuJoCo's floor geom moves with it. The control law is not told: E in
        eq. (17) keeps MuJoCo's potential energy from z = 0, so a step is a disturbance. A
        setting like ``extra_torque``: kept by :meth:`~mjhop.sim.Simulator.reset`, not part of a
        :class:`~mjhop.sim.Snapshot`."""
        return float(self._ws.const.ground)

    @ground_height.setter
    def ground_height(self, h: float) -> None:
        h = float(h)
        if not math.isfinite(h):
            raise ValueError(f"ground_height={plain(h)} must be a finite height in m")
        self._ws.const.ground = h
        self._ws.model.geom_pos[self._floor, 2] = self._floor_z0 + h
