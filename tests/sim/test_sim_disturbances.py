"""The two disturbances of the simulator: a ground height under the tiptoe and a horizontal
impulse on the upper body."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from margins import EPS, assert_within

from mjhop.control import Phase
from mjhop.params import standing_drop
from mjhop.quantities import com_motion
from mjhop.sim import TOUCHDOWN_TARGET, Event, Simulator

BACKENDS = ["c", "python"]


def _hopping(backend: str, strides: int = 3) -> Simulator:
    sim = Simulator(v_d=0.5, backend=backend)
    sim.reset(standing_drop(sim.params))
    if strides:
        sim.run(strides)
    return sim


def _until(sim: Simulator, event: Event) -> None:
    while (seen := sim.advance(sim.time + 5.0)) is not event:
        assert seen in (None, Event.TOUCHDOWN, Event.LIFTOFF, Event.SPLIT_STANCE), seen


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("h", [-0.004, 0.003])
def test_touchdown_lands_on_the_moved_ground(backend: str, h: float) -> None:
    sim = _hopping(backend)
    sim.ground_height = h
    _until(sim, Event.TOUCHDOWN)
    # the event tolerance: the landing step aims TOUCHDOWN_TARGET below the ground
    assert_within(abs(sim.data.qpos[1] - (h + TOUCHDOWN_TARGET)), -TOUCHDOWN_TARGET, "z_A - h")
    _until(sim, Event.LIFTOFF)
    assert sim.last_impact is not None and sim.fall is None
    # MuJoCo's floor moved too: the tiptoe rests on it as on the ground at 0 (0.1 mm
    # penetration at most on the orbits; the soft contact's scale)
    assert 0.0 < sim.last_impact.penetration < 1e-4


def test_the_ground_at_zero_is_the_default_bit_for_bit() -> None:
    a, b = _hopping("c", 0), _hopping("c", 0)
    b.ground_height = 0.004
    b.ground_height = 0.0
    ra, rb = a.run(3), b.run(3)
    assert ra == rb
    assert a.x_hat().tobytes() == b.x_hat().tobytes()


def test_a_step_down_changes_both_backends_alike() -> None:
    sims = {b: _hopping(b) for b in BACKENDS}
    for sim in sims.values():
        sim.ground_height = -0.004
        sim.run(3)
    assert sims["c"].x_hat().tobytes() == sims["python"].x_hat().tobytes()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("p_x", [2.0, -0.5])
def test_an_impulse_in_flight_changes_the_horizontal_momentum_by_p_x(
    backend: str, p_x: float
) -> None:
    sim = _hopping(backend)
    assert sim.phase is Phase.FLIGHT
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    P0 = sim.mass * com_motion(m, d).xdot_G
    z_dot_before = com_motion(m, d).zdot_G
    sim.apply_impulse(p_x)
    P1 = sim.mass * com_motion(m, d).xdot_G
    nv = m.nv
    H_inv = np.empty((nv, nv))
    mujoco.mj_solveM(m, d, H_inv, np.eye(nv))
    # round-off of the solve H^-1 J^T p read back as a momentum: cond(H) eps (|P| + |p|)
    tol = np.linalg.cond(H_inv) * EPS * (abs(P0) + abs(p_x))
    assert_within(abs(P1 - P0 - p_x), tol, "momentum change - p_x")
    # a horizontal impulse leaves the vertical momentum alone
    assert_within(abs(com_motion(m, d).zdot_G - z_dot_before) * sim.mass, tol, "vertical")


def test_an_impulse_in_stance_matches_between_backends() -> None:
    x = []
    for backend in BACKENDS:
        sim = _hopping(backend)
        _until(sim, Event.TOUCHDOWN)
        sim.advance(sim.time + 0.05)
        assert sim.phase is Phase.STANCE
        sim.apply_impulse(1.0)
        sim.run(2)
        x.append(sim.x_hat().tobytes())
    assert x[0] == x[1]


def test_bad_disturbances_are_refused() -> None:
    sim = Simulator(backend="python")
    with pytest.raises(ValueError, match="ground_height=nan"):
        sim.ground_height = float("nan")
    with pytest.raises(ValueError, match="p_x=inf"):
        sim.apply_impulse(float("inf"))
