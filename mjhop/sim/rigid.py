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

The rigid contact is a part of the simulator, :class:`RigidStance` (its
:attr:`~mjhop.sim.Simulator.stance_part`, beside the core, the settings and the landing):
:class:`RigidSimulator` is a :class:`~mjhop.sim.Simulator` on the contact-free model made with
it, and overrides nothing. The part's impact, stance and lift-off are its core
(:mod:`mjhop.sim.backends.rigidcore`): the compiled ``_rigid.c``, which the fleet's kernel
(:mod:`mjhop.sim.fleet`) steps too, on its threads, or its Python twin
(:class:`~mjhop.sim.backends.pyrigid.PyRigid`), bit for bit the same.
"""

from __future__ import annotations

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
from mjhop.sim.backends.core import Workspace
from mjhop.sim.backends.layout import Code, Halt, HopRigid
from mjhop.sim.backends.pyrigid import PyRigid
from mjhop.sim.backends.rigidcore import CRigid, RigidCore
from mjhop.sim.landing import Landing
from mjhop.sim.policy import CHECK_EVERY, SLIP_LOAD_FRACTION, STATE_SPEC
from mjhop.sim.records import Event, Fall, SimulationError
from mjhop.sim.simulator import Simulator, wheel_impulse

#: The rigid engine's time step (s): the largest of the measured ones whose nontrivial Floquet
#: multipliers at A, B and C are within 0.01 of the reference model's
#: (``docs/rigid_dt.json``, ``bench/rigid_dt.py``).
RIGID_DT = 5e-4


@dataclass(frozen=True)
class RigidState:
    """The rigid stance's part of a :class:`~mjhop.sim.Snapshot` (its ``stance``).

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

    twin: np.ndarray
    x_A: float
    lambda_z_peak: float
    required_friction: float
    stance_steps: int


