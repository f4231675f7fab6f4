"""Issue 25, item 2: the rigid stance in C (``_rigid.c``) and its Python twin
(:class:`~mjhop.sim.backends.pyrigid.PyRigid`) give the same trajectories bit for bit: the
same MuJoCo calls and floating-point operations in the same order (compiled with
-ffp-contract=off), through impacts, stances, lift-offs, changing extra torques, pushes in
flight and in stance, raised ground, the stride feedback, slips and the other falls."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mjhop.feedback import load_feedback
from mjhop.gait import ORBITS_JSON, load_gait
from mjhop.params import CASES, Gains, standing_drop
from mjhop.sim import Event
from mjhop.sim.backends.pyrigid import PyRigid
from mjhop.sim.backends.rigidcore import CRigid
from mjhop.sim.records import SimulationError
from mjhop.sim.rigid import RigidSimulator

#: the env step of the comparisons (s)
STEP = 0.01


def _trace(backend: str, case: str, seed: int, **setup: Any) -> list[Any]:
    """Everything observable at every STEP of a run: x_hat, time, the twin's state, the
    stance's requirement, the stride records, the events, the fall."""
    v_d = CASES[case].v_d
    sim = RigidSimulator(Gains(), v_d, backend=backend)
    assert isinstance(sim.rigid, CRigid if backend == "c" else PyRigid)
    if "feedback" in setup:
        sim.feedback = load_feedback(setup["feedback"])
    sim.ground_height = setup.get("ground", 0.0)
    if setup.get("drop"):
        sim.reset(standing_drop(sim.params))
        sim.ramp(v_d)
    else:
        x = load_gait(Gains(), None, ORBITS_JSON).state(v_d)
        x[1] += sim.ground_height
        sim.reset(x)
    rng = np.random.default_rng(seed)
    scale = setup.get("torque", 0.0)
    out: list[Any] = []
    for k in range(1, setup.get("steps", 80) + 1):
        sim.extra_torque = tuple(scale * rng.uniform(-1, 1, 3))
        if k % 17 == 0 and setup.get("push"):
            sim.apply_impulse(float(rng.uniform(-0.1, 0.1)) * sim.mass)
        try:
            while (event := sim.advance(k * STEP - 0.5 * sim.dt)) is not None:
                out.append((event, sim.time))
                if event is Event.FALL:
                    break
        except SimulationError as exc:
            out.append(("error", str(exc)))
            break
        out.append((sim.x_hat().tolist(), sim.time, sim.twin_data.qvel.tolist()))
        out.append((sim.required_friction, sim.last_stride, sim.run_state.n_strides))
        if sim.fall is not None:
            out.append(sim.fall)
            break
    return out


SETUPS: dict[str, dict[str, Any]] = {
    "A gait": {"case": "A"},
    "B gait, raised ground, pushes": {"case": "B", "ground": 0.02, "push": True, "torque": 2.0},
    "C from the drop": {"case": "C", "drop": True, "steps": 120},
    "A feedback": {"case": "A", "feedback": Path(__file__).parents[2] / "assets/feedback.json"},
    "A torques": {"case": "A", "torque": 15.0, "steps": 120},
}


@pytest.mark.parametrize("name", sorted(SETUPS))
def test_c_and_python_step_the_rigid_contact_alike(name: str) -> None:
    setup = dict(SETUPS[name])
    case = setup.pop("case")
    for seed in (0, 1):
        want = _trace("python", case, seed, **setup)
        got = _trace("c", case, seed, **setup)
        assert len(got) == len(want)
        for k, (a, b) in enumerate(zip(want, got)):
            assert a == b, f"{name}, seed {seed}, entry {k}"
        assert Event.LIFTOFF in [e[0] for e in got], "no stride closed"


def test_the_falls_are_the_same_kinds_in_c_and_python() -> None:
    """Random torques of 25 N m from the gait at A end in falls (measured: stance slips in 5
    of 6 seeds); C and Python record the same (time, reason, kind), and the rigid contact's
    own kind, the slip, is among them."""
    kinds = set()
    for seed in range(6):
        want = _trace("python", "A", seed, torque=25.0, steps=150)
        got = _trace("c", "A", seed, torque=25.0, steps=150)
        assert got == want, seed
        kinds |= {f.kind for f in got if hasattr(f, "kind")}
    assert "slip" in kinds, kinds
