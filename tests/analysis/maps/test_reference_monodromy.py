"""Orbit, monodromy and Floquet labels of the reference model.

The paper's DP (variational equations + saltation matrices, eqs. 26-27) against central finite
differences of the same Poincaré map for cases A, B, C; the orbit residual; the structure of
the spectrum; the labelling by d mu / d P_sigma (eq. 28) against P_sigma = 0; the CLI.
"""

from __future__ import annotations

import functools
import json
from typing import Any, NamedTuple

import numpy as np
import pytest
from margins import assert_within
from scipy.optimize import linear_sum_assignment

from mjhop.analysis.cli import main
from mjhop.analysis.floquet.monodromy import (
    Monodromy,
    default_method,
    linearize,
    map_many,
    monodromy,
)
from mjhop.analysis.floquet.multipliers import NONTRIVIAL_COORDS, Floquet, analyse, match
from mjhop.analysis.floquet.orbit import NoOrbitError, Orbit, periodic_orbit
from mjhop.analysis.maps.poincare import CONTACT_COORDS, K_V, SECTION_COORDS, StrideInfo
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.analysis.maps.reference.variational import linearize as linearize_reference
from mjhop.params import CASES, Gains

pytestmark = pytest.mark.slow


class Analysed(NamedTuple):
    model: ReferenceMap
    orbit: Orbit
    saltation: Monodromy
    fd: Monodromy


@functools.cache
def analysed(case: str) -> Analysed:
    model = ReferenceMap.load(CASES[case].v_d)
    orbit = periodic_orbit(model)
    return Analysed(model, orbit, monodromy(model, orbit), monodromy(model, orbit, "fd"))


def on_section(DP: np.ndarray) -> np.ndarray:
    """DP with the contact columns zeroed, as finite differences leave them."""
    out = DP.copy()
    out[:, list(CONTACT_COORDS)] = 0.0
    return out


@pytest.mark.parametrize("case", "ABC")
def test_orbit_residual_and_speed(case: str) -> None:
    a = analysed(case)
    # Newton stops at residual <= 1e-9 (periodic_orbit's tol); the rest, measured: >= 500x
    assert_within(a.orbit.residual, 1e-9, "orbit residual")
    assert_within(abs(a.orbit.info.speed - CASES[case].v_d), 1e-9, "speed - v_d")
    assert_within(abs(a.orbit.info.sigma), 1e-9, "sigma")
    shift = a.orbit.info.speed * a.orbit.info.period
    assert_within(abs(a.orbit.shift - shift), 1e-9, "shift")


@pytest.mark.parametrize("case", "ABC")
def test_saltation_equals_finite_differences(case: str) -> None:
    a = analysed(case)
    DP_s, DP_fd = on_section(a.saltation.DP), a.fd.DP
    assert_within(np.abs(DP_s - DP_fd).max(), 1e-6 * np.abs(DP_s).max(), "DP")
    dDP_s = on_section(a.saltation.dDP_dPsigma)
    assert_within(np.abs(dDP_s - a.fd.dDP_dPsigma).max(), 1e-6 * np.abs(dDP_s).max(), "dDP")
    fl_s, fl_fd = analyse(a.saltation), analyse(a.fd)
    order, difference = match(fl_s.multipliers, fl_fd.multipliers)
    assert_within(difference, 1e-5, "mu")
    assert [m.label for m in fl_s.multipliers] == [fl_fd.multipliers[j].label for j in order]


@pytest.mark.parametrize("case", "ABC")
def test_spectrum_translation_four_structural_zeros_eight_others(case: str) -> None:
    a = analysed(case)
    fl = analyse(a.saltation)
    mu = np.array([m.mu for m in fl.multipliers])
    # measured margins: |mu| 3500x, translation exact, structural zeros 160x (6e-13)
    eig = np.sort(np.abs(np.linalg.eigvals(a.saltation.DP)))
    assert_within(np.abs(np.sort(np.abs(mu)) - eig).max(), 1e-9, "|mu| vs eigvals")
    (translation,) = fl.of("translation")
    assert_within(abs(translation.mu - 1.0), 1e-12, "translation mu - 1")
    structural = fl.of("structural")
    assert len(structural) == 4
    assert_within(max(abs(m.mu) for m in structural), 1e-10, "structural mu")
    controlled, internal = fl.of("controlled"), fl.of("internal")
    assert len(controlled) + len(internal) == 8
    assert len(controlled) == 2 and controlled[0].mu == pytest.approx(np.conj(controlled[1].mu))
    assert min(m.dmu_dPsigma for m in controlled) > max(m.dmu_dPsigma for m in internal)
    assert min(abs(m.mu) for m in internal) > 1e-4  # all eight well away from the zeros
    assert fl.internal_stable and fl.orbit_stable  # the paper's result: stable for A, B, C


