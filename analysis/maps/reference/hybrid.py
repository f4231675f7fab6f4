"""The reference hybrid flow: eqs. (2)-(9) and (18)-(25) with event location, and its map.

The flow state is X = [q, qdot, K_v, xi] (14 numbers): the paper's x_hat (eq. 23) plus the
speed loop's memory xi, with xidot = xdot_G - v_d in both phases and xi reset to 0 at every
lift-off. Just before the reset xi = x_G(t + T) - x_G(t) - T v_d = sigma (eq. 18), so the jump
(22) reads K_v+ = K_v - P_sigma xi, and on the lift-off section xi = 0: the Poincaré map on
the 13 numbers [q, qdot, K_v] is exact.

One stride, started as a lift-off:

* flight with f_F (eq. 3) and the flight torques (11)-(13) until z_A = 0 downwards (eq. 4).
  The start must leave the ground (:func:`check_liftoff`), and touchdown is armed only after
  the tiptoe's first apex (zdot_A = 0 downwards): a tiptoe that goes below z = 0 before that
  means the lift-off was ill-posed, and raises;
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
from typing import Any, NoReturn

import numpy as np
from scipy.integrate import OdeSolution, solve_ivp

from mjhop import control
from mjhop.analysis.maps.poincare import StrideError, StrideInfo
from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.params import N_HAT, Gains
from mjhop.sim.policy import HIP_MIN_HEIGHT

#: Size of the flow state X = [q, qdot, K_v, xi] and the index of xi.
N_X = N_HAT + 1
XI = N_HAT
#: Hip height (m) below which the hopper has fallen: the simulator's (see there why).
FALL_HIP_HEIGHT = HIP_MIN_HEIGHT
#: Longest flight or stance (s) before the stride is given up.
MAX_PHASE_TIME = 5.0

#: A batched vector field X[..., 14] -> Xdot[..., 14].
Field = Callable[[np.ndarray], np.ndarray]


def _columns(X: np.ndarray) -> list[Any]:
    """The 14 coordinates of X (14,) as Python scalars, or of X (N, 14) as arrays."""
    return X.tolist() if X.ndim == 1 else list(np.ascontiguousarray(X.T))


def _stack(cols: list[Any], X: np.ndarray) -> np.ndarray:
    if X.ndim == 1:
        return np.array(cols)
    return np.stack([np.broadcast_to(c, X.shape[:1]) for c in cols], axis=-1)


def _law(law: Callable[..., tuple[Any, Any, Any]], *args: Any) -> tuple[Any, Any, Any]:
    """A scalar control law of :mod:`mjhop.control` on scalars, or elementwise on arrays."""
    if not isinstance(args[0], np.ndarray):
        return law(*args)
    rows = np.array([law(*row) for row in zip(*(a.tolist() for a in args), strict=True)])
    return rows[:, 0], rows[:, 1], rows[:, 2]


def _no_torques(*args: Any) -> tuple[float, float, float]:
    return 0.0, 0.0, 0.0


@dataclass(frozen=True)
class Fields:
    """The augmented vector fields f_F, f_G of eqs. (23)-(24), extended by xidot = xdot_G - v_d.

    Each takes X = [q, qdot, K_v, xi] of shape (14,) (real or complex) or (N, 14).

    Attributes
    ----------
    rc
        The hopper's mass geometry.
    gains
        The controller gains.
    v_d
        The target speed (m/s).
    torques_on
        False switches the controller off (M_B = M_C = M_D = 0), for energy checks.
    ground
        The height h (m) of the ground the tiptoe lands on: the touchdown guard is z_A = h and
        the fall margins are measured from it. E (eqs. 15-16) keeps its gravity zero at z = 0,
        as MuJoCo's energy does: the controller does not know the ground moved.
    """

    rc: dy.RodChain
    gains: Gains
    v_d: float
    torques_on: bool = True
    ground: float = 0.0

    def flight_torques(
        self, P: dy.Pose, x: list[Any], cm: tuple[Any, ...] | None = None
    ) -> tuple[Any, Any, Any]:
        """(M_B, M_C, M_D) of eqs. (11)-(13) at the coordinates x of X (cm: its dy.com).

        Parameters
        ----------
        P
            :func:`~mjhop.analysis.maps.reference.dynamics.pose` at x.
        x
            The 14 coordinates of X (scalars, or arrays for a batch).
        cm
            :func:`~mjhop.analysis.maps.reference.dynamics.com` at x (None: computed here).

        Returns
        -------
        tuple
            M_B, M_C, M_D (N m; zero with ``torques_on=False``).
        """
        q, qdot = x[:6], x[6:12]
        x_G, _, xdot_G, _ = cm or dy.com(self.rc, P, q, qdot)
        law = partial(control.flight_torques, self.gains) if self.torques_on else _no_torques
        args = (qdot[3], qdot[4], q[0], qdot[0], x_G, xdot_G, dy.Pi_A(self.rc, P, qdot), x[12])
        return _law(law, *args)

    def stance_torques(self, P: dy.Pose, x: list[Any]) -> tuple[Any, Any, Any]:
        """(M_B, M_C, M_D) of eqs. (15)-(17) at the coordinates x of X.

        Parameters
        ----------
        P
            :func:`~mjhop.analysis.maps.reference.dynamics.pose` at x.
        x
            The 14 coordinates of X (scalars, or arrays for a batch).

        Returns
        -------
        tuple
            M_B, M_C, M_D (N m; zero with ``torques_on=False``).
        """
        q, qdot = x[:6], x[6:12]
        E = dy.energy(self.rc, P, q, qdot)
        law = partial(control.stance_torques, self.gains) if self.torques_on else _no_torques
        return _law(law, q[3], q[4], q[5], qdot[5], E)

    def flight(self, X: np.ndarray) -> np.ndarray:
        """f_F with K_v constant (eqs. 3, 20) and xidot = xdot_G - v_d.

        Parameters
        ----------
        X
            The flow state [q, qdot, K_v, xi], shape (14,) or (N, 14), real or complex.

        Returns
        -------
        numpy.ndarray
            Xdot, of X's shape.
        """
        x = _columns(X)
        P = dy.pose(self.rc, x)
        cm = dy.com(self.rc, P, x[:6], x[6:12])
        qddot = dy.flight_qddot(self.rc, P, x[:6], x[6:12], self.flight_torques(P, x, cm))
        return _stack(x[6:12] + qddot + [0.0, cm[2] - self.v_d], X)

    def stance(self, X: np.ndarray) -> np.ndarray:
        """f_G with K_v constant (eqs. 3, 20) and xidot = xdot_G - v_d.

        Parameters
        ----------
        X
            The flow state [q, qdot, K_v, xi], shape (14,) or (N, 14), real or complex.

        Returns
        -------
        numpy.ndarray
            Xdot, of X's shape.
        """
        x = _columns(X)
        P = dy.pose(self.rc, x)
        qddot, _ = dy.stance_qddot(self.rc, P, x[:6], x[6:12], self.stance_torques(P, x))
        xidot = dy.com(self.rc, P, x[:6], x[6:12])[2] - self.v_d
        return _stack([0.0, 0.0] + x[8:12] + qddot + [0.0, xidot], X)

    def contact_force(self, X: np.ndarray) -> np.ndarray:
        """lambda = (lambda_x, lambda_z) of eq. (9) under the stance torques.

        Parameters
        ----------
        X
            The flow state [q, qdot, K_v, xi], shape (14,) or (N, 14), real or complex.

        Returns
        -------
        numpy.ndarray
            lambda (N), shape (2,) or (N, 2).
        """
        x = _columns(X)
        P = dy.pose(self.rc, x)
        _, lam = dy.stance_qddot(self.rc, P, x[:6], x[6:12], self.stance_torques(P, x))
        return _stack(list(lam), X)

    def fall_margin(self, X: np.ndarray) -> float:
        """min(z_B, z_C, z_D - FALL_HIP_HEIGHT) above the ground for one real state: negative
        once fallen.

        Parameters
        ----------
        X
            One real flow state [q, qdot, K_v, xi], shape (14,).

        Returns
        -------
        float
            The margin (m).
        """
        x = X.tolist()
        z_B, z_C, z_D = dy.joint_heights(self.rc, dy.pose(self.rc, x), x)
        h = self.ground
        return min(z_B - h, z_C - h, z_D - h - FALL_HIP_HEIGHT)

    def touchdown_gap(self, X: np.ndarray) -> float:
        """z_A - h: the touchdown guard (eq. 4) on the ground at height h.

        Parameters
        ----------
        X
            One real flow state [q, qdot, K_v, xi], shape (14,).

        Returns
        -------
        float
            z_A - h (m).
        """
        return float(X[1]) - self.ground

    def zdot_G(self, X: np.ndarray) -> float:
        """zdot_G of one real state (zero at the apex of the CoM).

        Parameters
        ----------
        X
            One real flow state [q, qdot, K_v, xi], shape (14,).

        Returns
        -------
        float
            zdot_G (m/s).
        """
        x = X.tolist()
        return float(dy.com(self.rc, dy.pose(self.rc, x), x[:6], x[6:12])[3])

    def x_G(self, X: np.ndarray) -> float:
        """x_G of one real state.

        Parameters
        ----------
        X
            One real flow state [q, qdot, K_v, xi], shape (14,).

        Returns
        -------
        float
            x_G (m).
        """
        x = X.tolist()
        return float(dy.com(self.rc, dy.pose(self.rc, x), x[:6], x[6:12])[0])


def impact_reset(fields: Fields, X: np.ndarray) -> np.ndarray:
    """The jump g_F2G (eqs. 5, 21) at a located touchdown.

    z_A is set to exactly the ground height h (the event is located to round-off) and the tiptoe
    rates to exactly 0 (what (I - P_c) qdot gives to round-off), so that the stance starts on
    the constraint.

    Parameters
    ----------
    fields
        The model's vector fields (its rod chain and ground height).
    X
        The state just before the touchdown, shape (14,).

    Returns
    -------
    numpy.ndarray
        The state just after it, shape (14,).
    """
    Xp = X.copy()
    Xp[6:12] = dy.impact(fields.rc, X[:6], X[6:12])
    Xp[1] = fields.ground
    Xp[[6, 7]] = 0.0
    return Xp


def liftoff_reset(gains: Gains, X: np.ndarray) -> np.ndarray:
    """The jump g_G2F (eqs. 8, 22): K_v+ = K_v - P_sigma sigma with sigma = xi; xi reset to 0.

    Parameters
    ----------
    gains
        The controller gains (P_sigma).
    X
        The state at the end of the stance, shape (14,).

    Returns
    -------
    numpy.ndarray
        The state at the start of the flight, shape (14,).
    """
    Xp = X.copy()
    Xp[12] = control.K_v_update(X[12], X[XI], gains.P_sigma)
    Xp[XI] = 0.0
    return Xp


@dataclass(frozen=True)
class Tolerances:
    """solve_ivp tolerances; the defaults make the map accurate to about 1e-12.

    Attributes
    ----------
    rtol, atol
        The relative and absolute tolerances.
    """

    rtol: float = 1e-12
    atol: float = 1e-12


@dataclass(frozen=True)
class PhaseSolution:
    """A smooth phase from t = 0 to its end event: its duration, the state just before the
    event, the integrator's step grid and (if asked for) its dense output.

    Attributes
    ----------
    duration
        The time to the end event (s).
    X_end
        The state at the event, before its reset, shape (14,).
    t
        The integrator's step times (s).
    X
        The states at ``t``, shape (len(t), 14).
    dense
        The dense output, or None.
    """

    duration: float
    X_end: np.ndarray
    t: np.ndarray = field(repr=False)
    X: np.ndarray = field(repr=False)
    dense: OdeSolution | None = field(default=None, repr=False)


def _event(fn: Callable[[np.ndarray], float], direction: float, terminal: bool) -> Any:
    def event(t: float, y: np.ndarray) -> float:
        return fn(y)

    event.direction = direction  # type: ignore[attr-defined]
    event.terminal = terminal  # type: ignore[attr-defined]
    return event


def _solve(f: Field, X0: np.ndarray, events: list[Any], tol: Tolerances, dense: bool) -> Any:
    """The phase's ODE from X0 until a terminal event, DOP853 (at most MAX_PHASE_TIME)."""
    return solve_ivp(
        lambda t, y: f(y),
        (0.0, MAX_PHASE_TIME),
        X0,
        method="DOP853",
        rtol=tol.rtol,
        atol=tol.atol,
        events=events,
        dense_output=dense,
    )


