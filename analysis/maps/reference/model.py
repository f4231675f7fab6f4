"""The rigid-contact reference model as a Poincaré map: :class:`ReferenceMap`.

The lift-off-to-lift-off stride of :mod:`~mjhop.analysis.maps.reference.hybrid` (eqs. 2-9,
18-25) behind the :class:`~mjhop.analysis.maps.poincare.PoincareMap` protocol, with its DP by
the variational equations and saltation matrices of
:mod:`~mjhop.analysis.maps.reference.variational` (eqs. 26-27).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import ClassVar

import numpy as np

from mjhop.analysis.maps.poincare import SECTION_COORDS, StrideInfo
from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.analysis.maps.reference.hybrid import Fields, Tolerances, stride
from mjhop.analysis.maps.reference.variational import Linearization, linearize
from mjhop.params import Gains, HopperParams, load_model


@dataclass(frozen=True)
class ReferenceMap:
    """The rigid-contact reference model as a :class:`mjhop.analysis.maps.poincare.PoincareMap`.

    Calling it on a lift-off state x_hat gives the next lift-off state and the stride's
    :class:`StrideInfo`.

    Attributes
    ----------
    params
        The mechanical parameters.
    gains
        The controller gains.
    v_d
        The target speed (m/s).
    tol
        The integrator's tolerances.
    ground_height
        The height of the ground the tiptoe lands on (m).
    fields
        Its vector fields (23)-(24), built from the above.
    """

    params: HopperParams
    gains: Gains
    v_d: float
    tol: Tolerances = Tolerances()
    ground_height: float = 0.0
    fd_coords: ClassVar[tuple[int, ...]] = SECTION_COORDS
    fields: Fields = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rc = dy.RodChain.from_params(self.params)
        fields = Fields(rc, self.gains, self.v_d, ground=self.ground_height)
        object.__setattr__(self, "fields", fields)

    @classmethod
    def load(
        cls, v_d: float, gains: Gains | None = None, xml_path: str | Path | None = None
    ) -> ReferenceMap:
        """The model with the parameters of the MJCF (default: the package's hopper.xml).

        Parameters
        ----------
        v_d
            The target speed (m/s).
        gains
            The controller gains (None: the default :class:`~mjhop.params.Gains`).
        xml_path
            The MJCF (None: the package's hopper.xml).

        Returns
        -------
        ReferenceMap
            The map with the default tolerances on the ground at height 0.

        Raises
        ------
        ModelError
            If the MJCF cannot be read or fails :func:`mjhop.params.load_model`'s checks.
        """
        return cls(HopperParams.from_model(load_model(xml_path)), gains or Gains(), v_d)

    def __call__(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
        rec = stride(self.fields, x_hat, self.tol)
        return rec.x_next, rec.info

    def with_gains(self, gains: Gains) -> ReferenceMap:
        """The same map with other gains.

        Parameters
        ----------
        gains
            The controller gains of the new map.

        Returns
        -------
        ReferenceMap
            A copy with ``gains`` replaced (its fields rebuilt).
        """
        return replace(self, gains=gains)

    @property
    def linearize(self) -> Callable[[np.ndarray], Linearization]:
        """The stride with DP by variational equations and saltation matrices (eqs. 26-27)."""
        return partial(linearize, self)
