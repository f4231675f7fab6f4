"""What bounds a gait physically: the stride of an orbit on the reference model measured
against each bound that could end its branch.

* the friction cone: the friction coefficient the no-slip stance needs (max |lambda_x /
  lambda_z|, :func:`mjhop.analysis.maps.reference.hybrid.required_friction`) against the MJCF's;
* the motors: the peak |M_B|, |M_C|, |M_D| of the law (11)-(17) over flight and stance
  against the MJCF's ctrlrange (the reference model does not clamp them);
* the touchdown: lambda_z of eq. (9) right after the impact (eqs. 5-6), which must be negative
  (the ground pushes); at >= 0 the touchdown is ill-posed (the stance torques would pull the
  tiptoe off at once); and the tiptoe's placement error x_A - (x_G + x_Delta) (eqs. 13-14) at
  touchdown;
* the lift-off: the stance's duration and the flight time (a stride too short to place the
  tiptoe), and the toe apex (grazing: the apex going to 0).

The MJCF's joints have no range limits (``limited="false"``), so no joint range bounds a gait.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from mjhop.analysis.continuation.family import Setting, build_map, mjcf_friction
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.analysis.maps.reference.hybrid import Fields, PhaseSolution, impact_reset, stride
from mjhop.control import x_Delta
from mjhop.params import load_model, torque_limits

#: Samples per phase of the dense output at which the torques are evaluated.
SAMPLES = 400


@functools.cache
def mjcf_torque_limits() -> tuple[float, float, float]:
    """The MJCF's motor limits (M_B, M_C, M_D), N m.

    Returns
    -------
    tuple[float, float, float]
        The ctrlrange bound of each motor (N m).
    """
    return torque_limits(load_model())


def _sampled(phase: PhaseSolution) -> np.ndarray:
    assert phase.dense is not None
    return np.asarray(phase.dense(np.linspace(0.0, phase.duration, SAMPLES))).T


def _peaks(fields: Fields, X: np.ndarray, stance: bool) -> np.ndarray:
    x = list(np.ascontiguousarray(X.T))
    P = dy.pose(fields.rc, x)
    tau = fields.stance_torques(P, x) if stance else fields.flight_torques(P, x)
    return np.max(np.abs(np.array(tau, dtype=float)), axis=1)


def stride_limits(setting: Setting, x_hat: np.ndarray) -> dict[str, Any]:
    """The stride from a lift-off state on the reference model, measured against each bound of
    the module docstring.

    Parameters
    ----------
    setting
        The setting (v_d and overrides) of the reference map.
    x_hat
        The lift-off state, shape (13,): [q, qdot, K_v].

    Returns
    -------
    dict[str, Any]
        ``v_d``; ``required_friction`` and ``mjcf_friction``; ``peak_torques`` (N m, of M_B,
        M_C, M_D), ``torque_limits`` (N m) and ``torque_use`` (their ratios);
        ``lambda_z_after_impact`` (N); ``touchdown_placement_error`` (m); ``flight_time`` and
        ``stance_time`` (s); ``toe_apex`` (m); ``speed`` (m/s).
    """
    pmap = build_map("reference", setting)
    assert isinstance(pmap, ReferenceMap)
    fields = pmap.fields
    rec = stride(fields, x_hat, pmap.tol, dense=True)
    peaks = np.maximum(
        _peaks(fields, _sampled(rec.flight), stance=False),
        _peaks(fields, _sampled(rec.stance), stance=True),
    )
    X_td = rec.flight.X_end
    lam_z0 = float(fields.contact_force(impact_reset(fields, X_td))[1])
    x = X_td.tolist()
    P = dy.pose(fields.rc, x)
    x_G = float(dy.com(fields.rc, P, x[:6], x[6:12])[0])
    placement = x[0] - (x_G + x_Delta(fields.gains, float(dy.Pi_A(fields.rc, P, x[6:12])), x[12]))
    limits = mjcf_torque_limits()
    return {
        "v_d": setting.v_d,
        "required_friction": rec.info.required_friction,
        "mjcf_friction": mjcf_friction(),
        "peak_torques": [float(t) for t in peaks],
        "torque_limits": list(limits),
        "torque_use": [float(t / lim) for t, lim in zip(peaks, limits, strict=True)],
        "lambda_z_after_impact": lam_z0,
        "touchdown_placement_error": float(placement),
        "flight_time": rec.info.flight_time,
        "stance_time": rec.info.stance_time,
        "toe_apex": rec.info.toe_apex,
        "speed": rec.info.speed,
    }