def _integrate(
    f: Field, X0: np.ndarray, events: list[Any], tol: Tolerances, dense: bool, phase: str
) -> Any:
    sol = _solve(f, X0, events, tol, dense)
    if sol.status < 0 or not np.all(np.isfinite(sol.y[:, -1])):
        raise StrideError("integration failed", f"{phase}: {sol.message}")
    if sol.t_events[-1].size:
        _fell(f"in {phase}, {sol.t_events[-1][0]:.4f} s after it began")
    if not sol.t_events[0].size:
        raise StrideError(f"no {phase} end", f"the {phase} did not end within {MAX_PHASE_TIME} s")
    return sol


def _fell(when: str) -> NoReturn:
    raise StrideError(
        "fell", f"a joint below the ground or the hip below {FALL_HIP_HEIGHT} m {when}"
    )


def _phase(sol: Any) -> PhaseSolution:
    return PhaseSolution(float(sol.t_events[0][0]), sol.y_events[0][0], sol.t, sol.y.T, sol.sol)


def integrate_flight(
    fields: Fields, X0: np.ndarray, tol: Tolerances, dense: bool = False, armed: bool = False
) -> tuple[PhaseSolution, float]:
    """Flight (f_F) from a lift-off until the armed touchdown z_A = h downwards (eq. 4).

    Parameters
    ----------
    fields
        The model's vector fields.
    X0
        The state at the start, shape (14,).
    tol
        The integrator's tolerances.
    dense
        Keep the dense output.
    armed
        The tiptoe has passed its apex before X0 (a flight resumed after a push).

    Returns
    -------
    tuple[PhaseSolution, float]
        The phase and the tiptoe apex (the largest z_A at the zdot_A = 0 crossings, m).

    Raises
    ------
    StrideError
        If the tiptoe reaches the ground before its apex (ill-posed lift-off), the hopper falls,
        the integration fails, or there is no touchdown within MAX_PHASE_TIME.
    """
    events = [
        _event(fields.touchdown_gap, -1.0, True),
        _event(lambda y: y[7], -1.0, False),
        _event(fields.fall_margin, -1.0, True),
    ]
    sol = _integrate(fields.flight, X0, events, tol, dense, "flight")
    t_apex, X_apex = sol.t_events[1], sol.y_events[1]
    if not armed and (not t_apex.size or t_apex[0] >= sol.t_events[0][0]):
        raise StrideError(
            "ill-posed lift-off", "the tiptoe went below the ground before touchdown was armed"
        )
    return _phase(sol), float(np.max(np.reshape(X_apex, (-1, N_X))[:, 1], initial=-np.inf))


