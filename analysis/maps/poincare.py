"""The lift-off Poincaré map, as every analyser in this package sees it.

A :class:`PoincareMap` maps a lift-off state x_hat = [q, qdot, K_v] (13 numbers, eq. 23) to
the state at the next lift-off (G2F, eq. 7), with K_v already jumped by eq. (22). The start
is treated as a lift-off: its own x_G and time are the "previous lift-off" of sigma (eq. 18),
so a perturbed start perturbs sigma consistently. Both the reference ODE model
(:class:`mjhop.analysis.maps.reference.ReferenceMap`) and the MuJoCo simulator implement it;
the orbit finder, the finite-difference monodromy and the Floquet analysis use nothing else.

Members of the protocol:

* ``params``, ``gains``, ``v_d``: the mechanical parameters, the controller gains and the
  target speed the map was built with;
* ``map(x_hat) -> (x_next, info)``: one stride; :class:`StrideInfo` describes it. A stride
  that cannot be completed raises :class:`StrideError` with a short ``reason``;
* ``map.with_gains(gains)``: the same map with other gains (e.g. P_sigma = 0 for eq. 28);
* ``fd_coords``: the coordinates a finite-difference DP perturbs. :data:`SECTION_COORDS` for a
  rigid-contact map, whose lift-off states have z_A = xdot_A = zdot_A = 0 exactly (their
  columns carry no multiplier); :data:`ALL_COORDS` for soft contact, which lifts off with the
  tiptoe slightly pressed in and moving, so that those three coordinates are small but
  sensitive functions of the state and feed back into the next stride (leaving their columns
  out moved a multiplier of case B by 0.02-0.03 at stiff contact and made the soft-to-rigid
  ladder diverge; with them it converges, see the README);
* ``linearize``: ``None`` for a map whose DP is found by finite differences only; for a map
  that can linearise itself (the reference model: variational equations (26) and saltation
  matrices, eq. 27), a function x_hat -> :class:`Linearized`, the stride with its DP. The
  monodromy's ``"saltation"`` method uses it, and is the default where it exists.

Coordinates: :data:`SECTION_COORDS` are the ten coordinates that lie along the lift-off
section (x_A, the four angles, their four rates, K_v); :data:`CONTACT_COORDS` are z_A,
xdot_A and zdot_A, which the impact fixes to zero at every touchdown.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mjhop.params import Gains, HopperParams

#: Index of x_A and of K_v in x_hat = [q, qdot, K_v].
X_A, K_V = 0, 12
#: The coordinates along the lift-off section: x_A, th1, th12, th23, th_r, their rates, K_v.
SECTION_COORDS = (0, 2, 3, 4, 5, 8, 9, 10, 11, 12)
#: z_A, xdot_A, zdot_A: zero after every touchdown (eqs. 5-6), so zero at every lift-off.
CONTACT_COORDS = (1, 6, 7)
#: Every coordinate of x_hat.
ALL_COORDS = tuple(range(13))


@dataclass(frozen=True)
class StrideInfo:
    """One stride, lift-off to lift-off (SI units).

    Attributes
    ----------
    period
        T between the lift-offs (s).
    flight_time, stance_time
        Its two phases (s).
    toe_apex
        The largest tiptoe height z_A in flight (m).
    speed
        (x_G(T) - x_G(0)) / T (m/s).
    sigma
        Eq. (18) (m).
    required_friction
        The friction coefficient the no-slip assumption needs, max abs(lambda_x / lambda_z)
        over the impact and the loaded stance (None where the model does not compute it; see
        :func:`mjhop.analysis.maps.reference.hybrid.required_friction`).
    """

    period: float
    flight_time: float
    stance_time: float
    toe_apex: float
    speed: float
    sigma: float
    required_friction: float | None = None


class StrideError(RuntimeError):
    """A stride could not be completed; ``reason`` is short ("fell", "ill-posed lift-off").

    Parameters
    ----------
    reason
        What went wrong, in short.
    detail
        Where and how; the message is ``"reason: detail"``.
    """

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class Linearized(Protocol):
    """One stride and its Jacobians: x_next, info, DP (13 x 13) and grad_sigma = d sigma /
    d x_hat (13), so that dDP/dP_sigma = -e_Kv grad_sigma^T (eq. 22)."""

    @property
    def x_next(self) -> np.ndarray:
        """The state at the next lift-off, shape (13,)."""
        ...

    @property
    def info(self) -> StrideInfo:
        """The stride."""
        ...

    @property
    def DP(self) -> np.ndarray:
        """The Jacobian of the map at x_hat, 13 x 13."""
        ...

    @property
    def grad_sigma(self) -> np.ndarray:
        """d sigma / d x_hat, shape (13,)."""
        ...


class PoincareMap(Protocol):
    """Lift-off to lift-off map on x_hat = [q, qdot, K_v] (see the module docstring)."""

    @property
    def params(self) -> HopperParams:
        """The mechanical parameters."""
        ...

    @property
    def gains(self) -> Gains:
        """The controller gains."""
        ...

    @property
    def v_d(self) -> float:
        """The target speed (m/s)."""
        ...

    def __call__(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]: ...

    @property
    def fd_coords(self) -> tuple[int, ...]:
        """The coordinates a finite-difference DP perturbs."""
        ...

    def with_gains(self, gains: Gains) -> PoincareMap:
        """The same map with other gains.

        Parameters
        ----------
        gains
            The controller gains of the new map.

        Returns
        -------
        PoincareMap
            A map of the same kind, parameters and v_d.
        """
        ...

    @property
    def linearize(self) -> Callable[[np.ndarray], Linearized] | None:
        """x_hat -> :class:`Linearized` for a map that linearises itself, else None."""
        ...
