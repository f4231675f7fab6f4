"""The closed loop of the stride feedback as a Poincaré map: MuJoCo's simulator option equals
the generic wrapper bit for bit; the reference model's closed-loop DP (saltation A, FD in the
gains, A - B K) equals the finite-difference DP of the closed-loop map within a derived
tolerance."""

from __future__ import annotations

import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.design.feedback import INPUTS, Weights, linear_model, lqr, u_scale
from mjhop.analysis.floquet.monodromy import FD_EPS, monodromy
from mjhop.analysis.floquet.orbit import periodic_orbit
from mjhop.analysis.maps.feedback import ClosedLoopMap
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.analysis.maps.poincare import CONTACT_COORDS
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.feedback import StrideFeedback
from mjhop.gait import GaitTable
from mjhop.params import Gains


def _law(x_star: np.ndarray, K: np.ndarray, v_d: float) -> StrideFeedback:
    zero = StrideFeedback.zero(INPUTS, (v_d - 0.1, v_d + 0.1), np.array([x_star, x_star]), Gains())
    box = 0.5 * u_scale(Gains(), INPUTS)
    return StrideFeedback(zero.inputs, zero.nodes, np.array([K, K]), zero.x_star, zero.u_star, box)


def test_mujoco_option_is_the_wrapper_bit_for_bit() -> None:
    v_d = 0.2
    x_star = GaitTable.load(Gains()).state(v_d)
    K = np.zeros((len(INPUTS), 13))
    K[0, 9], K[1, 11], K[2, 10], K[4, 8] = 0.01, 3.0, 20.0, 300.0
    fb = _law(x_star, K, v_d)
    x0 = x_star + np.r_[np.zeros(8), 0.1, 0.2, -0.1, 0.5, 0.0]
    a, _ = MuJoCoMap(Gains(), v_d, feedback=fb)(x0)
    b, _ = ClosedLoopMap(MuJoCoMap(Gains(), v_d), fb)(x0)
    assert a.tobytes() == b.tobytes()


def test_zero_feedback_map_is_the_open_loop_map() -> None:
    v_d = 0.2
    x_star = GaitTable.load(Gains()).state(v_d)
    fb = _law(x_star, np.zeros((len(INPUTS), 13)), v_d)
    x0 = x_star + np.r_[np.zeros(8), 0.1, 0.0, 0.0, 0.3, 0.0]
    a, _ = MuJoCoMap(Gains(), v_d, feedback=fb)(x0)
    b, _ = MuJoCoMap(Gains(), v_d)(x0)
    assert a.tobytes() == b.tobytes()


@pytest.mark.slow
def test_reference_closed_loop_dp_matches_finite_differences() -> None:
    """DP_cl = A - B K (saltation A, central differences in the gains) against central
    differences of the closed-loop map itself. Tolerance: the FD monodromy's error on this
    model is at most 7.7e-9 max|DP| at FD_EPS (floquet/monodromy.py), and B's columns are
    central differences with the same relative step, so both sides carry an error of order
    FD_EPS^2 (truncation) + 1e-12 / FD_EPS (the stride's tolerance over the step) relative to
    max|A| + max|B| |K|_inf; the bound takes 100x the monodromy's measured 7.7e-9."""
    v_d = 0.0
    ref = ReferenceMap.load(v_d)
    x0 = GaitTable.load(Gains()).state(v_d)
    x0[list(CONTACT_COORDS)] = 0.0
    orbit = periodic_orbit(ref, x0, workers=1)
    lin = linear_model(ref, orbit, INPUTS, workers=1)
    K, _, _ = lqr(lin, u_scale(Gains(), INPUTS), Weights(r=1e-2, iterations=2))
    cl = ClosedLoopMap(ref, _law(orbit.x_hat, K, v_d))
    assert cl.linearize is not None
    designed = cl.linearize(orbit.x_hat).DP
    fd = monodromy(cl, orbit, "fd", workers=1).DP
    assert FD_EPS == 3e-6  # the step the measured 7.7e-9 belongs to
    scale = np.abs(lin.A).max() + np.abs(lin.B).max() * np.abs(K).sum(axis=1).max()
    cols = list(ref.fd_coords)
    err = np.abs(designed[:, cols] - fd[:, cols]).max()
    assert_within(err, 100 * 7.7e-9 * scale, "closed-loop DP: A - B K vs FD of the closed loop")
