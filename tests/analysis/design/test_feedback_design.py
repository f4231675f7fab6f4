"""The stride feedback's design: the closed-loop DP each method predicts (A - B K from MuJoCo's
finite differences; for the minimax design also A_ref - B_ref K from the reference model's
saltation) equals the finite-difference DP of the closed-loop map."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.design import minimax as mm
from mjhop.analysis.design.feedback import (
    DEV_SCALE,
    INPUTS,
    Linear,
    Weights,
    lqr,
    minimax_starts,
    node_feedback,
    node_models,
    reference_orbit,
    u_scale,
)
from mjhop.analysis.floquet.monodromy import linearize
from mjhop.analysis.maps.feedback import ClosedLoopMap
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.gait import GaitTable
from mjhop.params import Gains

V_D = 0.0


@pytest.fixture(scope="module")
def models() -> Iterator[tuple[Linear, Linear]]:
    gains = Gains()
    lin, ref = node_models(V_D, gains, INPUTS, GaitTable.load(gains), workers=2)
    assert ref is not None
    yield lin, ref


@pytest.fixture(scope="module")
def gains_K(models: tuple[Linear, Linear]) -> dict[str, np.ndarray]:
    """K of each method at V_D (the minimax design shortened: one start, two temperatures)."""
    lin, ref = models
    scale = u_scale(Gains(), INPUTS)
    problem = mm.Problem((lin.A, ref.A), (lin.B, ref.B), scale, DEV_SCALE, Weights().k_max)
    starts = minimax_starts(lin, ref, scale, Weights(), None)[2:]  # the average's LQR
    short = mm.Options(taus=(0.02, 0.005), maxiter=100)
    return {"lqr": lqr(lin, scale, Weights())[0], "minimax": mm.minimax(problem, starts, short).K}


@pytest.mark.slow
@pytest.mark.parametrize("method", ["lqr", "minimax"])
def test_mujoco_design_dp_matches_the_closed_loop(
    method: str, models: tuple[Linear, Linear], gains_K: dict[str, np.ndarray]
) -> None:
    """Tolerance: the event-located MuJoCo map's central differences plateau to about seven
    digits (DESIGN.md, "Event location"), so each side carries a relative error of about 1e-7
    of max|A| + max|B| |K|_inf; the bound is ten times that."""
    lin, _ = models
    gains = Gains()
    K = gains_K[method]
    fb = node_feedback(INPUTS, V_D, K, lin.x_star, gains, u_scale(gains, INPUTS))
    measured = linearize(MuJoCoMap(gains, V_D, feedback=fb), lin.x_star, "fd", workers=2)[2].DP
    size = np.abs(lin.A).max() + np.abs(lin.B).max() * np.abs(K).sum(axis=1).max()
    err = np.abs(lin.A - lin.B @ K - measured).max()
    assert_within(err, 1e-6 * size, "MuJoCo closed-loop DP: A - B K vs FD of the closed loop")


@pytest.mark.slow
def test_minimax_reference_prediction_matches_the_closed_loop(
    models: tuple[Linear, Linear], gains_K: dict[str, np.ndarray]
) -> None:
    """The minimax design's reference closed loop A_ref - B_ref K (the linear model it
    optimises) against central differences of the reference closed-loop map about its own
    orbit. Tolerance as tests/analysis/maps/test_feedback_map.py: 100x the FD monodromy's
    measured 7.7e-9 relative to max|A| + max|B| |K|_inf."""
    lin, ref = models
    gains = Gains()
    K = gains_K["minimax"]
    found = reference_orbit(gains, V_D, lin.x_star)
    assert found is not None
    ref_map, orbit = found
    fb = node_feedback(INPUTS, V_D, K, orbit.x_hat, gains, u_scale(gains, INPUTS))
    cl = ClosedLoopMap(ref_map, fb)
    fd = linearize(cl, orbit.x_hat, "fd", workers=1)[2].DP
    cols = list(ref_map.fd_coords)
    size = np.abs(ref.A).max() + np.abs(ref.B).max() * np.abs(K).sum(axis=1).max()
    err = np.abs((ref.A - ref.B @ K)[:, cols] - fd[:, cols]).max()
    assert_within(err, 100 * 7.7e-9 * size, "reference closed loop: A - B K vs FD")