def integrate_pushed_flight(
    fields: Fields, X0: np.ndarray, tol: Tolerances, push: float
) -> tuple[PhaseSolution, float]:
    """Flight with a horizontal impulse ``push`` (N s) on the upper body at the CoM apex
    (zdot_G = 0 downwards): qdot jumps by H^-1 J_D^T p (:func:`dy.hip_impulse`), then the flight
    goes on to the touchdown as in :func:`integrate_flight`. No dense output.

    Parameters
    ----------
    fields
        The model's vector fields.
    X0
        The state at the start, shape (14,).
    tol
        The integrator's tolerances.
    push
        The impulse (N s).

    Returns
    -------
    tuple[PhaseSolution, float]
        The whole flight (no dense output) and the tiptoe apex (m).

    Raises
    ------
    StrideError
        If the flight ends before the CoM apex, or as in :func:`integrate_flight` after it.
    """
    events = [
        _event(fields.zdot_G, -1.0, True),
        _event(lambda y: y[7], -1.0, False),
        _event(fields.fall_margin, -1.0, True),
        _event(fields.touchdown_gap, -1.0, True),
    ]
    sol = _solve(fields.flight, X0, events, tol, dense=False)
    if sol.status < 0 or sol.t_events[2].size or sol.t_events[3].size or not sol.t_events[0].size:
        raise StrideError("no apex", "the flight ended before the CoM apex, where the push acts")
    X_push = sol.y_events[0][0].copy()
    X_push[6:12] += dy.hip_impulse(fields.rc, X_push[:6], push)
    before = np.reshape(sol.y_events[1], (-1, N_X))[:, 1]
    rest, toe_apex = integrate_flight(fields, X_push, tol, armed=before.size > 0)
    t_apex = float(sol.t_events[0][0])
    return (
        PhaseSolution(
            t_apex + rest.duration, rest.X_end, np.append(sol.t, t_apex + rest.t), rest.X
        ),
        max(toe_apex, float(np.max(before, initial=-np.inf))),
    )


