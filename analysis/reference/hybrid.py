"""The reference hybrid flow: eqs. (2)-(9) and (18)-(25) with event location, and its map.

The flow state is X = [q, qdot, K_v, xi] (14 numbers): the paper's x_hat (eq. 23) plus the
speed loop's memory xi, with xidot = xdot_G - v_d in both phases and xi reset to 0 at every
lift-off. Just before the reset xi = x_G(t + T) - x_G(t) - T v_d = sigma (eq. 18), so the jump
(22) reads K_v+ = K_v - P_sigma xi, and on the lift-off section xi = 0: the Poincaré map on
the 13 numbers [q, qdot, K_v] is exact.

One stride, started as a lift-off:

* flight with f_F (eq. 3) and the flight torques (11)-(13) until z_A = 0 downwards (eq. 4).
  Touchdown is armed only after the tiptoe's first apex (zdot_A = 0 downwards): a tiptoe that
  goes below z = 0 before that means the previous lift-off was ill-posed, and raises;
* the impact (5)-(6) and K_v unchanged (21);
* stance with f_G (eq. 3), the stance torques (15)-(17), until the vertical contact force
  lambda_z of eq. (9) crosses zero upwards (eq. 7: the ground would have to pull);
* the jump (8), (22). The lift-off is accepted only if the tiptoe then accelerates upwards
  under the flight law; otherwise the hybrid model is ill-posed there (the foot would
  re-enter the ground at once) and the stride raises.

A point of the leg other than the tiptoe below the ground, or the hip below
:data:`FALL_HIP_HEIGHT`, is a fall. Integration: ``scipy.integrate.solve_ivp`` (DOP853) with
its event location on the dense output.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any, Protocol

import numpy as np
from scipy.integrate import solve_ivp

from analysis.poincare import StrideError, StrideInfo
from analysis.reference import dynamics as dy
from mjhop import control
from mjhop.params import N_HAT, Gains, HopperParams

#: Size of the flow state X = [q, qdot, K_v, xi] and the index of xi.
N_X = N_HAT + 1
XI = N_HAT
#: Hip height (m) below which the hopper has fallen.
FALL_HIP_HEIGHT = 0.3
#: Longest flight or stance (s) before the stride is given up.
MAX_PHASE_TIME = 5.0

#: A batched vector field X[..., 14] -> Xdot[..., 14].
Field = Callable[[np.ndarray], np.ndarray]


def _apply_law(law: Callable[..., tuple[Any, Any, Any]], *args: np.ndarray) -> np.ndarray:
    """Evaluate a scalar control law of :mod:`mjhop.control` elementwise over a batch."""
    rows = zip(*(np.ravel(a).tolist() for a in args), strict=True)
    return np.array([law(*row) for row in rows]).reshape(np.shape(args[0]) + (3,))


@dataclass(frozen=True)
class Fields:
    """The augmented vector fields f_F, f_G of eqs. (23)-(24), extended by xidot.

    ``torques_on=False`` switches the controller off (M_B = M_C = M_D = 0), for energy checks.
    """

    rc: dy.RodChain
    gains: Gains
    v_d: float
    torques_on: bool = True

    def flight_torques(self, X: np.ndarray) -> np.ndarray:
        """(M_B, M_C, M_D) of eqs. (11)-(13), shape (..., 3)."""
        q, qdot = X[..., :6], X[..., 6:12]
        if not self.torques_on:
            return np.zeros(q.shape[:-1] + (3,), dtype=X.dtype)
        x_G, _, xdot_G, _ = dy.com(self.rc, q, qdot)
        args = (qdot[..., 3], qdot[..., 4], q[..., 0], qdot[..., 0], x_G, xdot_G)
        law = partial(control.flight_torques, self.gains)
        return _apply_law(law, *args, dy.Pi_A(self.rc, q, qdot), X[..., 12])

    def stance_torques(self, X: np.ndarray) -> np.ndarray:
        """(M_B, M_C, M_D) of eqs. (15)-(17), shape (..., 3)."""
        q, qdot = X[..., :6], X[..., 6:12]
        if not self.torques_on:
            return np.zeros(q.shape[:-1] + (3,), dtype=X.dtype)
        E = dy.energy(self.rc, q, qdot)
        law = partial(control.stance_torques, self.gains)
        return _apply_law(law, q[..., 3], q[..., 4], q[..., 5], qdot[..., 5], E)

    def _xidot(self, X: np.ndarray) -> np.ndarray:
        return dy.com(self.rc, X[..., :6], X[..., 6:12])[2] - self.v_d

    def flight(self, X: np.ndarray) -> np.ndarray:
        """f_F with K_v constant (eqs. 3, 20) and xidot = xdot_G - v_d."""
        q, qdot = X[..., :6], X[..., 6:12]
        qddot = dy.flight_acceleration(self.rc, q, qdot, self.flight_torques(X))
        return self._assemble(qdot, qddot, X)

    def stance(self, X: np.ndarray) -> np.ndarray:
        """f_G with K_v constant (eqs. 3, 20) and xidot = xdot_G - v_d."""
        q, qdot = X[..., :6], X[..., 6:12]
        qddot, _ = dy.stance_solution(self.rc, q, qdot, self.stance_torques(X))
        qdot_red = np.concatenate([np.zeros_like(qdot[..., :2]), qdot[..., 2:]], axis=-1)
        return self._assemble(qdot_red, qddot, X)

    def _assemble(self, qdot: np.ndarray, qddot: np.ndarray, X: np.ndarray) -> np.ndarray:
        rest = np.stack([np.zeros_like(X[..., 12]), self._xidot(X)], axis=-1)
        return np.concatenate([qdot, qddot, rest], axis=-1)

    def contact_force(self, X: np.ndarray) -> np.ndarray:
        """lambda = (lambda_x, lambda_z) of eq. (9) under the stance torques, shape (..., 2)."""
        q, qdot = X[..., :6], X[..., 6:12]
        return dy.stance_solution(self.rc, q, qdot, self.stance_torques(X))[1]

    def fall_margin(self, X: np.ndarray) -> np.ndarray:
        """min(z_B, z_C, z_D - FALL_HIP_HEIGHT): negative once the hopper has fallen."""
        z = dy.joint_heights(self.rc, X[..., :6])
        return np.minimum(np.minimum(z[..., 0], z[..., 1]), z[..., 2] - FALL_HIP_HEIGHT)


def impact_reset(fields: Fields, X: np.ndarray) -> np.ndarray:
    """The jump g_F2G (eqs. 5, 21) at a located touchdown.

    z_A is set to exactly 0 (the event is located to round-off) and the tiptoe rates to exactly
    0 (what (I - P_c) qdot gives to round-off), so that the stance starts on the constraint.
    """
    Xp = X.copy()
    Xp[6:12] = dy.impact(fields.rc, X[:6], X[6:12])
    Xp[[1, 6, 7]] = 0.0
    return Xp


def liftoff_reset(gains: Gains, X: np.ndarray) -> np.ndarray:
    """The jump g_G2F (eqs. 8, 22): K_v+ = K_v - P_sigma sigma with sigma = xi; xi reset to 0."""
    Xp = X.copy()
    Xp[12] = control.K_v_update(X[12], X[XI], gains.P_sigma)
    Xp[XI] = 0.0
    return Xp


@dataclass(frozen=True)
class Tolerances:
    """solve_ivp tolerances; the defaults make the map accurate to about 1e-12."""

    rtol: float = 1e-12
    atol: float = 1e-12


class Augmentation(Protocol):
    """Extra quantities integrated along with X (the variational equations, or nothing)."""

    @property
    def size(self) -> int: ...

    def initial(self) -> np.ndarray: ...

    def rhs(self, f: Field) -> Callable[[float, np.ndarray], np.ndarray]: ...


class _Plain:
    """No augmentation: y = X."""

    size = 0

    def initial(self) -> np.ndarray:
        return np.empty(0)

    def rhs(self, f: Field) -> Callable[[float, np.ndarray], np.ndarray]:
        return lambda t, y: f(y)


PLAIN: Augmentation = _Plain()


def _event(fn: Callable[[np.ndarray], Any], direction: float, terminal: bool) -> Any:
    def event(t: float, y: np.ndarray) -> float:
        return float(fn(y[:N_X]))

    event.direction = direction  # type: ignore[attr-defined]
    event.terminal = terminal  # type: ignore[attr-defined]
    return event


def _integrate(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    y0: np.ndarray,
    events: list[Any],
    tol: Tolerances,
    phase: str,
) -> Any:
    sol = solve_ivp(
        rhs, (0.0, MAX_PHASE_TIME), y0, method="DOP853", rtol=tol.rtol, atol=tol.atol, events=events
    )
    if sol.status < 0:
        raise StrideError("integration failed", f"{phase}: {sol.message}")
    if not np.all(np.isfinite(sol.y[:, -1])):
        raise StrideError("integration failed", f"{phase}: non-finite state")
    return sol


@dataclass(frozen=True)
class PhaseEnd:
    """End of a smooth phase: its duration, the augmented state y there, and the samples."""

    duration: float
    y: np.ndarray
    samples: np.ndarray = field(repr=False)
    toe_apex: float = 0.0


def _check_fall(sol: Any, fall_index: int, phase: str) -> None:
    if sol.t_events[fall_index].size:
        t = float(sol.t_events[fall_index][0])
        raise StrideError("fell", f"a joint below the ground or the hip below {FALL_HIP_HEIGHT} m "
                          f"in {phase}, {t:.4f} s after it began")


def integrate_flight(fields: Fields, y0: np.ndarray, tol: Tolerances, aug: Augmentation) -> PhaseEnd:
    """Flight (f_F) from a lift-off until the armed touchdown z_A = 0 downwards (eq. 4)."""
    events = [
        _event(lambda X: X[1], -1.0, True),
        _event(lambda X: X[7], -1.0, False),
        _event(fields.fall_margin, -1.0, True),
    ]
    sol = _integrate(aug.rhs(fields.flight), y0, events, tol, "flight")
    _check_fall(sol, 2, "flight")
    if not sol.t_events[0].size:
        raise StrideError("no touchdown", f"the tiptoe did not land within {MAX_PHASE_TIME} s")
    t_td = float(sol.t_events[0][0])
    apexes = sol.y_events[1]
    if not len(apexes) or sol.t_events[1][0] >= t_td:
        raise StrideError(
            "ill-posed lift-off", "the tiptoe went below z = 0 before touchdown was armed"
        )
    return PhaseEnd(t_td, sol.y_events[0][0], sol.y, float(np.max(apexes[:, 1])))


def integrate_stance(fields: Fields, y0: np.ndarray, tol: Tolerances, aug: Augmentation) -> PhaseEnd:
    """Stance (f_G) from a touchdown until lambda_z of eq. (9) crosses zero upwards (eq. 7)."""
    lam_z0 = float(fields.contact_force(y0[:N_X])[1])
    if lam_z0 >= 0:
        raise StrideError(
            "ill-posed touchdown", f"the ground would pull right after impact (lambda_z = {lam_z0:g} N)"
        )
    events = [
        _event(lambda X: fields.contact_force(X)[1], 1.0, True),
        _event(fields.fall_margin, -1.0, True),
    ]
    sol = _integrate(aug.rhs(fields.stance), y0, events, tol, "stance")
    _check_fall(sol, 1, "stance")
    if not sol.t_events[0].size:
        raise StrideError("no lift-off", f"the stance did not end within {MAX_PHASE_TIME} s")
    return PhaseEnd(float(sol.t_events[0][0]), sol.y_events[0][0], sol.y)


def required_friction(fields: Fields, samples: np.ndarray) -> float:
    """max |lambda_x / lambda_z| over the stance's integrator steps, lift-off excluded."""
    lam = fields.contact_force(samples[:N_X, :-1].T)
    return float(np.max(np.abs(lam[:, 0] / lam[:, 1])))


