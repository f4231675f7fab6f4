"""Closed-form multibody dynamics of the planar hopper (Sec. 2.1-2.2), independent of MuJoCo.

The chain: rods 1 (foot), 2 (shank), 3 (thigh) from the tiptoe A, and the reaction wheel, a
point mass m_r at the hip D with inertia J_r about D. With the absolute angles
phi1 = th1, phi2 = phi1 + th12, phi3 = phi2 + th23, phi_r = phi3 + th_r and
e_k = (cos phi_k, sin phi_k), every material point is r = r_A + sum_k a_k e_k, so the whole
kinetic energy is carried by three kinds of constants:

* the total mass M;
* the first moments s_k = sum_b m_b a_bk (s1 = m1 c1 + (m2 + m3 + m_r) l1, ...), so that
  M (r_G - r_A) = sum_k s_k e_k;
* the second moments I_kj = sum_b m_b a_bk a_bj, plus the rods' own inertias J_k about their
  centres of mass and J_r.

In the absolute coordinates p = [x_A, z_A, phi1, phi2, phi3, phi_r] = L q the mass matrix is
H_p = [[M I_2, s_k e_k^perp], [., I_kj cos(phi_k - phi_j) + J_k delta_kj]] plus J_r for phi_r,
and eq. (1) in q follows with H = L^T H_p L, C = L^T C_p, since L is constant.

Every function is batched over leading axes (``q[..., 6]``) and uses only analytic
operations, so it evaluates on complex arrays: the variational equations differentiate it
exactly by complex step. Sign of the contact force: H qddot + gamma_q^T lambda = Q - C (eq. 9),
so the ground pushes the tiptoe with -lambda and lambda_z < 0 while it presses (eq. 7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjhop.params import HopperParams

#: p = L q: absolute angles from the relative ones (phi1 = th1, phi2 = th1 + th12, ...).
L = np.array(
    [
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 1, 0, 0, 0],
        [0, 0, 1, 1, 0, 0],
        [0, 0, 1, 1, 1, 0],
        [0, 0, 1, 1, 1, 1],
    ],
    dtype=float,
)

#: Constraint Jacobian of the tiptoe contact gamma(q) = [x_A, z_A] (eq. 10); constant, so the
#: term gammadot_q qdot of eq. (9) vanishes.
GAMMA_Q = np.eye(2, 6)


@dataclass(frozen=True)
class RodChain:
    """The mass geometry of the hopper: M, s_k, I_kj, J_k, J_r, springs and g (eq. 1)."""

    params: HopperParams
    M: float
    s: np.ndarray
    I: np.ndarray
    J: np.ndarray

    @classmethod
    def from_params(cls, p: HopperParams) -> RodChain:
        """Moments of the rod chain plus wheel from the segment data of Sec. 2.1."""
        masses = np.array([p.m1, p.m2, p.m3, p.m_r])
        # a[b, k]: lever of body b (foot, shank, thigh, wheel) along e_k.
        a = np.array(
            [
                [p.c1, 0.0, 0.0],
                [p.l1, p.c2, 0.0],
                [p.l1, p.l2, p.c3],
                [p.l1, p.l2, p.l3],
            ]
        )
        return cls(
            params=p,
            M=float(masses.sum()),
            s=masses @ a,
            I=a.T @ (masses[:, None] * a),
            J=np.array([p.J1, p.J2, p.J3]),
        )


def _trig(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos phi_k and sin phi_k of the three segments, shape (..., 3)."""
    phi = np.cumsum(q[..., 2:5], axis=-1)
    return np.cos(phi), np.sin(phi)


