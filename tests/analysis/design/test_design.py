"""Gain design: continuation of candidates, multiplier sensitivities, the scaled space, the
optimiser's determinism, and the committed designed gains against an independent solve."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from mjhop.analysis.continuation.branches import orbit_at
from mjhop.analysis.continuation.family import Setting
from mjhop.analysis.design import gains as design
from mjhop.analysis.floquet.multipliers import ANALYSED_COORDS
from mjhop.analysis.maps.poincare import X_A
from mjhop.params import GAIN_NAMES, Gains, SettingError, asset, load_gains

V_D = 0.3


@pytest.fixture(scope="module")
def start() -> design.SpeedPoint:
    return design.first_candidate("reference", [V_D], Gains()).points[0]


def test_continued_orbit_is_the_homotopy_orbit(start: design.SpeedPoint) -> None:
    """Newton from the previous candidate's orbit and the homotopy from the known default
    orbit (two independent paths) land on the same orbit."""
    target = Gains().with_(P_Pi=0.0045, D_r=30.0, E0=690.0)
    moved = design.continue_point("reference", start, Gains(), target)
    changes = {"P_Pi": 0.0045, "D_r": 30.0, "E0": 690.0}
    x_hom = orbit_at("reference", Setting(V_D, changes))[0]
    # x_A is cyclic (the phase of the relative orbit): compared without it. Both are Newton-
    # converged to max |P(x) - x| <= 1e-9; (DP - I)^-1 amplifies that by cond <= ~1e2 here
    # (|mu| <= 0.95), so they agree to ~1e-7; measured 2e-11
    others = [j for j in range(13) if j != X_A]
    assert np.max(np.abs(moved.x_hat[others] - x_hom[others])) < 1e-7
    assert moved.worst != start.worst  # the gains did move the multipliers


def test_sensitivity_to_P_sigma_is_the_eigenvalue_derivative(start: design.SpeedPoint) -> None:
    """d|mu|/d ln P_sigma by central differences of continued orbits against the exact
    u^H dDP v / (u^H v) (DP is affine in P_sigma and the orbit does not depend on it)."""
    mu0 = start.floquet.of("controlled")[0].mu
    fd = design.sensitivities("reference", start, Gains(), mu0)["P_sigma"]
    idx = list(ANALYSED_COORDS)
    A = start.mono.DP[np.ix_(idx, idx)]
    dA = start.mono.dDP_dPsigma[np.ix_(idx, idx)]
    w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    k = int(np.argmin(np.abs(w - mu0)))
    dmu = (vl[:, k].conj() @ dA @ vr[:, k]) / (vl[:, k].conj() @ vr[:, k])
    exact = Gains().P_sigma * float(np.real(np.conj(w[k]) * dmu)) / abs(w[k])
    # the central difference's truncation is O(rel_step^2) = 1e-6 relative; measured 3e-7
    assert fd == pytest.approx(exact, rel=1e-4, abs=1e-6)


def test_space_round_trip_and_bounds() -> None:
    space = design.Space(GAIN_NAMES, Gains())
    y = space.y(Gains())
    assert np.all((y > 0) & (y < 1))  # the paper's gains lie inside every bound
    back = space.gains(y).as_dict()
    for n in GAIN_NAMES:  # exp(log) round trip: a few ulp
        assert back[n] == pytest.approx(getattr(Gains(), n), rel=1e-13)
    ends = space.gains(np.ones(len(GAIN_NAMES)))
    assert all(getattr(ends, n) == pytest.approx(design.BOUNDS[n].hi) for n in GAIN_NAMES)


@pytest.mark.parametrize(("text", "named"), [("P,K_x", "K_x"), ("P,P", "twice")])
def test_bad_names_are_rejected(text: str, named: str) -> None:
    with pytest.raises(SettingError, match=named):
        design.parse_names(text)


def test_start_outside_its_bounds_is_rejected() -> None:
    with pytest.raises(SettingError, match="P_sigma=2.0"):
        design.Space(("P_sigma",), Gains(P_sigma=2.0))


def _run(start: design.SpeedPoint) -> design.Candidate:
    space = design.Space(("P_Pi", "D_r"), Gains())
    designer = design.Designer(space, design.Candidate(Gains(), (start,)))
    return design.optimise(designer, max_evals=12, restarts=0)


def test_optimiser_is_deterministic_and_improves(start: design.SpeedPoint) -> None:
    a, b = _run(start), _run(start)
    assert a.gains == b.gains and a.objective == b.objective  # same binary, same numbers
    # 12 evaluations in (P_Pi, D_r) lower J measurably (the controlled pair's sensitivity to
    # ln P_Pi is about -0.3)
    assert a.objective < start.worst - 0.01


def test_committed_design_against_an_independent_solve() -> None:
    """The designed gains file's recorded J, recomputed by homotopy from the default orbit at
    each speed (not the design's chain of candidates), beats the paper's gains."""
    path = asset("gains_designed.json")
    gains = load_gains(path)
    note = json.loads(path.read_text())["note"]
    changes = {k: v for k, v in gains.as_dict().items() if v != getattr(Gains(), k)}
    worst = 0.0
    for v in note["speeds"]:
        x = orbit_at("reference", Setting(v, changes))[0]
        worst = max(worst, design.speed_point("reference", v, gains, x).worst)
    # the orbits agree to ~1e-7 (test above) and |mu| is well conditioned (no defective pair
    # at the design): |mu| to ~1e-6
    assert worst == pytest.approx(note["J_after"], abs=1e-5)
    assert worst < note["J_before"] - 0.1


def test_gsn_objective_is_the_robustness_gsn(start: design.SpeedPoint) -> None:
    """The ``gsn`` objective's speed GSN at the design's continued orbit equals the GSN of
    :mod:`mjhop.analysis.robustness.gsn` at the orbit found from the drop (two orbit paths; both
    Newton-converged
    to 1e-9, and the GSN is a smooth function of the orbit, so they agree to ~1e-7 of it)."""
    from mjhop.analysis.maps.reference.model import ReferenceMap
    from mjhop.analysis.robustness import gsn

    got = design.speed_gsn(start, Gains())
    model = ReferenceMap.load(V_D)
    lin = gsn.linear_stride_map(model, gsn.reference_orbit(V_D, model))
    k = gsn.INDICATORS.index("speed")
    for d in gsn.DISTURBANCES:
        want = float(lin.gsn(d)[k])
        assert want > 0 and abs(got[d] - want) < 1e-6 * want, (d, got[d], want)


def test_gsn_objective_is_relative_to_the_start(start: design.SpeedPoint) -> None:
    cand = design.Candidate(Gains(), (start,))
    designer = design.Designer(design.Space(("P_sigma",), Gains()), cand, objective_name="gsn")
    assert designer.value(designer.start) == 1.0  # x / x for finite positive x
    moved = designer.evaluate(designer.space.y(Gains().with_(P_sigma=0.15)))
    ratio = [moved.gsn[0][d] / designer.start.gsn[0][d] for d in moved.gsn[0]]
    assert designer.value(moved) == max(ratio) and max(ratio) != 1.0
    with pytest.raises(SettingError, match="objective 'hinf'"):
        design.Designer(design.Space(("P_sigma",), Gains()), cand, objective_name="hinf")
