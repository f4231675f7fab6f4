"""The paper's rigid-contact hybrid ODE model (Sec. 2) and its monodromy (Sec. 3).

* :mod:`~mjhop.analysis.maps.reference.dynamics`: H, C, Q of eq. (1) in closed form, the
  contact force (9), the impact (5)-(6);
* :mod:`~mjhop.analysis.maps.reference.hybrid`: the flight and stance fields (2)-(3),
  (23)-(24), event location, and the lift-off Poincaré map :class:`ReferenceMap`;
* :mod:`~mjhop.analysis.maps.reference.variational`: variational equations (26), saltation
  matrices and their composition (27), giving DP.

It shares only the parameters (read from the same MJCF) and the control law
(:mod:`mjhop.control`) with the MuJoCo simulator; its dynamics are derived independently.
"""

from mjhop.analysis.maps.reference.model import ReferenceMap, Tolerances

__all__ = ["ReferenceMap", "Tolerances"]
