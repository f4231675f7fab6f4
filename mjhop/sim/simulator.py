"""The simulator: settings, reset/save/restore, event landing, runs and the stride map (see
:mod:`mjhop.sim` for the event policy). The per-step loop is its core's
(:mod:`mjhop.sim.backends.core`)."""

from __future__ import annotations

import copy
import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjhop import mjwarn
from mjhop.control import Phase
from mjhop.messages import plain
from mjhop.params import N_HAT, N_Q, Gains, HopperParams, load_model
from mjhop.quantities import ROOT_BODY
from mjhop.sim.backends import build as _core
from mjhop.sim.backends.core import CCore, Core, Workspace
from mjhop.sim.backends.layout import Code, HopConst, HopState
from mjhop.sim.backends.pycore import PyCore, flagged
from mjhop.sim.landing import EventLanding, RunState
from mjhop.sim.policy import (
    AIRBORNE_HEIGHT,
    CHECK_EVERY,
    HIP_MIN_HEIGHT,
    LIFTOFF_GUARD,
    MAX_AIRBORNE,
    MAX_STRIDE_TIME,
    OMEGA_MAX,
    REBOUND_WINDOW,
    SLIP_END_MARGIN,
    STATE_SPEC,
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
from mjhop.sim.settings import Settings


@dataclass(frozen=True)
class Snapshot:
    """A complete simulator state: MuJoCo's integration state (with warmstart), the event state,
    the saved pre-step states the event location uses, the slip tracker and the v_d of a ramp."""

    mj_state: np.ndarray
    events: HopState
    run: RunState
    bufs: np.ndarray
    ring: np.ndarray
    v_d: float


class Simulator(Settings, EventLanding):
    """The hopper in MuJoCo with the paper's controller and event-located phase switches.

    ``Simulator(gains, v_d)`` loads ``assets/hopper.xml`` (or ``xml_path``; or a compiled
    ``model``, which is copied: the simulator changes its time step at events).

    ``backend``: ``"c"`` runs the per-step loop in the compiled core
    (``mjhop/sim/backends/_core.c``),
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
        n = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.ev = HopState()
        self.workspace = Workspace(
            self.model,
            self.data,
            self._const,
            self.ev,
            bufs=np.zeros((2, n)),
            ring=np.zeros((2, self._const.ring_cap)),
            gains=gains if gains is not None else Gains(),
        )
        self._bufs, self._ring = self.workspace.bufs, self.workspace.ring
        lib = None if backend == "python" else _core.load()
        if backend == "c" and lib is None:
            raise RuntimeError("the C core could not be built (no C compiler?); use 'python'")
        self.backend = "c" if lib is not None else "python"
        self.core: Core = CCore(lib, self.workspace) if lib is not None else PyCore(self.workspace)
        self.gains = self.workspace.gains
        self.v_d = v_d
        self.run_state = RunState()
        self.last_stride: StrideRecord | None = None
        self.last_impact: ImpactRecord | None = None
        #: MuJoCo's warning text since the last reset (see :mod:`mjhop.mjwarn`)
        self.mujoco_warnings: list[str] = []
        #: a :class:`Sampler` made for this simulator: stepping then samples on its grid
        self.sampler: Sampler | None = None

    # ------------------------------------------------------------------ state
    def reset(self, x_hat: np.ndarray, phase: Phase = Phase.FLIGHT) -> None:
        """Start from x_hat = [q, qdot, K_v] at time 0, taken as a lift-off (its x_G and time are
        the previous lift-off for sigma, eq. 18). ``extra_torque`` is kept."""
        x_hat = np.asarray(x_hat, dtype=float)
        if x_hat.shape != (N_HAT,) or not np.all(np.isfinite(x_hat)):
            raise ValueError(f"x_hat must be {N_HAT} finite numbers, got {plain(x_hat)}")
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
        self.run_state = RunState(x_G_prev_liftoff=float(d.subtree_com[ROOT_BODY, 0]))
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
        self._on_speed_change()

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
        if self.sampler is not None:
            self.core.sample_due(self.sampler)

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
        code = self.core.advance(t_stop, max_steps, sp)
        event = self._handle(code)
        if code not in (Code.RUNNING, Code.HEALTH) and flagged(self.data):
            self._check_health()  # the event landing's steps went unstable: raises
        if code != Code.RUNNING:  # event landing may have stepped back in time
            self.ev.t_step = self.data.time
        if sp is not None and code != Code.RUNNING:
            self.sample_due()  # the state the event was landed on (a step that was redone)
        return event

    def _handle(self, code: Code) -> Event | None:
        """Land the event a stepping loop stopped at (see the module docstring)."""
        if code == Code.TOUCHDOWN:
            self._land_touchdown()
            return Event.TOUCHDOWN
        if code == Code.LIFTOFF:
            return self._land_liftoff()
        if code == Code.SPLIT:
            return Event.SPLIT_STANCE
        if code == Code.AIRBORNE:
            self._close_stride()
            return Event.LIFTOFF
        if code == Code.LIFTOFF_HERE:  # at the start of the step just taken
            mujoco.mj_setState(self.model, self.data, self._bufs[self.ev.flip], STATE_SPEC)
            self._close_stride()
            return Event.LIFTOFF
        if code == Code.HEALTH:
            self._check_health()
            if self.run_state.fall is None:
                return None
            self.run_state.fall_reported = True
            return Event.FALL
        return None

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
        """Step until ``hops`` lift-offs (or a fall) and collect the records (a sampler is
        detached)."""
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
