"""MuJoCo with ideal contact: the middle rung between soft contact and the reference model.

The paper's hybrid model (Sec. 2.2) integrated by MuJoCo: one stride of the rigid-contact engine
:class:`mjhop.sim.rigid.RigidSimulator` (flight in the full model with the tiptoe contact
removed, touchdown landed on z_A = 0, eq. 4; the impact map (5)-(6) from MuJoCo's own H and
tiptoe Jacobian; the stance in the fixed-base twin; lift-off where lambda_z of eq. (7) reaches
zero, by bisection; K_v by eq. (22)). Same controller code (:mod:`mjhop.control`) in both
phases.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.analysis.maps.poincare import SECTION_COORDS, StrideError, StrideInfo
from mjhop.ideal import contact_free_model
from mjhop.messages import plain
from mjhop.params import Gains, HopperParams
from mjhop.sim import MAX_STRIDE_TIME, Event, SimulationError
from mjhop.sim.rigid import RigidSimulator

__all__ = ["IdealMap", "contact_free_model"]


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

    The stride is the engine's, with its falls: a slip (a stance outside the friction cone of
    the MJCF's tiptoe pair) and the simulator's fall checks end it as "fell".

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
        self._sim: RigidSimulator | None = None

    def _built(self) -> RigidSimulator:
        if self._sim is None:
            dt = self.dt
            if dt is None:  # the MJCF's
                dt = float(contact_free_model(self.xml_path).opt.timestep)
            self._sim = RigidSimulator(self._gains, self._v_d, xml_path=self.xml_path, dt=dt)
        return self._sim

    @property
    def params(self) -> HopperParams:
        """The mechanical parameters (of the flight simulator's model)."""
        return self._built().params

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
        state["_sim"] = None
        return state

    def __call__(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
        sim = self._built()
        sim.reset(x_hat)
        try:
            event = sim.advance(MAX_STRIDE_TIME)
            if event is Event.TOUCHDOWN:
                event = sim.advance(sim.time + MAX_STRIDE_TIME)
            elif event is None:
                raise StrideError("fell", f"no touchdown within {MAX_STRIDE_TIME} s")
        except SimulationError as exc:
            raise StrideError("MuJoCo instability", str(exc)) from None
        if event is Event.FALL:
            assert sim.fall is not None
            raise StrideError("fell", f"{sim.fall.kind} at v_d={self._v_d}: {sim.fall.reason}")
        if event is not Event.LIFTOFF:
            raise StrideError("fell", f"no lift-off within {MAX_STRIDE_TIME} s")
        rec = sim.last_stride
        assert rec is not None
        info = StrideInfo(
            rec.period,
            rec.flight_time,
            rec.stance_time,
            rec.toe_apex,
            rec.speed,
            rec.sigma,
            sim.required_friction,
        )
        return sim.x_hat(), info
