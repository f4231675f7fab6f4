"""Codimension-one bifurcations of map fixed points along a branch: detected, located, named.

Test functions on the nontrivial multipliers mu_i (AUTO's and MatCont's for maps; each is real
because the multipliers come in conjugate pairs, and smooth along the branch):

* fold (limit point): psi_LP = prod_i (mu_i - 1) = det(P_u - I), zero when a real multiplier
  passes +1. If the tangent's p-component changes sign between the two points the branch turns
  (a fold); otherwise a branch crosses (a branch point, +1 without a turn);
* flip (period doubling): psi_PD = prod_i (mu_i + 1) = det(P_u + I), zero at a multiplier -1;
* Neimark-Sacker: psi_NS = prod_{i<j} (mu_i mu_j - 1) (the bialternate product), zero when a
  complex pair crosses |mu| = 1. It also vanishes where two real multipliers have mu_i mu_j = 1
  (a neutral saddle, no bifurcation): a located zero is named Neimark-Sacker only if the pair
  whose product is 1 is complex.

A sign change between two consecutive points is located by the Illinois (regula falsi)
method on the arclength of the segment, each trial point corrected onto the branch, until the
bracket is ``p_tol`` wide in p (1e-6 by default). The crossing multiplier is reported at the
located point; if it is not at its crossing there (:data:`CROSSING_TOL`), the test function
jumped (a nonsmooth point of a hybrid branch) and the point is reported as such. The zeros of
a family's events (:attr:`Evaluation.events`) are located the same way. At a flip
:func:`period_two` starts the branch of P o P's fixed points that are not P's (the period-2
orbit): from the flip point along the multiplier's eigenvector, made orthogonal to the
period-1 tangent (on which P o P has fixed points too).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjhop.analysis.continuation.engine import (
    Branch,
    BranchEnd,
    ContinuationSettings,
    Family,
    NotConverged,
    Point,
    correct,
    follow,
    tangent,
)

KINDS = ("fold", "flip", "neimark-sacker")
#: How far the crossing multiplier may be from its crossing (+1, -1, |mu| = 1) at a located
#: zero: located to p_tol = 1e-6 it is within |d mu / dp| p_tol (1e-5 for |d mu / dp| <= 10 on
#: the hopper's branches); 100x that. Farther means the test function changed sign by a jump
#: (a nonsmooth point of a hybrid branch), not by a multiplier crossing.
CROSSING_TOL = 1e-3
DISTANCE: dict[str, Callable[[complex], float]] = {
    "fold": lambda mu: abs(mu - 1.0),
    "flip": lambda mu: abs(mu + 1.0),
    "neimark-sacker": lambda mu: abs(abs(mu) - 1.0),
}


def psi_fold(mu: np.ndarray) -> float:
    """The fold test function psi_LP = prod_i (mu_i - 1) = det(P_u - I).

    Parameters
    ----------
    mu
        The nontrivial multipliers.

    Returns
    -------
    float
        Its real part (real for multipliers in conjugate pairs).
    """
    return float(np.real(np.prod(mu - 1.0)))


def psi_flip(mu: np.ndarray) -> float:
    """The flip test function psi_PD = prod_i (mu_i + 1) = det(P_u + I).

    Parameters
    ----------
    mu
        The nontrivial multipliers.

    Returns
    -------
    float
        Its real part (real for multipliers in conjugate pairs).
    """
    return float(np.real(np.prod(mu + 1.0)))


def psi_ns(mu: np.ndarray) -> float:
    """The Neimark-Sacker test function psi_NS = prod_{i<j} (mu_i mu_j - 1) (1 for fewer
    than two multipliers).

    Parameters
    ----------
    mu
        The nontrivial multipliers.

    Returns
    -------
    float
        Its real part (real for multipliers in conjugate pairs).
    """
    pairs = [a * b - 1.0 for a, b in itertools.combinations(mu, 2)]
    return float(np.real(np.prod(pairs))) if pairs else 1.0


TEST_FUNCTIONS: dict[str, Callable[[np.ndarray], float]] = {
    "fold": psi_fold,
    "flip": psi_flip,
    "neimark-sacker": psi_ns,
}


@dataclass(frozen=True)
class Bifurcation:
    """A located special point: a bifurcation (``fold``, ``branch point``, ``flip``,
    ``neimark-sacker``) with its crossing multiplier (for Neimark-Sacker the one with positive
    imaginary part), or an event of the family (its name; ``multiplier`` None); the parameter,
    the bracket it was located in and the point itself.

    Attributes
    ----------
    name
        ``fold``, ``branch point``, ``flip``, ``neimark-sacker``, a nonsmooth point's
        description, or the event's name.
    p
        The parameter at the located point.
    bracket
        The bracket in p it was located in.
    multiplier
        The crossing multiplier (None for an event or a nonsmooth point).
    point
        The located point.
    """

    name: str
    p: float
    bracket: tuple[float, float]
    multiplier: complex | None
    point: Point

    def as_dict(self) -> dict[str, object]:
        """The bifurcation for a JSON report (without the point).

        Returns
        -------
        dict[str, object]
            ``name``, ``p``, ``bracket``, ``multiplier`` (``re``, ``im``, ``abs``; None) and
            ``angle`` (rad; None).
        """
        mu = self.multiplier
        return {
            "name": self.name,
            "p": self.p,
            "bracket": list(self.bracket),
            "multiplier": None if mu is None else {"re": mu.real, "im": mu.imag, "abs": abs(mu)},
            "angle": None if mu is None else float(np.angle(mu)),
        }


def crossing(kind: str, mu: np.ndarray) -> tuple[complex, bool]:
    """The multiplier that crosses at a zero of a test function, and whether the zero is that
    bifurcation.

    Parameters
    ----------
    kind
        One of :data:`KINDS`.
    mu
        The nontrivial multipliers at the zero.

    Returns
    -------
    tuple[complex, bool]
        The multiplier nearest +1 (fold) or -1 (flip), or of the pair whose product is nearest 1
        the one with positive imaginary part (Neimark-Sacker); and whether the zero is that
        bifurcation (False for a neutral saddle of psi_NS).
    """
    if kind == "fold":
        return complex(mu[np.argmin(np.abs(mu - 1.0))]), True
    if kind == "flip":
        return complex(mu[np.argmin(np.abs(mu + 1.0))]), True
    i, j = min(
        itertools.combinations(range(len(mu)), 2), key=lambda ij: abs(mu[ij[0]] * mu[ij[1]] - 1)
    )
    a, b = complex(mu[i]), complex(mu[j])
    is_pair = abs(a.imag) > 1e-9 * max(abs(a), 1.0) and abs(a - b.conjugate()) <= 1e-6 * abs(a)
    return (a if a.imag > 0 else b), is_pair


def _on_segment(
    family: Family, prev: Point, s: float, settings: ContinuationSettings, derivatives: bool = True
) -> Point:
    """The branch point at arclength s along prev's tangent (corrected onto the branch).
    Without derivatives it carries prev's tangent (a trial point whose tangent is not used)."""
    scale = settings.p_scale
    z_pred = prev.z(scale) + s * prev.tangent
    z, ev, k = correct(family, z_pred, prev.tangent, settings, prev.ev, derivatives)
    n = family.dim
    t = tangent(ev, scale, prev.tangent) if derivatives else prev.tangent
    return Point(z[:n], float(z[n] * scale), t, ev, k, s)


