"""A stride-feedback gain robust to both models: the minimax of their closed loops' spectral radii.

The design of :mod:`mjhop.analysis.design.feedback` by LQR on MuJoCo's own linearisation puts
weight on the tiptoe's lift-off coordinates z_A, xdot_A, zdot_A, which the rigid reference model
holds at zero (eqs. 5-6): its closed loop there is not the reference's (issue 24). This design
uses both linearisations at the node v_d,

    (A_mj, B_mj): MuJoCo, central finite differences of the lift-off map (13 coordinates),
    (A_ref, B_ref): the reference model, saltation A (eqs. 26-27), FD in the gains,

restricts K to the coordinates both models share, :data:`SHARED_COORDS` (the nine coordinates
along the lift-off section other than the cyclic x_A: the four angles, their rates and K_v),
and minimises the worse of the two closed loops' spectral radii over the analysed coordinates
(x_A excluded, as :func:`mjhop.analysis.floquet.multipliers.analyse` does)::

    min_K  max(rho(A_mj - B_mj K), rho(A_ref - B_ref K))
    s.t.   |rho(A_mj - B_mj K) - rho(A_ref - B_ref K)| <= delta,
           max_i sum_j |K_s[i, j]| dev_j <= k_max,

K_s = S^-1 K the gain in scaled inputs (S = diag of the inputs' scales) and dev the typical
deviations (the LQR design's bound). The worst nontrivial abs(mu) of a closed loop is its
spectral radius over the analysed coordinates: the four smallest multipliers, the structural
ones, are never the largest.

The problem is nonsmooth (rho is the largest of several abs(mu_i), and the bound a sum of
absolute values). It is solved by continuation on a smooth surrogate: the log-sum-exp of the
abs(mu_i) of both closed loops at a temperature tau,

    phi_tau(K) = tau log sum_{loops, i} exp(abs(mu_i) / tau)  >=  max(rho_mj, rho_ref),

plus quadratic penalties w_gap relu(abs(rho_mj,tau - rho_ref,tau) - delta_aim)^2 and
w_bound relu(bound_eps(K) - k_max)^2 (bound_eps with sqrt(K^2 + eps^2) for abs), minimised by
L-BFGS with the exact gradient: for M = A - B K with right and left eigenvectors r_i, l_i,

    d mu_i / d K = -(B^T conj(l_i)) r_i^T / (l_i^H r_i),
    d abs(mu_i) = Re(conj(mu_i) d mu_i) / abs(mu_i),

at decreasing tau, from several starts (LQR on each model and on their average, restricted to
:data:`SHARED_COORDS`, and a neighbour node's result). Each start's result is judged by the
true objective: feasible (the gap and the bound hold) before infeasible, then the lower
max(rho_mj, rho_ref).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from mjhop.analysis.floquet.multipliers import ANALYSED_COORDS
from mjhop.analysis.maps.poincare import SECTION_COORDS, X_A

#: The coordinates both models share: along the lift-off section, without the cyclic x_A.
SHARED_COORDS = tuple(j for j in SECTION_COORDS if j != X_A)


@dataclass(frozen=True)
class Problem:
    """The minimax problem at one node: both open loops, the inputs' scales, the bound.

    Attributes
    ----------
    A
        The open-loop Jacobians (MuJoCo's, the reference's), each 13 x 13.
    B
        dP/du of each model, each 13 x len(inputs).
    scale
        The inputs' scales (K = diag(scale) K_s).
    dev
        The typical deviation of each of the 13 coordinates (the bound's weights).
    k_max
        The bound on max_i sum_j abs(K_s[i, j]) dev_j.
    delta
        The largest allowed abs(rho_mj - rho_ref).
    """

    A: tuple[np.ndarray, np.ndarray]
    B: tuple[np.ndarray, np.ndarray]
    scale: np.ndarray
    dev: np.ndarray
    k_max: float
    delta: float = 0.02


@dataclass(frozen=True)
class Options:
    """The continuation: temperatures, penalty weights, the gap aimed at, L-BFGS iterations.

    Parameters
    ----------
    taus
        The surrogate's temperatures, decreasing.
    w_gap
        The weight of the gap's penalty.
    w_bound
        The weight of the bound's penalty.
    aim
        The gap the penalty starts at, as a fraction of delta (a margin for the measurement).
    eps
        The smoothing of abs in the bound (scaled-gain units).
    maxiter
        L-BFGS iterations per temperature.
    """

    taus: tuple[float, ...] = (0.05, 0.02, 0.01, 0.005, 0.0025)
    w_gap: float = 1e3
    w_bound: float = 1e2
    aim: float = 0.5
    eps: float = 1e-3
    maxiter: int = 300


@dataclass(frozen=True)
class Result:
    """The design at one node.

    Attributes
    ----------
    K
        The gain, len(inputs) x 13, zero off :data:`SHARED_COORDS`.
    rho
        The predicted spectral radii (MuJoCo's, the reference's) of the closed loops.
    bound
        max_i sum_j abs(K_s[i, j]) dev_j at K.
    feasible
        Whether the gap and the bound hold.
    start
        The name of the start it came from.
    """

    K: np.ndarray
    rho: tuple[float, float]
    bound: float
    feasible: bool
    start: str

    @property
    def worst(self) -> float:
        """max(rho_mj, rho_ref)."""
        return max(self.rho)

    @property
    def gap(self) -> float:
        """abs(rho_mj - rho_ref)."""
        return abs(self.rho[0] - self.rho[1])


def full_gain(K_shared: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """K (len(inputs) x 13) from the scaled gain on :data:`SHARED_COORDS`.

    Parameters
    ----------
    K_shared
        K_s on the shared coordinates, len(inputs) x 9.
    scale
        The inputs' scales.

    Returns
    -------
    numpy.ndarray
        diag(scale) K_s, placed in the shared columns; the others zero.
    """
    K = np.zeros((len(scale), 13))
    K[:, list(SHARED_COORDS)] = K_shared * scale[:, None]
    return K


def shared_part(K: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """K_s on :data:`SHARED_COORDS` of a full gain (its other columns dropped).

    Parameters
    ----------
    K
        A gain, len(inputs) x 13.
    scale
        The inputs' scales.

    Returns
    -------
    numpy.ndarray
        K[:, shared] / scale, len(inputs) x 9.
    """
    return K[:, list(SHARED_COORDS)] / scale[:, None]


def closed_loop(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> np.ndarray:
    """A - B K on the analysed coordinates (x_A excluded).

    Parameters
    ----------
    A
        dP/dx_hat, 13 x 13.
    B
        dP/du, 13 x len(inputs).
    K
        The gain, len(inputs) x 13.

    Returns
    -------
    numpy.ndarray
        The 12 x 12 closed-loop block.
    """
    idx = list(ANALYSED_COORDS)
    return (A - B @ K)[np.ix_(idx, idx)]


def spectral_radii(problem: Problem, K: np.ndarray) -> tuple[float, float]:
    """rho of each model's closed loop at K (MuJoCo's, the reference's).

    Parameters
    ----------
    problem
        The node's problem.
    K
        The gain, len(inputs) x 13.

    Returns
    -------
    tuple of float
        The largest abs(mu) of A - B K over the analysed coordinates, per model.
    """
    mj, ref = (
        float(np.abs(np.linalg.eigvals(closed_loop(A, B, K))).max())
        for A, B in zip(problem.A, problem.B, strict=True)
    )
    return mj, ref


def bound_of(problem: Problem, K: np.ndarray) -> float:
    """max_i sum_j abs(K_s[i, j]) dev_j: the relative input change for the typical deviations.

    Parameters
    ----------
    problem
        The node's problem.
    K
        The gain, len(inputs) x 13.

    Returns
    -------
    float
        The bound's value at K.
    """
    return float(np.max(np.abs(K / problem.scale[:, None]) @ problem.dev))


def judge(problem: Problem, K: np.ndarray, start: str) -> Result:
    """The true objective at K (no surrogate).

    Parameters
    ----------
    problem
        The node's problem.
    K
        The gain, len(inputs) x 13.
    start
        The start's name.

    Returns
    -------
    Result
        K with its spectral radii, bound and feasibility.
    """
    rho = spectral_radii(problem, K)
    bound = bound_of(problem, K)
    feasible = abs(rho[0] - rho[1]) <= problem.delta and bound <= problem.k_max * (1 + 1e-9)
    return Result(K, rho, bound, feasible, start)


def _loop_terms(
    A: np.ndarray, Bs: np.ndarray, Ks: np.ndarray, tau: float
) -> tuple[float, np.ndarray]:
    """Soft rho of one closed loop (log-sum-exp at tau) and its gradient in K_s (shared)."""
    M = A - Bs @ Ks
    mu, vl, vr = _eig(M)
    a = np.abs(mu)
    z = a / tau
    w = np.exp(z - z.max())
    soft = tau * (np.log(w.sum()) + z.max())
    w /= w.sum()
    # d abs(mu_i) / dM = Re(conj(mu_i)/abs(mu_i) conj(l_i) r_i^T / (l_i^H r_i)); dM = -Bs dKs
    denom = np.einsum("ij,ij->j", vl.conj(), vr)
    phase = np.conj(mu) / np.maximum(a, 1e-12)
    coef = w * phase / denom
    dM = np.real((vl.conj() * coef[None, :]) @ vr.T)
    return float(soft), -Bs.T @ dM


def _eig(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mu, vl, vr = scipy.linalg.eig(M, left=True, right=True)
    return mu, vl, vr


def _reduced(problem: Problem) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each model's analysed block of A and its scaled B restricted to the analysed rows;
    K_s acts on SHARED_COORDS, embedded into the analysed columns."""
    idx = list(ANALYSED_COORDS)
    return [
        (A[np.ix_(idx, idx)], B[idx] * problem.scale[None, :])
        for A, B in zip(problem.A, problem.B, strict=True)
    ]


def surrogate(
    problem: Problem, Ks: np.ndarray, tau: float, opts: Options
) -> tuple[float, np.ndarray]:
    """The smooth objective (see the module docstring) and its gradient in K_s.

    Parameters
    ----------
    problem
        The node's problem.
    Ks
        The scaled gain on :data:`SHARED_COORDS`, len(inputs) x 9.
    tau
        The temperature.
    opts
        The penalty weights, the gap aimed at and the smoothing of abs.

    Returns
    -------
    tuple
        phi_tau plus the penalties, and its gradient (len(inputs) x 9).
    """
    idx = list(ANALYSED_COORDS)
    cols = [idx.index(j) for j in SHARED_COORDS]
    n_u = Ks.shape[0]
    Kfull = np.zeros((n_u, len(idx)))
    Kfull[:, cols] = Ks
    softs, grads = [], []
    for A, Bs in _reduced(problem):
        s, g = _loop_terms(A, Bs, Kfull, tau)
        softs.append(s)
        grads.append(g[:, cols])
    # the worse loop's soft max: log-sum-exp of the two soft radii
    top = max(softs)
    e = np.exp((np.array(softs) - top) / tau)
    value = top + tau * np.log(e.sum())
    e /= e.sum()
    grad = e[0] * grads[0] + e[1] * grads[1]
    gap = softs[0] - softs[1]
    excess = abs(gap) - opts.aim * problem.delta
    if excess > 0:
        value += opts.w_gap * excess**2
        grad = grad + 2 * opts.w_gap * excess * np.sign(gap) * (grads[0] - grads[1])
    dev = problem.dev[list(SHARED_COORDS)]
    smooth = np.sqrt(Ks**2 + opts.eps**2)
    rows = smooth @ dev
    over = rows - problem.k_max
    for i in np.flatnonzero(over > 0):
        value += opts.w_bound * over[i] ** 2
        grad[i] += 2 * opts.w_bound * over[i] * dev * Ks[i] / smooth[i]
    return float(value), grad


def optimise(problem: Problem, K0: np.ndarray, start: str, opts: Options) -> Result:
    """Continuation on the surrogate from K0; the best K met along it by the true objective.

    Parameters
    ----------
    problem
        The node's problem.
    K0
        The start, a gain len(inputs) x 13 (its columns off the shared ones are dropped).
    start
        The start's name.
    opts
        The continuation.

    Returns
    -------
    Result
        The best of K0's restriction and each temperature's minimiser.
    """
    shape = (len(problem.scale), len(SHARED_COORDS))
    x = shared_part(K0, problem.scale).ravel()
    best = judge(problem, full_gain(x.reshape(shape), problem.scale), start)
    for tau in opts.taus:

        def fun(v: np.ndarray, tau: float = tau) -> tuple[float, np.ndarray]:
            f, g = surrogate(problem, v.reshape(shape), tau, opts)
            return f, g.ravel()

        sol = scipy.optimize.minimize(
            fun, x, jac=True, method="L-BFGS-B", options={"maxiter": opts.maxiter}
        )
        x = sol.x
        res = judge(problem, full_gain(x.reshape(shape), problem.scale), start)
        if _better(res, best):
            best = res
    return best


def _better(a: Result, b: Result) -> bool:
    if a.feasible != b.feasible:
        return a.feasible
    return a.worst < b.worst if a.feasible else a.worst + abs(a.gap) < b.worst + abs(b.gap)


def minimax(
    problem: Problem, starts: Sequence[tuple[str, np.ndarray]], opts: Options | None = None
) -> Result:
    """The minimax gain at one node: :func:`optimise` from each start, the best result.

    Parameters
    ----------
    problem
        The node's problem.
    starts
        Named starting gains, each len(inputs) x 13.
    opts
        The continuation (default :class:`Options`).

    Returns
    -------
    Result
        The best result: feasible first, then the lower max(rho_mj, rho_ref).

    Raises
    ------
    ValueError
        No start was given.
    """
    if not starts:
        raise ValueError("minimax needs at least one starting gain")
    opts = opts or Options()
    results = [optimise(problem, K0, name, opts) for name, K0 in starts]
    best = results[0]
    for r in results[1:]:
        if _better(r, best):
            best = r
    return best


__all__ = [
    "SHARED_COORDS",
    "Options",
    "Problem",
    "Result",
    "bound_of",
    "closed_loop",
    "full_gain",
    "judge",
    "minimax",
    "optimise",
    "shared_part",
    "spectral_radii",
    "surrogate",
]
