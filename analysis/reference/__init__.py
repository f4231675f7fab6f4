"""The paper's rigid-contact hybrid ODE model (Sec. 2) and its monodromy (Sec. 3).

* :mod:`~analysis.reference.dynamics`: H, C, Q of eq. (1) in closed form, the contact force
  (9), the impact (5)-(6);
* :mod:`~analysis.reference.hybrid`: the flight and stance fields (2)-(3), (23)-(24), event
  location, and the lift-off Poincaré map :class:`ReferenceModel`;
* :mod:`~analysis.reference.variational`: variational equations (26), saltation matrices and
  their composition (27), giving DP.

It shares only the parameters (read from the same MJCF) and the control law (:mod:`mjhop.control`)
with the MuJoCo simulator; its dynamics are derived independently.
"""

from analysis.reference.hybrid import ReferenceModel, Tolerances

__all__ = ["ReferenceModel", "Tolerances"]