def integrate_stance(
    fields: Fields, X0: np.ndarray, tol: Tolerances, dense: bool = False
) -> PhaseSolution:
    """Stance (f_G) from a touchdown until lambda_z of eq. (9) crosses zero upwards (eq. 7).

    Parameters
    ----------
    fields
        The model's vector fields.
    X0
        The state just after the impact, shape (14,).
    tol
        The integrator's tolerances.
    dense
        Keep the dense output.

    Returns
    -------
    PhaseSolution
        The stance.

    Raises
    ------
    StrideError
        If the ground would pull right after the impact (ill-posed touchdown), the hopper falls,
        the integration fails, or there is no lift-off within MAX_PHASE_TIME.
    """
    lam_z0 = float(fields.contact_force(X0)[1])
    if lam_z0 >= 0:
        raise StrideError(
            "ill-posed touchdown",
            f"the ground would pull right after the impact (lambda_z = {lam_z0:.4g} N)",
        )
    events = [
        _event(lambda y: float(fields.contact_force(y)[1]), 1.0, True),
        _event(fields.fall_margin, -1.0, True),
    ]
    return _phase(_integrate(fields.stance, X0, events, tol, dense, "stance"))


#: Part of the stance that counts for the friction needed: |lambda_z| at least this fraction of
#: its peak. lambda_x does not vanish at lift-off on these gaits, so |lambda_x / lambda_z|
#: diverges in the last instants of every stance; no finite friction holds the tiptoe there.
FRICTION_LOAD_FRACTION = 0.05


