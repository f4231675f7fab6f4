"""The paper's monodromy: variational equations (26) and saltation matrices, composed as (27).

Everything is on the flow state X = [q, qdot, K_v, xi] of
:mod:`mjhop.analysis.maps.reference.hybrid` (xi: the speed loop's memory, sigma = xi at
lift-off); DP, the Jacobian of the lift-off map on x_hat = [q, qdot, K_v], is read off at the
end.

* Jacobians are exact: complex step (f(X + i h e_j) with h = 1e-30) through the closed-form
  dynamics and through :mod:`mjhop.control`'s torque laws, which accept complex scalars.
* The variational equation (26), Phidot = (grad f) Phi with Phi(0) = I, is linear with the
  coefficient grad f(X*(t)) known along the computed trajectory. It is integrated after the
  state, on the state's own DOP853 step grid, by 4-stage Gauss-Legendre collocation (order 8),
  with grad f at all collocation nodes of a phase from one vectorised complex-step evaluation.
* Saltation at an event h(X) = 0 with reset g, fields f^- before and f^+ after (e.g. [3, 16]):
  S = Dg + (f^+(g(X)) - Dg f^-(X)) grad h^T / (grad h . f^-). At touchdown h = z_A and g is the
  impact (5): Dg includes d/dq of (I - P_c(q)) qdot, since H, hence P_c, depends on the angles.
  At lift-off h = lambda_z of eq. (9) and g is (8), (22): K_v+ = K_v - P_sigma xi, xi+ = 0.
* eq. (27): Phi_hat = S_G2F Phi_G S_F2G Phi_F, the fixed-period monodromy (the flow direction
  has multiplier 1). DP replaces the last factor by its projection onto the lift-off section,
  Dg (I - f^- grad h^T / (grad h . f^-)): the perturbed stride ends on the section, not at the
  nominal time, and the flow direction gets multiplier 0. The same projected factor gives
  grad sigma (the xi row before the reset), hence dDP/dP_sigma = -e_Kv grad sigma^T.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mjhop.analysis.maps.poincare import K_V, StrideInfo
from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.analysis.maps.reference.hybrid import (
    N_X,
    XI,
    Field,
    Fields,
    PhaseSolution,
    liftoff_reset,
    stride,
)
from mjhop.params import N_HAT

if TYPE_CHECKING:
    from mjhop.analysis.maps.reference.model import ReferenceMap

#: Complex-step size: f(x + i h) = f(x) + i h f'(x) + O(h^2), with no subtraction error.
H_CS = 1e-30


def _gauss_legendre(s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes c, coefficients a_ij = int_0^{c_i} l_j and weights b of the s-stage Gauss method."""
    x, w = np.polynomial.legendre.leggauss(s)
    c, b = (x + 1) / 2, w / 2
    a = np.empty((s, s))
    for j in range(s):
        others = np.delete(c, j)
        l_j = np.polynomial.Polynomial.fromroots(others) / np.prod(c[j] - others)
        a[:, j] = l_j.integ()(c)
    return c, a, b


GAUSS_C, GAUSS_A, GAUSS_B = _gauss_legendre(4)


def jacobians(f: Field, X: np.ndarray) -> np.ndarray:
    """grad f at the states X (..., 14) by complex step, shape (..., 14, 14).

    Parameters
    ----------
    f
        A batched vector field (:data:`~mjhop.analysis.maps.reference.hybrid.Field`) that
        accepts complex states.
    X
        The states, shape (..., 14).

    Returns
    -------
    numpy.ndarray
        d f_i / d X_j at each state, shape (..., 14, 14).
    """
    Xs = np.asarray(X, dtype=float).reshape(-1, N_X)
    batch = Xs[:, None, :] + 1j * H_CS * np.eye(N_X)
    Fi = f(batch.reshape(-1, N_X)).imag.reshape(-1, N_X, N_X) / H_CS
    return np.swapaxes(Fi, -1, -2).reshape(np.shape(X)[:-1] + (N_X, N_X))