def test_contact_columns_carry_no_multiplier() -> None:
    """Full finite-difference columns of z_A, xdot_A, zdot_A (one-sided where the tiptoe must
    not start inside the ground) leave the multipliers unchanged: their rows are zero."""
    a = analysed("B")
    x, h = a.orbit.x_hat, 1e-5
    x_next, _ = a.model(x)
    starts = []
    for j in CONTACT_COORDS:
        y = x.copy()
        y[j] += h
        starts.append(y)
    columns = [(y_next - x_next) / h for y_next, _ in map_many(a.model, starts, workers=1)]
    full = a.fd.DP.copy()
    full[:, list(CONTACT_COORDS)] = np.column_stack(columns)
    assert np.abs(full[list(CONTACT_COORDS)]).max() == 0.0
    assert min(np.abs(c).max() for c in columns) > 1e-2  # the columns themselves are not zero
    mu_full, mu_fd = np.linalg.eigvals(full), np.linalg.eigvals(a.fd.DP)
    rows, cols = linear_sum_assignment(np.abs(mu_full[:, None] - mu_fd[None, :]))
    # zero rows: the same spectrum, measured equal (1e-10 leaves any LAPACK its round-off)
    assert_within(np.abs(mu_full[rows] - mu_fd[cols]).max(), 1e-10, "mu with contact columns")


def test_eq_27_has_multiplier_one_where_DP_has_the_section_zero() -> None:
    a = analysed("B")
    lin = linearize_reference(a.model, a.orbit.x_hat)
    mu_27 = np.linalg.eigvals(lin.Phi_27)
    mu_DP = np.append(np.linalg.eigvals(lin.DP), 1.0)
    rows, cols = linear_sum_assignment(np.abs(mu_27[:, None] - mu_DP[None, :]))
    assert_within(np.abs(mu_27[rows] - mu_DP[cols]).max(), 1e-8, "mu of eq. 27 vs DP")
    assert np.sum(np.abs(mu_27 - 1) < 1e-8) == 2  # translation and the flow direction


def _track(A0: np.ndarray, dA: np.ndarray, start: float, stop: float, steps: int = 400) -> list:
    """Multipliers of A0 + P dA followed continuously from P = start to P = stop."""
    mu = np.linalg.eigvals(A0 + start * dA)
    for P in np.linspace(start, stop, steps)[1:]:
        new = np.linalg.eigvals(A0 + P * dA)
        _, cols = linear_sum_assignment(np.abs(mu[:, None] - new[None, :]))
        mu = new[cols]
    return list(mu)


def test_controlled_multiplier_is_the_one_P_sigma_moves() -> None:
    """At P_sigma = 0 on the P_sigma = 0.2 orbit the K_v direction is neutral (mu = 1); the
    multiplier labelled controlled at 0.2 is the one that goes there."""
    a = analysed("A")
    zero = a.model.with_gains(Gains().with_(P_sigma=0.0))
    x_next, info, DP0 = linearize(zero, a.orbit.x_hat, "saltation")
    assert isinstance(info, StrideInfo)
    # measured: the orbit 2e-12 (500x), the K_v row and the linearity in P_sigma exact
    assert_within(np.abs(x_next - a.orbit.x_hat)[1:].max(), 1e-9, "orbit at P_sigma = 0")
    assert_within(np.abs(DP0.DP[K_V] - np.eye(13)[K_V]).max(), 1e-12, "K_v row")  # e_Kv^T
    P = a.model.gains.P_sigma
    linear = DP0.DP + P * a.saltation.dDP_dPsigma
    assert_within(np.abs(a.saltation.DP - linear).max(), 1e-10, "DP linear in P_sigma")
    idx = np.ix_(NONTRIVIAL_COORDS, NONTRIVIAL_COORDS)
    A0, dA = DP0.DP[idx], a.saltation.dDP_dPsigma[idx]
    start = np.linalg.eigvals(A0 + P * dA)
    end = _track(A0, dA, P, 0.0)
    fl: Floquet = analyse(a.saltation)
    controlled = [m.mu for m in fl.of("controlled")]
    neutral = [i for i, mu in enumerate(end) if abs(mu - 1) < 1e-9]
    assert len(neutral) == 1
    assert_within(min(abs(start[neutral[0]] - mu) for mu in controlled), 1e-9, "tracked mu")
    for m in fl.of("internal"):
        i = int(np.argmin(np.abs(start - m.mu)))
        assert abs(end[i] - 1) > 0.1


