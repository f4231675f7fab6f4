"""The reference model's mechanics against MuJoCo and against physics.

H, C - Q_gravity and the spring torques must equal MuJoCo's mj_fullM, qfrc_bias and qfrc_spring
(which also checks that the MJCF is exactly the rod model); energy, momentum and the impact obey
their laws to round-off; the hybrid flow's checks raise.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest
from margins import EPS, assert_within
from scipy.integrate import solve_ivp

from mjhop.analysis.maps.poincare import StrideError
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.analysis.maps.reference.hybrid import Fields, check_liftoff, stride
from mjhop.analysis.maps.reference.variational import H_CS, jacobians
from mjhop.params import Gains, HopperParams, load_model, standing_drop
from mjhop.quantities import com_motion, energy


@functools.cache
def mujoco_model() -> mujoco.MjModel:
    return load_model()


@functools.cache
def model() -> ReferenceMap:
    return ReferenceMap(HopperParams.from_model(mujoco_model()), Gains(), 0.0)


@functools.cache
def gait() -> tuple:
    """A stride on the (nearly) settled gait of case B, with dense phases."""
    m = model()
    x = standing_drop(m.params)
    for _ in range(12):
        x, _ = m(x)
    return x, stride(m.fields, x, m.tol, dense=True)


def random_states(n: int = 100) -> np.ndarray:
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, (n, 6))
    q[:, :2] = rng.uniform(-1, 1, (n, 2))
    return np.hstack([q, rng.uniform(-8, 8, (n, 6))])


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def two_solves_bound(A: np.ndarray) -> float:
    """Derived bound on rel() between two backward-stable solves of A x = b (each with a
    backward error of about n eps, so a forward error up to cond(A) n eps): 2 n eps cond(A)."""
    return 2 * len(A) * EPS * float(np.linalg.cond(A))


def test_mass_matrix_bias_and_springs_equal_mujoco() -> None:
    m, rc = mujoco_model(), model().fields.rc
    d = mujoco.MjData(m)
    M = np.zeros((6, 6))
    worst = np.zeros(3)
    for s in random_states():
        q, qdot = s[:6], s[6:]
        d.qpos[:], d.qvel[:] = q, qdot
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        bias = dy.coriolis(rc, q, qdot) - dy.gravity_force(rc, q)
        worst = np.maximum(
            worst,
            [
                rel(dy.mass_matrix(rc, q), M),
                rel(bias, d.qfrc_bias),
                rel(dy.spring_force(rc, q), d.qfrc_spring),
            ],
        )
    for w, what in zip(worst, ("H", "C - Q_gravity", "spring torques")):  # measured <= 7.4e-15
        assert_within(w, 1e-9, f"rel. difference of {what} to MuJoCo")


def test_com_Pi_A_and_energy_equal_mujoco() -> None:
    m, rc = mujoco_model(), model().fields.rc
    d = mujoco.MjData(m)
    for s in random_states(20):
        q, qdot = s[:6], s[6:]
        d.qpos[:], d.qvel[:] = q, qdot
        mujoco.mj_forward(m, d)
        P = dy.pose(rc, list(q))
        x_G, z_G, xdot_G, zdot_G = dy.com(rc, P, list(q), list(qdot))
        cm = com_motion(m, d)
        # measured margins: G 2.7e-15 m (m/s), Pi_A and E 6e-14 relative: >= 375x
        assert_within(np.abs(np.subtract([x_G, z_G, xdot_G, zdot_G], cm[:4])).max(), 1e-12, "G")
        Pi_A = dy.Pi_A(rc, P, list(qdot))
        assert_within(abs(Pi_A - cm.Pi_A), 1e-12 * abs(cm.Pi_A), "Pi_A")
        E = dy.energy(rc, P, list(q), list(qdot))
        assert_within(abs(E - energy(d)), 1e-12 * abs(energy(d)), "E")


def test_structured_solves_equal_eq_1_and_eq_9() -> None:
    rc = model().fields.rc
    rng = np.random.default_rng(5)
    for s in random_states(20):
        q, qdot = s[:6], s[6:]
        tau = rng.uniform(-50, 50, 3)
        P = dy.pose(rc, list(q))
        H = dy.mass_matrix(rc, q)
        rhs = dy.generalized_force(rc, q, tau) - dy.coriolis(rc, q, qdot)
        qddot = dy.flight_qddot(rc, P, list(q), list(qdot), list(tau))
        # derived bounds (cond(H) ~ 1e4 here; measured at most 0.013 and 0.007 of them)
        assert_within(rel(qddot, np.linalg.solve(H, rhs)), two_solves_bound(H), "flight qddot")
        qddot_G, lam = dy.stance_qddot(rc, P, list(q), list(qdot), list(tau))
        qddot_kkt, lam_kkt = dy.contact_force_kkt(rc, q, qdot, tau)
        kkt = np.block([[H, dy.GAMMA_Q.T], [dy.GAMMA_Q, np.zeros((2, 2))]])
        assert_within(rel(qddot_G, qddot_kkt), two_solves_bound(kkt), "stance qddot")
        assert_within(rel(lam, lam_kkt), two_solves_bound(kkt), "lambda")


def _energy(fields: Fields, X: np.ndarray) -> complex:
    x = list(X)
    return dy.energy(fields.rc, dy.pose(fields.rc, x), x[:6], x[6:12])


def _dE_dt(fields: Fields, f, X: np.ndarray) -> float:
    """dE/dt = grad E . f(X), exact by complex step."""
    return _energy(fields, X + 1j * H_CS * f(X)).imag / H_CS


@pytest.mark.parametrize("phase", ["flight", "stance"])
def test_power_balance_with_the_controller(phase: str) -> None:
    fields = model().fields
    X = getattr(gait()[1], phase).X
    f = getattr(fields, phase)
    torques = getattr(fields, f"{phase}_torques")
    for Xk in X[:: max(1, len(X) // 25)]:
        x = Xk.tolist()
        tau = np.array(torques(dy.pose(fields.rc, x), x))
        power = tau @ Xk[9:12]
        tol = max(1e-8 * abs(power), 1e-8 * np.abs(tau).max())
        assert_within(abs(_dE_dt(fields, f, Xk) - power), tol, "dE/dt - tau . qdot")


@pytest.mark.parametrize("phase", ["flight", "stance"])
def test_energy_is_constant_with_torques_off(phase: str) -> None:
    m = model()
    fields = Fields(m.fields.rc, m.gains, m.v_d, torques_on=False)
    x0 = gait()[1].stance.X[0] if phase == "stance" else np.append(gait()[0], 0.0)
    f = getattr(fields, phase)
    sol = solve_ivp(lambda t, y: f(y), (0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    E = np.array([_energy(fields, X) for X in sol.y.T])
    assert_within(np.abs(E - E[0]).max(), 1e-8 * abs(E[0]), "energy drift")


def test_newton_law_for_the_com_in_stance() -> None:
    """M a_G = M g + (-lambda): the ground force is -lambda (eq. 9)."""
    fields = model().fields
    rc = fields.rc
    for X in gait()[1].stance.X[::10]:
        Xc = X + 1j * H_CS * fields.stance(X)
        x = Xc.tolist()
        _, _, xdot_G, zdot_G = dy.com(rc, dy.pose(rc, x), x[:6], x[6:12])
        a_G = np.array([xdot_G.imag, zdot_G.imag]) / H_CS
        lam = fields.contact_force(X)
        expected = np.array([0.0, -rc.params.g]) * rc.M - lam
        assert_within(np.abs(rc.M * a_G - expected).max(), 1e-9 * rc.M * rc.params.g, "M a_G")


def test_impact_projector_and_carnot_energy_loss() -> None:
    rc = model().fields.rc
    states = [gait()[1].flight.X_end[:12], *random_states(10)]
    for s in states:
        q, qdot = s[:6], s[6:]
        H, Pc = dy.mass_matrix(rc, q), dy.impact_projector(rc, q)
        # measured margins: 2300x, 940x, 3700x and 240x (Carnot) over these 11 states
        assert_within(np.abs(Pc @ Pc - Pc).max(), 1e-12 * np.abs(Pc).max(), "P_c^2 - P_c")
        assert_within(np.abs(H @ Pc - (H @ Pc).T).max(), 1e-12 * np.abs(H).max(), "H P_c sym.")
        qdot_plus = dy.impact(rc, q, qdot)
        assert_within(np.abs(dy.GAMMA_Q @ qdot_plus).max(), 1e-12 * np.abs(qdot).max(), "G qd+")
        T_minus, T_plus = 0.5 * qdot @ H @ qdot, 0.5 * qdot_plus @ H @ qdot_plus
        jump = qdot - qdot_plus
        carnot = 0.5 * jump @ H @ jump
        tol = max(1e-12 * abs(carnot), 1e-12 * T_minus)
        assert_within(abs(T_minus - T_plus - carnot), tol, "Carnot loss")


@pytest.mark.parametrize("phase", ["flight", "stance"])
def test_complex_step_jacobian_matches_finite_differences(phase: str) -> None:
    fields = model().fields
    f = getattr(fields, phase)
    X = getattr(gait()[1], phase).X[5]
    J = jacobians(f, X)
    h = 1e-6 * (1 + np.abs(X))
    J_fd = np.column_stack(
        [(f(X + h[j] * e) - f(X - h[j] * e)) / (2 * h[j]) for j, e in enumerate(np.eye(14))]
    )
    assert_within(np.abs(J - J_fd).max(), 1e-6 * np.abs(J).max(), "J - J_fd")


def test_stride_records_sigma_speed_and_friction() -> None:
    x, rec = gait()
    info, fields = rec.info, model().fields
    # period and speed are the same operations as in stride() and K_v one rounding more:
    # derived, equal to within a few eps (measured: equal); sigma is the integrated xi of
    # eq. (18) against x_G differences, measured 2.3e-15 (a 400x margin)
    parts = info.flight_time + info.stance_time
    assert_within(abs(info.period - parts), 1e-15 * parts, "period")
    dx_G = fields.x_G(rec.stance.X_end) - fields.x_G(np.append(x, 0.0))
    assert_within(abs(info.sigma - (dx_G - info.period * model().v_d)), 1e-12, "sigma")
    assert_within(abs(info.speed - dx_G / info.period), 1e-12 * abs(dx_G / info.period), "speed")
    assert 0.3 < info.required_friction < 2.0
    assert 0 < info.toe_apex < 0.1
    K_v = x[12] - model().gains.P_sigma * info.sigma
    assert_within(abs(rec.x_next[12] - K_v), 1e-14 * abs(K_v), "K_v (eq. 22)")


def test_tiptoe_into_the_ground_before_touchdown_is_armed_raises() -> None:
    x = gait()[0].copy()
    x[7] = -0.1  # the lift-off state with the tiptoe moving down
    with pytest.raises(StrideError, match="into the ground") as exc:
        model()(x)
    assert exc.value.reason == "ill-posed lift-off"
    x[1], x[7] = -1e-6, 0.0  # or below the ground
    with pytest.raises(StrideError, match="into the ground"):
        model()(x)


def test_lift_off_with_the_tiptoe_accelerating_down_raises() -> None:
    x = standing_drop(model().params)
    x[1] = 0.0  # standing at rest on the ground: in flight it would fall through it
    with pytest.raises(StrideError, match="into the ground"):
        check_liftoff(model().fields, np.append(x, 0.0))


def test_a_fall_is_reported() -> None:
    x = standing_drop(model().params)
    x[2:5] = np.radians(150.0), 0.0, 0.0  # a straight leg leaning far back
    with pytest.raises(StrideError, match="in flight") as exc:
        model()(x)
    assert exc.value.reason == "fell"
    x[2] = np.radians(175.0)  # lying almost flat from the start
    with pytest.raises(StrideError, match="at the start"):
        model()(x)
