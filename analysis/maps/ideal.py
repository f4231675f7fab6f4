"""MuJoCo with ideal contact: the middle rung between soft contact and the reference model.

The paper's hybrid model (Sec. 2.2) integrated by MuJoCo: the flight runs in the full model with
the tiptoe contact removed, in the event-located :class:`mjhop.sim.Simulator` (touchdown landed
on z_A = 0, eq. 4); at touchdown the velocities jump by the impact map (5)-(6) built from
MuJoCo's own H and tiptoe Jacobian; the stance runs in the fixed-base twin (tiptoe pinned
exactly, :func:`mjhop.ideal.pinned_model`); lift-off is where the vertical reaction of the pin,
lambda_z of eq. (7), reaches zero, located by bisecting the step length. Same controller code
(:mod:`mjhop.control`) in both phases; K_v jumps by eq. (22) at lift-off.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjhop import mjwarn
from mjhop.analysis.maps.poincare import SECTION_COORDS, StrideError, StrideInfo
from mjhop.control import K_v_update, sigma, stance_torques
from mjhop.ideal import impact_velocity, pinned_model
from mjhop.messages import plain
from mjhop.params import Gains, HopperParams, load_spec
from mjhop.sim import MAX_STRIDE_TIME, Event, Simulator

STATE = mujoco.mjtState.mjSTATE_INTEGRATION
BISECTIONS = 40


def contact_free_model(xml_path: str | Path | None = None) -> mujoco.MjModel:
    """The full hopper without its tiptoe contact: the flight vector field f_F (eq. 3).

    Parameters
    ----------
    xml_path
        The MJCF (None: the package's hopper.xml).

    Returns
    -------
    mujoco.MjModel
        The compiled model with every contact pair deleted.

    Raises
    ------
    ModelError
        If the MJCF cannot be read or fails :func:`mjhop.params.load_model`'s checks.
    """
    spec = load_spec(xml_path)
    for pair in list(spec.pairs):
        spec.delete(pair)
    return spec.compile()


def _with_dt(model: mujoco.MjModel, dt: float | None) -> mujoco.MjModel:
    if dt is not None:
        model.opt.timestep = dt
    return model


class IdealMap:
    """Lift-off-to-lift-off map of MuJoCo with rigid, inelastic, no-slip contact.

    Parameters
    ----------
    gains
        The controller gains.
    v_d
        The target speed (m/s).
    xml_path
        The MJCF (None: the package's hopper.xml).
    dt
        The time step of both phases (s; None: the MJCF's).

    Raises
    ------
    ValueError
        If ``dt`` is not a finite positive number.
    """

    fd_coords = SECTION_COORDS
    #: DP by finite differences only.
    linearize = None

    def __init__(
        self,
        gains: Gains,
        v_d: float,
        xml_path: str | Path | None = None,
        dt: float | None = None,
    ) -> None:
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={plain(dt)} must be a positive time step in s")
        self._gains = gains
        self._v_d = float(v_d)
        self.xml_path = xml_path
        self.dt = dt
        self._parts: tuple[Simulator, mujoco.MjModel, mujoco.MjData] | None = None

    def _built(self) -> tuple[Simulator, mujoco.MjModel, mujoco.MjData]:
        if self._parts is None:
            free = _with_dt(contact_free_model(self.xml_path), self.dt)
            flight = Simulator(self._gains, self._v_d, model=free)
            twin = _with_dt(pinned_model(self.xml_path), self.dt)
            self._parts = (flight, twin, mujoco.MjData(twin))
        return self._parts

    @property
    def params(self) -> HopperParams:
        """The mechanical parameters (of the flight simulator's model)."""
        return self._built()[0].params

    @property
    def gains(self) -> Gains:
        """The controller gains."""
        return self._gains

    @property
    def v_d(self) -> float:
        """The target speed (m/s)."""
        return self._v_d

    def with_gains(self, gains: Gains) -> IdealMap:
        """The same map with other gains.

        Parameters
        ----------
        gains
            The controller gains of the new map.

        Returns
        -------
        IdealMap
            A map with the same v_d, MJCF and time step.
        """
        return IdealMap(gains, self._v_d, self.xml_path, self.dt)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_parts"] = None
        return state

    def __call__(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
        flight, twin, td = self._built()
        flight.reset(x_hat)
        x_G0 = float(flight.data.subtree_com[1, 0])
        event = flight.advance(MAX_STRIDE_TIME)
        if event is not Event.TOUCHDOWN:
            raise StrideError("fell", f"no touchdown at v_d={self._v_d} ({event})")
        t_td, toe_apex = flight.time, flight.ev.toe_apex
        x_A = float(flight.data.qpos[0])
        qdot_plus = impact_velocity(flight.model, flight.data)
        mujoco.mj_resetData(twin, td)
        td.qpos[:] = flight.data.qpos[2:]
        td.qvel[:] = qdot_plus[2:]
        messages: list[str] = []
        with mjwarn.captured(messages):
            self._stance(twin, td, flight.dt, t_td)
        if messages or td.warning.number.any():
            raise StrideError("MuJoCo instability", "; ".join(messages) or "a MuJoCo warning")
        # Back to the full coordinates at lift-off: tiptoe at rest at (x_A, 0).
        q = np.concatenate([[x_A, 0.0], td.qpos])
        qdot = np.concatenate([[0.0, 0.0], td.qvel])
        mujoco.mj_kinematics(twin, td)
        mujoco.mj_comPos(twin, td)
        x_G = x_A + float(td.subtree_com[1, 0])
        T = float(td.time)
        s = sigma(x_G, x_G0, T, self._v_d)
        K_v = K_v_update(float(x_hat[-1]), s, self._gains.P_sigma)
        info = StrideInfo(T, t_td, T - t_td, toe_apex, (x_G - x_G0) / T, float(s))
        return np.concatenate([q, qdot, [K_v]]), info

    def _lambda_z(self, twin: mujoco.MjModel, td: mujoco.MjData) -> float:
        """Vertical reaction of the pin at the current state with the stance torques (eq. 9)."""
        mujoco.mj_forward(twin, td)
        td.ctrl[:] = self._torques(td)
        mujoco.mj_forward(twin, td)
        mujoco.mj_rnePostConstraint(twin, td)
        return float(td.cfrc_int[1, 5])

    def _torques(self, td: mujoco.MjData) -> tuple[float, float, float]:
        E = td.energy[0] + td.energy[1]
        return stance_torques(self._gains, td.qpos[1], td.qpos[2], td.qpos[3], td.qvel[3], E)

    def _step(self, twin: mujoco.MjModel, td: mujoco.MjData, h: float, dt: float) -> None:
        twin.opt.timestep = h
        try:
            mujoco.mj_step1(twin, td)
            td.ctrl[:] = self._torques(td)
            mujoco.mj_step2(twin, td)
        finally:
            twin.opt.timestep = dt

    def _stance(self, twin: mujoco.MjModel, td: mujoco.MjData, dt: float, t0: float) -> None:
        """Pinned stance from time t0 until lambda_z = 0, landed on by bisection."""
        td.time = t0
        start = np.empty(mujoco.mj_stateSize(twin, STATE))
        while td.time < t0 + MAX_STRIDE_TIME:
            mujoco.mj_getState(twin, td, start, STATE)
            self._step(twin, td, dt, dt)
            if not np.all(np.isfinite(td.qvel)):
                raise StrideError("MuJoCo instability", f"non-finite stance at v_d={self._v_d}")
            if self._lambda_z(twin, td) <= 0.0:
                break
        else:
            raise StrideError("fell", f"no lift-off within {MAX_STRIDE_TIME} s")
        lo, hi = 0.0, dt
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            mujoco.mj_setState(twin, td, start, STATE)
            self._step(twin, td, mid, dt)
            if self._lambda_z(twin, td) > 0.0:
                lo = mid
            else:
                hi = mid
        mujoco.mj_setState(twin, td, start, STATE)
        self._step(twin, td, hi, dt)
        if not math.isfinite(float(td.time)):
            raise StrideError("MuJoCo instability", "non-finite time")