def mass_matrix(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """H(q) of eq. (1), shape (..., 6, 6)."""
    c, s = _trig(q)
    Hp = np.zeros(q.shape[:-1] + (6, 6), dtype=q.dtype)
    Hp[..., 0, 0] = Hp[..., 1, 1] = rc.M
    Hp[..., 0, 2:5] = Hp[..., 2:5, 0] = -rc.s * s
    Hp[..., 1, 2:5] = Hp[..., 2:5, 1] = rc.s * c
    cos_kj = c[..., :, None] * c[..., None, :] + s[..., :, None] * s[..., None, :]
    Hp[..., 2:5, 2:5] = rc.I * cos_kj + np.diag(rc.J)
    Hp[..., 5, 5] = rc.params.J_r
    return L.T @ Hp @ L


def coriolis(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """C(q, qdot) of eq. (1): centrifugal terms of the rotating segments, shape (..., 6)."""
    c, s = _trig(q)
    w2 = np.cumsum(qdot[..., 2:5], axis=-1) ** 2
    Cp = np.zeros(q.shape[:-1] + (6,), dtype=np.result_type(q, qdot))
    Cp[..., 0] = -np.sum(rc.s * w2 * c, axis=-1)
    Cp[..., 1] = -np.sum(rc.s * w2 * s, axis=-1)
    sin_kj = s[..., :, None] * c[..., None, :] - c[..., :, None] * s[..., None, :]
    Cp[..., 2:5] = np.sum(rc.I * sin_kj * w2[..., None, :], axis=-1)
    return Cp @ L


def gravity_force(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """Gravity part of Q in eq. (1), -dV_g/dq with V_g = g (M z_A + sum_k s_k sin phi_k)."""
    c, _ = _trig(q)
    g = rc.params.g
    Qp = np.zeros(q.shape[:-1] + (6,), dtype=q.dtype)
    Qp[..., 1] = -rc.M * g
    Qp[..., 2:5] = -g * rc.s * c
    return Qp @ L


def spring_force(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """Spring part of Q: -k_B (th12 - alpha12) on th12, -k_C (th23 - alpha23) on th23."""
    p = rc.params
    Q = np.zeros(q.shape[:-1] + (6,), dtype=q.dtype)
    Q[..., 3] = -p.k_B * (q[..., 3] - p.alpha12)
    Q[..., 4] = -p.k_C * (q[..., 4] - p.alpha23)
    return Q


def generalized_force(rc: RodChain, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Q(q, qdot) of eq. (1): gravity, springs and the torques tau = (M_B, M_C, M_D)."""
    Q = gravity_force(rc, q) + spring_force(rc, q)
    return Q + np.concatenate([np.zeros_like(Q[..., :3]), tau], axis=-1)


def com(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, ...]:
    """(x_G, z_G, xdot_G, zdot_G) of the overall centre of mass G (eqs. 13, 18)."""
    c, s = _trig(q)
    w = np.cumsum(qdot[..., 2:5], axis=-1)
    x_G = q[..., 0] + np.sum(rc.s * c, axis=-1) / rc.M
    z_G = q[..., 1] + np.sum(rc.s * s, axis=-1) / rc.M
    xdot_G = qdot[..., 0] - np.sum(rc.s * w * s, axis=-1) / rc.M
    zdot_G = qdot[..., 1] + np.sum(rc.s * w * c, axis=-1) / rc.M
    return x_G, z_G, xdot_G, zdot_G


def Pi_A(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Angular momentum about A with absolute velocities (eq. 14), world y-component.

    A unit increase of th1 rotates the whole body about A by one radian about -y, so the
    momentum conjugate to th1, (H qdot)_th1, is the angular momentum about A along -y:
    Pi_A = [L_G + (r_G - r_A) x M v_G]_y = -(H qdot)_th1.
    """
    return -np.sum(mass_matrix(rc, q)[..., 2, :] * qdot, axis=-1)


def kinetic_energy(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """T = 1/2 qdot^T H(q) qdot."""
    return 0.5 * np.einsum("...i,...ij,...j->...", qdot, mass_matrix(rc, q), qdot)


def potential_energy(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """V = gravity (zero at z = 0) + the two spring potentials (Sec. 2.1)."""
    _, s = _trig(q)
    p = rc.params
    V_g = p.g * (rc.M * q[..., 1] + np.sum(rc.s * s, axis=-1))
    V_s = 0.5 * p.k_B * (q[..., 3] - p.alpha12) ** 2 + 0.5 * p.k_C * (q[..., 4] - p.alpha23) ** 2
    return V_g + V_s


def energy(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Total mechanical energy E = T + V (eqs. 15-16)."""
    return kinetic_energy(rc, q, qdot) + potential_energy(rc, q)


def joint_heights(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """Heights (z_B, z_C, z_D) of the ankle, knee and hip, shape (..., 3)."""
    _, s = _trig(q)
    p = rc.params
    lengths = np.array([p.l1, p.l2, p.l3])
    return q[..., 1, None] + np.cumsum(lengths * s, axis=-1)


def flight_acceleration(
    rc: RodChain, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """qddot = -H^{-1} (C - Q) of the flight field f_F (eq. 3)."""
    rhs = generalized_force(rc, q, tau) - coriolis(rc, q, qdot)
    return np.linalg.solve(mass_matrix(rc, q), rhs[..., None])[..., 0]


def stance_solution(
    rc: RodChain, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(qddot, lambda) of eq. (9) with the tiptoe pinned.

    With gamma_q = [I_2, 0] (eq. 10) and gammadot_q = 0 the second block row of (9) gives
    xddot_A = zddot_A = 0, the last four rows give the reduced field of f_G (eq. 3),
    qddot_red = -H_red^{-1} (C_red - Q_red), and the first two rows the contact force
    lambda = (Q - C)_A - H_(A,red) qddot_red.
    """
    H = mass_matrix(rc, q)
    rhs = generalized_force(rc, q, tau) - coriolis(rc, q, qdot)
    qddot_red = np.linalg.solve(H[..., 2:, 2:], rhs[..., 2:, None])[..., 0]
    lam = rhs[..., :2] - np.einsum("...ij,...j->...i", H[..., :2, 2:], qddot_red)
    qddot = np.concatenate([np.zeros_like(lam), qddot_red], axis=-1)
    return qddot, lam


def contact_force_kkt(
    rc: RodChain, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (9) literally, for one state: the (n+2) x (n+2) saddle-point system (for tests)."""
    H = mass_matrix(rc, q)
    K = np.block([[H, GAMMA_Q.T], [GAMMA_Q, np.zeros((2, 2))]])
    rhs = np.concatenate([generalized_force(rc, q, tau) - coriolis(rc, q, qdot), np.zeros(2)])
    sol = np.linalg.solve(K, rhs)
    return sol[:6], sol[6:]


def impact_projector(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """P_c = H^{-1} gamma_q^T (gamma_q H^{-1} gamma_q^T)^{-1} gamma_q (eq. 6)."""
    Hinv_Gt = np.linalg.solve(mass_matrix(rc, q), np.broadcast_to(GAMMA_Q.T, q.shape[:-1] + (6, 2)))
    return Hinv_Gt @ np.linalg.solve(GAMMA_Q @ Hinv_Gt, np.broadcast_to(GAMMA_Q, Hinv_Gt.shape[:-2] + (2, 6)))


def impact(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Post-impact velocities (I - P_c(q)) qdot of the jump function g_F2G (eq. 5)."""
    return qdot - np.einsum("...ij,...j->...i", impact_projector(rc, q), qdot)