def gradient(h: Field, X: np.ndarray) -> np.ndarray:
    """grad h of a scalar function h (batched like the fields) at one state, by complex step.

    Parameters
    ----------
    h
        The scalar function, batched: (N, 14) -> (N,), complex states accepted.
    X
        The state, shape (14,).

    Returns
    -------
    numpy.ndarray
        d h / d X, shape (14,).
    """
    return np.asarray(h(X + 1j * H_CS * np.eye(N_X))).imag / H_CS


def fundamental_matrix(phase: PhaseSolution, f: Field, substeps: int = 1) -> np.ndarray:
    """Phi(t_end) of eq. (26) along a computed phase, Phi(0) = I.

    One Gauss-Legendre step per DOP853 step of the state (split into ``substeps``): with the
    stage values Y_i = Phi_k + h sum_j a_ij A_j Y_j, A_j = grad f(X*(t_k + c_j h)), the step
    propagator is R_k = I + h sum_i b_i A_i Y_i(Phi_k = I).

    Parameters
    ----------
    phase
        The computed phase, integrated with dense output.
    f
        The phase's vector field (:data:`~mjhop.analysis.maps.reference.hybrid.Field`).
    substeps
        Gauss-Legendre steps per DOP853 step.

    Returns
    -------
    numpy.ndarray
        Phi at the phase's end, 14 x 14.

    Raises
    ------
    ValueError
        If the phase has no dense output.
    """
    if phase.dense is None:
        raise ValueError("the phase was integrated without dense output")
    grid = np.linspace(phase.t[:-1], phase.t[1:], substeps + 1).T.reshape(-1, substeps + 1)
    t0, h = grid[:, :-1].ravel(), np.diff(grid, axis=1).ravel()
    nodes = t0[:, None] + h[:, None] * GAUSS_C
    A = jacobians(f, phase.dense(nodes.ravel()).T).reshape(len(h), len(GAUSS_C), N_X, N_X)
    s, n = len(GAUSS_C), N_X
    blocks = -h[:, None, None, None, None] * GAUSS_A[None, :, :, None, None] * A[:, None]
    blocks = blocks + np.eye(s)[None, :, :, None, None] * np.eye(n)
    stages = np.linalg.solve(
        blocks.transpose(0, 1, 3, 2, 4).reshape(-1, s * n, s * n),
        np.tile(np.eye(n), (s, 1)),
    ).reshape(-1, s, n, n)
    R = np.eye(n) + np.sum((h[:, None] * GAUSS_B)[:, :, None, None] * (A @ stages), axis=1)
    Phi = np.eye(n)
    for R_k in R:
        Phi = R_k @ Phi
    return Phi


def _complex_step_columns(g: Field, X: np.ndarray) -> np.ndarray:
    """Dg of a single-state map g by complex step, one column at a time."""
    return np.column_stack([g(X + 1j * H_CS * e).imag / H_CS for e in np.eye(len(X))])


def impact_map(fields: Fields, X: np.ndarray) -> np.ndarray:
    """g_F2G of eqs. (5), (21) on X = [q, qdot, K_v, xi] (real or complex).

    Parameters
    ----------
    fields
        The model's vector fields (its rod chain).
    X
        The state just before the impact, shape (14,).

    Returns
    -------
    numpy.ndarray
        X with qdot replaced by the post-impact velocities, shape (14,).
    """
    return np.concatenate([X[:6], dy.impact(fields.rc, X[:6], X[6:12]), X[12:]])


def _saltation(
    Dg: np.ndarray, f_minus: np.ndarray, f_plus: np.ndarray, grad_h: np.ndarray
) -> np.ndarray:
    """S = Dg + (f^+ - Dg f^-) grad h^T / (grad h . f^-)."""
    return Dg + np.outer(f_plus - Dg @ f_minus, grad_h) / (grad_h @ f_minus)


def saltation_F2G(fields: Fields, X: np.ndarray) -> np.ndarray:
    """S_F2G at the touchdown state X (just before the impact): h = z_A, g = eq. (5).

    Parameters
    ----------
    fields
        The model's vector fields.
    X
        The touchdown state, shape (14,).

    Returns
    -------
    numpy.ndarray
        The saltation matrix, 14 x 14.
    """
    Dg = _complex_step_columns(lambda Y: impact_map(fields, Y), X)
    grad_h = np.eye(N_X)[1]
    return _saltation(Dg, fields.flight(X), fields.stance(impact_map(fields, X)), grad_h)


