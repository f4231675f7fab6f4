"""The two backends (the C core and the Python one) on one table of scenarios: the same final
state x_hat (bytes), the same events at the same times and the same sampled rows (bytes), each
scenario stepped by :func:`mjhop.sim.stepping` with a small row buffer (so that the loops also
stop when it is full) and paused every 10 ms, where the scenario acts."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from mjhop.control import Phase
from mjhop.gait import begin_run
from mjhop.sim import Event, Sampler, Simulator, stepping

Act = Callable[[Simulator, np.random.Generator, "list[str]"], None]


@dataclass(frozen=True)
class Scenario:
    v_d: float
    t_end: float
    act: Act
    #: what the scenario must have produced (its notes and events), so that it tests its case
    shown: Callable[[list[str], list[tuple[str, float]]], bool]
    ramp: bool = True


def _residual(sim: Simulator, rng: np.random.Generator, notes: list[str]) -> None:
    """Random residual torques (the Gymnasium environment's residual mode), new every pause."""
    sim.extra_torque = rng.uniform(-1, 1, 3) * np.array([40.0, 40.0, 25.0])


def _nothing(sim: Simulator, rng: np.random.Generator, notes: list[str]) -> None:
    pass


def _torque_ends_stance(sim: Simulator, rng: np.random.Generator, notes: list[str]) -> None:
    """Late in every third stance, an ankle torque that makes the eq. (9) force negative at
    once: the lift-off is where it was set."""
    late = sim.phase is Phase.STANCE and sim.time - sim.ev.t_touchdown > 0.08
    if late and sim.ev.n_steps % 3 == 0 and sim.extra_torque == (0.0, 0.0, 0.0):
        sim.extra_torque = (-200.0, 0.0, 0.0)
        notes.append(f"{sim.time!r}")
    elif sim.phase is Phase.FLIGHT:
        sim.extra_torque = (0.0, 0.0, 0.0)


def _ground_steps(sim: Simulator, rng: np.random.Generator, notes: list[str]) -> None:
    """The ground steps down 4 mm after the second stride, up 2 mm after the fourth."""
    n = sim.run_state.n_strides
    h = -0.004 if 2 <= n < 4 else (-0.002 if n >= 4 else 0.0)
    if h != sim.ground_height:
        sim.ground_height = h
        notes.append(f"h={h}")


def _impulses(sim: Simulator, rng: np.random.Generator, notes: list[str]) -> None:
    """A push forward in flight and back in stance, once a stride from the third on."""
    n = sim.run_state.n_strides
    if n < 3 or f"{n}{sim.phase.name}" in notes:
        return
    sim.apply_impulse(1.0 if sim.phase is Phase.FLIGHT else -0.5)
    notes.append(f"{n}{sim.phase.name}")


def _law_off(sim: Simulator, rng: np.random.Generator, notes: list[str]) -> None:
    """Extra torques from the start, and the law switched off after three strides."""
    sim.extra_torque = (1.0, -2.0, 3.0)
    if sim.run_state.n_strides >= 3 and sim.law_enabled:
        sim.law_enabled = False
        notes.append("off")


def _kinds(events: list[tuple[str, float]]) -> set[str]:
    return {kind for kind, _ in events}


SCENARIOS = {
    "residual_torques": Scenario(
        0.0, 2.0, _residual, lambda n, e: {"split_stance", "liftoff"} <= _kinds(e)
    ),
    "collapse": Scenario(0.6, 3.5, _nothing, lambda n, e: e[-1][0] == "fall", ramp=False),
    # -0.5 m/s from the drop without the ramp: the soft contact lets go in mid-stance
    "split_stance": Scenario(
        -0.5, 2.7, _nothing, lambda n, e: "split_stance" in _kinds(e), ramp=False
    ),
    "torque_ends_stance": Scenario(
        0.0,
        2.5,
        _torque_ends_stance,
        lambda n, e: any(("liftoff", float(t)) in e for t in n),
    ),
    "ground_step": Scenario(0.3, 2.0, _ground_steps, lambda n, e: n == ["h=-0.004", "h=-0.002"]),
    "impulse": Scenario(0.3, 2.0, _impulses, lambda n, e: len(n) >= 4),
    "law_off": Scenario(0.3, 2.0, _law_off, lambda n, e: n == ["off"] and e[-1][0] == "fall"),
}


def _trace(backend: str, sc: Scenario) -> tuple[bytes, list[tuple[str, float]], bytes, list[str]]:
    sim = Simulator(backend=backend)
    begin_run(sim, "drop", sc.v_d, ramp=sc.ramp)
    rng = np.random.default_rng(7)
    sampler = Sampler(sim, 1000.0, cap=97)
    events: list[tuple[str, float]] = []
    rows, notes = [], []
    for stop in stepping(sim, sc.t_end, sampler, every=0.01):
        rows.append(stop.rows)
        if stop.event is not None:
            events.append((stop.event.value, sim.time))
        if stop.event is not Event.FALL:
            sc.act(sim, rng, notes)
    return sim.x_hat().tobytes(), events, np.concatenate(rows).tobytes(), notes


@pytest.mark.parametrize("name", SCENARIOS)
def test_both_backends_give_the_same_states_events_and_rows(name: str) -> None:
    sc = SCENARIOS[name]
    c, py = _trace("c", sc), _trace("python", sc)
    assert sc.shown(c[3], c[1]), (c[3], c[1][-5:])  # the scenario shows its case
    assert c[1] == py[1]  # events first: the most readable difference
    assert c[2] == py[2] and c[0] == py[0] and c[3] == py[3]
