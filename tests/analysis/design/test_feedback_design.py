"""The stride feedback's design: the closed-loop DP the design predicts (A - B K from MuJoCo's
finite differences) equals the finite-difference DP of the closed-loop MuJoCo map."""

from __future__ import annotations

import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.design.feedback import (
    INPUTS,
    Weights,
    linear_model,
    lqr,
    node_feedback,
    u_scale,
)
from mjhop.analysis.floquet.monodromy import monodromy
from mjhop.analysis.floquet.orbit import periodic_orbit
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.gait import GaitTable
from mjhop.params import Gains


@pytest.mark.slow
def test_mujoco_design_dp_matches_the_closed_loop() -> None:
    """Tolerance: the event-located MuJoCo map's central differences plateau to about seven
    digits (DESIGN.md, "Event location"), so each side carries a relative error of about 1e-7
    of max|A| + max|B| |K|_inf; the bound is ten times that."""
    v_d = 0.0
    gains = Gains()
    pmap = MuJoCoMap(gains, v_d)
    orbit = periodic_orbit(pmap, GaitTable.load(gains).state(v_d), workers=2)
    lin = linear_model(pmap, orbit, INPUTS, workers=2)
    scale = u_scale(gains, INPUTS)
    K, _, _ = lqr(lin, scale, Weights())
    fb = node_feedback(INPUTS, v_d, K, orbit.x_hat, gains, scale)
    measured = monodromy(MuJoCoMap(gains, v_d, feedback=fb), orbit, "fd", workers=2).DP
    size = np.abs(lin.A).max() + np.abs(lin.B).max() * np.abs(K).sum(axis=1).max()
    err = np.abs(lin.A - lin.B @ K - measured).max()
    assert_within(err, 1e-6 * size, "MuJoCo closed-loop DP: A - B K vs FD of the closed loop")