@dataclass(frozen=True)
class LiftoffJump:
    """What the G2F transition contributes at the lift-off state X (xi = sigma, eq. 7-8, 22).

    Attributes
    ----------
    Dg
        The Jacobian of the jump (8), (22), 14 x 14.
    f_minus
        The stance field at X, shape (14,).
    f_plus
        The flight field after the jump, shape (14,).
    grad_h
        The gradient of the guard lambda_z at X, shape (14,).
    """

    Dg: np.ndarray
    f_minus: np.ndarray
    f_plus: np.ndarray
    grad_h: np.ndarray

    @classmethod
    def at(cls, fields: Fields, X: np.ndarray) -> LiftoffJump:
        """The jump at a lift-off state.

        Parameters
        ----------
        fields
            The model's vector fields.
        X
            The state at the end of the stance, before the reset (xi = sigma), shape (14,).

        Returns
        -------
        LiftoffJump
            Dg, f^-, f^+ and grad h there.
        """
        Dg = np.eye(N_X)
        Dg[K_V, XI] = -fields.gains.P_sigma
        Dg[XI, XI] = 0.0
        grad_h = gradient(lambda Y: fields.contact_force(Y)[..., 1], X)
        return cls(Dg, fields.stance(X), fields.flight(liftoff_reset(fields.gains, X)), grad_h)

    @property
    def saltation(self) -> np.ndarray:
        """S_G2F of eq. (27): the fixed-period jump (flow direction kept)."""
        return _saltation(self.Dg, self.f_minus, self.f_plus, self.grad_h)

    @property
    def onto_section(self) -> np.ndarray:
        """I - f^- grad h^T / (grad h . f^-): a perturbation carried to the lift-off section."""
        return np.eye(N_X) - np.outer(self.f_minus, self.grad_h) / (self.grad_h @ self.f_minus)


@dataclass(frozen=True)
class Linearization:
    """One stride and its Jacobians (eqs. 26-27).

    Attributes
    ----------
    x_next
        The next lift-off state, shape (13,).
    info
        The stride.
    DP
        Jacobian of the lift-off map on x_hat (13 x 13).
    grad_sigma
        d sigma / d x_hat (13), so dDP/dP_sigma = -e_Kv grad_sigma^T.
    Phi_27
        Eq. (27) as printed, on X (14 x 14).
    """

    x_next: np.ndarray
    info: StrideInfo
    DP: np.ndarray
    grad_sigma: np.ndarray
    Phi_27: np.ndarray


def linearize(model: ReferenceMap, x_hat: np.ndarray, substeps: int = 1) -> Linearization:
    """The stride from x_hat with DP by variational equations and saltation matrices.

    Parameters
    ----------
    model
        The reference map (its fields and tolerances).
    x_hat
        The lift-off state, shape (13,).
    substeps
        Gauss-Legendre steps per DOP853 step (:func:`fundamental_matrix`).

    Returns
    -------
    Linearization
        The stride, DP, grad sigma and eq. (27)'s monodromy.

    Raises
    ------
    StrideError
        If the stride cannot be completed.
    """
    fields = model.fields
    rec = stride(fields, x_hat, model.tol, dense=True)
    Phi_F = fundamental_matrix(rec.flight, fields.flight, substeps)
    S_F2G = saltation_F2G(fields, rec.flight.X_end)
    Phi_G = fundamental_matrix(rec.stance, fields.stance, substeps)
    jump = LiftoffJump.at(fields, rec.stance.X_end)
    before = Phi_G @ S_F2G @ Phi_F
    on_section = jump.onto_section @ before[:, :N_HAT]
    return Linearization(
        x_next=rec.x_next,
        info=rec.info,
        DP=(jump.Dg @ on_section)[:N_HAT],
        grad_sigma=on_section[XI],
        Phi_27=jump.saltation @ before,
    )