Located = tuple[Point, tuple[float, float]]


def zero_on_segment(
    family: Family,
    a: Point,
    b: Point,
    value: Callable[[Point], float],
    settings: ContinuationSettings,
    derivatives: bool = True,
) -> Located | None:
    """The zero of ``value`` between consecutive points a and b (values of opposite signs) by
    the Illinois method on the arclength from a, each trial corrected onto the branch, until
    the bracket is p_tol wide in p and in arclength.

    Parameters
    ----------
    family
        The family.
    a
        The point before the zero.
    b
        The next point of the branch.
    value
        Point -> the function whose zero is wanted.
    settings
        The continuation settings (``p_tol``).
    derivatives
        Whether ``value`` needs the derivatives at the trial points.

    Returns
    -------
    Located or None
        The point nearer the zero (evaluated with its derivatives) and the bracket in p; None if
        a trial point cannot be corrected.
    """
    lo, hi = (0.0, value(a), a), (b.ds, value(b), b)
    side = 0
    for _ in range(100):
        if abs(hi[2].p - lo[2].p) <= settings.p_tol and hi[0] - lo[0] <= settings.p_tol:
            break
        s = (lo[0] * hi[1] - hi[0] * lo[1]) / (hi[1] - lo[1])
        if not lo[0] < s < hi[0]:
            s = 0.5 * (lo[0] + hi[0])
        try:
            point = _on_segment(family, a, s, settings, derivatives)
        except (BranchEnd, NotConverged):
            return None
        v = value(point)
        if np.sign(v) == np.sign(lo[1]):
            lo = (s, v, point)
            hi = (hi[0], hi[1] / 2, hi[2]) if side == -1 else hi
            side = -1
        else:
            hi = (s, v, point)
            lo = (lo[0], lo[1] / 2, lo[2]) if side == 1 else lo
            side = 1
    best = min((lo, hi), key=lambda e: abs(e[1]))[2]
    if best.ev.F_u is None:
        try:
            ev = family.evaluate(best.u, best.p)
        except BranchEnd:
            return None
        t = tangent(ev, settings.p_scale, a.tangent)
        best = Point(best.u, best.p, t, ev, best.newton_steps, best.ds)
    return best, (lo[2].p, hi[2].p)


