"""Floquet multipliers of the lift-off map DP and their labels (Sec. 3.2, eq. 28).

The 13 multipliers of DP split by construction, for either model:

* translation (1): x_A is cyclic, so DP e_xA = e_xA; its multiplier is DP[x_A, x_A];
* structural zeros (4): three because the impact sets z_A, xdot_A, zdot_A to zero at every
  touchdown (their rows of DP vanish, or, in rigid-contact finite differences, their columns
  are left zero), and one because every stride ends on the lift-off section lambda_z = 0, so the
  image of DP has one dimension less (the direction along the flow is lost);
* the other eight. Among them the controlled multiplier is the one with the largest
  |d mu / d P_sigma| (eq. 28; a complex pair is labelled together); the rest are internal.

With x_A split off, DP is block triangular, so the other twelve are the eigenvalues of DP on
every coordinate but x_A; the four smallest in modulus are the structural ones. For the rigid
models three are exact zeros and the fourth is at round-off; soft contact, which lifts off with
the tiptoe slightly pressed in and moving, turns them into small numbers (1e-5 and below at the
default contact): the contact's own fast dynamics. An internal multiplier as small (below the
accuracy of DP) could not be told from them, and the exchange of labels would change neither
verdict. d mu / d P_sigma = u^H (dDP/dP_sigma) v / (u^H v) with the left and right eigenvectors
u, v: DP is affine in P_sigma and the orbit does not depend on it (sigma = 0 on it), so no orbit
is re-solved.

Verdicts: ``internal_stable`` (every internal multiplier inside the unit circle: the paper's
question) and ``orbit_stable`` (every nontrivial multiplier, controlled included, inside).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from mjhop.analysis.floquet.monodromy import Monodromy
from mjhop.analysis.maps.poincare import CONTACT_COORDS, SECTION_COORDS, X_A

#: The labels of the nontrivial multipliers (neither translation nor structural).
NONTRIVIAL = ("controlled", "internal")
#: The nine coordinates that carry the nontrivial multipliers (and the section's zero).
NONTRIVIAL_COORDS = tuple(j for j in SECTION_COORDS if j != X_A)
#: Every coordinate but x_A: DP's block on these holds all multipliers but the translation.
ANALYSED_COORDS = tuple(j for j in range(13) if j != X_A)
LABELS = ("translation", "controlled", "internal", "structural")


@dataclass(frozen=True)
class Multiplier:
    """A Floquet multiplier mu, |d mu / d P_sigma| and its label (one of :data:`LABELS`).

    Attributes
    ----------
    mu
        The multiplier.
    dmu_dPsigma
        abs(d mu / d P_sigma) (eq. 28; 0 for the translation).
    label
        ``"translation"``, ``"controlled"``, ``"internal"`` or ``"structural"``.
    """

    mu: complex
    dmu_dPsigma: float
    label: str

    def as_dict(self) -> dict[str, float | str]:
        """The multiplier as plain numbers.

        Returns
        -------
        dict[str, float | str]
            ``re``, ``im`` and ``abs`` of mu, ``dmu_dPsigma`` and ``label``.
        """
        return {
            "re": float(self.mu.real),
            "im": float(self.mu.imag),
            "abs": float(abs(self.mu)),
            "dmu_dPsigma": self.dmu_dPsigma,
            "label": self.label,
        }


@dataclass(frozen=True)
class Floquet:
    """The labelled multipliers (translation, controlled, internal by |mu|, structural).

    Attributes
    ----------
    multipliers
        All 13: the translation, the controlled one (or pair), the internal ones and the
        structural ones, each group but the controlled by decreasing abs(mu).
    """

    multipliers: tuple[Multiplier, ...]

    def of(self, label: str) -> list[Multiplier]:
        """The multipliers with one label.

        Parameters
        ----------
        label
            One of :data:`LABELS`.

        Returns
        -------
        list[Multiplier]
            Those labelled ``label``, in the order of :attr:`multipliers`.
        """
        return [m for m in self.multipliers if m.label == label]

    @property
    def nontrivial(self) -> list[Multiplier]:
        """The controlled and internal multipliers, in the order of :attr:`multipliers`."""
        return [m for m in self.multipliers if m.label in NONTRIVIAL]

    @property
    def max_nontrivial_abs(self) -> float:
        """The worst nontrivial |mu| (controlled or internal): in a closed loop of the stride
        feedback, where the controlled label means little, the one number to report."""
        return max((abs(m.mu) for m in self.nontrivial), default=0.0)

    @property
    def max_internal_abs(self) -> float:
        """The largest abs(mu) of the internal multipliers (0 if there is none)."""
        return max((abs(m.mu) for m in self.of("internal")), default=0.0)

    @property
    def internal_stable(self) -> bool:
        """Every internal multiplier inside the unit circle."""
        return self.max_internal_abs < 1.0

    @property
    def orbit_stable(self) -> bool:
        """Every nontrivial (controlled or internal) multiplier inside the unit circle."""
        return all(abs(m.mu) < 1.0 for m in self.nontrivial)


def _sensitivities(A: np.ndarray, dA: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of A and their derivatives u^H dA v / (u^H v) along dA."""
    mu, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    dmu = np.einsum("ij,ik,kj->j", vl.conj(), dA, vr) / np.einsum("ij,ij->j", vl.conj(), vr)
    return mu, dmu


