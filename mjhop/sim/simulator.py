"""The simulator: its parts (the core, the settings, the event landing, and for a contact other
than MuJoCo's a stance part), reset/save/restore, the impulse, runs and the stride map (see
:mod:`mjhop.sim` for the event policy). The per-step loop is its core's
(:mod:`mjhop.sim.backends.core`), the settings are a :class:`~mjhop.sim.settings.SimSettings`,
the event landing is a :class:`~mjhop.sim.landing.Landing`, the stance part a
:class:`StancePart` (the rigid contact's, :class:`mjhop.sim.rigid.RigidStance`)."""

from __future__ import annotations

import copy
import ctypes
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from mjhop import mjwarn, params
from mjhop.control import Phase
from mjhop.feedback import StrideFeedback
from mjhop.messages import plain
from mjhop.params import N_HAT, N_Q, Gains, HopperParams, load_model
from mjhop.quantities import ROOT_BODY
from mjhop.schedule import GainSchedule
from mjhop.sim.backends import build as _core
from mjhop.sim.backends.core import CCore, Core, Workspace
from mjhop.sim.backends.layout import Code, HopConst, HopState
from mjhop.sim.backends.pycore import PyCore, applied_torques, flagged
from mjhop.sim.landing import Landing, RunState
from mjhop.sim.policy import (
    AIRBORNE_HEIGHT,
    CHECK_EVERY,
    HIP_MIN_HEIGHT,
    LIFTOFF_BISECTIONS,
    LIFTOFF_GUARD,
    MAX_AIRBORNE,
    MAX_STRIDE_TIME,
    OMEGA_MAX,
    RAMP_RATE,
    REBOUND_WINDOW,
    SLIP_END_MARGIN,
    STATE_SPEC,
    TOUCHDOWN_TARGET,
)
from mjhop.sim.records import (
    Event,
    Fall,
    FallError,
    ImpactRecord,
    RunResult,
    SimulationError,
    StrideRecord,
)
from mjhop.sim.sampler import Sampler, stepping
from mjhop.sim.settings import SimSettings
from mjhop.transition import DROP, DROP_FIRST_LIFTOFF


@dataclass(frozen=True)
class Snapshot:
    """A complete simulator state: MuJoCo's integration state (with warmstart), the event state,
    the saved pre-step states the event location uses, the slip tracker and the v_d of a ramp.

    Parameters
    ----------
    mj_state
        MuJoCo's integration state (``STATE_SPEC``).
    events
        A copy of the per-step event state.
    run
        A copy of the stride-level state.
    bufs
        The saved pre-step states, shape (2, state size).
    ring
        The slip ring, shape (2, ring capacity).
    v_d
        The v_d (m/s), where a ramp had taken it.
    applied
        The stride's gains where a stride feedback corrected them (``None`` without feedback).
    stance
        The stance part's state (:meth:`StancePart.save`; ``None`` without a stance part).
    """

    mj_state: np.ndarray
    events: HopState
    run: RunState
    bufs: np.ndarray
    ring: np.ndarray
    v_d: float
    #: the stride's gains where a stride feedback corrected them (None without feedback)
    applied: Gains | None = None
    #: the stance part's state (:meth:`StancePart.save`; None without a stance part)
    stance: Any = None


class StancePart(Protocol):
    """A simulator's stance for a contact other than MuJoCo's soft one (the rigid contact,
    :class:`mjhop.sim.rigid.RigidStance`): the flight stays the core's, the part lands the
    impact at the touchdown the core landed and steps the stance to the lift-off."""

    #: the codes the part's stance stops with that :meth:`finish` lands
    codes: frozenset[Code]

    def impact(self) -> Event:
        """At the touchdown the core landed: the impact, into the stance.

        Returns
        -------
        ~mjhop.sim.records.Event
            ``Event.TOUCHDOWN``, or ``Event.FALL`` (recorded and reported).
        """
        ...

    def stance(self, t_stop: float, max_steps: int) -> Code:
        """Stance steps until ``t_stop``, ``max_steps`` or a stop.

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most steps to take.

        Returns
        -------
        Code
            What the stance stopped at (one of :attr:`codes`, or a core code).
        """
        ...

    def finish(self, code: Code) -> Event | None:
        """Land one of :attr:`codes`.

        Parameters
        ----------
        code
            The code.

        Returns
        -------
        ~mjhop.sim.records.Event | None
            The event landed on.
        """
        ...

    def save(self) -> Any:
        """The part's state, for :meth:`restore`.

        Returns
        -------
        Any
            A copy of the state.
        """
        ...

    def restore(self, state: Any, phase: Phase) -> None:
        """Go back to a saved state (after the simulator's own).

        Parameters
        ----------
        state
            From :meth:`save`.
        phase
            The phase restored.
        """
        ...

    def impulse(self, p_x: float) -> None:
        """A horizontal impulse p_x (N s, finite) on the wheel's centre D in stance.

        Parameters
        ----------
        p_x
            The impulse (N s).
        """
        ...