def locate(
    family: Family, a: Point, b: Point, kind: str, settings: ContinuationSettings
) -> Bifurcation | None:
    """The bifurcation ``kind`` between consecutive points a and b (see the module docstring).

    Parameters
    ----------
    family
        The family.
    a
        The point before the sign change.
    b
        The next point of the branch.
    kind
        One of :data:`KINDS`.
    settings
        The continuation settings.

    Returns
    -------
    Bifurcation or None
        The located bifurcation (a fold without a turn: ``branch point``; a jump of the test
        function: a nonsmooth point); None if it is a neutral saddle or the location failed.
    """
    psi = TEST_FUNCTIONS[kind]
    found = zero_on_segment(family, a, b, lambda q: psi(q.ev.multipliers), settings)
    if found is None:
        return None
    best, bracket = found
    mu, genuine = crossing(kind, best.ev.multipliers)
    if not genuine:
        return None
    if DISTANCE[kind](mu) > CROSSING_TOL:  # the test function jumps: no multiplier crosses
        return Bifurcation(f"{kind} test function jumps (nonsmooth point)", best.p, bracket,
                           None, best)  # fmt: skip
    name = kind
    if kind == "fold" and np.sign(a.tangent[-1]) == np.sign(b.tangent[-1]):
        name = "branch point"
    return Bifurcation(name, best.p, bracket, mu, best)


def _event_value(name: str) -> Callable[[Point], float]:
    return lambda q: float(q.ev.events[name])


def scan(family: Family, branch: Branch, settings: ContinuationSettings) -> list[Bifurcation]:
    """Every sign change of a test function or of an event between consecutive points,
    located, in the order of the branch.

    Parameters
    ----------
    family
        The family the branch was followed on.
    branch
        The branch.
    settings
        The continuation settings.

    Returns
    -------
    list[Bifurcation]
        The located bifurcations and events.
    """
    found: list[Bifurcation] = []
    for a, b in itertools.pairwise(branch.points):
        for kind, psi in TEST_FUNCTIONS.items():
            if psi(a.ev.multipliers) * psi(b.ev.multipliers) < 0:
                bif = locate(family, a, b, kind, settings)
                if bif is not None:
                    found.append(bif)
        for name in a.ev.events:
            if a.ev.events[name] * b.ev.events[name] < 0:
                hit = zero_on_segment(family, a, b, _event_value(name), settings, False)
                if hit is not None:
                    found.append(Bifurcation(name, hit[0].p, hit[1], None, hit[0]))
    return found


