"""The lift-off Poincaré map (Sec. 3.1) and its three implementations.

* :mod:`~mjhop.analysis.maps.poincare`: the protocol :class:`PoincareMap`, the coordinates of
  x_hat = [q, qdot, K_v], :class:`StrideInfo` and :class:`StrideError`;
* :mod:`~mjhop.analysis.maps.mujoco`: :class:`MuJoCoMap`, the event-located MuJoCo simulator
  with soft contact (:class:`Contact`);
* :mod:`~mjhop.analysis.maps.ideal`: :class:`IdealMap`, MuJoCo's integrator with the paper's
  ideal contact (impact projection (5)-(6), the tiptoe pinned in stance);
* :mod:`~mjhop.analysis.maps.reference`: :class:`ReferenceMap`, the rigid-contact hybrid ODE
  model derived independently, with its saltation monodromy (eqs. 26-27).
"""

from mjhop.analysis.maps.ideal import IdealMap
from mjhop.analysis.maps.mujoco import Contact, MuJoCoMap
from mjhop.analysis.maps.poincare import PoincareMap, StrideError, StrideInfo
from mjhop.analysis.maps.reference import ReferenceMap

__all__ = [
    "Contact",
    "IdealMap",
    "MuJoCoMap",
    "PoincareMap",
    "ReferenceMap",
    "StrideError",
    "StrideInfo",
]
