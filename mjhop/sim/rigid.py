"""The rigid-contact engine: :class:`RigidSimulator`, the paper's own contact model (Sec. 2.2)
stepped by MuJoCo.

Flight runs in the full hopper with its tiptoe contact removed
(:func:`mjhop.ideal.contact_free_model`), in the event-located :class:`~mjhop.sim.Simulator`
(its core, flight law, extra torques, apex trackers and touchdown landed on z_A = h, eq. 4). At
touchdown the velocities jump by the impact map (5)-(6) (:func:`mjhop.ideal.impact_velocity`),
and the stance runs in the fixed-base twin (:func:`mjhop.ideal.pinned_model`, the tiptoe
pinned at (x_A, h)) with the stance law (15)-(17) plus the extra torques. Lift-off is where the
pin's vertical reaction lambda_z (eq. 7) reaches zero, landed on by bisecting the step length;
there the stride closes as in :class:`~mjhop.sim.landing.Landing` (sigma, K_v by eq. 22, the
speed ramp and the stride feedback) and flight resumes in the full model.

The rigid contact cannot slip: a stance whose reaction leaves the friction cone of the MJCF's
tiptoe pair, |lambda_x| > mu lambda_z (:func:`mjhop.ideal.tiptoe_friction`), is a fall of kind
``"slip"``: the impact's impulse, and the stance force while lambda_z is at least
:data:`~mjhop.sim.policy.SLIP_LOAD_FRACTION` of its peak so far in the stance (lambda_x does not
vanish at lift-off, so the ratio diverges in the last instants of every stance: the reference
model's required friction leaves them out the same way). The other falls are the simulator's
(its ``check_health``, every millisecond of the stance, as in the soft engine). During stance
the full model's data holds the pinned state (x_A, z_A = h, zero tiptoe velocity), so
observers of ``data`` see one hopper throughout.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjhop.control import Phase, stance_torques
from mjhop.ideal import (
    contact_free_model,
    impact_impulse,
    impact_velocity,
    pin_reaction,
    pinned_model,
    tiptoe_friction,
)
from mjhop.messages import plain
from mjhop.params import Gains, load_model
from mjhop.sim.policy import (
    CHECK_EVERY,
    HIP_MIN_HEIGHT,
    LIFTOFF_BISECTIONS,
    OMEGA_MAX,
    SLIP_LOAD_FRACTION,
    STATE_SPEC,
)
from mjhop.sim.records import Event, Fall, SimulationError
from mjhop.sim.simulator import Simulator, Snapshot, wheel_impulse

#: The rigid engine's time step (s): the largest of the measured ones whose nontrivial Floquet
#: multipliers at A, B and C are within 0.01 of the reference model's
#: (``docs/rigid_dt.json``, ``bench/rigid_dt.py``).
RIGID_DT = 5e-4


#: mj_forwardSkip from here on: the actuation and acceleration stages (no sensors in the twin).
_AFTER_VELOCITY = mujoco.mjtStage.mjSTAGE_VEL


@dataclass(frozen=True)
class RigidSnapshot(Snapshot):
    """A :class:`~mjhop.sim.Snapshot` with the pinned twin's state.

    Parameters
    ----------
    twin
        The twin's integration state (``STATE_SPEC``).
    x_A
        The pin's horizontal position (m).
    lambda_z_peak
        The largest lambda_z of the stance so far (N).
    required_friction
        The stance's friction requirement so far.
    """

    twin: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    x_A: float = 0.0
    lambda_z_peak: float = 0.0
    required_friction: float = 0.0


class RigidSimulator(Simulator):
    """The hopper with rigid, inelastic, no-slip contact (see the module docstring): the
    interface of :class:`~mjhop.sim.Simulator` (reset, advance, the settings, the records,
    save/restore, impulses), without a :class:`~mjhop.sim.Sampler` in stance.

    Parameters
    ----------
    gains
        The controller's gains; ``None``: the defaults.
    v_d
        The initial target speed (m/s).
    xml_path
        The MJCF; ``None``: ``assets/hopper.xml``.
    dt
        The time step of both phases (s); ``None``: :data:`RIGID_DT`.
    backend
        The flight core (:class:`~mjhop.sim.Simulator`'s ``backend``).
    torque_limits
        Whether the motors apply at most the MJCF's ``ctrlrange``.

    Raises
    ------
    ValueError
        If ``dt`` is not a positive finite time step, or as :class:`~mjhop.sim.Simulator`.
    mjhop.params.ModelError
        If the MJCF cannot be read or has no tiptoe contact pair.
    """

    def __init__(
        self,
        gains: Gains | None = None,
        v_d: float = 0.0,
        *,
        xml_path: str | Path | None = None,
        dt: float | None = None,
        backend: str = "auto",
        torque_limits: bool = True,
    ) -> None:
        dt = RIGID_DT if dt is None else dt
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={plain(dt)} must be a positive time step in s")
        free = contact_free_model(xml_path)
        free.opt.timestep = dt
        super().__init__(gains, v_d, model=free, backend=backend, torque_limits=torque_limits)
        #: the fixed-base twin of the stance, and its data
        self.twin = pinned_model(xml_path)
        self.twin.opt.timestep = self.dt
        if not torque_limits:
            self.twin.actuator_ctrllimited[:] = 0
        self.twin_data = mujoco.MjData(self.twin)
        full = load_model(xml_path)
        #: the friction coefficient of the MJCF's tiptoe pair
        self.friction = tiptoe_friction(full)
        self._x_A = 0.0
        self._lambda_z_peak = 0.0
        #: the friction coefficient the last (or current) stance needed: max |lambda_x| /
        #: lambda_z over its impact and its loaded steps (0 before the first touchdown)
        self.required_friction = 0.0
        self._start = np.empty(mujoco.mj_stateSize(self.twin, STATE_SPEC))
        self._law = self._stance_law()
        self._sites = tuple(
            mujoco.mj_name2id(self.twin, mujoco.mjtObj.mjOBJ_SITE, name) for name in "BCD"
        )
        #: the stance's fall checks run every this many steps: CHECK_EVERY steps of the MJCF's
        #: time step (1 ms), as in the soft engine
        self._check_every = max(1, round(CHECK_EVERY * full.opt.timestep / dt))

    # ------------------------------------------------------------------ state
    def save(self) -> RigidSnapshot:
        """The complete current state, the twin's included (see :meth:`Simulator.save`).

        Returns
        -------
        RigidSnapshot
            A copy of the state.
        """
        snap = super().save()
        twin = np.empty_like(self._start)
        mujoco.mj_getState(self.twin, self.twin_data, twin, STATE_SPEC)
        fields = {f.name: getattr(snap, f.name) for f in dataclasses.fields(Snapshot)}
        return RigidSnapshot(
            **fields,
            twin=twin,
            x_A=self._x_A,
            lambda_z_peak=self._lambda_z_peak,
            required_friction=self.required_friction,
        )

    def restore(self, snap: Snapshot) -> None:
        """Go back to a saved state (see :meth:`Simulator.restore`).

        Parameters
        ----------
        snap
            A state from :meth:`save` of this simulator.

        Raises
        ------
        TypeError
            If ``snap`` is not a :class:`RigidSnapshot`.
        """
        if not isinstance(snap, RigidSnapshot):
            raise TypeError(f"a RigidSimulator restores a RigidSnapshot, not {type(snap).__name__}")
        super().restore(snap)
        mujoco.mj_setState(self.twin, self.twin_data, snap.twin, STATE_SPEC)
        self._x_A, self._lambda_z_peak = snap.x_A, snap.lambda_z_peak
        self.required_friction = snap.required_friction
        if self.phase is Phase.STANCE:
            mujoco.mj_forward(self.twin, self.twin_data)
            self._sync()

    def apply_impulse(self, p_x: float) -> None:
        """A horizontal impulse p_x (N s) on the wheel's centre D. In flight as
        :meth:`Simulator.apply_impulse`; in stance the pin takes the impulsive reaction:
        qdot += H_pin^-1 J_D^T (p_x, 0, 0) in the pinned twin.

        Parameters
        ----------
        p_x
            The impulse (N s).

        Raises
        ------
        ValueError
            If ``p_x`` is not finite.
        """
        if self.phase is Phase.FLIGHT:
            super().apply_impulse(p_x)
            return
        p_x = float(p_x)
        if not math.isfinite(p_x):
            raise ValueError(f"p_x={plain(p_x)} must be a finite impulse in N s")
        m = self.twin
        wheel = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wheel")
        wheel_impulse(m, self.twin_data, wheel, p_x, self.mujoco_warnings)
        self._sync()

    # ------------------------------------------------------------------ stepping
    def _advance_captured(self, t_stop: float, max_steps: int) -> Event | None:
        if self.phase is Phase.FLIGHT or self.landing.run_state.fall is not None:
            event = super()._advance_captured(t_stop, max_steps)
            if event is Event.TOUCHDOWN:
                return self._impact()
            return event
        if self.sampler is not None:
            raise SimulationError("the rigid engine samples no stance: detach the sampler")
        return self._stance(t_stop, max_steps)

    def _impact(self) -> Event:
        """F2G: the impact map (5)-(6) at the landed touchdown, into the pinned twin."""
        m, d, td = self.model, self.data, self.twin_data
        qdot_plus = impact_velocity(m, d)
        Lambda_x, Lambda_z = impact_impulse(m, d)
        self._x_A = float(d.qpos[0])
        mujoco.mj_resetData(self.twin, td)
        td.qpos[:] = d.qpos[2:]
        td.qvel[:] = qdot_plus[2:]
        td.time = d.time
        self._lambda_z_peak = 0.0
        self.required_friction = float(abs(Lambda_x) / Lambda_z) if Lambda_z > 0.0 else math.inf
        self._sync()
        if not abs(Lambda_x) <= self.friction * Lambda_z:
            need = f"{abs(Lambda_x) / Lambda_z:.3g}" if Lambda_z > 0.0 else "inf (Lambda_z <= 0)"
            return self._fall(
                f"the impact needs |Lambda_x| / Lambda_z = {need} (friction {self.friction:g})"
            )
        return Event.TOUCHDOWN

    def _stance(self, t_stop: float, max_steps: int) -> Event | None:
        """Pinned stance steps until t_stop, max_steps, a lift-off (landed on by bisection)
        or a fall; the fall and health checks every ``_check_every`` steps (about 1 ms, the
        soft engine's cadence) and at the end."""
        twin, td, start, dt = self.twin, self.twin_data, self._start, self.dt
        self._law = self._stance_law()
        n_warnings = len(self.mujoco_warnings)
        forward_done = False  # the data holds mj_forward at this state with its stance torques
        for k in range(max_steps):
            if td.time >= t_stop:
                break
            mujoco.mj_getState(twin, td, start, STATE_SPEC)
            if forward_done:  # mj_step1, the torques and mj_step2 would recompute the same
                mujoco.mj_Euler(twin, td)
            else:
                self._twin_step(dt)
            v = td.qvel
            if not math.isfinite(v[0] + v[1] + v[2] + v[3]):
                raise SimulationError(f"non-finite stance at t={td.time:.6f} s")
            lambda_x, lambda_z = self._reaction()
            forward_done = True
            if lambda_z <= 0.0:
                self._check_warnings(n_warnings)
                self._land_liftoff()
                return Event.LIFTOFF
            if self._slipped(lambda_x, lambda_z):
                self._sync()
                return self._fall(
                    f"the stance needs |lambda_x| / lambda_z = {abs(lambda_x) / lambda_z:.3g} "
                    f"(friction {self.friction:g}) at lambda_z = {lambda_z:.4g} N"
                )
            if (k + 1) % self._check_every == 0 and self._needs_look():
                if self._unhealthy(n_warnings):
                    return Event.FALL
        self._sync()
        return Event.FALL if self._unhealthy(n_warnings) else None

    def _check_warnings(self, n_warnings: int) -> None:
        """Raise if MuJoCo warned in the twin since the stance call began."""
        if self.twin_data.warning.number.any() or len(self.mujoco_warnings) > n_warnings:
            t = float(self.twin_data.time)
            raise SimulationError(f"MuJoCo instability in the stance at t={t:.6f} s")

    def _needs_look(self) -> bool:
        """Does the periodic check need a look (PyCore.unhealthy on the twin, whose heights are
        above the pin): a hinge faster than OMEGA_MAX, B, C or D below the ground, D less than
        HIP_MIN_HEIGHT above it? (MuJoCo's warnings are looked at at the lift-off and at the
        end of the advance.)"""
        td, (b, c, d) = self.twin_data, self._sites
        v, z = td.qvel, td.site_xpos
        return (
            max(abs(v[0]), abs(v[1]), abs(v[2]), abs(v[3])) > OMEGA_MAX
            or min(z[b, 2], z[c, 2], z[d, 2]) < 0.0
            or z[d, 2] < HIP_MIN_HEIGHT
        )

    def _unhealthy(self, n_warnings: int) -> bool:
        """The simulator's fall checks at the pinned state (a fall is recorded and reported)."""
        self._check_warnings(n_warnings)
        self._sync()
        self.landing.check_health()
        if self.landing.run_state.fall is None:
            return False
        self.landing.run_state.fall_reported = True
        return True

    def _slipped(self, lambda_x: float, lambda_z: float) -> bool:
        """Whether the loaded stance force is outside the friction cone."""
        self._lambda_z_peak = max(self._lambda_z_peak, lambda_z)
        if lambda_z < SLIP_LOAD_FRACTION * self._lambda_z_peak:
            return False
        ratio = abs(lambda_x) / lambda_z
        self.required_friction = max(self.required_friction, ratio)
        return ratio > self.friction

    def _fall(self, reason: str) -> Event:
        rs = self.landing.run_state
        rs.fall = Fall(float(self.data.time), reason, "slip")
        rs.fall_reported = True
        return Event.FALL

    def _stance_law(self) -> tuple[Gains | None, float, float, float, float]:
        """What the stance torques of one advance use: the stride's gains (None: the law is
        off), the extra torques, and the potential energy M g h of the pin's height h (the
        twin's energy is measured from the pin, the full model's from z = 0)."""
        e = self.ev.extra
        gains = self.settings.applied_gains if self.settings.law_enabled else None
        lift = -self.mass * float(self.model.opt.gravity[2]) * self.settings.ground_height
        return (gains, e[0], e[1], e[2], lift)

    def _torques(self) -> tuple[float, float, float]:
        """The stance law (15)-(17), if on, plus the extra torques (:meth:`_stance_law`)."""
        g, e0, e1, e2, lift = self._law
        if g is None:
            return (e0, e1, e2)
        td = self.twin_data
        _, th12, th23, th_r = td.qpos.tolist()
        E_pot, E_kin = td.energy.tolist()
        law = stance_torques(g, th12, th23, th_r, float(td.qvel[3]), E_pot + E_kin + lift)
        return (law[0] + e0, law[1] + e1, law[2] + e2)

    def _twin_step(self, h: float) -> None:
        """mj_step1, the stance torques, mj_step2 in the twin, with step length h."""
        twin, td = self.twin, self.twin_data
        twin.opt.timestep = h
        try:
            mujoco.mj_step1(twin, td)
            td.ctrl[:] = self._torques()
            mujoco.mj_step2(twin, td)
        finally:
            twin.opt.timestep = self.dt

    def _reaction(self) -> tuple[float, float]:
        """(lambda_x, lambda_z) of the pin at the current state with the stance torques there
        (eq. 9): the stages of ``mj_forward`` (sensors aside) around the torques, so the data
        then holds the forward dynamics of the step that follows."""
        twin, td = self.twin, self.twin_data
        mujoco.mj_step1(twin, td)  # the position and velocity stages, the energy
        td.ctrl[:] = self._torques()
        mujoco.mj_forwardSkip(twin, td, _AFTER_VELOCITY, 1)  # and the acceleration
        return pin_reaction(twin, td)

    def _land_liftoff(self) -> None:
        """G2F (eq. 7): bisect the last step's length on lambda_z > 0, land on the lift-off and
        close the stride (x_G = x_A + the twin's CoM)."""
        twin, td, start, dt = self.twin, self.twin_data, self._start, self.dt
        lo, hi = 0.0, dt
        for _ in range(LIFTOFF_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            mujoco.mj_setState(twin, td, start, STATE_SPEC)
            self._twin_step(mid)
            if self._reaction()[1] > 0.0:
                lo = mid
            else:
                hi = mid
        mujoco.mj_setState(twin, td, start, STATE_SPEC)
        self._twin_step(hi)
        if not math.isfinite(float(td.time)):
            raise SimulationError("non-finite time at the lift-off")
        mujoco.mj_kinematics(twin, td)
        mujoco.mj_comPos(twin, td)
        x_G = self._x_A + float(td.subtree_com[1, 0])
        self._sync()
        mujoco.mj_forward(self.model, self.data)
        self.landing.close_stride(x_G)
        self.ev.t_step = self.data.time

    def _sync(self) -> None:
        """The full model's data at the pinned state: q = [x_A, h, q_twin], qdot = [0, 0,
        qdot_twin], the twin's time and controls, and its kinematics."""
        d, td = self.data, self.twin_data
        d.qpos[0], d.qpos[1] = self._x_A, self.settings.ground_height
        d.qpos[2:] = td.qpos
        d.qvel[:2] = 0.0
        d.qvel[2:] = td.qvel
        d.ctrl[:] = td.ctrl
        d.time = td.time
        mujoco.mj_kinematics(self.model, d)
        self.ev.t_step = d.time
