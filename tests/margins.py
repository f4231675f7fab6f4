"""Tolerance checks that remember how close they came: ``assert_within(value, tol)`` asserts
``value <= tol`` and records the worst ``value / tol`` of each (test, check), so that
``pytest --margins`` lists the checks that came within a factor of ten of their tolerance."""

from __future__ import annotations

import math
import os

EPS = 2.220446049250313e-16  # float64 machine epsilon, the unit of the round-off bounds

# (test id, check) -> (value, tolerance) of the call with the largest value / tolerance
RECORDS: dict[tuple[str, str], tuple[float, float]] = {}


def ratio(value: float, tol: float) -> float:
    """value / tol, infinite where a tolerance of zero is not met exactly."""
    if tol > 0:
        return value / tol
    return 0.0 if value == 0 else math.inf


def assert_within(value: float, tol: float, what: str) -> None:
    """Assert ``value <= tol`` (NaN fails) and record the margin under ``what``."""
    value, tol = float(value), float(tol)
    test = os.environ.get("PYTEST_CURRENT_TEST", "?").rsplit(" ", 1)[0]
    worst = RECORDS.get((test, what))
    if worst is None or not ratio(value, tol) <= ratio(*worst):
        RECORDS[(test, what)] = (value, tol)
    assert value <= tol, f"{what}: {value:.6g} > tolerance {tol:.6g}"