def period_two(
    family: Family,
    flip: Bifurcation,
    settings: ContinuationSettings,
    amplitude: float | None = None,
) -> Point:
    """The first point of the period-2 branch born at ``flip``, on ``family.doubled()``, with
    its tangent pointing away from the flip point.

    Parameters
    ----------
    family
        The period-1 family.
    flip
        The located flip.
    settings
        The continuation settings.
    amplitude
        The distance (in z) of the first point from the flip point (default settings.ds).

    Returns
    -------
    Point
        The first point, on ``family.doubled()``.

    Raises
    ------
    NotConverged
        If the corrector ends on a period-1 point, or does not converge.
    BranchEnd
        The family's, where the map cannot be evaluated.
    """
    s = settings.p_scale
    n = family.dim
    at = flip.point
    assert at.ev.F_u is not None
    mu, vecs = np.linalg.eig(at.ev.F_u + np.eye(n))
    v = np.real(vecs[:, np.argmin(np.abs(mu + 1.0))])
    w = np.append(v, 0.0)
    w -= (w @ at.tangent) * at.tangent
    w /= np.linalg.norm(w)
    eps = amplitude or settings.ds
    doubled = family.doubled()
    z0 = at.z(s)
    z, ev, k = correct(doubled, z0 + eps * w, w, settings)
    once = family.evaluate(z[:n], z[n] * s, derivatives=False).residual
    if np.max(np.abs(once)) <= 1e-3 * eps:
        raise NotConverged("the period-2 corrector returned to the period-1 branch")
    t = tangent(ev, s, z - z0)
    return Point(z[:n], float(z[n] * s), t, ev, k, eps)


@dataclass(frozen=True)
class Diagram:
    """Branches and their bifurcations: the period-1 branch first, then any period-2 branch
    started at one of its flips (``parent``: the index of that flip in the first list).

    Attributes
    ----------
    branches
        The period-1 branch, then the period-2 branches.
    bifurcations
        The bifurcations of each branch.
    parents
        Per branch, the index of its flip in the first branch's bifurcations (None for the
        first).
    """

    branches: list[Branch]
    bifurcations: list[list[Bifurcation]]
    parents: list[int | None]


def diagram(
    family: Family, main: Branch, settings: ContinuationSettings, switch: bool = True
) -> Diagram:
    """The bifurcations of a followed branch and, at each flip, the period-2 branch followed
    within the same bounds.

    Parameters
    ----------
    family
        The family the branch was followed on.
    main
        The followed period-1 branch.
    settings
        The continuation settings.
    switch
        Start and follow the period-2 branch at each flip (an empty branch saying why when it
        cannot be started).

    Returns
    -------
    Diagram
        The branches and their bifurcations.
    """
    bifs = scan(family, main, settings)
    d = Diagram([main], [bifs], [None])
    if not switch:
        return d
    doubled = family.doubled()
    for i, bif in enumerate(bifs):
        if bif.name != "flip":
            continue
        try:
            p2 = period_two(family, bif, settings)
        except (NotConverged, BranchEnd) as exc:
            d.branches.append(Branch([], f"no period-2 start: {exc}", 2, main.bounds))
            d.bifurcations.append([])
            d.parents.append(i)
            continue
        br = follow(doubled, p2, main.bounds, settings, period=2)
        d.branches.append(br)
        d.bifurcations.append(scan(doubled, br, settings))
        d.parents.append(i)
    return d