def test_variational_integration_is_converged_on_the_state_grid() -> None:
    a = analysed("B")
    one = linearize_reference(a.model, a.orbit.x_hat).DP
    two = linearize_reference(a.model, a.orbit.x_hat, substeps=2).DP
    assert_within(np.abs(one - two).max(), 1e-9 * np.abs(one).max(), "DP substeps 1 vs 2")


def test_no_orbit_errors_name_v_d_and_the_reason() -> None:
    model = analysed("B").model
    with pytest.raises(NoOrbitError, match=r"v_d = \+0 m/s: no convergence after 1 Newton steps"):
        periodic_orbit(model, settle_tols=(10.0,), max_newton=1)
    with pytest.raises(NoOrbitError, match=r"v_d = \+5 m/s: ill-posed") as exc:
        periodic_orbit(ReferenceMap.load(5.0))
    assert exc.value.v_d == 5.0


def test_fd_monodromy_is_bit_identical_for_any_number_of_workers() -> None:
    a = analysed("C")
    one = linearize(a.model, a.orbit.x_hat, "fd", workers=1)[2]
    assert np.array_equal(one.DP, a.fd.DP) and np.array_equal(one.dDP_dPsigma, a.fd.dDP_dPsigma)


def test_saltation_is_chosen_by_the_protocol_not_the_type() -> None:
    """Any map whose ``linearize`` is not None gets the saltation DP (the same numbers as the
    reference model's, bit for bit); one whose ``linearize`` is None is refused."""

    class Wrapped:
        def __init__(self, inner: ReferenceMap, linearizes: bool) -> None:
            self.inner, self.params, self.gains, self.v_d = (
                inner,
                inner.params,
                inner.gains,
                inner.v_d,
            )
            self.fd_coords = inner.fd_coords
            self.linearizes = linearizes

        @property
        def linearize(self) -> Any:
            return self.inner.linearize if self.linearizes else None

        def __call__(self, x: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
            return self.inner(x)

        def with_gains(self, gains: Gains) -> Wrapped:
            return Wrapped(self.inner.with_gains(gains), self.linearizes)

    a = analysed("B")
    assert default_method(Wrapped(a.model, True)) == "saltation"
    wrapped = monodromy(Wrapped(a.model, True), a.orbit, "saltation")
    assert np.array_equal(wrapped.DP, a.saltation.DP)
    assert default_method(Wrapped(a.model, False)) == "fd"
    with pytest.raises(ValueError, match="needs a map that linearises itself"):
        monodromy(Wrapped(a.model, False), a.orbit, "saltation")


def test_cli_floquet_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["floquet", "--case", "B", "--model", "reference", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"v_d", "parameters", "models"} and doc["v_d"] == 0.0
    assert doc["parameters"]["P_sigma"] == 0.2 and doc["parameters"]["k_B"] == 600.0
    r = doc["models"]["reference"]
    for key in ("period", "residual", "multipliers", "fd_multipliers", "fd_vs_saltation"):
        assert key in r
    for key in ("max_internal_abs", "internal_stable", "orbit_stable", "seconds"):
        assert key in r
    assert len(r["multipliers"]) == len(r["fd_multipliers"]) == 13
    for m in r["multipliers"] + r["fd_multipliers"]:
        assert set(m) == {"re", "im", "abs", "dmu_dPsigma", "label"}
    assert_within(r["residual"], 1e-9, "residual")  # Newton's tol: by construction
    assert_within(r["fd_vs_saltation"], 1e-5, "fd_vs_saltation")
    assert r["internal_stable"] is True and r["orbit_stable"] is True
    assert [m["label"] for m in r["multipliers"]].count("structural") == 4
    assert_within(abs(analysed("B").orbit.info.period - r["period"]), 1e-9, "period")


def test_cli_floquet_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["floquet", "--speed", "-0.3"]) == 0
    out = capsys.readouterr().out
    for word in ("period", "residual", "required friction", "controlled", "internal_stable"):
        assert word in out


def test_cli_speed_without_orbit_names_v_d(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["floquet", "--speed", "5", "--model", "reference"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "v_d = +5 m/s" in err[0] and "error" in err[0]


@pytest.mark.parametrize(
    "argv", [["floquet", "--speed", "nan"], ["floquet"], ["floquet", "--case", "D"]]
)
def test_cli_argument_errors_are_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_section_coordinates_are_the_ten_along_the_section() -> None:
    assert sorted(SECTION_COORDS + CONTACT_COORDS) == list(range(13))
    assert set(NONTRIVIAL_COORDS) == set(SECTION_COORDS) - {0}
