"""Closed-form multibody dynamics of the planar hopper (eq. 1, Sec. 2.1-2.2), without MuJoCo.

The chain: rods 1 (foot), 2 (shank), 3 (thigh) from the tiptoe A, and the reaction wheel, a
point mass m_r at the hip D with inertia J_r about D. With the absolute angles
phi1 = th1, phi2 = phi1 + th12, phi3 = phi2 + th23, phi_r = phi3 + th_r and
e_k = (cos phi_k, sin phi_k), every material point is r = r_A + sum_k a_k e_k, so the kinetic
energy needs only

* the total mass M;
* the first moments S_k = sum_b m_b a_bk (S_1 = m1 c1 + (m2 + m3 + m_r) l1, ...), so that
  M (r_G - r_A) = sum_k S_k e_k;
* the second moments I_kj = sum_b m_b a_bk a_bj, the rods' inertias J_k about their centres
  of mass, and J_r.

In the absolute coordinates p = [x_A, z_A, phi1, phi2, phi3, phi_r] = L q the mass matrix is
H_p = [[M I_2, B], [B^T, K]] (+ J_r for phi_r) with the columns B_k = S_k (-sin phi_k, cos phi_k)
and K_kj = I_kj cos(phi_k - phi_j) + J_k delta_kj; the centrifugal terms are
C_A = -sum_k S_k phidot_k^2 e_k and C_k = sum_j I_kj sin(phi_k - phi_j) phidot_j^2. Since L is
constant, eq. (1) in q is H = L^T H_p L, C = L^T C_p, Q = L^T Q_p.

Two forms of the same closed-form terms:

* elementwise ("scalar") functions on :class:`Pose`: every argument is a float, a complex or an
  array of them, evaluated with plain arithmetic, so one code serves the fast scalar vector field
  and its vectorised complex-step Jacobian (the flight and stance accelerations use the block
  structure of H_p: a 3 x 3 Schur complement in flight, K itself in stance);
* matrix functions (:func:`mass_matrix`, :func:`coriolis`, :func:`generalized_force`,
  :func:`impact_projector`, :func:`contact_force_kkt`) that assemble eq. (1) literally for one
  state, for the impact (5)-(6) and for the checks against MuJoCo.

Sign of the contact force: H qddot + gamma_q^T lambda = Q - C (eq. 9), so the ground pushes the
tiptoe with -lambda and lambda_z < 0 while it presses (eq. 7).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from mjhop.params import HopperParams

#: A float, a complex, or an array of either: the elementwise functions accept all three.
Scalar = Any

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
    """The mass geometry of the hopper: M, S_k, I_kj, J_k and the parameters (eq. 1).

    Attributes
    ----------
    params
        The mechanical parameters.
    M
        The total mass (kg).
    S
        The first moments S_1, S_2, S_3 (kg m).
    I
        The second moments I_kj, 3 x 3 (kg m^2).
    J
        The rods' inertias J_1, J_2, J_3 about their centres of mass (kg m^2).
    """

    params: HopperParams
    M: float
    S: tuple[float, float, float]
    I: tuple[tuple[float, float, float], ...]
    J: tuple[float, float, float]

    @classmethod
    def from_params(cls, p: HopperParams) -> RodChain:
        """Moments of the rod chain plus wheel from the segment data of Sec. 2.1.

        Parameters
        ----------
        p
            The mechanical parameters (masses, lengths, centres of mass, inertias).

        Returns
        -------
        RodChain
            M, S_k, I_kj and J_k of ``p``.
        """
        masses = np.array([p.m1, p.m2, p.m3, p.m_r])
        # a[b, k]: lever of body b (foot, shank, thigh, wheel) along e_k.
        a = np.array([[p.c1, 0.0, 0.0], [p.l1, p.c2, 0.0], [p.l1, p.l2, p.c3], [p.l1, p.l2, p.l3]])
        S = masses @ a
        I = a.T @ (masses[:, None] * a)
        return cls(
            params=p,
            M=float(masses.sum()),
            S=(float(S[0]), float(S[1]), float(S[2])),
            I=tuple((float(r[0]), float(r[1]), float(r[2])) for r in I),
            J=(p.J1, p.J2, p.J3),
        )


def _math(x: Scalar) -> ModuleType:
    """The module whose cos/sin fit x: numpy for arrays, cmath for complex, else math."""
    if isinstance(x, np.ndarray):
        return np
    return cmath if isinstance(x, complex) else math


@dataclass(frozen=True)
class Pose:
    """What depends on the configuration only: c_k, s_k = cos, sin phi_k, B_k and K (H_p).

    Attributes
    ----------
    c, s
        cos phi_k and sin phi_k of the three segments.
    Bx, Bz
        The columns B_k = S_k (-sin phi_k, cos phi_k) of H_p, by component.
    K
        K_kj = I_kj cos(phi_k - phi_j) + J_k delta_kj, 3 x 3.
    """

    c: tuple[Scalar, Scalar, Scalar]
    s: tuple[Scalar, Scalar, Scalar]
    Bx: tuple[Scalar, Scalar, Scalar]
    Bz: tuple[Scalar, Scalar, Scalar]
    K: tuple[tuple[Scalar, Scalar, Scalar], ...]


def pose(rc: RodChain, q: Sequence[Scalar]) -> Pose:
    """The configuration-dependent blocks of H_p at q = [x_A, z_A, th1, th12, th23, th_r].

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad).

    Returns
    -------
    Pose
        c_k, s_k, B_k and K at q.
    """
    phi1 = q[2]
    phi2 = phi1 + q[3]
    phi3 = phi2 + q[4]
    m = _math(phi3)
    c = (m.cos(phi1), m.cos(phi2), m.cos(phi3))
    s = (m.sin(phi1), m.sin(phi2), m.sin(phi3))
    S, I, J = rc.S, rc.I, rc.J
    c12, c13, c23 = c[0] * c[1] + s[0] * s[1], c[0] * c[2] + s[0] * s[2], c[1] * c[2] + s[1] * s[2]
    K12, K13, K23 = I[0][1] * c12, I[0][2] * c13, I[1][2] * c23
    K = ((I[0][0] + J[0], K12, K13), (K12, I[1][1] + J[1], K23), (K13, K23, I[2][2] + J[2]))
    Bx = (-S[0] * s[0], -S[1] * s[1], -S[2] * s[2])
    Bz = (S[0] * c[0], S[1] * c[1], S[2] * c[2])
    return Pose(c, s, Bx, Bz, K)


def segment_rates(qdot: Sequence[Scalar]) -> tuple[Scalar, Scalar, Scalar, Scalar]:
    """Absolute angular rates (phidot_1, phidot_2, phidot_3, phidot_r) = L qdot.

    Parameters
    ----------
    qdot
        The rates of q = [x_A, z_A, th1, th12, th23, th_r] (m/s, rad/s).

    Returns
    -------
    tuple
        phidot_1, phidot_2, phidot_3, phidot_r (rad/s).
    """
    w1 = qdot[2]
    w2 = w1 + qdot[3]
    w3 = w2 + qdot[4]
    return w1, w2, w3, w3 + qdot[5]


def com(rc: RodChain, P: Pose, q: Sequence[Scalar], qdot: Sequence[Scalar]) -> tuple[Scalar, ...]:
    """(x_G, z_G, xdot_G, zdot_G) of the overall centre of mass G (eqs. 13, 18).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    P
        :func:`pose` at q.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad).
    qdot
        Its rates (m/s, rad/s).

    Returns
    -------
    tuple
        x_G, z_G (m), xdot_G, zdot_G (m/s).
    """
    w = segment_rates(qdot)
    S, M = rc.S, rc.M
    x_G = q[0] + (S[0] * P.c[0] + S[1] * P.c[1] + S[2] * P.c[2]) / M
    z_G = q[1] + (S[0] * P.s[0] + S[1] * P.s[1] + S[2] * P.s[2]) / M
    xdot_G = qdot[0] + (P.Bx[0] * w[0] + P.Bx[1] * w[1] + P.Bx[2] * w[2]) / M
    zdot_G = qdot[1] + (P.Bz[0] * w[0] + P.Bz[1] * w[1] + P.Bz[2] * w[2]) / M
    return x_G, z_G, xdot_G, zdot_G


def _angular_momenta(rc: RodChain, P: Pose, qdot: Sequence[Scalar]) -> list[Scalar]:
    """(H_p pdot)_k for the three segment angles: the momenta conjugate to phi_k."""
    w = segment_rates(qdot)
    return [
        P.Bx[k] * qdot[0]
        + P.Bz[k] * qdot[1]
        + P.K[k][0] * w[0]
        + P.K[k][1] * w[1]
        + P.K[k][2] * w[2]
        for k in range(3)
    ]


def Pi_A(rc: RodChain, P: Pose, qdot: Sequence[Scalar]) -> Scalar:
    """Angular momentum about A with absolute velocities (eq. 14), world y-component.

    A unit increase of th1 turns the whole body about A by one radian about -y, so the momentum
    conjugate to th1 is the angular momentum about A along -y:
    Pi_A = [L_G + (r_G - r_A) x M v_G]_y = -(H qdot)_th1 = -(sum_k (H_p pdot)_k + J_r phidot_r).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    P
        :func:`pose` at q.
    qdot
        The rates of q (m/s, rad/s).

    Returns
    -------
    Scalar
        Pi_A (kg m^2/s).
    """
    h = _angular_momenta(rc, P, qdot)
    return -(h[0] + h[1] + h[2] + rc.params.J_r * segment_rates(qdot)[3])


def energy(rc: RodChain, P: Pose, q: Sequence[Scalar], qdot: Sequence[Scalar]) -> Scalar:
    """E = 1/2 qdot^T H qdot + gravity (zero at z = 0) + the two spring potentials.

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    P
        :func:`pose` at q.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad).
    qdot
        Its rates (m/s, rad/s).

    Returns
    -------
    Scalar
        The energy E (J).
    """
    p = rc.params
    w = segment_rates(qdot)
    h = _angular_momenta(rc, P, qdot)
    translation = 0.5 * rc.M * (qdot[0] * qdot[0] + qdot[1] * qdot[1])
    coupling = 0.5 * sum(w[k] * (P.Bx[k] * qdot[0] + P.Bz[k] * qdot[1]) for k in range(3))
    T = translation + coupling + 0.5 * sum(w[k] * h[k] for k in range(3))
    T = T + 0.5 * p.J_r * w[3] * w[3]
    V_g = p.g * (rc.M * q[1] + rc.S[0] * P.s[0] + rc.S[1] * P.s[1] + rc.S[2] * P.s[2])
    d12, d23 = q[3] - p.alpha12, q[4] - p.alpha23
    return T + V_g + 0.5 * p.k_B * d12 * d12 + 0.5 * p.k_C * d23 * d23


def joint_heights(rc: RodChain, P: Pose, q: Sequence[Scalar]) -> tuple[Scalar, Scalar, Scalar]:
    """Heights (z_B, z_C, z_D) of the ankle, knee and hip.

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    P
        :func:`pose` at q.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad).

    Returns
    -------
    tuple
        z_B, z_C, z_D (m).
    """
    p = rc.params
    z_B = q[1] + p.l1 * P.s[0]
    z_C = z_B + p.l2 * P.s[1]
    return z_B, z_C, z_C + p.l3 * P.s[2]


def _joint_torques(rc: RodChain, q: Sequence[Scalar], tau: Sequence[Scalar]) -> tuple[Scalar, ...]:
    """Spring + control torques on the relative joints th12, th23, th_r (Sec. 2.1)."""
    p = rc.params
    t12 = -p.k_B * (q[3] - p.alpha12) + tau[0]
    t23 = -p.k_C * (q[4] - p.alpha23) + tau[1]
    return t12, t23, tau[2]


def net_force_p(
    rc: RodChain, P: Pose, q: Sequence[Scalar], qdot: Sequence[Scalar], tau: Sequence[Scalar]
) -> list[Scalar]:
    """(Q - C) in the absolute coordinates p: L^{-T} (Q - C), six entries (eq. 1).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    P
        :func:`pose` at q.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad).
    qdot
        Its rates (m/s, rad/s).
    tau
        The control torques (M_B, M_C, M_D) (N m).

    Returns
    -------
    list
        The six entries of L^{-T} (Q - C) (N, N m).
    """
    S, I, g = rc.S, rc.I, rc.params.g
    c, s = P.c, P.s
    w = segment_rates(qdot)
    w2 = (w[0] * w[0], w[1] * w[1], w[2] * w[2])
    t12, t23, t_r = _joint_torques(rc, q, tau)
    joint = (-t12, t12 - t23, t23 - t_r)
    # sin(phi_k - phi_j) I_kj for the three pairs: C_k = sum_j I_kj sin(phi_k - phi_j) w_j^2.
    s12 = I[0][1] * (s[0] * c[1] - c[0] * s[1])
    s13 = I[0][2] * (s[0] * c[2] - c[0] * s[2])
    s23 = I[1][2] * (s[1] * c[2] - c[1] * s[2])
    C = (s12 * w2[1] + s13 * w2[2], -s12 * w2[0] + s23 * w2[2], -s13 * w2[0] - s23 * w2[1])
    F = [
        S[0] * w2[0] * c[0] + S[1] * w2[1] * c[1] + S[2] * w2[2] * c[2],
        S[0] * w2[0] * s[0] + S[1] * w2[1] * s[1] + S[2] * w2[2] * s[2] - rc.M * g,
    ]
    F += [joint[k] - g * S[k] * c[k] - C[k] for k in range(3)]
    F.append(t_r)
    return F


def _solve_sym3(G: Sequence[Sequence[Scalar]], b: Sequence[Scalar]) -> tuple[Scalar, ...]:
    """Solve the symmetric positive definite 3 x 3 system G a = b by LDL^T."""
    d1 = G[0][0]
    l21, l31 = G[1][0] / d1, G[2][0] / d1
    d2 = G[1][1] - l21 * G[1][0]
    l32 = (G[2][1] - l31 * G[1][0]) / d2
    d3 = G[2][2] - l31 * G[2][0] - l32 * l32 * d2
    y2 = b[1] - l21 * b[0]
    y3 = b[2] - l31 * b[0] - l32 * y2
    a3 = y3 / d3
    a2 = y2 / d2 - l32 * a3
    a1 = b[0] / d1 - l21 * a2 - l31 * a3
    return a1, a2, a3


def _to_q(pddot: Sequence[Scalar]) -> list[Scalar]:
    """qddot = L^{-1} pddot."""
    xA, zA, a1, a2, a3, ar = pddot
    return [xA, zA, a1, a2 - a1, a3 - a2, ar - a3]


def flight_qddot(
    rc: RodChain, P: Pose, q: Sequence[Scalar], qdot: Sequence[Scalar], tau: Sequence[Scalar]
) -> list[Scalar]:
    """qddot = -H^{-1} (C - Q) of the flight field f_F (eq. 3), by the Schur complement of M I_2.

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    P
        :func:`pose` at q.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad).
    qdot
        Its rates (m/s, rad/s).
    tau
        The control torques (M_B, M_C, M_D) (N m).

    Returns
    -------
    list
        qddot, six entries (m/s^2, rad/s^2).
    """
    F = net_force_p(rc, P, q, qdot, tau)
    M = rc.M
    G = [
        [P.K[k][j] - (P.Bx[k] * P.Bx[j] + P.Bz[k] * P.Bz[j]) / M for j in range(3)]
        for k in range(3)
    ]
    b = [F[2 + k] - (P.Bx[k] * F[0] + P.Bz[k] * F[1]) / M for k in range(3)]
    a = _solve_sym3(G, b)
    xdd = (F[0] - P.Bx[0] * a[0] - P.Bx[1] * a[1] - P.Bx[2] * a[2]) / M
    zdd = (F[1] - P.Bz[0] * a[0] - P.Bz[1] * a[1] - P.Bz[2] * a[2]) / M
    return _to_q([xdd, zdd, a[0], a[1], a[2], F[5] / rc.params.J_r])


def stance_qddot(
    rc: RodChain, P: Pose, q: Sequence[Scalar], qdot: Sequence[Scalar], tau: Sequence[Scalar]
) -> tuple[list[Scalar], tuple[Scalar, Scalar]]:
    """(qddot, lambda) of eq. (9) with the tiptoe pinned.

    With gamma_q = [I_2, 0] (eq. 10) and gammadot_q = 0, the second block row of (9) gives
    xddot_A = zddot_A = 0; the angle rows give the reduced field of f_G (eq. 3),
    H_red qddot_red = Q_red - C_red (in p: K phiddot = (Q - C)_phi); the first two rows give
    the contact force lambda = (Q - C)_A - B phiddot.

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    P
        :func:`pose` at q.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad).
    qdot
        Its rates (m/s, rad/s).
    tau
        The control torques (M_B, M_C, M_D) (N m).

    Returns
    -------
    tuple
        qddot, six entries (the first two zero), and lambda = (lambda_x, lambda_z) (N).
    """
    F = net_force_p(rc, P, q, qdot, tau)
    a = _solve_sym3(P.K, F[2:5])
    lam_x = F[0] - P.Bx[0] * a[0] - P.Bx[1] * a[1] - P.Bx[2] * a[2]
    lam_z = F[1] - P.Bz[0] * a[0] - P.Bz[1] * a[1] - P.Bz[2] * a[2]
    zero = 0.0 * a[0]
    return _to_q([zero, zero, a[0], a[1], a[2], F[5] / rc.params.J_r]), (lam_x, lam_z)


# ----------------------------------------------------------------- eq. (1) as matrices


def mass_matrix(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """H(q) of eq. (1) for one state, 6 x 6 (real or complex q).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,), real or complex.

    Returns
    -------
    numpy.ndarray
        H, 6 x 6, of q's dtype.
    """
    P = pose(rc, list(q))
    Hp = np.zeros((6, 6), dtype=q.dtype)
    Hp[0, 0] = Hp[1, 1] = rc.M
    Hp[0, 2:5] = Hp[2:5, 0] = P.Bx
    Hp[1, 2:5] = Hp[2:5, 1] = P.Bz
    Hp[2:5, 2:5] = P.K
    Hp[5, 5] = rc.params.J_r
    return L.T @ Hp @ L


def _to_generalized(Fp: Sequence[Scalar]) -> np.ndarray:
    """L^T F_p: a force in the coordinates p as a generalized force in q."""
    return np.asarray(Fp) @ L


def coriolis(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """C(q, qdot) of eq. (1): the centrifugal terms of the rotating segments.

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).
    qdot
        Its rates (m/s, rad/s), shape (6,).

    Returns
    -------
    numpy.ndarray
        C, shape (6,).
    """
    zeros = np.zeros(3)
    return generalized_force(rc, q, zeros) - _to_generalized(
        net_force_p(rc, pose(rc, list(q)), list(q), list(qdot), list(zeros))
    )


def generalized_force(rc: RodChain, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Q(q, qdot) of eq. (1): gravity, springs and the torques tau = (M_B, M_C, M_D).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).
    tau
        The control torques (M_B, M_C, M_D) (N m), shape (3,).

    Returns
    -------
    numpy.ndarray
        Q, shape (6,).
    """
    Q = gravity_force(rc, q) + spring_force(rc, q)
    Q[3:] += tau
    return Q


