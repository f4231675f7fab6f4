"""The rigid-contact engine (:mod:`mjhop.sim.rigid`): the impact, the lift-off, the friction
cone, its state copies."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from mjhop.env.config import MODEL_XML
from mjhop.feedback import load_feedback
from mjhop.gait import ORBITS_JSON, load_gait
from mjhop.ideal import (
    contact_free_model,
    impact_impulse,
    impact_velocity,
    mass_matrix,
    tiptoe_jacobian,
)
from mjhop.kinematics import Kinematics
from mjhop.params import CASES, Gains
from mjhop.sim import Event, Simulator
from mjhop.sim.backends.pyrigid import PyRigid
from mjhop.sim.rigid import RIGID_DT, RigidSimulator

V_A = CASES["A"].v_d
#: The two forms of the impact map, the engine's and (I - P_c) qdot- with np.linalg.solve, differ
#: by round-off: measured 2.3e-13 of max |qdot-| at A (1.3e-14 at B, 1.6e-13 at C), each form
#: 0.3-1.3e-13 from the exact (rational) solution for the same H (cond(H) 3.5e4); asserted 100x.
IMPACT_FORMS = 2.3e-11


def _start(v_d: float = V_A) -> np.ndarray:
    return load_gait(Gains(), None, ORBITS_JSON).state(v_d)


def _with_friction(tmp_path: Path, mu: float) -> Path:
    tree = ET.parse(MODEL_XML)
    pair = tree.getroot().find(".//pair[@name='tiptoe_floor']")
    assert pair is not None
    rest = pair.attrib["friction"].split()[2:]
    pair.set("friction", " ".join([str(mu), str(mu), *rest]))
    path = tmp_path / "hopper.xml"
    tree.write(path)
    return path


def test_the_friction_is_the_mjcf_pairs() -> None:
    pair = ET.parse(MODEL_XML).getroot().find(".//pair[@name='tiptoe_floor']")
    assert pair is not None
    assert RigidSimulator().friction == float(pair.attrib["friction"].split()[0])


def test_a_bad_time_step_is_one_line() -> None:
    for dt in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"^dt=.* must be a positive time step in s$"):
            RigidSimulator(dt=dt)


def test_the_impact_impulse_gives_the_impact_velocity() -> None:
    """Two forms of eqs. (5)-(6) at the landed touchdown: qdot+ = (I - P_c) qdot- and
    qdot- + H^-1 G^T Lambda, with the tiptoe at rest after it (G qdot+ = 0); the engine's stance
    starts from that qdot+."""
    free = contact_free_model()
    free.opt.timestep = RIGID_DT
    flight = Simulator(Gains(), V_A, model=free)
    flight.reset(_start())
    assert flight.advance(1.0) is Event.TOUCHDOWN
    m, d = flight.model, flight.data
    qdot_minus = d.qvel.copy()
    qdot_plus = impact_velocity(m, d)
    Lambda = impact_impulse(m, d)
    H, G = mass_matrix(m, d), tiptoe_jacobian(m, d)
    scale = float(np.abs(qdot_minus).max())
    jump = qdot_minus + np.linalg.solve(H, G.T @ Lambda)
    np.testing.assert_allclose(jump, qdot_plus, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(G @ qdot_plus, 0.0, rtol=0, atol=1e-12 * scale)
    assert Lambda[1] > 0.0  # the ground pushes up
    sim = RigidSimulator(Gains(), V_A)
    sim.reset(_start())
    assert sim.advance(1.0) is Event.TOUCHDOWN
    # the engine's form (G = [I_2 0], H^-1 G^T by mj_solveM, the 2 x 2 inverse written out)
    # against the dense one (IMPACT_FORMS)
    np.testing.assert_allclose(sim.twin_data.qvel, qdot_plus[2:], rtol=0, atol=IMPACT_FORMS * scale)
    assert sim.data.qvel[0] == sim.data.qvel[1] == 0.0
    np.testing.assert_array_equal(sim.data.qvel[2:], sim.twin_data.qvel)


def _python(v_d: float = V_A, **kwargs: Any) -> RigidSimulator:
    """A rigid engine on the Python backend (its stance's steps can be watched; the C one is
    the same bit for bit, tests/sim/test_rigid_core.py)."""
    return RigidSimulator(Gains(), v_d, backend="python", **kwargs)


def _reaction(sim: RigidSimulator) -> tuple[float, float]:
    """(lambda_x, lambda_z) of the pin at the twin's state with the stance torques there."""
    rigid = sim.rigid
    assert isinstance(rigid, PyRigid)
    return rigid._reaction(rigid._lift())


def _stride(sim: RigidSimulator) -> list[tuple[float, float, float]]:
    """Run to the next lift-off, recording (t, lambda_x, lambda_z) at each stance step."""
    seen: list[tuple[float, float, float]] = []
    rigid = sim.rigid
    assert isinstance(rigid, PyRigid)
    reaction = rigid._reaction

    def recorded(h_pot: float) -> tuple[float, float]:
        lx, lz = reaction(h_pot)
        seen.append((float(sim.twin_data.time), lx, lz))
        return lx, lz

    rigid._reaction = recorded  # type: ignore[method-assign]
    try:
        while (event := sim.advance(sim.time + 1.0)) is not Event.LIFTOFF:
            assert event in (Event.TOUCHDOWN, None), event
    finally:
        del rigid._reaction
    return seen


