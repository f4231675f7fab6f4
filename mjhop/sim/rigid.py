"""The rigid-contact engine: :class:`RigidSimulator`, the paper's own contact model (Sec. 2.2)
stepped by MuJoCo.

Flight runs in the full hopper with its tiptoe contact removed
(:func:`mjhop.ideal.contact_free_model`), in the event-located :class:`~mjhop.sim.Simulator`
(its core, flight law, extra torques, apex trackers and touchdown landed on z_A = h, eq. 4). At
touchdown the velocities jump by the impact map (5)-(6) (qdot+ = qdot- + H^-1 G^T Lambda with
G = [I_2 0], the form of :func:`mjhop.ideal.impact_velocity` written for the slides), and the
stance runs in the fixed-base twin (:func:`mjhop.ideal.pinned_model`, the tiptoe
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
(its ``check_health``, every millisecond of the stance since the touchdown, as in the soft
engine, and at the end of every advance). During stance the full model's data holds the pinned
state (x_A, z_A = h, zero tiptoe velocity), so observers of ``data`` see one hopper throughout.

The impact, the stance and the lift-off are the simulator's part :attr:`RigidSimulator.rigid`
(:mod:`mjhop.sim.backends.rigidcore`): the compiled ``_rigid.c``, which the fleet's kernel
(:mod:`mjhop.sim.fleet`) steps too, on its threads, or its Python twin
(:class:`~mjhop.sim.backends.pyrigid.PyRigid`), bit for bit the same.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjhop.control import Phase
from mjhop.ideal import contact_free_model, pinned_model, tiptoe_friction
from mjhop.messages import plain
from mjhop.params import Gains, load_model
from mjhop.sim.backends import build as _core
from mjhop.sim.backends.layout import Code, Halt, HopRigid
from mjhop.sim.backends.pyrigid import PyRigid
from mjhop.sim.backends.rigidcore import CRigid, RigidCore
from mjhop.sim.policy import CHECK_EVERY, SLIP_LOAD_FRACTION, STATE_SPEC
from mjhop.sim.records import Event, Fall, SimulationError
from mjhop.sim.simulator import Simulator, Snapshot, wheel_impulse

#: The rigid engine's time step (s): the largest of the measured ones whose nontrivial Floquet
#: multipliers at A, B and C are within 0.01 of the reference model's
#: (``docs/rigid_dt.json``, ``bench/rigid_dt.py``).
RIGID_DT = 5e-4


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
    stance_steps
        The stance's steps since the touchdown (the fall checks' grid).
    """

    twin: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    x_A: float = 0.0
    lambda_z_peak: float = 0.0
    required_friction: float = 0.0
    stance_steps: int = 0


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
        The flight core and the rigid stance (:class:`~mjhop.sim.Simulator`'s ``backend``:
        ``"c"`` steps them in ``_core.c`` and ``_rigid.c``, ``"python"`` in
        :class:`~mjhop.sim.backends.pycore.PyCore` and
        :class:`~mjhop.sim.backends.pyrigid.PyRigid`, bit for bit the same).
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
        self._start = np.zeros(mujoco.mj_stateSize(self.twin, STATE_SPEC))
        sites = [mujoco.mj_name2id(self.twin, mujoco.mjtObj.mjOBJ_SITE, name) for name in "BCD"]
        #: the rigid stance's state (``_rigid.c``'s hop_rigid); the stance's fall checks run
        #: every ``check_every`` steps: CHECK_EVERY steps of the MJCF's time step (1 ms), as in
        #: the soft engine
        self.rigid_state = HopRigid(
            m=self.twin._address,
            d=self.twin_data._address,
            start=self._start.ctypes.data,
            friction=self.friction,
            load_fraction=SLIP_LOAD_FRACTION,
            check_every=max(1, round(CHECK_EVERY * full.opt.timestep / self.dt)),
            site_B=sites[0],
            site_C=sites[1],
            site_D=sites[2],
        )
        lib = _core.load() if self.backend == "c" else None
        #: the impact, the stance and the lift-off (``_rigid.c``, or its Python twin)
        self.rigid: RigidCore = (
            CRigid(lib, self.workspace, self.rigid_state)
            if lib is not None
            else PyRigid(self.workspace, self.twin, self.twin_data, self.rigid_state, self._start)
        )

    @property
    def required_friction(self) -> float:
        """The friction coefficient the last (or current) stance needed: max |lambda_x| /
        lambda_z over its impact and its loaded steps (0 before the first touchdown)."""
        return float(self.rigid_state.required_friction)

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
        r = self.rigid_state
        return RigidSnapshot(
            **fields,
            twin=twin,
            x_A=r.x_A,
            lambda_z_peak=r.lambda_z_peak,
            required_friction=r.required_friction,
            stance_steps=r.k,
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
        r = self.rigid_state
        r.x_A, r.lambda_z_peak = snap.x_A, snap.lambda_z_peak
        r.required_friction, r.k = snap.required_friction, snap.stance_steps
        if self.phase is Phase.STANCE:
            mujoco.mj_forward(self.twin, self.twin_data)
            self.rigid.sync()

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
        self.rigid.sync()

    # ------------------------------------------------------------------ stepping
    def _advance_captured(self, t_stop: float, max_steps: int) -> Event | None:
        if self.phase is Phase.FLIGHT or self.landing.run_state.fall is not None:
            event = super()._advance_captured(t_stop, max_steps)
            if event is not Event.TOUCHDOWN:
                return event
            code = self.rigid.impact()
            return Event.TOUCHDOWN if code == Code.TOUCHDOWN else self.finish(code)
        if self.sampler is not None:
            raise SimulationError("the rigid engine samples no stance: detach the sampler")
        return self.finish(self.rigid.stance(t_stop, max_steps))

    def finish(self, code: Code) -> Event | None:
        """Land what the core or the rigid stance stopped at (:meth:`Simulator.finish`): the
        rigid stance's own stops, ``Code.STRIDE`` (the lift-off landed: the stride closed with
        x_G = x_A + the twin's CoM there), ``Code.SLIP`` (a fall of kind ``"slip"``) and
        ``Code.UNSTABLE``; the others as :meth:`Simulator.finish`.

        Parameters
        ----------
        code
            What the core or the rigid stance stopped at.

        Returns
        -------
        ~mjhop.sim.records.Event | None
            The event landed on, or None.

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            On an unstable or non-finite stance, or as :meth:`Simulator.finish`.
        """
        r = self.rigid_state
        if code == Code.STRIDE:
            self.landing.close_stride(float(r.x_G))
            self.ev.t_step = self.data.time
            return Event.LIFTOFF
        if code == Code.SLIP:
            return self._fall(self._slip_reason())
        if code == Code.UNSTABLE:
            raise SimulationError(self._unstable_reason())
        return super().finish(code)

    def _slip_reason(self) -> str:
        """The text of the slip fall just stopped at."""
        r, mu = self.rigid_state, self.friction
        if r.halt == Halt.IMPACT_SLIP:
            L_x, L_z = r.lambda_x, r.lambda_z
            need = f"{abs(L_x) / L_z:.3g}" if L_z > 0.0 else "inf (Lambda_z <= 0)"
            return f"the impact needs |Lambda_x| / Lambda_z = {need} (friction {mu:g})"
        ratio = abs(r.lambda_x) / r.lambda_z
        return (
            f"the stance needs |lambda_x| / lambda_z = {ratio:.3g} "
            f"(friction {mu:g}) at lambda_z = {r.lambda_z:.4g} N"
        )

    def _unstable_reason(self) -> str:
        """The text of the unstable stance just stopped at."""
        halt, t = self.rigid_state.halt, float(self.twin_data.time)
        if halt == Halt.NONFINITE:
            return f"non-finite stance at t={t:.6f} s"
        if halt == Halt.NONFINITE_TIME:
            return "non-finite time at the lift-off"
        return f"MuJoCo instability in the stance at t={t:.6f} s"

    def _fall(self, reason: str) -> Event:
        rs = self.landing.run_state
        rs.fall = Fall(float(self.data.time), reason, "slip")
        rs.fall_reported = True
        return Event.FALL
