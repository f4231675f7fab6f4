"""The continuation and the bifurcation detector on map families with known bifurcations.

* the quadratic map x -> x^2 + c: fixed points x = (1 -+ sqrt(1 - 4c)) / 2, mu = 2x; fold at
  c = 1/4 (x = 1/2), flip at c = -3/4 (x = -1/2); its 2-cycle lies on c = -(x^2 + x + 1) with
  multiplier 4 (1 + c), which flips at c = -5/4;
* the Henon map (x, y) -> (1 - a x^2 + y, b x), b = 0.3: fixed points a x^2 + (1 - b) x = 1,
  fold at a = -(1 - b)^2 / 4, flip at a = 3 (1 - b)^2 / 4; its 2-cycle (x1 + x2 = (1 - b) / a,
  trace of the product Jacobian 4 a^2 x1 x2 + 2 b, determinant b^2) flips where the trace is
  -(1 + b^2), at a = (1 - b)^2 + (1 + b)^2 / 4;
* the delayed logistic map (x, y) -> (r x (1 - y), x): fixed point x = y = 1 - 1/r, multipliers
  mu^2 - mu + (r - 1) = 0, a Neimark-Sacker point at r = 2 with mu = exp(i pi / 3);
* a linear map diag(3, 0.3 + p): mu_1 mu_2 = 1 at p = 1/30, a neutral saddle, no bifurcation.

Location tolerance: the detector brackets each point to p_tol = 1e-6 in the parameter; the
checks allow exactly that (the exact value must lie in the bracket widened by p_tol).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjhop.analysis.continuation.bifurcation import diagram, psi_ns, scan
from mjhop.analysis.continuation.engine import (
    BranchEnd,
    ContinuationSettings,
    MapFamily,
    NotConverged,
    OutsideDomain,
    branch,
    correct,
)

P_TOL = 1e-6
B = 0.3


def quadratic(u: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return u**2 + c, np.array([[2 * u[0]]]), np.ones(1)


def henon(u: np.ndarray, a: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, y = u
    P = np.array([1 - a * x**2 + y, B * x])
    return P, np.array([[-2 * a * x, 1.0], [B, 0.0]]), np.array([-(x**2), 0.0])


def delayed_logistic(u: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, y = u
    P = np.array([r * x * (1 - y), x])
    return P, np.array([[r * (1 - y), -r * x], [1.0, 0.0]]), np.array([x * (1 - y), 0.0])


def neutral(u: np.ndarray, p: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = np.diag([3.0, 0.3 + p])
    return A @ u, A, np.array([0.0, u[1]])


SETTINGS = ContinuationSettings(ds=0.02, ds_max=0.05, p_tol=P_TOL)


def _near(bif_p: float, bracket: tuple[float, float], exact: float) -> bool:
    lo, hi = min(bracket), max(bracket)
    return lo - P_TOL <= exact <= hi + P_TOL and abs(bif_p - exact) <= P_TOL


def test_quadratic_fold_turns_and_follows_the_other_branch() -> None:
    fam = MapFamily(quadratic, 1)
    br = branch(fam, np.zeros(1), 0.0, 1.0, SETTINGS)
    bifs = scan(fam, br, SETTINGS)
    assert [b.name for b in bifs] == ["fold"]
    fold = bifs[0]
    assert _near(fold.p, fold.bracket, 0.25)
    # mu = 2x and the corrector's arclength bracket is p_tol wide: |mu - 1| <= 2 p_tol, x5.
    assert abs(fold.multiplier - 1) <= 10 * P_TOL
    assert br.end == "reached p = 0"
    last = br.points[-1]
    assert last.p == 0.0 and abs(last.u[0] - 1.0) <= 1e-9  # the upper fixed point at c = 0
    for pt in br.points:  # every point on one of the two closed-form branches, to within
        # |F| / |F_u| (F = x^2 - x + c, |F| <= tol at an accepted point), x2 for the curvature
        root = math.sqrt(1 - 4 * pt.p)
        error = min(abs(pt.u[0] - (1 - root) / 2), abs(pt.u[0] - (1 + root) / 2))
        assert error <= 2 * SETTINGS.tol / abs(2 * pt.u[0] - 1)


def test_quadratic_flip_switches_to_the_period_two_branch() -> None:
    fam = MapFamily(quadratic, 1)
    d = diagram(fam, branch(fam, np.zeros(1), 0.0, -1.3, SETTINGS), SETTINGS)
    assert [b.name for b in d.bifurcations[0]] == ["flip"]
    flip = d.bifurcations[0][0]
    assert _near(flip.p, flip.bracket, -0.75)
    assert abs(flip.multiplier + 1) <= 10 * P_TOL
    assert len(d.branches) == 2 and d.branches[1].period == 2 and d.parents[1] == 0
    two = d.branches[1]
    assert len(two.points) > 5
    for pt in two.points:
        x, c = pt.u[0], pt.p
        assert abs(c + x**2 + x + 1) <= 1e-9  # on the 2-cycle
        assert abs(x * x + c - x) > 1e-3  # and not a fixed point of P
    assert [b.name for b in d.bifurcations[1]] == ["flip"]
    flip2 = d.bifurcations[1][0]
    assert _near(flip2.p, flip2.bracket, -1.25)


def test_henon_fold_flip_and_period_two_flip() -> None:
    fam = MapFamily(henon, 2)
    x0 = 1 / (1 - B)
    up = diagram(fam, branch(fam, np.array([x0, B * x0]), 0.0, 2.0, SETTINGS), SETTINGS)
    assert [b.name for b in up.bifurcations[0]] == ["flip"]
    assert _near(up.bifurcations[0][0].p, up.bifurcations[0][0].bracket, 3 * (1 - B) ** 2 / 4)
    a2 = (1 - B) ** 2 + (1 + B) ** 2 / 4
    names = [b.name for b in up.bifurcations[1]]
    assert names[0] == "flip", names
    assert _near(up.bifurcations[1][0].p, up.bifurcations[1][0].bracket, a2)
    down = branch(fam, np.array([x0, B * x0]), 0.0, -0.5, SETTINGS)
    bifs = scan(fam, down, SETTINGS)
    assert bifs and bifs[0].name == "fold"
    assert _near(bifs[0].p, bifs[0].bracket, -((1 - B) ** 2) / 4)


def test_delayed_logistic_neimark_sacker() -> None:
    fam = MapFamily(delayed_logistic, 2)
    br = branch(fam, np.full(2, 1 - 1 / 1.1), 1.1, 2.5, SETTINGS)
    bifs = scan(fam, br, SETTINGS)
    assert [b.name for b in bifs] == ["neimark-sacker"]
    ns = bifs[0]
    assert _near(ns.p, ns.bracket, 2.0)
    # |mu|^2 = r - 1 on the branch, so |mu| is within p_tol / 2 of 1 at the located r.
    assert abs(ns.multiplier - np.exp(1j * np.pi / 3)) <= 10 * P_TOL
    assert br.end == "reached p = 2.5"


def test_neutral_saddle_is_not_a_bifurcation() -> None:
    fam = MapFamily(neutral, 2)
    br = branch(fam, np.zeros(2), 0.0, 0.2, SETTINGS)
    mus = [pt.ev.multipliers for pt in br.points]
    assert psi_ns(mus[0]) * psi_ns(mus[-1]) < 0  # the test function does change sign
    assert scan(fam, br, SETTINGS) == []


def jump(u: np.ndarray, p: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = 0.5 if p < 0.3 else 1.5
    return a * u, np.array([[a]]), np.zeros(1)


def test_a_jump_of_the_test_function_is_not_a_bifurcation() -> None:
    # x = 0 is a fixed point for every p; mu jumps from 0.5 to 1.5 at p = 0.3 without passing 1
    fam = MapFamily(jump, 1)
    br = branch(fam, np.zeros(1), 0.0, 0.5, SETTINGS)
    (found,) = scan(fam, br, SETTINGS)
    assert found.name == "fold test function jumps (nonsmooth point)"
    assert found.multiplier is None and abs(found.p - 0.3) <= 2 * P_TOL


def test_margin_and_failing_map_end_the_branch_where_they_should() -> None:
    # the lower branch x = (1 - sqrt(1 - 4c)) / 2 reaches x = -0.4 at c = x - x^2 = -0.56
    fam = MapFamily(quadratic, 1, margins=lambda u, c: {"x + 0.4": float(u[0] + 0.4)})
    br = branch(fam, np.zeros(1), 0.0, -1.0, SETTINGS)
    assert br.end.startswith("x + 0.4 reaches 0 at p = ")
    assert abs(br.points[-1].p - (-0.56)) <= 2 * P_TOL

    def failing(u: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if u[0] < -0.45:
            raise BranchEnd("left the domain")
        return quadratic(u, c)

    br = branch(MapFamily(failing, 1), np.zeros(1), 0.0, -1.0, SETTINGS)
    assert br.end.startswith("left the domain beyond p = ")
    # x = -0.45 at c = -0.6525. The corrector fails once a Newton iterate crosses x = -0.45, and
    # the iterates start on the tangent, a distance of order curvature * step^2 from the branch;
    # the steps shrink with the bracket, so the last good point is p_tol-close (x 10).
    assert abs(br.points[-1].p - (-0.6525)) <= 10 * P_TOL


def test_a_branch_end_is_named_by_the_failure_at_the_located_end() -> None:
    # The map fails for x < -0.45 (the branch's true end, c = -0.6525) and, under another name,
    # for c < -0.66, where only a predictor or corrector iterate overshooting the end can get.
    # The end must be named by the failure where it is located, not by the overshoot that set
    # off its location.
    def two_failures(u: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if c < -0.66:
            raise BranchEnd("overshoot")
        if u[0] < -0.45:
            raise BranchEnd("left the domain")
        return quadratic(u, c)

    overshot = []

    def counted(u: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        overshot.append(c < -0.66)
        return two_failures(u, c)

    br = branch(MapFamily(counted, 1), np.zeros(1), 0.0, -1.0, SETTINGS)
    assert any(overshot)  # the overshoot did happen on the way
    assert br.end.startswith("left the domain beyond p = "), br.end
    assert abs(br.points[-1].p - (-0.6525)) <= 10 * P_TOL


def test_an_iterate_outside_the_domain_is_the_correctors_divergence() -> None:
    # A Newton iterate outside the map's domain (say a negative stiffness) says nothing about
    # the branch: the corrector diverged (the step is retried shorter). A predictor outside
    # the domain ends the branch.
    calls: list[float] = []

    def only_the_predictor(u: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        calls.append(c)
        if len(calls) > 1:
            raise OutsideDomain("nonphysical parameter")
        return quadratic(u, c)

    z_pred, normal = np.array([0.3, 0.0]), np.array([0.0, 1.0])  # F = 0.09 - 0.3 there
    with pytest.raises(NotConverged, match="outside the domain: nonphysical parameter"):
        correct(MapFamily(only_the_predictor, 1), z_pred, normal, SETTINGS)

    def nowhere(u: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise OutsideDomain("nonphysical parameter")

    with pytest.raises(OutsideDomain):
        correct(MapFamily(nowhere, 1), z_pred, normal, SETTINGS)


def test_events_are_located_and_the_branch_goes_on() -> None:
    # x = -0.2 on the lower branch at c = x - x^2 = -0.24
    fam = MapFamily(quadratic, 1, events=lambda u, c: {"x = -0.2": float(u[0] + 0.2)})
    br = branch(fam, np.zeros(1), 0.0, -0.5, SETTINGS)
    assert br.end == "reached p = -0.5"
    (event,) = scan(fam, br, SETTINGS)
    assert event.name == "x = -0.2" and event.multiplier is None
    assert _near(event.p, event.bracket, -0.24)


@pytest.mark.parametrize("bad", [{"ds": 0.0}, {"ds": 1.0, "ds_max": 0.1}])
def test_settings_validate(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        ContinuationSettings(**bad)