def test_liftoff_is_landed_where_lambda_z_reaches_zero() -> None:
    """The bisection of the step length (40 halvings of dt) lands the lift-off where lambda_z
    (eq. 7, with the stance torques there) has just reached zero: measured |lambda_z| there at
    most 1.3e-14 of the stance's peak at A, B, C; asserted 2e-12 (150x)."""
    for case in CASES.values():
        sim = _python(case.v_d)
        sim.reset(_start(case.v_d))
        seen = _stride(sim)
        peak = max(lz for _, _, lz in seen)
        _, lz = _reaction(sim)
        assert -2e-12 * peak <= lz <= 0.0, (case, lz, peak)


def test_a_stance_outside_the_friction_cone_is_a_slip(tmp_path: Path) -> None:
    """The same gait start at A: with the MJCF's friction the stride ends at a lift-off; with
    a friction below the impact's |Lambda_x| / Lambda_z it is a slip fall at the touchdown."""
    sim = _python()
    sim.reset(_start())
    _stride(sim)
    assert sim.fall is None
    low = RigidSimulator(Gains(), V_A, xml_path=_with_friction(tmp_path, 0.3))
    assert low.friction == 0.3
    low.reset(_start())
    assert low.advance(1.0) is Event.FALL
    assert low.fall is not None and low.fall.kind == "slip"
    assert "impact" in low.fall.reason


def test_a_restored_stance_replays_bit_for_bit() -> None:
    sim = RigidSimulator(Gains(), V_A)
    sim.reset(_start())
    assert sim.advance(1.0) is Event.TOUCHDOWN
    sim.advance(sim.time + 0.03)  # mid-stance
    snap = sim.save()
    first = (sim.advance(sim.time + 1.0), sim.x_hat(), sim.time)
    sim.restore(snap)
    again = (sim.advance(sim.time + 1.0), sim.x_hat(), sim.time)
    assert first[0] is Event.LIFTOFF and again[0] is Event.LIFTOFF
    np.testing.assert_array_equal(first[1], again[1])
    assert first[2] == again[2]


def test_the_stance_energy_is_the_full_models_on_raised_ground() -> None:
    """The stance law's E (eq. 15): the twin's energy (from the pin) plus M g h equals the full
    model's at the pinned state on ground raised by h, to round-off: measured 1.7e-16 of E,
    asserted 1e-13 (600x)."""
    sim = RigidSimulator(Gains(), V_A)
    x = _start()
    sim.ground_height = 0.03
    x[1] += 0.03
    sim.reset(x)
    assert sim.advance(1.0) is Event.TOUCHDOWN
    sim.advance(sim.time + 0.02)
    full = mujoco.MjData(sim.model)
    full.qpos[:], full.qvel[:] = sim.data.qpos, sim.data.qvel
    mujoco.mj_forward(sim.model, full)
    mujoco.mj_forward(sim.twin, sim.twin_data)
    lift = -sim.mass * float(sim.model.opt.gravity[2]) * sim.ground_height
    E_twin = sim.twin_data.energy.sum() + lift
    assert sim.data.qpos[1] == 0.03
    assert abs(E_twin - full.energy.sum()) <= 1e-13 * abs(full.energy.sum())


def test_the_stride_feedback_corrects_every_rigid_liftoff() -> None:
    """With a feedback file, each lift-off's K_v is eq. (22)'s plus the feedback's du_Kv, and
    the coming stride's gains are corrected (Landing.apply_feedback, as for soft contact)."""
    feedback = load_feedback(Path(__file__).parents[2] / "assets" / "feedback.json")
    sim = _python()
    sim.feedback = feedback
    sim.reset(_start())
    for _ in range(4):
        _stride(sim)
        du = sim.landing.last_du
        assert du is not None
        dK_v, _ = feedback.split(du)
        assert sim.K_v == sim.run_state.K_v_paper + dK_v
        assert sim.applied_gains == feedback.corrected_gains(sim.gains, du)
    assert sim.fall is None


def test_a_push_in_stance_turns_about_the_pin() -> None:
    """An impulse p_x on the wheel's centre D with the tiptoe pinned: the pin's impulsive force
    acts at A, so the angular momentum about A (Pi_A, eq. 14) jumps by exactly the moment of
    the impulse, (r_D - r_A) x (p_x, 0, 0) = (z_D - z_A) p_x about y (to round-off: measured
    7e-16 of the jump, asserted 1e-13), and the tiptoe stays at rest."""
    sim = RigidSimulator(Gains(), V_A)
    sim.reset(_start())
    assert sim.advance(1.0) is Event.TOUCHDOWN
    sim.advance(sim.time + 0.04)
    kin = Kinematics(sim.model)
    before = kin.motion(sim.data.qpos, sim.data.qvel).Pi_A
    z_D = float(kin.data.site_xpos[mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_SITE, "D"), 2])
    p_x = 0.3 * sim.mass
    sim.apply_impulse(p_x)
    after = kin.motion(sim.data.qpos, sim.data.qvel).Pi_A
    jump = (z_D - sim.data.qpos[1]) * p_x
    assert abs((after - before) - jump) <= 1e-13 * abs(jump)
    assert sim.data.qvel[0] == sim.data.qvel[1] == 0.0
