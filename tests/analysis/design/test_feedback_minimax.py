"""The minimax design's objective (mjhop.analysis.design.minimax): its spectral radii against an
independent evaluation (numpy's eigvals of the whole 13 x 13 closed loops, the translation
multiplier removed, and the labelled multipliers of the Floquet analysis), the surrogate's
log-sum-exp bounds, and its gradient against central differences. On synthetic lift-off maps
with the structure of the real ones (x_A cyclic: DP's x_A column is e_xA)."""

from __future__ import annotations

import numpy as np
from margins import EPS, assert_within

from mjhop.analysis.design import minimax as mm
from mjhop.analysis.design.feedback import DEV_SCALE, floquet_of, max_nontrivial_abs


def _model(rng: np.random.Generator, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """A 13 x 13 map with x_A cyclic and the rest of spectral radius ``radius``; a 13 x 5 B."""
    M = rng.normal(size=(12, 12))
    M *= radius / np.abs(np.linalg.eigvals(M)).max()
    A = np.zeros((13, 13))
    A[0, 0] = 1.0
    A[1:, 1:] = M
    A[0, 1:] = rng.normal(size=12)  # x_A moves with the others but never feeds back
    return A, rng.normal(size=(13, 5))


def _problem(seed: int = 1) -> tuple[mm.Problem, np.ndarray]:
    rng = np.random.default_rng(seed)
    A_mj, B_mj = _model(rng, 0.9)
    A_ref = A_mj + 0.02 * rng.normal(size=(13, 13))
    A_ref[:, 0] = A_mj[:, 0]
    B_ref = B_mj + 0.02 * rng.normal(size=(13, 5))
    scale = np.array([0.01, 20.0, 100.0, 10.0, 1.0])
    problem = mm.Problem((A_mj, A_ref), (B_mj, B_ref), scale, DEV_SCALE, k_max=4.0)
    Ks = 0.1 * rng.normal(size=(5, len(mm.SHARED_COORDS)))
    return problem, Ks


def test_radii_agree_with_numpy_eigvals_and_the_floquet_labels() -> None:
    """Tolerance: a simple eigenvalue computed by a backward-stable method moves by at most
    kappa_i * c n eps ||M||_F (kappa_i = 1 / abs(l_i^H r_i), unit vectors); c n = 10 * 13."""
    problem, Ks = _problem()
    K = mm.full_gain(Ks, problem.scale)
    assert not K[:, [0, 1, 6, 7]].any()  # x_A and the contact coordinates carry no gain
    radii = mm.spectral_radii(problem, K)
    for A, B, rho in zip(problem.A, problem.B, radii, strict=True):
        M = A - B @ K
        mu = np.linalg.eigvals(M)
        mu = np.delete(mu, np.argmin(np.abs(mu - M[0, 0])))  # the translation multiplier, 1
        _, vl, vr = mm._eig(M[1:, 1:])
        kappa = 1 / np.abs(np.einsum("ij,ij->j", vl.conj(), vr)).min()
        tol = 10 * 13 * EPS * np.linalg.norm(M) * kappa
        assert_within(abs(rho - np.abs(mu).max()), tol, "rho vs numpy eigvals of 13 x 13")
        labelled = max_nontrivial_abs(floquet_of(M, np.zeros(13)))
        assert_within(abs(rho - labelled), tol, "rho vs the Floquet labels' worst nontrivial")


def test_bound_is_the_weighted_row_sum() -> None:
    problem, Ks = _problem()
    K = mm.full_gain(Ks, problem.scale)
    rows = [
        sum(abs(Ks[i, k]) * DEV_SCALE[j] for k, j in enumerate(mm.SHARED_COORDS)) for i in range(5)
    ]
    assert_within(abs(mm.bound_of(problem, K) - max(rows)), 1e3 * EPS * max(rows), "bound")


def test_surrogate_brackets_the_worst_radius() -> None:
    """Without penalties phi_tau is a log-sum-exp of the 2 x 12 abs(mu): exactly
    max <= phi_tau <= max + tau ln 24 (one ln 12 per loop, one ln 2 between them)."""
    problem, Ks = _problem()
    worst = max(mm.spectral_radii(problem, mm.full_gain(Ks, problem.scale)))
    opts = mm.Options(w_gap=0.0, w_bound=0.0)
    for tau in (0.05, 0.01, 0.002):
        phi, _ = mm.surrogate(problem, Ks, tau, opts)
        assert_within(worst - phi, 1e-12, "phi_tau >= max rho")
        assert_within(phi - worst, tau * np.log(24) + 1e-12, "phi_tau <= max rho + tau ln 24")


def test_surrogate_gradient_matches_central_differences() -> None:
    """With both penalties active. Tolerance: 100x the measured 1.5e-8 relative error of the
    central differences at h = 1e-6 (2.1e-9 at 1e-5, 1.1e-7 at 1e-7: rounding, eps f / h)."""
    problem, Ks = _problem()
    problem = mm.Problem(problem.A, problem.B, problem.scale, problem.dev, k_max=0.01, delta=0.0)
    opts = mm.Options()
    tau = 0.02
    _, grad = mm.surrogate(problem, Ks, tau, opts)
    h = 1e-6
    fd = np.zeros_like(Ks)
    for idx in np.ndindex(Ks.shape):
        step = np.zeros_like(Ks)
        step[idx] = h
        fd[idx] = (mm.surrogate(problem, Ks + step, tau, opts)[0]
                   - mm.surrogate(problem, Ks - step, tau, opts)[0]) / (2 * h)  # fmt: skip
    err = np.abs(fd - grad).max() / np.abs(grad).max()
    assert_within(err, 1.5e-6, "surrogate gradient vs central differences")


def test_minimax_lowers_the_worst_radius_within_the_constraints() -> None:
    """From K = 0 (worst 0.9 by construction) the design must find a gain that satisfies the
    gap and the bound and beats the open loop."""
    problem, _ = _problem()
    K0 = np.zeros((5, 13))
    res = mm.minimax(problem, [("zero", K0)], mm.Options(taus=(0.02, 0.005), maxiter=200))
    assert res.feasible
    assert res.gap <= problem.delta
    assert res.bound <= problem.k_max * (1 + 1e-9)
    assert res.worst < max(mm.spectral_radii(problem, K0)) - 0.1
