"""Disturbances of the simulator: a ground height under the tiptoe."""

from __future__ import annotations

import pytest
from margins import assert_within

from mjhop.params import standing_drop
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


def test_bad_disturbances_are_refused() -> None:
    sim = Simulator(backend="python")
    with pytest.raises(ValueError, match="ground_height=nan"):
        sim.ground_height = float("nan")
