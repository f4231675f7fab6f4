"""Issue 25, item 2: a fleet's members advance as lone simulators do, bit for bit: the C fleet
(``_fleet.c``, on 1 or 2 threads) and its Python fallback against ``Simulator.advance`` in the
C and the Python backend, through touchdowns, lift-offs (the stride closed by
``Simulator.finish``) and changing extra torques; with the soft contact and with the rigid one
(``contact`` mode 1: the impact and the pinned stance of ``_rigid.c``), and both in one fleet."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop import mjwarn
from mjhop.params import standing_drop
from mjhop.sim import Event, Simulator
from mjhop.sim.backends.layout import IO, Code
from mjhop.sim.fleet import SimFleet, contact_of
from mjhop.sim.rigid import RigidSimulator

N, STEPS, DT = 3, 60, 0.01
#: the members' contact models per case: all soft, all rigid, and mixed
CONTACTS = {"soft": "sss", "ideal": "iii", "mixed": "sis"}


def _sims(backend: str, contacts: str = "sss") -> list[Simulator]:
    out = []
    for k, contact in zip(range(N), contacts):
        sim = RigidSimulator(backend=backend) if contact == "i" else Simulator(backend=backend)
        sim.reset(standing_drop(sim.params))
        sim.v_d = 0.1 * k
        out.append(sim)
    return out


def _alone(sims: list[Simulator], actions: np.ndarray, scale: np.ndarray) -> list[np.ndarray]:
    states = []
    for k, act in enumerate(actions, start=1):
        for sim, a in zip(sims, act):
            sim.extra_torque = tuple(float(x) * float(s) for x, s in zip(a, scale))
            while sim.advance(k * DT - 0.5 * sim.dt) not in (None, Event.FALL):
                pass
        states.append(np.array([np.append(s.x_hat(), s.time) for s in sims]))
    return states


def _fleet(fleet: SimFleet, actions: np.ndarray, scale: np.ndarray) -> list[np.ndarray]:
    states, io = [], fleet.io
    for k, act in enumerate(actions, start=1):
        io[:, IO.ACTION : IO.ACTION + 3], io[:, IO.SCALE : IO.SCALE + 3] = act, scale
        io[:, IO.SET_ACTION] = 1.0
        io[:, IO.T_PAUSE] = k * DT - 0.5 * np.array([s.dt for s in fleet.sims])
        todo = list(range(N))
        while todo:
            codes = fleet.run(np.array(todo)).tolist()
            again = []
            for i, code in zip(todo, codes):
                if code != Code.RUNNING:
                    sim = fleet.sims[i]
                    with mjwarn.captured(sim.mujoco_warnings):
                        if sim.finish(Code(code)) is not Event.FALL:
                            again.append(i)
            todo = again
        rows = [np.append(s.x_hat(), s.time) for s in fleet.sims]
        assert np.array_equal(io[:, IO.QPOS : IO.QPOS + 6], [s.data.qpos for s in fleet.sims])
        states.append(np.array(rows))
    return states


@pytest.mark.parametrize("contacts", sorted(CONTACTS))
@pytest.mark.parametrize(("backend", "threads"), [("c", 1), ("c", 2), ("python", 1)])
def test_a_fleet_advances_as_lone_simulators(backend: str, threads: int, contacts: str) -> None:
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, size=(STEPS, N, 3))
    scale = np.array([20.0, 20.0, 10.0])
    want = _alone(_sims("c", CONTACTS[contacts]), actions, scale)
    fleet = SimFleet(_sims(backend, CONTACTS[contacts]), threads=threads)
    assert [contact_of(s)[0] for s in fleet.sims] == list(CONTACTS[contacts])
    got = _fleet(fleet, actions, scale)
    for k, (a, b) in enumerate(zip(want, got)):
        assert np.array_equal(a, b), f"env step {k}"
    assert all(s.run_state.n_strides >= 1 for s in fleet.sims)  # strides were closed


def test_bad_fleets_are_refused() -> None:
    sim = Simulator()
    with pytest.raises(ValueError, match="at least one simulator"):
        SimFleet([])
    with pytest.raises(ValueError, match="share a model"):
        SimFleet([sim, sim])
    with pytest.raises(ValueError, match="threads=0 must be a positive integer"):
        SimFleet([sim], threads=0)