def _controlled(mu: np.ndarray, dmu: np.ndarray, candidates: list[int]) -> set[int]:
    """The candidate with the largest |d mu / d P_sigma|, with its complex conjugate."""
    best = max(candidates, key=lambda i: abs(dmu[i]))
    if mu[best].imag == 0:
        return {best}
    partner = min(
        (i for i in candidates if i != best), key=lambda i: abs(mu[i] - np.conj(mu[best]))
    )
    return {best, partner}


def analyse(mono: Monodromy) -> Floquet:
    """Label the multipliers of DP (see the module docstring).

    Parameters
    ----------
    mono
        DP and dDP/dP_sigma at a lift-off state of the orbit.

    Returns
    -------
    Floquet
        The 13 labelled multipliers with their abs(d mu / d P_sigma).
    """
    idx = list(ANALYSED_COORDS)
    mu, dmu = _sensitivities(mono.DP[np.ix_(idx, idx)], mono.dDP_dPsigma[np.ix_(idx, idx)])
    by_size = sorted(range(len(mu)), key=lambda i: abs(mu[i]))
    structural = by_size[: len(CONTACT_COORDS) + 1]
    others = by_size[len(structural) :]
    controlled = _controlled(mu, dmu, others)
    internal = sorted(set(others) - controlled, key=lambda i: -abs(mu[i]))
    rows = [Multiplier(complex(mono.DP[X_A, X_A]), 0.0, "translation")]
    for label, group in (
        ("controlled", sorted(controlled)),
        ("internal", internal),
        ("structural", structural[::-1]),
    ):
        rows += [Multiplier(complex(mu[i]), float(abs(dmu[i])), label) for i in group]
    return Floquet(tuple(rows))


def match(a: Sequence[Multiplier], b: Sequence[Multiplier]) -> tuple[list[int], float]:
    """Match multipliers one to one, the assignment that minimises the total distance.

    Parameters
    ----------
    a, b
        The multipliers to match (``a`` no longer than ``b``).

    Returns
    -------
    tuple[list[int], float]
        For each of ``a`` the index of its partner in ``b``, and the largest abs(mu_a - mu_b)
        over the pairs.
    """
    cost = np.abs(np.array([m.mu for m in a])[:, None] - np.array([m.mu for m in b])[None, :])
    rows, cols = linear_sum_assignment(cost)
    order = [int(c) for _, c in sorted(zip(rows, cols, strict=True))]
    return order, float(cost[np.arange(len(order)), order].max())