def required_friction(fields: Fields, X_touchdown: np.ndarray, stance: PhaseSolution) -> float:
    """The friction coefficient the no-slip assumption needs (Sec. 2.2).

    The larger of the impact's ratio |Lambda_x / Lambda_z| (the ground's impulse on the tiptoe
    is (H dqdot)_A, eqs. 5-6) and max |lambda_x / lambda_z| at the stance's integrator steps
    while |lambda_z| >= FRICTION_LOAD_FRACTION of its peak.

    Parameters
    ----------
    fields
        The model's vector fields.
    X_touchdown
        The state just before the impact, shape (14,).
    stance
        The stance that follows it.

    Returns
    -------
    float
        The friction coefficient.
    """
    q, qdot = X_touchdown[:6], X_touchdown[6:12]
    impulse = dy.mass_matrix(fields.rc, q) @ (dy.impact(fields.rc, q, qdot) - qdot)
    lam = fields.contact_force(stance.X)
    loaded = np.abs(lam[:, 1]) >= FRICTION_LOAD_FRACTION * np.max(np.abs(lam[:, 1]))
    ratios = np.abs(lam[loaded, 0] / lam[loaded, 1])
    return float(max(abs(impulse[0] / impulse[1]), np.max(ratios)))


def check_liftoff(fields: Fields, X: np.ndarray) -> None:
    """Raise unless a flight starting at X leaves the ground (at ``fields.ground``) at once.

    Applied at every lift-off (z_A = zdot_A = 0: the tiptoe must accelerate upwards under the
    flight law, or the foot would re-enter the ground at once and the hybrid model is
    ill-posed) and to the start of every stride, which may be a perturbed lift-off: on or
    below the ground the tiptoe must move, or else accelerate, upwards.

    Parameters
    ----------
    fields
        The model's vector fields.
    X
        The state at the start of the flight, shape (14,).

    Raises
    ------
    StrideError
        If the tiptoe would go into the ground under the flight law (ill-posed lift-off).
    """
    z_A, zdot_A = fields.touchdown_gap(X), float(X[7])
    if z_A > 0:
        return
    zddot_A = float(fields.flight(X)[7])
    if z_A < 0 or zdot_A < 0 or (zdot_A == 0 and zddot_A <= 0):
        raise StrideError(
            "ill-posed lift-off",
            f"the tiptoe would go into the ground under the flight law (z_A = {z_A:.3g} m, "
            f"zdot_A = {zdot_A:.3g} m/s, zddot_A = {zddot_A:.4g} m/s^2)",
        )