class RigidStance:
    """The rigid contact's stance, a part of a simulator on the contact-free model (see the
    module docstring): the impact at the touchdown the simulator's core landed, the pinned
    stance, the lift-off, the slip and the other falls, the stance's state and impulses.

    Parameters
    ----------
    ws
        The simulator's workspace (the contact-free model).
    landing
        The simulator's event landing (the stride's close, the falls).
    warnings
        The simulator's MuJoCo warnings.
    xml_path
        The MJCF the twin is made from (``None``: ``assets/hopper.xml``).
    backend
        ``"c"`` (``_rigid.c``) or ``"python"`` (:class:`~mjhop.sim.backends.pyrigid.PyRigid`).
    torque_limits
        Whether the twin's motors apply at most the MJCF's ``ctrlrange``.

    Raises
    ------
    mjhop.params.ModelError
        If the MJCF cannot be read or has no tiptoe contact pair.
    """

    #: the stops of the rigid stance the simulator's ``finish`` hands here
    codes = frozenset({Code.STRIDE, Code.SLIP, Code.UNSTABLE})

    def __init__(
        self,
        ws: Workspace,
        landing: Landing,
        warnings: list[str],
        xml_path: str | Path | None,
        backend: str,
        torque_limits: bool,
    ) -> None:
        self._ws, self._landing, self._warnings = ws, landing, warnings
        dt = float(ws.model.opt.timestep)
        #: the fixed-base twin of the stance, and its data
        self.twin = pinned_model(xml_path)
        self.twin.opt.timestep = dt
        if not torque_limits:
            self.twin.actuator_ctrllimited[:] = 0
        self.twin_data = mujoco.MjData(self.twin)
        self._wheel = mujoco.mj_name2id(self.twin, mujoco.mjtObj.mjOBJ_BODY, "wheel")
        full = load_model(xml_path)
        #: the friction coefficient of the MJCF's tiptoe pair
        self.friction = tiptoe_friction(full)
        self._start = np.zeros(mujoco.mj_stateSize(self.twin, STATE_SPEC))
        sites = [mujoco.mj_name2id(self.twin, mujoco.mjtObj.mjOBJ_SITE, name) for name in "BCD"]
        #: the stance's state (``_rigid.c``'s hop_rigid); the fall checks run every
        #: ``check_every`` steps: CHECK_EVERY steps of the MJCF's time step (1 ms), as in the
        #: soft engine
        self.state = HopRigid(
            m=self.twin._address,
            d=self.twin_data._address,
            start=self._start.ctypes.data,
            friction=self.friction,
            load_fraction=SLIP_LOAD_FRACTION,
            check_every=max(1, round(CHECK_EVERY * full.opt.timestep / dt)),
            site_B=sites[0],
            site_C=sites[1],
            site_D=sites[2],
        )
        lib = _core.load() if backend == "c" else None
        #: the impact, the stance and the lift-off (``_rigid.c``, or its Python twin)
        self.core: RigidCore = (
            CRigid(lib, ws, self.state)
            if lib is not None
            else PyRigid(ws, self.twin, self.twin_data, self.state, self._start)
        )

    def impact(self) -> Event:
        """F2G: the impact map (5)-(6) at the landed touchdown, into the twin.

        Returns
        -------
        ~mjhop.sim.records.Event
            ``Event.TOUCHDOWN``, or ``Event.FALL`` if the impulse leaves the friction cone.
        """
        code = self.core.impact()
        return Event.TOUCHDOWN if code == Code.TOUCHDOWN else self._fall(self._slip_reason())

    def stance(self, t_stop: float, max_steps: int) -> Code:
        """Pinned stance steps (:meth:`RigidCore.stance
        <mjhop.sim.backends.rigidcore.RigidCore.stance>`).

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most steps to take.

        Returns
        -------
        Code
            What the stance stopped at.
        """
        return self.core.stance(t_stop, max_steps)

    def finish(self, code: Code) -> Event | None:
        """Land a stop of the rigid stance: ``Code.STRIDE`` (the lift-off landed: the stride
        closed with x_G = x_A + the twin's CoM there), ``Code.SLIP`` (a fall of kind
        ``"slip"``), ``Code.UNSTABLE`` (raises).

        Parameters
        ----------
        code
            One of :attr:`codes`.

        Returns
        -------
        ~mjhop.sim.records.Event | None
            ``Event.LIFTOFF`` or ``Event.FALL``.

        Raises
        ------
        ~mjhop.sim.records.SimulationError
            On an unstable or non-finite stance.
        """
        if code == Code.STRIDE:
            self._landing.close_stride(float(self.state.x_G))
            self._ws.ev.t_step = self._ws.data.time
            return Event.LIFTOFF
        if code == Code.SLIP:
            return self._fall(self._slip_reason())
        raise SimulationError(self._unstable_reason())

    def save(self) -> RigidState:
        """The stance's state, the twin's included.

        Returns
        -------
        RigidState
            A copy of it.
        """
        twin = np.empty_like(self._start)
        mujoco.mj_getState(self.twin, self.twin_data, twin, STATE_SPEC)
        r = self.state
        return RigidState(twin, r.x_A, r.lambda_z_peak, r.required_friction, r.k)

    def restore(self, state: RigidState, phase: Phase) -> None:
        """Go back to a saved state (after the simulator's own).

        Parameters
        ----------
        state
            From :meth:`save`.
        phase
            The phase restored: in stance the full model's data is put at the pinned state.

        Raises
        ------
        TypeError
            If ``state`` is not a :class:`RigidState` (a snapshot of another simulator).
        """
        if not isinstance(state, RigidState):
            raise TypeError(f"a rigid stance restores a RigidState, not {type(state).__name__}")
        mujoco.mj_setState(self.twin, self.twin_data, state.twin, STATE_SPEC)
        r = self.state
        r.x_A, r.lambda_z_peak = state.x_A, state.lambda_z_peak
        r.required_friction, r.k = state.required_friction, state.stance_steps
        if phase is Phase.STANCE:
            mujoco.mj_forward(self.twin, self.twin_data)
            self.core.sync()

    def impulse(self, p_x: float) -> None:
        """A horizontal impulse p_x (N s) on the wheel's centre D in stance: the pin takes the
        impulsive reaction, qdot += H_pin^-1 J_D^T (p_x, 0, 0) in the twin.

        Parameters
        ----------
        p_x
            The impulse (N s), finite.
        """
        wheel_impulse(self.twin, self.twin_data, self._wheel, p_x, self._warnings)
        self.core.sync()

    def _slip_reason(self) -> str:
        """The text of the slip fall just stopped at."""
        r, mu = self.state, self.friction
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
        halt, t = self.state.halt, float(self.twin_data.time)
        if halt == Halt.NONFINITE:
            return f"non-finite stance at t={t:.6f} s"
        if halt == Halt.NONFINITE_TIME:
            return "non-finite time at the lift-off"
        return f"MuJoCo instability in the stance at t={t:.6f} s"

    def _fall(self, reason: str) -> Event:
        rs = self._landing.run_state
        rs.fall = Fall(float(self._ws.data.time), reason, "slip")
        rs.fall_reported = True
        return Event.FALL


class RigidSimulator(Simulator):
    """The hopper with rigid, inelastic, no-slip contact (see the module docstring): a
    :class:`~mjhop.sim.Simulator` on the contact-free model with a :class:`RigidStance` as its
    stance part (its interface: reset, advance, the settings, the records, save/restore,
    impulses), without a :class:`~mjhop.sim.Sampler` in stance.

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
        #: the stance part (also :attr:`~mjhop.sim.Simulator.stance_part`)
        self.rigid_stance = RigidStance(
            self.workspace, self.landing, self.mujoco_warnings, xml_path, self.backend,
            torque_limits,
        )  # fmt: skip
        self.stance_part = self.rigid_stance

    @property
    def twin(self) -> mujoco.MjModel:
        """The pinned twin of the stance (:attr:`RigidStance.twin`)."""
        return self.rigid_stance.twin

    @property
    def twin_data(self) -> mujoco.MjData:
        """The twin's data (:attr:`RigidStance.twin_data`)."""
        return self.rigid_stance.twin_data

    @property
    def friction(self) -> float:
        """The friction coefficient of the MJCF's tiptoe pair."""
        return self.rigid_stance.friction

    @property
    def rigid(self) -> RigidCore:
        """The rigid stance's core (:attr:`RigidStance.core`)."""
        return self.rigid_stance.core

    @property
    def rigid_state(self) -> HopRigid:
        """The rigid stance's state (:attr:`RigidStance.state`)."""
        return self.rigid_stance.state

    @property
    def required_friction(self) -> float:
        """The friction coefficient the last (or current) stance needed: max |lambda_x| /
        lambda_z over its impact and its loaded steps (0 before the first touchdown)."""
        return float(self.rigid_stance.state.required_friction)
