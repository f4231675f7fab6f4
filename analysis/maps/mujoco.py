"""The MuJoCo simulator as a :class:`~mjhop.analysis.maps.poincare.PoincareMap`, and its contact
settings.

:class:`MuJoCoMap` runs one stride of the event-located :class:`mjhop.sim.Simulator` from a
lift-off state x_hat = [q, qdot, K_v] to the next lift-off. The simulator treats the start as a
lift-off, so a perturbed start perturbs the "previous lift-off" x_G and time with it and sigma
(eq. 18) and the K_v row stay consistent. The map pickles without its simulator (each worker
process builds its own), so the finite-difference monodromy can farm strides out to a pool.

:class:`Contact` is one rung of the soft-contact ladder: direct stiffness k and damping b of
the tiptoe contact (MuJoCo ``solref="-k -b"``), the time step and the tiptoe sphere radius.
:meth:`Contact.stiffer` refines it the way the convergence study needs: dt ~ 1/sqrt(k) and
b ~ sqrt(k), so that the damping ratio and b dt stay fixed, and the sphere shrinks with dt (its
rolling moves x_A by r times the change of th1, which no stiffness removes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjhop.analysis.maps.poincare import ALL_COORDS, StrideError, StrideInfo
from mjhop.feedback import StrideFeedback
from mjhop.messages import plain
from mjhop.params import Gains, HopperParams, check_structure, load_model, load_spec, patch_model
from mjhop.sim import FallError, SimulationError, Simulator


@dataclass(frozen=True)
class Contact:
    """Tiptoe contact setting: stiffness k and damping b of the direct ``solref="-k -b"``
    (the contact's reference acceleration is -b v - k r), time step dt (s), sphere radius (m).

    Attributes
    ----------
    stiffness
        k of ``solref="-k -b"``.
    damping
        b of ``solref="-k -b"``.
    dt
        The time step (s).
    radius
        The tiptoe sphere's radius (m).

    Raises
    ------
    ValueError
        If a field is not finite and positive.
    """

    stiffness: float
    damping: float
    dt: float
    radius: float

    @classmethod
    def of(cls, xml_path: str | Path | None = None) -> Contact:
        """The setting of the MJCF (default: assets/hopper.xml).

        Parameters
        ----------
        xml_path
            The MJCF (None: the package's hopper.xml).

        Returns
        -------
        Contact
            The MJCF's contact solref, time step and tiptoe radius.

        Raises
        ------
        ModelError
            If the MJCF cannot be read or fails :func:`mjhop.params.load_model`'s checks.
        """
        model = load_model(xml_path)
        k, b = -model.pair_solref[0]
        radius = model.geom_size[model.geom("tiptoe").id, 0]
        return cls(float(k), float(b), float(model.opt.timestep), float(radius))

    def __post_init__(self) -> None:
        for name in ("stiffness", "damping", "dt", "radius"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"contact {name}={plain(value)} must be finite and positive")

    def stiffer(self, factor: float) -> Contact:
        """k * factor, b * sqrt(factor), dt / sqrt(factor), radius / sqrt(factor).

        Parameters
        ----------
        factor
            The stiffness factor.

        Returns
        -------
        Contact
            The refined setting (same damping ratio and b dt).
        """
        s = math.sqrt(factor)
        return Contact(self.stiffness * factor, self.damping * s, self.dt / s, self.radius / s)

    @property
    def damping_dt(self) -> float:
        """b dt: the implicitness of the contact damping per step (kept well below 2)."""
        return self.damping * self.dt

    def model(self, xml_path: str | Path | None = None) -> mujoco.MjModel:
        """The hopper MJCF with this contact setting (floor lowered by the radius).

        Parameters
        ----------
        xml_path
            The MJCF (None: the package's hopper.xml).

        Returns
        -------
        mujoco.MjModel
            The compiled model.

        Raises
        ------
        ModelError
            If the MJCF cannot be read, or the patched model fails
            :func:`mjhop.params.check_structure`.
        """
        spec = load_spec(xml_path)
        spec.option.timestep = self.dt
        spec.pairs[0].solref = [-self.stiffness, -self.damping]
        spec.geom("tiptoe").size[0] = self.radius
        spec.geom("floor").pos[2] = -self.radius
        model = spec.compile()
        check_structure(model)
        return model


class MuJoCoMap:
    """Lift-off-to-lift-off map of the MuJoCo simulation (implements ``PoincareMap``).

    Finite differences perturb all 13 coordinates (see :mod:`mjhop.analysis.maps.poincare`).

    Parameters
    ----------
    gains
        The controller gains.
    v_d
        The target speed (m/s).
    contact
        Another :class:`Contact` setting (None: the MJCF's as it is).
    xml_path
        The MJCF (None: the package's hopper.xml).
    torque_limits
        False lifts the motors' limits (they never bind on the gait or its perturbations: the
        maps are the same, bit for bit).
    springs
        Spring settings (k_B, k_C, alpha12, alpha23; :func:`mjhop.params.patch_model`)
        patched into the compiled model.
    feedback
        The stride feedback (:mod:`mjhop.feedback`) run by the simulator, which makes this the
        closed loop's map (:mod:`mjhop.analysis.maps.feedback`); None (default) is the paper's
        controller.
    """

    fd_coords = ALL_COORDS
    #: DP by finite differences only.
    linearize = None

    def __init__(
        self,
        gains: Gains,
        v_d: float,
        contact: Contact | None = None,
        xml_path: str | Path | None = None,
        torque_limits: bool = True,
        springs: dict[str, float] | None = None,
        feedback: StrideFeedback | None = None,
    ) -> None:
        if feedback is not None:
            feedback.check(float(v_d))
        self.feedback = feedback
        self._gains = gains
        self._v_d = float(v_d)
        self.contact = contact
        self.xml_path = xml_path
        self.torque_limits = torque_limits
        self.springs = dict(springs or {})
        self._sim: Simulator | None = None

    @property
    def sim(self) -> Simulator:
        """The simulator, built on first use (not pickled)."""
        if self._sim is None:
            model = None if self.contact is None else self.contact.model(self.xml_path)
            if self.springs:
                model = patch_model(model or load_model(self.xml_path), self.springs)
            self._sim = Simulator(
                self._gains,
                self._v_d,
                model=model,
                xml_path=self.xml_path,
                torque_limits=self.torque_limits,
            )
            self._sim.feedback = self.feedback
        return self._sim

    @property
    def params(self) -> HopperParams:
        """The mechanical parameters (of the simulator's model)."""
        return self.sim.params

    @property
    def gains(self) -> Gains:
        """The controller gains."""
        return self._gains

    @property
    def v_d(self) -> float:
        """The target speed (m/s)."""
        return self._v_d

    def __call__(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
        try:
            x_next, rec = self.sim.stride_map(x_hat)
        except FallError as exc:
            raise StrideError("fell", str(exc)) from None
        except SimulationError as exc:
            raise StrideError("MuJoCo instability", str(exc)) from None
        info = StrideInfo(
            period=rec.period,
            flight_time=rec.flight_time,
            stance_time=rec.stance_time,
            toe_apex=rec.toe_apex,
            speed=rec.speed,
            sigma=rec.sigma,
        )
        return x_next, info

    def with_gains(self, gains: Gains) -> MuJoCoMap:
        """The same map with other gains.

        Parameters
        ----------
        gains
            The controller gains of the new map.

        Returns
        -------
        MuJoCoMap
            A map with the same v_d, contact, MJCF, torque limits and springs.
        """
        return MuJoCoMap(
            gains,
            self._v_d,
            self.contact,
            self.xml_path,
            self.torque_limits,
            self.springs,
            self.feedback,
        )

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_sim"] = None
        return state

    def __repr__(self) -> str:
        fb = "" if self.feedback is None else ", feedback=on"
        return f"MuJoCoMap(v_d={self._v_d}, contact={self.contact}, springs={self.springs}{fb})"