@dataclass(frozen=True)
class ReferenceStride:
    """A stride and its two phases (X_end of the stance has xi = sigma, before the reset).

    Attributes
    ----------
    x_next
        The next lift-off state, shape (13,).
    info
        The stride.
    flight, stance
        The two phases.
    """

    x_next: np.ndarray
    info: StrideInfo
    flight: PhaseSolution
    stance: PhaseSolution


def stride(
    fields: Fields,
    x_hat: np.ndarray,
    tol: Tolerances,
    dense: bool = False,
    push: float = 0.0,
    start_ground: float | None = None,
) -> ReferenceStride:
    """One lift-off-to-lift-off stride from x_hat, treated as a lift-off (xi = 0).

    Parameters
    ----------
    fields
        The model's vector fields.
    x_hat
        The lift-off state, shape (13,).
    tol
        The integrator's tolerances.
    dense
        Keep the phases' dense output (for :mod:`~mjhop.analysis.maps.reference.variational`).
    push
        A horizontal impulse (N s) on the upper body at the CoM apex
        (:func:`integrate_pushed_flight`; no dense output).
    start_ground
        The height of the ground x_hat lifts off from, when it differs from the one it lands
        on (``fields.ground``: a step in the ground under this stride).

    Returns
    -------
    ReferenceStride
        The next lift-off state, the stride's info and its two phases.

    Raises
    ------
    ValueError
        If both ``push`` and ``dense`` are asked for.
    StrideError
        If the hopper falls, a lift-off or the touchdown is ill-posed, or an integration fails.
    """
    if push and dense:
        raise ValueError("a pushed stride has no dense output")
    X0 = np.append(np.asarray(x_hat, dtype=float), 0.0)
    start = fields if start_ground is None else replace(fields, ground=start_ground)
    if start.fall_margin(X0) < 0:
        _fell("at the start")
    check_liftoff(start, X0)
    if push:
        flight, toe_apex = integrate_pushed_flight(fields, X0, tol, push)
    else:
        flight, toe_apex = integrate_flight(fields, X0, tol, dense)
    stance = integrate_stance(fields, impact_reset(fields, flight.X_end), tol, dense)
    X_next = liftoff_reset(fields.gains, stance.X_end)
    check_liftoff(fields, X_next)
    T = flight.duration + stance.duration
    info = StrideInfo(
        period=T,
        flight_time=flight.duration,
        stance_time=stance.duration,
        toe_apex=toe_apex,
        speed=(fields.x_G(stance.X_end) - fields.x_G(X0)) / T,
        sigma=float(stance.X_end[XI]),
        required_friction=required_friction(fields, flight.X_end, stance),
    )
    return ReferenceStride(X_next[:N_HAT], info, flight, stance)