class Simulator:
    """The hopper in MuJoCo with the paper's controller and event-located phase switches.

    ``Simulator(gains, v_d)`` loads ``assets/hopper.xml`` (or ``xml_path``; or a compiled
    ``model``, which is copied: the simulator changes its time step at events).

    ``extra_torque`` (3 numbers, N m) is added to the law's (M_B, M_C, M_D) in every step, and
    ``law_enabled = False`` switches the paper's law off (the Gymnasium environment's residual
    and torque modes). The motors apply at most the MJCF's ``ctrlrange`` (the torque limits);
    ``torque_limits=False`` lifts them (the paper's unbounded motors).

    The parts, each on the one :class:`~mjhop.sim.backends.core.Workspace`: ``core`` steps,
    ``settings`` (:class:`~mjhop.sim.settings.SimSettings`) holds what may change between
    advances, ``landing`` (:class:`~mjhop.sim.landing.Landing`) lands the events the core stops
    at. The settings and the landing's records are the simulator's properties too.

    Parameters
    ----------
    gains
        The controller's gains; ``None``: the defaults (:class:`~mjhop.params.Gains`).
    v_d
        The initial target speed (m/s).
    model
        A compiled model to use (copied) instead of loading one.
    xml_path
        The MJCF to load; ``None``: ``assets/hopper.xml``.
    backend
        ``"c"`` runs the per-step loop in the compiled core (``mjhop/sim/backends/_core.c``),
        ``"python"`` runs it in Python with the control law of :mod:`mjhop.control` called
        between ``mj_step1`` and ``mj_step2``; both give bit-identical trajectories.
        ``"auto"`` (default) takes the C core where a C compiler is available.
    torque_limits
        Whether the motors apply at most the MJCF's ``ctrlrange``; False lifts the limits.

    Raises
    ------
    ValueError
        If ``backend`` is not ``"auto"``, ``"c"`` or ``"python"``, ``v_d`` is not finite, or
        the model lacks a geom ``floor`` or a body ``wheel``.
    RuntimeError
        If ``backend="c"`` and the C core could not be built.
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
        const = _constants(self.model, self.mass, self.params.tip_radius, self.dt)
        floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._wheel = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "wheel")
        if floor < 0 or self._wheel < 0:
            raise ValueError("the model needs a geom 'floor' and a body 'wheel' (see hopper.xml)")
        n = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.ev = HopState()
        self.workspace = Workspace(
            self.model,
            self.data,
            const,
            self.ev,
            bufs=np.zeros((2, n)),
            ring=np.zeros((2, const.ring_cap)),
            gains=gains if gains is not None else Gains(),
        )
        lib = None if backend == "python" else _core.load()
        if backend == "c" and lib is None:
            raise RuntimeError("the C core could not be built (no C compiler?); use 'python'")
        self.backend = "c" if lib is not None else "python"
        self.core: Core = CCore(lib, self.workspace) if lib is not None else PyCore(self.workspace)
        #: MuJoCo's warning text since the last reset (see :mod:`mjhop.mjwarn`)
        self.mujoco_warnings: list[str] = []
        self.settings = SimSettings(self.workspace, v_d, floor)
        self.landing = Landing(
            self.workspace, self.core, self.dt, self.settings, self.mujoco_warnings
        )
        #: a :class:`Sampler` made for this simulator: stepping then samples on its grid
        self.sampler: Sampler | None = None
        #: the stance of a contact other than MuJoCo's soft one (None: MuJoCo's contact)
        self.stance_part: StancePart | None = None

    # ------------------------------------------------------------------ state
    def reset(self, x_hat: np.ndarray, phase: Phase = Phase.FLIGHT) -> None:
        """Start from x_hat = [q, qdot, K_v] at time 0, taken as a lift-off (its x_G and time are
        the previous lift-off for sigma, eq. 18). ``extra_torque`` is kept.

        Parameters
        ----------
        x_hat
            The augmented state [q, qdot, K_v], shape (13,).
        phase
            The phase to start in.

        Raises
        ------
        ValueError
            If ``x_hat`` does not have 13 finite entries.
        """
        x_hat = np.asarray(x_hat, dtype=float)
        if x_hat.shape != (N_HAT,) or not np.all(np.isfinite(x_hat)):
            raise ValueError(f"x_hat must be {N_HAT} finite numbers, got {plain(x_hat)}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = x_hat[:N_Q]
        d.qvel[:] = x_hat[N_Q : 2 * N_Q]
        self.mujoco_warnings.clear()
        with mjwarn.captured(self.mujoco_warnings):
            mujoco.mj_forward(m, d)
        extra = list(self.ev.extra)
        ctypes.memset(ctypes.addressof(self.ev), 0, ctypes.sizeof(self.ev))
        self.ev.extra[:] = extra
        self.ev.phase = int(phase)
        self.ev.K_v = float(x_hat[-1])
        self.ev.toe_apex = self.ev.com_apex = -math.inf
        self.workspace.bufs[:] = 0.0
        self.workspace.ring[:] = 0.0
        self.landing.start(float(d.subtree_com[ROOT_BODY, 0]))
        if self.settings.feedback is not None:  # no correction carried over from a past run
            self.settings.apply_gains(self.settings.gains)

    def x_hat(self) -> np.ndarray:
        """The augmented state [q, qdot, K_v] (eq. 23).

        Returns
        -------
        numpy.ndarray
            x_hat, shape (13,).
        """
        return np.concatenate([self.data.qpos, self.data.qvel, [self.ev.K_v]])

    @property
    def phase(self) -> Phase:
        """The current phase (flight or stance)."""
        return Phase(self.ev.phase)

    @property
    def K_v(self) -> float:
        """The speed loop's K_v (m, eq. 14)."""
        return float(self.ev.K_v)

    @property
    def time(self) -> float:
        """The simulation time (s)."""
        return float(self.data.time)

    @property
    def fall(self) -> Fall | None:
        """The fall recorded in this run, or None."""
        return self.landing.run_state.fall

    def save(self) -> Snapshot:
        """The complete current state, for :meth:`restore`.

        Returns
        -------
        Snapshot
            A copy of the state (the settings other than v_d are not part of it).
        """
        ws, part = self.workspace, self.stance_part
        state = np.empty(ws.bufs.shape[1])
        mujoco.mj_getState(self.model, self.data, state, STATE_SPEC)
        return Snapshot(
            state,
            self.ev.copy(),
            copy.copy(self.landing.run_state),
            ws.bufs.copy(),
            ws.ring.copy(),
            self.settings.v_d,
            self.settings.applied_gains if self.settings.feedback is not None else None,
            None if part is None else part.save(),
        )

    def restore(self, snap: Snapshot) -> None:
        """Go back to a saved state (and the v_d and scheduled gains there).

        Parameters
        ----------
        snap
            A state from :meth:`save` of this simulator.
        """
        mujoco.mj_setState(self.model, self.data, snap.mj_state, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)
        ctypes.memmove(
            ctypes.addressof(self.ev), ctypes.addressof(snap.events), ctypes.sizeof(self.ev)
        )
        self.landing.run_state = copy.copy(snap.run)
        self.workspace.bufs[:] = snap.bufs
        self.workspace.ring[:] = snap.ring
        self.settings.restore_v_d(snap.v_d)
        if snap.applied is not None and self.settings.feedback is not None:
            self.settings.apply_gains(snap.applied)
        if self.stance_part is not None:
            self.stance_part.restore(snap.stance, self.phase)

    def apply_impulse(self, p_x: float) -> None:
        """A horizontal impulse p_x (N s) on the upper body (the wheel, at its centre D), at once:
        qdot += H^-1 J_D^T (p_x, 0, 0), with H and the Jacobian J_D of D at the current state.
        In flight this changes the total horizontal momentum by exactly p_x. In stance the
        tiptoe takes its share of the jump as a slip velocity, which MuJoCo's soft no-slip contact
        then removes within its time constant (solref), as in any step; the stance goes on
        unless the eq. (9) force at the new state is no longer positive, which is then a lift-off
        at this instant (as after a torque change).

        Parameters
        ----------
        p_x
            The impulse (N s).

        Raises
        ------
        ValueError
            If ``p_x`` is not finite.
        """
        p_x = float(p_x)
        if not math.isfinite(p_x):
            raise ValueError(f"p_x={plain(p_x)} must be a finite impulse in N s")
        if self.stance_part is not None and self.ev.phase:
            self.stance_part.impulse(p_x)
            return
        wheel_impulse(self.model, self.data, self._wheel, p_x, self.mujoco_warnings)
        self.ev.controls_changed = 1

    def applied_torques(self) -> np.ndarray:
        """(M_B, M_C, M_D) the motors applied in the last step: the controls within the torque
        limits, as MuJoCo clamps them.

        Returns
        -------
        numpy.ndarray
            The torques (N m), shape (3,).
        """
        return applied_torques(self.model, self.data)

    @property
    def torque_limits(self) -> tuple[float, float, float]:
        """The largest torque magnitude (N m) each motor (M_B, M_C, M_D) applies; inf where
        the limit is lifted (:func:`mjhop.params.torque_limits`)."""
        return params.torque_limits(self.model)

    # ------------------------------------------------------------------ settings (SimSettings)
    @property
    def gains(self) -> Gains:
        """The controller's gains (:attr:`SimSettings.gains
        <mjhop.sim.settings.SimSettings.gains>`)."""
        return self.settings.gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self.settings.gains = gains

    @property
    def schedule(self) -> GainSchedule | None:
        """The gain schedule in v_d, or None (:attr:`SimSettings.schedule
        <mjhop.sim.settings.SimSettings.schedule>`)."""
        return self.settings.schedule

    @schedule.setter
    def schedule(self, schedule: GainSchedule | None) -> None:
        self.settings.schedule = schedule

    @property
    def K_v_feedforward(self) -> Callable[[float], float] | None:
        """The K_v feed-forward, or None (:attr:`SimSettings.K_v_feedforward
        <mjhop.sim.settings.SimSettings.K_v_feedforward>`)."""
        return self.settings.K_v_feedforward

    @K_v_feedforward.setter
    def K_v_feedforward(self, K_v_star: Callable[[float], float] | None) -> None:
        self.settings.K_v_feedforward = K_v_star

    @property
    def feedback(self) -> StrideFeedback | None:
        """The stride feedback (:mod:`mjhop.feedback`; None, the default: the paper's
        controller); see :attr:`mjhop.sim.settings.SimSettings.feedback`."""
        return self.settings.feedback

    @feedback.setter
    def feedback(self, feedback: StrideFeedback | None) -> None:
        self.settings.feedback = feedback

    @property
    def applied_gains(self) -> Gains:
        """The gains of the current stride (:attr:`gains` plus the feedback's correction)."""
        return self.settings.applied_gains

    def apply_feedback(self) -> None:
        """Apply the stride feedback at the current state, taken as a lift-off whose K_v is
        K_v after eq. (22) (:meth:`mjhop.sim.landing.Landing.apply_feedback`): what a run does
        at every lift-off, for a start that is one (:meth:`stride_map`, a run started on the
        gait). Nothing without a feedback."""
        self.landing.run_state.K_v_paper = float(self.ev.K_v)
        self.landing.apply_feedback()

    @property
    def v_d(self) -> float:
        """The speed (m/s) the loop (18)-(22) tracks; setting it ends a :meth:`ramp`."""
        return self.settings.v_d

    @v_d.setter
    def v_d(self, v_d: float) -> None:
        """The target speed from now on. With a stride feedback, set at the lift-off just
        landed (a step of v_d between strides, or the gait start it corrected), the lift-off's
        correction is made again at the new v_d (K(v_d), x_hat*(v_d)); a step from v_old that
        the feedback has a planned transition for (:mod:`mjhop.transition`) starts it there."""
        v_old = self.settings.v_d
        self.settings.v_d = v_d
        rs, fb = self.landing.run_state, self.settings.feedback
        if (
            fb is not None
            and self.phase is Phase.FLIGHT
            and self.data.time == rs.t_prev_liftoff
            and (rs.n_strides > 0 or self.landing.last_du is not None)
        ):
            if v_d != v_old:
                self.landing.arm_transition(fb.transition(v_old, v_d), rs.n_strides)
            self.landing.apply_feedback()

    def arm_drop_transition(self) -> bool:
        """After a :meth:`reset` to the standing drop with v_d set: start the stride
        feedback's planned transition from the drop to v_d (:mod:`mjhop.transition`) at the
        run's first lift-off, if it has one.

        Returns
        -------
        bool
            Whether a transition was armed (False without a feedback or such a transition).
        """
        fb = self.settings.feedback
        tr = None if fb is None else fb.transition(DROP, self.v_d)
        if tr is not None:
            self.landing.arm_transition(tr, DROP_FIRST_LIFTOFF)
        return tr is not None

    @property
    def v_target(self) -> float:
        """The speed (m/s) a :meth:`ramp` ends at; v_d after a plain setting of v_d."""
        return self.settings.v_target

    def ramp(self, v_target: float, rate: float = RAMP_RATE, start: float | None = None) -> None:
        """Ramp v_d towards ``v_target``, a step at every lift-off
        (:meth:`SimSettings.ramp <mjhop.sim.settings.SimSettings.ramp>`).

        Parameters
        ----------
        v_target
            The speed the ramp ends at (m/s).
        rate
            The largest step of v_d per stride (m/s).
        start
            Where v_d starts (m/s); default: where it is.

        Raises
        ------
        ValueError
            If a speed is not finite, ``rate`` is not positive, or the schedule or the K_v
            feed-forward does not cover ``v_target``.
        """
        self.settings.ramp(v_target, rate, start)

    @property
    def law_enabled(self) -> bool:
        """Whether the paper's torque law (eqs. 11-17) runs."""
        return self.settings.law_enabled

    @law_enabled.setter
    def law_enabled(self, on: bool) -> None:
        self.settings.law_enabled = on

    @property
    def extra_torque(self) -> tuple[float, float, float]:
        """Torques (N m) added to the law's (M_B, M_C, M_D) in every step."""
        return self.settings.extra_torque

    @extra_torque.setter
    def extra_torque(self, tau: Any) -> None:
        self.settings.extra_torque = tau

    @property
    def ground_height(self) -> float:
        """The ground height h (m) under the tiptoe (:attr:`SimSettings.ground_height
        <mjhop.sim.settings.SimSettings.ground_height>`)."""
        return self.settings.ground_height

    @ground_height.setter
    def ground_height(self, h: float) -> None:
        self.settings.ground_height = h

    # ------------------------------------------------------------------ records (Landing)
    @property
    def run_state(self) -> RunState:
        """The stride-level state: the previous lift-off, the counters, the fall."""
        return self.landing.run_state

    @property
    def last_stride(self) -> StrideRecord | None:
        """The record of the last stride closed, or None."""
        return self.landing.last_stride

    @property
    def last_impact(self) -> ImpactRecord | None:
        """The record of the last stride's touchdown, or None."""
        return self.landing.last_impact

    # ------------------------------------------------------------------ stepping
    def step(self) -> Event | None:
        """One step (shortened at an event); the event it lands on, if any.

        Returns
        -------
        ~mjhop.sim.records.Event | None
            The event landed on, or None.

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            If the hopper fell at an earlier call (reset first), or MuJoCo reported an
            instability or the state became non-finite.
        """
        return self._advance(math.inf, 1)

    def advance(self, t_stop: float) -> Event | None:
        """Step until ``time >= t_stop`` or an event, whichever comes first (or, with a
        ``sampler``, until it is full: then the return is None before t_stop).

        Parameters
        ----------
        t_stop
            The time to stop at (s).

        Returns
        -------
        ~mjhop.sim.records.Event | None
            The event stopped at, or None (t_stop reached, or the sampler full).

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            If the hopper fell at an earlier call (reset first), or MuJoCo reported an
            instability or the state became non-finite.
        """
        while self.data.time < t_stop:
            event = self._advance(t_stop, 1 << 62)
            if event is not None:
                return event
            if self.sampler is not None and self.sampler.full:
                break
        return None

    def sample_due(self) -> None:
        """Let the ``sampler`` take the current state if it is due (as after a step)."""
        if self.sampler is not None:
            self.core.sample_due(self.sampler)

    def _advance(self, t_stop: float, max_steps: int) -> Event | None:
        with mjwarn.captured(self.mujoco_warnings):
            return self._advance_captured(t_stop, max_steps)

    def _advance_captured(self, t_stop: float, max_steps: int) -> Event | None:
        fall = self.pending_fall()
        if fall is not None:
            return fall
        part = self.stance_part
        if part is None:
            return self.finish(self.core.advance(t_stop, max_steps, self.sampler))
        if self.ev.phase:
            if self.sampler is not None:
                raise SimulationError("a stance part samples no stance: detach the sampler")
            return self.finish(part.stance(t_stop, max_steps))
        event = self.finish(self.core.advance(t_stop, max_steps, self.sampler))
        return part.impact() if event is Event.TOUCHDOWN else event

    def pending_fall(self) -> Event | None:
        """What a step would see first: ``Event.FALL`` for a fall recorded at an event landed by
        the last call (once), else None.

        Returns
        -------
        ~mjhop.sim.records.Event | None
            ``Event.FALL`` or None.

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            If the fall was reported already (reset first).
        """
        rs = self.landing.run_state
        if rs.fall is None:
            return None
        if not rs.fall_reported:  # recorded at an event landed by the last call
            rs.fall_reported = True
            return Event.FALL
        raise SimulationError(f"the hopper fell at t={rs.fall.time:.4f} s; reset first")

    def finish(self, code: Code) -> Event | None:
        """Land the event the core stopped at and check the state it was landed on (the second
        half of a step; a fleet's core, :mod:`mjhop.env.fleet`, hands its codes here); the
        stance part's own codes (:attr:`StancePart.codes`) are the part's to land. Call it
        inside :func:`mjhop.mjwarn.captured` with :attr:`mujoco_warnings`.

        Parameters
        ----------
        code
            What the core stopped at.

        Returns
        -------
        ~mjhop.sim.records.Event | None
            The event landed on, or None.

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            On a MuJoCo instability or a non-finite state.
        """
        if self.stance_part is not None and code in self.stance_part.codes:
            return self.stance_part.finish(code)
        sp = self.sampler
        event = self.landing.land(code)
        if code not in (Code.RUNNING, Code.HEALTH) and flagged(self.data):
            self.landing.check_health()  # the event landing's steps went unstable: raises
        if code != Code.RUNNING:  # event landing may have stepped back in time
            self.ev.t_step = self.data.time
        if sp is not None and code != Code.RUNNING:
            self.sample_due()  # the state the event was landed on (a step that was redone)
        return event

    # ------------------------------------------------------------------ runs
    def stride_map(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideRecord]:
        """Poincare map at lift-off: x_hat (taken as a lift-off) -> the next lift-off state.

        With a stride feedback, x_hat is the lift-off state the feedback sees (K_v after eq. 22,
        before the correction): the start gets the correction, and the state returned is the
        next lift-off's before its correction (:meth:`Landing.x_hat_paper`), so that the map is
        the closed loop's, x_hat_k -> x_hat_k+1.

        Parameters
        ----------
        x_hat
            The lift-off state [q, qdot, K_v], shape (13,).

        Returns
        -------
        tuple[numpy.ndarray, ~mjhop.sim.records.StrideRecord]
            The next lift-off's x_hat, shape (13,), and the stride's record.

        Raises
        ------
        ~mjhop.sim.records.FallError
            If the hopper falls during the stride, or no lift-off comes within
            ``MAX_STRIDE_TIME``.
        """
        self.reset(x_hat)
        if self.settings.feedback is not None:
            self.apply_feedback()
        while True:
            event = self.advance(MAX_STRIDE_TIME)
            if event is Event.LIFTOFF:
                assert self.last_stride is not None
                if self.settings.feedback is not None:
                    return self.landing.x_hat_paper(), self.last_stride
                return self.x_hat(), self.last_stride
            if event is Event.FALL:
                assert self.fall is not None
                raise FallError(f"fell during the stride at v_d={self.v_d}: {self.fall.reason}")
            if event is None:
                raise FallError(f"no lift-off within {MAX_STRIDE_TIME} s at v_d={self.v_d}")

    def run(self, hops: int) -> RunResult:
        """Step until ``hops`` lift-offs (or a fall) and collect the records (a sampler is
        detached).

        Parameters
        ----------
        hops
            The number of strides to run.

        Returns
        -------
        ~mjhop.sim.records.RunResult
            The stride and impact records and the fall, if any.

        Raises
        ------
        ValueError
            If ``hops < 1``.
        ~mjhop.sim.records.SimulationError
            If fewer than ``hops`` strides end by ``MAX_STRIDE_TIME * hops`` without a fall, or
            MuJoCo reports an instability.
        """
        if hops < 1:
            raise ValueError(f"hops={hops} must be a positive number of strides")
        strides: list[StrideRecord] = []
        impacts: list[ImpactRecord] = []
        t_limit = self.data.time + MAX_STRIDE_TIME * hops
        for stop in stepping(self, t_limit):
            if stop.event is Event.LIFTOFF:
                assert self.last_stride is not None and self.last_impact is not None
                strides.append(self.last_stride)
                impacts.append(self.last_impact)
                if len(strides) == hops:
                    break
        if len(strides) < hops and self.fall is None:
            raise SimulationError(f"no progress: {len(strides)} strides by t={t_limit} s")
        return RunResult(self.v_target, hops, strides, impacts, self.fall, int(self.ev.n_split))


