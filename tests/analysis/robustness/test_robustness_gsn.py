"""The gait sensitivity norm (mjhop.analysis.robustness.gsn) on the reference model, case A (v_d =
+0.5 m/s).

The linear response (saltation DP, central-difference inputs) against a brute-force estimate:
the nonlinear stride map iterated after disturbances of +-size, differenced. The two share only
the stride map; the brute force finds the orbit after the step by Newton anew.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.analysis.maps.reference.hybrid import stride
from mjhop.analysis.robustness import gsn

pytestmark = pytest.mark.slow

#: Strides compared (both truncated here; the response has decayed to about 0.91^25 = 0.1).
STRIDES = 25


@pytest.fixture(scope="module")
def case_a() -> tuple[ReferenceMap, gsn.LinearStrideMap]:
    model = ReferenceMap.load(0.5)
    return model, gsn.linear_stride_map(model, gsn.reference_orbit(0.5, model))


# Brute-force sizes: the step's response is strongly nonlinear (the central difference's
# cubic error measured 2.3e-3 relative at 1 mm, 2.3e-5 at 0.1 mm: scaling as size^2), so
# 0.01 mm; the push's 6e-7 at 0.1 N s.
@pytest.mark.parametrize(("disturbance", "size"), [("step", 1e-5), ("push", 0.1)])
def test_gsn_matches_brute_force(case_a: tuple, disturbance: str, size: float) -> None:
    model, lin = case_a
    brute = gsn.brute_force_response(model, lin.orbit, disturbance, size, STRIDES)
    linear = lin.response(disturbance, STRIDES)
    scale = np.linalg.norm(linear, axis=0)
    # per indicator, the 2-norm over the strides of the difference relative to the GSN;
    # tolerance 3e-4: measured margin 130x or more (worst 2.3e-6, the push's period)
    rel = np.linalg.norm(brute - linear, axis=0) / scale
    for name, r in zip(gsn.INDICATORS, rel, strict=True):
        assert_within(r, 3e-4, f"{disturbance} {name}: |brute - linear| / GSN")


def test_response_decays_and_steady_speed_is_v_d(case_a: tuple) -> None:
    """The step's response runs until it has decayed, and the mean speed on the gait after the
    step is v_d again (the speed loop's integral action, eq. 22: sigma = 0 on any orbit)."""
    _, lin = case_a
    r = lin.response("step")
    assert len(r) < gsn.MAX_STRIDES
    dx, dg = lin.steady_step()
    # dg/dh of the speed: zero to the central difference's accuracy (H_STEP = 3e-6 m, stride
    # accuracy 1e-12 m/s: 1e-12 / 3e-6 = 3e-7 m/s per m, times a 100 margin)
    assert_within(abs(dg[gsn.INDICATORS.index("speed")]), 3e-5, "steady d speed / dh")
    assert np.all(np.isfinite(dx))


@pytest.mark.parametrize("h", [-0.02, 0.01])
def test_reference_touchdown_lands_on_the_step(case_a: tuple, h: float) -> None:
    """The reference flight of the stride landing on a step ends on z_A = h, and the stance
    starts there (impact reset) and stays there (the tiptoe pinned)."""
    model, lin = case_a
    fields = replace(model.fields, ground=h)
    rec = stride(fields, lin.orbit.x_hat, model.tol, start_ground=0.0)
    # the event is a root of the dense output's z_A - h, located in time to 4 eps (brentq's
    # xtol in scipy's event finder): |z_A - h| <= 4 eps t |zdot_A|, here < 1e-15; 10x that
    eps = np.finfo(float).eps
    t, zdot = rec.flight.duration, abs(rec.flight.X_end[7])
    assert_within(abs(rec.flight.X_end[1] - h), 10 * 4 * eps * (1 + t) * zdot, "z_A - h")
    assert rec.stance.X_end[1] == h and rec.x_next[1] == h