def gravity_force(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """Gravity part of Q, -dV_g/dq with V_g = g (M z_A + sum_k S_k sin phi_k).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).

    Returns
    -------
    numpy.ndarray
        -dV_g/dq, shape (6,).
    """
    c = pose(rc, list(q)).c
    g = rc.params.g
    return _to_generalized([0.0, -rc.M * g] + [-g * rc.S[k] * c[k] for k in range(3)] + [0.0])


def spring_force(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """Spring part of Q: -k_B (th12 - alpha12) on th12, -k_C (th23 - alpha23) on th23.

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).

    Returns
    -------
    numpy.ndarray
        The spring torques in q's coordinates, shape (6,).
    """
    t12, t23, _ = _joint_torques(rc, list(q), (0.0, 0.0, 0.0))
    return np.array([0.0, 0.0, 0.0, t12, t23, 0.0], dtype=np.result_type(q, float))


def contact_force_kkt(
    rc: RodChain, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(qddot, lambda) from eq. (9) literally: the (n + 2) x (n + 2) saddle-point system.

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).
    qdot
        Its rates (m/s, rad/s), shape (6,).
    tau
        The control torques (M_B, M_C, M_D) (N m), shape (3,).

    Returns
    -------
    tuple[numpy.ndarray, numpy.ndarray]
        qddot, shape (6,), and lambda = (lambda_x, lambda_z) (N).
    """
    K = np.block([[mass_matrix(rc, q), GAMMA_Q.T], [GAMMA_Q, np.zeros((2, 2))]])
    rhs = np.concatenate([generalized_force(rc, q, tau) - coriolis(rc, q, qdot), np.zeros(2)])
    sol = np.linalg.solve(K, rhs)
    return sol[:6], sol[6:]


def impact_projector(rc: RodChain, q: np.ndarray) -> np.ndarray:
    """P_c = H^{-1} gamma_q^T (gamma_q H^{-1} gamma_q^T)^{-1} gamma_q (eq. 6).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).

    Returns
    -------
    numpy.ndarray
        P_c, 6 x 6.
    """
    Hinv_Gt = np.linalg.solve(mass_matrix(rc, q), GAMMA_Q.T)
    return Hinv_Gt @ np.linalg.solve(GAMMA_Q @ Hinv_Gt, GAMMA_Q)


def impact(rc: RodChain, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Post-impact velocities (I - P_c(q)) qdot of the jump function g_F2G (eq. 5).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).
    qdot
        The pre-impact rates (m/s, rad/s), shape (6,).

    Returns
    -------
    numpy.ndarray
        The post-impact qdot, shape (6,).
    """
    return qdot - impact_projector(rc, q) @ qdot


def hip_impulse(rc: RodChain, q: np.ndarray, p_x: float) -> np.ndarray:
    """The jump of qdot by a horizontal impulse p_x (N s) on the upper body at the hip D:
    H dqdot = J_D^T p_x, with J_D = d x_D / d q (eq. 1's free chain: flight).

    Parameters
    ----------
    rc
        The hopper's mass geometry.
    q
        [x_A, z_A, th1, th12, th23, th_r] (m, rad), shape (6,).
    p_x
        The impulse (N s).

    Returns
    -------
    numpy.ndarray
        dqdot, shape (6,).
    """
    P = pose(rc, list(q))
    p = rc.params
    dxD_dp = np.array([1.0, 0.0, -p.l1 * P.s[0], -p.l2 * P.s[1], -p.l3 * P.s[2], 0.0])
    return np.linalg.solve(mass_matrix(rc, q), (dxD_dp @ L) * p_x)