def _constants(model: mujoco.MjModel, mass: float, tip_radius: float, dt: float) -> HopConst:
    """The core's constants: the event policy (:mod:`mjhop.sim.policy`), the model's numbers and
    the site ids it reads. The gains, the law switch (here on) and the ground height (here 0)
    are set by the :class:`~mjhop.sim.settings.SimSettings`."""
    site = {s: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in "BCD"}
    return HopConst(
        mass=mass,
        tip_radius=tip_radius,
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
        ring_cap=int(SLIP_END_MARGIN / dt) + 16,
        spec=int(STATE_SPEC),
        law_enabled=1,
        ground=0.0,
        dt=dt,
        touchdown_target=TOUCHDOWN_TARGET,
        bisections=LIFTOFF_BISECTIONS,
    )


def wheel_impulse(
    model: mujoco.MjModel, data: mujoco.MjData, wheel: int, p_x: float, warnings: list[str]
) -> None:
    """qdot += H^-1 J_D^T (p_x, 0, 0): a horizontal impulse p_x on the wheel's centre D, with H
    and the Jacobian J_D at the data's state (then the data's derived quantities at the new
    velocities).

    Parameters
    ----------
    model
        The model (the hopper, or its pinned twin: then H is the stance's and the pin takes the
        impulsive reaction).
    data
        Its data; the velocities change.
    wheel
        The wheel body's id in ``model``.
    p_x
        The impulse (N s), finite.
    warnings
        Where MuJoCo's warnings go (:func:`mjhop.mjwarn.captured`).
    """
    with mjwarn.captured(warnings):
        mujoco.mj_forward(model, data)  # H and the kinematics at the current state
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacBodyCom(model, data, jacp, None, wheel)
    dq = np.empty((1, model.nv))
    mujoco.mj_solveM(model, data, dq, p_x * jacp[:1])
    data.qvel[:] += dq[0]
    with mjwarn.captured(warnings):
        mujoco.mj_forward(model, data)