def check_liftoff(fields: Fields, X: np.ndarray) -> None:
    """Raise unless the tiptoe accelerates upwards under the flight law right after lift-off."""
    zddot_A = float(fields.flight(X)[7])
    if zddot_A <= 0:
        raise StrideError(
            "ill-posed lift-off",
            f"under the flight law the tiptoe would accelerate into the ground "
            f"(zddot_A = {zddot_A:.4g} m/s^2)",
        )


@dataclass(frozen=True)
class StrideRecord:
    """A stride with what the variational analysis needs: the states just before each jump
    (X_touchdown, X_liftoff, the latter with xi = sigma) and the augmentations there."""

    x_next: np.ndarray
    info: StrideInfo
    X_touchdown: np.ndarray
    X_liftoff: np.ndarray
    aug_flight: np.ndarray
    aug_stance: np.ndarray


def stride(
    fields: Fields, x_hat: np.ndarray, tol: Tolerances, aug: Augmentation = PLAIN
) -> StrideRecord:
    """One lift-off-to-lift-off stride from x_hat, treated as a lift-off (xi = 0)."""
    X0 = np.append(np.asarray(x_hat, dtype=float), 0.0)
    fl = integrate_flight(fields, np.concatenate([X0, aug.initial()]), tol, aug)
    X_td = fl.y[:N_X]
    X_plus = impact_reset(fields, X_td)
    st = integrate_stance(fields, np.concatenate([X_plus, aug.initial()]), tol, aug)
    X_lo = st.y[:N_X]
    X_next = liftoff_reset(fields.gains, X_lo)
    check_liftoff(fields, X_next)
    T = fl.duration + st.duration
    dx_G = float(dy.com(fields.rc, X_lo[:6], X_lo[6:12])[0] - dy.com(fields.rc, X0[:6], X0[6:12])[0])
    info = StrideInfo(
        period=T,
        flight_time=fl.duration,
        stance_time=st.duration,
        toe_apex=fl.toe_apex,
        speed=dx_G / T,
        sigma=float(X_lo[XI]),
        required_friction=required_friction(fields, st.samples),
    )
    return StrideRecord(X_next[:N_HAT], info, X_td, X_lo, fl.y[N_X:], st.y[N_X:])


@dataclass(frozen=True)
class ReferenceModel:
    """The rigid-contact reference model as a :class:`analysis.poincare.PoincareMap`.

    ``ReferenceModel.build(params, gains, v_d)``; calling it on a lift-off state x_hat gives
    the next lift-off state and the stride's :class:`StrideInfo`.
    """

    params: HopperParams
    gains: Gains
    v_d: float
    tol: Tolerances = Tolerances()

    @property
    def fields(self) -> Fields:
        return Fields(dy.RodChain.from_params(self.params), self.gains, self.v_d)

    def __call__(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
        rec = stride(self.fields, x_hat, self.tol)
        return rec.x_next, rec.info

    def with_gains(self, gains: Gains) -> ReferenceModel:
        return replace(self, gains=gains)
