"""The cross-check ladder from soft to rigid contact.

Rungs: MuJoCo's soft contact at increasing stiffness, each with the time step refined with it
(dt ~ 1/sqrt(k), damping ~ sqrt(k): the damping ratio and b dt stay fixed, see
:meth:`mjhop.analysis.maps.mujoco.Contact.stiffer`) and the tiptoe sphere shrunk with it; then
MuJoCo with ideal contact (:class:`mjhop.analysis.maps.ideal.IdealMap`: impact projection,
tiptoe pinned exactly, release at lambda_z = 0); then the reference model. Every rung reports
its largest matched nontrivial-multiplier difference from the reference model and the
orbit-level differences.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from mjhop.analysis.floquet.compare import ModelResult, compare, solve
from mjhop.analysis.maps.ideal import IdealMap
from mjhop.analysis.maps.mujoco import Contact, MuJoCoMap
from mjhop.analysis.maps.reference.model import ReferenceMap
from mjhop.params import Gains
from mjhop.pool import Workers

#: Stiffness factors of the soft rungs over the default contact.
FACTORS = (1.0, 4.0, 16.0)
#: Time step of the ideal-contact rung (its Euler error is ~1e-3 in the multipliers at 1e-4).
IDEAL_DT = 2.5e-5


@dataclass(frozen=True)
class Rung:
    """One rung: its name, contact setting (None for rigid), time step, sphere radius, the
    largest nontrivial multiplier difference from the reference and the orbit differences.

    Attributes
    ----------
    rung
        The rung's name (``"soft k x4"``, ``"ideal contact"``, ``"reference"``).
    stiffness, damping
        k and b of the soft contact's ``solref="-k -b"`` (None for rigid contact).
    dt
        The time step (s; None for the reference model).
    radius
        The tiptoe sphere's radius (m; None for rigid contact).
    max_nontrivial_diff
        The largest matched abs(mu - mu_reference) of the nontrivial multipliers.
    orbit_diff
        The rung's orbit quantities minus the reference's
        (:meth:`~mjhop.analysis.floquet.compare.ModelResult.orbit_quantities`).
    wall
        Wall time of the rung's solve and comparison (s).
    """

    rung: str
    stiffness: float | None
    damping: float | None
    dt: float | None
    radius: float | None
    max_nontrivial_diff: float
    orbit_diff: dict[str, float]
    wall: float

    def as_dict(self) -> dict[str, object]:
        """The rung as a plain dict.

        Returns
        -------
        dict[str, object]
            The fields by name (:func:`dataclasses.asdict`).
        """
        return asdict(self)


def ladder(
    v_d: float,
    gains: Gains | None = None,
    factors: tuple[float, ...] = FACTORS,
    workers: Workers = None,
    x0: np.ndarray | None = None,
) -> list[Rung]:
    """Solve every rung at v_d and compare it with the reference model.

    The reference orbit is found from ``x0``; each soft rung starts from the previous rung's
    orbit, the ideal-contact rung from the reference orbit.

    Parameters
    ----------
    v_d
        The target speed (m/s).
    gains
        The controller gains (None: the default :class:`~mjhop.params.Gains`).
    factors
        The stiffness factors of the soft rungs over the MJCF's contact
        (:meth:`~mjhop.analysis.maps.mujoco.Contact.stiffer`).
    workers
        Where the strides run (:func:`mjhop.pool.map_ordered`).
    x0
        The start of the reference model's orbit search, shape (13,) (None: the standing drop).

    Returns
    -------
    list[Rung]
        The soft rungs in the order of ``factors``, then the ideal-contact rung, then the
        reference model itself.

    Raises
    ------
    NoOrbitError
        If a rung has no periodic orbit.
    """
    gains = gains or Gains()
    reference = solve(ReferenceMap.load(v_d, gains), x0, workers=workers)
    rungs: list[Rung] = []
    x0 = reference.orbit.x_hat
    base = Contact.of()
    for f in factors:
        contact = base.stiffer(f)
        result = solve(MuJoCoMap(gains, v_d, contact), x0, workers=workers, method="fd")
        x0 = result.orbit.x_hat
        rungs.append(_rung(f"soft k x{f:g}", contact, result, reference))
    ideal = solve(IdealMap(gains, v_d, dt=IDEAL_DT), reference.orbit.x_hat,
                  workers=workers, method="fd")  # fmt: skip
    rungs.append(_rung("ideal contact", None, ideal, reference, dt=IDEAL_DT))
    rungs.append(_rung("reference", None, reference, reference))
    return rungs


def _rung(
    name: str,
    contact: Contact | None,
    result: ModelResult,
    reference: ModelResult,
    dt: float | None = None,
) -> Rung:
    start = time.perf_counter()
    cmp = compare(result, reference)
    return Rung(
        rung=name,
        stiffness=None if contact is None else contact.stiffness,
        damping=None if contact is None else contact.damping,
        dt=contact.dt if contact is not None else dt,
        radius=None if contact is None else contact.radius,
        max_nontrivial_diff=cmp.max_nontrivial_diff,
        orbit_diff=cmp.orbit_diff,
        wall=result.seconds + (time.perf_counter() - start),
    )
