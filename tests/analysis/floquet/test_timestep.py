"""The rigid engine's time step against the reference model (:mod:`mjhop.analysis.floquet.timestep`,
``docs/rigid_dt.json``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mjhop.analysis.floquet.compare import solve
from mjhop.analysis.floquet.timestep import TOLERANCE, largest_within, rigid_vs_reference
from mjhop.analysis.maps.reference.model import ReferenceMap
from mjhop.params import CASES, Gains
from mjhop.sim.rigid import RIGID_DT

TABLE = json.loads((Path(__file__).parents[3] / "docs" / "rigid_dt.json").read_text())


def test_the_engine_runs_at_the_tables_choice() -> None:
    assert TABLE["tolerance"] == TOLERANCE == 0.01
    assert TABLE["chosen_dt"] == RIGID_DT
    assert largest_within(TABLE["cases"], TOLERANCE) == RIGID_DT


def test_largest_within_stops_at_the_first_failure() -> None:
    rows = [{"dt": 1.0, "max_nontrivial_diff": 0.001}, {"dt": 2.0, "no_orbit": "x"},
            {"dt": 3.0, "max_nontrivial_diff": 0.001}]  # fmt: skip
    assert largest_within({"A": {"rows": rows}}, 0.01) == 1.0
    other = [{"dt": 1.0, "max_nontrivial_diff": 0.02}, *rows[1:]]
    assert largest_within({"A": {"rows": rows}, "B": {"rows": other}}, 0.01) is None


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_slip_tests_friction_requirement_converges_at_first_order(name: str) -> None:
    """The engine's max |lambda_x| / lambda_z on its orbit (sampled at its steps) against the
    reference model's required friction: the error of a first-order method halves with dt, so
    e(2e-4) / e(1e-4) is 2 up to an O(dt) term (measured 1.98-2.00 at A, B, C; asserted
    1.8-2.2)."""
    case = TABLE["cases"][name]
    rows = {r["dt"]: r for r in case["rows"]}
    error = {dt: rows[dt]["required_friction"] - case["reference_required_friction"]
             for dt in (1e-4, 2e-4)}  # fmt: skip
    assert 1.8 <= error[2e-4] / error[1e-4] <= 2.2


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_the_rigid_multipliers_are_within_001_of_the_reference(name: str) -> None:
    """At RIGID_DT every nontrivial multiplier of the rigid engine is within 0.01 of its match
    in the reference model, and at the sweep's next dt (twice it) not: the error is first order
    in dt (MuJoCo's Euler step, the torques held over a step)."""
    v_d = CASES[name].v_d
    reference = solve(ReferenceMap.load(v_d, Gains()), None, 1)
    at = rigid_vs_reference(v_d, RIGID_DT, reference, Gains())
    assert at["max_nontrivial_diff"] <= TOLERANCE
    rows = {r["dt"]: r for r in TABLE["cases"][name]["rows"]}
    assert at["max_nontrivial_diff"] == pytest.approx(
        rows[RIGID_DT]["max_nontrivial_diff"], rel=1e-6
    )
    dts = sorted(rows)
    coarser = dts[dts.index(RIGID_DT) + 1]
    assert rigid_vs_reference(v_d, coarser, reference, Gains())["max_nontrivial_diff"] > TOLERANCE
