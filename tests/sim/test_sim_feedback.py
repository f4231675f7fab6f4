"""The stride feedback in the simulator: a feedback that does nothing (K = 0, u* = the gains)
gives the open-loop run bit for bit on both backends; a nonzero one acts, and the two
backends agree on it bit for bit; the box saturates."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.feedback import StrideFeedback
from mjhop.gait import GaitTable
from mjhop.params import Gains
from mjhop.sim import Simulator

INPUTS = ("K_v", "E0", "P_r", "D_r", "P")
V_D = 0.3
HOPS = 4


def _table() -> GaitTable:
    return GaitTable.load(Gains())


def _zero() -> StrideFeedback:
    t = _table()
    nodes = (0.2, 0.4)
    return StrideFeedback.zero(INPUTS, nodes, np.array([t.state(v) for v in nodes]), Gains())


def _run(backend: str, feedback: StrideFeedback | None) -> tuple[bytes, list[float], Simulator]:
    sim = Simulator(Gains(), V_D, backend=backend)
    sim.feedback = feedback
    x0 = _table().state(V_D) + np.r_[np.zeros(8), 0.05, np.zeros(4)]  # th12 rate kicked
    sim.reset(x0)
    res = sim.run(HOPS)
    return sim.x_hat().tobytes(), [s.t_liftoff for s in res.strides], sim


@pytest.mark.parametrize("backend", ["c", "python"])
def test_zero_feedback_is_the_open_loop_bit_for_bit(backend: str) -> None:
    open_loop = _run(backend, None)
    closed = _run(backend, _zero())
    assert closed[0] == open_loop[0] and closed[1] == open_loop[1]
    assert closed[2].applied_gains == Gains()


def _acting() -> StrideFeedback:
    fb = _zero()
    K = np.zeros_like(fb.K)
    K[:, 0, 9] = 0.02  # K_v from the th12 rate (m per rad/s)
    K[:, 1, 11] = 2.0  # E0 from the wheel rate (J per rad/s)
    box = np.array([0.02, 5.0, 50.0, 10.0, 500.0])
    return StrideFeedback(fb.inputs, fb.nodes, K, fb.x_star, fb.u_star, box)


def test_acting_feedback_backends_agree() -> None:
    c = _run("c", _acting())
    py = _run("python", _acting())
    open_loop = _run("c", None)
    assert c[0] == py[0] and c[1] == py[1]
    assert c[0] != open_loop[0]
    assert c[2].applied_gains != Gains()
    assert c[2].landing.last_du is not None


def test_stride_map_is_the_closed_loop() -> None:
    """stride_map with a feedback = the open-loop stride from the corrected start with the
    corrected gains, ending before the next correction."""
    fb = _acting()
    x0 = _table().state(V_D) + np.r_[np.zeros(9), 0.2, 0.0, 0.5, 0.0]
    sim = Simulator(Gains(), V_D)
    sim.feedback = fb
    x_cl, _ = sim.stride_map(x0)
    du, _ = fb.correction(x0, V_D)
    start = x0.copy()
    start[12] += du[0]
    ol = Simulator(fb.corrected_gains(Gains(), du), V_D)
    x_ol, _ = ol.stride_map(start)
    assert x_cl.tobytes() == x_ol.tobytes()
